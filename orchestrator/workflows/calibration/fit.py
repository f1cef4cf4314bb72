"""The selection loop: screen the library's candidates, fit the best, keep it only if it
lowers the held-out error by clearly more than the noise in most folds, repeat.

Held-out data are the other runs (leave one run out) when there are two or more time-series
runs, else the two halves of the one record. Each round:

1. **screen** every candidate not yet on: a linear surrogate of the residual in its
   parameters, from one finite-difference re-simulation per parameter and run around its
   screening point (the best of a scan, on the middle run, for a strongly nonlinear one);
   bounded linear least squares fits it on all data and on each leave-one-out training
   set, giving a predicted held-out RMS. Later rounds reuse these sensitivities around the
   new residual (effects additive to first order): screening then costs no simulation,
   but for a scanned candidate (far from linear, so not additive), whose screening point
   is re-simulated on the current model;
2. **fit** the best candidate together with the effects already kept:
   ``scipy.optimize.least_squares`` on the re-simulated residual, in coordinates scaled by
   each parameter's typical step, with the surrogate's Jacobian corrected by Broyden
   updates (no re-simulation for derivatives);
3. **polish, then verify**: one more Gauss-Newton step on all rows (kept if it lowers the
   residual), THEN for each fold the parameters moved by one Gauss-Newton step on the
   training folds only (the Jacobian of step 2) and the held-out fold re-simulated; so the
   parameters reported are the ones verified;
4. **decide** (:func:`decide`): the effect stays only if the pooled held-out RMS is lower
   than before by more than ``max(MIN_GAIN, 2 / sqrt(2 N_eff))`` (N_eff: the independent
   samples of the records, 2 x band x duration; 1/sqrt(2 N_eff) is the relative standard
   error of an RMS), it is lower in most folds (more than half), no run diverged, and every
   effect of the joint fit is an effect (:func:`orchestrator.workflows.calibration.
   uncertainty.assess`: off its bounds, its 95 % interval clear of no effect, physical);
5. **exchange** (:func:`exchange_sensor`): a kept sensor effect chosen on a model that
   lacked the later effects is swapped for another sensor effect that now fits better on
   held-out data (a channel low-pass kept for a lag, before the tension was in).

After the last round every kept effect is refitted together from the point found, on fresh
finite differences, verified and assessed (:func:`refit_kept`): each round's fit starts from
the surrogate's Jacobian and stops after ``MAX_NFEV`` evaluations, short of the joint
optimum when a later effect is correlated with an earlier one.

The surrogate's best two are fitted and verified, and the better one that passes is kept
(a linearisation can rank a cheap look-alike first: a channel lag mimics part of a head
mode). When none passes, the round is screened again with the last-resort line forms alone
(:func:`orchestrator.workflows.calibration.location.late_candidates`: a wire height profile,
each dropper's own length error), whose priors (:mod:`orchestrator.workflows.calibration.
prior`) add penalty rows to the fit; the loop ends when none of those passes either. A
spectral peak that is one wavelength at every speed
(:func:`orchestrator.workflows.calibration.diagnosis.spatial_peaks`) is screened as a wire
height error of that wavelength, first.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.optimize import least_squares, lsq_linear

from catenary_fe.line import line_of
from orchestrator.coupling.effects import (
    EffectSpec,
    is_on,
    library,
    sensor_part,
    wavelength_of,
)
from orchestrator.workflows.calibration.diagnosis import diagnose, evidence_for
from orchestrator.workflows.calibration.jitter import jitter_reading
from orchestrator.workflows.calibration.location import late_candidates, late_specs, locate
from orchestrator.workflows.calibration.measured import MeasuredRun
from orchestrator.workflows.calibration.prior import (
    choose_weight,
    penalised_step,
    penalty_matrix,
    prior_rows,
    stack_prior,
)
from orchestrator.workflows.calibration.residual import Aligned, align, errors, rms_over, x_end_for
from orchestrator.workflows.calibration.simulate import Simulator
from orchestrator.workflows.calibration.uncertainty import assess
from orchestrator.workflows.calibration.unexplained import AT_FLOOR, noise_floor, unexplained

MIN_GAIN = 0.05  # smallest relative held-out RMS reduction that keeps an effect
MAX_EFFECTS = 3
FD_STEP = 0.3  # finite-difference step in scaled coordinates (a third of a typical step)
MAX_NFEV = 8  # least_squares evaluations per fit (each: one re-simulation per run)
VERIFY_PER_ROUND = 2
LINE_GAIN_FACTOR = 2.0  # further line candidates verified: predicted gain within this factor


@dataclass
class Kept:
    spec: EffectSpec
    theta: np.ndarray
    base: dict[str, float]
    evidence: str
    error_reduction_pct: float
    uncertainty: dict = field(default_factory=dict)  # uncertainty.assess's entry


@dataclass
class Problem:
    """The time-series runs, the simulator, and the folds of the held-out test."""

    sim: Simulator
    runs: list[MeasuredRun]
    folds: list[tuple[int, np.ndarray]] = field(default_factory=list)  # (run, row mask)
    log: list[str] = field(default_factory=list)

    def aligned(self, active: dict[str, dict[str, float]]) -> list[Aligned]:
        # an effect at its no-effect value is off: the same (cached) run as without it
        active = {k: v for k, v in active.items() if is_on(k, v)}
        off = active.get("time_offset", {}).get("offset_s", 0.0)
        return [align(self.sim.run(r.speed_kmh, x_end_for(r), active), r, off,
                      sensor_part(active)) for r in self.runs]

    def completed(self, active) -> bool:
        """Whether every run with these effects completed (none diverged)."""
        active = {k: v for k, v in active.items() if is_on(k, v)}
        return all(getattr(self.sim.run(r.speed_kmh, x_end_for(r), active), "completed", True)
                   for r in self.runs)

    def residual(self, active) -> np.ndarray:
        return np.concatenate([a.residual_N for a in self.aligned(active)])

    def residual_run(self, active, i: int) -> np.ndarray:
        """The residual of run ``i`` alone."""
        active = {k: v for k, v in active.items() if is_on(k, v)}
        off = active.get("time_offset", {}).get("offset_s", 0.0)
        r = self.runs[i]
        return align(self.sim.run(r.speed_kmh, x_end_for(r), active), r, off,
                     sensor_part(active)).residual_N

    def fold_masks(self, n_rows: list[int]) -> list[np.ndarray]:
        """Each fold as a mask over the concatenated rows."""
        offs = np.cumsum([0] + n_rows)
        out = []
        for i, m in self.folds:
            mask = np.zeros(offs[-1], dtype=bool)
            mask[offs[i]:offs[i + 1]] = m
            out.append(mask)
        return out


def make_folds(aligned: list[Aligned]) -> list[tuple[int, np.ndarray]]:
    if len(aligned) >= 2:
        return [(i, np.ones(len(a.x_m), dtype=bool)) for i, a in enumerate(aligned)]
    n = len(aligned[0].x_m)
    first = np.arange(n) < n // 2
    return [(0, first), (0, ~first)]


def n_effective(runs: list[MeasuredRun]) -> float:
    """The records' independent samples: sum of 2 x band x duration."""
    n_eff = 0.0
    for r in runs:
        fs = r.sampling_hz
        band = r.lowpass_hz if 0 < r.lowpass_hz < fs / 2 else fs / 2
        n_eff += 2.0 * band * float(r.t_s[-1] - r.t_s[0])
    return n_eff


