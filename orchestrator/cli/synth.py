"""`pcsim synth-measurement`: a measured-data folder from a truth model with effects on."""

from __future__ import annotations

import sys
from pathlib import Path

from orchestrator.cli.common import add_scenario_args, collect, parse_set_args, scenario_from_args
from orchestrator.results.tables import format_table


def register(sub) -> None:
    p = sub.add_parser(
        "synth-measurement",
        help="write a synthetic measured-data folder (truth model + effects + sensor)",
        description="Simulate SCENARIO (default: the built-in paper scenario) at each of "
        "--speeds with the truth effects of --effect switched on, pass the contact force "
        "through a sensor model (low-pass, channel offset, sampling, noise, recorded stretch, "
        "time origin) and write a measured-data folder as `pcsim calibrate` reads it: "
        "runs.toml, one CSV per speed (time_s, position_m, contact_force_N), the model "
        "scenario (scenario.toml) and the answer key (truth.json). The truth runs on a mesh "
        "twice as fine as the scenario's unless --truth-set says otherwise. Effects and "
        "their parameters: --list-effects, docs/calibration_data.md.")
    add_scenario_args(p)
    p.add_argument("--speeds", type=float, nargs="+", default=None, metavar="KMH",
                   help="running speeds in km/h, one run (CSV) each")
    p.add_argument("--effect", action="append", default=[], metavar="NAME:PARAM=VALUE,...",
                   help="switch a truth effect on, e.g. aero_uplift:coefficient_N_s2_m2=0.004 "
                   "(repeatable; parameters not given take their defaults)")
    p.add_argument("--noise-N", type=float, default=0.0, metavar="N", dest="noise_N",
                   help="RMS of the force channel's noise, within the low-pass band "
                   "(default 0)")
    p.add_argument("--lowpass-hz", type=float, default=20.0, metavar="HZ",
                   help="measuring system's zero-phase low-pass, written to runs.toml "
                   "(default 20; 0 = none)")
    p.add_argument("--filter-order", type=int, default=4, metavar="N",
                   help="Butterworth order per pass of that low-pass (default 4, as the "
                   "statistics' filter; another order is a sensor the calibration is not "
                   "told about)")
    p.add_argument("--sample-rate-hz", type=float, default=200.0, metavar="HZ",
                   help="sampling rate of the record (default 200)")
    p.add_argument("--record", type=float, nargs=2, default=None, metavar=("FROM", "TO"),
                   help="recorded stretch of line in m from the first support (default: "
                   "from the 3rd support to the (n-2)th, 100 400 on the paper's line)")
    p.add_argument("--time-origin-s", type=float, default=43217.25, metavar="S",
                   help="time_s of the first sample of the first run; run i starts "
                   "300*i s later (default 43217.25)")
    p.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    p.add_argument("--truth-set", action="append", default=[], metavar="KEY=VALUE",
                   help="a scenario key for the truth run only (e.g. "
                   "simulation.time_step_s=0.0005); default: catenary.element_length_m "
                   "halved")
    p.add_argument("--effect-size", action="store_true",
                   help="also run the truth without effects and report what the effects put "
                   "into each record (RMS and mean of the difference, noise-free)")
    p.add_argument("--out", default=None, metavar="DIR", help="the folder to write")
    p.add_argument("--list-effects", action="store_true",
                   help="print the effects and their parameters, and exit")
    p.set_defaults(func=cmd_synth, table=table_synth)


def list_effects() -> dict:
    from orchestrator.workflows.synth.effects import EFFECTS

    return {"effects": [
        {"name": s.name, "form": s.summary, "acts_on": s.port, "needs_frame": s.needs_frame,
         "library_form": s.library_form,
         "parameters": {k: {"default": p.default, "unit": p.unit, "meaning": p.doc}
                        for k, p in s.params.items()}} for s in EFFECTS.values()]}


def cmd_synth(args) -> dict:
    from catenary_fe.errors import InputError
    from orchestrator.workflows.synth.effects import parse_effects
    from orchestrator.workflows.synth.generate import check_request, default_record_m, synthesize
    from orchestrator.workflows.synth.sensor import SensorModel

    if args.list_effects:
        return list_effects()

    def sensor_for(rec) -> SensorModel:
        return SensorModel(sample_rate_hz=args.sample_rate_hz, lowpass_hz=args.lowpass_hz,
                           noise_N=args.noise_N, record_m=rec,
                           time_origin_s=args.time_origin_s, filter_order=args.filter_order)

    def request():
        missing = [f"{o}: required (or --list-effects)"
                   for o, v in (("--speeds", args.speeds), ("--out", args.out)) if not v]
        rec = tuple(args.record) if args.record else (0.0, 1.0)  # checked with the scenario
        problems = missing + check_request(args.speeds or [1.0], sensor_for(rec))
        if problems:
            raise InputError(problems)

    _, sc, effects, truth_over = collect(request, lambda: scenario_from_args(args),
                                         lambda: parse_effects(args.effect),
                                         lambda: parse_set_args(args.truth_set))
    sensor = sensor_for(tuple(args.record) if args.record else default_record_m(sc))
    log = None if args.json else (lambda m: print(m, file=sys.stderr, flush=True))
    truth = synthesize(sc, list(args.speeds), effects, sensor, Path(args.out),
                       truth_overrides=truth_over, seed=args.seed, log=log,
                       effect_size=args.effect_size)
    return truth


def table_synth(r: dict) -> str:
    if "runs" not in r:  # --list-effects
        out = []
        for e in r["effects"]:
            out.append(f"{e['name']}: {e['form']}\n  acts on: {e['acts_on']}")
            for k, p in e["parameters"].items():
                d = "required" if p["default"] is None else f"default {p['default']:g}"
                out.append(f"    {k} [{p['unit']}] ({d}): {p['meaning']}")
        return "\n".join(out)
    s = r["sensor"]
    sized = "effect_rms_N" in r["runs"][0]
    rows = [[x["file"], x["speed_kmh"], x["n_samples"], f"{x['position_range_m'][0]:.1f}-"
             f"{x['position_range_m'][1]:.1f}", x["time_origin_s"], x["truth_mean_N"],
             x["truth_std_N"]] + ([x["effect_rms_N"], x["effect_mean_N"]] if sized else [])
            for x in r["runs"]]
    head = ["file", "km/h", "samples", "stretch m", "t0 s", "mean N", "std N"]
    lines = [f"measured-data folder: {r['out_dir']}",
             format_table(head + (["effect rms N", "effect mean N"] if sized else []), rows,
                          floatfmt="{:.2f}"),
             f"sensor: {s['sample_rate_hz']:g} Hz, low-pass {s['lowpass_hz']:g} Hz, noise "
             f"{s['noise_N']:g} N rms, channel offset {s['offset_s']:g} s, seed {s['seed']} "
             f"({s['filter']})",
             f"truth: element {r['truth']['element_length_m']:g} m, time step "
             f"{r['truth']['time_step_s']:g} s",
             "effects:" + (" none" if not r["effects"] else "")]
    for name, p in r["effects"].items():
        lines.append(f"  {name}: " + ", ".join(f"{k}={v:g}" for k, v in p.items()))
        eq = r["library_equivalent"].get(name, {})
        lines.append("    plain-form equivalent: " + ", ".join(f"{k}={v:.4g}"
                                                             for k, v in eq.items()))
    lines.append("(mean/std: noise-free record, in its band; truth.json is the answer key)")
    return "\n".join(lines)
