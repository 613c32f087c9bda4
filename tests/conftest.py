"""Shared fixtures: synthetic minimum-state tables generated exactly."""

from __future__ import annotations

import numpy as np
import pytest

from msopt import AeroData
from msopt.fit import evaluate_approximation


def exact_model(seed=0, *, n_s=4, n_c=1, n_g=1, m=3, roots=(-0.2, -0.7, -1.5)):
    """A known minimum-state model (rows n_s + n_c, cols n_s + n_c + n_g) with A2 = 0 on
    the gust columns, as a dict of matrices."""
    rng = np.random.default_rng(seed)
    n_r, n_c_tot = n_s + n_c, n_s + n_c + n_g
    R = np.asarray(roots, dtype=float)[:m]
    M = {
        "D": rng.normal(size=(n_r, m)),
        "E": rng.normal(size=(m, n_c_tot)),
        "A0": rng.normal(size=(n_r, n_c_tot)),
        "A1": rng.normal(size=(n_r, n_c_tot)),
        "A2": rng.normal(size=(n_r, n_c_tot)),
        "R": R,
    }
    if n_g:
        M["A2"][:, n_s + n_c :] = 0.0
    return M


K_SYN = np.array([0.0, 0.05, 0.1, 0.2, 0.4, 0.6, 0.8, 1.0, 1.5, 2.0])


def table_of(M, k=K_SYN, *, n_s=4, n_c=1, n_g=1) -> AeroData:
    Q = evaluate_approximation(M["A0"], M["A1"], M["A2"], M["D"], M["E"], M["R"], k)
    return AeroData(k=k, Q=Q, b=1.0, n_s=n_s, n_c=n_c, n_g=n_g)


@pytest.fixture
def exact():
    M = exact_model()
    return M, table_of(M)


@pytest.fixture
def blas_at_two_threads():
    """CasADi's bundled OpenBLAS set to 2 threads for the test, restored afterwards
    (skipped where it is not found)."""
    from msopt.fit._common import _casadi_blas

    blas = _casadi_blas()
    if blas is None:
        pytest.skip("CasADi's bundled OpenBLAS was not found")
    before = blas.openblas_get_num_threads()
    blas.openblas_set_num_threads(2)
    try:
        yield blas
    finally:
        blas.openblas_set_num_threads(before)


def section_pk_damping(U, M, K, rho, b, a, omegas, *, imag_min=0.0, iters=500):
    """Real part of the least damped oscillatory root of a typical section at speed U by a
    minimal p-k iteration on the closed-form Theodorsen forces (independent of msopt):
    from each starting frequency in ``omegas`` (rad/s), iterate omega = Im p."""
    from problems import typical_section as ts

    worst = -np.inf
    for w in omegas:
        for _ in range(iters):
            Q = ts.section_Q([w * b / U], a=a, b=b, gust=False)[0]
            Kq = np.linalg.solve(M, K - 0.5 * rho * U**2 * Q)
            A = np.block([[np.zeros((2, 2)), np.eye(2)], [-Kq, np.zeros((2, 2))]])
            ev = np.linalg.eigvals(A)
            ev = ev[ev.imag > imag_min]
            e = ev[np.argmin(abs(ev.imag - w))]
            if abs(e.imag - w) < 1e-12:
                break
            w = e.imag
        worst = max(worst, e.real)
    return worst