def noise_gain(runs: list[MeasuredRun]) -> float:
    """Relative held-out RMS reduction that counts as clearly more than the noise."""
    return max(MIN_GAIN, 2.0 / math.sqrt(2.0 * max(n_effective(runs), 1.0)))


def fold_labels(runs: list[MeasuredRun]) -> list[str]:
    if len(runs) >= 2:
        return [f"{r.label} ({r.speed_kmh:g} km/h)" for r in runs]
    return [f"{runs[0].label}, first half", f"{runs[0].label}, second half"]


def fold_rms(r: np.ndarray, masks: list[np.ndarray]) -> list[float]:
    return [float(np.sqrt(np.mean(r[m] ** 2))) for m in masks]


# ---------------------------------------------------------------------------- parameters

def _active(kept: list[Kept], extra: tuple[EffectSpec, np.ndarray, dict] | None = None):
    out = {k.spec.name: k.spec.params(k.theta, k.base) for k in kept}
    if extra is not None:
        spec, th, base = extra
        out[spec.name] = spec.params(th, base)
    return out


def _base(spec: EffectSpec, span_m: float, n_droppers: int) -> dict[str, float]:
    """The effect's parameters that are not fitted: the section's defaults (and the
    wavelength of a wire-irregularity candidate)."""
    from dataclasses import fields

    d = {f.name: f.default for f in fields(spec.section)}
    if spec.name == "wire_irregularity":
        d["wavelength_m"] = (float(spec.variant.split()[1])
                             if spec.variant.startswith("wavelength ")
                             else wavelength_of(spec, span_m, n_droppers))
        d.pop("amplitude_m")
        d.pop("phase_rad")
    else:
        for n in spec.fit:
            d.pop(n, None)
    return d


class _Stack:
    """Several effects' fitted coordinates as one scaled vector u (theta = start + u*step)."""

    def __init__(self, items: list[tuple[EffectSpec, np.ndarray, dict]],
                 origin: np.ndarray | None = None):
        """``origin``: where u = 0 lies (default: each spec's screening start)."""
        self.items = items
        self.start = np.concatenate([np.asarray(s.start, float) for s, _, _ in items]) \
            if origin is None else np.asarray(origin, float)
        self.step = np.concatenate([np.asarray(s.step, float) for s, _, _ in items])
        self.lo = (np.concatenate([np.asarray(s.lower, float) for s, _, _ in items])
                   - self.start) / self.step
        self.hi = (np.concatenate([np.asarray(s.upper, float) for s, _, _ in items])
                   - self.start) / self.step

    def u_of(self) -> np.ndarray:
        th = np.concatenate([t for _, t, _ in self.items])
        return (th - self.start) / self.step

    def active(self, u: np.ndarray) -> dict[str, dict[str, float]]:
        th = self.start + u * self.step
        out, i = {}, 0
        for s, _, base in self.items:
            p = len(s.fit)
            out[s.name] = s.params(th[i:i + p], base)
            i += p
        return out

    def split(self, u: np.ndarray) -> list[np.ndarray]:
        th = self.start + u * self.step
        out, i = [], 0
        for s, _, _ in self.items:
            out.append(th[i:i + len(s.fit)])
            i += len(s.fit)
        return out


def _jacobian(prob: Problem, stack: _Stack, u: np.ndarray, r0: np.ndarray,
              cols=None) -> np.ndarray:
    """Finite differences of re-simulations (``cols``: only those columns, the others 0)."""
    J = np.zeros((len(r0), len(u)))
    for j in (range(len(u)) if cols is None else cols):
        du = FD_STEP if u[j] + FD_STEP <= stack.hi[j] else -FD_STEP
        uj = u.copy()
        uj[j] += du
        J[:, j] = (prob.residual(stack.active(uj)) - r0) / du
    return J


# ---------------------------------------------------------------------------- steps

