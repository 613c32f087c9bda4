"""Roger's rational approximation ("ELS"), the baseline of the paper's Fig. 1."""

from __future__ import annotations

import time

import numpy as np

from ..aero import AeroData
from ..approximation import FitResult, finish_result
from ._common import check_size, pick_roots, prepare, single_threaded
from ._terms import build_term_system

__all__ = ["fit_roger"]


@single_threaded
def fit_roger(
    data: AeroData,
    *,
    roots=None,
    lags: int | None = None,
    constraints=None,
    weighting="normalized",
    realization: str = "auto",
) -> FitResult:
    """Fit Roger's form term by term by weighted linear least squares.

    .. math::

        \\tilde Q(\\bar s) = A_0 + A_1 \\bar s + A_2 \\bar s^2
            + \\sum_{p=1}^{m} A_{p+2} \\frac{\\bar s}{\\bar s - r_p}

    with the same constraint options as the minimum-state fit (Eq. 21-23,
    A2 = 0). Every term has its own ``A_{p+2}`` entries, so a state-space realization
    needs one lag state per root per row or per column, whichever is fewer: by rows
    (``D`` stacks identity matrices, ``E = [A_3; ...; A_{m+2}]``, ``m n_rows`` lag
    states, the realization of the paper's AFW: 3 roots x 11 modes = 33) or by
    columns (``D = [A_3 ... A_{m+2}]``, ``E`` stacks identity matrices, ``m n_cols``
    states; the convention of the paper's Fig. 1 and Fig. 8 counts). The result
    evaluates and realizes like a minimum-state result.

    Parameters
    ----------
    data : AeroData
        The table.
    roots : array_like, shape (m,), optional
        Distinct negative roots ``r_p``. Sorted decreasing in the result.
    lags : int, optional
        Number of roots, picked by :func:`msopt.fit.default_roots` (give exactly one of
        ``roots`` and ``lags``).
    constraints : Constraints or ConstraintTable, optional
        Default ``Constraints()`` (match at k = 0, A2 = 0 on gust columns, the
        kinematic limits on rigid-body columns), as for :func:`msopt.fit.fit_als`.
    weighting : {"normalized", "none"}, PhysicalWeighting or ndarray, optional
        Eq. 31 normalization (default), none, physical weights, or user weights of
        shape (n_k, n_rows, n_cols) (:func:`msopt.weights.make_weights`).
    realization : {"auto", "rows", "columns"}, optional
        ``"auto"`` (default) takes the one with fewer lag states,
        ``m min(n_rows, n_cols)`` (rows on a tie).

    Returns
    -------
    FitResult
        ``method = "roger"``, with ``lag_coefficients`` of shape (m, n_rows, n_cols)
        and ``realization``.
    """
    if realization not in ("auto", "rows", "columns"):
        raise ValueError(f"realization must be 'auto', 'rows' or 'columns', got "
                         f"{realization!r}")
    t0 = time.perf_counter()
    table, W, wname = prepare(data, constraints, weighting)
    R = pick_roots(data, roots, lags)
    m = R.size
    check_size(data, table, W, m, form="roger")
    sys = build_term_system(data, table, W, R)
    n_r, n_c, L, _ = sys.Psi.shape
    pinv = np.linalg.pinv(sys.Psi.reshape(n_r * n_c, L, m), rcond=1e-12)
    v = np.einsum("tml,tl->tm", pinv, sys.b.reshape(n_r * n_c, L)).reshape(n_r, n_c, m)
    a = sys.coefficients(v)
    lagc = np.ascontiguousarray(v.transpose(2, 0, 1))  # (m, n_r, n_c)
    if realization == "auto":
        realization = "rows" if n_r <= n_c else "columns"
    if realization == "rows":
        D = np.tile(np.eye(n_r), (1, m))  # (n_r, m n_r)
        E = np.concatenate(list(lagc), axis=0)  # (m n_r, n_c)
        Rx = np.repeat(R, n_r)
        n = n_r
    else:
        D = np.concatenate(list(lagc), axis=1)  # (n_r, m n_c)
        E = np.tile(np.eye(n_c), (m, 1))  # (m n_c, n_c)
        Rx = np.repeat(R, n_c)
        n = n_c
    msg = (f"linear least squares; realized by {realization}: {m} roots x {n} "
           f"{realization} = {m * n} lag states")
    return finish_result(
        data=data, table=table, W=W, weighting=wname, A0=a[..., 0], A1=a[..., 1],
        A2=a[..., 2], D=D, E=E, R=Rx, roots=R, method="roger", history=[], success=True,
        message=msg, nit=1, time_s=time.perf_counter() - t0, status="solved",
        lag_coefficients=lagc, realization=realization,
    )
