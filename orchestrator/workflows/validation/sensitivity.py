"""Sensitivity of the EN 50318:2002 case to the details its definition leaves open.

``python3 -m orchestrator.workflows.validation.sensitivity [--out DIR] [--workers N]`` runs the case
at both speeds for each variant below (every run through :func:`.parallel.map_tasks`) and prints a
Markdown table of the statistics with their change from the chosen set-up. The variants only show
how much each choice matters: the scenario's choices were made from physics and the standard's
intent (docs/validation.md), not from these results.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

from catenary_fe.line import span_window_m
from orchestrator.results.stats import FORCE_STAT_KEYS, QUANTITIES, UPLIFT_KEY
from orchestrator.workflows.validation import ranges as R
from orchestrator.workflows.validation.cases import EN50318_FILE, scenario_path
from orchestrator.workflows.validation.parallel import map_tasks

K_FRAME_N_M = 50.0  # the reference model's frame spring

#: name -> (what it changes, overrides on the scenario)
VARIANTS: dict[str, tuple[str, dict]] = {
    "chosen": ("the scenario as shipped (0.1 m elements, the default step: the corrected "
               "mass at 0.5 ms under a 1 ms macro step)", {}),
    "mesh 0.05 m": ("elements halved (the default step there: 0.25 ms)",
                    {"catenary.element_length_m": 0.05}),
    "dt halved": ("time step and macro step halved (0.25 ms under 0.5 ms)",
                  {"simulation.time_step_s": 0.00025, "simulation.macro_step_s": 0.0005}),
    "ends as supports": ("no anchoring: the line ends are plain supports (50 kN/m, 300 N/m)",
                         {"catenary.end_anchor_stiffness_N_m": 0.0}),
    "no beta on droppers": ("Rayleigh beta on wires and supports only",
                            {"catenary.damping_stiffness_droppers": False}),
    "slow start": ("2 s standstill, 2 s ramp", {"simulation.settle_s": 2.0,
                                                "simulation.ramp_s": 2.0}),
    "flying start": ("no standstill, full speed at once", {"simulation.settle_s": 0.0,
                                                           "simulation.ramp_s": 0.0}),
    "design dropper lengths": ("dropper lengths from the design formulas only",
                               {"catenary.dropper_length_correction": "none"}),
    # line hardware: masses the 2002 definition gives as 0, set as the
    # later EN 50318 reference catenary's implementations carry them; sensitivities only
    "dropper 0.36 kg, arm 1 kg": ("0.36 kg per dropper, half to each wire, and a 1 kg "
                                  "registration arm",
                                  {"catenary.dropper_weight_N": 3.5316,
                                   "catenary.registration_arm_mass_kg": 1.0}),
    "clamps 0.195/0.165 kg, arm 1 kg": ("dropper clamps of 0.195 kg on the messenger and "
                                        "0.165 kg on the contact wire, a 1 kg registration "
                                        "arm",
                                        {"catenary.dropper_clamp_mass_messenger_kg": 0.195,
                                         "catenary.dropper_clamp_mass_contact_kg": 0.165,
                                         "catenary.registration_arm_mass_kg": 1.0}),
}
FRAME_ZERO = "frame spring zero at running height"
BRICKWALL = "ideal 20 Hz filter"
EXTRA = {FRAME_ZERO: "k_frame unstretched at the mean head height over the window instead of "
                     "at the start (= static force + k_frame*mean rise; the offset is in "
                     "static_force_offset_N)",
         BRICKWALL: "the chosen runs' forces cut at 20 Hz by FFT instead of the zero-phase "
                    "Butterworth (post-processing only; no uplift)"}
KEYS = [*FORCE_STAT_KEYS, UPLIFT_KEY]


def _mean_head_rise_m(run_dir: str, window_m: tuple[float, float]) -> float:
    """Mean rise of the head over the evaluation window from its start position."""
    with open(Path(run_dir) / "timeseries.csv") as f:
        rows = list(csv.DictReader(f))
    z0 = float(rows[0]["head_z_m"])
    zs = [float(r["head_z_m"]) for r in rows if window_m[0] <= float(r["x_m"]) <= window_m[1]]
    return sum(zs) / len(zs) - z0


def _brickwall_stats(run: dict, window_m: tuple[float, float], cut_hz: float) -> dict:
    import numpy as np

    d = np.genfromtxt(Path(run["run_dir"]) / "timeseries.csv", delimiter=",", names=True)
    t, x, F = d["t_s"], d["x_m"], d["contact_force_N"]
    spec = np.fft.rfft(F - F.mean())
    spec[np.fft.rfftfreq(len(F), t[1] - t[0]) > cut_hz] = 0.0
    g = (np.fft.irfft(spec, len(F)) + F.mean())[(x >= window_m[0]) & (x <= window_m[1])]
    m, s = float(g.mean()), float(g.std())
    return {"status": "completed", "mean_N": m, "std_N": s, "stat_max_N": m + 3 * s,
            "stat_min_N": m - 3 * s, "max_N": float(g.max()), "min_N": float(g.min()),
            "uplift_support_max_mm": run["uplift_support_max_mm"],
            "loss_of_contact_pct": float(100 * np.mean(g <= 0))}


def run_study(out_dir: Path, workers: int | None = None, variants: list[str] | None = None
              ) -> dict:
    from orchestrator.fmi.builtin import resolve_fmu
    from orchestrator.workflows.validation.tasks import load

    scen = scenario_path(EN50318_FILE)
    fmu = str(resolve_fmu(load(scen, {})))
    names = variants or list(VARIANTS)
    speeds = sorted(R.EN50318_2002)
    tasks, index = [], []
    for name in names:
        for v in speeds:
            tasks.append(("run_speed", {"scenario": scen, "overrides": VARIANTS[name][1],
                                        "speed_kmh": v, "fmu": fmu,
                                        "out_parent": str(out_dir / "runs")}))
            index.append((name, v))
    res = dict(zip(index, map_tasks(tasks, workers)))
    # The frame spring's zero: unstretched at the mean running height instead of at the
    # start, which is a constant force k_frame*rise on the frame, i.e. a larger static force.
    sc = load(scen, {})
    window = span_window_m(sc.catenary, sc.simulation.eval_first_span,
                           sc.simulation.eval_last_span)
    zero_tasks, zero_index = [], []
    for v in speeds:
        base = res.get(("chosen", v))
        if not base or base.get("status") != "completed":
            continue
        rise = _mean_head_rise_m(base["run_dir"], window)
        fs = sc.pantograph.static_force_N + K_FRAME_N_M * rise
        zero_tasks.append(("run_speed", {"scenario": scen, "speed_kmh": v, "fmu": fmu,
                                         "overrides": {"pantograph.static_force_N": fs},
                                         "out_parent": str(out_dir / "runs")}))
        zero_index.append((FRAME_ZERO, v, K_FRAME_N_M * rise))
    for (name, v, dF), r in zip(zero_index, map_tasks(zero_tasks, workers)):
        r["static_force_offset_N"] = dF
        res[(name, v)] = r
    # The low-pass filter's shape, from the chosen runs' own records: an ideal (FFT) 20 Hz
    # cut instead of the 4th-order Butterworth run forward and backward.
    for v in speeds:
        base = res.get(("chosen", v))
        if base and base.get("status") == "completed":
            res[(BRICKWALL, v)] = _brickwall_stats(base, window, sc.output.lowpass_hz)
    order = list(dict.fromkeys(n for n, _ in res))
    return {"scenario": scen, "speeds_kmh": speeds, "variants": order,
            "what": {n: VARIANTS[n][0] if n in VARIANTS else EXTRA[n] for n in order},
            "runs": {f"{n}@{v:g}": r for (n, v), r in res.items()}}


def markdown(study: dict) -> str:
    out = []
    for v in study["speeds_kmh"]:
        rng = R.EN50318_2002[v]
        base = study["runs"].get(f"chosen@{v:g}", {})
        head = "| variant | " + " | ".join(
            QUANTITIES[k][0].split(" (")[0] + f" {QUANTITIES[k][1]}" for k in KEYS) + " |"
        out += [f"**{v:g} km/h**", "", head, "|---" * (len(KEYS) + 1) + "|",
                "| range | " + " | ".join(f"{rng[k][0]:g}-{rng[k][1]:g}" for k in KEYS) + " |"]
        for n in study["variants"]:
            r = study["runs"].get(f"{n}@{v:g}")
            if not r or r.get("status") != "completed":
                out.append(f"| {n} | " + " | ".join("failed" for _ in KEYS) + " |")
                continue
            cells = []
            for k in KEYS:
                x = r[k]
                lo, hi = rng[k]
                mark = "" if lo <= x <= hi else " *"
                if n == "chosen":
                    cells.append(f"{x:.2f}{mark}")
                else:
                    cells.append(f"{x:.2f} ({x - base[k]:+.2f}){mark}")
            out.append(f"| {n} | " + " | ".join(cells) + " |")
        out.append("")
    out.append("`*` outside the EN 50318 range; in brackets the change from `chosen`.")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python3 -m orchestrator.workflows.validation.sensitivity")
    ap.add_argument("--out", type=Path, default=Path("runs/en50318-sensitivity"))
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--variants", nargs="*", default=None, choices=list(VARIANTS))
    args = ap.parse_args(argv)
    study = run_study(args.out, args.workers, args.variants)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "sensitivity.json").write_text(json.dumps(study, indent=2) + "\n")
    sys.stdout.write(markdown(study) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
