"""The coupled system of a scenario as an SSP 1.0 package, and back.

:func:`export_ssp` writes ``FILE.ssp``: the pantograph FMU and the catenary FMU (built from the
scenario) under ``resources/``, and ``SystemStructure.ssd`` (valid against the SSP 1.0 schema)
with both components, their connectors in each FMU's own units, the three connections (head
displacement and velocity to the catenary, and back the catenary's ``contact_force_next``, the
force pcsim's ``jacobi`` scheme would hand the pantograph, so that a master stepping both FMUs
from the same instant with held inputs, as libcosim, ecos and fmpy do, gives that scheme's
answer), the parameter values of both components in one parameter set named
:data:`PARAMETER_SET`, the units, the run's stop time as the default experiment, and pcsim's
own settings (step, scheme, the schemes the connections are made for, evaluation window) in an
``org.pcsim.run`` annotation that other tools ignore. The catenary's contact position and
end-of-step force are connectors too, so a tool's record has them.

With a ``[vehicle]`` the vehicle FMU is a third component, wired as the master wires it
(:func:`_vehicle_part`): the catenary's ``position_ahead`` (half a macro step ahead) to its
position, its roof motion (less the roof's height at t0) to the pantograph's base inputs,
and with ``vehicle.reaction`` the pantograph's base force back; the track is the vehicle
FMU's own generator, from its parameters in the set.

A pantograph whose mapping scales or offsets its variables (a C FMU in kN, one in mm) gets
that mapping as an ``ssc:LinearTransformation`` on each affected connection, with
``suppressUnitConversion="true"`` (the transformation is the whole conversion, so a tool that
also converts units does not convert twice). The pantograph FMU goes through the same checks
as ``pcsim run`` (:func:`orchestrator.fmi.checks.check_fmu`) before anything is written; a
refused export leaves no package behind.

:func:`read_ssp` reads such a package (or any SSP 1.0 package of FMU components) into a
:class:`SspSystem`, which ``pcsim run FILE.ssp`` (:func:`run_ssp`) steps with
:mod:`orchestrator.fmi.system`: each connection from the output to the input with the
conversion the package implies (connector units through ``ssd:Units``, then an
``ssc:LinearTransformation``), anything it cannot apply refused naming the connection; the
package is untrusted input (archive checks, sources inside the package, FMUs checked before
they run and, unless built-in, run in a child process; docs/interop.md).
"""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree as ET

from catenary_fe.errors import InputError

PCSIM_ANNOTATION = "org.pcsim.run"
SSD_NS = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC_NS = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
#: the namespace of the element inside the ``org.pcsim.run`` annotation (``ssc:Annotation`` is
#: element-only: the settings are the JSON text of a ``pcsim:Run`` child)
PCSIM_NS = "urn:org.pcsim:ssp:run:1"
#: the one parameter set of every component: ``ecos simulate --parameterSet pcsim`` (ecos
#: applies a set only when it is named), libcosim (its default set is each component's first,
#: and this is the only one), fmpy's ``read_ssd`` (``parameterBindings[0].parameterValues[0]``)
PARAMETER_SET = "pcsim"
# unit -> (kg, m, s exponents, factor to SI) of the units pcsim knows (orchestrator.fmi.checks)
_UNIT_DEFS = {"N": (1, 1, -2, 1.0), "kN": (1, 1, -2, 1000.0), "m": (0, 1, 0, 1.0),
              "mm": (0, 1, 0, 1.0e-3), "m/s": (0, 1, -1, 1.0), "mm/s": (0, 1, -1, 1.0e-3)}
# the prefixes matter: ecos looks its elements up by their prefixed names (ssd:, ssc:, ssv:)
for _prefix, _uri in (("ssd", SSD_NS), ("ssc", SSC_NS), ("ssv", SSV_NS), ("pcsim", PCSIM_NS)):
    ET.register_namespace(_prefix, _uri)

@dataclass(frozen=True)
class SspComponent:
    name: str
    fmu: Path  # extracted into the package's temporary folder
    parameters: dict[str, float]
    source: str = ""  # the component's source in the package


@dataclass(frozen=True)
class SspSystem:
    """What ``pcsim run FILE.ssp`` needs: components, connections (output to input, each
    with the conversion the package implies), timing, evaluation."""

    components: tuple[SspComponent, ...]
    connections: tuple  # orchestrator.fmi.system.Connection, output -> input
    stop_time_s: float
    settings: dict  # the org.pcsim.run annotation

def _checked_pantograph(sc, pan_fmu: Path):
    """The pantograph FMU's model description, after the checks ``pcsim run`` makes (FMI
    version, co-simulation, platform binary, each mapped variable's existence, type,
    causality and unit, each scenario parameter); every problem in one InputError."""
    from orchestrator.fmi.checks import check_fmu

    pan = sc.pantograph
    md, problems = check_fmu(pan_fmu, pan.mapping, pan.parameters,
                             need_state=sc.simulation.scheme == "iterative")
    if problems:
        raise InputError([f"export-ssp: {q}" for q in problems])
    return md


def _head_offset_m(sc) -> float:
    """Where the FMU's head-displacement zero lies in the wire's frame: the mapping's offset,
    or 0 when the FMU takes the initial position (it then starts where the master puts it);
    otherwise only a run of the FMU tells, and the export refuses."""
    m = sc.pantograph.mapping
    if m.head_displacement_offset_m is not None:
        return float(m.head_displacement_offset_m)
    if not m.initial_position:
        raise InputError(f"{sc.source}: pantograph.mapping.head_displacement_offset_m: needed "
                         "to export an FMU without pantograph.mapping.initial_position (where "
                         "its head starts is known only by running it; an SSP connection "
                         "needs the offset of its head frame, in m)")
    return 0.0


