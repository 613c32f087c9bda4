"""Physical weighting, Eq. 33-49."""

import warnings

import numpy as np
import pytest

import problems
from msopt import AeroData, Structure
from msopt.ase import Actuator
from msopt.fit import fit_als
from msopt.weights import (
    PhysicalWeighting,
    dryden_psd,
    make_weights,
    physical_weights,
    static_control_law,
)


def flap_weighting(p, gains=((-0.01,),), min_gain=None, V=150.0):
    law = static_control_law(gains, actuators=[Actuator.from_poles(100.0, 150.0, 0.6)],
                             sensor_kinds=["velocity"], min_gain=min_gain)
    return PhysicalWeighting(p.structure, rho=p.rho, V=V, sensors=[[0.0, 1.0]],
                             control_law=law)


def test_each_group_peaks_at_one():
    p = problems.load("typical_section_flap")
    Qb = physical_weights(p.aero, flap_weighting(p)) * np.abs(p.aero.Q)
    assert Qb[:, :2, :2].max() == pytest.approx(1.0, abs=1e-14)  # Q_ss, Eq. 36
    assert Qb[:, :2, 2].max() == pytest.approx(1.0, abs=1e-14)   # Q_sc, Eq. 40
    assert Qb[:, 2, :].max() == pytest.approx(1.0, abs=1e-14)    # hinge rows, Eq. 49
    pg = problems.load("typical_section")
    W = physical_weights(pg.aero, PhysicalWeighting(pg.structure, rho=pg.rho, V=120.0,
                                                    gust_points=[[1.0, 0.0]]))
    assert (W[:, :, 2] * np.abs(pg.aero.Q[:, :, 2])).max() == pytest.approx(1.0, abs=1e-14)


def test_weights_computed_once_per_table_and_settings():
    """PhysicalWeighting.weights caches the array for the same table and settings (a
    build's fits and its sweep share it) and recomputes when a setting changes."""
    k = np.array([0.0, 1.0])
    Q = np.zeros((2, 2, 2), complex)
    Q[0] = [[1.0, 2.0], [0.5, 1.0]]
    d = AeroData(k, Q, b=1.0)
    pw = PhysicalWeighting(Structure(M=np.eye(2), K=np.array([[10.0, 1.0], [1.0, 20.0]])),
                           rho=2.0, V=1.0)
    W = pw.weights(d)
    assert pw.weights(d) is W and not W.flags.writeable
    np.testing.assert_array_equal(W, physical_weights(d, pw))
    pw.V = 2.0
    W2 = pw.weights(d)
    assert W2 is not W
    np.testing.assert_array_equal(W2, physical_weights(d, pw))
    assert pw.weights(AeroData(k, Q.copy(), b=1.0)) is not W2  # another table


def test_hand_computed_two_by_two_eq35():
    """Eq. 35 by hand: W_ij = |C^-1|_ji with C = K - q Q at k = 0 (no inertia there)."""
    k = np.array([0.0, 1.0])
    Q = np.zeros((2, 2, 2), complex)
    Q[0] = [[1.0, 2.0], [0.5, 1.0]]
    Q[1] = [[0.0, 0.0], [0.0, 0.0]]
    d = AeroData(k, Q, b=1.0)
    s = Structure(M=np.eye(2), K=np.array([[10.0, 1.0], [1.0, 20.0]]))
    rho, V = 2.0, 1.0  # q = 1
    W = physical_weights(d, PhysicalWeighting(s, rho=rho, V=V))
    C0 = np.array([[10.0 - 1.0, 1.0 - 2.0], [1.0 - 0.5, 20.0 - 1.0]])  # K - q Q(0)
    C1 = np.array([[10.0 - 1.0, 1.0], [1.0, 20.0 - 1.0]])  # -M k^2 V^2/b^2 + K at k = 1
    inv0 = np.array([[C0[1, 1], -C0[0, 1]], [-C0[1, 0], C0[0, 0]]]) / np.linalg.det(C0)
    inv1 = np.array([[C1[1, 1], -C1[0, 1]], [-C1[1, 0], C1[0, 0]]]) / np.linalg.det(C1)
    Wbar = np.stack([np.abs(inv0).T, np.abs(inv1).T])
    Wbar /= (np.abs(Q) * Wbar).max()  # Eq. 36
    np.testing.assert_allclose(W, Wbar, rtol=1e-14)


