"""Priors of the effects with many coordinates: a smoothness prior on a wire height profile,
a ridge on per-dropper length errors. Each is a set of penalty rows appended to the fit's
residual, ``sqrt(w) * P (theta - c)``, of a weight ``w`` chosen from the data.

- ``second_difference`` (a height profile, ``wire_irregularity[profile ...]``): ``P`` the
  second differences of the B-spline coefficients (a profile's curvature), plus a ridge of
  ``NULL_RIDGE`` times the weight on the coefficients themselves: the second difference
  leaves the constant and linear profiles unpenalised, and a height offset or a slope over
  the stretch is all but invisible in the contact force, so the data do not fix them
  either; the ridge keeps them near zero;
- ``ridge`` (each dropper its own length error, ``dropper_lengths``): ``P`` the identity,
  ``c`` zero: each dropper's own error on top of the pattern repeated in every span (when
  one is kept), so the prior pulls each dropper toward that pattern.

**The weight rule** (:func:`choose_weight`): on the screening surrogate (the residual linear
in the coordinates, ``r0 + J u``), the weight of a log-spaced grid whose penalised fit on the
training folds predicts the held-out folds best, pooled. The folds are the selection's own
(each run in turn): runs at other speeds are independent records of the same line, so, unlike
generalised cross-validation, this does not assume the rows' noise independent (a 200 Hz
record low-passed at 20 Hz has about five rows per independent sample).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import lsq_linear

from orchestrator.coupling.effects import second_difference

NULL_RIDGE = 1e-3  # the ridge on a profile's coefficients, relative to its curvature weight
# the weight grid, relative to trace(J'J) / trace(P'P) (the data's and the prior's scale)
WEIGHT_GRID = tuple(10.0 ** k for k in np.arange(-6.0, 3.01, 0.5))


def penalty_matrix(spec) -> tuple[np.ndarray, np.ndarray]:
    """(P, c) of ``spec``'s prior in its fitted coordinates theta: rows ``P (theta - c)``
    (unweighted); empty for an effect without a prior."""
    p = len(spec.fit)
    if spec.penalty == "second_difference":
        P = np.vstack([second_difference(p), np.sqrt(NULL_RIDGE) * np.eye(p)])
        return P, np.zeros(p)
    if spec.penalty == "ridge":
        return np.eye(p), np.zeros(p)
    return np.zeros((0, p)), np.zeros(p)


def stack_prior(stack) -> tuple[np.ndarray, np.ndarray]:
    """The weighted prior rows of a fit's stack in its scaled coordinates u
    (theta = start + u step): ``(A, b)`` with rows ``A u + b``; no rows without a prior."""
    blocks, rhs = [], []
    n_u = len(stack.step)
    i = 0
    for spec, _, _ in stack.items:
        p = len(spec.fit)
        w = float(getattr(spec, "penalty_weight", 0.0))
        if getattr(spec, "penalty", "") and w > 0:
            P, c = penalty_matrix(spec)
            A = np.zeros((len(P), n_u))
            A[:, i:i + p] = np.sqrt(w) * P * stack.step[i:i + p][None, :]
            blocks.append(A)
            rhs.append(np.sqrt(w) * P @ (stack.start[i:i + p] - c))
        i += p
    if not blocks:
        return np.zeros((0, n_u)), np.zeros(0)
    return np.vstack(blocks), np.concatenate(rhs)


def prior_rows(stack, u: np.ndarray) -> np.ndarray:
    """The weighted prior rows at ``u`` (appended to the residual by the fit)."""
    A, b = stack_prior(stack)
    return A @ u + b


def penalised_step(J: np.ndarray, r: np.ndarray, stack, u: np.ndarray, rows=None
                   ) -> np.ndarray:
    """The bounded Gauss-Newton step from ``u`` minimising ``|r + J du|^2`` over ``rows``
    (all when None) plus the prior's rows at ``u + du``."""
    rows = np.ones(len(r), dtype=bool) if rows is None else rows
    A, b = stack_prior(stack)
    JJ = np.vstack([J[rows], A])
    rr = np.concatenate([r[rows], A @ u + b])
    return lsq_linear(JJ, -rr, bounds=(stack.lo - u, stack.hi - u)).x


def choose_weight(J: np.ndarray, r0: np.ndarray, P_u: np.ndarray, p0: np.ndarray,
                  masks: list[np.ndarray], lo: np.ndarray, hi: np.ndarray
                  ) -> tuple[float, list[tuple[float, float]]]:
    """The prior's weight by the held-out folds (module docstring): for each ``w`` of
    :data:`WEIGHT_GRID` (times the scale), ``u_w`` minimises ``|r0 + J u|^2`` over the
    training rows plus ``w |P_u u + p0|^2`` within the bounds, scored by the held-out rows'
    ``|r0 + J u_w|^2`` pooled over the folds. Returns the best weight and the (weight,
    held-out RMS) of the grid."""
    tJ = float(np.sum(J * J))
    tP = float(np.sum(P_u * P_u))
    scale = tJ / tP if tP > 0 else 1.0
    table = []
    for g in WEIGHT_GRID:
        w = g * scale
        ss, n = 0.0, 0
        for m in masks:
            tr = ~m
            A = np.vstack([J[tr], np.sqrt(w) * P_u])
            b = np.concatenate([r0[tr], np.sqrt(w) * p0])
            u = lsq_linear(A, -b, bounds=(lo, hi)).x
            ss += float(np.sum((r0[m] + J[m] @ u) ** 2))
            n += int(m.sum())
        table.append((w, float(np.sqrt(ss / max(n, 1)))))
    best = min(table, key=lambda q: q[1])
    return best[0], table


__all__ = ["penalty_matrix", "stack_prior", "prior_rows", "penalised_step", "choose_weight",
           "NULL_RIDGE", "WEIGHT_GRID"]
