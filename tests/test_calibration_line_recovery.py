"""Recovery of a line effect: `pcsim calibrate` on a truth whose wires carry other tensions.

The truth is `pcsim synth-measurement` with both tensions changed in its own FE model
(``--truth-set``, on its mesh twice as fine), the model scenario at the design tensions; the
rest as tests/test_calibration_recovery.py (5 spans, 0.25 m, 100-200 m, 2 N noise, two
speeds). The tension effect must be named, its factors recovered within 15 % of their
distance from 1 (the no-effect value), the held-out RMS halved, and no pantograph effect
(head_mode) kept: a line effect is not the pantograph's. The truth's droppers are cut for its
own tensions, the library's tension keeps the design's: the difference is a dropper-length
pattern repeated in every span, which the calibration may add after the tension.

Slow (not gated: it runs with PCSIM_RECOVERY=quick): 264 simulations, 120 lines built,
calibrate 581 s on the loaded 2-core machine (docs/calibration.md).
"""

from __future__ import annotations

import time

import pytest

from tests.test_calibration_recovery import LINE, SENSOR, SPEEDS, _cli_json, recovery

CONTACT_N, MESSENGER_N = 20000.0, 14000.0  # the paper's design tensions (scenarios/paper.toml)


@recovery
def test_tension_error_on_both_wires_is_named_recovered_and_not_the_pantographs(tmp_path):
    f_c, f_m = 0.92, 1.05
    d = tmp_path / "tension"
    t0 = time.perf_counter()
    code, truth, err = _cli_json(
        "synth-measurement", *LINE, "--speeds", *SPEEDS, *SENSOR, "--seed", 11,
        "--truth-set", f"catenary.contact_wire.tension_N={f_c * CONTACT_N:g}",
        "--truth-set", f"catenary.messenger.tension_N={f_m * MESSENGER_N:g}",
        "--out", d, "--json")
    assert code == 0, err
    code, cal, err = _cli_json("calibrate", d, "--out", tmp_path / "cal", "--json")
    assert code == 0, err
    names = [e["name"] for e in cal["effects"]]
    assert names and names[0] == "tension", names
    assert "head_mode" not in names, names
    p = cal["effects"][0]["parameters"]
    assert p["contact_factor"] - 1 == pytest.approx(f_c - 1, rel=0.15), p
    assert p["messenger_factor"] - 1 == pytest.approx(f_m - 1, rel=0.15), p
    h = cal["held_out"]
    assert h["rms_after_N"] <= 0.5 * h["rms_before_N"], h
    print(f"\ntension recovery: {cal['simulations']} simulations, {cal['lines_built']} lines "
          f"built, calibrate {cal['wall_s']:.0f} s, test {time.perf_counter() - t0:.0f} s")
