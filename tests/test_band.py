"""`pcsim run --band`: the seeded ensemble, the pass / fail / marginal verdicts, the run folder.

The machinery tests use tiny runs (0.25 m elements, 0.2 s settling and ramp, the window is
span 2); the two slow tests run the paper line at 0.25 m, where the issue measured the
statistical maximum crossing 350 N within +-1 km/h of 370 km/h.
"""

import json
from pathlib import Path

import numpy as np
import pytest

from catenary_fe.errors import InputError
from orchestrator.results.stats import STAT_KEYS, criteria
from orchestrator.results.store import read_timeseries
from orchestrator.run import execute_run
from orchestrator.scenario import apply_overrides
from orchestrator.workflows.sweep import run_band
from orchestrator.workflows.sweep.band import (
    BAND_JSON,
    CONTACT_TENSION_KEY,
    DROPPER_KEY,
    MEMBERS_DIR,
    MESSENGER_TENSION_KEY,
    SPEED_KEY,
    STATIC_FORCE_KEY,
    band_members,
    band_verdict,
    check_band_inputs,
    combine,
    latin_hypercube,
    member_scenarios,
)

TINY_SET = {"catenary.element_length_m": 0.25, "simulation.settle_s": 0.2,
            "simulation.ramp_s": 0.2, "simulation.eval_first_span": 2,
            "simulation.eval_last_span": 2, "output.plots": False}


@pytest.fixture(scope="module")
def tiny(paper_scenario):
    return apply_overrides(paper_scenario, dict(TINY_SET, **{"band.members": 2}))


# --------------------------------------------------------------------------- the draw

def test_latin_hypercube_one_member_per_stratum_and_seeded():
    n, d = 7, 5
    u = latin_hypercube(n, d, seed=3)
    assert u.shape == (n, d) and np.all(np.abs(u) <= 1)
    for j in range(d):  # each of the n strata of [-1, 1] holds exactly one member
        strata = np.floor((u[:, j] + 1) / 2 * n).astype(int)
        assert sorted(strata) == list(range(n))
    assert np.array_equal(u, latin_hypercube(n, d, seed=3))
    assert not np.array_equal(u, latin_hypercube(n, d, seed=4))


def test_members_stay_within_the_declared_tolerances(paper_scenario):
    sc = apply_overrides(paper_scenario, {"band.members": 6, "band.seed": 11,
                                          "band.tension_pct": 3.0, "band.dropper_mm": 4.0})
    ms = band_members(sc, 350.0)
    assert len(ms) == 6 and ms == band_members(sc, 350.0)
    f0 = sc.pantograph.static_force_N
    for m in ms:
        assert abs(m[SPEED_KEY] - 350.0) <= 1.0
        assert abs(m[CONTACT_TENSION_KEY] - 1) <= 0.03
        assert abs(m[MESSENGER_TENSION_KEY] - 1) <= 0.03
        assert abs(m[STATIC_FORCE_KEY] / f0 - 1) <= 0.05
        assert len(m[DROPPER_KEY]) == sc.catenary.n_droppers
        assert max(abs(x) for x in m[DROPPER_KEY]) <= 0.004
    # the stratified draw reaches near both ends of the speed range (within one stratum)
    speeds = sorted(m[SPEED_KEY] for m in ms)
    assert speeds[0] < 350 - 1 + 2 / 6 and speeds[-1] > 350 + 1 - 2 / 6
    # a zero tolerance leaves that quantity alone
    still = apply_overrides(sc, {"band.tension_pct": 0.0, "band.dropper_mm": 0.0})
    assert all(CONTACT_TENSION_KEY not in m and DROPPER_KEY not in m
               for m in band_members(still))


def test_members_multiply_a_calibrated_tension(paper_scenario):
    sc = apply_overrides(paper_scenario, {"effects.tension.contact_factor": 0.9})
    for m, plain in zip(band_members(sc), band_members(paper_scenario)):
        assert m[CONTACT_TENSION_KEY] == pytest.approx(0.9 * plain[CONTACT_TENSION_KEY])


def test_band_refuses_what_it_cannot_do(paper_scenario):
    with pytest.raises(InputError, match="--band: the monolithic reference"):
        check_band_inputs(paper_scenario, reference=True)
    bad = apply_overrides(paper_scenario, {"band.speed_kmh": 400.0})  # below 0 km/h
    with pytest.raises(InputError, match="band member"):
        member_scenarios(bad, 100.0)


# --------------------------------------------------------------------------- the verdicts

