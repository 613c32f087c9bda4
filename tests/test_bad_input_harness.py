"""Bad input at every boundary, generated: every flag of every ``msopt`` subcommand
(from the parser and the typed option metadata of its section), every problem-file key
(from :func:`msopt.problemfile.schema` and the sections' metadata), every ``.npz`` key
(:data:`msopt.io.NPZ_KEYS`) and the parameters of the main public functions, each
given a table of mutations (wrong type, a fraction where an integer is meant, complex
where real, real where complex, NaN, inf, zero, negative, empty, wrong shape, out of
range, conflicting pairs, unknown names, missing parts).

Each case must give one line naming the field (and, where it can be printed, the bad
value); on the command line exit status 2, no traceback, nothing written, and the error
before any long work: the fits' ALS cycles and NLP graph, the flutter sweeps, the
comparison sweeps, the gust integrations and the build steps after ``load`` raise
:class:`LongWork` here. A new option of a section gets its cases without a change here;
a new flag outside the sections fails ``test_every_flag_has_cases`` until it has some.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import itertools
import re
import typing
from collections import Counter
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
import pytest

import problems
from msopt import cli, registry
from msopt._options import base, choices, hints, int_range, names
from msopt.io import NPZ_KEYS, write_npz
from msopt.problemfile import schema
from msopt.sections import (
    ROWS,
    SECTIONS,
    CompareSection,
    ConstraintsSection,
    EnvelopeSection,
    GustSection,
    WeightingSection,
)
from msopt.spec import FitSpec

OP4 = str(Path(problems.__file__).parent / "ha145b.op4")
OP4_K = "1e-6,0.001,0.05,0.1,0.2,0.5,1.0"

# the categories of mutation (README "Bad input" lists them)
CATEGORIES = ("wrong type", "fraction", "complex", "real", "nan", "inf", "zero", "negative",
              "empty", "wrong shape", "out of range", "conflict", "unknown", "missing")


@dataclass(frozen=True)
class Case:
    """One bad input: ``kind`` (cli, file, npz, api), its mutation ``category``, an
    ``id``, the ``field`` the message must name, what to run, and the bad ``value`` the
    message must show (None: not printable, e.g. an empty string)."""

    kind: str
    category: str
    id: str
    field: str
    run: object
    value: str | None = None
    exc: tuple = (ValueError, TypeError)
    covers: str = ""  # cli: the subcommand and destination of the flag mutated


# --------------------------------------------------------------------------------------
# the command line: every flag of every subcommand
# --------------------------------------------------------------------------------------
SECTION_OF = {"w_": WeightingSection, "c_": ConstraintsSection, "cmp_": CompareSection,
              "g_": GustSection, "fit_": FitSpec, "e_": EnvelopeSection}
SOURCE = {"fit": "typical_section", "compare": "typical_section",
          "roots": "typical_section", "flutter": "typical_section", "gust": "transport",
          "build": "@IN@/fast.toml", "envelope": "transport"}
SPEED = {"typical_section": "100", "transport": "200"}  # a stable speed of each


def subparsers() -> dict:
    p = cli._parser()
    sp = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sp.choices)


def _field_of(dest: str):
    for prefix, cls in SECTION_OF.items():
        if dest.startswith(prefix):
            name = dest[len(prefix):]
            if name in {f.name for f in fields(cls)}:
                return cls, next(f for f in fields(cls) if f.name == name)
    return None, None


def _bounds(f, integer: bool) -> list:
    """Values just outside the field's declared range, with their category."""
    meta, out = f.metadata, []
    fmt = (lambda x: str(int(x))) if integer else (lambda x: repr(float(x)))
    if meta.get("least") is not None:
        lo = meta["least"] - 1
        out.append(("negative" if lo < 0 and meta["least"] == 0 else
                    "zero" if lo == 0 else "out of range", fmt(lo)))
    if meta.get("above") is not None:
        out.append(("zero" if meta["above"] == 0 else "out of range", fmt(meta["above"])))
        if meta["above"] == 0:
            out.append(("negative", fmt(-1)))
    if meta.get("below") is not None:
        out.append(("out of range", fmt(meta["below"])))
    if meta.get("most") is not None:
        out.append(("out of range", fmt(meta["most"] * 10 + 1)))
    return out


# mutations of particular fields (their meaning, beyond their type)
FIELD_EXTRA = {
    (FitSpec, "roots"): [("out of range", "0.1,-0.5", "0.1"), ("conflict", "-0.5,-0.5", "-0.5")],
    (FitSpec, "root_bounds"): [("conflict", "-0.1,-1", "-0.1"), ("out of range", "-1,0.5", "0.5")],
    (ConstraintsSection, "kf"): [("out of range", "0.33", "0.33")],
    (ConstraintsSection, "kg"): [("out of range", "0.33", "0.33")],
    (GustSection, "gradients"): [("out of range", "1,2", "1.0"), ("out of range", "200", "200")],
    (CompareSection, "lags"): [("negative", "-2:3", "-2")],
}


def section_mutations(cls, f) -> list:
    """(category, value, value in the message) of a section field's flag."""
    t = base(hints(cls)[f.name])
    parse = f.metadata.get("parse")
    if parse is int_range:
        return [("wrong type", "2:x", "'2:x'"), ("fraction", "2.5", "'2.5'"),
                ("zero", "0", "0"), ("empty", "", None), ("out of range", "5:2", None)]
    if parse is names:
        return [("unknown", "bogus", "bogus"), ("empty", "", None), ("empty", ",", None)]
    if choices(t):
        return [("unknown", "bogus", "'bogus'"), ("empty", "", None),
                ("wrong type", str(choices(t)[0]).upper(), str(choices(t)[0]).upper())]
    if t in (int, float):
        out = [("wrong type", "abc", "'abc'"), ("complex", "1+2j", "'1+2j'"),
               ("empty", "", None)]
        if t is int:
            out += [("fraction", "2.5", "'2.5'"), ("nan", "nan", "'nan'")]
        else:
            out += [("nan", "nan", "nan"), ("inf", "inf", "inf"), ("inf", "-inf", "-inf")]
        return out + [(c, v, v) for c, v in _bounds(f, t is int)]
    if typing.get_origin(t) is tuple:
        out = [("wrong type", "a,b", "'a,b'"), ("nan", "-1,nan", "nan"),
               ("complex", "-1,1+2j", "'-1,1+2j'"), ("inf", "-inf,-1", "-inf")]
        if len(typing.get_args(t)) == 2 and typing.get_args(t)[1] is not Ellipsis:
            out += [("wrong shape", "-1", "1"), ("wrong shape", "-3,-2,-1", "3")]
        else:
            out += [("empty", "", None)]
        return out
    raise AssertionError(f"no mutations for {cls.__name__}.{f.name}: {t}")  # pragma: no cover


def _context(cmd: str, cls, f) -> list:
    """Flags that make the field apply (its method, physical weighting)."""
    if cls is FitSpec and cmd in ("fit", "gust"):
        ms = f.metadata.get("methods")
        if ms and "nlp" not in ms:
            return ["--method", ms[0]]
    if cls is WeightingSection and f.name != "method":
        ctx = ["--weighting", "physical"]
        return ctx if f.name == "velocity" else ctx + ["--weight-velocity", SPEED[SOURCE[cmd]]]
    if cls is FitSpec and cmd == "flutter":
        return ["--method", "statespace"]
    return []


def _flag_cases(cmd: str, action) -> list:
    cls, f = _field_of(action.dest)
    if f is None:
        return []
    flag = action.option_strings[0]
    named = "|".join(action.option_strings)
    src = [SOURCE[cmd]]
    out = []
    ctx = _context(cmd, cls, f)
    t = base(hints(cls)[f.name])
    if isinstance(action, argparse._StoreConstAction):  # --no-kf: its pair
        pos = flag.replace("--no-", "--")
        return [Case("cli", "conflict", f"{cmd} {flag} {pos}", pos,
                     [cmd, *src, *ctx, f"{pos}=1.0", flag])]
    if t is bool:
        neg = action.option_strings[1]
        return [Case("cli", "conflict", f"{cmd} {flag} {neg}", flag,
                     [cmd, *src, *ctx, flag, neg]),
                Case("cli", "wrong type", f"{cmd} {flag}=yes", flag,
                     [cmd, *src, *ctx, f"{flag}=yes"], "'yes'")]
    for category, value, shown in section_mutations(cls, f) + FIELD_EXTRA.get((cls, f.name),
                                                                                []):
        out.append(Case("cli", category, f"{cmd} {flag}={value}", named,
                        [cmd, *src, *ctx, f"{flag}={value}"], shown))
    return out


