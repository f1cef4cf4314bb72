"""Two pantographs through the co-simulation master: every scheme agrees with the
monolithic reference as a one-pantograph run does (the bound of tests/test_cosim.py, per
pantograph), the same FMU twice and two different FMUs, and the run inputs of both
pantographs checked together."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from catenary_fe.errors import InputError
from orchestrator.coupling import prepare, run_cosim, run_monolithic
from orchestrator.results.stats import contact_statistics, lowpass_zero_phase
from orchestrator.run import check_run_inputs
from orchestrator.scenario import apply_overrides, load_scenario

ROOT = Path(__file__).resolve().parents[1]
# a short line: the leading pantograph 50 m ahead starts before the window (100-200 m)
SHORT = {"catenary.element_length_m": 0.25, "catenary.n_spans": 8,
         "simulation.eval_first_span": 3, "simulation.eval_last_span": 4,
         "output.plots": False}
TWO = [{"name": "leading", "offset_m": 0.0}, {"name": "trailing", "offset_m": 50.0}]


def scenario(pantographs=TWO, **sim):
    return apply_overrides(load_scenario(), {**SHORT, "pantographs": pantographs,
                                             **{f"simulation.{k}": v for k, v in sim.items()}})


def cosim(sc):
    setup, paths, fmus, z_offs = check_run_inputs(sc)
    try:
        return setup, run_cosim(setup, fmus, z_offset_m=z_offs,
                                source=[f"the pantograph FMU {p.name}" for p in paths])
    finally:
        fmus.close()


@pytest.fixture(scope="module")
def reference():
    setup = prepare(scenario())
    return setup, run_monolithic(setup)


def within_coupling_error(ref, r, setup, i, factor):
    """As tests/test_cosim.py's bound, for pantograph i: the RMS force difference against
    the monolithic reference within ``factor`` times the order-2 extrapolation's residual
    k_c * d3z of that pantograph's head, and under 1 % of its std."""
    F, F_ref = r.pcol(i, "contact_force_N"), ref.pcol(i, "contact_force_N")
    x = r.pcol(i, "x_m")
    w = (x >= setup.window_m[0]) & (x <= setup.window_m[1])
    k_c = setup.scenario.contact.stiffness_N_m
    d3z = np.diff(r.pcol(i, "head_z_m"), 3)[w[3:]]
    residual_N = k_c * float(np.sqrt(np.mean(d3z**2)))
    rms_dF = float(np.sqrt(np.mean((F - F_ref)[w] ** 2)))
    assert 0 < rms_dF < factor * residual_N, (i, rms_dF, residual_N)
    dFf = lowpass_zero_phase(F - F_ref, 1.0 / r.macro_step_s, 20.0)[w]
    s_ref = contact_statistics(ref.col("t_s"), x, F_ref, setup.window_m, 20.0)
    s = contact_statistics(r.col("t_s"), x, F, setup.window_m, 20.0)
    assert abs(s["std_N"] - s_ref["std_N"]) <= np.sqrt(np.mean(dFf**2))
    assert rms_dF < 0.01 * s_ref["std_N"]
    return rms_dF / residual_N


def test_reference_records_both(reference):
    setup, ref = reference
    assert ref.pantograph_names == ("leading", "trailing")
    assert "trailing.contact_force_N" in ref.columns
    x0, x1 = ref.pcol(0, "x_m"), ref.pcol(1, "x_m")
    assert np.allclose(x0 - x1, 50.0)
    assert setup.pantographs[1].z_head0_m != setup.pantographs[0].z_head0_m


@pytest.mark.parametrize("scheme, factor", [("gauss-seidel", 2.0), ("jacobi", 3.0)])
def test_schemes_agree_with_the_monolithic_reference(reference, scheme, factor):
    """The same FMU twice (two instances): each pantograph within the one-pantograph
    bound (Gauss-Seidel 2, Jacobi 3 times the extrapolation residual)."""
    setup_ref, ref = reference
    setup, r = cosim(scenario(scheme=scheme))
    assert r.pantograph_names == ("leading", "trailing")
    ratios = [within_coupling_error(ref, r, setup, i, factor) for i in range(2)]
    print(scheme, "rms dF / residual:", [f"{q:.2f}" for q in ratios])


