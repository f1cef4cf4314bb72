"""Writing a scenario: the TOML-shaped table of a :class:`Scenario` and TOML text.

:func:`scenario_table` is the inverse of the loader (``parse_scenario(scenario_table(sc))``
gives ``sc`` back); :func:`toml_text` is pcsim's one TOML writer (tomli-w: the standard
library reads TOML but does not write it), used for scenario files and every other TOML
file pcsim writes; :func:`scenario_text` is the scenario a run folder keeps.
"""

from __future__ import annotations

import copy
from dataclasses import fields, is_dataclass
from pathlib import Path
from typing import Any

import tomli_w

from orchestrator.scenario.load import load_scenario, read_builtin
from orchestrator.scenario.schema import (
    PantographEntry,
    Scenario,
    as_written,
    builtin_name,
    is_builtin,
)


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
            elif isinstance(v, tuple) and v and is_dataclass(v[0]):  # [[catenary.spans]]
                out[f.name] = [walk(e) for e in v]
            elif isinstance(v, tuple) and not v and f.name in ("pantographs", "spans",
                                                                 "curves", "tunnels"):
                continue
            elif isinstance(v, tuple):
                out[f.name] = list(v)
            elif isinstance(v, dict):
                out[f.name] = dict(v)
            else:
                out[f.name] = v
        return out

    out = walk(sc)
    for name in ("time_step_s", "integrator"):  # what 'auto' gave is written back as 'auto'
        out["simulation"][name] = as_written(sc.simulation, name)
    return out


def entry_table(e: PantographEntry) -> dict[str, Any]:
    """A ``[[pantographs]]`` entry as written: its own keys (the rest follow
    ``[pantograph]``), with its name and offset."""
    return {**copy.deepcopy(e.given), "name": e.name, "offset_m": e.offset_m}


def toml_text(table: dict[str, Any]) -> str:
    """A TOML document of a table of strings, booleans, numbers, arrays and tables:
    values first, then each sub-table as a ``[a.b]`` section; arrays one item a line; an
    array of tables as inline tables when each fits on a line, else as ``[[a]]`` sections.
    ``tomllib.loads(toml_text(t)) == t`` for such a table (tuples come back as lists)."""
    return tomli_w.dumps(table)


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
