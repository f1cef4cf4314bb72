"""The Dask cluster a map runs on: an embedded local one, or an existing one by address.

Local by default: one single-threaded *process* worker per core. FMUs hold the GIL, so
threads would not run two points at once, and a process keeps an FMU that crashes from
taking more than its own worker down (the nanny starts a new one).
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
from collections.abc import Iterator

from catenary_fe.errors import InputError

# A point whose worker dies is reported as failed at once, not tried on more workers (Dask's
# default, 3 retries, lets a crashing FMU take four workers down). Safe here because the map
# never gives a single-threaded local worker more than one point at a time, so only the
# point that was running dies with it; re-running the sweep retries failed points.
LOCAL_ALLOWED_FAILURES = 0
# How long to wait for an existing cluster's scheduler to answer, and for a first worker.
CONNECT_TIMEOUT_S = 20
WORKER_WAIT_S = 60

PROBE_S = 5.0  # how long a scheduler has to send its handshake when probed

_ADDRESS = re.compile(r"^(tcp|tls|ucx|ws|wss)://[^\s/:]+(:\d+)?$")


def check_scheduler_address(address: str, option: str = "--scheduler") -> None:
    """An InputError unless ``address`` looks like ``tcp://host:port``."""
    if not _ADDRESS.match(address):
        raise InputError(f"{option} {address}: not a Dask scheduler address such as "
                         "tcp://127.0.0.1:8786")


def check_workers(workers: int | None, option: str = "--workers") -> None:
    if workers is not None and workers < 0:
        raise InputError(f"{option}: must be >= 0 (0 = in this process, no cluster), "
                         f"got {workers}")


def default_workers() -> int:
    """One worker per core of this machine."""
    return max(1, os.cpu_count() or 1)


def probe_scheduler(address: str, option: str = "--scheduler",
                    timeout_s: float = PROBE_S) -> None:
    """Check that a Dask scheduler answers at a ``tcp://`` address before Dask's client
    talks to it: an InputError saying what is there instead (nothing listening, no answer,
    an HTTP server, other bytes). A Dask scheduler sends its handshake first, a frame count
    as a little-endian 64-bit integer; read as such, an HTTP reply's bytes are the "3.07
    EiB" Dask's client once tried to allocate."""
    import socket

    m = re.match(r"^tcp://([^\s/:]+)(?::(\d+))?$", address)
    if not m:
        return  # tls://, ucx://...: left to Dask
    host, port = m.group(1), int(m.group(2) or 8786)
    where = f"{option} {address}"
    try:
        sock = socket.create_connection((host, port), timeout=min(timeout_s, CONNECT_TIMEOUT_S))
    except OSError as exc:
        raise InputError(f"{where}: cannot connect ({exc.strerror or exc}); is a Dask "
                         f"scheduler running there ('dask scheduler --port {port}')?") from None
    with sock:
        sock.settimeout(timeout_s)
        try:
            head = sock.recv(64)
        except TimeoutError:
            head = None
        except OSError as exc:
            raise InputError(f"{where}: the connection failed ({exc.strerror or exc})") from None
        if head and len(head) >= 8 and 0 < int.from_bytes(head[:8], "little") < 1000:
            return  # a frame count: Dask's handshake
        if head is None:  # silent: something that waits for its client to speak first
            try:
                sock.sendall(b"GET / HTTP/1.0\r\nHost: " + host.encode() + b"\r\n\r\n")
                head = sock.recv(64)
            except OSError:
                head = b""
            if head.startswith(b"HTTP/"):
                status = head.split(b"\r\n", 1)[0].decode("latin-1")
                raise InputError(f"{where}: an HTTP server answered ({status}), not a Dask "
                                 "scheduler; give the scheduler's address (tcp://HOST:8786 "
                                 "by default; the dashboard's HTTP port is another one)")
            raise InputError(f"{where}: a server there sent nothing for {timeout_s:g} s, as "
                             "a Dask scheduler would at once; it is not one")
        raise InputError(f"{where}: a server there answered {head[:24]!r}, not the "
                         "handshake of a Dask scheduler")


@contextlib.contextmanager
def open_client(scheduler: str | None = None, workers: int | None = None,
                worker_wait_s: float | None = None) -> Iterator:
    """A ``distributed.Client``: connected to ``scheduler`` if given, else to a new local
    cluster of ``workers`` (default: one per core) single-threaded process workers, closed
    (workers and all) on exit."""
    import dask
    from distributed import Client, LocalCluster

    if scheduler is not None:
        check_scheduler_address(scheduler)
        probe_scheduler(scheduler)
        try:
            client = Client(scheduler, timeout=f"{CONNECT_TIMEOUT_S}s")
        except (OSError, TimeoutError) as exc:
            raise InputError(f"--scheduler {scheduler}: cannot connect to a Dask scheduler "
                             f"there ({exc})") from None
        try:
            wait_s = WORKER_WAIT_S if worker_wait_s is None else worker_wait_s
            try:
                client.wait_for_workers(1, timeout=wait_s)
            except TimeoutError:
                raise InputError(f"--scheduler {scheduler}: no worker joined the scheduler "
                                 f"within {wait_s:g} s; start one with 'dask worker "
                                 f"{scheduler} --nthreads 1'") from None
            yield client
        finally:
            client.close()
        return

    n = default_workers() if workers is None else workers
    # BLAS threads would fight over the cores the workers already fill (cli.py sets the same
    # for this process); children inherit the environment at spawn.
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    with dask.config.set({"distributed.scheduler.allowed-failures": LOCAL_ALLOWED_FAILURES}):
        with _sigint_ignored():  # the first workers start ignoring it (worker_setup.py)
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                   dashboard_address="127.0.0.1:0", host="127.0.0.1",
                                   scheduler_kwargs={"dashboard": False},
                                   preload=["orchestrator.distributed.worker_setup"],
                                   silence_logs=logging.CRITICAL)
        with cluster, Client(cluster) as client:
            # spawned workers get this process's sys.path, so they import the same code
            yield client


@contextlib.contextmanager
def _sigint_ignored() -> Iterator[None]:
    """SIGINT ignored while the first workers are spawned: an ignored signal stays ignored
    in the child, so they never print a KeyboardInterrupt of their own (restarted ones are
    covered by worker_setup.py). The price: a Ctrl-C in the second or two of start-up is
    dropped; the next one, once points run, stops the sweep."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
