"""Recovery of a sensor effect in a form the library lacks: `pcsim calibrate` on a position
channel that drifts (odometry), not by a pure scale.

The truth (`pcsim synth-measurement --effect odometry:...`, otherwise as
tests/test_calibration_recovery.py: 5 spans, 0.25 m, 100-200 m, 2 N noise, two speeds)
records ``x + s*x + q*(x - 150 m)**2``, a quadratic drift the library's
``x*(1 + scale_error) + offset_m`` lacks. The plain form's equivalent is the drift's
least-squares line over the record (truth.json ``library_equivalent``: the slope s, the
intercept ``q*L**2/12``). The effect must be named, its scale and its position shift at the
record's middle recovered within 15 %, the held-out RMS halved, and no line effect kept (a
sensor effect is not the line's).
"""

from __future__ import annotations

import time

import pytest

from tests.test_calibration_recovery import LINE, SENSOR, SPEEDS, _cli_json, _gate, recovery

LINE_EFFECTS = {"tension", "wire_mass", "dropper_pattern", "dropper_defect", "support_height",
                "support_stiffness", "dropper_lengths"}


@recovery
def test_odometry_drift_that_is_not_a_pure_scale_is_named_and_recovered(tmp_path):
    _gate("odometry")  # PCSIM_RECOVERY=all only
    d = tmp_path / "odometry"
    t0 = time.perf_counter()
    code, truth, err = _cli_json(
        "synth-measurement", *LINE, "--speeds", *SPEEDS, *SENSOR, "--seed", 13,
        "--effect", "odometry:scale_error=0.004,curvature_per_m=1e-4", "--out", d, "--json")
    assert code == 0, err
    eq = truth["library_equivalent"]["odometry"]
    code, cal, err = _cli_json("calibrate", d, "--out", tmp_path / "cal", "--json")
    assert code == 0, err
    names = [e["name"] for e in cal["effects"]]
    assert names and names[0] == "odometry", names
    assert not LINE_EFFECTS & set(names), names
    p = cal["effects"][0]["parameters"]
    assert p["scale_error"] == pytest.approx(eq["scale_error"], rel=0.15), (p, eq)
    x_c = 150.0  # the record's middle (SENSOR: --record 100 200)
    shift = p["scale_error"] * x_c + p["offset_m"]
    assert shift == pytest.approx(eq["scale_error"] * x_c + eq["offset_m"], rel=0.15), (p, eq)
    h = cal["held_out"]
    assert h["rms_after_N"] <= 0.5 * h["rms_before_N"], h
    print(f"\nodometry recovery: {cal['simulations']} simulations, calibrate "
          f"{cal['wall_s']:.0f} s, test {time.perf_counter() - t0:.0f} s")
