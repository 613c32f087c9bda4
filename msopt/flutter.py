"""Flutter and divergence: the p-k method on the tabulated forces, and state-space sweeps.

p-k method (Hassig's form, as in Nastran's PK): at speed V and density rho, for each
mode branch find ``p`` with

.. math::

    \\left[M p^2 + \\left(B - \\frac{q b}{V} \\frac{Q_I(k)}{k}\\right) p
        + K - q Q_R(k)\\right] \\phi = 0, \\qquad k = \\frac{b\\, \\mathrm{Im}\\, p}{V},

iterating on k. ``Q(k)`` between tabulated k is a cubic spline of the real and of the
imaginary parts of every term (``interpolation="cubic"``, default; "linear" is the
other choice), beyond the highest tabulated k a straight line through the last two
points, and ``Q_I(k)/k`` at ``k -> 0`` is the spline's slope at the first point. On the
rigid-body columns of a free-free model the limits at k -> 0 are the kinematically
consistent ones of :func:`msopt.rigid.rigid_kinematics` in mass-normalized coordinates
(a k = 0 point is added when the table has none), so the flight-dynamics zero roots stay
at zero (:class:`msopt.interp.QInterpolator`).

Branches. Each branch starts from an in-vacuo mode (by frequency, rigid-body modes
first) and is followed by continuation in V, with internal steps of at most
``max_step`` (relative) between the requested speeds. At every speed the roots are
assigned to the branches *jointly* (a linear assignment that maximizes the mass-
weighted eigenvector correlation, MAC, with the previous speed's roots, with a small
distance term), so no two branches take one root and the result does not depend on
mode or eigenvalue order. Rigid-body branches start from the quasi-steady (k = 0)
roots at the first speed, the non-trivial ones first, named by their dominant rigid-body
coordinate (mass-weighted): plunge or pitch "short period" (or "short period
(aperiodic)" when it is real), lateral or yaw "Dutch roll" (or "yaw/sideslip
aperiodic"), roll "roll subsidence"; the remaining rigid branches sit on the neutral
zero roots (altitude, flight-path angle, lateral position, heading, roll angle) and are
named "<mode> (neutral)". The equations have no gravity, so there is no phugoid and no
spiral mode. Elastic branches carry the label of their in-vacuo mode's largest
coordinate, mass-weighted. Damping ``g = 2 Re p / Im p`` (structural-damping
convention), frequency ``Im p``.

A root is *neutral* when ``|Re p| <= neutral_tol * omega_ref`` with ``omega_ref`` the
larger of the highest in-vacuo frequency and ``V / b`` (default ``neutral_tol = 1e-6``):
the zero roots of a free-free model are neutral (damping 0), not unstable. Every
tolerance here is relative to the problem's own scales (frequencies, speeds, the
table's terms), so results do not depend on the units, nor on the scaling or sign of
the modes.

*Restrained* means the elastic modes alone: the rigid-body coordinates held at zero
(fixed attitude and position in the mean axes of the free modes), not a fuselage
clamped at a point, whose modes would differ.

A flutter point is an oscillatory branch whose damping crosses zero upwards, refined by a
root solve on that branch. With rigid-body modes it is *body-freedom flutter* when the
restrained aircraft, at the same density, has no unstable oscillatory root between
``V_f / 1.15`` and ``1.15 V_f`` (:data:`BFF_WINDOW`): the instability needs the
rigid-body freedom. Measured: the fighter flutters at 282.6 m/s (46 % of the flutter
mode's kinetic energy in plunge and pitch) while restrained it has no flutter from 50 to
450 m/s: body-freedom flutter; the transport flutters at 256.8 m/s (3 % rigid-body)
and restrained at 263.2 m/s, 2.5 % above: flutter of its elastic modes. The rigid-body
share (``rigid_share``) is reported beside it.
Divergence: without rigid-body modes, the smallest positive ``q`` with
``det(K - q Q_R(0)) = 0`` (static divergence, at any speed). With rigid-body modes,
(a) a real root of the free aircraft crossing zero inside the sweep ("free"), refined
by bisection, and (b) the static divergence of the restrained aircraft ("restrained",
above); ``det(K - q Q_R(0))`` of the free aircraft is zero at every ``q`` and says
nothing. A static or restrained divergence found beyond the sweep's speeds is reported
with ``in_sweep=False``.

State-space sweeps (the paper's Fig. 9): all eigenvalues of the ASE model (Eq. 11-12)
over a sweep of V at constant density, or of q at constant V, tracked by a linear
assignment between consecutive points (with internal steps as above); flutter where an
oscillatory root crosses ``Re = 0``, divergence where a real root does, both refined.
Roots unstable at the first point that are neutral within the tolerance do not count;
other unstable real roots (typically fit artefacts) are reported with their cause.
"""

from __future__ import annotations

import logging
import warnings
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.linalg import eig, eigh
from scipy.optimize import brentq, linear_sum_assignment

from ._options import real_number
from ._records import Record
from .aero import AeroData, Structure
from .approximation import FitResult, slope_at_zero
from .ase import ase_model, check_positive_definite
from .flight import FlightCondition, SpeedSweep
from .interp import QInterpolator
from .rigid import ANTISYMMETRIC_MOTIONS, motion_of, rigid_kinematics

__all__ = [
    "QInterpolator", "FlutterResult", "FlutterCrossing", "DivergencePoint", "FlutterError",
    "pk_flutter", "statespace_flutter", "divergence", "compare_flutter", "NEUTRAL_TOL",
    "BFF_WINDOW", "DIVERGENCE_KINDS",
]

log = logging.getLogger(__name__)

NEUTRAL_TOL = 1e-6
"""Default relative tolerance of neutral stability (see the module docstring)."""

MAX_STEP = 0.04
"""Default largest relative speed step of the internal continuation."""

BFF_WINDOW = 0.15
"""Relative half-width of the speed window around a free aircraft's flutter point in which
the restrained aircraft must be stable for the point to be called body-freedom flutter
(module docstring; the transport's restrained flutter lies 2.5 % from its free one)."""

DIVERGENCE_KINDS = {"static": "static", "free": "free aircraft, in the sweep",
                    "restrained": "restrained: rigid-body coordinates held (fixed attitude, "
                                  "mean axes)"}
"""How each :attr:`DivergencePoint.kind` reads in reports."""


def _restrained(data: AeroData, structure: Structure):
    """Table and structure of the restrained aircraft: the elastic modes alone, the
    rigid-body coordinates held at zero (fixed attitude and position in mean axes; not a
    clamped fuselage)."""
    e = list(data.elastic_modes)
    Q = np.asarray(data.Q)[:, e][:, :, e]
    d = AeroData(k=data.k, Q=Q, b=data.b, mach=data.mach,
                 row_labels=tuple(data.row_labels[i] for i in e),
                 col_labels=tuple(data.col_labels[i] for i in e), units=data.units)
    s = Structure(M=structure.M[np.ix_(e, e)], K=structure.K[np.ix_(e, e)],
                  B=structure.B[np.ix_(e, e)])
    return d, s


