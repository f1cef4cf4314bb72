"""Every SSP package the tests export goes through :func:`export_valid`: written by
``export_ssp``, then validated against the SSP 1.0 schema that fmpy ships and loaded by fmpy's
own SSP reader (``fmpy.ssp.ssd.read_ssd``, which validates too)."""

from __future__ import annotations

import os
import zipfile
from pathlib import Path


def schema_problems(path: Path) -> list[str]:
    """What the SSP 1.0 XSD finds wrong with the package's SystemStructure.ssd."""
    import fmpy
    from lxml import etree

    xsd = Path(os.path.dirname(fmpy.__file__)) / "ssp" / "schema" / \
        "SystemStructureDescription.xsd"
    schema = etree.XMLSchema(file=str(xsd))
    with zipfile.ZipFile(path) as zf:
        doc = etree.fromstring(zf.read("SystemStructure.ssd"))
    schema.validate(doc)
    return [f"line {e.line}: {e.message}" for e in schema.error_log]


def assert_valid_package(path: Path):
    """The package validates and fmpy reads it; returns fmpy's SystemStructureDescription."""
    from fmpy.ssp.ssd import read_ssd

    problems = schema_problems(path)
    assert problems == [], problems
    return read_ssd(str(path))  # validates again, then reads


def export_valid(sc, out: Path, **kw) -> Path:
    """``export_ssp`` and :func:`assert_valid_package` on what it wrote."""
    from orchestrator.interop.ssp import export_ssp

    path = export_ssp(sc, out, **kw)
    assert_valid_package(path)
    return path
