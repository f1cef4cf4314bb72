"""Catenary subcommands: droppers, static, wave-speed, scenario-doc."""

from __future__ import annotations

from catenary_fe.design import design_droppers

from .cliutil import add_scenario_args, format_table, scenario_from_args


def register(sub) -> None:
    p = sub.add_parser("droppers", help="dropper lengths and loads of one span (SPEC 1)",
                       description="Dropper lengths, loads and presag of one span from the "
                       "design formulas (paper section 2, SPEC section 1).")
    add_scenario_args(p, element_length=False)
    p.set_defaults(func=cmd_droppers, table=table_droppers)

    p = sub.add_parser("scenario-doc", help="print the scenario file reference (Markdown)",
                       description="Print the scenario reference generated from the code "
                       "(this is docs/scenario.md).")
    p.set_defaults(func=cmd_scenario_doc)


def cmd_droppers(args) -> dict:
    sc = scenario_from_args(args)
    d = design_droppers(sc.catenary)
    return {
        "droppers": [
            {"x_m": float(x), "length_m": float(length), "load_N": float(f),
             "presag_m": float(p), "messenger_sag_m": float(c)}
            for x, length, f, p, c in zip(d.x_m, d.length_m, d.load_N, d.presag_m,
                                          d.messenger_sag_m)
        ],
        "encumbrance_m": d.encumbrance_m,
        "presag_design_m": d.presag_design_m,
        "messenger_reaction_N": d.reaction_A_N,
    }


def table_droppers(r: dict) -> str:
    rows = [[i + 1, d["x_m"], d["length_m"], d["load_N"], d["presag_m"] * 1e3,
             d["messenger_sag_m"] * 1e3] for i, d in enumerate(r["droppers"])]
    t = format_table(["dropper", "x m", "length m", "load N", "presag mm", "msg sag mm"], rows)
    return (f"{t}\nencumbrance {r['encumbrance_m']:g} m, design presag "
            f"{r['presag_design_m']:g} m, messenger reaction {r['messenger_reaction_N']:.2f} N")


def cmd_scenario_doc(args) -> None:
    from .scenario import schema_markdown

    print(schema_markdown(), end="")
