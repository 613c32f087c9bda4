"""Figures (matplotlib, no display needed). Each function draws on the axes it is given or
on a new figure, and returns the figure; nothing here fits, solves, selects a matplotlib
backend or writes files except :func:`save`."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

__all__ = [
    "important_terms", "fit_curves", "column_errors", "vg_vf", "root_locus", "compare_chart",
    "root_study_chart", "gust_histories", "gust_spectra", "flutter_boundary", "save",
    "speed_unit",
]


def _figure(nrows, ncols, figsize, axes=None, **kw):
    """The figure and a 2-D array of axes: the caller's ``axes`` (any shape that holds
    ``nrows * ncols``), or a new figure. New figures are ``matplotlib.figure.Figure``
    objects, made without pyplot: nothing here selects a backend or keeps global state
    (a notebook shows a returned figure; :func:`save` writes one)."""
    if axes is not None:
        ax = np.asarray(axes, dtype=object).reshape(nrows, ncols)
        return ax[0, 0].figure, ax
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    return fig, np.asarray(fig.subplots(nrows, ncols, squeeze=False, **kw), dtype=object)


def important_terms(fit, n: int = 4) -> list[tuple[int, int]]:
    """``n`` important terms in different columns: each column's term with the largest
    weighted magnitude (Eq. 32), the columns ordered by it, ties (normalized weights make
    many terms 1) broken by the unweighted magnitude.

    Parameters
    ----------
    fit : FitResult
        The fit; its table ``data.Q`` and ``weights``, both (n_k, n_rows, n_cols), give
        the magnitudes (maximum over k).
    n : int, optional
        Number of terms wanted. Default 4.

    Returns
    -------
    list of (int, int)
        ``(row, column)`` indices, at most one per column, most important first;
        ``min(n, n_cols)`` of them.
    """
    Q = np.abs(fit.data.Q).max(axis=0)
    qbar = (fit.weights * np.abs(fit.data.Q)).max(axis=0)
    best = []
    for j in range(qbar.shape[1]):
        i = int(np.lexsort((-Q[:, j], -qbar[:, j]))[0])
        best.append((qbar[i, j], Q[i, j], i, j))
    best.sort(key=lambda t: (-t[0], -t[1], t[3]))
    return [(i, j) for _, _, i, j in best[:n]]


def speed_unit(units: str) -> str:
    """The speed unit of a unit system string (``"in,lbf,s"`` -> ``"in/s"``).

    Parameters
    ----------
    units : str
        Unit system as in ``AeroData.units``: ``"SI"`` (any case), or comma-separated
        length, force, time units; may be empty.

    Returns
    -------
    str
        ``"m/s"`` for SI, ``"<length>/<time>"`` (first and last entries) for a list
        of at least three units, else ``"units of the data"``.
    """
    u = (units or "").strip()
    if u.upper() == "SI":
        return "m/s"
    parts = [x.strip() for x in u.split(",")]
    if len(parts) >= 3 and parts[0] and parts[-1]:
        return f"{parts[0]}/{parts[-1]}"
    return "units of the data"


def _label_k(ax, points, labels):
    """Annotate the tabulated k of points, skipping those too close to the last one
    labelled (2.5 % of the axis span)."""
    pts = np.asarray(points)
    span = max(float(np.ptp(pts.real)), float(np.ptp(pts.imag)), 1e-300)
    last = None
    for q, lab in zip(pts, labels, strict=True):
        if last is not None and abs(q - last) < 0.025 * span:
            continue
        ax.annotate(lab, (q.real, q.imag), fontsize=7, xytext=(3, 3), textcoords="offset points")
        last = q


def fit_curves(fit, terms=None, *, axes=None):
    """Tabulated points and the fitted curve in the complex plane (the paper's Fig. 7).

    Parameters
    ----------
    fit : FitResult
        The fit; its table ``data`` gives the points, its approximation the curve
        (400 reduced frequencies from 0 to the highest tabulated one).
    terms : sequence of (int, int), optional
        ``(row, column)`` of the terms to draw (default :func:`important_terms`).
    axes : sequence of matplotlib Axes, optional
        One per term (default a new figure, two columns).

    Returns
    -------
    matplotlib.figure.Figure
    """
    terms = terms or important_terms(fit)
    d = fit.data
    kk = np.linspace(0.0, float(d.k[-1]), 400)
    Qf = fit.evaluate(kk)
    n = len(terms)
    cols = min(n, 2)
    rows = int(np.ceil(n / cols))
    if axes is not None:
        rows, cols = 1, len(terms)
    fig, axes = _figure(rows, cols, (5.5 * cols, 4.2 * rows), axes)
    for ax, (i, j) in zip(axes.ravel(), terms, strict=False):
        ax.plot(Qf[:, i, j].real, Qf[:, i, j].imag, "-", label=f"{fit.method} fit")
        ax.plot(d.Q[:, i, j].real, d.Q[:, i, j].imag, "o", label="table")
        _label_k(ax, d.Q[:, i, j], [f"{kk_:g}" for kk_ in d.k])
        ax.set_title(f"Q[{d.row_labels[i]}, {d.col_labels[j]}]")
        ax.set_xlabel("real")
        ax.set_ylabel("imaginary")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    fig.tight_layout()
    return fig


def column_errors(fit, *, ax=None):
    """eps_t per column (the paper's Fig. 6).

    Parameters
    ----------
    fit : FitResult
        The fit; its ``column_errors`` are drawn, labelled by the table's column
        labels.
    ax : matplotlib Axes, optional
        Default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    d = fit.data
    fig, axs = _figure(1, 1, (max(5.0, 0.5 * d.n_cols + 2), 3.5), None if ax is None else [ax])
    ax = axs[0, 0]
    ax.bar(range(d.n_cols), fit.column_errors)
    ax.set_xticks(range(d.n_cols), d.col_labels, rotation=45, ha="right", fontsize=8)
    ax.set_ylabel("column error (Eq. 30)")
    ax.set_title(f"{fit.method}: eps_t = {fit.eps_total:.4g}, {fit.n_lag_states} lag states")
    ax.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    return fig


def vg_vf(pk, statespace=None, *, axes=None):
    """V-g and V-f curves of the p-k analysis, with the flutter points (p-k: x, the
    state-space model's: +).

    Parameters
    ----------
    pk : FlutterResult
        From :func:`msopt.flutter.pk_flutter`: its damping and frequency per branch
        over the speed sweep, and its flutter points.
    statespace : FlutterResult, optional
        From :func:`msopt.flutter.statespace_flutter`: only its flutter points are
        drawn.
    axes : two matplotlib Axes, optional
        Damping and frequency (default a new figure).

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = _figure(2, 1, (7, 7), axes, sharex=True)
    a1, a2 = ax[0, 0], ax[1, 0]
    v = pk.velocities
    for j in range(pk.damping.shape[1]):
        g = np.where(np.isfinite(pk.damping[:, j]), pk.damping[:, j], np.nan)
        a1.plot(v, g, "-", lw=1)
        a2.plot(v, pk.frequency[:, j] / (2 * np.pi), "-", lw=1)
    for f in pk.flutter:
        a1.plot(f["speed"], 0.0, "kx", ms=10)
        a2.plot(f["speed"], f["frequency_hz"], "kx", ms=10, label="p-k flutter")
    if statespace is not None:
        for f in statespace.flutter:
            a1.plot(f["speed"], 0.0, "r+", ms=12)
            a2.plot(f["speed"], f["frequency_hz"], "r+", ms=12, label="state-space flutter")
    a1.axhline(0.0, color="k", lw=0.5)
    a1.set_ylabel("damping g")
    lo = np.nanmin(pk.damping[np.isfinite(pk.damping)]) if np.isfinite(pk.damping).any() else -1
    a1.set_ylim(max(lo, -1.0), 0.3)
    a2.set_ylabel("frequency (Hz)")
    a2.set_xlabel(f"speed ({speed_unit(pk.units)})")
    handles, labels = a2.get_legend_handles_labels()
    if handles:
        uniq = dict(zip(labels, handles, strict=True))
        a2.legend(uniq.values(), uniq.keys(), fontsize=8)
    for a in (a1, a2):
        a.grid(True, alpha=0.3)
    fig.tight_layout()
    return fig


def root_locus(ss, *, ax=None):
    """State-space eigenvalues over the sweep (the paper's Fig. 9).

    Parameters
    ----------
    ss : FlutterResult
        From :func:`msopt.flutter.statespace_flutter`: its eigenvalues (``roots``) over
        the sweep; only the oscillatory branches are drawn.
    ax : matplotlib Axes, optional
        Default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, axs = _figure(1, 1, (7, 5.5), None if ax is None else [ax])
    ax = axs[0, 0]
    r = ss.roots
    tol = (np.asarray(ss.neutral_abs_tol)[:, None] if ss.neutral_abs_tol is not None
           else 1e-9 * np.abs(r).max(initial=0.0))  # relative: the same in any time unit
    osc = (np.abs(r.imag) > tol).any(axis=0)
    for j in np.flatnonzero(osc):
        ax.plot(r[:, j].real, r[:, j].imag, "-", lw=1)
        ax.plot(r[0, j].real, r[0, j].imag, "o", ms=3, color="gray")
    for f in ss.flutter:
        ax.plot(0.0, f["frequency_rad_s"], "kx", ms=10)
    ax.axvline(0.0, color="k", lw=0.5)
    span = np.abs(r[:, osc].imag).max() if osc.any() else 1.0
    ax.set_xlim(-0.4 * span, 0.1 * span)
    ax.set_ylim(0, 1.05 * span)
    ax.set_xlabel("real (1/s)")
    ax.set_ylabel("imaginary (rad/s)")
    ax.set_title("state-space root locus (o: first point of the sweep, x: flutter)")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return fig


def compare_chart(comparison, *, axes=None):
    """eps_t against the number of lag states, per method (the paper's Fig. 1), and with
    a flutter check the state-space flutter speed error against p-k (Fig. 8).

    Parameters
    ----------
    comparison : ComparisonResult
        From :func:`msopt.compare.compare`; with flutter errors in its rows, the second
        panel is drawn.
    axes : matplotlib Axes, optional
        One, or two with a flutter check (default a new figure).

    Returns
    -------
    matplotlib.figure.Figure
    """
    flutter = any(r.get("flutter_speed_pct") is not None for r in comparison.rows)
    fig, axes = _figure(1, 2 if flutter else 1, (12 if flutter else 7, 4.5), axes)
    ax = axes[0, 0]
    methods = [mth for mth in ("roger", "als", "nlp_fixed", "nlp_free", "nlp_preserve")
               if comparison.table(mth)]
    for mth in methods:
        rows = comparison.table(mth)
        ax.semilogy([r["n_lag_states"] for r in rows], [r["eps_total"] for r in rows],
                    "o-", label=mth)
    if comparison.target:
        ax.axhline(comparison.target, color="k", ls="--", lw=0.8, label="target")
    ax.set_xlabel("aerodynamic lag states")
    ax.set_ylabel("eps_t (Eq. 30)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    if flutter:
        ax = axes[0, 1]
        for mth in methods:
            rows = [r for r in comparison.table(mth) if r.get("flutter_speed_pct") is not None]
            ax.semilogy([r["n_lag_states"] for r in rows],
                        [max(abs(r["flutter_speed_pct"]), 1e-6) for r in rows], "o-", label=mth)
        if comparison.flutter_target:
            ax.axhline(comparison.flutter_target, color="k", ls="--", lw=0.8, label="target")
        ax.set_xlabel("aerodynamic lag states")
        ax.set_ylabel("|flutter speed error| against p-k (%), floor 1e-6")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def gust_histories(study, output: str | None = None, *, axes=None):
    """Time histories of one output for each discrete gust of a gust study, the model's
    (solid) against the table's (dashed), and the peak per gradient.

    Parameters
    ----------
    study : GustStudy
        From :func:`msopt.gust.gust_study` (its rows keep the responses).
    output : str, optional
        The output (default the first).
    axes : matplotlib Axes, optional
        Two (default a new figure).

    Returns
    -------
    matplotlib.figure.Figure
    """
    rows = [r for r in study.rows if r.response is not None]
    if not rows:
        raise ValueError("the gust study keeps no time histories")
    output = output or rows[0].response.labels[0]
    i = rows[0].response.labels.index(output)
    fig, axes = _figure(1, 2, (12, 4.5), axes)
    ax = axes[0, 0]
    for n, r in enumerate(rows):
        color = f"C{n % 10}"
        ax.plot(r.response.t, r.response.outputs[:, i], color=color, lw=1.0,
                label=f"H = {r.gradient:.4g}")
        ax.plot(r.table_response.t, r.table_response.outputs[:, i], color=color, lw=1.0,
                ls="--")
    ax.set_xlabel("time")
    ax.set_ylabel(output)
    ax.set_title("model (solid) and table (dashed)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    ax = axes[0, 1]
    H = [r.gradient for r in rows]
    ax.plot(H, [r.model[output] for r in rows], "o-", label="model")
    ax.plot(H, [r.table[output] for r in rows], "s--", label="table")
    ax.set_xlabel("gust gradient H")
    ax.set_ylabel(f"peak |{output}|")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    return fig


def gust_spectra(study, *, axes=None):
    """The outputs' spectra in continuous turbulence (``|H|^2 Phi`` per unit gust
    variance), model (solid) against table (dashed), one panel per output.

    Parameters
    ----------
    study : GustStudy
        From :func:`msopt.gust.gust_study` with turbulence.
    axes : matplotlib Axes, optional
        One per output (default a new figure).

    Returns
    -------
    matplotlib.figure.Figure
    """
    mo, ta = study.turbulence.get("model"), study.turbulence.get("table")
    if mo is None or mo.psd is None:
        raise ValueError("the gust study has no turbulence spectra")
    n = len(mo.labels)
    fig, axes = _figure(1, n, (3.6 * n, 3.6), axes)
    hz = mo.omega / (2 * np.pi)
    for i, name in enumerate(mo.labels):
        ax = axes[0, i]
        ax.semilogy(hz[1:], mo.psd[1:, i], lw=1.0, label="model")
        ax.semilogy(hz[1:], ta.psd[1:, i], lw=1.0, ls="--", label="table")
        ax.set_xlabel("frequency (Hz)")
        ax.set_title(name, fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
    axes[0, 0].set_ylabel("PSD per unit gust variance")
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    return fig


def root_study_chart(study, *, axes=None):
    """A root study (:func:`msopt.roots.root_study`): eps_t against m for each spacing
    rule and for optimized roots (one start, and the best of the seeded starts with the
    range of the others as a bar), and the optimized roots' magnitudes against m
    (filled: free, open: on a bound or the minimum gap, red diamonds: coalesced or
    chained, a Jordan block where they are equal).

    Parameters
    ----------
    study : RootStudy
        From :func:`msopt.roots.root_study`.
    axes : matplotlib Axes, optional
        Two (default a new figure).

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, axes = _figure(1, 2, (12, 4.5), axes)
    ax = axes[0, 0]
    for rule in (*study.rules, "optimized"):
        rows = study.table(rule)
        if rows:
            ax.semilogy([r.m for r in rows], [r.eps_total for r in rows],
                        "o-" if rule == "optimized" else "s--", label=rule)
    multi = study.table("multistart")
    if multi:
        m = np.array([r.m for r in multi])
        best = np.array([r.eps_total for r in multi])
        hi = np.array([max(r.starts_eps) for r in multi])
        ax.errorbar(m + 0.1, best, yerr=[np.zeros_like(best), np.maximum(hi - best, 0.0)],
                    fmt="k^",
                    capsize=3, label=f"best of {study.starts} starts (bar: worst)")
    ax.set_xlabel("roots m (lag states)")
    ax.set_ylabel("eps_t (Eq. 30)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    ax = axes[0, 1]
    for r in study.table("optimized"):
        for root, act in zip(r.roots, r.root_activity or ["free"] * len(r.roots),
                             strict=True):
            if "coalesced" in act or "chained" in act:
                ax.semilogy(r.m, -root, "D", color="C3", mfc="none", ms=8)
                continue
            free = act == "free"
            ax.semilogy(r.m, -root, "o", color="C0", mfc="C0" if free else "none")
    ax.set_xlabel("roots m")
    ax.set_ylabel("|r| of the optimized roots")
    ax.set_title("filled: free; open: on a bound or the minimum gap\n"
                 "red diamonds: coalesced or chained", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    return fig


def flutter_boundary(boundary, *, mach_range=None, axes=None):
    """The flutter boundary against the design envelope: altitude against KEAS and
    against Mach number, with the V_D/M_D line and the margin line ``(1 + margin) V_D``.

    Parameters
    ----------
    boundary : FlutterBoundary
        From :func:`msopt.envelope.flutter_boundary`; a point outside the tables' Mach
        range is drawn at the end of the range (an open triangle pointing the way the
        matched point lies).
    mach_range : (float, float), optional
        The tables' Mach range, shaded on the Mach panel (default the boundary's
        ``mach_range``).
    axes : two matplotlib Axes, optional
        KEAS and Mach panels (default a new figure).

    Returns
    -------
    matplotlib.figure.Figure
    """
    from .atmosphere import airspeeds

    fig, ax = _figure(1, 2, (10, 5), axes, sharey=True)
    a1, a2 = ax[0, 0], ax[0, 1]
    pts = boundary.points
    h = np.array([p.altitude_m for p in pts])
    ok = [p for p in pts if p.success]
    km = 1e-3
    a1.plot([p.keas for p in ok], [p.altitude_m * km for p in ok], "ko-",
            label="matched-point flutter")
    a2.plot([p.mach for p in ok], [p.altitude_m * km for p in ok], "ko-",
            label="matched-point flutter")
    for p in pts:
        if p.side in ("above", "below"):
            mk = ">" if p.side == "above" else "<"
            kb = float(airspeeds(p.altitude_m, mach=p.bound_mach, geopotential=True).keas)
            a1.plot(kb, p.altitude_m * km, mk, mfc="none", mec="k", ms=9)
            a2.plot(p.bound_mach, p.altitude_m * km, mk, mfc="none", mec="k", ms=9,
                    label=f"flutter {p.side} the tables' Mach range")
    env = boundary.envelope
    lo_h, hi_h = min(0.0, float(h.min())), max(float(h.max()) * 1.05, 1000.0)
    hh = np.linspace(lo_h, hi_h, 200)
    if env is not None:
        vd, req = env.vd(hh), env.required(hh)
        a1.plot(vd.keas, hh * km, "b-", label="V_D / M_D")
        a1.plot(req.keas, hh * km, "r--", label=f"{1 + env.margin:g} V_D (required)")
        a2.plot(vd.mach, hh * km, "b-", label="V_D / M_D")
        a2.plot(req.mach, hh * km, "r--", label=f"{1 + env.margin:g} V_D (required)")
    if mach_range is None:
        mach_range = boundary.mach_range
    if mach_range is not None and mach_range[1] > mach_range[0]:
        a2.axvspan(*mach_range, color="0.9", zorder=0, label="tables' Mach range")
    a1.set_xlabel("flutter speed (KEAS)")
    a2.set_xlabel("Mach number")
    a1.set_ylabel("pressure altitude (km)")
    handles, labels = a2.get_legend_handles_labels()
    if handles:
        uniq = dict(zip(labels, handles, strict=True))
        a2.legend(uniq.values(), uniq.keys(), fontsize=8, loc="best")
    a1.legend(fontsize=8, loc="best")
    for a in (a1, a2):
        a.grid(True, alpha=0.3)
    fig.tight_layout()
    return fig


def save(fig, path: str | os.PathLike, *, dpi: int = 110) -> Path:
    """Write a figure as PNG (any figure: one of pyplot's stays open).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure, e.g. one returned by the functions of this module.
    path : str or path-like
        The file to write; matplotlib takes the format from its suffix (``.png``),
        PNG when it has none.
    dpi : int, optional
        Resolution, dots per inch. Default 110.

    Returns
    -------
    Path
        ``path`` as a :class:`~pathlib.Path`.
    """
    path = Path(path)
    fig.savefig(path, dpi=dpi)
    return path
