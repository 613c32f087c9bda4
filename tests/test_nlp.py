"""Joint CasADi/Ipopt fit (design section 7)."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import exact_model, table_of

import problems
from msopt import AeroData, Constraints
from msopt.fit import (
    A2Bound,
    Custom,
    FitResult,
    MatchAt,
    NLPSettings,
    RootBounds,
    SlopeAtZero,
    fit_als,
    fit_nlp,
)
from problems.typical_section import theodorsen

# HA145B, normalized, k = 0 (1e-6) / kf = kg = 1, roots -geomspace(0.05, 1, 6): the true
# fixed-root optimum, from ALS run to a standstill (about 10,000 cycles; see test_als.py)
HA145B_M6_FIXED = 0.149885


def rel_tol(data, tol):
    return tol * max(1.0, float(np.abs(data.Q).max()))


def test_free_roots_recover_exact_model_from_perturbed_roots():
    M = exact_model()
    d = table_of(M)
    start = M["R"] * np.array([1.2, 0.8, 1.2])  # each root off by 20 %
    res = fit_nlp(d, roots=start, free_roots=True)
    assert res.success, res.message
    assert res.eps_total < 1e-8
    np.testing.assert_allclose(res.roots, M["R"], rtol=1e-6)
    assert res.max_constraint_violation < 1e-10


@pytest.mark.parametrize("name, m", [("typical_section", 3), ("typical_section_flap", 4),
                                     ("ha145b", 4)])
def test_fixed_roots_reach_als_optimum_or_lower(name, m):
    p = problems.load(name)
    als = fit_als(p.aero, lags=m, constraints=p.constraints, max_cycles=20000, rtol=1e-12)
    nlp = fit_nlp(p.aero, lags=m, constraints=p.constraints)
    assert nlp.success, nlp.message
    assert nlp.eps_total <= als.eps_total * (1 + 1e-6)
    assert nlp.max_constraint_violation <= rel_tol(p.aero, 1e-8)
    np.testing.assert_allclose(nlp.roots, als.roots)


def test_fixed_roots_leave_the_als_plateau_on_ha145b():
    """The ALS sits near eps_t = 0.1539 for thousands of cycles at m = 6; the NLP from
    a 300-cycle warm start (still on the plateau) finds the fixed-root optimum."""
    from msopt.fit import default_D

    p = problems.load("ha145b")
    r6 = -np.geomspace(0.05, 1.0, 6)
    ws = fit_als(p.aero, roots=r6, constraints=p.constraints, D0=default_D(10, 6),
                 max_cycles=300, rtol=1e-10)  # the paper's initial D: its basin holds the
    assert ws.status == "cycle cap"  # optimum below
    res = fit_nlp(p.aero, roots=r6, constraints=p.constraints, warm_start=ws,
                  settings=NLPSettings(varpro_max_iter=0))
    assert res.success, res.message
    assert res.warm_start_eps > 0.1538
    assert res.eps_total == pytest.approx(HA145B_M6_FIXED, abs=2e-6)
    assert res.max_constraint_violation <= rel_tol(p.aero, 1e-8)
    fast = fit_nlp(p.aero, roots=r6, constraints=p.constraints, warm_start=ws)  # projected
    assert fast.success and fast.warm_start_eps < 0.1538 and fast.nit < res.nit
    assert fast.eps_total == pytest.approx(HA145B_M6_FIXED, abs=2e-6)


def test_free_roots_ha145b_beat_fixed_by_a_quarter():
    p = problems.load("ha145b")
    res = fit_nlp(p.aero, roots=-np.geomspace(0.05, 1.0, 6), constraints=p.constraints,
                  free_roots=True)
    print(f"HA145B m=6 free roots: eps_t {res.eps_total:.5f}, roots {np.round(res.roots, 4)}, "
          f"{res.ipopt['iterations']} Ipopt iterations, {res.time_s:.2f} s")
    assert res.solver_status == "Solve_Succeeded" and res.success
    assert res.eps_total <= 0.75 * HA145B_M6_FIXED
    assert np.all(res.roots < 0) and np.all(np.diff(res.roots) <= 0)
    lo, hi = -2.0, -1e-5  # default bounds: [-2 k_max, -0.01 k_min]
    assert res.roots.min() >= lo - 1e-8 and res.roots.max() <= hi
    # the default gap with the projection, 0.35, held to round-off between roots not
    # chained; chained ones (which may meet) only in order
    assert res.min_gap == 0.35
    ratio = np.where(res.chained, 1.0, 1.35 * (1 - 1e-12))
    assert np.all(res.roots[1:] <= ratio * res.roots[:-1])


def test_typical_section_two_free_roots_and_theodorsen_beats_jones():
    p = problems.load("typical_section")
    res = fit_nlp(p.aero, lags=2, free_roots=True)
    print(f"typical section m=2 free roots: {res.roots}, eps_t {res.eps_total:.5f}")
    assert res.success and res.eps_total < fit_als(p.aero, lags=2).eps_total
    k = np.r_[0.0, np.geomspace(0.01, 2.0, 30)]
    d = AeroData(k, theodorsen(k)[:, None, None], b=1.0)
    fit = fit_nlp(d, roots=[-0.0455, -0.3], free_roots=True, weighting="none",
                  constraints=Constraints(a2_zero=True))
    kk = np.linspace(0.0, 2.0, 4001)
    s = 1j * kk
    jones = 1 - 0.165 * s / (s + 0.0455) - 0.335 * s / (s + 0.3)
    e_fit = np.abs(fit.evaluate(kk)[:, 0, 0] - theodorsen(kk)).max()
    e_jones = np.abs(jones - theodorsen(kk)).max()
    print(f"C(k) with 2 free roots {fit.roots}: max error {e_fit:.5f} (Jones {e_jones:.5f})")
    assert fit.success and e_fit < e_jones


def test_multistart_is_deterministic_and_reports_every_start():
    p = problems.load("typical_section")
    a = fit_nlp(p.aero, lags=3, free_roots=True, starts=3, seed=4)
    b = fit_nlp(p.aero, lags=3, free_roots=True, starts=3, seed=4)
    assert len(a.starts) == 3
    assert [s["initial_roots"] for s in a.starts] == [s["initial_roots"] for s in b.starts]
    np.testing.assert_array_equal(a.roots, b.roots)
    assert a.eps_total == pytest.approx(min(s["eps_total"] for s in a.starts if s["success"]),
                                        rel=1e-12)
    for s in a.starts:
        assert {"initial_roots", "warm_start_eps", "eps_total", "roots", "status",
                "iterations", "time_s"} <= set(s)


def test_capped_physical_weighted_run_is_reproducible():
    """A physically weighted free-root fit stopped at its iteration cap gives the same
    numbers, to the last bit, in a fresh process (no time limit decides where it stops).
    From the ALS warm start: from the projected one Ipopt converges in 4 iterations."""
    code = ("import warnings; warnings.simplefilter('ignore'); import msopt, problems\n"
            "from msopt.fit import NLPSettings\n"
            "from msopt.weights import PhysicalWeighting\n"
            "h = problems.load('ha145b')\n"
            "pw = PhysicalWeighting(h.structure, rho=h.rho, V=9000.0)\n"
            "r = msopt.fit_nlp(h.aero, lags=4, constraints=h.constraints, weighting=pw,\n"
            "                  free_roots=True,\n"
            "                  settings=NLPSettings(max_iter=20, varpro_max_iter=0))\n"
            "print(r.solver_status, r.nit, r.eps_total.hex(), r.D.tobytes().hex())\n")
    root = Path(__file__).resolve().parents[1]
    runs = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           cwd=root, timeout=300) for _ in range(2)]
    for r in runs:
        assert r.returncode == 0, r.stderr
    assert runs[0].stdout.split()[:2] == ["Maximum_Iterations_Exceeded", "20"]
    assert runs[0].stdout == runs[1].stdout


def test_never_worse_than_warm_start():
    p = problems.load("ha145b")
    with pytest.warns(RuntimeWarning, match="Ipopt status Maximum_Iterations_Exceeded"):
        res = fit_nlp(p.aero, lags=6, constraints=p.constraints,
                      settings=NLPSettings(max_iter=2, warm_start_cycles=50, varpro_max_iter=0))
    assert not res.success
    assert res.eps_total <= res.warm_start_eps * (1 + 1e-12)
    assert res.max_constraint_violation <= rel_tol(p.aero, 1e-8)


# ---- custom constraints -------------------------------------------------------------

@pytest.fixture(scope="module")
def section():
    return problems.load("typical_section").aero


def test_match_at_untabulated_k(section):
    res = fit_nlp(section, lags=3, extra=[MatchAt(k=0.35, terms=[(0, 0)], value=-1.0 + 2.0j)])
    assert res.success
    assert complex(res.evaluate([0.35])[0, 0, 0]) == pytest.approx(-1.0 + 2.0j, abs=1e-9)
    assert res.extra_violations["MatchAt(k=0.35, both)"] < 1e-9


def test_match_at_tabulated_k_uses_table_and_rejects_duplicates(section):
    res = fit_nlp(section, lags=3, extra=[MatchAt(k=0.5, columns=[1], part="imag")])
    assert res.success
    np.testing.assert_allclose(res.evaluate([0.5])[0, :, 1].imag, section.Q[6, :, 1].imag,
                               atol=1e-9)
    with pytest.raises(ValueError, match=r"duplicates the table constraint on term \(0, 0\)"):
        fit_nlp(section, lags=3, extra=[MatchAt(k=0.0, part="real")])
    with pytest.raises(ValueError, match=r"contradicts the table constraint"):
        fit_nlp(section, lags=3, extra=[MatchAt(k=0.0, terms=[(1, 1)], part="real", value=9.0)])
    with pytest.raises(ValueError, match=r"MatchAt\(k=0.33\) needs a value"):
        fit_nlp(section, lags=3, extra=[MatchAt(k=0.33)])


def test_slope_at_zero(section):
    """Default target: g(0) of g = Im Q/k = g0 + c k^2 ln k + d k^2 through the three
    lowest non-zero k (msopt.rigid.low_frequency), solved here independently."""
    res = fit_nlp(section, lags=3, extra=[SlopeAtZero(columns=[0])])
    assert res.success
    slope = res.A1 - res.D @ np.diag(1 / res.R) @ res.E
    k = section.k[1:4]
    g = section.Q[1:4, :, 0].imag / k[:, None]
    coef = np.linalg.solve(np.column_stack([np.ones(3), k**2 * np.log(k), k**2]), g)
    np.testing.assert_allclose(slope[:, 0], coef[0], atol=1e-9)
    res = fit_nlp(section, lags=3, extra=[SlopeAtZero(columns=[0], value=[[-11.0], [1.1]])])
    slope = res.A1 - res.D @ np.diag(1 / res.R) @ res.E
    np.testing.assert_allclose(slope[:, 0], [-11.0, 1.1], atol=1e-9)


def test_a2_bound(section):
    free = fit_nlp(section, lags=3)
    assert np.abs(free.A2).max() > 1.0
    res = fit_nlp(section, lags=3, extra=[A2Bound(1.0)])
    assert res.success
    assert np.abs(res.A2).max() <= 1.0 + 1e-6
    assert res.eps_total > free.eps_total


def test_root_bounds(section):
    res = fit_nlp(section, lags=3, free_roots=True, extra=[RootBounds(-1.0, -0.05)])
    assert res.success
    assert res.roots.min() >= -1.0 - 1e-7 and res.roots.max() <= -0.05 + 1e-7
    with pytest.raises(ValueError, match="RootBounds applies only with free_roots=True"):
        fit_nlp(section, lags=3, extra=[RootBounds(-1.0, -0.05)])


def test_user_callable(section):
    trace = Custom(lambda ap: ap.A2[0, 0] + ap.A2[1, 1], lower=-1.0, upper=1.0, name="trace")
    real_at = Custom(lambda ap: ap.Q(0.7)[0][1, 0], lower=0.5, upper=0.5, name="Re Q10(0.7i)")
    res = fit_nlp(section, lags=3, extra=[trace, real_at])
    assert res.success
    assert -1 - 1e-6 <= res.A2[0, 0] + res.A2[1, 1] <= 1 + 1e-6
    assert res.evaluate([0.7])[0, 1, 0].real == pytest.approx(0.5, abs=1e-9)
    assert set(res.extra_violations) == {"trace", "Re Q10(0.7i)"}


def test_infeasible_constraints_fail_cleanly(section):
    bad = [MatchAt(k=0.35, terms=[(0, 0)], part="real", value=1.0),
           Custom(lambda ap: ap.Q(0.35)[0][0, 0], lower=2.0, upper=3.0, name="clash")]
    with pytest.warns(RuntimeWarning, match="no feasible point"):
        res = fit_nlp(section, lags=3, extra=bad)
    assert not res.success
    assert "infeasible" in res.message.lower()
    # the targets 1.0 and [2, 3] are 1.0 apart: the violations share that gap
    assert sum(res.extra_violations.values()) == pytest.approx(1.0, abs=1e-3)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"free_roots": True, "root_bounds": (-1.0, 0.5)}, r"lo < hi < 0"),
        ({"free_roots": True, "root_bounds": (-0.1, -1.0)}, r"lo < hi < 0"),
        ({"starts": 3}, r"starts > 1 needs free_roots=True"),
        ({"lags": 40}, r"fewer weighted data equations .* too many roots"),
    ],
)
def test_bad_nlp_input(section, kwargs, match):
    args = {"lags": 3}
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        fit_nlp(section, **args)


def test_custom_callable_errors(section):
    with pytest.raises(ValueError, match=r"custom constraint 'boom' failed"):
        fit_nlp(section, lags=2, extra=[Custom(lambda ap: 1 / 0, name="boom")])
    with pytest.raises(ValueError, match=r"Custom 'custom': lower > upper \(1 > 0\)"):
        Custom(lambda ap: ap.A0[0, 0], lower=1, upper=0)


@pytest.mark.parametrize("make, message", [
    (lambda: MatchAt(k=0.3, part="rael"), "part must be 'real', 'imag' or 'both', got 'rael'"),
    (lambda: MatchAt(k=-1.0), "k must be a finite k >= 0, got -1.0"),
    (lambda: MatchAt(k=0.3, terms=[(0, 0)], columns=[1]), "not terms and columns"),
    (lambda: A2Bound(-5), r"bound must be >= 0 \(\|A2_ij\| <= bound\), got -5"),
    (lambda: A2Bound(float("nan")), "bound must be >= 0"),
    (lambda: RootBounds(-0.1, -2.0), "lower < upper < 0 .* lower = -0.1, upper = -2.0"),
    (lambda: RootBounds(-1.0, 0.5), "lower < upper < 0"),
    (lambda: SlopeAtZero(columns=[-1]), r"columns must be non-negative integers, got \[-1\]"),
    (lambda: SlopeAtZero(terms=[(0, 1, 2)]), "a \\(row, column\\) pair"),
    (lambda: Custom("A0", name="c"), "func must be callable"),
])
def test_constraints_are_checked_when_made(make, message):
    with pytest.raises(ValueError, match=message):
        make()


def test_warm_start_and_callback():
    p = problems.load("typical_section")
    als = fit_als(p.aero, lags=3)
    seen = []
    res = fit_nlp(p.aero, roots=als.roots, warm_start=als, settings=NLPSettings(varpro_max_iter=0),
                  callback=lambda i, n, rec: seen.append((i, n, rec["status"])))
    assert seen == [(0, 1, "Solve_Succeeded")]
    assert res.warm_start_eps == als.eps_total
    refined = fit_nlp(p.aero, roots=als.roots, warm_start=als)  # projected: never above it
    assert refined.warm_start_eps <= als.eps_total
    with pytest.raises(ValueError, match="warm_start must be a minimum-state fit"):
        fit_nlp(p.aero, roots=[-0.2, -0.5, -1.0], warm_start=als)


@pytest.mark.parametrize("free", [False, True], ids=["fixed-roots", "free-roots"])
@pytest.mark.parametrize("name", ["typical_section", "typical_section_flap", "ha145b",
                                  "fighter"])
def test_structured_hessian_equals_automatic_differentiation(name, free):
    """The block-assembled Hessian of the Lagrangian (msopt/fit/_hessian.py) equals
    CasADi's AD Hessian at a random point with random multipliers."""
    import casadi as ca

    from msopt.fit import nlp as nlp_mod
    from msopt.fit._common import prepare
    from msopt.fit._hessian import StructuredHessian

    p = problems.load(name)
    table, W, _ = prepare(p.aero, p.constraints, "normalized")
    roots = -np.geomspace(0.05, 1.0, 4) * p.aero.k[-1]
    b = nlp_mod._Builder(p.aero, table, W, 4, None if free else roots, (), NLPSettings(),
                         (-3.0 * p.aero.k[-1], -1e-3))
    H = StructuredHessian(b, 3.0)
    rng = np.random.default_rng(5)
    x, lam = rng.normal(size=b.n_x), rng.normal(size=b.g.shape[0])
    if free:
        x[b.slices["R"]] = roots
    lf, lg = ca.MX.sym("lf"), ca.MX.sym("lg", b.g.shape[0])
    lag = lf * b.obj_raw / 3.0 + ca.dot(lg, b.g_scaled)  # Ipopt sees the scaled g
    ad = ca.Function("h", [b.x, lf, lg], [ca.triu(ca.hessian(lag, b.x)[0])])
    Ha = np.array(ad(x, 0.7, lam).full())
    Hs = np.array(ca.DM(H(x, np.zeros(0), 0.7, lam)).full())
    assert np.abs(Hs - Ha).max() <= 1e-12 * np.abs(Ha).max()
    # and the solver gives the same fit with either
    a = fit_nlp(p.aero, roots=roots, constraints=p.constraints, free_roots=free)
    c = fit_nlp(p.aero, roots=roots, constraints=p.constraints, free_roots=free,
                settings=NLPSettings(hessian="ad"))
    assert a.eps_total == pytest.approx(c.eps_total, rel=1e-6)


