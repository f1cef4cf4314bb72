"""The coupled system of a scenario as an SSP 1.0 package, and back.

:func:`export_ssp` writes ``FILE.ssp`` with pyssp-standard: the pantograph FMU and the catenary
FMU (built from the scenario) under ``resources/``, ``SystemStructure.ssd`` with both components,
their connectors with units, the three connections (head displacement and velocity to the
catenary, and back the catenary's ``contact_force_next``, the force pcsim's ``jacobi`` scheme
would hand the pantograph, so that a master stepping both FMUs from the same instant with held
inputs, as libcosim, ecos and fmpy do, gives that scheme's answer), each component's parameter
values inline, the run's stop time as the default experiment, and pcsim's own settings (step,
scheme, the schemes the connections are made for, evaluation window) in an ``org.pcsim.run``
annotation that other tools ignore. The catenary's contact position and end-of-step force are
connectors too, so a tool's record has them.

:func:`read_ssp` reads such a package (or any SSP 1.0 package of FMU components) into a
:class:`SspSystem`, which ``pcsim run FILE.ssp`` (:func:`run_ssp`) steps with
:mod:`orchestrator.fmi.system`: each connection from the output to the input with the
conversion the package implies (connector units through ``ssd:Units``, then an
``ssc:LinearTransformation``), anything it cannot apply refused naming the connection; the
package is untrusted input (archive checks, sources inside the package, FMUs checked before
they run and, unless built-in, run in a child process; docs/interop.md).

Connected variables must carry the same units on both sides: libcosim applies no unit
conversion on connections (docs/references/fmi_notes.md), so a pantograph FMU whose mapped
variables are not SI (a mapping scale other than 1) is refused with the mapping key to blame.
"""

from __future__ import annotations

import json
import tempfile
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree as ET

from catenary_fe.errors import InputError

PCSIM_ANNOTATION = "org.pcsim.run"
SSD_NS = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC_NS = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
# (quantity, unit, SI base-unit exponents kg, m, s)
_UNITS = {"N": (1, 1, -2), "m": (0, 1, 0), "m/s": (0, 1, -1)}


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


def _pantograph_interface(sc) -> dict[str, str]:
    m = sc.pantograph.mapping
    bad = [f"{sc.source}: pantograph.mapping.{k}_scale = {getattr(m, k + '_scale'):g}: an SSP "
           "connection needs the same unit on both sides (libcosim converts none); export "
           "needs an FMU whose mapped variables are in N, m and m/s"
           for k in ("contact_force", "head_displacement", "head_velocity")
           if getattr(m, k + "_scale") != 1.0]
    if bad:
        raise InputError(bad)
    return {"contact_force": m.contact_force, "head_displacement": m.head_displacement,
            "head_velocity": m.head_velocity}


