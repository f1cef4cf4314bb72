"""Calibration, calibrate side: loading and its errors, alignment with a known
shift, each effect's behaviour at the port, the scenario section and scenario_out, the
statistics-only notes, and the selection loop on a cheap stand-in for the simulator.

The recovery tests on synthetic measurements of the real model are
tests/test_calibration_recovery.py (helper `synth`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pytest

from catenary_fe.errors import InputError
from orchestrator.coupling import Kinematics
from orchestrator.coupling import effects as fx
from orchestrator.scenario import apply_overrides, load_scenario, scenario_table
from orchestrator.workflows.calibration.diagnosis import lag_s, periodic_amplitude
from orchestrator.workflows.calibration.fit import calibrate_series
from orchestrator.workflows.calibration.measured import MeasuredRun, load_measured
from orchestrator.workflows.calibration.residual import align, errors
from orchestrator.workflows.calibration.simulate import SimRecord

# ---------------------------------------------------------------------------- helpers

def write_folder(folder: Path, runs: dict[str, tuple], extra_toml: str = "",
                 lowpass_hz: float = 20.0) -> Path:
    """runs: file -> (speed_kmh, t, x, F) or (speed_kmh, csv text)."""
    folder.mkdir(parents=True, exist_ok=True)
    toml = [extra_toml]
    for name, spec in runs.items():
        v = spec[0]
        if len(spec) == 2:
            (folder / name).write_text(spec[1])
        else:
            t, x, F = spec[1:]
            rows = ["time_s,position_m,contact_force_N,extra"] + [
                f"{a:.5f},{b:.5f},{c:.4f},zz" for a, b, c in zip(t, x, F)]
            (folder / name).write_text("\n".join(rows) + "\n")
        toml.append(f'[[run]]\nfile = "{name}"\nspeed_kmh = {v}\nlowpass_hz = {lowpass_hz}\n')
    (folder / "runs.toml").write_text("\n".join(toml))
    return folder


def series(v_kmh=305.0, x0=100.0, x1=200.0, fs=500.0, t0=3.0):
    v = v_kmh / 3.6
    t = t0 + np.arange(0, (x1 - x0) / v, 1 / fs)
    x = x0 + v * (t - t0)
    F = 145 + 30 * np.sin(2 * np.pi * x / 50)
    return t, x, F


# ---------------------------------------------------------------------------- loading

def test_load_good_folder_ignores_extra_columns(tmp_path):
    t, x, F = series()
    d = write_folder(tmp_path / "m", {"a.csv": (305.0, t, x, F)},
                     extra_toml='scenario = "s.toml"\n')
    data = load_measured(d, 500.0)
    (r,) = data.runs
    assert r.is_series and r.speed_kmh == 305.0 and r.lowpass_hz == 20.0
    np.testing.assert_allclose(r.x_m, x, atol=1e-5)
    assert data.scenario == d / "s.toml"


def test_load_reports_every_problem_with_file_row_column(tmp_path):
    good = "time_s,position_m,contact_force_N\n" + "".join(
        f"{i * 0.01:.2f},{100 + i * 0.8472:.4f},145\n" for i in range(20))
    lines = good.splitlines()
    lines[3] = "0.02,101.7,abc"  # line 4: non-numeric force; time repeats 0.02
    lines[6] = "0.05,nan,140"  # line 7: NaN position
    bad = "\n".join(lines) + "\n"
    d = write_folder(tmp_path / "m", {
        "bad.csv": (305.0, bad),
        "nocol.csv": (305.0, "time_s,position_m\n0,1\n0.1,2\n0.2,3\n0.3,4\n"),
        "outside.csv": (305.0, good.replace("100", "900", 1)),
        "slow.csv": (250.0, good),
    })
    with pytest.raises(InputError) as e:
        load_measured(d, 500.0)
    probs = e.value.problems
    text = "\n".join(probs)
    assert any("bad.csv: row 4, column contact_force_N: not a finite number: 'abc'" in p
               for p in probs), text
    assert any("bad.csv: row 7, column position_m" in p for p in probs), text
    assert any("nocol.csv: row 1: column contact_force_N is missing" in p for p in probs), text
    assert any("outside.csv: row 2, column position_m: 900" in p and "outside" in p
               for p in probs), text
    assert any("slow.csv: column position_m: positions advance at 305" in p and
               "speed_kmh = 250" in p for p in probs), text
    d2 = write_folder(tmp_path / "m2", {"t.csv": (305.0, good.replace("0.05,", "0.01,", 1))})
    with pytest.raises(InputError) as e:
        load_measured(d2, 500.0)
    assert any("row 7, column time_s: time 0.01 s does not increase" in p
               for p in e.value.problems), e.value.problems


def test_load_index_problems_and_statistics_run(tmp_path):
    d = tmp_path / "m"
    d.mkdir()
    (d / "runs.toml").write_text(
        'bogus = 1\n[[run]]\nspeed_kmh = 305.0\nstatistics = {mean_N = 145.8, std_N = 39.5, '
        'max_N = 262.3, min_N = 31.5}\n[[run]]\nspeed_kmh = -3\nfile = "x.csv"\n'
        '[[run]]\nspeed_kmh = 305\nstatistics = {mean_N = 1, spread_N = 2}\n')
    with pytest.raises(InputError) as e:
        load_measured(d)
    text = "\n".join(e.value.problems)
    assert "bogus: unknown key" in text
    assert "run 2: speed_kmh: expected a speed > 0 km/h, got -3" in text
    assert "run 3: statistics.spread_N: unknown key" in text
    assert "run 3: statistics.std_N: required key is missing" in text
    (d / "runs.toml").write_text('[[run]]\nspeed_kmh = 305.0\nstatistics = {mean_N = 145.8, '
                                 'std_N = 39.5}\n')
    (r,) = load_measured(d).runs
    assert not r.is_series and r.statistics == {"mean_N": 145.8, "std_N": 39.5}


def test_cli_bad_folder_exits_2_without_traceback(tmp_path, capsys):
    from orchestrator.cli.app import main

    t, x, F = series()
    F = F.copy()
    F[5] = np.nan
    d = write_folder(tmp_path / "m", {"a.csv": (305.0, t, x, F)})
    assert main(["calibrate", str(d), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "a.csv: row 7, column contact_force_N" in err and "Traceback" not in err


def test_forces_in_kilonewtons_are_refused_with_the_mean_that_gave_it_away(tmp_path):
    t, x, F = series()  # mean 145 N: a pantograph's contact force
    d = write_folder(tmp_path / "m", {"a.csv": (305.0, t, x, F / 1000.0)})
    with pytest.raises(InputError) as e:
        load_measured(d, 500.0, 120.0)
    text = "\n".join(e.value.problems)
    mean_kn = float(np.mean(F / 1000.0))
    assert f"mean contact force {mean_kn:.4g} N" in text and "kN" in text, text
    assert "a.csv: column contact_force_N" in text
    # statistics given in kN too
    (d / "runs.toml").write_text('[[run]]\nspeed_kmh = 305.0\nstatistics = {mean_N = 0.1458, '
                                 'std_N = 0.0395}\n')
    with pytest.raises(InputError, match="statistics.mean_N: mean contact force 0.1458 N"):
        load_measured(d, 500.0, 120.0)
    # in newtons both load; without the static force nothing is checked
    write_folder(tmp_path / "m", {"a.csv": (305.0, t, x, F)})
    assert load_measured(d, 500.0, 120.0).runs[0].is_series
    write_folder(tmp_path / "m", {"a.csv": (305.0, t, x, F / 1000.0)})
    assert load_measured(d, 500.0).runs[0].is_series


def test_files_outside_the_data_folder_are_refused_without_being_read(tmp_path, monkeypatch):
    secret = tmp_path / "secret.csv"
    secret.write_text("SECRET-FIRST-LINE\n")
    d = tmp_path / "a" / "b" / "m"
    t, x, F = series()
    write_folder(d, {"ok.csv": (305.0, t, x, F)})
    (d / "link.csv").symlink_to(secret)  # a link inside the folder that leads out of it
    names = ["/etc/passwd", "../../../../etc/passwd", "../../../secret.csv", "link.csv"]
    (d / "runs.toml").write_text('scenario = "../../../secret.csv"\n' + "".join(
        f'[[run]]\nfile = "{n}"\nspeed_kmh = 305.0\n' for n in names))
    opened = []
    real_open = Path.open

    def spy(self, *a, **k):
        opened.append(self.resolve())
        return real_open(self, *a, **k)

    monkeypatch.setattr(Path, "open", spy)
    with pytest.raises(InputError) as e:
        load_measured(d, 500.0, 145.0)
    text = "\n".join(e.value.problems)
    for i, n in enumerate(names, 1):
        assert f"run {i}: file: {n!r} lies outside the data folder" in text, text
    assert "scenario: '../../../secret.csv' lies outside the data folder" in text
    assert "SECRET" not in text and "root:" not in text
    assert secret.resolve() not in opened and Path("/etc/passwd") not in opened, opened


def test_cli_refuses_a_scenario_outside_the_folder_and_a_binary_runs_toml(tmp_path, capsys):
    from orchestrator.cli.app import main

    d = tmp_path / "m"
    d.mkdir()
    (d / "runs.toml").write_text('scenario = "/etc/passwd"\n[[run]]\nfile = "a.csv"\n'
                                 'speed_kmh = 305.0\n')
    assert main(["calibrate", str(d), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "scenario: '/etc/passwd' lies outside the data folder" in err
    assert "Traceback" not in err and "root:" not in err
    (d / "runs.toml").write_bytes(bytes(range(256)) * 4)
    assert main(["calibrate", str(d), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "runs.toml: not a text (TOML) file" in err and "Traceback" not in err
    (d / "runs.toml").write_bytes(b"[[run]]\x00\x00\x00")
    with pytest.raises(InputError, match="runs.toml: not a text \\(TOML\\) file"):
        load_measured(d)


def test_a_csv_with_a_byte_order_mark_is_read(tmp_path):
    t, x, F = series()
    text = "time_s,position_m,contact_force_N\n" + "".join(
        f"{a:.5f},{b:.5f},{c:.4f}\n" for a, b, c in zip(t, x, F))
    d = write_folder(tmp_path / "m", {"a.csv": (305.0, "\ufeff" + text)})  # as Excel saves
    assert (d / "a.csv").read_bytes()[:3] == b"\xef\xbb\xbf"
    (r,) = load_measured(d, 500.0, 145.0).runs
    assert r.t_s[0] == pytest.approx(t[0], abs=1e-5) and len(r.t_s) == len(t)
    # and a BOM on runs.toml too
    (d / "runs.toml").write_bytes(b"\xef\xbb\xbf" + (d / "runs.toml").read_bytes())
    assert load_measured(d, 500.0, 145.0).runs[0].is_series


def test_cross_correlation_by_fft_equals_one_dot_product_per_lag():
    from orchestrator.workflows.calibration.diagnosis import cross_correlation

    rng = np.random.default_rng(4)
    n, L = 3001, 60
    m = rng.standard_normal(n)
    s = np.roll(m, -13) + 0.3 * rng.standard_normal(n)  # s[i] = m[i + 13]: c peaks at k = 13
    lags, c = cross_correlation(m, s, L)
    ref = [sum(m[i + k] * s[i] for i in range(max(0, -k), min(n, n - k))) / (n - abs(k))
           for k in lags]
    assert np.allclose(c, ref, rtol=0, atol=1e-12)
    assert lags[np.argmax(c)] == 13


# ---------------------------------------------------------------------------- residual

def _record(v_kmh=305.0, H=1e-3, x_end=260.0, settle=0.5, ramp=0.5, lag=0.0):
    kin = Kinematics(0.0, v_kmh / 3.6, settle, ramp)
    t = np.arange(0, kin.time_at(x_end) + 0.01, H)
    x = np.array([kin.position(s) for s in t])
    F = 145 + 30 * np.sin(2 * np.pi * x / 50) + 10 * np.sin(2 * np.pi * 7.3 * t)
    return SimRecord(t_s=t, x_m=x, force_N=F, head_v_m_s=np.cos(t), completed=True), kin


def test_alignment_by_position_recovers_a_known_channel_lag():
    rec, kin = _record()
    lag = 0.012  # s: the force channel lags
    fs = 500.0
    t = np.arange(kin.time_at(100.0), kin.time_at(230.0), 1 / fs)
    x = np.array([kin.position(s) for s in t])
    F_true = np.interp(t - lag, rec.t_s, rec.force_N)
    run = MeasuredRun(label="m.csv", speed_kmh=305.0, lowpass_hz=0.0, t_s=t + 100.0, x_m=x,
                      force_N=F_true)  # any time origin: alignment is by position
    a0 = align(rec, run)
    # correlation peak refined by least squares: within a tenth of a sample (noise-free)
    assert lag_s(a0) == pytest.approx(lag, abs=0.1 / fs)
    assert errors(a0)["rms_N"] > 3.0
    a1 = align(rec, run, offset_s=lag)
    # left: linear interpolation of a 1 kHz record (error ~ (h w)^2/8 of the 7.3 Hz term)
    assert errors(a1)["rms_N"] < 0.05


def test_alignment_applies_the_measurements_lowpass_to_the_model():
    rec, kin = _record()
    t = np.arange(kin.time_at(100.0), kin.time_at(230.0), 2e-3)
    x = np.array([kin.position(s) for s in t])
    smooth = 145 + 30 * np.sin(2 * np.pi * x / 50)  # what a 2 Hz low-pass leaves
    run = MeasuredRun("m.csv", 305.0, 2.0, t, x, smooth)
    # the 7.3 Hz term is removed from the model (2nd-order-per-pass zero-phase filter:
    # |H| = 1/(1+(7.3/2)^8) ~ 3e-5), the 1.7 Hz span term passes with gain ~0.6-1
    a = align(rec, run)
    assert np.std(a.model_N - smooth) < 0.25 * 30
    assert np.max(np.abs(np.diff(a.model_N))) < np.max(np.abs(np.diff(rec.force_N)))


def test_periodic_amplitude_finds_the_span_component():
    rec, kin = _record()
    run = MeasuredRun("m.csv", 305.0, 0.0, rec.t_s[800:], rec.x_m[800:],
                      rec.force_N[800:] + 4.0 * np.cos(2 * np.pi * rec.x_m[800:] / 50 + 0.3))
    a = align(rec, run)
    amp, pct = periodic_amplitude(a, 50.0)
    assert amp == pytest.approx(4.0, rel=0.02) and pct > 95


# ---------------------------------------------------------------------------- effects

class FakePort:
    """Records what the master's side hands to the FMU; the head moves as told."""

    def __init__(self, z=0.0, v=0.0):
        self.z, self.v, self.F = z, v, []
        self.closed = False
        self.states = []

    def set_contact_force(self, F):
        self.F.append(F)

    def do_step(self, t, h):
        pass

    def head(self):
        return self.z, self.v

    def get_state(self):
        return ("inner", self.z, self.v)

    def set_state(self, s):
        _, self.z, self.v = s

    def free_state(self, s):
        pass

    def close(self):
        self.closed = True


