"""Reading and running SSP packages (``pcsim run FILE.ssp``): connection conversions, and a
package as untrusted input.

The packages are written here by hand (support/ssp_factory.py) around the vendor-style C
pantograph FMU, so every case runs in a second or two; the full pantograph-catenary system
with a kN interface is in the slow tests at the end.
"""

from __future__ import annotations

import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest
from support import ssp_factory as F
from support.fmu_factory import alter_fmu

from catenary_fe.errors import InputError, PcsimError

SETTINGS = {"macro_step_s": 0.001, "window_m": [0.0, 1.0], "scheme": "gauss-seidel",
            "sequence": ["A", "B"],
            "record": {"contact_force_N": "B.panto.Fc_in", "x_m": "A.panto.z_head"}}
A_OUT = [("panto.z_head", "output", "Real", "m"), ("panto.v_head", "output", "Real", "m/s"),
         ("panto.Fc_in", "input", "Real", "kN")]


@pytest.fixture(scope="module")
def fault_c_abort(tmp_path_factory) -> Path:
    """The C pantograph that aborts in doStep 201 (t = 0.2 s at 1 ms)."""
    from faults.build import build_c_fault_fmu

    return build_c_fault_fmu("abort", tmp_path_factory.mktemp("abort"), after_steps=200)


def _with_unit(src: Path, dst: Path, unit: str) -> Path:
    """The C FMU with its input panto.Fc_in declared in ``unit`` (defined in ssd:Units)."""
    def edit(root):
        for sv in root.iter("ScalarVariable"):
            if sv.get("name") == "panto.Fc_in":
                sv.find("Real").set("unit", unit)
    return alter_fmu(src, dst, edit)


def _package(tmp_path, c3dof, *, conn_inner="", conn_attrs='suppressUnitConversion="true"',
             b_unit="kN", b_fmu=None,
             units="", settings=SETTINGS, params_b=(), extra_conns=(), name="s.ssp",
             stop="0.02", extra=(), a_source="resources/a.fmu") -> Path:
    """A, pushed off its equilibrium (a contact force of 0.2 kN against its static 0.12),
    drives B's force input with its head position."""
    b_fmu = b_fmu or c3dof
    comps = [F.component("A", a_source, A_OUT, [("panto.Fc_in", "Real", "0.2", None)]),
             F.component("B", "resources/b.fmu",
                         [("panto.Fc_in", "input", "Real", b_unit)], params_b)]
    conns = [F.connection("A", "panto.z_head", "B", "panto.Fc_in", conn_inner, conn_attrs),
             *extra_conns]
    return F.write_ssp(tmp_path / name, F.ssd(comps, conns, settings, stop_time=stop,
                                               units=units),
                       {"resources/a.fmu": c3dof, "resources/b.fmu": b_fmu}, list(extra))


def _read(path: Path):
    from orchestrator.interop.ssp import read_ssp

    with tempfile.TemporaryDirectory() as d:
        return read_ssp(path, Path(d))


def _problems(path: Path) -> list[str]:
    with pytest.raises(InputError) as e:
        _read(path)
    return e.value.problems


def _run(path: Path, process: str = "in", steps: int = 20) -> dict:
    """Step the package with run_system, recording A's head and B's force input."""
    from orchestrator.fmi.system import open_system_fmu, run_system
    from orchestrator.interop.ssp import read_ssp

    with tempfile.TemporaryDirectory() as d:
        sysd = read_ssp(path, Path(d))
        fmus = {c.name: open_system_fmu(c.name, c.fmu, c.parameters, process=process)
                for c in sysd.components}
        try:
            for f in fmus.values():
                f.setup(0.0)
            return run_system(fmus, list(sysd.connections), step_s=1e-3, t_end_s=steps * 1e-3,
                              order=["A", "B"], record=[("A", "panto.z_head"),
                                                        ("B", "panto.Fc_in")])
        finally:
            for f in fmus.values():
                f.close()


# ----------------------------------------------------------------------------- conversions

