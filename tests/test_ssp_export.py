"""`pcsim export-ssp`: checked FMUs, valid SSP 1.0, the mapping as connection conversions,
one parameter set, and the exported kN system in libcosim and ecos.

Every package exported here is validated against the SSP 1.0 schema and loaded by fmpy's SSP
reader (support/ssp.py). The other masters step both FMUs from the same instant with held
inputs (Jacobi), which holds the pantograph's force over the step where `pcsim run`
extrapolates it: their std differs from `pcsim run`'s by about 3 % on this check case (the
catenary FMU's output is another change), so against `pcsim run` the mean is compared
(0.1 %), and ecos, libcosim and the SI package against each other to round-off.
"""

from __future__ import annotations

import zipfile
from dataclasses import replace
from xml.etree import ElementTree as ET

import numpy as np
import pytest
from support.paths import ROOT
from support.pinned import round_off_bound
from support.ssp import assert_valid_package, export_valid

from catenary_fe.errors import InputError

SHORT = {"catenary.element_length_m": 0.25, "catenary.n_spans": 5,
         "simulation.eval_last_span": 4}
NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}


def _vendor(**pan):
    from orchestrator.scenario import apply_overrides, load_scenario

    sc = apply_overrides(load_scenario(ROOT / "scenarios" / "vendor_c3dof.toml"), SHORT)
    return replace(sc, pantograph=replace(sc.pantograph, **pan)) if pan else sc


def _ssd(path):
    with zipfile.ZipFile(path) as zf:
        return ET.fromstring(zf.read("SystemStructure.ssd"))


def _left_behind(folder):
    return sorted(p.name for p in folder.iterdir())


# ------------------------------------------------------------------ refused before writing

def test_export_refuses_a_mislabelled_fmu_and_writes_nothing(c3dof_fmu, tmp_path):
    """An FMI 2.0 description relabelled 3.0 (FMI 3.0 itself is exported: a test below)."""
    from support.fmu_factory import with_fmi_version

    from orchestrator.interop.ssp import export_ssp

    bad = with_fmi_version(c3dof_fmu, tmp_path / "fmus", "3.0")
    out = tmp_path / "out"
    with pytest.raises(InputError) as exc:
        export_ssp(_vendor(fmu=str(bad)), out / "v.ssp")
    msg = str(exc.value)
    assert str(bad) in msg and "is not valid FMI 3.0" in msg and "ScalarVariable" in msg, msg
    assert not out.exists() or _left_behind(out) == []


def test_export_refuses_wrong_variable_names_naming_fmu_and_variable(c3dof_fmu, tmp_path):
    from support.fmu_factory import renamed_variable

    from orchestrator.interop.ssp import export_ssp

    bad = renamed_variable(c3dof_fmu, tmp_path / "fmus", "panto.Fc_in", "panto.Fc")
    out = tmp_path / "out"
    out.mkdir()
    with pytest.raises(InputError) as exc:
        export_ssp(_vendor(fmu=str(bad)), out / "v.ssp")
    msg = str(exc.value)
    assert str(bad) in msg and "pantograph.mapping.contact_force = 'panto.Fc_in'" in msg, msg
    assert _left_behind(out) == []


def test_export_refuses_an_unknown_head_frame_offset(tmp_path):
    from orchestrator.interop.ssp import export_ssp

    sc = _vendor()
    sc = replace(sc, pantograph=replace(sc.pantograph, mapping=replace(
        sc.pantograph.mapping, initial_position="")))
    with pytest.raises(InputError, match="pantograph.mapping.head_displacement_offset_m"):
        export_ssp(sc, tmp_path / "v.ssp")
    assert _left_behind(tmp_path) == []


