"""Catenary subcommands: droppers, static, wave-speed, elasticity."""

from __future__ import annotations

from catenary_fe.design import design_droppers, span_designs
from orchestrator.cli.common import add_scenario_args, scenario_from_args
from orchestrator.results.tables import format_table


def register(sub) -> None:
    p = sub.add_parser("droppers", help="dropper lengths and loads of one span (paper section 2)",
                       description="Dropper lengths, loads and presag of one span from the "
                       "design formulas (paper section 2; docs/references/paper.md). With "
                       "[catenary.stitch], an inner span of the stitched line: the droppers "
                       "within a stitch wire hang from it (its sag from its tension and "
                       "their loads), the messenger carries the stitch wires' clamp "
                       "reactions (docs/model.md, stitch wires). On a line given span by "
                       "span ([[catenary.spans]], docs/line.md) also every span's own "
                       "design.")
    add_scenario_args(p, element_length=False)
    p.set_defaults(func=cmd_droppers, table=table_droppers)

    register_static(sub)
    register_wave(sub)
    register_elasticity(sub)


def cmd_droppers(args) -> dict:
    sc = scenario_from_args(args)
    d = design_droppers(sc.catenary)
    out = _droppers_of(d, cat := sc.catenary)
    if cat.spans and not cat.uniform:  # a line given span by span: each span's own design
        from catenary_fe.line import line_of

        line = line_of(cat)
        out["spans"] = [{"span": k + 1, "from_m": float(line.support_x_m[k]),
                         "length_m": float(line.span_length_m[k]), **_droppers_of(dk, cat)}
                        for k, dk in enumerate(span_designs(cat))]
    return out


def _droppers_of(d, cat) -> dict:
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
        **({} if d.on_stitch is None else {"stitch": {
            "hung_from_stitch": [bool(v) for v in d.on_stitch],
            "stitch_sag_m": [None if v != v else float(v) for v in d.stitch_sag_m],
            "clamp_x_m": list(d.stitch_clamp_x_m),
            "messenger_sag_at_clamps_m": list(d.messenger_sag_at_clamps_m),
            # the stitch wire over the span's last support (none after a line's last span)
            "clamp_reactions_N": [_finite(v) for v in d.stitch_reactions_N],
            "sag_at_support_m": _finite(d.stitch_sag_at_support_m),
            "below_messenger_at_support_m": _finite(d.stitch_below_messenger_at_support_m)}}),
        **({} if d.hanger_x_m is None else {"auxiliary": {
            "height_m": cat.auxiliary.height_m,
            "sag_at_droppers_m": d.auxiliary_sag_m.tolist(),
            "support_reaction_N": d.auxiliary_support_reaction_N,
            "hangers": [{"x_m": float(x), "length_m": float(length), "load_N": float(f),
                         "messenger_sag_m": float(c)}
                        for x, length, f, c in zip(d.hanger_x_m, d.hanger_length_m,
                                                   d.hanger_load_N,
                                                   d.messenger_sag_at_hangers_m)]}}),
    }


def _finite(v):
    return None if v is None or v != v else float(v)


