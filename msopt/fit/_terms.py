"""Term-by-term linear structure shared by the least-squares fits.

For fixed roots every term ``(i, j)`` of the table is linear in its coefficients
``a = (A0, A1, A2)`` and in its lag coefficients ``v`` (``v = D_i * E_j``
elementwise for the minimum-state form, free for Roger's form). Stacking the real
rows and then the imaginary rows over the tabulated k (Eq. 19-20),

.. math::

    y_{ij} \\approx Z a + \\Phi v, \\qquad
    Z = \\begin{bmatrix} 1 & 0 & -k^2 \\\\ 0 & k & 0 \\end{bmatrix}, \\quad
    \\Phi = \\begin{bmatrix} k^2 (k^2 + r^2)^{-1} \\\\ -k r (k^2 + r^2)^{-1} \\end{bmatrix}

and the term's equality constraints (Eq. 21-23, A2 = 0, and on rigid-body columns
``A0 = Q(0)`` and ``A1 - sum_p v_p / r_p = Q'(0)``) read ``H a + H_v v = c``.
Eliminating the constrained part of ``a`` and projecting out the free part (the
weighted least-squares optimum for any ``v``) leaves

.. math::

    \\| W (y - Z a - \\Phi v) \\| = \\| b_{ij} - \\Psi_{ij} v \\|,
    \\qquad a = \\alpha_{ij} + \\Gamma_{ij} v .

With all three constraints of the paper the projection is the identity and
``Psi`` holds the rows of Eq. 27 (``k^2 C_f``, ``k C_g R``) with ``b`` the data
of Eq. 25c-d, weighted; other constraint sets follow from the same algebra.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import null_space

from ..aero import AeroData
from ..constraints import ConstraintTable
from .lags import LagBasis

__all__ = ["TermSystem", "TermReducer", "build_term_system", "lag_basis",
           "lag_basis_derivative"]


def lag_basis(k: np.ndarray, roots: np.ndarray) -> np.ndarray:
    """Real and imaginary parts of ``ik / (ik - r)`` stacked: shape (2 n_k, m).

    ``Re = k^2 / (k^2 + r^2)``, ``Im = -k r / (k^2 + r^2)`` (Eq. 19-20).

    Parameters
    ----------
    k : array_like, shape (n_k,)
        Reduced frequencies.
    roots : array_like, shape (m,)
        Negative roots (the diagonal of R).

    Returns
    -------
    ndarray, shape (2 n_k, m)
        The real parts at every k, then the imaginary parts.
    """
    k = np.asarray(k, dtype=float)[:, None]
    r = np.asarray(roots, dtype=float)[None, :]
    den = k**2 + r**2
    return np.vstack([k**2 / den, -k * r / den])


def lag_basis_derivative(k: np.ndarray, roots: np.ndarray) -> np.ndarray:
    """Derivative of :func:`lag_basis` with respect to each root: shape (2 n_k, m).

    ``d Re / dr = -2 k^2 r / (k^2 + r^2)^2``, ``d Im / dr = -k (k^2 - r^2) / (k^2 + r^2)^2``.

    Parameters
    ----------
    k : array_like, shape (n_k,)
        Reduced frequencies.
    roots : array_like, shape (m,)
        Negative roots (the diagonal of R).

    Returns
    -------
    ndarray, shape (2 n_k, m)
        Column p: the derivative of column p of :func:`lag_basis` by ``r_p``.
    """
    k = np.asarray(k, dtype=float)[:, None]
    r = np.asarray(roots, dtype=float)[None, :]
    den = (k**2 + r**2) ** 2
    return np.vstack([-2.0 * k**2 * r / den, -k * (k**2 - r**2) / den])


def coefficient_basis(k: np.ndarray) -> np.ndarray:
    """Rows of ``A0 + A1 ik - A2 k^2`` stacked (real, then imaginary): shape (2 n_k, 3)."""
    k = np.asarray(k, dtype=float)
    z = np.zeros_like(k)
    o = np.ones_like(k)
    return np.vstack([np.column_stack([o, z, -(k**2)]), np.column_stack([z, k, z])])


def _clean(a: np.ndarray) -> np.ndarray:
    """Zero the round-off entries of a small matrix built from exact 0/1 structure."""
    a = np.array(a)
    if a.size:
        a[np.abs(a) < 1e-14 * np.abs(a).max()] = 0.0
    return a


@dataclass(frozen=True, eq=False)
class TermSystem:
    """Reduced per-term least-squares data (see the module docstring), built by
    :func:`build_term_system` or :meth:`TermReducer.system`.

    The lag coefficients ``v`` of the methods have shape (n_rows, n_cols, m), one per
    term and lag function (``D_ip E_qj`` for the minimum-state form,
    :meth:`~msopt.fit.lags.LagBasis.lag_coefficients`); m is the number of lag
    functions (of roots, for a diagonal R).

    Parameters
    ----------
    b : ndarray, shape (n_rows, n_cols, 2 n_k)
        Per term the weighted data, real rows then imaginary rows, less the part the
        constraints fix and projected off the free coefficients: the residual is
        ``b - Psi v``.
    Psi : ndarray, shape (n_rows, n_cols, 2 n_k, m)
        Per term the weighted lag basis (Eq. 19-20) after the same reduction (the
        rows of Eq. 27 under the paper's three constraints).
    alpha : ndarray, shape (n_rows, n_cols, 3)
        The part of ``(A0, A1, A2)`` that does not depend on v: ``a = alpha + Gamma v``.
    Gamma : ndarray, shape (n_rows, n_cols, 3, m)
        The part of ``(A0, A1, A2)`` linear in v.
    roots : ndarray, shape (n_roots,)
        The roots (the diagonal of R); ``n_roots = m`` for a diagonal R.
    N : ndarray, shape (n_rows, n_cols, 3, 3), optional
        Per term a basis of the coefficients the table constraints leave free (columns
        beyond their number are zero): ``a = alpha + Gamma v + N delta`` for any
        ``delta`` meets the term's constraints.
    Gz : ndarray, shape (n_rows, n_cols, 3, 3), optional
        ``(W Z N)^T (W Z N)``: moving the free coefficients by ``delta`` from their
        least-squares values adds ``delta^T Gz delta`` to the squared error (the
        residual ``b - Psi v`` is orthogonal to ``W Z N``).
    dPsi, dGamma : ndarray or None, optional
        The derivatives of Psi's and Gamma's columns by the roots they depend on, by
        ``u = log(-r)``, shapes (n_rows, n_cols, 2 n_k, n_dep) and
        (n_rows, n_cols, 3, n_dep): column d is that of function ``basis.dep_f[d]`` by
        root ``basis.dep_l[d]`` (for a diagonal R, column p by its own root p), when
        built with ``derivative=True``; default None.
    basis : LagBasis, optional
        The lag functions (columns of Psi and Gamma); None for a diagonal R of
        ``roots``.
    """

    b: np.ndarray
    Psi: np.ndarray
    alpha: np.ndarray
    Gamma: np.ndarray
    roots: np.ndarray
    N: np.ndarray | None = None
    Gz: np.ndarray | None = None
    dPsi: np.ndarray | None = None
    dGamma: np.ndarray | None = None
    basis: LagBasis | None = None

    def residual(self, v: np.ndarray) -> np.ndarray:
        """Weighted residuals ``b - Psi v``, shape (n_rows, n_cols, 2 n_k).

        Parameters
        ----------
        v : ndarray, shape (n_rows, n_cols, m)
            Lag coefficients.
        """
        return self.b - np.einsum("ijlm,ijm->ijl", self.Psi, v)

    def eps_total(self, v: np.ndarray) -> float:
        """Total error eps_t of Eq. 30, ``sqrt(sum ||b - Psi v||^2)`` over every term.

        Parameters
        ----------
        v : ndarray, shape (n_rows, n_cols, m)
            Lag coefficients.
        """
        return float(np.sqrt(np.sum(self.residual(v) ** 2)))

    def coefficients(self, v: np.ndarray) -> np.ndarray:
        """``(A0, A1, A2)`` per term, ``alpha + Gamma v``: shape (n_rows, n_cols, 3).

        Parameters
        ----------
        v : ndarray, shape (n_rows, n_cols, m)
            Lag coefficients.
        """
        return self.alpha + np.einsum("ijam,ijm->ija", self.Gamma, v)


def build_term_system(
    data: AeroData, table: ConstraintTable, W: np.ndarray, roots, *,
    derivative: bool = False,
) -> TermSystem:
    """Reduce every term to ``(b, Psi, alpha, Gamma)`` for the given roots (an array:
    R diagonal; or a :class:`~msopt.fit.lags.LagBasis`, one column per lag function);
    with ``derivative`` also ``dPsi`` and ``dGamma``, the derivatives of their columns
    by the roots' ``u = log(-r)`` (the reduction is linear in the lag basis and the
    constraint rows). :class:`TermReducer` does the same for many roots of one table.

    Parameters
    ----------
    data : AeroData
        The table.
    table : ConstraintTable
        Its resolved constraints (Eq. 21-23 and the others of the table).
    W : ndarray, shape (n_k, n_rows, n_cols)
        The weights.
    roots : array_like, shape (m,), or LagBasis
        Negative roots (R diagonal), or the lag functions of chained roots.
    derivative : bool, optional
        Also the root derivatives ``dPsi`` and ``dGamma``. Default False.

    Returns
    -------
    TermSystem
    """
    return TermReducer(data, table, W).system(roots, derivative=derivative)


class TermReducer:
    """The reduction of :func:`build_term_system` for one table, its constraints and
    weights: the parts that do not depend on the roots (per constraint structure: the
    constraint matrix, its pseudo-inverse and null space, the weighted free coefficient
    basis and its pseudo-inverse, the reduced data b and the constant part of the
    coefficients) are computed once, :meth:`system` adds the lag basis.

    Parameters
    ----------
    data : AeroData
        The table.
    table : ConstraintTable
        Its resolved constraints; terms with the same constraint structure
        (:meth:`~msopt.constraints.ConstraintTable.signature`) are reduced together.
    W : ndarray, shape (n_k, n_rows, n_cols)
        The weights.
    """

    def __init__(self, data: AeroData, table: ConstraintTable, W: np.ndarray):
        self.data = data
        n_k, n_r, n_c = data.Q.shape
        self.shape = (n_r, n_c, 2 * n_k)
        Z = coefficient_basis(data.k)
        self.Z = Z
        y = np.concatenate([data.Q.real, data.Q.imag], axis=0).transpose(1, 2, 0)
        w = np.concatenate([W, W], axis=0).transpose(1, 2, 0)
        self.b = np.empty((n_r, n_c, 2 * n_k))
        self.alpha = np.empty((n_r, n_c, 3))
        self.N = np.zeros((n_r, n_c, 3, 3))
        self.Gz = np.zeros((n_r, n_c, 3, 3))
        self.groups = []
        sig = table.signature()
        for code in np.unique(sig):
            sel = sig == code
            i0, j0 = np.argwhere(sel)[0]
            rows = table.rows(i0, j0)
            H = np.zeros((len(rows), 3))
            lag_rows = []  # (constraint row, "slope" or the basis row index)
            data_rows = []
            for r, (kind, idx) in enumerate(rows):
                if kind == "a2":
                    H[r, 2] = 1.0
                    data_rows.append(None)
                elif kind == "a0":  # A0 = a0_target
                    H[r, 0] = 1.0
                    data_rows.append(table.a0_target)
                elif kind == "slope":  # A1 + sum_f slope_f v_f = slope_target
                    H[r, 1] = 1.0
                    lag_rows.append((r, "slope"))
                    data_rows.append(table.slope_target)
                else:
                    row = idx if kind == "re" else n_k + idx
                    H[r] = Z[row]
                    lag_rows.append((r, row))
                    data_rows.append(row)
            ys, ws = y[sel], w[sel]
            T = ys.shape[0]
            c = np.zeros((T, len(rows)))
            for r, row in enumerate(data_rows):
                if isinstance(row, np.ndarray):
                    c[:, r] = row[sel]
                elif row is not None:
                    c[:, r] = ys[:, row]
            if rows:
                Hp = _clean(np.linalg.pinv(H))  # (3, n_con)
                N = _clean(null_space(H))  # (3, p); exact zeros keep A2 = 0 exact
            else:
                Hp = np.zeros((3, 0))
                N = np.eye(3)
            y1 = ws * (ys - c @ (Z @ Hp).T)  # (T, L)
            a_part = c @ Hp.T  # (T, 3)
            p = N.shape[1]
            self.N[sel, :, :p] = N
            Z2 = Z2p = None
            if p:
                Z2 = ws[:, :, None] * (Z @ N)[None]  # (T, L, p)
                Z2p = np.linalg.pinv(Z2, rcond=1e-12)  # (T, p, L)
                z_y = np.einsum("tpl,tl->tp", Z2p, y1)
                y1 = y1 - np.einsum("tlp,tp->tl", Z2, z_y)
                a_part = a_part + z_y @ N.T
                self.Gz[sel, :p, :p] = np.einsum("tlp,tlq->tpq", Z2, Z2)
            self.b[sel] = y1
            self.alpha[sel] = a_part
            self.groups.append((sel, len(rows), lag_rows, Hp, N, ws, Z2, Z2p))

    def system(self, roots, *, derivative: bool = False) -> TermSystem:
        """The :class:`TermSystem` at these roots.

        Parameters
        ----------
        roots : array_like, shape (m,), or LagBasis
            Negative roots (R diagonal), or the lag functions of chained roots.
        derivative : bool, optional
            Also the root derivatives ``dPsi`` and ``dGamma``. Default False.

        Returns
        -------
        TermSystem
        """
        basis = roots if isinstance(roots, LagBasis) else \
            LagBasis(np.asarray(roots, dtype=float))
        n_r, n_c, L = self.shape
        Z = self.Z
        m = basis.n_f
        # with the derivative the reduction runs once on the lag basis and its root
        # derivative side by side, split at the end
        Phi = basis.rows(self.data.k)
        slope_row = basis.slope()  # the slope constraint's lag row
        if derivative:
            Phi = np.hstack([Phi, basis.rows_du(self.data.k)])
            slope_row = np.r_[slope_row, basis.slope_du()]
        n_v = Phi.shape[1]
        n_d = n_v - m
        Psi = np.empty((n_r, n_c, L, m))
        Gamma = np.empty((n_r, n_c, 3, m))
        dPsi = np.empty((n_r, n_c, L, n_d)) if derivative else None
        dGamma = np.empty((n_r, n_c, 3, n_d)) if derivative else None
        for sel, n_con, lag_rows, Hp, N, ws, Z2, Z2p in self.groups:
            Hv = np.zeros((n_con, n_v))
            for r, row in lag_rows:
                Hv[r] = slope_row if isinstance(row, str) else Phi[row]
            T = ws.shape[0]
            Phi1 = ws[:, :, None] * (Phi - Z @ Hp @ Hv)[None]  # (T, L, n_v)
            G_part = np.broadcast_to(-(Hp @ Hv), (T, 3, n_v))
            if Z2 is not None:
                z_P = np.einsum("tpl,tlm->tpm", Z2p, Phi1)
                Phi1 = Phi1 - np.einsum("tlp,tpm->tlm", Z2, z_P)
                G_part = G_part - np.einsum("ap,tpm->tam", N, z_P)
            Psi[sel] = Phi1[..., :m]
            Gamma[sel] = G_part[..., :m]
            if derivative:
                dPsi[sel] = Phi1[..., m:]
                dGamma[sel] = G_part[..., m:]
        return TermSystem(b=self.b, Psi=Psi, alpha=self.alpha, Gamma=Gamma,
                          roots=basis.roots, N=self.N, Gz=self.Gz, dPsi=dPsi,
                          dGamma=dGamma, basis=basis)