def test_export_cli_refusal_is_one_clean_error(c3dof_fmu, tmp_path, run_cli):
    from support.fmu_factory import with_fmi_version

    bad = with_fmi_version(c3dof_fmu, tmp_path / "fmus", "3.0")
    toml = tmp_path / "v3.toml"
    toml.write_text(f'extends = "{ROOT / "scenarios" / "vendor_c3dof.toml"}"\n'
                    f'[pantograph]\nfmu = "{bad}"\n')
    code, _, err = run_cli("export-ssp", toml, "--out", tmp_path / "o" / "v.ssp")
    assert code == 2, err
    assert "is not valid FMI 3.0" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists() or _left_behind(tmp_path / "o") == []


# ------------------------------------------------------------------ what is written

@pytest.fixture(scope="module")
def kn_package(tmp_path_factory):
    return export_valid(_vendor(), tmp_path_factory.mktemp("kn") / "vendor.ssp")


def test_kn_package_converts_on_its_connections(kn_package):
    from pantograph_fmu.vendor import MAPPING

    root = _ssd(kn_package)
    conns = {(c.get("startConnector"), c.get("endConnector")): c
             for c in root.iterfind("ssd:System/ssd:Connections/ssd:Connection", NS)}
    force = conns[("contact_force_next", MAPPING["contact_force"])]
    lt = force.find("ssc:LinearTransformation", NS)
    # the catenary's newtons into the FMU's kilonewtons: F_kN = F_N / contact_force_scale
    assert float(lt.get("factor")) == 1.0 / MAPPING["contact_force_scale"] == 1e-3
    assert float(lt.get("offset")) == 0.0
    assert force.get("suppressUnitConversion") == "true"  # the transformation is the whole
    for key in ("head_displacement", "head_velocity"):  # in m and m/s already: none
        assert conns[(MAPPING[key], key)].find("ssc:LinearTransformation", NS) is None
    units = {c.get("name"): c.find("ssc:Real", NS).get("unit")
             for c in root.iterfind(".//ssd:Component/ssd:Connectors/ssd:Connector", NS)}
    assert units[MAPPING["contact_force"]] == "kN" and units["contact_force"] == "N"
    kn = root.find("ssd:Units/ssc:Unit[@name='kN']/ssc:BaseUnit", NS)
    assert (kn.get("kg"), kn.get("m"), kn.get("s"), float(kn.get("factor"))) == \
        ("1", "1", "-2", 1000.0)


def test_one_parameter_set_for_every_component(kn_package):
    from orchestrator.interop.ssp import PARAMETER_SET

    sc = _vendor()
    ssd = assert_valid_package(kn_package)  # fmpy's reader sees the same
    sets = {c.name: [pv for b in c.parameterBindings for pv in b.parameterValues]
            for c in ssd.system.elements}
    assert {n: [s.name for s in v] for n, v in sets.items()} == \
        {"pantograph": [PARAMETER_SET], "catenary": [PARAMETER_SET]}
    pan = {p.name: float(p.value) for p in sets["pantograph"][0].parameters}
    for k, v in sc.pantograph.parameters.items():
        assert pan[k] == v, k
    # the static force (145 N) and the starting contact force in the FMU's kN
    assert pan["panto.F_static"] == pytest.approx(sc.pantograph.static_force_N / 1000, rel=1e-15)
    assert pan["panto.Fc_in"] == pytest.approx(sc.pantograph.static_force_N / 1000, rel=1e-15)
    cat = {p.name: float(p.value) for p in sets["catenary"][0].parameters}
    assert cat == {"speed_kmh": sc.simulation.speed_kmh}


# ------------------------------------------------------------------ other masters

def _pcsim_run_stats(sc):
    from support.cosim import cosim

    from orchestrator.results.stats import contact_statistics

    setup, r = cosim(sc)
    return contact_statistics(r.col("t_s"), r.col("x_m"), r.col("contact_force_N"),
                              setup.window_m, sc.output.lowpass_hz)


@pytest.fixture(scope="module")
def libcosim_kn(kn_package):
    from orchestrator.interop.libcosim import available, run_ssp_libcosim

    why = available()
    if why:
        pytest.skip(why)
    return run_ssp_libcosim(kn_package)