def test_unit_conversion_and_linear_transformation_compose(tmp_path, c3dof_fmu):
    """Output in m, input in a made-up affine unit (SI = 0.001 x + 0.5, i.e. x = 1000 m -
    500), then target = 2 source + 997.12: B's input is 2000 z - 2.88 (SSP 1.0: the unit
    conversion first, then the linear transformation)."""
    b = _with_unit(c3dof_fmu, tmp_path / "b_off.fmu", "mm_off")
    p = _package(tmp_path, c3dof_fmu, b_unit="mm_off", b_fmu=b, conn_attrs="",
                 conn_inner='<ssc:LinearTransformation factor="2" offset="997.12"/>',
                 units=F.units(F.unit("mm_off", 0.001, 0.5, m=1)))
    (c,) = _read(p).connections
    assert (c.src, c.src_var, c.dst, c.dst_var) == ("A", "panto.z_head", "B", "panto.Fc_in")
    assert c.factor == pytest.approx(2000.0, rel=1e-15)
    assert c.offset == pytest.approx(-2.88, rel=1e-12)
    res = _run(p)
    z, fc = res["A.panto.z_head"], res["B.panto.Fc_in"]
    assert np.ptp(z[1:]) > 0  # A moves: the check below is not of a constant
    np.testing.assert_allclose(fc[1:], 2000.0 * z[1:] - 2.88, rtol=1e-13, atol=1e-12)


def test_suppress_unit_conversion_leaves_only_the_linear_transformation(tmp_path, c3dof_fmu):
    b = _with_unit(c3dof_fmu, tmp_path / "b_mm.fmu", "mm")
    mm = F.units(F.unit("mm", 0.001, m=1), F.unit("m", m=1))
    auto = _read(_package(tmp_path, c3dof_fmu, b_unit="mm", b_fmu=b, units=mm,
                          conn_attrs=""))
    assert auto.connections[0].factor == pytest.approx(1000.0, rel=1e-15)
    off = _read(_package(tmp_path, c3dof_fmu, b_unit="mm", b_fmu=b, units=mm, name="o.ssp",
                         conn_attrs='suppressUnitConversion="true"',
                         conn_inner='<ssc:LinearTransformation factor="3"/>'))
    assert (off.connections[0].factor, off.connections[0].offset) == (3.0, 0.0)


def test_a_connection_written_end_to_start_still_flows_from_the_output(tmp_path, c3dof_fmu):
    """SSP: start and end say nothing of the direction; the causalities do."""
    comps = [F.component("A", "resources/a.fmu", A_OUT),
             F.component("B", "resources/b.fmu", [("panto.Fc_in", "input", "Real", "kN")])]
    conns = [F.connection("B", "panto.Fc_in", "A", "panto.z_head",
                          '<ssc:LinearTransformation factor="0.5"/>',
                          'suppressUnitConversion="true"')]
    p = F.write_ssp(tmp_path / "r.ssp", F.ssd(comps, conns, SETTINGS),
                    {"resources/a.fmu": c3dof_fmu, "resources/b.fmu": c3dof_fmu})
    (c,) = _read(p).connections
    assert (c.src, c.dst, c.factor) == ("A", "B", 0.5)


@pytest.mark.parametrize("inner,attrs,units,expect", [
    ('<ssc:BooleanMappingTransformation><ssc:MapEntry source="true" target="false"/>'
     "</ssc:BooleanMappingTransformation>", 'suppressUnitConversion="true"', "",
     "ssc:BooleanMappingTransformation applies to Boolean connections"),
    ('<ssc:IntegerMappingTransformation><ssc:MapEntry source="1" target="2"/>'
     "</ssc:IntegerMappingTransformation>", 'suppressUnitConversion="true"', "",
     "ssc:IntegerMappingTransformation applies to Integer connections"),
    ('<ssc:UnitConversion unit="kN"/>', 'suppressUnitConversion="true"', "",
     "<ssc:UnitConversion>: not a transformation pcsim can apply"),
    ('<ssc:LinearTransformation factor="abc"/>', 'suppressUnitConversion="true"', "",
     "ssc:LinearTransformation factor = 'abc': not a finite number"),
    # m -> kN: the base units differ
    ("", "", F.units(F.unit("m", m=1), F.unit("kN", 1000.0, kg=1, m=1, s=-2)),
     "unit 'm' cannot be converted to 'kN' (different SI base units)"),
])
def test_a_conversion_pcsim_cannot_apply_is_refused_naming_it(tmp_path, c3dof_fmu, inner,
                                                              attrs, units, expect):
    p = _package(tmp_path, c3dof_fmu, conn_inner=inner, conn_attrs=attrs, units=units)
    problems = _problems(p)
    assert len(problems) == 1, problems
    assert "connection A.panto.z_head -> B.panto.Fc_in" in problems[0]
    assert expect in problems[0], problems


