"""CoSimFMU: the checks before anything runs, the SI hot path, state, errors and teardown."""

from __future__ import annotations

import hashlib
import zipfile
from dataclasses import replace

import numpy as np
import pytest
import support.fmu_factory as ff
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

from catenary_fe.errors import InputError, PcsimError
from orchestrator.fmi.checked import CoSimFMU
from orchestrator.fmi.errors import FmuError
from pantograph_fmu import vendor


@pytest.fixture
def no_fmu_code(monkeypatch):
    """Fail the test if any FMU library is loaded or instantiated (checked at teardown, as
    open() would turn the spy's exception into an InputError)."""
    calls: list[str] = []

    def spy_init(self, *a, **k):
        calls.append("load")
        raise AssertionError("FMU library loaded although the checks should have failed")

    def spy_instantiate(self, *a, **k):
        calls.append("instantiate")
        raise AssertionError("FMU instantiated although the checks should have failed")

    for cls in (FMU2Slave, FMU3Slave):
        monkeypatch.setattr(cls, "__init__", spy_init)
        monkeypatch.setattr(cls, "instantiate", spy_instantiate)
    yield calls
    assert calls == [], f"FMU code ran before the checks failed: {calls}"


def _problems(path, mapping, params=None, **kw) -> list[str]:
    with pytest.raises(InputError) as exc:
        CoSimFMU.open(path, mapping, params or {}, **kw)
    return exc.value.problems


# --------------------------------------------------------------------------- good FMUs

def test_open_setup_and_static_equilibrium_in_SI(c3dof_fmu, vendor_mapping):
    with CoSimFMU.open(c3dof_fmu, vendor_mapping, {"panto.m1": 6.5}) as f:
        assert f.sha256 == hashlib.sha256(c3dof_fmu.read_bytes()).hexdigest()
        assert f.model_name == "Panto3DOF_C" and f.guid.startswith("{")
        assert f.path == c3dof_fmu
        desc = {d["name"]: d for d in f.describe_variables()}
        assert desc["panto.Fc_in"]["causality"] == "input" and desc["panto.Fc_in"]["unit"] == "kN"
        f.setup(0.0, static_force_N=175.0, initial_position_m=0.12)
        assert f.head() == (0.12, 0.0)
        # the static force (N) went in as kN: under Fc = 175 N nothing moves
        for k in range(200):
            f.set_contact_force(175.0)
            f.do_step(k * 1e-3, 1e-3)
        z, v = f.head()
        assert z == pytest.approx(0.12, abs=1e-13) and v == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("kind", vendor.KINDS)
def test_scaling_end_to_end_terminal_velocity(kind, c3dof_fmu, c2mass_fmu, vendor_mapping):
    """Both structures run through the same mapping; an excess force of dF newtons makes the
    free-floating pantograph sink at -dF / c_ground m/s (c3, resp. c_frame), which only holds
    if the N -> kN scale is applied to the input and the static force alike."""
    path, c_ground = {"c3dof": (c3dof_fmu, "panto.c3"),
                      "c2mass": (c2mass_fmu, "panto.c_frame")}[kind]
    c = vendor.default_parameters(kind)[c_ground]
    dF = 20.0
    with CoSimFMU.open(path, vendor_mapping, {}) as f:
        f.setup(1.5, static_force_N=160.0, initial_position_m=0.0)
        for k in range(300):
            f.set_contact_force(160.0 + dF)
            f.do_step(1.5 + k * 0.1, 0.1)
        z, v = f.head()
    assert v == pytest.approx(-dF / c, rel=1e-9)
    assert z < -0.5  # it has been sinking for 30 s


