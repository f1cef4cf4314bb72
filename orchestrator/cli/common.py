"""Shared pieces of the subcommands: the scenario argument and the options every command
spells the same (``--json``, ``--set``, ``--element-length``, ``--speed``'s check), and the
gathering of every input problem at once."""

from __future__ import annotations

import argparse

from orchestrator.scenario import Scenario, load_scenario

SET_HELP = ("set any scenario key (dotted, as in the error messages, e.g. "
            "simulation.time_step_s=0.0005; a table value such as pantograph.parameters={} "
            "replaces the whole table); repeatable, checked like the file and recorded in the "
            "run manifest")


def add_json_arg(p: argparse.ArgumentParser, help: str = "print machine-readable JSON"
                 ) -> None:
    """--json: print the command's result as JSON instead of its table."""
    p.add_argument("--json", action="store_true", help=help)


def add_set_arg(p: argparse.ArgumentParser, help: str = SET_HELP) -> None:
    """--set KEY=VALUE, repeatable, into ``args.set_values`` (see :func:`parse_set_args`)."""
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   dest="set_values", help=help)


def add_element_length_arg(p: argparse.ArgumentParser,
                           help: str = "override catenary.element_length_m (m)") -> None:
    """--element-length M into ``args.element_length`` (checked by
    :func:`scenario_from_args`)."""
    p.add_argument("--element-length", type=float, default=None, metavar="M", help=help)


def add_scenario_args(p: argparse.ArgumentParser, *, element_length: bool = True) -> None:
    """SCENARIO positional (optional: the built-in paper scenario), --json, --set and,
    unless ``element_length`` is false, --element-length."""
    p.add_argument("scenario", nargs="?", default=None, metavar="SCENARIO",
                   help="scenario TOML file (default: the built-in scenarios/paper.toml)")
    add_json_arg(p)
    add_set_arg(p)
    if element_length:
        add_element_length_arg(p)


def check_speed(speed_kmh: float | None) -> None:
    """--speed must be a finite positive number of km/h (None: the scenario's)."""
    import math

    from catenary_fe.errors import InputError

    if speed_kmh is not None and not (math.isfinite(speed_kmh) and speed_kmh > 0):
        raise InputError(f"--speed: must be a finite speed > 0 km/h, got {speed_kmh:g}")


def parse_set_args(items: list[str]) -> dict:
    """``['a.b=1', ...]`` -> ``{'a.b': 1}``; a malformed item is an InputError naming it."""
    from catenary_fe.errors import InputError
    from orchestrator.scenario import parse_value

    out, bad = {}, []
    for item in items:
        key, eq, text = item.partition("=")
        if not eq or not key.strip():
            bad.append(f"--set {item}: expected KEY=VALUE, e.g. simulation.speed_kmh=350")
            continue
        try:
            out[key.strip()] = parse_value(text.strip())
        except InputError as exc:
            bad.append(f"--set {key.strip()[:60]}: {exc}")
    if bad:
        raise InputError(bad)
    return out


def scenario_from_args(args) -> Scenario:
    sc = load_scenario(args.scenario)
    sets = getattr(args, "set_values", None)
    if sets:
        from orchestrator.scenario import apply_overrides

        sc = apply_overrides(sc, parse_set_args(sets))
    h = getattr(args, "element_length", None)
    if h is not None:
        from catenary_fe.errors import InputError

        if not (h > 0 and h < float("inf")):
            raise InputError(f"--element-length: must be a length > 0 m, got {h:g}")
        try:
            sc = sc.with_overrides(element_length_m=h)
        except InputError as exc:
            raise InputError([f"--element-length {h:g}: {p.split(': ', 2)[-1]}"
                              for p in exc.problems]) from None
    return sc


def collect(*checks):
    """Run each check (a callable); gather every InputError so all problems show at once.
    Returns the checks' results in order."""
    from catenary_fe.errors import InputError

    problems, results = [], []
    for check in checks:
        try:
            results.append(check())
        except InputError as exc:
            problems.extend(exc.problems)
            results.append(None)
    if problems:
        raise InputError(problems)
    return results