def _store_true(cmd, flag, src):
    return [Case("cli", "wrong type", f"{cmd} {flag}=1", flag, [cmd, *src, f"{flag}=1"],
                 "'1'")]


def _values(cmd, flag, src, values, ctx=()):
    return [Case("cli", c, f"{cmd} {flag}={v}", flag, [cmd, *src, *ctx, f"{flag}={v}"], s)
            for c, v, s in values]


COUNT = [("zero", "0", "0"), ("negative", "-1", "-1"), ("fraction", "2.5", "'2.5'"),
         ("wrong type", "abc", "'abc'")]
POSITIVE = [("zero", "0", "0"), ("negative", "-1", "-1"), ("nan", "nan", "nan"),
            ("inf", "inf", "inf"), ("wrong type", "abc", "'abc'"),
            ("complex", "1+2j", "'1+2j'")]


def _other_cases(cmd: str, action, tmp: Path) -> list:
    """The flags outside the sections, by their destination."""
    flag = action.option_strings[0] if action.option_strings else action.dest
    src = [SOURCE.get(cmd, "")]
    dest = action.dest
    if isinstance(action, argparse._StoreTrueAction):
        return _store_true(cmd, flag, src if cmd != "build" else [])
    if dest == "source":
        return [Case("cli", "unknown", f"{cmd} nosuch", "nosuch", [cmd, "nosuch"], None),
                Case("cli", "missing", f"{cmd} missing.npz", "missing.npz",
                     [cmd, str(tmp / "missing.npz")], None),
                Case("cli", "wrong type", f"{cmd} garbage.npz", "garbage.npz",
                     [cmd, str(tmp / "garbage.npz")], None)]
    if dest == "k":
        return (_values(cmd, flag, [OP4], [
            ("wrong type", "a,b", "'a,b'"), ("nan", "nan" + OP4_K[4:], "nan"),
            ("empty", "", None), ("negative", "-1" + OP4_K[4:], "-1"),
            ("inf", OP4_K[:-3] + "inf", "inf"), ("complex", OP4_K[:-3] + "1+2j", "1+2j"),
            ("out of range", "0.2,0.1,0.3,0.4,0.5,0.6,0.7", "0.2")], ["--b", "65.6"])
            + [Case("cli", "conflict", f"{cmd} --k on an .npz", "--k",
                    [cmd, SOURCE[cmd], "--k", "0.1,0.2"])])
    if dest == "b":
        return (_values(cmd, flag, [OP4], POSITIVE, ["--k", OP4_K])
                + [Case("cli", "conflict", f"{cmd} --b on an .npz", "--b",
                        [cmd, SOURCE[cmd], "--b", "1"])])
    if dest == "mach":
        return (_values(cmd, flag, [OP4], [
            ("wrong type", "a", "'a'"), ("nan", "nan", "nan"), ("empty", "", None),
            ("negative", "-0.5", "-0.5"), ("inf", "inf", "inf"),
            ("out of range", "0.8,0.6", "0.8,0.6"), ("complex", "1+2j", "1+2j")],
            ["--k", OP4_K, "--b", "65.6"])
            + [Case("cli", "conflict", f"{cmd} --mach on an .npz", "--mach",
                    [cmd, SOURCE[cmd], "--mach", "0.5"])])
    if dest == "machs":
        return [Case("cli", c, f"{cmd} --machs={v} ({src_})", "--machs",
                     [cmd, src_, f"--machs={v}"], shown)
                for c, v, src_, shown in (
                    ("wrong type", "abc", "transport", "'abc'"),
                    ("empty", "", "transport", None),
                    ("wrong shape", "0.5", "transport", "'0.5'"),
                    ("out of range", "0.55,0.6", "transport", "0.55"),
                    ("nan", "nan,0.6", "transport", None),
                    ("missing", "all", "typical_section", None))]
    if dest == "share":
        return [Case("cli", "unknown", f"{cmd} --share=bogus", "--share",
                     [cmd, "transport", "--machs=all", "--share=bogus"], "'bogus'"),
                Case("cli", "conflict", f"{cmd} --share without --machs", "--share",
                     [cmd, *src, "--share", "roots"], "roots")]
    if dest == "mach_ref":
        return (_values(cmd, flag, [OP4], [
            ("wrong type", "a", "'a'"), ("nan", "nan", "nan"), ("negative", "-1", "-1")],
            ["--k", OP4_K, "--b", "65.6"])
            + [Case("cli", "out of range", f"{cmd} --mach-ref not in --mach", "mach_ref",
                    [cmd, OP4, "--k", OP4_K, "--b", "65.6", "--mach", "0.5",
                     "--mach-ref", "0.7"])])
    if dest == "figure":
        return [Case("cli", "wrong type", f"{cmd} --figure under a file", "--figure",
                     [cmd, *src, "--figure", str(tmp / "table.npz" / "x.png")], None),
                Case("cli", "missing", f"{cmd} --figure in a missing directory", "--figure",
                     [cmd, *src, "--figure", str(tmp / "no" / "x.png")], None)]
    if dest == "jobs":
        return _values(cmd, flag, src, COUNT)
    if dest == "out":
        cases = [Case("cli", "wrong type", f"{cmd} --out under a file",
                      "--out|output" if cmd == "build" else "--out",
                      [cmd, *src, "--out", str(tmp / "table.npz" / "x")], None)]
        if cmd == "fit":
            cases.append(Case("cli", "missing", f"{cmd} --out in a missing directory",
                              "--out", [cmd, *src, "--out", str(tmp / "no" / "x")], None))
        if cmd == "roots":
            cases.append(Case("cli", "conflict", f"{cmd} --out of other files", "--out",
                              [cmd, *src, "--out", str(tmp)], None))
        return cases
    if dest == "rules":
        return _values(cmd, flag, src, [("unknown", "bogus", "bogus"), ("empty", "", None),
                                        ("empty", ",", None)])
    if dest == "starts":
        return _values(cmd, flag, src, COUNT)
    if dest == "seed":
        return _values(cmd, flag, src, COUNT[1:])
    if dest == "lags":
        return _values(cmd, flag, src, [("zero", "0", "0"), ("wrong type", "2:x", "'2:x'"),
                                        ("fraction", "2.5", "'2.5'"),
                                        ("empty", "", None), ("out of range", "5:2", None)])
    if dest == "method":
        return _values(cmd, flag, src, [("unknown", "bogus", "'bogus'")])
    if dest == "model":
        return [Case("cli", "missing", f"{cmd} --model missing", "--model",
                     [cmd, *src, "--method", "statespace", "--model", str(tmp / "none.npz")]),
                Case("cli", "wrong type", f"{cmd} --model of a table", "--model",
                     [cmd, *src, "--method", "statespace", "--model", str(tmp / "table.npz")]),
                Case("cli", "conflict", f"{cmd} --model with --method pk", "--model",
                     [cmd, *src, "--model", str(tmp / "table.npz")])]
    if dest == "velocities":
        return _values(cmd, flag, src, [
            ("wrong shape", "1:2", "'1:2'"), ("wrong type", "a:b:3", "'a:b:3'"),
            ("fraction", "50:100:2.5", "'50:100:2.5'"), ("out of range", "50:100:1", "1"),
            ("nan", "nan:100:3", "nan"), ("inf", "50:inf:3", "inf"),
            ("zero", "0:100:3", "0."), ("negative", "-50:100:3", "-50"),
            ("out of range", "100:50:3", "100")])
    if dest in ("rho", "velocity"):
        return _values(cmd, flag, src, POSITIVE)
    if dest == "problem" and cmd == "envelope":
        return [Case("cli", "missing", "envelope missing.toml", "missing.toml",
                     ["envelope", str(tmp / "missing.toml")]),
                Case("cli", "unknown", "envelope nosuch", "nosuch", ["envelope", "nosuch"])]
    if dest == "problem":
        return [Case("cli", "missing", "build missing.toml", "missing.toml",
                     ["build", str(tmp / "missing.toml")]),
                Case("cli", "wrong type", "build garbage.toml", "garbage.toml",
                     ["build", str(tmp / "garbage.toml")]),
                Case("cli", "wrong type", "build a directory", "dir",
                     ["build", str(tmp / "dir")])]
    return []