def test_mode_scaling_invariance():
    """Scale mode 1 by 2 in Q, M, K, Msc and the sensor shapes: Q_bar is unchanged."""
    p = problems.load("typical_section_flap")
    d, s = p.aero, p.structure
    Qb = physical_weights(d, flap_weighting(p)) * np.abs(d.Q)
    S = np.diag([1.0, 2.0])
    d2 = d.scaled_mode(1, 2.0)
    s2 = Structure(M=S @ s.M @ S, K=S @ s.K @ S, Msc=S @ s.Msc, Mcc=s.Mcc)
    law = static_control_law([[-0.01]], actuators=[Actuator.from_poles(100.0, 150.0, 0.6)],
                             sensor_kinds=["velocity"])
    pw2 = PhysicalWeighting(s2, rho=p.rho, V=150.0, sensors=[[0.0, 2.0]], control_law=law)
    Qb2 = physical_weights(d2, pw2) * np.abs(d2.Q)
    np.testing.assert_allclose(Qb2, Qb, rtol=1e-10, atol=1e-12)


def test_zero_gain_column_refused_or_floored():
    p = problems.load("typical_section_flap")
    with pytest.raises(ValueError, match="physical weights of a group are all zero"):
        physical_weights(p.aero, flap_weighting(p, gains=((0.0,),)))
    W, name = make_weights(p.aero, flap_weighting(p, gains=((0.0,),), min_gain=1e-3))
    assert name == "physical" and W[:, :2, 2].max() > 0


def test_missing_inputs_are_clear():
    p = problems.load("typical_section_flap")
    with pytest.raises(ValueError, match="needs sensors .* and a control law"):
        physical_weights(p.aero, PhysicalWeighting(p.structure, rho=p.rho, V=150.0))
    g = problems.load("typical_section")
    with pytest.raises(ValueError, match="needs gust_points"):
        physical_weights(g.aero, PhysicalWeighting(g.structure, rho=g.rho, V=150.0))
    with pytest.raises(ValueError, match="V must be positive"):
        PhysicalWeighting(g.structure, rho=g.rho, V=-1.0)


def test_dryden_low_frequency_limit():
    # Phi(0) = sigma^2 L / (pi V)
    assert dryden_psd(0.0, V=100.0, b=1.0, scale_length=2500.0, intensity=2.0) == \
        pytest.approx(4.0 * 2500.0 / (np.pi * 100.0))


def test_physical_fit_runs_with_als():
    p = problems.load("ha145b")
    res = fit_als(p.aero, lags=4, constraints=p.constraints, max_cycles=3000, rtol=1e-6,
                  weighting=PhysicalWeighting(p.structure, rho=p.rho, V=10000.0))
    assert res.weighting == "physical"
    assert abs(res.weighted_magnitudes().max() - 1.0) < 1e-12


def test_physical_beats_normalized_flutter_q_on_ha145b():
    """The paper's claim (Fig. 8) measured on HA145B, ALS with roots -geomspace(0.05, 1, m):
    the state-space flutter q error against p-k is smaller with physical weights
    (V = 9000 in/s) at m = 6 and m = 8 (examples/physical_weighting_ha145b.py has all m)."""
    from msopt.flutter import compare_flutter, pk_flutter, statespace_flutter

    p = problems.load("ha145b")
    v = np.linspace(6000.0, 20000.0, 57)
    base = pk_flutter(p.aero, p.structure, p.rho, v).first()
    pw = PhysicalWeighting(p.structure, rho=p.rho, V=9000.0)
    for m in (6, 8):
        err = {}
        for name, w in (("N", "normalized"), ("P", pw)):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # ALS cap: not the point here
                fit = fit_als(p.aero, roots=-np.geomspace(0.05, 1.0, m),
                              constraints=p.constraints, weighting=w, max_cycles=3000)
            ss = statespace_flutter(fit, p.structure, rho=p.rho, velocities=v).first()
            err[name] = abs(compare_flutter(ss, base)["dynamic_pressure_pct"])
        print(f"HA145B m={m}: flutter q error N {err['N']:.3f} %, P {err['P']:.3f} %")
        assert err["P"] < 0.5 * err["N"]


