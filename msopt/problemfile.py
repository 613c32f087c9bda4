"""The TOML problem file of ``msopt build``: parsing and validation.

Every table and key is checked: an unknown key or a value of the wrong type is an
error that names the key and its line. See README ("Problem file") for the reference.
"""

from __future__ import annotations

import os
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .spec import FitSpec

__all__ = ["BuildSpec", "load_spec", "parse_spec", "ProblemFileError"]


class ProblemFileError(ValueError):
    """A problem file that cannot be used (the message names the key and line)."""


# key -> (types, description); nested tables are dicts of this form
NUM = (int, float)
SCHEMA = {
    "title": (str,),
    "data": {
        "source": (str,), "k": (list,), "b": NUM, "mach": NUM, "n_c": (int,), "n_g": (int,),
        "rho": NUM, "units": (str,),
    },
    "flight": {"rho": NUM, "velocities": (list, dict), "reference_velocity": NUM},
    "constraints": {
        "k0": (bool,), "kf": NUM, "kg": NUM, "a2_zero": (bool,), "gust_a2_zero": (bool,),
        "k0_tol": NUM, "rigid_body": (bool,), "columns": (list,), "terms": (list,),
    },
    "weighting": {"method": (str,), "velocity": NUM, "gust_points": (list,),
                  "min_gain": NUM, "scale_length": NUM, "floor": NUM},
    # the [fit] keys and their types come from the FitSpec dataclass
    "fit": {**FitSpec.toml_schema(), "extra": (list,)},
    "sensors": (list,),
    "actuators": (list,),
    "control": {"gains": (list,)},
    "flutter": {"methods": (list,)},
    "model": {"modal_outputs": (bool,), "force_inputs": (bool,)},
    "compare": {"lags": (list,), "target": NUM, "methods": (list,), "flutter": (bool,),
                "flutter_target": NUM},
    "output": {"dir": (str,), "figures": (bool,), "report": (bool,)},
}
ROW_SCHEMAS = {
    ("constraints", "columns"): {"column": (int,), "k0": (bool,), "kf": NUM + (bool,),
                                 "kg": NUM + (bool,), "a2_zero": (bool,)},
    ("constraints", "terms"): {"row": (int,), "column": (int,), "k0": (bool,),
                               "kf": NUM + (bool,), "kg": NUM + (bool,), "a2_zero": (bool,)},
    ("fit", "extra"): {"type": (str,), "k": NUM, "terms": (list,), "columns": (list,),
                       "rows": (list,), "part": (str,), "value_real": NUM + (list,),
                       "value_imag": NUM + (list,), "bound": NUM, "speed": NUM,
                       "frequency": NUM, "mode_real": (list,), "mode_imag": (list,),
                       "rho": NUM},
    ("sensors",): {"name": (str,), "psi": (list,), "kind": (str,)},
    ("actuators",): {"surface": (str,), "real_pole": NUM, "omega": NUM, "zeta": NUM},
}


def _line_of(text: str, path: tuple) -> int | None:
    """Line (1-based) where the last key of ``path`` is written, searched below its table."""
    key = path[-1]
    table = ".".join(str(p) for p in path[:-1] if not isinstance(p, int))
    current = ""
    pat = re.compile(rf"^\s*{re.escape(str(key))}\s*=")
    for n, line in enumerate(text.splitlines(), 1):
        s = line.strip()
        m = re.match(r"^\[\[?\s*([^\]]+?)\s*\]\]?", s)
        if m:
            current = m.group(1)
            if current == ".".join(str(p) for p in path if not isinstance(p, int)):
                return n
            continue
        if pat.match(line) and current == table:
            return n
    return None


def _where(text, path):
    line = _line_of(text, path)
    name = ".".join(str(p) if not isinstance(p, int) else f"[{p}]" for p in path)
    name = name.replace(".[", "[")
    return f"{name!r}" + (f" (line {line})" if line else "")


