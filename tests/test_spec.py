"""One typed fit specification (msopt.FitSpec) behind the problem file, the command line,
compare and run_fit: each option is defined once (invariants, not numbers)."""

from __future__ import annotations

import re
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest

import problems
from msopt import FitSpec, fit_nlp, run_fit
from msopt.cli import _parser
from msopt.problemfile import ProblemFileError, parse_spec

README = Path(__file__).resolve().parents[1] / "README.md"
NON_DEFAULT = {"free_roots": True, "starts": 3, "seed": 4, "root_bounds": (-3.0, -0.01),
               "min_gap": 0.25, "max_cycles": 7, "rtol": 1e-3, "warm_start_cycles": 9,
               "max_iter": 11, "tol": 1e-6, "varpro_max_iter": 5, "blas_threads": 0,
               "preserve_flutter": "first",
               "extra": (object(),)}


def _fit_args(*argv):
    return _parser().parse_args(["fit", "ha145b", *argv])


def test_every_field_is_a_problem_file_key_a_flag_and_documented():
    schema = FitSpec.toml_schema()
    help_text = _parser()._subparsers._group_actions[0].choices["fit"].format_help()
    readme = README.read_text(encoding="utf-8")
    block = readme[readme.index("[fit]  "):readme.index("[[fit.extra]]  ")]
    for f in fields(FitSpec):
        assert f.name in schema
        assert re.search(rf"^{f.name} = ", block, flags=re.M) or f.name in ("roots", "extra"), \
            f"README's [fit] example lacks {f.name}"
        if f.name != "extra":
            assert f"--{f.name.replace('_', '-')}" in help_text


def test_cli_flags_map_onto_the_spec():
    args = _fit_args("--method", "nlp", "--lags", "4", "--no-free-roots", "--max-iter", "7",
                     "--max-cycles", "20")
    assert FitSpec.from_args(args) == FitSpec(n_roots=4, free_roots=False, max_iter=7,
                                              max_cycles=20)
    assert FitSpec.from_args(_fit_args()) == FitSpec()  # no flag: every default
    assert FitSpec.from_args(_fit_args("--roots=-0.1,-0.5")).roots == (-0.1, -0.5)


def test_problem_file_maps_onto_the_spec_with_old_names_accepted():
    text = '[data]\nsource = "ha145b"\n[fit]\nlags = 4\nals_max_iter = 20\nmax_iter = 9\n'
    assert parse_spec(text).fit == FitSpec(n_roots=4, max_cycles=20, max_iter=9)
    with pytest.raises(ProblemFileError, match="gives 'n_roots' twice"):
        parse_spec('[data]\nsource = "x"\n[fit]\nlags = 4\nn_roots = 4\n')
    with pytest.raises(ProblemFileError, match=r"'fit.starts' \(line 5\): fit starts = 3 "
                                               r"applies to method nlp, not 'als'"):
        parse_spec('[data]\nsource = "x"\n[fit]\nmethod = "als"\nstarts = 3\n')
    with pytest.raises(ProblemFileError, match=r"'fit.max_iter' \(line 4\) must be an integer"):
        parse_spec('[data]\nsource = "x"\n[fit]\nmax_iter = "many"\n')


@pytest.mark.parametrize("name", [f.name for f in fields(FitSpec) if f.metadata["methods"]])
def test_an_option_of_another_method_is_refused(name):
    applies = next(f.metadata["methods"] for f in fields(FitSpec) if f.name == name)
    other = next(m for m in ("roger", "als", "nlp") if m not in applies)
    with pytest.raises(ValueError, match=rf"fit {name} = .* applies to method"):
        FitSpec(method=other, **{name: NON_DEFAULT[name]})


@pytest.mark.parametrize("kw, message", [
    ({"method": "pade"}, "method must be one of nlp, als, roger"),
    ({"n_roots": 0}, "n_roots must be an integer >= 1"),
    ({"n_roots": 3, "roots": (-0.1,)}, "n_roots or fit roots, not both"),
    ({"root_bounds": (-0.1, -2.0)}, "root_bounds must be"),
    ({"min_gap": -1.0}, "min_gap must be >= 0"),
    ({"free_roots": False, "starts": 2}, "starts = 2 applies to free roots"),
    ({"rtol": -1.0}, "rtol must be >= 0"),
    ({"tol": 0.0}, "tol must be > 0"),
    ({"preserve_flutter": "yes"}, "preserve_flutter must be one of none, all, first"),
])
def test_bad_values_are_refused_at_construction(kw, message):
    with pytest.raises(ValueError, match=message):
        FitSpec(**kw)


