"""What the fitted model leaves: the noise floor estimated from the data, the residual above
it (*unexplained*), and its signature: where along the line, at what frequency or
wavelength, how it grows with speed, in one plain sentence.

**Noise floor.** A sensor's noise is broadband: flat in the record's band, then shaped by
its low-pass. Model errors concentrate at the harmonics of the passing spans and droppers,
lines in the spectrum. So the noise's spectral level is read in the top half of the band
(0.5 to 0.95 of ``lowpass_hz``, or of the Nyquist frequency without one) as the median,
over the bins of every run pooled, of the residual's Welch PSD divided by the low-pass's
power response (``lowpass_zero_phase`` as the comparison models it, Butterworth order 4
forward and backward: ``G(f) = 1 / (1 + (f/fc)^8)^2``) and by the median of a chi-square
estimate; the median passes over the few bins a line takes. The noise's variance is that
level times the integral of ``G`` over 0 to Nyquist. The same noise is also read in time:
the residual high-passed at half the band, its robust spread (1.4826 x the median absolute
deviation) over the root of the share of the noise's power the high-pass keeps, which
passes over a defect at one place. Each is an upper bound; the lower is the floor. A
systematic error spread flat over the top of the band, at every place, counts as noise, so
the floor is an upper bound and the unexplained part a lower bound.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import welch
from scipy.stats import chi2

from orchestrator.workflows.calibration.measured import MeasuredRun
from orchestrator.workflows.calibration.residual import Aligned

FILTER_ORDER = 4  # the measurement's low-pass as calibrate models it (one pass)
AT_FLOOR = 1.2  # a residual within this factor of the floor is "at the noise floor"


def _power_response(f: np.ndarray, cutoff_hz: float) -> np.ndarray:
    if cutoff_hz <= 0:
        return np.ones_like(f)
    return 1.0 / (1.0 + (f / cutoff_hz) ** (2 * FILTER_ORDER)) ** 2


def _levels(run: MeasuredRun, r: np.ndarray) -> np.ndarray:
    """The residual's Welch PSD over the top half of the band, divided by the low-pass's
    power response and by the median of its chi-square estimate: each bin an estimate of
    the noise's flat spectral level (N^2/Hz)."""
    fs = run.sampling_hz
    n = len(r)
    if n < 64:
        return np.array([])
    nper = max(32, n // 2)
    f, P = welch(r - np.mean(r), fs=fs, nperseg=nper)
    lp = run.lowpass_hz if 0 < run.lowpass_hz < fs / 2 else 0.0
    band = lp if lp else fs / 2
    sel = (f >= 0.5 * band) & (f <= 0.95 * band) & (f > 0)
    k = max(1, 2 * (n - nper) // nper + 1)  # Welch segments (50 % overlap)
    return P[sel] / _power_response(f[sel], lp) / (chi2.ppf(0.5, 2 * k) / (2 * k))


def _rms_of_level(run: MeasuredRun, level: float) -> float:
    fs = run.sampling_hz
    lp = run.lowpass_hz if 0 < run.lowpass_hz < fs / 2 else 0.0
    ff = np.linspace(0.0, fs / 2, 4001)
    return math.sqrt(max(level * float(np.trapezoid(_power_response(ff, lp), ff)), 0.0))


def _mad_floor(run: MeasuredRun, r: np.ndarray) -> float:
    """The noise RMS from the residual high-passed at half the band: its robust spread
    (1.4826 x the median absolute deviation, the ends trimmed of the filter's transients)
    over the root of the share of the noise's power that the high-pass keeps."""
    from scipy.signal import butter, sosfiltfilt

    fs = run.sampling_hz
    n = len(r)
    lp = run.lowpass_hz if 0 < run.lowpass_hz < fs / 2 else 0.0
    fh = 0.5 * (lp if lp else fs / 2)
    if n < 64 or fh >= 0.49 * fs:
        return float(np.std(r))
    h = sosfiltfilt(butter(FILTER_ORDER, fh, btype="highpass", fs=fs, output="sos"),
                    r - np.mean(r))
    trim = max(n // 10, int(fs / fh))
    h = h[trim:n - trim] if n > 4 * trim else h
    spread = 1.4826 * float(np.median(np.abs(h - np.median(h))))
    ff = np.linspace(1e-6, fs / 2, 20001)
    G = _power_response(ff, lp)
    Hhp = ((ff / fh) ** (2 * FILTER_ORDER) / (1 + (ff / fh) ** (2 * FILTER_ORDER))) ** 2
    return spread / math.sqrt(float(np.trapezoid(G * Hhp, ff) / np.trapezoid(G, ff)))


def noise_floor(pairs: list[tuple[MeasuredRun, np.ndarray]]) -> tuple[float, list[float]]:
    """(pooled noise RMS, each run's) of the residuals ``(run, r)`` (N): the median of the
    spectral levels of every run's top half of the band, pooled (the sensor's noise is
    taken as the same in every run), then integrated over each run's band; or, if lower,
    the same from the residual high-passed at half the band (:func:`_mad_floor`). A run too
    short for a spectrum gives its residual's std."""
    levels = [_levels(run, r) for run, r in pairs]
    pooled = np.concatenate(levels) if levels else np.array([])
    if len(pooled) < 3:
        per = [float(np.std(r)) for _, r in pairs]
    else:
        med = float(np.median(pooled))
        per = [_rms_of_level(run, med) if len(lv) or len(r) >= 64 else float(np.std(r))
               for (run, r), lv in zip(pairs, levels)]
    # the same noise read in time: robust to a defect at one place, where the spectrum's
    # median is robust to a line; each is an upper bound, so the lower is taken
    mad = [_mad_floor(run, r) for run, r in pairs]
    n = [len(r) for _, r in pairs]

    def pooled_rms(q):
        return math.sqrt(sum(k * x ** 2 for k, x in zip(n, q)) / max(sum(n), 1))

    return (pooled_rms(per), per) if pooled_rms(per) <= pooled_rms(mad) else \
        (pooled_rms(mad), mad)


def _peak(run: MeasuredRun, r: np.ndarray) -> tuple[float, float] | None:
    """(Hz, share of the residual's power within a bin either side) of the PSD maximum."""
    fs = run.sampling_hz
    n = len(r)
    if n < 16:
        return None
    f, P = welch(r - np.mean(r), fs=fs, nperseg=min(n, int(4 * fs)))
    band = run.lowpass_hz if 0 < run.lowpass_hz < fs / 2 else fs / 2
    sel = np.flatnonzero((f > 0.3) & (f < band))
    if not len(sel):
        return None
    i = sel[int(np.argmax(P[sel]))]
    return float(f[i]), float(P[max(i - 1, 0):i + 2].sum() / max(P[sel].sum(), 1e-30))


def unexplained(runs: list[MeasuredRun], aligned: list[Aligned], span_m: float,
                others: list[list[np.ndarray]] = ()) -> dict:
    """The noise floor, the unexplained RMS and its signature, with a sentence.

    ``others``: residuals (one array per run) of other models fitted to the same data (the
    candidates tried). Each residual is noise plus some model error, so each floor is an
    upper bound of the noise: the lowest is taken."""
    r_all = np.concatenate([a.residual_N for a in aligned])
    rms = float(np.sqrt(np.mean(r_all ** 2)))
    floor, floors = noise_floor([(run, a.residual_N) for run, a in zip(runs, aligned)])
    for res in others:
        f2, per2 = noise_floor(list(zip(runs, res)))
        if f2 < floor:
            floor, floors = f2, per2
    left = math.sqrt(max(rms ** 2 - floor ** 2, 0.0))
    # where: the residual energy above the noise per span (all runs together)
    idx = np.floor(np.concatenate([a.x_m for a in aligned]) / span_m).astype(int)
    spans = []
    for k in np.unique(idx):
        m = idx == k
        spans.append({"span": int(k) + 1, "from_m": float(k * span_m),
                      "to_m": float((k + 1) * span_m), "rows": int(m.sum()),
                      "rms_N": float(np.sqrt(np.mean(r_all[m] ** 2)))})
    excess = np.array([max(s["rms_N"] ** 2 - floor ** 2, 0.0) * s["rows"] for s in spans])
    share = excess / excess.sum() if excess.sum() > 0 else np.zeros(len(spans))
    full = [s for s in spans if s["rows"] >= 0.5 * max(q["rows"] for q in spans)]
    top = int(np.argmax(share)) if len(spans) else 0
    if len(full) >= 3 and share[top] > 2.0 / len(full):
        s = spans[top]
        where = (f"concentrated in span {s['span']} ({s['from_m']:g}-{s['to_m']:g} m, "
                 f"{100 * share[top]:.0f} % of the excess)")
    else:
        where = "spread over all spans"
    # at what frequency, and is it one wavelength at every speed
    peaks = []
    for run, a in zip(runs, aligned):
        p = _peak(run, a.residual_N)
        if p is not None:
            peaks.append({"speed_kmh": run.speed_kmh, "frequency_hz": p[0],
                          "wavelength_m": run.speed_m_s / p[0], "power_share": p[1]})
    if not peaks:
        at = "has no spectral peak"
    elif len({p["speed_kmh"] for p in peaks}) >= 2:
        lam = [p["wavelength_m"] for p in peaks]
        fr = [p["frequency_hz"] for p in peaks]
        if max(lam) / min(lam) < 1.1 and max(fr) / min(fr) > 1.1:
            at = (f"peaks at one wavelength, {np.mean(lam):.1f} m, at every speed ("
                  + ", ".join(f"{p['frequency_hz']:.2f} Hz at {p['speed_kmh']:g} km/h"
                              for p in peaks) + ")")
        elif max(fr) / min(fr) < 1.1:
            at = f"peaks at {np.mean(fr):.2f} Hz at every speed"
        else:
            at = "peaks at " + ", ".join(f"{p['frequency_hz']:.2f} Hz at "
                                         f"{p['speed_kmh']:g} km/h" for p in peaks)
    else:
        p = peaks[0]
        at = (f"peaks at {p['frequency_hz']:.2f} Hz (a wavelength of "
              f"{p['wavelength_m']:.1f} m at {p['speed_kmh']:g} km/h)")
    # how it grows with speed: the per-run unexplained RMS against speed, as a power law
    per_run = []
    for run, a, q in zip(runs, aligned, floors):
        rr = float(np.sqrt(np.mean(a.residual_N ** 2)))
        per_run.append({"file": run.label, "speed_kmh": run.speed_kmh, "rms_N": rr,
                        "noise_floor_N": q,
                        "unexplained_rms_N": math.sqrt(max(rr ** 2 - q ** 2, 0.0))})
    v = np.array([p["speed_kmh"] for p in per_run])
    u = np.array([p["unexplained_rms_N"] for p in per_run])
    exponent = None
    if len(np.unique(v)) >= 2 and np.all(u > 0):
        exponent = float(np.polyfit(np.log(v), np.log(u), 1)[0])
        growth = ("grows with speed" if exponent > 0.5 else "falls with speed"
                  if exponent < -0.5 else "is about the same at every speed") + \
            f" (RMS ~ v^{exponent:.1f})"
    else:
        growth = "cannot be traced against speed (one speed)"
    if rms <= AT_FLOOR * floor:
        sentence = (f"The residual, {rms:.1f} N RMS, is at the {floor:.1f} N noise floor "
                    "estimated from the data: nothing is left unexplained.")
    else:
        sentence = (f"{left:.1f} N RMS above a {floor:.1f} N noise floor is not explained by "
                    f"any effect tried; it is {where}, {at} and {growth}.")
    return {"noise_floor_N": floor, "unexplained_rms_N": left, "rms_N": rms,
            "sentence": sentence,
            "signature": {"where": where, "spans": spans, "frequency": at, "peaks": peaks,
                          "speed": growth, "speed_exponent": exponent, "per_run": per_run}}


__all__ = ["unexplained", "noise_floor", "AT_FLOOR"]