def table_droppers(r: dict) -> str:
    rows = [[i + 1, d["x_m"], d["length_m"], d["load_N"], d["presag_m"] * 1e3,
             d["messenger_sag_m"] * 1e3] for i, d in enumerate(r["droppers"])]
    head = ["dropper", "x m", "length m", "load N", "presag mm", "msg sag mm"]
    st = r.get("stitch")
    ax = r.get("auxiliary")
    if ax is not None:
        head += ["aux sag mm"]
        for row, sag in zip(rows, ax["sag_at_droppers_m"]):
            row.append(sag * 1e3)
    if st is not None:
        for row, on, sag in zip(rows, st["hung_from_stitch"], st["stitch_sag_m"]):
            row += ["stitch" if on else "messenger", "" if sag is None else sag * 1e3]
        head += ["hangs from", "stitch sag mm"]
    t = format_table(head, rows)
    s = (f"{t}\nencumbrance {r['encumbrance_m']:g} m, design presag "
         f"{r['presag_design_m']:g} m, messenger reaction {r['messenger_reaction_N']:.2f} N")
    if ax is not None:
        hrows = [[i + 1, h["x_m"], h["length_m"], h["load_N"], h["messenger_sag_m"] * 1e3]
                 for i, h in enumerate(ax["hangers"])]
        s += ("\n\nauxiliary messenger, level at "
              f"{ax['height_m']:g} m above the contact wire at its supports and hangers "
              f"(droppers hang from it; support reaction {ax['support_reaction_N']:.2f} N):\n"
              + format_table(["hanger", "x m", "length m", "load N", "msg sag mm"], hrows))
    if st is not None:
        a, b = st["clamp_x_m"]
        ca, cb = st["messenger_sag_at_clamps_m"]
        s += (f"\nstitch wires: clamps at {a:g} and {b:g} m (messenger sag {ca * 1e3:.1f} and "
              f"{cb * 1e3:.1f} mm there), clamp reactions {st['clamp_reactions_N'][0]:.2f} / "
              f"{st['clamp_reactions_N'][1]:.2f} N on the messenger; at the support the "
              f"stitch wire sags {st['sag_at_support_m'] * 1e3:.1f} mm below its chord, "
              f"{st['below_messenger_at_support_m'] * 1e3:.1f} mm below the messenger")
    if r.get("spans"):  # a line given span by span: each span's lengths
        def lengths(sp):
            on = sp.get("stitch", {}).get("hung_from_stitch", [False] * len(sp["droppers"]))
            return " ".join(f"{d['length_m']:.4f}{'s' if o else ''}"
                            for d, o in zip(sp["droppers"], on))

        rows = [[sp["span"], sp["from_m"], sp["length_m"], sp["encumbrance_m"], lengths(sp)]
                for sp in r["spans"]]
        s += ("\n\nper span (catenary.spans; encumbrance at its first support"
              + ("; s: hung from a stitch wire" if st is not None else "") + "):\n"
              + format_table(["span", "from m", "length m", "encumbrance m",
                              "dropper lengths m"], rows))
    return s


def register_static(sub) -> None:
    p = sub.add_parser("static", help="static equilibrium of the FE catenary under gravity",
                       description="Static equilibrium under gravity with tension-only "
                       "droppers; reports the presag of the middle span against the design. "
                       "presag_max_m is measured at the droppers, below the chord through the "
                       "first and last droppers (the design's definition of d_i); "
                       "presag_span_max_m is the deepest point between them, which adds the "
                       "wire's own sag between two droppers. Where the line's reference lines "
                       "turn at a support (catenary.spans heights, docs/line.md), also the kink "
                       "loads the wires put on the registration arms and messenger supports.")
    add_scenario_args(p)
    p.add_argument("--dropper-lengths", choices=["none", "stretch", "iterate"], default=None,
                   help="override catenary.dropper_length_correction")
    p.set_defaults(func=cmd_static, table=table_static)


def cmd_static(args) -> dict:
    import numpy as np

    from catenary_fe.static import span_presag, static_catenary

    sc = scenario_from_args(args)
    if args.dropper_lengths:
        sc = sc.with_overrides(dropper_length_correction=args.dropper_lengths)
    cat = sc.catenary
    model, st, info = static_catenary(cat)
    mid = cat.n_spans // 2
    kinks = {}
    if model.contact_reference_m is not None:  # reference lines that turn at the supports
        from catenary_fe.line import line_of, support_kink_loads

        fc, fm = support_kink_loads(cat)
        kinks = {"support_x_m": line_of(cat).support_x_m.tolist(),
                 "kink_load_registration_arm_N": fc.tolist(),
                 "kink_load_messenger_support_N": fm.tolist()}
    pres = span_presag(model, st.u, mid)
    design = span_designs(cat)[mid]  # the evaluated span's own design
    d_max = float(np.max(design.presag_m))
    in_mid = (model.mesh.dropper_span == mid) & model.main_droppers()  # an overlap: one wire
    ref = design.presag_design_m  # the evaluated span's

    def pct(a, b):
        return 100.0 * (a - b) / b if b > 0 else None

    return {
        "presag_max_m": pres["presag_max_m"],
        "presag_design_m": ref,
        "presag_error_pct": pct(pres["presag_max_m"], ref),
        "presag_design_at_droppers_m": d_max,
        "presag_error_at_droppers_pct": pct(pres["presag_max_m"], d_max),
        "presag_span_max_m": pres["presag_span_max_m"],
        "presag_at_droppers_m": pres["presag_at_droppers_m"],
        "design_presag_at_droppers_m": design.presag_m.tolist(),
        "contact_wire_at_support_m": pres["contact_wire_at_support_m"],
        "span_evaluated": mid + 1,
        "n_dof": model.n_dof,
        "element_length_m": cat.element_length_m,
        "dropper_length_correction": info["mode"],
        "dropper_lengths_m": model.dropper_length_m[in_mid].tolist(),
        "dropper_forces_N": st.dropper_force_N[in_mid].tolist(),
        "design_dropper_loads_N": design.load_N.tolist(),
        "slack_droppers": int(np.sum(~st.active)),
        "active_set_iterations": st.iterations,
        **kinks,
    }


