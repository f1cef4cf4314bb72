"""Extra wires over node ranges (catenary_fe/dofmap.py) and stitch wires on them
(catenary_fe/stitch.py, design.design_stitched)."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from catenary_fe.design import design_droppers, string_sag
from catenary_fe.dofmap import DofMap, ExtraWire
from catenary_fe.elasticity import elasticity, positions_in_spans, span_summary
from catenary_fe.errors import InputError
from catenary_fe.mesh import W_C, W_M
from catenary_fe.model import assemble_tensioned_beam, build_model
from catenary_fe.params import AuxiliaryParams, CatenaryParams, StitchParams, WireParams
from catenary_fe.static import solve_static
from orchestrator.scenario import load_scenario
from orchestrator.scenario.overrides import apply_overrides

E_M = 1.8


def _line(stitch: bool = True, bending: float = 0.0, **kw) -> CatenaryParams:
    """A 4-span Re 250-like line at 0.25 m elements (fast): 65 m spans, 18 m stitch wires."""
    st = StitchParams(tension_N=2800.0, mass_per_length_kg_m=0.31, area_mm2=34.4,
                      youngs_modulus_GPa=110.0, bending_stiffness_N_m2=bending,
                      length_m=18.0) if stitch else None
    args = dict(span_m=65.0, n_spans=4, encumbrance_m=E_M, element_length_m=0.25,
                dropper_x_m=(2.5, 7.0, 14.25, 21.5, 28.75, 36.25, 43.5, 50.75, 58.0, 62.5),
                messenger=WireParams(tension_N=15000.0, mass_per_length_kg_m=0.605,
                                     area_mm2=65.49, youngs_modulus_GPa=110.0),
                contact_wire=WireParams(tension_N=15000.0, mass_per_length_kg_m=1.07,
                                        area_mm2=120.0, youngs_modulus_GPa=120.0),
                dropper_weight_N=1.0595, stitch=st)
    args.update(kw)
    return CatenaryParams(**args)


# ---------------------------------------------------------------------------- DOF map
def test_dofmap_numbers_every_dof_once_and_uniform_map_is_node_times_four():
    m = DofMap(12, (ExtraWire("a", 2, 6), ExtraWire("b", 5, 9)))
    idx = [m.dof(np.arange(12), w) for w in range(4)]
    for k in range(2):
        nodes = m.extra[k].nodes
        idx += [m.extra_dof(k, nodes, 0), m.extra_dof(k, nodes, 1)]
    idx = np.concatenate(idx)
    assert sorted(idx.tolist()) == list(range(m.n_dof))  # a permutation: none lost or shared
    assert m.n_dof == 12 * 4 + 2 * 5 + 2 * 5
    # node order: every DOF of node j comes before every DOF of node j+1
    assert np.array_equal(m.node_of(m.extra_dof(1, 5, 1)), 5)
    assert m.extra_dof(1, 5) == m.extra_dof(0, 5) + 2  # wires in list order at a node
    u = DofMap(7)
    assert np.array_equal(u.dof(np.arange(7), W_C), np.arange(7) * 4 + W_C)
    assert u.n_dof == 28 and u.half_bandwidth() == 5
    # two wires overlap on nodes 5, 6: 8 DOFs there, an element couples 9 apart
    assert m.half_bandwidth() == 9
    with pytest.raises(ValueError):
        m.extra_dof(0, 7)


def test_bandwidth_from_the_map_bounds_the_assembled_matrices():
    model = build_model(_line())
    assert model.mesh.has_extra_wires
    u = model.half_bandwidth
    assert u == 7  # 6 DOFs at a stitched node: element w(j) .. theta(j+1) is 7 apart
    for A in (model.K, model.K_wires, model.M):
        coo = A.tocoo()
        assert int(np.max(np.abs(coo.row - coo.col))) == u


def test_paper_line_keeps_its_numbering_and_assembly():
    """No extra wire: DOF node*4 + which, half-bandwidth 5, and each wire's matrices the ones
    assemble_tensioned_beam gives on that numbering (the assembly before the DOF map)."""
    cat = load_scenario("builtin:paper").catenary
    model = build_model(cat)
    mesh = model.mesh
    assert mesh.dofmap is None and model.half_bandwidth == 5
    assert np.array_equal(mesh.dof(np.arange(mesh.n_nodes), W_C), np.arange(mesh.n_nodes) * 4 + 2)
    K_ref = None
    for wire, off in ((cat.messenger, W_M), (cat.contact_wire, W_C)):
        Kw, _, _ = assemble_tensioned_beam(mesh.n_elements, cat.element_length_m,
                                           wire.bending_stiffness, wire.tension_N,
                                           wire.mass_per_length_kg_m, offset=off,
                                           dof_per_node=4)
        K_ref = Kw if K_ref is None else K_ref + Kw
    rest = (model.K_wires - K_ref).tocoo()  # the support and anchor springs: diagonal
    rest.eliminate_zeros()
    assert np.all(rest.row == rest.col)
    assert set(rest.row) == set(np.concatenate([mesh.dof(mesh.support_nodes, W_M),
                                                mesh.dof(mesh.support_nodes, W_C)]).tolist())


# ---------------------------------------------------------------------------- statics
def test_stitch_wire_static_shape_is_the_string_with_its_dropper_loads():
    """Static shape of a stitched span: the stitch wire between its clamps, below the chord
    through them, is M(t)/T_s (a string under its weight and point loads), the point loads
    being the FE's own dropper tensions plus the half dropper weight the model puts on the
    wire. Bending made negligible (EI = 1e-6) so the string is the exact answer."""
    cat = _line(bending=1e-6)
    model = build_model(cat)
    st = solve_static(model)
    mesh, dm_ = model.mesh, model.mesh.dofmap
    k = 1  # the stitch wire over support 2 (the middle of the 4-span line)
    w = dm_.extra[k]
    nodes = w.nodes
    y = E_M + st.u[dm_.extra_dof(k, nodes)]
    t = (nodes - nodes[0]) * cat.element_length_m
    chord = y[0] + (y[-1] - y[0]) * t / t[-1]
    on = np.flatnonzero(mesh.dropper_wire == k)
    assert len(on) == 4  # 2.5 and 7 m either side of the support
    t_d = (mesh.dropper_nodes[on] - nodes[0]) * cat.element_length_m
    P = st.dropper_force_N[on] + cat.dropper_weight_N / 2
    g = cat.gravity_m_s2
    sag, R = string_sag(t, t_d, t[-1], cat.stitch.mass_per_length_kg_m * g,
                        cat.stitch.tension_N, P)
    # Away from the droppers the string is exact (measured 5e-8 m). At a dropper the C1
    # Hermite elements cannot kink: they round the kink over an element, an error that
    # scales with h (3.3e-4 m at 0.25 m, 6.6e-5 m at 0.05 m): bounded by F h / (10 T_s).
    dist = np.min(np.abs(t[:, None] - t_d[None, :]), axis=1)
    err = np.abs(chord - y - sag)
    assert np.max(err[dist > 1.01]) < 1e-6
    at = np.flatnonzero(dist < 1e-9)
    assert np.all(err[at] < P * cat.element_length_m / (10 * cat.stitch.tension_N))
    assert np.max(sag) > 0.2  # ~207 mm at the support: the comparison is not of zeros
    # the clamps: the stitch wire's ends follow the messenger to R/k (~1.4e-5 m)
    for node in (w.first_node, w.last_node):
        gap = st.u[dm_.extra_dof(k, node)] - st.u[mesh.dof(node, W_M)]
        assert abs(gap) < 2 * R / cat.stitch.clamp_stiffness_N_m
        assert abs(gap) > 0  # a link, not a shared DOF


def test_stitch_design_by_hand_and_the_fe_contact_wire_level():
    """The design's stitch sag at the support by hand: loads F1 (2.5 m) and F2 (7 m) either
    side, reaction R = F1 + F2 + w_s a, M(a) = R a - F2 (a - 2) - F1 (a - 6.5) - w_s a^2/2;
    the messenger carries R at each clamp. Then the FE with those lengths keeps the contact
    wire level at every dropper of the line, end spans included, to the order of the
    droppers' stretch F/k_d (<= 1.6 mm; the simple line is at 0.4-1.0 mm); leaving the
    clamp reactions off the messenger's design would leave ~47 mm, designing the end spans
    as inner ones 19 mm."""
    cat = _line()
    d = design_droppers(cat)
    F1, F2 = d.load_N[0], d.load_N[1]
    w_s = cat.stitch.mass_per_length_kg_m * cat.gravity_m_s2
    a = 9.0
    R = F1 + F2 + w_s * a
    M = R * a - F2 * (a - 2.0) - F1 * (a - 6.5) - w_s * a * a / 2
    assert d.stitch_sag_at_support_m == pytest.approx(M / cat.stitch.tension_N, rel=1e-12)
    assert d.stitch_reactions_N[0] == pytest.approx(R, rel=1e-12)
    assert list(d.on_stitch) == [True, True] + [False] * 6 + [True, True]
    model = build_model(cat)
    st = solve_static(model)
    mesh = model.mesh
    z = st.u[mesh.dof(mesh.dropper_nodes, W_C)]
    assert np.max(np.abs(z)) < np.max(d.load_N) / cat.dropper_stiffness_N_m
    assert np.all(st.active)


def test_end_spans_hang_from_the_messenger_at_the_anchors():
    cat = _line()
    mesh = build_model(cat).mesh
    assert len(mesh.dofmap.extra) == cat.n_spans - 1  # no stitch wire at the two ends
    wire = mesh.dropper_wire
    assert list(wire[:2]) == [-1, -1] and list(wire[-2:]) == [-1, -1]
    assert list(wire[8:12]) == [0, 0, 0, 0]


# ---------------------------------------------------------------------------- elasticity
def test_stitched_line_is_markedly_more_uniform():
    """The figure a designer compares first: with the stitch wires the
    span's non-uniformity drops (the support, stiff on the simple line, is softened by
    the stitch wire's T_s/a against the wires' tension), its mid-span value barely moves."""
    out = {}
    for stitch in (False, True):
        model = build_model(_line(stitch=stitch))
        st = solve_static(model)
        nodes = positions_in_spans(model, [2], 0.25)
        r = elasticity(model, nodes, 1.0, st)
        out[stitch] = span_summary(r, 2, 65.0)
    simple, stitched = out[False], out[True]
    assert stitched["non_uniformity"] < 0.5 * simple["non_uniformity"]
    assert stitched["e_min_mm_N"] > 2 * simple["e_min_mm_N"]
    assert stitched["e_max_mm_N"] == pytest.approx(simple["e_max_mm_N"], rel=0.15)


# ---------------------------------------------------------------------------- inputs
def test_stitched_scenario_and_its_bad_inputs(tmp_path):
    sc = load_scenario("scenarios/stitched.toml")
    assert sc.catenary.stitch.length_m == 18.0 and sc.catenary.stitch.tension_N == 2800.0
    with pytest.raises(InputError, match="catenary.stitch.length_m"):
        apply_overrides(sc, {"catenary.stitch.length_m": 18.07})
    with pytest.raises(InputError, match="catenary.dropper_x_m.*clamp"):
        apply_overrides(sc, {"catenary.stitch.length_m": 5.0})
    with pytest.raises(InputError, match="catenary.stitch.tension_N"):
        apply_overrides(sc, {"catenary.stitch.tension_N": -1.0})
    bad = tmp_path / "bad.toml"
    bad.write_text("[catenary.stitch]\nlength_m = 18.0\n")
    with pytest.raises(InputError, match="catenary.stitch.tension_N: required"):
        load_scenario(bad)


def test_cli_droppers_prints_the_stitched_design(capsys):
    from orchestrator.cli import main

    assert main(["droppers", "scenarios/stitched.toml", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    st = r["stitch"]
    assert st["hung_from_stitch"][:3] == [True, True, False]
    assert st["clamp_x_m"] == [9.0, 56.0]
    assert st["stitch_sag_m"][2] is None and st["stitch_sag_m"][0] > 0
    assert main(["droppers", "scenarios/stitched.toml"]) == 0
    assert "stitch wires: clamps at 9 and 56 m" in capsys.readouterr().out


# ---------------------------------------------------------------------------- compound
def _compound(**kw) -> CatenaryParams:
    """The paper's wires at 0.25 m elements with an auxiliary messenger 0.3 m above the
    contact wire, hangers every 10 m, droppers every 5 m (illustrative, not a real line)."""
    cat = load_scenario("builtin:paper").catenary
    aux = AuxiliaryParams(tension_N=10000.0, mass_per_length_kg_m=0.8, area_mm2=90.0,
                          youngs_modulus_GPa=110.0, height_m=0.3,
                          hanger_x_m=(5.0, 15.0, 25.0, 35.0, 45.0))
    args = dict(element_length_m=0.25, n_spans=5, auxiliary=aux,
                dropper_x_m=tuple(2.5 + 5.0 * i for i in range(10)))
    args.update(kw)
    return replace(cat, **args)


def test_compound_design_by_hand():
    """The auxiliary messenger is level at its supports and hangers: each piece between two
    of them a simply supported string. Hanger at 15 m: half of the droppers at 12.5 and 17.5
    m... precisely, from [5, 15] (droppers 7.5, 12.5) and [15, 25] (17.5, 22.5), each
    symmetric: (P_7.5 + P_12.5)/2 + (P_17.5 + P_22.5)/2 + 10 w_a; the sag at 7.5 m:
    (R0 * 2.5 - w_a 2.5^2/2)/T_a with R0 = (P_7.5 + P_12.5)/2 + 5 w_a."""
    cat = _compound()
    d = design_droppers(cat)
    P = d.load_N  # no clamp masses here
    w_a = cat.auxiliary.mass_per_length_kg_m * cat.gravity_m_s2
    G15 = (P[1] + P[2]) / 2 + (P[3] + P[4]) / 2 + 10 * w_a
    assert d.hanger_load_N[1] == pytest.approx(G15, rel=1e-12)
    R0 = (P[1] + P[2]) / 2 + 5 * w_a
    assert d.auxiliary_sag_m[1] == pytest.approx((R0 * 2.5 - w_a * 2.5**2 / 2)
                                                 / cat.auxiliary.tension_N, rel=1e-12)
    E, H = cat.encumbrance_m, cat.auxiliary.height_m
    np.testing.assert_allclose(d.hanger_length_m, E - d.messenger_sag_at_hangers_m - H)
    np.testing.assert_allclose(d.length_m, H - d.auxiliary_sag_m + d.presag_m)
    # every load goes somewhere: hangers + both half supports = droppers + aux weight
    total = np.sum(P) + w_a * cat.span_m
    assert np.sum(d.hanger_load_N) + d.auxiliary_support_reaction_N == pytest.approx(total)


def test_compound_fe_statics_follow_the_design():
    """With the design's lengths the FE hangers carry the design's hanger loads (0.3 %) and
    the contact wire sits at its design presag to the droppers' stretch F/k_d (<= 2.9 mm;
    measured 1.1 mm). Not tighter: the auxiliary messenger is held stiffly at the supports
    and hung at the hangers, so a height mismatch delta between the two moves T_a delta / 5 m
    (2 N per mm) between them: with 'stretch' lengths the hangers sit 1.4 mm high (the FE
    messenger sags ~2 mm less than the string design, as on the simple line) and the outer
    hangers carry 2 % more."""
    cat = _compound()
    model = build_model(cat)
    assert model.half_bandwidth == 7 and len(model.mesh.dofmap.extra) == 1
    st = solve_static(model)
    assert np.all(st.active)
    d = design_droppers(cat)
    G = model.hanger_force(st.u).reshape(cat.n_spans, -1)[2]  # the middle span
    np.testing.assert_allclose(G, d.hanger_load_N, rtol=5e-3)
    assert np.max(np.abs(G - d.hanger_load_N)) > 0  # computed, not copied
    mesh = model.mesh
    mid = np.flatnonzero(mesh.dropper_span == 2)
    z = st.u[mesh.dof(mesh.dropper_nodes[mid], W_C)]
    assert np.max(np.abs(z + d.presag_m)) < np.max(d.load_N) / cat.dropper_stiffness_N_m
    assert np.max(d.presag_m) > 0.02  # the presag is there to follow


def test_compound_inputs_refused_with_their_keys(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text('extends = "paper"\n[catenary.auxiliary]\ntension_N = 1e4\n'
                 'mass_per_length_kg_m = 0.8\narea_mm2 = 90.0\nyoungs_modulus_GPa = 110.0\n'
                 'height_m = 0.3\nhanger_x_m = [5.0, 15.0, 25.0, 35.0, 45.0]\n')
    sc = load_scenario(f)
    with pytest.raises(InputError, match="catenary.auxiliary.height_m.*less than"):
        apply_overrides(sc, {"catenary.auxiliary.height_m": 1.5})
    with pytest.raises(InputError, match="no node at the hangers at \\[5.02\\]"):
        apply_overrides(sc, {"catenary.auxiliary.hanger_x_m": [5.02, 15.0]})
    with pytest.raises(InputError, match="catenary.auxiliary.hanger_x_m.*must increase strictly"):
        apply_overrides(sc, {"catenary.auxiliary.hanger_x_m": [15.0, 5.0]})
    with pytest.raises(InputError, match="not both"):
        apply_overrides(sc, {"catenary.stitch": {"length_m": 9.0, "tension_N": 2800.0,
                                                 "mass_per_length_kg_m": 0.31,
                                                 "bending_stiffness_N_m2": 0.01}})


# ------------------------------------------------------- stitch wires on a line span by span
SHORT_X = (2.5, 7.0, 13.0, 19.0, 25.0, 31.0, 37.0, 43.0, 47.5)


def _uneven(**kw) -> CatenaryParams:
    """_line()'s wires in 5 spans: 65, 65, a 50 m span with its own droppers, 65, 65 m."""
    from catenary_fe.params import SpanRange

    spans = (SpanRange(count=2), SpanRange(length_m=50.0, dropper_x_m=SHORT_X, **kw),
             SpanRange(count=2))
    return _line(n_spans=5, spans=spans)


