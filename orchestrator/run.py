"""One study run end to end: FMU, co-simulation, run folder, statistics, plots.

The run folder is written as the run goes: the manifest and a ``summary.json`` with
``"status": "running"`` first, then the time series in blocks at least every 0.1 s of
simulated time. A run that fails, is interrupted (Ctrl-C, SIGTERM) or is killed keeps every
row up to the last block; its ``summary.json`` says which (a killed one still says
"running", with the rows that reached the disk).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np

from catenary_fe.errors import InputError, PcsimError
from orchestrator.coupling import (RunResult, RunSetup, columns_for, prepare, run_cosim,
                                   run_monolithic)
from orchestrator.coupling.pantographs import open_pantograph, with_effects
from orchestrator.fmi.builtin import resolve_fmu
from orchestrator.interrupts import signal_name, sigterm_as_interrupt
from orchestrator.scenario import Scenario, pantograph_sections, scenario_text

# The contact-force figures of one pantograph, in the order a one-pantograph summary has
# always given them (the uplift, shared, sits between them there).
FORCE_KEYS = ("mean_N", "std_N", "stat_max_N", "stat_min_N", "max_N", "min_N",
              "loss_of_contact_pct")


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
    from orchestrator.results.stats import support_uplift, uplift_criterion, worst_of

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
                "element_length_m": sc.catenary.element_length_m})
    return out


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
    criterion is among them only when ``uplift_max_mm`` is given (one pantograph)."""
    from orchestrator.results.stats import (contact_statistics, criteria, criteria_passed,
                                            lateral_criterion)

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
    from orchestrator.coupling.guards import ENERGY_WARN_SHARE, bounds_for
    from orchestrator.results.stats import result_warnings, samples_warning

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


def write_plots(run_dir: Path, setup: RunSetup, r: RunResult, summary: dict) -> list[str]:
    """The run folder's plots: contact force against position (one trace per pantograph),
    the uplift at the arms (against the leading pantograph's position), and the force
    histogram with its statistics: ``force_histogram.png`` with one pantograph, one
    ``force_histogram_NAME.png`` per pantograph that reached the window with several."""
    from orchestrator.results.plots import (file_safe, plot_contact_forces, plot_force_histogram,
                                            plot_uplift)
    from orchestrator.results.stats import lowpass_zero_phase

    sc = setup.scenario
    names = tuple(r.pantograph_names)
    one = len(names) == 1
    fs = 1.0 / r.macro_step_s
    traces = []
    for i, name in enumerate(names):
        x, F = r.pcol(i, "x_m"), r.pcol(i, "contact_force_N")
        traces.append((None if one else name, x, F,
                       lowpass_zero_phase(F, fs, sc.output.lowpass_hz)))
    title = f"{sc.name}: {summary['speed_kmh']:.0f} km/h, {r.scheme}"
    # the arms the pantograph passes: not the anchored line ends, not those beyond the run
    passed = (setup.support_x_m > 0) & (setup.support_x_m <= setup.x_end_m)
    files = [plot_contact_forces(run_dir / "contact_force.png", traces, sc.catenary.span_m,
                                 setup.window_m, title, lowpass_hz=sc.output.lowpass_hz),
             plot_uplift(run_dir / "uplift.png", traces[0][1], r.uplift_mm[:, passed],
                         setup.support_x_m[passed], window_m=setup.window_m,
                         title=f"Uplift at the registration arms: {title}",
                         x_label=None if one else f"position of the leading pantograph "
                         f"({names[0]}) x (m)")]
    hist_title = f"Contact force in the window, low-pass {sc.output.lowpass_hz:g} Hz: {title}"
    # (pantograph index, its statistics, file, title) of each histogram
    hists = ([(0, summary, "force_histogram.png", hist_title)] if one and "mean_N" in summary
             else [(i, p, f"force_histogram_{file_safe(p['name'])}.png",
                    f"{p['name']}: {hist_title}")
                   for i, p in enumerate(summary.get("pantographs", [])) if p.get("reached")])
    for i, st, fname, t in hists:
        _, x, _, Ff = traces[i]
        w = (x >= setup.window_m[0]) & (x <= setup.window_m[1])
        files.append(plot_force_histogram(run_dir / fname, Ff[w], st, title=t))
    return [str(Path(f).name) for f in files]


