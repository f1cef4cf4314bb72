"""Static FE catenary: closed forms, mesh convergence, and the paper's presag."""

import json
from dataclasses import replace

import numpy as np
import pytest
import scipy.sparse.linalg as spla
from support.paper_reference import PRESAG_DESIGN_M, PRESAG_FE_M

from catenary_fe.design import design_droppers
from catenary_fe.model import assemble_tensioned_beam, build_model
from catenary_fe.static import solve_static, span_presag, static_catenary


def pinned(K, f, n_el):
    """Remove the end displacement DOFs (w at node 0 and n_el) of a 2-DOF/node beam."""
    keep = np.setdiff1d(np.arange(K.shape[0]), [0, 2 * n_el])
    return K[keep][:, keep], f[keep], keep


def test_string_under_own_weight_parabolic_sag():
    """A (nearly) bending-free wire under its weight sags w*S^2/(8T) at mid-span, and
    the consistent-load FE solution is nodally exact for a string."""
    S, T, rho, n_el = 50.0, 20000.0, 1.334, 100
    K, _, f = assemble_tensioned_beam(n_el, S / n_el, 1e-9, T, rho)
    Kr, fr, keep = pinned(K, 9.81 * f, n_el)
    u = np.zeros(K.shape[0])
    u[keep] = spla.spsolve(Kr.tocsc(), fr)
    w = rho * 9.81
    x = np.linspace(0, S, n_el + 1)
    exact = -w * x * (S - x) / (2 * T)
    np.testing.assert_allclose(u[0::2], exact, atol=1e-9 * w * S**2 / T)
    assert -u[n_el] == pytest.approx(w * S**2 / (8 * T), rel=1e-9)


def tensioned_beam_midpoint(P, S, T, EI):
    """Pinned tensioned beam, point load P at mid-span: w = P/(2T) (S/2 - tanh(kS/2)/k)."""
    k = np.sqrt(T / EI)
    return P / (2 * T) * (S / 2 - np.tanh(k * S / 2) / k)


@pytest.mark.parametrize("EI", [37.5, 322.0, 5.0e4])
def test_tensioned_beam_point_load(EI):
    S, T, P, n_el = 10.0, 20000.0, 145.0, 200
    K, _, _ = assemble_tensioned_beam(n_el, S / n_el, EI, T, 1.0)
    f = np.zeros(K.shape[0])
    f[n_el] = P  # node n_el/2 -> DOF 2*(n_el/2) = n_el
    Kr, fr, keep = pinned(K, f, n_el)
    u = np.zeros(K.shape[0])
    u[keep] = spla.spsolve(Kr.tocsc(), fr)
    assert u[n_el] == pytest.approx(tensioned_beam_midpoint(P, S, T, EI), rel=1e-4)


def test_point_load_limits_string_and_beam():
    """The closed form itself: string (EI->0) P*S/(4T), beam (T->0) P*S^3/(48EI)."""
    assert tensioned_beam_midpoint(1.0, 10.0, 100.0, 1e-9) == pytest.approx(10 / 400, rel=1e-5)
    assert tensioned_beam_midpoint(1.0, 10.0, 1e-6, 100.0) == pytest.approx(1000 / 4800,
                                                                             rel=1e-5)


def test_force_balance_at_rest(paper_scenario):
    """Support reactions equal the total weight (droppers are internal forces)."""
    cat = paper_scenario.with_overrides(element_length_m=0.25, n_spans=4).catenary
    model = build_model(cat)
    st = solve_static(model)
    mesh = model.mesh
    w_total = -model.f_gravity[0::2].sum()  # vertical loads only (w DOFs are even)
    R = cat.messenger_support_stiffness_N_m
    total = -(R * st.u[mesh.dof(mesh.support_nodes, 0)]).sum()
    total -= cat.registration_arm_stiffness_N_m * st.u[mesh.dof(mesh.support_nodes, 2)].sum()
    total -= (cat.end_anchor_stiffness_N_m * st.u[mesh.dof(np.array([0, mesh.n_nodes - 1]),
                                                             0)]).sum()
    total -= (cat.end_anchor_stiffness_N_m * st.u[mesh.dof(np.array([0, mesh.n_nodes - 1]),
                                                             2)]).sum()
    assert total == pytest.approx(w_total, rel=1e-9)


