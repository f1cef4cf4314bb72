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
    """Contact-wire height error periodic in position,
    ``amplitude_m * cos(2 pi x / wavelength_m + phase_rad)`` (relative to its value at the
    start position); the gap the contact sees changes by it."""

    amplitude_m: float = field_spec(0.0, unit="m", doc="Height error amplitude (0 = off).",
                                    check="nonnegative")
    wavelength_m: float = field_spec(50.0, unit="m", doc="Period in position: the span or the "
                                     "dropper spacing.", check="positive")
    phase_rad: float = field_spec(0.0, unit="rad", doc="Phase at x = 0 (a crest at the supports is "
                                  "0).")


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
