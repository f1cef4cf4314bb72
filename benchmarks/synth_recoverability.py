"""Can each synthetic data set be fitted by a plain library form within 15 %?

For each effect of docs/calibration_data.md's table: write the data set with
`pcsim synth-measurement` (3 speeds, 2 N noise, 20 Hz, 100-250 m of a 6-span line), then fit
the effect's ONE main parameter in its plain form (aero all on the head without a linear
term; friction -F*sign on the head's velocity; a pure sinusoid; a linear head stiffness;
the strip's stiffness with its mass and damping known; a plain channel shift) on the model's
discretisation (0.25 m, the scenario's step) by a bounded 1-D search of the RMS residual in
the band, and print fitted / equivalent. This says whether the truth's details bias a plain
fit beyond the tests' 15 % -- independently of `pcsim calibrate`. Prints figures, asserts
nothing. Run from the repository root: python3 benchmarks/synth_recoverability.py [EFFECT...]
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.optimize import minimize_scalar

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from orchestrator.cli.app import main  # noqa: E402
from orchestrator.coupling import prepare, run_cosim  # noqa: E402
from orchestrator.results.stats import lowpass_zero_phase  # noqa: E402
from orchestrator.scenario import load_scenario  # noqa: E402
from orchestrator.workflows.synth.effects import TruthPort  # noqa: E402
from orchestrator.workflows.synth.generate import truth_pantograph  # noqa: E402

LINE = ["--set", "catenary.n_spans=6", "--set", "simulation.eval_last_span=5",
        "--set", "simulation.settle_s=0.2", "--element-length", "0.25"]
SPEEDS = [250.0, 280.0, 305.0]
EFFECTS = {
    "aero_uplift": ("aero_uplift:coefficient_N_s2_m2=0.004", "coefficient_N_s2_m2"),
    "time_offset": ("time_offset:offset_s=0.015", "offset_s"),
    "head_mode": ("head_mode:mass_kg=2,stiffness_N_m=20000,damping_N_s_m=20", "stiffness_N_m"),
    "frame_friction": ("frame_friction:force_N=8", "force_N"),
    "wire_irregularity": ("wire_irregularity:amplitude_m=0.005,wavelength_m=50", "amplitude_m"),
    "head_stiffness_nonlinear": ("head_stiffness_nonlinear:coefficient_N_m2=1e6",
                                 "coefficient_N_m2"),
    # the same friction data fitted with the plain form on the lower frame, not the head
    "frame_friction@frame": ("frame_friction:force_N=8", "force_N"),
}


class PlainPort(TruthPort):
    """Plain library forms: aero on the head, friction on the head's velocity, a linear
    head stiffness (the others are the truth's forms with their details switched off)."""

    def _forces(self, t):
        fh = fu = fl = 0.0
        e = self.effects
        if "aero_uplift" in e:
            fh += e["aero_uplift"]["coefficient_N_s2_m2"] * self.kin.speed(t) ** 2
        if "plain_friction_frame" in e:
            fl -= e["plain_friction_frame"]["force_N"] * math.tanh(self.inner.state()[5] / 2e-3)
        if "plain_friction" in e:
            fh -= e["plain_friction"]["force_N"] * math.tanh(self.inner.head()[1] / 2e-3)
        if "plain_nonlinear" in e:
            y = self.inner.state()
            c = float(y[1] - y[0]) - self._c0
            extra = e["plain_nonlinear"]["coefficient_N_m2"] * c * abs(c)
            fh += extra
            fu -= extra
        return fh, fu, fl


def plain(name: str, value: float | None) -> dict:
    if value is None:
        return {}
    if name == "aero_uplift":
        return {"aero_uplift": {"coefficient_N_s2_m2": value}}
    if name == "head_mode":
        return {"head_mode": {"mass_kg": 2.0, "stiffness_N_m": value, "damping_N_s_m": 20.0}}
    if name == "frame_friction":
        return {"plain_friction": {"force_N": value}}
    if name == "frame_friction@frame":
        return {"plain_friction_frame": {"force_N": value}}
    if name == "wire_irregularity":
        return {"wire_irregularity": {"amplitude_m": value, "wavelength_m": 50.0,
                                      "phase_rad": 0.0, "harmonic2_ratio": 0.0,
                                      "harmonic2_phase_rad": 0.0}}
    if name == "head_stiffness_nonlinear":
        return {"plain_nonlinear": {"coefficient_N_m2": value}}
    return {}


def model_force(sc, v, effects):
    setup = prepare(sc, v)
    port = PlainPort(truth_pantograph(sc, setup.z_head0_m), setup.kin, effects,
                     sc.pantograph.static_force_N)
    r = run_cosim(setup, port)
    fs = 1 / sc.simulation.macro_step_s
    return r.col("t_s"), r.col("x_m"), lowpass_zero_phase(r.col("contact_force_N"), fs, 20.0)


def residual_rms(sc, recs, name, value, shift_s=0.0):
    sq, n = 0.0, 0
    for v, a in recs.items():
        t, x, F = model_force(sc, v, plain(name, value))
        # the record's instants from its positions; the force channel shifted by shift_s
        tr = np.interp(a[:, 1], x, t) - shift_s
        res = a[:, 2] - np.interp(tr, t, F)
        sq += float(np.sum(res**2))
        n += len(res)
    return math.sqrt(sq / n)


def main_(names):
    for name in names:
        spec, key = EFFECTS[name]
        with tempfile.TemporaryDirectory() as tmp:
            d = Path(tmp) / name
            with contextlib.redirect_stdout(io.StringIO()), \
                    contextlib.redirect_stderr(io.StringIO()):
                code = main(["synth-measurement", *LINE, "--speeds",
                             *[f"{v:g}" for v in SPEEDS], "--noise-N", "2", "--record", "100",
                             "250", "--effect", spec, "--seed", "11", "--out", str(d),
                             "--json"])
            assert code == 0
            truth = json.loads((d / "truth.json").read_text())
            want = truth["library_equivalent"][name.split("@")[0]][key]
            sc = load_scenario(d / "scenario.toml")
            recs = {r["speed_kmh"]: np.loadtxt(d / r["file"], delimiter=",", skiprows=1)
                    for r in truth["runs"]}
        t0 = time.perf_counter()
        before = residual_rms(sc, recs, name, None)
        evals = [0]

        def f(value):
            evals[0] += 1
            if name == "time_offset":
                return residual_rms(sc, recs, name, 0.0, shift_s=value)
            return residual_rms(sc, recs, name, value)

        if name == "time_offset":  # one simulation per speed, the shift is free
            cache = {v: model_force(sc, v, {}) for v in recs}

            def f(value):  # noqa: F811
                evals[0] += 1
                sq, n = 0.0, 0
                for v, a in recs.items():
                    t, x, F = cache[v]
                    res = a[:, 2] - np.interp(np.interp(a[:, 1], x, t) - value, t, F)
                    sq += float(np.sum(res**2))
                    n += len(res)
                return math.sqrt(sq / n)

        res = minimize_scalar(f, bounds=(0.3 * want, 2.0 * want), method="bounded",
                              options={"xatol": 0.005 * abs(want)})
        print(f"{name:26s} {key} fitted {res.x:.4g}  equivalent {want:.4g}  "
              f"({100 * (res.x / want - 1):+.1f} %)  rms before {before:.2f} N after "
              f"{res.fun:.2f} N  ({evals[0]} evaluations, {time.perf_counter() - t0:.0f} s)",
              flush=True)


if __name__ == "__main__":
    main_(sys.argv[1:] or list(EFFECTS))
