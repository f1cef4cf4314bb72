"""The 3-DOF lumped pantograph (docs/references/paper.md, section 4.2) as plain NumPy.

Degrees of freedom, in this order: ``y1`` head, ``y2`` upper frame, ``y3`` lower frame, all
measured UPWARD from a common datum (m). ``k1, c1`` join m1-m2, ``k2, c2`` join m2-m3 and
``k3, c3`` join m3 to the ground (the car roof)::

    M y'' + C y' + K y = b_contact * F_c + b_static * F_s + k3 * g * e3

A moving base (the car roof at ``z_b(t)``, upward, velocity ``v_b``) moves the ground end of
``k3`` and ``c3``: the frame's spring and damper act against the base, which adds
``(k3 * z_b + c3 * v_b) * e3`` on the right (:meth:`DiscreteStepper.step`'s ``base_z`` and
``base_vz``; :func:`base_transmissibility` is its frequency response). The base force the
pantograph puts on the roof, downward positive, is :func:`base_force`.

Sign convention (tested in ``tests/test_pantograph_model.py``):

* ``F_c`` is the contact force MAGNITUDE, compressive positive: the wire pushes the head
  DOWN, so ``b_contact = [-1, 0, 0]``. The paper writes ``+F_c`` on the head's equation (Eq. 25);
  that is the same force taken positive downward.
* ``F_s`` is the static uplift force on the lower frame m3, upward: ``b_static = [0, 0, 1]``.
* ``g`` is the ground attachment of the k3 spring (the position of y3 at which k3 is
  unstretched). It only matters when ``k3 > 0``; see :func:`ground_offset`.

The contact plate mass (0.2 kg on the head, docs/references/paper.md, section 5.1) adds to
m1: ``M[0,0] = m1 + plate_mass``.

This module must stay self-contained (NumPy and SciPy only): the FMU build copies it into the
FMU under another name (``pcsim_pantograph3dof_model``) so the FMU does not depend on the
host having pcsim installed.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
from scipy.linalg import expm

__all__ = [
    "PantographParams",
    "matrices",
    "load_vectors",
    "static_state",
    "ground_offset",
    "state_space",
    "ZeroOrderHold",
    "DiscreteStepper",
    "receptance",
    "receptance_direct",
    "receptance_peaks",
    "base_force",
    "base_transmissibility",
    "base_transmissibility_direct",
]

_MASSES = ("m1", "m2", "m3")
_SPRINGS = ("k1", "k2", "k3")
_DAMPERS = ("c1", "c2", "c3")


@dataclass(frozen=True)
class PantographParams:
    """Parameters of the 3-DOF pantograph (SI units).

    Attributes
    ----------
    m1, m2, m3 : float
        Head, upper-frame and lower-frame masses (kg).
    k1, k2, k3 : float
        Stiffnesses m1-m2, m2-m3, m3-ground (N/m).
    c1, c2, c3 : float
        Viscous dampings m1-m2, m2-m3, m3-ground (N*s/m).
    plate_mass : float
        Contact plate mass carried by the head (kg), added to m1.
    static_force : float
        Static uplift force on m3 (N, upward positive).
    """

    m1: float
    m2: float
    m3: float
    k1: float
    k2: float
    k3: float
    c1: float
    c2: float
    c3: float
    plate_mass: float = 0.0
    static_force: float = 0.0

    @classmethod
    def from_mapping(cls, d: dict, static_force: float | None = None) -> "PantographParams":
        """Build from a name -> value mapping (a scenario's ``[pantograph.parameters]``).

        Parameters
        ----------
        d : dict
            Parameter names as the field names (SI units). Unknown names raise.
        static_force : float, optional
            Static force on m3 (N); overrides a ``static_force`` entry of ``d``.

        Raises
        ------
        ValueError
            Naming every unknown or missing parameter.
        """
        names = [f.name for f in fields(cls)]
        unknown = sorted(k for k in d if k not in names)
        if unknown:
            raise ValueError(f"unknown pantograph parameter(s) {', '.join(unknown)}; "
                             f"valid: {', '.join(names)}")
        kw = {k: float(v) for k, v in d.items()}
        if static_force is not None:
            kw["static_force"] = float(static_force)
        required = [f.name for f in fields(cls) if f.name not in ("plate_mass", "static_force")]
        missing = [k for k in required if k not in kw]
        if missing:
            raise ValueError(f"missing pantograph parameter(s) {', '.join(missing)}")
        return cls(**kw)

    def validate(self) -> list[str]:
        """Problems with the values, one message per offending parameter (empty if fine)."""
        out = []
        for name in _MASSES:
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                out.append(f"{name} = {v!r} kg: a mass must be > 0")
        for name in _SPRINGS + _DAMPERS + ("plate_mass", "static_force"):
            v = getattr(self, name)
            unit = {"k": "N/m", "c": "N*s/m"}.get(name[0], "kg" if name == "plate_mass" else "N")
            if not (np.isfinite(v) and v >= 0):
                out.append(f"{name} = {v!r} {unit}: must be >= 0")
        return out

    def as_dict(self) -> dict[str, float]:
        return {f.name: float(getattr(self, f.name)) for f in fields(self)}


def matrices(p: PantographParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mass, damping and stiffness matrices (kg, N*s/m, N/m), DOF order (y1, y2, y3)."""
    M = np.diag([p.m1 + p.plate_mass, p.m2, p.m3]).astype(float)

    def chain(a1: float, a2: float, a3: float) -> np.ndarray:
        return np.array([[a1, -a1, 0.0],
                         [-a1, a1 + a2, -a2],
                         [0.0, -a2, a2 + a3]], dtype=float)

    return M, chain(p.c1, p.c2, p.c3), chain(p.k1, p.k2, p.k3)


def load_vectors(p: PantographParams) -> tuple[np.ndarray, np.ndarray]:
    """``(b_contact, b_static)``: generalised force = ``b_contact*F_c + b_static*F_s`` (N).

    ``F_c`` compressive positive (pushes the head down), ``F_s`` upward on m3.
    """
    return np.array([-1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])


def static_state(p: PantographParams, head_position: float, contact_force: float) -> np.ndarray:
    """Static equilibrium with the head at ``head_position`` under ``contact_force``.

    The contact force ``F`` (N, compressive) is carried down the chain, so k1 and k2 are
    compressed by ``F/k1`` and ``F/k2``: ``y2 = y1 + F/k1``, ``y3 = y2 + F/k2``. On m3 the
    static force and the k3 spring balance it: ``F_s - F = k3*(y3 - g)``.

    * ``k3 = 0``: the chain has a rigid-body mode, so equilibrium needs ``F = F_s`` and any
      head position is an equilibrium (the caller chooses it).
    * ``k3 > 0``: the ground attachment ``g`` (see :func:`ground_offset`) is taken such that
      this equilibrium holds; the position is again the caller's choice.

    A zero k1 or k2 carries no force in equilibrium; then the spring length is taken as
    unstretched (only meaningful with ``F = 0``).

    Returns
    -------
    numpy.ndarray
        ``[y1, y2, y3, v1, v2, v3]`` (m, m/s), velocities zero.
    """
    F = float(contact_force)
    y1 = float(head_position)
    y2 = y1 + (F / p.k1 if p.k1 > 0 else 0.0)
    y3 = y2 + (F / p.k2 if p.k2 > 0 else 0.0)
    return np.array([y1, y2, y3, 0.0, 0.0, 0.0])


def ground_offset(p: PantographParams, head_position: float, contact_force: float) -> float:
    """Ground attachment ``g`` (m) of the k3 spring making :func:`static_state` an equilibrium.

    ``g = y3 - (F_s - F_c)/k3``; for ``k3 = 0`` it does not enter the equations and ``y3`` is
    returned so that the value stays finite.
    """
    y3 = static_state(p, head_position, contact_force)[2]
    if p.k3 > 0:
        return float(y3 - (p.static_force - contact_force) / p.k3)
    return float(y3)


def state_space(p: PantographParams) -> tuple[np.ndarray, np.ndarray]:
    """First-order form ``x' = A x + B u``, ``x = [y, v]``, ``u = [F_c, F_s, k3*g]``.

    Returns
    -------
    A : (6, 6) ndarray
    B : (6, 3) ndarray
        Columns for the contact force (N), the static force (N) and the ground term
        ``k3*g`` (N) on m3.
    """
    M, C, K = matrices(p)
    bc, bs = load_vectors(p)
    Minv = np.diag(1.0 / np.diag(M))
    A = np.zeros((6, 6))
    A[:3, 3:] = np.eye(3)
    A[3:, :3] = -Minv @ K
    A[3:, 3:] = -Minv @ C
    B = np.zeros((6, 3))
    B[3:, 0] = Minv @ bc
    B[3:, 1] = Minv @ bs
    B[3:, 2] = Minv @ np.array([0.0, 0.0, 1.0])
    return A, B


class ZeroOrderHold:
    """Exact zero-order-hold stepping of a linear system ``x' = A x + B u``.

    Over a step ``h`` the input ``u`` is held, so ``x(t+h) = Phi x(t) + Gamma u`` with
    ``[[Phi, Gamma], [0, I]] = expm([[A, B], [0, 0]] h)``. This is exact for a held input
    whatever ``h``; the matrices are cached per ``h``. :class:`DiscreteStepper` steps the
    pantograph's inputs with it; a caller with other inputs (forces on the frame masses)
    gives its own ``B``.
    """

    def __init__(self, A: np.ndarray, B: np.ndarray):
        self.A, self.B = A, B
        self._cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}

    def matrices(self, h: float) -> tuple[np.ndarray, np.ndarray]:
        """``(Phi, Gamma)`` for step ``h`` (s), from the cache or computed once."""
        h = float(h)
        hit = self._cache.get(h)
        if hit is None:
            n, m = self.B.shape
            aug = np.zeros((n + m, n + m))
            aug[:n, :n] = self.A
            aug[:n, n:] = self.B
            E = expm(aug * h)
            hit = (E[:n, :n].copy(), E[:n, n:].copy())
            if len(self._cache) > 64:  # a variable-step master must not grow it forever
                self._cache.clear()
            self._cache[h] = hit
        return hit

    def step(self, x: np.ndarray, u: np.ndarray, h: float) -> np.ndarray:
        """``x`` advanced by ``h`` (s) with ``u`` held over the step (a new array)."""
        Phi, Gam = self.matrices(h)
        return Phi @ x + Gam @ u


