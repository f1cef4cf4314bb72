"""The truth's own line (orchestrator/workflows/synth/line.py): dropper length errors drawn
from a distribution, a missing dropper, a raised support, and the hook that hands the
truth's catenary to the run set-up. The calibration's recovery of them is
tests/test_calibration_line_truths.py."""

from __future__ import annotations

import ast
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from catenary_fe.errors import InputError
from catenary_fe.mesh import W_C, W_M
from catenary_fe.static import static_catenary
from orchestrator.scenario import apply_overrides, load_scenario
from orchestrator.workflows.synth.effects import parse_effect
from orchestrator.workflows.synth.line import (
    check_line_truths,
    dropper_errors_m,
    line_equivalents,
    nearest_dropper,
    truth_line,
)

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def sc():
    return apply_overrides(load_scenario(ROOT / "scenarios" / "paper.toml"),
                           {"catenary.n_spans": 5, "simulation.eval_last_span": 4,
                            "catenary.element_length_m": 0.25})


@pytest.fixture(scope="module")
def plain(sc):
    model, st, _ = static_catenary(sc.catenary)
    return model, st


def _wire(model, u, which):
    return u[model.mesh.dof(np.arange(model.mesh.n_nodes), which)]


def test_missing_dropper_is_removed_with_its_stiffness_mass_and_weight(sc, plain):
    cat = sc.catenary
    m0, s0 = plain
    j, x = nearest_dropper(cat, 172.0)
    assert x == pytest.approx(150.0 + 22.75)  # the 4th dropper of the 4th span
    m, s, info = truth_line(cat, {"missing_dropper": {"x_m": 172.0}})
    assert info["missing_dropper"] == {"index": j, "x_m": x}
    assert m.n_droppers == m0.n_droppers - 1 == len(m.mesh.dropper_nodes)
    # the weight taken off the line is the dropper's (no clamps on the paper's line)
    assert np.sum(m.f_gravity) - np.sum(m0.f_gravity) == pytest.approx(cat.dropper_weight_N)
    dM = m0.M.sum() - m.M.sum()  # every row of M sums the mass on that DOF's translation
    assert dM == pytest.approx(cat.dropper_weight_N / cat.gravity_m_s2, rel=1e-9)
    # its stiffness k_d g g^T is gone: K differs from the plain one by exactly that
    g = np.zeros(m0.n_dof)
    g[m0.dropper_m_dof[j]], g[m0.dropper_c_dof[j]] = 1.0, -1.0
    assert g @ (m0.K - m.K) @ g == pytest.approx(4 * cat.dropper_stiffness_N_m)
    dc = _wire(m, s.u, W_C) - _wire(m0, s0.u, W_C)
    k = int(np.argmin(dc))
    assert m.mesh.x_m[k] == pytest.approx(x, abs=1.0)  # the wire dips where it hung
    assert -0.008 < dc[k] < -0.003, dc[k]  # a few mm (5.8 mm at 0.25 m in the docs)
    assert np.all(s.active)  # the other droppers stay taut


def test_raised_support_lifts_its_messenger_by_the_offset_and_no_other_support(sc, plain):
    cat = sc.catenary
    m0, s0 = plain
    m, s, info = truth_line(cat, {"support_height": {"x_m": 140.0, "offset_m": 0.02}})
    assert info["support"]["x_m"] == 150.0
    sup = m.mesh.support_nodes
    dm = _wire(m, s.u, W_M)[sup] - _wire(m0, s0.u, W_M)[sup]
    # a 1e7 N/m bracket against the wires' few 1e4 N/m: the anchor's rise within 1 %
    assert dm[3] == pytest.approx(0.02, rel=0.01)
    assert np.max(np.abs(np.delete(dm, 3))) < 2e-4  # the other brackets hardly move
    dc = _wire(m, s.u, W_C)[sup[3]] - _wire(m0, s0.u, W_C)[sup[3]]
    # the soft registration arm (213 N/m) rises with the droppers, less than the messenger
    assert 0.5 * 0.02 < dc < 0.02, dc


