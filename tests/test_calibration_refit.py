"""The selection loop's corrections of its own greediness, on an analytic stand-in of the
simulator (no FE; the real model's recovery is tests/test_calibration_line_truths.py's):

- a sensor effect kept first, where it mimicked another on the plain model (a channel
  low-pass standing in for a lag), is swapped for the one that fits once the other effects
  are in (:func:`orchestrator.workflows.calibration.fit.exchange_sensor`), and a right one
  is left alone;
- every kept effect refitted together from the point found
  (:func:`orchestrator.workflows.calibration.fit.final_refit`) reaches the joint optimum a
  greedy fit stopped short of, and an effect that refit shows is none is dropped
  (:func:`orchestrator.workflows.calibration.fit.refit_kept`).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from orchestrator.coupling import Kinematics
from orchestrator.coupling.effects import library
from orchestrator.scenario import load_scenario
from orchestrator.workflows.calibration.fit import (
    Kept,
    Problem,
    exchange_sensor,
    final_refit,
    fold_labels,
    make_folds,
    n_effective,
    noise_gain,
    refit_kept,
)
from orchestrator.workflows.calibration.measured import MeasuredRun
from orchestrator.workflows.calibration.simulate import SimRecord

SPAN_M, N_DROPPERS = 50.0, 8
LAG_S = 0.015


class Analytic:
    """The simulator's interface on an analytic contact force: a span term, a dropper-spacing
    term (13 Hz at 300 km/h: a channel low-pass damps it, a lag does not), a 7.3 Hz term, and
    aero uplift adding c v^2. The sensor effects act in the comparison, as in the real
    calibration."""

    def __init__(self):
        self.sc = load_scenario(None)
        self.n_runs = 0

    def run(self, speed_kmh, x_end_m, active):
        self.n_runs += 1
        kin = Kinematics(0.0, speed_kmh / 3.6, 0.5, 0.5)
        t = np.arange(0, kin.time_at(x_end_m) + 0.01, 1e-3)
        x = np.array([kin.position(s) for s in t])
        F = (145 + 30 * np.sin(2 * np.pi * x / SPAN_M) + 10 * np.sin(2 * np.pi * 7.3 * t)
             + 12 * np.sin(2 * np.pi * x / (SPAN_M / N_DROPPERS)))
        if "aero_uplift" in active:
            F = F + active["aero_uplift"]["coefficient_N_s2_m2"] * kin.speed_m_s ** 2
        if "wire_irregularity" in active:  # a height error e(x) adds k_c e(x)
            d = active["wire_irregularity"]
            F = F + 2e4 * d["amplitude_m"] * np.cos(2 * np.pi * x / d["wavelength_m"]
                                                    + d["phase_rad"])
        return SimRecord(t_s=t, x_m=x, force_N=F, head_v_m_s=np.cos(t), completed=True)


def _problem(truth: dict, seed: int = 5) -> Problem:
    """Measured runs at 250, 300 and 350 km/h: the stand-in's force with ``truth``'s
    simulated effects, the channel lagging by LAG_S, 200 Hz, 1 N of noise."""
    from orchestrator.workflows.calibration.residual import apply_time_offset

    sim, rng, runs = Analytic(), np.random.default_rng(seed), []
    for v in (250.0, 300.0, 350.0):
        rec = sim.run(v, 300.0, truth)
        F = apply_time_offset(rec.t_s, rec.force_N, LAG_S)
        t = np.arange(rec.t_s[0], rec.t_s[-1], 5e-3)
        x, F = np.interp(t, rec.t_s, rec.x_m), np.interp(t, rec.t_s, F)
        sel = (x >= 100) & (x <= 250)
        runs.append(MeasuredRun(f"v{v:g}.csv", v, 0.0, t[sel], x[sel],
                                F[sel] + rng.standard_normal(sel.sum())))
    prob = Problem(sim=sim, runs=runs)
    prob.folds = make_folds(prob.aligned({}))
    return prob


def _spec(name: str):
    return next(s for s in library(SPAN_M, N_DROPPERS) if s.name == name)


def _kept(name: str, theta) -> Kept:
    from dataclasses import fields

    spec = _spec(name)
    base = {f.name: f.default for f in fields(spec.section) if f.name not in spec.fit}
    if name == "wire_irregularity":  # fitted as cos and sin parts of the span's wavelength
        base = {"wavelength_m": SPAN_M}
    return Kept(spec=spec, theta=np.asarray(theta, float), base=base, evidence="",
                error_reduction_pct=0.0)


def _masks(prob: Problem) -> list[np.ndarray]:
    return prob.fold_masks([len(a.x_m) for a in prob.aligned({})])


def test_a_lowpass_kept_for_a_lag_is_swapped_for_the_lag_and_a_right_lag_is_left():
    truth = {"aero_uplift": {"coefficient_N_s2_m2": 0.0025}}
    prob = _problem(truth)
    specs = library(SPAN_M, N_DROPPERS)
    aero = _kept("aero_uplift", [0.0025])
    # a second-order low-pass delays by sqrt(2) tau at low frequencies: this one delays the
    # slow terms as the lag does, and damps the 12-16 Hz dropper term the lag leaves alone
    mimic = _kept("force_lowpass", [LAG_S / math.sqrt(2)])
    swap = exchange_sensor(prob, [mimic, aero], specs, _masks(prob), SPAN_M, N_DROPPERS)
    assert swap is not None
    i, spec, theta, ho, per = swap
    assert (i, spec.name) == (0, "time_offset")
    assert theta[0] == pytest.approx(LAG_S, abs=2e-4)
    assert ho < 1.2  # the 1 N noise: the swap explains the rest
    right = _kept("time_offset", [LAG_S])
    assert exchange_sensor(prob, [right, aero], specs, _masks(prob), SPAN_M,
                           N_DROPPERS) is None


def test_the_final_joint_refit_reaches_the_optimum_a_greedy_fit_stopped_short_of():
    prob = _problem({"aero_uplift": {"coefficient_N_s2_m2": 0.0025}})
    kept = [_kept("time_offset", [0.012]), _kept("aero_uplift", [0.0020])]
    r0 = prob.residual({k.spec.name: k.spec.params(k.theta, k.base) for k in kept})
    out = final_refit(prob, kept, _masks(prob))
    assert out is not None
    stack, u, _ = out
    got = stack.active(u)
    assert got["time_offset"]["offset_s"] == pytest.approx(LAG_S, abs=2e-4)
    assert got["aero_uplift"]["coefficient_N_s2_m2"] == pytest.approx(0.0025, rel=0.01)
    r1 = prob.residual(got)
    assert math.sqrt(np.mean(r1 ** 2)) < 1.2 < math.sqrt(np.mean(r0 ** 2))
    # nothing to refit without a simulated effect
    assert final_refit(prob, [replace(kept[0])], _masks(prob)) is None


def test_the_refit_drops_an_effect_that_is_none_and_reports_the_verified_rest():
    prob = _problem({"aero_uplift": {"coefficient_N_s2_m2": 0.0025}})
    spurious = _kept("wire_irregularity", [2e-4, 0.0])  # 0.2 mm the truth does not hold
    kept = [_kept("time_offset", [0.012]), _kept("aero_uplift", [0.0020]), spurious]
    masks = _masks(prob)
    n_rows = [len(a.x_m) for a in prob.aligned({})]
    common = {"labels": fold_labels(prob.runs), "n_eff": n_effective(prob.runs),
              "n_rows": n_rows, "gain_needed": noise_gain(prob.runs)}
    ho_loop = 5.0  # what the loop verified last (above the noise: the refit must beat it)
    new, ho, per, corr, rec = refit_kept(prob, kept, masks, ho_loop, [5.0] * 3, common)
    assert rec["taken"], rec
    assert rec["dropped"] == [spurious.spec.key]
    assert [k.spec.name for k in new] == ["time_offset", "aero_uplift"]
    p = {k.spec.name: k.spec.params(k.theta, k.base) for k in new}
    assert p["time_offset"]["offset_s"] == pytest.approx(LAG_S, abs=2e-4)
    assert p["aero_uplift"]["coefficient_N_s2_m2"] == pytest.approx(0.0025, rel=0.01)
    assert ho == rec["held_out_rms_after_N"] < 1.2 and len(per) == 3
    # each kept effect carries the refit's interval, and it holds the truth
    lo, hi = new[1].uncertainty["interval"]["coefficient_N_s2_m2"]
    assert lo < 0.0025 < hi