class DiscreteStepper:
    """Exact zero-order-hold stepping (:class:`ZeroOrderHold`) of the linear 6-state system,
    the inputs (contact force, static force, ground term, upper-frame force) held over each
    step.

    Parameters
    ----------
    p : PantographParams
    ground_offset : float
        The k3 spring's ground attachment ``g`` (m); irrelevant for ``k3 = 0``.
    """

    def __init__(self, p: PantographParams, ground_offset: float = 0.0):
        self.p = p
        self.ground_offset = float(ground_offset)
        self.A, self.B = state_space(p)
        # one more held input, an upward force on the upper frame m2 (a head-suspension
        # force's reaction), stepped with the others but kept out of ``B``'s three columns
        b2 = np.zeros(6)
        b2[4] = 1.0 / p.m2
        self._zoh = ZeroOrderHold(self.A, np.column_stack([self.B, b2]))

    def matrices(self, h: float) -> tuple[np.ndarray, np.ndarray]:
        """``(Phi, Gamma)`` for step ``h`` (s), from the cache or computed once; Gamma's
        columns: contact force, static force, ground term, upper-frame force."""
        return self._zoh.matrices(h)

    def ground_term(self, base_z: float = 0.0, base_vz: float = 0.0) -> float:
        """The held force on m3 from the k3 spring's and c3 damper's ground end (N):
        ``k3*(g + z_b) + c3*v_b``; with the base at rest exactly ``k3*g``, as on a fixed
        base."""
        u = self.p.k3 * self.ground_offset
        if base_z or base_vz:
            u += self.p.k3 * float(base_z) + self.p.c3 * float(base_vz)
        return u

    def step(self, state: np.ndarray, F_c: float, h: float,
             static_force: float | None = None, upper_frame_force: float = 0.0,
             base_z: float = 0.0, base_vz: float = 0.0) -> np.ndarray:
        """Advance ``state`` (``[y1, y2, y3, v1, v2, v3]``, m and m/s) by ``h`` (s).

        Parameters
        ----------
        F_c : float
            Contact force held over the step (N, compressive positive).
        static_force : float, optional
            Static force held over the step (N); default ``p.static_force``.
        upper_frame_force : float
            Extra upward force on the upper frame m2 held over the step (N).
        base_z, base_vz : float
            The base's (car roof's) displacement (m) and velocity (m/s), upward, held over
            the step; 0: the fixed base, bit for bit.
        """
        Fs = self.p.static_force if static_force is None else float(static_force)
        u = np.array([float(F_c), Fs, self.ground_term(base_z, base_vz),
                      float(upper_frame_force)])
        return self._zoh.step(np.asarray(state, dtype=float), u, h)


