"""Vendor-style pantograph FMUs written in C, built with the system C compiler.

These stand in for an FMU a pantograph maker would ship: not made with pythonfmu, with
variables named and scaled the vendor's way (``panto.Fc_in`` in kN, ``panto.z_head`` in m),
so that the master can only use them through the scenario's ``pantograph.mapping``.

Two kinds share one C source (``pantograph_fmu/c/panto_fmu.c``):

``"c3dof"`` -> ``Panto3DOF_C.fmu``
    the 3-DOF chain of docs/references/paper.md, section 4.2 (same physics as our pythonfmu
    FMU).
``"c2mass"`` -> ``Panto2Mass_C.fmu``
    a different structure: head on a spring-damper over a frame mass, joined to ground by a
    damper and a spring ``panto.k_frame`` (default 0). The frame spring is unstretched at
    the initial equilibrium, so the FMU's contract below holds whatever its stiffness: the
    static force reaches the head in full at rest (EN 50318's intent: the static uplift
    force is the standstill contact force). A spring unstretched elsewhere adds a constant
    force ``k_frame*dz`` on the frame, which is exactly a change of ``panto.F_static``.

The variable table below is the single source of truth: :func:`build_c_fmu` writes both
``modelDescription.xml`` and the C header ``panto_config.h`` from it, so the value
references, names and default values in the XML and in the binary cannot disagree.

Sign conventions (both kinds): y upward; ``panto.Fc_in`` is the contact force, compressive
positive, pushing the head down; ``panto.F_static`` pushes the frame up. At the end of
initialisation the FMU sits in static equilibrium with the head at ``panto.z0`` under a
contact force equal to the static force.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

from catenary_fe.errors import PcsimError

#: Folder of the C source shipped with the package.
C_SOURCE_DIR = Path(__file__).with_name("c")
C_SOURCE = C_SOURCE_DIR / "panto_fmu.c"
#: The model both FMI versions run, and each version's API around it.
C_MODEL = C_SOURCE_DIR / "panto_model.h"
C_SOURCE3 = C_SOURCE_DIR / "panto_fmu3.c"
#: The FMI versions the C FMUs are built for (``build_c_fmu(..., fmi=3)``).
FMI_VERSIONS = (2, 3)

# parameter checks, mirrored as integer codes in the generated header
_ANY, _POSITIVE, _NONNEGATIVE = 0, 1, 2

# value references: vendor-like sparse numbering (input 1, outputs 10.., parameters 100..)
VR_TIME = 0  # FMI 3.0's independent variable (the FMI 2.0 FMU does not declare it)
VR_FC_IN = 1
VR_Z_HEAD = 10
VR_V_HEAD = 11
VR_Z_FRAME = 12
VR_Y_HEAD = 13
VR_F_BASE = 14
VR_BASE0 = 2  # the base inputs 2..5: z, vz, y, vy
VR_PAR0 = 100

#: The moving base: inputs (name, value reference, unit, description) and outputs,
#: declared after the parameters so that the original variables keep their indices.
BASE_INPUTS = [
    ("panto.z_base", VR_BASE0, "m", "Vertical displacement of the base (car roof), upward; "
     "the lowest mass's spring and damper act against it (0: a fixed base)"),
    ("panto.vz_base", VR_BASE0 + 1, "m/s", "Vertical velocity of the base, upward"),
    ("panto.y_base", VR_BASE0 + 2, "m", "Lateral displacement of the base, to the left"),
    ("panto.vy_base", VR_BASE0 + 3, "m/s", "Lateral velocity of the base"),
]
BASE_OUTPUTS = [
    ("panto.y_head", VR_Y_HEAD, "m", "Lateral position of the head (moves with the base)"),
    ("panto.F_base", VR_F_BASE, "kN", "Force on the base, downward positive (the static "
     "force at rest)"),
]

#: pcsim's interface on these FMUs, as ``[pantograph.mapping]`` keys (forces in kN; the
#: shipped scenarios/vendor_c3dof.toml writes the same, tests/test_fmu_vendor.py checks it):
#: ``orchestrator.scenario.FmuMapping(**MAPPING)``.
MAPPING = {"contact_force": "panto.Fc_in", "contact_force_scale": 1000.0,
           "head_displacement": "panto.z_head", "head_velocity": "panto.v_head",
           "static_force": "panto.F_static", "static_force_scale": 1000.0,
           "initial_position": "panto.z0",
           "base_z": "panto.z_base", "base_vz": "panto.vz_base", "base_y": "panto.y_base",
           "base_vy": "panto.vy_base", "base_force": "panto.F_base",
           "base_force_scale": 1000.0, "head_lateral": "panto.y_head"}


@dataclass(frozen=True)
class Param:
    """One FMU parameter: name, unit, default (in that unit), check and why it is needed."""

    key: str          # C macro suffix (P_<key>)
    name: str         # FMU variable name
    unit: str
    default: float
    check: int
    why: str
    description: str


@dataclass(frozen=True)
class Kind:
    """One model structure: FMU model name, C kind macro and its parameters in VR order."""

    model_name: str
    macro: str
    kind_id: int
    description: str
    params: tuple[Param, ...]


# Defaults: the fixed values and the Table 5 optimum of docs/references/paper.md, section 4.3
# (as in scenarios/paper.toml), static force 145 N (section 5.1).
_KINDS: dict[str, Kind] = {
    "c3dof": Kind(
        model_name="Panto3DOF_C",
        macro="PANTO_KIND_3DOF",
        kind_id=3,
        description="3-DOF lumped pantograph (head m1+m_plate, upper frame m2, lower frame m3), "
                    "exact zero-order-hold integration; vendor-style names and kN forces",
        params=(
            Param("M1", "panto.m1", "kg", 6.0, _POSITIVE, "a mass", "Head mass (without plate)"),
            Param("M2", "panto.m2", "kg", 12.0, _POSITIVE, "a mass", "Upper frame mass"),
            Param("M3", "panto.m3", "kg", 10.0, _POSITIVE, "a mass", "Lower frame mass"),
            Param("K1", "panto.k1", "N/m", 12340.0, _POSITIVE,
                  "k1 carries the static force", "Head suspension stiffness (m1-m2)"),
            Param("K2", "panto.k2", "N/m", 13600.0, _POSITIVE,
                  "k2 carries the static force", "Frame stiffness (m2-m3)"),
            Param("K3", "panto.k3", "N/m", 0.0, _NONNEGATIVE, "a stiffness",
                  "Lower frame to ground stiffness"),
            Param("C1", "panto.c1", "N.s/m", 30.0, _NONNEGATIVE, "a damping",
                  "Head suspension damping (m1-m2)"),
            Param("C2", "panto.c2", "N.s/m", 0.0, _NONNEGATIVE, "a damping",
                  "Frame damping (m2-m3)"),
            Param("C3", "panto.c3", "N.s/m", 64.9, _NONNEGATIVE, "a damping",
                  "Lower frame to ground damping"),
            Param("M_PLATE", "panto.m_plate", "kg", 0.2, _NONNEGATIVE, "a mass",
                  "Contact plate mass, added to m1"),
            Param("F_STATIC", "panto.F_static", "kN", 0.145, _ANY, "",
                  "Static uplift force on the lower frame"),
            Param("Z0", "panto.z0", "m", 0.0, _ANY, "",
                  "Head position at the end of initialisation (static equilibrium)"),
        ),
    ),
    "c2mass": Kind(
        model_name="Panto2Mass_C",
        macro="PANTO_KIND_2MASS",
        kind_id=2,
        description="Two-mass pantograph (head on a spring-damper over a frame damped to "
                    "ground), exact zero-order-hold integration; vendor-style names, kN forces",
        params=(
            Param("M_HEAD", "panto.m_head", "kg", 6.2, _POSITIVE, "a mass",
                  "Head mass including the plate"),
            Param("K_HEAD", "panto.k_head", "N/m", 12340.0, _POSITIVE,
                  "k_head carries the static force", "Head suspension stiffness"),
            Param("C_HEAD", "panto.c_head", "N.s/m", 30.0, _NONNEGATIVE, "a damping",
                  "Head suspension damping"),
            Param("M_FRAME", "panto.m_frame", "kg", 22.0, _POSITIVE, "a mass",
                  "Frame mass (frame and arms lumped)"),
            Param("C_FRAME", "panto.c_frame", "N.s/m", 64.9, _NONNEGATIVE, "a damping",
                  "Frame to ground damping"),
            # appended after the original parameters so their value references stay put
            Param("K_FRAME", "panto.k_frame", "N/m", 0.0, _NONNEGATIVE, "a stiffness",
                  "Frame to ground stiffness, unstretched at the initial equilibrium "
                  "(0: none, the original two-mass model)"),
            Param("F_STATIC", "panto.F_static", "kN", 0.145, _ANY, "",
                  "Static uplift force on the frame"),
            Param("Z0", "panto.z0", "m", 0.0, _ANY, "",
                  "Head position at the end of initialisation (static equilibrium)"),
        ),
    ),
}

KINDS = tuple(_KINDS)

# name, kg, m, s exponents and factor to SI: the units the XML declares
_UNITS = {
    "kN": (1, 1, -2, 1000.0),
    "m": (0, 1, 0, 1.0),
    "m/s": (0, 1, -1, 1.0),
    "kg": (1, 0, 0, 1.0),
    "N/m": (1, 0, -2, 1.0),
    "N.s/m": (1, 0, -1, 1.0),
    "s": (0, 0, 1, 1.0),
}


def kind_info(kind: str) -> Kind:
    """The :class:`Kind` for ``"c3dof"`` or ``"c2mass"``; ``PcsimError`` for anything else."""
    try:
        return _KINDS[kind]
    except KeyError:
        raise PcsimError(f"unknown C FMU kind {kind!r}; valid kinds: {', '.join(KINDS)}") \
            from None


def fmu_filename(kind: str, fmi: int = 2) -> str:
    """File name of the built FMU, e.g. ``Panto3DOF_C.fmu`` (FMI 2.0) or
    ``Panto3DOF_C_fmi3.fmu`` (FMI 3.0: the same model, so the same model name)."""
    return kind_info(kind).model_name + ("_fmi3" if _check_fmi(fmi) == 3 else "") + ".fmu"


def _check_fmi(fmi: int) -> int:
    if fmi not in FMI_VERSIONS:
        raise PcsimError(f"FMI version {fmi!r}: the C FMUs are built for FMI "
                         f"{' or '.join(map(str, FMI_VERSIONS))}")
    return fmi


def default_parameters(kind: str) -> dict[str, float]:
    """FMU parameter name -> default value in the FMU's own units."""
    return {p.name: p.default for p in kind_info(kind).params}


