"""The wave-propagation test of the paper (docs/references/paper.md, section 3.3).

A short force pulse hits the middle of the contact wire; displacement histories at three
probes give the arrival time of the pulse at each, and the speed is the probe distance over
the arrival-time difference, as the paper computes it: (P3 - P1)/(t3 - t1). On a line with
an overlap the test is run in each tension section's own stretch
(:func:`wave_speed_sections`).

Arrival is the time of the first peak of the probe's displacement pulse: the first local
maximum (in the impact's direction) that exceeds half of that probe's largest excursion,
refined by a parabola through the three samples around it. A peak, unlike a threshold
crossing, does not depend on the dispersive leading edge that bending adds.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from .dynamic import Stepper
from .errors import ModelError
from .mesh import W_C
from .params import CatenaryParams
from .static import static_catenary


def uic_wave_speed(cat: CatenaryParams) -> float:
    """UIC 799 OR: C = sqrt((T_m + T_c)/(rho_m + rho_c)) in m/s."""
    m, c = cat.messenger, cat.contact_wire
    return math.sqrt((m.tension_N + c.tension_N) /
                     (m.mass_per_length_kg_m + c.mass_per_length_kg_m))


def first_peak_time(t: np.ndarray, y: np.ndarray, frac: float = 0.5) -> float:
    """Time of the first local maximum of y above ``frac * max(y)``, parabola-refined."""
    thr = frac * float(np.max(y))
    if thr <= 0:
        raise ModelError("probe saw no positive excursion: no arrival to detect")
    mid = y[1:-1]
    cand = np.flatnonzero((mid >= y[:-2]) & (mid >= y[2:]) & (mid > thr))
    if len(cand) == 0:
        raise ModelError("no peak found in the probe record (run longer)")
    i = int(cand[0]) + 1
    y0, y1, y2 = y[i - 1], y[i], y[i + 1]
    den = y0 - 2 * y1 + y2
    d = 0.5 * (y0 - y2) / den if den != 0 else 0.0
    return float(t[i] + d * (t[1] - t[0]))


def wave_speed_test(cat: CatenaryParams, *, dt_s: float = 2e-4, force_N: float = 1e4,
                    pulse_s: float = 0.01, downward: bool = True, impact_x_m: float | None = None,
                    probes_m: tuple[float, ...] = (275.0, 325.0, 375.0),
                    duration_s: float | None = None) -> dict:
    """Run the impact test on ``cat`` and return arrival times and speeds.

    The pulse is a half-sine of amplitude ``force_N`` and length ``pulse_s``. Downward by
    default: the droppers stay taut, so messenger and contact wire carry the wave together
    as the UIC formula assumes (an upward 10 kN pulse slackens them; see docs).
    """
    L = cat.length_m
    x0 = L / 2 if impact_x_m is None else impact_x_m
    probes = np.asarray(probes_m, dtype=float)
    if getattr(cat, "overlap", None) is not None:  # within one section's own stretch
        inside = [n for n, a, b in own_stretches(cat)
                  if a < x0 < b and np.all((probes > a) & (probes < b))]
        if not inside:
            raise ModelError(f"catenary.overlap: the impact ({x0:g} m) and the probes "
                             f"{[float(p) for p in probes]} must lie in one section's own "
                             "spans, clear of the overlap: "
                             + ", ".join(f"{n} {a:g}-{b:g} m" for n, a, b in own_stretches(cat)))
    if np.any(probes <= x0) or np.any(probes >= L) or np.any(np.diff(probes) <= 0):
        raise ModelError(f"probes {[float(p) for p in probes]} must increase and lie between "
                         f"the impact ({x0:g} m) and the line end ({L:g} m)")
    c_ref = uic_wave_speed(cat)
    if duration_s is None:  # until the slowest plausible wave passed the last probe
        duration_s = 1.35 * (probes[-1] - x0) / c_ref + 2 * pulse_s
    model, st, _ = static_catenary(cat)
    stepper = Stepper(model, dt_s, st.u)
    h = cat.element_length_m
    nodes = np.rint(probes / h).astype(int)
    dofs = model.mesh.dof(nodes, W_C)
    n = int(math.ceil(duration_s / dt_s))
    sign = -1.0 if downward else 1.0
    rec = np.empty((n, len(probes)))
    k_pulse = int(round(pulse_s / dt_s))
    for k in range(n):
        t = (k + 1) * dt_s
        f = sign * force_N * math.sin(math.pi * t / pulse_s) if k < k_pulse else 0.0
        stepper.step(x_m=x0, force_N=f)
        rec[k] = stepper.u[dofs]
    rec -= st.u[dofs]
    rec *= sign  # excursion in the impact's direction
    t = dt_s * np.arange(1, n + 1)
    times = np.array([first_peak_time(t, rec[:, j]) for j in range(len(probes))])
    v = (probes[-1] - probes[0]) / (times[-1] - times[0])
    return {"speed_m_s": float(v), "reference_m_s": c_ref, "probe_x_m": probes.tolist(),
            "peak_times_s": times.tolist(),
            "interval_speeds_m_s": (np.diff(probes) / np.diff(times)).tolist(),
            "impact_x_m": x0, "force_N": force_N, "pulse_s": pulse_s,
            "direction": "down" if downward else "up", "dt_s": dt_s,
            "element_length_m": h, "n_dof": model.n_dof,
            "peak_uplift_m": rec.max(axis=0).tolist()}


def own_stretches(cat: CatenaryParams) -> list[tuple[str, float, float]]:
    """On a line with an overlap, each tension section's own stretch (name, from, to in m):
    section A from the line's start to the overlap, section B from the overlap's end to
    the line's end. There only the section's own wires are present."""
    ov = cat.overlap
    s0 = (ov.first_span - 1) * cat.span_m
    s1 = s0 + ov.n_spans * cat.span_m
    return [("A", 0.0, s0), ("B", s1, cat.length_m)]


def wave_speed_sections(cat: CatenaryParams, offsets_m: tuple[float, ...] = (25.0, 75.0, 125.0),
                        **kw) -> list[dict]:
    """The wave test of each tension section of a line with an overlap, on the whole line's
    model: the impact at the middle of the section's own stretch (:func:`own_stretches`),
    the probes ``offsets_m`` after it (default: the paper's probes' distances from its
    impact, 275-250, 325-250 and 375-250 m). The wave runs on the section's own wires, the
    overlap and the line's ends far enough away that their reflections arrive after the
    first peaks (the test refuses probes outside the stretch)."""
    out = []
    for name, a, b in own_stretches(cat):
        x0 = 0.5 * (a + b)
        r = wave_speed_test(cat, impact_x_m=x0, probes_m=tuple(x0 + o for o in offsets_m),
                            **kw)
        out.append({"section": name, "from_m": a, "to_m": b, **r})
    return out


def wire_only(cat: CatenaryParams) -> CatenaryParams:
    """The same line with the contact wire alone: bending-free, droppers and registration
    arms disconnected. Its wave speed must be sqrt(T_c/rho_c)."""
    cw = replace(cat.contact_wire, bending_stiffness_N_m2=1e-6, damping_mass_1_s=0.0,
                 damping_stiffness_s=0.0)
    return replace(cat, contact_wire=cw, dropper_stiffness_N_m=1e-9,
                   registration_arm_stiffness_N_m=0.0, dropper_weight_N=0.0,
                   dropper_clamp_mass_messenger_kg=0.0, dropper_clamp_mass_contact_kg=0.0)
