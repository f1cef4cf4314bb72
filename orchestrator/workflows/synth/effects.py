"""Truth effects: what the synthetic measurement holds that the plain model lacks.

Each effect has the issue's name and SI-named parameters (``docs/calibration_data.md``
lists them with realistic magnitudes). The forms differ in detail from a calibration
library's plain forms on purpose, so that recovering them is a test of the calibration and
not an identity:

- ``aero_uplift``: ``F = c*v**2 + b*v`` (a small linear term), split between the head and
  the upper frame (``frame_share``), where a plain form puts ``c*v**2`` on the head;
- ``time_offset``: a delay of the force channel applied to the continuous force before the
  sensor's low-pass and sampling (in :mod:`orchestrator.workflows.synth.sensor`), optionally
  drifting;
- ``odometry``: the position channel off by a scale, an offset and a quadratic drift about
  the record's middle (in :mod:`orchestrator.workflows.synth.sensor`), where a plain form
  has the scale and offset alone;
- ``force_lowpass``: the force channel's own low-pass, a causal third-order one (a
  second-order pair of damping 0.6 and a real pole at five times the cut-off; ``cutoff_hz``
  its -3 dB frequency), where a plain form has a second-order Butterworth (in
  :mod:`orchestrator.workflows.synth.sensor`);
- ``sampling_jitter``: the force channel's samples taken at instants off their time stamps
  by a jitter uniform on ``[-a, a]`` of RMS ``rms_s`` (in
  :mod:`orchestrator.workflows.synth.sensor`), where a plain form reads a Gaussian jitter's
  RMS from the residual's growth with dF/dt;
- ``head_mode``: a collector strip (mass on a spring and damper) on the head, integrated in
  the port wrapper with sub-steps;
- ``frame_friction``: smooth (tanh) dry friction at the lower frame's hinge, driven by the
  lower frame's velocity, not the head's;
- ``wire_irregularity``: a contact-wire height error that is a fundamental plus a second
  harmonic (not a pure sinusoid), faded in over the first wavelength of the run;
- ``wire_profile``: a contact-wire height profile of no one wavelength: six cosines of
  wavelengths drawn (seeded) log-uniformly between ``wavelength_min_m`` and
  ``wavelength_max_m``, amplitudes in proportion to their wavelengths, random phases, scaled
  to ``rms_m``, faded in like ``wire_irregularity``; a plain form is a smooth profile (a
  B-spline with a smoothness prior);
- ``head_stiffness_nonlinear``: a head spring that hardens with its stroke, the extra force
  ``a*c*sqrt(c**2 + c_s**2)`` (rounded ``|c|``) of the true spring compression ``c`` between
  the head and the upper frame, where a plain form puts ``-a*s*|s|`` of the head's stroke on
  the head alone.

They act through the master's ports: :class:`TruthPort` wraps the
:class:`orchestrator.coupling.PantographPort` that ``run_cosim`` drives, adds forces to the force
handed on to the pantograph (and to its frame inputs), shifts the head height the master reads
for the gap, and carries the collector strip's extra mass-spring.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field

import numpy as np

from catenary_fe.errors import InputError

# ---------------------------------------------------------------------------- the catalogue


@dataclass(frozen=True)
class Param:
    """One effect parameter: default (None: required), unit, meaning, range check."""

    default: float | None
    unit: str
    doc: str
    check: str = "finite"  # finite | positive | nonnegative | fraction | seed


@dataclass(frozen=True)
class EffectSpec:
    """An effect the truth can switch on."""

    name: str
    summary: str
    port: str  # where it acts, in the master's terms
    params: dict[str, Param]
    library_form: str  # the plain form a calibration library is expected to fit
    needs_frame: bool = False
    line: bool = False  # built into the truth's own catenary (workflows/synth/line.py)


EFFECTS: dict[str, EffectSpec] = {s.name: s for s in [
    EffectSpec(
        "aero_uplift",
        "upward aerodynamic force c*v**2 + b*v, shared between head and upper frame",
        "force on the head input and the upper-frame input",
        {"coefficient_N_s2_m2": Param(None, "N*s^2/m^2", "c: quadratic coefficient (v in "
                                      "m/s), total over head and frame", "finite"),
         "linear_N_s_m": Param(0.02, "N*s/m", "b: small linear term (a detail the plain "
                               "c*v**2 form lacks)", "finite"),
         "frame_share": Param(0.4, "-", "fraction of the force acting on the upper frame "
                              "(the rest on the head)", "fraction")},
        "coefficient_N_s2_m2 * v**2 on the head", needs_frame=True),
    EffectSpec(
        "time_offset",
        "the force channel lags the position channel",
        "the measured force channel (sensor)",
        {"offset_s": Param(None, "s", "delay of the force channel (positive: force recorded "
                           "late)", "finite"),
         "drift_s_per_s": Param(0.0, "s/s", "growth of the delay per second of record "
                                "(clock drift)", "finite")},
        "force channel shifted by offset_s"),
    EffectSpec(
        "odometry",
        "the position channel drifts: x + offset_m + scale_error*x + curvature_per_m*(x - "
        "x_c)**2, x_c the record's middle (wheel slip growing along the run)",
        "the measured position channel (sensor)",
        {"scale_error": Param(None, "-", "relative error of the distance travelled (wheel "
                              "diameter)", "finite"),
         "offset_m": Param(0.0, "m", "position offset", "finite"),
         "curvature_per_m": Param(0.0, "1/m", "quadratic drift about the record's middle "
                                  "(the detail a pure scale lacks)", "finite")},
        "position read x*(1 + scale_error) + offset_m"),
    EffectSpec(
        "force_lowpass",
        "the force channel's own causal low-pass: a second-order pair of damping 0.6 times "
        "a real pole at 5 x the cut-off, cutoff_hz its -3 dB frequency",
        "the measured force channel (sensor)",
        {"cutoff_hz": Param(None, "Hz", "-3 dB frequency of the channel's low-pass",
                            "positive")},
        "causal 2nd-order Butterworth at cutoff_hz"),
    EffectSpec(
        "sampling_jitter",
        "the force channel sampled at instants off their time stamps by a jitter uniform "
        "on [-a, a], a = sqrt(3) * rms_s, independent from sample to sample",
        "the measured force channel (sensor)",
        {"rms_s": Param(None, "s", "RMS of the jitter of the sampling instants",
                        "positive")},
        "jitter RMS read from the residual's growth with dF/dt"),
    EffectSpec(
        "head_mode",
        "flexible collector head: a strip mass on a spring and damper on the head",
        "head port (an extra mass-spring between the contact and the head)",
        {"mass_kg": Param(None, "kg", "strip mass (added to the pantograph)", "positive"),
         "stiffness_N_m": Param(None, "N/m", "strip suspension stiffness", "positive"),
         "damping_N_s_m": Param(0.0, "N*s/m", "strip suspension damping", "nonnegative")},
        "extra mass_kg / stiffness_N_m / damping_N_s_m on the head"),
    EffectSpec(
        "frame_friction",
        "smooth dry friction at the lower frame's hinge, -F*tanh(v3/v_s)",
        "lower-frame force input (needs the frame's velocity)",
        {"force_N": Param(None, "N", "friction force magnitude F", "nonnegative"),
         "smoothing_m_s": Param(0.005, "m/s", "v_s: velocity of the smooth transition",
                                "positive")},
        "force_N * sign(head velocity) against the motion, on the head or frame",
        needs_frame=True),
    EffectSpec(
        "wire_irregularity",
        "contact-wire height error e(x) = a*[cos(2 pi x/L + phi) + r2*cos(4 pi x/L + 2 phi "
        "+ phi2)], upward",
        "the gap (head height seen by the contact shifted by -e(x))",
        {"amplitude_m": Param(None, "m", "a: amplitude of the fundamental (upward "
                              "positive)", "finite"),
         "wavelength_m": Param(None, "m", "L: period along the line (the span or the "
                               "dropper spacing)", "positive"),
         "phase_rad": Param(0.0, "rad", "phi: phase at the first support (x = 0)", "finite"),
         "harmonic2_ratio": Param(0.05, "-", "r2: second-harmonic amplitude over a (the "
                                  "detail a pure sinusoid lacks)", "finite"),
         "harmonic2_phase_rad": Param(0.7, "rad", "phi2: second-harmonic phase", "finite")},
        "amplitude_m * cos(2 pi x / wavelength_m + phase) on the gap"),
    EffectSpec(
        "wire_profile",
        "contact-wire height profile e(x) = sum of 6 cosines a_k*cos(2 pi x/L_k + phi_k), L_k "
        "log-uniform in [wavelength_min_m, wavelength_max_m], a_k in proportion to L_k, "
        "phi_k uniform (seeded), scaled to rms_m; upward",
        "the gap (head height seen by the contact shifted by -e(x))",
        {"rms_m": Param(None, "m", "RMS of the profile along the line", "positive"),
         "wavelength_min_m": Param(12.0, "m", "shortest wavelength of the draw", "positive"),
         "wavelength_max_m": Param(40.0, "m", "longest wavelength of the draw", "positive"),
         "seed": Param(0.0, "-", "seed of the draw (an integer)", "seed")},
        "a smooth height profile along the recorded stretch (wire_irregularity's profile)"),
    EffectSpec(
        "head_stiffness_nonlinear",
        "head spring that hardens with its stroke: extra force a*c*sqrt(c**2 + c_s**2) "
        "between head and upper frame, c the spring's compression from the static state",
        "head force input and upper-frame force input (needs the frame's position)",
        {"coefficient_N_m2": Param(None, "N/m^2", "a: hardening; the local stiffness rises "
                                   "by about 2*a*|c|", "finite"),
         "smoothing_m": Param(0.0005, "m", "c_s: stroke over which |c| is rounded (a "
                              "detail)", "positive")},
        "extra head force -a*s*|s|, s the head's stroke", needs_frame=True),
    EffectSpec(
        "dropper_errors",
        "every dropper its own length error: a normal draw of sigma_m about a per-position "
        "bias bias_m*(2*xi - 1), xi the dropper's position in its span over the span",
        "the truth's own catenary (dropper lengths)",
        {"sigma_m": Param(None, "m", "standard deviation of each dropper's own error",
                          "nonnegative"),
         "bias_m": Param(0.0, "m", "per-position bias: -bias_m at the span's start to "
                         "+bias_m at its end, linear (longer positive)", "finite"),
         "seed": Param(0.0, "-", "seed of the draw (an integer)", "seed")},
        "a pattern per dropper position repeated in every span: the errors' mean over the "
        "recorded spans", line=True),
    EffectSpec(
        "missing_dropper",
        "the dropper nearest x_m is missing: its stiffness, mass and weight removed",
        "the truth's own catenary (one dropper fewer)",
        {"x_m": Param(None, "m", "position along the line (the nearest dropper)", "finite")},
        "that dropper longer by more than its static stretch (slack), located", line=True),
    EffectSpec(
        "support_height",
        "the support nearest x_m stands offset_m higher: the anchors of its messenger "
        "support and registration-arm springs raised",
        "the truth's own catenary (support geometry)",
        {"x_m": Param(None, "m", "position along the line (the nearest inner support)",
                      "finite"),
         "offset_m": Param(None, "m", "height error of the support (upward positive)",
                           "finite")},
        "that support's offset_m, located", line=True),
    EffectSpec(
        "support_stiffness",
        "the support nearest x_m has a registration arm registration_arm_factor times as "
        "stiff as designed and a messenger support messenger_support_factor times",
        "the truth's own catenary (support springs)",
        {"x_m": Param(None, "m", "position along the line (the nearest inner support)",
                      "finite"),
         "registration_arm_factor": Param(None, "-", "registration arm's vertical stiffness "
                                          "over its design value", "positive"),
         "messenger_support_factor": Param(1.0, "-", "messenger support's vertical "
                                           "stiffness over its design value", "positive")},
        "one factor on both springs of that support, located", line=True),
]}


def _check_value(name: str, key: str, v: float, check: str) -> str | None:
    if not math.isfinite(v):
        return f"{name}:{key}={v!r}: must be a finite number"
    if check == "positive" and not v > 0:
        return f"{name}:{key}={v:g}: must be > 0"
    if check == "nonnegative" and not v >= 0:
        return f"{name}:{key}={v:g}: must be >= 0"
    if check == "seed" and not (v >= 0 and v == int(v)):
        return f"{name}:{key}={v:g}: must be an integer >= 0"
    if check == "fraction" and not 0 <= v <= 1:
        return f"{name}:{key}={v:g}: must lie in [0, 1]"
    return None


def parse_effect(text: str, origin: str = "--effect") -> tuple[str, dict[str, float]]:
    """``'aero_uplift:coefficient_N_s2_m2=0.004,frame_share=0.3'`` -> name and the full
    parameter set (defaults filled in). Every problem is one line naming the option."""
    name, _, rest = text.strip().partition(":")
    name = name.strip()
    if name not in EFFECTS:
        near = difflib.get_close_matches(name, EFFECTS, n=1, cutoff=0.5)
        hint = f"; did you mean '{near[0]}'?" if near else ""
        raise InputError(f"{origin} {text}: unknown effect '{name}'{hint} (effects: "
                         f"{', '.join(EFFECTS)})")
    spec = EFFECTS[name]
    given: dict[str, float] = {}
    problems = []
    for item in filter(None, (s.strip() for s in rest.split(","))):
        key, eq, val = item.partition("=")
        key = key.strip()
        if not eq:
            problems.append(f"{origin} {text}: '{item}' is not PARAM=VALUE")
            continue
        if key not in spec.params:
            near = difflib.get_close_matches(key, spec.params, n=1, cutoff=0.5)
            hint = f"did you mean '{near[0]}'? " if near else ""
            problems.append(f"{origin} {text}: unknown parameter '{key}' of {name}; {hint}"
                            f"(parameters: {', '.join(spec.params)})")
            continue
        try:
            v = float(val)
        except ValueError:
            problems.append(f"{origin} {text}: {key}: '{val.strip()}' is not a number")
            continue
        bad = _check_value(name, key, v, spec.params[key].check)
        if bad:
            problems.append(f"{origin} {text}: {bad}")
            continue
        given[key] = v
    for key, prm in spec.params.items():
        if key not in given and prm.default is None and not any(key in p for p in problems):
            problems.append(f"{origin} {text}: {name} needs {key} ({prm.unit}: {prm.doc})")
    if problems:
        raise InputError(problems)
    return name, {k: given.get(k, p.default) for k, p in spec.params.items()}


def parse_effects(texts: list[str], origin: str = "--effect") -> dict[str, dict[str, float]]:
    """Several ``--effect`` values; each effect at most once. All problems at once."""
    out: dict[str, dict[str, float]] = {}
    problems = []
    for t in texts:
        try:
            name, params = parse_effect(t, origin)
        except InputError as exc:
            problems.extend(exc.problems)
            continue
        if name in out:
            problems.append(f"{origin} {t}: {name} given twice")
        out[name] = params
    if problems:
        raise InputError(problems)
    return out


# ---------------------------------------------------------------------------- the forms

def aero_force_N(params: dict[str, float], v_m_s: float) -> tuple[float, float]:
    """(on the head, on the upper frame), upward (N), at train speed ``v_m_s``."""
    F = params["coefficient_N_s2_m2"] * v_m_s * v_m_s + params["linear_N_s_m"] * v_m_s
    s = params["frame_share"]
    return (1.0 - s) * F, s * F


def wire_error_m(params: dict[str, float], x_m: float, x_start_m: float) -> tuple[float, float]:
    """Wire height error e (m, upward) and its slope de/dx at ``x_m``, faded in with a
    smoothstep over the first wavelength after the start position (so the raised, static
    pantograph is not started against a step in the wire)."""
    a, L = params["amplitude_m"], params["wavelength_m"]
    r2, p1, p2 = params["harmonic2_ratio"], params["phase_rad"], params["harmonic2_phase_rad"]
    k = 2 * math.pi / L
    th = k * x_m + p1
    e = a * (math.cos(th) + r2 * math.cos(2 * th + p2))
    de = -a * k * (math.sin(th) + 2 * r2 * math.sin(2 * th + p2))
    s = (x_m - x_start_m) / L
    if s >= 1.0:
        return e, de
    if s <= 0.0:
        return 0.0, 0.0
    w, dw = s * s * (3 - 2 * s), 6 * s * (1 - s) / L
    return w * e, w * de + dw * e


WIRE_PROFILE_TERMS = 6


def wire_profile_terms(params: dict[str, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The ``wire_profile`` draw: (amplitudes m, wavenumbers rad/m, phases rad)."""
    rng = np.random.default_rng(int(params["seed"]))
    lo, hi = params["wavelength_min_m"], params["wavelength_max_m"]
    lam = np.exp(rng.uniform(math.log(lo), math.log(hi), WIRE_PROFILE_TERMS))
    ph = rng.uniform(0.0, 2 * math.pi, WIRE_PROFILE_TERMS)
    a = lam * params["rms_m"] / math.sqrt(0.5 * float(np.sum(lam ** 2)))  # sum a^2/2 = rms^2
    return a, 2 * math.pi / lam, ph