@pytest.mark.parametrize("free", [False, True])
@pytest.mark.parametrize("curvature", [False, True])
def test_structured_gauss_newton_equals_automatic_differentiation(free, curvature):
    """hessian="gauss-newton": the block-assembled 2 J^T J (plus the constraints'
    curvature if asked) equals CasADi's, built from the symbolic Jacobian."""
    import casadi as ca

    from msopt.fit import nlp as nlp_mod
    from msopt.fit._common import prepare
    from msopt.fit._hessian import StructuredHessian

    p = problems.load("typical_section_flap")
    table, W, _ = prepare(p.aero, p.constraints, "normalized")
    roots = -np.geomspace(0.05, 1.0, 3) * p.aero.k[-1]
    s = NLPSettings(hessian="gauss-newton", gn_constraint_curvature=curvature)
    b = nlp_mod._Builder(p.aero, table, W, 3, None if free else roots, (), s,
                         (-3.0 * p.aero.k[-1], -1e-3))
    H = StructuredHessian(b, 2.0, gauss_newton=True, constraint_curvature=curvature)
    rng = np.random.default_rng(7)
    x, lam = rng.normal(size=b.n_x), rng.normal(size=b.g.shape[0])
    if free:
        x[b.slices["R"]] = roots
    Ha = np.array(ca.DM(b._gauss_newton(2.0)(x, np.zeros(0), 0.4, lam)).full())
    Hx = np.array(ca.DM(H(x, np.zeros(0), 0.4, lam)).full())
    assert np.abs(Hx - Ha).max() <= 1e-12 * np.abs(Ha).max()
    # in the scaled variables y = x / sigma both are diag(sigma) H diag(sigma)
    sig = np.exp2(rng.integers(-4, 5, size=b.n_x).astype(float))
    Hy = StructuredHessian(b, 2.0, gauss_newton=True, constraint_curvature=curvature,
                           scaled=True)
    Ha = np.array(ca.DM(b._gauss_newton(2.0, scaled=True)(x / sig, sig, 0.4, lam)).full())
    Hs = np.array(ca.DM(Hy(x / sig, sig, 0.4, lam)).full())
    assert np.abs(Hs - Ha).max() <= 1e-12 * np.abs(Ha).max()
    np.testing.assert_allclose(Hs, sig[:, None] * Hx * sig[None, :], rtol=1e-13, atol=0)


