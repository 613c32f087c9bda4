"""Variable projection for the minimum-state fit: D eliminated, E (and the roots) optimized.

For fixed roots every term reduces to ``|| b_ij - Psi_ij v_ij ||`` with
``v_ij = D_i * E_j`` elementwise (:mod:`msopt.fit._terms`: the coefficients A0-A2 and
the table constraints of Eq. 21-23 are already eliminated). For a given E each row of D
is a linear least-squares problem (the D step of Eq. 28-29), so the total error of
Eq. 30 is a function of E alone,

.. math::

    \\phi(E) = \\sum_i \\min_{D_i} \\sum_j
        \\| b_{ij} - \\Psi_{ij} \\mathrm{diag}(E_j) D_i \\|^2 ,

minimized here by Levenberg-Marquardt steps on the full Jacobian of Golub and Pereyra
(1973; Kaufman's 1975 approximation of it plus the part in the span of the basis, see
:func:`_normal_equations`). Alternating least squares crawls along the narrow valley the
nearly collinear lag functions make, and a capped number of cycles can stop well above
the fixed-root optimum; the projected problem does not: it reaches that optimum in far
fewer steps, and Ipopt started there confirms it within a few iterations.

With free roots (:func:`refine_lags_and_roots`) the roots join E as unknowns, in
``u = log(-r)`` where the bounds and the minimum gap are linear; each column of ``Psi``
depends on the roots of its lag function only (``TermSystem.dPsi``). The steps respect
the root constraints by an active set on those already met with equality and a
projection back onto the feasible roots. Roots may also be chained
(:class:`~msopt.fit.lags.LagBasis`: R bidiagonal between them, the same approximations
for distinct roots) and are then kept only in order, so that they may meet, down to a
Jordan block. :func:`msopt.fit.fit_nlp` runs
it after each ALS warm start (``NLPSettings(varpro_max_iter=1000)`` by default) and
hands the result to Ipopt, which starts there as from an optimum when the projection
stopped before its cap.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.linalg import cho_factor, cho_solve

from ._rowcon import RowConstraints, RowSystem, rows_normal_equations, solve_rows
from ._terms import TermReducer, TermSystem, build_term_system
from .lags import LagBasis

__all__ = ["refine_lags", "refine_lags_and_roots", "refine_shared_roots",
           "projected_coefficients", "Projection", "SharedProjection", "root_sensitivity"]


class _State(NamedTuple):
    """A point of the projected problem: the lag functions, the reduced basis Psi and
    its root derivative T (None for fixed roots), the data b, every row's system
    (:class:`~msopt.fit._rowcon.RowSystem`, in groups) and its solution per group, the
    least-squares D and the squared error f."""

    basis: LagBasis
    Psi: np.ndarray
    T: np.ndarray | None
    b: np.ndarray
    rows: RowSystem
    solved: list
    D: np.ndarray
    f: float
    PtP: np.ndarray | None = None

    def rescaled(self, norm: np.ndarray) -> _State:
        """The same point after E's rows are divided by ``norm`` (one factor per chain)
        and D's columns multiplied by it."""
        return self._replace(D=self.D * norm, solved=[s.rescaled(norm) for s in self.solved])


class _FreeDiag(NamedTuple):
    """The least squares of a group of rows without extra constraints, for a diagonal R:
    D rows ``x``, the QR factors ``Q``, ``Rr`` of each row's matrix ``Psi diag(E_j)``,
    the residuals ``rd`` and the squared error ``f``."""

    x: np.ndarray
    Q: np.ndarray
    Rr: np.ndarray
    rd: np.ndarray
    f: float

    def rescaled(self, norm: np.ndarray) -> _FreeDiag:
        return self._replace(x=self.x * norm, Rr=self.Rr / norm[None, None, :])


def _solve_D(b, Psi, E) -> _FreeDiag | None:
    """Row-wise least squares for D given E (a diagonal R, no extra constraints): D, the
    QR factors, residuals, f; None when a row's D is undetermined."""
    n_r, n_c, L, m = Psi.shape
    M = (Psi * E.T[None, :, None, :]).reshape(n_r, n_c * L, m)
    Q, Rr = np.linalg.qr(M)
    d = np.abs(np.diagonal(Rr, axis1=1, axis2=2))
    if not np.all(np.isfinite(d)) or d.min() <= 1e-13 * max(d.max(), 1e-300):
        return None
    bb = b.reshape(n_r, n_c * L)
    c = np.einsum("ilm,il->im", Q, bb)
    D = np.linalg.solve(Rr, c[..., None])[..., 0]
    r = bb - np.einsum("ilm,im->il", Q, c)
    return _FreeDiag(D, Q, Rr, r.reshape(n_r, n_c, L), float(np.sum(r**2)))


