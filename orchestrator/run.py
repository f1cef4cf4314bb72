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
from typing import Any, Callable

from catenary_fe.errors import InputError, PcsimError
from orchestrator.coupling import columns_for, prepare, run_cosim, run_monolithic
from orchestrator.coupling.pantographs import open_pantograph, with_effects
from orchestrator.coupling.setup import has_vehicle
from orchestrator.coupling.vehicle import check_vehicle, on_vehicle, open_vehicle, vehicle_summary
from orchestrator.fmi.builtin import resolve_fmu
from orchestrator.interrupts import clear_raised, raise_if_lost, signal_name, sigterm_as_interrupt
from orchestrator.scenario import Scenario, pantograph_sections, scenario_text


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
    if has_vehicle(sc):  # the vehicle's file and mapping, and the pantograph's base inputs
        grab(lambda: check_vehicle(sc, fmus[0] if fmus and not several else None,
                                   reference, several))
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
                fmu_pool=None,
                progress: Callable[[int, int], None] | None = None) -> dict[str, Any]:
    """Run a study and write its run folder; returns the summary (also in summary.json).

    Every input problem (scenario sizing, FMU file, mapping and parameter checks, FMU
    set-up, the reference's parameters) is found before the run folder is made, and all of
    them are reported together. The folder then holds a ``"running"`` summary from the
    start; a run that fails, is interrupted by Ctrl-C or SIGTERM (raised as
    :class:`~orchestrator.interrupts.Terminated`) keeps its rows and a summary.json whose
    status says so (``"failed"`` with the error and where it happened, ``"interrupted"``
    with the signal). With ``fmu_pool`` the FMU comes from (and goes back to) that pool,
    loaded once per process (sweeps).

    ``progress(done, total)`` is called as the run goes with the macro steps done and
    their total (an exception it raises ends the run as any other would, the rows so far
    kept); without it, ``show_progress`` shows a tqdm bar on stderr when that is a
    terminal."""
    from datetime import datetime

    from orchestrator.progress import ProgressBar
    from orchestrator.results.store import make_run_dir, write_json, write_manifest
    from orchestrator.scenario import scenario_overrides

    with sigterm_as_interrupt():
        setup, fmu_path, fmu, z_off = check_run_inputs(sc, speed_kmh=speed_kmh,
                                                        fmu_override=fmu_override,
                                                        reference=reference,
                                                        fmu_pool=fmu_pool)
        vehicle = None
        try:
            if has_vehicle(sc) and not reference:
                vehicle = open_vehicle(sc, check_vehicle(sc, None))
            port = None if reference else with_effects(sc, on_vehicle(sc, fmu, vehicle,
                                                                      setup), setup)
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
            scheme = "monolithic" if reference else sc.simulation.scheme
            base = {"run_dir": str(run_dir), "speed_kmh": setup.kin.speed_m_s * 3.6,
                    "scheme": scheme, "macro_step_s": sc.simulation.macro_step_s,
                    "time_step_s": sc.simulation.time_step_s,
                    "fmu": str(fmu_desc) if fmu_path else "monolithic reference (no FMU)"}
            try:
                write_manifest(run_dir, scenario_text(sc), sc.source, fmu_desc, sha,
                               list(argv) if argv is not None else sys.argv,
                               overrides=overrides)
                write_json(run_dir / "summary.json",
                           {"status": "running", **base,
                            "started": datetime.now().astimezone().isoformat(
                                timespec="seconds"),
                            "simulated_end_s": setup.t_end_s})
            except (OSError, MemoryError) as exc:
                raise _failed_run(run_dir, base, None, exc) from None
            n_macro = int(round(setup.t_end_s / sc.simulation.macro_step_s))
            bar = None
            if progress is None and show_progress and sys.stderr.isatty():
                bar = progress = ProgressBar(f"{sc.name} {setup.kin.speed_m_s * 3.6:.0f} km/h")
            steps = None if progress is None else (lambda n: progress(n, n_macro))
            try:
                summary = _run_and_write(run_dir, base, setup, sc, port, z_off, reference,
                                         source, progress, steps, bar)
            except (OSError, MemoryError) as exc:
                raise _failed_run(run_dir, base, None, exc) from None
        finally:
            for f in (fmu if isinstance(fmu, list) else [fmu]):
                if f is not None:
                    _release(f, fmu_pool)
            if vehicle is not None:
                vehicle.close()
        try:
            write_json(run_dir / "summary.json", summary)
        except OSError as exc:
            raise _failed_run(run_dir, base, None, exc) from None
    return summary


