"""What ``msopt build`` does, as a few library calls (README "Python API parity").

Run: ``python examples/build_python_api.py`` (about 5 s).
"""

import numpy as np

import problems
from msopt.ase import FlightCondition, ase_model
from msopt.fit import fit_als, fit_nlp
from msopt.flutter import compare_flutter, pk_flutter, statespace_flutter


def main() -> None:
    p = problems.load("ha145b")  # or msopt.load_problem("file.op4", k=[...], b=...)
    # fit: ALS warm start, then the joint NLP with free roots
    als = fit_als(p.aero, lags=6, constraints=p.constraints, max_cycles=2000, rtol=1e-6)
    fit = fit_nlp(p.aero, roots=als.roots, constraints=p.constraints, free_roots=True)
    print(f"eps_t: ALS {als.eps_total:.5f} -> NLP {fit.eps_total:.5f} ({fit.solver_status})")
    # state-space model at a reference speed, and its exports
    model = ase_model(fit, p.structure, FlightCondition(p.rho, 10000.0))
    print(f"model: {model.n_states} states, {model.n_lag_states} lag states")
    # model.save_mat("model.mat"); model.save_npz("model.npz"); model.to_control()
    # flutter: p-k on the table vs the state-space model
    v = np.linspace(6000.0, 20000.0, 57)
    pk = pk_flutter(p.aero, p.structure, p.rho, v, units=p.aero.units).first()
    ss = statespace_flutter(fit, p.structure, rho=p.rho, velocities=v).first()
    err = compare_flutter(ss, pk)
    print(f"flutter: p-k {pk['speed']:.0f} in/s {pk['frequency_hz']:.3f} Hz; model "
          f"{ss['speed']:.0f} in/s ({err['speed_pct']:+.2f} %)")


if __name__ == "__main__":
    main()