def _solve(basis, Psi, T, b, E, rows: RowSystem, PtP=None) -> _State | None:
    """D for given E, row by row (the constrained least squares on rows with extra
    constraints); None when a row's D is undetermined or its constraints cannot be
    met."""
    D = np.zeros((Psi.shape[0], basis.m))
    f = 0.0
    solved = []
    for gs in rows.groups:
        r = gs.fixed.rows
        if basis.diagonal and not gs.fixed.cons.shape[1]:
            sol = _solve_D(b[r], Psi[r], E)
        else:
            sol = solve_rows(Psi[r], b[r], E, gs, basis)
        if sol is None:
            return None
        solved.append(sol)
        D[r] = sol.x
        f += sol.f
    return _State(basis, Psi, T, b, rows, solved, D, f, PtP)


def _normal_equations(s: _State, E):
    """``J^T J`` and ``J^T r`` of the projected residual, J the exact Jacobian of Golub
    and Pereyra (summed over the groups of rows,
    :func:`~msopt.fit._rowcon.rows_normal_equations`). Unknowns: E (row-major,
    ``q * n_cols + j``), then, when ``s.T`` is given, one per root."""
    JtJ = g = 0.0
    for gs, sol in zip(s.rows.groups, s.solved, strict=True):
        r = gs.fixed.rows
        T = None if s.T is None else s.T[r]
        if isinstance(sol, _FreeDiag):
            J1, g1 = _diagonal_normal_equations(sol, s.Psi[r], T, E,
                                                None if s.PtP is None else s.PtP[r])
        else:
            J1, g1 = rows_normal_equations(s.Psi[r], T, E, sol, gs, s.basis)
        JtJ, g = JtJ + J1, g + g1
    return JtJ, g


