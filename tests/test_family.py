"""The family fit (shared roots and E over tables at several Mach numbers) and its
state-space model family: invariants on small tables (the typical section with a
synthetic Mach dependence, exact minimum-state families)."""

import numpy as np
import pytest
from scipy.interpolate import CubicSpline
from scipy.io import loadmat

from msopt import AeroData, Constraints, Structure
from msopt.ase import ase_model, direct_response
from msopt.family import ModelFamily, ModelGrid, mach_weights
from msopt.fit import FamilyFit, evaluate_approximation, fit_family, fit_nlp
from msopt.fit.varpro import refine_lags_and_roots, refine_shared_roots
from msopt.flight import FlightCondition
from msopt.flutter import pk_flutter
from msopt.mach import MachTables
from msopt.problem import Problem
from msopt.weights import PhysicalWeighting, normalized_weights
from problems import typical_section
from problems.typical_section import PARAMS, section_Q

MACHS = (0.3, 0.45, 0.6, 0.75)


def section_family(machs=MACHS):
    """The typical section with a synthetic Mach dependence (Prandtl-Glauert factor on
    the forces and on the reduced frequency): a family that no shared E fits exactly."""
    p = typical_section.load()
    tabs = []
    for m in machs:
        beta = np.sqrt(1.0 - m**2)
        Q = section_Q(p.aero.k / beta, a=PARAMS["a"], b=PARAMS["b"]) / beta
        tabs.append(p.aero.replace(Q=Q, mach=m))
    return p, MachTables(tabs)


@pytest.fixture(scope="module")
def family():
    p, tabs = section_family()
    # matched at k = 0.4, next to the flutter point (k = 0.44), as the transport's
    fam = fit_family(tabs, lags=3, constraints=Constraints(kf=0.4, kg=0.4))
    return p, tabs, fam


def test_identical_tables_give_the_single_fit():
    """Invariant: the stack of n copies of one table has n times its objective, so the
    family fit of identical tables is the fit of the table (same roots, same
    approximation at every Mach number, same eps_t each)."""
    p = typical_section.load()
    tabs = MachTables([p.aero.replace(mach=m) for m in (0.5, 0.6, 0.7)])
    fam = fit_family(tabs, lags=3, constraints=p.constraints)
    one = fit_nlp(p.aero, lags=3, constraints=p.constraints, free_roots=True)
    assert fam.success and one.success
    np.testing.assert_allclose(fam.roots, one.roots, rtol=1e-6)
    np.testing.assert_allclose(fam.eps_per_mach, one.eps_total, rtol=1e-6)
    k = np.linspace(0.0, 2.0, 9)
    scale = np.abs(p.aero.Q).max()
    for f in fam.fits:
        np.testing.assert_allclose(f.evaluate(k), one.evaluate(k), rtol=0, atol=1e-6 * scale)


def _exact_family(machs, m=3, seed=1):
    """Tables of a known minimum-state family: R and E shared, D and A0-A2 quadratic in
    the Mach number (A2 = 0 on the gust column)."""
    rng = np.random.default_rng(seed)
    n_s, n_c, n_g = 3, 1, 1
    n_r, n_col = n_s + n_c, n_s + n_c + n_g
    R = np.array([-0.15, -0.6, -1.6])[:m]
    E = rng.normal(size=(m, n_col))
    coef = {n: rng.normal(size=(3,) + s) for n, s in
            (("D", (n_r, m)), ("A0", (n_r, n_col)), ("A1", (n_r, n_col)),
             ("A2", (n_r, n_col)))}
    coef["A2"][..., n_s + n_c:] = 0.0
    k = np.array([0.0, 0.05, 0.1, 0.2, 0.4, 0.7, 1.0, 1.5, 2.0])
    tabs, mats = [], []
    for M in machs:
        x = M - 0.6
        mat = {n: c[0] + x * c[1] + x**2 * c[2] for n, c in coef.items()}
        Q = evaluate_approximation(mat["A0"], mat["A1"], mat["A2"], mat["D"], E, R, k)
        tabs.append(AeroData(k=k, Q=Q, b=1.0, mach=M, n_s=n_s, n_c=n_c, n_g=n_g))
        mats.append(mat)
    return MachTables(tabs), R, E, mats


