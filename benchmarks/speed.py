"""Speed of the whole ``pcsim run`` co-simulation loop against the floor (docs/benchmarks.md).

For each element length (default 0.25 and 0.05 m), runs ``python3 -m orchestrator.cli.app run
--element-length H --speed 305 --json`` (paper scenario, built-in pythonfmu FMU, the
default step: the corrected mass at 0.5 ms at 0.25 m, 0.25 ms at 0.05 m; the old default is
``--set simulation.integrator=trapezoidal --set simulation.time_step_s=0.00025``) in a fresh
subprocess, best of ``--repeat``, and prints the ``wall_s`` it
reports (its co-simulation loop: master, FMU and stepper), the real-time factor, the
microseconds per catenary sub-step (all included), and, measured in this process on the
same line: the floor (the time to read the banded factor twice, best of many passes, what
any forward plus backward substitution must stream), the stepper's compiled solve alone,
LAPACK ``dpbtrs`` for comparison, and the per-step ratio to the floor. It then prints the
budget per sub-step that the target real-time factors (6 at 0.25 m, 2 at 0.05 m) leave.

The kernels' compile time is measured in two fresh subprocesses with an empty numba cache
(``NUMBA_CACHE_DIR``): the first compiles and writes the cache, the second loads it (what
every later ``pcsim run`` pays).

    OPENBLAS_NUM_THREADS=1 python benchmarks/speed.py [--lengths 0.25 0.05] [--repeat 3]
        [--speed 305] [--json] [--set KEY=VALUE ...] [--no-compile]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "benchmarks")]  # this checkout's packages

TARGET_RTF = {0.25: 6.0, 0.05: 2.0}  # the real-time factors docs/benchmarks.md weighs


def _best_us(fn, repeats: int = 300) -> float:
    best = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best * 1e6


def floors(h: float) -> dict:
    """The floor and the solves on the paper line at element length h, in this process."""
    from long_lines import stream_factor_twice_us
    from scipy.linalg.lapack import dpbtrs

    from catenary_fe.dynamic import Stepper
    from catenary_fe.static import static_catenary
    from orchestrator.scenario import load_scenario

    sc = load_scenario()
    model, st, _ = static_catenary(sc.with_overrides(element_length_m=h).catenary)
    s = Stepper(model, sc.simulation.time_step_s, st.u, contact=sc.contact)
    b = np.random.default_rng(0).standard_normal(model.n_dof)
    out = np.empty_like(b)
    res = {"n_dof": model.n_dof, "stream_floor_us": stream_factor_twice_us(s._cb, 500),
           "dpbtrs_us": _best_us(lambda: dpbtrs(s._cb, b, lower=0))}
    if s._kern is not None:
        res["kernel_solve_us"] = _best_us(lambda: s._kern.solve(b, out))
        res["kernel_rhs_solve_us"] = _best_us(
            lambda: (s._kern.rhs(s._f_const, s._r, s._q, out), s._kern.solve(out, out)))
    return res


def run_once(h: float, speed_kmh: float, sets: list[str] = ()) -> dict:
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    extra = [a for kv in sets for a in ("--set", kv)]
    with tempfile.TemporaryDirectory() as out:
        p = subprocess.run([sys.executable, "-m", "orchestrator.cli", "run", "--element-length",
                            str(h), "--speed", str(speed_kmh), "--json", "--out", out, *extra],
                           cwd=ROOT, env=env, capture_output=True, text=True, check=False)
    if p.returncode != 0:
        raise SystemExit(f"pcsim run failed at {h} m:\n{p.stderr[-2000:]}")
    return json.loads(p.stdout)


def compile_times() -> dict:
    """Seconds of the kernels' first use with an empty cache, then with that cache."""
    code = ("import sys; sys.path.insert(0, sys.argv[1]); from catenary_fe import kernels; "
            "kernels._compile(); print(kernels.compile_seconds())")
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        times = []
        for _ in range(2):
            p = subprocess.run([sys.executable, "-c", code, str(ROOT)], env=env,
                               capture_output=True, text=True, check=True)
            times.append(float(p.stdout.strip().splitlines()[-1]))
    return {"compile_s": times[0], "cached_load_s": times[1]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--lengths", type=float, nargs="+", default=[0.25, 0.05])
    ap.add_argument("--repeat", type=int, default=3, help="runs per length (best is shown)")
    ap.add_argument("--speed", type=float, default=305.0, help="km/h")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a scenario key for the runs, e.g. simulation.integrator="
                    "corrected-mass (repeatable)")
    ap.add_argument("--no-compile", action="store_true",
                    help="skip the compile-time measurement")
    a = ap.parse_args()
    rows = []
    for h in a.lengths:
        runs = [run_once(h, a.speed, a.set) for _ in range(a.repeat)]
        r = min(runs, key=lambda d: d["wall_s"])
        f = floors(h)
        sub = round(r["simulated_s"] / r["time_step_s"])
        per = r["wall_s"] / sub * 1e6
        row = {"element_length_m": h, "n_dof": r["n_dof"], "wall_s": r["wall_s"],
               "walls_s": [d["wall_s"] for d in runs], "simulated_s": r["simulated_s"],
               "real_time_factor": r["real_time_factor"], "sub_steps": sub,
               "us_per_sub_step": per, **f, "ratio_to_floor": per / f["stream_floor_us"]}
        target = TARGET_RTF.get(h)
        if target:
            row["target_rtf"] = target
            row["budget_us_per_sub_step"] = r["simulated_s"] / target / sub * 1e6
        rows.append(row)
    ct = {"compile_s": float("nan"), "cached_load_s": float("nan")} if a.no_compile else \
        compile_times()
    if a.json:
        print(json.dumps({"runs": rows, **ct}))
        return
    print(f"{'h m':>5} {'DOF':>6} {'wall s':>7} {'RTF':>5} {'us/sub':>7} {'floor us':>8} "
          f"{'ratio':>5} {'kern us':>7} {'k+rhs us':>8} {'dpbtrs':>7} {'target':>6} "
          f"{'budget us':>9}")
    for r in rows:
        print(f"{r['element_length_m']:5.2f} {r['n_dof']:6d} {r['wall_s']:7.2f} "
              f"{r['real_time_factor']:5.2f} {r['us_per_sub_step']:7.1f} "
              f"{r['stream_floor_us']:8.1f} {r['ratio_to_floor']:5.2f} "
              f"{r.get('kernel_solve_us', float('nan')):7.1f} "
              f"{r.get('kernel_rhs_solve_us', float('nan')):8.1f} {r['dpbtrs_us']:7.1f} "
              f"{r.get('target_rtf', float('nan')):6.1f} "
              f"{r.get('budget_us_per_sub_step', float('nan')):9.1f}")
    print(f"kernels: first compile {ct['compile_s']:.2f} s, cached load {ct['cached_load_s']:.2f} s"
          f"; load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
