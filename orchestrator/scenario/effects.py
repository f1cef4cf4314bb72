"""The ``[effects.*]`` scenario section: effects the plain model lacks, switched on by a
non-zero magnitude (``pcsim calibrate`` writes them into its ``scenario_out``).

Every effect is off by default (its magnitude parameter is 0), so a scenario without an
``[effects]`` table runs the plain model. The forms are those of
:mod:`orchestrator.coupling.effects`; ``docs/calibration.md`` explains each.
Only :func:`catenary_fe.params.field_spec` is imported here: the scenario schema imports this
module.
"""

from __future__ import annotations

from dataclasses import dataclass

from catenary_fe.params import field_spec


@dataclass(frozen=True)
class AeroUpliftParams:
    """Upward aerodynamic force on the pan head, ``coefficient_N_s2_m2 * v^2`` (v the train
    speed in m/s); acts through the head's contact-force input."""

    coefficient_N_s2_m2: float = field_spec(0.0, unit="N*s^2/m^2", doc="Uplift per squared speed "
                                            "(0 = off); 0.002 gives 14 N at 305 km/h.")


@dataclass(frozen=True)
class TimeOffsetParams:
    """The measured force channel lags the position channel: the force recorded with
    position x(t) is the force at t - offset_s. Applied when comparing with a measurement;
    a plain run is unchanged."""

    offset_s: float = field_spec(0.0, unit="s", doc="Lag of the force channel behind the position "
                                 "channel (0 = off; negative = force leads).")


@dataclass(frozen=True)
class HeadModeParams:
    """A flexible collector head: a collector mass on a spring between the wire and the
    FMU's head, integrated by the master (the contact sees the collector)."""

    mass_kg: float = field_spec(0.0, unit="kg", doc="Collector mass on the spring (0 = off).",
                                check="nonnegative")
    stiffness_N_m: float = field_spec(20000.0, unit="N/m", doc="Spring between collector and head.",
                                      check="positive")
    damping_ratio: float = field_spec(0.05, unit="-", doc="Damping of the collector spring as a "
                                      "fraction of critical (for mass_kg on stiffness_N_m).",
                                      check="nonnegative")


@dataclass(frozen=True)
class FrameFrictionParams:
    """Dry friction in the frame: ``-force_N * tanh(v / smoothing_velocity_m_s)`` on the
    frame, through the FMU's frame-force input (``pantograph.mapping.frame_force``); v is the
    frame's velocity (``pantograph.mapping.frame_velocity``) or, without it, the head's."""

    force_N: float = field_spec(0.0, unit="N", doc="Friction force level (0 = off).",
                                check="nonnegative")
    smoothing_velocity_m_s: float = field_spec(0.005, unit="m/s", doc="Head velocity over which "
                                               "the friction changes sign (tanh width).",
                                               check="positive")


@dataclass(frozen=True)
class WireIrregularityParams:
    """Contact-wire height error along the line: a periodic one,
    ``amplitude_m * cos(2 pi x / wavelength_m + phase_rad)``, plus a profile, a uniform cubic
    B-spline of coefficients ``profile_m`` (the i-th centred at ``profile_from_m + i *
    profile_step_m``, zero two steps beyond the first and the last); both relative to their
    value at the start position. The gap the contact sees changes by it."""

    amplitude_m: float = field_spec(0.0, unit="m", doc="Height error amplitude (0 = off).",
                                    check="nonnegative")
    wavelength_m: float = field_spec(50.0, unit="m", doc="Period in position: the span or the "
                                     "dropper spacing.", check="positive")
    phase_rad: float = field_spec(0.0, unit="rad", doc="Phase at x = 0 (a crest at the supports is "
                                  "0).")
    profile_m: tuple[float, ...] = field_spec((), unit="m", doc="Height profile: the cubic "
                                              "B-spline's coefficients, upward (empty = no "
                                              "profile).", check="may_be_empty")
    profile_from_m: float = field_spec(0.0, unit="m", doc="Position of the profile's first "
                                       "coefficient (its B-spline's centre).")
    profile_step_m: float = field_spec(5.0, unit="m", doc="Spacing of the profile's "
                                       "coefficients.", check="positive")


