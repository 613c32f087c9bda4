"""Minimum-state alternating least squares (Eq. 24-30)."""

import numpy as np
import pytest
from conftest import exact_model, table_of

import problems
from msopt import AeroData, Constraints, TermSpec
from msopt.fit import default_D, fit_als
from problems.typical_section import theodorsen


def assert_constraints_hold(res, tol):
    d, t = res.data, res.constraints
    Qf = res.evaluate(d.k)
    n_r, n_c = t.shape
    checked = 0
    for i in range(n_r):
        for j in range(n_c):
            for kind, idx in t.rows(i, j):
                if kind == "re":
                    err = abs(Qf[idx, i, j].real - d.Q[idx, i, j].real)
                elif kind == "im":
                    err = abs(Qf[idx, i, j].imag - d.Q[idx, i, j].imag)
                else:
                    err = abs(res.A2[i, j])
                assert err <= tol * max(1.0, abs(d.Q[:, i, j]).max()), (i, j, kind, idx, err)
                checked += 1
    assert checked == t.count()
    assert res.max_constraint_violation <= tol * max(1.0, abs(d.Q).max())


@pytest.mark.parametrize(
    "constraints",
    [
        Constraints(),
        Constraints(kf=1.0, kg=1.0),
        Constraints(k0=False, kg=0.4),
        Constraints(kf=2.0, kg=0.2, columns={0: TermSpec(kg=0.05), 2: TermSpec(kf=0.6)},
                    terms={(1, 1): TermSpec(kf=None, kg=None), (3, 0): TermSpec(k0=False)}),
    ],
    ids=["k0", "k0-kf-kg", "kg-only", "mixed-per-term"],
)
@pytest.mark.parametrize("weighting", ["none", "normalized"])
def test_recovers_exact_minimum_state_table(exact, constraints, weighting):
    """A table generated exactly from a known model is recovered (eps_t < 1e-8) and
    every imposed constraint holds to 1e-10."""
    M, d = exact
    res = fit_als(d, roots=M["R"], constraints=constraints, weighting=weighting,
                  max_cycles=5000, rtol=0.0)
    assert res.success
    assert res.eps_total < 1e-8
    np.testing.assert_allclose(res.evaluate([0.3, 3.0]),
                               table_of(M, np.array([0.3, 3.0])).Q, atol=1e-8)
    np.testing.assert_allclose(res.A0, M["A0"], atol=1e-8)
    np.testing.assert_allclose(res.A1, M["A1"], atol=1e-8)
    np.testing.assert_allclose(res.A2, M["A2"], atol=1e-8)
    assert_constraints_hold(res, 1e-10)


@pytest.mark.parametrize(
    "constraints",
    [
        Constraints(kf=1.0, kg=1.0),
        Constraints(kf=2.0, a2_zero=True, k0=False),
        Constraints(kf=2.0, kg=0.2, a2_zero=False,
                    columns={0: TermSpec(kg=0.05), 5: TermSpec(kf=0.6, kg=1.5)},
                    terms={(1, 1): TermSpec(kf=None, kg=None, a2_zero=True),
                           (3, 0): TermSpec(k0=False), (4, 2): TermSpec(kf=0.1)}),
    ],
    ids=["paper", "a2-kf", "mixed"],
)
def test_constraints_hold_on_noisy_data(constraints):
    """With data no model matches, the fit still meets each constraint per term."""
    M = exact_model(3)
    d = table_of(M)
    rng = np.random.default_rng(7)
    noisy = d.replace(Q=d.Q + 0.3 * (rng.normal(size=d.Q.shape) + 1j * rng.normal(size=d.Q.shape)))
    res = fit_als(noisy, roots=[-0.1, -0.5], constraints=constraints, max_cycles=3000, rtol=1e-7)
    assert res.eps_total > 0.1  # the constraints are active: no exact fit
    assert_constraints_hold(res, 1e-10)
    # A2 = 0 where imposed, and the gust column by default
    assert np.all(res.A2[res.constraints.a2_zero] == 0.0)


def test_mode_scaling_invariance_normalized():
    """Eq. 31's purpose: scaling mode i by 2 (row i and column i of Q) leaves the
    normalized eps_t unchanged (HA145B: every peak |Q_ij| exceeds 1)."""
    p = problems.load("ha145b")
    roots = -np.geomspace(0.05, 1.0, 4)
    a = fit_als(p.aero, roots=roots, constraints=p.constraints, rtol=1e-13, max_cycles=20000)
    b = fit_als(p.aero.scaled_mode(3, 2.0), roots=roots, constraints=p.constraints,
                rtol=1e-13, max_cycles=20000)
    assert abs(a.eps_total - b.eps_total) < 1e-8
    # the approximation transforms like the data
    s = np.ones(10)
    s[3] = 2.0
    np.testing.assert_allclose(b.evaluate(p.aero.k), a.evaluate(p.aero.k) * np.outer(s, s),
                               rtol=1e-6, atol=1e-6 * abs(p.aero.Q).max())


@pytest.mark.filterwarnings("ignore:max_cycles")
@pytest.mark.parametrize("name, m", [("typical_section", 3), ("typical_section_flap", 4),
                                     ("ha145b", 6)])
def test_als_never_increases_eps(name, m):
    p = problems.load(name)
    res = fit_als(p.aero, lags=m, constraints=p.constraints, max_cycles=1500, rtol=0.0)
    h = res.history
    assert h.size > 5
    assert np.all(np.diff(h) <= 1e-12 * h[:-1])
    assert h[-1] == pytest.approx(res.eps_total, rel=1e-10)


