"""The lag functions of the minimum-state approximation, with roots that may coalesce.

The lag part of Eq. 4 is ``D B(s) E`` with ``B(s) = s (s I - R)^-1``. With R diagonal
(distinct roots, the paper's form) B is diagonal and each term of Q~ carries one
function ``s / (s - r_p)`` per root. Roots that come together make that form
ill-conditioned (D and E grow and cancel) and cannot meet at all. Here adjacent roots
may be *chained*: R is upper bidiagonal, with the roots on the diagonal and, between
chained roots ``l`` and ``l + 1``, the superdiagonal entry ``c_l = sqrt(r_l r_{l+1})``.
Then ``B`` is upper triangular within each chain,

.. math::

    B_{pq}(s) = \\frac{s \\prod_{l=p}^{q-1} c_l}{\\prod_{l=p}^{q} (s - r_l)},
    \\qquad p \\le q \\text{ in one chain},

so term ``(i, j)`` of Q~ has the lag part ``sum_{p <= q} B_pq(s) D_ip E_qj``. For
distinct roots the chained form spans exactly the same approximations as the diagonal
one (R is similar to diag(r)); as chained roots meet it tends smoothly to a Jordan
block (``B_pq = s (-r)^(q-p) / (s - r)^(q-p+1)``), still m lag states. With
``c_l = sqrt(r_l r_{l+1})`` every ``B_pq`` is dimensionless and of order one.

Each function ``f = (p, q)`` depends on the roots ``p..q``; with ``u_l = log(-r_l)``,

.. math::

    \\frac{\\partial B_{pq}}{\\partial u_l} = B_{pq}
        \\left(\\frac{[l > p] + [l < q]}{2} + \\frac{r_l}{s - r_l}\\right),

and its slope at s = 0, ``B'_pq(0) = prod c / prod (-r)``, has
``d log B'_pq(0) / d u_l = ([l > p] + [l < q]) / 2 - 1``.

The gauge: ``D B(s) E`` is unchanged by ``D S^-1, S E`` for every invertible S that
commutes with R. Within a chain of n roots (R nonderogatory there: every ``c_l > 0``)
those S are the polynomials in the chain's block, an n-dimensional family spanned by
the matrices ``G_k`` whose last column is the unit vector ``e_{n-1-k}``
(:func:`commutant_basis`; column by column ``G e_{j-1} = (R - r_j) G e_j / c_{j-1}``,
``G_0 = I``; as the roots meet, ``G_k`` tends to the k-th power of the shift). The
balanced gauge, the stationary point of ``||D S^-1||^2 + ||S E||^2`` over S, has
``<G_k, E E^T - D^T D> = 0`` for every k (:func:`gauge_conditions`; for a single root
the equal norms of D's column and E's row).
"""

from __future__ import annotations

import numpy as np

from ..approximation import lag_matrix

__all__ = ["LagBasis", "commutant_basis", "gauge_conditions", "balance"]