@pytest.mark.parametrize("mode", ["none", "stretch"])
def test_equal_spans_as_a_list_are_the_stitched_line(mode):
    """[[catenary.spans]] describing the stitched line's 4 equal spans: the same model
    (matrices, every dropper's length and wire) and static state, to round-off."""
    from catenary_fe.params import SpanRange
    from catenary_fe.static import static_catenary

    flat = replace(_line(), dropper_length_correction=mode)
    lst = replace(flat, spans=(SpanRange(count=4),))
    ma, sa, _ = static_catenary(flat)
    mb, sb, _ = static_catenary(lst)
    assert mb.mesh.has_extra_wires and len(mb.mesh.dofmap.extra) == 3
    assert np.array_equal(ma.dropper_m_dof, mb.dropper_m_dof)
    assert ma.half_bandwidth == mb.half_bandwidth == 7
    np.testing.assert_allclose(mb.dropper_length_m, ma.dropper_length_m, rtol=0, atol=1e-12)
    assert abs(ma.K - mb.K).max() < 1e-9 * abs(ma.K).max()
    assert abs(ma.M - mb.M).max() < 1e-12 * abs(ma.M).max()
    np.testing.assert_allclose(sb.u, sa.u, rtol=0, atol=1e-12)
    assert np.max(np.abs(sa.u)) > 0.1  # the comparison is not of zeros