# conflicting flags (pairs whose members are each fine)
CONFLICTS = [
    ("fit", ["--roots=-0.1,-0.5", "--n-roots", "2"], "--roots"),
    ("fit", ["--no-k0", "--k0-tol", "1e-3"], "--k0-tol"),
    ("fit", ["--no-free-roots", "--starts", "2"], "--starts"),
    ("fit", ["--no-free-roots", "--root-bounds=-2,-0.1"], "--root-bounds"),
    ("fit", ["--method", "als", "--free-roots"], "--free-roots"),
    ("fit", ["--method", "roger", "--max-iter", "5"], "--max-iter"),
    ("fit", ["--method", "nlp", "--rtol", "1e-3"], "--rtol"),
    ("fit", ["--method", "als", "--preserve-flutter"], "--preserve-flutter"),
    ("fit", ["--weight-floor", "0.01"], "--weight-floor"),
    ("fit", ["--weight-velocity", "100"], "--weight-velocity"),
    ("fit", ["--lags", "2", "--lags", "3"], "--lags"),
    ("fit", ["--roots=-0.1", "--roots=-0.2"], "--roots"),
    ("compare", ["--methods", "nlp_preserve"], "--methods"),
    ("compare", ["--methods", "als,als"], "--methods"),
    ("flutter", ["--method", "statespace", "--model", "x.npz", "--lags", "3"], "--lags"),
    ("flutter", ["--lags", "3"], "--lags"),
    ("gust", ["--method", "roger", "--preserve-flutter"], "--preserve-flutter"),
    ("gust", ["--turbulence", "--no-turbulence"], "--turbulence"),
]


def cli_cases(tmp: Path) -> list:
    out = []
    for cmd, sp in subparsers().items():
        for action in sp._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            out += [dataclasses.replace(c, covers=f"{cmd} {action.dest}") for c in
                    _flag_cases(cmd, action) or _other_cases(cmd, action, tmp)]
    for cmd, args, flag in CONFLICTS:
        out.append(Case("cli", "conflict", f"{cmd} {' '.join(args)}", flag,
                        [cmd, SOURCE[cmd], *args]))
    out.append(Case("cli", "unknown", "problems --bogus", "--bogus", ["problems", "--bogus"]))
    out.append(Case("cli", "missing", "no subcommand", "command", []))
    return out


# --------------------------------------------------------------------------------------
# the problem file: every key of every table and row
# --------------------------------------------------------------------------------------
BASE = {"data": {"source": '"typical_section"'},
        "output": {"figures": "false", "report": "false"}}
# what a key needs to apply: its table's other keys (and other tables)
FILE_CONTEXT = {
    "weighting": {"weighting": {"method": '"physical"', "velocity": "100.0"}},
    "data": {"data": {"source": f'"{OP4}"', "k": f"[{OP4_K}]", "b": "65.616"}},
    "sensors": {"data": {"source": '"typical_section_flap"'}},
    "actuators": {"data": {"source": '"typical_section_flap"'}},
    "control": {"data": {"source": '"typical_section_flap"'}},
}
ROW_BASE = {
    ("constraints", "columns"): {"column": "0"},
    ("constraints", "terms"): {"row": "0", "column": "0"},
    ("sensors",): {"name": '"s"', "psi": "[1.0, 0.0]"},
    ("actuators",): {"real_pole": "100.0", "omega": "100.0", "zeta": "0.7"},
}


def _toml(tables: dict, rows: dict) -> str:
    lines = []
    for name, kv in tables.items():
        lines.append(f"[{name}]")
        lines += [f"{k} = {v}" for k, v in kv.items()]
    for path, items in rows.items():
        for kv in items:
            lines.append(f"[[{'.'.join(path)}]]")
            lines += [f"{k} = {v}" for k, v in kv.items()]
    return "\n".join(lines) + "\n"


def _merge(*dicts) -> dict:
    out: dict = {}
    for d in dicts:
        for t, kv in d.items():
            out.setdefault(t, {}).update(kv)
    return out


def toml_mutations(types: tuple, f=None, cls=None) -> list:
    """(category, TOML value, value in the message) for a key of these TOML types."""
    if set(types) == {int, float, bool}:  # a match point, or false
        return [("wrong type", "true", "true"), ("wrong type", '"x"', "'x'"),
                ("nan", "nan", "nan"), ("negative", "-1.0", "-1"), ("zero", "0.0", "0")]
    t = base(hints(cls)[f.name]) if f is not None else None
    out = []
    if str not in types:
        out.append(("wrong type", '"abc"', "abc"))
    if bool not in types:
        out.append(("wrong type", "true", "boolean"))
    if list not in types:
        out.append(("wrong type", "[1.0]", "[1.0]"))
    if types == (int,):
        out += [("fraction", "2.5", "2.5"), ("nan", "nan", "nan")]
    if float in types:
        out += [("nan", "nan", "nan"), ("inf", "inf", "inf")]
    if t is not None and choices(t):
        out += [("unknown", '"bogus"', "bogus"), ("empty", '""', None)]
    elif types == (str,):
        out += [("wrong type", "5", "5")]
    if types == (bool,):
        out += [("wrong type", "1", "1")]
    if t is not None and t in (int, float):
        out += [(c, v, v) for c, v in _bounds(f, t is int)]
    if list in types and t is not None and typing.get_origin(t) is tuple:
        item = (typing.get_args(t) or (object,))[0]
        out += [("wrong type", "5", "5")] if types == (list,) else []
        if item in (int, float):
            out += [("wrong type", '["a"]', "a"), ("nan", "[nan]", "nan"),
                    ("complex", '[[1.0, 2.0]]', "[1.0, 2.0]")]
            if item is int:
                out += [("fraction", "[2.5]", "2.5")]
        if choices(item):
            out += [("unknown", '["bogus"]', "bogus")]
        if len(typing.get_args(t)) == 2 and typing.get_args(t)[1] is not Ellipsis:
            out += [("wrong shape", "[-1.0]", "1"), ("wrong shape", "[-3.0, -2.0, -1.0]", "3")]
        elif f.default is not None and f.default != ():
            out += [("empty", "[]", None)]
    return out


FILE_EXTRA = {
    ("fit", "roots"): [("out of range", "[0.1, -0.5]", "0.1")],
    ("fit", "root_bounds"): [("conflict", "[-0.1, -1.0]", "-0.1")],
    ("fit", "n_roots"): [("conflict", "2\nroots = [-0.1, -0.5]", None)],
    ("constraints", "kf"): [("out of range", "0.33", "0.33")],
    ("flight", "velocities"): [("out of range", "[100.0, 50.0]", "100"),
                               ("missing", "{start = 50.0, stop = 100.0}", None),
                               ("fraction", "{start = 50.0, stop = 100.0, num = 2.5}", "2.5"),
                               ("empty", "[]", None), ("negative", "[-50.0, 100.0]", "-50")],
    ("flight", "rho"): [("zero", "0.0", "0"), ("negative", "-1.0", "-1")],
    ("flight", "reference_velocity"): [("zero", "0.0", "0"), ("negative", "-1.0", "-1")],
    ("gust", "gradients"): [("out of range", "[1.0, 2.0]", "1.0")],
    ("data", "source"): [("unknown", '"nosuch"', "nosuch"),
                         ("missing", '"missing.npz"', "missing.npz")],
    ("data", "k"): [("out of range", "[0.2, 0.1, 0.3, 0.4, 0.5, 0.6, 0.7]", "0.2"),
                    ("negative", "[-1.0, 0.1, 0.3, 0.4, 0.5, 0.6, 0.7]", "-1")],
    ("control", "gains"): [("wrong shape", "[[1.0, 2.0]]", "(1, 2)"),
                           ("wrong type", '[["a"]]', "a"), ("nan", "[[nan]]", "nan")],
    ("compare", "lags"): [("negative", "[-2, 3]", "-2")],
    ("compare", "methods"): [("empty", "[]", None)],
}
ROW_EXTRA = {
    ("sensors",): {"psi": [("wrong shape", "[1.0, 0.0, 2.0]", "3")]},
    ("constraints", "columns"): {"column": [("out of range", "7", "7")]},
    ("actuators",): {"surface": [("unknown", '"aileron"', "aileron")],
                     "zeta": [("negative", "-0.7", "-0.7")],
                     "real_pole": [("negative", "-100.0", "-100")]},
}


def _file_case(category, where, field, tables, rows, value, tmp):
    return Case("file", category, f"[{where}] {field} = {value!s:.30}", field,
                _toml(tables, rows), value)


