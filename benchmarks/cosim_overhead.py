"""Cost of the FMI exchange and the master's bookkeeping on top of the bare stepper.

The co-simulation is run once (best of ``--repeat``) with each FMU; then the bare stepper is
run alone on *exactly the same inputs*: the head positions and velocities the master handed
it (its order-2 extrapolation of the FMU's outputs, recomputed from the recorded history
before the timed loop). Both do the same solves, slack droppers and contact changes, so the
difference is the FMI calls plus the master's bookkeeping (extrapolation, recording the row,
the run-folder rows). The co-simulation, the bare replay and the replay port (below) alternate
run by run, so that a burst of load on this shared machine hits all of them alike. The
contact forces of all three paths are checked equal to 1e-9 N.

To split the two costs, the master is also run with a *replay port* in place of the FMU: a
Python object that hands back the recorded head outputs and does nothing else. Its excess
over the bare stepper is the master's bookkeeping alone. The monolithic reference (the
pantograph inside the FE step) is shown for scale.

    python benchmarks/cosim_overhead.py [--element-length 0.25] [--repeat 3]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from catenary_fe.dynamic import Stepper
from catenary_fe.kinematics import extrapolate as _extrapolate
from orchestrator.coupling import prepare, run_cosim, run_monolithic
from orchestrator.coupling.pantographs import open_pantograph
from orchestrator.fmi.builtin import resolve_fmu
from orchestrator.scenario import load_scenario

FMUS = {"builtin:Pantograph3DOF": "scenarios/paper.toml",
        "builtin:Panto3DOF_C": "scenarios/vendor_c3dof.toml"}


def replay_inputs(r, order: int):
    """The (x, z_head, v_head) the master gave the stepper at every step (H = dt)."""
    z, v, t = r.col("head_z_m"), r.col("head_v_m_s"), r.col("t_s")
    n = len(t) - 1
    zp, vp = np.empty(n), np.empty(n)
    for k in range(n):
        h = min(k + 1, 3)
        z0, z1, z2 = z[k], z[max(k - 1, 0)], z[max(k - 2, 0)]
        v0, v1, v2 = v[k], v[max(k - 1, 0)], v[max(k - 2, 0)]
        zp[k] = _extrapolate(z0, z1, z2, h, order, 1.0)
        vp[k] = _extrapolate(v0, v1, v2, h, order, 1.0)
    return zp, vp


class ReplayPort:
    """Stands in for the FMU: hands back the head outputs a co-simulation recorded (in the
    FMU's own frame), so the master repeats that run exactly with no FMI call at all."""

    def __init__(self, r, z_offset_m: float):
        self._z = r.col("head_z_m") - z_offset_m
        self._v = r.col("head_v_m_s")
        self._k = 0

    def set_contact_force(self, F_N: float) -> None:
        pass

    def do_step(self, t_s: float, h_s: float) -> None:
        self._k += 1

    def head(self) -> tuple[float, float]:
        return float(self._z[self._k]), float(self._v[self._k])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--element-length", type=float, default=None)
    ap.add_argument("--repeat", type=int, default=3, help="runs per path (best is shown)")
    a = ap.parse_args()
    base = load_scenario()
    h = a.element_length or base.catenary.element_length_m
    sc = base.with_overrides(element_length_m=h)
    setup = prepare(sc)
    dt, H = sc.simulation.time_step_s, sc.simulation.macro_step_s
    if abs(H - dt) > 1e-12:
        raise SystemExit("this benchmark replays H = dt runs only")
    n = int(round(setup.t_end_s / dt))
    kin = setup.kin
    print(f"{h:g} m elements, {setup.model.n_dof} DOF, dt = H = {dt:g} s, {n} steps "
          f"({n * dt:.2f} s simulated), best of {a.repeat}")
    print(f"{'path':>40} {'wall s':>7} {'us/step':>8} {'over bare':>10}")
    xs = np.array([kin.position(k * H + dt) for k in range(n)])  # as the master does
    for ref, path in FMUS.items():
        sc2 = load_scenario(path).with_overrides(element_length_m=h)
        walls, bares, port_walls, replay = [], [], [], None
        same = True
        # Co-simulation, bare replay and replay port alternate, so that a burst of load on
        # this shared machine hits all three alike; the best of each is compared.
        for _ in range(a.repeat):
            fmu, z_off = open_pantograph(sc2, resolve_fmu(sc2), setup)
            try:
                r = run_cosim(setup, fmu, z_offset_m=z_off)
            finally:
                fmu.close()
            walls.append(r.wall_s)
            if replay is None:
                replay = r, replay_inputs(r, sc2.simulation.extrapolation_order)
            F_ref = replay[0].col("contact_force_N")
            zp, vp = replay[1]
            s = Stepper(setup.model, dt, setup.u_lift, contact=sc.contact, f0=setup.f_lift)
            t = time.perf_counter()
            F = [s.step(x_m=xs[k], z_head=zp[k], v_head=vp[k]) for k in range(n)]
            bares.append(time.perf_counter() - t)
            rp = run_cosim(setup, ReplayPort(replay[0], z_off), z_offset_m=z_off)
            port_walls.append(rp.wall_s)
            # the same contact forces to 1e-9 N on every path
            same = (same and np.allclose(F, F_ref[1:], rtol=0, atol=1e-9)
                    and np.allclose(rp.col("contact_force_N"), F_ref, rtol=0, atol=1e-9))
        bare, w = min(bares), min(walls)
        print(f"{'bare stepper, same inputs' + ('' if same else ' (MISMATCH)'):>40} {bare:7.2f} "
              f"{bare / n * 1e6:8.1f}")
        wp = min(port_walls)
        print(f"{'master + replay port (bookkeeping only)':>40} {wp:7.2f} {wp / n * 1e6:8.1f} "
              f"{100 * (wp / bare - 1):+9.1f}%")
        print(f"{'co-simulation ' + ref:>40} {w:7.2f} {w / n * 1e6:8.1f} "
              f"{100 * (w / bare - 1):+9.1f}%")
    w = min(run_monolithic(setup).wall_s for _ in range(a.repeat))
    print(f"{'monolithic reference (no FMI)':>40} {w:7.2f} {w / n * 1e6:8.1f}")


if __name__ == "__main__":
    main()
