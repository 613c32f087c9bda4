"""Gust benchmark (not a unit test): prints figures and ratios.

The transport at its problem file's flight point (rho = 0.55 kg/m^3, V = 210 m/s,
altitude 7500 m), its problem file's fit (10 free roots), the CS-25.341 gusts of 10
gradients from 9 to 107 m: the wall time of the whole sweep (the model's time
integration of each gust and the table's frequency-domain solution, target under
10 s), of each part, and of von Karman turbulence; the largest model-against-table
error of the peak wing-root bending moment and of its RMS.

Run: ``python benchmarks/bench_gust.py``.
"""

from __future__ import annotations

import time
import warnings

import numpy as np

import problems
from msopt import FitSpec, FlightCondition, ase_model, run_fit
from msopt.gust import (
    design_gusts,
    discrete_gust_loads,
    model_gust_response,
    turbulence_response,
    von_karman_psd,
)


def main() -> None:
    p = problems.load("transport")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        fit = run_fit(p, FitSpec(n_roots=10))
    fc = FlightCondition(p.rho, 210.0)
    outs = list(p.loads)
    model = ase_model(fit, p.structure, fc, sensors=outs, hinge_outputs=False)
    gusts = design_gusts(np.linspace(9.0, 107.0, 10), altitude_m=7500.0,
                         density_ratio=p.rho / 1.225)
    names = [s.name for s in outs]
    t0 = time.perf_counter()
    rows = discrete_gust_loads(model, p.aero, p.structure, gusts, outs, settle=3.0,
                               dt=0.002, window=60.0)
    t_sweep = time.perf_counter() - t0
    t0 = time.perf_counter()
    for g in gusts:
        model_gust_response(model, g, settle=3.0, dt=0.002, outputs=names)
    t_model = time.perf_counter() - t0
    omega = np.linspace(0.0, p.aero.k[-1] * fc.V / p.aero.b, 3000)
    t0 = time.perf_counter()
    turb = turbulence_response(omega, von_karman_psd(omega, fc.V, 762.0),
                               model=(model, names), table=(p.aero, p.structure, fc, outs))
    t_turb = time.perf_counter() - t0
    err = max(abs(r.error_pct["wing_root_bending"]) for r in rows)
    i = names.index("wing_root_bending")
    rms = 100 * (turb["model"].rms[i] / turb["table"].rms[i] - 1)
    print(f"transport, 10 gradients, {model.n_states} states, dt 0.002 s")
    print(f"  sweep (model + table)   {t_sweep:6.2f} s   target < 10 s   "
          f"ratio {t_sweep / 10:.2f}")
    print(f"  model time integration  {t_model:6.2f} s   table share "
          f"{(t_sweep - t_model) / t_sweep:.0%}")
    print(f"  turbulence (3000 freq)  {t_turb:6.2f} s")
    print(f"  peak wing-root bending, largest model-vs-table error {err:.2f} % (target 2 %)")
    print(f"  RMS wing-root bending, model vs table {rms:+.2f} % (target 2 %)")


if __name__ == "__main__":
    main()