def test_theodorsen_with_jones_roots_beats_jones():
    """1 x 1 fit of C(k) on k in 0..2 with R. T. Jones's roots: max error no worse than
    Jones's C ~ 1 - 0.165 s/(s+0.0455) - 0.335 s/(s+0.3) (docs/references.md: 0.0145)."""
    k = np.r_[0.0, np.geomspace(0.01, 2.0, 30)]
    d = AeroData(k, theodorsen(k)[:, None, None], b=1.0)
    res = fit_als(d, roots=[-0.0455, -0.3], constraints=Constraints(a2_zero=True),
                  weighting="none")
    kk = np.linspace(0.0, 2.0, 4001)
    s = 1j * kk
    jones = 1 - 0.165 * s / (s + 0.0455) - 0.335 * s / (s + 0.3)
    e_jones = np.abs(jones - theodorsen(kk)).max()
    e_fit = np.abs(res.evaluate(kk)[:, 0, 0] - theodorsen(kk)).max()
    assert e_jones == pytest.approx(0.0145, abs=1e-4)
    assert e_fit <= e_jones
    assert res.A0[0, 0] == pytest.approx(1.0, abs=1e-14)  # C(0) = 1 matched


def test_ha145b_six_roots_between_four_roots_and_roger():
    """HA145B, normalized, k = 0 (the 1e-6 point) / k_f = k_g = 1.0."""
    from msopt.fit import fit_roger

    p = problems.load("ha145b")
    c = Constraints(k0_tol=1e-5, kf=1.0, kg=1.0)
    r6 = -np.geomspace(0.05, 1.0, 6)
    # the paper's initial D (the default start gives 0.204787 and 0.150466, nearby minima)
    m6 = fit_als(p.aero, roots=r6, constraints=c, max_cycles=20000, rtol=0.0, D0=default_D(10, 6))
    m4 = fit_als(p.aero, roots=-np.geomspace(0.05, 1.0, 4), constraints=c, max_cycles=20000,
                 rtol=0.0, D0=default_D(10, 4))
    rog = fit_roger(p.aero, roots=r6, constraints=c)
    print(f"HA145B eps_t: MS m=4 {m4.eps_total:.6f}, MS m=6 {m6.eps_total:.6f}, "
          f"Roger 6 roots ({rog.n_lag_states} states) {rog.eps_total:.6f}")
    assert rog.n_lag_states == 60 and m6.n_lag_states == 6
    assert rog.eps_total < m6.eps_total < m4.eps_total
    # values measured with this code (ALS run to a standstill; the m = 6 run leaves the
    # plateau near 0.1539 after about 3000 cycles)
    assert m4.eps_total == pytest.approx(0.204786, abs=2e-6)
    assert m6.eps_total == pytest.approx(0.149885, abs=2e-6)


def test_default_D_layouts():
    np.testing.assert_array_equal(default_D(2, 2), np.eye(2))
    D = default_D(5, 2)  # rows beyond m wrap: D[m+i, i] = 1
    assert D[2, 0] == D[3, 1] == D[4, 0] == 1 and D.sum() == 5
    D = default_D(2, 5)  # columns beyond n_rows wrap: D[i, n+i] = 1
    assert D[0, 2] == D[1, 3] == D[0, 4] == 1 and D.sum() == 5


def test_warm_start_extends_D():
    """The paper's m -> m + 3 procedure: a previous D extended with default columns."""
    p = problems.load("ha145b")
    r3 = -np.geomspace(0.05, 1.0, 3)
    first = fit_als(p.aero, roots=r3, constraints=p.constraints, max_cycles=2000, rtol=1e-9)
    r6 = np.r_[r3, -0.07, -0.2, -0.6]
    warm = fit_als(p.aero, roots=r6, D0=first.D, constraints=p.constraints, max_cycles=1)
    cold = fit_als(p.aero, roots=r6, constraints=p.constraints, max_cycles=1)
    # one cycle from the warm start is already below the 3-root optimum and the cold start
    assert warm.history[0] < first.eps_total < cold.history[0]
    with pytest.raises(ValueError, match=r"D0 must have shape \(10, m0\) with m0 <= m = 6"):
        fit_als(p.aero, roots=r6, D0=np.ones((10, 7)), constraints=p.constraints)


@pytest.mark.parametrize(
    "roots, match",
    [
        ([-0.1, 0.2], r"strictly negative .* got \[0.2\]"),
        ([-0.1, 0.0], r"strictly negative"),
        ([-0.1, -0.1], r"distinct; -0.1 and -0.1 coincide"),
        ([np.nan], r"finite"),
        ([], r"non-empty"),
    ],
)
def test_bad_roots(roots, match):
    d = table_of(exact_model())
    with pytest.raises(ValueError, match=match):
        fit_als(d, roots=roots)


def test_roots_or_lags_exactly_one():
    d = table_of(exact_model())
    with pytest.raises(ValueError, match="exactly one of roots"):
        fit_als(d, roots=[-0.1], lags=1)
    res = fit_als(d, lags=3, max_cycles=5000, rtol=1e-6)
    # default rule: -k_max * geomspace(0.05, 1, n), sorted nearest zero first
    np.testing.assert_allclose(res.roots, [-0.1, -2.0 * np.sqrt(0.05), -2.0])


def test_cycle_cap_is_a_normal_stop_that_says_why():
    p = problems.load("ha145b")
    res = fit_als(p.aero, lags=6, constraints=p.constraints, max_cycles=3)
    assert res.success and res.status == "cycle cap" and res.nit == 3
    assert "stopped at the cycle cap max_cycles = 3" in res.message
    assert "still improving by" in res.message and "fit_nlp" in res.message
    full = fit_als(p.aero, lags=6, constraints=p.constraints, max_cycles=20000, rtol=1e-7)
    assert full.status == "converged" and full.eps_total < res.eps_total
