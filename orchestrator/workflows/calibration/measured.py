"""A measured-data folder (docs/calibration_data.md): ``runs.toml`` and one CSV per run,
loaded and checked.

``runs.toml``::

    scenario = "paper.toml"      # optional, relative to the folder; --scenario overrides it
    [[run]]
    file = "v305.csv"            # header row; columns time_s, position_m, contact_force_N
    speed_kmh = 305.0
    lowpass_hz = 20.0            # optional: low-pass already applied by the measuring system
    [[run]]                      # or statistics only (Table 8's test column)
    speed_kmh = 305.0
    statistics = {mean_N = 145.8, std_N = 39.5, max_N = 262.3, min_N = 31.5}

Every problem is collected and raised in one :class:`InputError`, one line each, naming the
file, the row (the line number in the file, the header being row 1) and the column.
"""

from __future__ import annotations

import csv
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from catenary_fe.errors import InputError

COLUMNS = ("time_s", "position_m", "contact_force_N")
STAT_KEYS = ("mean_N", "std_N", "max_N", "min_N")
RUN_KEYS = ("file", "speed_kmh", "lowpass_hz", "statistics")
SPEED_TOLERANCE = 0.03  # relative: "more than a few per cent"
MAX_CELL_PROBLEMS = 5  # per file and column; the rest are counted


@dataclass(frozen=True)
class MeasuredRun:
    """One measured run: a time series (``t_s``, ``x_m``, ``force_N``) or statistics."""

    label: str  # the CSV file name, or "statistics@<speed> km/h"
    speed_kmh: float
    lowpass_hz: float  # 0: none stated
    t_s: np.ndarray | None = None
    x_m: np.ndarray | None = None
    force_N: np.ndarray | None = None
    statistics: dict[str, float] | None = None

    @property
    def is_series(self) -> bool:
        return self.t_s is not None

    @property
    def speed_m_s(self) -> float:
        return self.speed_kmh / 3.6

    @property
    def sampling_hz(self) -> float:
        return float(1.0 / np.median(np.diff(self.t_s)))


@dataclass(frozen=True)
class MeasuredData:
    folder: Path
    scenario: Path | None  # from runs.toml, resolved against the folder
    runs: tuple[MeasuredRun, ...]

    @property
    def series(self) -> list[MeasuredRun]:
        return [r for r in self.runs if r.is_series]


def read_index(folder: Path) -> tuple[dict, list[str]]:
    """The parsed ``runs.toml`` and the problems of its structure."""
    folder = Path(folder)
    idx = folder / "runs.toml"
    if not folder.is_dir():
        raise InputError(f"{folder}: not a folder (a measured-data folder holds runs.toml "
                         "and the CSV files)")
    try:
        raw = idx.read_bytes()
    except OSError as exc:
        raise InputError(f"{idx}: cannot read ({exc.strerror})") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(f"{idx}: not a text (TOML) file: byte {exc.start} is not UTF-8"
                         ) from None
    if "\x00" in text:
        raise InputError(f"{idx}: not a text (TOML) file: it holds NUL bytes") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{idx}: not valid TOML: {exc}") from None
    return data, []


def inside(folder: Path, name: str) -> Path | None:
    """``folder / name`` if that file lies inside ``folder`` (after resolving ``..`` and
    symbolic links), else None. Nothing is opened: a name that leaves the folder is refused
    before it is read, so its content can never show up in an error."""
    root = Path(folder).resolve()
    p = Path(name)
    if p.is_absolute() or "\x00" in name:
        return None
    q = (root / p).resolve()
    return q if q == root or root in q.parents else None


def check_force_magnitude(mean_N: float, static_force_N: float) -> str:
    """'' when a record's mean contact force is of the pantograph's order, else the
    problem: a mean below a tenth or above ten times the static force (forces in kN, or in
    mN, or the wrong column) would "fit" any effect to an absurd size."""
    lo, hi = 0.1 * static_force_N, 10.0 * static_force_N
    if lo <= mean_N <= hi:
        return ""
    hint = (" (forces in kN? they must be in newtons)" if 0 < abs(mean_N) < lo else "")
    return (f"mean contact force {mean_N:.4g} N, expected {lo:.3g} to {hi:.3g} N (a tenth "
            f"to ten times the scenario's static force {static_force_N:g} N){hint}")


