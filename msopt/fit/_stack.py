"""Tables of one family stacked row-wise: the arrays a shared-lag fit works on.

With the roots R and the lag matrix E shared by the tables of a family (one
configuration at several Mach numbers, the same reduced frequencies) and D, A0, A1, A2
per table, the minimum-state fit of the family is exactly the fit of the table
``[Q_1; Q_2; ...]`` stacked row-wise: the lag states ``x' = R x + E q`` are the same
for every member, only the output matrices change. The stack is not a table of one
configuration (its rows are not modes then hinge moments), so it is not an
:class:`~msopt.aero.AeroData`: the fits accept it beside one, together with the
constraint table and the weights of every member, resolved per member and stacked the
same way (:func:`stack_constraints`).

With only the roots shared (D and E per member), the stack is block-diagonal,
``blockdiag(Q_1, Q_2, ...)`` (:class:`BlockStack`, :func:`block_diagonal`): D of the stack
holds every member's D one under the other and E every member's E side by side, so
block ``(t, t)`` is member t's approximation. The blocks off the diagonal have zero
weight, ``A0 = 0`` and ``A2 = 0`` fixed and their imaginary part matched at the last
tabulated k (their zero), which settles their A1: they cost nothing and constrain no D
or E.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..constraints import ConstraintTable

__all__ = ["RowStack", "BlockStack", "stack_constraints", "block_diagonal"]


@dataclass(frozen=True, eq=False)
class RowStack:
    """Tables of one family stacked row-wise (the input of a shared-lag fit).

    Parameters
    ----------
    k : ndarray, shape (n_k,)
        The reduced frequencies, common to every member.
    Q : ndarray, shape (n_k, n_members * n_member_rows, n_cols), complex
        The members' tables one under the other (member ``t``'s rows at
        :meth:`rows` ``(t)``).
    n_members : int
        Number of stacked tables.
    row_labels : tuple of str
        One per stacked row (the member's name, then the row's label).
    col_labels : tuple of str
        One per column (those of the members).
    """

    k: np.ndarray
    Q: np.ndarray
    n_members: int
    row_labels: tuple
    col_labels: tuple

    @classmethod
    def of(cls, tables, names) -> RowStack:
        """The stack of ``tables`` (AeroData of the same k and shape), in order.

        Parameters
        ----------
        tables : sequence of AeroData
            The members, each (n_k, n_rows, n_cols), the same ``k``.
        names : sequence of str
            One name per member, prefixed to its row labels (e.g. ``"M0.7"``).

        Returns
        -------
        RowStack
        """
        tables = list(tables)
        rows = tuple(f"{n}:{lab}" for n, t in zip(names, tables, strict=True)
                     for lab in t.row_labels)
        return cls(k=np.asarray(tables[0].k, dtype=float),
                   Q=np.concatenate([t.Q for t in tables], axis=1),
                   n_members=len(tables), row_labels=rows, col_labels=tables[0].col_labels)

    @property
    def n_k(self) -> int:
        """Number of reduced frequencies."""
        return int(self.k.size)

    @property
    def n_rows(self) -> int:
        """Stacked rows, ``n_members * n_member_rows``."""
        return int(self.Q.shape[1])

    @property
    def n_cols(self) -> int:
        """Columns (those of every member)."""
        return int(self.Q.shape[2])

    @property
    def n_member_rows(self) -> int:
        """Rows of one member."""
        return self.n_rows // self.n_members

    def rows(self, t: int) -> slice:
        """The stacked rows of member ``t``.

        Parameters
        ----------
        t : int
            Index of the member, ``0 <= t < n_members``.

        Returns
        -------
        slice
        """
        n = self.n_member_rows
        return slice(t * n, (t + 1) * n)


def stack_constraints(tables) -> ConstraintTable:
    """The members' constraint tables stacked row-wise (the constraints of a
    :class:`RowStack`).

    Parameters
    ----------
    tables : sequence of ConstraintTable
        One per member, resolved against that member's table, all with the same ``k``,
        ``k = 0`` point and shape.

    Returns
    -------
    ConstraintTable
        Term by term the members' constraints; ``rigid_change`` the largest change of
        any member.

    Raises
    ------
    ValueError
        Members whose k = 0 points or shapes differ.
    """
    tables = list(tables)
    ref = tables[0]
    for t in tables[1:]:
        if t.k0_index != ref.k0_index or t.shape != ref.shape:
            raise ValueError(f"stacked constraints: every member needs the same k = 0 point "
                             f"and shape; got k0_index {ref.k0_index} / {t.k0_index}, shape "
                             f"{ref.shape} / {t.shape}")
    changes = [t.rigid_change for t in tables if t.rigid_change is not None]
    change = tuple(float(max(c[i] for c in changes)) for i in range(2)) if changes else None

    def cat(name):
        return np.concatenate([getattr(t, name) for t in tables], axis=0)

    return ConstraintTable(k=ref.k, k0_index=ref.k0_index, k0=cat("k0"),
                           kf_index=cat("kf_index"), kg_index=cat("kg_index"),
                           a2_zero=cat("a2_zero"), a0_target=cat("a0_target"),
                           slope_target=cat("slope_target"), rigid_change=change)


@dataclass(frozen=True, eq=False)
class BlockStack(RowStack):
    """Tables of one family in block-diagonal form (the input of a fit with shared roots
    and D, E per member): member ``t`` at rows :meth:`rows` ``(t)`` and columns
    :meth:`cols` ``(t)``, zeros elsewhere.

    Parameters
    ----------
    k : ndarray, shape (n_k,)
        The reduced frequencies, common to every member.
    Q : ndarray, shape (n_k, n_members * n_member_rows, n_members * n_member_cols)
        ``blockdiag(Q_1, Q_2, ...)`` at every k.
    n_members : int
        Number of stacked tables.
    row_labels : tuple of str
        One per stacked row (the member's name, then the row's label).
    col_labels : tuple of str
        One per stacked column (the member's name, then the column's label).
    """

    @property
    def n_member_cols(self) -> int:
        """Columns of one member."""
        return self.n_cols // self.n_members

    def cols(self, t: int) -> slice:
        """The stacked columns of member ``t``.

        Parameters
        ----------
        t : int
            Index of the member, ``0 <= t < n_members``.

        Returns
        -------
        slice
        """
        n = self.n_member_cols
        return slice(t * n, (t + 1) * n)


def block_diagonal(tables, constraints, weights, names):
    """The block-diagonal stack of a family, its constraint table and its weights.

    Parameters
    ----------
    tables : sequence of AeroData
        The members, each (n_k, n_rows, n_cols), the same ``k``.
    constraints : sequence of ConstraintTable
        One per member, resolved against it (the same ``k = 0`` point and shape).
    weights : sequence of ndarray
        One per member, shape (n_k, n_rows, n_cols).
    names : sequence of str
        One name per member, prefixed to its labels.

    Returns
    -------
    stack : BlockStack
    table : ConstraintTable
        The members' constraints on the diagonal blocks; off them ``A0 = 0``
        (``a0_target``), ``A2 = 0`` and the imaginary part matched at the last k.
    W : ndarray
        The members' weights on the diagonal blocks, zero elsewhere.

    Raises
    ------
    ValueError
        Members whose k = 0 points or shapes differ.
    """
    tables, cons, weights = list(tables), list(constraints), list(weights)
    stack_constraints(cons)  # the same k = 0 point and shape
    n = len(tables)
    n_k, n_r, n_c = tables[0].Q.shape
    shape = (n * n_r, n * n_c)
    Q = np.zeros((n_k, *shape), dtype=complex)
    W = np.zeros((n_k, *shape))
    ref = cons[0]
    arrays = {"k0": np.ones(shape, bool), "kf_index": np.full(shape, -1),
              "kg_index": np.full(shape, n_k - 1), "a2_zero": np.ones(shape, bool),
              "a0_target": np.zeros(shape), "slope_target": np.full(shape, np.nan)}
    for t, (data, c, w) in enumerate(zip(tables, cons, weights, strict=True)):
        r, s = slice(t * n_r, (t + 1) * n_r), slice(t * n_c, (t + 1) * n_c)
        Q[:, r, s], W[:, r, s] = data.Q, w
        for name, arr in arrays.items():
            arr[r, s] = getattr(c, name)
    changes = [c.rigid_change for c in cons if c.rigid_change is not None]
    change = tuple(float(max(x[i] for x in changes)) for i in range(2)) if changes else None
    stack = BlockStack(
        k=np.asarray(tables[0].k, dtype=float), Q=Q, n_members=n,
        row_labels=tuple(f"{nm}:{lab}" for nm, d in zip(names, tables, strict=True)
                         for lab in d.row_labels),
        col_labels=tuple(f"{nm}:{lab}" for nm, d in zip(names, tables, strict=True)
                         for lab in d.col_labels))
    return stack, ConstraintTable(k=ref.k, k0_index=ref.k0_index, rigid_change=change,
                                  **arrays), W