def _unit_definition(unit: str, md) -> tuple[int, int, int, float, float] | None:
    """(kg, m, s, factor, offset) of a unit: pcsim's table, else the FMU's own BaseUnit."""
    if unit in _UNIT_DEFS:
        return (*_UNIT_DEFS[unit], 0.0)
    for u in md.unitDefinitions:
        b = u.baseUnit
        if u.name == unit and b is not None and not (b.A or b.K or b.mol or b.cd or b.rad):
            return b.kg, b.m, b.s, float(b.factor), float(b.offset)
    return None


def _transformation(factor: float, offset: float = 0.0) -> dict[str, str] | None:
    """The attributes of an ``ssc:LinearTransformation`` (end = factor * start + offset),
    None for the identity."""
    if factor == 1.0 and offset == 0.0:
        return None
    return {"factor": repr(float(factor)), "offset": repr(float(offset))}


def _q(ns: str, tag: str) -> str:
    return f"{{{ns}}}{tag}"


def _ssd_xml(name: str, components, connections, units: dict, stop_time_s: float,
             settings: dict) -> bytes:
    """``SystemStructure.ssd``, its elements in the SSP 1.0 schema's order.

    ``components``: (name, source, [(connector, kind, unit or None)], {parameter: value}, a
    value an ``int`` for an Integer variable, written as ``ssv:Integer``);
    ``connections``: (start, start connector, end, end connector, transformation or None);
    ``units``: name -> (kg, m, s, factor, offset)."""
    D, C, V = (lambda t: _q(SSD_NS, t)), (lambda t: _q(SSC_NS, t)), (lambda t: _q(SSV_NS, t))
    root = ET.Element(D("SystemStructureDescription"), {"version": "1.0", "name": name,
                                                        "generationTool": "pcsim"})
    system = ET.SubElement(root, D("System"), {"name": "pantograph_catenary"})
    elements = ET.SubElement(system, D("Elements"))
    for cname, source, conns, params in components:
        comp = ET.SubElement(elements, D("Component"), {
            "name": cname, "type": "application/x-fmu-sharedlibrary", "source": source})
        cons = ET.SubElement(comp, D("Connectors"))
        for var, kind, unit in conns:
            con = ET.SubElement(cons, D("Connector"), {"name": var, "kind": kind})
            ET.SubElement(con, C("Real"), {"unit": unit} if unit else {})
        binding = ET.SubElement(ET.SubElement(comp, D("ParameterBindings")),
                                D("ParameterBinding"))
        pset = ET.SubElement(ET.SubElement(binding, D("ParameterValues")), V("ParameterSet"),
                             {"version": "1.0", "name": PARAMETER_SET})
        plist = ET.SubElement(pset, V("Parameters"))
        for pname, value in params.items():  # an int: an Integer variable (_typed_values)
            par = ET.SubElement(plist, V("Parameter"), {"name": pname})
            if isinstance(value, int) and not isinstance(value, bool):
                ET.SubElement(par, V("Integer"), {"value": str(value)})
            else:
                ET.SubElement(par, V("Real"), {"value": repr(float(value))})
    cons = ET.SubElement(system, D("Connections"))
    for a, av, b, bv, lt in connections:
        attrs = {"startElement": a, "startConnector": av, "endElement": b, "endConnector": bv}
        if lt is not None:
            attrs["suppressUnitConversion"] = "true"  # the transformation is the conversion
        con = ET.SubElement(cons, D("Connection"), attrs)
        if lt is not None:
            ET.SubElement(con, C("LinearTransformation"), lt)
    ann = ET.SubElement(ET.SubElement(system, D("Annotations")), C("Annotation"),
                        {"type": PCSIM_ANNOTATION})
    ET.SubElement(ann, _q(PCSIM_NS, "Run")).text = json.dumps(settings)
    units_el = ET.SubElement(root, D("Units"))
    for uname, (kg, m, s, factor, offset) in units.items():
        u = ET.SubElement(units_el, C("Unit"), {"name": uname})
        attrs = {k: str(v) for k, v in (("kg", kg), ("m", m), ("s", s)) if v}
        if factor != 1.0:
            attrs["factor"] = repr(float(factor))
        if offset:
            attrs["offset"] = repr(float(offset))
        ET.SubElement(u, C("BaseUnit"), attrs)
    ET.SubElement(root, D("DefaultExperiment"), {"startTime": "0.0",
                                                 "stopTime": repr(float(stop_time_s))})
    ET.indent(root)
    return ET.tostring(root, encoding="utf-8", xml_declaration=True)


def _typed_values(values: dict, md) -> dict:
    """Parameter values as the SSD writes them: ``int`` for an Integer variable of the FMU
    (``ssv:Integer``), ``float`` otherwise (``ssv:Real``)."""
    from orchestrator.fmi.checks import value_type

    types = {v.name: value_type(v) for v in md.modelVariables}
    return {k: int(v) if types.get(k) == "Integer" else float(v) for k, v in values.items()}


def _declared_unit(md, var: str, si: str, scale: float = 1.0) -> str | None:
    """The unit of FMU variable ``var``: its declared one; else the SI one its mapping
    implies (a scale of +-1); else None."""
    v = next(v for v in md.modelVariables if v.name == var)
    unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None)
    return unit or (si if abs(scale) == 1.0 else None)


@dataclass(frozen=True)
class _VehiclePart:
    """The vehicle component of a package: its FMU, connectors, parameter values, the
    pantograph's base connectors, the connections to and from it, the roof at t0."""

    fmu: Path
    conns: list
    params: dict
    pan_conns: list
    connections: list
    z0_m: float