def test_a_stiffer_registration_arm_holds_its_support_nearer_its_anchor(sc, plain):
    """The truth's support stiffness: each spring its own factor. The arm's spring pulls
    the contact wire toward its anchor (u = 0): five times as stiff, the wire's static
    deflection there shrinks, the other supports hardly move, and the model's K differs
    by (f - 1) k at the arm's DOF alone."""
    cat = sc.catenary
    m0, s0 = plain
    m, s, info = truth_line(cat, {"support_stiffness": {
        "x_m": 152.0, "registration_arm_factor": 5.0, "messenger_support_factor": 1.0}})
    assert info["support_stiffness"]["x_m"] == 150.0
    sup = m.mesh.support_nodes
    D = (m.K - m0.K).tocoo()
    D.eliminate_zeros()
    assert D.row.tolist() == D.col.tolist() == [m.mesh.dof(sup[3], W_C)]
    assert D.data == pytest.approx([4.0 * cat.registration_arm_stiffness_N_m])
    u0, u1 = _wire(m0, s0.u, W_C)[sup], _wire(m, s.u, W_C)[sup]
    assert abs(u1[3]) < abs(u0[3])
    assert np.max(np.abs(np.delete(u1 - u0, 3))) < 0.1 * abs(u1[3] - u0[3])
    eq = line_equivalents({"support_stiffness": {"x_m": 152.0, "registration_arm_factor": 5.0,
                                                 "messenger_support_factor": 1.0}},
                          cat, (100.0, 200.0))["support_stiffness"]
    assert eq == {"effect": "support_stiffness", "x_m": 150.0, "factor": 5.0}
    assert check_line_truths({"support_stiffness": {"x_m": 2.0, "registration_arm_factor": 5.0,
                                                    "messenger_support_factor": 1.0}}, cat)


def test_dropper_errors_are_seeded_draws_about_the_per_position_bias(sc):
    cat = replace(sc.catenary, n_spans=2000)  # many spans: the distribution's moments
    p = {"sigma_m": 0.001, "bias_m": 0.006, "seed": 3}
    e = dropper_errors_m(p, cat)
    assert e.shape == (2000, cat.n_droppers)
    np.testing.assert_array_equal(e, dropper_errors_m(p, cat))
    assert not np.array_equal(e, dropper_errors_m({**p, "seed": 4}, cat))
    xi = np.asarray(cat.dropper_x_m) / cat.span_m
    bias = 0.006 * (2 * xi - 1)
    # the mean of 2000 draws lies within 4 standard errors of the bias, the spread at sigma
    assert np.max(np.abs(e.mean(axis=0) - bias)) < 4 * 0.001 / np.sqrt(2000)
    assert np.std(e - bias) == pytest.approx(0.001, rel=0.05)
    np.testing.assert_array_equal(dropper_errors_m({**p, "sigma_m": 0.0}, cat)[0], bias)


def test_dropper_pattern_equivalent_is_the_mean_over_the_recorded_spans(sc):
    cat = sc.catenary
    p = {"sigma_m": 0.001, "bias_m": 0.006, "seed": 3}
    e = dropper_errors_m(p, cat)
    eq = line_equivalents({"dropper_errors": p}, cat, (100.0, 200.0))["dropper_errors"]
    assert eq["effect"] == "dropper_pattern"
    np.testing.assert_allclose(eq["pattern_m"], e[[2, 3]].mean(axis=0))  # spans 3 and 4
    m, s, info = truth_line(cat, {"dropper_errors": p})
    m0, _, _ = static_catenary(cat)
    np.testing.assert_allclose(m.dropper_length_m - m0.dropper_length_m, e.ravel())


def test_prepare_runs_the_truths_line_and_refuses_another_mesh(sc):
    from orchestrator.coupling import prepare

    line = truth_line(sc.catenary, {"missing_dropper": {"x_m": 172.75}})[:2]
    setup = prepare(sc, 250.0, line=line)
    assert setup.model is line[0]
    np.testing.assert_array_equal(setup.u_gravity, line[1].u)
    finer = apply_overrides(sc, {"catenary.element_length_m": 0.125})
    with pytest.raises(InputError, match="element_length_m"):
        prepare(finer, 250.0, line=line)


def test_line_truth_options_are_checked_one_line_each(sc):
    with pytest.raises(InputError, match="integer"):
        parse_effect("dropper_errors:sigma_m=0.001,seed=1.5")
    with pytest.raises(InputError, match="needs x_m"):
        parse_effect("missing_dropper:")
    bad = check_line_truths({"support_height": {"x_m": 249.0, "offset_m": 0.2},
                             "missing_dropper": {"x_m": 400.0}}, sc.catenary)
    assert len(bad) == 3, bad
    assert any("anchored" in b for b in bad) and any("off the line" in b for b in bad)


def test_the_truth_line_imports_nothing_of_a_calibration_library():
    """The two sides share only the folder format: the truth's line is built from
    catenary_fe alone, not from the library's line effects."""
    tree = ast.parse((ROOT / "orchestrator/workflows/synth/line.py").read_text())
    mods = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    mods |= {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    assert all(m.startswith(("catenary_fe", "numpy", "scipy", "dataclasses", "__future__"))
               for m in mods), mods