def export_ssp(sc, out_path: Path, *, speed_kmh: float | None = None) -> Path:
    """Write the scenario's coupled system as an SSP package; returns its path."""
    from orchestrator.scenario import one_pantograph

    one_pantograph(sc, "export-ssp")  # the system has one pantograph component
    from pyssp_standard.common_content_ssc import Annotation, TypeReal
    from pyssp_standard.parameter_types import ParameterType
    from pyssp_standard.ssd import (
        Component,
        Connection,
        Connector,
        DefaultExperiment,
        ParameterBinding,
        System,
    )
    from pyssp_standard.ssp import SSP
    from pyssp_standard.ssv import SSVElem
    from pyssp_standard.unit import BaseUnit, Unit

    from orchestrator.coupling import prepare
    from orchestrator.fmi.builtin import resolve_fmu
    from orchestrator.interop.catenary_fmu import build_catenary_fmu, setup_data

    out_path = Path(out_path)
    if out_path.suffix != ".ssp":
        raise InputError(f"--out {out_path}: an SSP package's name ends in .ssp")
    iface = _pantograph_interface(sc)
    pan_fmu = resolve_fmu(sc)
    setup = prepare(sc, speed_kmh)
    data, _ = setup_data(sc, speed_kmh)
    m = sc.pantograph.mapping
    pan_params = dict(sc.pantograph.parameters)
    if m.static_force:
        pan_params[m.static_force] = sc.pantograph.static_force_N / m.static_force_scale
    if m.initial_position:
        pan_params[m.initial_position] = setup.z_head0_m / m.initial_position_scale
    pan_params[iface["contact_force"]] = sc.pantograph.static_force_N  # starts in equilibrium
    sim = sc.simulation
    # the connections are made for a parallel master with held inputs (jacobi-held): a
    # sequential one would hand the pantograph the next step's force
    settings = {"macro_step_s": sim.macro_step_s, "scheme": "jacobi-held",
                "schemes": ["jacobi-held"],
                "sequence": ["catenary", "pantograph"], "window_m": list(setup.window_m),
                "lowpass_hz": sc.output.lowpass_hz, "speed_kmh": setup.kin.speed_m_s * 3.6,
                "scenario": sc.name, "record": {"contact_force_N": "catenary.contact_force_end",
                                                "x_m": "catenary.position"}}
    with tempfile.TemporaryDirectory(prefix="pcsim_ssp_") as tmp:
        tmp = Path(tmp)
        cat_fmu = build_catenary_fmu(sc, tmp, speed_kmh)
        if out_path.exists():
            out_path.unlink()
        out_path.parent.mkdir(parents=True, exist_ok=True)
        with SSP(out_path, mode="w") as ssp:
            ssp.add_resource(pan_fmu)
            ssp.add_resource(cat_fmu)
            with ssp.system_structure as ssd:
                ssd.name = f"pcsim_{sc.name}"
                ssd.version = "1.0"
                system = System(name="pantograph_catenary")

                def component(name, fmu, conns, params):
                    c = Component()
                    c.name, c.component_type = name, "application/x-fmu-sharedlibrary"
                    c.source = f"resources/{Path(fmu).name}"
                    c.connectors = [Connector(name=v, kind=kind, type_=TypeReal(unit))
                                    for v, kind, unit in conns]
                    ssv = SSVElem(name=f"{name}_parameters")
                    for k, val in params.items():
                        pt = ParameterType("Real", {"value": repr(float(val))})
                        # pyssp writes every key, so drop the unit the FMU does not declare
                        pt.parameter = {a: b for a, b in dict(pt.parameter).items()
                                        if b is not None}
                        ssv.parameters.append({"name": k, "type_name": "Real",
                                               "type_value": pt})
                    c.parameter_bindings = [ParameterBinding(ssv=ssv)]
                    return c

                system.elements.append(component(
                    "pantograph", pan_fmu,
                    [(iface["contact_force"], "input", "N"),
                     (iface["head_displacement"], "output", "m"),
                     (iface["head_velocity"], "output", "m/s")], pan_params))
                system.elements.append(component(
                    "catenary", cat_fmu,
                    [("head_displacement", "input", "m"), ("head_velocity", "input", "m/s"),
                     ("contact_force", "output", "N"), ("contact_force_next", "output", "N"),
                     ("contact_force_end", "output", "N"), ("position", "output", "m")],
                    {"speed_kmh": data["speed_kmh"]}))
                for a, av, b, bv in (("pantograph", iface["head_displacement"], "catenary",
                                      "head_displacement"),
                                     ("pantograph", iface["head_velocity"], "catenary",
                                      "head_velocity"),
                                     ("catenary", "contact_force_next", "pantograph",
                                      iface["contact_force"])):
                    system.connections.append(Connection(start_element=a, start_connector=av,
                                                         end_element=b, end_connector=bv))
                ann = Annotation(PCSIM_ANNOTATION)
                ann.add_text(json.dumps(settings))
                system.annotations.add_annotation(ann)
                ssd.system = system
                de = DefaultExperiment()
                de.start_time, de.stop_time = 0.0, setup.t_end_s
                ssd.default_experiment = de
                for u, (kg, mm, s) in _UNITS.items():
                    ssd.units.add_unit(Unit(u, BaseUnit({"kg": kg, "m": mm, "s": s})))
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
    if st.get("scheme", "gauss-seidel") not in ("gauss-seidel", "jacobi", "iterative"):
        problems.append(f"{what}: scheme = {st['scheme']!r}: gauss-seidel or jacobi")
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
    from orchestrator.fmi.checks import check_description, parameter_problems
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
            if ctype is not None and ctype != var.type:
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
        if ov.type != iv.type:
            p.append(f"{what}: connects a {ov.type} output to a {iv.type} input")
            continue
        if (ie, ic) in driven:
            p.append(f"{what}: input '{ie}.{ic}' is already driven by {driven[ie, ic]}")
            continue
        driven[ie, ic] = f"{oe}.{oc}"
        factor, offset = 1.0, 0.0
        if ov.type != "Real":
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
