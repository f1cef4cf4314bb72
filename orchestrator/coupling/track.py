"""Curves and tunnels along the line (the ``[track]`` section, docs/curves_tunnels.md).

**The contact wire in a curve.** Between two supports the contact wire runs straight in
plan, from registration arm to registration arm, while the track's centre line bends. Take
the track's lateral position ``y_t(x)`` (to the left, small angles) with ``y_t'' = kappa``,
``kappa = 1/R`` in a curve to the left (``-1/|R|`` to the right, 0 on the straight). Relative
to the track, the wire between supports ``x_i`` and ``x_i+1`` (span ``L``) is the
stagger's line plus the chord's offset from the arc::

    d(x) = (s/L) y_loc(x_i+1) - y_loc(x),   y_loc(x) = int_{x_i}^{x} (x - xi) kappa(xi) dxi,

``s = x - x_i``. In a curve of constant radius over the whole span,
``y_loc = kappa s^2 / 2`` and ``d = kappa s (L - s) / 2``: zero at the supports and, at
mid-span, the versine ``L^2 / (8 R)``, toward the curve's centre. A curve that begins or
ends inside a span takes its part of the span only (the integral above, in closed form).
The parabola is the circle's arc to a relative error ``L^2 / (16 R^2)`` (the versine of a
chord ``c`` is ``R - sqrt(R^2 - c^2/4) = c^2/(8R) (1 + c^2/(16 R^2) + ...)``); the
scenario checks refuse a radius under 2.5 spans (an error above 1 %).

**The car body in a curve.** The uncompensated lateral acceleration in the track plane,
outward, is the cant deficiency ``a_q = v^2/|R| - g cant/gauge`` (negative: a cant excess).
The car body, on its suspension, leans and moves outward by ``C a_q`` at the pantograph's
mount, quasi-statically (the curve's radius and cant change over seconds, the body's lateral
modes are at 0.6-1 Hz), with ``C`` (m per m/s^2):

- ``track.flexibility = 'vehicle'`` (and ``'auto'`` with ``[vehicle] fmu =
  'builtin:Vehicle'``): from the vehicle's own parameters, the static deflection of its
  suspension under the inertial loads ``m a_q`` of the body and the bogies at their centres
  of gravity, ``C = a_y . K^-1 M e_y`` (``vehicle_fmu.model``: ``K`` its stiffness, ``M``
  its mass, ``e_y`` the lateral degrees of freedom, ``a_y`` the mount's lateral row). The
  vehicle FMU itself runs on without it: its outputs are the motion about this quasi-static
  position, its interface unchanged (a vendor's vehicle FMU has no lateral acceleration
  input to give it). The model leaves out the gravity term of the body's roll, which would
  raise the roll somewhat: the figure is a lower bound.
- ``'coefficient'`` (and ``'auto'`` without that vehicle): from the flexibility coefficient
  ``s`` (``track.roll_coefficient``, EN 15273's): the body rolls by ``s a_q / g`` relative
  to the track plane about its roll centre, ``C = s (h_mount - h_roll) / g``.

The mount, and the pantograph on it (stiff laterally at these slow rates), move by
``-sign(kappa) C a_q`` to the left. The contact point's lateral position on the collector
strip, the run's ``lateral_m``, is the wire's position less the head's: the stagger plus the
chord offset, less the quasi-static sway, less the vehicle's dynamic lateral motion. With no
curves nothing of this runs, and the runs are today's bit for bit.

**Tunnels.** ``effects.aero_uplift``'s upward force ``c v^2`` on the head is multiplied by
``uplift_factor`` while the pantograph is inside a ``[[track.tunnels]]`` stretch
(``from_m <= x < to_m``); the tunnel's lower contact wire and encumbrance are the span
list's.
"""

from __future__ import annotations

import math
from dataclasses import fields
from typing import Callable

import numpy as np

from catenary_fe.errors import InputError
from catenary_fe.params import G_STANDARD

G = G_STANDARD  # m/s^2, the catenary's (catenary_fe.params)


def _y_local(curves, a: float, x: float) -> float:
    """``int_a^x (x - xi) kappa(xi) dxi`` for the curves (each ``(from, to, kappa)``)."""
    y = 0.0
    for c0, c1, k in curves:
        lo, hi = max(c0, a), min(c1, x)
        if hi <= lo:
            continue
        # int_lo^hi (x - xi) dxi = ((x - lo)^2 - (x - hi)^2) / 2
        y += 0.5 * k * ((x - lo) ** 2 - (x - hi) ** 2)
    return y


