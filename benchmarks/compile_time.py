"""First-run compile time of the stepper's numba kernels, per kernel.

In a fresh subprocess with an empty numba cache (``NUMBA_CACHE_DIR`` a new temporary
folder), each kernel is called once in dependency order (a kernel that calls another is
timed after it, so each figure is that kernel's own compilation), and the CPU time
(``time.process_time``: what the compiler spent, whatever else the machine runs) and the
wall time of each first call are printed; then a second subprocess on the filled cache
gives the load time every later run pays. ``--repeat`` takes the least of several fresh
caches.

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

CHILD = r"""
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
nn = 3 * 4
vv = np.zeros(nn)
dd = k.DropperData([0], [2], [0.0], 0.0, 1.0, [1.0], [0], [1], [np.zeros(1)], [0], [1],
                   [np.zeros(1)])
ka = k.contact_arrays(1, nn)
ka["clen"][0] = nn
ss, sw = k.band_segments(np.full(n, KD), KD)
LT = np.zeros((0, 0))
Solver = type("S", (), {"Lb": np.zeros((nn, KD)), "rd2": np.ones(nn), "LT": LT,
                        "segments": k.band_segments(np.full(nn, KD), KD)})
Contact = type("C", (), {"stiffness_N_m": 1.0, "damping_N_s_m": 0.0})
steps = [
    ("_rhs_t (+ _rhs, _edge_row)", lambda: k._rhs_t(v, D, v, v.copy(), ss, sw)),
    ("_forward_t (+ _forward)", lambda: k._forward_t(v, L, LT, v.copy(), ss, sw, 0)),
    ("_backward_t (+ _backward)", lambda: k._backward_t(v, v, L, LT, v.copy(), ss, sw, 0)),
    ("_rhs_solve_t", lambda: k._rhs_solve_t(v, D, v, v, L, LT, v.copy(), ss, sw, ss, sw)),
    ("_newmark", lambda: k._newmark(v.copy(), v.copy(), v.copy(), 1.0, v, True)),
    ("_active_set", lambda: k.active_set(vv.copy(), vv.copy(), vv.copy(), ka,
                                         np.zeros((1, 1)), dd, np.zeros(1, dtype=bool),
                                         vv, 1.0, 30)),
    ("_contact_terms + _contacts_step", lambda: k.contacts_step(
        Solver, vv.copy(), vv.copy(), vv.copy(), vv.copy(), ka, Contact, 1.0,
        np.zeros((1, 1)), dd, np.zeros(1, dtype=bool), vv, 30)),
]
for name, fn in steps:
    c, w = time.process_time(), time.perf_counter()
    fn()
    out[name] = (time.process_time() - c, time.perf_counter() - w)
c, w = time.process_time(), time.perf_counter()
k._compile()  # what a Stepper pays on top (everything above is compiled by now)
out["kernels._compile (rest)"] = (time.process_time() - c, time.perf_counter() - w)
print(json.dumps(out))
"""


def child(cache: str) -> dict:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache, PYTHONPATH=str(ROOT))
    r = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True,
                       text=True, check=True, cwd=ROOT)
    return json.loads(r.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    first, load = None, None
    for _ in range(a.repeat):
        with tempfile.TemporaryDirectory() as cache:
            f = child(cache)
            g = child(cache)
        first = f if first is None else {k: min(first[k], f[k]) for k in f}
        load = g if load is None else {k: min(load[k], g[k]) for k in g}
    if a.json:
        print(json.dumps({"first": first, "cached": load}, indent=1))
        return
    print(f"{'kernel':>34} {'compile cpu s':>13} {'wall s':>7} {'cached cpu s':>12} "
          f"{'wall s':>7}")
    for k in first:
        print(f"{k:>34} {first[k][0]:13.2f} {first[k][1]:7.2f} {load[k][0]:12.3f} "
              f"{load[k][1]:7.3f}")
    tot = [sum(v[i] for k, v in d.items() if not k.startswith("import"))
           for d in (first, load) for i in (0, 1)]
    print(f"{'all kernels':>34} {tot[0]:13.2f} {tot[1]:7.2f} {tot[2]:12.3f} {tot[3]:7.3f}")


if __name__ == "__main__":
    main()
