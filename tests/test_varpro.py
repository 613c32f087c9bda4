"""Variable projection of the fixed-root fit (msopt.fit.varpro)."""

import numpy as np
import pytest
from conftest import exact_model, table_of

import problems
from msopt.fit import NLPSettings, default_root_bounds, fit_als, fit_nlp
from msopt.fit._common import prepare
from msopt.fit._terms import build_term_system
from msopt.fit.als import lag_products
from msopt.fit.nlp import initial_free_roots
from msopt.fit.varpro import refine_lags, refine_lags_and_roots


def test_recovers_an_exact_model_from_a_perturbed_E():
    """A table made by a known minimum-state model: from E off by 30 % the projected
    problem goes to the exact fit (eps_t at round-off), and D * E is the model's."""
    M = exact_model()
    d = table_of(M)
    table, W, _ = prepare(d, None, "none")
    sysR = build_term_system(d, table, W, M["R"])
    rng = np.random.default_rng(1)
    E0 = M["E"] * (1 + 0.3 * rng.normal(size=M["E"].shape))
    start = sysR.eps_total(lag_products(M["D"], E0))
    D, E, _, eps, steps, _ = refine_lags(sysR, E0)
    assert start > 1e-2 and eps < 1e-9 and steps > 0
    assert eps == pytest.approx(sysR.eps_total(lag_products(D, E)), abs=1e-12)
    np.testing.assert_allclose(lag_products(D, E), lag_products(M["D"], M["E"]), atol=1e-8)


def test_reaches_the_fixed_root_optimum_that_als_crawls_to():
    """Fighter, m = 12 fixed roots on the 1.5 chain from -2 k_max: 300 ALS cycles stop at
    0.0524, the projection reaches the optimum the joint NLP (Ipopt on D, E, A) reaches
    from ALS without it, 0.038328, and Ipopt started there stops within a few iterations."""
    p = problems.load("fighter")
    R = -5.0 / (1.5 * (1 + 1e-9)) ** np.arange(12)
    ws = fit_als(p.aero, roots=R, constraints=p.constraints, max_cycles=300, rtol=1e-10)
    table, W, _ = prepare(p.aero, p.constraints, "normalized")
    D, E, _, eps, _, _ = refine_lags(build_term_system(p.aero, table, W, ws.R), ws.E)
    assert ws.eps_total > 0.052 and eps == pytest.approx(0.038328, abs=2e-6)
    plain = fit_nlp(p.aero, roots=R, constraints=p.constraints,
                    settings=NLPSettings(varpro_max_iter=0))  # no projection
    assert plain.success and plain.eps_total == pytest.approx(eps, abs=2e-6)
    assert plain.nit > 500
    fast = fit_nlp(p.aero, roots=R, constraints=p.constraints,
                   settings=NLPSettings(varpro_max_iter=200))
    assert fast.success and fast.nit <= 10
    assert fast.eps_total == pytest.approx(plain.eps_total, abs=2e-6)


def test_bad_settings_and_start():
    with pytest.raises(ValueError, match="varpro_max_iter must be an integer >= 0, got -1"):
        NLPSettings(varpro_max_iter=-1)
    M = exact_model()
    d = table_of(M)
    table, W, _ = prepare(d, None, "none")
    E0 = M["E"].copy()
    E0[1] = 0.0
    with pytest.raises(ValueError, match="starting E makes a row of D undetermined"):
        refine_lags(build_term_system(d, table, W, M["R"]), E0)


def test_problem_file_key_reaches_the_fit():
    """``[fit] varpro_max_iter`` (also the ``--varpro-max-iter`` flag: one FitSpec field)
    gives the projected warm start: the fixed-root fighter fit of the test above."""
    from msopt.spec import FitSpec, run_fit

    p = problems.load("fighter")
    R = -5.0 / (1.5 * (1 + 1e-9)) ** np.arange(12)
    spec = FitSpec.from_table({"roots": [float(r) for r in R], "free_roots": False,
                               "varpro_max_iter": 200})
    assert spec.nlp_settings().varpro_max_iter == 200
    res = run_fit(p, spec)
    assert res.success and res.nit <= 10
    assert res.eps_total == pytest.approx(0.038328, abs=2e-6)


def test_recovers_an_exact_model_from_perturbed_roots_and_E():
    """A table made by a known minimum-state model (roots -0.2, -0.7, -1.5): from roots
    off by 15-25 % and E off by 30 %, projection over E and the roots recovers the roots
    and the products D * E, with eps_t at round-off."""
    M = exact_model()
    d = table_of(M)
    table, W, _ = prepare(d, None, "none")
    rng = np.random.default_rng(2)
    E0 = M["E"] * (1 + 0.3 * rng.normal(size=M["E"].shape))
    R0 = M["R"] * np.array([1.25, 0.85, 1.2])
    D, E, R, eps, steps, _ = refine_lags_and_roots(d, table, W, R0, E0, bounds=(-4.0, -0.01),
                                                gap=0.2, max_iter=500)
    assert eps < 1e-9 and steps > 0
    np.testing.assert_allclose(R, M["R"], rtol=1e-8)
    np.testing.assert_allclose(lag_products(D, E), lag_products(M["D"], M["E"]), atol=1e-7)
    assert eps == pytest.approx(build_term_system(d, table, W, R).eps_total(
        lag_products(D, E)), abs=1e-12)