class LagBasis:
    """The lag functions of a set of roots, some of them chained.

    Parameters
    ----------
    roots : array_like, shape (m,)
        Negative roots; chained ones sorted nearest zero first (``r_l >= r_{l+1}``)
        and possibly equal.
    chained : array_like of bool, shape (m - 1,), optional
        ``chained[l]``: roots l and l + 1 are coupled (same chain). Default: none (R
        diagonal, the roots distinct).

    Attributes
    ----------
    m : int
        Number of roots (lag states).
    pf, qf : ndarray of int, shape (n_f,)
        The row and column of R's resolvent each function belongs to (``p <= q``);
        for a diagonal R, ``pf = qf = arange(m)``.
    dep_f, dep_l : ndarray of int, shape (n_dep,)
        The (function, root) pairs with a derivative: function ``dep_f`` depends on
        root ``dep_l``.
    """

    def __init__(self, roots, chained=None):
        r = np.asarray(roots, dtype=float).ravel()
        m = r.size
        ch = np.zeros(max(m - 1, 0), dtype=bool) if chained is None else \
            np.asarray(chained, dtype=bool).ravel()
        if ch.size != max(m - 1, 0):
            raise ValueError(f"chained must have m - 1 = {m - 1} entries, got {ch.size}")
        if m == 0 or not np.all(np.isfinite(r)) or (r >= 0).any():
            raise ValueError(f"LagBasis: roots must be finite and negative, got {r.tolist()}")
        if ch.any() and (r[1:][ch] > r[:-1][ch]).any():
            raise ValueError(f"LagBasis: chained roots must be sorted nearest zero first, "
                             f"got {r.tolist()}")
        self.roots, self.chained, self.m = r, ch, m
        # chain of each root, and the functions (p, q) with p <= q in one chain
        chain = np.concatenate([[0], np.cumsum(~ch)]) if m > 1 else np.zeros(1, dtype=int)
        self.chain = chain
        pf, qf = [], []
        for p in range(m):
            for q in range(p, m):
                if chain[q] != chain[p]:
                    break
                pf.append(p)
                qf.append(q)
        self.pf, self.qf = np.array(pf), np.array(qf)
        self.n_f = self.pf.size
        df = [f for f in range(self.n_f) for _ in range(self.pf[f], self.qf[f] + 1)]
        dl = [lv for f in range(self.n_f) for lv in range(self.pf[f], self.qf[f] + 1)]
        self.dep_f, self.dep_l = np.array(df), np.array(dl)
        self.n_dep = self.dep_f.size
        # c factors of each function that involve its root: [l > p] + [l < q]
        self._nc = ((self.dep_l > self.pf[self.dep_f]).astype(float)
                    + (self.dep_l < self.qf[self.dep_f]))
        c = np.zeros(max(m - 1, 0))
        c[ch] = np.sqrt(r[:-1][ch] * r[1:][ch])
        self.c = c
        self._num = np.array([np.prod(c[p:q]) for p, q in zip(self.pf, self.qf, strict=True)])

    @property
    def diagonal(self) -> bool:
        """No chained roots: R diagonal, one function per root."""
        return not self.chained.any()

    def matrix(self) -> np.ndarray:
        """R, shape (m, m): the roots on the diagonal, ``c_l`` above chained ones
        (:func:`msopt.approximation.lag_matrix`)."""
        return lag_matrix(self.roots, self.chained)

    def values(self, s) -> np.ndarray:
        """``B_f(s)`` of every lag function f, shape (n, n_f).

        Parameters
        ----------
        s : array_like of complex, shape (n,)
            Points of the (dimensionless) Laplace variable, e.g. ``1j * k``.
        """
        s = np.asarray(s, dtype=complex).ravel()[:, None]
        lin = 1.0 / (s - self.roots[None, :])  # (n, m)
        out = np.empty((s.shape[0], self.n_f), dtype=complex)
        for f, (p, q) in enumerate(zip(self.pf, self.qf, strict=True)):
            out[:, f] = s[:, 0] * self._num[f] * np.prod(lin[:, p:q + 1], axis=1)
        return out

    def rows(self, k) -> np.ndarray:
        """Real then imaginary parts of ``B_f(ik)``: shape (2 n_k, n_f) (Eq. 19-20 for a
        diagonal R: ``k^2 / (k^2 + r^2)`` and ``-k r / (k^2 + r^2)``).

        Parameters
        ----------
        k : array_like, shape (n_k,)
            Reduced frequencies.
        """
        k = np.asarray(k, dtype=float)
        if self.diagonal:  # the closed forms, bit for bit those of the diagonal basis
            kk, r = k[:, None], self.roots[None, :]
            den = kk**2 + r**2
            return np.vstack([kk**2 / den, -kk * r / den])
        B = self.values(1j * k)
        return np.vstack([B.real, B.imag])

    def rows_du(self, k) -> np.ndarray:
        """Derivatives of :meth:`rows` by ``u_l = log(-r_l)``, one column per
        dependency ``(dep_f, dep_l)``: shape (2 n_k, n_dep).

        Parameters
        ----------
        k : array_like, shape (n_k,)
            Reduced frequencies.
        """
        k = np.asarray(k, dtype=float)
        if self.diagonal:
            kk, r = k[:, None], self.roots[None, :]
            den = (kk**2 + r**2) ** 2
            return r * np.vstack([-2.0 * kk**2 * r / den, -kk * (kk**2 - r**2) / den])
        s = 1j * k[:, None]
        B = self.values(1j * k)[:, self.dep_f]
        rl = self.roots[self.dep_l][None, :]
        d = B * (0.5 * self._nc[None, :] + rl / (s - rl))
        return np.vstack([d.real, d.imag])

    def slope(self) -> np.ndarray:
        """``dB_f/ds`` at s = 0, shape (n_f,) (``-1/r_p`` for a diagonal R)."""
        out = np.empty(self.n_f)
        for f, (p, q) in enumerate(zip(self.pf, self.qf, strict=True)):
            out[f] = self._num[f] / np.prod(-self.roots[p:q + 1])
        return out

    def slope_du(self) -> np.ndarray:
        """Derivatives of :meth:`slope` by ``u``, one per dependency: shape (n_dep,)."""
        return self.slope()[self.dep_f] * (0.5 * self._nc - 1.0)

    def lag_coefficients(self, D, E) -> np.ndarray:
        """``v_ij,f = D_{i p_f} E_{q_f j}``, shape (n_rows, n_cols, n_f): the coefficient
        of function f in term (i, j).

        Parameters
        ----------
        D : array_like, shape (n_rows, m)
            The lag matrix D (columns in the order of the roots).
        E : array_like, shape (m, n_cols)
            The lag matrix E (rows in the order of the roots).
        """
        D, E = np.asarray(D), np.asarray(E)
        return D[:, None, self.pf] * E[self.qf].T[None, :, :]

    def evaluate(self, D, E, s) -> np.ndarray:
        """The lag part ``D B(s) E`` of Eq. 4, shape (n, n_rows, n_cols).

        Parameters
        ----------
        D : array_like, shape (n_rows, m)
            The lag matrix D.
        E : array_like, shape (m, n_cols)
            The lag matrix E.
        s : array_like of complex, shape (n,)
            Points of the (dimensionless) Laplace variable, e.g. ``1j * k``.
        """
        B = self.values(s)  # (n, n_f)
        D, E = np.asarray(D), np.asarray(E)
        return np.einsum("nf,if,fj->nij", B, D[:, self.pf], E[self.qf], optimize=True)

    def with_chain(self, lv: int) -> tuple[LagBasis, np.ndarray]:
        """The basis with roots lv and lv + 1 chained as well, and T (m, m) with
        ``R_new = T R T^-1``: the same approximation has ``E_new = T E`` and
        ``D_new = D T^-1``. The two chains joined must have no root in common.

        Parameters
        ----------
        lv : int
            The root, ``0 <= lv < m - 1``, to chain with root ``lv + 1`` (not chained to
            it yet; their chains are joined).

        Returns
        -------
        basis : LagBasis
            The new basis.
        T : ndarray, shape (m, m)
            The similarity transform from this basis's R to the new one.
        """
        from scipy.linalg import solve_sylvester

        ch = self.chained.copy()
        ch[lv] = True
        new = LagBasis(self.roots, ch)
        R1, R2 = self.matrix(), new.matrix()
        a = np.flatnonzero(self.chain == self.chain[lv])
        b = np.flatnonzero(self.chain == self.chain[lv + 1])
        # T = I + X on the (a, b) block: R1a X - X R1b = -C with C = R2 - R1 on it
        C = (R2 - R1)[np.ix_(a, b)]
        X = solve_sylvester(R1[np.ix_(a, a)], -R1[np.ix_(b, b)], -C)
        T = np.eye(self.m)
        T[np.ix_(a, b)] = X
        return new, T


