"""Identification (paper section 4.3) against the paper's figures and against itself."""

from __future__ import annotations

import numpy as np
import pytest
from support.pantograph_paper_reference import PAPER

from pantograph_fmu import identify as idf

T10 = np.array(PAPER["table10"], dtype=float)


@pytest.fixture(scope="module")
def result():
    return idf.identify()


def test_design_is_a_ccd_with_table4_levels():
    X = idf.ccd_design()
    assert X.shape == (25, 4)
    assert np.all(np.abs(X[:16]) == 1) and len({tuple(r) for r in X[:16]}) == 16
    assert np.all(X[16] == 0)
    assert sorted(np.abs(X[17:]).max(axis=1)) == [1.414] * 8
    # Factorial corners and the centre are exactly Table 10's rows 1-17.
    assert np.allclose(idf.to_physical(X[:17]), T10[:17, :4])
    # The '-' axial points too (Table 10 prints the '+' ones at +2.414 coded).
    assert np.allclose(idf.to_physical(X[17::2]), T10[17::2, :4], rtol=1e-6)
    assert not np.allclose(idf.to_physical(X[18::2]), T10[18::2, :4], rtol=1e-2)


def test_analytic_peaks_agree_with_table10(result):
    """Our Y from the analytic Eq. 27 peaks vs the paper's simulated peaks at the same
    points (rows 1-17). The paper's own ANOVA (Table 11) says how closely any smooth
    function of the four parameters can follow its Y: its quadratic surface leaves a
    residual mean square ss_residual / dof_residual = 1.0 / 10, a scatter sigma = 0.32 Hz of
    the simulated Y about a smooth surface. Our Y is smooth, so over n = 17 points the
    difference may have an rms up to sigma and a mean up to zero, each plus two standard
    errors of their estimates (sigma/sqrt(2n) and sigma/sqrt(n)). Measured: rms 0.29 Hz,
    mean -0.04 Hz; run 5 is the one outlier (1.05 Hz): see docs/pantograph.md."""
    ours = np.array([r["Y_true"] for r in result["design"][:17]])
    d = ours - T10[:17, 4]
    t11 = PAPER["table11"]
    sigma = np.sqrt(t11["ss_residual"] / (t11["dof_total"] - 14))  # 14 regression terms
    n = len(d)
    assert abs(d.mean()) < 2 * sigma / np.sqrt(n)
    assert np.sqrt(np.mean(d**2)) < sigma * (1 + 2 / np.sqrt(2 * n))
    assert np.corrcoef(ours, T10[:17, 4])[0, 1] > 0.6


def test_fit_of_table10_own_y_reproduces_eq29_and_table11():
    """With the nominal +-1.414 coding, an OLS quadratic of Table 10's Y gives Eq. 29's
    printed coefficients (4 decimals, up to the sign of m2 lost in the extraction) and
    Table 11's sums of squares (2 decimals): the paper's procedure is what we implement."""
    s = idf.fit_surface(idf.ccd_design(), T10[:, 4])
    c = s.coefficients()
    for name, ref in PAPER["eq29"].items():
        val = abs(c[name]) if name == "m2" else c[name]
        ref = abs(ref) if name == "m2" else ref
        assert val == pytest.approx(ref, abs=1.5e-4), name  # printed to 4 decimals
    t11 = PAPER["table11"]
    assert s.ss_total == pytest.approx(t11["ss_total"], abs=0.006)
    assert s.ss_regression == pytest.approx(t11["ss_regression"], abs=0.006)
    assert s.ss_residual == pytest.approx(t11["ss_residual"], abs=0.006)
    assert s.dof_total == t11["dof_total"] and s.dof_regression == 14 and s.dof_residual == 10


