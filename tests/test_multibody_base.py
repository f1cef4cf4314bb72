"""The multibody pantograph on a moving base (PantographLinkage.fmu):
the 3-DOF FMU's base inputs (base_z_m, base_vz_m_s, base_y_m, base_vy_m_s) and its
base_force_N output, the whole linkage riding on the hinge."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from pantograph_fmu.multibody import LinkageModel, LinkageParams

P = LinkageParams()
FS = P.static_force


@pytest.fixture(scope="module")
def fmu_path(tmp_path_factory) -> Path:
    from pantograph_fmu.build_multibody import build_fmu

    return build_fmu(tmp_path_factory.mktemp("linkage_fmu"))


def opened(fmu_path, y0=0.0):
    from orchestrator.fmi.checked import CoSimFMU
    from orchestrator.scenario.schema import FmuMapping

    fmu = CoSimFMU.open(fmu_path, FmuMapping(), {}, need_state=True)
    fmu.setup(0.0, FS, y0)
    return fmu


def refs(fmu, *names):
    return [fmu.value_reference(n) for n in names]


BASE = ("base_z_m", "base_vz_m_s", "base_y_m", "base_vy_m_s")
OUT = ("head_displacement", "head_velocity", "frame_displacement", "frame_velocity",
       "lower_frame_displacement", "lower_frame_velocity", "head_acceleration",
       "lower_arm_angle", "upper_arm_angle")


# ---------------------------------------------------------------------------- the model

def test_base_force_is_the_rate_of_the_linkages_momentum_plus_the_contact_force():
    """Newton on the whole linkage: ``base_force = F_c - F_u + d/dt sum m_i y_i'``, the
    momentum's rate by central differences of RK4 steps (the forces, not the formula)."""
    m = LinkageModel(P)
    rng = np.random.default_rng(3)
    for _ in range(5):
        x = m.x0 + rng.normal(size=6) * np.r_[0.05, 0.05, 0.01, 0.5, 0.5, 0.5]
        u = (float(rng.uniform(50, 250)), FS, float(rng.uniform(-20, 20)),
             float(rng.uniform(-20, 20)))
        h = 1e-5
        fwd = m.step(x, u, h)
        m_back = LinkageModel(replace(P, max_substep=1.0))
        m_back.psi_rest, m_back.s_rest = m.psi_rest, m.s_rest
        # backward in time: the same RK4 with -h (its own sub-step rule needs h > 0)
        k = [np.array(m.rhs_floats(x, u))]
        for c in (0.5, 0.5, 1.0):
            k.append(np.array(m.rhs_floats(x - c * h * k[-1], u)))
        back = x - h / 6 * (k[0] + 2 * k[1] + 2 * k[2] + k[3])
        rate = (m.vertical_momentum(fwd) - m.vertical_momentum(back)) / (2 * h)
        assert m.base_force(x, u) == pytest.approx(rate + u[0] - u[3], rel=1e-7, abs=1e-6)
    # at rest: the contact force (the 3-DOF's definition; the weight is not in it)
    assert m.base_force(m.x0, (FS, FS, 0.0, 0.0)) == pytest.approx(FS, rel=1e-12)


def test_base_kick_keeps_the_generalised_momentum():
    """The hinge's impulse does no work on q: ``dT_abs/dq' = M q' + v_b g(q)`` is the same
    before and after a jump of the base velocity; a jump and its reverse cancel."""
    m = LinkageModel(P)
    x = m.x0.copy()
    x[3:] = [0.1, -0.2, 0.3]
    y = m.base_kick(x, 0.25)
    M = m.mass_matrix(x)[0]
    g = np.array(m.weight_gradient(x))
    np.testing.assert_allclose(M @ y[3:] + 0.25 * g, M @ x[3:], rtol=0, atol=1e-12)
    assert np.array_equal(y[:3], x[:3])
    np.testing.assert_allclose(m.base_kick(y, -0.25), x, rtol=0, atol=1e-14)


# ---------------------------------------------------------------------------- the FMU

