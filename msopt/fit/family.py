"""One minimum-state fit over the tables of a configuration at several Mach numbers.

The roots R are shared by every Mach number; by default (``share="E"``) the lag matrix E
too, with D and A0, A1, A2 the Mach number's own:

.. math::

    \\tilde Q_M(\\bar s) = A_{0,M} + A_{1,M} \\bar s + A_{2,M} \\bar s^2
        + D_M (\\bar s I - R)^{-1} E \\bar s .

The lag states ``x_a' = (V/b) R x_a + E (...)'`` (Eq. 8) are then the same at every Mach
number and only the output matrices change: the models of the family share their states,
and the model between two Mach numbers is the one of the interpolated D and A
(:mod:`msopt.family`), whose forces are exactly the interpolated forces of the fitted
models. The fit is exactly the minimum-state fit of the tables stacked row-wise,
``[Q_M1; Q_M2; ...]`` (:mod:`msopt.fit._stack`): :func:`~msopt.fit.fit_nlp` runs on the
stack unchanged (the ALS warm start, the variable projection and Ipopt on the CasADi NLP
over D, E, R with the constraints as equalities), with the constraints of every Mach
number resolved against its own table (k = 0, k_f, k_g, A2 = 0 and the rigid-body
kinematics) and normalization weights per Mach number (Eq. 31); its objective is the sum
of the Mach numbers' eps_t^2.

With ``share="roots"`` only R is shared and every Mach number has its own D and E
(``D_M (s I - R)^{-1} E_M``): the warm start is each table's ALS fit at common roots,
refined by the variable projection over the shared roots and every table's E
(:func:`~msopt.fit.varpro.refine_shared_roots`), and Ipopt confirms it on one CasADi NLP,
that of the block-diagonal stack ``blockdiag(Q_M1, Q_M2, ...)`` (its blocks off the
diagonal unweighted and unconstrained in D and E). The models still have the same states
(the lag states of the same roots); between Mach numbers the model is the fit of the
interpolated table at those roots (:mod:`msopt.family`). On the transport it errs
1.00-1.07, 0.98-1.24 and 1.00-1.09 times as much as independent fits at m = 6, 8 and 10,
against 1.01-1.26, 1.08-1.98 and 1.13-1.94 with E shared, at 6-20 times their time
(README, "Tables at several Mach numbers"), so E stays shared by default.
"""

from __future__ import annotations

import json
import os
import time
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..approximation import (
    FitResult,
    SolverStats,
    StartRecord,
    _plain,
    finish_result,
    load_arrays,
    save_arrays,
)
from ..constraints import Constraints
from ..mach import MachTables
from ..weights import PhysicalWeighting, make_weights
from ._common import pick_roots
from ._stack import RowStack, block_diagonal, stack_constraints
from ._terms import build_term_system
from .als import _rebalance, fit_als
from .custom import PreserveFlutter, linear_rows_of
from .linear import LinearRows
from .nlp import default_root_bounds, fit_nlp, initial_free_roots
from .settings import NLPSettings
from .varpro import projected_coefficients, refine_lags, refine_shared_roots

__all__ = ["FamilyFit", "fit_family", "family_tables", "family_inputs"]


def family_tables(source) -> tuple[MachTables, Constraints | None]:
    """The tables of a family and the constraints recommended with them.

    Parameters
    ----------
    source : MachTables or Problem
        The tables, or a problem with tables at several Mach numbers
        (``Problem.tables``), whose recommended constraints come with them.

    Returns
    -------
    tables : MachTables
    constraints : Constraints or None
        The problem's recommended constraints (None for bare tables).

    Raises
    ------
    ValueError
        A problem without tables at several Mach numbers.
    TypeError
        Neither a MachTables nor a Problem.
    """
    from ..problem import Problem

    if isinstance(source, MachTables):
        return source, None
    if isinstance(source, Problem):
        if source.tables is None:
            name = f" {source.name!r}" if source.name else ""
            raise ValueError(f"problem{name} has no tables at several Mach numbers "
                             f"(Problem.tables is None): a family fit needs them")
        return source.tables, source.constraints
    raise TypeError(f"tables must be a msopt.mach.MachTables or a Problem with tables, got "
                    f"{type(source).__name__}")


