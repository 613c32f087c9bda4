"""Figures (matplotlib, no display needed). Each function returns a Figure; nothing here
fits, solves or writes files except :func:`save`."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

__all__ = [
    "important_terms", "fit_curves", "column_errors", "vg_vf", "root_locus", "compare_chart",
    "save",
]


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def important_terms(fit, n: int = 4) -> list[tuple[int, int]]:
    """The ``n`` terms with the largest weighted magnitude (Eq. 32), largest first."""
    qbar = (fit.weights * np.abs(fit.data.Q)).max(axis=0)
    order = np.argsort(-qbar, axis=None, kind="stable")[:n]
    return [tuple(int(x) for x in np.unravel_index(i, qbar.shape)) for i in order]


def fit_curves(fit, terms=None):
    """Tabulated points and the fitted curve in the complex plane (the paper's Fig. 7)."""
    plt = _plt()
    terms = terms or important_terms(fit)
    d = fit.data
    kk = np.linspace(0.0, float(d.k[-1]), 400)
    Qf = fit.evaluate(kk)
    n = len(terms)
    cols = min(n, 2)
    rows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(5.5 * cols, 4.2 * rows), squeeze=False)
    for ax, (i, j) in zip(axes.ravel(), terms, strict=False):
        ax.plot(Qf[:, i, j].real, Qf[:, i, j].imag, "-", label=f"{fit.method} fit")
        ax.plot(d.Q[:, i, j].real, d.Q[:, i, j].imag, "o", label="table")
        for kk_, q in zip(d.k, d.Q[:, i, j], strict=True):
            ax.annotate(f"{kk_:g}", (q.real, q.imag), fontsize=7, xytext=(3, 3),
                        textcoords="offset points")
        ax.set_title(f"Q[{d.row_labels[i]}, {d.col_labels[j]}]")
        ax.set_xlabel("real")
        ax.set_ylabel("imaginary")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    fig.tight_layout()
    return fig


def column_errors(fit):
    """eps_t per column (the paper's Fig. 6)."""
    plt = _plt()
    d = fit.data
    fig, ax = plt.subplots(figsize=(max(5.0, 0.5 * d.n_cols + 2), 3.5))
    ax.bar(range(d.n_cols), fit.column_errors)
    ax.set_xticks(range(d.n_cols), d.col_labels, rotation=45, ha="right", fontsize=8)
    ax.set_ylabel("column error (Eq. 30)")
    ax.set_title(f"{fit.method}: eps_t = {fit.eps_total:.4g}, {fit.n_lag_states} lag states")
    ax.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    return fig


def vg_vf(pk, statespace=None):
    """V-g and V-f curves of the p-k analysis, with the flutter points."""
    plt = _plt()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 7), sharex=True)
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
            a2.plot(f["speed"], f["frequency_hz"], "r+", ms=12, label="state-space flutter")
    a1.axhline(0.0, color="k", lw=0.5)
    a1.set_ylabel("damping g")
    lo = np.nanmin(pk.damping[np.isfinite(pk.damping)]) if np.isfinite(pk.damping).any() else -1
    a1.set_ylim(max(lo, -1.0), 0.3)
    a2.set_ylabel("frequency (Hz)")
    a2.set_xlabel(f"speed ({pk.units or 'data units'})")
    handles, labels = a2.get_legend_handles_labels()
    if handles:
        uniq = dict(zip(labels, handles, strict=True))
        a2.legend(uniq.values(), uniq.keys(), fontsize=8)
    for a in (a1, a2):
        a.grid(True, alpha=0.3)
    fig.tight_layout()
    return fig


def root_locus(ss):
    """State-space eigenvalues over the sweep (the paper's Fig. 9)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 5.5))
    r = ss.roots
    osc = np.abs(r.imag).max(axis=0) > 1e-6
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


def compare_chart(comparison):
    """eps_t against the number of lag states, per method (the paper's Fig. 1), and with
    a flutter check the state-space flutter speed error against p-k (Fig. 8)."""
    plt = _plt()
    flutter = any(r.get("flutter_speed_pct") is not None for r in comparison.rows)
    fig, axes = plt.subplots(1, 2 if flutter else 1, figsize=(12 if flutter else 7, 4.5),
                             squeeze=False)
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


def save(fig, path: str | os.PathLike, *, dpi: int = 110) -> Path:
    """Write a figure as PNG and close it."""
    plt = _plt()
    path = Path(path)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
