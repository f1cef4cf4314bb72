"""The catenary as an FMU, the coupled system as SSP, other FMI masters.

Every comparison here is between runs of the same arithmetic (the same Stepper, the same
extrapolation, the same FMUs, the same step), so the bounds are round-off bounds: ten times
the largest difference seen (support/pinned.py: ~1e-8 N on forces of ~150 N, ~3e-13 m on
head positions of ~0.1 m), far below any modelling error. Only libcosim's first step
differs by construction (it initialises its slaves there), so its record starts at t = H.
"""

from __future__ import annotations

import numpy as np
import pytest
from support.pinned import round_off_bound

from catenary_fe.errors import InputError

pytestmark = pytest.mark.slow  # builds FMUs and runs short co-simulations (~30 s in all)

SHORT = {"catenary.element_length_m": 0.25, "catenary.n_spans": 5,
         "simulation.eval_last_span": 4}
HEAD = [("pantograph", "head_displacement", "catenary", "head_displacement"),
        ("pantograph", "head_velocity", "catenary", "head_velocity")]
# catenary first (gauss-seidel): the pantograph gets the step's mean
CONNECTIONS = HEAD + [("catenary", "contact_force", "pantograph", "contact_force")]
# the exported package, for masters that hold their inputs (jacobi-held): the mean one on
SSP_CONNECTIONS = HEAD + [("catenary", "contact_force_next", "pantograph", "contact_force")]


def _libcosim_or_skip():
    from orchestrator.interop.libcosim import available

    why = available()
    if why:
        pytest.skip(why)


@pytest.fixture(scope="module")
def short_scenario():
    from orchestrator.scenario import apply_overrides, load_scenario

    return apply_overrides(load_scenario(), SHORT)


@pytest.fixture(scope="module")
def builtin_run(short_scenario):
    """The built-in co-simulation (Stepper inside the master) of the short scenario."""
    from support.cosim import cosim

    from orchestrator.fmi.builtin import resolve_fmu

    path = resolve_fmu(short_scenario)
    setup, r = cosim(short_scenario, fmu_path=path)
    return setup, path, r


@pytest.fixture(scope="module")
def builtin_jacobi_run(short_scenario, builtin_run):
    """The built-in co-simulation in pcsim's jacobi scheme (the force extrapolated)."""
    from support.cosim import cosim

    return cosim(short_scenario, fmu_path=builtin_run[1], scheme="jacobi")


def _statistics(setup, r):
    from orchestrator.results.stats import contact_statistics

    return contact_statistics(r.col("t_s"), r.col("x_m"), r.col("contact_force_N"),
                              setup.window_m, 20.0)


@pytest.fixture(scope="module")
def catenary_fmu(short_scenario, tmp_path_factory):
    from orchestrator.interop.catenary_fmu import build_catenary_fmu

    return build_catenary_fmu(short_scenario, tmp_path_factory.mktemp("catfmu"))


def _pantograph_start(sc, setup) -> dict:
    return dict(sc.pantograph.parameters, static_force=sc.pantograph.static_force_N,
                head_initial_position=setup.z_head0_m,
                contact_force=sc.pantograph.static_force_N)


def test_catenary_fmu_validates(catenary_fmu):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(catenary_fmu)) == []


def test_catenary_fmu_driven_by_our_master_equals_the_builtin_stepper(
        short_scenario, builtin_run, catenary_fmu):
    from orchestrator.fmi.system import Connection, SystemFMU, run_system

    setup, pan_path, r = builtin_run
    fmus = {"pantograph": SystemFMU.open("pantograph", pan_path,
                                         _pantograph_start(short_scenario, setup)),
            "catenary": SystemFMU.open("catenary", catenary_fmu)}
    try:
        for f in fmus.values():
            f.setup(0.0)
        res = run_system(fmus, [Connection(*c) for c in CONNECTIONS],
                         step_s=short_scenario.simulation.macro_step_s, t_end_s=setup.t_end_s,
                         order=["catenary", "pantograph"],
                         record=[("catenary", "contact_force_end"), ("catenary", "position"),
                                 ("pantograph", "head_displacement")])
    finally:
        for f in fmus.values():
            f.close()
    assert len(res["t_s"]) == len(r.data)
    dF = np.max(np.abs(res["catenary.contact_force_end"] - r.col("contact_force_N")))
    assert dF <= round_off_bound("catenary_fmu_force_N"), dF
    dx = np.max(np.abs(res["catenary.position"] - r.col("x_m")))
    assert dx <= round_off_bound("catenary_fmu_position_m"), dx
    dz = np.max(np.abs(res["pantograph.head_displacement"] - r.col("head_z_m")))
    assert dz <= round_off_bound("catenary_fmu_head_m"), dz
    # a run that loses no contact still moves: the comparison is not between two constants
    assert np.ptp(r.col("contact_force_N")) > 50.0


