"""Scenario subcommands: `pcsim scenario-show` (a scenario as the run sees it, with its
extends chain resolved) and `pcsim scenario-doc` (the scenario file reference)."""

from __future__ import annotations

from orchestrator.cli.common import add_scenario_args, scenario_from_args


def register(sub) -> None:
    p = sub.add_parser("scenario-show", help="print a scenario with extends and --set resolved",
                       description="Print the scenario with every key written out: what it "
                       "inherits through extends, its own keys and the --set overrides, as "
                       "TOML (a file that stands alone) or, with --json, as a table.")
    add_scenario_args(p)
    p.set_defaults(func=cmd_scenario_show, table=table_scenario_show)

    p = sub.add_parser("scenario-doc", help="print the scenario file reference (Markdown)",
                       description="Print the scenario reference generated from the code "
                       "(this is docs/scenario.md).")
    p.set_defaults(func=cmd_scenario_doc)


def cmd_scenario_show(args) -> dict:
    from orchestrator.scenario import scenario_table

    sc = scenario_from_args(args)
    return {"source": sc.source, "extends": list(sc.extends_chain),
            "scenario": scenario_table(sc)}


def table_scenario_show(r: dict) -> str:
    from orchestrator.scenario import toml_text

    chain = " extends ".join([r["source"], *r["extends"]])
    return f"# {chain}\n{toml_text(r['scenario'])}".rstrip("\n")


def cmd_scenario_doc(args) -> None:
    from orchestrator.scenario import schema_markdown

    print(schema_markdown(), end="")
