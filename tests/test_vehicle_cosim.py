"""Three units in one master: a vehicle under the pantograph, stepped at
the same macro step, its roof motion handed to the pantograph's base inputs, with every
coupling scheme. The vehicle here is the stand-in of tests/support/vehicle_standin.py (a
prescribed roof sine)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from support.paths import ROOT
from support.vehicle_standin import build_roof_sine_fmu

from catenary_fe.errors import InputError
from orchestrator.coupling import prepare, run_cosim
from orchestrator.coupling.pantographs import open_pantograph
from orchestrator.coupling.setup import VEHICLE_COLUMNS
from orchestrator.coupling.vehicle import check_vehicle, on_vehicle, open_vehicle
from orchestrator.fmi.builtin import resolve_fmu
from orchestrator.results.stats import contact_statistics
from orchestrator.run import check_run_inputs, execute_run
from orchestrator.scenario import VehicleSection, load_scenario


@pytest.fixture(scope="module")
def roof_fmu(tmp_path_factory) -> Path:
    return build_roof_sine_fmu(tmp_path_factory.mktemp("vehicle"))


def quick(sc, **sim):
    """The paper's study, coarse and short (the window is span 3)."""
    sc = sc.with_overrides(element_length_m=0.25)
    return replace(sc, simulation=replace(sc.simulation, eval_last_span=3, **sim),
                   output=replace(sc.output, plots=False))


@pytest.fixture(scope="module")
def quick_paper():
    return quick(load_scenario(ROOT / "scenarios" / "paper.toml"))


def on_roof(sc, fmu: Path, reaction: bool = False, **par):
    return replace(sc, vehicle=VehicleSection(fmu=str(fmu), parameters=par, reaction=reaction))


def run(sc, with_port=None):
    """(setup, result) of a co-simulation without a run folder, on the scenario's vehicle
    when it has one; ``with_port(port)`` is called on the port before it is closed."""
    setup = prepare(sc)
    fmu, z_off = open_pantograph(sc, resolve_fmu(sc), setup)
    vehicle = None
    try:
        path = check_vehicle(sc, fmu)
        vehicle = open_vehicle(sc, path) if path is not None else None
        port = on_vehicle(sc, fmu, vehicle, setup)
        r = run_cosim(setup, port, z_offset_m=z_off)
        if with_port is not None:
            with_port(port)
        return setup, r
    finally:
        fmu.close()
        if vehicle is not None:
            vehicle.close()


def std_of(setup, r) -> float:
    return contact_statistics(r.col("t_s"), r.col("x_m"), r.col("contact_force_N"),
                              setup.window_m, 20.0)["std_N"]


@pytest.mark.parametrize("scheme", ["gauss-seidel",
                                    pytest.param("jacobi", marks=pytest.mark.slow),
                                    pytest.param("iterative", marks=pytest.mark.slow)])
def test_flat_track_equals_the_fixed_base_run(quick_paper, roof_fmu, scheme):
    """A roof at rest hands the base inputs exactly 0.0: the same run bit for bit, in every
    scheme (the iterative one saving and restoring the vehicle with the pantograph)."""
    sc = replace(quick_paper, simulation=replace(quick_paper.simulation, scheme=scheme))
    _, fixed = run(sc)
    _, flat = run(on_roof(sc, roof_fmu))
    n = fixed.data.shape[1]
    assert flat.columns[:n] == fixed.columns and flat.columns[n:] == VEHICLE_COLUMNS
    assert np.array_equal(flat.data[:, :n], fixed.data)
    assert np.all(flat.col("base_z_m") == 0.0) and np.all(flat.col("base_y_m") == 0.0)


