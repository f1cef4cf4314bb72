"""Two tension sections with an overlap (catenary_fe/overlap.py): geometry, checks, and the
pantograph on both contact wires."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from catenary_fe.dynamic import Stepper
from catenary_fe.errors import ModelError
from catenary_fe.mesh import W_C, check_geometry
from catenary_fe.model import build_model
from catenary_fe.params import OverlapParams
from catenary_fe.static import solve_static
from orchestrator.scenario.load import load_scenario

SPAN = 50.0


@pytest.fixture(scope="module")
def paper():
    return load_scenario(None)


def overlap_line(paper, h=0.25, n_spans=7, first=3, n_ov=3, rise=()):
    """The paper's wires in n_spans spans, an overlap of n_ov spans from span ``first``."""
    return dataclasses.replace(paper.catenary, n_spans=n_spans, element_length_m=h,
                               overlap=OverlapParams(first_span=first, n_spans=n_ov,
                                                     rise_m=tuple(rise)))


def test_checks_name_the_key(paper):
    assert check_geometry(overlap_line(paper)) == []
    p = check_geometry(overlap_line(paper, first=1))
    assert len(p) == 1 and p[0].startswith("catenary.overlap.first_span")
    p = check_geometry(overlap_line(paper, first=5))  # section B would have no own span
    assert p and p[0].startswith("catenary.overlap.first_span")
    p = check_geometry(overlap_line(paper, rise=(0.0, 0.5)))
    assert p and "catenary.overlap.rise_m" in p[0] and "4 supports" in p[0]
    p = check_geometry(overlap_line(paper, rise=(0.1, 0.1, 0.2, 0.5)))
    assert p and "catenary.overlap.rise_m: must start at 0" in p[0]


def test_dof_map_and_band(paper):
    cat = overlap_line(paper)
    m = build_model(cat)
    per = int(SPAN / 0.25)
    n_nodes = 7 * per + 1
    # section B's two wires are extra over the overlap's 3 spans (their nodes both ends)
    assert m.n_dof == 4 * n_nodes + 2 * 2 * (3 * per + 1)
    assert m.half_bandwidth == 9  # 8 DOFs a node in the overlap: w_m(j) to theta_m(j+1)
    # each section: 20 spans' droppers, 8 a span; A has spans 1-5, B spans 3-7
    assert m.n_droppers == 8 * (5 + 5)
    assert np.all(np.diff(m.dropper_m_dof) > 0)


def test_static_shape_each_section(paper):
    """Each section hangs as the single line does far from the overlap, the two sections
    mirror each other, each raised wire reaches its rise at its anchor, and a wire in
    running at a support sits where the single line's does."""
    cat = overlap_line(paper)
    m = build_model(cat)
    u = solve_static(m).u
    single = build_model(dataclasses.replace(cat, overlap=None))
    u1 = solve_static(single).u
    zc1 = u1[single.mesh.dof(np.arange(single.mesh.n_nodes), W_C)]
    (loA, hiA, wA, rA), (loB, hiB, wB, rB) = m.contact_wires
    zA, zB = u[wA] + rA, u[wB] + rB
    per = int(SPAN / 0.25)
    # span 1, 2 spans from the overlap: A as the single line, within 0.01 mm
    assert np.max(np.abs(zA[:per] - zc1[:per])) < 1e-5
    # mirror: B's height at node n equals A's at the mirrored node
    n_last = 7 * per
    mirror = n_last - np.arange(loB, hiB + 1)
    assert np.max(np.abs(zB - zA[mirror - loA])) < 1e-9
    assert zA[-1] == pytest.approx(0.5, abs=1e-4)  # A at its anchor, 1000 m in the scenario
    assert zB[0] == pytest.approx(0.5, abs=1e-4)
    # A in running at the overlap's second support (100 + 50 m), as the single line there
    s = 3 * per
    assert zA[s] == pytest.approx(zc1[s], abs=2e-3)
    # the raised wire hangs on droppers shorter by its rise: taut, as in the single line
    assert not np.any(m.dropper_stretch(u) <= 0)


class Head:
    """A one-DOF pan head (mass, damper to ground, static uplift force), stepped
    with the catenary's force of the step before (co-simulation, sequential): enough to
    carry a contact force through the overlap."""

    def __init__(self, z0, m=8.0, k=0.0, c=60.0, F0=145.0):
        self.z, self.v, self.m, self.k, self.c, self.F0, self.z0 = z0, 0.0, m, k, c, F0, z0

    def step(self, F, dt):
        a = (self.F0 - F - self.k * (self.z - self.z0) - self.c * self.v) / self.m
        self.v += a * dt
        self.z += self.v * dt


