"""A run's summary, as its ``summary.json`` holds it: the statistics over the evaluation
window, the criteria, the warnings and the run's bookkeeping (the schema is
:func:`summarize`'s docstring).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from catenary_fe.errors import PcsimError
from catenary_fe.overlap import pickup_check
from orchestrator.coupling import RunResult, RunSetup
from orchestrator.coupling.guards import ENERGY_WARN_SHARE, bounds_for
from orchestrator.results.stats import (
    FORCE_KEYS,
    contact_statistics,
    criteria,
    criteria_passed,
    lateral_criterion,
    pickup_criterion,
    result_warnings,
    samples_warning,
    support_uplift,
    uplift_criterion,
    worst_of,
)

__all__ = ["summarize", "run_warnings"]


def summarize(setup: RunSetup, r: RunResult) -> dict[str, Any]:
    """Statistics over the evaluation window, the criteria, and the run's bookkeeping.

    One pantograph: the figures at the top level (``mean_N``, ..., ``criteria``,
    ``passed``), present only when the pantograph reached the window's end.

    Several pantographs (README, "The run folder"): ``pantographs`` lists one dict per
    pantograph, leading first, with ``name``, ``offset_m``, ``reached`` and, when it
    reached the window's end, the same figures as a one-pantograph summary (statistics,
    ``unfiltered``, ``lateral_max_m``, ``criteria`` without the uplift, ``passed``,
    ``n_samples``), each taken over the rows where THAT pantograph is in the window. The
    uplift at the supports is the wire's: ``uplift_support_max_mm``, ``uplift_per_support``
    and its criterion stay at the top level, judged once. The one-pantograph keys
    ``mean_N`` ... ``min_N`` are NOT at the top level (a reader would take the leading
    pantograph's figure for the run's); ``worst`` gives each statistic's worst value and
    whose it is. ``criteria`` lists every check of the run, each pantograph's named
    ``"NAME: ..."`` with ``"pantograph": NAME``, the uplift's with ``"pantograph": None``;
    ``passed`` (all of them) is there only when every pantograph reached the window's end.
    """
    sc = setup.scenario
    names = tuple(r.pantograph_names)
    if len(names) != len(setup.pantographs):
        raise PcsimError(f"summary: the run recorded {len(names)} pantographs "
                         f"({', '.join(names)}) but its set-up has {len(setup.pantographs)}")
    out: dict[str, Any] = {}
    t = r.col("t_s")
    speed_kmh = setup.kin.speed_m_s * 3.6
    x_lead = r.pcol(0, "x_m")
    # the uplift is judged once the leading pantograph has passed every arm of the window
    up = (support_uplift(t, x_lead, r.uplift_mm / 1e3, setup.support_x_m, setup.window_m)
          if _reached(x_lead, setup) else None)
    up_max = up["uplift_support_max_mm"] if up is not None else None
    if len(names) == 1:
        fig = _pantograph_figures(setup, r, 0, speed_kmh, up_max)
        if fig is not None:
            out.update({k: fig[k] for k in FORCE_KEYS})
            out["uplift_support_max_mm"] = up_max
            out["uplift_per_support"] = up["per_support"]
            out["unfiltered"] = fig["unfiltered"]
            out["lowpass_hz"] = sc.output.lowpass_hz
            out.update({k: fig[k] for k in ("criteria", "lateral_max_m", "passed",
                                            "n_samples")})
        if fig is not None and sc.catenary.spans:
            out["per_span"] = per_span_statistics(setup, t, x_lead, r.pcol(0, "contact_force_N"))
        if fig is not None and "overlap" in fig:
            out["overlap"] = fig["overlap"]
        out["warnings"] = run_warnings(setup, r, fig["n_samples"] if fig else None)
    else:
        figs = [_pantograph_figures(setup, r, i, speed_kmh, None) for i in range(len(names))]
        entries = []
        for i, (p, name, fig) in enumerate(zip(setup.pantographs, names, figs)):
            e: dict[str, Any] = {"name": name, "offset_m": p.offset_m,
                                 "reached": fig is not None}
            if fig is None:
                e.update(_not_reached(setup, r.pcol(i, "x_m")))
            else:
                e.update(fig)
                if sc.catenary.spans:
                    e["per_span"] = per_span_statistics(setup, t, r.pcol(i, "x_m"),
                                                        r.pcol(i, "contact_force_N"))
            entries.append(e)
        out["pantographs"] = entries
        if up is not None:
            out["uplift_support_max_mm"] = up_max
            out["uplift_per_support"] = up["per_support"]
        out["lowpass_hz"] = sc.output.lowpass_hz
        crit = [] if up is None else [{**uplift_criterion(up_max), "pantograph": None}]
        for name, fig in zip(names, figs):
            if fig is not None:
                crit += [{**c, "name": f"{name}: {c['name']}", "pantograph": name}
                         for c in fig["criteria"]]
        out["criteria"] = crit
        judged = {name: fig for name, fig in zip(names, figs) if fig is not None}
        if judged:
            out["worst"] = worst_of(judged)
        if len(judged) == len(names):
            out["passed"] = all(c["passed"] for c in crit if c["passed"] is not None)
        out["warnings"] = run_warnings(setup, r, [f["n_samples"] if f else None
                                                  for f in figs])
    out.update({"status": "completed" if r.completed else "interrupted",
                "speed_kmh": speed_kmh, "window_m": list(setup.window_m),
                "wall_s": r.wall_s, "simulated_s": float(t[-1]) if len(t) else 0.0,
                "real_time_factor": (float(t[-1]) / r.wall_s) if r.wall_s > 0 and len(t)
                else None,
                "macro_step_s": r.macro_step_s, "time_step_s": r.time_step_s,
                "scheme": r.scheme, "extrapolation_order": r.extrapolation_order,
                "iterations_mean": r.iterations_mean,
                "not_converged_steps": r.not_converged_steps,
                # steps whose dropper/contact sets cycled (kept the last consistent set)
                "active_set_failures": r.info.get("active_set_failures", 0),
                "coupling_energy_J": r.info.get("coupling_energy_J"),
                "n_dof": setup.model.n_dof,
                "element_length_m": sc.catenary.element_length_m,
                # last, so that the keys before it keep their order
                "integrator": sc.simulation.integrator})
    return out


def per_span_statistics(setup: RunSetup, t: np.ndarray, x: np.ndarray,
                        force_N: np.ndarray) -> list[dict[str, Any]]:
    """The contact force statistics of each span of the evaluation window, between its real
    supports (a line given span by span, ``[[catenary.spans]]``): the span, where it lies,
    its contact wire height at its first support and its gradient, then ``mean_N``,
    ``std_N``, ``max_N``, ``min_N`` of the force low-pass filtered over the whole record (as
    the window's statistics are) and ``n_samples``."""
    from catenary_fe.line import line_of

    sc = setup.scenario
    line = line_of(sc.catenary)
    g = line.gradient()
    lo, hi = setup.window_m
    out = []
    for k in range(sc.simulation.eval_first_span - 1, sc.simulation.eval_last_span):
        a, b = float(line.support_x_m[k]), float(line.support_x_m[k + 1])
        if not (lo - 1e-9 <= a and b <= hi + 1e-9) or not np.any((x >= a) & (x <= b)):
            continue
        st = contact_statistics(t, x, force_N, (a, b), sc.output.lowpass_hz)
        out.append({"span": k + 1, "from_m": a, "to_m": b, "length_m": b - a,
                    "contact_height_m": float(line.contact_height_m[k]),
                    "gradient": float(g[k]),
                    **{key: st[key] for key in ("mean_N", "std_N", "max_N", "min_N",
                                                "n_samples")}})
    return out


def overlap_statistics(setup: RunSetup, r: RunResult, i: int = 0) -> dict[str, Any]:
    """On a line with an overlap (catenary.overlap), pantograph ``i``: the contact force
    statistics (filtered, as the window's) over the part of the evaluation window in
    section A alone, in the overlap, and in section B alone (``per_section``), and for each
    section's contact wire (``wires``) the stretch over which it carried force (first and
    last position of a sample with force > 0, unfiltered), its largest force, and
    ``beyond_design_m``: how far that stretch reaches into the outer span where the wire
    rises to its anchor (section A's last span, section B's first; 0 when the pantograph
    left or met it within the overlap's inner spans); and ``pickup``, the hard-spot check
    (catenary_fe.overlap.pickup_check): each wire met only where its design height above
    the running height is within catenary.overlap.pickup_height_m, pass or fail with where
    and which wire."""
    sc = setup.scenario
    cat = sc.catenary
    ov = cat.overlap
    t, x = r.col("t_s"), r.pcol(i, "x_m")
    F = r.pcol(i, "contact_force_N")
    s0 = (ov.first_span - 1) * cat.span_m
    s1 = s0 + ov.n_spans * cat.span_m
    lo, hi = setup.window_m
    per = []
    for name, (a, b) in (("A", (lo, min(hi, s0))), ("overlap", (max(lo, s0), min(hi, s1))),
                         ("B", (max(lo, s1), hi))):
        if b <= a or not np.any((x >= a) & (x <= b)):
            continue
        st = contact_statistics(t, x, F, (a, b), sc.output.lowpass_hz)
        per.append({"part": name, "from_m": a, "to_m": b,
                    **{k: st[k] for k in ("mean_N", "std_N", "max_N", "min_N", "n_samples")}})
    wires = []
    inner = (s0 + cat.span_m, s1 - cat.span_m)  # the spans between the two outer ones
    for k, name in enumerate(("A", "B")):
        col = "contact_force_A_N" if k == 0 else "contact_force_B_N"
        Fw = r.col(col if len(r.pantograph_names) == 1 else
                   f"{r.pantograph_names[i]}.{col}")
        on = np.flatnonzero(np.nan_to_num(Fw) > 0)
        if not len(on):
            wires.append({"wire": name, "from_m": None, "to_m": None, "max_N": 0.0,
                          "beyond_design_m": 0.0})
            continue
        a, b = float(x[on[0]]), float(x[on[-1]])
        beyond = max(0.0, b - inner[1]) if k == 0 else max(0.0, inner[0] - a)
        wires.append({"wire": name, "from_m": a, "to_m": b,
                      "max_N": float(np.nanmax(Fw)), "beyond_design_m": beyond})
    forces = [r.col(c if len(r.pantograph_names) == 1 else f"{r.pantograph_names[i]}.{c}")
              for c in ("contact_force_A_N", "contact_force_B_N")]
    return {"from_m": s0, "to_m": s1, "per_section": per, "wires": wires,
            "pickup": pickup_check(cat, x, forces[0], forces[1])}


def _reached(x: np.ndarray, setup: RunSetup) -> bool:
    """The pantograph with positions ``x`` got to the evaluation window's end."""
    return bool(len(x) and x[-1] >= setup.window_m[1])


def _not_reached(setup: RunSetup, x: np.ndarray) -> dict[str, Any]:
    """What a pantograph that did not get to the window's end shows instead of figures."""
    last = float(x[-1]) if len(x) else None
    where = "no rows" if last is None else f"its last row is at {last:g} m"
    return {"x_last_m": last,
            "note": f"did not reach the evaluation window's end {setup.window_m[1]:g} m "
                    f"({where}): no statistics"}


def _pantograph_figures(setup: RunSetup, r: RunResult, i: int, speed_kmh: float,
                        uplift_max_mm: float | None) -> dict[str, Any] | None:
    """Pantograph ``i``'s statistics and criteria over the rows where it is in the window
    (its own position column); None when it did not reach the window's end. The uplift
    criterion is among them only when ``uplift_max_mm`` is given (one pantograph); on a line
    with an overlap, its statistics (``overlap``) and the hard-spot check among them."""
    sc = setup.scenario
    t, x, F = r.col("t_s"), r.pcol(i, "x_m"), r.pcol(i, "contact_force_N")
    if not _reached(x, setup):
        return None
    st = contact_statistics(t, x, F, setup.window_m, sc.output.lowpass_hz)
    out: dict[str, Any] = {k: st[k] for k in FORCE_KEYS}
    out["unfiltered"] = st["unfiltered"]
    crit = criteria(st, uplift_max_mm, speed_kmh)
    in_w = (x >= setup.window_m[0]) & (x <= setup.window_m[1])
    out["lateral_max_m"] = float(np.max(np.abs(r.pcol(i, "lateral_m")[in_w])))
    crit.append(lateral_criterion(out["lateral_max_m"], sc.contact.collector_half_width_m))
    if sc.catenary.overlap is not None:  # the hard-spot check is one of its criteria
        out["overlap"] = overlap_statistics(setup, r, i)
        crit.append(pickup_criterion(out["overlap"]["pickup"]))
    out["criteria"] = crit
    out["passed"] = criteria_passed(crit)
    out["n_samples"] = st["n_samples"]
    return out


def run_warnings(setup: RunSetup, r: RunResult, n_samples) -> list[str]:
    """Why a valid run's figures may still be doubtful (speed at the wave speed, filter
    near Nyquist, few samples, energy created by the coupling, unsettled steps).

    ``n_samples``: the samples in the window (None: not reached), or with several
    pantographs a sequence of them, one per pantograph; the few-samples warning is then
    given per pantograph, named ``"NAME: ..."``."""
    sc = setup.scenario
    cw = sc.catenary.contact_wire
    several = isinstance(n_samples, (list, tuple))
    out = result_warnings(speed_m_s=setup.kin.speed_m_s,
                          contact_wave_speed_m_s=(cw.tension_N / cw.mass_per_length_kg_m)
                          ** 0.5,
                          lowpass_hz=sc.output.lowpass_hz, sampling_hz=1.0 / r.macro_step_s,
                          n_samples=None if several else n_samples)
    if several:
        for name, n in zip(r.pantograph_names, n_samples):
            few = samples_warning(n) if n is not None else None
            if few:
                out.append(f"{name}: {few}")
    e_max = r.info.get("coupling_energy_window_max_J")
    # the guard's bound: the coupling energy is summed over the pantographs, so is its bound
    bound = bounds_for(sum(p.static_force_N for p in setup.pantographs),
                       sc.catenary.encumbrance_m).coupling_energy_max_J
    if e_max is not None and e_max > ENERGY_WARN_SHARE * bound:
        out.append(f"the coupling created {e_max:.3g} J of energy within a window (over "
                   f"{100 * ENERGY_WARN_SHARE:g} % of the {bound:.3g} J divergence bound): the "
                   f"macro step {r.macro_step_s:g} s is large for scheme {r.scheme}")
    if r.not_converged_steps:
        out.append(f"{r.not_converged_steps} macro steps did not converge within "
                   f"{sc.simulation.max_iterations} iterations")
    if r.info.get("active_set_failures", 0):
        out.append(f"{r.info['active_set_failures']} time steps kept a cycling dropper/contact "
                   f"set")
    return out
