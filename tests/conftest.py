from pathlib import Path

import pytest
from support.paths import ROOT


@pytest.fixture(scope="session")
def paper_scenario():
    from orchestrator.scenario import load_scenario

    return load_scenario(ROOT / "scenarios" / "paper.toml")


@pytest.fixture(scope="session")
def small_cat(paper_scenario):
    """The paper's catenary cut to 4 spans at 0.25 m: the stepper tests' small line."""
    from dataclasses import replace

    return replace(paper_scenario.catenary, element_length_m=0.25, n_spans=4)


@pytest.fixture
def run_cli(capsys):
    """Run `pcsim ARGS` in-process; returns (exit code, stdout, stderr)."""
    from orchestrator.cli.app import main

    def run(*args):
        code = main([str(a) for a in args])
        out = capsys.readouterr()
        return code, out.out, out.err

    return run


# --- vendor-style C FMUs, compiled once per test session into a temporary folder

@pytest.fixture(scope="session")
def c_fmu_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("c_fmus")


@pytest.fixture(scope="session")
def c3dof_fmu(c_fmu_dir) -> Path:
    from pantograph_fmu.vendor import build_c_fmu

    return build_c_fmu("c3dof", c_fmu_dir)


@pytest.fixture(scope="session")
def c3dof_fmi3_fmu(c_fmu_dir) -> Path:
    """The same C pantograph as c3dof_fmu, built as FMI 3.0."""
    from pantograph_fmu.vendor import build_c_fmu

    return build_c_fmu("c3dof", c_fmu_dir, fmi=3)


@pytest.fixture(scope="session")
def c2mass_fmu(c_fmu_dir) -> Path:
    from pantograph_fmu.vendor import build_c_fmu

    return build_c_fmu("c2mass", c_fmu_dir)


@pytest.fixture(scope="session")
def vendor_mapping():
    """The scenario mapping a user writes for the vendor-style C FMUs (forces in kN)."""
    from orchestrator.scenario import FmuMapping
    from pantograph_fmu.vendor import MAPPING

    return FmuMapping(**MAPPING)


@pytest.fixture
def private_tmp(tmp_path, monkeypatch):
    """Temporary folders of this process (FMU and package extraction) go here, to be
    counted."""
    import tempfile

    d = tmp_path / "tmp"
    d.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(d))
    return d
