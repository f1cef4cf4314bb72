"""`pcsim sweep` on Dask: the same numbers as serial runs, resume, an external cluster, crashes.

Tiny runs (0.25 m elements, 0.2 s settling and ramp, the window is span 2): each takes a
second or two, so the sweeps here are about the machinery, not the physics.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from catenary_fe.errors import InputError
from orchestrator.results.stats import STAT_KEYS
from orchestrator.scenario import apply_overrides
from orchestrator.workflows.sweep import (
    SPEED_KEY,
    parse_speeds,
    parse_sweep_sets,
    run_sweep,
    sweep_identity,
)

ROOT = Path(__file__).resolve().parents[1]
TINY_SET = {"catenary.element_length_m": 0.25, "simulation.settle_s": 0.2,
            "simulation.ramp_s": 0.2, "simulation.eval_first_span": 2,
            "simulation.eval_last_span": 2, "output.plots": False}
TINY = [a for k, v in TINY_SET.items() for a in ("--set", f"{k}={str(v).lower()}")]


@pytest.fixture(scope="module")
def tiny(paper_scenario):
    return apply_overrides(paper_scenario, TINY_SET)


def _env():
    """A child process that imports this source tree, not another installed copy."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"]
                                     if env.get("PYTHONPATH") else "")
    env["OPENBLAS_NUM_THREADS"] = "1"
    # the built-in FMU this process uses, not a build of its own in the user cache (the
    # child runs outside the checkout): resuming compares the FMU's sha256
    from pantograph_fmu.build import FMU_DIR_ENV, builtin_fmu_dir

    env[FMU_DIR_ENV] = str(builtin_fmu_dir())
    return env


# --------------------------------------------------------------------------- the axes

def test_speed_lists_and_ranges():
    assert parse_speeds(["250:430:20"]) == [250.0 + 20 * k for k in range(10)]
    assert parse_speeds(["300,350", "400"]) == [300.0, 350.0, 400.0]
    # a range whose step does not land on STOP stops before it; steps from a counter
    assert parse_speeds(["0.1:0.35:0.1"]) == [0.1, 0.2, 0.3]


def test_set_values_split_into_fixed_and_swept():
    fixed, axes = parse_sweep_sets(["simulation.time_step_s=0.0005",
                                    "pantograph.static_force_N=120,145",
                                    'name="a,b"', "catenary.dropper_x_m=[1, 2],[3, 4]"])
    assert fixed == {"simulation.time_step_s": 0.0005, "name": "a,b"}
    assert axes == [("pantograph.static_force_N", [120, 145]),
                    ("catenary.dropper_x_m", [[1, 2], [3, 4]])]


@pytest.mark.parametrize("args, needle", [
    (["--speeds", "300", "0"], "--speeds: each speed must be"),
    (["--speeds", "400:300:10"], "--speeds 400:300:10"),
    (["--speeds", "fast"], "--speeds fast"),
    (["--speeds", "300,300"], "given twice"),
    (["--speeds", "300", "--set", "simulation.speed_kmh=300,310"], "give the speeds once"),
    (["--speeds", "300", "--set", "simulation.time_step_s=0.001,-1"],
     "--set simulation.time_step_s=-1"),
    (["--speeds", "300", "--set", "simulation.nope=1,2"], "simulation.nope"),
    (["--speeds", "300", "--workers", "-1"], "--workers"),
    (["--speeds", "300", "--set", "pantograph.parameters.mass1=5.0,6.0"],
     "pantograph.parameters.mass1: the FMU has no variable 'mass1'"),
    (["--speeds", "300", "--scheduler", "localhost"], "--scheduler localhost"),
])
def test_bad_sweeps_are_refused_before_anything_runs(run_cli, tmp_path, args, needle):
    code, _, err = run_cli("sweep", *args, "--out", tmp_path / "s")
    assert code == 2 and needle in err, err
    assert "Traceback" not in err
    assert not (tmp_path / "s").exists()


def test_workers_and_scheduler_exclude_each_other(run_cli):
    with pytest.raises(SystemExit) as exc:
        run_cli("sweep", "--speeds", "300", "--workers", "2", "--scheduler",
                "tcp://127.0.0.1:1")
    assert exc.value.code == 2


def test_another_sweep_in_the_same_folder_is_refused(tiny, tmp_path):
    (tmp_path / "sweep.json").write_text(json.dumps({"identity": "0123", "points": []}))
    with pytest.raises(InputError, match="another scenario"):
        run_sweep(tiny, [(SPEED_KEY, [300.0])], out_dir=tmp_path, workers=0)


# --------------------------------------------------------------------------- the runs