def test_fmu_has_the_base_variables_of_the_3dof_mapping(fmu_path):
    from fmpy import read_model_description

    from orchestrator.fmi.checks import describe_variable
    from orchestrator.scenario.schema import FmuMapping

    md = read_model_description(str(fmu_path))
    var = {v["name"]: v for v in map(describe_variable, md.modelVariables)}
    m = FmuMapping()
    for fld in ("base_z", "base_vz", "base_y", "base_vy"):
        assert var[getattr(m, fld)]["causality"] == "input", fld
    for fld in ("base_force", "head_lateral"):
        assert var[getattr(m, fld)]["causality"] == "output", fld


def test_base_inputs_at_zero_give_the_fixed_base_run_bit_for_bit(fmu_path):
    """Base inputs set to 0.0 at every step: every output equals the model stepped on a
    fixed base (today's FMU), step by step, to the bit; the base force is the model's."""
    fmu = opened(fmu_path, 0.02)
    try:
        m = LinkageModel(P, head_initial_position=0.02)
        x = m.x0
        rb, ro = refs(fmu, *BASE), refs(fmu, *OUT)
        rf, rl = refs(fmu, "base_force_N")[0], refs(fmu, "head_lateral_displacement")[0]
        for k, F in enumerate([150.0, 140.0, 160.0, 145.0, 120.0, 170.0]):
            fmu.set_real(rb, [0.0] * 4)
            fmu.set_contact_force(F)
            fmu.do_step(k * 1e-3, 1e-3)
            u = (F, FS, 0.0, 0.0)
            x = m.step(x, u, 1e-3)
            want = [m.head_height(x) - P.working_height, m.head_velocity(x),
                    m.apex_height(x) + P.d_head + m.s_rest - P.working_height,
                    m.apex_velocity(x), m.h0(x[0]) - m.h0(m.x0[0]), m.dh0(x[0]) * x[3],
                    m.head_acceleration(x, u), x[0], x[1]]
            assert fmu.get_real(ro) == want
            assert fmu.get_real([rf, rl]) == [m.base_force(x, u), 0.0]
    finally:
        fmu.close()


def run_on_base(fmu_path, base, n, h=1e-3, F=FS):
    """Head displacement and base force after each of ``n`` steps, ``base(t0, h)`` giving the
    held base inputs (z, vz, y, vy) of the step from t0."""
    fmu = opened(fmu_path)
    try:
        rb = refs(fmu, *BASE)
        ro = refs(fmu, "head_displacement", "base_force_N", "head_lateral_displacement")
        out = []
        for k in range(n):
            fmu.set_real(rb, list(base(k * h, h)))
            fmu.set_contact_force(F)
            fmu.do_step(k * h, h)
            out.append(fmu.get_real(ro))
        return np.array(out)
    finally:
        fmu.close()


def test_constant_base_offset_moves_the_settled_head_by_it(fmu_path):
    """A roof raised by 20 mm (and 5 mm to the side) from the start: the head is 20 mm
    higher, the rest unchanged (nothing accelerates), and the force on the roof is the
    contact force."""
    n = 50
    fixed = run_on_base(fmu_path, lambda t, h: (0.0, 0.0, 0.0, 0.0), n)
    moved = run_on_base(fmu_path, lambda t, h: (0.02, 0.0, 0.005, 0.0), n, F=FS)
    np.testing.assert_allclose(moved[:, 0] - fixed[:, 0], 0.02, rtol=0, atol=1e-15)
    assert np.array_equal(moved[:, 1], fixed[:, 1])
    np.testing.assert_allclose(moved[:, 1], FS, rtol=1e-9)
    assert np.all(moved[:, 2] == 0.005)


def predicted_transmissibility(f_hz: float) -> complex:
    """Head motion per base motion of the linearisation: relative coordinates driven by the
    base acceleration ``-w^2 Z`` through ``-M^-1 g(q)`` (the weight with G + a_b), the head
    free (contact force constant), plus the base itself."""
    m = LinkageModel(P)
    A, _ = m.linearise()
    M = m.mass_matrix(m.x0)[0]
    b = np.r_[np.zeros(3), -np.linalg.solve(M, np.array(m.weight_gradient(m.x0)))]
    w = 2 * np.pi * f_hz
    rel = m.head_row() @ np.linalg.solve(1j * w * np.eye(6) - A, b) * (-w * w)
    return 1.0 + rel


