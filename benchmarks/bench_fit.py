"""Fit benchmarks (not unit tests): prints figures and ratios.

(a) ALS time per D -> E -> D cycle, 12 x 12 table, 10 k, m = 5, 10, 20
    (the paper's MicroVax: 2.5 s to 25 s per cycle; target under 5 ms at m = 20);
(b) NLP wall time with free roots, HA145B, m = 4, 6, 8 (target under 3 s each);
(c) NLP time and peak memory: synthetic 26 x 32 table (26 modes, 5 controls,
    1 gust), 8 k, m = 10 (target under 30 s); 100 x 100 table, 20 k, m = 12
    (target under 5 minutes and 4 GiB). Each (c) case runs in its own process so
    that its peak resident memory is its own.

(d) HA145B free-root NLP, m = 8, against scikit-rf's vector fitting with 3 real poles per
    column (constant and proportional terms; 30 states), the same run: time ratio
    (needs ``pip install scikit-rf``; skipped without it);
(e) free-root NLP at m = 8 and 12 on the fighter and the transport (real DLM tables):
    status, time, eps_t, without and with the variable-projection warm start;
(f) roll wing, m = 6, the problem file with physical weights (V = 5400 in/s, min_gain
    0.001) against the same with normalized weights: build times, status, flutter errors;
(g) flutter-preserving fits (every p-k crossing of the problem's sweep kept) against the
    free fit of the same m, the same run: HA145B m = 6, fighter m = 12, transport m = 8
    and 12 (targets: time ratio <= 2, eps_t ratio <= 1.15), the preserving fit both after
    the free fit (as in ``msopt compare``: it takes over the free fit's ALS warm start and
    projection, ``msopt.fit._memo``) and alone; the preserving fit's model stable at the
    first speed and its state-space flutter against p-k.
(h) free roots that coalesce: HA145B m = 4, 6, 8, fighter m = 8, 12, transport m = 8, 12
    with the defaults (the diagonal projection at min_gap, its runs of roots on the gap
    chained and continued, Ipopt in the chained basis): eps_t, status, the roots on a gap
    constraint and the coalesced or chained ones, time; targets HA145B m = 8
    eps_t <= 0.0581 and fighter m = 12 eps_t <= 0.0140, both Solve_Succeeded with fewer
    than half of the roots on a gap constraint.
Each timed fit starts with nothing remembered from an earlier one (``_memo.clear()``).

Run: ``python benchmarks/bench_fit.py [a|b|c|d|e|f|g|h ...]`` (all by default).
"""

from __future__ import annotations

import json
import resource
import subprocess
import sys
import time
import warnings

import numpy as np

from msopt.fit import _memo  # the fits' memory of warm starts (cleared between timed fits)


def synthetic(n_s, n_c, n_g, n_k, m_true, seed=0, hinge=False):
    """A table from a random stable minimum-state model with m_true roots, plus 1 % noise."""
    from msopt import AeroData
    from msopt.fit import evaluate_approximation

    rng = np.random.default_rng(seed)
    n_r = n_s + (n_c if hinge else 0)
    n_cols = n_s + n_c + n_g
    k = np.r_[0.0, np.geomspace(0.02, 2.0, n_k - 1)]
    R = -np.geomspace(0.05, 3.0, m_true)
    A0, A1, A2 = (rng.normal(size=(n_r, n_cols)) for _ in range(3))
    A2[:, n_s + n_c :] = 0.0
    D, E = rng.normal(size=(n_r, m_true)), rng.normal(size=(m_true, n_cols))
    Q = evaluate_approximation(A0, A1, A2, D, E, R, k)
    Q = Q + 0.01 * np.abs(Q).mean() * (rng.normal(size=Q.shape) + 1j * rng.normal(size=Q.shape))
    return AeroData(k=k, Q=Q, b=1.0, n_s=n_s, n_c=n_c, n_g=n_g, n_h=n_c if hinge else 0)


