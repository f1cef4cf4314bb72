"""The vendor-style C FMUs themselves, driven with fmpy's low-level API.

The exact reference is written independently of the C code: absolute coordinates, the static
force and the ground attachment as extra held inputs, and scipy.linalg.expm, whereas the C
FMU works in deviations from equilibrium with its own Pade exponential.
"""

from __future__ import annotations

import ctypes
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu
from support.paths import ROOT

from catenary_fe.errors import PcsimError
from pantograph_fmu import vendor


class RawFmu:
    """A C FMU instance through fmpy only (no pcsim wrapper), reading every output."""

    def __init__(self, path: Path, params: dict[str, float], t0: float = 0.0):
        md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.dir = extract(str(path))
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=self.dir,
                             modelIdentifier=md.coSimulation.modelIdentifier)
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=t0)
        if params:
            self.fmu.setReal([self.vr[k] for k in params], list(params.values()))
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.out = [self.vr[n] for n in ("panto.z_head", "panto.v_head", "panto.z_frame")]

    def step(self, t: float, h: float, fc_kN: float) -> np.ndarray:
        self.fmu.setReal([self.vr["panto.Fc_in"]], [fc_kN])
        self.fmu.doStep(t, h, noSetFMUStatePriorToCurrentPoint=False)
        return np.array(self.fmu.getReal(self.out))

    def outputs(self) -> np.ndarray:
        return np.array(self.fmu.getReal(self.out))

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)


# --------------------------------------------------------------------------- exact references

def reference_3dof(p: dict[str, float]):
    """(A, B, x0, w) of the absolute 3-DOF system x' = A x + B w, w = [Fc_N, Fs_N, y_ground];
    x0 = static equilibrium with the head at z0 (docs/references/paper.md, section 4.2: y up,
    Fc pushes the head down)."""
    m = np.array([p["panto.m1"] + p["panto.m_plate"], p["panto.m2"], p["panto.m3"]])
    k1, k2, k3 = p["panto.k1"], p["panto.k2"], p["panto.k3"]
    c1, c2, c3 = p["panto.c1"], p["panto.c2"], p["panto.c3"]
    K = np.array([[k1, -k1, 0], [-k1, k1 + k2, -k2], [0, -k2, k2 + k3]])
    C = np.array([[c1, -c1, 0], [-c1, c1 + c2, -c2], [0, -c2, c2 + c3]])
    F = np.array([[-1.0, 0, 0], [0, 0, 0], [0, 1.0, k3]])  # columns: Fc, Fs, y_ground
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [-K / m[:, None], -C / m[:, None]]])
    B = np.vstack([np.zeros((3, 3)), F / m[:, None]])
    fs = 1000.0 * p["panto.F_static"]
    y = p["panto.z0"] + np.cumsum([0.0, fs / k1, fs / k2])
    return A, B, np.concatenate([y, np.zeros(3)]), np.array([fs, fs, y[2]])


def reference_2mass(p: dict[str, float]):
    """Same for the two-mass structure (head on k_head/c_head over a frame joined to ground
    by c_frame and k_frame; the frame spring's ground end, the third input, sits where it
    is unstretched at the initial equilibrium)."""
    m = np.array([p["panto.m_head"], p["panto.m_frame"]])
    kh, ch, cf = p["panto.k_head"], p["panto.c_head"], p["panto.c_frame"]
    kf = p.get("panto.k_frame", 0.0)
    K = np.array([[kh, -kh], [-kh, kh + kf]])
    C = np.array([[ch, -ch], [-ch, ch + cf]])
    F = np.array([[-1.0, 0, 0], [0, 1.0, kf]])
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-K / m[:, None], -C / m[:, None]]])
    B = np.vstack([np.zeros((2, 3)), F / m[:, None]])
    fs = 1000.0 * p["panto.F_static"]
    y = p["panto.z0"] + np.array([0.0, fs / kh])
    return A, B, np.concatenate([y, np.zeros(2)]), np.array([fs, fs, y[1]])