def table_static(r: dict) -> str:
    rows = [[i + 1, r["dropper_lengths_m"][i], r["dropper_forces_N"][i],
             r["design_dropper_loads_N"][i], r["presag_at_droppers_m"][i] * 1e3,
             r["design_presag_at_droppers_m"][i] * 1e3] for i in range(len(r["dropper_forces_N"]))]
    t = format_table(["dropper", "length m", "FE force N", "design N", "presag mm",
                      "design mm"], rows)
    e = r["presag_error_pct"]
    return (f"span {r['span_evaluated']}, {r['n_dof']} DOF, element {r['element_length_m']:g} m, "
            f"dropper lengths: {r['dropper_length_correction']}\n{t}\n"
            f"max presag at droppers {r['presag_max_m'] * 1e3:.2f} mm (design "
            f"{r['presag_design_m'] * 1e3:.2f} mm at mid-span, "
            f"{r['presag_design_at_droppers_m'] * 1e3:.2f} mm at the droppers)"
            + (f", error {e:+.2f} %" if e is not None else "")
            + f"\nmax depth between droppers {r['presag_span_max_m'] * 1e3:.2f} mm; "
            f"slack droppers {r['slack_droppers']}" + _table_kinks(r))


def _table_kinks(r: dict) -> str:
    """The kink loads at the supports where the reference lines turn (catenary.spans)."""
    if "support_x_m" not in r:
        return ""
    rows = [[k + 1, x, c, m] for k, (x, c, m) in enumerate(zip(
        r["support_x_m"], r["kink_load_registration_arm_N"], r["kink_load_messenger_support_N"]))
        if c or m]
    return ("\nkink loads at the supports (tension x change of slope, upward +):\n"
            + format_table(["support", "x m", "registration arm N", "messenger support N"],
                           rows))


def register_wave(sub) -> None:
    p = sub.add_parser("wave-speed", help="the paper's wave propagation test (paper section 3.3)",
                       description="Impact at the middle of the contact wire; arrival = first "
                       "peak of the displacement pulse at each probe (first local maximum above "
                       "half the probe's largest excursion, parabola-refined); speed = "
                       "(P3 - P1)/(t3 - t1) as in the paper. Also runs the contact wire alone "
                       "(no bending, no droppers) against sqrt(T/rho). On a line with an "
                       "overlap, once per tension section: the impact at the middle of the "
                       "section's own spans, clear of the overlap (docs/overlap.md).")
    add_scenario_args(p)
    p.add_argument("--time-step", type=float, default=2e-4, metavar="S",
                   help="time step (s), default 2e-4 (resolves the 10 ms pulse)")
    p.add_argument("--force", type=float, default=1e4, metavar="N",
                   help="pulse amplitude (N), default 10 kN as in the paper")
    p.add_argument("--pulse", type=float, default=0.01, metavar="S",
                   help="half-sine pulse length (s), default 0.01")
    p.add_argument("--up", action="store_true",
                   help="strike upward (slackens droppers) instead of downward")
    p.add_argument("--probes", type=float, nargs="+", default=None, metavar="X",
                   help="probe positions (m), default 275 325 375; on a line with an "
                   "overlap the distances of the probes after each section's impact, "
                   "default 25 75 125")
    p.add_argument("--no-wire-check", action="store_true",
                   help="skip the bending-free contact-wire check")
    p.set_defaults(func=cmd_wave, table=table_wave)


