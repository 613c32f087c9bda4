"""``msopt build``: from a problem file to a validated state-space model, with a report.

The steps, each a plain call of the library (so a Python user can run them one by one,
see README "Python API parity"):

1. load and validate the data (:func:`msopt.io.load_problem`);
2. fit: ALS warm start, then the joint NLP (:func:`msopt.fit.fit_nlp`), or ALS / Roger;
3. state-space model at the reference speed (:func:`msopt.ase.ase_model`; closed
   loop with :func:`msopt.ase.closed_loop` when actuators and a control law are given);
4. checks: fit errors; frequency-response identity of the realization against
   ``Q~(i omega b / V)``; flutter of the model against the p-k baseline on the table;
5. write the fit, the model (``.npz`` and MATLAB ``.mat``), ``summary.json``, the
   figures (PNG) and ``report.html``.

A failed step raises :class:`BuildError` naming the step; files written before stay.
"""

from __future__ import annotations

import json
import logging
import os
import platform
import time
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ._version import __version__
from .ase import Actuator, FlightCondition, Sensor, ase_model, closed_loop, direct_response
from .constraints import Constraints, TermSpec
from .flutter import compare_flutter, pk_flutter, statespace_flutter
from .io import load_problem
from .problemfile import BuildSpec, ProblemFileError, load_spec, velocities_of
from .spec import run_fit

__all__ = ["BuildError", "BuildResult", "build", "default_problem_file", "spec_constraints"]

log = logging.getLogger(__name__)


class BuildError(RuntimeError):
    """A build step failed; ``step`` names it."""

    def __init__(self, step: str, message: str):
        super().__init__(f"{step}: {message}")
        self.step = step


@dataclass
class BuildResult:
    """What a build produced: the summary (``summary.json``) and the objects behind it."""

    summary: dict
    outputs: dict = field(default_factory=dict)
    problem: object = None
    fit: object = None
    model: object = None
    closed_loop: object = None
    pk: object = None
    statespace: object = None
    comparison: object = None


def default_problem_file() -> Path:
    """The bundled default problem file (HA145B)."""
    from .registry import problem_file

    path = problem_file("ha145b")
    if path is None:
        raise BuildError("load", "the bundled problems are not installed (no 'ha145b' in the "
                                 "msopt.problems entry points): install msopt with pip")
    return path


def _term_spec(row: dict) -> TermSpec:
    kw = {}
    for key in ("k0", "kf", "kg", "a2_zero"):
        if key in row:
            val = row[key]
            if key in ("kf", "kg") and val is False:
                val = None  # kf = false removes the match
            elif key in ("kf", "kg") and val is True:
                raise ProblemFileError(f"{key} = true is not a k value; give a number or false")
            kw[key] = val
    return TermSpec(**kw)


def spec_constraints(spec: BuildSpec, default: Constraints | None) -> Constraints:
    """The problem's recommended constraints with the file's ``[constraints]`` on top.

    Parameters
    ----------
    spec : BuildSpec
        A validated problem file (:func:`msopt.problemfile.load_spec`); its
        ``constraints`` table holds the global keys of :class:`~msopt.constraints.Constraints`
        and the ``columns`` / ``terms`` rows (each a table with ``column``, or ``row``
        and ``column``, and the :class:`~msopt.constraints.TermSpec` keys; ``kf`` or
        ``kg = false`` removes that match).
    default : Constraints or None
        The problem's recommended constraints (``Problem.constraints``); ``None``
        means the library default ``Constraints()``.

    Returns
    -------
    Constraints
        ``default`` with each global key given in the file replaced. The file's
        ``columns`` (``terms``) rows, when there are any, replace those of ``default``
        as a whole; otherwise the default's are kept.

    Raises
    ------
    ValueError
        A :class:`~msopt.problemfile.ProblemFileError` for ``kf`` or ``kg = true`` in a
        column or term row; a ValueError of :class:`~msopt.constraints.Constraints`
        for a bad value (``kf``, ``kg`` not positive, ``k0_tol < 0``).
    """
    c = default if default is not None else Constraints()
    cs = dict(spec.constraints)
    cols = {int(r["column"]): _term_spec(r) for r in cs.pop("columns", [])}
    terms = {(int(r["row"]), int(r["column"])): _term_spec(r) for r in cs.pop("terms", [])}
    return replace(c, **cs, columns=cols or c.columns, terms=terms or c.terms)


