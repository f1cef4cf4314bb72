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

:func:`read_ssp` reads such a package back into a :class:`SspSystem`, which
``pcsim run FILE.ssp`` (:func:`run_ssp`) steps with :mod:`orchestrator.fmi.system`.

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


@dataclass(frozen=True)
class SspSystem:
    """What ``pcsim run FILE.ssp`` needs: components, connections, timing, evaluation."""

    components: tuple[SspComponent, ...]
    connections: tuple[tuple[str, str, str, str], ...]  # (src, src_var, dst, dst_var)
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

def read_ssp(path: Path, workdir: Path) -> SspSystem:
    """Unpack an SSP written by :func:`export_ssp` (or one of the same shape) into
    ``workdir`` and read its system; problems name the package and the element."""
    import zipfile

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
        if a.get("type") == PCSIM_ANNOTATION and a.text:
            settings = json.loads(a.text)
    de = root.find("ssd:DefaultExperiment", ns)
    if de is None or de.get("stopTime") is None:
        raise InputError(f"{path}: no DefaultExperiment stopTime: the run's length is unknown")
    return SspSystem(tuple(comps), conns, float(de.get("stopTime")), settings)


# what a package written before the schemes were named apart records as its scheme: the
# scenario's, run by the FMU-system master as below
_LEGACY_SCHEMES = {None: "gauss-seidel", "iterative": "gauss-seidel", "jacobi": "jacobi-held"}


def package_schemes(path: Path) -> list[str]:
    """The FMU-system schemes the package's connections are made for."""
    from orchestrator.fmi.system import SCHEMES

    with tempfile.TemporaryDirectory(prefix="pcsim_ssp_") as tmp:
        return list(read_ssp(path, Path(tmp)).settings.get("schemes", SCHEMES))


def run_ssp(path: Path, *, scheme: str | None = None, step_s: float | None = None) -> dict:
    """``pcsim run FILE.ssp``: step the package's FMUs with
    :func:`~orchestrator.fmi.system.run_system` and return the contact-force statistics over
    the evaluation window the package records."""
    import time

    from orchestrator.fmi.system import SCHEMES, Connection, SystemFMU, run_system
    from orchestrator.results.stats import FORCE_KEYS, contact_statistics

    with tempfile.TemporaryDirectory(prefix="pcsim_ssprun_") as tmp:
        sysd = read_ssp(path, Path(tmp))
        st = sysd.settings
        missing = [k for k in ("macro_step_s", "window_m", "record") if k not in st]
        if missing:
            raise InputError(f"{path}: the {PCSIM_ANNOTATION} annotation lacks "
                             f"{', '.join(missing)} (needed to evaluate the run)")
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
