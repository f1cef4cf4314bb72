"""The lag reading and the calibration's candidates in parallel
(the same results as one after another), the sensor effects an unknown low-pass and a
sampling jitter, and a lag read as a position error when it falls with speed or drifts."""

from __future__ import annotations

import math

import numpy as np
import pytest

from orchestrator.workflows.calibration.diagnosis import lag_reading, lag_s, segment_lags
from orchestrator.workflows.calibration.residual import Aligned
from tests.test_calibration_recovery import recovery

# ---------------------------------------------------------------------------- lag reading


def _force_of_x(x):
    """A contact force with content at several wavelengths (span, dropper bay, shorter), all
    below 20 Hz up to 350 km/h (a record band-limited as its lowpass_hz says)."""
    return (145 + 30 * np.sin(2 * np.pi * x / 50) + 12 * np.sin(2 * np.pi * x / 9.7 + 0.4)
            + 8 * np.sin(2 * np.pi * x / 6.1 + 1.3))


def _aligned(v_kmh, dt0=0.0, dx0=0.0, scale=0.0, x_c=150.0, noise=1.0, seed=0):
    """A record whose force channel lags by ``dt0`` and whose position channel records
    ``x + dx0 + scale (x - x_c)``, against the model read at the recorded positions (as
    residual.align does)."""
    rng = np.random.default_rng(seed)
    v = v_kmh / 3.6
    t = np.arange(100 / v, 200 / v, 1 / 200)
    x = v * t
    x_rec = x + dx0 + scale * (x - x_c)
    meas = _force_of_x(x - v * dt0) + noise * rng.standard_normal(len(t))
    return Aligned(x_m=x_rec, t_s=t, measured_N=meas, model_N=_force_of_x(x_rec),
                   model_head_v_m_s=np.zeros_like(t), rows=np.arange(len(t)))


def _per_run(speeds, **kw):
    return [{"speed_kmh": v, "segment_lags": segment_lags(_aligned(v, seed=i, **kw))}
            for i, v in enumerate(speeds)]


def test_the_lag_of_the_measurement_is_dt0_plus_the_position_error_over_v():
    # closed form: measured(t) = F(x - v dt0), model(t) = F(x + dx0) = measured(t + tau) with
    # tau = dt0 + dx0 / v
    for v in (250.0, 350.0):
        a = _aligned(v, dt0=0.02, dx0=1.5, noise=0.0)
        assert lag_s(a) == pytest.approx(0.02 + 1.5 / (v / 3.6), abs=2e-4)


def test_a_lag_that_falls_with_speed_is_read_as_a_position_offset_not_a_time_offset():
    r = lag_reading(_per_run([250.0, 300.0, 350.0], dt0=0.02, dx0=1.5))
    assert r["reading"] == "position" and r["points_to"] == "odometry", r
    assert r["position_offset_m"] == pytest.approx(1.5, rel=0.05), r
    assert r["time_offset_s"] == pytest.approx(0.02, rel=0.05), r
    assert "odometry" in r["sentence"]


def test_a_constant_lag_is_read_as_a_time_offset():
    r = lag_reading(_per_run([250.0, 300.0, 350.0], dt0=0.02))
    assert r["reading"] == "time" and r["points_to"] == "time_offset", r
    assert r["time_offset_s"] + r["position_offset_m"] / (300 / 3.6) == pytest.approx(
        0.02, abs=5e-4), r


def test_a_lag_that_drifts_within_one_run_is_a_scale_error():
    r = lag_reading(_per_run([305.0], dt0=0.01, scale=0.01))
    assert not r["separable"], r
    assert r["reading"] == "position", r
    assert r["scale_error"] == pytest.approx(0.01, rel=0.1), r


# ---------------------------------------------------------------------------- sampling jitter

