"""Recovery tests: `pcsim calibrate` on synthetic data it is not told about.

Each data set is written by `pcsim synth-measurement` (the truth: a mesh twice as fine as
the model's, effect forms that differ in detail from a library's plain forms, 2 N RMS noise,
200 Hz, a 100 m record starting at 100 m with a time origin far from 0) and handed to
`pcsim calibrate DIR --json` without a word about what it holds. For each effect at the
magnitude of docs/calibration_data.md:

- the effect is named (and is the first one added),
- its parameter is recovered within 15 % of what the plain form should give
  (``truth.json: library_equivalent``),
- the held-out RMS error drops by at least half.

A noise-only set adds nothing; the paper's two effects at once (aero uplift and the channel
offset) are both found, from three speeds. The line is short (5 spans, 0.25 m elements, two
speeds but in the three-speed test).

Cost: one calibration is 26-107 re-simulations (calibrate's choice); the whole module took
14 min in the full suite at the 0.25 ms default step (on a loaded machine), more than the
suite's budget. ``PCSIM_RECOVERY`` chooses: ``quick`` (default, what `.ci/run` runs) the
noise-only set, time_offset and aero_uplift (~110 simulations); ``all`` every test, the
issue's full list (run it before changing the calibration); ``0`` none.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
from pathlib import Path

import pytest

MODE = os.environ.get("PCSIM_RECOVERY", "quick")
QUICK = {"aero_uplift", "time_offset", "noise_only"}


def recovery(test):
    """A recovery test: slow, and not run with PCSIM_RECOVERY=0."""
    return pytest.mark.slow(pytest.mark.skipif(MODE == "0", reason="PCSIM_RECOVERY=0")(test))


def _gate(name: str) -> None:
    if MODE != "all" and name not in QUICK:
        pytest.skip(f"{name}: not in PCSIM_RECOVERY=quick")

LINE = ["--set", "catenary.n_spans=5", "--set", "simulation.eval_last_span=4",
        "--set", "simulation.settle_s=0.2", "--element-length", "0.25"]
SPEEDS = ["250", "305"]  # two runs: each is held out in turn
SPEEDS_3 = ["250", "280", "305"]  # the three-speed calibration of the issue
SENSOR = ["--noise-N", "2", "--lowpass-hz", "20", "--sample-rate-hz", "200",
          "--record", "100", "200", "--time-origin-s", "51234.5"]

# magnitudes of docs/calibration_data.md's table
EFFECTS = {
    "aero_uplift": "aero_uplift:coefficient_N_s2_m2=0.004",
    "time_offset": "time_offset:offset_s=0.015",
    "head_mode": "head_mode:mass_kg=2,stiffness_N_m=20000,damping_N_s_m=20",
    "frame_friction": "frame_friction:force_N=8",
    "wire_irregularity": "wire_irregularity:amplitude_m=0.005,wavelength_m=50",
    "head_stiffness_nonlinear": "head_stiffness_nonlinear:coefficient_N_m2=1e6",
    # +0.4 % and a quadratic drift (tests/test_calibration_sensor_recovery.py checks more)
    "odometry": "odometry:scale_error=0.004,curvature_per_m=1e-4",
    "force_lowpass": "force_lowpass:cutoff_hz=8",  # a channel cut at 8 Hz (-3 dB)
    # read from the residual, not fitted (tests/test_calibration_speed.py recovers it)
    "sampling_jitter": "sampling_jitter:rms_s=0.001",
}
READ_NOT_FITTED = {"sampling_jitter"}
PANTOGRAPH_EFFECTS = {"aero_uplift", "head_mode", "frame_friction", "head_stiffness_nonlinear"}
LINE_EFFECTS = {"tension", "wire_mass", "dropper_pattern", "dropper_defect", "support_height",
                "support_stiffness", "dropper_lengths"}
# the line truths built into the truth's own catenary: their located or per-dropper
# parameters are compared in their own module
ELSEWHERE = {"dropper_errors": "test_calibration_line_truths.py",
             "missing_dropper": "test_calibration_line_truths.py",
             "support_height": "test_calibration_line_truths.py",
             "support_stiffness": "test_calibration_line_truths.py",
             "wire_profile": "test_calibration_line_truths.py"}
# the parameter compared for each effect, in order of preference (a library may give the
# head mode as mass and stiffness or as its frequency)
COMPARED = {
    "aero_uplift": ["coefficient_N_s2_m2"],
    "time_offset": ["offset_s"],
    "head_mode": ["frequency_hz", "stiffness_N_m"],
    "frame_friction": ["force_N"],
    "wire_irregularity": ["amplitude_m"],
    "head_stiffness_nonlinear": ["coefficient_N_m2"],
    "odometry": ["scale_error"],
    "force_lowpass": ["cutoff_hz"],
    "sampling_jitter": ["rms_s"],
}


def _cli_json(*args) -> tuple[int, dict | None, str]:
    from orchestrator.cli.app import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in args])
    return code, (json.loads(out.getvalue()) if code == 0 else None), err.getvalue()


def _dataset(tmp_path, name: str, effects: list[str], seed: int, speeds=SPEEDS
             ) -> tuple[dict, dict]:
    """Write a data set and calibrate it; (truth.json, calibrate's JSON)."""
    d = tmp_path / name
    args = ["synth-measurement", *LINE, "--speeds", *speeds, *SENSOR, "--seed", seed,
            "--out", d, "--json"]
    for e in effects:
        args += ["--effect", e]
    code, truth, err = _cli_json(*args)
    assert code == 0, err
    code, cal, err = _cli_json("calibrate", d, "--out", tmp_path / f"{name}_cal", "--json")
    assert code == 0, err
    return truth, cal


def _recovered(found: dict, name: str, equivalent: dict) -> tuple[str, float, float]:
    """(key, fitted, expected) for the effect's compared parameter."""
    p = found["parameters"]
    eq = equivalent[name]
    if name == "head_mode" and "frequency_hz" not in p and {"mass_kg", "stiffness_N_m"} <= set(p):
        p = {**p, "frequency_hz": math.sqrt(p["stiffness_N_m"] / p["mass_kg"]) / (2 * math.pi)}
    for key in COMPARED[name]:
        if key in p and key in eq:
            return key, float(p[key]), float(eq[key])
    raise AssertionError(f"{name}: none of {COMPARED[name]} in the fitted parameters {p}")


def _check_found(cal: dict, truth: dict, name: str) -> None:
    names = [e["name"] for e in cal["effects"]]
    assert name in names, f"{name} not found; calibrate added {names}"
    found = cal["effects"][names.index(name)]
    key, got, want = _recovered(found, name, truth["library_equivalent"])
    # the wire error's sign depends on the library's phase convention; its size does not
    if name == "wire_irregularity":
        got = abs(got)
    assert got == pytest.approx(want, rel=0.15), f"{name}.{key}: fitted {got:g}, truth {want:g}"


def test_every_truth_effect_has_a_recovery_test():
    """Each effect synth-measurement can put into the truth is recovered here, at a
    magnitude it accepts, with the parameter compared named: a new effect cannot go
    untested."""
    from orchestrator.workflows.synth.effects import EFFECTS as TRUTH
    from orchestrator.workflows.synth.effects import parse_effects

    assert set(EFFECTS) == set(COMPARED)
    assert set(EFFECTS) | set(ELSEWHERE) == set(TRUTH)
    assert set(parse_effects(list(EFFECTS.values()))) == set(TRUTH) - set(ELSEWHERE)
    here = Path(__file__).parent
    for name, test_file in ELSEWHERE.items():  # recovered in their own module
        assert f'"{name}:' in (here / test_file).read_text(), (name, test_file)


@recovery
@pytest.mark.parametrize("name", list(EFFECTS))
def test_each_effect_is_named_recovered_and_halves_the_held_out_error(tmp_path, name):
    if name in READ_NOT_FITTED:
        pytest.skip(f"{name} is read from the residual, not fitted: "
                    "tests/test_calibration_speed.py")
    _gate(name)
    truth, cal = _dataset(tmp_path, name, [EFFECTS[name]], seed=11)
    _check_found(cal, truth, name)
    names = [e["name"] for e in cal["effects"]]
    assert names[0] == name, names
    if name in PANTOGRAPH_EFFECTS:  # a pantograph effect is not attributed to the line
        assert not LINE_EFFECTS & set(names), names
    h = cal["held_out"]
    assert h["rms_after_N"] <= 0.5 * h["rms_before_N"], h
    assert cal["error_after"]["rms_N"] < cal["error_before"]["rms_N"]


@recovery
def test_noise_only_set_adds_nothing(tmp_path):
    _gate("noise_only")
    truth, cal = _dataset(tmp_path, "noise_only", [], seed=12)
    assert cal["effects"] == [], [(e["name"], e.get("evidence")) for e in cal["effects"]]
    # the model already explains the record down to the 2 N of noise (mesh difference 0.3 N)
    assert cal["error_before"]["rms_N"] == pytest.approx(2.0, rel=0.2)


@recovery
def test_the_papers_two_effects_at_once_are_both_found(tmp_path):
    """Aero uplift and the force channel's lag, the two effects the paper names for its KTX
    run, in one data set: both named, both parameters within 15 %."""
    _gate("two_effects")
    truth, cal = _dataset(tmp_path, "two", [EFFECTS["aero_uplift"], EFFECTS["time_offset"]],
                          seed=13, speeds=SPEEDS_3)
    for name in ("aero_uplift", "time_offset"):
        _check_found(cal, truth, name)
    h = cal["held_out"]
    assert h["rms_after_N"] <= 0.5 * h["rms_before_N"], h
    print(f"\nthree-speed calibration: {cal.get('simulations')} simulations, "
          f"{cal.get('wall_s', float('nan')):.0f} s")