def test_run_folder_records_the_base_motion_and_the_summary_names_the_vehicle(
        quick_paper, roof_fmu, tmp_path):
    from orchestrator.results.store import read_timeseries

    Z, f, Y, fy = 0.01, 2.0, 0.03, 0.5
    sc = on_roof(quick_paper, roof_fmu, amplitude_z_m=Z, frequency_z_hz=f, amplitude_y_m=Y,
                 frequency_y_hz=fy)
    s = execute_run(sc, out_parent=tmp_path, show_progress=False)
    assert s["vehicle"]["present"] and s["vehicle"]["lateral"]
    assert s["vehicle"]["fmu"] == str(roof_fmu)
    c = read_timeseries(Path(s["run_dir"]))
    assert list(c)[-len(VEHICLE_COLUMNS):] == VEHICLE_COLUMNS
    t = c["t_s"]
    # the roof as prescribed at the row's time (the stand-in starts at 0: no t0 offset)
    assert np.allclose(c["base_z_m"], Z * np.sin(2 * np.pi * f * t), atol=1e-12)
    assert np.allclose(c["base_vz_m_s"], Z * 2 * np.pi * f * np.cos(2 * np.pi * f * t),
                       atol=1e-12)
    assert np.allclose(c["base_y_m"], Y * np.sin(2 * np.pi * fy * t), atol=1e-12)
    # the contact point on the strip: the stagger less the head's lateral position, which
    # our laterally rigid pantograph takes from its base input (the step's mean roof y)
    from orchestrator.coupling import lateral_position

    cat = sc.catenary
    stagger = lateral_position(c["x_m"], cat.span_m, cat.stagger_m)
    y_mean = np.concatenate([[0.0], 0.5 * (c["base_y_m"][1:] + c["base_y_m"][:-1])])
    assert np.allclose(c["lateral_m"], stagger - y_mean, atol=1e-12)
    # at rest before the run, the roof's force is the static force (the chain carries it)
    assert c["base_force_N"][0] == pytest.approx(sc.pantograph.static_force_N, abs=1e-9)


def test_port_hands_mid_step_position_mean_roof_motion_and_the_reaction(quick_paper,
                                                                       roof_fmu):
    """One macro step's exchange, read back from both FMUs."""
    Z, f = 0.01, 3.0
    sc = on_roof(quick_paper, roof_fmu, reaction=True, amplitude_z_m=Z, frequency_z_hz=f)
    seen = {}

    def probe(port):
        t = port.inner._t  # the FMUs' time at the end of the run
        H = sc.simulation.macro_step_s
        veh, pan = port.vehicle, port.inner
        pos, Fr = veh.get_real([veh.value_reference("position_seen_m"),
                                veh.value_reference("roof_force_seen_N")])
        seen["pos"], seen["Fr"] = pos, Fr
        seen["pos_want"] = port.position(t - 0.5 * H)
        zb, = pan.get_real([pan.value_reference("base_z_m")])
        w = 2 * np.pi * f
        seen["zb"], seen["zb_want"] = zb, 0.5 * Z * (np.sin(w * (t - H)) + np.sin(w * t))

    setup, r = run(sc, probe)
    assert seen["pos"] == pytest.approx(seen["pos_want"], abs=1e-9)
    assert seen["zb"] == pytest.approx(seen["zb_want"], abs=1e-15)
    # the vehicle got the base force at the start of the last step: the row before last
    assert seen["Fr"] == r.col("base_force_N")[-2]


@pytest.mark.slow
def test_roof_sine_changes_the_force_std_converging_with_the_macro_step(quick_paper,
                                                                       roof_fmu):
    """A 10 mm, 2 Hz roof sine raises the contact force's std by some 3 N (through c3 the
    roof shakes the frame with up to c3 w Z = 8 N); the roof's part of the force, moved run
    less fixed-base run on the common 1 ms grid, converges as the macro step halves (1, 0.5,
    0.25 ms): each halving changes it less, as it does the std's rise (by < 0.1 %)."""
    rise, part = [], []
    for H in (1e-3, 5e-4, 2.5e-4):
        # the catenary's step fixed at 0.25 ms under every H: only the macro step changes
        sc = replace(quick_paper, simulation=replace(quick_paper.simulation, macro_step_s=H,
                                                     time_step_s=2.5e-4))
        every = int(round(1e-3 / H))
        runs = [run(sc), run(on_roof(sc, roof_fmu, amplitude_z_m=0.01, frequency_z_hz=2.0))]
        grid = [(s, replace(r, data=r.data[::every])) for s, r in runs]
        rise.append(std_of(*grid[1]) - std_of(*grid[0]))
        part.append(grid[1][1].col("contact_force_N") - grid[0][1].col("contact_force_N"))
    n = min(len(p) for p in part)
    e1 = float(np.sqrt(np.mean((part[0][:n] - part[1][:n]) ** 2)))
    e2 = float(np.sqrt(np.mean((part[1][:n] - part[2][:n]) ** 2)))
    print("std rise (N):", rise, " rms change of the roof's part (N):", e1, e2)
    assert min(rise) > 1.0  # N: the roof is felt
    assert e2 < 0.5 * e1, (e1, e2)  # measured: 0.0056 N, then 0.0009 N
    assert abs(rise[2] - rise[1]) < abs(rise[1] - rise[0]) < 0.001 * rise[0], rise


