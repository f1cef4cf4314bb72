"""A multibody pantograph: a planar single-arm linkage, plain NumPy.

Bodies, in the vertical plane through the track (x forward, y up, origin at the lower arm's
hinge on the frame base, on the roof; a moving roof carries the whole linkage, see
:meth:`LinkageModel.base_kick` and the FMU's base inputs):

* **lower arm**, a uniform rod of length ``L1`` and mass ``m_lower``, hinged at the origin,
  at the angle ``theta`` above the horizontal; the raising drive acts on it as a torque;
* **upper arm**, a uniform rod of length ``L2`` and mass ``m_upper``, hinged at the lower
  arm's end (the elbow ``E = L1 (cos theta, sin theta)``), leaning back at the angle ``phi``
  above the horizontal; its apex is ``A = E + L2 (-cos phi, sin phi)``;
* **head**, a point mass ``m_head + plate_mass`` ``d_head`` above the apex plus its stroke
  ``s`` on the head springs (``k_head``, ``c_head``); it translates only (the head's own
  guide keeps it level: stated simplification).

Generalised coordinates ``q = (theta, phi, s)``. The guide rod of the real four-bar makes
``phi`` follow ``theta``; here the rod is idealised as the straight-line guide that keeps the
apex above the hinge, ``phi0(theta) = arccos((L1/L2) cos theta)`` (stated simplification),
and its compliance (rod and arm bending) as a torsional spring ``k_guide`` (damper
``c_guide``) on ``psi = phi - phi0(theta) - psi_rest``. With a stiff guide the apex height is
the nonlinear ``h0(theta) = L1 sin theta + sqrt(L2^2 - L1^2 cos^2 theta)``.

Kinetic energy ``T = 1/2 q'^T M(q) q'`` with the configuration-dependent inertia of the rods
and the head; potential: gravity, the guide spring, the head spring; generalised forces: the
drive torque, the base hinge damper ``c_base`` (on theta), the dampers above, the contact
force ``F_c`` (compressive, on the head, downward) and the optional frame forces. Lagrange's
equations ``M(q) q'' + c(q, q') = Q(q, q', u)`` are written out in :func:`LinkageModel.rhs`.

**Drive.** The raising torque follows a cam law designed for a height-independent static
force (the aim of a pantograph's drive, the role of ``k3 = 0`` in the 3-DOF model):
``tau(theta) = W'(theta)`` where ``W(theta)`` is the potential that gravity and an upward
force ``F_s`` on the head would have on the rigidly guided linkage. So with a stiff guide the
static contact force is ``F_s`` at every height; the frame has a rigid-body mode.
``frame_force`` (N, upward, at the apex) enters the same way as ``F_s`` (a torque
``frame_force * h0'(theta)``): its power is ``frame_force`` times ``lower_frame_velocity``
``= h0'(theta) theta'``.

**Start.** ``theta`` is solved so that the head is at ``working_height + y0`` with ``phi =
phi0(theta)``, ``s = 0``; the rest positions of the guide and head springs are then set so
that this is an equilibrium under ``F_c = F_s`` (as the 3-DOF model's ground offset is).

**Stepping.** Classical fourth-order Runge-Kutta at the FMU's step with the inputs held,
in ``n = ceil(h / max_substep)`` equal sub-steps (default sub-step 0.25 ms: ``omega h`` below
0.05 for every mode of the default pantograph).

Parameters are **assumed** (no source gives one set for a high-speed single-arm pantograph):
arm lengths and masses of the order of the published single-arm designs, the head as the
paper's (6 kg + 0.2 kg plate, ``k_head = k1``, ``c_head = c1``), ``k_guide`` chosen so that
the upper-frame mode is near the paper's second receptance peak, the working height 1.6 m
above the hinge, the static force the paper's 145 N.

This module stays self-contained (NumPy only): the FMU build bundles it as
``pcsim_linkage_model``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

__all__ = ["LinkageParams", "LinkageModel", "G"]

G = 9.81  # m/s2


@dataclass(frozen=True)
class LinkageParams:
    """Parameters of the linkage pantograph (SI units; angles in rad)."""

    L1: float = 1.6            # lower arm length (m)
    L2: float = 1.8            # upper arm length (m)
    d_head: float = 0.3        # head (collector strip) above the apex at zero stroke (m)
    m_lower: float = 40.0      # lower arm mass (kg), uniform rod
    m_upper: float = 14.0      # upper arm mass (kg), uniform rod
    m_head: float = 6.0        # head mass (kg)
    plate_mass: float = 0.2    # contact plate on the head (kg)
    k_head: float = 12340.0    # head springs (N/m)
    c_head: float = 30.0       # head dampers (N*s/m)
    k_guide: float = 5.0e4     # guide compliance, torsional (N*m/rad)
    c_guide: float = 0.0       # guide damping (N*m*s/rad)
    c_base: float = 318.0      # base hinge damper (N*m*s/rad): c3 * h0'^2
    working_height: float = 1.6  # head height above the hinge at zero head_displacement (m)
    static_force: float = 145.0  # static uplift force (N)
    max_substep: float = 2.5e-4  # longest Runge-Kutta sub-step (s)

    def validate(self) -> list[str]:
        """Problems with the values, one message per offending parameter (empty if fine)."""
        out = []
        positive = ("L1", "L2", "m_lower", "m_upper", "m_head", "k_head", "k_guide",
                    "working_height", "max_substep")
        for f in fields(self):
            v = getattr(self, f.name)
            if not math.isfinite(v):
                out.append(f"{f.name} = {v!r}: must be finite")
            elif f.name in positive and not v > 0:
                out.append(f"{f.name} = {v!r}: must be > 0")
            elif f.name not in positive and v < 0:
                out.append(f"{f.name} = {v!r}: must be >= 0")
        if not out and self.L1 >= self.L2:
            out.append(f"L1 = {self.L1!r} m, L2 = {self.L2!r} m: the guide needs L1 < L2")
        if not out:
            top = self.L2 + self.L1 + self.d_head  # theta = 90 deg
            low = math.sqrt(self.L2**2 - self.L1**2) + self.d_head  # theta = 0
            if not low < self.working_height < top:
                out.append(f"working_height = {self.working_height!r} m: the linkage reaches "
                           f"heights between {low:.4g} and {top:.4g} m")
        return out

    def as_dict(self) -> dict[str, float]:
        return {f.name: float(getattr(self, f.name)) for f in fields(self)}


class LinkageModel:
    """The linkage's equations of motion, start state and stepper.

    State ``x = [theta, phi, s, theta', phi', s']`` (rad, rad, m and their rates).
    Inputs ``u = (F_c, F_s, frame_force, upper_frame_force)`` (N): contact force (compressive,
    on the head), static force, extra upward force at the apex through the drive's lever
    (``h0'(theta)``), extra upward force on the apex (the head-suspension reaction).
    """

    def __init__(self, p: LinkageParams, head_initial_position: float = 0.0):
        problems = p.validate()
        if problems:
            raise ValueError("; ".join(problems))
        self.p = p
        self.r = p.L1 / p.L2
        self.m_h = p.m_head + p.plate_mass
        # gravity coefficients of sin(theta) and sin(phi) in V_g (without the head's stroke)
        self.g_th = G * p.L1 * (p.m_lower / 2 + p.m_upper + self.m_h)
        self.g_ph = G * p.L2 * (p.m_upper / 2 + self.m_h)
        self._B = p.L1 * p.L2 * (p.m_upper / 2 + self.m_h)
        self._M00 = p.L1**2 * (p.m_lower / 3 + p.m_upper + self.m_h)
        self._M11 = p.L2**2 * (p.m_upper / 3 + self.m_h)
        self.psi_rest = 0.0
        self.s_rest = 0.0
        self.x0 = self._start(float(head_initial_position))

    # ------------------------------------------------------------------ kinematics
    def phi0(self, th: float) -> float:
        """Upper arm angle of the ideal guide (apex above the hinge)."""
        return math.acos(self.r * math.cos(th))

    def dphi0(self, th: float) -> float:
        return self.r * math.sin(th) / math.sqrt(1.0 - (self.r * math.cos(th))**2)

    def d2phi0(self, th: float) -> float:
        c, s = math.cos(th), math.sin(th)
        w = 1.0 - (self.r * c)**2
        return self.r * c / math.sqrt(w) - self.r**3 * s * s * c / w**1.5

    def h0(self, th: float) -> float:
        """Apex height of the rigidly guided linkage (m)."""
        return self.p.L1 * math.sin(th) + math.sqrt(self.p.L2**2 - (self.p.L1 * math.cos(th))**2)

    def dh0(self, th: float) -> float:
        """``h0'(theta)`` (m/rad): the drive's lever to a vertical force at the apex."""
        return self.p.L1 * math.cos(th) + self.p.L2 * math.cos(self.phi0(th)) * self.dphi0(th)

    def apex_height(self, x) -> float:
        return self.p.L1 * math.sin(x[0]) + self.p.L2 * math.sin(x[1])

    def apex_velocity(self, x) -> float:
        return self.p.L1 * math.cos(x[0]) * x[3] + self.p.L2 * math.cos(x[1]) * x[4]

    def head_height(self, x) -> float:
        return self.apex_height(x) + self.p.d_head + x[2]

    def head_velocity(self, x) -> float:
        return self.apex_velocity(x) + x[5]

    # ------------------------------------------------------------------ dynamics
    def mass_matrix(self, q) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``M(q)`` and its derivatives by theta and by phi (M does not depend on s)."""
        p, mh = self.p, self.m_h
        th, ph = q[0], q[1]
        cth, sth, cph, sph = math.cos(th), math.sin(th), math.cos(ph), math.sin(ph)
        B = p.L1 * p.L2 * (p.m_upper / 2 + mh)
        cb, sb = math.cos(th + ph), math.sin(th + ph)
        M = np.array([
            [p.L1**2 * (p.m_lower / 3 + p.m_upper + mh), B * cb, mh * p.L1 * cth],
            [B * cb, p.L2**2 * (p.m_upper / 3 + mh), mh * p.L2 * cph],
            [mh * p.L1 * cth, mh * p.L2 * cph, mh]])
        dMt = np.array([[0.0, -B * sb, -mh * p.L1 * sth],
                        [-B * sb, 0.0, 0.0],
                        [-mh * p.L1 * sth, 0.0, 0.0]])
        dMp = np.array([[0.0, -B * sb, 0.0],
                        [-B * sb, 0.0, -mh * p.L2 * sph],
                        [0.0, -mh * p.L2 * sph, 0.0]])
        return M, dMt, dMp

    def drive_torque(self, th: float, F_s: float) -> float:
        """Cam law ``tau = W'(theta)``: balances gravity and ``F_s`` on the rigidly guided
        linkage at every theta (N*m)."""
        ph0 = self.phi0(th)
        dW_g = self.g_th * math.cos(th) + self.g_ph * math.cos(ph0) * self.dphi0(th)
        return dW_g + F_s * self.dh0(th)

    def drive_potential(self, th: float, F_s: float) -> float:
        """``W(theta)``: the drive's work is ``-W`` up to a constant (for the energy)."""
        return self.g_th * math.sin(th) + self.g_ph * math.sin(self.phi0(th)) \
            + F_s * self.h0(th)

    def forces(self, x, u) -> np.ndarray:
        """Generalised forces ``Q`` (all but inertia) at state ``x`` under inputs ``u``:
        ``Q = -dV/dq`` (gravity, guide and head springs) + drive + dampers + ``F . dy/dq``
        of the point forces (contact force down on the head, ``F_u`` up on the apex)."""
        return np.array(self._forces(x, u))

    def _forces(self, x, u) -> tuple[float, float, float]:
        p = self.p
        th, ph, s, vt, vp, vs = x
        F_c, F_s, F_f, F_u = u
        cth, cph = math.cos(th), math.cos(ph)
        dp0 = self.dphi0(th)
        psi = ph - self.phi0(th) - self.psi_rest
        m_guide = p.k_guide * psi + p.c_guide * (vp - dp0 * vt)  # guide moment on psi
        net = F_u - F_c  # upward point forces at the apex (the head's passes its spring)
        return (self.drive_torque(th, F_s + F_f) - p.c_base * vt - self.g_th * cth
                + m_guide * dp0 + net * p.L1 * cth,
                -self.g_ph * cph - m_guide + net * p.L2 * cph,
                -self.m_h * G - p.k_head * (s - self.s_rest) - p.c_head * vs - F_c)

    def rhs_floats(self, x, u) -> tuple[float, ...]:
        """:meth:`rhs` in plain floats, for the stepper: ``M`` written out, its derivative
        terms reduced by hand to the centripetal ones, ``c = (P vp^2, P vt^2, R vt^2 + S
        vp^2)`` with ``P = -B sin(theta + phi)``, ``R = -m_h L1 sin theta``, ``S = -m_h L2
        sin phi``, and the 3x3 system solved by its adjugate (a test checks it against
        :meth:`rhs`)."""
        p, mh = self.p, self.m_h
        th, ph, _, vt, vp, vs = x
        cth, sth, cph, sph = math.cos(th), math.sin(th), math.cos(ph), math.sin(ph)
        B = self._B
        a, b, c = self._M00, B * math.cos(th + ph), mh * p.L1 * cth
        d, e, f = self._M11, mh * p.L2 * cph, mh
        P = -B * math.sin(th + ph)
        Q0, Q1, Q2 = self._forces(x, u)
        r0 = Q0 - P * vp * vp
        r1 = Q1 - P * vt * vt
        r2 = Q2 + mh * (p.L1 * sth * vt * vt + p.L2 * sph * vp * vp)
        A00, A01, A02 = d * f - e * e, c * e - b * f, b * e - c * d
        A11, A12, A22 = a * f - c * c, b * c - a * e, a * d - b * b
        det = a * A00 + b * A01 + c * A02
        return (vt, vp, vs, (A00 * r0 + A01 * r1 + A02 * r2) / det,
                (A01 * r0 + A11 * r1 + A12 * r2) / det, (A02 * r0 + A12 * r1 + A22 * r2) / det)

    def rhs(self, x, u) -> np.ndarray:
        """``x'`` of the first-order form: ``q'' = M^-1 (Q - c(q, q'))``."""
        x = np.asarray(x, dtype=float)
        v = x[3:]
        M, dMt, dMp = self.mass_matrix(x)
        # Lagrange: d/dt(M v) - 1/2 v^T dM/dq v = Q, d/dt M = dMt v_t + dMp v_p
        Mdot = dMt * v[0] + dMp * v[1]
        cor = Mdot @ v - 0.5 * np.array([v @ dMt @ v, v @ dMp @ v, 0.0])
        a = np.linalg.solve(M, self.forces(x, u) - cor)
        return np.concatenate([v, a])

    def head_acceleration(self, x, u) -> float:
        """Vertical acceleration of the head (m/s2) at ``x`` under ``u``."""
        p = self.p
        a = self.rhs(x, u)[3:]
        th, ph = x[0], x[1]
        return (p.L1 * (math.cos(th) * a[0] - math.sin(th) * x[3]**2)
                + p.L2 * (math.cos(ph) * a[1] - math.sin(ph) * x[4]**2) + a[2])

    def energy(self, x, F_c: float, F_s: float) -> float:
        """Total energy with the inputs constant and no dampers (J, up to a constant):
        kinetic + gravity + springs - drive potential + contact force potential."""
        p = self.p
        x = np.asarray(x, dtype=float)
        M = self.mass_matrix(x)[0]
        T = 0.5 * x[3:] @ M @ x[3:]
        th, ph, s = x[:3]
        Vg = self.g_th * math.sin(th) + self.g_ph * math.sin(ph) + self.m_h * G * (p.d_head + s)
        psi = ph - self.phi0(th) - self.psi_rest
        Vs = 0.5 * p.k_guide * psi**2 + 0.5 * p.k_head * (s - self.s_rest)**2
        return T + Vg + Vs - self.drive_potential(th, F_s) + F_c * self.head_height(x)

    # ------------------------------------------------------------------ the base
    def weight_gradient(self, x) -> tuple[float, float, float]:
        """``g(q) = d(sum_i m_i y_i)/dq`` (kg m per unit of q): the mass-weighted height's
        gradient, the coupling of a base acceleration ``a_b`` into Lagrange's equations
        (``M q'' + c = Q - a_b g(q)``: the weight with ``G + a_b`` for ``G``)."""
        return (self.g_th / G * math.cos(x[0]), self.g_ph / G * math.cos(x[1]), self.m_h)

    def base_kick(self, x, dv: float) -> np.ndarray:
        """``x`` after the base's velocity jumps by ``dv`` (m/s, upward): the impulse of the
        base acceleration, ``M(q) dq' = -g(q) dv``, the positions unchanged."""
        M = self.mass_matrix(x)[0]
        dq = np.linalg.solve(M, -float(dv) * np.array(self.weight_gradient(x)))
        out = np.array(x, dtype=float)
        out[3:] += dq
        return out

    def vertical_momentum(self, x) -> float:
        """``sum_i m_i y_i'`` relative to the base (kg m/s) = ``g(q) . q'``."""
        return float(np.dot(self.weight_gradient(x), x[3:]))

    def base_force(self, x, u) -> float:
        """Force the linkage puts on its base (the roof), DOWNWARD positive (N), as the 3-DOF
        model defines it (:func:`pantograph_fmu.model.base_force`): the hinge's vertical
        reaction less the linkage's weight, ``F_c - F_u + sum_i m_i y_i''`` (Newton on the
        whole linkage; ``y_i''`` relative to a base moving at constant velocity). At rest it
        is the contact force; the hinge carries ``(m_lower + m_upper + m_h) G`` more."""
        th, ph = x[0], x[1]
        a = self.rhs_floats(x, u)[3:]
        gt, gp = self.g_th / G, self.g_ph / G
        acc = (gt * (math.cos(th) * a[0] - math.sin(th) * x[3] ** 2)
               + gp * (math.cos(ph) * a[1] - math.sin(ph) * x[4] ** 2) + self.m_h * a[2])
        return float(u[0]) - float(u[3]) + acc

    # ------------------------------------------------------------------ start
    def _start(self, y0: float) -> np.ndarray:
        """Equilibrium with the head at ``working_height + y0`` under ``F_c = F_s``."""
        p = self.p
        target = p.working_height + y0 - p.d_head
        lo, hi = 0.0, math.pi / 2  # h0 rises monotonically over (0, pi/2) for L1 < L2
        if not self.h0(lo) < target < self.h0(hi):
            raise ValueError(f"head_initial_position = {y0!r} m: the head cannot reach "
                             f"{target + p.d_head:.4g} m above the hinge")
        for _ in range(200):  # bisection to round-off
            mid = 0.5 * (lo + hi)
            if self.h0(mid) < target:
                lo = mid
            else:
                hi = mid
        th = 0.5 * (lo + hi)
        ph = self.phi0(th)
        F = p.static_force
        # s: -m_h g - k_head (0 - s_rest) - F = 0; phi: -g_ph cos(phi) - k_guide psi
        # - F L2 cos(phi) = 0 with psi = -psi_rest; theta then holds by the cam law
        self.s_rest = (F + self.m_h * G) / p.k_head
        self.psi_rest = (self.g_ph + F * p.L2) * math.cos(ph) / p.k_guide
        x = np.array([th, ph, 0.0, 0.0, 0.0, 0.0])
        return x

    # ------------------------------------------------------------------ stepping
    def step(self, x, u, h: float) -> np.ndarray:
        """``x`` advanced by ``h`` (s) with ``u`` held: RK4 in equal sub-steps."""
        n = max(1, math.ceil(h / self.p.max_substep - 1e-9))
        dt = h / n
        f = self.rhs_floats
        x = tuple(float(v) for v in x)
        for _ in range(n):
            k1 = f(x, u)
            k2 = f(tuple(xi + 0.5 * dt * ki for xi, ki in zip(x, k1)), u)
            k3 = f(tuple(xi + 0.5 * dt * ki for xi, ki in zip(x, k2)), u)
            k4 = f(tuple(xi + dt * ki for xi, ki in zip(x, k3)), u)
            x = tuple(xi + dt / 6.0 * (a + 2.0 * b + 2.0 * c + d)
                      for xi, a, b, c, d in zip(x, k1, k2, k3, k4))
        return np.array(x)

    # ------------------------------------------------------------------ linearisation
    def linearise(self, x=None, u=None, eps: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
        """Numerical Jacobians ``A = df/dx``, ``b = df/dF_up`` (central differences) at the
        working point (default: the start under ``F_c = F_s``); ``F_up`` is an upward force
        on the head."""
        x = self.x0 if x is None else np.asarray(x, dtype=float)
        Fs = self.p.static_force
        u = (Fs, Fs, 0.0, 0.0) if u is None else tuple(u)
        A = np.empty((6, 6))
        for j in range(6):
            d = np.zeros(6)
            d[j] = eps
            A[:, j] = (self.rhs(x + d, u) - self.rhs(x - d, u)) / (2 * eps)
        up, dn = list(u), list(u)
        up[0] -= 1.0
        dn[0] += 1.0
        b = (self.rhs(x, up) - self.rhs(x, dn)) / 2.0
        return A, b

    def head_row(self, x=None) -> np.ndarray:
        """``c`` with ``delta y_head = c . delta x`` (linearised head height)."""
        x = self.x0 if x is None else x
        p = self.p
        return np.array([p.L1 * math.cos(x[0]), p.L2 * math.cos(x[1]), 1.0, 0.0, 0.0, 0.0])

    def receptance(self, f_hz) -> np.ndarray:
        """Head receptance ``Y/F`` (m/N) of the linearisation, ``F`` upward on the head (the
        paper's Eq. 27 convention, as :func:`pantograph_fmu.model.receptance`)."""
        A, b = self.linearise()
        c = self.head_row()
        out = [c @ np.linalg.solve(1j * w * np.eye(6) - A, b)
               for w in np.atleast_1d(2 * np.pi * np.asarray(f_hz, dtype=float))]
        return np.asarray(out).reshape(np.shape(f_hz))
