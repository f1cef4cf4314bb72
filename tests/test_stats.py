"""Statistics, uplift and criteria against signals whose answers are known in closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest

from catenary_fe.errors import InputError
from orchestrator.results.stats import (
    EN50119_STAT_MAX_N,
    UIC799_UPLIFT_MAX_MM,
    contact_statistics,
    criteria,
    criteria_passed,
    lowpass_zero_phase,
    support_uplift,
)
from orchestrator.workflows.validation.ranges import PAPER_TABLES

FS_HZ = 1000.0  # the paper's 1 ms step
V_M_S = 305.0 / 3.6
WINDOW_M = (100.0, 400.0)  # 3rd to 8th span of 50 m spans


def constant_speed_run(duration_s: float = 6.0, x0_m: float = 0.0):
    """Time from an integer counter (t = k*H), pantograph at 305 km/h from x0."""
    t = np.arange(int(round(duration_s * FS_HZ))) / FS_HZ
    return t, x0_m + V_M_S * t


def sine_amplitude(t: np.ndarray, y: np.ndarray, f_hz: float) -> float:
    """Amplitude of the f_hz component by projection (exact over whole periods)."""
    w = 2 * np.pi * f_hz * t
    a = 2 * np.mean(y * np.sin(w))
    b = 2 * np.mean(y * np.cos(w))
    return math.hypot(a, b)


# ----------------------------------------------------------------------------- filter

def test_lowpass_passes_2hz_and_removes_60hz():
    t = np.arange(20000) / FS_HZ
    y = 145.0 + 30.0 * np.sin(2 * np.pi * 2.0 * t) + 40.0 * np.sin(2 * np.pi * 60.0 * t)
    yf = lowpass_zero_phase(y, FS_HZ, 20.0)
    # Away from the ends, where edge padding is exact enough; whole periods of both.
    mid = slice(5000, 15000)
    assert sine_amplitude(t[mid], yf[mid], 2.0) == pytest.approx(30.0, rel=0.01)
    assert sine_amplitude(t[mid], yf[mid], 60.0) < 0.01 * 40.0
    assert np.mean(yf[mid]) == pytest.approx(145.0, rel=1e-6)


def test_lowpass_gain_at_cutoff_is_one_half():
    # Forward-backward Butterworth: |H(fc)|^2 = 1/2, so -6 dB at the cut-off.
    t = np.arange(20000) / FS_HZ
    y = np.sin(2 * np.pi * 20.0 * t)
    yf = lowpass_zero_phase(y, FS_HZ, 20.0)
    assert sine_amplitude(t[5000:15000], yf[5000:15000], 20.0) == pytest.approx(0.5, rel=1e-3)


def test_lowpass_is_zero_phase():
    # A 5 Hz sine comes out without delay (gain 1 - 1.5e-5 there). A one-way 4th-order
    # filter would delay it by ~20 ms, an error of ~half the amplitude.
    t = np.arange(4000) / FS_HZ
    y = np.sin(2 * np.pi * 5.0 * t)
    yf = lowpass_zero_phase(y, FS_HZ, 20.0)
    mid = slice(1000, 3000)
    np.testing.assert_allclose(yf[mid], y[mid], rtol=0, atol=1e-3)


@pytest.mark.parametrize("cutoff", [0.0, 500.0, 800.0])
def test_lowpass_off_or_above_nyquist_returns_unchanged_copy(cutoff):
    y = np.random.default_rng(1).normal(size=500)
    out = lowpass_zero_phase(y, FS_HZ, cutoff)
    assert np.array_equal(out, y)
    out[0] += 1.0
    assert out[0] != y[0], "must be a copy, not the caller's array"


def test_lowpass_rejects_bad_input():
    with pytest.raises(InputError, match="cut-off"):
        lowpass_zero_phase(np.zeros(100), FS_HZ, -1.0)
    with pytest.raises(InputError, match="samples"):
        lowpass_zero_phase(np.zeros(10), FS_HZ, 20.0)


# ----------------------------------------------------------------------------- statistics

def test_sine_statistics_closed_form():
    t, x = constant_speed_run()
    mean, amp, f = 145.0, 40.0, 2.0
    force = mean + amp * np.sin(2 * np.pi * f * t)
    s = contact_statistics(t, x, force, WINDOW_M, lowpass_hz=20.0)
    # The window holds a fraction of a period at each end; allow for it.
    assert s["mean_N"] == pytest.approx(mean, abs=0.5)
    assert s["std_N"] == pytest.approx(amp / math.sqrt(2), rel=0.01)
    assert s["stat_max_N"] == pytest.approx(s["mean_N"] + 3 * s["std_N"], rel=1e-12)
    assert s["stat_min_N"] == pytest.approx(s["mean_N"] - 3 * s["std_N"], rel=1e-12)
    assert s["max_N"] == pytest.approx(mean + amp, rel=1e-3)
    assert s["min_N"] == pytest.approx(mean - amp, rel=1e-3)
    assert s["loss_of_contact_pct"] == 0.0
    assert s["unfiltered"]["std_N"] == pytest.approx(amp / math.sqrt(2), rel=0.01)


def test_sine_whole_periods_std_is_exact():
    # A window of exactly 3 periods (at 1 m/s, 1 Hz): the discrete identity is exact.
    t = np.arange(10000) / FS_HZ
    x = t.copy()
    amp = 25.0
    force = 145.0 + amp * np.sin(2 * np.pi * t)
    s = contact_statistics(t, x, force, (2.0, 5.0 - 0.5 / FS_HZ), lowpass_hz=0.0)
    assert s["n_samples"] == 3000
    assert s["std_N"] == pytest.approx(amp / math.sqrt(2), rel=1e-9)
    assert s["mean_N"] == pytest.approx(145.0, rel=1e-12)


def test_constant_force():
    t, x = constant_speed_run()
    s = contact_statistics(t, x, np.full_like(t, 145.0), WINDOW_M, lowpass_hz=20.0)
    assert s["mean_N"] == pytest.approx(145.0, rel=1e-9)
    assert s["std_N"] == pytest.approx(0.0, abs=1e-9)
    assert s["stat_max_N"] == pytest.approx(145.0, rel=1e-9)
    assert s["stat_min_N"] == pytest.approx(145.0, rel=1e-9)
    assert s["loss_of_contact_pct"] == 0.0


def test_window_selects_by_position():
    # Force equal to the position: uniform over the window at constant speed, so
    # mean = (x0 + x1) / 2 and std = (x1 - x0) / sqrt(12). Outside it, wild values that
    # would show if they leaked in.
    t, x = constant_speed_run()
    force = np.where((x >= WINDOW_M[0]) & (x <= WINDOW_M[1]), x, 1e4)
    s = contact_statistics(t, x, force, WINDOW_M, lowpass_hz=0.0)
    x0, x1 = WINDOW_M
    assert s["mean_N"] == pytest.approx((x0 + x1) / 2, rel=1e-3)
    assert s["std_N"] == pytest.approx((x1 - x0) / math.sqrt(12), rel=1e-3)
    assert x0 <= s["min_N"] and s["max_N"] <= x1
    expected_n = (x1 - x0) / (V_M_S / FS_HZ)
    assert abs(s["n_samples"] - expected_n) <= 1


def test_statistics_are_time_weighted_under_a_speed_ramp():
    # Uniform acceleration a: x = a t^2 / 2. With force = t, the mean over the window is the
    # mean time inside it, (t_a + t_b) / 2 with t = sqrt(2 x / a), not a distance average.
    a = 20.0
    t = np.arange(8000) / FS_HZ
    x = 0.5 * a * t**2
    s = contact_statistics(t, x, t.copy(), WINDOW_M, lowpass_hz=0.0)
    ta, tb = (math.sqrt(2 * xw / a) for xw in WINDOW_M)
    assert s["mean_N"] == pytest.approx((ta + tb) / 2, abs=1e-3)
    assert s["n_samples"] == pytest.approx((tb - ta) * FS_HZ, abs=1)


def test_loss_of_contact_from_unfiltered_force():
    # 145 N with a 200 N chatter: the raw force is <= 0 for a known share of each period,
    # (pi - 2 asin(m/A)) / (2 pi), while the 20 Hz filtered force never is. 61.8 Hz, not
    # 60: at 1 kHz a 60 Hz sine repeats every 50 samples, so the count could only move in
    # steps of 2 %; an incommensurate frequency spreads the sample phases evenly.
    t, x = constant_speed_run()
    m, amp = 145.0, 200.0
    force = m + amp * np.sin(2 * np.pi * 61.8 * t)
    s = contact_statistics(t, x, force, WINDOW_M, lowpass_hz=20.0)
    share = (math.pi - 2 * math.asin(m / amp)) / (2 * math.pi)
    assert s["loss_of_contact_pct"] == pytest.approx(100 * share, abs=0.2)
    assert s["unfiltered"]["loss_of_contact_pct"] == s["loss_of_contact_pct"]
    assert s["min_N"] > 0.0 > s["unfiltered"]["min_N"]
    assert s["std_N"] < 0.01 * s["unfiltered"]["std_N"]


def test_filter_runs_over_whole_signal_before_windowing():
    t, x = constant_speed_run()
    rng = np.random.default_rng(7)
    force = 145.0 + 30 * np.sin(2 * np.pi * 1.7 * t) + rng.normal(0, 20, t.size)
    s = contact_statistics(t, x, force, WINDOW_M, lowpass_hz=20.0)
    win = (x >= WINDOW_M[0]) & (x <= WINDOW_M[1])
    whole_first = lowpass_zero_phase(force, FS_HZ, 20.0)[win]
    window_first = lowpass_zero_phase(force[win], FS_HZ, 20.0)
    assert s["max_N"] == whole_first.max()
    assert s["std_N"] == pytest.approx(np.std(whole_first), rel=1e-12)
    # The two orders really differ (edge transients), so the assertion above means something.
    assert not np.allclose(whole_first, window_first, rtol=0, atol=1e-6)


def test_empty_window_is_an_input_error():
    t, x = constant_speed_run(duration_s=1.0)
    with pytest.raises(InputError, match="no sample in the evaluation window"):
        contact_statistics(t, x, np.full_like(t, 145.0), WINDOW_M, lowpass_hz=20.0)


def test_non_uniform_time_is_an_input_error():
    t, x = constant_speed_run()
    t[100] += 0.3e-3
    with pytest.raises(InputError, match="uniform"):
        contact_statistics(t, x, np.full_like(t, 145.0), WINDOW_M, lowpass_hz=20.0)


# ----------------------------------------------------------------------------- uplift

def test_support_uplift_picks_supports_in_window_and_their_peaks():
    t, x = constant_speed_run(duration_s=7.0, x0_m=-40.0)
    supports = np.arange(0.0, 501.0, 50.0)
    amp_mm = 40.0 + 0.1 * supports  # distinct so a mix-up between supports shows
    lag_m = 2.0  # the arm peaks just after the pantograph passes it
    bump = np.exp(-(((x[:, None] - supports[None, :] - lag_m) / 5.0) ** 2))
    uplift_m = 1e-3 * amp_mm[None, :] * bump
    # A huge value at the window's first support while the pantograph is still before the
    # window (presag / settling): must not count.
    uplift_m[:50, 2] = 1.0
    # Stop the record just after the last window support, so its peak lies past x1.
    stop = np.searchsorted(x, WINDOW_M[1] + 10.0)
    r = support_uplift(t[:stop], x[:stop], uplift_m[:stop], supports, WINDOW_M)
    xs = [p["x_m"] for p in r["per_support"]]
    assert xs == [100.0, 150.0, 200.0, 250.0, 300.0, 350.0, 400.0]
    inside = (supports >= 100) & (supports <= 400)
    for p, a in zip(r["per_support"], amp_mm[inside]):
        assert p["max_uplift_mm"] == pytest.approx(a, rel=1e-3)
        assert p["pantograph_x_at_max_m"] == pytest.approx(p["x_m"] + lag_m, abs=0.1)
    assert r["uplift_support_max_mm"] == pytest.approx(amp_mm[inside].max(), rel=1e-3)


def test_support_uplift_without_support_in_window():
    t, x = constant_speed_run()
    with pytest.raises(InputError, match="no support"):
        support_uplift(t, x, np.zeros((t.size, 2)), np.array([0.0, 500.0]), WINDOW_M)


# ----------------------------------------------------------------------------- criteria

def _stats(mean, std):
    """The statistics of a run from its mean and std: the statistical max/min recomputed as
    mean +- 3 std (docs/references/paper.md notes the printed 59.1 N is not)."""
    return {"mean_N": mean, "std_N": std, "stat_max_N": mean + 3 * std,
            "stat_min_N": mean - 3 * std}


def test_criteria_on_the_paper_runs():
    verdicts = {}
    for v, (_, ref) in PAPER_TABLES.items():  # Tables 8 and 9: the largest arm's uplift
        recs = criteria(_stats(ref["mean_N"], ref["std_N"]), max(ref["uplift_mm"]), v)
        assert [r["standard"] for r in recs] == ["EN 50119"] * 3 + ["UIC 799 OR"]
        assert all(set(r) >= {"name", "standard", "value", "limit", "unit", "passed"}
                   for r in recs)
        verdicts[v] = [r["passed"] for r in recs]
    # The paper's conclusion: 305 km/h meets everything; 370 and 430 km/h fail both
    # statistical limits and the uplift limit, while the mean stays below 200 N.
    assert verdicts[305.0] == [True, True, True, True]
    assert verdicts[370.0] == [True, False, False, False]
    assert verdicts[430.0] == [True, False, False, False]


def test_criteria_limits_are_strict_and_nan_fails():
    recs = criteria(_stats(150.0, (EN50119_STAT_MAX_N - 150.0) / 3), UIC799_UPLIFT_MAX_MM,
                    300.0)
    by = {r["name"]: r for r in recs}
    assert by["statistical maximum (mean + 3 sigma)"]["passed"] is False
    assert by["uplift at the registration arm"]["passed"] is False
    recs = criteria(_stats(float("nan"), 10.0), float("nan"), 300.0)
    assert [r["passed"] for r in recs] == [False] * 4
    assert not criteria_passed(recs)


def test_criteria_at_200_kmh_and_below_skip_the_mean_limit_only():
    recs = criteria(_stats(210.0, 20.0), 50.0, 160.0)
    mean_rec = recs[0]
    assert mean_rec["passed"] is None and "200 km/h" in mean_rec["note"]
    assert [r["passed"] for r in recs[1:]] == [True, True, True]
    assert criteria_passed(recs)
    # The same force above 200 km/h fails on the mean.
    assert not criteria_passed(criteria(_stats(210.0, 20.0), 50.0, 250.0))
