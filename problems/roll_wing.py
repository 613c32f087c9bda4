"""Roll-control wing like the paper's AFW: roll + elastic modes, 4 surfaces, DLM at Mach 0.9.

Sources
-------
* Layout after Karpel (1990), "AFW wind-tunnel model" (docs/references.md): antisymmetric
  case, 1 rigid roll mode + 10 elastic modes, 4 control surfaces (leading and trailing
  edge, inboard and outboard), doublet lattice at Mach 0.9, the paper's 12 k values,
  a roll-rate gyro driving four third-order actuators with gains 0, 0.1, 0.1, 0 (the
  zero gains become 0.001 for physical weighting). Nominal condition of the paper's
  weights: V = 5400 in/s, q = 1.39 psi, hence rho = 2 q / V^2.
* The structure is this project's own (the AFW's is not public): a straight,
  untapered beam wing.

Assumptions
-----------
Semispan 50 in, chord 20 in (b = 10 in), elastic axis at 40 % chord, centre of gravity
at 45 % chord; EI = 2.0e6 lbf in^2, GJ = 1.5e6 lbf in^2, mass 0.01 lbf s^2/in^2 per
inch of span, I_alpha = 0.5 lbf s^2 per inch; a fuselage roll inertia of 20 lbf s^2 in
at the root. Antisymmetric boundary conditions at the root (no plunge, no twist, free
roll rotation), 30 beam elements, 11 modes (roll + 10 elastic), unit generalized mass.
Control surfaces (``SURFACES``): leading-edge surfaces rotate positive leading edge
down, trailing-edge surfaces trailing edge down, each rigidly about its hinge line;
their inertia is neglected (``Msc = Mcc = 0``). Antisymmetry in the doublet lattice:
the mirror image moves with the opposite sign (``Q_half = Q_RR - Q_RL``). Units in,
lbf, s.
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
from scipy.linalg import eigh

from msopt.aero import AeroData, Structure
from msopt.constraints import Constraints
from msopt.problem import Problem

from ._cache import load_cached, rebuild_main
from .goland import _aerogrid, assemble_beam, mirror_xz, modes_interpolator

__all__ = ["PARAMS", "K_PAPER", "SURFACES", "beam_modes", "generalized_forces", "load",
           "GAINS", "GYRO"]

K_PAPER = np.array([0.0, 0.005, 0.01, 0.05, 0.1, 0.2, 0.4, 0.6, 0.8, 1.0, 1.5, 2.0])
"""The AFW table's reduced frequencies (Karpel 1990)."""

PARAMS = {
    "span": 50.0, "chord": 20.0, "ea": 0.40, "cg": 0.45, "EI": 2.0e6, "GJ": 1.5e6,
    "m": 0.01, "I_alpha": 0.5, "I_roll": 20.0, "n_el": 30, "n_modes": 11, "mach": 0.9,
    "rho": 2 * 1.39 / 5400.0**2, "nx": 8, "ny": 20,
}

SURFACES = (
    # name, edge, hinge (fraction of chord), span from, span to (fractions of semispan)
    ("LEI", "le", 0.15, 0.40, 0.70),
    ("LEO", "le", 0.15, 0.70, 1.00),
    ("TEI", "te", 0.75, 0.40, 0.70),
    ("TEO", "te", 0.75, 0.70, 1.00),
)
"""Control surfaces: leading edge rotates nose down, trailing edge trailing-edge down."""

GAINS = np.array([[0.0], [0.1], [0.1], [0.0]])
"""Roll-rate gyro to actuator commands (rad per rad/s), the paper's 0, 0.1, 0.1, 0."""

GYRO = "roll_rate"


def beam_modes(params: dict = PARAMS):
    """Antisymmetric beam modes: frequencies (rad/s) and ``modes_at(y) -> (h, alpha)``;
    mode 0 is the rigid roll (h = y, alpha = 0 at unit roll angle, normalised)."""
    p = params
    n = p["n_el"]
    S = p["m"] * (p["cg"] - p["ea"]) * p["chord"]
    K, M = assemble_beam(n, p["span"], p["EI"], p["GJ"], p["m"], S, p["I_alpha"])
    ndof = K.shape[0]
    M[1, 1] += p["I_roll"] / 2  # half the fuselage roll inertia per semispan model
    free = np.array([1] + list(range(3, ndof)))  # w(0) = 0, theta(0) = 0, w'(0) free
    w2, V = eigh(K[np.ix_(free, free)], M[np.ix_(free, free)])
    nm = p["n_modes"]
    Phi = np.zeros((ndof, nm))
    Phi[free] = V[:, :nm]
    for j in range(nm):
        if Phi[-3, j] < 0:
            Phi[:, j] *= -1
    w2 = np.maximum(w2[:nm], 0.0)
    w2[0] = 0.0  # rigid roll (round-off)
    modes_at = modes_interpolator(Phi, n, p["span"])
    return np.sqrt(w2), modes_at, Phi[1]  # Phi[1]: root slope = roll angle per mode


