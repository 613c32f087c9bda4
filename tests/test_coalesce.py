"""Free roots that coalesce: the NLP on a chained R (its objective against the fit written
out from the resolvent of the bidiagonal R, independently of the lag-function code), the
balanced gauge of a chain (an invariant: the approximation unchanged, the matrices of the
gauge commuting with R), and a free fit whose roots meet reporting it."""

import warnings
from dataclasses import replace

import numpy as np

import problems
from msopt.fit import NLPSettings, fit_als, fit_nlp, root_activity
from msopt.fit._common import prepare
from msopt.fit.lags import LagBasis, balance, commutant_basis, gauge_conditions
from msopt.fit.nlp import _Builder, default_root_bounds
from msopt.fit.varpro import refine_lags_and_roots

R6 = np.array([-0.1, -0.3, -0.35, -0.35, -1.2, -2.0])  # a Jordan pair inside a chain
CH6 = np.array([False, True, True, False, True])


def _bidiagonal(r, ch):
    """R written out: the roots, sqrt(r_l r_l+1) above chained neighbours."""
    R = np.diag(r)
    for lv in np.flatnonzero(ch):
        R[lv, lv + 1] = np.sqrt(r[lv] * r[lv + 1])
    return R


def _weighted_error(data, W, A0, A1, A2, D, E, R):
    """Eq. 30 squared with Q~(s) = A0 + A1 s + A2 s^2 + D s (sI - R)^-1 E, s = ik."""
    f = 0.0
    for ell, k in enumerate(data.k):
        s = 1j * k
        Qt = A0 + A1 * s + A2 * s**2 + D @ (s * np.linalg.inv(s * np.eye(R.shape[0]) - R)) @ E
        f += np.sum((W[ell] * np.abs(Qt - data.Q[ell])) ** 2)
    return f


def test_chained_nlp_objective_is_the_fit_of_the_bidiagonal_resolvent():
    p = problems.load("ha145b")
    table, W, _ = prepare(p.aero, p.constraints, "normalized")
    lo, hi = default_root_bounds(p.aero, table)
    st = replace(NLPSettings(), min_gap=0.35)
    b = _Builder(p.aero, table, W, 6, None, (), st, (lo, hi), chained=CH6)
    assert not b.structured  # chained roots: CasADi's exact Hessian
    rng = np.random.default_rng(7)
    n_r, n_c = p.aero.n_rows, p.aero.n_cols
    for trial in range(3):
        r = np.sort(R6 * np.exp(0.1 * rng.standard_normal(6) * (trial > 0)))[::-1]
        r[3] = r[2] if trial < 2 else r[3]  # coalesced or apart
        D, E = rng.standard_normal((n_r, 6)), rng.standard_normal((6, n_c))
        A = [rng.standard_normal((n_r, n_c)) for _ in range(3)]
        x = b.pack(D, E, r, *A)
        ref = _weighted_error(p.aero, W, *A, D, E, _bidiagonal(r, CH6))
        assert abs(float(b.obj_fun(x)) - ref) <= 1e-12 * ref
        # order rows: no gap between chained roots, the minimum gap elsewhere
        g = np.asarray(b.g_fun(x, np.zeros(0))).ravel()
        start = np.cumsum([0] + b.block_sizes)
        k = [i for i, blk in enumerate(b.blocks) if blk[3] == "root order"][0]
        order = g[start[k]:start[k + 1]]
        ratio = np.where(CH6, 1.0, 1.35)
        np.testing.assert_allclose(order, ratio * r[:-1] - r[1:], atol=1e-15)
        # the gauge rows vanish in the balanced gauge, which leaves Q~ unchanged
        basis = LagBasis(r, CH6)
        Db, Eb = balance(basis, D, E)
        kg = [i for i, blk in enumerate(b.blocks) if blk[3] == "gauge"][0]
        gb = np.asarray(b.g_fun(b.pack(Db, Eb, r, *A), np.zeros(0))).ravel()
        size = np.sum(D**2) + np.sum(E**2)
        assert np.abs(gb[start[kg]:start[kg + 1]]).max() <= 1e-12 * size
        np.testing.assert_allclose(gauge_conditions(basis, Db, Eb), 0.0, atol=1e-12 * size)
        ref_b = _weighted_error(p.aero, W, *A, Db, Eb, _bidiagonal(r, CH6))
        assert abs(ref_b - ref) <= 1e-10 * ref


def test_gauge_matrices_commute_with_the_chain():
    r = np.array([-0.3, -0.35, -0.35, -0.9])
    c = np.sqrt(r[:-1] * r[1:])
    R = _bidiagonal(r, np.ones(3, dtype=bool))
    G = np.asarray(commutant_basis(r, c), dtype=float)
    assert np.allclose(G[0], np.eye(4), atol=0)
    for Gk in G:
        assert np.abs(Gk @ R - R @ Gk).max() <= 1e-14
    # independent: they span the polynomials in R (rank 4 as vectors)
    assert np.linalg.matrix_rank(G.reshape(4, -1)) == 4


def test_root_activity_names_chains():
    r = [-0.1, -0.5, -0.5, -1.0, -1.35]
    act = root_activity(r, -1.35, -0.01, 0.35, chained=[False, True, True, False])
    assert act == ["free", "coalesced with next", "coalesced with previous + chained to next",
                   "chained to previous + gap to next", "lower bound + gap to previous"]


def test_free_fit_whose_roots_meet_reports_the_jordan_block():
    """HA145B, m = 4: three roots left on the minimum gap at the diagonal optimum merge
    into one chain and meet on the lower bound -2 k_max; Ipopt confirms the point in the
    chained basis. Its eps_t is that of the bidiagonal resolvent written out here, and
    below the diagonal optimum at the gap (the projection run directly)."""
    p = problems.load("ha145b")
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        r = fit_nlp(p.aero, lags=4, constraints=p.constraints, free_roots=True)
    assert r.success and r.solver_status == "Solve_Succeeded"
    lo = -2.0 * p.aero.k[-1]
    np.testing.assert_array_equal(r.chained, [False, True, True])
    assert np.allclose(r.R[1:], lo, rtol=1e-9, atol=0)
    assert r.root_activity[1:] == ["lower bound + coalesced with next",
                                   "lower bound + coalesced with previous + coalesced with next",
                                   "lower bound + coalesced with previous"]
    assert r.min_gap == 0.35
    table, W, _ = prepare(p.aero, p.constraints, "normalized")
    f = _weighted_error(p.aero, W, r.A0, r.A1, r.A2, r.D, r.E, _bidiagonal(r.R, r.chained))
    assert abs(np.sqrt(f) - r.eps_total) <= 1e-9 * r.eps_total
    ws = fit_als(p.aero, roots=r.starts[0].initial_roots, constraints=table, weighting=W,
                 max_cycles=300, rtol=1e-10)
    diag = refine_lags_and_roots(p.aero, table, W, ws.R, ws.E, bounds=(lo, r.root_bounds[1]),
                                 gap=0.35, max_iter=1000)
    assert r.eps_total < 0.999 * diag.eps