def _vehicle_part(sc, setup, pan_md, pan_name: str) -> _VehiclePart:
    """The ``[vehicle]`` as a component, wired as :class:`~orchestrator.coupling.vehicle.
    VehiclePort` wires it: the catenary's ``position_ahead`` (the contact point half a macro
    step ahead, less the pantograph's offset) to the vehicle's position; the roof's
    displacement (less its value at t0, which the vehicle FMU is opened here once to read)
    and velocity, vertical and, where both FMUs have them, lateral, to the pantograph's base
    inputs (in its units: the mapping's scales as transformations); with ``vehicle.reaction``
    the pantograph's base force to the roof force. The roof motion is the vehicle's output
    at the step's start, held over the step (a parallel master has no later value), where
    pcsim's master hands the mean over the step. The track is the vehicle FMU's own: its
    generator's parameters go into the parameter set like any other.

    Raises
    ------
    InputError
        With every problem of the vehicle FMU, its mapping and the pantograph's base inputs
        (those ``pcsim run`` finds)."""
    from orchestrator.coupling.vehicle import (
        NEEDED_BASE,
        OPTIONAL_BASE,
        open_vehicle,
        pantograph_base_problems,
        vehicle_problems,
    )
    from orchestrator.fmi.builtin import resolve_fmu
    from orchestrator.fmi.checks import check_description, describe_variable, parameter_problems

    problems = []
    path = md = None
    try:  # the file, its parameters and its mapped variables: every problem at once
        path = resolve_fmu(sc, pantograph=sc.vehicle, key="vehicle")
        md, found = check_description(path)
        if md is not None:
            found += parameter_problems(path, md, sc.vehicle.parameters)
        problems += [f"{sc.source}: vehicle: {q}" for q in found]
        if md is not None:
            problems += vehicle_problems(sc, md, path)
    except InputError as exc:
        problems += [q if q.startswith(str(sc.source)) else f"{sc.source}: vehicle: {q}"
                     for q in exc.problems]
    pan_vars = [describe_variable(v) for v in pan_md.modelVariables]
    problems += pantograph_base_problems(sc, pan_vars, pan_name)
    if problems:
        raise InputError([f"export-ssp: {q}" for q in problems])
    pm, vm = sc.pantograph.mapping, sc.vehicle.mapping

    def has(variables, name: str, causality: str) -> bool:
        return any(v["name"] == name and v["causality"] == causality
                   and v["type"] in ("Real", "Float64") for v in variables)

    veh_vars = [describe_variable(v) for v in md.modelVariables]
    fmu = open_vehicle(sc, path)
    try:
        z0 = fmu.get_real([fmu.value_reference(vm.roof_z)])[0]
    finally:
        fmu.close()
    conns = [(vm.position, "input", _declared_unit(md, vm.position, "m"))]
    pan_conns, connections = [], []
    si = {"base_z": "m", "base_vz": "m/s", "base_y": "m", "base_vy": "m/s"}
    for fld, roof in zip(NEEDED_BASE + OPTIONAL_BASE, ("roof_z", "roof_vz", "roof_y", "roof_vy")):
        out, inp = getattr(vm, roof), getattr(pm, fld)
        if not (has(veh_vars, out, "output") and has(pan_vars, inp, "input")):
            continue  # as the master: a lateral motion the pantograph cannot take is not wired
        scale = getattr(pm, f"{fld}_scale")
        conns.append((out, "output", _declared_unit(md, out, si[fld])))
        pan_conns.append((inp, "input", _declared_unit(pan_md, inp, si[fld], scale)))
        offset = -z0 / scale if fld == "base_z" else 0.0  # relative to the roof at t0
        connections.append(("vehicle", out, "pantograph", inp,
                            _transformation(1.0 / scale, offset)))
    off = setup.pantographs[0].offset_m
    connections.append(("catenary", "position_ahead", "vehicle", vm.position,
                        _transformation(1.0, -off)))
    if sc.vehicle.reaction:
        scale = pm.base_force_scale
        conns.append((vm.roof_force, "input", _declared_unit(md, vm.roof_force, "N")))
        pan_conns.append((pm.base_force, "output",
                          _declared_unit(pan_md, pm.base_force, "N", scale)))
        connections.append(("pantograph", pm.base_force, "vehicle", vm.roof_force,
                            _transformation(scale)))
    return _VehiclePart(path, conns, _typed_values(sc.vehicle.parameters, md), pan_conns,
                        connections, float(z0))


