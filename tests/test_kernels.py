"""The compiled per-step kernels (catenary_fe/kernels.py) against the LAPACK / SciPy
operations they replace, and the stepper with and without them."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg.lapack import dpbtrs

from catenary_fe import dynamic, kernels
from catenary_fe.dynamic import Stepper
from catenary_fe.model import to_banded_upper
from catenary_fe.static import static_catenary
from orchestrator.scenario import load_scenario

EPS = np.finfo(float).eps
KD = kernels.KD

pytestmark = pytest.mark.skipif(not kernels.available(), reason="numba not installed")


def _model(h=0.25, n_spans=1):
    sc = load_scenario()
    model, st, _ = static_catenary(sc.with_overrides(element_length_m=h,
                                                     n_spans=n_spans).catenary)
    return sc, model, st


def test_solve_equals_dpbtrs_to_round_off():
    """Both solves are backward stable, so each is within c eps cond(A0) ||x|| of the exact
    solution (c ~ 2(kd+1) for a band of half-width kd); their difference is bounded by twice
    that, 4 (kd+1) eps cond_2(A0) ||x||_inf, with cond_2 computed here (6e3 for this
    line). On the real factor, in place and out of place."""
    sc, model, st = _model()
    s = Stepper(model, sc.simulation.time_step_s, st.u)
    A0 = ((4.0 / s.dt**2) * model.M + (2.0 / s.dt) * s.C + model.K).toarray()
    bound_rel = 4 * (KD + 1) * EPS * np.linalg.cond(A0)
    rng = np.random.default_rng(1)
    for b in (rng.standard_normal(model.n_dof), s._f_const.copy()):
        x_ref, info = dpbtrs(s._cb, b, lower=0)
        assert info == 0
        x = s._kern.solve(b)
        assert np.max(np.abs(x - x_ref)) <= bound_rel * np.max(np.abs(x_ref))
        # and it is a solve: residual at round-off of ||A0|| ||x||
        res = A0 @ x - b
        assert np.max(np.abs(res)) <= 4 * (2 * KD + 1) * EPS * np.abs(A0).sum(1).max() \
            * np.max(np.abs(x))
        b2 = b.copy()
        s._kern.solve(b2, out=b2)
        np.testing.assert_array_equal(b2, x)


def test_window_solve_equals_dpbtrs_on_the_factor_slice():
    """On a window of the line (a few metres around a dropper), the kernel's solve with
    the slice of its tables equals LAPACK's with the slice of the factor, to the same
    round-off bound as the whole-line solve (the slice is a principal block of U, so its
    condition is no worse)."""
    sc, model, st = _model()
    s = Stepper(model, sc.simulation.time_step_s, st.u)
    A0 = ((4.0 / s.dt**2) * model.M + (2.0 / s.dt) * s.C + model.K).toarray()
    bound_rel = 4 * (KD + 1) * EPS * np.linalg.cond(A0)
    for d0, d1 in ((0, 120), (200, 440), (model.n_dof - 100, model.n_dof)):
        rhs = np.zeros(d1 - d0)
        rhs[(d1 - d0) // 2] = 1.0
        ref, info = dpbtrs(s._cb[:, d0:d1], rhs, lower=0)
        assert info == 0
        x = s._kern.solve_window(d0, rhs.copy())
        assert np.max(np.abs(x - ref)) <= bound_rel * np.max(np.abs(ref))


def test_rhs_equals_the_sparse_products():
    """``f + M r + Kb q`` from the band diagonals against scipy's CSR products: the sums are
    the same terms in another order, so they differ by at most (2 kd + 2) eps times the sum
    of the terms' magnitudes, row by row. Short vectors take the term-by-term path."""
    _, model, _ = _model()
    M, K = model.M.tocsr(), model.K.tocsr()
    rng = np.random.default_rng(2)
    for n in (model.n_dof, 7):  # 7 < 2 kd + 1: every row is an edge row
        Ms, Ks = M[:n, :n], K[:n, :n]
        solver = kernels.BandedSolver(np.ones((KD + 1, n)), to_banded_upper(Ms),
                                      to_banded_upper(Ks))
        f, r, q = (rng.standard_normal(n) for _ in range(3))
        out = np.empty(n)
        solver.rhs(f, r, q, out)
        ref = f + Ms @ r + Ks @ q
        scale = np.abs(f) + abs(Ms) @ np.abs(r) + abs(Ks) @ np.abs(q)
        assert np.all(np.abs(out - ref) <= (2 * KD + 2) * EPS * scale)