def _diagonal_normal_equations(s: _FreeDiag, Psi, T, E, PtP=None):
    """``J^T J`` and ``J^T r`` of the projected residual, J the full Jacobian of Golub and
    Pereyra.

    The rows of a group without extra constraints and a diagonal R (one lag function per
    root): the same numbers as :func:`~msopt.fit._rowcon.rows_normal_equations`, from
    the rows' QR factors and in fewer operations. Unknowns: E (row-major, ``(p, j)``),
    then, when ``T`` (the derivative of Psi with respect to each root's own u, shape of
    Psi) is given, one per root. With
    ``U`` the Jacobian of the residual before projection and ``M = Q R`` a row's matrix,
    ``J = -(I - Q Q^T) U - Q R^-T (dM^T r)`` row by row. The two parts are orthogonal,
    so ``J^T J = U^T U - (Q^T U)^T (Q^T U) + S^T (R^T R)^-1 S`` with ``S`` the
    ``dM^T r`` (one non-zero per unknown), and ``J^T r = -U^T r`` (r is orthogonal to
    Q). Kaufman's approximation drops the last term; with many roots and a minimum gap
    that leaves the steps' gain ratios well below 1, and the iteration needs many more
    steps and can stop at a higher eps_t than with the full Jacobian.
    """
    D, Q, r = s.x, s.Q, s.rd
    n_r, n_c, L, m = Psi.shape
    PsiT = Psi.swapaxes(2, 3)  # (n_r, n_c, m, L)
    Q4 = Q.reshape(n_r, n_c, L, m)
    G = PsiT @ Q4  # G[i, j, p, q] = Psi_ij[:, p] . Q_ij[:, q]
    K = (D[:, None, :, None] * G).transpose(0, 3, 2, 1).reshape(n_r * m, m * n_c)
    n_e = m * n_c
    n_u = 0 if T is None else m
    UtU = np.zeros((n_e + n_u, n_e + n_u))
    jj = np.arange(n_c)
    EE = UtU[:n_e, :n_e].reshape(m, n_c, m, n_c)
    PtP = PtP if PtP is not None else PsiT @ Psi
    DD = D[:, :, None] * D[:, None, :]  # (n_r, m, m)
    EE[:, jj, :, jj] = np.einsum("ipq,ijpq->jpq", DD, PtP)
    rT = (PsiT @ r[..., None])[..., 0]  # (n_r, n_c, m)
    g = -np.einsum("ip,ijp->pj", D, rT).ravel()
    Rinv = np.linalg.inv(s.Rr)
    Gi = Rinv @ Rinv.swapaxes(1, 2)  # (M^T M)^-1 per row
    Y = Gi[:, :, :, None] * rT.transpose(0, 2, 1)[:, None, :, :]  # (n_r, p, q, l)
    rTp = np.ascontiguousarray(rT.transpose(2, 1, 0))  # (p, j, i): BLAS wants contiguous
    for p in range(m):  # S^T (M^T M)^-1 S, E-E part: rT_p^T Gi_pq rT_q
        EE[p] += (rTp[p] @ Y[:, p].reshape(n_r, m * n_c)).reshape(n_c, m, n_c)
    if T is not None:
        TT = T.swapaxes(2, 3)
        DE = D[:, None, :] * E.T[None, :, :]  # (n_r, n_c, m): D_ip E_pj
        Ku = np.einsum("ijpq,ijp->iqp", TT @ Q4, DE).reshape(n_r * m, m)
        K = np.hstack([K, Ku])
        UtU[:n_e, n_e:] = (np.einsum("ipq,ijpq->pjq", DD, PsiT @ T)
                           * E.T[None, :, :]).reshape(n_e, m)
        UtU[n_e:, :n_e] = UtU[:n_e, n_e:].T
        UtU[n_e:, n_e:] = np.einsum("ijpq,ijpq->pq", DE[..., :, None] * DE[..., None, :],
                                    TT @ T)
        Tr = (TT @ r[..., None])[..., 0]
        gu = -np.einsum("ijp,ijp->p", DE, Tr)
        g = np.concatenate([g, gu])
        su = np.einsum("pj,ijp->ip", E, Tr)  # S for the roots: one entry per row and root
        X = np.einsum("ijp,ipq->pjq", rT, su[:, None, :] * Gi).reshape(n_e, m)
        UtU[:n_e, n_e:] += X
        UtU[n_e:, :n_e] += X.T
        UtU[n_e:, n_e:] += np.einsum("ip,iq,ipq->pq", su, su, Gi)
    return UtU - K.T @ K, g




def _chain_norms(E, basis) -> np.ndarray:
    """Per root the RMS norm of E's rows over its chain (a gauge factor per chain)."""
    n = np.linalg.norm(E, axis=1) ** 2
    out = np.empty(basis.m)
    for c in np.unique(basis.chain):
        sel = basis.chain == c
        out[sel] = np.sqrt(n[sel].mean())
    return out


class _RootSet:
    """The feasible roots ``lo <= r_p <= hi``, ``r_{p+1} <= (1 + gap_p) r_p`` in the
    parameters ``u_p = log(-r_p)`` (increasing), where every constraint is linear,
    ``C u >= d``: ``u_0 >= log(-hi)``, ``-u_{m-1} >= -log(-lo)``,
    ``u_p - u_{p-1} >= log(1 + gap_{p-1})``; the gap is 0 between chained roots."""

    def __init__(self, m, lo, hi, gap, chained=None):
        self.m, self.lo, self.hi, self.gap = m, lo, hi, float(gap)
        self.a, self.b = np.log(-hi), np.log(-lo)
        C = np.zeros((m + 1, m))
        C[0, 0] = 1.0
        C[1, m - 1] = -1.0
        for p in range(1, m):
            C[p + 1, p], C[p + 1, p - 1] = 1.0, -1.0
        self.C = C
        self.chained = (np.zeros(max(m - 1, 0), dtype=bool) if chained is None
                        else np.asarray(chained, dtype=bool).copy())
        self.G = np.where(self.chained, 0.0, np.log1p(self.gap))
        self.d = np.r_[self.a, -self.b, self.G]

    def roots(self, u):
        return np.clip(-np.exp(u), self.lo, self.hi)

    def project(self, u):
        """Euclidean projection onto the feasible set: with ``y_p = u_p - sum_{l<p} G_l``
        the set is y nondecreasing within ``[a, b - sum G]``, whose projection is the
        isotonic fit clipped to that interval."""
        shift = np.r_[0.0, np.cumsum(self.G)]
        y = np.clip(_isotonic(u - shift), self.a, self.b - shift[-1])
        return y + shift

    def tight(self, u, tol=1e-9):
        return [int(c) for c in np.flatnonzero(self.C @ u - self.d <= tol)]


