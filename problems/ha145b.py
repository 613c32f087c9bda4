"""HA145B: BAH jet transport wing, MSC Nastran doublet-lattice GAFs (10 modes, Mach 0).

Sources
-------
* ``ha145b.op4`` (see ``ha145b.md``): MSC Nastran test problem HA145B, OUTPUT4
  matrices KHH, MHH, QHHL, as distributed with the flutter code "flaps".
* Reduced frequencies 1e-6, 0.001, 0.05, 0.1, 0.2, 0.5, 1.0 on the semichord
  b = REFC / 2 = 65.616 in; reference density 1.1468e-7 lbf s^2/in^4.
* Reference flutter point (p-k): about 12,700 in/s at about 3.1 Hz
  (docs/references.md: an independent p-k on this file gives 12,709 in/s, 3.09 Hz).

Assumptions
-----------
All 10 modes structural, no damping matrix in the file (B = 0). Nastran's first
k = 1e-6 stands for k = 0: the problem's recommended constraints accept it as the
k = 0 point (``k0_tol = 1e-5``) and match real and imaginary parts at k = 1.0.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from msopt.constraints import Constraints
from msopt.io import read_op4

__all__ = ["load", "K", "B", "RHO", "PATH"]

PATH = Path(__file__).with_name("ha145b.op4")
K = np.array([1e-6, 0.001, 0.05, 0.1, 0.2, 0.5, 1.0])
B = 131.232 / 2
RHO = 1.1468e-7


def load():
    """The HA145B table with its structure and reference density."""
    p = read_op4(
        PATH, k=K, b=B, mach=0.0, rho=RHO, units="in,lbf,s", name="ha145b",
        velocities=np.linspace(4000.0, 24000.0, 101),
    )
    from dataclasses import replace

    return replace(
        p, description=__doc__.strip().splitlines()[0],
        constraints=Constraints(k0_tol=1e-5, kf=1.0, kg=1.0),
    )
