"""A 12-point speed sweep serially and on the local Dask cluster: speed-up and overhead.

Runs the same sweep (the paper scenario, 0.25 m elements by default, speeds 250:415:15)
twice into fresh folders: once with ``workers=0`` (one after another in this process, the
FMU pool reused as on a worker) and once on a local cluster of ``--workers`` process workers.
Prints the wall times, the speed-up, and the per-point overhead of the distribution:

- cluster start and shutdown (timed alone, an empty cluster);
- per point, the cluster's busy worker time not spent inside the runs:
  ``(workers * (wall - start) - sum of the points' own times) / points`` (scheduling,
  moving the plain-data items and rows, idle workers at the end of the sweep);
- FMU loading: opening (check, extract, load, instantiate) and initialising a fresh FMU
  against resetting a pooled one and initialising it, timed in this process.

The figures depend on the load of the machine: on a shared one, say so with them.

    python benchmarks/sweep_dask.py [--element-length 0.25] [--workers 2] [--last-span 4]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def fmu_loading(sc, n: int = 5) -> tuple[float, float]:
    """(fresh open + setup, pooled reset + setup) in seconds, median of ``n``."""
    from orchestrator.distributed import FmuPool
    from orchestrator.fmi.builtin import resolve_fmu
    from orchestrator.fmi.checked import CoSimFMU

    path, pan = resolve_fmu(sc), sc.pantograph
    fresh, pooled = [], []
    for _ in range(n):
        t = time.perf_counter()
        f = CoSimFMU.open(path, pan.mapping, pan.parameters)
        f.setup(0.0, pan.static_force_N, 0.0)
        fresh.append(time.perf_counter() - t)
        f.close()
    pool = FmuPool()
    pool.release(pool.acquire(path, pan.mapping, pan.parameters))
    for _ in range(n):
        t = time.perf_counter()
        f = pool.acquire(path, pan.mapping, pan.parameters)
        f.setup(0.0, pan.static_force_N, 0.0)
        pooled.append(time.perf_counter() - t)
        pool.release(f)
    pool.close_all()
    return statistics.median(fresh), statistics.median(pooled)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--element-length", type=float, default=0.25)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--last-span", type=int, default=4,
                    help="end of the evaluation window (shorter runs)")
    ap.add_argument("--speeds", default="250:415:15", help="12 speeds by default")
    args = ap.parse_args()

    from orchestrator.distributed import open_client
    from orchestrator.scenario import apply_overrides, load_scenario
    from orchestrator.workflows.sweep import SPEED_KEY, parse_speeds, run_sweep

    sc = apply_overrides(load_scenario("scenarios/paper.toml"), {
        "catenary.element_length_m": args.element_length,
        "simulation.eval_last_span": args.last_span, "output.plots": False})
    speeds = parse_speeds([args.speeds])
    axes = [(SPEED_KEY, speeds)]
    n = len(speeds)
    print(f"{n} points ({args.speeds} km/h), element {args.element_length:g} m, window to "
          f"span {args.last_span}; {os.cpu_count()} cores, load average "
          f"{os.getloadavg()[0]:.1f} at start")

    fresh, pooled = fmu_loading(sc)
    print(f"FMU loading, per point: fresh open + setup {fresh * 1e3:.1f} ms, pooled reset + "
          f"setup {pooled * 1e3:.1f} ms")

    t = time.perf_counter()
    with open_client(workers=args.workers):
        pass
    start = time.perf_counter() - t
    print(f"local cluster of {args.workers} workers: start + shutdown {start:.1f} s")

    with tempfile.TemporaryDirectory(prefix="pcsim_bench_sweep_") as tmp:
        t = time.perf_counter()
        serial = run_sweep(sc, axes, out_dir=Path(tmp) / "serial", workers=0)
        t_serial = time.perf_counter() - t
        t = time.perf_counter()
        dist = run_sweep(sc, axes, out_dir=Path(tmp) / "cluster", workers=args.workers)
        t_dist = time.perf_counter() - t
    for name, r in (("serial", serial), ("cluster", dist)):
        bad = [x for x in r["runs"] if x["status"] != "completed"]
        if bad:
            raise SystemExit(f"{name}: {len(bad)} points failed: {bad[0].get('error')}")
    same = all(a["std_N"] == b["std_N"] and a["mean_N"] == b["mean_N"]
               for a, b in zip(serial["runs"], dist["runs"]))
    own_serial = sum(x["wall_s"] for x in serial["runs"])
    own_dist = sum(x["wall_s"] for x in dist["runs"])
    per_point = (args.workers * (t_dist - start) - own_dist) / n
    print(f"serial (in this process): {t_serial:.1f} s, of which the points' own time "
          f"{own_serial:.1f} s ({own_serial / n:.2f} s a point)")
    print(f"cluster ({args.workers} workers): {t_dist:.1f} s wall, the points' own time "
          f"{own_dist:.1f} s ({own_dist / n:.2f} s a point)")
    print(f"speed-up: {t_serial / t_dist:.2f} (without the cluster start: "
          f"{t_serial / max(t_dist - start, 1e-9):.2f}; ideal {args.workers})")
    print(f"distribution overhead per point (busy worker time outside the runs): "
          f"{per_point:.2f} s; figures identical serial vs cluster: {same}")
    print(f"load average at end {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