def cmd_wave(args) -> dict:
    from catenary_fe.errors import InputError, ModelError
    from catenary_fe.wave import wave_speed_sections, wave_speed_test, wire_only

    sc = scenario_from_args(args)
    cat = sc.catenary
    if args.time_step <= 0 or args.pulse <= 0 or args.force <= 0:
        raise InputError("--time-step, --pulse and --force must be > 0")
    kw = dict(dt_s=args.time_step, force_N=args.force, pulse_s=args.pulse,
              downward=not args.up)
    if cat.overlap is not None:  # each tension section in its own stretch
        offsets = (25.0, 75.0, 125.0) if args.probes is None else tuple(args.probes)
        try:
            rs = wave_speed_sections(cat, offsets, **kw)
            ws = (None if args.no_wire_check
                  else wave_speed_sections(wire_only(cat), offsets, **kw))
        except ModelError as exc:
            raise InputError(f"wave-speed: {exc}") from None
        return {"sections": [{"section": r["section"], "from_m": r["from_m"],
                              "to_m": r["to_m"], **_wave_out(r, cat, w)}
                             for r, w in zip(rs, ws or [None] * len(rs))]}
    kw["probes_m"] = tuple([275.0, 325.0, 375.0] if args.probes is None else args.probes)
    try:
        r = wave_speed_test(cat, **kw)
        w = None if args.no_wire_check else wave_speed_test(wire_only(cat), **kw)
    except ModelError as exc:
        raise InputError(f"wave-speed: {exc}") from None
    return _wave_out(r, cat, w)


def _wave_out(r: dict, cat, w: dict | None) -> dict:
    import math

    uic = r["reference_m_s"] * 3.6
    fe = r["speed_m_s"] * 3.6
    out = {"uic_kmh": uic, "fe_kmh": fe, "error_pct": 100 * (fe - uic) / uic,
           "probe_x_m": r["probe_x_m"], "peak_times_s": r["peak_times_s"],
           "interval_kmh": [v * 3.6 for v in r["interval_speeds_m_s"]],
           "detection": "first peak above half the probe's maximum, parabola-refined; "
                        "speed (P3-P1)/(t3-t1)",
           **{k: r[k] for k in ("impact_x_m", "force_N", "pulse_s", "direction", "dt_s",
                                "element_length_m", "n_dof")}}
    if w is not None:
        c = cat.contact_wire
        theory = math.sqrt(c.tension_N / c.mass_per_length_kg_m) * 3.6
        out["wire_only"] = {"fe_kmh": w["speed_m_s"] * 3.6, "theory_kmh": theory,
                            "error_pct": 100 * (w["speed_m_s"] * 3.6 - theory) / theory}
    return out


def table_wave(r: dict) -> str:
    if "sections" in r:  # a line with an overlap: each tension section
        return "\n\n".join(f"section {s['section']} ({s['from_m']:g}-{s['to_m']:g} m, its "
                             f"own spans):\n{table_wave(s)}" for s in r["sections"])
    rows = [[x, t] for x, t in zip(r["probe_x_m"], r["peak_times_s"])]
    t = format_table(["probe m", "peak time s"], rows)
    s = (f"{t}\nFE wave speed {r['fe_kmh']:.1f} km/h (P3-P1), UIC 799 {r['uic_kmh']:.1f} km/h, "
         f"error {r['error_pct']:+.2f} %\nsingle intervals: "
         + ", ".join(f"{v:.1f}" for v in r["interval_kmh"]) + " km/h"
         f"\nimpact {r['force_N']:g} N {r['direction']}, {r['pulse_s'] * 1e3:g} ms half-sine "
         f"at {r['impact_x_m']:g} m; dt {r['dt_s']:g} s, element {r['element_length_m']:g} m")
    if "wire_only" in r:
        w = r["wire_only"]
        s += (f"\ncontact wire alone: {w['fe_kmh']:.1f} km/h against sqrt(T/rho) "
              f"{w['theory_kmh']:.1f} km/h ({w['error_pct']:+.2f} %)")
    return s


