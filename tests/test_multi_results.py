"""Results per pantograph: summary, warnings, plots, the `pcsim run` table and
JSON, and the run folder, for one pantograph (unchanged) and for several.

No master with several pantographs is needed: one real one-pantograph run (monolithic
reference, 0.25 m, 1 ms, spans 3-5) is made once, and a two-pantograph RunResult is built
from it with a trailing pantograph whose columns are the leading one's delayed by whole
rows (so it is behind by the distance the train covers in that time), its contact force
changed by a ripple so that the two differ. Each pantograph's figures must then equal the
summary of a one-pantograph RunResult built from that pantograph's columns alone.
"""

import json
from dataclasses import replace

import numpy as np
import pytest

from orchestrator.coupling import (
    PANTOGRAPH_COLUMNS,
    PantographRun,
    RunResult,
    RunSetup,
    columns_for,
    prepare,
    run_monolithic,
)
from orchestrator.results import plots
from orchestrator.results.plots import write_plots
from orchestrator.results.stats import FORCE_KEYS
from orchestrator.results.summary import run_warnings, summarize

WINDOW_M = (100.0, 200.0)  # spans 3-4: the base run goes on to 255 m, past it
NAMES = ("leading", "trailing")


# The one-pantograph summary's keys, in order: the format every reader of summary.json
# (sweeps, calibration, validation, scripts) has relied on since before several pantographs;
# the catenary's integrator was added last when the default became the corrected mass.
ONE_PANTOGRAPH_KEYS = [
    "mean_N", "std_N", "stat_max_N", "stat_min_N", "max_N", "min_N", "loss_of_contact_pct",
    "uplift_support_max_mm", "uplift_per_support", "unfiltered", "lowpass_hz", "criteria",
    "lateral_max_m", "passed", "n_samples", "warnings", "status", "speed_kmh", "window_m",
    "wall_s", "simulated_s", "real_time_factor", "macro_step_s", "time_step_s", "scheme",
    "extrapolation_order", "iterations_mean", "not_converged_steps", "active_set_failures",
    "coupling_energy_J", "n_dof", "element_length_m", "integrator"]
NOT_REACHED_KEYS = ["warnings"] + ONE_PANTOGRAPH_KEYS[ONE_PANTOGRAPH_KEYS.index("status"):]


# ---------------------------------------------------------------- the runs

@pytest.fixture(scope="module")
def base(paper_scenario):
    """A real one-pantograph run, evaluated over WINDOW_M; about 2.5 s."""
    sc = paper_scenario.with_overrides(element_length_m=0.25)
    sc = replace(sc, simulation=replace(sc.simulation, eval_last_span=5, time_step_s=0.001,
                                        macro_step_s=0.001),
                 output=replace(sc.output, plots=False))
    setup = prepare(sc)
    r = run_monolithic(setup)
    return replace(setup, window_m=WINDOW_M), r


def _pantograph_block(r: RunResult) -> np.ndarray:
    return np.column_stack([r.pcol(0, c) for c in PANTOGRAPH_COLUMNS])


def trailing_block(r: RunResult, delay_rows: int) -> np.ndarray:
    """The leading pantograph's columns ``delay_rows`` rows late (standing at its start
    before), with a ripple of 25 N amplitude and 17 m wavelength on the contact force."""
    lead = _pantograph_block(r)
    trail = np.vstack([np.repeat(lead[:1], delay_rows, axis=0), lead[:-delay_rows]])
    x = trail[:, PANTOGRAPH_COLUMNS.index("x_m")]
    trail[:, PANTOGRAPH_COLUMNS.index("contact_force_N")] += 25.0 * np.sin(2 * np.pi * x / 17.0)
    return trail


def two_pantographs(setup: RunSetup, r: RunResult, delay_rows: int):
    """(setup, result) of a run with the leading pantograph of ``r`` and a trailing one
    built by :func:`trailing_block`."""
    lead = setup.pantographs[0]
    offset = setup.kin.speed_m_s * delay_rows * r.macro_step_s
    s2 = replace(setup, pantographs=(replace(lead, name=NAMES[0]),
                                     PantographRun(NAMES[1], offset, lead.static_force_N,
                                                   lead.z_head0_m)))
    data = np.column_stack([r.col("t_s"), _pantograph_block(r),
                            trailing_block(r, delay_rows), r.uplift_mm])
    r2 = replace(r, columns=columns_for(s2), data=data, pantograph_names=NAMES)
    assert r2.pcol(1, "x_m")[-1] < r2.pcol(0, "x_m")[-1]
    return s2, r2


