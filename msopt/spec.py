"""One typed specification of a fit, shared by the Python API, the problem file and the
command line, and the one function that runs it.

:class:`FitSpec` is a frozen dataclass: its fields are the fit options, each with its
default, type, help text and the methods it applies to (field metadata). From it come

* the ``[fit]`` table of the problem file (:meth:`FitSpec.from_table`, the key names
  are the field names and the accepted TOML types follow the annotations),
* the command-line flags of ``msopt fit`` and ``msopt compare``
  (:func:`add_fit_arguments`, :meth:`FitSpec.from_args`),
* the settings of the solvers (:meth:`FitSpec.nlp_settings`),

and :func:`run_fit` runs it for ``msopt fit``, ``msopt build``, ``msopt flutter``
and :func:`msopt.compare.compare`. An option is added by adding a field here and
using it in :func:`run_fit` (or :meth:`FitSpec.nlp_settings`).
"""

from __future__ import annotations

import argparse
import types
import typing
import warnings
from dataclasses import MISSING, dataclass, field, fields, replace
from typing import Literal

import numpy as np

__all__ = ["FitSpec", "run_fit", "spec_for", "add_fit_arguments", "FIT_METHODS", "SWEPT"]

FIT_METHODS = ("als", "nlp", "roger")
# the fields a sweep over methods and root counts sets itself (msopt.compare); the
# others are solver settings it passes on to every fit
SWEPT = ("method", "n_roots", "roots", "free_roots", "preserve_flutter", "extra")


def _opt(default, help: str, *, methods=None, aliases=(), cli=True, metavar=None):
    """A FitSpec field: ``methods`` the fit methods it applies to (None: all);
    ``aliases`` further names accepted in the problem file and on the command line."""
    return field(default=default, metadata={"help": help, "methods": methods,
                                            "aliases": tuple(aliases), "cli": cli,
                                            "metavar": metavar})