@dataclass(frozen=True, eq=False)
class FamilyFit:
    """A minimum-state fit of tables at several Mach numbers with shared roots (and E).

    Parameters
    ----------
    machs : ndarray, shape (n_mach,)
        The Mach numbers, increasing.
    fits : tuple of FitResult
        One per Mach number: that table's approximation (its ``D``, ``A0``-``A2``, the
        shared ``R`` and the shared ``E`` or, with ``share="roots"``, its own), errors,
        constraints and table; everything that takes a
        :class:`~msopt.approximation.FitResult` takes it (``evaluate``, the ASE model,
        flutter, ``save``). The D/E gauge is the family's (common to every Mach number;
        with E per Mach number balanced per root and with the signs of the previous
        Mach number).
    roots : ndarray, shape (m,)
        The shared roots, nearest zero first.
    success : bool
        Ipopt converged at a feasible point of the family's NLP.
    message : str
        Ipopt's status and, where it did not converge, why and a hint.
    eps_total : float
        eps_t of the whole family, ``sqrt(sum_M eps_t,M^2)`` (the NLP's objective).
    solver : SolverStats or None
        Ipopt's statistics of the best start.
    starts : tuple of StartRecord
        One per start.
    warm_start_eps : float
        eps_t of the family at the best start's warm start (ALS, variable projection).
    root_activity : tuple of str
        Per root the bound or gap constraints it sits on, or ``"free"`` (free roots).
    weighting : str
        ``"normalized"`` (Eq. 31 per Mach number) or ``"none"``.
    time_s : float
        Wall time of the fit, seconds.
    tables : MachTables, optional
        The tables fitted (their ``Q`` are in ``fits``' ``data`` too).
    share : {"E", "roots"}
        What the Mach numbers share: the roots and E (``"E"``) or the roots alone.
    """

    machs: np.ndarray
    fits: tuple
    roots: np.ndarray
    success: bool
    message: str
    eps_total: float
    solver: SolverStats | None
    starts: tuple
    warm_start_eps: float
    root_activity: tuple
    weighting: str
    time_s: float
    tables: MachTables | None = field(default=None, repr=False)
    share: str = "E"

    @property
    def eps_per_mach(self) -> np.ndarray:
        """eps_t (Eq. 30) of each Mach number's table, shape (n_mach,)."""
        return np.array([f.eps_total for f in self.fits])

    @property
    def n_lag_states(self) -> int:
        """Lag states of every model of the family (the number of shared roots)."""
        return int(self.roots.size)

    def fit_at(self, mach: float) -> FitResult:
        """The approximation of a fitted Mach number.

        Parameters
        ----------
        mach : float
            One of :attr:`machs` (to 1e-9 relative); between them see
            :class:`msopt.family.ModelFamily`.

        Returns
        -------
        FitResult

        Raises
        ------
        ValueError
            ``mach`` is not a fitted Mach number (the message lists them).
        """
        m = float(mach)
        hit = np.flatnonzero(np.abs(self.machs - m) <= 1e-9 * max(abs(m), 1e-12))
        if not hit.size:
            raise ValueError(f"mach = {mach!r} is not one of the family's Mach numbers "
                             f"{self.machs.tolist()}")
        return self.fits[int(hit[0])]

    def summary(self) -> dict:
        """JSON-serialisable summary: per Mach number eps_t and constraint violation,
        the roots, the solver's status."""
        return {
            "machs": self.machs.tolist(), "n_lag_states": self.n_lag_states,
            "roots": self.roots.tolist(), "root_activity": list(self.root_activity),
            "eps_per_mach": self.eps_per_mach.tolist(), "eps_total": float(self.eps_total),
            "max_constraint_violation": [float(f.max_constraint_violation)
                                         for f in self.fits],
            "weighting": self.weighting, "share": self.share,
            "success": bool(self.success),
            "message": self.message, "warm_start_eps": float(self.warm_start_eps),
            "solver": None if self.solver is None else self.solver.to_dict(),
            "starts": [s.to_dict() for s in self.starts], "time_s": float(self.time_s),
        }

    def save(self, path: str | os.PathLike) -> Path:
        """Write the family to one ``.npz`` file (every Mach number's fit and table, the
        records); :meth:`load` reads it back.

        Parameters
        ----------
        path : str or os.PathLike
            The file, written at exactly this name and replaced as a whole.

        Returns
        -------
        Path
        """
        arrays = {"family_json": np.asarray(json.dumps(_plain(self._meta())))}
        for t, f in enumerate(self.fits):
            arrays.update({f"mach{t}/{k}": v for k, v in f.to_arrays().items()})
        return save_arrays(path, arrays)

    def _meta(self) -> dict:
        out = self.summary()
        for key in ("eps_per_mach", "max_constraint_violation", "n_lag_states"):
            out.pop(key)
        return out

    @classmethod
    def load(cls, path: str | os.PathLike) -> FamilyFit:
        """Read a family written by :meth:`save`.

        Parameters
        ----------
        path : str or os.PathLike
            The file.

        Returns
        -------
        FamilyFit
            Every field, ``tables`` rebuilt from the fits' tables.

        Raises
        ------
        ValueError
            Not a readable ``.npz`` file, or not a saved family.
        """
        z = load_arrays(path)
        if "family_json" not in z:
            raise ValueError(f"{str(path)!r} is not a msopt family fit file (no "
                             f"family_json)")
        meta = json.loads(str(z["family_json"]))
        fits = tuple(FitResult.from_arrays(
            {k.split("/", 1)[1]: v for k, v in z.items() if k.startswith(f"mach{t}/")},
            source=f"{path} (Mach {mach})") for t, mach in enumerate(meta["machs"]))
        return cls(machs=np.asarray(meta["machs"], dtype=float), fits=fits,
                   roots=np.asarray(meta["roots"], dtype=float), success=meta["success"],
                   message=meta["message"], eps_total=meta["eps_total"],
                   solver=None if meta["solver"] is None else SolverStats(**meta["solver"]),
                   starts=tuple(StartRecord(**s) for s in meta["starts"]),
                   warm_start_eps=meta["warm_start_eps"],
                   root_activity=tuple(meta["root_activity"]), weighting=meta["weighting"],
                   time_s=meta["time_s"], tables=MachTables([f.data for f in fits]),
                   share=meta.get("share", "E"))


