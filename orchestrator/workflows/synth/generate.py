"""Write a measured-data folder from a truth model: the generator behind
``pcsim synth-measurement``.

For each speed the truth is the scenario's catenary, co-simulated by the master
(:func:`orchestrator.coupling.run_cosim`) with the 3-DOF pantograph of ``[pantograph.parameters]``
(:class:`~orchestrator.workflows.synth.pantograph.ModelPantograph`) behind a
:class:`~orchestrator.workflows.synth.effects.TruthPort` carrying the effects; by default at half
the scenario's element length (``truth_overrides`` changes that, e.g. the time step), so the truth
is not the calibration's discretisation. The sensor model
(:mod:`orchestrator.workflows.synth.sensor`) turns its rows into the record.

The folder holds what the issue's format asks (``runs.toml``, one CSV per run, the model
scenario as ``scenario.toml``) and ``truth.json``, the answer key: the effects with every
parameter, the values a plain library form should recover, the sensor settings. A
calibration reads ``runs.toml`` and the CSVs only.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Callable

import numpy as np

from catenary_fe.errors import InputError, ModelError
from catenary_fe.line import refuse_uneven
from orchestrator.scenario import (
    Scenario,
    apply_overrides,
    is_builtin,
    resolve_relative,
    scenario_table,
    toml_text,
)
from orchestrator.scenario.track import refuse_track
from orchestrator.workflows.synth.effects import (
    EFFECTS,
    TruthPort,
    check_effects_fit,
    wire_profile_m,
)
from orchestrator.workflows.synth.line import (
    LINE_TRUTHS,
    check_line_truths,
    line_equivalents,
    truth_line,
)
from orchestrator.workflows.synth.pantograph import ModelPantograph
from orchestrator.workflows.synth.sensor import SensorModel, measure

RUN_TIME_ORIGIN_STEP_S = 300.0  # run i starts at time_origin_s + i * this
# a truth whose contact force exceeds this many static forces has diverged (the paper's
# 430 km/h run peaks at ~3 static forces)
DIVERGED_FACTOR = 100.0
SENSOR_EFFECTS = ("time_offset", "odometry", "force_lowpass", "sampling_jitter")  # sensor


def default_record_m(sc: Scenario) -> tuple[float, float]:
    """From the 3rd support to the (n-2)th: 100-400 m on the paper's ten 50 m spans."""
    S, n = sc.catenary.span_m, sc.catenary.n_spans
    return (2 * S, max(n - 2, 3) * S)


def truth_scenario(sc: Scenario, record_m: tuple[float, float],
                   truth_overrides: dict[str, Any]) -> Scenario:
    """The truth's scenario: half the element length unless overridden (the mesh differs
    from the calibration's; the time step does not, see docs/calibration_data.md), and an
    evaluation window that ends with the recorded stretch (the run stops a tenth of a span
    after the window)."""
    sim = sc.simulation
    over = {"catenary.element_length_m": sc.catenary.element_length_m / 2,
            "output.plots": False}
    over.update(truth_overrides)
    S, n = sc.catenary.span_m, sc.catenary.n_spans
    last = min(n, max(2, math.ceil(record_m[1] / S - 1e-9)))
    over.setdefault("simulation.eval_last_span", last)
    over.setdefault("simulation.eval_first_span", min(last, max(2, sim.eval_first_span)))
    return apply_overrides(sc, over, origin="--truth-set")


def lowpass_equivalent_hz(cutoff_hz: float, band_hz: float) -> float:
    """The cut-off of the library's causal second-order Butterworth closest to the truth's
    channel filter (:func:`orchestrator.workflows.synth.sensor.channel_filter`): least
    squares of the difference of their frequency responses, flat over 0.3 Hz to the band
    (``band_hz``, 0: 20 Hz). With damping 0.6 and the pole at 5 cut-offs it is 0.85 of the
    truth's -3 dB frequency (a flat or a 1/f weight differ by 1.5 %)."""
    from scipy.optimize import minimize_scalar
    from scipy.signal import freqs

    from orchestrator.workflows.synth.sensor import channel_filter

    f = np.linspace(0.3, band_hz if band_hz > 0 else 20.0, 400)
    w = 2 * np.pi * f
    _, h_t = freqs(*channel_filter(cutoff_hz), worN=w)

    def mismatch(fc: float) -> float:
        wc = 2 * np.pi * fc
        _, h_b = freqs([wc ** 2], [1.0, math.sqrt(2) * wc, wc ** 2], worN=w)
        return float(np.sum(np.abs(h_b - h_t) ** 2))

    return float(minimize_scalar(mismatch, bounds=(0.2 * cutoff_hz, 5 * cutoff_hz),
                                 method="bounded", options={"xatol": 1e-4}).x)