def exact_run(A, B, x0, w0, steps, forces_N):
    """Zero-order-hold solution: per step expm of the augmented [A h, B h; 0 0]."""
    n, nw = A.shape[0], B.shape[1]
    x, xs = x0.copy(), []
    for h, fc in zip(steps, forces_N):
        M = np.zeros((n + nw, n + nw))
        M[:n, :n], M[:n, n:] = A * h, B * h
        E = scipy.linalg.expm(M)
        w = w0.copy()
        w[0] = fc
        x = E[:n, :n] @ x + E[:n, n:] @ w
        xs.append(x.copy())
    return np.array(xs)


def _steps_and_forces(n: int, fs_N: float, seed: int):
    """A mix of step sizes (what a master with variable macro steps may do) and a force
    signal around the static force with a step, a sine and noise."""
    rng = np.random.default_rng(seed)
    steps = rng.choice([1e-4, 5e-4, 1e-3, 2e-3, 7e-3, 0.03], size=n)
    t = np.cumsum(steps)
    forces = fs_N + 40.0 * (t > 0.1) + 30.0 * np.sin(2 * np.pi * 6.5 * t) \
        + 10.0 * rng.standard_normal(n)
    return steps, forces


def _drive(fmu_path, params, steps, forces) -> tuple[np.ndarray, np.ndarray]:
    """The FMU's outputs before the first step, and after each step of ``steps`` (s) under
    ``forces`` (N, sent in kN)."""
    fmu = RawFmu(fmu_path, params)
    try:
        out0 = np.array(fmu.outputs())
        t, got = 0.0, []
        for h, fc in zip(steps, forces):
            got.append(fmu.step(t, h, fc / 1000.0))
            t += h
    finally:
        fmu.close()
    return out0, np.array(got)


# --------------------------------------------------------------------------- tests

@pytest.mark.parametrize("kind", vendor.KINDS)
def test_fmu_validates_and_ships_source(kind, c3dof_fmu, c2mass_fmu):
    fmu = {"c3dof": c3dof_fmu, "c2mass": c2mass_fmu}[kind]
    assert fmu.name == vendor.fmu_filename(kind)
    assert validate_fmu(str(fmu)) == []
    model_id = vendor.kind_info(kind).model_name
    names = zipfile.ZipFile(fmu).namelist()
    assert f"binaries/linux64/{model_id}.so" in names
    assert "sources/panto_fmu.c" in names and "sources/panto_config.h" in names
    md = read_model_description(str(fmu))
    units = {v.name: v.unit for v in md.modelVariables}
    assert units["panto.Fc_in"] == "kN" and units["panto.F_static"] == "kN"
    assert units["panto.z_head"] == "m" and units["panto.v_head"] == "m/s"
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    assert {u.name for u in md.unitDefinitions} >= {"kN", "m", "m/s"}


def test_mapping_matches_the_fmu_and_the_shipped_scenario(c3dof_fmu):
    """vendor.MAPPING (what the tests and benchmarks map) names variables the FMU has, with
    scales that turn newtons into what the FMU reads, and is what scenarios/vendor_c3dof.toml
    writes. The scales are checked by their effect: a static force of Fs newtons sent
    through them holds the grounded pantograph still with its springs compressed by Fs/k1
    and Fs/k2 (k in N/m), and dF newtons more on the contact settle the head
    dF (1/k1 + 1/k2 + 1/k3) lower."""
    from orchestrator.fmi.checks import check_fmu
    from orchestrator.scenario import FmuMapping, load_scenario

    mapping = FmuMapping(**vendor.MAPPING)
    assert load_scenario(ROOT / "scenarios" / "vendor_c3dof.toml").pantograph.mapping == mapping
    units = {v.name: v.unit for v in read_model_description(str(c3dof_fmu)).modelVariables}
    for key in ("contact_force", "static_force"):
        assert units[vendor.MAPPING[key]] == "kN"
    assert check_fmu(c3dof_fmu, mapping, {})[1] == []
    Fs, dF = 175.0, 50.0  # N
    p = dict(_P3_GROUNDED, **{"panto.F_static": Fs / mapping.static_force_scale})
    k1, k2, k3, z0 = p["panto.k1"], p["panto.k2"], p["panto.k3"], p["panto.z0"]
    fmu = RawFmu(c3dof_fmu, p)
    try:
        start = fmu.outputs()
        held = fmu.step(0.0, 1.0, Fs / mapping.contact_force_scale)
        for k in range(1, 200):  # 1 s steps (exact), the transient long gone
            settled = fmu.step(float(k), 1.0, (Fs + dF) / mapping.contact_force_scale)
    finally:
        fmu.close()
    assert start[2] == pytest.approx(z0 + Fs / k1 + Fs / k2, rel=1e-12)  # the lower frame
    assert np.allclose(held, start, rtol=0, atol=1e-12)
    assert settled[0] == pytest.approx(z0 - dF * (1 / k1 + 1 / k2 + 1 / k3), rel=1e-9)


