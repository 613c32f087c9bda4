"""Linear extra constraints eliminated row by row, for the variable projection.

Every scalar constraint of :class:`~msopt.fit.linear.LinearRows` restricts one row i of
Q~, linearly in that row's coefficients and lag coefficients. For fixed roots and E
the row's unknowns are ``D_i`` and, on terms whose table constraints leave some of
``(A0, A1, A2)`` free, the moves ``delta_ij`` of those coefficients from their
least-squares values (:class:`~msopt.fit._terms.TermSystem`: ``a = alpha + Gamma v + N
delta`` adds ``delta^T Gz delta`` to the squared error). A constraint c of row i reads

.. math::

    \\sum_j w_{cj}(R)^T (D_i \\circ E_j) + \\sum_j \\beta_{cj}^T \\delta_{ij} = t_c ,
    \\qquad w_{cj} = \\sum_e w_e (\\Gamma_{ij}^T z_e + \\phi_e(R)),\\;
    \\beta_{cj} = \\sum_e w_e N_{ij}^T z_e .

The deltas are eliminated exactly: with ``S = sum_j beta_j Gz_j^+ beta_j^T = V diag(sigma)
V^T``, the directions with ``sigma > 0`` cost ``y^T S^+ y`` for a violation y of the
D-part (extra least-squares rows, "soft"), the others must hold exactly with D alone
("hard"). Each row's problem is then an equality-constrained linear least-squares
problem in ``D_i`` whose matrices depend on E and R, and the projected error of Eq. 30
stays a smooth function of E and R (:mod:`msopt.fit.varpro`). Rows with the same
numbers of constraints and hard directions are solved together, as stacked arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix

from .linear import basis_rows

__all__ = ["RowConstraints", "RowSystem", "solve_rows", "rows_normal_equations"]

# a direction of S counts as exact ("hard") when its softness, relative to the row's
# data weights and the constraint's own weights, is below this (dimensionless)
_HARD = 1e-12


def _cat(rows, field, dtype=float):
    return (np.concatenate([np.asarray(getattr(r, field)) for r in rows]).astype(dtype)
            if rows else np.zeros(0, dtype=dtype))


class RowConstraints:
    """The linear extra constraints of one fit, merged, with the inequalities held at a
    bound (the active set) as equalities.

    Built for one table, table constraints and weights: the root-independent parts are
    computed at the first :meth:`system` call and kept.

    Parameters
    ----------
    rows : sequence of LinearRows
        The constraint sets; their scalar constraints are numbered in this order.
    active : array_like of int, shape (n,), optional
        Per scalar constraint: 0 not in force (an inequality off its bounds), -1 held
        at its lower bound, +1 at its upper bound; equalities are always in force.
        Default: no inequality in force.
    """

    def __init__(self, rows, active=None):
        rows = list(rows)
        self.rows = rows
        off = np.cumsum([0] + [r.n_con for r in rows])
        self.n = int(off[-1])
        self.row = _cat(rows, "row", np.int64)
        self.lower, self.upper = _cat(rows, "lower"), _cat(rows, "upper")
        self.con = (np.concatenate([r.con + o for r, o in zip(rows, off[:-1], strict=True)])
                    if rows else np.zeros(0, dtype=np.int64))
        self.col = _cat(rows, "col", np.int64)
        self.kind = _cat(rows, "kind", np.int64)
        self.k = _cat(rows, "k")
        self.weight = _cat(rows, "weight")
        self.equality = self.lower == self.upper
        act = np.zeros(self.n, dtype=np.int64) if active is None else np.asarray(active)
        self.active = np.where(self.equality, 0, act).astype(np.int64)
        self._groups = None

    @property
    def in_force(self) -> np.ndarray:
        """Constraints held as equalities (equalities and active inequalities)."""
        return self.equality | (self.active != 0)

    @property
    def target(self) -> np.ndarray:
        """The value each constraint in force is held at."""
        return np.where(self.active > 0, self.upper, self.lower)

    def with_active(self, active) -> RowConstraints:
        """The same constraints with another active set.

        Parameters
        ----------
        active : array_like of int, shape (n,)
            As for the constructor: per constraint 0, -1 or +1.

        Returns
        -------
        RowConstraints
            A new object (its root-independent parts are computed again).
        """
        return RowConstraints(self.rows, active)

    def values(self, A0, A1, A2, D, E, R) -> np.ndarray:
        """All constrained values at the given matrices, shape (n,), in the order of the
        scalar constraints (:meth:`LinearRows.values <msopt.fit.linear.LinearRows.values>`
        of each set).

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
        return (np.concatenate([r.values(A0, A1, A2, D, E, R) for r in self.rows])
                if self.rows else np.zeros(0))

    def violation(self, values) -> np.ndarray:
        """Amount outside the bounds, per constraint (zero inside them).

        Parameters
        ----------
        values : ndarray, shape (n,)
            Constrained values, as from :meth:`values`.

        Returns
        -------
        ndarray, shape (n,)
            ``max(lower - values, values - upper, 0)``.
        """
        return np.maximum(np.maximum(self.lower - values, values - self.upper), 0.0)

    def system(self, ts) -> RowSystem:
        """Every row's matrices at the roots of a term system ``ts`` (with their root
        derivatives when ``ts`` has them): the constrained rows in groups, the others
        in one group without constraints.

        Parameters
        ----------
        ts : TermSystem
            The reduced per-term system (:mod:`msopt.fit._terms`) of the table,
            constraints and weights these constraints are used with; the first call
            keeps the parts that do not depend on the roots, so every later ``ts``
            must come from the same table, constraints and weights.

        Returns
        -------
        RowSystem
        """
        if self._groups is None:
            self._groups = self._prepare(ts)
        return RowSystem.build(self, self._groups, ts)

    def _prepare(self, ts):
        """Root-independent parts per constrained row (beta, the constants, the soft and
        hard directions of S), stacked in groups of rows of equal counts."""
        force = np.flatnonzero(self.in_force)
        z, _ = basis_rows(self.kind, self.k, ts.basis)
        n_c = ts.alpha.shape[1]
        per_row = []
        for i in np.unique(self.row[force]):
            cons = force[self.row[force] == i]
            loc = np.full(self.n, -1)
            loc[cons] = np.arange(cons.size)
            ent = np.flatnonzero(loc[self.con] >= 0)
            ci, j = loc[self.con[ent]], self.col[ent]
            wz = self.weight[ent, None] * z[ent]  # (n_ent, 3)
            beta = np.zeros((cons.size, n_c, 3))
            const = np.zeros(cons.size)
            np.add.at(beta, (ci, j), np.einsum("eap,ea->ep", ts.N[i, j], wz))
            np.add.at(const, ci, np.einsum("ea,ea->e", ts.alpha[i, j], wz))
            Gp = np.linalg.pinv(ts.Gz[i], hermitian=True)  # (n_c, 3, 3)
            S = np.einsum("cja,jab,djb->cd", beta, Gp, beta)
            sig, V = np.linalg.eigh(0.5 * (S + S.T))  # ascending: the hard ones first
            wdata = float(np.sqrt(np.mean(ts.Psi[i] ** 2)))
            wcon = max(float(np.abs(self.weight[ent]).max()), 1e-300)
            n_h = int(np.sum(sig * (wdata / wcon) ** 2 <= _HARD))
            per_row.append((int(i), cons, ent, ci, beta, const, Gp, V, sig, n_h))
        groups = {}
        for item in per_row:
            groups.setdefault((item[1].size, item[9]), []).append(item)
        n_r = ts.alpha.shape[0]
        free = np.setdiff1d(np.arange(n_r), [it[0] for it in per_row])
        out = [_Group.free(free, n_c)] if free.size else []
        for (_, n_h), items in groups.items():
            g_idx = np.concatenate([np.full(it[2].size, a) for a, it in enumerate(items)])
            out.append(_Group(
                rows=np.array([it[0] for it in items]), n_h=n_h,
                cons=np.stack([it[1] for it in items]),
                ent=np.concatenate([it[2] for it in items]), gi=g_idx,
                ci=np.concatenate([it[3] for it in items]),
                beta=np.stack([it[4] for it in items]), const=np.stack([it[5] for it in items]),
                Gp=np.stack([it[6] for it in items]), V=np.stack([it[7] for it in items]),
                sig=np.stack([it[8] for it in items])))
        return out


