"""A high-speed passenger car on two bogies, linear, as plain NumPy: the vehicle under the
pantograph. Parameters and their sources: docs/references/vehicle.md.

Axes: ``x`` forward along the line, ``y`` to the left, ``z`` up. Degrees of freedom, in this
order (displacements from the static equilibrium on a flat track without roof force)::

    vertical: z_c, theta_c, z_t1, theta_t1, z_t2, theta_t2
    lateral:  y_c, phi_c, psi_c, y_t1, y_t2

``c`` the car body, ``t1`` the leading bogie (at ``x = +L_c`` from the body's centre),
``t2`` the trailing one (``x = -L_c``). Small rotations: a body point at ``(a, b, h)``
(forward, left, up from the body's centre of gravity) moves by
``dz = z_c + a*theta_c - b*phi_c`` and ``dy = y_c + a*psi_c + h*phi_c``: pitch ``theta``
positive nose up, roll ``phi`` positive when the roof moves to the left, yaw ``psi``
positive nose to the left.

The four wheelsets follow the track (rigid wheel-rail contact; the wheelset masses do not
enter): wheelset ``i`` at ``a_i = (+L_c+L_t, +L_c-L_t, -L_c+L_t, -L_c-L_t)`` along the body
sits at the track's vertical ``r_z,i`` and lateral ``r_y,i`` irregularity under it.

Springs (each a spring and a viscous damper in parallel; ``delta = g.q - e.r``):

* primary vertical, two per wheelset (axle boxes): ``z_tj + s*theta_tj - r_z,i``
  (``s = +-L_t``);
* secondary vertical, one per side per bogie (air springs at ``b = +-b_s``):
  ``z_c + x_j*theta_c - b*phi_c - z_tj``;
* secondary lateral, two per bogie, at ``h = -h_s`` below the body's centre of gravity:
  ``y_c + x_j*psi_c - h_s*phi_c - y_tj``;
* primary lateral, two per wheelset: ``y_tj - r_y,i``.

With ``K = sum k g g^T``, ``K_r = sum k g e^T`` (and ``C``, ``C_r`` alike)::

    M q'' + C q' + K q = K_r r + C_r r' + b_F F

``F`` the roof force (``roof_force_N``) at the pantograph mount ``(mount_x, 0,
mount_height)``, DOWNWARD positive (the pantograph pushes the roof down), so
``b_F = -d(z_roof)/dq``. Bogie roll and yaw, the gravity (pendulum) term of the body's roll
and the wheel-rail creep forces are left out: the lateral part is the body's sway and roll
on its secondary suspension, as the roof's lateral motion needs.

Time stepping (:class:`Stepper`): exact for a track input linear in time over each step
and a roof force held over it: the state and the track's value and slope form one linear
system, stepped with the matrix exponential (as the pantograph's ``ZeroOrderHold``).

This module must stay self-contained (NumPy and SciPy only): the FMU build bundles it as
``pcsim_vehicle_model``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
from scipy.linalg import expm

__all__ = ["VehicleParams", "DOFS", "N_DOF", "N_TRACK", "assemble", "wheelset_offsets",
           "roof_rows", "state_space", "static_state", "energy", "Stepper", "VehicleSim"]

DOFS = ("z_c", "theta_c", "z_t1", "theta_t1", "z_t2", "theta_t2",
        "y_c", "phi_c", "psi_c", "y_t1", "y_t2")
N_DOF = len(DOFS)
N_TRACK = 8  # r = [r_z,1..4, r_y,1..4]
_I = {n: i for i, n in enumerate(DOFS)}


@dataclass(frozen=True)
class VehicleParams:
    """Parameters of the car (SI units). Defaults: docs/references/vehicle.md (the table of
    Huo and Dai 2019, and the values marked assumed there).

    Per-unit values: ``k_pz, c_pz, k_py, c_py`` per axle box (two per wheelset, eight per
    car); ``k_sz, c_sz, k_sy, c_sy`` per side per bogie (four per car).
    """

    m_body: float = 34500.0           # kg
    I_body_pitch: float = 1560400.0   # kg m^2, about y
    I_body_roll: float = 124304.0     # kg m^2, about x
    I_body_yaw: float = 1521000.0     # kg m^2, about z
    m_bogie: float = 3500.0           # kg
    I_bogie_pitch: float = 1722.0     # kg m^2
    k_pz: float = 1.173e6             # N/m
    c_pz: float = 19.6e3              # N s/m
    k_sz: float = 0.61e6              # N/m
    c_sz: float = 9.8e3               # N s/m
    k_py: float = 7.40e6              # N/m
    c_py: float = 0.0                 # N s/m (assumed)
    k_sy: float = 0.179e6             # N/m
    c_sy: float = 54.8e3              # N s/m
    L_c: float = 8.75                 # m, half distance between the bogie centres
    L_t: float = 1.25                 # m, half the bogie wheelbase
    b_s: float = 1.0                  # m, half lateral spacing of the air springs (assumed)
    h_s: float = 1.0                  # m, secondary lateral springs below body CG (assumed)
    mount_x: float = -8.75            # m, pantograph mount forward of the body centre (assumed)
    mount_height: float = 2.0         # m, pantograph mount above the body CG (assumed)

    def validate(self) -> list[str]:
        """Problems with the values, one message per offending parameter (empty if fine)."""
        out = []
        positive = ("m_body", "I_body_pitch", "I_body_roll", "I_body_yaw", "m_bogie",
                    "I_bogie_pitch", "k_pz", "k_sz", "k_py", "k_sy", "L_c", "L_t", "b_s")
        for f in fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                out.append(f"{f.name} = {v!r}: must be a finite number")
            elif f.name in positive and not v > 0:
                out.append(f"{f.name} = {v!r}: must be > 0")
            elif f.name.startswith("c_") and v < 0:
                out.append(f"{f.name} = {v!r}: a damping must be >= 0")
        if not out and self.L_t >= self.L_c:
            out.append(f"L_t = {self.L_t} m: must be below L_c = {self.L_c} m")
        return out

    def as_dict(self) -> dict[str, float]:
        return {f.name: float(getattr(self, f.name)) for f in fields(self)}


def wheelset_offsets(p: VehicleParams) -> np.ndarray:
    """Positions of the four wheelsets along the body (m, forward of its centre)."""
    return np.array([p.L_c + p.L_t, p.L_c - p.L_t, -p.L_c + p.L_t, -p.L_c - p.L_t])


def _springs(p: VehicleParams):
    """``(k, c, g, e)`` of every spring (see the module docstring)."""
    out = []
    xb = (p.L_c, -p.L_c)
    for j, (zt, tt, yt) in enumerate((("z_t1", "theta_t1", "y_t1"),
                                      ("z_t2", "theta_t2", "y_t2"))):
        for w, s in ((2 * j, p.L_t), (2 * j + 1, -p.L_t)):
            g = np.zeros(N_DOF)
            g[_I[zt]], g[_I[tt]] = 1.0, s
            e = np.zeros(N_TRACK)
            e[w] = 1.0
            out.append((2.0 * p.k_pz, 2.0 * p.c_pz, g, e))  # two axle boxes
            g = np.zeros(N_DOF)
            g[_I[yt]] = 1.0
            e = np.zeros(N_TRACK)
            e[4 + w] = 1.0
            out.append((2.0 * p.k_py, 2.0 * p.c_py, g, e))
        for b in (p.b_s, -p.b_s):
            g = np.zeros(N_DOF)
            g[_I["z_c"]], g[_I["theta_c"]], g[_I["phi_c"]], g[_I[zt]] = 1.0, xb[j], -b, -1.0
            out.append((p.k_sz, p.c_sz, g, np.zeros(N_TRACK)))
        g = np.zeros(N_DOF)
        g[_I["y_c"]], g[_I["psi_c"]], g[_I["phi_c"]], g[_I[yt]] = 1.0, xb[j], -p.h_s, -1.0
        out.append((2.0 * p.k_sy, 2.0 * p.c_sy, g, np.zeros(N_TRACK)))
    return out


def roof_rows(p: VehicleParams) -> tuple[np.ndarray, np.ndarray]:
    """``(a_z, a_y)``: the roof mount's vertical and lateral displacement as ``a.q``."""
    a_z = np.zeros(N_DOF)
    a_z[_I["z_c"]], a_z[_I["theta_c"]] = 1.0, p.mount_x
    a_y = np.zeros(N_DOF)
    a_y[_I["y_c"]], a_y[_I["psi_c"]], a_y[_I["phi_c"]] = 1.0, p.mount_x, p.mount_height
    return a_z, a_y