def ctx(v_kmh=300.0):
    return fx.PortContext(kin=Kinematics(0.0, v_kmh / 3.6, 0.0, 0.0), static_force_N=145.0,
                          span_m=50.0, x0_m=0.0)


def test_aero_uplift_lowers_the_force_handed_to_the_head():
    inner = FakePort()
    port = fx.wrap(inner, {"aero_uplift": {"coefficient_N_s2_m2": 0.002}}, ctx(300.0), None)
    port.set_contact_force(150.0)
    port.do_step(1.0, 1e-3)
    # upward c v^2 on the head = less compressive force: 150 - 0.002 * (300/3.6)^2
    assert inner.F[-1] == pytest.approx(150.0 - 0.002 * (300 / 3.6) ** 2)
    port.close()
    assert inner.closed  # what the wrapper lacks goes to the FMU


def test_head_stiffness_nonlinear_acts_on_the_stroke_only():
    inner = FakePort(z=0.1)
    port = fx.wrap(inner, {"head_stiffness_nonlinear": {"coefficient_N_m2": 1e5}}, ctx(), None)
    port.set_contact_force(145.0)
    port.do_step(0.0, 1e-3)
    assert inner.F[-1] == pytest.approx(145.0)  # at its working height: no stroke
    inner.z = 0.12  # a fast 2 cm stroke: the slow average has not followed yet
    port.set_contact_force(145.0)
    port.do_step(1e-3, 1e-3)
    s = 0.02
    assert inner.F[-1] == pytest.approx(145.0 + 1e5 * s * abs(s), rel=1e-9)


