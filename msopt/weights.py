"""Data weights ``W[n_k, n_rows, n_cols]`` of the fit (Karpel 1990, Eq. 26-32).

The fit minimises the weighted total error of Eq. 30,

.. math::

    \\epsilon_t = \\sqrt{\\sum_{i,j,\\ell}
        \\left(|\\tilde Q_{ij}(ik_\\ell) - Q_{ij}(ik_\\ell)|\\, W_{ij\\ell}\\right)^2 },

so one weight applies to both the real and the imaginary residual of a term.
"""

from __future__ import annotations

import numpy as np

from ._options import real_number
from .aero import AeroData

__all__ = [
    "uniform_weights", "normalized_weights", "check_weights", "make_weights", "weighted_magnitudes",
    "PhysicalWeighting", "physical_weights", "static_control_law", "dryden_psd",
    "default_gust_scale_length",
]


def uniform_weights(data: AeroData) -> np.ndarray:
    """All weights equal to 1 (no weighting).

    Parameters
    ----------
    data : AeroData
        The table; gives the shape.

    Returns
    -------
    ndarray, shape (n_k, n_rows, n_cols)
        Ones.
    """
    _check_data(data)
    return np.ones(data.Q.shape)


def _check_data(data) -> None:
    if not isinstance(data, AeroData):
        raise TypeError(f"data must be an AeroData, got {type(data).__name__}")


def normalized_weights(data: AeroData) -> np.ndarray:
    """Normalization weighting, Eq. 31.

    .. math::

        W_{ij\\ell} = 1 / \\max\\left(\\max_\\ell |Q_{ij}(ik_\\ell)|,\\ 1\\right)

    Makes the fit independent of how the modes are scaled (for terms whose
    largest magnitude exceeds 1).

    Parameters
    ----------
    data : AeroData
        The table; ``Q`` has shape (n_k, n_rows, n_cols).

    Returns
    -------
    ndarray, shape (n_k, n_rows, n_cols)
    """
    _check_data(data)
    peak = np.abs(data.Q).max(axis=0)
    w = 1.0 / np.maximum(peak, 1.0)
    return np.broadcast_to(w, data.Q.shape).copy()


def check_weights(data: AeroData, W) -> np.ndarray:
    """Validate a weight array against ``data``.

    Parameters
    ----------
    data : AeroData
        The table the weights are for; gives the shape and the row and column labels
        of the error messages.
    W : array_like, shape (n_k, n_rows, n_cols)
        The weights (Eq. 30), one per term and tabulated k.

    Returns
    -------
    ndarray, shape (n_k, n_rows, n_cols)
        ``W`` as a float array.

    Raises
    ------
    ValueError
        Wrong shape, non-finite or negative entries, or a row or column whose
        weights are all zero (which makes the least-squares equations Eq. 26 or
        Eq. 28 singular).
    """
    from .aero import _floats

    W = _floats("weights", W)
    if W.shape != data.Q.shape:
        raise ValueError(
            f"weights must have shape (n_k, n_rows, n_cols) = {data.Q.shape}, got {W.shape}"
        )
    bad = ~np.isfinite(W)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(f"weights have a non-finite value at index {idx}: {W[idx].item()!r}")
    if (W < 0).any():
        idx = tuple(int(i) for i in np.argwhere(W < 0)[0])
        raise ValueError(f"weights must be non-negative; W{list(idx)} = {W[idx].item()!r}")
    col = W.max(axis=(0, 1))
    if (col == 0).any():
        j = int(np.argmax(col == 0))
        raise ValueError(
            f"all weights of column {j} ({data.col_labels[j]!r}) are zero: the least-squares "
            f"equations for E (Eq. 26) are singular. Give the column a small weight (the paper "
            f"replaces zero control gains by 0.001) or drop the column from the table"
        )
    row = W.max(axis=(0, 2))
    if (row == 0).any():
        i = int(np.argmax(row == 0))
        raise ValueError(
            f"all weights of row {i} ({data.row_labels[i]!r}) are zero: the least-squares "
            f"equations for D (Eq. 28) are singular. Give the row a small weight or drop it"
        )
    return W


