"""The plots a railway engineer expects in a run folder (PNG, no display needed).

Each function draws one figure, saves it and closes it, so a long batch of runs does not
accumulate open figures. Limits drawn are those of :mod:`orchestrator.results.stats` (SPEC Table 7).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

# Before pyplot is imported: runs happen on servers and in CI without a display, and the
# PNG files are the product.
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from orchestrator.results.stats import (  # noqa: E402
    EN50119_STAT_MAX_N,
    EN50119_STAT_MIN_N,
    UIC799_UPLIFT_MAX_MM,
    lowpass_zero_phase,
)

if TYPE_CHECKING:
    from orchestrator.coupling import RunResult, RunSetup

__all__ = ["plot_contact_force", "plot_contact_forces", "plot_uplift", "plot_force_histogram",
           "file_safe", "write_plots"]

_DPI = 150
_LIMIT_STYLE = {"color": "tab:red", "linestyle": "--", "linewidth": 1.2}
_WINDOW_STYLE = {"color": "tab:green", "alpha": 0.10}


def _save(fig: plt.Figure, path: Path) -> Path:
    path = Path(path)
    try:
        fig.savefig(path, dpi=_DPI)
    finally:
        plt.close(fig)
    return path


def _span_boundaries(span_m: float, x_lo: float, x_hi: float) -> np.ndarray:
    """Support positions k * span_m (the first support at x = 0) within [x_lo, x_hi]."""
    k = np.arange(np.ceil(x_lo / span_m - 1e-9), np.floor(x_hi / span_m + 1e-9) + 1)
    return k * span_m


def file_safe(name: str) -> str:
    """``name`` as part of a file name: characters other than letters, digits, ``.``,
    ``_`` and ``-`` become ``_``."""
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._") or "pantograph"


def plot_contact_force(path: Path, x_m: np.ndarray, force_N: np.ndarray,
                       force_filtered_N: np.ndarray, span_m: float,
                       window_m: tuple[float, float], title: str,
                       lowpass_hz: float | None = None) -> Path:
    """Contact force against pantograph position, raw and low-pass filtered.

    Parameters
    ----------
    path : Path
        PNG file to write.
    x_m : np.ndarray
        Pantograph position in m.
    force_N, force_filtered_N : np.ndarray
        Contact force in N, raw and filtered (same length as ``x_m``).
    span_m : float
        Span length in m; supports (span boundaries) are drawn at multiples of it.
    window_m : tuple[float, float]
        Evaluation window (start, end) in m, shaded.
    title : str
        Figure title (e.g. scenario name and speed).
    lowpass_hz : float, optional
        Cut-off of the filtered curve, for its legend entry.

    Returns
    -------
    Path
        The file written.
    """
    return plot_contact_forces(path, [(None, x_m, force_N, force_filtered_N)], span_m,
                               window_m, title, lowpass_hz=lowpass_hz)


def plot_contact_forces(path: Path, traces, span_m: float, window_m: tuple[float, float],
                        title: str, lowpass_hz: float | None = None) -> Path:
    """Contact force against position for one or several pantographs, raw and filtered.

    Parameters
    ----------
    path : Path
        PNG file to write.
    traces : sequence of (name, x_m, force_N, force_filtered_N)
        One per pantograph, leading first: its name (None for a run's only pantograph,
        drawn as :func:`plot_contact_force` always drew it: raw grey, filtered blue), its
        position in m and its raw and filtered contact force in N. Each pantograph's
        trace is drawn against its own position, in its own colour, named in the legend.
    span_m, window_m, title, lowpass_hz
        As for :func:`plot_contact_force`.

    Returns
    -------
    Path
        The file written.
    """
    traces = [(n, np.asarray(x, dtype=float), np.asarray(f, dtype=float),
               np.asarray(ff, dtype=float)) for n, x, f, ff in traces]
    x_lo = min(float(np.nanmin(x)) for _, x, _, _ in traces)
    x_hi = max(float(np.nanmax(x)) for _, x, _, _ in traces)
    fig, ax = plt.subplots(figsize=(12, 5), layout="constrained")
    ax.axvspan(*window_m, **_WINDOW_STYLE, label=f"evaluation window "
               f"{window_m[0]:g}-{window_m[1]:g} m")
    supports = _span_boundaries(span_m, x_lo, x_hi)
    for i, xs in enumerate(supports):
        ax.axvline(xs, color="0.55", linestyle=":", linewidth=0.9,
                   label="support (span boundary)" if i == 0 else None)
    # Span numbers at the top, so "the 3rd span" can be found at a glance; a span is
    # labelled when its middle is on the plot, also if the run covers it only in part.
    for k in range(int(np.floor(x_lo / span_m)), int(np.ceil(x_hi / span_m))):
        mid = (k + 0.5) * span_m
        if x_lo <= mid <= x_hi:
            ax.text(mid, 1.0, f"span {k + 1}", transform=ax.get_xaxis_transform(),
                    ha="center", va="bottom", fontsize=8, color="0.35")
    flt = "filtered" if lowpass_hz is None else f"low-pass {lowpass_hz:g} Hz (zero phase)"
    for j, (name, x, f, ff) in enumerate(traces):
        if name is None:
            raw_style = {"color": "0.6", "linewidth": 0.6}
            flt_style = {"color": "tab:blue", "linewidth": 1.3}
            who = ""
        else:
            c = f"C{j % 10}"
            raw_style = {"color": c, "linewidth": 0.5, "alpha": 0.35}
            flt_style = {"color": c, "linewidth": 1.3}
            who = f"{name}: "
        ax.plot(x, f, **raw_style, label=f"{who}contact force, raw")
        ax.plot(x, ff, **flt_style, label=f"{who}contact force, {flt}")
    ax.axhline(EN50119_STAT_MAX_N, **_LIMIT_STYLE,
               label=f"{EN50119_STAT_MAX_N:g} N: EN 50119 limit of mean + 3σ")
    ax.axhline(EN50119_STAT_MIN_N, color="k", linewidth=1.0,
               label=f"{EN50119_STAT_MIN_N:g} N: loss of contact, limit of mean − 3σ")
    lo = min(-25.0, min(float(np.nanmin(f)) for _, _, f, _ in traces) - 10.0)
    hi = max(EN50119_STAT_MAX_N + 40.0, max(float(np.nanmax(f)) for _, _, f, _ in traces)
             + 10.0)
    ax.set_ylim(lo, hi)
    ax.set_xlim(x_lo, x_hi)
    ax.set_xlabel("pantograph position x (m)")
    ax.set_ylabel("contact force (N)")
    ax.set_title(title, pad=18)
    ax.grid(True, axis="y", alpha=0.3)
    # Below the axes: inside, it would hide the 350 N line or the force peaks.
    fig.legend(loc="outside lower center", ncol=3, fontsize=8, frameon=False)
    return _save(fig, path)


def plot_uplift(path: Path, x_m: np.ndarray, uplift_mm: np.ndarray, support_x_m: np.ndarray,
                window_m: tuple[float, float] | None = None,
                title: str = "Uplift at the registration arms",
                time_axis: bool = False, x_label: str | None = None) -> Path:
    """Uplift of the contact wire at each support against pantograph position.

    Parameters
    ----------
    path : Path
        PNG file to write.
    x_m : np.ndarray
        Abscissa, shape (n,): pantograph position in m, or time in s with ``time_axis``.
    uplift_mm : np.ndarray
        Uplift at each support in mm, upward positive, shape (n, n_supports).
    support_x_m : np.ndarray
        Support positions in m, shape (n_supports,), for the legend and markers.
    window_m : tuple[float, float], optional
        Evaluation window (start, end) in m; shaded on a position axis. Supports outside it
        are drawn thin.
    title : str
        Figure title.
    time_axis : bool
        The abscissa is time in s: no window shading or support markers, which are
        positions.
    x_label : str, optional
        Label of the abscissa instead of the default (e.g. which pantograph's position it
        is, in a run with several).

    Returns
    -------
    Path
        The file written.
    """
    x_m = np.asarray(x_m, dtype=float)
    uplift_mm = np.asarray(uplift_mm, dtype=float).reshape(x_m.size, -1)
    support_x_m = np.atleast_1d(np.asarray(support_x_m, dtype=float))
    fig, ax = plt.subplots(figsize=(12, 5), layout="constrained")
    if window_m is not None and not time_axis:
        ax.axvspan(*window_m, **_WINDOW_STYLE, label="evaluation window")
    colours = plt.cm.viridis(np.linspace(0.0, 0.9, support_x_m.size))
    for j, (xs, c) in enumerate(zip(support_x_m, colours)):
        inside = window_m is None or window_m[0] <= xs <= window_m[1]
        ax.plot(x_m, uplift_mm[:, j], color=c, linewidth=1.4 if inside else 0.7,
                alpha=1.0 if inside else 0.5,
                label=f"support at {xs:g} m, peak {np.nanmax(uplift_mm[:, j]):.1f} mm")
        # Where the pantograph passes this support, on a position axis.
        if not time_axis and x_m.min() <= xs <= x_m.max():
            ax.axvline(xs, color=c, linestyle=":", linewidth=0.8)
    ax.axhline(UIC799_UPLIFT_MAX_MM, **_LIMIT_STYLE,
               label=f"{UIC799_UPLIFT_MAX_MM:g} mm (UIC 799 OR limit)")
    ax.axhline(0.0, color="k", linewidth=0.6)
    top = max(UIC799_UPLIFT_MAX_MM * 1.15, float(np.nanmax(uplift_mm)) * 1.1)
    ax.set_ylim(min(-10.0, float(np.nanmin(uplift_mm)) * 1.1), top)
    ax.set_xlim(x_m.min(), x_m.max())
    ax.set_xlabel(x_label or ("time t (s)" if time_axis else "pantograph position x (m)"))
    ax.set_ylabel("uplift at support (mm)")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    # Below the axes, as for the force: inside, it would hide the 120 mm line.
    fig.legend(loc="outside lower center", ncol=4 if support_x_m.size > 6 else 2, fontsize=8,
               frameon=False)
    return _save(fig, path)


def plot_force_histogram(path: Path, force_N_in_window: np.ndarray, stats: dict,
                         title: str = "Contact force distribution in the evaluation window",
                         bins: int | str = "auto") -> Path:
    """Histogram of the contact force in the window, with mean and mean +- 3 sigma.

    Parameters
    ----------
    path : Path
        PNG file to write.
    force_N_in_window : np.ndarray
        Contact force samples in N (the ones the statistics were taken on).
    stats : dict
        ``mean_N``, ``std_N``, ``stat_max_N``, ``stat_min_N`` in N (as from
        :func:`orchestrator.results.stats.contact_statistics`).
    title : str
        Figure title.
    bins : int or str
        Histogram bins (``numpy.histogram`` spelling).

    Returns
    -------
    Path
        The file written.
    """
    f = np.asarray(force_N_in_window, dtype=float)
    mean, std = float(stats["mean_N"]), float(stats["std_N"])
    fig, ax = plt.subplots(figsize=(9, 5), layout="constrained")
    ax.hist(f, bins=bins, density=True, color="tab:blue", alpha=0.55, edgecolor="white",
            linewidth=0.4, label=f"force samples (n = {f.size})")
    if std > 0:
        # The normal density with the same mean and sigma: shows how far mean +- 3 sigma,
        # which assumes it, is from the actual distribution.
        g = np.linspace(min(f.min(), mean - 4 * std), max(f.max(), mean + 4 * std), 400)
        ax.plot(g, np.exp(-0.5 * ((g - mean) / std) ** 2) / (std * np.sqrt(2 * np.pi)),
                color="tab:blue", linewidth=1.2, label="normal density, same mean and σ")
    ax.axvline(mean, color="k", linewidth=1.6, label=f"mean {mean:.1f} N")
    ax.axvline(stats["stat_max_N"], color="tab:orange", linestyle="-.", linewidth=1.4,
               label=f"mean + 3σ {stats['stat_max_N']:.1f} N")
    ax.axvline(stats["stat_min_N"], color="tab:purple", linestyle="-.", linewidth=1.4,
               label=f"mean − 3σ {stats['stat_min_N']:.1f} N")
    ax.axvline(EN50119_STAT_MAX_N, **_LIMIT_STYLE, label=f"EN 50119 limits "
               f"{EN50119_STAT_MIN_N:g} / {EN50119_STAT_MAX_N:g} N")
    ax.axvline(EN50119_STAT_MIN_N, **_LIMIT_STYLE)
    ax.set_xlabel("contact force (N)")
    ax.set_ylabel("probability density (1/N)")
    ax.set_title(f"{title}\nσ = {std:.1f} N")
    ax.grid(True, alpha=0.3)
    fig.legend(loc="outside lower center", ncol=3, fontsize=8, frameon=False)
    return _save(fig, path)


def write_plots(run_dir: Path, setup: RunSetup, r: RunResult, summary: dict) -> list[str]:
    """The run folder's plots: contact force against position (one trace per pantograph),
    the uplift at the arms (against the leading pantograph's position), and the force
    histogram with its statistics: ``force_histogram.png`` with one pantograph, one
    ``force_histogram_NAME.png`` per pantograph that reached the window with several."""
    sc = setup.scenario
    names = tuple(r.pantograph_names)
    one = len(names) == 1
    fs = 1.0 / r.macro_step_s
    traces = []
    for i, name in enumerate(names):
        x, F = r.pcol(i, "x_m"), r.pcol(i, "contact_force_N")
        traces.append((None if one else name, x, F,
                       lowpass_zero_phase(F, fs, sc.output.lowpass_hz)))
    title = f"{sc.name}: {summary['speed_kmh']:.0f} km/h, {r.scheme}"
    # the arms the pantograph passes: not the anchored line ends, not those beyond the run
    passed = (setup.support_x_m > 0) & (setup.support_x_m <= setup.x_end_m)
    files = [plot_contact_forces(run_dir / "contact_force.png", traces, sc.catenary.span_m,
                                 setup.window_m, title, lowpass_hz=sc.output.lowpass_hz),
             plot_uplift(run_dir / "uplift.png", traces[0][1], r.uplift_mm[:, passed],
                         setup.support_x_m[passed], window_m=setup.window_m,
                         title=f"Uplift at the registration arms: {title}",
                         x_label=None if one else f"position of the leading pantograph "
                         f"({names[0]}) x (m)")]
    hist_title = f"Contact force in the window, low-pass {sc.output.lowpass_hz:g} Hz: {title}"
    # (pantograph index, its statistics, file, title) of each histogram
    hists = ([(0, summary, "force_histogram.png", hist_title)] if one and "mean_N" in summary
             else [(i, p, f"force_histogram_{file_safe(p['name'])}.png",
                    f"{p['name']}: {hist_title}")
                   for i, p in enumerate(summary.get("pantographs", [])) if p.get("reached")])
    for i, st, fname, t in hists:
        _, x, _, Ff = traces[i]
        w = (x >= setup.window_m[0]) & (x <= setup.window_m[1])
        files.append(plot_force_histogram(run_dir / fname, Ff[w], st, title=t))
    return [str(Path(f).name) for f in files]
