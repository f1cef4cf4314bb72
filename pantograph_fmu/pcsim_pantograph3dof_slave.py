"""PythonFMU slave: the 3-DOF pantograph as an FMI 2.0 co-simulation FMU.

All of the slave's logic is in ``pcsim_pantograph3dof_slavecore`` (``pantograph_fmu/
slave_core.py``, bundled by the build), shared with the FMI 3.0 slave
``pcsim_pantograph3dof_slave3.py``; this file only binds it to pythonfmu.
"""

from __future__ import annotations

import pcsim_pantograph3dof_slavecore as _core
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Status


class Pantograph3DOF(_core.PantographSlave, Fmi2Slave):
    """The pantograph of :mod:`pcsim_pantograph3dof_slavecore` as an FMI 2.0 slave."""

    VAR, CAUSALITY, VARIABILITY, STATUS = Real, Fmi2Causality, Fmi2Variability, Fmi2Status
    INITIAL_EXACT = "exact"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._register_variables()
