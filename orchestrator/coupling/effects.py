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
odometry, force_channel     the measured channels (comparison)          none (measurement)
force_lowpass               the measured force channel (comparison)     none (measurement)
sampling_jitter             reported from the residual, changes nothing none (measurement)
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
from orchestrator.coupling.track import uplift_factor_of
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
    # the tunnels' factor on aero_uplift at a position (track.tunnels); None: 1 everywhere
    uplift_factor: Callable[[float], float] | None = None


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


# ---------------------------------------------------------------------------- profile

def _bspline(t: float) -> tuple[float, float]:
    """The uniform cubic B-spline centred at 0 (knot spacing 1) and its derivative at t."""
    a = abs(t)
    if a >= 2.0:
        return 0.0, 0.0
    if a < 1.0:
        return 2.0 / 3.0 - a * a + 0.5 * a ** 3, -2.0 * t + 1.5 * t * a
    b = 2.0 - a
    return b ** 3 / 6.0, -math.copysign(0.5 * b * b, t)


def profile_height(x_m: float, x_from_m: float, step_m: float, coefs) -> tuple[float, float]:
    """The height profile's value (m) and slope at ``x_m``: ``sum_i c_i B((x - x_i)/h)``,
    x_i = x_from + i h, B the uniform cubic B-spline (support 4 h, its values 1/6, 2/3, 1/6
    at the knots, so the coefficients are about the heights, smoothed)."""
    n = len(coefs)
    if n == 0:
        return 0.0, 0.0
    q = (x_m - x_from_m) / step_m
    e = de = 0.0
    for i in range(max(int(math.floor(q)) - 1, 0), min(int(math.floor(q)) + 3, n)):
        b, db = _bspline(q - i)
        e += coefs[i] * b
        de += coefs[i] * db
    return e, de / step_m


def profile_basis(x_m: np.ndarray, x_from_m: float, step_m: float, n: int) -> np.ndarray:
    """The profile's basis on positions ``x_m``: (len(x), n), column i the i-th B-spline."""
    q = (np.asarray(x_m, float)[:, None] - x_from_m) / step_m - np.arange(n)[None, :]
    a = np.abs(q)
    return np.where(a < 1.0, 2.0 / 3.0 - a * a + 0.5 * a ** 3,
                    np.where(a < 2.0, np.clip(2.0 - a, 0.0, None) ** 3 / 6.0, 0.0))


def profile_grid(x_lo_m: float, x_hi_m: float, step_m: float) -> tuple[float, int]:
    """(position of the first coefficient, number of coefficients) of a profile whose
    B-splines span ``[x_lo_m, x_hi_m]`` in full: one coefficient before the stretch and one
    after it, so that every point of it lies under four."""
    n = int(math.ceil((x_hi_m - x_lo_m) / step_m - 1e-9)) + 3
    return x_lo_m - step_m, n