def make_weights(data: AeroData, weighting) -> tuple[np.ndarray, str]:
    """Weights from a name (``"none"``, ``"normalized"``), a :class:`PhysicalWeighting`
    or an array.

    Parameters
    ----------
    data : AeroData
        The table to weight.
    weighting : {"none", "normalized"}, PhysicalWeighting or array_like
        ``"none"`` (:func:`uniform_weights`) or ``"normalized"`` (Eq. 31,
        :func:`normalized_weights`), in any case; a :class:`PhysicalWeighting`
        (Eq. 33-49, :func:`physical_weights`); or user weights of shape
        (n_k, n_rows, n_cols).

    Returns
    -------
    W : ndarray, shape (n_k, n_rows, n_cols)
    name : str
        ``"none"``, ``"normalized"``, ``"physical"``, ``"mixed"`` (physical weights
        with some blocks normalized, :attr:`PhysicalWeighting.normalize_missing`) or
        ``"user"``.

    Raises
    ------
    ValueError
        An unknown name, the errors of :func:`physical_weights`, or weights that
        fail :func:`check_weights`.
    """
    if isinstance(weighting, PhysicalWeighting):
        name = "mixed" if "normalized" in weighting.blocks(data).values() else "physical"
        return check_weights(data, weighting.weights(data)), name
    if isinstance(weighting, str):
        key = weighting.lower()
        if key == "none":
            return check_weights(data, uniform_weights(data)), "none"
        if key == "normalized":
            return check_weights(data, normalized_weights(data)), "normalized"
        raise ValueError(
            f"weighting = {weighting!r} is not known; use 'none', 'normalized' or an array "
            f"of shape {data.Q.shape}"
        )
    return check_weights(data, weighting), "user"


def weighted_magnitudes(data: AeroData, W) -> np.ndarray:
    """Weighted magnitudes of the tabulated terms, Eq. 32: ``Qbar = W |Q|``.

    Parameters
    ----------
    data : AeroData
        The table; ``Q`` has shape (n_k, n_rows, n_cols).
    W : array_like, shape (n_k, n_rows, n_cols)
        The weights (not validated; any array that broadcasts against ``Q``).

    Returns
    -------
    ndarray, shape (n_k, n_rows, n_cols)
        ``W |Q|``, real.
    """
    return np.asarray(W) * np.abs(data.Q)


# ---- physical weighting (Eq. 33-49) ---------------------------------------------------

_UNIT_LENGTH_PER_FT = {"in": 12.0, "ft": 1.0, "m": 0.3048, "si": 0.3048, "mm": 304.8}


def dryden_psd(k, *, V: float, b: float, scale_length: float, intensity: float = 1.0):
    """Dryden vertical-gust PSD at the reduced frequencies k (per rad/s).

    .. math::

        \\Phi_w(\\omega) = \\sigma^2 \\frac{L}{\\pi V}
            \\frac{1 + 3 (L \\omega / V)^2}{\\left(1 + (L \\omega / V)^2\\right)^2},
        \\qquad \\omega = k V / b

    Parameters
    ----------
    k : array_like, shape (n,)
        Reduced frequencies (for a scalar k the result is a scalar).
    V : float
        True airspeed.
    b : float
        Reference semichord (length unit of ``scale_length``).
    scale_length : float
        Dryden scale length L, in the data's length unit
        (:func:`default_gust_scale_length`).
    intensity : float
        Gust intensity sigma (RMS vertical gust velocity).

    Returns
    -------
    ndarray, shape (n,)
        ``Phi_w(omega)`` at ``omega = k V / b``.
    """
    x = np.asarray(k, dtype=float) * scale_length / b
    return intensity**2 * scale_length / (np.pi * V) * (1 + 3 * x**2) / (1 + x**2) ** 2


def default_gust_scale_length(units: str) -> float:
    """2500 ft (the Dryden scale length above 2000 ft, MIL-F-8785C) in the data's length unit.

    Parameters
    ----------
    units : str
        Unit system as in ``AeroData.units``: ``"SI"`` or comma-separated units whose
        first entry is the length unit, one of ``in``, ``ft``, ``m``, ``mm`` (any case).

    Returns
    -------
    float
        2500 ft in that length unit (e.g. 30000.0 for ``"in,lbf,s"``, 762.0 for SI).

    Raises
    ------
    ValueError
        When the units string names no known length unit (give ``scale_length``).
    """
    key = units.split(",")[0].strip().lower() if units else ""
    if key not in _UNIT_LENGTH_PER_FT:
        raise ValueError(
            f"cannot tell the length unit from units = {units!r}; give the gust "
            f"scale_length in the data's length unit"
        )
    return 2500.0 * _UNIT_LENGTH_PER_FT[key]


FLOOR = 1e-3
"""Default :attr:`PhysicalWeighting.floor` (smallest peak weighted magnitude of a term)."""

ZERO_TERM = 1e-6
"""A term whose largest magnitude over k is at most this fraction of both its row's
largest term in the structural columns and its column's largest in the structural rows
is a zero of the table: the symmetric and antisymmetric modes of a full-span model
couple to round-off or to the aerodynamic method's noise (the transport's doublet
lattice: at most 2.4e-8 of those scales, its smallest genuine term 8e-4; every other
bundled table's smallest term is above 6e-3). Its physical weight (Eq. 35) is noise as
well: see :attr:`PhysicalWeighting.floor` for the weight it gets instead."""