def family_inputs(source, constraints=None, weighting="normalized"):
    """The checked inputs of a family fit: the tables, the constraints and the weighting.

    Parameters
    ----------
    source : MachTables or Problem
        As for :func:`fit_family`.
    constraints : Constraints, optional
        Default: the problem's recommended ones, else ``Constraints()``.
    weighting : {"normalized", "none"}
        The weighting of every table.

    Returns
    -------
    tables : MachTables
    constraints : Constraints
    weighting : str
        ``"normalized"`` or ``"none"``.

    Raises
    ------
    ValueError
        Tables without a family; physical weighting (refused: its weights depend on a
        flight condition at each Mach number) or user weights.
    TypeError
        ``source`` or ``constraints`` of the wrong type.
    """
    tables, recommended = family_tables(source)
    constraints = recommended if constraints is None else constraints
    constraints = Constraints() if constraints is None else constraints
    if not isinstance(constraints, Constraints):
        raise TypeError(f"family fit: constraints must be a msopt.Constraints (resolved "
                        f"against each Mach number's table), got {type(constraints).__name__}")
    if isinstance(weighting, PhysicalWeighting):
        raise ValueError("family fit: physical weighting is not supported (its weights "
                         "depend on a flight condition and a control law at each Mach "
                         "number); use weighting='normalized' (Eq. 31 per Mach number) or "
                         "'none'")
    if not isinstance(weighting, str) or weighting.lower() not in ("normalized", "none"):
        what = weighting if isinstance(weighting, str) else type(weighting).__name__
        raise ValueError(f"family fit: weighting must be 'normalized' or 'none', got "
                         f"{what!r}")
    return tables, constraints, weighting.lower()


