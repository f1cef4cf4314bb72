"""Where the repository is, for the tests that read its shipped files."""

from pathlib import Path

#: the repository's root (the folder holding ``scenarios/`` and ``tests/``)
ROOT = Path(__file__).resolve().parents[2]
