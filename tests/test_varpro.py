"""Variable projection of the fixed-root fit (msopt.fit.varpro)."""

import numpy as np
import pytest
from conftest import exact_model, table_of

import problems
from msopt.fit import NLPSettings, fit_als, fit_nlp
from msopt.fit._common import prepare
from msopt.fit._terms import build_term_system
from msopt.fit.als import lag_products
from msopt.fit.varpro import refine_lags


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
    D, E, eps, steps = refine_lags(sysR, E0)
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
    D, E, eps, _ = refine_lags(build_term_system(p.aero, table, W, ws.R), ws.E)
    assert ws.eps_total > 0.052 and eps == pytest.approx(0.038328, abs=2e-6)
    plain = fit_nlp(p.aero, roots=R, constraints=p.constraints)  # default: no projection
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
