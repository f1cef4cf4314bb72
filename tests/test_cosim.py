"""The co-simulation master, pcsim run, and the paper's runs."""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from support.cosim import cosim
from support.paper_reference import TABLE8_305, TABLE9_370
from support.paths import ROOT
from support.pinned import PAPER_305, PAPER_370, QUICK_MONOLITHIC, QUICK_TWO_MASS, assert_run_pinned

from catenary_fe.errors import InputError
from orchestrator.coupling import Kinematics, lateral_position, prepare, run_monolithic
from orchestrator.fmi.builtin import resolve_fmu
from orchestrator.results.store import read_timeseries
from orchestrator.run import execute_run
from orchestrator.scenario import load_scenario


def quick(sc, last_span=4, h=0.25, **sim):
    """A coarse, short version of a scenario (spans 3..last_span evaluated)."""
    sc = sc.with_overrides(element_length_m=h)
    return replace(sc, simulation=replace(sc.simulation, eval_last_span=last_span, **sim),
                   output=replace(sc.output, plots=False))


def stats_of(r, setup):
    from orchestrator.results.stats import contact_statistics

    return contact_statistics(r.col("t_s"), r.col("x_m"), r.col("contact_force_N"),
                              setup.window_m, 20.0)


def test_kinematics_ramp_and_inverse():
    k = Kinematics(x0_m=3.0, speed_m_s=80.0, settle_s=0.5, ramp_s=0.5)
    assert k.position(0.2) == 3.0 and k.speed(0.2) == 0.0
    assert k.position(1.0) == pytest.approx(3.0 + 0.5 * 80 * 0.5)  # end of ramp
    assert k.speed(0.75) == pytest.approx(40.0)
    for x in (3.5, 10.0, 23.0, 250.0):
        assert k.position(k.time_at(x)) == pytest.approx(x)


def test_lateral_position_zigzag():
    x = np.array([0.0, 25.0, 50.0, 75.0, 100.0])
    np.testing.assert_allclose(lateral_position(x, 50.0, 0.2), [0.2, 0.0, -0.2, 0.0, 0.2])


@pytest.fixture(scope="module")
def quick_paper(paper_scenario):
    return quick(paper_scenario)


@pytest.fixture(scope="module")
def reference(quick_paper):
    setup = prepare(quick_paper)
    return setup, run_monolithic(setup)


def rms_vs(ref, r, dt):
    """RMS contact-force difference at the common macro points (N)."""
    F_ref = ref.col("contact_force_N")
    # the reference records every macro step of its scenario, which need not be dt
    k = np.rint(r.col("t_s") / ref.macro_step_s).astype(int)
    ok = k < len(F_ref)
    return float(np.sqrt(np.mean((r.col("contact_force_N")[ok] - F_ref[k[ok]]) ** 2)))


def test_starts_in_equilibrium(quick_paper, reference):
    """Raised and static: during the standstill the force stays at the static force."""
    setup, ref = reference
    t, F = ref.col("t_s"), ref.col("contact_force_N")
    still = t < quick_paper.simulation.settle_s
    assert np.max(np.abs(F[still] - quick_paper.pantograph.static_force_N)) < 0.05


def test_monolithic_mean_is_static_force(quick_paper, reference):
    """k3 = 0: over whole spans the mean contact force equals the static force (the
    pantograph cannot carry a mean force anywhere else) to a fraction of a percent; and
    every statistic is today's (support/pinned.py)."""
    setup, ref = reference
    s = stats_of(ref, setup)
    assert s["mean_N"] == pytest.approx(145.0, rel=0.005)
    assert_run_pinned(s, QUICK_MONOLITHIC, "quick monolithic reference")


@pytest.mark.slow
def test_gauss_seidel_converges_to_monolithic(quick_paper, reference):
    """RMS force error against the monolithic reference shrinks with the macro step at
    about the extrapolation order + 1 for order 1 (observed ~2), and is small at H = dt."""
    setup_ref, ref = reference
    dt = quick_paper.simulation.time_step_s
    errs, Hs = [], [2e-3, 4e-3, 8e-3]
    for H in Hs:
        setup, r = cosim(quick_paper, scheme="gauss-seidel", extrapolation_order=1,
                         macro_step_s=H)
        errs.append(rms_vs(ref, r, dt))
    rate = np.polyfit(np.log(Hs), np.log(errs), 1)[0]
    assert rate > 1.5, (errs, rate)