def test_root_derivative_of_the_reduced_system_matches_finite_differences():
    """dPsi / du (u = log(-r)) of the reduced term system (rigid-body slope constraints
    included) against central differences; b does not depend on the roots."""
    p = problems.load("transport")
    table, W, _ = prepare(p.aero, p.constraints, "normalized")
    assert table.slope_set.any()
    R = -np.geomspace(0.05, 1.5, 5)
    s = build_term_system(p.aero, table, W, R, derivative=True)
    h = 1e-6
    up = build_term_system(p.aero, table, W, R * np.exp(h))
    dn = build_term_system(p.aero, table, W, R * np.exp(-h))
    fd = (up.Psi - dn.Psi) / (2 * h)
    assert np.abs(fd - s.dPsi).max() <= 1e-8 * np.abs(s.dPsi).max()
    np.testing.assert_array_equal(up.b, s.b)


def test_projection_onto_the_feasible_roots_is_the_constrained_least_squares_point():
    """_RootSet.project against SLSQP on the same problem (bounds and the minimum gap in
    log(-r)): the same point, feasible, and a feasible point is left where it is."""
    from scipy.optimize import minimize

    from msopt.fit.varpro import _RootSet

    rs = _RootSet(5, -4.0, -0.02, 0.5)
    rng = np.random.default_rng(3)
    for _ in range(20):
        u = rng.uniform(-5.0, 2.5, 5)
        got = rs.project(u)
        assert np.all(rs.C @ got - rs.d >= -1e-12)
        ref = minimize(lambda x, u=u: np.sum((x - u) ** 2), rs.project(np.sort(u)),
                       jac=lambda x, u=u: 2 * (x - u), method="SLSQP", options={"ftol": 1e-14},
                       constraints={"type": "ineq", "fun": lambda x: rs.C @ x - rs.d,
                                    "jac": lambda x: rs.C})
        np.testing.assert_allclose(got, ref.x, atol=1e-6)
        np.testing.assert_array_equal(rs.project(got), got)


def test_free_root_projection_on_the_fighter_ends_on_the_gap_chain_at_the_joint_optimum():
    """Fighter m = 12, free roots, gap 0.5: the projection over E and the roots reaches the
    joint NLP's optimum (0.038328, every root on the gap chain from -2 k_max, which is
    also the fixed-root case above) from the default start's ALS warm start."""
    p = problems.load("fighter")
    table, W, _ = prepare(p.aero, p.constraints, "normalized")
    lo, hi = default_root_bounds(p.aero, table)
    R0 = initial_free_roots(p.aero, 12, lo, hi, 0.5)
    ws = fit_als(p.aero, roots=R0, constraints=table, weighting=W, max_cycles=300, rtol=1e-10)
    D, E, R, eps, _, _ = refine_lags_and_roots(p.aero, table, W, ws.R, ws.E, bounds=(lo, hi),
                                            gap=0.5, max_iter=400)
    assert ws.eps_total > 0.05 and eps == pytest.approx(0.038328, abs=2e-6)
    # on the chain to the active-set tolerance (1e-9 in log(-r) per gap, 11 gaps)
    np.testing.assert_allclose(R, -5.0 / 1.5 ** np.arange(11, -1, -1), rtol=1.1e-8)


@pytest.mark.parametrize("kw, message", [
    ({"bounds": (-0.1, -4.0)}, r"bounds must satisfy lo < hi < 0, got \(-0.1, -4\)"),
    ({"R": [-0.2, -0.25, -1.5]}, "are not inside the bounds"),
    ({"R": [-0.2, -0.7, -5.0]}, "are not inside the bounds"),
    ({"E": np.ones((2, 6))}, r"E has shape \(2, 6\), expected \(3, 6\)"),
    ({"gap": -0.1}, "gap must be >= 0"),
])
def test_free_root_projection_names_bad_inputs(kw, message):
    M = exact_model()
    d = table_of(M)
    table, W, _ = prepare(d, None, "none")
    args = {"R": M["R"], "E": M["E"], "bounds": (-4.0, -0.01), "gap": 0.5} | kw
    with pytest.raises(ValueError, match=message):
        refine_lags_and_roots(d, table, W, args["R"], args["E"], bounds=args["bounds"],
                              gap=args["gap"])