def low_frequency_coefficient() -> float:
    """``T - 1 -> -j w tau`` as f -> 0 (s), by hand: at low frequency only the rigid-body
    mode moves, theta along the ideal guide, with the base damper alone holding it:
    ``c_base theta' = -a_b G_theta``, ``G_theta = d(sum m_i y_i)/dtheta`` along the guide,
    and the head moves ``h0' theta``; so ``tau = h0' G_theta / c_base``."""
    m = LinkageModel(P)
    th = m.x0[0]
    G_theta = (m.g_th * np.cos(th) + m.g_ph * np.cos(m.phi0(th)) * m.dphi0(th)) / 9.81
    return m.dh0(th) * G_theta / P.c_base


def test_transmissibility_tends_to_1_as_the_closed_form_says():
    """The linearisation's head/base ratio tends to 1 with ``T - 1 = -j w tau`` (tau =
    0.495 s: the frame's weight referred to the head, 32.1 kg, over c_base's 64.9 N s/m)."""
    tau = low_frequency_coefficient()
    assert tau == pytest.approx(0.4951, abs=1e-4)
    for f in (0.003, 0.01):  # the lag: Im T = -w tau; the rest of T - 1 is O(w^2)
        T = predicted_transmissibility(f)
        assert T.imag / (2 * np.pi * f) == pytest.approx(-tau, rel=2e-3)
        assert abs(T.real - 1.0) < 0.05 * abs(T.imag)


@pytest.mark.parametrize("f_hz", [pytest.param(0.03, marks=pytest.mark.slow), 0.1, 0.4, 1.5])
def test_slow_base_sine_is_followed(fmu_path, f_hz):
    """A 0.5 mm base sine (the vehicle port's held values: the step's mean position and
    velocity), contact force constant: the fitted head/base ratio is the linearisation's to
    2e-3 (what is left grows with the amplitude: the linkage's own nonlinearity), and
    ``|T - 1|`` falls with f as the closed form ``w tau`` (the frame does not follow faster
    than its damper lets the cam-balanced, neutral linkage be carried)."""
    Z, h = 5e-4, 1e-3
    w = 2 * np.pi * f_hz

    def base(t0, h):
        z = Z * 0.5 * (np.sin(w * t0) + np.sin(w * (t0 + h)))
        v = Z * 0.5 * w * (np.cos(w * t0) + np.cos(w * (t0 + h)))
        return z, v, 0.0, 0.0

    settle = 4.0  # s: the rigid-body mode decays at 2.76 1/s
    n = int(round((settle + 1.0 / f_hz) / h))
    y = run_on_base(fmu_path, base, n)[:, 0]
    t = (np.arange(n) + 1) * h
    keep = t > settle
    tk = t[keep]
    # offset and trend: the start's transient in the near-neutral mode (+0.0007 1/s)
    X = np.c_[np.sin(w * tk), np.cos(w * tk), np.ones(tk.size), tk - tk.mean()]
    c = np.linalg.lstsq(X, y[keep], rcond=None)[0]
    T = complex(c[0], c[1]) / Z  # base Z sin(wt) = Z Im e^{jwt}: head Z Im(T e^{jwt})
    want = predicted_transmissibility(f_hz)
    print(f"{f_hz} Hz: T = {T:.6f}, linearisation {want:.6f}, |T - 1| = {abs(T - 1):.4f}, "
          f"w tau = {w * low_frequency_coefficient():.4f}")
    assert abs(T - want) < 2e-3 * abs(want)
    if f_hz <= 0.1:
        assert abs(T - 1.0) == pytest.approx(w * low_frequency_coefficient(), rel=0.03)


# ---------------------------------------------------------------------------- under a vehicle

TINY_SET = {"catenary.element_length_m": 0.25, "simulation.settle_s": 0.2,
            "simulation.ramp_s": 0.2, "simulation.eval_first_span": 2,
            "simulation.eval_last_span": 2, "output.plots": False}