def test_catenary_fmu_state_get_set_and_serialise(short_scenario, catenary_fmu):
    from fmpy.fmi2 import FMU2Slave  # noqa: F401  (fmpy's slave behind SystemFMU)

    from orchestrator.fmi.system import SystemFMU

    f = SystemFMU.open("catenary", catenary_fmu)
    try:
        f.setup(0.0)
        vz, vF = f.value_reference("head_displacement"), f.value_reference("contact_force_end")
        H = short_scenario.simulation.time_step_s
        z0 = f.get_real([f.value_reference("wire_displacement")])[0] + \
            short_scenario.pantograph.static_force_N / short_scenario.contact.stiffness_N_m

        def run(k0, n):
            out = []
            for k in range(k0, k0 + n):  # a head that rises 2 mm, then holds
                f.set_real([vz], [z0 + 0.002 * min(1.0, k / 100)])
                f.do_step(k * H, H)
                out.append(f.get_real([vF])[0])
            return np.array(out)

        run(0, 50)
        fmu = f._fmu
        state = fmu.getFMUstate()
        blob = fmu.serializeFMUstate(state)
        first = run(50, 150)
        fmu.setFMUstate(state)
        again = run(50, 150)
        restored = fmu.deSerializeFMUstate(blob)
        fmu.setFMUstate(restored)
        third = run(50, 150)
        fmu.freeFMUstate(state)
        fmu.freeFMUstate(restored)
    finally:
        f.close()
    assert np.ptp(first) > 10.0  # the rising head changes the force
    assert np.array_equal(first, again)
    assert np.array_equal(first, third)


@pytest.fixture(scope="module")
def ssp_file(short_scenario, tmp_path_factory):
    from support.ssp import export_valid

    return export_valid(short_scenario, tmp_path_factory.mktemp("ssp") / "paper.ssp")


def test_ssp_run_with_our_master_equals_the_builtin_jacobi_run(builtin_jacobi_run, ssp_file,
                                                               run_cli):
    """Held inputs plus contact_force_next is pcsim's extrapolating jacobi, to round-off."""
    import json

    ref = _statistics(*builtin_jacobi_run)
    code, out, err = run_cli("run", ssp_file, "--json")
    assert code == 0, err
    got = json.loads(out)
    assert got["scheme"] == "jacobi-held"
    for k in ("mean_N", "std_N", "max_N", "min_N"):
        bound = round_off_bound("ssp_jacobi_statistics_N")
        assert abs(got[k] - ref[k]) <= bound, (k, got[k], ref[k])


def test_ssp_in_a_held_input_master_gives_pcsim_runs_answer(builtin_run, ssp_file):
    """The issue's bar: a generic fixed-step master (libcosim; pcsim's jacobi-held where
    libcosim cannot load) within 0.1 % of `pcsim run` (gauss-seidel) in mean and std, where
    handing the pantograph the held mean (contact_force) missed it by 2.6 % in std."""
    from orchestrator.interop.libcosim import available, run_ssp_libcosim
    from orchestrator.interop.ssp import run_ssp

    ref = _statistics(builtin_run[0], builtin_run[2])
    runs = {"jacobi-held": run_ssp(ssp_file, scheme="jacobi-held")}
    if available() is None:
        runs["libcosim"] = run_ssp_libcosim(ssp_file)
    for name, got in runs.items():
        for k in ("mean_N", "std_N"):
            assert abs(got[k] - ref[k]) <= 1e-3 * abs(ref[k]), (name, k, got[k], ref[k])


def test_ssp_package_structure(ssp_file):
    import zipfile

    from orchestrator.interop.ssp import read_ssp

    names = zipfile.ZipFile(ssp_file).namelist()
    assert "SystemStructure.ssd" in names
    assert sum(n.startswith("resources/") and n.endswith(".fmu") for n in names) == 2
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        sysd = read_ssp(ssp_file, tmp)
    assert {c.name for c in sysd.components} == {"pantograph", "catenary"}
    assert {(c.src, c.src_var, c.dst, c.dst_var) for c in sysd.connections} == set(SSP_CONNECTIONS)
    assert all((c.factor, c.offset) == (1.0, 0.0) for c in sysd.connections)
    assert sysd.settings["schemes"] == ["jacobi-held"]
    import xml.etree.ElementTree as ET
    root = ET.fromstring(zipfile.ZipFile(ssp_file).read("SystemStructure.ssd"))
    cat = [c for c in root.iter() if c.tag.endswith("}Component")
           and c.get("name") == "catenary"][0]
    outs = {c.get("name") for c in cat.iter() if c.tag.endswith("}Connector")
            and c.get("kind") == "output"}
    assert {"position", "contact_force_end", "contact_force_next"} <= outs
    assert sysd.settings["macro_step_s"] == 0.001 and sysd.stop_time_s > 1.0


