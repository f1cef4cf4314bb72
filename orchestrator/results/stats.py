"""Contact-force statistics, support uplift and the acceptance criteria of a run.

The quantities and limits are those of docs/references/paper.md, section 5.2 (Tables 7-9):
statistics over the evaluation window (3rd to 8th span by default) of the contact force low-pass
filtered at 20 Hz, statistical max/min = mean +- 3 sigma, EN 50119 limits on them and the UIC 799 OR
limit on the uplift at the registration arms.

Conventions used throughout:

- The force is compressive positive (the wire pushes the head down); ``<= 0`` is a loss of
  contact.
- Samples are uniform in time (``t = t0 + k*H``). Position need not be uniform (speed ramp),
  so every statistic is a *time* average: each sample weighs the same. At constant speed in
  the window, which is how the paper's procedure runs, this equals a distance average.
- The standard deviation is the population one (``ddof=0``): the RMS of the force about its
  mean, so a sine of amplitude A over whole periods gives exactly A/sqrt(2). With thousands
  of samples per window the choice is immaterial to the result.
"""

from __future__ import annotations

import math

import numpy as np

from catenary_fe.errors import InputError

__all__ = [
    "FORCE_STAT_KEYS",
    "FORCE_KEYS",
    "UPLIFT_KEY",
    "STAT_KEYS",
    "QUANTITIES",
    "lowpass_zero_phase",
    "contact_statistics",
    "support_uplift",
    "criteria",
    "criteria_passed",
    "uplift_criterion",
    "lateral_criterion",
    "pickup_criterion",
    "worst_of",
    "WORST",
    "result_warnings",
    "samples_warning",
    "MIN_WINDOW_SAMPLES",
    "EN50119_MEAN_MAX_N",
    "EN50119_STAT_MAX_N",
    "EN50119_STAT_MIN_N",
    "UIC799_UPLIFT_MAX_MM",
    "EN50119_MEAN_LIMIT_ABOVE_KMH",
]

# The names of a run's figures, as a summary, sweep.csv and the tables give them; every list
# of statistics elsewhere is made of these.
#: The statistics of the contact force in the window (the filtered force's at the top level
#: of :func:`contact_statistics`, the raw force's under ``"unfiltered"``).
FORCE_STAT_KEYS = ("mean_N", "std_N", "stat_max_N", "stat_min_N", "max_N", "min_N")
#: One pantograph's contact-force figures: those statistics and the loss of contact.
FORCE_KEYS = (*FORCE_STAT_KEYS, "loss_of_contact_pct")
#: The largest uplift at the registration arms in the window (the wire's, one per run).
UPLIFT_KEY = "uplift_support_max_mm"
#: A run's figures: the contact force's and the uplift.
STAT_KEYS = (*FORCE_KEYS, UPLIFT_KEY)
#: Each of :data:`STAT_KEYS` -> (label, unit), for tables and reports.
QUANTITIES = {
    "mean_N": ("mean contact force", "N"),
    "std_N": ("standard deviation", "N"),
    "stat_max_N": ("statistical maximum (mean + 3 sigma)", "N"),
    "stat_min_N": ("statistical minimum (mean - 3 sigma)", "N"),
    "max_N": ("actual maximum", "N"),
    "min_N": ("actual minimum", "N"),
    "loss_of_contact_pct": ("loss of contact", "%"),
    UPLIFT_KEY: ("maximum uplift at the support", "mm"),
}

# Table 7 of docs/references/paper.md (EN 50119, V > 200 km/h; UIC 799 OR). One place, so
# tests and plots agree.
EN50119_MEAN_MAX_N = 200.0
EN50119_STAT_MAX_N = 350.0
EN50119_STAT_MIN_N = 0.0
UIC799_UPLIFT_MAX_MM = 120.0
EN50119_MEAN_LIMIT_ABOVE_KMH = 200.0


