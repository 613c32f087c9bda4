"""Roger vs minimum-state ALS vs joint NLP, swept over the number of roots.

For each number of roots m the sweep fits, with the same constraints and weights:

* ``roger``: Roger's form with the default roots (``m * min(n_rows, n_cols)`` lag states);
* ``als``: minimum-state alternating least squares with the default roots;
* ``nlp_fixed``: the joint NLP with the ALS roots fixed;
* ``nlp_free``: the joint NLP with free roots (seeded multi-start);
* ``nlp_preserve``: the same with the p-k flutter points kept exactly
  (:class:`msopt.fit.PreserveFlutter`; needs ``flutter``).

With ``flutter`` (a :class:`FlutterCheck`: structure, density and speed sweep) every
row also gets the state-space model's flutter speed and frequency errors against the
p-k baseline on the table (the paper's Fig. 8), and with ``flutter_target`` the sweep
reports the fewest lag states each method needs for both errors to stay within it.

For tables at several Mach numbers, :func:`compare_family` sets one family fit (shared
roots and E, :func:`msopt.fit.fit_family`) against the free-root fits of each table
alone, per m: eps_t per Mach number and their ratio, lag states, times and, with a
flutter check, each Mach number's flutter errors against p-k on its table.

Each m is one task submitted to a ``concurrent.futures``-compatible executor
(anything with ``submit(fn, *args)`` returning a future with ``result()``): a
process pool by default, or e.g. a Dask distributed client's executor.
"""

from __future__ import annotations

import os
import time
import warnings
from collections.abc import Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from ._interrupt import worker_handlers
from ._options import integer, real_number
from ._records import Record
from .aero import AeroData
from .fit import default_roots
from .flight import SpeedSweep
from .problem import Problem
from .spec import SWEPT, FitSpec, run_fit, settings_of, spec_for

__all__ = ["METHODS", "DEFAULT_LAGS", "default_methods", "ComparisonResult",
           "ComparisonRow", "FlutterCheck", "compare", "SerialExecutor", "FAMILY_METHODS",
           "FamilyRow", "FamilyComparison", "compare_family"]

METHODS = ("roger", "als", "nlp_fixed", "nlp_free", "nlp_preserve")
# the root counts of a sweep (compare, root studies, [compare] of a problem file)
DEFAULT_LAGS = tuple(range(2, 13))


def default_methods(flutter: bool) -> tuple[str, ...]:
    """The methods of a sweep when none are given: all of :data:`METHODS`,
    ``nlp_preserve`` only with a flutter check.

    Parameters
    ----------
    flutter : bool
        Whether the sweep has a flutter check.

    Returns
    -------
    tuple of str
    """
    return tuple(m for m in METHODS if flutter or m != "nlp_preserve")


@dataclass(frozen=True)
class FlutterCheck:
    """The flutter check of a sweep: the state-space model of each fit against p-k.

    Parameters
    ----------
    structure : msopt.aero.Structure
        The structure of both flutter analyses.
    sweep : SpeedSweep
        Speed sweep of both flutter analyses (constant density).
    baseline : FlutterResult, optional
        The p-k result on the table for this structure and sweep when already computed
        (``msopt build`` passes its own); default: computed by the sweep.
    """

    structure: object
    sweep: SpeedSweep
    baseline: object = None

    def __post_init__(self) -> None:
        if not isinstance(self.sweep, SpeedSweep):
            raise TypeError(f"FlutterCheck.sweep must be a msopt.SpeedSweep, got "
                            f"{type(self.sweep).__name__}")


