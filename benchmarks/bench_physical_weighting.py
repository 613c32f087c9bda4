"""Physical weighting on free-free aircraft (not a unit test): prints the paper's Fig. 8
as a table, free-root NLP fits with normalized (N) and physical (P) weights, the same run.

Cases (nominal speed V = 200 m/s at the problem's density, below both p-k flutter
speeds):

* ``transport``: the full transport table (5 rigid-body + 15 elastic modes, 5 surfaces,
  hinge rows, gust) with mixed weighting, ``PhysicalWeighting(..., normalize_missing=
  True)``: physical on the structure and hinge rows, normalized control and gust columns;
* ``structure``: the transport's structural block ``Q[:, :20, :20]`` alone, physical;
* ``fighter``: the fighter (2 rigid-body + 10 elastic modes), physical;
* ``floor0``: the three physical fits again with ``floor = 0`` (P0; the paper's weights
  on every term but the zeros of the table, :data:`msopt.weights.ZERO_TERM`, up to the
  rigid-body normaliser and, mixed, the blocks' one scale: :class:`PhysicalWeighting`).

For each m: eps_t (each fit in its own weights), the state-space flutter speed and
frequency errors against p-k on the table (%), the fit's time (s) and the ratio of the
physical fit's time to the normalized one's, Ipopt's status, and whether the fit took the
fast path (``vp``: the variable projection converged and Ipopt started from its
optimum; ``ALS``: the projection could not start or stopped at its cap). The N and P
fits alternate per m; ``--repeat R`` runs each fit R times and takes the median time
(the fits take 0.3-15 s, so one run on a shared machine gives noisy ratios).

Run: ``python benchmarks/bench_physical_weighting.py [transport|structure|fighter|floor0
...] [--lags 4,6,8,10,12] [--repeat 3]`` (all cases by default; a few minutes per case).
"""

from __future__ import annotations

import logging
import sys
import warnings

V_NOMINAL = 200.0
LAGS = (4, 6, 8, 10, 12)


class _Projection(logging.Handler):
    """Collects the fit engine's variable-projection messages, one list per fit."""

    def __init__(self):
        super().__init__(logging.INFO)
        self.messages: list[str] = []

    def emit(self, record):
        msg = record.getMessage()
        if msg.startswith("variable projection"):
            self.messages.append(msg)


def structural_block(problem):
    """The problem with its table cut to the structural block (n_c = n_g = n_h = 0)."""
    from dataclasses import replace

    d = problem.aero
    n = d.n_s
    ss = d.replace(Q=d.Q[:, :n, :n], n_c=0, n_g=0, n_h=0, row_labels=d.row_labels[:n],
                   col_labels=d.col_labels[:n])
    return replace(problem, aero=ss, loads=(), tables=None)


def _case(name):
    """(problem, {label: weighting}) of a case."""
    from msopt.flight import FlightCondition
    from msopt.weights import PhysicalWeighting
    from problems import fighter, transport

    if name == "transport":
        p = transport.load()
        mixed = {"normalize_missing": True}
    elif name == "structure":
        p, mixed = structural_block(transport.load()), {}
    else:
        p, mixed = fighter.load(), {}
    fc = FlightCondition(p.rho, V_NOMINAL)
    return p, {"N": "normalized", "P": PhysicalWeighting(p.structure, flight=fc, **mixed),
               "P0": PhysicalWeighting(p.structure, flight=fc, floor=0.0, **mixed)}


def _fit(p, weighting, m, pk, handler, repeat):
    """compare() at one m for one weighting, in this process, ``repeat`` times: the row,
    the median of its times, and whether the fit took the fast path."""
    from statistics import median

    from msopt.compare import FlutterCheck, compare

    times = []
    for _ in range(repeat):
        handler.messages.clear()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            res = compare(p, lags=[m], methods=["nlp_free"], weighting=weighting, jobs=1,
                          flutter=FlutterCheck(p.structure, p.sweep, baseline=pk))
        times.append(res.rows[0].time_s)
    row = res.rows[0]
    proj = handler.messages[-1] if handler.messages else ""
    fast = "vp" if proj and "cannot start" not in proj and "cap" not in proj else "ALS"
    print(f"    {m:3d} eps {row.eps_total:.4g} dV {_pct(row.flutter_speed_pct)} "
          f"dw {_pct(row.flutter_frequency_pct)} t {median(times):.2f} {fast} {proj}; "
          f"{row.message}", flush=True)
    return row, median(times), fast


def _pct(x):
    return f"{x:+.3f}" if x is not None else "none"


def run_case(name, lags, labels=("N", "P"), repeat=1):
    """Fits of one case for the weightings ``labels``, interleaved per m (so that the
    machine's load falls alike on both); prints the table."""
    from msopt.flutter import pk_flutter

    p, weightings = _case(name)
    pk = pk_flutter(p.aero, p.structure, sweep=p.sweep)
    f = pk.first()
    print(f"({name}) p-k flutter {f.speed:.2f} m/s, {f.frequency_rad_s:.3f} rad/s; "
          f"nominal V = {V_NOMINAL:g}")
    handler = _Projection()
    log = logging.getLogger("msopt.fit.nlp")
    log.addHandler(handler)
    log.setLevel(logging.INFO)
    try:
        results = {lab: [] for lab in labels}
        for m in lags:
            for lab in labels:
                print(f"  {lab}:", end="", flush=True)
                results[lab].append(_fit(p, weightings[lab], m, pk, handler, repeat))
    finally:
        log.removeHandler(handler)
    _table(name, lags, labels, results)
    return results


def _table(name, lags, labels, results):
    head = " | ".join(f"{lab}: eps, dV %, dw %, t s" for lab in labels)
    ratio_head = " | t ratio" if len(labels) > 1 else ""
    print(f"\n({name}) m | {head}{ratio_head} | status")
    for i, m in enumerate(lags):
        cells = []
        for lab in labels:
            r, t, _ = results[lab][i]
            cells.append(f"{r.eps_total:.4g}, {_pct(r.flutter_speed_pct)}, "
                         f"{_pct(r.flutter_frequency_pct)}, {t:.2f}")
        first, last = results[labels[0]][i], results[labels[-1]][i]
        status = last[0].message.split(",")[0].split(";")[0].replace("Ipopt: ", "")
        if last[0].flutter_note:  # e.g. unstable at the first speed (success False)
            status += "; " + last[0].flutter_note.split(":")[0]
        ratio_cell = f" | {last[1] / max(first[1], 1e-9):.2f}" if len(labels) > 1 else ""
        print(f"{m} | " + " | ".join(cells) + f"{ratio_cell} | {status} ({last[2]})")
    print(flush=True)


def main(argv):
    lags, repeat = LAGS, 1
    for flag in ("--lags", "--repeat"):
        if flag in argv:
            i = argv.index(flag)
            if flag == "--lags":
                lags = tuple(int(x) for x in argv[i + 1].split(","))
            else:
                repeat = int(argv[i + 1])
            argv = argv[:i] + argv[i + 2:]
    cases = argv or ["transport", "structure", "fighter", "floor0"]
    for c in cases:
        if c == "floor0":
            for name in ("transport", "structure", "fighter"):
                run_case(name, lags, labels=("P0",), repeat=repeat)
        else:
            run_case(c, lags, repeat=repeat)


if __name__ == "__main__":
    main(sys.argv[1:])