def check_run_inputs(sc: Scenario, *, speed_kmh: float | None = None,
                     fmu_override: str | None = None, reference: bool = False,
                     fmu_pool=None):
    """Everything about a run that can fail on its input, all problems at once: the sizing
    and static states (:func:`prepare`), each pantograph's FMU file, its mapping and
    parameter checks and its set-up, or the monolithic reference's parameters. Returns
    ``(setup, fmu_path, fmu, z_offset)`` with the FMU open (the caller closes it); with
    several pantographs each of the last three is a list, one item per pantograph (leading
    first, each its own FMU instance, set up with its own static force and start position).
    Raises one :class:`InputError` with every problem found, those of an entry of
    ``[[pantographs]]`` prefixed with ``pantographs[i] (NAME)``."""
    problems: list[str] = []

    def grab(fn, prefix: str = ""):
        try:
            return fn()
        except InputError as exc:
            problems.extend(prefix + q for q in exc.problems)
            return None

    setup = grab(lambda: prepare(sc, speed_kmh))
    pans = pantograph_sections(sc)
    several = len(pans) > 1
    paths: list = []
    fmus: list = []
    z_offs: list = []
    if several:
        grab(lambda: _no_effects_on_several(sc))
        if fmu_override is not None:
            problems.append(f"--fmu: {sc.source} has {len(pans)} pantographs; give each its "
                            f"fmu in [[pantographs]] instead")
    if reference:
        from orchestrator.coupling import reference_pantographs

        grab(lambda: reference_pantographs(sc))
        grab(lambda: _no_effects_on_reference(sc))
    elif not (several and fmu_override is not None):
        order = list(sc.pantographs)
        for i, (name, _, pan) in enumerate(pans):
            key = f"pantographs[{order.index(pan) + 1}]" if sc.pantographs else "pantograph"
            fmu_path = grab(lambda: resolve_fmu(sc, fmu_override, pantograph=pan, key=key))
            paths.append(fmu_path)
            fmus.append(None)
            z_offs.append(0.0)
            if fmu_path is None:
                continue
            # without a setup (bad sizing, say) the FMU is still opened and set up at the
            # origin, so that its own parameter checks are reported with the rest
            probe = setup if setup is not None else _OriginSetup()
            opened = grab(lambda: open_pantograph(sc, fmu_path, probe, fmu_pool,
                                                  index=i if setup is not None else 0,
                                                  key=key),
                          f"{key} ({name}): " if several else "")
            if opened is not None:
                fmus[i], z_offs[i] = opened
                if setup is None:
                    _release(fmus[i], fmu_pool)
                    fmus[i] = None
    if problems:
        for f in fmus:
            if f is not None:
                _release(f, fmu_pool)
        raise InputError(problems)
    if reference or not several:
        return (setup, paths[0] if paths else None, fmus[0] if fmus else None,
                z_offs[0] if z_offs else 0.0)
    return setup, paths, PantographFmus(fmus), z_offs


class PantographFmus(list):
    """The FMUs of several pantographs, leading first; ``close()`` closes them all."""

    def close(self) -> None:
        for f in self:
            f.close()


def _no_effects_on_several(sc: Scenario) -> None:
    """[effects] model one pantograph's ports (and calibration fits one): refused with
    several pantographs rather than applied to one of them silently."""
    from orchestrator.coupling.effects import active_effects

    on = active_effects(sc.effects)
    if on:
        raise InputError(f"{sc.source}: effects: [effects] supports one pantograph; this "
                         f"scenario has {len(sc.pantographs)} and switches on "
                         + ", ".join(f"effects.{k}" for k in on))


def _no_effects_on_reference(sc: Scenario) -> None:
    from orchestrator.coupling.effects import active_effects

    on = [k for k in active_effects(sc.effects) if k != "time_offset"]
    if on:
        raise InputError(f"--reference: the monolithic reference has no pantograph ports for "
                         f"effects; {sc.source} switches on "
                         + ", ".join(f"effects.{k}" for k in on))


class _OriginSetup:
    z_head0_m = 0.0


def _release(fmu, fmu_pool) -> None:
    """Close an FMU, or hand it back to the pool it came from."""
    fmu.close() if fmu_pool is None else fmu_pool.release(fmu)


