"""EN 50318's two-mass pantograph: the exact model (builtin Panto2Mass_C with its frame
spring) against the 3-DOF chain with the frame split in two halves joined by a stiff link.

Both FMUs integrate exactly (zero-order hold), so the only difference is the link's own
compliance: the link deflects by f_L/k_L, f_L being the force it carries, which the exact
model gives from the lower half's motion, f_L = m3 y'' + c3 y' + k3 dy (m3 = half the frame).
The head rides on the upper half, so its error is that deflection, passed on by the head
suspension: below the head's own resonance and away from it, about once. The test bounds
the head error by 2 max|f_L|/k_L (measured: 1.04 times it) and checks it falls as 1/k_L.
"""

import numpy as np
import pytest
from test_fmu_vendor import _drive

from pantograph_fmu import vendor

EN50318 = {"m1": 7.2, "k1": 4200.0, "c1": 10.0, "m2": 15.0, "k2": 50.0, "c2": 90.0,
           "F_s_N": 120.0}


def _two_mass() -> dict[str, float]:
    p = EN50318
    return dict(vendor.default_parameters("c2mass"), **{
        "panto.m_head": p["m1"], "panto.k_head": p["k1"], "panto.c_head": p["c1"],
        "panto.m_frame": p["m2"], "panto.k_frame": p["k2"], "panto.c_frame": p["c2"],
        "panto.F_static": p["F_s_N"] / 1000.0, "panto.z0": 0.0})


def _stiff_link(k_link: float) -> dict[str, float]:
    p = EN50318
    return dict(vendor.default_parameters("c3dof"), **{
        "panto.m1": p["m1"], "panto.m_plate": 0.0, "panto.k1": p["k1"], "panto.c1": p["c1"],
        "panto.m2": p["m2"] / 2, "panto.m3": p["m2"] / 2, "panto.k2": k_link, "panto.c2": 0.0,
        "panto.k3": p["k2"], "panto.c3": p["c2"],
        "panto.F_static": p["F_s_N"] / 1000.0, "panto.z0": 0.0})


def _signal():
    """3 s at 1 ms: the static force, a 40 N step at 0.2 s and sines up to 15 Hz."""
    n = 3000
    steps = np.full(n, 1e-3)
    t = np.arange(1, n + 1) * 1e-3
    forces = (EN50318["F_s_N"] + 40.0 * (t > 0.2) + 20.0 * np.sin(2 * np.pi * 1.0 * t)
              + 15.0 * np.sin(2 * np.pi * 6.5 * t) + 10.0 * np.sin(2 * np.pi * 15.0 * t))
    return steps, forces


def test_frame_spring_changes_the_response(c2mass_fmu):
    """The frame spring is there: 40 N held long pushes the head down by about
    40 N * (1/k1 + 1/k2) with it, without bound without it."""
    steps = np.full(20000, 1e-3)
    forces = np.full(20000, EN50318["F_s_N"] + 40.0)
    _, with_k = _drive(c2mass_fmu, _two_mass(), steps, forces)
    _, without = _drive(c2mass_fmu, dict(_two_mass(), **{"panto.k_frame": 0.0}), steps, forces)
    expect = -40.0 * (1 / EN50318["k1"] + 1 / EN50318["k2"])
    assert with_k[-1, 0] == pytest.approx(expect, rel=1e-3)  # 20 s >> c2/k2 = 1.8 s
    assert without[-1, 0] < 3 * expect


def test_two_mass_equals_three_dof_with_stiff_link(c2mass_fmu, c3dof_fmu):
    steps, forces = _signal()
    out0, exact = _drive(c2mass_fmu, _two_mass(), steps, forces)
    dy = exact[:, 2] - out0[2]  # the frame, from its equilibrium
    v = np.gradient(dy, 1e-3)
    f_link = EN50318["m2"] / 2 * np.gradient(v, 1e-3) + EN50318["c2"] * v + EN50318["k2"] * dy
    errs = {}
    for k_link in (1e6, 1e7):
        _, link = _drive(c3dof_fmu, _stiff_link(k_link), steps, forces)
        errs[k_link] = np.abs(link[:, 0] - exact[:, 0]).max()
        bound = 2.0 * np.abs(f_link).max() / k_link
        assert errs[k_link] < bound, (k_link, errs[k_link], bound)
    assert errs[1e7] < 1e-5 * np.abs(exact[:, 0]).max()  # the models agree
    # first order in the link compliance
    assert 8.0 < errs[1e6] / errs[1e7] < 12.5, errs
