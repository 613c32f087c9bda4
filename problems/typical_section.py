"""Typical section: pitch-plunge airfoil with exact Theodorsen aerodynamics and a Sears gust column.

Sources
-------
* Parameters: NASA TP-2015-218765 (Perry), Appendix C: mass ratio
  ``pi rho b^2 / m = 0.1``, ``a = -0.4``, ``x_alpha = 0.2``, ``r_alpha^2 = 0.25``,
  ``omega_h = 50 rad/s``, ``omega_alpha = 100 rad/s``, ``b = 1 ft``. Its reference
  flutter point (exact Theodorsen): 173.26 ft/s, k = 0.4355.
* Aerodynamics: Theodorsen's oscillating thin airfoil (T. Theodorsen, NACA
  Report 496, 1935), in the notation of Hodges & Pierce, "Introduction to
  Structural Dynamics and Aeroelasticity", Sec. 5.5; the flap terms use
  Theodorsen's coefficients T1..T13 of NACA Report 496 (checked in the test
  suite against an independent discrete-vortex solution); gust: the Sears function
  (W. R. Sears, J. Aero. Sci. 8, 1941), with the gust phase referenced to the
  leading edge (the convention of Kuessner's function and of the Sears-Sparks
  indicial approximation).

Assumptions
-----------
Generalized coordinates ``xi = [h, alpha]``: plunge ``h`` positive down (ft),
pitch ``alpha`` positive nose up (rad) about the elastic axis at ``x = a b``.
Per unit span; ``F = q Q xi + (q/V) Q_g w`` with ``F_h = -L`` (lift up) and
``F_alpha`` the moment about the elastic axis; ``w`` is the upward gust velocity
at the leading edge (a frozen gust reaches mid-chord with the lag ``exp(-ik)``).
Density: sea level, 0.0023769 slug/ft^3 (the flutter speed depends only on the
mass ratio). Units: ft, slug, s (force lbf).

The 3-DOF variant (:func:`load_flap`, problem ``typical_section_flap``) adds a
trailing-edge flap hinged at ``x = c b`` (``c = 0.6``: a 20 % chord flap) as a
control column ``beta`` (rad, trailing edge down) with its hinge-moment row
(positive trailing edge down, the work conjugate of ``beta``), flap static
moment ``x_beta = 0.0125`` and radius of gyration ``r_beta^2 = 0.00625`` about
the hinge (in semichords, per unit of the section mass; values of the kind used
by Theodorsen & Garrick, NACA Report 685). It has no gust column.
"""

from __future__ import annotations

import numpy as np
from scipy.special import hankel2, jv

from msopt.aero import AeroData, Structure
from msopt.constraints import Constraints
from msopt.problem import Problem

__all__ = [
    "theodorsen", "sears", "section_Q", "flap_coefficients", "section_flap_Q", "load",
    "load_flap", "jones_approximation", "PARAMS", "FLAP", "K_DEFAULT",
]

JONES = ((0.165, 0.0455), (0.335, 0.3))
"""R. T. Jones's approximation C(s) ~ 1 - sum a s / (s + beta): pairs (a, beta)."""

PARAMS = {
    "mu": 10.0,  # m / (pi rho b^2)
    "a": -0.4,
    "x_alpha": 0.2,
    "r_alpha2": 0.25,
    "omega_h": 50.0,
    "omega_alpha": 100.0,
    "b": 1.0,
    "rho": 0.0023769,
}
"""NASA TP-2015-218765, Appendix C (density: sea level, slug/ft^3)."""

FLAP = {"c": 0.6, "x_beta": 0.0125, "r_beta2": 0.00625}
"""Flap of the 3-DOF variant: hinge at ``c b`` aft of mid-chord, inertia per section mass."""

K_DEFAULT = np.array([0.0, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0, 1.5, 2.0])
"""Default reduced-frequency grid (12 values, 0 to 2)."""


def theodorsen(k) -> np.ndarray:
    """Theodorsen's function ``C(k) = H1(k) / (H1(k) + i H0(k))`` (Hankel, 2nd kind).

    ``C(0) = 1``.

    >>> abs(complex(theodorsen(0.0)) - 1) < 1e-15
    True
    """
    k = np.atleast_1d(np.asarray(k, dtype=float))
    out = np.ones(k.shape, dtype=complex)
    nz = k > 0
    h1, h0 = hankel2(1, k[nz]), hankel2(0, k[nz])
    out[nz] = h1 / (h1 + 1j * h0)
    return out


def sears(k) -> np.ndarray:
    """Sears function ``S(k) = C(k) [J0(k) - i J1(k)] + i J1(k)`` (mid-chord phase).

    ``S(0) = 1``; the leading-edge-referenced function is ``S(k) exp(-ik)``.
    """
    k = np.atleast_1d(np.asarray(k, dtype=float))
    return theodorsen(k) * (jv(0, k) - 1j * jv(1, k)) + 1j * jv(1, k)


