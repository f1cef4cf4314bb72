"""`pcsim synth-measurement`: the truth effects at the pantograph port, the sensor model and
the measured-data folder. The calibration's recovery of these
data sets is tests/test_calibration_recovery.py."""

from __future__ import annotations

import csv
import json
import math
import tomllib
from dataclasses import dataclass, replace

import numpy as np
import pytest

from orchestrator.workflows.synth.effects import (
    TruthPort,
    parse_effect,
    parse_effects,
    wire_error_m,
)
from orchestrator.workflows.synth.pantograph import ModelPantograph
from orchestrator.workflows.synth.sensor import SensorModel, measure
from pantograph_fmu.model import DiscreteStepper, PantographParams, static_state

P = PantographParams(m1=6.0, m2=12.0, m3=10.0, k1=12340.0, k2=13600.0, k3=0.0, c1=30.0,
                     c2=0.0, c3=64.9, plate_mass=0.2, static_force=145.0)


@dataclass(frozen=True)
class ConstantSpeed:
    """Kinematics stand-in: x = x0 + V*t from t = 0."""

    x0_m: float
    speed_m_s: float

    def position(self, t: float) -> float:
        return self.x0_m + self.speed_m_s * t

    def speed(self, t: float) -> float:
        return self.speed_m_s


class RecordingPantograph:
    """An inner port that records what the wrapper hands it; its state is set by the test."""

    frame_inputs = True

    def __init__(self, y=None):
        self.p = P
        self.y = np.zeros(6) if y is None else np.asarray(y, dtype=float)
        self.calls: list[tuple[str, tuple]] = []

    def set_contact_force(self, F):
        self.calls.append(("F", (F,)))

    def set_frame_forces(self, up, low):
        self.calls.append(("frame", (up, low)))

    def do_step(self, t, h):
        self.calls.append(("step", (t, h)))

    def head(self):
        return float(self.y[0]), float(self.y[3])

    def state(self):
        return self.y.copy()

    def get_state(self):
        return None

    def set_state(self, s):
        pass

    def free_state(self, s):
        pass


# ---------------------------------------------------------------------------- the port

def test_model_pantograph_steps_as_the_fmu_model():
    """Without frame forces the truth's pantograph is the FMU's model (same exact ZOH)."""
    rng = np.random.default_rng(1)
    z0 = 0.01
    mp = ModelPantograph(P, z0)
    ref = DiscreteStepper(P)
    x = static_state(P, z0, P.static_force)
    for k in range(200):
        F = 145.0 + 30.0 * rng.standard_normal()
        mp.set_contact_force(F)
        mp.do_step(k * 1e-3, 1e-3)
        x = ref.step(x, F, 1e-3)
    assert np.allclose(mp.state(), x, rtol=1e-10, atol=1e-13)


def _handed_on(effects, y=None, V=305 / 3.6, F=150.0):
    """(head force, upper-frame force, lower-frame force) that a TruthPort with ``effects``
    hands its inner port in one macro step under the contact force ``F``, the inner port in
    state ``y``."""
    inner = RecordingPantograph(y)
    port = TruthPort(inner, ConstantSpeed(0.0, V), effects, P.static_force, n_sub=1)
    port.set_contact_force(F)
    port.do_step(0.0, 1e-3)
    (_, (F_head,)), (_, (up, low)), _ = inner.calls
    return F_head, up, low


def _state(compression_m=0.0, v_lower_m_s=0.0):
    """An inner state with the head spring ``compression_m`` beyond its static compression
    and the lower frame moving at ``v_lower_m_s``."""
    return [0.0, P.static_force / P.k1 + compression_m, 0.0, 0.0, 0.0, v_lower_m_s]


def test_aero_uplift_is_shared_and_grows_with_speed():
    """The aerodynamic force lifts the head (the force handed on to the head is lighter by
    its share) and the upper frame, in the ratio of frame_share, and nothing else; its
    quadratic part grows fourfold with twice the speed, its linear part twofold, and the
    two add."""
    F = 150.0

    def lift(c, b, V):
        aero = {"coefficient_N_s2_m2": c, "linear_N_s_m": b, "frame_share": 0.4}
        F_head, up, low = _handed_on({"aero_uplift": aero}, V=V, F=F)
        assert low == 0.0
        assert up == pytest.approx(0.4 / 0.6 * (F - F_head), rel=1e-12)
        return (F - F_head) + up

    V = 305 / 3.6
    quad, lin = lift(0.004, 0.0, V), lift(0.0, 0.02, V)
    assert quad > 0 and lin > 0  # upward
    assert lift(0.004, 0.0, 2 * V) == pytest.approx(4 * quad, rel=1e-12)
    assert lift(0.0, 0.02, 2 * V) == pytest.approx(2 * lin, rel=1e-12)
    assert lift(0.004, 0.02, V) == pytest.approx(quad + lin, rel=1e-12)


