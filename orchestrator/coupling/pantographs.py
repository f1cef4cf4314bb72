"""A run's pantograph ports: each FMU opened, checked and set up at the raised static
state (:func:`open_pantograph`), and wrapped in the scenario's run-time effects
(:func:`with_effects`) before the master drives it."""

from __future__ import annotations

import logging
from pathlib import Path

from catenary_fe.errors import InputError
from orchestrator.coupling.effects import attach_effects
from orchestrator.coupling.setup import RunSetup
from orchestrator.fmi.builtin import is_our_pythonfmu
from orchestrator.scenario import Scenario, pantograph_sections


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
    if is_our_pythonfmu(fmu_path):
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
        logging.getLogger("pcsim.run").warning(
            "%s: with pantograph.mapping.head_displacement_offset_m = %g m the head starts "
            "at %.6g m, %.3g mm %s the static position %.6g m (the FMU did not start where "
            "the master put it); the settling time has to absorb that",
            sc.source if not sc.pantographs else f"{sc.source}: {key}", offset,
            offset + z0, abs(gap) * 1e3, "above" if gap > 0 else "below", z_head0)
    return fmu, offset


def with_effects(sc: Scenario, fmu, setup: RunSetup):
    """The FMU's port with the scenario's ``[effects]`` attached; checked before the run
    folder is made. Several pantographs (a list of FMUs) take no effects (the run's input
    checks refuse them first)."""
    if isinstance(fmu, list):
        return fmu
    return attach_effects(sc, fmu, setup)
