"""The SSP export with a ``[vehicle]``: three FMUs (vehicle, pantograph, catenary) in one
package, read back and run by pcsim's FMU-system master, libcosim and ecos.

The case: scenarios/vehicle_track.toml (the paper's line and pantograph on the built-in
vehicle over a generated low-disturbance track, the reaction on) cut short as
tests/test_interop.py cuts the paper case (5 spans of 0.25 m elements, span 4 evaluated).
The agreement bar with ``pcsim run`` is the two-unit package's (test_interop.py): 0.1 % in
mean and std; the package with a flat track and no reaction is the two-unit package's run
bit for bit (the roof stays at 0.0 exactly, so every base input is 0.0)."""

from __future__ import annotations

import tempfile
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from support.paths import ROOT
from support.pinned import round_off_bound
from support.ssp import export_valid

from catenary_fe.errors import InputError
from orchestrator.scenario import apply_overrides, load_scenario

SHORT = {"catenary.element_length_m": 0.25, "catenary.n_spans": 5,
         "simulation.eval_last_span": 4}
STATS = ("mean_N", "std_N")


def _short_vehicle(**vehicle):
    sc = apply_overrides(load_scenario(ROOT / "scenarios" / "vehicle_track.toml"), SHORT)
    return replace(sc, vehicle=replace(sc.vehicle, **vehicle)) if vehicle else sc


@pytest.fixture(scope="module")
def vehicle_sc():
    return _short_vehicle()


@pytest.fixture(scope="module")
def package(vehicle_sc, tmp_path_factory) -> Path:
    return export_valid(vehicle_sc, tmp_path_factory.mktemp("ssp3") / "vehicle.ssp")


@pytest.fixture(scope="module")
def ssp_run(package):
    from orchestrator.interop.ssp import run_ssp

    return run_ssp(package, process="in")


def _roof_z0(sc) -> float:
    """The roof's height at t0 from the vehicle model in Python (not the FMU): the vehicle
    starts in static equilibrium on the track at the position input's start value, 0 m."""
    from vehicle_fmu import interface, model, track

    sim = interface.make_sim(dict(sc.vehicle.parameters), model, track)
    sim.initialize(0.0, 0.0)
    return sim.roof()[0]


def _pcsim_run(sc):
    """(setup, result) of the master's co-simulation of the scenario on its vehicle."""
    from orchestrator.coupling import prepare, run_cosim
    from orchestrator.coupling.pantographs import open_pantograph
    from orchestrator.coupling.vehicle import check_vehicle, on_vehicle, open_vehicle
    from orchestrator.fmi.builtin import resolve_fmu

    setup = prepare(sc)
    fmu, z_off = open_pantograph(sc, resolve_fmu(sc), setup)
    vehicle = None
    try:
        path = check_vehicle(sc, fmu)
        vehicle = open_vehicle(sc, path) if path is not None else None
        return setup, run_cosim(setup, on_vehicle(sc, fmu, vehicle, setup), z_offset_m=z_off)
    finally:
        fmu.close()
        if vehicle is not None:
            vehicle.close()


def _stats(sc, setup, r) -> dict:
    from orchestrator.results.stats import contact_statistics

    return contact_statistics(r.col("t_s"), r.col("x_m"), r.col("contact_force_N"),
                              setup.window_m, sc.output.lowpass_hz)


# ------------------------------------------------------------------ refusals (fast)

def test_pantograph_without_base_inputs_is_refused_naming_the_key(tmp_path):
    sc = _short_vehicle()
    m = replace(sc.pantograph.mapping, base_vz="no_such_input")
    sc = replace(sc, pantograph=replace(sc.pantograph, mapping=m))
    with pytest.raises(InputError, match=r"export-ssp: .*pantograph\.mapping\.base_vz: .*"
                       r"'no_such_input'"):
        export_ssp_to(sc, tmp_path / "x.ssp")
    assert list(tmp_path.iterdir()) == []


