"""The fitted rational approximation (:class:`FitResult`, minimum-state form Eq. 4):
evaluation, errors, constraint violations, save and load.

It lies below both the fit engine (:mod:`msopt.fit`, which makes these results) and the
analyses that use them (:mod:`msopt.ase`, :mod:`msopt.flutter`), so that neither depends
on the other.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import OptimizeResult

from ._records import Record
from .aero import AeroData
from .constraints import ConstraintTable

__all__ = ["FitResult", "StartRecord", "SolverStats", "evaluate_approximation", "fit_errors",
           "constraint_violations", "slope_at_zero", "lag_matrix"]


def lag_matrix(roots, chained=None) -> np.ndarray:
    """The matrix R of Eq. 4 from its roots and chains: the roots on the diagonal and,
    above each chained pair ``(l, l + 1)``, ``c_l = sqrt(r_l r_{l+1})`` (upper
    bidiagonal; a Jordan block where chained roots are equal).

    Chained roots span the same approximations as distinct diagonal ones while they
    differ (R is similar to ``diag(roots)``) and stay well conditioned as they meet,
    with the same m lag states (:class:`msopt.fit.lags.LagBasis`).

    Parameters
    ----------
    roots : array_like, shape (m,)
        The roots (negative), in the order of R's rows.
    chained : array_like of bool, shape (m - 1,), optional
        ``chained[l]``: roots l and l + 1 are chained. Default: none (R diagonal).

    Returns
    -------
    ndarray, shape (m, m)

    Raises
    ------
    ValueError
        ``chained`` of the wrong length, or a chained pair that is not of two negative
        roots.
    """
    r = np.asarray(roots, dtype=float).ravel()
    ch = np.zeros(max(r.size - 1, 0), dtype=bool) if chained is None else \
        np.asarray(chained, dtype=bool).ravel()
    if ch.size != max(r.size - 1, 0):
        raise ValueError(f"chained must have m - 1 = {r.size - 1} entries, got {ch.size}")
    if ch.any() and ((r[:-1][ch] >= 0) | (r[1:][ch] >= 0)).any():
        raise ValueError(f"chained roots must be negative, got {r.tolist()}")
    c = np.zeros(ch.size)
    c[ch] = np.sqrt(r[:-1][ch] * r[1:][ch])
    return np.diag(r) + np.diag(c, 1)


def _evaluation_r(roots, chained) -> np.ndarray:
    """R as :func:`evaluate_approximation` takes it: the roots (R diagonal, the closed
    forms), or the matrix where roots are chained."""
    if chained is not None and np.any(chained):
        return lag_matrix(roots, chained)
    return np.asarray(roots)


def evaluate_approximation(A0, A1, A2, D, E, R, k) -> np.ndarray:
    """Evaluate Eq. 18 at ``s_bar = i k``.

    .. math::

        \\tilde Q(ik) = A_0 + A_1 ik - A_2 k^2 + D (ik I - R)^{-1} E\\, ik

    Parameters
    ----------
    A0, A1, A2 : ndarray, shape (n_rows, n_cols)
        The coefficient matrices.
    D : ndarray, shape (n_rows, m)
        The lag matrix D.
    E : ndarray, shape (m, n_cols)
        The lag matrix E.
    R : ndarray, shape (m,) or (m, m)
        The roots (R diagonal), or the matrix R itself (upper bidiagonal where roots
        are chained, :meth:`FitResult.lag_matrix`).
    k : array_like, shape (n,)
        Reduced frequencies.

    Returns
    -------
    ndarray, shape (n, n_rows, n_cols), complex
    """
    k = np.atleast_1d(np.asarray(k, dtype=float))
    s = 1j * k
    R = np.asarray(R)
    base = A0[None] + s[:, None, None] * A1[None] + (s**2)[:, None, None] * A2[None]
    if R.ndim == 2:  # (s I - R)^-1 E s by one solve per point
        m = R.shape[0]
        lhs = s[:, None, None] * np.eye(m)[None] - R[None]
        rhs = np.broadcast_to(np.asarray(E, dtype=complex)[None], (s.size, *np.shape(E)))
        X = np.linalg.solve(lhs, rhs) * s[:, None, None]
        return base + np.einsum("im,lmj->lij", D, X)
    lag = s[:, None] / (s[:, None] - R[None, :])  # (n, m)
    return base + np.einsum("im,lm,mj->lij", D, lag, E)


def fit_errors(data: AeroData, Qfit: np.ndarray, W: np.ndarray) -> dict:
    """Errors of an approximation evaluated at the tabulated k (Eq. 30, Fig. 6).

    Parameters
    ----------
    data : AeroData
        The table; its ``Q`` has shape (n_k, n_rows, n_cols).
    Qfit : ndarray, shape (n_k, n_rows, n_cols), complex
        The approximation at the tabulated k (:func:`evaluate_approximation`).
    W : ndarray, shape (n_k, n_rows, n_cols)
        Weights of the errors ``|Q~ - Q|`` (or any array that broadcasts to that shape).

    Returns
    -------
    dict
        ``eps_total`` (Eq. 30), ``column_errors`` (n_cols,), ``term_errors``
        (n_rows, n_cols), each a square root of the weighted squared errors summed
        over the indices that are not kept.
    """
    e2 = (np.abs(Qfit - data.Q) * W) ** 2
    return {
        "eps_total": float(np.sqrt(e2.sum())),
        "column_errors": np.sqrt(e2.sum(axis=(0, 1))),
        "term_errors": np.sqrt(e2.sum(axis=0)),
    }


def slope_at_zero(A1, D, E, R) -> np.ndarray:
    """``dQ~/d(ik)`` at k = 0: ``A1 - D R^-1 E`` (real, (n_rows, n_cols)).

    The derivative of Eq. 18 with respect to ``s_bar = i k`` at ``s_bar = 0``.

    Parameters
    ----------
    A1 : array_like, shape (n_rows, n_cols)
        Coefficient of ``s_bar`` in Eq. 18.
    D : array_like, shape (n_rows, m)
        The lag matrix D.
    E : array_like, shape (m, n_cols)
        The lag matrix E.
    R : array_like, shape (m,) or (m, m)
        The roots (non-zero; R diagonal), or the matrix R (chained roots).

    Returns
    -------
    ndarray, shape (n_rows, n_cols)
        The slope ``A1 - D R^-1 E``.
    """
    R = np.asarray(R)
    if R.ndim == 2:
        return np.asarray(A1) - np.asarray(D) @ np.linalg.solve(R, np.asarray(E))
    return np.asarray(A1) - (np.asarray(D) / R[None, :]) @ np.asarray(E)


def constraint_violations(data: AeroData, table: ConstraintTable, Qfit, A2, *,
                          A0=None, slope=None) -> dict:
    """Absolute violation of each kind of constraint (max over terms).

    Parameters
    ----------
    data, table
        The table and the constraints in force.
    Qfit : ndarray, shape (n_k, n_rows, n_cols)
        The approximation at the tabulated k.
    A2, A0 : ndarray, shape (n_rows, n_cols)
    slope : ndarray, shape (n_rows, n_cols)
        ``dQ~/d(ik)`` at k = 0 (:func:`slope_at_zero`).

    Returns
    -------
    dict
        ``k0``, ``kf``, ``kg``, ``a2_zero``, ``slope``: the largest ``|Q~ - Q|`` of the
        matched part (``|A0 - target|`` on rigid-body columns, ``|A2|``, the slope's
        deviation) over the terms that carry that constraint; 0 where none.
    """
    out = {}
    dQ = Qfit - data.Q
    k0_data = table.k0 & ~table.a0_set
    v = 0.0
    if k0_data.any():
        v = float(np.abs(dQ[table.k0_index].real[k0_data]).max())
    if table.a0_set.any() and A0 is not None:
        v = max(v, float(np.abs(A0 - table.a0_target)[table.a0_set].max()))
    out["k0"] = v
    for name, idx, part in (("kf", table.kf_index, np.real), ("kg", table.kg_index, np.imag)):
        sel = idx >= 0
        if sel.any():
            ii, jj = np.nonzero(sel)
            out[name] = float(np.abs(part(dQ[idx[sel], ii, jj])).max())
        else:
            out[name] = 0.0
    out["a2_zero"] = float(np.abs(A2[table.a2_zero]).max()) if table.a2_zero.any() else 0.0
    out["slope"] = 0.0
    if table.slope_set.any() and slope is not None:
        out["slope"] = float(np.abs(slope - table.slope_target)[table.slope_set].max())
    return out


_ARRAYS = ("A0", "A1", "A2", "D", "E", "R", "roots", "weights", "history",
           "column_errors", "term_errors")
_SCALARS = ("method", "weighting", "eps_total", "max_constraint_violation", "success",
            "status", "message", "nit", "time_s", "n_lag_states")
# solver records of fit_nlp (and Roger's realization); JSON values, kept by save/load
_RECORDS = ("solver_status", "ipopt", "starts", "warm_start_eps", "extra_violations",
            "free_roots", "best_start", "root_activity", "root_bounds", "min_gap",
            "realization")


@dataclass(frozen=True)
class StartRecord(Record):
    """One start of a joint NLP fit (:func:`~msopt.fit.fit_nlp`); reads as a mapping too.

    Parameters
    ----------
    start : int
        Index of the start (0: the given or default roots; then the seeded random ones).
    initial_roots : sequence of float
        The roots the start began from (stored as a tuple of float).
    warm_start_eps : float
        eps_t of the start's warm start as handed to Ipopt (ALS, refined by variable
        projection unless ``NLPSettings.varpro_max_iter = 0``).
    eps_total : float
        eps_t where Ipopt stopped (Eq. 30).
    roots : sequence of float
        The roots where Ipopt stopped (stored as a tuple of float).
    status : str
        Ipopt's return status (e.g. ``"Solve_Succeeded"``).
    success : bool
        Ipopt converged at a feasible point (``Search_Direction_Becomes_Too_Small`` at
        the warm start counts: no direction lowers eps_t there).
    iterations : int
        Ipopt iterations.
    constraint_violation : float
        Largest constraint violation where Ipopt stopped.
    time_s : float
        Wall time of the start in seconds (warm start, variable projection and Ipopt).
    """

    start: int
    initial_roots: tuple
    warm_start_eps: float
    eps_total: float
    roots: tuple
    status: str
    success: bool
    iterations: int
    constraint_violation: float
    time_s: float

    def __post_init__(self) -> None:
        for name in ("initial_roots", "roots"):
            object.__setattr__(self, name, tuple(float(v) for v in getattr(self, name)))

    def to_dict(self) -> dict:
        out = asdict(self)
        out["initial_roots"], out["roots"] = list(self.initial_roots), list(self.roots)
        return out


@dataclass(frozen=True)
class SolverStats(Record):
    """Ipopt's statistics of the start a joint NLP fit kept; reads as a mapping too.

    Parameters
    ----------
    status : str
        Ipopt's return status in that start.
    iterations : int
        Ipopt iterations in that start.
    objective : float
        eps_t squared (Eq. 30) at the result.
    constraint_violation : float
        Largest constraint violation at the result.
    time_s : float
        Wall time of that start in seconds (warm start, variable projection and Ipopt).
    """

    status: str
    iterations: int
    objective: float
    constraint_violation: float
    time_s: float


def _plain(v):
    """A JSON-ready copy of a record (numpy scalars and arrays to Python values)."""
    if isinstance(v, Record):
        return _plain(v.to_dict())
    if isinstance(v, dict):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, np.ndarray):
        return _plain(v.tolist())
    if isinstance(v, np.generic):
        return v.item()
    return v


class FitResult(OptimizeResult):
    """Rational approximation of a table, in minimum-state form (Eq. 4).

    Attributes
    ----------
    A0, A1, A2 : ndarray, shape (n_rows, n_cols)
    D : ndarray, shape (n_rows, n_lag_states)
    E : ndarray, shape (n_lag_states, n_cols)
    R : ndarray, shape (n_lag_states,)
        Diagonal of R. For the minimum-state fits ``R = roots``; for Roger's form
        every root is repeated once per row or per column, whichever is fewer
        (``n_lag_states = m * min(n_rows, n_cols)``; see :func:`msopt.fit.fit_roger`).
    chained : ndarray of bool, shape (n_lag_states - 1,)
        ``chained[l]``: roots l and l + 1 are chained, R has ``sqrt(r_l r_{l+1})`` above
        them (:func:`lag_matrix`); equal chained roots form a Jordan block (confluent
        lag terms ``s / (s - r)^j``). All False for a diagonal R.
    roots : ndarray, shape (m,)
        The denominator roots, sorted decreasing (closest to 0 first); chained roots
        may be equal.
    n_lag_states : int
        Aerodynamic lag states of the state-space realization.
    method : str
        ``"als"``, ``"roger"`` or ``"nlp"``.
    weighting : str
        ``"none"``, ``"normalized"``, ``"physical"``, ``"mixed"`` or ``"user"``.
    weights : ndarray, shape (n_k, n_rows, n_cols)
    eps_total : float
        Eq. 30.
    column_errors : ndarray, shape (n_cols,)
    term_errors : ndarray, shape (n_rows, n_cols)
    constraint_violations : dict
        Largest violation per constraint kind (see :func:`constraint_violations`).
    max_constraint_violation : float
    history : ndarray
        ``eps_total`` after each D -> E -> D cycle (ALS) or empty.
    success : bool
    status : str
        Why the fit stopped: ALS ``"converged"``, ``"cycle cap"`` or
        ``"ill-conditioned"``; the NLP's Ipopt return status; Roger ``"solved"``.
    message : str
    nit : int
        Iterations (cycles for ALS).
    time_s : float
        Wall time of the fit.
    data : AeroData
        The table that was fitted.
    constraints : ConstraintTable
        The constraints in force.
    lag_coefficients : ndarray, shape (m, n_rows, n_cols), only for ``method="roger"``

    The NLP (:func:`msopt.fit.fit_nlp`) adds ``solver_status`` (Ipopt's return status),
    ``ipopt`` (status, iterations, objective, constraint violation, time of the best
    start), ``starts`` (one record per start), ``warm_start_eps``, ``extra_violations``
    (per extra constraint), ``free_roots``, ``best_start`` and, with free roots,
    ``root_bounds``, ``min_gap`` (the minimum relative root gap used) and
    ``root_activity``. :meth:`save` and :meth:`load` keep all of them.
    """

    def __repr__(self) -> str:
        return (
            f"FitResult(method={self.get('method')!r}, n_lag_states={self.get('n_lag_states')}, "
            f"eps_total={self.get('eps_total', float('nan')):.6g}, "
            f"success={self.get('success')}, message={self.get('message')!r})"
        )

    def lag_matrix(self) -> np.ndarray:
        """The matrix R of Eq. 4, shape (n_lag_states, n_lag_states): ``diag(R)``, with
        the chained pairs' entries above the diagonal (:func:`lag_matrix`)."""
        return lag_matrix(self.R, self.get("chained"))

    @property
    def coalesced(self) -> list[tuple[int, int]]:
        """The chains of R: ``(first, last)`` root index of each group of chained roots
        (empty for a diagonal R)."""
        ch = np.asarray(self.get("chained", np.zeros(0, dtype=bool)), dtype=bool)
        out, start = [], None
        for lv, c in enumerate(ch):
            if c and start is None:
                start = lv
            if not c and start is not None:
                out.append((start, lv))
                start = None
        if start is not None:
            out.append((start, ch.size))
        return out

    def gust_term_errors(self) -> dict:
        """The fit quality of each term of the gust columns: ``max_k |Q~ - Q|`` relative
        to ``max_k |Q|`` of the term (unweighted, so the same in any units and for any
        weighting), and the tabulated k where it is largest.

        Returns
        -------
        dict
            Gust column label -> row label -> ``{"max_rel_error": e, "k": k}``; empty
            without gust columns. Terms whose tabulated values are all below 1e-9 of the
            column's largest (zero by symmetry) are left out.
        """
        d = self.data
        if not d.n_g:
            return {}
        Qf = self.evaluate(d.k)
        out = {}
        for j in range(d.n_s + d.n_c, d.n_cols):
            rows = {}
            col = float(np.abs(d.Q[:, :, j]).max())
            for i in range(d.n_rows):
                err = np.abs(Qf[:, i, j] - d.Q[:, i, j])
                scale = float(np.abs(d.Q[:, i, j]).max())
                if not scale > 1e-9 * col:  # zero by symmetry (round-off): no error to tell
                    continue
                ell = int(np.argmax(err))
                rows[d.row_labels[i]] = {"max_rel_error": float(err[ell] / scale),
                                         "k": float(d.k[ell])}
            out[d.col_labels[j]] = rows
        return out

    def evaluate(self, k) -> np.ndarray:
        """Approximation ``Q~(ik)`` at any reduced frequencies (:func:`evaluate_approximation`).

        Parameters
        ----------
        k : float or array_like, shape (n,)
            Reduced frequencies ``omega b / V``, any values (not only the tabulated ones).

        Returns
        -------
        ndarray, shape (n, n_rows, n_cols), complex

        Raises
        ------
        ValueError
            A reduced frequency that is not a finite real number.
        """
        kk = np.atleast_1d(np.asarray(k))
        if np.iscomplexobj(kk) or not np.issubdtype(kk.dtype, np.number) \
                or not np.isfinite(kk).all():
            raise ValueError(f"k must be finite real numbers, got {kk!r}")
        if kk.ndim != 1:
            raise ValueError(f"k must be a scalar or a 1-d array, got shape {kk.shape}")
        return evaluate_approximation(self.A0, self.A1, self.A2, self.D, self.E,
                                      _evaluation_r(self.R, self.get("chained")), k)

    def weighted_magnitudes(self) -> np.ndarray:
        """Eq. 32 for the weights of this fit."""
        return self.weights * np.abs(self.data.Q)

    def summary(self) -> dict:
        """JSON-serialisable summary (the fields of ``msopt fit --json``)."""
        return {
            "method": self.method,
            "weighting": self.weighting,
            "n_lag_states": int(self.n_lag_states),
            "roots": [float(r) for r in self.roots],
            "root_activity": list(self.get("root_activity", [])),
            "chained": [bool(c) for c in self.get("chained", [])],
            "solver_status": self.get("solver_status"),  # NLP only, else None
            "starts": _plain(self.get("starts")),
            "warm_start_eps": self.get("warm_start_eps"),
            "extra_violations": {k: float(v) for k, v in self.get("extra_violations",
                                                                  {}).items()},
            "eps_total": float(self.eps_total),
            "column_errors": [float(x) for x in self.column_errors],
            "gust_term_errors": self.gust_term_errors(),
            "max_constraint_violation": float(self.max_constraint_violation),
            "constraint_violations": {k: float(v) for k, v in self.constraint_violations.items()},
            "success": bool(self.success),
            "status": str(self.get("status", "")),
            "message": str(self.message),
            "iterations": int(self.nit),
            "time_s": float(self.time_s),
        }

    def to_arrays(self) -> dict:
        """The arrays :meth:`save` writes (matrices, errors, records as JSON, the
        constraints and the table), by key; :meth:`from_arrays` reads them back.

        Returns
        -------
        dict of str to ndarray
        """
        from .io import aero_to_arrays

        arrays = {name: np.asarray(self[name]) for name in _ARRAYS}
        meta = {name: self.get(name, "") for name in _SCALARS}
        meta["success"] = bool(meta["success"])
        meta["nit"] = int(meta["nit"])
        meta["n_lag_states"] = int(meta["n_lag_states"])
        meta["constraint_violations"] = self.constraint_violations
        meta["extra"] = {k: v for k, v in self.get("extra", {}).items()}
        meta["records"] = {k: _plain(self[k]) for k in _RECORDS if k in self}
        arrays["meta_json"] = np.asarray(json.dumps(meta))
        for key, val in self.constraints.as_arrays().items():
            arrays["con_" + key] = val
        for key, val in aero_to_arrays(self.data).items():
            arrays["data_" + key] = val
        if "lag_coefficients" in self:
            arrays["lag_coefficients"] = self.lag_coefficients
        arrays["chained"] = np.asarray(self.get("chained", np.zeros(max(np.size(self.R) - 1, 0))),
                                       dtype=bool)
        return arrays

    def save(self, path: str | os.PathLike) -> Path:
        """Write the result (and the table it was fitted to) to an ``.npz`` file.

        Parameters
        ----------
        path : str or os.PathLike
            The file, written at exactly this name (no suffix is added) and replaced if
            it exists, as a whole (written beside it, then renamed).

        Returns
        -------
        Path
            ``path`` as a :class:`~pathlib.Path`.
        """
        return save_arrays(path, self.to_arrays())

    @classmethod
    def from_arrays(cls, z: dict, source: str = "") -> FitResult:
        """The result of :meth:`to_arrays`'s arrays.

        Parameters
        ----------
        z : mapping of str to ndarray
            The arrays, by key (as written by :meth:`save`).
        source : str, optional
            Where they come from, for error messages (a file name).

        Returns
        -------
        FitResult

        Raises
        ------
        ValueError
            A key is missing (not a saved fit).
        """
        from .io import aero_from_arrays

        missing = [n for n in (*_ARRAYS, "meta_json") if n not in z]
        if missing:
            raise ValueError(f"{source!r} is not a msopt fit file: missing key(s) {missing}")
        res = cls({name: z[name] for name in _ARRAYS})
        meta = json.loads(str(z["meta_json"]))
        res.update({k: v for k, v in meta.items() if k not in ("extra", "records")})
        res["extra"] = meta.get("extra", {})
        records = meta.get("records", {})
        if "root_bounds" in records and records["root_bounds"] is not None:
            records["root_bounds"] = tuple(records["root_bounds"])
        if isinstance(records.get("ipopt"), dict):
            records["ipopt"] = SolverStats(**records["ipopt"])
        if isinstance(records.get("starts"), list):
            records["starts"] = [StartRecord(**r) for r in records["starts"]]
        res.update(records)
        res["constraints"] = ConstraintTable.from_arrays(
            {k[4:]: v for k, v in z.items() if k.startswith("con_")}
        )
        res["data"] = aero_from_arrays(
            {k[5:]: v for k, v in z.items() if k.startswith("data_")}, source=source
        )
        if "lag_coefficients" in z:
            res["lag_coefficients"] = z["lag_coefficients"]
        # files written before chained roots existed: R diagonal
        n = max(np.size(res["R"]) - 1, 0)
        res["chained"] = np.asarray(z["chained"], dtype=bool) if "chained" in z else \
            np.zeros(n, dtype=bool)
        if res["chained"].shape != (n,):
            raise ValueError(f"{source!r}: chained has shape {res['chained'].shape}, expected "
                             f"({n},) for {n + 1} lag states")
        return res

    @classmethod
    def load(cls, path: str | os.PathLike) -> FitResult:
        """Read a result written by :meth:`save`.

        Parameters
        ----------
        path : str or os.PathLike
            A file written by :meth:`save`.

        Returns
        -------
        FitResult
            Every field :meth:`save` kept, the table ``data`` and the ``constraints``
            included; ``ipopt`` and ``starts`` as :class:`SolverStats` and
            :class:`StartRecord`.

        Raises
        ------
        ValueError
            If the file cannot be read as ``.npz`` or is not a saved fit (a key is
            missing).
        """
        return cls.from_arrays(load_arrays(path), source=str(path))


def save_arrays(path: str | os.PathLike, arrays: dict) -> Path:
    """Write ``arrays`` to a compressed ``.npz`` file at exactly ``path``, as a whole
    (written beside it, then renamed: a reader or an interrupted write never sees half a
    file).

    Parameters
    ----------
    path : str or os.PathLike
        The file (no suffix is added), replaced if it exists.
    arrays : dict of str to array_like
        The arrays by key.

    Returns
    -------
    Path
        ``path`` as a :class:`~pathlib.Path`.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as fh:  # a file object: numpy adds no ".npz" to the name
            np.savez_compressed(fh, **arrays)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def load_arrays(path: str | os.PathLike) -> dict:
    """Every array of an ``.npz`` file, by key (pickles refused).

    Parameters
    ----------
    path : str or os.PathLike
        The file.

    Returns
    -------
    dict of str to ndarray

    Raises
    ------
    ValueError
        The file cannot be read as ``.npz`` (the message names it).
    """
    try:
        with open(Path(path), "rb") as fh, np.load(fh, allow_pickle=False) as npz:
            return {key: npz[key] for key in npz.files}
    except Exception as exc:  # zipfile/format errors come in many types
        raise ValueError(f"cannot read fit file {str(path)!r}: {exc}") from None


def finish_result(
    *, data: AeroData, table: ConstraintTable, W: np.ndarray, weighting: str,
    A0, A1, A2, D, E, R, roots, method: str, history, success: bool, message: str,
    nit: int, time_s: float, status: str = "", chained=None, **extra,
) -> FitResult:
    """Assemble a :class:`FitResult`, computing the errors from the matrices (R from
    the roots ``R`` and the ``chained`` pairs, :func:`lag_matrix`)."""
    R = np.asarray(R, dtype=float)
    ch = np.zeros(max(R.size - 1, 0), dtype=bool) if chained is None else \
        np.asarray(chained, dtype=bool).copy()
    Rm = _evaluation_r(R, ch)
    Qfit = evaluate_approximation(A0, A1, A2, D, E, Rm, data.k)
    err = fit_errors(data, Qfit, W)
    viol = constraint_violations(data, table, Qfit, A2, A0=A0,
                                 slope=slope_at_zero(A1, D, E, Rm))
    res = FitResult(
        A0=A0, A1=A1, A2=A2, D=D, E=E, R=R, chained=ch,
        roots=np.asarray(roots, dtype=float), n_lag_states=int(np.size(R)), method=method,
        weighting=weighting, weights=W, eps_total=err["eps_total"],
        column_errors=err["column_errors"], term_errors=err["term_errors"],
        constraint_violations=viol, max_constraint_violation=max(viol.values()),
        history=np.asarray(history, dtype=float), success=bool(success), status=status,
        message=message,
        nit=int(nit), time_s=float(time_s), data=data, constraints=table, extra={},
    )
    res.update(extra)
    return res