def test_rollback_through_wrapper_is_bit_for_bit(c3dof_fmu, vendor_mapping):
    with CoSimFMU.open(c3dof_fmu, vendor_mapping, {}, need_state=True) as f:
        f.setup(0.0, 145.0, 0.0)
        for k in range(10):
            f.set_contact_force(145.0 + 10 * k)
            f.do_step(k * 1e-3, 1e-3)
        s = f.get_state()

        def ten_steps():
            out = []
            for k in range(10, 20):
                f.set_contact_force(145.0 + 10 * k)
                f.do_step(k * 1e-3, 1e-3)
                out.append(f.head())
            return out

        first = ten_steps()
        f.set_state(s)
        again = ten_steps()
        f.free_state(s)
        f.free_state(s)  # freeing twice is harmless
    assert first[0] != first[-1]
    assert first == again


def test_state_needs_need_state(c3dof_fmu, vendor_mapping):
    with CoSimFMU.open(c3dof_fmu, vendor_mapping, {}) as f:
        f.setup(0.0, 145.0, 0.0)
        with pytest.raises(PcsimError, match="need_state"):
            f.get_state()


def test_bad_parameter_reported_by_setup_with_fmu_message(c3dof_fmu, vendor_mapping):
    f = CoSimFMU.open(c3dof_fmu, vendor_mapping, {"panto.m3": -1.0, "panto.k2": -3.0})
    try:
        with pytest.raises(FmuError) as exc:
            f.setup(0.25, 145.0, 0.0)
    finally:
        f.close()
    e = exc.value
    assert e.function == "fmi2ExitInitializationMode" and e.status == 3 and e.time_s == 0.25
    assert "panto.m3" in str(e) and "panto.k2" in str(e) and "Panto3DOF_C.fmu" in str(e)


def test_run_failure_names_function_status_and_time(c3dof_fmu, vendor_mapping):
    with CoSimFMU.open(c3dof_fmu, vendor_mapping, {}) as f:
        f.setup(0.0, 145.0, 0.0)
        f.do_step(0.0, 1e-3)
        with pytest.raises(FmuError) as exc:
            f.do_step(0.5, 1e-3)  # skips time: the FMU refuses
    assert exc.value.function == "fmi2DoStep" and exc.value.time_s == 0.5
    assert "status 3 (error)" in str(exc.value) and "t = 0.5 s" in str(exc.value)


def test_close_is_idempotent_and_guards_the_hot_path(c3dof_fmu, vendor_mapping):
    f = CoSimFMU.open(c3dof_fmu, vendor_mapping, {})
    with pytest.raises(PcsimError, match="not set up"):
        f.do_step(0.0, 1e-3)  # before setup: an error, not a crash
    f.setup(0.0, 145.0, 0.0)
    f.close()
    f.close()
    with pytest.raises(PcsimError, match="not set up"):
        f.head()


def test_instances_are_independent(c3dof_fmu, vendor_mapping):
    with CoSimFMU.open(c3dof_fmu, vendor_mapping, {}) as a, \
            CoSimFMU.open(c3dof_fmu, vendor_mapping, {}) as b:
        a.setup(0.0, 145.0, 0.0)
        b.setup(0.0, 145.0, 0.3)
        a.set_contact_force(500.0)
        a.do_step(0.0, 0.01)
        b.do_step(0.0, 0.01)
        assert a.head()[0] < 0.0 and b.head() == (pytest.approx(0.3, abs=1e-14), 0.0)


# --------------------------------------------------------------------------- broken FMUs

def test_model_exchange_only(c3dof_fmu, vendor_mapping, tmp_path, no_fmu_code):
    p = _problems(ff.model_exchange_only(c3dof_fmu, tmp_path), vendor_mapping)
    assert len(p) == 1 and "model exchange only" in p[0] and "me_only.fmu" in p[0]
    assert no_fmu_code == []


@pytest.mark.parametrize("version", ["1.0", "3.1", "2.0-beta"])
def test_wrong_fmi_version(version, c3dof_fmu, vendor_mapping, tmp_path, no_fmu_code):
    p = _problems(ff.with_fmi_version(c3dof_fmu, tmp_path, version), vendor_mapping)
    assert len(p) == 1 and f"fmiVersion is '{version}'" in p[0]
    assert "FMI 2.0 or 3.0" in p[0]
    assert no_fmu_code == []


