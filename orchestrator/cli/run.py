"""`pcsim run`: the paper's contact-force study with the pantograph as an FMU."""

from __future__ import annotations

import sys
from pathlib import Path

from orchestrator.cli.common import add_scenario_args, check_speed, collect, scenario_from_args
from orchestrator.results.stats import FORCE_KEYS
from orchestrator.results.tables import format_table


def register(sub) -> None:
    p = sub.add_parser(
        "run", help="co-simulate a pantograph FMU on the FE catenary (the main job)",
        description="Run the study of SCENARIO (default: the built-in paper scenario) at "
        "--speed: static presag, pantograph raised, settling, run with the speed ramp. "
        "Writes a run folder (time series, summary.json, plots, manifest) and prints the "
        "contact-force statistics over the evaluation window with the EN 50119 and UIC 799 "
        "checks (per pantograph when the scenario has several). With a [vehicle] section "
        "the pantograph stands on the vehicle FMU, stepped at the same macro step, its roof "
        "motion driving the pantograph's base (docs/vehicle.md). SCENARIO may also be an SSP "
        "package (SSP 1.0, e.g. written by `pcsim export-ssp`): it is then run with pcsim's "
        "FMU-system master, connections converted as the package says (units, linear "
        "transformations), FMUs other than pcsim's built-in ones in a child process "
        "(--fmu-process; only --set simulation.scheme=gauss-seidel|jacobi-held, where the "
        "package allows it, and simulation.macro_step_s apply).")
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
    p.add_argument("--fmu-process", choices=("auto", "in", "child"), default=None,
                   help="run the FMU in pcsim's process ('in') or in a child process "
                   "('child': a crash or hang of the FMU becomes a clean error); default: "
                   "pantograph.process ('auto': in-process for the built-in FMUs only)")
    p.add_argument("--check-convergence", action="store_true",
                   help="a discretisation check (time step and macro step only, not the "
                   "model or its tolerances): rerun at half the time step and half the macro "
                   "step (a second run folder) and report each statistic's change and "
                   "whether it is within the tolerance (summary.json: \"convergence\"); "
                   "for the verdict's margin against the line's tolerances use --band")
    p.add_argument("--band", action="store_true",
                   help="the verdict with its margin: after the run, a seeded ensemble of "
                   "band.members runs around it (speed, wire tensions, dropper lengths, "
                   "static force within the scenario's [band] tolerances; docs/band.md) on "
                   "Dask, each an ordinary run folder under <run folder>/members/; every "
                   "statistic with its band [low, high] and every check pass, fail or "
                   "marginal (band.json, band.png, summary.json: \"band\")")
    from orchestrator.distributed import add_cluster_args

    add_cluster_args(p, default_help="a local cluster, one worker per core; --band only")
    p.set_defaults(func=cmd_run, table=table_run)


def cmd_run(args) -> dict:
    from catenary_fe.errors import InputError
    from orchestrator.run import check_run_inputs, execute_run

    if args.scenario and str(args.scenario).endswith(".ssp"):  # an SSP package, not TOML
        from orchestrator.cli.ssp import run_ssp_file, table_ssp_run

        args.table = table_ssp_run
        return run_ssp_file(args.scenario, args.set_values, process=args.fmu_process)

    def scenario():
        sc = scenario_from_args(args)
        if args.fmu_process is not None:
            from orchestrator.scenario import apply_overrides

            sc = apply_overrides(sc, {"pantograph.process": args.fmu_process},
                                 origin="--fmu-process")
        return sc

    try:
        sc, _ = collect(scenario, lambda: check_speed(args.speed))
    except InputError as exc:
        problems = list(exc.problems)
        try:  # a loadable scenario: its FMU's checks join the list, so all show at once
            sc = scenario()
        except InputError:
            raise exc from None
        try:
            _, _, fmu, _ = check_run_inputs(sc, fmu_override=args.fmu,
                                            reference=args.reference)
            if fmu is not None:
                fmu.close()
        except InputError as more:
            problems += [q for q in more.problems if q not in problems]
        raise InputError(problems) from None
    band = getattr(args, "band", False)
    if band:
        from orchestrator.distributed import check_scheduler_address, check_workers
        from orchestrator.workflows.sweep.band import check_band_inputs, member_scenarios

        check_band_inputs(sc, reference=args.reference)
        check_workers(args.workers)
        if args.scheduler:
            check_scheduler_address(args.scheduler)
        member_scenarios(sc, args.speed)  # every member checked before anything runs
    elif args.workers is not None or args.scheduler is not None:
        raise InputError("--workers/--scheduler: only used with --band (a single run is "
                         "one process)")
    fine_sc = None
    if getattr(args, "check_convergence", False):
        from orchestrator.results.convergence import halved_step

        fine_sc = halved_step(sc)  # checked before anything runs
    run = dict(speed_kmh=args.speed, out_parent=Path(args.out) if args.out else None,
               fmu_override=args.fmu, show_progress=not args.json,
               argv=["pcsim", *sys.argv[1:]], reference=args.reference)
    summary = execute_run(sc, **run)
    if fine_sc is not None:
        summary = _add_convergence(summary, execute_run(fine_sc, **run))
    if band:
        from orchestrator.workflows.sweep import progress_printer, run_band

        run_band(sc, summary, speed_kmh=args.speed, fmu_override=args.fmu,
                 scheduler=args.scheduler, workers=args.workers,
                 worker_wait_s=args.worker_wait, argv=["pcsim", *sys.argv[1:]],
                 progress=None if args.json else progress_printer())
    return summary