def lowpass_zero_phase(y: np.ndarray, fs_hz: float, cutoff_hz: float,
                       order: int = 4) -> np.ndarray:
    """Zero-phase Butterworth low-pass of a uniformly sampled signal.

    The filter runs forward and backward (``sosfiltfilt``), so peaks stay where they are in
    position, which matters when they are compared with the span and dropper geometry. The
    effective order is twice ``order`` and the gain at ``cutoff_hz`` is -6 dB (1/2), not
    -3 dB.

    Parameters
    ----------
    y : np.ndarray
        Signal, 1-D, sampled at ``fs_hz``.
    fs_hz : float
        Sampling frequency in Hz.
    cutoff_hz : float
        Cut-off frequency in Hz. 0 (no filter) or >= the Nyquist frequency ``fs_hz / 2``
        (nothing to remove) return an unchanged copy.
    order : int
        Butterworth order of one pass.

    Returns
    -------
    np.ndarray
        Filtered signal, same shape as ``y``, a new array.

    Raises
    ------
    InputError
        Negative or non-finite frequencies, or a signal too short for the filter's edge
        padding.
    """
    y = np.asarray(y, dtype=float)
    if not (math.isfinite(fs_hz) and fs_hz > 0):
        raise InputError(f"low-pass filter: sampling frequency must be > 0 Hz, got {fs_hz!r}")
    if not (math.isfinite(cutoff_hz) and cutoff_hz >= 0):
        raise InputError(f"low-pass filter: cut-off must be >= 0 Hz (0 = no filter), "
                         f"got {cutoff_hz!r}")
    if order < 1 or order != int(order):
        raise InputError(f"low-pass filter: order must be an integer >= 1, got {order!r}")
    if cutoff_hz == 0 or cutoff_hz >= fs_hz / 2:
        return y.copy()
    # not at the top: the CLI reads the keys above without numba; SciPy's signal module is
    # not used at all (0.5-1 s to import), its butter and sosfiltfilt restated to the bit
    from orchestrator.results.butterworth import butter_sos, sosfiltfilt

    sos = butter_sos(int(order), float(cutoff_hz), float(fs_hz))
    # sosfiltfilt pads each end by up to this many samples (its default, less for an odd
    # order); a shorter signal could not be padded, so say what is wrong.
    padlen = 3 * (2 * len(sos) + 1)
    if y.shape[-1] <= padlen:
        raise InputError(f"low-pass filter: need more than {padlen} samples for a "
                         f"{order}th-order filter, got {y.shape[-1]}")
    if y.ndim == 1:
        return sosfiltfilt(sos, y)
    rows = y.reshape(-1, y.shape[-1])  # each signal along the last axis on its own
    return np.stack([sosfiltfilt(sos, r) for r in rows]).reshape(y.shape)


def _sampling_frequency(t_s: np.ndarray) -> float:
    """Sampling frequency in Hz of a time vector that must be uniform."""
    if t_s.size < 2:
        raise InputError(f"statistics: need at least 2 time samples, got {t_s.size}")
    dt = np.diff(t_s)
    h = (t_s[-1] - t_s[0]) / (t_s.size - 1)
    if not h > 0:
        raise InputError("statistics: time must increase")
    # A relative tolerance, not exact equality: t = t0 + k*H written as text and read back
    # carries rounding in the last digits.
    if np.max(np.abs(dt - h)) > 1e-6 * h:
        k = int(np.argmax(np.abs(dt - h)))
        raise InputError(f"statistics: time samples must be uniform (step {h:g} s); step "
                         f"{k} at t = {t_s[k]:g} s is {dt[k]:g} s")
    return 1.0 / h


def _check_window(window_m: tuple[float, float]) -> tuple[float, float]:
    x0, x1 = (float(v) for v in window_m)
    if not (math.isfinite(x0) and math.isfinite(x1) and x0 < x1):
        raise InputError(f"evaluation window must be (start, end) with start < end in m, "
                         f"got {tuple(window_m)!r}")
    return x0, x1


def _moments(f: np.ndarray, f_raw: np.ndarray) -> dict:
    """Statistics of one force signal in the window; loss of contact from the raw one."""
    mean = float(np.mean(f))
    std = float(np.std(f))  # ddof=0: see the module docstring
    return {
        "mean_N": mean,
        "std_N": std,
        "stat_max_N": mean + 3.0 * std,
        "stat_min_N": mean - 3.0 * std,
        "max_N": float(np.max(f)),
        "min_N": float(np.min(f)),
        # From the unfiltered force in both records: a filter smears a short lift-off
        # into neighbouring samples and can hide it entirely.
        "loss_of_contact_pct": 100.0 * float(np.count_nonzero(f_raw <= 0.0)) / f_raw.size,
        "n_samples": int(f.size),
    }