def _weighting(spec: BuildSpec, problem, rho, checked):
    """The weighting of the file: a name, or physical weights from its sensors, actuators,
    control gains and gust points (Eq. 33-49)."""
    w = spec.weighting
    if w.get("method", "normalized") != "physical":
        return w.get("method", "normalized")
    from .weights import PhysicalWeighting, physical_weights, static_control_law

    d = problem.aero
    law = sens = None
    if d.n_c:
        if not (spec.sensors and "gains" in spec.control):
            raise ValueError("physical weighting of control columns needs [[sensors]] and "
                             "[control] gains (Eq. 39)")
        sens = [x.psi for x in checked["sensors"]]
        law = static_control_law(spec.control["gains"], actuators=checked["actuators"],
                                 sensor_kinds=[x.kind for x in checked["sensors"]],
                                 min_gain=w.get("min_gain"))
    pw = PhysicalWeighting(problem.structure, rho=rho, V=w["velocity"], sensors=sens,
                           control_law=law, gust_points=w.get("gust_points"),
                           scale_length=w.get("scale_length"),
                           **({"floor": w["floor"]} if "floor" in w else {}))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RuntimeWarning)
        physical_weights(d, pw)  # fail here, in the "weights" step, on bad inputs
    for w_ in caught:
        log.warning("%s", w_.message)
    return pw


def _check_writable(outdir: Path) -> None:
    """The output directory can be written (or created): else a BuildError, before any
    work and without creating anything."""
    existing = outdir
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if existing.exists() and not existing.is_dir():
        raise BuildError("output", f"cannot write to {str(outdir)!r}: {str(existing)!r} is a "
                                   f"file, not a directory")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise BuildError("output", f"cannot write to {str(outdir)!r}: {str(existing)!r} is "
                                   f"not writable")


def _check_inputs(spec: BuildSpec, problem, rho, velocities) -> dict:
    """Every input the later steps use, checked before the fit: the flight condition,
    sensors, actuators (matched to the surfaces by name) and the control gains."""
    d = problem.aero
    rho = float(rho)
    if not np.isfinite(rho) or rho <= 0:
        raise ValueError(f"[flight] rho (air density) must be positive, got {rho!r}")
    v = np.atleast_1d(np.asarray(velocities, dtype=float))
    if v.size < 2 or not np.isfinite(v).all() or (v <= 0).any() or (np.diff(v) <= 0).any():
        raise ValueError(f"[flight] velocities must be at least 2 increasing positive speeds, "
                         f"got {np.array2string(v, threshold=8)}")
    vr = spec.flight.get("reference_velocity")
    if vr is not None and not (np.isfinite(vr) and vr > 0):
        raise ValueError(f"[flight] reference_velocity must be positive, got {vr!r}")
    sensors = []
    for i, x in enumerate(spec.sensors):
        if "name" not in x or "psi" not in x:
            raise ValueError(f"[[sensors]] {i}: needs name and psi")
        sen = Sensor(x["name"], x["psi"], x.get("kind", "displacement"))
        if sen.psi.size != d.n_s:
            raise ValueError(f"[[sensors]] {x['name']!r}: psi has {sen.psi.size} entries, the "
                             f"table has n_s = {d.n_s} modes")
        sensors.append(sen)
    surfaces = [d.col_labels[j] for j in d.control_columns]
    acts = spec.actuators
    if acts:
        if len(acts) != d.n_c:
            raise ValueError(f"[[actuators]]: {len(acts)} given, the table has {d.n_c} control "
                             f"surfaces {surfaces}")
        named = [a.get("surface") for a in acts]
        if any(n is not None for n in named):
            unknown = [n for n in named if n not in surfaces]
            if unknown or sorted(named) != sorted(surfaces):
                raise ValueError(f"[[actuators]] surface names {named} must name each control "
                                 f"surface of the table once: {surfaces}")
            acts = sorted(acts, key=lambda a: surfaces.index(a["surface"]))
        for a in acts:
            for key in ("real_pole", "omega", "zeta"):
                if key not in a:
                    raise ValueError(f"[[actuators]] {a.get('surface', '?')}: needs {key}")
    actuators = [Actuator.from_poles(a["real_pole"], a["omega"], a["zeta"]) for a in acts]
    if "gains" in spec.control:
        G = np.atleast_2d(np.asarray(spec.control["gains"], dtype=float))
        if G.shape != (d.n_c, len(sensors)):
            raise ValueError(f"[control] gains must have shape (n_c, n_sensors) = "
                             f"({d.n_c}, {len(sensors)}), got {G.shape}")
    return {"sensors": sensors, "actuators": actuators}


