"""The pantograph's moving base: the frame's k3 spring and c3 damper act
against the base (the car roof), in the NumPy model and in the pythonfmu FMUs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pantograph_fmu import build
from pantograph_fmu.fmi_driver import FmuPantograph
from pantograph_fmu.model import (
    DiscreteStepper,
    PantographParams,
    base_force,
    base_transmissibility,
    base_transmissibility_direct,
    ground_offset,
    static_state,
)

PAPER = dict(m1=6.0, m2=12.0, m3=10.0, k1=12340.0, k2=13600.0, k3=0.0, c1=30.0, c2=0.0,
             c3=64.9)
BASE = ("contact_force", "base_z_m", "base_vz_m_s")


@pytest.fixture(scope="module")
def fmu_path(tmp_path_factory) -> Path:
    return build.build_fmu(tmp_path_factory.mktemp("fmu_base"))


@pytest.mark.parametrize("k3", [0.0, 3000.0])
def test_transmissibility_closed_form_is_the_linear_solve(k3):
    p = PantographParams(**dict(PAPER, k3=k3))
    f = np.geomspace(0.1, 40.0, 50)
    assert np.allclose(base_transmissibility(p, f), base_transmissibility_direct(p, f),
                       rtol=1e-10, atol=0)
    # a base at rest at an offset carries the whole pantograph with it (k3 = 0: the damper)
    assert abs(base_transmissibility(p, 1e-6) - 1.0) < 1e-5


def test_base_at_rest_is_bit_identical_to_the_fixed_base():
    p = PantographParams(**dict(PAPER, k3=2500.0, static_force=160.0))
    st = DiscreteStepper(p, ground_offset=ground_offset(p, 0.05, 160.0))
    x = y = static_state(p, 0.05, 160.0)
    for F in 160.0 + 30.0 * np.random.default_rng(3).standard_normal(200):
        x = st.step(x, F, 1e-3, 160.0)
        y = st.step(y, F, 1e-3, 160.0, 0.0, 0.0, 0.0)
        assert np.array_equal(x, y)


@pytest.mark.parametrize("k3", [0.0, 3000.0])
def test_constant_base_offset_moves_the_static_pantograph_by_it(fmu_path, k3):
    """k3 > 0: the base held 12 mm up; one exact 300 s step settles every mass 12 mm up.
    k3 = 0: the base raised by 12 mm over 0.5 s at constant speed drags the pantograph by
    exactly that (the momentum c3 hands over is c3 * 12 mm, and the rigid-body mode comes
    to rest where k3 = 0 leaves no spring to pull it back)."""
    dz, z0, Fs = 0.012, 0.05, 150.0
    outs = ("head_displacement", "frame_displacement", "lower_frame_displacement",
            "base_force_N")
    par = dict(PAPER, k3=k3, static_force=Fs, head_initial_position=z0)
    p = PantographParams(**{k: v for k, v in par.items() if k != "head_initial_position"})
    want = static_state(p, z0, Fs)[:3] + dz
    with FmuPantograph(fmu_path, par, inputs=BASE, outputs=outs) as f:
        if k3 > 0:
            out = f.step([Fs, dz, 0.0], 300.0)
        else:
            for _ in range(50):
                f.step([Fs, 0.0, dz / 0.5], 0.01)  # z held at 0: k3 = 0 does not read it
            out = f.step([Fs, dz, 0.0], 300.0)
    assert np.allclose(out[:3], want, rtol=0, atol=1e-9)
    # at rest the chain carries the contact force down to the roof
    assert out[3] == pytest.approx(Fs, abs=1e-6)


def test_base_force_is_the_contact_force_in_equilibrium():
    p = PantographParams(**dict(PAPER, k3=2000.0, static_force=170.0))
    F = 140.0
    g = ground_offset(p, 0.02, F)
    assert base_force(p, static_state(p, 0.02, F), g) == pytest.approx(F, rel=1e-12)
    # the roof 5 mm higher with the pantograph where it was: k3 pushes 2000 * 5 mm more
    assert base_force(p, static_state(p, 0.02, F), g, base_z=0.005) == \
        pytest.approx(F + 10.0, rel=1e-12)


@pytest.mark.parametrize("fmi", [2, 3])
def test_fmu_declares_the_base_variables(tmp_path_factory, fmu_path, fmi):
    from fmpy import read_model_description

    path = fmu_path if fmi == 2 else build.build_fmu(tmp_path_factory.mktemp("fmu3"), fmi=3)
    by = {v.name: v for v in read_model_description(str(path)).modelVariables}
    for n in ("base_z_m", "base_vz_m_s", "base_y_m", "base_vy_m_s"):
        assert by[n].causality == "input", n
    for n in ("base_force_N", "head_lateral_displacement", "head_lateral_velocity"):
        assert by[n].causality == "output", n


@pytest.mark.parametrize("k3, f_hz", [(0.0, 5.0), (3000.0, 2.0)])
def test_sine_base_gives_the_closed_form_transmissibility(fmu_path, k3, f_hz):
    """A free head (contact force held at the static force) on a base moving Z sin(w t):
    the head's steady motion has amplitude and phase of :func:`base_transmissibility`. The
    base is held at its mid-step value over each 0.5 ms step (the error of that is
    (w h)^2/24 < 1e-5); 14 s let the slowest mode (0.94 /s) decay to 2e-6."""
    Z, h, t_end = 0.01, 5e-4, 14.0
    w = 2 * np.pi * f_hz
    par = dict(PAPER, k3=k3, static_force=150.0)
    n = int(round(t_end / h))
    y = np.empty(n)
    with FmuPantograph(fmu_path, par, inputs=BASE) as f:
        y0 = f.outputs()[0]
        for k in range(n):
            tm = (k + 0.5) * h
            y[k] = f.step([150.0, Z * np.sin(w * tm), Z * w * np.cos(w * tm)], h)[0] - y0
    t = h * np.arange(1, n + 1)
    last = t > t_end - 2.0
    basis = np.column_stack([np.sin(w * t[last]), np.cos(w * t[last]), np.ones(last.sum())])
    a, b, _ = np.linalg.lstsq(basis, y[last], rcond=None)[0]
    # y = Re(T Z e^{j w t}) with Z e^{j w t} -> Z sin: y = Z (Re T sin + Im T cos)
    T = base_transmissibility(PantographParams(**dict(PAPER, k3=k3)), f_hz)
    assert abs(complex(a, b) / Z - T) < 1e-4 * abs(T) + 1e-6


@pytest.mark.parametrize("fmi", [2, 3])
def test_c_vendor_fmu_moves_with_its_base_as_the_pythonfmu_one(fmu_path, c_fmu_dir, fmi):
    """The vendor-style C FMU (kN forces, its own names) on the same moving base as our
    pythonfmu FMU: the same head motion and base force to round-off (the same model, other
    arithmetic), and at rest on its base it carries the static force down to it."""
    from pantograph_fmu.vendor import build_c_fmu

    c_path = build_c_fmu("c3dof", c_fmu_dir, fmi=fmi)
    h, Z, w = 1e-3, 0.01, 2 * np.pi * 3.0
    par = dict(PAPER, plate_mass=0.2, static_force=145.0)
    if fmi == 3:
        from orchestrator.fmi.system import SystemFMU

        c = SystemFMU.open("c", c_path)
        c.setup(0.0)
        vr = [c.value_reference(n) for n in ("panto.Fc_in", "panto.z_base", "panto.vz_base",
                                              "panto.z_head", "panto.F_base")]

        def c_step(k, F, z, v):
            c.set_real(vr[:3], [F, z, v])
            c.do_step(k * h, h)
            return c.get_real(vr[3:])
    else:
        c = FmuPantograph(c_path, {}, inputs=("panto.Fc_in", "panto.z_base", "panto.vz_base"),
                          outputs=("panto.z_head", "panto.F_base"))

        def c_step(k, F, z, v):
            return c.step([F, z, v], h)
    try:
        with FmuPantograph(fmu_path, par, inputs=BASE,
                           outputs=("head_displacement", "base_force_N")) as f:
            rng = np.random.default_rng(5)
            for k in range(1500):
                tm = (k + 0.5) * h
                F = 145.0 + 20.0 * rng.standard_normal()
                z, v = Z * np.sin(w * tm), Z * w * np.cos(w * tm)
                y_py, Fb_py = f.step([F, z, v], h)
                y_c, Fb_c = c_step(k, F / 1000.0, z, v)
                assert y_c == pytest.approx(y_py, abs=1e-12)
                assert 1000.0 * Fb_c == pytest.approx(Fb_py, abs=1e-8)
    finally:
        c.close()


def test_c_vendor_fmu_at_rest_is_bit_identical_to_before(c_fmu_dir):
    """Base inputs set to 0.0 each step: the very same bits as never setting them."""
    from pantograph_fmu.vendor import build_c_fmu

    c_path = build_c_fmu("c3dof", c_fmu_dir)
    ins = ("panto.Fc_in", "panto.z_base", "panto.vz_base")
    forces = 0.145 + 0.02 * np.random.default_rng(6).standard_normal(300)
    with FmuPantograph(c_path, {}, inputs=ins[:1], outputs=("panto.z_head",)) as a, \
            FmuPantograph(c_path, {}, inputs=ins, outputs=("panto.z_head",)) as b:
        for F in forces:
            assert a.step([F], 1e-3) == b.step([F, 0.0, 0.0], 1e-3)
