"""Goland wing (clean): cantilever beam modes, exact-Theodorsen strip theory, outboard flap.

Sources
-------
* Goland wing data (docs/references.md): semispan 6.096 m, chord 1.8288 m (b = 0.9144 m),
  EI = 9.773e6 N m^2, GJ = 9.876e5 N m^2, mass 35.717 kg/m, I_alpha = 8.642 kg m
  about the elastic axis, elastic axis at 33 % chord, centre of gravity at 43 %
  chord, rho = 1.225 kg/m^3. Reference flutter (exact beam, exact Theodorsen strip
  theory): 136.98 m/s, 70.03 rad/s.
* Aerodynamics per strip: Theodorsen's section forces and flap coefficients
  (``problems.typical_section``), integrated over the span with the mode shapes.

Assumptions
-----------
Euler-Bernoulli bending (cubic Hermite elements) and St-Venant torsion (linear
elements), clamped at the root, 24 elements; the section's plunge h (positive down)
and pitch alpha (nose up) about the elastic axis; static unbalance
``S = m (0.43 - 0.33) c`` couples them. The lowest 6 coupled modes are kept
(bending 1, torsion 1, bending 2, bending 3, torsion 2, ...), normalised to unit
generalized mass. No tip or 3-D effects (strip theory).

Flap: trailing-edge flap over the outer 25 % of the span (y from 0.75 to 1.0 of the
semispan), hinge at 80 % chord (``c = 0.6`` semichords aft of mid-chord), as a
control column ``flap`` (rad, trailing edge down) with its hinge-moment row, and the
flap's inertia neglected (``Msc = Mcc = 0``: an aerodynamic flap; the actuator is
irreversible). No gust column: the strip hinge moment due to a sinusoidal gust has no
closed form in Theodorsen/Sears theory (the doublet-lattice variant will have one).
Units SI (m, kg, s).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.linalg import eigh

from msopt.aero import AeroData, Structure
from msopt.constraints import Constraints
from msopt.problem import Problem

from ._cache import load_cached, rebuild_main
from .typical_section import section_flap_Q

__all__ = ["PARAMS", "K_DEFAULT", "beam_modes", "load"]

PARAMS = {
    "span": 6.096, "chord": 1.8288, "EI": 9.773e6, "GJ": 9.876e5, "m": 35.717,
    "I_alpha": 8.642, "ea": 0.33, "cg": 0.43, "rho": 1.225,
    "n_el": 24, "n_modes": 6, "flap_start": 0.75, "flap_hinge": 0.8,
}
"""Goland wing (docs/references.md) and the discretisation of this model."""

K_DEFAULT = np.array([0.0, 0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0, 1.5])


def _element(Le, EI, GJ, m, S, Ia):
    """Stiffness and mass of one element, DOFs (w1, w1', th1, w2, w2', th2)."""
    K = np.zeros((6, 6))
    M = np.zeros((6, 6))
    bw = [0, 1, 3, 4]
    bt = [2, 5]
    Kb = EI / Le**3 * np.array([[12, 6 * Le, -12, 6 * Le], [6 * Le, 4 * Le**2, -6 * Le, 2 * Le**2],
                                [-12, -6 * Le, 12, -6 * Le], [6 * Le, 2 * Le**2, -6 * Le,
                                                              4 * Le**2]])
    Kt = GJ / Le * np.array([[1, -1], [-1, 1]])
    K[np.ix_(bw, bw)] = Kb
    K[np.ix_(bt, bt)] = Kt
    # consistent masses by Gauss quadrature of the shape functions
    xg, wg = np.polynomial.legendre.leggauss(6)
    for x, w in zip(xg, wg, strict=True):
        s = 0.5 * (x + 1)
        Nw, Nt = _shape(s, Le)
        wt = 0.5 * Le * w
        M[np.ix_(bw, bw)] += wt * m * np.outer(Nw, Nw)
        M[np.ix_(bt, bt)] += wt * Ia * np.outer(Nt, Nt)
        M[np.ix_(bw, bt)] += wt * S * np.outer(Nw, Nt)
        M[np.ix_(bt, bw)] += wt * S * np.outer(Nt, Nw)
    return K, M


def _shape(s, Le):
    """Hermite (bending) and linear (torsion) shape functions at s in [0, 1]."""
    Nw = np.array([1 - 3 * s**2 + 2 * s**3, Le * (s - 2 * s**2 + s**3), 3 * s**2 - 2 * s**3,
                   Le * (-(s**2) + s**3)])
    Nt = np.array([1 - s, s])
    return Nw, Nt


def assemble_beam(n_el: int, span: float, EI, GJ, m, S, Ia):
    """Stiffness and mass of a uniform bending-torsion beam: DOFs (w, w', theta) per node
    from the root (node 0) to the tip (node n_el)."""
    Le = span / n_el
    ndof = 3 * (n_el + 1)
    K = np.zeros((ndof, ndof))
    M = np.zeros((ndof, ndof))
    Ke, Me = _element(Le, EI, GJ, m, S, Ia)
    for e in range(n_el):
        idx = np.arange(3 * e, 3 * e + 6)
        K[np.ix_(idx, idx)] += Ke
        M[np.ix_(idx, idx)] += Me
    return K, M


def modes_interpolator(Phi: np.ndarray, n_el: int, span: float):
    """``modes_at(y) -> (h, alpha)`` from nodal mode shapes ``Phi`` (3 (n_el + 1), n)."""
    Le = span / n_el
    nm = Phi.shape[1]

    def modes_at(y):
        y = np.atleast_1d(np.asarray(y, dtype=float))
        e = np.minimum((y / Le).astype(int), n_el - 1)
        s = y / Le - e
        h = np.zeros((nm, y.size))
        a = np.zeros((nm, y.size))
        for q, (ee, ss) in enumerate(zip(e, s, strict=True)):
            Nw, Nt = _shape(ss, Le)
            dof = Phi[3 * ee : 3 * ee + 6]
            h[:, q] = Nw @ dof[[0, 1, 3, 4]]
            a[:, q] = Nt @ dof[[2, 5]]
        return h, a

    return modes_at


def beam_modes(params: dict = PARAMS):
    """Clamped-free bending-torsion beam: frequencies (rad/s) and modes, and a function
    returning the modal plunge and pitch at span stations.

    Returns
    -------
    omega : ndarray (n_modes,)
    modes_at : callable
        ``modes_at(y) -> (h, alpha)``, each (n_modes, len(y)).
    """
    p = params
    n = p["n_el"]
    c = p["chord"]
    S = p["m"] * (p["cg"] - p["ea"]) * c
    K, M = assemble_beam(n, p["span"], p["EI"], p["GJ"], p["m"], S, p["I_alpha"])
    ndof = K.shape[0]
    free = np.arange(3, ndof)  # clamped root
    w2, V = eigh(K[np.ix_(free, free)], M[np.ix_(free, free)])
    nm = p["n_modes"]
    Phi = np.zeros((ndof, nm))
    Phi[free] = V[:, :nm]  # unit generalized mass (eigh normalisation)
    # sign: positive tip value of the dominant motion
    for j in range(nm):
        tip = Phi[-3:, j]
        dom = tip[0] if abs(tip[0]) > abs(tip[2]) * c else tip[2]
        if dom < 0:
            Phi[:, j] *= -1
    modes_at = modes_interpolator(Phi, n, p["span"])
    return np.sqrt(w2[:nm]), modes_at


def generalized_forces(k, params: dict = PARAMS, n_gauss: int = 8) -> np.ndarray:
    """Strip-theory generalized forces: rows modes + hinge, columns modes + flap."""
    p = params
    b = p["chord"] / 2
    a = 2 * p["ea"] - 1  # elastic axis, semichords from mid-chord
    c_h = 2 * p["flap_hinge"] - 1
    _, modes_at = beam_modes(p)
    nm = p["n_modes"]
    k = np.atleast_1d(np.asarray(k, dtype=float))
    Qs = section_flap_Q(k, a=a, b=b, c=c_h)  # (n_k, 3, 3): h, alpha, beta
    L = p["span"]
    xg, wg = np.polynomial.legendre.leggauss(n_gauss)
    Q = np.zeros((k.size, nm + 1, nm + 1), dtype=complex)
    n_seg = p["n_el"]
    if not float(p["flap_start"] * n_seg).is_integer():
        raise ValueError("the flap must start on an element boundary (flap_start * n_el)")
    for e in range(n_seg):  # integrate element by element (shapes are piecewise)
        y0, y1 = e * L / n_seg, (e + 1) * L / n_seg
        y = y0 + 0.5 * (xg + 1) * (y1 - y0)
        wy = 0.5 * (y1 - y0) * wg
        h, al = modes_at(y)
        # section motion (h, alpha, beta) of each generalized coordinate: the modes,
        # then the unit flap rotation over its span
        gen = np.zeros((nm + 1, 3, y.size))
        gen[:nm, 0] = h
        gen[:nm, 1] = al
        gen[nm, 2] = y >= p["flap_start"] * L
        Q += np.einsum("q,iaq,lab,jbq->lij", wy, gen, Qs, gen)
    return Q


def load(k=K_DEFAULT, *, params: dict = PARAMS) -> Problem:
    """The Goland wing, strip theory, with the outboard flap."""
    k = np.asarray(k, dtype=float)
    Q = generalized_forces(k, params)
    nm = params["n_modes"]
    aero = AeroData(
        k=k, Q=Q, b=params["chord"] / 2, mach=0.0, n_s=nm, n_c=1, n_h=1,
        row_labels=tuple(f"mode{i + 1}" for i in range(nm)) + ("hinge",),
        col_labels=tuple(f"mode{i + 1}" for i in range(nm)) + ("flap",), units="SI",
    )
    omega, _ = beam_modes(params)
    structure = Structure(M=np.eye(nm), K=np.diag(omega**2), Msc=np.zeros((nm, 1)),
                          Mcc=np.zeros((1, 1)))
    return Problem(
        aero=aero, structure=structure, rho=params["rho"],
        velocities=np.linspace(60.0, 200.0, 57), name="goland",
        description=("Goland wing: beam modes, exact-Theodorsen strip theory, outboard flap "
                     "(docs/references.md: flutter 136.98 m/s, 70.03 rad/s)"),
        constraints=Constraints(),
    )


# ---- doublet-lattice variant ---------------------------------------------------------

DLM_GRID = {"nx": 8, "ny": 16}
"""Chordwise and spanwise panels per semispan (flap edges on panel lines)."""


def half_grid(params: dict = PARAMS, nx: int = DLM_GRID["nx"], ny: int = DLM_GRID["ny"]):
    """Panels of the right half wing (y >= 0), in panelaero's aerogrid layout.

    Panel corners 1-4 counter-clockwise from the leading-edge left corner seen from
    above; ``offset_P1``/``offset_P3`` are the ends of the quarter-chord doublet line
    (left, right), ``offset_j`` the 3/4-chord downwash point, ``offset_l`` the
    quarter-chord load point. Panel edges fall on the flap hinge and flap span ends.
    """
    c, L = params["chord"], params["span"]
    xh = params["flap_hinge"] * c
    n_fx = max(1, round(nx * (1 - params["flap_hinge"])))
    xs = np.r_[np.linspace(0.0, xh, nx - n_fx + 1), np.linspace(xh, c, n_fx + 1)[1:]]
    ys = np.linspace(0.0, L, ny + 1)
    if not float(params["flap_start"] * ny).is_integer():
        raise ValueError("flap_start * ny must be an integer (flap edge on a panel line)")
    cells = [(ys[a], ys[a + 1], xs[b], xs[b + 1]) for a in range(ny) for b in range(nx)]
    return _aerogrid(cells)


def _aerogrid(cells):
    P1, P3, pj, pl, pk, A, ch = [], [], [], [], [], [], []
    for yl, yr, xl, xr in cells:
        dx = xr - xl
        ym = 0.5 * (yl + yr)
        P1.append([xl + 0.25 * dx, yl, 0.0])
        P3.append([xl + 0.25 * dx, yr, 0.0])
        pj.append([xl + 0.75 * dx, ym, 0.0])
        pl.append([xl + 0.25 * dx, ym, 0.0])
        pk.append([xl + 0.5 * dx, ym, 0.0])
        A.append(dx * (yr - yl))
        ch.append(dx)
    n = len(A)
    return {"offset_P1": np.array(P1), "offset_P3": np.array(P3), "offset_j": np.array(pj),
            "offset_l": np.array(pl), "offset_k": np.array(pk), "A": np.array(A),
            "l": np.array(ch), "N": np.tile([0.0, 0.0, 1.0], (n, 1)), "n": n}


def mirror_xz(grid: dict) -> dict:
    """The full-span grid: ``grid`` plus its mirror image about y = 0.

    Mirroring swaps the doublet-line ends (so that every panel is still defined from
    left to right) and keeps the normals up; panelaero's own ``mirror_aerogrid_xz``
    does neither (and mixes the k and l points), which is why its ``xz_symmetry``
    option gives wrong unsteady forces.
    """
    def flip(p):
        q = np.array(p)
        q[:, 1] = -q[:, 1]
        return q

    out = {
        "offset_P1": np.vstack([grid["offset_P1"], flip(grid["offset_P3"])]),
        "offset_P3": np.vstack([grid["offset_P3"], flip(grid["offset_P1"])]),
        "N": np.vstack([grid["N"], grid["N"]]),
        "A": np.r_[grid["A"], grid["A"]], "l": np.r_[grid["l"], grid["l"]],
        "n": 2 * grid["n"],
    }
    for key in ("offset_j", "offset_l", "offset_k"):
        out[key] = np.vstack([grid[key], flip(grid[key])])
    return out


def _panel_shapes(grid, params):
    """Per generalized coordinate (modes, then flap): up-displacement at the downwash
    and load points and the nose-up slope, on the half grid."""
    _, modes_at = beam_modes(params)
    x_ea = params["ea"] * params["chord"]
    xh = params["flap_hinge"] * params["chord"]
    L = params["span"]
    out = {}
    for key in ("offset_j", "offset_l"):
        x, y = grid[key][:, 0], grid[key][:, 1]
        h, al = modes_at(np.abs(y))
        z = -(h + (x[None, :] - x_ea) * al)  # up-displacement (h down, alpha nose up)
        flap = (x > xh) & (np.abs(y) >= params["flap_start"] * L - 1e-12)
        zf = np.where(flap, -(x - xh), 0.0)
        out[key] = np.vstack([z, zf])
        if key == "offset_j":
            out["slope"] = np.vstack([al, flap.astype(float)])  # -dz/dx, nose up
    return out


def dlm_forces(k, params: dict = PARAMS, *, mach: float = 0.0, half: bool = True,
               nx: int = DLM_GRID["nx"], ny: int = DLM_GRID["ny"],
               gust: bool = False) -> np.ndarray:
    """Doublet-lattice generalized forces (panelaero), symmetric flight.

    With ``gust``, a last column for a unit vertical gust (per unit ``w``, entering as
    ``(q/V) Q_g w``): normalwash ``exp(-i k (x_j - x_0)/b)`` with ``x_0`` the leading
    edge, the phase lag of a frozen gust reaching each downwash point.

    ``half=True``: the half wing with its mirror image added by :func:`mirror_xz`, the
    forces summed over the right half; ``half=False``: the same computed on the
    explicit full-span grid with the motion given on both halves, the forces halved.
    Normalwash ``w = -(dz/dx + i (omega/U) z)`` at the 3/4-chord points, pressure
    ``Delta cp = Q_jj w``, force ``q A Delta cp`` up at the 1/4-chord points;
    generalized force ``sum F z_i``. panelaero's k is omega/U (k_red / b).
    """
    import copy

    from panelaero import DLM

    b = params["chord"] / 2
    g = half_grid(params, nx, ny)
    full = mirror_xz(g)
    sh = _panel_shapes(full, params)  # on the full grid (|y| for the mirrored half)
    n = g["n"]
    k = np.atleast_1d(np.asarray(k, dtype=float))
    n_gen = sh["slope"].shape[0]
    out = np.zeros((k.size, n_gen, n_gen + int(gust)), dtype=complex)
    xj = full["offset_j"][:, 0]
    for i, kk in enumerate(k):
        Qjj = DLM.calc_Qjj(copy.deepcopy(full), mach, kk / b)
        w = sh["slope"] - 1j * (kk / b) * sh["offset_j"]  # (n_gen, n_panels)
        if gust:
            w = np.vstack([w, np.exp(-1j * kk * xj / b)[None]])
        if half:
            Qh = Qjj[:n, :n] + Qjj[:n, n:]  # right half, its mirror image added
            cp = Qh @ w[:, :n].T  # (n, n_gen)
            F = full["A"][:n, None] * cp
            out[i] = sh["offset_l"][:, :n] @ F
        else:
            cp = Qjj @ w.T
            F = full["A"][:, None] * cp
            out[i] = 0.5 * (sh["offset_l"] @ F)
    return out


CACHE = Path(__file__).with_name("goland_dlm.npz")


def build_dlm(k=K_DEFAULT, *, params: dict = PARAMS) -> Problem:
    """Compute the doublet-lattice variant (panelaero), with the flap and a gust column."""
    from dataclasses import replace

    p = load(k, params=params)
    Q = dlm_forces(k, params, gust=True)
    d = p.aero
    aero = AeroData(k=d.k, Q=Q, b=d.b, mach=0.0, n_s=d.n_s, n_c=1, n_g=1, n_h=1,
                    row_labels=d.row_labels, col_labels=d.col_labels + ("gust",),
                    units="SI")
    return replace(p, aero=aero, name="goland_dlm",
                   description="Goland wing: beam modes, doublet lattice (panelaero) at Mach 0, "
                               "outboard flap, gust column")


def load_dlm() -> Problem:
    """The doublet-lattice variant from its cache (``python -m problems.goland --rebuild``)."""
    return load_cached(CACHE, build_dlm)


if __name__ == "__main__":  # pragma: no cover
    rebuild_main(CACHE, build_dlm)