@dataclass
class _Group:
    """Root-independent data of rows with equal numbers of constraints (``n_i``) and
    hard directions (``n_h``), stacked over the g rows."""

    rows: np.ndarray  # (g,)
    n_h: int
    cons: np.ndarray  # (g, n_i) global constraint indices
    ent: np.ndarray  # entries of these rows' constraints
    gi: np.ndarray  # their row in the group
    ci: np.ndarray  # their constraint within the row
    beta: np.ndarray  # (g, n_i, n_c, 3)
    const: np.ndarray  # (g, n_i)
    Gp: np.ndarray  # (g, n_c, 3, 3)
    V: np.ndarray  # (g, n_i, n_i)
    sig: np.ndarray  # (g, n_i)
    scatter: object = None  # sparse (g n_i n_c, n_ent): entries -> (row, con, col)

    @classmethod
    def free(cls, rows, n_c) -> _Group:
        """Rows without extra constraints."""
        g = rows.size
        return cls(rows=np.asarray(rows), n_h=0, cons=np.zeros((g, 0), dtype=np.int64),
                   ent=np.zeros(0, dtype=np.int64), gi=np.zeros(0, dtype=np.int64),
                   ci=np.zeros(0, dtype=np.int64), beta=np.zeros((g, 0, n_c, 3)),
                   const=np.zeros((g, 0)), Gp=np.zeros((g, n_c, 3, 3)),
                   V=np.zeros((g, 0, 0)), sig=np.zeros((g, 0)))


