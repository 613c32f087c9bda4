"""Minimum-state fit by alternating least squares (Karpel 1990, Eq. 24-30)."""

from __future__ import annotations

import logging
import time
import warnings
from dataclasses import dataclass

import numpy as np

from .._options import integer, real_number
from ..aero import AeroData, _floats
from ..approximation import FitResult, finish_result
from ._common import check_size, pick_roots, prepare, single_threaded
from ._terms import TermSystem, build_term_system

__all__ = ["fit_als", "default_D", "initial_D"]

log = logging.getLogger(__name__)


def default_D(n_rows: int, m: int) -> np.ndarray:
    """The paper's default initial D (text after Eq. 29).

    Zeros with ``D[i, i] = 1``; when ``n_rows > m`` the rows beyond ``m`` wrap,
    ``D[m + i, i] = 1``; when ``m > n_rows`` the columns beyond ``n_rows`` wrap,
    ``D[i, n_rows + i] = 1``. (The OCR copy of the paper prints the indices
    ``D_(n+i)i`` and ``D_i(m+i)``, which fall outside the matrix; this is the
    reading that keeps them inside.)

    Parameters
    ----------
    n_rows : int
        Number of rows of the table (rows of D), >= 1.
    m : int
        Number of roots (columns of D), >= 1.

    Returns
    -------
    ndarray, shape (n_rows, m)
        Ones at ``(i mod n_rows, i mod m)`` for ``i < max(n_rows, m)``, zeros elsewhere.
    """
    D = np.zeros((n_rows, m))
    for i in range(max(n_rows, m)):
        D[i % n_rows, i % m] = 1.0
    return D


def initial_D(data: AeroData, W: np.ndarray, m: int) -> np.ndarray:
    """Default initial D: the leading left singular vectors of the weighted table.

    ``X = [W_l Re Q_l, W_l Im Q_l]_l`` side by side (n_rows x 2 n_k n_cols); column p
    of D is the ``(p mod r)``-th left singular vector of X (r = rank, at most
    n_rows), the directions in which the rows of the table vary most. Unlike the
    paper's identity-like default (:func:`default_D`) it transforms with the data:
    flipping the sign of a mode (its row and column of Q) flips the same row of D,
    so the fit does not depend on the arbitrary signs of the mode shapes.

    Parameters
    ----------
    data : AeroData
        The table; ``Q`` has shape (n_k, n_rows, n_cols).
    W : ndarray, shape (n_k, n_rows, n_cols)
        The weights of the fit (Eq. 30), applied to ``Q`` before the decomposition.
    m : int
        Number of roots (columns of D), >= 1.

    Returns
    -------
    ndarray, shape (n_rows, m)
        Unit columns: the left singular vectors in order, repeated cyclically when
        ``m > r``.
    """
    Q = np.asarray(data.Q) * W
    X = np.concatenate([Q.real, Q.imag], axis=0).transpose(1, 0, 2).reshape(data.n_rows, -1)
    U, sv, _ = np.linalg.svd(X, full_matrices=False)
    r = max(1, int(np.sum(sv > 1e-12 * max(sv[0], 1e-300))))
    return U[:, np.arange(m) % r].copy()