def assert_within_coupling_error(ref, r, setup, factor):
    """The co-simulation against the monolithic reference (both at H = dt), bounded by the
    coupling's own error. The order-2 extrapolation of the head motion misses the FMU's
    next output by exactly the third difference of the head displacement, so the penalty
    contact sees a force error k_c * d3z every step: the RMS force difference must stay
    within ``factor`` times that residual (the contact's response to it, and for Jacobi the
    force extrapolation's own residual). The filtered statistics then differ by at most the
    RMS of the filtered difference (triangle inequality; the low-pass is linear)."""
    from orchestrator.results.stats import lowpass_zero_phase

    F, F_ref = r.col("contact_force_N"), ref.col("contact_force_N")
    x = r.col("x_m")
    w = (x >= setup.window_m[0]) & (x <= setup.window_m[1])
    k_c = setup.scenario.contact.stiffness_N_m
    d3z = np.diff(r.col("head_z_m"), 3)[w[3:]]
    residual_N = k_c * float(np.sqrt(np.mean(d3z**2)))
    rms_dF = float(np.sqrt(np.mean((F - F_ref)[w] ** 2)))
    assert 0 < rms_dF < factor * residual_N, (rms_dF, residual_N)
    dFf = lowpass_zero_phase(F - F_ref, 1.0 / r.macro_step_s, 20.0)[w]
    s_ref, s = stats_of(ref, setup), stats_of(r, setup)
    assert abs(s["mean_N"] - s_ref["mean_N"]) <= abs(np.mean(dFf)) + 1e-9
    assert abs(s["std_N"] - s_ref["std_N"]) <= np.sqrt(np.mean(dFf**2))
    # and small beside the physics: measured 0.06 N (Gauss-Seidel) and 0.11 N (Jacobi),
    # under 1 % of the 37 N std
    assert rms_dF < 0.01 * s_ref["std_N"]


def test_default_coupling_close_to_monolithic(quick_paper, reference):
    """Measured: RMS force difference 1.3 x the extrapolation residual."""
    setup, ref = reference
    _, r = cosim(quick_paper)
    assert_within_coupling_error(ref, r, setup, factor=2.0)


def test_iterative_scheme_converges_with_state_rollback(quick_paper, reference):
    setup, ref = reference
    _, r = cosim(quick_paper, scheme="iterative", macro_step_s=4e-3, tolerance_N=1e-3)
    assert r.not_converged_steps == 0
    assert 1 < r.iterations_mean < 10
    _, gs = cosim(quick_paper, scheme="gauss-seidel", extrapolation_order=1,
                  macro_step_s=4e-3)
    dt = quick_paper.simulation.time_step_s
    e_it, e_gs = rms_vs(ref, r, dt), rms_vs(ref, gs, dt)
    assert e_it < e_gs  # iterating the interface beats extrapolating it at large H


def test_jacobi_runs_and_is_close(quick_paper, reference):
    """Jacobi also extrapolates the force it hands the FMU (its residual d3F acts through
    the head's compliance): measured 2.3 x the head-motion residual."""
    setup, ref = reference
    _, r = cosim(quick_paper, scheme="jacobi")
    assert_within_coupling_error(ref, r, setup, factor=3.0)


@pytest.mark.slow
def test_vendor_c_fmu_matches_pythonfmu_to_round_off(paper_scenario):
    """The C FMU, swapped in only through the scenario's mapping (kN, vendor names), steps
    the same exact zero-order-hold solution as the pythonfmu one, so the two differ by
    round-off only: each step's expm and kN conversion by a few ulps (eps = 2.2e-16) of a
    head excursion of ~0.1 m, which the penalty stiffness k_c turns into force and a stable
    run accumulates at most linearly over its n steps: |dF| <~ n * k_c * eps * 0.1 m =
    6e-9 N here (n = 5500). Bound 1e-7 N, 16 x that; measured 2.2e-9 N. The statistics are
    means, std and extremes of the force, so they move by no more than max |dF|."""
    ours = quick(paper_scenario, last_span=8)
    vendor = quick(load_scenario(ROOT / "scenarios" / "vendor_c3dof.toml"), last_span=8)
    setup_o, r_o = cosim(ours)
    setup_v, r_v = cosim(vendor)
    dF = np.max(np.abs(r_o.col("contact_force_N") - r_v.col("contact_force_N")))
    assert dF < 1e-7
    so, sv = stats_of(r_o, setup_o), stats_of(r_v, setup_v)
    for k in ("mean_N", "std_N", "stat_max_N", "stat_min_N", "max_N", "min_N"):
        assert abs(sv[k] - so[k]) <= 1e-7, k


