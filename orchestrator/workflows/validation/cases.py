"""The built-in validation cases and how their results become table rows.

``en50318-2002``: the EN 50318:2002 reference model (``scenarios/en50318_2002.toml``) at
250 and 300 km/h against the standard's acceptance ranges (16 quantities).

``paper``: the reference study (``scenarios/paper.toml``): Table 3, the presag, the wave
speed, the receptance peaks and Tables 8 and 9 against the paper's figures, with the
tolerances of :data:`.ranges.PAPER_TOLERANCES`. The 430 km/h standard deviation is a known,
decided gap (docs/results.md) and is reported as such, never tuned.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Any, Callable

from catenary_fe.errors import InputError, PcsimError
from orchestrator.results.stats import FORCE_STAT_KEYS, QUANTITIES, UPLIFT_KEY
from orchestrator.workflows.validation import ranges as R
from orchestrator.workflows.validation.parallel import map_tasks
from orchestrator.workflows.validation.table import make_row

EN50318_FILE = "en50318_2002.toml"
PAPER_FILE = "paper.toml"


def scenario_path(name: str) -> str:
    """A shipped scenario: the package's data copy if there is one, else the checkout's."""
    data = resources.files("orchestrator.scenario").joinpath("builtin", name)
    if data.is_file():
        return str(data)
    p = Path(__file__).resolve().parents[3] / "scenarios" / name
    if not p.is_file():
        raise InputError(f"validation scenario {name} not found (looked in the package data "
                         f"and in {p.parent})")
    return str(p)


def _run_rows(case: str, runs: list[dict], table: Callable[[float], dict | None],
              keys) -> list[dict]:
    rows = []
    for run in runs:
        v = run["speed_kmh"]
        rng = table(v) or {}
        for k in keys:
            label, unit = QUANTITIES[k]
            lo_hi = rng.get(k)
            result = run.get(k) if run.get("status") == "completed" else None
            lo, hi = lo_hi if lo_hi else (None, None)
            rows.append(make_row(case, label, unit, v, lo, hi, result, key=k))
    return rows


def _setup_text(runs: list[dict]) -> str:
    ok = [r for r in runs if r.get("status") == "completed"]
    if not ok:
        return "No run completed."
    r = ok[0]
    integ = f" ({r['integrator']})" if r.get("integrator") else ""
    return (f"Element length {r['element_length_m']:g} m, time step {r['time_step_s']:g} s"
            f"{integ}, contact force low-pass 20 Hz.")


def en50318_case(ctx: dict) -> dict:
    from orchestrator.fmi.builtin import resolve_fmu

    scen = scenario_path(EN50318_FILE)
    sc = _load(scen, ctx["overrides"])
    fmu = str(resolve_fmu(sc))  # built once here, never by two workers at once
    speeds = sorted(R.EN50318_2002)
    out = str(Path(ctx["out_dir"]) / "runs")
    runs = map_tasks([("run_speed", {"scenario": scen, "overrides": ctx["overrides"],
                                     "speed_kmh": v, "out_parent": out, "fmu": fmu})
                      for v in speeds], ctx["workers"], ctx["scheduler"],
                     ctx["worker_wait_s"])
    # the quantities the standard gives ranges for, in the order of its table
    rows = _run_rows("en50318-2002", runs, lambda v: R.EN50318_2002.get(v),
                     list(R.EN50318_2002[speeds[0]]))
    for r in rows:
        r["source"] = ""
    return {"case": "en50318-2002", "title": "EN 50318:2002 reference model",
            "scenario": scen, "setup": _setup_text(runs), "rows": rows, "runs": runs}


def _load(scen: str, overrides: dict):
    from orchestrator.scenario import one_pantograph
    from orchestrator.workflows.validation.tasks import load

    sc = load(scen, overrides)
    one_pantograph(sc, "pcsim validate")  # the cases' references are one pantograph's
    return sc


def paper_case(ctx: dict) -> dict:
    from catenary_fe.design import design_droppers
    from orchestrator.coupling import reference_pantograph
    from orchestrator.fmi.builtin import resolve_fmu
    from pantograph_fmu.model import receptance_peaks

    scen = scenario_path(PAPER_FILE)
    ov = ctx["overrides"]
    sc = _load(scen, ov)
    case = "paper"
    rows = []
    tol = R.PAPER_TOLERANCES
    d = design_droppers(sc.catenary)
    for i, (ref, got) in enumerate(zip(R.TABLE3_DROPPER_LENGTH_M, d.length_m)):
        lo, hi = R.tolerance_range(ref, tol["dropper_length_m"])
        rows.append(make_row(case, f"dropper {i + 1} length", "m", None, lo, hi, float(got),
                             reference=ref, source="Table 3", key="dropper_length_m"))
    fmu = str(resolve_fmu(sc))
    out = str(Path(ctx["out_dir"]) / "runs")
    speeds = sorted(k for k in R.PAPER_TABLES)
    tasks = [("static_presag", {"scenario": scen, "overrides": ov, "mode": m})
             for m in ("none", "iterate")]
    tasks.append(("wave_speed", {"scenario": scen, "overrides": ov}))
    tasks += [("run_speed", {"scenario": scen, "overrides": ov, "speed_kmh": v,
                             "out_parent": out, "fmu": fmu}) for v in speeds]
    res = map_tasks(tasks, ctx["workers"], ctx["scheduler"],
                     ctx["worker_wait_s"])
    presag, wave, runs = res[:2], res[2], res[3:]
    for p in presag:
        lo, hi = R.tolerance_range(R.PRESAG_FE_M, tol["presag_max_m"])
        what = ("paper's procedure" if p["mode"] == "none"
                else "droppers iterated")
        rows.append(make_row(case, f"max presag, {what}", "m", None, lo, hi,
                             p["presag_max_m"], reference=R.PRESAG_FE_M, source="section 3.2",
                             key="presag_max_m"))
    lo, hi = R.tolerance_range(R.WAVE_SPEED_FE_KMH, tol["wave_speed_kmh"])
    rows.append(make_row(case, "wave speed (P3-P1)", "km/h", None, lo, hi, wave["speed_kmh"],
                         reference=R.WAVE_SPEED_FE_KMH, source="section 3.3",
                         key="wave_speed_kmh"))
    f1, f2 = receptance_peaks(reference_pantograph(
        sc, "the receptance rows are those of the 3-DOF model"))
    for i, (ref, got) in enumerate(zip(R.TABLE6_OPTIMUM_PEAKS_HZ, (f1, f2))):
        lo, hi = R.tolerance_range(ref, tol["receptance_peak_hz"])
        rows.append(make_row(case, f"receptance peak {i + 1}", "Hz", None, lo, hi, float(got),
                             reference=ref, source="Table 6", key="receptance_peak_hz"))
    keys = [*FORCE_STAT_KEYS, UPLIFT_KEY]
    for run in runs:
        v = run["speed_kmh"]
        name, table = R.PAPER_TABLES[v]
        for k in keys:
            ref = max(table["uplift_mm"]) if k == UPLIFT_KEY else table.get(k)
            if ref is None:
                continue
            label, unit = QUANTITIES[k]
            t = tol.get(v, {}).get(k)
            lo, hi = R.tolerance_range(ref, t) if t else (None, None)
            result = run.get(k) if run.get("status") == "completed" else None
            rows.append(make_row(case, label, unit, v, lo, hi, result, reference=ref,
                                 source=name, key=k))
    return {"case": case, "title": "Reference study (Jung et al. 2012)", "scenario": scen,
            "setup": _setup_text(runs) + " Dropper lengths, presag and wave speed at the "
            "scenario's mesh.", "rows": rows, "runs": runs, "wave": wave,
            "presag": presag}


CASES: dict[str, Callable[[dict], dict]] = {"en50318-2002": en50318_case, "paper": paper_case}


def run_cases(names: list[str], *, out_dir: Path, workers: int | None = None,
              scheduler: str | None = None, worker_wait_s: float | None = None,
              overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """Run the named cases; write validation.md, .json and .png into ``out_dir``."""
    from orchestrator.workflows.validation.table import write_outputs

    unknown = [n for n in names if n not in CASES]
    if unknown:
        raise InputError([f"--case {n}: unknown case; valid: {', '.join(CASES)}, all"
                          for n in unknown])
    ctx = {"out_dir": Path(out_dir), "workers": workers, "scheduler": scheduler,
           "worker_wait_s": worker_wait_s, "overrides": dict(overrides or {})}
    result: dict[str, Any] = {"cases": [CASES[n](ctx) for n in names],
                              "overrides": ctx["overrides"]}
    rows = [r for c in result["cases"] for r in c["rows"]]
    result["summary"] = {"rows": len(rows),
                         "with_range": sum(r["in_range"] is not None for r in rows),
                         "in_range": sum(bool(r["in_range"]) for r in rows),
                         "outside": [f"{r['case']}: {r['quantity']} @ {r['speed_kmh']} km/h"
                                     for r in rows if r["in_range"] is False]}
    out = Path(out_dir)
    result["files"] = {"markdown": str(out / "validation.md"),
                       "json": str(out / "validation.json"), "png": str(out / "validation.png")}
    write_outputs(result, out)
    failed = [f"{c['case']} {r['speed_kmh']:g} km/h: {r.get('error')}" for c in result["cases"]
              for r in c.get("runs", []) if r.get("status") != "completed"]
    if failed:  # a run that did not finish is a failure, not a finding: exit non-zero
        raise PcsimError(f"{len(failed)} validation run(s) did not complete ("
                         + "; ".join(failed) + f"); the partial table is in {out}")
    return result
