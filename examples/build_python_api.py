"""What ``msopt build`` does, as a few library calls (README "Python API parity").

Run: ``python examples/build_python_api.py`` (about 5 s). The same steps, with the
problem file's checks and outputs, are ``msopt.build.load_step`` ... ``outputs_step``.
"""

import numpy as np

import msopt
from msopt import FitSpec, FlightCondition, SpeedSweep, run_fit
from msopt.ase import ase_model
from msopt.flutter import compare_flutter, pk_flutter, statespace_flutter


def main() -> None:
    p = msopt.load_problem("ha145b")  # or msopt.load_problem("file.op4", k=[...], b=...)
    # fit: ALS, then the joint NLP with free roots (the [fit] defaults, 6 roots); the
    # problem brings its recommended constraints
    fit = run_fit(p, FitSpec(n_roots=6))
    print(f"eps_t: ALS {fit.als_eps_total:.5f} -> NLP {fit.eps_total:.5f} "
          f"({fit.solver_status})")
    # state-space model at a reference speed, and its exports
    model = ase_model(fit, p.structure, FlightCondition(p.rho, 10000.0))
    print(f"model: {model.n_states} states, {model.n_lag_states} lag states")
    # model.save_mat("model.mat"); model.save_npz("model.npz"); model.to_control()
    # flutter: p-k on the table vs the state-space model, over one speed sweep
    sweep = SpeedSweep(p.rho, np.linspace(6000.0, 20000.0, 57))
    pk = pk_flutter(p.aero, p.structure, sweep=sweep, units=p.aero.units).first()
    ss = statespace_flutter(fit, p.structure, sweep=sweep).first()
    err = compare_flutter(ss, pk)
    print(f"flutter: p-k {pk.speed:.0f} in/s {pk.frequency_hz:.3f} Hz; model "
          f"{ss.speed:.0f} in/s ({err.speed_pct:+.2f} %)")


if __name__ == "__main__":
    main()
