"""An FMU in this process: checked before use, then driven fast.

:class:`CoSimFMU` is the one in-process FMU wrapper. :meth:`CoSimFMU.open` checks
everything the master relies on (:func:`~orchestrator.fmi.checks.check_fmu`: the archive,
FMI version, co-simulation, a binary for this platform, every mapped variable's existence,
type, causality and unit, every parameter name, state save/restore when needed) *before*
any FMU code runs, and reports every problem at once in one :class:`InputError`, each
message naming the FMU file and the scenario key to change; only then is the archive
extracted (:func:`~orchestrator.fmi.archive.extract_fmu`) and the library loaded.

After :meth:`CoSimFMU.setup` the hot path (:meth:`set_contact_force`, :meth:`do_step`,
:meth:`head`) calls the FMI functions on preallocated ctypes arrays and converts between SI
and the FMU's units with the mapping's scale factors ("how many SI units one FMU unit is").
:meth:`set_real` and :meth:`get_real` reach any other Real variable by value reference, in
the FMU's own units. A failed FMI call raises :class:`FmuError` naming the function, the
status, the simulation time and whatever the FMU logged.

:class:`~orchestrator.fmi.system.SystemFMU` (an FMU of an FMU system, no pantograph
mapping) is this class opened through :meth:`CoSimFMU.load` after its own checks.
"""

from __future__ import annotations

import collections
import ctypes
import logging
import math
import shutil
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import fmpy
from fmpy import fmi2, fmi3
from fmpy.fmi1 import FMICallException

from catenary_fe.errors import InputError, PcsimError
from orchestrator.fmi.archive import extract_fmu
from orchestrator.fmi.checks import CheckedFile, check_fmu, describe_variable
from orchestrator.fmi.errors import FmuError, nonfinite_output
from orchestrator.interrupts import fmu_call
from orchestrator.scenario import FmuMapping

log = logging.getLogger("pcsim.fmu")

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


def _dispatch_log3(env, status, category, message) -> None:
    """FMI 3.0's logger: the message comes formatted, and the instance environment is the id."""
    text = message.decode("utf-8", "replace") if message else ""
    obj = _instances.get(env or 0)
    if obj is None:
        fmi3.printLogMessage(env, status, category or b"", message or b"")
        return
    obj._on_log(status, category.decode("utf-8", "replace") if category else "", text)


_dispatch_cb3 = fmi3.fmi3LogMessageCallback(_dispatch_log3)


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


# ---------------------------------------------------------------------- the FMI backends
#
# CoSimFMU is one interface over two FMI versions. What differs is kept here: the function
# names (in every error message), how an instance is made, how initialisation starts, and
# the arguments of the value and step functions. The hot-path functions are normalised to
# FMI 2.0's signatures, (instance, vr, n, values) and (instance, t, h, noSetFMUStatePrior).

class _Fmi2Api:
    """FMI 2.0 co-simulation through fmpy's ``FMU2Slave``."""

    version = "2.0"
    names = {"instantiate": "fmi2Instantiate", "set_real": "fmi2SetReal",
             "get_real": "fmi2GetReal", "set_integer": "fmi2SetInteger",
             "enter_init": "fmi2EnterInitializationMode",
             "exit_init": "fmi2ExitInitializationMode", "do_step": "fmi2DoStep",
             "get_state": "fmi2GetFMUstate", "set_state": "fmi2SetFMUstate",
             "free_state": "fmi2FreeFMUstate", "terminate": "fmi2Terminate",
             "free_instance": "fmi2FreeInstance", "reset": "fmi2Reset"}
    vref, real, integer, state = (fmi2.fmi2ValueReference, fmi2.fmi2Real, fmi2.fmi2Integer,
                                  fmi2.fmi2FMUstate)
    true, false = fmi2.fmi2True, fmi2.fmi2False
    stop_requested = False  # FMI 2.0's doStep cannot ask the master to stop

    @staticmethod
    def slave(md, unzip: Path, instance_name: str):
        return fmi2.FMU2Slave(guid=md.guid, unzipDirectory=str(unzip),
                              modelIdentifier=md.coSimulation.modelIdentifier,
                              instanceName=instance_name)

    def instantiate(self, owner: "CoSimFMU") -> None:
        """Instantiate ``owner._fmu``; raises Exception if the FMU returns no instance."""
        owner._cb = _make_callbacks(owner._env_id)
        # loggingOn: pythonfmu forwards nothing, not even the text of the exception behind a
        # Fatal status, unless debug logging is on; with no category filter, since it logs
        # that text under the empty category. OK-status messages are only logged at DEBUG
        # level here.
        owner._fmu.instantiate(callbacks=owner._cb, loggingOn=True)

    @staticmethod
    def before_values(call, comp, t0: float) -> None:
        call("fmi2SetupExperiment", t0, comp, fmi2.fmi2False, 0.0, float(t0), fmi2.fmi2False,
             0.0)

    @staticmethod
    def after_values(call, comp, t0: float) -> None:
        call("fmi2EnterInitializationMode", t0, comp)
        call("fmi2ExitInitializationMode", t0, comp)

    @staticmethod
    def value_args(comp, vr, n: int, val) -> tuple:
        return comp, vr, n, val

    def hot_functions(self, fmu) -> tuple:
        """The raw ctypes set-real, get-real and do-step functions. Bound once: fmpy's
        wrapper adds ~10 us a call (its logging hook), a third of a coarse FE step; the
        status is checked by the caller instead."""
        fns = getattr(fmu, "_functions", {})
        return (fns.get("fmi2SetReal", fmu.fmi2SetReal), fns.get("fmi2GetReal", fmu.fmi2GetReal),
                fns.get("fmi2DoStep", fmu.fmi2DoStep))