@pytest.mark.slow
def test_libcosim_applies_the_kn_conversion(kn_package, libcosim_kn, tmp_path):
    from orchestrator.interop.libcosim import run_ssp_libcosim

    ref = _pcsim_run_stats(_vendor())
    for k in ("mean_N", "std_N"):  # the package feeds the pantograph contact_force_next
        assert abs(libcosim_kn[k] - ref[k]) <= 1e-3 * ref[k], (k, libcosim_kn[k], ref[k])
    # the same package without its conversion hands the FMU 1000 times the force: the
    # statistics are nothing like a contact force's, so libcosim did apply it
    raw = tmp_path / "raw.ssp"
    with zipfile.ZipFile(kn_package) as zin, zipfile.ZipFile(raw, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "SystemStructure.ssd":
                data = data.replace(b'factor="0.001"', b'factor="1.0"')
            zout.writestr(item, data)
    assert_valid_package(raw)
    bad = run_ssp_libcosim(raw)
    assert abs(bad["mean_N"] - ref["mean_N"]) > 0.2 * ref["mean_N"] or \
        bad["loss_of_contact_pct"] > 50, bad


@pytest.mark.slow
def test_ecos_runs_the_kn_package_with_its_parameters(kn_package, libcosim_kn):
    from orchestrator.interop.ecos import available, run_ssp_ecos

    why = available()
    if why:
        pytest.skip(why)
    sc = _vendor()
    got = run_ssp_ecos(kn_package)
    # the right pantograph: the set's values, not the FMU's own start values
    for k, v in sc.pantograph.parameters.items():
        assert got["initial"][f"pantograph.{k}"] == v, k
    assert got["initial"]["pantograph.panto.F_static"] == pytest.approx(0.145, rel=1e-15)
    # the raised static position (the FMU's own start value is 0)
    z0 = {p.name: float(p.value) for c in assert_valid_package(kn_package).system.elements
          if c.name == "pantograph" for p in c.parameterBindings[0].parameterValues[0]
          .parameters}["panto.z0"]
    assert z0 > 1e-3 and got["initial"]["pantograph.panto.z0"] == z0
    ref = _pcsim_run_stats(sc)
    for k in ("mean_N", "std_N"):
        assert abs(got[k] - ref[k]) <= 1e-3 * ref[k], (k, got[k], ref[k])
    # ecos and libcosim: the same Jacobi master with held inputs, to round-off
    a, b = got["time_series"]["contact_force_N"][1:], libcosim_kn["time_series"][
        "contact_force_N"]
    assert np.max(np.abs(a - b)) <= round_off_bound("libcosim_force_N")
    assert np.ptp(b) > 50.0


@pytest.mark.slow
def test_a_package_mixing_fmi3_and_fmi2_runs_as_the_fmi2_one(tmp_path):
    """The FMI 3.0 pantograph (`build-fmu --fmi 3`) beside the FMI 2.0 catenary FMU: the
    package validates and `pcsim run F.ssp` gives the statistics of the all-FMI 2.0 package
    (the same model behind both FMI versions; measured identical)."""
    from orchestrator.interop.ssp import run_ssp
    from orchestrator.scenario import apply_overrides, load_scenario
    from pantograph_fmu import build

    short = {"catenary.element_length_m": 0.25, "catenary.n_spans": 5,
             "simulation.eval_last_span": 4}
    sc2 = apply_overrides(load_scenario("builtin:paper"), short)
    f3 = build.build_fmu(tmp_path / "fmu3", fmi=3)
    sc3 = replace(sc2, pantograph=replace(sc2.pantograph, fmu=str(f3)))
    p2 = export_valid(sc2, tmp_path / "fmi2.ssp")
    p3 = export_valid(sc3, tmp_path / "fmi3.ssp")
    with zipfile.ZipFile(p3) as z:
        assert f"resources/{f3.name}" in z.namelist()
    r2, r3 = run_ssp(p2, process="in"), run_ssp(p3, process="in")
    for k in ("mean_N", "std_N", "max_N", "min_N"):
        assert r3[k] == pytest.approx(r2[k], rel=1e-12, abs=1e-9), k
