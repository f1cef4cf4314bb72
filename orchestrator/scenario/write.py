"""Writing a scenario: the TOML-shaped table of a :class:`Scenario` and TOML text.

:func:`scenario_table` is the inverse of the loader (``parse_scenario(scenario_table(sc))``
gives ``sc`` back); :func:`toml_text` writes such a table as TOML text; :func:`scenario_text`
is the scenario a run folder keeps.
"""

from __future__ import annotations

import copy
import json
import re
from dataclasses import fields, is_dataclass
from pathlib import Path
from typing import Any

from orchestrator.scenario.load import load_scenario, read_builtin
from orchestrator.scenario.schema import PantographEntry, Scenario, builtin_name, is_builtin


def scenario_table(sc: Scenario) -> dict[str, Any]:
    """The TOML-shaped table of a scenario: ``parse_scenario(scenario_table(sc))`` gives
    ``sc`` back (arrays as lists, sub-sections as tables, internal fields and unset optional
    keys left out)."""

    def walk(obj) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for f in fields(obj):
            if f.metadata.get("internal"):
                continue
            v = getattr(obj, f.name)
            if v is None:
                continue
            if is_dataclass(v):
                out[f.name] = walk(v)
            elif isinstance(v, tuple) and v and isinstance(v[0], PantographEntry):
                out[f.name] = [entry_table(e) for e in v]
            elif isinstance(v, tuple) and not v and f.name == "pantographs":
                continue
            elif isinstance(v, tuple):
                out[f.name] = list(v)
            elif isinstance(v, dict):
                out[f.name] = dict(v)
            else:
                out[f.name] = v
        return out

    return walk(sc)


def entry_table(e: PantographEntry) -> dict[str, Any]:
    """A ``[[pantographs]]`` entry as written: its own keys (the rest follow
    ``[pantograph]``), with its name and offset."""
    return {**copy.deepcopy(e.given), "name": e.name, "offset_m": e.offset_m}


def _toml_key(k: str) -> str:
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else _toml_value(k)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"no TOML form for {type(v).__name__}")


def toml_text(table: dict[str, Any]) -> str:
    """A TOML document of a scenario-shaped table (values, arrays, nested tables)."""
    lines: list[str] = []

    def is_aot(v) -> bool:  # an array of tables
        return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)

    def section(t: dict, path: list[str], header: str | None = None) -> None:
        scalars = [(k, v) for k, v in t.items() if not isinstance(v, dict) and not is_aot(v)]
        subs = [(k, v) for k, v in t.items() if isinstance(v, dict)]
        if header or path and (scalars or not subs):
            lines.append("")
            lines.append(header or "[" + ".".join(_toml_key(p) for p in path) + "]")
        lines.extend(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in scalars)
        for k, v in subs:
            section(v, path + [k])
        for k, v in t.items():
            if is_aot(v):
                for item in v:
                    section(item, path + [k],
                            "[[" + ".".join(_toml_key(p) for p in path + [k]) + "]]")

    section(table, [])
    return "\n".join(lines).lstrip("\n") + "\n"


def scenario_text(sc: Scenario) -> str:
    """The scenario text a run folder keeps (the manifest's ``scenario.toml``): the file's
    own text when it extends nothing, else the fully resolved scenario as TOML with the
    chain in a comment, so that the copy stands alone. Command-line overrides are not in it
    (the manifest lists them: :func:`~orchestrator.scenario.overrides.scenario_overrides`)."""
    if sc.source == "<memory>":
        return ""
    if not sc.extends_chain:
        if is_builtin(sc.source):
            return read_builtin(builtin_name(sc.source).removesuffix(".toml")).decode("utf-8")
        return Path(sc.source).read_text(encoding="utf-8").removeprefix("\ufeff")
    base = load_scenario(sc.source)
    chain = " extends ".join([sc.source, *sc.extends_chain])
    return (f"# Resolved by pcsim: {chain}.\n# Every key is written out, so this copy stands "
            f"alone.\n" + toml_text(scenario_table(base)))