def divergence(data: AeroData, structure: Structure, rho: float, *,
               interpolation: str = "cubic") -> list[dict]:
    """Static divergence: positive real ``q`` with ``det(K - q Q_R(0)) = 0``.

    With rigid-body modes (``data.rigid_modes``) the aircraft is restrained: the
    criterion is applied to the elastic modes only, the rigid-body coordinates held at
    zero (fixed attitude and position in mean axes, not a clamped fuselage). For a free
    aircraft the determinant vanishes at every q; its divergence in flight is the
    "free" kind found by :func:`pk_flutter` inside the sweep.

    Parameters
    ----------
    data : AeroData
        The table; ``Q_R(0)`` is the real part of its structural block (n_s, n_s) at
        k = 0, interpolated (extrapolated when the table has no k = 0 point) as in
        :class:`msopt.interp.QInterpolator`.
    structure : Structure
        Its stiffness ``K`` (n_s, n_s); with rigid-body modes ``M``, ``K`` and ``B``
        are restricted to the elastic modes.
    rho : float
        Air density (units of the data), for the speed ``V = sqrt(2 q / rho)``.
    interpolation : {"cubic", "linear"}
        Interpolation of ``Q`` between the tabulated k (module docstring).

    Returns
    -------
    list of dict
        ``speed``, ``dynamic_pressure``, ``kind`` (``"static"``, or ``"restrained"``
        with rigid-body modes) and ``in_sweep = None`` (no sweep here), sorted by
        speed. Empty when there is no divergence, or when every structural mode is a
        rigid-body mode.

    Raises
    ------
    ValueError
        ``interpolation`` is not ``"cubic"`` or ``"linear"``.
    """
    kind = "static"
    if data.rigid_modes:
        if not data.elastic_modes:
            return []
        data, structure = _restrained(data, structure)
        kind = "restrained"
    Qi = QInterpolator(data, interpolation)
    dd = np.outer(*2 * [np.sqrt(np.diag(structure.M))])  # mass-normalized: well scaled
    w = eig(structure.K / dd, Qi.Q0_real / dd, right=False)  # for any scaling of the modes
    out = []
    for q in w:
        if np.isfinite(q) and abs(q.imag) <= 1e-9 * abs(q) and q.real > 0:
            q = float(q.real)
            out.append(DivergencePoint(speed=float(np.sqrt(2 * q / rho)),
                                       dynamic_pressure=q, kind=kind))
    return sorted(out, key=lambda r: r.speed)


@dataclass(frozen=True)
class FlutterCrossing(Record):
    """One flutter point: a branch whose damping crosses zero upwards.

    Parameters
    ----------
    speed : float
        Flutter speed (the data's units).
    dynamic_pressure : float
        ``q = rho V^2 / 2`` at the flutter point (the data's units).
    frequency_rad_s : float
        Frequency of the crossing, rad/s.
    frequency_hz : float
        The same in Hz.
    k : float
        Reduced frequency ``omega b / V``.
    branch : int
        Branch index (see :class:`FlutterResult`).
    branch_name : str
        The mode or flight-dynamics root the branch starts from.
    mechanism : str
        ``"flutter (modes a, b)"`` (the two coordinates with the largest mass-weighted
        share), or ``"body-freedom flutter (branch; modes a, b)"`` when the restrained
        aircraft is stable near the flutter speed (module docstring).
    rigid_share : float
        Share of the flutter mode's kinetic energy in rigid-body modes (0 for a
        cantilever).
    """

    speed: float
    dynamic_pressure: float
    frequency_rad_s: float
    frequency_hz: float
    k: float
    branch: int
    branch_name: str
    mechanism: str
    rigid_share: float = 0.0


@dataclass(frozen=True)
class DivergencePoint(Record):
    """A real root crossing zero (divergence; see the module docstring).

    Parameters
    ----------
    speed : float
        Divergence speed (the data's units).
    dynamic_pressure : float
        ``q = rho V^2 / 2`` there (the data's units).
    kind : str
        ``"static"`` (no rigid-body modes), ``"free"`` (a real root of the free aircraft
        crossing zero in the sweep) or ``"restrained"`` (static divergence with the
        rigid-body coordinates held: fixed attitude and position in mean axes, not a
        clamped fuselage).
    in_sweep : bool or None
        In a sweep's result: whether the speed lies within the sweep's speeds (always
        for ``"free"``; a static or restrained divergence beyond them is reported but
        is no point of the sweep). None from :func:`divergence`, which has no sweep.
    """

    speed: float
    dynamic_pressure: float
    kind: str
    in_sweep: bool | None = None


@dataclass(frozen=True)
class FlutterError(Record):
    """Percentage errors of a model's flutter point against a baseline,
    ``100 (model - baseline) / baseline`` (:func:`compare_flutter`).

    Parameters
    ----------
    dynamic_pressure_pct : float or None
        Error of the flutter dynamic pressure, percent; None without both points.
    speed_pct : float or None
        Error of the flutter speed, percent; None without both points.
    frequency_pct : float or None
        Error of the flutter frequency, percent; None without both points.
    """

    dynamic_pressure_pct: float | None
    speed_pct: float | None
    frequency_pct: float | None


@dataclass
class FlutterResult:
    """Damping and frequency of every branch over the sweep, and the crossings.

    Parameters
    ----------
    method : str
        ``"pk"`` or ``"statespace"``.
    velocities : ndarray, shape (n_v,)
        Airspeed at each requested point of the sweep.
    dynamic_pressures : ndarray, shape (n_v,)
        ``q = rho V^2 / 2`` at each requested point.
    damping : ndarray, shape (n_v, n_branch)
        p-k: ``g = 2 Re p / Im p``, for real roots ``+-inf`` by the sign of the real
        part, 0 when neutral; state space: ``Re lambda / |lambda|`` (damping ratio with
        sign reversed: positive is unstable).
    frequency : ndarray, shape (n_v, n_branch)
        ``|Im|`` of the roots (rad/s).
    roots : ndarray, shape (n_v, n_branch), complex
        p-k roots or state-space eigenvalues (upper half plane and real axis).
    flutter : list of FlutterCrossing
        ``speed, dynamic_pressure, frequency_rad_s, frequency_hz, k, branch,
        branch_name, mechanism, rigid_share`` sorted by speed (a constant-speed sweep:
        by dynamic pressure); p-k branch j starts from the j-th in-vacuo mode (rigid-body
        modes first, then by frequency), a state-space branch is the j-th root of the
        first point ordered by frequency.
    divergence : list of DivergencePoint
        ``speed, dynamic_pressure, kind`` sorted by speed (see the module docstring).
    units : str
        Unit system of the data, for reports.
    b : float
        Reference length of the reduced frequency (the table's ``b``).
    branch_names : tuple of str
        Name of each branch: the mode it starts from, or for rigid-body branches the
        flight-dynamics root (``"short period"``, ``"short period (aperiodic)"``,
        ``"Dutch roll"``, ``"yaw/sideslip aperiodic"``, ``"roll subsidence"``,
        ``"<mode> (neutral)"``; no gravity, so no phugoid or spiral); state space also
        ``"aerodynamic lag"``.
    neutral_tol : float
        Relative tolerance of neutral stability used.
    unstable_at_start : list of dict
        State space: roots unstable at the first point, with ``root``, ``branch``,
        ``kind`` and ``cause`` (a diagnosis and what to do).
    rigid_branches : tuple of int
        The branches that start from rigid-body modes.
    flutter_modes : list of ndarray
        The structural eigenvector (n_s, complex) of each flutter point, in the order of
        ``flutter``.
    neutral_abs_tol : ndarray, shape (n_v,), optional
        The absolute neutral-stability tolerance at each point (1/s): ``neutral_tol``
        times the larger of the highest in-vacuo frequency and ``V / b``.
    """

    method: str
    velocities: np.ndarray
    dynamic_pressures: np.ndarray
    damping: np.ndarray
    frequency: np.ndarray
    roots: np.ndarray
    flutter: list
    divergence: list
    units: str = ""
    b: float = 1.0
    branch_names: tuple = ()
    neutral_tol: float = NEUTRAL_TOL
    unstable_at_start: list = field(default_factory=list)
    rigid_branches: tuple = ()
    flutter_modes: list = field(default_factory=list, repr=False)
    neutral_abs_tol: np.ndarray | None = field(default=None, repr=False)

    @property
    def damping_ratio(self) -> np.ndarray:
        """Damping ratio ``zeta = -Re(root) / |root|`` of every branch (n_v, n_branch),
        one convention for both methods: positive is stable, 1 / -1 for a stable /
        unstable real root, 0 at a neutral root (``|Re| <= neutral_abs_tol``: the zero
        roots of a free-free model, whose round-off would otherwise read as +-1).
        ``damping`` keeps each method's own measure (p-k: the structural-damping-like
        ``g``, about ``-2 zeta`` for light damping; state space: ``-zeta``)."""
        r = np.asarray(self.roots, dtype=complex)
        a = np.abs(r)
        with np.errstate(invalid="ignore", divide="ignore"):
            z = np.where(a > 0, -r.real / np.where(a > 0, a, 1.0), 0.0)
        if self.neutral_abs_tol is not None:
            z[np.abs(r.real) <= np.asarray(self.neutral_abs_tol)[:, None]] = 0.0
        return z

    def first(self) -> FlutterCrossing | None:
        """The lowest-speed flutter point, or None."""
        return self.flutter[0] if self.flutter else None

    def summary(self) -> dict:
        """JSON-serialisable (``msopt flutter --json``)."""
        return {"method": self.method, "units": self.units,
                "flutter": [p.to_dict() for p in self.flutter],
                "divergence": [d.to_dict() for d in self.divergence],
                "branch_names": list(self.branch_names),
                "rigid_branches": [self.branch_names[j] for j in self.rigid_branches],
                "unstable_at_start": self.unstable_at_start}


