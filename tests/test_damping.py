"""Global Rayleigh damping C = alpha*M + beta*K of the assembled catenary.

The global factors add to the per-wire ones; the global beta acts on the beams, supports,
arms, anchors and the taut droppers (a slack dropper loses its damping with its stiffness).
"""

from dataclasses import replace

import numpy as np
import pytest
from support.newmark_reference import assert_stepper_matches_reference

from catenary_fe.dynamic import Stepper
from catenary_fe.model import build_model
from catenary_fe.params import ContactParams
from catenary_fe.static import static_catenary, stiffness_with


def _damping(model, alpha, beta_wires, beta_d, taut):
    """The damping matrix written out from its definition, for the taut set given."""
    K_drop = stiffness_with(model, taut) - model.K_wires
    return (model.M.multiply(alpha[:, None]) + model.K_wires.multiply(beta_wires[:, None])
            + beta_d * K_drop).tocsr()


def test_global_factors_add_to_the_per_wire_ones(small_cat):
    cat = replace(small_cat, damping_mass_1_s=0.0125, damping_stiffness_s=1e-4)
    m = build_model(cat)
    msg = m.messenger_dofs()
    cw = m.contact_wire_dofs()
    assert m.mass_damping[msg] == pytest.approx(0.05 + 0.0125)  # paper messenger alpha 0.05
    assert m.mass_damping[cw] == pytest.approx(0.01 + 0.0125)
    assert np.all(m.stiffness_damping == 1e-4)
    assert m.dropper_damping_s == 1e-4
    off = build_model(replace(cat, damping_stiffness_droppers=False))
    assert off.dropper_damping_s == 0.0
    # with only global factors, the stepper's C is exactly alpha*M + beta*K (droppers in)
    bare = replace(cat, messenger=replace(cat.messenger, damping_mass_1_s=0.0),
                   contact_wire=replace(cat.contact_wire, damping_mass_1_s=0.0))
    mb = build_model(bare)
    s = Stepper(mb, 1e-3)
    diff = s.C - (0.0125 * mb.M + 1e-4 * mb.K)
    assert abs(diff).max() < 1e-12 * abs(s.C).max()


@pytest.mark.parametrize("on_droppers", [True, False])
def test_dropper_damping_matches_brute_force_through_slack_droppers(small_cat, on_droppers):
    """The Woodbury path removes a slack dropper's damping as well as its stiffness: the
    stepper agrees with a brute-force solve that rebuilds C for each dropper set, to
    round-off, through slack droppers and contact loss (a beta 20x the EN 50318 one makes
    the dropper term large enough to matter)."""
    beta = 2e-3
    cat = replace(small_cat, damping_mass_1_s=0.0125, damping_stiffness_s=beta,
                  damping_stiffness_droppers=on_droppers)
    model, st, _ = static_catenary(cat)
    dt = 1e-3
    s = Stepper(model, dt, st.u, contact=ContactParams())
    alpha, bw = model.mass_damping, model.stiffness_damping
    bd = model.dropper_damping_s
    assert bd == (beta if on_droppers else 0.0)

    def C_of(taut):
        return _damping(model, alpha, bw, bd, taut)

    assert_stepper_matches_reference(s, C_of, head_moves=False)


def test_global_keys_are_scenario_keys(paper_scenario):
    """The global pair is accepted on [catenary] (not mistaken for a misspelt
    dropper key) and reaches the model."""
    from orchestrator.scenario import apply_overrides

    sc = apply_overrides(paper_scenario, {"catenary.damping_mass_1_s": 0.0125,
                                          "catenary.damping_stiffness_s": 1e-4,
                                          "catenary.damping_stiffness_droppers": False,
                                          "catenary.element_length_m": 0.25})
    m = build_model(sc.catenary)
    assert m.mass_damping[m.contact_wire_dofs()] == pytest.approx(0.01 + 0.0125)
    assert m.stiffness_damping.max() == pytest.approx(1e-4)
    assert m.dropper_damping_s == 0.0
