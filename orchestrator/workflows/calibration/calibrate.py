"""The calibration end to end: measured folder -> simulations -> fit -> output folder."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Callable

import numpy as np

from catenary_fe.errors import InputError
from orchestrator.coupling.effects import effects_section, is_on
from orchestrator.scenario import Scenario
from orchestrator.workflows.calibration.fit import calibrate_series
from orchestrator.workflows.calibration.measured import MeasuredData
from orchestrator.workflows.calibration.parallel import ParallelRunner
from orchestrator.workflows.calibration.report import finite, write_outputs, write_scenario_out
from orchestrator.workflows.calibration.separability import statistics_run
from orchestrator.workflows.calibration.simulate import Simulator, check_covered


def calibrate(data: MeasuredData, sc: Scenario, fmu_path: Path, out_dir: Path,
              say: Callable[[str], None] = lambda m: None, workers: int | None = None,
              scheduler: str | None = None, worker_wait_s: float | None = None) -> dict:
    """Calibrate ``sc`` against ``data``; writes ``out_dir`` and returns calibration.json's
    content.

    ``workers`` (>= 1) screens and fits each round's candidates on a local Dask cluster of
    that many process workers, ``scheduler`` on an existing cluster
    (:class:`orchestrator.workflows.calibration.parallel.ParallelRunner`); by default (None
    or 0) one after another in this process. The results are the same. ``worker_wait_s``:
    how long a cluster without a worker is waited for (``--worker-wait``)."""
    from orchestrator.scenario import one_pantograph

    one_pantograph(sc, "pcsim calibrate")  # one measured pantograph, one set of effects
    t0 = time.perf_counter()
    sim = Simulator(sc, fmu_path)
    try:
        return _calibrate(data, sc, sim, out_dir, say, workers, scheduler, t0,
                          worker_wait_s)
    finally:
        sim.close()  # the FMUs it kept loaded


def _calibrate(data: MeasuredData, sc: Scenario, sim: Simulator, out_dir: Path, say,
               workers: int | None, scheduler: str | None, t0: float,
               worker_wait_s: float | None = None) -> dict:
    series = data.series
    for r in series:
        check_covered(sim, float(np.max(r.x_m)), f"{data.folder / r.label}")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"--out {out_dir}: cannot create the folder ({exc.strerror})") from None
    parallel = bool(series) and (scheduler is not None or bool(workers))
    if parallel:
        with ParallelRunner(workers=workers, scheduler=scheduler,
                            worker_wait_s=worker_wait_s) as runner:
            say(f"candidates on {scheduler or f'{workers} local Dask workers'}")
            fit = calibrate_series(sim, series, say, runner)
    else:
        fit = calibrate_series(sim, series, say) if series else None
    active = fit["active"] if fit else {}
    effects = []
    if fit:
        for k in fit["kept"]:
            u = k.uncertainty
            effects.append({"name": k.spec.name, "parameters": k.spec.params(k.theta, k.base),
                            "interval": u.get("interval"), "at_bound": u.get("at_bound"),
                            "interval_jacobian": u.get("interval_jacobian"),
                            "interval_bootstrap": u.get("interval_bootstrap"),
                            **({"interval_note": u["interval_note"]}
                               if u.get("interval_note") else {}),
                            "evidence": k.evidence,
                            "error_reduction_pct": k.error_reduction_pct})
    stats_runs = [statistics_run(sim, r, len({q.speed_kmh for q in data.runs}), active)
                  for r in data.runs if not r.is_series]
    if stats_runs and not series:
        say("statistics only: no fit (see the separability notes)")
    runs_out, mean_rows = [], []
    if fit:
        for r, b, a, ab, aa in zip(series, fit["errors_before"], fit["errors_after"],
                                   fit["aligned_before"], fit["aligned_after"]):
            runs_out.append({"file": r.label, "speed_kmh": r.speed_kmh, "before": b,
                             "after": a})
            mean_rows.append({"speed_kmh": r.speed_kmh,
                              "measured_mean_N": float(np.mean(ab.measured_N)),
                              "before_mean_N": float(np.mean(ab.model_N)),
                              "after_mean_N": float(np.mean(aa.model_N))})
    for s in stats_runs:
        before = statistics_run(sim, _run_of(data, s), 1, {}) if active else s
        runs_out.append({"file": s["file"], "speed_kmh": s["speed_kmh"],
                         "before": before["errors"], "after": s["errors"]})
        mean_rows.append({"speed_kmh": s["speed_kmh"],
                          "measured_mean_N": s["measured"]["mean_N"],
                          "before_mean_N": before["model"]["mean_N"],
                          "after_mean_N": s["model"]["mean_N"]})
    on = {k: v for k, v in active.items() if is_on(k, v)}
    if fit and fit["sampling_jitter"]["found"]:  # stated, though it changes no force
        on["sampling_jitter"] = {"rms_s": fit["sampling_jitter"]["rms_s"]}
    scen_out = write_scenario_out(out_dir / "scenario_out.toml", sc, effects_section(on))
    result = {
        "effects": effects,
        "error_before": {"rms_N": fit["rms_before_N"] if fit else None},
        "error_after": {"rms_N": fit["rms_after_N"] if fit else None},
        "held_out": {"rms_before_N": fit["held_out_before_N"] if fit else None,
                     "rms_after_N": fit["held_out_after_N"] if fit else None,
                     "folds": fit["folds"] if fit else "none (no time series)",
                     "per_fold_after_N": dict(zip(fit["fold_labels"],
                                                  fit["held_out_folds_after_N"]))
                     if fit else {}},
        "noise_floor_N": fit["unexplained"]["noise_floor_N"] if fit else None,
        "unexplained_rms_N": fit["unexplained"]["unexplained_rms_N"] if fit else None,
        "unexplained_signature": ({**fit["unexplained"]["signature"],
                                   "sentence": fit["unexplained"]["sentence"]}
                                  if fit else None),
        "sampling_jitter": fit["sampling_jitter"] if fit else None,
        "correlations": fit["correlations"] if fit else [],
        "final_refit": fit["final_refit"] if fit else None,
        "runs": runs_out,
        "scenario_out": str(scen_out),
        "scenario": sc.source, "measured": str(data.folder),
        "element_length_m": sc.catenary.element_length_m,
        "gain_needed_pct": fit["gain_needed_pct"] if fit else None,
        "tried": fit["tried"] if fit else [],
        "cannot_try": fit["untried"] if fit else [],
        "screening": fit["screening"] if fit else [],
        "diagnosis": {"features": fit["diagnosis"]["features"],
                      "per_run": fit["diagnosis"]["per_run"],
                      "spatial_peaks": fit["diagnosis"]["spatial_peaks"],
                      "lag_reading": fit["diagnosis"]["lag_reading"]} if fit else None,
        "location": fit["location"] if fit else None,
        "lines_built": sim.n_lines,
        "statistics_runs": stats_runs,
        "mean_vs_speed": mean_rows,
        "simulations": sim.n_runs,
        "simulations_diverged": sim.n_diverged,
        "simulation_wall_s": sim.wall_s,
        "workers": (scheduler or workers) if parallel else 0,
        "wall_s": time.perf_counter() - t0,
    }
    if not fit:
        result["gain_needed_pct"] = 0.0
    result = finite(result)
    result["plots"] = list(write_outputs(out_dir, result, fit).values())
    result["wall_s"] = time.perf_counter() - t0
    (out_dir / "calibration.json").write_text(json.dumps(result, indent=2) + "\n")
    return result


def _run_of(data: MeasuredData, s: dict):
    return next(r for r in data.runs if r.label == s["file"])


__all__ = ["calibrate"]