def run_through(paper, h, v_kmh=250.0, x_from=60.0, x_to=290.0, rise=()):
    cat = overlap_line(paper, h=h, rise=rise)
    m = build_model(cat)
    st = solve_static(m)
    dt = 2.5e-4
    s = Stepper(m, dt, u0=st.u, contact=paper.contact)
    head = Head(s.wire_z(x_from) + 145.0 / paper.contact.stiffness_N_m)
    v = v_kmh / 3.6
    out = []
    F = 145.0
    x = x_from
    while x < x_to:
        head.step(F, dt)
        x = x_from + v * (s.t + dt)
        F = s.step(x_m=x, z_head=head.z, v_head=head.v)
        wf = s.last_wire_forces[0]
        out.append((x, F, wf[0], wf[1]))
    return np.array(out)


@pytest.fixture(scope="module")
def through(paper):
    return run_through(paper, 0.25)


def test_forces_shared_and_each_zero_outside_its_stretch(through):
    x, F, FA, FB = through.T
    assert np.max(np.abs(FA + FB - F)) < 1e-9 * np.max(F)
    # section B's wire is absent before 100 m and at least 0.25 m up over 100-125 m
    assert np.all(FB[x < 125.0] == 0.0)
    # section A's wire is absent after 250 m and at least 0.25 m up over 225-250 m
    assert np.all(FA[x > 225.0] == 0.0)
    mid = (x > 152.0) & (x < 198.0)  # the middle span, both wires at running height
    assert np.mean(FA[mid] > 0) > 0.5 and np.mean(FB[mid] > 0) > 0.5
    # the head's force carries on through the overlap: its mean there as on the plain line
    before = (x > 60.0) & (x < 100.0)
    assert np.mean(F[mid]) == pytest.approx(np.mean(F[before]), rel=0.15)


@pytest.mark.slow
def test_transition_jump_within_mesh_refinement(paper, through):
    """The largest change of the contact force from one step to the next across the two
    transitions (the incoming wire picked up at 150 m, the outgoing one left at 200 m)
    is of the size a mesh refinement moves, not a jump that stays with a finer mesh."""
    fine = run_through(paper, 0.125)
    for a in (through, fine):
        assert np.all(np.isfinite(a))
    def jump(a, lo, hi):
        x, F = a[:, 0], a[:, 1]
        sel = (x > lo) & (x < hi)
        return float(np.max(np.abs(np.diff(F[sel]))))
    for lo, hi in ((140.0, 160.0), (190.0, 210.0)):
        j1, j2 = jump(through, lo, hi), jump(fine, lo, hi)
        ref = jump(through, 60.0, 100.0)  # the plain line's step-to-step change
        assert j1 < 3 * ref and j2 < 3 * ref
    # force against position agrees between the meshes through the overlap
    xs = np.linspace(110.0, 240.0, 500)
    F1 = np.interp(xs, through[:, 0], through[:, 1])
    F2 = np.interp(xs, fine[:, 0], fine[:, 1])
    assert np.sqrt(np.mean((F1 - F2) ** 2)) < 0.1 * np.mean(F2)


def test_compliance_with_two_wires_is_refused(paper):
    cat = overlap_line(paper)
    m = build_model(cat)
    s = Stepper(m, 2.5e-4, u0=solve_static(m).u, contact=paper.contact)
    s.step_contacts([60.0], [0.0], [0.0], [1e-4])  # one wire there: fine
    with pytest.raises(ModelError, match="two contact wires under one head"):
        s.step_contacts([175.0], [0.0], [0.0], [1e-4])