def _point(V, q, omega, b, branch, name="", mechanism="flutter", rigid_share=0.0):
    return FlutterCrossing(speed=float(V), dynamic_pressure=float(q),
                           frequency_rad_s=float(omega), frequency_hz=float(omega / (2 * np.pi)),
                           k=float(omega * b / V), branch=int(branch), branch_name=name,
                           mechanism=mechanism, rigid_share=float(rigid_share))


def _check_inputs(data, structure, rho, velocities):
    """The speeds of a constant-density sweep, checked once (by :class:`SpeedSweep`)
    with the structure against the table."""
    if not isinstance(data, AeroData):
        raise TypeError(f"data must be an AeroData, got {type(data).__name__}")
    if structure is None:
        raise ValueError("flutter needs the structure (M, K): none given with the table")
    if not isinstance(structure, Structure):
        raise TypeError(f"structure must be a Structure, got {type(structure).__name__}")
    if rho is None:
        raise ValueError("flutter needs the air density rho: none given")
    sweep = SpeedSweep(rho, velocities)
    if structure.n_s != data.n_s:
        raise ValueError(f"structure has {structure.n_s} modes, the table n_s = {data.n_s}")
    check_positive_definite("M (generalized mass)", structure.M)
    return sweep.velocities.copy()


def _fine_grid(v: np.ndarray, max_step: float) -> tuple[np.ndarray, np.ndarray]:
    """Speeds with ratios of at most ``1 + max_step`` that contain ``v``; and the
    positions of ``v`` in them."""
    pts = [v[0]]
    where = [0]
    for a, b in zip(v[:-1], v[1:], strict=True):
        n = max(1, int(np.ceil(np.log(b / a) / np.log1p(max_step))))
        pts.extend(a * (b / a) ** (np.arange(1, n + 1) / n))
        pts[-1] = b
        where.append(len(pts) - 1)
    return np.array(pts), np.array(where)


def _mac_matrix(Phi, Psi, M):
    """Mass-weighted MAC between the columns of Phi (n, a) and Psi (n, c)."""
    MP = M @ Psi
    num = np.abs(Phi.conj().T @ MP) ** 2
    na = np.einsum("ia,ia->a", Phi.conj(), M @ Phi).real
    nc = np.einsum("ic,ic->c", Psi.conj(), MP).real
    return num / (na[:, None] * nc[None, :] + 1e-300)


def _omega_low(omega0: np.ndarray, fallback: float) -> float:
    """Frequency scale of the branch cost: a tenth of the lowest elastic in-vacuo
    frequency ``omega0`` (rad/s), ``fallback`` (a tenth of ``V / b``) without elastic
    modes."""
    el = omega0[omega0 > 0]
    return 0.1 * float(el.min()) if el.size else float(fallback)


def _pk_matrix(Minv, B, K, q, b, V, QR, QIk):
    """First-order matrix (2n, 2n) of ``M p^2 + (B - q b / V QIk) p + K - q QR`` (the
    p-k eigenproblem of the module docstring; at k = 0 the quasi-steady one)."""
    n = K.shape[0]
    Bt = B - q * b / V * QIk
    Kt = K - q * QR
    A = np.zeros((2 * n, 2 * n), dtype=np.result_type(Minv, Kt, Bt))
    A[np.arange(n), n + np.arange(n)] = 1.0
    A[n:, :n] = -Minv @ Kt
    A[n:, n:] = -Minv @ Bt
    return A


def _upper_half(lam, vec, n, omega_low):
    """Eigenvalues in the closed upper half plane and the first ``n`` rows (the
    structural part) of their eigenvectors."""
    keep = lam.imag >= -1e-12 * (np.abs(lam) + omega_low)
    return lam[keep], vec[:n, keep]


def _branch_cost(lam, vec, p_ref, phi_ref, M, omega_low, zero_tol=None):
    """Cost (n_branch, n_cand) of giving candidate root ``lam[c]`` (structural eigenvector
    ``vec[:, c]``) to the branch with reference ``p_ref[r]``, ``phi_ref[:, r]``: minus the
    mass-weighted MAC plus a small distance term; with ``zero_tol`` a penalty of 1 on
    the roots with ``|lam| <= zero_tol`` (the neutral zero roots). The branches are
    assigned jointly by a linear assignment on it."""
    mac = _mac_matrix(phi_ref, vec, M)
    dist = np.abs(lam[None, :] - p_ref[:, None]) / (np.abs(p_ref)[:, None] + omega_low)
    cost = -mac + 0.1 * np.minimum(dist, 10.0)
    if zero_tol is not None:
        cost = cost + 1.0 * (np.abs(lam) <= zero_tol)[None, :]
    return cost


def _modes(structure: Structure, rigid: tuple):
    """In-vacuo frequencies and mode shapes, rigid-body coordinates first (as unit
    coordinate vectors, mass-orthonormalized), then the elastic modes by frequency."""
    w2, modes = eigh(structure.K, structure.M)
    n = structure.n_s
    if rigid:
        R = list(rigid)
        E = np.zeros((n, len(R)))
        E[R, np.arange(len(R))] = 1.0
        L = np.linalg.cholesky(E.T @ structure.M @ E)
        E = E @ np.linalg.inv(L).T
        order = np.argsort(w2, kind="stable")
        el = [j for j in order][len(R):]
        modes = np.hstack([E, modes[:, el]])
        w2 = np.r_[np.zeros(len(R)), w2[el]]
    return np.sqrt(np.maximum(w2, 0.0)), modes