@dataclass(frozen=True)
class HeadStiffnessNonlinearParams:
    """Head suspension stiffness that grows with stroke: an extra spring force
    ``-coefficient_N_m2 * s * |s|`` upward on the head and downward on the upper frame
    (``pantograph.mapping.upper_frame_force``; without that input, on the head alone), s the
    stroke: head minus frame position from the static state
    (``pantograph.mapping.frame_displacement``), or, without that output, the head's
    displacement from its own slow average (below about 3 Hz the frame follows the head).
    The local stiffness rises by ``2 * coefficient_N_m2 * |s|``."""

    coefficient_N_m2: float = field_spec(0.0, unit="N/m^2", doc="Stiffening per stroke (0 = off; "
                                         "negative = softening).")


@dataclass(frozen=True)
class TensionParams:
    """Wire tensions off the design: each a factor on the scenario's tension (1 = as
    designed). The line is rebuilt with it: a new static state and a new factorised stepper;
    the dropper lengths stay those the line was built with."""

    contact_factor: float = field_spec(1.0, unit="-", doc="Contact-wire tension over its design "
                                       "value (1 = off).", check="positive")
    messenger_factor: float = field_spec(1.0, unit="-", doc="Messenger tension over its design "
                                         "value (1 = off).", check="positive")


@dataclass(frozen=True)
class WireMassParams:
    """Contact-wire mass per length off the design (wear below 1, ice above): a factor on
    ``catenary.contact_wire.mass_per_length_kg_m``, weight included."""

    contact_factor: float = field_spec(1.0, unit="-", doc="Contact-wire mass over its design value "
                                       "(1 = off).", check="positive")


@dataclass(frozen=True)
class DropperPatternParams:
    """Dropper length errors per dropper position in the span, the same in every span
    (``pattern_m[j]`` adds to the length of dropper j of every span: longer lowers the
    contact wire there)."""

    pattern_m: tuple[float, ...] = field_spec((), unit="m", doc="Length error of each dropper "
                                              "position of the span (one per "
                                              "catenary.dropper_x_m; empty = off).",
                                              check="may_be_empty")


@dataclass(frozen=True)
class DropperDefectParams:
    """One dropper off its length, located: the dropper nearest ``x_m`` (from the line's
    first support) is ``length_error_m`` longer (a few mm beyond its static stretch and it
    hangs slack: a missing or broken dropper)."""

    x_m: float = field_spec(0.0, unit="m", doc="Position of the dropper along the line.",
                            check="nonnegative")
    length_error_m: float = field_spec(0.0, unit="m", doc="Length error (0 = off; > 0 longer, "
                                       "slack beyond its static stretch).")


@dataclass(frozen=True)
class DropperLengthsParams:
    """Each dropper its own length error, along a stretch: ``errors_m[i]`` adds to the
    length of the i-th dropper from the one nearest ``from_m`` on (along the line; longer
    lowers the contact wire there). On top of ``dropper_pattern`` when both are on."""

    from_m: float = field_spec(0.0, unit="m", doc="Position of the first dropper of the "
                               "stretch (the nearest is taken).", check="nonnegative")
    errors_m: tuple[float, ...] = field_spec((), unit="m", doc="Length error of each dropper "
                                             "from there on (empty = off).",
                                             check="may_be_empty")


@dataclass(frozen=True)
class SupportHeightParams:
    """One support off its height, located: the messenger support and the registration arm
    of the support nearest ``x_m`` are ``offset_m`` higher (their ground springs displaced)."""

    x_m: float = field_spec(0.0, unit="m", doc="Position of the support along the line.",
                            check="nonnegative")
    offset_m: float = field_spec(0.0, unit="m", doc="Height offset (0 = off; > 0 higher).")


@dataclass(frozen=True)
class SupportStiffnessParams:
    """One support's vertical stiffness off the design, located: the ground springs of the
    messenger support and the registration arm of the support nearest ``x_m`` are
    ``factor`` times their design stiffness (a stiffer or looser registration arm, a
    loose bracket). Their anchors stay where they were."""

    x_m: float = field_spec(0.0, unit="m", doc="Position of the support along the line.",
                            check="nonnegative")
    factor: float = field_spec(1.0, unit="-", doc="Stiffness over the design value of both "
                               "springs of that support (1 = off).", check="positive")


