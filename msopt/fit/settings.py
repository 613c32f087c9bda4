"""Solver settings of the joint NLP fit, each declared once.

:class:`NLPOptions` holds the settings a user sets on every interface (the ``[fit]``
table, the flags, :class:`msopt.spec.FitSpec`, which inherits them); :class:`NLPSettings`
adds the ones only the Python API sets. Every default and check of these settings is
here.
"""

from __future__ import annotations

from dataclasses import dataclass

from .._options import OptionError, check_options, option

__all__ = ["NLPOptions", "NLPSettings", "DEFAULT_GAP", "DEFAULT_GAP_IPOPT"]

# default minimum relative root gaps (NLPOptions.min_gap): with the variable projection
# before Ipopt, and for Ipopt from the ALS warm start alone
DEFAULT_GAP = 0.35
DEFAULT_GAP_IPOPT = 0.5

_NLP = ("nlp",)


@dataclass(frozen=True, kw_only=True)
class NLPOptions:
    """The NLP settings of every interface (problem file, flags, Python API).

    Parameters
    ----------
    max_iter : int
        Ipopt iteration cap per start.
    tol : float
        Ipopt convergence tolerance (on the objective scaled to 1 at the warm start; from
        a projected optimum in Jacobi-scaled variables, where the dual infeasibility
        measures the decrease still available).
    warm_start_cycles : int
        ALS cycles (Eq. 24-29) of the warm start of each start with free roots.
    min_gap : float, optional
        Minimum relative separation of free roots, ``r_{p+1} <= (1 + min_gap) r_p``,
        between roots that are not chained. Default (None): :data:`DEFAULT_GAP` when the
        variable projection runs (``varpro_max_iter > 0``), else
        :data:`DEFAULT_GAP_IPOPT`. Close roots make D columns large and cancelling in
        the diagonal form; Ipopt alone crawls along that valley, which the projection
        crosses. With the projection the gap is a safeguard of the diagonal form only:
        roots that end on it are chained (:class:`~msopt.fit.lags.LagBasis`, R
        bidiagonal), merged and continued with no gap between them, so that they may
        meet (:func:`~msopt.fit.fit_nlp`, README "Roots that coalesce").
    varpro_max_iter : int
        After the ALS warm start, at most this many Levenberg-Marquardt steps of variable
        projection (:mod:`msopt.fit.varpro`: D eliminated, E and, with free roots, the
        roots optimized within their bounds and gap). When the projection stops before
        this cap its point is an optimum of the same problem, and Ipopt starts there as
        from one and confirms it. Extra constraints that encode themselves as
        :class:`~msopt.fit.linear.LinearRows` (every built-in one) are met exactly at
        every step; a :class:`~msopt.fit.Custom` one is left to Ipopt, started from
        there. 0 turns it off (Ipopt from the ALS warm start).
    blas_threads : int
        Threads of the BLAS inside Ipopt's MUMPS (CasADi's bundled OpenBLAS) during the
        fit: 1 (default) gives the same numbers on any machine and loses no time to
        waiting threads on a loaded one; 0 leaves its own default of one per core.
    """

    SECTION = ""

    max_iter: int = option(3000, "Ipopt iteration cap per start", methods=_NLP, least=1)
    tol: float = option(1e-9, "Ipopt convergence tolerance (objective scaled to 1 at the "
                        "warm start)", methods=_NLP, above=0)
    warm_start_cycles: int = option(300, "free roots: ALS cycles of each start's warm start",
                                    methods=_NLP, least=1)
    min_gap: float | None = option(
        None, f"free roots: minimum relative gap of neighbouring roots (default "
        f"{DEFAULT_GAP} with the variable projection, else {DEFAULT_GAP_IPOPT})",
        methods=_NLP, least=0)
    varpro_max_iter: int = option(1000, "variable-projection steps after each ALS warm start "
                                  "(0: none)", methods=_NLP, least=0)
    blas_threads: int = option(1, "threads of the BLAS in Ipopt's MUMPS (0: one per core; "
                               "1, the default, gives the same numbers on any machine)",
                               methods=_NLP, least=0)

    def __post_init__(self) -> None:
        check_options(self)

    def gap(self) -> float:
        """``min_gap``, or its default: closer roots where the projection runs."""
        if self.min_gap is not None:
            return float(self.min_gap)
        return DEFAULT_GAP if self.varpro_max_iter else DEFAULT_GAP_IPOPT


@dataclass(frozen=True, kw_only=True)
class NLPSettings(NLPOptions):
    """Solver settings of :func:`~msopt.fit.fit_nlp`: :class:`NLPOptions` and the settings
    only the Python API sets.

    Parameters
    ----------
    max_iter, tol, warm_start_cycles, min_gap, varpro_max_iter, blas_threads
        As for :class:`NLPOptions`.
    print_level : int
        Ipopt output level (0 = silent).
    expand : bool
        Build the NLP from scalar SX expressions instead of matrix MX ones (default
        False: MX, whose Hessians CasADi builds faster and which scale to large tables).
    feasibility_tol : float
        A point is feasible when every constraint holds to
        ``feasibility_tol * max |Q|`` (Ipopt's ``constr_viol_tol`` is set to the
        same value). Without extra constraints the result's table constraints are then
        polished to round-off.
    hessian : {"exact", "ad", "gauss-newton"}
        Exact Hessian of the Lagrangian (default): without extra constraints assembled
        from its known block structure (per-term 3 x 3 blocks of A0-A2, their coupling
        to D and E, the D-E products), otherwise by CasADi's automatic differentiation;
        ``"ad"`` forces the latter; ``"gauss-newton"`` replaces the objective part by
        ``2 J^T J`` (with the constraints' curvature if ``gn_constraint_curvature``),
        block-assembled as well.
    gn_constraint_curvature : bool
        With ``hessian = "gauss-newton"``: add the constraints' own curvature (their
        multipliers times their second derivatives) to ``2 J^T J`` (default True); False
        leaves the objective's Gauss-Newton part alone.
    ipopt_options : dict
        Further Ipopt options (without the ``ipopt.`` prefix), e.g.
        ``{"mu_strategy": "adaptive"}``; the linear solver stays MUMPS.
    """

    print_level: int = option(0, "Ipopt output level", cli=False, least=0)
    expand: bool = option(False, "scalar SX graphs instead of MX", cli=False)
    feasibility_tol: float = option(1e-7, "relative feasibility tolerance", cli=False,
                                    above=0)
    hessian: str = option("exact", "exact, ad or gauss-newton", cli=False)
    gn_constraint_curvature: bool = option(True, "Gauss-Newton: constraint curvature",
                                           cli=False)
    ipopt_options: dict = option(help="further Ipopt options", factory=dict, cli=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        if not isinstance(self.ipopt_options, dict):
            raise OptionError("", "ipopt_options", f"ipopt_options must be a dict of Ipopt "
                                                   f"options, got {self.ipopt_options!r}")
        solver = self.ipopt_options.get("linear_solver", "mumps")
        if solver != "mumps":
            raise OptionError("", "ipopt_options", (
                f"ipopt_options: linear_solver {solver!r} is not allowed: CasADi's Ipopt "
                f"ships MUMPS only (HSL solvers such as ma97 crash later solvers)"))
        if self.hessian not in ("gauss-newton", "exact", "ad"):
            raise OptionError("", "hessian", f"hessian must be 'exact', 'ad' or "
                                             f"'gauss-newton', got {self.hessian!r}")
