"""Speed sweeps in parallel processes."""

import json
from dataclasses import replace

import pytest

from orchestrator.sweep import run_sweep


@pytest.mark.slow
def test_sweep_two_processes_matches_single_runs(paper_scenario, tmp_path):
    sc = paper_scenario.with_overrides(element_length_m=0.25)
    sc = replace(sc, simulation=replace(sc.simulation, eval_last_span=4),
                 output=replace(sc.output, plots=False))
    r = run_sweep(sc, [370.0, 305.0], out_parent=tmp_path, jobs=2)
    assert [x["speed_kmh"] for x in r["runs"]] == [305.0, 370.0]
    assert all(x["status"] == "completed" for x in r["runs"])
    assert json.loads((tmp_path / "sweep.json").read_text())["runs"] == \
        json.loads(json.dumps(r["runs"]))
    # a process gives the same figures as this process
    one = run_sweep(sc, [305.0], out_parent=tmp_path / "single", jobs=1)
    assert one["runs"][0]["std_N"] == r["runs"][0]["std_N"]
    assert r["runs"][1]["std_N"] > r["runs"][0]["std_N"]  # faster, more variation


def test_sweep_rejects_bad_speeds_and_jobs(run_cli, tmp_path):
    code, _, err = run_cli("sweep", "--speeds", "300", "0", "--out", tmp_path)
    assert code == 2 and "--speed" in err
    code, _, err = run_cli("sweep", "--speeds", "300", "--jobs", "0", "--out", tmp_path)
    assert code == 2 and "--jobs" in err
