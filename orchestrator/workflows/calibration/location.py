"""Where along the line the residual sits, and whether it is the line's.

A line defect (a dropper off its length, a support off its height) puts its residual at the
same *position* at every speed; a pantograph effect follows time and frequency, so at
another speed its residual falls elsewhere along the line. :func:`locate` uses that:

- the residual's RMS per span, per dropper bay (between two neighbouring droppers or a
  dropper and a support) and around each support (half a bay either side), over all runs;
- ``position_coherence``: how well the runs' residual profiles along the line agree, the
  mean pairwise correlation of each run's residual smoothed over ``smooth_m`` and resampled
  on a common grid (1: the same pattern at every speed, the line's; about 0: not locked to
  the position);
- ``envelope_coherence``: the same correlation of the runs' RMS per dropper bay. A local
  defect (a missing dropper) excites the pantograph, whose ringing trails it by a distance
  that grows with the speed: the signed profiles then disagree (their coherence can be
  negative) while the residual's *energy* still sits in the same bays at every speed;
- located candidates: where the position-locked part (the mean of the runs' profiles)
  peaks, the dropper nearest to it and, when the peak lies within half a bay of a support,
  that support; and, when the envelopes agree, the bay where the runs' common RMS is
  largest: the droppers or supports at its two ends and at the end of the bay before it
  (the response trails the defect in the direction of travel). The fit then tries each
  (``orchestrator.coupling.effects.located_specs``).
"""

from __future__ import annotations

import numpy as np

from orchestrator.coupling.effects import dropper_lengths_specs, profile_specs

MIN_COHERENCE = 0.5  # below it the residual is not locked to the position: no candidates
MIN_CONCENTRATION = 1.5  # peak bay RMS over the stretch's RMS (of the mean profile)


def _profile(x: np.ndarray, r: np.ndarray, grid: np.ndarray, smooth_m: float) -> np.ndarray:
    """The residual along the line, averaged over ``smooth_m`` bins, on ``grid``."""
    order = np.argsort(x)
    x, r = x[order], r[order]
    edges = np.append(grid - 0.5 * smooth_m, grid[-1] + 0.5 * smooth_m)
    idx = np.clip(np.searchsorted(edges, x) - 1, 0, len(grid) - 1)
    s = np.bincount(idx, weights=r, minlength=len(grid))
    n = np.bincount(idx, minlength=len(grid))
    out = np.full(len(grid), np.nan)
    out[n > 0] = s[n > 0] / n[n > 0]
    return out


def bays(span_m: float, dropper_x_m, n_spans: int) -> np.ndarray:
    """Edges of the dropper bays along the line (supports and droppers, sorted, m)."""
    per = np.concatenate([[0.0], np.asarray(dropper_x_m, float)])
    return np.append(np.concatenate([k * span_m + per for k in range(n_spans)]),
                     n_spans * span_m)


def line_bays(line) -> np.ndarray:
    """:func:`bays` of a line given span by span (a :class:`catenary_fe.line.Line`): its own
    support positions and each span's droppers."""
    x = line.support_x_m
    return np.append(np.concatenate([x[k] + np.concatenate([[0.0], line.dropper_x_m[k]])
                                     for k in range(line.n_spans)]), x[-1])


def _mean_correlation(profiles: np.ndarray) -> float:
    """Mean pairwise correlation of the rows of ``profiles`` (each with its mean removed)."""
    p = profiles - np.mean(profiles, axis=1, keepdims=True)
    cs = []
    for i in range(len(p)):
        for j in range(i + 1, len(p)):
            den = float(np.linalg.norm(p[i]) * np.linalg.norm(p[j]))
            cs.append(float(p[i] @ p[j]) / den if den > 0 else 0.0)
    return float(np.mean(cs))