@pytest.mark.slow
def test_track_irregularity_changes_the_force_std_converging_with_the_macro_step(quick_paper):
    """The real vehicle FMU over a generated track irregularity (German high-speed, low
    disturbance, seed 1, the reaction on, as scenarios/vehicle_track.toml): its part of the
    contact force, run less fixed-base run on the common 1 ms grid, converges as the macro
    step halves (1, 0.5, 0.25 ms; the catenary's step fixed at 0.25 ms), and so does the
    rise of the std it makes (measured: 1.63 N on a 3.3 N RMS part; the part changes by
    0.0087 N RMS from 1 to 0.5 ms and 0.0040 N from 0.5 to 0.25 ms, about first order)."""
    change, part = [], []
    for H in (1e-3, 5e-4, 2.5e-4):
        sc = replace(quick_paper, simulation=replace(quick_paper.simulation, macro_step_s=H,
                                                     time_step_s=2.5e-4))
        car = on_roof(sc, "builtin:Vehicle", reaction=True, track_spectrum=1, track_seed=1,
                      initial_speed_m_s=305 / 3.6)
        every = int(round(1e-3 / H))
        runs = [run(sc), run(car)]
        grid = [(s, replace(r, data=r.data[::every])) for s, r in runs]
        assert np.max(np.abs(grid[1][1].col("base_z_m"))) > 1e-3  # m: the roof moves
        change.append(std_of(*grid[1]) - std_of(*grid[0]))
        part.append(grid[1][1].col("contact_force_N") - grid[0][1].col("contact_force_N"))
    n = min(len(p) for p in part)
    size = float(np.sqrt(np.mean(part[2][:n] ** 2)))
    e1 = float(np.sqrt(np.mean((part[0][:n] - part[1][:n]) ** 2)))
    e2 = float(np.sqrt(np.mean((part[1][:n] - part[2][:n]) ** 2)))
    print("std change (N):", change, " the vehicle's part (N RMS):", size,
          " its change with H (N RMS):", e1, e2)
    assert size > 0.1  # N: the track reaches the contact force
    assert e2 < 0.5 * e1 < 0.05 * size, (e1, e2, size)
    assert min(change) > 0.5  # N: the irregularity raises the std
    assert abs(change[2] - change[1]) < abs(change[1] - change[0]), change


# ---------------------------------------------------------------------------- errors

def test_pantograph_without_base_inputs_is_a_clean_error_naming_the_variable(
        roof_fmu, c3dof_fmu, tmp_path):
    """A vendor FMU from before the base inputs (the C FMU with them renamed away): it
    still runs on a fixed base, and a [vehicle] under it is refused naming both."""
    from support.fmu_factory import renamed_variable

    old = renamed_variable(c3dof_fmu, tmp_path / "a", "panto.z_base", "panto.zz")
    old = renamed_variable(old, tmp_path / "b", "panto.vz_base", "panto.vzz")
    sc = load_scenario(ROOT / "scenarios" / "vendor_c3dof.toml")
    sc = replace(sc, pantograph=replace(sc.pantograph, fmu=str(old)))
    setup, _, fmu, _ = check_run_inputs(sc)  # fixed base: fine
    fmu.close()
    with pytest.raises(InputError) as e:
        check_run_inputs(on_roof(sc, roof_fmu))
    msg = str(e.value)
    assert "pantograph.mapping.base_z:" in msg and "'panto.z_base'" in msg
    assert "pantograph.mapping.base_vz:" in msg and "'panto.vz_base'" in msg