def test_root_activity_and_starts_inside_the_table():
    """Roots on a bound or on the minimum gap are reported; the random starts lie within
    the tabulated non-zero reduced frequencies (HA145B: 0.001 to 1, the 1e-6 point being
    k = 0)."""
    from msopt.fit import root_activity

    assert root_activity([-0.1, -0.15, -0.5, -2.0], -2.0, -1e-3, 0.5) == [
        "gap to next", "gap to previous", "free", "lower bound"]
    assert root_activity([-1e-3], -2.0, -1e-3, 0.5) == ["upper bound"]
    p = problems.load("ha145b")
    res = fit_nlp(p.aero, lags=6, constraints=p.constraints, free_roots=True, starts=4, seed=3)
    assert len(res.root_activity) == 6 and res.root_bounds == (-2.0, -1e-5)
    assert res.min_gap == 0.35  # the default with the projection
    for rec in res.starts[1:]:
        r = -np.asarray(rec["initial_roots"])
        assert r.min() >= 0.001 * (1 - 1e-12) and r.max() <= 1.0 * (1 + 1e-12)
        assert np.all(r[1:] >= 1.35 * r[:-1] * (1 - 1e-12))


def test_numbers_do_not_depend_on_the_blas_thread_count():
    """Ipopt's MUMPS runs on the OpenBLAS bundled with CasADi, which starts one thread
    per core; fits run it with one thread, so a machine with another number of cores
    gives the same numbers. Measured without this: the transport fit below, then from
    the ALS warm start and capped at 60 iterations, ended at different eps_t with 1 and 2
    threads (0x1.1295d3b6faac2p+1 against 0x1.1295d3a03d3a9p+1)."""
    from msopt.fit._common import _casadi_blas

    if _casadi_blas() is None:
        pytest.skip("CasADi's bundled OpenBLAS was not found")
    code = ("import warnings; warnings.simplefilter('ignore'); import msopt, problems\n"
            "from msopt.fit import NLPSettings\n"
            "p = problems.load('transport')\n"
            "r = msopt.fit_nlp(p.aero, lags=12, constraints=p.constraints, free_roots=True,\n"
            "                  settings=NLPSettings(max_iter=30, varpro_max_iter=0))\n"
            "print(r.solver_status, r.nit, r.eps_total.hex(), r.D.tobytes().hex())\n")
    root = Path(__file__).resolve().parents[1]
    out = []
    for threads in ("1", "2"):
        env = dict(os.environ, OPENBLAS_NUM_THREADS=threads, OMP_NUM_THREADS=threads)
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           cwd=root, timeout=300, env=env)
        assert r.returncode == 0, r.stderr
        out.append(r.stdout)
    assert out[0].split()[:2] == ["Maximum_Iterations_Exceeded", "30"]
    assert out[0] == out[1]


