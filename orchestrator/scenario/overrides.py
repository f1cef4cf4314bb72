"""Command-line overrides: ``--set KEY=VALUE`` applied to a scenario, and read back.

:func:`apply_overrides` sets dotted keys (``simulation.speed_kmh``,
``pantograph.parameters."panto.m1"``) on a loaded scenario and checks the result exactly as
the loader checks a file; :func:`scenario_overrides` gives, for the run manifest, the keys
whose value differs from the scenario's file.
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import fields, is_dataclass, replace
from typing import Any

from catenary_fe.errors import InputError
from orchestrator.scenario.load import (
    MAX_KEY_DEPTH,
    check_key_depth,
    load_scenario,
    merge_tables,
    parse_scenario,
)
from orchestrator.scenario.schema import Scenario, SimulationSection, as_written
from orchestrator.scenario.write import entry_table, scenario_table


def split_dotted_key(key: str) -> list[str]:
    """``'pantograph.parameters."panto.m1"'`` -> ``['pantograph', 'parameters', 'panto.m1']``
    (TOML's dotted-key syntax: a quoted part may contain dots)."""
    parts, buf, quoted = [], "", False
    for ch in key.strip():
        if ch == '"':
            quoted = not quoted
        elif ch == "." and not quoted:
            parts.append(buf.strip())
            buf = ""
        else:
            buf += ch
    parts.append(buf.strip())
    if quoted or any(not p for p in parts):
        raise ValueError(f"'{key}' is not a dotted key such as simulation.speed_kmh")
    return parts


def parse_value(text: str) -> Any:
    """A command-line value as TOML reads it (``305``, ``true``, ``[1, 2]``, ``"x"``); text
    that is not a TOML value is taken as a string (``gauss-seidel``)."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text
    except RecursionError:  # inline tables or arrays nested thousands deep
        raise InputError(f"the value {text[:40]}... nests too deeply; a scenario's keys nest "
                         f"at most {MAX_KEY_DEPTH} levels") from None


def apply_overrides(sc: Scenario, overrides: dict[str, Any], *,
                    origin: str = "--set") -> Scenario:
    """A copy of ``sc`` with dotted keys set to new values, validated exactly like a file
    (unknown keys, types, ranges, cross-key checks). A table value replaces the whole table
    (``pantograph.parameters={}`` clears it); values merge like an extending file's. Every
    problem is reported at once as ``{origin} KEY=VALUE: ...``; problems not tied to one
    override name the scenario file.

    Arrays of tables (``[[pantographs]]``) are set whole, as an array of inline tables
    (``pantographs=[{offset_m=0}, {offset_m=200}]``): a dotted key does not index into an
    array."""
    data = scenario_table(sc)
    errors: list[str] = []
    keys: dict[str, str] = {}  # dotted key as parse_scenario names it -> the user's spelling
    layer: dict[str, Any] = {}  # the overrides as a table, merged like an extending file
    for key, value in overrides.items():
        try:
            parts = split_dotted_key(key)
        except ValueError as exc:
            errors.append(f"{origin} {key}: {exc}")
            continue
        if len(parts) > MAX_KEY_DEPTH:
            errors.append(f"{origin} {'.'.join(parts[:6])}...: a dotted key of {len(parts)} "
                          f"parts; a scenario's keys nest at most {MAX_KEY_DEPTH} levels")
            continue
        if isinstance(value, dict):
            try:
                check_key_depth({parts[-1]: value}, f"{origin} {key[:60]}")
            except InputError as exc:
                errors += exc.problems
                continue
        node, base = layer, data
        for i, part in enumerate(parts[:-1]):
            base = base.get(part) if isinstance(base, dict) else None
            if isinstance(base, list) and base and isinstance(base[0], dict):
                errors.append(f"{origin} {key}: '{'.'.join(parts[:i + 1])}' is an array of "
                              f"tables: set it whole, e.g. {'.'.join(parts[:i + 1])}="
                              "[{offset_m=0}, {offset_m=200}] (a dotted key does not index "
                              "into an array)")
                break
            if base is not None and not isinstance(base, dict) or \
                    not isinstance(node.setdefault(part, {}), dict):
                errors.append(f"{origin} {key}: '{'.'.join(parts[:i + 1])}' is a value, not a "
                              "table")
                break
            node = node[part]
        else:
            node[parts[-1]] = value
            keys[".".join(parts)] = f"{key}={_show(value)}"
    if errors:
        raise InputError(errors)
    merged = merge_tables(data, layer)
    for key, value in overrides.items():
        if isinstance(value, dict):  # KEY={...} sets the whole table (an extending file merges)
            *path, last = split_dotted_key(key)
            node = merged
            for part in path:
                node = node[part]
            node[last] = value
    try:
        out = parse_scenario(merged, sc.source)
    except InputError as exc:
        mapped = []
        for prob in exc.problems:
            body = prob[len(sc.source) + 2:] if prob.startswith(sc.source + ": ") else prob
            dotted = re.sub(r"\[\d+\]", "", body.split(":", 1)[0].replace('"', ""))
            # the override that gave the key, or the one that made the unknown table holding it
            owner = next((k for k in keys if dotted == k or dotted.startswith(k + ".")
                          or k.startswith(dotted + ".")), None)
            mapped.append(f"{origin} {keys[owner]}: {body.split(': ', 1)[-1]}" if owner
                          else prob)
        raise InputError(mapped) from None
    return replace(out, extends_chain=sc.extends_chain)


def _show(value: Any) -> str:
    return value if isinstance(value, str) else repr(value).replace("True", "true").replace(
        "False", "false")


def scenario_overrides(sc: Scenario) -> dict[str, Any]:
    """Dotted keys whose value in ``sc`` differs from the file it was loaded from, resolved
    through its ``extends`` chain (the command-line overrides), with the effective values;
    empty for an unmodified scenario."""
    if sc.source == "<memory>":
        return {}
    base = load_scenario(sc.source)
    out: dict[str, Any] = {}

    def walk(a, b, prefix):
        for f in fields(a):
            if f.metadata.get("internal"):
                continue
            va, vb = getattr(a, f.name), getattr(b, f.name)
            if isinstance(a, SimulationSection):  # 'auto' as written, not what it gave
                va, vb = as_written(a, f.name), as_written(b, f.name)
            key = f"{prefix}{f.name}"
            if f.name == "pantographs" and not prefix:
                ta, tb = ([entry_table(e) for e in x] for x in (va, vb))
                if ta != tb:  # an array of tables: set whole
                    out[key] = ta
                continue
            if is_dataclass(va):
                walk(va, vb, key + ".")
            elif isinstance(va, dict) and set(va) == set(vb):
                # same names (e.g. pantograph.parameters): the changed entries, one key each
                for k in va:
                    if va[k] != vb[k]:
                        out[f'{key}."{k}"' if "." in k else f"{key}.{k}"] = va[k]
            elif va != vb and isinstance(va, tuple) and va and is_dataclass(va[0]):
                # an array of tables ([[catenary.spans]], [[track.curves]]): set whole
                out[key] = [{g.name: getattr(e, g.name) for g in fields(e)
                             if getattr(e, g.name) is not None} for e in va]
            elif va != vb:
                out[key] = list(va) if isinstance(va, tuple) else va

    walk(sc, base, "")
    return out
