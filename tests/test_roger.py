"""Roger's form ("ELS") by weighted linear least squares."""

import numpy as np
import pytest
from conftest import K_SYN

import problems
from msopt import AeroData, Constraints
from msopt.fit import fit_als, fit_roger


def roger_table(seed=0, m=3):
    rng = np.random.default_rng(seed)
    roots = -np.array([0.15, 0.6, 1.8])[:m]
    A = rng.normal(size=(m + 3, 3, 3))
    s = 1j * K_SYN[:, None, None]
    Q = A[0] + A[1] * s + A[2] * s**2
    for p in range(m):
        Q = Q + A[p + 3] * s / (s - roots[p])
    return AeroData(K_SYN, Q, b=1.0), roots, A


def test_recovers_exact_roger_table_and_counts_states():
    d, roots, A = roger_table()
    res = fit_roger(d, roots=roots, constraints=Constraints(kf=1.0, kg=1.0))
    assert res.eps_total < 1e-10
    assert res.n_lag_states == 3 * 3  # m * min(n_rows, n_cols), a square table
    np.testing.assert_allclose(res.lag_coefficients, A[3:], atol=1e-9)
    np.testing.assert_allclose(res.A2, A[2], atol=1e-9)
    # the minimum-state realization (D, E, repeated R) evaluates the same
    s = 1j * np.array([0.33])
    direct = A[0] + A[1] * s + A[2] * s**2 + sum(A[p + 3] * s / (s - roots[p]) for p in range(3))
    np.testing.assert_allclose(res.evaluate([0.33])[0], direct, atol=1e-9)


def test_roger_needs_more_states_for_same_error_on_ha145b():
    """At equal lag-state count (10) minimum-state beats Roger: Roger's single root
    gives eps_t >= 0.58 for any of these roots, minimum-state with m = 10 about 0.1."""
    p = problems.load("ha145b")
    rog = [fit_roger(p.aero, roots=[r], constraints=p.constraints) for r in (-0.1, -0.3, -1.0)]
    ms10 = fit_als(p.aero, lags=10, constraints=p.constraints, max_cycles=1000, rtol=1e-4)
    assert all(r.n_lag_states == ms10.n_lag_states == 10 for r in rog)
    assert ms10.eps_total < 0.25 * min(r.eps_total for r in rog)


def test_roger_constraints_hold():
    d, roots, _ = roger_table(1)
    rng = np.random.default_rng(2)
    noisy = d.replace(Q=d.Q + 0.2 * rng.normal(size=d.Q.shape))
    res = fit_roger(noisy, roots=roots[:2], constraints=Constraints(kf=2.0, kg=0.6))
    assert res.eps_total > 0.05
    assert res.max_constraint_violation < 1e-12
    Qf = res.evaluate(noisy.k)
    np.testing.assert_allclose(Qf[0].real, noisy.Q[0].real, atol=1e-12)
    np.testing.assert_allclose(Qf[-1].real, noisy.Q[-1].real, atol=1e-12)
    np.testing.assert_allclose(Qf[5].imag, noisy.Q[5].imag, atol=1e-12)


def test_roger_rejects_bad_roots():
    d, _, _ = roger_table()
    with pytest.raises(ValueError, match="strictly negative"):
        fit_roger(d, roots=[0.5])


@pytest.mark.parametrize("realization, n_lag", [("auto", 3 * 2), ("rows", 3 * 2),
                                                ("columns", 3 * 3)])
def test_roger_realizations_by_rows_and_columns(realization, n_lag):
    """The typical section with its gust column (2 rows, 3 columns): by rows m n_rows lag
    states (the default, fewer), by columns m n_cols; both evaluate to the same Q~ and
    their state-space models reproduce it (frequency-response identity to round-off)."""
    from msopt.ase import FlightCondition, ase_model, direct_response

    p = problems.load("typical_section")
    d = p.aero
    res = fit_roger(d, lags=3, constraints=p.constraints, realization=realization)
    ref = fit_roger(d, lags=3, constraints=p.constraints, realization="columns")
    assert res.n_lag_states == n_lag
    np.testing.assert_allclose(res.evaluate([0.0, 0.3, 1.7]), ref.evaluate([0.0, 0.3, 1.7]),
                               rtol=1e-12, atol=1e-12)
    fl = FlightCondition(p.rho, 150.0)
    model = ase_model(res, p.structure, fl, modal_outputs=True)
    om = np.array([0.5, 20.0, 80.0, 300.0])
    G = model.signal_response(om)
    Gd = direct_response(lambda k: res.evaluate([k])[0], p.structure, fl, om, b=d.b,
                         n_s=d.n_s, n_c=d.n_c, n_g=d.n_g, n_h=d.n_h, modal_outputs=True)
    assert np.abs(G - Gd).max() <= 1e-10 * np.abs(Gd).max()
    with pytest.raises(ValueError, match="realization must be"):
        fit_roger(d, lags=3, realization="diagonal")
