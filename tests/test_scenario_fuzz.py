"""Property-based tests: random bytes, mangled TOML and random values at random
keys give a clean InputError or a valid scenario, never another exception, and a scenario
that loads comes back unchanged from its table (what a run folder writes); a scenario that
loads can be prepared (static states on a small line) or is refused with a PcsimError.

Derandomized so the suite is reproducible; explore with more examples by raising
PCSIM_FUZZ_EXAMPLES (the examples are cheap: parse only, or one static solve)."""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from support.paths import ROOT

from catenary_fe.errors import InputError, PcsimError
from orchestrator.scenario import apply_overrides, load_scenario, parse_scenario, scenario_table

PAPER_TEXT = (ROOT / "scenarios" / "paper.toml").read_text()
N = int(os.environ.get("PCSIM_FUZZ_EXAMPLES", "0"))


def fuzz(n: int):
    return settings(max_examples=N or n, derandomize=not N, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow])


def _leaf_keys(table, prefix=""):
    out = []
    for k, v in table.items():
        key = f'{prefix}"{k}"' if "." in k else f"{prefix}{k}"
        out += _leaf_keys(v, key + ".") if isinstance(v, dict) else [key]
    return out


PAPER = load_scenario()
KEYS = _leaf_keys(scenario_table(PAPER)) + ["extends", "catenary.spn_m", "simulation.x.y",
                                            "pantograph.mapping.head_displacement_offset_m"]

toml_values = st.recursive(
    st.one_of(st.integers(), st.integers(min_value=-2**70, max_value=2**70),
              st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=20),
              st.booleans(), st.sampled_from(["builtin:paper", "paper", "../x.toml", "", "\x00"])),
    lambda inner: st.one_of(st.lists(inner, max_size=4),
                            st.dictionaries(st.text(max_size=8), inner, max_size=3)),
    max_leaves=6)


def _round_trips(sc) -> bool:
    """The scenario's table, parsed again, gives the scenario back (but its origin)."""
    back = parse_scenario(scenario_table(sc))
    return replace(back, source=sc.source, extends_chain=sc.extends_chain) == sc


def _load_bytes(raw: bytes):
    with tempfile.TemporaryDirectory() as d:
        f = Path(d) / "s.toml"
        f.write_bytes(raw)
        try:
            return load_scenario(f)
        except InputError as exc:
            assert exc.problems and all(isinstance(p, str) and p for p in exc.problems)
            assert all(p.startswith(str(f)) or p.startswith("builtin:") for p in exc.problems)
            return None


@fuzz(40)
@given(st.one_of(st.binary(max_size=200), st.text(max_size=200).map(str.encode)))
def test_random_bytes_give_a_clean_error(raw):
    _load_bytes(raw)


@fuzz(40)
@given(st.lists(st.tuples(st.integers(0, len(PAPER_TEXT)), st.integers(0, 40),
                          st.text(max_size=12)), min_size=1, max_size=4))
def test_mangled_paper_text_gives_a_clean_error_or_a_scenario(edits):
    text = PAPER_TEXT
    for pos, cut, insert in edits:  # delete `cut` characters at `pos`, insert some text
        text = text[:pos] + insert + text[pos + cut:]
    sc = _load_bytes(text.encode("utf-8", "surrogatepass"))
    assert sc is None or _round_trips(sc)


@fuzz(100)
@given(st.dictionaries(st.sampled_from(KEYS), toml_values, min_size=1, max_size=3))
def test_random_values_at_random_keys_give_a_clean_error_or_a_scenario(overrides):
    try:
        sc = apply_overrides(PAPER, overrides)
    except InputError as exc:
        assert exc.problems and all("Traceback" not in p for p in exc.problems)
        return
    assert _round_trips(sc)


@fuzz(60)
@given(st.lists(st.one_of(st.text(max_size=30),
                          st.builds(lambda k, v: f"{k}={v}", st.sampled_from(KEYS),
                                    st.text(max_size=12))), min_size=1, max_size=3))
def test_random_set_arguments_give_a_clean_error_or_a_scenario(items):
    from orchestrator.cli.common import parse_set_args

    try:
        apply_overrides(PAPER, parse_set_args(items))
    except InputError as exc:
        assert exc.problems and all(p.startswith(("--set ", "builtin:")) for p in exc.problems)


# A small line for the expensive side: 3 spans of 0.25 m elements, one static solve each.
# the step given as a number (the shipped scenario's is 'auto'), so that it is fuzzed too
SMALL = apply_overrides(PAPER, {"catenary.n_spans": 3, "catenary.element_length_m": 0.25,
                                "simulation.eval_first_span": 2,
                                "simulation.eval_last_span": 2,
                                "simulation.time_step_s": 5e-4})
