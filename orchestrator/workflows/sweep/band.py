"""Bands: a run's verdict with its margin, from a small seeded ensemble around it.

A band is the nominal run and ``band.members`` members drawn around it within the
scenario's ``[band]`` tolerances: the running speed (+- ``speed_kmh``), the contact wire's
and the messenger's tension (+- ``tension_pct``, independently, as ``effects.tension``
factors: the line keeps the dropper lengths it was built with), each dropper position's
length (+- ``dropper_mm``, as ``effects.dropper_pattern``) and the pantograph's static force
(+- ``static_force_pct``). The draw is a Latin hypercube: each quantity's range is cut into
``members`` equal strata and every stratum holds one member, so even a few members reach
close to both ends of every range; ``band.seed`` fixes it (same seed, same members).

Members are points of the sweep machinery (:func:`~orchestrator.workflows.sweep.run_point`
through :func:`~orchestrator.distributed.iter_points`, on Dask), each an ordinary run folder
under ``<run folder>/members/``. ``band.json`` in the run folder is rewritten whole as each
member finishes, so a Ctrl-C keeps every member finished.

Every statistic is reported as its value (the nominal run) and its band (min..max over the
nominal run and the members); each check reads ``pass`` (every run passes), ``fail`` (every
run fails) or ``marginal`` (some pass and some fail: the band crosses the limit).
"""

from __future__ import annotations

import json
import math
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from catenary_fe.errors import InputError
from orchestrator.results.stats import STAT_KEYS
from orchestrator.scenario import Scenario, apply_overrides, scenario_table

BAND_JSON, BAND_PNG, MEMBERS_DIR = "band.json", "band.png", "members"
SPEED_KEY = "simulation.speed_kmh"
STATIC_FORCE_KEY = "pantograph.static_force_N"
CONTACT_TENSION_KEY = "effects.tension.contact_factor"
MESSENGER_TENSION_KEY = "effects.tension.messenger_factor"
DROPPER_KEY = "effects.dropper_pattern.pattern_m"

VERDICTS = ("pass", "marginal", "fail")


# --------------------------------------------------------------------------- the members

def latin_hypercube(n: int, dims: int, seed: int) -> np.ndarray:
    """``n`` points in ``[-1, 1]^dims``, one in each of the ``n`` equal strata of every
    dimension (a Latin hypercube), drawn from ``numpy.random.default_rng(seed)``."""
    rng = np.random.default_rng(seed)
    u = np.empty((n, dims))
    for d in range(dims):
        u[:, d] = (rng.permutation(n) + rng.random(n)) / n
    return 2.0 * u - 1.0


def band_members(sc: Scenario, speed_kmh: float | None = None) -> list[dict[str, Any]]:
    """The members' overrides (dotted key -> value) around ``sc`` at ``speed_kmh`` (default
    its own), from its ``[band]`` section. Quantities whose tolerance is 0 are not varied.
    Existing ``effects.tension`` factors are multiplied and an existing dropper pattern is
    added to, so a band around a calibrated line stays around that line."""
    b = sc.band
    v0 = float(speed_kmh if speed_kmh is not None else sc.simulation.speed_kmh)
    n_drop = sc.catenary.n_droppers
    pattern0 = list(sc.effects.dropper_pattern.pattern_m) or [0.0] * n_drop
    dims = 4 + n_drop
    u = latin_hypercube(b.members, dims, b.seed)
    t = sc.effects.tension
    f0 = sc.pantograph.static_force_N
    out = []
    for row in u:
        m: dict[str, Any] = {SPEED_KEY: v0 + b.speed_kmh * row[0]}
        if b.tension_pct > 0:
            m[CONTACT_TENSION_KEY] = t.contact_factor * (1.0 + b.tension_pct / 100 * row[1])
            m[MESSENGER_TENSION_KEY] = t.messenger_factor * (1.0 + b.tension_pct / 100 * row[2])
        if b.static_force_pct > 0:
            m[STATIC_FORCE_KEY] = f0 * (1.0 + b.static_force_pct / 100 * row[3])
        if b.dropper_mm > 0 and n_drop:
            m[DROPPER_KEY] = [p + b.dropper_mm / 1000 * e for p, e in zip(pattern0, row[4:])]
        out.append({k: (float(round(v, 12)) if isinstance(v, float) else
                        [float(round(x, 12)) for x in v] if isinstance(v, list) else v)
                    for k, v in m.items()})
    return out


