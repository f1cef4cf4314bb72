"""The error of a failed FMU: :class:`FmuError` names the FMI function, its status, the
simulation time and what the FMU logged; :func:`nonfinite_output` is the one for an output
that is NaN or infinite although the FMU reported no error."""

from __future__ import annotations

from pathlib import Path

from catenary_fe.errors import PcsimError

_STATUS = ["ok", "warning", "discard", "error", "fatal", "pending"]


class FmuError(PcsimError):
    """An FMI call failed, an FMU output is unusable, or the FMU process failed.

    Attributes
    ----------
    path : Path
        The FMU file.
    function : str
        The FMI function, e.g. ``"fmi2DoStep"``.
    status : int
        The FMI status it returned (3 = error, 4 = fatal; -1 if it returned no status, e.g.
        because the FMU process died or the call timed out).
    time_s : float
        Simulation time of the call (s): the start of the step for ``fmi2DoStep``, the FMU's
        current time otherwise.
    fmu_log : list[str]
        What the FMU logged with status warning or worse just before.
    variable : str or None
        The FMU variable concerned, when there is one (e.g. a non-finite output).
    role : str or None
        Its mapping key, e.g. ``"pantograph.mapping.head_displacement"``.
    """

    def __init__(self, path: Path, function: str, status: int, time_s: float,
                 fmu_log: list[str] | None = None, detail: str = "", *,
                 variable: str | None = None, role: str | None = None,
                 message: str | None = None):
        self.path, self.function, self.status, self.time_s = Path(path), function, status, time_s
        self.fmu_log = list(fmu_log or [])
        self.variable, self.role = variable, role
        if message is None:
            label = _STATUS[status] if 0 <= status < len(_STATUS) else "no status"
            message = f"{function} failed with status {status} ({label}) at " \
                      f"t = {time_s:.9g} s"
            if detail:
                message += f": {detail}"
        msg = f"{self.path.name}: {message}"
        if self.fmu_log:
            msg += "; the FMU logged: " + " | ".join(self.fmu_log)
        self.message = message
        super().__init__(msg)


def nonfinite_output(path: Path, variable: str, role: str, value: float, time_s: float,
                     fmu_log: list[str] | None = None) -> FmuError:
    """The error for an FMU output that is NaN or infinite (read with status OK)."""
    return FmuError(path, "fmi2GetReal", 0, time_s, fmu_log, variable=variable, role=role,
                    message=f"output '{variable}' ({role}) is {value!r} at t = {time_s:.9g} s; "
                            f"the FMU reported no error, so its model diverged or failed "
                            f"silently")