def vehicle_flexibility(parameters: dict) -> float:
    """``C`` (m per m/s^2) of the builtin vehicle with these FMU parameters: the mount's
    static lateral displacement under a unit outward acceleration of body and bogies."""
    from vehicle_fmu.model import DOFS, VehicleParams, assemble, roof_rows

    names = {f.name for f in fields(VehicleParams)}
    p = VehicleParams(**{k: float(v) for k, v in parameters.items() if k in names})
    M, _, K, _, _, _ = assemble(p)
    f = np.zeros(len(DOFS))
    for n in ("y_c", "y_t1", "y_t2"):
        i = DOFS.index(n)
        f[i] = M[i, i]
    return float(roof_rows(p)[1] @ np.linalg.solve(K, f))


def flexibility(sc) -> tuple[float, str]:
    """``(C, where from)`` for the scenario (see the module doc)."""
    tr = sc.track
    builtin = sc.vehicle.fmu == "builtin:Vehicle"
    if tr.flexibility == "vehicle" and not builtin:
        raise InputError(f"{sc.source}: track.flexibility: 'vehicle' needs [vehicle] fmu = "
                         f"'builtin:Vehicle' (its parameters give the suspension's "
                         f"stiffness); got vehicle.fmu = {sc.vehicle.fmu!r}; use "
                         f"'coefficient' with track.roll_coefficient")
    if tr.flexibility == "vehicle" or (tr.flexibility == "auto" and builtin):
        return vehicle_flexibility(sc.vehicle.parameters), "vehicle"
    return (tr.roll_coefficient * (tr.mount_height_m - tr.roll_centre_height_m) / G,
            "coefficient")


class TrackPlan:
    """The curves of a run: the chord offset of the contact wire and the car body's
    quasi-static sway (module doc). ``support_x_m`` are the line's supports in order."""

    def __init__(self, sc, support_x_m):
        tr = sc.track
        self.curves = [(c.from_m, c.to_m, 1.0 / c.radius_m) for c in tr.curves]
        self.cant = [c.cant_m / tr.gauge_m for c in tr.curves]
        self.support_x = np.asarray(support_x_m, dtype=float)
        self.C, self.flex_source = flexibility(sc)

    def _curve_at(self, x: float) -> int | None:
        for i, (c0, c1, _) in enumerate(self.curves):
            if c0 <= x < c1:
                return i
        return None

    def chord_offset(self, x: float) -> float:
        """The contact wire's offset from the stagger's line at ``x`` (m, to the left)."""
        sx = self.support_x
        j = int(np.searchsorted(sx, x, side="right")) - 1
        if j < 0 or j >= len(sx) - 1:
            return 0.0
        a, b = float(sx[j]), float(sx[j + 1])
        return (x - a) / (b - a) * _y_local(self.curves, a, b) - _y_local(self.curves, a, x)

    def cant_deficiency(self, x: float, v: float) -> float:
        """``a_q = v^2/|R| - g cant/gauge`` at ``x`` (m/s^2, outward; 0 on the straight)."""
        i = self._curve_at(x)
        if i is None:
            return 0.0
        return v * v * abs(self.curves[i][2]) - G * self.cant[i]

    def sway(self, x: float, v: float) -> float:
        """The mount's quasi-static lateral displacement at ``x`` and speed ``v`` (m, to the
        left): ``-sign(kappa) C a_q``."""
        i = self._curve_at(x)
        if i is None:
            return 0.0
        return -math.copysign(1.0, self.curves[i][2]) * self.C * self.cant_deficiency(x, v)

    def extra_lateral(self, x: float, v: float) -> float:
        """What the curves add to the contact point's lateral position on the strip."""
        return self.chord_offset(x) - self.sway(x, v)


def track_plan(sc, support_x_m) -> TrackPlan | None:
    """The run's :class:`TrackPlan`, or None on a straight track (today's runs)."""
    return TrackPlan(sc, support_x_m) if sc.track.curves else None


def uplift_factor_of(sc) -> Callable[[float], float] | None:
    """The tunnels' factor on the aerodynamic uplift as a function of the position, or None
    without tunnels."""
    tun = [(t.from_m, t.to_m, t.uplift_factor) for t in sc.track.tunnels]
    if not tun:
        return None

    def factor(x: float) -> float:
        for a, b, f in tun:
            if a <= x < b:
                return f
        return 1.0
    return factor


__all__ = ["TrackPlan", "track_plan", "uplift_factor_of", "flexibility",
           "vehicle_flexibility", "G"]
