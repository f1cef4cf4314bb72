"""The time stepper on the DOF map: lines with extra wires (stitch wires, a
compound catenary's auxiliary messenger) run in time. The banded kernels at any
half-bandwidth, the main contact wire's row on the map, and the stepper's consistency on a
stitched line: at rest in its static state under a constant force, the undamped energy
conserved to round-off, the compiled and the SciPy paths in agreement."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.linalg.lapack import dpbtrs

from catenary_fe import kernels
from catenary_fe.dynamic import Stepper, line_contact_row
from catenary_fe.mesh import TH_C, W_C
from catenary_fe.model import build_model
from catenary_fe.static import solve_static
from orchestrator.scenario import load_scenario
from tests.test_stitch import _compound, _line

needs_numba = pytest.mark.skipif(not kernels.available(), reason="numba not installed")


def _spd_band(n: int, kd: int, seed: int) -> np.ndarray:
    """A random symmetric positive definite matrix of half-bandwidth kd (dense)."""
    rng = np.random.default_rng(seed)
    A = np.zeros((n, n))
    for k in range(1, kd + 1):
        d = rng.uniform(-1, 1, n - k)
        A += np.diag(d, k) + np.diag(d, -k)
    A += np.diag(2.0 * kd + rng.uniform(0, 1, n))  # diagonally dominant
    return A


def _upper(A: np.ndarray, kd: int) -> np.ndarray:
    n = len(A)
    ab = np.zeros((kd + 1, n))
    for d in range(kd + 1):
        ab[kd - d, d:] = np.diag(A, d)
    return ab


@needs_numba
@pytest.mark.parametrize("kd", [3, 7, 9])
def test_kernels_at_any_half_bandwidth_match_lapack_and_the_dense_product(kd):
    n = 61
    A, M = _spd_band(n, kd, 1), _spd_band(n, kd, 2)
    cb = sla.cholesky_banded(_upper(A, kd))
    s = kernels.BandedSolver(cb, _upper(M, kd))
    rng = np.random.default_rng(3)
    b = rng.normal(size=n)
    ref, info = dpbtrs(cb, b, lower=0)
    assert info == 0
    np.testing.assert_allclose(s.solve(b), ref, rtol=0, atol=1e-13 * np.max(np.abs(ref)))
    np.testing.assert_allclose(A @ s.solve(b), b, rtol=0, atol=1e-12 * np.max(np.abs(b)))
    # the window solve is LAPACK's on the slice of the factor
    w = np.zeros(20)
    w[5:9] = [1.0, 0.3, -0.5, 0.2]
    wref, _ = dpbtrs(cb[:, 30:50], w, lower=0)
    np.testing.assert_allclose(s.solve_window(30, w.copy()), wref, rtol=0, atol=1e-15)
    f, r = rng.normal(size=n), rng.normal(size=n)
    out = np.empty(n)
    s.rhs(f, r, r, out)
    np.testing.assert_allclose(out, f + M @ r, rtol=0, atol=1e-13 * np.max(np.abs(out)))


def test_the_contact_row_is_the_main_contact_wire_on_the_map():
    """With stitch wires the contact wire's DOFs are no longer node*4 + 2: the row takes
    them from the map, at a node inside a stitch wire and at one outside."""
    model = build_model(_line())
    mesh = model.mesh
    assert mesh.has_extra_wires and model.half_bandwidth == 7
    s = Stepper(model, 2.5e-4)
    for x in (65.0 + 3.1, 32.6):  # inside the stitch wire at 65 m, then mid-span
        e = int(x // mesh.element_length_m)
        idx, vals = line_contact_row(mesh, x)
        expect = [mesh.dof(e, W_C), mesh.dof(e, TH_C), mesh.dof(e + 1, W_C),
                  mesh.dof(e + 1, TH_C)]
        assert idx.tolist() == [int(i) for i in expect]
        first, v2 = s.contact_row(x)
        assert s._idx(first).tolist() == idx.tolist() and np.array_equal(v2, vals)
    assert mesh.dof(int(68.1 // 0.25), W_C) != int(68.1 // 0.25) * 4 + W_C  # the map moved it


@pytest.mark.parametrize("line,x", [("stitched", 65.0 + 3.1), ("stitched", 97.6),
                                    ("compound", 2 * 50.0 + 12.6)])
def test_line_with_extra_wires_rests_in_its_static_state_under_a_constant_force(line, x):
    """A constant 150 N upward force at x, started from the static solution under that
    force with the matching initial load: the trapezoidal rule keeps it there (zero
    acceleration), to round-off, through the main contact wire's row on the map and the
    droppers hanging from the stitch wires (or the auxiliary messenger). A force put on any
    other DOFs, or a dropper missed, would set the line moving by millimetres."""
    model = build_model(_line() if line == "stitched" else _compound())
    assert model.mesh.has_extra_wires
    idx, vals = line_contact_row(model.mesh, x)
    f = np.zeros(model.n_dof)
    f[idx] = 150.0 * vals  # upward, as the stepper's force_N
    st_load = solve_static(model, f_ext=f)
    st0 = solve_static(model)
    lift = vals @ (st_load.u[idx] - st0.u[idx])
    assert lift > 5e-3  # the force is there and lifts the wire (mm)
    s = Stepper(model, 2.5e-4, st_load.u, f0=f)
    assert np.array_equal(s.slack, ~st_load.active)
    for _ in range(400):
        s.step(x, force_N=150.0)
    drift = np.max(np.abs(s.u - st_load.u))
    assert drift < 1e-9 * np.max(np.abs(st_load.u)), drift
    assert s.wire_z(x) == pytest.approx(float(vals @ st_load.u[idx]), abs=1e-9 * 0.1)


def test_undamped_stitched_line_conserves_energy_to_round_off():
    """Free vibration of the undamped stitched line released from the static shape under
    a 60 N point force near a support (inside a stitch wire), every dropper staying taut:
    the average-acceleration rule conserves ``v'Mv/2 + (u-u_g)'K(u-u_g)/2`` exactly, so
    it holds to round-off over 2 000 steps (0.5 s) while it is exchanged between kinetic
    and strain energy."""
    model = build_model(_line())
    assert not np.any(model.mass_damping) and not np.any(model.stiffness_damping)
    assert model.dropper_damping_s == 0
    x = 65.0 + 4.1
    idx, vals = line_contact_row(model.mesh, x)
    f = np.zeros(model.n_dof)
    f[idx] = -60.0 * vals
    ug = solve_static(model).u
    up = solve_static(model, f_ext=f).u
    s = Stepper(model, 2.5e-4, up)
    K, M = model.K, model.M

    def energy():
        d, v = s.u - ug, s.v
        return 0.5 * v @ (M @ v) + 0.5 * d @ (K @ d)

    E0 = energy()
    assert E0 > 0
    kin = []
    for _ in range(2000):
        s.step()
        assert not s.slack.any()
        kin.append(0.5 * s.v @ (M @ s.v))
    assert max(kin) > 0.3 * E0  # the energy moves between kinetic and strain
    assert abs(energy() - E0) < 1e-9 * E0, (energy() - E0) / E0


@needs_numba
def test_compiled_and_scipy_paths_agree_on_a_stitched_line_with_a_moving_contact(
        monkeypatch):
    """A penalty contact run through the first stitch wire at 250 km/h: the compiled
    kernels (general width, the row's node step per contact) and the SciPy path (dpbtrs
    and the Python active set) give the same forces and displacements to round-off."""
    model = build_model(_line(damping_mass_1_s=0.1))
    st = solve_static(model)
    runs = []
    for compiled in (True, False):
        monkeypatch.setattr(kernels, "available", lambda c=compiled: c)
        s = Stepper(model, 2.5e-4, st.u)
        assert (s._kern is not None) == compiled
        x0, v = 55.0, 250 / 3.6
        g = 1e-3  # a head on a 1 kN/m spring (monolithic compliance) pressing with 120 N
        z0 = s.wire_z(x0) + 120.0 / s.contact.stiffness_N_m + 120.0 * g
        F = []
        for k in range(1, 1001):  # 17 m: across the stitch wire at 65 m
            x = x0 + v * k * 2.5e-4
            F.append(s.step(x, z0, 0.0, head_compliance_m_N=g))
        runs.append((np.array(F), s.u.copy()))
    (Fa, ua), (Fb, ub) = runs
    assert np.mean(Fa) > 50  # in contact
    np.testing.assert_allclose(Fa, Fb, rtol=0, atol=1e-8 * np.max(np.abs(Fa)))
    np.testing.assert_allclose(ua, ub, rtol=0, atol=1e-9 * np.max(np.abs(ua)))


def test_stitched_scenario_runs_in_the_cli(tmp_path, capsys):
    """``pcsim run`` takes a stitched line (it refused it before): the stitched scenario at
    0.25 m elements, 250 km/h. Its DOFs are the map's: 2601 nodes of the two main wires
    (4 each) plus, at each of the 9 inner supports, an 18 m stitch wire on 73 nodes (2
    each). The mean contact force is the static force (the pantograph's momentum balance
    over the window: to 2 %), and no step's active set failed."""
    import json

    from orchestrator.cli import main

    code = main(["run", "scenarios/stitched.toml", "--speed", "250", "--json",
                 "--set", "catenary.element_length_m=0.25", "--out", str(tmp_path / "runs")])
    out = capsys.readouterr()
    assert code == 0, out.err
    r = json.loads(out.out)
    assert r["status"] == "completed" and r["n_dof"] == 2601 * 4 + 9 * 73 * 2
    F0 = load_scenario("scenarios/stitched.toml").pantograph.static_force_N
    assert abs(r["mean_N"] - F0) < 0.02 * F0
    assert r["active_set_failures"] == 0 and r["std_N"] > 0


