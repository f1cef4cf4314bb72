"""The FMUs the master drives, one job per module:

- :mod:`.errors`: :class:`FmuError`, a failed FMI call or an unusable output, naming the
  function, status, simulation time and what the FMU logged;
- :mod:`.archive`: an FMU archive as untrusted input: :func:`archive_problems` (absolute or
  ``..`` members, symbolic links, zip bombs) and :func:`extract_fmu`;
- :mod:`.checks`: the model-description checks, every problem at once, before any FMU code
  runs: :func:`check_description` (FMI 2.0, co-simulation, a binary for this platform,
  state save/restore) and :func:`check_fmu` (also the pantograph mapping's variables, types,
  causalities and units, and the scenario parameters);
- :mod:`.checked`: :class:`CoSimFMU`, the one in-process FMU wrapper: checked, extracted
  and loaded by ``open``, the pantograph port in SI units, any Real variable through
  ``set_real``/``get_real``, state save/restore, reuse after ``reset``;
- :mod:`.system`: :class:`SystemFMU` (a :class:`CoSimFMU` without a pantograph mapping) and
  :func:`run_system`, the fixed-step master of an FMU system (``pcsim run FILE.ssp``);
- :mod:`.builtin`: the built-in pantograph FMUs (:data:`BUILTIN_FMUS`, built on first use by
  :func:`ensure_builtin`) and :func:`resolve_fmu`, the FMU file a scenario names;
- :mod:`.child`: :class:`ChildFMU`, the same interface with the FMU in a child process, and
  :func:`open_fmu`, which picks the process.

The names below are re-exported here; each module is imported on first use of one of its
names, so that importing this package loads no FMI library.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "FmuError": "errors", "nonfinite_output": "errors",
    "MAX_EXTRACT_BYTES": "archive", "MAX_MEMBERS": "archive", "archive_problems": "archive",
    "extract_fmu": "archive",
    "KNOWN_UNITS": "checks", "CheckedFile": "checks", "check_description": "checks",
    "check_fmu": "checks", "describe_variable": "checks",
    "CoSimFMU": "checked",
    "Connection": "system", "SystemFMU": "system", "run_system": "system",
    "BUILTIN_FMUS": "builtin", "ensure_builtin": "builtin",
    "resolve_fmu": "builtin", "is_our_pythonfmu": "builtin",
    "ChildFMU": "child", "PROCESS_MODES": "child", "open_fmu": "child",
    "resolve_process": "child",
}

__all__ = list(_EXPORTS)


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