class PhysicalWeighting:
    """Physical weighting of Karpel (1990), Eq. 33-49, at a nominal stable condition.

    Parameters
    ----------
    structure : msopt.aero.Structure
        ``M, B, K`` (and ``Msc``, ``Mcc`` with control columns / hinge rows).
    rho, V : float
        Nominal density and speed (the paper: V = 5400 in/s, q = 1.39 psi).
    flight : msopt.ase.FlightCondition, optional
        The nominal condition as one value, instead of ``rho`` and ``V``.
    sensors : array_like, shape (n_sensors, n_s), optional
        Sensor mode shapes ``Psi_m`` (displacement shapes; put the measurement type in
        the control law) for the Q_sc weights (Eq. 39).
    control_law : callable, optional
        ``T(s)`` for complex ``s`` (rad/s), shape (n_c, n_sensors): sensors, control law
        and actuators from sensed displacement to actuator output (Eq. 17). See
        :func:`static_control_law`.
    gust_points : array_like, shape (n_g, n_s), optional
        Mode shapes ``Psi_z`` of the response point of each gust column (Eq. 41-42).
    scale_length : float, optional
        Dryden scale length L in the data's length unit (default 2500 ft converted).
    intensity : float
        Gust intensity (cancels in the normalisation).
    floor : float
        Smallest peak weighted magnitude of a term, ``0 <= floor < 1`` (default 1e-3):
        after Eq. 36-49, every term whose row and column carry weight gets at least
        ``floor / max_l |Q_ij(ik_l)|``, so ``max_l Wbar |Q|`` of each term is at least
        ``floor``. Physical weights span many decades (eight on the roll wing);
        terms they make negligible leave their coefficients A0-A2 undetermined by the
        data, which then drift to 1e4 and stall the joint NLP. The floor keeps those
        terms as a faint normalization weighting (Eq. 31), below the 0.1 level the
        paper counts as important (Fig. 4), so each group's largest weighted term
        stays 1 and a rescaled mode still gives the same weighted terms.

        The rule that keeps the paper's weights where they are defined: a term that is
        a zero of the table (:data:`ZERO_TERM`; the coupling of the symmetric and
        antisymmetric modes of a full-span model) has noise for its physical weight
        too (``C^-1`` does not couple the two families either), so Eq. 35 is not
        defined for it. It gets ``max(floor, FLOOR) / scale_ij``, ``scale_ij`` the
        smaller of its row's largest term in the structural columns and its column's
        largest in the structural rows, whatever the floor: its noise is weighted by
        less than 1e-6 (nothing to chase) and its fitted term is held to the scale of
        its row and column (with the physical weight alone its A0-A2 are free: A2
        reached 1e10 on the transport, ALS at m = 4, and ``M - (rho b^2/2) A2`` was
        singular; with ``floor / max_l |Q_ij|`` the noise got weights up to 1e16 and
        the fit chased it). Every other term keeps Eq. 35-49 raised to the floor;
        ``floor=0`` is the paper's weighting as published on all of them. A table
        without zero terms (a cantilever) is weighted as without the rule.
    normalize_missing : bool
        Mixed weighting: a block whose inputs are not given gets the normalization
        weights of Eq. 31 instead of an error (control columns without ``sensors`` and
        ``control_law``, gust columns without ``gust_points``, hinge-moment rows without
        ``Msc`` and ``Mcc``); the structural block is always weighted physically.
        One scale for the blocks: each block but the structural one (control columns,
        gust columns, hinge rows; physical or normalized) is then scaled by one factor
        so that its RMS weighted magnitude ``W |Q|`` over k and its terms equals the
        structural block's. The paper's normalisation (the largest term of each
        physical group is 1, Eq. 36-49) gives the groups no common scale once some are
        normalized, since every term of a normalized block peaks near 1 and only one of
        a physical group does: on the transport (Eq. 36 over every term) the normalized
        control and gust columns held 80 % of the weighted sum of squares, the hinge
        rows 17 %, the structural block 2.5 % (its elastic terms 0.04 %), and the
        flutter error rose to -0.178 % at m = 8 (-0.153 % with the rigid-body
        normaliser alone); with one RMS it stays within 0.075 % at m = 6 ... 12. The weights within
        each block are unchanged (the floor, too, is relative to its block's scale).
        :meth:`blocks` says which block got which weights.

    Notes
    -----
    With ``C(ik) = -M k^2 V^2/b^2 + i B k V/b + K - q Q_ss(ik)`` (Eq. 33):

    * ``Wbar_ss,ij = |C^-1|_ji`` (Eq. 35), normalised so that the largest
      ``Wbar |Q_ss|`` is 1 (Eq. 36);
    * ``Wbar_sc = q |T Psi_m C^-1|^T`` (Eq. 39), normalised likewise (Eq. 40);
    * ``Wbar_sg = |k^2 q V / b^2 Psi_z C^-1|^T sqrt(Phi_w)`` (Eq. 42-43, Dryden PSD);
    * hinge rows: ``Wbar_cs = q |C^-1 (q Q_sc + k^2 V^2/b^2 M_sc)|^T / |T_c,ii|``,
      ``Wbar_cc,ij = q / |T_c,ii|``, ``Wbar_cg,ij = (q/V) sqrt(Phi_w,j) / |T_c,ii|`` with
      ``T_c,ii`` of Eq. 44, and one normaliser for the three (Eq. 46-49).

    **The rigid-body normaliser** (the rule that keeps the paper's weights where they are
    defined, on a free-free table, ``AeroData.rigid_modes``). ``C(ik)`` of a rigid-body
    freedom vanishes as k -> 0 (no stiffness; ``C(0)`` is singular), so Eq. 35 weights
    its rows and columns like ``1/k`` to ``1/k^2`` at the smallest tabulated k: their
    largest ``Wbar |Q|`` is set by where the table happens to start (the transport's
    k = 0.001 point carries 98 % of its structural block's weighted sum of squares), and
    the paper's normaliser (Eq. 36: the largest term is 1) scales every elastic term by
    that choice (dropping the transport's k = 0.001 point scales them by 4.2). Each
    physical group is therefore normalised by its largest ``Wbar |Q|`` outside the
    rigid-body rows and columns, whose weights are defined at every k, and the terms of
    the rigid-body rows and columns keep their Eq. 35-48 weights capped at
    ``Wbar |Q| <= 1`` (the level of Eq. 31) where the singularity lifts them above the
    group's largest: near k = 0 their value and slope are held by the rigid-body
    constraints anyway. The weights of the elastic terms are the paper's up to one factor
    per group and do not depend on the table's smallest k. A table without rigid-body
    modes (a cantilever) is weighted exactly as published; so is a free-free one whose
    largest term is elastic already (the fighter).

    A control column whose gains are all zero has all-zero weights (Eq. 26 singular):
    this raises; the paper replaces zero gains by 0.001 for the weighting, which
    :func:`static_control_law` does when asked (``min_gain``).
    """

    def __init__(self, structure, *, rho: float | None = None, V: float | None = None,
                 flight=None, sensors=None, control_law=None, gust_points=None,
                 scale_length: float | None = None, intensity: float = 1.0,
                 floor: float = FLOOR, normalize_missing: bool = False):
        if flight is not None:
            if rho is not None or V is not None:
                raise ValueError("physical weighting: give flight or rho and V, not both")
            rho, V = flight.rho, flight.V
        if rho is None or V is None:
            raise ValueError("physical weighting needs the nominal condition: rho and V (or "
                             "flight)")
        for name, v in (("rho", rho), ("V", V), ("intensity", intensity)) + (
                (("scale_length", scale_length),) if scale_length is not None else ()):
            if not (np.isfinite(real_number(name, v, finite=False)) and v > 0):
                raise ValueError(f"physical weighting: {name} must be positive, got {v!r}")
        if not (np.isfinite(real_number("floor", floor, finite=False)) and 0 <= floor < 1):
            raise ValueError(f"physical weighting: floor must be in [0, 1), got {floor!r}")
        if not isinstance(normalize_missing, bool):
            raise TypeError(f"physical weighting: normalize_missing must be True or False, "
                            f"got {normalize_missing!r}")
        self.floor = float(floor)
        self.normalize_missing = normalize_missing
        self.structure = structure
        self.rho, self.V = float(rho), float(V)
        self.sensors = None if sensors is None else np.atleast_2d(np.asarray(sensors, float))
        self.control_law = control_law
        self.gust_points = (None if gust_points is None
                            else np.atleast_2d(np.asarray(gust_points, dtype=float)))
        self.scale_length = scale_length
        self.intensity = float(intensity)

    def _key(self):
        """The settings the weights depend on (a changed attribute is a new key)."""
        sens = None if self.sensors is None else self.sensors.tobytes()
        gp = None if self.gust_points is None else self.gust_points.tobytes()
        return (id(self.structure), self.rho, self.V, sens, id(self.control_law), gp,
                self.scale_length, self.intensity, self.floor, self.normalize_missing)

    def blocks(self, data: AeroData) -> dict[str, str]:
        """Which weights each block of ``data`` gets: ``"physical"`` or
        ``"normalized"`` (with ``normalize_missing``, for a block whose inputs are not
        given).

        Parameters
        ----------
        data : AeroData
            The table to weight.

        Returns
        -------
        dict of str to str
            Keys ``"structure"`` (Q_ss), and where the table has them ``"controls"``
            (Q_sc), ``"gusts"`` (Q_sg), ``"hinge rows"`` (Q_cs, Q_cc, Q_cg).
        """
        return {name: ("physical" if given else "normalized")
                for name, given in _block_inputs(data, self).items()}

    def weights(self, data: AeroData) -> np.ndarray:
        """The weight array ``W[n_k, n_rows, n_cols]`` for ``data`` (computed once per
        table and settings: a build, its fits and a comparison sweep share it).

        Parameters
        ----------
        data : AeroData
            The table (its partition, k, b and the structure's modes must agree).

        Returns
        -------
        ndarray, shape (n_k, n_rows, n_cols)
            A read-only array.
        """
        cache = getattr(self, "_cache", None)
        key = self._key()
        if cache is not None and cache[0] is data and cache[1] == key:
            return cache[2]
        W = physical_weights(data, self)
        W.setflags(write=False)
        self._cache = (data, key, W)
        return W