def test_fmi2_description_labelled_3_0_is_refused_cleanly(c3dof_fmu, vendor_mapping, tmp_path,
                                                          no_fmu_code):
    """An FMI 2.0 description relabelled 3.0: one problem, naming the element FMI 3.0 does
    not have."""
    fmu = ff.with_fmi_version(c3dof_fmu, tmp_path, "3.0")
    p = _problems(fmu, vendor_mapping)
    assert len(p) == 1 and str(fmu) in p[0] and "not valid FMI 3.0" in p[0]
    assert "'ScalarVariable'" in p[0]


def test_missing_variable_lists_available(c3dof_fmu, vendor_mapping, tmp_path, no_fmu_code):
    fmu = ff.renamed_variable(c3dof_fmu, tmp_path, "panto.v_head", "panto.vel_head")
    p = _problems(fmu, vendor_mapping)
    assert len(p) == 1
    msg = p[0]
    assert "pantograph.mapping.head_velocity" in msg and "'panto.v_head'" in msg
    assert "did you mean 'panto.vel_head'" in msg
    assert "panto.vel_head (output, m/s)" in msg and "panto.Fc_in (input, kN)" in msg
    assert str(fmu) in msg
    assert no_fmu_code == []


def test_input_with_output_causality(c3dof_fmu, vendor_mapping, tmp_path, no_fmu_code):
    fmu = ff.with_causality(c3dof_fmu, tmp_path, "panto.Fc_in", "output")
    p = _problems(fmu, vendor_mapping)
    assert len(p) == 1
    assert "pantograph.mapping.contact_force" in p[0] and "causality 'output'" in p[0]
    assert "'input'" in p[0]
    assert no_fmu_code == []


def test_unit_contradicting_scale(c3dof_fmu, vendor_mapping, no_fmu_code):
    m = replace(vendor_mapping, contact_force_scale=1.0)
    p = _problems(c3dof_fmu, m)
    assert p == [p[0]] and "set pantograph.mapping.contact_force_scale = 1000" in p[0]
    assert "'kN'" in p[0]
    # a unit of the wrong kind is caught too: a velocity mapped onto a position
    m = replace(vendor_mapping, head_velocity="panto.z_frame")
    p = _problems(c3dof_fmu, m)
    assert len(p) == 1 and "not a velocity" in p[0]
    assert no_fmu_code == []


def test_two_problems_two_messages(c3dof_fmu, vendor_mapping, tmp_path, no_fmu_code):
    fmu = ff.renamed_variable(c3dof_fmu, tmp_path, "panto.z_head", "panto.zh")
    m = replace(vendor_mapping, static_force_scale=1.0)
    p = _problems(fmu, m)
    assert len(p) == 2
    assert any("pantograph.mapping.head_displacement" in x for x in p)
    assert any("set pantograph.mapping.static_force_scale = 1000" in x for x in p)


def test_everything_wrong_at_once(c3dof_fmu, vendor_mapping, tmp_path, no_fmu_code):
    """ME-only, no state, a missing output, a bad parameter key and a wrong scale: one
    InputError with one message each."""
    fmu = ff.model_exchange_only(
        ff.renamed_variable(c3dof_fmu, tmp_path / "a", "panto.v_head", "panto.vh"),
        tmp_path / "b")
    m = replace(vendor_mapping, head_displacement_scale=0.001)
    p = _problems(fmu, m, {"panto.mass1": 6.0})
    assert len(p) == 4, p
    assert any("model exchange only" in x for x in p)
    assert any("head_velocity" in x for x in p)
    assert any("head_displacement_scale = 1" in x for x in p)
    assert any('pantograph.parameters."panto.mass1"' in x for x in p)


def test_parameter_keys_checked(c3dof_fmu, vendor_mapping, no_fmu_code):
    p = _problems(c3dof_fmu, vendor_mapping,
                  {"panto.m_1": 6.0, "panto.z_head": 1.0, "panto.F_static": 0.1})
    assert len(p) == 3
    assert "did you mean 'panto.m1'" in p[0]
    assert "causality 'output'" in p[1]
    assert "set by the master through pantograph.mapping.static_force" in p[2]