def _add_convergence(summary: dict, fine: dict) -> dict:
    """The coarse run's summary with the comparison to the half-step run, also written to
    its summary.json (the fine run keeps its own folder and summary). With several
    pantographs each pantograph's statistics are compared (``"pantographs"``, one
    comparison each, the shared uplift in every one); the verdict is theirs together."""
    from orchestrator.results.convergence import compare_runs
    from orchestrator.results.store import write_json

    conv = compare_runs(summary, fine)
    conv["fine_run_dir"] = fine.get("run_dir")
    conv["fine_wall_s"] = fine.get("wall_s")
    summary["convergence"] = conv
    write_json(Path(summary["run_dir"]) / "summary.json", summary)
    return summary


def _fmt(v):
    return "-" if v is None else (f"{v:.1f}" if isinstance(v, float) else str(v))


_STAT_ROWS = FORCE_KEYS


def table_run(r: dict) -> str:
    lines = [f"run folder: {r['run_dir']}", f"pantograph: {r['fmu']}",
             f"{r['speed_kmh']:.0f} km/h, {r['scheme']}, macro step {r['macro_step_s']:g} s, "
             f"time step {r['time_step_s']:g} s"
             + (f" ({r['integrator']})" if r.get("integrator") else "")
             + f", {r['n_dof']} DOF; "
             f"{r['simulated_s']:.2f} s simulated in {r['wall_s']:.1f} s "
             f"(real-time factor {_fmt(r['real_time_factor'])})"]
    if r.get("effects"):
        lines.append("effects: " + "; ".join(
            f"{n} ({', '.join(f'{k} = {v:g}' for k, v in p.items())})"
            for n, p in r["effects"].items()))
    if r["status"] != "completed":
        lines.append(f"status: {r['status']}")
    for w in r.get("warnings", []):
        lines.append(f"warning: {w}")
    if "pantographs" in r:
        lines += _table_pantographs(r)
    elif "mean_N" in r:
        w0, w1 = r["window_m"]
        rows = [[k, _fmt(r[k]), _fmt(r["unfiltered"][k])] for k in _STAT_ROWS]
        lines.append(f"\ncontact force over {w0:g}-{w1:g} m (filtered {r['lowpass_hz']:g} Hz "
                     "/ unfiltered):")
        lines.append(format_table(["statistic", "filtered", "unfiltered"], rows))
        lines += _table_uplift(r)
        lines += _table_per_span(r)
        lines += _table_overlap(r)
        lines += _table_checks(r["criteria"])
    if "convergence" in r:
        lines.append("\n" + table_convergence(r["convergence"]))
    if "band" in r:
        lines.append("\n" + table_band(r["band"]))
    return "\n".join(lines)


def _fmt_band(s: dict) -> str:
    if s.get("low") is None:
        return "-"
    return f"[{_fmt(float(s['low']))}, {_fmt(float(s['high']))}]"