def test_compiled_and_scipy_paths_agree_through_the_overlap(paper, monkeypatch):
    """A held head run across the pick-up of section B's wire (the number of contacts
    changing from one to two) at 250 km/h: the compiled kernels (unrolled at half-bandwidth
    9) and the SciPy path (dpbtrs and the Python active set) give the same forces on each
    wire and the same displacements to round-off."""
    from catenary_fe import kernels

    if not kernels.available():
        pytest.skip("numba not installed")
    model = build_model(overlap_line(paper))
    st = solve_static(model)
    runs = []
    for compiled in (True, False):
        monkeypatch.setattr(kernels, "available", lambda c=compiled: c)
        s = Stepper(model, 2.5e-4, st.u, contact=paper.contact)
        assert (s._kern is not None) == compiled
        x0, v = 140.0, 250 / 3.6
        z0 = s.wire_z(150.0) + 145.0 / paper.contact.stiffness_N_m
        W = []
        for k in range(1, 1501):  # 26 m: from 140 m, across 150 m where B comes down
            s.step(x0 + v * k * 2.5e-4, z0, 0.0)
            W.append(s.last_wire_forces[0])
        runs.append((np.array(W), s.u.copy()))
    (Wa, ua), (Wb, ub) = runs
    assert np.max(Wa[:, 1]) > 50 and np.max(Wa[:, 0]) > 50  # both wires met
    np.testing.assert_allclose(Wa, Wb, rtol=0, atol=1e-8 * np.max(np.abs(Wa)))
    np.testing.assert_allclose(ua, ub, rtol=0, atol=1e-9 * np.max(np.abs(ua)))


@pytest.mark.slow
def test_two_sections_runs_in_the_cli(tmp_path, capsys):
    """``pcsim run`` on scenarios/two_sections.toml made short (9 spans, the overlap at
    spans 4-6, 0.25 m elements, 250 km/h, spans 2-8 evaluated): its DOFs are the map's
    (1801 nodes of the main wires, 4 each, and section B's two wires over the overlap's
    601 nodes, 2 each); the recorded wire forces sum to the contact force; each wire
    carried force only on its own side of the overlap; the mean force is the static force
    (the pantograph's momentum balance over the window: to 3 %); the summary's overlap
    entry has the three parts."""
    import csv
    import json

    from orchestrator.cli import main

    out_dir = tmp_path / "runs"
    code = main(["run", "scenarios/two_sections.toml", "--speed", "250", "--json",
                 "--set", "catenary.element_length_m=0.25", "--set", "catenary.n_spans=9",
                 "--set", "catenary.overlap.first_span=4",
                 "--set", "simulation.start_position_m=25.0",
                 "--set", "simulation.eval_first_span=2", "--set", "simulation.eval_last_span=8",
                 "--set", "output.plots=false", "--out", str(out_dir)])
    out = capsys.readouterr()
    assert code == 0, out.err
    r = json.loads(out.out)
    assert r["status"] == "completed" and r["n_dof"] == 1801 * 4 + 2 * 601 * 2
    assert abs(r["mean_N"] - 145.0) < 0.03 * 145.0 and r["active_set_failures"] == 0
    parts = [p["part"] for p in r["overlap"]["per_section"]]
    assert parts == ["A", "overlap", "B"]
    pk = r["overlap"]["pickup"]  # the hard-spot check, at its default height
    assert pk["passed"] and pk["height_m"] == 0.12 and pk["height_from"].startswith("default")
    assert [w["wire"] for w in pk["wires"]] == ["A", "B"]
    (crit,) = [c for c in r["criteria"] if c["name"].startswith("overlap:")]  # counted
    assert crit["passed"] and crit["value"] == 0.0
    (run,) = list(out_dir.iterdir())
    with open(run / "timeseries.csv") as fh:
        rows = list(csv.reader(fh))
    data = np.array(rows[2:], dtype=float)  # the first row is before any step (NaN split)
    c = {name: data[:, i] for i, name in enumerate(rows[0])}
    F, FA, FB, x = c["contact_force_N"], c["contact_force_A_N"], c["contact_force_B_N"], c["x_m"]
    assert np.max(np.abs(FA + FB - F)) < 1e-6 * np.max(F)
    assert np.all(FB[x < 150.0 + 25.0] == 0) and np.all(FA[x > 300.0 - 25.0] == 0)
    assert np.any(FB[(x > 200) & (x < 250)] > 0) and np.any(FA[(x > 200) & (x < 250)] > 0)


def test_save_and_restore_repeat_a_step_with_two_wires(paper):
    """The iterative coupling's save and restore in the overlap's middle span: the step
    repeated from the saved state gives the same force on each wire, and after the restore
    the head's force is the sum over its wires again."""
    m = build_model(overlap_line(paper))
    s = Stepper(m, 2.5e-4, u0=solve_static(m).u, contact=paper.contact)
    z = s.wire_z(175.0) + 0.01
    for k in range(40):
        s.step(175.0 + 0.01 * k, z, 0.0)
    snap = s.save()
    assert np.all(s.last_wire_forces[0] > 0)  # both wires under the head
    s.step(175.5, z, 0.0)
    first = s.last_wire_forces.copy()
    s.step(175.6, z, 0.0)
    s.restore(snap)
    assert s.last_contact_force == pytest.approx(float(snap.contact_force_N.sum()))
    s.step(175.5, z, 0.0)
    np.testing.assert_array_equal(s.last_wire_forces, first)


