"""PythonFMU slave: the FE catenary with its penalty contact as an FMI 2.0 co-simulation FMU.

Thin by design: the build (``orchestrator/interop/catenary_fmu.py``) bundles a copy of the
``catenary_fe`` package under the unique name ``pcsim_catenary_fe`` and the scenario's
catenary as ``resources/catenary_setup.json`` + ``catenary_state.npz`` (parameters, dropper
lengths, the raised static state). This slave rebuilds the model, factorises it once at the
end of initialisation and runs each step as the catenary's macro step
(``catenary_fe.macro.MacroStep``, the one pcsim's master runs): the FMU needs NumPy and SciPy
from the loading Python, not pcsim.

Interface (all SI, upward positive, contact force compressive positive):
- inputs ``head_displacement`` (m, in the wire's frame: the pantograph FMU's
  ``head_initial_position`` is set to ``head_initial_position`` of this FMU) and
  ``head_velocity`` (m/s), the pantograph head at the start of the step;
- outputs ``contact_force`` (the step's trapezoidal mean: the force to hand to the pantograph
  when the master steps the catenary first, Gauss-Seidel), ``contact_force_next`` (the mean
  extrapolated one step on, from the last three means, with ``head_extrapolation_order``: the
  force to hand to the pantograph when the master steps both FMUs from the same instant with
  held inputs, as libcosim, ecos and fmpy do; it is what pcsim's own ``jacobi`` scheme hands
  the pantograph, so such a master reproduces that scheme), ``contact_force_end`` (at the end
  of the step), ``position`` (the contact point, m from the first support),
  ``position_ahead`` (the contact point ``position_lead_s`` later, from the run's kinematics:
  with the lead half a macro step, the mid-step position pcsim's master hands a vehicle FMU,
  so that a master with held inputs hands it the same) and ``wire_displacement`` (the wire
  under the head, m);
- parameters ``speed_kmh`` (running speed after the ramp), ``position_lead_s`` (s, default 0)
  and ``head_extrapolation_order`` (0, 1, 2): within a step the head motion is extrapolated
  from the last inputs, as the pcsim master's own Gauss-Seidel scheme does, so a master that
  only holds its inputs (libcosim, fmpy) still sees the same coupling as pcsim's built-in
  stepper.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import sys
import tempfile
from dataclasses import fields
from pathlib import Path

import numpy as np

BUNDLE = "pcsim_catenary_fe"
# any fixed time: the folder's name is the hash of the sources, so the stamp needs no news
_SOURCE_MTIME = 946684800.0


def stable_bundle_dir(resources: Path) -> Path | None:
    """A copy of the bundled package at a path that is the same in every process:
    ``$XDG_CACHE_HOME/pcsim/numba/<hash of the sources>/`` (default ``~/.cache``), made once.

    numba's ``cache=True`` keeps the compiled kernels in ``__pycache__`` next to the source
    and keys them by the source file's path and its stamp (modification time and size);
    a host unzips the FMU into a new temporary folder in every process, with new
    modification times, so the kernels next to that copy compile in every process. The
    copy here has a path and a stamp that change only with the sources. None (the kernels
    then compile next to the unzipped copy, as before) if the cache cannot be written."""
    src = resources / BUNDLE
    files = sorted(src.glob("*.py"))
    if not files:
        return None
    h = hashlib.sha256()
    for f in files:
        h.update(f.name.encode() + b"\0" + f.read_bytes() + b"\0")
    cache = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    root = Path(cache).expanduser() / "pcsim" / "numba" / h.hexdigest()[:20]
    if (root / BUNDLE / "__init__.py").is_file():
        return root
    try:
        root.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=".copy_", dir=root))
        for f in files:
            shutil.copyfile(f, tmp / f.name)
            os.utime(tmp / f.name, (_SOURCE_MTIME, _SOURCE_MTIME))
        try:
            os.rename(tmp, root / BUNDLE)  # atomic: another process may have won the race
        except OSError:
            shutil.rmtree(tmp, ignore_errors=True)
    except OSError:
        return None
    return root if (root / BUNDLE / "__init__.py").is_file() else None


if BUNDLE not in sys.modules:
    _stable = stable_bundle_dir(Path(__file__).resolve().parent)
    if _stable is not None:
        sys.path.insert(0, str(_stable))

# The bundled copy of catenary_fe (unique name: a host's own catenary_fe must not shadow it).
from pcsim_catenary_fe.dynamic import Stepper, StepperState  # noqa: E402
from pcsim_catenary_fe.kinematics import Kinematics, extrapolate  # noqa: E402
from pcsim_catenary_fe.macro import MacroStep  # noqa: E402
from pcsim_catenary_fe.model import build_model  # noqa: E402
from pcsim_catenary_fe.params import CatenaryParams, ContactParams, WireParams  # noqa: E402
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real  # noqa: E402
from pythonfmu.enums import Fmi2Status  # noqa: E402

SETUP_FILE = "catenary_setup.json"
STATE_FILE = "catenary_state.npz"


def _dataclass_from(cls, d: dict):
    kw = {}
    for f in fields(cls):
        if f.name not in d:
            continue
        v = d[f.name]
        if f.name in ("messenger", "contact_wire"):
            v = WireParams(**v)
        elif isinstance(v, list):
            v = tuple(v)
        kw[f.name] = v
    return cls(**kw)


class PcsimCatenary(Fmi2Slave):
    """The FE catenary of a pcsim scenario, with the moving penalty contact inside."""

    author = "pcsim"
    description = ("FE catenary (tensioned Euler-Bernoulli beams, tension-only droppers) with "
                   "a moving penalty contact; Newmark time stepping, factorised once.")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        res = Path(self.resources) if self.resources else Path(__file__).parent
        self._setup = json.loads((res / SETUP_FILE).read_text())
        st = np.load(res / STATE_FILE)
        self._u_lift, self._f_lift = st["u_lift"], st["f_lift"]
        s = self._setup
        self.speed_kmh = float(s["speed_kmh"])
        self.head_extrapolation_order = int(s["extrapolation_order"])
        self.head_initial_position = float(s["z_head0_m"])
        self.head_displacement = float(s["z_head0_m"])
        self.head_velocity = 0.0
        self.register_variable(Real("speed_kmh", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed,
                                    description="running speed after the ramp [km/h]"))
        self.register_variable(Integer("head_extrapolation_order",
                                       causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.fixed,
                                       description="order (0, 1, 2) of the extrapolation of "
                                       "the head inputs within a step [-]"))
        self.register_variable(Real("head_initial_position", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed,
                                    description="head position of the raised static state, in "
                                    "the wire's frame (set the pantograph's initial position "
                                    "to it; informative, not read) [m]"))
        self.position_lead_s = 0.0
        self.register_variable(Real("position_lead_s", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed,
                                    description="how far ahead in time position_ahead is "
                                    "(half the macro step: the mid-step position) [s]"))
        for name, unit, meaning in (
                ("head_displacement", "m", "pan head position at the start of the step, "
                 "upward, in the wire's frame"),
                ("head_velocity", "m/s", "pan head velocity at the start of the step, upward")):
            self.register_variable(Real(name, causality=Fmi2Causality.input,
                                        variability=Fmi2Variability.continuous,
                                        description=f"{meaning} [{unit}]"))
        F0 = float(s["static_force_N"])
        self._out = {"contact_force": F0, "contact_force_next": F0, "contact_force_end": F0,
                     "position": float(s["x0_m"]), "position_ahead": float(s["x0_m"]),
                     "wire_displacement": float(s["z_wire0_m"])}
        for name, unit, meaning in (
                ("contact_force", "N", "mean contact force over the last step, compressive "
                 "positive (hand it to the pantograph in a sequential master, catenary "
                 "first)"),
                ("contact_force_next", "N", "mean contact force extrapolated to the next "
                 "step (hand it to the pantograph in a parallel master with held inputs)"),
                ("contact_force_end", "N", "contact force at the end of the last step"),
                ("position", "m", "contact point along the line, from the first support"),
                ("position_ahead", "m", "contact point along the line position_lead_s after "
                 "the last step's end (hand it to a vehicle FMU in a parallel master)"),
                ("wire_displacement", "m", "contact wire under the head, upward")):
            self.register_variable(Real(name, causality=Fmi2Causality.output,
                                        variability=Fmi2Variability.continuous,
                                        initial="exact", start=self._out[name],
                                        description=f"{meaning} [{unit}]",
                                        getter=lambda n=name: self._out[n]))
        self._stepper = None
        self._macro = None
        self._hist = None  # newest first: (z, v) inputs at the last three step starts
        self._heads = None  # ([zh], [vh]): that history as MacroStep takes it
        self._F_start = [0.0]  # the step's start force, as MacroStep takes it
        self._n_hist = 0
        self._F_hist = [F0, F0, F0]  # newest first: the step means, the static force before
        self._n_F = 1

    # ------------------------------------------------------------------ set-up
    def exit_initialization_mode(self):
        s = self._setup
        problems = []
        if not (math.isfinite(float(self.speed_kmh)) and float(self.speed_kmh) > 0):
            problems.append(f"speed_kmh = {self.speed_kmh!r}: must be a finite speed > 0")
        if int(self.head_extrapolation_order) not in (0, 1, 2):
            problems.append(f"head_extrapolation_order = {self.head_extrapolation_order!r}: "
                            "must be 0, 1 or 2")
        lead = float(self.position_lead_s)
        if not (math.isfinite(lead) and lead >= 0):
            problems.append(f"position_lead_s = {self.position_lead_s!r}: must be a finite "
                            "time >= 0")
        if problems:
            msg = "PcsimCatenary: invalid parameters: " + "; ".join(problems)
            self.log(msg, Fmi2Status.error)
            raise ValueError(msg)
        cat = _dataclass_from(CatenaryParams, s["catenary"])
        model = build_model(cat, np.asarray(s["dropper_lengths_m"], dtype=float))
        self._stepper = Stepper(model, float(s["time_step_s"]), self._u_lift,
                                contact=ContactParams(**s["contact"]), f0=self._f_lift,
                                # an FMU built before the key integrates as it was built
                                integrator=s.get("integrator", "trapezoidal"))
        kin = Kinematics(float(s["x0_m"]), float(self.speed_kmh) / 3.6,
                         float(s["settle_s"]), float(s["ramp_s"]))
        self._macro = MacroStep(self._stepper, kin, [0.0], int(self.head_extrapolation_order))
        self._kin, self._lead = kin, lead
        self._out["position_ahead"] = kin.position(lead)
        self._dt = float(s["time_step_s"])
        z, v = float(self.head_displacement), float(self.head_velocity)
        self._set_hist([[z, z, z], [v, v, v]])
        self._n_hist = 0
        F0 = float(s["static_force_N"])
        self._F_hist, self._n_F = [F0, F0, F0], 1

    def _set_hist(self, hist):
        """Keep the input history ``[zh, vh]`` and its one-pantograph view for MacroStep."""
        self._hist = hist
        self._heads = hist and ([hist[0]], [hist[1]])

    # ------------------------------------------------------------------ stepping
    def do_step(self, current_time: float, step_size: float) -> bool:
        st = self._stepper
        z_in, v_in = float(self.head_displacement), float(self.head_velocity)
        if st is None or not (math.isfinite(z_in) and math.isfinite(v_in)):
            self.log(f"PcsimCatenary: cannot step at t = {current_time} s (head_displacement "
                     f"= {z_in} m, head_velocity = {v_in} m/s)", Fmi2Status.discard)
            return False
        m = int(round(step_size / self._dt))
        if m < 1 or abs(m * self._dt - step_size) > 1e-9 * step_size:
            self.log(f"PcsimCatenary: step {step_size:g} s is not a whole multiple of the FE "
                     f"time step {self._dt:g} s", Fmi2Status.discard)
            return False
        zh, vh = self._hist
        zh[2], zh[1], zh[0] = zh[1], zh[0], z_in
        vh[2], vh[1], vh[0] = vh[1], vh[0], v_in
        self._n_hist = min(self._n_hist + 1, 3)
        k0 = int(round(current_time / self._dt))  # t = k*dt from an integer counter
        macro = self._macro
        self._F_start[0] = self._out["contact_force_end"]
        heads_z, heads_v = self._heads
        macro.advance(0.0, k0, m, self._F_start, heads_z, heads_v, self._n_hist)
        F, x = macro.F_end[0], macro.x_m[0]
        if not math.isfinite(F):
            self.log(f"PcsimCatenary: non-finite contact force at t = {current_time} s",
                     Fmi2Status.error)
            return False
        # the means so far, extrapolated one step on: the force pcsim's jacobi scheme
        # hands the pantograph for the next step (master.py), so that a master which holds
        # its inputs over the step hands the pantograph the same
        Fh = self._F_hist
        Fh[2], Fh[1], Fh[0] = Fh[1], Fh[0], macro.F_mean[0]
        self._n_F = min(self._n_F + 1, 3)
        F_next = extrapolate(Fh[0], Fh[1], Fh[2], self._n_F, int(self.head_extrapolation_order),
                             1.0)
        t_end = (k0 + m) * self._dt
        self._out.update(contact_force=macro.F_mean[0], contact_force_next=F_next,
                         contact_force_end=F, position=x, wire_displacement=st.wire_z(x),
                         position_ahead=self._kin.position(t_end + self._lead))
        return True

    # ------------------------------------------------------------------ state
    def _get_fmu_state(self):
        st = self._stepper
        out = {"vars": super()._get_fmu_state(), "out": dict(self._out),
               "hist": [list(self._hist[0]), list(self._hist[1])] if self._hist else None,
               "n_hist": self._n_hist, "F_hist": list(self._F_hist), "n_F": self._n_F,
               "stepper": None}
        if st is not None:
            s = st.save()
            out["stepper"] = {"k": s.k, "u": s.u, "q": s.q, "r": s.r, "slack": s.slack,
                              "in_contact": s.in_contact, "F": s.contact_force_N}
        return out

    def _set_fmu_state(self, state):
        super()._set_fmu_state(state["vars"])
        self._out = dict(state["out"])
        self._set_hist(state["hist"] and [list(state["hist"][0]), list(state["hist"][1])])
        self._n_hist = state["n_hist"]
        self._F_hist, self._n_F = list(state["F_hist"]), state["n_F"]
        s = state["stepper"]
        if s is not None and self._stepper is not None:
            self._stepper.restore(StepperState(
                int(s["k"]), np.asarray(s["u"], dtype=float), np.asarray(s["q"], dtype=float),
                np.asarray(s["r"], dtype=float), np.asarray(s["slack"], dtype=bool),
                bool(s["in_contact"]), float(s["F"])))

    @staticmethod
    def _fmu_state_to_bytes(state):
        def plain(o):
            if isinstance(o, np.ndarray):
                return o.tolist()
            if isinstance(o, dict):
                return {k: plain(v) for k, v in o.items()}
            if isinstance(o, (list, tuple)):
                return [plain(v) for v in o]
            if isinstance(o, np.generic):
                return o.item()
            return o
        return json.dumps(plain(state)).encode("utf-8")