def test_state_capability_required_only_when_needed(c3dof_fmu, vendor_mapping, tmp_path):
    fmu = ff.without_state(c3dof_fmu, tmp_path)
    CoSimFMU.open(fmu, vendor_mapping, {}).close()  # fine without need_state
    p = _problems(fmu, vendor_mapping, need_state=True)
    assert len(p) == 1 and "canGetAndSetFMUstate" in p[0] and "iterative" in p[0]


def test_no_binary_for_platform(c3dof_fmu, vendor_mapping, tmp_path, no_fmu_code):
    p = _problems(ff.without_binary(c3dof_fmu, tmp_path), vendor_mapping)
    assert len(p) == 1 and "binaries/linux64/Panto3DOF_C.so" in p[0]


def test_not_an_fmu(tmp_path, vendor_mapping, no_fmu_code):
    missing = tmp_path / "nothing.fmu"
    assert _problems(missing, vendor_mapping) == [f"{missing}: FMU file not found"]
    text = tmp_path / "text.fmu"
    text.write_text("hello")
    assert "zip" in _problems(text, vendor_mapping)[0]
    empty = tmp_path / "empty.fmu"
    with zipfile.ZipFile(empty, "w") as zf:
        zf.writestr("readme.txt", "no description")
    assert "no modelDescription.xml" in _problems(empty, vendor_mapping)[0]


def test_default_mapping_on_vendor_fmu_explains(c3dof_fmu, no_fmu_code):
    """The default mapping (our pythonfmu names) on the vendor FMU: every required name is
    reported missing, the variable list given once."""
    from orchestrator.scenario import FmuMapping

    p = _problems(c3dof_fmu, FmuMapping())
    assert len(p) == 5
    assert sum("available variables" in x for x in p) == 1
    assert np.all(["pantograph.mapping." in x for x in p])


def test_the_spy_sees_loading(c3dof_fmu, vendor_mapping, monkeypatch):
    """The no_fmu_code fixture is only worth something if it notices a load."""
    seen = []
    monkeypatch.setattr(FMU2Slave, "__init__", lambda self, **k: seen.append(k) or
                        (_ for _ in ()).throw(RuntimeError("spy")))
    with pytest.raises(InputError, match="cannot load"):
        CoSimFMU.open(c3dof_fmu, vendor_mapping, {})
    assert len(seen) == 1


# --------------------------------------------------------------------------- FMI 3.0

def _run_port(fmu, steps: int = 400, rollback_at: int | None = None) -> np.ndarray:
    """Head (z, v) after each step under a swept contact force, through the master's port
    (set up with 145 N at z = 0.01 m); with ``rollback_at``, that step is taken, rolled back
    and taken again with the force set again (as the iterative master does)."""
    fmu.setup(0.0, 145.0, 0.01)
    out, h = [], 1e-3
    for k in range(steps):
        t = k * h
        F = 145.0 + 40.0 * np.sin(2 * np.pi * (2.0 + 20.0 * t) * t)
        if k == rollback_at:
            s = fmu.get_state()
            fmu.set_contact_force(F + 50.0)
            fmu.do_step(t, h)
            fmu.set_state(s)
            fmu.free_state(s)
        fmu.set_contact_force(F)
        fmu.do_step(t, h)
        out.append(fmu.head())
    fmu.close()
    return np.array(out)


