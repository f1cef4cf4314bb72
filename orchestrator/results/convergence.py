"""Time-step convergence of a run's statistics: rerun at half the step, compare.

The catenary's trapezoidal rule is second order, so for a smooth response halving the step
cuts the error by four and the change between the two runs is about three times the finer
run's remaining error. Near loss of contact the statistics can be steep in the catenary's
wave speeds (docs/results.md, time-step study): the rule's period error, ``(omega*dt)^2/12``,
then shifts them like a small change of running speed, and the change on halving is the only
honest measure of what the step costs. ``pcsim run --check-convergence`` reports it; the
sweeps use the same two functions.

A statistic is judged converged when its change is within ``tolerance_pct`` per cent of a
scale: its own fine value for the mean, the std, the maxima and the uplift; the fine run's
mean force for the minima (which may sit near zero, where a percentage of themselves means
nothing); and an absolute ``loss_tolerance_pct`` percentage points for the loss of contact.
"""

from __future__ import annotations

import math
from typing import Any

from orchestrator.results.stats import QUANTITIES, STAT_KEYS
from orchestrator.scenario import Scenario, apply_overrides

__all__ = ["halved_step", "compare_statistics", "STATISTICS", "DEFAULT_TOLERANCE_PCT",
           "DEFAULT_LOSS_TOLERANCE_PCT"]

# statistic -> (unit, scale): "self" = its own fine value, "mean" = the fine mean force,
# "absolute" = the loss tolerance in percentage points
_SCALES = {"stat_min_N": "mean", "min_N": "mean", "loss_of_contact_pct": "absolute"}
STATISTICS: dict[str, tuple[str, str]] = {k: (QUANTITIES[k][1], _SCALES.get(k, "self"))
                                          for k in STAT_KEYS}
DEFAULT_TOLERANCE_PCT = 2.0
DEFAULT_LOSS_TOLERANCE_PCT = 0.5


def halved_step(sc: Scenario) -> Scenario:
    """``sc`` with the catenary time step and the macro step both halved (their ratio, so
    the coupling scheme's sub-steps, stays the same); checked like a file."""
    sim = sc.simulation
    return apply_overrides(sc, {"simulation.time_step_s": sim.time_step_s / 2,
                                "simulation.macro_step_s": sim.macro_step_s / 2},
                           origin="halved step:")


def _finite(v) -> float | None:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    return float(v) if math.isfinite(v) else None


def compare_statistics(coarse: dict[str, Any], fine: dict[str, Any], *,
                       tolerance_pct: float = DEFAULT_TOLERANCE_PCT,
                       loss_tolerance_pct: float = DEFAULT_LOSS_TOLERANCE_PCT
                       ) -> dict[str, Any]:
    """Each statistic of two run summaries (``coarse`` at a step, ``fine`` at half of it).

    Returns ``{"statistics": {name: {coarse, fine, unit, change, change_pct, tolerance,
    converged}}, "converged", "not_converged", "tolerance_pct", "loss_tolerance_pct",
    "time_step_s": [coarse, fine], "macro_step_s": [coarse, fine]}``. ``change`` is
    fine - coarse in the statistic's unit, ``change_pct`` relative to the fine value (None
    when that is 0), ``tolerance`` the allowed |change| in the same unit. A statistic
    missing from either summary (a run that stopped before the window's end) has
    ``converged: None``, and the overall verdict is then None too: it cannot be judged.
    Every value is finite or None, so the result is valid JSON.
    """
    mean_fine = _finite(fine.get("mean_N"))
    stats: dict[str, dict[str, Any]] = {}
    for name, (unit, scale) in STATISTICS.items():
        c, f = _finite(coarse.get(name)), _finite(fine.get(name))
        row: dict[str, Any] = {"coarse": c, "fine": f, "unit": unit, "change": None,
                               "change_pct": None, "tolerance": None, "converged": None}
        if scale == "absolute":
            tol = loss_tolerance_pct
        elif scale == "mean":
            tol = None if mean_fine is None else tolerance_pct / 100 * abs(mean_fine)
        else:
            tol = None if f is None else tolerance_pct / 100 * abs(f)
        row["tolerance"] = tol
        if c is not None and f is not None:
            row["change"] = f - c
            row["change_pct"] = 100 * (f - c) / abs(f) if f != 0 else None
            if tol is not None:
                row["converged"] = bool(abs(f - c) <= tol)
        stats[name] = row
    verdicts = [r["converged"] for r in stats.values()]
    overall = None if any(v is None for v in verdicts) else all(verdicts)
    return {"statistics": stats, "converged": overall,
            "not_converged": [k for k, r in stats.items() if r["converged"] is False],
            "tolerance_pct": tolerance_pct, "loss_tolerance_pct": loss_tolerance_pct,
            "time_step_s": [_finite(coarse.get("time_step_s")),
                            _finite(fine.get("time_step_s"))],
            "macro_step_s": [_finite(coarse.get("macro_step_s")),
                             _finite(fine.get("macro_step_s"))]}


def compare_per_pantograph(coarse: dict, fine: dict, compare=None) -> dict:
    """``compare`` (default :func:`compare_statistics`) per pantograph of two
    several-pantograph summaries, matched by name; a pantograph missing from, or not reached
    in, either run cannot be judged (None), nor then can the run."""
    compare = compare or compare_statistics
    shared = ("uplift_support_max_mm", "time_step_s", "macro_step_s")

    def flat(s: dict, name: str) -> dict:
        p = next((q for q in s.get("pantographs", []) if q["name"] == name), {})
        return {**p, **{k: s[k] for k in shared if k in s}}

    per = []
    for p in coarse["pantographs"]:
        c = compare(flat(coarse, p["name"]), flat(fine, p["name"]))
        per.append({"name": p["name"], **c})
    verdicts = [c["converged"] for c in per]
    first = per[0]
    return {"pantographs": per,
            "converged": None if any(v is None for v in verdicts) else all(verdicts),
            "not_converged": [f"{c['name']}: {k}" for c in per for k in c["not_converged"]],
            **{k: first[k] for k in ("tolerance_pct", "loss_tolerance_pct", "time_step_s",
                                     "macro_step_s")}}


def compare_runs(coarse: dict, fine: dict) -> dict:
    """Two run summaries compared (:func:`compare_statistics`), per pantograph when the run
    has several (``"pantographs"`` in the summary)."""
    if "pantographs" in coarse:
        return compare_per_pantograph(coarse, fine)
    return compare_statistics(coarse, fine)
