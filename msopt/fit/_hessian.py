"""Exact Hessian of the NLP's Lagrangian, assembled from its block structure.

Every weighted residual row of term (i, j) is
``rho_l = w_l (Z_l a_ij + sum_p Phi_lp D_ip E_pj - y_l)``, so with
``P_ij = Phi^T W_ij^2 Phi``, ``G_ij = Z^T W_ij^2 Phi``, ``H_ij = Z^T W_ij^2 Z`` and
``u_ij,p = sum_l w_l rho_l Phi_lp`` the Hessian of ``f = sum rho^2`` is, up to the
factor 2,

* ``a_ij a_ij``: ``H_ij``; ``a_ij D_ip``: ``G_ij[:, p] E_pj``; ``a_ij E_pj``: ``G_ij[:, p] D_ip``;
* ``D_ip D_iq``: ``sum_j P_ij[p, q] E_pj E_qj``; ``E_pj E_qj``: ``sum_i P_ij[p, q] D_ip D_iq``;
* ``D_ip E_qj``: ``P_ij[p, q] D_iq E_pj + delta_pq u_ij,p``.

The match constraints add ``lambda_c Phi_{l_c, p}`` to ``D_ip E_pj`` of their term (the
slope at k = 0 of a rigid-body column: ``-1/r_p``) and
the gauge ``||D_p||^2 - ||E_p||^2`` adds ``+-2 lambda_p`` on the diagonals. With free
roots, ``Phi' = dPhi/dr`` and ``Phi''`` add the blocks ``r_p r_q``
(``sum_t v_p v_q Phi'^T W^2 Phi'`` and ``delta_pq sum_t v_p Phi''^T W^2 e``), ``r_p a``,
``r_p D_iq`` and ``r_p E_qj`` (Gauss-Newton products plus the residual terms with
``Phi'``), and the constraints their ``Phi'``, ``Phi''`` terms. CasADi's AD
builds the same matrix (checked in the tests) but its construction time grows steeply
with the size of the table.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ._terms import coefficient_basis, lag_basis, lag_basis_derivative

__all__ = ["StructuredHessian"]


def _lag_bases(k, R):
    """:func:`lag_basis` at k and its first and second derivatives with respect to each
    root (real rows, then imaginary rows)."""
    kk = np.asarray(k, dtype=float)[:, None]
    r = np.asarray(R, dtype=float)[None, :]
    den = kk**2 + r**2
    d2 = np.vstack([2 * kk**2 * (3 * r**2 - kk**2) / den**3,
                    2 * kk * r * (3 * kk**2 - r**2) / den**3])
    return lag_basis(k, R), lag_basis_derivative(k, R), d2


class StructuredHessian(ca.Callback):
    """``hess_lag`` for Ipopt: (x, p, lam_f, lam_g) -> triu of the Lagrangian Hessian;
    with ``scaled``, (y, sigma, lam_f, lam_g) -> the Hessian in the scaled variables
    ``y = x / sigma``, ``diag(sigma) H(x) diag(sigma)`` (``_Builder.variable_scale``).

    Parameters
    ----------
    builder : msopt.fit.nlp._Builder
        The NLP of :func:`msopt.fit.fit_nlp`: its table, weights, variable layout
        (``slices``), constraint blocks and entries, and constraint scales
        (``g_scale``); with fixed roots, the roots.
    scale : float
        The objective's scale: Ipopt minimizes ``f / scale``, ``f`` the squared error
        of Eq. 30 (``sum rho^2``).
    gauss_newton : bool, optional
        The objective's part in Gauss-Newton form, ``2 J^T J / scale`` (no residual
        curvature). Default False: the exact Hessian.
    constraint_curvature : bool, optional
        With ``gauss_newton``, keep the constraints' curvature (their multipliers'
        terms); the exact Hessian always has it. Default True.
    scaled : bool, optional
        Inputs ``(y, sigma, lam_f, lam_g)`` with ``x = sigma * y`` (Ipopt started at a
        projected optimum); default False: ``(x, p, lam_f, lam_g)`` with an empty ``p``.
    """

    def __init__(self, builder, scale: float, *, gauss_newton: bool = False,
                 constraint_curvature: bool = True, scaled: bool = False):
        ca.Callback.__init__(self)
        # scaled: inputs (y, sigma, ...) with x = sigma * y; else (x, empty p, ...)
        self.scaled = bool(scaled)
        # Gauss-Newton: the objective's part is 2 J^T J (no residual curvature), and the
        # constraints' curvature only with constraint_curvature
        self.gn = bool(gauss_newton)
        self.ccurv = bool(constraint_curvature) or not self.gn
        b = builder
        d = b.data
        self.n_r, self.n_c, self.m = n_r, n_c, m = b.n_r, b.n_c, b.m
        self.n_x, self.n_g = b.n_x, int(b.g.shape[0])
        self.g_scale = b.g_scale
        self.scale = float(scale)
        self.sl = b.slices
        self.free = b.free
        self.k = np.asarray(d.k)
        Z = coefficient_basis(d.k)  # (L, 3)
        w = np.concatenate([b.W, b.W], axis=0).transpose(1, 2, 0)  # (n_r, n_c, L)
        w2 = (w**2).reshape(n_r * n_c, -1)
        y = np.concatenate([d.Q.real, d.Q.imag], axis=0).transpose(1, 2, 0).reshape(n_r * n_c, -1)
        self.Z, self.w2, self.y = Z, w2, y
        self.Hz = np.einsum("tl,la,lb->tab", w2, Z, Z)
        # constraint entries: a scalar constraint is a weighted sum of lag-basis rows of
        # terms (i, j): rows 0..2n_k-1 are the table's real and imaginary rows, 2n_k the
        # slope at k = 0, then the real and imaginary rows of further k (b.basis_k)
        starts = np.cumsum([0] + b.block_sizes)
        ent = np.array([(i, j, row, starts[blk] + r, w) for blk, r, i, j, row, w in b.con_terms],
                       dtype=float).reshape(-1, 5)
        self.ci, self.cj, self.cl, self.cg = (ent[:, c].astype(int) for c in range(4))
        self.cw = ent[:, 4]
        self.k_extra = np.asarray(b.basis_k, dtype=float)
        if not self.free:
            self._set_roots(np.asarray(b.ap.R).ravel())
        gauge = [k for k, blk in enumerate(b.blocks) if blk[5] == "gauge"][0]
        self.g_gauge = np.arange(starts[gauge], starts[gauge] + m)
        self._pattern()
        self.construct("msopt_structured_hess", {})

    def _set_roots(self, R):
        """Lag basis and its root derivatives, and the weighted products built on them."""
        r = np.asarray(R, dtype=float)[None, :]
        self.Phi, d1, d2 = _lag_bases(self.k, R)
        self.Phi1, self.Phi2 = d1, d2
        # constraint rows: the table rows, the slope at k = 0 (-1/r and derivatives), then
        # the real and imaginary rows at the further k of the constraints (per k: Re, Im)
        nke = self.k_extra.size
        ex0, ex1, ex2 = (a.reshape(2, nke, r.size).transpose(1, 0, 2).reshape(-1, r.size)
                         for a in _lag_bases(self.k_extra, R))
        self.Phic = np.vstack([self.Phi, -1.0 / r, ex0])
        self.Phi1c = np.vstack([d1, 1.0 / r**2, ex1])
        self.Phi2c = np.vstack([d2, -2.0 / r**3, ex2])
        n_r, n_c, m = self.n_r, self.n_c, self.m
        w2, Z, Phi = self.w2, self.Z, self.Phi
        w2Phi = w2[:, :, None] * Phi[None]  # (T, L, m)
        self.G = np.matmul(Z.T[None], w2Phi)  # (T, 3, m)
        self.P = np.matmul(Phi.T[None], w2Phi).reshape(n_r, n_c, m, m)
        if self.free:
            w2d1 = w2[:, :, None] * d1[None]
            self.G1 = np.matmul(Z.T[None], w2d1)
            self.P11 = np.matmul(d1.T[None], w2d1)
            self.P10 = np.matmul(Phi.T[None], w2d1).transpose(0, 2, 1).reshape(n_r, n_c, m, m)

    # indices into x ------------------------------------------------------------------
    def _iD(self, i, p):
        return self.sl["D"].start + p * self.n_r + i

    def _iE(self, p, j):
        return self.sl["E"].start + j * self.m + p

    def _iR(self, p):
        return self.sl["R"].start + p

    def _iA(self, a, i, j):
        return self.sl[("A0", "A1", "A2")[a]].start + j * self.n_r + i

    def _pattern(self):
        n_r, n_c, m = self.n_r, self.n_c, self.m
        ti, tj = np.meshgrid(np.arange(n_r), np.arange(n_c), indexing="ij")
        ti, tj = ti.ravel(), tj.ravel()  # term t = i * n_c + j
        self._ti, self._tj = ti, tj  # kept for values(), called every Ipopt iteration
        rows, cols = [], []
        # a-a
        for a in range(3):
            for bb in range(a, 3):
                rows.append(self._iA(a, ti, tj))
                cols.append(self._iA(bb, ti, tj))
        p = np.arange(m)
        # D-a and E-a (D, E come before A in x)
        for a in range(3):
            rows.append(self._iD(ti[:, None], p[None, :]).ravel())
            cols.append(np.repeat(self._iA(a, ti, tj), m))
            rows.append(self._iE(p[None, :], tj[:, None]).ravel())
            cols.append(np.repeat(self._iA(a, ti, tj), m))
        # D-D (per row i), E-E (per column j), upper triangle in p <= q
        pu, qu = np.triu_indices(m)
        ii = np.arange(n_r)
        rows.append(self._iD(ii[:, None], pu[None, :]).ravel())
        cols.append(self._iD(ii[:, None], qu[None, :]).ravel())
        jj = np.arange(n_c)
        rows.append(self._iE(pu[None, :], jj[:, None]).ravel())
        cols.append(self._iE(qu[None, :], jj[:, None]).ravel())
        # D-E: all (i, p) x (q, j)
        iD = self._iD(ii[:, None], p[None, :])  # (n_r, m)
        iE = self._iE(p[:, None], jj[None, :])  # (m, n_c)
        rows.append(np.broadcast_to(iD[:, :, None, None], (n_r, m, m, n_c)).ravel())
        cols.append(np.broadcast_to(iE[None, None, :, :], (n_r, m, m, n_c)).ravel())
        if self.free:
            # R-R (p <= q), D-R, E-R, R-A
            rows.append(self._iR(pu))
            cols.append(self._iR(qu))
            rows.append(np.broadcast_to(iD[:, :, None], (n_r, m, m)).ravel())
            cols.append(np.broadcast_to(self._iR(p)[None, None, :], (n_r, m, m)).ravel())
            rows.append(np.broadcast_to(iE[:, :, None], (m, n_c, m)).ravel())
            cols.append(np.broadcast_to(self._iR(p)[None, None, :], (m, n_c, m)).ravel())
            for a in range(3):
                rows.append(np.broadcast_to(self._iR(p)[None, :], (ti.size, m)).ravel())
                cols.append(np.repeat(self._iA(a, ti, tj), m))
        r = np.concatenate(rows).astype(np.int64)
        c = np.concatenate(cols).astype(np.int64)
        lo, hi = np.minimum(r, c), np.maximum(r, c)  # upper triangle
        key = hi * self.n_x + lo  # column-major (CCS) order: by column, then row
        uniq, self.pos = np.unique(key, return_inverse=True)
        col = (uniq // self.n_x).astype(np.int64)
        row = (uniq % self.n_x).astype(np.int64)
        colind = np.searchsorted(col, np.arange(self.n_x + 1)).astype(np.int64)
        self.sp = ca.Sparsity(self.n_x, self.n_x, colind.tolist(), row.tolist())
        self.n_nz = uniq.size
        self._nz_row, self._nz_col = row, col

    def _root_parts(self, f, D, E, e, lam, pu, qu):
        """Hessian entries with a root: R-R, D-R, E-R, R-A (in the pattern's order)."""
        n_r, n_c, m = self.n_r, self.n_c, self.m
        v = D[:, None, :] * E.T[None, :, :]  # (n_r, n_c, m)
        vt = v.reshape(n_r * n_c, m)
        u1 = np.einsum("tl,tl,lp->tp", self.w2, e, self.Phi1).reshape(n_r, n_c, m)
        u2 = np.einsum("tl,tl,lp->tp", self.w2, e, self.Phi2)
        RR = f * np.einsum("tp,tq,tpq->pq", vt, vt, self.P11)
        # D_iq r_p: sum_j v_p P10[p, q] E_qj (+ delta_pq sum_j E_pj u1_p)
        DR = f * np.einsum("ijp,ijpq,qj->iqp", v, self.P10, E)
        ER = f * np.einsum("ijp,ijpq,iq->qjp", v, self.P10, D)
        ar = np.arange(m)
        if not self.gn:
            RR[ar, ar] += f * np.einsum("tp,tp->p", vt, u2)
            DR[:, ar, ar] += f * np.einsum("pj,ijp->ip", E, u1)
            ER[ar, :, ar] += f * np.einsum("ip,ijp->pj", D, u1)
        if self.ci.size and self.ccurv:
            lc = lam[self.cg] * self.cw
            ph1 = self.Phi1c[self.cl]  # (n_con, m)
            ph2 = self.Phi2c[self.cl]
            vc = v[self.ci, self.cj]  # (n_con, m)
            RR[ar, ar] += np.einsum("c,cp,cp->p", lc, ph2, vc)
            pp = ar[None, :]
            np.add.at(DR, (self.ci[:, None], pp, pp), lc[:, None] * ph1 * E[:, self.cj].T)
            np.add.at(ER, (pp, self.cj[:, None], pp), lc[:, None] * ph1 * D[self.ci])
        out = [RR[pu, qu], DR.ravel(), ER.ravel()]
        for a in range(3):
            out.append((f * self.G1[:, a, :] * vt).ravel())
        return out

    # Callback protocol ------------------------------------------------------------------
    def get_n_in(self):
        return 4

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ("x", "p", "lam_f", "lam_g")[i]

    def get_name_out(self, i):
        return "hess_gamma_x_x"

    def get_sparsity_in(self, i):
        n_p = self.n_x if self.scaled else 0
        return (ca.Sparsity.dense(self.n_x, 1), ca.Sparsity.dense(n_p, 1),
                ca.Sparsity.dense(1, 1), ca.Sparsity.dense(self.n_g, 1))[i]

    def get_sparsity_out(self, i):
        return self.sp

    def eval(self, arg):
        y = np.asarray(arg[0]).ravel()
        sigma = np.asarray(arg[1]).ravel() if self.scaled else None
        lam_f = float(arg[2])
        lam = np.asarray(arg[3]).ravel()
        return [ca.DM(self.sp, self._scaled(y, sigma, lam_f, lam))]

    def has_eval_buffer(self):
        return True

    def eval_buffer(self, arg, res):
        """Copy-free evaluation: the nonzeros straight into CasADi's output buffer (a
        new DM per call would copy every nonzero)."""
        y = np.frombuffer(arg[0], dtype=np.float64)
        sigma = np.frombuffer(arg[1], dtype=np.float64) if self.scaled else None
        lam_f = float(np.frombuffer(arg[2], dtype=np.float64)[0])
        lam = np.frombuffer(arg[3], dtype=np.float64)
        out = np.frombuffer(res[0], dtype=np.float64)
        out[:] = self._scaled(y, sigma, lam_f, lam)
        return 0

    def _scaled(self, y, sigma, lam_f, lam):
        """Nonzeros of ``diag(sigma) H(sigma * y) diag(sigma)`` (of ``H(y)`` when sigma
        is None); lam are the multipliers of the scaled g."""
        if sigma is None:
            return self.values(y, lam_f, lam / self.g_scale)
        h = self.values(sigma * y, lam_f, lam / self.g_scale)
        return h * (sigma[self._nz_row] * sigma[self._nz_col])

    def values(self, x, lam_f, lam):
        """Nonzeros of the upper triangle of the Lagrangian's Hessian
        ``lam_f f / scale + lam^T g`` at ``x``, in the order of the sparsity pattern
        (compressed columns).

        Parameters
        ----------
        x : ndarray, shape (n_x,)
            The NLP variables (D, E, the roots when free, A0, A1, A2, at the builder's
            ``slices``), unscaled.
        lam_f : float
            Multiplier of the objective.
        lam : ndarray, shape (n_g,)
            Multipliers of the unscaled constraints ``g`` (Ipopt's, of ``g / g_scale``,
            divided by ``g_scale``).

        Returns
        -------
        ndarray, shape (n_nz,)
        """
        n_r, n_c, m = self.n_r, self.n_c, self.m
        sl = self.sl
        D = x[sl["D"]].reshape(m, n_r).T
        E = x[sl["E"]].reshape(n_c, m).T
        A = np.stack([x[sl[k]].reshape(n_c, n_r).T for k in ("A0", "A1", "A2")], axis=-1)
        if self.free:
            self._set_roots(x[sl["R"]])
        f = 2.0 * lam_f / self.scale
        v = (D[:, None, :] * E.T[None, :, :]).reshape(n_r * n_c, m)
        e = A.reshape(n_r * n_c, 3) @ self.Z.T + v @ self.Phi.T - self.y  # (T, L)
        u = np.einsum("tl,tl,lp->tp", self.w2, e, self.Phi).reshape(n_r, n_c, m)
        ti, tj = self._ti, self._tj
        parts = []
        for a in range(3):
            for bb in range(a, 3):
                parts.append(f * self.Hz[:, a, bb])
        Et = E[:, tj].T  # (T, m): E_pj per term
        Di = D[ti]  # (T, m): D_ip per term
        for a in range(3):
            parts.append((f * self.G[:, a, :] * Et).ravel())
            parts.append((f * self.G[:, a, :] * Di).ravel())
        P = self.P
        DD = np.einsum("ijpq,pj,qj->ipq", P, E, E)
        EE = np.einsum("ijpq,ip,iq->jpq", P, D, D)
        gl = lam[self.g_gauge] if self.ccurv else np.zeros(m)
        idx = np.arange(m)
        DD = f * DD
        EE = f * EE
        DD[:, idx, idx] += 2.0 * gl[None, :]
        EE[:, idx, idx] -= 2.0 * gl[None, :]
        pu, qu = np.triu_indices(m)
        parts.append(DD[:, pu, qu].ravel())
        parts.append(EE[:, pu, qu].ravel())
        DE = f * np.einsum("ijpq,iq,pj->ipqj", P, D, E)
        diag = np.zeros_like(u) if self.gn else f * u  # (n_r, n_c, m)
        if self.ci.size and self.ccurv:
            np.add.at(diag, (self.ci, self.cj),
                      (lam[self.cg] * self.cw)[:, None] * self.Phic[self.cl])
        DE[:, idx, idx, :] += diag.transpose(0, 2, 1)
        parts.append(DE.ravel())
        if self.free:
            parts.extend(self._root_parts(f, D, E, e, lam, pu, qu))
        return np.bincount(self.pos, weights=np.concatenate(parts), minlength=self.n_nz)
