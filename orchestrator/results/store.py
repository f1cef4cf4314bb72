"""The results store of a run: one folder with the time series, a manifest and the scenario.

A run folder holds

- ``timeseries.csv``: one header line of column names with units (``t_s,x_m,
  contact_force_N,...``), then one row per output step, written incrementally by
  :class:`RunWriter` so that an interrupted run keeps what it computed. With several
  pantographs each one's columns carry its name (``leading.x_m``, ``trailing.x_m``, ...,
  :func:`orchestrator.coupling.pantograph_column`); ``t_s`` and the uplift columns are shared
  and :func:`pantograph_names` reads the pantographs back from the header;
- ``manifest.json``: how the run was made (command line, package versions, FMU hash);
- ``scenario.toml``: a byte-exact copy of the scenario text the run used;
- whatever later steps add (``stats.json``, plots).

CSV rather than a binary format: any tool an engineer has opens it, and appending whole
lines keeps a partly written file readable.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import platform
import re
import subprocess
import sys
import tempfile
from datetime import datetime
from importlib import metadata
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from catenary_fe.errors import PcsimError
from orchestrator.interrupts import signals_held

__all__ = ["RunWriter", "make_run_dir", "write_atomic", "write_json", "write_manifest",
           "read_timeseries", "pantograph_names", "jsonable",
           "TIMESERIES_NAME", "MANIFEST_NAME", "SCENARIO_COPY_NAME"]

TIMESERIES_NAME = "timeseries.csv"
MANIFEST_NAME = "manifest.json"
SCENARIO_COPY_NAME = "scenario.toml"

# Packages whose versions decide a run's numbers (or which FMU tooling made it).
_MANIFEST_PACKAGES = ("pcsim", "numpy", "scipy", "fmpy", "pythonfmu", "matplotlib")

_COLUMN_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_.\[\]/-]*$")


class RunWriter:
    """Append rows of floats to ``timeseries.csv`` in blocks.

    Rows go into a preallocated ``(flush_every, n_columns)`` array; every ``flush_every``
    rows, and on :meth:`close`, the block is formatted and appended with one ``write`` and
    flushed to the operating system. An interrupted run therefore keeps every row up to the
    last flush, and leaving the ``with`` block by an exception still writes the rows
    appended before it. Each flush writes whole lines, so the file is valid CSV between
    flushes; only a hard kill in the middle of a write can leave a partial last line, which
    :func:`read_timeseries` drops.

    Parameters
    ----------
    run_dir : Path
        The run folder (must exist); the file is ``run_dir / "timeseries.csv"`` and must not
        exist yet (a run is never overwritten).
    columns : list[str]
        Column names with units, e.g. ``["t_s", "x_m", "contact_force_N"]``.
    flush_every : int
        Rows per block (buffer size). :func:`orchestrator.run.execute_run` also flushes after
        every block the master hands over (each 0.1 s of simulated time).
    fmt : str
        printf format of one value. 12 significant digits keep far more than any physical
        resolution of the model while keeping the file half the size of round-trip
        precision.

    Examples
    --------
    >>> with RunWriter(run_dir, ["t_s", "x_m", "contact_force_N"]) as w:  # doctest: +SKIP
    ...     for k in range(n_steps):
    ...         w.append(np.array([t0 + k * h, x, f]))
    """

    def __init__(self, run_dir: Path, columns: list[str], flush_every: int = 1000,
                 fmt: str = "%.12g"):
        columns = list(columns)
        bad = [c for c in columns if not _COLUMN_RE.match(c)]
        if not columns or bad or len(set(columns)) != len(columns):
            raise ValueError(f"RunWriter: need unique column names without commas or spaces, "
                             f"got {columns!r}")
        if flush_every < 1:
            raise ValueError(f"RunWriter: flush_every must be >= 1, got {flush_every}")
        self.columns = columns
        self.path = Path(run_dir) / TIMESERIES_NAME
        self._fmt = fmt
        self._buf = np.empty((flush_every, len(columns)), dtype=float)
        self._n_buf = 0
        self._n_written = 0
        try:
            # "x": fail rather than overwrite the results of another run.
            self._fh = open(self.path, "x", encoding="ascii", newline="\n")
        except FileExistsError:
            raise PcsimError(f"{self.path}: already exists; a run folder is written once "
                             f"(use make_run_dir for a new one)") from None
        self._fh.write(",".join(columns) + "\n")
        self._fh.flush()

    # -- hot path ---------------------------------------------------------------------------

    def append(self, row: np.ndarray) -> None:
        """Add one row (``n_columns`` floats)."""
        buf = self._buf
        # Explicit shape check: assignment alone would broadcast a scalar over the row.
        if np.shape(row) != buf.shape[1:]:
            raise ValueError(f"RunWriter.append: row must have shape ({buf.shape[1]},), "
                             f"got {np.shape(row)}")
        buf[self._n_buf] = row
        self._n_buf += 1
        if self._n_buf == buf.shape[0]:
            self.flush()

    def append_block(self, block: np.ndarray) -> None:
        """Add several rows at once, shape ``(k, n_columns)``."""
        block = np.asarray(block, dtype=float)
        buf = self._buf
        if block.ndim != 2 or block.shape[1] != buf.shape[1]:
            raise ValueError(f"RunWriter.append_block: block must have shape (k, "
                             f"{buf.shape[1]}), got {block.shape}")
        i = 0
        while i < block.shape[0]:
            take = min(buf.shape[0] - self._n_buf, block.shape[0] - i)
            buf[self._n_buf:self._n_buf + take] = block[i:i + take]
            self._n_buf += take
            i += take
            if self._n_buf == buf.shape[0]:
                self.flush()

    # -- output -----------------------------------------------------------------------------

    def flush(self) -> None:
        """Append the buffered rows to the file now."""
        if self._n_buf == 0 or self._fh.closed:
            return
        text = io.StringIO()
        np.savetxt(text, self._buf[:self._n_buf], fmt=self._fmt, delimiter=",")
        # One write of whole lines, then hand it to the OS: a crash of this process after
        # flush() returns loses nothing of it. A Ctrl-C or SIGTERM arriving here is held until
        # the count matches the file: cut between the two, the rows would be written again by
        # close() and counted once.
        with signals_held:
            try:
                self._fh.write(text.getvalue())
                self._fh.flush()
            except OSError:  # a full disk, a quota: keep what reached the file, write no more
                self._n_buf = 0
                try:
                    self._fh.close()
                except OSError:
                    pass
                raise
            self._n_written += self._n_buf
            self._n_buf = 0

    @property
    def n_rows(self) -> int:
        """Rows appended so far (written or buffered)."""
        return self._n_written + self._n_buf

    @property
    def n_rows_written(self) -> int:
        """Rows handed to the OS whole (after a failed write: the rows the file keeps)."""
        return self._n_written

    def close(self) -> None:
        """Write what is buffered and close the file. Safe to call twice."""
        if self._fh.closed:
            return
        try:
            self.flush()
            os.fsync(self._fh.fileno())  # once at the end, not per block: durable result
        finally:
            self._fh.close()

    def __enter__(self) -> "RunWriter":
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        # Also on an exception (including Ctrl-C): the rows computed so far are results.
        self.close()


def read_timeseries(path: Path) -> dict[str, np.ndarray]:
    """Read a ``timeseries.csv`` written by :class:`RunWriter`.

    A trailing line without its newline (a write cut short by a hard kill) is dropped.

    Parameters
    ----------
    path : Path
        The CSV file, or a run folder containing ``timeseries.csv``.

    Returns
    -------
    dict[str, np.ndarray]
        One 1-D float array per column, keyed by the header's names (units in the names).
    """
    path = Path(path)
    if path.is_dir():
        path = path / TIMESERIES_NAME
    text = path.read_text(encoding="ascii")
    header, _, body = text.partition("\n")
    if not header.strip():
        raise PcsimError(f"{path}: empty file, no header line")
    columns = header.strip().split(",")
    if body and not body.endswith("\n"):
        body = body[:body.rfind("\n") + 1]
    if body.strip():
        data = np.loadtxt(io.StringIO(body), delimiter=",", ndmin=2)
    else:
        data = np.empty((0, len(columns)))
    if data.shape[1] != len(columns):
        raise PcsimError(f"{path}: {data.shape[1]} values per row but {len(columns)} columns "
                         f"in the header")
    return {c: data[:, j].copy() for j, c in enumerate(columns)}


def pantograph_names(columns) -> tuple[str, ...]:
    """The pantographs of a run from its time-series columns, leading first (the order
    their columns come in): ``("pantograph",)`` for a one-pantograph run (unprefixed
    ``x_m``), else the ``NAME`` of each ``NAME.x_m``. The names then index
    :class:`orchestrator.coupling.RunResult`'s ``pantograph_names``.

    Raises
    ------
    PcsimError
        No position column at all (not a pcsim time series).
    """
    columns = list(columns)
    if "x_m" in columns:
        return ("pantograph",)
    names = tuple(c[:-len(".x_m")] for c in columns if c.endswith(".x_m"))
    if not names:
        raise PcsimError("time series: no pantograph position column (x_m or NAME.x_m) "
                         f"among {', '.join(columns[:12])}")
    return names


def make_run_dir(parent: Path, name: str, speed_kmh: float,
                 now: datetime | None = None) -> Path:
    """Create a new, empty run folder ``parent/<name>_<speed>kmh_<YYYYmmdd-HHMMSS>``.

    Never reuses a folder: if the name is taken (two runs in the same second), ``-2``,
    ``-3``, ... is appended. Creation with ``mkdir(exist_ok=False)`` makes the claim atomic,
    so two processes cannot both get the same folder.

    Parameters
    ----------
    parent : Path
        Parent folder (created if missing), e.g. the scenario's ``output.directory``.
    name : str
        Scenario name; characters other than letters, digits, ``.``, ``_``, ``-`` become
        ``_``.
    speed_kmh : float
        Running speed in km/h, part of the name.
    now : datetime, optional
        Time stamp (local time); the current time if omitted.

    Returns
    -------
    Path
        The created folder, e.g. ``runs/paper_305kmh_20261213-231500``.
    """
    if not (math.isfinite(speed_kmh) and speed_kmh > 0):
        raise PcsimError(f"run folder: speed must be > 0 km/h, got {speed_kmh!r}")
    parent = Path(parent)
    parent.mkdir(parents=True, exist_ok=True)
    safe = re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._") or "run"
    stamp = (now or datetime.now()).strftime("%Y%m%d-%H%M%S")
    base = f"{safe}_{speed_kmh:g}kmh_{stamp}"
    for i in range(1, 10000):
        candidate = parent / (base if i == 1 else f"{base}-{i}")
        try:
            candidate.mkdir()
        except FileExistsError:
            continue
        return candidate
    raise PcsimError(f"{parent}: cannot find a free run folder name for {base}")


def jsonable(obj: Any) -> Any:
    """Plain JSON types from NumPy scalars/arrays, paths, tuples; NaN/inf become null.

    Non-finite floats become ``null`` because ``NaN`` is not JSON and other tools reject it.
    """
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, datetime):
        return obj.isoformat()
    if obj is None or isinstance(obj, str):
        return obj
    raise TypeError(f"write_json: cannot store {type(obj).__name__} {obj!r}")


def write_atomic(path: Path, text: str) -> None:
    """Write a file whole or not at all: temp file in the same folder, fsync, rename."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_json(path: Path, obj: Any) -> None:
    """Write ``obj`` as indented JSON, atomically (a reader never sees half a file).

    NumPy scalars and arrays, tuples and paths are converted; NaN and infinities are stored
    as ``null``.
    """
    write_atomic(Path(path), json.dumps(jsonable(obj), indent=2, allow_nan=False) + "\n")