def test_an_exact_family_is_fitted_exactly():
    """Tables made by a family with shared R and E are fitted to round-off at those
    roots (fixed), with each Mach number's D E products recovered."""
    tabs, R, E, mats = _exact_family((0.4, 0.5, 0.6, 0.7, 0.8))
    fam = fit_family(tabs, roots=R, free_roots=False)
    scale = max(float(np.sqrt(np.sum((normalized_weights(t) * np.abs(t.Q)) ** 2)))
                for t in tabs)
    assert fam.success
    assert fam.eps_per_mach.max() < 1e-7 * scale
    for f, mat in zip(fam.fits, mats, strict=True):
        for p in range(R.size):  # the lag term of each root, gauge-free
            np.testing.assert_allclose(np.outer(f.D[:, p], f.E[p]),
                                       np.outer(mat["D"][:, p], E[p]), atol=1e-6)


def test_mach_weights_are_those_of_the_table_interpolation(family):
    """The weights of the model interpolation reproduce MachTables.at (scipy's spline of
    the tables, written independently) to round-off, cubic and linear."""
    _, tabs, _ = family
    Q = np.stack([t.Q for t in tabs])
    for kind in ("cubic", "linear"):
        for m in (0.3, 0.41, 0.6, 0.74):
            c = mach_weights(tabs.machs, m, kind=kind)
            np.testing.assert_allclose(np.tensordot(c, Q, axes=1), tabs.at(m, kind=kind).Q,
                                       rtol=0, atol=1e-13 * np.abs(Q).max())


def _structure():
    return typical_section.structure()


def test_the_model_at_a_fitted_mach_is_that_machs_model(family):
    p, _, fam = family
    mf = ModelFamily(fam, p.structure)
    fc = FlightCondition(p.rho, 150.0)
    for mach, f in zip(fam.machs, fam.fits, strict=True):
        assert mf.approximation(mach) is f
        ref = ase_model(f, p.structure, fc)
        got = mf.model(mach, fc)
        for key in ("A", "B", "C", "D"):
            np.testing.assert_array_equal(getattr(got, key), getattr(ref, key))


def test_interpolated_model_has_the_interpolated_forces(family):
    """Frequency-response identity: the model at a Mach number between the fitted ones
    against the response built from the fitted approximations interpolated in Mach by
    scipy's spline (independent of msopt.family), at frequencies across the table."""
    p, tabs, fam = family
    mach = 0.52
    fc = FlightCondition(p.rho, 150.0)
    machs = fam.machs

    def q_interp(k):
        vals = np.stack([f.evaluate([k])[0] for f in fam.fits])
        return CubicSpline(machs, vals, axis=0, bc_type="not-a-knot")(mach)

    d = tabs[0]
    omega = np.array([5.0, 40.0, 90.0, 160.0, 300.0])
    ref = direct_response(q_interp, p.structure, fc, omega, b=d.b, n_s=d.n_s, n_c=d.n_c,
                          n_g=d.n_g, n_h=d.n_h, modal_outputs=True)
    model = ModelFamily(fam, p.structure).model(mach, fc, modal_outputs=True)
    assert model.n_states == 2 * d.n_s + fam.n_lag_states  # the family's states
    G = model.signal_response(omega)
    np.testing.assert_allclose(G, ref, rtol=0, atol=1e-9 * np.abs(ref).max())


def test_interpolated_approximation_meets_the_interpolated_tables_constraints(family):
    """Invariant: the match constraints are linear in the data and the approximation is
    linear in D and A, so the interpolated fit matches the interpolated table exactly."""
    _, _, fam = family
    mf = ModelFamily(fam, _structure())
    a = mf.approximation(0.52)
    assert a.method == "family"
    scale = float(np.abs(a.data.Q).max())
    assert a.max_constraint_violation < 1e-11 * scale
    assert a.n_lag_states == fam.n_lag_states


