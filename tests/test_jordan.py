"""Chained roots and Jordan blocks in R (confluent lag terms s / (s - r)^j): evaluation,
slope at k = 0, save/load and the state-space realization, each against closed forms
written here or against an invariant (a similarity transform of R)."""

import numpy as np
import pytest
from test_ase_flutter import collapse

import problems
from msopt.approximation import FitResult, finish_result, lag_matrix, slope_at_zero
from msopt.ase import FlightCondition, Sensor, ase_model, direct_response
from msopt.fit import evaluate_approximation, fit_als
from msopt.fit.lags import LagBasis


def _confluent(D, E, r, s):
    """The lag part of one 3 x 3 Jordan block at ``r`` (superdiagonal entries -r, so
    each term is dimensionless), by the partial fractions of (sI - J)^-1 s: the
    functions s/(s-r), s(-r)/(s-r)^2, s r^2/(s-r)^3."""
    f1, f2, f3 = s / (s - r), s * (-r) / (s - r) ** 2, s * r**2 / (s - r) ** 3
    out = np.zeros((s.size, D.shape[0], E.shape[1]), dtype=complex)
    for p, q, f in [(0, 0, f1), (1, 1, f1), (2, 2, f1), (0, 1, f2), (1, 2, f2), (0, 2, f3)]:
        out += f[:, None, None] * np.outer(D[:, p], E[q])[None]
    return out


def test_jordan_block_evaluation_against_partial_fractions():
    rng = np.random.default_rng(3)
    n_r, n_c, r = 3, 4, -0.45
    D, E = rng.normal(size=(n_r, 3)), rng.normal(size=(3, n_c))
    Z = np.zeros((n_r, n_c))
    R = lag_matrix([r, r, r], [True, True])
    assert np.allclose(R, np.diag([r] * 3) + np.diag([-r, -r], 1), rtol=0, atol=1e-15)
    k = np.array([0.0, 0.01, 0.3, 1.0, 4.0])
    Q = evaluate_approximation(Z, Z, Z, D, E, R, k)
    ref = _confluent(D, E, r, 1j * k)
    assert np.abs(Q - ref).max() <= 1e-13 * np.abs(ref).max()
    # slope at k = 0, -D J^-1 E: each function's slope at s = 0 is 1/(-r), (-r)/r^2 and
    # r^2/(-r)^3, all -1/r
    S = slope_at_zero(Z, D, E, R)
    pairs = [(0, 0), (1, 1), (2, 2), (0, 1), (1, 2), (0, 2)]
    S_ref = sum(-np.outer(D[:, p], E[q]) / r for p, q in pairs)
    assert np.abs(S - S_ref).max() <= 1e-13 * np.abs(S_ref).max()


def test_chained_distinct_roots_are_the_diagonal_approximation():
    """For distinct roots a chain is a similarity transform of diag(r): the same Q~."""
    rng = np.random.default_rng(5)
    roots = np.array([-0.2, -0.3, -0.9, -1.1])
    D, E = rng.normal(size=(5, 4)), rng.normal(size=(4, 6))
    Z = np.zeros((5, 6))
    k = np.linspace(0.0, 3.0, 13)
    Q0 = evaluate_approximation(Z, Z, Z, D, E, roots, k)
    basis = LagBasis(roots)
    for lv in (0, 2):
        basis, T = basis.with_chain(lv)
        D, E = D @ np.linalg.inv(T), T @ E
    assert np.array_equal(basis.chained, [True, False, True])
    Q1 = evaluate_approximation(Z, Z, Z, D, E, basis.matrix(), k)
    assert np.abs(Q1 - Q0).max() <= 1e-12 * np.abs(Q0).max()


@pytest.fixture(scope="module")
def chained_fit():
    """A fit of HA145B with its four roots chained in pairs, the first pair a Jordan block
    (D and E as ALS found them for distinct roots: any matrices will do here)."""
    p = problems.load("ha145b")
    als = fit_als(p.aero, lags=4, constraints=p.constraints, max_cycles=50)
    r = np.sort(als.roots)[::-1]
    roots = np.array([r[0], r[0], r[2], r[3]])
    fit = finish_result(
        data=als.data, table=als.constraints, W=als.weights, weighting=als.weighting,
        A0=als.A0, A1=als.A1, A2=als.A2, D=als.D, E=als.E, R=roots, roots=roots,
        method="nlp", history=[], success=True, message="chained", nit=0, time_s=0.0,
        chained=[True, False, True])
    return p, fit


def test_chained_fit_fields_and_round_trip(chained_fit, tmp_path):
    p, fit = chained_fit
    assert fit.coalesced == [(0, 1), (2, 3)]
    Rm = fit.lag_matrix()
    assert Rm[0, 1] == pytest.approx(-fit.R[0]) and Rm[1, 2] == 0.0
    assert Rm[2, 3] == pytest.approx(np.sqrt(fit.R[2] * fit.R[3]))
    assert fit.summary()["chained"] == [True, False, True]
    back = FitResult.load(fit.save(tmp_path / "fit.npz"))
    assert np.array_equal(back.chained, fit.chained)
    k = np.array([0.05, 0.7, 2.0])
    assert np.array_equal(back.evaluate(k), fit.evaluate(k))
    # the errors were computed with R as a matrix: re-evaluating gives the same eps_t
    Qt = fit.evaluate(fit.data.k)
    eps = np.sqrt(np.sum(np.abs(fit.weights * (Qt - fit.data.Q)) ** 2))  # Eq. 30
    assert eps == pytest.approx(fit.eps_total, rel=1e-10)


def test_chained_realization_frequency_response_identity(chained_fit):
    """The state-space model with R bidiagonal (Eq. 11-12) reproduces Q~ of the Jordan
    blocks to round-off: realization against the response built from Q~(i omega b/V)."""
    p, fit = chained_fit
    d = p.aero
    fl = FlightCondition(p.rho, float(np.median(p.velocities)))
    sens = [Sensor("acc", np.linspace(1, 2, d.n_s), "acceleration")]
    kw = dict(sensors=sens, modal_outputs=True, force_inputs=True)
    model = ase_model(fit, p.structure, fl, **kw)
    m = fit.n_lag_states
    A_lag = model.A[-m:, -m:]
    assert np.allclose(A_lag, (fl.V / d.b) * fit.lag_matrix(), rtol=1e-15, atol=0)
    om = np.array([0.3, 7.0, 40.0, 90.0, 300.0])
    G = collapse(model.frequency_response(om), om, d.n_c, d.n_g, d.n_s)
    Gd = direct_response(lambda k: fit.evaluate([k])[0], p.structure, fl, om, b=d.b,
                         n_s=d.n_s, n_c=d.n_c, n_g=d.n_g, n_h=d.n_h, **kw)
    assert np.abs(G - Gd).max() <= 1e-9 * np.abs(Gd).max()


@pytest.mark.parametrize(("roots", "chained", "match"), [
    ([-1.0, -2.0], [True, False], "m - 1 = 1"),
    ([-1.0, 0.5], [True], "negative"),
])
def test_lag_matrix_refuses_bad_chains(roots, chained, match):
    with pytest.raises(ValueError, match=match):
        lag_matrix(roots, chained)
