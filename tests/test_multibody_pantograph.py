"""The multibody (planar linkage) pantograph, pantograph_fmu/multibody.py, and its FMU."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq, fsolve

from pantograph_fmu.multibody import LinkageModel, LinkageParams

P = LinkageParams()
FS = P.static_force


def held(F_c, F_s=FS):
    return (F_c, F_s, 0.0, 0.0)


def test_mass_matrix_is_the_kinetic_energy_of_the_bodies():
    """``1/2 v^T M(q) v`` against the kinetic energy summed body by body from positions
    differenced in time (rods: centroid translation plus rotation about it)."""
    m = LinkageModel(P)
    rng = np.random.default_rng(3)
    p = P

    def points(q):
        th, ph, s = q
        E = p.L1 * np.array([math.cos(th), math.sin(th)])
        u = np.array([-math.cos(ph), math.sin(ph)])
        return E / 2, E + p.L2 / 2 * u, E + p.L2 * u + np.array([0.0, p.d_head + s])

    for _ in range(5):
        q = np.array([rng.uniform(0.1, 1.2), rng.uniform(0.3, 1.4), rng.uniform(-0.05, 0.05)])
        v = rng.normal(size=3)
        e = 1e-6
        vel = [(a - b) / (2 * e) for a, b in zip(points(q + e * v), points(q - e * v))]
        T = (0.5 * p.m_lower * vel[0] @ vel[0] + 0.5 * p.m_lower * p.L1**2 / 12 * v[0]**2
             + 0.5 * p.m_upper * vel[1] @ vel[1] + 0.5 * p.m_upper * p.L2**2 / 12 * v[1]**2
             + 0.5 * (p.m_head + p.plate_mass) * vel[2] @ vel[2])
        M = m.mass_matrix(q)[0]
        assert 0.5 * v @ M @ v == pytest.approx(T, rel=1e-8)


def test_kinematics_apex_above_the_hinge_and_its_height():
    m = LinkageModel(P)
    for th in (0.1, 0.5, 1.0, 1.4):
        ph = m.phi0(th)
        x_apex = P.L1 * math.cos(th) - P.L2 * math.cos(ph)
        assert abs(x_apex) < 1e-12
        assert m.apex_height([th, ph]) == pytest.approx(m.h0(th), abs=1e-12)
        e = 1e-6
        assert m.dh0(th) == pytest.approx((m.h0(th + e) - m.h0(th - e)) / (2 * e), rel=1e-7)


def test_start_is_an_equilibrium_at_the_working_height_under_the_static_force():
    for y0 in (0.0, 0.05, -0.2):
        m = LinkageModel(P, head_initial_position=y0)
        assert m.head_height(m.x0) == pytest.approx(P.working_height + y0, abs=1e-12)
        a = m.rhs(m.x0, held(FS))[3:]
        assert np.max(np.abs(a)) < 1e-10
        # the contact force that the potential energy (a code path apart from the forces)
        # balances by virtual work, coordinate by coordinate, is the static force
        q0, e = m.x0[:3], 1e-6

        def V(q):
            return m.energy(np.r_[q, 0.0, 0.0, 0.0], 0.0, FS)

        grad = np.array([(V(q0 + e * d) - V(q0 - e * d)) / (2 * e) for d in np.eye(3)])
        lever = m.head_row()[:3]
        np.testing.assert_allclose(-grad / lever, FS, rtol=1e-8)
        # a held 1 N more pushes the head down
        x = m.step(m.x0, held(FS + 1.0), 0.05)
        assert m.head_height(x) < m.head_height(m.x0)


def static_force_at(m: LinkageModel, dy: float) -> float:
    """Contact force holding the head in equilibrium ``dy`` above the start."""
    target = m.p.working_height + dy - m.p.d_head
    th = brentq(lambda t: m.h0(t) - target, 1e-3, math.pi / 2 - 1e-3, xtol=1e-15)

    def eqs(z):
        return m.forces(np.r_[th, z[:2], 0.0, 0.0, 0.0], held(z[2]))

    z, info, ier, msg = fsolve(eqs, np.r_[m.phi0(th), 0.0, FS], full_output=True)
    assert np.max(np.abs(eqs(z))) < 1e-8, msg
    return float(z[2])


def test_cam_drive_gives_the_static_force_at_every_height_with_a_stiff_guide():
    """The cam law balances F_s on the rigidly guided linkage: the static force over a
    0.6 m working range differs from F_s only through the guide's compliance, as 1/k."""
    dev = {}
    for k in (5e4, 5e6):
        m = LinkageModel(replace(P, k_guide=k))
        dev[k] = [static_force_at(m, dy) - FS for dy in (-0.3, 0.3)]
    assert max(abs(d) for d in dev[5e4]) < 0.1  # N, within 0.07 % of 145 N
    for a, b in zip(dev[5e4], dev[5e6]):
        assert b / a == pytest.approx(1e-2, rel=0.02)