def _isotonic(y: np.ndarray) -> np.ndarray:
    """Least-squares nondecreasing fit to y (pool adjacent violators)."""
    vals, counts = [], []
    for v in y:
        vals.append(float(v))
        counts.append(1)
        while len(vals) > 1 and vals[-2] > vals[-1]:
            c = counts[-2] + counts[-1]
            vals[-2] = (vals[-2] * counts[-2] + vals[-1] * counts[-1]) / c
            counts[-2] = c
            vals.pop()
            counts.pop()
    return np.repeat(vals, counts)


def _qp_step(cf, g, C, tight, active):
    """Minimize the Levenberg-Marquardt model ``g^T x + x^T H x / 2`` (H factorized in
    ``cf``) subject to ``C x_u >= 0`` for the tight root constraints, by a primal active
    set from ``active``: equality on the active rows (multipliers by the Schur
    complement), rows the step would cross added, rows with negative multipliers
    released. Returns the step and the active set."""
    n_u = C.shape[1]
    n = g.size
    Hg = cho_solve(cf, g)
    active = [c for c in active if c in tight]
    for _ in range(2 * len(tight) + 2):
        if active:
            Ca = np.zeros((len(active), n))
            Ca[:, n - n_u:] = C[active]
            HC = cho_solve(cf, Ca.T)
            lam = np.linalg.lstsq(Ca @ HC, Ca @ Hg, rcond=None)[0]
            x = HC @ lam - Hg
        else:
            lam = np.zeros(0)
            x = -Hg
        cu = C @ x[n - n_u:]
        cross = [c for c in tight if c not in active and cu[c] < -1e-12 * (1 + abs(x).max())]
        if cross:
            active = active + cross
            continue
        if lam.size and lam.min() < 0:
            active = [c for i, c in enumerate(active) if i != int(np.argmin(lam))]
            continue
        break
    return x, active



def _levenberg_marquardt(problem, E, u, rs, max_iter, rtol):
    """Levenberg-Marquardt on the projected problem over E (and u, the root parameters,
    when ``rs`` is a :class:`_RootSet`); damping by the gain ratio (Nielsen 1999).
    ``problem.evaluate(u, E)`` gives the point (:class:`_State`)."""
    m = E.shape[0]
    cur = problem.evaluate(u, E)
    if cur is None:
        raise ValueError("variable projection: the starting E makes a row of D undetermined")
    normal = getattr(problem, "normal_equations", _normal_equations)
    steps, lam, nu, active = 0, 1e-3, 2.0, []
    for _ in range(int(max_iter)):
        f = cur.f
        JtJ, g = normal(cur, E)
        dg = np.maximum(np.diag(JtJ), 1e-14 * max(float(np.diag(JtJ).max()), 1e-300))
        tight = rs.tight(u) if rs is not None else []
        while True:
            try:  # J^T J + lam diag is symmetric positive definite
                cf = cho_factor(JtJ + lam * np.diag(dg))
            except (np.linalg.LinAlgError, ValueError):
                cf = None
            new = None
            if cf is not None:
                if rs is None:
                    x = -cho_solve(cf, g)
                else:
                    x, active = _qp_step(cf, g, rs.C, tight, active)
                E_new = E + x[: E.size].reshape(m, -1)
                u_new = u if rs is None else rs.project(u + x[E.size:])
                new = problem.evaluate(u_new, E_new)
            if new is not None and new.f < f:
                pred = -(2.0 * g @ x + x @ JtJ @ x)  # model reduction of ||r||^2
                rho = (f - new.f) / pred if pred > 0 else 0.0
                lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
                lam, nu = max(lam, 1e-12), 2.0
                break
            lam *= nu
            nu *= 2.0
            if lam > 1e12:
                return cur, E, u, steps
        gain = (f - new.f) / f
        u = u_new
        # E's rows (per chain) to unit RMS norm, D rescaled: the same products
        norm = _chain_norms(E_new, new.basis)
        E = E_new / norm[:, None]
        cur = new.rescaled(norm)
        steps += 1
        if gain < rtol:
            break
    return cur, E, u, steps