def test_frame_friction_opposes_the_head_velocity_through_the_frame_input():
    got = []
    inner = FakePort(v=0.01)
    port = fx.FrameForcePort(inner, ctx(), got.append, lambda v: -20.0 * math.tanh(v / 0.005))
    port.set_contact_force(145.0)
    port.do_step(0.0, 1e-3)
    assert got[-1] == pytest.approx(-20.0 * math.tanh(2.0)) and inner.F[-1] == 145.0


def test_frame_friction_on_an_fmu_without_frame_input_says_so():
    from orchestrator.scenario import FmuMapping

    with pytest.raises(InputError, match="frame_friction: cannot act on this FMU: "
                       "pantograph.mapping.frame_force is empty"):
        fx.wrap(FakePort(), {"frame_friction": {"force_N": 5.0, "smoothing_velocity_m_s":
                                                0.005}}, ctx(), FmuMapping(frame_force=""))


def test_wire_irregularity_shifts_the_gap_the_contact_sees():
    inner = FakePort(z=0.05)
    d = {"amplitude_m": 0.004, "wavelength_m": 50.0, "phase_rad": 0.0}
    c = ctx(180.0)  # 50 m/s
    port = fx.wrap(inner, {"wire_irregularity": d}, c, None)
    assert port.head()[0] == pytest.approx(0.05)  # relative to the start position
    port.set_contact_force(145.0)
    port.do_step(0.0, 0.25)  # x = 12.5 m: a quarter wavelength
    z, v = port.head()
    assert z == pytest.approx(0.05 - (0.004 * math.cos(math.pi / 2) - 0.004))
    assert v == pytest.approx(0.004 * 2 * math.pi / 50 * 50.0)  # -e'(x) * dx/dt


