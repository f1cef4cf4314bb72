"""`pcsim run`: the paper's contact-force study with the pantograph as an FMU."""

from __future__ import annotations

import sys
from pathlib import Path

from .cliutil import add_scenario_args, format_table, scenario_from_args


def register(sub) -> None:
    p = sub.add_parser(
        "run", help="co-simulate a pantograph FMU on the FE catenary (the main job)",
        description="Run the study of SCENARIO (default: the built-in paper scenario) at "
        "--speed: static presag, pantograph raised, settling, run with the speed ramp. "
        "Writes a run folder (time series, summary.json, plots, manifest) and prints the "
        "contact-force statistics over the evaluation window with the EN 50119 and UIC 799 "
        "checks.")
    add_scenario_args(p)
    p.add_argument("--speed", type=float, default=None, metavar="KMH",
                   help="running speed in km/h (default: simulation.speed_kmh, 305)")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="parent folder of the run folder (default: output.directory)")
    p.add_argument("--fmu", default=None, metavar="PATH",
                   help="use this pantograph FMU instead of pantograph.fmu")
    p.add_argument("--reference", action="store_true",
                   help="run the monolithic reference (3-DOF pantograph inside the FE "
                   "system, no FMI) instead of the co-simulation")
    p.set_defaults(func=cmd_run, table=table_run)


def cmd_run(args) -> dict:
    from catenary_fe.errors import InputError

    from .run import execute_run

    sc = scenario_from_args(args)
    if args.speed is not None and not args.speed > 0:
        raise InputError(f"--speed: must be > 0 km/h, got {args.speed:g}")
    return execute_run(sc, speed_kmh=args.speed,
                       out_parent=Path(args.out) if args.out else None,
                       fmu_override=args.fmu, show_progress=not args.json,
                       argv=["pcsim", *sys.argv[1:]], reference=args.reference)


def _fmt(v):
    return "-" if v is None else (f"{v:.1f}" if isinstance(v, float) else str(v))


def table_run(r: dict) -> str:
    lines = [f"run folder: {r['run_dir']}", f"pantograph: {r['fmu']}",
             f"{r['speed_kmh']:.0f} km/h, {r['scheme']}, macro step {r['macro_step_s']:g} s, "
             f"time step {r['time_step_s']:g} s, {r['n_dof']} DOF; "
             f"{r['simulated_s']:.2f} s simulated in {r['wall_s']:.1f} s "
             f"(real-time factor {r['real_time_factor']:.2f})"]
    if r["status"] != "completed":
        lines.append(f"status: {r['status']}")
    if "mean_N" in r:
        w0, w1 = r["window_m"]
        rows = [[k, _fmt(r[k]), _fmt(r["unfiltered"][k])] for k in
                ("mean_N", "std_N", "stat_max_N", "stat_min_N", "max_N", "min_N",
                 "loss_of_contact_pct")]
        lines.append(f"\ncontact force over {w0:g}-{w1:g} m (filtered {r['lowpass_hz']:g} Hz "
                     "/ unfiltered):")
        lines.append(format_table(["statistic", "filtered", "unfiltered"], rows))
        lines.append("\nuplift at the supports: " + ", ".join(
            f"{s['x_m']:g} m: {s['max_uplift_mm']:.1f}" for s in r["uplift_per_support"])
            + " mm")
        lines.append("\nchecks:")
        for c in r["criteria"]:
            mark = {True: "pass", False: "FAIL", None: "n/a"}[c["passed"]]
            lines.append(f"  {mark:4}  {c['name']} ({c['standard']}): {_fmt(c['value'])} "
                         f"{c['unit']}, limit {_fmt(c['limit'])}")
    return "\n".join(lines)