def test_flutter_at_against_pk_on_the_tables(family):
    """flutter_at (state space on the family's model) against p-k on the table at a
    fitted Mach number and on the interpolated table between: within the fit's error."""
    p, tabs, fam = family
    mf = ModelFamily(fam, p.structure)
    V = np.linspace(100.0, 260.0, 9)
    for mach, table in ((0.45, tabs[1]), (0.52, tabs.at(0.52))):
        pk = pk_flutter(table, p.structure, rho=p.rho, velocities=V).first()
        fa = mf.flutter_at(mach, p.rho, V)
        assert fa.found and fa.mach == mach and fa["speed"] == fa.speed
        assert abs(fa.speed / pk.speed - 1) < 5e-3
        assert abs(fa.frequency_rad_s / pk.frequency_rad_s - 1) < 5e-3
    low = mf.flutter_at(0.45, p.rho, np.linspace(20.0, 60.0, 3))
    assert not low.found and low.speed is None and "no flutter" in low.message


def test_family_save_load_round_trip(family, tmp_path):
    _, _, fam = family
    path = fam.save(tmp_path / "family.npz")
    back = FamilyFit.load(path)
    assert back.summary() == fam.summary()
    np.testing.assert_array_equal(back.machs, fam.machs)
    for a, b in zip(back.fits, fam.fits, strict=True):
        for key in ("A0", "A1", "A2", "D", "E", "R", "weights"):
            np.testing.assert_array_equal(a[key], b[key])
        np.testing.assert_array_equal(a.data.Q, b.data.Q)
        assert a.data.mach == b.data.mach
    np.testing.assert_array_equal(back.tables.machs, fam.machs)
    with pytest.raises(ValueError, match="not a msopt family fit file"):
        FamilyFit.load(fam.fits[0].save(tmp_path / "one.npz"))


def test_grid_export_round_trips(family, tmp_path):
    p, _, fam = family
    mf = ModelFamily(fam, p.structure)
    machs = [0.3, 0.52, 0.75]
    flights = [FlightCondition(p.rho, v) for v in (100.0, 150.0, 200.0)]
    grid = mf.grid(flights, machs)
    assert isinstance(grid, ModelGrid)
    z = np.load(grid.save_npz(tmp_path / "grid.npz"))
    assert str(z["parameter"]) == "mach"
    np.testing.assert_array_equal(z["mach"], machs)
    np.testing.assert_array_equal(z["V"], [100.0, 150.0, 200.0])
    for i, x in enumerate(grid.models):
        for key in ("A", "B", "C", "D"):
            np.testing.assert_array_equal(z[key][i], getattr(x, key))
    assert list(z["state_labels"]) == list(grid.models[0].state_labels)
    mat = loadmat(grid.save_mat(tmp_path / "grid.mat"))
    np.testing.assert_array_equal(mat["A"], z["A"])
    assert [str(s[0]) for s in mat["input_labels"].ravel()] == list(z["input_labels"])
    assert str(mat["parameter"][0]) == "mach"
    sys = grid.to_control()
    assert len(sys) == 3 and sys[1].name == "ase_M0_52"
    np.testing.assert_array_equal(sys[1].A, grid.models[1].A)
    assert sys[0].output_labels == list(grid.models[0].output_labels)
    one = mf.grid(FlightCondition(p.rho, 150.0))  # one condition, the fitted Mach numbers
    np.testing.assert_array_equal(one.machs, fam.machs)