def _energy(phi, M):
    """Mass-weighted share of each coordinate in ``phi``: ``|Re(conj(phi_i) (M phi)_i)|``,
    the same for any units, scaling or sign of the coordinates (unlike ``|phi_i|``)."""
    return np.abs((phi.conj() * (M @ phi)).real)


def _dominant_label(phi, M, data):
    """Label of the coordinate with the largest mass-weighted share of ``phi``."""
    return data.col_labels[int(np.argmax(_energy(phi, M)))]


def _participation(phi, M, idx):
    """Share of the mass-weighted norm of ``phi`` on the coordinates ``idx``."""
    e = (phi.conj() * (M @ phi)).real
    tot = float(np.abs(e).sum()) + 1e-300
    return float(np.abs(e[list(idx)]).sum()) / tot if len(idx) else 0.0


def _rigid_root_name(p, phi, M, data, tol, mode):
    """Flight-dynamics name of a rigid-body root: from its dominant rigid coordinate, or
    for a neutral root from the rigid-body mode ``mode`` its branch starts from (the
    eigenvectors of a repeated zero root are an arbitrary basis)."""
    R = list(data.rigid_modes)
    e = np.abs((phi.conj() * (M @ phi)).real)
    r = R[int(np.argmax(e[R]))]
    motion = motion_of(data.col_labels[r])
    if abs(p) <= tol:
        return f"{data.col_labels[mode]} (neutral)"
    osc = abs(p.imag) > tol
    # no gravity in the equations: no phugoid, no spiral (a real lateral or yaw root is
    # the Dutch roll's pair split by its damping)
    if motion in ("plunge", "pitch"):
        return "short period" if osc else "short period (aperiodic)"
    if motion == "surge":
        return "surge oscillation" if osc else "surge aperiodic"
    if motion in ANTISYMMETRIC_MOTIONS:
        if osc:
            return "Dutch roll"
        return "roll subsidence" if motion == "roll" else "yaw/sideslip aperiodic"
    return "rigid-body oscillation" if osc else "rigid-body aperiodic"


class _PK:
    """The p-k eigenproblem and the joint branch assignment."""

    def __init__(self, data, structure, rho, interpolation, neutral_tol, v_ref):
        # rigid-body limits in mass-normalized coordinates: the same for any mode scaling
        self.Qi = QInterpolator(data, interpolation, mass=structure.M)
        self.structure, self.interpolation = structure, interpolation
        self.M, self.B, self.K = structure.M, structure.B, structure.K
        self.Minv = np.linalg.inv(self.M)
        self.b, self.rho = data.b, rho
        self.n = structure.n_s
        self.data = data
        self.omega0, self.modes = _modes(structure, data.rigid_modes)
        self.omega_low = _omega_low(self.omega0, 0.1 * v_ref / data.b)  # v_ref: a speed
        self.omega_max = float(self.omega0.max()) if self.omega0.size else 1.0
        self.neutral_tol = neutral_tol

    def tol(self, V):
        """Absolute neutral-stability tolerance at speed V (1/s)."""
        return self.neutral_tol * max(self.omega_max, V / self.b)

    def matrix(self, V, k):
        """First-order p-k matrix at speed V and reduced frequency k."""
        q = 0.5 * self.rho * V**2
        QR, QIk = self.Qi.real_and_damping(k)
        return _pk_matrix(self.Minv, self.B, self.K, q, self.b, V, QR, QIk)

    def candidates(self, V, k):
        """Eigenvalues in the closed upper half plane (real ones once) and their
        structural eigenvectors."""
        lam, vec = np.linalg.eig(self.matrix(V, k))
        lam, vec = _upper_half(lam, vec, self.n, self.omega_low)
        lam = np.where(np.abs(lam.imag) <= 1e-12 * (np.abs(lam) + self.omega_low),
                       lam.real + 0j, lam)
        return lam, vec

    def assign(self, lam, vec, p_ref, phi_ref, V, penalty=False):
        """Joint assignment of candidates to all branches: column index per branch."""
        cost = _branch_cost(lam, vec, p_ref, phi_ref, self.M, self.omega_low,
                            self.tol(V) if penalty else None)
        rows, cols = linear_sum_assignment(cost)
        out = np.empty(p_ref.size, dtype=int)
        out[rows] = cols
        return out

    def solve_branch(self, j, V, p_ref, phi_ref, penalty=False, iters=100, tol=1e-10):
        """Converge branch j at speed V against the references of all branches: the
        fixed point ``k = b Im p(k) / V``, by direct iteration with secant steps on
        ``F(k) = b Im p(k) / V - k`` once it converges slowly (heavily damped branches)."""
        b = self.b

        def at(k):
            lam, vec = self.candidates(V, k)
            c = self.assign(lam, vec, p_ref, phi_ref, V, penalty)[j]
            return lam[c], vec[:, c]

        p = p_ref[j]
        k = max(p.imag, 0.0) * b / V
        hist = []
        for it in range(iters):
            p_new, phi = at(k)
            done = abs(p_new - p) <= tol * (abs(p_new) + 1e-3 * self.omega_low)
            p = p_new
            if done:
                return p, phi, True
            f = max(p.imag, 0.0) * b / V - k
            hist.append((k, f))
            k_next = k + f
            if it >= 3 and len(hist) >= 2:
                (k1, f1), (k2, f2) = hist[-2], hist[-1]
                if f2 != f1 and abs(f2) > 0.3 * abs(f1):  # slow: secant step
                    ks = k2 - f2 * (k2 - k1) / (f2 - f1)
                    if ks >= 0 and np.isfinite(ks):
                        k_next = ks
            k = k_next
        return p, phi, False

    def step(self, V, p_ref, phi_ref, penalty=False):
        """All branches at speed V from the references (the previous speed)."""
        n_b = p_ref.size
        p = np.empty(n_b, dtype=complex)
        phi = np.empty((self.n, n_b), dtype=complex)
        bad = 0
        for j in range(n_b):
            p[j], phi[:, j], ok = self.solve_branch(j, V, p_ref, phi_ref, penalty)
            bad += not ok
        return p, phi, bad

    def n_unstable_real(self, V):
        """Real quasi-steady roots (k = 0) above the neutral tolerance."""
        lam = np.linalg.eigvals(self.matrix(V, 0.0))
        real = np.abs(lam.imag) <= 1e-9 * (np.abs(lam) + self.omega_low)
        return int(np.sum(real & (lam.real > self.tol(V))))


def _zero_crossings(count, xs, xtol=1e-10):
    """Where a real root crosses zero upwards along ``xs``.

    ``count(x)`` is the number of positive (non-neutral) real roots. A real root
    passing through zero changes its parity; a complex pair with a positive real part
    turning into two real roots (after flutter) does not. Each upward parity change
    is located by bisection.
    """
    out = []
    n0 = count(xs[0])
    for a, b in zip(xs[:-1], xs[1:], strict=True):
        nb = count(b)
        if nb > n0 and (nb - n0) % 2:
            na = n0
            while b - a > xtol * b:
                mid = 0.5 * (a + b)
                if (count(mid) - na) % 2:
                    b = mid
                else:
                    a = mid
            out.append(float(b))
        n0 = nb
    return out


def _damping(roots, tol_abs):
    """g = 2 Re p / Im p; real roots +-inf by sign, neutral ones 0."""
    with np.errstate(divide="ignore", invalid="ignore"):
        g = np.where(roots.imag > tol_abs, 2 * roots.real / roots.imag,
                     np.sign(roots.real) * np.inf)
    g[np.abs(roots.real) <= tol_abs] = 0.0
    return g


