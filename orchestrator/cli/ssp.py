"""Interoperability subcommands: export-ssp, ssp-compare (and `pcsim run FILE.ssp`)."""

from __future__ import annotations

from pathlib import Path

from catenary_fe.errors import InputError
from orchestrator.cli.common import add_json_arg, add_scenario_args, check_speed, scenario_from_args
from orchestrator.results.stats import FORCE_STAT_KEYS
from orchestrator.results.tables import format_table


def register(sub) -> None:
    p = sub.add_parser(
        "export-ssp", help="write the coupled system (pantograph + catenary FMUs, and the "
        "vehicle FMU with a [vehicle]) as SSP 1.0",
        description="Build the scenario's catenary as an FMU and write FILE.ssp: the "
        "pantograph and catenary FMUs (and, with a [vehicle], the vehicle FMU: its roof "
        "motion to the pantograph's base inputs, the base force back with vehicle.reaction, "
        "the track from the vehicle FMU's own generator parameters), their connections with "
        "units, the parameter values and the run's stop time. "
        "`pcsim run FILE.ssp` runs it with pcsim's master; `pcsim ssp-compare FILE.ssp` "
        "also runs it on OSP libcosim and compares.")
    add_scenario_args(p)
    p.add_argument("--out", required=True, metavar="FILE.ssp", help="the package to write")
    p.add_argument("--speed", type=float, default=None, metavar="KMH",
                   help="running speed in km/h (default: simulation.speed_kmh)")
    p.set_defaults(func=cmd_export_ssp, table=table_export_ssp)

    p = sub.add_parser(
        "ssp-compare", help="run an SSP package with pcsim's master and with libcosim",
        description="Runs FILE.ssp with pcsim's FMU-system master (jacobi-held, and "
        "gauss-seidel where the package's connections are made for it) and with OSP libcosim "
        "(libcosimpy; its fixed-step algorithm is Jacobi with held inputs, jacobi-held) and "
        "prints the contact-force statistics of each and their differences.")
    p.add_argument("ssp", metavar="FILE.ssp")
    add_json_arg(p)
    p.set_defaults(func=cmd_ssp_compare, table=table_ssp_compare)


def cmd_export_ssp(args) -> dict:
    from orchestrator.interop.ssp import export_ssp

    check_speed(args.speed)
    sc = scenario_from_args(args)
    path = export_ssp(sc, Path(args.out), speed_kmh=args.speed)
    return {"ssp": str(path), "scenario": sc.source}


def table_export_ssp(r: dict) -> str:
    return f"wrote {r['ssp']} from {r['scenario']}"


def run_ssp_file(path: str, set_values: list[str], *, process: str | None = None) -> dict:
    """`pcsim run FILE.ssp`: the package with pcsim's master. Of the scenario keys only
    simulation.scheme (gauss-seidel or jacobi-held) and simulation.macro_step_s apply;
    ``process`` is --fmu-process (default "auto": a child process for any FMU but pcsim's
    built-in ones)."""
    from orchestrator.cli.common import parse_set_args
    from orchestrator.fmi.system import SCHEMES, scheme_problem
    from orchestrator.interop.ssp import run_ssp

    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: no such SSP package")
    sets = parse_set_args(set_values or [])
    bad = [f"--set {k}: not used by an SSP run (only simulation.scheme and "
           "simulation.macro_step_s are)" for k in sets
           if k not in ("simulation.scheme", "simulation.macro_step_s")]
    scheme = sets.get("simulation.scheme")
    if scheme is not None and scheme not in SCHEMES:
        bad.append("--set " + scheme_problem(scheme, "simulation.scheme"))
    step = sets.get("simulation.macro_step_s")
    if step is not None and not (isinstance(step, (int, float)) and step > 0):
        bad.append(f"--set simulation.macro_step_s={step}: must be a step > 0 s")
    if bad:
        raise InputError(bad)
    r = run_ssp(p, scheme=scheme, step_s=step, process=process or "auto")
    r.pop("time_series")
    return r


def table_ssp_run(r: dict) -> str:
    rows = [[k, r[k]] for k in FORCE_STAT_KEYS]
    return (f"{r['ssp']}: pcsim master, {r['scheme']}, step {r['macro_step_s']:g} s; "
            f"{r['simulated_s']:.2f} s simulated in {r['wall_s']:.1f} s\ncontact force over "
            f"{r['window_m'][0]:g}-{r['window_m'][1]:g} m:\n"
            + format_table(["statistic", "N"], rows, floatfmt="{:.2f}"))


def cmd_ssp_compare(args) -> dict:
    from orchestrator.interop.libcosim import available, run_ssp_libcosim
    from orchestrator.interop.ssp import package_schemes, run_ssp

    p = Path(args.ssp)
    if not p.is_file():
        raise InputError(f"{p}: no such SSP package")
    why = available()
    if why:
        raise InputError(f"ssp-compare: {why} (pip install 'pcsim[interop]')")
    runs = {"pcsim jacobi-held": run_ssp(p, scheme="jacobi-held")}
    if "gauss-seidel" in package_schemes(p):
        runs["pcsim gauss-seidel"] = run_ssp(p, scheme="gauss-seidel")
    runs["libcosim"] = run_ssp_libcosim(p)
    for r in runs.values():
        r.pop("time_series")
    ref = runs["pcsim jacobi-held"]
    diff = {k: 100.0 * (runs["libcosim"][k] - ref[k]) / abs(ref[k]) if ref[k] else None
            for k in FORCE_STAT_KEYS}
    return {"ssp": str(p), "runs": runs, "libcosim_vs_pcsim_jacobi_held_pct": diff}


def table_ssp_compare(r: dict) -> str:
    names = list(r["runs"])
    rows = [[k] + [r["runs"][n][k] for n in names]
            + ["-" if r["libcosim_vs_pcsim_jacobi_held_pct"][k] is None
               else f"{r['libcosim_vs_pcsim_jacobi_held_pct'][k]:+.4f}"]
            for k in FORCE_STAT_KEYS]
    return format_table(["statistic"] + names + ["libcosim vs pcsim jacobi-held %"], rows,
                        floatfmt="{:.3f}")
