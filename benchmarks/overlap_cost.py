"""Cost of a line of two tension sections with an overlap (catenary.overlap) against the
paper's line: set-up wall time, memory, and the stepper's microseconds per step and per
metre of line (wall, and CPU time: on a loaded machine the CPU figure is the steadier),
with one penalty contact moving at 300 km/h (the head held at the wire's
static height under it plus F/k_contact, as benchmarks/line_cost.py does), both in section
A (one contact wire) and in the overlap's middle span (two contact wires, two contacts).

Cases: ``paper`` (scenarios/paper.toml, 500 m), ``one_section`` (the paper's line in 37
spans, 1850 m, one tension section: the same length as the next), ``two_sections``
(scenarios/two_sections.toml, 1850 m), ``3km`` (the same wires in 60 spans, sections of 31
and 32 spans with a 3-span overlap at spans 29-31, 3000 m), ``3km_one`` (those 60 spans as
one tension section: the 3 km line's cost without its overlap, same length and arrays).

    OPENBLAS_NUM_THREADS=1 python benchmarks/overlap_cost.py [--element-length 0.25]
        [--steps 2000] [--repeat 3] [--cases paper two_sections 3km] [--whole-band]

The banded sweeps and right-hand side run by segments of rows, each at the width its rows
need (catenary_fe/kernels.py, "variable band"); ``--whole-band`` adds, for every case
with an overlap, a twin ``<case>/whole`` run as one segment at the
widest half-bandwidth over the whole line (the same numbers to round-off), so that one
invocation measures both.

Memory is the process's peak resident set after each case's set-up (ru_maxrss, growing:
read the increase from case to case) and the model's matrices and stepper's arrays
counted in bytes.
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE.parent)]  # this checkout's packages

from catenary_fe.dynamic import Stepper  # noqa: E402 (after the path set-up above)
from catenary_fe.params import OverlapParams  # noqa: E402
from catenary_fe.static import static_catenary  # noqa: E402
from orchestrator.scenario import load_scenario  # noqa: E402


def scenario(case: str, h: float):
    root = HERE.parent / "scenarios"
    if case == "paper":
        sc = load_scenario(root / "paper.toml")
    else:
        sc = load_scenario(root / "two_sections.toml")
        if case == "one_section":
            sc = replace(sc, catenary=replace(sc.catenary, overlap=None))
        if case == "3km":
            sc = replace(sc, catenary=replace(sc.catenary, n_spans=60, overlap=OverlapParams(
                first_span=29, n_spans=3, rise_m=(0.0, 0.0, 0.0, 0.5))))
        if case == "3km_one":
            sc = replace(sc, catenary=replace(sc.catenary, n_spans=60, overlap=None))
    return sc.with_overrides(element_length_m=h)


def whole_band(s) -> None:
    """One segment at the stored half-bandwidth over the whole line (before the segment
    tables: every row at the widest width)."""
    kern = s._kern
    one = (np.array([0, kern.n], dtype=np.int64), np.array([kern.Lb.shape[1]], dtype=np.int64))
    kern.segments = one
    kern.m_segments = (one[0], np.array([kern.Dm.shape[0] - 1], dtype=np.int64))
    if kern.Dk is not None:
        kern.k_segments = (one[0], np.array([kern.Dk.shape[0] - 1], dtype=np.int64))


def prepare(case: str, h: float, dt: float):
    sc = scenario(case.split("/")[0], h)
    t = time.perf_counter()
    model, st, _ = static_catenary(sc.catenary)
    s = Stepper(model, dt, st.u, contact=sc.contact)
    setup_s = time.perf_counter() - t
    if case.endswith("/whole"):
        whole_band(s)
    F = sc.pantograph.static_force_N
    nbytes = sum(A.data.nbytes + A.indices.nbytes + A.indptr.nbytes
                 for A in (model.K, model.K_wires, model.M)) + s._cb.nbytes \
        + sum(z.nbytes for z in s._zcols)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return sc, s, F / sc.contact.stiffness_N_m, setup_s, nbytes, rss


def batch(state, x0: float, v: float, n: int) -> float:
    sc, s, lift = state[:3]
    saved = s.save()
    dt = s.dt
    z = [s.wire_z(x0 + v * dt * k) + lift for k in range(1, n + 1)]
    t, c = time.perf_counter(), time.process_time()
    for k in range(1, n + 1):
        s.step(x_m=x0 + v * dt * k, z_head=z[k - 1], v_head=0.0)
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    s.restore(saved)
    return np.array([wall, cpu]) / n


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", nargs="+", default=["paper", "one_section", "two_sections",
                                                   "3km"])
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--element-length", type=float, default=0.25)
    ap.add_argument("--dt", type=float, default=0.00025)
    ap.add_argument("--whole-band", action="store_true",
                    help="also run each overlap case at one width over the whole line")
    a = ap.parse_args(argv)
    if a.whole_band:
        a.cases = [c for case in a.cases for c in
                   ([case] if case in ("paper", "one_section", "3km_one")
                    else [case, case + "/whole"])]
    states = {c: prepare(c, a.element_length, a.dt) for c in a.cases}
    v = 300.0 / 3.6
    plain = ("paper", "one_section", "3km_one")
    where = {c: [("A", 120.0)] + ([] if c.split("/")[0] in plain else [
        ("overlap", (states[c][0].catenary.overlap.first_span) * 50.0 + 5.0)])
        for c in a.cases}
    best = {(c, w): np.full(2, np.inf) for c in a.cases for w, _ in where[c]}
    for _ in range(a.repeat):
        for c in a.cases:  # alternate the cases batch by batch
            for w, x0 in where[c]:
                best[c, w] = np.minimum(best[c, w], batch(states[c], x0, v, a.steps))
    print(f"element {a.element_length:g} m, dt {a.dt * 1e3:g} ms, best of {a.repeat} x "
          f"{a.steps} steps")
    print(f"{'case':13s} {'line m':>7s} {'DOF':>7s} {'set-up s':>9s} {'MB arrays':>9s} "
          f"{'RSS MB':>7s} {'where':>8s} {'us/step':>9s} {'ns/step/m':>10s} {'cpu ns/m':>9s}")
    for c in a.cases:
        sc, s, _, setup_s, nbytes, rss = states[c]
        L = sc.catenary.length_m
        for w, _ in where[c]:
            us, cpu = best[c, w] * 1e6
            print(f"{c:13s} {L:7.0f} {s.model.n_dof:7d} {setup_s:9.2f} {nbytes / 1e6:9.1f} "
                  f"{rss:7.0f} {w:>8s} {us:9.1f} {us * 1e3 / L:10.1f} {cpu * 1e3 / L:9.1f}")


if __name__ == "__main__":
    main()