def test_libcosim_runs_the_ssp_like_our_jacobi_held_master(ssp_file):
    _libcosim_or_skip()
    from orchestrator.interop.libcosim import run_ssp_libcosim
    from orchestrator.interop.ssp import run_ssp

    ours = run_ssp(ssp_file, scheme="jacobi-held")
    theirs = run_ssp_libcosim(ssp_file)
    a, b = ours["time_series"], theirs["time_series"]
    dF = np.max(np.abs(a["contact_force_N"][1:] - b["contact_force_N"]))
    assert dF <= round_off_bound("libcosim_force_N"), dF
    # the issue asked for 1 % agreement; the two masters agree to round-off
    for k in ("mean_N", "std_N", "max_N", "min_N"):
        assert abs(theirs[k] - ours[k]) <= round_off_bound("libcosim_statistics_N"), \
            (k, theirs[k], ours[k])


@pytest.mark.parametrize("master", ["fmpy", "libcosim"])
def test_pantograph_fmu_alone_replays_the_cosimulation(short_scenario, builtin_run, master):
    from orchestrator.interop import replay

    if master == "libcosim":
        _libcosim_or_skip()
    setup, pan_path, r = builtin_run
    fn = replay.replay_fmpy if master == "fmpy" else replay.replay_libcosim
    z = fn(pan_path, _pantograph_start(short_scenario, setup), r.col("t_s"),
           r.col("force_to_pantograph_N"))
    ok = np.isfinite(z)
    assert ok[1:].all()
    dz = np.max(np.abs(z[ok] - r.col("head_z_m")[ok]))
    assert dz <= round_off_bound("replay_head_m"), dz
    assert np.ptp(r.col("head_z_m")) > 0.01  # the head really moves


def test_ssp_run_options_are_checked(ssp_file, run_cli):
    code, _, err = run_cli("run", ssp_file, "--set", "simulation.scheme=iterative",
                           "--set", "catenary.n_spans=3")
    assert code == 2
    assert "--set catenary.n_spans: not used by an SSP run" in err
    assert ("--set simulation.scheme=iterative: an FMU system takes gauss-seidel or "
            "jacobi-held") in err
    assert "Traceback" not in err
    # pcsim's extrapolating jacobi is named apart from the held-input one
    code, _, err = run_cli("run", ssp_file, "--set", "simulation.scheme=jacobi")
    assert code == 2 and "'jacobi' is the scenario scheme of pcsim's own master" in err
    # the package's connections are made for a parallel master
    code, _, err = run_cli("run", ssp_file, "--set", "simulation.scheme=gauss-seidel")
    assert code == 2 and "the package's connections are made for jacobi-held" in err
    assert "Traceback" not in err


def test_read_ssp_refuses_escaping_members(tmp_path):
    import zipfile

    from orchestrator.interop.ssp import read_ssp

    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(bad, "w") as zf:
        zf.writestr("SystemStructure.ssd", "<x/>")
        zf.writestr("../evil.txt", "x")
    with pytest.raises(InputError, match="outside the folder the SSP package is extracted to"):
        read_ssp(bad, tmp_path / "out")


def test_catenary_fmu_kernels_compile_once_per_machine(catenary_fmu, tmp_path):
    """The numba cache sits at a path keyed by the bundled sources, not in the host's
    temporary unzip folder: a second process reads it and compiles nothing (numba's own
    cache counts, no timing). Compiles the kernels once (~25 s)."""
    import json
    import os
    import subprocess
    import sys

    from support.paths import ROOT

    env = dict(os.environ, PYTHONPATH=str(ROOT), XDG_CACHE_HOME=str(tmp_path / "cache"))
    probe = ("import json, sys; from orchestrator.interop.catenary_fmu import probe_load; "
             "print(json.dumps(probe_load(sys.argv[1])))")

    def fresh_process():
        res = subprocess.run([sys.executable, "-c", probe, str(catenary_fmu)], env=env,
                             cwd=tmp_path, capture_output=True, text=True)
        assert res.returncode == 0, res.stderr
        return json.loads(res.stdout.strip().splitlines()[-1])

    first = fresh_process()
    stable = tmp_path / "cache" / "pcsim" / "numba"
    assert first["kernels_file"].startswith(str(stable)), first
    assert first["cache_misses"] > 0  # compiled here, the cache being empty
    cached = list(stable.glob("*/pcsim_catenary_fe/__pycache__/kernels.*.nbi"))
    assert cached, sorted(str(p) for p in stable.rglob("*"))
    second = fresh_process()
    assert second["kernels_file"] == first["kernels_file"]
    assert second["cache_misses"] == 0 and second["cache_hits"] > 0, second