def check_band_inputs(sc: Scenario, *, reference: bool = False) -> None:
    """Refuse what a band cannot do, before anything runs (one :class:`InputError`)."""
    from orchestrator.scenario import one_pantograph

    if reference:
        raise InputError("--band: the monolithic reference (--reference) has no pantograph "
                         "ports and no line effects, which the band's tension and dropper "
                         "members need; run the band on the co-simulation")
    one_pantograph(sc, "--band")


def member_scenarios(sc: Scenario, speed_kmh: float | None = None) -> list[Scenario]:
    """Each member's scenario, checked like a file (every problem at once), named
    ``<name>_mNN`` so that its run folder says which member it is."""
    problems: list[str] = []
    out = []
    for i, over in enumerate(band_members(sc, speed_kmh), start=1):
        try:
            m = apply_overrides(sc, over, origin=f"band member {i}:")
        except InputError as exc:
            problems.extend(p for p in exc.problems if p not in problems)
            continue
        out.append(replace(m, name=f"{sc.name}_m{i:02d}"))
    if problems:
        raise InputError(problems)
    return out


# --------------------------------------------------------------------------- the verdicts

def band_verdict(passed: list[bool | None]) -> str | None:
    """``pass`` when every judged run passes, ``fail`` when every one fails, ``marginal``
    when they differ (the band crosses the limit); None when no run judged it (a check
    that does not apply, e.g. the mean at <= 200 km/h)."""
    judged = [p for p in passed if p is not None]
    if not judged:
        return None
    if all(judged):
        return "pass"
    if not any(judged):
        return "fail"
    return "marginal"


def _finite(vals) -> list[float]:
    return [float(v) for v in vals if v is not None and math.isfinite(float(v))]


def combine(nominal: dict, members: list[dict]) -> dict[str, Any]:
    """The band of a nominal summary and its members' summaries (each a summary as
    ``summary.json`` holds it, completed or not): ``statistics`` (key -> value, low,
    high), ``checks`` (the nominal run's records with ``low``, ``high`` and ``verdict``)
    and the overall ``verdict`` (fail if any check fails, else marginal if any is
    marginal, else pass). Members that did not complete are left out of the band and
    counted in ``members_missing``."""
    runs = [nominal] + [m for m in members if m.get("status") == "completed" and "mean_N" in m]
    stats = {}
    for k in STAT_KEYS:
        vals = _finite(r.get(k) for r in runs)
        stats[k] = {"value": nominal.get(k), "low": min(vals) if vals else None,
                    "high": max(vals) if vals else None}
    checks = []
    for i, c in enumerate(nominal.get("criteria", [])):
        recs = [c]
        for r in runs[1:]:
            same = [x for x in r.get("criteria", []) if x["name"] == c["name"]]
            recs.extend(same[:1])
        vals = _finite(x["value"] for x in recs)
        checks.append({**c, "low": min(vals) if vals else None,
                       "high": max(vals) if vals else None,
                       "verdict": band_verdict([x["passed"] for x in recs])})
    found = [c["verdict"] for c in checks if c["verdict"] is not None]
    verdict = next((v for v in reversed(VERDICTS) if v in found), None)
    return {"statistics": stats, "checks": checks, "verdict": verdict,
            "members_in_band": len(runs) - 1,
            "members_missing": len(members) - (len(runs) - 1)}


# --------------------------------------------------------------------------- the run

