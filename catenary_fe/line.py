"""The line span by span: support positions, each span's droppers, and the reference heights.

A :class:`~catenary_fe.params.CatenaryParams` without ``spans`` is ``n_spans`` equal spans of
``span_m`` at the nominal height; with ``spans`` (``[[catenary.spans]]``) each entry gives one
span or a range of equal spans. :func:`line_of` resolves either into one :class:`Line`: the
support positions (cumulative span lengths), each span's dropper positions, and at every
support the contact wire height (relative to the nominal height), the encumbrance and the
stagger. Between two supports the reference lines of both wires are straight (the design sag
and presag come on top, as displacements), so where the gradient changes at a support the
tensioned wire turns there: :func:`support_kink_loads`.

The gradient checks (:func:`check_gradients`) compare each span's gradient and the change of
gradient between neighbouring spans with ``catenary.gradient_max`` and
``catenary.gradient_change_max`` (docs/line.md says where the defaults come from).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .params import CatenaryParams


@dataclass(frozen=True)
class Line:
    """The resolved line. Arrays per span have ``n_spans`` items, per support ``n_spans + 1``."""

    span_length_m: np.ndarray  # per span
    dropper_x_m: tuple[tuple[float, ...], ...]  # per span, from its first support
    support_x_m: np.ndarray  # per support, from the first
    contact_height_m: np.ndarray  # per support, relative to the nominal height
    encumbrance_m: np.ndarray  # per support
    stagger_m: np.ndarray  # per support (magnitude; its side: stagger_sign)
    presag_m: np.ndarray  # per span: its design presag
    entry: np.ndarray  # per span: 0-based index of its [[catenary.spans]] entry (0 without)
    # per support: +1 registered to the left, -1 to the right (the zig-zag alternates: +1 at
    # even supports); None: the zig-zag throughout
    stagger_sign: np.ndarray | None = None

    def stagger_signs(self) -> np.ndarray:
        """The side of the wire at each support: +1 left, -1 right."""
        if self.stagger_sign is not None:
            return self.stagger_sign
        return np.where(np.arange(self.n_spans + 1) % 2 == 0, 1.0, -1.0)

    @property
    def n_spans(self) -> int:
        return len(self.span_length_m)

    @property
    def level(self) -> bool:
        """No height change and one encumbrance: the reference lines are level."""
        return bool(np.all(self.contact_height_m == 0.0)
                    and np.all(self.encumbrance_m == self.encumbrance_m[0]))

    def gradient(self) -> np.ndarray:
        """Contact wire gradient of each span (height change / span length, up positive)."""
        return np.diff(self.contact_height_m) / self.span_length_m

    def span_of(self, x_m):
        """0-based span holding position ``x_m`` (a support starts its span; the last support
        belongs to the last span)."""
        k = np.searchsorted(self.support_x_m, x_m, side="right") - 1
        return np.clip(k, 0, self.n_spans - 1)


@lru_cache(maxsize=16)
def line_of(cat: CatenaryParams) -> Line:
    """The line of ``cat`` (see the module docstring); cached, ``cat`` being frozen."""
    if not cat.spans:
        n = cat.n_spans
        return Line(span_length_m=np.full(n, float(cat.span_m)),
                    dropper_x_m=(tuple(float(v) for v in cat.dropper_x_m),) * n,
                    support_x_m=np.arange(n + 1) * float(cat.span_m),
                    contact_height_m=np.zeros(n + 1),
                    encumbrance_m=np.full(n + 1, float(cat.encumbrance_m)),
                    stagger_m=np.full(n + 1, float(cat.stagger_m)),
                    presag_m=np.full(n, float(cat.presag_design_m)),
                    entry=np.zeros(n, dtype=int))
    L, X, H, E, S, D, idx, G = [], [], [], [], [], [], [], []
    sides = {"left": 1.0, "right": -1.0}
    for i, r in enumerate(cat.spans):
        x = tuple(float(v) for v in (cat.dropper_x_m if r.dropper_x_m is None
                                     else r.dropper_x_m))
        for _ in range(r.count):
            L.append(float(cat.span_m if r.length_m is None else r.length_m))
            X.append(x)
            H.append(float(r.contact_height_m))
            E.append(float(cat.encumbrance_m if r.encumbrance_m is None else r.encumbrance_m))
            S.append(float(cat.stagger_m if r.stagger_m is None else r.stagger_m))
            D.append(float(cat.presag_design_m if r.presag_design_m is None
                           else r.presag_design_m))
            idx.append(i)
            j = len(L) - 1  # the span's first support
            G.append(sides.get(r.stagger_side, 1.0 if j % 2 == 0 else -1.0))
    lengths = np.array(L)
    return Line(span_length_m=lengths, dropper_x_m=tuple(X),
                support_x_m=np.concatenate([[0.0], np.cumsum(lengths)]),
                contact_height_m=np.array(H + H[-1:]), encumbrance_m=np.array(E + E[-1:]),
                stagger_m=np.array(S + S[-1:]), presag_m=np.array(D), entry=np.array(idx),
                stagger_sign=_last_support_sign(cat.spans[-1].stagger_side, G))


def _last_support_sign(side: str, first: list[float]) -> np.ndarray:
    """Per support from the per-span first-support sides ``first``: the line's last support
    is on the last span's side, or on the zig-zag's next side when that alternates."""
    last = {"left": 1.0, "right": -1.0}.get(side, 1.0 if len(first) % 2 == 0 else -1.0)
    return np.array(first + [last])


def span_name(cat: CatenaryParams, span: int) -> str:
    """How a message names span ``span`` (0-based): its number along the line and, for a
    line given span by span, the ``[[catenary.spans]]`` entry it comes from."""
    if not cat.spans:
        return f"span {span + 1}"
    return f"span {span + 1} (catenary.spans[{int(line_of(cat).entry[span]) + 1}])"


def check_line(cat: CatenaryParams) -> list[str]:
    """Problems of a line given span by span, each naming its span: the droppers inside each
    span and on its nodes, the element length dividing every span, and the gradients."""
    if not cat.spans:
        return []
    p: list[str] = []
    line = line_of(cat)
    h = cat.element_length_m
    seen: set[tuple] = set()
    for k in range(line.n_spans):
        S, x = float(line.span_length_m[k]), np.asarray(line.dropper_x_m[k])
        key = (S, line.dropper_x_m[k])
        if key in seen:  # a range's spans are checked once
            continue
        seen.add(key)
        where = f"catenary.spans[{int(line.entry[k]) + 1}]"
        if len(x) == 0:
            p.append(f"{where}.dropper_x_m: at least one dropper is needed")
            continue
        if np.any(np.diff(x) <= 0):
            p.append(f"{where}.dropper_x_m: positions must be strictly increasing, got "
                     f"{[float(v) for v in x]}")
        if x[0] <= 0 or x[-1] >= S:
            p.append(f"{where}.dropper_x_m: {span_name(cat, k)}: positions must lie inside the "
                     f"span (0, {S:g}) m, got {[float(v) for v in x]}")
        n_el = S / h
        if abs(n_el - round(n_el)) > 1e-9 * max(n_el, 1) or round(n_el) < 1:
            p.append(f"{where}.length_m: {span_name(cat, k)}: catenary.element_length_m "
                     f"{h:g} m does not divide the span {S:g} m into whole elements")
        else:
            off = [float(v) for v in x if abs(v / h - round(v / h)) > 1e-6]
            if off:
                p.append(f"{where}.dropper_x_m: {span_name(cat, k)}: "
                         f"catenary.element_length_m {h:g} m puts no node at the droppers at "
                         f"{off} m")
    return p + check_gradients(cat)


def check_gradients(cat: CatenaryParams) -> list[str]:
    """Each span's contact wire gradient and each change of gradient at a support against
    ``catenary.gradient_max`` and ``catenary.gradient_change_max``, naming the span."""
    line = line_of(cat)
    p: list[str] = []
    g = line.gradient()
    for k in np.flatnonzero(np.abs(g) > cat.gradient_max * (1 + 1e-9)):
        p.append(f"catenary.spans: {span_name(cat, k)}: contact wire gradient "
                 f"{g[k]:+.6f} (1/{1 / abs(g[k]):.0f}; height {line.contact_height_m[k]:+g} m "
                 f"to {line.contact_height_m[k + 1]:+g} m over {line.span_length_m[k]:g} m) "
                 f"exceeds catenary.gradient_max {cat.gradient_max:g} "
                 f"(1/{1 / cat.gradient_max:.0f})")
    dg = np.diff(g)
    for k in np.flatnonzero(np.abs(dg) > cat.gradient_change_max * (1 + 1e-9)):
        p.append(f"catenary.spans: {span_name(cat, k + 1)}: the contact wire gradient changes "
                 f"by {dg[k]:+.6f} (1/{1 / abs(dg[k]):.0f}) from {span_name(cat, k)} "
                 f"({g[k]:+.6f}) to it ({g[k + 1]:+.6f}), more than "
                 f"catenary.gradient_change_max {cat.gradient_change_max:g} "
                 f"(1/{1 / cat.gradient_change_max:.0f})")
    return p


def reference_heights(cat: CatenaryParams, x_m) -> tuple[np.ndarray, np.ndarray]:
    """Reference heights (m, relative to the nominal contact wire height) of the contact wire
    and of the messenger at ``x_m``: straight between the supports."""
    line = line_of(cat)
    zc = np.interp(x_m, line.support_x_m, line.contact_height_m)
    zm = zc + np.interp(x_m, line.support_x_m, line.encumbrance_m)
    return zc, zm


def support_kink_loads(cat: CatenaryParams) -> tuple[np.ndarray, np.ndarray]:
    """Vertical loads (N, upward positive) the tensioned wires put on each support where
    their reference line turns: ``T * (slope after - slope before)`` for the contact wire
    (carried by the registration arm) and the messenger (by its support). Zero on a level
    line and at the two ends (the anchors take the wires' ends)."""
    line = line_of(cat)
    out = []
    for T, z in ((cat.contact_wire.tension_N, line.contact_height_m),
                 (cat.messenger.tension_N, line.contact_height_m + line.encumbrance_m)):
        s = np.diff(z) / line.span_length_m
        f = np.zeros(line.n_spans + 1)
        f[1:-1] = T * np.diff(s)
        out.append(f)
    return out[0], out[1]


def span_window_m(cat: CatenaryParams, first: int, last: int) -> tuple[float, float]:
    """From the first support of span ``first`` to the last support of span ``last``
    (1-based, inclusive), m: an evaluation window given in spans."""
    if not cat.spans:
        return (first - 1) * cat.span_m, last * cat.span_m
    x = line_of(cat).support_x_m
    return float(x[first - 1]), float(x[last])


def lateral_on_line(line: Line, x_m):
    """The contact wire's lateral position on a line given span by span (m, to the left):
    at each support its stagger on its side (:meth:`Line.stagger_signs`: the zig-zag, +stagger
    at even supports and -stagger at odd ones, unless an entry's ``stagger_side`` puts it on
    one side), straight in between."""
    k = line.span_of(x_m)
    x0, x1 = line.support_x_m[k], line.support_x_m[k + 1]
    t = (np.asarray(x_m, dtype=float) - x0) / (x1 - x0)
    g = line.stagger_signs()
    y = g[k] * line.stagger_m[k] * (1.0 - t) + g[k + 1] * line.stagger_m[k + 1] * t
    return float(y) if np.ndim(y) == 0 else y


def refuse_uneven(cat: CatenaryParams, what: str) -> None:
    """Refuse, naming ``what``, a line that is not today's equal spans at the nominal height
    where ``what`` assumes one span repeated (a clean error, not a wrong number)."""
    if cat.spans and not cat.uniform:
        from .errors import InputError

        raise InputError(f"{what}: assumes n_spans equal spans of catenary.span_m at the "
                         f"nominal height; the line given by catenary.spans differs (span "
                         f"lengths, droppers, encumbrance, stagger or heights), which it does "
                         f"not support yet")
