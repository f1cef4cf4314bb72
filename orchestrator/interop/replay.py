"""The pantograph FMU alone, driven by a recorded contact force, in other FMI masters.

A co-simulation's ``timeseries.csv`` holds, per macro step ``k`` (row ``k+1``, time
``(k+1)*H``), the force handed to the pantograph FMU over ``[k*H, (k+1)*H]``
(``force_to_pantograph_N``) and the head position at the end of the step (``head_z_m``). Fed
the same held force, any correct FMI master must reproduce the head motion: this module does
it with ``fmpy.simulate_fmu`` and with libcosim (an override manipulator sets the input before
each step), for the interoperability check (docs/interop.md).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _held_input(t_s: np.ndarray, force_to_pantograph_N: np.ndarray) -> tuple[np.ndarray,
                                                                              np.ndarray]:
    """(step start times, force held over each step) from the recorded rows."""
    return t_s[:-1], force_to_pantograph_N[1:]


def replay_fmpy(fmu: Path, parameters: dict[str, float], t_s: np.ndarray,
                force_to_pantograph_N: np.ndarray, *, input_name: str = "contact_force",
                output_name: str = "head_displacement") -> np.ndarray:
    """Head position at every recorded time, from ``fmpy.simulate_fmu`` (co-simulation, one
    communication step per recorded step, the force applied at each step's start)."""
    from fmpy import simulate_fmu

    t0, F = _held_input(t_s, force_to_pantograph_N)
    H = float(t_s[1] - t_s[0])
    sig = np.zeros(len(t0) + 1, dtype=[("time", np.float64), (input_name, np.float64)])
    sig["time"][:-1], sig[input_name][:-1] = t0, F
    sig["time"][-1], sig[input_name][-1] = t_s[-1], F[-1]
    res = simulate_fmu(str(fmu), fmi_type="CoSimulation", start_time=0.0,
                       stop_time=float(t_s[-1]), output_interval=H, step_size=H,
                       start_values=dict(parameters), input=sig, output=[output_name])
    return np.interp(t_s, res["time"], res[output_name])


def replay_libcosim(fmu: Path, parameters: dict[str, float], t_s: np.ndarray,
                    force_to_pantograph_N: np.ndarray, *, input_name: str = "contact_force",
                    output_name: str = "head_displacement") -> np.ndarray:
    """Head position at every recorded time, from libcosim with the force overridden before
    each step. The first entry is NaN: libcosim initialises its slaves in the first step, so
    nothing observed before it is the initial state."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    t0, F = _held_input(t_s, force_to_pantograph_N)
    H = float(t_s[1] - t_s[0])
    ex = CosimExecution.from_step_size(int(round(H * 1e9)))
    i = ex.add_local_slave(CosimLocalSlave(fmu_path=str(fmu), instance_name="pantograph"))
    vrs = {v.name.decode(): v.reference for v in ex.slave_variables(i)}
    for k, val in parameters.items():
        ex.real_initial_value(i, vrs[k], float(val))
    man = CosimManipulator.create_override()
    ex.add_manipulator(man)
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    z = np.empty(len(t_s))
    for k in range(len(t_s)):
        if k:
            man.slave_real_values(i, [vrs[input_name]], [float(F[k - 1])])
            ex.step(1)
        z[k] = obs.last_real_values(i, [vrs[output_name]])[0]
    z[0] = np.nan
    return z
