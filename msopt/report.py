"""Self-contained HTML report of a build (figures embedded as base64 PNG)."""

from __future__ import annotations

import base64
import html
from pathlib import Path

__all__ = ["write_report"]

_CSS = """
body { font-family: sans-serif; max-width: 1000px; margin: 2em auto; color: #222; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em; }
td, th { border: 1px solid #ccc; padding: 3px 8px; text-align: right; }
th { background: #f0f0f0; }
td.l, th.l { text-align: left; }
img { max-width: 100%; border: 1px solid #ddd; margin: 0.5em 0; }
.bad { color: #b00; }
"""


def _table(rows, header):
    h = "".join(f"<th>{html.escape(str(c))}</th>" for c in header)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(_fmt(c))}</td>" for c in r) + "</tr>" for r in rows
    )
    return f"<table><tr>{h}</tr>{body}</table>"


def _fmt(x):
    if isinstance(x, float):
        return f"{x:.6g}"
    if x is None:
        return "-"
    return str(x)


def _img(path: Path, alt: str) -> str:
    data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{data}">'


def _figures(outputs: dict, items) -> list[str]:
    """A heading and the embedded PNG for each ``(key, title)`` of ``items`` that
    ``outputs`` holds."""
    return [f"<h3>{title}</h3>" + _img(outputs[key], title)
            for key, title in items if key in outputs]


def _source_html(s: dict) -> list[str]:
    """Title and the table's source, units, size and partition."""
    t = s["table"]
    return [
        f"<h1>msopt build: {html.escape(s.get('title') or s['source'])}</h1>",
        f"<p>Source <b>{html.escape(s['source'])}</b> ({html.escape(s['units'] or '-')}): "
        f"{t['n_rows']} x {t['n_cols']} terms at {t['n_k']} reduced frequencies, b = {t['b']:g}, "
        f"Mach {t['mach']:g}; partition n_s = {t['n_s']}, n_c = {t['n_c']}, n_g = {t['n_g']}, "
        f"n_h = {t['n_h']}.</p>",
    ]


def _fit_html(s: dict, outputs: dict) -> list[str]:
    """The fit: its figures of merit and message, roots, constraints and figures."""
    fit = s["fit"]
    parts = ["<h2>Fit</h2>"]
    ok = "" if fit["success"] else ' class="bad"'
    parts.append(_table(
        [["method", fit["method"]],
         ["weighting", fit["weighting"] + (f" (floor {s['weighting_floor']:g})"
                                           if "weighting_floor" in s else "")],
         ["lag states", fit["n_lag_states"]], ["eps_t (Eq. 30)", fit["eps_total"]],
         ["ALS warm start eps_t", fit.get("als_eps_total")],
         ["solver status", fit.get("solver_status")],
         ["max constraint violation", fit["max_constraint_violation"]],
         ["success", fit["success"]], ["time (s)", fit["time_s"]]],
        ["quantity", "value"]))
    parts.append(f"<p{ok}>{html.escape(fit['message'])}</p>")
    act = fit.get("root_activity") or []
    if act:
        parts.append(_table([[f"{r:.5g}", a] for r, a in zip(fit["roots"], act, strict=True)],
                            ["free root", "constraint it sits on"]))
    else:
        parts.append("<p>Roots: " + ", ".join(f"{r:.5g}" for r in fit["roots"]) + "</p>")
    chained = fit.get("chained") or []
    if any(chained):
        pairs = ", ".join(f"{fit['roots'][lv]:.5g} with {fit['roots'][lv + 1]:.5g}"
                          for lv, c in enumerate(chained) if c)
        parts.append("<p>Chained roots (R upper bidiagonal, a Jordan block where they are "
                     f"equal): {html.escape(pairs)}</p>")
    parts.append("<p>Constraints: " + "; ".join(html.escape(c) for c in s["constraints"])
                 + "</p>")
    ev = fit.get("extra_violations") or {}
    if ev:
        parts.append(_table([[k, v] for k, v in ev.items()],
                            ["further constraint", "largest violation (units of Q)"]))
    for col, rows in (fit.get("gust_term_errors") or {}).items():
        parts.append(f"<p>Gust column {html.escape(col)}: the fit's largest error per term "
                     f"relative to the term's largest tabulated value.</p>")
        parts.append(_table([[r, e["max_rel_error"], e["k"]] for r, e in rows.items()],
                            ["row", "max |Q~ - Q| / max |Q|", "at k"]))
    parts += _figures(outputs, (("figure_fit_curves", "Fitted curves of the most important "
                                 "terms (largest weighted magnitude)"),
                                ("figure_column_errors", "eps_t per column")))
    return parts