def assemble(p: VehicleParams):
    """``(M, C, K, C_r, K_r, b_F)`` of ``M q'' + C q' + K q = K_r r + C_r r' + b_F F``."""
    M = np.diag([p.m_body, p.I_body_pitch, p.m_bogie, p.I_bogie_pitch, p.m_bogie,
                 p.I_bogie_pitch, p.m_body, p.I_body_roll, p.I_body_yaw, p.m_bogie,
                 p.m_bogie]).astype(float)
    K = np.zeros((N_DOF, N_DOF))
    C = np.zeros((N_DOF, N_DOF))
    Kr = np.zeros((N_DOF, N_TRACK))
    Cr = np.zeros((N_DOF, N_TRACK))
    for k, c, g, e in _springs(p):
        K += k * np.outer(g, g)
        C += c * np.outer(g, g)
        Kr += k * np.outer(g, e)
        Cr += c * np.outer(g, e)
    b_F = -roof_rows(p)[0]
    return M, C, K, Cr, Kr, b_F


def energy(p: VehicleParams, x: np.ndarray, r: np.ndarray | None = None) -> float:
    """Kinetic plus spring energy (J) of state ``x = [q, q']`` on the track ``r``."""
    x = np.asarray(x, dtype=float)
    q, v = x[:N_DOF], x[N_DOF:]
    r = np.zeros(N_TRACK) if r is None else np.asarray(r, dtype=float)
    M = assemble(p)[0]
    e = 0.5 * v @ M @ v
    for k, _, g, ee in _springs(p):
        e += 0.5 * k * (g @ q - ee @ r) ** 2
    return float(e)