def execute_run(sc: Scenario, *, speed_kmh: float | None = None, out_parent: Path | None = None,
                fmu_override: str | None = None, show_progress: bool = True,
                argv: list[str] | None = None, reference: bool = False,
                fmu_pool=None) -> dict[str, Any]:
    """Run a study and write its run folder; returns the summary (also in summary.json).

    Every input problem (scenario sizing, FMU file, mapping and parameter checks, FMU
    set-up, the reference's parameters) is found before the run folder is made, and all of
    them are reported together. The folder then holds a ``"running"`` summary from the
    start; a run that fails, is interrupted by Ctrl-C or SIGTERM (raised as
    :class:`~orchestrator.interrupts.Terminated`) keeps its rows and a summary.json whose
    status says so (``"failed"`` with the error and where it happened, ``"interrupted"``
    with the signal). With ``fmu_pool`` the FMU comes from (and goes back to) that pool,
    loaded once per process (sweeps)."""
    from datetime import datetime

    from orchestrator.coupling.effects import active_effects
    from orchestrator.results.store import RunWriter, make_run_dir, write_json, write_manifest
    from orchestrator.scenario import scenario_overrides

    with sigterm_as_interrupt():
        setup, fmu_path, fmu, z_off = check_run_inputs(sc, speed_kmh=speed_kmh,
                                                        fmu_override=fmu_override,
                                                        reference=reference,
                                                        fmu_pool=fmu_pool)
        try:
            port = None if reference else with_effects(sc, fmu, setup)
            parent = Path(out_parent) if out_parent is not None else Path(sc.output.directory)
            try:
                run_dir = make_run_dir(parent, sc.name, setup.kin.speed_m_s * 3.6)
            except OSError as exc:
                raise InputError(f"output directory {parent}: cannot create a run folder "
                                 f"({exc.strerror})") from None
            overrides = scenario_overrides(sc)
            if speed_kmh is not None and speed_kmh != sc.simulation.speed_kmh:
                overrides["simulation.speed_kmh"] = speed_kmh
            if isinstance(fmu, list):  # several pantographs: each named with its FMU
                names = [p.name for p in setup.pantographs]
                fmu_desc = "; ".join(f"{n}: {p}" for n, p in zip(names, fmu_path))
                sha = "; ".join(f"{n}: {f.sha256}" for n, f in zip(names, fmu))
                source = [f"the pantograph FMU {p.name}" for p in fmu_path]
            else:
                fmu_desc = fmu_path
                sha = fmu.sha256 if fmu is not None else None
                source = f"the pantograph FMU {fmu_path.name}" if fmu_path else ""
            write_manifest(run_dir, scenario_text(sc), sc.source, fmu_desc, sha,
                           list(argv) if argv is not None else sys.argv, overrides=overrides)
            scheme = "monolithic" if reference else sc.simulation.scheme
            base = {"run_dir": str(run_dir), "speed_kmh": setup.kin.speed_m_s * 3.6,
                    "scheme": scheme, "macro_step_s": sc.simulation.macro_step_s,
                    "time_step_s": sc.simulation.time_step_s,
                    "fmu": str(fmu_desc) if fmu_path else "monolithic reference (no FMU)"}
            write_json(run_dir / "summary.json",
                       {"status": "running", **base,
                        "started": datetime.now().astimezone().isoformat(timespec="seconds"),
                        "simulated_end_s": setup.t_end_s})
            n_macro = int(round(setup.t_end_s / sc.simulation.macro_step_s))
            bar = _progress(n_macro, show_progress,
                            f"{sc.name} {setup.kin.speed_m_s * 3.6:.0f} km/h")
            with RunWriter(run_dir, columns_for(setup)) as writer:
                def sink(block):
                    writer.append_block(block)
                    writer.flush()  # to the OS every block: a killed run keeps it

                try:
                    if reference:
                        r = run_monolithic(setup, sink=sink, progress=bar.update_to)
                    else:
                        r = run_cosim(setup, port, z_offset_m=z_off, sink=sink,
                                      progress=bar.update_to, source=source)
                    summary = summarize(setup, r)
                    if active_effects(sc.effects):
                        summary["effects"] = active_effects(sc.effects)
                    summary["run_dir"] = str(run_dir)
                    summary["fmu"] = base["fmu"]
                    if sc.output.plots:
                        summary["plots"] = write_plots(run_dir, setup, r, summary)
                except (KeyboardInterrupt, PcsimError) as exc:
                    bar.close()
                    writer.flush()
                    _write_end_summary(run_dir, base, writer, exc)
                    raise
                finally:
                    bar.close()
        finally:
            for f in (fmu if isinstance(fmu, list) else [fmu]):
                if f is not None:
                    _release(f, fmu_pool)
        write_json(run_dir / "summary.json", summary)
    return summary


def _write_end_summary(run_dir: Path, base: dict, writer, exc: BaseException) -> None:
    """The summary of a run that did not complete: why, where, and what reached the disk."""
    from orchestrator.results.store import write_json

    interrupted = isinstance(exc, KeyboardInterrupt)
    out = {"status": "interrupted" if interrupted else "failed", **base,
           "error": None if interrupted else (str(exc) or type(exc).__name__),
           "error_type": None if interrupted else type(exc).__name__,
           "rows_written": writer.n_rows}
    if interrupted:
        out["signal"] = signal_name(exc)
    if getattr(exc, "t_s", None) is not None:
        out["error_t_s"], out["error_x_m"] = exc.t_s, exc.x_m
    try:
        write_json(run_dir / "summary.json", out)
    except OSError:  # the disk that failed the run may fail this too; the error still shows
        pass


class _Bar:
    """tqdm on stderr (nothing when disabled), fed with absolute step counts."""

    def __init__(self, total: int, enabled: bool, desc: str):
        self._t = None
        if enabled:
            from tqdm import tqdm

            self._t = tqdm(total=total, desc=desc, unit="step", file=sys.stderr,
                           mininterval=0.5, leave=False)
        self._n = 0

    def update_to(self, n: int) -> None:
        if self._t is not None:
            self._t.update(n - self._n)
            self._n = n

    def close(self) -> None:
        if self._t is not None:
            self._t.close()
            self._t = None


def _progress(total: int, enabled: bool, desc: str) -> _Bar:
    return _Bar(total, enabled and sys.stderr.isatty(), desc)


__all__ = ["execute_run", "check_run_inputs", "summarize", "run_warnings"]