@dataclass
class _GroupSystem:
    """A group of rows at one set of roots: the soft rows ``Ws`` (g, n_soft, n_cols,
    n_f), scaled by ``1/sqrt(sigma)``, with targets ``ts``; the hard rows ``Wh``
    (g, n_hard, n_cols, n_f) with targets ``th``; their derivatives ``dWs``, ``dWh`` by
    the roots' ``u``, one column per dependency of the basis (None for fixed roots);
    ``W`` and ``t`` unrotated. One column per lag function f: a constraint's value is
    ``sum_j sum_f W[c, j, f] v_ijf``."""

    fixed: _Group
    W: np.ndarray
    t: np.ndarray
    Ws: np.ndarray
    ts: np.ndarray
    Wh: np.ndarray
    th: np.ndarray
    dWs: np.ndarray | None
    dWh: np.ndarray | None

    @classmethod
    def build(cls, rc: RowConstraints | None, fx: _Group, ts) -> _GroupSystem:
        basis = ts.basis
        deriv = ts.dPsi is not None
        g, n_i = fx.cons.shape
        n_c, n_f, n_d = ts.alpha.shape[1], basis.n_f, basis.n_dep
        if n_i == 0:  # rows without extra constraints
            e4 = np.zeros((g, 0, n_c, n_f))
            d4 = np.zeros((g, 0, n_c, n_d)) if deriv else None
            return cls(fixed=fx, W=e4, t=np.zeros((g, 0)), Ws=e4, ts=np.zeros((g, 0)),
                       Wh=e4, th=np.zeros((g, 0)), dWs=d4, dWh=d4)
        ent, gi, ci = fx.ent, fx.gi, fx.ci
        i, j = fx.rows[gi], rc.col[ent]
        we = rc.weight[ent][:, None]
        if deriv:
            z, phi, dphi = basis_rows(rc.kind[ent], rc.k[ent], basis, derivative=True)
        else:
            z, phi = basis_rows(rc.kind[ent], rc.k[ent], basis)
        if fx.scatter is None:  # the incidence of entries on (row, constraint, column)
            # sparse: one entry per column (dense it grows as the square of the rows)
            fx.scatter = csr_matrix((np.ones(ent.size), ((gi * n_i + ci) * n_c + j,
                                                         np.arange(ent.size))),
                                    shape=(g * n_i * n_c, ent.size))
        Gz = np.einsum("eaf,ea->ef", ts.Gamma[i, j], z)
        W = (fx.scatter @ (we * (Gz + phi))).reshape(g, n_i, n_c, n_f)
        t = rc.target[fx.cons] - fx.const
        n_h = fx.n_h
        scale = 1.0 / np.sqrt(fx.sig[:, n_h:])

        def rotate(X):
            Xr = np.einsum("gcd,gcjp->gdjp", fx.V, X)
            return Xr[:, n_h:] * scale[:, :, None, None], Xr[:, :n_h]

        Ws, Wh = rotate(W)
        tr = np.einsum("gcd,gc->gd", fx.V, t)
        dWs = dWh = None
        if deriv:
            dGz = np.einsum("ead,ea->ed", ts.dGamma[i, j], z)
            dW = (fx.scatter @ (we * (dGz + dphi))).reshape(g, n_i, n_c, n_d)
            dWs, dWh = rotate(dW)
        return cls(fixed=fx, W=W, t=t, Ws=Ws, ts=tr[:, n_h:] * scale, Wh=Wh, th=tr[:, :n_h],
                   dWs=dWs, dWh=dWh)

    def deltas(self, basis, D, E) -> np.ndarray:
        """The moves ``delta_ij`` (g, n_cols, 3) of the free coefficients that, with D,
        meet the soft directions of the rows' constraints (least squares in ``Gz``)."""
        fx = self.fixed
        v = basis.lag_coefficients(D[fx.rows], E)  # (g, n_c, n_f)
        y = self.t - np.einsum("gcjf,gjf->gc", self.W, v)
        Vs, ss = fx.V[:, :, fx.n_h:], fx.sig[:, fx.n_h:]
        zc = np.einsum("gcd,gd->gc", Vs, np.einsum("gcd,gc->gd", Vs, y) / ss)
        return np.einsum("gjab,gcjb,gc->gja", fx.Gp, fx.beta, zc)