def _value(table, key):
    node = table
    for part in key.replace('"', "").split("."):
        node = node[part]
    return node


NUMERIC = [k for k in _leaf_keys(scenario_table(SMALL))
           if k.split(".")[0] in ("catenary", "contact", "pantograph", "simulation")
           and isinstance(_value(scenario_table(SMALL), k), float)
           and not k.startswith("pantograph.parameters")]


@fuzz(25)
@given(st.dictionaries(st.sampled_from(NUMERIC),
                       st.one_of(st.floats(-3, 3).map(lambda e: 10.0 ** e),
                                 st.sampled_from([0.0, -1.0])), min_size=1, max_size=3))
def test_random_physical_values_prepare_or_fail_cleanly(factors):
    """Each chosen value is multiplied by a factor from 1e-3 to 1e3 (or set to 0 / made
    negative): the scenario is refused, or it comes back unchanged from its table and its
    static states come out finite, or the model says why it cannot be built. Never a
    traceback, never a silent NaN."""
    from orchestrator.coupling import prepare

    table = scenario_table(SMALL)
    new = {k: _value(table, k) * f if f > 0 else f for k, f in factors.items()}
    try:
        sc = apply_overrides(SMALL, new)
    except InputError:
        return
    assert _round_trips(sc)
    try:
        setup = prepare(sc)
    except PcsimError:
        return
    assert np.all(np.isfinite(setup.u_lift)) and math.isfinite(setup.z_head0_m)
    assert setup.t_end_s > 0 and math.isfinite(setup.t_end_s)


def test_fuzz_keys_cover_the_schema():
    assert "catenary.messenger.tension_N" in KEYS and 'pantograph.parameters.m1' in KEYS
    assert "catenary.span_m" in NUMERIC and "simulation.time_step_s" in NUMERIC


def test_the_small_line_prepares():
    """The base of the expensive property is sound: unchanged, the small line prepares, so
    a refusal there comes from the values the property changed."""
    from orchestrator.coupling import prepare

    setup = prepare(SMALL)
    assert np.all(np.isfinite(setup.u_lift)) and math.isfinite(setup.z_head0_m)
    assert setup.t_end_s > 0


# Depth and width: a key nested at any depth, in a file or as --set, any number of
# unknown keys, and an extends chain of any length give a clean error or a scenario.
@fuzz(25)
@given(st.integers(1, 3000), st.sampled_from(["file", "set", "set_value"]))
def test_keys_at_any_depth_give_a_clean_error(depth, where):
    from orchestrator.cli.common import parse_set_args

    parts = ["simulation"] + ["a"] * (depth - 1)
    if where == "file":
        sc = _load_bytes(f'extends = "paper"\n{".".join(parts)} = 1\n'.encode())
        assert sc is None
        return
    items = ([f"{'.'.join(parts)}=1"] if where == "set" else
             ["simulation=" + "{a=" * depth + "1" + "}" * depth])
    try:
        apply_overrides(PAPER, parse_set_args(items))
    except InputError as exc:
        assert exc.problems and all(p.startswith("--set ") for p in exc.problems)
        assert depth <= 20 or len(exc.problems) == 1  # too deep: one message, no walk
    else:
        raise AssertionError("an unknown key was accepted")


@fuzz(15)
@given(st.integers(0, 3000), st.sampled_from(["simulation", "catenary", ""]))
def test_any_number_of_unknown_keys_gives_one_problem_each(n, section):
    head = f"[{section}]\n" if section else ""
    raw = ('extends = "paper"\n' + head + "".join(f"zz{i} = {i}\n" for i in range(n))).encode()
    with tempfile.TemporaryDirectory() as d:
        f = Path(d) / "s.toml"
        f.write_bytes(raw)
        try:
            load_scenario(f)
        except InputError as exc:
            assert len(exc.problems) == n and all("unknown key" in p for p in exc.problems)
        else:
            assert n == 0


@fuzz(10)
@given(st.integers(1, 120))
def test_extends_chains_of_any_length_give_a_clean_error_or_a_scenario(n):
    with tempfile.TemporaryDirectory() as d:
        for i in range(n):
            (Path(d) / f"c{i}.toml").write_text(f'extends = "c{i + 1}.toml"\n' if i < n - 1
                                                else 'extends = "paper"\n')
        try:
            sc = load_scenario(Path(d) / "c0.toml")
        except InputError as exc:
            assert n > 50 and len(exc.problems) == 1 and "longer than 50" in exc.problems[0]
        else:
            assert n <= 50 and len(sc.extends_chain) == n
