"""A small fmpy driver for pantograph FMUs (ours or any with the same variable names).

Used by the bench test and the tests; the co-simulation master in ``orchestrator`` may use its
own. Follows docs/references/fmi_notes.md: the low-level ``FMU2Slave``, preallocated ctypes
arrays for the per-step set/get, ``noSetFMUStatePriorToCurrentPoint=False`` so steps can be
rolled back, and time as ``t0 + k*h`` from a step counter.
"""

from __future__ import annotations

import ctypes
import shutil
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2Real,
    fmi2ValueReference,
)

from catenary_fe.errors import InputError

_STATUS = {0: "OK", 1: "WARNING", 2: "DISCARD", 3: "ERROR", 4: "FATAL", 5: "PENDING"}


def prevalidate_parameters(path: Path, parameters: dict[str, float]) -> None:
    """Reject bad parameters of our own FMU before it sees them.

    The FMU rejects them too (fmi2Fatal with a logged reason), but pythonfmu 0.7's error
    path for an exception in exitInitializationMode corrupts the host interpreter: the
    process segfaults later in the garbage collector (reproduced; see docs/pantograph.md).
    So a pcsim host checks first and never takes that path.
    """
    from .model import PantographParams

    known = {k: v for k, v in parameters.items() if k != "head_initial_position"}
    try:
        base = dict(m1=1.0, m2=1.0, m3=1.0, k1=0.0, k2=0.0, k3=0.0, c1=0.0, c2=0.0, c3=0.0)
        problems = PantographParams.from_mapping({**base, **known}).validate()
    except ValueError:
        return  # names we do not know: leave the checking to the FMU
    problems = [p for p in problems if p.split(" ", 1)[0] in known]
    if problems:
        raise InputError([f"{path.name}: parameter {p}" for p in problems])


class FmuPantograph:
    """One instance of a pantograph co-simulation FMU, driven step by step.

    Parameters
    ----------
    path : Path
        The ``.fmu`` file.
    parameters : dict
        Values set by name before initialisation (FMU units).
    inputs, outputs : sequence of str
        Variable names exchanged every step (default: ``contact_force`` in, head position
        and velocity out).
    start_time : float
        t0 (s).

    Attributes
    ----------
    log : list of (status_name, category, message)
        Everything the FMU logged.
    """

    def __init__(self, path: Path, parameters: dict[str, float] | None = None,
                 inputs=("contact_force",), outputs=("head_displacement", "head_velocity"),
                 start_time: float = 0.0, instance_name: str = "pantograph"):
        self.path = Path(path)
        self.md = read_model_description(str(self.path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        missing = [n for n in (*inputs, *outputs, *(parameters or {})) if n not in self.vr]
        if missing:
            raise InputError([f"{self.path.name}: no variable named '{n}' (has: "
                              f"{', '.join(sorted(self.vr))})" for n in missing])
        if self.md.modelName == "Pantograph3DOF" and parameters:
            prevalidate_parameters(self.path, parameters)
        self.log: list[tuple[str, str, str]] = []
        self._unzip = extract(str(self.path))
        self._make_callbacks()
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self._unzip,
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=instance_name)
        self.fmu.instantiate(callbacks=self.callbacks, loggingOn=True)
        self.t0 = float(start_time)
        self.fmu.setupExperiment(startTime=self.t0)
        try:
            self.fmu.enterInitializationMode()
            if parameters:
                names = list(parameters)
                self.fmu.setReal([self.vr[n] for n in names],
                                 [float(parameters[n]) for n in names])
            self.fmu.exitInitializationMode()
        except FMICallException as exc:
            # The FMU says why in its log; hand that to the user, not a traceback.
            msgs = [m for s, _, m in self.log if s in ("ERROR", "FATAL")] or [str(exc)]
            self.fmu.freeInstance()
            shutil.rmtree(self._unzip, ignore_errors=True)
            raise InputError([f"{self.path.name}: initialisation failed: {m}"
                              for m in msgs]) from None
        self._in_vr = (fmi2ValueReference * len(inputs))(*[self.vr[n] for n in inputs])
        self._in_val = (fmi2Real * len(inputs))()
        self._out_vr = (fmi2ValueReference * len(outputs))(*[self.vr[n] for n in outputs])
        self._out_val = (fmi2Real * len(outputs))()
        self.n_in, self.n_out = len(inputs), len(outputs)
        self.k = 0  # step counter: t = t0 + k*h

    def _make_callbacks(self) -> None:
        def logger(env, instance, status, category, message):
            self.log.append((_STATUS.get(status, str(status)),
                             (category or b"").decode(errors="replace"),
                             (message or b"").decode(errors="replace")))

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        libc = ctypes.CDLL(None)
        libc.calloc.restype = ctypes.c_void_p
        libc.calloc.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
        libc.free.argtypes = [ctypes.c_void_p]
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(libc.calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(libc.free)
        self.callbacks = cb
        self._logger_ref = logger  # the C side holds a pointer: keep it alive

    def get(self, names) -> list[float]:
        """Current values of the named variables."""
        return self.fmu.getReal([self.vr[n] for n in names])

    def set(self, values: dict[str, float]) -> None:
        names = list(values)
        self.fmu.setReal([self.vr[n] for n in names], [float(values[n]) for n in names])

    def step(self, inputs, h: float) -> tuple[float, ...]:
        """Set the inputs, advance one step of ``h`` (s) and return the outputs."""
        for i in range(self.n_in):
            self._in_val[i] = inputs[i]
        f = self.fmu
        f.fmi2SetReal(f.component, self._in_vr, self.n_in, self._in_val)
        t = self.t0 + self.k * h
        f.doStep(currentCommunicationPoint=t, communicationStepSize=h,
                 noSetFMUStatePriorToCurrentPoint=False)
        self.k += 1
        f.fmi2GetReal(f.component, self._out_vr, self.n_out, self._out_val)
        return tuple(self._out_val)

    def outputs(self) -> tuple[float, ...]:
        f = self.fmu
        f.fmi2GetReal(f.component, self._out_vr, self.n_out, self._out_val)
        return tuple(self._out_val)

    def close(self) -> None:
        try:
            self.fmu.terminate()
        finally:
            self.fmu.freeInstance()
            shutil.rmtree(self._unzip, ignore_errors=True)

    def __enter__(self) -> "FmuPantograph":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
