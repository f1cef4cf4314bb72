"""Stepper.step_contacts: several penalty contacts solved in one active-set iteration.

- one contact through step_contacts is step() (the same code), state save/restore exact;
- two contacts far apart: each has the force of its own one-contact run until the other's
  waves reach it (seen in that other one-contact run as the wire moving at this contact);
- two contacts with overlapping solve windows: the same forces as with global solves (no
  window), and each force is the penalty law on the step's final displacement.
"""

from __future__ import annotations

import numpy as np
import pytest

from catenary_fe.dynamic import Stepper
from catenary_fe.static import static_catenary
from orchestrator.scenario import load_scenario

DT = 2.5e-4
K_C = 50000.0  # the paper's penalty stiffness


@pytest.fixture(scope="module")
def line():
    sc = load_scenario().with_overrides(element_length_m=0.25)
    model, st, _ = static_catenary(sc.catenary)
    return sc, model, st


def new(line, **kw):
    sc, model, st = line
    return Stepper(model, DT, st.u, contact=sc.contact, **kw)


def heads(s, xs, F=145.0):
    """Head heights pressing the wire with about F at each x."""
    return [s.wire_z(x) + F / K_C for x in xs]


def test_one_contact_step_contacts_is_step(line):
    a, b = new(line), new(line)
    x0 = 120.0
    z = heads(a, [x0])[0]
    for k in range(400):
        x = x0 + 0.02 * k
        zk = z + 0.02 * np.sin(0.05 * k)  # lifts off and lands: the active set works
        Fa = a.step(x_m=x, z_head=zk, v_head=0.1)
        Fb = b.step_contacts([x], [zk], [0.1])
        assert Fb.shape == (1,) and Fb[0] == Fa
    assert np.array_equal(a.u, b.u) and np.array_equal(a.slack, b.slack)


def test_two_contacts_state_restores_exactly(line):
    s = new(line)
    xs = [150.0, 150.8]
    z = heads(s, xs)
    for _ in range(20):
        s.step_contacts(xs, z, [0.0, 0.0])
    snap = s.save()
    assert snap.in_contact.shape == (2,) and snap.contact_force_N.shape == (2,)
    first = [s.step_contacts(xs, [z[0] + 0.01, z[1] - 0.002], [0.0, 0.0]) for _ in range(30)]
    u1 = s.u.copy()
    s.restore(snap)
    again = [s.step_contacts(xs, [z[0] + 0.01, z[1] - 0.002], [0.0, 0.0]) for _ in range(30)]
    assert all(np.array_equal(p, q) for p, q in zip(first, again))
    assert np.array_equal(s.u, u1)


def test_far_apart_each_contact_as_alone_until_the_other_waves_arrive(line):
    """Contact A (x = 100 m) is shaken, contact B 200 m on presses steadily. In A's
    one-contact run the wire at B stays at round-off until A's waves arrive there; until
    then B's force in the two-contact run is B's one-contact force, to within the penalty
    stiffness times how far A's waves have moved the wire at B. Afterwards it differs by far
    more than round-off.
    The wave speeds give 200 m / 152 m/s (the messenger's sqrt(T/rho), the faster wire) =
    1.3 s for the front of the long waves; bending makes short waves faster (a tensioned
    beam's group velocity grows with the wavenumber), and the motion at B reaches 1e-13 m
    at 0.09 s (measured). That measured motion, not the estimate, bounds the test."""
    xa, xb = 100.0, 300.0
    n = int(0.6 / DT)
    t = np.arange(1, n + 1) * DT
    shake = 0.0015 * np.sin(2 * np.pi * 8.0 * t)  # 1.5 mm at 8 Hz at A
    A, B, AB = new(line), new(line), new(line)
    za, zb = heads(A, [xa])[0], heads(B, [xb])[0]
    FB, FB2, wA_at_B = np.empty(n), np.empty(n), np.empty(n)
    w0 = A.wire_z(xb)
    for k in range(n):
        A.step(x_m=xa, z_head=za + shake[k])
        wA_at_B[k] = abs(A.wire_z(xb) - w0)
        FB[k] = B.step(x_m=xb, z_head=zb)
        FB2[k] = AB.step_contacts([xa, xb], [za + shake[k], zb], [0.0, 0.0])[1]
    assert AB.contacts_closed.all() and not AB.slack.any()
    reach = np.maximum.accumulate(wA_at_B)
    dF = np.abs(FB2 - FB)
    before = reach < 1e-13
    t_arrival = t[np.argmin(before)]
    print(f"A's waves move the wire at B by 1e-13 m from t = {t_arrival:.4f} s; "
          f"max |dF_B| before: {np.max(dF[before]):.3g} N, after: {np.max(dF):.3g} N")
    assert t_arrival > 0.05  # A's waves need time to cover 200 m
    assert np.max(dF[before]) < 1e-8
    # afterwards B's force changes, by the penalty stiffness times A's wire motion at B
    # (within a factor of two: B's own response to it)
    assert 1e-3 < np.max(dF) < 2 * K_C * np.max(reach)


def test_overlapping_windows_agree_with_global_solves(line):
    """Two contacts 0.8 m apart (their solve windows overlap): the capacitance system
    couples them through n_i^T A0^-1 n_j. The forces agree with a stepper that solves
    A0^-1 n globally (no window: exact up to round-off), and each force is the penalty law
    on the final state, F_i = k_c (z_head_i - w(x_i)) (no contact damping here)."""
    win, glob, alone = new(line), new(line), new(line)
    glob._contact_window_nodes = 0  # every contact solve global
    assert win._contact_window_nodes > 4  # 0.8 m = 3.2 elements: inside the window
    xs = [200.0, 200.8]
    z = heads(win, xs)
    dF_alone = 0.0
    for k in range(200):
        zk = [z[0] + 0.003 * np.sin(0.07 * k), z[1] + 0.002 * np.cos(0.05 * k)]
        xk = [xs[0] + 0.01 * k, xs[1] + 0.01 * k]
        Fw = win.step_contacts(xk, zk, [0.0, 0.0])
        Fg = glob.step_contacts(xk, zk, [0.0, 0.0])
        assert np.allclose(Fw, Fg, rtol=1e-9, atol=1e-9)
        for i in range(2):
            pen = K_C * (zk[i] - win.wire_z(xk[i]))
            assert Fw[i] == pytest.approx(max(pen, 0.0), abs=1e-7)
        # the coupling is real: alone, contact 0 gets another force
        dF_alone = max(dF_alone, abs(alone.step(x_m=xk[0], z_head=zk[0]) - Fw[0]))
    assert dF_alone > 1.0