def section_Q(k, *, a: float, b: float, gust: bool = True) -> np.ndarray:
    """Generalized aerodynamic forces of the typical section at ``s_bar = i k``.

    Returns
    -------
    ndarray, shape (n_k, 2, 3) (or (n_k, 2, 2) without the gust column)
        Columns ``h``, ``alpha`` and, with ``gust``, the unit upward gust
        (phase at the leading edge).
    """
    k = np.atleast_1d(np.asarray(k, dtype=float))
    p = 1j * k
    C = theodorsen(k)
    tp = 2 * np.pi
    Q = np.empty((k.size, 2, 3 if gust else 2), dtype=complex)
    Q[:, 0, 0] = -tp * (p**2 + 2 * C * p)
    Q[:, 0, 1] = -tp * b * (p - a * p**2 + 2 * C + 2 * C * (0.5 - a) * p)
    Q[:, 1, 0] = tp * b * (a * p**2 + 2 * (a + 0.5) * C * p)
    Q[:, 1, 1] = tp * b**2 * (
        -(0.5 - a) * p - (1 / 8 + a**2) * p**2 + 2 * (a + 0.5) * C * (1 + (0.5 - a) * p)
    )
    if gust:
        S = sears(k) * np.exp(-1j * k)  # leading-edge reference
        Q[:, 0, 2] = -2 * tp * b * S
        Q[:, 1, 2] = 2 * tp * b**2 * (a + 0.5) * S
    return Q


def flap_coefficients(a: float, c: float) -> dict[int, float]:
    """Theodorsen's flap coefficients T1, T3, T4, T5, T7, T8, T9, T10, T11, T12, T13.

    NACA Report 496, with ``phi = arccos c`` and ``s = sqrt(1 - c^2)``; the hinge
    is at ``x = c b`` (mid-chord origin), the elastic axis at ``x = a b``.
    """
    if not -1.0 <= c <= 1.0:
        raise ValueError(f"flap hinge c must lie in [-1, 1] (semichords from mid-chord), got {c}")
    phi = np.arccos(c)
    s = np.sqrt(1.0 - c * c)
    T = {
        1: -s * (2 + c * c) / 3 + c * phi,
        3: -(1 / 8 + c * c) * phi**2 + c * s * phi * (7 + 2 * c * c) / 4
        - (1 - c * c) * (5 * c * c + 4) / 8,
        4: -phi + c * s,
        5: -(1 - c * c) - phi**2 + 2 * c * s * phi,
        7: -(1 / 8 + c * c) * phi + c * s * (7 + 2 * c * c) / 8,
        8: -s * (2 * c * c + 1) / 3 + c * phi,
        10: s + phi,
        11: phi * (1 - 2 * c) + s * (2 - c),
        12: s * (2 + c) - phi * (2 * c + 1),
    }
    T[9] = 0.5 * (s**3 / 3 + a * T[4])
    T[13] = 0.5 * (-T[7] - (c - a) * T[1])
    return T


def section_flap_Q(k, *, a: float, b: float, c: float) -> np.ndarray:
    """Generalized forces of the section with a trailing-edge flap at ``s_bar = i k``.

    Returns
    -------
    ndarray, shape (n_k, 3, 3)
        Rows ``h``, ``alpha``, hinge moment; columns ``h``, ``alpha``, ``beta``.
    """
    k = np.atleast_1d(np.asarray(k, dtype=float))
    p = 1j * k
    C = theodorsen(k)
    T = flap_coefficients(a, c)
    Q = np.zeros((k.size, 3, 3), dtype=complex)
    Q[:, :2, :2] = section_Q(k, a=a, b=b, gust=False)
    # circulatory downwash functional of the flap, and its lift / moment / hinge weights
    circ = C * (2 * T[10] + T[11] * p)
    lift_b = -b * T[4] * p - b * T[1] * p**2 + b * circ
    mom_b = b**2 * (
        -(T[4] + T[10]) + (-T[1] + T[8] + (c - a) * T[4] - T[11] / 2) * p
        + (T[7] + (c - a) * T[1]) * p**2
    ) + b**2 * (a + 0.5) * circ
    hinge_h = b * T[1] * p**2 - b * T[12] * C * p
    hinge_a = b**2 * ((2 * T[9] + T[1] - (a - 0.5) * T[4]) * p - 2 * T[13] * p**2) - (
        b**2 * T[12] * C * (1 + (0.5 - a) * p)
    )
    hinge_b = (b**2 / np.pi) * (-(T[5] - T[4] * T[10]) + T[4] * T[11] * p / 2 + T[3] * p**2) - (
        b**2 / (2 * np.pi)
    ) * T[12] * circ
    # F = q Q xi with q = rho U^2 / 2: the brackets above are per rho U^2
    Q[:, 0, 2] = -2 * lift_b
    Q[:, 1, 2] = 2 * mom_b
    Q[:, 2, 0] = 2 * hinge_h
    Q[:, 2, 1] = 2 * hinge_a
    Q[:, 2, 2] = 2 * hinge_b
    return Q


def structure(params: dict = PARAMS) -> Structure:
    """Mass and stiffness per unit span of the section."""
    b, rho = params["b"], params["rho"]
    m = params["mu"] * np.pi * rho * b**2
    S = m * params["x_alpha"] * b
    I_a = m * params["r_alpha2"] * b**2
    M = np.array([[m, S], [S, I_a]])
    K = np.diag([m * params["omega_h"] ** 2, I_a * params["omega_alpha"] ** 2])
    return Structure(M=M, K=K)


