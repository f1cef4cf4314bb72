"""The wire format between pcsim and its FMU child process.

Two pipes, one each way, so that whatever the FMU prints cannot corrupt the protocol (the
child's stdout and stderr go to a log file instead). Every per-step message is one fixed-size
binary record; JSON is used only for the one set-up message and for errors:

- request: ``op`` (uint8), 7 pad bytes, three float64 ``a, b, c`` (32 bytes);
- reply: ``code`` (uint8), 7 pad bytes, three float64 (32 bytes); a reply with code
  ``ERR`` is followed by a uint32 length and that many bytes of UTF-8 JSON describing the
  exception.

Operations (arguments in SI units, except ``SET_REAL`` and ``GET_REAL``, which are in the
FMU's own; the child's :class:`~orchestrator.fmi.checked.CoSimFMU` converts):

========== ======================================= ==========================
op         request a, b, c                         reply values
========== ======================================= ==========================
STEP       F (N) if ``STEP_F``, t (s), h (s)       head z (m), v (m/s)
FORCE      F (N)                                   -
HEAD       -                                       head z (m), v (m/s)
SET_REAL   value reference, value                  -
GET_REAL   value reference                         value
GET_STATE  -                                       state id
SET_STATE  state id                                -
FREE_STATE state id                                -
CLOSE      -                                       -
========== ======================================= ==========================

``STEP_F`` sets the contact force and steps in one round trip; the master always sets the
force right before a step, so a macro step costs one round trip (the head values come back
with it). ``FORCE`` sets the contact force alone, for a call that must see it before the
step (an effect reading an output or setting an input in between).
"""

from __future__ import annotations

import json
import os
import struct

REQ = struct.Struct("<B7xddd")
REP = struct.Struct("<B7xddd")
LEN = struct.Struct("<I")

# requests
(STEP, STEP_F, HEAD, GET_STATE, SET_STATE, FREE_STATE, CLOSE, SETUP, FORCE, SET_REAL,
 GET_REAL) = range(1, 12)
OP_NAMES = {STEP: "fmi2DoStep", STEP_F: "fmi2DoStep", HEAD: "fmi2GetReal",
            GET_STATE: "fmi2GetFMUstate", SET_STATE: "fmi2SetFMUstate",
            FREE_STATE: "fmi2FreeFMUstate", CLOSE: "fmi2Terminate",
            SETUP: "fmi2Instantiate/initialisation", FORCE: "fmi2SetReal",
            SET_REAL: "fmi2SetReal", GET_REAL: "fmi2GetReal"}
#: The same for an FMI 3.0 FMU: the names its errors carry.
OP_NAMES3 = {op: name.replace("fmi2", "fmi3").replace("SetReal", "SetFloat64")
             .replace("GetReal", "GetFloat64").replace("FMUstate", "FMUState")
             .replace("Instantiate/", "InstantiateCoSimulation/")
             for op, name in OP_NAMES.items()}
# replies
OK, ERR, READY = 0, 1, 2

MAX_JSON = 1 << 24  # an error or set-up message is a few kB; more means a broken stream


class Closed(Exception):
    """The other end closed its pipe (process gone)."""


def read_exact(fd: int, n: int) -> bytes:
    """Exactly ``n`` bytes from ``fd`` (blocking); :class:`Closed` at end of file."""
    buf = os.read(fd, n)
    if len(buf) == n:
        return buf
    parts = [buf]
    got = len(buf)
    while got < n:
        if not buf:
            raise Closed()
        buf = os.read(fd, n - got)
        parts.append(buf)
        got += len(buf)
    return b"".join(parts)


def write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        n = os.write(fd, view)
        view = view[n:]


def encode_json(obj) -> bytes:
    data = json.dumps(obj).encode("utf-8")
    return LEN.pack(len(data)) + data


def read_json(fd: int):
    (n,) = LEN.unpack(read_exact(fd, LEN.size))
    if n > MAX_JSON:
        raise ValueError(f"message of {n} bytes")
    return json.loads(read_exact(fd, n).decode("utf-8"))