def test_head_mode_oscillates_at_its_frequency_and_rolls_back():
    inner = FakePort()
    m, k = 1.0, (2 * math.pi * 15.0) ** 2
    port = fx.wrap(inner, {"head_mode": {"mass_kg": m, "stiffness_N_m": k,
                                         "damping_ratio": 0.0}}, ctx(), None)
    H = 1e-3
    port.set_contact_force(145.0)
    port.do_step(0.0, H)
    assert inner.F[-1] == pytest.approx(145.0)  # at rest on a still head: nothing added
    port.y = 1e-3  # displace the mass; the head is held still by the fake
    spring = []
    for k_step in range(1, 400):
        port.set_contact_force(145.0)
        port.do_step(k_step * H, H)
        spring.append(inner.F[-1] - 145.0)
    s = np.array(spring)
    crossings = np.flatnonzero(np.diff(np.sign(s)) > 0)
    period = np.mean(np.diff(crossings)) * H
    assert 1 / period == pytest.approx(15.0, rel=0.02)  # exact stepping: the sampling limits
    snap = port.get_state()
    y = port.y
    port.do_step(1.0, H)
    port.set_state(snap)
    assert port.y == y


def test_time_offset_shifts_the_channel():
    t = np.arange(0, 1, 1e-3)
    F = np.sin(2 * np.pi * 3 * t)
    G = fx.apply_time_offset(t, F, 0.01)
    np.testing.assert_allclose(G[20:], np.sin(2 * np.pi * 3 * (t[20:] - 0.01)), atol=1e-4)


# ---------------------------------------------------------------------------- scenario

def test_effects_section_parses_checks_and_round_trips_through_scenario_out(tmp_path):
    from orchestrator.workflows.calibration.report import write_scenario_out

    sc = apply_overrides(load_scenario(None), {
        "effects.aero_uplift.coefficient_N_s2_m2": 0.0021,
        "effects.wire_irregularity.amplitude_m": 0.003})
    assert set(fx.active_effects(sc.effects)) == {"aero_uplift", "wire_irregularity"}
    with pytest.raises(InputError, match="effects.head_mode.mass=1.0: unknown key; did you "
                       "mean 'mass_kg'"):
        apply_overrides(sc, {"effects.head_mode.mass": 1.0})
    p = write_scenario_out(tmp_path / "out.toml", sc, sc.effects)
    text = p.read_text()
    assert 'extends = "paper"' in text and "[catenary]" not in text  # only what changed
    back = load_scenario(p)
    assert scenario_table(back) == scenario_table(sc)


def test_run_attaches_the_scenarios_effects_and_refuses_them_on_the_reference():
    from orchestrator.run import execute_run

    sc = load_scenario(None)
    port = FakePort()
    assert fx.attach_effects(sc, port, _setup_stub(sc)) is port  # nothing on: the FMU itself
    sc2 = apply_overrides(sc, {"effects.aero_uplift.coefficient_N_s2_m2": 0.002})
    assert isinstance(fx.attach_effects(sc2, port, _setup_stub(sc2)), fx.HeadForcePort)
    with pytest.raises(InputError, match="--reference: the monolithic reference has no "
                       "pantograph ports"):
        execute_run(sc2, reference=True, show_progress=False)  # refused before any work


def _setup_stub(sc):
    @dataclass
    class S:
        scenario: object
        kin: Kinematics

    return S(sc, Kinematics(0.0, 305 / 3.6, 0.5, 0.5))


# ---------------------------------------------------------------------------- the loop

class StandIn:
    """The simulator's interface on an analytic response (no FE): the contact force of a
    'catenary' whose effects act as in a linear model (aero adds c v^2, a wire height error
    e(x) adds k_c e(x)). Tests the selection logic only; the real model's recovery is
    synth's."""

    def __init__(self):
        self.sc = load_scenario(None)
        # the run setup the loop reads: the window and the start position (kin.x0_m), as
        # _record starts every run
        self.setup = type("S", (), {"window_m": (100.0, 400.0),
                                    "kin": Kinematics(0.0, 305 / 3.6, 0.5, 0.5)})()
        self.frame_force_problem = "stand-in has no frame input"
        self.n_runs = 0
        self.wall_s = 0.0

    def run(self, speed_kmh, x_end_m, active):
        self.n_runs += 1
        rec, kin = _record(speed_kmh, H=2e-3, x_end=x_end_m)
        F = rec.force_N.copy()
        v = kin.speed_m_s
        if "aero_uplift" in active:
            F += active["aero_uplift"]["coefficient_N_s2_m2"] * v ** 2
        if "wire_irregularity" in active:
            d = active["wire_irregularity"]
            F += 2e4 * d["amplitude_m"] * np.cos(2 * np.pi * rec.x_m / d["wavelength_m"]
                                                 + d["phase_rad"])
        return replace(rec, force_N=F)


def _measured_from(sim, speeds, truth, noise_N, seed=3):
    rng = np.random.default_rng(seed)
    runs = []
    for v in speeds:
        rec = sim.run(v, 300.0, truth)
        sel = (rec.x_m >= 100) & (rec.x_m <= 250)
        F = rec.force_N[sel] + noise_N * rng.standard_normal(sel.sum())
        runs.append(MeasuredRun(f"v{v:g}.csv", v, 0.0, rec.t_s[sel], rec.x_m[sel], F))
    return runs


def test_selection_loop_finds_the_effect_and_adds_nothing_to_noise():
    sim = StandIn()
    runs = _measured_from(sim, [250.0, 300.0, 350.0],
                          {"aero_uplift": {"coefficient_N_s2_m2": 0.0025}}, 2.0)
    out = calibrate_series(sim, runs)
    names = [k.spec.name for k in out["kept"]]
    assert names == ["aero_uplift"], out["tried"]
    c = out["kept"][0].spec.params(out["kept"][0].theta)["coefficient_N_s2_m2"]
    assert c == pytest.approx(0.0025, rel=0.02)
    assert out["held_out_after_N"] < 0.5 * out["held_out_before_N"]
    assert out["untried"] == [{"name": "frame_friction", "reason":
                               "stand-in has no frame input"}]
    noise = calibrate_series(sim, _measured_from(sim, [250.0, 300.0, 350.0], {}, 2.0))
    assert noise["kept"] == []