def contact_statistics(t_s: np.ndarray, x_m: np.ndarray, force_N: np.ndarray,
                       window_m: tuple[float, float], lowpass_hz: float) -> dict:
    """Contact-force statistics over the samples whose position lies in the window.

    The low-pass filter runs over the WHOLE signal before the window is cut out: filtering
    only the window would add the filter's start-up and end transients inside it. The window
    is the closed interval ``[start, end]``.

    Parameters
    ----------
    t_s : np.ndarray
        Time in s, uniform (checked).
    x_m : np.ndarray
        Pantograph position in m at each sample (may be non-uniform, e.g. a speed ramp).
    force_N : np.ndarray
        Contact force in N, compressive positive.
    window_m : tuple[float, float]
        Evaluation window (start, end) in m, e.g. the 3rd to 8th span ``(100.0, 400.0)``.
    lowpass_hz : float
        Cut-off of the zero-phase low-pass in Hz (20 Hz for EN 50317/50318; 0 = none).

    Returns
    -------
    dict
        ``mean_N, std_N, stat_max_N`` (mean + 3 std), ``stat_min_N`` (mean - 3 std),
        ``max_N, min_N`` of the filtered force; ``loss_of_contact_pct``: share in % of window
        samples whose UNFILTERED force is <= 0; ``n_samples``; ``"unfiltered"``: the same
        keys for the raw force; and for the record ``lowpass_hz``, ``window_m``,
        ``sampling_hz``.

    Raises
    ------
    InputError
        Mismatched or non-finite inputs, non-uniform time, or a window with no sample.
    """
    t_s, x_m, force_N = (np.asarray(a, dtype=float) for a in (t_s, x_m, force_N))
    if not (t_s.ndim == 1 and t_s.shape == x_m.shape == force_N.shape):
        raise InputError(f"statistics: t_s, x_m and force_N must be 1-D of equal length, got "
                         f"shapes {t_s.shape}, {x_m.shape}, {force_N.shape}")
    for name, a in (("t_s", t_s), ("x_m", x_m), ("force_N", force_N)):
        if not np.all(np.isfinite(a)):
            k = int(np.argmin(np.isfinite(a)))
            raise InputError(f"statistics: {name} is not finite at sample {k} "
                             f"(t = {t_s[k]:g} s)")
    x0, x1 = _check_window(window_m)
    fs = _sampling_frequency(t_s)
    in_win = (x_m >= x0) & (x_m <= x1)
    if not np.any(in_win):
        raise InputError(f"statistics: no sample in the evaluation window {x0:g}-{x1:g} m; "
                         f"the pantograph covered {x_m.min():g}-{x_m.max():g} m")
    filtered = lowpass_zero_phase(force_N, fs, lowpass_hz)
    raw_w = force_N[in_win]
    out = _moments(filtered[in_win], raw_w)
    out["unfiltered"] = _moments(raw_w, raw_w)
    out["lowpass_hz"] = float(lowpass_hz)
    out["window_m"] = [x0, x1]
    out["sampling_hz"] = fs
    return out


