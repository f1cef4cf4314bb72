"""The dispersion-corrected mass on the extra wires (stitch wires, an overlap's second
section, the auxiliary messenger: catenary_fe.dynamic.line_wires): each wire gets its own
tension and bending stencils, so its modes lose the trapezoidal rule's leading period error
as the main wires' do (tests/test_dynamic.py, the string test)."""

import dataclasses
import math

import numpy as np
import pytest
import scipy.sparse.linalg as spla
from test_stitch import _compound, _line

from catenary_fe.dynamic import (
    Stepper,
    dispersion_corrected_mass,
    frequency_error,
    line_wires,
)
from catenary_fe.model import build_model
from catenary_fe.params import OverlapParams
from catenary_fe.static import solve_static
from catenary_fe.wave import wire_only


def _wire_mode_error(model, w_dofs, dt, f_hz):
    """The rule's relative frequency error on the mode nearest ``f_hz`` of one wire alone
    (its own tension beam, ``K_wires`` and ``M`` restricted to its w and theta DOFs, the rest
    held): with the corrected mass, ``2/dt atan(w' dt/2)/w - 1`` (``w'`` the mode's
    frequency with M'), and with the consistent mass (the closed form ``frequency_error``).
    Returns (corrected, trapezoidal, f)."""
    d = np.sort(np.concatenate([w_dofs, w_dofs + 1]))
    K = model.K_wires[d][:, d].tocsc()
    M = model.M[d][:, d].tocsc()
    Mc = dispersion_corrected_mass(model, dt)[d][:, d].tocsc()
    w2, _ = spla.eigsh(K, k=1, M=M, sigma=(2 * math.pi * f_hz) ** 2)
    w = math.sqrt(w2[0])
    w2c, _ = spla.eigsh(K, k=1, M=Mc, sigma=w2[0])
    corrected = 2 / dt * math.atan(math.sqrt(w2c[0]) * dt / 2) / w - 1
    return corrected, frequency_error(w / (2 * math.pi), dt), w / (2 * math.pi)


def _order(hs, errs):
    return float(np.polyfit(np.log(hs), np.log(np.abs(errs)), 1)[0])


def test_stitch_wire_mode_loses_the_leading_period_error():
    """A mode of an 18 m stitch wire (bending-free, clamped at its ends to the messenger,
    no dropper masses) near 40 Hz, the mesh and the step refined together at c dt/h = 0.5
    on the messenger (0.3 on the stitch wire): the trapezoidal rule's error falls as dt^2
    (slope 2), the corrected mass's faster than dt^3 and under a tenth of the rule's; at
    0.0625 m under 2 % of it. The stencil leaves the wire's two end elements uncorrected
    (dispersion_corrected_mass), a share of order h/L of the tension energy on a short wire
    (observed slope 3.2, ratio 8 %, 3.6 %, 1.6 %); without the stencil on the stitch wire
    the ratio would be 1."""
    c_m = math.sqrt(15000.0 / 0.605)
    hs, cm, tr = (0.25, 0.125, 0.0625), [], []
    for h in hs:
        cat = _line(bending=1e-6, element_length_m=h, dropper_weight_N=0.0,
                    dropper_clamp_mass_messenger_kg=0.0, dropper_clamp_mass_contact_kg=0.0)
        model = build_model(cat)
        stitch = [d for kind, _, d in line_wires(model) if kind == "stitch wire"]
        assert len(stitch) == 3  # one at each inner support of the 4 spans
        e, t, f = _wire_mode_error(model, stitch[1], 0.5 * h / c_m, 40.0)
        assert f == pytest.approx(39.6, abs=0.1)  # the same mode on every mesh
        cm.append(e)
        tr.append(t)
        assert abs(e) < 0.1 * abs(t)
    assert 1.95 < _order(hs, tr) < 2.05
    assert _order(hs, cm) > 3.0
    assert abs(cm[-1]) < 0.02 * abs(tr[-1])


