"""Run an SSP package written by :func:`.ssp.export_ssp` on OSP's libcosim (libcosimpy).

libcosim initialises its slaves in the first step, so its record starts at t = H.
libcosim's fixed-step algorithm steps every slave from the same instant and then copies the
connected values: the Jacobi scheme with held inputs. Compare it with ``pcsim run FILE.ssp
--scheme jacobi`` (:func:`.ssp.run_ssp`), which does the same with pcsim's master.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from catenary_fe.errors import PcsimError


def available() -> str | None:
    """None if libcosimpy can be imported, else why not."""
    try:
        import libcosimpy.CosimExecution  # noqa: F401
    except Exception as exc:  # ImportError, or its shared library failing to load
        return f"libcosimpy cannot be loaded: {exc}"
    return None


def run_ssp_libcosim(path: Path, *, step_s: float | None = None) -> dict:
    """Step the package with libcosim; the same statistics as :func:`.ssp.run_ssp`."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    from orchestrator.interop.ssp import read_ssp
    from orchestrator.results.stats import FORCE_KEYS, contact_statistics

    log_output_level(CosimLogLevel.ERROR)
    with tempfile.TemporaryDirectory(prefix="pcsim_lc_") as tmp:
        sysd = read_ssp(path, Path(tmp))  # checks the package, gives timing and evaluation
        st = sysd.settings
        H = step_s or st["macro_step_s"]
        ex = CosimExecution.from_ssp_file(str(Path(tmp)), step_size=int(round(H * 1e9)))
        if ex.num_slaves() != len(sysd.components):
            raise PcsimError(f"libcosim loaded {ex.num_slaves()} of "
                             f"{len(sysd.components)} components of {path}")
        index = {s.name.decode(): s.index for s in ex.slave_infos()}

        def vr(comp, var):
            for v in ex.slave_variables(index[comp]):
                if v.name.decode() == var:
                    return v.reference
            raise PcsimError(f"libcosim: {comp} has no variable {var}")

        rec = {k: tuple(v.split(".", 1)) for k, v in st["record"].items()}
        obs = CosimObserver.create_last_value()
        ex.add_observer(obs)
        n = int(round(sysd.stop_time_s / H))
        xs, Fs = rec["x_m"], rec["contact_force_N"]
        out = np.empty((n + 1, 3))
        t0 = time.perf_counter()
        for k in range(n + 1):
            if k and not ex.step(1):
                raise PcsimError(f"libcosim: step {k} (t = {k * H:.6g} s) failed")
            x = obs.last_real_values(index[xs[0]], [vr(*xs)])[0]
            F = obs.last_real_values(index[Fs[0]], [vr(*Fs)])[0]
            out[k] = (k * H, x, F)
        wall = time.perf_counter() - t0
    # libcosim initialises its slaves in the first step: what an observer reads before it is
    # not the initial state, so the record starts after the first step
    out = out[1:]
    stats = contact_statistics(out[:, 0], out[:, 1], out[:, 2], tuple(st["window_m"]),
                               st.get("lowpass_hz", 0))
    res = {k: stats[k] for k in FORCE_KEYS}
    res.update(ssp=str(path), scheme="jacobi (libcosim fixed step)", macro_step_s=H,
               wall_s=wall, simulated_s=float(out[-1, 0]), window_m=st["window_m"],
               time_series={"t_s": out[:, 0], "x_m": out[:, 1], "contact_force_N": out[:, 2]})
    return res
