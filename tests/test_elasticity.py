"""Static elasticity (catenary_fe.elasticity, `pcsim elasticity`) and the dropper clamp
masses."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from catenary_fe.design import design_droppers
from catenary_fe.elasticity import elasticity, positions_in_spans, span_summary
from catenary_fe.errors import InputError
from catenary_fe.mesh import W_C
from catenary_fe.model import build_model
from catenary_fe.static import solve_static, static_catenary
from orchestrator.scenario import load_scenario


def _hand_elasticity(cat) -> tuple[float, float]:
    """Elasticity at mid-span and at a support of a middle span, by hand (m/N).

    The standard approximation: both wires tensioned strings (bending length sqrt(EI/T) is
    0.1 m, neglected), joined rigidly at the droppers (k_d = 50-100 kN/m against a few kN/m
    of string stiffness), T = T_c + T_m. What the model's supports really are: the messenger
    sits on a ground spring k_ms at each support (1e7 N/m in the paper, 50 kN/m in EN 50318),
    the contact wire is NOT held there but hangs on the first droppers either side (a1 from
    the support), with only the registration arm k_a (213 / 300 N/m) to ground. Hence the
    naive L/(4T) (the contact wire pinned at the supports) is 15 % too stiff; instead:

    * first dropper node, seen from its support: the messenger to the support,
      k_m = 1/(a1/T_m + 1/k_ms); the neighbour span's first dropper node (k_m plus the
      joined wires onward, T/(L - a1)) reached through the contact wire over the support,
      T_c/(2 a1):  k_end = k_m + 1/(2 a1/T_c + 1/(k_m + T/(L - a1)));
    * mid-span, the force between two droppers b apart (b = 0: on a dropper): half of F at
      each, on the joined string of length l = L - 2 a1 on end springs k_end; the droppers
      at c = (L - b)/2 - a1 from its end rise F c/(2T) relative to its ends; the wire between
      them adds the string bump F b/(4 T_c):
      e_mid = 1/(2 k_end) + c/(2 T) + b/(4 T_c);
    * support: the contact wire there on k_a, joined to the two first dropper nodes through
      the strings T_c/a1, each node held by k_m and the joined string over the span,
      T/l in series with k_end at its far end:
      k_n = k_m + 1/(l/T + 1/k_end);  e_sup = 1/(k_a + 2/(a1/T_c + 1/k_n)).
    """
    L = cat.span_m
    x = np.asarray(cat.dropper_x_m)
    a1 = x[0]
    Tc, Tm = cat.contact_wire.tension_N, cat.messenger.tension_N
    T = Tc + Tm
    ell = L - 2 * a1
    k_m = 1.0 / (a1 / Tm + 1.0 / cat.messenger_support_stiffness_N_m)
    k_end = k_m + 1.0 / (2 * a1 / Tc + 1.0 / (k_m + T / (L - a1)))
    right = x[x >= L / 2 - 1e-9][0]
    b = 2 * (right - L / 2)
    c = (L - b) / 2 - a1
    e_mid = 1 / (2 * k_end) + c / (2 * T) + b / (4 * Tc)
    k_n = k_m + 1.0 / (ell / T + 1.0 / k_end)
    e_sup = 1.0 / (cat.registration_arm_stiffness_N_m + 2.0 / (a1 / Tc + 1.0 / k_n))
    return e_mid, e_sup


@pytest.mark.parametrize("name", ["paper", "en50318_2002"])
def test_elasticity_matches_hand_computation(name):
    """Mid-span and support elasticity of a middle span within 3 % of the closed form above
    (small force: every dropper stays taut, as the closed form assumes)."""
    cat = load_scenario(f"scenarios/{name}.toml").catenary
    model, st, _ = static_catenary(cat)
    mid = cat.n_spans // 2
    per = int(round(cat.span_m / cat.element_length_m))
    nodes = np.array([mid * per, mid * per + per // 2])
    r = elasticity(model, nodes, 1.0, st)
    assert not r.nonlinear.any()
    e_mid, e_sup = _hand_elasticity(cat)
    assert r.elasticity_m_N[1] == pytest.approx(e_mid, rel=0.03)
    assert r.elasticity_m_N[0] == pytest.approx(e_sup, rel=0.03)
    # and the naive string formula with the contact wire pinned at the supports is too stiff
    naive = cat.span_m / (4 * (cat.contact_wire.tension_N + cat.messenger.tension_N))
    assert r.elasticity_m_N[1] > 1.08 * naive


def test_fast_path_and_slackening_against_direct_statics():
    """Each position equals a direct tension-only static solve with the force (started from
    all droppers taut), both where the droppers stay taut and where a large force slackens
    them; slackening makes the wire softer than the linear answer."""
    cat = load_scenario("scenarios/paper.toml").catenary
    cat = replace(cat, n_spans=4, element_length_m=0.25)
    model, st, _ = static_catenary(cat)
    per = int(round(cat.span_m / cat.element_length_m))
    at_dropper = 2 * per + int(round(cat.dropper_x_m[3] / cat.element_length_m))
    nodes = np.array([2 * per + per // 2, at_dropper])
    small = elasticity(model, nodes, 1.0, st)
    big = elasticity(model, nodes, 500.0, st)
    assert not small.nonlinear.any() and big.nonlinear[1]
    assert big.slack_droppers[1] >= 1
    assert big.elasticity_m_N[1] > small.elasticity_m_N[1] * 1.01
    for r in (small, big):
        for i, n in enumerate(nodes):
            f = np.zeros(model.n_dof)
            d = model.mesh.dof(n, W_C)
            f[d] = r.force_N
            u = solve_static(model, f_ext=f).u
            assert r.elasticity_m_N[i] == pytest.approx((u[d] - st.u[d]) / r.force_N,
                                                        rel=1e-9)


def test_span_summary_and_positions():
    cat = replace(load_scenario("scenarios/paper.toml").catenary, n_spans=3,
                  element_length_m=0.25)
    model, st, _ = static_catenary(cat)
    nodes = positions_in_spans(model, [1], 0.5)
    assert len(nodes) == 101 and nodes[0] == 200 and nodes[-1] == 400
    r = elasticity(model, nodes, 100.0, st)
    s = span_summary(r, 1, cat.span_m)
    e = r.elasticity_m_N * 1e3
    assert s["e_max_mm_N"] == pytest.approx(e.max()) and s["e_min_mm_N"] == pytest.approx(
        e.min())
    assert s["non_uniformity"] == pytest.approx((e.max() - e.min()) / (e.max() + e.min()))
    with pytest.raises(InputError, match="--step"):
        positions_in_spans(model, [1], 0.3)
    with pytest.raises(InputError, match="--span"):
        positions_in_spans(model, [3], 0.5)
    with pytest.raises(InputError, match="--force"):
        elasticity(model, nodes, 0.0, st)


def test_cli_elasticity(tmp_path, capsys):
    from orchestrator.cli.app import main

    png = tmp_path / "e.png"
    rc = main(["elasticity", "--element-length", "0.25",
               "--step", "1", "--span", "2", "--plot", str(png), "--json"])
    assert rc == 0
    r = json.loads(capsys.readouterr().out)
    assert r["force_N"] == 145.0 and r["force_from"] == "pantograph.static_force_N"
    assert r["spans"][0]["span"] == 2 and png.stat().st_size > 1000
    rc = main(["elasticity", "--step", "0.07"])
    assert rc != 0
    assert "--step" in capsys.readouterr().err


def test_clamp_masses_split_like_the_dropper_weight():
    """Clamps of m/2 on each wire give the same model (mass, gravity, dropper lengths) as a
    dropper of weight m*g split half to each wire; only the dropper's own design load differs
    (the messenger clamp hangs on the messenger, not on the dropper)."""
    base = load_scenario("scenarios/paper.toml").catenary
    base = replace(base, n_spans=3, element_length_m=0.25)
    m = 0.36
    a = replace(base, dropper_weight_N=m * base.gravity_m_s2)
    b = replace(base, dropper_weight_N=0.0, dropper_clamp_mass_messenger_kg=m / 2,
                dropper_clamp_mass_contact_kg=m / 2)
    da, db = design_droppers(a), design_droppers(b)
    np.testing.assert_allclose(db.length_m, da.length_m, rtol=0, atol=1e-12)
    np.testing.assert_allclose(da.load_N - db.load_N, m / 2 * base.gravity_m_s2, rtol=1e-12)
    ma, mb = build_model(a), build_model(b)
    np.testing.assert_allclose(mb.f_gravity, ma.f_gravity, rtol=0, atol=1e-12)
    assert abs(mb.M - ma.M).max() < 1e-12


def test_clamp_masses_on_their_own_wires():
    base = replace(load_scenario("scenarios/paper.toml").catenary, n_spans=3,
                   element_length_m=0.25)
    mm, mc = 0.195, 0.165
    c = replace(base, dropper_clamp_mass_messenger_kg=mm, dropper_clamp_mass_contact_kg=mc)
    m0, m1 = build_model(base), build_model(c)
    dM = (m1.M - m0.M).diagonal()
    np.testing.assert_allclose(dM[m0.dropper_m_dof], mm, rtol=1e-12)
    np.testing.assert_allclose(dM[m0.dropper_c_dof], mc, rtol=1e-12)
    assert abs(dM).sum() == pytest.approx((mm + mc) * m0.n_droppers, rel=1e-12)
    df = m1.f_gravity - m0.f_gravity
    assert df.sum() == pytest.approx(-(mm + mc) * base.gravity_m_s2 * m0.n_droppers,
                                     rel=1e-12)
    d0, d1 = design_droppers(base), design_droppers(c)
    np.testing.assert_allclose(d1.load_N - d0.load_N, mc * base.gravity_m_s2, rtol=1e-12)
    # the messenger carries both clamps of every dropper: half of a span's to each support
    assert d1.reaction_A_N - d0.reaction_A_N == pytest.approx(
        (mm + mc) * base.gravity_m_s2 * base.n_droppers / 2, rel=1e-9)


# ---------------------------------------------------------------- a line with an overlap
def _overlap_line(h=0.25):
    """The paper's wires in 7 spans, a 3-span overlap at spans 3-5 (100-250 m), the default
    rise (both wires in running over the middle span, 150-200 m)."""
    from catenary_fe.params import OverlapParams

    cat = load_scenario(None).catenary
    return replace(cat, n_spans=7, element_length_m=h,
                   overlap=OverlapParams(first_span=3, n_spans=3, rise_m=()))


def test_overlap_path_on_one_wire_is_the_single_line_exactly():
    """The overlap's head (catenary_fe.elasticity.overlap_elasticity) given the paper's line
    with its one contact wire as the only wire: every figure equal to the single-line path,
    at 145 N (slackened droppers re-solved) and at 1 N."""
    from catenary_fe.elasticity import overlap_elasticity

    cat = load_scenario(None).catenary
    model, st, _ = static_catenary(cat)
    n = model.mesh.n_nodes
    one = replace(model, contact_wires=((0, n - 1, model.mesh.dof(np.arange(n), W_C),
                                         np.zeros(n)),))
    nodes = positions_in_spans(model, [cat.n_spans // 2], 0.25)
    for force in (145.0, 1.0):
        a = elasticity(model, nodes, force, st)
        b = overlap_elasticity(one, nodes, force, st)
        assert np.array_equal(a.elasticity_m_N, b.elasticity_m_N)
        assert np.array_equal(a.nonlinear, b.nonlinear)
        assert np.array_equal(a.slack_droppers, b.slack_droppers)
        assert np.all(b.force_A_N == force) and np.all(b.wires_touched == 1)
        assert a.nonlinear.any() == (force == 145.0)  # both branches exercised


def test_overlap_head_on_two_wires_by_hand():
    """In the overlap's middle span the head touches both contact wires. By hand from two
    single-wire pushes (the wires' own elasticities e_A, e_B and rest heights z_A, z_B):
    two springs under one rigid head, F_A = (F e_B + z_B - z_A)/(e_A + e_B), the head at
    z_A + e_A F_A. And two equal catenaries in parallel: at the middle of the middle span
    half the elasticity of a span of one section alone."""
    cat = _overlap_line()
    model, st, _ = static_catenary(cat)
    per = int(round(cat.span_m / cat.element_length_m))
    (loA, _, wA, rA), (loB, _, wB, rB) = model.contact_wires
    F = 1.0
    mid = 3 * per + per // 2  # 175 m, the middle of the overlap
    for node in (3 * per + 33, mid, 4 * per - 21):  # 158.25, 175, 194.75 m
        r = elasticity(model, np.array([node]), F, st)
        assert r.wires_touched[0] == 2 and not r.nonlinear[0]
        dA, dB = int(wA[node - loA]), int(wB[node - loB])
        push = {}
        for d in (dA, dB):
            f = np.zeros(model.n_dof)
            f[d] = F
            push[d] = solve_static(model, f_ext=f, initial_active=st.active).u
        eA = (push[dA][dA] - st.u[dA]) / F
        eB = (push[dB][dB] - st.u[dB]) / F
        assert abs(push[dA][dB] - st.u[dB]) < 1e-3 * eA * F  # the two sections are apart
        zA, zB = rA[node - loA] + st.u[dA], rB[node - loB] + st.u[dB]
        fA = (F * eB + zB - zA) / (eA + eB)
        assert 0 < fA < F
        assert r.force_A_N[0] == pytest.approx(fA, rel=1e-6)
        assert r.elasticity_m_N[0] == pytest.approx((zA + eA * fA - min(zA, zB)) / F,
                                                    rel=1e-6)
    r = elasticity(model, np.array([mid, per + per // 2]), F, st)  # and span 2's middle
    assert r.force_A_N[0] == pytest.approx(F / 2, rel=1e-6)  # the mirror: an equal share
    assert r.elasticity_m_N[0] == pytest.approx(r.elasticity_m_N[1] / 2, rel=0.03)


def test_overlap_elasticity_table_and_far_from_it():
    """`pcsim elasticity` on an overlap line: the middle span counts its positions on both
    wires; span 1, two spans from the overlap, is the single 7-span line's to 1 %."""
    cat = _overlap_line()
    model, st, _ = static_catenary(cat)
    nodes = positions_in_spans(model, [0, 3], 0.25)
    r = elasticity(model, nodes, 145.0, st)
    s1, s4 = span_summary(r, 0, cat.span_m), span_summary(r, 3, cat.span_m)
    assert s4["shared_positions"] == s4["positions"]  # both wires at running height
    assert s1["shared_positions"] == 0
    single = replace(cat, overlap=None)
    m1, st1, _ = static_catenary(single)
    r1 = elasticity(m1, positions_in_spans(m1, [0], 0.25), 145.0, st1)
    e1 = span_summary(r1, 0, cat.span_m)
    assert s1["e_max_mm_N"] == pytest.approx(e1["e_max_mm_N"], rel=0.01)
    assert s1["non_uniformity"] == pytest.approx(e1["non_uniformity"], rel=0.01)


def test_overlap_head_on_two_wires_with_slackened_droppers():
    """1500 N at two points of the overlap's middle span slackens droppers under both
    wires: the share is then found by regula falsi on tension-only static solves. Check the
    answer by one more static solve with that share: both wires at the head's height (to
    1e-9 m), the head's rise the reported elasticity times F, and the share inside (0, F)."""
    cat = _overlap_line()
    model, st, _ = static_catenary(cat)
    per = int(round(cat.span_m / cat.element_length_m))
    (loA, _, wA, rA), (loB, _, wB, rB) = model.contact_wires
    F = 1500.0
    nodes = np.array([3 * per + per // 2, 3 * per + 37])  # 175 m, 159.25 m
    r = elasticity(model, nodes, F, st)
    assert r.nonlinear.all() and np.all(r.wires_touched == 2) and np.all(r.slack_droppers > 0)
    for i, node in enumerate(nodes):
        dA, dB = int(wA[node - loA]), int(wB[node - loB])
        fA = r.force_A_N[i]
        assert 0 < fA < F
        f = np.zeros(model.n_dof)
        f[dA], f[dB] = fA, F - fA
        sol = solve_static(model, f_ext=f, initial_active=st.active)
        zA = rA[node - loA] + sol.u[dA]
        zB = rB[node - loB] + sol.u[dB]
        assert abs(zA - zB) < 1e-9
        z0 = min(rA[node - loA] + st.u[dA], rB[node - loB] + st.u[dB])
        assert r.elasticity_m_N[i] * F == pytest.approx(zA - z0, rel=1e-6)
    r1 = elasticity(model, nodes, 1.0, st)  # all droppers taut
    assert np.all(r.elasticity_m_N > r1.elasticity_m_N)  # slack droppers soften the line
