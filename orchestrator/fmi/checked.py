"""The pantograph FMU as the master sees it: checked before use, then driven fast.

:meth:`CoSimFMU.open` reads ``modelDescription.xml`` and checks everything the master relies on
(FMI version, co-simulation, a binary for this platform, every mapped variable's existence,
type, causality and unit, every parameter name, state save/restore when needed) *before* any
FMU code runs, and reports every problem at once in one :class:`InputError`, each message
naming the FMU file and the scenario key to change.

After :meth:`CoSimFMU.setup` the hot path (:meth:`set_contact_force`, :meth:`do_step`,
:meth:`head`) calls the FMI functions on preallocated ctypes arrays and converts between SI
and the FMU's units with the mapping's scale factors ("how many SI units one FMU unit is").
A failed FMI call raises :class:`FmuError` naming the function, the status, the simulation
time and whatever the FMU logged.
"""

from __future__ import annotations

import collections
import ctypes
import hashlib
import logging
import math
import shutil
import tempfile
import zipfile
from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET

import fmpy
from fmpy import fmi2
from fmpy.fmi1 import FMICallException

from catenary_fe.errors import InputError, PcsimError
from orchestrator.interrupts import fmu_call
from orchestrator.scenario import FmuMapping, close_matches

log = logging.getLogger("pcsim.fmu")

_STATUS = ["ok", "warning", "discard", "error", "fatal", "pending"]

# Units the master understands: name -> (quantity, SI units per one of these units).
KNOWN_UNITS: dict[str, tuple[str, float]] = {
    "N": ("force", 1.0),
    "kN": ("force", 1000.0),
    "m": ("length", 1.0),
    "mm": ("length", 1.0e-3),
    "m/s": ("velocity", 1.0),
    "mm/s": ("velocity", 1.0e-3),
}
# SI base-unit exponents (kg, m, s) of each quantity, to judge units not in the table above
# from the FMU's own <UnitDefinitions><BaseUnit .../>.
_QUANTITY_EXPONENTS = {"force": (1, 1, -2), "length": (0, 1, 0), "velocity": (0, 1, -1)}
_SI_NAME = {"force": "N", "length": "m", "velocity": "m/s"}

# What the master needs of each mapped variable: mapping field -> (causalities, quantity,
# required, what it is for).
_ROLES: dict[str, tuple[tuple[str, ...], str, bool, str]] = {
    "contact_force": (("input",), "force", True, "the contact force the master sets"),
    "head_displacement": (("output",), "length", True, "the head position the master reads"),
    "head_velocity": (("output",), "velocity", True, "the head velocity the master reads"),
    "static_force": (("parameter",), "force", False,
                     "the parameter that receives pantograph.static_force_N"),
    "initial_position": (("parameter",), "length", False,
                         "the parameter that receives the head's initial position"),
}


class FmuError(PcsimError):
    """An FMI call failed, an FMU output is unusable, or the FMU process failed.

    Attributes
    ----------
    path : Path
        The FMU file.
    function : str
        The FMI function, e.g. ``"fmi2DoStep"``.
    status : int
        The FMI status it returned (3 = error, 4 = fatal; -1 if it returned no status, e.g.
        because the FMU process died or the call timed out).
    time_s : float
        Simulation time of the call (s): the start of the step for ``fmi2DoStep``, the FMU's
        current time otherwise.
    fmu_log : list[str]
        What the FMU logged with status warning or worse just before.
    variable : str or None
        The FMU variable concerned, when there is one (e.g. a non-finite output).
    role : str or None
        Its mapping key, e.g. ``"pantograph.mapping.head_displacement"``.
    """

    def __init__(self, path: Path, function: str, status: int, time_s: float,
                 fmu_log: list[str] | None = None, detail: str = "", *,
                 variable: str | None = None, role: str | None = None,
                 message: str | None = None):
        self.path, self.function, self.status, self.time_s = Path(path), function, status, time_s
        self.fmu_log = list(fmu_log or [])
        self.variable, self.role = variable, role
        if message is None:
            label = _STATUS[status] if 0 <= status < len(_STATUS) else "no status"
            message = f"{function} failed with status {status} ({label}) at " \
                      f"t = {time_s:.9g} s"
            if detail:
                message += f": {detail}"
        msg = f"{self.path.name}: {message}"
        if self.fmu_log:
            msg += "; the FMU logged: " + " | ".join(self.fmu_log)
        self.message = message
        super().__init__(msg)