class SerialExecutor:
    """Runs each task at submission, in this process (``jobs=1``)."""

    def submit(self, fn, /, *args, **kwargs) -> Future:
        """Run ``fn(*args, **kwargs)`` now and return its finished future.

        Parameters
        ----------
        fn : callable
            The task.
        *args
            Its positional arguments.
        **kwargs
            Its keyword arguments.

        Returns
        -------
        concurrent.futures.Future
            Done: ``result()`` gives the return value, or raises what ``fn`` raised.
        """
        fut: Future = Future()
        try:
            fut.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # handed to the caller through the future
            fut.set_exception(exc)
        return fut

    def shutdown(self, wait: bool = True) -> None:
        """Nothing to release: every task has already run.

        Parameters
        ----------
        wait : bool
            Ignored (accepted as by ``concurrent.futures.Executor.shutdown``).
        """


def _stop_pool(pool: ProcessPoolExecutor) -> None:
    """End a process pool now: cancel what has not started, terminate the workers."""
    procs = list(getattr(pool, "_processes", {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        if p.is_alive():
            p.terminate()
    for p in procs:
        p.join(timeout=2.0)


def run_per_m(task, data, lags, args, *, executor=None, jobs=None, callback=None) -> list:
    """``task(data, m, *args)`` for every m of ``lags`` on an executor (default a process
    pool of ``jobs`` workers, one task in this process at a time for ``jobs=1``), the
    rows in the order of ``lags``; ``callback(i, n, rows)`` as each m is done. Ctrl-C
    ends a pool of its own at once."""
    own = executor is None
    if own:
        n = min(int(jobs) if jobs else (os.cpu_count() or 1), len(lags))
        executor = SerialExecutor() if n == 1 else ProcessPoolExecutor(
            max_workers=n, initializer=worker_handlers)
    try:
        if isinstance(executor, SerialExecutor):  # one at a time, so progress shows each m
            futures = (executor.submit(task, data, m, *args) for m in lags)
        else:
            futures = [executor.submit(task, data, m, *args) for m in lags]
        rows = []
        for i, f in enumerate(futures):
            done = f.result()
            rows.extend(done)
            if callback is not None:
                callback(i + 1, len(lags), done)
    except KeyboardInterrupt:
        if own and isinstance(executor, ProcessPoolExecutor):
            _stop_pool(executor)
            own = False
        raise
    finally:
        if own:
            executor.shutdown()
    return rows


def _flutter_errors(res, check, baseline):
    """State-space flutter errors (%) of a fit against the p-k baseline point, and
    ``stable_start``: False when the model has a root unstable at the first speed of the
    sweep, where p-k on the table has none (a fit artefact; the row then fails)."""
    from .flutter import compare_flutter, statespace_flutter

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            ss = statespace_flutter(res, check.structure, sweep=check.sweep)
        e = compare_flutter(ss.first(), baseline)
    except ValueError as exc:  # unstable at the first speed inside the table's k range
        return {"flutter_speed_pct": None, "flutter_frequency_pct": None,
                "flutter_note": str(exc), "stable_start": False}
    note = "" if ss.first() else "no state-space flutter in the sweep"
    if ss.unstable_at_start:
        u = ss.unstable_at_start[0]
        note = (f"model unstable at the first speed (root {complex(*u['root']):.4g}, "
                f"{u['branch']}): {u['cause']}")
    return {"flutter_speed_pct": e.speed_pct, "flutter_frequency_pct": e.frequency_pct,
            "flutter_note": note, "stable_start": not ss.unstable_at_start}


@dataclass(frozen=True)
class ComparisonRow(Record):
    """One fit of a sweep (reads as a mapping too: ``row["eps_total"]``).

    Parameters
    ----------
    m : int
        Number of roots.
    method : str
        One of :data:`METHODS`.
    n_lag_states : int
        Lag states of the fit (Roger: ``m * min(n_rows, n_cols)``).
    roots : tuple of float
        The fit's distinct roots (``FitResult.roots``, negative, nearest zero first).
    eps_total : float
        The fit's total weighted error eps_t (Eq. 30).
    success : bool
        The fit succeeded and, with a flutter check, its model is stable at the first
        speed of the sweep.
    message : str
        The fit's message, with ``flutter_note`` appended when the model is unstable
        at the first speed.
    max_constraint_violation : float
        Largest violation of the fit's constraints (``FitResult``'s).
    time_s : float
        Wall time of the fit in seconds (an NLP's without its ALS start at fixed roots).
    flutter_speed_pct : float or None
        With a flutter check: the state-space flutter speed's error against p-k on the
        table, percent; None without a check or without both flutter points.
    flutter_frequency_pct : float or None
        The same for the flutter frequency.
    flutter_note : str
        With a flutter check: why there is no error (e.g. no flutter in the sweep), or a
        root of the model unstable at the first speed with its cause and remedy (the
        row then has ``success`` False: p-k on the table is stable there).
    """

    m: int
    method: str
    n_lag_states: int
    roots: tuple
    eps_total: float
    success: bool
    message: str
    max_constraint_violation: float
    time_s: float
    flutter_speed_pct: float | None = None
    flutter_frequency_pct: float | None = None
    flutter_note: str = ""

    def to_dict(self) -> dict:
        out = asdict(self)
        out["roots"] = list(self.roots)
        return out


def _row(method, res, t):
    return {
        "method": method,
        "n_lag_states": int(res.n_lag_states),
        "roots": tuple(float(r) for r in res.roots),
        "eps_total": float(res.eps_total),
        "success": bool(res.success),
        "message": str(res.message),
        "max_constraint_violation": float(res.max_constraint_violation),
        "time_s": float(t),
    }


def _compare_one(data, m, constraints, weighting, fit, methods, check=None, baseline=None,
                 keep=()):
    """All methods at one m (a task; module level so that it pickles); ``fit``: the
    solver settings by FitSpec field name; ``keep``: the flutter points of
    ``nlp_preserve``."""
    rows = []
    fits = []
    roots = tuple(float(r) for r in default_roots(data, m))
    common = {"constraints": constraints, "weighting": weighting}

    def run(name, spec, als=None):
        t = time.perf_counter()
        r = run_fit(data, spec, **common, als=als)
        rows.append(_row(name, r, time.perf_counter() - t))
        fits.append(r)
        return r

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # non-convergence is in the rows
        if "roger" in methods:
            run("roger", spec_for(fit, "roger", roots=roots))
        als = None
        if any(mth in methods for mth in ("als", "nlp_fixed", "nlp_free", "nlp_preserve")):
            t = time.perf_counter()
            als = run_fit(data, spec_for(fit, "als", roots=roots), **common)
            if "als" in methods:
                rows.append(_row("als", als, time.perf_counter() - t))
                fits.append(als)
        free = spec_for(fit, "nlp", n_roots=m, free_roots=True)
        if "nlp_fixed" in methods:
            run("nlp_fixed", spec_for(fit, "nlp", roots=tuple(als.roots), free_roots=False,
                                      starts=1, root_bounds=None), als)
        if "nlp_free" in methods:
            run("nlp_free", free, als)
        if "nlp_preserve" in methods:
            run("nlp_preserve", replace(free, extra=tuple(keep)), als)
    for row, f in zip(rows, fits, strict=True):
        row["m"] = int(m)
        if check is not None:
            fl = _flutter_errors(f, check, baseline)
            if not fl.pop("stable_start"):  # the model must be stable where p-k is
                row["success"] = False
                row["message"] = f"{row['message']}; {fl['flutter_note']}"
            row.update(fl)
    return [ComparisonRow(**row) for row in rows]


@dataclass
class ComparisonResult:
    """Rows of a sweep (one per method and m) and the lag states each method needs.

    Parameters
    ----------
    rows : list of ComparisonRow
        Sorted by m, then by method in the order of :data:`METHODS`.
    target : float, optional
        The eps_t to reach (:func:`compare`'s ``target``); default None.
    needed : dict of str to int or None
        Per method, the fewest lag states reaching ``eps_total <= target`` (None if
        none in the sweep); empty without a target (the default).
    wall_time_s : float
        Wall time of the sweep's fits in seconds (the p-k baseline not counted);
        default 0.
    baseline : FlutterCrossing, optional
        The p-k flutter point on the table (with a flutter check); default None.
    flutter_target : float, optional
        The flutter speed and frequency error to reach, percent; default None.
    needed_flutter : dict of str to int or None
        Per method, the fewest lag states whose flutter speed and frequency errors are
        both within ``flutter_target`` percent (None if none in the sweep); empty
        without a flutter target (the default).
    """

    rows: list
    target: float | None = None
    needed: dict = field(default_factory=dict)
    wall_time_s: float = 0.0
    baseline: dict | None = None
    flutter_target: float | None = None
    needed_flutter: dict = field(default_factory=dict)

    def table(self, method: str) -> list[dict]:
        """The rows of one method, by m.

        Parameters
        ----------
        method : str
            One of :data:`METHODS`; a method the sweep did not run gives no rows.

        Returns
        -------
        list of ComparisonRow
        """
        return [r for r in self.rows if r.method == method]

    def to_dict(self) -> dict:
        """JSON-serialisable form (``msopt compare --json``)."""
        return {"rows": [r.to_dict() for r in self.rows], "target": self.target,
                "needed": self.needed, "wall_time_s": self.wall_time_s,
                "baseline": None if self.baseline is None else self.baseline.to_dict(),
                "flutter_target": self.flutter_target, "needed_flutter": self.needed_flutter}


def check_lags(lags) -> list[int]:
    """The root counts of a sweep: distinct integers >= 1, at least one.

    Parameters
    ----------
    lags : sequence of int
        The counts (a fraction, a boolean or a string is refused, not converted).

    Returns
    -------
    list of int

    Raises
    ------
    ValueError
        Empty, repeated, below 1 or not integers.
    """
    if isinstance(lags, str) or not np.iterable(lags):
        raise ValueError(f"lags must be a sequence of positive integers, got {lags!r}")
    out = []
    for m in lags:
        try:
            out.append(integer("lags", m, least=1))
        except (TypeError, ValueError):
            raise ValueError(f"lags must be positive integers, got {list(lags)}") from None
    if not out or len(set(out)) != len(out):
        raise ValueError(f"lags must be distinct positive integers, at least one, got {out}")
    return out


def check_jobs(jobs) -> None:
    """``jobs``: None or an integer >= 1 (ValueError otherwise).

    Parameters
    ----------
    jobs : int or None
        Worker processes of a sweep.
    """
    if jobs is not None:
        try:
            integer("jobs", jobs, least=1)
        except (TypeError, ValueError):
            raise ValueError(f"jobs must be an integer >= 1, got {jobs!r}") from None


def _check_options(lags: list[int], methods, target, jobs, flutter, flutter_target,
                   callback=None) -> None:
    """Raise ValueError for a bad option of :func:`compare`, before any work."""
    if isinstance(methods, str) or not methods or len(set(methods)) != len(methods):
        raise ValueError(f"methods must be distinct methods of {list(METHODS)}, at least "
                         f"one, got {methods!r}")
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise ValueError(f"methods: unknown method(s) {unknown}; choose from {list(METHODS)}")
    for name, v in (("target", target), ("flutter_target", flutter_target)):
        if v is not None and not real_number(name, v, finite=False) > 0:
            raise ValueError(f"{name} must be > 0, got {v}")
    check_jobs(jobs)
    if flutter is not None and not isinstance(flutter, FlutterCheck):
        raise TypeError(f"flutter must be a FlutterCheck, got {type(flutter).__name__}")
    if flutter is None and ("nlp_preserve" in methods or flutter_target is not None):
        raise ValueError("nlp_preserve and flutter_target need a flutter check (flutter=)")
    if callback is not None and not callable(callback):
        raise TypeError(f"callback must be callable, got {callback!r}")


def _flutter_baseline(data: AeroData, flutter: FlutterCheck | None, methods):
    """The p-k flutter point on the table and the points ``nlp_preserve`` keeps.

    Returns ``(baseline, keep)``: ``(None, ())`` without a flutter check; otherwise the
    first p-k crossing (``flutter.baseline``'s, or one p-k run on the table) and, when
    ``nlp_preserve`` is among ``methods``, the flutter points of that same p-k run.
    """
    if flutter is None:
        return None, ()
    from .flutter import pk_flutter

    pk = flutter.baseline
    if pk is None:
        pk = pk_flutter(data, flutter.structure, sweep=flutter.sweep)
    baseline = pk.first()
    if baseline is None:
        raise ValueError("the flutter check has no p-k flutter point in its sweep")
    keep = ()
    if "nlp_preserve" in methods:  # the points to keep, from this one p-k run
        from .fit import PreserveFlutter

        keep = PreserveFlutter(pk).points()
    return baseline, keep


def _warn_nominal_speed(weighting, baseline) -> None:
    """A RuntimeWarning when physical weights sit at or above the p-k flutter speed."""
    from .weights import PhysicalWeighting, nominal_speed_warning

    if isinstance(weighting, PhysicalWeighting) and baseline is not None:
        text = nominal_speed_warning(weighting, baseline.speed)
        if text:
            warnings.warn(text, RuntimeWarning, stacklevel=3)


def _needed(rows: list, methods, target: float | None) -> dict:
    """Per method, the fewest lag states with ``eps_total <= target`` (None if none);
    empty without a target."""
    needed = {}
    if target is not None:
        for mth in methods:
            ok = [r.n_lag_states for r in rows if r.method == mth
                  and r.eps_total <= target and np.isfinite(r.eps_total)]
            needed[mth] = min(ok) if ok else None
    return needed


def _needed_flutter(rows: list, methods, flutter_target: float | None) -> dict:
    """Per method, the fewest lag states whose flutter speed and frequency errors are
    both within ``flutter_target`` percent (None if none); empty without a target."""
    needed_flutter = {}
    if flutter_target is not None:
        for mth in methods:
            ok = [r["n_lag_states"] for r in rows if r["method"] == mth
                  and r.get("flutter_speed_pct") is not None
                  and abs(r["flutter_speed_pct"]) <= flutter_target
                  and abs(r["flutter_frequency_pct"]) <= flutter_target]
            needed_flutter[mth] = min(ok) if ok else None
    return needed_flutter


def compare(
    data: AeroData | Problem,
    *,
    lags: Sequence[int] = DEFAULT_LAGS,
    constraints=None,
    weighting="normalized",
    target: float | None = None,
    methods: Sequence[str] | None = None,
    fit: FitSpec | None = None,
    executor=None,
    jobs: int | None = None,
    callback=None,
    flutter: FlutterCheck | None = None,
    flutter_target: float | None = None,
) -> ComparisonResult:
    """Sweep the number of roots and compare the fitting methods.

    Parameters
    ----------
    data : AeroData or Problem
        The table; a :class:`~msopt.problem.Problem` also gives its recommended
        constraints when ``constraints`` is None (as :func:`msopt.spec.run_fit`).
    lags : sequence of int
        Numbers of roots m (default 2..12).
    constraints, weighting
        As for the fits.
    target : float, optional
        eps_t to reach; fills ``needed``.
    methods : sequence of str, optional
        Any of :data:`METHODS`; default all of them (``nlp_preserve`` only with a flutter
        check).
    fit : FitSpec or mapping, optional
        The solver settings of every fit: a :class:`~msopt.spec.FitSpec` (e.g. a
        problem file's ``[fit]``), or a mapping of its field names to values, which may
        mix the options of several methods (``{"max_cycles": 200, "rtol": 1e-6,
        "max_iter": 500}``); each fit takes those that apply to its method. The fields
        the sweep sets (:data:`msopt.spec.SWEPT`: method, roots, their number,
        ``free_roots``, ``preserve_flutter``, ``extra``) are not taken. Default: the
        FitSpec defaults.
    executor : concurrent.futures.Executor-like, optional
        Where the tasks (one per m) run; default a process pool of ``jobs`` workers
        (``jobs=1``: in this process).
    jobs : int, optional
        Workers of the default pool (default: the number of CPUs, at most len(lags)).
    callback : callable, optional
        Called as ``callback(i, n, rows)`` when the i-th of the n values of m is done
        (in the order of ``lags``), with its rows, e.g. for progress output.
    flutter : FlutterCheck, optional
        Check every fit's state-space flutter against p-k on the table (needed by
        ``nlp_preserve``).
    flutter_target : float, optional
        Flutter speed and frequency error (percent) to reach; fills ``needed_flutter``.

    Returns
    -------
    ComparisonResult
    """
    if isinstance(data, Problem):
        constraints = data.constraints if constraints is None else constraints
        data = data.aero
    if methods is None:
        methods = list(default_methods(flutter is not None))
    lags = check_lags(lags)
    _check_options(lags, methods, target, jobs, flutter, flutter_target, callback)
    baseline, keep = _flutter_baseline(data, flutter, methods)
    _warn_nominal_speed(weighting, baseline)
    fit = {k: v for k, v in settings_of(fit).items() if k not in SWEPT}
    spec_for(fit, "nlp")  # bad names or values fail here, before any work
    t0 = time.perf_counter()
    args = (constraints, weighting, fit, tuple(methods), flutter, baseline, tuple(keep))
    rows = run_per_m(_compare_one, data, lags, args, executor=executor, jobs=jobs,
                     callback=callback)
    order = {mth: i for i, mth in enumerate(METHODS)}
    rows.sort(key=lambda r: (r.m, order[r.method]))
    needed = _needed(rows, methods, target)
    needed_flutter = _needed_flutter(rows, methods, flutter_target)
    return ComparisonResult(rows=rows, target=target, needed=needed,
                            wall_time_s=time.perf_counter() - t0, baseline=baseline,
                            flutter_target=flutter_target, needed_flutter=needed_flutter)


# --- tables at several Mach numbers: one family fit against independent fits ----------

FAMILY_METHODS = ("independent", "family")
"""The fits of :func:`compare_family`: ``independent`` (``nlp_free`` on each Mach
number's table alone) and ``family`` (:func:`msopt.fit.fit_family`: shared roots and E)."""


@dataclass(frozen=True)
class FamilyRow(Record):
    """One Mach number of one fit of :func:`compare_family` (reads as a mapping too).

    Parameters
    ----------
    m : int
        Number of roots.
    mach : float
        The Mach number of the table.
    method : str
        One of :data:`FAMILY_METHODS`.
    n_lag_states : int
        Lag states of the model at this Mach number (m; the family's are the same
        states at every Mach number).
    roots : tuple of float
        The fit's roots (the family's are shared).
    eps_total : float
        eps_t (Eq. 30) of this Mach number's table.
    ratio : float or None
        Family rows: ``eps_total`` over the independent fit's at the same m and Mach
        number; None for independent rows (or without that fit).
    success : bool
        The fit succeeded and, with a flutter check, its model is stable at the first
        speed of the sweep.
    message : str
        The fit's message (with the flutter note when the model is unstable at the first
        speed).
    max_constraint_violation : float
        Largest violation of this Mach number's constraints.
    time_s : float
        Wall time: of the independent fit, or of the whole family fit (every Mach number
        at once; the same on each of its rows).
    flutter_speed_pct : float or None
        With a flutter check: the state-space flutter speed's error against p-k on this
        Mach number's table, percent.
    flutter_frequency_pct : float or None
        The same for the flutter frequency.
    flutter_note : str
        Why there is no flutter error, or the model's root unstable at the first speed.
    """

    m: int
    mach: float
    method: str
    n_lag_states: int
    roots: tuple
    eps_total: float
    ratio: float | None
    success: bool
    message: str
    max_constraint_violation: float
    time_s: float
    flutter_speed_pct: float | None = None
    flutter_frequency_pct: float | None = None
    flutter_note: str = ""

    def to_dict(self) -> dict:
        out = asdict(self)
        out["roots"] = list(self.roots)
        return out


@dataclass
class FamilyComparison:
    """Rows of :func:`compare_family`.

    Parameters
    ----------
    machs : tuple of float
        The Mach numbers of the tables.
    rows : list of FamilyRow
        Sorted by m, then method (independent first), then Mach number.
    wall_time_s : float
        Wall time of the fits (the p-k baselines not counted); default 0.
    baselines : dict, optional
        With a flutter check, per Mach number its p-k flutter point on the table (a
        :class:`~msopt.flutter.FlutterCrossing`); default empty.
    """

    machs: tuple
    rows: list
    wall_time_s: float = 0.0
    baselines: dict = field(default_factory=dict)

    def row(self, m: int, method: str, mach: float) -> FamilyRow:
        """The row of one fit and Mach number.

        Parameters
        ----------
        m : int
            Number of roots.
        method : str
            One of :data:`FAMILY_METHODS`.
        mach : float
            One of :attr:`machs`.

        Returns
        -------
        FamilyRow

        Raises
        ------
        KeyError
            No such row.
        """
        for r in self.rows:
            if r.m == m and r.method == method and np.isclose(r.mach, mach, rtol=1e-9):
                return r
        raise KeyError((m, method, mach))

    def to_dict(self) -> dict:
        """JSON-serialisable form (``msopt compare --machs ... --json``)."""
        return {"machs": list(self.machs), "rows": [r.to_dict() for r in self.rows],
                "wall_time_s": self.wall_time_s,
                "baselines": {f"{m:g}": b.to_dict() for m, b in self.baselines.items()}}


def _family_rows(res, m, method, t, machs, check, baselines):
    """Rows of one fit: every Mach number of a family fit, or Mach number ``t`` of an
    independent one."""
    fits = res.fits if method == "family" else [res]
    idx = range(len(machs)) if method == "family" else [t]
    rows = []
    for f, i in zip(fits, idx, strict=True):
        row = _row(method, f, res.time_s)
        row.update(m=int(m), mach=float(machs[i]), ratio=None)
        if check is not None:
            fl = _flutter_errors(f, check, baselines[i])
            if not fl.pop("stable_start"):
                row["success"] = False
                row["message"] = f"{row['message']}; {fl['flutter_note']}"
            row.update(fl)
        rows.append(FamilyRow(**row))
    return rows


def _family_task(tables, item, constraints, weighting, fit, check=None, baselines=None,
                 share="E"):
    """One task of :func:`compare_family` (module level so that it pickles): ``item`` is
    ``("family", m)`` or ``("independent", m, t)``, or ``("pk", 0, t)`` for the p-k
    baseline of table t; ``share`` that of :func:`~msopt.fit.fit_family`."""
    from .fit import fit_family

    kind, m = item[0], item[1]
    machs = tuple(tables.machs)
    if kind == "pk":
        from .flutter import pk_flutter

        return [pk_flutter(tables[item[2]], check.structure, sweep=check.sweep).first()]
    spec = spec_for(fit, "nlp", n_roots=m, free_roots=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # non-convergence is in the rows
        if kind == "family":
            res = fit_family(tables, lags=m, constraints=constraints, weighting=weighting,
                             root_bounds=spec.root_bounds, starts=spec.starts,
                             seed=spec.seed, settings=spec.nlp_settings(), share=share)
            return _family_rows(res, m, kind, None, machs, check, baselines)
        t0 = time.perf_counter()
        res = run_fit(tables[item[2]], spec, constraints=constraints, weighting=weighting)
        res["time_s"] = time.perf_counter() - t0
    return _family_rows(res, m, kind, item[2], machs, check, baselines)


def compare_family(
    tables,
    *,
    lags: Sequence[int] = (8,),
    constraints=None,
    weighting: str = "normalized",
    fit: FitSpec | None = None,
    executor=None,
    jobs: int | None = None,
    callback=None,
    flutter: FlutterCheck | None = None,
    share: str = "E",
) -> FamilyComparison:
    """One family fit (shared roots and E, or roots alone: :func:`msopt.fit.fit_family`)
    against independent free-root fits of each Mach number's table, per number of roots m.

    Parameters
    ----------
    tables : MachTables or Problem
        The tables (a problem brings its ``tables`` and recommended constraints).
    lags : sequence of int
        Numbers of roots m (default 8).
    constraints : Constraints, optional
        Resolved against each table; default the problem's, else ``Constraints()``.
    weighting : {"normalized", "none"}
        Weights of each table (Eq. 31 or none).
    fit : FitSpec or mapping, optional
        Solver settings of every fit, as for :func:`compare`.
    executor : concurrent.futures.Executor-like, optional
        Where the fits (one task each: the family fit per m, each independent fit) and
        the p-k baselines run; default a process pool of ``jobs`` workers.
    jobs : int, optional
        Workers of the default pool (``jobs=1``: in this process).
    callback : callable, optional
        Called as ``callback(i, n, rows)`` as the i-th of n fits is done, with its rows.
    flutter : FlutterCheck, optional
        Check each Mach number's state-space flutter against p-k on its table (the same
        structure and sweep at every Mach number; ``flutter.baseline`` is not used).
    share : {"E", "roots"}
        What the family's Mach numbers share besides the roots (:func:`~msopt.fit.fit_family`).

    Returns
    -------
    FamilyComparison

    Raises
    ------
    ValueError
        Tables without a family, bad lags or options (before any fit).
    """
    from .fit import family_inputs

    tables, constraints, weighting = family_inputs(tables, constraints, weighting)
    lags = check_lags(lags)
    if share not in ("E", "roots"):
        raise ValueError(f"compare_family: share must be 'E' or 'roots', got {share!r}")
    _check_options(lags, ("nlp_free",), None, jobs, flutter, None)
    fit = {k: v for k, v in settings_of(fit).items() if k not in SWEPT}
    spec_for(fit, "nlp")  # bad names or values fail here, before any work
    n = len(tables)
    baselines = []
    if flutter is not None:
        baselines = run_per_m(_family_task, tables, [("pk", 0, t) for t in range(n)],
                              (constraints, weighting, fit, flutter), executor=executor,
                              jobs=jobs)
        missing = [f"{tables.machs[t]:g}" for t, b in enumerate(baselines) if b is None]
        if missing:
            raise ValueError(f"the flutter check has no p-k flutter point in its sweep at "
                             f"Mach {', '.join(missing)}")
    items = [("family", m) for m in lags] + [("independent", m, t) for m in lags
                                             for t in range(n)]
    t0 = time.perf_counter()
    rows = run_per_m(_family_task, tables, items,
                     (constraints, weighting, fit, flutter, tuple(baselines), share),
                     executor=executor, jobs=jobs, callback=callback)
    wall = time.perf_counter() - t0
    indep = {(r.m, r.mach): r.eps_total for r in rows if r.method == "independent"}
    rows = [replace(r, ratio=r.eps_total / indep[(r.m, r.mach)])
            if r.method == "family" and (r.m, r.mach) in indep else r for r in rows]
    order = {mth: i for i, mth in enumerate(FAMILY_METHODS)}
    rows.sort(key=lambda r: (r.m, order[r.method], r.mach))
    return FamilyComparison(machs=tuple(float(x) for x in tables.machs), rows=rows,
                            wall_time_s=wall,
                            baselines={} if not baselines else
                            dict(zip(tables.machs.tolist(), baselines, strict=True)))