def fit_family(
    tables,
    *,
    lags: int | None = None,
    roots=None,
    constraints: Constraints | None = None,
    weighting: str = "normalized",
    free_roots: bool = True,
    root_bounds: tuple[float, float] | None = None,
    starts: int = 1,
    seed: int = 0,
    extra=None,
    settings: NLPSettings | None = None,
    callback=None,
    share: str = "E",
) -> FamilyFit:
    """Fit every Mach number's table with shared roots and lag matrix E, or shared roots
    alone (module docstring).

    Parameters
    ----------
    tables : MachTables or Problem
        The tables (a problem brings its ``tables`` and recommended constraints).
    lags : int, optional
        Number of shared roots m (give exactly one of ``lags`` and ``roots``).
    roots : array_like, optional
        The roots (fixed, or the first start with ``free_roots``).
    constraints : Constraints, optional
        Resolved against each Mach number's table (the k = 0, k_f, k_g and A2 = 0
        matches and the rigid-body kinematics of each). Default: the problem's
        recommended ones, else ``Constraints()``.
    weighting : {"normalized", "none"}
        Normalization weights of each Mach number's table (Eq. 31), or none.
    free_roots : bool
        Optimize the shared roots (default True), as :func:`~msopt.fit.fit_nlp`.
    root_bounds : (float, float), optional
        Bounds of free roots; default :func:`~msopt.fit.default_root_bounds`.
    starts : int
        Starts of a free-root fit (the others seeded random roots).
    seed : int
        Seed of the random starts.
    extra : sequence of sequences, optional
        Per Mach number (in the order of the tables) its extra constraints, on its own
        rows of the approximation: any of :func:`~msopt.fit.fit_nlp`'s that encode
        themselves as :class:`~msopt.fit.linear.LinearRows` (``MatchAt``, ``SlopeAtZero``,
        ``A2Bound``, ``FlutterPoint``; ``PreserveFlutter`` of a p-k result on that Mach
        number's table keeps its flutter points). Each fit's ``extra_violations`` holds
        its own.
    settings : NLPSettings, optional
        Solver settings (the same as for one table).
    callback : callable, optional
        Called after each start as ``callback(i, n_starts, record)``.
    share : {"E", "roots"}
        What the Mach numbers share besides the roots: ``"E"`` (default; D per Mach
        number, the row-wise stack) or nothing, ``"roots"`` (D and E per Mach number,
        the block-diagonal stack; one start, no ``extra``).

    Returns
    -------
    FamilyFit

    Raises
    ------
    ValueError
        Tables without a family, physical or user weighting, ``extra`` not one sequence
        per Mach number, an unknown ``share``, ``share="roots"`` with ``starts > 1`` or
        ``extra``, and the errors of :func:`~msopt.fit.fit_nlp` (roots, bounds,
        too many roots for the data, bad extra constraints).
    TypeError
        ``tables``, ``constraints`` or an extra constraint of the wrong type.
    """
    t0 = time.perf_counter()
    if share not in ("E", "roots"):
        raise ValueError(f"family fit: share must be 'E' (roots and E shared) or 'roots' "
                         f"(roots alone), got {share!r}")
    fam, cons, wname = family_inputs(tables, constraints, weighting)
    members = list(fam)
    ctabs = [cons.resolve(t) for t in members]
    Ws = [make_weights(t, wname)[0] for t in members]
    names = [f"M{t.mach:g}" for t in members]
    options = {"lags": lags, "roots": roots, "free_roots": free_roots,
               "root_bounds": root_bounds, "starts": starts, "seed": seed,
               "settings": settings, "callback": callback}
    if share == "roots":
        if starts != 1 or extra is not None:
            raise ValueError(f"family fit: share='roots' takes one start and no extra "
                             f"constraints (got starts = {starts!r}, extra = "
                             f"{'given' if extra is not None else None}); use share='E'")
        stack, res = _fit_roots_only(members, ctabs, Ws, names, options)
        cols = [stack.cols(t) for t in range(len(members))]
    else:
        stack = RowStack.of(members, names)
        rows = _member_rows(extra, members, ctabs, names, stack)
        res = fit_nlp(stack, constraints=stack_constraints(ctabs),
                      weighting=np.concatenate(Ws, axis=1), extra=rows, **options)
        cols = [slice(None)] * len(members)
    fits = _aligned(tuple(
        _member(res, stack.rows(t), cols[t], members[t], ctabs[t], Ws[t], wname,
                f"{names[t]}: ") for t in range(len(members))))
    return _family_of(fam, fits, res, wname, share, t0)