class RowSystem:
    """Every row at one set of roots, in groups (:class:`_GroupSystem`).

    Parameters
    ----------
    groups : list of _GroupSystem
        The groups of rows, every row in exactly one; :meth:`build` and
        :meth:`unconstrained` make them.
    """

    def __init__(self, groups):
        self.groups = groups

    @classmethod
    def build(cls, rc, groups, ts) -> RowSystem:
        """The groups of rows at the roots of ``ts``.

        Parameters
        ----------
        rc : RowConstraints
            The extra constraints.
        groups : list of _Group
            Their root-independent parts, per group of rows (as
            :meth:`RowConstraints.system` prepares them).
        ts : TermSystem
            The reduced per-term system at the roots.

        Returns
        -------
        RowSystem
        """
        return cls([_GroupSystem.build(rc, g, ts) for g in groups])

    @classmethod
    def unconstrained(cls, ts) -> RowSystem:
        """All rows in one group, without extra constraints.

        Parameters
        ----------
        ts : TermSystem
            The reduced per-term system at the roots.

        Returns
        -------
        RowSystem
        """
        n_r, n_c = ts.alpha.shape[:2]
        return cls([_GroupSystem.build(None, _Group.free(np.arange(n_r), n_c), ts)])

    def deltas(self, basis, D, E) -> dict:
        """Per constrained row i its ``delta`` (n_cols, 3), see :meth:`_GroupSystem.deltas`.

        Parameters
        ----------
        basis : LagBasis
            The lag functions of the roots the system was built at.
        D : ndarray, shape (n_rows, m)
            The lag matrix D.
        E : ndarray, shape (m, n_cols)
            The lag matrix E.

        Returns
        -------
        dict of int to ndarray
            Row index -> the moves of its free coefficients ``(A0, A1, A2)`` per column;
            rows without extra constraints are absent.
        """
        out = {}
        for gs in self.groups:
            if gs.fixed.cons.shape[1]:
                d = gs.deltas(basis, D, E)
                for a, i in enumerate(gs.fixed.rows):
                    out[int(i)] = d[a]
        return out


