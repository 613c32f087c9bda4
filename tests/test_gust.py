"""Gust response and loads (msopt.gust): the model's time-domain response against the
table's frequency-domain solution, continuous turbulence, the CS-25.341 gust, the gust
acceleration input w'', and a quasi-steady plunge check against its analytic solution.

References: CS-25.341(a) (EASA Certification Specifications for Large Aeroplanes,
Amendment 27: U_ref 17.07 m/s EAS at sea level, 13.41 m/s at 4572 m, 6.36 m/s at
18288 m; U_ds = U_ref F_g (H / 107)^(1/6), H from 9 to 107 m; the 1 - cos profile);
CS-25.341(b) (von Karman spectrum, L = 762 m).
"""

import warnings
from pathlib import Path

import numpy as np
import pytest

import problems
from msopt import Constraints, FitSpec, FlightCondition, Structure, ase_model, fit_als, fit_nlp
from msopt.aero import AeroData
from msopt.ase import direct_response
from msopt.devices import Sensor
from msopt.gust import (
    DiscreteGust,
    design_gusts,
    discrete_gust_loads,
    dryden_psd,
    model_gust_response,
    pratt_load_factor,
    reference_gust_velocity,
    table_gust_response,
    turbulence_response,
    von_karman_psd,
)
from msopt.spec import run_fit
from problems import transport

V_REF = 210.0  # m/s, the transport problem file's reference speed (rho = 0.55 kg/m^3)


@pytest.fixture(scope="module")
def tr():
    """The transport, its problem file's fit (10 free roots) and the model with its
    monitor stations."""
    p = problems.load("transport")
    stations = transport.monitor_stations()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        fit = run_fit(p, FitSpec(n_roots=10))
    fc = FlightCondition(p.rho, V_REF)
    model = ase_model(fit, p.structure, fc, sensors=list(stations))
    return p, stations, fit, fc, model


def test_cs25_reference_gust_velocity_and_design_gusts():
    assert reference_gust_velocity(0.0) == 17.07
    assert reference_gust_velocity(4572.0) == pytest.approx(13.41)
    assert reference_gust_velocity(18288.0) == pytest.approx(6.36)
    assert reference_gust_velocity(2286.0) == pytest.approx(0.5 * (17.07 + 13.41))
    g = design_gusts([9.0, 107.0], altitude_m=0.0, density_ratio=1.0)
    assert g[1].amplitude == pytest.approx(17.07)
    assert g[0].amplitude == pytest.approx(17.07 * (9.0 / 107.0) ** (1 / 6))
    # true airspeed at altitude: U_EAS / sqrt(sigma); lengths and speeds in inches
    g = design_gusts([107.0], altitude_m=0.0, density_ratio=0.25, Fg=0.5, metre=1 / 0.0254)
    assert g[0].amplitude == pytest.approx(17.07 * 0.5 * 2.0 / 0.0254)
    assert g[0].gradient == pytest.approx(107.0 / 0.0254)
    for bad in ({"gradients": [5.0]}, {"gradients": [9.0], "Fg": 1.5}):
        kw = {"altitude_m": 0.0, "density_ratio": 1.0, **bad}
        with pytest.raises(ValueError, match="gradients|Fg"):
            design_gusts(kw.pop("gradients"), **kw)


def test_gust_spectrum_is_the_transform_of_the_profile():
    g = DiscreteGust(gradient=30.0, amplitude=10.0)
    V, dt = 200.0, 1e-4
    t = dt * np.arange(4096)
    w, w_dot = g.velocity(t, V)
    omega = 2 * np.pi * np.fft.rfftfreq(t.size, dt)[:200]
    numeric = dt * np.fft.rfft(w)[:200]
    assert np.abs(g.spectrum(omega, V) - numeric).max() < 1e-3 * np.abs(numeric).max()
    inner = slice(1, -1)  # np.gradient is one-sided at the ends
    assert np.abs(np.gradient(w, dt)[inner] - w_dot[inner]).max() < 1e-3 * np.abs(w_dot).max()


@pytest.mark.parametrize("psd", [von_karman_psd, dryden_psd])
def test_turbulence_spectra_have_unit_variance(psd):
    V, L = 200.0, 762.0
    x = np.geomspace(1e-6, 1e6, 200001)  # omega L / V
    omega = x * V / L
    phi = psd(omega, V, L, sigma=2.0)
    assert np.sum(0.5 * (phi[1:] + phi[:-1]) * np.diff(omega)) == pytest.approx(4.0, rel=2e-3)