def _check(text, obj, schema, path=()):
    for key, val in obj.items():
        p = path + (key,)
        if key not in schema:
            allowed = ", ".join(sorted(schema))
            raise ProblemFileError(f"unknown key {_where(text, p)}; allowed here: {allowed}")
        sub = schema[key]
        if isinstance(sub, dict):
            if not isinstance(val, dict):
                raise ProblemFileError(f"{_where(text, p)} must be a table, got "
                                       f"{type(val).__name__}")
            _check(text, val, sub, p)
            continue
        if isinstance(val, bool) and bool not in sub:
            raise ProblemFileError(f"{_where(text, p)} must be {_types(sub)}, got a boolean")
        if not isinstance(val, sub):
            raise ProblemFileError(f"{_where(text, p)} must be {_types(sub)}, got "
                                   f"{type(val).__name__} {val!r}")
        rows = ROW_SCHEMAS.get(p) or ROW_SCHEMAS.get(tuple(x for x in p if isinstance(x, str)))
        if rows is not None and isinstance(val, list):
            for i, item in enumerate(val):
                if not isinstance(item, dict):
                    raise ProblemFileError(f"{_where(text, p)}[{i}] must be a table")
                _check(text, item, rows, p + (i,))


def _types(t):
    names = {int: "an integer", float: "a number", str: "a string", bool: "true/false",
             list: "an array", dict: "a table"}
    return " or ".join(dict.fromkeys(names[x] for x in t))


@dataclass
class BuildSpec:
    """A validated problem file (plain Python values; see README for each field)."""

    title: str = ""
    data: dict = field(default_factory=dict)
    flight: dict = field(default_factory=dict)
    constraints: dict = field(default_factory=dict)
    weighting: dict = field(default_factory=dict)
    fit: FitSpec = field(default_factory=FitSpec)
    sensors: list = field(default_factory=list)
    actuators: list = field(default_factory=list)
    control: dict = field(default_factory=dict)
    flutter: dict = field(default_factory=dict)
    model: dict = field(default_factory=dict)
    compare: dict = field(default_factory=dict)
    output: dict = field(default_factory=dict)
    base_dir: Path = field(default_factory=Path.cwd)
    text: str = ""


def parse_spec(text: str, *, base_dir: str | os.PathLike = ".", name: str = "<string>"
               ) -> BuildSpec:
    """Parse and validate problem-file text.

    Parameters
    ----------
    text : str
        The TOML text of a problem file.
    base_dir : str or path-like
        Directory in which a relative ``[data] source`` path is looked up by
        :func:`msopt.build.build`; stored as ``BuildSpec.base_dir``.
    name : str
        Name of the text (e.g. its file path), put in front of error messages.

    Returns
    -------
    BuildSpec
        The file's tables as plain Python values, with ``base_dir`` and ``text``.

    Raises
    ------
    ProblemFileError
        TOML syntax errors (with line and column), unknown keys, wrong types,
        missing ``[data] source``, bad values.
    """
    try:
        obj = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ProblemFileError(f"{name}: TOML syntax error: {exc}") from None
    try:
        _check(text, obj, SCHEMA)
    except ProblemFileError as exc:
        raise ProblemFileError(f"{name}: {exc}") from None
    fit_table = obj.pop("fit", {})
    spec = BuildSpec(base_dir=Path(base_dir), text=text,
                     **{k: obj[k] for k in obj if k != "title"}, title=obj.get("title", ""))
    if "source" not in spec.data:
        raise ProblemFileError(f"{name}: [data] needs 'source' (a bundled problem name or a "
                               f".npz / .op4 path)")
    extra = _extras(text, name, fit_table.get("extra", []))
    try:
        spec.fit = FitSpec.from_table(fit_table, extra=extra)
    except ValueError as exc:
        key = next((k for k in fit_table if f"fit {k}" in str(exc)), None)
        where = _where(text, ("fit", key)) if key else "[fit]"
        raise ProblemFileError(f"{name}: {where}: {exc}") from None
    wm = spec.weighting.get("method", "normalized")
    if wm not in ("none", "normalized", "physical"):
        raise ProblemFileError(f"{name}: {_where(text, ('weighting', 'method'))} must be "
                               f"'none', 'normalized' or 'physical', got {wm!r}")
    if wm == "physical" and "velocity" not in spec.weighting:
        raise ProblemFileError(f"{name}: [weighting] method = 'physical' needs velocity (the "
                               f"nominal stable speed of the weights)")
    for m in spec.flutter.get("methods", ["pk", "statespace"]):
        if m not in ("pk", "statespace"):
            raise ProblemFileError(f"{name}: {_where(text, ('flutter', 'methods'))}: unknown "
                                   f"method {m!r} (pk, statespace)")
    v = spec.flight.get("velocities")
    if isinstance(v, dict):
        extra = set(v) - {"start", "stop", "num"}
        if extra or set(v) != {"start", "stop", "num"}:
            raise ProblemFileError(f"{name}: {_where(text, ('flight', 'velocities'))} must be "
                                   f"an array or {{start, stop, num}}")
    return spec


