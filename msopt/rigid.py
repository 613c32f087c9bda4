"""Rigid-body modes of free-free models: the table's limits at k -> 0 and their kinematics.

A rigid-body mode moves the aircraft without deforming it. Its normalwash on the
surface is ``w = dn/dx + (ik/b) n`` (n the normal displacement), and for a rigid
motion the slope ``dn/dx`` of a rotation about an axis across the flow (pitch, yaw)
is the normal displacement of a translation (plunge, sideways), while translations
and a roll about the flow direction have no slope. With ``C`` the (nilpotent,
``C^2 = 0``) matrix of that map between the rigid-body modes, the columns of the
table obey, row by row,

.. math::

    Q_{R}(0) = b\\, Q'_{R}(0)\\, C, \\qquad
    Q'(0) = \\lim_{k \\to 0} \\frac{\\mathrm{Im}\\, Q(ik)}{k}

(``Q_R`` the rigid-body columns, ``Q'`` the slope ``dQ/d(ik)`` at k = 0). This is
what keeps the flight-dynamics zero roots (altitude, flight-path angle, lateral
position, heading, roll angle, without gravity) at exactly zero: the pitch column
at k = 0 must equal ``b C`` times the plunge column's slope. A fit or an interpolation
that violates it by a relative 1e-3 turns the double zero root into a pair
``+-sqrt(eps)`` of which one is unstable: a spurious slow divergence.

:func:`low_frequency` estimates ``Re Q(0)`` and ``Q'(0)`` from the table;
:func:`rigid_kinematics` finds ``C`` from them by least squares, makes it exactly
nilpotent, and returns the nearest limits that obey the relation exactly (the
targets of the fits and of the p-k interpolation on the rigid-body columns).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .aero import AeroData

__all__ = ["LowFrequency", "RigidKinematics", "low_frequency", "rigid_kinematics",
           "MOTION_NAMES", "motion_of"]

MOTION_NAMES = ("plunge", "pitch", "lateral", "roll", "yaw", "surge")
"""Labels of rigid-body modes that name their motion (used to name flight-dynamics roots)."""

_ALIASES = {"heave": "plunge", "sway": "lateral", "side": "lateral", "sideslip": "lateral",
            "fore-aft": "surge"}

SYMMETRIC_MOTIONS = ("plunge", "pitch", "surge")
ANTISYMMETRIC_MOTIONS = ("lateral", "roll", "yaw")


def motion_of(label: str) -> str:
    """The motion a rigid-body mode's label names (``"plunge"`` ... ``"surge"``), or
    ``"rigid"`` when the label names none.

    Parameters
    ----------
    label : str
        A mode label, e.g. a column label of the table; matched without regard to
        case against the names of :data:`MOTION_NAMES` anywhere in it, then against
        aliases (``"heave"`` for plunge, ``"sway"``, ``"side"``, ``"sideslip"`` for
        lateral, ``"fore-aft"`` for surge).

    Returns
    -------
    str
        One of :data:`MOTION_NAMES`, or ``"rigid"``.
    """
    low = label.lower()
    for name in MOTION_NAMES:
        if name in low:
            return name
    for alias, name in _ALIASES.items():
        if alias in low:
            return name
    return "rigid"


@dataclass(frozen=True, eq=False)
class LowFrequency:
    """The table's limits at k -> 0, every term (built by :func:`low_frequency`).

    Parameters
    ----------
    Q0 : ndarray, shape (n_rows, n_cols)
        ``Re Q(0)``: the tabulated k = 0 value, or (no k = 0 in the table) the value
        at 0 of ``F(k) = F_0 + c k^2 ln k + d k^2`` through the three lowest k.
    slope : ndarray, shape (n_rows, n_cols)
        ``Q'(0) = lim Im Q(ik) / k``: the value at 0 of
        ``g(k) = g_0 + c k^2 ln k + d k^2`` through ``g = Im Q / k`` at the three
        lowest non-zero k.
    rule : str
        How the two were obtained (for reports).

    Notes
    -----
    The low-frequency expansion of three-dimensional unsteady forces holds
    ``k^2 ln k`` terms besides the ``k^2`` ones (the wake's far field); fitting
    both keeps the error small when the lowest k are not small: on the bundled
    fighter (k = 0.1, 0.3, 0.6) the plunge column's slope is within 0.1 % of a
    doublet-lattice run at k = 0.001, against 1 % for an extrapolation in ``k^2``
    alone and 1.7 % for ``Im Q(k_1) / k_1``. With two points the ``k^2 ln k``
    term is dropped, with one the value at that point is used.
    """

    Q0: np.ndarray
    slope: np.ndarray
    rule: str


def _limit(k: np.ndarray, vals: np.ndarray) -> np.ndarray:
    """Value at k = 0 of ``v0 + c k^2 ln k + d k^2`` through up to three points."""
    n = k.size
    if n == 1:
        return vals[0].copy()
    cols = [np.ones(n), k**2] if n == 2 else [np.ones(n), k**2 * np.log(k), k**2]
    A = np.column_stack(cols)
    scale = np.abs(A).max(axis=0)
    coef = np.linalg.solve(A / scale, vals.reshape(n, -1))
    return (coef[0] / scale[0]).reshape(vals.shape[1:])


def low_frequency(data: AeroData) -> LowFrequency:
    """Estimate ``Re Q(0)`` and ``Q'(0)`` for every term (see :class:`LowFrequency`).

    Parameters
    ----------
    data : AeroData
        The table; its lowest (three) reduced frequencies are used.

    Returns
    -------
    LowFrequency
        ``Q0`` and ``slope``, both (n_rows, n_cols) and read-only, and the ``rule``
        that produced them.
    """
    k, Q = np.asarray(data.k), np.asarray(data.Q)
    nz = np.flatnonzero(k > 0)[:3]
    if k[0] == 0.0:
        Q0 = Q[0].real.copy()
        rule_q0 = "Re Q(0) tabulated"
    else:
        Q0 = _limit(k[:3], Q[:3].real)
        rule_q0 = (f"Re Q(0) extrapolated from k = {', '.join(f'{x:g}' for x in k[:3])}")
    slope = _limit(k[nz], Q[nz].imag / k[nz][:, None, None])
    rule_s = f"Q'(0) extrapolated from Im Q/k at k = {', '.join(f'{x:g}' for x in k[nz])}"
    for a in (Q0, slope):
        a.setflags(write=False)
    return LowFrequency(Q0=Q0, slope=slope, rule=f"{rule_q0}; {rule_s}")


@dataclass(frozen=True, eq=False)
class RigidKinematics:
    """Limits of the rigid-body columns at k -> 0 that obey rigid-body kinematics
    (built by :func:`rigid_kinematics`).

    Parameters
    ----------
    modes : tuple of int
        The rigid-body columns (structural mode indices).
    C : ndarray, shape (n_r, n_r)
        The kinematic map, dimensionless, with ``C @ C = 0`` exactly:
        ``Q0 = b slope C`` below. Zero when no rigid mode rotates across the flow.
    rank : int
        Rank of ``C``: the number of rotations across the flow (pitch, yaw).
    Q0 : ndarray, shape (n_rows, n_r)
        ``Re Q(0)`` of the rigid-body columns, obeying the relation.
    slope : ndarray, shape (n_rows, n_r)
        ``Q'(0)`` of the rigid-body columns, obeying the relation.
    change_Q0, change_slope : float
        Largest change from the table's estimates (:func:`low_frequency`), relative
        to the largest entry of that estimate over the rigid-body columns.
    """

    modes: tuple
    C: np.ndarray
    rank: int
    Q0: np.ndarray
    slope: np.ndarray
    change_Q0: float
    change_slope: float

    def residual(self, Q0: np.ndarray, slope: np.ndarray, b: float) -> float:
        """Relative violation ``||Q0 - b slope C|| / ||Q0||`` of other limits (e.g. a
        fit's ``A0`` and slope on the rigid-body columns), with this object's ``C``.

        Parameters
        ----------
        Q0 : ndarray, shape (n_rows, n_r)
            ``Re Q(0)`` on the rigid-body columns :attr:`modes`.
        slope : ndarray, shape (n_rows, n_r)
            ``Q'(0)`` on the same columns.
        b : float
            Reference length (the table's ``b``).

        Returns
        -------
        float
            The largest entry of ``|Q0 - b slope C|``, relative to the largest entry
            of this object's ``Q0`` or ``b slope``, whichever is larger (max norms).
        """
        ref = max(float(np.abs(self.Q0).max()), float(np.abs(b * self.slope).max()), 1e-300)
        return float(np.abs(Q0 - b * slope @ self.C).max()) / ref


def rigid_kinematics(data: AeroData, low: LowFrequency | None = None, *,
                     rank_tol: float = 1e-4) -> RigidKinematics | None:
    """Kinematically consistent limits of the rigid-body columns (module docstring).

    ``C`` is the least-squares solution of ``b slope_R C = Q0_R`` over all rows,
    truncated to the singular values of ``C`` above ``rank_tol`` (at most
    ``n_r // 2``: a nilpotent map), with its image projected onto its kernel so
    that ``C @ C = 0``. The limits returned are the nearest to the table's that
    obey ``Q0 = b slope C`` exactly: ``Q0`` loses its part outside the row space of
    ``C`` (a translation or a roll about the flow has no steady force), ``slope``
    is changed only along the image of ``C`` (the translations paired with the
    rotations).

    Parameters
    ----------
    data : AeroData
        The table; its ``rigid_modes`` are the rigid-body columns and ``b`` scales
        the relation.
    low : LowFrequency, optional
        The table's limits at k -> 0; default :func:`low_frequency` of ``data``.
    rank_tol : float, optional
        Singular values of the least-squares ``C``, taken in coordinates where each
        rigid-body column of ``b slope`` has unit size (so the same in any units and
        for any scaling of the modes), above this count towards its rank. Default 1e-4.

    Returns
    -------
    RigidKinematics or None
        None when the table has no rigid-body modes.
    """
    R = tuple(data.rigid_modes)
    if not R:
        return None
    low = low or low_frequency(data)
    b = data.b
    Q0 = low.Q0[:, R]
    S = low.slope[:, R]
    n_r = len(R)
    C_ls = np.linalg.lstsq(b * S, Q0, rcond=None)[0]
    U, sig, Vt = np.linalg.svd(C_ls)
    # the rank in coordinates where each rigid-body column of b S has unit size, so that
    # it does not depend on the units or the scaling of the modes (C_ij scales as
    # d_j / d_i when mode i is scaled by d_i)
    scale = np.abs(b * S).max(axis=0)
    scale = np.where(scale > 0, scale, 1.0)
    sig_n = np.linalg.svd(scale[:, None] * C_ls / scale[None, :], compute_uv=False)
    r = int(min(np.sum(sig_n > rank_tol), n_r // 2))
    if r:
        V = Vt[:r].T  # row space of C (the rotations)
        Ur = U[:, :r] - V @ (V.T @ U[:, :r])  # image moved into the kernel: C^2 = 0
        C = Ur @ np.diag(sig[:r]) @ V.T
        U2, s2, Vt2 = np.linalg.svd(C)
        Uh, sh, Vh = U2[:, :r], s2[:r], Vt2[:r].T
        Q0_t = Q0 @ Vh @ Vh.T
        S_t = S - (S @ Uh) @ Uh.T + (Q0 @ Vh / sh / b) @ Uh.T
    else:
        C = np.zeros((n_r, n_r))
        Q0_t = np.zeros_like(Q0)
        S_t = S.copy()
    dq = float(np.abs(Q0_t - Q0).max()) / max(float(np.abs(Q0).max()),
                                                 float(np.abs(b * S).max()), 1e-300)
    ds = float(np.abs(S_t - S).max()) / max(float(np.abs(S).max()), 1e-300)
    for a in (C, Q0_t, S_t):
        a.setflags(write=False)
    return RigidKinematics(modes=R, C=C, rank=r, Q0=Q0_t, slope=S_t, change_Q0=dq,
                           change_slope=ds)