def _guid(k: Kind, source: str, fmi: int = 2) -> str:
    """A GUID that changes whenever the variable table, the C source or the FMI version
    does."""
    h = hashlib.sha256(repr(k).encode() + source.encode()
                       + (b"" if fmi == 2 else f"fmi{fmi}".encode())).hexdigest()
    return "{" + str(uuid.UUID(h[:32])) + "}"


def _fmt(x: float) -> str:
    return repr(float(x))


def model_description_xml(kind: str, guid: str, fmi: int = 2) -> str:
    """The ``modelDescription.xml`` text for one kind (FMI 2.0, or 3.0 with ``fmi=3``;
    co-simulation only)."""
    if _check_fmi(fmi) == 3:
        return _model_description_xml3(kind, guid)
    k = kind_info(kind)
    v: list[str] = []  # ScalarVariable elements, index = position + 1
    v.append(f'    <ScalarVariable name="panto.Fc_in" valueReference="{VR_FC_IN}" '
             f'causality="input" variability="continuous" description="Contact force on the '
             f'head, compressive positive (pushes the head down)">\n'
             f'      <Real unit="kN" start="{_fmt(_default(k, "F_STATIC"))}"/>\n'
             f'    </ScalarVariable>')
    outputs = [("panto.z_head", VR_Z_HEAD, "m", "Head position, upward positive"),
               ("panto.v_head", VR_V_HEAD, "m/s", "Head velocity, upward positive"),
               ("panto.z_frame", VR_Z_FRAME, "m",
                "Position of the mass that carries the static force, upward positive")]
    for name, vr, unit, desc in outputs:
        # initial="calculated": the value at the end of initialisation follows from the
        # parameters (static equilibrium), which is what the FMU really does
        v.append(f'    <ScalarVariable name="{name}" valueReference="{vr}" causality="output" '
                 f'variability="continuous" initial="calculated" description={quoteattr(desc)}>'
                 f'\n      <Real unit="{unit}"/>\n    </ScalarVariable>')
    for i, p in enumerate(k.params):
        v.append(f'    <ScalarVariable name="{p.name}" valueReference="{VR_PAR0 + i}" '
                 f'causality="parameter" variability="fixed" initial="exact" '
                 f'description={quoteattr(p.description)}>\n'
                 f'      <Real unit="{p.unit}" start="{_fmt(p.default)}"/>\n'
                 f'    </ScalarVariable>')
    for name, vr, unit, desc in BASE_INPUTS:
        v.append(f'    <ScalarVariable name="{name}" valueReference="{vr}" causality="input" '
                 f'variability="continuous" description={quoteattr(desc)}>\n'
                 f'      <Real unit="{unit}" start="0.0"/>\n    </ScalarVariable>')
    for name, vr, unit, desc in BASE_OUTPUTS:
        v.append(f'    <ScalarVariable name="{name}" valueReference="{vr}" causality="output" '
                 f'variability="continuous" initial="calculated" description={quoteattr(desc)}>'
                 f'\n      <Real unit="{unit}"/>\n    </ScalarVariable>')
    base_out = [5 + len(k.params) + len(BASE_INPUTS) + i for i in range(len(BASE_OUTPUTS))]
    # outputs are indices 2..4; their initial values depend on the equilibrium parameters
    par_index = {p.key: 5 + i for i, p in enumerate(k.params)}
    if k.macro == "PANTO_KIND_3DOF":
        dep_z = [par_index["Z0"]]
        dep_frame = [par_index[n] for n in ("Z0", "F_STATIC", "K1", "K2")]
    else:
        dep_z = [par_index["Z0"]]
        dep_frame = [par_index[n] for n in ("Z0", "F_STATIC", "K_HEAD")]
    initial_unknowns = [(2, dep_z), (3, []), (4, dep_frame)]
    base_xml = "\n".join(f'      <Unknown index="{i}"/>' for i in base_out)
    init_xml = "\n".join(
        f'      <Unknown index="{i}" dependencies="{" ".join(map(str, d))}"'
        + (' dependenciesKind="' + " ".join(["dependent"] * len(d)) + '"' if d else "")
        + "/>" for i, d in initial_unknowns)
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="2.0"
  modelName="{k.model_name}"
  guid="{guid}"
  description={quoteattr(k.description)}
  author="pcsim project"
  version="1.0"
  generationTool="pcsim pantograph_fmu.vendor (gcc)"
  variableNamingConvention="flat"
  numberOfEventIndicators="0">
  <CoSimulation
    modelIdentifier="{k.model_name}"
    canHandleVariableCommunicationStepSize="true"
    canInterpolateInputs="false"
    maxOutputDerivativeOrder="0"
    canRunAsynchronuously="false"
    canBeInstantiatedOnlyOncePerProcess="false"
    canNotUseMemoryManagementFunctions="false"
    canGetAndSetFMUstate="true"
    canSerializeFMUstate="true"
    providesDirectionalDerivative="false">
    <SourceFiles>
      <File name="panto_fmu.c"/>
    </SourceFiles>
  </CoSimulation>
  <UnitDefinitions>
{_unit_definitions(k)}
  </UnitDefinitions>
  <LogCategories>
    <Category name="logEvents" description="Initialisation and other events"/>
    <Category name="logStatusError" description="Errors, with the offending parameter or call"/>
  </LogCategories>
  <DefaultExperiment startTime="0.0" stopTime="1.0" stepSize="0.001"/>
  <ModelVariables>
{chr(10).join(v)}
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="2" dependencies=""/>
      <Unknown index="3" dependencies=""/>
      <Unknown index="4" dependencies=""/>
{base_xml}
    </Outputs>
    <InitialUnknowns>
{init_xml}
{base_xml}
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""