def alone(setup: RunSetup, r2: RunResult, i: int):
    """Pantograph ``i`` of a several-pantograph result as a one-pantograph run."""
    s1 = replace(setup, pantographs=(replace(setup.pantographs[i], name="pantograph",
                                             offset_m=0.0),))
    data = np.column_stack([r2.col("t_s")] + [r2.pcol(i, c) for c in PANTOGRAPH_COLUMNS]
                           + [r2.uplift_mm])
    return s1, replace(r2, columns=columns_for(s1), data=data,
                       pantograph_names=("pantograph",))


def strict_json(obj) -> dict:
    from orchestrator.cli.app import to_json

    def refuse(c):
        raise ValueError(f"non-strict JSON constant {c}")

    return json.loads(to_json(obj), parse_constant=refuse)


UPLIFT = "uplift at the registration arm"

# ---------------------------------------------------------------- one pantograph


def test_one_pantograph_summary_keeps_its_format_and_figures(base):
    """One pantograph: the summary's keys as before, in order, no per-pantograph list, and
    its figures those of the statistics functions over the window (computed here directly)."""
    from orchestrator.cli.run import table_run
    from orchestrator.results.stats import contact_statistics, support_uplift

    setup, r = base
    s = summarize(setup, r)
    assert list(strict_json(s)) == ONE_PANTOGRAPH_KEYS
    t, x = r.col("t_s"), r.col("x_m")
    st = contact_statistics(t, x, r.col("contact_force_N"), setup.window_m,
                            setup.scenario.output.lowpass_hz)
    for k in ONE_PANTOGRAPH_KEYS[:7]:
        assert s[k] == st[k], k
    assert s["unfiltered"] == st["unfiltered"] and s["n_samples"] == st["n_samples"]
    up = support_uplift(t, x, r.uplift_mm / 1e3, setup.support_x_m, setup.window_m)
    assert s["uplift_support_max_mm"] == up["uplift_support_max_mm"]
    assert s["passed"] == all(c["passed"] for c in s["criteria"] if c["passed"] is not None)
    assert all("pantograph" not in c for c in s["criteria"])  # names as before
    s.update(run_dir="runs/x", fmu="f.fmu")
    table = table_run(s)
    assert "pantograph: f.fmu" in table and f"{s['std_N']:.1f}" in table
    assert "leading" not in table and "worst" not in table


def test_one_pantograph_not_reached_keeps_its_format(base):
    setup, r = base
    short = replace(r, data=r.data[r.col("x_m") < 150.0])
    s = summarize(setup, short)
    assert list(strict_json(s)) == NOT_REACHED_KEYS


# ---------------------------------------------------------------- several pantographs


@pytest.fixture(scope="module")
def pair(base):
    setup, r = base
    delay = 400  # rows of 1 ms: 34 m at 305 km/h, so the trailing one ends at 221 m
    s2, r2 = two_pantographs(setup, r, delay)
    return s2, r2, summarize(s2, r2)


def test_each_pantographs_figures_are_its_own_one_pantograph_summary(pair):
    s2, r2, summ = pair
    assert [p["name"] for p in summ["pantographs"]] == list(NAMES)
    assert summ["pantographs"][1]["offset_m"] == s2.pantographs[1].offset_m
    for i, p in enumerate(summ["pantographs"]):
        single = summarize(*alone(s2, r2, i))
        assert p["reached"] is True
        for k in FORCE_KEYS + ("unfiltered", "lateral_max_m", "n_samples"):
            assert p[k] == single[k], (p["name"], k)
        assert p["criteria"] == [c for c in single["criteria"] if c["name"] != UPLIFT]
        assert p["passed"] == all(c["passed"] for c in p["criteria"] if c["passed"] is not None)
    lead, trail = summ["pantographs"]
    # the ripple makes them differ: a mix-up of columns or windows would show
    assert trail["std_N"] > lead["std_N"] + 1.0
    # the window is each pantograph's own: the trailing one has fewer rows past it
    in_w = lambda x: int(np.count_nonzero((x >= WINDOW_M[0]) & (x <= WINDOW_M[1])))  # noqa: E731
    assert lead["n_samples"] == in_w(r2.pcol(0, "x_m"))
    assert trail["n_samples"] == in_w(r2.pcol(1, "x_m"))


