"""A three-speed calibration that tries every effect of the library, serially and with its
candidates on a local Dask cluster: simulations run and wall times.

The data set is `pcsim synth-measurement` of a tension truth (contact x0.92, messenger
x1.05 in the truth's own FE model, on its mesh twice as fine) at 250, 300 and 350 km/h,
2 N noise, 20 Hz, 200 Hz, on the recovery tests' line (5 spans of the paper's, 0.25 m
elements, record 100-200 m; ``--spans 10 --record 100 400`` for the paper's whole line).
`pcsim calibrate` then screens every line, sensor and pantograph effect of the library
(with the located candidates the location proposes), fits and verifies the best, round
after round, once with ``workers=0`` (one after another in this process) and once with
``--workers`` local process workers. Both must keep the same effects with the same figures
(printed: the held-out RMS and the kept parameters).

Also the cost of one re-simulation split into the step and what is not the step: opening
the FMU, building a changed line (model, static state, factorisation) and the rest.

The figures depend on the load of the machine: on a shared one, say so with them.

    python benchmarks/calibration_speed.py [--workers 2] [--spans 5] [--record 100 200]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

SPEEDS = ("250", "300", "350")


def synth(out: Path, spans: int, record: tuple[str, str]) -> None:
    from orchestrator.cli import main

    last = max(2, spans - 1)
    args = ["synth-measurement", "--set", f"catenary.n_spans={spans}",
            "--set", f"simulation.eval_last_span={last}", "--set", "simulation.settle_s=0.2",
            "--element-length", "0.25", "--speeds", *SPEEDS, "--noise-N", "2",
            "--lowpass-hz", "20", "--sample-rate-hz", "200", "--record", *record,
            "--time-origin-s", "51234.5", "--seed", "11",
            "--truth-set", "catenary.contact_wire.tension_N=18400",
            "--truth-set", "catenary.messenger.tension_N=14700", "--out", str(out), "--json"]
    import contextlib
    import io

    with contextlib.redirect_stdout(io.StringIO()):
        code = main(args)
    if code != 0:
        raise SystemExit(f"synth-measurement failed ({code})")


def one_simulation(folder: Path) -> dict[str, float]:
    """One re-simulation's parts (s): total, step loop, FMU open, a changed line's build."""
    from orchestrator.coupling.pantographs import open_pantograph
    from orchestrator.fmi.builtin import resolve_fmu
    from orchestrator.scenario import load_scenario
    from orchestrator.workflows.calibration.simulate import Simulator

    sc = load_scenario(folder / "scenario.toml")
    fmu = resolve_fmu(sc, None)
    t0 = time.perf_counter()
    sim = Simulator(sc, fmu)
    t_sim = time.perf_counter() - t0
    sim.run(300.0, 230.0, {})  # numba compiled, caches warm
    t0 = time.perf_counter()
    sim.run(300.0, 230.0, {"aero_uplift": {"coefficient_N_s2_m2": 1e-3}})
    t_run = time.perf_counter() - t0
    t0 = time.perf_counter()
    fmu_, _ = open_pantograph(sc, fmu, sim.setup)
    fmu_.close()
    t_open = time.perf_counter() - t0
    from orchestrator.distributed import FmuPool

    pool = FmuPool()
    pool.release(open_pantograph(sc, fmu, sim.setup, pool)[0])
    t0 = time.perf_counter()
    pool.release(open_pantograph(sc, fmu, sim.setup, pool)[0])  # reset, as Simulator does
    t_reset = time.perf_counter() - t0
    pool.close_all()
    t0 = time.perf_counter()
    sim.line({"tension": {"contact_factor": 0.95, "messenger_factor": 1.0}})
    t_line = time.perf_counter() - t0
    return {"simulator_s": t_sim, "run_s": t_run, "fmu_open_s": t_open, "fmu_reset_s": t_reset,
            "line_build_s": t_line}


def calibrate_once(folder: Path, out: Path, workers: int) -> dict:
    from orchestrator.fmi.builtin import resolve_fmu
    from orchestrator.scenario import load_scenario
    from orchestrator.workflows.calibration.calibrate import calibrate
    from orchestrator.workflows.calibration.measured import load_measured

    sc = load_scenario(folder / "scenario.toml")
    data = load_measured(folder, sc.catenary.length_m, sc.pantograph.static_force_N)
    t0, c0 = time.perf_counter(), time.process_time()
    r = calibrate(data, sc, resolve_fmu(sc, None), out,
                  lambda m: print(f"    {m}", file=sys.stderr, flush=True), workers=workers)
    r["bench_wall_s"] = time.perf_counter() - t0
    r["bench_cpu_s"] = time.process_time() - c0  # this process only (not the workers)
    return r


def summary(r: dict) -> str:
    eff = ", ".join(f"{e['name']} {json.dumps(e['parameters'], sort_keys=True)}"
                    for e in r["effects"]) or "none"
    return (f"held-out {r['held_out']['rms_before_N']:.4f} -> "
            f"{r['held_out']['rms_after_N']:.4f} N; kept: {eff}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--spans", type=int, default=5)
    ap.add_argument("--record", nargs=2, default=("100", "200"))
    ap.add_argument("--skip-serial", action="store_true")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="pcsim-calspeed-") as tmp:
        d = Path(tmp) / "tension3"
        t0 = time.perf_counter()
        synth(d, a.spans, tuple(a.record))
        print(f"synth-measurement (3 speeds): {time.perf_counter() - t0:.1f} s")
        parts = one_simulation(d)
        print(f"one re-simulation at 300 km/h: {parts['run_s']:.2f} s; of it, opening the "
              f"FMU {parts['fmu_open_s'] * 1e3:.0f} ms (a loaded one reset, as the simulator "
              f"does: {parts['fmu_reset_s'] * 1e3:.0f} ms); a changed line's build (model, "
              f"static state, factorisation) {parts['line_build_s'] * 1e3:.0f} ms; the "
              f"simulator's set-up (once) {parts['simulator_s']:.2f} s")
        results = {}
        for w in ((a.workers,) if a.skip_serial else (0, a.workers)):
            r = calibrate_once(d, Path(tmp) / f"cal{w}", w)
            results[w] = r
            label = "serial" if w == 0 else f"{w} workers"
            print(f"{label:>10}: {r['simulations']} simulations ({r['lines_built']} lines "
                  f"built), wall {r['bench_wall_s']:.1f} s, CPU of this process "
                  f"{r['bench_cpu_s']:.1f} s, load average {os.getloadavg()[0]:.1f} on "
                  f"{os.cpu_count()} cores; {summary(r)}", flush=True)
        if len(results) == 2:
            s, p = results[0], results[a.workers]
            same = summary(s) == summary(p) and [t["name"] for t in s["tried"]] == \
                [t["name"] for t in p["tried"]]
            print(f"speed-up {s['bench_wall_s'] / p['bench_wall_s']:.2f}x; same candidates "
                  f"and figures: {same}")


if __name__ == "__main__":
    main()