def export_ssp(sc, out_path: Path, *, speed_kmh: float | None = None) -> Path:
    """Write the scenario's coupled system as an SSP package; returns its path.

    Checks come first (the output name, one pantograph, the pantograph FMU as ``pcsim run``
    checks it, the mapping's head offset, the vehicle's FMU and the base inputs); the package
    is written to a temporary file next to ``out_path`` and renamed into place, so a failed
    export leaves no file behind."""
    from orchestrator.scenario import one_pantograph

    out_path = Path(out_path)
    if out_path.suffix != ".ssp":
        raise InputError(f"--out {out_path}: an SSP package's name ends in .ssp")
    one_pantograph(sc, "export-ssp")  # the system has one pantograph component
    from orchestrator.scenario.track import refuse_track

    refuse_track(sc, "export-ssp")  # the catenary FMU models a straight line in the open

    from orchestrator.coupling import prepare
    from orchestrator.coupling.setup import has_vehicle
    from orchestrator.fmi.builtin import resolve_fmu
    from orchestrator.fmi.checks import check_description
    from orchestrator.interop.catenary_fmu import build_catenary_fmu, setup_data

    pan_fmu = resolve_fmu(sc)
    md = _checked_pantograph(sc, pan_fmu)
    offset = _head_offset_m(sc)
    m = sc.pantograph.mapping
    by_name = {v.name: v for v in md.modelVariables}

    def fmu_unit(var: str, si: str, scale: float) -> str | None:
        """The FMU's declared unit; else the SI one the mapping implies (a scale of +-1)."""
        v = by_name[var]
        unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None)
        return unit or (si if abs(scale) == 1.0 else None)

    setup = prepare(sc, speed_kmh)
    data, _ = setup_data(sc, speed_kmh)
    vehicle = _vehicle_part(sc, setup, md, pan_fmu.name) if has_vehicle(sc) else None
    pan_params = dict(sc.pantograph.parameters)
    if m.static_force:
        pan_params[m.static_force] = sc.pantograph.static_force_N / m.static_force_scale
    if m.initial_position:  # in the FMU's frame, as pcsim run hands it over
        pan_params[m.initial_position] = (setup.z_head0_m - offset) / m.initial_position_scale
    # the FMU starts in equilibrium under the static force (in its own units)
    pan_params[m.contact_force] = sc.pantograph.static_force_N / m.contact_force_scale
    pan_params = _typed_values(pan_params, md)
    sim = sc.simulation
    # the connections are made for a parallel master with held inputs (jacobi-held): the
    # pantograph is fed contact_force_next, the force pcsim's jacobi scheme would hand it
    settings = {"macro_step_s": sim.macro_step_s, "scheme": "jacobi-held",
                "schemes": ["jacobi-held"],
                "sequence": ["catenary", "pantograph"], "window_m": list(setup.window_m),
                "lowpass_hz": sc.output.lowpass_hz, "speed_kmh": setup.kin.speed_m_s * 3.6,
                "scenario": sc.name, "record": {"contact_force_N": "catenary.contact_force_end",
                                                "x_m": "catenary.position"}}
    pan_conns = [
        (m.contact_force, "input", fmu_unit(m.contact_force, "N", m.contact_force_scale)),
        (m.head_displacement, "output",
         fmu_unit(m.head_displacement, "m", m.head_displacement_scale)),
        (m.head_velocity, "output", fmu_unit(m.head_velocity, "m/s", m.head_velocity_scale))]
    units = {}
    for var, _, unit in pan_conns:
        if unit and unit not in units:
            d = _unit_definition(unit, md)
            if d is not None:
                units[unit] = d
    pan_conns = [(v, k, u if u in units else None) for v, k, u in pan_conns]
    cat_conns = [("head_displacement", "input", "m"), ("head_velocity", "input", "m/s"),
                 ("contact_force", "output", "N"), ("contact_force_next", "output", "N"),
                 ("contact_force_end", "output", "N"), ("position", "output", "m")]
    cat_params = {"speed_kmh": data["speed_kmh"]}
    if vehicle is not None:  # the base inputs in the pantograph's units, as the head's
        for var, _, unit in vehicle.pan_conns:
            if unit and unit not in units:
                d = _unit_definition(unit, md)
                if d is not None:
                    units[unit] = d
        pan_conns += [(v, k, u if u in units else None) for v, k, u in vehicle.pan_conns]
        cat_conns.append(("position_ahead", "output", "m"))
        # the mid-step position the master hands the vehicle: x(t + H/2)
        cat_params["position_lead_s"] = 0.5 * sim.macro_step_s
        settings["sequence"] = ["vehicle", "catenary", "pantograph"]
        settings["vehicle"] = {"roof_z0_m": vehicle.z0_m, "reaction": bool(sc.vehicle.reaction)}
    for u in ("N", "m", "m/s"):
        units.setdefault(u, (*_UNIT_DEFS[u], 0.0))
    # the mapping as connection transformations: z_wire = offset + scale * z_FMU,
    # v_wire = scale * v_FMU, F_FMU = F_N / contact_force_scale
    connections = [
        ("pantograph", m.head_displacement, "catenary", "head_displacement",
         _transformation(m.head_displacement_scale, offset)),
        ("pantograph", m.head_velocity, "catenary", "head_velocity",
         _transformation(m.head_velocity_scale)),
        ("catenary", "contact_force_next", "pantograph", m.contact_force,
         _transformation(1.0 / m.contact_force_scale))]
    if vehicle is not None:
        connections += vehicle.connections

    out_path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="pcsim_ssp_") as tmp:
        cat_fmu = build_catenary_fmu(sc, Path(tmp), speed_kmh)
        cmd, problems = check_description(cat_fmu)
        if problems:  # our own build: a failure here is a bug, still named cleanly
            raise InputError([f"export-ssp: {q}" for q in problems])
        components = [
            ("pantograph", f"resources/{pan_fmu.name}", pan_conns, pan_params),
            ("catenary", f"resources/{cat_fmu.name}", cat_conns, cat_params)]
        if vehicle is not None:
            components.append(("vehicle", f"resources/{vehicle.fmu.name}", vehicle.conns,
                               vehicle.params))
        ssd = _ssd_xml(f"pcsim_{sc.name}", components, connections, units, setup.t_end_s,
                       settings)
        fd, part = tempfile.mkstemp(prefix=f".{out_path.name}.", suffix=".part",
                                    dir=out_path.parent)
        os.close(fd)
        try:
            with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as zf:
                zf.writestr("SystemStructure.ssd", ssd)
                zf.write(pan_fmu, f"resources/{pan_fmu.name}")
                zf.write(cat_fmu, f"resources/{cat_fmu.name}")
                if vehicle is not None:
                    zf.write(vehicle.fmu, f"resources/{vehicle.fmu.name}")
            os.replace(part, out_path)
        except BaseException:
            Path(part).unlink(missing_ok=True)
            raise
    return out_path

# --------------------------------------------------------------------------- reading
#
# A package is untrusted input: the archive goes through the FMU archive checks, every
# component's source must be a member of the package, every FMU is checked before any of it
# runs, and every problem of the SSD is one message naming the element.

SSD_FILE = "SystemStructure.ssd"
FMU_TYPE = "application/x-fmu-sharedlibrary"
_BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration", "Binary")
_MAPPINGS = {"BooleanMappingTransformation": "Boolean",
             "IntegerMappingTransformation": "Integer",
             "EnumerationMappingTransformation": "Enumeration"}


def _local(tag: str) -> tuple[str, str]:
    """(namespace, local name) of an ElementTree tag."""
    if tag.startswith("{"):
        ns, _, name = tag[1:].partition("}")
        return ns, name
    return "", tag