def test_physical_beats_normalized_flutter_q_on_roll_wing():
    """The acceptance case of the paper's Fig. 8 on the roll wing: ALS with roots
    -geomspace(0.1, 2.4, m), k = 0 and k_f = k_g = 2.0; physical weights at V = 5400 in/s
    with the gyro loop (gains 0, 0.1, 0.1, 0 -> zeros as 0.001). Measured: m = 6 N -0.97 %
    vs P -0.28 %; m = 8 N +0.47 % vs P +0.33 % (examples/paper_studies.py has m = 2..10)."""
    from msopt import Constraints
    from msopt.flutter import compare_flutter, pk_flutter, statespace_flutter
    from problems import roll_wing

    p = problems.load("roll_wing")
    v = np.linspace(2000.0, 14000.0, 61)
    base = pk_flutter(p.aero, p.structure, p.rho, v).first()
    law = static_control_law(roll_wing.GAINS, actuators=[Actuator.from_poles(200, 150, 0.7)] * 4,
                             sensor_kinds=["velocity"], min_gain=1e-3)
    pw = PhysicalWeighting(p.structure, rho=p.rho, V=5400.0, sensors=[roll_wing.gyro_shape()],
                           control_law=law)
    for m in (6, 8):
        err = {}
        for name, w in (("N", "normalized"), ("P", pw)):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                fit = fit_als(p.aero, roots=-np.geomspace(0.1, 2.4, m),
                              constraints=Constraints(kf=2.0, kg=2.0), weighting=w,
                              max_cycles=3000)
            ss = statespace_flutter(fit, p.structure, rho=p.rho, velocities=v).first()
            err[name] = abs(compare_flutter(ss, base)["dynamic_pressure_pct"])
        assert err["P"] < err["N"], (m, err)


def _roll_weighting(p, **kw):
    from problems import roll_wing

    law = static_control_law(roll_wing.GAINS, actuators=[Actuator.from_poles(200, 150, 0.7)] * 4,
                             sensor_kinds=["velocity"], min_gain=1e-3)
    return PhysicalWeighting(p.structure, rho=p.rho, V=5400.0, sensors=[roll_wing.gyro_shape()],
                             control_law=law, **kw)


def test_weight_floor_keeps_every_term_and_changes_nothing_above_it():
    """The floor: every term's peak weighted magnitude is at least ``floor``; terms above
    it, and each group's maximum of 1, are exactly the published weights (floor = 0)."""
    p = problems.load("roll_wing")
    absQ = np.abs(p.aero.Q)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # C(0) singular: free roll
        W0 = physical_weights(p.aero, _roll_weighting(p, floor=0.0))
        W = physical_weights(p.aero, _roll_weighting(p))
    peak0, peak = (W0 * absQ).max(axis=0), (W * absQ).max(axis=0)
    assert peak0[peak0 > 0].min() < 1e-6          # the published weights span > 6 decades
    assert peak[absQ.max(axis=0) > 0].min() >= 1e-3 * (1 - 1e-12)
    np.testing.assert_array_equal(W[W0 * absQ >= 1e-3 * absQ.max(axis=0)],
                                  W0[W0 * absQ >= 1e-3 * absQ.max(axis=0)])
    assert (W * absQ).max() == pytest.approx(1.0, abs=1e-14)
    for bad in (-0.1, 1.0, float("nan")):
        with pytest.raises(ValueError, match="floor must be in"):
            _roll_weighting(p, floor=bad)