def nominal_speed_warning(pw: PhysicalWeighting, flutter_speed: float | None) -> str | None:
    """Why the nominal speed of physical weights is a poor one, or None.

    The paper takes the weights at a stable condition near flutter (Eq. 33: ``C(ik)``
    must be invertible, and the weights emphasize what matters near the instability).
    At or above the first flutter speed the weights describe an unstable system.

    Parameters
    ----------
    pw : PhysicalWeighting
        The weights and their nominal speed ``pw.V``.
    flutter_speed : float or None
        The first flutter speed of the table (p-k) at the weights' density, in the same
        units; None when there is none in the sweep (nothing is said then).

    Returns
    -------
    str or None
        The warning's text, naming both speeds and a remedy.
    """
    if flutter_speed is None or pw.V < flutter_speed:
        return None
    return (f"physical weighting: the nominal speed {pw.V:g} is at or above the first p-k "
            f"flutter speed {flutter_speed:g}; the weights describe an unstable system "
            f"(Eq. 33). Take a stable speed near flutter, e.g. --weight-velocity "
            f"{0.9 * flutter_speed:.4g}")


def static_control_law(gains, *, actuators=(), sensor_kinds=(), min_gain: float | None = None):
    """``T(s) = diag(actuator_j(s)) G diag(s^n_i)`` for a static gain matrix ``G``.

    Parameters
    ----------
    gains : array_like, shape (n_c, n_sensors)
    actuators : sequence of msopt.ase.Actuator, optional
        One per control surface (default: ideal actuators, transfer 1).
    sensor_kinds : sequence of str
        "displacement" (n = 0), "velocity" (1) or "acceleration" (2) per sensor.
    min_gain : float, optional
        Replace zero gains by this value (the paper's 0.001), so that no control column
        is left weightless; the replacement is explicit, never automatic.
    """
    G = np.atleast_2d(np.asarray(gains, dtype=float)).copy()
    if min_gain is not None:
        G[G == 0.0] = float(min_gain)
    order = {"displacement": 0, "velocity": 1, "acceleration": 2}
    kinds = list(sensor_kinds) or ["displacement"] * G.shape[1]
    if len(kinds) != G.shape[1]:
        raise ValueError(f"sensor_kinds has {len(kinds)} entries, gains {G.shape[1]} columns")
    n = np.array([order[k] for k in kinds])
    acts = list(actuators)
    if acts and len(acts) != G.shape[0]:
        raise ValueError(f"need {G.shape[0]} actuators, got {len(acts)}")

    def T(s):
        a = np.array([act.a0 / (s**3 + act.a2 * s**2 + act.a1 * s + act.a0) for act in acts]
                     ) if acts else np.ones(G.shape[0])
        return a[:, None] * G * (s ** n)[None, :]

    return T


