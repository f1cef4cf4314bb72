"""Curves and tunnels: the contact wire's chord offsets and the car
body's quasi-static sway in a curve move the contact point on the strip by what the geometry
gives by hand; a tunnel scales the aerodynamic uplift inside it."""

from __future__ import annotations

import math
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from support.paths import ROOT

from catenary_fe.errors import InputError
from catenary_fe.kinematics import Kinematics
from orchestrator.coupling import effects as fx
from orchestrator.coupling import lateral_position, prepare, run_cosim
from orchestrator.coupling.pantographs import open_pantograph, with_effects
from orchestrator.coupling.track import G, TrackPlan, vehicle_flexibility
from orchestrator.fmi.builtin import resolve_fmu
from orchestrator.scenario import load_scenario, parse_scenario
from orchestrator.scenario.track import CurveEntry, TrackSection, TunnelEntry


def quick(sc, **sim):
    """The paper's study, coarse and short (the window is span 3)."""
    sc = sc.with_overrides(element_length_m=0.25)
    sim.setdefault("eval_last_span", 3)
    return replace(sc, simulation=replace(sc.simulation, **sim),
                   output=replace(sc.output, plots=False))


@pytest.fixture(scope="module")
def quick_paper():
    return quick(load_scenario(ROOT / "scenarios" / "paper.toml"))


def with_track(sc, **track):
    return replace(sc, track=TrackSection(**track))


def run(sc):
    setup = prepare(sc)
    fmu, z_off = open_pantograph(sc, resolve_fmu(sc), setup)
    try:  # with the scenario's [effects] on, as pcsim run
        return setup, run_cosim(setup, with_effects(sc, fmu, setup), z_offset_m=z_off)
    finally:
        fmu.close()


# ---------------------------------------------------------------------------- geometry

def test_chord_offset_is_the_versine_at_mid_span_and_zero_at_the_supports(quick_paper):
    L, R = 50.0, 1000.0
    sc = with_track(quick_paper, curves=(CurveEntry(from_m=0.0, to_m=500.0, radius_m=R),))
    plan = TrackPlan(sc, np.arange(11) * L)
    # the versine of a 50 m chord on a 1000 m circle: R - sqrt(R^2 - (L/2)^2), to the
    # parabola's relative error L^2/(16 R^2) = 1.6e-4
    exact = R - math.sqrt(R * R - (L / 2) ** 2)
    assert plan.chord_offset(125.0) == pytest.approx(L * L / (8 * R), rel=1e-12)
    assert plan.chord_offset(125.0) == pytest.approx(exact, rel=2e-4)
    for x in (100.0, 150.0, 200.0):
        assert plan.chord_offset(x) == pytest.approx(0.0, abs=1e-12)
    s = 10.0  # s (L - s) / (2 R) anywhere in the span, toward the centre (left)
    assert plan.chord_offset(100.0 + s) == pytest.approx(s * (L - s) / (2 * R), rel=1e-12)
    # a curve to the right: the same, to the right
    sc_r = with_track(quick_paper, curves=(CurveEntry(from_m=0.0, to_m=500.0, radius_m=-R),))
    assert TrackPlan(sc_r, np.arange(11) * L).chord_offset(125.0) == \
        pytest.approx(-L * L / (8 * R), rel=1e-12)


def test_a_curve_beginning_mid_span_offsets_the_chord_by_its_part():
    """The curve begins at mid-span: over the straight half the track is the tangent, over
    the curved half it bends away from it by kappa u^2/2 (u from the curve's start), so the
    next support is kappa (L/2)^2/2 off the tangent and the chord to it is off the tangent
    by that times s/L: at a quarter span kappa (L/2)^2/2 / 4 (the track still on the
    tangent), at mid-span kappa L^2/16, at three quarters kappa (L/2)^2/2 * 3/4 less the
    track's own kappa (L/4)^2/2, kappa L^2 (3/32 - 1/32)."""
    L, R = 50.0, 800.0
    k = 1.0 / R
    sc = replace(load_scenario(ROOT / "scenarios" / "paper.toml"),
                 track=TrackSection(curves=(CurveEntry(from_m=125.0, to_m=500.0,
                                                       radius_m=R),)))
    plan = TrackPlan(sc, np.arange(11) * L)
    assert plan.chord_offset(125.0) == pytest.approx(k * L * L / 16, rel=1e-12)
    assert plan.chord_offset(112.5) == pytest.approx(k * (L / 2) ** 2 / 2 / 4, rel=1e-12)
    assert plan.chord_offset(137.5) == pytest.approx(k * L * L * (3 / 32 - 1 / 32), rel=1e-12)
    assert plan.chord_offset(110.0) == pytest.approx(k * (L / 2) ** 2 / 2 * 10 / 50,
                                                      rel=1e-12)
    assert plan.chord_offset(90.0) == 0.0  # the span before is straight


