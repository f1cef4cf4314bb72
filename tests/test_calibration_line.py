"""Line and sensor effects of the calibration library, and the location of the residual.

Line effects change the catenary model (tension, wire mass, dropper lengths, a support's
height): checked against closed forms and static solutions. Sensor effects change the
comparison only. The location is checked on residuals constructed here.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from catenary_fe.errors import InputError
from catenary_fe.mesh import W_C, W_M
from catenary_fe.static import solve_static, static_catenary
from orchestrator.coupling import effects as fx
from orchestrator.scenario import apply_overrides, load_scenario
from orchestrator.workflows.calibration.location import locate

SHORT = {"catenary.n_spans": 5, "simulation.eval_last_span": 4, "simulation.settle_s": 0.2,
         "catenary.element_length_m": 0.25}


@pytest.fixture(scope="module")
def short_sc():
    return apply_overrides(load_scenario("scenarios/paper.toml"), SHORT)


def test_no_effect_values_switch_the_line_effects_off(short_sc):
    assert fx.active_effects(short_sc.effects) == {}
    assert not fx.is_on("tension", {"contact_factor": 1.0, "messenger_factor": 1.0})
    assert fx.is_on("tension", {"contact_factor": 0.92, "messenger_factor": 1.0})
    assert not fx.is_on("dropper_pattern", {"pattern_m": ()})
    assert fx.is_on("dropper_pattern", {"pattern_m": (0.0, 0.001)})
    # the plain line through line_model is the plain static solution
    m0, s0, _ = static_catenary(short_sc.catenary)
    assert np.allclose(solve_static(fx.line_model(short_sc.catenary, {})).u, s0.u)


def test_tension_and_mass_factors_change_the_wave_speed_as_sqrt_T_over_rho(short_sc):
    cat = short_sc.catenary
    c2 = fx.line_catenary(cat, {"tension": {"contact_factor": 0.92, "messenger_factor": 1.1},
                                "wire_mass": {"contact_factor": 1.2}})
    assert c2.contact_wire.tension_N == pytest.approx(0.92 * cat.contact_wire.tension_N)
    assert c2.messenger.tension_N == pytest.approx(1.1 * cat.messenger.tension_N)
    c_wave = math.sqrt(c2.contact_wire.tension_N / c2.contact_wire.mass_per_length_kg_m)
    c_design = math.sqrt(cat.contact_wire.tension_N / cat.contact_wire.mass_per_length_kg_m)
    assert c_wave / c_design == pytest.approx(math.sqrt(0.92 / 1.2))
    # the droppers keep their installed lengths: a tension error changes the wires only
    m0, _, _ = static_catenary(cat)
    m1 = fx.line_model(cat, {"tension": {"contact_factor": 0.92, "messenger_factor": 1.0}})
    assert np.array_equal(m1.dropper_length_m, m0.dropper_length_m)


def test_support_offset_raises_that_support_by_the_offset(short_sc):
    cat = short_sc.catenary
    m0, s0, _ = static_catenary(cat)
    m = fx.line_model(cat, {"support_height": {"x_m": 101.0, "offset_m": 0.02}})
    u = solve_static(m).u
    node = m.mesh.support_nodes[2]  # the support at 100 m, the nearest to 101 m
    # the messenger's support spring (1e7 N/m) is displaced by 20 mm: the messenger follows
    # it within k_wires/k_support
    dm = u[m.mesh.dof(node, W_M)] - s0.u[m0.mesh.dof(node, W_M)]
    assert dm == pytest.approx(0.02, rel=2e-3)
    # the other supports stay
    other = m.mesh.support_nodes[4]
    assert abs(u[m.mesh.dof(other, W_M)] - s0.u[m0.mesh.dof(other, W_M)]) < 1e-5
    # the contact wire rises there, less than the messenger (the droppers' stretch)
    dc = u[m.mesh.dof(node, W_C)] - s0.u[m0.mesh.dof(node, W_C)]
    assert 0.5 * 0.02 < dc < 0.02


def test_support_stiffness_adds_the_factor_to_that_supports_springs_only(short_sc):
    import scipy.sparse.linalg as spla

    cat = short_sc.catenary
    m0 = fx.line_model(cat, {})
    m = fx.line_model(cat, {"support_stiffness": {"x_m": 148.0, "factor": 5.0}})
    node = m.mesh.support_nodes[3]  # the support at 150 m, the nearest to 148 m
    dm, dc = m.mesh.dof(node, W_M), m.mesh.dof(node, W_C)
    for A, A0 in ((m.K, m0.K), (m.K_wires, m0.K_wires)):
        D = (A - A0).tocoo()
        D.eliminate_zeros()
        got = dict(zip(zip(D.row.tolist(), D.col.tolist()), D.data.tolist()))
        assert got == pytest.approx({(dm, dm): 4.0 * cat.messenger_support_stiffness_N_m,
                                     (dc, dc): 4.0 * cat.registration_arm_stiffness_N_m})
    # two springs added at two DOFs: Woodbury's closed form of the new flexibility at the
    # arm's DOF, from the plain flexibility's 2x2 block G at (dm, dc): d' = d - g (D^-1 +
    # G)^-1 g, D the added stiffnesses; almost all of it the arm's (1/d' = 1/d + 4 k_arm
    # within 0.2 %: the bracket is rigid either way)
    G = np.empty((2, 2))
    for i, dof in enumerate((dm, dc)):
        e = np.zeros(m.n_dof)
        e[dof] = 1.0
        G[:, i] = spla.spsolve(m0.K.tocsc(), e)[[dm, dc]]
    Dk = 4.0 * np.array([cat.messenger_support_stiffness_N_m, cat.registration_arm_stiffness_N_m])
    d_expect = G[1, 1] - G[1] @ np.linalg.solve(np.diag(1 / Dk) + G, G[:, 1])
    e = np.zeros(m.n_dof)
    e[dc] = 1.0
    d1 = spla.spsolve(m.K.tocsc(), e)[dc]
    assert d1 == pytest.approx(d_expect, rel=1e-9)
    assert 1 / d1 - 1 / G[1, 1] == pytest.approx(Dk[1], rel=2e-3)
    # fitted as log10 of the factor, whose 0 is no effect
    spec = next(s for s in fx.located_specs([("support", 150.0)])
                if s.name == "support_stiffness")
    assert spec.params(np.array([math.log10(5.0)]))["factor"] == pytest.approx(5.0)
    assert spec.theta({"factor": 0.01, "x_m": 150.0}) == pytest.approx([-2.0])
    assert not fx.is_on("support_stiffness", {"x_m": 150.0, "factor": 1.0})
    assert "support_stiffness" in fx.LINE_EFFECTS


def test_dropper_errors_lower_the_wire_and_a_long_one_hangs_slack(short_sc):
    cat = short_sc.catenary
    m0, s0, _ = static_catenary(cat)
    pat = np.zeros(cat.n_droppers)
    pat[3] = 0.01
    m = fx.line_model(cat, {"dropper_pattern": {"pattern_m": tuple(pat)}})
    assert np.allclose(m.dropper_length_m - m0.dropper_length_m, np.tile(pat, cat.n_spans))
    u = solve_static(m).u
    for span in range(cat.n_spans):  # every span's fourth dropper: the wire lower there
        node = m.mesh.dropper_nodes[span * cat.n_droppers + 3]
        assert u[m.mesh.dof(node, W_C)] < s0.u[m0.mesh.dof(node, W_C)] - 1e-3
    md = fx.line_model(cat, {"dropper_defect": {"x_m": 122.0, "length_error_m": 0.05}})
    st = solve_static(md)
    x_slack = md.mesh.dropper_nodes[~st.active] * md.mesh.element_length_m
    assert x_slack.tolist() == [122.75]  # the dropper nearest 122 m, alone
    with pytest.raises(InputError, match="dropper_pattern.pattern_m: 2 values"):
        fx.line_model(cat, {"dropper_pattern": {"pattern_m": (0.0, 0.01)}})


def test_a_scenario_with_line_effects_runs_on_the_changed_line(short_sc, tmp_path):
    from orchestrator.coupling import prepare

    sc = apply_overrides(short_sc, {"effects.tension.contact_factor": 0.9})
    s0, s1 = prepare(short_sc), prepare(sc)
    assert s1.model.params.contact_wire.tension_N == pytest.approx(18000.0)
    assert not np.allclose(s0.u_gravity, s1.u_gravity)


def test_sensor_effects_act_in_the_comparison():
    x = np.linspace(100.0, 200.0, 11)
    d = {"odometry": {"scale_error": 0.004, "offset_m": 0.5}}
    xt = fx.true_position(x * 1.004 + 0.5, d)
    assert np.allclose(xt, x)
    F = np.full(3, 150.0)
    assert np.allclose(fx.recorded_force(F, {"force_channel": {"gain_error": 0.1,
                                                               "offset_N": -5.0}}), 160.0)
    assert fx.true_position(x, {}) is x


def _bump_runs(x_bump, speeds, noise=0.5, seed=0):
    rng = np.random.default_rng(seed)
    runs = []
    for v in speeds:
        x = np.arange(100.0, 200.0, v / 3.6 / 200.0)  # 200 Hz
        r = 20.0 * np.exp(-0.5 * ((x - x_bump) / 1.5) ** 2) + noise * rng.standard_normal(len(x))
        runs.append((v, x, r))
    return runs


def test_a_bump_at_the_same_position_at_two_speeds_is_located_within_one_bay(short_sc):
    cat = short_sc.catenary
    x_bump = 137.0  # 37 m into the third span: between the droppers at 132.0 and 138.75 m
    loc = locate(_bump_runs(x_bump, [250.0, 305.0]), cat.span_m, cat.dropper_x_m, cat.n_spans)
    assert loc["position_coherence"] > 0.9
    kinds = dict(loc["candidates"])
    assert "dropper" in kinds and "support" not in kinds
    bay = max(np.diff(np.concatenate([[0.0], cat.dropper_x_m, [cat.span_m]])))
    assert abs(kinds["dropper"] - x_bump) < bay
    assert loc["worst_bay"]["from_m"] <= x_bump <= loc["worst_bay"]["to_m"]
    assert "the line's" in loc["reading"]
    # at a support: the support is proposed too
    loc = locate(_bump_runs(150.3, [250.0, 305.0]), cat.span_m, cat.dropper_x_m, cat.n_spans)
    assert dict(loc["candidates"]).get("support") == 150.0


def test_a_residual_that_follows_time_is_not_located(short_sc):
    cat = short_sc.catenary
    runs = []
    for v in (250.0, 305.0):  # a 7 Hz pantograph mode: its wavelength changes with speed
        t = np.arange(0.0, 100.0 / (v / 3.6), 1 / 200.0)
        x = 100.0 + v / 3.6 * t
        runs.append((v, x, 20.0 * np.sin(2 * np.pi * 7.0 * t) * np.exp(-((t - 0.5) ** 2))))
    loc = locate(runs, cat.span_m, cat.dropper_x_m, cat.n_spans)
    assert loc["position_coherence"] < 0.5
    assert loc["candidates"] == []
    assert "not locked to the position" in loc["reading"]


def _ring_runs(x0, speeds, signs, f_hz=8.0, decay_m=8.0, noise=1.0, seed=0):
    """The pantograph ringing behind a local defect at ``x0``: a decaying f_hz oscillation
    in time that starts at x0, its sign per run (the phase the defect excites differs with
    the speed)."""
    rng = np.random.default_rng(seed)
    runs = []
    for v, sign in zip(speeds, signs):
        x = np.arange(100.0, 200.0, v / 3.6 / 200.0)  # 200 Hz
        s = np.clip(x - x0, 0.0, None)
        r = np.where(x > x0, sign * 20.0 * np.exp(-s / decay_m)
                     * np.sin(2 * np.pi * f_hz * s / (v / 3.6) + 0.5), 0.0)
        runs.append((v, x, r + noise * rng.standard_normal(len(x))))
    return runs


def test_a_defect_whose_ringing_differs_between_speeds_is_located_by_its_energy(short_sc):
    """A missing dropper's residual (tests/test_calibration_line_truths.py) has a signed
    coherence of -0.46 between 250 and 305 km/h, yet its RMS per bay peaks in the same bay
    at both: the energy, not the signal, is what is locked to the position."""
    cat = short_sc.catenary
    x0 = 172.75  # a dropper
    loc = locate(_ring_runs(x0, [250.0, 305.0], [1.0, -1.0]), cat.span_m, cat.dropper_x_m,
                 cat.n_spans)
    assert loc["position_coherence"] < 0  # the signals disagree
    assert loc["envelope_coherence"] > 0.9
    assert loc["envelope_bay"]["from_m"] <= x0 < loc["envelope_bay"]["to_m"]
    assert ("dropper", x0) in loc["candidates"]
    assert "same bays at every speed" in loc["reading"]
    # noise alone: the energies do not agree, nothing proposed
    rng = np.random.default_rng(1)
    runs = [(v, x, 2.0 * rng.standard_normal(len(x))) for v in (250.0, 305.0)
            for x in [np.arange(100.0, 200.0, v / 3.6 / 200.0)]]
    loc = locate(runs, cat.span_m, cat.dropper_x_m, cat.n_spans)
    assert loc["candidates"] == [] and loc["envelope_bay"] is None