@pytest.mark.slow  # one real run over 8 spans: ~5 s alone, 20 s on a loaded machine
def test_calibrate_statistics_only_reports_what_cannot_be_separated(tmp_path, capsys):
    """Table 8's test column, one speed: no fit, the notes say why (one real simulation)."""
    import json

    from orchestrator.cli.app import main

    d = tmp_path / "t8"
    d.mkdir()
    (d / "runs.toml").write_text(  # docs/references/paper.md, Table 8, test column
        '[[run]]\nspeed_kmh = 305.0\nlowpass_hz = 20.0\n'
        'statistics = {mean_N = 145.8, std_N = 39.5, max_N = 262.3, min_N = 31.5}\n')
    out = tmp_path / "o"
    assert main(["calibrate", str(d), "--element-length", "0.25", "--out", str(out),
                 "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r == json.loads((out / "calibration.json").read_text())
    assert r["effects"] == [] and r["error_before"] == {"rms_N": None}
    (s,) = r["statistics_runs"]
    notes = {n["quantity"]: n for n in s["separability"]}
    assert not notes["mean force"]["separable"] and "static force" in \
        notes["mean force"]["statement"] and "aerodynamic" in notes["mean force"]["statement"]
    assert not notes["time offset"]["separable"]
    # the model's mean is the static force within the dynamic mean shift of a few N
    assert abs(s["model"]["mean_N"] - 145.0) < 5.0
    assert s["errors"]["mean_error_N"] == pytest.approx(s["model"]["mean_N"] - 145.8)
    assert (out / "report.md").read_text().count("cannot") >= 2
    sc = load_scenario(r["scenario_out"])
    assert fx.active_effects(sc.effects) == {}


class FakeFmu(FakePort):
    """A port that also describes its variables and sets and reads them by value reference,
    as CoSimFMU does."""

    def __init__(self, **kw):
        super().__init__(**kw)
        self.values = {1: 0.0, 2: 0.02, 3: 0.0}  # frame_force, lower frame v, frame z

    def set_real(self, refs, values):
        self.values.update(zip(refs, values))

    def get_real(self, refs):
        return [self.values[r] for r in refs]

    def describe_variables(self):
        return [{"name": "frame_force", "value_reference": 1, "causality": "input",
                 "type": "Real"},
                {"name": "lower_frame_velocity", "value_reference": 2, "causality": "output",
                 "type": "Real"},
                {"name": "frame_displacement", "value_reference": 3, "causality": "output",
                 "type": "Real"}]


def test_frame_friction_and_stroke_use_the_fmus_frame_outputs_when_mapped():
    from orchestrator.scenario import FmuMapping

    fmu = FakeFmu(v=-0.3)  # the head falls, the frame rises: friction follows the frame
    port = fx.wrap(fmu, {"frame_friction": {"force_N": 8.0, "smoothing_velocity_m_s": 0.005},
                         "head_stiffness_nonlinear": {"coefficient_N_m2": 1e5}},
                   ctx(), FmuMapping(frame_force_scale=1000.0))  # an FMU taking kN
    port.set_contact_force(145.0)
    port.do_step(0.0, 1e-3)
    assert fmu.values[1] == pytest.approx(-8.0 * math.tanh(0.02 / 0.005) / 1000.0)
    fmu.values[3] = -0.01  # the frame drops 1 cm under a still head: 1 cm stroke
    port.do_step(1e-3, 1e-3)
    assert fmu.F[-1] == pytest.approx(145.0 + 1e5 * 0.01 * 0.01)


class FakeFmuUpper(FakeFmu):
    """The FakeFmu with an input for a force on the upper frame, as our FMU has."""

    def __init__(self, **kw):
        super().__init__(**kw)
        self.values[4] = 0.0

    def describe_variables(self):
        return super().describe_variables() + [
            {"name": "upper_frame_force", "value_reference": 4, "causality": "input",
             "type": "Real"}]


def test_nonlinear_head_spring_puts_its_reaction_on_the_upper_frame():
    """A spring between head and frame: the head gets +f, the upper frame -f (no net force
    on the pantograph); without the input the head alone gets it."""
    from orchestrator.scenario import FmuMapping

    for fmu, reaction in ((FakeFmuUpper(v=0.0), True), (FakeFmu(v=0.0), False)):
        port = fx.wrap(fmu, {"head_stiffness_nonlinear": {"coefficient_N_m2": 1e5}}, ctx(),
                       FmuMapping(upper_frame_force_scale=1000.0))
        port.set_contact_force(145.0)
        fmu.values[3] = -0.01  # the frame drops 1 cm under a still head
        port.do_step(0.0, 1e-3)
        f = 1e5 * 0.01 * 0.01  # 1 cm of extension: the spring pulls the head down
        assert fmu.F[-1] == pytest.approx(145.0 + f)
        if reaction:
            assert fmu.values[4] == pytest.approx(f / 1000.0)  # and the frame up (kN)


def test_frame_effects_act_alike_on_an_fmu_in_this_process_and_in_a_child(paper_scenario):
    """The frame effects set the FMU's frame-force inputs and read its frame outputs through
    the port's public set_real/get_real: with the FMU in a child process they change the run
    exactly as in this process (the same bits), and a run without them differs."""
    from orchestrator.fmi.builtin import resolve_fmu
    from orchestrator.fmi.child import open_fmu

    pan = paper_scenario.pantograph
    path, mapping = resolve_fmu(paper_scenario), pan.mapping
    effects = {"frame_friction": {"force_N": 20.0, "smoothing_velocity_m_s": 0.005},
               "head_stiffness_nonlinear": {"coefficient_N_m2": 1e6}}

    def drive(process: str, active: dict) -> list[tuple]:
        fmu = open_fmu(path, mapping, pan.parameters, process=process)
        try:
            fmu.setup(0.0, pan.static_force_N, 0.0)
            frame_inputs = [v["value_reference"] for v in fmu.describe_variables()
                            if v["name"] in (mapping.frame_force, mapping.upper_frame_force)]
            port = fx.wrap(fmu, active, ctx(), mapping)
            out = []
            for k in range(40):
                port.set_contact_force(pan.static_force_N + 40.0 * math.sin(0.3 * k))
                port.do_step(k * 1e-3, 1e-3)
                out.append((*port.head(), *fmu.get_real(frame_inputs)))
            return out
        finally:
            fmu.close()

    here = drive("in", effects)
    assert drive("child", effects) == here
    plain = drive("in", {})
    assert all(row[2:] == (0.0, 0.0) for row in plain)
    assert here[-1][2] != 0.0 and here[-1][3] != 0.0  # both frame inputs set
    assert [row[:2] for row in here] != [row[:2] for row in plain]


# ---------------------------------------------------------------------------- decisions

def test_an_effect_that_helps_the_pooled_sum_but_not_most_folds_is_not_kept():
    from orchestrator.workflows.calibration.fit import decide

    ok = {"effects": {"e": {"reasons": []}}}
    # the fastest run's fold falls a lot, the two others rise: the pooled gain is large
    why = decide(0.3, 0.05, [48.0, 20.0, 20.0], [10.0, 21.0, 22.0], False, ok)
    assert why == ["lower in 1 of 3 folds, most needed"]
    assert decide(0.3, 0.05, [48.0, 20.0, 20.0], [10.0, 19.0, 22.0], False, ok) == []
    assert decide(0.3, 0.05, [48.0, 20.0], [10.0, 21.0], False, ok)  # 1 of 2 is not most
    why = decide(0.3, 0.05, [48.0, 20.0], [10.0, 19.0], True,
                  {"effects": {"head_mode": {"reasons": ["at its bound (mass_kg = 0.05)"]}}})
    assert why[0].startswith("diverged") and why[1] == "head_mode: at its bound (mass_kg = 0.05)"


def test_kept_parameter_has_the_least_squares_interval_of_its_closed_form():
    """The stand-in's aero uplift adds c v^2: the residual's derivative in c is -v^2, so
    least squares gives std(c) = sigma / sqrt(sum v^4) (white noise: every row independent).
    The calibration's Jacobian interval must be that, and the bootstrap must agree."""
    sim = StandIn()
    runs = _measured_from(sim, [250.0, 300.0, 350.0],
                          {"aero_uplift": {"coefficient_N_s2_m2": 0.0025}}, 2.0)
    out = calibrate_series(sim, runs)
    (k,) = out["kept"]
    u = k.uncertainty
    v = np.concatenate([np.full(len(r.t_s), r.speed_m_s) for r in runs])
    assert u["std"]["coefficient_N_s2_m2"] == pytest.approx(2.0 / np.sqrt(np.sum(v ** 4)),
                                                           rel=0.1)
    lo, hi = u["interval"]["coefficient_N_s2_m2"]
    assert lo < 0.0025 < hi and not u["at_bound"] and not u["covers_no_effect"]
    bj, bb = u["interval_jacobian"]["coefficient_N_s2_m2"], \
        u["interval_bootstrap"]["coefficient_N_s2_m2"]
    assert 0.5 < (bb[1] - bb[0]) / (bj[1] - bj[0]) < 2.0
    (rec,) = [t for t in out["tried"] if t["kept"]]
    # what is reported and written to scenario_out is what the held-out check ran at
    assert rec["parameters"] == k.spec.params(k.theta, k.base) == out["active"]["aero_uplift"]
    assert rec["folds_lower"] == "3 of 3" and len(rec["folds"]) == 3
    assert all(f["rms_after_N"] < f["rms_before_N"] for f in rec["folds"])


def test_a_negative_uplift_and_an_effect_at_its_bound_are_not_kept():
    sim = StandIn()
    down = calibrate_series(sim, _measured_from(
        sim, [250.0, 300.0, 350.0], {"aero_uplift": {"coefficient_N_s2_m2": -0.0025}}, 2.0))
    # a force falling with v^2 is not aerodynamic uplift (a sensor's force gain may explain
    # it, and the library holds one, so that may be kept instead)
    assert "aero_uplift" not in [k.spec.name for k in down["kept"]]
    (rec,) = [t for t in down["tried"] if t["name"] == "aero_uplift"]
    assert rec["gain_pct"] > 50  # it would fit well, but it is not aerodynamic uplift
    assert any("negative uplift coefficient" in w for w in rec["not_kept_because"]), rec
    # the truth is beyond the library's bound (0.05): the fit stops at it
    big = calibrate_series(sim, _measured_from(
        sim, [250.0, 300.0, 350.0], {"aero_uplift": {"coefficient_N_s2_m2": 0.08}}, 2.0))
    assert "aero_uplift" not in [k.spec.name for k in big["kept"]]
    (rec,) = [t for t in big["tried"] if t["name"] == "aero_uplift"]
    assert rec["at_bound"] and any("at its bound" in w for w in rec["not_kept_because"])


def _stack_of(*names):
    """What assess reads of the fit's parameter stack: the items (spec, theta, fixed
    parameters), and u's origin, step and bounds (theta = start + u * step)."""
    from types import SimpleNamespace

    specs = {s.name: s for s in fx.library(50.0, 9)}
    items = [(specs[n], np.asarray(specs[n].start, float), {}) for n in names]
    cat = lambda k: np.concatenate([np.asarray(getattr(s, k), float)  # noqa: E731
                                    for s, _, _ in items])
    start, step = cat("start"), cat("step")
    return SimpleNamespace(items=items, start=start, step=step,
                           lo=(cat("lower") - start) / step, hi=(cat("upper") - start) / step)


def test_assess_flags_an_interval_over_zero_and_inseparable_pairs():
    from orchestrator.workflows.calibration.uncertainty import assess

    rng = np.random.default_rng(0)
    n = 800
    stack = _stack_of("aero_uplift", "time_offset")
    a = rng.standard_normal(n)
    J = np.column_stack([a, a + 0.05 * rng.standard_normal(n)])  # nearly the same column
    r = 2.0 * rng.standard_normal(n)
    u = np.array([0.01, 0.01])  # tiny against its std: 0 is inside the interval
    out = assess(stack, u, J, r, n_eff=n, run_rows=[n // 2, n // 2])
    assert out["effects"]["aero_uplift"]["covers_no_effect"]
    assert any("covers the no-effect value" in w
               for w in out["effects"]["aero_uplift"]["reasons"])
    (c,) = out["correlations"]
    assert {c["a"], c["b"]} == {"aero_uplift.coefficient_N_s2_m2", "time_offset.offset_s"}
    assert abs(c["corr"]) > 0.9
    # the rows' correlation widens the interval: N_eff = N/5 gives sqrt(5) times the std
    s1 = assess(stack, u, J, r, n, [n])["effects"]["aero_uplift"]["std"]
    s5 = assess(stack, u, J, r, n / 5, [n])["effects"]["aero_uplift"]["std"]
    key = "coefficient_N_s2_m2"
    assert s5[key] == pytest.approx(math.sqrt(5) * s1[key], rel=1e-9)


def test_a_peak_that_is_one_wavelength_at_every_speed_is_not_read_as_a_frequency():
    from orchestrator.workflows.calibration.diagnosis import spatial_peaks

    # 25 m (half the 50 m span) at 300 and 250 km/h, plus a 16 Hz mode at both speeds
    per_run = [{"speed_kmh": 300.0, "spectral_peaks": [
                   {"frequency_hz": 300 / 3.6 / 25, "ratio": 9.0},
                   {"frequency_hz": 16.0, "ratio": 4.0}]},
               {"speed_kmh": 250.0, "spectral_peaks": [
                   {"frequency_hz": 16.1, "ratio": 3.0},
                   {"frequency_hz": 250 / 3.6 / 25.3, "ratio": 6.0}]}]
    groups, used = spatial_peaks(per_run, 50.0, 9)
    (g,) = groups
    assert g["wavelength_m"] == pytest.approx(25.15, abs=0.2)
    assert g["of_span"] == pytest.approx(2.0, rel=0.02)
    assert used == {(0, 0), (1, 1)}  # the 16 Hz peaks stay frequencies


def test_diagnose_reports_the_wavelength_and_keeps_it_from_the_head_mode():
    from orchestrator.workflows.calibration.diagnosis import diagnose

    pairs = []
    for v_kmh in (250.0, 300.0):
        rec, kin = _record(v_kmh, H=2e-3, x_end=300.0)
        sel = (rec.x_m >= 100) & (rec.x_m <= 250)
        meas = rec.force_N[sel] + 25.0 * np.cos(2 * np.pi * rec.x_m[sel] / 12.5)
        run = MeasuredRun(f"v{v_kmh:g}.csv", v_kmh, 0.0, rec.t_s[sel], rec.x_m[sel], meas)
        pairs.append((run, align(rec, run)))
    d = diagnose(pairs, 50.0, 9)
    feats = {f["key"]: f for f in d["features"]}
    assert feats["spatial_peak"]["value"] == pytest.approx(12.5, rel=0.06)
    assert "span / 4" in feats["spatial_peak"]["detail"]
    assert d["peak_hz"] is None or abs(d["peak_hz"] - 300 / 3.6 / 12.5) > 0.5


# ---------------------------------------------------------------------------- what is left

def _band_noise(n, fs, rms, seed):
    from orchestrator.results.stats import lowpass_zero_phase

    z = lowpass_zero_phase(np.random.default_rng(seed).standard_normal(n), fs, 20.0)
    return z * rms / np.std(z)


def test_noise_floor_is_found_under_span_and_dropper_periodic_residuals():
    """2 N of band-limited noise under a 20 N + 10 N span-periodic residual and a 10 N line
    at the dropper-passing frequency (6.25 m: 11-14 Hz, in the top half of the 20 Hz band
    where the noise is read), three speeds, 1.8 s each."""
    from orchestrator.workflows.calibration.unexplained import noise_floor

    fs = 200.0
    est = []
    for seed in range(8):
        pairs = []
        for i, v_kmh in enumerate((250.0, 280.0, 305.0)):
            t = np.arange(0, 1.8, 1 / fs)
            x = 100 + v_kmh / 3.6 * t
            err = 20 * np.cos(2 * np.pi * x / 50) + 10 * np.cos(4 * np.pi * x / 50 + 1) \
                + 10 * np.cos(2 * np.pi * x / 6.25)
            r = _band_noise(len(t), fs, 2.0, 10 * seed + i) + err
            pairs.append((MeasuredRun("a", v_kmh, 20.0, t, x, r), r))
        est.append(noise_floor(pairs)[0])
    assert np.mean(est) == pytest.approx(2.0, rel=0.25), est
    assert np.std(r) > 15  # the residual itself is far above the noise


def test_unexplained_residual_is_located_and_traced_with_speed():
    from orchestrator.workflows.calibration.residual import Aligned
    from orchestrator.workflows.calibration.unexplained import unexplained

    fs = 200.0
    runs, al = [], []
    for i, v_kmh in enumerate((250.0, 300.0)):
        v = v_kmh / 3.6
        t = np.arange(0, 300.0 / v, 1 / fs)
        x = 20 + v * t  # spans 1..7 of 50 m
        bump = np.where((x > 160) & (x < 190), 15.0 * (v_kmh / 250) ** 2
                        * np.sin(2 * np.pi * x / 6.0), 0.0)  # in span 4, 6 m wavelength
        r = _band_noise(len(t), fs, 2.0, i) + bump
        run = MeasuredRun(f"v{v_kmh:g}.csv", v_kmh, 20.0, t, x, 145 + r)
        runs.append(run)
        al.append(Aligned(x_m=x, t_s=t, measured_N=145 + r, model_N=np.full_like(t, 145.0),
                          model_head_v_m_s=np.zeros_like(t), rows=np.arange(len(t))))
    out = unexplained(runs, al, 50.0)
    assert out["noise_floor_N"] == pytest.approx(2.0, rel=0.2)
    assert out["unexplained_rms_N"] > 2.0
    sig = out["signature"]
    assert "concentrated in span 4 (150-200 m" in sig["where"]
    assert "one wavelength, 6.0 m" in sig["frequency"], sig["frequency"]
    assert sig["speed_exponent"] == pytest.approx(2.0, abs=0.5)
    assert out["sentence"].startswith(f"{out['unexplained_rms_N']:.1f} N RMS above a "
                                      f"{out['noise_floor_N']:.1f} N noise floor")
    # a model error spread over the whole top half of the band (6 N RMS, 10-19 Hz, every
    # place) reads as noise; another fit's residual (noise alone) bounds it lower, and wins
    fr = np.arange(10.0, 19.0, 0.25)
    ph = np.random.default_rng(5).uniform(0, 2 * np.pi, len(fr))
    line = [sum(6 * np.sqrt(2 / len(fr)) * np.cos(2 * np.pi * f * a.t_s + q)
                for f, q in zip(fr, ph)) for a in al]
    hi = unexplained(runs, [replace(a, measured_N=a.measured_N + q) for a, q in zip(al, line)],
                     50.0)
    lo = unexplained(runs, [replace(a, measured_N=a.measured_N + q) for a, q in zip(al, line)],
                     50.0, others=[[_band_noise(len(a.t_s), fs, 2.0, 9) for a in al]])
    assert lo["noise_floor_N"] == pytest.approx(2.0, rel=0.2)
    assert hi["noise_floor_N"] > 4.0
    noise = unexplained(runs[:1], [replace(al[0], measured_N=145 + _band_noise(
        len(al[0].t_s), fs, 2.0, 7))], 50.0)
    assert "is at the" in noise["sentence"] and "nothing is left" in noise["sentence"]


def test_report_shows_a_diverged_candidate_as_diverged_and_screening_by_round(tmp_path):
    from orchestrator.workflows.calibration.report import write_report_md

    result = {"scenario": "s.toml", "measured": "m", "simulations": 3, "wall_s": 1.0,
              "element_length_m": 0.25, "gain_needed_pct": 5.0,
              "held_out": {"folds": "each run in turn", "rms_before_N": 48.0,
                           "rms_after_N": 48.0},
              "error_before": {"rms_N": 48.0}, "error_after": {"rms_N": 48.0},
              "effects": [], "runs": [],
              "tried": [{"round": 1, "name": "head_mode", "held_out_rms_before_N": 48.0,
                         "held_out_rms_after_N": None, "gain_pct": None, "diverged": True,
                         "folds": [], "folds_lower": "0 of 2", "kept": False,
                         "not_kept_because": ["diverged: the coupled run stopped"]}],
              "screening": [{"round": 1, "name": "aero_uplift",
                             "predicted_held_out_rms_N": 40.0},
                            {"round": 2, "name": "head_mode",
                             "predicted_held_out_rms_N": 30.0}]}
    write_report_md(tmp_path / "r.md", result, {})
    text = (tmp_path / "r.md").read_text()
    assert "| 1 | head_mode | 48.00 | diverged | diverged |" in text
    assert "%" not in text.split("| 1 | head_mode |")[1].split("\n")[0].split("|")[3]
    assert "Screening, round 1" in text and "Screening, round 2" in text


def test_calibrate_progress_goes_to_stderr_with_json(tmp_path, capsys, monkeypatch):
    import json

    import orchestrator.workflows.calibration.calibrate as cal
    from orchestrator.cli.app import main

    t, x, F = series()
    d = write_folder(tmp_path / "m", {"a.csv": (305.0, t, x, F)})

    def fake(data, sc, fmu, out, say):
        say("round 1: screening")
        return {"effects": [], "scenario_out": str(out / "s.toml")}

    monkeypatch.setattr(cal, "calibrate", fake)
    assert main(["calibrate", str(d), "--out", str(tmp_path / "o"), "--json"]) == 0
    io = capsys.readouterr()
    assert "round 1: screening" in io.err
    assert json.loads(io.out)["effects"] == []


def test_assess_gives_a_dropper_pattern_an_interval_per_entry():
    """A dropper pattern's parameter is a sequence: each entry gets its interval (under the
    key ``pattern_m[j]``), from its own coordinate (the pattern's map is the identity, so
    the std is the coordinate's, times its step)."""
    from orchestrator.workflows.calibration.uncertainty import assess

    rng = np.random.default_rng(1)
    n = 600
    stack = _stack_of("dropper_pattern")
    p = len(stack.start)
    J = rng.standard_normal((n, p))
    r = 2.0 * rng.standard_normal(n)
    u = np.full(p, 2.0)
    e = assess(stack, u, J, r, n_eff=n, run_rows=[n])["effects"]["dropper_pattern"]
    assert set(e["interval"]) == {f"pattern_m[{j}]" for j in range(p)}
    C_u = float(r @ r) / (n - p) * np.linalg.inv(J.T @ J)
    for j in range(p):
        assert e["std"][f"pattern_m[{j}]"] == pytest.approx(
            math.sqrt(C_u[j, j]) * stack.step[j], rel=1e-5)


def test_to_verify_adds_line_candidates_within_a_factor_of_the_best_gain():
    """The best two are verified; a further line effect is too when its predicted gain is at
    least half the best one's (tension and wire mass: the screen cannot tell them apart);
    a further non-line effect, or a line effect with less gain, is not."""
    from types import SimpleNamespace

    from orchestrator.workflows.calibration.fit import to_verify

    def sc(port, pred):
        return {"spec": SimpleNamespace(port=port), "predicted_held_out_rms_N": pred}

    ho = 20.0  # the best gains 10 N: half of it is 5 N, a prediction of 15 N
    scored = [sc("head force", 10.0), sc("line", 11.0), sc("line", 14.9),
              sc("measured channel", 12.0), sc("line", 15.1)]
    scored.sort(key=lambda q: q["predicted_held_out_rms_N"])
    got = [q["predicted_held_out_rms_N"] for q in to_verify(scored, ho)]
    assert got == [10.0, 11.0, 14.9]
    assert to_verify(scored[:1], ho) == scored[:1]
    assert to_verify([], ho) == []


def test_a_scanned_effects_no_effect_value_is_tested_by_its_resimulated_residual():
    """Where the residual is flat in a scanned effect's parameter (a slack dropper), the
    linear interval is unbounded and covers no effect: the re-simulated no-effect residual
    decides, by a likelihood ratio against chi-square; an effect that is not scanned, or a
    no-effect residual hardly worse than the fit's, keeps the linear verdict."""
    from types import SimpleNamespace

    from orchestrator.workflows.calibration.fit import no_effect_by_residual

    rng = np.random.default_rng(3)
    n = 2000
    r_fit = 2.0 * rng.standard_normal(n)

    def entry():
        return {"covers_no_effect": True, "reasons": ["its 95 % interval covers the no-effect "
                                                      "value 0"]}

    scanned = SimpleNamespace(scan=((0.01,),), fit=("length_error_m",))
    e = entry()
    # 7.6 N before against 2 N after, 400 independent samples of 2000 rows
    no_effect_by_residual(e, scanned, r_fit, 3.8 * r_fit, 1, n_eff=400.0)
    d2 = (3.8 ** 2 - 1) * (n - 1) / n * 400  # (SS_without - SS_fit)/s^2 * N_eff/N
    assert e["no_effect_delta_chi2"] == pytest.approx(d2, rel=1e-9)
    assert not e["covers_no_effect"] and e["reasons"] == []
    assert f"likelihood ratio {d2:.0f}" in e["interval_note"]
    e = entry()  # 0.1 % worse without: chi-square(1) at 95 % is 3.84, this is about 0.8
    no_effect_by_residual(e, scanned, r_fit, 1.001 * r_fit, 1, n_eff=400.0)
    assert e["covers_no_effect"] and e["reasons"]
    e = entry()  # not scanned: the linear verdict stands
    no_effect_by_residual(e, SimpleNamespace(scan=(), fit=("a",)), r_fit, 3.8 * r_fit, 1, 400.0)
    assert e["covers_no_effect"] and "no_effect_delta_chi2" not in e