def _family_of(fam, fits, res, wname: str, share: str, t0: float) -> FamilyFit:
    """The family fit of the members' fits and the stacked fit's records."""
    return FamilyFit(machs=fam.machs, fits=fits, roots=np.asarray(res.roots, dtype=float),
                     success=bool(res.success), message=str(res.message),
                     eps_total=float(res.eps_total), solver=res.get("ipopt"),
                     starts=tuple(res.get("starts", ())),
                     warm_start_eps=float(res.warm_start_eps),
                     root_activity=tuple(res.get("root_activity", ())), weighting=wname,
                     time_s=time.perf_counter() - t0, tables=fam, share=share)


def _fit_roots_only(members, ctabs, Ws, names, options):
    """The fit with shared roots alone: each table's ALS fit at common roots, refined by
    the variable projection over the shared roots and every table's E, then Ipopt on the
    block-diagonal stack from there. Returns the stack and the stack's result."""
    settings = options["settings"] or NLPSettings()
    gap = settings.gap()
    first = members[0]
    R = pick_roots(first, options["roots"], options["lags"])
    free = bool(options["free_roots"])
    lo, hi = (options["root_bounds"] if options["root_bounds"] is not None
              else default_root_bounds(first, ctabs[0]))
    if free and options["roots"] is None and lo < hi < 0:
        R = initial_free_roots(first, R.size, lo, hi, gap)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        als = [fit_als(d, roots=R, constraints=c, weighting=W,
                       max_cycles=settings.warm_start_cycles, rtol=1e-10)
               for d, c, W in zip(members, ctabs, Ws, strict=True)]
    D, E = [f.D for f in als], [f.E for f in als]
    if settings.varpro_max_iter:
        try:
            D, E, R = _projected(members, ctabs, Ws, R, E, (lo, hi, gap) if free else None,
                                 settings.varpro_max_iter)
        except ValueError:  # the projection cannot start: Ipopt from the ALS fits
            pass
    pairs = [_rebalance(d, e) for d, e in zip(D, E, strict=True)]
    stack, table, W = block_diagonal(members, ctabs, Ws, names)
    Ds, Es = np.concatenate([d for d, _ in pairs]), np.concatenate([e for _, e in pairs], 1)
    A0, A1, A2, _ = projected_coefficients(stack, table, W, R, Ds, Es)
    warm = finish_result(data=stack, table=table, W=W, weighting="user", A0=A0, A1=A1,
                         A2=A2, D=Ds, E=Es, R=R, roots=R, method="vp", history=[],
                         success=True, message="", nit=0, time_s=0.0)
    # the projection on the stack only checks the shared-root projection's optimum (its
    # steps cost n_mach^2 blocks, not n_mach): Ipopt starts from there as from
    # an optimum if no step lowers eps_t
    stacked = replace(settings, varpro_max_iter=min(settings.varpro_max_iter, 2))
    res = fit_nlp(stack, roots=R, constraints=table, weighting=W, free_roots=free,
                  root_bounds=options["root_bounds"], warm_start=warm, settings=stacked,
                  callback=options["callback"])
    return stack, res