def test_model_and_table_agree_on_a_table_made_from_the_fit(tr):
    """An invariant of the two paths: on a dense table evaluated from the fit itself
    (Q~(ik) at 301 k), the table's frequency-domain solution and the model's time
    integration are the same response."""
    p, stations, fit, fc, model = tr
    kd = np.r_[p.aero.k[0], np.geomspace(0.003, 2.5, 300)]
    dense = p.aero.replace(k=kd, Q=fit.evaluate(kd))
    names = [s.name for s in stations]
    for g in design_gusts([9.0, 50.0, 107.0], altitude_m=7500.0, density_ratio=p.rho / 1.225):
        a = model_gust_response(model, g, settle=3.0, dt=0.002, outputs=names).peaks()
        b = table_gust_response(dense, p.structure, fc, g, stations, settle=3.0, dt=0.002,
                                window=60.0).peaks()
        for n in names:
            assert a[n] == pytest.approx(b[n], rel=3e-3), (g.gradient, n)


def test_peak_wing_root_bending_model_against_table(tr):
    """The acceptance of the gust loads: 10 CS-25 gradients at one flight point, the
    peak wing-root bending moment of the model within 2 % of the table's solution."""
    p, stations, fit, fc, model = tr
    gusts = design_gusts(np.linspace(9.0, 107.0, 10), altitude_m=7500.0,
                         density_ratio=p.rho / 1.225)
    rows = discrete_gust_loads(model, p.aero, p.structure, gusts, stations, settle=3.0,
                               dt=0.002, window=60.0)
    errors = [r.error_pct["wing_root_bending"] for r in rows]
    print("wing-root bending, model vs table (%):", np.round(errors, 2))
    assert max(abs(e) for e in errors) < 2.0
    peaks = [r.table["wing_root_bending"] for r in rows]
    assert 5e5 < max(peaks) < 5e6  # N m: a plausible gust bending moment of the class


def test_turbulence_rms_model_against_table(tr):
    """von Karman turbulence, L = 762 m: RMS of wing-root bending and of the c.g.
    vertical acceleration, model against table, within 2 %."""
    p, stations, fit, fc, _ = tr
    md = transport.modes()
    cg = Sensor("cg_acceleration", np.r_[1.0 / np.sqrt(md.mass), np.zeros(p.aero.n_s - 1)],
                "acceleration")
    outs = [stations[0], cg]
    model = ase_model(fit, p.structure, fc, sensors=outs)
    omega = np.linspace(0.0, p.aero.k[-1] * V_REF / p.aero.b, 3000)
    res = turbulence_response(omega, von_karman_psd(omega, V_REF, 762.0),
                              model=(model, [s.name for s in outs]),
                              table=(p.aero, p.structure, fc, outs))
    err = 100 * (res["model"].rms / res["table"].rms - 1)
    print("RMS (per unit sigma), model vs table (%):", np.round(err, 2),
          "N0 (Hz):", np.round(res["model"].n0, 3), np.round(res["table"].n0, 3))
    assert np.abs(err).max() < 2.0
    # N0 weights the high frequencies, where the fit is least accurate: 3.1 % measured
    assert np.abs(res["model"].n0 / res["table"].n0 - 1).max() < 0.05


def test_gust_acceleration_input_carries_a_gust_a2():
    """With A2 on the gust column kept (gust_a2_zero=False) the model has a w'' input,
    and its frequency response is that of Q~(ik) itself."""
    p = problems.load("typical_section")
    fit = fit_als(p.aero, lags=3, constraints=Constraints(gust_a2_zero=False))
    assert np.abs(fit.A2[:, p.aero.partition.g]).max() > 1e-3
    fc = FlightCondition(p.rho, 100.0)
    sens = [Sensor("a", [1.0, 0.3], "acceleration"), Sensor("v", [0.2, 1.0], "velocity")]
    m = ase_model(fit, p.structure, fc, sensors=sens, modal_outputs=True)
    assert m.input_labels == ("w[gust]", "w_dot[gust]", "w_ddot[gust]")
    om = np.geomspace(1.0, 300.0, 20)
    G = direct_response(lambda k: fit.evaluate([k])[0], p.structure, fc, om, b=p.aero.b,
                        n_s=2, n_c=0, n_g=1, n_h=0, sensors=sens, modal_outputs=True)
    assert np.abs(m.signal_response(om) - G).max() < 1e-12 * np.abs(G).max()


