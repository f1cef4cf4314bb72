import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))  # for paper_reference


@pytest.fixture(scope="session")
def paper_scenario():
    from orchestrator.scenario import load_scenario

    return load_scenario(ROOT / "scenarios" / "paper.toml")


@pytest.fixture
def run_cli(capsys):
    """Run `pcsim ARGS` in-process; returns (exit code, stdout, stderr)."""
    from orchestrator.cli import main

    def run(*args):
        code = main([str(a) for a in args])
        out = capsys.readouterr()
        return code, out.out, out.err

    return run