def load_measured(folder: Path | str, line_length_m: float | None = None,
                  static_force_N: float | None = None) -> MeasuredData:
    """Load and check a measured-data folder.

    ``line_length_m``: the modelled line's length; positions outside ``[0, line_length_m]``
    are errors (None: not checked, e.g. before the scenario is known). ``static_force_N``:
    the pantograph's static force; a record whose mean contact force is not within a tenth
    to ten times it is refused (:func:`check_force_magnitude`; None: not checked).
    Every file named must lie inside ``folder`` (:func:`inside`).
    """
    folder = Path(folder)
    data, problems = read_index(folder)
    idx = folder / "runs.toml"
    for k in data:
        if k not in ("scenario", "run"):
            problems.append(f"{idx}: {k}: unknown key; valid keys: run, scenario")
    scen = data.get("scenario")
    scen_path = None
    if scen is not None:
        if not isinstance(scen, str):
            problems.append(f"{idx}: scenario: expected a file name, got {scen!r}")
        else:
            scen_path = inside(folder, scen)
            if scen_path is None:
                problems.append(f"{idx}: scenario: {scen!r} lies outside the data folder; "
                                "files must stay inside it (give --scenario for a scenario "
                                "elsewhere)")
    runs_raw = data.get("run")
    if not isinstance(runs_raw, list) or not runs_raw:
        problems.append(f"{idx}: run: no [[run]] tables (each names a CSV file or gives "
                        "statistics)")
        runs_raw = []
    runs = []
    for i, r in enumerate(runs_raw, 1):
        where = f"{idx}: run {i}"
        if not isinstance(r, dict):
            problems.append(f"{where}: expected a table")
            continue
        for k in r:
            if k not in RUN_KEYS:
                problems.append(f"{where}: {k}: unknown key; valid keys: {', '.join(RUN_KEYS)}")
        v = r.get("speed_kmh")
        if not _num(v) or not v > 0:
            problems.append(f"{where}: speed_kmh: expected a speed > 0 km/h, got {v!r}")
            v = None
        lp = r.get("lowpass_hz", 0.0)
        if not _num(lp) or lp < 0:
            problems.append(f"{where}: lowpass_hz: expected a frequency >= 0 Hz, got {lp!r}")
            lp = 0.0
        has_file, has_stats = "file" in r, "statistics" in r
        if has_file == has_stats:
            problems.append(f"{where}: give either file (a time series) or statistics")
            continue
        if has_stats:
            st = r["statistics"]
            if not isinstance(st, dict):
                problems.append(f"{where}: statistics: expected a table like {{mean_N = 145.8, "
                                "std_N = 39.5, max_N = 262.3, min_N = 31.5}}")
                continue
            bad = False
            for k, val in st.items():
                if k not in STAT_KEYS:
                    problems.append(f"{where}: statistics.{k}: unknown key; valid keys: "
                                    + ", ".join(STAT_KEYS))
                    bad = True
                elif not _num(val):
                    problems.append(f"{where}: statistics.{k}: expected a number, got {val!r}")
                    bad = True
            for k in ("mean_N", "std_N"):
                if k not in st:
                    problems.append(f"{where}: statistics.{k}: required key is missing")
                    bad = True
            if not bad and static_force_N is not None and _num(st.get("mean_N")):
                why = check_force_magnitude(float(st["mean_N"]), static_force_N)
                if why:
                    problems.append(f"{where}: statistics.mean_N: {why}")
                    bad = True
            if not bad and v is not None:
                runs.append(MeasuredRun(label=f"statistics@{v:g} km/h", speed_kmh=float(v),
                                        lowpass_hz=float(lp),
                                        statistics={k: float(x) for k, x in st.items()}))
            continue
        f = r["file"]
        if not isinstance(f, str):
            problems.append(f"{where}: file: expected a file name, got {f!r}")
            continue
        path = inside(folder, f)
        if path is None:
            problems.append(f"{where}: file: {f!r} lies outside the data folder; the CSV "
                            "files must be inside it (nothing was read)")
            continue
        run, probs = _read_series(path, f, v, float(lp), line_length_m)
        problems += probs
        if run is not None and static_force_N is not None:
            why = check_force_magnitude(float(np.mean(run.force_N)), static_force_N)
            if why:
                problems.append(f"{path}: column contact_force_N: {why}")
                run = None
        if run is not None:
            runs.append(run)
    if problems:
        raise InputError(problems)
    return MeasuredData(folder=folder, scenario=scen_path, runs=tuple(runs))