def test_fits_restore_the_blas_thread_count(blas_at_two_threads):
    blas = blas_at_two_threads
    seen = []
    fit_nlp(problems.load("fighter").aero, lags=2,
            callback=lambda i, n, rec: seen.append(blas.openblas_get_num_threads()))
    assert seen == [1]
    assert blas.openblas_get_num_threads() == 2
    fit_nlp(problems.load("fighter").aero, lags=2, settings=NLPSettings(blas_threads=0),
            callback=lambda i, n, rec: seen.append(blas.openblas_get_num_threads()))
    assert seen == [1, 2]
    with pytest.raises(ValueError, match="blas_threads must be an integer >= 0, got -1"):
        NLPSettings(blas_threads=-1)


def test_capped_runs_keep_their_progress_and_repeat_exactly():
    """A run stopped at the iteration cap returns its own point made feasible (not the
    warm start), and the same inputs give the same numbers."""
    p = problems.load("ha145b")
    s = NLPSettings(max_iter=60, varpro_max_iter=0)
    with pytest.warns(RuntimeWarning, match="not converged"):
        a = fit_nlp(p.aero, lags=8, constraints=p.constraints, free_roots=True, settings=s)
    with pytest.warns(RuntimeWarning, match="not converged"):
        b = fit_nlp(p.aero, lags=8, constraints=p.constraints, free_roots=True, settings=s)
    assert not a.success and a.solver_status == "Maximum_Iterations_Exceeded"
    assert a.eps_total < a.warm_start_eps and a.max_constraint_violation < 1e-9
    assert a.eps_total == b.eps_total and np.array_equal(a.roots, b.roots)