def test_an_undefined_unit_is_refused_not_ignored(tmp_path, c3dof_fmu):
    b = _with_unit(c3dof_fmu, tmp_path / "b_q.fmu", "quux")
    (q,) = _problems(_package(tmp_path, c3dof_fmu, b_unit="quux", b_fmu=b, conn_attrs=""))
    assert "unit 'm' to 'quux': no definition of 'quux'" in q and "A.panto.z_head" in q


def test_child_process_system_equals_in_process(tmp_path, c3dof_fmu):
    p = _package(tmp_path, c3dof_fmu, conn_attrs='suppressUnitConversion="true"',
                 conn_inner='<ssc:LinearTransformation factor="1000" offset="0.12"/>')
    a, b = _run(p, "in"), _run(p, "child")
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


# ----------------------------------------------------------------------------- hostile packages

def _link(name: str, target: str):
    info = zipfile.ZipInfo(name)
    info.external_attr = 0o120777 << 16
    return info, target.encode()


def _fmu_with(src: Path, dst: Path, info: zipfile.ZipInfo, data: bytes) -> Path:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            zout.writestr(item, zin.read(item.filename))
        zout.writestr(info, data)
    return dst


HOSTILE = {
    "dot-dot member": (lambda d: [(zipfile.ZipInfo("resources/../../esc.txt"), b"x")],
                       "member 'resources/../../esc.txt' contains '..'"),
    "absolute member": (lambda d: [(zipfile.ZipInfo(str(d / "esc_abs.txt")), b"x")],
                        "esc_abs.txt' has an absolute path (an SSP package's members"),
    "symlink member": (lambda d: [_link("resources/passwd", "/etc/passwd")],
                       "member 'resources/passwd' is a symbolic link"),
    "zip bomb": (lambda d: [(zipfile.ZipInfo("resources/zeros.bin"), bytes(3 << 20))],
                 "more than the limit of 2,097,152 bytes"),
}


@pytest.mark.parametrize("case", list(HOSTILE))
def test_hostile_package_archive_is_refused(case, tmp_path, c3dof_fmu, private_tmp,
                                            monkeypatch, run_cli):
    import orchestrator.fmi.archive as archive

    monkeypatch.setattr(archive, "MAX_EXTRACT_BYTES", 2 << 20)
    make, expect = HOSTILE[case]
    p = _package(tmp_path, c3dof_fmu, extra=make(tmp_path))
    code, _, err = run_cli("run", p)
    assert code == 2 and "Traceback" not in err, err
    assert f"{p}: refused: " in err and expect in err, err
    assert list(private_tmp.iterdir()) == []
    assert not (tmp_path / "esc_abs.txt").exists() and not (tmp_path.parent / "esc.txt").exists()


def test_zip_bomb_by_ratio_is_refused(tmp_path, c3dof_fmu, monkeypatch):
    import orchestrator.fmi.archive as archive

    monkeypatch.setattr(archive, "RATIO_FROM_BYTES", 1 << 20)
    p = _package(tmp_path, c3dof_fmu,
                 extra=[(zipfile.ZipInfo("resources/zeros.bin"), bytes(32 << 20))])
    (q,) = _problems(p)
    assert "times its size, more than the limit of 200 times (a zip bomb)" in q


@pytest.mark.parametrize("member,expect", [
    (("resources/../../x.txt", False), "contains '..'"),
    (("resources/link", True), "is a symbolic link"),
])
def test_hostile_embedded_fmu_is_refused_naming_its_component(tmp_path, c3dof_fmu, member,
                                                              expect, private_tmp):
    name, link = member
    info, data = _link(name, "/etc/passwd") if link else (zipfile.ZipInfo(name), b"x")
    bad = _fmu_with(c3dof_fmu, tmp_path / "bad.fmu", info, data)
    p = _package(tmp_path, c3dof_fmu, b_fmu=bad)
    problems = _problems(p)
    assert any("component 'B' (resources/b.fmu): refused: member" in q and expect in q
               for q in problems), problems
    assert list(private_tmp.iterdir()) == []


@pytest.mark.parametrize("source", ["ABS", "../../x.fmu", "resources/../../x.fmu",
                                    "file:///etc/x.fmu", "resources/missing.fmu"])