@dataclass
class RowSolution:
    """The (constrained) least squares of a group of rows at one E (stacked over g):
    D rows ``x`` (g, m), multipliers ``lam`` (g, n_h), data residuals ``rd`` (g, n_c, L),
    soft residuals ``rs`` (g, n_s), Gram matrices ``G = M^T M`` (g, m, m), the rows'
    matrices ``M`` (g, n_c, L, m), soft and hard row matrices ``Ms`` (g, n_s, m),
    ``Ch`` (g, n_h, m); for the KKT solves the map ``Ph`` (g, m, n_h) of hard targets to
    a particular solution, a basis ``Z`` (g, m, k) of the hard constraints' null space
    (None: no hard constraints, the identity) and the triangular factor ``rr``
    (g, k, k) of ``M Z``."""

    x: np.ndarray
    lam: np.ndarray
    rd: np.ndarray
    rs: np.ndarray
    G: np.ndarray
    M: np.ndarray
    Ms: np.ndarray
    Ch: np.ndarray
    Ph: np.ndarray
    Z: np.ndarray | None
    rr: np.ndarray

    @property
    def f(self) -> float:
        return float(np.sum(self.rd**2) + np.sum(self.rs**2))

    def rescaled(self, norm: np.ndarray) -> RowSolution:
        """The same solution after E's rows are divided by ``norm`` and D's columns
        multiplied by it (a gauge: one factor per chain): the residuals and multipliers
        are unchanged."""
        n = norm[None, :, None]
        return RowSolution(x=self.x * norm, lam=self.lam, rd=self.rd, rs=self.rs,
                           G=self.G / np.outer(norm, norm), M=self.M / norm,
                           Ms=self.Ms / norm, Ch=self.Ch / norm, Ph=self.Ph * n,
                           Z=None if self.Z is None else self.Z * n,
                           rr=self.rr / norm if self.Z is None else self.rr)

    def kkt(self, rhs: np.ndarray, h: np.ndarray | None = None) -> np.ndarray:
        """``dx`` of ``[[G, C^T], [C, 0]] [dx; dlam] = [rhs; h]`` (rhs (g, m, n), h
        (g, n_h, n)), by the null space of C and the triangular factor of ``M Z`` (not
        by G, whose condition number is that of M squared)."""
        dx = 0.0
        if h is not None and h.shape[1]:
            dx = self.Ph @ h
            rhs = rhs - self.G @ dx
        rt = rhs if self.Z is None else self.Z.transpose(0, 2, 1) @ rhs
        w = np.linalg.solve(self.rr, np.linalg.solve(self.rr.transpose(0, 2, 1), rt))
        return dx + (w if self.Z is None else self.Z @ w)


def _row_matrix(W, E, basis):
    """``X[..., p] = sum_{f: p_f = p} sum_j W[..., j, f] E_{q_f j}`` for W (g, n, n_c, n_f):
    the rows' coefficients of D_i."""
    Y = np.einsum("gkjf,fj->gkf", W, E[basis.qf])
    if basis.diagonal:
        return Y
    out = np.zeros(Y.shape[:2] + (basis.m,))
    np.add.at(out, (slice(None), slice(None), basis.pf), Y)
    return out


