"""Constraints beyond the paper's, for the joint NLP fit (:func:`msopt.fit.fit_nlp`).

Each constraint is a small frozen dataclass; :func:`msopt.fit.fit_nlp` takes a
sequence of them as ``extra``. Built-ins:

* :class:`MatchAt` - exact match of ``Q~_ij(ik)`` at any k (real, imaginary or both);
* :class:`SlopeAtZero` - ``dQ~/d(ik)`` at k -> 0 equal to the table's (rigid-body
  columns, the paper's ``k_g = k_2`` trick done exactly);
* :class:`A2Bound` - ``|A2_ij| <= c``;
* :class:`RootBounds` - bounds on the free roots;
* :class:`FlutterPoint` - the fitted forces reproduce a flutter point exactly, and
  :class:`PreserveFlutter`, one such point for every p-k flutter crossing of a sweep;
* :class:`Custom` - a user callable that receives a :class:`SymbolicApproximation`
  (the one place where CasADi expressions cross the API) and returns an
  expression with lower and upper bounds.

Example
-------
Keep the real part of the (0, 0) term at k = 0.35 (not tabulated) at -1.2, and
bound the trace of A2::

    from msopt.fit import Custom, MatchAt, fit_nlp
    extra = [
        MatchAt(k=0.35, terms=[(0, 0)], part="real", value=-1.2),
        Custom(lambda ap: ap.A2[0, 0] + ap.A2[1, 1], lower=-5.0, upper=5.0, name="trace A2"),
    ]
    res = fit_nlp(data, lags=4, extra=extra)
    res.extra_violations       # {"MatchAt(k=0.35)": 1e-13, "trace A2": 0.0}
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ..aero import AeroData

__all__ = [
    "SymbolicApproximation", "MatchAt", "SlopeAtZero", "A2Bound", "RootBounds", "Custom",
    "FlutterPoint", "PreserveFlutter", "term_mask",
]


class SymbolicApproximation:
    """Symbolic approximation handed to :class:`Custom` constraints.

    Attributes
    ----------
    A0, A1, A2 : casadi.SX or casadi.MX, (n_rows, n_cols)
        SX for small problems, MX for large ones (``NLPSettings.expand``); write
        constraints with operations both support (arithmetic, ``casadi.mtimes``,
        indexing, ``casadi.sumsqr`` ...).
    D : (n_rows, m)
    E : (m, n_cols)
    R : (m, 1)
        The roots (decision variables when they are free, constants otherwise).
    data : AeroData
        The table being fitted.
    """

    def __init__(self, *, A0, A1, A2, D, E, R, data: AeroData):
        self.A0, self.A1, self.A2, self.D, self.E, self.R = A0, A1, A2, D, E, R
        self.data = data

    def Q(self, k: float):
        """Real and imaginary parts of ``Q~(ik)`` (Eq. 19-20), two (n_rows, n_cols) expressions."""
        import casadi as ca

        k = float(k)
        den = k**2 + self.R**2
        cf = (k**2 / den).T
        cg = (-k * self.R / den).T
        n_r = self.D.shape[0]
        re = self.A0 - k**2 * self.A2 + ca.mtimes(self.D * ca.repmat(cf, n_r, 1), self.E)
        im = k * self.A1 + ca.mtimes(self.D * ca.repmat(cg, n_r, 1), self.E)
        return re, im

    def slope_at_zero(self):
        """``dQ~/d(ik)`` at k = 0: ``A1 - D R^-1 E`` (real), an (n_rows, n_cols) expression."""
        import casadi as ca

        n_r = self.D.shape[0]
        return self.A1 - ca.mtimes(self.D * ca.repmat((1.0 / self.R).T, n_r, 1), self.E)


def term_mask(data: AeroData, terms=None, columns=None, rows=None) -> np.ndarray:
    """Boolean (n_rows, n_cols) selection: all terms, listed ``terms``, or whole
    ``columns`` / ``rows``.

    Give at most one of ``terms``, ``columns`` and ``rows``; with none, every term
    is selected.

    Parameters
    ----------
    data : AeroData
        The table; gives ``n_rows`` and ``n_cols``.
    terms : sequence of (int, int), optional
        ``(row, column)`` index pairs of the selected terms.
    columns : sequence of int, optional
        Column indices: every term of each listed column.
    rows : sequence of int, optional
        Row indices: every term of each listed row.

    Returns
    -------
    ndarray of bool, shape (n_rows, n_cols)
        True on the selected terms.

    Raises
    ------
    ValueError
        Indices out of range, or more than one way of selecting.
    """
    _check_selection("term_mask", terms, columns, rows)
    n_r, n_c = data.n_rows, data.n_cols
    mask = np.zeros((n_r, n_c), dtype=bool)
    if terms is None and columns is None and rows is None:
        mask[:] = True
        return mask
    if terms is not None:
        for t in terms:
            i, j = (int(x) for x in t)
            if not (0 <= i < n_r and 0 <= j < n_c):
                raise ValueError(f"term ({i}, {j}) outside the {n_r} x {n_c} table")
            mask[i, j] = True
    elif columns is not None:
        for j in columns:
            if not 0 <= int(j) < n_c:
                raise ValueError(f"column {j} outside 0..{n_c - 1}")
            mask[:, int(j)] = True
    else:
        for i in rows:
            if not 0 <= int(i) < n_r:
                raise ValueError(f"row {i} outside 0..{n_r - 1}")
            mask[int(i), :] = True
    return mask


def _check_selection(owner: str, terms, columns, rows) -> None:
    """Selectors checked when a constraint is made (their range is checked against the
    table when the NLP is built)."""
    given = [n for n, x in (("terms", terms), ("columns", columns), ("rows", rows))
             if x is not None]
    if len(given) > 1:
        raise ValueError(f"{owner}: select terms with one of terms, columns or rows, not "
                         f"{' and '.join(given)}")
    for n, sel in (("columns", columns), ("rows", rows)):
        if sel is not None and any(int(i) != i or i < 0 for i in sel):
            raise ValueError(f"{owner}: {n} must be non-negative integers, got {list(sel)}")
    if terms is not None:
        for t in terms:
            if len(t) != 2 or any(int(i) != i or i < 0 for i in t):
                raise ValueError(f"{owner}: each of terms must be a (row, column) pair of "
                                 f"non-negative integers, got {t!r}")


@dataclass(frozen=True)
class MatchAt:
    """Exact match of ``Q~_ij(ik)`` at one reduced frequency (equality).

    Parameters
    ----------
    k : float
        Any k >= 0 (tabulated or not).
    terms, columns, rows : optional
        Which terms (default all); see :func:`term_mask`.
    part : {"real", "imag", "both"}
    value : complex array_like, optional
        Target ``Q(ik)`` per selected term (broadcast over the (n_rows, n_cols)
        table); default the tabulated value, which needs a tabulated k.
    """

    k: float
    terms: Sequence | None = None
    columns: Sequence | None = None
    rows: Sequence | None = None
    part: str = "both"
    value: object = None

    def __post_init__(self) -> None:
        k = float(self.k)
        if not (np.isfinite(k) and k >= 0):
            raise ValueError(f"MatchAt: k must be a finite k >= 0, got {self.k!r}")
        if self.part not in ("real", "imag", "both"):
            raise ValueError(f"MatchAt: part must be 'real', 'imag' or 'both', got "
                             f"{self.part!r}")
        _check_selection("MatchAt", self.terms, self.columns, self.rows)

    @property
    def name(self) -> str:
        return f"MatchAt(k={self.k:g}, {self.part})"


@dataclass(frozen=True)
class SlopeAtZero:
    """``dQ~_ij/d(ik)`` at k = 0 equal to a target (equality), e.g. on rigid-body columns.

    Parameters
    ----------
    terms, columns, rows : optional
        Which terms (default all).
    value : array_like, optional
        Target slope (real). Default: the table's limit ``lim Im Q(ik) / k``
        extrapolated from the lowest non-zero k (:func:`msopt.rigid.low_frequency`).
        The rigid-body columns carry this constraint already, with kinematically
        consistent targets (``Constraints.rigid_body``); selecting them again is an
        error.
    """

    terms: Sequence | None = None
    columns: Sequence | None = None
    rows: Sequence | None = None
    value: object = None

    def __post_init__(self) -> None:
        _check_selection("SlopeAtZero", self.terms, self.columns, self.rows)

    @property
    def name(self) -> str:
        return "SlopeAtZero"


@dataclass(frozen=True)
class A2Bound:
    """``-bound <= A2_ij <= bound`` on the selected terms (inequality)."""

    bound: float
    terms: Sequence | None = None
    columns: Sequence | None = None
    rows: Sequence | None = None

    def __post_init__(self) -> None:
        b = float(self.bound)
        if not (b >= 0):  # also NaN
            raise ValueError(f"A2Bound: bound must be >= 0 (|A2_ij| <= bound), got "
                             f"{self.bound!r}")
        _check_selection("A2Bound", self.terms, self.columns, self.rows)

    @property
    def name(self) -> str:
        return f"A2Bound({self.bound:g})"


@dataclass(frozen=True)
class RootBounds:
    """Bounds ``lower <= r_j <= upper < 0`` on free roots (replaces ``root_bounds``)."""

    lower: float
    upper: float

    def __post_init__(self) -> None:
        lo, hi = float(self.lower), float(self.upper)
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi < 0):
            raise ValueError(f"RootBounds needs lower < upper < 0 (stable roots), got "
                             f"lower = {self.lower!r}, upper = {self.upper!r}")

    @property
    def name(self) -> str:
        return f"RootBounds({self.lower:g}, {self.upper:g})"


@dataclass(frozen=True)
class Custom:
    """A user constraint ``lower <= func(approx) <= upper``.

    Parameters
    ----------
    func : callable
        Receives a :class:`SymbolicApproximation`, returns a CasADi expression
        (any shape; flattened).
    lower, upper : float or array_like
        Bounds (equal for an equality; ``-inf``/``inf`` for one-sided).
    name : str
    """

    func: Callable
    lower: object = 0.0
    upper: object = 0.0
    name: str = "custom"

    def __post_init__(self) -> None:
        if not callable(self.func):
            raise ValueError(f"Custom {self.name!r}: func must be callable, got "
                             f"{type(self.func).__name__}")
        lo, hi = np.asarray(self.lower, dtype=float), np.asarray(self.upper, dtype=float)
        if np.isnan(lo).any() or np.isnan(hi).any():
            raise ValueError(f"Custom {self.name!r}: lower and upper must not be NaN")
        try:
            bad = np.any(lo > hi)
        except ValueError:
            raise ValueError(f"Custom {self.name!r}: lower {lo.shape} and upper {hi.shape} do "
                             f"not broadcast") from None
        if bad:
            raise ValueError(f"Custom {self.name!r}: lower > upper ({self.lower!r} > "
                             f"{self.upper!r})")


@dataclass(frozen=True)
class FlutterPoint:
    """The fitted forces reproduce a flutter point (equalities, 2 n_s of them).

    A flutter point (speed ``V_f``, frequency ``omega_f``, eigenvector ``phi_f``)
    satisfies ``(-omega_f^2 M + i omega_f B + K - q_f Q(i k_f)) phi_f = 0`` with
    ``k_f = omega_f b / V_f``. The constraint

    .. math::

        \\tilde Q_{ss}(i k_f)\\, \\phi_f = Q_{ss}(i k_f)\\, \\phi_f

    (real and imaginary parts, ``Q(ik_f)`` interpolated as the p-k method does:
    :class:`msopt.flutter.QInterpolator`) makes ``i omega_f`` an eigenvalue of the
    state-space model at ``V_f`` with the same eigenvector: the model's flutter point
    is the p-k one, at any density (the density only sets ``q_f``).

    Parameters
    ----------
    speed : float
        Flutter speed ``V_f`` (units of the data).
    frequency : float
        Flutter frequency ``omega_f`` (rad/s), > 0.
    mode : array_like, shape (n_s,), complex
        The flutter eigenvector ``phi_f`` (any scaling).
    rho : float, optional
        The density of the point (informative: reported with it).
    """

    speed: float
    frequency: float
    mode: object
    rho: float | None = None

    def __post_init__(self) -> None:
        for name in ("speed", "frequency"):
            v = float(getattr(self, name))
            if not np.isfinite(v) or v <= 0:
                raise ValueError(f"FlutterPoint.{name} must be positive, got {v!r}")
            object.__setattr__(self, name, v)
        phi = np.atleast_1d(np.asarray(self.mode, dtype=complex))
        if phi.ndim != 1 or not np.isfinite(phi).all() or not np.abs(phi).max() > 0:
            raise ValueError("FlutterPoint.mode must be a finite, non-zero 1-D vector")
        object.__setattr__(self, "mode", phi)

    def k(self, b: float) -> float:
        """The reduced frequency ``omega_f b / V_f``."""
        return self.frequency * b / self.speed

    @property
    def name(self) -> str:
        return f"FlutterPoint(V={self.speed:.6g}, omega={self.frequency:.6g})"


@dataclass(frozen=True)
class PreserveFlutter:
    """One :class:`FlutterPoint` per p-k flutter crossing of a sweep of the table.

    Parameters
    ----------
    structure : msopt.aero.Structure
    rho : float
    velocities : array_like
        The speed sweep of :func:`msopt.flutter.pk_flutter`.
    interpolation : {"cubic", "linear"}
        As for the p-k method.
    first_only : bool
        Keep only the lowest flutter point (default: every crossing of the sweep).

    Notes
    -----
    The static behaviour needs no point of its own: with the k = 0 match (the default)
    ``Q~(0) = Q(0)``, so static divergence and control effectiveness of the model are
    those of the table.
    """

    structure: object
    rho: float
    velocities: object
    interpolation: str = "cubic"
    first_only: bool = False

    def points(self, data: AeroData) -> list:
        """The flutter points of the p-k sweep on ``data``.

        Raises
        ------
        ValueError
            No flutter crossing in the sweep.
        """
        from ..flutter import pk_flutter

        res = pk_flutter(data, self.structure, self.rho, self.velocities,
                         interpolation=self.interpolation)
        return self.points_of(res)

    def points_of(self, res) -> list:
        """The flutter points of a p-k result of this sweep (as :meth:`points`, without
        running the p-k method again).

        Parameters
        ----------
        res : msopt.flutter.FlutterResult
            ``pk_flutter`` on the table with this structure, density and sweep.

        Returns
        -------
        list of FlutterPoint

        Raises
        ------
        ValueError
            No flutter crossing in the sweep.
        """
        if not res.flutter:
            v = np.asarray(self.velocities, dtype=float)
            raise ValueError(f"PreserveFlutter: no p-k flutter point between V = {v[0]:g} and "
                             f"{v[-1]:g} to preserve")
        pts = [FlutterPoint(speed=f["speed"], frequency=f["frequency_rad_s"], mode=phi,
                            rho=self.rho)
               for f, phi in zip(res.flutter, res.flutter_modes, strict=True)]
        return pts[:1] if self.first_only else pts

    @property
    def name(self) -> str:
        return "PreserveFlutter"