def test_vehicle_flexibility_is_the_suspensions_statics_by_hand():
    """builtin:Vehicle's defaults (docs/references/vehicle.md) under a unit outward
    acceleration: the body's force m_c at its centre of gravity goes through the four
    secondary lateral springs (2 k_sy a bogie) h_s below it, whose moment m_c h_s rolls the
    body on its air springs (roll stiffness 4 k_sz b_s^2); each bogie carries half of it and
    its own m_t on its four primary lateral springs (2 k_py a wheelset). The mount, at
    mount_height above the centre of gravity, moves by y_c + mount_height phi."""
    from vehicle_fmu.model import VehicleParams

    p = VehicleParams()
    phi = p.m_body * p.h_s / (4 * p.k_sz * p.b_s ** 2)
    y_t = (p.m_body / 2 + p.m_bogie) / (4 * p.k_py)
    y_c = p.m_body / (4 * p.k_sy) + p.h_s * phi + y_t
    assert vehicle_flexibility({}) == pytest.approx(y_c + p.mount_height * phi, rel=1e-12)
    # a stiffer air spring rolls the body less
    assert vehicle_flexibility({"k_sz": 2 * p.k_sz}) < vehicle_flexibility({})


def test_sway_is_the_cant_deficiency_times_the_flexibility(quick_paper):
    R, cant, v = 2000.0, 0.1, 305 / 3.6
    tr = dict(curves=(CurveEntry(from_m=0.0, to_m=500.0, radius_m=-R, cant_m=cant),),
              roll_coefficient=0.3, mount_height_m=4.0, roll_centre_height_m=0.6)
    plan = TrackPlan(with_track(quick_paper, **tr), np.arange(11) * 50.0)
    a_q = v * v / R - G * cant / 1.5
    assert plan.cant_deficiency(60.0, v) == pytest.approx(a_q, rel=1e-12)
    assert plan.flex_source == "coefficient"
    C = 0.3 * (4.0 - 0.6) / G
    assert plan.C == pytest.approx(C, rel=1e-12)
    # a curve to the right throws the body to the left (outward)
    assert plan.sway(60.0, v) == pytest.approx(C * a_q, rel=1e-12)
    assert plan.sway(600.0, v) == 0.0
    # at the balancing speed nothing sways
    v0 = math.sqrt(G * cant / 1.5 * R)
    assert plan.sway(60.0, v0) == pytest.approx(0.0, abs=1e-15)


def test_with_the_builtin_vehicle_auto_takes_its_flexibility(quick_paper):
    from orchestrator.scenario import VehicleSection

    sc = replace(with_track(quick_paper, curves=(CurveEntry(from_m=0, to_m=100,
                                                            radius_m=3000.0),)),
                 vehicle=VehicleSection(fmu="builtin:Vehicle",
                                        parameters={"h_s": 0.8}))
    plan = TrackPlan(sc, np.arange(11) * 50.0)
    assert plan.flex_source == "vehicle"
    assert plan.C == pytest.approx(vehicle_flexibility({"h_s": 0.8}), rel=1e-15)
    bad = replace(sc, vehicle=VehicleSection(), track=replace(sc.track, flexibility="vehicle"))
    with pytest.raises(InputError, match="track.flexibility"):
        TrackPlan(bad, np.arange(11) * 50.0)


# ---------------------------------------------------------------------------- runs