class _Fmi3Api:
    """FMI 3.0 co-simulation through fmpy's ``FMU3Slave``: typed ``Float64`` variables,
    ``fmi3InstantiateCoSimulation``, the start time given to
    ``fmi3EnterInitializationMode``, and a ``fmi3DoStep`` that reports back (its request
    to terminate is an error here: a pantograph that stops cannot carry a run on)."""

    version = "3.0"
    names = {"instantiate": "fmi3InstantiateCoSimulation", "set_real": "fmi3SetFloat64",
             "get_real": "fmi3GetFloat64", "set_integer": "fmi3SetInt32",
             "enter_init": "fmi3EnterInitializationMode",
             "exit_init": "fmi3ExitInitializationMode", "do_step": "fmi3DoStep",
             "get_state": "fmi3GetFMUState", "set_state": "fmi3SetFMUState",
             "free_state": "fmi3FreeFMUState", "terminate": "fmi3Terminate",
             "free_instance": "fmi3FreeInstance", "reset": "fmi3Reset"}
    vref, real, integer, state = (fmi3.fmi3ValueReference, fmi3.fmi3Float64, fmi3.fmi3Int32,
                                  fmi3.fmi3FMUState)
    true, false = fmi3.fmi3True, fmi3.fmi3False

    def __init__(self):
        self.stop_requested = False
        self._event = fmi3.fmi3Boolean()
        self._terminate = fmi3.fmi3Boolean()
        self._early = fmi3.fmi3Boolean()
        self._last_t = fmi3.fmi3Float64()

    @staticmethod
    def slave(md, unzip: Path, instance_name: str):
        return fmi3.FMU3Slave(guid=md.guid, unzipDirectory=str(unzip),
                              modelIdentifier=md.coSimulation.modelIdentifier,
                              instanceName=instance_name)

    def instantiate(self, owner: "CoSimFMU") -> None:
        fmu = owner._fmu
        resources = str(Path(fmu.unzipDirectory) / "resources") + "/"
        no_vars = (fmi3.fmi3ValueReference * 0)()
        owner._cb = (no_vars, _dispatch_cb3)  # kept alive as long as the instance
        fmu.component = fmu.fmi3InstantiateCoSimulation(
            fmu.instanceName.encode("utf-8"), fmu.guid.encode("utf-8"),
            resources.encode("utf-8"), fmi3.fmi3False, fmi3.fmi3True, fmi3.fmi3False,
            fmi3.fmi3False, no_vars, 0, fmi3.fmi3InstanceEnvironment(owner._env_id),
            _dispatch_cb3, fmi3.fmi3IntermediateUpdateCallback())
        if not fmu.component:
            raise RuntimeError("no instance")

    @staticmethod
    def before_values(call, comp, t0: float) -> None:
        pass  # the start time goes with fmi3EnterInitializationMode

    @staticmethod
    def after_values(call, comp, t0: float) -> None:
        call("fmi3EnterInitializationMode", t0, comp, fmi3.fmi3False, 0.0, float(t0),
             fmi3.fmi3False, 0.0)
        call("fmi3ExitInitializationMode", t0, comp)

    @staticmethod
    def value_args(comp, vr, n: int, val) -> tuple:
        return comp, vr, n, val, n

    def hot_functions(self, fmu) -> tuple:
        fns = getattr(fmu, "_functions", {})
        set_f = fns.get("fmi3SetFloat64", fmu.fmi3SetFloat64)
        get_f = fns.get("fmi3GetFloat64", fmu.fmi3GetFloat64)
        step_f = fns.get("fmi3DoStep", fmu.fmi3DoStep)
        refs = tuple(ctypes.byref(x) for x in (self._event, self._terminate, self._early,
                                               self._last_t))

        def set_real(comp, vr, n, val):
            return set_f(comp, vr, n, val, n)

        def get_real(comp, vr, n, val):
            return get_f(comp, vr, n, val, n)

        def do_step(comp, t, h, no_set_prior):
            st = step_f(comp, t, h, no_set_prior, *refs)
            self.stop_requested = bool(self._terminate.value)
            return st

        return set_real, get_real, do_step