def second_difference(n: int) -> np.ndarray:
    """The (n-2, n) second-difference matrix: ``(D c)_i = c_i - 2 c_(i+1) + c_(i+2)``; its
    null space the constant and linear sequences (a profile's smoothness prior leaves those
    to the data)."""
    D = np.zeros((max(n - 2, 0), n))
    for i in range(n - 2):
        D[i, i:i + 3] = (1.0, -2.0, 1.0)
    return D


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
    fixed: tuple[tuple[str, float], ...] = ()  # parameters set, not fitted (a located x)
    # a prior on the fitted coordinates (orchestrator.workflows.calibration.prior):
    # "second_difference" (a smooth profile) or "ridge" (each toward no error), and its
    # weight, chosen from the data when the candidate is screened
    penalty: str = ""
    penalty_weight: float = 0.0

    def params(self, theta, base: dict[str, float] | None = None) -> dict[str, float]:
        out = dict(base or {})
        out.update(dict(self.fixed))
        if self.name == "dropper_pattern":
            out["pattern_m"] = tuple(float(v) for v in theta)
        elif self.name == "force_lowpass":
            # fitted as the time constant tau = 1 / (2 pi f_c): no filter at tau = 0, and
            # the filter's delay (sqrt(2) tau at low frequency) about linear in it
            tau = float(theta[0])
            out["cutoff_hz"] = 1.0 / (2 * math.pi * tau) if tau > 0 else 0.0
        elif self.name == "dropper_lengths":
            out["errors_m"] = tuple(float(v) for v in theta)
        elif self.name == "support_stiffness":
            # fitted as log10 of the factor: a support's springs matter over decades (the
            # registration arm's 213 N/m against the messenger bracket's 1e7 N/m)
            out["factor"] = 10.0 ** float(theta[0])
        elif self.name == "wire_irregularity" and self.variant.startswith("profile"):
            out["profile_m"] = tuple(float(v) for v in theta)
            out["amplitude_m"], out["phase_rad"] = 0.0, 0.0
        elif self.name == "wire_irregularity":
            c, s = float(theta[0]), float(theta[1])  # e = c cos(kx) + s sin(kx)
            out["amplitude_m"] = math.hypot(c, s)
            out["phase_rad"] = math.atan2(-s, c) if out["amplitude_m"] > 0 else 0.0
        else:
            out.update({n: float(v) for n, v in zip(self.fit, theta)})
        return out

    def theta(self, params: dict[str, float]) -> np.ndarray:
        """The fitted coordinates of a parameter set (inverse of :meth:`params`)."""
        if self.name == "wire_irregularity" and self.variant.startswith("profile"):
            return np.asarray(params["profile_m"], dtype=float)
        if self.name == "wire_irregularity":
            a, ph = params.get("amplitude_m", 0.0), params.get("phase_rad", 0.0)
            return np.array([a * math.cos(ph), -a * math.sin(ph)])
        if self.name == "dropper_pattern":
            return np.asarray(params["pattern_m"], dtype=float)
        if self.name == "dropper_lengths":
            return np.asarray(params["errors_m"], dtype=float)
        if self.name == "support_stiffness":
            return np.array([math.log10(float(params["factor"]))])
        if self.name == "force_lowpass":
            fc = float(params.get("cutoff_hz", 0.0))
            return np.array([1.0 / (2 * math.pi * fc) if fc > 0 else 0.0])
        return np.array([float(params[n]) for n in self.fit])

    @property
    def key(self) -> str:
        return f"{self.name}[{self.variant}]" if self.variant else self.name


# physical-sense bounds of the line and sensor effects: a tension within 30 % of its design
# (beyond that the line would not have been accepted), a contact-wire mass from 30 % worn to
# 60 % iced, dropper lengths within 5 cm, a support within 10 cm, an odometry scale within
# 2 % and offset within 5 m, a force channel within 30 % and 50 N
TENSION_BOUNDS = (0.7, 1.3)
MASS_BOUNDS = (0.7, 1.6)
DROPPER_BOUND_M = 0.05
DEFECT_BOUNDS_M = (-0.05, 0.15)  # a broken dropper: longer by far more than its stretch
DEFECT_SCAN_M = ((-0.003,), (0.002,), (0.005,), (0.01,), (0.03,))
SUPPORT_BOUND_M = 0.1
# a support's stiffness factor, fitted as its log10: from a bracket 10^4 times looser (the
# messenger's 1e7 N/m down to 1e3) to a registration arm 20 times stiffer; screened on a
# scan, the force being far from linear in it (benchmarks/line_effect_visibility.py)
SUPPORT_LOG10_FACTOR_BOUNDS = (-4.0, math.log10(20.0))
SUPPORT_STIFFNESS_SCAN = ((-3.0,), (-2.0,), (math.log10(2.0),), (math.log10(5.0),))
LOWPASS_TAU_MAX_S = 1.0 / (2 * math.pi * 2.0)  # a force channel cut at 2 Hz at the lowest


def located_specs(located: list[tuple[str, float]]) -> list[EffectSpec]:
    """Candidates at the positions the location proposes: ``("dropper", x)`` a dropper off
    its length at x, ``("support", x)`` a support off its height and a support off its
    stiffness at x."""
    out = []
    for kind, x in located:
        if kind == "dropper":
            # a dropper a few mm longer than its static stretch hangs slack: far from linear
            # in the length, so screened on a scan (up to a missing dropper's 30 mm)
            out.append(EffectSpec("dropper_defect", P.DropperDefectParams, ("length_error_m",),
                                  (0.0,), (0.005,), (DEFECT_BOUNDS_M[0],), (DEFECT_BOUNDS_M[1],),
                                  "line", ("location",), variant=f"x {x:.2f} m",
                                  scan=DEFECT_SCAN_M, fixed=(("x_m", float(x)),)))
        elif kind == "support":
            out.append(EffectSpec("support_height", P.SupportHeightParams, ("offset_m",),
                                  (0.0,), (0.005,), (-SUPPORT_BOUND_M,), (SUPPORT_BOUND_M,),
                                  "line", ("location",), variant=f"x {x:.2f} m",
                                  fixed=(("x_m", float(x)),)))
            lo, hi = SUPPORT_LOG10_FACTOR_BOUNDS
            out.append(EffectSpec("support_stiffness", P.SupportStiffnessParams,
                                  ("log10_factor",), (0.0,), (0.1,), (lo,), (hi,), "line",
                                  ("location",), variant=f"x {x:.2f} m",
                                  scan=SUPPORT_STIFFNESS_SCAN, fixed=(("x_m", float(x)),)))
    return out


