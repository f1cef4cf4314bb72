"""Time-step convergence: halved_step, compare_statistics, --check-convergence, and a run
statistic that converges in the step near loss of contact."""

import json
from dataclasses import replace
from pathlib import Path

import pytest

from orchestrator.coupling import prepare, run_monolithic
from orchestrator.results.convergence import STATISTICS, compare_statistics, halved_step
from orchestrator.results.summary import summarize


def summary(**over):
    base = {"mean_N": 144.0, "std_N": 60.0, "stat_max_N": 324.0, "stat_min_N": -36.0,
            "max_N": 290.0, "min_N": 1.0, "loss_of_contact_pct": 2.0,
            "uplift_support_max_mm": 71.0, "time_step_s": 1e-3, "macro_step_s": 1e-3}
    base.update(over)
    return base


def test_halved_step_halves_both_steps_and_keeps_their_ratio(paper_scenario):
    sc = replace(paper_scenario, simulation=replace(paper_scenario.simulation,
                                                    time_step_s=5e-4, macro_step_s=2e-3))
    h = halved_step(sc)
    assert (h.simulation.time_step_s, h.simulation.macro_step_s) == (2.5e-4, 1e-3)
    assert h.catenary == sc.catenary and h.simulation.speed_kmh == sc.simulation.speed_kmh


def test_compare_statistics_verdicts_and_scales():
    fine = summary(time_step_s=5e-4, macro_step_s=5e-4)
    # std moves 1 % (converged at 2 %), min_N moves 2 N (judged against 2 % of the mean,
    # 2.88 N: converged although +200 % of itself), loss moves 0.4 points (converged)
    coarse = summary(std_N=60.6, min_N=3.0, loss_of_contact_pct=1.6)
    c = compare_statistics(coarse, fine)
    s = c["statistics"]
    assert set(s) == set(STATISTICS)
    assert s["std_N"]["change"] == pytest.approx(-0.6)
    assert s["std_N"]["change_pct"] == pytest.approx(-1.0)
    assert s["std_N"]["tolerance"] == pytest.approx(1.2) and s["std_N"]["converged"]
    assert s["min_N"]["tolerance"] == pytest.approx(0.02 * 144.0) and s["min_N"]["converged"]
    assert s["loss_of_contact_pct"]["tolerance"] == 0.5
    assert c["converged"] is True and c["not_converged"] == []
    assert c["time_step_s"] == [1e-3, 5e-4]
    # a std 20 % off (the 350 km/h jump at 1 ms) is not converged, and says which
    bad = compare_statistics(summary(std_N=80.0), fine)
    assert bad["converged"] is False and bad["not_converged"] == ["std_N"]
    assert bad["statistics"]["std_N"]["change"] == pytest.approx(-20.0)


def test_compare_statistics_cannot_judge_missing_or_non_finite_values():
    fine = summary()
    c = compare_statistics(summary(std_N=float("nan"), max_N=None), fine)
    assert c["statistics"]["std_N"]["converged"] is None
    assert c["statistics"]["max_N"]["coarse"] is None
    assert c["converged"] is None
    json.dumps(c, allow_nan=False)  # valid JSON: no NaN


def test_check_convergence_flag_writes_the_comparison(run_cli, tmp_path):
    """pcsim run --check-convergence: two run folders; the first summary.json holds the
    comparison. Short coarse run (0.25 m, 5 spans, window span 2, monolithic)."""
    code, out, err = run_cli("run", "--reference", "--check-convergence", "--speed", "305",
                             "--set", "catenary.element_length_m=0.25",
                             "--set", "catenary.n_spans=5",
                             "--set", "simulation.eval_first_span=2",
                             "--set", "simulation.eval_last_span=2",
                             "--set", "simulation.time_step_s=0.001",
                             "--set", "simulation.macro_step_s=0.001",
                             "--set", "output.plots=false", "--out", tmp_path, "--json")
    assert code == 0, err
    r = json.loads(out)
    conv = r["convergence"]
    assert conv["time_step_s"] == [0.001, 0.0005]
    fine_dir = Path(conv["fine_run_dir"])
    assert fine_dir.is_dir() and fine_dir != Path(r["run_dir"])
    on_disk = json.loads((Path(r["run_dir"]) / "summary.json").read_text())
    assert on_disk["convergence"]["statistics"]["std_N"] == conv["statistics"]["std_N"]
    fine = json.loads((fine_dir / "summary.json").read_text())
    assert conv["statistics"]["std_N"]["fine"] == fine["std_N"]
    assert conv["statistics"]["std_N"]["coarse"] == r["std_N"]
    from orchestrator.cli.run import table_run

    text = table_run(r)
    assert "time-step convergence: dt 0.001 s -> 0.0005 s" in text and "std_N" in text


def test_check_convergence_rejects_a_bad_scenario_before_running(run_cli, tmp_path):
    code, out, err = run_cli("run", "--reference", "--check-convergence",
                             "--set", "simulation.time_step_s=-1", "--out", tmp_path)
    assert code == 2 and "simulation.time_step_s" in err and "Traceback" not in err
    assert not any(tmp_path.iterdir())


def _reference_summary(sc, dt, integrator="trapezoidal"):
    # the trapezoidal rule by default: the test below is about its phase error (the default
    # corrected mass has already converged at 1 ms -> 0.5 ms there)
    sc = replace(sc, simulation=replace(sc.simulation, time_step_s=dt, macro_step_s=dt,
                                        integrator=integrator))
    setup = prepare(sc)
    return summarize(setup, run_monolithic(setup, record_every_s=1e-3))


@pytest.mark.slow
def test_std_converges_in_the_step_where_contact_is_lost(paper_scenario):
    """350 km/h, spans 3-4 (100-200 m), 0.25 m, monolithic reference, sampled at 1 ms for
    every step. Contact is lost there (about 2 % of the samples), and at 1 ms the std is
    about 18 % above its converged value (docs/results.md, time-step study). The
    trapezoidal rule's phase error is (omega dt)^2/12: from 1 ms to 0.25 ms it falls 16
    times, so the halving change there must fall within the 2 % tolerance of
    --check-convergence, while the 1 ms -> 0.5 ms change must not (else the check could
    not see the jump)."""
    sc = paper_scenario.with_overrides(element_length_m=0.25)
    sc = replace(sc, simulation=replace(sc.simulation, speed_kmh=350.0, eval_first_span=3,
                                        eval_last_span=4),
                 output=replace(sc.output, plots=False))
    s = {dt: _reference_summary(sc, dt) for dt in (1e-3, 5e-4, 2.5e-4, 1.25e-4)}
    assert s[1.25e-4]["loss_of_contact_pct"] > 1.0  # the regime the issue is about
    coarse = compare_statistics(s[1e-3], s[5e-4])
    assert coarse["statistics"]["std_N"]["converged"] is False
    fine = compare_statistics(s[2.5e-4], s[1.25e-4])
    assert fine["statistics"]["std_N"]["converged"] is True, fine["statistics"]["std_N"]
    assert abs(fine["statistics"]["std_N"]["change"]) < \
        abs(coarse["statistics"]["std_N"]["change"]) / 4
    assert fine["statistics"]["mean_N"]["converged"]
