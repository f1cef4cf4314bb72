"""A system of FMI 2.0 co-simulation FMUs with fixed-step coupling: the master behind
``pcsim run FILE.ssp`` and the check that the catenary FMU reproduces the built-in stepper.

Each FMU is a :class:`SystemFMU` (fmpy's low-level ``FMU2Slave``, variables by name); the
connections copy an output onto an input between steps. ``gauss-seidel`` steps the FMUs one
after another in the given order, each reading its inputs from what the ones before it just
produced (pcsim's default: catenary first, then the pantograph with the force the catenary
produced); ``jacobi`` steps them all from the same instant (what libcosim's fixed-step
algorithm does).
"""

from __future__ import annotations

import math
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from catenary_fe.errors import InputError, PcsimError
from orchestrator.interrupts import fmu_call


@dataclass(frozen=True)
class Connection:
    """``src.var`` (an output) drives ``dst.var`` (an input) between steps."""

    src: str
    src_var: str
    dst: str
    dst_var: str


class SystemFMU:
    """One FMU instance in a system, with Real variables read and set by name."""

    def __init__(self, name: str, path: Path, parameters: dict[str, float] | None = None):
        import fmpy
        from fmpy.fmi2 import FMU2Slave

        self.name, self.path = name, Path(path)
        md = fmpy.read_model_description(str(self.path))
        if md.coSimulation is None:
            raise InputError(f"{self.path}: not a co-simulation FMU")
        self._vars = {v.name: v for v in md.modelVariables}
        self._unzip = tempfile.mkdtemp(prefix="pcsim_sys_")
        fmpy.extract(str(self.path), self._unzip)
        self._fmu = FMU2Slave(guid=md.guid, unzipDirectory=self._unzip,
                              modelIdentifier=md.coSimulation.modelIdentifier,
                              instanceName=name)
        self._params = dict(parameters or {})
        bad = [k for k in self._params if k not in self._vars]
        if bad:
            self.close()
            raise InputError([f"{self.path}: parameter '{k}': no such variable" for k in bad])

    def vr(self, var: str) -> int:
        v = self._vars.get(var)
        if v is None:
            raise InputError(f"{self.path}: no variable '{var}' (have: "
                             f"{', '.join(self._vars)})")
        return v.valueReference

    def setup(self, t0: float) -> None:
        self._fmu.instantiate()
        self._fmu.setupExperiment(startTime=t0)
        for k, val in self._params.items():
            v = self._vars[k]
            if v.type == "Integer":
                self._fmu.setInteger([v.valueReference], [int(val)])
            else:
                self._fmu.setReal([v.valueReference], [float(val)])
        self._fmu.enterInitializationMode()
        self._fmu.exitInitializationMode()

    def get(self, vrs: list[int]) -> list[float]:
        with fmu_call:  # a signal inside the FMU's code is raised after it (interrupts)
            return self._fmu.getReal(vrs)

    def set(self, vrs: list[int], values: list[float]) -> None:
        with fmu_call:
            self._fmu.setReal(vrs, values)

    def do_step(self, t: float, h: float) -> None:
        with fmu_call:
            self._fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)

    def close(self) -> None:
        fmu, self._fmu = getattr(self, "_fmu", None), None
        try:
            if fmu is not None:
                try:
                    fmu.terminate()
                    fmu.freeInstance()
                except Exception:
                    pass
                fmu.freeLibrary()
        finally:
            shutil.rmtree(self._unzip, ignore_errors=True)


def run_system(fmus: dict[str, SystemFMU], connections: list[Connection], *, step_s: float,
               t_end_s: float, scheme: str = "gauss-seidel", order: list[str] | None = None,
               record: list[tuple[str, str]] = ()) -> dict[str, np.ndarray]:
    """Step the (set-up) FMUs from t = 0 to ``t_end_s`` at ``step_s``; returns ``t_s`` and each
    recorded ``"fmu.var"`` (one row per step, the first at t = 0)."""
    if scheme not in ("gauss-seidel", "jacobi"):
        raise InputError(f"scheme must be gauss-seidel or jacobi, got {scheme!r}")
    order = list(order or fmus)
    n = int(round(t_end_s / step_s))
    wires = {name: ([], [], []) for name in fmus}  # dst -> (src fmu, src vr, dst vr)
    for c in connections:
        wires[c.dst][0].append(c.src)
        wires[c.dst][1].append(fmus[c.src].vr(c.src_var))
        wires[c.dst][2].append(fmus[c.dst].vr(c.dst_var))
    rec = [(f, fmus[f].vr(v)) for f, v in record]
    out = np.full((n + 1, 1 + len(rec)), np.nan)

    def snapshot(row):
        row[0] = t
        for i, (f, vr) in enumerate(rec):
            row[1 + i] = fmus[f].get([vr])[0]

    def feed(name):
        srcs, svrs, dvrs = wires[name]
        if dvrs:
            vals = [fmus[s].get([vr])[0] for s, vr in zip(srcs, svrs)]
            fmus[name].set(dvrs, vals)

    t = 0.0
    snapshot(out[0])
    for k in range(n):
        t = k * step_s
        try:
            if scheme == "jacobi":
                feeds = {name: [fmus[s].get([vr])[0] for s, vr in zip(*wires[name][:2])]
                         for name in order}
                for name in order:
                    if feeds[name]:
                        fmus[name].set(wires[name][2], feeds[name])
                for name in order:
                    fmus[name].do_step(t, step_s)
            else:
                for name in order:
                    feed(name)
                    fmus[name].do_step(t, step_s)
        except Exception as exc:  # fmpy raises FMICallException for Error/Fatal
            raise PcsimError(f"FMU system: step at t = {t:.6g} s failed: {exc}") from None
        t = (k + 1) * step_s
        snapshot(out[k + 1])
        if not all(math.isfinite(v) for v in out[k + 1]):
            raise PcsimError(f"FMU system: non-finite output at t = {t:.6g} s")
    res = {"t_s": out[:, 0]}
    for i, (f, v) in enumerate(record):
        res[f"{f}.{v}"] = out[:, 1 + i]
    return res