def test_variable_scale_makes_the_gauss_newton_diagonal_one():
    """sigma of the scaled variables: sigma_i^2 (2 J^T J / scale)_ii lies in [1/2, 2]
    (sigma is a power of two), with J the residual Jacobian of Eq. 30 from CasADi's AD,
    at a point with free roots (HA145B and the fighter's rigid-body columns)."""
    import casadi as ca

    from msopt.fit import nlp as nlp_mod
    from msopt.fit._common import prepare

    for name in ("ha145b", "fighter"):
        p = problems.load(name)
        table, W, _ = prepare(p.aero, p.constraints, "normalized")
        b = nlp_mod._Builder(p.aero, table, W, 4, None, (), NLPSettings(),
                             (-2.0 * p.aero.k[-1], -1e-3))
        rng = np.random.default_rng(2)
        x = rng.normal(size=b.n_x)
        x[b.slices["R"]] = -np.geomspace(0.05, 1.0, 4) * p.aero.k[-1]
        J = np.array(ca.Function("J", [b.x], [ca.jacobian(b.residual, b.x)])(x).full())
        h = 2.0 * np.sum(J**2, axis=0) / 3.0
        sigma = b.variable_scale(x, 3.0)
        on = h > 0
        assert np.all(np.log2(sigma) == np.round(np.log2(sigma)))
        assert np.all(sigma[~on] == 1.0)
        t = sigma[on] ** 2 * h[on]
        assert t.min() >= 0.5 * (1 - 1e-12) and t.max() <= 2.0 * (1 + 1e-12)