def _qname(tag: str) -> str:
    ns, name = _local(tag)
    prefix = {SSD_NS: "ssd:", SSC_NS: "ssc:", SSV_NS: "ssv:"}.get(ns, f"{{{ns}}}" if ns else "")
    return prefix + name


def _number(text, what: str, problems: list[str], *, default: float | None = None):
    """``text`` as a finite float, else a problem naming ``what`` (and None)."""
    if text is None:
        if default is None:
            problems.append(f"{what}: missing")
        return default
    try:
        v = float(text)
    except ValueError:
        v = float("nan")
    if v != v or v in (float("inf"), float("-inf")):
        problems.append(f"{what} = {text!r}: not a finite number")
        return None
    return v


def _boolean(text: str | None) -> bool:
    return (text or "false").strip() in ("true", "1")


@dataclass(frozen=True)
class _Unit:
    exponents: tuple[int, ...]
    factor: float
    offset: float


def _ssd_units(root, where: str, problems: list[str]) -> dict[str, _Unit]:
    units = {}
    for u in root.findall(f"{{{SSD_NS}}}Units/{{{SSC_NS}}}Unit"):
        name = u.get("name")
        b = u.find(f"{{{SSC_NS}}}BaseUnit")
        what = f"{where}: ssd:Units unit '{name}'"
        if not name or b is None:
            problems.append(f"{what}: needs a name and an ssc:BaseUnit")
            continue
        try:
            exps = tuple(int(b.get(k, "0")) for k in _BASE_UNITS)
        except ValueError:
            problems.append(f"{what}: a base-unit exponent is not an integer")
            continue
        f = _number(b.get("factor"), f"{what}: factor", problems, default=1.0)
        o = _number(b.get("offset"), f"{what}: offset", problems, default=0.0)
        if f is not None and o is not None:
            if f == 0:
                problems.append(f"{what}: factor 0")
            else:
                units[name] = _Unit(exps, f, o)
    return units


def _fmu_units(md) -> dict[str, _Unit]:
    out = {}
    for u in md.unitDefinitions:
        b = u.baseUnit
        if b is not None and b.factor:
            out[u.name] = _Unit(tuple(int(getattr(b, k) or 0) for k in _BASE_UNITS),
                                float(b.factor), float(b.offset or 0.0))
    return out


def _unit_of(v) -> str | None:
    if getattr(v, "unit", None):
        return v.unit
    dt = getattr(v, "declaredType", None)
    return dt.unit if dt is not None and dt.unit else None


def _conversion(a: str, b: str, units: dict[str, _Unit], what: str,
                problems: list[str]) -> tuple[float, float] | None:
    """(factor, offset) taking a value in unit ``a`` to unit ``b`` through their SI base
    units (value_SI = factor * value + offset), or None with a problem."""
    missing = [u for u in (a, b) if u not in units]
    if missing:
        problems.append(f"{what}: unit '{a}' to '{b}': no definition of "
                        + " and ".join(f"'{u}'" for u in missing)
                        + " in ssd:Units (nor in the FMU) to convert with")
        return None
    ua, ub = units[a], units[b]
    if ua.exponents != ub.exponents:
        problems.append(f"{what}: unit '{a}' cannot be converted to '{b}' (different SI base "
                        "units)")
        return None
    return ua.factor / ub.factor, (ua.offset - ub.offset) / ub.factor


def _resolve_member(src: str, workdir: Path, names: set[str], what: str,
                    problems: list[str]) -> Path | None:
    """The extracted file of a package-relative reference, or None with a problem: absolute
    paths, URI schemes, ``..`` out of the package and names not in the archive are refused."""
    from urllib.parse import unquote, urlsplit

    parts = urlsplit(src)
    rel = unquote(parts.path)
    if not src:
        problems.append(f"{what}: no source")
        return None
    if parts.scheme or parts.netloc or rel.startswith(("/", "\\")) or \
            (len(rel) > 1 and rel[1] == ":"):
        problems.append(f"{what}: source '{src}' is not inside the package (it must be a "
                        "relative reference to a file of the package, e.g. resources/x.fmu)")
        return None
    root = workdir.resolve()
    target = (root / rel).resolve()
    inside = root in target.parents
    member = target.relative_to(root).as_posix() if inside else None
    if not inside or member not in names:
        problems.append(f"{what}: source '{src}' is not "
                        + ("a file of the package" if inside else "inside the package"))
        return None
    return target


def _parameters(binding_root, where: str, problems: list[str], prefix: str = "") -> list:
    """(name, type, value text, unit) of every ssv:Parameter under ``binding_root``."""
    out = []
    for prm in binding_root.iter(f"{{{SSV_NS}}}Parameter"):
        name = prm.get("name")
        typed = [c for c in prm if _local(c.tag) == (SSV_NS, _local(c.tag)[1])
                 and _local(c.tag)[1] in _TYPES]
        if not name or len(typed) != 1:
            problems.append(f"{where}: parameter '{name}': needs a name and one value element")
            continue
        t = _local(typed[0].tag)[1]
        out.append((prefix + name, t, typed[0].get("value"), typed[0].get("unit")))
    return out


def _annotation_settings(system, where: str, problems: list[str]) -> dict | None:
    for a in system.findall(f"{{{SSD_NS}}}Annotations/{{{SSC_NS}}}Annotation"):
        if a.get("type") != PCSIM_ANNOTATION:
            continue
        what = f"{where}: annotation '{PCSIM_ANNOTATION}'"
        # the JSON as the annotation's text, or as the text of its one child element
        text = (a.text or "").strip() or "".join((c.text or "").strip() for c in a)
        try:
            settings = json.loads(text)
        except ValueError as exc:
            problems.append(f"{what}: not JSON ({exc})")
            return None
        if not isinstance(settings, dict):
            problems.append(f"{what}: not a JSON object")
            return None
        return settings
    return {}