@dataclass(frozen=True)
class FitSpec:
    """The options of one fit (every default of the CLI, the problem file and
    :func:`run_fit` is the default of a field here).

    Parameters
    ----------
    method : {"nlp", "als", "roger"}
        ``"nlp"``: the joint CasADi/Ipopt fit over D, E (and R) warm-started by
        alternating least squares (design section 7); ``"als"``: the paper's
        alternating least squares (Eq. 24-29); ``"roger"``: Roger's form (Eq. 4).
    n_roots : int, optional
        Number of roots m (the minimum-state lag states); default 6 when ``roots`` is
        not given. Problem file and CLI also accept the name ``lags``.
    roots : tuple of float, optional
        The roots themselves (negative); with free roots the first start.
    free_roots : bool, optional
        NLP: optimize the roots too (default True for ``method = "nlp"``).
    starts : int
        NLP with free roots: number of starts (the first from the roots, the others
        seeded random roots inside the tabulated k range).
    seed : int
        Seed of the random starts.
    root_bounds : (float, float), optional
        NLP with free roots: ``(lo, hi)``, ``lo < hi < 0``; default
        ``[-2 k_max, -0.01 k_min]``.
    min_gap : float, optional
        NLP with free roots: minimum relative separation ``r_{p+1} <= (1 + min_gap) r_p``
        (default: 0.35 with the variable projection, else 0.5; ``NLPSettings.min_gap``).
    max_cycles : int
        ALS: cap on D -> E -> D cycles (also the ALS fit an NLP reports and, with fixed
        roots, starts from).
    rtol : float
        ALS: relative-improvement tolerance of the cycles.
    warm_start_cycles : int
        NLP with free roots: ALS cycles of the warm start of each start.
    max_iter : int
        NLP: Ipopt iteration cap per start.
    tol : float
        NLP: Ipopt's convergence tolerance (on the objective scaled to 1 at the warm
        start).
    varpro_max_iter : int
        NLP: Levenberg-Marquardt steps of variable projection (over E and, with free
        roots, the roots) after each ALS warm start (default 1000; 0: none, Ipopt from
        the ALS warm start; :mod:`msopt.fit.varpro`).
    blas_threads : int
        NLP: threads of the BLAS inside Ipopt's MUMPS during the fit (default 1: the
        numbers do not depend on the number of cores; 0: one per core, faster on large
        tables on an idle machine; ``NLPSettings.blas_threads``).
    preserve_flutter : {"none", "all", "first"}
        NLP: constrain the fit to reproduce the p-k flutter points of the speed sweep
        (all crossings or the first); the problem file also takes true / false.
    extra : tuple
        NLP: further constraints (:mod:`msopt.fit.custom`; ``[[fit.extra]]`` rows of
        the problem file).
    """

    method: Literal["nlp", "als", "roger"] = _opt("nlp", "fit method: nlp (joint Ipopt "
                                                  "fit), als or roger")
    n_roots: int | None = _opt(None, "number of roots m (default 6)", aliases=("lags",),
                               metavar="M")
    roots: tuple[float, ...] | None = _opt(
        None, "comma-separated negative roots (write --roots=-0.1,-0.5, with =)",
        metavar="R1,R2,...")
    free_roots: bool | None = _opt(None, "optimize the roots (default: yes)",
                                   methods=("nlp",))
    starts: int = _opt(1, "free roots: number of starts", methods=("nlp",))
    seed: int = _opt(0, "free roots: seed of the random starts", methods=("nlp",))
    root_bounds: tuple[float, float] | None = _opt(
        None, "free roots: LO,HI with LO < HI < 0 (default -2 k_max, -0.01 k_min)",
        methods=("nlp",), metavar="LO,HI")
    min_gap: float | None = _opt(
        None, "free roots: minimum relative gap of neighbouring roots (default 0.35 with "
        "the variable projection, else 0.5)", methods=("nlp",))
    max_cycles: int = _opt(500, "ALS cycle cap (D -> E -> D cycles)",
                           methods=("als", "nlp"), aliases=("als_max_iter",))
    rtol: float = _opt(1e-7, "ALS relative-improvement tolerance", methods=("als",))
    warm_start_cycles: int = _opt(300, "free roots: ALS cycles of each start's warm start",
                                  methods=("nlp",))
    max_iter: int = _opt(3000, "Ipopt iteration cap per start", methods=("nlp",))
    tol: float = _opt(1e-9, "Ipopt convergence tolerance (objective scaled to 1 at the warm "
                      "start)", methods=("nlp",))
    varpro_max_iter: int = _opt(1000, "variable-projection steps after each ALS warm start "
                                "(0: none)", methods=("nlp",))
    blas_threads: int = _opt(1, "threads of the BLAS in Ipopt's MUMPS (0: one per core; "
                             "1, the default, gives the same numbers on any machine)",
                             methods=("nlp",))
    preserve_flutter: Literal["none", "all", "first"] = _opt(
        "none", "keep the p-k flutter points of the speed sweep (all, or the first)",
        methods=("nlp",))
    extra: tuple = _opt((), "further NLP constraints", methods=("nlp",), cli=False)

    def __post_init__(self) -> None:
        hints = _hints()
        for f in fields(self):
            val = getattr(self, f.name)
            choices = _choices(hints[f.name])
            if choices and val not in choices:
                raise ValueError(f"fit {f.name} must be one of {', '.join(choices)}, got "
                                 f"{val!r}")
        object.__setattr__(self, "extra", tuple(self.extra))
        if self.roots is not None:
            object.__setattr__(self, "roots", tuple(float(r) for r in self.roots))
        if self.n_roots is not None and self.roots is not None:
            raise ValueError("give fit n_roots or fit roots, not both")
        for name, least in (("n_roots", 1), ("starts", 1), ("max_cycles", 1),
                            ("warm_start_cycles", 1), ("max_iter", 1),
                            ("varpro_max_iter", 0), ("blas_threads", 0)):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or int(v) != v or v < least):
                raise ValueError(f"fit {name} must be an integer >= {least}, got {v!r}")
        if self.min_gap is not None and not self.min_gap >= 0:
            raise ValueError(f"fit min_gap must be >= 0, got {self.min_gap!r}")
        if not self.rtol >= 0:  # 0: run every cycle (ALS's own rule)
            raise ValueError(f"fit rtol must be >= 0, got {self.rtol!r}")
        if not self.tol > 0:
            raise ValueError(f"fit tol must be > 0, got {self.tol!r}")
        if self.root_bounds is not None:
            lo_hi = tuple(float(x) for x in self.root_bounds)
            if len(lo_hi) != 2 or not lo_hi[0] < lo_hi[1] < 0:
                raise ValueError(f"fit root_bounds must be (lo, hi) with lo < hi < 0, got "
                                 f"{lo_hi!r}")
            object.__setattr__(self, "root_bounds", lo_hi)
        for f in fields(self):
            ms = f.metadata.get("methods")
            if ms and self.method not in ms and getattr(self, f.name) != _default(f):
                raise ValueError(f"fit {f.name} = {getattr(self, f.name)!r} applies to method "
                                 f"{' or '.join(ms)}, not {self.method!r}")
        if self.free_roots is False:
            for name in ("starts", "root_bounds"):
                v = getattr(self, name)
                if v != _default(self.__dataclass_fields__[name]):
                    raise ValueError(f"fit {name} = {v!r} applies to free roots, and fit "
                                     f"free_roots is false")

    # ------------------------------------------------------------------------------
    @property
    def free(self) -> bool:
        """Whether the roots are optimized (NLP with ``free_roots`` not false)."""
        return self.method == "nlp" and self.free_roots is not False

    @property
    def roots_or_count(self) -> dict:
        """``{"roots": ...}`` or ``{"lags": n}`` for the fit functions."""
        if self.roots is not None:
            return {"roots": np.asarray(self.roots)}
        return {"lags": 6 if self.n_roots is None else int(self.n_roots)}

    def nlp_settings(self, **overrides):
        """The :class:`~msopt.fit.NLPSettings` of this spec."""
        from .fit import NLPSettings

        gap = None if self.min_gap is None else float(self.min_gap)
        kw = {"max_iter": int(self.max_iter), "min_gap": gap,
              "warm_start_cycles": int(self.warm_start_cycles), "tol": float(self.tol),
              "varpro_max_iter": int(self.varpro_max_iter),
              "blas_threads": int(self.blas_threads)}
        kw.update(overrides)
        return NLPSettings(**kw)

    # problem file --------------------------------------------------------------------
    @classmethod
    def toml_schema(cls) -> dict:
        """Key -> accepted TOML types of the ``[fit]`` table (aliases included)."""
        hints = _hints()
        out = {}
        for f in fields(cls):
            t = _toml_types(f.name, hints[f.name])
            for name in (f.name, *f.metadata["aliases"]):
                out[name] = t
        return out

    @classmethod
    def from_table(cls, table: dict, extra: tuple = ()) -> FitSpec:
        """The spec of a ``[fit]`` table (keys already type-checked against
        :meth:`toml_schema`); ``extra`` the constraints built from its rows."""
        kw = {}
        names = {}
        for f in fields(cls):
            for n in (f.name, *f.metadata["aliases"]):
                names[n] = f.name
        for key, val in table.items():
            if key == "extra":
                continue
            name = names[key]
            if name in kw:
                raise ValueError(f"[fit] gives {name!r} twice (as {key!r} and another name)")
            if name == "preserve_flutter" and isinstance(val, bool):
                val = "all" if val else "none"
            kw[name] = val
        return cls(**kw, extra=tuple(extra))

    @classmethod
    def from_args(cls, args: argparse.Namespace, base: FitSpec | None = None) -> FitSpec:
        """The spec with every flag given on the command line (see
        :func:`add_fit_arguments`) set on ``base`` (default ``FitSpec()``)."""
        return replace(base or cls(), **given_args(args))

    def to_dict(self) -> dict:
        """JSON-serialisable form (constraints in ``extra`` by their type name)."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        out["extra"] = [type(c).__name__ for c in self.extra]
        for k in ("roots", "root_bounds"):
            if out[k] is not None:
                out[k] = list(out[k])
        return out


def settings_of(settings) -> dict:
    """Field name -> value of a FitSpec (a mapping is returned as a dict).

    Parameters
    ----------
    settings : FitSpec, mapping or None

    Returns
    -------
    dict
    """
    if isinstance(settings, FitSpec):
        return {f.name: getattr(settings, f.name) for f in fields(settings)}
    return dict(settings or {})


def spec_for(settings, method: str, **changes) -> FitSpec:
    """A :class:`FitSpec` for ``method`` from settings by field name that may hold options
    of several methods (those of a sweep): the ones that apply to ``method`` are kept,
    then ``changes`` are set.

    Parameters
    ----------
    settings : FitSpec or mapping of str to value
        Field values; a FitSpec's are all taken (its method is replaced).
    method : {"nlp", "als", "roger"}
        The method of the result.
    **changes
        Fields set last (not filtered).

    Returns
    -------
    FitSpec

    Raises
    ------
    ValueError
        A key that is not a FitSpec field, or a bad value.
    """
    settings = settings_of(settings)
    known = {f.name: f for f in fields(FitSpec)}
    unknown = sorted(set(settings) - set(known))
    if unknown:
        raise ValueError(f"unknown fit setting(s) {unknown}; FitSpec fields: {sorted(known)}")
    kw = {}
    for name, val in settings.items():
        ms = known[name].metadata.get("methods")
        if name != "method" and (not ms or method in ms):
            kw[name] = val
    kw.update(changes)
    return FitSpec(method=method, **kw)


def _default(f):
    if f.default is not MISSING:
        return f.default
    return f.default_factory()  # pragma: no cover


_HINTS: dict | None = None


def _hints() -> dict:
    global _HINTS
    if _HINTS is None:
        _HINTS = typing.get_type_hints(FitSpec)
    return _HINTS


def _choices(t) -> tuple:
    if typing.get_origin(t) is Literal:
        return typing.get_args(t)
    return ()


def _base(t):
    """The annotation without ``| None``."""
    if isinstance(t, types.UnionType) or typing.get_origin(t) is typing.Union:
        args = [a for a in typing.get_args(t) if a is not type(None)]
        return args[0] if len(args) == 1 else t
    return t


def _toml_types(name, t) -> tuple:
    b = _base(t)
    if name == "preserve_flutter":
        return (bool, str)
    if _choices(b):
        return (str,)
    if b is bool:
        return (bool,)
    if b is int:
        return (int,)
    if b is float:
        return (int, float)
    if typing.get_origin(b) is tuple or b is tuple:
        return (list,)
    raise TypeError(f"FitSpec.{name}: no TOML type for {t!r}")  # pragma: no cover


def given_args(args: argparse.Namespace) -> dict:
    """The FitSpec fields given on a command line made by :func:`add_fit_arguments`."""
    return {f.name: getattr(args, f"fit_{f.name}") for f in fields(FitSpec)
            if getattr(args, f"fit_{f.name}", None) is not None}


def _floats(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got "
                                         f"{text!r}") from None


def add_fit_arguments(parser: argparse.ArgumentParser, names=None, *,
                      skip=()) -> None:
    """Add the flags of the :class:`FitSpec` fields (all, or ``names``; not ``skip``)
    to a parser: ``--max-cycles`` for ``max_cycles`` and so on, each defaulting to
    None (= the spec's default), read back by :meth:`FitSpec.from_args`.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The parser (or argument group) to add to.
    names : iterable of str, optional
        The fields to add (default: every field with a command-line form).
    skip : iterable of str
        Fields not to add (e.g. ``n_roots`` where ``--lags`` means a range).
    """
    hints = _hints()
    for f in fields(FitSpec):
        if not f.metadata["cli"] or (names is not None and f.name not in names) \
                or f.name in skip:
            continue
        flags = [f"--{n.replace('_', '-')}" for n in (f.name, *f.metadata["aliases"])
                 if n != "als_max_iter"]
        t = _base(hints[f.name])
        ms = f.metadata["methods"]
        default = _default(f)
        help_ = f.metadata["help"]
        if default not in (None, ()):
            help_ += f" (default {default})"
        if ms:
            help_ = f"{'/'.join(ms)}: {help_}"
        kw = {"dest": f"fit_{f.name}", "default": None, "help": help_}
        if f.name == "preserve_flutter":
            kw.update(nargs="?", const="all", choices=("all", "first"))
        elif _choices(t):
            kw["choices"] = _choices(t)
        elif t is bool:
            kw["action"] = argparse.BooleanOptionalAction
        elif typing.get_origin(t) is tuple:
            kw["type"] = _floats
        else:
            kw["type"] = t
        if "choices" not in kw and "action" not in kw:
            kw["metavar"] = f.metadata["metavar"] or f.name.upper()
        parser.add_argument(*flags, **kw)


def run_fit(data, spec: FitSpec | None = None, *, constraints=None, weighting="normalized",
            structure=None, rho=None, velocities=None, als=None, progress=None):
    """Run one fit from a specification: the one place where the CLI, the build and
    :func:`~msopt.compare.compare` turn options into a fit.

    ``"als"``: :func:`~msopt.fit.fit_als`; ``"roger"``: :func:`~msopt.fit.fit_roger`;
    ``"nlp"``: :func:`~msopt.fit.fit_als` (``max_cycles``), then
    :func:`~msopt.fit.fit_nlp` from it (fixed roots) or from the roots and their
    own ALS warm starts (free roots); the result carries ``als_eps_total``.

    Parameters
    ----------
    data : AeroData or Problem
        The table; a :class:`~msopt.aero.Problem` also gives the recommended
        constraints (when ``constraints`` is None) and the structure, density and
        speed sweep of ``preserve_flutter``.
    spec : FitSpec, optional
        Default ``FitSpec()``.
    constraints : Constraints or ConstraintTable, optional
        Default: the problem's recommended ones, else ``Constraints()``.
    weighting : str, ndarray or PhysicalWeighting
        As for :func:`~msopt.fit.fit_als`.
    structure, rho, velocities : optional
        For ``preserve_flutter`` (default: the problem's).
    als : FitResult, optional
        ``"nlp"``: the ALS fit at the spec's roots (or ``n_roots`` default roots), with
        the same constraints and weights, when already made (it is not made again).
    progress : callable, optional
        Called with one line of text per NLP start.

    Returns
    -------
    FitResult

    Raises
    ------
    ValueError
        Bad options or data (from the fit functions), or ``preserve_flutter`` without
        a structure, density and speed sweep.
    """
    from .aero import Problem
    from .fit import PreserveFlutter, fit_als, fit_nlp, fit_roger

    spec = spec or FitSpec()
    if isinstance(data, Problem):
        problem = data
        data = problem.aero
        constraints = problem.constraints if constraints is None else constraints
        structure = problem.structure if structure is None else structure
        rho = problem.rho if rho is None else rho
        velocities = problem.velocities if velocities is None else velocities
    start = spec.roots_or_count
    common = {"constraints": constraints, "weighting": weighting}
    if spec.method == "roger":
        return fit_roger(data, **start, **common)
    if als is None:
        with warnings.catch_warnings():
            if spec.method == "nlp":
                warnings.simplefilter("ignore", RuntimeWarning)  # the NLP result says it all
            als = fit_als(data, **start, **common, max_cycles=spec.max_cycles, rtol=spec.rtol)
    if spec.method == "als":
        return als
    extra = list(spec.extra)
    if spec.preserve_flutter != "none":
        if structure is None or rho is None or velocities is None:
            raise ValueError("fit preserve_flutter needs a structure, an air density and a "
                             "speed sweep")
        extra.insert(0, PreserveFlutter(structure, rho, velocities,
                                        first_only=spec.preserve_flutter == "first"))
    free = spec.free
    if progress is not None:
        progress(f"fit: NLP, {'free' if free else 'fixed'} roots, {spec.starts} start(s)")
    # free roots from a number of lags start from roots that respect the gap
    nlp_start = start if (free and spec.roots is None) else {"roots": als.roots}
    res = fit_nlp(
        data, **nlp_start, **common, free_roots=free, starts=spec.starts, seed=spec.seed,
        root_bounds=spec.root_bounds, extra=extra, settings=spec.nlp_settings(),
        warm_start=None if free else als,
        callback=None if progress is None else lambda i, n, r: progress(
            f"fit: start {i + 1}/{n}: eps_t {r['eps_total']:.4g} ({r['status']})"))
    res["als_eps_total"] = als.eps_total
    return res
