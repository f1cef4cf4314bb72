"""The coupled system of a scenario as an SSP 1.0 package, and back.

:func:`export_ssp` writes ``FILE.ssp``: the pantograph FMU and the catenary FMU (built from the
scenario) under ``resources/``, and ``SystemStructure.ssd`` (valid against the SSP 1.0 schema)
with both components, their connectors in each FMU's own units, the three connections (head
displacement and velocity to the catenary, contact force back), the parameter values of both
components in one parameter set named :data:`PARAMETER_SET`, the units, the run's stop time as
the default experiment, and pcsim's own settings (step, scheme, order of the sequential scheme,
evaluation window) in an ``org.pcsim.run`` annotation that other tools ignore.

A pantograph whose mapping scales or offsets its variables (a C FMU in kN, one in mm) gets
that mapping as an ``ssc:LinearTransformation`` on each affected connection, with
``suppressUnitConversion="true"`` (the transformation is the whole conversion, so a tool that
also converts units does not convert twice). The pantograph FMU goes through the same checks
as ``pcsim run`` (:func:`orchestrator.fmi.checks.check_fmu`) before anything is written; a
refused export leaves no package behind.

:func:`read_ssp` reads such a package back into a :class:`SspSystem`, which
``pcsim run FILE.ssp`` (:func:`run_ssp`) steps with :mod:`orchestrator.fmi.system`.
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


@dataclass(frozen=True)
class SspSystem:
    """What ``pcsim run FILE.ssp`` needs: components, connections, timing, evaluation."""

    components: tuple[SspComponent, ...]
    connections: tuple[tuple[str, str, str, str], ...]  # (src, src_var, dst, dst_var)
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

    ``components``: (name, source, [(connector, kind, unit or None)], {parameter: value});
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
        for pname, value in params.items():
            par = ET.SubElement(plist, V("Parameter"), {"name": pname})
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


def export_ssp(sc, out_path: Path, *, speed_kmh: float | None = None) -> Path:
    """Write the scenario's coupled system as an SSP package; returns its path.

    Checks come first (the output name, one pantograph, the pantograph FMU as ``pcsim run``
    checks it, the mapping's head offset); the package is written to a temporary file next
    to ``out_path`` and renamed into place, so a failed export leaves no file behind."""
    from orchestrator.scenario import one_pantograph

    out_path = Path(out_path)
    if out_path.suffix != ".ssp":
        raise InputError(f"--out {out_path}: an SSP package's name ends in .ssp")
    one_pantograph(sc, "export-ssp")  # the system has one pantograph component

    from orchestrator.coupling import prepare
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
    pan_params = dict(sc.pantograph.parameters)
    if m.static_force:
        pan_params[m.static_force] = sc.pantograph.static_force_N / m.static_force_scale
    if m.initial_position:  # in the FMU's frame, as pcsim run hands it over
        pan_params[m.initial_position] = (setup.z_head0_m - offset) / m.initial_position_scale
    # the FMU starts in equilibrium under the static force (in its own units)
    pan_params[m.contact_force] = sc.pantograph.static_force_N / m.contact_force_scale
    sim = sc.simulation
    settings = {"macro_step_s": sim.macro_step_s, "scheme": sim.scheme,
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
                 ("contact_force", "output", "N")]
    for u in ("N", "m", "m/s"):
        units.setdefault(u, (*_UNIT_DEFS[u], 0.0))
    # the mapping as connection transformations: z_wire = offset + scale * z_FMU,
    # v_wire = scale * v_FMU, F_FMU = F_N / contact_force_scale
    connections = [
        ("pantograph", m.head_displacement, "catenary", "head_displacement",
         _transformation(m.head_displacement_scale, offset)),
        ("pantograph", m.head_velocity, "catenary", "head_velocity",
         _transformation(m.head_velocity_scale)),
        ("catenary", "contact_force", "pantograph", m.contact_force,
         _transformation(1.0 / m.contact_force_scale))]

    out_path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="pcsim_ssp_") as tmp:
        cat_fmu = build_catenary_fmu(sc, Path(tmp), speed_kmh)
        cmd, problems = check_description(cat_fmu)
        if problems:  # our own build: a failure here is a bug, still named cleanly
            raise InputError([f"export-ssp: {q}" for q in problems])
        components = [
            ("pantograph", f"resources/{pan_fmu.name}", pan_conns, pan_params),
            ("catenary", f"resources/{cat_fmu.name}", cat_conns,
             {"speed_kmh": data["speed_kmh"]})]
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
            os.replace(part, out_path)
        except BaseException:
            Path(part).unlink(missing_ok=True)
            raise
    return out_path


# --------------------------------------------------------------------------- reading

def read_ssp(path: Path, workdir: Path) -> SspSystem:
    """Unpack an SSP written by :func:`export_ssp` (or one of the same shape) into
    ``workdir`` and read its system; problems name the package and the element."""
    path = Path(path)
    if not zipfile.is_zipfile(path):
        raise InputError(f"{path}: not an SSP package (an SSP is a zip archive)")
    with zipfile.ZipFile(path) as zf:
        names = zf.namelist()
        if "SystemStructure.ssd" not in names:
            raise InputError(f"{path}: no SystemStructure.ssd in the package")
        for n in names:
            if n.startswith("/") or ".." in Path(n).parts:
                raise InputError(f"{path}: member '{n}' would be written outside the "
                                 "extraction folder; refused")
        zf.extractall(workdir)
    ns = {"ssd": SSD_NS, "ssc": SSC_NS, "ssv": SSV_NS}
    root = ET.parse(Path(workdir) / "SystemStructure.ssd").getroot()
    system = root.find("ssd:System", ns)
    if system is None:
        raise InputError(f"{path}: SystemStructure.ssd has no <System>")
    comps = []
    for c in system.findall("ssd:Elements/ssd:Component", ns):
        src = c.get("source") or ""
        fmu = Path(workdir) / src
        if not fmu.is_file():
            raise InputError(f"{path}: component '{c.get('name')}': source '{src}' is not in "
                             "the package")
        params = {}
        for p in c.findall(".//ssv:Parameter", ns):
            val = p.find("ssv:Real", ns)
            if val is not None:
                params[p.get("name")] = float(val.get("value"))
        comps.append(SspComponent(c.get("name"), fmu, params))
    conns = tuple((c.get("startElement"), c.get("startConnector"), c.get("endElement"),
                   c.get("endConnector")) for c in system.findall("ssd:Connections/"
                                                                   "ssd:Connection", ns))
    settings = {}
    for a in system.findall("ssd:Annotations/ssc:Annotation", ns):
        run = a.find(f"{{{PCSIM_NS}}}Run")
        if a.get("type") == PCSIM_ANNOTATION and run is not None and run.text:
            settings = json.loads(run.text)
    de = root.find("ssd:DefaultExperiment", ns)
    if de is None or de.get("stopTime") is None:
        raise InputError(f"{path}: no DefaultExperiment stopTime: the run's length is unknown")
    return SspSystem(tuple(comps), conns, float(de.get("stopTime")), settings)


def run_ssp(path: Path, *, scheme: str | None = None, step_s: float | None = None) -> dict:
    """``pcsim run FILE.ssp``: step the package's FMUs with
    :func:`~orchestrator.fmi.system.run_system` and return the contact-force statistics over
    the evaluation window the package records."""
    import time

    from orchestrator.fmi.system import Connection, SystemFMU, run_system
    from orchestrator.results.stats import FORCE_KEYS, contact_statistics

    with tempfile.TemporaryDirectory(prefix="pcsim_ssprun_") as tmp:
        sysd = read_ssp(path, Path(tmp))
        st = sysd.settings
        missing = [k for k in ("macro_step_s", "window_m", "record") if k not in st]
        if missing:
            raise InputError(f"{path}: the {PCSIM_ANNOTATION} annotation lacks "
                             f"{', '.join(missing)} (needed to evaluate the run)")
        H = step_s or st["macro_step_s"]
        scheme = scheme or st.get("scheme", "gauss-seidel")
        if scheme == "iterative":
            scheme = "gauss-seidel"
        fmus = {}
        try:
            for c in sysd.components:
                fmus[c.name] = SystemFMU.open(c.name, c.fmu, c.parameters)
            for f in fmus.values():
                f.setup(0.0)
            rec = {k: tuple(v.split(".", 1)) for k, v in st["record"].items()}
            t0 = time.perf_counter()
            res = run_system(fmus, [Connection(*c) for c in sysd.connections], step_s=H,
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