def test_frame_friction_opposes_the_lower_frame_and_saturates():
    """Friction acts on the lower frame alone, against its velocity, the same either way,
    growing with the speed up to force_N and reaching it far beyond the smoothing speed."""
    fric = {"frame_friction": {"force_N": 8.0, "smoothing_m_s": 0.005}}

    def friction(v):
        F_head, up, low = _handed_on(fric, _state(v_lower_m_s=v), F=150.0)
        assert F_head == 150.0 and up == 0.0
        return low

    assert friction(0.0) == 0.0
    speeds = (1e-4, 2e-3, 0.02, 1.0)
    for v in speeds:
        assert friction(-v) > 0 > friction(v)  # against the motion
        assert friction(-v) == pytest.approx(-friction(v), rel=1e-15)
        assert friction(-v) <= 8.0
    assert np.all(np.diff([friction(-v) for v in speeds]) > 0)
    assert friction(-1.0) == pytest.approx(8.0, rel=1e-12)  # 200 smoothing speeds


def test_nonlinear_head_spring_is_internal_odd_and_hardening():
    """The hardening head spring pushes head and upper frame apart with equal and opposite
    forces (none on the lower frame): zero at the static compression, odd in the compression
    beyond it, more than linear in it, its local stiffness rising by 2*a*|c| once |c| is
    far above the smoothing c_s."""
    a = 5e5
    nonlin = {"head_stiffness_nonlinear": {"coefficient_N_m2": a, "smoothing_m": 0.0005}}
    F = 150.0

    def on_head(c):
        F_head, up, low = _handed_on(nonlin, _state(c), F=F)
        assert low == 0.0
        assert up == pytest.approx(-(F - F_head), rel=1e-12, abs=1e-15)
        return F - F_head

    c = 0.003
    assert on_head(0.0) == 0.0
    assert on_head(c) > 0  # compressed beyond static: the head pushed up, the frame down
    assert on_head(-c) == pytest.approx(-on_head(c), rel=1e-9)
    assert on_head(2 * c) > 2 * on_head(c)
    k_loc = (on_head(c + 1e-7) - on_head(c - 1e-7)) / 2e-7
    assert k_loc == pytest.approx(2 * a * c, rel=0.02)


def test_effects_on_the_pantograph_superpose():
    """Aero uplift, friction and the nonlinear spring at once hand on the sum of what each
    hands on alone."""
    effects = {"aero_uplift": {"coefficient_N_s2_m2": 0.004, "linear_N_s_m": 0.02,
                               "frame_share": 0.4},
               "frame_friction": {"force_N": 8.0, "smoothing_m_s": 0.005},
               "head_stiffness_nonlinear": {"coefficient_N_m2": 5e5, "smoothing_m": 0.0005}}
    y, F = _state(0.003, -0.02), 150.0
    together = np.array(_handed_on(effects, y, F=F)) - [F, 0.0, 0.0]
    alone = sum(np.array(_handed_on({k: v}, y, F=F)) - [F, 0.0, 0.0]
                for k, v in effects.items())
    np.testing.assert_allclose(together, alone, rtol=1e-12)
    assert np.all(together != 0.0)


def test_aero_uplift_raises_the_steady_contact_force_by_the_whole_force():
    """With k3 = 0 a steady upward force on head and frame reaches the wire in full: the
    steady contact force against a stiff damped spring is F_s + c*v**2 + b*v."""
    aero = {"coefficient_N_s2_m2": 0.004, "linear_N_s_m": 0.02, "frame_share": 0.4}
    V = 300 / 3.6
    port = TruthPort(ModelPantograph(P, 0.0), ConstantSpeed(0.0, V), {"aero_uplift": aero},
                     P.static_force)
    k, c, H = 5e4, 800.0, 1e-3
    z_wire = -P.static_force / k
    F = P.static_force
    for n in range(4000):
        port.set_contact_force(F)
        port.do_step(n * H, H)
        z, v = port.head()
        F = k * (z - z_wire) + c * v
    assert F == pytest.approx(P.static_force + 0.004 * V**2 + 0.02 * V, rel=1e-4)