def _check_settings(st: dict, comps: dict, what: str, problems: list[str]) -> None:
    """The org.pcsim.run settings a run needs, each of the right kind."""
    def num(v) -> bool:
        return isinstance(v, (int, float)) and not isinstance(v, bool) and v == v \
            and abs(v) != float("inf")

    missing = [k for k in ("macro_step_s", "window_m", "record") if k not in st]
    if missing:
        problems.append(f"{what}: lacks {', '.join(missing)} (needed to evaluate the run)")
    if "macro_step_s" in st and not (num(st["macro_step_s"]) and st["macro_step_s"] > 0):
        problems.append(f"{what}: macro_step_s = {st['macro_step_s']!r}: must be a step > 0 s")
    w = st.get("window_m")
    if w is not None and not (isinstance(w, list) and len(w) == 2 and all(map(num, w))
                              and w[0] < w[1]):
        problems.append(f"{what}: window_m = {w!r}: must be [start, end] in m, start < end")
    if "lowpass_hz" in st and not (num(st["lowpass_hz"]) and st["lowpass_hz"] >= 0):
        problems.append(f"{what}: lowpass_hz = {st['lowpass_hz']!r}: must be a number >= 0")
    from orchestrator.fmi.system import SCHEMES

    known = (*SCHEMES, *(k for k in _LEGACY_SCHEMES if k))
    if st.get("scheme", "gauss-seidel") not in known:
        problems.append(f"{what}: scheme = {st['scheme']!r}: one of {', '.join(SCHEMES)}")
    bad = [x for x in st.get("schemes", []) if x not in SCHEMES]
    if bad:
        problems.append(f"{what}: schemes = {st['schemes']!r}: each one of {', '.join(SCHEMES)}")
    seq = st.get("sequence")
    if seq is not None and not (isinstance(seq, list) and sorted(map(str, seq)) ==
                                sorted(comps)):
        problems.append(f"{what}: sequence = {seq!r}: must name each component once "
                        f"({', '.join(comps)})")
    rec = st.get("record")
    if rec is None:
        return
    if not (isinstance(rec, dict) and {"contact_force_N", "x_m"} <= set(rec)):
        problems.append(f"{what}: record = {rec!r}: must map contact_force_N and x_m to "
                        "'component.variable'")
        return
    for k, v in rec.items():
        comp, _, var = str(v).partition(".")
        md = comps.get(comp)
        if md is None or var not in {x.name for x in md.modelVariables}:
            problems.append(f"{what}: record.{k} = {v!r}: no such component variable")


