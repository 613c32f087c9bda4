"""Constraints beyond the paper's, for the joint NLP fit (:func:`msopt.fit.fit_nlp`).

Each constraint is a small frozen dataclass; :func:`msopt.fit.fit_nlp` takes a
sequence of them as ``extra``. Built-ins:

* :class:`MatchAt` - exact match of ``Q~_ij(ik)`` at any k (real, imaginary or both);
* :class:`SlopeAtZero` - ``dQ~/d(ik)`` at k -> 0 equal to the table's (rigid-body
  columns, the paper's ``k_g = k_2`` trick done exactly);
* :class:`A2Bound` - ``|A2_ij| <= c``;
* :class:`HighFrequencyDamping` - ``A1_ii <= 0``: no aerodynamic anti-damping beyond the
  table;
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
    res.extra_violations       # by name: "MatchAt(k=0.35, real)", "trace A2"
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ..aero import AeroData
from .linear import LinearRows

__all__ = [
    "SymbolicApproximation", "MatchAt", "SlopeAtZero", "A2Bound", "RootBounds", "Custom",
    "FlutterPoint", "PreserveFlutter", "HighFrequencyDamping", "term_mask", "linear_rows_of",
]


class SymbolicApproximation:
    """Symbolic approximation handed to :class:`Custom` constraints.

    Built by :func:`msopt.fit.fit_nlp`, not by users; every argument is keyword-only and
    kept as the attribute of the same name.

    Parameters
    ----------
    A0, A1, A2 : casadi.SX or casadi.MX, shape (n_rows, n_cols)
        The coefficient matrices of Eq. 4. SX for small problems, MX for large ones
        (``NLPSettings.expand``); write constraints with operations both support
        (arithmetic, ``casadi.mtimes``, indexing, ``casadi.sumsqr`` ...).
    D : casadi.SX or casadi.MX, shape (n_rows, m)
        The lag coefficients on the left.
    E : casadi.SX or casadi.MX, shape (m, n_cols)
        The lag coefficients on the right.
    R : casadi.SX, casadi.MX or casadi.DM, shape (m, 1)
        The roots, the diagonal of R (decision variables when they are free, a
        constant ``DM`` otherwise).
    data : AeroData
        The table being fitted.
    chained : ndarray of bool, shape (m - 1,), optional
        Chained neighbouring roots (:class:`~msopt.fit.lags.LagBasis`: R upper
        bidiagonal with ``c_l = sqrt(r_l r_{l+1})`` above chained roots, which may then
        coincide). Default none: R diagonal.
    """

    def __init__(self, *, A0, A1, A2, D, E, R, data: AeroData, chained=None):
        self.A0, self.A1, self.A2, self.D, self.E, self.R = A0, A1, A2, D, E, R
        self.data = data
        m = int(D.shape[1])
        self.chained = (np.zeros(max(m - 1, 0), dtype=bool) if chained is None
                        else np.asarray(chained, dtype=bool).ravel().copy())
        if self.chained.size != max(m - 1, 0):
            raise ValueError(f"chained must have m - 1 = {m - 1} entries, got "
                             f"{self.chained.size}")

    def _functions(self, R):
        """The lag functions of a chained R: their (p, q) and, per function, the product
        of the ``c_l`` (expressions of the roots ``R``)."""
        import casadi as ca

        m = int(self.D.shape[1])
        chain = np.concatenate([[0], np.cumsum(~self.chained)]).astype(int)
        c = [ca.sqrt(R[lv] * R[lv + 1]) if self.chained[lv] else None
             for lv in range(m - 1)]
        out = []
        for p in range(m):
            num = 1.0
            for q in range(p, m):
                if chain[q] != chain[p]:
                    break
                if q > p:
                    num = num * c[q - 1]
                out.append((p, q, num))
        return out

    def _chained_values(self, k: float | None):
        """``Re, Im B(ik)`` (or, for ``k = None``, the slope ``B'(0)`` and zeros): the
        (m, m) matrices, upper triangular within each chain, of the lag functions of a
        chained R, from one call of a scalar CasADi function of the roots (its
        derivatives stay cheap inside a matrix graph)."""
        import casadi as ca

        m = int(self.D.shape[1])
        r = ca.SX.sym("r", m)
        Bre, Bim = ca.SX(m, m), ca.SX(m, m)
        for p, q, num in self._functions(r):
            if k is None:  # slope at s = 0: prod c / prod (-r)
                den = 1.0
                for lv in range(p, q + 1):
                    den = den * (-r[lv])
                Bre[p, q] = num / den
                continue
            a, b = 0.0, k * num  # s * prod c at s = ik, then one 1 / (ik - r_l) at a time
            for lv in range(p, q + 1):
                den = k**2 + r[lv] ** 2
                fr, fi = -r[lv] / den, -k / den
                a, b = a * fr - b * fi, a * fi + b * fr
            Bre[p, q], Bim[p, q] = a, b
        f = ca.Function("lag_functions", [r], [Bre, Bim])
        return f(self.R)

    def _lag_products(self, B):
        """``D B E`` for the (m, m) matrix ``B`` of lag-function values."""
        import casadi as ca

        return ca.mtimes(ca.mtimes(self.D, B), self.E)

    def Q(self, k: float):
        """Real and imaginary parts of ``Q~(ik)`` (Eq. 19-20; with chained roots the lag
        part ``sum_f B_f(ik) D_{:, p_f} E_{q_f, :}`` of :class:`~msopt.fit.lags.LagBasis`).

        Parameters
        ----------
        k : float
            Reduced frequency, any value >= 0 (tabulated or not).

        Returns
        -------
        re, im : casadi.SX or casadi.MX, shape (n_rows, n_cols)
            ``Re Q~(ik)`` and ``Im Q~(ik)`` as expressions of the decision variables.
        """
        import casadi as ca

        k = float(k)
        poly_re = self.A0 - k**2 * self.A2
        poly_im = k * self.A1
        if self.chained.any():
            cre, cim = self._chained_values(k)
            return (poly_re + self._lag_products(cre), poly_im + self._lag_products(cim))
        den = k**2 + self.R**2
        cf = (k**2 / den).T
        cg = (-k * self.R / den).T
        n_r = self.D.shape[0]
        re = poly_re + ca.mtimes(self.D * ca.repmat(cf, n_r, 1), self.E)
        im = poly_im + ca.mtimes(self.D * ca.repmat(cg, n_r, 1), self.E)
        return re, im

    def slope_at_zero(self):
        """``dQ~/d(ik)`` at k = 0: ``A1 - D R^-1 E`` (real), an (n_rows, n_cols) expression."""
        import casadi as ca

        if self.chained.any():
            return self.A1 + self._lag_products(self._chained_values(None)[0])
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
                raise ValueError(f"terms: term ({i}, {j}) outside the {n_r} x {n_c} table")
            mask[i, j] = True
    elif columns is not None:
        for j in columns:
            if not 0 <= int(j) < n_c:
                raise ValueError(f"columns: column {j} outside 0..{n_c - 1}")
            mask[:, int(j)] = True
    else:
        for i in rows:
            if not 0 <= int(i) < n_r:
                raise ValueError(f"rows: row {i} outside 0..{n_r - 1}")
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
        if sel is not None and (isinstance(sel, str) or not np.iterable(sel)
                                or not all(_index(i) for i in sel)):
            raise ValueError(f"{owner}: {n} must be non-negative integers, got {sel!r}")
    if terms is not None:
        if isinstance(terms, str) or not np.iterable(terms):
            raise ValueError(f"{owner}: terms must be (row, column) pairs, got {terms!r}")
        for t in terms:
            if isinstance(t, str) or not np.iterable(t) or len(t) != 2 \
                    or not all(_index(i) for i in t):
                raise ValueError(f"{owner}: each of terms must be a (row, column) pair of "
                                 f"non-negative integers, got {t!r}")


def _index(i) -> bool:
    """Whether ``i`` is a non-negative integer index (not a bool, string or fraction)."""
    return isinstance(i, int | np.integer) and not isinstance(i, bool) and i >= 0


def linear_rows_of(c, data: AeroData, table) -> LinearRows:
    """The :class:`~msopt.fit.linear.LinearRows` of an extra constraint ``c`` (a built-in
    or a user's own type with a ``linear_rows(data, table)`` method), checked against the
    table's size.

    Parameters
    ----------
    c : object
        The constraint.
    data : AeroData
        The table.
    table : ConstraintTable
        Its resolved table constraints (some constraint types check against them).

    Returns
    -------
    LinearRows

    Raises
    ------
    TypeError
        ``c`` is not a constraint type.
    """
    make = getattr(c, "linear_rows", None)
    if not callable(make):
        raise TypeError(
            f"extra constraints must be MatchAt, SlopeAtZero, A2Bound, RootBounds, "
            f"FlutterPoint, PreserveFlutter, Custom or a type with a linear_rows(data, "
            f"table) method, got {type(c).__name__}"
        )
    rows = make(data, table)
    if not isinstance(rows, LinearRows):
        raise TypeError(f"{type(c).__name__}.linear_rows must return a LinearRows, got "
                        f"{type(rows).__name__}")
    rows.check(data.n_rows, data.n_cols)
    return rows


def _check_duplicate(data, table, ell, mask, part, target) -> None:
    """Refuse a MatchAt at tabulated ``k[ell]`` on a part the table already matches there."""
    t = table
    for kind, name in (("real", "real"), ("imag", "imaginary")):
        if part not in (kind, "both"):
            continue
        if kind == "real":
            has = (t.kf_index == ell) | ((t.k0 & ~t.a0_set) if t.k0_index == ell else False)
            table_val = data.Q[ell].real
            tv = np.asarray(target).real
        else:
            has = t.kg_index == ell
            table_val = data.Q[ell].imag
            tv = np.asarray(target).imag
        both = mask & has
        if both.any():
            i, j = np.argwhere(both)[0]
            same = np.isclose(tv[i, j], table_val[i, j], rtol=1e-12, atol=0)
            what = "duplicates" if same else "contradicts"
            raise ValueError(
                f"MatchAt(k={data.k[ell]:g}, {part}) {what} the table constraint on "
                f"term ({i}, {j}): its {name} part is already matched at that k"
                + ("" if same else f" to {table_val[i, j]!r}, not {tv[i, j]!r}")
            )


# problem-file rows ([[fit.extra]]) of the built-in constraints: each class names its keys
# (ROW_KEYS: key -> TOML types, ROW_REQUIRED) and builds itself from a row (from_row)
_NUM = (int, float)
_SEL_KEYS = {"terms": (list,), "columns": (list,), "rows": (list,)}


def _selection(row: dict) -> dict:
    """The ``terms`` / ``columns`` / ``rows`` keys of a problem-file row."""
    sel = {k: row[k] for k in _SEL_KEYS if k in row}
    if "terms" in sel:
        sel["terms"] = [tuple(x) if isinstance(x, list) else x for x in sel["terms"]]
    return sel


def _numbers(owner: str, key: str, v) -> np.ndarray:
    """A row's number or list of numbers as a float array, finite (not booleans or
    strings)."""
    flat = v if isinstance(v, list) else [v]
    if not flat or any(isinstance(x, bool) or not isinstance(x, int | float)
                       or not np.isfinite(x) for x in flat):
        raise ValueError(f"{owner}: {key} must be finite numbers, got {v!r}")
    return np.asarray(v, dtype=float)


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

    ROW_KEYS = {"k": _NUM, "part": (str,), "value_real": _NUM + (list,),
                "value_imag": _NUM + (list,), **_SEL_KEYS}
    ROW_REQUIRED = ("k",)

    @classmethod
    def from_row(cls, row: dict) -> MatchAt:
        """The constraint of a ``[[fit.extra]]`` row (``value_real``/``value_imag``: the
        target's parts).

        Parameters
        ----------
        row : dict
            The row without its ``type``.

        Returns
        -------
        MatchAt
        """
        val = None
        if "value_real" in row or "value_imag" in row:
            re, im = (_numbers("MatchAt", key, row.get(key, 0.0))
                      for key in ("value_real", "value_imag"))
            try:
                val = re + 1j * im
            except ValueError:
                raise ValueError(f"MatchAt: value_real ({re.size}) and value_imag "
                                 f"({im.size}) differ in length") from None
        return cls(k=row["k"], part=row.get("part", "both"), value=val, **_selection(row))

    def __post_init__(self) -> None:
        k = float(self.k)
        if not (np.isfinite(k) and k >= 0):
            raise ValueError(f"MatchAt: k must be a finite k >= 0, got {self.k!r}")
        if self.part not in ("real", "imag", "both"):
            raise ValueError(f"MatchAt: part must be 'real', 'imag' or 'both', got "
                             f"{self.part!r}")
        if self.value is not None:
            v = np.asarray(self.value)
            if not np.issubdtype(v.dtype, np.number) or not np.isfinite(v).all():
                raise ValueError(f"MatchAt: value must be finite numbers, got {self.value!r}")
        _check_selection("MatchAt", self.terms, self.columns, self.rows)

    @property
    def name(self) -> str:
        return f"MatchAt(k={self.k:g}, {self.part})"

    def linear_rows(self, data: AeroData, table) -> LinearRows:
        """One equality per selected term and part (:class:`~msopt.fit.linear.LinearRows`).

        Parameters
        ----------
        data : AeroData
            The table being fitted.
        table : ConstraintTable
            Its resolved table constraints (:meth:`~msopt.constraints.Constraints.resolve`):
            at a tabulated k, a part they already match there is refused.

        Returns
        -------
        LinearRows

        Raises
        ------
        ValueError
            No ``value`` at an untabulated k; terms outside the table; a part that the
            table constraints already match at that k (a duplicate or a contradiction).
        """
        k = float(self.k)
        mask = term_mask(data, self.terms, self.columns, self.rows)
        hit = np.flatnonzero(np.isclose(data.k, k, rtol=1e-12, atol=0))
        if hit.size:
            k = float(data.k[hit[0]])  # the tabulated value itself
        if self.value is None:
            if hit.size == 0:
                raise ValueError(
                    f"MatchAt(k={k:g}) needs a value: k is not tabulated "
                    f"(table k = {np.array2string(data.k, separator=', ')})"
                )
            target = data.Q[hit[0]]
        else:
            target = np.broadcast_to(np.asarray(self.value, dtype=complex), mask.shape)
        if hit.size:
            _check_duplicate(data, table, int(hit[0]), mask, self.part, target)
        jj, ii = np.nonzero(mask.T)  # the terms in column-major order
        parts = [(kd, tv) for kd, tv, name in ((0, target.real, "real"),
                                              (1, target.imag, "imag"))
                 if self.part in (name, "both")]
        row, val, kind, col = [], [], [], []
        for kd, tv in parts:
            row.append(ii)
            col.append(jj)
            kind.append(np.full(ii.size, kd))
            val.append(tv[ii, jj])
        row, col, kind, val = (np.concatenate(x) for x in (row, col, kind, val))
        n = row.size
        return LinearRows(name=self.name, row=row, lower=val, upper=val, con=np.arange(n),
                          col=col, kind=kind, k=np.full(n, k), weight=np.ones(n))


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

    ROW_KEYS = dict(_SEL_KEYS)
    ROW_REQUIRED = ()

    @classmethod
    def from_row(cls, row: dict) -> SlopeAtZero:
        """The constraint of a ``[[fit.extra]]`` row.

        Parameters
        ----------
        row : dict
            The row without its ``type``.

        Returns
        -------
        SlopeAtZero
        """
        return cls(**_selection(row))

    def __post_init__(self) -> None:
        _check_selection("SlopeAtZero", self.terms, self.columns, self.rows)

    @property
    def name(self) -> str:
        return "SlopeAtZero"

    def linear_rows(self, data: AeroData, table) -> LinearRows:
        """One equality per selected term (:class:`~msopt.fit.linear.LinearRows`).

        Parameters
        ----------
        data : AeroData
            The table being fitted.
        table : ConstraintTable
            Its resolved table constraints (:meth:`~msopt.constraints.Constraints.resolve`):
            terms whose slope they already fix cannot be selected.

        Returns
        -------
        LinearRows

        Raises
        ------
        ValueError
            A selected term whose slope the table constraints already fix (rigid-body
            columns).
        """
        mask = term_mask(data, self.terms, self.columns, self.rows)
        both = mask & table.slope_set
        if both.any():
            i, j = np.argwhere(both)[0]
            raise ValueError(
                f"SlopeAtZero duplicates the rigid-body slope constraint of the table on "
                f"term ({i}, {j}) (Constraints.rigid_body); select other terms or pass "
                f"rigid_body=False"
            )
        if self.value is None:
            from ..rigid import low_frequency

            target = low_frequency(data).slope
        else:
            target = np.broadcast_to(np.asarray(self.value, dtype=float), mask.shape)
        jj, ii = np.nonzero(mask.T)
        n = ii.size
        return LinearRows(name=self.name, row=ii, lower=target[ii, jj], upper=target[ii, jj],
                          con=np.arange(n), col=jj, kind=np.full(n, 2), k=np.zeros(n),
                          weight=np.ones(n))


@dataclass(frozen=True)
class A2Bound:
    """``-bound <= A2_ij <= bound`` on the selected terms (inequality).

    Give at most one of ``terms``, ``columns`` and ``rows`` (:func:`term_mask`); with
    none, every term is bounded.

    Parameters
    ----------
    bound : float
        Largest allowed ``|A2_ij|``, >= 0 (0 is ``A2_ij = 0``).
    terms : sequence of (int, int), optional
        ``(row, column)`` pairs of the bounded terms.
    columns : sequence of int, optional
        Columns whose every term is bounded.
    rows : sequence of int, optional
        Rows whose every term is bounded.

    Raises
    ------
    ValueError
        A negative or NaN ``bound``, or a bad selection.
    """

    bound: float
    terms: Sequence | None = None
    columns: Sequence | None = None
    rows: Sequence | None = None

    ROW_KEYS = {"bound": _NUM, **_SEL_KEYS}
    ROW_REQUIRED = ("bound",)

    @classmethod
    def from_row(cls, row: dict) -> A2Bound:
        """The constraint of a ``[[fit.extra]]`` row.

        Parameters
        ----------
        row : dict
            The row without its ``type``.

        Returns
        -------
        A2Bound
        """
        return cls(bound=row["bound"], **_selection(row))

    def __post_init__(self) -> None:
        b = float(self.bound)
        if not (b >= 0):  # also NaN
            raise ValueError(f"A2Bound: bound must be >= 0 (|A2_ij| <= bound), got "
                             f"{self.bound!r}")
        _check_selection("A2Bound", self.terms, self.columns, self.rows)

    @property
    def name(self) -> str:
        return f"A2Bound({self.bound:g})"

    def linear_rows(self, data: AeroData, table) -> LinearRows:
        """One inequality ``|A2_ij| <= bound`` per selected term.

        Parameters
        ----------
        data : AeroData
            The table being fitted.
        table : ConstraintTable
            Its resolved table constraints (:meth:`~msopt.constraints.Constraints.resolve`);
            unused here.

        Returns
        -------
        LinearRows

        Raises
        ------
        ValueError
            Terms outside the table.
        """
        mask = term_mask(data, self.terms, self.columns, self.rows)
        jj, ii = np.nonzero(mask.T)
        n = ii.size
        b = float(self.bound)
        return LinearRows(name=self.name, row=ii, lower=-b, upper=b, con=np.arange(n),
                          col=jj, kind=np.full(n, 3), k=np.zeros(n), weight=np.ones(n))


@dataclass(frozen=True)
class HighFrequencyDamping:
    """No aerodynamic anti-damping where the approximation extrapolates beyond the table:
    ``A1_ii <= limit`` on the diagonal of the selected structural modes (inequality).

    As k grows without bound ``Im Q~_ii(ik) / k -> A1_ii`` (the lag terms' share falls
    off as ``1/k``), so a positive ``A1_ii`` is a negative aerodynamic damping of mode i
    at frequencies above the table's; a fit may place one there, the table cannot tell.
    Its symptom is a state-space root unstable at a reduced frequency beyond ``k_max``
    (reported as such by :func:`msopt.flutter.statespace_flutter`), and this constraint
    is its remedy. It costs some accuracy inside the table (a larger eps_t).

    Parameters
    ----------
    modes : sequence of int, optional
        Structural modes (rows and columns of Q_ss); default the elastic ones (not
        ``AeroData.rigid_modes``, whose slope at k = 0 the rigid-body constraints set).
    limit : float
        Upper bound of ``A1_ii`` (default 0).
    """

    modes: Sequence | None = None
    limit: float = 0.0

    ROW_KEYS = {"modes": (list,), "limit": _NUM}
    ROW_REQUIRED = ()

    @classmethod
    def from_row(cls, row: dict) -> HighFrequencyDamping:
        """The constraint of a ``[[fit.extra]]`` row.

        Parameters
        ----------
        row : dict
            The row without its ``type``.

        Returns
        -------
        HighFrequencyDamping
        """
        return cls(**row)

    def __post_init__(self) -> None:
        if not np.isfinite(float(self.limit)):
            raise ValueError(f"HighFrequencyDamping: limit must be finite, got {self.limit!r}")
        if self.modes is not None and (isinstance(self.modes, str) or not np.iterable(
                self.modes) or not all(_index(i) for i in self.modes)):
            raise ValueError(f"HighFrequencyDamping: modes must be non-negative integers, got "
                             f"{list(self.modes)}")

    @property
    def name(self) -> str:
        return f"HighFrequencyDamping({self.limit:g})"

    def linear_rows(self, data: AeroData, table) -> LinearRows:
        """One inequality ``A1_ii <= limit`` per selected mode.

        Parameters
        ----------
        data : AeroData
            The table being fitted.
        table : ConstraintTable
            Its resolved table constraints (:meth:`~msopt.constraints.Constraints.resolve`);
            unused here.

        Returns
        -------
        LinearRows

        Raises
        ------
        ValueError
            A mode outside the structural modes.
        """
        if self.modes is None:
            modes = [i for i in range(data.n_s) if i not in set(data.rigid_modes)]
        else:
            modes = [int(i) for i in self.modes]
            bad = [i for i in modes if i >= data.n_s]
            if bad:
                raise ValueError(f"HighFrequencyDamping: mode {bad[0]} outside the "
                                 f"{data.n_s} structural modes")
        n = len(modes)
        return LinearRows(name=self.name, row=modes, lower=-np.inf, upper=float(self.limit),
                          con=np.arange(n), col=modes, kind=np.full(n, 4), k=np.zeros(n),
                          weight=np.ones(n))


@dataclass(frozen=True)
class RootBounds:
    """Bounds ``lower <= r_j <= upper < 0`` on free roots (replaces ``root_bounds``).

    Parameters
    ----------
    lower : float
        Lower bound of every free root (the most negative allowed), finite.
    upper : float
        Upper bound of every free root, ``lower < upper < 0`` (stable roots).

    Raises
    ------
    ValueError
        Bounds that are not finite or not ``lower < upper < 0``.
    """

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

    ROW_KEYS = {"speed": _NUM, "frequency": _NUM, "mode_real": (list,), "mode_imag": (list,),
                "rho": _NUM}
    ROW_REQUIRED = ("speed", "frequency", "mode_real")

    @classmethod
    def from_row(cls, row: dict) -> FlutterPoint:
        """The constraint of a ``[[fit.extra]]`` row (``mode_real``/``mode_imag``: the
        eigenvector's parts).

        Parameters
        ----------
        row : dict
            The row without its ``type``.

        Returns
        -------
        FlutterPoint
        """
        re = _numbers("FlutterPoint", "mode_real", row["mode_real"])
        im = _numbers("FlutterPoint", "mode_imag", row.get("mode_imag", [0.0] * re.size))
        if im.shape != re.shape:
            raise ValueError(f"FlutterPoint: mode_real ({re.size}) and mode_imag ({im.size}) "
                             f"differ in length")
        return cls(speed=row["speed"], frequency=row["frequency"], mode=re + 1j * im,
                   rho=row.get("rho"))

    def __post_init__(self) -> None:
        for name in ("speed", "frequency"):
            v = float(getattr(self, name))
            if not np.isfinite(v) or v <= 0:
                raise ValueError(f"FlutterPoint.{name} must be positive, got {v!r}")
            object.__setattr__(self, name, v)
        if self.rho is not None and (isinstance(self.rho, bool | str) or not np.isscalar(
                self.rho) or np.iscomplexobj(self.rho) or not (np.isfinite(self.rho)
                                                              and self.rho > 0)):
            raise ValueError(f"FlutterPoint.rho must be positive, got {self.rho!r}")
        phi = np.atleast_1d(np.asarray(self.mode, dtype=complex))
        if phi.ndim != 1 or not np.isfinite(phi).all() or not np.abs(phi).max() > 0:
            raise ValueError("FlutterPoint.mode must be a finite, non-zero 1-D vector")
        object.__setattr__(self, "mode", phi)

    def k(self, b: float) -> float:
        """The reduced frequency ``omega_f b / V_f``.

        Parameters
        ----------
        b : float
            Reference semichord of the table (``AeroData.b``), units of the speed's
            length.

        Returns
        -------
        float
        """
        return self.frequency * b / self.speed

    @property
    def name(self) -> str:
        return f"FlutterPoint(V={self.speed:.6g}, omega={self.frequency:.6g})"

    def linear_rows(self, data: AeroData, table) -> LinearRows:
        """``Q~_ss(ik_f) phi = Q_ss(ik_f) phi``: the real parts of the n_s rows, then the
        imaginary parts (:class:`~msopt.fit.linear.LinearRows`), with ``phi`` scaled to a
        largest entry of 1.

        Parameters
        ----------
        data : AeroData
            The table being fitted.
        table : ConstraintTable
            Its resolved table constraints (:meth:`~msopt.constraints.Constraints.resolve`):
            a point at a tabulated k where they match every structural term is refused.

        Returns
        -------
        LinearRows

        Raises
        ------
        ValueError
            A mode of the wrong size, or a tabulated ``k_f`` at which the table
            constraints already match every structural term.
        """
        from ..interp import QInterpolator

        n = data.n_s
        if self.mode.size != n:
            raise ValueError(f"{self.name}: mode has {self.mode.size} entries, the table has "
                             f"n_s = {n} structural modes")
        k = self.k(data.b)
        phi = self.mode / self.mode[np.argmax(np.abs(self.mode))]  # largest entry 1 (real)
        hit = np.flatnonzero(data.k == k)
        if hit.size:
            ell = int(hit[0])
            t = table
            re_on = (t.kf_index[:n, :n] == ell) | (t.k0[:n, :n] & (t.k0_index == ell))
            if re_on.all() and (t.kg_index[:n, :n] == ell).all():
                raise ValueError(f"{self.name} is at a tabulated k = {k:g} where the table "
                                 f"constraints already match every structural term")
        target = QInterpolator(data)(k) @ phi
        i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
        i, j = i.ravel(), j.ravel()
        pr, pi = phi.real[j], phi.imag[j]
        # Re: sum_j (phi_r Re Q~ - phi_i Im Q~); Im: sum_j (phi_i Re Q~ + phi_r Im Q~)
        con = np.concatenate([i, i, n + i, n + i])
        kind = np.concatenate([np.zeros_like(i), np.ones_like(i)] * 2)
        w = np.concatenate([pr, -pi, pi, pr])
        keep = w != 0.0
        tv = np.concatenate([target.real, target.imag])
        return LinearRows(name=self.name, row=np.r_[np.arange(n), np.arange(n)], lower=tv,
                          upper=tv, con=con[keep], col=np.tile(j, 4)[keep],
                          kind=kind[keep], k=np.full(int(keep.sum()), k), weight=w[keep])


@dataclass(frozen=True)
class PreserveFlutter:
    """One :class:`FlutterPoint` per flutter crossing of a p-k result on the table.

    Parameters
    ----------
    flutter : msopt.flutter.FlutterResult
        :func:`msopt.flutter.pk_flutter` on the table, with the structure and speed sweep
        the fit is for (the p-k run is not repeated: ``msopt build`` and
        :func:`msopt.spec.run_fit` pass their baseline).
    first_only : bool
        Keep only the lowest flutter point (default: every crossing of the sweep).

    Notes
    -----
    The static behaviour needs no point of its own: with the k = 0 match (the default)
    ``Q~(0) = Q(0)``, so static divergence and control effectiveness of the model are
    those of the table.

    Examples
    --------
    >>> from problems import typical_section
    >>> from msopt.flutter import pk_flutter
    >>> p = typical_section.load()
    >>> keep = PreserveFlutter(pk_flutter(p.aero, p.structure, p.rho, p.velocities))
    >>> [round(pt.speed, 1) for pt in keep.points()]
    [173.3]
    """

    flutter: object
    first_only: bool = False

    def __post_init__(self) -> None:
        method = getattr(self.flutter, "method", None)
        if method != "pk":
            raise TypeError(f"PreserveFlutter.flutter must be a p-k result on the table "
                            f"(msopt.flutter.pk_flutter), got "
                            f"{type(self.flutter).__name__} (method {method!r})")

    def points(self, data: AeroData | None = None) -> list:
        """The flutter points of the p-k result.

        Parameters
        ----------
        data : AeroData, optional
            The table being fitted (unused: the points are the result's).

        Returns
        -------
        list of FlutterPoint

        Raises
        ------
        ValueError
            No flutter crossing in the sweep.
        """
        res = self.flutter
        v = np.asarray(res.velocities, dtype=float)
        if not res.flutter:
            raise ValueError(f"PreserveFlutter: no p-k flutter point between V = {v[0]:g} and "
                             f"{v[-1]:g} to preserve")
        rho = float(2.0 * res.dynamic_pressures[0] / v[0] ** 2)
        pts = [FlutterPoint(speed=f["speed"], frequency=f["frequency_rad_s"], mode=phi,
                            rho=rho)
               for f, phi in zip(res.flutter, res.flutter_modes, strict=True)]
        return pts[:1] if self.first_only else pts

    @property
    def name(self) -> str:
        return "PreserveFlutter"


# the constraint types of [[fit.extra]] rows, by their ``type`` name
ROW_TYPES = {c.__name__: c for c in (MatchAt, SlopeAtZero, A2Bound, HighFrequencyDamping,
                                     FlutterPoint)}
