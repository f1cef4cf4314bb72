"""The NumPy pantograph model: matrices, sign convention, equilibrium, exact stepping,
receptance. Closed forms and invariants only; no stored results."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sl
from scipy.integrate import solve_ivp

from pantograph_fmu.model import (
    DiscreteStepper,
    PantographParams,
    ground_offset,
    load_vectors,
    matrices,
    receptance,
    receptance_direct,
    receptance_peaks,
    state_space,
    static_state,
)

# The paper's identified pantograph (docs/references/paper.md, section 4.3: Table 5 optimum
# and the fixed values).
PAPER = dict(m1=6.0, m2=12.0, m3=10.0, k1=12340.0, k2=13600.0, k3=0.0, c1=30.0, c2=0.0,
             c3=64.9)


def params(**kw) -> PantographParams:
    return PantographParams(**{**PAPER, "static_force": 175.0, **kw})


def test_matrices_shape_symmetry_and_rigid_body_mode():
    p = params(plate_mass=0.2, k3=500.0)
    M, C, K = matrices(p)
    assert M[0, 0] == pytest.approx(6.2)
    assert np.allclose(K, K.T) and np.allclose(C, C.T)
    # A uniform translation only stretches the ground spring / damper.
    assert np.allclose(K @ np.ones(3), [0, 0, 500.0])
    assert np.allclose(C @ np.ones(3), [0, 0, 64.9])


def test_sign_convention_compressive_contact_force_pushes_head_down():
    p = params()
    bc, bs = load_vectors(p)
    assert list(bc) == [-1.0, 0.0, 0.0] and list(bs) == [0.0, 0.0, 1.0]
    st = DiscreteStepper(p)
    x0 = static_state(p, 0.0, p.static_force)
    x = st.step(x0, p.static_force + 50.0, 1e-3)  # more push than uplift
    assert x[3] < 0 and x[0] < 0  # head moves down
    x = st.step(x0, p.static_force - 50.0, 1e-3)
    assert x[3] > 0 and x[0] > 0


@pytest.mark.parametrize("k3, F", [(0.0, 175.0), (800.0, 175.0), (800.0, 120.0)])
def test_static_state_is_an_equilibrium(k3, F):
    p = params(k3=k3)
    x = static_state(p, 0.3, F)
    assert x[0] == 0.3
    # Springs compressed by the carried force: y2 - y1 = F/k1, y3 - y2 = F/k2.
    assert x[1] - x[0] == pytest.approx(F / p.k1, rel=1e-12)
    assert x[2] - x[1] == pytest.approx(F / p.k2, rel=1e-12)
    A, B = state_space(p)
    g = ground_offset(p, 0.3, F)
    xdot = A @ x + B @ np.array([F, p.static_force, p.k3 * g])
    assert np.max(np.abs(xdot)) < 1e-10  # m/s2: round-off of forces ~1e3 N over ~10 kg


def test_from_mapping_and_validate_name_the_parameter():
    p = PantographParams.from_mapping(dict(PAPER, plate_mass=0.2), static_force=145.0)
    assert p.static_force == 145.0 and p.plate_mass == 0.2
    with pytest.raises(ValueError, match="m4"):
        PantographParams.from_mapping(dict(PAPER, m4=1.0))
    with pytest.raises(ValueError, match="k2"):
        PantographParams.from_mapping({k: v for k, v in PAPER.items() if k != "k2"})
    probs = params(m2=0.0, k1=-1.0).validate()
    assert len(probs) == 2 and any("m2" in s for s in probs) and any("k1" in s for s in probs)
    assert params().validate() == []


def test_stepper_semigroup_exact_for_held_input():
    """Exact ZOH: one step of 0.1 s equals ten of 0.01 s for the same held force."""
    p = params(k3=300.0)
    st = DiscreteStepper(p, ground_offset=0.01)
    x0 = np.array([0.0, 0.01, 0.02, 0.1, -0.2, 0.05])
    one = st.step(x0, 160.0, 0.1)
    x = x0
    for _ in range(10):
        x = st.step(x, 160.0, 0.01)
    # expm is accurate to ~1e-15 relative; 10 products accumulate ~1e-14 of a ~1e-2 m state.
    assert np.allclose(one, x, rtol=0, atol=1e-13)


def test_stepper_against_ode_solver():
    p = params(k3=300.0)
    st = DiscreteStepper(p, ground_offset=0.0)
    A, B = state_space(p)
    x0 = static_state(p, 0.0, 175.0) + np.array([0, 0, 0, 0.2, 0, 0])
    u = np.array([150.0, p.static_force, 0.0])
    sol = solve_ivp(lambda t, x: A @ x + B @ u, (0, 0.5), x0, rtol=1e-11, atol=1e-13,
                    method="DOP853")
    # Tolerance: the ODE solver's own error at rtol 1e-11 on O(0.1) values.
    assert np.allclose(st.step(x0, 150.0, 0.5), sol.y[:, -1], rtol=0, atol=1e-9)


def test_upper_frame_force_acts_on_m2_against_ode_solver():
    """The stepper's fourth held input is an upward force on the upper frame only."""
    p = params(k3=300.0)
    st = DiscreteStepper(p, ground_offset=0.0)
    A, B = state_space(p)
    x0 = static_state(p, 0.0, 175.0)
    u = np.array([150.0, p.static_force, 0.0])
    b2 = np.zeros(6)
    b2[4] = 40.0 / p.m2
    sol = solve_ivp(lambda t, x: A @ x + B @ u + b2, (0, 0.5), x0, rtol=1e-11, atol=1e-13,
                    method="DOP853")
    # Tolerance: the ODE solver's own error at rtol 1e-11 on O(0.1) values.
    assert np.allclose(st.step(x0, 150.0, 0.5, upper_frame_force=40.0), sol.y[:, -1],
                       rtol=0, atol=1e-9)
    assert not np.allclose(st.step(x0, 150.0, 0.5), sol.y[:, -1], rtol=0, atol=1e-6)


