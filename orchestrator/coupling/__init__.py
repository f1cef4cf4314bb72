"""The coupling of pantographs to the FE catenary, one job per module:

- :mod:`.setup`: a run's set-up (:func:`prepare`, :class:`RunSetup`, one
  :class:`PantographRun` per pantograph), its columns and the row recording;
- :mod:`.master`: the co-simulation master (:func:`run_cosim`) over one or several
  pantograph ports (the catenary's side of a macro step: :mod:`catenary_fe.macro`);
- :mod:`.monolithic`: the reference, the 3-DOF pantographs solved inside the catenary's
  own time step (:func:`run_monolithic`);
- :mod:`.pantographs`: a run's pantograph ports, each FMU opened and set up at the raised
  static state (``open_pantograph``) and wrapped in the scenario's run-time effects
  (``with_effects``, :mod:`.effects`).

``orchestrator.coupling`` re-exports what a caller of the three needs.
"""

from orchestrator.coupling.master import PantographPort, run_cosim
from orchestrator.coupling.monolithic import (
                                              reference_pantograph,
                                              reference_pantographs,
                                              run_monolithic,
)
from orchestrator.coupling.pantographs import open_pantograph, with_effects
from orchestrator.coupling.setup import (
                                              BASE_COLUMNS,
                                              PANTOGRAPH_COLUMNS,
                                              SINK_INTERVAL_S,
                                              Kinematics,
                                              PantographRun,
                                              RunResult,
                                              RunSetup,
                                              columns_for,
                                              lateral_position,
                                              new_stepper,
                                              pantograph_column,
                                              prepare,
)

__all__ = ["Kinematics", "RunSetup", "RunResult", "prepare", "run_cosim", "run_monolithic",
           "reference_pantograph", "reference_pantographs", "new_stepper", "lateral_position",
           "PantographPort", "columns_for", "SINK_INTERVAL_S", "PantographRun",
           "PANTOGRAPH_COLUMNS", "pantograph_column", "BASE_COLUMNS", "open_pantograph",
           "with_effects"]
