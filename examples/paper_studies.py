"""The paper's studies on the bundled problems: figures saved as PNG, numbers printed.

* Fig. 1 (``fighter``): eps_t vs lag states for Roger/ELS, MS-ALS with the match at
  NKF = 4 (k_f = k_g = 0.6) and at the highest k (2.5), and MS-NLP with free roots.
* Fig. 2 (``fighter``): eps_t vs D -> E -> D cycles for m = 5, 8, 12, 20 from the
  default D; a cycle that raises eps_t is reported as numerical divergence.
* Figs. 4-7 (``roll_wing``): weighted magnitudes vs k (physical weights), eps_t (Eq. 30
  with the normalization weights) for N and P fits vs m, column errors of ELS, 8N, 8P,
  and the complex-plane fit of the most aeroelastically active term for 4N, 4P, 8N.
* Fig. 8 (``roll_wing``): flutter q and omega errors, state-space model vs p-k on the
  table, N vs P, m = 2..10 (ALS); the HA145B table is examples/physical_weighting_ha145b.py.
* Fig. 9 (``roll_wing``): state-space root loci vs q at V = 5400 in/s with the gyro loop
  and actuators closed, for 8N and 4P.

Roll wing settings as in the paper: roots spaced between -0.1 and -2.4, matches at
k = 0 and k_f = k_g = 2.0; physical weights at V = 5400 in/s, q = 1.39 psi, with the
gyro and four third-order actuators (gains 0, 0.1, 0.1, 0; zeros -> 0.001 for weights).

Run: ``python examples/paper_studies.py [OUTDIR]`` (about 1 minute; PNGs in OUTDIR,
default ``paper-figures``).
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np

import problems
from msopt import Constraints
from msopt.ase import Actuator, FlightCondition, Sensor, ase_model, closed_loop
from msopt.fit import fit_als, fit_errors, fit_nlp, fit_roger
from msopt.flutter import compare_flutter, pk_flutter, statespace_flutter
from msopt.weights import PhysicalWeighting, normalized_weights, static_control_law
from problems import roll_wing


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def fig1_fig2(out: Path):
    plt = _plt()
    p = problems.load("fighter")
    d = p.aero
    roots_for = {m: -np.geomspace(0.1, 5.0, m) for m in (2, 3, 4, 5, 6, 8, 10, 12)}
    cases = {"Roger (ELS), kf=kg=0.6": [], "MS ALS, NKF=4 (kf=kg=0.6)": [],
             "MS ALS, kf=kg=2.5": [], "MS NLP free roots, kf=kg=2.5": []}
    c06, c25 = Constraints(kf=0.6, kg=0.6), Constraints(kf=2.5, kg=2.5)
    print("Fig. 1 (fighter): eps_t vs lag states")
    for m, r in roots_for.items():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            if m <= 4:
                ro = fit_roger(d, roots=r, constraints=c06)
                cases["Roger (ELS), kf=kg=0.6"].append((ro.n_lag_states, ro.eps_total))
            a4 = fit_als(d, roots=r, constraints=c06, max_cycles=2000)
            a10 = fit_als(d, roots=r, constraints=c25, max_cycles=2000)
            nl = fit_nlp(d, lags=m, constraints=c25, free_roots=True)
        cases["MS ALS, NKF=4 (kf=kg=0.6)"].append((m, a4.eps_total))
        cases["MS ALS, kf=kg=2.5"].append((m, a10.eps_total))
        cases["MS NLP free roots, kf=kg=2.5"].append((m, nl.eps_total))
        print(f"  m = {m:2d}: ALS NKF=4 {a4.eps_total:.4f}, ALS k=2.5 {a10.eps_total:.4f}, "
              f"NLP free {nl.eps_total:.4f}" + (f", Roger {ro.eps_total:.4f} "
                                                 f"({ro.n_lag_states} states)" if m <= 4 else ""))
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for name, pts in cases.items():
        x, y = zip(*pts, strict=True)
        ax.semilogy(x, y, "o-", label=name)
    ax.set_xlabel("aerodynamic lag states")
    ax.set_ylabel("eps_t (normalized, Eq. 30)")
    ax.set_title("Fig. 1: fighter, 12 modes")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "fig1_eps_vs_lag_states.png", dpi=110)
    plt.close(fig)

    print("Fig. 2 (fighter): eps_t vs D -> E -> D cycles (kf = kg = 2.5, default D)")
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for m in (5, 8, 12, 20):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            res = fit_als(d, roots=-np.geomspace(0.1, 5.0, m), constraints=c25, max_cycles=300,
                          rtol=0.0)
        h = res.history
        rises = np.flatnonzero(np.diff(h) > 1e-10 * h[:-1])
        tag = (f"eps_t rises at cycle {rises[0] + 2} (numerical divergence)" if rises.size
               else "monotone")
        print(f"  m = {m:2d}: {h[0]:.4f} -> {h[-1]:.4f} after {h.size} cycles; {tag}")
        ax.semilogy(np.arange(1, h.size + 1), h, label=f"m = {m}")
    ax.set_xlabel("D -> E -> D cycles")
    ax.set_ylabel("eps_t")
    ax.set_title("Fig. 2: fighter, ALS convergence")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "fig2_als_convergence.png", dpi=110)
    plt.close(fig)


def _roll_setup():
    p = problems.load("roll_wing")
    act = Actuator.from_poles(200.0, 150.0, 0.7)
    law = static_control_law(roll_wing.GAINS, actuators=[act] * 4, sensor_kinds=["velocity"],
                             min_gain=1e-3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # C(0) singular: pseudo-inverse
        pw = PhysicalWeighting(p.structure, rho=p.rho, V=5400.0,
                               sensors=[roll_wing.gyro_shape()], control_law=law)
        Wp = pw.weights(p.aero)
    return p, act, Wp


def fig4_to_fig9(out: Path):
    plt = _plt()
    p, act, Wp = _roll_setup()
    d = p.aero
    cons = Constraints(kf=2.0, kg=2.0)
    Wn = normalized_weights(d)
    v = np.linspace(2000.0, 14000.0, 61)
    base = pk_flutter(d, p.structure, p.rho, v).first()
    print(f"roll wing p-k baseline: q_f = {base['dynamic_pressure']:.3f} psi, "
          f"omega_f = {base['frequency_rad_s']:.2f} rad/s, k = {base['k']:.3f}")
    # Fig. 4: weighted magnitudes of the most important terms
    qbar = Wp * np.abs(d.Q)
    peak = qbar.max(axis=0)
    frac = (peak > 0.1).mean()
    top = np.argsort(-peak, axis=None)[:6]
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for t in top:
        i, j = np.unravel_index(t, peak.shape)
        ax.plot(d.k, qbar[:, i, j], "o-", label=f"({i + 1},{j + 1})")
    ax.set_xlabel("k")
    ax.set_ylabel("weighted magnitude Q_bar (Eq. 32)")
    ax.set_title(f"Fig. 4: roll wing, physical weights ({100 * frac:.1f} % of terms peak > 0.1)")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "fig4_weighted_magnitudes.png", dpi=110)
    plt.close(fig)
    print(f"Fig. 4: {100 * frac:.1f} % of the terms have a peak physical Q_bar above 0.1")

    fits = {}
    rows = []
    for m in range(2, 11):
        for name, W in (("N", "normalized"), ("P", Wp)):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                f = fit_als(d, roots=-np.geomspace(0.1, 2.4, m), constraints=cons, weighting=W,
                            max_cycles=3000)
            fits[f"{m}{name}"] = f
            ss = statespace_flutter(f, p.structure, rho=p.rho, velocities=v).first()
            e = compare_flutter(ss, base)
            eps_n = fit_errors(d, f.evaluate(d.k), Wn)["eps_total"]
            rows.append((m, name, eps_n, e["dynamic_pressure_pct"], e["frequency_pct"]))
    print("Figs. 5 and 8: m, weighting, eps_t (normalization weights), flutter q %, omega %")
    for r in rows:
        q = "none" if r[3] is None else f"{r[3]:+8.3f}"
        w = "none" if r[4] is None else f"{r[4]:+8.3f}"
        print(f"  {r[0]:2d} {r[1]}  {r[2]:8.4f}  {q}  {w}")
    for figno, col, label in ((5, 2, "eps_t with Eq. 31 weights"),
                              (8, 3, "flutter q error vs p-k (%)")):
        fig, ax = plt.subplots(figsize=(7, 4.5))
        for name in ("N", "P"):
            pts = [(r[0], r[col]) for r in rows if r[1] == name and r[col] is not None]
            x, y = zip(*pts, strict=True)
            ax.plot(x, np.abs(y) if figno == 8 else y, "o-", label=name)
        ax.set_xlabel("lag states m")
        ax.set_ylabel(label if figno == 5 else "|flutter q error| (%)")
        if figno == 8:
            ax.set_yscale("log")
        ax.set_title(f"Fig. {figno}: roll wing")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
        fig.tight_layout()
        fig.savefig(out / (f"fig{figno}_" + ("eps_vs_m.png" if figno == 5
                                               else "flutter_errors.png")), dpi=110)
        plt.close(fig)
    # Fig. 6: column errors of ELS (3 roots), 8N, 8P, with the normalization weights
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        els = fit_roger(d, roots=-np.geomspace(0.1, 2.4, 3), constraints=Constraints())
    fig, ax = plt.subplots(figsize=(8, 4))
    width = 0.27
    x = np.arange(d.n_cols)
    for off, (name, f) in zip((-width, 0, width), (("ELS (3 roots)", els), ("8N", fits["8N"]),
                                                   ("8P", fits["8P"])), strict=True):
        ce = fit_errors(d, f.evaluate(d.k), Wn)["column_errors"]
        ax.bar(x + off, ce, width, label=name)
    ax.set_xticks(x, d.col_labels, rotation=45, ha="right", fontsize=8)
    ax.set_ylabel("column error (Eq. 30, Eq. 31 weights)")
    ax.set_title("Fig. 6: roll wing column errors")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "fig6_column_errors.png", dpi=110)
    plt.close(fig)
    print(f"Fig. 6: ELS eps_t {fit_errors(d, els.evaluate(d.k), Wn)['eps_total']:.3f} "
          f"({els.n_lag_states} lag states)")
    # Fig. 7: the most active structural term, complex plane
    i, j = np.unravel_index(np.argmax(peak[: d.n_s, : d.n_s]), (d.n_s, d.n_s))
    kk = np.linspace(0.0, 2.0, 300)
    fig, ax = plt.subplots(figsize=(6, 5))
    ax.plot(d.Q[:, i, j].real, d.Q[:, i, j].imag, "ko", label="table")
    for name in ("4N", "4P", "8N"):
        q = fits[name].evaluate(kk)[:, i, j]
        ax.plot(q.real, q.imag, "-", label=name)
    ax.set_xlabel("real")
    ax.set_ylabel("imaginary")
    ax.set_title(f"Fig. 7: term ({i + 1},{j + 1})")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "fig7_term_fit.png", dpi=110)
    plt.close(fig)
    # Fig. 9: closed-loop root loci vs q at constant V
    fig, ax = plt.subplots(figsize=(7, 5.5))
    qs = np.linspace(0.5, 6.0, 45)
    for name, style in (("8N", "b."), ("4P", "r.")):
        lam = []
        for q in qs:
            model = ase_model(fits[name], p.structure, FlightCondition.from_q(q, 5400.0),
                              sensors=[Sensor("roll_rate", roll_wing.gyro_shape(),
                                              "velocity")])
            cl = closed_loop(model, act, roll_wing.GAINS)
            ev = np.linalg.eigvals(cl.A)
            lam.append(ev[(ev.imag > 1.0) & (ev.imag < 400.0)])
        pts = np.concatenate(lam)
        ax.plot(pts.real, pts.imag, style, ms=2, label=name)
    ax.axvline(0.0, color="k", lw=0.5)
    ax.set_xlim(-60, 10)
    ax.set_xlabel("real (1/s)")
    ax.set_ylabel("imaginary (rad/s)")
    ax.set_title("Fig. 9: roll wing, closed loop, q = 0.5..6 psi at V = 5400 in/s")
    ax.legend()
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "fig9_root_loci.png", dpi=110)
    plt.close(fig)
    return rows


def main(argv=None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    out = Path(argv[0] if argv else "paper-figures")
    out.mkdir(parents=True, exist_ok=True)
    fig1_fig2(out)
    fig4_to_fig9(out)
    print(f"figures written to {out}/")


if __name__ == "__main__":
    main()
