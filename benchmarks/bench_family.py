"""Family fit benchmark (not a unit test): the transport at several Mach numbers, one fit
with shared roots and E, or shared roots alone, against independent fits of each table;
prints figures.

(a) eps_t per Mach number of the family fit (``--share E``: shared R and E; ``roots``:
    shared R, D and E per table) against independent free-root fits of each table at
    the same m (target: within 1.2 times), and the family at more roots against the
    independent fits at the fewest; lag states and times;
(b) state-space flutter of each Mach number's model (family and independent) against p-k
    on its table over the problem's density and speed sweep (target: within 0.5 %);
(c) the family's model at Mach numbers that were not fitted (0.75 and 0.85) against p-k on
    doublet-lattice tables at those Mach numbers (target: within 1 %); beside it, p-k on
    the interpolated table (MachTables.at) against the same: the table interpolation's
    own share; and the same family with each Mach number's p-k flutter points kept
    (``extra`` = one ``PreserveFlutter`` per Mach number): its eps_t and flutter;
(d) ``--roots-only``: the shared roots alone (E per table), by variable projection over
    the roots and every table's E from ALS at common initial roots (no Ipopt): eps_t
    per Mach number and time, the measurement behind offering only a shared E.

The tables: the transport's ``Problem.tables`` when cached (the problem's table is Mach
0.7), else ``--tables FILE``: an ``.npz`` with ``M`` (n,) Mach numbers and ``Q``
(n, n_k, n_rows, n_cols) tables on the transport's k (``problems.transport.K_TABLE``);
the Mach numbers 0.75 and 0.85 there are the check tables, the others are fitted. A check
table that is missing is computed (``problems.transport.generalized_forces``, about 6 s).

Run: ``python benchmarks/bench_family.py [--tables FILE] [--lags 6,8,10] [--fit-machs
0.5,0.6,0.7,0.8,0.9] [--share E,roots] [--no-preserving] [--jobs N]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

CHECK = (0.75, 0.85)


def tables_of(path, fit_machs):
    """The fitted tables (MachTables) and the check tables by Mach number."""
    from msopt.mach import MachTables
    from problems import transport

    p = transport.load()
    by = {}
    if path:
        z = np.load(path)
        by = {round(float(m), 6): q for m, q in zip(z["M"], z["Q"], strict=True)}
    elif p.tables is not None:
        by = {round(float(t.mach), 6): t.Q for t in p.tables}
    for m in (*fit_machs, *CHECK):
        if round(m, 6) not in by:
            print(f"computing the doublet-lattice table at Mach {m:g}", flush=True)
            by[round(m, 6)] = transport.generalized_forces(
                transport.K_TABLE, params={**transport.PARAMS, "mach": m})
    fit = MachTables([p.aero.replace(Q=by[round(m, 6)], mach=m) for m in fit_machs])
    check = {m: p.aero.replace(Q=by[round(m, 6)], mach=m) for m in CHECK}
    return p, fit, check


def bench_ab(p, tables, lags, jobs, share):
    from msopt.compare import FlutterCheck, compare_family

    what = "shared R and E" if share == "E" else "shared R, D and E per table"
    print(f"(a, b) transport, Mach {', '.join(f'{m:g}' for m in tables.machs)}, "
          f"m = {lags}: family ({what}) against independent free-root fits")
    t0 = time.perf_counter()
    res = compare_family(tables, lags=lags, constraints=p.constraints, jobs=jobs,
                         flutter=FlutterCheck(p.structure, p.sweep), share=share)
    print(f"  wall time {time.perf_counter() - t0:.1f} s (p-k baselines included)")
    for m in lags:
        fam = res.row(m, "family", tables.machs[0])
        t_ind = sum(res.row(m, "independent", x).time_s for x in tables.machs)
        print(f"  m = {m}: family {fam.time_s:.1f} s for every Mach number at once, "
              f"{fam.message[:60]}; independent {t_ind:.1f} s (sum); family roots "
              f"{np.round(fam.roots, 4).tolist()}")
        for x in tables.machs:
            a, f = res.row(m, "independent", x), res.row(m, "family", x)
            print(f"    Mach {x:4.2f}: eps_t independent {a.eps_total:.4f}, family "
                  f"{f.eps_total:.4f} (ratio {f.ratio:.3f}); flutter V / omega error % "
                  f"independent {a.flutter_speed_pct:+.4f} / {a.flutter_frequency_pct:+.4f}, "
                  f"family {f.flutter_speed_pct:+.4f} / {f.flutter_frequency_pct:+.4f}")
    m0 = min(lags)
    for m in lags:
        if m == m0:
            continue
        r = [res.row(m, "family", x).eps_total / res.row(m0, "independent", x).eps_total
             for x in tables.machs]
        print(f"  family m = {m} against independent m = {m0}: eps_t ratios "
              f"{np.round(r, 3).tolist()}")
    return res


def bench_c(p, tables, check, lags, indep, share, preserving):
    from msopt.family import ModelFamily
    from msopt.fit import PreserveFlutter, fit_family
    from msopt.flutter import pk_flutter, statespace_flutter

    print("(c) the family's model at Mach numbers not fitted against p-k on doublet-lattice "
          "tables there; the same with each Mach number's p-k flutter points kept "
          "(extra=PreserveFlutter per Mach number)")
    inside = {m: t for m, t in check.items() if tables.machs[0] <= m <= tables.machs[-1]}
    pk = {m: pk_flutter(t, p.structure, sweep=p.sweep).first() for m, t in inside.items()}
    for mach, ref in pk.items():
        pk_i = pk_flutter(tables.at(mach), p.structure, sweep=p.sweep).first()
        print(f"  Mach {mach:g}: p-k on the DLM table {ref.speed:.4f} m/s, "
              f"{ref.frequency_rad_s:.4f} rad/s; p-k on the interpolated table "
              f"(MachTables.at) {100 * (pk_i.speed / ref.speed - 1):+.4f} % / "
              f"{100 * (pk_i.frequency_rad_s / ref.frequency_rad_s - 1):+.4f} %")
    pks = [pk_flutter(t, p.structure, sweep=p.sweep) for t in tables]
    runs = [(f"family (share={share})", None)]
    if preserving and share == "E":
        runs.append(("preserving", [[PreserveFlutter(r)] for r in pks]))
    for m in lags:
        for name, extra in runs:
            t0 = time.perf_counter()
            fam = fit_family(tables, lags=m, constraints=p.constraints, extra=extra,
                             share=share)
            mf = ModelFamily(fam, p.structure)
            print(f"  m = {m}, {name}: fit {time.perf_counter() - t0:.1f} s, "
                  f"{fam.solver.status if fam.solver else fam.message}")
            if extra is not None:
                for f, r in zip(fam.fits, pks, strict=True):
                    ss = statespace_flutter(f, p.structure, sweep=p.sweep).first()
                    e = f.eps_total / indep.row(m, "independent", f.data.mach).eps_total
                    print(f"    Mach {f.data.mach:g}: eps_t {f.eps_total:.4f} (against "
                          f"independent {e:.3f}); flutter "
                          f"{100 * (ss.speed / r.first().speed - 1):+.2e} % / "
                          f"{100 * (ss.frequency_rad_s / r.first().frequency_rad_s - 1):+.2e}"
                          f" %")
            for mach, ref in pk.items():
                t1 = time.perf_counter()
                fa = mf.flutter_at(mach, p.rho, p.velocities)
                print(f"    Mach {mach:g} (not fitted): "
                      f"{100 * (fa.speed / ref.speed - 1):+.4f} % / "
                      f"{100 * (fa.frequency_rad_s / ref.frequency_rad_s - 1):+.4f} % "
                      f"(flutter_at {time.perf_counter() - t1:.2f} s)")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tables", help="an .npz with M (n,) and Q (n, n_k, n_rows, n_cols)")
    ap.add_argument("--lags", default="6,8,10", help="root counts (default 6,8,10)")
    ap.add_argument("--fit-machs", default="0.5,0.6,0.7,0.8,0.9",
                    help="the Mach numbers fitted (default 0.5 ... 0.9)")
    ap.add_argument("--share", default="E,roots",
                    help="what the family shares besides the roots (default E,roots)")
    ap.add_argument("--no-preserving", action="store_true",
                    help="leave out the fit that keeps every flutter point")
    ap.add_argument("--jobs", type=int, default=1,
                    help="worker processes of (a, b) (default 1: times not shared)")
    args = ap.parse_args()
    lags = [int(x) for x in args.lags.split(",")]
    fit_machs = [float(x) for x in args.fit_machs.split(",")]
    p, tables, check = tables_of(args.tables, fit_machs)
    for share in args.share.split(","):
        res = bench_ab(p, tables, lags, args.jobs, share)
        bench_c(p, tables, check, lags, res, share, not args.no_preserving)


if __name__ == "__main__":
    main()