def _mechanism(name, phi, M, data, body_freedom):
    """``"flutter"`` or (``body_freedom``) ``"body-freedom flutter"`` with the
    participating modes, and the rigid-body share of the eigenvector."""
    e = _energy(phi, M)
    top = [data.col_labels[i] for i in np.argsort(-e, kind="stable")[:2]]
    share = _participation(phi, M, data.rigid_modes)
    if body_freedom:
        return f"body-freedom flutter ({name}; modes {', '.join(top)})", share
    return f"flutter (modes {', '.join(top)})", share


def _body_freedom(data, structure, rho, V, interpolation, neutral_tol):
    """Whether a free aircraft's flutter at speed ``V`` (density ``rho``) is body-freedom
    flutter: the restrained aircraft (:func:`_restrained`) has no unstable oscillatory
    p-k root from ``V / (1 + w)`` to ``V (1 + w)``, ``w = BFF_WINDOW`` (also when it has
    no elastic mode). False without rigid-body modes."""
    if not data.rigid_modes:
        return False
    if not data.elastic_modes:
        return True
    d, s = _restrained(data, structure)
    pk = _PK(d, s, rho, interpolation, neutral_tol, V)
    fine, _ = _fine_grid(np.array([V / (1 + BFF_WINDOW), V * (1 + BFF_WINDOW)]), MAX_STEP)
    roots, _ = _pk_branches(pk, fine)
    tols = np.array([pk.tol(x) for x in fine])[:, None]
    unstable = (roots.imag > tols) & (roots.real > tols)
    return not bool(unstable.any())


def _sweep(rho, velocities, sweep):
    """(rho, velocities) of a SpeedSweep or of the two given values."""
    if sweep is None:
        return rho, velocities
    if not isinstance(sweep, SpeedSweep):
        raise TypeError(f"sweep must be a SpeedSweep, got {type(sweep).__name__}")
    if rho is not None or velocities is not None:
        raise ValueError("give sweep or rho and velocities, not both")
    return sweep.rho, sweep.velocities


def pk_flutter(data: AeroData, structure: Structure, rho: float | None = None, velocities=None,
               *, sweep: SpeedSweep | None = None, interpolation: str = "cubic",
               units: str = "", neutral_tol: float = NEUTRAL_TOL,
               max_step: float = MAX_STEP, callback=None) -> FlutterResult:
    """p-k flutter analysis on the tabulated forces (see the module docstring).

    Parameters
    ----------
    data : AeroData
        Only the structural block ``Q_ss`` is used.
    structure : Structure
        Generalized mass, damping and stiffness ``M``, ``B``, ``K`` (n_s, n_s) of the
        table's structural modes.
    rho : float
        Air density (units of the data).
    velocities : array_like
        Increasing airspeeds; the first must be stable. Any spacing: the branches are
        continued with internal steps of at most ``max_step``.
    sweep : SpeedSweep, optional
        The density and speeds as one value, instead of ``rho`` and ``velocities``.
    interpolation : {"cubic", "linear"}
        Interpolation of ``Q`` between the tabulated k (module docstring).
    units : str
        Unit system, for reports.
    neutral_tol : float
        Relative tolerance of neutral stability (module docstring).
    max_step : float
        Largest relative speed step of the continuation (default 0.04).
    callback : callable, optional
        Called as ``callback(i, n_speeds)`` as the continuation reaches the ``i``-th
        requested speed (``i = 1, ..., n_speeds``), e.g. for progress output.

    Returns
    -------
    FlutterResult
        ``roots`` are the p-k roots of the branches at ``velocities``; ``damping`` is
        ``g``; ``divergence`` the lowest static divergence (with rigid-body modes: the
        free divergences in the sweep and the lowest restrained one).

    Raises
    ------
    ValueError
        Missing structure or rho, mismatched sizes, a mass matrix that is not positive
        definite, a first speed that is already unstable; ``sweep`` given with ``rho``
        or ``velocities``.
    TypeError
        ``sweep`` is not a :class:`~msopt.flight.SpeedSweep`.
    """
    rho, velocities = _sweep(rho, velocities, sweep)
    v = _check_inputs(data, structure, rho, velocities)
    rho = float(rho)
    _check_options(max_step, neutral_tol, callback)
    pk = _PK(data, structure, rho, interpolation, neutral_tol, v[0])
    fine, where = _fine_grid(v, max_step)
    roots, vecs = _pk_branches(pk, fine, where, callback)
    tols = np.array([pk.tol(V) for V in fine])
    g = _damping(roots, tols[:, None])
    names = _pk_branch_names(pk, roots[0], vecs[0], tols[0])
    _check_pk_start(v[0], roots[0], g[0], tols[0], names)
    flutter, modes = _pk_flutter_points(pk, fine, roots, vecs, tols, names)
    div = _pk_divergence(pk, structure, fine, interpolation)
    sel = where
    return FlutterResult(method="pk", velocities=v, dynamic_pressures=0.5 * rho * v**2,
                         damping=g[sel], frequency=roots[sel].imag, roots=roots[sel],
                         flutter=flutter, divergence=div, units=units, b=data.b,
                         branch_names=tuple(names), neutral_tol=neutral_tol,
                         rigid_branches=tuple(range(len(data.rigid_modes))),
                         flutter_modes=modes, neutral_abs_tol=tols[sel])


def _check_options(max_step, neutral_tol, callback):
    """ValueError for a continuation step outside (0, 0.5] or a negative neutral
    tolerance; TypeError for a callback that cannot be called."""
    if not 0 < real_number("max_step", max_step, finite=False) <= 0.5:
        raise ValueError(f"max_step must be in (0, 0.5], got {max_step!r}")
    if not real_number("neutral_tol", neutral_tol, finite=False) >= 0 \
            or not np.isfinite(neutral_tol):
        raise ValueError(f"neutral_tol must be a finite number >= 0, got {neutral_tol!r}")
    if callback is not None and not callable(callback):
        raise TypeError(f"callback must be callable, got {callback!r}")


def _pk_branches(pk, fine, where=(), callback=None):
    """Every branch continued over the speeds ``fine`` from the in-vacuo modes: the roots
    (n_fine, n) and structural eigenvectors (n_fine, n, n); ``callback(i, n)`` as the
    ``i``-th of the ``n`` requested speeds (at positions ``where`` of ``fine``) is
    reached."""
    reached = {int(iv): j + 1 for j, iv in enumerate(where)}
    n = pk.n
    rigid = bool(pk.data.rigid_modes)
    p_ref = 1j * pk.omega0.astype(complex)
    phi_ref = pk.modes.astype(complex)
    roots = np.zeros((fine.size, n), dtype=complex)
    vecs = np.zeros((fine.size, n, n), dtype=complex)
    unconverged = 0
    for iv, V in enumerate(fine):
        p, phi, bad = pk.step(V, p_ref, phi_ref, penalty=(iv == 0 and rigid))
        unconverged += bad
        roots[iv], vecs[iv] = p, phi
        p_ref, phi_ref = p, phi
        if callback is not None and iv in reached:
            callback(reached[iv], len(reached))
    if unconverged:  # heavily damped branches whose k iteration has no fixed point
        log.info("p-k: %d branch solutions reached the iteration cap", unconverged)
    return roots, vecs