@dataclass(frozen=True)
class OdometryParams:
    """The position channel is off: the recorded position is
    ``x * (1 + scale_error) + offset_m`` for the true x. Applied when comparing with a
    measurement; a plain run is unchanged."""

    scale_error: float = field_spec(0.0, unit="-", doc="Relative scale error of the recorded "
                                    "position (0 = off; 0.004 = 0.4 % long).")
    offset_m: float = field_spec(0.0, unit="m", doc="Offset of the recorded position (0 = off).")


@dataclass(frozen=True)
class ForceChannelParams:
    """The force channel's calibration is off: the recorded force is
    ``F * (1 + gain_error) + offset_N``. Applied when comparing with a measurement."""

    gain_error: float = field_spec(0.0, unit="-", doc="Relative gain error of the force channel "
                                   "(0 = off).")
    offset_N: float = field_spec(0.0, unit="N", doc="Offset of the force channel (0 = off).")


@dataclass(frozen=True)
class ForceLowpassParams:
    """The force channel has a low-pass of its own that the measured data do not state (the
    load cells and amplifier): a causal second-order Butterworth at ``cutoff_hz`` on the
    force, before the known ``lowpass_hz`` of runs.toml. Applied when comparing with a
    measurement; a plain run is unchanged."""

    cutoff_hz: float = field_spec(0.0, unit="Hz", doc="-3 dB cut-off of the force channel's own "
                                  "low-pass (0 = off: no filter).", check="nonnegative")


@dataclass(frozen=True)
class SamplingJitterParams:
    """The force channel's samples are taken at instants off their time stamps by a random
    jitter of RMS ``rms_s``: the recorded force carries ``jitter * dF/dt``, noise whose
    variance grows with the force's time derivative. Reported by the calibration from the
    residual; it changes no simulated or compared force."""

    rms_s: float = field_spec(0.0, unit="s", doc="RMS of the sampling instants' jitter (0 = "
                              "off).", check="nonnegative")


@dataclass(frozen=True)
class EffectsSection:
    """Effects the plain model lacks, each off unless its magnitude is non-zero."""

    aero_uplift: AeroUpliftParams = field_spec(AeroUpliftParams(), doc="Aerodynamic uplift.")
    time_offset: TimeOffsetParams = field_spec(TimeOffsetParams(), doc="Force/position channel "
                                               "lag.")
    head_mode: HeadModeParams = field_spec(HeadModeParams(), doc="Flexible collector head.")
    frame_friction: FrameFrictionParams = field_spec(FrameFrictionParams(), doc="Frame friction.")
    wire_irregularity: WireIrregularityParams = field_spec(WireIrregularityParams(), doc="Periodic "
                                                           "wire height error.")
    head_stiffness_nonlinear: HeadStiffnessNonlinearParams = field_spec(
        HeadStiffnessNonlinearParams(), doc="Stroke-dependent head stiffness.")
    tension: TensionParams = field_spec(TensionParams(), doc="Wire tensions off the design (line).")
    wire_mass: WireMassParams = field_spec(WireMassParams(), doc="Contact-wire mass off the "
                                           "design (line).")
    dropper_pattern: DropperPatternParams = field_spec(DropperPatternParams(), doc="Dropper length "
                                                       "errors repeated in every span (line).")
    dropper_defect: DropperDefectParams = field_spec(DropperDefectParams(), doc="One dropper off "
                                                     "its length, located (line).")
    dropper_lengths: DropperLengthsParams = field_spec(DropperLengthsParams(), doc="Each dropper "
                                                       "its own length error, along a "
                                                       "stretch (line).")
    support_height: SupportHeightParams = field_spec(SupportHeightParams(), doc="One support off "
                                                     "its height, located (line).")
    support_stiffness: SupportStiffnessParams = field_spec(
        SupportStiffnessParams(), doc="One support's vertical stiffness off the design, "
        "located (line).")
    odometry: OdometryParams = field_spec(OdometryParams(), doc="Position channel scale and "
                                          "offset (sensor).")
    force_channel: ForceChannelParams = field_spec(ForceChannelParams(), doc="Force channel gain "
                                                   "and offset (sensor).")
    force_lowpass: ForceLowpassParams = field_spec(ForceLowpassParams(), doc="Force channel's own "
                                                   "low-pass (sensor).")
    sampling_jitter: SamplingJitterParams = field_spec(SamplingJitterParams(), doc="Jitter of the "
                                                       "force channel's sampling instants "
                                                       "(sensor).")