def run_band(sc: Scenario, nominal: dict, *, speed_kmh: float | None = None,
             fmu_override: str | None = None, scheduler: str | None = None,
             workers: int | None = None, argv: list[str] | None = None,
             progress=None) -> dict[str, Any]:
    """Run the members of ``sc``'s band around the finished ``nominal`` run (its summary)
    into ``<run folder>/members/`` on Dask, write ``band.json`` (and ``band.png``) into
    the run folder and add the band to its summary (``"band"``, also in summary.json).
    Returns the band. Ctrl-C writes ``band.json`` with ``"status": "interrupted"`` and the
    members finished, then re-raises."""
    from orchestrator.distributed import iter_points
    from orchestrator.results.store import jsonable, write_json
    from orchestrator.scenario import is_builtin
    from orchestrator.workflows.sweep import Point, resolve_fmus, run_point

    check_band_inputs(sc)
    if nominal.get("status") != "completed" or "mean_N" not in nominal:
        raise InputError("--band: the nominal run did not reach the end of the evaluation "
                         "window; there is no verdict to put a band on")
    members = member_scenarios(sc, speed_kmh)
    overrides = band_members(sc, speed_kmh)
    run_dir = Path(nominal["run_dir"])
    out = run_dir / MEMBERS_DIR
    out.mkdir(exist_ok=True)
    points = [Point(i, {SPEED_KEY: m.simulation.speed_kmh}, m) for i, m in enumerate(members)]
    fmus = resolve_fmus(points, fmu_override, False)
    source = sc.source if is_builtin(sc.source) or sc.source.startswith("<") else \
        str(Path(sc.source).resolve())
    items = []
    for p in points:
        fmu, sha = fmus[p.index]
        items.append({"index": p.index, "key": str(p.index), "values": p.values,
                      "scenario": scenario_table(replace(p.scenario, source=source)),
                      "source": source, "fmu": fmu, "fmu_sha256": sha, "reference": False,
                      "out": str(out), "argv": list(argv or ["pcsim", "run", "--band"]),
                      "check_convergence": False})
    settings = {k: getattr(sc.band, k) for k in
                ("members", "seed", "speed_kmh", "tension_pct", "static_force_pct",
                 "dropper_mm")}
    rows: list[dict[str, Any]] = [{"member": i + 1, "overrides": o, "status": "pending"}
                                  for i, o in enumerate(overrides)]
    summaries: dict[int, dict] = {}

    def write(status: str, plot: str | None = None) -> dict:
        band = {"status": status, "settings": settings, "nominal_run_dir": str(run_dir),
                **combine(nominal, [summaries[i] for i in sorted(summaries)]),
                "members": rows, "plot": plot}
        write_json(run_dir / BAND_JSON, jsonable(band))
        return band

    write("running")
    interrupted = False
    try:
        for res in iter_points(run_point, items, scheduler=scheduler, workers=workers,
                               on_progress=progress):
            i = res.item["index"]
            row = rows[i]
            row["worker"], row["wall_s"] = res.worker, res.wall_s
            if res.ok:
                row["run_dir"] = res.value["run_dir"]
                row["status"] = res.value["status"]
                s = _read_summary(Path(res.value["run_dir"]))
                if s is not None:
                    summaries[i] = s
                    row.update({k: s.get(k) for k in STAT_KEYS})
                if res.value.get("error"):
                    row["error"] = res.value["error"]
            else:
                row["status"], row["error"] = "failed", res.error
            write("running")
    except KeyboardInterrupt:
        interrupted = True
        raise
    finally:
        if interrupted:
            band = write("interrupted")
            done = sum(1 for r in rows if r["status"] == "completed")
            print(f"pcsim run --band: stopped; {done} of {len(rows)} members finished are in "
                  f"{out} and {run_dir / BAND_JSON}", file=sys.stderr, flush=True)
    band = write("completed" if all(r["status"] == "completed" for r in rows) else "incomplete")
    if sc.output.plots:
        from orchestrator.results.plots import plot_band

        plot = str(plot_band(run_dir / BAND_PNG, band, nominal,
                             [summaries[i] for i in sorted(summaries)], title=sc.name))
        band = write(band["status"], plot)
    nominal["band"] = band
    write_json(run_dir / "summary.json", jsonable(nominal))
    return band


def _read_summary(run_dir: Path) -> dict | None:
    try:
        return json.loads((run_dir / "summary.json").read_text())
    except (OSError, ValueError):
        return None


__all__ = ["band_members", "band_verdict", "check_band_inputs", "combine", "latin_hypercube",
           "member_scenarios", "run_band", "BAND_JSON", "MEMBERS_DIR"]
