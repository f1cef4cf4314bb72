"""`pcsim coupling-study`: the co-simulation error against the macro step, per scheme."""

from __future__ import annotations

import sys

from orchestrator.cli.common import add_scenario_args, check_speed, scenario_from_args
from orchestrator.results.tables import format_table


def register(sub) -> None:
    p = sub.add_parser(
        "coupling-study", help="co-simulation error against the macro step, per scheme",
        description="Runs every coupling scheme at macro steps H = m*dt for the given "
        "multiples m and compares each with the monolithic reference (the 3-DOF pantograph "
        "inside the FE step); prints the RMS contact-force error over the window, the "
        "errors of mean and std, and the observed order of convergence.")
    add_scenario_args(p)
    p.add_argument("--speed", type=float, default=None, metavar="KMH")
    p.add_argument("--time-step", type=float, default=None, metavar="S",
                   help="catenary time step (default: simulation.time_step_s)")
    p.add_argument("--multiples", type=int, nargs="+", default=[1, 2, 4, 8],
                   metavar="M", help="macro steps as multiples of the time step")
    p.add_argument("--schemes", nargs="+", default=None, metavar="SCHEME:ORDER",
                   help="e.g. gauss-seidel:1 jacobi:0 iterative:1 (default: all)")
    p.add_argument("--last-span", type=int, default=None, metavar="N",
                   help="end the evaluation window earlier (shorter runs)")
    p.add_argument("--fmu", default=None, metavar="PATH")
    p.set_defaults(func=cmd_study, table=table_study)


def cmd_study(args) -> dict:
    from dataclasses import replace

    from catenary_fe.errors import InputError
    from orchestrator.scenario.schema import resolve_auto_steps
    from orchestrator.workflows.coupling_study import DEFAULT_SCHEMES, coupling_study

    sc = scenario_from_args(args)
    sim = sc.simulation
    if args.time_step is not None:
        if not args.time_step > 0:
            raise InputError("--time-step: must be > 0")
        # the step as given; an automatic integrator is chosen again for it
        sim = resolve_auto_steps(sc.catenary, replace(sim, time_step_s=args.time_step,
                                                      macro_step_s=args.time_step),
                                 time_step=False)
    if args.last_span is not None:
        if not sim.eval_first_span <= args.last_span <= sc.catenary.n_spans:
            raise InputError(f"--last-span: must lie in {sim.eval_first_span}.."
                             f"{sc.catenary.n_spans}")
        sim = replace(sim, eval_last_span=args.last_span)
    sc = replace(sc, simulation=sim, output=replace(sc.output, plots=False))
    schemes = DEFAULT_SCHEMES
    if args.schemes:
        schemes = []
        for s in args.schemes:
            name, _, order = s.partition(":")
            if name not in ("gauss-seidel", "jacobi", "iterative") or order not in ("0", "1",
                                                                                    "2"):
                raise InputError(f"--schemes: '{s}' is not SCHEME:ORDER with SCHEME one of "
                                 "gauss-seidel, jacobi, iterative and ORDER 0, 1 or 2")
            schemes.append((name, int(order)))
    if any(m < 1 for m in args.multiples):
        raise InputError("--multiples: each must be >= 1")
    check_speed(args.speed)
    log = None
    if not args.json:
        def log(r):
            print(f"  {r['scheme']:>12} p={r['extrapolation_order']} H={r['macro_step_s']:.5f} s"
                  f"  rms {r['rms_error_N']:.3g} N  std err {r['std_error_pct']:.3g} %",
                  file=sys.stderr, flush=True)
    return coupling_study(sc, speed_kmh=sim.speed_kmh if args.speed is None else args.speed,
                          multiples=args.multiples, schemes=schemes, fmu_override=args.fmu,
                          log=log)


def table_study(r: dict) -> str:
    rows = [[x["scheme"], x["extrapolation_order"], x["macro_step_s"] * 1e3,
             x["rms_error_N"], x["std_error_pct"], x["mean_error_pct"], x["iterations_mean"]]
            for x in r["runs"]]
    t = format_table(["scheme", "order", "H ms", "rms err N", "std err %", "mean err %",
                      "iter"], rows, floatfmt="{:.4g}")
    o = format_table(["scheme", "order", "observed order (rms)", "observed order (std)"],
                     [[x["scheme"], x["extrapolation_order"],
                       "-" if x["observed_order_rms"] is None else f"{x['observed_order_rms']:.2f}",
                       "-" if x["observed_order_std"] is None else f"{x['observed_order_std']:.2f}"]
                      for x in r["orders"]])
    ref = r["reference"]
    return (f"reference: monolithic, dt {ref['time_step_s']:g} s, std {ref['std_N']:.3f} N, "
            f"mean {ref['mean_N']:.3f} N; {r['speed_kmh']:g} km/h, element "
            f"{r['element_length_m']:g} m, window {r['window_m']}\n{t}\n\n{o}")