def solve_rows(Psi, b, E, gs: _GroupSystem, basis) -> RowSolution | None:
    """For the rows of group ``gs`` (their ``Psi`` (g, n_c, L, n_f) and ``b`` (g, n_c, L)),
    ``min ||b - M x||^2`` with ``M_j[:, p] = sum_{f: p_f = p} Psi_j[:, f] E_{q_f j}``
    stacked over j plus the soft rows (:func:`_row_matrix` of ``Ws``), subject to
    ``Ch x = th`` (:func:`_row_matrix` of ``Wh``); KKT ``M^T M x + Ch^T lam = M^T b``.
    None when the hard constraints cannot be met (more than m, or dependent) or leave a
    row's D undetermined.

    Parameters
    ----------
    Psi : ndarray, shape (g, n_cols, L, n_f)
        The reduced lag basis of the group's g rows (``TermSystem.Psi`` at those rows),
        ``L = 2 n_k``.
    b : ndarray, shape (g, n_cols, L)
        Their reduced data (``TermSystem.b``).
    E : ndarray, shape (m, n_cols)
        The lag matrix E, fixed.
    gs : _GroupSystem
        The group's constraint rows at the same roots (an entry of
        ``RowSystem.groups``).
    basis : LagBasis
        The lag functions of those roots.

    Returns
    -------
    RowSolution or None
        The rows of D and the factors the Jacobian needs.
    """
    g, n_c, L, _ = Psi.shape
    m = basis.m
    Y = Psi * E[basis.qf].T[None, :, None, :]
    if basis.diagonal:
        M4 = Y
    else:
        M4 = np.zeros((g, n_c, L, m))
        for f in range(basis.n_f):
            M4[..., basis.pf[f]] += Y[..., f]
    Md = M4.reshape(g, n_c * L, m)
    Ms = _row_matrix(gs.Ws, E, basis)
    M = np.concatenate([Md, Ms], axis=1)
    bb = np.concatenate([b.reshape(g, n_c * L), gs.ts], axis=1)
    n_h = gs.th.shape[1]
    if n_h > m:
        return None
    Ch = _row_matrix(gs.Wh, E, basis)
    if n_h:
        Qc, Rc = np.linalg.qr(Ch.transpose(0, 2, 1), mode="complete")  # (g,m,m), (g,m,n_h)
        Rc = Rc[:, :n_h]
        dc = np.abs(np.diagonal(Rc, axis1=1, axis2=2))
        if not np.all(np.isfinite(dc)) or (dc.min(axis=1) <= 1e-12 * dc.max(axis=1)).any():
            return None
        Ph = Qc[:, :, :n_h] @ np.linalg.inv(Rc.transpose(0, 2, 1))  # C Ph = I
        xp = np.einsum("gpk,gk->gp", Ph, gs.th)
        Z = Qc[:, :, n_h:]
    else:
        Ph = np.zeros((g, m, 0))
        xp = np.zeros((g, m))
        Z = None
    x = xp
    rr = np.zeros((g, 0, 0))
    if Z is None or Z.shape[2]:
        MZ = M if Z is None else M @ Z
        q, rr = np.linalg.qr(MZ)
        d = np.abs(np.diagonal(rr, axis1=1, axis2=2))
        if not np.all(np.isfinite(d)) or (d.min(axis=1) <= 1e-13 * d.max(axis=1)).any():
            return None
        rhs = np.einsum("glk,gl->gk", q, bb - np.einsum("glp,gp->gl", M, xp))
        w = np.linalg.solve(rr, rhs[..., None])[..., 0]
        x = xp + (w if Z is None else np.einsum("gpk,gk->gp", Z, w))
    r = bb - np.einsum("glp,gp->gl", M, x)
    lam = np.zeros((g, n_h))
    if n_h:
        Mtr = np.einsum("glp,gl->gp", M, r)
        lam = np.linalg.solve(Rc, np.einsum("gpk,gp->gk", Qc[:, :, :n_h], Mtr)[..., None])[..., 0]
    G = M.transpose(0, 2, 1) @ M
    return RowSolution(x=x, lam=lam, rd=r[:, : n_c * L].reshape(g, n_c, L),
                       rs=r[:, n_c * L:], G=G, M=M4, Ms=Ms, Ch=Ch, Ph=Ph, Z=Z, rr=rr)


def _onehot(idx, n):
    out = np.zeros((idx.size, n))
    out[np.arange(idx.size), idx] = 1.0
    return out


