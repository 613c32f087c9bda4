"""Root-optimization studies (msopt.roots, msopt roots).

References: the spacing rules are their formulas (the paper's on the fighter: roots
between -0.1 and -5.0 for k up to 2.5, Karpel 1990, text of Fig. 1); the invariants
of a study: a fixed-rule row is the NLP at those roots, the best of seeded starts is
no worse than its first start (the one-start row), a free root at an optimum has no
sensitivity, a root held by a constraint has one of the sign that pushes on it.
"""

import json
import subprocess
import sys

import numpy as np
import pytest

import problems
from msopt.fit import fit_nlp
from msopt.roots import RULES, root_study, spacing_rule


def test_spacing_rules():
    f = problems.load("fighter").aero  # k_max = 2.5
    np.testing.assert_allclose(spacing_rule(f, 2, "paper"), [-0.1, -5.0])
    np.testing.assert_allclose(spacing_rule(f, 3, "roger"), [-2.5 / 3, -1.25, -2.5])
    np.testing.assert_allclose(spacing_rule(f, 3, "quadratic"),
                               -1.7 * 2.5 * np.array([1, 4, 9]) / 16)
    np.testing.assert_allclose(spacing_rule(f, 2, "geometric"), [-0.125, -2.5])
    with pytest.raises(ValueError, match="unknown spacing rule 'even'"):
        spacing_rule(f, 2, "even")


def test_study_rows_are_the_fits_they_name():
    p = problems.load("ha145b")
    st = root_study(p, lags=[3], starts=3, jobs=1)
    assert [r.rule for r in st.rows] == [*RULES, "optimized", "multistart"]
    by = {r.rule: r for r in st.rows}
    for rule in RULES:
        ref = fit_nlp(p.aero, roots=spacing_rule(p.aero, 3, rule), constraints=p.constraints)
        assert by[rule].eps_total == pytest.approx(ref.eps_total, rel=1e-9)
        np.testing.assert_array_equal(by[rule].roots, spacing_rule(p.aero, 3, rule))
    one, multi = by["optimized"], by["multistart"]
    # (the start records hold Ipopt's own eps_t; the result is polished to round-off)
    assert multi.starts_eps[0] == pytest.approx(one.eps_total, rel=1e-8)
    assert multi.eps_total == pytest.approx(min(multi.starts_eps), rel=1e-8)
    assert multi.eps_total <= one.eps_total * (1 + 1e-8)
    # a free root has no first-order effect; held ones push against their constraint
    # (outward: d eps_t / d log(-r) < 0 for a root on the lower bound)
    for act, s in zip(one.root_activity, one.sensitivity, strict=True):
        if act == "free":
            assert abs(s) <= 1e-4 * max(abs(x) for x in one.sensitivity)
        if act.startswith("lower bound"):
            assert s < 0
    d = st.to_dict()
    assert json.loads(json.dumps(d))["rows"][0]["rule"] == "geometric"


def test_study_validates_before_any_work():
    p = problems.load("typical_section")
    with pytest.raises(ValueError, match=r"unknown spacing rule\(s\) \['even'\]"):
        root_study(p, lags=[2], rules=["even"], jobs=1)
    with pytest.raises(ValueError, match="starts must be an integer >= 1, got 0"):
        root_study(p, lags=[2], starts=0, jobs=1)
    with pytest.raises(ValueError, match="lags must be positive integers"):
        root_study(p, lags=[0], jobs=1)


def test_cli_roots_writes_a_whole_directory(tmp_path):
    """The study's directory is replaced as a whole (an earlier study's files go), one
    writer at a time; a directory holding other files is refused and left as it is."""
    out = tmp_path / "study"
    out.mkdir()
    (out / "roots.json").write_text("{}")  # an earlier study's
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("a user's file")
    cmd = [sys.executable, "-m", "msopt", "roots", "typical_section", "--lags", "2",
           "--starts", "2", "--jobs", "1", "--json", "--quiet"]
    r = subprocess.run(cmd + ["--out", str(tmp_path / "mine")], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 2 and "notes.txt" in r.stderr, r.stderr
    assert sorted(p.name for p in (tmp_path / "mine").iterdir()) == ["notes.txt"]
    r = subprocess.run(cmd + ["--out", str(out)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout)
    assert sorted(p.name for p in out.iterdir()) == ["roots.json", "roots.png"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine", "study"]  # no lock left
    assert json.loads((out / "roots.json").read_text())["rows"] == res["rows"]
    assert {row["rule"] for row in res["rows"]} == {*RULES, "optimized", "multistart"}
    r = subprocess.run([sys.executable, "-m", "msopt", "roots", "typical_section",
                        "--rules", "geometric,even"], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 2 and "unknown spacing rule(s) ['even']" in r.stderr