def test_component_source_must_be_inside_the_package(source, tmp_path, c3dof_fmu, private_tmp):
    import shutil

    outside = tmp_path / "x.fmu"  # where ../../x.fmu from the extraction folder points
    shutil.copy(c3dof_fmu, outside)
    src = str(outside) if source == "ABS" else source
    (q,) = _problems(_package(tmp_path, c3dof_fmu, a_source=src))
    assert f"component 'A': source '{src}' is not" in q, q
    assert list(private_tmp.iterdir()) == []


def _ssd_edit(p: Path, old: str, new: str, dst: Path) -> Path:
    with zipfile.ZipFile(p) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "SystemStructure.ssd":
                text = data.decode()
                assert old in text
                data = text.replace(old, new).encode()
            zout.writestr(item, data)
    return dst


MALFORMED = {
    "unknown component": ('endElement="B"', 'endElement="C"',
                          "connection A.panto.z_head -> C.panto.Fc_in: no component 'C' in "
                          "the system (components: A, B)"),
    "unknown connector": ('endConnector="panto.Fc_in"', 'endConnector="panto.F"',
                          "connection A.panto.z_head -> B.panto.F: component 'B' has no "
                          "connector 'panto.F'"),
    "cut-off XML": ("</ssd:SystemStructureDescription>", "",
                    "SystemStructure.ssd: not well-formed XML (no element found"),
    "parameter abc": ('value="0.01"', 'value="abc"',
                      "component 'B': parameter 'panto.z0' = 'abc': not a finite number"),
    "annotation not JSON": ('"macro_step_s": 0.001', '"macro_step_s": 0.001,,',
                            "annotation 'org.pcsim.run': not JSON"),
    "annotation bad step": ('"macro_step_s": 0.001', '"macro_step_s": -1',
                            "annotation 'org.pcsim.run': macro_step_s = -1: must be a step"),
    "annotation bad record": ('"B.panto.Fc_in"', '"B.nothing"',
                              "record.contact_force_N = 'B.nothing': no such component "
                              "variable"),
    "stop time": ('stopTime="0.02"', 'stopTime="soon"',
                  "ssd:DefaultExperiment stopTime = 'soon': not a finite number"),
    "output to output": ('endConnector="panto.Fc_in"', 'endConnector="panto.v_head"',
                         "connects causality 'output' to 'output'"),
}


@pytest.mark.parametrize("case", list(MALFORMED))
def test_malformed_ssd_is_one_clean_error_naming_the_element(case, tmp_path, c3dof_fmu,
                                                             run_cli, private_tmp):
    old, new, expect = MALFORMED[case]
    extra_conn = []
    if case == "output to output":  # B declares the connector, so only causality is wrong
        old = '<ssd:Connector name="panto.Fc_in" kind="input"><ssc:Real unit="kN"/>'
    good = _package(tmp_path, c3dof_fmu, params_b=[("panto.z0", "Real", "0.01", "m")],
                    extra_conns=extra_conn)
    if case == "output to output":
        p = _ssd_edit(good, 'endConnector="panto.Fc_in"', 'endConnector="panto.v_head"',
                      tmp_path / "m0.ssp")
        p = _ssd_edit(p, old, old + '</ssd:Connector><ssd:Connector name="panto.v_head" '
                      'kind="output"><ssc:Real unit="m/s"/>', tmp_path / "m.ssp")
    else:
        p = _ssd_edit(good, old, new, tmp_path / "m.ssp")
    code, _, err = run_cli("run", p)
    assert code == 2 and "Traceback" not in err, err
    lines = [x for x in err.splitlines() if x.startswith("pcsim: error:")]
    assert len(lines) == 1, err
    assert str(p) in lines[0] and expect in lines[0], (expect, err)
    assert list(private_tmp.iterdir()) == []


def test_aborting_fmu_in_a_package_is_a_clean_error(tmp_path, c3dof_fmu, run_cli, private_tmp,
                                                     fault_c_abort):
    """The aborting FMU runs in a child process (not a built-in FMU): pcsim survives."""
    p = _package(tmp_path, c3dof_fmu, b_fmu=fault_c_abort, stop="0.3")
    code, _, err = run_cli("run", p)
    assert code == 1 and "Traceback" not in err, err
    lines = [x for x in err.splitlines() if x.startswith("pcsim: error:")]
    assert len(lines) == 1, err
    assert "the FMU process died with SIGABRT at t = 0.2 s during fmi2DoStep" in lines[0]
    assert list(private_tmp.iterdir()) == []