def library_equivalent(effects: dict[str, dict[str, float]], speeds_kmh: list[float],
                       record_m: tuple[float, float] = (0.0, 0.0), band_hz: float = 20.0
                       ) -> dict[str, dict[str, float]]:
    """The parameters a library's plain form should recover from the truth's forms.

    - aero_uplift: the least-squares fit of ``c*v**2`` to ``c*v**2 + b*v`` over the speeds,
      ``c + b*sum(v**3)/sum(v**4)``, head and frame shares together (with ``k3 = 0`` the
      pantograph passes a steady frame force on to the wire whole);
    - time_offset: ``offset_s + drift_s_per_s * 1 s`` (:func:`synthesize` puts in the delay at
      the middle of its records);
    - odometry: the least-squares line of its drift over the record ``record_m``: the scale
      and ``offset_m + curvature_per_m * L**2 / 12``;
    - the others: their parameters as given (the truth's details are small by design), and
      for head_mode its frequency ``sqrt(k/m)/(2 pi)``.
    """
    out: dict[str, dict[str, float]] = {}
    v = np.asarray(speeds_kmh, dtype=float) / 3.6
    for name, p in effects.items():
        if name == "aero_uplift":
            c = p["coefficient_N_s2_m2"] + p["linear_N_s_m"] * float(np.sum(v**3) /
                                                                     np.sum(v**4))
            out[name] = {"coefficient_N_s2_m2": c}
        elif name == "time_offset":
            out[name] = {"offset_s": p["offset_s"] + p["drift_s_per_s"] * 1.0}
        elif name == "odometry":
            # x_rec - x = o + s*x + q*(x - x_c)**2 with x uniform on the record [a, b]: its
            # least-squares line has the slope s and the intercept o + q*L**2/12 (the
            # square's mean over a symmetric interval; its odd moment is zero)
            length = record_m[1] - record_m[0]
            out[name] = {"scale_error": p["scale_error"],
                         "offset_m": p["offset_m"] + p["curvature_per_m"] * length ** 2 / 12}
        elif name == "force_lowpass":
            out[name] = {"cutoff_hz": lowpass_equivalent_hz(p["cutoff_hz"], band_hz)}
        elif name == "sampling_jitter":
            out[name] = {"rms_s": p["rms_s"]}
        elif name == "head_mode":
            out[name] = {"mass_kg": p["mass_kg"], "stiffness_N_m": p["stiffness_N_m"],
                         "damping_N_s_m": p["damping_N_s_m"],
                         "frequency_hz": math.sqrt(p["stiffness_N_m"] / p["mass_kg"]) /
                         (2 * math.pi)}
        elif name == "frame_friction":
            out[name] = {"force_N": p["force_N"]}
        elif name == "wire_irregularity":
            out[name] = {k: p[k] for k in ("amplitude_m", "wavelength_m", "phase_rad")}
        elif name == "head_stiffness_nonlinear":
            out[name] = {"coefficient_N_m2": p["coefficient_N_m2"]}
        elif name == "wire_profile":
            # the profile itself over the recorded stretch, on a 0.5 m grid
            x = np.arange(record_m[0], record_m[1] + 1e-9, 0.5)
            out[name] = {"x_m": x.tolist(),
                         "height_m": np.asarray(wire_profile_m(p, x, -np.inf)[0]).tolist()}
    return out


def truth_pantograph(sc: Scenario, z_head0_m: float) -> ModelPantograph:
    from orchestrator.coupling import reference_pantograph

    p = reference_pantograph(sc, "the truth pantograph is the 3-DOF model of these "
                             "parameters, in SI units")
    return ModelPantograph(p, z_head0_m)


def run_truth(sc_truth: Scenario, speed_kmh: float, effects: dict[str, dict[str, float]],
              line=None):
    """One truth run: the master's rows (``RunResult``) and its set-up. ``line`` is the
    truth's own catenary and its static state (:func:`truth_line`); it is built here when
    ``effects`` hold line truths and it is not given."""
    from orchestrator.coupling import prepare, run_cosim

    if line is None and any(k in LINE_TRUTHS for k in effects):
        line = truth_line(sc_truth.catenary, effects)[:2]
    setup = prepare(sc_truth, speed_kmh, line=line)
    inner = truth_pantograph(sc_truth, setup.z_head0_m)
    head_effects = {k: v for k, v in effects.items()
                    if k not in SENSOR_EFFECTS and k not in LINE_TRUTHS}
    port = TruthPort(inner, setup.kin, head_effects, sc_truth.pantograph.static_force_N)
    return run_cosim(setup, port), setup