def bench_a():
    from msopt.fit import fit_als

    d = synthetic(12, 0, 0, 10, 24, seed=1)
    print("(a) ALS time per D -> E -> D cycle, 12 x 12 table, 10 k values")
    print(f"{'m':>4} {'cycles':>7} {'ms/cycle':>9} {'MicroVax s/cycle':>17} {'speed-up':>9}")
    paper = {5: 2.5, 10: None, 20: 25.0}
    for m in (5, 10, 20):
        n = 200
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            fit_als(d, lags=m, max_cycles=5, rtol=0.0)  # warm up
            t = time.perf_counter()
            res = fit_als(d, lags=m, max_cycles=n, rtol=0.0)
            dt = (time.perf_counter() - t) / res.nit
        ref = paper[m]
        ratio = f"{ref / dt:9.0f}" if ref else f"{'-':>9}"
        print(f"{m:4d} {res.nit:7d} {1e3 * dt:9.3f} {ref if ref else '-':>17} {ratio}")


def bench_b():
    import problems
    from msopt.fit import fit_nlp

    p = problems.load("ha145b")
    print("(b) NLP with free roots, HA145B (normalized, k0 / kf = kg = 1), one start")
    print(f"{'m':>3} {'eps_t':>9} {'status':>22} {'Ipopt it':>9} {'wall s':>7}")
    for m in (4, 6, 8):
        _memo.clear()  # a fresh fit: nothing remembered from an earlier one
        t = time.perf_counter()
        r = fit_nlp(p.aero, lags=m, constraints=p.constraints, free_roots=True)
        print(f"{m:3d} {r.eps_total:9.5f} {r.solver_status:>22} {r.nit:9d} "
              f"{time.perf_counter() - t:7.2f}")


def _one_c(case, varpro=0):
    from msopt.fit import NLPSettings, fit_nlp

    if case == "26x32":
        d, m = synthetic(26, 5, 1, 8, 16, seed=2), 10
    else:
        d, m = synthetic(100, 0, 0, 20, 24, seed=3), 12
    t = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        r = fit_nlp(d, lags=m, settings=NLPSettings(varpro_max_iter=varpro))
    wall = time.perf_counter() - t
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2  # KiB -> GiB
    print(json.dumps({"case": case, "varpro": varpro, "shape": list(d.Q.shape), "m": m,
                      "eps": r.eps_total,
                      "warm": r.warm_start_eps, "status": r.solver_status, "it": r.nit,
                      "wall_s": wall, "peak_gib": peak}))


def bench_c():
    print("(c) NLP (roots fixed at the default rule, ALS warm start), time and peak memory")
    print("    (varpro: NLPSettings(varpro_max_iter=1000), the default, refines the warm start)")
    print(f"{'case':>8} {'varpro':>6} {'n_k x rows x cols':>18} {'m':>3} {'warm eps':>9} "
          f"{'NLP eps':>9} {'status':>22} {'it':>5} {'wall s':>7} {'peak GiB':>9}")
    for case, vp in (("26x32", 0), ("26x32", 1000), ("100x100", 0), ("100x100", 1000)):
        out = subprocess.run([sys.executable, __file__, "_c", case, str(vp)],
                             capture_output=True, text=True,
                             check=True).stdout.strip().splitlines()[-1]
        r = json.loads(out)
        shape = "x".join(str(s) for s in r["shape"])
        print(f"{case:>8} {vp:6d} {shape:>18} {r['m']:3d} {r['warm']:9.5f} {r['eps']:9.5f} "
              f"{r['status']:>22} {r['it']:5d} {r['wall_s']:7.1f} {r['peak_gib']:9.2f}")


