"""Running the pantograph FMU in a child process, and choosing where an FMU runs.

An FMU is foreign native code: in pcsim's own process, an ``abort()``, a segfault or an
endless loop in it ends or freezes the whole run, and pythonfmu 0.7 corrupts its host
interpreter after an exception (docs/pantograph.md). :class:`ChildFMU` runs the FMU in a
child process behind the same interface as :class:`~orchestrator.fmi.checked.CoSimFMU` (the
master's ``PantographPort``, and the ``set_real``/``get_real`` the effects use), in the
manner of OSP's proxy-fmu: the master's side only forwards calls over two pipes as
fixed-size binary records (:mod:`.protocol`), and turns a dead or silent child into an
:class:`~orchestrator.fmi.errors.FmuError`.

``pantograph.process`` chooses: ``"in"``, ``"child"``, or ``"auto"``: in-process for the
built-in FMUs (our own code, checked by the test suite), a child process for any other FMU.
The cost that decides this is measured by ``benchmarks/fmu_process.py`` (README).

:class:`ChildSystemFMU` does the same for an FMU of an FMU system (``pcsim run FILE.ssp``),
where the files come out of a package: there ``"auto"`` runs in this process only a file
byte-identical to a built-in FMU (:func:`is_builtin_file`).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from orchestrator.fmi.child.parent import ChildFMU, ChildSystemFMU
from orchestrator.scenario import FmuMapping

PROCESS_MODES = ("auto", "in", "child")


def _builtin_paths() -> set[Path]:
    from pantograph_fmu import vendor
    from pantograph_fmu.build import builtin_fmu_path

    p = builtin_fmu_path()
    return {p.resolve(), *((p.parent / vendor.fmu_filename(k)).resolve() for k in vendor.KINDS)}


def is_builtin_file(path: Path) -> bool:
    """Whether ``path`` holds the same bytes as one of the built-in FMUs built so far (none
    is built here)."""
    path = Path(path)
    try:
        size = path.stat().st_size
        mine = None
        for p in _builtin_paths():
            if p.is_file() and p.stat().st_size == size:
                mine = mine or hashlib.sha256(path.read_bytes()).hexdigest()
                if hashlib.sha256(p.read_bytes()).hexdigest() == mine:
                    return True
    except OSError:
        return False
    return False


def resolve_process(mode: str, fmu_path: Path) -> str:
    """``"in"`` or ``"child"`` for ``pantograph.process = mode`` and this FMU file."""
    if mode not in PROCESS_MODES:
        raise ValueError(f"process mode {mode!r}; one of {', '.join(PROCESS_MODES)}")
    if mode != "auto":
        return mode
    return "in" if Path(fmu_path).resolve() in _builtin_paths() else "child"


def open_fmu(path: Path, mapping: FmuMapping, parameters: dict[str, float], *,
             need_state: bool = False, process: str = "auto", call_timeout_s: float = 10.0,
             instance_name: str = "pantograph"):
    """Open a pantograph FMU in this process or in a child process (see the module doc).

    Returns a :class:`~orchestrator.fmi.checked.CoSimFMU` or a :class:`ChildFMU`; both are set
    up with ``setup(t0_s, static_force_N, initial_position_m)`` and closed with ``close()``.

    Raises
    ------
    InputError
        Every problem found in the FMU file, archive and mapping, before any FMU code runs.
    """
    if resolve_process(process, path) == "in":
        from orchestrator.fmi.checked import CoSimFMU

        return CoSimFMU.open(path, mapping, parameters, need_state=need_state,
                             instance_name=instance_name)
    return ChildFMU.open(path, mapping, parameters, need_state=need_state,
                         instance_name=instance_name, call_timeout_s=call_timeout_s)


__all__ = ["ChildFMU", "ChildSystemFMU", "is_builtin_file", "open_fmu", "resolve_process",
           "PROCESS_MODES"]
