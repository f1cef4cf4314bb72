"""The truth's pantograph: the 3-DOF model stepped in-process, with frame-force inputs.

The synthetic measurement needs forces on the frame (aerodynamic uplift on the upper arm,
dry friction at the lower frame's hinge, the reaction of a nonlinear head spring) and the
frame's state (velocities, the head spring's stroke). Our pythonfmu FMU exposes neither a
frame-force input nor (yet) a way to set one, so the truth runs the same equations as
``pantograph_fmu/model.py`` in the master's process, behind the same
:class:`orchestrator.coupling.PantographPort` interface, plus:

- ``set_frame_forces(upper_N, lower_N)``: upward forces on m2 and m3, held over a step;
- ``state()``: ``[y1, y2, y3, v1, v2, v3]`` (m, m/s, upward).

It steps with the FMU's exact zero-order hold (:class:`pantograph_fmu.model.ZeroOrderHold`)
for the inputs held over each call, so the truth differs from the calibrated model in the
effects and in the catenary's mesh and time step, not in the pantograph's integrator.
"""

from __future__ import annotations

import numpy as np

from pantograph_fmu.model import (
    PantographParams,
    ZeroOrderHold,
    ground_offset,
    matrices,
    state_space,
    static_state,
)


class ModelPantograph:
    """A :class:`~orchestrator.coupling.PantographPort` on the 3-DOF equations, set up in the
    static state with the head at ``head_position_m`` under the static force."""

    frame_inputs = True

    def __init__(self, p: PantographParams, head_position_m: float):
        self.p = p
        A, _ = state_space(p)
        B = np.zeros((6, 3))  # generalised forces on m1, m2, m3 (N, upward)
        B[3:, :] = np.diag(1.0 / np.diag(matrices(p)[0]))
        self._zoh = ZeroOrderHold(A, B)
        self._g = ground_offset(p, head_position_m, p.static_force)
        self._x = static_state(p, head_position_m, p.static_force)
        self._F = p.static_force
        self._frame = (0.0, 0.0)

    # ------------------------------------------------------------- PantographPort
    def set_contact_force(self, F_N: float) -> None:
        """Contact force on the head for the next step (N, compressive positive)."""
        self._F = float(F_N)

    def set_frame_forces(self, upper_N: float, lower_N: float) -> None:
        """Upward forces on the upper frame m2 and the lower frame m3 for the next step (N)."""
        self._frame = (float(upper_N), float(lower_N))

    def do_step(self, t_s: float, h_s: float) -> None:
        p = self.p
        u = np.array([-self._F, self._frame[0],
                      p.static_force + p.k3 * self._g + self._frame[1]])
        self._x = self._zoh.step(self._x, u, h_s)

    def head(self) -> tuple[float, float]:
        return float(self._x[0]), float(self._x[3])

    def state(self) -> np.ndarray:
        """``[y1, y2, y3, v1, v2, v3]`` now (m, m/s, upward)."""
        return self._x.copy()

    def get_state(self) -> object:
        return (self._x.copy(), self._F, self._frame)

    def set_state(self, s: object) -> None:
        x, self._F, self._frame = s
        self._x = x.copy()

    def free_state(self, s: object) -> None:
        pass