def test_stepper_closed_forms_free_mass_and_1dof_oscillator():
    """k1 = k2 = c1 = c2 = 0 decouples the chain: the head is a free mass under the held
    force, and m3 on (k3, c3) is a damped 1-DOF oscillator."""
    m1, m3, k3, c3, F, Fs = 6.0, 10.0, 4000.0, 20.0, 100.0, 30.0
    p = PantographParams(m1=m1, m2=5.0, m3=m3, k1=0.0, k2=0.0, k3=k3, c1=0.0, c2=0.0, c3=c3,
                         static_force=Fs)
    st = DiscreteStepper(p, ground_offset=0.0)
    y10, v10, y30 = 0.01, 0.3, -0.002
    x0 = np.array([y10, 0.0, y30, v10, 0.0, 0.0])
    t = 0.37
    x = st.step(x0, F, t)
    assert x[0] == pytest.approx(y10 + v10 * t - F * t**2 / (2 * m1), abs=1e-13)
    assert x[3] == pytest.approx(v10 - F * t / m1, abs=1e-13)
    wn = np.sqrt(k3 / m3)
    z = c3 / (2 * np.sqrt(k3 * m3))
    wd = wn * np.sqrt(1 - z**2)
    ys = Fs / k3
    e0 = y30 - ys
    y3 = ys + np.exp(-z * wn * t) * (e0 * np.cos(wd * t) + z * wn * e0 / wd * np.sin(wd * t))
    assert x[2] == pytest.approx(y3, abs=1e-13)


def test_receptance_eq27_matches_direct_solve():
    p = params(plate_mass=0.2, k3=200.0, c2=5.0)
    f = np.linspace(0.2, 40.0, 400)
    R, Rd = receptance(p, f), receptance_direct(p, f)
    assert np.max(np.abs(R - Rd) / np.abs(Rd)) < 1e-10  # two exact formulas: round-off only


def test_receptance_static_limit_is_series_compliance():
    p = params(k3=900.0)
    R0 = receptance(p, 1e-6)
    assert R0.real == pytest.approx(1 / p.k1 + 1 / p.k2 + 1 / p.k3, rel=1e-6)


def test_receptance_peaks_are_local_maxima_near_natural_frequencies():
    p = params()
    f1, f2 = receptance_peaks(p)
    for f in (f1, f2):
        a = abs(receptance(p, f))
        assert a > abs(receptance(p, f * 0.999)) and a > abs(receptance(p, f * 1.001))
    M, _, K = matrices(p)
    lam = sl.eigh(K, M, eigvals_only=True)
    fn = np.sqrt(lam[1:]) / (2 * np.pi)
    # Damping ratios ~5.5 % (eigenvalues of A): peaks of a lightly damped chain sit within a
    # few per cent of the undamped frequencies.
    assert f1 == pytest.approx(fn[0], rel=0.03) and f2 == pytest.approx(fn[1], rel=0.03)
    assert 1.0 < f1 < f2 < 30.0