def test_bad_inputs(family):
    p, tabs, fam = family
    mf = ModelFamily(fam, p.structure)
    with pytest.raises(ValueError, match=r"mach = 0\.2 is outside the family's Mach numbers "
                                         r"0\.3 \.\. 0\.75"):
        mf.approximation(0.2)
    with pytest.raises(ValueError, match="outside"):
        mf.flutter_at(0.8, p.rho, [100.0, 200.0])
    with pytest.raises(ValueError, match=r"mach = 0\.5 is not one of the family's"):
        fam.fit_at(0.5)
    with pytest.raises(ValueError, match="has no tables at several Mach numbers"):
        fit_family(p, lags=3)
    with pytest.raises(TypeError, match="MachTables or a Problem"):
        fit_family(tabs[0], lags=3)
    with pytest.raises(ValueError, match="physical weighting is not supported"):
        fit_family(tabs, lags=3, weighting=PhysicalWeighting(
            structure=p.structure, flight=FlightCondition(p.rho, 100.0)))
    with pytest.raises(ValueError, match="weighting must be 'normalized' or 'none'"):
        fit_family(tabs, lags=3, weighting=np.ones(tabs[0].Q.shape))
    with pytest.raises(TypeError, match="constraints must be a msopt.Constraints"):
        fit_family(tabs, lags=3, constraints=Constraints().resolve(tabs[0]))
    with pytest.raises(ValueError, match="1 flight conditions for 2 Mach numbers"):
        mf.grid([FlightCondition(p.rho, 100.0)], [0.3, 0.4])
    with pytest.raises(ValueError, match="kind must be"):
        ModelFamily(fam, p.structure, kind="spline")
    other = fit_nlp(tabs[1], lags=3, free_roots=True)
    mixed = FamilyFit(**{**{f: getattr(fam, f) for f in fam.__dataclass_fields__},
                         "fits": (fam.fits[0], other, *fam.fits[2:])})
    with pytest.raises(ValueError, match="not a family with shared lag states"):
        ModelFamily(mixed, p.structure)
    with pytest.raises(TypeError, match="Structure"):
        ModelFamily(fam, None)
    from msopt.cli import _family_of  # --machs of msopt compare

    prob = Problem(aero=tabs[1], tables=tabs)
    assert _family_of(prob, "0.3,0.75").machs.tolist() == [0.3, 0.75]
    for text, msg in (("0.5", "--machs needs at least 2 Mach numbers"),
                      ("0.75,0.3", "--machs must be .* increasing"),
                      ("0.3,0.5", r"--machs: mach = 0\.5 is not one of the tables'"),
                      ("x,y", "--machs must be 'all' or comma-separated Mach numbers")):
        with pytest.raises(ValueError, match=msg):
            _family_of(prob, text)


def test_problem_tables_and_structure_work_together(family):
    """A Problem with tables brings them and its constraints to the family fit."""
    p, tabs, _ = family
    prob = Problem(aero=tabs[1], structure=p.structure, rho=p.rho, velocities=p.velocities,
                   constraints=Constraints(kf=0.4), tables=tabs)
    fam = fit_family(prob, lags=2)
    kf = int(np.flatnonzero(tabs[0].k == 0.4)[0])
    for f in fam.fits:
        assert (f.constraints.kf_index[:, :2] == kf).all()  # the problem's constraints
        assert f.max_constraint_violation < 1e-9 * np.abs(f.data.Q).max()
    assert isinstance(fam.fits[0].data, AeroData) and fam.fits[0].data.mach == 0.3
    assert isinstance(p.structure, Structure)


def test_shared_roots_projection_of_one_table_is_the_projection():
    """refine_shared_roots with one table is refine_lags_and_roots (the same steps)."""
    p = typical_section.load()
    d = p.aero
    table, W = Constraints().resolve(d), normalized_weights(d)
    R = np.array([-0.1, -0.4, -1.2])
    E = np.random.default_rng(0).normal(size=(3, d.n_cols))
    one = refine_lags_and_roots(d, table, W, R, E, bounds=(-4.0, -0.0005), gap=0.35,
                                max_iter=30)
    sh = refine_shared_roots([(d, table, W)], R, [E], bounds=(-4.0, -0.0005), gap=0.35,
                             max_iter=30)
    assert sh.steps == one.steps
    np.testing.assert_allclose(sh.R, one.R, rtol=1e-12)
    np.testing.assert_allclose(sh.eps[0], one.eps, rtol=1e-12)
    two = refine_shared_roots([(d, table, W)] * 2, R, [E, E], bounds=(-4.0, -0.0005),
                              gap=0.35, max_iter=30)
    np.testing.assert_allclose(two.eps, one.eps, rtol=1e-9)  # two copies: the same optimum
    np.testing.assert_allclose(two.R, one.R, rtol=1e-9)