@pytest.mark.parametrize("process", ["in", "child"])
def test_temporary_folders_go_on_ctrl_c(process, tmp_path, c3dof_fmu, private_tmp,
                                        monkeypatch):
    import orchestrator.fmi.system as system
    from orchestrator.interop.ssp import run_ssp

    def interrupted(*a, **k):
        raise KeyboardInterrupt
    monkeypatch.setattr(system, "run_system", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run_ssp(_package(tmp_path, c3dof_fmu), process=process)
    assert list(private_tmp.iterdir()) == []


def test_a_step_failure_is_a_pcsim_error_and_folders_go(tmp_path, c3dof_fmu, private_tmp,
                                                        fault_c_abort):
    from orchestrator.interop.ssp import run_ssp

    with pytest.raises(PcsimError, match="SIGABRT"):
        run_ssp(_package(tmp_path, c3dof_fmu, b_fmu=fault_c_abort, stop="0.3"))
    assert list(private_tmp.iterdir()) == []


# ----------------------------------------------------------------------------- the full system

@pytest.fixture(scope="module")
def vendor_system(tmp_path_factory):
    """The short paper study with the C pantograph in kN (scenarios/vendor_c3dof.toml): the
    reference, `pcsim run` with its jacobi scheme (what the package's held-input connections
    reproduce), and the package export-ssp writes of it (the kN mapping as a linear
    transformation on the force connection)."""
    from support.cosim import cosim
    from support.paths import ROOT

    from orchestrator.fmi.builtin import resolve_fmu
    from orchestrator.interop.ssp import export_ssp
    from orchestrator.results.stats import contact_statistics
    from orchestrator.scenario import apply_overrides, load_scenario

    short = {"catenary.element_length_m": 0.25, "catenary.n_spans": 5,
             "simulation.eval_last_span": 4}
    sc = apply_overrides(load_scenario(ROOT / "scenarios" / "vendor_c3dof.toml"), short)
    setup, r = cosim(sc, fmu_path=resolve_fmu(sc), scheme="jacobi")
    ref = contact_statistics(r.col("t_s"), r.col("x_m"), r.col("contact_force_N"),
                             setup.window_m, sc.output.lowpass_hz)
    d = tmp_path_factory.mktemp("vendor_ssp")
    return ref, export_ssp(sc, d / "kn.ssp"), d


def _kn_package(src: Path, dst: Path, how: str) -> Path:
    """The exported kN package with the force reaching the pantograph converted by ``how``:
    "linear" (as exported: ssc:LinearTransformation factor 0.001, unit conversion
    suppressed) or "units" (the transformation removed: the N -> kN conversion comes from
    the connectors' units and their ssd:Units definitions)."""
    from xml.etree import ElementTree as ET

    from orchestrator.interop.ssp import SSC_NS, SSD_NS

    q = {"ssd": SSD_NS, "ssc": SSC_NS}
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "SystemStructure.ssd":
                root = ET.fromstring(data)
                conn = root.find(".//ssd:Connection[@endConnector='panto.Fc_in']", q)
                lin = conn.find("ssc:LinearTransformation", q)
                assert lin is not None and float(lin.get("factor")) == 1e-3
                if how == "units":
                    conn.remove(lin)
                    del conn.attrib["suppressUnitConversion"]
                data = ET.tostring(root, encoding="utf-8", xml_declaration=True)
            zout.writestr(item, data)
    return dst


@pytest.mark.slow
@pytest.mark.parametrize("how", ["linear", "units"])
def test_kn_pantograph_package_equals_pcsim_run(how, vendor_system):
    """The C pantograph in kN behind a converting connection runs as `pcsim run` runs
    scenarios/vendor_c3dof.toml (its mapping: 1000 N per kN), to round-off."""
    from support.pinned import round_off_bound

    from orchestrator.interop.ssp import run_ssp

    ref, kn, d = vendor_system
    got = run_ssp(_kn_package(kn, d / f"{how}.ssp", how), process="in")
    for k in ("mean_N", "std_N", "max_N", "min_N"):
        assert abs(got[k] - ref[k]) <= round_off_bound("ssp_jacobi_statistics_N"), \
            (k, got[k], ref[k])
