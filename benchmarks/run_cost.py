"""Where the time of one short ``pcsim run`` goes, end to end (docs/benchmarks.md).

A calibration or a band runs many short simulations, so what is not the step counts. This
script runs ``pcsim run`` on the paper scenario (0.25 m elements by default) in a fresh
subprocess, with timers wrapped around its stages, and prints each stage's wall time and
share of the process:

- interpreter start and imports (to the CLI's ``main``),
- scenario load,
- ``prepare``: the model's assembly and its two static solutions,
- the pantograph FMU: resolved (built once per machine and cached), loaded and checked,
- the stepper's factorisation (``new_stepper``),
- the co-simulation loop less that factorisation (master, FMU, catenary sub-steps),
- the statistics (``summarize``, with the 20 Hz low-pass),
- the plots, with the import of the plotting module (matplotlib) when a run first plots,
- the interpreter's exit (from the last line of the run to the process's end),
- what is left (run folder, manifest, CSV, summary.json).

``--no-plots`` runs with ``output.plots = false`` (what a band's members and a calibration's
re-simulations do). ``--warm`` runs ``pcsim run`` twice in the one process and reports the
second run's stages: what a Dask worker or a calibration pays for each further run, once
the imports and the kernels are loaded (interpreter start and imports then read 0).

    OPENBLAS_NUM_THREADS=1 python benchmarks/run_cost.py [--element-length 0.25]
        [--speed 305] [--repeat 3] [--no-plots] [--warm] [--json]

Best of ``--repeat`` per stage (each repeat a fresh process). The figures depend on the
machine's load: run it on an idle machine to compare.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# Runs in the child: wraps the stages by their module attributes (each is looked up at call
# time by its caller), then calls the CLI's main as `pcsim run` would.
DRIVER = r"""
import json, sys, time
t_start = time.perf_counter()
import psutil
t0 = psutil.Process().create_time()
import time as _t
wall0 = _t.time()
born_s = wall0 - t0  # interpreter start to this line
T = {}
def timed(mod, name, key):
    f = getattr(mod, name)
    def wrapper(*a, **k):
        t = time.perf_counter()
        try:
            return f(*a, **k)
        finally:
            T[key] = T.get(key, 0.0) + time.perf_counter() - t
    setattr(mod, name, wrapper)
import importlib.util
class PlotsHook:
    # the plotting module is imported by the run itself when it plots (not before): time
    # that import and wrap its write_plots as it loads
    def find_spec(self, name, path=None, target=None):
        if name != "orchestrator.results.plots":
            return None
        sys.meta_path.remove(self)
        spec = importlib.util.find_spec(name)
        exec_module = spec.loader.exec_module
        def load(module):
            t = time.perf_counter()
            exec_module(module)
            T["plots"] = T.get("plots", 0.0) + time.perf_counter() - t
            timed(module, "write_plots", "plots")
        spec.loader.exec_module = load
        return spec
sys.meta_path.insert(0, PlotsHook())
t = time.perf_counter()
import orchestrator.cli.app as app
import orchestrator.run as run
import orchestrator.cli.common as common
import orchestrator.coupling.setup as setup
import orchestrator.results.summary as summary
import orchestrator.fmi.builtin as builtin
import orchestrator.coupling.pantographs as pantographs
T["imports"] = time.perf_counter() - t
timed(common, "load_scenario", "scenario")
timed(run, "prepare", "prepare")
timed(run, "resolve_fmu", "fmu_resolve")
timed(run, "open_pantograph", "fmu_open")
timed(setup, "new_stepper", "factor")
timed(run, "run_cosim", "loop")
timed(summary, "summarize", "statistics")
argv, warm = sys.argv[2:], sys.argv[1] == "warm"
if warm:  # a first run loads what a worker keeps; the second is the one reported
    app.main(argv)
    T.clear()
    T["imports"] = 0.0
