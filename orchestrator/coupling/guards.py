"""Run guards: what stops a run that has gone wrong before it "completes" with a wrong number.

Three things are watched while the master steps (:func:`orchestrator.coupling.run_cosim` and
:func:`orchestrator.coupling.run_monolithic` call :class:`RunGuard`):

- **non-finite values** where they enter: the FMU's head outputs and the catenary's contact
  force and wire displacement under the head every macro step (a few float additions), the
  full FE state every ~0.1 s of simulated time (one pass over ``u``);
- **physical bounds** derived from the scenario (:func:`bounds_for`): a contact force, a
  contact-wire displacement or a head excursion that no pantograph-catenary system can
  reach;
- **energy created by the coupling** (:meth:`RunGuard.coupling_energy`): per macro step
  the work the catenary received through the contact, ``F_mean * dz_cat``, minus the work
  the pantograph gave, ``F_in * dz_fmu`` (``dz_cat``: the head motion the catenary was
  given, ``dz_fmu``: the one the FMU made). A consistent coupling exchanges the same
  energy on both sides up to the extrapolation error; a scheme unstable at its macro step
  (Jacobi at 20 ms) creates energy step after step. The bound is on the energy created
  within any :data:`ENERGY_WINDOW_S` of simulated time, so that it does not grow with the
  length of the run. Measured on the paper scenario (0.25 m elements, spans 3-4, 305
  km/h), energy created in the worst 1 s: Gauss-Seidel 1 ms 0.01 J, 10 ms 1.7 J; Jacobi
  5 ms 0.95 J, 10 ms 163 J (mean force 209 N instead of 145 N), 20 ms 1.1e4 J.

A violation raises :class:`RunDiverged` (a :class:`~catenary_fe.errors.ModelError`) that
names the quantity and gives a hint; the master adds the simulated time and the pantograph
position to it and to any other :class:`~catenary_fe.errors.PcsimError` raised inside its
loop (:func:`locate`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from catenary_fe.errors import InputError, ModelError, PcsimError

__all__ = ["RunDiverged", "NonFiniteValue", "Bounds", "bounds_for", "RunGuard", "locate",
           "STATE_CHECK_INTERVAL_S", "ENERGY_WINDOW_S", "ENERGY_WARN_SHARE"]

# The full FE state is checked for NaN/inf this often (simulated time): the contact force
# and the wire under the head are checked every step, so a non-finite value anywhere else
# (far from the head, where it cannot yet have changed the force) is caught within 0.1 s.
STATE_CHECK_INTERVAL_S = 0.1

# Bounds as multiples of scenario quantities. They sit far above any physical run (the
# paper's 430 km/h run, the worst in the study, peaks at 3 x the static force and a 0.23 m
# uplift) and far below what a divergence reaches within a few steps (Jacobi at 20 ms: 88 x
# the static force within 0.2 s), so they separate the two without judging a valid run.
FORCE_BOUND_X_STATIC = 25.0  # |contact force| beyond 25 x the static force
WIRE_BOUND_X_ENCUMBRANCE = 1.0  # the contact wire cannot rise through the messenger
HEAD_BOUND_X_ENCUMBRANCE = 2.0  # the head cannot move twice the system height
# Energy created by the coupling beyond the work of lifting the static force through the
# encumbrance: no interface error of a consistent scheme comes near it (the extrapolation
# error of Gauss-Seidel at 1 ms creates ~1e-4 J over the paper's run).
ENERGY_BOUND_X_STATIC_ENCUMBRANCE = 1.0
# The window: several periods of the pantograph's modes (1-10 Hz) and of the span passing
# (~0.6 s at 305 km/h), short enough that a stable scheme's slow drift (Gauss-Seidel at
# 10 ms: 1.7 J/s) stays two orders below the bound however long the line.
ENERGY_WINDOW_S = 2.0
# Below the bound but doubtful: a summary warning beyond this share of it (1 J on the
# paper scenario, where the runs above it are those whose std is off by 2.6-18 %).
ENERGY_WARN_SHARE = 0.005

HINT = ("a smaller simulation.macro_step_s, simulation.scheme = \"gauss-seidel\" or "
        "\"iterative\", or a lower simulation.extrapolation_order")


class RunDiverged(ModelError):
    """The run left the physically possible range or its coupling creates energy."""


class NonFiniteValue(ModelError):
    """A NaN or infinity entered the run (FMU output, FE state or contact force)."""


@dataclass(frozen=True)
class Bounds:
    """Limits beyond which a run has diverged (SI units)."""

    force_max_N: float
    wire_max_m: float
    head_excursion_max_m: float
    coupling_energy_max_J: float

    @property
    def as_dict(self) -> dict:
        return {"force_max_N": self.force_max_N, "wire_max_m": self.wire_max_m,
                "head_excursion_max_m": self.head_excursion_max_m,
                "coupling_energy_max_J": self.coupling_energy_max_J}


def bounds_for(static_force_N: float, encumbrance_m: float) -> Bounds:
    """The divergence bounds of a scenario: multiples of its static force and encumbrance."""
    return Bounds(force_max_N=FORCE_BOUND_X_STATIC * static_force_N,
                  wire_max_m=WIRE_BOUND_X_ENCUMBRANCE * encumbrance_m,
                  head_excursion_max_m=HEAD_BOUND_X_ENCUMBRANCE * encumbrance_m,
                  coupling_energy_max_J=ENERGY_BOUND_X_STATIC_ENCUMBRANCE * static_force_N
                  * encumbrance_m)


class RunGuard:
    """Per-step checks of one run (see the module docstring).

    Parameters
    ----------
    bounds : Bounds
        From :func:`bounds_for`.
    z_head0_m : float
        The head's static position (the excursion is measured from it).
    macro_step_s : float
        H, to turn :data:`STATE_CHECK_INTERVAL_S` into a number of steps.
    source : str
        What produces the head outputs, for messages ("the pantograph FMU
        Pantograph3DOF.fmu", "the monolithic pantograph").
    """

    __slots__ = ("bounds", "z0", "state_every", "source", "energy_J", "window_max_J",
                 "_marks", "_n_marks", "_fmax", "_wmax", "_hmax", "_emax")

    def __init__(self, bounds: Bounds, z_head0_m: float, macro_step_s: float,
                 source: str = "the pantograph FMU"):
        self.bounds = bounds
        self.z0 = float(z_head0_m)
        self.state_every = max(1, int(round(STATE_CHECK_INTERVAL_S / macro_step_s)))
        self.source = source
        self.energy_J = 0.0  # created by the coupling since the start (J)
        self.window_max_J = 0.0  # most created within one window so far (J)
        self._n_marks = max(1, int(round(ENERGY_WINDOW_S / STATE_CHECK_INTERVAL_S)))
        self._marks = [0.0]  # energy_J at each periodic check of the last window
        self._fmax, self._wmax = bounds.force_max_N, bounds.wire_max_m
        self._hmax, self._emax = bounds.head_excursion_max_m, bounds.coupling_energy_max_J

    # -- every step: a handful of float operations -----------------------------------------

    def check_step(self, row: np.ndarray) -> None:
        """Check one recorded row (the BASE_COLUMNS of :mod:`orchestrator.coupling`): contact
        force, force handed to the pantograph, head position and velocity, wire under the
        head. The sum is finite exactly when every term is."""
        F, F_in, z, v, w = row[2], row[3], row[4], row[5], row[6]
        if not math.isfinite(F + F_in + z + v + w):
            self._non_finite(F, F_in, z, v, w)
        if abs(F) > self._fmax or abs(F_in) > self._fmax:
            which, val = ("contact force", F) if abs(F) > self._fmax else \
                ("force handed to the pantograph", F_in)
            raise RunDiverged(f"{which} {val:.4g} N exceeds {self._fmax:.4g} N "
                              f"({FORCE_BOUND_X_STATIC:g} x the static force): the run "
                              f"diverged; try {HINT}")
        if abs(w) > self._wmax:
            raise RunDiverged(f"contact wire under the head moved {w:+.3f} m, more than the "
                              f"encumbrance {self._wmax:g} m: the run diverged; try {HINT}")
        if abs(z - self.z0) > self._hmax:
            raise RunDiverged(f"pantograph head moved {z - self.z0:+.3f} m from its static "
                              f"position, more than {self._hmax:g} m ("
                              f"{HEAD_BOUND_X_ENCUMBRANCE:g} x the encumbrance): the run "
                              f"diverged; try {HINT}")

    def coupling_energy(self, dE_J: float) -> None:
        """Add one macro step's energy created at the interface (J); checked periodically."""
        self.energy_J += dE_J

    def _non_finite(self, F, F_in, z, v, w) -> None:
        # The head outputs first: a NaN from the FMU makes the force NaN one step later.
        for name, val, who in (("head_z_m (head displacement)", z, self.source),
                               ("head_v_m_s (head velocity)", v, self.source),
                               ("contact_force_N", F, "the catenary stepper"),
                               ("wire_z_m (contact wire under the head)", w,
                                "the catenary stepper"),
                               ("force_to_pantograph_N", F_in, "the master's extrapolation")):
            if not math.isfinite(val):
                raise NonFiniteValue(f"{who} gave {name} = {val}")
        raise NonFiniteValue("a non-finite value entered the run")  # pragma: no cover

    # -- every STATE_CHECK_INTERVAL_S ------------------------------------------------------

    def check_state(self, u: np.ndarray) -> None:
        """The whole FE displacement vector is finite (a dot product: NaN/inf propagate),
        and the energy the coupling created within the last window is under the bound."""
        marks = self._marks
        e = self.energy_J
        created = e - marks[0]
        if created > self.window_max_J:
            self.window_max_J = created
        if created > self._emax:
            raise RunDiverged(f"the coupling created {created:.4g} J of energy within "
                              f"{ENERGY_WINDOW_S:g} s, more than {self._emax:.4g} J (the "
                              f"static force lifted through the encumbrance): the scheme is "
                              f"unstable at this macro step; try {HINT}")
        marks.append(e)
        if len(marks) > self._n_marks:
            del marks[0]
        with np.errstate(over="ignore", invalid="ignore"):
            norm2 = float(np.dot(u, u))
        if not math.isfinite(norm2):
            bad = np.flatnonzero(~np.isfinite(u))
            if bad.size:
                raise NonFiniteValue(f"the catenary stepper's state is not finite "
                                     f"({bad.size} of {u.size} DOFs, first DOF {bad[0]})")
            raise RunDiverged(f"the catenary stepper's state overflows (|u| beyond 1e154 m): "
                              f"the run diverged; try {HINT}")


def locate(exc: PcsimError, t_s: float, x_m: float, step_s: float | None = None) -> PcsimError:
    """Add the simulated time and the pantograph position to an error raised in a run loop,
    in place (same class, same traceback); ``exc.t_s`` and ``exc.x_m`` record them (the
    start of the macro step ``step_s`` long that failed). An error already located is left
    as it is."""
    if getattr(exc, "t_s", None) is not None:
        return exc
    span = f"-{t_s + step_s:.4f}" if step_s else ""
    where = f"at t = {t_s:.4f}{span} s, pantograph at x = {x_m:.2f} m"
    exc.t_s, exc.x_m = float(t_s), float(x_m)
    if isinstance(exc, InputError):
        exc.problems = [f"{p} ({where})" for p in exc.problems]
        exc.args = ("\n".join(exc.problems),)
    else:
        text = str(exc)
        exc.args = (f"{text} ({where})" if text else where,)
    return exc