@pytest.mark.parametrize("f_hz", [2.0, 6.7, 11.3, 15.0])
def test_small_amplitude_receptance_matches_the_linearisation(f_hz):
    """The nonlinear model driven by a 0.5 N sine on the head (held at mid-step, whose
    zero-order hold scales a sine by sinc(w h / 2)) against ``c (jw - A)^-1 b`` of the
    numerical Jacobian. It starts on the linear steady state, so the fit needs no long
    settling; a wrong linearisation would leave a transient that the fit sees."""
    m = LinkageModel(P)
    A, b = m.linearise()
    w, h, amp = 2 * math.pi * f_hz, 1e-3, 0.5
    X = np.linalg.solve(1j * w * np.eye(6) - A, b)
    x = m.x0 + amp * X.imag
    n = 1500
    t = (np.arange(n) + 1) * h
    y = np.empty(n)
    y_ref = m.head_height(m.x0)
    for k in range(n):
        x = m.step(x, held(FS - amp * math.sin(w * (k + 0.5) * h)), h)
        y[k] = m.head_height(x) - y_ref
    sel = t > 0.5
    cols = np.c_[np.sin(w * t[sel]), np.cos(w * t[sel]), np.ones(sel.sum()), t[sel]]
    co = np.linalg.lstsq(cols, y[sel], rcond=None)[0]
    R_sim = (co[0] + 1j * co[1]) / (amp * np.sinc(w * h / 2 / np.pi))
    R_lin = m.receptance(f_hz)
    assert abs(R_sim / R_lin - 1) < 2e-4


def test_receptance_peaks_are_those_of_the_linearised_modes():
    """Two resonances and a rigid-body mode (the cam drive has no stiffness), as the 3-DOF
    model with k3 = 0; the peaks lie at the damped modes' frequencies."""
    m = LinkageModel(P)
    ev = np.linalg.eigvals(m.linearise()[0])
    osc = sorted(abs(e.imag) / (2 * math.pi) for e in ev if e.imag > 1e-6)
    assert len(osc) == 2
    near_zero = sorted(abs(e) for e in ev if abs(e.imag) < 1e-6)
    assert near_zero[0] < 0.05  # the rigid-body mode (a slow real pair)
    f = np.linspace(1.0, 20.0, 4000)
    a = np.abs(m.receptance(f))
    peaks = [f[i] for i in range(1, len(f) - 1) if a[i] > a[i - 1] and a[i] > a[i + 1]]
    assert len(peaks) == 2
    for fp, fm in zip(peaks, osc):
        assert fp == pytest.approx(fm, rel=0.02)


def test_energy_is_conserved_without_damping_to_the_scheme_order():
    """No dampers, inputs constant: E = T + V is a constant of the motion. RK4 on an
    oscillation loses |R(i w h)|^2 - 1 = -(w h)^6 / 72 of the energy per step, so over a
    fixed time the error goes as h^5: halving the sub-step divides it by 32."""
    pu = replace(P, c_head=0.0, c_guide=0.0, c_base=0.0)
    err = {}
    for hs in (1e-3, 5e-4):
        m = LinkageModel(replace(pu, max_substep=hs))
        x = m.x0.copy()
        x[3], x[5] = 0.05, 0.1  # a free oscillation of all three coordinates
        E0 = m.energy(x, FS, FS)
        e = 0.0
        for _ in range(100):
            x = m.step(x, held(FS), 0.01)
            e = max(e, abs(m.energy(x, FS, FS) - E0))
        err[hs] = e
        KE0 = 0.5 * np.array([0.05, 0, 0.1]) @ m.mass_matrix(m.x0)[0] @ np.array([0.05, 0, 0.1])
        assert e < 1e-5 * KE0
    assert err[1e-3] / err[5e-4] == pytest.approx(32.0, rel=0.15)


def test_bad_parameters_and_positions_are_named():
    with pytest.raises(ValueError, match="L1 = 2.0 m, L2 = 1.8 m"):
        LinkageModel(replace(P, L1=2.0))
    with pytest.raises(ValueError, match="m_upper = -1.0"):
        LinkageModel(replace(P, m_upper=-1.0))
    with pytest.raises(ValueError, match="working_height = 9.0"):
        LinkageModel(replace(P, working_height=9.0))
    with pytest.raises(ValueError, match="head_initial_position = 5.0 m"):
        LinkageModel(P, head_initial_position=5.0)


# --------------------------------------------------------------------------- the FMU

@pytest.fixture(scope="module")
def fmu_path(tmp_path_factory) -> Path:
    from pantograph_fmu.build_multibody import build_fmu

    return build_fmu(tmp_path_factory.mktemp("linkage_fmu"))