def wire_profile_m(params: dict[str, float], x_m, x_start_m: float):
    """The ``wire_profile`` height (m, upward) and slope at ``x_m`` (a float or an array),
    faded in with a smoothstep over the longest wavelength after the start position."""
    a, k, ph = wire_profile_terms(params)
    x = np.asarray(x_m, dtype=float)
    th = np.multiply.outer(x, k) + ph
    e = np.cos(th) @ a
    de = -np.sin(th) @ (a * k)
    L = params["wavelength_max_m"]
    s = np.clip((x - x_start_m) / L, 0.0, 1.0)
    w, dw = s * s * (3 - 2 * s), np.where((s > 0) & (s < 1), 6 * s * (1 - s) / L, 0.0)
    e_out, de_out = w * e, w * de + dw * e
    if np.ndim(x_m) == 0:
        return float(e_out), float(de_out)
    return e_out, de_out


def friction_force_N(params: dict[str, float], v_lower_m_s: float) -> float:
    """Friction on the lower frame (N, upward), against its velocity."""
    return -params["force_N"] * math.tanh(v_lower_m_s / params["smoothing_m_s"])


def head_spring_extra_N(params: dict[str, float], compression_m: float) -> float:
    """Force of the head spring beyond the linear ``k1`` (N; pushes the head up and the
    frame down when positive) at a compression ``c`` from the static state:
    ``a*c*sqrt(c**2 + c_s**2)``, a hardening spring in both directions."""
    c = compression_m
    return params["coefficient_N_m2"] * c * math.sqrt(c * c + params["smoothing_m"] ** 2)