_SEL = {"terms", "columns", "rows"}
_EXTRA_KEYS = {"MatchAt": {"k", "part", "value_real", "value_imag"} | _SEL,
               "SlopeAtZero": _SEL, "A2Bound": {"bound"} | _SEL,
               "FlutterPoint": {"speed", "frequency", "mode_real", "mode_imag", "rho"}}
_EXTRA_REQUIRED = {"MatchAt": {"k"}, "A2Bound": {"bound"},
                   "FlutterPoint": {"speed", "frequency", "mode_real"}}


def _extras(text: str, name: str, rows: list) -> tuple:
    """The constraint objects of the ``[[fit.extra]]`` rows (built, so checked, here)."""
    from .fit import A2Bound, FlutterPoint, MatchAt, SlopeAtZero

    out = []
    for i, e in enumerate(rows):
        t = e.get("type")
        where = _where(text, ("fit", "extra", i, "type"))
        if t not in _EXTRA_KEYS:
            raise ProblemFileError(f"{name}: [[fit.extra]] {where}: type {t!r} is not a "
                                   f"built-in ({', '.join(_EXTRA_KEYS)})")
        bad = sorted(set(e) - _EXTRA_KEYS[t] - {"type"})
        if bad:
            raise ProblemFileError(f"{name}: [[fit.extra]] {where}: key(s) {bad} do not apply "
                                   f"to {t}; allowed: {sorted(_EXTRA_KEYS[t])}")
        missing = sorted(_EXTRA_REQUIRED.get(t, set()) - set(e))
        if missing:
            raise ProblemFileError(f"{name}: [[fit.extra]] {where}: {t} needs {missing}")
        sel = {k: e[k] for k in _SEL if k in e}
        if "terms" in sel:
            sel["terms"] = [tuple(x) for x in sel["terms"]]
        try:
            if t == "MatchAt":
                val = None
                if "value_real" in e or "value_imag" in e:
                    val = (np.asarray(e.get("value_real", 0.0))
                           + 1j * np.asarray(e.get("value_imag", 0.0)))
                out.append(MatchAt(k=e["k"], part=e.get("part", "both"), value=val, **sel))
            elif t == "SlopeAtZero":
                out.append(SlopeAtZero(**sel))
            elif t == "A2Bound":
                out.append(A2Bound(bound=e["bound"], **sel))
            else:
                mode = np.asarray(e["mode_real"], dtype=float) + 1j * np.asarray(
                    e.get("mode_imag", np.zeros(len(e["mode_real"]))), dtype=float)
                out.append(FlutterPoint(speed=e["speed"], frequency=e["frequency"], mode=mode,
                                        rho=e.get("rho")))
        except (ValueError, TypeError) as exc:
            raise ProblemFileError(f"{name}: [[fit.extra]] {where}: {exc}") from None
    return tuple(out)


def load_spec(path: str | os.PathLike) -> BuildSpec:
    """Read a problem file.

    Parameters
    ----------
    path : str or path-like
        The TOML problem file (UTF-8); its directory becomes ``BuildSpec.base_dir``.

    Returns
    -------
    BuildSpec
        The validated file (:func:`parse_spec`).

    Raises
    ------
    ProblemFileError
        Missing or unreadable file, or any error of :func:`parse_spec`.
    """
    path = Path(path)
    if not path.is_file():
        raise ProblemFileError(f"{path}: no such problem file")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ProblemFileError(f"{path}: cannot read ({exc})") from None
    return parse_spec(text, base_dir=path.parent, name=str(path))


def velocities_of(spec: BuildSpec, default) -> np.ndarray | None:
    """The flutter sweep of a spec (array or {start, stop, num}), else ``default``."""
    v = spec.flight.get("velocities")
    if v is None:
        return None if default is None else np.asarray(default, dtype=float)
    if isinstance(v, dict):
        return np.linspace(float(v["start"]), float(v["stop"]), int(v["num"]))
    return np.asarray(v, dtype=float)
