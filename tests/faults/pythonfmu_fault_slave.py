"""PythonFMU slave template for the fault-injection tests: our 3-DOF pantograph that breaks.

The builder (``tests/faults/build.py``) writes this file under a name of its own per fault
(``pcsim_fault_<kind>.py``) with ``FAULT``, ``AFTER_STEPS`` and the class name replaced, so that
two fault FMUs loaded in one process never share a slave module (a module of the same name
already imported would silently run instead: docs/references/fmi_notes.md, "Slave module
names are global"). The model is the real slave,
bundled next to it, so the run is the project's own physics until the fault strikes.

Faults, each from step ``AFTER_STEPS + 1`` on:

raise
    ``do_step`` raises (pythonfmu turns that into fmi2Fatal); the text must reach the user.
discard
    ``do_step`` logs a reason and returns False (fmi2Discard).
nan / inf
    the head position becomes NaN / +Inf (status OK: only the master can notice).
slow
    ``do_step`` spends 2 ms in the model's own Python code first (a signal sent to pcsim
    then almost surely lands inside the FMU: tests/test_run_signals.py).
"""

import time

from pcsim_pantograph3dof_slave import Pantograph3DOF
from pythonfmu.enums import Fmi2Status

FAULT = "raise"  # the builder rewrites these three names per fault
AFTER_STEPS = 200


class PcsimFaultPantograph(Pantograph3DOF):
    """The pantograph with fault ``FAULT`` injected after ``AFTER_STEPS`` steps."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._n_steps = 0

    def do_step(self, current_time: float, step_size: float) -> bool:
        self._n_steps += 1
        if self._n_steps > AFTER_STEPS:
            where = f"step {self._n_steps} at t = {current_time:.4f} s"
            if FAULT == "raise":
                raise RuntimeError(f"injected fault: the model raised in {where}")
            if FAULT == "slow":
                t_end = time.perf_counter() + 0.002
                while time.perf_counter() < t_end:  # busy, so the handler runs in here
                    pass
            if FAULT == "discard":
                self.log(f"injected fault: the model discards {where}", Fmi2Status.discard)
                return False
        ok = super().do_step(current_time, step_size)
        if self._n_steps > AFTER_STEPS and FAULT in ("nan", "inf"):
            self._x[0] = float(FAULT)
        return ok