def support_uplift(t_s: np.ndarray, x_m: np.ndarray, uplift_m: np.ndarray,
                   support_x_m: np.ndarray, window_m: tuple[float, float]) -> dict:
    """Largest uplift of each registration arm (support) the pantograph passes in the window.

    Which supports: those with position in the closed window ``[start, end]`` (the UIC 799
    check is on the registration arms passed within the evaluated stretch).

    Which samples: every sample from the moment the pantograph reaches the window start to
    the end of the record. This leaves out the presag, raising and settling phases and the
    approach (the pantograph stands before the window then, so nothing there is the passage
    of a window support), but keeps the samples after the pantograph leaves the window: an
    arm's uplift peaks as the pantograph passes under it or just after, so cutting at the
    window end would clip the peak of the last arm. In the paper's procedure the run ends as
    the pantograph leaves the window, so the tail is short.

    Parameters
    ----------
    t_s : np.ndarray
        Time in s, shape (n_t,).
    x_m : np.ndarray
        Pantograph position in m, shape (n_t,).
    uplift_m : np.ndarray
        Vertical displacement of the contact wire at each support relative to its static
        position, upward positive, in m; shape (n_t, n_supports).
    support_x_m : np.ndarray
        Position of each support in m, shape (n_supports,).
    window_m : tuple[float, float]
        Evaluation window (start, end) in m.

    Returns
    -------
    dict
        ``uplift_support_max_mm``: the largest of the per-support maxima in mm;
        ``per_support``: for each support in the window, ``{"x_m", "max_uplift_mm",
        "t_at_max_s", "pantograph_x_at_max_m"}``; ``window_m``.

    Raises
    ------
    InputError
        Mismatched shapes, no support in the window, or the pantograph never reaching it.
    """
    t_s, x_m = np.asarray(t_s, dtype=float), np.asarray(x_m, dtype=float)
    uplift_m = np.asarray(uplift_m, dtype=float)
    support_x_m = np.atleast_1d(np.asarray(support_x_m, dtype=float))
    if not (t_s.ndim == 1 and t_s.shape == x_m.shape and uplift_m.ndim == 2
            and uplift_m.shape == (t_s.size, support_x_m.size)):
        raise InputError(f"support uplift: need t_s, x_m of shape (n_t,), uplift_m of shape "
                         f"(n_t, n_supports), support_x_m of shape (n_supports,); got "
                         f"{t_s.shape}, {x_m.shape}, {uplift_m.shape}, {support_x_m.shape}")
    x0, x1 = _check_window(window_m)
    sup = np.flatnonzero((support_x_m >= x0) & (support_x_m <= x1))
    if sup.size == 0:
        raise InputError(f"support uplift: no support in the evaluation window {x0:g}-{x1:g} "
                         f"m; supports at {support_x_m.min():g}-{support_x_m.max():g} m")
    reached = np.flatnonzero(x_m >= x0)
    if reached.size == 0:
        raise InputError(f"support uplift: the pantograph never reaches the evaluation window "
                         f"start {x0:g} m (it goes to {x_m.max():g} m)")
    k0 = int(reached[0])
    seg = uplift_m[k0:, sup]
    # argmax, not nanargmax: a NaN in a broken run then shows up as NaN and fails UIC 799.
    kmax = k0 + np.argmax(seg, axis=0)
    per = [{"x_m": float(support_x_m[j]),
            "max_uplift_mm": 1e3 * float(uplift_m[k, j]),
            "t_at_max_s": float(t_s[k]),
            "pantograph_x_at_max_m": float(x_m[k])}
           for j, k in zip(sup, kmax)]
    return {"uplift_support_max_mm": float(np.max([p["max_uplift_mm"] for p in per])),
            "per_support": per,
            "window_m": [x0, x1]}


def _record(name: str, standard: str, value: float, limit: float, unit: str,
            passed: bool | None, note: str) -> dict:
    return {"name": name, "standard": standard, "value": float(value), "limit": float(limit),
            "unit": unit, "passed": passed, "note": note}