@pytest.mark.slow
def test_iterative_converges_on_both_forces(reference):
    setup_ref, ref = reference
    setup, r = cosim(scenario(scheme="iterative"))
    assert r.not_converged_steps == 0 and 1 < r.iterations_mean < 10
    for i in range(2):
        within_coupling_error(ref, r, setup, i, 2.0)


@pytest.mark.slow
def test_two_different_fmus_vendor_c_on_the_trailing_car():
    """The trailing pantograph as the vendor-style C FMU (kN, vendor names, through its own
    mapping in its [[pantographs]] entry): the same model, so the run equals the one with
    our FMU twice to round-off (the bound of tests/test_cosim.py's one-pantograph
    comparison: 1e-7 N)."""
    vendor = tomllib.loads((ROOT / "scenarios" / "vendor_c3dof.toml").read_text())
    trail = {"name": "trailing", "offset_m": 50.0, **vendor["pantograph"]}
    _, same = cosim(scenario())
    setup, mixed = cosim(scenario([TWO[0], trail]))
    assert setup.scenario.pantographs[1].fmu == "builtin:Panto3DOF_C"
    assert setup.scenario.pantographs[0].fmu == "builtin:Pantograph3DOF"
    for i in range(2):
        dF = np.max(np.abs(same.pcol(i, "contact_force_N") - mixed.pcol(i, "contact_force_N")))
        assert dF < 1e-7, (i, dF)


def test_inputs_of_both_pantographs_reported_together():
    bad = [{"name": "leading", "offset_m": 0.0, "parameters": {"m1": -6.0}},
           {"name": "trailing", "offset_m": 50.0, "fmu": "no_such.fmu"}]
    with pytest.raises(InputError) as e:
        check_run_inputs(scenario(bad))
    text = "\n".join(e.value.problems)
    assert "pantographs[1] (leading): " in text and "m1" in text
    assert "pantographs[2].fmu: no FMU file at" in text
    with pytest.raises(InputError) as e:
        check_run_inputs(scenario(), fmu_override="x.fmu")
    assert any(p.startswith("--fmu: ") and "give each its fmu" in p for p in e.value.problems)
    with pytest.raises(InputError) as e:  # effects model one pantograph's ports
        check_run_inputs(apply_overrides(scenario(),
                                         {"effects.wire_irregularity.amplitude_m": 0.001}))
    assert any("effects: [effects] supports one pantograph" in p for p in e.value.problems)


@pytest.mark.parametrize("args, what", [
    (["sweep", "{s}", "--speeds", "250", "300", "--out", "{o}"], "pcsim sweep"),
    (["synth-measurement", "{s}", "--speeds", "250", "--out", "{o}"],
     "pcsim synth-measurement"),
    (["export-ssp", "{s}", "--out", "{o}/x.ssp"], "export-ssp"),
    (["build-fmu", "--kind", "catenary", "{s}", "--out", "{o}"], "build-fmu --kind catenary"),
    (["coupling-study", "{s}"], "pcsim coupling-study"),
    (["validate", "--case", "paper", "--set", "pantographs=[{{offset_m=0}}, {{offset_m=50}}]",
      "--out", "{o}"], "pcsim validate"),
])
def test_one_pantograph_commands_refuse_several_cleanly(run_cli, tmp_path, args, what):
    s = ROOT / "scenarios" / "two_pantographs.toml"
    code, out, err = run_cli(*[a.format(s=s, o=tmp_path) for a in args])
    assert code == 2 and "Traceback" not in err
    assert f"{what} supports one pantograph" in err, err
