"""Bad input refused with a message that names the field, where values used to be
coerced or silently changed: complex arrays, non-symmetric matrices, strings and
fractions where integers or numbers are meant, non-finite evaluation points, absurd sweep
sizes, an OUTPUT4 file read with the wrong number of k, an unstable exported model."""

import json
import subprocess
import sys

import numpy as np
import pytest

import problems
from msopt import Constraints, SpeedSweep, fit_als
from msopt.aero import Structure
from msopt.problem import Problem


def run(*args):
    return subprocess.run([sys.executable, "-m", "msopt", *args], capture_output=True,
                          text=True, timeout=120)


@pytest.fixture(scope="module")
def section():
    return problems.load("typical_section")


@pytest.mark.parametrize("make, message", [
    (lambda p: fit_als(p.aero, lags=2.5), r"lags must be an integer >= 1 .*got 2.5"),
    (lambda p: fit_als(p.aero, lags="6"), r"lags must be an integer >= 1 .*got '6'"),
    (lambda p: fit_als(p.aero, lags=0), r"lags must be an integer >= 1"),
    (lambda p: fit_als(p.aero, lags=True), r"lags must be an integer >= 1"),
    (lambda p: Constraints(kf="1.0"), r"kf must be a positive tabulated k \(a number\), got "
                                      r"'1.0'"),
    (lambda p: Constraints(kg=True), r"kg must be a positive tabulated k"),
    (lambda p: Problem(aero=p.aero, rho="abc"), r"Problem.rho \(air density\) must be a "
                                                r"number, got 'abc'"),
    (lambda p: Structure(M=np.eye(2) * (1 + 1j), K=np.eye(2)), r"M must be real numbers, got "
                                                                r"complex"),
    (lambda p: Structure(M=np.eye(2), K=np.array([[1.0, 0.5], [0.0, 1.0]])),
     r"K must be symmetric: largest \|K - K\^T\| is 0.5"),
    (lambda p: p.aero.replace(k=p.aero.k + 1e-3j), r"k must be real numbers, got complex"),
    (lambda p: fit_als(p.aero, lags=2).evaluate([0.1, np.nan]), r"k must be finite real"),
    (lambda p: SpeedSweep(1.0, np.linspace(1.0, 2.0, 200_001)), r"at most 100000 speeds"),
])
def test_bad_api_values(section, make, message):
    with pytest.raises(ValueError, match=message):
        make(section)


def test_complex_mass_in_an_npz_is_refused(tmp_path):
    p = problems.load("typical_section")
    np.savez(tmp_path / "c.npz", k=p.aero.k, Q=p.aero.Q, b=p.aero.b, n_s=2, n_g=1,
             M=np.eye(2) + 0.1j, K=np.eye(2))
    r = run("fit", str(tmp_path / "c.npz"), "--lags", "2", "--method", "als")
    assert r.returncode == 2 and "M must be real numbers, got complex values" in r.stderr


def test_op4_with_the_wrong_number_of_k_names_it():
    from problems import ha145b

    r = run("fit", str(ha145b.PATH), "--k", "0.1,0.2", "--b", "65.6")
    assert r.returncode == 2
    assert "with the 2 k values given, blocks of 10 x 35" in r.stderr
    assert "7 k values would give square blocks" in r.stderr


def test_huge_sweep_is_refused_before_any_work():
    r = run("flutter", "ha145b", "--velocities", "6000:9000:100000000")
    assert r.returncode == 2 and "N must be 2 to 100000 speeds" in r.stderr


def test_unstable_exported_model_is_said(tmp_path):
    toml = tmp_path / "u.toml"
    toml.write_text('[data]\nsource = "typical_section"\n[fit]\nlags = 2\n[flight]\n'
                    'reference_velocity = 300.0\n[output]\nfigures = false\nreport = false\n')
    r = run("build", str(toml), "--out", str(tmp_path / "out"))
    assert r.returncode == 0, r.stderr
    assert r.stderr.count("unstable at its reference speed V = 300") == 1
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["model"]["stable"] \
        is False


@pytest.mark.parametrize("args, message", [
    (("--free-roots", "--no-free-roots"), "--free-roots / --no-free-roots: given twice"),
    (("--a2-zero", "--a2-zero"), "--a2-zero / --no-a2-zero: given twice"),
    (("--kf", "1.0", "--no-kf"), "argument --no-kf: not allowed with argument --kf"),
    (("--no-k0", "--k0-tol", "1e-3"), "--k0-tol (which first k counts as k = 0) applies to "
                                      "the k = 0 match"),
])
def test_conflicting_flags_are_refused(args, message):
    r = run("fit", "ha145b", "--lags", "2", *args)
    assert r.returncode == 2 and message in r.stderr, r.stderr


def test_negative_lists_need_no_equals_sign():
    r = run("fit", "ha145b", "--lags", "2", "--root-bounds", "-4,-0.001", "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["fit_spec"]["root_bounds"] == [-4.0, -0.001]
    r = run("fit", "ha145b", "--roots", "-0.1,-0.5", "--method", "als", "--json")
    assert r.returncode == 0 and json.loads(r.stdout)["roots"] == [-0.1, -0.5]