def _as_omega(f_hz) -> np.ndarray:
    return 2.0 * np.pi * np.asarray(f_hz, dtype=float)


def _chain_terms(p: PantographParams, s):
    """The terms of the three-mass chain's dynamic stiffness at ``s = j w`` (Eq. 27): the
    diagonals A, C, E (head with its plate, upper frame, lower frame) and the couplings B
    (head-upper) and D (upper-lower)."""
    m1 = p.m1 + p.plate_mass
    A = m1 * s**2 + p.c1 * s + p.k1
    B = p.c1 * s + p.k1
    C = p.m2 * s**2 + (p.c1 + p.c2) * s + p.k1 + p.k2
    D = p.c2 * s + p.k2
    E = p.m3 * s**2 + (p.c2 + p.c3) * s + p.k2 + p.k3
    return A, B, C, D, E


def receptance(p: PantographParams, f_hz) -> np.ndarray:
    """Head receptance ``R_1 = Y1/F`` (m/N) of the paper's Eq. 27 at frequencies ``f_hz`` (Hz).

    ``F`` here is an UPWARD force on the head (the paper's convention, Eq. 27); the response
    of ``y1`` to the compressive contact force ``F_c`` is ``-R_1``.
    ``R_1 = (C E - D^2) / (A C E - A D^2 - E B^2)``.
    """
    s = 1j * _as_omega(f_hz)
    A, B, C, D, E = _chain_terms(p, s)
    return (C * E - D**2) / (A * C * E - A * D**2 - E * B**2)


