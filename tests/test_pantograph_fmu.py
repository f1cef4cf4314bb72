"""The built Pantograph3DOF FMU, driven through fmpy: validation, variables, initial state,
bit-level agreement with the NumPy model, closed forms, state rollback, bad parameters."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from catenary_fe.errors import InputError
from pantograph_fmu import build
from pantograph_fmu.fmi_driver import FmuPantograph
from pantograph_fmu.model import DiscreteStepper, PantographParams, ground_offset, static_state

PAPER = dict(m1=6.0, m2=12.0, m3=10.0, k1=12340.0, k2=13600.0, k3=0.0, c1=30.0, c2=0.0,
             c3=64.9)
ALL_OUT = ("head_displacement", "frame_displacement", "lower_frame_displacement",
           "head_velocity", "frame_velocity", "lower_frame_velocity")


@pytest.fixture(scope="session")
def fmu_path(tmp_path_factory) -> Path:
    return build.build_fmu(tmp_path_factory.mktemp("fmu"))


def test_fmu_validates_and_declares_state_handling(fmu_path):
    assert validate_fmu(str(fmu_path)) == []
    md = read_model_description(str(fmu_path))
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    by = {v.name: v for v in md.modelVariables}
    for name in ("m1", "m2", "m3", "k1", "k2", "k3", "c1", "c2", "c3", "plate_mass",
                 "static_force", "head_initial_position", "contact_force", *ALL_OUT):
        assert name in by, name
    for v in md.modelVariables:
        assert v.description and v.description.rstrip().endswith("]"), v.name  # "[unit]"
        if v.causality == "output":
            assert v.initial == "exact" and v.start is not None
        if v.causality == "parameter":
            assert v.variability in ("fixed", "tunable")
    assert "compressive" in by["contact_force"].description


def test_initial_state_is_static_equilibrium(fmu_path):
    par = dict(PAPER, plate_mass=0.2, static_force=175.0, head_initial_position=0.12)
    with FmuPantograph(fmu_path, par, outputs=ALL_OUT) as f:
        got = np.array(f.outputs())
        p = PantographParams(**{k: v for k, v in par.items() if k != "head_initial_position"})
        want = static_state(p, 0.12, 175.0)
        assert np.array_equal(got, want)
        # Held at the static force, an equilibrium stays put (round-off only).
        for _ in range(100):
            out = f.step([175.0], 1e-3)
        assert np.max(np.abs(np.array(out) - want)) < 1e-12


@pytest.mark.parametrize("k3", [0.0, 2500.0])
def test_step_response_bit_identical_to_numpy_model(fmu_path, k3):
    par = dict(PAPER, k3=k3, static_force=160.0, head_initial_position=0.05)
    p = PantographParams(**{k: v for k, v in par.items() if k != "head_initial_position"})
    st = DiscreteStepper(p, ground_offset=ground_offset(p, 0.05, 160.0))
    x = static_state(p, 0.05, 160.0)
    rng = np.random.default_rng(4)
    forces = 160.0 + 40.0 * rng.standard_normal(300)
    with FmuPantograph(fmu_path, par, outputs=ALL_OUT) as f:
        for F in forces:
            out = f.step([F], 1e-3)
            x = st.step(x, F, 1e-3, 160.0)
            # Same bundled code, same floating-point operations: identical bits.
            assert np.array_equal(np.array(out), x)


def test_closed_form_free_head_mass(fmu_path):
    """k1 = k2 = c1 = c2 = 0: the head is a free mass under the held force."""
    par = dict(PAPER, k1=0.0, k2=0.0, c1=0.0, c2=0.0, head_initial_position=0.01)
    F, h, n = 30.0, 2e-3, 250
    with FmuPantograph(fmu_path, par) as f:
        for _ in range(n):
            y, v = f.step([F], h)
    t = n * h
    assert y == pytest.approx(0.01 - F * t**2 / (2 * PAPER["m1"]), abs=1e-12)
    assert v == pytest.approx(-F * t / PAPER["m1"], abs=1e-12)


def test_head_acceleration_output_is_the_model_derivative(fmu_path):
    """The acceleration output is m1^-1 times the net force on the head, for the contact force
    currently set (direct feedthrough): a free head mass gives -F/m1 exactly."""
    par = dict(PAPER, k1=0.0, k2=0.0, c1=0.0, c2=0.0, head_initial_position=0.01)
    with FmuPantograph(fmu_path, par, outputs=("head_acceleration",)) as f:
        (a,) = f.step([30.0], 1e-3)
        assert a == pytest.approx(-30.0 / PAPER["m1"], rel=1e-12)
        (a,) = f.step([-12.0], 1e-3)
        assert a == pytest.approx(12.0 / PAPER["m1"], rel=1e-12)
    par = dict(PAPER, static_force=160.0, head_initial_position=0.05)
    p = PantographParams(**{k: v for k, v in par.items() if k != "head_initial_position"})
    st = DiscreteStepper(p, ground_offset=ground_offset(p, 0.05, 160.0))
    x = static_state(p, 0.05, 160.0)
    with FmuPantograph(fmu_path, par, outputs=("head_acceleration",)) as f:
        for F in (175.0, 120.0, 150.0):
            (a,) = f.step([F], 1e-3)
            x = st.step(x, F, 1e-3, 160.0)
            want = (st.A @ x + st.B @ np.array([F, 160.0, 0.0]))[3]
            assert a == pytest.approx(want, rel=1e-12, abs=1e-12)


def test_closed_form_terminal_velocity_rigid_body_mode(fmu_path):
    """k3 = 0: a net uplift dF drives the whole pantograph at dF/c3 once transients die."""
    dF = 5.0
    with FmuPantograph(fmu_path, dict(PAPER, static_force=175.0),
                       outputs=("head_velocity", "lower_frame_velocity")) as f:
        for _ in range(400):
            v1, v3 = f.step([175.0 - dF], 0.1)
    # Slowest time constant (m1+m2+m3)/c3 = 0.43 s; after 40 s it has decayed to ~1e-40.
    assert v1 == pytest.approx(dF / PAPER["c3"], rel=1e-9)
    assert v3 == pytest.approx(dF / PAPER["c3"], rel=1e-9)


def test_closed_form_static_deflection_one_long_exact_step(fmu_path):
    """k3 > 0: extra force dF deflects the head by dF*(1/k1 + 1/k2 + 1/k3). The stepper is
    exact for any h, so one 300 s step lands on the settled solution."""
    k3, dF = 3000.0, 20.0
    with FmuPantograph(fmu_path, dict(PAPER, k3=k3, static_force=150.0)) as f:
        y, v = f.step([150.0 + dF], 300.0)
    flex = 1 / PAPER["k1"] + 1 / PAPER["k2"] + 1 / k3
    assert y == pytest.approx(-dF * flex, rel=1e-9)
    assert abs(v) < 1e-12


def test_state_rollback_and_serialisation_bit_for_bit(fmu_path):
    with FmuPantograph(fmu_path, dict(PAPER, static_force=175.0), outputs=ALL_OUT) as f:
        for k in range(50):
            f.step([175.0 + 30.0 * np.sin(0.3 * k)], 1e-3)
        s = f.fmu.getFMUstate()
        k0 = f.k
        first = [f.step([190.0], 1e-3) for _ in range(5)]
        f.fmu.setFMUstate(s)
        f.k = k0
        again = [f.step([190.0], 1e-3) for _ in range(5)]
        assert first == again
        blob = f.fmu.serializeFMUstate(s)
        f.fmu.setFMUstate(f.fmu.deSerializeFMUstate(blob))
        f.k = k0
        third = [f.step([190.0], 1e-3) for _ in range(5)]
        assert first == third
        f.fmu.freeFMUstate(s)
        # And the rollback really restored something: the states differ along the way.
        assert first[0] != first[-1]


_BAD_INIT_SCRIPT = r"""
import json, os, sys
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from pantograph_fmu.fmi_driver import FmuPantograph
path = sys.argv[1]
md = read_model_description(path)
vr = {v.name: v.valueReference for v in md.modelVariables}
f = FMU2Slave(guid=md.guid, unzipDirectory=extract(path),
              modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bad")
drv = FmuPantograph.__new__(FmuPantograph)
drv.log = []
drv._make_callbacks()
f.instantiate(callbacks=drv.callbacks, loggingOn=True)
f.setupExperiment(startTime=0.0)
f.enterInitializationMode()
f.setReal([vr["m3"], vr["k2"]], [-4.0, -1.0])
status = None
try:
    f.exitInitializationMode()
except FMICallException as exc:
    status = exc.status
print(json.dumps({"status": status, "log": drv.log}), flush=True)
os._exit(0)  # pythonfmu 0.7 leaves this interpreter corrupted after that error path
"""


def test_bad_parameters_rejected_at_initialisation_with_logged_message(fmu_path):
    """Through fmpy's FMU2Slave, in a child process: pythonfmu 0.7's handling of an
    exception in exitInitializationMode corrupts the interpreter (a later garbage
    collection segfaults), so it must not run inside the test process."""
    res = subprocess.run([sys.executable, "-c", _BAD_INIT_SCRIPT, str(fmu_path)],
                         capture_output=True, text=True, cwd=Path(build.__file__).parent.parent,
                         timeout=60)
    r = json.loads(res.stdout.strip().splitlines()[-1])
    # An error status: pythonfmu maps any exception there to fmi2Fatal (4), no fmi2Error.
    assert r["status"] is not None and r["status"] >= 3
    errors = [m for s, _, m in r["log"] if s == "ERROR"]
    assert any("m3" in m and "mass" in m for m in errors)
    assert any("k2" in m for m in errors)
    assert not any("Traceback" in m for _, _, m in r["log"])


def test_driver_rejects_bad_parameters_before_the_fmu_sees_them(fmu_path):
    with pytest.raises(InputError) as ei:
        FmuPantograph(fmu_path, dict(PAPER, m2=0.0, k1=-10.0))
    text = "\n".join(ei.value.problems)
    assert "m2" in text and "k1" in text


def test_fmu_runs_its_bundled_model_not_the_hosts(fmu_path):
    with FmuPantograph(fmu_path, dict(PAPER)) as f:
        mod = sys.modules["pcsim_pantograph3dof_model"]
        assert Path(mod.__file__).resolve().parent.name == "resources"
        assert Path(mod.__file__).resolve() != (Path(build.__file__).parent / "model.py")
        f.step([145.0], 1e-3)


def test_two_instances_are_independent(fmu_path):
    with FmuPantograph(fmu_path, dict(PAPER), instance_name="a") as a, \
            FmuPantograph(fmu_path, dict(PAPER), instance_name="b") as b:
        ya = [a.step([200.0], 1e-3)[0] for _ in range(20)]
        yb = [b.step([145.0], 1e-3)[0] for _ in range(20)]
        assert ya[-1] < -1e-5 and abs(yb[-1]) < 1e-12


def test_ensure_builtin_fmu_rebuilds_on_source_change(tmp_path, monkeypatch):
    target = tmp_path / "fmus" / build.FMU_NAME
    monkeypatch.setattr(build, "builtin_fmu_path", lambda: target)
    p = build.ensure_builtin_fmu()
    assert p == target and build.is_up_to_date(p)
    mtime = p.stat().st_mtime_ns
    build.ensure_builtin_fmu()
    assert p.stat().st_mtime_ns == mtime  # up to date: not rebuilt
    monkeypatch.setattr(build, "source_hash", lambda fmi=2: "changed")
    assert not build.is_up_to_date(p)
    build.ensure_builtin_fmu()
    assert p.with_name(p.name + ".sha256").read_text().strip() == "changed"


def test_builtin_path_in_source_checkout(monkeypatch):
    root = Path(build.__file__).resolve().parent.parent
    monkeypatch.delenv(build.FMU_DIR_ENV, raising=False)
    monkeypatch.chdir(root / "tests")  # inside the checkout: a developer's build, on purpose
    assert build.builtin_fmu_path() == root / "fmus" / build.FMU_NAME


def _quick_run_force(scenario: str, fmu: Path) -> np.ndarray:
    """The contact force series (N) of a coarse, short co-simulation of ``scenario`` with
    ``fmu`` as its pantograph."""
    from dataclasses import replace

    from support.cosim import cosim
    from support.paths import ROOT

    from orchestrator.scenario import load_scenario

    sc = load_scenario(ROOT / "scenarios" / scenario).with_overrides(element_length_m=0.25)
    sc = replace(sc, simulation=replace(sc.simulation, eval_last_span=4),
                 output=replace(sc.output, plots=False))
    _, r = cosim(sc, fmu_path=fmu)
    return r.col("contact_force_N")


@pytest.mark.slow
def test_fmi3_pantograph_run_equals_fmi2(fmu_path, tmp_path):
    """`build-fmu --fmi 3` (pythonfmu3, the same slave logic and model) in a run: the contact
    force series equals the FMI 2.0 FMU's to round-off. Both FMUs run the same NumPy model on
    the same inputs, so any difference is the FMI layer's; measured 0 N."""
    f3 = build.build_fmu(tmp_path, fmi=3)
    assert read_model_description(str(f3)).fmiVersion == "3.0" and validate_fmu(str(f3)) == []
    F2 = _quick_run_force("paper.toml", fmu_path)
    F3 = _quick_run_force("paper.toml", f3)
    assert F2.size > 1000 and np.ptp(F2) > 10.0  # a real run, the force varies
    np.testing.assert_allclose(F3, F2, rtol=0, atol=1e-9)
