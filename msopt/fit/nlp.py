"""Joint minimum-state fit over D, E, A0, A1, A2 and (optionally) the roots R, posed as
one CasADi NLP and solved by Ipopt.

The NLP is

.. math::

    \\min_{D, E, R, A_0, A_1, A_2} \\ \\epsilon_t^2 =
        \\sum_{i,j,\\ell} W_{ij\\ell}^2 \\left|\\tilde Q_{ij}(ik_\\ell) - Q_{ij}(ik_\\ell)\\right|^2
    \\quad \\text{(Eq. 30)}

subject to, as equality constraints ``g(x) = 0`` (not eliminated):

* the data-match constraints of every term (Eq. 21-23: real part at k = 0 and
  ``k_f``, imaginary part at ``k_g``) and ``A2_ij = 0`` where asked;
* the gauge ``||D_{:,p}||^2 = ||E_{p,:}||^2`` per root: the lag term
  ``D (s I - R)^-1 E s`` of Eq. 4 is unchanged by ``D S, S^-1 E`` for any invertible
  diagonal S (it commutes with the diagonal R), so one scale per root is fixed (the
  sign stays free, a discrete ambiguity that does not hinder Newton steps); with
  chained roots (R upper bidiagonal, :class:`~msopt.fit.lags.LagBasis`) the S that
  commute with R are the polynomials in each chain's block, and the balanced gauge of
  each chain is fixed (:func:`~msopt.fit.lags.gauge_conditions`, one row per root);
* with free roots: bounds ``lo <= r_p <= hi < 0`` and the ordering with a minimum
  relative gap, ``r_{p+1} <= (1 + gap) r_p``, so that roots stay negative, distinct
  and sorted (nearest zero first); between chained roots ``r_{p+1} <= r_p`` (they may
  meet, down to a Jordan block);
* any user constraints (:mod:`msopt.fit.custom`).

The objective and constraints are exact CasADi expressions; Ipopt runs with exact
Hessians and MUMPS. The default initial point is the alternating-least-squares
solution (Eq. 24-29) with the same roots, constraints and weights; the result is
never worse than a feasible warm start.

Free roots that want to meet: the variable projection runs with a diagonal R at the
minimum gap (a safeguard of the diagonal form); where its optimum leaves neighbours on
the gap (and not every root in one gap chain), each run of them is cut into chains of
at most four roots, each merged into one Jordan block at its geometric mean, E is
fitted there at fixed roots, and the projection continues with the chained roots free
to part again or stay together (:func:`_free_projection`).
Ipopt then runs in that chained basis (CasADi's exact Hessian: the structured one
covers a diagonal R only); where it cannot confirm the chained point, the diagonal
point is certified instead. With linear extra constraints the projection keeps a
diagonal R.
"""

from __future__ import annotations

import logging
import time
import warnings
from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np

from .._interrupt import ipopt_interruptible
from .._options import boolean, integer, real_number
from ..aero import AeroData
from ..approximation import FitResult, SolverStats, StartRecord, finish_result
from ..constraints import ConstraintTable
from . import _memo
from ._common import default_roots, pick_roots, prepare, single_threaded
from ._rowcon import RowConstraints
from ._terms import build_term_system, coefficient_basis, lag_basis, lag_basis_derivative
from .als import _rebalance, fit_als
from .custom import (
    Custom,
    PreserveFlutter,
    RootBounds,
    SymbolicApproximation,
    linear_rows_of,
)
from .lags import LagBasis, balance
from .linear import LinearRows
from .settings import NLPSettings
from .varpro import projected_coefficients, refine_lags, refine_lags_and_roots

__all__ = ["NLPSettings", "fit_nlp", "default_root_bounds", "initial_free_roots",
           "root_activity"]

log = logging.getLogger(__name__)


def default_root_bounds(data: AeroData, table: ConstraintTable | None = None):
    """Default bounds of free roots: ``[-2 k_max, -0.01 k_min]`` with ``k_min`` the
    smallest tabulated non-zero k (not counting a near-zero point used as k = 0).

    The paper spaces its roots between -0.1 and -5.0 for k up to 2.5, about
    ``2 k_max``; roots much beyond the tabulated range act as polynomial terms the
    data cannot tell apart, and a free-root optimum drifts there (HA145B does).

    Parameters
    ----------
    data : AeroData
        The table; its reduced frequencies ``k`` set the bounds.
    table : ConstraintTable, optional
        The resolved constraints; the tabulated point at its ``k0_index`` (a near-zero
        k accepted as k = 0) is left out of ``k_min``. Default: no point is left out
        but an exact k = 0.

    Returns
    -------
    lo, hi : float
        ``lo = -2 k_max`` and ``hi = -0.01 k_min``, the bounds ``lo <= r_p <= hi < 0``
        of :func:`fit_nlp`'s ``root_bounds``.
    """
    k = np.asarray(data.k)
    skip = table.k0_index if table is not None else -1
    nz = [kk for i, kk in enumerate(k) if kk > 0 and i != skip]
    kmin = min(nz) if nz else float(k[-1])
    return -2.0 * float(k[-1]), -0.01 * float(kmin)


# Ipopt started at an optimum: no push of the start into the interior of its bounds and
# inequality constraints, and a barrier parameter that starts near its final value
_WARM_OPTIONS = {"bound_push": 1e-9, "bound_frac": 1e-9, "slack_bound_push": 1e-9,
                 "slack_bound_frac": 1e-9, "mu_init": 1e-9}
# Ipopt's iterations from a projected optimum: it confirms one in a few dozen at most;
# where it cannot (nearly dependent constraints, e.g. a flutter point beside a match point
# at almost the same k, whose line search then cuts every step) the projected point is
# kept and the fit says why
WARM_MAX_ITER = 60


def _lin(mask: np.ndarray) -> list[int]:
    """Column-major linear indices (CasADi layout) of a boolean matrix."""
    return [int(x) for x in np.flatnonzero(mask.T.ravel())]