def _num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _list_rows(problems: list[str], path: Path, column: str, idx: np.ndarray, what,
               rest: str) -> None:
    """One problem per data row ``idx`` (0-based; the file's row is idx + 2), the first
    MAX_CELL_PROBLEMS of them, then a count of the rest."""
    for i in idx[:MAX_CELL_PROBLEMS]:
        problems.append(f"{path}: row {i + 2}, column {column}: {what(i)}")
    if len(idx) > MAX_CELL_PROBLEMS:
        problems.append(f"{path}: column {column}: {len(idx) - MAX_CELL_PROBLEMS} more {rest}")


def _read_series(path: Path, name: str, speed_kmh: float | None, lowpass_hz: float,
                 line_length_m: float | None) -> tuple[MeasuredRun | None, list[str]]:
    """Read one CSV; returns the run (None when it has problems) and its problems."""
    try:
        # utf-8-sig: a spreadsheet's byte-order mark is not part of the first column's name
        with path.open(newline="", encoding="utf-8-sig") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        return None, [f"{path}: cannot read ({exc.strerror})"]
    except UnicodeDecodeError:
        return None, [f"{path}: not a text (CSV) file"]
    if not rows:
        return None, [f"{path}: empty file (expected a header row with "
                      f"{', '.join(COLUMNS)})"]
    header = [h.strip() for h in rows[0]]
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        return None, [f"{path}: row 1: column {c} is missing (header: {', '.join(header)})"
                      for c in missing]
    cols = {c: header.index(c) for c in COLUMNS}
    n = len(rows) - 1
    if n < 4:
        return None, [f"{path}: {n} data rows; a time series needs at least 4"]
    vals = {c: np.full(n, np.nan) for c in COLUMNS}
    problems: list[str] = []
    count = {c: 0 for c in COLUMNS}
    for i, row in enumerate(rows[1:]):
        line = i + 2
        for c, j in cols.items():
            cell = row[j].strip() if j < len(row) else ""
            try:
                x = float(cell)
                ok = math.isfinite(x)
            except ValueError:
                ok = False
            if ok:
                vals[c][i] = x
            else:
                count[c] += 1
                if count[c] <= MAX_CELL_PROBLEMS:
                    what = "empty cell" if not cell else f"not a finite number: {cell!r}"
                    problems.append(f"{path}: row {line}, column {c}: {what}")
    for c in COLUMNS:
        if count[c] > MAX_CELL_PROBLEMS:
            problems.append(f"{path}: column {c}: {count[c] - MAX_CELL_PROBLEMS} more bad cells")
    t, x, F = vals["time_s"], vals["position_m"], vals["contact_force_N"]
    ok_t = np.isfinite(t)
    dt = np.diff(t)
    bad = np.flatnonzero(~(dt > 0) & ok_t[1:] & ok_t[:-1]) + 1
    _list_rows(problems, path, "time_s", bad, lambda i: f"time {t[i]:g} s does not increase "
               f"(previous row {t[i - 1]:g} s)", "rows where time does not increase")
    if line_length_m is not None:
        out = np.flatnonzero(np.isfinite(x) & ((x < 0) | (x > line_length_m)))
        _list_rows(problems, path, "position_m", out, lambda i: f"{x[i]:g} m lies outside the "
                   f"modelled line (0 to {line_length_m:g} m)", "positions outside the line")
    if problems:
        return None, problems
    if speed_kmh is not None:
        rate = float(np.polyfit(t, x, 1)[0])  # m/s, least-squares over the record
        if abs(rate - speed_kmh / 3.6) > SPEED_TOLERANCE * speed_kmh / 3.6:
            problems.append(f"{path}: column position_m: positions advance at {rate * 3.6:.1f} "
                            f"km/h, but runs.toml gives speed_kmh = {speed_kmh:g} (more than "
                            f"{SPEED_TOLERANCE:.0%} apart)")
        fs = 1.0 / float(np.median(dt))
        if lowpass_hz >= 0.5 * fs:
            problems.append(f"{path}: lowpass_hz {lowpass_hz:g} Hz is at or above the Nyquist "
                            f"frequency {0.5 * fs:g} Hz of its sampling")
    if problems or speed_kmh is None:
        return None, problems
    return MeasuredRun(label=name, speed_kmh=float(speed_kmh), lowpass_hz=lowpass_hz,
                       t_s=t, x_m=x, force_N=F), []


__all__ = ["MeasuredRun", "MeasuredData", "load_measured", "read_index", "inside",
           "check_force_magnitude", "COLUMNS", "STAT_KEYS"]
