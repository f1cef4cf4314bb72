"""Dropper design formulas (docs/references/paper.md, section 2)."""

import json

import numpy as np
import pytest
from support.paper_reference import SPEC1_DROPPER_LOAD_N, TABLE3_DROPPER_LENGTH_M

from catenary_fe.design import contact_wire_presag, design_droppers, dropper_loads, messenger_sag


def test_table3_lengths_and_loads(paper_scenario):
    d = design_droppers(paper_scenario.catenary)
    np.testing.assert_allclose(d.length_m, TABLE3_DROPPER_LENGTH_M, atol=0.5e-4)
    np.testing.assert_allclose(d.load_N, SPEC1_DROPPER_LOAD_N, atol=0.005)


def test_cli_droppers_json(run_cli):
    code, out, _ = run_cli("droppers", "--json")
    assert code == 0
    r = json.loads(out)
    assert [round(x["length_m"], 4) for x in r["droppers"]] == TABLE3_DROPPER_LENGTH_M
    assert r["encumbrance_m"] == 1.4 and r["presag_design_m"] == 0.025
    assert set(r["droppers"][0]) >= {"x_m", "length_m", "load_N"}


def test_loads_balance_the_span_weight(paper_scenario):
    """All droppers together carry the contact wire of one span plus their own weight:
    the presag kink terms cancel (telescoping)."""
    cat = paper_scenario.catenary
    d = design_droppers(cat)
    w_c = cat.contact_wire.mass_per_length_kg_m * cat.gravity_m_s2
    assert d.load_N.sum() == pytest.approx(w_c * cat.span_m + cat.n_droppers *
                                           cat.dropper_weight_N, rel=1e-12)


def test_odd_number_of_droppers_symmetric_by_hand():
    """Three droppers at 5, 25, 45 m on a 50 m span, zero presag, weightless droppers:
    end droppers carry w*(10+5)... by hand: F1 = w*(20/2 + 5) = 15 w, F2 = w*20, F3 = 15 w.
    Messenger: R_A = w_m*25 + (15w*45 + 20w*25 + 15w*5)/50; c at 25 m by moments."""
    x = np.array([5.0, 25.0, 45.0])
    w, wm, T, Tm, S = 10.0, 5.0, 20000.0, 14000.0, 50.0
    F = dropper_loads(x, S, w, T, np.zeros(3), 0.0)
    np.testing.assert_allclose(F, [15 * w, 20 * w, 15 * w])
    c, RA = messenger_sag(x, S, wm, Tm, F)
    assert RA == pytest.approx(wm * 25 + 25 * w)  # symmetric: half the total
    c2 = (RA * 25 - F[0] * 20 - wm * 25**2 / 2) / Tm
    assert c[1] == pytest.approx(c2)
    assert c[0] == pytest.approx(c[2])


def test_asymmetric_layout_by_hand():
    """Two droppers at 10 and 30 m on a 40 m span, level wire: F1 = w*(10 + 10),
    F2 = w*(10 + 10); messenger sag at 10 m: (R_A*10 - wm*50)/Tm."""
    x = np.array([10.0, 30.0])
    w, wm, T, Tm, S = 12.0, 6.0, 20000.0, 14000.0, 40.0
    F = dropper_loads(x, S, w, T, np.zeros(2), 1.0)
    np.testing.assert_allclose(F, [20 * w + 1.0, 20 * w + 1.0])
    c, RA = messenger_sag(x, S, wm, Tm, F)
    assert RA == pytest.approx(wm * 20 + F[0] * 30 / 40 + F[1] * 10 / 40)
    assert c[0] == pytest.approx((RA * 10 - wm * 50) / Tm)
    assert c[1] == pytest.approx((RA * 30 - F[0] * 20 - wm * 450) / Tm)


def test_zero_presag_gives_level_contact_wire(paper_scenario):
    from dataclasses import replace

    cat = replace(paper_scenario.catenary, presag_design_m=0.0)
    d = design_droppers(cat)
    assert np.all(d.presag_m == 0.0)
    # lengths then only follow the messenger sag: l = E - c
    np.testing.assert_allclose(d.length_m, cat.encumbrance_m - d.messenger_sag_m)


def test_presag_parabola_vertex():
    x = np.array([4.5, 25.0, 45.5])
    d = contact_wire_presag(x, 0.025)
    assert d[0] == 0 and d[-1] == 0
    assert d[1] == pytest.approx(0.025 * (1 - ((25 - 25) / 20.5) ** 2))