def screen(prob: Problem, kept: list[Kept], spec: EffectSpec, base: dict,
           masks: list[np.ndarray], memo: dict) -> dict:
    """Linear surrogate of one candidate: predicted held-out RMS and its all-data fit.

    The first time, the surrogate is built from re-simulations: a scan of screening points
    (on the middle run only) picks where to linearise, then one finite-difference run per
    parameter and run. Later rounds reuse that candidate's sensitivities (``memo``) around
    the new residual, taking effects as additive to first order, and simulate nothing.
    """
    r_cur = prob.residual(_active(kept))  # cached: the current model's runs
    hit = memo.get(spec.key)
    if hit is None:
        start = np.asarray(spec.start, float)
        if spec.scan:
            mid = len(prob.runs) // 2
            best = None
            for point in (spec.start, *spec.scan):
                th = np.asarray(point, float)
                r = prob.residual_run({**_active(kept), spec.name: spec.params(th, base)}, mid)
                if best is None or np.sum(r ** 2) < best:
                    best, start = float(np.sum(r ** 2)), th
        # linearised AT the screening point (the scan's best): u = 0 there
        stack = _Stack([(spec, start, base)], origin=start)
        r0 = prob.residual({**_active(kept), **stack.active(np.zeros(len(spec.fit)))})
        J = np.empty((len(r0), len(spec.fit)))
        for j in range(len(spec.fit)):
            uj = np.zeros(len(spec.fit))
            uj[j] = 1.0 if 1.0 <= stack.hi[j] else -1.0
            J[:, j] = (prob.residual({**_active(kept), **stack.active(uj)}) - r0) / uj[j]
        memo[spec.key] = hit = (start, r0 - r_cur, J)
    start, d, J = hit
    stack = _Stack([(spec, start, base)], origin=start)
    if spec.scan and spec.simulated and kept:
        # far from linear, so not additive either: a tension's contribution taken from the
        # plain model (its pattern shifted along the line) is not its contribution on top
        # of a kept channel low-pass (x0.92 / x1.05 with a 15 ms lag: 18.0 N predicted from
        # the first round's contribution, 14.3 N re-simulated, 6.4 N fitted). Its point is
        # re-simulated on the current model (one run per measured run; cached when the
        # kept effects act in the comparison only)
        r0 = prob.residual({**_active(kept), **stack.active(np.zeros(len(spec.fit)))})
    else:
        r0 = r_cur + d  # the candidate at its screening point, on the current model
    if spec.penalty:  # a prior's weight, chosen on this surrogate by the held-out folds
        P, c = penalty_matrix(spec)
        w, _ = choose_weight(J, r0, P * stack.step[None, :], P @ (stack.start - c), masks,
                             stack.lo, stack.hi)
        spec = replace(spec, penalty_weight=w)
        stack = _Stack([(spec, start, base)], origin=start)
    A, b = stack_prior(stack)  # no rows without a prior

    def solve(rows):
        # the residual is measurement - model: minimise |r0 + J u| over the rows (and the
        # prior's rows |A u + b|)
        res = lsq_linear(np.vstack([J[rows], A]), -np.concatenate([r0[rows], b]),
                         bounds=(stack.lo, stack.hi))
        return res.x

    u_all = solve(np.ones(len(r0), dtype=bool))
    ss = 0.0
    for m in masks:
        u_i = solve(~m)
        ss += float(np.sum((r0[m] + J[m] @ u_i) ** 2))
    n = sum(int(m.sum()) for m in masks)
    pred = math.sqrt(ss / n)
    theta = stack.start + u_all * stack.step
    if spec.scan and spec.port == "line":
        # a changed wave speed moves the force pattern along the line: a linearisation one
        # step from the scan's best point can predict worse than that point itself (tension
        # x0.92: 22.1 N predicted, 9.9 N re-simulated at the scan's 0.95). The point is a
        # re-simulation of every run, so it bounds the screen's figure (and starts the fit)
        at_point = math.sqrt(float(np.mean(r0 ** 2)))
        if at_point < pred:
            pred, theta = at_point, stack.start.copy()
    return {"spec": spec, "base": base, "theta": theta, "predicted_held_out_rms_N": pred}


def fit_joint(prob: Problem, items: list[tuple[EffectSpec, np.ndarray, dict]],
              memo: dict):
    """least_squares on the re-simulated residual over all runs; returns (stack, u, J).

    The Jacobian is the screening surrogate's (each effect's sensitivities from ``memo``),
    corrected by a Broyden secant update after every evaluation, so the fit re-simulates
    only to evaluate the residual (one run per measured run) and never for derivatives.
    """
    stack = _Stack(items)
    u0 = np.clip(stack.u_of(), stack.lo, stack.hi)
    cols = [memo.get(s.key) for s, _, _ in items]
    state: dict = {"u": None, "r": None, "J": None}
    if all(c is not None for c in cols):
        state["J"] = np.column_stack([c[2] for c in cols])

    A, _ = stack_prior(stack)  # the priors' rows, appended (none without a prior)

    def fun(u):
        r = prob.residual(stack.active(u))
        if state["u"] is not None and state["J"] is not None:
            du = u - state["u"]
            n2 = float(du @ du)
            if n2 > 0:
                J = state["J"]
                J += np.outer((r - state["r"]) - J @ du, du) / n2
        state["u"], state["r"] = u.copy(), r
        return np.concatenate([r, prior_rows(stack, u)])

    def jac(u):
        if state["u"] is None or not np.array_equal(state["u"], u):
            fun(u)
        if state["J"] is None:  # no surrogate: finite differences of re-simulations
            state["J"] = _jacobian(prob, stack, u, state["r"])
        return np.vstack([state["J"], A])

    # tolerances at 1e-3: the residual's noise makes finer steps meaningless
    res = least_squares(fun, u0, jac=jac, bounds=(stack.lo, stack.hi), method="trf",
                        max_nfev=MAX_NFEV, x_scale=1.0, ftol=1e-3, xtol=1e-3, gtol=1e-6)
    return stack, res.x, state["J"].copy()


def held_out(prob: Problem, stack: _Stack, u: np.ndarray, J: np.ndarray,
             masks: list[np.ndarray]) -> tuple[float, list[float], bool]:
    """Held-out RMS: per fold, u moved by a Gauss-Newton step on the training rows, then
    the held-out fold re-simulated. With a dropper defect in the fit, a step that raises
    the training rows' error is not taken: a slack dropper's length beyond its slack
    changes nothing, and the linear step runs off that plateau (the step's run of every
    measured run holds the training rows too, so this costs no simulation). Returns
    (pooled RMS, each fold's RMS, whether any of these runs diverged)."""
    r = prob.residual(stack.active(u))
    diverged = not prob.completed(stack.active(u))
    plateau = any(s.name == "dropper_defect" for s, _, _ in stack.items)
    ss, n, per = 0.0, 0, []
    for m in masks:
        tr = ~m
        step = penalised_step(J, r, stack, u, tr)
        u_i = u + step
        r_i = prob.residual(stack.active(u_i))
        if plateau and float(np.sum(r_i[tr] ** 2)) > float(np.sum(r[tr] ** 2)):
            u_i, r_i = u, r
        diverged = diverged or not prob.completed(stack.active(u_i))
        ss += float(np.sum(r_i[m] ** 2))
        n += int(m.sum())
        per.append(float(np.sqrt(np.mean(r_i[m] ** 2))))
    return math.sqrt(ss / n), per, diverged


def _polish(prob: Problem, stack: _Stack, u: np.ndarray, J: np.ndarray) -> np.ndarray:
    """One more Gauss-Newton step on all rows (one run per measured run), kept if it
    lowers the residual: the fit stops at the noise's tolerance or its evaluation budget."""
    r = prob.residual(stack.active(u))
    u1 = u + penalised_step(J, r, stack, u)
    r1 = prob.residual(stack.active(u1))
    p, p1 = prior_rows(stack, u), prior_rows(stack, u1)  # empty without a prior
    return u1 if float(r1 @ r1 + p1 @ p1) < float(r @ r + p @ p) else u