@pytest.mark.parametrize("process", ["in", "child"])
def test_fmi3_c_fmu_equals_fmi2_through_the_master_port(process, c3dof_fmu, c3dof_fmi3_fmu,
                                                        vendor_mapping):
    """The same C model behind the FMI 3.0 API (Float64 calls, fmi3DoStep) gives the FMI 2.0
    FMU's head motion to round-off, in this process and in a child process, and a rolled-back
    step replays exactly."""
    from orchestrator.fmi.child import open_fmu

    ref = _run_port(CoSimFMU.open(c3dof_fmu, vendor_mapping, {}))
    assert np.ptp(ref[:, 0]) > 1e-3  # the force sweep really moves the head
    f3 = open_fmu(c3dof_fmi3_fmu, vendor_mapping, {}, process=process, need_state=True)
    with f3:
        assert f3.guid != CoSimFMU.open(c3dof_fmu, vendor_mapping, {}).guid
    got = _run_port(open_fmu(c3dof_fmi3_fmu, vendor_mapping, {}, process=process,
                             need_state=True), rollback_at=123)
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-15)


def test_fmi3_variables_in_fmu_units(c3dof_fmi3_fmu, vendor_mapping):
    with CoSimFMU.open(c3dof_fmi3_fmu, vendor_mapping, {"panto.m1": 6.5}) as f:
        desc = {d["name"]: d for d in f.describe_variables()}
        assert desc["panto.Fc_in"]["type"] == "Float64" and desc["panto.Fc_in"]["unit"] == "kN"
        f.setup(0.0, static_force_N=175.0, initial_position_m=0.12)
        assert f.head() == (0.12, 0.0)
        vr = f.value_reference("panto.F_static")
        assert f.get_real([vr]) == [0.175]  # 175 N went in as kN
        f.set_contact_force(200.0)
        assert f.get_real([f.value_reference("panto.Fc_in")]) == [0.2]


def test_fmi3_same_checks_as_fmi2(c3dof_fmi3_fmu, vendor_mapping, tmp_path, no_fmu_code):
    """Causality, unit against scale, a missing variable, a wrong type, the state capability
    and the binary: each refused before any FMU code runs, naming the variable or element."""
    fmu = ff.with_causality(c3dof_fmi3_fmu, tmp_path / "c", "panto.Fc_in", "output")
    p = _problems(fmu, vendor_mapping)
    assert len(p) == 1 and "pantograph.mapping.contact_force" in p[0]
    assert "causality 'output'" in p[0]
    p = _problems(c3dof_fmi3_fmu, replace(vendor_mapping, contact_force_scale=1.0))
    assert len(p) == 1 and "set pantograph.mapping.contact_force_scale = 1000" in p[0]
    fmu = ff.renamed_variable(c3dof_fmi3_fmu, tmp_path / "r", "panto.v_head", "panto.vel_head")
    p = _problems(fmu, vendor_mapping)
    assert len(p) == 1 and "did you mean 'panto.vel_head'" in p[0]

    def as_float32(root):
        ff._var(root, "panto.z_head").tag = "Float32"
    fmu = ff.alter_fmu(c3dof_fmi3_fmu, tmp_path / "f32.fmu", as_float32)
    p = _problems(fmu, vendor_mapping)
    assert len(p) == 1 and "'panto.z_head' is of type Float32; it must be Float64" in p[0]
    p = _problems(ff.without_state(c3dof_fmi3_fmu, tmp_path / "s"), vendor_mapping,
                  need_state=True)
    assert len(p) == 1 and "canGetAndSetFMUState" in p[0] and "iterative" in p[0]
    p = _problems(ff.without_binary(c3dof_fmi3_fmu, tmp_path / "b"), vendor_mapping)
    assert len(p) == 1 and "binaries/x86_64-linux/Panto3DOF_C.so is missing" in p[0]
    assert no_fmu_code == []


def test_fmi3_failed_call_names_the_fmi3_function(c3dof_fmi3_fmu, vendor_mapping):
    with CoSimFMU.open(c3dof_fmi3_fmu, vendor_mapping, {}) as f:
        f.setup(0.0, 145.0, 0.0)
        with pytest.raises(FmuError) as exc:
            f.do_step(0.5, 1e-3)  # not the FMU's time
        e = exc.value
        assert e.function == "fmi3DoStep" and e.status == 3
        assert any("does not match the FMU time" in m for m in e.fmu_log)