def bench_d():
    import problems
    from msopt.fit import fit_nlp

    try:
        import skrf
        from skrf.vectorFitting import VectorFitting
    except ImportError:
        print("(d) skipped: scikit-rf is not installed (pip install scikit-rf)")
        return
    p = problems.load("ha145b")
    d = p.aero
    W = 1.0 / np.maximum(np.abs(d.Q).max(axis=0), 1.0)
    f = np.maximum(d.k, 1e-9)  # vector fitting's frequency axis: k as "Hz"
    ntw = skrf.Network(frequency=skrf.Frequency.from_f(f, unit="hz"), s=np.asarray(d.Q))
    t_vf, t_ms = [], []
    for _ in range(3):
        vf = VectorFitting(ntw)
        t = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            vf.vector_fit(n_poles_real=3, n_poles_cmplx=0, fit_proportional=True)
        t_vf.append(time.perf_counter() - t)
        _memo.clear()  # each repetition a fresh fit
        t = time.perf_counter()
        r = fit_nlp(d, lags=8, constraints=p.constraints, free_roots=True)
        t_ms.append(time.perf_counter() - t)
    Qv = np.stack([[vf.get_model_response(i, j, freqs=f) for j in range(d.n_cols)]
                   for i in range(d.n_rows)]).transpose(2, 0, 1)
    eps_vf = float(np.sqrt(((np.abs(Qv - d.Q) * W) ** 2).sum()))
    tv, tm = np.median(t_vf), np.median(t_ms)
    print("(d) HA145B: msopt free-root NLP (8 lag states) against vector fitting (3 real "
          "poles x 10 columns = 30 states), medians of 3")
    print(f"    vector fitting: eps_t {eps_vf:.4f} in {1e3 * tv:.1f} ms; msopt: eps_t "
          f"{r.eps_total:.4f} ({r.solver_status}, {r.nit} Ipopt iterations) in {tm:.2f} s; "
          f"time ratio {tm / tv:.0f}")


def bench_e():
    import problems
    from msopt.fit import NLPSettings, fit_nlp

    print("(e) free-root NLP on the real DLM tables (problem constraints, one start):\n"
          "    the defaults (variable projection, 1000 steps, min_gap 0.35) and Ipopt from\n"
          "    the ALS warm start alone (varpro_max_iter=0, its default min_gap 0.5)")
    print(f"{'problem':>10} {'varpro':>6} {'gap':>5} {'m':>3} {'eps_t':>9} {'status':>28} "
          f"{'it':>5} {'wall s':>7}")
    for name in ("fighter", "transport"):
        p = problems.load(name)
        for vp in (1000, 0):
            eps = {}
            for m in (8, 12):
                _memo.clear()
                t = time.perf_counter()
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", RuntimeWarning)
                    r = fit_nlp(p.aero, lags=m, constraints=p.constraints, free_roots=True,
                                settings=NLPSettings(varpro_max_iter=vp))
                eps[m] = r.eps_total
                print(f"{name:>10} {vp:6d} {r.min_gap:5.2f} {m:3d} {r.eps_total:9.5f} "
                      f"{r.solver_status:>28} {r.nit:5d} {time.perf_counter() - t:7.1f}")
            print(f"{'':>10} {'':>6} eps_t m = 8 -> 12: {100 * (eps[12] / eps[8] - 1):+.1f} %")


def bench_f():
    import tempfile
    from pathlib import Path

    import problems
    from msopt.build import build

    text = Path(problems.__file__).with_name("roll_wing.toml").read_text()
    phys = text.replace("n_roots = 8", "n_roots = 6")
    base = phys.replace('method = "physical"', 'method = "normalized"')
    if phys == text or phys == base:  # the problem file changed: say so, do not time m = 8
        raise RuntimeError("roll_wing.toml no longer has 'n_roots = 8' and a physical "
                           "[weighting] method: update bench_f")
    print("(f) roll wing, m = 6, free roots: normalized against physical weights (build)")
    out = {}
    for label, text in (("normalized", base), ("physical", phys)):
        with tempfile.TemporaryDirectory() as tmp:
            f = Path(tmp) / "p.toml"
            f.write_text(text.replace('source = "roll_wing"',
                                      f'source = "{Path(problems.__file__).parent}/roll_wing.npz"'))
            t = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                res = build(f, out=Path(tmp) / "o")
            out[label] = time.perf_counter() - t
            s = res.summary
            e = s["flutter"]["error_pct"]
            print(f"{label:>11}: m = {res.fit.R.size}, {s['fit']['solver_status']}, "
                  f"build {out[label]:.1f} s, "
                  f"flutter speed {e['speed_pct']:+.3f} %, frequency {e['frequency_pct']:+.3f} %")
    print(f"{'':>11}  build time ratio physical / normalized: "
          f"{out['physical'] / out['normalized']:.2f}")