def test_physical_weighted_free_root_nlp_converges_on_roll_wing():
    """With the default floor the roll wing's physically weighted free-root NLP (m = 6,
    the problem's constraints) converges (with floor = 0 it stops at the 3000-iteration
    cap with the objective still falling)."""
    from msopt.fit import fit_nlp

    p = problems.load("roll_wing")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        res = fit_nlp(p.aero, lags=6, constraints=p.constraints, weighting=_roll_weighting(p),
                      free_roots=True)
    assert res.solver_status == "Solve_Succeeded" and res.success
    assert res.nit < 1500


def test_mixed_weighting_blocks_are_physical_or_normalized():
    """Mixed weighting (``normalize_missing``): the structural block is the physical
    weighting of the structural table alone (Eq. 35-36 and the floor are per group and
    per term), control and gust columns without their inputs get Eq. 31, and hinge rows
    (Eq. 44-49 need Msc and Mcc, not the control law) those of the full physical
    weighting with any control law, each of these blocks times one factor (the blocks'
    one scale)."""
    from msopt.flight import FlightCondition
    from msopt.weights import make_weights, normalized_weights, static_control_law
    from problems import transport

    p = transport.load()
    d, fc = p.aero, FlightCondition(p.rho, 200.0)
    n_s = d.n_s
    mixed = PhysicalWeighting(p.structure, flight=fc, normalize_missing=True)
    assert mixed.blocks(d) == {"structure": "physical", "controls": "normalized",
                               "gusts": "normalized", "hinge rows": "physical"}
    W, name = make_weights(d, mixed)
    assert name == "mixed"
    ss = d.replace(Q=d.Q[:, :n_s, :n_s], n_c=0, n_g=0, n_h=0,
                   row_labels=d.row_labels[:n_s], col_labels=d.col_labels[:n_s])
    W_ss, name_ss = make_weights(ss, PhysicalWeighting(p.structure, flight=fc))
    assert name_ss == "physical"
    np.testing.assert_allclose(W[:, :n_s, :n_s], W_ss, rtol=1e-13)
    norm = normalized_weights(d)
    for cols in (d.partition.c, d.partition.g):
        ratio = W[:, :n_s, cols] / norm[:, :n_s, cols]
        np.testing.assert_allclose(ratio, ratio.flat[0], rtol=1e-13)
    law = static_control_law(np.ones((d.n_c, 1)))
    full = PhysicalWeighting(p.structure, flight=fc, sensors=np.ones((1, n_s)),
                             control_law=law, gust_points=np.ones((d.n_g, n_s)))
    assert set(full.blocks(d).values()) == {"physical"}
    ratio = W[:, n_s:, :] / full.weights(d)[:, n_s:, :]
    np.testing.assert_allclose(ratio, ratio.flat[0], rtol=1e-13)
    with pytest.raises(ValueError, match="needs sensors .* or weighting 'mixed'"):
        PhysicalWeighting(p.structure, flight=fc).weights(d)


def test_nominal_speed_at_or_above_flutter_is_warned():
    """The paper's nominal condition is stable (Eq. 33): weights at or above the first
    p-k flutter speed are named, with a stable speed to take instead."""
    from msopt.compare import FlutterCheck, compare
    from msopt.flight import FlightCondition
    from msopt.flutter import pk_flutter
    from msopt.weights import nominal_speed_warning
    from problems import fighter

    p = fighter.load()
    pk = pk_flutter(p.aero, p.structure, sweep=p.sweep)
    Vf = pk.first().speed
    below = PhysicalWeighting(p.structure, flight=FlightCondition(p.rho, 0.8 * Vf))
    above = PhysicalWeighting(p.structure, flight=FlightCondition(p.rho, Vf))
    assert nominal_speed_warning(below, Vf) is None
    assert nominal_speed_warning(below, None) is None
    text = nominal_speed_warning(above, Vf)
    assert f"{Vf:g}" in text and f"{0.9 * Vf:.4g}" in text
    check = FlutterCheck(p.structure, p.sweep, baseline=pk)
    with pytest.warns(RuntimeWarning, match="at or above the first p-k flutter speed"):
        compare(p, lags=[2], methods=["als"], weighting=above, flutter=check)


