"""A system of FMI 2.0 co-simulation FMUs with fixed-step coupling: the master behind
``pcsim run FILE.ssp`` and the check that the catenary FMU reproduces the built-in stepper.

Each FMU is a :class:`SystemFMU` (the checked in-process FMU, variables by value
reference); the connections copy an output onto an input between steps. ``gauss-seidel``
steps the FMUs one after another in the given order, each reading its inputs from what the
ones before it just produced (pcsim's default: catenary first, then the pantograph with the
force the catenary produced); ``jacobi-held`` steps them all from the same instant, each
holding over the step the inputs it was given at its start (what the fixed-step algorithms of
libcosim, ecos and fmpy do). It is not the scenario scheme ``jacobi`` of pcsim's own master
(``orchestrator/coupling/master.py``), which hands the pantograph the force extrapolated from
past steps: with the catenary FMU's ``contact_force_next`` connected to the pantograph,
``jacobi-held`` gives that scheme's answer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from catenary_fe.errors import InputError, PcsimError
from orchestrator.fmi.checked import CoSimFMU
from orchestrator.fmi.checks import check_description

SCHEMES = ("gauss-seidel", "jacobi-held")


def scheme_problem(scheme, where: str) -> str:
    """The message for ``where = scheme``, not one of :data:`SCHEMES` (``jacobi``, pcsim's
    extrapolating scheme, named apart)."""
    msg = f"{where}={scheme}: an FMU system takes gauss-seidel or jacobi-held"
    if scheme == "jacobi":
        msg += (" ('jacobi' is the scenario scheme of pcsim's own master, which extrapolates "
                "the force handed to the pantograph; an FMU system holds its inputs over a "
                "step, as libcosim does: jacobi-held)")
    return msg


@dataclass(frozen=True)
class Connection:
    """``src.var`` (an output) drives ``dst.var`` (an input) between steps."""

    src: str
    src_var: str
    dst: str
    dst_var: str


class SystemFMU(CoSimFMU):
    """One FMU instance in a system, its Real variables set and read by value reference
    (:meth:`value_reference` finds one by name).

    The in-process FMU of :class:`~orchestrator.fmi.checked.CoSimFMU` without a pantograph
    mapping: the same archive and model-description checks before any of its code runs
    (:func:`~orchestrator.fmi.checks.check_description`, plus the start values' names),
    the same extraction, log capture and FMI error reports."""

    @classmethod
    def open(cls, name: str, path: Path,
             parameters: dict[str, float] | None = None) -> "SystemFMU":
        """Check the FMU and load its library as component ``name`` (its FMI instance
        name); ``parameters`` (variable name -> value, FMU units) are set by :meth:`setup`
        before initialisation, as an Integer where the variable is one.

        Raises
        ------
        InputError
            With every problem found in the file, the archive and the parameter names.
        """
        path = Path(path)
        params = dict(parameters or {})
        md, problems = check_description(path)
        if md is not None:
            types = {v.name: v.type for v in md.modelVariables}
            problems += [f"{path}: parameter '{k}': no such variable" for k in params
                         if k not in types]
        if problems:
            raise InputError(problems)
        self = cls.load(path, md, instance_name=name)
        self.name = name
        self._reals = {k: float(v) for k, v in params.items() if types[k] != "Integer"}
        self._integers = {k: int(v) for k, v in params.items() if types[k] == "Integer"}
        return self

    def setup(self, t0: float) -> None:
        """Instantiate and initialise at ``t0`` (s) with the parameters given to
        :meth:`open`."""
        self.initialise(t0, self._reals, self._integers)


def run_system(fmus: dict[str, SystemFMU], connections: list[Connection], *, step_s: float,
               t_end_s: float, scheme: str = "gauss-seidel", order: list[str] | None = None,
               record: list[tuple[str, str]] = ()) -> dict[str, np.ndarray]:
    """Step the (set-up) FMUs from t = 0 to ``t_end_s`` at ``step_s``; returns ``t_s`` and each
    recorded ``"fmu.var"`` (one row per step, the first at t = 0)."""
    if scheme not in SCHEMES:
        raise InputError(scheme_problem(scheme, "scheme"))
    order = list(order or fmus)
    n = int(round(t_end_s / step_s))
    wires = {name: ([], [], []) for name in fmus}  # dst -> (src fmu, src vr, dst vr)
    for c in connections:
        wires[c.dst][0].append(c.src)
        wires[c.dst][1].append(fmus[c.src].value_reference(c.src_var))
        wires[c.dst][2].append(fmus[c.dst].value_reference(c.dst_var))
    rec = [(f, fmus[f].value_reference(v)) for f, v in record]
    out = np.full((n + 1, 1 + len(rec)), np.nan)

    def snapshot(row):
        row[0] = t
        for i, (f, vr) in enumerate(rec):
            row[1 + i] = fmus[f].get_real([vr])[0]

    def feed(name):
        srcs, svrs, dvrs = wires[name]
        if dvrs:
            vals = [fmus[s].get_real([vr])[0] for s, vr in zip(srcs, svrs)]
            fmus[name].set_real(dvrs, vals)

    t = 0.0
    snapshot(out[0])
    for k in range(n):
        t = k * step_s
        try:
            if scheme == "jacobi-held":
                feeds = {name: [fmus[s].get_real([vr])[0] for s, vr in zip(*wires[name][:2])]
                         for name in order}
                for name in order:
                    if feeds[name]:
                        fmus[name].set_real(wires[name][2], feeds[name])
                for name in order:
                    fmus[name].do_step(t, step_s)
            else:
                for name in order:
                    feed(name)
                    fmus[name].do_step(t, step_s)
        except Exception as exc:  # FmuError for an Error/Fatal status, and any other failure
            raise PcsimError(f"FMU system: step at t = {t:.6g} s failed: {exc}") from None
        t = (k + 1) * step_s
        snapshot(out[k + 1])
        if not all(math.isfinite(v) for v in out[k + 1]):
            raise PcsimError(f"FMU system: non-finite output at t = {t:.6g} s")
    res = {"t_s": out[:, 0]}
    for i, (f, v) in enumerate(record):
        res[f"{f}.{v}"] = out[:, 1 + i]
    return res