def test_a_start_inside_the_overlap_is_refused(paper):
    """The raised pantograph's static state is formed on one wire, so a run may not start
    inside the overlap: refused naming the key, before the model is built."""
    from catenary_fe.errors import InputError
    from orchestrator.coupling import prepare

    sc = load_scenario("scenarios/two_sections.toml")
    sc = sc.with_overrides(element_length_m=0.25)
    sc = dataclasses.replace(sc, simulation=dataclasses.replace(
        sc.simulation, start_position_m=900.0, eval_first_span=20, eval_last_span=22))
    with pytest.raises(InputError, match="simulation.start_position_m: the pantograph "
                                         "'pantograph' would start inside the overlap"):
        prepare(sc)


def test_static_cli_reports_one_wire_and_elasticity_pushes_both(capsys):
    """``pcsim static`` on the overlap's middle span (span 19 of two_sections.toml) lists
    the main contact wire's 8 droppers, not both sections' 16; ``pcsim elasticity`` there
    (its default span) has the head on both wires at every position (both at running
    height), and the mid-span figure is half a single span's: two equal catenaries side by
    side (the paper's 0.431 mm/N, docs/elasticity.md; within 3 %)."""
    import json

    from orchestrator.cli import main

    code = main(["static", "scenarios/two_sections.toml", "--json",
                 "--set", "catenary.element_length_m=0.25"])
    out = capsys.readouterr()
    assert code == 0, out.err
    r = json.loads(out.out)
    assert r["span_evaluated"] == 19 and len(r["dropper_lengths_m"]) == 8
    assert r["slack_droppers"] == 0
    code = main(["elasticity", "scenarios/two_sections.toml", "--json", "--step", "1",
                 "--set", "catenary.element_length_m=0.25"])
    out = capsys.readouterr()
    assert code == 0, out.err
    r = json.loads(out.out)
    (sp,) = r["spans"]
    assert sp["span"] == 19 and sp["shared_positions"] == sp["positions"] == 51
    assert sp["x_max_m"] == 925.0
    assert sp["e_max_mm_N"] == pytest.approx(0.431 / 2, rel=0.03)
    assert r["force_on_A_N"][25] == pytest.approx(145.0 / 2, rel=1e-6)



# ------------------------------------------------------------------ the hard-spot check
def test_pickup_zones_by_hand(paper):
    """The overlap of spans 3-5 (100-250 m), default rise (0.5 m over each outer span):
    A may be met up to where it has risen 0.12 m, 200 + 50 * 0.12/0.5 = 212 m; B from
    150 - 12 = 138 m. With rise_m [0, 0, 0.3, 0.5] A rises 0.3 m over the middle span:
    A's zone ends at 150 + 50 * 0.12/0.3 = 170 m, B's begins at 180 m, a gap of 10 m."""
    from catenary_fe.overlap import DEFAULT_PICKUP_HEIGHT_M, pickup_zones
    from orchestrator.results.stats import UIC799_UPLIFT_MAX_MM

    assert DEFAULT_PICKUP_HEIGHT_M == UIC799_UPLIFT_MAX_MM / 1000  # the default's source
    assert pickup_zones(overlap_line(paper), 0.12) == pytest.approx((212.0, 138.0))
    assert pickup_zones(overlap_line(paper, rise=(0.0, 0.0, 0.3, 0.5)), 0.12) == \
        pytest.approx((170.0, 180.0))
    assert pickup_zones(overlap_line(paper, rise=(0.0, 0.0, 0.0, 0.05)), 0.12) == \
        pytest.approx((250.0, 100.0))  # never above 0.12 m: the whole overlap