def _block_inputs(data: AeroData, pw: PhysicalWeighting) -> dict[str, bool]:
    """Whether the inputs of each block's physical weights are given (Eq. 39, 42, 44)."""
    s = pw.structure
    out = {"structure": True}
    if data.n_c:
        out["controls"] = pw.control_law is not None and pw.sensors is not None
    if data.n_g:
        out["gusts"] = pw.gust_points is not None
    if data.n_h:
        out["hinge rows"] = s is not None and s.Msc is not None and s.Mcc is not None
    return out


def _check_physical_inputs(data: AeroData, pw: PhysicalWeighting) -> None:
    """Raise when ``pw`` lacks what the partition of ``data`` needs (Eq. 39, 42), unless
    the block is normalized instead (``normalize_missing``)."""
    s = pw.structure
    n_s, n_c, n_g = data.n_s, data.n_c, data.n_g
    if s is None or s.n_s != n_s:
        raise ValueError("physical weighting needs the structure (M, K) of the table's modes")
    given = _block_inputs(data, pw)
    hint = ("; or weighting 'mixed' (normalize_missing=True) normalizes the blocks whose "
            "inputs are not given")
    if not pw.normalize_missing:
        if n_c and (s.Msc is None or s.Mcc is None) and data.n_h:
            raise ValueError("physical weighting of hinge-moment rows needs Msc and Mcc "
                             "(Eq. 44)" + hint)
        if n_c and s.Msc is None:
            raise ValueError("physical weighting of control columns needs Msc" + hint)
        if n_c and not given["controls"]:
            raise ValueError("physical weighting of control columns needs sensors (Psi_m) "
                             "and a control law T(s) (Eq. 39)" + hint)
        if n_g and not given["gusts"]:
            raise ValueError("physical weighting of gust columns needs gust_points (Psi_z, "
                             "one row per gust column; Eq. 42)" + hint)
    if n_g and given["gusts"] and pw.gust_points.shape != (n_g, n_s):
        raise ValueError(f"gust_points must have shape ({n_g}, {n_s}), got "
                         f"{pw.gust_points.shape}")


