"""Lag functions with chained roots (msopt.fit.lags) and the exact Jacobian of the
variable projection on them.

References: the resolvent ``s (s I - R)^-1`` of the bidiagonal R computed by a dense
inverse; derivatives against central differences; the projected residual's Jacobian
against central differences of the residual itself (an invariant of the formulas, not
of the code that computes them).
"""

import numpy as np
import pytest

import problems
from msopt.fit import PreserveFlutter, fit_als
from msopt.fit import varpro as V
from msopt.fit._common import prepare
from msopt.fit._rowcon import RowConstraints, RowSystem
from msopt.fit._terms import build_term_system, lag_basis, lag_basis_derivative
from msopt.fit.lags import LagBasis
from msopt.flutter import pk_flutter

K = np.array([0.0, 0.1, 0.5, 1.0, 2.0])
R6 = np.array([-0.1, -0.3, -0.35, -0.35, -1.2, -2.0])  # a Jordan pair inside a chain
CH6 = np.array([False, True, True, False, True])


def test_diagonal_basis_is_the_paper_basis():
    """Eq. 19-20: k^2 / (k^2 + r^2), -k r / (k^2 + r^2); slope -1/r; u-derivative r d/dr."""
    r = np.array([-0.1, -0.3, -0.5, -1.2])
    b = LagBasis(r)
    assert b.diagonal and b.n_f == 4 and b.n_dep == 4
    np.testing.assert_array_equal(b.rows(K), lag_basis(K, r))
    np.testing.assert_allclose(b.rows_du(K), r * lag_basis_derivative(K, r), rtol=1e-15)
    np.testing.assert_allclose(b.slope(), -1.0 / r, rtol=1e-15)


def test_chained_functions_are_the_resolvent_of_the_bidiagonal_R():
    b = LagBasis(R6, CH6)
    R = b.matrix()
    assert np.allclose(np.diag(R, 1), [0.0, np.sqrt(0.3 * 0.35), 0.35, 0.0, np.sqrt(2.4)])
    s = 1j * K
    X = np.array([ss * np.linalg.inv(ss * np.eye(6) - R) for ss in s])
    B = b.values(s)
    for f, (p, q) in enumerate(zip(b.pf, b.qf, strict=True)):
        np.testing.assert_allclose(B[:, f], X[:, p, q], atol=1e-15)
    listed = set(zip(b.pf.tolist(), b.qf.tolist(), strict=True))
    assert all(np.abs(X[:, p, q]).max() == 0.0 for p in range(6) for q in range(6)
               if (p, q) not in listed)
    np.testing.assert_allclose(b.slope(), np.linalg.inv(-R)[b.pf, b.qf], rtol=1e-14)


def _chain_values(u, f, b):
    """B_f(ik) and its slope at 0 from the definition, for roots exp(u) (any order)."""
    r = -np.exp(u)
    c = np.zeros(r.size - 1)
    c[b.chained] = np.sqrt(r[:-1][b.chained] * r[1:][b.chained])
    p, q = b.pf[f], b.qf[f]
    num = np.prod(c[p:q])
    s = 1j * K
    val = s * num / np.prod(s[:, None] - r[None, p:q + 1], axis=1)
    return np.r_[val.real, val.imag], num / np.prod(-r[p:q + 1])


def test_root_derivatives_match_central_differences():
    b = LagBasis(R6, CH6)
    u, h = np.log(-R6), 1e-6
    d, sd = b.rows_du(K), b.slope_du()
    for n, (f, lv) in enumerate(zip(b.dep_f, b.dep_l, strict=True)):
        up, dn = u.copy(), u.copy()
        up[lv] += h
        dn[lv] -= h
        (vp, sp), (vm, sm) = _chain_values(up, f, b), _chain_values(dn, f, b)
        np.testing.assert_allclose((vp - vm) / (2 * h), d[:, n], atol=1e-9)
        assert (sp - sm) / (2 * h) == pytest.approx(sd[n], rel=1e-7, abs=1e-8 * abs(sp))