def state_space(p: VehicleParams):
    """``(A, B_r, B_rdot, B_F)`` of ``x' = A x + B_r r + B_rdot r' + B_F F``, ``x = [q, q']``."""
    M, C, K, Cr, Kr, bF = assemble(p)
    Minv = np.diag(1.0 / np.diag(M))
    n = N_DOF
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    A[n:, :n] = -Minv @ K
    A[n:, n:] = -Minv @ C
    Br = np.zeros((2 * n, N_TRACK))
    Br[n:] = Minv @ Kr
    Bd = np.zeros((2 * n, N_TRACK))
    Bd[n:] = Minv @ Cr
    BF = np.zeros(2 * n)
    BF[n:] = Minv @ bF
    return A, Br, Bd, BF


def static_state(p: VehicleParams, r=None, roof_force: float = 0.0) -> np.ndarray:
    """The equilibrium ``[q, 0]`` on the track ``r`` (8 values) under the roof force."""
    _, _, K, _, Kr, bF = assemble(p)
    r = np.zeros(N_TRACK) if r is None else np.asarray(r, dtype=float)
    q = np.linalg.solve(K, Kr @ r + bF * float(roof_force))
    return np.concatenate([q, np.zeros(N_DOF)])


class Stepper:
    """Exact stepping of the vehicle for a track input linear in time over a step.

    Over a step of ``h`` the track under the wheelsets runs ``r(t+s) = r0 + d*s`` and the
    roof force ``F`` is held. The augmented state ``[x, r, d, F]`` obeys one linear system
    whose exponential gives ``x(t+h) = Phi x + G_r r0 + G_d d + G_F F`` exactly; the
    matrices are cached per ``h``.
    """

    def __init__(self, p: VehicleParams):
        self.p = p
        self.A, self.Br, self.Bd, self.BF = state_space(p)
        self._cache: dict[float, tuple] = {}

    def matrices(self, h: float):
        """``(Phi, G_r, G_d, G_F, [Phi | G_r | G_d | G_F])`` for step ``h`` (s), cached."""
        h = float(h)
        hit = self._cache.get(h)
        if hit is None:
            n, m = self.A.shape[0], N_TRACK
            N = n + 2 * m + 1
            aug = np.zeros((N, N))
            aug[:n, :n] = self.A
            aug[:n, n:n + m] = self.Br
            aug[:n, n + m:n + 2 * m] = self.Bd
            aug[:n, -1] = self.BF
            aug[n:n + m, n + m:n + 2 * m] = np.eye(m)  # r' = d
            E = expm(aug * h)
            # [Phi | G_r | G_d | G_F]: one product with [x, r0, d, F] steps the state
            hit = (E[:n, :n].copy(), E[:n, n:n + m].copy(), E[:n, n + m:n + 2 * m].copy(),
                   E[:n, -1].copy(), E[:n, :].copy())
            if len(self._cache) > 64:
                self._cache.clear()
            self._cache[h] = hit
        return hit

    def step(self, x, r0, d, F: float, h: float) -> np.ndarray:
        """``x`` advanced by ``h`` (s): track ``r0 + d*s`` (m, m/s), roof force ``F`` (N)."""
        G = self.matrices(h)[4]
        return G @ np.concatenate([x, r0, d, (float(F),)])