def _pk_branch_names(pk, p0, phi0, tol0):
    """Branch names from the first speed's roots ``p0`` and eigenvectors ``phi0``: the
    flight-dynamics root of a rigid-body branch, else the largest coordinate of its
    in-vacuo mode."""
    data = pk.data
    R = list(data.rigid_modes)
    names = []
    for j in range(pk.n):
        if j < len(R):
            names.append(_rigid_root_name(p0[j], phi0[:, j], pk.M, data, tol0, R[j]))
        else:
            names.append(_dominant_label(pk.modes[:, j], pk.M, data))
    return names


def _check_pk_start(V0, p0, g0, tol0, names):
    """ValueError when a branch is unstable at the first speed ``V0``."""
    unstable = (p0.real > tol0) & (g0 > 0)
    if unstable.any():
        j = int(np.argmax(np.where(unstable, p0.real, -np.inf)))
        raise ValueError(
            f"the first speed V = {V0:g} is already unstable (branch {j} "
            f"{names[j]!r}, root {p0[j]:.4g}, g = {g0[j]:.3g}); start the velocity "
            f"range lower"
        )


def _pk_flutter_points(pk, fine, roots, vecs, tols, names):
    """Flutter points (sorted by speed) and their eigenvectors: every oscillatory branch
    whose real part crosses zero upwards between two speeds of ``fine``."""
    flutter = []
    for j in range(pk.n):
        osc = roots[:, j].imag > tols
        for iv in range(fine.size - 1):
            if not (osc[iv] and osc[iv + 1] and roots[iv, j].real <= 0 < roots[iv + 1, j].real):
                continue
            flutter.append(_pk_crossing(pk, fine, roots, vecs, iv, j, names[j]))
    flutter.sort(key=lambda r: r[0]["speed"])
    return [pt for pt, _ in flutter], [phi for _, phi in flutter]


def _pk_crossing(pk, fine, roots, vecs, iv, j, name):
    """Branch ``j``'s crossing between ``fine[iv]`` and ``fine[iv + 1]``, refined by a root
    solve on ``Re p(V)`` (linear interpolation, with a warning, where that fails): the
    flutter point and its eigenvector."""
    data = pk.data
    pr, fr = roots[iv], vecs[iv]

    def re_at(V):
        return pk.solve_branch(j, V, pr, fr)[0].real

    a, b = fine[iv], fine[iv + 1]
    try:
        Vf = brentq(re_at, a, b, xtol=1e-10 * b)
    except ValueError:
        Vf = a - roots[iv, j].real * (b - a) / (roots[iv + 1, j].real - roots[iv, j].real)
        warnings.warn(  # stacklevel: the caller of pk_flutter
            f"p-k: the flutter point of branch {j} ({name}) between V = {a:g} and "
            f"{b:g} could not be refined by a root solve; linear interpolation used",
            RuntimeWarning, stacklevel=4)
    pf, phif, _ = pk.solve_branch(j, Vf, pr, fr)
    bff = _body_freedom(data, pk.structure, pk.rho, Vf, pk.interpolation, pk.neutral_tol)
    mech, share = _mechanism(name, phif, pk.M, data, bff)
    pt = _point(Vf, 0.5 * pk.rho * Vf**2, pf.imag, data.b, j, name, mech, share)
    return pt, phif


def _pk_divergence(pk, structure, fine, interpolation):
    """The p-k sweep's divergence, sorted by speed: with rigid-body modes every free one
    in the sweep and the lowest restrained one, else the lowest static one; the static
    and restrained ones flagged ``in_sweep`` by whether they lie within ``fine``."""
    data, rho = pk.data, pk.rho
    static = [replace(d, in_sweep=bool(fine[0] <= d.speed <= fine[-1]))
              for d in divergence(data, structure, rho, interpolation=interpolation)[:1]]
    if not data.rigid_modes:
        return static
    div = [DivergencePoint(speed=float(Vd), dynamic_pressure=0.5 * rho * Vd**2, kind="free",
                           in_sweep=True)
           for Vd in _zero_crossings(pk.n_unstable_real, fine)]
    div += static
    div.sort(key=lambda r: r.speed)
    return div


def _diagnose(lam, vec, fit, structure, fc, tol):
    """Cause of a root that is unstable at the first point of a state-space sweep."""
    d = fit.data
    n_s = d.n_s
    s_part = float(np.sum(np.abs(vec[: 2 * n_s]) ** 2))
    a_part = float(np.sum(np.abs(vec[2 * n_s:]) ** 2))
    lag_share = a_part / (s_part + a_part + 1e-300)
    k = abs(lam.imag) * d.b / fc.V
    if abs(lam.imag) > tol:
        if k > d.k[-1]:
            i = int(np.argmax(np.abs(vec[:n_s])))
            a1 = float(np.asarray(fit.A1)[i, i]) if i < n_s else 0.0
            why = (f" (its largest modal part, {d.col_labels[i]}, has A1 = {a1:.3g} > 0: "
                   f"aerodynamic anti-damping as k grows)" if a1 > 0 else "")
            return (f"oscillatory root at k = {k:.3g}, beyond the table's k_max = "
                    f"{d.k[-1]:g}: the fit extrapolates there{why}. Hint: refit with "
                    f"HighFrequencyDamping() (A1_ii <= 0), start the sweep at a higher "
                    f"speed, or tabulate higher k")
        return (f"oscillatory instability at k = {k:.3g} inside the table's range: flutter "
                f"below the first speed. Hint: start the sweep lower")
    if d.rigid_modes:
        kin = rigid_kinematics(d)
        R = list(d.rigid_modes)
        S = slope_at_zero(fit.A1, fit.D, fit.E, fit.lag_matrix())
        res = kin.residual(np.asarray(fit.A0)[:, R], S[:, R], d.b)
        if res > 1e-6:
            return (f"real root from the rigid-body columns: the fit breaks rigid-body "
                    f"kinematics at k -> 0 (A0 against b x slope x C, relative residual "
                    f"{res:.2g}), which splits the neutral zero roots. Hint: fit with "
                    f"Constraints(rigid_body=True) (the default)")
    if lag_share > 0.5:
        return (f"real root of the aerodynamic lag states ({100 * lag_share:.0f} % of the "
                f"eigenvector): the fitted lags are unstable with the structure at this "
                f"speed, a fit artefact. Hint: refit with another number of lags, free "
                f"roots, or constraints at low k")
    return (f"real root of the structural states ({100 * (1 - lag_share):.0f} % of the "
            f"eigenvector): static instability below the first speed, or a fit artefact at "
            f"k -> 0. Hint: compare with pk_flutter on the table")