def _grid(params):
    c, L = params["chord"], params["span"]
    nx, ny = params["nx"], params["ny"]
    cuts = sorted({0.0, c} | {s[2] * c for s in SURFACES})
    per = max(1, nx // (len(cuts) - 1))
    xs = np.unique(np.concatenate([np.linspace(a, b, per + 1) for a, b in
                                   zip(cuts[:-1], cuts[1:], strict=True)]))
    ys = np.linspace(0.0, L, ny + 1)
    for s in SURFACES:
        for f in (s[3], s[4]):
            if not np.isclose(ys, f * L).any():
                raise ValueError(f"surface {s[0]} edge at {f} of the span is not on a panel line")
    cells = [(ys[a], ys[a + 1], xs[b], xs[b + 1]) for a in range(ny) for b in range(xs.size - 1)]
    return _aerogrid(cells)


def _shapes(grid, params):
    """Up-displacement at the downwash / load points and the normalwash slope, per
    generalized coordinate (modes, then surfaces), on the half grid."""
    _, modes_at, _ = beam_modes(params)
    c, L = params["chord"], params["span"]
    x_ea = params["ea"] * c
    out = {}
    for key in ("offset_j", "offset_l"):
        x, y = grid[key][:, 0], grid[key][:, 1]
        h, al = modes_at(y)
        z = [-(h + (x[None, :] - x_ea) * al)]
        slope = [al]
        for _, edge, hinge, y0, y1 in SURFACES:
            on = (y >= y0 * L - 1e-9) & (y <= y1 * L + 1e-9)
            xh = hinge * c
            if edge == "te":
                sel = on & (x > xh)
                z.append(np.where(sel, -(x - xh), 0.0)[None])
                slope.append(sel[None].astype(float))
            else:
                sel = on & (x < xh)
                z.append(np.where(sel, -(xh - x), 0.0)[None])
                slope.append(-sel[None].astype(float))
        out[key] = np.vstack(z)
        if key == "offset_j":
            out["slope"] = np.vstack(slope)
    return out


def generalized_forces(k, params: dict = PARAMS) -> np.ndarray:
    """Antisymmetric doublet-lattice generalized forces (panelaero), rows modes then
    hinge moments, columns modes then surfaces."""
    from panelaero import DLM

    b = params["chord"] / 2
    g = _grid(params)
    full = mirror_xz(g)
    n = g["n"]
    sh = _shapes(g, params)
    k = np.atleast_1d(np.asarray(k, dtype=float))
    n_gen = sh["slope"].shape[0]
    out = np.zeros((k.size, n_gen, n_gen), dtype=complex)
    for i, kk in enumerate(k):
        Qjj = DLM.calc_Qjj(copy.deepcopy(full), params["mach"], kk / b)
        Qh = Qjj[:n, :n] - Qjj[:n, n:]  # the mirror image moves with the opposite sign
        w = sh["slope"] - 1j * (kk / b) * sh["offset_j"]
        F = g["A"][:, None] * (Qh @ w.T)
        out[i] = sh["offset_l"] @ F
    return out


CACHE = Path(__file__).with_name("roll_wing.npz")


def load() -> Problem:
    """The roll wing from its cache (``python -m problems.roll_wing --rebuild``)."""
    return load_cached(CACHE, build)


def build(k=K_PAPER, *, params: dict = PARAMS) -> Problem:
    """Compute the roll wing's table (panelaero) and structure."""
    k = np.asarray(k, dtype=float)
    Q = generalized_forces(k, params)
    nm = params["n_modes"]
    ns = len(SURFACES)
    omega, _, roll = beam_modes(params)
    aero = AeroData(
        k=k, Q=Q, b=params["chord"] / 2, mach=params["mach"], n_s=nm, n_c=ns, n_h=ns,
        row_labels=("roll",) + tuple(f"mode{i + 1}" for i in range(1, nm))
        + tuple(f"hinge_{s[0]}" for s in SURFACES),
        col_labels=("roll",) + tuple(f"mode{i + 1}" for i in range(1, nm))
        + tuple(s[0] for s in SURFACES),
        units="in,lbf,s",
    )
    structure = Structure(M=np.eye(nm), K=np.diag(omega**2), Msc=np.zeros((nm, ns)),
                          Mcc=np.zeros((ns, ns)))
    p = Problem(aero=aero, structure=structure, rho=params["rho"],
                velocities=np.linspace(2000.0, 14000.0, 61), name="roll_wing",
                description=("Roll-control wing (AFW-like): roll + 10 elastic antisymmetric "
                             "modes, 4 control surfaces, DLM at Mach 0.9"),
                constraints=Constraints())
    return p


def gyro_shape(params: dict = PARAMS) -> np.ndarray:
    """Roll angle per unit modal coordinate (the root slope): the gyro's ``psi``."""
    return beam_modes(params)[2]


if __name__ == "__main__":  # pragma: no cover
    rebuild_main(CACHE, build)
