import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def cosim(sc, speed_kmh=None, fmu_path=None, **sim):
    """(setup, result) of the co-simulation of scenario ``sc`` at ``speed_kmh`` (default: its
    own) with its FMU (or ``fmu_path``), ``sim`` overriding [simulation] keys; no run
    folder. The FMU is closed whatever happens."""
    from dataclasses import replace

    from orchestrator.coupling import prepare, run_cosim
    from orchestrator.coupling.pantographs import open_pantograph
    from orchestrator.fmi.builtin import resolve_fmu

    sc = replace(sc, simulation=replace(sc.simulation, **sim))
    setup = prepare(sc, speed_kmh)
    fmu, z_off = open_pantograph(sc, fmu_path or resolve_fmu(sc), setup)
    try:
        return setup, run_cosim(setup, fmu, z_offset_m=z_off)
    finally:
        fmu.close()
sys.path.insert(0, str(Path(__file__).resolve().parent))  # for paper_reference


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
def c2mass_fmu(c_fmu_dir) -> Path:
    from pantograph_fmu.vendor import build_c_fmu

    return build_c_fmu("c2mass", c_fmu_dir)


@pytest.fixture(scope="session")
def vendor_mapping():
    """The scenario mapping a user writes for the vendor-style C FMUs (forces in kN)."""
    from orchestrator.scenario import FmuMapping
    from pantograph_fmu.vendor import MAPPING

    return FmuMapping(**MAPPING)