def statespace_flutter(fit: FitResult, structure: Structure, *, rho: float | None = None,
                       velocities=None, V: float | None = None, dynamic_pressures=None,
                       sweep: SpeedSweep | None = None, units: str = "", callback=None,
                       neutral_tol: float = NEUTRAL_TOL,
                       max_step: float = MAX_STEP) -> FlutterResult:
    """Eigenvalues of the state-space model over a sweep, and their crossings.

    Give either ``rho`` and ``velocities`` (constant density) or ``V`` and
    ``dynamic_pressures`` (constant speed and Mach, as the paper's Fig. 9).

    Parameters
    ----------
    fit : FitResult
        The fitted model; its table ``fit.data`` gives ``b``, the k range and the
        rigid-body modes.
    structure : Structure
        Generalized mass, damping and stiffness ``M``, ``B``, ``K`` (n_s, n_s) of the
        table's structural modes.
    rho : float, optional
        Air density of a constant-density sweep (units of the data).
    velocities : array_like, optional
        Increasing airspeeds of a constant-density sweep.
    V : float, optional
        Airspeed of a constant-speed sweep.
    dynamic_pressures : array_like, optional
        Increasing dynamic pressures of a constant-speed sweep.
    sweep : SpeedSweep, optional
        The constant-density sweep as one value, instead of ``rho`` and ``velocities``.
    units : str
        Unit system, for reports.
    callback : callable, optional
        Called as ``callback(i, n_points)`` as the sweep reaches its requested point
        ``i`` (``i = 2, ..., n_points``).
    neutral_tol : float
        Relative tolerance of neutral stability (module docstring).
    max_step : float
        Largest relative step of the internal continuation (default 0.04).

    Returns
    -------
    FlutterResult
        ``roots`` are the tracked eigenvalues (upper half plane and real axis);
        ``damping`` is ``Re lambda / |lambda|``; ``divergence`` the real roots crossing
        zero (``kind = "free"`` with rigid-body modes, else ``"static"``);
        ``unstable_at_start`` the real (or beyond-the-table) roots unstable at the first
        point, each with its cause (a RuntimeWarning says so too).

    Raises
    ------
    ValueError
        Bad inputs; an oscillatory root inside the table's k range unstable at the
        first point (flutter below the sweep: start it lower).
    TypeError
        ``sweep`` is not a :class:`~msopt.flight.SpeedSweep`.
    """
    if not isinstance(fit, FitResult):
        raise TypeError(f"fit must be a FitResult, got {type(fit).__name__}")
    _check_options(max_step, neutral_tol, callback)
    xs, cond = _ss_conditions(fit.data, structure, rho, velocities, V, dynamic_pressures,
                              sweep, max_step)
    ss = _StateSpace(fit, structure, cond, neutral_tol)
    fine, where = _fine_grid(xs, max_step)
    tracks, vec0 = _ss_tracks(ss, fine, where, xs.size, callback)
    tols = np.array([ss.tol(x) for x in fine])
    fc0 = cond(fine[0])
    names, rigid_track = _ss_branch_names(ss, tracks[0], vec0, tols[0], fc0)
    unstable = _ss_unstable_at_start(ss, tracks[0], vec0, tols[0], names, fc0)
    flutter, modes = _ss_flutter_points(ss, fine, tracks, tols, names, rigid_track)
    div = _ss_divergence(ss, fine)
    vel = np.array([cond(x).V for x in fine])
    qv = np.array([cond(x).q for x in fine])
    damping = tracks.real / (np.abs(tracks) + 1e-300)
    damping[np.abs(tracks.real) <= tols[:, None]] = 0.0  # neutral (zero roots)
    sel = where
    return FlutterResult(method="statespace", velocities=vel[sel], dynamic_pressures=qv[sel],
                         damping=damping[sel], frequency=np.abs(tracks[sel].imag),
                         roots=tracks[sel], flutter=flutter, divergence=div, units=units,
                         b=fit.data.b, branch_names=tuple(names), neutral_tol=neutral_tol,
                         unstable_at_start=unstable,
                         rigid_branches=tuple(int(j) for j in np.flatnonzero(rigid_track)),
                         flutter_modes=modes, neutral_abs_tol=tols[sel])


def _ss_conditions(data, structure, rho, velocities, V, dynamic_pressures, sweep, max_step):
    """The checked points ``xs`` of a state-space sweep (speeds at constant density, or
    dynamic pressures at constant speed) and ``cond(x)``, the flight condition at each."""
    rho, velocities = _sweep(rho, velocities, sweep)
    if structure is None:
        raise ValueError("flutter needs the structure (M, K): none given")
    if (rho is None) == (V is None):
        raise ValueError("give rho with velocities (constant density) or V with "
                         "dynamic_pressures (constant speed)")
    if rho is not None:
        if velocities is None:
            raise ValueError("velocities are needed with rho")
        xs = _check_inputs(data, structure, rho, velocities)
        rho = float(rho)

        def cond(x):
            return FlightCondition(rho, x)
    else:
        if dynamic_pressures is None:
            raise ValueError("dynamic_pressures are needed with V")
        xs = np.atleast_1d(np.asarray(dynamic_pressures, dtype=float))
        if xs.size < 2 or (xs <= 0).any() or (np.diff(xs) <= 0).any():
            raise ValueError("dynamic_pressures must be at least 2 increasing positive values")
        Vc = FlightCondition(1.0, V).V  # its checks

        def cond(x):
            return FlightCondition.from_q(x, Vc)
    return xs, cond


class _StateSpace:
    """The ASE model (Eq. 11-12) along a sweep: its eigenvalues at a point ``x`` of the
    sweep (a speed or a dynamic pressure, flight condition ``cond(x)``) and the
    neutral-stability tolerance there."""

    def __init__(self, fit, structure, cond, neutral_tol):
        self.fit, self.structure, self.cond = fit, structure, cond
        self.data = fit.data
        self.neutral_tol = neutral_tol
        w2 = np.linalg.eigvals(np.linalg.solve(structure.M, structure.K)).real.max()
        self.omega_max = float(np.sqrt(max(w2, 0.0)))

    def tol(self, x):
        """Absolute neutral-stability tolerance at the point x (1/s)."""
        return self.neutral_tol * max(self.omega_max, self.cond(x).V / self.data.b)

    def eig(self, x, vectors=False):
        """Eigenvalues (and eigenvectors with ``vectors``) of the model at the point x."""
        A = ase_model(self.fit, self.structure, self.cond(x), hinge_outputs=False).A
        return np.linalg.eig(A) if vectors else np.linalg.eigvals(A)

    def n_unstable_real(self, x):
        """Real eigenvalues above the neutral tolerance at the point x."""
        ev = self.eig(x)
        t = self.tol(x)
        return int(np.sum((np.abs(ev.imag) <= t) & (ev.real > t)))


def _ss_tracks(ss, fine, where, n_points, callback):
    """Every eigenvalue tracked over the points ``fine`` by a linear assignment between
    consecutive points, those of the first point ordered by frequency; the tracks that
    start in the upper half plane or on the real axis (n_fine, n_track) and their
    eigenvectors at the first point."""
    ev0, vec0 = ss.eig(fine[0], vectors=True)
    order = np.lexsort((ev0.real, ev0.imag))
    ev0, vec0 = ev0[order], vec0[:, order]
    tracks = np.zeros((fine.size, ev0.size), dtype=complex)
    tracks[0] = ev0
    done = 0
    for i in range(1, fine.size):
        ev = ss.eig(fine[i])
        cost = np.abs(tracks[i - 1][:, None] - ev[None, :])
        r, c = linear_sum_assignment(cost)
        tracks[i, r] = ev[c]
        if callback is not None and i in where:
            done += 1
            callback(done + 1, n_points)
    keep = np.flatnonzero(tracks[0].imag >= -ss.tol(fine[0]))
    return tracks[:, keep], vec0[:, keep]


def _ss_branch_names(ss, lam0, vec0, tol0, fc0):
    """Names of the tracks from the first point (roots ``lam0``, eigenvectors ``vec0``):
    the roots assigned jointly to the in-vacuo modes (as the p-k branches start) carry
    the mode names, rigid-body ones their flight-dynamics names, the others are
    aerodynamic lag roots; and which tracks are rigid-body branches."""
    data, M = ss.data, ss.structure.M
    n_s = data.n_s
    omega0, modes = _modes(ss.structure, data.rigid_modes)
    w_low = _omega_low(omega0, 0.1 * fc0.V / data.b)
    p_ref = 1j * omega0.astype(complex)
    phi_ref = modes.astype(complex)
    if data.rigid_modes:
        p_ref, phi_ref = _quasi_steady_references(ss.fit, ss.structure, fc0, p_ref, phi_ref,
                                                  w_low, tol0)
    cost = _branch_cost(lam0, vec0[:n_s], p_ref, phi_ref, M, w_low)
    rows, cols = linear_sum_assignment(cost)
    names = ["aerodynamic lag"] * lam0.size
    rigid_track = np.zeros(lam0.size, dtype=bool)
    for r, c in zip(rows, cols, strict=True):
        if r < len(data.rigid_modes):
            names[c] = _rigid_root_name(lam0[c], vec0[:n_s, c], M, data, tol0,
                                        data.rigid_modes[r])
            rigid_track[c] = True
        else:
            names[c] = _dominant_label(modes[:, r], M, data)
    return names, rigid_track


