"""The vehicle under the pantograph: a third unit of the co-simulation.

A scenario's ``[vehicle]`` names an FMU with the interface of ``vehicle.mapping``: the
position of the pantograph's mounting point along the line in, the roof's motion there out
(vertical and, optionally, lateral displacement and velocity), and optionally the
pantograph's force on the roof in. :class:`VehiclePort` puts the pantograph's port on it:
a :class:`~orchestrator.coupling.PantographPort` like any other, so the master drives it
with every coupling scheme unchanged (the effects wrap it as they wrap a bare FMU). Its
``do_step(t, H)`` runs the three-unit exchange of a macro step:

1. the vehicle gets the mounting point's position at mid-step, ``x(t + H/2)`` (held over
   the step: the mid-step value is the held input of second-order accuracy), and with
   ``vehicle.reaction`` the pantograph's base force at ``t`` (the end of the last step);
   it steps from ``t`` by ``H``;
2. the pantograph's base inputs get the roof's motion over the step, the mean of its start
   and end values (the trapezoidal mean: with the held inputs of a zero-order-hold FMU,
   the held value of second-order accuracy, as the master hands the catenary's mean force
   on), the vertical displacement relative to the roof at t0 (the pantograph starts in
   static equilibrium on the roof where it is); then the pantograph steps with the contact
   force the master set.

The vehicle steps first because it depends on the pantograph only through the reaction
(through the force of the step before). In the iterative scheme the master repeats the
whole port: :meth:`VehiclePort.get_state` saves the vehicle's state with the pantograph's.

With the roof at rest (a flat, straight track) every base input stays exactly 0.0, and the
run is the fixed-base run bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from catenary_fe.errors import InputError
from orchestrator.coupling.setup import VEHICLE_COLUMNS, has_vehicle
from orchestrator.scenario import Scenario

#: pantograph.mapping fields of the base inputs a vehicle needs / may use
NEEDED_BASE = ("base_z", "base_vz")
OPTIONAL_BASE = ("base_y", "base_vy")


@dataclass(frozen=True)
class _Var:
    """A Real variable of an FMU by value reference, with the SI scale of its mapping."""

    vr: int
    scale: float


def _find(variables: list[dict], name: str, causality: str) -> int | None:
    """The value reference of Real variable ``name`` of that causality, or None."""
    if not name:
        return None
    v = next((v for v in variables if v["name"] == name), None)
    if v is None or v["causality"] != causality or v["type"] not in ("Real", "Float64"):
        return None
    return v["value_reference"]


def pantograph_base_problems(sc: Scenario, variables: list[dict], fmu_name: str) -> list[str]:
    """What stops the pantograph FMU (its ``variables``, as ``describe_variables`` gives
    them) from standing on the scenario's vehicle: each missing base input, and the base
    force output with ``vehicle.reaction``; each names the mapping key and the variable."""
    m = sc.pantograph.mapping
    p = []
    wanted = [(f, "input", "the vehicle's roof motion") for f in NEEDED_BASE]
    if sc.vehicle.reaction:
        wanted.append(("base_force", "output", "vehicle.reaction = true"))
    for fld, causality, why in wanted:
        name = getattr(m, fld)
        if _find(variables, name, causality) is None:
            have = ", ".join(v["name"] for v in variables if v["causality"] == causality)
            p.append(f"{sc.source}: pantograph.mapping.{fld}: the pantograph FMU {fmu_name} "
                     f"has no Real {causality} {name!r}, which {why} needs (a [vehicle] "
                     f"needs a pantograph with base inputs; its {causality}s: {have})")
    return p


def vehicle_problems(sc: Scenario, md, path: Path) -> list[str]:
    """What is wrong with the vehicle FMU's variables for ``vehicle.mapping`` (``md`` its
    checked model description)."""
    from orchestrator.fmi.checks import describe_variable

    variables = [describe_variable(v) for v in md.modelVariables]
    m = sc.vehicle.mapping
    wanted = [("position", "input"), ("roof_z", "output"), ("roof_vz", "output")]
    if sc.vehicle.reaction:
        wanted.append(("roof_force", "input"))
    p = []
    for fld, causality in wanted:
        name = getattr(m, fld)
        if _find(variables, name, causality) is None:
            have = ", ".join(v["name"] for v in variables if v["causality"] == causality)
            p.append(f"{sc.source}: vehicle.mapping.{fld}: the vehicle FMU {path} has no Real "
                     f"{causality} {name!r} (its {causality}s: {have or 'none'})")
    return p


def check_vehicle(sc: Scenario, pantograph_fmu, reference: bool = False,
                  several: bool = False) -> Path | None:
    """Every problem of the scenario's ``[vehicle]`` before anything runs: the FMU file and
    its mapped variables, and the pantograph FMU's base inputs (``pantograph_fmu`` opened;
    None: not checked here). Returns the vehicle FMU's path (None without a vehicle).

    Raises
    ------
    InputError
        With every problem found."""
    if not has_vehicle(sc):
        return None
    from orchestrator.fmi.builtin import resolve_fmu
    from orchestrator.fmi.checks import checked_system_fmu

    if reference:
        raise InputError(f"--reference: the monolithic reference has a fixed base; "
                         f"{sc.source} gives a [vehicle] (vehicle.fmu = {sc.vehicle.fmu!r})")
    if several:
        raise InputError(f"{sc.source}: vehicle: a [vehicle] carries one pantograph; this "
                         f"scenario has {len(sc.pantographs)}")
    problems = []
    path = None
    try:
        path = resolve_fmu(sc, pantograph=sc.vehicle, key="vehicle")
        md = checked_system_fmu(path, sc.vehicle.parameters,
                                need_state=sc.simulation.scheme == "iterative")
        problems += vehicle_problems(sc, md, path)
    except InputError as exc:
        problems += [q if q.startswith(str(sc.source)) else f"{sc.source}: vehicle: {q}"
                     for q in exc.problems]
    if pantograph_fmu is not None:
        problems += pantograph_base_problems(sc, pantograph_fmu.describe_variables(),
                                             Path(pantograph_fmu.path).name)
    if problems:
        raise InputError(problems)
    return path


def open_vehicle(sc: Scenario, path: Path):
    """The vehicle FMU opened and set up at t = 0 (in this process or a child process, as
    ``vehicle.process`` says), with its state savable for the iterative scheme."""
    from orchestrator.fmi.system import open_system_fmu

    fmu = open_system_fmu("vehicle", path, sc.vehicle.parameters, process=sc.vehicle.process,
                          call_timeout_s=sc.vehicle.call_timeout_s,
                          need_state=sc.simulation.scheme == "iterative")
    try:
        fmu.setup(0.0)
    except BaseException:
        fmu.close()
        raise
    return fmu


class VehiclePort:
    """A pantograph port standing on a vehicle (see the module doc). ``inner`` is the
    pantograph's port (an FMU), ``vehicle`` the set-up vehicle FMU, ``position(t)`` the
    mounting point's position along the line (m) at time t."""

    def __init__(self, inner, vehicle, sc: Scenario, position):
        self.inner, self.vehicle, self.position = inner, vehicle, position
        pm, vm = sc.pantograph.mapping, sc.vehicle.mapping
        pvars = inner.describe_variables()
        vvars = vehicle.describe_variables()

        def pvar(fld: str, causality: str) -> _Var | None:
            vr = _find(pvars, getattr(pm, fld), causality)
            return None if vr is None else _Var(vr, getattr(pm, f"{fld}_scale"))

        def vvar(fld: str, causality: str) -> int | None:
            return _find(vvars, getattr(vm, fld), causality)

        base = [pvar(f, "input") for f in NEEDED_BASE + OPTIONAL_BASE]
        roof = [vvar(f, "output") for f in ("roof_z", "roof_vz", "roof_y", "roof_vy")]
        # the roof outputs read and the pantograph inputs they feed (a lateral output the
        # pantograph has no input for still moves the contact point: a rigid pantograph)
        self._roof_vr = [vr for vr in roof if vr is not None]
        self._roof_at = [i for i, vr in enumerate(roof) if vr is not None]
        self._base_vr = [b.vr for b, r in zip(base, roof) if b is not None and r is not None]
        self._base_per = [1.0 / b.scale for b, r in zip(base, roof)
                          if b is not None and r is not None]
        self._base_at = [i for i, (b, r) in enumerate(zip(base, roof))
                         if b is not None and r is not None]
        self.lateral = roof[2] is not None
        self._pos_vr = [vvar("position", "input")]
        self.reaction = sc.vehicle.reaction
        self._force_vr = [vvar("roof_force", "input")] if self.reaction else None
        fo = pvar("base_force", "output")
        self._base_force = fo
        lat = pvar("head_lateral", "output")
        self._head_y = lat if lat is not None and base[2] is not None else None
        self._roof = self._read_roof()
        self._z0 = self._roof[0]
        self._held = [0.0] * 4  # the base inputs over the last step (SI, as set)
        self._F_base = self._read_base_force()

    # ------------------------------------------------------------------ reading
    def _read_roof(self) -> list[float]:
        """The roof's motion now: [z, vz, y, vy] (0 where the FMU has no such output)."""
        out = [0.0] * 4
        for i, v in zip(self._roof_at, self.vehicle.get_real(self._roof_vr)):
            out[i] = v
        return out

    def _read_base_force(self) -> float:
        if self._base_force is None:
            return float("nan")
        return self.inner.get_real([self._base_force.vr])[0] * self._base_force.scale

    def _head_lateral(self) -> float:
        if self._head_y is None:
            return self._roof[2]
        return self.inner.get_real([self._head_y.vr])[0] * self._head_y.scale

    def base_record(self) -> list[float]:
        """What the run folder records now: the roof's vertical displacement (relative to
        t0) and velocity, its lateral displacement and velocity, the pantograph's force on
        it, and last the head's lateral position (for the contact point on the strip)."""
        r = self._roof
        return [r[0] - self._z0, r[1], r[2], r[3], self._read_base_force(),
                self._head_lateral()]

    # ------------------------------------------------------------------ the port
    def __getattr__(self, name: str):  # close, path, sha256, set_real ... of the pantograph
        return getattr(self.inner, name)

    def set_contact_force(self, F_N: float) -> None:
        self.inner.set_contact_force(F_N)

    def do_step(self, t_s: float, h_s: float) -> None:
        veh = self.vehicle
        veh.set_real(self._pos_vr, [self.position(t_s + 0.5 * h_s)])
        if self.reaction:
            veh.set_real(self._force_vr, [self._F_base])
        start = self._roof
        veh.do_step(t_s, h_s)
        end = self._read_roof()
        held = [0.5 * (a + b) for a, b in zip(start, end)]
        held[0] -= self._z0
        self._held = held
        if self._base_vr:
            self.inner.set_real(self._base_vr, [held[i] * s for i, s in
                                                zip(self._base_at, self._base_per)])
        self.inner.do_step(t_s, h_s)
        self._roof = end
        if self.reaction:
            self._F_base = self._read_base_force()

    def head(self) -> tuple[float, float]:
        return self.inner.head()

    def get_state(self) -> object:
        return (self.inner.get_state(), self.vehicle.get_state(),
                (list(self._roof), list(self._held), self._F_base))

    def set_state(self, s: object) -> None:
        inner, veh, (roof, held, F) = s
        self.inner.set_state(inner)
        self.vehicle.set_state(veh)
        self._roof, self._held, self._F_base = list(roof), list(held), F

    def free_state(self, s: object) -> None:
        self.inner.free_state(s[0])
        self.vehicle.free_state(s[1])