def test_chaining_two_roots_changes_nothing_but_the_representation():
    """with_chain: D B1(s) E = (D T^-1) B2(s) (T E) to round-off, at any s."""
    b1 = LagBasis(np.array([-0.1, -0.3, -0.5, -1.2, -2.0]), [False, True, False, False])
    rng = np.random.default_rng(0)
    D, E = rng.normal(size=(3, 5)), rng.normal(size=(5, 4))
    b2, T = b1.with_chain(2)
    assert b2.chained.tolist() == [False, True, True, False]
    s = np.array([0.3j, 1.0j, 0.5 + 2.0j])
    np.testing.assert_allclose(b2.evaluate(D @ np.linalg.inv(T), T @ E, s),
                               b1.evaluate(D, E, s), atol=1e-14)


def test_bad_bases_are_refused():
    with pytest.raises(ValueError, match="finite and negative"):
        LagBasis([-0.1, 0.2])
    with pytest.raises(ValueError, match="m - 1 = 2 entries"):
        LagBasis([-0.1, -0.2, -0.3], [True])
    with pytest.raises(ValueError, match="chained roots must be sorted"):
        LagBasis([-0.3, -0.1], [True])


@pytest.mark.parametrize("name", ["ha145b", "fighter"])
@pytest.mark.parametrize("chained", [False, True])
@pytest.mark.parametrize("flutter", [False, True])
def test_projected_jacobian_matches_central_differences(name, chained, flutter):
    """The Golub-Pereyra J^T J and J^T r of the projected residual, by E and the roots,
    with a diagonal or a chained R and with or without a flutter point (HA145B: every
    coefficient fixed by the table constraints, the point is met by D alone; fighter:
    A1, A2 free, it is met by them in part), against central differences of the
    residual (data and least-squares constraint rows)."""
    p = problems.load(name)
    table, W, _ = prepare(p.aero, p.constraints, "normalized")
    als = fit_als(p.aero, lags=4, constraints=table, weighting=W, max_cycles=50)
    R = als.R.copy()
    ch = np.array([False, chained, chained])
    if chained:
        R[2], R[3] = R[1] * 1.2, R[1] * 1.2 * 1.1
    rc = None
    if flutter:
        pk = pk_flutter(p.aero, p.structure, p.rho, p.velocities)
        pts = PreserveFlutter(pk).points()[:1]
        rc = RowConstraints([c.linear_rows(p.aero, table) for c in pts])

    def residual(u, E):
        basis = LagBasis(-np.exp(u), ch)
        s = build_term_system(p.aero, table, W, basis, derivative=True)
        rows = RowSystem.unconstrained(s) if rc is None else rc.system(s)
        st = V._solve(basis, s.Psi, s.dPsi, s.b, E, rows)
        parts = [x.rd.ravel() for x in st.solved]
        parts += [getattr(x, "rs", np.zeros(0)).ravel() for x in st.solved]
        return np.concatenate(parts), st

    u0, E0 = np.log(-R), als.E.copy()
    r0, st = residual(u0, E0)
    assert st.f == pytest.approx(r0 @ r0, rel=1e-12)
    JtJ, g = V._normal_equations(st, E0)
    th0, h = np.r_[E0.ravel(), u0], 1e-6
    J = np.zeros((r0.size, th0.size))
    for k in range(th0.size):
        tp, tm = th0.copy(), th0.copy()
        tp[k] += h
        tm[k] -= h
        J[:, k] = (residual(tp[E0.size:], tp[:E0.size].reshape(E0.shape))[0]
                   - residual(tm[E0.size:], tm[:E0.size].reshape(E0.shape))[0]) / (2 * h)
    assert np.abs(g - J.T @ r0).max() <= 1e-7 * np.abs(g).max()
    assert np.abs(JtJ - J.T @ J).max() <= 1e-6 * np.abs(JtJ).max()