def _model_html(s: dict) -> list[str]:
    """The state-space model: its size, flight condition and frequency-response check."""
    m = s["model"]
    return [
        "<h2>State-space model</h2>",
        f"<p>{m['n_states']} states ({m['n_lag_states']} aerodynamic lag states) at V = "
        f"{m['reference_velocity']:g}, rho = {m['rho']:g}, q = {m['dynamic_pressure']:g}; "
        f"inputs {len(m['input_labels'])}, outputs {len(m['output_labels'])}. Frequency-"
        f"response identity against Q~(i omega b/V): max relative error "
        f"{s['checks']['frequency_response_max_rel_error']:.2e}.</p>",
    ]


def _flutter_html(s: dict, outputs: dict) -> list[str]:
    """Flutter points of both methods, rigid-body modes, roots unstable at the first
    speed, the state-space error (the paper's Fig. 8 measure), divergence and figures."""
    parts = ["<h2>Flutter</h2>"]
    rows = []
    for name in ("pk", "statespace"):
        fl = s["flutter"][name]
        if fl is None:
            continue
        if not fl["flutter"]:
            rows.append([name, "none in range", None, None, None, None, None])
        for p in fl["flutter"]:
            rows.append([name, p["speed"], p["dynamic_pressure"], p["frequency_hz"], p["k"],
                         p.get("branch_name"), p.get("mechanism")])
    parts.append(_table(rows, ["method", "speed", "q", "frequency (Hz)", "k", "branch",
                               "mechanism"]))
    rigid = s["table"].get("rigid_modes") or []
    if rigid:
        pkn = (s["flutter"]["pk"] or {}).get("rigid_branches") or []
        parts.append("<p>Rigid-body modes: " + ", ".join(html.escape(r) for r in rigid)
                     + (("; p-k rigid-body branches at the first speed: "
                         + ", ".join(html.escape(b) for b in pkn)) if pkn else "")
                     + ".</p>")
    for name in ("pk", "statespace"):
        for u in (s["flutter"][name] or {}).get("unstable_at_start") or []:
            parts.append(f'<p class="bad">{name}: root {u["root"][0]:.4g}{u["root"][1]:+.4g}i '
                         f'({html.escape(u["branch"])}) is unstable at the first speed: '
                         f'{html.escape(u["cause"])}</p>')
    e = s["flutter"]["error_pct"]
    if e.get("speed_pct") is not None:
        parts.append(f"<p>State-space model vs p-k: q {e['dynamic_pressure_pct']:+.3f} %, "
                     f"speed {e['speed_pct']:+.3f} %, frequency {e['frequency_pct']:+.3f} %"
                     f" (the paper's Fig. 8 measure).</p>")
    kinds = {"static": "static", "free": "free aircraft, in the sweep",  # as flutter's
             "restrained": "restrained: rigid-body coordinates held (fixed attitude, "
                           "mean axes)"}  # DIVERGENCE_KINDS (this module reads JSON only)
    drows = [[name, d["speed"], d["dynamic_pressure"],
              kinds.get(d["kind"], d["kind"])
              + ("; outside the sweep" if d.get("in_sweep") is False else "")]
             for name in ("pk", "statespace")
             for d in (s["flutter"][name] or {}).get("divergence") or []]
    if drows:
        parts.append("<h3>Divergence</h3>" + _table(drows, ["method", "speed", "q", "kind"]))
    parts += _figures(outputs, (("figure_vg_vf", "V-g and V-f (p-k on the table)"),
                                ("figure_root_locus", "Root locus of the state-space model"),
                                ("figure_compare", "eps_t against lag states")))
    return parts