def file_cases() -> list:
    tables, row_schema = schema()
    out = []
    for table, keys in tables.items():
        if not isinstance(keys, dict):
            continue
        cls = SECTIONS.get(table) or (FitSpec if table == "fit" else None)
        ctx = FILE_CONTEXT.get(table, {})
        for key, types in keys.items():
            f = next((x for x in fields(cls) if key in (x.name, *x.metadata.get("aliases", ()),
                                                         *x.metadata.get("file_aliases",
                                                                         ()))), None)
            if f is None or f.metadata.get("toml") == (list,) and not typing.get_args(
                    base(hints(cls)[f.name])) and (table, key) not in FILE_EXTRA:
                continue  # rows of arrays of tables: below
            muts = toml_mutations(types, f, cls) + FILE_EXTRA.get((table, key), [])
            for category, value, shown in muts:
                kv = _merge(BASE, ctx if key != "source" else {}, {table: {key: value}})
                if table == "weighting" and key == "velocity":
                    kv["weighting"] = {"method": '"physical"', "velocity": value}
                out.append(Case("file", category, f"[{table}] {key} = {value:.30}",
                                f"{table} {key}", _toml(kv, {}), shown))
        out.append(Case("file", "unknown", f"[{table}] no_such_key", f"{table} no_such_key",
                        _toml(_merge(BASE, {table: {"no_such_key": "1"}}), {}), None))
    for path, cls in ROWS.items():
        ctx = FILE_CONTEXT.get(path[0], {})
        for f in fields(cls):
            types = row_schema[path][f.name]
            muts = toml_mutations(types, f, cls) + ROW_EXTRA.get(path, {}).get(f.name, [])
            for category, value, shown in muts:
                row = dict(ROW_BASE[path], **{f.name: value})
                name = f"{path[-1]} {f.name}"
                out.append(Case("file", category, f"[[{'.'.join(path)}]] {f.name} = "
                                f"{value:.30}", name, _toml(_merge(BASE, ctx), {path: [row]}),
                                shown))
        out.append(Case("file", "unknown", f"[[{'.'.join(path)}]] no_such_key",
                        f"{path[-1]} no_such_key",
                        _toml(_merge(BASE, ctx), {path: [dict(ROW_BASE[path],
                                                               no_such_key="1")]})))
    for title in ('5', "true", "[1]"):
        out.append(Case("file", "wrong type", f"title = {title}", "title",
                        f"title = {title}\n" + _toml(BASE, {}), None))
    for table in ("fit", "flight", "sensors"):
        out.append(Case("file", "wrong type", f"{table} = 5", table,
                        f"{table} = 5\n" + _toml(BASE, {}), None))
    out.append(Case("file", "missing", "no [data] source", "source", "[fit]\nlags = 2\n"))
    out.append(Case("file", "wrong type", "TOML syntax", "line", "[fit\nlags = 2\n"))
    out += extra_row_cases()
    return out


def extra_row_cases() -> list:
    """``[[fit.extra]]`` rows: their type and every key of each built-in type."""
    from msopt.fit.custom import ROW_TYPES

    out = [Case("file", "unknown", "[[fit.extra]] type = bogus", "type",
                _toml(BASE, {("fit", "extra"): [{"type": '"Bogus"'}]}), "Bogus")]
    good = {"MatchAt": {"k": "0.35"}, "SlopeAtZero": {}, "A2Bound": {"bound": "5.0"},
            "HighFrequencyDamping": {}, "FlutterPoint": {"speed": "170.0", "frequency": "20.0",
                                                         "mode_real": "[1.0, 0.0]"}}
    for name, cls in ROW_TYPES.items():
        for key, types in cls.ROW_KEYS.items():
            scalars = [("wrong type", '"abc"'), ("nan", "nan"), ("wrong type", "true")]
            lists = [("wrong type", '["a"]'), ("nan", "[nan]")]
            if types == (list,):
                muts = [("wrong type", "5")] + lists
            else:
                muts = scalars + (lists if list in types else [])
            for category, value in muts:
                if str in types and value == '"abc"':
                    value, category = '"bogus"', "unknown"
                row = dict(good[name], type=f'"{name}"', **{key: value})
                out.append(Case("file", category, f"[[fit.extra]] {name} {key} = {value}",
                                key, _toml(BASE, {("fit", "extra"): [row]})))
        missing = sorted(cls.ROW_REQUIRED)
        if missing:
            row = {k: v for k, v in good[name].items() if k != missing[0]}
            out.append(Case("file", "missing", f"[[fit.extra]] {name} without {missing[0]}",
                            missing[0], _toml(BASE, {("fit", "extra"): [dict(
                                row, type=f'"{name}"')]})))
    out.append(Case("file", "out of range", "[[fit.extra]] A2Bound columns out of range",
                    "columns", _toml(BASE, {("fit", "extra"): [{
                        "type": '"A2Bound"', "bound": "5.0", "columns": "[7]"}]}), "7"))
    return out


# --------------------------------------------------------------------------------------
# .npz tables: every key
# --------------------------------------------------------------------------------------
def npz_base() -> dict:
    """The arrays of a valid table with every optional key."""
    from msopt.io import aero_to_arrays

    p = problems.load("transport")
    a = aero_to_arrays(p.aero)
    s = p.structure
    a.update(M=s.M, K=s.K, B=s.B, rho=np.asarray(p.rho), velocities=p.velocities,
             name=np.asarray("t"), description=np.asarray("d"),
             load_labels=np.asarray([x.name for x in p.loads]),
             load_psi=np.array([x.psi for x in p.loads]),
             load_kinds=np.asarray([x.kind for x in p.loads]))
    if s.Msc is not None:
        a["Msc"] = s.Msc
    if s.Mcc is not None:
        a["Mcc"] = s.Mcc
    a["machs"] = np.array([p.aero.mach, p.aero.mach + 0.1])
    a["Q_machs"] = np.stack([p.aero.Q, p.aero.Q])
    return a


def _npz_mutations(key: str, a: np.ndarray) -> list:
    """(category, new value, value in the message) of one key (values of arrays are not
    printed in full: None)."""
    scalar = a.ndim == 0
    if a.dtype.kind == "U":
        out = [("wrong type", np.full(a.shape, 1.5), "1.5" if scalar else None)]
    else:
        out = [("wrong type", np.full(a.shape, "x"), "'x'" if scalar else None)]
    if a.dtype.kind in "fiu" and key != "rigid_modes":
        out += [("complex", a + 0.5j, "complex" if scalar else None),
                ("nan", np.full(a.shape, np.nan), "nan" if scalar else None),
                ("inf", np.full(a.shape, np.inf), "inf" if scalar else None)]
    if a.dtype.kind == "c":
        out += [("nan", np.full(a.shape, np.nan + 0j), None),
                ("inf", np.full(a.shape, np.inf + 0j), None),
                ("real", np.asarray(a.real > 0), "bool"),
                ("wrong shape", a[..., 0], str(a[..., 0].shape))]
    if scalar and a.dtype.kind in "fiu":
        out += [("wrong shape", np.array([a, a]), "(2,)"), ("negative", -1 - a, None)]
        if a.dtype.kind in "iu":
            out += [("fraction", a + 0.5, ".5"), ("wrong type", np.array(True), "True")]
        elif key != "mach":
            out += [("zero", np.zeros(()), "0")]
    if scalar and a.dtype.kind == "U":
        out += [("wrong type", np.array(5), "5")]
    if a.ndim >= 1 and key != "rigid_modes":
        out += [("empty", a[:0], None), ("wrong shape", a[..., None], None)]
    if a.ndim == 1 and key in ("k", "row_labels", "col_labels", "load_labels", "load_kinds",
                               "machs"):
        out += [("wrong shape", a[:-1], None)]
    if a.ndim == 2:
        out += [("wrong shape", a.ravel(), None), ("wrong shape", a[:-1], None)]
    return out


NPZ_EXTRA = {
    "k": [("out of range", lambda a: a[::-1], "sorted"), ("negative", lambda a: a - 1, None)],
    "velocities": [("out of range", lambda a: a[::-1], None),
                   ("negative", lambda a: -a, "-")],
    "K": [("conflict", lambda a: a + np.triu(np.ones_like(a), 1), "symmetric")],
    "M": [("out of range", lambda a: -a, "positive definite")],
    "rigid_modes": [("out of range", lambda a: np.array([99]), "99"),
                    ("fraction", lambda a: np.array([0.5]), "0.5"),
                    ("conflict", lambda a: np.array([0, 0]), "repeated")],
    "load_kinds": [("unknown", lambda a: np.array(["bogus"] * a.size), "bogus")],
    "machs": [("out of range", lambda a: a + 5, None)],
    "n_c": [("out of range", lambda a: a + 50, None)],
    "n_h": [("out of range", lambda a: a + 1, None)],
}