# ---------------------------------------------------------------------------- the loop

def no_effect_by_residual(entry: dict, spec: EffectSpec, r_fit: np.ndarray,
                          r_without: np.ndarray, n_params: int, n_eff: float) -> None:
    """For an effect screened on a scan (far from linear in its parameters), test the
    no-effect value by its re-simulated residual, not by the linear interval: a likelihood
    ratio ``(SS_without - SS_fit) / s**2 * N_eff / N`` against chi-square with the
    effect's coordinates. ``r_without`` is the model before this effect (exact in the first
    round; later, the kept effects refitted without it could lower it somewhat). Where the
    residual is flat in the parameter (a slack dropper, longer still), the linear interval
    is unbounded and covers no effect though the re-simulated no-effect residual is far
    worse. ``entry`` (assess's) is updated in place, with the figure."""
    if not (spec.scan and entry.get("covers_no_effect")):
        return
    n = len(r_fit)
    ss_fit, ss_without = float(r_fit @ r_fit), float(r_without @ r_without)
    s2 = ss_fit / max(n - n_params, 1)
    d2 = (ss_without - ss_fit) / s2 * min(n_eff / n, 1.0) if s2 > 0 else 0.0
    entry["no_effect_delta_chi2"] = d2
    _clear_covers(entry, d2, len(spec.fit))


def _clear_covers(entry: dict, d2: float, p: int) -> None:
    from scipy.stats import chi2

    if entry.get("covers_no_effect") and d2 > chi2.ppf(0.95, p):
        entry["covers_no_effect"] = False
        entry["reasons"] = [q for q in entry["reasons"] if "covers the no-effect" not in q]
        entry["interval_note"] = (f"the residual is far from linear here: the linear interval "
                                  f"does not hold; the no-effect value, re-simulated, lies "
                                  f"outside the 95 % region (likelihood ratio {d2:.0f})")


def decide(gain: float, gain_needed: float, per_before: list[float],
            per_after: list[float], diverged: bool, unc: dict) -> list[str]:
    """Why a verified candidate is not kept ([] when it is): it must lower the pooled
    held-out RMS by more than the noise AND lower it in most folds (more than half), not
    diverge, and every effect of the joint fit must be an effect (off its bounds, its
    no-effect value outside its interval, physically sensible)."""
    why = []
    if diverged:
        why.append("diverged: the coupled run stopped at these parameters")
    if gain <= gain_needed:
        why.append(f"pooled held-out RMS {100 * gain:+.1f} % lower, "
                   f"{100 * gain_needed:.1f} % needed")
    better = sum(a < b for a, b in zip(per_after, per_before))
    if not better > len(per_before) / 2:
        why.append(f"lower in {better} of {len(per_before)} folds, most needed")
    for key, e in unc["effects"].items():
        why += [f"{key}: {r}" for r in e["reasons"]]
    return why


def to_verify(scored: list[dict], ho_cur: float) -> list[dict]:
    """The screened candidates to fit and verify (``scored`` sorted by predicted held-out
    RMS): the best ``VERIFY_PER_ROUND``, and every further line effect whose predicted gain
    is within ``LINE_GAIN_FACTOR`` of the best one's. Tension and wire mass both lower the
    wave speed, so a linear screen cannot tell which one the data hold: the held-out check
    does."""
    out = list(scored[:VERIFY_PER_ROUND])
    if not scored:
        return out
    g_best = ho_cur - scored[0]["predicted_held_out_rms_N"]
    out += [sc for sc in scored[VERIFY_PER_ROUND:] if sc["spec"].port == "line" and g_best > 0
            and ho_cur - sc["predicted_held_out_rms_N"] >= g_best / LINE_GAIN_FACTOR]
    return out


def verify_candidate(prob: Problem, kept: list[Kept], sc: dict, memo: dict,
                     common: dict) -> dict:
    """Fit, polish and verify one screened candidate ``sc`` with the effects ``kept``: its
    record for ``tried`` (``rec``) and what keeping it needs (``stack``, ``u``, ``J``, the
    residual ``r``, the held-out ``ho`` and per fold ``per``, ``gain``, ``unc``,
    ``diverged``). Needs the memo entries of ``sc`` and of every kept effect; changes
    nothing of ``kept``."""
    masks, ho_cur, folds_cur = common["masks"], common["ho_cur"], common["folds_cur"]
    spec = sc["spec"]
    items = [(k.spec, k.theta, k.base) for k in kept] + [(spec, sc["theta"], sc["base"])]
    # refit, then verify, then report: the parameters verified on held-out data are the
    # ones reported (the polish step comes before the check, not after it)
    stack, u, J = fit_joint(prob, items, memo)
    u = _polish(prob, stack, u, J)
    if spec.port == "line" and any(k.spec.port == "line" for k in kept):
        # a line candidate on a kept line effect: the surrogate's Jacobians were taken on
        # other lines (a dropper pattern on the plain one, the tension without the lag), and
        # the fit above stops far from the joint optimum (tension, lag and pattern: 4.93 N
        # held out, 2.94 N at the optimum). Gauss-Newton on fresh finite differences from
        # the fitted point (final_refit), kept where it lowers the residual
        th = stack.split(u)
        out = final_refit(prob, [replace(k, theta=t) for k, t in zip(kept, th)]
                          + [Kept(spec, th[-1], sc["base"], "", 0.0)], common["masks"])
        if out is not None:
            stack, u, J = out
    ho, per, diverged = held_out(prob, stack, u, J, masks)
    gain = (ho_cur - ho) / ho_cur
    r = prob.residual(stack.active(u))
    unc = assess(stack, u, J, r, common["n_eff"], common["n_rows"])
    no_effect_by_residual(unc["effects"][spec.key], spec, r, prob.residual(_active(kept)),
                          len(u), common["n_eff"])
    for k in kept:  # a kept one's test of its own round stands
        d2 = k.uncertainty.get("no_effect_delta_chi2")
        if d2 is not None and k.spec.key in unc["effects"]:
            unc["effects"][k.spec.key]["no_effect_delta_chi2"] = d2
            _clear_covers(unc["effects"][k.spec.key], d2, len(k.spec.fit))
    why = decide(gain, common["gain_needed"], folds_cur, per, diverged, unc)
    rec = {"round": common["round"], "name": spec.key,
           "held_out_rms_before_N": ho_cur,
           "held_out_rms_after_N": None if diverged else ho,
           "gain_pct": None if diverged else 100 * gain, "diverged": diverged,
           "folds": [{"held_out": lab, "rms_before_N": b, "rms_after_N": a,
                      "lower": a < b} for lab, b, a in zip(common["labels"], folds_cur, per)],
           "folds_lower": f"{sum(a < b for a, b in zip(per, folds_cur))} of {len(per)}",
           "parameters": stack.active(u)[spec.name],
           "interval": unc["effects"][spec.key]["interval"],
           "at_bound": unc["effects"][spec.key]["at_bound"],
           "kept": False, "not_kept_because": why}
    return {"rec": rec, "stack": stack, "u": u, "J": J, "r": r, "ho": ho, "per": per,
            "gain": gain, "unc": unc, "diverged": diverged}