def commutant_basis(roots, c) -> list:
    """The matrices ``G_k`` (k = 0..n-1) spanning the matrices that commute with one
    chain's block of R, as nested lists ``G[k][a][b]`` of scalars (upper triangular).

    Written with scalar arithmetic only, so that the same code builds the numbers and
    CasADi expressions of the roots.

    Parameters
    ----------
    roots : sequence, length n
        The chain's roots, ``r_0 .. r_{n-1}`` (floats or scalar expressions).
    c : sequence, length n - 1
        Its superdiagonal, ``c_l = sqrt(r_l r_{l+1})`` (non-zero).

    Returns
    -------
    list of n nested lists, each n x n
        ``G_0 = I``; ``G_k`` has the last column ``e_{n-1-k}``.
    """
    n = len(roots)
    out = []
    for k in range(n):
        cols = [None] * n
        cols[n - 1] = [1.0 if a == n - 1 - k else 0.0 for a in range(n)]
        for j in range(n - 1, 0, -1):
            v = cols[j]
            # (R - r_j) v: entry a is (r_a - r_j) v_a + c_a v_{a+1}
            w = [(roots[a] - roots[j]) * v[a] + (c[a] * v[a + 1] if a < n - 1 else 0.0)
                 for a in range(n)]
            cols[j - 1] = [x / c[j - 1] for x in w]
        out.append([[cols[b][a] for b in range(n)] for a in range(n)])
    return out