_APIS = {"2.0": _Fmi2Api, "3.0": _Fmi3Api}


class CoSimFMU(CheckedFile):
    """One instance of an FMI 2.0 or 3.0 co-simulation pantograph FMU, in SI units.

    Create with :meth:`open` (checks, loads the library, runs nothing), then :meth:`setup`
    (instantiate and initialise), then per macro step :meth:`set_contact_force`,
    :meth:`do_step`, :meth:`head`. :meth:`set_real` and :meth:`get_real` set and read any
    other Real variable (the effects' frame inputs and outputs). :meth:`close` (or a
    ``with`` block) releases everything.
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
        path = Path(path)
        md, problems = check_fmu(path, mapping, parameters, need_state=need_state)
        if problems:
            raise InputError(problems)
        self = cls.load(path, md, need_state=need_state, instance_name=instance_name,
                        unzip_dir=unzip_dir)
        self._mapping = mapping
        self._parameters = dict(parameters)
        # the master's SI value divided by the scale gives FMU units; kept as reciprocals so
        # the hot path multiplies
        self._fc_per_N = 1.0 / mapping.contact_force_scale
        self._z_scale = mapping.head_displacement_scale
        self._v_scale = mapping.head_velocity_scale
        api = self._api
        self._vr_in = (api.vref * 1)(self._vr[mapping.contact_force])
        self._val_in = (api.real * 1)()
        self._vr_out = (api.vref * 2)(self._vr[mapping.head_displacement],
                                      self._vr[mapping.head_velocity])
        self._val_out = (api.real * 2)()
        return self

    @classmethod
    def load(cls, path: Path, md, *, need_state: bool = False,
             instance_name: str = "pantograph", unzip_dir: Path | None = None) -> "CoSimFMU":
        """Extract the FMU and load its library; nothing is instantiated.

        ``md`` is the FMU's model description, which the caller's checks found nothing wrong
        with: :func:`~orchestrator.fmi.checks.check_fmu` (:meth:`open`) or
        :func:`~orchestrator.fmi.checks.check_description` and the caller's own (an FMU of
        an FMU system). The other arguments are :meth:`open`'s.

        Raises
        ------
        InputError
            If the archive is unsafe or the binary does not load.
        """
        self = cls.identified(path, md)
        path = self.path
        self._md = md
        self._api = api = _APIS[md.fmiVersion]()
        self._fn = api.names
        self._need_state = need_state
        # a master that may roll a step back must tell the FMU so (docs/references/fmi_notes.md)
        self._no_set_prior = api.false if need_state else api.true
        self._instance_name = instance_name
        self._log: collections.deque[str] = collections.deque(maxlen=20)
        self._fmu = None
        self._component = None
        self._initialised = False
        self._fatal = False
        self._t = float("nan")
        self._states: list[Any] = []
        self._state_t: dict[int, float] = {}  # id(state) -> the FMU time it was taken at
        self._vr = {v.name: v.valueReference for v in md.modelVariables}
        self._unbind()
        self._env_id = _next_id[0]
        _next_id[0] += 1
        self._own_unzip = unzip_dir is None
        self._unzip = Path(tempfile.mkdtemp(prefix="pcsim_fmu_")) if unzip_dir is None \
            else Path(unzip_dir)
        try:
            if self._own_unzip:
                extract_fmu(path, self._unzip)
            self._fmu = api.slave(md, self._unzip, instance_name)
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
            logging.WARNING if status == fmi2.fmi2Warning else logging.INFO  # same in FMI 3.0
        log.log(level, "%s [%s] %s", self.path.name, category, text)
        if status != fmi2.fmi2OK:
            self._log.append(text)

    def _error(self, function: str, status: int, t: float, detail: str = "") -> FmuError:
        if status == fmi2.fmi2Fatal:
            self._fatal = True  # after Fatal no further call is allowed (FMI 2.0 and 3.0)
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
        m = self._mapping
        reals = {n: float(v) for n, v in self._parameters.items()}
        if m.static_force:
            reals[m.static_force] = static_force_N / m.static_force_scale
        else:
            log.warning("%s: pantograph.mapping.static_force is empty, so the FMU uses its own "
                        "static force, not %g N", self.path.name, static_force_N)
        if m.initial_position:
            reals[m.initial_position] = initial_position_m / m.initial_position_scale
        reals[m.contact_force] = static_force_N * self._fc_per_N
        self.initialise(t0_s, reals)

    def initialise(self, t0_s: float, reals: dict[str, float],
                   integers: dict[str, int] | None = None) -> None:
        """Instantiate the FMU (not after :meth:`reset`: the instance is still there), set
        up the experiment at ``t0_s`` (s), set the start values ``reals`` and ``integers``
        (variable name -> value in the FMU's units) and initialise; then the FMU steps.
        :meth:`setup` calls it with the pantograph's start values."""
        if self._fmu is None:
            raise PcsimError(f"{self.path.name}: setup() after close()")
        if self._initialised:
            raise PcsimError(f"{self.path.name}: setup() called twice (reset() first)")
        api, fn = self._api, self._fn
        if self._component is None:  # not after reset(): the instance is still there
            _instances[self._env_id] = self
            try:
                with fmu_call:
                    api.instantiate(self)
            except Exception:
                raise self._error(fn["instantiate"], -1, t0_s,
                                  "the FMU returned no instance") from None
            self._component = self._fmu.component
        api.before_values(self._call, self._component, t0_s)
        for function, ctype, values in ((fn["set_real"], api.real, reals),
                                        (fn["set_integer"], api.integer, integers or {})):
            if values:
                n = len(values)
                vr = (api.vref * n)(*[self._vr[k] for k in values])
                val = (ctype * n)(*values.values())
                self._call(function, t0_s, *api.value_args(self._component, vr, n, val))
        api.after_values(self._call, self._component, t0_s)
        self._initialised = True
        self._t = float(t0_s)
        self._c_set_real, self._c_get_real, self._c_do_step = api.hot_functions(self._fmu)

    def _unbind(self) -> None:
        """Point the hot-path calls at a stub: calling into an unloaded library would crash
        the process instead of raising."""
        def not_ready(*_: Any) -> int:
            raise PcsimError(f"{self.path.name}: the FMU is not set up (setup() not called, "
                             f"or close() already called)")
        self._c_set_real = self._c_get_real = self._c_do_step = not_ready

    # ---------------------------------------------------------------- hot path
    def set_contact_force(self, F_N: float) -> None:
        """Set the contact force (N, compressive positive) for the next step."""
        self._val_in[0] = F_N * self._fc_per_N
        self._real_call(self._fn["set_real"], self._c_set_real, self._vr_in, 1, self._val_in)

    def do_step(self, t_s: float, h_s: float) -> None:
        """Advance the FMU from ``t_s`` by ``h_s`` (s)."""
        self._t = t_s
        try:
            with fmu_call:
                st = self._c_do_step(self._component, t_s, h_s, self._no_set_prior)
        except FMICallException as exc:
            raise self._error(self._fn["do_step"], exc.status, t_s,
                              f"step h = {h_s:g} s") from None
        if st:
            self._nonzero_status(st, self._fn["do_step"], t_s, f"step h = {h_s:g} s")
        if self._api.stop_requested:
            raise self._error(self._fn["do_step"], st, t_s, f"step h = {h_s:g} s: the FMU "
                              f"set terminateSimulation, so it cannot step on")
        self._t = t_s + h_s  # the FMU's time now: what head() reads belongs to it

    def head(self) -> tuple[float, float]:
        """Head position (m) and velocity (m/s), upward positive, at the current time.

        Raises
        ------
        FmuError
            If the call fails, or if either value is NaN or infinite (a NaN position would
            otherwise read as "no contact"); ``variable`` and ``role`` name the output.
        """
        self._real_call(self._fn["get_real"], self._c_get_real, self._vr_out, 2, self._val_out)
        v = self._val_out
        z, w = v[0], v[1]
        if not (math.isfinite(z) and math.isfinite(w)):
            raise self._nonfinite(z, w)
        return z * self._z_scale, w * self._v_scale

    # ---------------------------------------------------------------- any Real variable
    def value_reference(self, name: str) -> int:
        """The value reference of the FMU variable ``name``."""
        vr = self._vr.get(name)
        if vr is None:
            raise InputError(f"{self.path}: no variable '{name}' (have: "
                             f"{', '.join(self._vr)})")
        return vr

    def set_real(self, refs: Sequence[int], values: Sequence[float]) -> None:
        """Set Real variables (an input between steps, say) by value reference, in the
        FMU's own units (``fmi2SetReal``; ``fmi3SetFloat64`` for FMI 3.0)."""
        n = len(refs)
        api = self._api
        self._real_call(self._fn["set_real"], self._c_set_real, (api.vref * n)(*refs), n,
                        (api.real * n)(*values))

    def get_real(self, refs: Sequence[int]) -> list[float]:
        """The values of Real variables by value reference, in the FMU's own units
        (``fmi2GetReal``; ``fmi3GetFloat64`` for FMI 3.0)."""
        n = len(refs)
        val = (self._api.real * n)()
        self._real_call(self._fn["get_real"], self._c_get_real, (self._api.vref * n)(*refs), n,
                        val)
        return list(val)

    def _real_call(self, function: str, c_function, vr, n: int, val) -> None:
        """``fmi2SetReal`` or ``fmi2GetReal`` (or their FMI 3.0 Float64 forms) through its
        raw function: Discard and worse raise, Warning is logged."""
        try:
            with fmu_call:
                st = c_function(self._component, vr, n, val)
        except FMICallException as exc:
            raise self._error(function, exc.status, self._t) from None
        if st:
            self._nonzero_status(st, function, self._t)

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
        state = self._api.state()
        fn = self._fn["get_state"]
        try:
            with fmu_call:
                getattr(self._fmu, fn)(self._component, ctypes.byref(state))
        except FMICallException as exc:
            raise self._error(fn, exc.status, self._t) from None
        self._states.append(state)
        self._state_t[id(state)] = self._t
        return state

    def set_state(self, s: object) -> None:
        """Restore a state saved by :meth:`get_state`."""
        self._require_state()
        fn = self._fn["set_state"]
        try:
            with fmu_call:
                getattr(self._fmu, fn)(self._component, s)
        except FMICallException as exc:
            raise self._error(fn, exc.status, self._t) from None
        self._t = self._state_t.get(id(s), self._t)

    def free_state(self, s: object) -> None:
        """Release a saved state."""
        if s not in self._states:
            return  # already freed (or freed by close)
        self._states.remove(s)
        self._state_t.pop(id(s), None)
        fn = self._fn["free_state"]
        try:
            with fmu_call:
                getattr(self._fmu, fn)(self._component, ctypes.byref(s))
        except FMICallException as exc:
            raise self._error(fn, exc.status, self._t) from None

    # ---------------------------------------------------------------- info and teardown
    def describe_variables(self) -> list[dict]:
        """Every FMU variable: name, value_reference, type, causality, variability, initial,
        unit, start, description."""
        return [describe_variable(v) for v in self._md.modelVariables]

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
        """fmi2FreeFMUstate, fmi2Terminate and fmi2FreeInstance (or their FMI 3.0 forms) as
        far as allowed, then unload the library."""
        fn = self._fn
        if self._component is not None and not self._fatal:
            for s in self._states:
                try:
                    getattr(fmu, fn["free_state"])(self._component, ctypes.byref(s))
                except FMICallException:
                    pass
            self._states.clear()
            if self._initialised:
                try:
                    getattr(fmu, fn["terminate"])(self._component)
                except FMICallException as exc:
                    log.warning("%s: %s failed with status %d", self.path.name,
                                fn["terminate"], exc.status)
            getattr(fmu, fn["free_instance"])(self._component)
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
        return f"{type(self).__name__}({self.path.name!r}, model={self.model_name!r})"

    # ---------------------------------------------------------------- reuse
    def reset(self, parameters: dict[str, float] | None = None) -> None:
        """Back to the state right after instantiation (``fmi2Reset``, ``fmi3Reset``), so that
        :meth:`setup` starts a new run without extracting or loading the FMU again (a worker
        running many points reuses one instance: docs/references/fmi_notes.md, fmpy #30).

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
                    getattr(self._fmu, self._fn["free_state"])(self._component,
                                                               ctypes.byref(s))
                except FMICallException:
                    pass
            self._states.clear()
            self._unbind()
            self._initialised = False
            self._call(self._fn["reset"], self._t, self._component)
        if parameters is not None:
            self._parameters = dict(parameters)
        self._t = float("nan")