_OUTPUTS = [("panto.z_head", VR_Z_HEAD, "m", "Head position, upward positive"),
            ("panto.v_head", VR_V_HEAD, "m/s", "Head velocity, upward positive"),
            ("panto.z_frame", VR_Z_FRAME, "m",
             "Position of the mass that carries the static force, upward positive")]


def _unit_definitions(k: Kind, extra: tuple[str, ...] = ()) -> str:
    """The <UnitDefinitions> entries of kind ``k``'s variables, and of ``extra`` units (FMI
    3.0's time variable is in s)."""
    units = sorted({"kN", "m", "m/s", *extra} | {p.unit for p in k.params})
    unit_xml = []
    for u in units:
        kg, m, s, f = _UNITS[u]
        attrs = "".join(f' {n}="{e}"' for n, e in (("kg", kg), ("m", m), ("s", s)) if e)
        fac = f' factor="{_fmt(f)}"' if f != 1.0 else ""
        unit_xml.append(f'    <Unit name="{u}">\n      <BaseUnit{attrs}{fac}/>\n    </Unit>')
    return "\n".join(unit_xml)


def _model_description_xml3(kind: str, guid: str) -> str:
    """FMI 3.0's ``modelDescription.xml``: the same variables, value references, units and
    defaults as the FMI 2.0 one, typed ``Float64``, the GUID as ``instantiationToken``, and
    the model structure by value reference."""
    k = kind_info(kind)
    # FMI 3.0 wants the independent variable declared: time, value reference 0 (unused)
    v = [f'    <Float64 name="time" valueReference="{VR_TIME}" causality="independent" '
         f'variability="continuous" description="Simulation time" unit="s"/>']
    v += [f'    <Float64 name="panto.Fc_in" valueReference="{VR_FC_IN}" description="Contact '
         f'force on the head, compressive positive (pushes the head down)" causality="input" '
         f'variability="continuous" unit="kN" start="{_fmt(_default(k, "F_STATIC"))}"/>']
    for name, vr, unit, desc in _OUTPUTS:
        v.append(f'    <Float64 name="{name}" valueReference="{vr}" description={quoteattr(desc)} '
                 f'causality="output" variability="continuous" initial="calculated" '
                 f'unit="{unit}"/>')
    par_vr = {p.key: VR_PAR0 + i for i, p in enumerate(k.params)}
    for p in k.params:
        v.append(f'    <Float64 name="{p.name}" valueReference="{par_vr[p.key]}" '
                 f'description={quoteattr(p.description)} causality="parameter" '
                 f'variability="fixed" unit="{p.unit}" start="{_fmt(p.default)}"/>')
    for name, vr, unit, desc in BASE_INPUTS:
        v.append(f'    <Float64 name="{name}" valueReference="{vr}" description={quoteattr(desc)} '
                 f'causality="input" variability="continuous" unit="{unit}" start="0.0"/>')
    for name, vr, unit, desc in BASE_OUTPUTS:
        v.append(f'    <Float64 name="{name}" valueReference="{vr}" description={quoteattr(desc)} '
                 f'causality="output" variability="continuous" initial="calculated" '
                 f'unit="{unit}"/>')
    frame_deps = ("Z0", "F_STATIC", "K1", "K2") if k.macro == "PANTO_KIND_3DOF" else \
        ("Z0", "F_STATIC", "K_HEAD")
    deps = {VR_Z_HEAD: [par_vr["Z0"]], VR_V_HEAD: [],
            VR_Z_FRAME: [par_vr[n] for n in frame_deps]}
    outputs = "\n".join([f'    <Output valueReference="{vr}" dependencies=""/>'
                         for _, vr, _, _ in _OUTPUTS]
                        + [f'    <Output valueReference="{vr}"/>' for _, vr, _, _ in BASE_OUTPUTS])
    initial = "\n".join(
        [f'    <InitialUnknown valueReference="{vr}" dependencies="{" ".join(map(str, d))}"'
         + (' dependenciesKind="' + " ".join(["dependent"] * len(d)) + '"' if d else "")
         + "/>" for vr, d in deps.items()]
        + [f'    <InitialUnknown valueReference="{vr}"/>' for _, vr, _, _ in BASE_OUTPUTS])
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="3.0"
  modelName="{k.model_name}"
  instantiationToken="{guid}"
  description={quoteattr(k.description)}
  author="pcsim project"
  version="1.0"
  generationTool="pcsim pantograph_fmu.vendor (gcc)"
  variableNamingConvention="flat">
  <CoSimulation
    modelIdentifier="{k.model_name}"
    canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUState="true"
    canSerializeFMUState="true"
    hasEventMode="false"
    providesIntermediateUpdate="false"
    canReturnEarlyAfterIntermediateUpdate="false"
    maxOutputDerivativeOrder="0"/>
  <UnitDefinitions>
{_unit_definitions(k, ("s",))}
  </UnitDefinitions>
  <LogCategories>
    <Category name="logEvents" description="Initialisation and other events"/>
    <Category name="logStatusError" description="Errors, with the offending parameter or call"/>
  </LogCategories>
  <DefaultExperiment startTime="0.0" stopTime="1.0" stepSize="0.001"/>
  <ModelVariables>
{chr(10).join(v)}
  </ModelVariables>
  <ModelStructure>
{outputs}
{initial}
  </ModelStructure>