def test_ipopt_confirms_a_projected_optimum_with_close_roots():
    """Fighter m = 12, free roots with gap 0.35: every root ends on the gap chain from
    -2 k_max, where the partial-fraction terms cancel (sum |D_ip E_pj| about 1400 times
    max |Q|). Started at the projection's optimum, Ipopt in the Jacobi-scaled variables
    and without pushing the start off its active constraints ends Solve_Succeeded in a
    few iterations at the same eps_t; in the unscaled variables the round-off of the
    root slopes kept its dual infeasibility at 2e-8 to 7e-8, above the 1e-9 tolerance
    (Solved_To_Acceptable_Level after 128 iterations)."""
    p = problems.load("fighter")
    res = fit_nlp(p.aero, lags=12, constraints=p.constraints, free_roots=True,
                  settings=NLPSettings(min_gap=0.35, varpro_max_iter=1000))
    assert res.success and res.solver_status == "Solve_Succeeded" and res.nit <= 10
    assert res.eps_total == pytest.approx(0.020516, abs=2e-6)
    assert res.eps_total <= res.warm_start_eps * (1 + 1e-9)
    assert all(a != "free" for a in res.root_activity)
    np.testing.assert_allclose(res.R, -5.0 / 1.35 ** np.arange(11, -1, -1), rtol=1e-8)


