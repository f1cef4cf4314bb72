"""Confidence intervals of fitted effect parameters, the correlations the data cannot
separate, and whether each effect is an effect at all (off its bounds, its no-effect value
outside its interval, physically sensible).

The fit works in scaled coordinates u (theta = start + u * step) with the residual r(u) and
its Jacobian J (the fit's: the screening surrogate corrected by Broyden updates). Near the
optimum the least-squares covariance of u is

    C_u = s^2 (J^T J)^-1 * N / N_eff,        s^2 = r.r / (N - p),

where the factor N / N_eff (N rows, N_eff = sum of 2 x band x duration, the records'
independent samples) undoes the rows' correlation: a record low-passed at 20 Hz and sampled
at 200 Hz has five rows per independent sample, and J^T J counts each five times. The
interval of a reported parameter p(theta) is p +- 1.96 sqrt(g^T C_theta g) (g its gradient,
by finite differences of the effect's own parameter map).

The Jacobian interval is checked by a block bootstrap: each run cut into ``SEGMENTS``
consecutive segments, the segments drawn with replacement, and u moved by one bounded
Gauss-Newton step on the drawn rows (linear: no re-simulation). Its 2.5-97.5 % range is
reported beside the Jacobian's, and the decisions take the wider (the union).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import lsq_linear
from scipy.stats import chi2

Z95 = 1.959964
SEGMENTS = 4  # bootstrap blocks per run
N_BOOT = 200
CORR_REPORTED = 0.9  # |correlation| above which a pair is reported as not separable
AT_BOUND_U = 1e-2  # within this many typical steps of a bound: "at its bound"


def coordinate_names(stack) -> list[str]:
    return [f"{s.key}.{n}" for s, _, _ in stack.items for n in s.fit]


def _cov_u(J: np.ndarray, r: np.ndarray, n_eff: float) -> np.ndarray:
    n, p = J.shape
    s2 = float(r @ r) / max(n - p, 1)
    inflate = max(n / max(n_eff, 1.0), 1.0)
    return s2 * inflate * np.linalg.pinv(J.T @ J)


def _flat(params: dict) -> dict[str, float]:
    """The parameters with a sequence (a dropper pattern) spelt entry by entry, ``k[i]``."""
    out = {}
    for k, v in params.items():
        if isinstance(v, (tuple, list)):
            out.update({f"{k}[{i}]": float(e) for i, e in enumerate(v)})
        else:
            out[k] = v
    return out


def _param_map(spec, base):
    def f(theta):
        return _flat(spec.params(theta, base))
    return f


def _gradients(spec, base, theta: np.ndarray, step: np.ndarray) -> dict[str, np.ndarray]:
    """d p / d theta for each reported parameter p that depends on theta."""
    f = _param_map(spec, base)
    p0 = f(theta)
    out = {k: np.zeros(len(theta)) for k in p0}
    for j in range(len(theta)):
        h = 1e-6 * max(abs(float(step[j])), 1e-12)
        tp, tm = theta.copy(), theta.copy()
        tp[j] += h
        tm[j] -= h
        pp, pm = f(tp), f(tm)
        for k in p0:
            out[k][j] = (pp[k] - pm[k]) / (2 * h)
    return {k: g for k, g in out.items() if np.any(g != 0)}


def _bootstrap_u(J, r, u, lo, hi, run_rows: list[int], seed: int = 0) -> np.ndarray | None:
    """Bootstrap draws of u (N_BOOT x p), or None when there are too few segments."""
    segs = []
    off = 0
    for n in run_rows:
        edges = np.linspace(off, off + n, SEGMENTS + 1).astype(int)
        segs += [np.arange(a, b) for a, b in zip(edges[:-1], edges[1:]) if b > a]
        off += n
    if len(segs) < 4:
        return None
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(N_BOOT):
        rows = np.concatenate([segs[i] for i in rng.integers(0, len(segs), len(segs))])
        step = lsq_linear(J[rows], -r[rows], bounds=(lo - u, hi - u)).x
        out.append(u + step)
    return np.array(out)


def assess(stack, u: np.ndarray, J: np.ndarray, r: np.ndarray, n_eff: float,
           run_rows: list[int], no_effect_exempt: tuple[str, ...] = ("head_mode",)) -> dict:
    """Intervals per effect, the poorly separated pairs, and which effects are not effects.

    Returns ``{"effects": {effect key: {"interval": {param: [lo, hi]}, "interval_jacobian",
    "interval_bootstrap", "std": {param: s}, "at_bound": bool, "covers_no_effect": bool,
    "physical": bool, "reasons": [...]}}, "correlations": [{"a", "b", "corr"}]}``.
    ``no_effect_exempt``: effects without a continuous "off" value (a head mode at zero
    mass is still a series spring), checked for their bounds only.
    """
    C_u = _cov_u(J, r, n_eff)
    theta = stack.start + u * stack.step
    C_th = C_u * np.outer(stack.step, stack.step)
    boot_u = _bootstrap_u(J, r, u, stack.lo, stack.hi, run_rows)
    boot_th = None if boot_u is None else stack.start + boot_u * stack.step
    names = coordinate_names(stack)
    sd = np.sqrt(np.clip(np.diag(C_u), 0, None))
    corr = []
    for i in range(len(u)):
        for j in range(i + 1, len(u)):
            if sd[i] > 0 and sd[j] > 0:
                c = float(C_u[i, j] / (sd[i] * sd[j]))
                if abs(c) > CORR_REPORTED:
                    corr.append({"a": names[i], "b": names[j], "corr": c})
    effects = {}
    i0 = 0
    for spec, _, base in stack.items:
        p = len(spec.fit)
        sl = slice(i0, i0 + p)
        i0 += p
        th, C = theta[sl], C_th[sl, sl]
        pars = _flat(spec.params(th, base))
        grads = _gradients(spec, base, th, stack.step[sl])
        ij, ib, iu, std = {}, {}, {}, {}
        for k, g in grads.items():
            s = math.sqrt(max(float(g @ C @ g), 0.0))
            std[k] = s
            ij[k] = [pars[k] - Z95 * s, pars[k] + Z95 * s]
            iu[k] = list(ij[k])
            if boot_th is not None:
                vals = np.array([_flat(spec.params(b[sl], base))[k] for b in boot_th])
                ib[k] = [float(np.percentile(vals, 2.5)), float(np.percentile(vals, 97.5))]
                iu[k] = [min(ij[k][0], ib[k][0]), max(ij[k][1], ib[k][1])]
        uu = u[sl]
        at_bound = bool(np.any(uu - stack.lo[sl] < AT_BOUND_U)
                        or np.any(stack.hi[sl] - uu < AT_BOUND_U))
        reasons = []
        if at_bound:
            which = [f"{n} = {t:.4g}" for n, t, a, b, q in zip(
                spec.fit, th, stack.lo[sl], stack.hi[sl], uu)
                if q - a < AT_BOUND_U or b - q < AT_BOUND_U]
            reasons.append("at its bound (" + ", ".join(which) + ")")
        covers = False
        if spec.name not in no_effect_exempt:
            # the no-effect value theta = 0 inside the 95 % region (Jacobian or bootstrap)
            q = chi2.ppf(0.95, p)
            d2 = [float(th @ np.linalg.pinv(C) @ th)] if np.any(C) else [0.0]
            if boot_th is not None:
                Cb = np.atleast_2d(np.cov(boot_th[:, sl].T))
                if np.any(Cb):
                    d2.append(float(th @ np.linalg.pinv(Cb) @ th))
            covers = bool(min(d2) < q)
            if covers:
                reasons.append("its 95 % interval covers the no-effect value 0")
        physical = True
        if spec.name == "aero_uplift" and pars["coefficient_N_s2_m2"] < 0:
            physical = False
            reasons.append(f"a negative uplift coefficient ({pars['coefficient_N_s2_m2']:.4g} "
                           "N s^2/m^2, a force pushing the head down) is not aerodynamic "
                           "uplift")
        effects[spec.key] = {"interval": iu, "interval_jacobian": ij,
                             "interval_bootstrap": ib or None, "std": std,
                             "at_bound": at_bound, "covers_no_effect": covers,
                             "physical": physical, "reasons": reasons}
    return {"effects": effects, "correlations": corr}


__all__ = ["assess", "coordinate_names", "CORR_REPORTED", "N_BOOT", "SEGMENTS"]