def test_extra_constraints_per_mach_land_on_their_rows(family):
    """Each Mach number's p-k flutter point kept (PreserveFlutter on its own table): the
    state-space flutter of every Mach number's model is its p-k point to round-off (rows
    moved to the wrong Mach number would miss it)."""
    from msopt.fit import PreserveFlutter
    from msopt.flutter import statespace_flutter

    p, tabs, _ = family
    V = np.linspace(100.0, 260.0, 9)
    pks = [pk_flutter(t, p.structure, rho=p.rho, velocities=V) for t in tabs]
    fam = fit_family(tabs, lags=3, extra=[[PreserveFlutter(r)] for r in pks])
    assert fam.success
    for f, pk in zip(fam.fits, pks, strict=True):
        ref = pk.first()
        assert list(f.extra_violations) == [f"FlutterPoint(V={ref.speed:.6g}, "
                                            f"omega={ref.frequency_rad_s:.6g})"]
        ss = statespace_flutter(f, p.structure, rho=p.rho, velocities=V).first()
        assert ss.speed == pytest.approx(ref.speed, rel=1e-8)
        assert ss.frequency_rad_s == pytest.approx(ref.frequency_rad_s, rel=1e-8)
    with pytest.raises(ValueError, match="one sequence of constraints per Mach number"):
        fit_family(tabs, lags=3, extra=[[PreserveFlutter(pks[0])]])


def test_compare_machs_on_the_command_line(family, tmp_path):
    """msopt compare SOURCE --machs: the family fit against independent fits of each
    table, as JSON (the rows of msopt.compare.compare_family), and its errors."""
    import json
    import subprocess
    import sys

    from msopt.io import write_npz

    p, tabs, _ = family
    src = write_npz(tmp_path / "family.npz",
                    Problem(aero=tabs[1], structure=p.structure, rho=p.rho,
                            velocities=np.linspace(100.0, 260.0, 5), tables=tabs))

    def run(*args):
        return subprocess.run([sys.executable, "-m", "msopt", "compare", str(src), *args],
                              capture_output=True, text=True, timeout=300)

    r = run("--machs", "0.3,0.6,0.75", "--lags", "2", "--kf", "0.4", "--kg", "0.4",
            "--flutter", "--jobs", "1", "--json", "--quiet")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["machs"] == [0.3, 0.6, 0.75]
    rows = {(x["method"], x["mach"]): x for x in out["rows"]}
    assert len(rows) == 6
    for m in out["machs"]:
        fam, ind = rows[("family", m)], rows[("independent", m)]
        assert fam["ratio"] == pytest.approx(fam["eps_total"] / ind["eps_total"], rel=1e-12)
        assert fam["n_lag_states"] == ind["n_lag_states"] == 2
        assert fam["flutter_speed_pct"] is not None and ind["ratio"] is None
    assert len({tuple(rows[("family", m)]["roots"]) for m in out["machs"]}) == 1  # shared
    text = run("--machs", "all", "--lags", "2", "--jobs", "1", "--quiet")
    assert text.returncode == 0 and "family" in text.stdout and "0.45" in text.stdout
    alone = run("--machs", "0.3,0.6", "--lags", "2", "--share", "roots", "--jobs", "1",
                "--json", "--quiet")
    assert alone.returncode == 0, alone.stderr
    rows = {(x["method"], x["mach"]): x for x in json.loads(alone.stdout)["rows"]}
    # roots alone: the family's models share their roots
    assert rows[("family", 0.3)]["roots"] == rows[("family", 0.6)]["roots"]
    for args, msg in ((("--share", "roots"), "applies only to a family fit"),
                      (("--machs", "0.3,0.5", "--methods", "als"), "--methods do not apply"),
                      (("--machs", "all", "--weighting", "physical", "--weight-velocity", "100"),
                       "physical weighting is not supported for a family fit")):
        bad = run(*args)
        assert bad.returncode == 2 and msg in bad.stderr, (args, bad.stderr)


