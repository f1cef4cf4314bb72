"""First-run compile time of the stepper's numba kernels: per kernel, and what a first run
pays.

Kernels: in a fresh subprocess with an empty numba cache (``NUMBA_CACHE_DIR`` a new
temporary folder), each kernel a line on the main wires alone uses is called once in
dependency order (a kernel that calls another is timed after it, so each figure is that
kernel's own compilation), then what a line with extra wires adds (the segment dispatch),
and the CPU time (``time.process_time``: what the compiler spent, whatever else the
machine runs) and the wall time of each first call are printed; a second subprocess on the
filled cache gives the load time every later run pays.

Runs: a subprocess that builds a Stepper and takes 200 steps with a contact, on the
paper's line (0.25 m) and on a 7-span line with a 3-span overlap, first with an empty
cache and then with the filled one; the difference of their CPU times is what compiling
costs the first run. ``--repeat`` takes the least of several fresh caches.

    python benchmarks/compile_time.py [--repeat 1] [--json]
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

KERNELS = r"""
import json, time
t_imp = time.process_time(), time.perf_counter()
import numpy as np
from catenary_fe import kernels as k
out = {"import numba + kernels": (time.process_time() - t_imp[0],
                                  time.perf_counter() - t_imp[1])}
KD = k.KD
n = 2 * KD + 3
v = np.zeros(n)
D = np.zeros((KD + 1, n))
L = np.zeros((n, KD))
LT = np.ascontiguousarray(L.T)
one = (np.array([0, n]), np.array([KD]))
two = (np.array([0, 2, n]), np.array([KD, KD]))
nn = 3 * 4
vv = np.zeros(nn)
dd = k.DropperData([0], [2], [0.0], 0.0, 1.0, [1.0], [0], [1], [np.zeros(1)], [0], [1],
                   [np.zeros(1)])
ka = k.contact_arrays(1, nn)
ka["clen"][0] = nn
steps = [
    ("rhs_solve (rhs5, forward5, backward5)",
     lambda: k._rhs_solve_kernel(True, True)(v, D, v, v, L, LT, v.copy(), *one, *one)),
    ("_gesv", lambda: k._gesv(np.eye(2), np.ones(2))),
    ("_newmark", lambda: k._newmark(v.copy(), v.copy(), v.copy(), 1.0, v, True)),
    ("_active_set", lambda: k.active_set(vv.copy(), vv.copy(), vv.copy(), ka,
                                         np.zeros((1, 1)), dd, np.zeros(1, dtype=bool),
                                         vv, 1.0, 30)),
    ("contacts_step (narrow)", lambda: k._warm_step(True)),
    ("kernels._compile() (rest)", lambda: k._compile()),
    ("extra wires: rhs_solve (segments)",
     lambda: k._rhs_solve_kernel(False, False)(v, D, v, v, L, LT, v.copy(), *two, *two)),
    ("extra wires: contacts_step (segments)", lambda: k._warm_step(False)),
]
for name, fn in steps:
    c, w = time.process_time(), time.perf_counter()
    fn()
    out[name] = (time.process_time() - c, time.perf_counter() - w)
print(json.dumps(out))
"""

RUN = r"""
import dataclasses, json, sys, time
c0 = time.process_time()
from catenary_fe.dynamic import Stepper
from catenary_fe.params import OverlapParams
from catenary_fe.static import static_catenary
from orchestrator.scenario import load_scenario
sc = load_scenario().with_overrides(element_length_m=0.25)
cat = sc.catenary
if sys.argv[1] == "overlap":
    cat = dataclasses.replace(cat, n_spans=7, overlap=OverlapParams(first_span=3, n_spans=3))
model, st, _ = static_catenary(cat)
s = Stepper(model, 2.5e-4, st.u, contact=sc.contact, integrator="trapezoidal")
lift = sc.pantograph.static_force_N / sc.contact.stiffness_N_m
v = 300 / 3.6
for i in range(1, 201):
    x = 60.0 + v * 2.5e-4 * i
    s.step(x_m=x, z_head=s.wire_z(x) + lift, v_head=0.0)
print(json.dumps(time.process_time() - c0))
"""


def child(code: str, cache: str, *args: str):
    env = dict(os.environ, NUMBA_CACHE_DIR=cache, PYTHONPATH=str(ROOT),
               OPENBLAS_NUM_THREADS="1")
    r = subprocess.run([sys.executable, "-c", code, *args], env=env, capture_output=True,
                       text=True, check=True, cwd=ROOT)
    return json.loads(r.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    first, load, runs = None, None, {}
    for _ in range(a.repeat):
        with tempfile.TemporaryDirectory() as cache:
            f = child(KERNELS, cache)
            g = child(KERNELS, cache)
        first = f if first is None else {k: min(first[k], f[k]) for k in f}
        load = g if load is None else {k: min(load[k], g[k]) for k in g}
        for case in ("paper", "overlap"):
            with tempfile.TemporaryDirectory() as cache:
                cold, warm = child(RUN, cache, case), child(RUN, cache, case)
            old = runs.get(case, (float("inf"),) * 3)
            runs[case] = min(old, (cold - warm, cold, warm))
    if a.json:
        print(json.dumps({"first": first, "cached": load, "runs": runs}, indent=1))
        return
    print(f"{'kernel':>40} {'compile cpu s':>13} {'wall s':>7} {'cached cpu s':>12} "
          f"{'wall s':>7}")
    for k in first:
        print(f"{k:>40} {first[k][0]:13.2f} {first[k][1]:7.2f} {load[k][0]:12.3f} "
              f"{load[k][1]:7.3f}")
    narrow = [k for k in first if not k.startswith(("import", "extra"))]
    tot = [sum(d[k][i] for k in narrow) for d in (first, load) for i in (0, 1)]
    print(f"{'a line on the main wires alone':>40} {tot[0]:13.2f} {tot[1]:7.2f} "
          f"{tot[2]:12.3f} {tot[3]:7.3f}")
    print()
    print(f"{'first run (200 steps), CPU s':>40} {'compiling':>10} {'empty cache':>12} "
          f"{'filled':>7}")
    for case, (d, cold, warm) in runs.items():
        print(f"{case:>40} {d:10.2f} {cold:12.2f} {warm:7.2f}")


if __name__ == "__main__":
    main()
