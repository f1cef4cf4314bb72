"""A run's progress on the terminal: a tqdm bar on stderr, fed as a ``progress(done, total)``
callback (:func:`orchestrator.run.execute_run`'s default when it shows progress)."""

from __future__ import annotations

import sys

__all__ = ["ProgressBar"]


class ProgressBar:
    """tqdm on stderr, made on the first call, fed with absolute step counts: call it with
    the steps done and their total; :meth:`close` ends the bar (and may be called again)."""

    def __init__(self, desc: str):
        self._desc = desc
        self._t = None
        self._n = 0

    def __call__(self, done: int, total: int) -> None:
        if self._t is None:
            from tqdm import tqdm

            self._t = tqdm(total=total, desc=self._desc, unit="step", file=sys.stderr,
                           mininterval=0.5, leave=False)
        self._t.update(done - self._n)
        self._n = done

    def close(self) -> None:
        if self._t is not None:
            self._t.close()
            self._t = None