def test_pickup_check_passes_the_design_and_fails_a_tighter_height(paper, through):
    """The run through the default overlap (250 km/h): B is first met some centimetres up
    (the head rides above the running height), within the 0.12 m default; A is left within
    its zone. Declared 0.03 m, below the height where the head met B, the check fails on
    wire B and says where and how far beyond its zone."""
    from catenary_fe.overlap import pickup_check

    x, F, FA, FB = through.T
    cat = overlap_line(paper)
    ok = pickup_check(cat, x, FA, FB)
    assert ok["passed"] and ok["height_m"] == 0.12 and ok["design_gap_m"] == 0.0
    a, b = ok["wires"]
    assert 0.01 < b["design_height_m"] < 0.12 and b["met_m"] < 150.0  # in the rising span
    assert b["met_m"] == pytest.approx(150.0 - 50.0 * b["design_height_m"] / 0.5)
    bad = pickup_check(cat, x, FA, FB, 0.03)
    assert not bad["passed"]
    wb = bad["wires"][1]
    assert wb["wire"] == "B" and not wb["passed"] and wb["met_m"] == b["met_m"]
    assert wb["zone_edge_m"] == pytest.approx(150.0 - 3.0)
    assert wb["beyond_m"] == pytest.approx(147.0 - b["met_m"])


def test_pickup_check_fails_a_too_steep_rise(paper):
    """rise_m [0, 0, 0.3, 0.5]: the leaving wire rises 0.3 m already over the middle span,
    so the two wires cross 0.15 m above the running height and the pantograph is handed
    over there, beyond both zones of the 0.12 m default (A's ends at 170 m, B's begins at
    180 m): the check fails, naming the wire met beyond its zone and where."""
    from catenary_fe.overlap import pickup_check

    run = run_through(paper, 0.25, x_to=260.0, rise=(0.0, 0.0, 0.3, 0.5))
    x, F, FA, FB = run.T
    assert np.max(np.abs(FA + FB - F)) < 1e-9 * np.max(F)
    pk = pickup_check(overlap_line(paper, rise=(0.0, 0.0, 0.3, 0.5)), x, FA, FB)
    assert not pk["passed"] and pk["design_gap_m"] == pytest.approx(10.0)
    failed = [w for w in pk["wires"] if not w["passed"]]
    assert failed and all(w["design_height_m"] > 0.12 and w["beyond_m"] > 0 for w in failed)
    for w in failed:  # A left after 170 m or B met before 180 m
        assert (w["wire"] == "A" and w["met_m"] > 170.0) or \
            (w["wire"] == "B" and w["met_m"] < 180.0)
    # as a run's criterion: failed, its value the largest distance beyond a zone edge, and
    # the run fails with it although every force criterion passes
    from orchestrator.results.stats import criteria_passed, pickup_criterion

    c = pickup_criterion(pk)
    assert not c["passed"] and c["value"] == max(w["beyond_m"] for w in failed) > 0
    assert not criteria_passed([{"passed": True}, c])


# ------------------------------------------------------------------ the wave test per section
def test_wave_speed_per_section_is_the_single_line_s(paper):
    """`pcsim wave-speed` on a line with an overlap runs once per tension section, the
    impact in the middle of the section's own spans. 13 spans, the overlap at spans 6-8
    (250-400 m): A's own stretch is 0-250 m, B's 400-650 m. Each section's first peaks come
    before any wave reflected at the overlap reaches its probes (125 m to the overlap and
    back, against 15-75 m to the probes), so they are those of the line without the
    overlap, struck and probed at the same points."""
    from catenary_fe.errors import ModelError
    from catenary_fe.wave import wave_speed_sections, wave_speed_test

    cat = overlap_line(paper, n_spans=13, first=6)
    kw = dict(dt_s=5e-4, force_N=100.0, pulse_s=0.02)
    a, b = wave_speed_sections(cat, (15.0, 45.0, 75.0), **kw)
    assert (a["section"], a["impact_x_m"], b["section"], b["impact_x_m"]) == \
        ("A", 125.0, "B", 525.0)
    single = dataclasses.replace(cat, overlap=None)
    for r in (a, b):
        x0 = r["impact_x_m"]
        s = wave_speed_test(single, impact_x_m=x0, probes_m=(x0 + 15, x0 + 45, x0 + 75),
                            **kw)
        np.testing.assert_allclose(r["peak_times_s"], s["peak_times_s"], rtol=1e-9)
        assert r["speed_m_s"] == pytest.approx(s["reference_m_s"], rel=0.05)
    with pytest.raises(ModelError, match="one section's own spans"):
        wave_speed_test(cat, impact_x_m=300.0, probes_m=(320.0, 340.0, 360.0), **kw)