def read_ssp(path: Path, workdir: Path) -> SspSystem:
    """Check and unpack an SSP 1.0 package into ``workdir`` and read its system: FMU
    components, their parameter values, and connections from an output to an input with
    the conversion the package implies (connector units through ``ssd:Units`` unless
    ``suppressUnitConversion``, then an ``ssc:LinearTransformation``). Anything pcsim
    cannot apply is refused; every problem names the package and the element.

    Raises
    ------
    InputError
        With every problem found.
    """
    import zipfile

    from orchestrator.fmi.archive import archive_problems, extract_fmu
    from orchestrator.fmi.checks import check_description, parameter_problems, value_type
    from orchestrator.fmi.system import Connection

    path, workdir = Path(path), Path(workdir)
    if not path.is_file() or not zipfile.is_zipfile(path):
        raise InputError(f"{path}: not an SSP package (an SSP is a zip archive)")
    try:
        with zipfile.ZipFile(path) as zf:
            names = set(zf.namelist())
            problems = archive_problems(path, zf, kind="SSP package")
    except (zipfile.BadZipFile, OSError) as exc:
        raise InputError(f"{path}: cannot read the SSP package ({exc})") from None
    if problems:
        raise InputError(problems)
    if SSD_FILE not in names:
        raise InputError(f"{path}: no {SSD_FILE} in the package")
    extract_fmu(path, workdir, kind="SSP package")
    where = f"{path}: {SSD_FILE}"
    try:
        root = ET.parse(workdir / SSD_FILE).getroot()
    except ET.ParseError as exc:
        raise InputError(f"{where}: not well-formed XML ({exc})") from None
    if root.tag != f"{{{SSD_NS}}}SystemStructureDescription":
        raise InputError(f"{where}: root element <{_qname(root.tag)}>, not "
                         "<ssd:SystemStructureDescription> (SSP 1.0)")
    system = root.find(f"{{{SSD_NS}}}System")
    if system is None:
        raise InputError(f"{where}: no <ssd:System>")
    p: list[str] = []
    units = _ssd_units(root, where, p)

    # ------------------------------------------------------------ components
    comps: dict[str, tuple] = {}  # name -> (source, fmu, md, connectors, raw params)
    failed: set[str] = set()  # components already reported: no follow-up messages
    elements = system.find(f"{{{SSD_NS}}}Elements")
    for el in (elements if elements is not None else []):
        name = el.get("name")
        what = f"{where}: <{_qname(el.tag)} name='{name}'>"
        if el.tag != f"{{{SSD_NS}}}Component":
            p.append(f"{what}: pcsim runs a system of FMU components only (no nested systems "
                     "or signal dictionaries)")
            continue
        what = f"{where}: component '{name}'"
        if not name:
            p.append(f"{where}: a component without a name")
            continue
        if name in comps or name in failed:
            p.append(f"{what}: a second component of that name")
            continue
        failed.add(name)  # until it is read
        ctype = el.get("type", FMU_TYPE)
        if ctype != FMU_TYPE:
            p.append(f"{what}: type '{ctype}': pcsim runs FMUs ({FMU_TYPE}) only")
            continue
        if el.get("implementation", "any") not in ("any", "CoSimulation"):
            p.append(f"{what}: implementation '{el.get('implementation')}': pcsim runs "
                     "co-simulation FMUs only")
        src = el.get("source") or ""
        fmu = _resolve_member(src, workdir, names, what, p)
        if fmu is None:
            continue
        md, fp = check_description(fmu)
        p += [q.replace(str(fmu), f"{what} ({src})") for q in fp]
        if md is None:
            continue
        connectors = {}
        for c in el.findall(f"{{{SSD_NS}}}Connectors/{{{SSD_NS}}}Connector"):
            typed = [t for t in c if _local(t.tag)[0] == SSC_NS and _local(t.tag)[1] in _TYPES]
            connectors[c.get("name")] = (c.get("kind"),
                                         _local(typed[0].tag)[1] if typed else None,
                                         typed[0].get("unit") if typed else None)
        raw = []
        for b in el.findall(f"{{{SSD_NS}}}ParameterBindings/{{{SSD_NS}}}ParameterBinding"):
            bwhat = f"{what}: parameter binding"
            if b.find(f"{{{SSD_NS}}}ParameterMapping") is not None:
                p.append(f"{bwhat}: an ssd:ParameterMapping, which pcsim does not apply")
                continue
            bsrc = b.get("source")
            if bsrc:
                ssv = _resolve_member(bsrc, workdir, names, bwhat, p)
                if ssv is None:
                    continue
                try:
                    broot = ET.parse(ssv).getroot()
                except ET.ParseError as exc:
                    p.append(f"{bwhat}: {bsrc} is not well-formed XML ({exc})")
                    continue
            else:
                broot = b.find(f"{{{SSD_NS}}}ParameterValues")
                if broot is None:
                    continue
            raw += _parameters(broot, bwhat, p, b.get("prefix") or "")
        comps[name] = (src, fmu, md, connectors, raw)
        failed.discard(name)

    # ------------------------------------------------------------ parameter values
    components = []
    for name, (src, fmu, md, connectors, raw) in comps.items():
        what = f"{where}: component '{name}'"
        variables = {v.name: v for v in md.modelVariables}
        params: dict[str, float] = {}
        for pname, t, text, unit in raw:
            pwhat = f"{what}: parameter '{pname}'"
            if t not in ("Real", "Integer"):
                p.append(f"{pwhat}: an ssv:{t} value (pcsim sets Real and Integer parameters "
                         "only)")
                continue
            if t == "Integer":
                try:
                    params[pname] = int(text)
                except (TypeError, ValueError):
                    p.append(f"{pwhat} = {text!r}: not an integer")
                continue
            v = _number(text, pwhat, p)
            if v is None:
                continue
            var = variables.get(pname)
            vunit = _unit_of(var) if var is not None else None
            if unit and vunit and unit != vunit:
                conv = _conversion(unit, vunit, {**_fmu_units(md), **units}, pwhat, p)
                if conv is None:
                    continue
                v = conv[0] * v + conv[1]
            params[pname] = v
        p += [q.replace(str(fmu), what) for q in parameter_problems(fmu, md, params)]
        components.append(SspComponent(name, fmu, params, src))

    # ------------------------------------------------------------ connections
    conns = []
    driven: dict[tuple[str, str], str] = {}
    cons = system.find(f"{{{SSD_NS}}}Connections")
    for c in (cons if cons is not None else []):
        se, sc, ee, ec = (c.get(k) for k in ("startElement", "startConnector", "endElement",
                                             "endConnector"))
        what = f"{where}: connection {se}.{sc} -> {ee}.{ec}"
        if c.tag != f"{{{SSD_NS}}}Connection":
            p.append(f"{where}: <{_qname(c.tag)}> in ssd:Connections: not an ssd:Connection")
            continue
        if not se or not ee:
            p.append(f"{what}: connects a connector of the system itself, which pcsim does "
                     "not run (connect component to component)")
            continue
        ends = []
        if se in failed or ee in failed:
            continue
        for el, cn in ((se, sc), (ee, ec)):
            if el not in comps:
                known = ", ".join(comps) or "none"
                p.append(f"{what}: no component '{el}' in the system (components: {known})")
                continue
            _, _, md, connectors, _ = comps[el]
            if cn not in connectors:
                p.append(f"{what}: component '{el}' has no connector '{cn}'")
                continue
            var = next((v for v in md.modelVariables if v.name == cn), None)
            if var is None:
                p.append(f"{what}: connector '{el}.{cn}' is not a variable of its FMU")
                continue
            kind, ctype, cunit = connectors[cn]
            if ctype is not None and ctype != value_type(var):
                p.append(f"{what}: connector '{el}.{cn}' is declared {ctype}, its FMU "
                         f"variable is {var.type}")
                continue
            vunit = _unit_of(var)
            if cunit and vunit and cunit != vunit:
                p.append(f"{what}: connector '{el}.{cn}' is declared in '{cunit}', its FMU "
                         f"variable in '{vunit}'")
                continue
            ends.append((el, cn, var, cunit or vunit, comps[el][2]))
        if len(ends) != 2:
            continue
        outs = [e for e in ends if e[2].causality == "output"]
        ins = [e for e in ends if e[2].causality == "input"]
        if len(outs) != 1 or len(ins) != 1:
            a, b = (e[2].causality for e in ends)
            p.append(f"{what}: connects causality '{a}' to '{b}'; pcsim connects an output "
                     "to an input")
            continue
        (oe, oc, ov, ou, omd), (ie, ic, iv, iu, imd) = outs[0], ins[0]
        if value_type(ov) != value_type(iv):
            p.append(f"{what}: connects a {ov.type} output to a {iv.type} input")
            continue
        if (ie, ic) in driven:
            p.append(f"{what}: input '{ie}.{ic}' is already driven by {driven[ie, ic]}")
            continue
        driven[ie, ic] = f"{oe}.{oc}"
        factor, offset = 1.0, 0.0
        if value_type(ov) != "Real":
            p.append(f"{what}: connects {ov.type} variables; pcsim's master connects Real "
                     "variables only")
            continue
        if not _boolean(c.get("suppressUnitConversion")) and ou and iu and ou != iu:
            conv = _conversion(ou, iu, {**_fmu_units(imd), **_fmu_units(omd), **units},
                               what, p)
            if conv is None:
                continue
            factor, offset = conv
        ok = True
        for t in c:
            ns, local = _local(t.tag)
            if (ns, local) in ((SSD_NS, "ConnectionGeometry"), (SSD_NS, "Annotations")):
                continue
            if (ns, local) == (SSC_NS, "LinearTransformation"):
                f = _number(t.get("factor"), f"{what}: ssc:LinearTransformation factor", p,
                            default=1.0)
                o = _number(t.get("offset"), f"{what}: ssc:LinearTransformation offset", p,
                            default=0.0)
                if f is None or o is None:
                    ok = False
                else:
                    factor, offset = f * factor, f * offset + o
            elif ns == SSC_NS and local in _MAPPINGS:
                p.append(f"{what}: ssc:{local} applies to {_MAPPINGS[local]} connections, and "
                         f"this one connects Real variables; refused")
                ok = False
            else:
                p.append(f"{what}: <{_qname(t.tag)}>: not a transformation pcsim can apply "
                         "(SSP 1.0 connections take ssc:LinearTransformation, and unit "
                         "conversion through the connectors' units); refused")
                ok = False
        if ok:
            conns.append(Connection(oe, oc, ie, ic, factor, offset))

    # ------------------------------------------------------------ experiment, settings
    settings = _annotation_settings(system, where, p)
    if settings is not None and not failed:
        _check_settings(settings, {n: v[2] for n, v in comps.items()},
                        f"{where}: annotation '{PCSIM_ANNOTATION}'", p)
    de = root.find(f"{{{SSD_NS}}}DefaultExperiment")
    stop = None
    if de is None or de.get("stopTime") is None:
        p.append(f"{where}: no ssd:DefaultExperiment stopTime: the run's length is unknown")
    else:
        stop = _number(de.get("stopTime"), f"{where}: ssd:DefaultExperiment stopTime", p)
        start = _number(de.get("startTime"), f"{where}: ssd:DefaultExperiment startTime", p,
                        default=0.0)
        if stop is not None and stop <= 0:
            p.append(f"{where}: ssd:DefaultExperiment stopTime = {stop:g}: must be > 0 s")
        if start not in (None, 0.0):
            p.append(f"{where}: ssd:DefaultExperiment startTime = {start:g}: pcsim starts "
                     "at 0 s")
    if p:
        raise InputError(p)
    return SspSystem(tuple(components), tuple(conns), stop, settings or {})