def load(k=K_DEFAULT, *, gust: bool = True, params: dict = PARAMS) -> Problem:
    """The typical section of NASA TP-2015-218765 on the reduced frequencies ``k``."""
    k = np.asarray(k, dtype=float)
    Q = section_Q(k, a=params["a"], b=params["b"], gust=gust)
    aero = AeroData(
        k=k, Q=Q, b=params["b"], mach=0.0, n_s=2, n_g=1 if gust else 0,
        row_labels=("h", "alpha"),
        col_labels=("h", "alpha", "gust") if gust else ("h", "alpha"),
        units="ft,slug,s",
    )
    return Problem(
        aero=aero, structure=structure(params), rho=params["rho"],
        velocities=np.linspace(20.0, 400.0, 77), name="typical_section",
        description=__doc__.strip().splitlines()[0], constraints=Constraints(),
    )


def structure_flap(params: dict = PARAMS, flap: dict = FLAP) -> Structure:
    """Structure of the 3-DOF section: ``M``, ``K`` of (h, alpha), and the flap's
    coupling mass ``Msc`` and hinge inertia ``Mcc`` (Eq. 2-3)."""
    base = structure(params)
    b = params["b"]
    m = base.M[0, 0]
    S_b = m * flap["x_beta"] * b
    I_b = m * flap["r_beta2"] * b**2
    Msc = np.array([[S_b], [I_b + b * (flap["c"] - params["a"]) * S_b]])
    return Structure(M=base.M, K=base.K, Msc=Msc, Mcc=np.array([[I_b]]))


def load_flap(k=K_DEFAULT, *, params: dict = PARAMS, flap: dict = FLAP) -> Problem:
    """The 3-DOF typical section: (h, alpha) structural, flap control column and hinge row."""
    k = np.asarray(k, dtype=float)
    Q = section_flap_Q(k, a=params["a"], b=params["b"], c=flap["c"])
    aero = AeroData(
        k=k, Q=Q, b=params["b"], mach=0.0, n_s=2, n_c=1, n_h=1,
        row_labels=("h", "alpha", "hinge"), col_labels=("h", "alpha", "beta"),
        units="ft,slug,s",
    )
    return Problem(
        aero=aero, structure=structure_flap(params, flap), rho=params["rho"],
        velocities=np.linspace(20.0, 400.0, 77), name="typical_section_flap",
        description="Typical section with a 20 % chord trailing-edge flap (Theodorsen).",
        constraints=Constraints(),
    )


def jones_approximation(data: AeroData, *, a: float = PARAMS["a"]):
    """The 2-DOF section's forces with Jones's C(s) in place of Theodorsen's, as an exact
    minimum-state model (two roots ``-0.0455, -0.3``).

    The circulatory forces are ``C(s) l w(s)^T`` with ``l = 4 pi [-1, b (a + 1/2)]`` and
    ``w(s) = c0 + c1 s``, ``c0 = [0, b]``, ``c1 = [1, b (1/2 - a)]``; with
    ``s^2 / (s + beta) = s - beta s / (s + beta)``,
    ``C_J(s) w(s) = c0 + (1 - sum a_q) c1 s - sum a_q (c0 - beta_q c1) s / (s + beta_q)``,
    so ``D[:, q] = -a_q l`` and ``E[q] = c0 - beta_q c1``; the non-circulatory terms
    give A1 and A2. ``data`` supplies k, b and the weights of the reported errors.

    Returns
    -------
    msopt.fit.FitResult
        ``method = "analytic"``.
    """
    from msopt.approximation import finish_result
    from msopt.fit._common import prepare

    if data.n_cols != 2:
        raise ValueError("jones_approximation needs the 2-DOF table without the gust column")
    b = data.b
    tp = 2 * np.pi
    lv = 2 * tp * np.array([-1.0, b * (a + 0.5)])
    c0 = np.array([0.0, b])
    c1 = np.array([1.0, b * (0.5 - a)])
    A0 = np.outer(lv, c0)
    A1 = np.outer(lv, c1) * (1 - sum(q[0] for q in JONES))
    A1 = A1 + np.array([[0.0, -tp * b], [0.0, -tp * b**2 * (0.5 - a)]])
    A2 = np.array([[-tp, tp * b * a], [tp * b * a, -tp * b**2 * (1 / 8 + a**2)]])
    D = np.column_stack([-aq * lv for aq, _ in JONES])
    E = np.vstack([c0 - beta * c1 for _, beta in JONES])
    R = -np.array([beta for _, beta in JONES])
    table, W, wname = prepare(data, Constraints(k0=False, gust_a2_zero=False), "normalized")
    return finish_result(
        data=data, table=table, W=W, weighting=wname, A0=A0, A1=A1, A2=A2, D=D, E=E, R=R,
        roots=R, method="analytic", history=[], success=True,
        message="R. T. Jones's C(s) in Theodorsen's section forces (exact)", nit=0, time_s=0.0,
    )
