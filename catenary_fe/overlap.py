"""Two tension sections with an overlap on the DOF map of extra wires (catenary_fe/dofmap.py).

The line is ``catenary.n_spans`` equal spans. Section A runs from the line's first support
to the overlap's last support, section B from the overlap's first support to the line's
last; in the overlap's ``n_spans`` spans both sections' wires are present, each with its own
droppers, messenger supports, registration arms and end anchors (at the overlap's ends:
section A is anchored at the overlap's last support, section B at its first). An
uninsulated (mechanical) overlap: the two sections are not separated electrically, and the
lateral offset between the two contact wires is not modelled (the model is planar).

Model. The main wires (the map's four DOFs at every node) are section A up to the overlap's
last support, A's anchor, and section B after it: the main wires have no element between
that support's node (the *cut*) and the next. Section B's messenger and contact wire inside
the overlap are extra wires, on the nodes from the overlap's first support to the cut. Each
physical wire is then one list of ``[w, theta]`` DOFs along its nodes (B's: extra DOFs up to
the cut, main DOFs after it), assembled as one tensioned beam, so nothing in the wire knows
of the cut. Outside the overlap the numbering is the main wires' alone; inside it a node
carries 8 DOFs and the half-bandwidth is 9 (a cut inside the overlap, with A's wires extra
after it, would cost 13: the element across the cut joins a main DOF to an extra one a
node further).

Heights. Section A's contact wire is at running height (0) up to the overlap and rises to
``rise_m[i]`` at the overlap's support i (straight between supports, like the reference lines
of catenary_fe/line.py); section B's mirrors it. The messengers stay at the encumbrance
above the running height, so a raised contact wire hangs on droppers shorter by its rise
(the design's lengths minus the rise at the dropper; the reference gap of its droppers is
the encumbrance minus the rise). The DOFs stay displacements from these reference lines;
the kink of a raised wire's reference at a support is taken by the support installed at that
height (as on a line with height changes, docs/line.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .dofmap import DofMap, ExtraWire
from .params import CatenaryParams

DEFAULT_RISE_M = 0.5  # the out-of-running wire at its anchor-side support (docs/overlap.md)
# the hard-spot check's default: a wire may be met up to this design height above the
# running height, the UIC 799 OR uplift limit at a support (orchestrator.results.stats,
# UIC799_UPLIFT_MAX_MM; docs/overlap.md says why)
DEFAULT_PICKUP_HEIGHT_M = 0.12
SECTIONS = ("A", "B")


def check_overlap(cat: CatenaryParams) -> list[str]:
    """Problems of ``[catenary.overlap]``, each naming its key (empty when all is well)."""
    ov = getattr(cat, "overlap", None)
    if ov is None:
        return []
    p: list[str] = []
    for k in ("stitch", "auxiliary"):
        if getattr(cat, k, None) is not None:
            p.append(f"catenary.overlap with catenary.{k}: an overlap of stitched or compound "
                     "sections is not modelled yet; give one of the two")
    if getattr(cat, "spans", ()):
        p.append("catenary.overlap with catenary.spans: an overlap is modelled on a line of "
                 "n_spans equal spans only (not yet on a line given span by span)")
    if getattr(cat, "dropper_length_correction", "none") == "iterate":
        p.append("catenary.dropper_length_correction = 'iterate' with catenary.overlap: it "
                 "corrects one span against the middle span of one section; use 'none' or "
                 "'stretch'")
    n = int(cat.n_spans)
    if not (2 <= ov.first_span and ov.first_span + ov.n_spans - 1 <= n - 1):
        p.append(f"catenary.overlap.first_span: {ov.first_span} with n_spans {ov.n_spans} "
                 f"must leave each section at least one span of its own (2 <= first_span "
                 f"and first_span + n_spans - 1 <= catenary.n_spans - 1 = {n - 1})")
    if ov.rise_m:
        r = np.asarray(ov.rise_m, dtype=float)
        if len(r) != ov.n_spans + 1:
            p.append(f"catenary.overlap.rise_m: {len(r)} values for the overlap's "
                     f"{ov.n_spans + 1} supports (n_spans + 1)")
        elif r[0] != 0.0 or np.any(np.diff(r) < 0) or r[-1] <= 0:
            p.append(f"catenary.overlap.rise_m: must start at 0, not decrease and end above "
                     f"0 (the leaving wire rises to its anchor), got {[float(v) for v in r]}")
    return p


def support_rise(cat: CatenaryParams) -> tuple[np.ndarray, np.ndarray]:
    """Heights of section A's and section B's contact wires above the running height at the
    overlap's n_spans + 1 supports."""
    ov = cat.overlap
    if ov.rise_m:
        ra = np.asarray(ov.rise_m, dtype=float)
    else:
        ra = np.zeros(ov.n_spans + 1)
        ra[-1] = DEFAULT_RISE_M
    return ra, ra[::-1].copy()