def _jittered_pair(v_kmh, rms_s, seed, noise=2.0, fs=200.0, lowpass=20.0):
    """A record of the model's band-limited force sampled at instants off their stamps by
    a uniform jitter of RMS ``rms_s``, with in-band noise (as synth's sensor)."""
    from orchestrator.results.stats import lowpass_zero_phase
    from orchestrator.workflows.calibration.measured import MeasuredRun

    rng = np.random.default_rng(seed)
    v = v_kmh / 3.6
    t = np.arange(100 / v, 250 / v, 1 / fs)

    def force(tt):
        return _force_of_x(v * tt)

    a = math.sqrt(3) * rms_s
    w = lowpass_zero_phase(rng.standard_normal(len(t)), fs, lowpass)
    meas = force(t + rng.uniform(-a, a, len(t))) + noise * w / np.std(w)
    run = MeasuredRun(label=f"v{v_kmh:g}.csv", speed_kmh=v_kmh, lowpass_hz=lowpass, t_s=t,
                      x_m=v * t, force_N=meas)
    al = Aligned(x_m=v * t, t_s=t, measured_N=meas, model_N=force(t),
                 model_head_v_m_s=np.zeros_like(t), rows=np.arange(len(t)))
    return run, al


def test_the_jitter_rms_is_read_from_the_residuals_growth_with_dF_dt():
    from orchestrator.workflows.calibration.jitter import jitter_reading

    # dF/dt of _force_of_x at 300 km/h is ~600-1200 N/s: a 1 ms jitter puts ~1 N of white
    # noise into the record, under the 2 N of in-band noise
    pairs = [_jittered_pair(v, 1.0e-3, seed=i) for i, v in enumerate((250.0, 300.0, 350.0))]
    r = jitter_reading(pairs)
    assert r["found"], r
    assert r["rms_s"] == pytest.approx(1.0e-3, rel=0.15), r
    assert r["interval_s"][0] > 0.5e-3, r  # clear of no jitter
    none = jitter_reading([_jittered_pair(v, 0.0, seed=i)
                           for i, v in enumerate((250.0, 300.0, 350.0))])
    assert not none["found"], none
    assert none["interval_s"][1] < 0.3e-3, none


# ---------------------------------------------------------------------------- on synth data

def _synth(tmp_path, name, effects, seed, speeds=("250", "305")):
    from tests.test_calibration_recovery import LINE, SENSOR, _cli_json

    d = tmp_path / name
    args = ["synth-measurement", *LINE, "--speeds", *speeds, *SENSOR, "--seed", seed,
            "--out", d, "--json"]
    for e in effects:
        args += ["--effect", e]
    code, truth, err = _cli_json(*args)
    assert code == 0, err
    return d, truth


def _plain_pairs(d):
    """(run, aligned) of the plain model against the folder's runs."""
    from orchestrator.fmi.builtin import resolve_fmu
    from orchestrator.scenario import load_scenario
    from orchestrator.workflows.calibration.measured import load_measured
    from orchestrator.workflows.calibration.residual import align, x_end_for
    from orchestrator.workflows.calibration.simulate import Simulator

    sc = load_scenario(d / "scenario.toml")
    data = load_measured(d, sc.catenary.length_m, sc.pantograph.static_force_N)
    sim = Simulator(sc, resolve_fmu(sc, None))
    pairs = [(r, align(sim.run(r.speed_kmh, x_end_for(r), {}), r)) for r in data.series]
    return pairs, sc.catenary


@pytest.mark.slow
def test_a_position_offset_in_synth_data_is_read_as_odometry(tmp_path):
    """synth-measurement's odometry truth with a 1.5 m offset (and a 10 ms channel lag):
    the lags fall with speed as 10 ms + 1.5 m / v; the diagnosis reads a position error and
    recovers both parts."""
    from orchestrator.workflows.calibration.diagnosis import diagnose

    d, _ = _synth(tmp_path, "odo", ["odometry:scale_error=0,offset_m=1.5",
                                    "time_offset:offset_s=0.01"], 21,
                  speeds=("250", "300", "350"))
    pairs, cat = _plain_pairs(d)
    diag = diagnose(pairs, cat.span_m, len(cat.dropper_x_m))
    r = diag["lag_reading"]
    assert r["reading"] == "position" and r["points_to"] == "odometry", r
    assert r["position_offset_m"] == pytest.approx(1.5, rel=0.15), r
    assert r["time_offset_s"] == pytest.approx(0.01, rel=0.15), r
    lag = next(f for f in diag["features"] if f["key"] == "lag")
    assert lag["points_to"] == "odometry", lag