def nonfinite_output(path: Path, variable: str, role: str, value: float, time_s: float,
                     fmu_log: list[str] | None = None) -> FmuError:
    """The error for an FMU output that is NaN or infinite (read with status OK)."""
    return FmuError(path, "fmi2GetReal", 0, time_s, fmu_log, variable=variable, role=role,
                    message=f"output '{variable}' ({role}) is {value!r} at t = {time_s:.9g} s; "
                            f"the FMU reported no error, so its model diverged or failed "
                            f"silently")


# --------------------------------------------------------------------------- FMU log messages
#
# fmpy's native proxy formats the FMU's printf-style messages but keeps ONE Python logger for
# the whole process, so a single dispatcher routes each message to its CoSimFMU by the
# componentEnvironment pointer (a small integer id we give each instance).

_instances: dict[int, "CoSimFMU"] = {}
_next_id = [1]


def _dispatch_log(env, instance_name, status, category, message) -> None:
    text = message.decode("utf-8", "replace") if message else ""
    obj = _instances.get(env or 0)
    if obj is None:  # an FMU not opened through CoSimFMU (e.g. fmpy.simulate_fmu)
        fmi2.printLogMessage(env, instance_name, status, category, message)
        return
    obj._on_log(status, category.decode("utf-8", "replace") if category else "", text)


_dispatch_cb = fmi2.fmi2CallbackLoggerTYPE(_dispatch_log)


def _make_callbacks(env_id: int) -> fmi2.fmi2CallbackFunctions:
    cb = fmi2.fmi2CallbackFunctions()
    cb.logger = _dispatch_cb
    cb.allocateMemory = fmi2.fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
    cb.freeMemory = fmi2.fmi2CallbackFreeMemoryTYPE(fmpy.free)
    cb.stepFinished = fmi2.fmi2StepFinishedTYPE()  # NULL: doStep never runs asynchronously
    cb.componentEnvironment = env_id
    from fmpy.logging import addLoggerProxy

    addLoggerProxy(ctypes.byref(cb))
    return cb


# --------------------------------------------------------------------------- checks

def _scenario_param_key(name: str) -> str:
    """The dotted scenario key of an FMU parameter (quoted when the name has dots)."""
    return f'pantograph.parameters."{name}"' if "." in name else f"pantograph.parameters.{name}"


def _unit_of(v) -> str | None:
    if v.unit:
        return v.unit
    if v.declaredType is not None and v.declaredType.unit:
        return v.declaredType.unit
    return None


def _unit_factor(unit: str, md) -> tuple[str | None, float | None]:
    """(quantity, SI factor) of a unit: from the known table, else from the FMU's BaseUnit."""
    if unit in KNOWN_UNITS:
        return KNOWN_UNITS[unit]
    for u in md.unitDefinitions:
        if u.name == unit and u.baseUnit is not None:
            b = u.baseUnit
            if b.offset:
                return None, None  # affine units (degC-like) cannot be a scale factor
            for q, exps in _QUANTITY_EXPONENTS.items():
                if (b.kg, b.m, b.s) == exps and not (b.A or b.K or b.mol or b.cd or b.rad):
                    return q, float(b.factor)
            return "other", float(b.factor)
    return None, None


def _param_unit(v) -> str:
    """A parameter's unit for a listing: the declared one, else a trailing ``[unit]`` of its
    description (how pythonfmu FMUs, ours included, state it), else 'no unit'."""
    import re

    m = re.search(r"\[([^\[\]]+)\]\s*$", v.description or "")
    return _unit_of(v) or (m.group(1) if m else "no unit")


def _describe(v) -> dict[str, Any]:
    return {"name": v.name, "value_reference": v.valueReference, "type": v.type,
            "causality": v.causality, "variability": v.variability, "initial": v.initial,
            "unit": _unit_of(v), "start": v.start, "description": v.description}


def _available(variables) -> str:
    rows = [f"{v.name} ({v.causality}, {_unit_of(v) or 'no unit'})" for v in variables]
    return "available variables: " + ", ".join(rows)


# An FMU archive is untrusted input: its members must stay inside the extraction folder and
# its extracted size is bounded. zipfile never writes more than a member's declared size, so
# the declared sizes bound what extraction writes.
MAX_EXTRACT_BYTES = 1 << 30  # 1 GiB: far above any pantograph FMU (ours: under 1 MB)
MAX_MEMBERS = 10_000
_S_IFMT, _S_IFLNK = 0o170000, 0o120000