@dataclass(frozen=True)
class Wire:
    """One physical wire of a section: its nodes ``first_node..last_node`` and the w DOF at
    each of them (theta is w + 1)."""

    name: str  # e.g. "A.contact"
    section: int  # 0: A, 1: B
    first_node: int
    last_node: int
    w: np.ndarray  # w DOF at each node, in node order

    def has_node(self, node) -> np.ndarray:
        node = np.asarray(node)
        return (node >= self.first_node) & (node <= self.last_node)

    def dof(self, node) -> np.ndarray:
        return self.w[np.asarray(node) - self.first_node]


@dataclass(frozen=True)
class OverlapLayout:
    """Where the two sections are on the mesh (module docstring)."""

    per_span: int  # elements per span
    first_support: int  # 0-based index of the overlap's first support
    last_support: int
    cut: int  # the main wires have no element between cut and cut + 1 (A's anchor node)

    @property
    def first_node(self) -> int:
        return self.first_support * self.per_span

    @property
    def last_node(self) -> int:
        return self.last_support * self.per_span

    def running_section(self, support: int) -> int:
        """The section whose contact wire is in running at 0-based support ``support``:
        A up to the overlap's middle, B from it on."""
        return 0 if 2 * support < self.first_support + self.last_support else 1

    def section_supports(self, section: int, n_spans: int) -> np.ndarray:
        """0-based support indices of section A (0) or B (1)."""
        if section == 0:
            return np.arange(0, self.last_support + 1)
        return np.arange(self.first_support, n_spans + 1)

    def section_spans(self, section: int, n_spans: int) -> np.ndarray:
        s = self.section_supports(section, n_spans)
        return s[:-1]


def layout(cat: CatenaryParams) -> OverlapLayout:
    per = int(round(cat.span_m / cat.element_length_m))
    s0 = cat.overlap.first_span - 1
    s1 = s0 + cat.overlap.n_spans
    cut = s1 * per
    return OverlapLayout(per_span=per, first_support=s0, last_support=s1, cut=cut)


def extra_wires(lay: OverlapLayout) -> tuple[ExtraWire, ...]:
    """B's messenger and contact wire from the overlap's first support to the cut."""
    return (ExtraWire("B.messenger", lay.first_node, lay.cut),
            ExtraWire("B.contact", lay.first_node, lay.cut))


def section_wires(lay: OverlapLayout, dmap: DofMap) -> tuple[Wire, Wire, Wire, Wire]:
    """A's messenger and contact wire, then B's, as physical wires on ``dmap``."""
    n = dmap.n_nodes
    a_main = np.arange(0, lay.cut + 1)
    b_main = np.arange(lay.cut + 1, n)
    out = []
    for which in (0, 2):  # messenger W_M = 0, contact wire W_C = 2 (catenary_fe/mesh.py)
        out.append(Wire(f"A.{'messenger' if which == 0 else 'contact'}", 0, 0, lay.last_node,
                        np.asarray(dmap.dof(a_main, which))))
    for which, eb in ((0, 0), (2, 1)):
        out.append(Wire(f"B.{'messenger' if which == 0 else 'contact'}", 1, lay.first_node,
                        n - 1, np.concatenate([dmap.extra_w_dofs(eb), dmap.dof(b_main, which)])))
    return tuple(out)