def npz_cases() -> list:
    base_arrays = npz_base()
    assert set(base_arrays) == set(NPZ_KEYS)
    out = []
    for key in NPZ_KEYS:
        a = base_arrays[key]
        muts = _npz_mutations(key, a) + [(c, fn(a), s) for c, fn, s in NPZ_EXTRA.get(key, [])]
        if key in ("k", "Q", "b"):
            muts.append(("missing", None, key))
        for category, val, shown in muts:
            arrays = dict(base_arrays)
            if val is None:
                del arrays[key]
            else:
                arrays[key] = val
            if key == "Q" and val is not None:  # the slice at the table's Mach
                arrays.pop("machs")
                arrays.pop("Q_machs")
            out.append(Case("npz", category, f"{key}: {category} ({len(out)})", key, arrays,
                            shown))
    for key in ("machs", "load_psi", "M"):  # one of a group alone
        arrays = dict(base_arrays)
        del arrays[{"machs": "Q_machs", "load_psi": "load_kinds", "M": "K"}[key]]
        out.append(Case("npz", "missing", f"{key} alone", key, arrays))
    arrays = dict(base_arrays, bogus=np.zeros(1))
    out.append(Case("npz", "unknown", "unknown key", "bogus", arrays))
    return out


# --------------------------------------------------------------------------------------
# running a case
# --------------------------------------------------------------------------------------
class LongWork(BaseException):
    """Raised where the long work of a command starts (not caught by the CLI)."""


def _long(name):
    def stop(*args, **kwargs):
        raise LongWork(name)
    return stop


LONG = ["msopt.fit.als._run_cycles", "msopt.fit.roger.build_term_system",
        "msopt.fit.nlp._Builder", "msopt.flutter._pk_branches", "msopt.flutter._ss_tracks",
        "msopt.compare.run_per_m", "msopt.roots.run_per_m", "msopt.gust.discrete_gust_loads",
        "msopt.build.pk_step", "msopt.build.fit_step"]


@pytest.fixture(scope="module")
def _guard(tmp_path_factory):
    """For the module: no long work, the loaded problems and the parser made once."""
    import importlib

    ts()  # the API cases' fit and model, made before the guard
    with pytest.MonkeyPatch.context() as mp:
        for target in LONG:
            mod, _, name = target.rpartition(".")
            mp.setattr(importlib.import_module(mod), name, _long(target))
        mp.setattr("msopt.registry.load", _cached_problem)
        mp.setattr(cli, "_parser", _cached_parser)
        yield tmp_path_factory.mktemp("cases")


_CASE = itertools.count()


@pytest.fixture
def guarded(_guard, monkeypatch):
    """The guard, and a fresh empty working directory ``CASE/work`` of the case."""
    work = _guard / str(next(_CASE)) / "work"
    work.mkdir(parents=True)
    monkeypatch.chdir(work)
    return work


_cached_problem = functools.lru_cache(maxsize=None)(registry.load)
_cached_parser = functools.lru_cache(maxsize=None)(cli._parser)


def run_cli(argv: list, capsys) -> tuple:
    """(exit status, stdout, stderr) of ``msopt ARGV`` in this process."""
    try:
        rc = cli.main(list(argv))
    except SystemExit as exc:
        rc = exc.code
    out = capsys.readouterr()
    return rc, out.out, out.err


def named(field: str, line: str) -> bool:
    """Whether ``line`` names the field: each of its space-separated words (any of the
    ``|``-separated alternatives of a word), not as part of a longer name."""
    return all(any(re.search(rf"(?<![\w-]){re.escape(alt)}(?![\w-])", line)
                   for alt in word.split("|")) for word in field.split())


def check_message(case: Case, msg: str) -> None:
    lines = [x for x in msg.splitlines() if x.strip()]
    assert "Traceback" not in msg, msg
    assert len(lines) == 1, f"{case.id}: not one line:\n{msg}"
    assert named(case.field, lines[0]), f"{case.id}: {case.field!r} not named in: {lines[0]}"
    if case.value is not None:
        assert case.value in lines[0], f"{case.id}: value {case.value!r} not in: {lines[0]}"


# --------------------------------------------------------------------------------------
TMP_INPUTS = Path("/nonexistent")  # replaced by the inputs fixture's directory


def _inputs(d: Path) -> Path:
    d.mkdir(parents=True, exist_ok=True)
    (d / "garbage.npz").write_bytes(b"not a zip file")
    (d / "garbage.toml").write_text("[[[ not toml")
    (d / "dir").mkdir(exist_ok=True)
    (d / "fast.toml").write_text('[data]\nsource = "typical_section"\n[output]\n'
                                 'figures = false\nreport = false\n')
    write_npz(d / "table.npz", problems.load("typical_section"))
    return d


CLI_CASES = cli_cases(Path("@IN@"))
FILE_CASES = file_cases()
NPZ_CASES = npz_cases()


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    return _inputs(tmp_path_factory.mktemp("inputs"))


@pytest.mark.parametrize("case", CLI_CASES, ids=[c.id for c in CLI_CASES])
def test_cli_flag(case, guarded, inputs, capsys):
    argv = [a.replace("@IN@", str(inputs)) for a in case.run]
    rc, out, err = run_cli(argv, capsys)
    assert rc == 2, f"{case.id}: exit status {rc}\n{err}"
    check_message(case, err)
    assert list(guarded.iterdir()) == []


@pytest.mark.parametrize("case", FILE_CASES, ids=[c.id for c in FILE_CASES])
def test_problem_file_key(case, guarded, capsys):
    path = guarded.parent / "p.toml"
    path.write_text(case.run)
    out_dir = guarded.parent / "out"
    rc, out, err = run_cli(["build", str(path), "--out", str(out_dir), "--quiet"], capsys)
    assert rc == 2, f"{case.id}: exit status {rc}\n{err}\n{case.run}"
    check_message(case, err)
    assert list(guarded.iterdir()) == [] and not out_dir.exists()
    assert sorted(p.name for p in guarded.parent.iterdir()) == ["p.toml", "work"]


@pytest.mark.parametrize("case", NPZ_CASES, ids=[c.id for c in NPZ_CASES])
def test_npz_key(case, guarded, capsys):
    path = guarded.parent / "t.npz"
    np.savez(path, **case.run)
    rc, out, err = run_cli(["fit", str(path), "--method", "als", "--lags", "2"], capsys)
    assert rc == 2, f"{case.id}: exit status {rc}\n{err}"
    check_message(case, err)
    assert list(guarded.iterdir()) == []


def test_every_flag_has_cases():
    covered = {c.covers for c in CLI_CASES}
    missing = [(cmd, a.option_strings or a.dest) for cmd, sp in subparsers().items()
               for a in sp._actions if not isinstance(a, argparse._HelpAction)
               and f"{cmd} {a.dest}" not in covered]
    assert missing == []


def test_the_harness_counts_its_cases():
    n = len(CLI_CASES) + len(FILE_CASES) + len(NPZ_CASES) + len(API_CASES)
    by = Counter(c.category for c in CLI_CASES + FILE_CASES + NPZ_CASES + API_CASES)
    print(f"{n} cases: {len(CLI_CASES)} flags, {len(FILE_CASES)} problem-file keys, "
          f"{len(NPZ_CASES)} .npz keys, {len(API_CASES)} API; by category {dict(by)}")
    assert n >= 300 and set(by) <= set(CATEGORIES)


# --------------------------------------------------------------------------------------
# the Python API: the parameters of the main public functions
# --------------------------------------------------------------------------------------
@functools.cache
def ts():
    """The typical section, an ALS fit of it and its model at 100 ft/s (made once)."""
    from msopt import FlightCondition, ase_model, fit_als

    p = problems.load("typical_section")
    fit = fit_als(p.aero, lags=2)
    return p, fit, ase_model(fit, p.structure, FlightCondition(p.rho, 100.0))


def _aero(**kw):
    return ts()[0].aero.replace(**kw)