class _FreeRoots:
    """The projected problem with free roots: its evaluations and chains."""

    def __init__(self, data, table, W, rc, rs, chained):
        self.reducer = TermReducer(data, table, W)
        self.rc, self.rs = rc, rs
        self.chained = np.asarray(chained, dtype=bool).copy()

    def basis(self, u) -> LagBasis:
        return LagBasis(self.rs.roots(u), self.chained)

    def evaluate(self, u, E):
        basis = self.basis(u)
        ts = self.reducer.system(basis, derivative=True)
        rows = RowSystem.unconstrained(ts) if self.rc is None else self.rc.system(ts)
        return _solve(basis, ts.Psi, ts.dPsi, ts.b, E, rows)


class _FixedRoots:
    """The projected problem at fixed roots (a term system): E only."""

    def __init__(self, ts, rc):
        self.ts = ts
        self.rows = RowSystem.unconstrained(ts) if rc is None else rc.system(ts)
        self.PtP = ts.Psi.swapaxes(2, 3) @ ts.Psi  # the same at every step

    def evaluate(self, u, E):
        ts = self.ts
        return _solve(ts.basis, ts.Psi, None, ts.b, E, self.rows, self.PtP)


class _SharedState(NamedTuple):
    """A point of the projected problem of several tables with shared roots: the lag
    functions, each table's point (:class:`_State`) and the summed squared error."""

    basis: LagBasis
    members: list
    f: float

    def rescaled(self, norm: np.ndarray) -> _SharedState:
        return self._replace(members=[s.rescaled(norm) for s in self.members])


class _SharedRoots:
    """The projected problem of several tables with one set of free roots and E per
    table: the sum of their projected errors (D eliminated per table), over
    ``E = [E_1, E_2, ...]`` side by side and the roots' ``u``."""

    def __init__(self, members, rs):
        self.reducers = [TermReducer(d, t, W) for d, t, W in members]
        self.cols = np.cumsum([0] + [d.n_cols for d, _, _ in members])
        self.rs = rs

    def evaluate(self, u, E):
        basis = LagBasis(self.rs.roots(u))
        out = []
        for red, a, b in zip(self.reducers, self.cols[:-1], self.cols[1:], strict=True):
            ts = red.system(basis, derivative=True)
            s = _solve(basis, ts.Psi, ts.dPsi, ts.b, E[:, a:b], RowSystem.unconstrained(ts))
            if s is None:
                return None
            out.append(s)
        return _SharedState(basis, out, float(sum(s.f for s in out)))

    def normal_equations(self, cur: _SharedState, E):
        """``J^T J`` and ``J^T r`` summed over the tables: each table's blocks over its
        own E and the shared roots (:func:`_normal_equations`)."""
        m, n_tot = E.shape
        n = m * n_tot + m
        JtJ, g = np.zeros((n, n)), np.zeros(n)
        for s, a, b in zip(cur.members, self.cols[:-1], self.cols[1:], strict=True):
            J1, g1 = _normal_equations(s, E[:, a:b])
            idx = np.r_[(np.arange(m)[:, None] * n_tot + np.arange(a, b)[None, :]).ravel(),
                        m * n_tot + np.arange(m)]
            JtJ[np.ix_(idx, idx)] += J1
            g[idx] += g1
        return JtJ, g


class SharedProjection(NamedTuple):
    """Result of :func:`refine_shared_roots`.

    Parameters
    ----------
    D : list of ndarray
        Per table its least-squares D (n_rows, m) of the final E and roots.
    E : list of ndarray
        Per table its E (m, n_cols); the rows of all tables together of unit RMS norm
        (the gauge is free; rebalance per table for reporting).
    R : ndarray, shape (m,)
        The shared roots, nearest zero first.
    eps : ndarray, shape (n_tables,)
        Each table's total error eps_t (Eq. 30); their root sum of squares never above
        that of the start.
    steps : int
        Accepted steps.
    """

    D: list
    E: list
    R: np.ndarray
    eps: np.ndarray
    steps: int