def test_fused_rhs_solve_equals_rhs_then_solve():
    """The one-call right-hand side and solve does the same arithmetic as :meth:`rhs`
    followed by :meth:`solve`: equal bit for bit, with and without the Kb term."""
    sc, model, st = _model()
    s = Stepper(model, sc.simulation.time_step_s, st.u)
    rng = np.random.default_rng(4)
    n = model.n_dof
    for kb in (None, to_banded_upper(model.K)):
        solver = kernels.BandedSolver(s._cb, to_banded_upper(model.M), kb)
        f, r, q = (rng.standard_normal(n) for _ in range(3))
        a, b = np.empty(n), np.empty(n)
        solver.rhs(f, r, q, a)
        solver.solve(a, out=a)
        solver.rhs_solve(f, r, q, b)
        np.testing.assert_array_equal(a, b)


def test_newmark_update_equals_its_formula():
    """q1 = c4 u - q0, r1 = c4 q1 - r0 + ca u: each entry within 4 eps of its terms' sizes
    (the kernel may fuse a multiply and an add)."""
    rng = np.random.default_rng(3)
    u, q, r, ca = (rng.standard_normal(50) for _ in range(4))
    c4 = 4.0 / 2.5e-4
    q_ref = c4 * u - q
    r_ref = c4 * q_ref - r + ca * u
    for use_ca in (True, False):
        q1, r1 = q.copy(), r.copy()
        kernels.newmark_update(u, q1, r1, c4, ca if use_ca else None)
        rr = r_ref if use_ca else c4 * q_ref - r
        assert np.all(np.abs(q1 - q_ref) <= 4 * EPS * (np.abs(c4 * u) + np.abs(q)))
        scale = np.abs(c4 * q_ref) + np.abs(r) + np.abs(ca * u) + 4 * EPS * c4 * np.abs(q_ref)
        assert np.all(np.abs(r1 - rr) <= 8 * EPS * scale)


def _with_and_without_kernels(monkeypatch, n_steps):
    """A stepper with the kernels and one with the scipy fallback on a 3-span line with
    stiffness-proportional damping, and the relative bound on their difference after
    ``n_steps``: n_steps * 4 (kd+1) eps cond_2(A0) (see the test below)."""
    sc = load_scenario().with_overrides(element_length_m=0.25, n_spans=3,
                                        damping_stiffness_s=1e-4)
    model, st, _ = static_catenary(sc.catenary)
    dt = sc.simulation.time_step_s
    fast = Stepper(model, dt, st.u, contact=sc.contact)
    monkeypatch.setattr(dynamic.kernels, "available", lambda: False)
    slow = Stepper(model, dt, st.u, contact=sc.contact)
    assert fast._kern is not None and slow._kern is None
    A0 = ((4.0 / dt**2) * model.M + (2.0 / dt) * slow.C + model.K).toarray()
    lam = np.linalg.eigvalsh(A0)
    return sc, dt, fast, slow, n_steps * 4 * (KD + 1) * EPS * lam[-1] / lam[0]


def test_stepper_with_and_without_kernels_agree(monkeypatch):
    """The scipy fallback (no numba) and the kernels give the same trajectory: 600 steps
    with the penalty contact pushing up the wire, slack droppers included, on a line with
    stiffness-proportional damping (the Kb q term). Both follow the same sets, so the
    dynamics between them is linear; each step's solves differ by at most
    delta = 4 (kd+1) eps cond_2(A0) (test above) and the trapezoidal rule does not amplify
    an error, so after N steps the displacements differ by at most N delta max|u|, and the
    contact force by the contact stiffness times that."""
    n_steps = 600
    sc, dt, fast, slow, bound_rel = _with_and_without_kernels(monkeypatch, n_steps)
    v = 300 / 3.6
    x0 = 55.0
    lift = 2 * sc.pantograph.static_force_N / sc.contact.stiffness_N_m  # pushes droppers slack
    slack_seen = 0
    for k in range(n_steps):
        x = x0 + v * (k + 1) * dt
        z = slow.wire_at(x0 + v * k * dt)[0] + lift
        Fs = slow.step(x_m=x, z_head=z)
        Ff = fast.step(x_m=x, z_head=z)
        du = np.max(np.abs(fast.u - slow.u))
        scale = np.max(np.abs(slow.u))
        assert du <= bound_rel * scale, k
        assert abs(Ff - Fs) <= sc.contact.stiffness_N_m * bound_rel * scale, k
        slack_seen += int(slow.slack.any())
        np.testing.assert_array_equal(fast.slack, slow.slack)
    assert slack_seen > 0 and slow.in_contact
    # a prescribed point force instead of the contact (the load joins f for one step only)
    for k in range(n_steps, n_steps + 50):
        x = x0 + v * (k + 1) * dt
        assert fast.step(x_m=x, force_N=300.0) == slow.step(x_m=x, force_N=300.0) == 300.0
        assert np.max(np.abs(fast.u - slow.u)) <= 2 * bound_rel * np.max(np.abs(slow.u))
    np.testing.assert_array_equal(fast._f_point, fast._f_const)