def contact_rise(cat: CatenaryParams, lay: OverlapLayout, wire: Wire, x_m) -> np.ndarray:
    """Height of ``wire``'s (a contact wire's) reference line above the running height at
    the positions ``x_m`` (straight between the overlap's supports, 0 outside it)."""
    ra, rb = support_rise(cat)
    r = ra if wire.section == 0 else rb
    xs = (lay.first_support + np.arange(len(r))) * cat.span_m
    return np.interp(np.asarray(x_m, dtype=float), xs, r)


def pickup_height(cat: CatenaryParams) -> tuple[float, str]:
    """The hard-spot check's height (m) and where it comes from."""
    h = getattr(cat.overlap, "pickup_height_m", None)
    if h is None:
        return DEFAULT_PICKUP_HEIGHT_M, "default: UIC 799 OR uplift limit at a support"
    return float(h), "catenary.overlap.pickup_height_m"


def pickup_zones(cat: CatenaryParams, height_m: float) -> tuple[float, float]:
    """Where the overlap's design lets the pantograph meet each contact wire: section A's
    up to the last position where its design height is at most ``height_m`` above the
    running height (A rises, so beyond it A is higher), section B's from the first such
    position (B comes down). Both straight between the overlap's supports
    (:func:`support_rise`). Returns (A's last, B's first), m along the line."""
    ra, rb = support_rise(cat)
    s0 = (cat.overlap.first_span - 1) * cat.span_m
    xs = s0 + np.arange(len(ra)) * cat.span_m

    def last_within(r):  # r non-decreasing from 0: the last x with r(x) <= height_m
        k = int(np.searchsorted(r, height_m, side="right"))
        if k >= len(r):
            return float(xs[-1])
        return float(xs[k - 1] + (height_m - r[k - 1]) / (r[k] - r[k - 1]) * cat.span_m)

    a_last = last_within(ra)
    b_first = float(xs[0] + xs[-1] - last_within(rb[::-1]))  # B is A's mirror
    return a_last, b_first


def pickup_check(cat: CatenaryParams, x_m, force_A_N, force_B_N,
                 height_m: float | None = None) -> dict:
    """The hard-spot check of a run through the overlap: section B's contact wire met no
    earlier than its zone begins, section A's no later than its zone ends
    (:func:`pickup_zones`), from the positions ``x_m`` and each wire's contact force (a
    sample with force > 0 is a contact). Each wire's entry gives where it was met first
    (B) or last (A), its design height above the running height there, how far beyond its
    zone edge that is (0 within it) and whether it passed."""
    source = "argument"
    if height_m is None:
        height_m, source = pickup_height(cat)
    a_last, b_first = pickup_zones(cat, height_m)
    lay = layout(cat)
    x = np.asarray(x_m, dtype=float)
    wires = []
    for k, (name, F) in enumerate((("A", force_A_N), ("B", force_B_N))):
        on = np.flatnonzero(np.nan_to_num(np.asarray(F, dtype=float)) > 0)
        edge = a_last if k == 0 else b_first
        if not len(on):
            wires.append({"wire": name, "zone_edge_m": edge, "met_m": None,
                          "design_height_m": None, "beyond_m": 0.0, "passed": True})
            continue
        met = float(x[on[-1]]) if k == 0 else float(x[on[0]])
        beyond = max(0.0, met - edge) if k == 0 else max(0.0, edge - met)
        w = Wire(name, k, 0, 0, np.zeros(0))
        wires.append({"wire": name, "zone_edge_m": edge, "met_m": met,
                      "design_height_m": float(contact_rise(cat, lay, w, met)),
                      "beyond_m": beyond, "passed": bool(beyond <= 1e-9)})
    return {"height_m": float(height_m), "height_from": source, "A_last_m": a_last,
            "B_first_m": b_first,
            # the design leaves a stretch where neither wire is within the height: the head
            # cannot pass from A to B without meeting one of them beyond its zone
            "design_gap_m": max(0.0, b_first - a_last),
            "wires": wires, "passed": all(w["passed"] for w in wires)}