# non-default values so that every parameter matters: k3 > 0 and c2 > 0 in one set
_P3_FREE = {"panto.m1": 8.5, "panto.m2": 10.5, "panto.m3": 14.0, "panto.k1": 12340.0,
            "panto.k2": 13600.0, "panto.k3": 0.0, "panto.c1": 30.0, "panto.c2": 0.0,
            "panto.c3": 64.9, "panto.m_plate": 0.2, "panto.F_static": 0.145, "panto.z0": 0.03}
_P3_GROUNDED = dict(_P3_FREE, **{"panto.k3": 4000.0, "panto.c2": 12.0, "panto.z0": -0.02,
                                 "panto.F_static": 0.175})


@pytest.mark.parametrize("params", [_P3_FREE, _P3_GROUNDED], ids=["k3=0", "k3>0"])
def test_c3dof_matches_scipy_exact_zoh(c3dof_fmu, params):
    A, B, x0, w0 = reference_3dof(params)
    # the reference equilibrium really is one: no acceleration under Fc = Fs
    assert np.abs(A @ x0 + B @ w0).max() < 1e-9
    steps, forces = _steps_and_forces(400, w0[0], seed=1)
    ref = exact_run(A, B, x0, w0, steps, forces)
    out0, got = _drive(c3dof_fmu, params, steps, forces)
    assert np.allclose(out0, [x0[0], 0.0, x0[2]], rtol=0, atol=1e-15)
    pos_scale = np.abs(ref[:, 0] - x0[0]).max()  # size of the motion, m
    vel_scale = np.abs(ref[:, 3]).max()
    assert pos_scale > 1e-3  # the test signal really moves the head
    err_z = np.abs(got[:, 0] - ref[:, 0]).max() / pos_scale
    err_v = np.abs(got[:, 1] - ref[:, 3]).max() / vel_scale
    err_f = np.abs(got[:, 2] - ref[:, 2]).max() / pos_scale
    print(f"C vs SciPy relative max error: z {err_z:.2e}, v {err_v:.2e}, frame {err_f:.2e}")
    assert max(err_z, err_v, err_f) < 1e-11  # measured ~4e-13; brief asks ~1e-10


@pytest.mark.parametrize("k_frame", [0.0, 50.0])
def test_c2mass_matches_scipy_exact_zoh(c2mass_fmu, k_frame):
    params = dict(vendor.default_parameters("c2mass"),
                  **{"panto.z0": 0.01, "panto.k_frame": k_frame})
    A, B, x0, w0 = reference_2mass(params)
    assert np.abs(A @ x0 + B @ w0).max() < 1e-9
    steps, forces = _steps_and_forces(300, w0[0], seed=2)
    ref = exact_run(A, B, x0, w0, steps, forces)
    _, got = _drive(c2mass_fmu, params, steps, forces)
    pos_scale = np.abs(ref[:, 0] - x0[0]).max()
    err = max(np.abs(got[:, 0] - ref[:, 0]).max() / pos_scale,
              np.abs(got[:, 1] - ref[:, 2]).max() / np.abs(ref[:, 2]).max())
    assert err < 1e-10


