"""The truth's pantograph: the 3-DOF model stepped in-process, with frame-force inputs.

The synthetic measurement needs forces on the frame (aerodynamic uplift on the upper arm,
dry friction at the lower frame's hinge, the reaction of a nonlinear head spring) and the
frame's state (velocities, the head spring's stroke). Our pythonfmu FMU exposes neither a
frame-force input nor (yet) a way to set one, so the truth runs the same equations as
``pantograph_fmu/model.py`` in the master's process, behind the same
:class:`orchestrator.coupling.PantographPort` interface, plus:

- ``set_frame_forces(upper_N, lower_N)``: upward forces on m2 and m3, held over a step;
- ``state()``: ``[y1, y2, y3, v1, v2, v3]`` (m, m/s, upward).

It steps with the exact zero-order hold for the inputs held over each call (as the FMU), so
the truth differs from the calibrated model in the effects and in the catenary's mesh and
time step, not in the pantograph's integrator.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from pantograph_fmu.model import PantographParams, ground_offset, matrices, static_state


class ModelPantograph:
    """A :class:`~orchestrator.coupling.PantographPort` on the 3-DOF equations, set up in the
    static state with the head at ``head_position_m`` under the static force."""

    frame_inputs = True

    def __init__(self, p: PantographParams, head_position_m: float):
        self.p = p
        M, C, K = matrices(p)
        Minv = np.diag(1.0 / np.diag(M))
        self._A = np.zeros((6, 6))
        self._A[:3, 3:] = np.eye(3)
        self._A[3:, :3] = -Minv @ K
        self._A[3:, 3:] = -Minv @ C
        self._B = np.zeros((6, 3))  # generalised forces on m1, m2, m3 (N, upward)
        self._B[3:, :] = Minv
        self._g = ground_offset(p, head_position_m, p.static_force)
        self._x = static_state(p, head_position_m, p.static_force)
        self._F = p.static_force
        self._frame = (0.0, 0.0)
        self._cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}

    def _zoh(self, h: float) -> tuple[np.ndarray, np.ndarray]:
        hit = self._cache.get(h)
        if hit is None:
            aug = np.zeros((9, 9))
            aug[:6, :6] = self._A
            aug[:6, 6:] = self._B
            E = expm(aug * h)
            hit = self._cache[h] = (E[:6, :6].copy(), E[:6, 6:].copy())
        return hit

    # ------------------------------------------------------------- PantographPort
    def set_contact_force(self, F_N: float) -> None:
        """Contact force on the head for the next step (N, compressive positive)."""
        self._F = float(F_N)

    def set_frame_forces(self, upper_N: float, lower_N: float) -> None:
        """Upward forces on the upper frame m2 and the lower frame m3 for the next step (N)."""
        self._frame = (float(upper_N), float(lower_N))

    def do_step(self, t_s: float, h_s: float) -> None:
        Phi, Gam = self._zoh(float(h_s))
        p = self.p
        u = np.array([-self._F, self._frame[0],
                      p.static_force + p.k3 * self._g + self._frame[1]])
        self._x = Phi @ self._x + Gam @ u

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