def _package_versions() -> dict[str, str | None]:
    out: dict[str, str | None] = {}
    for name in _MANIFEST_PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def _source_revision() -> dict[str, Any]:
    """Where the running pcsim code lives and its git commit, if it is a checkout.

    The installed package version alone does not say which code ran: an editable install
    reports one version for every commit (and may point at another checkout than the one
    imported). ``git_dirty`` means tracked files differ from the commit; untracked files are
    not counted, since run folders often sit inside the checkout.
    """
    src = Path(__file__).resolve().parents[2]
    rev: dict[str, Any] = {"path": str(src), "git_commit": None, "git_dirty": None}
    try:
        commit = subprocess.run(["git", "-C", str(src), "rev-parse", "HEAD"],
                                capture_output=True, text=True, timeout=5, check=True)
        status = subprocess.run(["git", "-C", str(src), "status", "--porcelain",
                                 "--untracked-files=no"],
                                capture_output=True, text=True, timeout=5, check=True)
    except (OSError, subprocess.SubprocessError):
        return rev
    rev["git_commit"] = commit.stdout.strip()
    rev["git_dirty"] = bool(status.stdout.strip())
    return rev


def write_manifest(run_dir: Path, scenario_text: str, scenario_source: str,
                   fmu_path: Path | None, fmu_sha256: str | None, argv: list[str],
                   overrides: dict | None = None) -> dict:
    """Write ``manifest.json`` and a copy of the scenario (``scenario.toml``) into a run.

    Parameters
    ----------
    run_dir : Path
        The run folder.
    scenario_text : str
        The scenario file's text exactly as the run read it.
    scenario_source : str
        Where it came from (a path or ``builtin:paper.toml``).
    fmu_path : Path or None
        The pantograph FMU used, if any.
    fmu_sha256 : str or None
        Its SHA-256 in hex (computed by the caller, which has read the file anyway).
    argv : list[str]
        The command line (``sys.argv``).
    overrides : dict, optional
        Dotted scenario keys whose effective value differs from the copied file (command-line
        overrides such as ``--element-length``), with the values the run used.

    Returns
    -------
    dict
        The manifest as written.
    """
    run_dir = Path(run_dir)
    write_atomic(run_dir / SCENARIO_COPY_NAME, scenario_text)
    manifest = {
        "created": datetime.now().astimezone().isoformat(timespec="seconds"),
        "command_line": list(argv),
        "python": {"version": platform.python_version(),
                   "implementation": platform.python_implementation(),
                   "executable": sys.executable},
        "platform": {"system": platform.platform(), "machine": platform.machine()},
        "packages": _package_versions(),
        "pcsim_source": _source_revision(),
        "scenario": {"source": scenario_source, "copy": SCENARIO_COPY_NAME,
                     "sha256": hashlib.sha256(scenario_text.encode("utf-8")).hexdigest(),
                     "overrides": dict(overrides or {})},
        "fmu": {"path": None if fmu_path is None else str(fmu_path), "sha256": fmu_sha256},
    }
    write_json(run_dir / MANIFEST_NAME, manifest)
    return manifest
