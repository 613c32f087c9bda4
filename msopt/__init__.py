"""msopt: minimum-state rational approximation of unsteady aerodynamics (Karpel 1990).

The main entry points: :func:`load_problem`, the fits :func:`fit_als`, :func:`fit_nlp`
and :func:`fit_roger`, the state-space model :func:`ase_model` and :func:`closed_loop`,
flutter by :func:`pk_flutter` and :func:`statespace_flutter`, :class:`FitSpec` and
:func:`run_fit` (one fit from one typed specification, as the command line and the
problem file make it), and :func:`build` (the ``msopt build`` job).
"""

from ._version import __version__
from .aero import AeroData, Structure
from .ase import ase_model, closed_loop
from .build import build
from .constraints import INHERIT, Constraints, ConstraintTable, TermSpec
from .fit import FitResult, fit_als, fit_nlp, fit_roger
from .flight import FlightCondition, SpeedSweep
from .flutter import pk_flutter, statespace_flutter
from .io import load_problem, read_npz, read_op4, write_npz
from .problem import Problem
from .spec import FitSpec, run_fit
from .weights import normalized_weights, uniform_weights, weighted_magnitudes

__all__ = [
    "AeroData", "Problem", "Structure", "Constraints", "ConstraintTable", "TermSpec", "INHERIT",
    "FitResult", "fit_als", "fit_nlp", "fit_roger", "ase_model", "closed_loop", "pk_flutter",
    "statespace_flutter", "build", "load_problem", "read_npz", "read_op4", "write_npz",
    "normalized_weights", "uniform_weights", "weighted_magnitudes", "FitSpec", "run_fit",
    "FlightCondition", "SpeedSweep", "__version__",
]