def test_shared_items_and_no_leading_only_figures_at_the_top(pair):
    s2, r2, summ = pair
    lead_alone = summarize(*alone(s2, r2, 0))
    for k in FORCE_KEYS + ("unfiltered", "lateral_max_m", "n_samples"):
        assert k not in summ, k  # a reader would take the leading one's for the run's
    assert summ["uplift_support_max_mm"] == lead_alone["uplift_support_max_mm"]
    assert summ["uplift_per_support"] == lead_alone["uplift_per_support"]
    up = [c for c in summ["criteria"] if c["pantograph"] is None]
    assert [c["name"] for c in up] == [UPLIFT]
    ps = summ["pantographs"]
    for p in ps:
        mine = [c for c in summ["criteria"] if c["pantograph"] == p["name"]]
        assert [c["name"] for c in mine] == [f"{p['name']}: {c['name']}" for c in p["criteria"]]
    assert summ["passed"] == (all(p["passed"] for p in ps) and up[0]["passed"])
    # worst: the larger std and maximum, the smaller minima, each with its pantograph
    for k, pick in (("std_N", max), ("max_N", max), ("stat_min_N", min), ("min_N", min)):
        want = pick(ps, key=lambda p: p[k])
        assert summ["worst"][k] == {"value": want[k], "pantograph": want["name"]}
    assert summ["worst"]["std_N"]["pantograph"] == "trailing"
    for k in ("wall_s", "status", "scheme", "n_dof", "speed_kmh", "window_m"):
        assert summ[k] == lead_alone[k]


def test_a_failing_trailing_pantograph_fails_the_run(pair):
    s2, r2, _ = pair
    bad = r2.data.copy()
    j = r2.columns.index("trailing.contact_force_N")
    x = r2.pcol(1, "x_m")
    bad[(x > 150.0) & (x < 152.0), j] = -30.0  # lift-off in the trailing one's window
    summ = summarize(s2, replace(r2, data=bad))
    lead, trail = summ["pantographs"]
    assert lead["passed"] and not trail["passed"] and trail["loss_of_contact_pct"] > 0
    assert summ["passed"] is False
    failed = [c["name"] for c in summ["criteria"] if c["passed"] is False]
    assert "trailing: loss of contact" in failed
    assert summ["worst"]["loss_of_contact_pct"]["pantograph"] == "trailing"


def test_a_trailing_pantograph_short_of_the_window_end_is_not_reached(base):
    setup, r = base
    s2, r2 = two_pantographs(setup, r, 1000)  # 85 m behind: ends at 170 m, window to 200
    summ = summarize(s2, r2)
    lead, trail = summ["pantographs"]
    assert lead["reached"] and not trail["reached"]
    assert "mean_N" not in trail and "did not reach" in trail["note"]
    assert trail["x_last_m"] == pytest.approx(float(r2.pcol(1, "x_m")[-1]))
    assert "passed" not in summ  # not judged: one pantograph has no figures
    assert all(w["pantograph"] == "leading" for w in summ["worst"].values())
    assert {c["pantograph"] for c in summ["criteria"]} == {None, "leading"}
    out = strict_json(summ)
    assert out["pantographs"][1]["reached"] is False
    from orchestrator.cli.run import table_run

    text = table_run({**summ, "run_dir": "runs/x", "fmu": "f.fmu"})
    assert "trailing: did not reach the evaluation window's end 200 m" in text
    assert "not judged as a whole" in text


def test_few_samples_warning_is_per_pantograph(pair):
    s2, r2, _ = pair
    w = run_warnings(s2, r2, [5000, 12])
    few = [x for x in w if "samples in the evaluation window" in x]
    assert len(few) == 1 and few[0].startswith("trailing: only 12 samples")
    assert not any("samples" in x for x in run_warnings(s2, r2, [5000, None]))


def test_table_and_json_show_every_pantograph(pair):
    from orchestrator.cli.run import table_run

    s2, r2, summ = pair
    text = table_run({**summ, "run_dir": "runs/x", "fmu": "f.fmu"})
    assert "leading filtered" in text and "trailing unfiltered" in text
    assert "pantographs, leading first: leading, trailing (33.9 m behind)" in text
    assert "trailing: statistical maximum (mean + 3 sigma)" in text
    assert "leading: statistical maximum (mean + 3 sigma)" in text
    assert f"{summ['pantographs'][1]['std_N']:.1f}" in text
    assert "worst over the pantographs: " in text
    out = strict_json(summ)
    assert out["pantographs"][1]["std_N"] == summ["pantographs"][1]["std_N"]
    assert out["worst"]["std_N"]["pantograph"] == "trailing"