def criteria(stats: dict, uplift_max_mm: float | None, speed_kmh: float) -> list[dict]:
    """The acceptance criteria of Table 7 (docs/references/paper.md, section 5.2) applied to
    one run.

    Taken on the filtered statistics (the top level of :func:`contact_statistics`), as
    EN 50317/50318 assess the force low-passed at 20 Hz. Limits are strict: a value equal to
    its limit fails, and so does a NaN.

    For V <= 200 km/h the statistical max < 350 N and statistical min > 0 N still apply, as
    does the UIC 799 uplift limit; the mean < 200 N limit is stated for V > 200 km/h only,
    so it is reported with ``passed = None`` (not assessed) and a note rather than dropped,
    so the table shows what was not checked. :func:`criteria_passed` ignores such records.

    A check that cannot be judged does not pass: a mean that is not a finite positive
    force (the pantograph cannot pull the wire down) fails the mean check at every speed.
    When ``stats`` holds ``loss_of_contact_pct`` (as :func:`contact_statistics` gives),
    loss of contact is a fifth criterion: the share of window samples whose unfiltered force
    is <= 0 must be 0, the state EN 50119's statistical minimum > 0 aims at.

    Parameters
    ----------
    stats : dict
        Statistics from :func:`contact_statistics` (``mean_N``, ``stat_max_N``,
        ``stat_min_N`` in N).
    uplift_max_mm : float or None
        Largest uplift at the registration arms in the window, in mm. None leaves the
        uplift record out: with several pantographs the uplift is the wire's, judged once
        for the run (:func:`uplift_criterion`), not once per pantograph.
    speed_kmh : float
        Running speed in km/h.

    Returns
    -------
    list[dict]
        One record per criterion: ``name, standard, value, limit, unit, passed`` (True,
        False, or None when not applicable) and ``note``.
    """
    if not (math.isfinite(speed_kmh) and speed_kmh > 0):
        raise InputError(f"criteria: speed must be > 0 km/h, got {speed_kmh!r}")
    high = speed_kmh > EN50119_MEAN_LIMIT_ABOVE_KMH
    mean, smax, smin = stats["mean_N"], stats["stat_max_N"], stats["stat_min_N"]
    judgeable = bool(math.isfinite(mean) and mean > 0.0)
    if not judgeable:
        mean_passed, mean_note = False, ("mean is not a finite positive force: the run "
                                         "cannot be judged")
    elif high:
        mean_passed, mean_note = bool(mean < EN50119_MEAN_MAX_N), "0 < mean < 200 N"
    else:
        mean_passed, mean_note = None, (f"limit stated for V > 200 km/h only; not assessed "
                                        f"at {speed_kmh:g} km/h")
    # `bool(x < lim)` is False for NaN, so a broken run cannot pass.
    out = [
        _record("mean contact force", "EN 50119", mean, EN50119_MEAN_MAX_N, "N",
                mean_passed, mean_note),
        _record("statistical maximum (mean + 3 sigma)", "EN 50119", smax, EN50119_STAT_MAX_N,
                "N", bool(smax < EN50119_STAT_MAX_N), "mean + 3 sigma < 350 N"),
        _record("statistical minimum (mean - 3 sigma)", "EN 50119", smin, EN50119_STAT_MIN_N,
                "N", bool(smin > EN50119_STAT_MIN_N), "mean - 3 sigma > 0 N"),
    ]
    if uplift_max_mm is not None:
        out.append(uplift_criterion(uplift_max_mm))
    if "loss_of_contact_pct" in stats:
        loss = stats["loss_of_contact_pct"]
        out.append(_record("loss of contact", "EN 50119 (contact kept)", loss, 0.0, "%",
                           bool(loss == 0.0), "share of window samples with the unfiltered "
                           "force <= 0 must be 0"))
    return out


def uplift_criterion(uplift_max_mm: float) -> dict:
    """The UIC 799 OR check on the largest uplift at the registration arms (mm)."""
    return _record("uplift at the registration arm", "UIC 799 OR", uplift_max_mm,
                   UIC799_UPLIFT_MAX_MM, "mm", bool(uplift_max_mm < UIC799_UPLIFT_MAX_MM),
                   "largest uplift of the supports in the window < 120 mm")


def pickup_criterion(pickup: dict) -> dict:
    """The overlap's hard-spot check as a criterion: each contact wire met only inside its
    design zone (catenary_fe.overlap.pickup_check, from ``pickup``); the value is the
    largest distance (m) a wire was met beyond its zone edge, the limit 0."""
    beyond = max((w["beyond_m"] for w in pickup["wires"]), default=0.0)
    return {"name": "overlap: each contact wire met within its design zone",
            "standard": "overlap design (catenary.overlap.pickup_height_m)",
            "value": float(beyond), "limit": 0.0, "unit": "m",
            "passed": bool(pickup["passed"]),
            "note": f"wire met no higher than {pickup['height_m']:g} m above the running "
                    "height (no hard spot)"}


def lateral_criterion(lateral_max_m: float, half_width_m: float) -> dict:
    """The contact point stays on the collector strip: largest |lateral position| in the
    window below the strip's half width (m). No note."""
    return {"name": "lateral contact position on the collector strip",
            "standard": "collector geometry", "value": lateral_max_m, "limit": half_width_m,
            "unit": "m", "passed": bool(lateral_max_m < half_width_m)}


