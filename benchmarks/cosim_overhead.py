"""Cost of the FMI exchange and the master's bookkeeping on top of the bare stepper.

Runs the paper scenario at 305 km/h three ways over the same steps and prints wall time
and microseconds per macro step:

- bare: the stepper alone, penalty contact against a prescribed (constant) head height;
- monolithic: the 3-DOF pantograph solved inside the stepper's step (no FMI);
- co-simulation: the pythonfmu FMU (and the C FMU) through the master, default scheme.

    python benchmarks/cosim_overhead.py [--element-length 0.25] [--fmu builtin:Panto3DOF_C]
"""

from __future__ import annotations

import argparse
import time

from catenary_fe.dynamic import Stepper
from orchestrator.cosim import prepare, run_cosim, run_monolithic
from orchestrator.run import open_pantograph, resolve_fmu
from orchestrator.scenario import load_scenario


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--element-length", type=float, default=None)
    ap.add_argument("--repeat", type=int, default=3, help="runs per path (best is shown)")
    ap.add_argument("--fmu", nargs="+", default=["builtin:Pantograph3DOF",
                                                  "builtin:Panto3DOF_C"])
    a = ap.parse_args()
    sc = load_scenario()
    if a.element_length:
        sc = sc.with_overrides(element_length_m=a.element_length)
    setup = prepare(sc)
    dt, H = sc.simulation.time_step_s, sc.simulation.macro_step_s
    n = int(round(setup.t_end_s / dt))
    kin = setup.kin

    def bare_run() -> float:
        s = Stepper(setup.model, dt, setup.u_lift, contact=sc.contact, f0=setup.f_lift)
        t = time.perf_counter()
        for k in range(n):
            s.step(x_m=kin.position((k + 1) * dt), z_head=setup.z_head0_m)
        return time.perf_counter() - t

    # best of a few runs: the machine is shared, and the floor is what we compare
    bare = min(bare_run() for _ in range(a.repeat))
    print(f"{sc.catenary.element_length_m:g} m elements, {setup.model.n_dof} DOF, dt {dt:g} s, "
          f"H {H:g} s, {n} steps ({n * dt:.2f} s simulated)")
    print(f"{'path':>34} {'wall s':>8} {'us/step':>9} {'vs bare':>8}")
    print(f"{'bare stepper':>34} {bare:8.2f} {bare / n * 1e6:9.1f} {'':>8}")
    w = min(run_monolithic(setup).wall_s for _ in range(a.repeat))
    print(f"{'monolithic (no FMI)':>34} {w:8.2f} {w / n * 1e6:9.1f} "
          f"{100 * (w / bare - 1):+7.1f}%")
    for ref in a.fmu:
        sc2 = sc if ref == sc.pantograph.fmu else load_scenario(
            "scenarios/vendor_c3dof.toml").with_overrides(
            element_length_m=sc.catenary.element_length_m)
        walls = []
        for _ in range(a.repeat):
            fmu, z_off = open_pantograph(sc2, resolve_fmu(sc2, ref), setup)
            try:
                walls.append(run_cosim(setup, fmu, z_offset_m=z_off).wall_s)
            finally:
                fmu.close()
        w = min(walls)
        print(f"{'co-simulation ' + ref:>34} {w:8.2f} {w / n * 1e6:9.1f} "
              f"{100 * (w / bare - 1):+7.1f}%")


if __name__ == "__main__":
    main()
