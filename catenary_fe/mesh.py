"""Mesh and DOF numbering of the planar catenary.

Nodes are equally spaced along the whole line (``x = j*h``); both wires share the node
positions, and each node carries four DOFs in the order ``[w_m, theta_m, w_c, theta_c]``
(vertical displacement, upward, and rotation of messenger then contact wire). Ordering nodes
along the line with both wires interleaved keeps the half-bandwidth at 5 (droppers join DOFs
of one node only). Extra wires over node ranges (stitch wires) add their DOFs after these at
the nodes they cover (catenary_fe/dofmap.py), and ``dof`` follows that map.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .compound import auxiliary_wires, check_auxiliary, hanger_nodes
from .dofmap import DofMap
from .line import check_line, line_of
from .overlap import check_overlap, extra_wires, layout, section_wires
from .params import CatenaryParams
from .stitch import check_stitch, check_stitch_line, dropper_hangers, stitch_wires

DOF_PER_NODE = 4
W_M, TH_M, W_C, TH_C = 0, 1, 2, 3
_TOL = 1e-9


def check_dropper_order(x) -> list[str]:
    """The dropper positions must increase strictly (needs nothing else of the scenario)."""
    x = np.asarray(x, dtype=float)
    if np.any(np.diff(x) <= 0):
        return [f"catenary.dropper_x_m: positions must be strictly increasing, got "
                f"{[float(v) for v in x]}"]
    return []


def check_geometry(cat: CatenaryParams) -> list[str]:
    """Problems with the geometry, each naming its key (empty list when all is well); a line
    given span by span (``catenary.spans``) is checked span by span, naming the span."""
    if getattr(cat, "overlap", None) is not None:
        p_ov = check_overlap(cat)
        if p_ov:
            return p_ov
    if getattr(cat, "spans", ()):
        if getattr(cat, "auxiliary", None) is not None:  # the compound design: equal spans
            return ["catenary.spans with catenary.auxiliary: a line given span by span cannot "
                    "have auxiliary wires yet (give n_spans equal spans of span_m)"]
        p = check_line(cat)
        if getattr(cat, "stitch", None) is not None:
            p += check_stitch_line(cat)
        return p
    p: list[str] = []
    x = np.asarray(cat.dropper_x_m, dtype=float)
    if len(x) == 0:
        p.append("catenary.dropper_x_m: at least one dropper is needed")
        return p
    p.extend(check_dropper_order(x))
    if x[0] <= 0 or x[-1] >= cat.span_m:
        p.append(f"catenary.dropper_x_m: positions must lie inside the span (0, "
                 f"{cat.span_m:g}) m, got {[float(v) for v in x]}")
    h = cat.element_length_m
    n_el = cat.span_m / h
    if abs(n_el - round(n_el)) > _TOL * max(n_el, 1) or round(n_el) < 1:
        p.append(f"catenary.element_length_m: {h:g} m does not divide the span "
                 f"{cat.span_m:g} m into whole elements")
    else:
        k = x / h
        off = [float(xi) for xi, ki in zip(x, k) if abs(ki - round(ki)) > 1e-6]
        if off:
            p.append(f"catenary.element_length_m: {h:g} m puts no node at the droppers at "
                     f"{off} m (choose a length that divides every dropper position)")
    p.extend(check_stitch(cat))
    p.extend(check_auxiliary(cat))
    return p


@dataclass(frozen=True)
class Mesh:
    """Node positions and the DOF map of the line."""

    element_length_m: float
    n_elements: int  # per wire, whole line
    span_m: float
    n_spans: int
    dropper_nodes: np.ndarray  # node index of every dropper of the line (sorted)
    dropper_span: np.ndarray  # 0-based span index of every dropper
    dropper_in_span: np.ndarray  # 0-based index of the dropper within its span
    support_nodes: np.ndarray  # node index of every support (n_spans + 1)
    # extra wires over node ranges (catenary_fe/dofmap.py); None: the two main wires only,
    # DOF node*4 + which
    dofmap: DofMap | None = None
    # per dropper: the extra wire (index in dofmap.extra) it hangs from, -1 the messenger
    dropper_wire: np.ndarray | None = None
    hanger_nodes: np.ndarray | None = None  # compound catenary: node of every hanger
    # two tension sections with an overlap (catenary_fe/overlap.py): the layout, the four
    # physical wires (A's messenger and contact wire, then B's) and each dropper's section
    overlap: object | None = None
    wires: tuple | None = None
    dropper_section: np.ndarray | None = None

    @property
    def n_nodes(self) -> int:
        return self.n_elements + 1

    @property
    def n_dof(self) -> int:
        if self.dofmap is not None:
            return self.dofmap.n_dof
        return self.n_nodes * DOF_PER_NODE

    @property
    def x_m(self) -> np.ndarray:
        return np.arange(self.n_nodes) * self.element_length_m

    def dof(self, node, which: int):
        """Global DOF index (or array) of ``which`` (W_M, TH_M, W_C, TH_C) at node(s)."""
        if self.dofmap is not None:
            return self.dofmap.dof(node, which)
        return np.asarray(node) * DOF_PER_NODE + which

    @property
    def has_extra_wires(self) -> bool:
        return self.dofmap is not None and not self.dofmap.uniform


def build_mesh(cat: CatenaryParams) -> Mesh:
    """The mesh of ``cat`` (geometry assumed checked by :func:`check_geometry`)."""
    h = cat.element_length_m
    if cat.spans:
        return _build_span_mesh(cat)
    if getattr(cat, "overlap", None) is not None:
        return _build_overlap_mesh(cat)
    per_span = int(round(cat.span_m / h))
    n_el = per_span * cat.n_spans
    local = np.rint(np.asarray(cat.dropper_x_m) / h).astype(int)
    spans = np.repeat(np.arange(cat.n_spans), len(local))
    nodes = spans * per_span + np.tile(local, cat.n_spans)
    support_nodes = np.arange(cat.n_spans + 1) * per_span
    extra = stitch_wires(cat, support_nodes)
    aux = auxiliary_wires(cat, n_el + 1)
    wire = dropper_hangers(extra, nodes)
    if aux:  # every dropper hangs from the auxiliary messenger
        wire = np.full(len(nodes), len(extra), dtype=np.int64)
        extra = extra + aux
    dofmap = DofMap(n_el + 1, extra) if extra else None
    return Mesh(element_length_m=h, n_elements=n_el, span_m=cat.span_m, n_spans=cat.n_spans,
                dropper_nodes=nodes, dropper_span=spans,
                dropper_in_span=np.tile(np.arange(len(local)), cat.n_spans),
                support_nodes=support_nodes, dofmap=dofmap, dropper_wire=wire,
                hanger_nodes=hanger_nodes(cat) if aux else None)


def _build_span_mesh(cat: CatenaryParams) -> Mesh:
    """The mesh of a line given span by span: the same uniform ``h`` along the whole line,
    a support node at every cumulative span length, each span's droppers from its support."""
    h = cat.element_length_m
    line = line_of(cat)
    per = np.rint(line.span_length_m / h).astype(int)
    support = np.concatenate([[0], np.cumsum(per)])
    local = [np.rint(np.asarray(x) / h).astype(int) for x in line.dropper_x_m]
    counts = np.array([len(v) for v in local])
    spans = np.repeat(np.arange(line.n_spans), counts)
    nodes = np.concatenate([s0 + v for s0, v in zip(support[:-1], local)])
    extra = stitch_wires(cat, support)  # a stitch wire at every inner support, if any
    return Mesh(element_length_m=h, n_elements=int(support[-1]), span_m=cat.span_m,
                n_spans=line.n_spans, dropper_nodes=nodes, dropper_span=spans,
                dropper_in_span=np.concatenate([np.arange(c) for c in counts]),
                support_nodes=support,
                dofmap=DofMap(int(support[-1]) + 1, extra) if extra else None,
                dropper_wire=dropper_hangers(extra, nodes) if extra else None)


