"""Statistics-only runs (Table 8's test column): compare, and say what can and cannot be
separated, instead of inventing a fit.

From the statistics of one run at one speed the mean error has one equation and several
unknowns (static force, aerodynamic uplift), the standard deviation one number for every
dynamic effect, and a time shift leaves every statistic unchanged.
"""

from __future__ import annotations

from orchestrator.results.stats import contact_statistics
from orchestrator.workflows.calibration.measured import MeasuredRun
from orchestrator.workflows.calibration.simulate import Simulator

_MODEL_KEY = {"mean_N": "mean_N", "std_N": "std_N", "max_N": "max_N", "min_N": "min_N"}


def statistics_run(sim: Simulator, run: MeasuredRun, n_speeds: int,
                   active: dict | None = None) -> dict:
    """Model statistics over the scenario's evaluation window at the run's speed (low-pass
    of the run, else the scenario's), their errors, and the separability statements."""
    setup = sim.setup
    rec = sim.run(run.speed_kmh, setup.window_m[1] + 5.0, active or {})
    lp = run.lowpass_hz if run.lowpass_hz > 0 else sim.sc.output.lowpass_hz
    st = contact_statistics(rec.t_s, rec.x_m, rec.force_N, setup.window_m, lp)
    meas = run.statistics
    model = {k: float(st[_MODEL_KEY[k]]) for k in meas}
    err = {f"{k[:-2]}_error_N": model[k] - meas[k] for k in meas}
    v = run.speed_m_s
    d_mean = meas["mean_N"] - model["mean_N"]
    notes = [
        {"quantity": "mean force", "separable": False,
         "statement": f"the measured mean is {d_mean:+.1f} N off the model's; a static force "
                      f"{d_mean:+.1f} N different and an aerodynamic uplift coefficient "
                      f"{d_mean / v ** 2:+.2e} N s^2/m^2 (at {run.speed_kmh:g} km/h) explain it "
                      "equally: one speed cannot separate them"
                      + ("" if n_speeds < 2 else " (the other speeds' statistics constrain "
                         "only their combination a + c v^2)")},
        {"quantity": "standard deviation", "separable": False,
         "statement": f"the std differs by {meas['std_N'] - model['std_N']:+.1f} N; a head "
                      "mode, frame friction, a wire irregularity or a stroke-dependent "
                      "stiffness each change it: one number cannot tell them apart"},
        {"quantity": "time offset", "separable": False,
         "statement": "a lag between the force and position channels leaves every statistic "
                      "unchanged: it needs a time series"},
    ]
    if "max_N" in meas and "min_N" in meas:
        notes.append({"quantity": "extremes", "separable": False,
                      "statement": f"max/min errors {err['max_error_N']:+.1f} / "
                                   f"{err['min_error_N']:+.1f} N: with the mean and std "
                                   "they describe the spread's asymmetry, not its cause"})
    return {"file": run.label, "speed_kmh": run.speed_kmh, "measured": meas, "model": model,
            "errors": err, "window_m": list(setup.window_m), "lowpass_hz": lp,
            "separability": notes}


__all__ = ["statistics_run"]
