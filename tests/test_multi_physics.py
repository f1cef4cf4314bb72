"""Two pantographs on the paper's line: the leading one as alone until the
trailing one's waves can reach it, the trailing one on a disturbed wire, and a trailing one
far enough behind that the leading one's waves have died out.

The runs are the monolithic reference (the 3-DOF pantographs solved inside the catenary's
step, no coupling error); tests/test_multi_cosim.py shows every co-simulation scheme
agrees with it for two pantographs as it does for one. 0.25 m elements keep them cheap.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import butter, lfilter

from catenary_fe.wave import uic_wave_speed  # noqa: F401 (the UIC speed, for comparison)
from orchestrator.coupling import prepare, run_monolithic
from orchestrator.results.stats import contact_statistics
from orchestrator.scenario import apply_overrides, load_scenario

OFFSET_M = 200.0
LINE = {"catenary.element_length_m": 0.25, "catenary.n_spans": 17,  # the least for 200 m
        "simulation.eval_first_span": 7, "simulation.eval_last_span": 12}


def two(offset_m, **over):
    return apply_overrides(load_scenario(), {**over, "pantographs": [
        {"name": "leading", "offset_m": 0.0}, {"name": "trailing", "offset_m": offset_m}]})


def stats(r, setup, i=None):
    if i is None:
        return contact_statistics(r.col("t_s"), r.col("x_m"), r.col("contact_force_N"),
                                  setup.window_m, 20.0)
    return contact_statistics(r.col("t_s"), r.pcol(i, "x_m"), r.pcol(i, "contact_force_N"),
                              setup.window_m, 20.0)


def wire_speeds(sc):
    """sqrt(T/rho) of each wire (m/s): the speed of the long waves along it."""
    cat = sc.catenary
    return [math.sqrt(w.tension_N / w.mass_per_length_kg_m)
            for w in (cat.messenger, cat.contact_wire)]


def arrival_time_s(sc, offset_m, c_m_s):
    """First time a wave front at speed c leaving the trailing pantograph when the train
    starts (t = settle_s; at standstill both are static) can catch the leading one, which
    runs offset_m ahead on the same kinematics: c (t - settle) = offset + s(t), s the
    distance run. During the ramp s = V tau^2 / (2 R): no solution while c^2 < 2 V offset/R
    (the case here); at full speed s = V (tau - R/2), so tau = (offset - V R/2)/(c - V)."""
    sim = sc.simulation
    V, R = sim.speed_kmh / 3.6, sim.ramp_s
    assert c_m_s**2 < 2 * V * offset_m / R  # no catch during the ramp
    return sim.settle_s + (offset_m - V * R / 2) / (c_m_s - V)


@pytest.fixture(scope="module")
def pair():
    sc2 = two(OFFSET_M, **LINE)
    s2 = prepare(sc2)
    r2 = run_monolithic(s2)
    # the leading pantograph alone: the same line, starting where it starts in the pair
    sc1 = apply_overrides(load_scenario(), {**LINE,
                                            "simulation.start_position_m": OFFSET_M})
    s1 = prepare(sc1)
    r1 = run_monolithic(s1)
    return sc2, s2, r2, s1, r1


@pytest.mark.slow
def test_leading_as_alone_until_the_trailing_waves_arrive(pair):
    """The leading pantograph's force against its one-pantograph run, sample by sample, in
    the band of the statistics (causal 4th-order 20 Hz Butterworth: causal, so no
    difference moves earlier). Arrival from the faster wire, the messenger (152 m/s at
    14 kN, 0.605 kg/m; the contact wire 122 m/s): t = 0.5 + (200 - 84.7 * 0.25)/(152.1 -
    84.7) = 3.15 s. Before it the difference is only the bending waves, faster than
    sqrt(T/rho) at short wavelengths, that the filter attenuates: measured 0.088 N, under
    0.1 N (0.25 % of the 41 N std). After it the trailing one's waves change the leading
    one's force: measured 1.3 N by the end. Unfiltered, the two agree to 1e-8 N during the
    standstill (the trailing one's static force 200 m away moves the leading head's static
    position by 1e-10 m)."""
    sc2, s2, r2, s1, r1 = pair
    assert np.array_equal(r2.pcol(0, "x_m")[:len(r1.data)], r1.col("x_m"))
    n = len(r1.data)
    t = r1.col("t_s")
    dF = r2.pcol(0, "contact_force_N")[:n] - r1.col("contact_force_N")
    still = t < sc2.simulation.settle_s
    assert np.max(np.abs(dF[still])) < 1e-8
    b, a = butter(4, 20.0, fs=1.0 / sc2.simulation.macro_step_s)
    dFf = np.abs(lfilter(b, a, dF))
    t_arr = arrival_time_s(sc2, OFFSET_M, max(wire_speeds(sc2)))
    before, after = dFf[t < t_arr], dFf[t >= t_arr]
    print(f"arrival {t_arr:.3f} s; filtered |dF| before {before.max():.4f} N, "
          f"after {after.max():.3f} N")
    assert t_arr == pytest.approx(3.15, abs=0.01)
    assert before.max() < 0.1
    assert after.max() > 5 * before.max()


@pytest.mark.slow
def test_trailing_std_above_leading_at_305(pair):
    sc2, s2, r2, s1, r1 = pair
    lead, trail = stats(r2, s2, 0), stats(r2, s2, 1)
    print(f"std leading {lead['std_N']:.2f} N, trailing {trail['std_N']:.2f} N")
    assert trail["std_N"] > 1.1 * lead["std_N"]
    # both crossed the whole window, and carry the static force on average
    for st in (lead, trail):
        assert st["mean_N"] == pytest.approx(145.0, rel=0.02)


ALPHA = 4.0  # 1/s, mass-proportional damping of both wires in the far-behind test
FAR_M = 400.0
FAR = {"catenary.element_length_m": 0.25, "catenary.n_spans": 20,
       "catenary.messenger.damping_mass_1_s": ALPHA,
       "catenary.contact_wire.damping_mass_1_s": ALPHA,
       "simulation.eval_first_span": 10, "simulation.eval_last_span": 11}


@pytest.mark.slow
def test_trailing_far_behind_as_alone():
    """A trailing pantograph far enough behind that the leading one's waves have died out
    gives the one-pantograph statistics. The paper's damping (0.05 and 0.01 1/s) keeps
    waves for 2/alpha = 40-200 s, 3-17 km at 305 km/h: beyond any line. So both wires get
    alpha = 4 1/s here: every mode's amplitude decays as exp(-alpha t / 2), a decay time of
    0.5 s, and 400 m behind the trailing one arrives 4.7 s = 9.4 decay times after the
    leading one passed. Measured in the one-pantograph run: the uplift at the support at
    100 m, 4.7 s after its peak, is a fraction r of that peak (printed; under 1e-3). The
    trailing pantograph's force then differs from the lone one's by about r times its own
    variation: its mean and std must agree within 3 r of the lone one's std (plus 1e-6 N;
    measured: 8.6e-4, std 33.674 against 33.743 N, within the 0.087 N bound)."""
    sc1 = apply_overrides(load_scenario(), FAR)
    s1 = prepare(sc1)
    r1 = run_monolithic(s1)
    t = r1.col("t_s")
    up = r1.uplift_mm[:, 2]  # the support at 100 m
    k_peak = int(np.argmax(np.abs(up)))
    dt_behind = FAR_M / (sc1.simulation.speed_kmh / 3.6)
    late = np.abs(t - (t[k_peak] + dt_behind)) < 0.25
    assert late.any()
    r = float(np.max(np.abs(up[late])) / np.abs(up[k_peak]))
    sc2 = two(FAR_M, **FAR)
    s2 = prepare(sc2)
    r2 = run_monolithic(s2)
    alone, trail, lead = stats(r1, s1), stats(r2, s2, 1), stats(r2, s2, 0)
    tol = 3 * r * alone["std_N"] + 1e-6
    print(f"residual ratio r = {r:.2e} ({dt_behind:.2f} s behind); std alone "
          f"{alone['std_N']:.4f} N, trailing {trail['std_N']:.4f} N, leading "
          f"{lead['std_N']:.4f} N; tolerance {tol:.2e} N")
    assert r < 1e-3
    # mean and std within tol; mean +- 3 std within 4 tol; the unfiltered extremes within
    # 3 r of the lone force's range
    tols = {"mean_N": tol, "std_N": tol, "stat_max_N": 4 * tol, "stat_min_N": 4 * tol,
            "max_N": 3 * r * (alone["max_N"] - alone["min_N"]) + 1e-6}
    tols["min_N"] = tols["max_N"]
    for key, tk in tols.items():
        print(f"  {key}: alone {alone[key]:.4f}, trailing {trail[key]:.4f}, bound {tk:.3g}")
        assert abs(trail[key] - alone[key]) <= tk, (key, trail[key], alone[key])
