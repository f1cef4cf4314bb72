"""The results store: incremental CSV, interrupted runs, manifest, run folders."""

from __future__ import annotations

import json
from datetime import datetime
from pathlib import Path

import numpy as np
import pytest

from catenary_fe.errors import PcsimError
from orchestrator.results.store import (
    RunWriter,
    make_run_dir,
    read_timeseries,
    write_json,
    write_manifest,
)

COLUMNS = ["t_s", "x_m", "contact_force_N"]


def rows(n: int, start: int = 0) -> np.ndarray:
    """Distinct, checkable rows: t = k*H, x = v t, a force that changes every row."""
    k = np.arange(start, start + n)
    t = k * 1e-3
    return np.column_stack([t, 84.7 * t, 145.0 + np.sin(k)])


def test_header_has_the_column_names_with_units(tmp_path):
    with RunWriter(tmp_path, COLUMNS) as w:
        w.append(rows(1)[0])
    first = (tmp_path / "timeseries.csv").read_text().splitlines()[0]
    assert first == "t_s,x_m,contact_force_N"


def test_incremental_flush_is_readable_before_close(tmp_path):
    data = rows(2500)
    w = RunWriter(tmp_path, COLUMNS, flush_every=1000)
    for r in data:
        w.append(r)
    # Two full blocks are on disk, the last 500 rows still in the buffer.
    ts = read_timeseries(tmp_path / "timeseries.csv")
    assert ts["t_s"].size == 2000
    np.testing.assert_allclose(ts["contact_force_N"], data[:2000, 2], rtol=1e-11)
    assert w.n_rows == 2500
    w.close()
    ts = read_timeseries(tmp_path)
    assert ts["t_s"].size == 2500
    np.testing.assert_allclose(np.column_stack([ts[c] for c in COLUMNS]), data, rtol=1e-11)


def test_interrupted_run_keeps_rows_up_to_the_exception(tmp_path):
    data = rows(1234)
    with pytest.raises(RuntimeError, match="solver blew up"):
        with RunWriter(tmp_path, COLUMNS, flush_every=500) as w:
            for k, r in enumerate(data):
                if k == 1234 - 1:
                    raise RuntimeError("solver blew up")
                w.append(r)
    ts = read_timeseries(tmp_path)
    assert ts["t_s"].size == 1233
    np.testing.assert_allclose(ts["x_m"], data[:1233, 1], rtol=1e-11)