def test_step_size_does_not_change_the_answer(c3dof_fmu):
    """Exact ZOH: with a constant force, 1000 steps of 1 ms and 1 step of 1 s agree."""
    p = _P3_GROUNDED
    fc = p["panto.F_static"] + 0.05
    fine, coarse = RawFmu(c3dof_fmu, p), RawFmu(c3dof_fmu, p)
    try:
        for k in range(1000):
            a = fine.step(k * 1e-3, 1e-3, fc)
        b = coarse.step(0.0, 1.0, fc)
    finally:
        fine.close()
        coarse.close()
    assert abs(a[0] - p["panto.z0"]) > 1e-3
    assert np.allclose(a, b, rtol=0, atol=1e-12)


def test_closed_forms_3dof(c3dof_fmu):
    """Long after a step dF of the contact force: with k3 = 0 the pantograph sinks at the
    terminal velocity -dF/c3; with k3 > 0 it settles dF (1/k1 + 1/k2 + 1/k3) lower."""
    dF = 50.0  # N
    free = RawFmu(c3dof_fmu, _P3_FREE)
    grounded = RawFmu(c3dof_fmu, _P3_GROUNDED)
    try:
        # 200 s in 1 s steps (exact whatever the step): the slowest mode decays like
        # exp(-t) here, so the transient is far below the tolerance
        for k in range(200):
            a = free.step(float(k), 1.0, _P3_FREE["panto.F_static"] + dF / 1000)
            b = grounded.step(float(k), 1.0, _P3_GROUNDED["panto.F_static"] + dF / 1000)
    finally:
        free.close()
        grounded.close()
    assert a[1] == pytest.approx(-dF / _P3_FREE["panto.c3"], rel=1e-9)
    p = _P3_GROUNDED
    drop = dF * (1 / p["panto.k1"] + 1 / p["panto.k2"] + 1 / p["panto.k3"])
    assert b[0] == pytest.approx(p["panto.z0"] - drop, rel=1e-9)


def test_equilibrium_holds_under_static_force(c2mass_fmu):
    p = dict(vendor.default_parameters("c2mass"), **{"panto.z0": 0.2})
    fmu = RawFmu(c2mass_fmu, p)
    try:
        start = fmu.outputs()
        for k in range(500):
            out = fmu.step(k * 1e-3, 1e-3, p["panto.F_static"])
    finally:
        fmu.close()
    assert start[0] == 0.2 and start[1] == 0.0
    assert start[2] == pytest.approx(0.2 + 1000 * p["panto.F_static"] / p["panto.k_head"])
    assert np.allclose(out, start, rtol=0, atol=1e-14)


@pytest.mark.parametrize("kind", vendor.KINDS)
def test_rollback_and_serialized_state_replay_bit_for_bit(kind, c3dof_fmu, c2mass_fmu):
    path = {"c3dof": c3dof_fmu, "c2mass": c2mass_fmu}[kind]
    fs = vendor.default_parameters(kind)["panto.F_static"]
    forces = fs + 0.03 * np.sin(np.arange(60) * 0.37)
    fmu = RawFmu(path, {})
    other = RawFmu(path, {})
    try:
        for k in range(30):
            fmu.step(k * 1e-3, 1e-3, forces[k])
        state = fmu.fmu.getFMUstate()
        blob = fmu.fmu.serializeFMUstate(state)
        first = [fmu.step(k * 1e-3, 1e-3, forces[k]) for k in range(30, 60)]
        fmu.fmu.setFMUstate(state)
        again = [fmu.step(k * 1e-3, 1e-3, forces[k]) for k in range(30, 60)]
        # a serialized state moves the history into another instance
        st2 = other.fmu.deSerializeFMUstate(blob)
        other.fmu.setFMUstate(st2)
        moved = [other.step(k * 1e-3, 1e-3, forces[k]) for k in range(30, 60)]
        fmu.fmu.freeFMUstate(state)
        other.fmu.freeFMUstate(st2)
    finally:
        fmu.close()
        other.close()
    assert np.abs(first[-1][0] - first[0][0]) > 0  # the replayed stretch actually moves
    assert np.array_equal(np.array(first), np.array(again))
    assert np.array_equal(np.array(first), np.array(moved))


