"""Memory and speed of the FE catenary stepper on long lines (docs/benchmarks.md).

For 10, 40 and 100 spans of the paper's catenary (0.25 m elements by default), each case in
a fresh subprocess so that one case's peak cannot mask another's, prints: DOF, droppers,
peak memory (``ru_maxrss`` of that subprocess), orchestrator/sizing.py's estimate for a
whole ``pcsim run`` of that line (which adds about 180 MiB: the FMU, results and plots),
set-up time (model with its static state; stepper), microseconds per stepper step with the
penalty contact and the droppers active (the head moved at 305 km/h from the start of the
3rd span, riding the wire at the static force's penetration so the contact holds, at the
scenario's 0.25 ms step; ``cont %`` and ``slack`` show the contact and the most droppers
slack at once), and two floors measured in the same subprocess: one
banded solve with the factor (``benchmarks/stepper.py``'s floor, LAPACK ``dpbtrs``) and
the time to stream the banded factor twice (a BLAS dot of the factor with itself, best of
many: what any forward plus backward substitution must read), with the per-step ratio to
each.

    OPENBLAS_NUM_THREADS=1 python benchmarks/long_lines.py [--spans 10 40 100]
        [--element-length 0.25] [--steps 2000] [--json]

Run it with ``OPENBLAS_NUM_THREADS=1`` on a shared machine (see benchmarks/stepper.py).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "benchmarks")]  # this checkout's packages; stepper.py


def stream_factor_twice_us(cb: np.ndarray, repeats: int = 200) -> float:
    """Least time (us) to read the banded factor ``cb`` twice: ``ddot(f, f)`` streams
    ``f`` once at the machine's memory (or cache) bandwidth; best of ``repeats``."""
    from scipy.linalg.blas import ddot

    f = np.ascontiguousarray(cb).ravel()
    best = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        ddot(f, f)
        ddot(f, f)
        best = min(best, time.perf_counter() - t)
    return best * 1e6


def case(n_spans: int, h: float, n_steps: int) -> dict:
    """One line length, in this process: set-up, stepping with contact, floors."""
    from stepper import bare_solve_us

    from catenary_fe.dynamic import Stepper
    from catenary_fe.static import static_catenary
    from orchestrator.coupling import BASE_COLUMNS
    from orchestrator.coupling.sizing import check_fits
    from orchestrator.scenario import load_scenario

    sc = load_scenario()
    cat = sc.with_overrides(element_length_m=h, n_spans=n_spans).catenary
    sim = sc.simulation
    dt = sim.time_step_s
    est = check_fits(length_m=cat.length_m, element_length_m=h, n_spans=n_spans,
                     droppers_per_span=cat.n_droppers, n_supports=n_spans + 1, n_rows=0,
                     n_base_columns=len(BASE_COLUMNS), time_step_s=dt, available_bytes=None)
    t = time.perf_counter()
    model, st, _ = static_catenary(cat)
    model_s = time.perf_counter() - t
    t = time.perf_counter()
    s = Stepper(model, dt, st.u, contact=sc.contact)
    stepper_s = time.perf_counter() - t
    v = sim.speed_kmh / 3.6
    x0 = (sim.eval_first_span - 1) * cat.span_m
    lift = sc.pantograph.static_force_N / sc.contact.stiffness_N_m
    in_contact = most_slack = 0
    t = time.perf_counter()
    for k in range(n_steps):
        # the head rides the wire at the static force's penetration (from the wire's height
        # under it at the step's start, as the master's extrapolation does): contact held
        z_head = s.wire_at(x0 + v * k * dt)[0] + lift
        s.step(x_m=x0 + v * (k + 1) * dt, z_head=z_head)
        in_contact += s.in_contact
        most_slack = max(most_slack, int(np.count_nonzero(s.slack)))
    per_step_us = (time.perf_counter() - t) / n_steps * 1e6
    solve_us = bare_solve_us(s)
    stream_us = stream_factor_twice_us(s._cb)
    return {"n_spans": n_spans, "element_length_m": h, "dt_s": dt, "n_dof": model.n_dof,
            "n_droppers": model.n_droppers, "estimate_bytes": est["total"],
            "model_setup_s": model_s, "stepper_setup_s": stepper_s, "steps": n_steps,
            "contact_pct": 100.0 * in_contact / n_steps, "most_slack_droppers": most_slack,
            "us_per_step": per_step_us, "solve_floor_us": solve_us,
            "stream_floor_us": stream_us, "ratio_to_solve": per_step_us / solve_us,
            "ratio_to_stream": per_step_us / stream_us}


def measure(n_spans: int, h: float, n_steps: int) -> dict:
    """:func:`case` in a fresh subprocess; adds its peak memory (``ru_maxrss``)."""
    from orchestrator.coupling.sizing import child_peak_rss

    with tempfile.TemporaryFile("w+") as out:
        code, wall, peak = child_peak_rss(
            [sys.executable, __file__, "--case", str(n_spans), "--element-length", str(h),
             "--steps", str(n_steps)], cwd=ROOT, stdout=out, env=dict(os.environ))
        out.seek(0)
        text = out.read()
    if code != 0:
        raise SystemExit(f"case {n_spans} spans failed (exit {code}):\n{text}")
    r = json.loads(text.strip().splitlines()[-1])
    r.update({"peak_bytes": peak, "wall_s": wall})
    return r


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--spans", type=int, nargs="+", default=[10, 40, 100])
    ap.add_argument("--element-length", type=float, default=0.25, help="m (default 0.25)")
    ap.add_argument("--steps", type=int, default=2000, help="stepper steps timed per case")
    ap.add_argument("--json", action="store_true", help="one JSON object per case")
    ap.add_argument("--case", type=int, help=argparse.SUPPRESS)  # the subprocess's own run
    a = ap.parse_args()
    if a.case is not None:
        print(json.dumps(case(a.case, a.element_length, a.steps)))
        return
    if not a.json:
        print(f"{'spans':>5} {'h m':>5} {'DOF':>7} {'drop':>5} {'peak MiB':>8} {'est MiB':>7} "
              f"{'model s':>7} {'step s':>6} {'cont %':>6} {'slack':>5} {'us/step':>8} "
              f"{'solve us':>8} {'strm us':>7} {'/solve':>6} {'/strm':>6}")
    for n in a.spans:
        r = measure(n, a.element_length, a.steps)
        if a.json:
            print(json.dumps(r), flush=True)
            continue
        print(f"{r['n_spans']:5d} {r['element_length_m']:5.2f} {r['n_dof']:7d} "
              f"{r['n_droppers']:5d} {r['peak_bytes'] / 2**20:8.0f} "
              f"{r['estimate_bytes'] / 2**20:7.0f} {r['model_setup_s']:7.2f} "
              f"{r['stepper_setup_s']:6.2f} {r['contact_pct']:6.1f} "
              f"{r['most_slack_droppers']:5d} {r['us_per_step']:8.0f} "
              f"{r['solve_floor_us']:8.0f} {r['stream_floor_us']:7.0f} "
              f"{r['ratio_to_solve']:6.2f} {r['ratio_to_stream']:6.2f}", flush=True)


if __name__ == "__main__":
    main()
