"""Dropper design of a simple catenary span (docs/references/paper.md, section 2).

Pure functions of the span geometry and wire loads. Sign conventions: sags ``c_i`` (messenger)
and presags ``d_i`` (contact wire) are positive downward; loads ``F_i`` are the tensions the
droppers carry, positive.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .line import line_of
from .params import CatenaryParams


@dataclass(frozen=True)
class DropperDesign:
    """Result of the design formulas for one span."""

    x_m: np.ndarray  # dropper positions from support A
    presag_m: np.ndarray  # contact wire presag d_i at each dropper (down +)
    load_N: np.ndarray  # load F_i carried by each dropper
    messenger_sag_m: np.ndarray  # messenger sag c_i at each dropper (down +)
    length_m: np.ndarray  # dropper length l_i = E - c_i + d_i
    reaction_A_N: float  # messenger vertical reaction at support A
    encumbrance_m: float
    presag_design_m: float
    # stitched span (catenary.stitch; catenary_fe/stitch.py); defaults: a simple span
    on_stitch: np.ndarray | None = None  # bool: the dropper hangs from a stitch wire
    stitch_sag_m: np.ndarray | None = None  # sag below its chord at each dropper (nan: none)
    messenger_hung_length_m: np.ndarray | None = None  # E - c_i + d_i (the end spans')
    stitch_clamp_x_m: tuple[float, float] | None = None  # the span's clamps: a, S - a
    messenger_sag_at_clamps_m: tuple[float, float] | None = None
    stitch_reactions_N: tuple[float, float] | None = None  # each stitch wire's two clamps
    stitch_sag_at_support_m: float | None = None  # stitch wire below its chord at support
    stitch_below_messenger_at_support_m: float | None = None  # messenger E minus stitch
    # compound catenary (catenary.auxiliary; catenary_fe/compound.py)
    auxiliary_sag_m: np.ndarray | None = None  # below its level H at each dropper (down +)
    hanger_x_m: np.ndarray | None = None
    hanger_load_N: np.ndarray | None = None
    hanger_length_m: np.ndarray | None = None
    messenger_sag_at_hangers_m: np.ndarray | None = None
    auxiliary_support_reaction_N: float | None = None


def contact_wire_presag(x_m: np.ndarray, presag_design_m: float) -> np.ndarray:
    """Parabolic presag d_i between the first and last droppers (d_1 = d_n = 0)."""
    x = np.asarray(x_m, dtype=float)
    s1 = x[-1] - x[0]
    if len(x) < 2 or s1 <= 0:
        return np.zeros_like(x)
    u = x - x[0]
    return 4.0 * presag_design_m * u * (s1 - u) / s1**2


def dropper_loads(x_m, span_m, w_c_N_m, T_c_N, presag_m, w_d_N) -> np.ndarray:
    """Load carried by each dropper: contact wire weight share, presag kinks, dropper weight.

    The contact wire between a support and the nearest dropper hangs from that dropper (the
    registration arm carries no weight in the design), hence the end terms.
    """
    x = np.asarray(x_m, dtype=float)
    d = np.asarray(presag_m, dtype=float)
    n = len(x)
    F = np.empty(n)
    if n == 1:
        return np.array([w_c_N_m * span_m + w_d_N])
    # Kink force of the tensioned wire at each dropper: T*(slope right - slope left).
    slope = T_c_N * np.diff(d) / np.diff(x)  # n-1 segment slopes (times T), d down-positive
    F[0] = w_c_N_m * ((x[1] - x[0]) / 2 + x[0]) + slope[0] + w_d_N
    F[1:-1] = w_c_N_m * (x[2:] - x[:-2]) / 2 - slope[:-1] + slope[1:] + w_d_N
    F[-1] = w_c_N_m * ((x[-1] - x[-2]) / 2 + (span_m - x[-1])) - slope[-1] + w_d_N
    return F


def messenger_sag(x_m, span_m, w_m_N_m, T_m_N, loads_N) -> tuple[np.ndarray, float]:
    """Sag c_i of the messenger at the droppers (supports at equal height) and reaction R_A."""
    x = np.asarray(x_m, dtype=float)
    F = np.asarray(loads_N, dtype=float)
    R_A = w_m_N_m * span_m / 2 + float(np.sum(F * (span_m - x) / span_m))
    # moment at x_i from the left: R_A x_i - sum_{k<i} F_k (x_i - x_k) - w x_i^2/2
    lever = np.clip(x[:, None] - x[None, :], 0.0, None)  # (i, k): x_i - x_k for k < i
    moment = R_A * x - lever @ F - w_m_N_m * x**2 / 2
    return moment / T_m_N, R_A


def string_sag(x_eval, x_loads, span_m, w_N_m, T_N, loads_N) -> tuple[np.ndarray, float]:
    """Sag (down +) at ``x_eval`` of a string of tension ``T_N`` between two points at equal
    height ``span_m`` apart, carrying its weight ``w_N_m`` and point loads ``loads_N`` at
    ``x_loads``: M(x)/T, M the bending moment of the simply supported beam with the same
    loads; and the reaction at x = 0 (N)."""
    x = np.asarray(x_eval, dtype=float)
    xl = np.asarray(x_loads, dtype=float)
    F = np.asarray(loads_N, dtype=float)
    R_A = w_N_m * span_m / 2 + float(np.sum(F * (span_m - xl) / span_m))
    lever = np.clip(x[:, None] - xl[None, :], 0.0, None)
    return (R_A * x - lever @ F - w_N_m * x**2 / 2) / T_N, R_A


def design_droppers(cat: CatenaryParams, span_m: float | None = None, dropper_x_m=None,
                    encumbrance_m: tuple[float, float] | None = None,
                    presag_design_m: float | None = None) -> DropperDesign:
    """Dropper loads, messenger sag and lengths from the design formulas (Eqs. 7-21 of
    docs/references/paper.md, section 2), for the nominal span of ``cat`` or, given, a span
    of ``span_m`` with droppers at ``dropper_x_m``, the encumbrance ``(E_A, E_B)`` at its
    two supports and the design presag ``presag_design_m`` (one span of a line given span by
    span, :func:`span_designs`).

    A span whose supports differ in height is the same design on its chord: the reference
    lines of both wires are straight from support to support, the sag c_i and presag d_i are
    measured from them (the small-slope wire equation is linear), so only the encumbrance at
    each dropper changes: ``l_i = E(x_i) - c_i + d_i``, E linear between the supports."""
    if span_m is None and dropper_x_m is None and encumbrance_m is None \
            and presag_design_m is None:
        # a stitched or compound line has identical spans (line.py refuses the combination)
        if cat.stitch is not None:
            return design_stitched(cat)
        if getattr(cat, "auxiliary", None) is not None:
            return design_compound(cat)
    g = cat.gravity_m_s2
    S = cat.span_m if span_m is None else float(span_m)
    x = np.asarray(cat.dropper_x_m if dropper_x_m is None else dropper_x_m, dtype=float)
    w_c = cat.contact_wire.mass_per_length_kg_m * g
    w_m = cat.messenger.mass_per_length_kg_m * g
    presag = cat.presag_design_m if presag_design_m is None else float(presag_design_m)
    d = contact_wire_presag(x, presag)
    # the contact-wire clamp hangs on the dropper (its load); the messenger clamp loads the
    # messenger at the dropper point but not the dropper
    w_clamp_c = cat.dropper_clamp_mass_contact_kg * g
    w_clamp_m = cat.dropper_clamp_mass_messenger_kg * g
    F = dropper_loads(x, S, w_c, cat.contact_wire.tension_N, d,
                      cat.dropper_weight_N + w_clamp_c)
    c, R_A = messenger_sag(x, S, w_m, cat.messenger.tension_N, F + w_clamp_m)
    if encumbrance_m is None or encumbrance_m[0] == encumbrance_m[1]:
        E = cat.encumbrance_m if encumbrance_m is None else encumbrance_m[0]
        length = E - c + d
    else:
        E = encumbrance_m[0]
        length = encumbrance_m[0] + (encumbrance_m[1] - encumbrance_m[0]) * x / S - c + d
    return DropperDesign(x_m=x, presag_m=d, load_N=F, messenger_sag_m=c, length_m=length,
                         reaction_A_N=R_A, encumbrance_m=E,
                         presag_design_m=presag)


def design_stitched(cat: CatenaryParams) -> DropperDesign:
    """The design of an inner span of a stitched catenary (catenary_fe/stitch.py): the
    contact wire's presag and dropper loads as in a simple span; the droppers within a
    stitch wire (less than a = L/2 from a support) hang from it. Each stitch wire is a string
    of tension T_s between its two clamps on the messenger, 2a apart, carrying its weight and
    its droppers' loads (with the clamp masses on it): its sag below the chord through the
    clamps is M(t)/T_s and its clamp reactions load the messenger at x = a and x = S - a. The
    messenger carries its weight, its own droppers and those two reactions (sag M(x)/T_m).
    The spans are identical, so the stitch wire over support B carries the droppers of this
    span beyond S - a and those of the next span before a (at t = x - (S - a) and x + a
    along it); its clamps sit at the messenger's height there. Lengths: messenger-hung
    ``E - c_i + d_i``; stitch-hung ``chord(t_i) - s(t_i) + d_i`` (heights from the contact
    wire's support level)."""
    g = cat.gravity_m_s2
    st = cat.stitch
    S, E = cat.span_m, cat.encumbrance_m
    a = st.length_m / 2
    x = np.asarray(cat.dropper_x_m, dtype=float)
    w_c = cat.contact_wire.mass_per_length_kg_m * g
    w_m = cat.messenger.mass_per_length_kg_m * g
    w_s = st.mass_per_length_kg_m * g
    d = contact_wire_presag(x, cat.presag_design_m)
    w_clamp_c = cat.dropper_clamp_mass_contact_kg * g
    w_clamp_m = cat.dropper_clamp_mass_messenger_kg * g  # on the wire the dropper hangs from
    F = dropper_loads(x, S, w_c, cat.contact_wire.tension_N, d, cat.dropper_weight_N + w_clamp_c)
    on = (x < a) | (x > S - a)
    # position of each stitch dropper along the stitch wire it hangs from (t in (0, 2a))
    t = np.where(x < a, x + a, x - (S - a))
    s_at, R_left = string_sag(t[on], t[on], 2 * a, w_s, st.tension_N, F[on] + w_clamp_m)
    R_right = w_s * 2 * a + float(np.sum(F[on] + w_clamp_m)) - R_left
    s_support = float(string_sag([a], t[on], 2 * a, w_s, st.tension_N, F[on] + w_clamp_m)[0][0])
    # messenger: its own droppers and the clamp reactions of the two stitch wires
    xl = np.concatenate([x[~on], [a, S - a]])
    Fl = np.concatenate([F[~on] + w_clamp_m, [R_right, R_left]])
    c, R_A = string_sag(x, xl, S, w_m, cat.messenger.tension_N, Fl)
    (c_a, c_b), _ = string_sag([a, S - a], xl, S, w_m, cat.messenger.tension_N, Fl)
    hung_m = E - c + d
    # stitch wire over support B: left clamp at this span's S - a, right at the next's a
    h_left, h_right = E - c_b, E - c_a
    chord = h_left + (h_right - h_left) * t / (2 * a)
    sag = np.full(len(x), np.nan)
    sag[on] = s_at
    length = np.where(on, chord - np.nan_to_num(sag) + d, hung_m)
    chord_support = h_left + (h_right - h_left) / 2
    return DropperDesign(x_m=x, presag_m=d, load_N=F, messenger_sag_m=c, length_m=length,
                         reaction_A_N=R_A, encumbrance_m=E, presag_design_m=cat.presag_design_m,
                         on_stitch=on, stitch_sag_m=sag, messenger_hung_length_m=hung_m,
                         stitch_clamp_x_m=(a, S - a),
                         messenger_sag_at_clamps_m=(float(c_a), float(c_b)),
                         stitch_reactions_N=(float(R_left), float(R_right)),
                         stitch_sag_at_support_m=s_support,
                         stitch_below_messenger_at_support_m=float(E - (chord_support
                                                                         - s_support)))


def stitched_line_lengths(cat: CatenaryParams) -> np.ndarray:
    """Design length of every dropper of a stitched line (span after span), the inner spans
    as :func:`design_stitched` and the two end spans with what they carry: there is no
    stitch wire at an anchor, so an end span's droppers within a = L/2 of the line's end
    hang from its messenger, which carries only one clamp reaction. Each span's messenger
    sag then follows from its own loads, and each stitch wire's chord from the messenger
    heights at its two clamps (the end spans' differ from the inner spans')."""
    g = cat.gravity_m_s2
    st = cat.stitch
    S, E, n = cat.span_m, cat.encumbrance_m, cat.n_spans
    a = st.length_m / 2
    inner = design_stitched(cat)
    x, d, F, on = inner.x_m, inner.presag_m, inner.load_N, inner.on_stitch
    w_m = cat.messenger.mass_per_length_kg_m * g
    w_clamp_m = cat.dropper_clamp_mass_messenger_kg * g
    R_left, R_right = inner.stitch_reactions_N
    sags, clamp_c = [], []
    for j in range(n):
        hung = ~on.copy()
        if j == 0:
            hung |= x < a
        if j == n - 1:
            hung |= x > S - a
        xl, Fl = list(x[hung]), list(F[hung] + w_clamp_m)
        if j >= 1:  # stitch wire over this span's first support: its right clamp at a
            xl.append(a)
            Fl.append(R_right)
        if j + 1 <= n - 1:  # over its last support: its left clamp at S - a
            xl.append(S - a)
            Fl.append(R_left)
        c, _ = string_sag(np.concatenate([x, [a, S - a]]), xl, S, w_m,
                          cat.messenger.tension_N, Fl)
        sags.append((c[:-2], hung))
        clamp_c.append((c[-2], c[-1]))
    out = np.empty((n, len(x)))
    t = np.where(x < a, x + a, x - (S - a))
    chord_t = t / (2 * a)
    s_at = np.nan_to_num(inner.stitch_sag_m)
    for j, (c, hung) in enumerate(sags):
        out[j] = E - c + d
        # droppers near support j (x < a) hang from the stitch wire over support j, those
        # near support j + 1 from the one over j + 1: clamps at span j-1's / j's S - a and
        # span j's / j+1's a
        for near, left_span in ((x < a, j - 1), (x > S - a, j)):
            sel = near & ~hung
            if not sel.any():
                continue
            h_left = E - clamp_c[left_span][1]
            h_right = E - clamp_c[left_span + 1][0]
            chord = h_left + (h_right - h_left) * chord_t[sel]
            out[j, sel] = chord - s_at[sel] + d[sel]
    return out.ravel()


def design_compound(cat: CatenaryParams) -> DropperDesign:
    """The design of a compound catenary's span (catenary_fe/compound.py). The contact
    wire's presag and dropper loads F_i as in a simple span, the droppers hanging from the
    auxiliary messenger. The auxiliary messenger is designed level at height H at its
    supports and hangers: between two of those points (the supports and ``hanger_x_m``) it
    is a string of tension T_a carrying its weight and the droppers' loads there, sagging
    s(x) = M/T_a below H, its end reactions passed to the hangers (and to the supports at
    the span's ends). The messenger carries its weight and the hangers' loads G_k (their own
    weight included): sag c = M/T_m. Lengths: hangers ``E - c(x_k) - H``, droppers
    ``H - s(x_i) + d_i``."""
    g = cat.gravity_m_s2
    aux = cat.auxiliary
    S, E, H = cat.span_m, cat.encumbrance_m, aux.height_m
    x = np.asarray(cat.dropper_x_m, dtype=float)
    xh = np.asarray(aux.hanger_x_m, dtype=float)
    w_c = cat.contact_wire.mass_per_length_kg_m * g
    w_m = cat.messenger.mass_per_length_kg_m * g
    w_a = aux.mass_per_length_kg_m * g
    d = contact_wire_presag(x, cat.presag_design_m)
    F = dropper_loads(x, S, w_c, cat.contact_wire.tension_N, d,
                      cat.dropper_weight_N + cat.dropper_clamp_mass_contact_kg * g)
    P = F + cat.dropper_clamp_mass_messenger_kg * g  # on the auxiliary messenger
    pts = np.concatenate([[0.0], xh, [S]])
    seg = np.clip(np.searchsorted(pts, x, side="left") - 1, 0, len(pts) - 2)
    sag = np.zeros(len(x))
    reac = np.zeros(len(pts))  # load each point (support, hanger, support) takes
    for j in range(len(pts) - 1):
        L = pts[j + 1] - pts[j]
        sel = seg == j
        t = x[sel] - pts[j]
        s_j, R0 = string_sag(t, t, L, w_a, aux.tension_N, P[sel])
        sag[sel] = s_j
        reac[j] += R0
        reac[j + 1] += w_a * L + float(np.sum(P[sel])) - R0
    G = reac[1:-1] + aux.hanger_weight_N
    c_h, R_A = string_sag(xh, xh, S, w_m, cat.messenger.tension_N, G)
    c, _ = string_sag(x, xh, S, w_m, cat.messenger.tension_N, G)
    return DropperDesign(x_m=x, presag_m=d, load_N=F, messenger_sag_m=c,
                         length_m=H - sag + d, reaction_A_N=R_A, encumbrance_m=E,
                         presag_design_m=cat.presag_design_m, auxiliary_sag_m=sag,
                         hanger_x_m=xh, hanger_load_N=G, hanger_length_m=E - c_h - H,
                         messenger_sag_at_hangers_m=c_h,
                         auxiliary_support_reaction_N=float(reac[0] + reac[-1]))


def stitched_span_designs(cat: CatenaryParams, chord_slope: bool = False
                          ) -> list[DropperDesign]:
    """The design of every span of a stitched line given span by span (``catenary.spans``
    with ``catenary.stitch``; level, one encumbrance E: catenary_fe/stitch.py checks it).

    Span j (length S_j, its own droppers and presag) is designed as :func:`design_stitched`
    designs an inner span, with what it really carries: its contact wire's presag and
    dropper loads F_i from its own length; the stitch wire over support k (k = 1..n-1, a
    string of tension T_s between its clamps at S_{k-1} - a in span k-1 and at a in span k,
    a = L/2) carries span k-1's droppers beyond S_{k-1} - a (at t = x - (S_{k-1} - a)) and
    span k's before a (at t = x + a), and its two clamp reactions load those two spans'
    messengers; span j's messenger carries its own droppers and the clamp reactions at a
    (from the stitch wire over its first support, none at the line's first) and at S_j - a
    (over its last, none at the line's last). Each stitch wire's chord runs between the
    messenger's heights at its two clamps. Lengths: messenger-hung ``E - c_i + d_i``,
    stitch-hung ``chord(t_i) - s(t_i) + d_i``. Equal spans give
    :func:`stitched_line_lengths` (the same formulas, summed in another order).

    Like :func:`stitched_line_lengths`, the rule takes a stitch wire's clamp reactions as
    those of a level string. Where its two clamps are at different heights (the messenger
    sags differently at a and at S - a of two different spans, or of an end span and an
    inner one), its tension moves ``T_s (h_r - h_l)/(2a)`` of its load from the lower clamp
    to the higher one. ``chord_slope=True`` includes that term (a fixed point: the clamps'
    heights follow the messenger's sag under the shifted reactions); docs/line.md gives
    what it changes."""
    g = cat.gravity_m_s2
    st = cat.stitch
    line = line_of(cat)
    n, E, a = line.n_spans, float(cat.encumbrance_m), st.length_m / 2
    w_c = cat.contact_wire.mass_per_length_kg_m * g
    w_m = cat.messenger.mass_per_length_kg_m * g
    w_s = st.mass_per_length_kg_m * g
    w_clamp_c = cat.dropper_clamp_mass_contact_kg * g
    w_clamp_m = cat.dropper_clamp_mass_messenger_kg * g
    S = [float(v) for v in line.span_length_m]
    X = [np.asarray(v, dtype=float) for v in line.dropper_x_m]
    D = [contact_wire_presag(X[j], float(line.presag_m[j])) for j in range(n)]
    F = [dropper_loads(X[j], S[j], w_c, cat.contact_wire.tension_N, D[j],
                       cat.dropper_weight_N + w_clamp_c) for j in range(n)]
    left = [(X[j] < a) if j >= 1 else np.zeros(len(X[j]), bool) for j in range(n)]
    right = [(X[j] > S[j] - a) if j <= n - 2 else np.zeros(len(X[j]), bool)
             for j in range(n)]
    # the stitch wire over each inner support k: its loads, sag, clamp reactions
    stitch = {}
    for k in range(1, n):
        tl = X[k - 1][right[k - 1]] - (S[k - 1] - a)
        tr = X[k][left[k]] + a
        t = np.concatenate([tl, tr])
        P = np.concatenate([F[k - 1][right[k - 1]], F[k][left[k]]]) + w_clamp_m
        sag, R_l = string_sag(np.concatenate([t, [a]]), t, 2 * a, w_s, st.tension_N, P)
        R_r = w_s * 2 * a + float(np.sum(P)) - R_l
        stitch[k] = (sag[:len(tl)], sag[len(tl):-1], float(sag[-1]), R_l, R_r)
    def messengers(shift):
        out_ = []
        for j in range(n):
            hung = ~(left[j] | right[j])
            xl, Fl = list(X[j][hung]), list(F[j][hung] + w_clamp_m)
            if j >= 1:  # the stitch wire over this span's first support: right clamp at a
                xl.append(a)
                Fl.append(stitch[j][4] + shift.get(j, 0.0))
            if j <= n - 2:  # over its last support: its left clamp at S_j - a
                xl.append(S[j] - a)
                Fl.append(stitch[j + 1][3] - shift.get(j + 1, 0.0))
            c, R_A = string_sag(np.concatenate([X[j], [a, S[j] - a]]), xl, S[j], w_m,
                                cat.messenger.tension_N, Fl)
            out_.append((c[:-2], float(c[-2]), float(c[-1]), R_A))
        return out_

    shift: dict = {}
    msg = messengers(shift)
    for _ in range(100 if chord_slope else 0):
        # the stitch wire's chord slope (h_r - h_l)/(2a) moves T_s * slope of its load
        # from the left clamp to the right one; the clamps' heights follow the messenger
        new = {k: st.tension_N * ((E - msg[k][1]) - (E - msg[k - 1][2])) / (2 * a)
               for k in range(1, n)}
        done = all(abs(new[k] - shift.get(k, 0.0)) < 1e-9 for k in new)
        shift = new
        msg = messengers(shift)
        if done:
            break
    out = []
    for j in range(n):
        c, c_a, c_b, R_A = msg[j]
        length = E - c + D[j]
        sag = np.full(len(X[j]), np.nan)
        for sel, k, part, t in ((left[j], j, 1, X[j] + a), (right[j], j + 1, 0,
                                                              X[j] - (S[j] - a))):
            if not sel.any():
                continue
            h_l, h_r = E - msg[k - 1][2], E - msg[k][1]  # the messenger at the two clamps
            chord = h_l + (h_r - h_l) * t[sel] / (2 * a)
            sag[sel] = stitch[k][part]
            length[sel] = chord - sag[sel] + D[j][sel]
        nxt = stitch.get(j + 1)
        if nxt is None:
            s_sup = R = below = float("nan")
            R = (R, R)
        else:
            s_sup, R = nxt[2], (nxt[3], nxt[4])
            h_l, h_r = E - c_b, E - msg[j + 1][1]
            below = float(E - ((h_l + h_r) / 2 - s_sup))
        out.append(DropperDesign(
            x_m=X[j], presag_m=D[j], load_N=F[j], messenger_sag_m=c, length_m=length,
            reaction_A_N=R_A, encumbrance_m=E, presag_design_m=float(line.presag_m[j]),
            on_stitch=left[j] | right[j], stitch_sag_m=sag, messenger_hung_length_m=E - c
            + D[j], stitch_clamp_x_m=(a, S[j] - a), messenger_sag_at_clamps_m=(c_a, c_b),
            stitch_reactions_N=(float(R[0]), float(R[1])), stitch_sag_at_support_m=s_sup,
            stitch_below_messenger_at_support_m=below))
    return out


def span_designs(cat: CatenaryParams) -> list[DropperDesign]:
    """The design of every span of the line, in order (one per span; identical spans share
    one design, computed once). Without ``catenary.spans``: the nominal design n_spans
    times. A stitched line given span by span: :func:`stitched_span_designs` (each span
    designed with its neighbours' stitch wires)."""
    if not cat.spans:
        return [design_droppers(cat)] * cat.n_spans
    if getattr(cat, "stitch", None) is not None:
        return stitched_span_designs(cat)
    line = line_of(cat)
    cache: dict[tuple, DropperDesign] = {}
    out = []
    for k in range(line.n_spans):
        key = (float(line.span_length_m[k]), line.dropper_x_m[k],
               float(line.encumbrance_m[k]), float(line.encumbrance_m[k + 1]),
               float(line.presag_m[k]))
        if key not in cache:
            cache[key] = design_droppers(cat, key[0], key[1], (key[2], key[3]), key[4])
        out.append(cache[key])
    return out