class _Normal:
    """The per-term products ``Psi^T Psi`` and ``Psi^T b`` of the reduced systems, computed
    once per fit: the E and D steps then assemble each column's or row's m x m normal
    matrix from them in O(n_rows n_cols m^2) instead of stacking its (n L x m) system.
    A normal matrix is used only when it is well conditioned (condition number below
    1e6, so the solution keeps about ten digits); otherwise that column or row is solved
    from its stacked system by LAPACK's least squares (SVD), as before."""

    COND_MAX = 1e6

    def __init__(self, sys: TermSystem):
        self.sys = sys
        self.P = np.einsum("ijlp,ijlq->ijpq", sys.Psi, sys.Psi)  # (n_r, n_c, m, m)
        self.c = np.einsum("ijlp,ijl->ijp", sys.Psi, sys.b)  # (n_r, n_c, m)

    def _solve(self, G, h, stacked):
        w, V = np.linalg.eigh(G)  # (n, m), (n, m, m); ascending eigenvalues
        top = np.maximum(w[:, -1], 1e-300)
        ok = w[:, 0] > top / self.COND_MAX
        x = np.empty(h.shape)
        if ok.any():
            y = np.einsum("tqp,tq->tp", V[ok], h[ok]) / w[ok]
            x[ok] = np.einsum("tpq,tq->tp", V[ok], y)
        for t in np.flatnonzero(~ok):
            A, b = stacked(t)
            x[t] = np.linalg.lstsq(A, b, rcond=None)[0]
        return x

    def solve_E(self, D: np.ndarray) -> np.ndarray:
        """Eq. 26-27: each column E_j by weighted least squares for fixed D."""
        sys = self.sys
        n_r, n_c, L, m = sys.Psi.shape
        G = np.einsum("ipq,ijpq->jpq", D[:, :, None] * D[:, None, :], self.P)
        h = np.einsum("ip,ijp->jp", D, self.c)

        def stacked(j):
            return (sys.Psi[:, j] * D[:, None, :]).reshape(n_r * L, m), sys.b[:, j].ravel()

        return self._solve(G, h, stacked).T

    def solve_D(self, E: np.ndarray) -> np.ndarray:
        """Eq. 28-29: each row D_i by weighted least squares for fixed E."""
        sys = self.sys
        n_r, n_c, L, m = sys.Psi.shape
        Et = E.T  # (n_c, m)
        G = np.einsum("jpq,ijpq->ipq", Et[:, :, None] * Et[:, None, :], self.P)
        h = np.einsum("jp,ijp->ip", Et, self.c)

        def stacked(i):
            return (sys.Psi[i] * Et[:, None, :]).reshape(n_c * L, m), sys.b[i].ravel()

        return self._solve(G, h, stacked)


