"""The co-simulation master and its set-up: the historical import path.

The coupling lives in :mod:`orchestrator.coupling` (one job per module: ``setup`` for
:func:`prepare`, :class:`RunSetup` and the recording, ``master`` for :func:`run_cosim` over
one or several pantograph ports, ``monolithic`` for the reference); this module re-exports
it, so every ``from .cosim import ...`` keeps working.
"""

from __future__ import annotations

from catenary_fe.kinematics import extrapolate as _extrapolate  # noqa: F401 (benchmarks)

from .coupling.master import PantographPort, run_cosim
from .coupling.monolithic import reference_pantograph, reference_pantographs, run_monolithic
from .coupling.setup import (BASE_COLUMNS, PANTOGRAPH_COLUMNS, SINK_INTERVAL_S, Kinematics,
                             PantographRun, RunResult, RunSetup, columns_for,
                             lateral_position, new_stepper, pantograph_column, prepare)

__all__ = ["Kinematics", "RunSetup", "RunResult", "prepare", "run_cosim", "run_monolithic",
           "reference_pantograph", "reference_pantographs", "new_stepper",
           "lateral_position", "PantographPort", "columns_for", "SINK_INTERVAL_S",
           "PantographRun", "PANTOGRAPH_COLUMNS", "pantograph_column", "BASE_COLUMNS"]