def test_surface_fit_and_anova_are_consistent(result):
    X = idf.ccd_design()
    Y = np.array([r["Y_true"] for r in result["design"]])
    s = idf.fit_surface(X, Y)
    a = result["anova"]
    assert a["regression"]["ss"] + a["residual"]["ss"] == pytest.approx(a["total"]["ss"])
    assert a["total"]["ss"] == pytest.approx(np.sum((Y - Y.mean())**2))
    assert a["r2"] == pytest.approx(1 - a["residual"]["ss"] / a["total"]["ss"])
    # A full quadratic must reproduce an exact quadratic exactly.
    rng = np.random.default_rng(0)
    c = rng.standard_normal(15)
    s2 = idf.fit_surface(X, idf.quadratic_terms(X) @ c)
    assert np.allclose(s2.coef, c, atol=1e-12)
    assert s.predict(X[:1])[0] == pytest.approx(
        sum(v * t for v, t in zip(result["coefficients"].values(),
                                  idf.quadratic_terms(X[:1])[0])))


def test_sqp_optimum_minimises_the_surface_in_the_box(result):
    X = idf.ccd_design()
    Y = np.array([r["Y_true"] for r in result["design"]])
    s = idf.fit_surface(X, Y)
    xs = np.array(result["surface_optimum"]["coded"])
    assert np.all(np.abs(xs) <= 1 + 1e-12)
    grid = np.stack(np.meshgrid(*[np.linspace(-1, 1, 9)] * 4), -1).reshape(-1, 4)
    assert s.predict(xs)[0] <= s.predict(grid).min() + 1e-9
    # The true Y at the surface optimum is the model's, and the surface is an approximation.
    so = result["surface_optimum"]
    assert so["Y_true"] == pytest.approx(idf.objective(idf.to_physical(xs)))
    assert so["Y_true"] < result["centre"]["Y_true"]


def test_direct_optimum_beats_surface_and_paper_optimum(result):
    d = result["direct_optimum"]
    t5 = PAPER["table5"]
    paper_y = idf.objective([t5[n] for n in idf.VARIABLES])
    assert d["Y_true"] < result["surface_optimum"]["Y_true"]
    assert d["Y_true"] < paper_y
    assert np.all(np.abs(d["coded"]) <= 1 + 1e-12)
    # Y at the optimum: the true-model value, and a local minimum (no better neighbour).
    xd = np.array(d["coded"])
    for j in range(4):
        for s in (-0.02, 0.02):
            x = xd.copy()
            x[j] = np.clip(x[j] + s, -1, 1)
            assert idf.objective(idf.to_physical(x)) >= d["Y_true"] - 1e-6


def test_paper_optimum_peaks_match_the_analytic_recomputation():
    """Eq. 27's peaks at the paper's optimum are 6.46 / 10.07 Hz (docs/references/paper.md,
    section 4.3; Table 6 gives 6.5 / 9.95 from the paper's simulation): to 0.01 Hz, the two
    decimals given there."""
    t5 = PAPER["table5"]
    f1, f2 = idf.peaks([t5[n] for n in idf.VARIABLES])
    assert f1 == pytest.approx(6.46, abs=0.01) and f2 == pytest.approx(10.07, abs=0.01)
    assert f1 == pytest.approx(PAPER["table6"]["optimum"][0], abs=0.1)
    assert f2 == pytest.approx(PAPER["table6"]["optimum"][1], abs=0.15)


def test_sensitivities_match_a_coarser_difference(result):
    sens = result["sensitivities"]["direct_optimum"]
    x = idf.to_physical(result["direct_optimum"]["coded"])
    for j, n in enumerate(idf.VARIABLES):
        d = 1e-2 * idf.HALF_RANGE[j]
        xp, xm = x.copy(), x.copy()
        xp[j] += d
        xm[j] -= d
        g = (np.array(idf.peaks(xp)) - np.array(idf.peaks(xm))) / (2 * d)
        # O(step^2) truncation at a 1 % step: agreement to ~1e-3 relative.
        assert sens[n]["df1_per_unit"] == pytest.approx(g[0], rel=2e-3, abs=1e-9)
        assert sens[n]["df2_per_unit"] == pytest.approx(g[1], rel=2e-3, abs=1e-9)
        assert sens[n]["df1_per_coded"] == pytest.approx(g[0] * idf.HALF_RANGE[j], rel=2e-3)
    # Heavier masses lower both peaks; a stiffer k2 raises both.
    for n in ("m1", "m3"):
        assert sens[n]["df1_per_unit"] < 0 and sens[n]["df2_per_unit"] < 0
    assert sens["k2"]["df1_per_unit"] > 0 and sens["k2"]["df2_per_unit"] > 0