def refine_shared_roots(members, R, E, *, bounds, gap, max_iter=200,
                        rtol=1e-10) -> SharedProjection:
    """Lower the summed squared error (Eq. 30) of several tables over one set of free
    roots and each table's E, every table's D eliminated.

    The projected problem of :func:`refine_lags_and_roots` for each table, with the
    roots shared: ``phi(E_1, ..., E_n, r) = sum_t phi_t(E_t, r)``. Its Jacobian's normal
    equations are the tables' blocks over their own E, coupled through the roots only.

    Parameters
    ----------
    members : sequence of (data, table, W)
        Per table the table (with ``k``, ``Q`` and ``n_cols``; every table the same
        ``k``), its resolved constraints and its weights.
    R : array_like, shape (m,)
        Starting roots inside ``bounds`` and ``gap``.
    E : sequence of ndarray
        Per table its starting E (m, n_cols), rows in the order of R.
    bounds : (float, float)
        ``(lo, hi)`` of the roots, ``lo < hi < 0``.
    gap : float
        Minimum relative separation ``r_{p+1} <= (1 + gap) r_p``.
    max_iter : int, optional
        Cap on Levenberg-Marquardt steps. Default 200.
    rtol : float, optional
        Stop when a step lowers the squared error by less than ``rtol`` (relative).
        Default 1e-10.

    Returns
    -------
    SharedProjection
        With the roots sorted nearest zero first.

    Raises
    ------
    ValueError
        Bad bounds, gap or shapes, starting roots outside the bounds, or a starting E
        that leaves a row of D undetermined.
    """
    members = list(members)
    R = np.asarray(R, dtype=float).ravel()
    m = R.size
    lo, hi = (float(x) for x in bounds)
    if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi < 0):
        raise ValueError(f"refine_shared_roots: bounds must satisfy lo < hi < 0, got "
                         f"({lo:g}, {hi:g})")
    if not (np.isfinite(gap) and gap >= 0):
        raise ValueError(f"refine_shared_roots: gap must be >= 0, got {gap!r}")
    E = [np.array(e, dtype=float) for e in E]
    for t, ((d, _, _), e) in enumerate(zip(members, E, strict=True)):
        if e.shape != (m, d.n_cols):
            raise ValueError(f"refine_shared_roots: E[{t}] has shape {e.shape}, expected "
                             f"({m}, {d.n_cols}) for {m} roots")
    order = np.argsort(-R, kind="stable")
    R = R[order]
    slack = 1e-9 * np.abs(R)
    if ((R < lo - slack).any() or (R > hi + slack).any()
            or (R[1:] > (1 + gap) * R[:-1] + slack[1:]).any()):
        raise ValueError(f"refine_shared_roots: roots {R.tolist()} are not inside the "
                         f"bounds [{lo:g}, {hi:g}] with relative gap {gap:g}")
    rs = _RootSet(m, lo, hi, float(gap))
    problem = _SharedRoots(members, rs)
    E_all = np.hstack([e[order] for e in E])
    cur, E_all, u, steps = _levenberg_marquardt(problem, E_all, rs.project(np.log(-R)), rs,
                                                max_iter, rtol)
    cols = problem.cols
    return SharedProjection(D=[s.D for s in cur.members],
                            E=[E_all[:, a:b] for a, b in zip(cols[:-1], cols[1:], strict=True)],
                            R=rs.roots(u), eps=np.sqrt([s.f for s in cur.members]),
                            steps=steps)


class Projection(NamedTuple):
    """Result of :func:`refine_lags` and :func:`refine_lags_and_roots`.

    Parameters
    ----------
    D : ndarray, shape (n_rows, m)
        The least-squares D of the final E and roots (Eq. 28-29, row by row).
    E : ndarray, shape (m, n_cols)
        Rows of unit RMS norm per chain (the gauge is free; rebalance for reporting).
    R : ndarray, shape (m,)
        The roots, nearest zero first.
    eps : float
        The total error eps_t of (D, E, R): never above that of the start.
    steps : int
        Accepted steps.
    chained : ndarray of bool, shape (m - 1,)
        Chained neighbours (:class:`~msopt.fit.lags.LagBasis`).
    """

    D: np.ndarray
    E: np.ndarray
    R: np.ndarray
    eps: float
    steps: int
    chained: np.ndarray