def test_fmu_passes_the_checks_with_the_default_mapping(fmu_path):
    from fmpy.validation import validate_fmu

    from orchestrator.fmi.checks import check_fmu
    from orchestrator.scenario.schema import FmuMapping

    assert validate_fmu(str(fmu_path)) == []
    md, problems = check_fmu(fmu_path, FmuMapping(), {"m_upper": 13.0}, need_state=True)
    assert problems == []
    assert md.modelName == "PantographLinkage"
    _, problems = check_fmu(fmu_path, FmuMapping(), {"m1": 6.0})
    assert any("m1" in q for q in problems)


def test_fmu_steps_as_the_model_and_rolls_back(fmu_path):
    from orchestrator.fmi.checked import CoSimFMU
    from orchestrator.scenario.schema import FmuMapping

    fmu = CoSimFMU.open(fmu_path, FmuMapping(), {}, need_state=True)
    try:
        fmu.setup(0.0, FS, 0.03)
        z0, v0 = fmu.head()
        assert z0 == pytest.approx(0.03, abs=1e-12) and v0 == 0.0
        m = LinkageModel(P, head_initial_position=0.03)
        x = m.x0
        forces = [150.0, 140.0, 160.0, 145.0]
        state = None
        zs = []
        for k, F in enumerate(forces):
            if k == 2:
                state = fmu.get_state()
            fmu.set_contact_force(F)
            fmu.do_step(k * 1e-3, 1e-3)
            x = m.step(x, held(F), 1e-3)
            zs.append(fmu.head())
            assert zs[-1][0] == m.head_height(x) - P.working_height
            assert zs[-1][1] == m.head_velocity(x)
        fmu.set_state(state)
        for k, F in list(enumerate(forces))[2:]:
            fmu.set_contact_force(F)
            fmu.do_step(k * 1e-3, 1e-3)
            assert fmu.head() == zs[k]
    finally:
        fmu.close()


def test_build_fmu_kind_multibody_through_the_cli(tmp_path):
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[1]
    res = subprocess.run([sys.executable, "-m", "orchestrator.cli", "build-fmu", "--kind",
                          "multibody", "--out", str(tmp_path)], cwd=root,
                         capture_output=True, text=True, env={"PYTHONPATH": str(root),
                                                              "PATH": "/usr/bin:/bin"})
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "PantographLinkage.fmu").is_file()
    assert "no problems" in res.stdout
    res = subprocess.run([sys.executable, "-m", "orchestrator.cli", "build-fmu", "--kind",
                          "multibody", "--fmi", "3", "--out", str(tmp_path)], cwd=root,
                         capture_output=True, text=True, env={"PYTHONPATH": str(root),
                                                              "PATH": "/usr/bin:/bin"})
    assert res.returncode != 0 and "FMI 2.0 only" in res.stderr
    assert "Traceback" not in res.stderr


def test_the_steppers_hand_reduced_equations_equal_the_generic_lagrange_form():
    """``rhs_floats`` (centripetal terms by hand, adjugate solve) against ``rhs`` (``M``,
    ``dM/dq`` and ``d/dt(M v) - 1/2 v^T dM/dq v`` formed generically), away from rest."""
    m = LinkageModel(P)
    rng = np.random.default_rng(7)
    for _ in range(10):
        x = m.x0 + rng.normal(size=6) * np.r_[0.2, 0.2, 0.02, 1.0, 1.0, 1.0]
        u = tuple(rng.uniform(-50, 200, size=4))
        a, b = m.rhs(x, u), np.array(m.rhs_floats(x, u))
        np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-12 * np.max(np.abs(a)))


TINY_SET = {"catenary.element_length_m": 0.25, "simulation.settle_s": 0.2,
            "simulation.ramp_s": 0.2, "simulation.eval_first_span": 2,
            "simulation.eval_last_span": 2, "output.plots": False}


def test_the_paper_case_runs_with_the_linkage_swapped_in_by_the_scenario(fmu_path, tmp_path):
    """scenarios/linkage.toml (the paper with pantograph.fmu naming the linkage and the
    default mapping), shortened: the run completes in a child process, and the mean contact
    force is the static force (the rigid-body mode leaves no other mean)."""
    import json

    from orchestrator.fmi.child import resolve_process
    from orchestrator.run import execute_run
    from orchestrator.scenario import apply_overrides, load_scenario

    # not a built-in: "auto" runs it in a child process, where a refusal of bad parameters
    # (fmi2Fatal under pythonfmu 0.7, docs/pantograph.md) cannot corrupt pcsim's process
    assert resolve_process("auto", fmu_path) == "child"
    root = Path(__file__).resolve().parents[1]
    sc = apply_overrides(load_scenario(root / "scenarios" / "linkage.toml"), TINY_SET)
    assert sc.pantograph.parameters == {}
    s = execute_run(sc, out_parent=tmp_path, fmu_override=str(fmu_path), show_progress=False)
    assert s["status"] == "completed"
    assert s["mean_N"] == pytest.approx(FS, rel=0.02)
    assert s["loss_of_contact_pct"] == 0.0
    saved = json.loads((Path(s["run_dir"]) / "summary.json").read_text())
    assert Path(saved["fmu"]).name == "PantographLinkage.fmu"