# statistic -> which end is the worse one, for the run's "worst" over several pantographs:
# the limits bound the mean (EN 50119: < 200 N), std, maxima, loss of contact and lateral
# position from above and the minima from below.
WORST = {k: min if k in ("stat_min_N", "min_N") else max
         for k in (*FORCE_KEYS, "lateral_max_m")}


def worst_of(figures: dict[str, dict]) -> dict[str, dict]:
    """The worst value of each :data:`WORST` statistic over several pantographs' figures
    (``{name: {statistic: value}}``) and whose it is: ``{statistic: {"value", "pantograph"}}``.
    A value that is not finite is the worst (it cannot pass), so it is never hidden behind a
    finite one. Statistics no pantograph has are left out."""
    out: dict[str, dict] = {}
    for key, pick in WORST.items():
        have = [(float(f[key]), name) for name, f in figures.items() if key in f]
        if not have:
            continue
        bad = [h for h in have if not math.isfinite(h[0])]
        value, name = bad[0] if bad else pick(have, key=lambda h: h[0])
        out[key] = {"value": value, "pantograph": name}
    return out


def criteria_passed(records: list[dict]) -> bool:
    """True when every criterion that applies passed (``passed is None`` = not applicable)."""
    return all(r["passed"] for r in records if r["passed"] is not None)


# Fewer samples than this in the window: the std's own sampling error, 1/sqrt(2n) of it for
# n independent samples, exceeds 3 % (n = 1/(2*0.03^2) = 556), before any model error.
MIN_WINDOW_SAMPLES = 556


def result_warnings(*, speed_m_s: float, contact_wave_speed_m_s: float, lowpass_hz: float,
                    sampling_hz: float, n_samples: int | None) -> list[str]:
    """Reasons to doubt a run's statistics although it is valid (one sentence each).

    Parameters
    ----------
    speed_m_s : float
        Running speed.
    contact_wave_speed_m_s : float
        Wave speed of the contact wire alone, sqrt(T/rho) (m/s): at or above it the wire
        cannot carry waves ahead of the pantograph and the response is no longer a
        stationary passage (EN 50119 designs for at most 70 % of it).
    lowpass_hz, sampling_hz : float
        The statistics' low-pass cut-off and the sampling frequency 1/H. Past half the
        Nyquist frequency the Butterworth's transition band is folded by the sampling; at
        or past Nyquist no filter is applied at all.
    n_samples : int or None
        Samples in the evaluation window (see :data:`MIN_WINDOW_SAMPLES`); None: not
        checked here (several pantographs: one :func:`samples_warning` each).
    """
    out = []
    if speed_m_s >= contact_wave_speed_m_s:
        out.append(f"speed {speed_m_s * 3.6:.1f} km/h is at or above the contact wire's wave "
                   f"speed {contact_wave_speed_m_s * 3.6:.1f} km/h (sqrt(T/rho)): the wire "
                   f"cannot carry waves ahead of the pantograph, results are doubtful")
    nyquist = 0.5 * sampling_hz
    if lowpass_hz >= nyquist:
        out.append(f"low-pass cut-off {lowpass_hz:g} Hz is at or above the Nyquist frequency "
                   f"{nyquist:g} Hz of the {1 / sampling_hz:g} s macro step: the statistics "
                   f"are of the unfiltered force")
    elif lowpass_hz > 0.5 * nyquist:
        out.append(f"low-pass cut-off {lowpass_hz:g} Hz is near the Nyquist frequency "
                   f"{nyquist:g} Hz of the {1 / sampling_hz:g} s macro step: the filter's "
                   f"transition band is distorted; use a smaller macro step")
    few = samples_warning(n_samples) if n_samples is not None else None
    if few:
        out.append(few)
    return out


def samples_warning(n_samples: int) -> str | None:
    """The sentence for too few samples in the evaluation window, or None."""
    if n_samples < MIN_WINDOW_SAMPLES:
        return (f"only {n_samples} samples in the evaluation window (under "
                f"{MIN_WINDOW_SAMPLES}, where the std's sampling error alone exceeds 3 %): "
                f"use a smaller macro step or a longer window")
    return None
