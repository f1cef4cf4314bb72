"""Is the time-step jump near loss of contact made by events inside a step?

Runs the monolithic reference (0.25 m, force sampled at 1 ms) at several time steps with the
Stepper's active-set rules as built, with the contact made bilateral (it never opens), and
with the droppers made bilateral too (a linear system: no events at all), and prints the
filtered std of each. The rules are patched on a copy of ``Stepper._advance_with_sets`` for
this process only, so the Stepper runs its NumPy path here (``kernels.available`` answers
False in this process), which agrees with the compiled kernels to round-off.
docs/results.md, "Time-step convergence", quotes its output.

    python studies/dt_events.py [--speed 350] [--dt 0.001 0.0005 0.00025 0.000125]
"""

from __future__ import annotations

import argparse
import inspect
import textwrap

import catenary_fe.dynamic as dyn
from orchestrator.coupling import prepare, run_monolithic
from orchestrator.results.summary import summarize
from orchestrator.scenario import apply_overrides, load_scenario

_BUILT = dyn.Stepper._advance_with_sets
# the active-set rules of _advance_with_sets and their bilateral replacements: every contact
# stays closed (it pulls as well as pushes), every dropper keeps its state (all taut at rest)
RULES = {"contact": ("new_closed = [F[0] > 0.0] if one else [f > 0.0 for f in F]",
                     "new_closed = [True] * nc"),
         "droppers": ("new_slack = self._E_minus_l + u_d <= 0.0", "new_slack = slack")}


def patched(bilateral: tuple[str, ...]):
    src = textwrap.dedent(inspect.getsource(_BUILT))
    for name in bilateral:
        old, new = RULES[name]
        if old not in src:
            raise SystemExit(f"the active-set rule for {name} changed; update RULES")
        src = src.replace(old, new)
    ns = dict(vars(dyn))
    exec(src, ns)  # noqa: S102 - our own source, patched for this study
    return ns["_advance_with_sets"]


def std_at(speed_kmh: float, dt: float) -> float:
    sc = apply_overrides(load_scenario(), {"catenary.element_length_m": 0.25,
                                           "simulation.time_step_s": dt,
                                           "simulation.macro_step_s": dt,
                                           "output.plots": False})
    setup = prepare(sc, speed_kmh)
    return summarize(setup, run_monolithic(setup, record_every_s=1e-3))["std_N"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--speed", type=float, default=350.0)
    ap.add_argument("--dt", type=float, nargs="+", default=[1e-3, 5e-4, 2.5e-4, 1.25e-4])
    a = ap.parse_args()
    dyn.kernels.available = lambda: False  # the patched rules live in the NumPy path only
    built = _BUILT
    for label, bil in (("as built", ()), ("contact bilateral", ("contact",)),
                       ("contact and droppers bilateral", ("contact", "droppers"))):
        dyn.Stepper._advance_with_sets = patched(bil) if bil else built
        stds = [std_at(a.speed, dt) for dt in a.dt]
        print(f"{label:>32}: std " + " / ".join(f"{s:.2f}" for s in stds)
              + " N at dt = " + " / ".join(f"{dt * 1e3:g}" for dt in a.dt) + " ms", flush=True)
    dyn.Stepper._advance_with_sets = built


if __name__ == "__main__":
    main()
