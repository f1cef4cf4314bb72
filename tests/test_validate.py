"""`pcsim validate`: the table's structure, the EN 50318:2002 quantities reported in range
and today's figures (support/pinned.py), and the verdict arithmetic."""

import json

import pytest
from support.pinned import EN50318_2002, assert_run_pinned

from orchestrator.workflows.validation import ranges as R
from orchestrator.workflows.validation.table import make_row, markdown, verdict

# The EN 50318:2002 quantities docs/validation.md reports in range (0.1 m elements, the
# default step: the corrected mass at 0.5 ms; the same set as with the former 1 ms step):
# all eight at 300 km/h, and mean, actual maximum, uplift and loss of contact at 250 km/h.
IN_RANGE = {300.0: list(R.EN50318_2002[300.0]),
            250.0: ["mean_N", "max_N", "uplift_support_max_mm", "loss_of_contact_pct"]}


def test_row_distance_and_verdict():
    above = make_row("c", "q", "N", 250.0, 26.0, 31.0, 33.5)
    below = make_row("c", "q", "N", 250.0, 50.0, 75.0, 37.25)
    inside = make_row("c", "q", "N", 250.0, 110.0, 120.0, 118.0)
    edge = make_row("c", "q", "%", 250.0, 0.0, 0.0, 0.0)
    assert above["outside_by"] == pytest.approx(2.5) and not above["in_range"]
    assert below["outside_by"] == pytest.approx(-12.75) and not below["in_range"]
    assert inside["outside_by"] == 0.0 and inside["in_range"]
    assert edge["in_range"]
    assert verdict(above) == "OUTSIDE by +2.5 N"
    failed = make_row("c", "q", "N", 250.0, 0.0, 1.0, None)
    assert failed["in_range"] is False and "FAILED" in verdict(failed)
    free = make_row("c", "q", "N", 305.0, None, None, 150.0, reference=100.0)
    assert free["in_range"] is None and verdict(free) == "reported (+50.0 %)"


@pytest.mark.slow
def test_validate_en50318_json(run_cli, tmp_path):
    code, out, err = run_cli("validate", "--case", "en50318-2002", "--json", "--out",
                             tmp_path, "--workers", "2")
    assert code == 0, err
    r = json.loads(out)
    (case,) = r["cases"]
    assert case["case"] == "en50318-2002"
    rows = case["rows"]
    assert len(rows) == 16  # 8 quantities x 2 speeds
    assert {(row["key"], row["speed_kmh"]) for row in rows} == {
        (k, v) for v in (250.0, 300.0) for k in R.EN50318_2002[v]}
    runs = {run["speed_kmh"]: run for run in case["runs"]}
    for row in rows:  # each row: its speed's run, against the standard's range at that speed
        assert row["result"] == runs[row["speed_kmh"]][row["key"]]
        assert (row["low"], row["high"]) == R.EN50318_2002[row["speed_kmh"]][row["key"]]
    for v, pinned in EN50318_2002.items():
        assert_run_pinned(runs[v], pinned, f"EN 50318:2002 reference model, {v:g} km/h")
    got = {(row["key"], row["speed_kmh"]): row for row in rows}
    for v, keys in IN_RANGE.items():
        for k in keys:
            assert got[(k, v)]["in_range"], got[(k, v)]
    assert all(run["element_length_m"] == 0.1 for run in case["runs"])
    for f in ("validation.md", "validation.json", "validation.png"):
        assert (tmp_path / f).stat().st_size > 0
    md = (tmp_path / "validation.md").read_text()
    assert md.count("\n| ") == 16 + 1  # header + one line per row
    assert json.loads((tmp_path / "validation.json").read_text())["summary"] == r["summary"]
    assert markdown(r) == md


@pytest.mark.slow
def test_validate_paper_case_structure(tmp_path):
    """The paper case's rows at a coarse mesh (0.25 m, so the figures are not the reported
    ones): every row of Table 3, the presag, wave speed, peaks and Tables 8-9 is there, the
    dropper lengths (design formulas, mesh-free) are in range, and the decided 430 km/h
    standard-deviation gap is reported as outside, not hidden."""
    from orchestrator.workflows.validation import run_cases

    r = run_cases(["paper"], out_dir=tmp_path, workers=2,
                  overrides={"catenary.element_length_m": 0.25})
    rows = r["cases"][0]["rows"]
    by_key = {}
    for row in rows:
        by_key.setdefault(row["key"], []).append(row)
    assert len(by_key["dropper_length_m"]) == 8
    assert all(row["in_range"] for row in by_key["dropper_length_m"])
    assert len(by_key["presag_max_m"]) == 2 and len(by_key["wave_speed_kmh"]) == 1
    assert len(by_key["receptance_peak_hz"]) == 2
    assert {row["speed_kmh"] for row in by_key["std_N"]} == {305.0, 370.0, 430.0}
    (std430,) = [row for row in by_key["std_N"] if row["speed_kmh"] == 430.0]
    assert std430["in_range"] is False and std430["outside_by"] < -10.0
    free = [row for row in rows if row["low"] is None]
    assert free and all(row["in_range"] is None and row["reference"] is not None
                        for row in free)


def test_a_failed_run_is_reported_and_exits_nonzero(tmp_path, monkeypatch):
    from catenary_fe.errors import PcsimError
    from orchestrator.workflows.validation import cases

    def fake_map(tasks, workers=None, scheduler=None, worker_wait_s=None):
        return [{"speed_kmh": kw["speed_kmh"], "status": "failed", "error": "boom"}
                for _, kw in tasks]

    monkeypatch.setattr(cases, "map_tasks", fake_map)
    with pytest.raises(PcsimError, match="2 validation run.*boom"):
        cases.run_cases(["en50318-2002"], out_dir=tmp_path, workers=0)
    md = (tmp_path / "validation.md").read_text()
    assert md.count("FAILED (no result)") == 16
