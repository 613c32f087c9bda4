"""State-space models of a Mach family: one set of states at every Mach number.

A family fit (:func:`msopt.fit.fit_family`) shares the roots R and the lag matrix E
between its Mach numbers; only D and A0, A1, A2 change. Between the fitted Mach numbers
those matrices are interpolated in the Mach number the way
:meth:`msopt.mach.MachTables.at` interpolates the tables (a not-a-knot cubic spline
through every fitted Mach number, straight lines with ``kind="linear"`` or two tables).
Both interpolations are linear in the data, ``X(M) = sum_t c_t(M) X_t`` with the same
weights ``c_t`` (:func:`mach_weights`), and the approximation is linear in D and A at
fixed R and E, so

.. math::

    \\tilde Q(\\bar s; M) = \\sum_t c_t(M)\\, \\tilde Q_t(\\bar s) :

the model between two Mach numbers has exactly the interpolated forces of the fitted
models, with the same states (the lag states ``x_a`` mean the same thing at every Mach
number), and it meets every data-match constraint (k = 0, k_f, k_g, the rigid-body
limits) of the interpolated table exactly.

A family with the roots alone shared (``fit_family(..., share="roots")``: D and E per
Mach number) has the same states at every Mach number too, but its D and E do not vary
smoothly with the Mach number (each table's rank-one lag terms are its own), and
interpolating them gives nothing like the interpolated forces. Its model between fitted
Mach numbers is instead the fit of the interpolated table at the family's roots: the
variable projection over E warm-started from the interpolated E, D and A0-A2 eliminated
under that table's constraints (met exactly), about a second on the transport.

:class:`ModelFamily` gives the approximation and the ASE model (:func:`msopt.ase.ase_model`)
at any Mach number of the range, a grid of models for export (:class:`ModelGrid`:
``.npz``, ``.mat`` with the scheduling parameter ``mach``, python-control
``StateSpace`` objects with the signal names) and the flutter point of the model at a
Mach number and density (:meth:`ModelFamily.flutter_at`, state-space sweep at constant
density: :func:`msopt.flutter.statespace_flutter`).
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline

from ._records import Record
from .aero import Structure
from .approximation import FitResult, finish_result
from .ase import ASEModel, ase_model
from .constraints import ConstraintTable
from .fit._terms import build_term_system
from .fit.als import _rebalance
from .fit.family import FamilyFit
from .fit.lags import LagBasis
from .fit.varpro import projected_coefficients, refine_lags
from .flight import FlightCondition
from .weights import make_weights

__all__ = ["ModelFamily", "ModelGrid", "FlutterAt", "mach_weights"]


def mach_weights(machs, mach: float, *, kind: str = "cubic") -> np.ndarray:
    """The weights ``c_t`` of the interpolation in the Mach number at ``mach``:
    ``X(mach) = sum_t c_t X_t`` for data ``X_t`` at ``machs`` (module docstring).

    Parameters
    ----------
    machs : array_like, shape (n,)
        The tabulated Mach numbers, strictly increasing, at least 2.
    mach : float
        Between the first and the last (inclusive).
    kind : {"cubic", "linear"}
        A not-a-knot cubic spline (straight lines for 2 Mach numbers), as
        :meth:`msopt.mach.MachTables.at`, or straight lines.

    Returns
    -------
    ndarray, shape (n,)
        Summing to 1; a unit vector at a tabulated Mach number.

    Raises
    ------
    ValueError
        ``mach`` not a finite number inside the range (no extrapolation), or an unknown
        ``kind``.

    Examples
    --------
    >>> mach_weights([0.5, 0.6, 0.7], 0.6).tolist()
    [0.0, 1.0, 0.0]
    >>> [round(c, 4) for c in mach_weights([0.5, 0.6, 0.7, 0.8], 0.65)]
    [-0.0625, 0.5625, 0.5625, -0.0625]
    """
    if kind not in ("cubic", "linear"):
        raise ValueError(f"kind must be 'cubic' or 'linear', got {kind!r}")
    machs = np.asarray(machs, dtype=float)
    try:
        m = float(mach)
    except (TypeError, ValueError):
        raise ValueError(f"mach must be a number, got {mach!r}") from None
    lo, hi = float(machs[0]), float(machs[-1])
    span = hi - lo
    if not np.isfinite(m) or m < lo - 1e-12 * span or m > hi + 1e-12 * span:
        raise ValueError(f"mach = {mach!r} is outside the family's Mach numbers "
                         f"{lo:g} .. {hi:g}: msopt does not extrapolate in Mach")
    n = machs.size
    hit = np.flatnonzero(np.abs(machs - m) <= 1e-12 * max(span, 1.0))
    c = np.zeros(n)
    if hit.size:
        c[int(hit[0])] = 1.0
        return c
    if kind == "cubic" and n >= 3:
        return CubicSpline(machs, np.eye(n), axis=0, bc_type="not-a-knot")(m)
    j = int(np.clip(np.searchsorted(machs, m) - 1, 0, n - 2))
    w = (m - machs[j]) / (machs[j + 1] - machs[j])
    c[j], c[j + 1] = 1.0 - w, w
    return c


def _fit_at_roots(data, table, W, R, E):
    """D, E and (A0, A1, A2) of the fit of ``data`` at the roots R (or the lag functions
    of chained roots, :class:`~msopt.fit.lags.LagBasis`; the variable
    projection over E from ``E``, D and the coefficients eliminated under the table's
    constraints), the gauge balanced with the signs nearest those of ``E``."""
    proj = refine_lags(build_term_system(data, table, W, R), E, max_iter=_REFIT_STEPS)
    D2, E2 = _rebalance(proj.D, proj.E)
    sign = np.where((E2 * E).sum(axis=1) < 0, -1.0, 1.0)
    D2, E2 = D2 * sign, E2 * sign[:, None]
    return D2, E2, projected_coefficients(data, table, W, R, D2, E2)[:3]


# the variable projection's step cap of a model between fitted Mach numbers (E per Mach)
_REFIT_STEPS = 300


@dataclass(frozen=True)
class FlutterAt(Record):
    """The flutter point of a family's model at one Mach number and density
    (:meth:`ModelFamily.flutter_at`); reads as a mapping too.

    Parameters
    ----------
    mach : float
        The Mach number of the model.
    rho : float
        The air density of the sweep (units of the data).
    found : bool
        A flutter point lies in the sweep.
    speed : float or None
        Flutter speed (units of the data); None without one.
    frequency_rad_s : float or None
        Its frequency, rad/s.
    dynamic_pressure : float or None
        ``rho V^2 / 2`` there.
    k : float or None
        Reduced frequency ``omega b / V`` there.
    mechanism : str
        The crossing's mechanism (``"flutter (modes ...)"``, ...), empty without one.
    message : str
        What was found, or why nothing (no crossing in the sweep; roots unstable at the
        first speed beyond the table's k range).
    """

    mach: float
    rho: float
    found: bool
    speed: float | None
    frequency_rad_s: float | None
    dynamic_pressure: float | None
    k: float | None
    mechanism: str
    message: str


@dataclass(frozen=True, eq=False)
class ModelGrid:
    """ASE models of a family at several Mach numbers: the same states, inputs and outputs.

    Parameters
    ----------
    machs : ndarray, shape (n,)
        The scheduling parameter of each model, the Mach number.
    models : tuple of ASEModel
        One per Mach number, each at its flight condition.
    """

    machs: np.ndarray
    models: tuple

    def arrays(self) -> dict:
        """The grid as arrays: ``mach`` (n,), ``A`` (n, n_x, n_x), ``B``, ``C``, ``D``
        stacked along the first axis, ``rho``, ``V``, ``q`` (n,) and the signal names
        (``state_labels``, ``input_labels``, ``output_labels``), ``parameter`` =
        ``"mach"`` (the name of the scheduling parameter)."""
        ms = self.models
        out = {"parameter": np.asarray("mach"), "mach": np.asarray(self.machs, dtype=float)}
        for key in ("A", "B", "C", "D"):
            out[key] = np.stack([getattr(x, key) for x in ms])
        for key in ("rho", "V", "q"):
            out[key] = np.array([getattr(x.flight, key) for x in ms])
        for key in ("state_labels", "input_labels", "output_labels"):
            out[key] = np.asarray(getattr(ms[0], key), dtype=str)
        return out

    def save_npz(self, path: str | os.PathLike) -> Path:
        """Write :meth:`arrays` to an ``.npz`` file.

        Parameters
        ----------
        path : str or os.PathLike
            The file, replaced if it exists (give it the ``.npz`` suffix).

        Returns
        -------
        Path
        """
        path = Path(path)
        np.savez_compressed(path, **self.arrays())
        return path

    def save_mat(self, path: str | os.PathLike) -> Path:
        """Write :meth:`arrays` to a MATLAB ``.mat`` file (the matrices as n-by-... arrays,
        the names as cell arrays of strings).

        Parameters
        ----------
        path : str or os.PathLike
            The file, replaced if it exists.

        Returns
        -------
        Path
        """
        from .ase import write_mat

        return write_mat(path, {**self.arrays(), "parameter": "mach"})

    def to_control(self) -> list:
        """python-control ``StateSpace`` objects with the signal names, one per Mach
        number, named ``ase_M<mach>`` with ``_`` for the decimal point (python-control
        allows no ``.`` in a name: ``ase_M0_75``)."""
        import control

        return [control.ss(x.A, x.B, x.C, x.D, states=list(x.state_labels),
                           inputs=list(x.input_labels), outputs=list(x.output_labels),
                           name=f"ase_M{m:g}".replace(".", "_"))
                for m, x in zip(self.machs, self.models, strict=True)]


@dataclass(frozen=True, eq=False)
class ModelFamily:
    """The approximations and ASE models of a family fit at any Mach number of its range.

    Parameters
    ----------
    fit : FamilyFit
        A family fit (shared roots, and E unless ``share="roots"``).
    structure : Structure
        The structure of every model (the same modes at every Mach number).
    kind : {"cubic", "linear"}
        Interpolation in the Mach number (:func:`mach_weights`), default cubic like
        :meth:`msopt.mach.MachTables.at`.

    Raises
    ------
    TypeError
        ``fit`` not a FamilyFit or ``structure`` not a Structure.
    ValueError
        A fit whose Mach numbers do not share R (not a family), or an unknown
        ``kind``.
    """

    fit: FamilyFit
    structure: Structure
    kind: str = "cubic"

    def __post_init__(self) -> None:
        if not isinstance(self.fit, FamilyFit):
            raise TypeError(f"ModelFamily.fit must be a msopt.fit.FamilyFit, got "
                            f"{type(self.fit).__name__}")
        if not isinstance(self.structure, Structure):
            raise TypeError(f"ModelFamily.structure must be a msopt.aero.Structure, got "
                            f"{type(self.structure).__name__}")
        if self.kind not in ("cubic", "linear"):
            raise ValueError(f"ModelFamily.kind must be 'cubic' or 'linear', got "
                             f"{self.kind!r}")
        f0 = self.fit.fits[0]
        for mach, f in zip(self.fit.machs, self.fit.fits, strict=True):
            if not (np.array_equal(f.lag_matrix(), f0.lag_matrix())
                    and np.shape(f.E) == np.shape(f0.E)):
                raise ValueError(f"ModelFamily: the fit at Mach {mach:g} has other roots "
                                 f"than the one at Mach {self.fit.machs[0]:g}: not a family "
                                 f"with shared lag states")

    @property
    def machs(self) -> np.ndarray:
        """The fitted Mach numbers."""
        return self.fit.machs

    def approximation(self, mach: float) -> FitResult:
        """The approximation at ``mach``: a fitted Mach number's own fit, between them
        D and A0-A2 interpolated (E, R shared) or, with E per Mach number, the fit of the
        interpolated table at the family's roots (module docstring); its errors against
        the interpolated table (:meth:`msopt.mach.MachTables.at` with the same ``kind``).

        Parameters
        ----------
        mach : float
            In the range of the fitted Mach numbers.

        Returns
        -------
        FitResult
            ``method = "family"`` between fitted Mach numbers; the constraints are those
            of the fitted tables with the rigid-body targets interpolated alike, the
            weights the family's weighting of the interpolated table.

        Raises
        ------
        ValueError
            ``mach`` outside the range (no extrapolation).
        """
        c = mach_weights(self.machs, mach, kind=self.kind)
        hit = np.flatnonzero(c == 1.0)
        fits = self.fit.fits
        if hit.size and np.count_nonzero(c) == 1:
            return fits[int(hit[0])]

        def mix(name):
            return np.tensordot(c, np.stack([np.asarray(f[name]) for f in fits]), axes=1)

        f0 = fits[0]
        data = f0.data.replace(Q=np.tensordot(c, np.stack([f.data.Q for f in fits]), axes=1),
                               mach=float(mach))
        t0 = f0.constraints
        targets = {}
        for name in ("a0_target", "slope_target"):
            vals = np.stack([getattr(f.constraints, name) for f in fits])
            nan = np.isnan(vals[0])
            targets[name] = np.where(nan, np.nan, np.tensordot(c, np.nan_to_num(vals), axes=1))
        table = ConstraintTable(k=t0.k, k0_index=t0.k0_index, k0=t0.k0, kf_index=t0.kf_index,
                                kg_index=t0.kg_index, a2_zero=t0.a2_zero,
                                rigid_change=t0.rigid_change, **targets)
        W = make_weights(data, f0.weighting)[0]  # the family's weighting, of this table
        D, E = mix("D"), mix("E")
        if all(np.array_equal(f.E, f0.E) for f in fits):
            A = (mix("A0"), mix("A1"), mix("A2"))
        else:  # E per Mach number: the fit of this table at the family's roots
            ch = f0.get("chained")
            roots = LagBasis(f0.R, ch) if ch is not None and np.any(ch) else f0.R
            D, E, A = _fit_at_roots(data, table, W, roots, E)
        return finish_result(
            data=data, table=table, W=W, weighting=f0.weighting, A0=A[0], A1=A[1],
            A2=A[2], D=D, E=E, R=f0.R, roots=f0.roots, method="family",
            chained=f0.get("chained"),
            history=[], success=bool(self.fit.success),
            message=f"interpolated ({self.kind}) between the fitted Mach numbers "
                    f"{self.machs.tolist()}",
            nit=0, time_s=0.0, status="interpolated")

    def model(self, mach: float, flight: FlightCondition, *, sensors=(),
              hinge_outputs: bool = True, modal_outputs: bool = False,
              force_inputs: bool = False) -> ASEModel:
        """The ASE model (Eq. 7-16) at ``mach`` and ``flight``.

        Parameters
        ----------
        mach : float
            In the range of the fitted Mach numbers.
        flight : FlightCondition
            Density and airspeed of the model.
        sensors, hinge_outputs, modal_outputs, force_inputs
            As for :func:`msopt.ase.ase_model`.

        Returns
        -------
        ASEModel
            The same states, inputs and outputs at every Mach number.
        """
        return ase_model(self.approximation(mach), self.structure, flight, sensors=sensors,
                         hinge_outputs=hinge_outputs, modal_outputs=modal_outputs,
                         force_inputs=force_inputs)

    def grid(self, flights, machs=None, *, sensors=(), hinge_outputs: bool = True,
             modal_outputs: bool = False, force_inputs: bool = False) -> ModelGrid:
        """The models at several Mach numbers, for export.

        Parameters
        ----------
        flights : FlightCondition or sequence of FlightCondition
            One condition for every model, or one per Mach number.
        machs : array_like, optional
            Mach numbers in the range, increasing; default the fitted ones.
        sensors, hinge_outputs, modal_outputs, force_inputs
            As for :func:`msopt.ase.ase_model`.

        Returns
        -------
        ModelGrid

        Raises
        ------
        ValueError
            Mach numbers outside the range or not increasing, or a number of flight
            conditions other than one or one per Mach number.
        """
        ms = self.machs if machs is None else np.atleast_1d(np.asarray(machs, dtype=float))
        if ms.size < 1 or (np.diff(ms) <= 0).any():
            raise ValueError(f"grid machs must be increasing, got {ms.tolist()}")
        fl = [flights] * ms.size if isinstance(flights, FlightCondition) else list(flights)
        if len(fl) != ms.size:
            raise ValueError(f"grid: {len(fl)} flight conditions for {ms.size} Mach numbers; "
                             f"give one, or one per Mach number")
        models = tuple(self.model(m, f, sensors=sensors, hinge_outputs=hinge_outputs,
                                  modal_outputs=modal_outputs, force_inputs=force_inputs)
                       for m, f in zip(ms, fl, strict=True))
        return ModelGrid(machs=ms, models=models)

    def flutter_at(self, mach: float, rho: float, velocities) -> FlutterAt:
        """The first flutter point of the model at ``mach`` over a speed sweep at density
        ``rho`` (:func:`msopt.flutter.statespace_flutter`; the aerodynamics stay those of
        ``mach`` at every speed: a matched-point solver iterates on the speed of sound).

        Parameters
        ----------
        mach : float
            In the range of the fitted Mach numbers.
        rho : float
            Air density (units of the data).
        velocities : array_like
            Increasing airspeeds; the model must be stable at the first.

        Returns
        -------
        FlutterAt

        Raises
        ------
        ValueError
            ``mach`` outside the range, bad ``rho`` or ``velocities``, or an oscillatory
            root inside the table's k range unstable at the first speed (flutter below the
            sweep: start it lower).
        """
        from .flutter import statespace_flutter

        fit = self.approximation(mach)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", RuntimeWarning)
            res = statespace_flutter(fit, self.structure, rho=rho, velocities=velocities)
        first = res.first()
        notes = [str(w.message) for w in caught]
        if first is None:
            msg = "no flutter point in the sweep" + (f" ({notes[0]})" if notes else "")
            return FlutterAt(mach=float(mach), rho=float(rho), found=False, speed=None,
                             frequency_rad_s=None, dynamic_pressure=None, k=None,
                             mechanism="", message=msg)
        msg = f"{first.mechanism} at {first.speed:.6g}" + (f"; {notes[0]}" if notes else "")
        return FlutterAt(mach=float(mach), rho=float(rho), found=True, speed=first.speed,
                         frequency_rad_s=first.frequency_rad_s,
                         dynamic_pressure=first.dynamic_pressure, k=first.k,
                         mechanism=first.mechanism, message=msg)
