"""The ``[track]`` scenario section, the track's plan along the line: curves with their cant
(``[[track.curves]]``) and tunnels with their aerodynamic uplift factor
(``[[track.tunnels]]``). Positions are along the line from its first support,
as the catenary's. Not given: a straight track in the open, today's runs.

What a curve and a tunnel do is :mod:`orchestrator.coupling.track`'s (docs/curves_tunnels.md).
Only :func:`catenary_fe.params.field_spec` is imported here: the scenario schema imports this
module.
"""

from __future__ import annotations

from dataclasses import dataclass

from catenary_fe.params import field_spec


@dataclass(frozen=True)
class CurveEntry:
    """One curve of constant radius and cant, from ``from_m`` to ``to_m`` (an entry of
    ``[[track.curves]]``; no transition curves: the radius and cant change at the ends)."""

    from_m: float = field_spec(unit="m", doc="Where the curve begins, along the line from "
                               "its first support.", check="nonnegative")
    to_m: float = field_spec(unit="m", doc="Where it ends (> from_m).", check="positive")
    radius_m: float = field_spec(unit="m", doc="Radius of the track's centre line: positive "
                                 "a curve to the left (the centre of the curve on the left, "
                                 "lateral positions positive to the left), negative to the "
                                 "right.", check="nonzero")
    cant_m: float = field_spec(0.0, unit="m", doc="Cant: how much higher the outer rail is "
                               "than the inner (over track.gauge_m; 0.15 = 150 mm).",
                               check="nonnegative")


@dataclass(frozen=True)
class TunnelEntry:
    """One tunnel, from ``from_m`` to ``to_m`` (an entry of ``[[track.tunnels]]``). Its lower
    contact wire and encumbrance are the span list's (``[[catenary.spans]]``,
    contact_height_m and encumbrance_m of the spans in it); here the aerodynamic uplift's
    factor inside it."""

    from_m: float = field_spec(unit="m", doc="Where the tunnel begins, along the line from "
                               "its first support.", check="nonnegative")
    to_m: float = field_spec(unit="m", doc="Where it ends (> from_m).", check="positive")
    uplift_factor: float = field_spec(1.0, unit="-", doc="Factor on effects.aero_uplift's "
                                      "force c*v^2 while the pantograph is inside (1 = as "
                                      "in the open).", check="nonnegative")


@dataclass(frozen=True)
class TrackSection:
    """The track's plan: curves and tunnels along the line, and what the quasi-static sway
    of the car body in a curve needs. Without curves and tunnels (the default) the track is
    straight and in the open."""

    curves: tuple[CurveEntry, ...] = field_spec((), unit="-", doc="The curves (see "
                                                "[[track.curves]]); not given: a straight "
                                                "track.")
    tunnels: tuple[TunnelEntry, ...] = field_spec((), unit="-", doc="The tunnels (see "
                                                  "[[track.tunnels]]); not given: none.")
    gauge_m: float = field_spec(1.5, unit="m", doc="Distance between the rails' running "
                                "circles over which the cant is given (1.5 m for standard "
                                "gauge): the cant angle is cant_m / gauge_m.",
                                check="positive")
    flexibility: str = field_spec("auto", unit="-", doc="Where the car body's quasi-static "
                                  "lateral displacement at the pantograph mount per unit "
                                  "cant deficiency comes from: 'vehicle' from the parameters "
                                  "of [vehicle] fmu = 'builtin:Vehicle' (its suspension's "
                                  "static stiffness), 'coefficient' from roll_coefficient "
                                  "and the heights below, 'auto' the first where it applies.",
                                  check="choice:auto,vehicle,coefficient")
    roll_coefficient: float = field_spec(0.2, unit="-", doc="The car body's flexibility "
                                         "coefficient (EN 15273's s): its roll angle relative "
                                         "to the track plane over the cant deficiency angle "
                                         "(a_q/g). Assumed value for a passenger car.",
                                         check="nonnegative")
    mount_height_m: float = field_spec(3.9, unit="m", doc="Height of the pantograph mount "
                                       "above the rails (with roll_coefficient).",
                                       check="positive")
    roll_centre_height_m: float = field_spec(0.5, unit="m", doc="Height of the car body's "
                                             "roll centre above the rails (with "
                                             "roll_coefficient).", check="nonnegative")


def refuse_track(sc, what: str) -> None:
    """Refuse, naming ``what``, a scenario with curves or tunnels where ``what`` does not
    model them (a clean error, not a run that silently leaves them out)."""
    tr = sc.track
    parts = [f"{len(v)} track.{k}" for k, v in (("curves", tr.curves), ("tunnels", tr.tunnels))
             if v]
    if parts:
        from catenary_fe.errors import InputError

        raise InputError(f"{what}: {sc.source}: the scenario has {' and '.join(parts)}, which "
                         f"{what.split(' (')[0]} does not model yet; remove the [track] "
                         f"stretches or use pcsim run")


def check_track(sc, line_length_m: float, longest_span_m: float) -> list[str]:
    """The ``[track]`` problems across keys: each stretch's ends in order and on the line,
    curves and tunnels not overlapping among themselves, a radius of at least 2.5 spans, the
    vehicle's flexibility only from our vehicle, and a tunnel uplift factor only with an
    uplift to scale."""
    p = []
    tr = sc.track
    for name, ents in (("curves", tr.curves), ("tunnels", tr.tunnels)):
        prev = None
        for i, e in sorted(enumerate(ents, 1), key=lambda ie: ie[1].from_m):
            key = f"track.{name}[{i}]"
            if not e.to_m > e.from_m:
                p.append(f"{key}.to_m: must be > from_m ({e.from_m:g} m), got {e.to_m:g} m")
            if e.to_m > line_length_m:
                p.append(f"{key}.to_m: {e.to_m:g} m is beyond the line's end "
                         f"({line_length_m:g} m)")
            if prev is not None and e.from_m < prev[1].to_m:
                p.append(f"{key}: overlaps track.{name}[{prev[0]}] ({prev[1].from_m:g} to "
                         f"{prev[1].to_m:g} m)")
            prev = (i, e)
    for i, c in enumerate(tr.curves, 1):
        if c.radius_m != 0 and abs(c.radius_m) < 2.5 * longest_span_m:
            p.append(f"track.curves[{i}].radius_m: |{c.radius_m:g}| m is under 2.5 times the "
                     f"longest span ({longest_span_m:g} m): the chord offsets' parabola would "
                     f"be off the arc by more than 1 %")
    if tr.flexibility == "vehicle" and sc.vehicle.fmu != "builtin:Vehicle":
        p.append(f"track.flexibility: 'vehicle' needs [vehicle] fmu = 'builtin:Vehicle' (its "
                 f"parameters give the suspension's stiffness), got vehicle.fmu = "
                 f"{sc.vehicle.fmu!r}; use 'coefficient' with track.roll_coefficient")
    if any(t.uplift_factor != 1.0 for t in tr.tunnels) and \
            sc.effects.aero_uplift.coefficient_N_s2_m2 == 0.0:
        p.append("track.tunnels: an uplift_factor scales effects.aero_uplift, which is off "
                 "(effects.aero_uplift.coefficient_N_s2_m2 = 0): set it, or leave the factor "
                 "at 1")
    return p