def test_stitch_wires_on_uneven_spans_by_hand():
    """The stitch wire over the support between the second 65 m span and the 50 m span
    carries the 65 m span's droppers at 58 and 62.5 m (t = 2, 6.5 m along it) and the 50 m
    span's at 2.5 and 7 m (t = 11.5, 16 m): its left clamp reaction is that of a string of
    18 m, w_s a + sum P (18 - t)/18. Each span's droppers within 9 m of an inner support
    hang from a stitch wire (none at the line's two ends)."""
    from catenary_fe.design import span_designs

    cat = _uneven()
    ds = span_designs(cat)
    g = cat.gravity_m_s2
    w_s = cat.stitch.mass_per_length_kg_m * g
    P = np.array([ds[1].load_N[-2], ds[1].load_N[-1], ds[2].load_N[0], ds[2].load_N[1]])
    P = P + cat.dropper_clamp_mass_messenger_kg * g
    t = np.array([2.0, 6.5, 11.5, 16.0])
    R_l = w_s * 9.0 + float(np.sum(P * (18.0 - t) / 18.0))
    assert ds[1].stitch_reactions_N[0] == pytest.approx(R_l, rel=1e-12)
    assert ds[1].stitch_reactions_N[1] == pytest.approx(w_s * 18 + P.sum() - R_l, rel=1e-12)
    assert list(ds[2].on_stitch) == [True, True] + [False] * 5 + [True, True]
    assert list(ds[0].on_stitch) == [False] * 8 + [True, True]  # the anchor side: messenger
    assert list(ds[4].on_stitch) == [True, True] + [False] * 8
    # the 50 m span's own loads: its contact wire from its length (not the 65 m design)
    assert np.sum(ds[2].load_N) < 0.85 * np.sum(ds[1].load_N)
    mesh = build_model(cat).mesh
    assert len(mesh.dofmap.extra) == 4
    assert int(np.sum(mesh.dropper_wire >= 0)) == sum(int(d.on_stitch.sum()) for d in ds)