def register_elasticity(sub) -> None:
    from pathlib import Path

    p = sub.add_parser("elasticity", help="static elasticity (mm/N) of the contact wire along "
                       "the line",
                       description="Static elasticity: the uplift of the contact wire under an "
                       "upward point force F at each position, divided by F, on the static "
                       "state under gravity with tension-only droppers. Prints the maximum, "
                       "the minimum and the non-uniformity (e_max - e_min)/(e_max + e_min) of "
                       "each span (its supports included). The droppers are tension-only, so "
                       "the elasticity depends on F: a force above the loads of the droppers "
                       "near it slackens them. F defaults to the scenario's pantograph static "
                       "force (pantograph.static_force_N), the force the line carries in "
                       "service. On a line with an overlap the head pushes on every contact "
                       "wire it reaches there, as in the run (one-sided contacts, the force "
                       "shared so that the touched wires stand at the head's height), and the "
                       "elasticity is the head's rise per unit force (docs/overlap.md). See "
                       "docs/elasticity.md.")
    add_scenario_args(p)
    p.add_argument("--span", type=int, nargs="+", default=None, metavar="N",
                   help="span(s) to evaluate, 1-based (default: the middle span, as "
                   "`pcsim static`)")
    p.add_argument("--force", type=float, default=None, metavar="N",
                   help="upward test force (N), default pantograph.static_force_N")
    p.add_argument("--step", type=float, default=0.25, metavar="M",
                   help="spacing of the positions (m), a multiple of the element length; "
                   "default 0.25")
    p.add_argument("--plot", type=Path, default=None, metavar="PNG",
                   help="write the elasticity against position to this PNG")
    p.set_defaults(func=cmd_elasticity, table=table_elasticity)


def cmd_elasticity(args) -> dict:
    from pathlib import Path

    import numpy as np

    from catenary_fe.elasticity import elasticity, positions_in_spans, span_summary
    from catenary_fe.errors import InputError
    from catenary_fe.static import static_catenary

    sc = scenario_from_args(args)
    cat = sc.catenary
    force = sc.pantograph.static_force_N if args.force is None else args.force
    source = "pantograph.static_force_N" if args.force is None else "--force"
    spans = [cat.n_spans // 2] if args.span is None else [s - 1 for s in args.span]
    model, st, _ = static_catenary(cat)
    nodes = positions_in_spans(model, spans, args.step)
    supports = model.mesh.support_nodes * cat.element_length_m if cat.spans else cat.span_m
    r = elasticity(model, nodes, force, st)
    out = {"force_N": force, "force_from": source, "step_m": args.step,
           "element_length_m": cat.element_length_m, "n_dof": model.n_dof,
           "spans": [span_summary(r, s, supports) for s in sorted(set(spans))],
           "positions": len(nodes), "nonlinear_positions": int(r.nonlinear.sum()),
           "time_s": r.time_s, "x_m": r.x_m.tolist(),
           "elasticity_mm_N": (r.elasticity_m_N * 1e3).tolist()}
    if r.force_A_N is not None:  # a line with an overlap: how the head's force is shared
        out["force_on_A_N"] = r.force_A_N.tolist()
        out["shared_positions"] = int(np.sum(r.wires_touched == 2))
    if args.plot is not None:
        from orchestrator.results.plots import plot_elasticity

        try:
            out["plot"] = str(plot_elasticity(args.plot, r.x_m, r.elasticity_m_N * 1e3,
                                              supports, force,
                                              title=f"Static elasticity, {sc.name}",
                                              share_A=(None if r.force_A_N is None
                                                       else r.force_A_N / force)))
        except OSError as exc:
            raise InputError(f"--plot: cannot write {Path(args.plot)} ({exc.strerror})"
                             ) from None
    return out


def table_elasticity(r: dict) -> str:
    rows = [[s["span"], s["e_max_mm_N"], s["x_max_m"], s["e_min_mm_N"], s["x_min_m"],
             s["non_uniformity"], s["nonlinear_positions"]] for s in r["spans"]]
    head = ["span", "e_max mm/N", "at x m", "e_min mm/N", "at x m", "non-uniformity",
            "slackened at"]
    if "shared_positions" in r:  # a line with an overlap
        head.append("both wires at")
        for row, s in zip(rows, r["spans"]):
            row.append(s["shared_positions"])
    t = format_table(head, rows)
    s = (f"{t}\nupward force {r['force_N']:g} N ({r['force_from']}); {r['positions']} "
         f"positions every {r['step_m']:g} m, {r['nonlinear_positions']} with droppers "
         f"slackened (tension-only statics re-solved); {r['n_dof']} DOF, "
         f"{r['time_s']:.2f} s")
    if "shared_positions" in r:
        s += (f"\noverlap: the head pushes on every contact wire it reaches (one-sided "
              f"contacts, as in the run); at {r['shared_positions']} positions it touches "
              "both, and the elasticity is the head's rise per unit force")
    if "plot" in r:
        s += f"\nplot: {r['plot']}"
    return s
