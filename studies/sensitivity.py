"""Sensitivity of the 305/370/430 km/h figures to modelling choices the paper leaves open.

Each case is one defensible reading of something the paper (Jung et al. 2012,
docs/references/paper.md, sections 3 and 5) does not pin down: the type of its Table 2
'damping' column, the messenger support spring (the paper defers to its Ref. [15]), the
penalty contact stiffness and damping of the node-to-face contact. Runs are sequential in
this one process (the machine is shared), with 0.25 m elements unless a case says otherwise;
a table is printed as it goes and everything is written to ``studies/sensitivity.json``.

The pantograph is the built-in C FMU (``scenarios/vendor_c3dof.toml``), built on first use.

Usage (from the repository root)::

    python studies/sensitivity.py                 # whole grid, 3 speeds
    python studies/sensitivity.py --cases base,zeta_1_20 --speeds 430
    python studies/sensitivity.py --list
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from orchestrator.run import execute_run  # noqa: E402
from orchestrator.scenario import load_scenario  # noqa: E402
from orchestrator.workflows.validation.ranges import PAPER_TABLES  # noqa: E402

SCENARIO = ROOT / "scenarios" / "vendor_c3dof.toml"
OUT_JSON = ROOT / "studies" / "sensitivity.json"
RUNS_DIR = Path("/tmp/sens_runs")

# Paper figures (docs/references/paper.md, section 5.2, Tables 8 and 9); uplift: the largest of the
# three arms.
PAPER = {int(v): {"mean_N": t["mean_N"], "std_N": t["std_N"], "max_N": t["max_N"],
                  "min_N": t["min_N"], "uplift_support_max_mm": max(t["uplift_mm"])}
         for v, (_, t) in PAPER_TABLES.items()}

# Table 2 'damping' column: messenger 0.05, contact wire 0.01.
DAMP_M, DAMP_C = 0.05, 0.01


def rayleigh(zeta: float, f1_hz: float, f2_hz: float) -> tuple[float, float]:
    """Rayleigh (alpha 1/s, beta s) giving damping ratio ``zeta`` exactly at f1 and f2
    (zeta(w) = alpha/(2w) + beta*w/2; lower in between, higher outside)."""
    w1, w2 = 2 * math.pi * f1_hz, 2 * math.pi * f2_hz
    return 2 * zeta * w1 * w2 / (w1 + w2), 2 * zeta / (w1 + w2)


def wires(alpha_m=0.0, beta_m=0.0, alpha_c=0.0, beta_c=0.0) -> dict:
    return {"messenger": {"damping_mass_1_s": alpha_m, "damping_stiffness_s": beta_m},
            "contact_wire": {"damping_mass_1_s": alpha_c, "damping_stiffness_s": beta_c}}


def zeta_case(f1, f2, scale=1.0) -> dict:
    am, bm = rayleigh(scale * DAMP_M, f1, f2)
    ac, bc = rayleigh(scale * DAMP_C, f1, f2)
    return wires(am, bm, ac, bc)


# name -> (what it reads, overrides). Override keys: catenary fields; "messenger" /
# "contact_wire" dicts of WireParams fields; "contact" dict of ContactParams fields;
# "simulation" dict of SimulationSection fields.
CASES: dict[str, tuple[str, dict]] = {
    "base": ("Table 2 damping as Rayleigh alpha (1/s); k_sup 1e7; k_c 50 kN/m (current)", {}),
    # 1. type of the damping column
    "beta_table2": ("Table 2 damping as Rayleigh beta (s): 0.05 s / 0.01 s",
                    wires(beta_m=DAMP_M, beta_c=DAMP_C)),
    "zeta_1_20": ("Table 2 damping as ratio zeta 5 %/1 %, Rayleigh matched at 1 and 20 Hz",
                  zeta_case(1.0, 20.0)),
    "zeta_1_10": ("zeta 5 %/1 %, Rayleigh matched at 1 and 10 Hz", zeta_case(1.0, 10.0)),
    "zeta_2_40": ("zeta 5 %/1 %, Rayleigh matched at 2 and 40 Hz", zeta_case(2.0, 40.0)),
    "zeta_beta_10": ("zeta 5 %/1 % as pure beta at 10 Hz (beta = 2 zeta / w)",
                     wires(beta_m=2 * DAMP_M / (2 * math.pi * 10),
                           beta_c=2 * DAMP_C / (2 * math.pi * 10))),
    "undamped": ("no wire damping at all (bound)", wires()),
    # 2. messenger support stiffness
    "ksup_1e5": ("messenger support spring 1e5 N/m", {"messenger_support_stiffness_N_m": 1e5}),
    "ksup_1e6": ("messenger support spring 1e6 N/m", {"messenger_support_stiffness_N_m": 1e6}),
    "ksup_1e8": ("messenger support spring 1e8 N/m", {"messenger_support_stiffness_N_m": 1e8}),
    # 3. penalty contact stiffness
    "kc_1e5": ("penalty contact stiffness 100 kN/m", {"contact": {"stiffness_N_m": 1e5}}),
    "kc_2e5": ("penalty contact stiffness 200 kN/m", {"contact": {"stiffness_N_m": 2e5}}),
    # 4. contact damping
    "cc_100": ("penalty contact damping 100 N*s/m", {"contact": {"damping_N_s_m": 100.0}}),
    "cc_500": ("penalty contact damping 500 N*s/m", {"contact": {"damping_N_s_m": 500.0}}),
    # second round: the most promising reading, scaled and combined
    "zeta_1_20_x2": ("zeta 10 %/2 % (twice Table 2), Rayleigh at 1 and 20 Hz",
                     zeta_case(1.0, 20.0, scale=2.0)),
    "zeta_1_20_kc1e5": ("zeta 5 %/1 % at 1 and 20 Hz, penalty contact 100 kN/m",
                        {**zeta_case(1.0, 20.0), "contact": {"stiffness_N_m": 1e5}}),
    "zeta_1_20_ksup1e6": ("zeta 5 %/1 % at 1 and 20 Hz, messenger support 1e6 N/m (beta*k_sup "
                          "dashpot ten times smaller)",
                          {**zeta_case(1.0, 20.0), "messenger_support_stiffness_N_m": 1e6}),
    "zeta_1_20_start25": ("zeta 5 %/1 % at 1 and 20 Hz, pantograph starting at mid first span",
                          {**zeta_case(1.0, 20.0), "simulation": {"start_position_m": 25.0}}),
    # third round: effects the paper's model does not describe (figures taken with the
    # order-2 extrapolation default)
    **{f"rarm_{m:g}kg": (f"registration arm mass {m:g} kg on the contact wire at each support",
                         {"registration_arm_mass_kg": m}) for m in (0.5, 0.75, 1.0, 1.25, 1.5)},
    "rarm_1kg_zeta": ("registration arm mass 1 kg, zeta 5 %/1 % at 1 and 20 Hz",
                      {**zeta_case(1.0, 20.0), "registration_arm_mass_kg": 1.0}),
    # the paper's 3-D model staggers the wire by +-0.2 m between fixed ends: the zig-zag
    # stretches it by 0.4^2/(2*50^2) = 3.2e-5, i.e. +864 N at EA = 27 MN
    "tc_stagger": ("contact wire tension raised by the stagger's stretch, 20 864 N (dropper "
                   "lengths designed with it too)", {"contact_wire": {"tension_N": 20864.0}}),
    "presag_iterate": ("dropper lengths corrected against the FE (presag exactly the design)",
                       {"dropper_length_correction": "iterate"}),
}


def apply(sc, overrides: dict):
    cat_fields = {k: v for k, v in overrides.items()
                  if k not in ("messenger", "contact_wire", "contact", "simulation")}
    for w in ("messenger", "contact_wire"):
        if w in overrides:
            cat_fields[w] = replace(getattr(sc.catenary, w), **overrides[w])
    sc = sc.with_overrides(**cat_fields) if cat_fields else sc
    if "contact" in overrides:
        sc = replace(sc, contact=replace(sc.contact, **overrides["contact"]))
    if "simulation" in overrides:
        sc = replace(sc, simulation=replace(sc.simulation, **overrides["simulation"]))
    return sc


FIELDS = ("mean_N", "std_N", "max_N", "min_N", "loss_of_contact_pct", "uplift_support_max_mm")


def row_text(case: str, v: int, s: dict) -> str:
    u = s.get("unfiltered", {})
    return (f"{case:14s} {v:4d} {s['mean_N']:7.1f} {s['std_N']:6.1f} "
            f"{u.get('std_N', math.nan):7.1f}"
            f" {s['max_N']:6.1f} {s['min_N']:6.1f} {s['loss_of_contact_pct']:6.2f}"
            f" {s['uplift_support_max_mm']:7.1f} {s['wall_s']:5.1f}")


HEADER = (f"{'case':14s} {'km/h':>4s} {'mean':>7s} {'std':>6s} {'std_raw':>7s} {'max':>6s}"
          f" {'min':>6s} {'loss%':>6s} {'uplift':>7s} {'wall':>5s}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default=",".join(CASES), help="comma-separated case names")
    ap.add_argument("--speeds", default="305,370,430", help="comma-separated km/h")
    ap.add_argument("--element", type=float, default=0.25, help="element length, m")
    ap.add_argument("--reference", action="store_true",
                    help="monolithic reference (no FMU) instead of the co-simulation")
    ap.add_argument("--json", type=Path, default=OUT_JSON)
    ap.add_argument("--append", action="store_true", help="merge into an existing JSON")
    ap.add_argument("--list", action="store_true")
    a = ap.parse_args(argv)
    if a.list:
        for k, (d, _) in CASES.items():
            print(f"{k:14s} {d}")
        return 0
    # The monolithic reference reads the 3-DOF parameters by their plain names, as in
    # scenarios/paper.toml (the same values the vendor FMU gets under 'panto.*').
    src = ROOT / "scenarios" / "paper.toml" if a.reference else SCENARIO
    base = load_scenario(src).with_overrides(element_length_m=a.element)
    base = replace(base, output=replace(base.output, plots=False))
    speeds = [int(s) for s in a.speeds.split(",")]
    results = []
    if a.append and a.json.exists():
        results = json.loads(a.json.read_text())["results"]
    print(HEADER, flush=True)
    for case in a.cases.split(","):
        desc, ov = CASES[case]
        sc = apply(base, ov)
        for v in speeds:
            t0 = time.perf_counter()
            s = execute_run(sc, speed_kmh=v, out_parent=RUNS_DIR, show_progress=False,
                            reference=a.reference)
            rec = {"case": case, "description": desc, "speed_kmh": v,
                   "element_length_m": a.element,
                   "scheme": "monolithic" if a.reference else sc.simulation.scheme,
                   "extrapolation_order": None if a.reference
                   else sc.simulation.extrapolation_order,
                   **{k: s[k] for k in FIELDS},
                   "stat_max_N": s["stat_max_N"], "stat_min_N": s["stat_min_N"],
                   "unfiltered": s["unfiltered"],
                   "uplift_per_support": s["uplift_per_support"],
                   "overrides": ov, "wall_s": time.perf_counter() - t0}
            results = [r for r in results if not (
                r["case"] == case and r["speed_kmh"] == v and r["element_length_m"] == a.element
                and r["scheme"] == rec["scheme"]
                and r.get("extrapolation_order") == rec["extrapolation_order"])]
            results.append(rec)
            print(row_text(case, v, s), flush=True)
            a.json.write_text(json.dumps({"paper": PAPER, "results": results}, indent=1,
                                         default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