def test_wire_irregularity_shifts_the_gap_by_minus_the_wire_error():
    """The port's head height is the head's less the wire error at the pantograph, and its
    velocity that height's time derivative. Past the first wavelength the error's Fourier
    components are the fundamental (amplitude_m, phase_rad at x = 0) and the second
    harmonic (harmonic2_ratio of it, phase 2*phase_rad + harmonic2_phase_rad), nothing
    else; over the first wavelength it fades in, between nothing and the full error."""
    w = {"amplitude_m": 0.005, "wavelength_m": 50.0, "phase_rad": 0.3,
         "harmonic2_ratio": 0.3, "harmonic2_phase_rad": 0.7}
    V, H, n = 80.0, 1e-3, 2500  # to x = 200 m; 625 samples a wavelength
    kin = ConstantSpeed(0.0, V)
    port = TruthPort(RecordingPantograph(), kin, {"wire_irregularity": w}, P.static_force)
    z, v = np.zeros(n), np.zeros(n)
    for i in range(n):
        port.do_step(i * H, H)
        z[i], v[i] = port.head()
    x = kin.position(np.arange(n) * H + H)
    for i in range(0, n, 97):  # the inner head stays at 0: the height is -e
        assert z[i] == pytest.approx(-wire_error_m(w, x[i], 0.0)[0], abs=1e-15)
    dzdt = (z[2:] - z[:-2]) / (2 * H)
    assert np.max(np.abs(v[1:-1] - dzdt)) < 1e-3 * np.max(np.abs(v))
    one = (x > 100.0 - 1e-9) & (x < 150.0 - 1e-9)  # one whole wavelength, past the fade-in
    assert one.sum() == 625
    k = 2 * np.pi / 50.0
    coef = [2 * np.mean(-z[one] * np.exp(-1j * m * k * x[one])) for m in range(5)]
    assert abs(coef[0]) < 1e-15  # no mean
    assert abs(coef[1]) == pytest.approx(0.005, rel=1e-12)
    assert np.angle(coef[1]) == pytest.approx(0.3, rel=1e-12)
    assert abs(coef[2]) == pytest.approx(0.3 * 0.005, rel=1e-12)
    assert np.angle(coef[2]) == pytest.approx(2 * 0.3 + 0.7, rel=1e-12)
    assert max(abs(coef[3]), abs(coef[4])) < 1e-15
    # the fade-in: from nothing at the start, a growing share of the full error
    assert wire_error_m(w, 0.0, 0.0) == (0.0, 0.0)
    xs = np.linspace(1.0, 49.0, 97)
    full = np.array([wire_error_m(w, xi, xi - 50.0)[0] for xi in xs])
    share = np.array([wire_error_m(w, xi, 0.0)[0] for xi in xs]) / full
    big = np.abs(full) > 1e-3
    assert np.all((share[big] > 0) & (share[big] < 1)) and np.all(np.diff(share[big]) > 0)


def test_head_mode_strip_rings_at_its_own_frequency():
    """A strip on a fixed head, kicked once, rings at sqrt(k/m)/(2 pi) with the damping's
    decay; symplectic Euler with 0.25 ms sub-steps has a phase error ~(w h)^2/24 ~ 1e-4."""
    hm = {"mass_kg": 2.0, "stiffness_N_m": 2.0e4, "damping_N_s_m": 4.0}
    port = TruthPort(RecordingPantograph(), ConstantSpeed(0.0, 0.0), {"head_mode": hm},
                     P.static_force)
    H = 1e-3
    z = []
    for n in range(2000):
        port.set_contact_force(P.static_force + (20.0 if n == 0 else 0.0))
        port.do_step(n * H, H)
        z.append(port.head()[0])
    z = np.array(z)
    up = np.flatnonzero((z[:-1] < 0) & (z[1:] >= 0))
    t_up = (up + z[up] / (z[up] - z[up + 1])) * H  # interpolated upward zero crossings
    f = (len(t_up) - 1) / (t_up[-1] - t_up[0])
    zeta = 4.0 / (2 * math.sqrt(2.0e4 * 2.0))
    f_d = math.sqrt(2.0e4 / 2.0) / (2 * math.pi) * math.sqrt(1 - zeta**2)
    assert f == pytest.approx(f_d, rel=2e-3)


def test_frame_effects_need_a_port_with_frame_inputs():
    from catenary_fe.errors import InputError

    class HeadOnly(RecordingPantograph):
        frame_inputs = False

    with pytest.raises(InputError, match="frame_friction: needs a frame-force input"):
        TruthPort(HeadOnly(), ConstantSpeed(0.0, 1.0),
                  {"frame_friction": {"force_N": 1.0, "smoothing_m_s": 0.01}}, 145.0)


