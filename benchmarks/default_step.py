"""Real-time factor of a full ``pcsim run`` at the default catenary step against the old
default (the trapezoidal rule at 0.25 ms), docs/benchmarks.md.

Runs ``pcsim run --element-length H --speed 305 --json`` (paper scenario, built-in pythonfmu
FMU) in fresh subprocesses, alternating the new default (no key: the corrected mass at the
automatic step, 0.5 ms at 0.25 m and 0.25 ms at 0.05 m) and the old one (``--set
simulation.integrator=trapezoidal --set simulation.time_step_s=0.00025``), so that a
machine's changing load falls on both alike; prints each run's wall time and real-time
factor, then per element length the best of each and their ratio.

    OPENBLAS_NUM_THREADS=1 python benchmarks/default_step.py [--lengths 0.25 0.05]
        [--repeat 3] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "benchmarks")]

from speed import run_once  # noqa: E402  (this checkout's benchmarks)

OLD = ["simulation.integrator=trapezoidal", "simulation.time_step_s=0.00025"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--lengths", type=float, nargs="+", default=[0.25, 0.05])
    ap.add_argument("--repeat", type=int, default=3, help="runs of each default per length")
    ap.add_argument("--speed", type=float, default=305.0, help="km/h")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    runs: dict[str, list[dict]] = {}
    for h in a.lengths:
        for _ in range(a.repeat):
            for name, sets in (("new", []), ("old", OLD)):
                r = run_once(h, a.speed, sets)
                row = {k: r.get(k) for k in ("wall_s", "real_time_factor", "time_step_s",
                                             "integrator", "simulated_s")}
                runs.setdefault(f"{h:g}|{name}", []).append(row)
                if not a.json:
                    print(f"{h:5.2f} m {name}: {row['integrator']} dt {row['time_step_s']:g} s,"
                          f" wall {row['wall_s']:.2f} s, RTF {row['real_time_factor']:.3f}",
                          flush=True)
    best = {}
    for h in a.lengths:
        new = min(runs[f"{h:g}|new"], key=lambda d: d["wall_s"])
        old = min(runs[f"{h:g}|old"], key=lambda d: d["wall_s"])
        best[f"{h:g}"] = {"new_wall_s": new["wall_s"], "old_wall_s": old["wall_s"],
                          "new_rtf": new["real_time_factor"],
                          "old_rtf": old["real_time_factor"],
                          "speed_up": old["wall_s"] / new["wall_s"]}
    if a.json:
        print(json.dumps({"runs": runs, "best": best}))
        return
    print(f"{'h m':>5} {'old wall s':>10} {'new wall s':>10} {'old RTF':>8} {'new RTF':>8} "
          f"{'speed-up':>8}")
    for h, b in best.items():
        print(f"{float(h):5.2f} {b['old_wall_s']:10.2f} {b['new_wall_s']:10.2f} "
              f"{b['old_rtf']:8.3f} {b['new_rtf']:8.3f} {b['speed_up']:8.2f}")


if __name__ == "__main__":
    main()