def receptance_direct(p: PantographParams, f_hz) -> np.ndarray:
    """``Y1`` of ``(-w^2 M + j w C + K) Y = e1`` (m/N): a check of :func:`receptance`."""
    M, C, K = matrices(p)
    e1 = np.array([1.0, 0.0, 0.0])
    out = []
    for w in np.atleast_1d(_as_omega(f_hz)):
        out.append(np.linalg.solve(-w**2 * M + 1j * w * C + K, e1)[0])
    return np.asarray(out).reshape(np.shape(f_hz))


def receptance_peaks(p: PantographParams, f_min: float = 0.5, f_max: float = 40.0,
                     n_grid: int = 4000) -> tuple[float, float]:
    """Frequencies (Hz) of the two peaks (local maxima) of ``|R_1|``.

    A fine logarithmic grid brackets every local maximum, then ``minimize_scalar`` (bounded)
    refines each to ~1e-9 Hz. With ``k3 = 0`` the rigid-body mode makes ``|R_1|`` grow
    without bound as f -> 0: that is not a peak, and the grid's lower end excludes it.

    Returns
    -------
    (f1, f2) : tuple of float
        The two lowest peaks; if fewer than two exist (heavily damped), ``nan`` fills.
    """
    from scipy.optimize import minimize_scalar  # here: a run needs no optimize (0.3 s)

    f = np.geomspace(f_min, f_max, n_grid)
    a = np.abs(receptance(p, f))
    idx = [i for i in range(1, n_grid - 1) if a[i] >= a[i - 1] and a[i] > a[i + 1]]
    peaks = []
    for i in idx:
        res = minimize_scalar(lambda x: -abs(receptance(p, x)), bounds=(f[i - 1], f[i + 1]),
                              method="bounded", options={"xatol": 1e-10})
        peaks.append(float(res.x))
    peaks += [float("nan")] * (2 - len(peaks))
    return peaks[0], peaks[1]


def base_force(p: PantographParams, state: np.ndarray, ground_offset: float,
               base_z: float = 0.0, base_vz: float = 0.0,
               static_force: float | None = None) -> float:
    """Force the pantograph puts on its base (the car roof), DOWNWARD positive (N): the
    static force's reaction ``F_s`` minus the pull of the k3 spring and c3 damper,
    ``F_s - k3*(y3 - g - z_b) - c3*(v3 - v_b)``. In static equilibrium it is the contact
    force (the chain carries it down to the roof). ``static_force``: the force acting on
    m3 (default ``p.static_force``; the FMU adds its frame-force input)."""
    Fs = p.static_force if static_force is None else float(static_force)
    y3, v3 = float(state[2]), float(state[5])
    return Fs - p.k3 * (y3 - ground_offset - base_z) - p.c3 * (v3 - base_vz)


def base_transmissibility(p: PantographParams, f_hz) -> np.ndarray:
    """Head motion per base motion ``Y1/Z_b`` (m/m) at frequencies ``f_hz`` (Hz), the head
    free (the contact force held constant): the base drives m3 through ``k3 + j w c3``, and
    the head answers with the (1, 3) entry of the chain's dynamic compliance, with the
    paper's Eq. 27 terms (:func:`receptance`): ``(k3 + j w c3) B D / (A C E - A D^2 - E B^2)``.
    A base at rest at an offset (f -> 0) moves the whole pantograph with it: the ratio -> 1
    (for ``k3 = 0`` too, through the damper)."""
    s = 1j * _as_omega(f_hz)
    A, B, C, D, E = _chain_terms(p, s)
    return (p.k3 + p.c3 * s) * B * D / (A * C * E - A * D**2 - E * B**2)


def base_transmissibility_direct(p: PantographParams, f_hz) -> np.ndarray:
    """``Y1`` of ``(-w^2 M + j w C + K) Y = (k3 + j w c3) e3`` (m/m): a check of
    :func:`base_transmissibility`."""
    M, C, K = matrices(p)
    e3 = np.array([0.0, 0.0, 1.0])
    out = []
    for w in np.atleast_1d(_as_omega(f_hz)):
        out.append(np.linalg.solve(-w**2 * M + 1j * w * C + K, (p.k3 + 1j * w * p.c3) * e3)[0])
    return np.asarray(out).reshape(np.shape(f_hz))