def _invert_C(C: np.ndarray, k: float, M: np.ndarray) -> np.ndarray:
    """``C(ik)^-1`` (Eq. 33); the pseudo-inverse, with a RuntimeWarning, for a singular
    ``C(0)``; a singular ``C(ik)`` at k > 0 raises. Both are judged and taken in the
    coordinates normalized by the generalized masses (``C_ij / sqrt(M_ii M_jj)``), so
    that neither depends on the units or on the scaling of the modes."""
    d = np.sqrt(np.diag(M))
    dd = np.outer(d, d)
    C = C / dd
    if np.linalg.cond(C) > 1e12:
        if k > 0:
            raise ValueError(f"C(ik) is singular at k = {k:g}: the nominal condition must "
                             f"be stable and away from divergence (Eq. 33)")
        # rigid-body modes without aerodynamic stiffness make C(0) singular
        import warnings

        # stacklevel: the caller of physical_weights
        warnings.warn(
            "C(0) is singular (rigid-body modes): physical weights at k = 0 use its "
            "pseudo-inverse, so the rigid-body directions get no k = 0 weight from Eq. 35",
            RuntimeWarning, stacklevel=4)
        return np.linalg.pinv(C) / dd
    return np.linalg.inv(C) / dd


def _structure_row_weights(data: AeroData, pw: PhysicalWeighting, q: float, L: float,
                           W: np.ndarray, given: dict[str, bool]) -> list[np.ndarray]:
    """Fill the structural rows of ``W`` before normalization: Eq. 35 (Q_ss), Eq. 39
    (Q_sc) and Eq. 42 (Q_sg); return ``C(ik)^-1`` (Eq. 33) for each tabulated k."""
    s = pw.structure
    b, V = data.b, pw.V
    part = data.partition
    s_, c_, g_ = part.s, part.c, part.g
    Cinv = []
    for ell, k in enumerate(data.k):
        w = k * V / b
        C = -s.M * w**2 + 1j * s.B * w + s.K - q * data.Q[ell, s_, s_]
        Ci = _invert_C(C, k, s.M)
        Cinv.append(Ci)
        W[ell, s_, s_] = np.abs(Ci).T  # Eq. 35
        if given.get("controls"):
            T = np.asarray(pw.control_law(1j * w), dtype=complex)
            W[ell, s_, c_] = q * np.abs(T @ pw.sensors @ Ci).T  # Eq. 39
        if given.get("gusts"):
            phi = dryden_psd(k, V=V, b=b, scale_length=L, intensity=pw.intensity)
            W[ell, s_, g_] = np.abs(k**2 * q * V / b**2 * pw.gust_points @ Ci).T * np.sqrt(phi)
    return Cinv


def _rigid_mask(data: AeroData) -> np.ndarray:
    """``(n_rows, n_cols)`` mask of the terms in a rigid-body row or column of the
    structural partition (the rigid-body normaliser rule, :class:`PhysicalWeighting`)."""
    rigid = np.zeros(data.n_rows, dtype=bool)
    rigid[list(data.rigid_modes)] = True
    rigid_col = np.zeros(data.n_cols, dtype=bool)
    rigid_col[list(data.rigid_modes)] = True
    return rigid[:, None] | rigid_col[None, :]


