"""No silent wrong result, every bad input a clean error before the run folder: divergence
and NaN guards, sizing, judgeable checks, warnings, strict JSON."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from support.cosim import cosim
from support.paths import ROOT

from catenary_fe.errors import InputError, ModelError
from orchestrator.coupling import prepare, run_cosim
from orchestrator.coupling.guards import (
    ENERGY_WINDOW_S,
    STATE_CHECK_INTERVAL_S,
    NonFiniteValue,
    RunDiverged,
    RunGuard,
    bounds_for,
    locate,
)
from orchestrator.coupling.pantographs import open_pantograph
from orchestrator.coupling.sizing import check_fits
from orchestrator.fmi.builtin import resolve_fmu
from orchestrator.results.stats import (
    MIN_WINDOW_SAMPLES,
    criteria,
    criteria_passed,
    result_warnings,
)
from orchestrator.results.store import read_timeseries


def quick(sc, last_span=4, **sim):
    sc = sc.with_overrides(element_length_m=0.25)
    return replace(sc, simulation=replace(sc.simulation, eval_last_span=last_span, **sim),
                   output=replace(sc.output, plots=False))


# ------------------------------------------------------------------ divergence, non-finite

def test_unstable_jacobi_is_an_error_not_a_completed_run(run_cli, tmp_path):
    """Jacobi at 20 ms used to 'complete' with a mean of 533 N; now it stops where the
    coupling blows up, says so with a hint, and leaves a readable folder saying 'failed'."""
    code, out, err = run_cli("run", "--element-length", "0.25", "--set",
                             "simulation.scheme=jacobi", "--set", "simulation.macro_step_s=0.02",
                             "--out", tmp_path, "--json")
    assert code == 1 and out == "" and "Traceback" not in err
    assert "diverged" in err or "unstable" in err
    assert "gauss-seidel" in err and "macro_step_s" in err  # the hint
    assert "at t = " in err and "pantograph at x = " in err
    (run_dir,) = tmp_path.iterdir()
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["status"] == "failed" and summary["error_type"] == "RunDiverged"
    ts = read_timeseries(run_dir)
    assert len(ts["t_s"]) == summary["rows_written"]
    assert summary["error_t_s"] < 2.0  # caught within the first span, not at the end


def test_guard_bounds_leave_hard_valid_runs_alone(paper_scenario):
    """430 km/h, contact lost and regained (the hardest run of the study): completes."""
    sc = quick(paper_scenario)
    _, r = cosim(sc, 430.0)
    F = r.col("contact_force_N")
    assert r.completed and np.any(F[len(F) // 2:] <= 0.0)  # contact really was lost
    b = bounds_for(sc.pantograph.static_force_N, sc.catenary.encumbrance_m)
    # the run stays far inside every bound, and creates almost no energy at the interface
    assert np.max(np.abs(F)) < 0.2 * b.force_max_N
    assert r.info["coupling_energy_window_max_J"] < 1e-2 * b.coupling_energy_max_J


class _NanAfter:
    """A real FMU whose head output turns NaN after n reads."""

    def __init__(self, fmu, n):
        self._fmu, self._n = fmu, n

    def head(self):
        self._n -= 1
        z, v = self._fmu.head()
        return (float("nan"), v) if self._n < 0 else (z, v)

    def __getattr__(self, name):
        return getattr(self._fmu, name)


def test_nan_head_output_stops_the_run_naming_variable_time_and_position(paper_scenario):
    sc = quick(paper_scenario)
    setup = prepare(sc)
    fmu, z_off = open_pantograph(sc, resolve_fmu(sc), setup)
    rows = []
    try:
        with pytest.raises(NonFiniteValue) as exc:
            run_cosim(setup, _NanAfter(fmu, 700), z_offset_m=z_off, sink=rows.append,
                      source="the pantograph FMU X.fmu")
    finally:
        fmu.close()
    msg = str(exc.value)
    assert "X.fmu" in msg and "head_z_m" in msg and "nan" in msg
    # read 701 (one before the loop, one per step) ends the step from t = 0.699 s
    assert exc.value.t_s == pytest.approx(0.699) and "at t = 0.6990-0.7000 s" in msg
    assert exc.value.x_m == pytest.approx(setup.kin.position(0.699))
    # every row before it reached the sink, and the row with the NaN after them
    assert sum(len(b) for b in rows) == 701 and np.isnan(rows[-1][-1, 4])


def test_non_finite_state_far_from_the_head_is_caught_within_the_check_interval():
    g = RunGuard(bounds_for(145.0, 1.4), 0.0, 1e-3)
    assert g.state_every == round(STATE_CHECK_INTERVAL_S / 1e-3)
    u = np.zeros(1000)
    g.check_state(u)
    u[917] = np.inf
    with pytest.raises(NonFiniteValue, match="first DOF 917"):
        g.check_state(u)
    with pytest.raises(RunDiverged, match="overflows"):
        g.check_state(np.full(10, 1e200))


def test_energy_bound_is_per_window_not_per_run():
    """A stable scheme's slow drift may add up over a long line; only energy created
    within one window is an instability."""
    b = bounds_for(145.0, 1.4)
    g = RunGuard(b, 0.0, STATE_CHECK_INTERVAL_S)  # one check per step
    n_window = round(ENERGY_WINDOW_S / STATE_CHECK_INTERVAL_S)
    per_step = 0.9 * b.coupling_energy_max_J / n_window
    for _ in range(10 * n_window):  # ten windows' worth: 9 x the bound in total
        g.coupling_energy(per_step)
        g.check_state(np.zeros(3))
    assert g.energy_J > 8 * b.coupling_energy_max_J
    with pytest.raises(RunDiverged, match="unstable at this macro step"):
        g.coupling_energy(0.2 * b.coupling_energy_max_J)
        g.check_state(np.zeros(3))


def test_locate_keeps_class_and_problems():
    e = locate(ModelError("banded solve failed"), 1.5, 63.25, 1e-3)
    assert type(e) is ModelError and str(e).endswith("(at t = 1.5000-1.5010 s, pantograph at "
                                                     "x = 63.25 m)")
    i = locate(InputError(["a", "b"]), 0.1, 2.0)
    assert i.problems == ["a (at t = 0.1000 s, pantograph at x = 2.00 m)",
                          "b (at t = 0.1000 s, pantograph at x = 2.00 m)"]
    assert locate(i, 9.0, 9.0) is i and "9.0" not in str(i)  # located once


# ------------------------------------------------------------------ sizing, inputs first

def test_a_run_that_cannot_fit_is_refused_before_anything(run_cli, tmp_path):
    code, _, err = run_cli("run", "--set", "catenary.n_spans=10000", "--out", tmp_path)
    assert code == 2 and "Traceback" not in err
    # about 49 GiB at the default 0.05 m: 4e7 DOF of model and stepper (orchestrator/sizing.py)
    assert "GiB" in err and "dropper matrix" in err and "catenary.n_spans" in err
    code, _, err = run_cli("run", "--speed", "0.001", "--element-length", "0.25",
                           "--out", tmp_path)
    assert code == 2 and "time series" in err and "--speed" in err
    assert not list(tmp_path.iterdir())


def test_sizing_figures():
    """The estimate by item (8 bytes a float): the droppers' sparse Gram matrix, the
    droppers a window holds per dropper (the 15 m bound of 60 elements of 0.25 m, 8
    droppers a 50 m span: 2.4, rounded up, and one at each end), the set-up's 4 vectors of
    n_dof, the time series (n_columns + 10) floats a row."""
    est = check_fits(length_m=500.0, element_length_m=0.25, n_spans=10, droppers_per_span=8,
                     n_supports=11, n_rows=5532, n_base_columns=8, available_bytes=2**40)
    assert est["n_dof"] == 4 * 2001 and est["n_droppers"] == 80
    assert est["dropper_gram"] == 8 * 80 * 5
    assert est["setup_block"] == 4 * 8 * 8004
    assert est["time_series"] == 8 * 5532 * (19 + 10)
    with pytest.raises(InputError, match="but 1 MiB is available"):
        check_fits(length_m=500.0, element_length_m=0.25, n_spans=10, droppers_per_span=8,
                   n_supports=11, n_rows=5532, n_base_columns=8, available_bytes=2**20)


def test_reference_with_vendor_parameter_names_leaves_no_folder(run_cli, tmp_path):
    code, _, err = run_cli("run", ROOT / "scenarios" / "vendor_c3dof.toml", "--reference",
                           "--element-length", "0.25", "--out", tmp_path)
    assert code == 2 and "monolithic reference needs the 3-DOF parameters" in err
    assert not tmp_path.exists() or not list(tmp_path.iterdir())


def test_sizing_and_fmu_parameter_problems_reported_together(run_cli, tmp_path):
    code, _, err = run_cli("run", "--speed", "0.001", "--element-length", "0.25",
                           "--set", "pantograph.parameters.m1=-1.0", "--out", tmp_path)
    lines = [ln for ln in err.splitlines() if ln.startswith("pcsim: error:")]
    assert code == 2 and len(lines) >= 2, err
    assert any("time series" in ln for ln in lines)
    assert any("pantograph.parameters.m1" in ln for ln in lines)
    assert not tmp_path.exists() or not list(tmp_path.iterdir())
    # a bad option and the FMU's own check, together
    code, _, err = run_cli("run", "--speed", "-5", "--element-length", "0.25",
                           "--set", "pantograph.parameters.m1=-1.0", "--out", tmp_path)
    assert code == 2 and "--speed" in err and "pantograph.parameters.m1" in err


# ------------------------------------------------------------------ checks, warnings, JSON

def _stats(mean, std, loss=0.0):
    return {"mean_N": mean, "std_N": std, "stat_max_N": mean + 3 * std,
            "stat_min_N": mean - 3 * std, "loss_of_contact_pct": loss}


def test_a_mean_that_cannot_be_judged_fails_at_every_speed():
    for mean in (-5.0, 0.0, float("nan"), float("inf")):
        for v in (160.0, 305.0):
            rec = criteria(_stats(mean, 1.0), 50.0, v)[0]
            assert rec["passed"] is False, (mean, v)
    assert criteria(_stats(150.0, 1.0), 50.0, 160.0)[0]["passed"] is None  # not assessed


def test_loss_of_contact_is_a_criterion():
    recs = criteria(_stats(150.0, 20.0, loss=0.4), 50.0, 305.0)
    loss = [r for r in recs if r["name"] == "loss of contact"]
    assert len(loss) == 1 and loss[0]["passed"] is False and loss[0]["value"] == 0.4
    assert not criteria_passed(recs)
    assert criteria_passed(criteria(_stats(150.0, 20.0), 50.0, 305.0))


def test_warnings_for_doubtful_but_valid_results():
    c = 122.4  # m/s, the paper's contact wire
    ok = dict(speed_m_s=305 / 3.6, contact_wave_speed_m_s=c, lowpass_hz=20.0,
              sampling_hz=1000.0, n_samples=3500)
    assert result_warnings(**ok) == []
    assert "wave speed" in result_warnings(**{**ok, "speed_m_s": c})[0]
    assert "near the Nyquist" in result_warnings(**{**ok, "sampling_hz": 50.0})[0]
    assert "unfiltered" in result_warnings(**{**ok, "sampling_hz": 40.0})[0]
    assert "samples" in result_warnings(**{**ok, "n_samples": MIN_WINDOW_SAMPLES - 1})[0]
    assert result_warnings(**{**ok, "n_samples": MIN_WINDOW_SAMPLES}) == []


def test_warnings_reach_the_summary_and_the_table(run_cli, tmp_path):
    """H = 20 ms with Gauss-Seidel over 1 ms catenary steps is stable but samples the 20 Hz
    filter at 50 Hz and leaves few samples in the window: valid, doubtful, and said so. (With
    the 0.25 ms default step, 80 sub-steps on an extrapolated head create more than the
    energy bound at this macro step, and the guard rightly stops the run.)"""
    code, out, err = run_cli("run", "--element-length", "0.25", "--set",
                             "simulation.time_step_s=0.001", "--set",
                             "simulation.macro_step_s=0.02", "--set",
                             "simulation.eval_last_span=4", "--set", "output.plots=false",
                             "--out", tmp_path)
    assert code == 0, err
    assert "warning: low-pass cut-off 20 Hz is near the Nyquist" in out
    assert "warning: only" in out
    (run_dir,) = tmp_path.iterdir()
    summary = json.loads((run_dir / "summary.json").read_text())
    assert len(summary["warnings"]) >= 2 and summary["status"] == "completed"


def test_json_output_never_holds_nan_or_infinity(capsys):
    from types import SimpleNamespace

    from orchestrator.cli.app import emit

    emit({"a": float("nan"), "b": [np.float64("inf"), 1.5], "c": np.int64(3)},
         SimpleNamespace(json=True))
    out = capsys.readouterr().out
    assert json.loads(out) == {"a": None, "b": [None, 1.5], "c": 3}
    assert "NaN" not in out and "Infinity" not in out
    assert math.isnan(float("nan"))  # (the input really was NaN)


# ---------------------------------------------------------------- memory limits, a full disk

def _limited_child(code: str, limit_bytes: int):
    """Run python ``code`` in a child whose address space is limited by setrlimit."""
    import os
    import resource
    import subprocess
    import sys

    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (limit_bytes, limit_bytes))

    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-c", code], preexec_fn=limit, env=env,
                          capture_output=True, text=True, timeout=300)


def test_the_address_space_limit_refuses_a_run_free_ram_would_allow(tmp_path):
    """ulimit -v 6000000 and a 10 000-span line used to pass the free-RAM check and die
    later with a MemoryError: the limit is checked too, and named. 3 GiB of address space,
    1 500 spans at 0.05 m: about 7 GiB by the estimate (under this machine's free RAM)."""
    from orchestrator.coupling.sizing import available_memory_bytes

    free = available_memory_bytes()
    if free is not None and free < 8 * 2**30:
        pytest.skip("needs more than 8 GiB of free RAM, to show the other limit refuse")
    r = _limited_child(
        "import sys; from orchestrator.cli.app import main; sys.exit(main(['run', '--set', "
        f"'catenary.n_spans=1500', '--out', {str(tmp_path)!r}]))", 3 * 2**30)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert "is available under the address-space limit of this process (ulimit -v" in r.stderr
    assert "catenary.n_spans" in r.stderr and not list(tmp_path.iterdir())


def test_the_container_memory_limit_is_read_v1_and_v2(tmp_path):
    from orchestrator.coupling.sizing import cgroup_headroom

    assert cgroup_headroom(tmp_path) is None  # no files: no limit known
    (tmp_path / "memory.max").write_text("max\n")
    assert cgroup_headroom(tmp_path) is None  # v2 "max": unlimited
    (tmp_path / "memory.max").write_text(f"{4 * 2**30}\n")
    (tmp_path / "memory.current").write_text(f"{3 * 2**30}\n")
    (tmp_path / "memory.stat").write_text(f"anon 1\ninactive_file {2**30}\nactive_file 5\n")
    room, where = cgroup_headroom(tmp_path)  # 4 GiB - (3 GiB used - 1 GiB droppable cache)
    assert room == 2 * 2**30 and where == str(tmp_path / "memory.max")
    v1 = tmp_path / "v1"
    (v1 / "memory").mkdir(parents=True)
    (v1 / "memory" / "memory.limit_in_bytes").write_text("9223372036854771712\n")
    assert cgroup_headroom(v1) is None  # v1's "no limit"
    (v1 / "memory" / "memory.limit_in_bytes").write_text(f"{2**30}\n")
    (v1 / "memory" / "memory.usage_in_bytes").write_text(f"{2**29}\n")
    assert cgroup_headroom(v1) == (2**29, str(v1 / "memory" / "memory.limit_in_bytes"))


def test_a_container_limit_refuses_and_is_named(monkeypatch):
    from orchestrator.coupling import sizing

    monkeypatch.setattr(sizing, "cgroup_headroom", lambda: (2**30, "/sys/fs/cgroup/memory.max"))
    with pytest.raises(InputError) as ei:
        sizing.check_fits(length_m=65 * 300, element_length_m=0.05, n_spans=300,
                          droppers_per_span=9, n_supports=301, n_rows=10_000,
                          n_base_columns=20)
    (p,) = ei.value.problems
    assert "is available under the container's memory limit (/sys/fs/cgroup/memory.max)" in p


def _small_run(run_cli, tmp_path):
    return run_cli("run", "--element-length", "0.25", "--set", "catenary.n_spans=4",
                   "--set", "simulation.eval_first_span=2", "--set",
                   "simulation.eval_last_span=2", "--set", "output.plots=false",
                   "--out", tmp_path)


def test_a_memory_error_during_the_run_is_a_failed_summary(run_cli, tmp_path, monkeypatch):
    """A MemoryError in the middle of the run (raised on purpose at the third block of rows):
    exit 1, one line, summary.json "failed" with the rows already written kept."""
    from orchestrator.results import store

    calls = []
    real = store.RunWriter.append_block

    def append_block(self, block):
        calls.append(len(block))
        if len(calls) == 3:
            raise MemoryError
        real(self, block)

    monkeypatch.setattr(store.RunWriter, "append_block", append_block)
    code, out, err = _small_run(run_cli, tmp_path)
    assert code == 1 and out == "" and "Traceback" not in err
    (line,) = err.splitlines()
    assert "out of memory during the run (MemoryError)" in line
    assert 'summary.json says "failed"' in line
    (run_dir,) = tmp_path.iterdir()
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["status"] == "failed" and summary["error_type"] == "RunFailed"
    kept = len(read_timeseries(run_dir)["t_s"])  # the run's own clean-up may add rows
    assert summary["rows_written"] == kept >= sum(calls[:2]) > 0


class _FullDisk:
    """A file object that takes ``room`` bytes, then fails as a full disk does."""

    def __init__(self, fh, room):
        self._fh, self.room = fh, room

    def write(self, text):
        if len(text) > self.room:
            import errno

            raise OSError(errno.ENOSPC, "No space left on device")
        self.room -= len(text)
        return self._fh.write(text)

    def __getattr__(self, name):
        return getattr(self._fh, name)


@pytest.mark.parametrize("summary_too", [False, True])
def test_a_full_disk_during_the_run_keeps_the_rows_and_says_failed(run_cli, tmp_path,
                                                                   monkeypatch, summary_too):
    """ENOSPC writing timeseries.csv: one line naming the folder and the error, exit 1, the
    rows written before kept, summary.json "failed" (or, when that cannot be written either,
    the message says so and the summary is the "running" one)."""
    from orchestrator.results import store

    real_init, real_atomic = store.RunWriter.__init__, store.write_atomic

    def init(self, *a, **k):
        real_init(self, *a, **k)
        self._fh = _FullDisk(self._fh, 20_000)

    def atomic(path, text):
        if summary_too and Path(path).name == "summary.json" and '"failed"' in text:
            import errno

            raise OSError(errno.ENOSPC, "No space left on device")
        real_atomic(path, text)

    monkeypatch.setattr(store.RunWriter, "__init__", init)
    monkeypatch.setattr(store, "write_atomic", atomic)
    code, out, err = _small_run(run_cli, tmp_path)
    assert code == 1 and out == "" and "Traceback" not in err
    (line,) = err.splitlines()
    (run_dir,) = tmp_path.iterdir()
    assert f"cannot write the run folder {run_dir} (No space left on device)" in line
    summary = json.loads((run_dir / "summary.json").read_text())
    kept = read_timeseries(run_dir)["t_s"]
    assert 0 < len(kept) and (run_dir / "timeseries.csv").stat().st_size <= 20_000 + 200
    if summary_too:
        assert "summary.json could not be updated either" in line and \
            'may still say "running"' in line
        assert summary["status"] == "running"
    else:
        assert 'summary.json says "failed"' in line
        assert f"timeseries.csv keeps {len(kept)} rows" in line
        assert summary["status"] == "failed" and summary["rows_written"] == len(kept)
        assert "No space left on device" in summary["error"]