def table_band(b: dict) -> str:
    """The --band section: each statistic as value [low, high], each check's verdict."""
    st = b["settings"]
    head = (f"band: {b['members_in_band']} of {st['members']} members (seed {st['seed']}; "
            f"speed +-{st['speed_kmh']:g} km/h, tensions +-{st['tension_pct']:g} %, "
            f"droppers +-{st['dropper_mm']:g} mm, static force +-{st['static_force_pct']:g} "
            f"%), {b['status']}; verdict {b['verdict']}")
    if b.get("members_missing"):
        head += f"\n  {b['members_missing']} members did not complete (band.json says why)"
    rows = [[k, _fmt(s["value"]), _fmt_band(s)] for k, s in b["statistics"].items()]
    lines = [head, format_table(["statistic", "value", "band"], rows), "band checks:"]
    for c in b["checks"]:
        mark = {"pass": "pass", "fail": "FAIL", "marginal": "MARGINAL", None: "n/a"}[
            c["verdict"]]
        lines.append(f"  {mark:8}  {c['name']} ({c['standard']}): {_fmt(c['value'])} "
                     f"{_fmt_band(c)} {c['unit']}, limit {_fmt(c['limit'])}")
    lines.append(f"members: {Path(b['nominal_run_dir']) / 'members'}")
    return "\n".join(lines)


def _table_pantographs(r: dict) -> list[str]:
    """The statistics of several pantographs, a filtered and an unfiltered column each,
    the worst of each statistic, the shared uplift, and every check."""
    w0, w1 = r["window_m"]
    ps = r["pantographs"]
    lines = ["pantographs, leading first: " + ", ".join(
        p["name"] + ("" if i == 0 else f" ({p['offset_m']:.1f} m behind)")
        for i, p in enumerate(ps))]
    head = ["statistic"]
    for p in ps:
        head += [f"{p['name']} filtered", f"{p['name']} unfiltered"]
    rows = []
    for k in _STAT_ROWS + ("lateral_max_m", "n_samples"):
        row = [k]
        for p in ps:
            unf = p.get("unfiltered", {})
            v = p.get(k)
            row += [f"{v:.3f}" if k == "lateral_max_m" and v is not None else _fmt(v),
                    _fmt(unf.get(k)) if k in _STAT_ROWS else ""]
        rows.append(row)
    lines.append(f"\ncontact force over {w0:g}-{w1:g} m, per pantograph (filtered "
                 f"{r['lowpass_hz']:g} Hz / unfiltered):")
    lines.append(format_table(head, rows))
    for p in ps:
        if not p["reached"]:
            lines.append(f"{p['name']}: {p['note']}")
    if r.get("worst"):
        lines.append("worst over the pantographs: " + ", ".join(
            f"{k} {_fmt(w['value'])} ({w['pantograph']})" for k, w in r["worst"].items()))
    lines += _table_uplift(r)
    lines += _table_checks(r["criteria"])
    if "passed" not in r:
        lines.append("  (not judged as a whole: a pantograph did not reach the window's end)")
    return lines


def _table_uplift(r: dict) -> list[str]:
    if "uplift_per_support" not in r:
        return []
    return ["\nuplift at the supports: " + ", ".join(
        f"{s['x_m']:g} m: {s['max_uplift_mm']:.1f}" for s in r["uplift_per_support"])
        + " mm"]


def _table_per_span(r: dict) -> list[str]:
    """The contact force per span of a line given span by span (summary ``per_span``)."""
    if not r.get("per_span"):
        return []
    rows = [[s["span"], f"{s['from_m']:g}-{s['to_m']:g}", f"{s['contact_height_m'] * 1e3:+.0f}",
             f"{s['gradient'] * 1e3:+.2f}", _fmt(s["mean_N"]), _fmt(s["std_N"]),
             _fmt(s["max_N"]), _fmt(s["min_N"])] for s in r["per_span"]]
    return ["\ncontact force per span (filtered):",
            format_table(["span", "x m", "height mm", "gradient mm/m", "mean N", "std N",
                          "max N", "min N"], rows)]