# ---------------------------------------------------------------------------- parsing

def test_parse_effect_fills_defaults_and_names_every_problem():
    from catenary_fe.errors import InputError

    name, p = parse_effect("aero_uplift:coefficient_N_s2_m2=0.004")
    assert name == "aero_uplift" and p == {"coefficient_N_s2_m2": 0.004, "linear_N_s_m": 0.02,
                                           "frame_share": 0.4}
    with pytest.raises(InputError) as e:
        parse_effects(["aero_uplif:coefficient_N_s2_m2=1", "head_mode:mass_kg=-1,stifness=3",
                       "time_offset:offset_s=0.01", "time_offset:offset_s=0.02"])
    msgs = e.value.problems
    assert any("did you mean 'aero_uplift'" in m for m in msgs)
    assert any("mass_kg=-1: must be > 0" in m for m in msgs)
    assert any("unknown parameter 'stifness'" in m and "stiffness_N_m" in m for m in msgs)
    assert any("time_offset given twice" in m for m in msgs)


def test_cli_bad_input_one_line_each_exit_2(run_cli, tmp_path):
    code, out, err = run_cli("synth-measurement", "--speeds", "0", "--noise-N", "-1",
                             "--effect", "frame_friction:force_N=x", "--lowpass-hz", "150",
                             "--out", tmp_path / "d")
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 4 and all(ln.startswith("pcsim: error: ") for ln in lines)
    assert "Traceback" not in err and not (tmp_path / "d").exists()


# ---------------------------------------------------------------------------- sensor

def test_sensor_offset_band_noise_stretch_and_origin():
    fs = 1000.0
    t = np.arange(4001) / fs
    x = 20.0 + 80.0 * t
    f_sig = 3.0
    F = 150.0 + 20.0 * np.sin(2 * np.pi * f_sig * t)
    s = SensorModel(sample_rate_hz=200.0, lowpass_hz=20.0, noise_N=2.0, record_m=(100.0, 300.0),
                    time_origin_s=5000.3, offset_s=0.02)
    rec = measure(t, x, F, s, np.random.default_rng(0))
    ts, pos = rec["time_s"], rec["position_m"]
    assert ts[0] == pytest.approx(5000.3 + 0.37 / 200.0)
    assert np.allclose(np.diff(ts), 1 / 200.0, rtol=1e-9)
    assert pos[0] >= 100.0 and pos[-1] <= 300.0 and pos[-1] > 299.0
    assert np.polyfit(ts, pos, 1)[0] == pytest.approx(80.0, rel=1e-9)
    # order-4 Butterworth run forward and back: gain 1/(1 + (f/fc)^8) at f
    gain = 1 / (1 + (f_sig / 20.0) ** 8)
    t_true = (pos - 20.0) / 80.0
    want = 150.0 + gain * 20.0 * np.sin(2 * np.pi * f_sig * (t_true - 0.02))
    assert np.max(np.abs(rec["force_clean_N"] - want)) < 0.05  # linear interpolation, 1 kHz
    noise = rec["contact_force_N"] - rec["force_clean_N"]
    assert np.sqrt(np.mean(noise**2)) == pytest.approx(2.0, rel=1e-9)
    spec = np.abs(np.fft.rfft(noise)) ** 2
    fr = np.fft.rfftfreq(len(noise), 1 / 200.0)
    assert spec[fr > 40].sum() < 0.01 * spec.sum()  # noise within the band


# ---------------------------------------------------------------------------- the folder

def _short(sc, n_spans=5):
    from orchestrator.scenario import apply_overrides

    return apply_overrides(sc, {"catenary.n_spans": n_spans, "catenary.element_length_m": 0.25,
                                "simulation.eval_first_span": 3,
                                "simulation.eval_last_span": n_spans - 1,
                                "simulation.settle_s": 0.2})


@pytest.fixture(scope="module")
def noise_only_folder(tmp_path_factory):
    """One speed, noise only, recorded 100-160 m of a 5-span line (truth mesh 0.125 m)."""
    from orchestrator.cli.app import main

    d = tmp_path_factory.mktemp("synth") / "noise"
    code = main(["synth-measurement", "--set", "catenary.n_spans=5", "--set",
                 "simulation.eval_last_span=4", "--set", "simulation.settle_s=0.2",
                 "--element-length", "0.25", "--speeds", "305", "--noise-N", "2",
                 "--record", "100", "160", "--out", str(d), "--json"])
    assert code == 0
    return d