@pytest.mark.slow
def test_stitched_line_has_the_lower_contact_force_std_at_250_kmh(tmp_path, capsys):
    """The elasticity says the stitched line is markedly more uniform than the same line
    without stitch wires (tests/test_stitch.py); in time, at 250 km/h, its contact force
    varies less and its supports rise more (softer there). Measured at 0.05 m elements
    (docs/model.md): std 23.3 against 39.5 N, support uplift 105 against 88 mm; asserted
    here at 0.25 m only as directions with a margin (std at least 20 % lower)."""
    import json

    from orchestrator.cli import main

    res = {}
    for name in ("stitched", "re250_simple"):
        code = main(["run", f"scenarios/{name}.toml", "--speed", "250", "--json", "--set",
                     "catenary.element_length_m=0.25", "--out", str(tmp_path / name)])
        out = capsys.readouterr()
        assert code == 0, out.err
        res[name] = json.loads(out.out)
    st, si = res["stitched"], res["re250_simple"]
    assert st["std_N"] < 0.8 * si["std_N"], (st["std_N"], si["std_N"])
    assert st["uplift_support_max_mm"] > si["uplift_support_max_mm"]


@pytest.mark.slow
def test_compound_scenario_runs_in_the_cli(tmp_path, capsys):
    """``pcsim run`` on a compound catenary (the paper's line at 0.25 m elements with an
    auxiliary messenger, droppers every 5 m, hangers every 10 m; illustrative): completed,
    its DOFs the map's (2001 nodes of three wires, 6 each), the mean contact force the
    static force to 2 % (the pantograph's momentum balance), no failed active set."""
    import json

    from orchestrator.cli import main

    f = tmp_path / "compound.toml"
    f.write_text('extends = "paper"\n[catenary]\nelement_length_m = 0.25\n'
                 "dropper_x_m = [2.5, 7.5, 12.5, 17.5, 22.5, 27.5, 32.5, 37.5, 42.5, 47.5]\n"
                 "[catenary.auxiliary]\ntension_N = 1e4\nmass_per_length_kg_m = 0.8\n"
                 "area_mm2 = 90.0\nyoungs_modulus_GPa = 110.0\nheight_m = 0.3\n"
                 "hanger_x_m = [5.0, 15.0, 25.0, 35.0, 45.0]\n")
    code = main(["run", str(f), "--json", "--out", str(tmp_path / "runs")])
    out = capsys.readouterr()
    assert code == 0, out.err
    r = json.loads(out.out)
    assert r["status"] == "completed" and r["n_dof"] == 2001 * 6
    F0 = load_scenario(f).pantograph.static_force_N
    assert abs(r["mean_N"] - F0) < 0.02 * F0
    assert r["active_set_failures"] == 0 and r["std_N"] > 0


def test_run_sizing_counts_the_extra_wires_dofs():
    """The memory estimate made before the model is built counts the stitch wires' DOFs:
    the stitched line at 0.25 m has 2601 * 4 + 9 * 73 * 2 DOFs (as the CLI run reports),
    and its estimate is larger than the same line's without them."""
    from orchestrator.coupling.sizing import check_fits

    kw = dict(length_m=650.0, element_length_m=0.25, n_spans=10, droppers_per_span=10,
              n_supports=11, n_rows=9000, n_base_columns=8, time_step_s=2.5e-4,
              available_bytes=2**40)
    plain = check_fits(**kw)
    cat = load_scenario("scenarios/stitched.toml").with_overrides(
        element_length_m=0.25).catenary
    dmap = build_model(cat).mesh.dofmap
    st = check_fits(**kw, extra_dofs=dmap.n_dof - 4 * dmap.n_nodes, extra_dofs_per_node=2)
    assert plain["n_dof"] == 2601 * 4 and st["n_dof"] == 2601 * 4 + 9 * 73 * 2
    assert st["window_dofs"] * 4 == plain["window_dofs"] * 6
    assert st["total"] > plain["total"]