# the wire height profile: one B-spline coefficient per dropper spacing, within 50 mm
PROFILE_BOUND_M = 0.05


def profile_specs(x_lo_m: float, x_hi_m: float, step_m: float) -> list[EffectSpec]:
    """A contact-wire height profile over the recorded stretch ``[x_lo_m, x_hi_m]``: a cubic
    B-spline of coefficients ``step_m`` apart (:func:`profile_grid`), fitted with a
    smoothness prior (second differences) whose weight the screening chooses."""
    x_from, n = profile_grid(x_lo_m, x_hi_m, step_m)
    return [EffectSpec("wire_irregularity", P.WireIrregularityParams,
                       tuple(f"profile_{i}_m" for i in range(n)), (0.0,) * n, (1.0e-3,) * n,
                       (-PROFILE_BOUND_M,) * n, (PROFILE_BOUND_M,) * n, "head position",
                       ("location",), variant=f"profile {step_m:g} m",
                       fixed=(("profile_from_m", x_from), ("profile_step_m", step_m)),
                       penalty="second_difference")]


def dropper_lengths_specs(x_droppers_m) -> list[EffectSpec]:
    """Each dropper of ``x_droppers_m`` (the positions along the line of consecutive
    droppers) its own length error, with a ridge prior toward no error of its own: toward
    the pattern repeated in every span when one is kept (its weight chosen by the
    screening)."""
    x = np.sort(np.asarray(x_droppers_m, dtype=float))
    n = len(x)
    if n == 0:
        return []
    return [EffectSpec("dropper_lengths", P.DropperLengthsParams,
                       tuple(f"error_{i}_m" for i in range(n)), (0.0,) * n, (0.002,) * n,
                       (-DROPPER_BOUND_M,) * n, (DROPPER_BOUND_M,) * n, "line", ("location",),
                       variant=f"{n} droppers {x[0]:.2f}-{x[-1]:.2f} m",
                       fixed=(("from_m", float(x[0])),), penalty="ridge")]


def line_and_sensor_specs(n_droppers: int) -> list[EffectSpec]:
    """The line effects that need no location, and the sensor effects."""
    nd = max(n_droppers, 1)
    return [
        EffectSpec("tension", P.TensionParams, ("contact_factor", "messenger_factor"),
                   (1.0, 1.0), (0.02, 0.02), (TENSION_BOUNDS[0],) * 2, (TENSION_BOUNDS[1],) * 2,
                   "line", ("location",),
                   # the force pattern moves with the wave speed: far from linear in the
                   # factor, so screened on a scan first, as the head mode
                   scan=tuple((f, 1.0) for f in (0.85, 0.9, 0.95, 1.05, 1.1))),
        EffectSpec("wire_mass", P.WireMassParams, ("contact_factor",), (1.0,), (0.05,),
                   (MASS_BOUNDS[0],), (MASS_BOUNDS[1],), "line", ("location",),
                   scan=((0.9,), (1.1,), (1.2,), (1.4,))),
        EffectSpec("dropper_pattern", P.DropperPatternParams,
                   tuple(f"pattern_{j}_m" for j in range(nd)), (0.0,) * nd, (0.005,) * nd,
                   (-DROPPER_BOUND_M,) * nd, (DROPPER_BOUND_M,) * nd, "line",
                   ("dropper_periodicity", "location")),
        EffectSpec("odometry", P.OdometryParams, ("scale_error", "offset_m"), (0.0, 0.0),
                   (1.0e-3, 0.2), (-0.02, -5.0), (0.02, 5.0), "measured channel", ("lag",),
                   simulated=False),
        EffectSpec("force_channel", P.ForceChannelParams, ("gain_error", "offset_N"),
                   (0.0, 0.0), (0.02, 2.0), (-0.3, -50.0), (0.3, 50.0), "measured channel",
                   ("mean_offset",), simulated=False),
        # the channel's own low-pass, fitted as its time constant (s): 2 Hz at most; far
        # from linear in it (its first order is a pure delay, the time offset's), so
        # screened on a scan of cut-offs 40, 25, 16, 10 and 6 Hz first
        EffectSpec("force_lowpass", P.ForceLowpassParams, ("time_constant_s",), (0.0,),
                   (2.0e-3,), (0.0,), (LOWPASS_TAU_MAX_S,), "measured channel", ("lag",),
                   simulated=False,
                   scan=tuple((1.0 / (2 * math.pi * f),) for f in (40.0, 25.0, 16.0, 10.0,
                                                                   6.0))),
    ]


