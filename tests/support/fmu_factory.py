"""Broken FMUs for the error tests, made from a good C FMU by editing its modelDescription.

Each builder copies the archive and rewrites only ``modelDescription.xml`` (or drops the
binary), so the failures the tests provoke come from the description alone: the same C
source and binary stay inside, as they would in a vendor's mis-packaged FMU.
"""

from __future__ import annotations

import zipfile
from collections.abc import Callable
from pathlib import Path
from xml.etree import ElementTree as ET


def alter_fmu(src: Path, dst: Path, edit: Callable[[ET.Element], None] | None = None,
              drop: Callable[[str], bool] | None = None) -> Path:
    """Copy ``src`` to ``dst`` with ``edit(root)`` applied to the model description and the
    members for which ``drop(name)`` is true left out."""
    dst.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            if drop is not None and drop(item.filename):
                continue
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml" and edit is not None:
                root = ET.fromstring(data)
                edit(root)
                data = ET.tostring(root, encoding="utf-8", xml_declaration=True)
            zout.writestr(item, data)
    return dst


def _var(root: ET.Element, name: str) -> ET.Element:
    """A variable's element: ``ScalarVariable`` (FMI 2.0) or the typed one (FMI 3.0)."""
    mv = root.find("ModelVariables")
    for sv in (mv if mv is not None else []):
        if sv.get("name") == name:
            return sv
    raise KeyError(name)


def model_exchange_only(src: Path, out_dir: Path) -> Path:
    """The CoSimulation element replaced by a ModelExchange one."""
    def edit(root: ET.Element) -> None:
        cs = root.find("CoSimulation")
        me = ET.Element("ModelExchange", {"modelIdentifier": cs.get("modelIdentifier")})
        root.insert(list(root).index(cs), me)
        root.remove(cs)
    return alter_fmu(src, out_dir / "me_only.fmu", edit)


def with_fmi_version(src: Path, out_dir: Path, version: str) -> Path:
    """The same FMU claiming another fmiVersion (e.g. "1.0", "3.0")."""
    def edit(root: ET.Element) -> None:
        root.set("fmiVersion", version)
    return alter_fmu(src, out_dir / f"fmi{version.replace('.', '_')}.fmu", edit)


def renamed_variable(src: Path, out_dir: Path, old: str, new: str) -> Path:
    """A variable renamed, so a mapping that uses the old name finds nothing (the model
    structure indices stay valid, unlike a deleted variable)."""
    def edit(root: ET.Element) -> None:
        _var(root, old).set("name", new)
    return alter_fmu(src, out_dir / f"renamed_{old.replace('.', '_')}.fmu", edit)


def with_causality(src: Path, out_dir: Path, name: str, causality: str) -> Path:
    """One variable given another causality (e.g. panto.Fc_in as an output)."""
    def edit(root: ET.Element) -> None:
        _var(root, name).set("causality", causality)
    return alter_fmu(src, out_dir / f"{name.replace('.', '_')}_{causality}.fmu", edit)


def without_state(src: Path, out_dir: Path) -> Path:
    """canGetAndSetFMUstate and canSerializeFMUstate (FMI 3.0: ...FMUState) set to false."""
    def edit(root: ET.Element) -> None:
        cs = root.find("CoSimulation")
        s = "State" if root.get("fmiVersion") == "3.0" else "state"
        cs.set(f"canGetAndSetFMU{s}", "false")
        cs.set(f"canSerializeFMU{s}", "false")
    return alter_fmu(src, out_dir / "no_state.fmu", edit)


def without_binary(src: Path, out_dir: Path) -> Path:
    """No binaries/ folder at all (a source-only FMU)."""
    return alter_fmu(src, out_dir / "no_binary.fmu", drop=lambda n: n.startswith("binaries/"))
