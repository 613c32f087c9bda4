"""Linear constraints on the terms of the approximation, in one encoding for every fit.

For fixed roots each value the built-in constraints of :mod:`msopt.fit.custom` restrict
is linear in the coefficients ``a_ij = (A0, A1, A2)_ij`` and the lag coefficients
``v_ij`` (``v_ij,p = D_ip E_pj``) of the terms of one row i of Q~: the real or imaginary
part of ``Q~_ij(ik)`` (Eq. 19-20), the slope ``dQ~_ij / d(ik)`` at k = 0, or ``A2_ij``.
A scalar constraint is a weighted sum of such values over the columns j of its row,

.. math::

    \\ell \\le \\sum_e w_e \\left( z_e^T a_{i j_e} + \\phi_e(R)^T v_{i j_e} \\right)
    \\le u ,

with ``z_e`` and ``phi_e`` the coefficient and lag-basis rows of the value's kind at its
k (:func:`basis_rows`). :class:`LinearRows` holds a set of such constraints. The joint
NLP (:func:`msopt.fit.fit_nlp`) builds its CasADi rows and their exact Hessian from it,
and the variable projection (:mod:`msopt.fit.varpro`) eliminates the constraints row by
row together with D, so constrained fits take the same path as free ones. A user's own
constraint type takes that path too when it has a method
``linear_rows(data, table) -> LinearRows``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .lags import LagBasis

__all__ = ["LinearRows", "KINDS", "basis_rows"]

KINDS = ("re", "im", "slope", "a2", "a1")
"""Value kinds of an entry: real part of Q~ at k, imaginary part at k, slope at k = 0,
``A2``, ``A1`` (the limit of ``Im Q~(ik) / k`` as k grows without bound)."""


def _int_array(x, name):
    a = np.atleast_1d(np.asarray(x))
    if a.size and (a.dtype.kind not in "iu" and not np.all(np.mod(a, 1) == 0)):
        raise ValueError(f"LinearRows.{name} must hold integers, got {a.tolist()}")
    return a.astype(np.int64).ravel()


def _float_array(x, name, n):
    a = np.broadcast_to(np.asarray(x, dtype=float), (n,)).astype(float)
    if np.isnan(a).any():
        raise ValueError(f"LinearRows.{name} must not be NaN")
    return a


@dataclass(frozen=True, eq=False)
class LinearRows:
    """Scalar linear constraints ``lower <= sum_e w_e value_e <= upper`` on one row each.

    Parameters
    ----------
    name : str
        Name of the constraint set (the key of ``FitResult.extra_violations``).
    row : array_like of int, shape (n_con,)
        Row i of Q~ of each scalar constraint.
    lower, upper : float or array_like, shape (n_con,)
        Bounds (equal for an equality).
    con, col, kind, k, weight : array_like, shape (n_ent,)
        The entries: the constraint they belong to, their column j, their kind (an index
        into :data:`KINDS`), their reduced frequency (ignored for ``"slope"`` and
        ``"a2"``) and their weight ``w_e``.
    """

    name: str
    row: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    con: np.ndarray
    col: np.ndarray
    kind: np.ndarray
    k: np.ndarray
    weight: np.ndarray

    def __post_init__(self) -> None:
        row = _int_array(self.row, "row")
        n = row.size
        object.__setattr__(self, "row", row)
        object.__setattr__(self, "lower", _float_array(self.lower, "lower", n))
        object.__setattr__(self, "upper", _float_array(self.upper, "upper", n))
        con, col, kind = (_int_array(getattr(self, f), f) for f in ("con", "col", "kind"))
        ne = con.size
        k = _float_array(self.k, "k", ne)
        w = _float_array(self.weight, "weight", ne)
        if col.size != ne or kind.size != ne:
            raise ValueError(f"LinearRows {self.name!r}: con, col, kind, k and weight must "
                             f"have one entry each, got sizes {ne}, {col.size}, {kind.size}")
        if ne and (con.min() < 0 or con.max() >= n):
            raise ValueError(f"LinearRows {self.name!r}: con must index the {n} constraints")
        if ne and (kind.min() < 0 or kind.max() >= len(KINDS)):
            raise ValueError(f"LinearRows {self.name!r}: kind must index {KINDS}")
        if (self.lower > self.upper).any():
            c = int(np.argmax(self.lower > self.upper))
            raise ValueError(f"LinearRows {self.name!r}: lower bound above upper bound "
                             f"({self.lower[c]} > {self.upper[c]}) in constraint {c}")
        if not (np.isfinite(k).all() and (k >= 0).all()):
            raise ValueError(f"LinearRows {self.name!r}: k must be finite and >= 0")
        for f, v in (("con", con), ("col", col), ("kind", kind), ("k", k), ("weight", w)):
            object.__setattr__(self, f, v)

    @property
    def n_con(self) -> int:
        """Number of scalar constraints."""
        return int(self.row.size)

    @property
    def equality(self) -> np.ndarray:
        """Per constraint: ``lower == upper``."""
        return self.lower == self.upper

    def check(self, n_rows: int, n_cols: int) -> None:
        """Refuse rows or columns outside an ``n_rows x n_cols`` table.

        Parameters
        ----------
        n_rows, n_cols : int
            The shape of the table's Q (per reduced frequency).

        Raises
        ------
        ValueError
            A row or column index outside the table, named with the constraint set.
        """
        if self.n_con and (self.row.min() < 0 or self.row.max() >= n_rows):
            raise ValueError(f"LinearRows {self.name!r}: row outside 0..{n_rows - 1}")
        if self.col.size and (self.col.min() < 0 or self.col.max() >= n_cols):
            raise ValueError(f"LinearRows {self.name!r}: column outside 0..{n_cols - 1}")

    def groups(self):
        """The distinct ``(kind, k)`` of the entries, each with the positions of its
        entries (kinds without a frequency get k = 0)."""
        kk = np.where(self.kind < 2, self.k, 0.0)
        keys = sorted({(int(a), float(b)) for a, b in zip(self.kind, kk, strict=True)})
        return [(a, b, np.flatnonzero((self.kind == a) & (kk == b))) for a, b in keys]

    def coefficient_matrix(self, ent: np.ndarray, n_rows: int) -> tuple:
        """``(con, lin, w)``: for the entries ``ent``, the constraint, the column-major
        linear index ``i + n_rows j`` of their term and their weight, with repeated
        (constraint, term) pairs summed.

        Parameters
        ----------
        ent : ndarray of int
            Positions of entries (for instance those of one ``(kind, k)`` of
            :meth:`groups`).
        n_rows : int
            Number of rows of Q~ (the stride of the column-major index).

        Returns
        -------
        con, lin : ndarray of int
            Per distinct (constraint, term) pair: the constraint and the term's index.
        w : ndarray
            The summed weights of that pair's entries.
        """
        c = self.con[ent]
        lin = self.row[c] + n_rows * self.col[ent]
        key = c * (n_rows * (int(self.col.max()) + 1 if self.col.size else 1)) + lin
        uniq, inv = np.unique(key, return_inverse=True)
        w = np.bincount(inv, weights=self.weight[ent], minlength=uniq.size)
        first = np.zeros(uniq.size, dtype=np.int64)
        first[inv] = np.arange(inv.size)
        return c[first], lin[first], w

    def values(self, A0, A1, A2, D, E, R) -> np.ndarray:
        """The constrained values ``sum_e w_e value_e`` at the approximation's matrices,
        shape (n_con,).

        Parameters
        ----------
        A0, A1, A2 : array_like, shape (n_rows, n_cols)
            The coefficient matrices of Eq. 18.
        D : array_like, shape (n_rows, m)
            The lag matrix D.
        E : array_like, shape (m, n_cols)
            The lag matrix E.
        R : array_like, shape (m,), or LagBasis
            The roots of a diagonal R, or the lag functions of chained roots.
        """
        basis = R if isinstance(R, LagBasis) else LagBasis(np.asarray(R, dtype=float))
        D, E = np.asarray(D, dtype=float), np.asarray(E, dtype=float)
        A = np.stack([np.asarray(A0), np.asarray(A1), np.asarray(A2)], axis=-1)
        z, phi = basis_rows(self.kind, self.k, basis)
        i, j = self.row[self.con], self.col
        v = D[i][:, basis.pf] * E[basis.qf][:, j].T  # (n_ent, n_f)
        val = np.einsum("ea,ea->e", z, A[i, j]) + np.einsum("ep,ep->e", phi, v)
        return np.bincount(self.con, weights=self.weight * val, minlength=self.n_con)


def basis_rows(kind, k, roots, derivative: bool = False):
    """Coefficient rows ``z`` (shape (n, 3), multiplying ``(A0, A1, A2)``) and lag-basis
    rows ``phi`` (shape (n, n_f), multiplying the lag coefficients, one per lag function)
    of values of the given kinds at the given k; with ``derivative`` also their
    derivatives by the roots' ``u = log(-r)``, one column per dependency of the basis
    (for a diagonal R, ``r_p d phi_p / d r_p``).

    ``re``: ``z = (1, 0, -k^2)``, ``phi_f = Re B_f(ik)`` (for a diagonal R
    ``k^2 / (k^2 + r_p^2)``, Eq. 19); ``im``: ``z = (0, k, 0)``, ``phi_f = Im B_f(ik)``
    (``-k r_p / (k^2 + r_p^2)``, Eq. 20); ``slope``: ``z = (0, 1, 0)``, ``phi_f =
    B_f'(0)`` (``-1 / r_p``); ``a2``: ``z = (0, 0, 1)``, ``phi = 0``; ``a1``:
    ``z = (0, 1, 0)``, ``phi = 0``.

    Parameters
    ----------
    kind : array_like of int, shape (n,)
        Indices into :data:`KINDS`.
    k : array_like, shape (n,)
        Reduced frequencies (used by ``re`` and ``im``).
    roots : array_like, shape (m,), or LagBasis
        The roots (R diagonal) or the lag functions.
    derivative : bool, optional
        Also return the derivatives. Default False.

    Returns
    -------
    z : ndarray, shape (n, 3)
        The coefficient rows.
    phi : ndarray, shape (n, n_f)
        The lag-basis rows.
    dphi : ndarray, shape (n, n_dep)
        Only with ``derivative``: the lag-basis rows' derivatives, column d by root
        ``dep_l[d]`` of function ``dep_f[d]`` (:class:`~msopt.fit.lags.LagBasis`).
    """
    basis = roots if isinstance(roots, LagBasis) else LagBasis(np.asarray(roots, dtype=float))
    kind = np.asarray(kind, dtype=np.int64).ravel()
    k = np.asarray(k, dtype=float).ravel()
    n = kind.size
    z = np.zeros((n, 3))
    re, im, sl = kind == 0, kind == 1, kind == 2
    z[re, 0] = 1.0
    z[re, 2] = -k[re] ** 2
    z[im, 1] = k[im]
    z[sl, 1] = 1.0
    z[kind == 3, 2] = 1.0
    z[kind == 4, 1] = 1.0
    phi = np.zeros((n, basis.n_f))
    d = np.zeros((n, basis.n_dep)) if derivative else None
    freq = re | im
    if freq.any():
        ku, inv = np.unique(k[freq], return_inverse=True)
        rows = basis.rows(ku)  # (2 n_u, n_f): real rows, then imaginary rows
        idx = inv + np.where(im[freq], ku.size, 0)
        phi[freq] = rows[idx]
        if derivative:
            d[freq] = basis.rows_du(ku)[idx]
    if sl.any():
        phi[sl] = basis.slope()
        if derivative:
            d[sl] = basis.slope_du()
    return (z, phi, d) if derivative else (z, phi)