def test_linkage_runs_under_a_vehicle_with_the_default_mapping(fmu_path, tmp_path):
    """scenarios/linkage.toml, shortened, on the stand-in vehicle of
    tests/support/vehicle_standin.py (as tests/test_vehicle_cosim.py runs the 3-DOF): a
    roof at rest gives the fixed-base run bit for bit; a 10 mm, 2 Hz roof sine reaches the
    contact force at 2 Hz over the window, and the force on the roof starts at the static
    force."""
    from support.paths import ROOT
    from support.vehicle_standin import build_roof_sine_fmu

    from orchestrator.coupling import prepare, run_cosim
    from orchestrator.coupling.pantographs import open_pantograph
    from orchestrator.coupling.vehicle import check_vehicle, on_vehicle, open_vehicle
    from orchestrator.fmi.builtin import resolve_fmu
    from orchestrator.results.stats import contact_statistics
    from orchestrator.scenario import VehicleSection, apply_overrides, load_scenario

    roof = build_roof_sine_fmu(tmp_path / "vehicle")
    sc = apply_overrides(load_scenario(ROOT / "scenarios" / "linkage.toml"), TINY_SET)
    sc = replace(sc, pantograph=replace(sc.pantograph, fmu=str(fmu_path)))

    def run(sc):
        setup = prepare(sc)
        fmu, z_off = open_pantograph(sc, resolve_fmu(sc), setup)
        vehicle = None
        try:
            path = check_vehicle(sc, fmu)
            vehicle = open_vehicle(sc, path) if path is not None else None
            return setup, run_cosim(setup, on_vehicle(sc, fmu, vehicle, setup),
                                    z_offset_m=z_off)
        finally:
            fmu.close()
            if vehicle is not None:
                vehicle.close()

    def on_roof(**par):
        return replace(sc, vehicle=VehicleSection(fmu=str(roof), parameters=par))

    def std(setup, r):
        return contact_statistics(r.col("t_s"), r.col("x_m"), r.col("contact_force_N"),
                                  setup.window_m, 20.0)["std_N"]

    # with the reaction onto the roof, the linkage's base force output is found too
    from fmpy import read_model_description

    from orchestrator.coupling.vehicle import pantograph_base_problems
    from orchestrator.fmi.checks import describe_variable

    pvars = [describe_variable(v)
             for v in read_model_description(str(fmu_path)).modelVariables]
    with_reaction = replace(sc, vehicle=VehicleSection(fmu=str(roof), reaction=True))
    assert pantograph_base_problems(with_reaction, pvars, fmu_path.name) == []
    assert pantograph_base_problems(with_reaction, pvars[:3], fmu_path.name) != []
    s0, fixed = run(sc)
    _, flat = run(on_roof())
    n = fixed.data.shape[1]
    assert np.array_equal(flat.data[:, :n], fixed.data)
    s1, moved = run(on_roof(amplitude_z_m=0.01, frequency_z_hz=2.0))
    assert moved.col("base_force_N")[0] == pytest.approx(FS, abs=1e-9)
    assert np.max(np.abs(moved.col("base_z_m"))) == pytest.approx(0.01, rel=1e-3)
    x = fixed.col("x_m")
    win = (x >= s0.window_m[0]) & (x <= s0.window_m[1])
    t = fixed.col("t_s")[win]
    dF = (moved.col("contact_force_N") - fixed.col("contact_force_N"))[win]
    w = 2 * np.pi * 2.0
    X = np.c_[np.sin(w * t), np.cos(w * t), np.ones(t.size)]
    c = np.linalg.lstsq(X, dF, rcond=None)[0]
    amp, rms = float(np.hypot(c[0], c[1])), float(np.sqrt(np.mean((dF - c[2])**2)))
    print("std fixed / on the roof sine (N):", std(s0, fixed), std(s1, moved),
          "2 Hz part of the change (N):", amp, "rms change:", rms, "mean", c[2])
    # measured: 11.6 N at 2 Hz, rms 12.3 N, mean +0.9 N (a rigid wire would take
    # |T| Z / |Y| = 22 N at 2 Hz)
    assert amp > 5.0 and amp / np.sqrt(2) > 0.5 * rms  # the roof is felt, at its frequency
    assert abs(c[2]) < 0.2 * amp  # a zero-mean roof leaves the mean force