@pytest.mark.slow
def test_sampling_jitter_of_synth_data_is_reported_with_its_rms(tmp_path):
    """synth-measurement's jitter truth (uniform, 1 ms RMS) read from the plain model's
    residual within 15 %; the same data set's seed without jitter shows none."""
    from orchestrator.workflows.calibration.jitter import jitter_reading

    d, _ = _synth(tmp_path, "jit", ["sampling_jitter:rms_s=0.001"], 19)
    r = jitter_reading(_plain_pairs(d)[0])
    assert r["found"], r
    assert r["rms_s"] == pytest.approx(1.0e-3, rel=0.15), r
    d0, _ = _synth(tmp_path, "nojit", [], 19)
    r0 = jitter_reading(_plain_pairs(d0)[0])
    assert not r0["found"], r0


# ---------------------------------------------------------------------------- in parallel

VOLATILE = ("wall_s", "simulation_wall_s", "plots", "scenario_out", "simulations",
            "simulations_diverged", "lines_built", "workers")


@pytest.mark.slow
def test_candidates_on_two_workers_give_the_serial_calibration(tmp_path, monkeypatch):
    """The same calibration one after another and on 2 local Dask workers: the same
    candidates screened, fitted, kept, with the same figures (calibration.json equal but
    for wall times and simulation counts). A small library (a head-force effect, a sensor
    lag, the channel low-pass and a scanned line effect) keeps it short; the workers get the
    specs from this process, so the patch reaches them."""
    import json

    import orchestrator.workflows.calibration.fit as fit
    from orchestrator.coupling.effects import library
    from orchestrator.fmi.builtin import resolve_fmu
    from orchestrator.scenario import load_scenario
    from orchestrator.workflows.calibration.calibrate import calibrate
    from orchestrator.workflows.calibration.measured import load_measured

    keep = {"aero_uplift", "time_offset", "force_lowpass", "wire_mass"}
    monkeypatch.setattr(fit, "library", lambda *a, **k: [s for s in library(*a, **k)
                                                         if s.name in keep])
    d, _ = _synth(tmp_path, "aero", ["aero_uplift:coefficient_N_s2_m2=0.004"], 3)
    sc = load_scenario(d / "scenario.toml")
    data = load_measured(d, sc.catenary.length_m, sc.pantograph.static_force_N)
    out = {}
    for w in (0, 2):
        r = calibrate(data, sc, resolve_fmu(sc, None), tmp_path / f"cal{w}", workers=w)
        assert r["workers"] == w
        out[w] = {k: v for k, v in r.items() if k not in VOLATILE}
    assert [e["name"] for e in out[0]["effects"]] == ["aero_uplift"], out[0]["effects"]
    assert len({s["name"] for s in out[0]["screening"]}) == 4  # all screened on workers
    assert json.dumps(out[0], sort_keys=True) == json.dumps(out[2], sort_keys=True)


@recovery
def test_an_unknown_lowpass_of_the_force_channel_is_named_and_its_cutoff_recovered(tmp_path):
    """synth-measurement's force_lowpass truth (a causal third-order filter, -3 dB at 8 Hz)
    calibrated as a new user would: force_lowpass named first, its cut-off within 15 % of
    the library's second-order Butterworth closest to the truth's response (truth.json
    library_equivalent, 0.85 of 8 Hz), the held-out RMS at least halved, no line effect.

    PCSIM_RECOVERY=all only: 77 simulations, calibrate 1045 s on the machine loaded 5 times
    over (found 6.94 Hz against 6.78 Hz, held-out 28.9 -> 3.5 N, docs/calibration.md)."""
    from tests.test_calibration_recovery import _cli_json, _gate
    from tests.test_calibration_sensor_recovery import LINE_EFFECTS

    _gate("force_lowpass")
    d, truth = _synth(tmp_path, "lp", ["force_lowpass:cutoff_hz=8"], 17)
    eq = truth["library_equivalent"]["force_lowpass"]["cutoff_hz"]
    assert eq == pytest.approx(0.85 * 8, rel=0.02)
    code, cal, err = _cli_json("calibrate", d, "--out", tmp_path / "cal", "--json")
    assert code == 0, err
    names = [e["name"] for e in cal["effects"]]
    assert names and names[0] == "force_lowpass", (names, cal["tried"])
    assert not LINE_EFFECTS & set(names), names
    assert cal["effects"][0]["parameters"]["cutoff_hz"] == pytest.approx(eq, rel=0.15)
    h = cal["held_out"]
    assert h["rms_after_N"] <= 0.5 * h["rms_before_N"], h