def test_quasi_steady_plunge_response():
    """The transport restrained to plunge (elastic and pitch modes held): the c.g.
    acceleration of the model for the longest gradient within 5 % of the analytic
    solution of ``w_z' = (q S C_La / m V) (w_g - w_z)``, with ``S C_La`` the table's
    (the gust column's plunge row at its lowest k)."""
    p = problems.load("transport")
    d = p.aero
    g = d.n_s + d.n_c
    sub = AeroData(k=d.k, Q=d.Q[:, :1, [0, g]], b=d.b, n_s=1, n_g=1,
                   col_labels=("plunge", "gust"), row_labels=("plunge",), units=d.units,
                   rigid_modes=(0,))
    phi_z = 1.0 / np.sqrt(transport.modes().mass)  # plunge: z per unit coordinate
    fit = fit_nlp(sub, lags=4, constraints=p.constraints)
    fc = FlightCondition(p.rho, V_REF)
    cg = Sensor("cg_acceleration", [phi_z], "acceleration")
    structure = Structure(M=np.eye(1), K=np.zeros((1, 1)))
    model = ase_model(fit, structure, fc, sensors=[cg])
    (gust,) = design_gusts([107.0], altitude_m=7500.0, density_ratio=p.rho / 1.225)
    res = model_gust_response(model, gust, settle=2.0, dt=1e-3)
    # analytic: tau = m V / (q S C_La) = V / (q phi_z Q_g(0))
    tau = V_REF / (fc.q * phi_z * d.Q[0, 0, g].real)
    t, U, Om = res.t, gust.amplitude, np.pi * V_REF / gust.gradient
    T = gust.duration(V_REF)
    tt = np.minimum(t, T)
    wz = 0.5 * U * ((1 - np.exp(-tt / tau))
                    - (np.cos(Om * tt) + Om * tau * np.sin(Om * tt) - np.exp(-tt / tau))
                    / (1 + (Om * tau) ** 2))
    wg, _ = gust.velocity(tt, V_REF)
    a_exact = (wg - wz) / tau
    peak_model = np.abs(res.outputs[:, 0]).max()
    peak_exact = np.abs(a_exact[t <= T]).max()
    print(f"quasi-steady plunge: peak c.g. acceleration {peak_model:.3f} m/s^2 (model) "
          f"against {peak_exact:.3f} (analytic), tau = {tau:.3f} s")
    assert peak_model == pytest.approx(peak_exact, rel=0.05)
    # the table's own solution lies between: the unsteady lift lags the quasi-steady one
    tab = table_gust_response(sub, structure, fc, gust, [cg], settle=2.0, dt=1e-3,
                              window=30.0)
    peak_table = tab.peaks()["cg_acceleration"]
    assert peak_model == pytest.approx(peak_table, rel=0.02)
    assert peak_table < peak_exact
    # Pratt's formula beside it (its K_g stands for the unsteady lift and the gust shape):
    # the transport's wing area from its planform, a = S C_La / S
    P = transport.PARAMS
    S = P["wing_semispan"] * (P["wing_root_chord"] + P["wing_tip_chord"])
    mass = 1.0 / phi_z**2
    sigma = p.rho / 1.225
    dn = pratt_load_factor(wing_loading=mass * 9.80665 / S, lift_slope=d.Q[0, 0, g].real
                           / phi_z / S, chord=2 * d.b, rho=p.rho, V_e=V_REF * np.sqrt(sigma),
                           U_de=reference_gust_velocity(7500.0))
    print(f"Pratt: dn = {dn:.3f} g = {dn * 9.80665:.2f} m/s^2")
    assert dn * 9.80665 == pytest.approx(peak_model, rel=0.05)


def test_build_runs_the_gust_section(tmp_path):
    """``[gust]`` in a problem file: the typical section (exact Sears-type gust column)
    with a plunge-acceleration sensor, ft-slug-s data converted by ``metre`` and the
    density ratio; model against table in summary.json and the report."""
    from msopt.build import build
    from msopt.problemfile import ProblemFileError, parse_spec

    text = ('[data]\nsource = "typical_section"\n[fit]\nlags = 4\n[flight]\n'
            'reference_velocity = 120.0\n[[sensors]]\nname = "plunge_acc"\n'
            'psi = [1.0, 0.0]\nkind = "acceleration"\n[gust]\ngradients = [9.0, 30.0, 107.0]\n'
            'metre = 3.2808\ndensity_ratio = 1.0\n')
    res = build(parse_spec(text), out=tmp_path / "out")
    g = res.summary["gust"]
    assert [round(r["gradient"] / 3.2808, 6) for r in g["discrete"]] == [9.0, 30.0, 107.0]
    errs = [r["peaks"]["plunge_acc"]["error_pct"] for r in g["discrete"]]
    assert max(abs(e) for e in errs) < 1.0
    assert abs(g["continuous"]["plunge_acc"]["rms_error_pct"]) < 1.0
    assert "Gust loads" in (tmp_path / "out" / "report.html").read_text()
    with pytest.raises(ProblemFileError, match=r"'gust.gradients' \(line 4\).*9 to 107"):
        parse_spec('[data]\nsource = "x"\n[gust]\ngradients = [5.0]\n')
    unstable = text.replace("reference_velocity = 120.0", "reference_velocity = 210.0")
    with pytest.raises(Exception, match="unstable at V = 210"):
        build(parse_spec(unstable), out=tmp_path / "out2")