def _bay_rms(x: np.ndarray, r: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """RMS of ``r`` in each bay between ``edges`` (NaN where no row falls)."""
    idx = np.searchsorted(edges, x, side="right") - 1
    ok = (idx >= 0) & (idx < len(edges) - 1)
    s = np.bincount(idx[ok], weights=r[ok] ** 2, minlength=len(edges) - 1)
    n = np.bincount(idx[ok], minlength=len(edges) - 1)
    out = np.full(len(edges) - 1, np.nan)
    out[n > 0] = np.sqrt(s[n > 0] / n[n > 0])
    return out


def locate(runs: list[tuple[float, np.ndarray, np.ndarray]], span_m: float, dropper_x_m,
           n_spans: int, smooth_m: float = 1.0, line=None) -> dict:
    """Where the residual concentrates and the located candidates it proposes.

    ``runs``: (speed_kmh, positions m, residual N) of each time-series run. ``line`` (a
    :class:`catenary_fe.line.Line`, for a line given span by span) gives the real support
    and dropper positions instead of ``n_spans`` spans of ``span_m``."""
    dropper_x_m = np.asarray(dropper_x_m, float)
    x_all = np.concatenate([x for _, x, _ in runs])
    r_all = np.concatenate([r for _, _, r in runs])
    x_lo, x_hi = float(np.min(x_all)), float(np.max(x_all))
    grid = np.arange(x_lo + 0.5 * smooth_m, x_hi, smooth_m)
    profs = np.array([_profile(x, r, grid, smooth_m) for _, x, r in runs])
    ok = np.all(np.isfinite(profs), axis=0)
    coh = None
    if len(runs) >= 2 and ok.sum() > 3:
        coh = _mean_correlation(profs[:, ok])
    mean_prof = np.nanmean(profs, axis=0) if len(runs) else np.zeros(len(grid))
    mean_prof = np.where(np.isfinite(mean_prof), mean_prof, 0.0)

    if line is None:
        edges = bays(span_m, dropper_x_m, n_spans)
        x_sup = np.arange(n_spans + 1) * span_m
        x_drop = np.concatenate([j * span_m + dropper_x_m for j in range(n_spans)])
    else:
        edges = line_bays(line)
        x_sup = line.support_x_m
        x_drop = np.concatenate([x_sup[j] + np.asarray(line.dropper_x_m[j])
                                 for j in range(line.n_spans)])
    env = np.array([_bay_rms(x, r, edges) for _, x, r in runs])
    env_ok = np.all(np.isfinite(env), axis=0)
    env_coh = _mean_correlation(env[:, env_ok]) if len(runs) >= 2 and env_ok.sum() > 3 \
        else None
    common = np.where(env_ok, np.sqrt(np.mean(np.where(env_ok, env, 0.0) ** 2, axis=0)), 0.0)
    rms_all = float(np.sqrt(np.mean(r_all ** 2))) if len(r_all) else 0.0
    env_conc = float(np.max(common)) / rms_all if rms_all > 0 and len(common) else 0.0

    def rms_between(a: float, b: float, x=x_all, r=r_all) -> float | None:
        m = (x >= a) & (x < b)
        return float(np.sqrt(np.mean(r[m] ** 2))) if m.any() else None

    per_span = [{"span": k + 1, "from_m": float(a), "to_m": float(b),
                 "rms_N": rms_between(a, b)}
                for k, (a, b) in enumerate(zip(x_sup[:-1], x_sup[1:]))]
    per_bay = [{"from_m": float(a), "to_m": float(b), "rms_N": rms_between(a, b),
                "locked_rms_N": rms_between(a, b, grid, mean_prof)}
               for a, b in zip(edges[:-1], edges[1:])]
    per_span = [s for s in per_span if s["rms_N"] is not None]
    per_bay = [b for b in per_bay if b["rms_N"] is not None]
    gaps = np.diff(edges)
    per_support = []
    for k, xs in enumerate(x_sup):
        i = int(np.searchsorted(edges, xs))
        half = 0.5 * float(min(gaps[max(i - 1, 0)], gaps[min(i, len(gaps) - 1)]))
        v = rms_between(xs - half, xs + half)
        if v is not None:
            per_support.append({"support": k + 1, "x_m": float(xs), "rms_N": v})

    # the position-locked part's peak, and what sits there
    candidates: list[tuple[str, float]] = []
    locked_rms = float(np.sqrt(np.mean(mean_prof ** 2))) if len(mean_prof) else 0.0
    k = int(np.argmax(np.abs(mean_prof))) if len(mean_prof) else 0
    x_peak = float(grid[k]) if len(grid) else None
    bay_locked = [b["locked_rms_N"] or 0.0 for b in per_bay]
    concentration = (max(bay_locked) / locked_rms) if locked_rms > 0 and bay_locked else 0.0
    if x_peak is not None and (coh is None or coh >= MIN_COHERENCE) \
            and concentration >= MIN_CONCENTRATION:
        jd = int(np.argmin(np.abs(x_drop - x_peak)))
        candidates.append(("dropper", float(x_drop[jd])))
        js = int(np.argmin(np.abs(x_sup - x_peak)))
        i = int(np.searchsorted(edges, x_sup[js]))
        half = 0.5 * float(min(gaps[max(i - 1, 0)], gaps[min(i, len(gaps) - 1)]))
        if abs(x_sup[js] - x_peak) <= half:
            candidates.append(("support", float(x_sup[js])))
    env_bay = None
    if env_coh is not None and env_coh >= MIN_COHERENCE and env_conc >= MIN_CONCENTRATION:
        i = int(np.argmax(common))
        env_bay = {"from_m": float(edges[i]), "to_m": float(edges[i + 1]),
                   "rms_N": float(common[i])}
        for xe in edges[max(i - 1, 0):i + 2]:
            k = float(xe) / span_m
            if abs(k - round(k)) < 1e-9:  # a support; the line's ends are anchors
                c = ("support", float(xe)) if 0 < round(k) < n_spans else None
            else:
                c = ("dropper", float(xe))
            if c and all(abs(c[1] - q[1]) > 1e-6 or c[0] != q[0] for q in candidates):
                candidates.append(c)
    worst = max(per_bay, key=lambda b: b["locked_rms_N"] or 0.0) if per_bay else None
    return {"per_span": per_span, "per_bay": per_bay, "per_support": per_support,
            "position_coherence": coh, "locked_rms_N": locked_rms,
            "concentration": concentration, "peak_x_m": x_peak,
            "envelope_coherence": env_coh, "envelope_concentration": env_conc,
            "envelope_bay": env_bay,
            "worst_bay": worst, "candidates": candidates,
            "reading": _reading(coh, concentration, x_peak, worst, env_coh, env_bay)}


def late_specs(runs, cat, x_start_m: float | None = None) -> dict[str, list]:
    """The many-coordinate line forms of this record, tried last (:func:`late_candidates`):
    a wire height profile, one coefficient per dropper spacing
    (``orchestrator.coupling.effects.profile_specs``), and each dropper's own length error
    (``dropper_lengths_specs``), both from the runs' start position ``x_start_m`` (default:
    the record's start) to the record's end. Not the record alone: the waves the
    pantograph sends ahead along the wires carry what it met before the record into it (on
    a profile truth of 22-39 m wavelengths, the truth's own profile on a basis over the
    record only left 6.5 / 8.0 N RMS at 250 / 305 km/h, over the record and 50 m before it
    4.7 / 4.6 N, from the start position 2.0 / 2.1 N, the 2 N noise). Both need two runs or
    more over the same stretch: a position-locked form fitted on one half of a record says
    nothing of the other half's positions."""
    if len(runs) < 2:
        return {}
    x = np.concatenate([np.asarray(r.x_m, float) for r in runs])
    x_lo, x_hi = float(np.min(x)), float(np.max(x))
    if x_start_m is not None:
        x_lo = min(x_lo, float(x_start_m))
    x_drop = (np.arange(cat.n_spans)[:, None] * cat.span_m
              + np.asarray(cat.dropper_x_m, float)[None, :]).ravel()
    x_drop = x_drop[(x_drop >= x_lo) & (x_drop <= x_hi)]
    return {"profile": profile_specs(x_lo, x_hi, cat.span_m / max(len(cat.dropper_x_m), 1)),
            "droppers": dropper_lengths_specs(x_drop)}


def late_candidates(late: dict[str, list], kept) -> list:
    """The last-resort candidates, screened in a round only when no other candidate passed
    (they are flexible: with many coordinates they would take up part of any residual that
    repeats along the line, and they cost a re-simulation per coordinate to screen):

    - the wire height profile, always;
    - each dropper's own length error, only once the residual has said the droppers are
      off: a ``dropper_pattern`` or a ``dropper_defect`` kept. The per-dropper form is then
      the part no pattern repeated in every span holds, its ridge prior pulling each dropper
      toward the kept pattern. (A statistic of the plain residual was tried instead: the
      share of the RMS per dropper bay that differs from span to span. It was 0.22 for
      dropper errors of sigma 1.5 mm, within the 0.09-0.28 of tension, wire mass, uplift,
      channel and pattern truths: no signal.)"""
    out = list(late.get("profile", []))
    if any(k.spec.name in ("dropper_pattern", "dropper_defect") for k in kept):
        out += late.get("droppers", [])
    return out


def _reading(coh, concentration, x_peak, worst, env_coh=None, env_bay=None) -> str:
    if coh is None:
        return "one run: whether the residual is locked to the position cannot be told"
    if env_bay is not None and (coh < MIN_COHERENCE or concentration < MIN_CONCENTRATION):
        return (f"the residual's energy sits in the same bays at every speed (coherence of "
                f"its RMS per bay {env_coh:.2f}, of the signal {coh:.2f}): a local line "
                f"defect; most of it in the bay {env_bay['from_m']:.2f}-"
                f"{env_bay['to_m']:.2f} m ({env_bay['rms_N']:.1f} N RMS)")
    if coh < MIN_COHERENCE:
        return (f"the residual is not locked to the position (coherence {coh:.2f} between "
                "speeds): no located line defect (a pantograph or sensor effect, or one of "
                "the whole line such as a tension error)")
    where = (f"; it concentrates {concentration:.1f}x in the bay "
             f"{worst['from_m']:.2f}-{worst['to_m']:.2f} m (peak at {x_peak:.1f} m)"
             if concentration >= MIN_CONCENTRATION and worst else "; spread along the line")
    return f"the same residual at every speed (coherence {coh:.2f}): the line's{where}"


__all__ = ["locate", "bays", "MIN_COHERENCE", "late_specs", "late_candidates"]