def test_stitch_wires_on_uneven_spans_keep_the_contact_wire_level():
    """The FE with each span's design lengths keeps the level contact wire at every dropper
    within the droppers' stretch max F/k_d (1.6 mm), as on equal spans (the test above on
    _line()), once the design takes the stitch wires' chord slope (chord_slope=True): the
    clamps of the stitch wires beside the 50 m span differ in height by centimetres, and
    the level-string reactions of the default rule leave 3 mm there."""
    from catenary_fe.design import span_designs, stitched_span_designs

    cat = _uneven()
    bound = max(np.max(d.load_N) for d in span_designs(cat)) / cat.dropper_stiffness_N_m
    z = {}
    for slope in (False, True):
        lengths = np.concatenate([d.length_m for d in stitched_span_designs(cat, slope)])
        model = build_model(cat, lengths)
        st = solve_static(model)
        assert np.all(st.active)
        z[slope] = st.u[model.mesh.dof(model.mesh.dropper_nodes, W_C)]
    assert np.max(np.abs(z[True])) < bound
    assert np.max(np.abs(z[False])) > bound  # the term matters on this line


def test_stitch_on_a_span_list_refuses_what_it_does_not_model():
    from catenary_fe.mesh import check_geometry

    assert check_geometry(_uneven()) == []
    p = check_geometry(_uneven(contact_height_m=-0.01))  # within the gradient limits
    assert p == [m for m in p if "catenary.spans[2].contact_height_m: span 3 "
                 "(catenary.spans[2])" in m and "level" in m] and len(p) == 1
    p = check_geometry(_uneven(encumbrance_m=1.5))
    assert p and p[0].startswith("catenary.spans[2].encumbrance_m")
    p = check_geometry(_line(n_spans=5, stitch=True, spans=_uneven().spans[:1] + (
        replace(_uneven().spans[1], length_m=16.0, dropper_x_m=(4.0, 12.0)),)))
    assert any("catenary.spans[2].length_m: span 3" in m and "longer than" in m for m in p)
    p = check_geometry(replace(_uneven(), spans=_uneven().spans[:1] + (
        replace(_uneven().spans[1], dropper_x_m=(2.5, 9.0, 25.0, 47.5)),)
        + _uneven().spans[2:]))
    assert any(m.startswith("catenary.spans[2].dropper_x_m: span 3") and "clamp" in m
               for m in p)


def test_cli_droppers_on_a_stitched_span_list(capsys):
    from orchestrator.cli import main

    assert main(["droppers", "scenarios/stitched.toml", "--json", "--set",
                 "catenary.n_spans=5", "--set", "simulation.eval_first_span=2", "--set",
                 "simulation.eval_last_span=4", "--set",
                 "catenary.spans=[{count=2},{length_m=50.0,dropper_x_m=[2.5,7.0,13.0,19.0,"
                 "25.0,31.0,37.0,43.0,47.5]},{count=2}]"]) == 0
    r = json.loads(capsys.readouterr().out)
    sp = r["spans"]
    assert [s["length_m"] for s in sp] == [65.0, 65.0, 50.0, 65.0, 65.0]
    assert sp[2]["stitch"]["hung_from_stitch"] == [True, True] + [False] * 5 + [True, True]
    assert sp[4]["stitch"]["clamp_reactions_N"] == [None, None]  # no stitch wire at the end