def test_two_mass_fmu_through_the_same_mapping():
    sc = quick(load_scenario(ROOT / "scenarios" / "two_mass.toml"))
    setup, r = cosim(sc)
    s = stats_of(r, setup)
    assert s["mean_N"] == pytest.approx(145.0, rel=0.01)  # no spring to ground: static force
    assert_run_pinned(s, QUICK_TWO_MASS, "two-mass FMU, quick line")


def test_pcsim_run_json_and_run_folder(run_cli, tmp_path):
    code, out, err = run_cli("run", "--element-length", "0.25", "--out", tmp_path, "--json")
    assert code == 0, err
    r = json.loads(out)
    for k in ("mean_N", "std_N", "stat_max_N", "stat_min_N", "max_N", "min_N",
              "loss_of_contact_pct", "uplift_support_max_mm", "wall_s", "simulated_s",
              "real_time_factor", "macro_step_s", "scheme", "criteria", "uplift_per_support"):
        assert k in r, k
    run_dir = Path(r["run_dir"])
    for f in ("timeseries.csv", "summary.json", "manifest.json", "scenario.toml",
              "contact_force.png", "uplift.png", "force_histogram.png"):
        assert (run_dir / f).stat().st_size > 0, f
    ts = read_timeseries(run_dir / "timeseries.csv")
    assert {"t_s", "x_m", "contact_force_N", "head_z_m", "wire_z_m", "lateral_m",
            "uplift_support_05_mm"} <= set(ts)
    assert np.all(np.abs(ts["lateral_m"]) <= 0.2 + 1e-12)
    man = json.loads((run_dir / "manifest.json").read_text())
    assert len(json.dumps(man)) > 100 and "pcsim" in json.dumps(man)
    assert json.loads((run_dir / "summary.json").read_text())["std_N"] == r["std_N"]
    assert r["speed_kmh"] == 305 and r["status"] == "completed"
    # the copied scenario says 0.05 m; the manifest records what the run used
    assert man["scenario"]["overrides"] == {"catenary.element_length_m": 0.25}


def test_interrupted_run_keeps_what_it_computed(quick_paper, tmp_path):
    seen = []

    def interrupt(done, total):
        seen.append((done, total))
        if done >= 1500:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        execute_run(quick_paper, out_parent=tmp_path, show_progress=False, progress=interrupt)
    # the steps done grow towards one total, the run's macro steps
    (total,) = {n for _, n in seen}
    assert [d for d, _ in seen] == sorted(d for d, _ in seen) and 1500 <= seen[-1][0] < total
    (run_dir,) = list(tmp_path.iterdir())
    ts = read_timeseries(run_dir / "timeseries.csv")
    assert len(ts["t_s"]) >= 1500
    assert json.loads((run_dir / "summary.json").read_text())["status"] == "interrupted"


def test_bad_fmu_reference_and_mapping_fail_before_the_run(run_cli, tmp_path):
    bad = tmp_path / "s.toml"
    text = (ROOT / "scenarios" / "vendor_c3dof.toml").read_text()
    bad.write_text(text.replace('head_velocity = "panto.v_head"',
                                'head_velocity = "panto.v_hed"'))
    code, out, err = run_cli("run", bad, "--element-length", "0.25", "--out", tmp_path)
    assert code == 2 and "Traceback" not in err
    assert "pantograph.mapping.head_velocity" in err and "panto.v_head" in err
    assert not any(tmp_path.glob("*/timeseries.csv"))
    code, _, err = run_cli("run", "--fmu", tmp_path / "none.fmu", "--out", tmp_path)
    assert code == 2 and "no FMU file" in err
    code, _, err = run_cli("run", "--speed", "-5", "--out", tmp_path)
    assert code == 2 and "--speed" in err


def test_bad_pantograph_parameter_is_an_input_error(paper_scenario, tmp_path):
    sc = quick(paper_scenario)
    sc = replace(sc, pantograph=replace(sc.pantograph,
                                        parameters={**sc.pantograph.parameters, "m1": -1.0}))
    with pytest.raises(InputError) as exc:
        execute_run(sc, out_parent=tmp_path, show_progress=False)
    assert "pantograph.parameters.m1" in str(exc.value)


