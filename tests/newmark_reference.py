"""The trapezoidal (Newmark average-acceleration) step of the catenary solved by brute
force, as the yardstick of the Stepper's Woodbury/active-set recurrence
(tests/test_dynamic.py, tests/test_damping.py)."""

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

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