def test_a_curve_moves_the_lateral_position_by_the_geometry_and_nothing_else(quick_paper):
    """On the paper's line (50 m spans, stagger 0.2 m) in a 5000 m curve to the left with
    150 mm cant at 305 km/h (a_q = 0.45 m/s^2 at full speed; a versine of 62.5 mm): each
    row's lateral position is the straight run's plus the chord
    offset s (L - s)/(2R) plus the outward (rightward) sway C a_q; every other column is
    the straight run's bit for bit."""
    R, cant = 5000.0, 0.15
    _, straight = run(quick_paper)
    curved_sc = with_track(quick_paper, curves=(CurveEntry(from_m=0.0, to_m=400.0,
                                                           radius_m=R, cant_m=cant),))
    setup, curved = run(curved_sc)
    lat = curved.columns.index("lateral_m")
    others = [i for i in range(len(curved.columns)) if i != lat]
    assert np.array_equal(curved.data[:, others], straight.data[:, others])
    x, t = straight.col("x_m"), straight.col("t_s")
    cat = quick_paper.catenary
    assert np.array_equal(straight.col("lateral_m"),
                          lateral_position(x, cat.span_m, cat.stagger_m))
    s = np.mod(x, cat.span_m)
    v = np.array([setup.kin.speed(ti) for ti in t])
    C = 0.2 * (3.9 - 0.5) / G  # the defaults' coefficient
    a_q = v * v / R - G * cant / 1.5
    want = straight.col("lateral_m") + s * (cat.span_m - s) / (2 * R) + C * a_q
    assert np.allclose(curved.col("lateral_m"), want, rtol=0, atol=1e-12)
    # the versine, 62.5 mm, and at full speed the sway C a_q = 31 mm on top
    d = curved.col("lateral_m") - straight.col("lateral_m")
    assert 0.0625 + 0.03 < np.max(d) < 0.0625 + 0.032


def test_a_straight_track_section_is_todays_run(quick_paper):
    """[track] with its defaults written out, a tunnel without uplift to scale: today's
    run bit for bit."""
    _, today = run(quick_paper)
    sc = with_track(quick_paper, tunnels=(TunnelEntry(from_m=0.0, to_m=200.0),))
    _, same = run(sc)
    assert same.columns == today.columns
    assert np.array_equal(same.data, today.data)


# ---------------------------------------------------------------------------- tunnels

class _Head:
    """A pantograph port standing still that records the force it is handed."""

    def __init__(self):
        self.seen = []

    def head(self):
        return 0.0, 0.0

    def set_contact_force(self, F):
        self.seen.append(F)

    def do_step(self, t, h):
        pass


def test_tunnel_scales_the_uplift_inside_only():
    c, V, F = 0.002, 80.0, 120.0
    kin = Kinematics(0.0, V, 0.0, 0.0)  # x = V t from 0, no settling or ramp
    sc = replace(load_scenario(ROOT / "scenarios" / "paper.toml"),
                 track=TrackSection(tunnels=(TunnelEntry(from_m=100.0, to_m=200.0,
                                                         uplift_factor=1.7),)))
    from orchestrator.coupling.track import uplift_factor_of

    ctx = fx.PortContext(kin=kin, static_force_N=F, span_m=50.0, x0_m=0.0,
                         uplift_factor=uplift_factor_of(sc))
    head = _Head()
    port = fx.wrap(head, {"aero_uplift": {"coefficient_N_s2_m2": c}}, ctx, None)
    H = 0.01
    for x_mid in (50.0, 150.0, 199.0, 250.0):
        t_mid = x_mid / V
        port.set_contact_force(F)
        port.do_step(t_mid - H / 2, H)
        inside = 100.0 <= x_mid < 200.0
        assert F - head.seen[-1] == pytest.approx((1.7 if inside else 1.0) * c * V * V,
                                                  rel=1e-12)