def _extra_rows(Wk, dWk, wr, E, D, basis, n_e, n):
    """For rows ``sum_j sum_f Wk[g, k, j, f] D_{p_f} E_{q_f j}`` of the unknown D: the
    derivative of their value at D, ``U`` (g, n_k, n), and ``(dM)^T wr`` (g, m, n), by E
    (q-major) and u."""
    g, nk, n_c, n_f = Wk.shape
    m = basis.m
    pf, qf = basis.pf, basis.qf
    Sq = _onehot(qf, m)
    # d/dE_qj: sum_{f: q_f = q} Wk[.., j, f] D_{p_f}
    U = np.zeros((g, nk, n))
    U[:, :, :n_e] = np.einsum("gkjf,gf,fq->gkqj", Wk, D[:, pf], Sq).reshape(g, nk, n_e)
    # (dM/dE_qj)[:, p] = Wk[.., j, f(p, q)]: S[p, (q, j)] = sum_k Wk[k, j, f] wr_k
    Sk = np.zeros((g, m, n))
    Sk[:, pf[:, None], qf[:, None] * n_c + np.arange(n_c)[None, :]] = np.einsum(
        "gkjf,gk->gfj", Wk, wr)
    if dWk is not None:
        df, dl = basis.dep_f, basis.dep_l
        vdep = D[:, pf[df]][:, None, :] * E[qf[df]].T[None, :, :]  # (g, n_c, n_dep)
        U[:, :, n_e:] = np.einsum("gkjd,gjd,dl->gkl", dWk, vdep, _onehot(dl, m))
        # S[p, u_l] = sum_{dep: l} sum_j sum_k dWk[k, j, d] E_{q j} wr_k, p = p_{f_d}
        val = np.einsum("gkjd,dj,gk->gd", dWk, E[qf[df]], wr)
        np.add.at(Sk, (slice(None), pf[df], n_e + dl), val)
    return U, Sk


def _root_parts(T, D, E, rd, M4, A, basis, UtU, P, S, Utr) -> None:
    """The roots' columns of :func:`rows_normal_equations`'s ``U^T U``, ``P``, ``S``
    and ``U^T r`` (filled in place); ``A`` its ``U_E`` with the rows of each column j
    of E stacked."""
    g, n_c, L, _ = T.shape
    m = basis.m
    n_e = m * n_c
    pf, qf, df, dl = basis.pf, basis.qf, basis.dep_f, basis.dep_l
    vdep = D[:, pf[df]][:, None, :] * E[qf[df]].T[None, :, :]  # (g, n_c, n_dep)
    if basis.diagonal:
        Uu = T * vdep[:, :, None, :]
    else:
        Uu = (T * vdep[:, :, None, :]) @ _onehot(dl, m)
    B = Uu.transpose(1, 0, 2, 3).reshape(n_c, g * L, m)
    Eu = (A.transpose(0, 2, 1) @ B).transpose(1, 0, 2).reshape(n_e, m)
    UtU[:n_e, n_e:] = Eu
    UtU[n_e:, :n_e] = Eu.T
    Uf = Uu.reshape(-1, m)
    UtU[n_e:, n_e:] = Uf.T @ Uf
    P[:, :, n_e:] = M4.reshape(g, n_c * L, m).transpose(0, 2, 1) @ Uu.reshape(g, -1, m)
    val = np.einsum("gjd,dj->gd", np.einsum("gjld,gjl->gjd", T, rd), E[qf[df]])
    np.add.at(S, (slice(None), pf[df], n_e + dl), val)
    Utr[n_e:] = Uf.T @ rd.reshape(-1)