def _api():
    """(category, id, field, call, value in the message) of the API."""
    from msopt import (
        Constraints,
        FitSpec,
        FlightCondition,
        Problem,
        SpeedSweep,
        Structure,
        TermSpec,
        ase_model,
        fit_als,
        fit_nlp,
        fit_roger,
        pk_flutter,
        statespace_flutter,
    )
    from msopt.compare import compare
    from msopt.devices import Actuator, Sensor
    from msopt.fit import NLPSettings
    from msopt.gust import (
        DiscreteGust,
        design_gusts,
        dryden_psd,
        gust_study,
        model_gust_response,
        reference_gust_velocity,
        von_karman_psd,
    )
    from msopt.roots import root_study
    from msopt.weights import PhysicalWeighting, normalized_weights

    def d():
        return ts()[0].aero

    def st():
        return ts()[0].structure

    def sweep():
        return ts()[0].sweep

    cases = []

    def add(category, field, call, value=None, name=None):
        cases.append((category, name or f"{field} {category} {len(cases)}", field, call,
                      value))

    # AeroData
    add("wrong type", "b", lambda: _aero(b="1"), "'1'")
    add("wrong type", "b", lambda: _aero(b=True), "True")
    add("complex", "b", lambda: _aero(b=1 + 1j), "complex")
    add("zero", "b", lambda: _aero(b=0.0), "0.0")
    add("negative", "b", lambda: _aero(b=-1.0), "-1.0")
    add("nan", "b", lambda: _aero(b=np.nan), "nan")
    add("nan", "mach", lambda: _aero(mach=np.nan), "nan")
    add("negative", "mach", lambda: _aero(mach=-0.1), "-0.1")
    add("wrong type", "mach", lambda: _aero(mach="0.5"), "'0.5'")
    add("wrong type", "mach", lambda: _aero(mach=True), "True")
    add("fraction", "n_s", lambda: _aero(n_s=1.5), "1.5")
    add("wrong type", "n_s", lambda: _aero(n_s="2"), "'2'")
    add("wrong type", "n_g", lambda: _aero(n_g=True), "True")
    add("negative", "n_c", lambda: _aero(n_c=-1), "-1")
    add("fraction", "n_c", lambda: _aero(n_c=1.5), "1.5")
    add("out of range", "n_h", lambda: _aero(n_h=1), "n_h = 1")
    add("wrong shape", "row_labels", lambda: _aero(row_labels=("a",)), "1 entries")
    add("wrong type", "col_labels", lambda: _aero(col_labels=(1, 2, 3)), "(1, 2, 3)")
    add("wrong type", "units", lambda: _aero(units=5), "5")
    add("out of range", "rigid_modes", lambda: _aero(rigid_modes=(5,)), "5")
    add("conflict", "rigid_modes", lambda: _aero(rigid_modes=(0, 0)), "repeated")
    add("fraction", "rigid_modes", lambda: _aero(rigid_modes=(0.5,)), "0.5")
    add("wrong type", "Q", lambda: _aero(Q=np.full(d().Q.shape, "x")), "dtype")
    add("wrong shape", "Q", lambda: _aero(Q=d().Q[:, 0]), "shape")
    add("nan", "Q", lambda: _aero(Q=np.full(d().Q.shape, np.nan)), "nan")
    add("wrong shape", "k", lambda: _aero(k=d().k[:-1]), "frequency slices")
    add("out of range", "k", lambda: _aero(k=d().k[::-1]), "sorted")
    add("wrong shape", "k", lambda: _aero(k=d().k[:, None]), "one-dimensional")
    add("complex", "k", lambda: _aero(k=d().k * (1 + 1j)), "complex")
    add("empty", "k", lambda: _aero(k=[], Q=d().Q[:0]), "at least 2")
    add("wrong type", "data", lambda: fit_als("typical_section", lags=2), "str")
    # Structure
    eye = np.eye(2)
    add("complex", "M", lambda: Structure(M=eye * 1j, K=eye), "complex")
    add("nan", "M", lambda: Structure(M=eye * np.nan, K=eye), "nan")
    add("out of range", "M", lambda: pk_flutter(d(), Structure(M=-eye, K=eye),
                                                 sweep=sweep()), "positive definite")
    add("wrong shape", "M", lambda: Structure(M=np.ones((2, 2, 2)), K=eye), "(2, 2, 2)")
    add("wrong type", "M", lambda: Structure(M=[["a", "b"], ["c", "d"]], K=eye), "'a'")
    add("conflict", "K", lambda: Structure(M=eye, K=[[1.0, 0.5], [0.0, 1.0]]), "symmetric")
    add("wrong shape", "K", lambda: Structure(M=eye, K=np.eye(3)), "(3, 3)")
    add("inf", "K", lambda: Structure(M=eye, K=np.full((2, 2), np.inf)), "inf")
    add("wrong shape", "B", lambda: Structure(M=eye, K=eye, B=np.eye(3)), "(3, 3)")
    add("wrong shape", "Msc", lambda: Structure(M=eye, K=eye, Msc=np.ones((3, 1))),
        "(3, 1)")
    add("wrong shape", "Mcc", lambda: Structure(M=eye, K=eye, Msc=np.ones((2, 1)),
                                                 Mcc=np.eye(2)), "(2, 2)")
    # Problem
    for v, cat in (("abc", "wrong type"), (True, "wrong type"), (-1.0, "negative"),
                   (0.0, "zero"), (np.nan, "nan"), (1 + 1j, "complex")):
        add(cat, "rho", lambda v=v: Problem(aero=d(), rho=v), repr(v) if cat != "complex"
            else None)
    add("negative", "velocities", lambda: Problem(aero=d(), velocities=[-1.0, 2.0]), "-1")
    add("out of range", "velocities", lambda: Problem(aero=d(), velocities=[2.0, 1.0]),
        "increasing")
    add("wrong shape", "velocities", lambda: Problem(aero=d(), velocities=[[1.0, 2.0]]),
        None)
    add("wrong type", "velocities", lambda: Problem(aero=d(), velocities=["fast"]),
        "fast")
    add("wrong type", "constraints", lambda: Problem(aero=d(), constraints="x"), "str")
    add("wrong type", "loads", lambda: Problem(aero=d(), loads=[1]), "int")
    add("conflict", "structure", lambda: Problem(aero=d(), structure=Structure(
        M=np.eye(3), K=np.eye(3))), "3 modes")
    add("wrong type", "name", lambda: Problem(aero=d(), name=5), "5")
    # Constraints and TermSpec
    for name in ("k0", "a2_zero", "gust_a2_zero", "rigid_body"):
        add("wrong type", name, lambda name=name: Constraints(**{name: "no"}), "'no'")
        add("wrong type", name, lambda name=name: Constraints(**{name: 1}), "1")
    for name in ("kf", "kg"):
        for v, cat in ((True, "wrong type"), ("1.0", "wrong type"), (np.nan, "nan"),
                       (-1.0, "negative"), (1j, "complex"), (0.0, "zero")):
            add(cat, name, lambda name=name, v=v: Constraints(**{name: v}),
                None if cat == "complex" else repr(v))
    for v, cat in ((-1.0, "negative"), (np.nan, "nan"), ("x", "wrong type"),
                   (True, "wrong type")):
        add(cat, "k0_tol", lambda v=v: Constraints(k0_tol=v), repr(v))
    add("wrong type", "columns", lambda: Constraints(columns={"a": TermSpec()}), "'a'")
    add("wrong type", "columns", lambda: Constraints(columns={0: "x"}), "str")
    add("wrong shape", "terms", lambda: Constraints(terms={(0,): TermSpec()}), "(0,)")
    add("fraction", "terms", lambda: Constraints(terms={(0, 0.5): TermSpec()}), "0.5")
    add("out of range", "columns", lambda: fit_als(d(), lags=2, constraints=Constraints(
        columns={7: TermSpec()})), "7")
    add("out of range", "kf", lambda: fit_als(d(), lags=2, constraints=Constraints(kf=0.33)),
        "0.33")
    for name, v in (("k0", "yes"), ("a2_zero", 1), ("kf", "x"), ("kf", -1.0), ("kg", True),
                    ("kg", np.nan)):
        add("wrong type" if isinstance(v, str | bool | int) and name != "kf" or v == "x"
            else "negative" if v == -1.0 else "nan", name,
            lambda name=name, v=v: TermSpec(**{name: v}), repr(v))
    # the fits
    for fit in (fit_als, fit_nlp, fit_roger):
        n = fit.__name__
        add("fraction", "lags", lambda fit=fit: fit(d(), lags=2.5), "2.5", f"{n} lags 2.5")
        add("wrong type", "lags", lambda fit=fit: fit(d(), lags="6"), "'6'", f"{n} lags '6'")
        add("zero", "lags", lambda fit=fit: fit(d(), lags=0), "0", f"{n} lags 0")
        add("out of range", "roots", lambda fit=fit: fit(d(), roots=[0.1]), "0.1",
            f"{n} roots > 0")
        add("conflict", "roots", lambda fit=fit: fit(d(), roots=[-0.1, -0.1]), "-0.1",
            f"{n} roots repeated")
        add("nan", "roots", lambda fit=fit: fit(d(), roots=[np.nan]), "nan", f"{n} roots nan")
        add("empty", "roots", lambda fit=fit: fit(d(), roots=[]), None, f"{n} roots []")
        add("complex", "roots", lambda fit=fit: fit(d(), roots=[-0.1 + 1j]), "complex",
            f"{n} roots complex")
        add("wrong type", "roots", lambda fit=fit: fit(d(), roots="x"), "'x'",
            f"{n} roots 'x'")
        add("conflict", "roots", lambda fit=fit: fit(d(), roots=[-0.1], lags=1), None,
            f"{n} roots and lags")
        add("unknown", "weighting", lambda fit=fit: fit(d(), lags=2, weighting="bogus"),
            "bogus", f"{n} weighting bogus")
        add("negative", "weights", lambda fit=fit: fit(d(), lags=2, weighting=-np.ones(
            d().Q.shape)), "-1.0", f"{n} weights < 0")
        add("wrong shape", "weights", lambda fit=fit: fit(d(), lags=2, weighting=np.ones(3)),
            "(3,)", f"{n} weights shape")
        add("complex", "weights", lambda fit=fit: fit(d(), lags=2, weighting=np.ones(
            d().Q.shape) * 1j), "complex", f"{n} weights complex")
        add("wrong type", "constraints", lambda fit=fit: fit(d(), lags=2, constraints="x"),
            "str", f"{n} constraints 'x'")
    for v, cat in ((0, "zero"), (2.5, "fraction"), (True, "wrong type"), ("9", "wrong type")):
        add(cat, "max_cycles", lambda v=v: fit_als(d(), lags=2, max_cycles=v), repr(v))
    for v, cat in ((-1.0, "negative"), (np.nan, "nan"), ("x", "wrong type")):
        add(cat, "rtol", lambda v=v: fit_als(d(), lags=2, rtol=v), repr(v))
    add("wrong shape", "D0", lambda: fit_als(d(), lags=2, D0=np.ones((5, 2))), "(5, 2)")
    add("nan", "D0", lambda: fit_als(d(), lags=2, D0=np.full((2, 2), np.nan)), None)
    for v, cat in ((2.5, "fraction"), (0, "zero"), (True, "wrong type")):
        add(cat, "starts", lambda v=v: fit_nlp(d(), lags=2, free_roots=True, starts=v),
            repr(v))
    for v, cat in ((-1, "negative"), (2.5, "fraction"), ("0", "wrong type")):
        add(cat, "seed", lambda v=v: fit_nlp(d(), lags=2, free_roots=True, starts=2, seed=v),
            repr(v))
    add("wrong type", "free_roots", lambda: fit_nlp(d(), lags=2, free_roots="yes"), "'yes'")
    add("wrong shape", "root_bounds", lambda: fit_nlp(d(), lags=2, free_roots=True,
                                                      root_bounds=(-1.0,)), "(-1.0,)")
    add("conflict", "root_bounds", lambda: fit_nlp(d(), lags=2, free_roots=True,
                                                   root_bounds=(-0.1, -1.0)), "-0.1")
    add("nan", "root_bounds", lambda: fit_nlp(d(), lags=2, free_roots=True,
                                              root_bounds=(np.nan, -1.0)), "nan")
    add("wrong type", "settings", lambda: fit_nlp(d(), lags=2, settings="x"), "str")
    add("wrong type", "extra", lambda: fit_nlp(d(), lags=2, extra=[1]), "int")
    add("wrong type", "warm_start", lambda: fit_nlp(d(), lags=2, warm_start="x"), "str")
    add("wrong type", "callback", lambda: fit_nlp(d(), lags=2, callback=5), "5")
    add("unknown", "realization", lambda: fit_roger(d(), lags=2, realization="bogus"),
        "bogus")
    for kw, cat, shown in ((dict(max_iter=2.5), "fraction", "2.5"),
                           (dict(tol=0.0), "zero", "0.0"),
                           (dict(tol=np.nan), "nan", "nan"),
                           (dict(hessian="bogus"), "unknown", "bogus"),
                           (dict(ipopt_options={"linear_solver": "ma97"}), "unknown", "ma97"),
                           (dict(print_level=-1), "negative", "-1"),
                           (dict(expand="no"), "wrong type", "'no'"),
                           (dict(feasibility_tol=-1.0), "negative", "-1.0"),
                           (dict(min_gap=-0.1), "negative", "-0.1"),
                           (dict(ipopt_options="x"), "wrong type", "'x'")):
        add(cat, next(iter(kw)), lambda kw=kw: NLPSettings(**kw), shown)
    for kw, cat, shown in ((dict(method="bogus"), "unknown", "bogus"),
                           (dict(n_roots=2.5), "fraction", "2.5"),
                           (dict(n_roots=0), "zero", "0"),
                           (dict(n_roots=2, roots=(-0.1, -0.5)), "conflict", None),
                           (dict(roots=(0.1,)), "out of range", "0.1"),
                           (dict(rtol=-1.0, method="als"), "negative", "-1.0"),
                           (dict(seed=-1), "negative", "-1"),
                           (dict(starts=True), "wrong type", "True")):
        add(cat, [k for k in kw if k != "method"][0] if len(kw) > 1 and "method" in kw
            else "roots" if "roots" in kw else next(iter(kw)),
            lambda kw=kw: FitSpec(**kw), shown)
    # flight conditions
    for name in ("rho", "V"):
        for v, cat in ((0.0, "zero"), (-1.0, "negative"), (np.nan, "nan"), (np.inf, "inf"),
                       ("1", "wrong type"), (True, "wrong type"), (1j, "complex")):
            add(cat, name, lambda name=name, v=v: FlightCondition(**dict(
                {"rho": 1.0, "V": 1.0}, **{name: v})), None if cat == "complex" else repr(v))
    for v, cat in (([2.0, 1.0], "out of range"), ([1.0], "wrong shape"),
                   ([[1.0, 2.0], [3.0, 4.0]], "wrong shape"), ([1j, 2j], "complex"),
                   (["a", "b"], "wrong type"), ([], "empty"), ([1.0, np.nan], "nan")):
        add(cat, "velocities", lambda v=v: SpeedSweep(1.0, v), None)
    add("zero", "rho", lambda: SpeedSweep(0.0, [1.0, 2.0]), "0.0")
    add("wrong type", "rho", lambda: SpeedSweep("1", [1.0, 2.0]), "'1'")
    add("wrong type", "q", lambda: FlightCondition.from_q("1", 1.0), "'1'")
    # flutter
    add("missing", "structure", lambda: pk_flutter(d(), None, sweep=sweep()), None)
    add("missing", "rho", lambda: pk_flutter(d(), st(), velocities=[1.0, 2.0]), None)
    add("wrong type", "sweep", lambda: pk_flutter(d(), st(), sweep="x"), "str")
    add("conflict", "sweep", lambda: pk_flutter(d(), st(), rho=1.0, sweep=sweep()), None)
    add("unknown", "interpolation", lambda: pk_flutter(d(), st(), sweep=sweep(),
                                                       interpolation="bogus"), "bogus")
    for v, cat in ((0.0, "zero"), (1.0, "out of range"), (np.nan, "nan"), ("x", "wrong type")):
        add(cat, "max_step", lambda v=v: pk_flutter(d(), st(), sweep=sweep(), max_step=v),
            repr(v))
        add(cat, "max_step", lambda v=v: statespace_flutter(ts()[1], st(), sweep=sweep(),
                                                            max_step=v), repr(v))
    for v, cat in ((-1.0, "negative"), (np.nan, "nan"), ("x", "wrong type")):
        add(cat, "neutral_tol", lambda v=v: pk_flutter(d(), st(), sweep=sweep(),
                                                       neutral_tol=v), repr(v))
        add(cat, "neutral_tol", lambda v=v: statespace_flutter(
            ts()[1], st(), sweep=sweep(), neutral_tol=v), repr(v))
    add("conflict", "structure", lambda: pk_flutter(d(), problems.load("ha145b").structure,
                                                    sweep=sweep()), "10 modes")
    add("wrong type", "data", lambda: pk_flutter("x", st(), sweep=sweep()), "str")
    add("wrong type", "fit", lambda: statespace_flutter("x", st(), sweep=sweep()), "str")
    add("conflict", "V", lambda: statespace_flutter(ts()[1], st(), rho=1.0,
                                                    velocities=[1.0, 2.0], V=1.0), None)
    add("out of range", "dynamic_pressures", lambda: statespace_flutter(
        ts()[1], st(), V=100.0, dynamic_pressures=[2.0, 1.0]), None)
    add("negative", "V", lambda: statespace_flutter(ts()[1], st(), V=-1.0,
                                                    dynamic_pressures=[1.0, 2.0]), "-1.0")
    add("wrong type", "callback", lambda: statespace_flutter(ts()[1], st(), sweep=sweep(),
                                                             callback=5), "5")
    add("wrong type", "callback", lambda: pk_flutter(d(), st(), sweep=sweep(), callback=5),
        "5")
    # the model
    fc = FlightCondition(1.0, 100.0)
    add("wrong type", "fit", lambda: ase_model("x", st(), fc), "str")
    add("wrong type", "flight", lambda: ase_model(ts()[1], st(), "x"), "str")
    add("conflict", "structure", lambda: ase_model(ts()[1], problems.load(
        "ha145b").structure, fc), "10")
    add("wrong type", "sensors", lambda: ase_model(ts()[1], st(), fc, sensors=[1]), "int")
    for name in ("hinge_outputs", "modal_outputs", "force_inputs"):
        add("wrong type", name, lambda name=name: ase_model(ts()[1], st(), fc,
                                                            **{name: "yes"}), "'yes'")
    add("nan", "psi", lambda: Sensor("s", [np.nan, 1.0]), "nan")
    add("unknown", "kind", lambda: Sensor("s", [1.0, 0.0], "bogus"), "bogus")
    add("wrong type", "name", lambda: Sensor(5, [1.0, 0.0]), "5")
    add("complex", "psi", lambda: Sensor("s", [1j, 0.0]), "complex")
    for name in ("real_pole", "omega", "zeta"):
        add("negative", name, lambda name=name: Actuator.from_poles(**dict(
            {"real_pole": 100.0, "omega": 100.0, "zeta": 0.7}, **{name: -1.0})), "-1.0")
    # the sweeps
    for kw, field, cat, shown in (
            (dict(lags=[2.5]), "lags", "fraction", "2.5"), (dict(lags=[]), "lags", "empty", None),
            (dict(lags=[0]), "lags", "zero", "0"), (dict(lags="x"), "lags", "wrong type", "'x'"),
            (dict(lags=[2, 2]), "lags", "conflict", None),
            (dict(methods=["bogus"]), "methods", "unknown", "bogus"),
            (dict(methods=[]), "methods", "empty", None),
            (dict(target=-1.0), "target", "negative", "-1.0"),
            (dict(target=np.nan), "target", "nan", "nan"),
            (dict(target="x"), "target", "wrong type", "'x'"),
            (dict(jobs=0), "jobs", "zero", "0"), (dict(jobs=2.5), "jobs", "fraction", "2.5"),
            (dict(fit={"bogus": 1}), "bogus", "unknown", None),
            (dict(fit={"max_iter": 2.5}), "max_iter", "fraction", "2.5"),
            (dict(flutter_target=1.0), "flutter_target", "conflict", None),
            (dict(flutter="x"), "flutter", "wrong type", "str"),
            (dict(callback=5), "callback", "wrong type", "5")):
        add(cat, field, lambda kw=kw: compare(d(), **kw), shown, f"compare {field} {cat}")
    for kw, field, cat, shown in (
            (dict(lags=[2.5]), "lags", "fraction", "2.5"), (dict(lags=[]), "lags", "empty", None),
            (dict(rules=["bogus"]), "rule", "unknown", "bogus"),
            (dict(rules=[]), "rules", "empty", None),
            (dict(starts=2.5), "starts", "fraction", "2.5"),
            (dict(seed=-1), "seed", "negative", "-1"), (dict(seed=2.5), "seed", "fraction", "2.5"),
            (dict(jobs=0), "jobs", "zero", "0"),
            (dict(fit={"tol": -1.0}), "tol", "negative", "-1.0")):
        add(cat, field, lambda kw=kw: root_study(d(), **kw), shown, f"root_study {field} {cat}")
    # gusts
    for v, cat in ((-1.0, "negative"), (np.nan, "nan"), ("x", "wrong type"),
                   (1e6, "out of range")):
        add(cat, "altitude_m", lambda v=v: reference_gust_velocity(v), repr(v))
    for kw, field, cat, shown in (
            (dict(gradients=[5.0]), "gradients", "out of range", "5.0"),
            (dict(gradients=[]), "gradients", "empty", None),
            (dict(gradients=[np.nan]), "gradients", "nan", "nan"),
            (dict(gradients=["a"]), "gradients", "wrong type", "'a'"),
            (dict(altitude_m=-1.0), "altitude_m", "negative", "-1.0"),
            (dict(density_ratio=0.0), "density_ratio", "zero", "0.0"),
            (dict(density_ratio="1"), "density_ratio", "wrong type", "'1'"),
            (dict(Fg=0.0), "Fg", "zero", "0.0"), (dict(Fg=2.0), "Fg", "out of range", "2.0"),
            (dict(Fg=True), "Fg", "wrong type", "True"), (dict(metre=0.0), "metre", "zero", "0.0"),
            (dict(metre=-1.0), "metre", "negative", "-1.0")):
        args = dict({"gradients": [30.0], "altitude_m": 0.0, "density_ratio": 1.0}, **kw)
        add(cat, field, lambda args=args: design_gusts(args.pop("gradients"), **args)
            if False else design_gusts(**args), shown, f"design_gusts {field} {cat}")
    for kw, field, cat, shown in ((dict(gradient=-1.0), "gradient", "negative", "-1.0"),
                                  (dict(amplitude=0.0), "amplitude", "zero", "0.0"),
                                  (dict(gradient=True), "gradient", "wrong type", "True"),
                                  (dict(gradient="1"), "gradient", "wrong type", "'1'"),
                                  (dict(amplitude=np.nan), "amplitude", "nan", "nan")):
        add(cat, field, lambda kw=kw: DiscreteGust(**dict({"gradient": 10.0,
                                                           "amplitude": 1.0}, **kw)), shown)
    om = np.linspace(0.0, 10.0, 5)
    for psd in (von_karman_psd, dryden_psd):
        for kw, field, cat, shown in ((dict(V=-1.0), "V", "negative", "-1.0"),
                                      (dict(L=0.0), "L", "zero", "0.0"),
                                      (dict(sigma=-1.0), "sigma", "negative", "-1.0"),
                                      (dict(V="x"), "V", "wrong type", "'x'"),
                                      (dict(omega=-om), "omega", "negative", None)):
            args = dict({"omega": om, "V": 100.0, "L": 762.0}, **kw)
            add(cat, field, lambda psd=psd, args=args: psd(**args), shown,
                f"{psd.__name__} {field} {cat}")
    g = DiscreteGust(10.0, 1.0)
    for kw, field, cat, shown in ((dict(settle=-1.0), "settle", "negative", "-1.0"),
                                  (dict(dt=0.0), "dt", "zero", "0.0"),
                                  (dict(dt=np.nan), "dt", "nan", "nan"),
                                  (dict(dt="x"), "dt", "wrong type", "'x'")):
        args = dict({"settle": 1.0, "dt": 0.01}, **kw)
        add(cat, field, lambda args=args: model_gust_response(ts()[2], g, **args), shown,
            f"model_gust_response {field} {cat}")
        add(cat, field, lambda args=args: gust_study(ts()[2], d(), st(), [g], [], **args),
            shown, f"gust_study {field} {cat}")
    # FitResult.evaluate
    for k, cat, shown in (([0.1, np.nan], "nan", "nan"), ([0.1j], "complex", "j"),
                          (["a"], "wrong type", "'a'"), ([[0.1]], "wrong shape", None),
                          ([np.inf], "inf", "inf"), (True, "wrong type", "True")):
        add(cat, "k", lambda k=k: ts()[1].evaluate(k), shown, f"evaluate k {cat}")
    # physical weights
    for kw, field, cat, shown in ((dict(rho=-1.0, V=100.0), "rho", "negative", "-1.0"),
                                  (dict(rho=1.0, V="x"), "V", "wrong type", "'x'"),
                                  (dict(rho=1.0, V=100.0, floor=1.5), "floor", "out of range",
                                   "1.5"),
                                  (dict(rho=1.0, V=100.0, floor=-0.1), "floor", "negative",
                                   "-0.1"),
                                  (dict(rho=1.0, V=100.0, flight=fc), "flight", "conflict",
                                   None),
                                  (dict(rho=1.0, V=100.0, scale_length=-1.0), "scale_length",
                                   "negative", "-1.0"),
                                  (dict(rho=1.0, V=100.0, intensity=0.0), "intensity", "zero",
                                   "0.0"),
                                  (dict(rho=1.0), "V", "missing", None)):
        add(cat, field, lambda kw=kw: PhysicalWeighting(st(), **kw), shown,
            f"PhysicalWeighting {field} {cat}")
    add("wrong type", "data", lambda: normalized_weights("x"), "str")
    return cases


API_CASES = [Case("api", c, i, f, run, v) for c, i, f, run, v in _api()]


@pytest.mark.parametrize("case", API_CASES, ids=[c.id for c in API_CASES])
def test_api_parameter(case, guarded):
    with pytest.raises(case.exc) as info:
        case.run()
    check_message(case, str(info.value))