def test_presag_mesh_convergence(paper_scenario):
    """Presag converges with element length at a fitted rate above 2.5 (3.0 measured)."""
    base = replace(paper_scenario.catenary, n_spans=3)
    hs = [0.25, 0.125, 0.0625]
    vals = []
    for h in hs + [0.015625]:
        cat = replace(base, element_length_m=h)
        model, st, _ = static_catenary(cat)
        vals.append(span_presag(model, st.u, 1)["presag_span_max_m"])
    err = np.abs(np.array(vals[:-1]) - vals[-1])
    rate = np.polyfit(np.log(hs), np.log(err), 1)[0]
    assert rate > 2.5, (err, rate)  # measured 3.0


def test_paper_presag_and_corrections(paper_scenario):
    """Paper's procedure: droppers stretch under load, so the FE presag at the droppers
    falls a few percent short of the design; the stretch correction brings it within
    0.5 % of the design at the droppers and the iteration to the design itself."""
    d_max = design_droppers(paper_scenario.catenary).presag_m.max()
    got = {}
    for mode in ("none", "stretch", "iterate"):
        cat = replace(paper_scenario.catenary, element_length_m=0.25,
                      dropper_length_correction=mode)
        model, st, _ = static_catenary(cat)
        got[mode] = span_presag(model, st.u, cat.n_spans // 2)["presag_max_m"]
        assert not (~st.active).any()  # no slack dropper at rest
    assert 0.95 * d_max < got["none"] < d_max
    assert abs(got["stretch"] / d_max - 1) < 0.005
    assert abs(got["iterate"] / d_max - 1) < 1e-4
    # The paper's FE presag (0.0247 m, printed to 3 digits: +-0.5e-4 m) is the design presag
    # at the droppers, not the uncorrected model's (3.5 % short): our iterated lengths meet
    # it within that rounding plus the iteration's own 1e-4 tolerance.
    assert abs(got["iterate"] - PRESAG_FE_M) <= 0.5e-4 + 1e-4 * d_max
    assert abs(got["none"] - PRESAG_FE_M) > 0.5e-4 + 1e-4 * d_max
    # ... which lies below the mid-span design value S/2000 (the droppers are not at
    # mid-span), by the design formula's own figure
    assert d_max < PRESAG_DESIGN_M


def test_cli_static_json(run_cli):
    code, out, _ = run_cli("static", "--element-length", "0.25", "--json")
    assert code == 0
    r = json.loads(out)
    for k in ("presag_max_m", "presag_design_m", "presag_error_pct", "n_dof",
              "element_length_m", "dropper_forces_N", "slack_droppers"):
        assert k in r
    assert r["n_dof"] == 4 * (10 * 200 + 1)
    assert r["element_length_m"] == 0.25 and r["slack_droppers"] == 0
    assert len(r["dropper_forces_N"]) == 8
    # FE dropper forces stay close to the design loads (within 3 %)
    np.testing.assert_allclose(r["dropper_forces_N"], r["design_dropper_loads_N"], rtol=0.03)


def test_registration_arm_mass_is_dynamic_only(paper_scenario):
    """The arm mass sits on the contact wire's vertical DOF at each support, nowhere else,
    and leaves the static equilibrium untouched (its weight is carried by the hinge)."""
    cat = paper_scenario.with_overrides(element_length_m=0.25, n_spans=3).catenary
    m_arm = 1.3
    base = build_model(cat)
    arm = build_model(replace(cat, registration_arm_mass_kg=m_arm))
    dM = (arm.M - base.M).tocoo()
    dM.eliminate_zeros()
    want = np.sort(base.mesh.dof(base.mesh.support_nodes, 2))
    assert np.array_equal(np.sort(dM.row), want) and np.array_equal(dM.row, dM.col)
    assert np.allclose(dM.data, m_arm, rtol=0, atol=1e-12)
    assert (arm.K != base.K).nnz == 0
    assert np.array_equal(arm.f_gravity, base.f_gravity)
    assert np.array_equal(solve_static(arm).u, solve_static(base).u)