def test_reaction_needs_the_base_force_output(quick_paper, roof_fmu):
    sc = on_roof(quick_paper, roof_fmu, reaction=True)
    sc = replace(sc, pantograph=replace(sc.pantograph, mapping=replace(
        sc.pantograph.mapping, base_force="no_such_force")))
    with pytest.raises(InputError, match=r"pantograph\.mapping\.base_force.*'no_such_force'"):
        check_run_inputs(sc)


def test_vehicle_file_and_mapping_problems_are_named(quick_paper, roof_fmu, tmp_path):
    with pytest.raises(InputError, match=r"vehicle\.fmu: no FMU file at"):
        check_run_inputs(on_roof(quick_paper, tmp_path / "none.fmu"))
    sc = on_roof(quick_paper, roof_fmu)
    sc = replace(sc, vehicle=replace(sc.vehicle, mapping=replace(sc.vehicle.mapping,
                                                                 roof_z="roof_height")))
    with pytest.raises(InputError, match=r"vehicle\.mapping\.roof_z: .*'roof_height'"):
        check_run_inputs(sc)


def test_reference_and_a_bare_port_refuse_a_vehicle(quick_paper, roof_fmu):
    sc = on_roof(quick_paper, roof_fmu)
    with pytest.raises(InputError, match="monolithic reference"):
        check_run_inputs(sc, reference=True)
    setup = prepare(sc)
    fmu, z_off = open_pantograph(sc, resolve_fmu(sc), setup)
    try:
        with pytest.raises(InputError, match="does not stand on it"):
            run_cosim(setup, fmu, z_offset_m=z_off)
    finally:
        fmu.close()


def test_vehicle_section_in_a_file(tmp_path, roof_fmu):
    (tmp_path / "v.toml").write_text(
        'extends = "paper"\n[vehicle]\nfmu = "%s"\nreaction = true\n'
        '[vehicle.parameters]\namplitude_z_m = 0.002\n' % roof_fmu)
    sc = load_scenario(tmp_path / "v.toml")
    assert sc.vehicle.fmu == str(roof_fmu) and sc.vehicle.reaction
    assert sc.vehicle.parameters == {"amplitude_z_m": 0.002}
    (tmp_path / "bad.toml").write_text('extends = "paper"\n[vehicle]\nreaktion = true\n')
    with pytest.raises(InputError, match="vehicle.reaktion"):
        load_scenario(tmp_path / "bad.toml")


def test_ssp_export_checks_the_vehicle_as_pcsim_run_does(quick_paper, roof_fmu, tmp_path):
    """The vehicle is a component of the package (tests/test_ssp_vehicle.py); a pantograph
    without the base input it needs is refused by name, and nothing is written."""
    from orchestrator.interop.ssp import export_ssp

    m = replace(quick_paper.pantograph.mapping, base_z="no_base")
    sc = replace(on_roof(quick_paper, roof_fmu),
                 pantograph=replace(quick_paper.pantograph, mapping=m))
    with pytest.raises(InputError, match=r"export-ssp: .*pantograph\.mapping\.base_z: .*"
                       r"'no_base'"):
        export_ssp(sc, tmp_path / "x.ssp")
    assert not (tmp_path / "x.ssp").exists()


def test_builtin_vehicle_on_a_flat_track_equals_the_fixed_base_run(quick_paper):
    """The real vehicle FMU (builtin:Vehicle, vehicle_fmu/) on a flat track (track_spectrum
    0) and without the reaction keeps its roof still: the run equals the fixed-base run to
    the bit, and the shipped scenarios/vehicle_track.toml resolves the same FMU."""
    sc = on_roof(quick_paper, "builtin:Vehicle", track_spectrum=0)
    assert resolve_fmu(sc, pantograph=sc.vehicle, key="vehicle").name == "Vehicle.fmu"
    _, r_fixed = run(quick_paper)
    _, r_car = run(sc)
    for c in ("contact_force_N", "head_z_m", "wire_z_m"):
        assert np.array_equal(r_fixed.col(c), r_car.col(c)), c
    assert np.all(r_car.col("base_z_m") == 0.0)
    shipped = load_scenario(ROOT / "scenarios" / "vehicle_track.toml")
    assert shipped.vehicle.fmu == "builtin:Vehicle" and shipped.vehicle.reaction