def _model_scenario_table(sc: Scenario) -> dict[str, Any]:
    """The model scenario as written into the folder: a relative FMU path made absolute,
    since the file moves."""
    table = scenario_table(sc)
    fmu = sc.pantograph.fmu
    if not is_builtin(fmu):
        table["pantograph"]["fmu"] = str(resolve_relative(sc, fmu).resolve())
    return table


def _csv_name(speed_kmh: float) -> str:
    return f"v{speed_kmh:g}.csv".replace("-", "m")


def check_request(speeds_kmh: list[float], sensor: SensorModel) -> list[str]:
    """Problems of the speeds and the sensor settings, one line each (no scenario needed)."""
    problems = sensor.problems()
    if not speeds_kmh:
        problems.append("--speeds: give at least one speed (km/h)")
    for v in speeds_kmh:
        if not (math.isfinite(v) and v > 0):
            problems.append(f"--speeds: {v:g} is not a speed > 0 km/h")
    if len(set(speeds_kmh)) != len(speeds_kmh):
        problems.append("--speeds: each speed once (one CSV per speed)")
    return problems


def synthesize(sc: Scenario, speeds_kmh: list[float], effects: dict[str, dict[str, float]],
               sensor: SensorModel, out_dir: Path, *, truth_overrides: dict[str, Any] | None
               = None, seed: int = 0, log: Callable[[str], None] | None = None,
               effect_size: bool = False) -> dict[str, Any]:
    """Write the measured-data folder ``out_dir``; returns what ``truth.json`` holds.

    ``effect_size`` also runs the truth without effects and records, per run, what the
    effects put into the record: the RMS and mean of the noise-free record with effects
    minus the one without (same instants, same band), ``effect_rms_N`` / ``effect_mean_N``.

    Everything that can be wrong with the input is checked before anything is simulated
    or written: speeds, sensor settings, effects against the line, the truth scenario.
    """
    from orchestrator.scenario import one_pantograph

    one_pantograph(sc, "pcsim synth-measurement")  # the synthetic truth is one 3-DOF pantograph
    refuse_track(sc, "pcsim synth-measurement (its truth model runs its own uplift)")
    refuse_uneven(sc.catenary, "pcsim synth-measurement (its recorded stretch and effects "
                  "read the line as one span repeated)")
    problems = (check_request(speeds_kmh, sensor)
                + check_effects_fit(effects, sc.catenary.span_m)
                + check_line_truths(effects, sc.catenary))
    line = sc.catenary.n_spans * sc.catenary.span_m
    if sensor.record_m[1] > line:
        problems.append(f"--record: TO = {sensor.record_m[1]:g} m lies beyond the line's end "
                        f"({line:g} m)")
    if problems:
        raise InputError(problems)
    sc_truth = truth_scenario(sc, sensor.record_m, truth_overrides or {})
    to = effects.get("time_offset", {})
    sensor = SensorModel(**{**sensor.__dict__, "offset_s": to.get("offset_s", 0.0),
                            "drift_s_per_s": to.get("drift_s_per_s", 0.0)})
    od = effects.get("odometry", {})
    sensor = SensorModel(**{**sensor.__dict__,
                            "position_scale_error": od.get("scale_error", 0.0),
                            "position_offset_m": od.get("offset_m", 0.0),
                            "position_curvature_per_m": od.get("curvature_per_m", 0.0)})
    fl, sj = effects.get("force_lowpass", {}), effects.get("sampling_jitter", {})
    sensor = SensorModel(**{**sensor.__dict__,
                            "channel_cutoff_hz": fl.get("cutoff_hz", 0.0),
                            "jitter_rms_s": sj.get("rms_s", 0.0)})
    sim = sc_truth.simulation
    for v in speeds_kmh:  # the stretch must be run at full speed (calibrate checks the rate)
        x_full = sim.start_position_m + 0.5 * v / 3.6 * sim.ramp_s
        if sensor.record_m[0] < x_full:
            problems.append(f"--record: FROM = {sensor.record_m[0]:g} m lies in the speed ramp "
                            f"at {v:g} km/h (full speed from {x_full:.1f} m)")
    if problems:
        raise InputError(problems)
    out_dir = Path(out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"--out {out_dir}: cannot create the folder ({exc.strerror})") \
            from None
    rng = np.random.default_rng(seed)
    line, line_info = None, {}
    if any(k in LINE_TRUTHS for k in effects):  # one truth line for every speed
        model, st, line_info = truth_line(sc_truth.catenary, effects)
        line = (model, st)
    runs = []
    for i, v in enumerate(speeds_kmh):
        if log:
            log(f"truth run {i + 1}/{len(speeds_kmh)}: {v:g} km/h")
        r, setup = run_truth(sc_truth, v, effects, line=line)
        F = r.col("contact_force_N")
        limit = DIVERGED_FACTOR * sc.pantograph.static_force_N
        if not (np.all(np.isfinite(F)) and np.max(np.abs(F)) < limit):
            raise ModelError(f"the truth run at {v:g} km/h diverged (contact force beyond "
                             f"{limit:g} N or not finite): an effect's parameters are too "
                             f"large for this line ({', '.join(effects) or 'no effects'})")
        s_i = SensorModel(**{**sensor.__dict__,
                             "time_origin_s": sensor.time_origin_s + i * RUN_TIME_ORIGIN_STEP_S,
                             "jitter_seed": seed * 1000 + i})
        rec = measure(r.col("t_s"), r.col("x_m"), r.col("contact_force_N"), s_i, rng)
        name = _csv_name(v)
        cols = ("time_s", "position_m", "contact_force_N")
        np.savetxt(out_dir / name, np.column_stack([rec[c] for c in cols]), delimiter=",",
                   header=",".join(cols), comments="", fmt=["%.6f", "%.4f", "%.3f"])
        runs.append({"file": name, "speed_kmh": v, "n_samples": int(len(rec["time_s"])),
                     "time_origin_s": s_i.time_origin_s,
                     "position_range_m": [float(rec["position_m"][0]),
                                          float(rec["position_m"][-1])],
                     "truth_wall_s": r.wall_s,
                     "truth_mean_N": float(np.mean(rec["force_clean_N"])),
                     "truth_std_N": float(np.std(rec["force_clean_N"]))})
        if effect_size:
            r0, _ = run_truth(sc_truth, v, {})
            bare = SensorModel(**{**s_i.__dict__, "noise_N": 0.0, "offset_s": 0.0,
                                  "drift_s_per_s": 0.0})
            rec0 = measure(r0.col("t_s"), r0.col("x_m"), r0.col("contact_force_N"), bare, rng)
            d = rec["force_clean_N"] - rec0["force_clean_N"]
            runs[-1].update({"effect_rms_N": float(np.sqrt(np.mean(d * d))),
                             "effect_mean_N": float(np.mean(d))})
    (out_dir / "scenario.toml").write_text(
        f"# model scenario for the calibration (from {sc.source}); written by pcsim "
        "synth-measurement\n" + toml_text(_model_scenario_table(sc)))
    run_tables = []
    for run in runs:
        entry = {"file": run["file"], "speed_kmh": float(run["speed_kmh"])}
        if sensor.lowpass_hz > 0:
            entry["lowpass_hz"] = float(sensor.lowpass_hz)
        run_tables.append(entry)
    (out_dir / "runs.toml").write_text(
        "# measured-data folder written by pcsim synth-measurement (truth.json: the answer "
        "key)\n" + toml_text({"scenario": "scenario.toml", "run": run_tables}))
    eq = library_equivalent(effects, speeds_kmh, sensor.record_m, sensor.lowpass_hz)
    eq.update(line_equivalents(effects, sc_truth.catenary, sensor.record_m))
    if "time_offset" in eq:  # the delay at the middle of the records
        mid = float(np.mean([(r["n_samples"] - 1) / sensor.sample_rate_hz / 2 for r in runs]))
        eq["time_offset"]["offset_s"] = sensor.offset_s + sensor.drift_s_per_s * mid
    truth = {
        "generator": "pcsim synth-measurement",
        "out_dir": str(out_dir),
        "scenario": sc.source,
        "effects": effects,
        "effect_forms": {n: EFFECTS[n].summary for n in effects},
        "library_equivalent": eq,
        "sensor": {**sensor.__dict__, "record_m": list(sensor.record_m),
                   "filter": f"zero-phase Butterworth, order {sensor.filter_order} per "
                   "pass", "seed": seed},
        "truth": {"time_step_s": sim.time_step_s, "macro_step_s": sim.macro_step_s,
                  "element_length_m": sc_truth.catenary.element_length_m,
                  "pantograph": "3-DOF model of pantograph.parameters, in-process",
                  "overrides": dict(truth_overrides or {}), **({"line": line_info}
                                                                if line_info else {})},
        "runs": runs,
    }
    (out_dir / "truth.json").write_text(json.dumps(truth, indent=2) + "\n")
    return truth


__all__ = ["synthesize", "check_request", "run_truth", "truth_pantograph", "truth_scenario",
           "library_equivalent", "default_record_m"]