# ---------------------------------------------------------------------------- the port

@dataclass
class _Strip:
    """The collector strip of ``head_mode``: deflection d = z_strip - z_head from the
    static state (the spring then carries the static force), and its rate."""

    m: float
    k: float
    c: float
    d: float = 0.0
    dv: float = 0.0
    z: float = 0.0
    v: float = 0.0


@dataclass
class TruthPort:
    """A PantographPort with the truth effects on it, wrapping another port ``inner``.

    ``kin`` gives the pantograph's position and the train's speed at a time (the master's
    :class:`orchestrator.coupling.Kinematics`); ``static_force_N`` is the spring preload of a
    collector strip. Each macro step is split into ``n_sub`` sub-steps, at whose starts the
    state-dependent forces (friction, the nonlinear spring, the strip) are evaluated; the
    contact force stays the one the master handed over for the whole step.
    """

    inner: object
    kin: object
    effects: dict[str, dict[str, float]]
    static_force_N: float
    n_sub: int = 4
    _F: float = field(default=0.0, init=False)
    _t: float = field(default=0.0, init=False)
    _strip: _Strip | None = field(default=None, init=False)

    def __post_init__(self):
        needs = [n for n in self.effects if n in EFFECTS and EFFECTS[n].needs_frame]
        if needs and not getattr(self.inner, "frame_inputs", False):
            raise InputError([f"effect {n}: needs a frame-force input and the frame's state, "
                              f"which the pantograph {type(self.inner).__name__} does not "
                              "expose" for n in needs])
        self._F = self.static_force_N
        hm = self.effects.get("head_mode")
        if hm:
            z, v = self.inner.head()
            self._strip = _Strip(hm["mass_kg"], hm["stiffness_N_m"], hm["damping_N_s_m"],
                                 z=z, v=v)
        p = getattr(self.inner, "p", None)
        self._c0 = self.static_force_N / p.k1 if p is not None and p.k1 > 0 else 0.0
        if "head_stiffness_nonlinear" in self.effects and not (p is not None and p.k1 > 0):
            raise InputError("effect head_stiffness_nonlinear: the pantograph has no head "
                             "spring k1 > 0 to make nonlinear")
        self._x0 = self.kin.position(0.0)

    # forces of the effects on the pantograph, upward: head, upper frame, lower frame
    def _forces(self, t: float) -> tuple[float, float, float]:
        fh = fu = fl = 0.0
        e = self.effects
        if "aero_uplift" in e:
            a, b = aero_force_N(e["aero_uplift"], self.kin.speed(t))
            fh += a
            fu += b
        if "frame_friction" in e or "head_stiffness_nonlinear" in e:
            y = self.inner.state()
            if "frame_friction" in e:
                fl += friction_force_N(e["frame_friction"], float(y[5]))
            if "head_stiffness_nonlinear" in e:
                extra = head_spring_extra_N(e["head_stiffness_nonlinear"],
                                            float(y[1] - y[0]) - self._c0)
                fh += extra
                fu -= extra
        return fh, fu, fl

    def set_contact_force(self, F_N: float) -> None:
        self._F = float(F_N)

    def do_step(self, t_s: float, h_s: float) -> None:
        n = self.n_sub
        hs = h_s / n
        st = self._strip
        frame = getattr(self.inner, "frame_inputs", False)
        for i in range(n):
            ti = t_s + i * hs
            fh, fu, fl = self._forces(ti)
            if st is None:
                F_head = self._F
            else:
                zh, vh = self.inner.head()
                st.d, st.dv = st.z - zh, st.v - vh
                F_head = self.static_force_N - st.k * st.d - st.c * st.dv
            self.inner.set_contact_force(F_head - fh)
            if frame:
                self.inner.set_frame_forces(fu, fl)
            self.inner.do_step(ti, hs)
            if st is not None:  # symplectic Euler; the strip's own period is >> hs
                st.v += hs * (F_head - self._F) / st.m
                st.z += hs * st.v
        self._t = t_s + h_s

    def head(self) -> tuple[float, float]:
        if self._strip is not None:
            z, v = self._strip.z, self._strip.v
        else:
            z, v = self.inner.head()
        w = self.effects.get("wire_irregularity")
        if w:
            e, de = wire_error_m(w, self.kin.position(self._t), self._x0)
            z -= e
            v -= de * self.kin.speed(self._t)
        w = self.effects.get("wire_profile")
        if w:
            e, de = wire_profile_m(w, self.kin.position(self._t), self._x0)
            z -= e
            v -= de * self.kin.speed(self._t)
        return z, v

    def get_state(self) -> object:
        st = self._strip
        return (self.inner.get_state(), self._F, self._t,
                None if st is None else (st.z, st.v))

    def set_state(self, s: object) -> None:
        inner, self._F, self._t, strip = s
        self.inner.set_state(inner)
        if strip is not None:
            self._strip.z, self._strip.v = strip

    def free_state(self, s: object) -> None:
        self.inner.free_state(s[0])


def check_effects_fit(effects: dict[str, dict[str, float]], span_m: float) -> list[str]:
    """Problems of an effect set against the line (none so far but the irregularity's
    period, which must be resolvable: at least one metre)."""
    out = []
    w = effects.get("wire_profile")
    if w and not 1.0 <= w["wavelength_min_m"] <= w["wavelength_max_m"]:
        out.append(f"--effect wire_profile: wavelengths {w['wavelength_min_m']:g} to "
                   f"{w['wavelength_max_m']:g} m: the shortest must be at least 1 m and not "
                   "above the longest")
    w = effects.get("wire_irregularity")
    if w and w["wavelength_m"] < 1.0:
        out.append(f"--effect wire_irregularity: wavelength_m={w['wavelength_m']:g} m is below "
                   f"1 m (the span is {span_m:g} m; the dropper spacing a few metres)")
    return out


__all__ = ["EFFECTS", "EffectSpec", "Param", "parse_effect", "parse_effects", "TruthPort",
           "aero_force_N", "wire_error_m", "wire_profile_m", "wire_profile_terms",
           "friction_force_N", "head_spring_extra_N"]
