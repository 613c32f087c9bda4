"""The ``msopt`` command line."""

from __future__ import annotations

import argparse
import json
import logging
import sys
import warnings
from dataclasses import fields
from pathlib import Path

import numpy as np

from ._options import (
    OptionError,
    _StoreOnce,
    add_arguments,
    flag_of,
    given_args,
    int_range,
    names,
)
from ._progress import within
from .compare import DEFAULT_LAGS
from .flight import FlightCondition, SpeedSweep
from .sections import (
    CompareSection,
    ConstraintsSection,
    EnvelopeSection,
    GustSection,
    WeightingSection,
)
from .spec import SWEPT, FitSpec, add_fit_arguments, run_fit, spec_for
from .spec import given_args as fit_given

__all__ = ["main"]


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (the usage is ``--help``'s) and options that refuse
    a second value (:class:`~msopt._options._StoreOnce`)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.register("action", None, _StoreOnce)
        self.register("action", "store", _StoreOnce)

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _increasing(text: str, what: str, least: int) -> list[float]:
    """At least ``least`` comma-separated increasing finite numbers >= 0."""
    try:
        v = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got "
                                         f"{text!r}") from None
    if len(v) < least or not all(np.isfinite(v)) or min(v) < 0 \
            or any(b <= a for a, b in zip(v[:-1], v[1:], strict=True)):
        raise argparse.ArgumentTypeError(f"must be at least {least} increasing finite "
                                         f"{what} >= 0, got {text!r}")
    return v


def _ks(text: str) -> list[float]:
    """``--k``: the reduced frequencies of an .op4 file's blocks."""
    return _increasing(text, "reduced frequencies", 2)


def _machs(text: str) -> list[float]:
    """``--mach``: the Mach number, or the increasing Mach numbers, of an .op4 file."""
    return _increasing(text, "Mach numbers", 1)