def _summary(speed, mean, std, loss=0.0, uplift=50.0):
    st = {"mean_N": mean, "std_N": std, "stat_max_N": mean + 3 * std,
          "stat_min_N": mean - 3 * std, "max_N": mean + 2 * std, "min_N": mean - 2 * std,
          "loss_of_contact_pct": loss}
    return {"status": "completed", "speed_kmh": speed, **st, "uplift_support_max_mm": uplift,
            "criteria": criteria(st, uplift, speed)}


def _verdicts(band):
    return {c["name"].split(" (")[0]: c["verdict"] for c in band["checks"]}


def test_band_verdict_rules():
    assert band_verdict([True, True]) == "pass"
    assert band_verdict([False, False]) == "fail"
    assert band_verdict([True, False, True]) == "marginal"
    assert band_verdict([None, True]) == "pass"  # a run where it does not apply is skipped
    assert band_verdict([None, None]) is None


def test_marginal_when_the_band_crosses_the_limit():
    # stat max = mean + 3 std: 150 + 3*66 = 348 (pass), 150 + 3*67.5 = 352.5 (fail)
    nominal = _summary(370, 150.0, 66.0)
    band = combine(nominal, [_summary(369.2, 150.0, 65.0), _summary(370.8, 150.0, 67.5)])
    v = _verdicts(band)
    assert v["statistical maximum"] == "marginal"
    assert v["mean contact force"] == "pass" and v["uplift at the registration arm"] == "pass"
    # mean - 3 std < 0 throughout: the statistical minimum fails, and a fail outranks
    assert v["statistical minimum"] == "fail" and band["verdict"] == "fail"
    s = band["statistics"]["stat_max_N"]
    assert s["value"] == 348.0 and s["low"] == 345.0 and s["high"] == 352.5
    # the same band wholly beyond the limit fails, wholly inside it passes
    assert _verdicts(combine(_summary(370, 150.0, 68.0), [_summary(370, 150.0, 67.5)]))[
        "statistical maximum"] == "fail"
    # a mean from 195 to 205 N crosses its 200 N limit: marginal, and so is the run
    mean = combine(_summary(320, 195.0, 20.0), [_summary(321, 205.0, 20.0)])
    assert _verdicts(mean)["mean contact force"] == "marginal"
    assert mean["verdict"] == "marginal"
    inside = combine(_summary(305, 140.0, 37.0), [_summary(305, 141.0, 38.0)])
    assert inside["verdict"] == "pass"
    # a fail anywhere outranks a marginal check
    worse = combine(_summary(370, 150.0, 66.0, loss=1.0), [_summary(370, 150.0, 67.5, loss=2.0)])
    assert _verdicts(worse)["loss of contact"] == "fail" and worse["verdict"] == "fail"


def test_loss_of_contact_marginal_and_members_that_failed_are_left_out():
    nominal = _summary(350, 140.0, 40.0, loss=0.0)
    failed = {"status": "failed", "error": "boom"}
    band = combine(nominal, [_summary(350.5, 140.0, 40.0, loss=1.4), failed])
    assert _verdicts(band)["loss of contact"] == "marginal"
    assert band["members_in_band"] == 1 and band["members_missing"] == 1
    assert band["statistics"]["loss_of_contact_pct"]["high"] == 1.4


def test_mean_not_assessed_at_200_kmh_reads_none():
    band = combine(_summary(200, 100.0, 20.0), [_summary(199.5, 101.0, 20.0)])
    assert _verdicts(band)["mean contact force"] is None
    assert band["verdict"] == "pass"


# --------------------------------------------------------------------------- the run folder

def _band_run(sc, out: Path):
    nominal = execute_run(sc, out_parent=out, show_progress=False)
    band = run_band(sc, nominal, workers=0)
    return nominal, band


