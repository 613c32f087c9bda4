"""Variable projection for the fixed-root minimum-state fit: E optimized, D eliminated.

For fixed roots every term reduces to ``|| b_ij - Psi_ij v_ij ||`` with
``v_ij = D_i * E_j`` elementwise (:mod:`msopt.fit._terms`: the coefficients A0-A2 and
the table constraints of Eq. 21-23 are already eliminated). For a given E each row of D
is a linear least-squares problem (the D step of Eq. 28-29), so the total error of
Eq. 30 is a function of E alone,

.. math::

    \\phi(E) = \\sum_i \\min_{D_i} \\sum_j
        \\| b_{ij} - \\Psi_{ij} \\mathrm{diag}(E_j) D_i \\|^2 ,

minimized here by Levenberg-Marquardt steps on Kaufman's Jacobian (Golub and Pereyra
1973; Kaufman 1975). Alternating least squares crawls along the narrow valley the
nearly collinear lag functions make (thousands of cycles on the bundled DLM tables at
m = 12); the projected problem does not: on the fighter at m = 12 with fixed roots it
reaches the fixed-root optimum in 70 steps (0.5 s) where 300 ALS cycles stop 37 % above
it, and Ipopt started there confirms it in 2 iterations. :func:`msopt.fit.fit_nlp` runs
it after the ALS warm start with ``NLPSettings(varpro_max_iter=...)``.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import cho_factor, cho_solve

from ._terms import TermSystem

__all__ = ["refine_lags"]


def _solve_D(b, Psi, E):
    """Row-wise least squares for D given E: D, the orthonormal bases, residuals, f."""
    n_r, n_c, L, m = Psi.shape
    M = (Psi * E.T[None, :, None, :]).reshape(n_r, n_c * L, m)
    Q, Rr = np.linalg.qr(M)
    d = np.abs(np.diagonal(Rr, axis1=1, axis2=2))
    if not np.all(np.isfinite(d)) or d.min() <= 1e-13 * max(d.max(), 1e-300):
        return None
    bb = b.reshape(n_r, n_c * L)
    c = np.einsum("ilm,il->im", Q, bb)
    D = np.linalg.solve(Rr, c[..., None])[..., 0]
    r = bb - np.einsum("ilm,im->il", Q, c)
    return D, Q, r.reshape(n_r, n_c, L), float(np.sum(r**2))


def refine_lags(system: TermSystem, E: np.ndarray, *, max_iter: int = 200,
                rtol: float = 1e-10) -> tuple[np.ndarray, np.ndarray, float, int]:
    """Lower the total error of Eq. 30 over E with D eliminated (fixed roots).

    Parameters
    ----------
    system : TermSystem
        The reduced per-term system of the roots (table constraints eliminated).
    E : ndarray, shape (m, n_cols)
        Starting E (for instance from alternating least squares).
    max_iter : int
        Cap on Levenberg-Marquardt steps.
    rtol : float
        Stop when a step lowers the squared error by less than ``rtol`` (relative).

    Returns
    -------
    D : ndarray, shape (n_rows, m)
    E : ndarray, shape (m, n_cols)
        Rows of unit norm (the gauge ``D S, S^-1 E`` is free; rebalance for reporting).
    eps : float
        The total error eps_t of (D, E): never above that of the starting E with its
        least-squares D.
    steps : int
        Accepted steps.
    """
    b, Psi = system.b, system.Psi
    n_r, n_c, L, m = Psi.shape
    E = np.array(E, dtype=float)
    start = _solve_D(b, Psi, E)
    if start is None:
        raise ValueError("refine_lags: the starting E makes a row of D undetermined")
    D, Q, r, f = start
    PsiT = Psi.swapaxes(2, 3)  # (n_r, n_c, m, L)
    PtP = PsiT @ Psi
    lam = 1e-3
    steps = 0
    for _ in range(int(max_iter)):
        # Kaufman's J^T J: block-diagonal part per column j, minus the projected part
        G = PsiT @ Q.reshape(n_r, n_c, L, m)  # G[i, j, p, q] = Psi_ij[:, p] . Q_ij[:, q]
        K = (D[:, None, :, None] * G).transpose(0, 3, 2, 1).reshape(n_r * m, m * n_c)
        JtJ = -(K.T @ K)  # unknowns (p, j), p-major
        jj = np.arange(n_c)
        JtJ.reshape(m, n_c, m, n_c)[:, jj, :, jj] += np.einsum("ip,iq,ijpq->jpq", D, D, PtP)
        g = -np.einsum("ip,ijp->pj", D, (PsiT @ r[..., None])[..., 0]).ravel()  # J^T r
        dg = np.maximum(np.diag(JtJ), 1e-14 * max(float(np.diag(JtJ).max()), 1e-300))
        while True:
            try:  # J^T J + lam diag is symmetric positive definite
                step = cho_solve(cho_factor(JtJ + lam * np.diag(dg)), -g)
            except (np.linalg.LinAlgError, ValueError):
                step = None
            new = None if step is None else _solve_D(b, Psi, E + step.reshape(m, n_c))
            if new is not None and new[3] < f:
                lam = max(lam / 3.0, 1e-12)
                break
            lam *= 4.0
            if lam > 1e12:
                return D, E, float(np.sqrt(f)), steps
        gain = (f - new[3]) / f
        D, Q, r, f = new
        # rows of E to unit norm, D rescaled: the same products, Q and residuals
        norm = np.linalg.norm(E + step.reshape(m, n_c), axis=1)
        E = (E + step.reshape(m, n_c)) / norm[:, None]
        D = D * norm
        steps += 1
        if gain < rtol:
            break
    return D, E, float(np.sqrt(f)), steps