def archive_problems(path: Path, zf: zipfile.ZipFile, *,
                     max_bytes: int | None = None) -> list[str]:
    """Why an FMU archive must not be extracted: members with an absolute path, a drive,
    ``..`` or a backslash, symbolic links, too many members, or more than ``max_bytes``
    (default :data:`MAX_EXTRACT_BYTES`) once extracted."""
    max_bytes = MAX_EXTRACT_BYTES if max_bytes is None else max_bytes
    p: list[str] = []
    infos = zf.infolist()
    if len(infos) > MAX_MEMBERS:
        p.append(f"{path}: refused: the archive has {len(infos)} members, more than the "
                 f"{MAX_MEMBERS} an FMU may have")
    total = 0
    for info in infos:
        name = info.filename
        parts = name.replace("\\", "/").split("/")
        if name.startswith(("/", "\\")) or (len(name) > 1 and name[1] == ":"):
            p.append(f"{path}: refused: member '{name}' has an absolute path (an FMU's members "
                     f"must lie inside the folder it is extracted to)")
        elif ".." in parts:
            p.append(f"{path}: refused: member '{name}' contains '..' and would be written "
                     f"outside the folder the FMU is extracted to")
        elif "\\" in name:
            p.append(f"{path}: refused: member '{name}' contains a backslash (FMU paths use "
                     f"'/')")
        if (info.external_attr >> 16) & _S_IFMT == _S_IFLNK:
            p.append(f"{path}: refused: member '{name}' is a symbolic link (it could point "
                     f"outside the folder the FMU is extracted to)")
        total += info.file_size
    if total > max_bytes:
        packed = sum(i.compress_size for i in infos)
        p.append(f"{path}: refused: the archive would extract to {total:,} bytes from "
                 f"{packed:,} compressed, more than the limit of {max_bytes:,} bytes "
                 f"(a zip bomb, or not an FMU)")
    return p


def extract_fmu(path: Path, dest: Path) -> Path:
    """Extract an FMU archive into the existing folder ``dest`` after :func:`archive_problems`
    found nothing; returns ``dest``.

    Raises
    ------
    InputError
        If the archive is unsafe (checked again here: the file may have changed since).
    """
    path, dest = Path(path), Path(dest)
    root = dest.resolve()
    try:
        with zipfile.ZipFile(path) as zf:
            problems = archive_problems(path, zf)
            if problems:
                raise InputError(problems)
            for info in zf.infolist():
                target = (root / info.filename).resolve()
                if target != root and root not in target.parents:  # belt and braces
                    raise InputError(f"{path}: refused: member '{info.filename}' would be "
                                     f"written outside {root}")
                zf.extract(info, root)
    except (zipfile.BadZipFile, OSError) as exc:
        raise InputError(f"{path}: cannot extract the FMU ({exc})") from None
    return dest


def _read_raw_version(path: Path) -> tuple[str | None, list[str], list[str]]:
    """(fmiVersion, zip member names, problems) without trusting anything inside."""
    if not path.exists():
        return None, [], [f"{path}: FMU file not found"]
    if not path.is_file() or not zipfile.is_zipfile(path):
        return None, [], [f"{path}: not an FMU (an FMU is a zip archive)"]
    try:
        with zipfile.ZipFile(path) as zf:
            names = zf.namelist()
            unsafe = archive_problems(path, zf)
            if unsafe:
                return None, names, unsafe
            if "modelDescription.xml" not in names:
                return None, names, [f"{path}: not an FMU: no modelDescription.xml in the "
                                     f"archive"]
            root = ET.fromstring(zf.read("modelDescription.xml"))
    except (zipfile.BadZipFile, ET.ParseError, OSError) as exc:
        return None, [], [f"{path}: cannot read modelDescription.xml ({exc})"]
    if root.tag != "fmiModelDescription":
        return None, names, [f"{path}: modelDescription.xml has root <{root.tag}>, not "
                             f"<fmiModelDescription>"]
    return root.get("fmiVersion"), names, []