def _projected(members, ctabs, Ws, R, E, free, max_iter: int):
    """D, E and R of the variable projection from the ALS fits: over the shared roots and
    every table's E with ``free = (lo, hi, gap)``, else over each table's E at R."""
    if free is not None:
        pr = refine_shared_roots(list(zip(members, ctabs, Ws, strict=True)), R, E,
                                 bounds=free[:2], gap=free[2], max_iter=max_iter)
        return pr.D, pr.E, _on_gap(pr.R, free[0], free[2])
    proj = [refine_lags(build_term_system(d, c, W, R), e, max_iter=max_iter)
            for d, c, W, e in zip(members, ctabs, Ws, E, strict=True)]
    return [x.D for x in proj], [x.E for x in proj], R


def _on_gap(R: np.ndarray, lo: float, gap: float) -> np.ndarray:
    """Roots of the projection (on their gap constraints to round-off) moved onto them
    exactly, as :func:`~msopt.fit.fit_nlp` checks its first roots."""
    R = np.array(R, dtype=float)
    for q in range(1, R.size):
        R[q] = max(min(R[q], (1 + gap) * R[q - 1]), lo)
    return R


def _aligned(fits: tuple) -> tuple:
    """The fits with each Mach number's D/E gauge balanced (equal norms of D's column and
    E's row per root) and its signs those nearest the previous Mach number's, so that D
    and E vary smoothly with the Mach number (the products, hence the fits, unchanged);
    fits that share E are returned as they are."""
    if all(np.array_equal(f.E, fits[0].E) for f in fits):
        return fits
    out = []
    for f in fits:
        D, E = _rebalance(np.asarray(f.D), np.asarray(f.E))
        if out:
            Dp, Ep = np.asarray(out[-1].D), np.asarray(out[-1].E)
            sign = np.where((D * Dp).sum(axis=0) + (E * Ep).sum(axis=1) < 0, -1.0, 1.0)
            D, E = D * sign, E * sign[:, None]
        g = FitResult(f)
        g.update(D=D, E=E)
        out.append(g)
    return tuple(out)


@dataclass(frozen=True, eq=False)
class _MemberRows:
    """An extra constraint of one Mach number's table, encoded against that table and
    moved to its rows of the stack."""

    rows: LinearRows

    @property
    def name(self) -> str:
        return self.rows.name

    def linear_rows(self, data, table) -> LinearRows:
        return self.rows


def _member_rows(extra, members, ctabs, names, stack: RowStack) -> list:
    """Every Mach number's extra constraints as rows of the stack (named after their Mach
    number)."""
    if extra is None:
        return []
    extra = list(extra)
    if len(extra) != len(members):
        raise ValueError(f"family fit: extra must hold one sequence of constraints per Mach "
                         f"number ({len(members)}), got {len(extra)}")
    out = []
    for t, (cs, data, table) in enumerate(zip(extra, members, ctabs, strict=True)):
        for c in cs or ():
            pts = c.points(data) if isinstance(c, PreserveFlutter) else [c]
            for pt in pts:
                r = linear_rows_of(pt, data, table)
                out.append(_MemberRows(replace(r, name=f"{names[t]}: {r.name}",
                                               row=r.row + stack.rows(t).start)))
    return out


def _member(res: FitResult, rows: slice, cols: slice, data, table, W, wname: str,
            prefix: str) -> FitResult:
    """One Mach number's result: its rows of D, its columns of E and its block of A0-A2 of
    the stacked fit, the shared R, its errors against its own table and weights, the
    violations of its own extra constraints (named ``prefix`` + name in the stacked
    fit)."""
    keep = ("solver_status", "ipopt", "starts", "warm_start_eps", "free_roots", "best_start",
            "root_activity", "root_bounds", "min_gap", "chained")
    extra_v = {k[len(prefix):]: v for k, v in res.get("extra_violations", {}).items()
               if k.startswith(prefix)}
    return finish_result(
        data=data, table=table, W=W, weighting=wname, A0=res.A0[rows, cols],
        A1=res.A1[rows, cols], A2=res.A2[rows, cols], D=res.D[rows], E=res.E[:, cols],
        R=res.R, roots=res.roots, method="nlp",
        history=[], success=res.success, message=res.message, nit=res.nit,
        time_s=res.time_s, status=res.status, extra_violations=extra_v,
        **{k: res[k] for k in keep if k in res})
