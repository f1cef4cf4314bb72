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
from orchestrator.coupling import RunSetup, columns_for, prepare, run_cosim, run_monolithic
from orchestrator.interrupts import signal_name, sigterm_as_interrupt
from orchestrator.scenario import (
    BUILTIN_PREFIX,
    Scenario,
    pantograph_sections,
    resolve_relative,
    scenario_text,
)

# name -> C FMU kind (None: the pythonfmu one). Built on first use into
# pantograph_fmu.build.builtin_fmu_dir() (the user cache unless run inside a checkout).
BUILTIN_FMUS = {"Pantograph3DOF": None, "Panto3DOF_C": "c3dof", "Panto2Mass_C": "c2mass"}


def ensure_builtin(name: str) -> Path:
    """Path of a built-in FMU, built when missing or older than its sources."""
    from pantograph_fmu.build import builtin_fmu_dir, ensure_builtin_fmu

    kind = BUILTIN_FMUS[name]
    if kind is None:
        return ensure_builtin_fmu()
    from pantograph_fmu import vendor

    path = builtin_fmu_dir() / vendor.fmu_filename(kind)
    sources = [Path(vendor.__file__), *Path(vendor.__file__).parent.joinpath("c").glob("*")]
    if not path.is_file() or path.stat().st_mtime < max(p.stat().st_mtime for p in sources):
        path.parent.mkdir(parents=True, exist_ok=True)
        vendor.build_c_fmu(kind, path.parent)
    return path


def resolve_fmu(sc: Scenario, override: str | Path | None = None, *, pantograph=None,
                key: str = "pantograph") -> Path:
    """The FMU file of a scenario (``--fmu`` wins); the built-in one is built on first use.
    ``pantograph`` (a ``[[pantographs]]`` entry) and ``key`` (its name in messages) resolve
    another pantograph's FMU than ``[pantograph]``'s."""
    pan = sc.pantograph if pantograph is None else pantograph
    ref = str(override) if override is not None else pan.fmu
    if ref.startswith(BUILTIN_PREFIX):
        name = ref[len(BUILTIN_PREFIX):]
        if name not in BUILTIN_FMUS:
            where = "--fmu" if override is not None else f"{sc.source}: {key}.fmu"
            raise InputError(f"{where}: unknown built-in FMU '{name}'; built-in ones: "
                             + ", ".join(f"{BUILTIN_PREFIX}{n}" for n in BUILTIN_FMUS))
        return ensure_builtin(name)
    p = Path(ref) if override is not None else resolve_relative(sc, ref)
    if not p.is_file():
        where = "--fmu" if override is not None else f"{sc.source}: {key}.fmu"
        raise InputError(f"{where}: no FMU file at {p}")
    return p


def _is_our_pythonfmu(path: Path) -> bool:
    """Our pythonfmu pantograph, by its model description (a renamed copy counts)."""
    try:
        from fmpy import read_model_description

        md = read_model_description(str(path))
    except Exception:  # unreadable: CoSimFMU.open reports it properly
        return False
    return md.modelName == "Pantograph3DOF" and "pythonfmu" in (md.generationTool or "").lower()