def _mach_number(text: str) -> float:
    """A finite Mach number >= 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a Mach number, got {text!r}") from None
    if not (np.isfinite(v) and v >= 0):
        raise argparse.ArgumentTypeError(f"must be a finite Mach number >= 0, got {text!r}")
    return v


def _positive(text: str) -> float:
    """A positive finite number."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}") from None
    if not (np.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return v


def _integer(least: int):
    """The parser of an integer flag ``>= least``."""
    def integer(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            v = None
        if v is None or v < least:
            raise argparse.ArgumentTypeError(f"must be an integer >= {least}, got {text!r}")
        return v

    return integer


def _rules(text: str) -> tuple[str, ...]:
    """``--rules``: spacing rules of :data:`msopt.roots.RULES`."""
    from .roots import RULES

    out = names(text)
    bad = [r for r in out if r not in RULES]
    if bad:
        raise argparse.ArgumentTypeError(f"unknown spacing rule(s) {bad}; choose from "
                                         f"{', '.join(RULES)}")
    if not out or len(set(out)) != len(out):
        raise argparse.ArgumentTypeError(f"must be distinct rules of {', '.join(RULES)}, "
                                         f"got {text!r}")
    return out


def _counts(text: str) -> tuple[int, ...]:
    """``--lags`` of a study: root counts >= 1."""
    out = int_range(text)
    if not out or min(out) < 1 or len(set(out)) != len(out):
        raise argparse.ArgumentTypeError(f"must be distinct root counts >= 1 (a range such "
                                         f"as 2:12 or a list such as 2,4,8), got {text!r}")
    return out


def _parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="msopt",
        description=(
            "Minimum-state rational approximation of tabulated unsteady aerodynamic forces "
            "(Karpel 1990) and aeroservoelastic state-space models."
        ),
    )
    p.add_argument("--debug", action="store_true", help="show tracebacks and debug logs")
    from ._version import __version__

    p.add_argument("--version", action="version", version=f"msopt {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    sub.add_parser("problems", help="list the bundled problems")
    common = _common()
    _fit_parser(sub, common)
    _compare_parser(sub, common)
    _roots_parser(sub, common)
    _flutter_parser(sub)
    _gust_parser(sub, common)
    _envelope_parser(sub)
    _build_parser(sub)
    for sp in sub.choices.values():  # one --quiet for every command
        sp.add_argument("--quiet", action="store_true",
                        help="no progress output on stderr (warnings and errors are still "
                             "printed)")
    return p


def _common() -> argparse.ArgumentParser:
    """The options of every command that fits a table."""
    common = _Parser(add_help=False)
    common.add_argument("source", help="bundled problem name, .npz or .op4 file")
    add_arguments(WeightingSection, common, prefix="w_")
    add_arguments(ConstraintsSection, common, prefix="c_")
    common.add_argument("--k", type=_ks,
                        help=".op4 only: comma-separated reduced frequencies")
    common.add_argument("--b", type=_positive, help=".op4 only: reference semichord")
    _mach_arguments(common)
    common.add_argument("--json", action="store_true", help="print one JSON object")
    return common


def _mach_arguments(parser) -> None:
    parser.add_argument("--mach", type=_machs,
                        help=".op4 only: Mach number, or the comma-separated MKAERO1 Mach "
                             "numbers of the QHH blocks (increasing)")
    parser.add_argument("--mach-ref", type=_mach_number,
                        help=".op4 only, several --mach: the one of the table fitted "
                             "(default the first)")


def _fit_parser(sub, common) -> None:
    f = sub.add_parser(
        "fit", parents=[common],
        help="fit a rational approximation to a table",
        description=(
            "Fit a rational approximation to a table. SOURCE is a bundled problem name "
            "(see 'msopt problems'), an .npz table, or a Nastran .op4 file (then --k and --b "
            "are required). --n-roots M (or --lags M) picks M roots "
            "-k_max * geomspace(0.05, 1, M). The defaults are those of a problem file's [fit]."
        ),
    )
    add_fit_arguments(f.add_argument_group("fit options (the [fit] keys of a problem file)"))
    f.add_argument("--out", help="write the fit to this file (exactly this name; in an "
                                  "existing directory: DIR/fit.npz)")


def _compare_parser(sub, common) -> None:
    c = sub.add_parser(
        "compare", parents=[common],
        help="eps_t and time vs number of roots: Roger, ALS, NLP fixed and free roots",
    )
    add_arguments(CompareSection, c.add_argument_group("the sweep ([compare] of a problem "
                                                       "file)"), prefix="cmp_")
    add_fit_arguments(c.add_argument_group("solver settings of the fits"), skip=SWEPT)
    c.add_argument("--jobs", type=_integer(1), help="worker processes (default: CPUs)")
    c.add_argument("--machs", metavar="all|M1,M2,...",
                   help="the problem's tables at several Mach numbers (Problem.tables; an "
                        ".npz with machs and Q_machs): 'all' or some of their Mach numbers. "
                        "One family fit with shared roots and E against independent "
                        "free-root fits of each table (default --lags 8)")
    c.add_argument("--share", choices=("E", "roots"), default=None,
                   help="with --machs: what the family shares, 'E' (roots and E, the "
                        "default) or 'roots' (roots alone, D and E per Mach number; "
                        "closer to the independent fits, several times slower)")


def _print_json(res, source) -> int:
    """``--json`` of a sweep: its ``to_dict()`` with the source; exit status 0."""
    out = res.to_dict()
    out["source"] = str(source)
    print(json.dumps(out, indent=2))
    return 0


def _chain_text(roots, first: int, last: int) -> str:
    """One chain of roots in words: its roots, and "Jordan block" where they are equal."""
    r = np.asarray(roots)[first:last + 1]
    equal = np.ptp(r) <= 1e-9 * float(np.abs(r).max())
    vals = ", ".join(f"{x:.5g}" for x in r)
    return f"{vals} (Jordan block)" if equal else vals


def _roots_parser(sub, common) -> None:
    rt = sub.add_parser(
        "roots", parents=[common],
        help="root-optimization study: fixed root-spacing rules against optimized roots",
        description=(
            "For each number of roots m: the NLP with the roots fixed at each spacing rule "
            "(geometric -k_max geomspace(0.05, 1, m); paper -geomspace(0.04, 2) k_max; roger "
            "-k_max/j; quadratic -1.7 k_max (i/(m+1))^2) against free roots from one start "
            "and from --starts seeded starts; eps_t, roots, their constraints and the "
            "sensitivity d eps_t / d log(-r) per root."
        ),
    )
    rt.add_argument("--lags", type=_counts, default=DEFAULT_LAGS,
                    help="range of root counts, e.g. 2:12 (inclusive) or 2,4,8 (default 2:12)")
    rt.add_argument("--rules", type=_rules, default=("geometric", "paper", "roger",
                                                     "quadratic"),
                    help="comma-separated spacing rules (default all four)")
    rt.add_argument("--starts", type=_integer(1), default=8,
                    help="seeded starts of the multi-start fits (default 8; 1: none)")
    rt.add_argument("--seed", type=_integer(0), default=0,
                    help="seed of the starts (default 0)")
    rt.add_argument("--flutter", action="store_true",
                    help="also the state-space flutter error of every fit against p-k on "
                         "the table (the problem's structure, density and speed sweep)")
    add_fit_arguments(rt.add_argument_group("solver settings of the fits"),
                      skip=SWEPT + ("starts", "seed"))
    rt.add_argument("--jobs", type=_integer(1), help="worker processes (default: CPUs)")
    rt.add_argument("--out", help="write roots.json and roots.png to this directory "
                                  "(replaced as a whole)")


def _flutter_parser(sub) -> None:
    fl = sub.add_parser(
        "flutter",
        help="flutter by the p-k method on the table or from the state-space model",
        description=(
            "Flutter of SOURCE: p-k on the tabulated forces (cubic-spline interpolation in k), "
            "or the eigenvalues of the state-space model of a fit (--model FIT.npz; without "
            "it a free-root NLP fit with --lags roots is made) over the velocity sweep at the "
            "problem's density."
        ),
    )
    fl.add_argument("source", help="bundled problem name, .npz or .op4 file")
    fl.add_argument("--method", choices=("pk", "statespace"), default="pk")
    fl.add_argument("--model", help="statespace: a fit written by 'msopt fit --out'")
    fl.add_argument("--lags", "--n-roots", type=int, dest="fit_n_roots",
                    help="statespace without --model: roots of the free-root NLP fit "
                         "(default: [fit] n_roots, 6)")
    fl.add_argument("--velocities", type=_linspace,
                    help="V1:V2:N (default: the problem's velocities)")
    fl.add_argument("--rho", type=float, help="air density (default: the problem's)")
    fl.add_argument("--k", type=_ks, help=".op4 only: comma-separated reduced frequencies")
    fl.add_argument("--b", type=_positive, help=".op4 only: reference semichord")
    _mach_arguments(fl)
    fl.add_argument("--json", action="store_true", help="print one JSON object")


def _gust_parser(sub, common) -> None:
    g = sub.add_parser(
        "gust", parents=[common],
        help="discrete gusts (CS-25.341) and turbulence: loads of the model against the table",
        description=(
            "Fit SOURCE, build the model at --velocity (default: the median of the problem's "
            "sweep) with the problem's load outputs, and run 1 - cos gusts of the given "
            "gradients and von Karman turbulence: peak loads and RMS values of the model "
            "(time integration) against the table's frequency-domain solution."
        ),
    )
    g.add_argument("--velocity", type=_positive, help="true airspeed of the model")
    add_arguments(GustSection, g.add_argument_group("the gusts ([gust] of a problem file)"),
                  prefix="g_")
    add_fit_arguments(g.add_argument_group("fit options (the [fit] keys of a problem file)"))


def _envelope_parser(sub) -> None:
    ev = sub.add_parser(
        "envelope",
        help="matched-point flutter over altitude and its margin to V_D (CS/FAR 25.629)",
        description=(
            "Matched-point flutter of a problem file's data at each altitude (p-k on the "
            "tables at several Mach numbers, standard atmosphere) and, with V_D and M_D, "
            "the margin table: flutter at least 15 % beyond V_D in EAS (CS/FAR "
            "25.629(b)(1)). PROBLEM is a TOML problem file or a bundled problem name with "
            "one; its [envelope] and [flight] are used, the flags override [envelope]."
        ),
    )
    ev.add_argument("problem", help="TOML problem file or bundled problem name")
    add_arguments(EnvelopeSection, ev.add_argument_group("the envelope ([envelope] of a "
                                                         "problem file)"), prefix="e_")
    ev.add_argument("--jobs", type=_integer(1), default=1,
                    help="worker processes, one altitude each (default 1)")
    ev.add_argument("--json", action="store_true", help="print one JSON object")
    ev.add_argument("--out", help="write the JSON to this file")
    ev.add_argument("--figure", help="write the flutter-boundary figure (PNG) to this file")


def _build_parser(sub) -> None:
    bd = sub.add_parser(
        "build",
        help="problem file -> fit -> state-space model -> checks -> report (the main job)",
        description=(
            "Build a validated state-space model from a TOML problem file (see README). "
            "Without PROBLEM the bundled default (problems/ha145b.toml) is built."
        ),
    )
    bd.add_argument("problem", nargs="?", help="TOML problem file (default: bundled HA145B)")
    bd.add_argument("--out", help="output directory (default: [output] dir, else msopt-out)")
    bd.add_argument("--json", action="store_true", help="print summary.json to stdout")


def _linspace(text: str) -> np.ndarray:
    from .flight import MAX_SPEEDS

    try:
        a, b, n = text.split(":")
        a, b, n = float(a), float(b), int(n)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected V1:V2:N, got {text!r}") from None
    if not 2 <= n <= MAX_SPEEDS:
        raise argparse.ArgumentTypeError(f"N must be 2 to {MAX_SPEEDS} speeds, got {n}")
    if not (np.isfinite(a) and np.isfinite(b)):
        raise argparse.ArgumentTypeError(f"V1 and V2 must be finite speeds, got {text!r}")
    return np.linspace(a, b, n)


def _load(args):
    from .io import load_problem

    given = [flag for flag, v in (("--k", args.k), ("--b", args.b), ("--mach", args.mach),
                                  ("--mach-ref", args.mach_ref)) if v is not None]
    if given and Path(str(args.source)).suffix.lower() not in (".op4", ".out4"):
        raise ValueError(f"{' and '.join(given)} apply only to an .op4 source (the reduced "
                         f"frequencies, semichord and Mach numbers it does not carry), not "
                         f"to {str(args.source)!r}")
    return load_problem(args.source, k=args.k, b=args.b, mach=args.mach,
                        mach_ref=args.mach_ref)


def _section(cls, args, prefix):
    """The section of the flags given on the command line; its errors name the flags."""
    try:
        return cls(**given_args(cls, args, prefix=prefix))
    except OptionError as exc:
        raise ValueError(_flags(cls, str(exc))) from None


def _constraints(args, problem):
    """The constraints of the flags, resolved once against the table so that a match
    point it does not tabulate fails before any fit, named as a flag."""
    cons = _section(ConstraintsSection, args, "c_").constraints(problem.constraints)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the fit says it
            cons.resolve(problem.aero)
    except ValueError as exc:
        raise ValueError(_flags(ConstraintsSection, str(exc), bare=True)) from None
    return cons


def _weighting(args, problem):
    ws = _section(WeightingSection, args, "w_")
    if ws.method == "physical" and (problem.aero.n_c or problem.aero.n_g):
        raise ValueError("physical weighting of control or gust columns needs sensors, a "
                         "control law and gust response points: use msopt.weights."
                         "PhysicalWeighting from Python (or the [weighting] of msopt "
                         "build), or --weighting mixed (physical on the structure, "
                         "normalized control and gust columns)")
    try:
        return ws.weighting(problem.structure, problem.rho)
    except OptionError as exc:
        raise ValueError(_flags(WeightingSection, str(exc))) from None


def _cmd_problems(args) -> int:
    from . import registry

    for name in registry.names():
        print(f"{name:20s} {registry.describe(name)}")
    return 0


def _fit_spec(args, base: FitSpec | None = None) -> FitSpec:
    """The FitSpec of the command line; its errors name the flags."""
    try:
        return FitSpec.from_args(args, base)
    except OptionError as exc:
        raise ValueError(_flags(FitSpec, str(exc))) from None


def _flags(cls, msg: str, *, bare: bool = False) -> str:
    """A section's message in terms of command-line flags (``fit max_iter`` ->
    ``--max-iter``, ``method 'als'`` -> ``--method als``), by the section's fields;
    ``bare``: also the field names without the section's (``kf = 0.3`` -> ``--kf 0.3``)."""
    import re

    prefix = rf"\b{cls.SECTION} " if not bare else r"(?<![\w-])"
    for f in sorted(fields(cls), key=lambda f: -len(f.name)):
        if f.metadata.get("cli", True):
            flag = flag_of(f)
            msg = re.sub(rf"{prefix}{f.name}\b( = )?",
                         lambda m, flag=flag: flag + (" " if m.group(1) else ""), msg)
    msg = re.sub(r"--([\w-]+)=False\b", r"--no-\1", msg)
    return re.sub(r"applies to method (\w+)", r"applies to --method \1", msg)


def _cmd_fit(args) -> int:
    from .spec import run_fit

    out_file = _out_file(args.out) if args.out else None
    problem = _load(args)
    cons = _constraints(args, problem)
    spec = _fit_spec(args)
    weighting = _weighting(args, problem)
    res = run_fit(problem, spec, constraints=cons, weighting=weighting, progress=args.report)
    args.report.close()
    out = res.summary()
    out["source"] = str(args.source)
    out["fit_spec"] = spec.to_dict()
    out["constraints"] = res.constraints.describe().splitlines()
    if out_file is not None:
        out["out"] = str(res.save(out_file))
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    d = problem.aero
    print(f"source        {args.source}  ({d.n_rows} x {d.n_cols} terms, {d.n_k} k values)")
    print(f"method        {res.method}   weighting {res.weighting}")
    print(f"lag states    {res.n_lag_states}")
    print(f"roots         {np.array2string(res.roots, precision=5, separator=', ')}")
    if res.coalesced:
        print("chained roots " + "; ".join(_chain_text(res.roots, a, b) for a, b in res.coalesced)
              + " (R upper bidiagonal there, m lag states)")
    if res.get("root_activity"):
        active = [f"{r:.5g}: {a}" for r, a in zip(res.roots, res.root_activity, strict=True)
                  if a != "free"]
        lo, hi = res.root_bounds
        gap = res.get("min_gap")
        gap = f", minimum gap {gap:g}" if gap is not None else ""
        print(f"root bounds   [{lo:g}, {hi:g}]{gap}; on a bound or the minimum gap: "
              + ("; ".join(active) if active else "none"))
    for line in out["constraints"]:
        print(f"constraints   {line}")
    print(f"eps_t         {res.eps_total:.6g}   (Eq. 30)")
    print(f"max violation {res.max_constraint_violation:.3g}")
    for name, v in res.get("extra_violations", {}).items():
        print(f"constraint    {name}: largest violation {v:.3g}")
    print(f"iterations    {res.nit}   time {res.time_s:.3f} s   success {res.success}")
    print(f"message       {res.message}")
    print("column errors:")
    for label, e in zip(d.col_labels, res.column_errors, strict=True):
        print(f"  {label:12s} {e:.6g}")
    for col, rows in res.gust_term_errors().items():
        worst = sorted(rows.items(), key=lambda kv: -kv[1]["max_rel_error"])[:3]
        print(f"gust column {col}: largest errors per term relative to the term, " + ", ".join(
            f"{r} {v['max_rel_error']:.3g} at k = {v['k']:g}" for r, v in worst))
    if args.out:
        print(f"written       {out['out']}")
    return 0


def _file_flag(flag: str, value: str) -> Path:
    """The file a flag names, checked before the work: its directory exists and is
    writable, and it is not a directory."""
    import os

    target = Path(value)
    parent = target.parent
    if target.is_dir():
        raise ValueError(f"{flag} {value}: is a directory, give a file name")
    if not parent.is_dir():
        raise ValueError(f"{flag} {value}: directory {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f"{flag} {value}: directory {str(parent)!r} is not writable")
    return target


def _write_whole(path: Path, text: str) -> None:
    """Write ``text`` beside ``path``, then rename it there: the file is whole or the
    previous one."""
    tmp = path.with_name(f".{path.name}.part")
    tmp.write_text(text)
    tmp.replace(path)


def _out_file(out: str) -> Path:
    """The file ``--out`` names (``DIR/fit.npz`` in an existing directory), checked to be
    writable before the fit."""
    import os

    target = Path(out)
    target = target / "fit.npz" if target.is_dir() else target
    parent = target.parent
    if not parent.is_dir():
        raise ValueError(f"--out {out}: directory {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f"--out {out}: directory {str(parent)!r} is not writable")
    return target


def _cmd_compare(args) -> int:
    from .compare import compare

    if args.machs is not None:
        return _cmd_compare_family(args)
    if args.share is not None:
        raise ValueError(f"--share {args.share} applies only to a family fit (--machs)")
    problem = _load(args)
    cons = _constraints(args, problem)
    cs = _section(CompareSection, args, "cmp_")
    methods = list(cs.method_list)
    check = None
    if cs.flutter:
        check = _flutter_check(problem)
    settings = _settings(args)
    weighting = _weighting(args, problem)
    report = args.report
    check = _with_baseline(check, problem, report)
    fits_done = _fits_reporter(report, len(cs.lags) * len(methods),
                               lambda r: (r["m"], r["method"], r["eps_total"]))

    res = compare(
        problem.aero, **cs.options(), constraints=cons,
        weighting=weighting, fit=settings, jobs=args.jobs, callback=fits_done, flutter=check,
    )
    report.close()
    if args.json:
        return _print_json(res, args.source)
    print(f"source {args.source}; weighting {args.w_method or 'normalized'}; eps_t (lag "
          f"states, time s)")
    print(f"{'m':>3} " + " ".join(f"{m:>26s}" for m in methods))
    by = {(r["m"], r["method"]): r for r in res.rows}
    for m in cs.lags:
        cells = []
        for mth in methods:
            r = by[(m, mth)]
            flag = "" if r["success"] else "*"
            cells.append(f"{r['eps_total']:10.5f}{flag:1s} ({r['n_lag_states']:4d}, "
                         f"{r['time_s']:6.2f})")
        print(f"{m:3d} " + " ".join(f"{c:>26s}" for c in cells))
    if not all(r["success"] for r in res.rows if r["method"] in methods):
        print("* not converged (see --json for the message)")
    if check is not None:
        b = res.baseline
        print(f"state-space flutter speed / frequency error (%) against p-k "
              f"(V = {b['speed']:.6g}, omega = {b['frequency_rad_s']:.5g} rad/s)")
        print(f"{'m':>3} " + " ".join(f"{m:>26s}" for m in methods))
        for m in cs.lags:
            cells = []
            for mth in methods:
                r = by[(m, mth)]
                cells.append("no flutter" if r["flutter_speed_pct"] is None else
                             f"{r['flutter_speed_pct']:+9.3f} / {r['flutter_frequency_pct']:+8.3f}")
            print(f"{m:3d} " + " ".join(f"{c:>26s}" for c in cells))
        if cs.flutter_target is not None:
            for mth, n in res.needed_flutter.items():
                print(f"lag states for flutter errors within {cs.flutter_target:g} %: "
                      f"{mth:12s} {n if n is not None else 'not reached'}")
    if cs.target is not None:
        for mth, n in res.needed.items():
            print(f"lag states for eps_t <= {cs.target:g}: {mth:10s} "
                  f"{n if n is not None else 'not reached'}")
    print(f"wall time {res.wall_time_s:.1f} s")
    return 0


def _fits_reporter(report, total: int, fields):
    """The callback of a sweep over m: fits done of ``total`` to ``report``, each call's
    rows named by ``fields(row) -> (m, name, eps_t)``."""
    report("fits", 0, total)
    done = [0]

    def fits_done(i, n, rows):
        done[0] += len(rows)
        m = fields(rows[0])[0]
        report("fits", min(done[0], total), total, f"m = {m}: " + ", ".join(
            f"{name} {eps:.4g}" for _, name, eps in map(fields, rows)))

    return fits_done


def _flutter_check(problem):
    """The ``--flutter`` check of a sweep: p-k on the problem's own sweep."""
    from .compare import FlutterCheck

    if problem.structure is None or problem.rho is None or problem.velocities is None:
        raise ValueError("--flutter needs a problem with structure, density and a "
                         "velocity sweep")
    return FlutterCheck(problem.structure, problem.sweep)


def _with_baseline(check, problem, report):
    """A sweep's flutter check with its p-k baseline on the table made here, its speeds
    reported (None without a check)."""
    if check is None:
        return None
    from dataclasses import replace

    from .flutter import pk_flutter

    report("p-k speeds", 0, len(check.sweep))
    pk = pk_flutter(problem.aero, check.structure, sweep=check.sweep,
                    callback=lambda i, n: report("p-k speeds", i, n))
    return replace(check, baseline=pk)


def _settings(args) -> dict:
    """The fit settings of a sweep's flags, checked for every method they reach (their
    errors naming the flags)."""
    settings = fit_given(args)
    for method in ("als", "nlp"):
        try:
            spec_for(settings, method)
        except OptionError as exc:
            raise ValueError(_flags(FitSpec, str(exc))) from None
    return settings


ROOTS_FILES = ("roots.json", "roots.png")


def _check_out_dir(out: str, owned: tuple) -> None:
    """``--out DIR`` can be replaced by the files ``owned`` (before the work)."""
    from ._outdir import OutputDir

    try:
        OutputDir(Path(out), owned=owned).check()
    except OSError as exc:
        raise ValueError(f"--out: {exc}") from None


def _family_of(problem, machs: str):
    """The problem's tables at the Mach numbers of ``--machs`` ('all' or a list)."""
    from .fit import family_tables
    from .mach import MachTables

    try:
        tables, _ = family_tables(problem)
    except ValueError as exc:
        raise ValueError(f"--machs: {exc}") from None
    if machs.strip().lower() == "all":
        return tables
    try:
        wanted = _machs(machs)
    except argparse.ArgumentTypeError as exc:
        raise ValueError(f"--machs must be 'all' or comma-separated Mach numbers ({exc})") \
            from None
    if len(wanted) < 2:
        raise ValueError(f"--machs needs at least 2 Mach numbers, got {machs!r}")
    try:
        return MachTables([tables[tables.index(m)] for m in sorted(wanted)])
    except ValueError as exc:
        raise ValueError(f"--machs: {exc}") from None


def _cmd_compare_family(args) -> int:
    """``msopt compare SOURCE --machs ...``: one family fit against independent fits."""
    from .compare import compare_family

    given = given_args(CompareSection, args, prefix="cmp_")
    bad = [flag_of(f) for f in fields(CompareSection) if f.name in given
           and f.name not in ("lags", "flutter")]
    if bad:
        raise ValueError(f"--machs compares a family fit with independent fits: "
                         f"{', '.join(bad)} do not apply")
    ws = _section(WeightingSection, args, "w_")
    if ws.method == "physical":
        raise ValueError("--machs: physical weighting is not supported for a family fit "
                         "(its weights depend on a flight condition and a control law at "
                         "each Mach number); use --weighting normalized or none")
    problem = _load(args)
    tables = _family_of(problem, args.machs)
    cons = _constraints(args, problem)
    lags = list(given.get("lags", (8,)))
    check = None
    if given.get("flutter"):
        check = _flutter_check(problem)
    settings = fit_given(args)
    try:
        spec_for(settings, "nlp")
    except OptionError as exc:
        raise ValueError(_flags(FitSpec, str(exc))) from None
    report = args.report
    report("fits", 0, 2 * len(lags))
    res = compare_family(
        tables, lags=lags, constraints=cons, weighting=ws.method, fit=settings,
        jobs=args.jobs, flutter=check, share=args.share or "E",
        callback=lambda i, n, rows: report(
            "fits", i, n, f"{rows[0].method} m = {rows[0].m}: eps_t " + ", ".join(
                f"{r.eps_total:.4g}" for r in rows)))
    report.close()
    if args.json:
        return _print_json(res, args.source)
    _print_family(args.source, res, lags, check is not None, args.share or "E")
    return 0


def _print_family(source, res, lags, flutter: bool, share: str = "E") -> None:
    """The table of ``msopt compare --machs``."""
    shared = "roots and E" if share == "E" else "roots alone"
    print(f"source {source}; one fit with shared {shared} over Mach "
          f"{', '.join(f'{m:g}' for m in res.machs)} (family) against each table alone "
          f"(independent); eps_t per Mach number (Eq. 30)")
    head = f"{'m':>3} {'mach':>6} {'independent':>12} {'family':>10} {'ratio':>6}"
    if flutter:
        head += f" {'flutter V / omega error % (independent | family)':>52}"
    print(head)
    starred = False
    for m in lags:
        for mach in res.machs:
            a, f = res.row(m, "independent", mach), res.row(m, "family", mach)
            starred = starred or not (a.success and f.success)
            line = (f"{m:3d} {mach:6.3g} {a.eps_total:11.5f}{'' if a.success else '*'} "
                    f"{f.eps_total:9.5f}{'' if f.success else '*'} {f.ratio:6.3f}")
            if flutter:
                line += "  " + " | ".join(
                    "no flutter" if r.flutter_speed_pct is None else
                    f"{r.flutter_speed_pct:+8.3f} / {r.flutter_frequency_pct:+8.3f}"
                    for r in (a, f))
            print(line)
        t_ind = sum(res.row(m, "independent", x).time_s for x in res.machs)
        f0 = res.row(m, "family", res.machs[0])
        print(f"{m:3d} lag states {f0.n_lag_states} per model; time: family {f0.time_s:.2f} s "
              f"(every Mach number at once), independent {t_ind:.2f} s (sum of "
              f"{len(res.machs)} fits); family roots "
              f"{np.array2string(np.asarray(f0.roots), precision=4, separator=', ')}")
    if starred:
        print("* not converged (see --json for the message)")
    print(f"wall time {res.wall_time_s:.1f} s")


def _cmd_roots(args) -> int:
    from .roots import root_study

    problem = _load(args)
    cons = _constraints(args, problem)
    rules = list(args.rules)
    check = None
    if args.flutter:
        check = _flutter_check(problem)
    settings = _settings(args)
    if args.out:
        _check_out_dir(args.out, ROOTS_FILES)
    weighting = _weighting(args, problem)
    report = args.report
    check = _with_baseline(check, problem, report)
    per_m = len(rules) + 1 + (args.starts > 1)
    fits_done = _fits_reporter(report, len(args.lags) * per_m,
                               lambda r: (r.m, r.rule, r.eps_total))

    res = root_study(
        problem.aero, lags=args.lags, rules=rules, starts=args.starts, seed=args.seed,
        constraints=cons, weighting=weighting, fit=settings, flutter=check, jobs=args.jobs,
        callback=fits_done)
    report.close()
    out = res.to_dict()
    out["source"] = str(args.source)
    if args.out:
        out["out"] = [str(p) for p in _write_roots(Path(args.out), res, out)]
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    cols = [*res.rules, "optimized"] + (["multistart"] if res.starts > 1 else [])
    by = {(r.m, r.rule): r for r in res.rows}
    starred = not all(by[(m, c)].success for m in args.lags for c in cols)
    print(f"source {args.source}; weighting {args.w_method or 'normalized'}; eps_t per rule"
          + (" (* not converged)" if starred else ""))
    print(f"{'m':>3} " + " ".join(f"{c:>11s}" for c in cols))
    for m in args.lags:
        cells = [f"{by[(m, c)].eps_total:10.5f}{'' if by[(m, c)].success else '*':1s}"
                 for c in cols]
        print(f"{m:3d} " + " ".join(f"{c:>11s}" for c in cells))
    print("optimized roots (one start): value, constraint it sits on, d eps_t / d log(-r)")
    for r in res.table("optimized"):
        parts = [f"{x:.4g} ({a}, {s:+.2g})" for x, a, s in
                 zip(r.roots, r.root_activity, r.sensitivity, strict=True)]
        print(f"{r.m:3d} " + "; ".join(parts))
    if res.starts > 1:
        for r in res.table("multistart"):
            e = np.asarray(r.starts_eps)
            print(f"{r.m:3d} {res.starts} starts: best {e.min():.5g}, median "
                  f"{np.median(e):.5g}, worst {e.max():.5g}")
    if check is not None:
        print("state-space flutter speed error (%) against p-k")
        for m in args.lags:
            cells = []
            for c in cols:
                v = by[(m, c)].flutter_speed_pct
                cells.append("-" if v is None else f"{v:+.3f}")
            print(f"{m:3d} " + " ".join(f"{c:>11s}" for c in cells))
    if args.out:
        print(f"written {', '.join(out['out'])}")
    print(f"wall time {res.wall_time_s:.1f} s")
    return 0


def _write_roots(target: Path, res, out) -> list[Path]:
    """roots.json and roots.png written into a fresh directory next to ``target``, which
    then replaces ``target`` as a whole, one writer at a time (:class:`OutputDir`: the
    previous one stays until the new one is complete; a directory with other files is
    refused)."""
    from . import plotting
    from ._outdir import OutputDir

    with OutputDir(target, owned=ROOTS_FILES) as od:
        tmp = od.stage()
        (tmp / "roots.json").write_text(json.dumps(out, indent=2))
        plotting.save(plotting.root_study_chart(res), tmp / "roots.png")
        final = od.commit()
    return [final / "roots.json", final / "roots.png"]


def _cmd_flutter(args) -> int:
    from .fit import FitResult
    from .flutter import DIVERGENCE_KINDS, pk_flutter, statespace_flutter
    from .spec import run_fit

    if args.model and args.fit_n_roots is not None:
        raise ValueError("--lags applies without --model (the roots of the fit made then)")
    if args.method == "pk" and (args.model or args.fit_n_roots is not None):
        raise ValueError("--model and --lags apply to --method statespace")
    fit = None
    if args.model:
        try:
            fit = FitResult.load(args.model)
        except (ValueError, OSError) as exc:
            raise ValueError(f"--model: {exc}") from None
    problem = _load(args)
    rho = args.rho if args.rho is not None else problem.rho
    v = args.velocities if args.velocities is not None else problem.velocities
    if v is None:
        raise ValueError("no velocities: give --velocities V1:V2:N (the source has none)")
    if rho is None:
        raise ValueError("no air density: give --rho (the source has none)")
    if problem.structure is None:
        raise ValueError("the source has no structure (M, K): flutter needs it")
    try:
        sweep = SpeedSweep(rho, v)
    except (TypeError, ValueError) as exc:  # the sweep's own checks, named as flags
        raise ValueError(f"--{exc}".replace("--rho must", "--rho (air density) must")) from None
    units = problem.aero.units
    report = args.report
    extra = {}
    if args.method == "pk":
        report("p-k speeds", 0, len(sweep))
        res = pk_flutter(problem.aero, problem.structure, sweep=sweep, units=units,
                         callback=lambda i, n: report("p-k speeds", i, n))
    else:
        if fit is not None:
            if fit.data.n_s != problem.aero.n_s:
                raise ValueError(f"--model {args.model}: fit has n_s = {fit.data.n_s}, the "
                                 f"source {problem.aero.n_s}")
        else:  # a free-root NLP fit (give --model to use a saved one)
            spec = _fit_spec(args, FitSpec(method="nlp", free_roots=True))
            fit = run_fit(problem, spec, progress=within(report, "fit"))
        report("state-space speeds", 0, len(sweep))
        res = statespace_flutter(fit, problem.structure, sweep=sweep, units=units,
                                 callback=lambda i, n: report("state-space speeds", i, n))
        extra = {"model": {"method": fit.method, "n_lag_states": int(fit.n_lag_states),
                           "eps_total": float(fit.eps_total),
                           "roots": [float(r) for r in fit.roots]}}
    out = res.summary()
    out.update(extra)
    out["source"] = str(args.source)
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"source {args.source}  method {res.method}  units {units or '-'}  "
          f"rho {rho:g}  V {v[0]:g}..{v[-1]:g} ({v.size} points)")
    if extra:
        mdl = extra["model"]
        print(f"model  {mdl['method']}, {mdl['n_lag_states']} lag states, "
              f"eps_t {mdl['eps_total']:.5g}")
    if problem.aero.rigid_modes:
        d = problem.aero
        print("rigid-body modes " + ", ".join(d.col_labels[i] for i in d.rigid_modes))
        print("rigid-body branches " + ", ".join(res.branch_names[j]
                                                 for j in res.rigid_branches))
    for u in res.unstable_at_start:
        print(f"unstable at the first speed: root {u['root'][0]:.4g}{u['root'][1]:+.4g}i "
              f"({u['branch']}): {u['cause']}")
    if not res.flutter:
        print("no flutter in the speed range")
    for f in res.flutter:
        print(f"flutter  V = {f['speed']:.6g}  q = {f['dynamic_pressure']:.6g}  "
              f"omega = {f['frequency_rad_s']:.5g} rad/s ({f['frequency_hz']:.4g} Hz)  "
              f"k = {f['k']:.4g}  branch {f['branch']} ({f['branch_name']}): {f['mechanism']}")
    for d in res.divergence:
        where = "" if d["in_sweep"] is not False else f"; outside the sweep {v[0]:g}..{v[-1]:g}"
        print(f"divergence  V = {d['speed']:.6g}  q = {d['dynamic_pressure']:.6g}  "
              f"({DIVERGENCE_KINDS.get(d['kind'], d['kind'])}{where})")
    return 0


def _cmd_build(args) -> int:
    from .build import build
    from .problemfile import load_spec

    spec = None if args.problem is None else load_spec(args.problem)
    res = build(spec, out=args.out, progress=args.report)
    args.report.close()
    s = res.summary
    if args.json:
        print(json.dumps(s, indent=2, default=str))
        return 0
    f = s["fit"]
    print(f"built {s['title'] or s['source']}")
    print(f"  fit       {f['method']}, {f['n_lag_states']} lag states, eps_t {f['eps_total']:.5g}"
          f" (ALS warm start {f.get('als_eps_total') or float('nan'):.5g}), "
          f"{f.get('solver_status') or ''}")
    m = s["model"]
    print(f"  model     {m['n_states']} states at V = {m['reference_velocity']:g}; frequency-"
          f"response identity {s['checks']['frequency_response_max_rel_error']:.1e}")
    for name in ("pk", "statespace"):
        fl = s["flutter"][name]
        if fl and fl["flutter"]:
            p = fl["flutter"][0]
            print(f"  flutter   {name:10s} V = {p['speed']:.6g}  {p['frequency_hz']:.4g} Hz  "
                  f"k = {p['k']:.4g}")
    e = s["flutter"]["error_pct"]
    if e.get("speed_pct") is not None:
        print(f"  model vs p-k: speed {e['speed_pct']:+.2f} %, q {e['dynamic_pressure_pct']:+.2f}"
              f" %, frequency {e['frequency_pct']:+.2f} %")
    if s.get("gust"):
        for line in _gust_lines(s["gust"]):
            print(f"  gust      {line}")
    if s.get("envelope"):
        for line in _margin_lines(s["envelope"]) + [s["envelope"]["message"]]:
            print(f"  envelope  {line}")
    files = [str(Path(v).relative_to(res.out_dir)) for v in res.outputs.values()]
    print(f"  outputs   {res.out_dir}/: " + ", ".join(files))
    print(f"  time      {s['times_s']['total']:.1f} s")
    return 0


def _gust_lines(g: dict) -> list[str]:
    """Lines of a gust study (``GustStudy.to_dict()``): the envelope of the peak loads
    and the turbulence RMS, model against table."""
    rows = g["discrete"]
    lines = [f"{len(rows)} gradients, H = {rows[0]['gradient']:g} to "
             f"{rows[-1]['gradient']:g}; envelope of the peaks, model / table / error:"]
    for name, e in g["envelope"].items():
        errs = [abs(r["peaks"][name]["error_pct"]) for r in rows
                if r["peaks"][name]["error_pct"] is not None]
        if e["error_pct"] is None or not errs:
            lines.append(f"  {name:20s} {e['model']:11.5g} {e['table']:11.5g}  (zero in the "
                         f"table: symmetry)")
            continue
        lines.append(f"  {name:20s} {e['model']:11.5g} {e['table']:11.5g} "
                     f"{e['error_pct']:+6.2f} % (largest per gradient {max(errs):.2f} %)")
    closed = g.get("discrete_closed_loop") or []
    if closed:
        lines.append("closed loop: largest peak per output over the gradients, model / table:")
        for name in g["envelope"]:
            m = max(r["peaks"][name]["model"] for r in closed)
            t = max(r["peaks"][name]["table"] for r in closed)
            if g["envelope"][name]["error_pct"] is not None:
                lines.append(f"  {name:20s} {m:11.5g} {t:11.5g} {100 * (m / t - 1):+6.2f} %")
    if g["continuous"]:
        lines.append("turbulence (von Karman) RMS per unit sigma, model / table / error, N0:")
        for name, c in g["continuous"].items():
            lines.append(f"  {name:20s} {c['rms_model']:11.5g} {c['rms_table']:11.5g} "
                         f"{c['rms_error_pct']:+6.2f} %  N0 {c['n0_model']:.3g} Hz")
    return lines


def _cmd_gust(args) -> int:
    from .ase import ase_model

    problem = _load(args)
    if problem.structure is None or not problem.loads:
        raise ValueError(f"{args.source}: gust loads need a structure and load outputs "
                         f"(Problem.loads; the .npz keys load_labels, load_psi, load_kinds)")
    gs = _section(GustSection, args, "g_")
    spec = _fit_spec(args)
    cons = _constraints(args, problem)
    weighting = _weighting(args, problem)
    sweep = problem.sweep
    V = args.velocity if args.velocity is not None else (
        sweep.median.V if sweep is not None else None)
    if V is None or problem.rho is None:
        raise ValueError("give --velocity (and a problem with rho): the model's speed")
    flight = FlightCondition(problem.rho, V)
    try:
        gs.gusts(problem.aero, flight)  # the gusts' units and values, before the fit
    except OptionError as exc:
        raise ValueError(_flags(GustSection, str(exc))) from None
    report = args.report
    fit = run_fit(problem, spec, constraints=cons, weighting=weighting,
                  progress=within(report, "fit"))
    model = ase_model(fit, problem.structure, flight,
                      sensors=list(problem.loads), hinge_outputs=gs.hinge_moments)
    try:
        study = gs.study(model, problem.aero, problem.structure, list(problem.loads),
                         callback=lambda i, n: report("gust responses", i, n))
    except OptionError as exc:
        raise ValueError(_flags(GustSection, str(exc))) from None
    report.close()
    out = study.to_dict() | {"source": str(args.source), "velocity": V,
                             "fit": {"eps_total": fit.eps_total,
                                     "n_lag_states": fit.n_lag_states,
                                     "status": fit.get("solver_status", fit.status)}}
    if args.json:
        print(json.dumps(out, indent=2, default=float))
        return 0
    print(f"source {args.source}; model at V = {V:g} ({fit.n_lag_states} lag states, eps_t "
          f"{fit.eps_total:.4g})")
    for line in _gust_lines(out):
        print(line)
    return 0


def _envelope_spec(args):
    """The problem file of ``msopt envelope`` and its [envelope] with the flags on top."""
    from dataclasses import replace

    from .problemfile import load_spec
    from .registry import problem_file

    path = Path(args.problem)
    if not path.is_file():
        found = problem_file(args.problem)
        if found is None:
            raise ValueError(f"{args.problem!r} is neither a problem file nor a bundled "
                             f"problem with one (see 'msopt problems')")
        path = found
    spec = load_spec(path)
    base = spec.envelope if spec.envelope is not None else EnvelopeSection()
    try:
        section = replace(base, **given_args(EnvelopeSection, args, prefix="e_"))
    except OptionError as exc:
        raise ValueError(_flags(EnvelopeSection, str(exc))) from None
    return spec, section


def _margin_lines(b) -> list[str]:
    """The margin table of a flutter boundary (``FlutterBoundary.to_dict()``)."""
    lines = [f"{'altitude m':>10} {'Mach':>7} {'TAS':>8} {'KEAS':>7} {'Hz':>6} "
             f"{'V_D KEAS':>8} {'req KEAS':>8} {'margin %':>8}  status"]

    def f(x, fmt):
        return "-".rjust(int(fmt.split(".")[0])) if x is None else format(x, fmt)

    rows = b["rows"] or [dict(p, vd_keas=None, required_keas=None, margin=None,
                              status="-" if p["success"] else "no point",
                              note="" if p["success"] else p["message"])
                         for p in b["points"]]
    for r in rows:
        m = None if r["margin"] is None else 100 * r["margin"]
        lines.append(f"{r['altitude_m']:10.0f} {f(r['mach'], '7.4f')} {f(r['tas'], '8.2f')} "
                     f"{f(r['keas'], '7.1f')} {f(r['frequency_hz'], '6.3f')} "
                     f"{f(r['vd_keas'], '8.1f')} {f(r['required_keas'], '8.1f')} "
                     f"{f(m, '8.1f')}  {r['status']}")
        if r.get("note"):
            lines.append(f"{'':10} {r['note']}")
    return lines


def _cmd_envelope(args) -> int:
    spec, section = _envelope_spec(args)
    for flag, value in (("--out", args.out), ("--figure", args.figure)):
        if value:
            _file_flag(flag, value)
    problem = spec.data.load(spec.base_dir)
    try:
        sweep = spec.flight.sweep(problem) if section.eas is None else None
    except OptionError as exc:
        raise ValueError(f"{exc}; or give --eas") from None
    report = args.report
    n_alt = len(section.altitudes)
    report("altitudes", 0, n_alt)
    res = section.boundary(problem, sweep, jobs=args.jobs,
                           callback=lambda i, n, rows: report(
                               "altitudes", i, n, f"{rows[0].altitude_m:g} m: "
                                                  f"{rows[0].message}"))
    report.close()
    out = res.to_dict() | {"source": str(spec.data.source), "title": spec.title}
    if args.out:
        _write_whole(Path(args.out), json.dumps(out, indent=2))
    if args.figure:
        from . import plotting

        plotting.save(plotting.flutter_boundary(res), args.figure)
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    env = res.envelope
    print(f"{spec.title or spec.data.source}: matched-point flutter, tables at Mach "
          f"{res.mach_range[0]:g} to {res.mach_range[1]:g} (p-k), units {res.units}")
    if env is not None:
        x = env.crossover_altitude_m()
        print(f"V_D {env.vd_keas:g} KEAS / M_D {env.md:g}"
              + (f" (M_D above {x:.0f} m)" if x is not None else "")
              + f"; required margin {100 * env.margin:g} % in EAS (CS/FAR 25.629(b)(1))")
    for line in _margin_lines(out):
        print(line)
    print(res.message)
    for name in ("out", "figure"):
        if getattr(args, name):
            print(f"written {getattr(args, name)}")
    return 0


def _negative_lists(argv: list[str]) -> list[str]:
    """``--root-bounds -4,-0.001`` as ``--root-bounds=-4,-0.001``: argparse takes a value
    that starts with ``-`` and is not one plain number for an option."""
    import re

    out, i = [], 0
    number_list = re.compile(r"^-[\d.][\deE.+-]*(,[-+]?[\d.][\deE.+-]*)+$")
    while i < len(argv):
        a = argv[i]
        if a.startswith("--") and "=" not in a and i + 1 < len(argv) \
                and number_list.match(argv[i + 1]):
            out.append(f"{a}={argv[i + 1]}")
            i += 2
            continue
        out.append(a)
        i += 1
    return out


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``msopt`` console script."""
    from ._interrupt import Terminated, install_handlers

    argv = _negative_lists(list(sys.argv[1:] if argv is None else argv))
    args = _parser().parse_args(argv)
    install_handlers()
    logging.basicConfig(level=logging.DEBUG if args.debug else logging.WARNING,
                        format="%(name)s: %(message)s")
    commands = {"problems": _cmd_problems, "fit": _cmd_fit, "compare": _cmd_compare,
                "roots": _cmd_roots, "flutter": _cmd_flutter, "build": _cmd_build,
                "gust": _cmd_gust, "envelope": _cmd_envelope}
    from ._progress import Reporter
    from .build import BuildError

    args.report = Reporter(f"msopt {args.command}", quiet=args.quiet)
    try:
        with args.report.capture():  # progress and warnings: one renderer
            return commands[args.command](args)
    except KeyboardInterrupt as exc:
        detail = f" ({exc})" if str(exc) else ""
        if isinstance(exc, Terminated):
            print(f"msopt: terminated{detail}", file=sys.stderr)
            return 143
        print(f"msopt: interrupted{detail}", file=sys.stderr)
        return 130
    except (ValueError, TypeError, OSError, BuildError) as exc:
        if args.debug:
            raise
        msg = " ".join(str(exc).split())  # one line
        print(f"msopt: error: {msg}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