def test_run_fit_is_the_fit_functions_with_the_problem_constraints():
    """The same numbers as calling fit_nlp directly (run_fit only routes the options);
    the problem's recommended constraints are applied."""
    p = problems.load("typical_section")
    res = run_fit(p, FitSpec(n_roots=3, starts=2, seed=1))
    ref = fit_nlp(p.aero, lags=3, constraints=p.constraints, free_roots=True, starts=2,
                  seed=1)
    assert res.eps_total == ref.eps_total
    np.testing.assert_array_equal(res.roots, ref.roots)
    assert res.als_eps_total > res.eps_total


def test_tol_reaches_ipopt():
    """A looser Ipopt tolerance from the problem file stops HA145B m = 6 earlier."""
    p = problems.load("ha145b")
    loose = run_fit(p, parse_spec('[data]\nsource = "ha145b"\n[fit]\ntol = 1e-4\n').fit)
    tight = run_fit(p, FitSpec())
    assert loose.success and tight.success and loose.nit < tight.nit
    assert tight.eps_total <= loose.eps_total


def test_max_iter_of_a_problem_file_reaches_ipopt():
    p = problems.load("typical_section")
    spec = parse_spec('[data]\nsource = "typical_section"\n[fit]\nn_roots = 3\n'
                      'max_iter = 4\nvarpro_max_iter = 0\n').fit  # from ALS: capped
    with pytest.warns(RuntimeWarning, match="Maximum_Iterations_Exceeded"):
        res = run_fit(p, spec)
    assert res.solver_status == "Maximum_Iterations_Exceeded" and res.nit == 4
    als = run_fit(p, FitSpec(method="als", n_roots=3, max_cycles=6, rtol=1e-12))
    assert als.nit == 6 and als.status == "cycle cap"


def test_problems_come_from_the_registry_not_an_import(monkeypatch):
    """msopt looks names up in the msopt.problems entry points (the bundled package is
    one collection); no module of the library imports the problems package."""
    import types

    import msopt
    from msopt import load_problem, registry

    src = Path(msopt.__file__).parent
    for path in src.rglob("*.py"):
        assert not re.search(r"^\s*(import problems|from problems)", path.read_text(),
                             flags=re.M), path
    p = problems.load("typical_section")
    mine = types.SimpleNamespace(available=lambda: ["my_wing"], load=lambda name: p,
                                 describe=lambda name: "a wing of mine")
    bundled = registry.collections()
    assert [n for n, _ in bundled] == ["bundled"]
    monkeypatch.setattr(registry, "collections", lambda: bundled + (("mine", mine),))
    assert load_problem("my_wing") is p and registry.describe("my_wing") == "a wing of mine"
    assert registry.names()[-1] == "my_wing" and "ha145b" in registry.names()
    with pytest.raises(ValueError, match="neither a bundled problem .*my_wing"):
        load_problem("nowhere")


def test_blas_threads_of_a_problem_file_and_flag_reach_the_fit(blas_at_two_threads):
    """``[fit] blas_threads`` / ``--blas-threads``: the BLAS thread count in Ipopt's MUMPS
    during the fit (checked from inside the fit with CasADi's OpenBLAS), restored after."""
    spec = parse_spec('[data]\nsource = "fighter"\n[fit]\nn_roots = 2\nblas_threads = 0\n').fit
    assert spec.nlp_settings().blas_threads == 0
    assert FitSpec.from_args(_fit_args("--blas-threads", "0")).blas_threads == 0
    assert FitSpec().nlp_settings().blas_threads == 1
    with pytest.raises(ValueError, match="fit blas_threads must be an integer >= 0"):
        FitSpec(blas_threads=-1)
    blas = blas_at_two_threads
    seen = []
    fit_nlp(problems.load("fighter").aero, lags=2, settings=spec.nlp_settings(),
            callback=lambda i, n, rec: seen.append(blas.openblas_get_num_threads()))
    assert seen == [2] and blas.openblas_get_num_threads() == 2
