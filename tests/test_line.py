"""A line as a list of spans ([[catenary.spans]]) and height changes."""

import copy
import tomllib
from dataclasses import replace

import numpy as np
import pytest
from support.paths import ROOT

from catenary_fe.design import design_droppers
from catenary_fe.dynamic import Stepper
from catenary_fe.errors import InputError
from catenary_fe.line import line_of, reference_heights, support_kink_loads
from catenary_fe.mesh import W_C, build_mesh
from catenary_fe.model import build_model
from catenary_fe.static import static_catenary
from orchestrator.coupling import prepare, run_monolithic
from orchestrator.scenario import load_scenario
from orchestrator.scenario.load import parse_scenario

BRIDGE = ROOT / "scenarios" / "bridge.toml"


def bridge_data() -> dict:
    return tomllib.loads(BRIDGE.read_text())


def parse(data: dict):
    return parse_scenario(data, str(BRIDGE))


def problems(data: dict) -> list[str]:
    with pytest.raises(InputError) as exc:
        parse(data)
    return exc.value.problems


def quick(sc, last_span, h=0.25):
    sc = sc.with_overrides(element_length_m=h)
    return replace(sc, simulation=replace(sc.simulation, eval_last_span=last_span),
                   output=replace(sc.output, plots=False))


# ----------------------------------------------------------------------- the span list

def test_one_range_equal_to_today_is_todays_line(paper_scenario):
    """[[catenary.spans]] with one range of today's spans builds today's model exactly and
    runs today's run to round-off."""
    today = quick(paper_scenario, 4)
    ranged = replace(today, catenary=replace(today.catenary, spans=(
        replace(_one_range(), count=today.catenary.n_spans),)))
    assert ranged.catenary.n_spans == today.catenary.n_spans
    assert ranged.catenary.length_m == today.catenary.length_m
    a, b = build_model(today.catenary), build_model(ranged.catenary)
    assert (a.K != b.K).nnz == 0 and (a.M != b.M).nnz == 0
    assert np.array_equal(a.f_gravity, b.f_gravity)
    assert np.array_equal(a.dropper_length_m, b.dropper_length_m)
    for k in ("dropper_nodes", "dropper_span", "dropper_in_span", "support_nodes"):
        assert np.array_equal(getattr(a.mesh, k), getattr(b.mesh, k)), k
    assert b.dropper_gap_m is None and b.contact_reference_m is None  # level: today's sums
    ra, rb = run_monolithic(prepare(today)), run_monolithic(prepare(ranged))
    assert ra.columns == rb.columns
    np.testing.assert_allclose(rb.data, ra.data, rtol=1e-12, atol=1e-12)


def _one_range():
    from catenary_fe.params import SpanRange

    return SpanRange()


def test_n_spans_must_equal_the_count():
    d = bridge_data()
    d["catenary"]["n_spans"] = 12
    p = problems(d)
    assert any("catenary.n_spans: 12, but catenary.spans describe 14 spans" in m for m in p), p
    del d["catenary"]["n_spans"]
    # left out, the paper's n_spans = 10 comes through extends: a mismatch too, named
    p = problems(d)
    assert any("catenary.n_spans: 10, but catenary.spans describe 14" in m for m in p), p


def test_element_length_must_divide_every_span_named():
    d = bridge_data()
    d["catenary"]["spans"][4]["length_m"] = 40.03
    p = problems(d)
    assert any(m.endswith("catenary.spans[5].length_m: span 7 (catenary.spans[5]): "
                          "catenary.element_length_m 0.05 m does not divide the span 40.03 m "
                          "into whole elements") for m in p), p
    d = bridge_data()
    d["catenary"]["spans"][4]["dropper_x_m"] = [4.5, 10.02, 15.5]
    p = problems(d)
    assert any("catenary.spans[5].dropper_x_m: span 7" in m and "[10.02]" in m for m in p), p
    d = bridge_data()
    d["catenary"]["spans"][4]["dropper_x_m"] = [4.5, 41.0]
    p = problems(d)
    assert any("catenary.spans[5].dropper_x_m: span 7" in m and "inside the span (0, 40)" in m
               for m in p), p