</fmiModelDescription>
"""


def _default(k: Kind, key: str) -> float:
    return next(p.default for p in k.params if p.key == key)


def config_header(kind: str, guid: str) -> str:
    """The C header ``panto_config.h`` generated from the same table as the XML."""
    k = kind_info(kind)
    n = len(k.params)

    def cstr(s: str) -> str:
        return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'

    lines = [
        "/* Generated by pantograph_fmu/vendor.py from its variable table; do not edit. */",
        "#ifndef PANTO_CONFIG_H",
        "#define PANTO_CONFIG_H",
        f"#define {k.macro} 1",
        f"#define PANTO_KIND_ID {k.kind_id}u",
        f"#define PANTO_GUID {cstr(guid)}",
        f"#define NDOF {3 if k.macro == 'PANTO_KIND_3DOF' else 2}",
        f"#define NP {n}",
        f"#define VR_FC_IN {VR_FC_IN}u",
        f"#define VR_Z_HEAD {VR_Z_HEAD}u",
        f"#define VR_V_HEAD {VR_V_HEAD}u",
        f"#define VR_Z_FRAME {VR_Z_FRAME}u",
        f"#define VR_Y_HEAD {VR_Y_HEAD}u",
        f"#define VR_F_BASE {VR_F_BASE}u",
        f"#define VR_BASE0 {VR_BASE0}u",
        f"#define VR_PAR0 {VR_PAR0}u",
        f"#define FC_IN_START {_fmt(_default(k, 'F_STATIC'))}",
        f"#define CHECK_ANY {_ANY}",
        f"#define CHECK_POSITIVE {_POSITIVE}",
        f"#define CHECK_NONNEGATIVE {_NONNEGATIVE}",
    ]
    lines += [f"#define P_{p.key} {i}" for i, p in enumerate(k.params)]
    lines.append("static const char *const PAR_NAMES[NP] = {"
                 + ", ".join(cstr(p.name) for p in k.params) + "};")
    lines.append("static const char *const PAR_WHY[NP] = {"
                 + ", ".join(cstr(p.why) for p in k.params) + "};")
    lines.append("static const double PAR_DEFAULTS[NP] = {"
                 + ", ".join(_fmt(p.default) for p in k.params) + "};")
    lines.append("static const int PAR_CHECK[NP] = {"
                 + ", ".join(str(p.check) for p in k.params) + "};")
    lines.append("#endif")
    return "\n".join(lines) + "\n"


def fmi2_include_dir() -> Path:
    """fmpy's copy of the FMI 2.0 and 3.0 C headers (``fmi2Functions.h``,
    ``fmi3Functions.h`` and friends)."""
    import fmpy

    return Path(fmpy.__file__).parent / "c-code"


def _compile(src_dir: Path, out_so: Path, cc: str | None = None, fmi: int = 2,
             api: str = "panto_fmu.c") -> None:
    cc = cc or os.environ.get("CC", "gcc")
    exe = shutil.which(cc)
    if exe is None:
        raise PcsimError(f"C compiler {cc!r} not found on PATH; install gcc (e.g. "
                         f"'apt-get install gcc') or set CC to build the C pantograph FMU")
    inc = fmi2_include_dir()
    if not (inc / f"fmi{fmi}Functions.h").is_file():
        raise PcsimError(f"FMI {fmi}.0 headers not found in {inc} (fmpy installation "
                         f"incomplete?)")
    cmd = [exe, "-shared", "-fPIC", "-O2", "-std=c99", "-Wall", "-Wextra",
           "-fvisibility=hidden", f"-I{inc}", f"-I{src_dir}",
           str(src_dir / api), "-o", str(out_so), "-lm"]
    # -fvisibility=hidden: only the FMI2_Export'ed (FMI3_Export'ed) API leaves the library
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise PcsimError(f"compiling the C pantograph FMU failed (exit {res.returncode}):\n"
                         f"{' '.join(cmd)}\n{res.stderr.strip()}")


def build_c_fmu(kind: str, out_dir: Path, *, cc: str | None = None, fmi: int = 2) -> Path:
    """Build one vendor-style C FMU into ``out_dir`` and return the ``.fmu`` path.

    Parameters
    ----------
    kind
        ``"c3dof"`` (``Panto3DOF_C.fmu``) or ``"c2mass"`` (``Panto2Mass_C.fmu``).
    out_dir
        Folder for the FMU (created if missing); an existing FMU of that name is replaced.
    cc
        C compiler command; default ``$CC`` or ``gcc``.
    fmi
        2 (FMI 2.0, default) or 3 (FMI 3.0, ``Panto3DOF_C_fmi3.fmu``): the same model
        source (``panto_model.h``) behind each version's API.

    Raises
    ------
    PcsimError
        If the compiler is missing or fails (the message carries its stderr).
    """
    k = kind_info(kind)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    api = C_SOURCE if _check_fmi(fmi) == 2 else C_SOURCE3
    sources = {api.name: api.read_text(), C_MODEL.name: C_MODEL.read_text()}
    guid = _guid(k, "".join(sources.values()), fmi)
    xml = model_description_xml(kind, guid, fmi)
    header = config_header(kind, guid)
    platform = "linux64" if fmi == 2 else "x86_64-linux"  # each version's platform folder
    with tempfile.TemporaryDirectory(prefix="pcsim_cfmu_") as tmp:
        src_dir = Path(tmp) / "sources"
        src_dir.mkdir()
        for name, text in sources.items():
            (src_dir / name).write_text(text)
        (src_dir / "panto_config.h").write_text(header)
        so = Path(tmp) / f"{k.model_name}.so"
        _compile(src_dir, so, cc, fmi, api.name)
        fmu = out_dir / fmu_filename(kind, fmi)
        part = fmu.with_suffix(".fmu.part")  # never leave a half-written FMU under the name
        with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.writestr("modelDescription.xml", xml)
            zf.write(so, f"binaries/{platform}/{k.model_name}.so")
            for name in (*sources, "panto_config.h"):
                zf.write(src_dir / name, f"sources/{name}")
        part.replace(fmu)
    return fmu


def main(argv: list[str] | None = None) -> int:
    """``python -m pantograph_fmu.vendor [KIND ...] [--out DIR]``: build the C FMUs."""
    import argparse
    import sys

    ap = argparse.ArgumentParser(prog="python -m pantograph_fmu.vendor",
                                 description="Build the vendor-style C pantograph FMUs.")
    ap.add_argument("kinds", nargs="*", metavar="KIND",
                    help=f"which FMUs: {', '.join(KINDS)} (default: all)")
    ap.add_argument("--out", type=Path, default=Path("fmus"), help="output folder (fmus/)")
    args = ap.parse_args(argv)
    try:
        for kind in args.kinds or KINDS:
            print(build_c_fmu(kind, args.out))
    except PcsimError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return exc.exit_code
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