def library(span_m: float, n_droppers: int, peak_hz: float | None = None,
            located: list[tuple[str, float]] | None = None) -> list[EffectSpec]:
    """The candidates, with screening points for this line (the dropper-spacing wavelength
    is the span over the droppers), for the head mode the frequency the diagnosis found
    (or 20 Hz), the line and sensor effects, and the located candidates (``located``:
    :func:`located_specs`). The many-coordinate forms (:func:`profile_specs`,
    :func:`dropper_lengths_specs`) are not among them: the selection tries them last
    (``orchestrator.workflows.calibration.location.late_candidates``)."""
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
    ] + line_and_sensor_specs(n_droppers) + located_specs(located or [])


def wavelength_of(spec: EffectSpec, span_m: float, n_droppers: int) -> float:
    return span_m if spec.variant.startswith("span") else span_m / max(n_droppers, 1)


# ---------------------------------------------------------------------------- active set

EFFECT_NAMES = tuple(f.name for f in fields(P.EffectsSection))


def active_effects(effects: P.EffectsSection) -> dict[str, dict[str, float]]:
    """The effects switched on (:func:`is_on`), name -> parameters."""
    out = {}
    for f in fields(effects):
        sec = getattr(effects, f.name)
        d = {g.name: getattr(sec, g.name) for g in fields(sec)}
        if is_on(f.name, d):
            out[f.name] = d
    return out


# the parameter whose 0 switches each effect off (the factors' no-effect value is 1, and a
# pattern is off while all its entries are 0: see is_on)
MAGNITUDE = {"aero_uplift": "coefficient_N_s2_m2", "time_offset": "offset_s",
             "head_mode": "mass_kg", "frame_friction": "force_N",
             "wire_irregularity": "amplitude_m",
             "head_stiffness_nonlinear": "coefficient_N_m2",
             "dropper_defect": "length_error_m", "support_height": "offset_m",
             "force_lowpass": "cutoff_hz", "sampling_jitter": "rms_s"}
# effects that change the catenary itself: the line is rebuilt (static state, factorisation)
LINE_EFFECTS = ("tension", "wire_mass", "dropper_pattern", "dropper_defect", "support_height",
                "support_stiffness", "dropper_lengths")
# effects on the measured channels: they act in the comparison, a plain run is unchanged
MEASUREMENT_EFFECTS = ("time_offset", "odometry", "force_channel", "force_lowpass",
                       "sampling_jitter")
# each effect's no-effect values (the magnitudes' 0 where not listed)
NO_EFFECT = {"tension": {"contact_factor": 1.0, "messenger_factor": 1.0},
             "wire_mass": {"contact_factor": 1.0},
             "support_stiffness": {"factor": 1.0},
             "odometry": {"scale_error": 0.0, "offset_m": 0.0},
             "force_channel": {"gain_error": 0.0, "offset_N": 0.0}}


def is_on(name: str, d: dict[str, Any]) -> bool:
    """Whether the effect ``name`` with parameters ``d`` changes anything."""
    if name in NO_EFFECT:
        return any(float(d[k]) != v for k, v in NO_EFFECT[name].items())
    if name == "dropper_pattern":
        return any(float(e) != 0.0 for e in d["pattern_m"])
    if name == "dropper_lengths":
        return any(float(e) != 0.0 for e in d["errors_m"])
    if name == "wire_irregularity" and any(float(e) != 0.0 for e in d.get("profile_m", ())):
        return True
    return float(d[MAGNITUDE[name]]) != 0.0


def line_part(active: dict[str, dict]) -> dict[str, dict]:
    """The line effects of ``active`` (those that change the catenary)."""
    return {k: v for k, v in active.items() if k in LINE_EFFECTS}


def line_key(active: dict[str, dict]) -> tuple:
    """A hashable key of the line effects of ``active`` (the model they build)."""
    return tuple(sorted((k, tuple(sorted(v.items()))) for k, v in line_part(active).items()))


