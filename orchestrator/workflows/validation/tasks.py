"""The units of work of the validation cases: plain data in, plain data out, so that
:func:`.parallel.map_tasks` can run them in any worker."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from catenary_fe.errors import PcsimError
from orchestrator.results.stats import STAT_KEYS

RUN_KEYS = ("status", *STAT_KEYS, "uplift_per_support", "wall_s", "run_dir",
            "element_length_m", "time_step_s", "integrator", "active_set_failures")


def load(scenario: str, overrides: dict[str, Any]):
    from orchestrator.scenario import apply_overrides, load_scenario

    sc = load_scenario(scenario)
    return apply_overrides(sc, overrides) if overrides else sc


def run_speed(scenario: str, overrides: dict[str, Any], speed_kmh: float, out_parent: str,
              fmu: str | None = None) -> dict[str, Any]:
    """One co-simulation run; its summary (or the failure, so other speeds survive)."""
    from orchestrator.run import execute_run

    try:
        sc = load(scenario, overrides)
        r = execute_run(sc, speed_kmh=speed_kmh, out_parent=Path(out_parent), fmu_override=fmu,
                        show_progress=False, argv=["pcsim", "validate"])
    except PcsimError as exc:
        return {"speed_kmh": speed_kmh, "status": "failed", "error": str(exc)}
    out = {"speed_kmh": speed_kmh}
    out.update({k: r.get(k) for k in RUN_KEYS})
    return out


def static_presag(scenario: str, overrides: dict[str, Any], mode: str) -> dict[str, Any]:
    """Maximum presag of the middle span at the droppers with one dropper-length mode."""
    from catenary_fe.static import span_presag, static_catenary

    sc = load(scenario, dict(overrides, **{"catenary.dropper_length_correction": mode}))
    model, st, _ = static_catenary(sc.catenary)
    p = span_presag(model, st.u, sc.catenary.n_spans // 2)
    return {"mode": mode, "presag_max_m": p["presag_max_m"],
            "element_length_m": sc.catenary.element_length_m}


def wave_speed(scenario: str, overrides: dict[str, Any]) -> dict[str, Any]:
    """The paper's impact test (downward 10 kN half-sine of 10 ms, dt 0.2 ms)."""
    from catenary_fe.wave import wave_speed_test

    sc = load(scenario, overrides)
    r = wave_speed_test(sc.catenary)
    return {"speed_kmh": r["speed_m_s"] * 3.6, "reference_kmh": r["reference_m_s"] * 3.6,
            "peak_times_s": list(r["peak_times_s"]),
            "element_length_m": sc.catenary.element_length_m}