@pytest.fixture(scope="module")
def roots_family():
    p, tabs = section_family()
    fam = fit_family(tabs, lags=3, constraints=Constraints(kf=0.4, kg=0.4), share="roots")
    return p, tabs, fam


def test_roots_only_at_fixed_roots_is_each_tables_own_fit(family):
    """Invariant: with the roots fixed nothing couples the Mach numbers of a roots-only
    family (the block-diagonal stack's blocks off the diagonal are unweighted and fix
    no D or E), so each is its table's own fit at those roots (fit_nlp on that table
    alone)."""
    _, tabs, fam = family
    cons = Constraints(kf=0.4, kg=0.4)
    got = fit_family(tabs, roots=fam.roots, free_roots=False, constraints=cons,
                     share="roots")
    assert got.success and got.share == "roots"
    k = np.linspace(0.0, 2.0, 9)
    for f, t in zip(got.fits, tabs, strict=True):
        one = fit_nlp(t, roots=fam.roots, constraints=cons)
        assert f.eps_total == pytest.approx(one.eps_total, rel=1e-6)
        scale = np.abs(t.Q).max()
        np.testing.assert_allclose(f.evaluate(k), one.evaluate(k), rtol=0, atol=1e-5 * scale)
        assert f.max_constraint_violation < 1e-9 * scale


def test_roots_only_family_models(roots_family, family):
    """Shared roots alone on the section family: every Mach number's eps_t at most that
    of the fit with E shared too (the same problem with fewer unknowns shared, the
    roots a start of it: asserted with 2 % slack for the other local optimum), one set
    of lag states; between the fitted Mach numbers the model is the fit of the
    interpolated table at the family's roots, which meets that table's constraints
    exactly and errs against it no more than the fitted Mach numbers' fits err against
    theirs (a smooth family); the model at a fitted Mach number is that Mach number's;
    flutter at Mach 0.52 within 0.5 % of p-k on the interpolated table."""
    p, tabs, fam = roots_family
    shared_e = family[2]
    assert fam.success and fam.n_lag_states == 3
    assert (fam.eps_per_mach <= 1.02 * shared_e.eps_per_mach).all()
    assert not np.array_equal(fam.fits[0].E, fam.fits[1].E)
    for f in fam.fits:  # the gauge: balanced per root
        np.testing.assert_allclose(np.linalg.norm(f.D, axis=0), np.linalg.norm(f.E, axis=1),
                                   rtol=1e-12)
    mf = ModelFamily(fam, p.structure)
    assert mf.approximation(0.45) is fam.fits[1]
    a = mf.approximation(0.52)
    assert a.max_constraint_violation < 1e-11 * float(np.abs(a.data.Q).max())
    assert a.eps_total <= fam.eps_per_mach[:3].max()
    V = np.linspace(100.0, 260.0, 9)
    pk = pk_flutter(tabs.at(0.52), p.structure, rho=p.rho, velocities=V).first()
    fa = mf.flutter_at(0.52, p.rho, V)
    assert abs(fa.speed / pk.speed - 1) < 5e-3
    assert abs(fa.frequency_rad_s / pk.frequency_rad_s - 1) < 5e-3


def test_roots_only_save_load_and_bad_inputs(roots_family, tmp_path):
    _, tabs, fam = roots_family
    back = FamilyFit.load(fam.save(tmp_path / "family.npz"))
    assert back.share == "roots" and back.summary() == fam.summary()
    for a, b in zip(back.fits, fam.fits, strict=True):
        np.testing.assert_array_equal(a.E, b.E)
    with pytest.raises(ValueError, match="share must be 'E' .* or 'roots'"):
        fit_family(tabs, lags=3, share="D")
    with pytest.raises(ValueError, match="share='roots' takes one start and no extra"):
        fit_family(tabs, lags=3, share="roots", starts=2)
    from msopt.compare import compare_family

    with pytest.raises(ValueError, match="compare_family: share must be 'E' or 'roots'"):
        compare_family(tabs, lags=(3,), share="D")
