"""[[pantographs]] in scenario files: defaults from [pantograph], the FMU-switch rule,
extends, overrides, and one clean error per bad input naming the key."""

from __future__ import annotations

import pytest

from catenary_fe.errors import InputError
from orchestrator.scenario import (
    apply_overrides,
    load_scenario,
    pantograph_sections,
    parse_scenario,
    scenario_table,
)

LONG = """extends = "paper"
[catenary]
n_spans = 20
[simulation]
eval_first_span = 7
eval_last_span = 12
"""


def load(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return load_scenario(p)


def problems(tmp_path, text):
    with pytest.raises(InputError) as e:
        load(tmp_path, text)
    return e.value.problems


def test_one_pantograph_scenarios_unchanged(paper_scenario):
    assert paper_scenario.pantographs == ()
    assert pantograph_sections(paper_scenario) == [("pantograph", 0.0,
                                                    paper_scenario.pantograph)]


def test_entries_inherit_and_sort_by_offset(tmp_path):
    sc = load(tmp_path, LONG + """
[[pantographs]]
offset_m = 200
static_force_N = 120
[[pantographs]]
offset_m = 0
[[pantographs]]
name = "vendor"
offset_m = 100
fmu = "builtin:Panto3DOF_C"
""")
    names = [p.name for p in sc.pantographs]
    assert names == ["p2", "vendor", "p1"]  # leading first; default names by file place
    lead, vendor, trail = sc.pantographs
    assert lead.fmu == trail.fmu == sc.pantograph.fmu
    assert lead.parameters == sc.pantograph.parameters  # the same FMU twice: inherited
    assert trail.static_force_N == 120 and lead.static_force_N == 145
    assert vendor.parameters == {} and vendor.mapping == type(vendor.mapping)()  # other FMU
    # the table keeps each entry's own keys, so the rest keep following [pantograph]
    back = parse_scenario(scenario_table(sc), sc.source)
    assert back.pantographs == sc.pantographs
    more = apply_overrides(sc, {"pantograph.static_force_N": 150.0})
    assert [p.static_force_N for p in more.pantographs] == [150.0, 150.0, 120.0]


def test_extends_replaces_the_array_and_rebases_fmu_paths(tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "fmus").mkdir()
    (tmp_path / "fmus" / "x.fmu").write_bytes(b"")
    load(tmp_path, LONG + """
[[pantographs]]
offset_m = 0
[[pantographs]]
offset_m = 200
fmu = "fmus/x.fmu"
""", "parent.toml")
    child = load(tmp_path / "sub", '''extends = "../parent.toml"
[[pantographs]]
name = "only"
offset_m = 0
''', "child.toml")
    assert [p.name for p in child.pantographs] == ["only"]
    heir = load(tmp_path / "sub", 'extends = "../parent.toml"\n', "heir.toml")
    assert (tmp_path / "sub" / heir.pantographs[1].fmu).resolve() == \
        (tmp_path / "fmus" / "x.fmu").resolve()


def test_set_the_array_whole_not_by_index(tmp_path):
    sc = load(tmp_path, LONG + "[[pantographs]]\noffset_m = 0\n")
    two = apply_overrides(sc, {"pantographs": [{"offset_m": 0.0}, {"name": "t",
                                                                     "offset_m": 150.0}]})
    assert [p.offset_m for p in two.pantographs] == [0.0, 150.0]
    with pytest.raises(InputError) as e:
        apply_overrides(sc, {"pantographs.1.offset_m": 150})
    assert e.value.problems == [
        "--set pantographs.1.offset_m: 'pantographs' is an array of tables: set it whole, "
        "e.g. pantographs=[{offset_m=0}, {offset_m=200}] (a dotted key does not index into "
        "an array)"]


@pytest.mark.parametrize("entries, key, words", [
    ('[[pantographs]]\nname = "a"\noffset_m = 0\n[[pantographs]]\nname = "a"\n'
     'offset_m = 200\n', "pantographs[2].name", "already the name of pantographs[1]"),
    ('[[pantographs]]\noffset_m = 100\n[[pantographs]]\noffset_m = 200\n', "pantographs",
     "exactly one entry must have offset_m = 0"),
    ('[[pantographs]]\noffset_m = 0\n[[pantographs]]\noffset_m = -5\n',
     "pantographs[2].offset_m", "must be >= 0"),
    ('[[pantographs]]\noffset_m = 0\n[[pantographs]]\nname = "2nd car"\noffset_m = 20\n',
     "pantographs[2].name", "not a usable name"),
    ('[[pantographs]]\nname = "a"\n', "pantographs[1].offset_m", "required key is missing"),
    ('[[pantographs]]\noffset_m = 0\n[[pantographs]]\noffset_m = 300\n', "pantographs",
     "not before the evaluation window"),
    ('pantographs = 3\n', "pantographs", "expected an array of tables"),
])
def test_bad_entries_one_clean_error_each(tmp_path, entries, key, words):
    # top-level keys must precede the tables: put the entries first
    text = (entries + LONG) if entries.startswith("pantographs =") else (LONG + entries)
    probs = problems(tmp_path, text)
    assert len(probs) == 1, probs
    assert f"s.toml: {key}" in probs[0] and words in probs[0], probs[0]


def test_the_example_scenario_loads():
    from pathlib import Path

    sc = load_scenario(Path(__file__).resolve().parents[1] / "scenarios" /
                       "two_pantographs.toml")
    assert [(p.name, p.offset_m) for p in sc.pantographs] == [("leading", 0.0),
                                                             ("trailing", 200.0)]


def test_line_too_short_for_the_leading_pantograph(tmp_path):
    """The rearmost leaves the window (600 m) at 605 m; the leading one, 200 m ahead, then
    needs 805 m plus two elements of margin: 17 spans of 50 m."""
    sc = load(tmp_path, LONG + "[[pantographs]]\noffset_m = 0\n[[pantographs]]\n"
              "offset_m = 200\n")
    assert apply_overrides(sc, {"catenary.n_spans": 17}).catenary.n_spans == 17
    with pytest.raises(InputError) as e:
        apply_overrides(sc, {"catenary.n_spans": 16})
    assert len(e.value.problems) == 1
    assert e.value.problems[0].startswith("--set catenary.n_spans=16: the leading pantograph")
    assert "needs catenary.n_spans >= 17 (has 16)" in e.value.problems[0]
