"""The catenary over one coupling macro step: what happens between two exchanges with the
pantographs, shared by the co-simulation master (``orchestrator/coupling/master.py``) and
the catenary FMU (``orchestrator/interop/pcsim_catenary_slave.py``, which bundles this
package).

Over a macro step of ``m`` sub-steps the catenary takes ``m`` steps of its
:class:`~catenary_fe.dynamic.Stepper`, each with the penalty contact of every pan head at
its contact point. The heads' motion within the step is not exchanged: it is extrapolated
from the heads' last exchanged values (order 0, 1 or 2, :func:`extrapolate`) or, when the
step's end is already known (a repeated step of an iterative scheme), interpolated linearly
towards it. The force handed back to a pantograph is the step's trapezoidal mean of the
sub-step forces: a pantograph holds its input over the step, and the mean is the held force
whose impulse equals the impulse the catenary received.
"""

from __future__ import annotations

from typing import Sequence

from .dynamic import Stepper
from .kinematics import Kinematics, extrapolate


class MacroStep:
    """The catenary over one macro step, for the pantographs ``offsets_m`` behind the one
    ``kin`` moves (one offset per pantograph, leading first).

    :meth:`advance` leaves its results, one item per pantograph, in lists this object owns
    and overwrites on the next call (no allocation in the step loop):

    - ``F_mean``: the trapezoidal mean contact force over the step (N, compressive positive);
    - ``F_end``: the contact force at the end of the step (N);
    - ``x_m``: the contact point at the end of the step (m from the first support);
    - ``z_head_m``: the head displacement the catenary was given at the end of the step (m).
    """

    def __init__(self, stepper: Stepper, kin: Kinematics, offsets_m: Sequence[float],
                 order: int):
        self.stepper, self.kin, self.order = stepper, kin, order
        self.offsets_m = [float(o) for o in offsets_m]
        P = len(self.offsets_m)
        self._rp = range(P)
        self.F_mean, self.F_end = [0.0] * P, [0.0] * P
        self.x_m, self.z_head_m = [0.0] * P, [0.0] * P
        self._v, self._acc = [0.0] * P, [0.0] * P

    def advance(self, t0_s: float, j0: int, m: int, F_start: Sequence[float],
                zh: Sequence[Sequence[float]], vh: Sequence[Sequence[float]], n_hist: int,
                end: Sequence[tuple[float, float]] | None = None) -> None:
        """Advance the catenary over ``m >= 1`` steps of the stepper's ``dt``.

        Sub-step ``j`` (1 to m) ends at ``t0_s + (j0 + j) * dt``: a master that counts macro
        steps passes ``t0_s = k*H, j0 = 0``; the catenary FMU, which counts sub-steps (the
        time a foreign master gives it snapped to its grid), passes ``t0_s = 0, j0 = k0``.
        ``F_start``: each contact force at the start of the step (the last step's end).
        ``zh[i]``, ``vh[i]``: pan head i's last three exchanged positions (m, in the wire's
        frame) and velocities (m/s), newest first, of which ``n_hist`` are real.
        ``end[i] = (z, v)``: head i at the end of the step, when known (then interpolated
        towards, not extrapolated)."""
        stepper, position, order = self.stepper, self.kin.position, self.order
        dt = stepper.dt
        rp, offs = self._rp, self.offsets_m
        acc, F, xs, zp, vp = self._acc, self.F_end, self.x_m, self.z_head_m, self._v
        one = len(offs) == 1
        for i in rp:
            acc[i] = 0.5 * F_start[i]
        for j in range(1, m + 1):
            s = j / m
            for i in rp:
                zhi, vhi = zh[i], vh[i]
                if end is None:
                    zp[i] = extrapolate(zhi[0], zhi[1], zhi[2], n_hist, order, s)
                    vp[i] = extrapolate(vhi[0], vhi[1], vhi[2], n_hist, order, s)
                else:
                    z_end, v_end = end[i]
                    zp[i] = zhi[0] + s * (z_end - zhi[0])
                    vp[i] = vhi[0] + s * (v_end - vhi[0])
            x = position(t0_s + (j0 + j) * dt)
            if one:
                xs[0] = x
                F[0] = stepper.step(x_m=x, z_head=zp[0], v_head=vp[0])
            else:
                for i in rp:
                    xs[i] = x - offs[i]
                F[:] = stepper.step_contacts(xs, zp, vp).tolist()
            w = 1.0 if j < m else 0.5
            for i in rp:
                acc[i] += w * F[i]
        F_mean = self.F_mean
        for i in rp:
            F_mean[i] = acc[i] / m