def _quasi_steady_references(fit, structure, fc, p_ref, phi_ref, omega_low, zero_tol):
    """The references of the rigid-body branches replaced by the fit's quasi-steady roots
    at the flight condition ``fc`` (``A0`` and the slope at k = 0), assigned jointly to
    all branches with the penalty on the neutral zero roots."""
    data = fit.data
    n_s = data.n_s
    S = slope_at_zero(fit.A1, fit.D, fit.E, fit.lag_matrix())[:n_s, :n_s]
    A = _pk_matrix(np.linalg.inv(structure.M), structure.B, structure.K, fc.q, data.b, fc.V,
                   np.asarray(fit.A0)[:n_s, :n_s], S)
    lq, vq = _upper_half(*np.linalg.eig(A), n_s, omega_low)
    cost = _branch_cost(lq, vq, p_ref, phi_ref, structure.M, omega_low, zero_tol)
    p_ref, phi_ref = p_ref.copy(), phi_ref.copy()
    for r, c in zip(*linear_sum_assignment(cost), strict=True):
        if r < len(data.rigid_modes):
            p_ref[r], phi_ref[:, r] = lq[c], vq[:, c]
    return p_ref, phi_ref


def _ss_unstable_at_start(ss, lam0, vec0, tol0, names, fc0):
    """The tracks unstable at the first point, each with its cause (and a RuntimeWarning);
    ValueError for an oscillatory one inside the table's k range."""
    data = ss.data
    unstable = []
    for j in np.flatnonzero(lam0.real > tol0):
        lam = lam0[j]
        cause = _diagnose(lam, vec0[:, j], ss.fit, ss.structure, fc0, tol0)
        real = abs(lam.imag) <= tol0
        k = abs(lam.imag) * data.b / fc0.V
        if not real and k <= data.k[-1]:
            raise ValueError(f"the first point of the sweep is already unstable (eigenvalue "
                             f"{lam:.4g}, branch {names[j]!r}): {cause}")
        unstable.append({"root": [float(lam.real), float(lam.imag)], "branch": names[j],
                         "kind": "real" if real else "oscillatory", "cause": cause})
        warnings.warn(f"state-space model unstable at the first point of the sweep: root "
                      f"{lam:.4g} ({names[j]}): {cause}", RuntimeWarning,
                      stacklevel=3)  # the caller of statespace_flutter
    return unstable


def _ss_flutter_points(ss, fine, tracks, tols, names, rigid_track):
    """Flutter points (sorted by dynamic pressure, then speed) and their structural
    eigenvectors: every oscillatory track, stable at the first point, whose real part
    crosses zero upwards between two points of ``fine``."""
    started_unstable = tracks[0].real > tols[0]
    flutter = []
    for j in range(tracks.shape[1]):
        if started_unstable[j]:
            continue
        for i in range(fine.size - 1):
            a, bb = tracks[i, j], tracks[i + 1, j]
            if not (abs(a.imag) > tols[i] and abs(bb.imag) > tols[i + 1]
                    and a.real <= 0 < bb.real):
                continue
            flutter.append(_ss_crossing(ss, fine, tracks, i, j, names[j], rigid_track[j]))
    flutter.sort(key=lambda r: (r[0]["dynamic_pressure"], r[0]["speed"]))
    return [pt for pt, _ in flutter], [phi for _, phi in flutter]


def _ss_crossing(ss, fine, tracks, i, j, name, rigid):
    """Track ``j``'s crossing between ``fine[i]`` and ``fine[i + 1]``, refined by a root
    solve on the real part of the eigenvalue nearest the track (linear interpolation,
    with a warning, where that fails): the flutter point and its eigenvector."""
    data = ss.data
    n_s = data.n_s
    a, bb = tracks[i, j], tracks[i + 1, j]

    def re_at(x):
        ev = ss.eig(x)
        t = (x - fine[i]) / (fine[i + 1] - fine[i])
        guess = tracks[i, j] + t * (tracks[i + 1, j] - tracks[i, j])
        return ev[np.argmin(np.abs(ev - guess))]

    try:
        xf = brentq(lambda x: re_at(x).real, fine[i], fine[i + 1], xtol=1e-12 * fine[i + 1])
    except ValueError:
        xf = fine[i] - a.real * (fine[i + 1] - fine[i]) / (bb.real - a.real)
        warnings.warn(  # stacklevel: the caller of statespace_flutter
            f"state space: the flutter point of branch {j} ({name}) could not "
            f"be refined by a root solve; linear interpolation used",
            RuntimeWarning, stacklevel=4)
    lam = re_at(xf)
    fc = ss.cond(xf)
    ev, vv = ss.eig(xf, vectors=True)
    c = int(np.argmin(np.abs(ev - lam)))
    bff = _body_freedom(data, ss.structure, fc.rho, fc.V, "cubic", ss.neutral_tol)
    mech, share = _mechanism(name, vv[:n_s, c], ss.structure.M, data, bff)
    pt = _point(fc.V, fc.q, abs(lam.imag), data.b, j, name, mech, share)
    return pt, vv[:n_s, c]


def _ss_divergence(ss, fine):
    """Real roots crossing zero upwards along ``fine`` (``"free"`` with rigid-body modes,
    else ``"static"``)."""
    kind = "free" if ss.data.rigid_modes else "static"
    div = []
    for xd in _zero_crossings(ss.n_unstable_real, fine):
        fc = ss.cond(xd)
        div.append(DivergencePoint(speed=float(fc.V), dynamic_pressure=float(fc.q), kind=kind,
                                   in_sweep=True))
    return div


def compare_flutter(model, baseline) -> FlutterError:
    """Percentage errors of a model's flutter point against a baseline (the paper's Fig. 8):
    ``100 (model - baseline) / baseline`` for q, V and omega.

    Parameters
    ----------
    model : FlutterCrossing, mapping or None
        The model's flutter point, an entry of :attr:`FlutterResult.flutter` (e.g.
        ``statespace_flutter(...).first()``) or a mapping with ``dynamic_pressure``,
        ``speed`` and ``frequency_rad_s`` (e.g. read from ``summary.json``). None when
        the model has no flutter point.
    baseline : FlutterCrossing, mapping or None
        The reference flutter point in the same form (e.g. ``pk_flutter(...).first()``).

    Returns
    -------
    FlutterError
        ``dynamic_pressure_pct``, ``speed_pct``, ``frequency_pct`` (floats, percent);
        all None when ``model`` or ``baseline`` is None.
    """
    if model is None or baseline is None:
        return FlutterError(None, None, None)

    def pct(key):
        return 100.0 * (model[key] - baseline[key]) / baseline[key]

    return FlutterError(dynamic_pressure_pct=pct("dynamic_pressure"), speed_pct=pct("speed"),
                        frequency_pct=pct("frequency_rad_s"))
