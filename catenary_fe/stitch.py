"""Stitch wires on the DOF map of extra wires (catenary_fe/dofmap.py).

A stitch wire (German Re 250 / Re 330 style, "Y-wire") of length L is centred on each
support but the line's two ends (those are the anchors of the model; a stitch wire there
would reach beyond the line). It is an extra wire on the nodes ``s - L/(2h) .. s + L/(2h)``
(s the support's node), its reference line at the messenger's support height E, like the
messenger's. Its two ends are clamped to the messenger by stiff vertical links (stiffness
``clamp_stiffness_N_m``, default 1e7 N/m: the end follows the messenger to F/k, about
1e-5 m under the 100 N a clamp carries), not by shared DOFs: the links keep the mass and
the wire stiffness block-diagonal by wire, as the per-wire Rayleigh damping needs. Every
dropper of ``catenary.dropper_x_m`` that lies within the stitch wire's length hangs from
the stitch wire instead of the messenger; one exactly at a clamp is refused.

On a line given span by span (``[[catenary.spans]]``, catenary_fe/line.py) the stitch wires
sit at its inner supports in the same way, each span's droppers hanging from them by the
same rule; the design of each span takes its neighbours' stitch wires
(catenary_fe/design.py, ``stitched_span_designs``). Such a line must be level with one
encumbrance (:func:`check_stitch_line`).

Not modelled: the messenger's tension between the two clamps is in reality lower by the
stitch wire's tension (the clamps pass it to the messenger); the messenger keeps its tension
along the whole line here, in the FE model and in the design (catenary_fe/design.py).
"""

from __future__ import annotations

import numpy as np

from .dofmap import ExtraWire
from .line import line_of, span_name
from .params import CatenaryParams

STITCH = "stitch"


def half_elements(cat: CatenaryParams) -> int:
    """Elements from the support to each clamp (L / (2h), checked whole)."""
    return int(round(cat.stitch.length_m / 2 / cat.element_length_m))


def check_stitch(cat: CatenaryParams) -> list[str]:
    """Problems of ``[catenary.stitch]``, each naming its key (empty when all is well)."""
    st = getattr(cat, "stitch", None)  # the loader's raw-file checks pass a bare namespace
    if st is None:
        return []
    p: list[str] = []
    h, half = cat.element_length_m, st.length_m / 2
    k = half / h
    if abs(k - round(k)) > 1e-6 * max(k, 1.0) or round(k) < 1:
        p.append(f"catenary.stitch.length_m: half the length ({half:g} m) must be a whole "
                 f"number of elements of {h:g} m")
    if not half < cat.span_m / 2:
        p.append(f"catenary.stitch.length_m: {st.length_m:g} m must be shorter than the span "
                 f"{cat.span_m:g} m (two stitch wires of one span would overlap)")
    if cat.n_spans < 2:
        p.append("catenary.stitch: needs at least two spans (stitch wires sit on the inner "
                 "supports, the line's two ends are anchors)")
    x = np.asarray(cat.dropper_x_m, dtype=float)
    at_clamp = [float(v) for v in x
                if min(abs(v - half), abs(cat.span_m - half - v)) < 1e-9 * cat.span_m]
    if at_clamp:
        p.append(f"catenary.dropper_x_m: droppers at {at_clamp} m sit on a stitch wire clamp "
                 f"({half:g} m from a support); move them or change "
                 "catenary.stitch.length_m")
    return p


def check_stitch_line(cat: CatenaryParams) -> list[str]:
    """Problems of ``[catenary.stitch]`` on a line given span by span, each naming its key
    and span (:func:`check_stitch` span by span; the line level with one encumbrance)."""
    st = cat.stitch
    p: list[str] = []
    h, half = cat.element_length_m, st.length_m / 2
    k = half / h
    if abs(k - round(k)) > 1e-6 * max(k, 1.0) or round(k) < 1:
        p.append(f"catenary.stitch.length_m: half the length ({half:g} m) must be a whole "
                 f"number of elements of {h:g} m")
    line = line_of(cat)
    if line.n_spans < 2:
        p.append("catenary.stitch: needs at least two spans (stitch wires sit on the inner "
                 "supports, the line's two ends are anchors)")
    for j in range(line.n_spans):
        where = f"catenary.spans[{int(line.entry[j]) + 1}]"
        S = float(line.span_length_m[j])
        if not half < S / 2:
            p.append(f"{where}.length_m: {span_name(cat, j)}: {S:g} m must be longer than "
                     f"catenary.stitch.length_m {st.length_m:g} m (two stitch wires of one "
                     "span would overlap)")
        x = np.asarray(line.dropper_x_m[j], dtype=float)
        at_clamp = [float(v) for v in x if min(abs(v - half), abs(S - half - v)) < 1e-9 * S]
        if at_clamp:
            p.append(f"{where}.dropper_x_m: {span_name(cat, j)}: droppers at {at_clamp} m sit "
                     f"on a stitch wire clamp ({half:g} m from a support); move them or "
                     "change catenary.stitch.length_m")
    for key, vals, ref in (("contact_height_m", line.contact_height_m, 0.0),
                           ("encumbrance_m", line.encumbrance_m, float(cat.encumbrance_m))):
        bad = np.flatnonzero(vals[:-1] != ref)
        if len(bad):
            j = int(bad[0])
            p.append(f"catenary.spans[{int(line.entry[j]) + 1}].{key}: {span_name(cat, j)}: "
                     f"a stitched line given span by span must be level with the "
                     f"encumbrance of catenary.encumbrance_m ({cat.encumbrance_m:g} m): the "
                     "stitch wires' reference line is the messenger's, and its turn at a "
                     "support is not modelled yet")
    return p


def on_stitch(cat: CatenaryParams, x_m) -> np.ndarray:
    """Whether each dropper position of a span (from its first support) lies within a stitch
    wire: within L/2 of either support of the span (an inner span; the line's end spans
    have no stitch wire at their end support, :func:`dropper_hangers`)."""
    x = np.asarray(x_m, dtype=float)
    if cat.stitch is None:
        return np.zeros(len(x), dtype=bool)
    half = cat.stitch.length_m / 2
    return (x < half) | (x > cat.span_m - half)


def stitch_wires(cat: CatenaryParams, support_nodes: np.ndarray) -> tuple[ExtraWire, ...]:
    """One extra wire per inner support (none without ``catenary.stitch``)."""
    if cat.stitch is None:
        return ()
    k = half_elements(cat)
    return tuple(ExtraWire(f"{STITCH}{i}", int(s) - k, int(s) + k)
                 for i, s in enumerate(support_nodes[1:-1], start=1))


def dropper_hangers(wires: tuple[ExtraWire, ...], dropper_nodes: np.ndarray) -> np.ndarray:
    """For each dropper, the index of the stitch wire it hangs from, -1 for the messenger."""
    out = np.full(len(dropper_nodes), -1, dtype=np.int64)
    for k, w in enumerate(wires):
        inside = (dropper_nodes > w.first_node) & (dropper_nodes < w.last_node)
        out[inside] = k
    return out