def test_tunnel_scenario_loads_and_its_uplift_factor_is_in_the_tunnel():
    sc = load_scenario(ROOT / "scenarios" / "tunnel.toml")
    (tun,) = sc.track.tunnels
    assert tun.uplift_factor > 1 and sc.effects.aero_uplift.coefficient_N_s2_m2 > 0
    # the tunnel's spans: the contact wire lowered and the encumbrance reduced
    from catenary_fe.line import line_of

    line = line_of(sc.catenary)
    inside = [i for i, x in enumerate(line.support_x_m) if tun.from_m <= x <= tun.to_m]
    assert inside and all(line.contact_height_m[i] < 0 for i in inside)
    assert all(line.encumbrance_m[i] < sc.catenary.encumbrance_m for i in inside)


@pytest.mark.slow
def test_tunnel_scenario_runs(tmp_path):
    from orchestrator.run import execute_run

    sc = load_scenario(ROOT / "scenarios" / "tunnel.toml")
    sc = replace(sc, output=replace(sc.output, plots=False))
    s = execute_run(sc, out_parent=tmp_path, show_progress=False)
    assert s["status"] == "completed" and s["passed"]


@pytest.mark.slow
def test_tunnel_uplift_raises_the_mean_contact_force_inside_by_the_extra_uplift():
    """A steady upward force on the head reaches the wire whole (the pantograph's static
    balance): over the tunnel the mean contact force rises by (factor - 1) c v^2 against the
    same line with the factor 1, and stays put outside it before the portal. The portal's
    step excites the head and the line, so the mean over the tunnel's 100 m (1.2 s) is read
    to 10 %."""
    sc = quick(load_scenario(ROOT / "scenarios" / "tunnel.toml"), eval_last_span=9)
    tun = sc.track.tunnels[0]
    one = replace(sc, track=replace(sc.track, tunnels=(replace(tun, uplift_factor=1.0),)))
    _, r15 = run(sc)
    _, r10 = run(one)
    x = r15.col("x_m")
    assert np.array_equal(x, r10.col("x_m"))
    v = sc.simulation.speed_kmh / 3.6
    dF = r15.col("contact_force_N") - r10.col("contact_force_N")
    inside = (x >= tun.from_m) & (x < tun.to_m)
    want = (tun.uplift_factor - 1.0) * sc.effects.aero_uplift.coefficient_N_s2_m2 * v * v
    assert np.mean(dF[inside]) == pytest.approx(want, rel=0.1)
    assert np.all(dF[x < tun.from_m - 1.0] == 0.0)


# ---------------------------------------------------------------------------- checks

def _paper_table() -> dict:
    with open(ROOT / "scenarios" / "paper.toml", "rb") as f:
        t = tomllib.load(f)
    return t


def test_bad_track_sections_are_refused_naming_the_key(tmp_path):
    t = _paper_table()
    t["track"] = {"curves": [{"from_m": 300.0, "to_m": 200.0, "radius_m": 2000.0},
                             {"from_m": 100.0, "to_m": 250.0, "radius_m": 100.0},
                             {"from_m": 200.0, "to_m": 260.0, "radius_m": 2000.0},
                             {"from_m": 0.0, "to_m": 10.0, "radius_m": 0.0}],
                  "tunnels": [{"from_m": 0.0, "to_m": 1e5, "uplift_factor": 2.0}],
                  "flexibility": "guess"}
    with pytest.raises(InputError) as e:
        parse_scenario(t, str(tmp_path / "s.toml"))
    msg = str(e.value)
    assert "track.curves[4].radius_m: must not be 0" in msg
    assert "track.flexibility: must be one of" in msg
    t["track"]["curves"].pop()
    del t["track"]["flexibility"]
    with pytest.raises(InputError) as e:
        parse_scenario(t, str(tmp_path / "s.toml"))
    msg = str(e.value)
    assert "track.curves[1].to_m: must be > from_m" in msg
    assert "track.curves[3]: overlaps track.curves[2]" in msg
    assert "track.curves[2].radius_m: |100| m is under 2.5 times" in msg
    assert "track.tunnels[1].to_m: 100000 m is beyond the line's end" in msg
    assert "track.tunnels: an uplift_factor scales effects.aero_uplift, which is off" in msg
    assert "s.toml" in msg
    t["track"] = {"flexibility": "vehicle",
                  "curves": [{"from_m": 0.0, "to_m": 100.0, "radius_m": 2000.0}]}
    with pytest.raises(InputError, match=r"track.flexibility: 'vehicle' needs \[vehicle\] fmu"):
        parse_scenario(t, str(tmp_path / "s.toml"))