def refine_lags(system: TermSystem, E: np.ndarray, *, max_iter: int = 200,
                rtol: float = 1e-10, constraints: RowConstraints | None = None) -> Projection:
    """Lower the total error of Eq. 30 over E with D eliminated (fixed roots).

    Parameters
    ----------
    system : TermSystem
        The reduced per-term system of the roots (table constraints eliminated).
    E : ndarray, shape (m, n_cols)
        Starting E (for instance from alternating least squares).
    max_iter : int, optional
        Cap on Levenberg-Marquardt steps. Default 200.
    rtol : float, optional
        Stop when a step lowers the squared error by less than ``rtol`` (relative).
        Default 1e-10.
    constraints : RowConstraints, optional
        Linear extra constraints (:mod:`msopt.fit._rowcon`), met exactly at every step:
        eliminated row by row with D. Default none.

    Returns
    -------
    Projection
        D, E, the roots of the system, eps_t, the steps and the chains (those of the
        system's basis).
    """
    problem = _FixedRoots(system, constraints)
    cur, E, _, steps = _levenberg_marquardt(problem, np.array(E, dtype=float), None, None,
                                            max_iter, rtol)
    return Projection(cur.D, E, system.basis.roots, float(np.sqrt(cur.f)), steps,
                      system.basis.chained.copy())


def refine_lags_and_roots(data, table, W, R, E, *, bounds, gap, max_iter=200, rtol=1e-10,
                          constraints: RowConstraints | None = None,
                          chained=None) -> Projection:
    """Lower the total error of Eq. 30 over E and the roots, D eliminated.

    The projected problem of :func:`refine_lags` with the roots as further unknowns,
    in ``u = log(-r)`` (relative steps; the bounds and the minimum gap of
    :class:`msopt.fit.NLPSettings` are linear there, and ``d Psi / d u``,
    :class:`~msopt.fit._terms.TermSystem`). Each Levenberg-Marquardt step keeps the
    root constraints already met with equality that it would cross (an active set) and
    is projected back onto the feasible roots; steps that do not lower the error are
    refused. Chained roots (:class:`~msopt.fit.lags.LagBasis`, R bidiagonal between
    them) are kept only in order: they may meet.

    Parameters
    ----------
    data : AeroData
        The table.
    table : ConstraintTable
        Its resolved constraints.
    W : ndarray, shape (n_k, n_rows, n_cols)
        The weights.
    R : ndarray, shape (m,)
        Starting roots inside ``bounds`` and ``gap`` (chained ones only in order).
    E : ndarray, shape (m, n_cols)
        Starting E (rows in the order of R, in the representation of ``chained``).
    bounds : (float, float)
        ``(lo, hi)`` of the roots, ``lo < hi < 0``.
    gap : float
        Minimum relative separation ``r_{p+1} <= (1 + gap) r_p`` of roots not chained.
    max_iter : int, optional
        Cap on Levenberg-Marquardt steps. Default 200.
    rtol : float, optional
        Stop when a step lowers the squared error by less than ``rtol`` (relative).
        Default 1e-10.
    constraints : RowConstraints, optional
        Linear extra constraints, met exactly at every step (as for
        :func:`refine_lags`). Default none.
    chained : array_like of bool, shape (m - 1,), optional
        Chained neighbours (default none: R diagonal).

    Returns
    -------
    Projection
        With the roots sorted nearest zero first.
    """
    R = np.asarray(R, dtype=float).ravel()
    E = np.array(E, dtype=float)
    lo, hi = (float(x) for x in bounds)
    m = R.size
    ch = np.zeros(max(m - 1, 0), dtype=bool) if chained is None else \
        np.asarray(chained, dtype=bool).copy()
    if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi < 0):
        raise ValueError(f"refine_lags_and_roots: bounds must satisfy lo < hi < 0, got "
                         f"({lo:g}, {hi:g})")
    if not (np.isfinite(gap) and gap >= 0):
        raise ValueError(f"refine_lags_and_roots: gap must be >= 0, got {gap!r}")
    if E.shape != (m, data.n_cols):
        raise ValueError(f"refine_lags_and_roots: E has shape {E.shape}, expected "
                         f"({m}, {data.n_cols}) for {m} roots")
    if ch.size != max(m - 1, 0):
        raise ValueError(f"refine_lags_and_roots: chained has {ch.size} entries, expected "
                         f"{m - 1}")
    if not ch.any():
        order = np.argsort(-R, kind="stable")
        R, E = R[order], E[order]
    slack = 1e-9 * np.abs(R)
    gaps = np.where(ch, 0.0, gap)
    if (not np.all(np.isfinite(R)) or (R < lo - slack).any() or (R > hi + slack).any()
            or (R[1:] > (1 + gaps) * R[:-1] + slack[1:]).any()):
        raise ValueError(f"refine_lags_and_roots: roots {R.tolist()} are not inside the "
                         f"bounds [{lo:g}, {hi:g}] with relative gap {gap:g}")
    rs = _RootSet(m, lo, hi, float(gap), ch)
    problem = _FreeRoots(data, table, W, constraints, rs, ch)
    cur, E, u, steps = _levenberg_marquardt(problem, E, rs.project(np.log(-R)), rs,
                                            max_iter, rtol)
    return Projection(cur.D, E, rs.roots(u), float(np.sqrt(cur.f)), steps,
                      problem.chained.copy())


