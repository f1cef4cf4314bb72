"""Speed sweeps: one run per speed, in parallel processes, one table of statistics.

FMU instances share the host's GIL (FMI_NOTES), so parallel runs need processes. The FMU is
resolved (and a built-in one built) once in the parent, so workers never build it at the
same time. Each run writes its own run folder; the sweep writes ``sweep.json`` beside them.
"""

from __future__ import annotations

import os
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

from catenary_fe.errors import PcsimError

from .scenario import Scenario

SWEEP_KEYS = ("mean_N", "std_N", "stat_max_N", "stat_min_N", "max_N", "min_N",
              "loss_of_contact_pct", "uplift_support_max_mm", "passed", "wall_s", "run_dir")


def _one(sc: Scenario, speed_kmh: float, out_parent: str, fmu: str | None,
         reference: bool) -> dict[str, Any]:
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    from .run import execute_run

    try:
        r = execute_run(sc, speed_kmh=speed_kmh, out_parent=Path(out_parent), fmu_override=fmu,
                        show_progress=False, argv=["pcsim", "sweep"], reference=reference)
    except PcsimError as exc:  # one failed speed does not lose the others
        return {"speed_kmh": speed_kmh, "status": "failed", "error": str(exc)}
    out = {"speed_kmh": speed_kmh, "status": r["status"]}
    out.update({k: r.get(k) for k in SWEEP_KEYS})
    return out


def run_sweep(sc: Scenario, speeds_kmh: list[float], *, out_parent: Path, jobs: int = 2,
              fmu_override: str | None = None, reference: bool = False,
              log=None) -> dict[str, Any]:
    """Run ``sc`` at every speed; returns the rows sorted by speed (also in sweep.json)."""
    from .results import write_json
    from .run import resolve_fmu

    fmu = None if reference else str(resolve_fmu(sc, fmu_override))
    out_parent = Path(out_parent)
    out_parent.mkdir(parents=True, exist_ok=True)
    rows = []
    jobs = max(1, min(jobs, len(speeds_kmh)))
    if jobs == 1:
        for v in speeds_kmh:
            rows.append(_one(sc, v, str(out_parent), fmu, reference))
            if log:
                log(rows[-1])
    else:
        with ProcessPoolExecutor(max_workers=jobs) as ex:
            futs = [ex.submit(_one, sc, v, str(out_parent), fmu, reference)
                    for v in speeds_kmh]
            try:
                for f in as_completed(futs):
                    rows.append(f.result())
                    if log:
                        log(rows[-1])
            except KeyboardInterrupt:
                ex.shutdown(cancel_futures=True)
                raise
    rows.sort(key=lambda r: r["speed_kmh"])
    result = {"scenario": sc.source, "speeds_kmh": list(speeds_kmh), "runs": rows,
              "fmu": fmu or "monolithic reference (no FMU)"}
    write_json(out_parent / "sweep.json", result)
    return result


def progress_line(r: dict) -> None:
    if r.get("status") == "failed":
        print(f"  {r['speed_kmh']:g} km/h: failed: {r['error']}", file=sys.stderr, flush=True)
    else:
        print(f"  {r['speed_kmh']:g} km/h: mean {r['mean_N']:.1f} N, std {r['std_N']:.1f} N "
              f"({r['wall_s']:.1f} s)", file=sys.stderr, flush=True)