class _Builder:
    """One symbolic NLP for a table, its constraints, weights and extras."""

    def __init__(self, data, table, W, m, fixed_roots, extras, settings, bounds,
                 chained=None):
        import casadi as ca

        self.ca = ca
        self.data, self.table, self.W, self.m = data, table, W, m
        self.n_r, self.n_c = data.n_rows, data.n_cols
        self.free = fixed_roots is None
        self.settings = settings
        # chained neighbouring roots (LagBasis): R upper bidiagonal between them
        self.chained = (np.zeros(max(m - 1, 0), dtype=bool) if chained is None
                        else np.asarray(chained, dtype=bool).copy())
        self._variables(fixed_roots)
        parts = self._objective()
        self._fixed_variables()
        blocks, scales = self._table_constraints(parts)
        # the NLP has no parameters (an empty p keeps the hess_lag signature)
        self.p = self.sym.sym("p", 0, 1)
        self._gauge_and_order(blocks, scales)
        self._extra_rows(extras, parts, blocks, scales)
        # the structured Hessian knows every built-in constraint of a diagonal R; a Custom
        # one, or chained roots, need AD
        self.custom = any(isinstance(c, Custom) for c in extras)
        self.structured = not self.custom and not self.chained.any()
        self._args = (data, table, W, m, fixed_roots, extras, settings, bounds)
        self._chained_nlps = {}
        self._constraint_vector(blocks, scales)
        self._variable_bounds(bounds)
        self.g_fun = ca.Function("g", [self.x, self.p], [self.g])
        self.obj_fun = ca.Function("f", [self.x], [self.obj_raw])
        self.block_sizes = [int(b[0].shape[0]) for b in blocks]
        self._solver = None
        self._scale = None

    def with_chains(self, chained) -> _Builder:
        """The same NLP with these neighbouring roots chained (built once per set of
        chains and kept)."""
        key = tuple(bool(c) for c in np.asarray(chained, dtype=bool))
        if not any(key):
            return self
        if key not in self._chained_nlps:
            self._chained_nlps[key] = _Builder(*self._args, chained=np.array(key))
        return self._chained_nlps[key]

    def _variables(self, fixed_roots) -> None:
        """The unknowns ``x`` (D, E, with free roots R, then A0, A1, A2, each matrix
        column-major at its slice) and the symbolic approximation ``ap`` over them."""
        ca = self.ca
        n_r, n_c, m = self.n_r, self.n_c, self.m
        sizes = [("D", n_r * m), ("E", m * n_c), ("R", m if self.free else 0),
                 ("A0", n_r * n_c), ("A1", n_r * n_c), ("A2", n_r * n_c)]
        self.slices = {}
        start = 0
        for name, n in sizes:
            self.slices[name] = slice(start, start + n)
            start += n
        self.n_x = start
        self.expand = bool(self.settings.expand)
        # small problems: scalar SX graphs (fast evaluation); large ones: matrix MX
        self.sym = ca.SX if self.expand else ca.MX
        x = self.sym.sym("x", self.n_x)
        self.x = x
        D = ca.reshape(x[self.slices["D"]], n_r, m)
        E = ca.reshape(x[self.slices["E"]], m, n_c)
        if self.free:
            R = x[self.slices["R"]]
        else:
            R = ca.DM(np.asarray(fixed_roots, dtype=float))
        A0 = ca.reshape(x[self.slices["A0"]], n_r, n_c)
        A1 = ca.reshape(x[self.slices["A1"]], n_r, n_c)
        A2 = ca.reshape(x[self.slices["A2"]], n_r, n_c)
        self.ap = SymbolicApproximation(A0=A0, A1=A1, A2=A2, D=D, E=E, R=R, data=self.data,
                                        chained=self.chained)

    def _objective(self) -> dict:
        """The objective, Eq. 30 squared, from the weighted residual vector (``residual``,
        ``obj_raw``); returns the real and imaginary parts of Q~ at each tabulated k."""
        ca, data = self.ca, self.data
        res = []
        parts = {}
        for ell in range(data.n_k):
            re, im = self.ap.Q(data.k[ell])
            parts[ell] = (re, im)
            Wl = ca.DM(self.W[ell])
            res.append(ca.vec(Wl * (re - ca.DM(data.Q[ell].real))))
            res.append(ca.vec(Wl * (im - ca.DM(data.Q[ell].imag))))
        self.residual = ca.vertcat(*res)
        self.obj_raw = ca.sumsqr(self.residual)
        return parts

    def _fixed_variables(self) -> None:
        """``fixed``: slice name -> (column-major indices, values) of the variables that
        the table constraints fix.

        Constraints that fix a variable (A0 = Re Q(0) at an exact k = 0, A0 = Q(0) on
        rigid-body columns, A2 = 0) are equalities on that variable: Ipopt takes them as
        fixed variables (lb = ub), which keeps them out of its linear systems."""
        data, t = self.data, self.table
        self.fixed = {}
        fix_a0 = np.zeros((self.n_r, self.n_c), dtype=bool)
        a0_val = np.zeros((self.n_r, self.n_c))
        if t.k0_index >= 0 and data.k[t.k0_index] == 0.0:
            sel = t.k0 & ~t.a0_set
            fix_a0 |= sel
            a0_val[sel] = data.Q[t.k0_index].real[sel]
        fix_a0 |= t.a0_set
        a0_val[t.a0_set] = t.a0_target[t.a0_set]
        if fix_a0.any():
            self.fixed["A0"] = (_lin(fix_a0), a0_val.T.ravel()[_lin(fix_a0)])
        if t.a2_zero.any():
            self.fixed["A2"] = (_lin(t.a2_zero), np.zeros(int(t.a2_zero.sum())))

    def _table_constraints(self, parts) -> tuple[list, list]:
        """The blocks of the table's data-match constraints (Eq. 21-23) and the slope at
        k = 0 on rigid-body columns, with their row scales.

        A block is ``(expr, lb, ub, name, is_equality, kind)``; each table constraint is
        passed to Ipopt divided by its term's scale ``max(1, max_l |Q_ij|)`` (rows of
        ``g_scale``), so that relative accuracy means the same on small and large
        terms. The lag-basis rows of the constraints are kept for the structured
        Hessian in ``con_terms``: (block, row in block, i, j, basis row, weight), basis
        rows beyond the table's at ``basis_k``."""
        ca, data, t = self.ca, self.data, self.table
        n_k = data.n_k
        blocks = []
        scales = []
        s_term = np.maximum(1.0, np.abs(data.Q).max(axis=0)).T.ravel()  # column-major
        self.con_terms = []
        self.basis_k = []
        for ell in range(n_k):
            re_mask = np.zeros((self.n_r, self.n_c), dtype=bool)
            if t.k0_index == ell and data.k[ell] != 0.0:
                re_mask |= t.k0 & ~t.a0_set
            re_mask |= t.kf_index == ell
            im_mask = t.kg_index == ell
            re, im = parts[ell]
            if re_mask.any():
                idx = _lin(re_mask)
                self._terms_rows(len(blocks), idx, ell)
                blocks.append((re[idx] - ca.DM(data.Q[ell].real.T.ravel()[idx]), 0.0, 0.0,
                               f"Re match k={data.k[ell]:g}", True, "table"))
                scales.append(s_term[idx])
            if im_mask.any():
                idx = _lin(im_mask)
                self._terms_rows(len(blocks), idx, n_k + ell)
                blocks.append((im[idx] - ca.DM(data.Q[ell].imag.T.ravel()[idx]), 0.0, 0.0,
                               f"Im match k={data.k[ell]:g}", True, "table"))
                scales.append(s_term[idx])
        if t.slope_set.any():  # rigid-body columns: slope at k = 0
            idx = _lin(t.slope_set)
            self._terms_rows(len(blocks), idx, 2 * n_k)
            blocks.append((self.ap.slope_at_zero()[idx] - ca.DM(t.slope_target.T.ravel()[idx]),
                           0.0, 0.0, "slope at k=0 (rigid body)", True, "table"))
            scales.append(s_term[idx])
        return blocks, scales

    def _gauge_and_order(self, blocks, scales) -> None:
        """Append the gauge (balanced norms of each column of D and row of E; with chained
        roots the balanced gauge of each chain, :func:`~msopt.fit.lags.gauge_conditions`)
        and, with free roots, their ordering: the minimum relative gap between roots
        not chained, ``r_{l+1} <= r_l`` between chained ones (they may meet)."""
        ca, ap, m = self.ca, self.ap, self.m
        if self.chained.any():
            gauge = self._chain_gauge()
        else:
            gauge = ca.sum1(ap.D**2).T - ca.sum2(ap.E**2)
        blocks.append((gauge, 0.0, 0.0, "gauge", True, "gauge"))
        scales.append(np.ones(m))
        if self.free and m > 1:
            ratio = ca.DM(np.where(self.chained, 1.0, 1.0 + self.settings.gap()))
            order = ratio * ap.R[: m - 1] - ap.R[1:]
            blocks.append((order, 0.0, np.inf, "root order", False, "roots"))
            scales.append(np.ones(m - 1))

    def _chain_gauge(self):
        """``<G_k, E_c E_c^T - D_c^T D_c>`` per chain c and k (one row per root), with
        the commutant basis ``G_k`` of the chain's block of R as expressions of R."""
        from .lags import commutant_basis

        ca, ap, m = self.ca, self.ap, self.m
        n_r, n_c = self.n_r, self.n_c
        # one scalar function of D, E and R, called on the variables
        D, E, R = ca.SX.sym("D", n_r, m), ca.SX.sym("E", m, n_c), ca.SX.sym("R", m)
        chain = np.concatenate([[0], np.cumsum(~self.chained)])
        rows = []
        for c in np.unique(chain):
            idx = [int(i) for i in np.flatnonzero(chain == c)]
            r = [R[i] for i in idx]
            cc = [ca.sqrt(r[a] * r[a + 1]) for a in range(len(idx) - 1)]
            G = commutant_basis(r, cc)
            M = {(a, b): ca.dot(E[idx[a], :], E[idx[b], :]) - ca.dot(D[:, idx[a]], D[:, idx[b]])
                 for a in range(len(idx)) for b in range(a, len(idx))}
            for Gk in G:
                rows.append(sum((Gk[a][b] * M[a, b] for a, b in M
                                 if not (isinstance(Gk[a][b], float) and Gk[a][b] == 0.0)),
                                ca.SX(0.0)))
        f = ca.Function("chain_gauge", [D, E, R], [ca.vertcat(*rows)])
        return f(ap.D, ap.E, ap.R)

    def _extra_rows(self, extras, parts, blocks, scales) -> None:
        """Append the blocks of the extra constraints (rows scaled by ``max(1, max |Q|)``);
        ``linear`` keeps their :class:`~msopt.fit.linear.LinearRows`, in order, and
        ``n_extra`` counts their blocks."""
        n_before = len(blocks)
        q_max = max(1.0, float(np.abs(self.data.Q).max()))
        self._blocks = blocks  # the extras' structured rows are numbered from here
        self.linear = []  # the extras' LinearRows, in order
        for c in extras:
            new = self._extra(c, self.ap, parts)
            blocks.extend(new)
            scales.extend(np.full(b[0].shape[0], q_max) for b in new)
        self.n_extra = len(blocks) - n_before

    def _constraint_vector(self, blocks, scales) -> None:
        """The constraint vector ``g``, its bounds and its scaled form ``g / g_scale``
        handed to Ipopt."""
        ca = self.ca
        self.blocks = blocks
        self.g_scale = np.concatenate(scales)
        g = ca.vertcat(*[b[0] for b in blocks])
        self.lbg = np.concatenate([np.broadcast_to(b[1], b[0].shape[0]) for b in blocks])
        self.ubg = np.concatenate([np.broadcast_to(b[2], b[0].shape[0]) for b in blocks])
        self.g = g
        self.g_scaled = g / ca.DM(self.g_scale)
        self.lbg_scaled, self.ubg_scaled = self.lbg / self.g_scale, self.ubg / self.g_scale

    def _variable_bounds(self, bounds) -> None:
        """``lbx``, ``ubx``: the root bounds ``(lo, hi)`` on free roots, and the fixed
        variables as ``lb = ub``."""
        lo, hi = bounds
        self.lbx = np.full(self.n_x, -np.inf)
        self.ubx = np.full(self.n_x, np.inf)
        if self.free:
            self.lbx[self.slices["R"]] = lo
            self.ubx[self.slices["R"]] = hi
        for name, (idx, val) in self.fixed.items():
            pos = self.slices[name].start + np.asarray(idx, dtype=int)
            self.lbx[pos] = self.ubx[pos] = val

    def _row(self, part: str, k: float) -> int:
        """Lag-basis row of the real or imaginary part at k (a table row when k is
        tabulated, else a further row)."""
        n_k = self.data.n_k
        hit = np.flatnonzero(self.data.k == k)
        if hit.size:
            return int(hit[0]) + (n_k if part == "im" else 0)
        if k not in self.basis_k:
            self.basis_k.append(k)
        return 2 * n_k + 1 + 2 * self.basis_k.index(k) + (part == "im")

    def _terms_rows(self, block, idx, row, weight=1.0):
        """One constraint row per term (column-major linear indices), on basis ``row``."""
        n_r = self.n_r
        for r, lin in enumerate(idx):
            self.con_terms.append((block, r, lin % n_r, lin // n_r, row, weight))

    def _extra(self, c, ap, parts):
        """The NLP blocks of one extra constraint: a user's callable (:class:`Custom`), or
        any constraint that encodes itself as :class:`~msopt.fit.linear.LinearRows`."""
        if isinstance(c, RootBounds):
            return []  # applied as variable bounds
        if isinstance(c, Custom):
            return [self._custom(c, ap)]
        rows = linear_rows_of(c, self.data, self.table)
        self.linear.append(rows)
        return [self._linear_block(rows, ap, parts)]

    def _linear_block(self, rows: LinearRows, ap, parts):
        """``lower <= sum_e w_e value_e <= upper`` as one block of CasADi rows; the lag-basis
        entries of its terms recorded for the structured Hessian."""
        ca = self.ca
        n_r = self.n_r
        block = len(self._blocks)
        expr = self.sym(rows.n_con, 1)
        for kind, k, ent in rows.groups():
            if kind == 3:
                mat = ap.A2
            elif kind == 4:
                mat = ap.A1
            elif kind == 2:
                mat = ap.slope_at_zero()
            else:
                hit = np.flatnonzero(self.data.k == k)
                re, im = parts[int(hit[0])] if hit.size else ap.Q(k)
                mat = re if kind == 0 else im
                row = self._row("re" if kind == 0 else "im", k)
            if kind == 2:
                row = 2 * self.data.n_k
            con, lin, w = rows.coefficient_matrix(ent, n_r)
            C = ca.DM.triplet(con.tolist(), lin.tolist(), ca.DM(w), rows.n_con,
                              n_r * self.n_c)
            expr = expr + ca.mtimes(C, ca.vec(mat))
            if kind < 3:  # the lag-basis entries (A2, A1 enter linearly)
                self.con_terms += [(block, int(c_), int(l_ % n_r), int(l_ // n_r), row,
                                    float(w_)) for c_, l_, w_ in zip(con, lin, w, strict=True)]
        eq = bool(np.all(rows.equality))
        return (expr, rows.lower, rows.upper, rows.name, eq, "extra")

    def _custom(self, c: Custom, ap):
        ca = self.ca
        try:
            expr = c.func(ap)
        except Exception as exc:
            raise ValueError(f"custom constraint {c.name!r} failed: {exc}") from exc
        if not isinstance(expr, self.sym):
            try:
                expr = self.sym(expr)
            except Exception:
                raise TypeError(
                    f"custom constraint {c.name!r} must return a CasADi expression, got "
                    f"{type(expr).__name__}"
                ) from None
        expr = ca.vec(expr)
        n = expr.shape[0]
        lb = np.broadcast_to(np.asarray(c.lower, dtype=float), (n,)).copy()
        ub = np.broadcast_to(np.asarray(c.upper, dtype=float), (n,)).copy()
        if (lb > ub).any():
            raise ValueError(
                f"custom constraint {c.name!r}: lower bound above upper bound "
                f"({lb[lb > ub][0]} > {ub[lb > ub][0]})"
            )
        return (expr, lb, ub, c.name, bool(np.all(lb == ub)), "extra")

    def solver(self, scale: float, warm: bool = False):
        """The Ipopt solver for the objective divided by ``scale``; ``warm``: the start
        is an optimum already (the projection converged), so Ipopt neither pushes it off
        its active bounds nor starts with a large barrier parameter."""
        ca = self.ca
        if self._solver is None or self._scale != (scale, warm):
            s = self.settings
            opts = {
                "print_time": False,
                "ipopt.print_level": int(s.print_level),
                "ipopt.sb": "yes",
                "ipopt.linear_solver": "mumps",
                "ipopt.max_iter": int(min(s.max_iter, WARM_MAX_ITER) if warm else s.max_iter),
                "ipopt.tol": float(s.tol),
                "ipopt.hessian_approximation": "exact",
                "ipopt.honor_original_bounds": "yes",
                # no relaxed bounds: a root on its bound stays feasible for every
                # equality (the default 1e-8 relaxation broke them by 1e-6)
                "ipopt.bound_relax_factor": 0.0,
                "ipopt.constr_viol_tol": float(s.feasibility_tol),  # on the scaled g
            }
            if warm:
                # the interior point method starts on the active bounds and gap
                # constraints it would otherwise push the roots off by 1 %, and then
                # needs many iterations back to the same optimum
                opts.update({f"ipopt.{k}": v for k, v in _WARM_OPTIONS.items()})
            if self.n_x > 20000:
                # on large tables MUMPS's automatic ordering picks one whose fill-in makes
                # a factorization several times slower than QAMD's; below this size the
                # automatic choice is the faster one (benchmarks/bench_fit.py)
                opts["ipopt.mumps_pivot_order"] = 6
            opts.update({f"ipopt.{k}": v for k, v in s.ipopt_options.items()})
            if warm:
                # Ipopt solves in y = x / sigma (sigma a parameter, see variable_scale)
                y = self.sym.sym("y", self.n_x)
                sigma = self.sym.sym("sigma", self.n_x)
                f_y, g_y = ca.substitute([self.obj_raw / scale, self.g_scaled], [self.x],
                                         [sigma * y])
                nlp = {"x": y, "p": sigma, "f": f_y, "g": g_y}
            else:
                nlp = {"x": self.x, "p": self.p, "f": self.obj_raw / scale, "g": self.g_scaled}
            if s.hessian in ("exact", "gauss-newton") and self.structured:
                from ._hessian import StructuredHessian

                self._hess_cb = StructuredHessian(  # kept alive with the solver
                    self, scale, gauss_newton=s.hessian == "gauss-newton",
                    constraint_curvature=s.gn_constraint_curvature, scaled=warm)
                opts["hess_lag"] = self._hess_cb
            elif s.hessian == "gauss-newton":
                opts["hess_lag"] = self._gauss_newton(scale, scaled=warm)
            from .._interrupt import stop_callback

            n_p = self.n_x if warm else 0
            self._stop_cb = stop_callback(self.n_x, int(self.g.shape[0]), n_p)  # Ctrl-C
            opts["iteration_callback"] = self._stop_cb
            self._solver = ca.nlpsol("msopt_fit", "ipopt", nlp, opts)
            self._scale = (scale, warm)
        return self._solver

    def _gauss_newton(self, scale, scaled: bool = False):
        """Hessian of the Lagrangian with the objective part replaced by its
        Gauss-Newton form ``2 J^T J`` (exact constraint curvature kept):
        (x, p, lam_f, lam_g) -> triu; with ``scaled``, (y, sigma, lam_f, lam_g) -> the
        Hessian in the scaled variables ``y = x / sigma``."""
        ca = self.ca
        if scaled:
            y = self.sym.sym("y", self.n_x)
            sigma = self.sym.sym("sigma", self.n_x)
            g_y = ca.Function("g", [self.x], [self.g_scaled])(sigma * y)
            res = ca.Function("res", [self.x], [self.residual])(sigma * y)
        else:
            y, sigma, g_y, res = self.x, self.p, self.g_scaled, self.residual
        lam_f = self.sym.sym("lam_f")
        lam_g = self.sym.sym("lam_g", self.g.shape[0])
        J = ca.jacobian(res, y)
        H = lam_f * (2.0 / scale) * ca.mtimes(J.T, J)
        if self.settings.gn_constraint_curvature:
            H = H + ca.hessian(ca.dot(lam_g, g_y), y)[0]
        return ca.Function("msopt_gn_hess", [y, sigma, lam_f, lam_g], [ca.triu(H)],
                           ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])

    def variable_scale(self, x, scale: float) -> np.ndarray:
        """Scale ``sigma`` of the variables Ipopt solves in (``x = sigma * y``).

        ``sigma_i = 1 / sqrt(h_i)``, rounded to a power of two (exact scaling), with
        ``h_i`` the diagonal of the Gauss-Newton Hessian ``2 J^T J`` of the objective
        divided by ``scale`` at ``x`` (the residual rows of Eq. 30); 1 where a variable
        does not enter the objective there. In ``y`` that diagonal is one, so Ipopt's
        dual-infeasibility test measures the decrease of the objective still available
        along each variable instead of its raw slope: with close roots the slopes along
        R and D are large and cancelling, and their round-off alone kept Ipopt above its
        tolerance (``Solved_To_Acceptable_Level`` at the optimum).
        """
        D, E, R, *_ = self.unpack(x)
        W2 = np.concatenate([self.W, self.W], axis=0) ** 2  # (2 n_k, n_r, n_c)
        k = self.data.k
        Z2 = coefficient_basis(k) ** 2  # (2 n_k, 3)
        c = 2.0 / scale
        hA = c * np.einsum("lij,la->aij", W2, Z2, optimize=True)
        if self.chained.any():
            hD, hE, hR = self._chained_scale(D, E, R, W2, c)
        else:
            Phi2 = lag_basis(k, R) ** 2  # (2 n_k, m)
            hD = c * np.einsum("lij,lp,pj->ip", W2, Phi2, E**2, optimize=True)
            hE = c * np.einsum("lij,lp,ip->pj", W2, Phi2, D**2, optimize=True)
            hR = np.zeros(R.size)
            if self.free:
                dPhi2 = lag_basis_derivative(k, R) ** 2
                hR = c * np.einsum("lij,lp,ip,pj->p", W2, dPhi2, D**2, E**2, optimize=True)
        h = self.pack(hD, hE, hR, hA[0], hA[1], hA[2])
        sigma = np.ones(self.n_x)
        ok = np.isfinite(h) & (h > 1e-300)
        sigma[ok] = np.exp2(np.round(-0.5 * np.log2(h[ok])))
        return sigma

    def _chained_scale(self, D, E, R, W2, c):
        """The Gauss-Newton diagonal of D, E and the roots for chained roots: the squared
        derivatives of each term's residual rows, summed with the weights."""
        basis = LagBasis(R, self.chained)
        k = self.data.k
        Phi = basis.rows(k)  # (L, n_f)
        onep = np.eye(self.m)[basis.pf]  # (n_f, m): function -> its p
        oneq = np.eye(self.m)[basis.qf]
        dD = np.einsum("lf,fp,fj->lpj", Phi, onep, E[basis.qf])  # d res_ij / d D_ip
        dE = np.einsum("lf,fq,if->liq", Phi, oneq, D[:, basis.pf])  # d res_ij / d E_qj
        hD = c * np.einsum("lij,lpj->ip", W2, dD**2, optimize=True)
        hE = c * np.einsum("lij,liq->qj", W2, dE**2, optimize=True)
        hR = np.zeros(R.size)
        if self.free:
            dPhi = basis.rows_du(k) / R[basis.dep_l][None, :]  # by r, per dependency
            onel = np.eye(self.m)[basis.dep_l]
            f = basis.dep_f
            dR = np.einsum("ld,dr,id,dj->lijr", dPhi, onel,
                           D[:, basis.pf[f]], E[basis.qf[f]], optimize=True)
            hR = c * np.einsum("lij,lijr->r", W2, dR**2, optimize=True)
        return hD, hE, hR

    def pack(self, D, E, R, A0, A1, A2) -> np.ndarray:
        x = np.zeros(self.n_x)
        x[self.slices["D"]] = np.asarray(D).T.ravel()
        x[self.slices["E"]] = np.asarray(E).T.ravel()
        if self.free:
            x[self.slices["R"]] = R
        for name, val in (("A0", A0), ("A1", A1), ("A2", A2)):
            x[self.slices[name]] = np.asarray(val).T.ravel()
        return x

    def unpack(self, x):
        x = np.asarray(x).ravel()
        n_r, n_c, m = self.n_r, self.n_c, self.m

        def mat(name, r, c):
            return x[self.slices[name]].reshape(c, r).T

        R = x[self.slices["R"]] if self.free else np.asarray(self.ap.R).ravel()
        return (mat("D", n_r, m), mat("E", m, n_c), np.array(R, dtype=float),
                mat("A0", n_r, n_c), mat("A1", n_r, n_c), mat("A2", n_r, n_c))

    def violations(self, x) -> tuple[float, dict]:
        """Largest constraint violation and per-extra violations."""
        g = np.asarray(self.g_fun(x, np.zeros(0))).ravel()
        viol = np.maximum(np.maximum(self.lbg - g, g - self.ubg), 0.0)
        out = {}
        eq_max = 0.0
        start = 0
        for b, n in zip(self.blocks, self.block_sizes, strict=True):
            v = float(viol[start : start + n].max()) if n else 0.0
            if b[5] == "extra":
                out[b[3]] = max(out.get(b[3], 0.0), v)
            eq_max = max(eq_max, v)
            start += n
        for name, (idx, val) in self.fixed.items():  # the fixed-variable equalities
            pos = self.slices[name].start + np.asarray(idx, dtype=int)
            if pos.size:
                eq_max = max(eq_max, float(np.abs(np.asarray(x)[pos] - val).max()))
        return eq_max, out


def initial_free_roots(data: AeroData, m: int, lo: float, hi: float, gap: float) -> np.ndarray:
    """First start of a free-root fit given only the number of roots.

    The default roots (:func:`msopt.fit.default_roots`) where they lie in the bounds
    and respect the gap; otherwise roots spaced geometrically over the part of
    ``[lo, hi]`` inside ``[-k_max, -0.05 k_max]``, or, when that leaves too little
    room, stepping down from ``lo`` at the ratio ``1.001 (1 + gap)``.

    Parameters
    ----------
    data : AeroData
        The table; its highest reduced frequency ``k_max`` scales the roots.
    m : int
        Number of roots (lag states), >= 1.
    lo, hi : float
        Bounds of the free roots, ``lo < hi < 0``.
    gap : float
        Minimum relative separation, ``r_{p+1} <= (1 + gap) r_p``
        (``NLPSettings.min_gap``).

    Returns
    -------
    ndarray, shape (m,)
        Distinct negative roots in ``[lo, hi]``, sorted nearest zero first.

    Raises
    ------
    ValueError
        ``m < 1``, or ``m`` roots with relative gap ``gap`` do not fit in ``[lo, hi]``.
    """
    r = default_roots(data, m)
    r = np.sort(r)[::-1]
    if (r >= lo).all() and (r <= hi).all() and (m == 1 or np.all(r[1:] <= (1 + gap) * r[:-1])):
        return r
    kmax = float(data.k[-1])
    a, b = max(-hi, 0.05 * kmax), min(-lo, kmax)
    if a >= b:
        a, b = -hi, -lo
    need = (1 + gap) * 1.001
    ratio = (b / a) ** (1.0 / max(m - 1, 1))
    if ratio < need:
        # not enough room at the default spacing: step down from the largest magnitude
        ratio = need
        b = -lo
        a = b / ratio ** (m - 1)
        if a < -hi:
            raise ValueError(
                f"{m} roots with relative gap {gap:g} do not fit in [{lo:g}, {hi:g}]"
            )
    return np.clip(-a * ratio ** np.arange(m), lo, hi)  # no root outside by round-off


def _start_roots(data, table, m, lo, hi, gap, rng):
    """Random roots for a further start: log-uniform over the tabulated reduced
    frequencies ``[k_min, k_max]`` (``k_min`` the smallest non-zero k that is not the
    k = 0 point) within the bounds, spaced at least ``1 + gap`` apart (sampled exactly:
    uniform gaps above the minimum), or over the whole bounds when the tabulated
    range cannot hold them."""
    k = np.asarray(data.k)
    nz = [kk for i, kk in enumerate(k) if kk > 0 and i != table.k0_index]
    g = np.log1p(gap)
    for a, b in ((max(-hi, min(nz) if nz else -hi), min(-lo, float(k[-1]))), (-hi, -lo)):
        L, U = np.log(a), np.log(b)
        room = U - L - (m - 1) * g
        if a < b and room >= 0:
            u = np.sort(rng.uniform(0.0, room, m))
            r = -np.exp(L + u + g * np.arange(m))
            return np.clip(r, lo, hi)
    raise ValueError(
        f"cannot place {m} roots in [{lo:g}, {hi:g}] with relative gap {gap:g}; widen the "
        f"bounds or lower NLPSettings.min_gap"
    )


def root_activity(roots, lo: float, hi: float, gap: float, rtol: float = 1e-6,
                  chained=None) -> list[str]:
    """For each free root (sorted nearest zero first), the constraints it sits on:
    ``"free"``, or any of ``"upper bound"`` (``r = hi``, nearest zero allowed),
    ``"lower bound"`` (``r = lo``), ``"gap to previous"``, ``"gap to next"`` (the
    minimum relative gap to the neighbour), and for chained neighbours
    (:class:`~msopt.fit.lags.LagBasis`, no gap between them) ``"coalesced with
    previous"`` / ``"coalesced with next"`` where they are equal, ``"chained to
    previous"`` / ``"chained to next"`` where they are not; joined by ``" + "``;
    ``rtol`` relative.

    Parameters
    ----------
    roots : array_like, shape (m,)
        The free roots, sorted nearest zero first (as in a fit result).
    lo, hi : float
        Bounds of the free roots, ``lo <= r_p <= hi < 0``.
    gap : float
        Minimum relative separation of neighbouring roots not chained,
        ``r_{p+1} <= (1 + gap) r_p`` (``NLPSettings.min_gap``).
    rtol : float
        Relative tolerance within which a root counts as on a bound, a gap or equal to
        its chained neighbour.
    chained : array_like of bool, shape (m - 1,), optional
        Chained neighbours (``FitResult.chained``). Default none.

    Returns
    -------
    list of str, length m
        One entry per root, e.g. ``"free"``, ``"upper bound + gap to next"`` or
        ``"lower bound + coalesced with previous"``.
    """
    r = np.asarray(roots, dtype=float)
    ch = np.zeros(max(r.size - 1, 0), dtype=bool) if chained is None else \
        np.asarray(chained, dtype=bool).ravel()
    if ch.size != max(r.size - 1, 0):
        raise ValueError(f"root_activity: chained must have {r.size - 1} entries, got "
                         f"{ch.size}")

    def pair(lv: int, side: str) -> str | None:
        a, b = r[lv], r[lv + 1]
        if ch[lv]:
            word = "coalesced with" if abs(b - a) <= rtol * abs(b) else "chained to"
            return f"{word} {side}"
        if abs(b - (1 + gap) * a) <= rtol * abs(b):
            return f"gap to {side}"
        return None

    out = []
    for p, x in enumerate(r):
        on = []
        if abs(x - hi) <= rtol * abs(hi):
            on.append("upper bound")
        if abs(x - lo) <= rtol * abs(lo):
            on.append("lower bound")
        if p > 0:
            on.append(pair(p - 1, "previous"))
        if p < r.size - 1:
            on.append(pair(p, "next"))
        out.append(" + ".join(x for x in on if x) or "free")
    return out


@single_threaded
def fit_nlp(
    data: AeroData,
    *,
    roots=None,
    lags: int | None = None,
    constraints=None,
    weighting="normalized",
    free_roots: bool = False,
    root_bounds: tuple[float, float] | None = None,
    starts: int = 1,
    seed: int = 0,
    extra=(),
    warm_start: FitResult | None = None,
    settings: NLPSettings | None = None,
    callback=None,
    phase_callback=None,
) -> FitResult:
    """Fit the minimum-state approximation jointly by nonlinear programming (Ipopt).

    Parameters
    ----------
    data : AeroData
        The table (or, from :func:`msopt.fit.fit_family`, the tables of a Mach family
        stacked row-wise, with their constraint tables and weights stacked alike).
    roots, lags
        The roots (fixed, or the first start when ``free_roots``), or their number
        (default roots, :func:`msopt.fit.default_roots`). Give exactly one.
    constraints, weighting
        As for :func:`msopt.fit.fit_als`.
    free_roots : bool
        Optimize the roots too, within ``root_bounds``.
    root_bounds : (float, float), optional
        ``(lo, hi)`` with ``lo < hi < 0``; default :func:`default_root_bounds`
        (``[-2 k_max, -0.01 k_min]``). A :class:`~msopt.fit.custom.RootBounds` in
        ``extra`` does the same.
    starts : int
        Number of starts (free roots only): the first from ``roots``/``lags``, the
        others from random roots drawn with ``seed``, log-uniform over the tabulated
        reduced frequencies (inside the bounds, at least the minimum gap apart);
        each is warm-started by ALS; the best is kept and all are reported.
    seed : int
        Seed of the random starts (deterministic).
    extra : sequence
        Further constraints (:mod:`msopt.fit.custom`).
    warm_start : FitResult, optional
        Initial point (default: an ALS fit with the same roots, constraints and
        weights). Its roots must match ``roots``. Either is refined by variable
        projection when ``settings.varpro_max_iter > 0``.
    settings : NLPSettings, optional
    callback : callable, optional
        Called after each start as ``callback(i, n_starts, record)`` with the start's
        record (see ``starts`` below), e.g. for a progress bar.
    phase_callback : callable, optional
        Called as ``phase_callback(i, n_starts, phase)`` as start ``i`` (from 0) enters
        a phase: ``"warm start"`` (its ALS fit), ``"projection"`` (the variable
        projection) or ``"Ipopt"``.

    Returns
    -------
    FitResult
        ``method = "nlp"``, plus ``solver_status`` (Ipopt's return status),
        ``ipopt`` (a :class:`~msopt.fit.SolverStats`: status, iterations, objective,
        constraint violation, wall time), ``starts`` (one
        :class:`~msopt.fit.StartRecord` per start), ``extra_violations``, ``warm_start_eps``
        and, with free roots, ``root_bounds`` and ``root_activity`` (per root the
        bound or gap constraints it sits on, or ``"free"``: see
        :func:`root_activity`). ``success`` is False when Ipopt failed or the point is
        infeasible; the result then holds the best feasible point found (the warm
        start if need be) and the message says why.

    Raises
    ------
    ValueError
        Bad roots or bounds (e.g. bounds that exclude all negative roots), more
        free unknowns than weighted data equations, constraints that duplicate or
        contradict the table constraints.
    """
    import casadi  # noqa: F401  (fail early with a clear ImportError)

    t0 = time.perf_counter()
    _check_arguments(free_roots, starts, seed, extra, warm_start, callback)
    if phase_callback is not None and not callable(phase_callback):
        raise TypeError(f"phase_callback must be callable, got {phase_callback!r}")
    problem = _checked_inputs(data, roots=roots, lags=lags, constraints=constraints,
                              weighting=weighting, free_roots=free_roots,
                              root_bounds=root_bounds, starts=starts, extra=extra,
                              settings=settings)
    builder = _Builder(data, problem.table, problem.W, problem.m,
                       None if problem.free_roots else problem.roots, problem.extra,
                       problem.settings, (problem.lo, problem.hi))
    _check_unknowns(builder, problem)
    records, candidates = _run_starts(problem, builder, seed, warm_start, callback,
                                      phase_callback)
    best = _best_of(candidates)
    msg = _message(best, problem.settings)
    if not best.converged:
        warnings.warn(msg, RuntimeWarning, stacklevel=3)
    return _result(problem, builder, best, records, msg, t0)


@dataclass(frozen=True, eq=False)
class _Problem:
    """The checked inputs of one :func:`fit_nlp` call, shared by all its starts."""

    data: AeroData
    table: ConstraintTable
    W: np.ndarray
    weighting: str
    extra: tuple  # the extra constraints, PreserveFlutter expanded into its points
    roots: np.ndarray  # the first start's roots
    free_roots: bool
    lo: float  # bounds of free roots
    hi: float
    starts: int
    settings: NLPSettings  # with min_gap resolved (NLPSettings.gap)

    @property
    def m(self) -> int:
        """Number of roots."""
        return self.roots.size

    @property
    def root_box(self) -> tuple[float, float, float] | None:
        """``(lo, hi, min_gap)`` of the projection over free roots; None for fixed ones."""
        return (self.lo, self.hi, self.settings.min_gap) if self.free_roots else None

    @property
    def feas_tol(self) -> float:
        """Absolute feasibility tolerance, ``feasibility_tol * max |Q|`` (the table's own
        scale, so the same test in any units)."""
        return self.settings.feasibility_tol * _q_max(self.data)

    @property
    def scale_floor(self) -> float:
        """Floor of the objective's scale (1e-12 of the weighted table's squared norm), for
        a warm start at eps_t = 0."""
        return 1e-12 * float(np.sum((self.W * np.abs(self.data.Q)) ** 2)) + 1e-300


def _q_max(data: AeroData) -> float:
    """``max |Q|``, the table's scale in its own units (tolerances relative to it hold in
    any units)."""
    return max(float(np.abs(data.Q).max()), 1e-300)


@dataclass(frozen=True, eq=False)
class _Candidate:
    """One start's point that may become the result: Ipopt's (polished) point, or the
    start's warm start where that is feasible and Ipopt's point is not or lies above it
    (the result is never worse than a feasible warm start)."""

    x: np.ndarray  # the point (builder layout)
    eps_total: float
    converged: bool  # Ipopt converged (the start record's success)
    feasible: bool
    violation: float  # largest constraint violation
    extra_violations: dict  # per extra constraint
    status: str  # Ipopt's return status
    iterations: int  # Ipopt's iterations
    start: int  # index of the start
    projected: bool  # Ipopt started at a projected optimum
    warm_start_eps: float
    builder: _Builder | None = None  # the NLP of the point (its chains)
    fell_back: bool = False  # the warm start is kept because Ipopt did not converge
    ipopt_eps: float | None = None  # Ipopt's eps_t where the warm start is kept instead


def _checked_inputs(data, *, roots, lags, constraints, weighting, free_roots, root_bounds,
                    starts, extra, settings) -> _Problem:
    """:func:`fit_nlp`'s inputs checked and resolved: the constraint table and weights,
    the extra constraints, the first roots, the root bounds and the minimum gap."""
    if settings is not None and not isinstance(settings, NLPSettings):
        raise TypeError(f"settings must be an NLPSettings, got {type(settings).__name__}")
    settings = settings or NLPSettings()
    table, W, wname = prepare(data, constraints, weighting)
    extra = tuple(x for c in extra
                  for x in (c.points(data) if isinstance(c, PreserveFlutter) else [c]))
    R0 = pick_roots(data, roots, lags)
    m = R0.size
    starts = int(starts)
    if starts > 1 and not free_roots:
        raise ValueError("starts > 1 needs free_roots=True (fixed roots have one warm start)")
    lo, hi = _root_bounds(data, table, extra, free_roots, root_bounds)
    settings = replace(settings, min_gap=settings.gap())
    if free_roots and roots is None and lo < hi < 0:
        R0 = initial_free_roots(data, m, lo, hi, settings.min_gap)
    if free_roots:
        _check_free_roots(R0, lo, hi, settings.min_gap)
    return _Problem(data=data, table=table, W=W, weighting=wname, extra=extra, roots=R0,
                    free_roots=bool(free_roots), lo=lo, hi=hi, starts=starts,
                    settings=settings)


def _check_arguments(free_roots, starts, seed, extra, warm_start, callback) -> None:
    """The types and ranges of :func:`fit_nlp`'s options (nothing converted)."""
    boolean("free_roots", free_roots)
    integer("starts", starts, least=1)
    integer("seed", seed, least=0)
    if isinstance(extra, str) or not np.iterable(extra):
        raise TypeError(f"extra must be a sequence of constraints, got {extra!r}")
    for c in extra:
        if not (isinstance(c, Custom | RootBounds | PreserveFlutter)
                or callable(getattr(c, "linear_rows", None))):
            raise TypeError(f"extra constraints must be MatchAt, SlopeAtZero, A2Bound, "
                            f"RootBounds, FlutterPoint, PreserveFlutter, Custom or a type "
                            f"with a linear_rows(data, table) method, got "
                            f"{type(c).__name__}")
    if warm_start is not None and not isinstance(warm_start, FitResult):
        raise TypeError(f"warm_start must be a FitResult, got {type(warm_start).__name__}")
    if callback is not None and not callable(callback):
        raise TypeError(f"callback must be callable, got {callback!r}")


def _root_bounds(data, table, extra, free_roots, root_bounds) -> tuple[float, float]:
    """``(lo, hi)`` of free roots: ``root_bounds``, a :class:`RootBounds` in ``extra``, or
    :func:`default_root_bounds`."""
    rb = [c for c in extra if isinstance(c, RootBounds)]
    if rb and not free_roots:
        raise ValueError("RootBounds applies only with free_roots=True")
    if rb:
        if root_bounds is not None or len(rb) > 1:
            raise ValueError("give root bounds once: root_bounds or one RootBounds")
        root_bounds = (rb[0].lower, rb[0].upper)
    if root_bounds is None:
        return tuple(float(x) for x in default_root_bounds(data, table))
    if isinstance(root_bounds, str) or not np.iterable(root_bounds) or len(root_bounds) != 2:
        raise ValueError(f"root_bounds must be (lo, hi), got {root_bounds!r}")
    lo, hi = (real_number("root_bounds", x, finite=False) for x in root_bounds)
    return lo, hi


def _check_free_roots(R0, lo: float, hi: float, gap: float) -> None:
    """Bounds ``lo < hi < 0`` that hold the first roots ``R0`` and room for all of them at
    the minimum relative gap."""
    m = R0.size
    if not (np.isfinite(lo) and np.isfinite(hi)) or not lo < hi or hi >= 0:
        raise ValueError(
            f"root_bounds must satisfy lo < hi < 0 (stable, distinct roots); got "
            f"({lo:g}, {hi:g})"
        )
    if (R0 < lo).any() or (R0 > hi).any():
        raise ValueError(
            f"initial roots {R0.tolist()} lie outside the root bounds [{lo:g}, {hi:g}]"
        )
    if m > 1 and not np.all(R0[1:] <= (1 + gap) * R0[:-1]):
        raise ValueError(
            f"initial roots {R0.tolist()} are closer than the minimum relative gap "
            f"{gap:g} (NLPSettings.min_gap)"
        )
    if m > 1 and lo > hi * (1 + gap) ** (m - 1):
        raise ValueError(
            f"{m} roots with relative gap {gap:g} do not fit in "
            f"[{lo:g}, {hi:g}]"
        )


def _check_unknowns(builder: _Builder, problem: _Problem) -> None:
    """No more free unknowns (variables less equality constraints) than weighted data
    equations."""
    n_eq = int(sum(n for b, n in zip(builder.blocks, builder.block_sizes, strict=True) if b[4]))
    n_unknown = builder.n_x
    n_data = 2 * int(np.count_nonzero(problem.W))
    if n_unknown - n_eq > n_data:
        raise ValueError(
            f"fewer weighted data equations ({n_data}) than free unknowns "
            f"({n_unknown} - {n_eq} equality constraints = {n_unknown - n_eq}): too many roots "
            f"({problem.m}) for the table; use fewer roots or more tabulated k"
        )


def _run_starts(problem: _Problem, builder: _Builder, seed, warm_start, callback,
                phase_callback=None):
    """Every start solved in turn: the start records and the candidates, in start order."""
    # the linear extra constraints, prepared once for every start's projection
    linear = RowConstraints(builder.linear) if builder.linear else None
    start_roots = _start_root_sets(problem, seed)
    records, candidates = [], []
    for index, roots in enumerate(start_roots):
        phase = None if phase_callback is None else (
            lambda name, i=index: phase_callback(i, len(start_roots), name))
        rec, cand = _solve_start(problem, builder, linear, index, roots,
                                 warm_start if index == 0 else None, phase)
        records.append(rec)
        if callback is not None:
            callback(index, len(start_roots), rec)
        log.info("start %d: warm start eps %.6g -> NLP eps %.6g (%s)", index,
                 rec.warm_start_eps, rec.eps_total, rec.status)
        candidates.append(cand)
    return records, candidates


def _start_root_sets(problem: _Problem, seed) -> list[np.ndarray]:
    """The roots of each start: the first roots, then ``starts - 1`` random sets drawn
    with ``seed`` (:func:`_start_roots`)."""
    p = problem
    rng = np.random.default_rng(seed)
    return [p.roots] + [_start_roots(p.data, p.table, p.m, p.lo, p.hi, p.settings.min_gap, rng)
                        for _ in range(p.starts - 1)]


def _warm_start_of(problem: _Problem, roots, warm_start):
    """The warm start at ``roots``: ``warm_start`` where given (its roots must be
    ``roots``), else an ALS fit with the same constraints and weights."""
    p = problem
    if warm_start is not None:
        ws = warm_start
        same = ws.R.size == p.m and np.allclose(np.sort(ws.R), np.sort(roots))
        if ws.method == "roger" or not same:
            raise ValueError("warm_start must be a minimum-state fit with the same roots")
        return ws
    cycles = p.settings.warm_start_cycles

    def als():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            return fit_als(p.data, roots=roots, constraints=p.table, weighting=p.W,
                           max_cycles=cycles, rtol=1e-10)

    # the same warm start as an earlier fit of this table (e.g. the free fit before a
    # preserving one in a sweep) is taken from it
    k = _memo.key(p.data.k, p.data.Q, p.table, p.W, np.asarray(roots, dtype=float), cycles)
    return _memo.recall("als warm start", k, als)


def _solve_start(problem: _Problem, builder: _Builder, linear, index: int, roots,
                 warm_start, phase=None) -> tuple[StartRecord, _Candidate]:
    """One start: its warm start, refined by variable projection (continued into the
    linear extra constraints), then Ipopt from there; its record and its candidate;
    ``phase(name)`` as each begins. Where the projection ends with chained roots, Ipopt
    runs in their basis first; if it cannot confirm that point, on the projection's
    diagonal point as well (the first point Ipopt confirms is kept, else the better)."""
    phase = phase or (lambda name: None)
    ts = time.perf_counter()
    p, settings = problem, problem.settings
    phase("warm start")
    ws = _warm_start_of(p, roots, warm_start)
    none = np.zeros(max(p.m - 1, 0), dtype=bool)
    points = [(ws, False, none)]
    if settings.varpro_max_iter:
        phase("projection")
        points = _projected(p.data, p.table, p.W, ws, settings.varpro_max_iter, p.root_box,
                            linear)
    best = None
    for point, at_optimum, chained in points:
        # a Custom constraint is not in the projection: its point is no optimum
        at_optimum = at_optimum and not builder.custom
        # Ipopt in the basis of the chains the projection ended in
        nlp = builder.with_chains(chained)
        phase("Ipopt")
        rec, cand = _certify(p, nlp, point, at_optimum, index, roots, ts)
        if nlp.chained.any():
            log.info("start %d: Ipopt in the chained basis %s: %s, eps %.6g", index,
                     nlp.chained.astype(int).tolist(), rec.status, cand.eps_total)
        if best is None or (cand.converged and not best[1].converged) or (
                cand.converged == best[1].converged and _better(cand, best[1])):
            best = (rec, cand)
        if cand.converged:
            break
    return best


def _certify(p: _Problem, builder: _Builder, ws, at_optimum: bool, index: int, roots,
             ts: float) -> tuple[StartRecord, _Candidate]:
    """Ipopt from the start's point ``ws``: the start's record and its candidate (Ipopt's
    point, polished, or the point itself where that is feasible and better)."""
    feas_tol = p.feas_tol
    x0 = builder.pack(ws.D, ws.E, ws.R, ws.A0, ws.A1, ws.A2)
    ws_viol, ws_extra_v = builder.violations(x0)
    ws_feasible = ws_viol <= feas_tol
    x, stats = _ipopt(builder, x0, max(ws.eps_total**2, p.scale_floor), at_optimum)
    viol, extra_v = builder.violations(x)
    eps = float(np.sqrt(max(float(builder.obj_fun(x)), 0.0)))
    if not p.extra:
        x, eps, viol = _polished(p, builder, x, eps, viol, feas_tol)
    status = str(stats.get("return_status", "unknown"))
    ok = bool(stats.get("success", False))
    # Ipopt started at an optimum (the projected warm start often is one) may end a
    # round-off above it or find no direction that lowers it: that confirms it
    feasible = viol <= feas_tol
    at_start = feasible and eps <= ws.eps_total * (1 + 1e-6)
    converged = (ok and feasible) or (
        at_start and status == "Search_Direction_Becomes_Too_Small")
    rec = StartRecord(
        start=int(index), initial_roots=roots, warm_start_eps=float(ws.eps_total),
        eps_total=float(eps), roots=builder.unpack(x)[2], status=str(status),
        success=bool(converged), iterations=int(stats.get("iter_count", 0)),
        constraint_violation=float(viol), time_s=time.perf_counter() - ts,
    )
    cand = _Candidate(
        x=x, eps_total=eps, converged=converged, feasible=feasible, violation=viol,
        extra_violations=extra_v, status=status, iterations=int(stats.get("iter_count", 0)),
        start=index, projected=at_optimum, warm_start_eps=float(ws.eps_total),
        builder=builder,
    )
    # the warm start is a candidate too: the result is never worse than it
    if ws_feasible and (not feasible or eps > ws.eps_total):
        cand = replace(cand, x=x0, eps_total=float(ws.eps_total), feasible=True,
                       violation=ws_viol, extra_violations=ws_extra_v,
                       fell_back=not converged, ipopt_eps=eps)
    return rec, cand


def _ipopt(builder: _Builder, x0, scale: float, at_optimum: bool):
    """Ipopt from ``x0`` on the objective divided by ``scale``: the point where it
    stopped and its statistics (``solver.stats()``)."""
    solver = builder.solver(scale, warm=at_optimum)
    # at a projected optimum Ipopt solves in Jacobi-scaled variables; from an ALS
    # start it stays in x (there the scaling makes it slower)
    if at_optimum:
        sigma = builder.variable_scale(x0, scale)
        args = {"x0": x0 / sigma, "p": sigma, "lbx": builder.lbx / sigma,
                "ubx": builder.ubx / sigma}
    else:
        sigma = 1.0
        args = {"x0": x0, "p": np.zeros(0), "lbx": builder.lbx, "ubx": builder.ubx}
    with ipopt_interruptible():  # Ctrl-C ends the solve and raises KeyboardInterrupt
        sol = solver(**args, lbg=builder.lbg_scaled, ubg=builder.ubg_scaled)
    return sigma * np.asarray(sol["x"]).ravel(), solver.stats()


def _polished(problem: _Problem, builder: _Builder, x, eps: float, viol: float,
              feas_tol: float):
    """Ipopt's point with its coefficients polished (:func:`_polish`) where that is
    feasible and no worse, or feasible where Ipopt's point is not: the point, eps_t and
    largest violation.

    For Ipopt's D, E, R the coefficients that meet the table constraints exactly are a
    linear least-squares solve (Eq. 21-23); it also makes a point where Ipopt stopped
    early (iteration cap) feasible, so no progress is lost."""
    xp, eps_p = _polish(builder, problem.data, problem.table, problem.W, x)
    vp, _ = builder.violations(xp)
    if vp <= feas_tol and (viol > feas_tol or eps_p <= eps * (1 + 1e-6) + 1e-300):
        return xp, eps_p, vp
    return x, eps, viol


def _best_of(candidates: list[_Candidate]) -> _Candidate:
    """The best candidate (:func:`_better`); the first of equals."""
    best = None
    for cand in candidates:
        if best is None or _better(cand, best):
            best = cand
    return best


def _message(best: _Candidate, settings: NLPSettings) -> str:
    """The fit's message: Ipopt's status and, where it did not converge, why and a hint."""
    if not best.converged and best.projected and best.feasible:
        return (
            f"Ipopt status {best.status}: it did not confirm the projected optimum "
            f"within {min(settings.max_iter, WARM_MAX_ITER)} iterations; the result is the "
            f"best feasible point, eps_t {best.eps_total:.6g}, where no projection step lowers "
            f"eps_t. Hint: nearly dependent constraints make Ipopt's steps ill-conditioned "
            f"(e.g. a flutter point at a k next to a match point k_f, k_g: move the match "
            f"point or drop one of the two)"
        )
    if best.fell_back:
        return (
            f"Ipopt status {best.status}: its point was infeasible or worse than the warm "
            f"start; the result is the warm start. Hint: raise NLPSettings.max_iter, try "
            f"more starts, or check the constraints"
        )
    if best.converged:
        msg = f"Ipopt: {best.status}"
        if best.status == "Search_Direction_Becomes_Too_Small":
            msg += " at the warm start (no direction lowers eps_t: it is the optimum)"
        if best.ipopt_eps is not None:
            rel = (best.ipopt_eps - best.eps_total) / max(best.eps_total, 1e-300)
            if rel <= 1e-6:
                msg += (f", the optimum confirmed (Ipopt's point and the warm start agree "
                        f"to {rel:.1g} in eps_t)")
            else:
                msg += (f"; it converged to eps_t {best.ipopt_eps:.6g}, above the warm "
                        f"start's {best.eps_total:.6g}, which is kept as the result")
        return msg
    if not best.feasible:
        return (
            f"Ipopt status {best.status}: no feasible point found (largest constraint "
            f"violation {best.violation:.3g}). Hint: the constraint set may be infeasible or "
            f"contradictory; drop or relax constraints"
        )
    return (
        f"Ipopt status {best.status}: not converged; the result is the best feasible "
        f"point found. Hint: raise NLPSettings.max_iter or try more starts"
    )


def _result(problem: _Problem, builder: _Builder, best: _Candidate, records, msg: str,
            t0: float) -> FitResult:
    """The fit result at the best candidate, in the balanced gauge with its roots sorted
    nearest zero first."""
    p = problem
    builder = best.builder or builder
    D, E, R, A0, A1, A2 = builder.unpack(best.x)
    chained = builder.chained
    if chained.any():  # sorted by the order constraints; balanced per chain
        D, E = balance(LagBasis(R, chained), D, E)
    else:
        D, E = _rebalance(D, E)  # report the balanced gauge (the products are unchanged)
        order = np.argsort(-R, kind="stable")
        D, E, R = D[:, order], E[order], R[order]
    ipopt = SolverStats(
        status=str(best.status), iterations=int(best.iterations),
        objective=float(best.eps_total) ** 2, constraint_violation=float(best.violation),
        time_s=float(records[best.start].time_s),  # ALS warm start and Ipopt
    )
    free, gap = p.free_roots, p.settings.min_gap
    return finish_result(
        data=p.data, table=p.table, W=p.W, weighting=p.weighting, A0=A0, A1=A1, A2=A2,
        D=D, E=E, R=R, roots=R, method="nlp", history=[], success=best.converged,
        message=msg, nit=ipopt.iterations, time_s=time.perf_counter() - t0,
        status=best.status, solver_status=best.status, ipopt=ipopt, starts=records,
        extra_violations=best.extra_violations, warm_start_eps=float(best.warm_start_eps),
        free_roots=bool(free), best_start=int(best.start),
        root_activity=root_activity(R, p.lo, p.hi, gap, chained=chained) if free else [],
        chained=chained,
        root_bounds=(p.lo, p.hi) if free else None,
        min_gap=float(gap) if free else None,
    )


class _Point(NamedTuple):
    """A start for Ipopt: the matrices and the total error (the fields of a fit result
    that :func:`fit_nlp` reads from its warm start)."""

    D: np.ndarray
    E: np.ndarray
    R: np.ndarray
    A0: np.ndarray
    A1: np.ndarray
    A2: np.ndarray
    eps_total: float


def _projected(data, table, W, ws, max_iter, free=None, linear=None):
    """The ALS warm start refined by variable projection (:mod:`msopt.fit.varpro`), over
    E at its roots or, with ``free = (lo, hi, gap)``, over E and the roots
    (:func:`_free_projection`: chains where roots meet), with the ``linear`` extra
    constraints (a :class:`~msopt.fit._rowcon.RowConstraints`) met exactly (diagonal R);
    without them then one ALS cycle (which never raises eps_t); the ALS result where the
    projection does not improve on it or cannot start. Also whether the projection
    stopped before its step cap (the start is then an optimum of the same problem, and
    Ipopt is started as from one) and the chained neighbours of the point's roots: a
    list of such ``(point, stopped, chained)``, the preferred first."""
    none = np.zeros(max(ws.R.size - 1, 0), dtype=bool)
    if linear is not None:
        return [(*_projected_constrained(data, table, W, ws, max_iter, free, linear), none)]
    k = _memo.key(data.k, data.Q, table, W, ws.D, ws.E, ws.R, ws.eps_total, max_iter, free)
    return _memo.recall("projection", k,
                        lambda: _projected_unconstrained(data, table, W, ws, max_iter, free))


def _projected_unconstrained(data, table, W, ws, max_iter, free):
    """:func:`_projected` without extra constraints: with free roots the projection
    whose roots may chain (:func:`_free_projection`), else the diagonal one."""
    if free is not None:
        return _free_projection(data, table, W, ws, max_iter, free)
    none = np.zeros(max(ws.R.size - 1, 0), dtype=bool)
    return [(*_projected_diagonal(data, table, W, ws, max_iter, None), none)]


def _projected_diagonal(data, table, W, ws, max_iter, free=None):
    """:func:`_projected` with a diagonal R (no chains, no extra constraints): the point
    and whether the projection stopped before its cap."""
    R = ws.R
    try:
        if free is None:
            D, E, R, eps, steps, _ = refine_lags(build_term_system(data, table, W, R), ws.E,
                                                 max_iter=max_iter)
        else:
            D, E, R, eps, steps, _ = refine_lags_and_roots(
                data, table, W, ws.R, ws.E, bounds=free[:2], gap=free[2], max_iter=max_iter)
    except ValueError as exc:
        log.info("variable projection cannot start (%s); Ipopt starts from ALS", exc)
        return ws, False
    # it stopped before its cap: no step lowers eps_t any more (a stationary point)
    stopped = steps < max_iter
    log.info("variable projection: %d steps, eps %.6g -> %.6g%s", steps, ws.eps_total, eps,
             "" if stopped else " (at its step cap)")
    if not eps < ws.eps_total:
        return ws, stopped  # no step from the ALS point lowered eps_t
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return fit_als(data, roots=R, constraints=table, weighting=W,
                       D0=_rebalance(D, E)[0], max_cycles=1, rtol=0.0), stopped


# chains of at most this many roots: each run of roots left on the gap is cut into
# chains this long from the root nearest zero (a chain of n roots has n (n + 1) / 2 lag
# functions, and the projection's cost grows with them; on HA145B m = 6 and 8, whole
# runs as chains reached points Ipopt could not confirm or higher ones)
CHAIN_MAX = 4
# fixed-root projection steps that fit E to the merged chains before the roots are free
CHAIN_START_STEPS = 100
# cap on the chained projection's steps (HA145B m = 4 to 8 converge in 40 to 210); a
# point at the cap is no optimum, and Ipopt crawls from one in the chained basis, so
# the diagonal point is certified instead
CHAIN_STEPS = 300


def _runs(pairs: np.ndarray, longest: int) -> np.ndarray:
    """``pairs`` (neighbours to chain) with each run of consecutive ones cut into chains
    of at most ``longest`` roots, from the root nearest zero."""
    out = np.asarray(pairs, dtype=bool).copy()
    n = 1
    for lv in range(out.size):
        n = n + 1 if out[lv] else 1
        if n > longest:
            out[lv], n = False, 1
    return out


def _at_gap(R, gap: float, rtol: float = 1e-6) -> np.ndarray:
    """Neighbours ``l, l + 1`` of sorted roots that sit on the minimum relative gap."""
    R = np.asarray(R, dtype=float)
    return np.abs(R[1:] - (1 + gap) * R[:-1]) <= rtol * np.abs(R[1:])


def _free_projection(data, table, W, ws, max_iter, free):
    """The free-root projection: with a diagonal R at the minimum gap (a safeguard);
    where roots end on that gap (but not every root in one gap chain), each run of them
    cut into chains of at most :data:`CHAIN_MAX` roots, each merged into one Jordan
    block (chained roots at their geometric mean, :class:`~msopt.fit.lags.LagBasis`),
    E fitted there at fixed roots and the projection continued with the chained roots
    free to part again or stay together (no gap between them). The chained point is
    kept where it lowers eps_t and its projection converges within
    :data:`CHAIN_STEPS`. Returns the points (the chained one first, then the diagonal one),
    each with whether its projection stopped before its cap and its chains."""
    lo, hi, gap = free
    pt, stopped = _projected_diagonal(data, table, W, ws, max_iter, free)
    m = pt.R.size
    none = np.zeros(max(m - 1, 0), dtype=bool)
    on_gap = _at_gap(pt.R, gap) if m > 1 else none
    diagonal = [(pt, stopped, none)]
    if not on_gap.any() or on_gap.all():
        # every root pressed into one gap chain (the fighter, the transport): its chains
        # press against each other at the gap between them and the chained projection
        # crawls (README "Roots that coalesce"), so the diagonal optimum is kept
        return diagonal
    ch = _runs(on_gap, CHAIN_MAX)
    basis, D, E = LagBasis(pt.R), pt.D, pt.E
    for lv in np.flatnonzero(ch):  # the same approximation with the runs chained
        basis, T = basis.with_chain(int(lv))
        E, D = T @ E, np.linalg.solve(T.T, D.T).T
    D, E = balance(basis, D, E)
    R = pt.R.copy()
    for c in np.unique(basis.chain):  # each run merged at its geometric mean
        idx = np.flatnonzero(basis.chain == c)
        R[idx] = -np.exp(np.mean(np.log(-pt.R[idx])))
    try:
        _, E, _, _, _, _ = refine_lags(build_term_system(data, table, W, LagBasis(R, ch)), E,
                                       max_iter=min(max_iter, CHAIN_START_STEPS))
        cap = min(max_iter, CHAIN_STEPS)
        D, E, R, eps, steps, ch = refine_lags_and_roots(
            data, table, W, R, E, bounds=(lo, hi), gap=gap, max_iter=cap, chained=ch)
    except ValueError as exc:
        log.info("chained projection cannot start (%s)", exc)
        return diagonal
    log.info("chained projection: %d steps, eps %.6g -> %.6g", steps, pt.eps_total, eps)
    if not eps < pt.eps_total or steps >= cap:
        return diagonal
    basis = LagBasis(R, ch)
    D, E = balance(basis, D, E)
    A0, A1, A2, eps = projected_coefficients(data, table, W, basis, D, E)
    return [(_Point(D, E, R, A0, A1, A2, eps), True, ch.copy()),
            *diagonal]


def _projected_constrained(data, table, W, ws, max_iter, free, rc):
    """:func:`_projected` with linear extra constraints, met exactly at every step: the
    projection without them first, then its optimum continued into the constraints (a
    preserving fit is the free fit moved to the nearest point that keeps the flutter
    points; a continuation from the ALS point reaches lower optima on some tables and
    higher ones on others at several times the cost, so seeded starts are the way to
    search; README "Flutter-preserving fits" has the figures). The ALS point, which does
    not meet the constraints, is returned when the continuation cannot start (e.g. more
    exact constraints on a row than lag states)."""
    free_ws, _ = _projected_diagonal(data, table, W, ws, max_iter, free)
    a = _constrained_from(data, table, W, free_ws.R, free_ws.E, free, rc, max_iter)
    if a is None:
        return ws, False
    return a[0], a[1]


def _constrained_from(data, table, W, R, E, free, rc, max_iter, rounds=8):
    """The constrained projection from (R, E): equalities exact, inequalities by an
    active set (a violated one is held at its bound and the projection run again from
    the point reached, at most ``rounds`` times). Returns the point, whether the last
    run stopped before its cap with every inequality met, and the steps taken; None
    when it cannot start."""
    steps_all = 0
    for _ in range(rounds):
        try:
            if free is None:
                D, E, R, eps, steps, _ = refine_lags(build_term_system(data, table, W, R), E,
                                                     max_iter=max_iter, constraints=rc)
            else:
                D, E, R, eps, steps, _ = refine_lags_and_roots(
                    data, table, W, R, E, bounds=free[:2], gap=free[2], max_iter=max_iter,
                    constraints=rc)
        except ValueError:
            return None
        steps_all += steps
        D, E = _rebalance(D, E)
        A0, A1, A2, eps = projected_coefficients(data, table, W, R, D, E, rc)
        vals = rc.values(A0, A1, A2, D, E, R)
        new = (rc.violation(vals) > 1e-9 * _q_max(data)) & ~rc.in_force
        point = _Point(D, E, R, A0, A1, A2, eps)
        if not new.any():
            return point, steps < max_iter, steps_all
        rc = rc.with_active(np.where(new, np.where(vals > rc.upper, 1, -1), rc.active))
    return point, False, steps_all


def _polish(builder, data, table, W, x):
    """The point with Ipopt's D, E, R (balanced gauge) and the coefficients A0-A2 of the
    term-by-term least squares that meet the table constraints exactly; its eps_t."""
    D, E, R, *_ = builder.unpack(x)
    if builder.chained.any():
        if not np.all(R[1:][builder.chained] <= R[:-1][builder.chained]) or (R >= 0).any():
            return x, np.inf  # Ipopt's point breaks the chains' order: nothing to polish
        basis = LagBasis(R, builder.chained)
        D, E = balance(basis, D, E)
        sysR = build_term_system(data, table, W, basis)
        v = basis.lag_coefficients(D, E)
    else:
        D, E = _rebalance(D, E)
        sysR = build_term_system(data, table, W, R)
        v = D[:, None, :] * E.T[None, :, :]
    a = sysR.coefficients(v)
    return builder.pack(D, E, R, a[..., 0], a[..., 1], a[..., 2]), sysR.eps_total(v)


def _better(a: _Candidate, b: _Candidate) -> bool:
    """Feasible beats infeasible; then lower eps_t (among infeasible ones, the smaller
    largest violation)."""
    if a.feasible != b.feasible:
        return a.feasible
    if a.feasible:
        return a.eps_total < b.eps_total
    return a.violation < b.violation