def _table_overlap(r: dict) -> list[str]:
    """The contact force per section and over the overlap, and where each section's
    contact wire carried force (summary ``overlap``, a line with catenary.overlap)."""
    ov = r.get("overlap")
    if not ov:
        return []
    rows = [[s["part"], f"{s['from_m']:g}-{s['to_m']:g}", _fmt(s["mean_N"]), _fmt(s["std_N"]),
             _fmt(s["max_N"]), _fmt(s["min_N"])] for s in ov["per_section"]]
    wires = [[w["wire"], "-" if w["from_m"] is None else f"{w['from_m']:.1f}-{w['to_m']:.1f}",
              _fmt(w["max_N"]), f"{w['beyond_design_m']:.1f}"] for w in ov["wires"]]
    return [f"\ncontact force per section, overlap {ov['from_m']:g}-{ov['to_m']:g} m "
            "(filtered):",
            format_table(["part", "x m", "mean N", "std N", "max N", "min N"], rows),
            "\neach section's contact wire (unfiltered):",
            format_table(["wire", "in contact x m", "max N", "into its rising span m"],
                         wires)] + _table_pickup(ov.get("pickup"))


def _table_pickup(pk: dict | None) -> list[str]:
    """The hard-spot check of the overlap (summary ``overlap.pickup``)."""
    if not pk:
        return []
    lines = [f"\nhard-spot check: each wire met only where its design height is within "
             f"{pk['height_m'] * 1e3:.0f} mm of the running height ({pk['height_from']}): "
             f"A up to {pk['A_last_m']:.1f} m, B from {pk['B_first_m']:.1f} m"]
    for w in pk["wires"]:
        mark = "pass" if w["passed"] else "FAIL"
        if w["met_m"] is None:
            lines.append(f"  {mark:4}  wire {w['wire']}: never met")
            continue
        which = "left at" if w["wire"] == "A" else "first met at"
        lines.append(f"  {mark:4}  wire {w['wire']} {which} {w['met_m']:.1f} m, design height "
                     f"{w['design_height_m'] * 1e3:.0f} mm there"
                     + (f", {w['beyond_m']:.1f} m beyond its zone" if not w["passed"] else ""))
    if pk["design_gap_m"] > 0:
        lines.append(f"  the design leaves {pk['design_gap_m']:.1f} m where neither wire is "
                     "within the height: the head cannot pass from A to B inside the zones")
    return lines


def _table_checks(criteria: list[dict]) -> list[str]:
    lines = ["\nchecks:"]
    for c in criteria:
        mark = {True: "pass", False: "FAIL", None: "n/a"}[c["passed"]]
        lines.append(f"  {mark:4}  {c['name']} ({c['standard']}): {_fmt(c['value'])} "
                     f"{c['unit']}, limit {_fmt(c['limit'])}")
    return lines


def table_convergence(c: dict) -> str:
    """The --check-convergence section: each statistic at dt and dt/2 (per pantograph
    when the run has several)."""
    dt0, dt1 = c["time_step_s"]
    verdict = {True: "converged", False: "NOT converged", None: "cannot be judged"}
    head = (f"discretisation check, time-step convergence: dt {_fmt_s(dt0)} -> {_fmt_s(dt1)} "
            f"({verdict[c['converged']]}; tolerance {c['tolerance_pct']:g} %, loss of "
            f"contact {c['loss_tolerance_pct']:g} points); half-step run: "
            f"{c.get('fine_run_dir')}")
    if "pantographs" in c:
        return head + "".join(f"\n{p['name']} ({verdict[p['converged']]}):\n"
                              + _convergence_rows(p) for p in c["pantographs"])
    return head + "\n" + _convergence_rows(c)


def _convergence_rows(c: dict) -> str:
    rows = []
    for name, s in c["statistics"].items():
        rows.append([name, _fmt(s["coarse"]), _fmt(s["fine"]),
                     "-" if s["change"] is None else f"{s['change']:+.2f}",
                     "-" if s["change_pct"] is None else f"{s['change_pct']:+.2f}",
                     "-" if s["tolerance"] is None else f"{s['tolerance']:.2f}",
                     {True: "yes", False: "NO", None: "-"}[s["converged"]]])
    return format_table(["statistic", "dt", "dt/2", "change", "change %", "tolerance", "ok"],
                        rows)


def _fmt_s(v) -> str:
    return "-" if v is None else f"{v:g} s"