def bench_g():
    import problems
    from msopt.fit import PreserveFlutter, fit_nlp
    from msopt.flutter import compare_flutter, pk_flutter, statespace_flutter

    print("(g) preserve-flutter (all crossings) against free fits, free roots, one start")
    print("    keep: after the free fit of the same m (its ALS warm start and projection\n"
          "    taken over, as in msopt compare); alone: the preserving fit by itself")
    print(f"{'problem':>10} {'m':>3} {'points':>6} {'free s':>7} {'keep s':>7} {'ratio':>6} "
          f"{'alone s':>7} {'ratio':>6} {'eps free':>9} {'eps keep':>9} {'ratio':>6} "
          f"{'status':>16} {'stable':>6} {'ss-pk %':>9}")
    for name, m in (("ha145b", 6), ("fighter", 12), ("transport", 8), ("transport", 12)):
        p = problems.load(name)
        pk = pk_flutter(p.aero, p.structure, p.rho, p.velocities)
        keep = PreserveFlutter(pk).points()
        kw = dict(lags=m, constraints=p.constraints, free_roots=True)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            _memo.clear()  # the preserving fit alone, nothing remembered
            t = time.perf_counter()
            alone = fit_nlp(p.aero, **kw, extra=keep)
            t_alone = time.perf_counter() - t
            _memo.clear()
            t = time.perf_counter()
            free = fit_nlp(p.aero, **kw)
            t_free = time.perf_counter() - t
            t = time.perf_counter()  # after the free fit, as in a sweep: its warm start kept
            fit = fit_nlp(p.aero, **kw, extra=keep)
            t_keep = time.perf_counter() - t
            ss = statespace_flutter(fit, p.structure, rho=p.rho, velocities=p.velocities)
        if alone.eps_total != fit.eps_total:
            raise RuntimeError("the preserving fit depends on the fits before it")
        e = compare_flutter(ss.first(), pk.first())
        print(f"{name:>10} {m:3d} {len(keep):6d} {t_free:7.2f} {t_keep:7.2f} "
              f"{t_keep / t_free:6.2f} {t_alone:7.2f} {t_alone / t_free:6.2f} "
              f"{free.eps_total:9.5f} {fit.eps_total:9.5f} "
              f"{fit.eps_total / free.eps_total:6.3f} {fit.solver_status:>16} "
              f"{'yes' if not ss.unstable_at_start else 'no':>6} {e.speed_pct:+9.1e}")


def bench_h():
    import problems
    from msopt.fit import fit_nlp

    print("(h) free roots with the defaults: chains where the roots meet")
    print(f"{'problem':>10} {'m':>3} {'eps_t':>9} {'status':>28} {'on gap':>6} "
          f"{'chained':>7} {'wall s':>7}  roots")
    targets = {("ha145b", 8): 0.0581, ("fighter", 12): 0.0140}
    for name, ms in (("ha145b", (4, 6, 8)), ("fighter", (8, 12)), ("transport", (8, 12))):
        p = problems.load(name)
        for m in ms:
            _memo.clear()
            t = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                r = fit_nlp(p.aero, lags=m, constraints=p.constraints, free_roots=True)
            dt = time.perf_counter() - t
            on_gap = sum("gap to" in a for a in r.root_activity)
            linked = sum(("coalesced" in a or "chained" in a) for a in r.root_activity)
            print(f"{name:>10} {m:3d} {r.eps_total:9.5f} {r.solver_status:>28} {on_gap:6d} "
                  f"{linked:7d} {dt:7.2f}  {np.round(r.R, 4).tolist()}")
            if (name, m) in targets:
                ok = (r.eps_total <= targets[name, m] and r.solver_status == "Solve_Succeeded"
                      and 2 * on_gap < m)
                print(f"{'':>10} target eps_t <= {targets[name, m]}, Solve_Succeeded, fewer "
                      f"than half on a gap: {'met' if ok else 'NOT met'}")


if __name__ == "__main__":
    if len(sys.argv) > 2 and sys.argv[1] == "_c":
        _one_c(sys.argv[2], int(sys.argv[3]) if len(sys.argv) > 3 else 0)
        sys.exit(0)
    which = sys.argv[1:] or ["a", "b", "c", "d", "e", "f", "g", "h"]
    for w in which:
        {"a": bench_a, "b": bench_b, "c": bench_c, "d": bench_d, "e": bench_e,
         "f": bench_f, "g": bench_g, "h": bench_h}[w]()
        print()