def _compare_html(c: dict) -> list[str]:
    """The method comparison: eps_t (and flutter errors) per m and method, and the
    fewest lag states that meet the targets."""
    parts = ["<h2>Method comparison</h2>"]
    fl = any(r.get("flutter_speed_pct") is not None for r in c["rows"])
    parts.append(_table([[r["m"], r["method"], r["n_lag_states"], r["eps_total"]]
                         + ([r.get("flutter_speed_pct"), r.get("flutter_frequency_pct")]
                            if fl else []) + [r["time_s"]] for r in c["rows"]],
                        ["m", "method", "lag states", "eps_t"]
                        + (["flutter speed error (%)", "frequency error (%)"] if fl else [])
                        + ["time (s)"]))
    for key, label in (("needed", f"eps_t <= {c.get('target')}"),
                       ("needed_flutter",
                        f"flutter errors within {c.get('flutter_target')} %")):
        if c.get(key):
            parts.append(f"<p>Fewest lag states for {html.escape(label)}: " + ", ".join(
                f"{html.escape(m)} {n if n is not None else 'not reached'}"
                for m, n in c[key].items()) + ".</p>")
    return parts


def _gust_html(g: dict, outputs: dict) -> list[str]:
    """The gust study: peak loads per gradient and their envelope, model against the
    table's frequency-domain solution, and the turbulence RMS values (A-bar) and N0."""
    parts = ["<h2>Gust loads</h2>",
             "<p>1 - cos gusts (CS-25.341(a)): the model's time response against the "
             "table's frequency-domain solution (error of the model's peak).</p>"]
    names = list(g["envelope"])
    parts.append(_table([[r["gradient"], r["amplitude"]]
                         + [r["peaks"][n][key] for n in names for key in ("model", "error_pct")]
                         for r in g["discrete"]],
                        ["H", "U_ds"] + [f"{n} {lab}" for n in names
                                         for lab in ("(model)", "error (%)")]))
    parts.append(_table([[n, e["model"], e["table"], e["error_pct"]]
                         for n, e in g["envelope"].items()],
                        ["envelope", "model", "table", "error (%)"]))
    if g.get("discrete_closed_loop"):
        parts.append("<p>With the control law closed (model and table alike):</p>")
        parts.append(_table([[r["gradient"], r["amplitude"]]
                             + [r["peaks"][n][key] for n in names
                                for key in ("model", "error_pct")]
                             for r in g["discrete_closed_loop"]],
                            ["H", "U_ds"] + [f"{n} {lab}" for n in names
                                             for lab in ("(model)", "error (%)")]))
    if g["continuous"]:
        parts.append("<p>von Karman turbulence: RMS per unit RMS gust velocity (A-bar) and "
                     "characteristic frequency N0.</p>")
        parts.append(_table([[n, c["rms_model"], c["rms_table"], c["rms_error_pct"],
                              c["n0_model"], c["n0_table"]]
                             for n, c in g["continuous"].items()],
                            ["output", "A-bar (model)", "A-bar (table)", "error (%)",
                             "N0 model (Hz)", "N0 table (Hz)"]))
    parts += _figures(outputs, (("figure_gust_histories", "Time histories of the first "
                                 "load output and its peak per gradient"),
                                ("figure_gust_spectra", "Spectra in von Karman turbulence")))
    return parts