def _fit_sensor(prob: Problem, fixed: dict, stack: _Stack, u0: np.ndarray,
                rows: np.ndarray) -> np.ndarray:
    """The sensor coordinates of ``stack`` fitted on ``rows`` with the effects ``fixed``
    held: no simulation (the fixed effects' runs are cached, a sensor effect acts in the
    comparison)."""
    def fun(u):
        return prob.residual({**fixed, **stack.active(u)})[rows]

    u0 = np.clip(u0, stack.lo, stack.hi)
    return least_squares(fun, u0, bounds=(stack.lo, stack.hi), method="trf", x_scale=1.0,
                         diff_step=1e-3, ftol=1e-6, xtol=1e-6).x


def _sensor_held_out(prob: Problem, fixed: dict, stack: _Stack, u: np.ndarray,
                     masks: list[np.ndarray]) -> tuple[float, list[float]]:
    """The held-out RMS of the sensor coordinates fitted on the training rows of each fold,
    the other effects held (no simulation): pooled and per fold."""
    ss, n, per = 0.0, 0, []
    for m in masks:
        u_i = _fit_sensor(prob, fixed, stack, u, ~m)
        r = prob.residual({**fixed, **stack.active(u_i)})[m]
        ss += float(r @ r)
        n += int(m.sum())
        per.append(float(np.sqrt(np.mean(r ** 2))))
    return math.sqrt(ss / n), per


def exchange_sensor(prob: Problem, kept: list[Kept], specs: list[EffectSpec],
                    masks: list[np.ndarray], span_m: float, n_droppers: int
                    ) -> tuple[int, EffectSpec, np.ndarray, float, list[float]] | None:
    """Whether a kept sensor effect is better swapped for another one, now that the
    effects kept after it explain more.

    The loop is greedy: a sensor effect kept first was chosen on the plain model, where a
    channel low-pass can mimic a lag better than the lag itself (a lag of 15 ms and both
    tensions changed: low-pass 18.04 N, time offset 18.67 N on the plain model; 6.14 against
    4.33 N with the tension fitted). With every simulated effect held, each kept sensor
    effect is replaced in turn by each sensor effect not kept, the sensor coordinates fitted
    per fold on the training rows and the held-out fold compared (no simulation: the runs
    are cached). Returns (index in ``kept``, the new spec, its theta, the pooled held-out
    RMS and per fold) of the best swap lowering the pooled held-out RMS and that in most
    folds, or None."""
    names = {k.spec.name for k in kept}
    sensor = [i for i, k in enumerate(kept) if not k.spec.simulated]
    others = [sp for sp in specs if not sp.simulated and sp.name not in names]
    if not sensor or not others:
        return None
    best = None
    for i in sensor:
        fixed = _active([k for j, k in enumerate(kept) if j != i])
        cur = _Stack([(kept[i].spec, kept[i].theta, kept[i].base)])
        ho_cur, per_cur = _sensor_held_out(prob, fixed, cur, cur.u_of(), masks)
        for sp in others:
            base = _base(sp, span_m, n_droppers)
            stack = _Stack([(sp, np.asarray(sp.start, float), base)])
            u0, ss0 = np.zeros(len(sp.fit)), math.inf
            for point in (sp.start, *sp.scan):  # the best of its scan, then fitted
                u = (np.asarray(point, float) - stack.start) / stack.step
                r = prob.residual({**fixed, **stack.active(u)})
                if float(r @ r) < ss0:
                    u0, ss0 = u, float(r @ r)
            u = _fit_sensor(prob, fixed, stack, u0, np.ones(len(masks[0]), dtype=bool))
            if np.any(u - stack.lo < 1e-2) or np.any(stack.hi - u < 1e-2):
                continue  # at its bound: not an effect
            ho, per = _sensor_held_out(prob, fixed, stack, u, masks)
            lower = sum(a < b for a, b in zip(per, per_cur))
            if ho < ho_cur and lower > len(per) / 2 and (best is None or ho < best[3]):
                best = (i, sp, stack.start + u * stack.step, ho, per)
    return best


def final_refit(prob: Problem, kept: list[Kept], masks: list[np.ndarray],
                max_iter: int = 3) -> tuple[_Stack, np.ndarray, np.ndarray] | None:
    """All kept effects refitted together from the point the loop found, by Gauss-Newton on
    a Jacobian of fresh finite differences (one re-simulation per simulated coordinate and
    run; the sensor coordinates' cost none), corrected by Broyden updates between steps.

    Each round's fit starts from the screening surrogate's Jacobian, linearised where that
    candidate was screened (the plain model, for the first round's candidates), and stops
    after ``MAX_NFEV`` evaluations: a tension fitted with its messenger factor correlated to
    a dropper pattern added later stops short (x1.05 truth: 1.024 from the tension with the
    lag, 1.048 from all three refitted together). Returns (stack, u, J) at the refitted
    point, or None when no step lowered the residual."""
    if not kept or not any(k.spec.simulated for k in kept):
        return None
    stack = _Stack([(k.spec, k.theta, k.base) for k in kept],
                   origin=np.concatenate([k.theta for k in kept]))
    u = np.zeros(len(stack.start))
    r = prob.residual(stack.active(u))
    J = _jacobian(prob, stack, u, r)
    moved = False
    for _ in range(max_iter):
        du = lsq_linear(J, -r, bounds=(stack.lo - u, stack.hi - u)).x
        for lam in (1.0, 0.5):
            u1 = u + lam * du
            r1 = prob.residual(stack.active(u1))
            if float(r1 @ r1) < float(r @ r):
                break
        else:
            break
        step = u1 - u
        J += np.outer((r1 - r) - J @ step, step) / float(step @ step)
        u, r, moved = u1, r1, True
        if float(np.max(np.abs(step))) < 0.05:  # a twentieth of a typical step
            break
    return (stack, u, J) if moved else None


