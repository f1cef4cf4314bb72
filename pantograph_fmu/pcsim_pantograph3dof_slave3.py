"""pythonfmu3 slave: the 3-DOF pantograph as an FMI 3.0 co-simulation FMU.

All of the slave's logic is in ``pcsim_pantograph3dof_slavecore`` (``pantograph_fmu/
slave_core.py``, bundled by the build), shared with the FMI 2.0 slave
``pcsim_pantograph3dof_slave.py``; this file only binds it to pythonfmu3 (variables typed
``Float64``).
"""

from __future__ import annotations

import pcsim_pantograph3dof_slavecore as _core
from pythonfmu3 import Float64, Fmi3Causality, Fmi3Initial, Fmi3Slave, Fmi3Status, Fmi3Variability


class Pantograph3DOF(_core.PantographSlave, Fmi3Slave):
    """The pantograph of :mod:`pcsim_pantograph3dof_slavecore` as an FMI 3.0 slave."""

    VAR, CAUSALITY, VARIABILITY, STATUS = Float64, Fmi3Causality, Fmi3Variability, Fmi3Status
    INITIAL_EXACT = Fmi3Initial.exact

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        # FMI 3.0 wants its independent variable declared
        self.time = 0.0
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous,
                                       description="simulation time [s]"))
        self._register_variables()

    def do_step(self, current_time: float, step_size: float) -> bool:
        ok = super().do_step(current_time, step_size)
        if ok:
            self.time = current_time + step_size
        return ok
