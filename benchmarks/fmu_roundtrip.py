"""Cost of one master round trip (set contact force + doStep + get head) on pantograph FMUs.

Prints microseconds per round trip for

* the C FMU (Panto3DOF_C) through ``CoSimFMU`` (what the master pays),
* the same FMU through fmpy's high-level ``setReal``/``doStep``/``getReal`` (ctypes arrays
  built per call), and through the raw ctypes functions (the floor for Python),
* a minimal pythonfmu FMU of the same 3-DOF model built here (so a pythonfmu figure exists
  even without the project's own pythonfmu FMU), and optionally ``--fmu PATH`` through
  ``CoSimFMU`` with the default mapping (e.g. the project's ``Pantograph3DOF.fmu``).

Usage: ``cd <worktree> && python benchmarks/fmu_roundtrip.py [-n 20000] [--fmu X.fmu]``
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import textwrap
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from orchestrator.fmi.checked import CoSimFMU  # noqa: E402
from orchestrator.scenario import FmuMapping  # noqa: E402
from pantograph_fmu.vendor import MAPPING, build_c_fmu

VENDOR_MAPPING = FmuMapping(**MAPPING)
H = 1e-3  # s, the paper's macro step


def best_of(fn, n: int, repeats: int = 5) -> float:
    """Smallest mean time per call over ``repeats`` runs of ``n`` calls (µs): the least
    disturbed by other load on the machine."""
    fn(max(n // 10, 100))  # warm-up: first calls pay for caches, expm of the step, etc.
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(n)
        best = min(best, (time.perf_counter() - t0) / n)
    return best * 1e6


def bench_cosim(path: Path, mapping: FmuMapping, n: int) -> float:
    with CoSimFMU.open(path, mapping, {}) as f:
        f.setup(0.0, 145.0, 0.0)
        k = [0]

        def run(m: int) -> None:
            for _ in range(m):
                f.set_contact_force(150.0)
                f.do_step(k[0] * H, H)  # t = t0 + k*H, never accumulated
                f.head()
                k[0] += 1
        return best_of(run, n)


def bench_fmpy(path: Path, n: int, raw: bool) -> float:
    import ctypes
    import shutil

    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    d = extract(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=d,
                    modelIdentifier=md.coSimulation.modelIdentifier)
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    k = [0]
    vin, vout = [vr["panto.Fc_in"]], [vr["panto.z_head"], vr["panto.v_head"]]
    if raw:
        set_real, do_step, get_real = fmu.dll.fmi2SetReal, fmu.dll.fmi2DoStep, fmu.dll.fmi2GetReal
        c = fmu.component
        a_vin = (ctypes.c_uint * 1)(*vin)
        a_in = (ctypes.c_double * 1)(0.15)
        a_vout = (ctypes.c_uint * 2)(*vout)
        a_out = (ctypes.c_double * 2)()

        def run(m: int) -> None:
            for _ in range(m):
                a_in[0] = 0.15
                if set_real(c, a_vin, 1, a_in) or do_step(c, k[0] * H, H, 1) or \
                        get_real(c, a_vout, 2, a_out):
                    raise RuntimeError("FMI call failed")
                k[0] += 1
    else:
        def run(m: int) -> None:
            for _ in range(m):
                fmu.setReal(vin, [0.15])
                fmu.doStep(k[0] * H, H)
                fmu.getReal(vout)
                k[0] += 1
    try:
        return best_of(run, n)
    finally:
        fmu.terminate()
        fmu.freeInstance()
        shutil.rmtree(d, ignore_errors=True)


_SLAVE = '''
import numpy as np
from scipy.linalg import expm
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Fmi2Initial, Real


class BenchPanto3DOF(Fmi2Slave):
    """Minimal 3-DOF pantograph for the round-trip benchmark (exact ZOH, SI units)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.contact_force = 145.0
        self.static_force = 145.0
        self.head_initial_position = 0.0
        self.head_displacement = 0.0
        self.head_velocity = 0.0
        self.register_variable(Real("contact_force", causality=Fmi2Causality.input))
        for n in ("static_force", "head_initial_position"):
            self.register_variable(Real(n, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed))
        for n in ("head_displacement", "head_velocity"):
            self.register_variable(Real(n, causality=Fmi2Causality.output,
                                        initial=Fmi2Initial.exact))
        m = np.array([6.2, 12.0, 10.0]); k1, k2, c1, c3 = 12340.0, 13600.0, 30.0, 64.9
        K = np.array([[k1, -k1, 0], [-k1, k1 + k2, -k2], [0, -k2, k2]])
        C = np.array([[c1, -c1, 0], [-c1, c1, 0], [0, 0, c3]])
        self.A = np.block([[np.zeros((3, 3)), np.eye(3)], [-K / m[:, None], -C / m[:, None]]])
        self.b = np.r_[0, 0, 0, -1 / m[0], 0, 0]
        self.x = np.zeros(6)
        self.h = None

    def exit_initialization_mode(self):
        fs = self.static_force
        self.xeq = np.r_[self.head_initial_position + np.cumsum([0, fs / 12340.0, fs / 13600.0]),
                         0, 0, 0]
        self.x = self.xeq.copy()
        self.head_displacement = self.x[0]

    def do_step(self, t, h):
        if h != self.h:
            M = np.zeros((7, 7)); M[:6, :6] = self.A * h; M[:6, 6] = self.b * h
            E = expm(M); self.Phi, self.Gam, self.h = E[:6, :6], E[:6, 6], h
        self.x = self.xeq + self.Phi @ (self.x - self.xeq) + self.Gam * (
            self.contact_force - self.static_force)
        self.head_displacement, self.head_velocity = self.x[0], self.x[3]
        return True
'''


def build_pythonfmu(out: Path) -> Path:
    from pythonfmu.builder import FmuBuilder

    script = out / "bench_panto3dof_slave.py"  # a name no host module has (fmi_notes.md)
    script.write_text(textwrap.dedent(_SLAVE))
    return Path(FmuBuilder.build_FMU(script, dest=out))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-n", type=int, default=20000, help="round trips per timing run")
    ap.add_argument("--fmu", type=Path, help="another FMU to time through CoSimFMU "
                    "(default mapping names: contact_force, head_displacement, ...)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        c_fmu = build_c_fmu("c3dof", tmp)
        rows = [("C FMU via CoSimFMU (the master's path)", bench_cosim(c_fmu, VENDOR_MAPPING,
                                                                       args.n)),
                ("C FMU via fmpy setReal/doStep/getReal", bench_fmpy(c_fmu, args.n, False)),
                ("C FMU via raw ctypes (floor)", bench_fmpy(c_fmu, args.n, True))]
        try:
            py_fmu = build_pythonfmu(tmp)
            rows.append(("pythonfmu FMU (minimal 3-DOF) via CoSimFMU",
                         bench_cosim(py_fmu, FmuMapping(), max(args.n // 4, 1000))))
        except Exception as exc:  # pythonfmu missing or its build failed: say so, go on
            rows.append((f"pythonfmu FMU: not measured ({exc})", float("nan")))
        if args.fmu:
            rows.append((f"{args.fmu.name} via CoSimFMU",
                         bench_cosim(args.fmu, FmuMapping(), max(args.n // 4, 1000))))
    print(f"round trip = set contact force + doStep(h = {H:g} s) + get head; best of 5")
    for name, us in rows:
        print(f"  {name:<48s} {us:8.2f} µs")


if __name__ == "__main__":
    main()
