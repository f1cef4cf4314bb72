"""pcsim build-fmu / receptance / identify through the CLI entry point."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from orchestrator.cli.app import main
from pantograph_fmu.identify import objective
from pantograph_fmu.model import PantographParams, receptance_peaks


def run(capsys, *argv):
    rc = main(list(argv))
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_receptance_default_scenario_json_and_plot(capsys, tmp_path):
    png = tmp_path / "r.png"
    rc, out, _ = run(capsys, "receptance", "--json", "--plot", str(png))
    assert rc == 0
    r = json.loads(out)
    p = PantographParams.from_mapping(r["parameters"])
    assert (r["f1_hz"], r["f2_hz"]) == pytest.approx(receptance_peaks(p), abs=1e-9)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "without_plate" in r  # the paper scenario carries a 0.2 kg plate


def test_receptance_bad_parameter_is_one_clear_line(capsys, tmp_path):
    sc = tmp_path / "s.toml"
    paper = Path(__file__).resolve().parent.parent / "scenarios" / "paper.toml"
    text = paper.read_text().replace("m2 = 12.0", "m2 = -12.0")
    sc.write_text(text.replace("c3 = 64.9", "c3 = 64.9\nm9 = 1.0"))
    rc, out, err = run(capsys, "receptance", str(sc))
    assert rc == 2 and "Traceback" not in err
    assert "pantograph.parameters" in err and "m9" in err
    sc.write_text(text)
    rc, out, err = run(capsys, "receptance", str(sc))
    assert rc == 2 and "m2" in err and "mass" in err


def test_build_fmu_out_dir_and_c_kind(capsys, tmp_path):
    from fmpy import read_model_description

    rc, out, _ = run(capsys, "build-fmu", "--out", str(tmp_path), "--json")
    r = json.loads(out)
    assert rc == 0 and r["validation_problems"] == []
    assert (tmp_path / "Pantograph3DOF.fmu").is_file()
    rc, out, err = run(capsys, "build-fmu", "--kind", "c3dof", "--out", str(tmp_path), "--json")
    r = json.loads(out)
    assert rc == 0 and r["validation_problems"] == [], err
    md = read_model_description(r["fmu"])
    assert Path(r["fmu"]).parent == tmp_path and md.coSimulation is not None
    assert {v.name for v in md.modelVariables} >= {"panto.Fc_in", "panto.z_head"}


def test_build_fmu_fmi3(capsys, tmp_path):
    from fmpy import read_model_description

    rc, out, err = run(capsys, "build-fmu", "--kind", "c3dof", "--fmi", "3", "--out",
                       str(tmp_path), "--json")
    r = json.loads(out)
    assert rc == 0 and r["validation_problems"] == [] and r["fmi"] == "3.0", err
    assert Path(r["fmu"]).name == "Panto3DOF_C_fmi3.fmu"
    assert read_model_description(r["fmu"]).fmiVersion == "3.0"
    rc, out, err = run(capsys, "build-fmu", "--kind", "catenary", "--fmi", "3", "--out",
                       str(tmp_path))
    assert rc == 2 and "--fmi 3" in err and "FMI 2.0 only" in err


def test_build_fmu_without_a_c_compiler_is_one_clear_line(capsys, tmp_path, monkeypatch):
    """A machine without the C compiler that CC names: build-fmu --kind c3dof says which
    compiler is missing and how to get one, in one line, and writes nothing."""
    monkeypatch.setenv("CC", "no-such-compiler-pcsim")
    rc, out, err = run(capsys, "build-fmu", "--kind", "c3dof", "--out", str(tmp_path))
    assert rc == 1 and out == ""
    (line,) = err.strip().splitlines()
    assert line.startswith("pcsim: error: C compiler 'no-such-compiler-pcsim' not found")
    assert "set CC" in line and not list(tmp_path.iterdir())


def test_identify_json(capsys):
    rc, out, _ = run(capsys, "identify", "--json")
    assert rc == 0
    r = json.loads(out)
    assert len(r["design"]) == 25 and len(r["coefficients"]) == 15
    for key in ("surface_optimum", "direct_optimum"):
        d = r[key]
        assert d["Y_true"] == pytest.approx(objective([d["physical"][n] for n in
                                                       r["variables"]]), abs=1e-9)
    assert set(r["sensitivities"]["direct_optimum"]) == set(r["variables"])
    rc, text, _ = run(capsys, "identify")
    assert "ANOVA" in text and "Sensitivities" in text