def _run_and_write(run_dir, base, setup, sc, port, z_off, reference, source, progress, steps,
                   bar) -> dict[str, Any]:
    """The run itself, writing timeseries.csv as it goes: its summary (the plots written)."""
    from orchestrator.coupling.effects import active_effects
    from orchestrator.results.store import RunWriter
    from orchestrator.results.summary import summarize

    with RunWriter(run_dir, columns_for(setup)) as writer:
        def sink(block):
            writer.append_block(block)
            writer.flush()  # to the OS every block: a killed run keeps it
            raise_if_lost()  # an interrupt dropped in a ctypes callback still ends the run

        try:
            if reference:
                r = run_monolithic(setup, sink=sink, progress=steps)
            else:
                r = run_cosim(setup, port, z_offset_m=z_off, sink=sink,
                              progress=steps, source=source)
            summary = summarize(setup, r)
            if active_effects(sc.effects):
                summary["effects"] = active_effects(sc.effects)
            if has_vehicle(sc):
                summary["vehicle"] = vehicle_summary(sc, setup, r, port)
            summary["run_dir"] = str(run_dir)
            summary["fmu"] = base["fmu"]
            if sc.output.plots:  # matplotlib imported only then (0.3-0.8 s)
                from orchestrator.results.plots import write_plots

                summary["plots"] = write_plots(run_dir, setup, r, summary)
        except (KeyboardInterrupt, PcsimError) as exc:
            if isinstance(exc, KeyboardInterrupt):
                clear_raised()
            if bar is not None:
                bar.close()
            try:
                writer.flush()
            except OSError:
                pass  # the disk is full: the run's own error is the one to report
            _write_end_summary(run_dir, base, writer, exc)
            raise
        except (OSError, MemoryError) as exc:
            if bar is not None:
                bar.close()
            try:
                writer.flush()
            except OSError:
                pass
            raise _failed_run(run_dir, base, writer, exc) from None
        finally:
            if bar is not None:
                bar.close()
    return summary


class RunFailed(PcsimError):
    """A run stopped by its environment: out of memory, the disk full or unwritable (exit
    1; the run folder keeps what was written and a ``"failed"`` summary)."""


def _failed_run(run_dir: Path, base: dict, writer, exc: BaseException) -> RunFailed:
    """The error for a run that ran out of memory or could not write its folder, with its
    ``"failed"`` summary written (the message says so when even that cannot be written)."""
    if isinstance(exc, MemoryError):
        msg = ("out of memory during the run (MemoryError): the system or a limit on this "
               "process (ulimit -v, the container's memory limit) refused an allocation; "
               "use fewer spans, a coarser mesh or a shorter run")
    else:
        where = f": {exc.filename}" if getattr(exc, "filename", None) else ""
        msg = f"cannot write the run folder {run_dir} ({exc.strerror or exc}{where})"
    err = RunFailed(msg)
    if writer is not None:
        err.rows_written = writer.n_rows_written
    bad = _write_end_summary(run_dir, base, writer, err)
    kept = "" if writer is None else f"; timeseries.csv keeps {writer.n_rows_written} rows"
    if bad is None:
        err.args = (f"{msg}{kept}; summary.json says \"failed\"",)
    else:
        err.args = (f"{msg}{kept}; summary.json could not be updated either "
                    f"({bad.strerror or bad}) and may still say \"running\"",)
    return err


def _write_end_summary(run_dir: Path, base: dict, writer, exc: BaseException) -> OSError | None:
    """The summary of a run that did not complete: why, where, and what reached the disk;
    returns the error if it could not be written."""
    from orchestrator.results.store import write_json

    interrupted = isinstance(exc, KeyboardInterrupt)
    out = {"status": "interrupted" if interrupted else "failed", **base,
           "error": None if interrupted else (str(exc) or type(exc).__name__),
           "error_type": None if interrupted else type(exc).__name__,
           "rows_written": writer.n_rows_written if writer is not None else 0}
    if interrupted:
        out["signal"] = signal_name(exc)
    if getattr(exc, "t_s", None) is not None:
        out["error_t_s"], out["error_x_m"] = exc.t_s, exc.x_m
    try:
        write_json(run_dir / "summary.json", out)
    except OSError as exc:  # the disk that failed the run may fail this too
        return exc
    return None


__all__ = ["execute_run", "check_run_inputs"]
