"""PythonFMU slave: the planar-linkage (multibody) pantograph as an FMI 2.0 co-simulation FMU
(``PantographLinkage.fmu``, built by ``pcsim build-fmu --kind multibody``).

The model is ``pantograph_fmu/multibody.py``, bundled as ``pcsim_linkage_model`` (a unique
name: docs/references/fmi_notes.md, "Slave module names are global"). The variables carry
the names of the 3-DOF FMU's mapping defaults (contact_force, head_displacement,
head_velocity, static_force, head_initial_position, frame_force, upper_frame_force,
frame_displacement, lower_frame_velocity), so ``pantograph.fmu`` swaps it in with no mapping.

Sign convention: ``contact_force`` is compressive positive (the wire pushes the head down);
displacements and velocities upward. ``head_displacement`` is the head's height above the
hinge minus ``working_height``, plus the hinge's own height (the base).

Base inputs, those of the 3-DOF FMU so the default mapping fits:
``base_z_m``, ``base_vz_m_s`` (the roof, upward), ``base_y_m``, ``base_vy_m_s`` (lateral);
0 = the fixed base, bit for bit. The whole linkage rides on the hinge: its coordinates are
relative to the base, every element (drive, dampers, springs) acts between bodies or against
the base, and the base's acceleration enters as the weight with ``G + a_b``. The inputs held
over a step are read as the base's motion over it (as the vehicle port hands them: the
step's mean position ``base_z_m`` and velocity ``base_vz_m_s``): the hinge moves at the held
velocity, so the base's velocity changes at the step's start, by an impulse
(``LinkageModel.base_kick``), and the hinge ends the step at ``base_z_m + base_vz_m_s h / 2``.
At the start the linkage is at rest relative to its base. The head's lateral position is the
base's (laterally rigid, as the 3-DOF FMU). ``base_force_N`` is the 3-DOF's definition:
the force on the roof, downward, less the linkage's weight (at rest: the contact force).
"""

from __future__ import annotations

import math

import numpy as np
import pcsim_linkage_model as _model
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Status

_DEFAULTS = _model.LinkageParams()
_UNITS = {"L1": "m", "L2": "m", "d_head": "m", "m_lower": "kg", "m_upper": "kg",
          "m_head": "kg", "plate_mass": "kg", "k_head": "N/m", "c_head": "N*s/m",
          "k_guide": "N*m/rad", "c_guide": "N*m*s/rad", "c_base": "N*m*s/rad",
          "working_height": "m", "static_force": "N", "max_substep": "s"}
_MEANING = {"L1": "lower arm length", "L2": "upper arm length (> L1)",
            "d_head": "head above the apex at zero stroke", "m_lower": "lower arm mass",
            "m_upper": "upper arm mass", "m_head": "head mass",
            "plate_mass": "contact plate mass added to the head",
            "k_head": "head spring stiffness", "c_head": "head damping",
            "k_guide": "guide (four-bar) compliance, torsional", "c_guide": "guide damping",
            "c_base": "base hinge damping", "working_height":
            "head height above the hinge at head_displacement = 0",
            "static_force": "static uplift force (the cam drive's setting), upward",
            "max_substep": "longest RK4 sub-step"}
PARAMETERS = {n: (v, _UNITS[n], "tunable" if n == "static_force" else "fixed", _MEANING[n])
              for n, v in _DEFAULTS.as_dict().items()}
PARAMETERS["head_initial_position"] = (0.0, "m", "fixed", "head position at t0, upward; the "
                                       "FMU starts in static equilibrium there under "
                                       "contact_force = static_force")
OUTPUTS = {
    "head_displacement": ("m", "head height above the hinge minus working_height, plus the "
                          "hinge's (the base's) displacement, upward"),
    "head_velocity": ("m/s", "head velocity (the base's included), upward"),
    "frame_displacement": ("m", "apex (upper frame under the head springs), offset so that "
                           "head minus frame is the head springs' extension"),
    "frame_velocity": ("m/s", "apex velocity (the base's included), upward"),
    "lower_frame_displacement": ("m", "apex height the ideal guide gives at the lower arm's "
                                 "angle, minus its value at the working height"),
    "lower_frame_velocity": ("m/s", "rate of lower_frame_displacement (h0'(theta) theta', "
                             "relative to the base): the velocity frame_force works on"),
    "head_acceleration": ("m/s2", "head acceleration now, under the inputs currently set "
                          "(direct feedthrough), upward"),
    "lower_arm_angle": ("rad", "lower arm above the horizontal"),
    "upper_arm_angle": ("rad", "upper arm above the horizontal"),
    "base_force_N": ("N", "force the linkage puts on its base, downward positive, less its "
                     "weight (contact force less upper_frame_force plus the bodies' "
                     "vertical inertia: at rest the contact force)"),
    "head_lateral_displacement": ("m", "lateral position of the head (moves with the base: "
                                  "the frame is laterally rigid)"),
    "head_lateral_velocity": ("m/s", "lateral velocity of the head"),
}
# the base inputs (0 = the fixed base, bit for bit): name -> (unit, meaning)
BASE_INPUTS = {
    "base_z_m": ("m", "vertical displacement of the base (car roof), upward"),
    "base_vz_m_s": ("m/s", "vertical velocity of the base, upward"),
    "base_y_m": ("m", "lateral displacement of the base, to the left of the running "
                 "direction"),
    "base_vy_m_s": ("m/s", "lateral velocity of the base"),
}


