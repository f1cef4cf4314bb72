"""Cost per metre of line of the stepper: today's line against a line given span by span.

Steps the FE catenary with one penalty contact moving at 305 km/h (the head held at the
wire's static height under it plus F/k_contact, so that it stays in contact) and prints, for
each case, the line length, DOFs, the best microseconds per step over ``--repeat`` batches of
``--steps`` steps, and that per metre of line (wall; and CPU time, the steadier figure on a
loaded machine). Cases: ``paper`` (scenarios/paper.toml),
``ranged`` (the same line given as one [[catenary.spans]] range), ``bridge``
(scenarios/bridge.toml: uneven spans and height changes, the heads shifted by the reference).

    OPENBLAS_NUM_THREADS=1 python benchmarks/line_cost.py [--cases paper ranged bridge]
        [--steps 4000] [--repeat 5] [--element-length 0.05]

Run it with one BLAS thread on a shared machine; compare cases of one invocation (the
batches of the cases alternate, so a load that comes and goes hits them alike).
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE.parent)]  # this checkout's packages

from catenary_fe.dynamic import Stepper  # noqa: E402 (after the path set-up above)
from catenary_fe.static import static_catenary  # noqa: E402
from orchestrator.scenario import load_scenario  # noqa: E402


def scenario(case: str, h: float):
    root = HERE.parent / "scenarios"
    if case == "bridge":
        sc = load_scenario(root / "bridge.toml")
    else:
        sc = load_scenario(root / "paper.toml")
        if case == "ranged":
            from catenary_fe.params import SpanRange

            sc = replace(sc, catenary=replace(sc.catenary, spans=(
                SpanRange(count=sc.catenary.n_spans),)))
    return sc.with_overrides(element_length_m=h)


def prepare(case: str, h: float, dt: float):
    sc = scenario(case, h)
    model, st, _ = static_catenary(sc.catenary)
    s = Stepper(model, dt, st.u, contact=sc.contact)
    F = sc.pantograph.static_force_N
    return sc, s, st.u, F / sc.contact.stiffness_N_m


def batch(case_state, x0: float, v: float, n: int) -> float:
    sc, s, u0, lift = case_state
    state = s.save()
    dt = s.dt
    z = [s.wire_z(x0 + v * dt * k) + lift for k in range(1, n + 1)]  # heights (reference too)
    t, c = time.perf_counter(), time.process_time()
    for k in range(1, n + 1):
        s.step(x_m=x0 + v * dt * k, z_head=z[k - 1], v_head=0.0)
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    s.restore(state)
    return np.array([wall, cpu]) / n


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", nargs="+", default=["paper", "ranged", "bridge"])
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--element-length", type=float, default=0.05)
    ap.add_argument("--dt", type=float, default=0.00025)
    a = ap.parse_args(argv)
    states = {c: prepare(c, a.element_length, a.dt) for c in a.cases}
    best = {c: np.full(2, np.inf) for c in a.cases}
    v = 305.0 / 3.6
    for _ in range(a.repeat):
        for c in a.cases:  # alternate the cases batch by batch
            best[c] = np.minimum(best[c], batch(states[c], 120.0, v, a.steps))
    print(f"{'case':8s} {'line m':>7s} {'DOF':>7s} {'us/step':>9s} {'ns/step/m':>10s} "
          f"{'cpu ns/m':>9s}")
    for c in a.cases:
        sc, s, _, _ = states[c]
        L = sc.catenary.length_m
        us, cpu = best[c] * 1e6
        print(f"{c:8s} {L:7.0f} {s.model.n_dof:7d} {us:9.1f} {us * 1e3 / L:10.1f} "
              f"{cpu * 1e3 / L:9.1f}")


if __name__ == "__main__":
    main()