def open_pantograph(sc: Scenario, fmu_path: Path, setup: RunSetup, fmu_pool=None, *,
                    index: int = 0, key: str = "pantograph"):
    """Open, check and initialise the FMU at the raised static state; returns the FMU and
    the offset from its head frame to the wire's: ``pantograph.mapping.
    head_displacement_offset_m`` when given, else read at t0 (0 when the FMU honoured the
    initial position).

    ``fmu_pool`` (e.g. :class:`orchestrator.distributed.FmuPool`) hands out an FMU already
    loaded in this process, reset, instead of opening a new one (its ``acquire`` takes
    :meth:`CoSimFMU.open`'s arguments; a pool's FMUs run in its worker's process).

    ``index`` picks the run's pantograph (leading first, see
    :func:`~orchestrator.scenario.pantograph_sections`): its section's mapping, parameters
    and process mode, its static force and start position; ``key`` names it in messages."""
    from orchestrator.fmi.child import open_fmu

    name, _, pan = pantograph_sections(sc)[index]
    runs = getattr(setup, "pantographs", None)
    z_head0 = runs[index].z_head0_m if runs else setup.z_head0_m
    if _is_our_pythonfmu(fmu_path):
        # Our pythonfmu FMU would reject bad values itself, but pythonfmu 0.7's error path
        # leaves the host process to crash later (docs/pantograph.md): check them first.
        from pantograph_fmu.fmi_driver import prevalidate_parameters

        try:
            prevalidate_parameters(fmu_path, pan.parameters)
        except InputError as exc:
            raise InputError([f"{sc.source}: {key}.parameters."
                              + q.split(": parameter ", 1)[-1] for q in exc.problems]) from None
    need_state = sc.simulation.scheme == "iterative"
    if fmu_pool is not None:
        fmu = fmu_pool.acquire(fmu_path, pan.mapping, pan.parameters, need_state=need_state)
    else:
        fmu = open_fmu(fmu_path, pan.mapping, pan.parameters, need_state=need_state,
                       process=pan.process, call_timeout_s=pan.call_timeout_s,
                       instance_name="pantograph" if not sc.pantographs else name)
    offset = pan.mapping.head_displacement_offset_m
    try:
        # the initial position goes to the FMU in its own frame (the mapping's offset off)
        fmu.setup(0.0, pan.static_force_N, z_head0 - (offset or 0.0))
        z0, _ = fmu.head()
    except BaseException:
        fmu.close()
        raise
    if offset is None:
        return fmu, z_head0 - z0
    gap = offset + z0 - z_head0
    if abs(gap) > 1e-6:  # 1 um: far above rounding, far below a pantograph's motion
        import logging

        logging.getLogger("pcsim.run").warning(
            "%s: with pantograph.mapping.head_displacement_offset_m = %g m the head starts "
            "at %.6g m, %.3g mm %s the static position %.6g m (the FMU did not start where "
            "the master put it); the settling time has to absorb that",
            sc.source if not sc.pantographs else f"{sc.source}: {key}", offset,
            offset + z0, abs(gap) * 1e3, "above" if gap > 0 else "below", z_head0)
    return fmu, offset


def _with_effects(sc: Scenario, fmu, setup: RunSetup):
    """The FMU's port with the scenario's ``[effects]`` attached (issue 9); checked before
    the run folder is made. Several pantographs (a list of FMUs) take no effects
    (:func:`_no_effects_on_several` refuses them first)."""
    from orchestrator.coupling.effects import attach_effects

    if isinstance(fmu, list):
        return fmu
    return attach_effects(sc, fmu, setup)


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

    from orchestrator.coupling.effects import active_effects
    from orchestrator.progress import ProgressBar
    from orchestrator.results.plots import write_plots
    from orchestrator.results.store import RunWriter, make_run_dir, write_json, write_manifest
    from orchestrator.results.summary import summarize
    from orchestrator.scenario import scenario_overrides

    with sigterm_as_interrupt():
        setup, fmu_path, fmu, z_off = check_run_inputs(sc, speed_kmh=speed_kmh,
                                                        fmu_override=fmu_override,
                                                        reference=reference,
                                                        fmu_pool=fmu_pool)
        try:
            port = None if reference else _with_effects(sc, fmu, setup)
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
            bar = None
            if progress is None and show_progress and sys.stderr.isatty():
                bar = progress = ProgressBar(f"{sc.name} {setup.kin.speed_m_s * 3.6:.0f} km/h")
            steps = None if progress is None else (lambda n: progress(n, n_macro))
            with RunWriter(run_dir, columns_for(setup)) as writer:
                def sink(block):
                    writer.append_block(block)
                    writer.flush()  # to the OS every block: a killed run keeps it

                try:
                    if reference:
                        r = run_monolithic(setup, sink=sink, progress=steps)
                    else:
                        r = run_cosim(setup, port, z_offset_m=z_off, sink=sink,
                                      progress=steps, source=source)
                    summary = summarize(setup, r)
                    if active_effects(sc.effects):
                        summary["effects"] = active_effects(sc.effects)
                    summary["run_dir"] = str(run_dir)
                    summary["fmu"] = base["fmu"]
                    if sc.output.plots:
                        summary["plots"] = write_plots(run_dir, setup, r, summary)
                except (KeyboardInterrupt, PcsimError) as exc:
                    if bar is not None:
                        bar.close()
                    writer.flush()
                    _write_end_summary(run_dir, base, writer, exc)
                    raise
                finally:
                    if bar is not None:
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


__all__ = ["execute_run", "check_run_inputs", "resolve_fmu", "ensure_builtin",
           "open_pantograph"]