def test_overlap_second_section_wire_mode_loses_the_leading_period_error(paper_scenario):
    """Section B's contact wire of a 5-span line with a 3-span overlap: extra DOFs through
    the overlap, main DOFs after the cut, one wire. Its mode near 40 Hz (bending-free, no
    droppers or registration arms: catenary_fe.wave.wire_only), mesh and step refined
    together at c dt/h = 0.5 on the messenger: the corrected mass's error is the rule's
    times about (k h)^2/12 (within a factor 2: the wire's end elements, of order h/L) and
    falls faster than dt^3.4 (observed 3.6); with the stencil on the main DOFs alone, the
    three overlap spans (60 % of the wire) would keep the rule's error."""
    cat0 = paper_scenario.catenary
    c_m = math.sqrt(cat0.messenger.tension_N / cat0.messenger.mass_per_length_kg_m)
    c_c = math.sqrt(cat0.contact_wire.tension_N / cat0.contact_wire.mass_per_length_kg_m)
    hs, cm, tr = (0.25, 0.125, 0.0625), [], []
    for h in hs:
        cat = dataclasses.replace(wire_only(cat0), n_spans=5, element_length_m=h,
                                  overlap=OverlapParams(first_span=2, n_spans=3, rise_m=()))
        model = build_model(cat)
        b_contact = [d for kind, _, d in line_wires(model) if kind == "contact wire"][1]
        assert model.mesh.dofmap.node_of(b_contact[0]) == model.mesh.overlap.first_node
        e, t, f = _wire_mode_error(model, b_contact, 0.5 * h / c_m, 40.0)
        kh = 2 * math.pi * f / c_c * h
        assert kh**2 / 12 * abs(t) < abs(e) < 2 * kh**2 / 12 * abs(t)
        cm.append(e)
        tr.append(t)
    assert 1.95 < _order(hs, tr) < 2.05
    assert _order(hs, cm) > 3.4


@pytest.mark.parametrize("which", ["stitch", "auxiliary", "overlap"])
def test_stepper_takes_the_corrected_mass_on_lines_with_extra_wires(paper_scenario, which):
    """Stitched, compound and overlap lines step with the corrected mass (they were refused):
    the mass differs from the consistent one on every wire, extra ones included, keeps the
    total mass, and a step from the static state stays at rest."""
    if which == "overlap":
        cat = dataclasses.replace(paper_scenario.catenary, n_spans=5, element_length_m=0.25,
                                  overlap=OverlapParams(first_span=2, n_spans=3, rise_m=()))
    elif which == "stitch":
        cat = _line()
    else:
        cat = _compound()
    model = build_model(cat)
    dt = 5e-4
    Mc = dispersion_corrected_mass(model, dt)
    extra = [d for kind, _, d in line_wires(model)[2:]]
    assert extra
    for d in extra:  # the stencil reached every extra wire's inner nodes
        inner = d[2:-2]
        assert np.all(Mc.diagonal()[inner] < model.M.diagonal()[inner])
    one = np.ones(model.n_dof)
    assert float(one @ (Mc @ one)) == pytest.approx(float(one @ (model.M @ one)), rel=1e-12)
    st = solve_static(model)
    s = Stepper(model, dt, st.u, integrator="corrected-mass")
    for _ in range(5):
        s.step()
    assert np.max(np.abs(s.u - st.u)) < 1e-9


def test_every_scheme_and_the_reference_step_with_the_default(paper_scenario):
    """The default reaches the stepper of the monolithic reference and of every coupling
    scheme (both build it from the scenario, orchestrator.coupling.setup.new_stepper): on
    the paper line at 0.25 m, the corrected mass at 0.5 ms; with the integrator given as
    'trapezoidal', the rule with the consistent mass at the same step."""
    from orchestrator.coupling import prepare
    from orchestrator.coupling.setup import new_stepper
    from orchestrator.scenario import apply_overrides

    sc = apply_overrides(paper_scenario, {"catenary.element_length_m": 0.25,
                                          "catenary.n_spans": 4,
                                          "simulation.eval_first_span": 2,
                                          "simulation.eval_last_span": 3})
    s = new_stepper(prepare(sc))
    assert (s.dt, s.integrator) == (5e-4, "corrected-mass")
    assert np.array_equal(s.M.toarray(), dispersion_corrected_mass(s.model, 5e-4).toarray())
    trap = new_stepper(prepare(apply_overrides(sc, {"simulation.integrator": "trapezoidal"})))
    assert (trap.dt, trap.integrator) == (5e-4, "trapezoidal")
    assert (trap.M != s.M).nnz > 0