def test_convergence_is_compared_per_pantograph(base, pair):
    from orchestrator.cli.run import table_convergence
    from orchestrator.results.convergence import compare_per_pantograph, compare_statistics

    setup, r = base
    s2, r2, summ = pair
    same = compare_per_pantograph(summ, summ, compare_statistics)
    assert same["converged"] is True
    assert [p["name"] for p in same["pantographs"]] == list(NAMES)
    assert same["pantographs"][1]["statistics"]["std_N"]["fine"] == summ["pantographs"][1]["std_N"]
    # the trailing one stops short in the "fine" run: it cannot be judged, nor the run
    short = summarize(*two_pantographs(setup, r, 1000))
    part = compare_per_pantograph(summ, short, compare_statistics)
    assert part["pantographs"][0]["converged"] is True
    assert part["pantographs"][1]["converged"] is None and part["converged"] is None
    text = table_convergence({**part, "fine_run_dir": "runs/y"})
    assert "leading (converged)" in text and "trailing (cannot be judged)" in text


# ---------------------------------------------------------------- plots and run folder


@pytest.fixture
def captured(monkeypatch):
    """Every figure write_plots saves: {file name: [line labels]}."""
    seen = {}
    save = plots.save_figure

    def spy(fig, path, **kwargs):
        seen[path.name] = [ln.get_label() for ax in fig.axes for ln in ax.get_lines()
                           if not ln.get_label().startswith("_")]
        return save(fig, path, **kwargs)

    monkeypatch.setattr(plots, "save_figure", spy)
    return seen


def test_plots_have_one_trace_per_pantograph(pair, tmp_path, captured):
    s2, r2, summ = pair
    files = write_plots(tmp_path, s2, r2, summ)
    assert files == ["contact_force.png", "uplift.png", "force_histogram_leading.png",
                     "force_histogram_trailing.png"]
    assert all((tmp_path / f).stat().st_size > 0 for f in files)
    force = [lab for lab in captured["contact_force.png"] if "contact force" in lab]
    assert force == ["leading: contact force, raw",
                     "leading: contact force, low-pass 20 Hz (zero phase)",
                     "trailing: contact force, raw",
                     "trailing: contact force, low-pass 20 Hz (zero phase)"]
    for p in summ["pantographs"]:  # each histogram draws its own pantograph's statistics
        labels = captured[f"force_histogram_{p['name']}.png"]
        assert f"mean {p['mean_N']:.1f} N" in labels
        assert f"mean + 3σ {p['stat_max_N']:.1f} N" in labels


def test_one_pantograph_plots_as_before(base, tmp_path, captured):
    setup, r = base
    summ = summarize(setup, r)
    assert write_plots(tmp_path, setup, r, summ) == ["contact_force.png", "uplift.png",
                                                     "force_histogram.png"]
    force = [lab for lab in captured["contact_force.png"] if "contact force" in lab]
    assert force == ["contact force, raw", "contact force, low-pass 20 Hz (zero phase)"]


def test_run_folder_round_trip_with_two_pantographs(pair, tmp_path):
    from orchestrator.results.store import RunWriter, pantograph_names, read_timeseries

    s2, r2, summ = pair
    with RunWriter(tmp_path, columns_for(s2)) as w:
        w.append_block(r2.data)
    ts = read_timeseries(tmp_path)
    cols = list(ts)
    assert cols == r2.columns and "trailing.contact_force_N" in cols
    assert pantograph_names(cols) == NAMES
    back = replace(r2, data=np.column_stack([ts[c] for c in cols]),
                   pantograph_names=pantograph_names(cols))
    again = summarize(s2, back)
    # %.12g in the file: the statistics agree to far better than their printed digits
    for p, q in zip(summ["pantographs"], again["pantographs"]):
        for k in FORCE_KEYS:
            assert q[k] == pytest.approx(p[k], rel=1e-9, abs=1e-9)
    assert pantograph_names(["t_s", "x_m", "contact_force_N"]) == ("pantograph",)


def test_worst_never_hides_a_value_that_cannot_pass():
    from orchestrator.results.stats import worst_of

    w = worst_of({"leading": {"std_N": 40.0, "min_N": 20.0},
                  "trailing": {"std_N": float("nan"), "min_N": 30.0}})
    assert w["std_N"]["pantograph"] == "trailing" and w["std_N"]["value"] != 40.0
    assert w["min_N"] == {"value": 20.0, "pantograph": "leading"}
    assert "mean_N" not in w