def gauge_conditions(basis: LagBasis, D, E) -> np.ndarray:
    """``<G_k, E_c E_c^T - D_c^T D_c>`` for every chain c and k, in root order (one
    value per root): zero in the balanced gauge (module docstring).

    Parameters
    ----------
    basis : LagBasis
        The roots and chains.
    D : array_like, shape (n_rows, m)
        The lag matrix D.
    E : array_like, shape (m, n_cols)
        The lag matrix E.
    """
    D, E = np.asarray(D, dtype=float), np.asarray(E, dtype=float)
    out = np.empty(basis.m)
    for idx in _chains(basis):
        M = E[idx] @ E[idx].T - D[:, idx].T @ D[:, idx]
        G = np.asarray(commutant_basis(basis.roots[idx], basis.c[idx[:-1]]), dtype=float)
        out[idx] = np.einsum("kab,ab->k", G, M)
    return out


def _chains(basis: LagBasis) -> list[np.ndarray]:
    """The root indices of each chain, in order."""
    return [np.flatnonzero(basis.chain == c) for c in np.unique(basis.chain)]


def balance(basis: LagBasis, D, E, max_iter: int = 50) -> tuple[np.ndarray, np.ndarray]:
    """The same approximation in the balanced gauge: ``D S^-1, S E`` with S commuting
    with R, found per chain by Newton steps on :func:`gauge_conditions` (S a polynomial
    in the chain's block, the steps ``I + sum_k a_k G_k``, halved until
    ``||D||^2 + ||E||^2`` decreases).

    Parameters
    ----------
    basis : LagBasis
        The roots and chains.
    D : array_like, shape (n_rows, m)
        The lag matrix D.
    E : array_like, shape (m, n_cols)
        The lag matrix E.
    max_iter : int, optional
        Cap on Newton steps per chain. Default 50.

    Returns
    -------
    D, E : ndarray
        The balanced pair (``D B(s) E`` the same up to round-off).
    """
    D, E = np.array(D, dtype=float), np.array(E, dtype=float)
    for idx in _chains(basis):
        G = np.asarray(commutant_basis(basis.roots[idx], basis.c[idx[:-1]]), dtype=float)
        Dc, Ec = D[:, idx], E[idx]
        if idx.size == 1:  # one root: equal norms (a scale)
            dn, en = np.linalg.norm(Dc), np.linalg.norm(Ec)
            if dn > 0 and en > 0:
                D[:, idx], E[idx] = Dc * np.sqrt(en / dn), Ec / np.sqrt(en / dn)
            continue
        for _ in range(max_iter):
            M1, M2 = Ec @ Ec.T, Dc.T @ Dc
            h = np.einsum("kab,ab->k", G, M1 - M2)
            size = np.trace(M1) + np.trace(M2)
            if not size > 0 or np.abs(h).max() <= 1e-14 * size:
                break
            Gt = G.transpose(0, 2, 1)
            H = np.einsum("kab,lab->kl", G, G @ M1 + M1 @ Gt + Gt @ M2 + M2 @ G)
            step = -np.linalg.lstsq(H, h, rcond=None)[0]
            t = 1.0
            while t > 1e-6:
                S = np.eye(idx.size) + t * np.einsum("k,kab->ab", step, G)
                Dn, En = np.linalg.solve(S.T, Dc.T).T, S @ Ec
                hn = np.einsum("kab,ab->k", G, En @ En.T - Dn.T @ Dn)
                if (np.sum(Dn**2) + np.sum(En**2) < size
                        or np.abs(hn).max() < np.abs(h).max()):
                    break
                t *= 0.5
            else:
                break
            Dc, Ec = Dn, En
        D[:, idx], E[idx] = Dc, Ec
    return D, E