def _two_family_table(noise=1e-17, seed=3):
    """Four modes in two families that do not couple (symmetric 0, 2 and antisymmetric
    1, 3 of a full-span model; mode 0 a rigid-body plunge, K = 0): the coupling terms are
    noise, as in a full-span doublet-lattice table."""
    rng = np.random.default_rng(seed)
    k = np.array([0.01, 0.1, 0.3, 0.6, 1.0])
    Q = rng.normal(size=(5, 4, 4)) + 1j * rng.normal(size=(5, 4, 4))
    cross = np.add.outer(np.arange(4), np.arange(4)) % 2 == 1  # one even, one odd index
    Q[:, cross] *= noise
    Q[:, :, 0] *= k[:, None]  # the plunge column vanishes at k = 0 (no aerodynamic stiffness)
    s = Structure(M=np.eye(4), K=np.diag([0.0, 30.0, 60.0, 90.0]))
    return AeroData(k, Q, b=1.0), s, cross


def _eq35_36(d, s, rho, V):
    """Eq. 35-36 written out: |C(ik)^-1|^T, scaled so that the largest W |Q| is 1."""
    q = 0.5 * rho * V**2
    W = np.stack([np.abs(np.linalg.inv(-s.M * (k * V / d.b) ** 2 + s.K - q * Qk)).T
                  for k, Qk in zip(d.k, d.Q, strict=True)])
    return W / (W * np.abs(d.Q)).max()


def test_zeros_of_the_table_get_the_floor_of_their_row_and_column():
    """A term at the noise level of its row and column (ZERO_TERM) has a noise physical
    weight too; it gets max(floor, FLOOR) / min(row's largest |Q|, column's largest |Q|)
    whatever the floor; every other term keeps Eq. 35-36 (floor = 0), and under a
    rescaled, sign-flipped mode the weighted terms of the table stay the same."""
    from msopt.weights import FLOOR

    d, s, cross = _two_family_table()
    for scale_mode in (1.0, -3.0):  # mode 2 rescaled and flipped
        dd = d.scaled_mode(2, scale_mode)
        S = np.diag([1.0, 1.0, scale_mode, 1.0])
        ss = Structure(M=S @ s.M @ S, K=S @ s.K @ S)
        peak = np.abs(dd.Q).max(axis=0)
        ref = np.minimum(peak.max(axis=1)[:, None], peak.max(axis=0)[None, :])
        paper = _eq35_36(dd, ss, rho=1.0, V=2.0)
        for floor in (0.0, 1e-3, 1e-2):
            W = physical_weights(dd, PhysicalWeighting(ss, rho=1.0, V=2.0, floor=floor))
            np.testing.assert_allclose(W[:, cross], np.broadcast_to(
                max(floor, FLOOR) / ref[cross], W[:, cross].shape), rtol=1e-14)
            expect = np.maximum(paper, floor / peak)[:, ~cross]
            np.testing.assert_allclose(W[:, ~cross], expect, rtol=1e-12)
        if scale_mode == 1.0:
            Qb = (W * np.abs(dd.Q))[:, ~cross]
        else:
            np.testing.assert_allclose((W * np.abs(dd.Q))[:, ~cross], Qb, rtol=1e-10)


def test_cantilever_tables_have_no_zero_terms():
    """On the cantilever tables (HA145B, the roll wing) no term is a zero of the table:
    the weights are the published ones raised to the floor term by term, as before the
    zero-term rule."""
    h, r = problems.load("ha145b"), problems.load("roll_wing")
    cases = ((h, lambda **kw: PhysicalWeighting(h.structure, rho=h.rho, V=9000.0, **kw)),
             (r, lambda **kw: _roll_weighting(r, **kw)))
    for p, weighting in cases:
        absQ = np.abs(p.aero.Q)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # the roll wing's free roll
            W0 = physical_weights(p.aero, weighting(floor=0.0))
            W = physical_weights(p.aero, weighting())
        np.testing.assert_array_equal(W, np.maximum(W0, 1e-3 / absQ.max(axis=0)))


