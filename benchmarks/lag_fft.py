"""Speed of the calibration's lag search (``diagnosis.lag_s``): the cross-correlation by
FFT against one dot product per lag (the former code, kept here as the reference).

A record of n rows sampled at fs searches lags up to 0.2 s (0.2 fs of them each way, at
most n/4): one dot product per lag costs O(n * 0.4 fs), the FFT O(n log n). A 200 MB CSV
(three columns, ~40 bytes a row) is about 5 million rows. Prints, per size, both times, the
speed-up and that both give the same lag.

    python3 benchmarks/lag_fft.py            # the slow loop extrapolated past ~1e6 row-lags
    python3 benchmarks/lag_fft.py --full     # the loop run at every size (many minutes)
"""

from __future__ import annotations

import sys
import time

import numpy as np

from orchestrator.workflows.calibration.diagnosis import cross_correlation, lag_s
from orchestrator.workflows.calibration.residual import Aligned


def loop_correlation(m, s, L):
    """The former lag search: one dot product per lag."""
    n = len(m)
    lags = np.arange(-L, L + 1)
    return lags, np.array([np.dot(m[max(k, 0):n + min(k, 0)], s[max(-k, 0):n - max(k, 0)])
                           / (n - abs(k)) for k in lags])


def record(n: int, fs: float, lag_s_true: float, seed: int = 0) -> Aligned:
    rng = np.random.default_rng(seed)
    t = np.arange(n) / fs
    f = 145 + 30 * np.sin(2 * np.pi * 1.7 * t) + 10 * np.sin(2 * np.pi * 6.1 * t + 1)
    g = 145 + 30 * np.sin(2 * np.pi * 1.7 * (t - lag_s_true)) \
        + 10 * np.sin(2 * np.pi * 6.1 * (t - lag_s_true) + 1) + 2 * rng.standard_normal(n)
    z = np.zeros(n)
    return Aligned(x_m=t * 85.0, t_s=t, measured_N=g, model_N=f, model_head_v_m_s=z,
                   rows=np.arange(n))


def main() -> None:
    full = "--full" in sys.argv
    for fs in (200.0, 2000.0, 20000.0):
        table(fs, full)


def table(fs: float, full: bool) -> None:
    print(f"\nfs = {fs:g} Hz, lags up to 0.2 s ({int(0.2 * fs)} samples each way)")
    print(f"{'rows':>9} {'loop (s)':>10} {'FFT (s)':>9} {'speed-up':>9} {'same peak':>9} "
          f"{'lag_s (ms)':>10} {'lag_s wall (s)':>14}")
    per_row_lag = None
    for n in (100_000, 1_000_000, 5_000_000):
        a = record(n, fs, 0.0153)
        m = a.measured_N - a.measured_N.mean()
        s = a.model_N - a.model_N.mean()
        L = min(int(0.2 * fs), n // 4)
        t0 = time.perf_counter()
        lags, c = cross_correlation(m, s, L)
        t_fft = time.perf_counter() - t0
        limit = 5_000_000 if fs < 1e3 else 1_000_000 if fs < 1e4 else 100_000
        if n <= limit or full:
            t0 = time.perf_counter()
            lags0, c0 = loop_correlation(m, s, L)
            t_loop = time.perf_counter() - t0
            same = bool(lags0[np.argmax(c0)] == lags[np.argmax(c)])
            per_row_lag = t_loop / (n * (2 * L + 1))
            loop = f"{t_loop:10.2f}"
        else:
            t_loop = per_row_lag * n * (2 * L + 1)
            same = None
            loop = f"~{t_loop:9.1f}"
        t0 = time.perf_counter()
        lag = lag_s(a)
        t_lag = time.perf_counter() - t0
        print(f"{n:9d} {loop} {t_fft:9.3f} {t_loop / t_fft:9.0f} {str(same):>9} "
              f"{lag * 1e3:10.2f} {t_lag:14.2f}")
    print("(~: the loop's time extrapolated from the largest run, O(rows x lags))")


if __name__ == "__main__":
    main()