def on_vehicle(sc: Scenario, fmu, vehicle, setup):
    """The pantograph's port on the scenario's vehicle (``fmu`` itself without one)."""
    if vehicle is None:
        return fmu
    kin = setup.kin
    off = setup.pantographs[0].offset_m
    return VehiclePort(fmu, vehicle, sc, lambda t: kin.position(t) - off)


def vehicle_summary(sc: Scenario, setup, r, port) -> dict:
    """The summary's ``vehicle`` entry: that a vehicle carried the pantograph, which FMU,
    whether the reaction went back onto it and its lateral motion onto the strip, and the
    base motion over the evaluation window (the run folder's :data:`VEHICLE_COLUMNS`)."""
    import numpy as np

    x = r.pcol(0, "x_m")
    w = (x >= setup.window_m[0]) & (x <= setup.window_m[1])
    z = r.col("base_z_m")[w]
    y = r.col("base_y_m")[w]
    return {"present": True, "fmu": sc.vehicle.fmu, "reaction": bool(sc.vehicle.reaction),
            "lateral": bool(getattr(port, "lateral", False)),
            "columns": list(VEHICLE_COLUMNS),
            "base_z_std_m": float(np.std(z)) if z.size else None,
            "base_z_max_abs_m": float(np.max(np.abs(z))) if z.size else None,
            "base_y_max_abs_m": float(np.max(np.abs(y))) if y.size else None}


__all__ = ["VehiclePort", "vehicle_summary", "check_vehicle", "open_vehicle", "on_vehicle",
           "pantograph_base_problems", "vehicle_problems"]
