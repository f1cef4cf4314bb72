"""The effects library: what the plain model lacks, acting at the master's ports.

Each effect is a small object attached to a port of the pantograph the master drives (the
shape of a multibody code's loads): it wraps the :class:`orchestrator.coupling.PantographPort`
and changes what crosses it, so it works with any FMU, ours or a vendor's.

==========================  ==========================================  ===================
effect                      acts through                                port it needs
==========================  ==========================================  ===================
aero_uplift                 force handed to the FMU's head input        head force
head_stiffness_nonlinear    head input, reaction on the upper frame     head force (+ frame)
frame_friction              the FMU's frame-force input                 frame force (opt.)
wire_irregularity           the head position the master reads (gap)    head position
head_mode                   a mass-spring between wire and FMU head     head force/position
time_offset                 the measured force channel (comparison)     none (measurement)
==========================  ==========================================  ===================

Sign conventions as the master's: the contact force is compressive positive (pushes the head
down), positions and velocities upward positive. Parameters carry SI units in their names
(:mod:`orchestrator.scenario.effects`, the ``[effects.*]`` scenario section).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any, Callable

import numpy as np

from catenary_fe.errors import InputError
from orchestrator.scenario import effects as P
from pantograph_fmu.model import ZeroOrderHold

# ---------------------------------------------------------------------------- context


@dataclass(frozen=True)
class PortContext:
    """What the effects need of the run: the train's kinematics and the line's geometry."""

    kin: Any  # orchestrator.coupling.Kinematics
    static_force_N: float
    span_m: float
    x0_m: float


class _Wrapper:
    """A PantographPort around another; forwards everything it does not change (close,
    sha256, path... of the FMU) and keeps its own state next to the inner one."""

    def __init__(self, inner, ctx: PortContext):
        self.inner = inner
        self.ctx = ctx
        self.t_s = 0.0  # time of the current state (the master sets up at t = 0)
        self._F_N = ctx.static_force_N  # contact force set for the next step

    def __getattr__(self, name: str):  # only called for what the wrapper lacks
        return getattr(self.inner, name)

    def set_contact_force(self, F_N: float) -> None:
        self._F_N = F_N
        self.inner.set_contact_force(F_N)

    def do_step(self, t_s: float, h_s: float) -> None:
        self.inner.do_step(t_s, h_s)
        self.t_s = t_s + h_s

    def head(self) -> tuple[float, float]:
        return self.inner.head()

    def _own(self) -> tuple:
        return (self.t_s, self._F_N)

    def _set_own(self, own: tuple) -> None:
        self.t_s, self._F_N = own

    def get_state(self) -> object:
        return (self.inner.get_state(), self._own())

    def set_state(self, s: object) -> None:
        self.inner.set_state(s[0])
        self._set_own(s[1])

    def free_state(self, s: object) -> None:
        self.inner.free_state(s[0])


class HeadForcePort(_Wrapper):
    """Adds an upward force ``force(t_mid, s, v)`` on the head: the FMU receives the contact
    force minus it (compressive positive). ``s`` is the head's stroke, its displacement from
    a slow average of its position (first-order low-pass at ``stroke_cutoff_hz``: below it
    the frame follows the head, so the head suspension is not deflected), ``v`` its velocity,
    both at the start of the step and held over it, as the master holds the contact force.

    ``internal(t_mid, s, v)`` is a force between head and frame (a spring of the head
    suspension): upward on the head and, through ``set_frame`` (the FMU's frame-force
    input), downward on the frame, so it moves no momentum into the pantograph. Without
    ``set_frame`` it acts on the head alone."""

    def __init__(self, inner, ctx: PortContext, force: Callable[[float, float, float], float],
                 stroke_cutoff_hz: float = 3.0,
                 frame_z: Callable[[], float] | None = None,
                 internal: Callable[[float, float, float], float] | None = None,
                 set_frame: Callable[[float], None] | None = None):
        super().__init__(inner, ctx)
        self._force = force
        self._internal = internal
        self._set_frame = set_frame
        self._z_slow = inner.head()[0]
        self._w = 2 * math.pi * stroke_cutoff_hz
        # with the frame's position from the FMU, the stroke is the suspension's own
        self._frame_z = frame_z
        self._s0 = inner.head()[0] - frame_z() if frame_z is not None else 0.0

    def set_contact_force(self, F_N: float) -> None:
        self._F_N = F_N  # handed on in do_step, when the step's time is known

    def do_step(self, t_s: float, h_s: float) -> None:
        z, v = self.inner.head()
        s = z - self._frame_z() - self._s0 if self._frame_z is not None else z - self._z_slow
        tm = t_s + 0.5 * h_s
        f = self._force(tm, s, v)
        if self._internal is not None:
            fi = self._internal(tm, s, v)
            f += fi
            if self._set_frame is not None:
                self._set_frame(-fi)
        self.inner.set_contact_force(self._F_N - f)
        self.inner.do_step(t_s, h_s)
        self._z_slow += (1.0 - math.exp(-self._w * h_s)) * (z - self._z_slow)
        self.t_s = t_s + h_s

    def _own(self) -> tuple:
        return (self.t_s, self._F_N, self._z_slow)

    def _set_own(self, own: tuple) -> None:
        self.t_s, self._F_N, self._z_slow = own


class FrameForcePort(_Wrapper):
    """Sets the FMU's frame-force input (upward, N) to ``force(v)`` before each step, v the
    frame's velocity from ``frame_v`` (an FMU output) or else the head's."""

    def __init__(self, inner, ctx: PortContext, setter: Callable[[float], None],
                 force: Callable[[float], float], frame_v: Callable[[], float] | None = None):
        super().__init__(inner, ctx)
        self._setter, self._force = setter, force
        self._frame_v = frame_v

    def do_step(self, t_s: float, h_s: float) -> None:
        v = self._frame_v() if self._frame_v is not None else self.inner.head()[1]
        self._setter(self._force(v))
        self.inner.do_step(t_s, h_s)
        self.t_s = t_s + h_s


class GapPort(_Wrapper):
    """The wire is higher by ``e(x)`` at the head's position x: the master, which measures
    the gap against the FE wire, reads the head lower by ``e(x)`` (and its velocity by
    ``e'(x) * dx/dt``)."""

    def __init__(self, inner, ctx: PortContext, e: Callable[[float], tuple[float, float]]):
        super().__init__(inner, ctx)
        self._e = e

    def head(self) -> tuple[float, float]:
        z, v = self.inner.head()
        t = self.t_s
        e, de_dx = self._e(self.ctx.kin.position(t))
        return z - e, v - de_dx * self.ctx.kin.speed(t)


class HeadModePort(_Wrapper):
    """A collector mass ``m`` on a spring ``k`` (damper ``c``) between the wire and the FMU's
    head: the contact (and so the master) sees the collector, the FMU's head receives the
    spring force. A head mode the FMU lacks.

    Over a step the collector moves exactly (matrix exponential) under the held contact
    force with the FMU head held at its start values; the FMU receives the trapezoidal mean
    of the spring force over the step, so the impulse exchanged is the one the collector
    felt. Deviations from the raised static state: there the spring carries the static
    force, and the collector starts at the head's position (so the master's head frame is
    unchanged).
    """

    def __init__(self, inner, ctx: PortContext, mass_kg: float, stiffness_N_m: float,
                 damping_N_s_m: float):
        super().__init__(inner, ctx)
        self.m, self.k, self.c = mass_kg, stiffness_N_m, damping_N_s_m
        z, v = inner.head()
        self.y, self.v = z, v
        # state (y, v); m y'' = -k y - c v + u with u = F_s + k y1 + c v1 - F, held over a step
        self._zoh = ZeroOrderHold(np.array([[0.0, 1.0], [-self.k / self.m, -self.c / self.m]]),
                                  np.array([[0.0], [1.0 / self.m]]))

    def _spring(self, y, v, y1, v1) -> float:
        """Compressive force the spring puts on the FMU head (N)."""
        return self.ctx.static_force_N - self.k * (y - y1) - self.c * (v - v1)

    def set_contact_force(self, F_N: float) -> None:
        self._F_N = F_N

    def do_step(self, t_s: float, h_s: float) -> None:
        y1, v1 = self.inner.head()
        f0 = self._spring(self.y, self.v, y1, v1)
        u = self.ctx.static_force_N + self.k * y1 + self.c * v1 - self._F_N
        s = self._zoh.step(np.array([self.y, self.v]), np.array([u]), h_s)
        self.y, self.v = float(s[0]), float(s[1])
        f1 = self._spring(self.y, self.v, y1, v1)
        self.inner.set_contact_force(0.5 * (f0 + f1))
        self.inner.do_step(t_s, h_s)
        self.t_s = t_s + h_s

    def head(self) -> tuple[float, float]:
        return self.y, self.v

    def _own(self) -> tuple:
        return (self.t_s, self._F_N, self.y, self.v)

    def _set_own(self, own: tuple) -> None:
        self.t_s, self._F_N, self.y, self.v = own


# ---------------------------------------------------------------------------- library


@dataclass(frozen=True)
class EffectSpec:
    """A library entry: the effect's scenario parameters and how the fit treats them.

    ``fit`` names the fitted coordinates, ``to_params(theta, base)`` turns them into the
    scenario parameters (``base``: the fixed ones), ``start``/``step`` are the screening
    point and finite-difference step, ``lower``/``upper`` the bounds, ``port`` what the
    effect needs of the FMU, ``evidence`` the diagnosis feature that points to it."""

    name: str
    section: type
    fit: tuple[str, ...]
    start: tuple[float, ...]
    step: tuple[float, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    port: str
    evidence: tuple[str, ...]
    simulated: bool = True  # False: acts in the comparison only (no re-simulation)
    variant: str = ""  # e.g. the wavelength a wire-irregularity candidate assumes
    scan: tuple[tuple[float, ...], ...] = ()  # other screening points (strongly nonlinear)

    def params(self, theta, base: dict[str, float] | None = None) -> dict[str, float]:
        out = dict(base or {})
        if self.name == "wire_irregularity":
            c, s = float(theta[0]), float(theta[1])  # e = c cos(kx) + s sin(kx)
            out["amplitude_m"] = math.hypot(c, s)
            out["phase_rad"] = math.atan2(-s, c) if out["amplitude_m"] > 0 else 0.0
        else:
            out.update({n: float(v) for n, v in zip(self.fit, theta)})
        return out

    def theta(self, params: dict[str, float]) -> np.ndarray:
        """The fitted coordinates of a parameter set (inverse of :meth:`params`)."""
        if self.name == "wire_irregularity":
            a, ph = params.get("amplitude_m", 0.0), params.get("phase_rad", 0.0)
            return np.array([a * math.cos(ph), -a * math.sin(ph)])
        return np.array([float(params[n]) for n in self.fit])

    @property
    def key(self) -> str:
        return f"{self.name}[{self.variant}]" if self.variant else self.name


def library(span_m: float, n_droppers: int, peak_hz: float | None = None) -> list[EffectSpec]:
    """The candidates, with screening points for this line (the dropper-spacing wavelength
    is the span over the droppers) and, for the head mode, the frequency the diagnosis found
    (or 20 Hz)."""
    # The head mode's response is far from linear in its stiffness: screen it on a scan of
    # collector frequencies (1 kg; sqrt(k/m) alone, the contact spring raises the coupled
    # mode), with the diagnosis' peak, then linearise at the best.
    m0 = 1.0
    freqs = [10.0, 16.0, 25.0, 40.0, 60.0]
    if peak_hz and 3.0 < peak_hz < 150.0:
        freqs.append(float(peak_hz))
    k0 = m0 * (2 * math.pi * 25.0) ** 2
    scan = tuple((m0, m0 * (2 * math.pi * f) ** 2) for f in freqs)
    lam_d = span_m / max(n_droppers, 1)
    return [
        EffectSpec("aero_uplift", P.AeroUpliftParams, ("coefficient_N_s2_m2",), (0.0,),
                   (2.0e-3,), (-0.05,), (0.05,), "head force", ("mean_offset", "trend_v^2")),
        EffectSpec("time_offset", P.TimeOffsetParams, ("offset_s",), (0.0,), (5.0e-3,),
                   (-0.2,), (0.2,), "measured channel", ("lag",),
                   simulated=False),
        EffectSpec("head_mode", P.HeadModeParams, ("mass_kg", "stiffness_N_m"), (m0, k0),
                   (0.3 * m0, 0.3 * k0), (0.05, 500.0), (20.0, 2.0e6), "head force",
                   ("spectral_peak",), scan=scan),
        EffectSpec("frame_friction", P.FrameFrictionParams, ("force_N",), (0.0,), (5.0,),
                   (0.0,), (200.0,), "frame force", ("velocity_sign",)),
        EffectSpec("wire_irregularity", P.WireIrregularityParams, ("cos_m", "sin_m"),
                   (0.0, 0.0), (2.0e-3, 2.0e-3), (-0.05, -0.05), (0.05, 0.05), "head position",
                   ("span_periodicity",), variant=f"span {span_m:g} m"),
        EffectSpec("wire_irregularity", P.WireIrregularityParams, ("cos_m", "sin_m"),
                   (0.0, 0.0), (2.0e-3, 2.0e-3), (-0.05, -0.05), (0.05, 0.05), "head position",
                   ("dropper_periodicity",),
                   variant=f"dropper spacing {lam_d:g} m"),
        EffectSpec("head_stiffness_nonlinear", P.HeadStiffnessNonlinearParams,
                   ("coefficient_N_m2",), (0.0,), (2.0e5,), (-1.0e7,), (1.0e7,), "head force",
                   ("gain", "magnitude")),
    ]


def wavelength_of(spec: EffectSpec, span_m: float, n_droppers: int) -> float:
    return span_m if spec.variant.startswith("span") else span_m / max(n_droppers, 1)


# ---------------------------------------------------------------------------- active set

EFFECT_NAMES = tuple(f.name for f in fields(P.EffectsSection))


def active_effects(effects: P.EffectsSection) -> dict[str, dict[str, float]]:
    """The effects switched on (magnitude non-zero), name -> parameters."""
    out = {}
    for f in fields(effects):
        sec = getattr(effects, f.name)
        d = {g.name: getattr(sec, g.name) for g in fields(sec)}
        if _magnitude(f.name, d) != 0.0:
            out[f.name] = d
    return out


# the parameter whose 0 switches each effect off
MAGNITUDE = {"aero_uplift": "coefficient_N_s2_m2", "time_offset": "offset_s",
             "head_mode": "mass_kg", "frame_friction": "force_N",
             "wire_irregularity": "amplitude_m",
             "head_stiffness_nonlinear": "coefficient_N_m2"}


def _magnitude(name: str, d: dict[str, float]) -> float:
    return d[MAGNITUDE[name]]


def effects_section(active: dict[str, dict[str, float]]) -> P.EffectsSection:
    """An ``EffectsSection`` with these effects on (the others at their defaults)."""
    sec = P.EffectsSection()
    for name, d in active.items():
        cur = getattr(sec, name)
        sec = replace(sec, **{name: replace(cur, **{k: float(v) for k, v in d.items()
                                                    if k in {g.name for g in fields(cur)}})})
    return sec


def frame_force_setter(fmu, mapping, key: str = "frame_force",
                       needed_by: str = "frame_friction"
                       ) -> tuple[Callable[[float], None] | None, str]:
    """A function setting the FMU's force input ``pantograph.mapping.<key>`` (N; the lower
    frame's ``frame_force`` or the ``upper_frame_force``), or None and why it cannot."""
    name = getattr(mapping, key)
    if not name:
        return None, f"pantograph.mapping.{key} is empty (the FMU has no such input)"
    describe = getattr(fmu, "describe_variables", None)
    if describe is None:
        return None, "this pantograph port does not describe its variables"
    var = next((v for v in describe() if v["name"] == name), None)
    if var is None or var["causality"] != "input" or var["type"] != "Real":
        return None, (f"the FMU has no Real input '{name}' (pantograph.mapping.{key}); "
                      f"{needed_by} needs a force input on the frame")
    set_real = getattr(fmu, "set_real", None)  # CoSimFMU's and ChildFMU's
    if set_real is None:
        return None, "this pantograph port cannot set extra FMU inputs"
    vr, scale = [var["value_reference"]], 1.0 / getattr(mapping, f"{key}_scale")

    def setter(F_N: float) -> None:
        set_real(vr, [F_N * scale])

    return setter, ""


def output_getter(fmu, name: str, scale: float) -> Callable[[], float] | None:
    """A function reading an optional Real output of the FMU in SI, or None without it."""
    describe = getattr(fmu, "describe_variables", None)
    get_real = getattr(fmu, "get_real", None)  # CoSimFMU's and ChildFMU's
    if not name or describe is None or get_real is None:
        return None
    var = next((v for v in describe() if v["name"] == name), None)
    if var is None or var["causality"] != "output" or var["type"] != "Real":
        return None
    vr = [var["value_reference"]]

    def getter() -> float:
        return get_real(vr)[0] * scale
    return getter


def wrap(fmu, active: dict[str, dict[str, float]], ctx: PortContext, mapping):
    """The port the master should drive: ``fmu`` with the simulated effects of ``active``
    attached (time_offset acts in the comparison, not here). Raises InputError naming the
    scenario key when an effect cannot act on this FMU."""
    port = fmu
    inner_forces: list[Callable[[float, float, float], float]] = []
    if "aero_uplift" in active:
        c = active["aero_uplift"]["coefficient_N_s2_m2"]
        kin = ctx.kin
        inner_forces.append(lambda t, z, v: c * kin.speed(t) ** 2)
    spring = None  # the head suspension's extra force, between head and frame
    if "head_stiffness_nonlinear" in active:
        q = active["head_stiffness_nonlinear"]["coefficient_N_m2"]
        spring = lambda t, z, v: -q * z * abs(z)  # noqa: E731
    if "frame_friction" in active:
        d = active["frame_friction"]
        setter, why = frame_force_setter(fmu, mapping)
        if setter is None:
            raise InputError(f"effects.frame_friction: cannot act on this FMU: {why}")
        Ff, ve = d["force_N"], d["smoothing_velocity_m_s"]
        port = FrameForcePort(port, ctx, setter, lambda v: -Ff * math.tanh(v / ve),
                              output_getter(fmu, mapping.frame_velocity,
                                            mapping.frame_velocity_scale))
    if inner_forces or spring is not None:
        fs = tuple(inner_forces)
        frame_z = output_getter(fmu, mapping.frame_displacement,
                                mapping.frame_displacement_scale) \
            if spring is not None and mapping is not None else None
        # the spring's reaction on the frame above it, where the FMU takes one (else the
        # head alone: an external force, which a vendor FMU without the input gets)
        set_frame = frame_force_setter(fmu, mapping, "upper_frame_force",
                                       "head_stiffness_nonlinear")[0] \
            if spring is not None and mapping is not None else None
        port = HeadForcePort(port, ctx, lambda t, z, v: sum(f(t, z, v) for f in fs),
                             frame_z=frame_z, internal=spring, set_frame=set_frame)
    if "head_mode" in active:
        d = active["head_mode"]
        m, k = d["mass_kg"], d["stiffness_N_m"]
        c = 2.0 * d["damping_ratio"] * math.sqrt(k * m)
        port = HeadModePort(port, ctx, m, k, c)
    if "wire_irregularity" in active:
        d = active["wire_irregularity"]
        a, lam, ph = d["amplitude_m"], d["wavelength_m"], d["phase_rad"]
        kw = 2 * math.pi / lam
        e0 = a * math.cos(kw * ctx.x0_m + ph)

        def e(x: float) -> tuple[float, float]:
            return a * math.cos(kw * x + ph) - e0, -a * kw * math.sin(kw * x + ph)

        port = GapPort(port, ctx, e)
    return port


def context_for(setup) -> PortContext:
    """The effects' context of a :class:`orchestrator.coupling.RunSetup`."""
    sc = setup.scenario
    return PortContext(kin=setup.kin, static_force_N=sc.pantograph.static_force_N,
                       span_m=sc.catenary.span_m, x0_m=setup.kin.x0_m)


def apply_time_offset(t_s: np.ndarray, force_N: np.ndarray, offset_s: float) -> np.ndarray:
    """The force channel as recorded with a lag: value at ``t - offset_s`` (linear
    interpolation; held at the ends)."""
    if offset_s == 0.0:
        return force_N
    return np.interp(t_s - offset_s, t_s, force_N)


__all__ = ["PortContext", "EffectSpec", "library", "wrap", "active_effects",
           "effects_section", "context_for", "apply_time_offset", "frame_force_setter",
           "EFFECT_NAMES", "HeadForcePort", "FrameForcePort", "GapPort", "HeadModePort"]


def attach_effects(sc, fmu, setup):
    """The port ``pcsim run`` drives: the opened FMU with the scenario's ``[effects]`` on
    (the FMU itself when none is on). ``time_offset`` concerns a measurement only."""
    active = {k: v for k, v in active_effects(sc.effects).items() if k != "time_offset"}
    if not active:
        return fmu
    if "head_mode" in active and not active["head_mode"]["stiffness_N_m"] > 0:
        raise InputError(f"{sc.source}: effects.head_mode.stiffness_N_m: must be > 0")
    return wrap(fmu, active, context_for(setup), sc.pantograph.mapping)
