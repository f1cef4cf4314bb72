"""The generic map (orchestrator.distributed) in this process, and the worker's FMU pool."""

import numpy as np
import pytest

from catenary_fe.errors import InputError, PcsimError
from orchestrator.distributed import FmuPool, map_points, map_values


def _square(x):
    if x == 3:
        raise ValueError("three is not allowed")
    return {"x": x, "y": x * x}


def test_map_points_in_process_keeps_order_and_reports_failures():
    seen = []
    res = map_points(_square, [5, 3, 1], workers=0, on_result=lambda r: seen.append(r.index))
    assert seen == [0, 1, 2]
    assert [r.ok for r in res] == [True, False, True]
    assert res[0].value == {"x": 5, "y": 25} and res[2].value["y"] == 1
    assert "ValueError: three is not allowed" in res[1].error and "_square" in res[1].error
    with pytest.raises(PcsimError, match="1 of 3 cases failed: case 2: ValueError"):
        map_values(_square, [5, 3, 1], workers=0, what="case")
    assert map_values(_square, [], workers=0) == []


def _drive(fmu, F0_N, n=400):
    fmu.setup(0.0, F0_N, 0.01)
    out = []
    for k in range(n):
        fmu.set_contact_force(F0_N + 30.0 * np.sin(0.02 * k))
        fmu.do_step(k * 1e-3, 1e-3)
        out.append(fmu.head())
    return np.array(out)


@pytest.mark.parametrize("which", ["pythonfmu", "c3dof"])
def test_pooled_fmu_after_reset_runs_exactly_as_a_fresh_one(which, request, vendor_mapping):
    from orchestrator.fmi.checked import CoSimFMU
    from orchestrator.scenario import FmuMapping

    if which == "pythonfmu":
        from orchestrator.fmi.builtin import ensure_builtin

        path, mapping = ensure_builtin("Pantograph3DOF"), FmuMapping()
        p1, p2 = {"m1": 7.0}, {"m1": 5.0, "c1": 40.0}
    else:
        path, mapping = request.getfixturevalue("c3dof_fmu"), vendor_mapping
        p1, p2 = {"panto.m1": 7.0}, {"panto.m1": 5.0}
    pool = FmuPool()
    a = pool.acquire(path, mapping, p1)
    first = _drive(a, 145.0)
    pool.release(a)
    b = pool.acquire(path, mapping, p2)  # the same instance, reset, new parameters
    assert b is a and pool.reused == 1 and pool.opened == 1
    reused = _drive(b, 160.0)
    pool.release(b)
    with CoSimFMU.open(path, mapping, p2) as fresh:
        assert np.array_equal(reused, _drive(fresh, 160.0))
    assert not np.array_equal(first, reused)
    # an unknown parameter name is checked on reuse too, and the FMU stays in the pool
    with pytest.raises(PcsimError, match="no variable 'nope'"):
        pool.acquire(path, mapping, {"nope": 1.0})
    c = pool.acquire(path, mapping, p1)
    assert c is a
    c.close()  # a closed FMU is not handed out again
    pool.release(c)
    d = pool.acquire(path, mapping, p1)
    assert d is not a and pool.opened == 2
    pool.release(d)
    pool.close_all()


# ------------------------------------------------------------- clusters that are not there

def test_a_scheduler_address_that_is_an_http_server_says_so(run_cli, tmp_path):
    """--scheduler at an HTTP server hung for minutes or tried to allocate 3.07 EiB: probed
    with a timeout, it is one line saying an HTTP server answered, exit 2."""
    import http.server
    import threading
    import time

    class Quiet(http.server.SimpleHTTPRequestHandler):
        def log_message(self, *args):  # the server's own log would go to this stderr
            pass

    class Server(http.server.HTTPServer):
        def handle_error(self, *args):  # pcsim hangs up after the status line: fine
            pass

    srv = Server(("127.0.0.1", 0), Quiet)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    addr = f"tcp://127.0.0.1:{srv.server_address[1]}"
    try:
        t = time.monotonic()
        code, out, err = run_cli("sweep", "--speeds", "300", "--element-length", "0.25",
                                 "--scheduler", addr, "--out", tmp_path / "s")
        took = time.monotonic() - t
    finally:
        srv.shutdown()
        srv.server_close()
    assert code == 2 and "Traceback" not in err, err
    (line,) = err.splitlines()
    assert f"--scheduler {addr}: an HTTP server answered (HTTP/1.0 200 OK)" in line
    assert took < 30


def test_nothing_listening_at_the_scheduler_address_says_so():
    import socket

    from orchestrator.distributed.cluster import probe_scheduler

    with socket.socket() as s:  # a port nobody listens on: bound, never listening
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        with pytest.raises(InputError, match="cannot connect .*is a Dask scheduler running"):
            probe_scheduler(f"tcp://127.0.0.1:{port}")


def test_the_only_worker_dying_is_said_and_times_out(tmp_path, capsys):
    """An external cluster (a scheduler and one worker without a nanny, as separate
    processes); the worker is killed while it runs a point: stderr says the cluster has no
    worker left, and after --worker-wait (3 s here) the map stops with a clear error."""
    import json as _json
    import os
    import signal
    import subprocess
    import sys
    import time

    from orchestrator.distributed import iter_points

    sfile = tmp_path / "scheduler.json"
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler",
                               "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                               "--scheduler-file", str(sfile)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        for _ in range(300):
            if sfile.exists() and sfile.stat().st_size:
                break
            time.sleep(0.1)
        addr = _json.loads(sfile.read_text())["address"]
        worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", addr,
                                   "--no-nanny", "--nthreads", "1", "--no-dashboard"],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        procs.append(worker)

        def kill_when_running(prog):
            if prog.running and worker.poll() is None:
                time.sleep(1.0)  # the point reaches the worker
                os.kill(worker.pid, signal.SIGKILL)
                worker.wait()

        t = time.monotonic()
        with pytest.raises(PcsimError) as ei:
            list(iter_points(time.sleep, [60.0], scheduler=addr, worker_wait_s=3.0,
                             on_progress=kill_when_running))
        took = time.monotonic() - t
        err = capsys.readouterr().err
        assert f"the cluster at {addr} has no worker left" in err
        assert "waiting up to 3 s for one to join" in err
        assert f"--scheduler {addr}: no worker for 3 s, 1 points not finished" in str(ei.value)
        assert 3.0 < took < 40
    finally:
        for p in procs:
            p.kill()
            p.wait()


@pytest.mark.parametrize("argv", [["identify"], ["validate", "--case", "paper"]])
def test_every_command_with_a_scheduler_honours_worker_wait(tmp_path, capsys, argv):
    """identify and validate, like sweep, take --worker-wait: on a scheduler with no worker
    they stop after the time given (2 s here, against the 60 s default) with one error that
    names it, exit code 2."""
    import json as _json
    import subprocess
    import sys
    import time

    from orchestrator.cli.app import main

    sfile = tmp_path / "scheduler.json"
    sched = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler",
                              "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                              "--scheduler-file", str(sfile)],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        for _ in range(300):
            if sfile.exists() and sfile.stat().st_size:
                break
            time.sleep(0.1)
        addr = _json.loads(sfile.read_text())["address"]
        extra = ["--out", str(tmp_path / "out")] if argv[0] == "validate" else []
        t = time.monotonic()
        rc = main([*argv, *extra, "--scheduler", addr, "--worker-wait", "2"])
        took = time.monotonic() - t
        err = capsys.readouterr().err
        assert rc == 2
        assert "within 2 s" in err and "Traceback" not in err
        assert took < 45
    finally:
        sched.kill()
        sched.wait()
