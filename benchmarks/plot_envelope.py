"""A long run's contact-force and uplift plots drawn whole against through their envelope
(``orchestrator.results.plots.envelope``: each run of samples' extremes), docs/benchmarks.md.

A synthetic record of ``--samples`` macro steps (default 30 000: 30 s at 1 ms) with a raw
force like a run's (a 20 Hz-filtered part plus noise) and ``--supports`` uplift lines; best
of ``--repeat`` per way, alternated.

    python benchmarks/plot_envelope.py [--samples 30000] [--supports 11] [--repeat 3]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

import orchestrator.results.plots as plots


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=30_000)
    ap.add_argument("--supports", type=int, default=11)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    rng = np.random.default_rng(0)
    n = a.samples
    t = np.arange(n) * 1e-3
    x = 84.7 * t
    f_flt = 150 + 40 * np.sin(2 * np.pi * x / 50) + 25 * np.sin(2 * np.pi * x / 8.3)
    f_raw = f_flt + 30 * rng.standard_normal(n)
    sx = np.linspace(50.0, x[-1] - 50.0, a.supports)
    up = np.stack([60 * np.exp(-((x - s) / 8.0) ** 2) + 5 * np.sin(x / 3 + s)
                   for s in sx], axis=1)
    span = 50.0
    win = (100.0, float(x[-1]) - 100.0)
    out = Path(tempfile.mkdtemp())
    best = {"whole": 1e9, "envelope": 1e9}
    bins0 = plots.envelope.__defaults__
    for _ in range(a.repeat):
        for way in ("whole", "envelope"):
            plots.envelope.__defaults__ = (10 ** 9,) if way == "whole" else bins0
            t0 = time.perf_counter()
            plots.plot_contact_forces(out / "f.png", [(None, x, f_raw, f_flt)], span, win,
                                      "envelope benchmark", lowpass_hz=20.0)
            plots.plot_uplift(out / "u.png", x, up, sx, window_m=win)
            best[way] = min(best[way], time.perf_counter() - t0)
    plots.envelope.__defaults__ = bins0
    print(f"{n} samples, {a.supports} uplift lines: contact force and uplift plots")
    for way, s in best.items():
        print(f"  {way:9s} {s:6.3f} s")
    print(f"  envelope / whole: {best['envelope'] / best['whole']:.2f}")


if __name__ == "__main__":
    main()
