"""How large a residual does a line effect make, against the synthetic data's 2 N noise?

The calibration's line tests use 5 spans of the paper line at 0.25 m elements, a record of
100-200 m at 250 and 305 km/h, 2 N of noise and a 20 Hz low-pass. For each trial effect this
re-simulates the line with it (the calibration's own Simulator) and prints the RMS, over the
recorded stretch and in the 20 Hz band, of the contact force's change from the plain line:
an effect whose change is well below the noise's RMS in the band cannot be told from the
noise by a held-out test. Prints figures, asserts nothing.

Run from the repository root: python3 benchmarks/line_effect_visibility.py [NAME=JSON ...]
(default: the support stiffness factors below). A trial is ``name`` and its parameters as
JSON, e.g. ``support_stiffness='{"x_m": 150, "factor": 2}'``.
"""

from __future__ import annotations

import contextlib
import io
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from orchestrator.cli.app import main  # noqa: E402
from orchestrator.fmi.builtin import resolve_fmu  # noqa: E402
from orchestrator.results.stats import lowpass_zero_phase  # noqa: E402
from orchestrator.scenario import load_scenario  # noqa: E402
from orchestrator.workflows.calibration.simulate import Simulator  # noqa: E402

LINE = ["--set", "catenary.n_spans=5", "--set", "simulation.eval_last_span=4",
        "--set", "simulation.settle_s=0.2", "--element-length", "0.25"]
SPEEDS = (250.0, 305.0)
RECORD_M = (100.0, 200.0)
NOISE_N, BAND_HZ = 2.0, 20.0
TRIALS = [("support_stiffness", {"x_m": 150.0, "factor": f})
          for f in (0.5, 2.0, 5.0, 0.01, 1e-3, 1e-4)]


def scenario_folder(tmp: Path) -> Path:
    """A plain data set's folder (for its scenario.toml, the tests' line)."""
    d = tmp / "plain"
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        code = main(["synth-measurement", *LINE, "--speeds", *[f"{v:g}" for v in SPEEDS],
                     "--record", *[f"{x:g}" for x in RECORD_M], "--out", str(d), "--json"])
    assert code == 0
    return d


def band_rms(t, x, dF) -> float:
    m = (x >= RECORD_M[0]) & (x <= RECORD_M[1])
    fs = 1.0 / float(t[1] - t[0])
    return float(np.sqrt(np.mean(lowpass_zero_phase(dF, fs, BAND_HZ)[m] ** 2)))


def main_(argv: list[str]) -> None:
    trials = [(a.split("=", 1)[0], json.loads(a.split("=", 1)[1])) for a in argv] or TRIALS
    with tempfile.TemporaryDirectory() as tmp:
        sc = load_scenario(scenario_folder(Path(tmp)) / "scenario.toml")
        sim = Simulator(sc, resolve_fmu(sc, None))
        x_end = RECORD_M[1] + 10.0
        plain = {v: sim.run(v, x_end, {}) for v in SPEEDS}
        # synth-measurement's noise is low-passed like the signal and scaled to NOISE_N RMS
        # over the record: all of it in the band
        print(f"noise {NOISE_N:g} N RMS in the {BAND_HZ:g} Hz band; a held-out RMS halved "
              f"needs a change of at least {NOISE_N * np.sqrt(3):.2f} N RMS "
              "(sqrt(s^2 + n^2) >= 2 n)")
        for name, p in trials:
            t0 = time.perf_counter()
            figs = []
            for v in SPEEDS:
                r = sim.run(v, x_end, {name: p})
                figs.append(band_rms(r.t_s, r.x_m, r.force_N - plain[v].force_N))
            print(f"{name} {json.dumps(p)}: force change RMS in band "
                  + ", ".join(f"{f:.2f} N at {v:g} km/h" for f, v in zip(figs, SPEEDS))
                  + f" ({time.perf_counter() - t0:.1f} s)")
        sim.close()


if __name__ == "__main__":
    main_(sys.argv[1:])