sys.argv[1:] = argv
t = time.perf_counter()
rc = app.main()  # as the pcsim command calls it: its own command line
T["main"] = time.perf_counter() - t
T["born"] = 0.0 if warm else born_s
T["before_main"] = 0.0 if warm else t - t_start
T["end_wall"] = _t.time()
print("RUNCOST " + json.dumps(T), file=sys.stderr)
"""

STAGES = [("born", "interpreter start"), ("imports", "imports (CLI, run, results)"),
          ("scenario", "scenario load"), ("prepare", "assembly + static solutions"),
          ("fmu_resolve", "FMU resolved"), ("fmu_open", "FMU loaded and checked"),
          ("factor", "stepper factorisation"), ("loop_only", "co-simulation loop"),
          ("statistics", "statistics"), ("plots", "plots (and their import)"),
          ("exit", "interpreter exit"), ("rest", "run folder, CSV, summary, rest")]


def last_json(text: str) -> dict:
    """The last of the JSON documents printed one after another (two with --warm)."""
    dec, i, doc = json.JSONDecoder(), 0, None
    text = text.strip()
    while i < len(text):
        doc, i = dec.raw_decode(text, i)
        while i < len(text) and text[i].isspace():
            i += 1
    return doc


def one(h: float, speed: float, plots: bool = True, warm: bool = False) -> dict:
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", PYTHONPATH=str(ROOT))
    extra = [] if plots else ["--set", "output.plots=false"]
    with tempfile.TemporaryDirectory() as out:
        import time
        t = time.perf_counter()
        p = subprocess.run([sys.executable, "-c", DRIVER, "warm" if warm else "cold", "run",
                            "--element-length", str(h), "--speed", str(speed), "--json",
                            "--out", out, *extra],
                           env=env, capture_output=True, text=True, cwd=ROOT)
        total = time.perf_counter() - t
        ended = time.time()
    line = [ln for ln in p.stderr.splitlines() if ln.startswith("RUNCOST ")]
    if p.returncode != 0 or not line:
        raise SystemExit(f"pcsim run failed (exit {p.returncode}):\n{p.stderr[-2000:]}")
    T = json.loads(line[0][8:])
    s = last_json(p.stdout)
    T["exit"] = 0.0 if warm else max(0.0, ended - T.pop("end_wall"))
    T.pop("end_wall", None)
    T["loop_only"] = T["loop"] - T.get("factor", 0.0)
    # warm: the second run's own wall time, from main's start (the process's total is not
    # this run's)
    T["total"] = T["main"] if warm else total
    T["step_wall_s"] = s["wall_s"]
    T["simulated_s"] = s["wall_s"] * s["real_time_factor"]
    known = sum(T.get(k, 0.0) for k, _ in STAGES if k != "rest")
    T["rest"] = T["total"] - known
    return T


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--element-length", type=float, default=0.25)
    ap.add_argument("--speed", type=float, default=305.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-plots", action="store_true",
                    help="output.plots = false, as a band's members run")
    ap.add_argument("--warm", action="store_true",
                    help="the second of two runs in one process (a worker's further run)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    runs = [one(a.element_length, a.speed, plots=not a.no_plots, warm=a.warm)
            for _ in range(max(1, a.repeat))]
    best = {k: min(r.get(k, 0.0) for r in runs) for k in runs[0]}
    best["rest"] = min(r["rest"] for r in runs)
    if a.json:
        print(json.dumps({"element_length_m": a.element_length, "speed_kmh": a.speed,
                          "best": best, "runs": runs}, indent=1))
        return
    tot = min(r["total"] for r in runs)
    how = ("the second run in a process" if a.warm else "fresh processes") + \
        (", no plots" if a.no_plots else "")
    print(f"pcsim run, paper scenario, {a.element_length:g} m, {a.speed:g} km/h, "
          f"{best['simulated_s']:.2f} s simulated; best of {len(runs)}, {how}")
    print(f"{'stage':34s} {'wall s':>8s} {'share':>6s}")
    for k, label in STAGES:
        v = best.get(k, 0.0)
        print(f"{label:34s} {v:8.3f} {100 * v / tot:5.1f}%")
    print(f"{'run total' if a.warm else 'process total':34s} {tot:8.3f}")
    print(f"not the step: {tot - best['loop_only']:.3f} s "
          f"({100 * (tot - best['loop_only']) / tot:.0f} % of the process)")


if __name__ == "__main__":
    main()
