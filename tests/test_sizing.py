"""The memory estimate of orchestrator/sizing.py against the stepper's windowed storage and
the measured peak of real runs."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest

from catenary_fe.dynamic import Stepper
from catenary_fe.errors import InputError
from catenary_fe.static import static_catenary
from orchestrator.coupling import BASE_COLUMNS
from orchestrator.coupling.sizing import check_fits, child_peak_rss, dropper_window_m
from orchestrator.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
GIB = 2**30
# The estimate bounds the measured peak from above, by at most this factor: its per-DOF
# figures are the largest measured (module docstring), so it is 1.0-1.35 on the paper.
ESTIMATE_FACTOR = 1.5


def _fits(n_spans, h, dt=2.5e-4, n_rows=4000, available=None):
    return check_fits(length_m=50.0 * n_spans, element_length_m=h, n_spans=n_spans,
                      droppers_per_span=8, n_supports=n_spans + 1, n_rows=n_rows,
                      n_base_columns=len(BASE_COLUMNS), time_step_s=dt,
                      available_bytes=available)


@pytest.mark.parametrize("n_spans, h", [(100, 0.25), (40, 0.05)])
def test_long_lines_fit_in_a_gib(n_spans, h):
    """5 km at 0.25 m and 2 km at 0.05 m run on this machine; their estimate is
    far below 1 GiB, and the Gram matrix is sparse: a handful of entries per dropper
    (those whose windows overlap), not n_droppers^2."""
    est = _fits(n_spans, h, available=GIB)
    assert est["total"] < 0.5 * GIB
    nd = 8 * n_spans
    assert 8 * nd <= est["dropper_gram"] <= 8 * nd * 8


def test_memory_grows_linearly_with_the_line():
    """Ten times the spans, ten times the line's memory (the base and results aside): no
    item grows with the square of the line any more."""
    a, b = _fits(100, 0.25), _fits(1000, 0.25)
    for item in ("dropper_gram", "dropper_windows", "fe_model", "stepper"):
        assert b[item] == pytest.approx(10 * a[item], rel=0.01), item


def test_ten_thousand_spans_are_refused_at_the_default_mesh():
    """10 000 spans at 0.05 m: 4e7 DOF need about 47 GiB for the model and the stepper,
    more than this machine's 24 GiB; the message names the items and what to change. At
    0.25 m the same line (8e6 DOF, about 9 GiB with a short run) fits."""
    with pytest.raises(InputError) as exc:
        _fits(10000, 0.05, available=24 * GIB)
    msg = str(exc.value)
    assert "FE model and stepper" in msg and "catenary.n_spans" in msg
    assert _fits(10000, 0.25, available=24 * GIB)["total"] < 12 * GIB


@pytest.mark.parametrize("h, dt", [(0.05, 2.5e-4), (0.05, 1e-3), (0.25, 2.5e-4),
                                   (0.125, 5e-4)])
def test_dropper_window_bound_holds(h, dt):
    """The stepper's stored windows (measured here) are within the sizing bound and not
    more than twice below it (the bound is 1.1-1.5x the measured ones)."""
    cat = load_scenario().with_overrides(element_length_m=h, n_spans=4).catenary
    model, st, _ = static_catenary(cat)
    s = Stepper(model, dt, st.u)
    widest_m = np.max(s._zhi - s._zlo) / 4 * h
    bound = dropper_window_m(h, dt)
    assert widest_m <= bound <= 2.0 * widest_m, (widest_m, bound)


@pytest.mark.slow
@pytest.mark.parametrize("n_spans, h", [(100, 0.25), (40, 0.05)])
def test_estimate_bounds_the_peak_of_a_run(n_spans, h, tmp_path):
    """ru_maxrss of `pcsim run` in a fresh process (the whole line in the model, a short
    evaluation window: the peak is the stepper's set-up, measured 217 and 338 MiB) lies
    below the estimate and within ESTIMATE_FACTOR of it. 1 ms step to keep it short: it
    only narrows the windows, which are under 1 % of the total."""
    dt = 1e-3
    argv = [sys.executable, "-m", "orchestrator.cli", "run", "--speed", "400",
            "--set", f"catenary.n_spans={n_spans}", "--set", f"catenary.element_length_m={h}",
            "--set", f"simulation.time_step_s={dt}", "--set", "simulation.start_position_m=45",
            "--set", "simulation.eval_first_span=2", "--set", "simulation.eval_last_span=2",
            "--set", "simulation.settle_s=0.01", "--set", "simulation.ramp_s=0.01",
            "--out", str(tmp_path)]
    # the built-in FMU is built here first: a build inside the measured process (its
    # pythonfmu subprocess counts in ru_maxrss) put 450 MiB on a fresh clone's first run
    from orchestrator.fmi.builtin import ensure_builtin

    fmu = ensure_builtin("Pantograph3DOF")
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", PCSIM_FMU_DIR=str(fmu.parent))
    # VmHWM of the run's own process: ru_maxrss of a child forked from a big pytest keeps
    # the parent's RSS at the fork (460 MiB late in the full suite), whatever the run needs
    hwm = tmp_path / "status.txt"
    argv = [sys.executable, "-c",
            "import atexit, runpy, sys; f = sys.argv[1]; atexit.register(lambda: open(f, 'w')"
            ".write(open('/proc/self/status').read())); sys.argv = ['pcsim'] + sys.argv[2:]; "
            "runpy.run_module('orchestrator.cli.app', run_name='__main__')",
            str(hwm)] + argv[3:]
    with open(tmp_path / "out.txt", "w") as out:
        code, _, _ = child_peak_rss(argv, cwd=ROOT, env=env, stdout=out, stderr=out)
    assert code == 0, (tmp_path / "out.txt").read_text()
    peak = next(int(line.split()[1]) * 1024 for line in hwm.read_text().splitlines()
                if line.startswith("VmHWM:"))
    (series,) = tmp_path.glob("*/timeseries.csv")
    n_rows = sum(1 for _ in series.open()) - 1
    est = _fits(n_spans, h, dt=dt, n_rows=n_rows, available=GIB)
    assert peak <= est["total"] <= ESTIMATE_FACTOR * peak, (peak / 2**20, est["total"] / 2**20)
