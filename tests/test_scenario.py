"""Scenario files: the paper scenario loads; bad input gives one clear message per problem."""

import math
import tomllib
from pathlib import Path

import pytest
from support.paths import ROOT

from catenary_fe.errors import InputError
from orchestrator.scenario import (
    apply_overrides,
    load_scenario,
    parse_scenario,
    scenario_table,
    schema_markdown,
)

PAPER = ROOT / "scenarios" / "paper.toml"


def paper_data():
    return tomllib.loads(PAPER.read_text())


def problems_of(data) -> list[str]:
    with pytest.raises(InputError) as exc:
        parse_scenario(data, "bad.toml")
    return exc.value.problems


def _leaves(table: dict, prefix: str = ""):
    for k, v in table.items():
        if isinstance(v, dict):
            yield from _leaves(v, f"{prefix}{k}.")
        else:
            yield f"{prefix}{k}", v


def test_paper_scenario_holds_what_the_file_writes(paper_scenario):
    """Every value of scenarios/paper.toml reaches the loaded scenario unchanged, and the
    wires' bending stiffness, which the file leaves out, is that of a round solid wire of
    the given area: EI = E pi d^4 / 64 with d = 2 sqrt(A / pi)."""
    table = scenario_table(paper_scenario)
    for key, value in _leaves(paper_data()):
        got = table
        for part in key.split("."):
            got = got[part]
        assert got == value, key
    for wire in (paper_scenario.catenary.messenger, paper_scenario.catenary.contact_wire):
        d = 2 * math.sqrt(wire.area_mm2 * 1e-6 / math.pi)
        assert wire.bending_stiffness == pytest.approx(
            wire.youngs_modulus_GPa * 1e9 * math.pi * d**4 / 64, rel=1e-12)


def test_builtin_is_the_shipped_file():
    assert load_scenario(None).catenary == load_scenario(PAPER).catenary


def test_misspelt_key_suggests_near_one():
    d = paper_data()
    d["catenary"]["span"] = d["catenary"].pop("span_m")
    p = problems_of(d)
    assert any("catenary.span: unknown key; did you mean 'span_m'" in m for m in p)
    assert any("catenary.span_m: required key is missing" in m for m in p)
    assert all(m.startswith("bad.toml: ") for m in p)


def test_all_problems_at_once():
    d = paper_data()
    d["catenary"]["messenger"]["tension_N"] = -5.0
    d["catenary"]["contact_wire"]["mass_per_length_kg_m"] = "heavy"
    d["catenary"]["dropper_x_m"] = [4.5, 11.25, 11.0, 60.0]
    d["simulation"]["schem"] = "jacobi"
    p = problems_of(d)
    text = "\n".join(p)
    assert "catenary.messenger.tension_N: must be > 0" in text
    assert "catenary.contact_wire.mass_per_length_kg_m: expected a number" in text
    assert "did you mean 'scheme'" in text
    assert "strictly increasing" in text and "inside the span" in text
    assert len(p) >= 5


@pytest.mark.parametrize("h, msg", [(0.07, "does not divide the span"),
                                    (0.5, "puts no node at the droppers")])
def test_element_length_checks(h, msg):
    d = paper_data()
    d["catenary"]["element_length_m"] = h
    assert any(msg in m and "catenary.element_length_m" in m for m in problems_of(d))


def test_wrong_types_and_choices():
    d = paper_data()
    d["catenary"]["n_spans"] = 2.5
    d["simulation"]["scheme"] = "newton"
    d["simulation"]["macro_step_s"] = 0.0015
    text = "\n".join(problems_of(d))
    assert "catenary.n_spans: expected an integer" in text
    assert "simulation.scheme: must be one of gauss-seidel, jacobi, iterative" in text


def test_macro_step_multiple():
    d = paper_data()
    d["simulation"]["time_step_s"] = 2.5e-4
    d["simulation"]["macro_step_s"] = 2.5 * d["simulation"]["time_step_s"]
    assert any("whole multiple" in m for m in problems_of(d))


def test_cli_bad_file_exit_2_no_traceback(run_cli, tmp_path: Path):
    bad = tmp_path / "s.toml"
    bad.write_text(PAPER.read_text().replace("span_m = 50.0", "span_mm = 50.0"))
    code, out, err = run_cli("static", bad, "--json")
    assert code == 2 and out == ""
    assert "Traceback" not in err
    assert f"{bad}: catenary.span_mm: unknown key; did you mean 'span_m'?" in err


def test_cli_unreadable_and_invalid_toml(run_cli, tmp_path: Path):
    code, _, err = run_cli("droppers", tmp_path / "missing.toml")
    assert code == 2 and "cannot read scenario file" in err
    f = tmp_path / "broken.toml"
    f.write_text("[catenary\nspan_m = 1")
    code, _, err = run_cli("droppers", f)
    assert code == 2 and "not valid TOML" in err


def test_docs_scenario_reference_up_to_date():
    assert (ROOT / "docs" / "scenario.md").read_text() == schema_markdown(), \
        "docs/scenario.md is stale: run `pcsim scenario-doc > docs/scenario.md`"


def test_every_shipped_scenario_loads():
    files = sorted((ROOT / "scenarios").glob("*.toml"))
    assert files
    for f in files:
        load_scenario(f)


def test_cross_checks_reported_with_other_problems():
    d = paper_data()
    d["catenary"]["span_mm"] = d["catenary"].pop("span_m")
    d["catenary"]["dropper_x_m"] = [4.5, 11.25, 11.0, 45.0]
    d["catenary"]["n_spans"] = 2
    d["pantograph"]["static_force_N"] = "x"
    text = "\n".join(problems_of(d))
    assert "span_mm: unknown key" in text and "strictly increasing" in text
    assert "eval_first_span/eval_last_span" in text and "static_force_N" in text


