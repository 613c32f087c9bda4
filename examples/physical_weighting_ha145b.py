"""The paper's Fig. 8 on HA145B: flutter errors of the state-space model against p-k on
the table, normalized (N) vs physical (P) weighting, m = 2..10, ALS and free-root NLP.

Physical weights (Eq. 33-36; HA145B has only structural columns) at V = 9000 in/s and
the table's density: the flutter q is about twice the nominal q, as in the paper's AFW
case. Constraints: k = 0 (Nastran's 1e-6), k_f = k_g = 1.0. ALS roots:
-geomspace(0.05, 1, m); NLP: free roots from ``lags=m`` (the same roots while they
respect the minimum gap, m <= 8).

Run: ``python examples/physical_weighting_ha145b.py`` (about 2 minutes).
"""

import warnings

import numpy as np

import problems
from msopt.fit import fit_als, fit_nlp
from msopt.flutter import compare_flutter, pk_flutter, statespace_flutter
from msopt.weights import PhysicalWeighting

V_SWEEP = np.linspace(6000.0, 20000.0, 57)


def main(ms=range(2, 11)) -> list[dict]:
    p = problems.load("ha145b")
    base = pk_flutter(p.aero, p.structure, p.rho, V_SWEEP).first()
    print(f"p-k baseline: q_f = {base['dynamic_pressure']:.4f} psi, "
          f"omega_f = {base['frequency_rad_s']:.3f} rad/s")
    weights = {"N": "normalized",
               "P": PhysicalWeighting(p.structure, rho=p.rho, V=9000.0)}
    rows = []
    print(f"{'m':>3} {'fit':>4} {'w':>2} {'eps_t':>9} {'q err %':>9} {'omega err %':>11}")
    for m in ms:
        for method in ("als", "nlp"):
            for wname, w in weights.items():
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", RuntimeWarning)
                    if method == "als":
                        fit = fit_als(p.aero, roots=-np.geomspace(0.05, 1.0, m),
                                      constraints=p.constraints, weighting=w, max_cycles=3000)
                    else:
                        fit = fit_nlp(p.aero, lags=m, constraints=p.constraints,
                                      weighting=w, free_roots=True)
                ss = statespace_flutter(fit, p.structure, rho=p.rho, velocities=V_SWEEP).first()
                err = compare_flutter(ss, base)
                row = {"m": m, "method": method, "weighting": wname, "eps": fit.eps_total,
                       "q_pct": err["dynamic_pressure_pct"], "w_pct": err["frequency_pct"]}
                rows.append(row)
                q = f"{row['q_pct']:+9.3f}" if row["q_pct"] is not None else f"{'none':>9}"
                w_ = f"{row['w_pct']:+11.3f}" if row["w_pct"] is not None else f"{'none':>11}"
                print(f"{m:3d} {method:>4} {wname:>2} {fit.eps_total:9.5f} {q} {w_}", flush=True)
    return rows


if __name__ == "__main__":
    main()
