"""Aeroservoelastic state-space model from a rational approximation (Karpel 1990, Eq. 7-17).

With the approximation of Eq. 4 in the Laplace variable ``s_bar = s b / V`` and the
augmented states (Eq. 7, gust columns included)

.. math::

    x_a = (\\bar s I - R)^{-1} \\bar s \\left(E_s \\xi + E_c \\delta + E_g w / V\\right),
    \\qquad \\dot x_a = \\frac{V}{b} R x_a + E_s \\dot\\xi + E_c \\dot\\delta
        + \\frac{1}{V} E_g \\dot w \\quad \\text{(Eq. 8)},

the structural equations (Eq. 2 with Eq. 9-10) become

.. math::

    \\tilde M_s \\ddot\\xi + \\tilde B_s \\dot\\xi + \\tilde K_s \\xi - q D_s x_a
    = \\tilde K_{sc} \\delta + \\tilde B_{sc} \\dot\\delta - \\tilde M_{sc} \\ddot\\delta
      + \\tilde K_{sg} w + \\tilde B_{sg} \\dot w

with ``M~_s = M_s - (rho b^2/2) A_ss2``, ``B~_s = B_s - (rho b V/2) A_ss1``,
``K~_s = K_s - q A_ss0``, ``K~_sc = q A_sc0``, ``B~_sc = (rho b V/2) A_sc1``,
``M~_sc = M_sc - (rho b^2/2) A_sc2``, ``K~_sg = (q/V) A_sg0``, ``B~_sg = (rho b/2) A_sg1``
(``A_sg2 = 0``). States ``x = [xi, xi', x_a]``, inputs
``u = [delta, delta', delta'', w, w']`` (Eq. 11-12).

Hinge moments (Eq. 3, 13). Derivation of Eq. 14 (the OCR copy is garbled):
``T_c = K~_cs xi + B~_cs xi' - M~_cs xi'' + q D_c x_a + K~_cc delta + B~_cc delta'
- M~_cc delta'' + K~_cg w + B~_cg w'`` with ``M~_cs = M_sc^T - (rho b^2/2) A_cs2``,
``M~_cc = M_cc - (rho b^2/2) A_cc2`` and the other terms as above; replacing ``xi''``
by its row of the state equation,

.. math::

    H_c = [\\tilde K_{cs},\\ \\tilde B_{cs},\\ q D_c]
          + \\tilde M_{cs} \\tilde M_s^{-1} [\\tilde K_s,\\ \\tilde B_s,\\ -q D_s],

    J_c = [\\tilde K_{cc},\\ \\tilde B_{cc},\\ -\\tilde M_{cc},\\ \\tilde K_{cg},
           \\ \\tilde B_{cg}]
          - \\tilde M_{cs} \\tilde M_s^{-1}
            [\\tilde K_{sc},\\ \\tilde B_{sc},\\ -\\tilde M_{sc},\\ \\tilde K_{sg},
             \\ \\tilde B_{sg}].

Sensors (Eq. 15-16): ``y = Psi xi``, ``Psi xi'`` or ``Psi xi''`` (the last through the
``xi''`` rows of A and B).
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ._options import boolean
from .aero import Structure, partition
from .approximation import FitResult
from .devices import SENSOR_KINDS, Actuator, Sensor, SensorKind
from .flight import FlightCondition, SpeedSweep

# FlightCondition, SpeedSweep (msopt.flight), Sensor, SensorKind and Actuator
# (msopt.devices) are defined beside this module and importable from it
__all__ = [
    "FlightCondition", "SpeedSweep", "Sensor", "SensorKind", "SENSOR_KINDS", "ASEModel",
    "growing_roots", "write_mat",
    "Actuator", "ase_model", "closed_loop", "direct_response", "check_positive_definite",
]

def check_positive_definite(name: str, M: np.ndarray) -> None:
    """Raise ValueError unless ``M`` is symmetric positive definite.

    Parameters
    ----------
    name : str
        Name of the matrix in the error message (e.g. ``"M"``).
    M : array_like, shape (n, n)
        The matrix to check. Symmetry is tested to a relative tolerance of 1e-10
        (absolute 1e-14 times the largest entry), definiteness by a Cholesky
        factorization.

    Returns
    -------
    None

    Raises
    ------
    ValueError
        ``M`` is not symmetric, or not positive definite (the message gives its
        smallest eigenvalue).
    """
    M = np.asarray(M, dtype=float)
    if not np.allclose(M, M.T, rtol=1e-10, atol=1e-14 * np.abs(M).max()):
        raise ValueError(f"{name} must be symmetric")
    try:
        np.linalg.cholesky(M)
    except np.linalg.LinAlgError:
        w = np.linalg.eigvalsh(M)
        raise ValueError(
            f"{name} is not positive definite (smallest eigenvalue {w.min():.4g})"
        ) from None


@dataclass(frozen=True, eq=False)
class ASEModel:
    """Linear state-space model ``x' = A x + B u``, ``y = C x + D u`` with named signals.

    Made by :func:`ase_model` (Eq. 11-16); time is in the data's units (the Laplace
    variable ``s = s_bar V / b``). Below, ``n_x = 2 n_s + n_lag_states`` states,
    ``n_u = 3 n_c + 2 n_g`` inputs (``+ n_g`` gust accelerations when the fit has ``A2``
    on its gust columns, ``+ n_s`` with generalized-force inputs) and ``n_out`` outputs.

    Parameters
    ----------
    A : ndarray, shape (n_x, n_x)
        State matrix (Eq. 11).
    B : ndarray, shape (n_x, n_u)
        Input matrix (Eq. 11-12).
    C : ndarray, shape (n_out, n_x)
        Output matrix (Eq. 13-16).
    D : ndarray, shape (n_out, n_u)
        Feedthrough matrix (Eq. 13-16).
    state_labels : tuple of str
        Name of each state, in order ``xi[<mode>]``, ``xi_dot[<mode>]`` (the column
        labels of the structural modes), then ``x_a[0]``, ``x_a[1]``, ... (the lag
        states, Eq. 7).
    input_labels : tuple of str
        Name of each input, in order ``delta[<surface>]``, ``delta_dot[...]``,
        ``delta_ddot[...]``, ``w[<gust>]``, ``w_dot[...]``, ``w_ddot[...]`` (when the fit
        has ``A2`` on the gust columns: the gust term ``(rho b^2 / 2V) A_g2 w''`` of
        the gust force ``q Q_g(s_bar) w / V``) and, with generalized-force inputs,
        ``f[<mode>]``.
    output_labels : tuple of str
        Name of each output, in order ``xi[<mode>]`` (modal outputs), the sensors'
        names, then ``hinge[<row>]`` (the hinge-moment row labels).
    flight : FlightCondition
        Density and airspeed the matrices hold.
    n_s : int
        Number of structural modes.
    n_lag_states : int
        Number of aerodynamic lag states, the size of the fit's ``R`` (``n_lag`` is its
        former, deprecated name).
    n_c : int
        Number of control surfaces.
    n_g : int
        Number of gust inputs.
    fit : FitResult
        The approximation the model was built from.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    state_labels: tuple
    input_labels: tuple
    output_labels: tuple
    flight: FlightCondition
    n_s: int
    n_lag_states: int
    n_c: int
    n_g: int
    fit: FitResult = field(repr=False)

    @property
    def n_lag(self) -> int:
        """Former name of ``n_lag_states`` (deprecated)."""
        warnings.warn("ASEModel.n_lag is deprecated: use n_lag_states", DeprecationWarning,
                      stacklevel=2)
        return self.n_lag_states

    @property
    def n_states(self) -> int:
        """Number of states, ``2 n_s + n_lag_states``."""
        return self.A.shape[0]

    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of A, sorted by imaginary then real part (deterministic order)."""
        ev = np.linalg.eigvals(self.A)
        return ev[np.lexsort((ev.real, ev.imag))]

    def growing_roots(self) -> np.ndarray:
        """The eigenvalues with a positive real part (:func:`growing_roots`)."""
        return growing_roots(self.A)

    def frequency_response(self, omega) -> np.ndarray:
        """``C (i omega I - A)^-1 B + D`` at each omega, per column of ``B``.

        Parameters
        ----------
        omega : float or array_like, shape (n_omega,)
            Circular frequencies (rad per time unit of the data, e.g. rad/s).

        Returns
        -------
        ndarray, shape (n_omega, n_out, n_u), complex
            The transfer matrix from each input of ``input_labels`` (``delta``,
            ``delta'`` and ``delta''`` apart) to each output.
        """
        omega = np.atleast_1d(np.asarray(omega, dtype=float))
        n = self.n_states
        out = np.empty((omega.size, self.C.shape[0], self.B.shape[1]), dtype=complex)
        for i, w in enumerate(omega):
            out[i] = self.C @ np.linalg.solve(1j * w * np.eye(n) - self.A, self.B) + self.D
        return out

    def signal_response(self, omega) -> np.ndarray:
        """Frequency response per physical input signal, in the column layout of
        :func:`direct_response`: unit ``delta`` of each surface (with ``delta' = i omega
        delta``, ``delta'' = -omega^2 delta``), unit ``w`` of each gust (``w' = i omega w``),
        then each generalized force when the model has force inputs.

        Parameters
        ----------
        omega : float or array_like, shape (n_omega,)
            Circular frequencies (rad per time unit of the data, e.g. rad/s).

        Returns
        -------
        ndarray, shape (n_omega, n_out, n_c + n_g (+ n_s)), complex
        """
        omega = np.atleast_1d(np.asarray(omega, dtype=float))
        G = self.frequency_response(omega)
        n_c, n_g = self.n_c, self.n_g
        n_gd = sum(u.startswith("w_ddot[") for u in self.input_labels)
        n_f = G.shape[2] - 3 * n_c - 2 * n_g - n_gd
        w = omega[:, None]
        cols = [G[:, :, j] + 1j * w * G[:, :, n_c + j] - w**2 * G[:, :, 2 * n_c + j]
                for j in range(n_c)]
        g0 = 3 * n_c
        cols += [G[:, :, g0 + j] + 1j * w * G[:, :, g0 + n_g + j]
                 - (w**2 * G[:, :, g0 + 2 * n_g + j] if j < n_gd else 0.0)
                 for j in range(n_g)]
        cols += [G[:, :, g0 + 2 * n_g + n_gd + j] for j in range(n_f)]
        return np.stack(cols, axis=2) if cols else np.zeros(G.shape[:2] + (0,), complex)

    def to_control(self):
        """A python-control ``StateSpace`` with the signal names."""
        import control

        return control.ss(self.A, self.B, self.C, self.D, states=list(self.state_labels),
                          inputs=list(self.input_labels), outputs=list(self.output_labels),
                          name="ase")

    def to_scipy(self):
        """A ``scipy.signal.StateSpace`` (continuous)."""
        from scipy.signal import StateSpace

        return StateSpace(self.A, self.B, self.C, self.D)

    def arrays(self) -> dict:
        """Matrices, labels and flight condition as arrays (for .npz / .mat files)."""
        return {
            "A": self.A, "B": self.B, "C": self.C, "D": self.D,
            "state_labels": np.asarray(self.state_labels, dtype=str),
            "input_labels": np.asarray(self.input_labels, dtype=str),
            "output_labels": np.asarray(self.output_labels, dtype=str),
            "rho": np.asarray(self.flight.rho), "V": np.asarray(self.flight.V),
            "q": np.asarray(self.flight.q),
        }

    def save_npz(self, path: str | os.PathLike) -> Path:
        """Write A, B, C, D, the labels and the flight condition to ``.npz``.

        Parameters
        ----------
        path : str or os.PathLike
            The file, replaced if it exists. Give it the ``.npz`` suffix: numpy adds
            one to a name without it, and the returned path would lack it.

        Returns
        -------
        Path
            ``path`` as a :class:`~pathlib.Path`.
        """
        path = Path(path)
        np.savez_compressed(path, **self.arrays())
        return path

    def save_mat(self, path: str | os.PathLike) -> Path:
        """Write a MATLAB ``.mat`` file (A, B, C, D, state/input/output names as cell
        arrays of strings, rho, V, q).

        Parameters
        ----------
        path : str or os.PathLike
            The file, replaced if it exists.

        Returns
        -------
        Path
            ``path`` as a :class:`~pathlib.Path`.
        """
        return write_mat(path, self.arrays())


def write_mat(path: str | os.PathLike, arrays: dict) -> Path:
    """Write a model's arrays to a MATLAB ``.mat`` file, the signal names
    (``state_labels``, ``input_labels``, ``output_labels``) as cell arrays of strings.

    Parameters
    ----------
    path : str or os.PathLike
        The file, replaced if it exists.
    arrays : dict of str to array_like
        The arrays, with the three name lists.

    Returns
    -------
    Path
        ``path`` as a :class:`~pathlib.Path`.
    """
    from scipy.io import savemat

    path, arr = Path(path), dict(arrays)
    for key in ("state_labels", "input_labels", "output_labels"):
        arr[key] = np.array(list(arr[key]), dtype=object)
    savemat(path, arr)
    return path


def growing_roots(A) -> np.ndarray:
    """The eigenvalues of a state matrix whose real part is positive beyond round-off
    (``1e-9`` of the largest modulus: the rigid-body roots at zero stay neutral).

    Parameters
    ----------
    A : array_like, shape (n, n)
        A state matrix (e.g. ``ASEModel.A`` or a closed loop's).

    Returns
    -------
    ndarray, complex
        Sorted by decreasing real part; empty for a stable system.
    """
    ev = np.linalg.eigvals(np.asarray(A))
    scale = float(np.abs(ev).max()) if ev.size else 0.0
    bad = ev[ev.real > 1e-9 * max(scale, 1e-300)]
    return bad[np.argsort(-bad.real)]


def _check_fit(fit: FitResult, structure: Structure):
    if not isinstance(fit, FitResult):
        raise TypeError(f"fit must be a FitResult, got {type(fit).__name__}")
    if not isinstance(structure, Structure):
        raise TypeError(f"structure must be a Structure, got {type(structure).__name__}")
    if (np.asarray(fit.R) >= 0).any():
        bad = np.asarray(fit.R)[np.asarray(fit.R) >= 0]
        raise ValueError(f"fit has unstable (non-negative) roots {bad.tolist()}: its "
                         f"state-space model would have growing aerodynamic lags")
    d = fit.data
    if structure.n_s != d.n_s:
        raise ValueError(f"structure has {structure.n_s} modes but the fit has n_s = {d.n_s}")
    check_positive_definite("M (generalized mass)", structure.M)
    if d.n_c:
        if structure.Msc is None or structure.Msc.shape != (d.n_s, d.n_c):
            raise ValueError(
                f"the fit has {d.n_c} control columns: the structure needs Msc of shape "
                f"({d.n_s}, {d.n_c})" + ("" if structure.Msc is None else
                                        f", got {structure.Msc.shape}")
            )
        if d.n_h and (structure.Mcc is None or structure.Mcc.shape != (d.n_c, d.n_c)):
            raise ValueError(f"hinge-moment rows need Mcc of shape ({d.n_c}, {d.n_c})")


def _gust_ddot(fit: FitResult) -> int:
    """The number of ``w''`` inputs: ``n_g`` when the fit has ``A2 != 0`` on its gust
    columns (``gust_a2_zero=False``), else 0 (the paper's Eq. 11 has no ``w''``)."""
    d = fit.data
    if not d.n_g:
        return 0
    g = np.asarray(fit.A2)[:, d.partition.g]
    return d.n_g if np.abs(g).max() > 1e-12 * max(float(np.abs(fit.A2).max()), 1e-300) else 0


def _control_mass(structure: Structure, n_s: int, n_c: int) -> np.ndarray:
    """``M_sc``, shape (n_s, n_c) (an empty (n_s, 0) without control surfaces)."""
    return structure.Msc if n_c else np.zeros((n_s, 0))


def _structural_terms(fit: FitResult, structure: Structure, flight: FlightCondition):
    """``M~_s``, ``B~_s`` and ``K~_s`` of the structural equations (Eq. 9-10).

    Raises ValueError when ``M~_s`` is singular (the fit's aerodynamic mass cancels
    the structural mass).
    """
    d = fit.data
    b = d.b
    rho, V, q = flight.rho, flight.V, flight.q
    A0, A1, A2 = fit.A0, fit.A1, fit.A2
    s_ = d.partition.s
    Mt = structure.M - 0.5 * rho * b**2 * A2[s_, s_]
    d = np.sqrt(np.diag(structure.M))  # M is positive definite
    cond = np.linalg.cond(Mt / np.outer(d, d))  # in mass-normalized coordinates: the same
    if cond > 1e12:  # in any units and for any scaling of the modes
        raise ValueError(
            f"M~ = M - (rho b^2/2) A2_ss (Eq. 10) is singular at rho = {rho:g} (condition "
            f"{cond:.3g}, mass-normalized): the fit's aerodynamic mass cancels the "
            f"structural mass"
        )
    Bt = structure.B - 0.5 * rho * b * V * A1[s_, s_]
    Kt = structure.K - q * A0[s_, s_]
    return Mt, Bt, Kt


def _input_forces(fit: FitResult, structure: Structure, flight: FlightCondition,
                  force_inputs: bool) -> np.ndarray:
    """The input matrix of the structural equations, ``[K~_sc, B~_sc, -M~_sc, K~_sg,
    B~_sg]`` (columns ``delta, delta', delta'', w, w'``), ``M~_sg`` for ``w''`` when
    the gust columns have ``A2`` (:func:`_gust_ddot`), then ``I`` for the generalized
    forces when ``force_inputs``."""
    d = fit.data
    b = d.b
    rho, V, q = flight.rho, flight.V, flight.q
    A0, A1, A2 = fit.A0, fit.A1, fit.A2
    part = d.partition
    s_, c_, g_ = part.s, part.c, part.g
    Msc = _control_mass(structure, d.n_s, d.n_c)
    F_in = np.hstack([
        q * A0[s_, c_], 0.5 * rho * b * V * A1[s_, c_],
        -(Msc - 0.5 * rho * b**2 * A2[s_, c_]),
        (q / V) * A0[s_, g_], 0.5 * rho * b * A1[s_, g_],
    ])
    if _gust_ddot(fit):  # q A2 (b/V)^2 w'' / V
        F_in = np.hstack([F_in, 0.5 * rho * b**2 / V * A2[s_, g_]])
    if force_inputs:
        F_in = np.hstack([F_in, np.eye(d.n_s)])
    return F_in


def _state_equation(fit: FitResult, structure: Structure, flight: FlightCondition,
                    force_inputs: bool) -> tuple[np.ndarray, np.ndarray]:
    """``A`` and ``B`` of ``x' = A x + B u`` (Eq. 11-12) for the states
    ``[xi, xi', x_a]`` and the inputs ``[delta, delta', delta'', w, w' (, f)]``."""
    d = fit.data
    n_s, n_c, n_g = d.n_s, d.n_c, d.n_g
    V = flight.V
    q = flight.q
    Dm, Em, R = fit.D, fit.E, np.asarray(fit.R)
    m = R.size
    s_, c_, g_ = d.partition.s, d.partition.c, d.partition.g
    Mt, Bt, Kt = _structural_terms(fit, structure, flight)
    Ds, Es = Dm[s_], Em[:, s_]
    # input matrices of the structural equation, columns [delta, delta', delta'', w, w']
    F_in = _input_forces(fit, structure, flight, force_inputs)
    n_u = 3 * n_c + 2 * n_g + _gust_ddot(fit) + (n_s if force_inputs else 0)
    Minv = np.linalg.inv(Mt)
    n_x = 2 * n_s + m
    A = np.zeros((n_x, n_x))
    A[:n_s, n_s : 2 * n_s] = np.eye(n_s)
    A[n_s : 2 * n_s, :n_s] = -Minv @ Kt
    A[n_s : 2 * n_s, n_s : 2 * n_s] = -Minv @ Bt
    A[n_s : 2 * n_s, 2 * n_s :] = q * Minv @ Ds
    A[2 * n_s :, n_s : 2 * n_s] = Es
    A[2 * n_s :, 2 * n_s :] = (V / d.b) * fit.lag_matrix()  # bidiagonal where chained
    B = np.zeros((n_x, n_u))
    B[n_s : 2 * n_s] = Minv @ F_in
    # lag-state inputs: E_c delta', E_g w' / V
    B[2 * n_s :, n_c : 2 * n_c] = Em[:, c_]
    B[2 * n_s :, 3 * n_c + n_g : 3 * n_c + 2 * n_g] = Em[:, g_] / V
    return A, B


def _sensor_outputs(fit: FitResult, A: np.ndarray, B: np.ndarray, sensors,
                    modal_outputs: bool) -> tuple[list, list, list]:
    """The output rows of C and D and their labels: ``xi`` (``modal_outputs``), then
    the sensors (Eq. 15-16; accelerations through the ``xi''`` rows of A and B)."""
    d = fit.data
    n_s = d.n_s
    n_x, n_u = B.shape
    m = np.asarray(fit.R).size
    xi_dd_C = A[n_s : 2 * n_s]
    xi_dd_D = B[n_s : 2 * n_s]
    rows_C, rows_D, out_labels = [], [], []
    if modal_outputs:
        for i in range(n_s):
            c = np.zeros(n_x)
            c[i] = 1.0
            rows_C.append(c)
            rows_D.append(np.zeros(n_u))
            out_labels.append(f"xi[{d.col_labels[i]}]")
    for sen in sensors:
        if sen.psi.size != n_s:
            raise ValueError(f"sensor {sen.name!r}: psi has {sen.psi.size} entries, the model "
                             f"has {n_s} modes")
        if sen.kind == "displacement":
            c, dd = np.r_[sen.psi, np.zeros(n_s + m)], np.zeros(n_u)
        elif sen.kind == "velocity":
            c, dd = np.r_[np.zeros(n_s), sen.psi, np.zeros(m)], np.zeros(n_u)
        else:
            c, dd = sen.psi @ xi_dd_C, sen.psi @ xi_dd_D
        rows_C.append(c)
        rows_D.append(dd)
        out_labels.append(sen.name)
    return rows_C, rows_D, out_labels


def _hinge_outputs(fit: FitResult, structure: Structure, flight: FlightCondition,
                   A: np.ndarray, B: np.ndarray,
                   force_inputs: bool) -> tuple[np.ndarray, np.ndarray, list]:
    """The hinge-moment output rows ``H_c`` and ``J_c`` (Eq. 13-14) and their labels."""
    d = fit.data
    n_s, n_c, n_h = d.n_s, d.n_c, d.n_h
    b = d.b
    rho, V, q = flight.rho, flight.V, flight.q
    A0, A1, A2, Dm = fit.A0, fit.A1, fit.A2, fit.D
    part = d.partition
    s_, c_, g_, h_ = part.s, part.c, part.g, part.h
    Msc = _control_mass(structure, n_s, n_c)
    xi_dd_C = A[n_s : 2 * n_s]
    xi_dd_D = B[n_s : 2 * n_s]
    Mcs_t = Msc.T - 0.5 * rho * b**2 * A2[h_, s_]
    Mcc_t = structure.Mcc - 0.5 * rho * b**2 * A2[h_, c_]
    Hc = np.hstack([q * A0[h_, s_], 0.5 * rho * b * V * A1[h_, s_], q * Dm[h_]])
    Hc = Hc - Mcs_t @ xi_dd_C
    Jc = np.hstack([
        q * A0[h_, c_], 0.5 * rho * b * V * A1[h_, c_], -Mcc_t,
        (q / V) * A0[h_, g_], 0.5 * rho * b * A1[h_, g_],
        0.5 * rho * b**2 / V * A2[h_, g_][:, :_gust_ddot(fit)],
        np.zeros((n_h, n_s if force_inputs else 0)),
    ]) - Mcs_t @ xi_dd_D
    labels = [f"hinge[{d.row_labels[n_s + i]}]" for i in range(n_h)]
    return Hc, Jc, labels


def _signal_labels(fit: FitResult, m: int, force_inputs: bool) -> tuple[list, list]:
    """The state and input labels of :func:`ase_model` (Eq. 11-12)."""
    d = fit.data
    n_s, n_c, n_g = d.n_s, d.n_c, d.n_g
    cl = d.col_labels
    states = (
        [f"xi[{cl[i]}]" for i in range(n_s)] + [f"xi_dot[{cl[i]}]" for i in range(n_s)]
        + [f"x_a[{p}]" for p in range(m)]
    )
    inputs = (
        [f"delta[{cl[j]}]" for j in range(n_s, n_s + n_c)]
        + [f"delta_dot[{cl[j]}]" for j in range(n_s, n_s + n_c)]
        + [f"delta_ddot[{cl[j]}]" for j in range(n_s, n_s + n_c)]
        + [f"w[{cl[j]}]" for j in range(n_s + n_c, n_s + n_c + n_g)]
        + [f"w_dot[{cl[j]}]" for j in range(n_s + n_c, n_s + n_c + n_g)]
        + [f"w_ddot[{cl[j]}]" for j in range(n_s + n_c, n_s + n_c + _gust_ddot(fit))]
        + ([f"f[{cl[i]}]" for i in range(n_s)] if force_inputs else [])
    )
    return states, inputs


def ase_model(
    fit: FitResult,
    structure: Structure,
    flight: FlightCondition,
    *,
    sensors=(),
    hinge_outputs: bool = True,
    modal_outputs: bool = False,
    force_inputs: bool = False,
) -> ASEModel:
    """Open-loop ASE model, Eq. 7-16.

    Parameters
    ----------
    fit : FitResult
        Any minimum-state, NLP or Roger fit (Roger's has ``m * min(n_rows, n_cols)``
        lag states).
    structure : Structure
        ``M, B, K`` and, with control surfaces, ``Msc`` (and ``Mcc`` for hinge rows).
    flight : FlightCondition
    sensors : sequence of Sensor
    hinge_outputs : bool
        Output the hinge moments (Eq. 13-14) when the fit has hinge rows.
    modal_outputs : bool
        Also output the generalized coordinates ``xi``.
    force_inputs : bool
        Add generalized-force inputs ``f`` (n_s, last), entering as ``M~ xi'' + ... = f``.

    Returns
    -------
    ASEModel

    Raises
    ------
    ValueError
        Unstable roots, mismatched sizes, a mass matrix that is not positive definite.
    """
    _check_fit(fit, structure)
    if not isinstance(flight, FlightCondition):
        raise TypeError(f"flight must be a FlightCondition, got {type(flight).__name__}")
    for name, v in (("hinge_outputs", hinge_outputs), ("modal_outputs", modal_outputs),
                    ("force_inputs", force_inputs)):
        boolean(name, v)
    sensors = list(sensors)
    bad = [type(x).__name__ for x in sensors if not isinstance(x, Sensor)]
    if bad:
        raise TypeError(f"sensors must be msopt.devices.Sensor rows, got {bad[0]}")
    d = fit.data
    A, B = _state_equation(fit, structure, flight, force_inputs)
    n_x, n_u = B.shape
    m = np.asarray(fit.R).size
    rows_C, rows_D, out_labels = _sensor_outputs(fit, A, B, sensors, modal_outputs)
    if hinge_outputs and d.n_h:
        Hc, Jc, hinge_labels = _hinge_outputs(fit, structure, flight, A, B, force_inputs)
        for i in range(d.n_h):
            rows_C.append(Hc[i])
            rows_D.append(Jc[i])
        out_labels += hinge_labels
    C = np.array(rows_C).reshape(len(rows_C), n_x)
    Dmat = np.array(rows_D).reshape(len(rows_D), n_u)
    states, inputs = _signal_labels(fit, m, force_inputs)
    return ASEModel(A=A, B=B, C=C, D=Dmat, state_labels=tuple(states),
                    input_labels=tuple(inputs), output_labels=tuple(out_labels), flight=flight,
                    n_s=d.n_s, n_lag_states=m, n_c=d.n_c, n_g=d.n_g, fit=fit)


def direct_response(Qfun, structure: Structure, flight: FlightCondition, omega, *, b: float,
                    n_s: int, n_c: int, n_g: int, n_h: int, sensors=(),
                    hinge_outputs: bool = True, modal_outputs: bool = False,
                    force_inputs: bool = False) -> np.ndarray:
    """Frequency response built directly from ``Q(ik)``, ``k = omega b / V``, in the
    input layout of :func:`ase_model` (per unit ``delta`` with ``delta' = i omega delta``,
    ``delta'' = -omega^2 delta``, and per unit ``w`` with ``w' = i omega w``).

    Parameters
    ----------
    Qfun : callable
        ``Qfun(k)`` returns the complex force coefficients at the reduced frequency
        ``k``, an array of shape (n_rows, n_cols) laid out as :class:`~msopt.aero.AeroData`
        (rows ``n_s + n_h``, columns ``n_s + n_c + n_g``), e.g. the tabulated ``Q`` or
        a fit evaluated at ``s_bar = i k``.
    structure : Structure
        ``M, B, K`` and, with control surfaces, ``Msc`` (and ``Mcc`` for hinge rows).
    flight : FlightCondition
        Air density and true airspeed: ``V`` and ``q``.
    omega : array_like, shape (n_omega,)
        Circular frequencies (a scalar is taken as one frequency).
    b : float
        Reference semichord, for ``k = omega b / V``.
    n_s, n_c, n_g, n_h : int
        Number of structural, control-surface and gust columns and of hinge-moment
        rows of ``Qfun(k)``.
    sensors : sequence of Sensor
        Each adds one output, ``psi . xi`` times 1, ``i omega`` or ``-omega^2``
        according to its kind.
    hinge_outputs : bool
        Output the hinge moments (Eq. 13) when ``n_h > 0``.
    modal_outputs : bool
        Also output the generalized coordinates ``xi`` (n_s outputs, first).
    force_inputs : bool
        Add generalized-force inputs ``f`` (n_s columns, last).

    Returns
    -------
    ndarray, shape (n_omega, n_out, n_c + n_g (+ n_s))
        Columns: each control surface, each gust, then (``force_inputs``) each
        generalized force. Outputs in the order of :func:`ase_model`: ``xi``
        (``modal_outputs``), the sensors, then the hinge moments.
    """
    V, q = flight.V, flight.q
    omega = np.atleast_1d(np.asarray(omega, dtype=float))
    part = partition(n_s, n_c, n_g, n_h)
    s_, c_, g_, h_ = part.s, part.c, part.g, part.h
    Msc = structure.Msc if n_c else np.zeros((n_s, 0))
    out = []
    for w in omega:
        Q = Qfun(w * b / V)
        Cm = -(w**2) * structure.M + 1j * w * structure.B + structure.K - q * Q[s_, s_]
        rhs = np.hstack([q * Q[s_, c_] + w**2 * Msc, (q / V) * Q[s_, g_]]
                        + ([np.eye(n_s)] if force_inputs else []))
        xi = np.linalg.solve(Cm, rhs)
        rows = []
        if modal_outputs:
            rows.append(xi)
        for sen in sensors:
            fac = {"displacement": 1.0, "velocity": 1j * w, "acceleration": -(w**2)}[sen.kind]
            rows.append(fac * (sen.psi @ xi)[None, :])
        if hinge_outputs and n_h:
            T = (q * Q[h_, s_] + w**2 * Msc.T) @ xi
            T[:, :n_c] += q * Q[h_, c_] + w**2 * structure.Mcc
            T[:, n_c : n_c + n_g] += (q / V) * Q[h_, g_]
            rows.append(T)
        out.append(np.vstack(rows) if rows else np.zeros((0, rhs.shape[1])))
    return np.array(out)


def closed_loop(model: ASEModel, actuators, controller, *, hinge_feedback=None):
    """Close the ASE loop (Eq. 17) with python-control's named-signal interconnection.

    Parameters
    ----------
    model : ASEModel
        With control surfaces; its sensor outputs feed the controller.
    actuators : Actuator or sequence of Actuator
        One per control surface (or one for all).
    controller : array_like or control LTI system
        From the sensor outputs (in model order) to the actuator commands: a gain
        matrix (n_c, n_sensors), or a python-control system whose inputs and outputs
        are named like the sensors and ``delta_cmd[<surface>]``.
    hinge_feedback : array_like, optional
        Diagonal ``T_h`` (n_c,): actuator command += ``T_h * T_c`` (reversible
        actuators); default irreversible (none).

    Returns
    -------
    control.StateSpace
        Inputs: ``delta_ext[<surface>]`` (added to the commands) and the gusts;
        outputs: the model's outputs.
    """
    import control

    n_c = model.n_c
    if n_c == 0:
        raise ValueError("the model has no control surfaces to close a loop through")
    surfaces = [lab[len("delta["):-1] for lab in model.input_labels[:n_c]]
    if isinstance(actuators, Actuator):
        actuators = [actuators] * n_c
    actuators = list(actuators)
    if len(actuators) != n_c:
        raise ValueError(f"need {n_c} actuators (one per control surface), got {len(actuators)}")
    sensor_names = [o for o in model.output_labels if not o.startswith(("hinge[", "xi["))]
    cmd = [f"delta_cmd[{s}]" for s in surfaces]
    if isinstance(controller, control.InputOutputSystem):
        K = controller
    else:
        G = np.atleast_2d(np.asarray(controller, dtype=float))
        if G.shape != (n_c, len(sensor_names)):
            raise ValueError(f"controller gain must have shape (n_c, n_sensors) = "
                             f"({n_c}, {len(sensor_names)}), got {G.shape}")
        K = control.ss([], [], [], G, inputs=sensor_names, outputs=[f"u_fb[{s}]"
                                                                      for s in surfaces],
                       name="controller")
    fb = [f"u_fb[{s}]" for s in surfaces]
    if isinstance(controller, control.InputOutputSystem):
        missing = [c for c in cmd if c not in K.output_labels]
        if missing:
            raise ValueError(f"controller outputs must be named {cmd}; missing {missing}")
        K = control.ss(K.A, K.B, K.C, K.D, inputs=K.input_labels, outputs=fb,
                       states=K.state_labels, name="controller") if K.nstates else \
            control.ss([], [], [], K.D, inputs=K.input_labels, outputs=fb, name="controller")
    plant = model.to_control()
    blocks = [plant, K] + [a.state_space(s) for a, s in zip(actuators, surfaces, strict=True)]
    sums = []
    for j, s in enumerate(surfaces):
        terms = [fb[j], f"delta_ext[{s}]"]
        if hinge_feedback is not None:
            th = np.broadcast_to(np.asarray(hinge_feedback, dtype=float), (n_c,))
            hname = f"hinge_fb[{s}]"
            hinge_out = [o for o in model.output_labels if o.startswith("hinge[")]
            if len(hinge_out) != n_c:
                raise ValueError("hinge feedback needs the model's hinge-moment outputs")
            blocks.append(control.ss([], [], [], [[th[j]]], inputs=[hinge_out[j]],
                                     outputs=[hname], name=f"Th[{s}]"))
            terms.append(hname)
        sums.append(control.summing_junction(inputs=terms, output=cmd[j], name=f"sum[{s}]"))
    gust_in = [u for u in model.input_labels if u.startswith(("w[", "w_dot[", "w_ddot["))]
    inputs = [f"delta_ext[{s}]" for s in surfaces] + gust_in
    return control.interconnect(blocks + sums, inplist=inputs, outlist=list(model.output_labels),
                                inputs=inputs, outputs=list(model.output_labels),
                                name="closed_loop")