def check_fmu(path: Path, mapping: FmuMapping, parameters: dict[str, float], *,
              need_state: bool = False) -> tuple[Any, list[str]]:
    """All problems that would stop this FMU from working with this mapping.

    Nothing of the FMU is loaded or run. Returns (model description or None, problems); each
    problem names the FMU file and the scenario key to change.
    """
    path = Path(path)
    version, names, problems = _read_raw_version(path)
    if problems:
        return None, problems
    if version != "2.0":
        hint = " (FMI 3.0 is not supported yet)" if str(version).startswith("3") else ""
        return None, [f"{path}: fmiVersion is {version!r}; pcsim needs an FMI 2.0 "
                      f"co-simulation FMU{hint}"]
    try:
        md = fmpy.read_model_description(str(path), validate=False)
    except Exception as exc:  # fmpy raises plain Exception for malformed descriptions
        return None, [f"{path}: modelDescription.xml is not valid FMI 2.0: {exc}"]

    p: list[str] = []
    cs = md.coSimulation
    if cs is None:
        if md.modelExchange is not None:
            p.append(f"{path}: is a model exchange only FMU; pcsim needs co-simulation (an "
                     f"FMU that integrates itself in doStep)")
        else:
            p.append(f"{path}: declares neither CoSimulation nor ModelExchange")
    else:
        lib = f"binaries/{fmpy.platform}/{cs.modelIdentifier}{fmpy.sharedLibraryExtension}"
        if lib not in names:
            have = sorted({n.split("/")[1] for n in names
                           if n.startswith("binaries/") and n.count("/") >= 2 and
                           not n.endswith("/")})
            p.append(f"{path}: no binary for this platform: {lib} is missing (binaries in the "
                     f"FMU: {', '.join(have) or 'none'})")
        if need_state and not cs.canGetAndSetFMUstate:
            p.append(f"{path}: does not declare canGetAndSetFMUstate, which "
                     f"simulation.scheme = 'iterative' needs to repeat a step; use "
                     f"'gauss-seidel' or 'jacobi', or an FMU that can save its state")

    by_name = {v.name: v for v in md.modelVariables}
    missing_reported = False
    for fld, (causalities, quantity, required, purpose) in _ROLES.items():
        name = getattr(mapping, fld)
        key = f"pantograph.mapping.{fld}"
        if not name:
            if required:
                p.append(f"{path}: {key} is empty, but the master needs {purpose}")
            continue
        v = by_name.get(name)
        if v is None:
            near = close_matches(name, by_name)
            hint = f"; did you mean '{near[0]}'?" if near else ""
            avail = "" if missing_reported else "; " + _available(md.modelVariables)
            missing_reported = True  # list the variables once, not per missing name
            p.append(f"{path}: {key} = '{name}': no such variable in the FMU ({purpose})"
                     f"{hint}{avail}")
            continue
        if v.type != "Real":
            p.append(f"{path}: {key} = '{name}' is of type {v.type}; it must be Real")
        if v.causality not in causalities:
            p.append(f"{path}: {key} = '{name}' has causality '{v.causality}'; {purpose} must "
                     f"have causality '{causalities[0]}'")
        unit = _unit_of(v)
        if unit:
            q, factor = _unit_factor(unit, md)
            scale = getattr(mapping, f"{fld}_scale")
            if q is not None and q != quantity:
                p.append(f"{path}: {key} = '{name}' declares unit '{unit}', which is not a "
                         f"{quantity}")
            elif factor is not None and not math.isclose(abs(scale), factor, rel_tol=1e-9):
                # the unit fixes the size of the scale; its sign (the direction) is the user's
                want = math.copysign(factor, scale)
                p.append(f"{path}: {key} = '{name}' declares unit '{unit}' (1 {unit} = "
                         f"{factor:g} {_SI_NAME[quantity]}) but {key}_scale = {scale:g}; set "
                         f"{key}_scale = {want:g}")

    master_set = {getattr(mapping, f): f for f in ("static_force", "initial_position")
                  if getattr(mapping, f)}
    listed = False  # the FMU's parameters are listed once, with the first unknown name
    for name in parameters:
        key = _scenario_param_key(name)
        v = by_name.get(name)
        if v is None:
            params = [x for x in md.modelVariables if x.causality == "parameter"]
            near = close_matches(name, [x.name for x in params])
            hint = f"; did you mean '{near[0]}'?" if near else ""
            if not listed:
                hint += "; the FMU's parameters: " + (", ".join(
                    f"{x.name} ({_param_unit(x)})" for x in params) or "none")
                listed = True
            p.append(f"{path}: {key}: the FMU has no variable '{name}'{hint}")
            continue
        if v.causality != "parameter":
            p.append(f"{path}: {key}: '{name}' has causality '{v.causality}', not 'parameter'")
        elif v.variability not in ("fixed", "tunable"):
            p.append(f"{path}: {key}: '{name}' has variability '{v.variability}' and cannot "
                     f"be set")
        if v.type != "Real":
            p.append(f"{path}: {key}: '{name}' is of type {v.type}; only Real parameters can "
                     f"be set")
        if name in master_set:
            p.append(f"{path}: {key}: '{name}' is set by the master through "
                     f"pantograph.mapping.{master_set[name]}; remove it from "
                     f"pantograph.parameters")
    return md, p