def rows_normal_equations(Psi, T, E, sol: RowSolution, gs: _GroupSystem, basis):
    """``J^T J`` and ``J^T r`` of a group of rows' residuals (summed over the rows), as a
    function of E (q-major, ``q * n_cols + j``) and, when ``T`` (the derivatives of
    ``Psi`` by the roots' ``u``, one column per dependency of ``basis``) is given, the
    root parameters; J the exact Jacobian of the projected residual (Golub and Pereyra).

    With ``U = (dM) x`` (the residual's derivative at fixed x), ``P = M^T U``,
    ``S = (dM)^T r``, ``Y = (dC)^T lam`` and ``Uh = (dC) x``, the derivative of the
    solution solves the differentiated KKT system
    ``[[G, C^T], [C, 0]] [dx; dlam] = [S - P - Y; -Uh]``; then ``J = -U - M dx``,
    ``J^T J = U^T U + P^T dx + dx^T P + dx^T G dx`` and ``J^T r = -U^T r + Uh^T lam``.

    Parameters
    ----------
    Psi : ndarray, shape (g, n_cols, L, n_f)
        The reduced lag basis of the group's g rows, as for :func:`solve_rows`.
    T : ndarray, shape (g, n_cols, L, n_dep), or None
        Its derivatives by the roots' ``u`` (``TermSystem.dPsi`` at the rows); None for
        fixed roots (E only).
    E : ndarray, shape (m, n_cols)
        The lag matrix E.
    sol : RowSolution
        :func:`solve_rows` of the same rows at this E.
    gs : _GroupSystem
        The group's constraint rows (with their root derivatives when ``T`` is given).
    basis : LagBasis
        The lag functions of the roots.

    Returns
    -------
    JtJ : ndarray, shape (n, n)
        Symmetric; ``n = m n_cols`` (plus m with ``T``).
    grad : ndarray, shape (n,)
        ``J^T r``.
    """
    g, n_c, L, n_f = Psi.shape
    m = basis.m
    n_e = m * n_c
    n_u = 0 if T is None else m
    n = n_e + n_u
    D, rd, M4 = sol.x, sol.rd, sol.M
    pf, qf = basis.pf, basis.qf
    Sq = _onehot(qf, m)
    # U_E[g, j, :, q] = d(M x)/dE_qj (block j), U_u[g, j, :, l] = d(M x)/du_l; the
    # sums over functions and rows as matrix products (BLAS)
    if basis.diagonal:
        UE = Psi * D[:, None, None, :]
    else:
        UE = (Psi * D[:, pf][:, None, None, :]) @ Sq
    UtU = np.zeros((n, n))
    jj = np.arange(n_c)
    ee = np.zeros((m, n_c, m, n_c))
    A = UE.transpose(1, 0, 2, 3).reshape(n_c, g * L, m)  # per j: rows (g, l)
    ee[:, jj, :, jj] = A.transpose(0, 2, 1) @ A
    UtU[:n_e, :n_e] = ee.reshape(n_e, n_e)
    P = np.zeros((g, m, n))
    P[:, :, :n_e] = (M4.transpose(0, 1, 3, 2) @ UE).transpose(0, 2, 3, 1).reshape(g, m, n_e)
    S = np.zeros((g, m, n))
    Pr = (Psi.transpose(0, 1, 3, 2) @ rd[..., None])[..., 0].transpose(0, 2, 1)  # (g, f, j)
    S[:, pf[:, None], qf[:, None] * n_c + jj[None, :]] = Pr
    Utr = np.zeros(n)
    Utr[:n_e] = (UE.transpose(0, 1, 3, 2) @ rd[..., None])[..., 0].sum(axis=0).T.ravel()
    if n_u:
        _root_parts(T, D, E, rd, M4, A, basis, UtU, P, S, Utr)
    if gs.Ws.shape[1]:
        Us, Ss = _extra_rows(gs.Ws, gs.dWs if n_u else None, sol.rs, E, D, basis, n_e, n)
        Uf = Us.reshape(-1, n)
        UtU += Uf.T @ Uf
        P += sol.Ms.transpose(0, 2, 1) @ Us
        S += Ss
        Utr += np.einsum("gkn,gk->n", Us, sol.rs)
    G = sol.G
    rhs = S - P
    grad = -Utr
    n_h = gs.Wh.shape[1]
    if n_h:
        Uh, Y = _extra_rows(gs.Wh, gs.dWh if n_u else None, sol.lam, E, D, basis, n_e, n)
        dx = sol.kkt(rhs - Y, -Uh)
        grad = grad + np.einsum("gkn,gk->n", Uh, sol.lam)
    else:
        dx = sol.kkt(rhs)
    # sum over the rows of P^T dx + dx^T P + dx^T G dx, as products over (row, p)
    Pf, dxf, Gdx = P.reshape(-1, n), dx.reshape(-1, n), (G @ dx).reshape(-1, n)
    PtD = Pf.T @ dxf
    JtJ = UtU + PtD + PtD.T + dxf.T @ Gdx
    return 0.5 * (JtJ + JtJ.T), grad