def _carry_no_effect(kept: list[Kept], unc: dict) -> None:
    """A kept effect's re-simulated no-effect test of its own round stands in a later
    assessment (as in :func:`verify_candidate`)."""
    for k in kept:
        d2 = k.uncertainty.get("no_effect_delta_chi2")
        if d2 is not None and k.spec.key in unc["effects"]:
            unc["effects"][k.spec.key]["no_effect_delta_chi2"] = d2
            _clear_covers(unc["effects"][k.spec.key], d2, len(k.spec.fit))


def _swap_sensor(prob: Problem, kept: list[Kept], swap, J_kept: np.ndarray,
                 masks: list[np.ndarray], ho_cur: float, folds_cur: list[float],
                 common: dict, labels: list[str], diag: dict, span_m: float,
                 n_droppers: int) -> dict:
    """The swap :func:`exchange_sensor` proposes, verified as a candidate is: the held-out
    test of :func:`held_out` (every coordinate moved by a Gauss-Newton step on the
    training folds) on the Jacobian of the last verified fit, the new sensor effect's
    columns by finite differences (no simulation), and every effect assessed. Taken when the
    pooled held-out RMS is lower, in most folds, and every effect is an effect."""
    i, sp, th, _, _ = swap
    new = list(kept)
    new[i] = Kept(spec=sp, theta=np.asarray(th, float), base=_base(sp, span_m, n_droppers),
                  evidence=evidence_for(sp.evidence, diag),
                  error_reduction_pct=kept[i].error_reduction_pct)
    stack = _Stack([(k.spec, k.theta, k.base) for k in new],
                   origin=np.concatenate([k.theta for k in new]))
    u = np.zeros(len(stack.start))
    r = prob.residual(stack.active(u))
    edges = np.cumsum([0] + [len(k.spec.fit) for k in kept])
    J = J_kept.copy()
    cols = list(range(edges[i], edges[i + 1]))
    J[:, cols] = _jacobian(prob, stack, u, r, cols)[:, cols]
    # polish, then verify (as a candidate): the others were fitted with the old sensor effect
    u = _polish(prob, stack, u, J)
    r = prob.residual(stack.active(u))
    ho, per, diverged = held_out(prob, stack, u, J, masks)
    unc = assess(stack, u, J, r, common["n_eff"], common["n_rows"])
    _carry_no_effect(new, unc)
    why = decide((ho_cur - ho) / ho_cur, 0.0, folds_cur, per, diverged, unc)
    if not why:
        new = [replace(k, theta=t, uncertainty=unc["effects"][k.spec.key])
               for k, t in zip(new, stack.split(u))]
    rec = {"round": common["round"], "name": sp.key, "replaces": kept[i].spec.key,
           "held_out_rms_before_N": ho_cur, "held_out_rms_after_N": ho,
           "gain_pct": 100 * (ho_cur - ho) / ho_cur, "diverged": diverged,
           "folds": [{"held_out": lab, "rms_before_N": b, "rms_after_N": a, "lower": a < b}
                     for lab, b, a in zip(labels, folds_cur, per)],
           "folds_lower": f"{sum(a < b for a, b in zip(per, folds_cur))} of {len(per)}",
           "parameters": stack.active(u)[sp.name],
           "interval": unc["effects"][sp.key]["interval"],
           "at_bound": unc["effects"][sp.key]["at_bound"],
           "kept": not why, "not_kept_because": why}
    return {"rec": rec, "taken": not why, "kept": new, "ho": ho, "per": per, "unc": unc}


def refit_kept(prob: Problem, kept: list[Kept], masks: list[np.ndarray], ho_cur: float,
               folds_cur: list[float], common: dict):
    """The loop's last step: :func:`final_refit` of every kept effect, verified on the
    held-out folds (:func:`held_out`) and assessed (:func:`assess`) before it replaces the
    loop's point, so that the parameters reported are the verified ones. The refit adds no
    effect: it is taken when its residual is lower, its held-out RMS not higher by more than
    the loop's own significant change (``common["gain_needed"]``), nothing diverged, and
    every effect is still an effect. An effect the joint refit shows is none (its interval
    over its no-effect value, or at its bound: a span-periodic wire error whose part a
    dropper pattern takes) is dropped and the rest refitted once more; then the residual
    need not be lower than the loop's, the held-out rule stands.

    Returns (kept, held-out RMS, per fold, correlations or None, the record for
    ``calibration.json``'s ``final_refit``)."""
    gain_needed, labels = common["gain_needed"], common["labels"]
    r_loop = prob.residual(_active(kept))
    dropped: list[str] = []
    cur = list(kept)
    for attempt in range(2):
        rec = {"taken": False, "effects": [k.spec.key for k in cur], "dropped": dropped}
        if not any(k.spec.simulated for k in cur):
            return kept, ho_cur, folds_cur, None, {**rec,
                                                   "reason": "no simulated effect left"}
        out = final_refit(prob, cur, masks)
        if out is None:
            return kept, ho_cur, folds_cur, None, {
                **rec, "reason": "no Gauss-Newton step lowered the residual"}
        stack, u, J = out
        ho, per, diverged = held_out(prob, stack, u, J, masks)
        r = prob.residual(stack.active(u))
        unc = assess(stack, u, J, r, common["n_eff"], common["n_rows"])
        _carry_no_effect(cur, unc)
        why = ["diverged: the coupled run stopped at these parameters"] if diverged else []
        if not dropped and float(r @ r) >= float(r_loop @ r_loop):
            why.append("the residual is not lower")
        if ho > (1 + gain_needed) * ho_cur:
            why.append(f"held-out RMS {ho_cur:.2f} -> {ho:.2f} N: higher by more than "
                       f"{100 * gain_needed:.1f} %")
        bad = [k for k in cur if unc["effects"][k.spec.key]["reasons"]]
        why += [f"{k.spec.key}: {q}" for k in bad for q in unc["effects"][k.spec.key]["reasons"]]
        rec.update({"held_out_rms_before_N": ho_cur, "held_out_rms_after_N": ho,
                    "per_fold_after_N": dict(zip(labels, per)),
                    "parameters": stack.active(u), "not_taken_because": why})
        if not why:
            new = [replace(k, theta=th, uncertainty=unc["effects"][k.spec.key])
                   for k, th in zip(cur, stack.split(u))]
            return new, ho, per, unc["correlations"], {**rec, "taken": True}
        if attempt or diverged or len(bad) == len(cur) or len(why) > sum(
                len(unc["effects"][k.spec.key]["reasons"]) for k in bad):
            break  # only "not an effect any more" is mended, once
        dropped = [k.spec.key for k in bad]
        cur = [k for k in cur if all(k is not b for b in bad)]
    return kept, ho_cur, folds_cur, None, rec