def line_catenary(cat, line: dict[str, dict]):
    """The catenary parameters with the tension and mass factors of ``line`` applied."""
    cw, ms = cat.contact_wire, cat.messenger
    if "tension" in line:
        t = line["tension"]
        cw = replace(cw, tension_N=cw.tension_N * float(t["contact_factor"]))
        ms = replace(ms, tension_N=ms.tension_N * float(t["messenger_factor"]))
    if "wire_mass" in line:
        cw = replace(cw, mass_per_length_kg_m=cw.mass_per_length_kg_m
                     * float(line["wire_mass"]["contact_factor"]))
    return replace(cat, contact_wire=cw, messenger=ms)


def line_model(cat, line: dict[str, dict], where: str = "effects"):
    """The catenary model with the line effects ``line`` (:data:`LINE_EFFECTS`).

    The droppers keep the lengths the line was built with (the design's, from ``cat``): a
    tension or mass error changes the wires, not the droppers. Dropper errors add to those
    lengths; a support offset displaces the ground springs of that support's messenger
    support and registration arm, which is a load ``k * offset`` on each."""
    import scipy.sparse as sp

    from catenary_fe.line import refuse_uneven
    from catenary_fe.mesh import W_C, W_M
    from catenary_fe.model import build_model
    from catenary_fe.static import corrected_dropper_lengths

    lengths, _ = corrected_dropper_lengths(cat)
    model = build_model(line_catenary(cat, line), lengths)
    full = np.array(model.dropper_length_m, dtype=float)
    mesh = model.mesh
    x_d = mesh.dropper_nodes * mesh.element_length_m
    if "dropper_pattern" in line:
        refuse_uneven(cat, f"{where}.dropper_pattern")  # one span's pattern, repeated
        pat = np.asarray(line["dropper_pattern"]["pattern_m"], dtype=float)
        if len(pat) != cat.n_droppers:
            raise InputError(f"{where}.dropper_pattern.pattern_m: {len(pat)} values, the span "
                             f"has {cat.n_droppers} droppers (catenary.dropper_x_m)")
        full += np.tile(pat, cat.n_spans)
    if "dropper_defect" in line:
        d = line["dropper_defect"]
        j = int(np.argmin(np.abs(x_d - float(d["x_m"]))))
        full[j] += float(d["length_error_m"])
    if "dropper_lengths" in line:
        d = line["dropper_lengths"]
        err = np.asarray(d["errors_m"], dtype=float)
        j = int(np.argmin(np.abs(x_d - float(d["from_m"]))))
        if j + len(err) > len(full):
            raise InputError(f"{where}.dropper_lengths.errors_m: {len(err)} values from the "
                             f"dropper at {x_d[j]:g} m, the line has {len(full) - j} from "
                             "there on")
        full[j:j + len(err)] += err
    f = model.f_gravity
    if "support_height" in line:
        d = line["support_height"]
        x_s = mesh.support_nodes * mesh.element_length_m
        node = mesh.support_nodes[int(np.argmin(np.abs(x_s - float(d["x_m"]))))]
        f = f.copy()
        f[mesh.dof(node, W_M)] += cat.messenger_support_stiffness_N_m * float(d["offset_m"])
        f[mesh.dof(node, W_C)] += cat.registration_arm_stiffness_N_m * float(d["offset_m"])
    K, K_wires = model.K, model.K_wires
    if "support_stiffness" in line:
        d = line["support_stiffness"]
        x_s = mesh.support_nodes * mesh.element_length_m
        node = mesh.support_nodes[int(np.argmin(np.abs(x_s - float(d["x_m"]))))]
        dk = (float(d["factor"]) - 1.0) * np.array([cat.messenger_support_stiffness_N_m,
                                                    cat.registration_arm_stiffness_N_m])
        dofs = [mesh.dof(node, W_M), mesh.dof(node, W_C)]
        # the ground springs sit in K and in K_wires (whose rows carry the stiffness damping)
        D = sp.csr_matrix((dk, (dofs, dofs)), shape=K.shape)
        K, K_wires = (K + D).tocsr(), (K_wires + D).tocsr()
    return replace(model, dropper_length_m=full, f_gravity=f, K=K, K_wires=K_wires)


def sensor_part(active: dict[str, dict]) -> dict[str, dict]:
    """The measurement effects of ``active`` (they act in the comparison)."""
    return {k: v for k, v in active.items() if k in MEASUREMENT_EFFECTS}


