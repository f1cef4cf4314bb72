"""Recovery of located and per-dropper line effects: `pcsim calibrate` on truths built into the
truth's own catenary (orchestrator/workflows/synth/line.py), in forms the library lacks.

Each data set is `pcsim synth-measurement --effect ...` as in
tests/test_calibration_recovery.py (5 spans, 0.25 m, truth at 0.125 m, 100-200 m, 2 N noise,
two speeds), handed to `pcsim calibrate --json` without a word about what it holds:

- ``dropper_errors``: every dropper its own length error, normal with sigma 0.3 mm about a
  per-position bias of -4.9 to +4.9 mm along the span; the library's nearest form is a
  pattern repeated in every span, whose equivalent is the errors' mean over the recorded
  spans (truth.json ``library_equivalent``). Every dropper longer by the same amount
  lowers the whole contact wire, which the force does not see (docs/calibration.md#line-
  effects): the pattern's mean is not identified, so the zero-mean parts are compared;
- ``missing_dropper``: one dropper not there (its stiffness, mass and weight removed); the
  library's form lengthens a dropper until it hangs slack;
- ``support_height``: one support 20 mm high (its anchors raised in the truth's model).

For each: the effect is named first, its parameter within 15 % (the pattern as a vector, in
the 2-norm; the located ones within one dropper bay of the truth), the held-out RMS at least
halved, and no pantograph effect kept: a line effect is not the pantograph's.

Gated behind PCSIM_RECOVERY=all: one alone takes 3.3-3.6 min (86-139 simulations), 12 min on
the loaded machine (docs/calibration_data.md#line-truths).
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from tests.test_calibration_recovery import LINE, SENSOR, SPEEDS, _cli_json, _gate, recovery

PANTOGRAPH_EFFECTS = {"aero_uplift", "head_mode", "frame_friction", "head_stiffness_nonlinear"}
SPAN_M = 50.0
DROPPER_X_M = [4.5, 11.25, 18.0, 22.75, 27.25, 32.0, 38.75, 45.5]  # scenarios/paper.toml


def _calibrated(tmp_path, effect: str, seed: int = 11):
    d = tmp_path / "data"
    t0 = time.perf_counter()
    code, truth, err = _cli_json("synth-measurement", *LINE, "--speeds", *SPEEDS, *SENSOR,
                                 "--seed", seed, "--effect", effect, "--out", d, "--json")
    assert code == 0, err
    code, cal, err = _cli_json("calibrate", d, "--out", tmp_path / "cal", "--json")
    assert code == 0, err
    names = [e["name"] for e in cal["effects"]]
    assert not PANTOGRAPH_EFFECTS & set(names), names
    h = cal["held_out"]
    assert h["rms_after_N"] <= 0.5 * h["rms_before_N"], h
    print(f"\n{effect}: {names}, held-out {h['rms_before_N']:.2f} -> {h['rms_after_N']:.2f} "
          f"N, {cal['simulations']} simulations, {cal['lines_built']} lines built, calibrate "
          f"{cal['wall_s']:.0f} s, test {time.perf_counter() - t0:.0f} s")
    return truth, cal, names


def _bay_around(x_m: float) -> tuple[float, float]:
    """The widths (m) of the two dropper bays either side of the dropper at ``x_m``."""
    edges = np.concatenate([[0.0], DROPPER_X_M, [SPAN_M]])
    x = x_m % SPAN_M
    k = int(np.argmin(np.abs(edges - x)))
    return float(edges[k] - edges[k - 1]), float(edges[k + 1] - edges[k])


@recovery
def test_dropper_errors_from_a_distribution_are_named_as_a_pattern_and_recovered(tmp_path):
    _gate("dropper_errors")
    truth, cal, names = _calibrated(tmp_path,
                                    "dropper_errors:sigma_m=0.0003,bias_m=0.006,seed=3")
    assert names[0] == "dropper_pattern", names
    eq = np.asarray(truth["library_equivalent"]["dropper_errors"]["pattern_m"])
    eq = eq - np.mean(eq)  # the part the contact force sees
    got = np.asarray(cal["effects"][0]["parameters"]["pattern_m"])
    got = got - np.mean(got)
    rel = np.linalg.norm(got - eq) / np.linalg.norm(eq)
    print(f"pattern {np.round(got * 1e3, 2)} mm vs {np.round(eq * 1e3, 2)} mm: {rel:.1%}")
    assert rel <= 0.15, (got, eq)


@recovery
def test_a_missing_dropper_is_located_within_a_bay_and_hangs_slack(tmp_path):
    _gate("missing_dropper")
    truth, cal, names = _calibrated(tmp_path, "missing_dropper:x_m=172.75")
    assert names[0] == "dropper_defect", names
    eq = truth["library_equivalent"]["missing_dropper"]
    p = cal["effects"][0]["parameters"]
    before, after = _bay_around(eq["x_m"])
    assert -before <= p["x_m"] - eq["x_m"] <= after, (p, eq)
    # a missing dropper carries nothing: the plain form's dropper hangs slack (longer than
    # its static stretch); how much longer beyond that the data cannot tell
    assert p["length_error_m"] > eq["slack_beyond_m"], (p, eq)


@recovery
def test_a_support_20_mm_high_is_located_and_its_height_recovered(tmp_path):
    _gate("support_height")
    truth, cal, names = _calibrated(tmp_path, "support_height:x_m=150,offset_m=0.02")
    assert names[0] == "support_height", names
    eq = truth["library_equivalent"]["support_height"]
    p = cal["effects"][0]["parameters"]
    assert abs(p["x_m"] - eq["x_m"]) <= min(DROPPER_X_M[0], SPAN_M - DROPPER_X_M[-1]), (p, eq)
    assert p["offset_m"] == pytest.approx(eq["offset_m"], rel=0.15), (p, eq)


@recovery
def test_a_stiffer_registration_arm_is_located_and_its_stiffness_recovered(tmp_path):
    """A registration arm five times as stiff as designed (1065 N/m for 213), its messenger
    bracket as designed: the library's form has one factor on both springs of a support,
    the bracket rigid to the force either way. A realistic arm twice or half as stiff
    changes the force by 1.5-1.8 N or 0.8-0.9 N RMS in the band (benchmarks/
    line_effect_visibility.py), at or below the 2 N noise: not detectable by a held-out
    test, so this truth is the visible one, five times (5.4-6.7 N)."""
    _gate("support_stiffness")
    truth, cal, names = _calibrated(
        tmp_path, "support_stiffness:x_m=150,registration_arm_factor=5")
    assert names[0] == "support_stiffness", names
    eq = truth["library_equivalent"]["support_stiffness"]
    p = cal["effects"][0]["parameters"]
    print(f"support_stiffness at {p['x_m']:.2f} m, factor {p['factor']:.3f} (truth "
          f"{eq['factor']:g} at {eq['x_m']:g} m)")
    assert abs(p["x_m"] - eq["x_m"]) <= min(DROPPER_X_M[0], SPAN_M - DROPPER_X_M[-1]), (p, eq)
    assert p["factor"] == pytest.approx(eq["factor"], rel=0.15), (p, eq)


def _detrended(x: np.ndarray, e: np.ndarray) -> np.ndarray:
    """``e`` less its least-squares line over ``x``: a height offset or slope over the
    stretch is all but invisible in the contact force (the pantograph follows it)."""
    A = np.column_stack([np.ones_like(x), x - np.mean(x)])
    return e - A @ np.linalg.lstsq(A, e, rcond=None)[0]


@recovery
def test_a_wire_height_profile_of_many_wavelengths_is_fitted_as_a_smooth_profile(tmp_path):
    """A wire height profile of six wavelengths between 22 and 39 m (2.4 mm RMS over the
    record; seed 1), none of them the span or the dropper spacing: the library's nearest
    form is its smooth profile, a cubic B-spline of one coefficient per dropper spacing
    (6.25 m) with a smoothness prior, tried last. Compared over the record less its line
    (the part the force sees), in the 2-norm."""
    from orchestrator.coupling.effects import profile_height

    _gate("wire_profile")
    truth, cal, names = _calibrated(
        tmp_path, "wire_profile:rms_m=0.003,wavelength_min_m=20,wavelength_max_m=40,seed=1")
    assert names[0] == "wire_irregularity", names
    p = cal["effects"][0]["parameters"]
    assert p["profile_m"] and p["amplitude_m"] == 0.0, p
    eq = truth["library_equivalent"]["wire_profile"]
    x, e_true = np.asarray(eq["x_m"]), np.asarray(eq["height_m"])
    e_fit = np.array([profile_height(xi, p["profile_from_m"], p["profile_step_m"],
                                     p["profile_m"])[0] for xi in x])
    a, b = _detrended(x, e_fit), _detrended(x, e_true)
    rel = float(np.linalg.norm(a - b) / np.linalg.norm(b))
    print(f"profile: {len(p['profile_m'])} coefficients, {rel:.1%} off the truth's over the "
          f"record (RMS {np.std(b) * 1e3:.2f} mm less its line)")
    assert rel <= 0.15, rel


@recovery
def test_each_droppers_own_error_is_fitted_after_the_pattern(tmp_path):
    """Dropper errors of sigma 2 mm about a bias of -3.5 to +3.5 mm along the span: the
    pattern repeated in every span holds their per-position mean over the recorded spans;
    each dropper's own part (about sigma / sqrt(2) here, two spans recorded) is what the
    per-dropper form, tried last once the pattern is kept, must add. Compared: every
    recorded dropper's total fitted error (pattern plus its own), less the mean over them
    (not identified, docs/calibration.md#line-effects), against the truth's, in the 2-norm."""
    _gate("dropper_lengths")
    truth, cal, names = _calibrated(tmp_path,
                                    "dropper_errors:sigma_m=0.002,bias_m=0.004,seed=3")
    assert "dropper_pattern" in names and "dropper_lengths" in names, names
    err = np.asarray(truth["truth"]["line"]["dropper_errors_m"]).ravel()
    x_all = (np.arange(len(err)) // len(DROPPER_X_M)) * SPAN_M + np.tile(
        DROPPER_X_M, len(err) // len(DROPPER_X_M))
    p_own = cal["effects"][names.index("dropper_lengths")]["parameters"]
    pat = np.asarray(cal["effects"][names.index("dropper_pattern")]["parameters"]["pattern_m"])
    j0 = int(np.argmin(np.abs(x_all - p_own["from_m"])))
    own = np.asarray(p_own["errors_m"])
    idx = np.arange(j0, j0 + len(own))
    fitted = pat[idx % len(DROPPER_X_M)] + own
    a, b = fitted - np.mean(fitted), err[idx] - np.mean(err[idx])
    rel = float(np.linalg.norm(a - b) / np.linalg.norm(b))
    # the pattern alone, for comparison: what the per-dropper form adds
    rel_pat = float(np.linalg.norm(pat[idx % len(DROPPER_X_M)] - np.mean(
        pat[idx % len(DROPPER_X_M)]) - b) / np.linalg.norm(b))
    print(f"{len(own)} droppers from {p_own['from_m']:.2f} m: total {rel:.1%} off the truth's "
          f"(the pattern alone {rel_pat:.1%})")
    assert rel <= 0.15, rel


@recovery
def test_a_line_effect_and_a_sensor_effect_at_once_are_both_found(tmp_path):
    """Two effects of different kinds: both tensions changed in the truth's line (as
    tests/test_calibration_line_recovery.py) and a 15 ms lag of the force channel. Both
    named, the tension factors within 15 % of their distance from 1, the lag within 15 %,
    no pantograph effect, held-out RMS halved."""
    _gate("line_and_sensor")
    f_c, f_m = 0.92, 1.05
    d = tmp_path / "data"
    code, truth, err = _cli_json(
        "synth-measurement", *LINE, "--speeds", *SPEEDS, *SENSOR, "--seed", 11,
        "--truth-set", f"catenary.contact_wire.tension_N={f_c * 20000.0:g}",
        "--truth-set", f"catenary.messenger.tension_N={f_m * 14000.0:g}",
        "--effect", "time_offset:offset_s=0.015", "--out", d, "--json")
    assert code == 0, err
    code, cal, err = _cli_json("calibrate", d, "--out", tmp_path / "cal", "--json")
    assert code == 0, err
    names = [e["name"] for e in cal["effects"]]
    print(f"\nline and sensor: {names}, held-out {cal['held_out']['rms_before_N']:.2f} -> "
          f"{cal['held_out']['rms_after_N']:.2f} N, {cal['simulations']} simulations, "
          f"calibrate {cal['wall_s']:.0f} s")
    assert {"tension", "time_offset"} <= set(names), names
    assert not PANTOGRAPH_EFFECTS & set(names), names
    p = cal["effects"][names.index("tension")]["parameters"]
    assert p["contact_factor"] - 1 == pytest.approx(f_c - 1, rel=0.15), p
    assert p["messenger_factor"] - 1 == pytest.approx(f_m - 1, rel=0.15), p
    lag = cal["effects"][names.index("time_offset")]["parameters"]["offset_s"]
    assert lag == pytest.approx(truth["library_equivalent"]["time_offset"]["offset_s"],
                                rel=0.15)
    h = cal["held_out"]
    assert h["rms_after_N"] <= 0.5 * h["rms_before_N"], h
