"""Load time of the catenary FMU in a fresh process, the first time and again.

Builds the catenary FMU of the paper scenario (``--element-length``, default 0.25 m, 5 spans),
then loads it in ``--runs`` (default 2) fresh Python processes one after another, each as a
host would (extract into a new temporary folder, instantiate, initialise, 3 steps:
:func:`orchestrator.interop.catenary_fmu.probe_load`), and prints each process's load
seconds and numba's cache hits and misses (a miss is a kernel compiled). The numba cache
starts empty (a temporary ``XDG_CACHE_HOME``) unless ``--keep-cache`` is given, so the first
process compiles and the later ones read the stable cache the FMU keeps at
``$XDG_CACHE_HOME/pcsim/numba/<hash of its sources>/``.

Usage: ``cd <worktree> && python benchmarks/catenary_fmu_load.py [--runs 3] [--keep-cache]``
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
sys.path.insert(0, str(ROOT))

from orchestrator.interop.catenary_fmu import build_catenary_fmu  # noqa: E402
from orchestrator.scenario import apply_overrides, load_scenario  # noqa: E402

PROBE = ("import json, sys; from orchestrator.interop.catenary_fmu import probe_load; "
         "print(json.dumps(probe_load(sys.argv[1])))")


def load_in_fresh_process(fmu: Path, env: dict) -> dict:
    """:func:`probe_load` in a new interpreter; its result (and the process's wall time)."""
    import time

    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, "-c", PROBE, str(fmu)], env=env, cwd=ROOT,
                         capture_output=True, text=True)
    if res.returncode != 0:
        raise SystemExit(f"probe failed:\n{res.stdout}{res.stderr}")
    out = json.loads(res.stdout.strip().splitlines()[-1])
    out["process_s"] = time.perf_counter() - t0
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--element-length", type=float, default=0.25)
    ap.add_argument("--runs", type=int, default=2)
    ap.add_argument("--keep-cache", action="store_true",
                    help="use the user's numba cache as it is (default: start empty)")
    a = ap.parse_args()
    sc = apply_overrides(load_scenario(), {"catenary.element_length_m": a.element_length,
                                           "catenary.n_spans": 5,
                                           "simulation.eval_last_span": 4})
    with tempfile.TemporaryDirectory(prefix="pcsim_bench_") as tmp:
        fmu = build_catenary_fmu(sc, Path(tmp) / "fmu")
        env = dict(os.environ, PYTHONPATH=str(ROOT))
        if not a.keep_cache:
            env["XDG_CACHE_HOME"] = str(Path(tmp) / "cache")
        print(f"catenary FMU {fmu.name}, {fmu.stat().st_size / 1e3:.0f} kB; numba cache "
              f"under {env.get('XDG_CACHE_HOME', '~/.cache')}/pcsim/numba/")
        print(f"{'process':>8} {'load s':>8} {'process s':>10} {'hits':>5} {'misses':>7}")
        for i in range(a.runs):
            r = load_in_fresh_process(fmu, env)
            print(f"{i + 1:>8} {r['load_s']:8.2f} {r['process_s']:10.2f} "
                  f"{r['cache_hits']:5d} {r['cache_misses']:7d}")
        print(f"kernels imported from {r['kernels_file']}")


if __name__ == "__main__":
    main()