def test_deserialize_rejects_foreign_bytes(c3dof_fmu):
    fmu = RawFmu(c3dof_fmu, {})
    try:
        with pytest.raises(FMICallException) as exc:
            fmu.fmu.deSerializeFMUstate(b"not a state of this FMU at all, wrong size")
        assert exc.value.status == 3
    finally:
        fmu.close()


def test_bad_parameters_fail_exit_initialization_naming_each(c3dof_fmu):
    """Through the raw API with a logger of our own: Error status plus one message per bad
    parameter (fmpy's default logger would only print them)."""
    from fmpy import fmi2

    msgs: list[str] = []

    def logger(env, name, status, category, message):
        msgs.append(message.decode())

    cb = fmi2.fmi2CallbackFunctions()
    cb.logger = fmi2.fmi2CallbackLoggerTYPE(logger)
    cb.allocateMemory = fmi2.fmi2CallbackAllocateMemoryTYPE(fmi2.calloc)
    cb.freeMemory = fmi2.fmi2CallbackFreeMemoryTYPE(fmi2.free)
    from fmpy.logging import addLoggerProxy

    addLoggerProxy(ctypes.byref(cb))
    md = read_model_description(str(c3dof_fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    d = extract(str(c3dof_fmu))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier="Panto3DOF_C")
    fmu.instantiate(callbacks=cb)
    try:
        fmu.setupExperiment(startTime=0.0)
        fmu.setReal([vr["panto.m2"], vr["panto.k1"], vr["panto.c3"]], [0.0, -5.0, -1.0])
        fmu.enterInitializationMode()
        with pytest.raises(FMICallException) as exc:
            fmu.exitInitializationMode()
        assert exc.value.function == "fmi2ExitInitializationMode" and exc.value.status == 3
    finally:
        fmu.freeInstance()
        shutil.rmtree(d, ignore_errors=True)
    assert len(msgs) == 3
    assert any("panto.m2" in m and "> 0" in m for m in msgs)
    assert any("panto.k1" in m for m in msgs)
    assert any("panto.c3" in m and ">= 0" in m for m in msgs)


def test_build_reports_missing_compiler(tmp_path):
    with pytest.raises(PcsimError, match="not found"):
        vendor.build_c_fmu("c3dof", tmp_path, cc="no-such-compiler-pcsim")
    assert not list(tmp_path.glob("*.fmu"))


def test_build_reports_compiler_stderr(tmp_path, monkeypatch):
    broken = tmp_path / "panto_fmu.c"
    broken.write_text(vendor.C_SOURCE.read_text() + "\nthis is not C;\n")
    monkeypatch.setattr(vendor, "C_SOURCE", broken)
    with pytest.raises(PcsimError) as exc:
        vendor.build_c_fmu("c3dof", tmp_path / "out")
    assert "error" in str(exc.value) and "panto_fmu.c" in str(exc.value)
    assert not (tmp_path / "out" / "Panto3DOF_C.fmu").exists()


def test_unknown_kind():
    with pytest.raises(PcsimError, match="c3dof"):
        vendor.kind_info("c4dof")


def test_c_expm_against_scipy(c3dof_fmu, tmp_path):
    """The C matrix exponential itself, on matrices whose spectrum (not just norm) is large
    enough that scaling and squaring is exercised: the FMU's own steps are too gentle to
    reveal an error in the high-order Pade terms."""
    d = tmp_path / "x"
    with zipfile.ZipFile(c3dof_fmu) as zf:
        zf.extractall(d)
    lib = ctypes.CDLL(str(d / "binaries" / "linux64" / "Panto3DOF_C.so"))
    f = lib.pcsim_expm
    f.argtypes = [ctypes.c_int, ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_double)]
    rng = np.random.default_rng(7)
    worst = 0.0
    for scale in [1e-3, 0.5, 3.0, 20.0, 200.0]:
        for n in (2, 5, 7):
            # eigenvalues with negative real parts, like a damped structure, of size ~scale
            Q = rng.standard_normal((n, n))
            a = Q @ np.diag(-rng.uniform(0.1, 1.0, n) * scale) @ np.linalg.inv(Q) \
                + 0.3 * scale * (rng.standard_normal((n, n)) - rng.standard_normal((n, n)).T)
            a = np.ascontiguousarray(a)
            e = np.zeros((n, n))
            assert f(n, a.ctypes.data_as(ctypes.POINTER(ctypes.c_double)),
                     e.ctypes.data_as(ctypes.POINTER(ctypes.c_double))) == 0
            ref = scipy.linalg.expm(a)
            worst = max(worst, np.abs(e - ref).max() / max(np.abs(ref).max(), 1e-300))
    print(f"C expm vs scipy, worst relative error: {worst:.1e}")
    assert worst < 1e-10
    assert f(9, a.ctypes.data_as(ctypes.POINTER(ctypes.c_double)),
             e.ctypes.data_as(ctypes.POINTER(ctypes.c_double))) == -2  # larger than NA


