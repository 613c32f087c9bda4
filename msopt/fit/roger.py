"""Roger's rational approximation ("ELS"), the baseline of the paper's Fig. 1."""

from __future__ import annotations

import time

import numpy as np

from ..aero import AeroData
from ._common import pick_roots, prepare
from ._terms import build_term_system
from .result import FitResult, finish_result

__all__ = ["fit_roger"]


def fit_roger(
    data: AeroData,
    *,
    roots=None,
    lags: int | None = None,
    constraints=None,
    weighting="normalized",
) -> FitResult:
    """Fit Roger's form term by term by weighted linear least squares.

    .. math::

        \\tilde Q(\\bar s) = A_0 + A_1 \\bar s + A_2 \\bar s^2
            + \\sum_{p=1}^{m} A_{p+2} \\frac{\\bar s}{\\bar s - r_p}

    with the same constraint options as the minimum-state fit (Eq. 21-23,
    A2 = 0). Every term has its own ``A_{p+2}`` entries, so its state-space
    realization needs one lag state per root **per column**: the result reports
    ``n_lag_states = m * n_cols`` (all columns augmented, the convention of the
    paper's Fig. 1 and Fig. 8 for "ELS"), with ``D = [A_3 ... A_{m+2}]`` and
    ``E`` a stack of identity matrices so that it evaluates and realizes like a
    minimum-state result.

    Parameters
    ----------
    data : AeroData
    roots, lags, constraints, weighting
        As for :func:`msopt.fit.fit_als`.

    Returns
    -------
    FitResult
        ``method = "roger"``, with ``lag_coefficients`` of shape (m, n_rows, n_cols).
    """
    t0 = time.perf_counter()
    table, W, wname = prepare(data, constraints, weighting)
    R = pick_roots(data, roots, lags)
    m = R.size
    sys = build_term_system(data, table, W, R)
    n_r, n_c, L, _ = sys.Psi.shape
    pinv = np.linalg.pinv(sys.Psi.reshape(n_r * n_c, L, m), rcond=1e-12)
    v = np.einsum("tml,tl->tm", pinv, sys.b.reshape(n_r * n_c, L)).reshape(n_r, n_c, m)
    a = sys.coefficients(v)
    lagc = np.ascontiguousarray(v.transpose(2, 0, 1))  # (m, n_r, n_c)
    D = np.concatenate(list(lagc), axis=1)  # (n_r, m n_c)
    E = np.tile(np.eye(n_c), (m, 1))  # (m n_c, n_c)
    Rx = np.repeat(R, n_c)
    msg = f"linear least squares, {m} roots x {n_c} columns = {m * n_c} lag states"
    return finish_result(
        data=data, table=table, W=W, weighting=wname, A0=a[..., 0], A1=a[..., 1],
        A2=a[..., 2], D=D, E=E, R=Rx, roots=R, method="roger", history=[], success=True,
        message=msg, nit=1, time_s=time.perf_counter() - t0, status="solved",
        lag_coefficients=lagc,
    )
