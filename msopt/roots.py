"""Root-optimization studies: fixed root-spacing rules against optimized roots, over m.

For each number of roots m the study fits, with the same constraints and weights,

* one joint NLP with the roots *fixed* at each spacing rule (:data:`RULES`):

  - ``geometric``: ``-k_max geomspace(0.05, 1, m)`` (:func:`msopt.fit.default_roots`);
  - ``paper``: ``-geomspace(0.04 k_max, 2 k_max, m)``, Karpel's choice on the fighter
    ("between -0.1 and -5.0" for k up to 2.5, text of Fig. 1);
  - ``roger``: ``-k_max / j``, j = 1..m;
  - ``quadratic``: ``-1.7 k_max (i / (m + 1))^2``, i = 1..m;

* the free-root NLP from one start (``optimized``) and from ``starts`` seeded starts
  (``multistart``: the best, with every start's eps_t for the spread),

and records eps_t (Eq. 30), the roots and, for free roots, the constraints each root
sits on; the sensitivity ``d eps_t / d log(-r_p)`` of every result (from the exact
Jacobian of the variable projection at its D, E: zero for a free root at an optimum,
the multiplier of its constraint for one on a bound or gap); and, with a flutter check,
the state-space flutter errors against p-k on the table. Each m is one task on a
``concurrent.futures``-compatible executor, as in :func:`msopt.compare.compare`.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ._options import integer
from ._records import Record
from .aero import AeroData
from .compare import DEFAULT_LAGS, FlutterCheck, _flutter_errors, check_jobs, check_lags, run_per_m
from .problem import Problem
from .spec import SWEPT, run_fit, settings_of, spec_for

__all__ = ["RULES", "spacing_rule", "root_study", "RootStudy", "RootStudyRow"]

RULES = ("geometric", "paper", "roger", "quadratic")
"""The fixed root-spacing rules of a study (see the module docstring)."""


def spacing_rule(data: AeroData, m: int, rule: str) -> np.ndarray:
    """The roots of a spacing rule, sorted nearest zero first.

    Parameters
    ----------
    data : AeroData
        The table; its highest reduced frequency ``k_max`` scales the roots.
    m : int
        Number of roots, >= 1.
    rule : str
        One of :data:`RULES`.

    Returns
    -------
    ndarray, shape (m,)

    Raises
    ------
    ValueError
        Unknown rule or ``m < 1``.
    """
    from .fit import default_roots

    m = int(m)
    if m < 1:
        raise ValueError(f"m must be >= 1, got {m}")
    kmax = float(data.k[-1])
    if rule == "geometric":
        r = default_roots(data, m)
    elif rule == "paper":
        r = -np.geomspace(0.04 * kmax, 2.0 * kmax, m) if m > 1 else np.array([-0.3 * kmax])
    elif rule == "roger":
        r = -kmax / np.arange(1, m + 1)
    elif rule == "quadratic":
        r = -1.7 * kmax * (np.arange(1, m + 1) / (m + 1)) ** 2
    else:
        raise ValueError(f"unknown spacing rule {rule!r}; choose from {list(RULES)}")
    return np.sort(r)[::-1]


@dataclass(frozen=True)
class RootStudyRow(Record):
    """One fit of a root study (reads as a mapping too).

    Parameters
    ----------
    m : int
        Number of roots.
    rule : str
        A spacing rule of :data:`RULES` (roots fixed), ``"optimized"`` (free roots, one
        start) or ``"multistart"`` (free roots, the best of the seeded starts).
    roots : tuple of float
        Nearest zero first.
    eps_total : float
        The fit's total error eps_t (Eq. 30).
    success : bool
        The fit result's ``success``.
    solver_status : str
        Ipopt's return status.
    root_activity : tuple of str, optional
        Free roots: the bound or gap constraints each root sits on (or ``"free"``).
        Default empty (fixed roots).
    sensitivity : tuple of float, optional
        ``d eps_t / d log(-r_p)`` per root at the result. Default empty.
    starts_eps : tuple of float, optional
        ``multistart``: eps_t of every start (the spread of the local optima). Default
        empty.
    time_s : float, optional
        Wall time of the fit, in seconds. Default 0.
    flutter_speed_pct, flutter_frequency_pct : float or None, optional
        With a flutter check: state-space flutter errors against p-k (percent).
        Default None.
    flutter_note : str, optional
        With a flutter check: why there is no error, or the model's instability.
        Default empty.
    """

    m: int
    rule: str
    roots: tuple
    eps_total: float
    success: bool
    solver_status: str
    root_activity: tuple = ()
    sensitivity: tuple = ()
    starts_eps: tuple = ()
    time_s: float = 0.0
    flutter_speed_pct: float | None = None
    flutter_frequency_pct: float | None = None
    flutter_note: str = ""

    def to_dict(self) -> dict:
        out = super().to_dict()
        for k in ("roots", "root_activity", "sensitivity", "starts_eps"):
            out[k] = list(out[k])
        return out


@dataclass
class RootStudy:
    """The rows of a root study (per m and rule) and what they were computed with
    (built by :func:`root_study`).

    Parameters
    ----------
    rows : list of RootStudyRow
        Sorted by m, then rule (the spacing rules, ``optimized``, ``multistart``).
    starts : int
        Seeded starts of the ``multistart`` rows.
    seed : int
        Seed of the free-root starts.
    wall_time_s : float, optional
        Wall time of the whole study, in seconds. Default 0.
    baseline : FlutterCrossing or None, optional
        The p-k flutter point on the table (with a flutter check). Default None.
    rules : tuple of str, optional
        The spacing rules studied (of :data:`RULES`). Default empty.
    """

    rows: list
    starts: int
    seed: int
    wall_time_s: float = 0.0
    baseline: object = None
    rules: tuple = field(default_factory=tuple)

    def table(self, rule: str) -> list:
        """The rows of one rule, by m.

        Parameters
        ----------
        rule : str
            A spacing rule of :data:`RULES`, ``"optimized"`` or ``"multistart"``.

        Returns
        -------
        list of RootStudyRow
            Empty when the study has no such rows.
        """
        return [r for r in self.rows if r.rule == rule]

    def to_dict(self) -> dict:
        """JSON-serialisable form (``msopt roots --json``)."""
        return {"rows": [r.to_dict() for r in self.rows], "starts": self.starts,
                "seed": self.seed, "rules": list(self.rules),
                "wall_time_s": self.wall_time_s,
                "baseline": None if self.baseline is None else self.baseline.to_dict()}


def _sensitivity(res) -> tuple:
    """``d eps_t / d log(-r_p)`` of a minimum-state fit at its D, E and roots."""
    from .fit.varpro import root_sensitivity

    return tuple(float(x) for x in root_sensitivity(res.data, res.constraints, res.weights,
                                                    res.roots, res.E,
                                                    chained=res.get("chained")))


def _study_one(data, m, constraints, weighting, fit, rules, starts, seed, check, baseline):
    """Every rule at one m (a task; module level so that it pickles)."""
    rows = []
    common = {"constraints": constraints, "weighting": weighting}

    def row(rule, res, t, **extra):
        out = {"m": int(m), "rule": rule, "roots": tuple(float(r) for r in res.roots),
               "eps_total": float(res.eps_total), "success": bool(res.success),
               "solver_status": str(res.get("solver_status") or res.status),
               "root_activity": tuple(res.get("root_activity") or ()),
               "sensitivity": _sensitivity(res), "time_s": float(t), **extra}
        if check is not None:
            fl = _flutter_errors(res, check, baseline)
            fl.pop("stable_start")
            out.update(fl)
        rows.append(RootStudyRow(**out))

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # non-convergence is in the rows
        for rule in rules:
            t = time.perf_counter()
            spec = spec_for(fit, "nlp", roots=tuple(spacing_rule(data, m, rule)),
                            free_roots=False, starts=1, root_bounds=None)
            row(rule, run_fit(data, spec, **common), time.perf_counter() - t)
        t = time.perf_counter()
        one = run_fit(data, spec_for(fit, "nlp", n_roots=m, free_roots=True, starts=1,
                                     seed=seed), **common)
        row("optimized", one, time.perf_counter() - t)
        if starts > 1:
            t = time.perf_counter()
            multi = run_fit(data, spec_for(fit, "nlp", n_roots=m, free_roots=True,
                                           starts=starts, seed=seed), **common)
            row("multistart", multi, time.perf_counter() - t,
                starts_eps=tuple(float(s.eps_total) for s in multi.starts))
    return rows


def root_study(
    data: AeroData | Problem,
    *,
    lags: Sequence[int] = DEFAULT_LAGS,
    rules: Sequence[str] = RULES,
    starts: int = 8,
    seed: int = 0,
    constraints=None,
    weighting="normalized",
    fit=None,
    flutter: FlutterCheck | None = None,
    executor=None,
    jobs: int | None = None,
    callback=None,
) -> RootStudy:
    """Fixed root-spacing rules against optimized roots, for each number of roots.

    Parameters
    ----------
    data : AeroData or Problem
        The table; a :class:`~msopt.problem.Problem` also gives its recommended
        constraints when ``constraints`` is None.
    lags : sequence of int, optional
        Numbers of roots m (default 2..12).
    rules : sequence of str, optional
        Spacing rules (any of :data:`RULES`, default all).
    starts : int, optional
        Seeded starts of the ``multistart`` rows (1: no such rows). Default 8.
    seed : int, optional
        Their seed (deterministic). Default 0.
    constraints : Constraints or ConstraintTable, optional
        The same for every fit (as for :func:`msopt.spec.run_fit`). Default: the
        problem's recommended ones, else ``Constraints()``.
    weighting : str, ndarray or PhysicalWeighting, optional
        The same for every fit (as for :func:`msopt.fit.fit_als`). Default
        ``"normalized"``.
    fit : FitSpec or mapping, optional
        Solver settings of every fit (as for :func:`msopt.compare.compare`; the fields
        the study sets, :data:`msopt.spec.SWEPT`, are not taken).
    flutter : FlutterCheck, optional
        Also the state-space flutter errors of every fit against p-k on the table.
    executor : concurrent.futures.Executor-like, optional
        Where the tasks (one per m) run; default a process pool of ``jobs`` workers.
    jobs : int, optional
        Workers of the default pool (default: the number of CPUs, at most len(lags)).
    callback : callable, optional
        ``callback(i, n, rows)`` when the i-th of the n values of m is done.

    Returns
    -------
    RootStudy

    Raises
    ------
    ValueError
        Bad ``lags``, ``rules``, ``starts`` or ``jobs``, or a fit setting that is not a
        FitSpec field.
    """
    if isinstance(data, Problem):
        constraints = data.constraints if constraints is None else constraints
        data = data.aero
    lags = check_lags(lags)
    bad = [r for r in rules if r not in RULES]
    if bad:
        raise ValueError(f"unknown spacing rule(s) {bad}; choose from {list(RULES)}")
    if isinstance(rules, str) or not rules or len(set(rules)) != len(rules):
        raise ValueError(f"rules must be distinct rules of {list(RULES)}, at least one, got "
                         f"{rules!r}")
    for name, v, least in (("starts", starts, 1), ("seed", seed, 0)):
        try:
            integer(name, v, least=least)
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be an integer >= {least}, got {v!r}") from None
    check_jobs(jobs)
    if callback is not None and not callable(callback):
        raise TypeError(f"callback must be callable, got {callback!r}")
    fit = {k: v for k, v in settings_of(fit).items() if k not in SWEPT + ("starts", "seed")}
    spec_for(fit, "nlp")  # bad names or values fail here, before any work
    baseline = None
    if flutter is not None:
        from .flutter import pk_flutter

        pk = flutter.baseline or pk_flutter(data, flutter.structure, sweep=flutter.sweep)
        baseline = pk.first()
        if baseline is None:
            raise ValueError("the flutter check has no p-k flutter point in its sweep")
    t0 = time.perf_counter()
    args = (constraints, weighting, fit, tuple(rules), int(starts), int(seed), flutter,
            baseline)
    rows = run_per_m(_study_one, data, lags, args, executor=executor, jobs=jobs,
                     callback=callback)
    order = {r: i for i, r in enumerate((*RULES, "optimized", "multistart"))}
    rows.sort(key=lambda r: (r.m, order[r.rule]))
    return RootStudy(rows=rows, starts=int(starts), seed=int(seed),
                     wall_time_s=time.perf_counter() - t0, baseline=baseline,
                     rules=tuple(rules))