def true_position(x_recorded_m: np.ndarray, active: dict[str, dict]) -> np.ndarray:
    """Where the pantograph was when the position channel recorded ``x_recorded_m``
    (the inverse of ``odometry``'s ``x (1 + s) + offset``)."""
    d = active.get("odometry")
    if d is None:
        return x_recorded_m
    return (x_recorded_m - float(d["offset_m"])) / (1.0 + float(d["scale_error"]))


def recorded_force(F_N: np.ndarray, active: dict[str, dict]) -> np.ndarray:
    """The force channel as recorded (``force_channel``: ``F (1 + gain) + offset``)."""
    d = active.get("force_channel")
    if d is None:
        return F_N
    return F_N * (1.0 + float(d["gain_error"])) + float(d["offset_N"])


def channel_lowpass(t_s: np.ndarray, force_N: np.ndarray, active: dict[str, dict]
                    ) -> np.ndarray:
    """The force through the channel's own low-pass (``force_lowpass``): a causal
    second-order Butterworth at ``cutoff_hz`` (bilinear, at the record's rate), started in
    its steady state at the first value. Unchanged without it, or with a cut-off at or
    above 0.45 times the sampling rate (nothing of the band it removes is resolved)."""
    d = active.get("force_lowpass")
    if d is None or not float(d["cutoff_hz"]) > 0:
        return force_N
    from scipy.signal import butter, sosfilt, sosfilt_zi

    fs = 1.0 / float(t_s[1] - t_s[0])
    fc = float(d["cutoff_hz"])
    if fc >= 0.45 * fs:
        return force_N
    sos = butter(2, fc, fs=fs, output="sos")
    y, _ = sosfilt(sos, force_N, zi=sosfilt_zi(sos) * force_N[0])
    return y


def effects_section(active: dict[str, dict[str, float]]) -> P.EffectsSection:
    """An ``EffectsSection`` with these effects on (the others at their defaults)."""
    sec = P.EffectsSection()
    for name, d in active.items():
        cur = getattr(sec, name)
        sec = replace(sec, **{name: replace(cur, **{
            k: (tuple(float(e) for e in v) if isinstance(v, (tuple, list)) else float(v))
            for k, v in d.items() if k in {g.name for g in fields(cur)}})})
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
        tunnel = ctx.uplift_factor
        if tunnel is None:
            inner_forces.append(lambda t, z, v: c * kin.speed(t) ** 2)
        else:  # scaled inside the tunnels, by where the pantograph is at mid-step
            inner_forces.append(lambda t, z, v: c * kin.speed(t) ** 2
                                * tunnel(kin.position(t)))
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
        prof = tuple(float(c) for c in d.get("profile_m", ()))
        xp, hp = float(d.get("profile_from_m", 0.0)), float(d.get("profile_step_m", 5.0))
        e0 = a * math.cos(kw * ctx.x0_m + ph) + profile_height(ctx.x0_m, xp, hp, prof)[0]

        def e(x: float) -> tuple[float, float]:
            ep, dep = profile_height(x, xp, hp, prof) if prof else (0.0, 0.0)
            return (a * math.cos(kw * x + ph) + ep - e0,
                    -a * kw * math.sin(kw * x + ph) + dep)

        port = GapPort(port, ctx, e)
    return port


def context_for(setup) -> PortContext:
    """The effects' context of a :class:`orchestrator.coupling.RunSetup`."""
    sc = setup.scenario
    return PortContext(kin=setup.kin, static_force_N=sc.pantograph.static_force_N,
                       span_m=sc.catenary.span_m, x0_m=setup.kin.x0_m,
                       uplift_factor=uplift_factor_of(sc))


def apply_time_offset(t_s: np.ndarray, force_N: np.ndarray, offset_s: float) -> np.ndarray:
    """The force channel as recorded with a lag: value at ``t - offset_s`` (linear
    interpolation; held at the ends)."""
    if offset_s == 0.0:
        return force_N
    return np.interp(t_s - offset_s, t_s, force_N)


__all__ = ["PortContext", "EffectSpec", "library", "wrap", "active_effects", "is_on",
           "line_model", "line_part", "line_key", "sensor_part", "true_position",
           "recorded_force", "channel_lowpass", "LINE_EFFECTS", "MEASUREMENT_EFFECTS",
           "located_specs", "profile_specs", "dropper_lengths_specs", "profile_height",
           "profile_basis", "profile_grid", "second_difference",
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