def test_default_gap_is_closer_where_the_projection_runs(tmp_path):
    """min_gap None: 0.35 with the variable projection (with or without extra
    constraints, which it meets), 0.5 for Ipopt from ALS alone (varpro_max_iter = 0); a
    given gap is used as is; the result records the gap and the roots keep it (between
    roots not chained: chained ones may meet)."""
    p = problems.load("ha145b")
    kw = dict(lags=4, constraints=p.constraints, free_roots=True)
    cases = [(NLPSettings(), (), 0.35), (NLPSettings(varpro_max_iter=0), (), 0.5),
             (NLPSettings(), (A2Bound(10.0, rows=[0]),), 0.35),
             (NLPSettings(min_gap=0.8), (), 0.8)]
    for settings, extra, gap in cases:
        res = fit_nlp(p.aero, settings=settings, extra=extra, **kw)
        assert res.min_gap == gap
        ratio = np.where(res.chained, 1.0, (1 + gap) * (1 - 1e-12))
        assert np.all(res.roots[1:] <= ratio * res.roots[:-1])
    assert fit_nlp(p.aero, lags=4, constraints=p.constraints).get("min_gap") is None
    res.save(tmp_path / "fit.npz")  # the gap is kept by save / load
    assert FitResult.load(tmp_path / "fit.npz").min_gap == 0.8
