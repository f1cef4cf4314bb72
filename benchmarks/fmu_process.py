"""Cost of running the pantograph FMU in a child process, per macro step.

Prints, for our pythonfmu FMU (``builtin:Pantograph3DOF``) and the C FMU (``Panto3DOF_C``),
the microseconds of one master round trip (set contact force + doStep + get head) in process
(:class:`orchestrator.fmi.checked.CoSimFMU`) and in a child process
(:class:`orchestrator.fmi.child.ChildFMU`), the difference, and the child's start-up time; then
the wall time per macro step of a short co-simulation (``--element-length``, default 0.25 m,
to the end of span 4) in both modes, so the overhead can be read against a real step.

Usage: ``cd <worktree> && python benchmarks/fmu_process.py [-n 5000] [--no-run]``
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from orchestrator.fmi.checked import CoSimFMU  # noqa: E402
from orchestrator.fmi.child import ChildFMU  # noqa: E402
from orchestrator.scenario import FmuMapping  # noqa: E402
from pantograph_fmu.vendor import MAPPING  # noqa: E402

VENDOR_MAPPING = FmuMapping(**MAPPING)
H = 1e-3  # s, the paper's macro step


def per_step_us(cls, path: Path, mapping: FmuMapping, n: int, repeats: int = 5
                ) -> tuple[float, float]:
    """(best mean µs per round trip over ``repeats`` blocks of ``n`` steps, open+setup s)."""
    t0 = time.perf_counter()
    f = cls.open(path, mapping, {})
    try:
        f.setup(0.0, 145.0, 0.0)
        t_open = time.perf_counter() - t0
        k = 0
        best = float("inf")
        for r in range(repeats + 1):  # the first block warms up
            t1 = time.perf_counter()
            for _ in range(n):
                f.set_contact_force(150.0)
                f.do_step(k * H, H)  # t = k*H, never accumulated
                f.head()
                k += 1
            if r:
                best = min(best, (time.perf_counter() - t1) / n)
    finally:
        f.close()
    return best * 1e6, t_open


def run_step_us(fmu: str, process: str, element_length_m: float) -> tuple[float, int]:
    """Wall µs per macro step of a short run (the run's own timer) and its step count."""
    from orchestrator.run import execute_run
    from orchestrator.scenario import apply_overrides, load_scenario

    sc = load_scenario(None)
    sets = {"catenary.element_length_m": element_length_m, "simulation.eval_last_span": 4,
            "output.plots": False, "pantograph.process": process, "pantograph.fmu": fmu}
    if fmu != "builtin:Pantograph3DOF":
        sets.update({"pantograph.parameters": {}, **{f"pantograph.mapping.{k}": v for k, v in
                     MAPPING.items()}})
    sc = apply_overrides(sc, sets)
    with tempfile.TemporaryDirectory() as out:
        s = execute_run(replace(sc), out_parent=Path(out), show_progress=False, argv=[])
    n = round(s["simulated_s"] / s["macro_step_s"])
    return s["wall_s"] / n * 1e6, n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-n", type=int, default=5000, help="steps per timed block")
    ap.add_argument("--element-length", type=float, default=0.25, metavar="M")
    ap.add_argument("--no-run", action="store_true", help="skip the co-simulation runs")
    args = ap.parse_args()

    from orchestrator.fmi.builtin import ensure_builtin

    fmus = [("builtin:Pantograph3DOF", ensure_builtin("Pantograph3DOF"), FmuMapping()),
            ("builtin:Panto3DOF_C", ensure_builtin("Panto3DOF_C"), VENDOR_MAPPING)]
    print(f"FMU round trip (set force + doStep + get head), best of 5 x {args.n} steps:")
    print(f"{'FMU':<24} {'in-process us':>14} {'child us':>10} {'extra us':>9} "
          f"{'child start s':>14}")
    for name, path, mapping in fmus:
        t_in, _ = per_step_us(CoSimFMU, path, mapping, args.n)
        t_ch, t_open = per_step_us(ChildFMU, path, mapping, args.n)
        print(f"{name:<24} {t_in:14.1f} {t_ch:10.1f} {t_ch - t_in:9.1f} {t_open:14.2f}")
    if args.no_run:
        return
    print(f"\nco-simulation wall time per macro step, element {args.element_length:g} m, "
          f"to the end of span 4:")
    print(f"{'FMU':<24} {'in-process us':>14} {'child us':>10} {'extra %':>8} {'steps':>6}")
    for name, _, _ in fmus:
        t_in, n = run_step_us(name, "in", args.element_length)
        t_ch, _ = run_step_us(name, "child", args.element_length)
        print(f"{name:<24} {t_in:14.1f} {t_ch:10.1f} {100 * (t_ch / t_in - 1):8.1f} {n:6d}")


if __name__ == "__main__":
    main()