def test_on_a_swaying_vehicle_in_a_curve_the_lateral_check_reads_the_sum(quick_paper,
                                                                        tmp_path):
    """A vehicle FMU that is not builtin:Vehicle (the stand-in's prescribed roof sine)
    in a curve: the contact point on the strip is the stagger, plus the chord offset, less
    the roof's dynamic lateral motion (the step's mean, as the pantograph's base input),
    less the quasi-static sway from the roll coefficient; the summary's lateral_max_m is
    the largest of it over the window."""
    from support.vehicle_standin import build_roof_sine_fmu

    from orchestrator.results.store import read_timeseries
    from orchestrator.run import execute_run
    from orchestrator.scenario import VehicleSection

    R, cant, Y, fy = -4000.0, 0.1, 0.03, 0.5
    fmu = build_roof_sine_fmu(tmp_path / "fmu")
    sc = replace(with_track(quick_paper, curves=(CurveEntry(from_m=0.0, to_m=450.0,
                                                            radius_m=R, cant_m=cant),)),
                 vehicle=VehicleSection(fmu=str(fmu), parameters={"amplitude_y_m": Y,
                                                                  "frequency_y_hz": fy}))
    s = execute_run(sc, out_parent=tmp_path, show_progress=False)
    c = read_timeseries(Path(s["run_dir"]))
    x, t = c["x_m"], c["t_s"]
    cat = sc.catenary
    stagger = lateral_position(x, cat.span_m, cat.stagger_m)
    y_mean = np.concatenate([[0.0], 0.5 * (c["base_y_m"][1:] + c["base_y_m"][:-1])])
    s_ = np.mod(x, cat.span_m)
    chord = -s_ * (cat.span_m - s_) / (2 * abs(R))  # a curve to the right: to the right
    kin = prepare(sc).kin
    v = np.array([kin.speed(ti) for ti in t])
    a_q = v * v / abs(R) - G * cant / 1.5
    sway = +(0.2 * (3.9 - 0.5) / G) * a_q  # outward of a right-hand curve: to the left
    want = stagger + chord - y_mean - sway
    # the run folder keeps 12 significant digits: x_m at 400 m to 5e-10 m, which the
    # stagger's slope 0.008 and the chord's turn into at most 4e-12 m
    assert np.allclose(c["lateral_m"], want, rtol=0, atol=2e-11)
    w = (x >= s["window_m"][0]) & (x <= s["window_m"][1])
    assert s["lateral_max_m"] == pytest.approx(float(np.max(np.abs(want[w]))), abs=2e-11)


@pytest.mark.parametrize("name", ["tunnel", "curve"])
def test_paths_that_do_not_model_the_track_refuse_it_instead_of_leaving_it_out(tmp_path,
                                                                               name):
    """export-ssp (and the catenary FMU it packages) and synth-measurement do not model
    curves or tunnels: each refuses the scenario with one error naming the [track] stretches
    and the command, before anything is built or written."""
    from orchestrator.interop.catenary_fmu import build_catenary_fmu
    from orchestrator.interop.ssp import export_ssp
    from orchestrator.workflows.synth.generate import synthesize
    from orchestrator.workflows.synth.sensor import SensorModel

    sc = load_scenario(ROOT / "scenarios" / f"{name}.toml")
    what = "tunnels" if name == "tunnel" else "curves"
    with pytest.raises(InputError, match=f"export-ssp: .*track.{what}"):
        export_ssp(sc, tmp_path / "x.ssp")
    with pytest.raises(InputError, match=f"build-fmu --kind catenary.*track.{what}"):
        build_catenary_fmu(sc, tmp_path)
    with pytest.raises(InputError, match=f"synth-measurement.*track.{what}"):
        synthesize(sc, [250.0], {}, SensorModel(), tmp_path / "synth")
    assert not any(tmp_path.iterdir())