class PantographLinkage(Fmi2Slave):
    """Lower arm, upper arm on an elastic guide, head on springs (pcsim_linkage_model)."""

    author = "pcsim"
    description = ("Planar single-arm pantograph linkage: Lagrange equations with the "
                   "configuration-dependent inertia, RK4 sub-steps for inputs held over each "
                   "step (pantograph_fmu/multibody.py).")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name, (start, unit, var, meaning) in PARAMETERS.items():
            setattr(self, name, start)
            self.register_variable(Real(
                name, causality=Fmi2Causality.parameter,
                variability=getattr(Fmi2Variability, var), description=f"{meaning} [{unit}]"))
        inputs = {"contact_force": (PARAMETERS["static_force"][0], "contact force on the head, "
                                    "compressive positive (pushes the head down) [N]"),
                  "frame_force": (0.0, "extra upward force at the apex through the drive's "
                                  "lever (frame_friction's port; 0 = none) [N]"),
                  "upper_frame_force": (0.0, "extra upward force on the apex (the reaction "
                                        "of a head-suspension force; 0 = none) [N]")}
        inputs.update({n: (0.0, f"{text} (0 = fixed base) [{unit}]")
                       for n, (unit, text) in BASE_INPUTS.items()})
        for name, (start, text) in inputs.items():
            setattr(self, name, start)
            self.register_variable(Real(name, causality=Fmi2Causality.input,
                                        variability=Fmi2Variability.continuous,
                                        description=text))
        for name, (unit, meaning) in OUTPUTS.items():
            self.register_variable(Real(
                name, causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                initial="exact", start=0.0, description=f"{meaning} [{unit}]",
                getter=lambda name=name: self._output(name)))
        self._m = None
        self._x = np.zeros(6)
        # the hinge's height and velocity now (the base under the relative coordinates)
        self._zh = 0.0
        self._vh = 0.0

    # ------------------------------------------------------------------ helpers
    def _params(self):
        return _model.LinkageParams(**{n: float(getattr(self, n)) for n in PARAMETERS
                                       if n != "head_initial_position"})

    def _inputs(self):
        return (float(self.contact_force), float(self.static_force), float(self.frame_force),
                float(self.upper_frame_force))

    def _output(self, name: str) -> float:
        m, x = self._m, self._x
        if m is None:
            return 0.0
        p = m.p
        if name == "head_displacement":
            return m.head_height(x) - p.working_height + self._zh
        if name == "head_velocity":
            return m.head_velocity(x) + self._vh
        if name == "frame_displacement":
            return m.apex_height(x) + p.d_head + m.s_rest - p.working_height + self._zh
        if name == "frame_velocity":
            return m.apex_velocity(x) + self._vh
        if name == "base_force_N":
            return m.base_force(x, self._inputs())
        if name == "head_lateral_displacement":
            return float(self.base_y_m)
        if name == "head_lateral_velocity":
            return float(self.base_vy_m_s)
        if name == "lower_frame_displacement":
            return m.h0(x[0]) - m.h0(m.x0[0])
        if name == "lower_frame_velocity":
            return m.dh0(x[0]) * x[3]
        if name == "head_acceleration":
            return m.head_acceleration(x, self._inputs())
        if name == "lower_arm_angle":
            return float(x[0])
        return float(x[1])

    # ------------------------------------------------------------------ FMI
    def exit_initialization_mode(self):
        try:
            m = _model.LinkageModel(self._params(), float(self.head_initial_position))
        except ValueError as exc:
            msg = f"PantographLinkage: invalid parameters: {exc}"
            self.log(msg, Fmi2Status.error)
            raise ValueError(msg) from None
        self._m, self._x = m, m.x0.copy()
        self._zh, self._vh = float(self.base_z_m), float(self.base_vz_m_s)

    def do_step(self, current_time: float, step_size: float) -> bool:
        u = self._inputs()
        zb, vb = float(self.base_z_m), float(self.base_vz_m_s)
        if self._m is None or not all(math.isfinite(v) for v in (*u, zb, vb)) \
                or not step_size > 0:
            self.log(f"PantographLinkage: cannot step at t = {current_time} s (inputs {u}, "
                     f"base_z_m = {zb} m, base_vz_m_s = {vb} m/s, step = {step_size} s)",
                     Fmi2Status.discard)
            return False
        x = self._x
        if vb != self._vh:  # the base's velocity changes here: its impulse
            x = self._m.base_kick(x, vb - self._vh)
        x = self._m.step(x, u, step_size)
        if not np.all(np.isfinite(x)) or not -0.2 < x[0] < math.pi / 2 + 0.2:
            self.log(f"PantographLinkage: the linkage left its range at t = {current_time} s "
                     f"(lower arm at {math.degrees(x[0]):.4g} deg)", Fmi2Status.discard)
            return False
        self._x = x
        self._zh, self._vh = zb + 0.5 * vb * step_size, vb
        return True

    # ------------------------------------------------------------------ state
    # The state vector and the spring rest positions are not registered variables: save them
    # explicitly (as floats: JSON-exact).
    def _get_fmu_state(self):
        m = self._m
        extra = None if m is None else [float(m.s_rest), float(m.psi_rest),
                                        *map(float, m.x0)]
        return {"vars": super()._get_fmu_state(), "x": [float(v) for v in self._x],
                "model": extra, "base": [float(self._zh), float(self._vh)]}

    def _set_fmu_state(self, state):
        super()._set_fmu_state(state["vars"])
        self._x = np.array(state["x"], dtype=float)
        self._zh, self._vh = state["base"]
        extra = state["model"]
        if extra is None:
            self._m = None
            return
        if self._m is None or self._m.p != self._params():
            self._m = _model.LinkageModel(self._params(), float(self.head_initial_position))
        self._m.s_rest, self._m.psi_rest = extra[0], extra[1]
        self._m.x0 = np.array(extra[2:], dtype=float)