def test_band_is_reproducible_and_its_members_are_run_folders(tiny, tmp_path):
    n1, b1 = _band_run(tiny, tmp_path / "a")
    n2, b2 = _band_run(tiny, tmp_path / "b")
    assert b1["status"] == "completed" and b1["members_in_band"] == 2
    assert [m["overrides"] for m in b1["members"]] == [m["overrides"] for m in b2["members"]]
    for m1, m2 in zip(b1["members"], b2["members"]):
        for k in STAT_KEYS:
            assert m1[k] == m2[k]
    assert b1["statistics"] == b2["statistics"]
    run_dir = Path(n1["run_dir"])
    on_disk = json.loads((run_dir / BAND_JSON).read_text())
    assert on_disk["verdict"] == b1["verdict"]
    assert json.loads((run_dir / "summary.json").read_text())["band"]["verdict"] == b1["verdict"]
    folders = sorted((run_dir / MEMBERS_DIR).iterdir())
    assert len(folders) == 2
    for f, m in zip(folders, b1["members"]):
        assert Path(m["run_dir"]) == f
        ts = read_timeseries(f / "timeseries.csv")
        assert len(ts["t_s"]) > 100
        s = json.loads((f / "summary.json").read_text())
        assert s["speed_kmh"] == pytest.approx(m["overrides"][SPEED_KEY])
        assert s["mean_N"] == m["mean_N"]
        # each member really ran with its own tension and static force
        assert s["effects"]["tension"]["contact_factor"] == pytest.approx(
            m["overrides"][CONTACT_TENSION_KEY])
    # the band holds the nominal run and the members
    lo, hi = b1["statistics"]["std_N"]["low"], b1["statistics"]["std_N"]["high"]
    vals = [n1["std_N"]] + [m["std_N"] for m in b1["members"]]
    assert lo == min(vals) and hi == max(vals)


def test_ctrl_c_keeps_the_members_finished(tiny, tmp_path):
    nominal = execute_run(tiny, out_parent=tmp_path, show_progress=False)
    seen = []

    def stop_after_first(prog):  # Ctrl-C as the second member starts
        if prog.done >= 1 and prog.running == 1:
            seen.append(prog.done)
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_band(tiny, nominal, workers=0, progress=stop_after_first)
    band = json.loads((Path(nominal["run_dir"]) / BAND_JSON).read_text())
    assert band["status"] == "interrupted"
    done = [m for m in band["members"] if m["status"] == "completed"]
    assert len(done) == 1 and Path(done[0]["run_dir"], "timeseries.csv").is_file()
    assert band["members_in_band"] == 1


# --------------------------------------------------------------------------- the physics

@pytest.fixture(scope="module")
def coarse(paper_scenario):
    return apply_overrides(paper_scenario, {"catenary.element_length_m": 0.25,
                                            "output.plots": False})


@pytest.mark.slow
def test_band_at_305_kmh_passes_with_the_band_inside_the_limits(coarse, tmp_path):
    _, band = _band_run(coarse, tmp_path)
    assert band["members_in_band"] == coarse.band.members
    for c in band["checks"]:
        assert c["verdict"] in ("pass", None), c
        if c["verdict"] == "pass" and c["name"].startswith("statistical maximum"):
            assert c["high"] < c["limit"]
        if c["verdict"] == "pass" and c["name"].startswith("statistical minimum"):
            assert c["low"] > c["limit"]
    assert band["verdict"] == "pass"


@pytest.mark.slow
def test_band_at_370_kmh_statistical_maximum_reads_marginal(coarse, tmp_path):
    sc = apply_overrides(coarse, {"simulation.speed_kmh": 370.0})
    _, band = _band_run(sc, tmp_path)
    c = next(c for c in band["checks"] if c["name"].startswith("statistical maximum"))
    assert c["verdict"] == "marginal", c
    assert c["low"] < c["limit"] < c["high"]


def test_sweep_band_gives_every_point_its_band(tiny, tmp_path):
    from orchestrator.workflows.sweep import run_sweep, sweep_identity

    sc = apply_overrides(tiny, {"band.members": 1})
    res = run_sweep(sc, [(SPEED_KEY, [300.0])], out_dir=tmp_path, workers=0,
                    band=True)
    assert res["failed"] == 0
    for row in res["runs"]:
        assert row["band_verdict"] in ("pass", "marginal", "fail")
        run_dir = Path(row["run_dir"])
        band = json.loads((run_dir / BAND_JSON).read_text())
        assert band["verdict"] == row["band_verdict"] and band["members_in_band"] == 1
        (member,) = (run_dir / MEMBERS_DIR).iterdir()
        assert read_timeseries(member / "timeseries.csv")["t_s"].size > 100
        lo, hi = (row["band"]["statistics"]["mean_N"][k] for k in ("low", "high"))
        assert lo <= row["mean_N"] <= hi
    assert "band_verdict" in (tmp_path / "sweep.csv").read_text().splitlines()[0]
    # a band sweep is another sweep than the plain one; the plain one's identity is unchanged
    assert sweep_identity(sc, reference=False, fmu_override=None, check_convergence=False,
                          band=True) != sweep_identity(sc, reference=False,
                                                       fmu_override=None,
                                                       check_convergence=False)
    plain = apply_overrides(sc, {"band.members": 5})
    assert sweep_identity(plain, reference=False, fmu_override=None,
                          check_convergence=False) == sweep_identity(
        sc, reference=False, fmu_override=None, check_convergence=False)
