"""Co-simulation error against the macro step H, per coupling scheme (docs/coupling.md).

The reference is the monolithic solution (:func:`orchestrator.coupling.run_monolithic`) at the
same catenary time step, sampled at every macro point. For each scheme and H the study
reports the RMS difference of the contact-force history over the evaluation window, the
errors of the mean and of the standard deviation, and the observed order of convergence,
the slope of log(error) against log(H) fitted over the H values.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from orchestrator.coupling import prepare, run_cosim, run_monolithic
from orchestrator.coupling.guards import NonFiniteValue, RunDiverged
from orchestrator.coupling.pantographs import open_pantograph
from orchestrator.fmi.builtin import resolve_fmu
from orchestrator.results.stats import contact_statistics
from orchestrator.scenario import Scenario

DEFAULT_SCHEMES = [("gauss-seidel", 0), ("gauss-seidel", 1), ("gauss-seidel", 2),
                   ("jacobi", 0), ("jacobi", 1), ("jacobi", 2), ("iterative", 1)]


def _order(hs, errs) -> float | None:
    hs, errs = np.asarray(hs, float), np.asarray(errs, float)
    ok = np.isfinite(errs) & (errs > 0)
    if ok.sum() < 2:
        return None
    return float(np.polyfit(np.log(hs[ok]), np.log(errs[ok]), 1)[0])


def coupling_study(sc: Scenario, *, speed_kmh: float, multiples: list[int],
                   schemes: list[tuple[str, int]] = DEFAULT_SCHEMES,
                   fmu_override: str | None = None, log=None) -> dict:
    """Run the study; ``multiples`` are the macro steps as multiples of the time step."""
    from orchestrator.scenario import one_pantograph

    one_pantograph(sc, "pcsim coupling-study")
    dt = sc.simulation.time_step_s
    setup = prepare(sc, speed_kmh)
    ref = run_monolithic(setup, record_every_s=dt)
    t_ref, F_ref = ref.col("t_s"), ref.col("contact_force_N")
    st_ref = contact_statistics(t_ref, ref.col("x_m"), F_ref, setup.window_m,
                                sc.output.lowpass_hz)
    fmu_path = resolve_fmu(sc, fmu_override)
    rows = []
    for scheme, order in schemes:
        for mlt in multiples:
            H = mlt * dt
            s2 = replace(sc, simulation=replace(sc.simulation, scheme=scheme,
                                                extrapolation_order=order, macro_step_s=H))
            # same model and static states; only the coupling (and the step count) differs
            run_setup = replace(setup, scenario=s2, t_end_s=round(t_ref[-1] / H) * H)
            fmu, z_off = open_pantograph(s2, fmu_path, run_setup)
            try:
                r = run_cosim(run_setup, fmu, z_offset_m=z_off)
            except (RunDiverged, NonFiniteValue) as exc:
                # the run guards stopped an unstable coupling: a row without statistics
                nan = float("nan")
                row = {"scheme": scheme, "extrapolation_order": order, "macro_step_s": H,
                       "rms_error_N": nan, "std_N": nan, "std_error_pct": nan,
                       "mean_error_pct": nan, "iterations_mean": nan, "wall_s": nan,
                       "diverged": str(exc)}
                rows.append(row)
                if log:
                    log(row)
                continue
            finally:
                fmu.close()
            t, x, F = r.col("t_s"), r.col("x_m"), r.col("contact_force_N")
            k = np.rint(t / dt).astype(int)  # reference samples at the macro points
            k = k[k < len(F_ref)]
            w = (x[:len(k)] >= setup.window_m[0]) & (x[:len(k)] <= setup.window_m[1])
            err_rms = float(np.sqrt(np.mean((F[:len(k)][w] - F_ref[k][w]) ** 2)))
            try:
                st = contact_statistics(t, x, F, setup.window_m, sc.output.lowpass_hz)
                e_std = abs(st["std_N"] - st_ref["std_N"]) / st_ref["std_N"]
                e_mean = abs(st["mean_N"] - st_ref["mean_N"]) / st_ref["mean_N"]
                std = st["std_N"]
            except Exception:  # a diverged run has no usable statistics
                e_std = e_mean = std = float("nan")
            if not np.isfinite(err_rms) or err_rms > 1e4:
                err_rms = float("nan")
            row = {"scheme": scheme, "extrapolation_order": order, "macro_step_s": H,
                   "rms_error_N": err_rms, "std_N": std, "std_error_pct": 100 * e_std,
                   "mean_error_pct": 100 * e_mean, "iterations_mean": r.iterations_mean,
                   "wall_s": r.wall_s}
            rows.append(row)
            if log:
                log(row)
    orders = []
    for scheme, order in schemes:
        rs = [r for r in rows if r["scheme"] == scheme and r["extrapolation_order"] == order]
        orders.append({"scheme": scheme, "extrapolation_order": order,
                       "observed_order_rms": _order([r["macro_step_s"] for r in rs],
                                                    [r["rms_error_N"] for r in rs]),
                       "observed_order_std": _order([r["macro_step_s"] for r in rs],
                                                    [r["std_error_pct"] for r in rs])})
    return {"reference": {"scheme": "monolithic", "time_step_s": dt, "std_N": st_ref["std_N"],
                          "mean_N": st_ref["mean_N"]},
            "speed_kmh": speed_kmh, "element_length_m": sc.catenary.element_length_m,
            "window_m": list(setup.window_m), "runs": rows, "orders": orders}
