"""pcsim's FMI master: scenarios, the co-simulation run, results and the studies built on it.

The public API, by stage (each name is importable from ``orchestrator`` itself)::

    Scenarios   load_scenario(ref)            a scenario file, or builtin:NAME, checked
                apply_overrides(sc, {k: v})   --set KEY=VALUE on a loaded scenario
                Scenario                      the frozen scenario (see docs/scenario.md)
    FMUs        resolve_fmu(sc, override)     the scenario's FMU file (builtin ones built)
                CoSimFMU                      an FMI 2.0 CS pantograph, checked before use
    Coupling    prepare(sc, speed_kmh)        the catenary, stepper and kinematics of a run
                run_cosim(setup, fmu)         the master over the pantograph ports
                run_monolithic(setup)         the reference with the 3-DOF model inside
    A run       check_run_inputs(sc, ...)     every input problem, before any work
                execute_run(sc, ...)          one run: folder, time series, summary, plots
    Results     contact_statistics(t, x, F)   EN 50119 / UIC 799 contact force statistics
                read_timeseries(path)         a run folder's timeseries.csv
    Studies     run_sweep(sc, axes, out_dir=) a parameter/speed sweep, resumable
                coupling_study(sc, ...)       the macro-step convergence study
                run_cases(names, out_dir)     the validation cases (paper, EN 50318)
                load_measured(folder)         a measured-data folder
                calibrate(data, sc, fmu, out) the closed loop against measured data
                synthesize(sc, speeds, ...)   a synthetic measured-data folder
    Interop     export_ssp(sc, path)          the run as an SSP 1.0 package
                run_ssp(path)                 an SSP package run by pcsim's master

The stages, bottom to top (a module imports only from the stages below it):
``catenary_fe`` and ``pantograph_fmu`` (the models), ``scenario``, ``fmi``, ``coupling`` and
``distributed``, ``results`` (it summarises a coupling's result), ``run``, ``workflows`` and
``interop``, and at the edge ``cli`` (the ``pcsim`` command line), which nothing imports.

The names load on first use, so ``import orchestrator`` (and the command line) stays quick.
"""

from __future__ import annotations

import importlib
from typing import Any

_WHERE = {
    "load_scenario": "orchestrator.scenario",
    "apply_overrides": "orchestrator.scenario",
    "Scenario": "orchestrator.scenario",
    "resolve_fmu": "orchestrator.fmi.builtin",
    "CoSimFMU": "orchestrator.fmi.checked",
    "prepare": "orchestrator.coupling",
    "run_cosim": "orchestrator.coupling",
    "run_monolithic": "orchestrator.coupling",
    "check_run_inputs": "orchestrator.run",
    "execute_run": "orchestrator.run",
    "contact_statistics": "orchestrator.results.stats",
    "read_timeseries": "orchestrator.results.store",
    "run_sweep": "orchestrator.workflows.sweep",
    "coupling_study": "orchestrator.workflows.coupling_study",
    "run_cases": "orchestrator.workflows.validation.cases",
    "load_measured": "orchestrator.workflows.calibration.measured",
    "calibrate": "orchestrator.workflows.calibration.calibrate",
    "synthesize": "orchestrator.workflows.synth.generate",
    "export_ssp": "orchestrator.interop.ssp",
    "run_ssp": "orchestrator.interop.ssp",
}

__all__ = list(_WHERE)


def __getattr__(name: str) -> Any:
    where = _WHERE.get(name)
    if where is None:
        raise AttributeError(f"module 'orchestrator' has no attribute {name!r}")
    value = getattr(importlib.import_module(where), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