def _normalize_group(W: np.ndarray, absQ: np.ndarray, rigid: np.ndarray, rows, cols) -> float:
    """Scale one physically weighted group of ``W`` in place so that its largest
    ``W |Q|`` outside the rigid-body rows and columns is 1, those of the rigid-body rows
    and columns capped at 1 (the rigid-body normaliser rule of :class:`PhysicalWeighting`;
    the paper's Eq. 36, 40, 43, 49 when the table has no rigid-body modes). Returns the
    group's normaliser (0 when its weights are all zero)."""
    block = W[:, rows, cols]
    mag = absQ[:, rows, cols] * block
    r = rigid[rows, cols]
    well = mag[:, ~r]
    top = well.max() if well.size and well.max() > 0 else mag.max(initial=0.0)
    if top <= 0:
        return 0.0
    block = block / top
    if r.any():  # W |Q| <= 1 on the rigid-body rows and columns
        a = absQ[:, rows, cols]
        cap = np.where(a > 0, 1.0 / np.where(a > 0, a, 1.0), np.inf)
        block = np.where(r[None, :, :], np.minimum(block, cap), block)
    W[:, rows, cols] = block
    return float(top)


def _normalize_structure_groups(data: AeroData, W: np.ndarray, absQ: np.ndarray,
                                given: dict[str, bool]) -> None:
    """Scale each physically weighted structural group of ``W`` in place so that its
    largest ``W |Q|`` is 1 (Eq. 36, 40, 43; with rigid-body modes the largest outside
    their rows and columns, the rigid-body normaliser rule of :class:`PhysicalWeighting`)."""
    part = data.partition
    s_, c_, g_ = part.s, part.c, part.g
    rigid = _rigid_mask(data)
    for sl_r, sl_c, name in ((s_, s_, "structure"), (s_, c_, "controls"),
                             (s_, g_, "gusts")):  # Eq. 36, 40, 43
        if W[:, sl_r, sl_c].size and given.get(name):
            if _normalize_group(W, absQ, rigid, sl_r, sl_c) <= 0:
                raise ValueError("physical weights of a group are all zero (zero gains or "
                                 "response points?)")


def _hinge_row_weights(data: AeroData, pw: PhysicalWeighting, q: float, L: float,
                       Cinv: list[np.ndarray], W: np.ndarray, absQ: np.ndarray) -> None:
    """Fill the hinge-moment rows of ``W`` in place: Eq. 44-48 for each k, then one
    normaliser for the three groups (Eq. 49)."""
    s = pw.structure
    n_s, n_c, n_g, n_h = data.n_s, data.n_c, data.n_g, data.n_h
    b, V = data.b, pw.V
    part = data.partition
    s_, c_, g_ = part.s, part.c, part.g
    Msc = s.Msc if n_c else np.zeros((n_s, 0))
    h_ = slice(n_s, n_s + n_h)
    for ell, k in enumerate(data.k):
        w = k * V / b
        Ci = Cinv[ell]
        X = Ci @ (q * data.Q[ell, s_, c_] + w**2 * Msc)  # (n_s, n_c), Eq. 37
        Tc = np.array([(q * data.Q[ell, n_s + i, s_] + w**2 * Msc[:, i]) @ X[:, i]
                       + q * data.Q[ell, n_s + i, n_s + i] + w**2 * s.Mcc[i, i]
                       for i in range(n_h)])  # Eq. 44
        aT = np.abs(Tc)
        if (aT == 0).any():
            raise ValueError(f"hinge moment T_c,ii vanishes at k = {k:g} (Eq. 44)")
        W[ell, h_, s_] = q * np.abs(X).T / aT[:, None]  # Eq. 46
        W[ell, h_, c_] = q / aT[:, None]  # Eq. 47
        if n_g:
            phi = dryden_psd(k, V=V, b=b, scale_length=L, intensity=pw.intensity)
            W[ell, h_, g_] = (q / V) * np.sqrt(phi) / aT[:, None]  # Eq. 48
    _normalize_group(W, absQ, _rigid_mask(data), h_, slice(None))  # Eq. 49: one normaliser


def _term_scale(data: AeroData, peak: np.ndarray) -> np.ndarray:
    """``scale_ij``: the smaller of row i's largest ``peak`` in the structural columns
    and column j's largest in the structural rows. On the structural block it is the
    block's own (the same as for the structural table alone); every term of the other
    blocks has a row and a column of modes to compare with (a gust column has no other
    column of its block)."""
    n_s = data.n_s
    row = peak[:, :n_s].max(axis=1)
    col = peak[:n_s, :].max(axis=0)
    return np.minimum(row[:, None], col[None, :])