def test_folder_is_in_the_issue_format(noise_only_folder, paper_scenario):
    from orchestrator.scenario import load_scenario

    d = noise_only_folder
    runs = tomllib.loads((d / "runs.toml").read_text())
    assert runs["scenario"] == "scenario.toml"
    (run,) = runs["run"]
    assert run == {"file": "v305.csv", "speed_kmh": 305.0, "lowpass_hz": 20.0}
    with open(d / run["file"]) as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["time_s", "position_m", "contact_force_N"]
    a = np.array(rows[1:], dtype=float)
    assert np.all(np.isfinite(a)) and np.all(np.diff(a[:, 0]) > 0)
    assert a[0, 0] > 1000.0  # a time origin that is not 0
    assert 100.0 <= a[0, 1] and a[-1, 1] <= 160.0  # the recorded stretch
    v = np.polyfit(a[:, 0], a[:, 1], 1)[0] * 3.6
    assert v == pytest.approx(305.0, rel=0.005)  # rate of the positions matches the speed
    model = load_scenario(d / "scenario.toml")
    want = _short(load_scenario(None))
    assert replace(model, source="") == replace(want, source="")  # the model, not the truth
    truth = json.loads((d / "truth.json").read_text())
    assert truth["truth"]["element_length_m"] == 0.125 and truth["effects"] == {}


def test_noise_only_record_differs_from_the_model_by_the_noise(noise_only_folder):
    """The truth without effects is the model up to the mesh (0.125 m against 0.25 m): the
    record minus the model, in the band, is the 2 N noise within 10 %."""
    from support.cosim import cosim

    from orchestrator.results.stats import lowpass_zero_phase
    from orchestrator.scenario import load_scenario

    sc = load_scenario(noise_only_folder / "scenario.toml")
    _, r = cosim(sc, 305.0)
    Fm = lowpass_zero_phase(r.col("contact_force_N"), 1 / sc.simulation.macro_step_s, 20.0)
    a = np.loadtxt(noise_only_folder / "v305.csv", delimiter=",", skiprows=1)
    res = a[:, 2] - np.interp(a[:, 1], r.col("x_m"), Fm)
    rms = float(np.sqrt(np.mean(res**2)))
    assert rms == pytest.approx(2.0, rel=0.1)
    assert abs(res.mean()) < 0.5


def test_odometry_truth_drifts_the_position_channel_and_its_plain_line_is_the_closed_form():
    """The odometry truth: the recorded position is x + o + s*x + q*(x - x_c)**2 (x_c the
    record's middle), the force untouched; its library equivalent is the drift's
    least-squares line over the record (slope s, intercept o + q*L**2/12), checked here
    against numpy's fit of the recorded drift itself."""
    from orchestrator.workflows.synth.generate import library_equivalent

    t = np.linspace(0.0, 3.0, 30001)
    x = 50.0 + 80.0 * t
    f = 150.0 + 10.0 * np.sin(2 * np.pi * 3.0 * t)
    s, o, q = 0.004, 0.3, 1e-4
    base = SensorModel(sample_rate_hz=200.0, lowpass_hz=0.0, record_m=(100.0, 200.0))
    drift = SensorModel(**{**base.__dict__, "position_scale_error": s, "position_offset_m": o,
                           "position_curvature_per_m": q})
    rng = np.random.default_rng(0)
    r0, r1 = measure(t, x, f, base, rng), measure(t, x, f, drift, rng)
    np.testing.assert_array_equal(r0["contact_force_N"], r1["contact_force_N"])
    xt = r0["position_m"]
    np.testing.assert_allclose(r1["position_m"] - xt, o + s * xt + q * (xt - 150.0) ** 2,
                               atol=1e-12)
    eq = library_equivalent({"odometry": {"scale_error": s, "offset_m": o,
                                          "curvature_per_m": q}}, [250.0], (100.0, 200.0))
    xu = np.linspace(100.0, 200.0, 100001)  # the record's positions, uniform at full speed
    slope, icpt = np.polyfit(xu, o + s * xu + q * (xu - 150.0) ** 2, 1)
    assert eq["odometry"]["scale_error"] == pytest.approx(slope, rel=1e-6)
    assert eq["odometry"]["offset_m"] == pytest.approx(icpt, rel=1e-3)
    assert eq["odometry"]["offset_m"] == pytest.approx(o + q * 100.0 ** 2 / 12)