class VehicleSim:
    """The vehicle running along a track profile: what the FMU does, in Python.

    Parameters
    ----------
    p : VehicleParams
    profile
        Any object with ``at(x) -> (z, y)`` for an array of positions (m), such as
        ``vehicle_fmu.track.TrackProfile``.
    initial_speed : float
        Speed (m/s) assumed over the first step; later steps take it from the last two
        positions (``(x_k - x_{k-1}) / h_{k-1}``), exact for a constant speed.

    The input position is that of the pantograph mount along the line at the step's start;
    wheelset ``i`` is at ``position + a_i - mount_x``.
    """

    def __init__(self, p: VehicleParams, profile, initial_speed: float = 0.0):
        problems = p.validate()
        if problems:
            raise ValueError("vehicle: invalid parameters: " + "; ".join(problems))
        self.p = p
        self.profile = profile
        self.initial_speed = float(initial_speed)
        self.stepper = Stepper(p)
        self.offsets = wheelset_offsets(p) - p.mount_x
        self.a_z, self.a_y = roof_rows(p)
        z = np.zeros(N_DOF)
        self._roof = np.vstack([np.r_[self.a_z, z], np.r_[z, self.a_z], np.r_[self.a_y, z],
                                np.r_[z, self.a_y]])
        self.x = np.zeros(2 * N_DOF)
        self.last = None  # (position, step) of the last step, for the speed

    def track(self, position: float) -> np.ndarray:
        """``r`` (8 values) under the wheelsets with the mount at ``position`` (m)."""
        z, y = self.profile.at(float(position) + self.offsets)
        return np.concatenate([np.asarray(z, dtype=float), np.asarray(y, dtype=float)])

    def _track_over(self, position: float, ahead: float) -> tuple[np.ndarray, np.ndarray]:
        """``r`` at the step's start and ``ahead`` (m) further, in one profile lookup."""
        x = float(position) + self.offsets
        z, y = self.profile.at(np.concatenate([x, x + ahead]))
        return np.concatenate([z[:4], y[:4]]), np.concatenate([z[4:], y[4:]])

    def initialize(self, position: float, roof_force: float = 0.0) -> None:
        """Start at rest in static equilibrium on the track at ``position``."""
        self.x = static_state(self.p, self.track(position), roof_force)
        self.last = None

    def speed(self, position: float) -> float:
        if self.last is None:
            return self.initial_speed
        x_prev, h_prev = self.last
        return (float(position) - x_prev) / h_prev

    def step(self, position: float, roof_force: float, h: float) -> np.ndarray:
        """Advance by ``h`` (s) from the mount at ``position`` (m) at the step's start."""
        v = self.speed(position)
        r0, r1 = self._track_over(position, v * h)
        self.x = self.stepper.step(self.x, r0, (r1 - r0) / h, roof_force, h)
        self.last = (float(position), float(h))
        return self.x

    def roof(self) -> tuple[float, float, float, float]:
        """``(z, vz, y, vy)`` of the roof mount (m, m/s)."""
        z, vz, y, vy = (self._roof @ self.x).tolist()
        return z, vz, y, vy