def test_append_block_equals_rows_one_by_one(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir(), b.mkdir()
    data = rows(2345)
    with RunWriter(a, COLUMNS, flush_every=300) as w:
        for r in data:
            w.append(r)
    with RunWriter(b, COLUMNS, flush_every=300) as w:
        # Blocks straddling and exceeding the buffer size.
        for lo, hi in [(0, 7), (7, 1000), (1000, 1001), (1001, 2345)]:
            w.append_block(data[lo:hi])
    assert (a / "timeseries.csv").read_bytes() == (b / "timeseries.csv").read_bytes()


def test_wrong_row_shape_is_rejected(tmp_path):
    with RunWriter(tmp_path, COLUMNS) as w:
        with pytest.raises(ValueError, match="shape"):
            w.append(np.float64(1.0))  # would otherwise broadcast over the row
        with pytest.raises(ValueError, match="shape"):
            w.append_block(np.zeros((4, 2)))
    assert read_timeseries(tmp_path)["t_s"].size == 0


def test_writer_never_overwrites_a_run(tmp_path):
    with RunWriter(tmp_path, COLUMNS) as w:
        w.append(rows(1)[0])
    with pytest.raises(PcsimError, match="already exists"):
        RunWriter(tmp_path, COLUMNS)
    assert read_timeseries(tmp_path)["t_s"].size == 1


def test_reader_drops_a_partial_last_line(tmp_path):
    with RunWriter(tmp_path, COLUMNS, flush_every=10) as w:
        w.append_block(rows(20))
    p = tmp_path / "timeseries.csv"
    with open(p, "a") as fh:
        fh.write("0.021,1.7")  # a write cut short by a kill
    assert read_timeseries(p)["t_s"].size == 20


def test_make_run_dir_is_unique_and_named(tmp_path):
    now = datetime(2026, 12, 13, 23, 15, 0)
    first = make_run_dir(tmp_path / "runs", "paper", 305.0, now=now)
    second = make_run_dir(tmp_path / "runs", "paper", 305.0, now=now)
    assert first.name == "paper_305kmh_20261213-231500"
    assert second != first and second.name.startswith(first.name)
    assert first.is_dir() and second.is_dir()
    (first / "marker").write_text("kept")
    make_run_dir(tmp_path / "runs", "paper", 305.0, now=now)
    assert (first / "marker").read_text() == "kept"
    odd = make_run_dir(tmp_path, "my study/v2", 370.5, now=now)
    assert odd.parent == tmp_path and "/" not in odd.name and "370.5kmh" in odd.name


def test_write_json_handles_numpy_and_nan(tmp_path):
    p = tmp_path / "stats.json"
    write_json(p, {"mean_N": np.float64(144.5), "n": np.int64(3), "ok": np.bool_(True),
                   "x": np.arange(3.0), "bad": float("nan"), "window_m": (100.0, 400.0)})
    back = json.loads(p.read_text())
    assert back == {"mean_N": 144.5, "n": 3, "ok": True, "x": [0.0, 1.0, 2.0], "bad": None,
                    "window_m": [100.0, 400.0]}
    assert not list(tmp_path.glob("*.tmp")), "no temporary file left behind"


def test_write_json_failure_leaves_old_file_intact(tmp_path):
    p = tmp_path / "stats.json"
    write_json(p, {"a": 1})
    with pytest.raises(TypeError):
        write_json(p, {"a": object()})
    assert json.loads(p.read_text()) == {"a": 1}
    assert not list(tmp_path.glob(".*tmp"))


def test_manifest_contents(tmp_path):
    text = 'name = "paper"\n# a comment the copy must keep\n[simulation]\nspeed_kmh = 305.0\n'
    fmu = tmp_path / "Pantograph3DOF.fmu"
    argv = ["pcsim", "run", "--speed", "305"]
    m = write_manifest(tmp_path, text, "scenarios/paper.toml", fmu, "ab" * 32, argv)
    on_disk = json.loads((tmp_path / "manifest.json").read_text())
    assert on_disk == m
    assert (tmp_path / "scenario.toml").read_text() == text
    assert m["command_line"] == argv
    assert set(m["packages"]) == {"pcsim", "numpy", "scipy", "fmpy", "pythonfmu", "matplotlib"}
    assert m["packages"]["numpy"] == np.__version__
    assert m["python"]["version"].count(".") == 2
    assert m["fmu"] == {"path": str(fmu), "sha256": "ab" * 32}
    assert m["scenario"]["source"] == "scenarios/paper.toml"
    assert datetime.fromisoformat(m["created"]).tzinfo is not None
    # The code that ran, not just the installed distribution's version.
    assert Path(m["pcsim_source"]["path"]) == Path(__file__).resolve().parent.parent


def test_manifest_without_fmu(tmp_path):
    m = write_manifest(tmp_path, "", "builtin:paper.toml", None, None, ["pcsim"])
    assert m["fmu"] == {"path": None, "sha256": None}
    assert Path(tmp_path / "scenario.toml").read_text() == ""


def test_a_signal_during_a_block_write_neither_loses_nor_repeats_rows(tmp_path):
    """SIGTERM arriving between a block's write and its count (here: inside the write) is
    held until both are done, so the file holds each row once and the count says so."""
    import os
    import signal

    from orchestrator.interrupts import Terminated, sigterm_as_interrupt

    class SignalOnWrite:
        """The run file, with SIGTERM sent to this process while a block is written."""

        def __init__(self, fh):
            self.fh, self.armed = fh, True

        def write(self, text):
            n = self.fh.write(text)
            if self.armed:
                self.armed = False
                os.kill(os.getpid(), signal.SIGTERM)
            return n

        def __getattr__(self, name):
            return getattr(self.fh, name)

    with sigterm_as_interrupt():
        w = RunWriter(tmp_path, COLUMNS, flush_every=100)
        w._fh = SignalOnWrite(w._fh)  # the only way to land a signal inside the write
        with pytest.raises(Terminated):
            with w:
                for k in range(1000):
                    w.append(np.array([k * 1e-3, 0.1 * k, 140.0]))
    ts = read_timeseries(tmp_path)
    assert len(ts["t_s"]) == w.n_rows == 100
    np.testing.assert_allclose(ts["t_s"], np.arange(100) * 1e-3, rtol=1e-11)