def test_free_free_transport_fit_falls_with_m_and_keeps_its_mass():
    """The transport's structural block (full span, 5 rigid-body modes), physical
    weights at 200 m/s: the ALS error falls with m and M - (rho b^2/2) A2 stays near M
    (with the noise physical weights of its symmetric-antisymmetric coupling terms,
    A2 reached 1e10 and M~ was singular)."""
    from problems import transport

    p = transport.load()
    d = p.aero
    n = d.n_s
    ss = d.replace(Q=d.Q[:, :n, :n], n_c=0, n_g=0, n_h=0, row_labels=d.row_labels[:n],
                   col_labels=d.col_labels[:n])
    pw = PhysicalWeighting(p.structure, rho=p.rho, V=200.0)
    eps = []
    for m in (2, 4, 8):
        fit = fit_als(ss, lags=m, constraints=p.constraints, weighting=pw, max_cycles=300)
        Mt = p.structure.M - 0.5 * p.rho * ss.b**2 * fit.A2
        eig = np.linalg.eigvalsh(0.5 * (Mt + Mt.T))
        assert eig.min() > 0.9 * np.linalg.eigvalsh(p.structure.M).min(), (m, eig.min())
        eps.append(fit.eps_total)
    assert eps[0] > eps[1] > eps[2], eps


@pytest.mark.parametrize("m", [6, 10])
def test_free_free_transport_flutter_with_physical_weights(m):
    """The transport's structural block, physical weights at 200 m/s (0.78 of the p-k
    flutter speed), free-root NLP at m = 6 and 10: Ipopt converges from the projected
    optimum and the state-space flutter speed is within 0.05 % of p-k on the table, as
    at every m = 4 ... 12 with the rigid-body normaliser (README; the paper's Eq. 36
    normaliser: up to 0.091 %; the table's own interpolation: p-k with linear instead
    of cubic interpolation moves it 0.01 %)."""
    from msopt.fit import fit_nlp
    from msopt.flight import SpeedSweep
    from msopt.flutter import compare_flutter, pk_flutter, statespace_flutter
    from problems import transport

    p = transport.load()
    d = p.aero
    n = d.n_s
    ss = d.replace(Q=d.Q[:, :n, :n], n_c=0, n_g=0, n_h=0, row_labels=d.row_labels[:n],
                   col_labels=d.col_labels[:n])
    pw = PhysicalWeighting(p.structure, rho=p.rho, V=200.0)
    fit = fit_nlp(ss, lags=m, constraints=p.constraints, weighting=pw, free_roots=True)
    assert fit.solver_status == "Solve_Succeeded" and fit.success, fit.message
    sweep = SpeedSweep(p.rho, np.arange(200.0, 300.1, 4.0))  # around flutter (256.8 m/s)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        base = pk_flutter(ss, p.structure, sweep=sweep).first()
        model = statespace_flutter(fit, p.structure, sweep=sweep)
    assert not model.unstable_at_start
    assert abs(compare_flutter(model.first(), base).speed_pct) < 0.05


def _transport_structure():
    from problems import transport

    p = transport.load()
    d = p.aero
    n = d.n_s
    return p, d.replace(Q=d.Q[:, :n, :n], n_c=0, n_g=0, n_h=0, row_labels=d.row_labels[:n],
                        col_labels=d.col_labels[:n])