def test_lowpass_must_be_below_nyquist():
    d = paper_data()
    d["output"]["lowpass_hz"] = 600.0  # macro step 1 ms: Nyquist 500 Hz
    assert any("output.lowpass_hz" in m and "Nyquist" in m for m in problems_of(d))


def test_unknown_integrator_key_is_rejected():
    d = paper_data()
    d["simulation"]["hht_alpha"] = -0.1  # not offered: Newmark only (docs/model.md)
    assert any("simulation.hht_alpha: unknown key" in m for m in problems_of(d))


# --------------------------------------------------------------------------- --set overrides

def test_scenario_table_round_trips():
    from orchestrator.scenario import parse_scenario, scenario_table

    sc = load_scenario()
    assert parse_scenario(scenario_table(sc), sc.source) == sc


def test_set_overrides_any_key_and_is_recorded():
    from orchestrator.cli.common import parse_set_args
    from orchestrator.scenario import apply_overrides, scenario_overrides

    sc = apply_overrides(load_scenario(), parse_set_args(
        ["simulation.speed_kmh=350", "pantograph.parameters.m1=7",
         "catenary.messenger.tension_N=15000", "simulation.scheme=jacobi"]))
    assert sc.simulation.speed_kmh == 350.0 and sc.simulation.scheme == "jacobi"
    assert sc.pantograph.parameters["m1"] == 7.0
    assert sc.catenary.messenger.tension_N == 15000.0
    ov = scenario_overrides(sc)
    assert ov["simulation.speed_kmh"] == 350.0 and ov["simulation.scheme"] == "jacobi"


def test_set_errors_name_the_override_all_at_once():
    from orchestrator.cli.common import parse_set_args
    from orchestrator.scenario import apply_overrides

    with pytest.raises(InputError) as ei:
        apply_overrides(load_scenario(), parse_set_args(
            ["simulation.speed_kmh=abc", "simulation.sped_kmh=3"]))
    probs = ei.value.problems
    assert any(p.startswith("--set simulation.speed_kmh=abc: expected a number") for p in probs)
    assert any(p.startswith("--set simulation.sped_kmh=3: unknown key") for p in probs)
    with pytest.raises(InputError, match="expected KEY=VALUE"):
        parse_set_args(["nonsense"])


def test_set_table_value_replaces_the_table():
    from orchestrator.cli.common import parse_set_args
    from orchestrator.scenario import apply_overrides

    sc = load_scenario()
    assert sc.pantograph.parameters  # the paper's 3-DOF parameters
    cleared = apply_overrides(sc, parse_set_args(["pantograph.parameters={}"]))
    assert cleared.pantograph.parameters == {}
    one = apply_overrides(sc, parse_set_args(["pantograph.parameters={m1 = 7.0}"]))
    assert one.pantograph.parameters == {"m1": 7.0}
    # a single key still merges into the table
    merged = apply_overrides(sc, parse_set_args(["pantograph.parameters.m1=7"]))
    assert merged.pantograph.parameters["m1"] == 7.0 and len(merged.pantograph.parameters) > 1


def test_time_step_and_integrator_auto():
    """Not given (or 'auto'), the catenary step is the longest whole fraction of the macro
    step up to 0.5 ms that the corrected mass takes (c dt/h < sqrt(51/70) = 0.854 on every
    wire): with the paper's messenger (c = 152 m/s) 0.25 ms at 0.05 m (0.333 ms would be
    c dt/h = 1.01) and 0.5 ms at 0.25 m, also after an override of the element length; an
    explicit step or integrator is kept, a step too long for the corrected mass takes the
    trapezoidal rule, and the file written back says 'auto' again."""
    sc = load_scenario(PAPER)
    c_m = math.sqrt(sc.catenary.messenger.tension_N
                    / sc.catenary.messenger.mass_per_length_kg_m)
    assert 0.854 * 0.05 / c_m < 1e-3 / 3 and 0.854 * 0.05 / c_m > 2.5e-4
    sim = sc.simulation
    assert (sim.time_step_s, sim.integrator) == (2.5e-4, "corrected-mass")
    coarse = apply_overrides(sc, {"catenary.element_length_m": 0.25})
    assert (coarse.simulation.time_step_s, coarse.simulation.integrator) == \
        (5e-4, "corrected-mass")
    assert sc.with_overrides(element_length_m=0.25).simulation.time_step_s == 5e-4
    assert apply_overrides(coarse, {"simulation.macro_step_s": 5e-4}).simulation.time_step_s \
        == 5e-4
    assert apply_overrides(coarse, {"simulation.macro_step_s": 2e-3}).simulation.time_step_s \
        == 5e-4
    assert scenario_table(coarse)["simulation"]["time_step_s"] == "auto"
    assert scenario_table(coarse)["simulation"]["integrator"] == "auto"
    given = apply_overrides(sc, {"simulation.time_step_s": 1e-3})
    assert (given.simulation.time_step_s, given.simulation.integrator) == (1e-3, "trapezoidal")
    assert scenario_table(given)["simulation"]["time_step_s"] == 1e-3
    trap = apply_overrides(coarse, {"simulation.integrator": "trapezoidal"})
    assert (trap.simulation.time_step_s, trap.simulation.integrator) == (5e-4, "trapezoidal")
    with pytest.raises(InputError, match="simulation.time_step_s.*'auto'"):
        apply_overrides(sc, {"simulation.time_step_s": "fast"})
    with pytest.raises(InputError, match="simulation.time_step_s=-0.001: must be > 0"):
        apply_overrides(sc, {"simulation.time_step_s": -1e-3})