def _versions() -> dict:
    import casadi
    import control
    import scipy

    out = {"msopt": __version__, "python": platform.python_version(), "numpy": np.__version__,
           "scipy": scipy.__version__, "casadi": casadi.__version__,
           "control": control.__version__}
    try:
        import pyNastran

        out["pyNastran"] = pyNastran.__version__
    except ImportError:  # pragma: no cover
        pass
    return out


def _step(name, fn, progress):
    progress(name)
    t = time.perf_counter()
    try:
        out = fn()
    except KeyboardInterrupt as exc:
        raise KeyboardInterrupt(f"in the build step {name!r}") from exc
    except (ValueError, TypeError, OSError, np.linalg.LinAlgError) as exc:
        raise BuildError(name, str(exc)) from exc
    log.info("%s: %.2f s", name, time.perf_counter() - t)
    return out


def build(spec: BuildSpec | str | Path | None = None, *, out: str | Path | None = None,
          progress=None) -> BuildResult:
    """Run the build pipeline (see the module docstring).

    Parameters
    ----------
    spec : BuildSpec, path or None
        A parsed problem file, its path, or None for :func:`default_problem_file`.
    out : path, optional
        Output directory (default ``[output] dir`` of the file, else ``msopt-out``).
    progress : callable, optional
        Called with each step's name (and ``"start i/n"`` lines during multi-start).

    Returns
    -------
    BuildResult

    Raises
    ------
    ProblemFileError
        The problem file is unusable.
    BuildError
        A step failed (``.step`` names it); outputs written before it are kept.
    """
    outputs = {}
    try:
        return _build(spec, out, progress, outputs)
    except KeyboardInterrupt as exc:
        done = ", ".join(sorted(str(p.name) for p in outputs.values())) or "none"
        raise KeyboardInterrupt(f"{exc}; files written so far: {done}; the build is "
                                f"incomplete (no summary.json or report.html)") from None


