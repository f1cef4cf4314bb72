"""The banded kernels by segments of rows (catenary_fe/kernels.py, "variable band"): a line
with an overlap pays the overlap's half-bandwidth 9 only on the overlap's rows.

The segment table is read off the factor's and the matrices' exact zeros; it must follow
the assembled matrices' couplings (the factor fills only inside their envelope), the
paper's line must keep its one segment of width 5 (the
code path it always ran), and the segmented sweeps must agree with LAPACK's and with the
whole-width kernels to the round-off of a backward-stable solve."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.linalg.lapack import dpbtrs

from catenary_fe import kernels
from catenary_fe.dynamic import Stepper
from catenary_fe.model import build_model
from catenary_fe.params import OverlapParams
from catenary_fe.static import solve_static
from orchestrator.scenario.load import load_scenario

EPS = np.finfo(float).eps
needs_numba = pytest.mark.skipif(not kernels.available(), reason="numba not installed")


@pytest.fixture(scope="module")
def paper():
    return load_scenario(None)


@pytest.fixture(scope="module")
def overlap(paper):
    """The paper's wires in 7 spans, a 3-span overlap from span 3, its static state, and a
    stepper on it (0.25 m, 0.25 ms, trapezoidal: set explicitly)."""
    cat = dataclasses.replace(paper.catenary, n_spans=7, element_length_m=0.25,
                              overlap=OverlapParams(first_span=3, n_spans=3))
    model = build_model(cat)
    st = solve_static(model)
    return model, st


def _whole(solver) -> None:
    """One segment at the stored width over every row: the kernels as they ran before."""
    n = solver.n
    solver.segments = (np.array([0, n]), np.array([solver.Lb.shape[1]]))
    solver.m_segments = (np.array([0, n]), np.array([solver.Dm.shape[0] - 1]))


def _cond(ab: np.ndarray) -> float:
    """cond_2 of the symmetric positive definite band matrix in upper storage ``ab``."""
    n = ab.shape[1]
    lo = sla.eigvals_banded(ab, select="i", select_range=(0, 0))[0]
    hi = sla.eigvals_banded(ab, select="i", select_range=(n - 1, n - 1))[0]
    return hi / lo


def test_segment_table_from_row_widths():
    """Each row gets the narrowest unrolled width (5, 7, 9) that covers it; a short run
    joins its wider neighbour; a short run wider than both stays its own segment; widths
    beyond the storage are refused."""
    need = np.array([5] * 100 + [9] * 50 + [5] * 100)
    s, w = kernels.band_segments(need, 9)
    assert s.tolist() == [0, 100, 150, 250] and w.tolist() == [5, 9, 5]
    # 4, 6 and 8 round up to 5, 7 and 9; 3 rows of 6 between a 5 and a 9 join the 9
    need = np.array([4, 5] * 50 + [6] * 3 + [8, 9] * 40)
    s, w = kernels.band_segments(need, 9, min_rows=32)
    assert s.tolist() == [0, 100, 183] and w.tolist() == [5, 9]
    # a lone wide row (a stitch wire of one element) is a segment of its own
    need = np.array([5] * 60 + [7] * 2 + [5] * 60)
    s, w = kernels.band_segments(need, 7, min_rows=32)
    assert s.tolist() == [0, 60, 62, 122] and w.tolist() == [5, 7, 5]
    # no unrolled width fits a band of 11: the general loops at the stored width
    s, w = kernels.band_segments(np.array([5] * 40 + [11] * 40), 11)
    assert w.tolist() == [5, 11]
    # all rows one width: one segment (the whole-width kernels)
    s, w = kernels.band_segments(np.full(10, 5), 5)
    assert s.tolist() == [0, 10] and w.tolist() == [5]
    with pytest.raises(ValueError, match="beyond the stored 7"):
        kernels.band_segments(np.array([5, 9]), 7)


def test_row_widths_read_every_nonzero():
    """A nonzero beyond the narrow width, planted anywhere, widens both rows it couples:
    the table is read off the zeros, not assumed."""
    n, kd = 200, 9
    Lb = np.zeros((n, kd))
    Lb[:, :5] = 1.0  # width 5 everywhere ...
    Lb[120, 7] = 1e-300  # ... but V[120, 128], however small
    need = kernels.factor_row_widths(Lb)
    assert need[120] == 8 and need[128] == 8  # the backward row and the forward column
    assert np.all(np.delete(need, [120, 128]) == 5)
    s, w = kernels.band_segments(need, kd)
    wide = {int(r) for a, b, x in zip(s[:-1], s[1:], w) if x >= 8 for r in range(a, b)}
    assert {120, 128} <= wide
    D = np.zeros((kd + 1, n))
    D[:6] = 1.0
    D[9, 30] = -2.0  # A[30, 39]
    need = kernels.diagonal_row_widths(D)
    assert need[30] == 9 and need[39] == 9 and np.all(np.delete(need, [30, 39]) == 5)


@needs_numba
def test_paper_line_runs_one_segment_of_width_5(paper):
    """The paper's line: one segment of width 5 for the sweeps and for the mass matrix,
    so its steps run exactly the whole-width kernels."""
    cat = dataclasses.replace(paper.catenary, element_length_m=0.25)
    model = build_model(cat)
    s = Stepper(model, 2.5e-4, contact=paper.contact, integrator="trapezoidal")
    for starts, widths in (s._kern.segments, s._kern.m_segments):
        assert starts.tolist() == [0, model.n_dof] and widths.tolist() == [5]


@needs_numba
def test_overlap_table_follows_the_assembled_couplings(overlap, paper):
    """Width 9 exactly on the rows from the first to the last that the assembled matrices
    couple more than 5 apart (the overlap's 8-DOF nodes: w_m(j) to theta_m(j+1) is 9
    apart), width 5 elsewhere: the factor fills only inside that envelope. The same for
    the mass matrix."""
    model, st = overlap
    A = (model.K + model.M).tocoo()
    far = np.abs(A.row - A.col) > 5
    rows = np.concatenate([A.row[far], A.col[far]])
    expect = [0, int(rows.min()), int(rows.max()) + 1, model.n_dof]
    dm = model.mesh.dofmap
    first = min(w.first_node for w in dm.extra)
    assert expect[1] == dm.base[first]  # the overlap's first node
    s = Stepper(model, 2.5e-4, st.u, contact=paper.contact, integrator="trapezoidal")
    for starts, widths in (s._kern.segments, s._kern.m_segments):
        assert starts.tolist() == expect and widths.tolist() == [5, 9, 5]


@needs_numba
def test_segmented_solves_equal_lapack_to_round_off(overlap, paper):
    """On the overlap line's factor, the whole-line solve and window solves across each
    segment boundary against LAPACK's (the window: the factor's slice): within 4 (kd+1)
    eps cond_2(A0) max|x| (both backward stable), as the whole-width kernels are
    (tests/test_kernels.py); and the segmented right-hand side against the sparse
    product, within (2 kd + 2) eps of the terms' magnitudes row by row."""
    model, st = overlap
    s = Stepper(model, 2.5e-4, st.u, contact=paper.contact, integrator="trapezoidal")
    kd = s._cb.shape[0] - 1
    A0 = ((4.0 / s.dt**2) * s.M + (2.0 / s.dt) * s.C + model.K).tocsr()
    ab = np.zeros_like(s._cb)
    for k in range(kd + 1):
        ab[kd - k, k:] = A0.diagonal(k)
    bound = 4 * (kd + 1) * EPS * _cond(ab)
    rng = np.random.default_rng(5)
    b = rng.standard_normal(model.n_dof)
    ref, info = dpbtrs(s._cb, b, lower=0)
    assert info == 0
    x = s._kern.solve(b)
    assert np.max(np.abs(x - ref)) <= bound * np.max(np.abs(ref))
    cuts = s._kern.segments[0][1:-1]
    assert len(cuts) == 2
    for c in cuts:
        for d0, d1 in ((c - 200, c + 200), (c - 3, c + 150), (c - 150, c + 2)):
            w = rng.standard_normal(d1 - d0)
            wref, info = dpbtrs(s._cb[:, d0:d1], w, lower=0)
            assert info == 0
            got = s._kern.solve_window(d0, w.copy())
            assert np.max(np.abs(got - wref)) <= bound * np.max(np.abs(wref))
    f, r = rng.standard_normal(model.n_dof), rng.standard_normal(model.n_dof)
    out = np.empty(model.n_dof)
    s._kern.rhs(f, r, r, out)
    M = s.M.tocsr()
    scale = np.abs(f) + abs(M) @ np.abs(r)
    assert np.all(np.abs(out - (f + M @ r)) <= (2 * kd + 2) * EPS * scale)


