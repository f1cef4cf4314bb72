"""The dispersion-corrected mass in a run (simulation.integrator = "corrected-mass", the
default at 0.25 m through 'auto'): at twice the trapezoidal rule's former default step it
reaches the dt -> 0 statistics within the accuracy the default is meant to have
(docs/results.md section 7, studies/integrators.py); the step and integrator are set
explicitly here."""

import pytest

from orchestrator.coupling import prepare, run_monolithic
from orchestrator.results.summary import summarize
from orchestrator.scenario import apply_overrides


def _stats(sc, speed, dt, integrator):
    sc = apply_overrides(sc, {"catenary.element_length_m": 0.25,
                              "simulation.time_step_s": dt, "simulation.macro_step_s": dt,
                              "simulation.integrator": integrator, "output.plots": False})
    setup = prepare(sc, speed)
    return summarize(setup, run_monolithic(setup, record_every_s=1e-3))


@pytest.mark.slow
def test_corrected_mass_at_half_a_millisecond_matches_the_fine_reference(paper_scenario):
    """350 km/h, where loss of contact is steepest in the wave speed: the monolithic
    reference with the corrected mass at dt = 0.5 ms (two banded solves a millisecond)
    against the trapezoidal rule at 0.0625 ms (sixteen): the std within 1 % and the loss
    of contact within 0.3 points, the accuracy asked of the default; the
    trapezoidal rule at the same 0.5 ms misses both (std 3 % low, 1.3 points of loss of
    contact), so the check can fail."""
    ref = _stats(paper_scenario, 350.0, 6.25e-5, "trapezoidal")
    cm = _stats(paper_scenario, 350.0, 5e-4, "corrected-mass")
    tr = _stats(paper_scenario, 350.0, 5e-4, "trapezoidal")
    assert cm["std_N"] == pytest.approx(ref["std_N"], rel=0.01)
    assert abs(cm["loss_of_contact_pct"] - ref["loss_of_contact_pct"]) <= 0.3
    assert abs(tr["std_N"] / ref["std_N"] - 1) > 0.01
    assert abs(tr["loss_of_contact_pct"] - ref["loss_of_contact_pct"]) > 0.3


def test_corrected_mass_too_long_a_step_is_one_clean_error(paper_scenario, run_cli, tmp_path):
    """At 0.25 m a 2 ms step puts the messenger's Courant number at 1.2 (above 0.854):
    `pcsim run` reports it once, naming the key, without a traceback."""
    code, out, err = run_cli("run", "--reference", "--speed", "300", "--out", tmp_path,
                             "--set", "catenary.element_length_m=0.25",
                             "--set", "simulation.integrator=corrected-mass",
                             "--set", "simulation.time_step_s=0.002",
                             "--set", "simulation.macro_step_s=0.002")
    assert code != 0
    assert "simulation.integrator" in err and "Courant" in err
    assert "Traceback" not in err