@pytest.mark.slow
def test_fmi3_c_fmu_run_equals_fmi2(c3dof_fmu, c3dof_fmi3_fmu):
    """`build-fmu --kind c3dof --fmi 3` in a run of the shipped vendor scenario: the contact
    force series equals the FMI 2.0 C FMU's to round-off (the same panto_model.h behind
    both APIs; measured 0 N)."""
    from dataclasses import replace

    from support.cosim import cosim
    from support.paths import ROOT

    from orchestrator.scenario import load_scenario

    sc = load_scenario(ROOT / "scenarios" / "vendor_c3dof.toml").with_overrides(
        element_length_m=0.25)
    sc = replace(sc, simulation=replace(sc.simulation, eval_last_span=4),
                 output=replace(sc.output, plots=False))
    F2 = cosim(sc, fmu_path=c3dof_fmu)[1].col("contact_force_N")
    F3 = cosim(sc, fmu_path=c3dof_fmi3_fmu)[1].col("contact_force_N")
    assert F2.size > 1000 and np.ptp(F2) > 10.0
    np.testing.assert_allclose(F3, F2, rtol=0, atol=1e-9)


@pytest.mark.parametrize("kind", vendor.KINDS)
def test_fmi3_c_fmu_validates_and_keeps_the_fmi2_interface(kind, tmp_path):
    """The FMI 3.0 build: valid, its own file name, the same model name, variables, value
    references, units and defaults as the FMI 2.0 one, plus FMI 3.0's independent time."""
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    f2, f3 = (vendor.build_c_fmu(kind, tmp_path, fmi=v) for v in (2, 3))
    assert f3.name == vendor.fmu_filename(kind, 3) != f2.name
    assert validate_fmu(str(f3)) == []
    m2, m3 = (read_model_description(str(f)) for f in (f2, f3))
    assert (m2.fmiVersion, m3.fmiVersion) == ("2.0", "3.0")
    assert m3.modelName == m2.modelName and m3.guid != m2.guid
    assert m3.coSimulation.canGetAndSetFMUstate

    def table(md):
        return {v.name: (v.valueReference, v.causality, v.variability, v.unit, v.start)
                for v in md.modelVariables if v.name != "time"}
    assert table(m3) == table(m2)
    t = next(v for v in m3.modelVariables if v.name == "time")
    assert t.causality == "independent" and t.type == "Float64"
    with pytest.raises(PcsimError, match="FMI version 4"):
        vendor.build_c_fmu(kind, tmp_path, fmi=4)