def _build_overlap_mesh(cat: CatenaryParams) -> Mesh:
    """The mesh of two tension sections with an overlap (catenary_fe/overlap.py): every
    dropper of section A's spans and of section B's, sorted by the DOF it hangs from (the
    stepper's order; at a node both sections have one, the main wire's first)."""
    h = cat.element_length_m
    lay = layout(cat)
    per = lay.per_span
    n_el = per * cat.n_spans
    dmap = DofMap(n_el + 1, extra_wires(lay))
    wires = section_wires(lay, dmap)
    local = np.rint(np.asarray(cat.dropper_x_m) / h).astype(int)
    nodes, spans, within, section, upper = [], [], [], [], []
    for sec in (0, 1):
        sp = lay.section_spans(sec, cat.n_spans)
        nd = (sp[:, None] * per + local[None, :]).ravel()
        nodes.append(nd)
        spans.append(np.repeat(sp, len(local)))
        within.append(np.tile(np.arange(len(local)), len(sp)))
        section.append(np.full(len(nd), sec))
        upper.append(wires[2 * sec].dof(nd))
    order = np.argsort(np.concatenate(upper), kind="stable")
    return Mesh(element_length_m=h, n_elements=n_el, span_m=cat.span_m, n_spans=cat.n_spans,
                dropper_nodes=np.concatenate(nodes)[order],
                dropper_span=np.concatenate(spans)[order],
                dropper_in_span=np.concatenate(within)[order],
                support_nodes=np.arange(cat.n_spans + 1) * per, dofmap=dmap,
                dropper_wire=None, overlap=lay, wires=wires,
                dropper_section=np.concatenate(section)[order])