def _apply_floor(data: AeroData, W: np.ndarray, absQ: np.ndarray, floor: float) -> np.ndarray:
    """Raise the weights of every term whose row and column carry weight: a term of the
    table to at least ``floor / max_l |Q_ij(ik_l)|``, a zero of the table
    (:data:`ZERO_TERM`) to at least ``max(floor, FLOOR) / scale_ij``
    (:func:`_term_scale`; see :attr:`PhysicalWeighting.floor`)."""
    peak = absQ.max(axis=0)
    scale = _term_scale(data, peak)
    live = ((W.max(axis=(0, 1)) > 0)[None, :] & (W.max(axis=(0, 2)) > 0)[:, None])
    # a zero term: floor / peak would weight its round-off by up to 1e16 and make the
    # fit chase it; its physical weight is round-off too, which leaves its A0-A2 free
    zero = peak <= ZERO_TERM * scale
    ref = np.where(zero, scale, peak)
    level = np.where(zero, max(floor, FLOOR), floor)
    lo = np.where(live & (ref > 0), level / np.where(ref > 0, ref, 1.0), 0.0)
    return np.maximum(W, lo[None, :, :])


def physical_weights(data: AeroData, pw: PhysicalWeighting) -> np.ndarray:
    """Physical weights, Eq. 33-49 (see :class:`PhysicalWeighting`).

    Parameters
    ----------
    data : AeroData
        The table to weight.
    pw : PhysicalWeighting
        The nominal condition, structure, sensors, control law and gust points.

    Returns
    -------
    ndarray, shape (n_k, n_rows, n_cols)
        The weights, each group normalized (Eq. 36, 40, 43, 49) and raised to
        ``pw.floor`` where the floor applies; with ``pw.normalize_missing`` the blocks
        without their inputs weighted by Eq. 31 (:meth:`PhysicalWeighting.blocks`).
        When ``C(0)`` is singular (rigid-body modes) its pseudo-inverse is used at
        k = 0, with a RuntimeWarning.

    Raises
    ------
    ValueError
        No structure or one with another number of modes; control columns without
        ``Msc``, sensors or a control law; gust columns without ``gust_points`` or
        with ones of the wrong shape, or no ``scale_length`` and units that name no
        known length unit; ``C(ik)`` singular at a k > 0 (Eq. 33); a group whose
        weights are all zero; a vanishing hinge moment ``T_c,ii`` (Eq. 44).
    """
    _check_physical_inputs(data, pw)
    q = 0.5 * pw.rho * pw.V**2
    L = pw.scale_length if pw.scale_length is not None else (
        default_gust_scale_length(data.units) if data.n_g else 1.0)
    W = np.zeros(data.Q.shape)
    given = _block_inputs(data, pw)
    Cinv = _structure_row_weights(data, pw, q, L, W, given)
    absQ = np.abs(data.Q)
    _normalize_structure_groups(data, W, absQ, given)
    if data.n_h and given["hinge rows"]:
        _hinge_row_weights(data, pw, q, L, Cinv, W, absQ)
    W = _apply_floor(data, W, absQ, pw.floor)  # see PhysicalWeighting.floor
    norm = normalized_weights(data)  # Eq. 31, the blocks without physical inputs
    blocks = _block_slices(data)
    for name, (rows, cols) in blocks.items():
        if name in given and not given[name]:
            W[:, rows, cols] = norm[:, rows, cols]
    if not all(given.values()):  # mixed: one scale for all blocks
        ref = _rms(W, absQ, *blocks["structure"])
        for name, (rows, cols) in blocks.items():
            rms = _rms(W, absQ, rows, cols)
            if name != "structure" and name in given and rms > 0:
                W[:, rows, cols] *= ref / rms
    return W


def _block_slices(data: AeroData) -> dict:
    """The (rows, cols) of each block of :meth:`PhysicalWeighting.blocks`."""
    part = data.partition
    return {"structure": (part.s, part.s), "controls": (part.s, part.c),
            "gusts": (part.s, part.g),
            "hinge rows": (slice(data.n_s, data.n_rows), slice(None))}


def _rms(W: np.ndarray, absQ: np.ndarray, rows, cols) -> float:
    """RMS of the weighted magnitudes ``W |Q|`` of one block over k and its terms."""
    b = W[:, rows, cols] * absQ[:, rows, cols]
    return float(np.sqrt(np.mean(b**2))) if b.size else 0.0