def test_rigid_body_normaliser_keeps_elastic_weights_off_the_smallest_k():
    """The rigid-body normaliser on the transport's structural block (5 rigid-body + 15
    elastic modes, first k = 0.001): ``C(ik)^-1`` (Eq. 33, computed here on its own) of
    the rigid-body freedoms grows as k -> 0, so the paper's Eq. 36 normaliser moves with
    the table's smallest k (by more than 4x when the k = 0.001 point is dropped). With
    the rule the elastic terms are ``|C^-1|_ji`` over their own largest weighted term
    (the same whether or not that point is tabulated), and the terms of rigid-body rows
    and columns keep ``|C^-1|_ji`` capped at ``W |Q| <= 1``."""
    p, ss = _transport_structure()
    s, q, V, n = p.structure, 0.5 * p.rho * 200.0**2, 200.0, ss.n_s
    raw = np.empty(ss.Q.shape)
    for ell, k in enumerate(ss.k):
        w = k * V / ss.b
        raw[ell] = np.abs(np.linalg.inv(-s.M * w**2 + 1j * s.B * w + s.K - q * ss.Q[ell])).T
    absQ = np.abs(ss.Q)
    mag = raw * absQ
    el = list(ss.elastic_modes)
    assert mag.max() / mag[1:].max() > 4.0  # Eq. 36's normaliser without k = 0.001: x4.2
    top = mag[:, el][:, :, el].max()
    assert mag[1:, el][:, :, el].max() == top  # the elastic one is not at k = 0.001
    expect = raw / top
    rigid = np.zeros((n, n), dtype=bool)
    rigid[list(ss.rigid_modes), :] = rigid[:, list(ss.rigid_modes)] = True
    with np.errstate(divide="ignore"):  # exact zeros of the table: no cap
        expect[:, rigid] = np.minimum(expect[:, rigid], 1.0 / absQ[:, rigid])
    pw = PhysicalWeighting(s, rho=p.rho, V=V, floor=1e-3)
    W = pw.weights(ss)
    free = expect * absQ.max(axis=0) >= 1e-3  # the floor (1e-3) does not bind there
    assert free[:, rigid].any() and free[:, ~rigid].any()
    np.testing.assert_allclose(W[free], expect[free], rtol=1e-9)
    Qb = W * absQ
    assert Qb[:, ~rigid].max() == pytest.approx(1.0, abs=1e-12)
    assert Qb[:, rigid].max() == pytest.approx(1.0, abs=1e-12)  # capped; raw: 7.6x the top
    assert mag[:, rigid].max() / top > 7
    cut = ss.replace(Q=ss.Q[1:], k=ss.k[1:])  # the table from k = 0.01 on
    W1 = PhysicalWeighting(s, rho=p.rho, V=V, floor=1e-3).weights(cut)
    np.testing.assert_allclose(W1[:, el][:, :, el], W[1:, el][:, :, el], rtol=1e-9)


def test_mixed_weighting_puts_every_block_on_the_structural_blocks_rms():
    """Mixed weighting of the transport's full table (physical structure and hinge rows,
    normalized control and gust columns): every block's RMS weighted magnitude equals
    the structural block's; the structural block keeps the weights of that block alone
    and the normalized blocks are Eq. 31 (``1 / max(max_l |Q_ij|, 1)``, computed here)
    times one factor each."""
    p, ss = _transport_structure()
    d = p.aero
    n, nc = d.n_s, d.n_c
    pw = PhysicalWeighting(p.structure, rho=p.rho, V=200.0, normalize_missing=True)
    assert pw.blocks(d) == {"structure": "physical", "controls": "normalized",
                            "gusts": "normalized", "hinge rows": "physical"}
    W = pw.weights(d)
    absQ = np.abs(d.Q)
    blocks = [(slice(0, n), slice(0, n)), (slice(0, n), slice(n, n + nc)),
              (slice(0, n), slice(n + nc, None)), (slice(n, None), slice(None))]
    rms = [np.sqrt(np.mean((W[:, r, c] * absQ[:, r, c]) ** 2)) for r, c in blocks]
    np.testing.assert_allclose(rms[1:], rms[0], rtol=1e-12)
    alone = PhysicalWeighting(p.structure, rho=p.rho, V=200.0).weights(ss)
    np.testing.assert_allclose(W[:, :n, :n], alone, rtol=1e-12)
    eq31 = 1.0 / np.maximum(absQ.max(axis=0), 1.0)  # Eq. 31, computed here
    for r, c in blocks[1:3]:
        ratio = W[:, r, c] / eq31[None, r, c]
        np.testing.assert_allclose(ratio, ratio.flat[0], rtol=1e-12)
        assert ratio.flat[0] < 0.25  # controls 0.22, gust 0.14 of Eq. 31
