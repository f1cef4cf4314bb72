"""Parameter identification of the 3-DOF pantograph (docs/references/paper.md, section 4.3).

Design variables m1, m2, k2, m3 (Table 4 levels), the others fixed (c1 = 30, c2 = 0,
c3 = 64.9 N*s/m, k1 = 12 340 N/m, k3 = 0). Objective: ``Y = |f1 - 6.5| + |f2 - 10.0|`` (Hz)
from the analytic receptance peaks (Eq. 27) -- the paper took its peaks from a simulation.

Steps: a 25-run central composite design (16 factorial corners, centre, 8 axial points at
+-alpha coded), a full quadratic response surface in coded variables fitted by least squares
(15 coefficients), its ANOVA, SQP (SLSQP) on the surface within the coded box [-1, 1]^4,
and a check of that optimum on the true model. Beyond the paper: a direct optimisation of
the true Y (Nelder-Mead within the Table 4 bounds) and the peaks' sensitivities.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations

import numpy as np
from scipy import optimize, stats

from .model import PantographParams, receptance_peaks

VARIABLES = ("m1", "m2", "k2", "m3")
UNITS = {"m1": "kg", "m2": "kg", "k2": "N/m", "m3": "kg"}
CENTRE = np.array([8.5, 10.5, 13600.0, 14.0])  # Table 4, level 0
HALF_RANGE = np.array([2.5, 1.5, 1400.0, 4.0])  # Table 4, level +1 minus level 0
FIXED = dict(k1=12340.0, k3=0.0, c1=30.0, c2=0.0, c3=64.9)  # section 4.3
TARGET_HZ = (6.5, 10.0)  # the test's two peaks (Table 6)
ALPHA = 1.414  # axial distance (coded), as the paper states

# Run order of the paper's Table 10 (factorial part), coded signs of (m1, m2, k2, m3), so
# that run i here is run i there.
_FACTORIAL_ORDER = [
    (-1, -1, -1, -1), (-1, -1, -1, 1), (-1, -1, 1, -1), (-1, -1, 1, 1),
    (-1, 1, -1, -1), (-1, 1, -1, 1), (-1, 1, 1, -1), (-1, 1, 1, 1),
    (1, 1, 1, 1), (1, 1, 1, -1), (1, 1, -1, 1), (1, 1, -1, -1),
    (1, -1, 1, 1), (1, -1, 1, -1), (1, -1, -1, 1), (1, -1, -1, -1),
]


def to_physical(x_coded) -> np.ndarray:
    """Coded -> physical (kg, kg, N/m, kg)."""
    return CENTRE + HALF_RANGE * np.asarray(x_coded, dtype=float)


def to_coded(x_phys) -> np.ndarray:
    return (np.asarray(x_phys, dtype=float) - CENTRE) / HALF_RANGE


def params_of(x_phys) -> PantographParams:
    m1, m2, k2, m3 = (float(v) for v in x_phys)
    return PantographParams(m1=m1, m2=m2, k2=k2, m3=m3, **FIXED)


def peaks(x_phys) -> tuple[float, float]:
    """Receptance peaks (Hz) at physical design values."""
    return receptance_peaks(params_of(x_phys))


def objective(x_phys) -> float:
    """``Y = |f1 - 6.5| + |f2 - 10.0|`` (Hz) at physical design values."""
    f1, f2 = peaks(x_phys)
    return abs(f1 - TARGET_HZ[0]) + abs(f2 - TARGET_HZ[1])


def ccd_design(alpha: float = ALPHA) -> np.ndarray:
    """The 25 coded runs: Table 10's factorial order, the centre, then axial points
    (-alpha, +alpha) for m1, m2, k2, m3 in turn. Shape (25, 4)."""
    rows = [list(r) for r in _FACTORIAL_ORDER] + [[0, 0, 0, 0]]
    for j in range(4):
        for s in (-alpha, alpha):
            r = [0.0] * 4
            r[j] = s
            rows.append(r)
    return np.array(rows, dtype=float)


def term_names() -> list[str]:
    """Names of the 15 surface terms, in coefficient order."""
    lin = list(VARIABLES)
    quad = [f"{v}^2" for v in VARIABLES]
    inter = [f"{a}*{b}" for a, b in combinations(VARIABLES, 2)]
    return ["1", *lin, *quad, *inter]


def quadratic_terms(Xc) -> np.ndarray:
    """Regressor matrix (n, 15) of the full quadratic in coded variables."""
    X = np.atleast_2d(np.asarray(Xc, dtype=float))
    cols = [np.ones(len(X))] + [X[:, j] for j in range(4)] + [X[:, j] ** 2 for j in range(4)]
    cols += [X[:, a] * X[:, b] for a, b in combinations(range(4), 2)]
    return np.column_stack(cols)


@dataclass(frozen=True)
class Surface:
    """A fitted quadratic response surface and its ANOVA (Table 11's layout)."""

    coef: np.ndarray
    names: list[str]
    ss_regression: float
    ss_residual: float
    ss_total: float
    dof_regression: int
    dof_residual: int
    dof_total: int
    f_value: float
    p_value: float
    r2: float

    def predict(self, Xc) -> np.ndarray:
        return quadratic_terms(Xc) @ self.coef

    def coefficients(self) -> dict[str, float]:
        return {n: float(c) for n, c in zip(self.names, self.coef)}

    def anova(self) -> dict:
        ms_r = self.ss_regression / self.dof_regression
        ms_e = self.ss_residual / self.dof_residual if self.dof_residual else float("nan")
        return {"regression": {"ss": self.ss_regression, "dof": self.dof_regression,
                               "ms": ms_r, "F": self.f_value, "p": self.p_value},
                "residual": {"ss": self.ss_residual, "dof": self.dof_residual, "ms": ms_e},
                "total": {"ss": self.ss_total, "dof": self.dof_total},
                "r2": self.r2}


def fit_surface(Xc, Y) -> Surface:
    """Least-squares quadratic surface of ``Y`` over coded design ``Xc`` (n, 4)."""
    A = quadratic_terms(Xc)
    Y = np.asarray(Y, dtype=float)
    coef, *_ = np.linalg.lstsq(A, Y, rcond=None)
    yhat = A @ coef
    sst = float(np.sum((Y - Y.mean()) ** 2))
    sse = float(np.sum((Y - yhat) ** 2))
    ssr = sst - sse
    n, k = A.shape
    dof_r, dof_e = k - 1, n - k
    F = (ssr / dof_r) / (sse / dof_e) if dof_e > 0 and sse > 0 else float("inf")
    p = float(stats.f.sf(F, dof_r, dof_e)) if np.isfinite(F) else 0.0
    return Surface(coef=coef, names=term_names(), ss_regression=ssr, ss_residual=sse,
                   ss_total=sst, dof_regression=dof_r, dof_residual=dof_e, dof_total=n - 1,
                   f_value=float(F), p_value=p, r2=ssr / sst)


def minimise_surface(surface: Surface, bound: float = 1.0) -> np.ndarray:
    """SQP (SLSQP) on the surface within the coded box ``[-bound, bound]^4``.

    The quadratic need not be convex, so SLSQP starts from every factorial corner and the
    centre and the lowest prediction wins. Returns the coded optimum.
    """
    starts = [np.array(r, float) * bound * 0.999 for r in _FACTORIAL_ORDER] + [np.zeros(4)]
    best = None
    for x0 in starts:
        res = optimize.minimize(lambda x: float(surface.predict(x)[0]), x0, method="SLSQP",
                                bounds=[(-bound, bound)] * 4,
                                jac=lambda x: _surface_grad(surface, x),
                                options={"ftol": 1e-12, "maxiter": 200})
        if best is None or res.fun < best.fun:
            best = res
    return np.clip(best.x, -bound, bound)


def _surface_grad(surface: Surface, x) -> np.ndarray:
    c = surface.coef
    g = c[1:5] + 2 * c[5:9] * x
    for (a, b), cab in zip(combinations(range(4), 2), c[9:]):
        g[a] += cab * x[b]
        g[b] += cab * x[a]
    return g


def direct_optimum(starts_coded, bound: float = 1.0) -> tuple[np.ndarray, float]:
    """Minimise the TRUE Y (no surface) within the coded box, Nelder-Mead (Y is not smooth:
    it has |.| kinks) from each start; returns the best coded point and its Y."""
    best_x, best_y = None, np.inf
    for x0 in starts_coded:
        x0 = np.clip(np.asarray(x0, float), -bound, bound)
        res = optimize.minimize(lambda x: objective(to_physical(x)), x0, method="Nelder-Mead",
                                bounds=[(-bound, bound)] * 4,
                                options={"xatol": 1e-7, "fatol": 1e-9, "maxiter": 4000,
                                         "initial_simplex": _simplex(x0, bound)})
        if res.fun < best_y:
            best_x, best_y = np.clip(res.x, -bound, bound), float(res.fun)
    return best_x, best_y


def _simplex(x0, bound: float) -> np.ndarray:
    """A starting simplex of 0.25 coded units, stepping inward at the box faces."""
    pts = [x0]
    for j in range(4):
        x = x0.copy()
        x[j] += 0.25 if x0[j] + 0.25 <= bound else -0.25
        pts.append(x)
    return np.array(pts)


def sensitivities(x_phys, rel_step: float = 1e-4) -> dict[str, dict[str, float]]:
    """Central finite differences of (f1, f2) with respect to each design variable.

    Returns per variable ``df1_per_unit`` and ``df2_per_unit`` (Hz per kg or per N/m) and
    ``df1_per_coded``, ``df2_per_coded`` (Hz per coded unit = per half-range of Table 4).
    The step is ``rel_step`` of the half range: the peaks are smooth in the parameters and
    located to ~1e-9 Hz, so the truncation (~step^2) and noise (~1e-9/step) errors are both
    far below the figures' 4 digits.
    """
    x = np.asarray(x_phys, dtype=float)
    out = {}
    for j, name in enumerate(VARIABLES):
        d = rel_step * HALF_RANGE[j]
        xp, xm = x.copy(), x.copy()
        xp[j] += d
        xm[j] -= d
        fp, fm = np.array(peaks(xp)), np.array(peaks(xm))
        g = (fp - fm) / (2 * d)
        out[name] = {"df1_per_unit": float(g[0]), "df2_per_unit": float(g[1]),
                     "df1_per_coded": float(g[0] * HALF_RANGE[j]),
                     "df2_per_coded": float(g[1] * HALF_RANGE[j])}
    return out


def _point(xc) -> dict:
    xp = to_physical(xc)
    f1, f2 = peaks(xp)
    return {"coded": [float(v) for v in xc],
            "physical": {n: float(v) for n, v in zip(VARIABLES, xp)},
            "Y_true": abs(f1 - TARGET_HZ[0]) + abs(f2 - TARGET_HZ[1]),
            "f1_hz": f1, "f2_hz": f2}


def identify(alpha: float = ALPHA, *, map_fn=None) -> dict:
    """The whole section 4.3 procedure and the extras; a JSON-ready dict.

    Keys: ``design`` (runs with coded and physical values, peaks and Y), ``coefficients``,
    ``anova``, ``surface_optimum`` (coded, physical, surface-predicted Y, true Y, peaks),
    ``centre`` (the unidentified starting model), ``direct_optimum`` and ``sensitivities``
    (at the surface optimum and at the direct optimum).

    ``map_fn(fn, items) -> [fn(item) for item in items]`` runs the design's evaluations
    (default: here, one after another); ``pcsim identify --workers/--scheduler`` passes
    ``orchestrator.distributed.map_values`` to run them on a Dask cluster. Each item is a
    list of 4 coded values and each result a plain dict, so they can cross the wire.
    """
    Xc = ccd_design(alpha)
    evaluate = map_fn or (lambda fn, items: [fn(x) for x in items])
    runs = evaluate(_point, [[float(v) for v in xc] for xc in Xc])
    Y = []
    for i, pt in enumerate(runs):
        pt["run"] = i + 1
        Y.append(pt["Y_true"])
    Y = np.array(Y)
    surf = fit_surface(Xc, Y)
    xs = minimise_surface(surf)
    sopt = _point(xs)
    sopt["Y_surface"] = float(surf.predict(xs)[0])
    # Direct optimisation from the three best design points inside (or clipped to) the box.
    order = np.argsort(Y)
    starts = [Xc[i] for i in order[:3]] + [xs]
    xd, yd = direct_optimum(starts)
    dopt = _point(xd)
    return {
        "variables": list(VARIABLES), "units": UNITS, "fixed": FIXED,
        "target_hz": list(TARGET_HZ), "alpha": alpha,
        "design": runs,
        "coefficients": surf.coefficients(),
        "anova": surf.anova(),
        "surface_optimum": sopt,
        "centre": _point(np.zeros(4)),
        "direct_optimum": dopt,
        "sensitivities": {"surface_optimum": sensitivities(to_physical(xs)),
                          "direct_optimum": sensitivities(to_physical(xd))},
    }