def test_two_contacts_with_and_without_kernels_agree(monkeypatch):
    """The compiled contacts' step against the Python active set with two contacts whose
    windows overlap (coupled through n_i^T A0^-1 n_j), monolithic head compliances and
    slack droppers: the same sets at every step, and the same bound as the one-contact
    test above (both follow the same sets, so the dynamics between them is linear)."""
    n_steps = 400
    sc, dt, fast, slow, bound_rel = _with_and_without_kernels(monkeypatch, n_steps)
    v = 300 / 3.6
    x0, gap = 58.0, 2.0  # closer than the contact window: the windows overlap
    lift = 2 * sc.pantograph.static_force_N / sc.contact.stiffness_N_m
    g = [2e-6, 5e-6]
    slack_seen = both_closed = 0
    for k in range(n_steps):
        xs = [x0 + v * (k + 1) * dt, x0 - gap + v * (k + 1) * dt]
        zs = [slow.wire_at(x - v * dt)[0] + lift * (1 + 0.5 * i) for i, x in enumerate(xs)]
        Fs = slow.step_contacts(xs, zs, [0.1, -0.1], g)
        Ff = fast.step_contacts(xs, zs, [0.1, -0.1], g)
        scale = np.max(np.abs(slow.u))
        assert np.max(np.abs(fast.u - slow.u)) <= bound_rel * scale, k
        assert np.max(np.abs(Ff - Fs)) <= sc.contact.stiffness_N_m * bound_rel * scale, k
        np.testing.assert_array_equal(fast.slack, slow.slack)
        np.testing.assert_array_equal(fast.contacts_closed, slow.contacts_closed)
        slack_seen += int(slow.slack.any())
        both_closed += int(slow.contacts_closed.all())
    assert slack_seen > 0 and both_closed > 0
    assert fast.active_set_failures == slow.active_set_failures
    nz_fast, nz_slow = fast._ka["nz"][0, 1], slow._nz[0][1]  # the coupling term, in use
    assert nz_slow != 0.0 and abs(nz_fast - nz_slow) <= bound_rel * abs(nz_slow)


def test_compile_time_is_reported():
    """The kernels were compiled (or loaded from numba's cache) once, and how long that took
    is known, for benchmarks/speed.py."""
    kernels._compile()
    assert kernels.compile_seconds() is not None and kernels.compile_seconds() > 0


def test_small_solve_is_lapack_dgesv_bit_for_bit():
    """The active set's small dense solve calls dgesv as np.linalg.solve does, on the same
    column-major copy: the same numbers to the bit (the stepper's results unchanged), and
    the same LinAlgError for a singular matrix or one with a NaN (the stepper turns it into
    a ModelError)."""
    import numba

    ref = numba.njit(lambda A, b: np.linalg.solve(A, b))
    rng = np.random.default_rng(7)
    for m in (1, 2, 3, 6, 11):
        for _ in range(10):
            A, b = rng.standard_normal((m, m)), rng.standard_normal(m)
            np.testing.assert_array_equal(kernels._gesv(A, b), ref(A, b))
    for bad in (np.zeros((2, 2)), np.array([[np.nan, 0.0], [0.0, 1.0]])):
        with pytest.raises(np.linalg.LinAlgError):
            kernels._gesv(bad, np.ones(2))


def test_small_product_is_numbas_matmul_bit_for_bit():
    """The active set's dropper-column product calls BLAS dgemv as numba's ``@`` does for
    a C-ordered matrix: the same numbers to the bit, empty shapes included."""
    import numba

    ref = numba.njit(lambda A, x: A @ x)
    rng = np.random.default_rng(8)
    for nd, ns in ((1, 1), (7, 1), (40, 3), (40, 0), (0, 2), (33, 9)):
        A, x = rng.standard_normal((nd, ns)), rng.standard_normal(ns + 2)
        out = np.full(nd, np.nan)
        kernels._gemv(A, x, out)  # reads the first ns entries of x
        np.testing.assert_array_equal(out, ref(A, x[:ns].copy()))
