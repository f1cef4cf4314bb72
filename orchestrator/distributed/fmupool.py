"""FMUs loaded once per worker process and reused across the runs it does.

FMU handles cannot be pickled (docs/references/fmi_notes.md, fmpy #26), so no FMU ever crosses the
wire: each process opens (checks, extracts, loads) an FMU the first time a run needs it, and hands
the same instance to the next run after ``fmi2Reset`` (:meth:`CoSimFMU.reset`), as fmpy's
parameter-variation example does. ``execute_run(..., fmu_pool=worker_fmu_pool())`` is the whole use.
"""

from __future__ import annotations

import atexit
import threading
from collections import OrderedDict
from pathlib import Path
from typing import Any

from catenary_fe.errors import InputError, PcsimError

# Idle FMUs of this many different (file, mapping) keys are kept; older ones are closed, so a
# long-lived worker that saw many FMU variants does not keep all of them loaded.
MAX_KEYS = 4


class FmuPool:
    """Idle :class:`~orchestrator.fmi.checked.CoSimFMU` instances of this process, by FMU file
    (path, size, modification time), interface mapping and state need.

    :meth:`acquire` takes :meth:`CoSimFMU.open`'s arguments and returns an FMU ready for
    ``setup()``: a reset idle one when there is one, else a newly opened one; :meth:`release`
    gives it back after the run. An FMU that cannot be reset (Fatal status, closed) is
    dropped and a new one opened. Thread-safe: a worker with several threads shares one pool.
    """

    def __init__(self) -> None:
        self._idle: OrderedDict[tuple, list[Any]] = OrderedDict()
        self._checked: dict[tuple, set[frozenset]] = {}  # parameter-name sets already checked
        self._keys: dict[int, tuple] = {}  # id(fmu) -> key of the FMUs handed out
        self._lock = threading.Lock()
        self.opened = 0
        self.reused = 0
        self.last_reused = False

    @staticmethod
    def _key(path: Path, mapping, need_state: bool) -> tuple:
        p = Path(path).resolve()
        try:
            st = p.stat()
        except OSError:  # CoSimFMU.open reports a missing file properly
            return (str(p), None, None, mapping, need_state)
        return (str(p), st.st_mtime_ns, st.st_size, mapping, need_state)

    def acquire(self, path: Path, mapping, parameters: dict[str, float], *,
                need_state: bool = False):
        """An FMU for ``path`` with ``parameters`` to be set by the next ``setup()``."""
        from orchestrator.fmi.checked import CoSimFMU
        from orchestrator.fmi.checks import check_fmu

        key = self._key(path, mapping, need_state)
        names = frozenset(parameters)
        while True:
            with self._lock:
                idle = self._idle.get(key)
                fmu = idle.pop() if idle else None
                known = names in self._checked.get(key, ())
            if fmu is None:
                break
            if not known:  # other parameter names than the runs before: check them first
                _, problems = check_fmu(Path(path), mapping, parameters, need_state=need_state)
                if problems:
                    self.release(fmu, key)
                    raise InputError(problems)
            try:
                fmu.reset(parameters)
            except PcsimError:
                fmu.close()
                continue
            return self._hand_out(fmu, key, names, reused=True)
        fmu = CoSimFMU.open(Path(path), mapping, parameters, need_state=need_state)
        return self._hand_out(fmu, key, names, reused=False)

    def _hand_out(self, fmu, key: tuple, names: frozenset, *, reused: bool):
        with self._lock:
            self._checked.setdefault(key, set()).add(names)
            self._keys[id(fmu)] = key
            if reused:
                self.reused += 1
            else:
                self.opened += 1
            self.last_reused = reused
        return fmu

    def release(self, fmu, key: tuple | None = None) -> None:
        """Give an FMU back after its run (it is reset when next acquired)."""
        close = []
        with self._lock:
            key = self._keys.pop(id(fmu), key)
            if key is None:
                close.append(fmu)
            else:
                self._idle.setdefault(key, []).append(fmu)
                self._idle.move_to_end(key)
                while len(self._idle) > MAX_KEYS:
                    _, old = self._idle.popitem(last=False)
                    close.extend(old)
        for f in close:
            f.close()

    def close_all(self) -> None:
        """Close every idle FMU (at process exit)."""
        with self._lock:
            idle = [f for fs in self._idle.values() for f in fs]
            self._idle.clear()
        for f in idle:
            try:
                f.close()
            except Exception:  # at exit: nothing left to report to
                pass


_pool: FmuPool | None = None
_pool_lock = threading.Lock()


def worker_fmu_pool() -> FmuPool:
    """This process's pool (made on first use, its FMUs closed at exit)."""
    global _pool
    with _pool_lock:
        if _pool is None:
            _pool = FmuPool()
            atexit.register(_pool.close_all)
        return _pool