def test_vehicle_mapping_and_parameters_are_refused_by_name(tmp_path):
    sc = _short_vehicle(mapping=replace(_short_vehicle().vehicle.mapping, roof_vz="vz"),
                        parameters={"track_spectrum": 1, "track_sed": 2})
    with pytest.raises(InputError) as exc:
        export_ssp_to(sc, tmp_path / "x.ssp")
    text = str(exc.value)
    assert "vehicle.mapping.roof_vz" in text and "'vz'" in text
    assert "track_sed" in text
    assert list(tmp_path.iterdir()) == []


def test_reaction_needs_the_base_force_output(tmp_path):
    sc = _short_vehicle()
    m = replace(sc.pantograph.mapping, base_force="")
    sc = replace(sc, pantograph=replace(sc.pantograph, mapping=m))
    with pytest.raises(InputError, match=r"pantograph\.mapping\.base_force: .*"
                       r"vehicle\.reaction = true"):
        export_ssp_to(sc, tmp_path / "x.ssp")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("name", ["curve", "tunnel"])
def test_a_curve_or_tunnel_with_a_vehicle_is_still_refused_by_name(name, tmp_path):
    """The catenary FMU models a straight line in the open: a [track] stretch is refused
    naming it, with a vehicle as without, before anything is built or written."""
    from orchestrator.scenario import VehicleSection

    sc = load_scenario(ROOT / "scenarios" / f"{name}.toml")
    sc = replace(sc, vehicle=VehicleSection(fmu="builtin:Vehicle", reaction=True))
    what = "tunnels" if name == "tunnel" else "curves"
    with pytest.raises(InputError, match=f"export-ssp: .*track.{what}"):
        export_ssp_to(sc, tmp_path / "x.ssp")
    assert list(tmp_path.iterdir()) == []


def export_ssp_to(sc, path):
    from orchestrator.interop.ssp import export_ssp

    return export_ssp(sc, path)


# ------------------------------------------------------------------ the package (slow)

@pytest.mark.slow
def test_package_holds_the_three_units_wired_as_the_master(vehicle_sc, package):
    from orchestrator.interop.ssp import read_ssp

    names = zipfile.ZipFile(package).namelist()
    fmus = sorted(n for n in names if n.startswith("resources/") and n.endswith(".fmu"))
    assert fmus == ["resources/Catenary_vehicle_track.fmu", "resources/Pantograph3DOF.fmu",
                    "resources/Vehicle.fmu"]
    with tempfile.TemporaryDirectory() as tmp:
        sysd = read_ssp(package, Path(tmp))
    comps = {c.name: c for c in sysd.components}
    assert set(comps) == {"vehicle", "pantograph", "catenary"}
    # the vehicle's generator parameters, Integers as Integers (ssv:Integer)
    veh = comps["vehicle"].parameters
    assert veh == {"track_spectrum": 1, "track_seed": 1, "initial_speed_m_s": 84.72}
    assert all(type(veh[k]) is int for k in ("track_spectrum", "track_seed"))
    # the position the vehicle gets is the catenary's, half a macro step ahead
    H = vehicle_sc.simulation.macro_step_s
    assert comps["catenary"].parameters["position_lead_s"] == 0.5 * H
    z0 = _roof_z0(vehicle_sc)
    assert 1e-5 < abs(z0) < 1e-2  # the generated track is not flat under the wheels at 0 m
    wires = {(c.src, c.src_var, c.dst, c.dst_var): (c.factor, c.offset)
             for c in sysd.connections}
    assert wires == {
        ("pantograph", "head_displacement", "catenary", "head_displacement"): (1.0, 0.0),
        ("pantograph", "head_velocity", "catenary", "head_velocity"): (1.0, 0.0),
        ("catenary", "contact_force_next", "pantograph", "contact_force"): (1.0, 0.0),
        ("vehicle", "roof_z_m", "pantograph", "base_z_m"): (1.0, pytest.approx(-z0,
                                                                              rel=1e-12)),
        ("vehicle", "roof_vz_m_s", "pantograph", "base_vz_m_s"): (1.0, 0.0),
        ("vehicle", "roof_y_m", "pantograph", "base_y_m"): (1.0, 0.0),
        ("vehicle", "roof_vy_m_s", "pantograph", "base_vy_m_s"): (1.0, 0.0),
        ("catenary", "position_ahead", "vehicle", "position_m"): (1.0, 0.0),
        ("pantograph", "base_force_N", "vehicle", "roof_force_N"): (1.0, 0.0)}
    assert sysd.settings["sequence"] == ["vehicle", "catenary", "pantograph"]
    assert sysd.settings["schemes"] == ["jacobi-held"]