def projected_coefficients(data, table, W, R, D, E, constraints: RowConstraints | None = None):
    """The coefficients ``(A0, A1, A2)`` (each (n_rows, n_cols)) that go with D, E and R:
    the term-by-term least squares under the table constraints (Eq. 21-23), and on the
    rows with extra constraints the moves of the free coefficients that meet them
    (:meth:`~msopt.fit._rowcon.RowSystem.deltas`); the total error eps_t of the point.

    Parameters
    ----------
    data : AeroData
        The table.
    table : ConstraintTable
        Its resolved constraints.
    W : ndarray, shape (n_k, n_rows, n_cols)
        The weights.
    R : ndarray, shape (m,), or LagBasis
        The roots (R diagonal) or the lag functions.
    D : ndarray, shape (n_rows, m)
        The lag matrix D (columns in the order of the roots).
    E : ndarray, shape (m, n_cols)
        The lag matrix E (rows in the order of the roots).
    constraints : RowConstraints, optional
        Linear extra constraints that D, E and R meet (as returned by the projection).
        Default none.

    Returns
    -------
    A0, A1, A2 : ndarray, shape (n_rows, n_cols)
        The coefficients.
    eps : float
        The total error eps_t (Eq. 30) of the point.
    """
    ts = build_term_system(data, table, W, R)
    v = ts.basis.lag_coefficients(D, E)
    a = ts.coefficients(v)
    f = float(np.sum(ts.residual(v) ** 2))
    if constraints is not None and constraints.n:
        rows = constraints.system(ts)
        for i, delta in rows.deltas(ts.basis, D, E).items():
            a[i] += np.einsum("jab,jb->ja", ts.N[i], delta)
            f += float(np.einsum("ja,jab,jb->", delta, ts.Gz[i], delta))
    return a[..., 0], a[..., 1], a[..., 2], float(np.sqrt(f))


def root_sensitivity(data, table, W, R, E, chained=None) -> np.ndarray:
    """``d eps_t / d log(-r_p)`` of the projected error at roots R and lag matrix E
    (D re-solved, which changes nothing at a fit's own D): zero for a free root at an
    optimum, the multiplier of its constraint for a root on a bound or gap.

    Parameters
    ----------
    data : AeroData
        The table.
    table : ConstraintTable
        Its resolved constraints.
    W : ndarray, shape (n_k, n_rows, n_cols)
        The weights.
    R : ndarray, shape (m,)
        The roots (R diagonal unless ``chained``).
    E : ndarray, shape (m, n_cols)
        The lag matrix E (rows in the order of R).
    chained : array_like of bool, shape (m - 1,), optional
        Chained neighbours (``FitResult.chained``; default none: R diagonal). A
        chained root's sensitivity moves it with E held in the chained form.

    Returns
    -------
    ndarray, shape (m,)
        In the units of eps_t per unit relative change of each root.
    """
    R = np.asarray(R, dtype=float)
    E = np.asarray(E, dtype=float)
    basis = LagBasis(R, chained)
    ts = build_term_system(data, table, W, basis, derivative=True)
    st = _solve(basis, ts.Psi, ts.dPsi, ts.b, E, RowSystem.unconstrained(ts))
    if st is None:
        return np.full(R.size, np.nan)
    _, g = _normal_equations(st, E)
    return g[E.size:] / max(np.sqrt(st.f), 1e-300)  # d sqrt(f) / du = (J^T r) / sqrt(f)