def _build(spec, out, progress, outputs) -> BuildResult:
    progress = progress or (lambda msg: None)
    if spec is None:
        spec = default_problem_file()
    if not isinstance(spec, BuildSpec):
        spec = load_spec(spec)
    outdir = Path(out if out is not None else spec.output.get("dir", "msopt-out"))
    t_all = time.perf_counter()
    times = {}

    # 0. output directory: writable (checked before the work, created at the first file)
    _check_writable(outdir)
    figs_dir = outdir / "figures"

    # 1. load
    def load():
        d = dict(spec.data)
        src = d.pop("source")
        path = Path(src)
        if not path.is_absolute() and (spec.base_dir / path).exists():
            src = str(spec.base_dir / path)
        return load_problem(src, k=d.get("k"), b=d.get("b"), mach=d.get("mach"),
                            rho=d.get("rho"), n_c=d.get("n_c"), n_g=d.get("n_g"),
                            units=d.get("units"))

    t = time.perf_counter()
    problem = _step("load", load, progress)
    times["load"] = time.perf_counter() - t
    aero = problem.aero
    rho = spec.flight.get("rho", problem.rho)
    if problem.structure is None:
        raise BuildError("load", "the data carry no structure (M, K); the ASE model needs it")
    if rho is None:
        raise BuildError("load", "no air density: set [flight] rho")
    velocities = velocities_of(spec, problem.velocities)
    if velocities is None:
        raise BuildError("load", "no flutter sweep: set [flight] velocities")
    cons = spec_constraints(spec, problem.constraints)
    checked = _step("check inputs", lambda: _check_inputs(spec, problem, rho, velocities),
                    progress)
    weighting = _step("weights", lambda: _weighting(spec, problem, rho, checked), progress)

    # 2. fit (msopt.spec.run_fit, as msopt fit and msopt compare)
    def do_fit():
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", RuntimeWarning)
            res = run_fit(aero, spec.fit, constraints=cons, weighting=weighting,
                          structure=problem.structure, rho=rho, velocities=velocities,
                          progress=progress)
        for w in caught:
            progress(f"warning: {w.message}")
        return res

    t = time.perf_counter()
    fit = _step("fit", do_fit, progress)
    times["fit"] = time.perf_counter() - t
    outdir.mkdir(parents=True, exist_ok=True)
    fit.save(outdir / "fit.npz")
    outputs["fit"] = outdir / "fit.npz"

    # 3. flutter baseline (p-k on the table) and the reference speed
    t = time.perf_counter()
    methods = spec.flutter.get("methods", ["pk", "statespace"])
    pk = None
    if "pk" in methods:
        pk = _step("flutter (p-k on the table)",
                   lambda: pk_flutter(aero, problem.structure, rho, velocities,
                                      units=aero.units), progress)
    times["pk"] = time.perf_counter() - t
    V_ref = spec.flight.get("reference_velocity", float(np.median(velocities)))

    # 4. state-space model
    sensors = checked["sensors"]

    def do_model():
        return ase_model(fit, problem.structure, FlightCondition(rho, V_ref), sensors=sensors,
                         modal_outputs=spec.model.get("modal_outputs", False),
                         force_inputs=spec.model.get("force_inputs", False))

    t = time.perf_counter()
    model = _step("state-space model", do_model, progress)
    model.save_npz(outdir / "model.npz")
    model.save_mat(outdir / "model.mat")
    outputs.update(model_npz=outdir / "model.npz", model_mat=outdir / "model.mat")
    cl = None
    if spec.actuators or spec.control:
        def do_cl():
            if not (spec.actuators and "gains" in spec.control):
                raise ValueError("a closed loop needs [[actuators]] and [control] gains")
            return closed_loop(model, checked["actuators"], spec.control["gains"])

        cl = _step("closed loop", do_cl, progress)
        np.savez_compressed(outdir / "closed_loop.npz", A=cl.A, B=cl.B, C=cl.C, D=cl.D,
                            state_labels=np.asarray(cl.state_labels, dtype=str),
                            input_labels=np.asarray(cl.input_labels, dtype=str),
                            output_labels=np.asarray(cl.output_labels, dtype=str))
        outputs["closed_loop"] = outdir / "closed_loop.npz"
    times["model"] = time.perf_counter() - t

    # 5. checks
    def do_checks():
        wmax = 2.0 * float(aero.k[-1]) * V_ref / aero.b
        om = np.geomspace(1e-3 * wmax, wmax, 25)
        chk = ase_model(fit, problem.structure, FlightCondition(rho, V_ref), modal_outputs=True,
                        force_inputs=True, hinge_outputs=aero.n_h > 0)
        Gc = chk.signal_response(om)
        Gd = direct_response(lambda k: fit.evaluate([k])[0], problem.structure,
                             FlightCondition(rho, V_ref), om, b=aero.b, n_s=aero.n_s,
                             n_c=aero.n_c, n_g=aero.n_g, n_h=aero.n_h, modal_outputs=True,
                             force_inputs=True,
                             hinge_outputs=aero.n_h > 0)
        return float(np.abs(Gc - Gd).max() / np.abs(Gd).max())

    t = time.perf_counter()
    fr_err = _step("check: frequency-response identity", do_checks, progress)
    ss = None
    if "statespace" in methods:
        progress(f"flutter (state space, {velocities.size} speeds)")
        ss = _step("flutter (state space)",
                   lambda: statespace_flutter(
                       fit, problem.structure, rho=rho, velocities=velocities, units=aero.units,
                       callback=lambda i, n: progress(f"flutter (state space): {i}/{n}")
                       if i % 10 == 0 or i == n else None),
                   progress)
    comparison = None
    if spec.compare:
        from .compare import compare

        progress("compare: Roger / ALS / NLP over the lag range")
        from .compare import METHODS, FlutterCheck

        c = spec.compare
        want = c.get("flutter", False) or "flutter_target" in c
        default_methods = [mth for mth in METHODS if want or mth != "nlp_preserve"]
        comparison = _step("compare", lambda: compare(
            aero, lags=c.get("lags", [2, 4, 6, 8]), constraints=cons, weighting=weighting,
            target=c.get("target"), methods=c.get("methods", default_methods), jobs=1,
            fit=spec.fit,
            flutter=FlutterCheck(problem.structure, rho, velocities) if want else None,
            flutter_target=c.get("flutter_target"),
            callback=lambda i, n, rows: progress(f"compare: m = {rows[0]['m']} ({i}/{n})")),
            progress)
    times["checks"] = time.perf_counter() - t

    ev = model.eigenvalues()
    summary = {
        "title": spec.title,
        "weighting": spec.weighting.get("method", "normalized"),
        **({"weighting_floor": weighting.floor} if hasattr(weighting, "floor") else {}),
        "source": str(spec.data["source"]),
        "units": aero.units,
        "table": {"n_k": aero.n_k, "n_rows": aero.n_rows, "n_cols": aero.n_cols,
                  "n_s": aero.n_s, "n_c": aero.n_c, "n_g": aero.n_g, "n_h": aero.n_h,
                  "k": [float(x) for x in aero.k], "b": aero.b, "mach": aero.mach,
                  "rigid_modes": [aero.col_labels[i] for i in aero.rigid_modes]},
        "constraints": fit.constraints.describe().splitlines(),
        "fit": fit.summary() | {"als_eps_total": fit.get("als_eps_total")},
        "model": {"reference_velocity": V_ref, "rho": rho,
                  "dynamic_pressure": 0.5 * rho * V_ref**2, "n_states": model.n_states,
                  "n_lag_states": model.n_lag_states, "state_labels": list(model.state_labels),
                  "input_labels": list(model.input_labels),
                  "output_labels": list(model.output_labels),
                  "eigenvalues": [[float(e.real), float(e.imag)] for e in ev],
                  "closed_loop_states": None if cl is None else int(cl.nstates)},
        "checks": {"frequency_response_max_rel_error": fr_err},
        "flutter": {
            "pk": None if pk is None else pk.summary(),
            "statespace": None if ss is None else ss.summary(),
            "error_pct": compare_flutter(ss.first() if ss else None, pk.first() if pk else None),
        },
        "compare": None if comparison is None else comparison.to_dict(),
        "times_s": times,
        "versions": _versions(),
    }

    # 6. figures and report
    t = time.perf_counter()
    if spec.output.get("figures", True):
        from . import plotting

        def do_figs():
            figs_dir.mkdir(exist_ok=True)
            made = {"fit_curves": plotting.fit_curves(fit),
                    "column_errors": plotting.column_errors(fit)}
            if pk is not None:
                made["vg_vf"] = plotting.vg_vf(pk, ss)
            if ss is not None:
                made["root_locus"] = plotting.root_locus(ss)
            if comparison is not None:
                made["compare"] = plotting.compare_chart(comparison)
            return {k: plotting.save(v, figs_dir / f"{k}.png") for k, v in made.items()}

        figs = _step("figures", do_figs, progress)
        outputs.update({f"figure_{k}": v for k, v in figs.items()})
    times["report"] = time.perf_counter() - t
    times["total"] = time.perf_counter() - t_all
    summary["times_s"] = times
    summary["outputs"] = {k: str(v.relative_to(outdir)) for k, v in outputs.items()}
    (outdir / "summary.json").write_text(json.dumps(summary, indent=2, default=_json_default))
    outputs["summary"] = outdir / "summary.json"
    if spec.output.get("report", True):
        from .report import write_report

        outputs["report"] = _step("report", lambda: write_report(outdir, summary, outputs),
                                  progress)
    return BuildResult(summary=summary, outputs=outputs, problem=problem, fit=fit, model=model,
                       closed_loop=cl, pk=pk, statespace=ss, comparison=comparison)


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