def test_uneven_spans_design_per_span_matches_the_span_alone():
    """Each span's droppers are the design formulas of that span alone: the bridge span
    (40 m, its droppers, 1.1 m system height, 20 mm presag) as a line of its own, and the
    span whose system height falls from 1.4 m to 1.1 m as the level span's design with the
    encumbrance taken at each dropper, l_i = E(x_i) - c_i + d_i."""
    sc = load_scenario(BRIDGE)
    cat = sc.catenary
    model = build_model(cat)
    mesh = model.mesh
    alone = replace(cat, spans=(), span_m=40.0, dropper_x_m=(4.5, 10.0, 15.5, 20.0, 24.5, 30.0,
                                                             35.5),
                    encumbrance_m=1.1, presag_design_m=0.02)
    in_line = model.dropper_length_m[mesh.dropper_span == 6]
    np.testing.assert_array_equal(in_line, design_droppers(alone).length_m)
    level = design_droppers(replace(cat, spans=()))  # span 6 (0-based 5): 1.4 m -> 1.1 m
    x = np.asarray(cat.dropper_x_m)
    np.testing.assert_allclose(model.dropper_length_m[mesh.dropper_span == 5],
                               level.length_m - 0.3 * x / 50.0, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(model.dropper_length_m[mesh.dropper_span == 0], level.length_m)
    # the mesh: a support node at every cumulative length, each dropper from its support
    x_sup = mesh.support_nodes * mesh.element_length_m
    np.testing.assert_allclose(x_sup, [0, 50, 100, 150, 200, 250, 300, 340, 390, 440, 490, 540,
                                       590, 640, 690], atol=1e-9)
    xd = mesh.dropper_nodes * mesh.element_length_m
    np.testing.assert_allclose(xd[mesh.dropper_span == 6] - 300.0, alone.dropper_x_m, atol=1e-9)
    assert np.bincount(mesh.dropper_span).tolist() == [8] * 6 + [7] + [8] * 7
    assert np.all(np.diff(mesh.dropper_in_span[mesh.dropper_span == 6]) == 1)


# ----------------------------------------------------------------------- heights

def test_gradient_beyond_the_limit_is_refused_naming_the_span():
    d = bridge_data()
    d["catenary"]["spans"][2]["contact_height_m"] = -0.085  # span 5: -0.085 -> -0.125
    p = problems(d)
    # span 4 falls 60 mm over 50 m: 1/833 > 1/1000
    assert any("catenary.spans: span 4 (catenary.spans[2]): contact wire gradient -0.001200"
               in m and "exceeds catenary.gradient_max 0.001" in m for m in p), p
    # and its change from span 3 (-1/2000) is -0.0007, more than 1/2000
    assert any("span 4 (catenary.spans[2]): the contact wire gradient changes by -0.000700"
               in m for m in p), p
    d["catenary"]["gradient_max"] = 0.002  # a slower line's limit: the gradient passes
    d["catenary"]["gradient_change_max"] = 0.001
    assert parse(d).catenary.gradient_max == 0.002


def test_change_of_gradient_alone_is_refused_naming_the_span():
    d = bridge_data()
    # span 3 falls straight at 1/1000 from level spans 1-2: gradient allowed, change not
    d["catenary"]["spans"][1]["contact_height_m"] = -0.05
    p = problems(d)
    assert not any("exceeds catenary.gradient_max" in m for m in p), p
    assert any("span 3 (catenary.spans[1]): the contact wire gradient changes by -0.001000" in m
               and "catenary.gradient_change_max 0.0005" in m for m in p), p


def test_height_change_static_shape_follows_the_reference_within_the_presag():
    """The reference lines run straight between the supports; the kinks at the supports are
    carried by the registration arms and messenger supports (T * change of slope), so the
    static displacement from the reference is the level line's, and the contact wire lies
    on its reference within the presag."""
    sc = load_scenario(BRIDGE)
    cat = sc.catenary
    model, st, _ = static_catenary(cat)
    level = replace(cat, spans=tuple(replace(r, contact_height_m=0.0, encumbrance_m=None)
                                     for r in cat.spans))
    m0, st0, _ = static_catenary(level)
    nodes = np.arange(model.mesh.n_nodes)
    u, u0 = st.u[model.mesh.dof(nodes, W_C)], st0.u[m0.mesh.dof(nodes, W_C)]
    np.testing.assert_allclose(u, u0, rtol=0, atol=1e-12)
    x = model.mesh.x_m
    ref, _ = reference_heights(cat, x)
    z = ref + u  # the contact wire's height
    assert z.min() == pytest.approx(-0.15 - 0.025, abs=5e-3)  # under the bridge, presagged
    assert np.max(np.abs(z - ref)) <= 0.025 + 5e-3  # the presag plus the sag between droppers
    # the reference: prescribed at every support, straight between
    line = line_of(cat)
    np.testing.assert_allclose(np.interp(line.support_x_m, x, ref), line.contact_height_m,
                               atol=1e-12)
    # the kink loads by hand: T_c * change of slope, 20 kN * 1/2000 = 10 N at each support
    # where the contact wire's gradient steps; the messenger follows the system height too
    fc, fm = support_kink_loads(cat)
    assert fc.tolist() == pytest.approx([0, 0, -10, -10, 0, 10, 10, 10, 10, 0, -10, -10, 0, 0,
                                         0], abs=1e-9)
    # messenger at support 6 (x = 250 m): slope -0.05/50 -> (-0.025 - 0.3)/50 (the contact
    # wire falls 25 mm and the system height 0.3 m in span 6)
    assert fm[5] == pytest.approx(14000.0 * (-0.325 / 50 - (-0.05 / 50)))


def test_the_pantograph_sees_the_reference_plus_the_displacement():
    sc = load_scenario(BRIDGE)
    model, st, _ = static_catenary(sc.catenary)
    stepper = Stepper(model, 1e-3, st.u, contact=sc.contact)
    for x in (12.3, 262.5, 320.0, 415.05):
        ref, _ = reference_heights(sc.catenary, x)
        first, vals = stepper.contact_row(x)
        u = float(vals @ st.u[first + np.array([0, 1, 4, 5])])
        assert stepper.wire_z(x) == pytest.approx(float(ref) + u, abs=1e-14)
    with pytest.raises(InputError, match="contact.damping_N_s_m"):
        Stepper(model, 1e-3, st.u, contact=replace(sc.contact, damping_N_s_m=10.0))


@pytest.mark.slow
def test_bridge_run_follows_the_lowered_wire():
    """A quick monolithic run through the bridge: the head starts on the wire and follows it
    150 mm down and back up; the contact force differs from the level line's by what the
    pantograph's frame damper makes of the descent and the climb."""
    sc = quick(load_scenario(BRIDGE), 12)
    level_cat = replace(sc.catenary, spans=tuple(replace(r, contact_height_m=0.0,
                                                         encumbrance_m=None)
                                                 for r in sc.catenary.spans))
    level = replace(sc, catenary=level_cat)
    setup = prepare(sc)
    setup0 = prepare(level)
    r, r0 = run_monolithic(setup), run_monolithic(setup0)
    x, z = r.pcol(0, "x_m"), r.pcol(0, "head_z_m")
    w = r.pcol(0, "wire_z_m")
    ref, _ = reference_heights(sc.catenary, x)
    assert np.array_equal(x, r0.pcol(0, "x_m"))  # the same kinematics, row by row
    under = (x > 305) & (x < 335)  # the bridge span, 300-340 m, at -150 mm
    # the head went down with the wire: 150 mm below where it runs on the level line
    np.testing.assert_allclose(z[under] - r0.pcol(0, "head_z_m")[under], -0.15, atol=0.01)
    # and the wire under it, less its reference, moves as on the level line
    np.testing.assert_allclose(w - ref, r0.pcol(0, "wire_z_m"), atol=0.01)
    lo, hi = setup.window_m
    sel = (x >= lo) & (x <= hi)
    F, F0 = r.pcol(0, "contact_force_N")[sel], r0.pcol(0, "contact_force_N")[sel]
    assert abs(F.mean() - F0.mean()) < 0.02 * F0.mean()
    assert F.min() > 0  # the contact is kept
    # the results along the line use the real supports: per span and per support
    from orchestrator.results.summary import summarize

    summ = summarize(setup, r)
    per = summ["per_span"]
    assert [p["span"] for p in per] == list(range(3, 13))
    bridge = per[4]
    assert (bridge["from_m"], bridge["to_m"], bridge["contact_height_m"]) == \
        pytest.approx((300.0, 340.0, -0.15))
    assert [p["gradient"] for p in per] == pytest.approx([-5e-4, -1e-3, -1e-3, -5e-4, 0.0,
                                                          5e-4, 1e-3, 1e-3, 5e-4, 0.0])
    assert abs(sum(p["n_samples"] for p in per) - summ["n_samples"]) <= len(per)
    assert 340.0 in [u["x_m"] for u in summ["uplift_per_support"]]
    # following the wire down at v*gradient, the frame's damper to ground (c3, k3 = 0) pushes
    # the head up by c3*v*|gradient|: on average over the descent (150 mm over spans 3-6,
    # 200 m) c3*v*0.15/200 = 4.1 N more than on the level line, as much less on the climb
    per0 = summarize(setup0, r0)["per_span"]
    d = [p["mean_N"] - q["mean_N"] for p, q in zip(per, per0)]
    c3, v = sc.pantograph.parameters["c3"], sc.simulation.speed_kmh / 3.6
    expect = c3 * v * 0.15 / 200.0
    assert np.mean(d[0:4]) == pytest.approx(expect, abs=1.0)
    assert np.mean(d[5:9]) == pytest.approx(-expect, abs=1.0)


def test_uneven_line_refused_where_one_span_is_assumed():
    sc = load_scenario(BRIDGE)
    from orchestrator.interop.catenary_fmu import setup_data

    with pytest.raises(InputError, match="build-fmu --kind catenary"):
        setup_data(sc)
    with pytest.raises(InputError, match="'iterate'"):
        static_catenary(replace(sc.catenary, dropper_length_correction="iterate"))


def test_span_table_round_trips_through_the_writer():
    from orchestrator.scenario.write import scenario_table

    sc = load_scenario(BRIDGE)
    back = parse_scenario(copy.deepcopy(scenario_table(sc)), str(BRIDGE))
    assert back.catenary == sc.catenary
    assert build_mesh(back.catenary).n_elements == 690 * 20


def test_cli_gives_each_spans_design_and_the_kink_loads(run_cli):
    import json

    code, out, err = run_cli("droppers", BRIDGE, "--json")
    assert code == 0, err
    r = json.loads(out)
    spans = r["spans"]
    assert [s["length_m"] for s in spans] == [50.0] * 6 + [40.0] + [50.0] * 7
    assert len(spans[6]["droppers"]) == 7 and spans[6]["encumbrance_m"] == 1.1
    code, out, err = run_cli("static", BRIDGE, "--json")
    assert code == 0, err
    r = json.loads(out)
    assert r["kink_load_registration_arm_N"][6] == pytest.approx(10.0)  # 20 kN * 1/2000
    assert r["support_x_m"][7] == pytest.approx(340.0)
    code, out, err = run_cli("static", BRIDGE)  # the table lists the loaded supports
    assert code == 0 and "kink loads at the supports" in out
    # a gradient beyond the limit: one clean error naming the span, no traceback
    code, out, err = run_cli("static", BRIDGE, "--set", "catenary.gradient_max=0.0008")
    assert code != 0 and "Traceback" not in err
    assert "span 5 (catenary.spans[3]): contact wire gradient -0.001000" in err


def test_each_pantograph_gets_its_spans():
    """Two pantographs 50 m apart on the bridge line: each pantograph's summary entry has the
    spans of the window between the real supports, from its own samples."""
    from orchestrator.results.summary import summarize

    d = bridge_data()
    d["pantographs"] = [{"name": "lead", "offset_m": 0.0}, {"name": "trail", "offset_m": 50.0}]
    d["simulation"].update(eval_first_span=4, eval_last_span=6)
    d["catenary"]["element_length_m"] = 0.25
    d["output"] = {"plots": False}
    setup = prepare(parse(d))
    r = run_monolithic(setup)
    out = summarize(setup, r)
    for i, p in enumerate(out["pantographs"]):
        assert [q["span"] for q in p["per_span"]] == [4, 5, 6]
        assert [(q["from_m"], q["to_m"]) for q in p["per_span"]] == [(150, 200), (200, 250),
                                                                     (250, 300)]
        x = r.pcol(i, "x_m")
        assert p["per_span"][1]["n_samples"] == int(np.sum((x >= 200) & (x <= 250)))
    assert "per_span" not in out  # per pantograph only