def _envelope_html(e: dict, outputs: dict) -> list[str]:
    """The flutter boundary: matched-point flutter per altitude and the margin table
    against the design dive speed (CS/FAR 25.629(b)), with its figure."""
    parts = ["<h2>Flight envelope: matched-point flutter</h2>"]
    env = e.get("envelope")
    text = (f"At each pressure altitude the Mach number whose p-k flutter speed (tables "
            f"interpolated in Mach, {html.escape(str(e.get('mach_range')))}) equals the "
            f"flight speed M a(h) (standard atmosphere). ")
    if env:
        x = e.get("crossover_altitude_m")
        text += (f"Design dive speed V_D = {env['vd_keas']:g} KEAS / M_D = {env['md']:g}"
                 + (f" (M_D above {x:.0f} m)" if x is not None else "")
                 + f"; required: flutter at least {100 * env['margin']:g} % beyond V_D in "
                 f"equivalent airspeed at every altitude (CS/FAR 25.629(b)(1))"
                 + (f", limited to Mach {env['mach_limit']:g}" if env.get("mach_limit")
                    else "") + ". ")
    ok = e.get("passed")
    cls = ' class="bad"' if ok is False else ""
    parts.append(f"<p{cls}>{html.escape(text + e['message'])}.</p>")
    if e["rows"]:
        parts.append(_table([[r["altitude_m"], r["mach"], r["tas"], r["keas"],
                              r["frequency_hz"], r["vd_keas"], r["required_keas"],
                              None if r["margin"] is None else round(100 * r["margin"], 2),
                              r["status"], r["note"]] for r in e["rows"]],
                            ["altitude (m)", "Mach", "TAS", "KEAS", "frequency (Hz)",
                             "V_D (KEAS)", "required (KEAS)", "margin (%)", "status",
                             "note"]))
    else:
        parts.append(_table([[p["altitude_m"], p["mach"], p["tas"], p["keas"],
                              p["frequency_hz"], p["message"]] for p in e["points"]],
                            ["altitude (m)", "Mach", "TAS", "KEAS", "frequency (Hz)",
                             "note"]))
    parts += _figures(outputs, (("figure_flutter_boundary", "Flutter boundary against the "
                                 "V_D/M_D envelope"),))
    return parts


def _run_html(s: dict) -> list[str]:
    """Step times and package versions."""
    return [
        "<h2>Run</h2>",
        _table([[k, v] for k, v in s["times_s"].items()], ["step", "time (s)"]),
        _table([[k, v] for k, v in s["versions"].items()], ["package", "version"]),
    ]


def write_report(outdir: Path, summary: dict, outputs: dict) -> Path:
    """Write ``report.html`` in ``outdir`` and return its path.

    Parameters
    ----------
    outdir : path-like
        Existing directory to write into.
    summary : dict
        The build summary (``BuildResult.summary``, as in ``summary.json``): the keys
        ``source``, ``units``, ``table``, ``fit``, ``constraints``, ``model``,
        ``checks``, ``flutter``, ``times_s`` and ``versions`` are read; ``title``,
        ``weighting_floor``, ``compare``, ``gust`` and ``envelope`` are optional.
    outputs : dict
        Files written by the build (``BuildResult.outputs``); the PNG figures under
        ``figure_fit_curves``, ``figure_column_errors``, ``figure_vg_vf``,
        ``figure_root_locus``, ``figure_compare``, ``figure_gust_histories``,
        ``figure_gust_spectra`` and ``figure_flutter_boundary``, where present, are
        embedded.

    Returns
    -------
    Path
        ``outdir / "report.html"``.
    """
    s = summary
    parts = _source_html(s) + _fit_html(s, outputs) + _model_html(s) + _flutter_html(s, outputs)
    if s.get("compare"):
        parts += _compare_html(s["compare"])
    if s.get("gust"):
        parts += _gust_html(s["gust"], outputs)
    if s.get("envelope"):
        parts += _envelope_html(s["envelope"], outputs)
    parts += _run_html(s)
    doc = (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>msopt report</title>"
           f"<style>{_CSS}</style></head><body>{''.join(parts)}</body></html>")
    path = Path(outdir) / "report.html"
    path.write_text(doc, encoding="utf-8")
    return path