def _rebalance(D: np.ndarray, E: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fix the gauge ``D S, S^-1 E`` so that column p of D and row p of E have
    equal norms (the product, hence the error, is unchanged)."""
    dn = np.linalg.norm(D, axis=0)
    en = np.linalg.norm(E, axis=1)
    ok = (dn > 0) & (en > 0)
    s = np.ones_like(dn)
    s[ok] = np.sqrt(en[ok] / dn[ok])
    return D * s, E / s[:, None]


def lag_products(D: np.ndarray, E: np.ndarray) -> np.ndarray:
    """``v_ij = D_i * E_j`` elementwise: shape (n_rows, n_cols, m)."""
    return D[:, None, :] * E.T[None, :, :]


def _cycle_cap(max_cycles, max_iter, rtol):
    """Check the stopping options of :func:`fit_als`; return the cycle cap.

    ``max_iter``, the deprecated name, replaces ``max_cycles`` when given (with a
    DeprecationWarning that points at the caller of :func:`fit_als`). The value is
    returned as given, so that messages print it unchanged.
    """
    if max_iter is not None:
        warnings.warn("fit_als(max_iter=...) is deprecated: the ALS cycle cap is max_cycles",
                      DeprecationWarning, stacklevel=4)
        max_cycles = max_iter
    try:
        ok = integer("max_cycles", max_cycles) >= 1
    except TypeError:
        ok = False
    if not ok:
        raise ValueError(f"max_cycles must be an integer >= 1, got {max_cycles!r}")
    if not real_number("rtol", rtol, finite=False) >= 0:
        raise ValueError(f"rtol must be >= 0, got {rtol}")
    return max_cycles


def _start_D(data: AeroData, W: np.ndarray, m: int, D0, given) -> np.ndarray:
    """The initial D of :func:`fit_als`, shape (n_rows, m).

    :func:`initial_D` when ``D0`` is None; otherwise ``D0`` in the leading columns
    and the default ones after it, reordered from the caller's root order
    (``given``, or None when the roots were picked) to the decreasing order of R.
    """
    if D0 is None:
        return initial_D(data, W, m)
    D0 = _floats("D0", D0)
    if D0.ndim != 2 or D0.shape[0] != data.n_rows or D0.shape[1] > m:
        raise ValueError(
            f"D0 must have shape ({data.n_rows}, m0) with m0 <= m = {m}, got {D0.shape}"
        )
    if not np.isfinite(D0).all():
        raise ValueError("D0 has non-finite entries")
    D = initial_D(data, W, m)
    D[:, : D0.shape[1]] = D0
    if given is not None:
        # columns follow the caller's root order; R is sorted decreasing
        order = np.argsort(-given, kind="stable")
        D = D[:, order]
    return D


@dataclass(frozen=True)
class _Cycles:
    """The outcome of the D -> E -> D cycles of :func:`fit_als`.

    Attributes
    ----------
    D, E : ndarray
        The last iterates, shapes (n_rows, m) and (m, n_cols).
    history : list of float
        eps_t (Eq. 30) after each cycle.
    converged : bool
        Whether the rtol rule stopped the cycles.
    increased : float
        The largest relative rise of eps_t in one cycle beyond round-off (0 if none).
    """

    D: np.ndarray
    E: np.ndarray
    history: list[float]
    converged: bool
    increased: float


def _run_cycles(sys: TermSystem, D: np.ndarray, max_cycles, rtol: float,
                floor: float) -> _Cycles:
    """Alternate Eq. 26-27 (E for fixed D) and Eq. 28-29 (D for fixed E) from ``D``.

    Stops when ``(eps_prev - eps) <= rtol * eps_prev`` or after ``max_cycles``
    cycles; a rise of eps_t by more than ``floor`` (its round-off) is recorded.
    """
    history: list[float] = []
    converged = False
    increased = 0.0
    E = None
    normal = _Normal(sys)
    for it in range(int(max_cycles)):
        E = normal.solve_E(D)
        D = normal.solve_D(E)
        D, E = _rebalance(D, E)
        eps = sys.eps_total(lag_products(D, E))
        if history:
            prev = history[-1]
            if eps > prev and eps - prev > floor:
                increased = max(increased, (eps - prev) / prev)
            if prev - eps <= rtol * prev:
                history.append(eps)
                converged = True
                break
        history.append(eps)
        log.debug("ALS cycle %d: eps_t = %.6g", it + 1, eps)
    return _Cycles(D=D, E=E, history=history, converged=converged, increased=increased)


def _outcome(run: _Cycles, max_cycles, rtol: float) -> tuple[str, str]:
    """The ``status`` and ``message`` of :func:`fit_als` for its cycles ``run``."""
    history = run.history
    nit = len(history)
    if run.converged:
        status = "converged"
        msg = f"converged: relative improvement of eps_t below rtol = {rtol:g} after {nit} cycles"
    else:
        status = "cycle cap"
        tail = history[-min(11, nit):]
        rate = (tail[0] - tail[-1]) / (tail[0] * max(len(tail) - 1, 1)) if len(tail) > 1 else 0.0
        msg = (
            f"stopped at the cycle cap max_cycles = {max_cycles} with eps_t = {history[-1]:.6g}, "
            f"still improving by {rate:.2g} per cycle (relative, last {len(tail) - 1} cycles): "
            f"the normal slow tail of alternating least squares. Raise max_cycles, or refine "
            f"with the joint NLP (fit_nlp), which does not stall on ALS plateaus"
        )
    if run.increased > 1e-8:
        status = "ill-conditioned"
        msg += (
            f"; eps_t increased by {run.increased:.2e} (relative) in a cycle: the least-squares "
            f"problems are ill-conditioned (too many roots for the data?)"
        )
    return status, msg


@single_threaded
def fit_als(
    data: AeroData,
    *,
    roots=None,
    lags: int | None = None,
    constraints=None,
    weighting="normalized",
    D0: np.ndarray | None = None,
    max_cycles: int = 500,
    rtol: float = 1e-7,
    max_iter: int | None = None,
) -> FitResult:
    """Fit the minimum-state approximation with fixed roots by alternating least squares.

    Solves Eq. 24 in the weighted least-squares sense: for the current D each
    column of E (Eq. 26-27), then for that E each row of D (Eq. 28-29); one
    D -> E -> D cycle per iteration, until the relative improvement of the total
    error (Eq. 30) falls below ``rtol`` or ``max_cycles`` cycles have run. The
    coefficients A0, A1, A2 follow from the constraints (Eq. 21-23) or, where a
    term leaves some of them free, from the same least squares.

    Parameters
    ----------
    data : AeroData
        The table.
    roots : array_like, shape (m,), optional
        Distinct negative roots (diagonal of R). Sorted decreasing in the result.
    lags : int, optional
        Number of roots, picked by :func:`msopt.fit.default_roots` (give exactly
        one of ``roots`` and ``lags``).
    constraints : Constraints or ConstraintTable, optional
        Default ``Constraints()`` (match at k = 0; A2 = 0 on gust columns).
    weighting : {"normalized", "none"} or ndarray, shape (n_k, n_rows, n_cols)
        Eq. 31 normalization (default), none, or user weights.
    D0 : ndarray, shape (n_rows, m0), optional
        Initial D, columns in the order of ``roots`` as given. With ``m0 < m``
        the missing columns are the default ones (the paper's m -> m + 3
        procedure); default :func:`initial_D` (sign-covariant; the paper's own
        default, which depends on the signs of the modes, is
        ``D0=default_D(n_rows, m)``).
    max_cycles : int
        Cap on D -> E -> D cycles.
    rtol : float
        Stop when ``(eps_prev - eps) <= rtol * eps_prev``.
    max_iter : int, optional
        Former name of ``max_cycles`` (deprecated: ``max_iter`` is Ipopt's iteration
        cap in :func:`~msopt.fit.fit_nlp`); gives a DeprecationWarning.

    Returns
    -------
    FitResult
        ``history`` holds eps_t after each cycle (the paper's Fig. 2); ``status`` is
        ``"converged"`` (the rtol rule), ``"cycle cap"`` (``max_cycles`` cycles: a valid
        fit on the slow tail, ``success`` stays True and the message gives the rate of
        improvement) or ``"ill-conditioned"`` (eps_t rose in a cycle: ``success`` is
        False, with a RuntimeWarning).

    Examples
    --------
    >>> from problems import typical_section
    >>> data = typical_section.load().aero
    >>> res = fit_als(data, roots=[-0.1, -0.4, -1.2])
    >>> res.n_lag_states, round(res.eps_total, 4), res.status
    (3, 0.0591, 'converged')
    """
    t0 = time.perf_counter()
    table, W, wname = prepare(data, constraints, weighting)
    R = pick_roots(data, roots, lags)
    given = None if roots is None else np.atleast_1d(np.asarray(roots, dtype=float))
    m = R.size
    check_size(data, table, W, m)
    max_cycles = _cycle_cap(max_cycles, max_iter, rtol)
    D = _start_D(data, W, m, D0, given)

    sys = build_term_system(data, table, W, R)
    floor = 1e-10 * float(np.sqrt(np.sum((W * np.abs(data.Q)) ** 2)))  # round-off of eps_t
    run = _run_cycles(sys, D, max_cycles, rtol, floor)
    D, E = run.D, run.E
    a = sys.coefficients(lag_products(D, E))
    status, msg = _outcome(run, max_cycles, rtol)
    if status == "ill-conditioned":
        warnings.warn(msg, RuntimeWarning, stacklevel=3)
    return finish_result(
        data=data, table=table, W=W, weighting=wname, A0=a[..., 0], A1=a[..., 1],
        A2=a[..., 2], D=D, E=E, R=R, roots=R, method="als", history=run.history,
        success=status != "ill-conditioned", message=msg, nit=len(run.history),
        time_s=time.perf_counter() - t0, status=status,
    )