# what a package written before the schemes were named apart records as its scheme: the
# scenario's, run by the FMU-system master as below
_LEGACY_SCHEMES = {None: "gauss-seidel", "iterative": "gauss-seidel", "jacobi": "jacobi-held"}


def package_schemes(path: Path) -> list[str]:
    """The FMU-system schemes the package's connections are made for."""
    from orchestrator.fmi.system import SCHEMES

    with tempfile.TemporaryDirectory(prefix="pcsim_ssp_") as tmp:
        return list(read_ssp(path, Path(tmp)).settings.get("schemes", SCHEMES))


def run_ssp(path: Path, *, scheme: str | None = None, step_s: float | None = None,
            process: str = "auto") -> dict:
    """``pcsim run FILE.ssp``: step the package's FMUs with
    :func:`~orchestrator.fmi.system.run_system` and return the contact-force statistics over
    the evaluation window the package records. ``process`` places each FMU
    (:func:`~orchestrator.fmi.system.open_system_fmu`: ``"auto"`` runs any FMU but pcsim's
    built-in ones in a child process). The temporary folders go in every case."""
    import time

    from orchestrator.fmi.system import SCHEMES, open_system_fmu, run_system
    from orchestrator.results.stats import FORCE_KEYS, contact_statistics

    with tempfile.TemporaryDirectory(prefix="pcsim_ssprun_") as tmp:
        sysd = read_ssp(path, Path(tmp))
        st = sysd.settings
        H = step_s or st["macro_step_s"]
        scheme = scheme or _LEGACY_SCHEMES.get(st.get("scheme"), st.get("scheme"))
        made_for = st.get("schemes", list(SCHEMES))
        if scheme not in made_for:
            raise InputError(f"{path}: simulation.scheme={scheme}: the package's connections "
                             f"are made for {' or '.join(made_for)} (its {PCSIM_ANNOTATION} "
                             "annotation)")
        fmus = {}
        try:
            for c in sysd.components:
                fmus[c.name] = open_system_fmu(c.name, c.fmu, c.parameters, process=process)
            for f in fmus.values():
                f.setup(0.0)
            rec = {k: tuple(v.split(".", 1)) for k, v in st["record"].items()}
            t0 = time.perf_counter()
            res = run_system(fmus, list(sysd.connections), step_s=H,
                             t_end_s=sysd.stop_time_s, scheme=scheme,
                             order=st.get("sequence"), record=list(rec.values()))
            wall = time.perf_counter() - t0
        finally:
            for f in fmus.values():
                f.close()
    x = res[".".join(rec["x_m"])]
    F = res[".".join(rec["contact_force_N"])]
    stats = contact_statistics(res["t_s"], x, F, tuple(st["window_m"]), st.get("lowpass_hz", 0))
    out = {k: stats[k] for k in FORCE_KEYS}
    out.update(ssp=str(path), scheme=scheme, macro_step_s=H, wall_s=wall,
               simulated_s=float(res["t_s"][-1]), window_m=st["window_m"],
               time_series={"t_s": res["t_s"], "x_m": x, "contact_force_N": F})
    return out
