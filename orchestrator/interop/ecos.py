"""Run an SSP package written by :func:`.ssp.export_ssp` on Vico's ecos (ecospy).

ecos applies an SSP parameter set only when it is named (``ecos simulate --parameterSet
pcsim``, ``EcosSimulation.init(parameter_set="pcsim")``): without the name every FMU keeps its
own start values, a different pantograph (our pythonfmu FMU's plate mass is 0 by default).
:func:`run_ssp_ecos` names :data:`.ssp.PARAMETER_SET`. ecos applies the connections'
``ssc:LinearTransformation`` (a kN pantograph against the catenary's newtons). Its fixed-step
algorithm steps every FMU from the same instant and then copies the connected values: the
Jacobi scheme with held inputs, like libcosim's.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from catenary_fe.errors import PcsimError


def available() -> str | None:
    """None if ecospy can be imported, else why not (its library needs libtbb.so.12)."""
    try:
        import ecospy  # noqa: F401
    except Exception as exc:  # ImportError, or its shared library failing to load
        return f"ecospy cannot be loaded: {exc}"
    return None


def run_ssp_ecos(path: Path, *, step_s: float | None = None,
                 parameter_set: str | None = None) -> dict:
    """Step the package with ecos, applying its parameter set (default
    :data:`.ssp.PARAMETER_SET`); the same statistics as :func:`.ssp.run_ssp`, plus the values
    ecos holds after initialisation of every parameter of the set (``initial``:
    ``"component.variable"`` -> value), to check which pantograph it runs."""
    from ecospy import EcosLib, EcosSimulation

    from orchestrator.interop.ssp import PARAMETER_SET, read_ssp
    from orchestrator.results.stats import FORCE_KEYS, contact_statistics

    EcosLib.set_log_level("err")
    with tempfile.TemporaryDirectory(prefix="pcsim_ecos_") as tmp:
        sysd = read_ssp(path, Path(tmp))  # checks the package, gives timing and evaluation
        st = sysd.settings
        H = step_s or st["macro_step_s"]
        try:
            sim = EcosSimulation(step_size=H, ssp_path=str(Path(tmp)))
        except Exception as exc:  # ecospy raises plain Exception with ecos's message
            raise PcsimError(f"ecos cannot load {path}: {exc}") from None
        try:
            if not sim.init(parameter_set=parameter_set or PARAMETER_SET):
                raise PcsimError(f"ecos: initialising {path} failed: {EcosLib.get_last_error()}")

            def get(comp_var: str, integer: bool = False) -> float:
                comp, var = comp_var.split(".", 1)
                kind = "integer" if integer else "real"
                try:
                    read = sim.get_integer if integer else sim.get_real
                    return read(f"{comp}::{var}")
                except Exception as exc:
                    raise PcsimError(f"ecos: {path}: {comp} has no {kind} variable {var}: "
                                     f"{exc}") from None

            # an int in the set is an Integer variable (ssv:Integer, as read_ssp reads it)
            initial = {f"{c.name}.{k}": get(f"{c.name}.{k}", isinstance(v, int))
                       for c in sysd.components for k, v in c.parameters.items()}
            rec = st["record"]
            n = int(round(sysd.stop_time_s / H))
            out = np.empty((n + 1, 3))
            t0 = time.perf_counter()
            for k in range(n + 1):
                if k:
                    sim.step()
                out[k] = (k * H, get(rec["x_m"]), get(rec["contact_force_N"]))
            wall = time.perf_counter() - t0
            sim.terminate()
        finally:
            sim.free()
    stats = contact_statistics(out[:, 0], out[:, 1], out[:, 2], tuple(st["window_m"]),
                               st.get("lowpass_hz", 0))
    res = {k: stats[k] for k in FORCE_KEYS}
    res.update(ssp=str(path), scheme="jacobi (ecos fixed step)", macro_step_s=H, wall_s=wall,
               simulated_s=float(out[-1, 0]), window_m=st["window_m"], initial=initial,
               time_series={"t_s": out[:, 0], "x_m": out[:, 1], "contact_force_N": out[:, 2]})
    return res