@pytest.mark.slow
def test_three_unit_run_agrees_with_pcsim_run_and_the_track_matters(vehicle_sc, ssp_run,
                                                                    tmp_path):
    """Within the two-unit package's bar (0.1 % of `pcsim run` in mean and std), where the
    track and the reaction move the std by more than ten times that."""
    from orchestrator.interop.ssp import run_ssp

    ref = _stats(vehicle_sc, *_pcsim_run(vehicle_sc))
    for k in STATS:
        assert abs(ssp_run[k] - ref[k]) <= 1e-3 * abs(ref[k]), (k, ssp_run[k], ref[k])
    fixed = replace(vehicle_sc, vehicle=replace(vehicle_sc.vehicle, fmu=""))
    two = run_ssp(export_valid(fixed, tmp_path / "fixed.ssp"), process="in")
    assert abs(ssp_run["std_N"] - two["std_N"]) > 1e-2 * two["std_N"], \
        (ssp_run["std_N"], two["std_N"])


@pytest.mark.slow
def test_flat_track_package_runs_as_the_two_unit_package(tmp_path):
    """A flat track (track_spectrum 0) without the reaction: the roof stays at 0.0, every base
    input is 0.0 and the contact force is the two-unit package's to the bit."""
    from orchestrator.interop.ssp import run_ssp

    flat = _short_vehicle(parameters={"track_spectrum": 0}, reaction=False)
    fixed = replace(flat, vehicle=replace(flat.vehicle, fmu=""))
    three = run_ssp(export_valid(flat, tmp_path / "flat.ssp"), process="in")
    two = run_ssp(export_valid(fixed, tmp_path / "fixed.ssp"), process="in")
    a, b = three["time_series"], two["time_series"]
    assert np.array_equal(a["contact_force_N"], b["contact_force_N"])
    assert np.array_equal(a["x_m"], b["x_m"])
    assert np.ptp(a["contact_force_N"]) > 50.0  # a real run, not two constant records


@pytest.mark.slow
@pytest.mark.parametrize("master", ["libcosim", "ecos"])
def test_libcosim_and_ecos_run_the_three_unit_package(master, package, ssp_run):
    """Both held-input masters give pcsim's jacobi-held answer to round-off (the bound of
    libcosim on the two-unit package), with the vehicle's Integer parameters applied."""
    if master == "libcosim":
        from orchestrator.interop.libcosim import available
        from orchestrator.interop.libcosim import run_ssp_libcosim as run
    else:
        from orchestrator.interop.ecos import available
        from orchestrator.interop.ecos import run_ssp_ecos as run
    why = available()
    if why:
        pytest.skip(why)
    got = run(package)
    a, b = ssp_run["time_series"]["contact_force_N"], got["time_series"]["contact_force_N"]
    if master == "libcosim":  # its record starts after the first step
        a = a[1:]
    assert np.max(np.abs(a - b)) <= round_off_bound("libcosim_force_N")
    for k in STATS:
        assert abs(got[k] - ssp_run[k]) <= round_off_bound("libcosim_statistics_N"), k
    if master == "ecos":  # the set's values, not the FMU's start values (seed 0, speed 0)
        assert got["initial"]["vehicle.track_seed"] == 1
        assert got["initial"]["vehicle.initial_speed_m_s"] == 84.72
