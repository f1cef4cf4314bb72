"""Ctrl-C and SIGTERM end a run cleanly: its files closed, its summary marked interrupted.

Python turns SIGINT into :class:`KeyboardInterrupt` but lets SIGTERM (what ``kill``, batch
schedulers and container runtimes send) end the process at once, skipping every
``finally``: the run folder would keep a ``"running"`` summary, the last rows in the
buffer would be lost and the FMU's extraction folder left in /tmp.
:func:`sigterm_as_interrupt` raises :class:`Terminated`, a ``KeyboardInterrupt``, instead,
so the same clean-up paths serve both; the CLI exits 143 (128 + SIGTERM) for it and 130
for Ctrl-C, as shells do.

Neither may be raised *inside* an FMU. A pythonfmu FMU runs its model in this interpreter,
so a Python signal handler that raises while the FMU's code runs raises inside that code;
pythonfmu reports the exception as the call's Fatal status, and a Ctrl-C became a "failed"
run (exit 1) with a dead FMU instead of an interrupted one (exit 130). Every FMI call pcsim
makes into an in-process FMU is therefore wrapped in :data:`fmu_call` (a re-entrant
context, two integer operations): a signal that arrives inside is recorded, the call
finishes normally, and the interrupt is raised as the call returns, from pcsim's own code.

The same hold serves any short section that must not be cut in two: :data:`signals_held`
(the same object) keeps a block of the time series and the count of rows written together,
so an interrupted run's ``summary.json`` counts exactly the rows its file holds.
"""

from __future__ import annotations

import contextlib
import signal
import threading

__all__ = ["Terminated", "sigterm_as_interrupt", "exit_code_for", "signal_name", "fmu_call",
           "signals_held", "raise_if_lost", "clear_raised"]


class Terminated(KeyboardInterrupt):
    """The process received SIGTERM (raised in the main thread by the handler)."""

    signum = signal.SIGTERM


def _interrupt_for(signum: int) -> KeyboardInterrupt:
    return Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


class _FmuCall:
    """``with fmu_call:`` around a call into an FMU: SIGINT / SIGTERM arriving inside are
    held and raised on the way out (see the module docstring). Re-entrant; the handlers
    that honour it are installed by :func:`sigterm_as_interrupt`.

    A second signal while one is held is raised at once, inside the FMU's code if the FMU
    runs in this interpreter; a pythonfmu FMU then reports it as the call's failure. So when
    the call ends, the interrupt raised inside wins over whatever error the call ends with."""

    __slots__ = ("depth", "pending", "raised_inside")

    def __init__(self):
        self.depth = 0
        self.pending = 0  # the signal number held, 0 for none
        self.raised_inside = 0  # a signal raised while inside a call, 0 for none

    def __enter__(self):
        self.depth += 1

    def __exit__(self, exc_type, exc, tb):
        self.depth -= 1
        if self.depth:
            return False
        if self.raised_inside:
            signum, self.raised_inside, self.pending = self.raised_inside, 0, 0
            if exc_type is not None and issubclass(exc_type, KeyboardInterrupt):
                return False  # it came through as itself
            raise _interrupt_for(signum) from None  # the FMU's error was made of it
        if self.pending:
            signum, self.pending = self.pending, 0
            if exc_type is None:  # an error of the call itself goes first; the signal is lost
                raise _interrupt_for(signum)
        return False


fmu_call = _FmuCall()
#: ``with signals_held:`` around a section that must finish once begun (see the docstring)
signals_held = fmu_call


# The signal of the last interrupt raised, until it is seen arriving (clear_raised): an
# exception raised inside a ctypes callback (numba's and llvmlite's call back into Python) is
# printed and dropped by ctypes, so the interrupt would be lost and the run go on.
_raised = [0]


def _handler(signum, frame):
    if fmu_call.depth and not fmu_call.pending:
        fmu_call.pending = signum
        return
    # not in an FMU call, or a second signal while one is held (an FMU that never returns
    # must not make Ctrl-C useless): raise now
    fmu_call.pending = 0
    if fmu_call.depth:
        fmu_call.raised_inside = signum
    _raised[0] = signum
    raise _interrupt_for(signum)


def raise_if_lost() -> None:
    """Raise the interrupt again if one was raised and never arrived (it was dropped inside a
    ctypes callback); a run calls this at each block it writes."""
    if _raised[0]:
        signum, _raised[0] = _raised[0], 0
        raise _interrupt_for(signum)


def clear_raised() -> None:
    """The interrupt raised has arrived where it is handled: nothing is lost."""
    _raised[0] = 0


@contextlib.contextmanager
def sigterm_as_interrupt():
    """Within the block, SIGTERM raises :class:`Terminated` and SIGINT
    :class:`KeyboardInterrupt`, except inside an FMU call (:data:`fmu_call`), where they are
    held until the call returns; the previous handlers are put back afterwards. Outside the
    main thread (where Python cannot set handlers) a no-op."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.signal(s, _handler) for s in (signal.SIGTERM, signal.SIGINT)}
    clear_raised()
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        clear_raised()


def signal_name(exc: BaseException) -> str:
    """``"SIGTERM"`` or ``"SIGINT"`` for an interrupt exception."""
    return "SIGTERM" if isinstance(exc, Terminated) else "SIGINT"


def exit_code_for(exc: BaseException) -> int:
    """128 + the signal number: 143 for SIGTERM, 130 for Ctrl-C."""
    return 128 + (signal.SIGTERM if isinstance(exc, Terminated) else signal.SIGINT)
