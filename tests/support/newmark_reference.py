"""The trapezoidal (Newmark average-acceleration) step of the catenary solved by brute
force, as the yardstick of the Stepper's Woodbury/active-set recurrence
(tests/test_dynamic.py, tests/test_damping.py)."""

import math

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from catenary_fe.dynamic import row_dofs
from catenary_fe.static import stiffness_with


def reference_step(model, C, dt, u, v, a, row, zh, kc, cc=0.0, vh=0.0):
    """Brute force: assemble the full matrix with the current sets, solve, iterate.
    Penalty contact F = kc (zh - w) + cc (vh - w'), with w' from the trapezoidal rule.
    ``C`` is the damping matrix, or a function of the taut dropper set giving it (a slack
    dropper loses its damping with its stiffness). Returns (u, v, a, F) at the step's end."""
    C_of = C if callable(C) else (lambda taut: C)
    idx, nv = row
    nvec = np.zeros(model.n_dof)
    nvec[idx] = nv
    M = model.M
    slack, contact = model.dropper_stretch(u) <= 0, False
    for _ in range(50):
        Cs = C_of(~slack)
        A = 4 / dt**2 * M + 2 / dt * Cs + stiffness_with(model, ~slack)
        b = (model.f_gravity + model.dropper_preload(~slack)
             + M @ (4 / dt**2 * u + 4 / dt * v + a) + Cs @ (2 / dt * u + v))
        if contact:
            A = A + (kc + 2 * cc / dt) * sp.csr_matrix(np.outer(nvec, nvec))
            b = b + (kc * zh + cc * vh + cc * (2 / dt * nvec @ u + nvec @ v)) * nvec
        u1 = spla.spsolve(A.tocsc(), b)
        F = kc * (zh - nvec @ u1) + cc * (vh - nvec @ (2 / dt * (u1 - u) - v))
        new_slack, new_contact = model.dropper_stretch(u1) <= 0, F > 0
        if (new_slack == slack).all() and new_contact == contact:
            break
        slack, contact = new_slack, new_contact
    return u1, 2 / dt * (u1 - u) - v, 4 / dt**2 * (u1 - u) - 4 / dt * v - a, F * contact


def assert_stepper_matches_reference(s, C, n_steps: int = 40, head_moves: bool = True):
    """Drive Stepper ``s`` (1 ms step, on the 4-span line) and :func:`reference_step` with
    the same head: from x = 60 m at 85 m/s, 30 mm of sinusoidal head motion (its velocity
    too when ``head_moves``), which loses and regains contact and slackens droppers. Each
    step's force must agree to 1e-8 N and the displacements to 1e-12 m (round-off of the
    Woodbury updates against a full solve); both sets must have been exercised."""
    model, dt = s.model, s.dt
    u, v, a = s.u.copy(), s.v.copy(), s.a.copy()
    z0, _ = s.wire_at(60.0)
    seen_slack = seen_loss = False
    for i in range(n_steps):
        x = 60 + 85 * (i + 1) * dt
        zh = z0 + 0.03 * math.sin(0.2 * i)
        vh = 0.03 * 0.2 / dt * math.cos(0.2 * i) if head_moves else 0.0
        F = s.step(x_m=x, z_head=zh, v_head=vh)
        first, nv = s.contact_row(x)
        u, v, a, Fr = reference_step(model, C, dt, u, v, a, (row_dofs(first), nv), zh,
                                     s.contact.stiffness_N_m, s.contact.damping_N_s_m, vh)
        assert F == pytest.approx(Fr, abs=1e-8)
        np.testing.assert_allclose(s.u, u, atol=1e-12)
        seen_slack |= bool(s.slack.any())
        seen_loss |= F == 0.0
    assert seen_slack and seen_loss  # the test exercised both sets