@pytest.mark.slow
def test_ctrl_c_keeps_finished_points_and_the_rerun_runs_only_the_missing(tiny, tmp_path):
    import psutil

    out = tmp_path / "s"
    cmd = [sys.executable, "-m", "orchestrator.cli", "sweep",
           str(ROOT / "scenarios" / "paper.toml"), *TINY, "--speeds", "280,300",
           "--workers", "1", "--out", str(out)]
    # its own process group, so the SIGINT below reaches it and its workers, as Ctrl-C does
    proc = subprocess.Popen(cmd, cwd=tmp_path, env=_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    children = []
    try:
        t0 = time.monotonic()
        while time.monotonic() - t0 < 120:
            if proc.poll() is not None:
                break
            children = children or psutil.Process(proc.pid).children(recursive=True)
            csv = out / "sweep.csv"
            if csv.is_file() and len(csv.read_text().splitlines()) > 1:
                break
            time.sleep(0.1)
        assert proc.poll() is None, proc.communicate()
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "resumes the sweep" in err and "Traceback" not in err, err
    stored = json.loads((out / "sweep.json").read_text())["points"]
    done = [p for p in stored if p["status"] == "completed"]
    assert len(done) == 1  # the second point was running
    # the cluster went down with the sweep: no worker process left behind
    _, alive = psutil.wait_procs(children, timeout=30)
    assert not alive, alive
    r = run_sweep(tiny, [(SPEED_KEY, [280.0, 300.0])], out_dir=out, workers=0)
    assert r["resumed"] == 1 and r["ran"] == 1
    assert all(x["status"] == "completed" for x in r["runs"])
    again = {x["key"]: x for x in r["runs"] if x["resumed"]}
    assert {p["key"]: p["run_dir"] for p in done} == {k: x["run_dir"] for k, x in again.items()}
    assert len((out / "sweep.csv").read_text().splitlines()) == 3


def _crashing_c_fmu(tmp_path, monkeypatch) -> Path:
    """The vendor-style C FMU, calling abort() once a run with a static force above 150 N
    is 0.05 s in: a vendor binary that takes its host process down."""
    from pantograph_fmu import vendor

    src = vendor.C_MODEL.read_text()  # the step is in the model both FMI APIs share
    anchor = "    inst->s.time = currentCommunicationPoint + h;\n"
    assert anchor in src
    src = src.replace(anchor, "    if (inst->s.p[P_F_STATIC] > 0.15 && inst->s.time > 0.05) "
                      "abort();\n" + anchor)
    patched = tmp_path / "c" / vendor.C_MODEL.name
    patched.parent.mkdir()
    patched.write_text(src)
    monkeypatch.setattr(vendor, "C_MODEL", patched)
    return vendor.build_c_fmu("c3dof", tmp_path / "fmu")


@pytest.mark.slow
def test_two_worker_cluster_gives_serial_numbers_and_outlives_a_crashing_fmu(tmp_path,
                                                                              monkeypatch):
    from orchestrator.run import execute_run
    from orchestrator.scenario import load_scenario, scenario_table

    fmu = _crashing_c_fmu(tmp_path, monkeypatch)
    vendor = load_scenario(ROOT / "scenarios" / "vendor_c3dof.toml")
    pan = scenario_table(vendor)["pantograph"]
    # another FMU drops the scenario's mapping and parameters (they belong to the FMU named);
    # this one has the vendor FMU's interface, so they are given again with it
    base = apply_overrides(vendor, dict(TINY_SET, **{
        "pantograph.fmu": str(fmu), "pantograph.mapping": pan["mapping"],
        "pantograph.parameters": pan["parameters"]}))
    r = run_sweep(base, [("pantograph.static_force_N", [130.0, 140.0, 160.0]),
                         (SPEED_KEY, [300.0])], out_dir=tmp_path / "c", workers=2)
    ok, ok2, bad = rows = r["runs"]
    assert [x["values"]["pantograph.static_force_N"] for x in rows] == [130.0, 140.0, 160.0]
    # the 160 N point took its worker down; it is reported and the sweep finished
    assert bad["status"] == "failed" and "worker process died" in bad["error"], bad
    assert r["failed"] == 1 and "worker process died" in (tmp_path / "c" / "sweep.csv"
                                                          ).read_text()
    for x in (ok, ok2):
        assert x["status"] == "completed", x
        assert x["worker"].split(":")[1] != str(os.getpid())
        sc = apply_overrides(base, {"pantograph.static_force_N": x["values"][
            "pantograph.static_force_N"]})
        ref = execute_run(sc, speed_kmh=300.0, out_parent=tmp_path / "serial",
                          show_progress=False)
        assert {k: x[k] for k in STAT_KEYS} == {k: ref[k] for k in STAT_KEYS}
        assert Path(x["run_dir"], "summary.json").is_file()
    on_disk = json.loads((tmp_path / "c" / "sweep.json").read_text())
    assert [p.get("mean_N") for p in on_disk["points"]] == [x.get("mean_N") for x in rows]
    csv = (tmp_path / "c" / "sweep.csv").read_text().splitlines()
    assert len(csv) == 4 and csv[0].startswith(
        "point,pantograph.static_force_N,simulation.speed_kmh,status,mean_N")
    assert (tmp_path / "c" / "sweep.png").is_file()


@pytest.mark.slow
def test_sweep_and_identify_on_a_dask_scheduler_and_worker_on_loopback(tmp_path, run_cli):
    sched_file = tmp_path / "scheduler.json"
    procs = [subprocess.Popen(
        [sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1", "--port", "0",
         "--no-dashboard", "--scheduler-file", str(sched_file)],
        cwd=tmp_path, env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        t0 = time.monotonic()
        while not sched_file.is_file() and time.monotonic() - t0 < 60:
            time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        procs.append(subprocess.Popen(
            [sys.executable, "-m", "dask", "worker", address, "--nthreads", "1",
             "--nworkers", "1", "--no-nanny", "--host", "127.0.0.1", "--no-dashboard"],
            cwd=tmp_path, env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        code, out, err = run_cli("sweep", *TINY, "--speeds", "300,340", "--scheduler",
                                 address, "--out", tmp_path / "s", "--json")
        assert code == 0, err
        r = json.loads(out)
        assert [x["status"] for x in r["runs"]] == ["completed", "completed"]
        pids = {x["worker"].split(":")[1] for x in r["runs"]}
        assert len(pids) == 1 and str(os.getpid()) not in pids  # the one external worker
        assert r["runs"][1]["fmu_reused"]
        # the identification's design runs go through the same mechanism
        from pantograph_fmu import identify as idf

        code, out, err = run_cli("identify", "--scheduler", address, "--json")
        assert code == 0, err
        here = [idf._point(xc) for xc in idf.ccd_design()]
        assert [{k: d[k] for k in here[0]} for d in json.loads(out)["design"]] == here
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()


def test_unreachable_scheduler_is_an_input_error(run_cli, tmp_path, monkeypatch):
    from orchestrator.distributed import cluster

    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT_S", 2)
    code, _, err = run_cli("sweep", *TINY, "--speeds", "300", "--scheduler",
                           "tcp://127.0.0.1:9", "--out", tmp_path / "s")
    assert code == 2 and "--scheduler tcp://127.0.0.1:9: cannot connect" in err, err


def test_a_sweep_without_the_convergence_check_is_not_resumed_with_it(tiny, tmp_path):
    """The halved-step check adds to every row, so it is part of a sweep's identity: a
    folder swept without it is refused to the same sweep with it, before anything runs."""
    plain = sweep_identity(tiny, reference=False, fmu_override=None, check_convergence=False)
    (tmp_path / "sweep.json").write_text(json.dumps({"identity": plain, "points": []}))
    with pytest.raises(InputError, match="holds a sweep of another scenario or other options"):
        run_sweep(tiny, [(SPEED_KEY, [300.0])], out_dir=tmp_path, workers=0,
                  check_convergence=True)
    assert [p.name for p in tmp_path.iterdir()] == ["sweep.json"]


@pytest.mark.slow
def test_check_convergence_adds_the_verdict_of_a_halved_step(tiny, tmp_path):
    """The sweep's --check-convergence: each point also runs at half the time and macro
    step (orchestrator.results.convergence.halved_step) and its row carries compare_statistics'
    verdict, which agrees with comparing the two run folders' summaries directly."""
    from orchestrator.results.convergence import compare_statistics

    r = run_sweep(tiny, [(SPEED_KEY, [300.0])], out_dir=tmp_path, workers=0,
                  check_convergence=True)
    (x,) = r["runs"]
    conv = x["convergence"]
    dt = tiny.simulation.time_step_s
    assert conv["time_step_s"] == [dt, dt / 2]
    coarse = json.loads(Path(x["run_dir"], "summary.json").read_text())
    fine = json.loads(Path(x["fine_run_dir"], "summary.json").read_text())
    assert fine["time_step_s"] == dt / 2
    again = compare_statistics(coarse, fine)
    assert x["converged"] is again["converged"] is conv["converged"]
    assert conv["statistics"]["std_N"]["change"] == pytest.approx(fine["std_N"] -
                                                                   coarse["std_N"])
    assert "converged" in (tmp_path / "sweep.csv").read_text().splitlines()[0]
