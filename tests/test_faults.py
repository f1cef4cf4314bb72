"""Fault injection: FMUs that fail during a run, and FMU archives that must be refused.

The faulty FMUs are built here from the project's own sources (``tests/faults/``): the C
pantograph wrapped so that doStep number 201 (t = 0.2 s at H = 1 ms) fails in one of eight
ways, and our pythonfmu pantograph subclassed likewise. Every run goes through
``orchestrator.cli.app.main`` and must end with one ``pcsim: error:`` line naming the FMU, what
went wrong and the simulated time, exit code 1, and a run folder whose rows up to the fault
are readable and whose summary.json says the run failed. Abort, segfault and hang can only
be survived with the FMU in a child process, so they are tested there (the default for a
non-built-in FMU). Archive faults are input errors: exit code 2, no run folder.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from faults.build import build_c_fault_fmu, build_py_fault_fmu
from support.fmu_factory import model_exchange_only, with_fmi_version

from catenary_fe.errors import InputError
from orchestrator.results.store import read_timeseries
from pantograph_fmu.vendor import MAPPING

ROOT = Path(__file__).resolve().parents[1]
AFTER = 200  # steps before the fault: doStep 201 fails, rows at t = 0 .. 0.2 s are kept
T_FAULT = AFTER * 1e-3

SHORT = ["--set", "catenary.element_length_m=0.25", "--set", "simulation.eval_last_span=4",
         "--set", "output.plots=false"]
# the vendor-style C FMU's names and kN scales (pantograph_fmu.vendor.MAPPING)
VENDOR = ["--set", "pantograph.parameters={}"] + [
    a for k, v in MAPPING.items() for a in ("--set", f"pantograph.mapping.{k}={v}")]


@pytest.fixture(scope="session")
def fault_fmu(tmp_path_factory):
    """fault_fmu("c", "segv") -> path of that fault FMU, built once per session."""
    out = tmp_path_factory.mktemp("fault_fmus")
    built: dict[tuple[str, str], Path] = {}

    def get(lang: str, fault: str) -> Path:
        if (lang, fault) not in built:
            build = build_c_fault_fmu if lang == "c" else build_py_fault_fmu
            built[lang, fault] = build(fault, out, after_steps=AFTER)
        return built[lang, fault]
    return get


def run_fault(run_cli, fmu: Path, out: Path, *extra: str):
    code, _, err = run_cli("run", *SHORT, *(VENDOR if fmu.name.endswith("_c.fmu") else []),
                           "--fmu", fmu, "--out", out, *extra)
    runs = sorted(out.iterdir()) if out.exists() else []
    return code, err, runs


def assert_failed_cleanly(code, err, runs, *, expect: list[str]):
    """Exit 1, one error line with every expected piece, no traceback; rows to the fault."""
    assert code == 1, err
    lines = [x for x in err.splitlines() if x.startswith("pcsim: error:")]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for piece in expect:
        assert piece in lines[0], (piece, lines[0])
    assert len(runs) == 1
    ts = read_timeseries(runs[0])
    # every completed step kept: t = 0, H, ..., 0.2 s, all finite
    np.testing.assert_allclose(ts["t_s"], np.arange(AFTER + 1) * 1e-3, rtol=0, atol=1e-12)
    assert np.isfinite(ts["contact_force_N"]).all() and np.isfinite(ts["head_z_m"]).all()
    summary = json.loads((runs[0] / "summary.json").read_text())
    assert summary["status"] == "failed"
    assert summary["rows_written"] == AFTER + 1
    assert lines[0].removeprefix("pcsim: error: ") in summary["error"]
    return lines[0]


# fault -> pieces of the message, with the FMU in a child process ("auto" for these FMUs)
C_CASES = {
    "error": ["fault_error_c.fmu", "fmi2DoStep failed with status 3 (error) at t = 0.2 s",
              "the FMU logged: injected fault: doStep fails at step 201"],
    "discard": ["fmi2DoStep failed with status 2 (discard) at t = 0.2 s",
                "the FMU logged: injected fault: doStep discards step 201"],
    "fatal": ["fmi2DoStep failed with status 4 (fatal)", "doStep is fatal at step 201"],
    "nan": ["fault_nan_c.fmu", "output 'panto.z_head' (pantograph.mapping.head_displacement) "
            "is nan at t = 0.201 s"],
    "inf": ["output 'panto.z_head'", "is inf at t = 0.201 s"],
    "abort": ["fault_abort_c.fmu: the FMU process died with SIGABRT at t = 0.2 s during "
              "fmi2DoStep"],
    "segv": ["fault_segv_c.fmu: the FMU process died with SIGSEGV at t = 0.2 s during "
             "fmi2DoStep"],
    "hang": ["fault_hang_c.fmu: fmi2DoStep did not return within 1 s (t = 0.2 s); the FMU "
             "process was killed"],
}


@pytest.mark.parametrize("fault", list(C_CASES))
def test_c_fmu_fault_in_child_process(fault, fault_fmu, run_cli, tmp_path, private_tmp):
    code, err, runs = run_fault(run_cli, fault_fmu("c", fault), tmp_path / "out",
                                "--set", "pantograph.call_timeout_s=1")
    assert_failed_cleanly(code, err, runs, expect=C_CASES[fault])
    # the extraction folder and the child's log are gone, whatever the child's end
    assert list(private_tmp.iterdir()) == []
    manifest = json.loads((runs[0] / "manifest.json").read_text())
    assert manifest["fmu"]["path"].endswith(f"fault_{fault}_c.fmu")


@pytest.mark.parametrize("fault", ["error", "nan"])
def test_c_fmu_fault_in_process_is_the_same_error(fault, fault_fmu, run_cli, tmp_path,
                                                  private_tmp):
    """In-process (--fmu-process in) the non-crashing faults give the same message."""
    code, err, runs = run_fault(run_cli, fault_fmu("c", fault), tmp_path / "out",
                                "--fmu-process", "in")
    assert_failed_cleanly(code, err, runs, expect=C_CASES[fault])
    assert list(private_tmp.iterdir()) == []


def test_pythonfmu_exception_text_reaches_the_user(fault_fmu, run_cli, tmp_path):
    """pythonfmu logs an exception's text only with debug logging on (its PyLogger drops
    everything otherwise): the message must carry it, not just 'status 4 (fatal)'."""
    code, err, runs = run_fault(run_cli, fault_fmu("py", "raise"), tmp_path / "out")
    assert_failed_cleanly(code, err, runs, expect=[
        "PcsimFault_raise.fmu: fmi2DoStep failed with status 4 (fatal) at t = 0.2 s",
        "RuntimeError('injected fault: the model raised in step 201 at t = 0.2000 s')"])


def test_pythonfmu_exception_in_process(fault_fmu, tmp_path):
    """The same in pcsim's own process; in a subprocess, since pythonfmu 0.7 leaves its
    host interpreter corrupted after an exception (docs/pantograph.md)."""
    fmu = fault_fmu("py", "raise")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    res = subprocess.run([sys.executable, "-m", "orchestrator.cli", "run", *SHORT, "--fmu",
                          str(fmu), "--fmu-process", "in", "--out", str(tmp_path)],
                         capture_output=True, text=True, cwd=ROOT, env=env, timeout=300)
    assert res.returncode == 1, res.stderr
    assert "RuntimeError('injected fault: the model raised in step 201" in res.stderr
    assert "Traceback" not in res.stderr


def test_pythonfmu_discard_and_nan(fault_fmu, run_cli, tmp_path):
    code, err, runs = run_fault(run_cli, fault_fmu("py", "discard"), tmp_path / "a")
    assert_failed_cleanly(code, err, runs, expect=[
        "fmi2DoStep failed with status 2 (discard) at t = 0.2 s",
        "the FMU logged: injected fault: the model discards step 201"])
    # NaN raises nothing inside pythonfmu, so in-process is safe to test here
    code, err, runs = run_fault(run_cli, fault_fmu("py", "nan"), tmp_path / "b",
                                "--fmu-process", "in")
    assert_failed_cleanly(code, err, runs, expect=[
        "PcsimFault_nan.fmu: output 'head_displacement' (pantograph.mapping."
        "head_displacement) is nan at t = 0.201 s"])


# ----------------------------------------------------------------------------- archives

def _copy_with(src: Path, dst: Path, extra: list[tuple[zipfile.ZipInfo, bytes]]) -> Path:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            zout.writestr(item, zin.read(item.filename))
        for info, data in extra:
            info.compress_type = zipfile.ZIP_DEFLATED
            zout.writestr(info, data)
    return dst


def _symlink(name: str, target: str) -> tuple[zipfile.ZipInfo, bytes]:
    info = zipfile.ZipInfo(name)
    info.external_attr = (0o120777 << 16)
    return info, target.encode()


def _archive_cases(c3dof: Path, d: Path) -> dict[str, tuple[Path, list[str]]]:
    (d / "notzip.fmu").write_text("just text, not an archive\n")
    with zipfile.ZipFile(d / "nomd.fmu", "w") as zf:
        zf.writestr("binaries/linux64/x.so", b"\x7fELF")
    return {
        "not a zip": (d / "notzip.fmu", ["notzip.fmu: not an FMU (an FMU is a zip archive)"]),
        "no modelDescription": (d / "nomd.fmu", ["no modelDescription.xml in the archive"]),
        "model exchange only": (model_exchange_only(c3dof, d),
                                ["is a model exchange only FMU; pcsim needs co-simulation"]),
        "FMI 1.0": (with_fmi_version(c3dof, d, "1.0"), ["fmiVersion is '1.0'"]),
        # an FMI 2.0 description relabelled 3.0 (FMI 3.0 itself is supported)
        "FMI 3.0": (with_fmi_version(c3dof, d, "3.0"), ["not valid FMI 3.0",
                                                         "'ScalarVariable'"]),
        "absolute member": (_copy_with(c3dof, d / "abs.fmu", [
            (zipfile.ZipInfo(str(d / "escaped_abs.txt")), b"x")]),
            ["refused: member '", "escaped_abs.txt' has an absolute path"]),
        "dot-dot member": (_copy_with(c3dof, d / "dotdot.fmu", [
            (zipfile.ZipInfo("resources/../../escaped_dotdot.txt"), b"x")]),
            ["refused: member 'resources/../../escaped_dotdot.txt' contains '..'"]),
        "symlink member": (_copy_with(c3dof, d / "link.fmu", [
            _symlink("resources/passwd", "/etc/passwd")]),
            ["refused: member 'resources/passwd' is a symbolic link"]),
        "zip bomb": (_copy_with(c3dof, d / "bomb.fmu", [
            (zipfile.ZipInfo("resources/zeros.bin"), bytes(3 << 20))]),
            ["refused: the archive would extract to 3,", "more than the limit of 2,097,152 "
             "bytes"]),
    }


ARCHIVE_CASES = [(c, "in") for c in (
    "not a zip", "no modelDescription", "model exchange only", "FMI 1.0", "FMI 3.0",
    "absolute member", "dot-dot member", "symlink member", "zip bomb")] + [
    # the child-process path extracts in the parent: the same refusals
    (c, "child") for c in ("absolute member", "dot-dot member", "symlink member", "zip bomb")]


@pytest.fixture(scope="module")
def archives(c3dof_fmu, tmp_path_factory):
    d = tmp_path_factory.mktemp("bad_archives")
    return d, _archive_cases(c3dof_fmu, d)


@pytest.mark.parametrize("case,process", ARCHIVE_CASES)
def test_bad_archive_refused_before_anything_runs(case, process, archives, run_cli, tmp_path,
                                                  private_tmp, monkeypatch):
    import orchestrator.fmi.archive as archive

    monkeypatch.setattr(archive, "MAX_EXTRACT_BYTES", 2 << 20)  # 2 MiB: a small bomb will do
    d, cases = archives
    path, expect = cases[case]
    out = tmp_path / "out"
    code, _, err = run_cli("run", *SHORT, *VENDOR, "--fmu", path, "--out", out,
                           "--fmu-process", process)
    assert code == 2, err
    assert "Traceback" not in err
    errors = [x for x in err.splitlines() if x.startswith("pcsim: error:")]
    assert errors and all(str(path) in x for x in errors), err
    text = " ".join(errors)
    for piece in expect:
        assert piece in text, (piece, err)
    assert not out.exists() or list(out.iterdir()) == []  # refused before the run folder
    assert list(private_tmp.iterdir()) == []  # nothing extracted
    assert not (d / "escaped_abs.txt").exists()
    assert not list(d.parent.glob("escaped_dotdot.txt")) and not \
        (d.parent.parent / "escaped_dotdot.txt").exists()


@pytest.mark.parametrize("case", sorted({c for c, _ in ARCHIVE_CASES}))
def test_an_fmu_system_refuses_the_same_archives(case, archives, private_tmp, monkeypatch):
    """An FMU of an FMU system (``pcsim run FILE.ssp``) goes through the same archive and
    model-description checks before anything of it is extracted or run."""
    import orchestrator.fmi.archive as archive
    from orchestrator.fmi.system import SystemFMU

    monkeypatch.setattr(archive, "MAX_EXTRACT_BYTES", 2 << 20)
    d, cases = archives
    path, expect = cases[case]
    with pytest.raises(InputError) as e:
        SystemFMU.open("pantograph", path)
    text = " ".join(e.value.problems)
    assert all(str(path) in q for q in e.value.problems), text
    for piece in expect:
        assert piece in text, (piece, text)
    assert list(private_tmp.iterdir()) == []  # nothing extracted
    assert not (d / "escaped_abs.txt").exists()


# ----------------------------------------------------------------------------- the protocol

def test_child_process_is_bit_identical_to_in_process(c3dof_fmu, vendor_mapping):
    """The same calls, state save/restore included, give the same bits through the pipes
    (float64 records, the same CoSimFMU code on the other side)."""
    from orchestrator.fmi.checked import CoSimFMU
    from orchestrator.fmi.child import ChildFMU

    def drive(f) -> list[tuple[float, float]]:
        out = []
        f.setup(0.0, 145.0, 0.01)
        out.append(f.head())
        H = 1e-3
        for k in range(30):
            f.set_contact_force(145.0 + 20.0 * np.sin(0.3 * k))
            f.do_step(k * H, H)
            out.append(f.head())
        s = f.get_state()
        for rep in range(2):  # a step repeated from the saved state, as the iterative scheme
            if rep:
                f.set_state(s)
                out.append(f.head())
            for k in range(30, 40):
                f.set_contact_force(160.0 + rep)
                f.do_step(k * H, H)
                out.append(f.head())
        f.free_state(s)
        f.close()
        return out

    a = drive(CoSimFMU.open(c3dof_fmu, vendor_mapping, {}, need_state=True))
    b = drive(ChildFMU.open(c3dof_fmu, vendor_mapping, {}, need_state=True))
    assert a == b
    assert a[41] == a[30]  # the restored state reads as saved


@pytest.mark.slow
def test_iterative_run_through_child_process_matches(c3dof_fmu, run_cli, tmp_path,
                                                     monkeypatch):
    """The iterative scheme (get/set state every step) through a child process gives the
    rows of the in-process run exactly."""
    common = ["run", *SHORT, *VENDOR, "--fmu", c3dof_fmu, "--set",
              "simulation.scheme=iterative", "--set", "simulation.eval_first_span=2",
              "--set", "simulation.eval_last_span=2", "--set", "simulation.max_iterations=2",
              "--set", "simulation.settle_s=0.1", "--set", "simulation.ramp_s=0.1",
              "--speed", "400", "--json"]
    monkeypatch.chdir(c3dof_fmu.parent)  # a relative --fmu path must work in the child too
    common[common.index(c3dof_fmu)] = c3dof_fmu.name
    rows = {}
    for mode in ("in", "child"):
        code, out, err = run_cli(*common, "--out", tmp_path / mode, "--fmu-process", mode)
        assert code == 0, err
        summary = json.loads(out)
        assert summary["iterations_mean"] == 2.0  # every step repeated from a restored state
        rows[mode] = read_timeseries(summary["run_dir"])
    assert len(rows["in"]["t_s"]) > 1000
    for k in rows["in"]:
        np.testing.assert_array_equal(rows["in"][k], rows["child"][k], err_msg=k)


def test_auto_runs_builtin_fmus_in_process_and_others_in_a_child(c3dof_fmu):
    from orchestrator.fmi.builtin import ensure_builtin
    from orchestrator.fmi.child import resolve_process

    assert resolve_process("auto", ensure_builtin("Panto3DOF_C")) == "in"
    assert resolve_process("auto", c3dof_fmu) == "child"  # the same FMU, not ours by path
    assert resolve_process("in", c3dof_fmu) == "in"
    assert resolve_process("child", ensure_builtin("Panto3DOF_C")) == "child"


@pytest.mark.parametrize("process", ["in", "child"])
def test_nonfinite_output_error_carries_its_fields(process, fault_fmu, vendor_mapping):
    """What the master needs to add the position: time_s, variable and role, also when the
    error crossed the pipe from a child process."""
    from orchestrator.fmi.child import open_fmu
    from orchestrator.fmi.errors import FmuError

    f = open_fmu(fault_fmu("c", "nan"), vendor_mapping, {}, process=process)
    try:
        f.setup(0.0, 145.0, 0.0)
        H = 1e-3
        with pytest.raises(FmuError) as exc:
            for k in range(AFTER + 1):
                f.set_contact_force(145.0)
                f.do_step(k * H, H)
                f.head()
        e = exc.value
        assert (e.variable, e.role) == ("panto.z_head", "pantograph.mapping.head_displacement")
        assert e.time_s == pytest.approx((AFTER + 1) * H, abs=1e-12)
        assert e.function == "fmi2GetReal" and e.path.name == "fault_nan_c.fmu"
        assert k == AFTER  # not one step earlier, not later
    finally:
        f.close()
