"""Every plot pcsim draws (PNG, no display needed): a run folder's, a sweep's, the
validation table's, the calibration report's and the pantograph's receptance.

Each figure is a :class:`matplotlib.figure.Figure` on its own Agg canvas, not a pyplot
figure: no global backend is switched (a user's interactive session keeps its own), nothing
stays registered after saving, so a long batch of runs accumulates no open figures. Limits
drawn are those of :mod:`orchestrator.results.stats` (Table 7, docs/references/paper.md).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from orchestrator.results.stats import (
    EN50119_MEAN_LIMIT_ABOVE_KMH,
    EN50119_MEAN_MAX_N,
    EN50119_STAT_MAX_N,
    EN50119_STAT_MIN_N,
    UIC799_UPLIFT_MAX_MM,
    lowpass_zero_phase,
)

if TYPE_CHECKING:
    from orchestrator.coupling import RunResult, RunSetup

__all__ = ["plot_contact_force", "plot_contact_forces", "plot_uplift", "plot_force_histogram",
           "write_plots", "plot_sweep", "plot_range_positions", "plot_calibration_series",
           "plot_residual_spectrum", "plot_mean_force_against_speed", "plot_receptance",
           "plot_elasticity", "plot_band", "save_figure", "file_safe", "envelope"]

_DPI = 150
_LIMIT_STYLE = {"color": "tab:red", "linestyle": "--", "linewidth": 1.2}
_WINDOW_STYLE = {"color": "tab:green", "alpha": 0.10}


def _figure(**kwargs) -> Figure:
    """A figure (``Figure``'s arguments) drawn on its own Agg canvas."""
    fig = Figure(**kwargs)
    FigureCanvasAgg(fig)
    return fig


#: Samples per line above which a line is drawn through the extremes of each of this many
#: runs of samples (two per pixel column of a 12 in figure at 150 dpi), not every sample.
_ENVELOPE_BINS = 3600


def envelope(x: np.ndarray, y: np.ndarray, bins: int = _ENVELOPE_BINS
             ) -> tuple[np.ndarray, np.ndarray]:
    """``(x, y)`` thinned for drawing: unchanged up to ``2 * bins`` samples; longer, the
    samples are cut into ``bins`` runs of consecutive samples and each run keeps its
    smallest and largest ``y``, in their order, with the first and last sample. A run
    spans at most about half a pixel column at a constant speed (less in a speed ramp,
    nothing while the pantograph stands), and each pixel column of the drawn line spans
    the same range of ``y`` as the full line's: no peak is hidden, and a NaN stays
    (``argmax`` finds it; its run is drawn as a gap). The paper's runs (5 500 samples) are
    drawn whole."""
    x, y = np.asarray(x), np.asarray(y)
    n = y.shape[0]
    if n <= 2 * bins:
        return x, y
    k = -(-n // bins)  # samples per run
    m = (n // k) * k
    runs = y[:m].reshape(-1, k)
    base = np.arange(0, m, k)
    lo, hi = base + np.argmin(runs, axis=1), base + np.argmax(runs, axis=1)
    keep = [np.zeros(1, dtype=np.intp), np.stack((np.minimum(lo, hi), np.maximum(lo, hi)),
                                                 axis=1).ravel()]
    if m < n:  # the last, shorter run
        tail = y[m:]
        keep.append(np.sort(m + np.array([np.argmin(tail), np.argmax(tail)])))
    keep.append(np.array([n - 1]))
    idx = np.unique(np.concatenate(keep))
    return x[idx], y[idx]


def _legend_below(fig: Figure, ncol: int, top_in: float = 0.4, left_in: float = 0.62) -> None:
    """The figure's legend below its one axes, in margins of fixed size (inches) and the
    legend's own height: the layout a run's three plots need, without the constrained
    layout's extra pass over every text of the figure (a third of a plot's time)."""
    leg = fig.legend(loc="lower center", bbox_to_anchor=(0.5, 0.01), ncol=ncol, fontsize=8,
                     frameon=False)
    legend_in = leg.get_window_extent(fig.canvas.get_renderer()).height / fig.dpi
    w_in, h_in = fig.get_size_inches()
    # the x tick labels and the x label take 0.62 in, the y tick labels and label left_in
    fig.subplots_adjust(left=left_in / w_in, right=1.0 - 0.15 / w_in,
                        bottom=(legend_in + 0.62) / h_in, top=1.0 - top_in / h_in)


def save_figure(fig: Figure, path: Path, dpi: float = _DPI, **kwargs) -> Path:
    """Write ``fig`` to ``path`` (PNG at ``dpi``; further ``savefig`` arguments in
    ``kwargs``) and return the path. A PNG is compressed at zlib level 1, not PIL's 6: the
    file is up to a sixth larger and encoded in 60 % of the time (docs/benchmarks.md)."""
    path = Path(path)
    if path.suffix.lower() == ".png" and "pil_kwargs" not in kwargs:
        kwargs["pil_kwargs"] = {"compress_level": 1}
    fig.savefig(path, dpi=dpi, **kwargs)
    return path


def _span_boundaries(span_m, x_lo: float, x_hi: float) -> np.ndarray:
    """Support positions within [x_lo, x_hi]: k * span_m (the first support at x = 0) for a
    span length, or those of an array of every support's position (a line given span by
    span)."""
    if np.ndim(span_m):
        x = np.asarray(span_m, dtype=float)
        return x[(x >= x_lo - 1e-9) & (x <= x_hi + 1e-9)]
    k = np.arange(np.ceil(x_lo / span_m - 1e-9), np.floor(x_hi / span_m + 1e-9) + 1)
    return k * span_m


def _span_middles(span_m, x_lo: float, x_hi: float) -> list[tuple[int, float]]:
    """(0-based span, its middle) of the spans whose middle lies in [x_lo, x_hi]; ``span_m``
    as for :func:`_span_boundaries`."""
    if np.ndim(span_m):
        x = np.asarray(span_m, dtype=float)
        mids = 0.5 * (x[:-1] + x[1:])
        return [(k, float(m)) for k, m in enumerate(mids) if x_lo <= m <= x_hi]
    out = []
    for k in range(int(np.floor(x_lo / span_m)), int(np.ceil(x_hi / span_m))):
        mid = (k + 0.5) * span_m
        if x_lo <= mid <= x_hi:
            out.append((k, mid))
    return out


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
    span_m : float or np.ndarray
        Span length in m, supports (span boundaries) drawn at multiples of it; or every
        support's position (a line given span by span).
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
    fig = _figure(figsize=(12, 5))
    ax = fig.subplots()
    ax.axvspan(*window_m, **_WINDOW_STYLE, label=f"evaluation window "
               f"{window_m[0]:g}-{window_m[1]:g} m")
    supports = _span_boundaries(span_m, x_lo, x_hi)
    for i, xs in enumerate(supports):
        ax.axvline(xs, color="0.55", linestyle=":", linewidth=0.9,
                   label="support (span boundary)" if i == 0 else None)
    # Span numbers at the top, so "the 3rd span" can be found at a glance; a span is
    # labelled when its middle is on the plot, also if the run covers it only in part.
    for k, mid in _span_middles(span_m, x_lo, x_hi):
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
        ax.plot(*envelope(x, f), **raw_style, label=f"{who}contact force, raw")
        ax.plot(*envelope(x, ff), **flt_style, label=f"{who}contact force, {flt}")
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
    # Below the axes: inside, it would hide the 350 N line or the force peaks. Above them
    # the title and, under it, the span numbers.
    _legend_below(fig, ncol=3, top_in=0.55)
    return save_figure(fig, path)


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
    fig = _figure(figsize=(12, 5))
    ax = fig.subplots()
    if window_m is not None and not time_axis:
        ax.axvspan(*window_m, **_WINDOW_STYLE, label="evaluation window")
    colours = matplotlib.colormaps["viridis"](np.linspace(0.0, 0.9, support_x_m.size))
    for j, (xs, c) in enumerate(zip(support_x_m, colours)):
        inside = window_m is None or window_m[0] <= xs <= window_m[1]
        ax.plot(*envelope(x_m, uplift_mm[:, j]), color=c, linewidth=1.4 if inside else 0.7,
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
    _legend_below(fig, ncol=4 if support_x_m.size > 6 else 2)
    return save_figure(fig, path)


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
    fig = _figure(figsize=(9, 5))
    ax = fig.subplots()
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
    _legend_below(fig, ncol=3, top_in=0.62, left_in=0.82)  # a title of two lines
    return save_figure(fig, path)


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
    spans = setup.support_x_m if sc.catenary.spans else sc.catenary.span_m
    files = [plot_contact_forces(run_dir / "contact_force.png", traces, spans,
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


def plot_sweep(path: Path, groups: dict[str, list[dict]], title: str) -> Path:
    """A sweep's figures against speed: mean, statistical max and min, std, support uplift
    and loss of contact, one line per group of points; the EN 50119 and UIC 799 limits
    drawn in, points failing a criterion ringed in red, failed runs marked at the bottom,
    and where the statistical minimum first reaches 0 N (loss of contact predicted) marked
    on every panel.

    Parameters
    ----------
    path : Path
        PNG file to write.
    groups : dict
        Label (the values the points of a line share; ``""`` for a sweep over speed alone,
        drawn without a key of lines) -> its points: summary rows with ``speed_kmh``,
        ``status``, the :data:`~orchestrator.results.stats.STAT_KEYS` figures and
        ``failed_criteria`` (names of the criteria that failed) when completed.
    title : str
        Figure title.

    Returns
    -------
    Path
        The file written.
    """
    speeds = [r["speed_kmh"] for rs in groups.values() for r in rs]
    lo, hi = (min(speeds), max(speeds)) if speeds else (0.0, 1.0)
    fig = _figure(figsize=(12, 8))
    axs = fig.subplots(2, 2, sharex=True)
    (a_force, a_std), (a_up, a_loss) = axs
    colors = matplotlib.rcParams["axes.prop_cycle"].by_key()["color"]
    ring = dict(marker="o", s=120, facecolors="none", edgecolors="tab:red", linewidths=1.6,
                zorder=5)
    ringed = (("mean contact", "mean_N", a_force), ("maximum", "stat_max_N", a_force),
              ("minimum", "stat_min_N", a_force), ("uplift", "uplift_support_max_mm", a_up))
    group_handles, any_failed_run = [], False
    for gi, (lab, rs) in enumerate(groups.items()):
        c = colors[gi % len(colors)]
        rs = sorted(rs, key=lambda r: r["speed_kmh"])
        ok = [r for r in rs if r.get("status") == "completed"]
        v = [r["speed_kmh"] for r in ok]

        def col(k, ok=ok):
            return [r[k] for r in ok]

        a_force.plot(v, col("mean_N"), "-o", color=c, ms=4)
        a_force.plot(v, col("stat_max_N"), "--^", color=c, ms=4)
        a_force.plot(v, col("stat_min_N"), ":v", color=c, ms=4)
        a_std.plot(v, col("std_N"), "-o", color=c, ms=4)
        a_up.plot(v, col("uplift_support_max_mm"), "-o", color=c, ms=4)
        a_loss.plot(v, col("loss_of_contact_pct"), "-o", color=c, ms=4)
        group_handles.append(Line2D([], [], color=c, marker="o", ms=4, label=lab or "points"))
        for r in ok:  # ring each statistic that fails its limit
            crit = r.get("failed_criteria") or []
            for word, key, ax in ringed:
                if any(word in n for n in crit):
                    ax.scatter([r["speed_kmh"]], [r[key]], **ring)
        lost = [r["speed_kmh"] for r in ok if r["stat_min_N"] <= EN50119_STAT_MIN_N]
        if lost:
            x0 = min(lost)
            for ax in axs.flat:
                if len(groups) == 1:
                    ax.axvspan(x0, hi, color="tab:red", alpha=0.07, lw=0)
                ax.axvline(x0, color=c, linestyle="-.", linewidth=1.0, alpha=0.9)
            a_loss.text(x0, 0.97 - 0.06 * gi, f" loss of contact from {x0:g} km/h ",
                        transform=a_loss.get_xaxis_transform(), color=c, fontsize=8,
                        ha="right", va="top")
        bad = [r["speed_kmh"] for r in rs if r.get("status") != "completed"]
        if bad:
            any_failed_run = True
            for ax in axs.flat:
                ax.scatter(bad, [0.0] * len(bad), marker="X", s=80, color=c,
                           edgecolors="black", zorder=6)
    a_force.axhline(EN50119_STAT_MAX_N, **_LIMIT_STYLE)
    a_force.axhline(EN50119_STAT_MIN_N, **dict(_LIMIT_STYLE, linestyle="-."))
    if hi > EN50119_MEAN_LIMIT_ABOVE_KMH:
        a_force.hlines(EN50119_MEAN_MAX_N, max(lo, EN50119_MEAN_LIMIT_ABOVE_KMH), hi,
                       **dict(_LIMIT_STYLE, linestyle=":"))
    a_up.axhline(UIC799_UPLIFT_MAX_MM, **_LIMIT_STYLE,
                 label=f"UIC 799: uplift < {UIC799_UPLIFT_MAX_MM:g} mm")
    k = dict(color="0.3", ms=4)
    styles = [Line2D([], [], linestyle="-", marker="o", label="mean", **k),
              Line2D([], [], linestyle="--", marker="^", label="stat. max (mean + 3σ)", **k),
              Line2D([], [], linestyle=":", marker="v", label="stat. min (mean − 3σ)", **k),
              Line2D([], [], **_LIMIT_STYLE, label=f"EN 50119: stat. max < "
                     f"{EN50119_STAT_MAX_N:g} N"),
              Line2D([], [], **dict(_LIMIT_STYLE, linestyle="-."),
                     label=f"EN 50119: stat. min > {EN50119_STAT_MIN_N:g} N"),
              Line2D([], [], **dict(_LIMIT_STYLE, linestyle=":"),
                     label=f"EN 50119: mean < {EN50119_MEAN_MAX_N:g} N (above "
                     f"{EN50119_MEAN_LIMIT_ABOVE_KMH:g} km/h)"),
              Line2D([], [], linestyle="none", marker="o", markerfacecolor="none",
                     markeredgecolor="tab:red", ms=9, label="criterion fails")]
    if any_failed_run:
        styles.append(Line2D([], [], linestyle="none", marker="X", color="0.3",
                             markeredgecolor="black", ms=8, label="run failed"))
    lo_y, hi_y = a_force.get_ylim()  # headroom above the lines for the key
    a_force.set_ylim(lo_y, hi_y + 0.45 * (hi_y - lo_y))
    a_force.legend(handles=styles, fontsize=7, loc="upper left", ncol=2, framealpha=0.9)
    if any(groups):
        a_std.legend(handles=group_handles, fontsize=7, loc="best")
    a_up.legend(fontsize=7, loc="best")
    a_force.set_ylabel("contact force (N), low-pass")
    a_std.set_ylabel("standard deviation (N)")
    a_up.set_ylabel("uplift at the registration arms (mm)")
    a_loss.set_ylabel("loss of contact (% of samples)")
    for ax in axs[1]:
        ax.set_xlabel("speed (km/h)")
    for ax in axs.flat:
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"{title}: dash-dot line and red band where the statistical minimum "
                 "reaches 0 N (loss of contact)", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)


def plot_range_positions(path: Path, points: list[tuple[str, float, bool]],
                         title: str) -> Path:
    """Quantities as points against their ranges, each range normalised to [0, 1] (a grey
    bar), top to bottom in the order given.

    Parameters
    ----------
    path : Path
        PNG file to write.
    points : list of (label, position, in_range)
        The label on the y axis, the result's position in its range (0 = low end, 1 = high
        end; outside the bar when out of range) and whether it is in range (green, else red).
    title : str
        Figure title.

    Returns
    -------
    Path
        The file written.
    """
    n = max(len(points), 1)
    fig = _figure(figsize=(8.5, 0.28 * n + 1.4))
    ax = fig.subplots()
    for i, (_, pos, in_range) in enumerate(points):
        y = n - 1 - i
        ax.plot([0, 1], [y, y], color="0.75", lw=6, solid_capstyle="butt")
        ax.plot([pos], [y], "o", color="tab:green" if in_range else "tab:red", ms=6)
    ax.set_yticks(range(n - 1, n - 1 - len(points), -1))
    ax.set_yticklabels([label for label, _, _ in points], fontsize=7)
    ax.axvline(0, color="0.5", lw=0.5)
    ax.axvline(1, color="0.5", lw=0.5)
    ax.set_xlabel("position in the range (0 = low end, 1 = high end; grey bar = range)")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path, dpi=110)


def plot_calibration_series(path: Path, runs, before, after, what: str) -> Path:
    """One panel per measured run against position: the measured force and the model's
    before and after calibration (``what="force"``), or the residual before and after
    (``what="residual"``).

    ``runs``: the measured runs (``label``, ``speed_kmh``); ``before``, ``after``: the model
    aligned with each run (``x_m``, ``measured_N``, ``model_N``, ``residual_N``), as
    :mod:`orchestrator.workflows.calibration` aligns them."""
    n = len(runs)
    fig = _figure(figsize=(10, 2.6 * n + 0.6))
    axes = fig.subplots(n, 1, squeeze=False)
    for ax, run, b, a in zip(axes[:, 0], runs, before, after):
        if what == "force":
            ax.plot(b.x_m, b.measured_N, color="k", lw=0.8, label="measurement")
            ax.plot(b.x_m, b.model_N, color="tab:red", lw=0.8, label="model before")
            ax.plot(a.x_m, a.model_N, color="tab:blue", lw=0.8, label="model after")
            ax.set_ylabel("contact force (N)")
        else:
            ax.plot(b.x_m, b.residual_N, color="tab:red", lw=0.7, label="before")
            ax.plot(a.x_m, a.residual_N, color="tab:blue", lw=0.7, label="after")
            ax.axhline(0, color="k", lw=0.5)
            ax.set_ylabel("measured - model (N)")
        ax.set_title(f"{run.label}, {run.speed_kmh:g} km/h", fontsize=9)
        ax.legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("position (m)")
    fig.tight_layout()
    return save_figure(fig, path, dpi=110)


def plot_residual_spectrum(path: Path, runs, before, after) -> Path:
    """The residual's power spectral density (Welch) of each run before and after
    calibration, up to 1.5 times the run's low-pass cut-off (or Nyquist without one).
    Arguments as for :func:`plot_calibration_series` (with ``lowpass_hz`` of each run and
    ``t_s`` of each aligned series)."""
    from scipy.signal import welch

    fig = _figure(figsize=(8, 4))
    ax = fig.subplots()
    for run, b, a in zip(runs, before, after):
        fs = 1.0 / float(np.median(np.diff(b.t_s)))
        nper = min(len(b.t_s), int(4 * fs))
        f, pb = welch(b.residual_N, fs=fs, nperseg=nper)
        _, pa = welch(a.residual_N, fs=fs, nperseg=nper)
        top = run.lowpass_hz * 1.5 if run.lowpass_hz > 0 else fs / 2
        k = f <= top
        ax.semilogy(f[k], pb[k], lw=0.9, label=f"{run.speed_kmh:g} km/h before")
        ax.semilogy(f[k], pa[k], lw=0.9, ls="--", label=f"{run.speed_kmh:g} km/h after")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("residual PSD (N^2/Hz)")
    ax.set_title("Residual spectrum (Welch)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    return save_figure(fig, path, dpi=110)


def plot_mean_force_against_speed(path: Path, rows: list[dict]) -> Path:
    """The mean contact force against speed: measured, and the model's before and after
    calibration (``rows``: ``speed_kmh``, ``measured_mean_N``, ``before_mean_N``,
    ``after_mean_N``)."""
    fig = _figure(figsize=(6, 4))
    ax = fig.subplots()
    v = [r["speed_kmh"] for r in rows]
    ax.plot(v, [r["measured_mean_N"] for r in rows], "ko", label="measurement")
    ax.plot(v, [r["before_mean_N"] for r in rows], "s", color="tab:red", mfc="none",
            label="model before")
    ax.plot(v, [r["after_mean_N"] for r in rows], "^", color="tab:blue", mfc="none",
            label="model after")
    ax.set_xlabel("speed (km/h)")
    ax.set_ylabel("mean contact force (N)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path, dpi=110)


def plot_receptance(path: Path, p, peaks) -> Path:
    """The head receptance |R1| of the 3-DOF pantograph ``p`` (a
    :class:`pantograph_fmu.model.PantographParams`) from 0.5 to 25 Hz, its ``peaks`` (Hz)
    marked, beside the test's 6.5 and 10 Hz peaks."""
    from pantograph_fmu.model import receptance

    f = np.linspace(0.5, 25.0, 2000)
    fig = _figure(figsize=(7, 4))
    ax = fig.subplots()
    ax.semilogy(f, np.abs(receptance(p, f)), label="|R1| (Eq. 27)")
    for fp in peaks:
        ax.axvline(fp, color="0.6", ls="--", lw=0.8)
        ax.annotate(f"{fp:.2f} Hz", (fp, abs(receptance(p, fp))), textcoords="offset points",
                    xytext=(5, 5))
    for ft in (6.5, 10.0):
        ax.axvline(ft, color="C3", ls=":", lw=0.8)
    ax.plot([], [], color="C3", ls=":", label="test peaks 6.5 / 10 Hz")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("|R1| (m/N)")
    ax.set_title(f"Head receptance: m1+plate={p.m1 + p.plate_mass:g} kg, m2={p.m2:g} kg, "
                 f"m3={p.m3:g} kg, k2={p.k2:g} N/m", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    return save_figure(fig, path, dpi=120, bbox_inches="tight")


def plot_elasticity(path: Path, x_m: np.ndarray, elasticity_mm_N: np.ndarray,
                    span_m: float, force_N: float, title: str = "Static elasticity",
                    share_A: np.ndarray | None = None) -> Path:
    """Static elasticity of the contact wire (mm/N) against position, the supports marked.

    Parameters
    ----------
    path : Path
        PNG file to write.
    x_m, elasticity_mm_N : np.ndarray
        Positions (m) and the elasticity there (mm/N), shape (n,).
    span_m : float or np.ndarray
        Span length, or every support's position (a line given span by span): a dotted
        line at every support in the plotted range.
    force_N : float
        The upward test force, for the legend (the droppers are tension-only, so the
        elasticity depends on it).
    share_A : np.ndarray, optional
        A line with an overlap: the share of the force on section A's contact wire at each
        position (0..1), drawn on a second axis.

    Returns
    -------
    Path
        The file written.
    """
    x_m = np.asarray(x_m, dtype=float)
    e = np.asarray(elasticity_mm_N, dtype=float)
    fig = _figure(figsize=(10, 4.5), layout="constrained")
    ax = fig.subplots()
    ax.plot(x_m, e, color="tab:blue", linewidth=1.4, label=f"upward point force {force_N:g} N")
    for xs in _span_boundaries(span_m, x_m.min(), x_m.max()):
        ax.axvline(xs, color="k", linestyle=":", linewidth=0.8)
    ax.set_xlim(x_m.min(), x_m.max())
    ax.set_ylim(0.0, float(np.nanmax(e)) * 1.15)
    ax.set_xlabel("position along the line x (m); dotted: supports")
    ax.set_ylabel("elasticity (mm/N)")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    if share_A is not None:
        ax2 = ax.twinx()
        ax2.plot(x_m, np.asarray(share_A, dtype=float), color="tab:orange", linewidth=1.0,
                 linestyle="--", label="share of the force on section A's wire")
        ax2.set_ylim(-0.05, 1.05)
        ax2.set_ylabel("share on A (dashed)")
        ax2.legend(loc="lower left", fontsize=8)
    return save_figure(fig, path)


_BAND_PANELS = (("mean_N", "mean (N)", EN50119_MEAN_MAX_N),
                ("stat_max_N", "statistical max, mean + 3σ (N)", EN50119_STAT_MAX_N),
                ("stat_min_N", "statistical min, mean − 3σ (N)", EN50119_STAT_MIN_N),
                ("std_N", "standard deviation (N)", None),
                ("loss_of_contact_pct", "loss of contact (% of samples)", 0.0),
                ("uplift_support_max_mm", "uplift at the registration arms (mm)",
                 UIC799_UPLIFT_MAX_MM))


def plot_band(path: Path, band: dict, nominal: dict, members: list[dict], title: str) -> Path:
    """A band (:func:`orchestrator.workflows.sweep.band.combine`): each statistic of the
    nominal run (a star) and of every member (dots) against the member's speed, the band
    (min..max) shaded, the EN 50119 / UIC 799 limit dashed, each panel titled with its
    check's verdict (pass, marginal, fail).

    ``nominal`` and ``members`` are summaries as ``summary.json`` holds them (members that
    did not complete are skipped)."""
    verdict = {}
    for c in band.get("checks", []):
        for key, word in (("mean_N", "mean"), ("stat_max_N", "maximum"),
                          ("stat_min_N", "minimum"), ("loss_of_contact_pct", "loss"),
                          ("uplift_support_max_mm", "uplift")):
            if word in c["name"]:
                verdict[key] = c["verdict"]
    ok = [m for m in members if m.get("status") == "completed" and "mean_N" in m]
    fig = _figure(figsize=(12, 7))
    axs = fig.subplots(2, 3, sharex=True)
    for ax, (key, label, limit) in zip(axs.flat, _BAND_PANELS):
        st = band["statistics"].get(key, {})
        if st.get("low") is not None:
            ax.axhspan(st["low"], st["high"], color="tab:blue", alpha=0.12, lw=0,
                       label="band")
        ax.plot([m["speed_kmh"] for m in ok], [m[key] for m in ok], "o", color="tab:blue",
                ms=5, label="members")
        ax.plot([nominal["speed_kmh"]], [nominal[key]], "*", color="black", ms=12,
                label="nominal")
        applies = limit is not None and not (key == "mean_N" and
                                             nominal["speed_kmh"] <= EN50119_MEAN_LIMIT_ABOVE_KMH)
        if applies:
            ax.axhline(limit, **_LIMIT_STYLE, label="limit")
        v = verdict.get(key)
        ax.set_title(label + (f": {v}" if v else ""), fontsize=9,
                     color={"fail": "tab:red", "marginal": "tab:orange"}.get(v, "black"))
        ax.grid(True, alpha=0.3)
    axs[0][0].legend(fontsize=7, loc="best")
    for ax in axs[1]:
        ax.set_xlabel("member speed (km/h)")
    fig.suptitle(f"{title}: band of {band.get('members_in_band', len(ok))} members around "
                 f"{nominal['speed_kmh']:g} km/h, verdict {band.get('verdict')}", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)