@needs_numba
def test_overlap_run_segmented_equals_whole_band_to_round_off(overlap, paper):
    """A held head run across the pick-up of section B's wire at 250 km/h (the contact
    windows straddling the table's first cut), with the segment tables and with one
    segment at width 9 (the kernels as they ran before): the same wire forces and
    displacements, within n_steps * 4 (kd+1) eps cond_2(A0) of their size, the bound of
    the solve's round-off accumulated step by step (tests/test_kernels.py)."""
    model, st = overlap
    runs = []
    for whole in (False, True):
        s = Stepper(model, 2.5e-4, st.u, contact=paper.contact, integrator="trapezoidal")
        if whole:
            _whole(s._kern)
        else:
            assert len(s._kern.segments[1]) == 3
        x0, v = 140.0, 250 / 3.6
        z0 = s.wire_z(150.0) + 145.0 / paper.contact.stiffness_N_m
        W = []
        n_steps = 600
        for k in range(1, n_steps + 1):  # 10 m: from 140 m, across 150 m where B comes down
            s.step(x0 + v * k * 2.5e-4, z0, 0.0)
            W.append(s.last_wire_forces[0])
        runs.append((np.array(W), s.u.copy(), s.active_set_failures))
    (Wa, ua, fa), (Wb, ub, fb) = runs
    assert np.max(Wa[:, 1]) > 50 and np.max(Wa[:, 0]) > 50  # both wires met
    assert not np.array_equal(ua, ub)  # the two paths really differ (round-off)
    kd = 9
    A0 = ((4.0 / 2.5e-4**2) * s.M + (2.0 / 2.5e-4) * s.C + model.K).tocsr()
    ab = np.zeros((kd + 1, model.n_dof))
    for k in range(kd + 1):
        ab[kd - k, k:] = A0.diagonal(k)
    bound = n_steps * 4 * (kd + 1) * EPS * _cond(ab)
    assert fa == fb
    assert np.max(np.abs(Wa - Wb)) <= bound * np.max(np.abs(Wa))
    assert np.max(np.abs(ua - ub)) <= bound * np.max(np.abs(ua))


