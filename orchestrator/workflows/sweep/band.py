"""Bands: a run's verdict with its margin, from a small seeded ensemble around it.

A band is the nominal run and ``band.members`` members drawn around it within the
scenario's ``[band]`` tolerances: the running speed (+- ``speed_kmh``), the contact wire's
and the messenger's tension (+- ``tension_pct``, independently, as ``effects.tension``
factors: the line keeps the dropper lengths it was built with), each dropper position's
length (+- ``dropper_mm``, as ``effects.dropper_pattern``) and the pantograph's static force
(+- ``static_force_pct``). The draw is a Latin hypercube: each quantity's range is cut into
``members`` equal strata and every stratum holds one member, so even a few members reach
close to both ends of every range; ``band.seed`` fixes it (same seed, same members).

This module draws the members and judges the band;
:func:`orchestrator.workflows.sweep.run_band`
runs the members as points of the sweep machinery (``run_point`` through
:func:`~orchestrator.distributed.iter_points`, on Dask), each an ordinary run folder
under ``<run folder>/members/``. ``band.json`` in the run folder is rewritten whole as each
member finishes, so a Ctrl-C keeps every member finished.

Every statistic is reported as its value (the nominal run) and its band (min..max over the
nominal run and the members); each check reads ``pass`` (every run passes), ``fail`` (every
run fails) or ``marginal`` (some pass and some fail: the band crosses the limit).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from catenary_fe.errors import InputError
from orchestrator.results.stats import STAT_KEYS
from orchestrator.scenario import Scenario, apply_overrides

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
    ``<name>_mNN`` so that its run folder says which member it is. A member draws no
    plots (``output.plots`` false): the band's own plot shows them all, and three PNGs a
    member would cost about as much as its statistics and files together."""
    problems: list[str] = []
    out = []
    for i, over in enumerate(band_members(sc, speed_kmh), start=1):
        try:
            m = apply_overrides(sc, over, origin=f"band member {i}:")
        except InputError as exc:
            problems.extend(p for p in exc.problems if p not in problems)
            continue
        out.append(replace(m, name=f"{sc.name}_m{i:02d}",
                           output=replace(m.output, plots=False)))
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


__all__ = ["band_members", "band_verdict", "check_band_inputs", "combine", "latin_hypercube",
           "member_scenarios", "BAND_JSON", "BAND_PNG", "MEMBERS_DIR"]