class SerialRunner:
    """Screens and verifies a round's candidates one after another in this process."""

    def prescreen(self, prob: Problem, kept: list[Kept], todo: list[tuple[EffectSpec, dict]],
                  masks: list[np.ndarray], memo: dict) -> None:
        """Fill ``memo`` for the candidates ``todo`` (spec, base) not screened yet: here
        nothing, :func:`screen` fills it as it goes."""

    def verify(self, prob: Problem, kept: list[Kept], todo: list[dict], memo: dict,
               common: dict):
        """:func:`verify_candidate` of each screened candidate of ``todo``, in order, each
        as it is done (a generator: the loop reports each fit when it ends)."""
        return (verify_candidate(prob, kept, sc, memo, common) for sc in todo)


def calibrate_series(sim: Simulator, runs: list[MeasuredRun],
                     say=lambda msg: None, runner=None) -> dict:
    """The whole selection loop on the time-series runs; returns the pieces of the report.

    ``runner``: who screens and verifies the candidates of a round (default
    :class:`SerialRunner`, one after another in this process; a
    :class:`orchestrator.workflows.calibration.parallel.ParallelRunner` does it on Dask
    workers, with the same results)."""
    t0 = time.perf_counter()
    runner = runner or SerialRunner()
    prob = Problem(sim=sim, runs=runs)
    cat = sim.sc.catenary
    span, nd = cat.span_m, len(cat.dropper_x_m)
    al0 = prob.aligned({})
    prob.folds = make_folds(al0)
    n_rows = [len(a.x_m) for a in al0]
    masks = prob.fold_masks(n_rows)
    labels = fold_labels(runs)
    diag = diagnose(list(zip(runs, al0)), span, nd)
    gain_needed = noise_gain(runs)
    n_eff = n_effective(runs)
    rms0 = rms_over(al0)
    ho_cur = rms0  # nothing is fitted yet: the held-out error is the plain model's
    folds_cur = fold_rms(np.concatenate([a.residual_N for a in al0]), masks)
    say(f"plain model: RMS {rms0:.2f} N over {len(runs)} run(s); an effect must lower the "
        f"held-out RMS by {100 * gain_needed:.1f} % and in most of {len(masks)} folds")
    kept: list[Kept] = []
    tried, untried, screens = [], [], []
    correlations: list[dict] = []
    tried_residuals: list[list[np.ndarray]] = []  # each verified fit's, for the noise floor
    memo: dict = {}  # candidate -> its screening point, contribution and sensitivities
    loc = locate([(r.speed_kmh, a.x_m, a.residual_N) for r, a in zip(runs, al0)], span,
                 cat.dropper_x_m, cat.n_spans, line=line_of(cat) if cat.spans else None)
    say(f"location: {loc['reading']}")
    specs = library(span, nd, diag["peak_hz"], located=loc["candidates"])
    # the last-resort line forms (late_candidates), from the runs' start position on
    late = late_specs(runs, cat, sim.setup.kin.x0_m)
    # they are tried only while the held-out error stands above the noise floor (read from
    # the plain model's residual, an upper bound): a residual at the floor leaves nothing
    # for a flexible form to explain but noise, and its screening costs a re-simulation per
    # coordinate (about 70 on two runs)
    floor0, _ = noise_floor([(run, a.residual_N) for run, a in zip(runs, al0)])

    def late_worth(kept_now) -> bool:
        if not late_candidates(late, kept_now):
            return False
        if ho_cur > AT_FLOOR * floor0:
            return True
        say(f"last-resort line forms not tried: held-out RMS {ho_cur:.2f} N is within "
            f"{AT_FLOOR:g} times the noise floor {floor0:.2f} N")
        return False
    # a spectral peak that is one wavelength at every speed is tried as a wire height error
    # of that wavelength, before any frequency reading of it (diagnosis.spatial_peaks)
    wire = next((sp for sp in specs if sp.name == "wire_irregularity"), None)
    have = {span, span / max(nd, 1)}
    for sp in diag.get("spatial_peaks", []):
        lam = sp["wavelength_m"]
        if wire is not None and all(abs(lam / w - 1) > 0.05 for w in have):
            have.add(lam)
            specs.insert(0, replace(wire, variant=f"wavelength {lam:.4g} m",
                                    evidence=("spatial_peak",)))
    for spec in specs:
        if spec.name == "frame_friction" and sim.frame_force_problem:
            untried.append({"name": spec.name, "reason": sim.frame_force_problem})
    _round, last_resort = 0, False
    while _round < MAX_EFFECTS:
        names = {k.spec.name for k in kept}
        pool = late_candidates(late, kept) if last_resort else specs
        cands = [sp for sp in pool if sp.name not in names and not (
            sp.name == "frame_friction" and sim.frame_force_problem)]
        if not cands:
            if not last_resort and late_worth(kept):
                last_resort = True
                continue
            break
        say(f"round {_round + 1}: screening {len(cands)} candidates"
            + (" (the last-resort line forms: nothing else passed)" if last_resort else ""))
        scored = []
        # the first screening of a candidate simulates; the runner may do those in parallel
        runner.prescreen(prob, kept, [(sp, _base(sp, span, nd)) for sp in cands
                                      if sp.key not in memo], masks, memo)
        for spec in cands:
            sc = screen(prob, kept, spec, _base(spec, span, nd), masks, memo)
            scored.append(sc)
            screens.append({"round": _round + 1, "name": spec.key,
                            "predicted_held_out_rms_N": sc["predicted_held_out_rms_N"]})
            say(f"  screen {spec.key}: predicted held-out RMS "
                f"{sc['predicted_held_out_rms_N']:.2f} N")
        scored.sort(key=lambda q: q["predicted_held_out_rms_N"])
        # verify the surrogate's best few and keep the best that passes: a surrogate is only
        # a linearisation, and a cheap effect (a channel lag) can mimic part of another
        best = None
        # candidates are independent: fitted and verified one after another, or in
        # parallel by ``runner`` (orchestrator.workflows.calibration.parallel)
        todo = [sc for sc in to_verify(scored, ho_cur)
                if sc["predicted_held_out_rms_N"] <= (1 - gain_needed) * ho_cur]
        # (a candidate the surrogate already says cannot pass is not verified)
        if any(k.spec.port == "line" for k in kept):
            # but the screen moves the candidate alone, the fit moves the kept line effect
            # with it: a dropper pattern corrects the form of a kept tension (screened at
            # 5.83 N with 4.49 N current; at the joint optimum 2.94 N held out), so every
            # line candidate is verified once a line effect is kept
            todo += [sc for sc in scored if sc["spec"].port == "line"
                     and all(sc is not t for t in todo)]
        common = {"masks": masks, "ho_cur": ho_cur, "folds_cur": folds_cur, "labels": labels,
                  "gain_needed": gain_needed, "n_eff": n_eff, "n_rows": n_rows,
                  "round": _round + 1}
        for sc, v in zip(todo, runner.verify(prob, kept, todo, memo, common)):
            spec, rec, ho = sc["spec"], v["rec"], v["ho"]
            tried_residuals.append(np.split(v["r"], np.cumsum(n_rows)[:-1]))
            tried.append(rec)
            why = rec["not_kept_because"]
            change = "diverged" if v["diverged"] else f"{100 * v['gain']:+.1f} %"
            say(f"  fit {spec.key}: held-out RMS {ho_cur:.2f} -> {ho:.2f} N ({change}), "
                f"lower in {rec['folds_lower']} folds" + (f"; not kept: {'; '.join(why)}"
                                                          if why else ""))
            if not why and (best is None or ho < best[0]):
                best = (ho, v["gain"], spec, sc, v["stack"], v["u"], rec, v["per"], v["unc"],
                        v["J"])
        if best is None:
            if not last_resort and late_worth(kept):
                last_resort = True  # the same round again, with the last-resort forms alone
                continue
            break
        last_resort = False
        ho, gain, spec, sc, stack, u, rec, per, unc, J_kept = best
        rec["kept"] = True
        thetas = stack.split(u)
        for k, th in zip(kept, thetas):
            k.theta = th
            k.uncertainty = unc["effects"][k.spec.key]
        kept.append(Kept(spec=spec, theta=thetas[-1], base=sc["base"],
                         evidence=evidence_for(spec.evidence, diag),
                         error_reduction_pct=100 * gain,
                         uncertainty=unc["effects"][spec.key]))
        correlations = unc["correlations"]
        ho_cur, folds_cur = ho, per
        say(f"  kept {spec.key}")
        swap = exchange_sensor(prob, kept, specs, masks, span, nd)
        if swap is not None:
            out = _swap_sensor(prob, kept, swap, J_kept, masks, ho_cur, folds_cur, common,
                               labels, diag, span, nd)
            tried.append(out["rec"])
            say(f"  exchange {out['rec']['replaces']} -> {out['rec']['name']}: held-out RMS "
                f"{ho_cur:.2f} -> {out['ho']:.2f} N"
                + ("" if out["taken"] else f"; not taken: {out['rec']['not_kept_because']}"))
            if out["taken"]:
                kept, ho_cur, folds_cur = out["kept"], out["ho"], out["per"]
                correlations = out["unc"]["correlations"]
        _round += 1
    refit = {"taken": False, "reason": "fewer than two effects kept, or none simulated"}
    if len(kept) >= 2 and any(k.spec.simulated for k in kept):
        n0 = sim.n_runs
        kept, ho_cur, folds_cur, corr, refit = refit_kept(
            prob, kept, masks, ho_cur, folds_cur, {"labels": labels, "n_eff": n_eff,
                                                   "n_rows": n_rows, "gain_needed": gain_needed})
        correlations = correlations if corr is None else corr
        refit["simulations"] = sim.n_runs - n0
        say("final joint refit of " + ", ".join(refit["effects"]) + ": "
            + (f"held-out RMS {refit['held_out_rms_before_N']:.2f} -> "
               f"{refit['held_out_rms_after_N']:.2f} N" if "parameters" in refit else "")
            + (f"; {', '.join(refit['dropped'])} dropped (no longer an effect)"
               if refit.get("dropped") else "")
            + ("" if refit["taken"] else
               f" not taken: {refit.get('reason') or '; '.join(refit['not_taken_because'])}")
            + f" ({refit['simulations']} simulations)")
    final = _active(kept)
    al1 = prob.aligned(final)
    left = unexplained(runs, al1, span, tried_residuals)
    say(left["sentence"])
    jitter = jitter_reading(list(zip(runs, al1)))  # on the final model's residual
    say(f"sampling jitter: {jitter['sentence']}")
    return {"kept": kept, "tried": tried, "untried": untried, "screening": screens,
            "diagnosis": diag, "location": loc, "runs": runs,
            "aligned_before": al0, "aligned_after": al1, "rms_before_N": rms0,
            "rms_after_N": rms_over(al1), "held_out_before_N": rms0,
            "held_out_after_N": ho_cur, "held_out_folds_after_N": folds_cur,
            "fold_labels": labels, "gain_needed_pct": 100 * gain_needed,
            "active": final, "errors_before": [errors(a) for a in al0],
            "errors_after": [errors(a) for a in al1], "correlations": correlations,
            "unexplained": left, "sampling_jitter": jitter, "final_refit": refit,
            "folds": "each run in turn" if len(runs) >= 2 else "each half of the record",
            "wall_s": time.perf_counter() - t0}


__all__ = ["calibrate_series", "verify_candidate", "SerialRunner", "screen", "Problem",
           "exchange_sensor", "final_refit", "refit_kept",
           "Kept", "decide", "no_effect_by_residual", "to_verify", "noise_gain", "n_effective",
           "make_folds", "fold_labels", "MIN_GAIN"]
