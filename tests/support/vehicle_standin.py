"""A stand-in vehicle FMU (pythonfmu, FMI 2.0) with the vehicle interface
(vehicle_fmu/interface.py): a prescribed roof motion at the pantograph's mounting point, a
sine in time,

    roof_z_m = amplitude_z_m * sin(2 pi frequency_z_hz t),  roof_vz_m_s its derivative,
    roof_y_m = amplitude_y_m * sin(2 pi frequency_y_hz t),  roof_vy_m_s its derivative,

with the inputs ``position_m`` and ``roof_force_N`` echoed to the outputs ``position_seen_m``
and ``roof_force_seen_N`` (what the master handed over). Amplitudes 0: a flat, straight
track. Built in a subprocess (the builder imports the slave: docs/references/fmi_notes.md,
"Slave module names are global")."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

SLAVE = '''
import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class PcsimRoofSine(Fmi2Slave):
    author = "pcsim tests"
    description = "prescribed roof motion (a sine in time): a stand-in vehicle"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        C, V = Fmi2Causality, Fmi2Variability
        for name, unit in (("amplitude_z_m", "m"), ("frequency_z_hz", "Hz"),
                           ("amplitude_y_m", "m"), ("frequency_y_hz", "Hz")):
            setattr(self, name, 0.0 if name.startswith("amplitude") else 1.0)
            self.register_variable(Real(name, causality=C.parameter, variability=V.fixed,
                                        description=f"{name} [{unit}]"))
        for name, unit in (("position_m", "m"), ("roof_force_N", "N")):
            setattr(self, name, 0.0)
            self.register_variable(Real(name, causality=C.input, variability=V.continuous,
                                        description=f"{name} [{unit}]"))
        self.t = 0.0
        self.register_variable(Real("t", causality=C.local, variability=V.continuous,
                                    description="time [s]"))
        for name, unit, getter in (
                ("roof_z_m", "m", lambda: self._wave("z")[0]),
                ("roof_vz_m_s", "m/s", lambda: self._wave("z")[1]),
                ("roof_y_m", "m", lambda: self._wave("y")[0]),
                ("roof_vy_m_s", "m/s", lambda: self._wave("y")[1]),
                ("position_seen_m", "m", lambda: self.position_m),
                ("roof_force_seen_N", "N", lambda: self.roof_force_N)):
            self.register_variable(Real(name, causality=C.output, variability=V.continuous,
                                        initial="exact", start=0.0,
                                        description=f"{name} [{unit}]", getter=getter))

    def _wave(self, axis):
        a = getattr(self, f"amplitude_{axis}_m")
        w = 2.0 * math.pi * getattr(self, f"frequency_{axis}_hz")
        return a * math.sin(w * self.t), a * w * math.cos(w * self.t)

    def do_step(self, current_time, step_size):
        self.t = current_time + step_size
        return True
'''


def build_roof_sine_fmu(out_dir: Path) -> Path:
    """``PcsimRoofSine.fmu`` in ``out_dir``."""
    out_dir = Path(out_dir).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="pcsim_roofsine_") as tmp:
        stage = Path(tmp)
        script = stage / "pcsim_roof_sine.py"
        script.write_text(SLAVE)
        dest = stage / "out"
        cmd = [sys.executable, "-m", "pythonfmu", "build", "-f", str(script), "-d", str(dest),
               "--handle-state", "--serialize-state"]
        env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
        res = subprocess.run(cmd, cwd=stage, env=env, capture_output=True, text=True)
        built = dest / "PcsimRoofSine.fmu"
        if res.returncode != 0 or not built.exists():
            raise RuntimeError(f"pythonfmu build failed:\n{res.stdout}{res.stderr}")
        target = out_dir / built.name
        shutil.move(str(built), target)
    return target