def test_non_si_data_need_the_unit_conversion():
    from msopt.sections import GustSection

    p = problems.load("typical_section")
    with pytest.raises(ValueError, match="gust metre"):
        GustSection().gusts(p.aero, FlightCondition(p.rho, 100.0))


def test_loads_round_trip_through_npz(tmp_path):
    from msopt.io import read_npz, write_npz

    p = problems.load("transport")
    q = read_npz(write_npz(tmp_path / "t.npz", p))
    assert [s.name for s in q.loads] == [s.name for s in p.loads]
    assert all(np.array_equal(a.psi, b.psi) and a.kind == b.kind
               for a, b in zip(q.loads, p.loads, strict=True))


def test_gust_command_line():
    import json
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "msopt", "gust", "transport", "--lags", "10",
                        "--altitude", "7500", "--gradients", "9,107", "--no-turbulence",
                        "--velocity", "210", "--json", "--quiet"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert len(out["discrete"]) == 2 and out["continuous"] == {}
    assert abs(out["envelope"]["wing_root_bending"]["error_pct"]) < 2.0
    r = subprocess.run([sys.executable, "-m", "msopt", "gust", "typical_section"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "gust loads need a structure and load outputs" in r.stderr


def test_gust_column_fit_quality_per_term(tr):
    """Each gust term's largest error relative to the term (unweighted); the transport's
    antisymmetric rows, zero by symmetry in the vertical gust's column, are left out."""
    p, _, fit, _, _ = tr
    e = fit.gust_term_errors()["gust"]
    assert "lateral" not in e and "roll" not in e and "pitch" in e
    d = p.aero
    j = d.n_s + d.n_c
    i = d.row_labels.index("pitch")
    err = np.abs(fit.evaluate(d.k)[:, i, j] - d.Q[:, i, j])
    assert e["pitch"]["max_rel_error"] == pytest.approx(err.max() / np.abs(d.Q[:, i, j]).max())
    assert e["pitch"]["k"] == d.k[np.argmax(err)]
    assert fit.summary()["gust_term_errors"] == fit.gust_term_errors()


def test_closed_loop_gust_loads(tr):
    """Gust load alleviation: symmetric ailerons from the c.g. acceleration through
    third-order actuators, closed around the model (python-control interconnection) and
    around the table (frequency domain); zero gains give the open loop exactly."""
    from msopt.devices import Actuator
    from msopt.gust import GustLoop

    p, _, fit, fc, _ = tr
    loads = list(p.loads)
    model = ase_model(fit, p.structure, fc, sensors=loads, hinge_outputs=False)
    gusts = design_gusts([9.0, 30.0, 60.0, 107.0], altitude_m=7500.0,
                         density_ratio=p.rho / 1.225)
    kw = {"settle": 3.0, "dt": 0.002, "window": 60.0}
    acts = (Actuator.from_poles(100.0, 150.0, 0.6),) * 5
    cg = tuple(s for s in loads if s.name == "cg_acceleration")
    open_rows = discrete_gust_loads(model, p.aero, p.structure, gusts, loads, **kw)
    zero = GustLoop(feedback=cg, actuators=acts, gains=np.zeros((5, 1)))
    for a, b in zip(open_rows, discrete_gust_loads(model, p.aero, p.structure, gusts, loads,
                                                   loop=zero, **kw), strict=True):
        for n in a.model:
            assert b.model[n] == pytest.approx(a.model[n], rel=1e-6)
            assert b.table[n] == pytest.approx(a.table[n], rel=1e-9)
    gains = np.zeros((5, 1))
    gains[:2, 0] = -0.01  # ailerons up for an upward acceleration (trailing edge down > 0)
    loop = GustLoop(feedback=cg, actuators=acts, gains=gains)
    closed = discrete_gust_loads(model, p.aero, p.structure, gusts, loads, loop=loop, **kw)
    err = [r.error_pct["wing_root_bending"] for r in closed]
    print("closed loop, wing-root bending model vs table (%):", np.round(err, 2))
    assert max(abs(e) for e in err) < 3.0
    for a, b in zip(open_rows, closed, strict=True):  # the law relieves the wing root
        assert b.table["wing_root_bending"] < 0.9 * a.table["wing_root_bending"]


def test_build_closes_the_loop_for_gusts(tmp_path):
    """The transport's problem file with a c.g. accelerometer, actuators and a gain: the
    build's gust study has closed-loop rows (model against table) besides the open ones."""
    from msopt.build import build
    from msopt.problemfile import parse_spec

    phi = 1.0 / np.sqrt(transport.modes().mass)
    psi = ", ".join([repr(float(phi))] + ["0.0"] * 19)
    acts = "".join(f'[[actuators]]\nsurface = "{s}"\nreal_pole = 100.0\nomega = 150.0\n'
                   f"zeta = 0.6\n" for s in ("aileron_L", "aileron_R", "elevator_L",
                                             "elevator_R", "rudder"))
    base = Path(transport.__file__).with_suffix(".toml").read_text()
    base = base.replace('[flutter]\nmethods = ["pk", "statespace"]', '[flutter]\nmethods = ["pk"]')
    base = base.replace("altitude = 7500.0", "altitude = 7500.0\ngradients = [9.0, 60.0]\n"
                        "turbulence = false")
    extra = (f'\n[[sensors]]\nname = "cg_acc"\npsi = [{psi}]\nkind = "acceleration"\n'
             + acts + "[control]\ngains = [[-0.01], [-0.01], [0.0], [0.0], [0.0]]\n")
    spec = parse_spec(base + extra, base_dir=tmp_path)
    res = build(spec, out=tmp_path / "out")
    g = res.summary["gust"]
    assert len(g["discrete"]) == 2 and len(g["discrete_closed_loop"]) == 2
    for r_open, r_closed in zip(g["discrete"], g["discrete_closed_loop"], strict=True):
        c = r_closed["peaks"]["wing_root_bending"]
        assert abs(c["error_pct"]) < 3.0
        assert c["table"] < 0.9 * r_open["peaks"]["wing_root_bending"]["table"]


def test_hinge_moments_of_the_gusts(tr):
    """Hinge moments (Eq. 13) from the model and from the table's hinge rows: the same on
    a table made from the fit itself; on the real table within the fit's error of the
    gust column's hinge terms (gust_term_errors: 21 % on the ailerons' rows); the rudder's
    is zero in the table of a symmetric gust (no error is given)."""
    p, stations, fit, fc, model = tr
    kd = np.r_[p.aero.k[0], np.geomspace(0.003, 2.5, 300)]
    dense = p.aero.replace(k=kd, Q=fit.evaluate(kd))
    gusts = design_gusts([9.0, 50.0, 107.0], altitude_m=7500.0, density_ratio=p.rho / 1.225)
    kw = {"settle": 3.0, "dt": 0.002, "window": 60.0, "hinges": True}
    for r in discrete_gust_loads(model, dense, p.structure, gusts, stations, **kw):
        assert max(abs(e) for e in r.error_pct.values()) < 0.5
    rows = discrete_gust_loads(model, p.aero, p.structure, gusts, stations, **kw)
    for r in rows:
        assert r.error_pct["hinge[hinge_rudder]"] is None
        assert abs(r.error_pct["hinge[hinge_aileron_R]"]) < 10.0
        assert r.table["hinge[hinge_aileron_L]"] == pytest.approx(
            r.table["hinge[hinge_aileron_R]"], rel=1e-6)  # a symmetric gust


def test_gust_sweep_on_an_executor_gives_the_same_numbers(tr):
    from concurrent.futures import ThreadPoolExecutor

    p, stations, _, _, model = tr
    gusts = design_gusts([9.0, 40.0, 107.0], altitude_m=7500.0, density_ratio=p.rho / 1.225)
    kw = {"settle": 1.0, "dt": 0.002, "window": 30.0}
    serial = discrete_gust_loads(model, p.aero, p.structure, gusts, stations, **kw)
    with ThreadPoolExecutor(2) as ex:
        pooled = discrete_gust_loads(model, p.aero, p.structure, gusts, stations,
                                     executor=ex, **kw)
    assert [r.model for r in serial] == [r.model for r in pooled]
    assert [r.table for r in serial] == [r.table for r in pooled]