# --------------------------------------------------------------------------- the wrapper

class CheckedFMU:
    """What every pantograph port made from an FMU file has (:class:`CoSimFMU` in this
    process, :class:`orchestrator.fmi.child.ChildFMU` in a child): the file, its sha256, the
    model's name and GUID, set by :meth:`_checked` once :func:`check_fmu` found nothing
    wrong. Made by the subclass's ``open``, never by calling the class."""

    path: Path
    sha256: str
    model_name: str
    guid: str

    def __init__(self, *_: Any, **__: Any):
        raise TypeError(f"use {type(self).__name__}.open(path, mapping, parameters)")

    @classmethod
    def _checked(cls, path: Path, mapping: FmuMapping, parameters: dict[str, float],
                 need_state: bool):
        """(a new, empty instance with the file's identity, its model description), or an
        InputError with every problem :func:`check_fmu` finds."""
        path = Path(path)
        md, problems = check_fmu(path, mapping, parameters, need_state=need_state)
        if problems:
            raise InputError(problems)
        self = object.__new__(cls)
        self.path = path
        self.sha256 = hashlib.sha256(path.read_bytes()).hexdigest()
        self.model_name = md.modelName
        self.guid = md.guid
        return self, md


class CoSimFMU(CheckedFMU):
    """One instance of an FMI 2.0 co-simulation pantograph FMU, in SI units.

    Create with :meth:`open` (checks, loads the library, runs nothing), then :meth:`setup`
    (instantiate and initialise), then per macro step :meth:`set_contact_force`,
    :meth:`do_step`, :meth:`head`. :meth:`close` (or a ``with`` block) releases everything.
    """

    # ---------------------------------------------------------------- construction
    @classmethod
    def open(cls, path: Path, mapping: FmuMapping, parameters: dict[str, float], *,
             need_state: bool = False, instance_name: str = "pantograph",
             unzip_dir: Path | None = None) -> "CoSimFMU":
        """Check the FMU against the mapping and load its library; nothing is instantiated.

        Parameters
        ----------
        path
            The ``.fmu`` file.
        mapping
            Master interface -> FMU variable names and scales.
        parameters
            FMU parameter name -> value in the FMU's own units, set before initialisation.
        need_state
            The run will save and restore the FMU state (iterative coupling).
        instance_name
            FMI instance name (appears in the FMU's log messages).
        unzip_dir
            A folder the caller has already extracted the FMU into with
            :func:`extract_fmu` (and removes itself); default: a temporary folder of this
            instance, removed by :meth:`close`.

        Raises
        ------
        InputError
            With every problem found (file, version, interface, variables, units, state).
        """
        self, md = cls._checked(path, mapping, parameters, need_state)
        path = self.path
        self._md = md
        self._mapping = mapping
        self._parameters = dict(parameters)
        self._need_state = need_state
        # a master that may roll a step back must tell the FMU so (FMI_NOTES)
        self._no_set_prior = fmi2.fmi2False if need_state else fmi2.fmi2True
        self._instance_name = instance_name
        self._log: collections.deque[str] = collections.deque(maxlen=20)
        self._fmu = None
        self._component = None
        self._initialised = False
        self._fatal = False
        self._t = float("nan")
        self._states: list[Any] = []
        self._state_t: dict[int, float] = {}  # id(state) -> the FMU time it was taken at
        by_name = {v.name: v for v in md.modelVariables}
        self._vr = {n: v.valueReference for n, v in by_name.items()}
        self._vars = by_name
        # the master's SI value divided by the scale gives FMU units; kept as reciprocals so
        # the hot path multiplies
        self._fc_per_N = 1.0 / mapping.contact_force_scale
        self._z_scale = mapping.head_displacement_scale
        self._v_scale = mapping.head_velocity_scale
        self._vr_in = (fmi2.fmi2ValueReference * 1)(self._vr[mapping.contact_force])
        self._val_in = (fmi2.fmi2Real * 1)()
        self._vr_out = (fmi2.fmi2ValueReference * 2)(self._vr[mapping.head_displacement],
                                                    self._vr[mapping.head_velocity])
        self._val_out = (fmi2.fmi2Real * 2)()
        self._unbind()
        self._env_id = _next_id[0]
        _next_id[0] += 1
        self._own_unzip = unzip_dir is None
        self._unzip = Path(tempfile.mkdtemp(prefix="pcsim_fmu_")) if unzip_dir is None \
            else Path(unzip_dir)
        try:
            if self._own_unzip:
                extract_fmu(path, self._unzip)
            self._fmu = fmi2.FMU2Slave(guid=md.guid, unzipDirectory=str(self._unzip),
                                       modelIdentifier=md.coSimulation.modelIdentifier,
                                       instanceName=instance_name)
        except InputError:
            self._remove_unzip()
            raise
        except Exception as exc:  # a binary that does not load (wrong arch, missing symbol)
            self._remove_unzip()
            raise InputError([f"{path}: cannot load the FMU's binary: {exc}"]) from None
        except BaseException:  # Ctrl-C or SIGTERM during the extraction: leave no folder
            self._remove_unzip()
            raise
        return self

    # ---------------------------------------------------------------- errors and log
    def _on_log(self, status: int, category: str, text: str) -> None:
        # one line per message: the CLI prints one line per problem
        text = " ".join(text.split())
        # Discard and worse reach the user inside the FmuError that follows, so they are not
        # printed twice; a warning may have no error after it
        level = logging.DEBUG if status == fmi2.fmi2OK else \
            logging.WARNING if status == fmi2.fmi2Warning else logging.INFO
        log.log(level, "%s [%s] %s", self.path.name, category, text)
        if status != fmi2.fmi2OK:
            self._log.append(text)

    def _error(self, function: str, status: int, t: float, detail: str = "") -> FmuError:
        if status == fmi2.fmi2Fatal:
            self._fatal = True  # FMI 2.0: after Fatal no further call is allowed
        msgs = list(self._log)
        self._log.clear()
        return FmuError(self.path, function, status, t, msgs, detail)

    def _call(self, function: str, t: float, *args: Any) -> None:
        """A setup-time FMI call through fmpy, turning failures into FmuError."""
        try:
            with fmu_call:
                st = getattr(self._fmu, function)(*args)
        except FMICallException as exc:
            raise self._error(function, exc.status, t) from None
        if st == fmi2.fmi2Warning:
            log.warning("%s: %s returned a warning at t = %g s", self.path.name, function, t)

    # ---------------------------------------------------------------- setup
    def setup(self, t0_s: float, static_force_N: float, initial_position_m: float) -> None:
        """Instantiate and initialise the FMU at ``t0_s`` (s).

        The FMU parameters from the scenario are set as given (FMU units); the static force
        (N) and initial head position (m) are scaled into the FMU's units and set through the
        mapping (if the FMU has those parameters); the contact force input is set to the
        static force, since the FMU starts in static equilibrium.
        """
        if self._fmu is None:
            raise PcsimError(f"{self.path.name}: setup() after close()")
        if self._initialised:
            raise PcsimError(f"{self.path.name}: setup() called twice (reset() first)")
        m = self._mapping
        if self._component is None:  # not after reset(): the instance is still there
            self._cb = _make_callbacks(self._env_id)
            _instances[self._env_id] = self
            try:
                # loggingOn: pythonfmu forwards nothing, not even the text of the exception
                # behind a Fatal status, unless debug logging is on; with no category filter,
                # since it logs that text under the empty category. OK-status messages are
                # only logged at DEBUG level here.
                with fmu_call:
                    self._fmu.instantiate(callbacks=self._cb, loggingOn=True)
            except Exception:
                raise self._error("fmi2Instantiate", -1, t0_s,
                                  "the FMU returned no instance") from None
            self._component = self._fmu.component
        self._call("fmi2SetupExperiment", t0_s, self._component, fmi2.fmi2False, 0.0,
                   float(t0_s), fmi2.fmi2False, 0.0)
        names = list(self._parameters)
        values = [float(self._parameters[n]) for n in names]
        if m.static_force:
            names.append(m.static_force)
            values.append(static_force_N / m.static_force_scale)
        else:
            log.warning("%s: pantograph.mapping.static_force is empty, so the FMU uses its own "
                        "static force, not %g N", self.path.name, static_force_N)
        if m.initial_position:
            names.append(m.initial_position)
            values.append(initial_position_m / m.initial_position_scale)
        names.append(m.contact_force)
        values.append(static_force_N * self._fc_per_N)
        vr = (fmi2.fmi2ValueReference * len(names))(*[self._vr[n] for n in names])
        val = (fmi2.fmi2Real * len(names))(*values)
        self._call("fmi2SetReal", t0_s, self._component, vr, len(names), val)
        self._call("fmi2EnterInitializationMode", t0_s, self._component)
        self._call("fmi2ExitInitializationMode", t0_s, self._component)
        self._initialised = True
        self._t = float(t0_s)
        # Bound once to the raw ctypes functions: fmpy's wrapper adds ~10 us a call (its
        # logging hook), a third of a coarse FE step; the status is checked here instead.
        fns = getattr(self._fmu, "_functions", {})
        self._set_real = fns.get("fmi2SetReal", self._fmu.fmi2SetReal)
        self._get_real = fns.get("fmi2GetReal", self._fmu.fmi2GetReal)
        self._do_step = fns.get("fmi2DoStep", self._fmu.fmi2DoStep)

    def _unbind(self) -> None:
        """Point the hot-path calls at a stub: calling into an unloaded library would crash
        the process instead of raising."""
        def not_ready(*_: Any) -> int:
            raise PcsimError(f"{self.path.name}: the FMU is not set up (setup() not called, "
                             f"or close() already called)")
        self._set_real = self._get_real = self._do_step = not_ready

    # ---------------------------------------------------------------- hot path
    def set_contact_force(self, F_N: float) -> None:
        """Set the contact force (N, compressive positive) for the next step."""
        self._val_in[0] = F_N * self._fc_per_N
        try:
            with fmu_call:
                st = self._set_real(self._component, self._vr_in, 1, self._val_in)
        except FMICallException as exc:
            raise self._error("fmi2SetReal", exc.status, self._t) from None
        if st:
            self._nonzero_status(st, "fmi2SetReal", self._t)

    def do_step(self, t_s: float, h_s: float) -> None:
        """Advance the FMU from ``t_s`` by ``h_s`` (s)."""
        self._t = t_s
        try:
            with fmu_call:
                st = self._do_step(self._component, t_s, h_s, self._no_set_prior)
        except FMICallException as exc:
            raise self._error("fmi2DoStep", exc.status, t_s, f"step h = {h_s:g} s") from None
        if st:
            self._nonzero_status(st, "fmi2DoStep", t_s, f"step h = {h_s:g} s")
        self._t = t_s + h_s  # the FMU's time now: what head() reads belongs to it

    def head(self) -> tuple[float, float]:
        """Head position (m) and velocity (m/s), upward positive, at the current time.

        Raises
        ------
        FmuError
            If the call fails, or if either value is NaN or infinite (a NaN position would
            otherwise read as "no contact"); ``variable`` and ``role`` name the output.
        """
        try:
            with fmu_call:
                st = self._get_real(self._component, self._vr_out, 2, self._val_out)
        except FMICallException as exc:
            raise self._error("fmi2GetReal", exc.status, self._t) from None
        if st:
            self._nonzero_status(st, "fmi2GetReal", self._t)
        v = self._val_out
        z, w = v[0], v[1]
        if not (math.isfinite(z) and math.isfinite(w)):
            raise self._nonfinite(z, w)
        return z * self._z_scale, w * self._v_scale

    def _nonfinite(self, z: float, w: float) -> FmuError:
        fld, value = ("head_displacement", z) if not math.isfinite(z) else ("head_velocity", w)
        msgs = list(self._log)
        self._log.clear()
        return nonfinite_output(self.path, getattr(self._mapping, fld),
                                f"pantograph.mapping.{fld}", value, self._t, msgs)

    def _nonzero_status(self, st: int, function: str, t: float, detail: str = "") -> None:
        """A hot-path call returned non-OK: Discard and worse raise, Warning is logged."""
        if st > 1:
            raise self._error(function, st, t, detail)
        self._warned(function)

    def _warned(self, function: str) -> None:
        msgs = list(self._log)
        self._log.clear()
        log.warning("%s: %s returned a warning at t = %.9g s%s", self.path.name, function,
                    self._t, (": " + " | ".join(msgs)) if msgs else "")

    # ---------------------------------------------------------------- state
    def _require_state(self) -> None:
        if not self._need_state:
            raise PcsimError(f"{self.path.name}: opened without need_state=True, so its state "
                             f"cannot be saved (the FMU was told no step would be repeated)")

    def get_state(self) -> object:
        """Save the FMU's state (an opaque handle; release it with :meth:`free_state`)."""
        self._require_state()
        state = fmi2.fmi2FMUstate()
        try:
            with fmu_call:
                self._fmu.fmi2GetFMUstate(self._component, ctypes.byref(state))
        except FMICallException as exc:
            raise self._error("fmi2GetFMUstate", exc.status, self._t) from None
        self._states.append(state)
        self._state_t[id(state)] = self._t
        return state

    def set_state(self, s: object) -> None:
        """Restore a state saved by :meth:`get_state`."""
        self._require_state()
        try:
            with fmu_call:
                self._fmu.fmi2SetFMUstate(self._component, s)
        except FMICallException as exc:
            raise self._error("fmi2SetFMUstate", exc.status, self._t) from None
        self._t = self._state_t.get(id(s), self._t)

    def free_state(self, s: object) -> None:
        """Release a saved state."""
        if s not in self._states:
            return  # already freed (or freed by close)
        self._states.remove(s)
        self._state_t.pop(id(s), None)
        try:
            with fmu_call:
                self._fmu.fmi2FreeFMUstate(self._component, ctypes.byref(s))
        except FMICallException as exc:
            raise self._error("fmi2FreeFMUstate", exc.status, self._t) from None

    # ---------------------------------------------------------------- info and teardown
    def describe_variables(self) -> list[dict]:
        """Every FMU variable: name, value_reference, type, causality, variability, initial,
        unit, start, description."""
        return [_describe(v) for v in self._md.modelVariables]

    def close(self) -> None:
        """Terminate and free the instance, unload the library, delete the extracted files.

        Safe to call more than once and after a failure.
        """
        fmu, self._fmu = self._fmu, None
        if fmu is None:
            return
        self._unbind()
        try:
            with fmu_call:  # an FMU's own teardown code runs to its end too
                self._teardown(fmu)
        finally:
            _instances.pop(self._env_id, None)
            self._remove_unzip()

    def _teardown(self, fmu) -> None:
        """fmi2FreeFMUstate, fmi2Terminate and fmi2FreeInstance as far as allowed, then
        unload the library."""
        if self._component is not None and not self._fatal:
            for s in self._states:
                try:
                    fmu.fmi2FreeFMUstate(self._component, ctypes.byref(s))
                except FMICallException:
                    pass
            self._states.clear()
            if self._initialised:
                try:
                    fmu.fmi2Terminate(self._component)
                except FMICallException as exc:
                    log.warning("%s: fmi2Terminate failed with status %d", self.path.name,
                                exc.status)
            fmu.fmi2FreeInstance(self._component)
        self._component = None
        fmu.freeLibrary()

    def _remove_unzip(self) -> None:
        if self._own_unzip:
            shutil.rmtree(self._unzip, ignore_errors=True)

    def __enter__(self) -> "CoSimFMU":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def __del__(self) -> None:  # last resort; close() is the way
        try:
            self.close()
        except Exception:
            pass

    def __repr__(self) -> str:
        return f"CoSimFMU({self.path.name!r}, model={self.model_name!r})"

    # ---------------------------------------------------------------- reuse
    def reset(self, parameters: dict[str, float] | None = None) -> None:
        """Back to the state right after instantiation (``fmi2Reset``), so that
        :meth:`setup` starts a new run without extracting or loading the FMU again (a worker
        running many points reuses one instance: FMI_NOTES, fmpy #30).

        ``parameters`` (FMU units) replace those the next :meth:`setup` sets; check their
        names first with :func:`check_fmu`. Saved states are released. After a Fatal status
        or :meth:`close` the FMU cannot be reset: a :class:`PcsimError` says so, and the
        caller opens a new one.
        """
        if self._fmu is None:
            raise PcsimError(f"{self.path.name}: reset() after close()")
        if self._fatal:
            raise PcsimError(f"{self.path.name}: the FMU returned Fatal; it cannot be reset")
        if self._component is not None:
            for s in self._states:
                try:
                    self._fmu.fmi2FreeFMUstate(self._component, ctypes.byref(s))
                except FMICallException:
                    pass
            self._states.clear()
            self._unbind()
            self._initialised = False
            self._call("fmi2Reset", self._t, self._component)
        if parameters is not None:
            self._parameters = dict(parameters)
        self._t = float("nan")
