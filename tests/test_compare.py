"""The ALS / NLP / Roger sweep and its executor protocol."""

import json
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import pytest

import problems
from msopt.compare import SerialExecutor, compare


@pytest.fixture(scope="module")
def sweep():
    p = problems.load("typical_section")
    return compare(p.aero, lags=[2, 3, 4], target=0.03, jobs=1)


def test_rows_and_lag_state_counts(sweep):
    assert [(r["m"], r["method"]) for r in sweep.rows[:4]] == [
        (2, "roger"), (2, "als"), (2, "nlp_fixed"), (2, "nlp_free")]
    for r in sweep.table("roger"):
        assert r["n_lag_states"] == 2 * r["m"]  # m * min(n_rows, n_cols): 2 rows, 3 columns
    for mth in ("als", "nlp_fixed", "nlp_free"):
        assert [r["n_lag_states"] for r in sweep.table(mth)] == [2, 3, 4]


def test_orderings_that_must_hold(sweep):
    for m in (2, 3, 4):
        row = {r["method"]: r for r in sweep.rows if r["m"] == m}
        # same roots: Roger's per-term lags contain the minimum-state ones
        assert row["roger"]["eps_total"] <= row["als"]["eps_total"] * (1 + 1e-9)
        assert row["nlp_fixed"]["eps_total"] <= row["als"]["eps_total"] * (1 + 1e-6)
        assert row["nlp_free"]["eps_total"] <= row["nlp_fixed"]["eps_total"] * (1 + 1e-6)


def test_needed_lag_states(sweep):
    free = [r for r in sweep.table("nlp_free") if r["eps_total"] <= 0.03]
    assert sweep.needed["nlp_free"] == min(r["n_lag_states"] for r in free)
    assert set(sweep.needed) == {"roger", "als", "nlp_fixed", "nlp_free"}


def test_any_executor_gives_the_same_rows(sweep):
    p = problems.load("typical_section")
    with ThreadPoolExecutor(max_workers=2) as ex:
        threaded = compare(p.aero, lags=[2, 3, 4], target=0.03, executor=ex)
    serial = compare(p.aero, lags=[2, 3, 4], target=0.03, executor=SerialExecutor())
    for a, b, c in zip(sweep.rows, threaded.rows, serial.rows, strict=True):
        assert a["eps_total"] == b["eps_total"] == c["eps_total"]


def test_process_pool_default():
    p = problems.load("typical_section")
    res = compare(p.aero, lags=[2, 3], methods=["als", "roger"], jobs=2)
    assert len(res.rows) == 4


def test_bad_compare_input():
    d = problems.load("typical_section").aero
    with pytest.raises(ValueError, match=r"unknown method\(s\) \['els'\]"):
        compare(d, lags=[2], methods=["els"])
    with pytest.raises(ValueError, match=r"lags must be positive integers"):
        compare(d, lags=[0, 2])


def test_cli_compare_json():
    r = subprocess.run([sys.executable, "-m", "msopt", "compare", "typical_section",
                        "--lags", "2:3", "--methods", "als,roger", "--target", "0.1", "--jobs",
                        "1", "--json"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert len(out["rows"]) == 4 and out["needed"]["als"] == 3


def test_a_problem_brings_its_recommended_constraints():
    """compare(problem) fits with the problem's constraints, as run_fit and the CLI do
    (HA145B: k_f = k_g = 1.0), and gives the rows of compare(problem.aero, constraints=)."""
    p = problems.load("ha145b")
    a = compare(p, lags=[2], methods=["als"], jobs=1)
    b = compare(p.aero, lags=[2], methods=["als"], jobs=1, constraints=p.constraints)
    assert a.rows[0].eps_total == b.rows[0].eps_total
    assert a.rows[0].max_constraint_violation < 1e-9
    plain = compare(p.aero, lags=[2], methods=["als"], jobs=1)  # library default constraints
    assert plain.rows[0].eps_total < a.rows[0].eps_total  # fewer constraints, lower eps_t