@needs_numba
@pytest.mark.parametrize("kd", [3, 5, 7, 9])
def test_one_segment_is_the_whole_width_arithmetic(kd):
    """A table of one segment run by the segment kernels (a line with extra wires whose
    rows all need one width) does the whole-width kernels' arithmetic: the same numbers to
    the bit, on the whole line and on a window, for the sweeps and the right-hand side."""
    rng = np.random.default_rng(kd)
    n = 97
    Lb = rng.standard_normal((n, kd)) * 0.1
    for k in range(kd):  # zero beyond the last row, as upper_band_rows leaves it
        Lb[n - 1 - k:, k] = 0.0
    rd2 = rng.uniform(0.5, 2.0, n)
    LT = np.ascontiguousarray(Lb.T)
    D = rng.standard_normal((kd + 1, n))
    table = (np.array([0, n]), np.array([kd]))
    b, f, r = (rng.standard_normal(n) for _ in range(3))
    for d0, d1 in ((0, n), (20, 71)):
        x_old, x_new = b[d0:d1].copy(), b[d0:d1].copy()
        kernels._forward(x_old, Lb[d0:d1], x_old)
        kernels._backward(x_old, rd2[d0:d1], Lb[d0:d1], x_old)
        kernels._forward_t(x_new, LT, x_new, *table, d0)
        kernels._backward_t(x_new, rd2[d0:d1], LT, x_new, *table, d0)
        np.testing.assert_array_equal(x_new, x_old)
    out_old, out_new = np.empty(n), np.empty(n)
    kernels._rhs(f, D, r, out_old)
    kernels._rhs_t(f, D, r, out_new, *table)
    np.testing.assert_array_equal(out_new, out_old)
