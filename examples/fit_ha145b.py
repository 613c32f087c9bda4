"""Minimum-state (ALS) versus Roger on the bundled HA145B table.

Prints eps_t (Eq. 30, normalized weighting) against the number of lag states for
both forms, with the paper's constraints: k = 0 (Nastran's 1e-6 point), k_f = k_g = 1.

Run: ``python examples/fit_ha145b.py`` (a few seconds).
"""

import warnings

import numpy as np

import problems
from msopt.fit import fit_als, fit_roger


def main() -> None:
    p = problems.load("ha145b")
    print(f"{'m':>3} {'MS states':>9} {'MS eps_t':>10} {'Roger states':>12} {'Roger eps_t':>11}")
    for m in (2, 3, 4, 6, 8):
        roots = -np.geomspace(0.05, 1.0, m)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # plateaus: shown in message
            ms = fit_als(p.aero, roots=roots, constraints=p.constraints, max_cycles=5000)
        rg = fit_roger(p.aero, roots=roots, constraints=p.constraints)
        print(f"{m:3d} {ms.n_lag_states:9d} {ms.eps_total:10.5f} {rg.n_lag_states:12d} "
              f"{rg.eps_total:11.5f}")


if __name__ == "__main__":
    main()