@pytest.mark.slow
def test_paper_305_kmh_targets(paper_scenario, tmp_path):
    """Table 8 (docs/references/paper.md) at the paper's resolution: mean within 3 %, std
    within 10 %, maximum support uplift within 15 % (the project's targets); and every figure
    is today's (support/pinned.py), which agree far closer than those targets."""
    r = execute_run(replace(paper_scenario, output=replace(paper_scenario.output,
                                                           plots=False)),
                    out_parent=tmp_path, show_progress=False)
    assert r["mean_N"] == pytest.approx(TABLE8_305["mean_N"], rel=0.03)
    assert r["std_N"] == pytest.approx(TABLE8_305["std_N"], rel=0.10)
    assert r["uplift_support_max_mm"] == pytest.approx(max(TABLE8_305["uplift_mm"]),
                                                       rel=0.15)
    assert r["passed"]
    assert_run_pinned(r, PAPER_305, "paper scenario, 305 km/h")


def static_support_uplift_mm(sc, x_support_m: float) -> float:
    """Uplift of the contact wire at a support with the static force standing on it."""
    from catenary_fe.dynamic import contact_row, row_dofs
    from catenary_fe.mesh import W_C
    from catenary_fe.static import solve_static, static_catenary

    cat = sc.catenary
    model, st, _ = static_catenary(cat)
    first, vals = contact_row(cat.element_length_m, model.mesh.n_elements, x_support_m)
    f = np.zeros(model.n_dof)
    f[row_dofs(first)] = sc.pantograph.static_force_N * vals
    u = solve_static(model, f_ext=f).u
    node = int(round(x_support_m / cat.element_length_m))
    return 1e3 * float(u[model.mesh.dof(node, W_C)] - st.u[model.mesh.dof(node, W_C)])


@pytest.mark.slow
def test_paper_370_kmh_targets(paper_scenario, tmp_path):
    """Table 9 (docs/references/paper.md): mean within 3 %, std within 20 % (the default step
    is not converged where contact is lost), and the paper's verdict on EN 50119's
    minimum: mean - 3 sigma < 0, with contact really lost. The uplift is NOT the paper's: ours is
    82 mm against Table 9's 132 mm (so UIC 799 passes here and fails there; a reported gap,
    docs/validation.md). It is checked against physics instead: the largest dynamic uplift of
    the window's supports exceeds the static uplift of one support under the static force (the
    contact force averages the static force, so the uplift averages about the static one and
    its maximum lies above), and stays below the encumbrance. Every figure is also today's
    (support/pinned.py)."""
    sc = replace(paper_scenario, output=replace(paper_scenario.output, plots=False))
    r = execute_run(sc, speed_kmh=370, out_parent=tmp_path, show_progress=False)
    assert r["mean_N"] == pytest.approx(TABLE9_370["mean_N"], rel=0.03)
    assert r["std_N"] == pytest.approx(TABLE9_370["std_N"], rel=0.20)
    assert r["stat_min_N"] < 0 < r["loss_of_contact_pct"]
    static_mm = static_support_uplift_mm(sc, 5 * sc.catenary.span_m)  # mid-line support
    assert static_mm < r["uplift_support_max_mm"] < 1e3 * sc.catenary.encumbrance_m
    assert_run_pinned(r, PAPER_370, "paper scenario, 370 km/h")


def test_failed_run_leaves_rows_and_a_failed_summary(quick_paper, tmp_path):
    from catenary_fe.errors import ModelError

    def fail(done, total):
        if done >= 1000:
            raise ModelError("simulated failure in the stepper")

    with pytest.raises(ModelError):
        execute_run(quick_paper, out_parent=tmp_path, show_progress=False, progress=fail)
    (run_dir,) = list(tmp_path.iterdir())
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["status"] == "failed" and "simulated failure" in summary["error"]
    assert len(read_timeseries(run_dir / "timeseries.csv")["t_s"]) >= 1000


def test_input_errors_leave_no_run_folder(paper_scenario, tmp_path):
    sc = quick(paper_scenario)
    sc = replace(sc, pantograph=replace(sc.pantograph,
                                        parameters={**sc.pantograph.parameters, "k2": -5.0}))
    with pytest.raises(InputError):
        execute_run(sc, out_parent=tmp_path, show_progress=False)
    assert not list(tmp_path.iterdir())


def test_renamed_pythonfmu_is_still_prevalidated(paper_scenario, tmp_path):
    """Our pythonfmu FMU is recognised by its model description, not its file name."""
    import shutil

    copy = tmp_path / "vendor_supplied.fmu"
    shutil.copy(resolve_fmu(paper_scenario), copy)
    sc = quick(paper_scenario)
    sc = replace(sc, pantograph=replace(sc.pantograph, fmu=str(copy),
                                        parameters={**sc.pantograph.parameters, "m1": -1.0}))
    with pytest.raises(InputError) as exc:
        execute_run(sc, out_parent=tmp_path / "runs", show_progress=False)
    assert "pantograph.parameters.m1" in str(exc.value)
