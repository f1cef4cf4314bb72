"""The co-simulation master: a pantograph FMU coupled to the FE catenary at fixed macro steps.

In the style of Ambrosio and Rauter's FE/multibody co-simulation, the catenary and the
pantograph exchange contact force and pan-head motion every macro step ``H``:

- **gauss-seidel** (sequential, the default): the catenary advances first over ``H`` with its
  own sub-steps ``dt``, evaluating the penalty contact against the pan-head motion
  *extrapolated* (order 0, 1 or 2) from the FMU's past outputs; the FMU then advances over
  the same step with the contact force the catenary produced.
- **jacobi** (parallel): both advance from the same instant, the catenary with the
  extrapolated head motion, the FMU with the contact force extrapolated from past steps.
- **iterative**: the Gauss-Seidel step is repeated with both states restored, the head
  motion within the step now interpolated between its start and the FMU's latest end
  value, until the force handed to the FMU changes by less than ``tolerance_N``.

The force handed to the FMU is the step's *mean* contact force, the trapezoidal average of
the catenary's sub-step forces: the FMU holds its input constant over the step, so the mean
is the held force whose impulse equals the impulse the catenary received; the end value
would bias the exchanged momentum by half a step's force change.

Time is ``t = k*H`` from an integer counter. The monolithic reference (:func:`run_monolithic`)
solves the same 3-DOF pantograph inside the catenary's own Newmark step (no FMI), and is the
yardstick of the co-simulation error.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable, Protocol

import numpy as np

from catenary_fe.dynamic import Stepper, contact_row, row_dofs
from catenary_fe.errors import InputError, PcsimError
from catenary_fe.kinematics import Kinematics
from catenary_fe.kinematics import extrapolate as _extrapolate
from catenary_fe.mesh import W_C
from catenary_fe.model import CatenaryModel
from catenary_fe.static import solve_static, static_catenary

from .guards import RunGuard, bounds_for, locate
from .scenario import Scenario


class PantographPort(Protocol):
    """What the master needs of a pantograph (:class:`orchestrator.fmu.CoSimFMU` is one)."""

    def set_contact_force(self, F_N: float) -> None: ...
    def do_step(self, t_s: float, h_s: float) -> None: ...
    def head(self) -> tuple[float, float]: ...
    def get_state(self) -> object: ...
    def set_state(self, s: object) -> None: ...
    def free_state(self, s: object) -> None: ...


def lateral_position(x_m: np.ndarray | float, span_m: float, stagger_m: float):
    """Zig-zag of the contact wire: +stagger at even supports, -stagger at odd ones, linear
    in between (m). Scalars stay Python floats: the master calls this every step."""
    if isinstance(x_m, float):
        s = x_m / span_m
        i = math.floor(s)
        return stagger_m * (1.0 if i % 2 == 0 else -1.0) * (1.0 - 2.0 * (s - i))
    s = np.asarray(x_m, dtype=float) / span_m
    i = np.floor(s)
    sign = np.where(i % 2 == 0, 1.0, -1.0)
    return stagger_m * sign * (1.0 - 2.0 * (s - i))


# ---------------------------------------------------------------------------- set-up

@dataclass(frozen=True)
class PantographRun:
    """One pantograph of a run. ``name`` prefixes its columns when the run has several;
    ``offset_m`` is its distance behind the leading pantograph (0 for the leading one);
    ``z_head0_m`` its head position in the raised static state (same frame as the wire)."""

    name: str
    offset_m: float
    static_force_N: float
    z_head0_m: float


@dataclass
class RunSetup:
    """Everything built once before a run and shared by the co-simulation and the
    monolithic reference: the model, its static states and the run's timing.

    ``pantographs`` lists the run's pantographs, leading first; ``kin`` is the leading
    one's motion (a pantograph ``offset_m`` behind it is at ``kin.position(t) - offset_m``);
    ``z_head0_m`` is the leading pantograph's head position."""

    scenario: Scenario
    model: CatenaryModel
    u_gravity: np.ndarray  # static state under gravity (step 1 of the paper's procedure)
    u_lift: np.ndarray  # static state with the raised pantograph pressing (step 2)
    f_lift: np.ndarray  # the pantograph's static force on the wire in that state
    z_head0_m: float  # head position of that state (same frame as the wire)
    kin: Kinematics
    t_end_s: float
    x_end_m: float
    window_m: tuple[float, float]
    support_dofs: np.ndarray
    support_x_m: np.ndarray
    u_gravity_supports: np.ndarray  # contact wire at the supports, gravity only
    pantographs: tuple[PantographRun, ...] = ()

    def __post_init__(self):
        if not self.pantographs:  # one pantograph: the scenario's [pantograph]
            self.pantographs = (PantographRun("pantograph", 0.0,
                                              self.scenario.pantograph.static_force_N,
                                              self.z_head0_m),)


def prepare(sc: Scenario, speed_kmh: float | None = None) -> RunSetup:
    """Static states and kinematics of the paper's four-step procedure.

    1. gravity only: the static catenary (presag);
    2. the pantograph raised: static equilibrium with the static force acting at the start
       position (the head then sits ``F_s/k_contact`` above the wire); the stagger only
       sets the lateral contact position in this planar model;
    3. settling at standstill for ``settle_s`` (dynamic, in the run);
    4. the run, reaching full speed over ``ramp_s``.
    """
    from .sizing import check_fits, rows_for

    cat, sim = sc.catenary, sc.simulation
    v_kmh = sim.speed_kmh if speed_kmh is None else speed_kmh
    if not v_kmh > 0:
        raise InputError(f"speed must be > 0 km/h, got {v_kmh}")
    x0 = sim.start_position_m
    kin = Kinematics(x0, v_kmh / 3.6, sim.settle_s, sim.ramp_s)
    window = ((sim.eval_first_span - 1) * cat.span_m, sim.eval_last_span * cat.span_m)
    line_end = cat.length_m
    # run on a tenth of a span past the window, so the last arm's uplift peak is seen
    x_end = min(window[1] + 0.1 * cat.span_m, line_end - 2 * cat.element_length_m)
    H = sim.macro_step_s
    t_end = math.ceil(kin.time_at(x_end) / H) * H
    # sized before the model is built: a run that cannot fit is an input error, not a
    # MemoryError after minutes of assembly
    check_fits(length_m=line_end, element_length_m=cat.element_length_m,
               n_spans=cat.n_spans, droppers_per_span=cat.n_droppers,
               n_supports=cat.n_spans + 1, n_rows=rows_for(t_end, H),
               n_base_columns=len(BASE_COLUMNS), time_step_s=sim.time_step_s)
    model, st, _ = static_catenary(cat)
    first, vals = contact_row(cat.element_length_m, model.mesh.n_elements, x0)
    idx = row_dofs(first)
    f = np.zeros(model.n_dof)
    F_s = sc.pantograph.static_force_N
    f[idx] = F_s * vals
    lift = solve_static(model, f_ext=f)
    f_lift = f
    z_wire0 = float(vals @ lift.u[idx])
    z_head0 = z_wire0 + F_s / sc.contact.stiffness_N_m
    sup = model.mesh.support_nodes
    return RunSetup(scenario=sc, model=model, u_gravity=st.u, u_lift=lift.u, f_lift=f_lift,
                    z_head0_m=z_head0,
                    kin=kin, t_end_s=t_end, x_end_m=x_end, window_m=window,
                    support_dofs=model.mesh.dof(sup, W_C),
                    support_x_m=sup * cat.element_length_m,
                    u_gravity_supports=st.u[model.mesh.dof(sup, W_C)])


# ---------------------------------------------------------------------------- recording

BASE_COLUMNS = ["t_s", "x_m", "contact_force_N", "force_to_pantograph_N", "head_z_m",
                "head_v_m_s", "wire_z_m", "lateral_m"]
PANTOGRAPH_COLUMNS = BASE_COLUMNS[1:]  # one set per pantograph; t_s and the uplift are shared


def pantograph_column(names, i: int, column: str) -> str:
    """Name of pantograph ``i``'s ``column`` (one of :data:`PANTOGRAPH_COLUMNS`) in a run of
    the pantographs ``names``: as it is with one pantograph, so one-pantograph runs keep
    their columns, and ``"NAME.column"`` with several (e.g. ``trailing.contact_force_N``)."""
    if column not in PANTOGRAPH_COLUMNS:
        raise KeyError(f"{column!r} is not a pantograph column ({', '.join(PANTOGRAPH_COLUMNS)})")
    return column if len(names) == 1 else f"{names[i]}.{column}"


def columns_for(setup: RunSetup) -> list[str]:
    """t_s, each pantograph's :data:`PANTOGRAPH_COLUMNS`, then the uplift at each support."""
    names = [p.name for p in setup.pantographs]
    n = len(setup.support_x_m)
    return (["t_s"] + [pantograph_column(names, i, c) for i in range(len(names))
                       for c in PANTOGRAPH_COLUMNS]
            + [f"uplift_support_{i:02d}_mm" for i in range(n)])


@dataclass
class RunResult:
    """Time series of a run (one row per macro step) and its bookkeeping."""

    columns: list[str]
    data: np.ndarray  # (n_rows, n_columns)
    wall_s: float
    scheme: str
    macro_step_s: float
    time_step_s: float
    extrapolation_order: int
    completed: bool = True
    iterations_mean: float = 1.0
    not_converged_steps: int = 0
    info: dict = field(default_factory=dict)  # e.g. active_set_failures of the stepper
    pantograph_names: tuple[str, ...] = ("pantograph",)  # leading first

    def col(self, name: str) -> np.ndarray:
        return self.data[:, self.columns.index(name)]

    def pcol(self, i: int, column: str) -> np.ndarray:
        """Pantograph ``i``'s ``column`` (see :func:`pantograph_column`)."""
        return self.col(pantograph_column(self.pantograph_names, i, column))

    @property
    def uplift_mm(self) -> np.ndarray:
        i = 1 + len(PANTOGRAPH_COLUMNS) * len(self.pantograph_names)
        return self.data[:, i:]


# Finished rows go to the sink (the run folder) at least this often in simulated time, so a
# killed process leaves its rows up to the last 0.1 s on disk.
SINK_INTERVAL_S = 0.1


class _Rows:
    """Preallocated rows, handed to an optional sink (the run folder writer) in blocks of
    ``block`` rows (one per :data:`SINK_INTERVAL_S` of simulated time from :func:`_start`)."""

    def __init__(self, n_rows: int, n_cols: int, sink: Callable[[np.ndarray], None] | None,
                 block: int = 100):
        self.data = np.full((n_rows, n_cols), np.nan)
        self.n = 0
        self._sink, self._block, self._sent = sink, block, 0

    def next(self) -> np.ndarray:
        """The next row to fill; finished rows go to the sink in blocks before it."""
        if self._sink is not None and self.n - self._sent >= self._block:
            self.flush()
        row = self.data[self.n]
        self.n += 1
        return row

    def flush(self) -> None:
        if self._sink is not None and self.n > self._sent:
            self._sink(self.data[self._sent:self.n])
            self._sent = self.n


def _record(row, setup: RunSetup, stepper: Stepper, t, x, F, F_in, z_head, v_head, span_m,
            stagger):
    row[0] = t
    row[1] = x
    row[2] = F
    row[3] = F_in
    row[4] = z_head
    row[5] = v_head
    row[6] = stepper.wire_z(x)
    row[7] = lateral_position(x, span_m, stagger)
    up = row[8:]
    np.subtract(stepper.u[setup.support_dofs], setup.u_gravity_supports, out=up)
    up *= 1e3


def new_stepper(setup: RunSetup) -> Stepper:
    """The catenary stepper at the raised static state (factorises the dynamic matrix)."""
    sc = setup.scenario
    return Stepper(setup.model, sc.simulation.time_step_s, setup.u_lift, contact=sc.contact,
                   f0=setup.f_lift)


def _start(setup: RunSetup, H: float, sink,
           stepper: Stepper | None = None) -> tuple[Stepper, _Rows, list[str]]:
    """The stepper at the raised static state and the row store, for either run path.
    A given ``stepper`` (from :func:`new_stepper`, restored to its first state) is reused,
    so repeated runs on the same set-up skip the factorisation."""
    if stepper is None:
        stepper = new_stepper(setup)
    cols = columns_for(setup)
    block = max(1, int(SINK_INTERVAL_S / H + 1e-9))
    return stepper, _Rows(int(round(setup.t_end_s / H)) + 1, len(cols), sink, block), cols


def _guard(setup: RunSetup, H: float, source: str) -> RunGuard:
    sc = setup.scenario
    return RunGuard(bounds_for(sc.pantograph.static_force_N, sc.catenary.encumbrance_m),
                    setup.z_head0_m, H, source)


# ---------------------------------------------------------------------------- co-simulation

def run_cosim(setup: RunSetup, fmu: PantographPort, *, z_offset_m: float = 0.0,
              sink: Callable[[np.ndarray], None] | None = None,
              progress: Callable[[int], None] | None = None,
              scheme: str | None = None, macro_step_s: float | None = None,
              extrapolation_order: int | None = None,
              source: str = "the pantograph FMU",
              stepper: Stepper | None = None) -> RunResult:
    """Run the co-simulation from the raised, static state (FMU already set up at t = 0).

    ``z_offset_m`` converts the FMU's head position into the wire's frame (0 when the FMU
    honoured the initial-position parameter). ``sink`` receives blocks of finished rows (the
    run folder writer, every 0.1 s of simulated time), ``progress`` the number of macro
    steps done so far. ``source`` names the FMU in error messages. ``stepper``: reuse one
    made by :func:`new_stepper` for this set-up and restored to its first state (calibration
    re-simulations), instead of factorising the dynamic matrix again.

    Every step is guarded (:mod:`orchestrator.guards`): a non-finite or physically
    impossible value, or energy created by an unstable coupling, stops the run with a
    :class:`~orchestrator.guards.RunDiverged` / ``NonFiniteValue``; that and any other
    :class:`PcsimError` raised in the loop carry the simulated time and the pantograph
    position (``exc.t_s``, ``exc.x_m``) in their message.
    """
    sc = setup.scenario
    sim = sc.simulation
    scheme = scheme or sim.scheme
    H = macro_step_s or sim.macro_step_s
    order = sim.extrapolation_order if extrapolation_order is None else extrapolation_order
    dt = sim.time_step_s
    m = int(round(H / dt))
    if m < 1 or abs(m * dt - H) > 1e-9 * H:
        raise InputError(f"macro step {H:g} s must be a whole multiple of the time step "
                         f"{dt:g} s")
    n_macro = int(round(setup.t_end_s / H))
    stepper, rows, cols = _start(setup, H, sink, stepper)
    guard = _guard(setup, H, source)
    state_every = guard.state_every
    span, stagger = sc.catenary.span_m, sc.catenary.stagger_m
    kin = setup.kin
    z, v = fmu.head()
    z += z_offset_m
    zh = [z, z, z]  # newest first: values at t_k, t_{k-1}, t_{k-2}
    vh = [v, v, v]
    Fh = [sc.pantograph.static_force_N] * 3  # means handed to the FMU, newest first
    n_hist = 1
    F_end = sc.pantograph.static_force_N
    row = rows.next()
    _record(row, setup, stepper, 0.0, kin.position(0.0), F_end, F_end, z, v, span, stagger)
    iters_total, not_conv = 0, 0
    tol, max_it = sim.tolerance_N, sim.max_iterations
    t_wall = time.perf_counter()
    completed = False
    k = 0
    try:
        guard.check_step(row)
        for k in range(n_macro):
            t_k = k * H
            if scheme == "jacobi":
                F_in = _extrapolate(Fh[0], Fh[1], Fh[2], n_hist, order, 1.0)
                fmu.set_contact_force(F_in)
                fmu.do_step(t_k, H)
                F_mean, F_end, x1, zp1 = _catenary_macro(stepper, kin, t_k, dt, m, F_end, zh,
                                                         vh, n_hist, order, None)
                iters = 1
            elif scheme == "gauss-seidel":
                F_mean, F_end, x1, zp1 = _catenary_macro(stepper, kin, t_k, dt, m, F_end, zh,
                                                         vh, n_hist, order, None)
                F_in = F_mean
                fmu.set_contact_force(F_in)
                fmu.do_step(t_k, H)
                iters = 1
            else:  # iterative
                snap = stepper.save()
                fsnap = fmu.get_state()
                end = None
                F_prev = None
                try:
                    for iters in range(1, max_it + 1):
                        if iters > 1:
                            stepper.restore(snap)
                            fmu.set_state(fsnap)
                        F_mean, F_new, x1, zp1 = _catenary_macro(stepper, kin, t_k, dt, m,
                                                                 F_end, zh, vh, n_hist, order,
                                                                 end)
                        fmu.set_contact_force(F_mean)
                        fmu.do_step(t_k, H)
                        zn, vn = fmu.head()
                        end = (zn + z_offset_m, vn)
                        if F_prev is not None and abs(F_mean - F_prev) < tol:
                            break
                        F_prev = F_mean
                    else:
                        not_conv += 1
                finally:
                    fmu.free_state(fsnap)
                F_end, F_in = F_new, F_mean
            iters_total += iters
            z, v = fmu.head()
            z += z_offset_m
            # energy the coupling created this step: work the catenary received through the
            # head path it was given, minus the work the pantograph gave along its own path
            guard.coupling_energy(F_mean * (zp1 - zh[0]) - F_in * (z - zh[0]))
            zh[2], zh[1], zh[0] = zh[1], zh[0], z
            vh[2], vh[1], vh[0] = vh[1], vh[0], v
            Fh[2], Fh[1], Fh[0] = Fh[1], Fh[0], F_in if scheme != "jacobi" else F_mean
            n_hist = min(n_hist + 1, 3)
            # x1: where the last sub-step put the head, so the row reads the wire there
            row = rows.next()
            _record(row, setup, stepper, (k + 1) * H, x1, F_end, F_in, z, v, span, stagger)
            guard.check_step(row)
            if (k + 1) % state_every == 0:
                guard.check_state(stepper.u)
            if progress is not None and (k + 1) % 250 == 0:
                progress(k + 1)
        guard.check_state(stepper.u)  # the last partial interval too
        completed = True
    except PcsimError as exc:
        raise locate(exc, k * H, kin.position(k * H), H)
    finally:
        rows.flush()
        wall = time.perf_counter() - t_wall
    return RunResult(columns=cols, data=rows.data[:rows.n], wall_s=wall, scheme=scheme,
                     macro_step_s=H, time_step_s=dt, extrapolation_order=order,
                     completed=completed,
                     iterations_mean=iters_total / max(n_macro, 1),
                     not_converged_steps=not_conv,
                     info={"active_set_failures": stepper.active_set_failures,
                           "coupling_energy_J": guard.energy_J,
                           "coupling_energy_window_max_J": guard.window_max_J})


def _catenary_macro(stepper: Stepper, kin: Kinematics, t_k: float, dt: float, m: int,
                    F_start: float, zh, vh, n_hist: int, order: int,
                    end) -> tuple[float, float, float, float]:
    """Advance the catenary over one macro step; return (trapezoidal mean force, end force,
    end position of the head, head displacement given to the catenary at the end).

    The head motion at each sub-step is extrapolated from the FMU's history, or, when
    ``end = (z, v)`` is known (iterations), interpolated linearly towards it."""
    acc = 0.5 * F_start
    F = F_start
    zp = zh[0]
    for j in range(1, m + 1):
        s = j / m
        if end is None:
            zp = _extrapolate(zh[0], zh[1], zh[2], n_hist, order, s)
            vp = _extrapolate(vh[0], vh[1], vh[2], n_hist, order, s)
        else:
            zp = zh[0] + s * (end[0] - zh[0])
            vp = vh[0] + s * (end[1] - vh[0])
        x = kin.position(t_k + j * dt)
        F = stepper.step(x_m=x, z_head=zp, v_head=vp)
        acc += F if j < m else 0.5 * F
    return acc / m, F, x, zp


# ---------------------------------------------------------------------------- monolithic

def reference_pantograph(sc: Scenario, purpose: str = "the monolithic reference needs the "
                         "3-DOF parameters"):
    """The 3-DOF pantograph parameters of ``[pantograph.parameters]`` (the monolithic
    reference's, the synthetic truth's), checked; an :class:`InputError` names every problem
    and says what needs them (called before a run folder is made)."""
    from pantograph_fmu.model import PantographParams

    try:
        p = PantographParams.from_mapping(sc.pantograph.parameters,
                                          static_force=sc.pantograph.static_force_N)
    except ValueError as exc:
        raise InputError(f"{sc.source}: pantograph.parameters: {exc} ({purpose})") from None
    problems = p.validate()
    if problems:
        raise InputError([f"{sc.source}: pantograph.parameters: {q}" for q in problems])
    return p


def run_monolithic(setup: RunSetup, progress: Callable[[int], None] | None = None,
                   record_every_s: float | None = None,
                   sink: Callable[[np.ndarray], None] | None = None) -> RunResult:
    """The reference: the 3-DOF pantograph of ``[pantograph.parameters]`` integrated with the
    catenary's own Newmark rule and solved together with it at every time step (the head's
    compliance folded into the penalty contact), no FMI and no macro step. Guarded like
    :func:`run_cosim` (no coupling energy: there is no interface)."""
    from pantograph_fmu.model import ground_offset, load_vectors, matrices

    sc = setup.scenario
    p = reference_pantograph(sc)
    dt = sc.simulation.time_step_s
    H = record_every_s or sc.simulation.macro_step_s
    m = int(round(H / dt))
    M, C, K = matrices(p)
    bc, bs = load_vectors(p)
    F_s = sc.pantograph.static_force_N
    y = np.array([setup.z_head0_m, setup.z_head0_m + F_s / p.k1,
                  setup.z_head0_m + F_s / p.k1 + F_s / p.k2])
    g0 = ground_offset(p, setup.z_head0_m, F_s)
    f_const = bs * F_s + np.array([0.0, 0.0, p.k3 * g0])
    yv = np.zeros(3)
    ya = np.linalg.solve(M, f_const + bc * F_s - K @ y)
    Ap = 4 / dt**2 * M + 2 / dt * C + K
    Ainv = np.linalg.inv(Ap)
    g = float(-(Ainv @ bc)[0])  # head compliance: z_head = z_free - g*F
    n_macro = int(round(setup.t_end_s / H))
    stepper, rows, cols = _start(setup, H, sink)
    guard = _guard(setup, H, "the monolithic pantograph")
    state_every = guard.state_every
    span, stagger = sc.catenary.span_m, sc.catenary.stagger_m
    kin = setup.kin
    F = F_s
    row = rows.next()
    _record(row, setup, stepper, 0.0, kin.position(0.0), F, F, y[0], yv[0], span, stagger)
    t_wall = time.perf_counter()
    completed = False
    k = 0
    try:
        guard.check_step(row)
        for k in range(n_macro):
            acc = 0.5 * F
            for j in range(1, m + 1):
                x = kin.position((k * m + j) * dt)
                rhs0 = f_const + M @ (4 / dt**2 * y + 4 / dt * yv + ya) + C @ (2 / dt * y + yv)
                y_free = Ainv @ rhs0
                v_free = 2 / dt * (y_free[0] - y[0]) - yv[0]
                F = stepper.step(x_m=x, z_head=float(y_free[0]), v_head=v_free,
                                 head_compliance_m_N=g)
                y1 = y_free + Ainv @ (bc * F)
                v1 = 2 / dt * (y1 - y) - yv
                ya = 4 / dt**2 * (y1 - y) - 4 / dt * yv - ya
                y, yv = y1, v1
                acc += F if j < m else 0.5 * F
            row = rows.next()
            _record(row, setup, stepper, (k + 1) * H, x, F, acc / m, y[0], yv[0], span,
                    stagger)
            guard.check_step(row)
            if (k + 1) % state_every == 0:
                guard.check_state(stepper.u)
            if progress is not None and (k + 1) % 250 == 0:
                progress(k + 1)
        guard.check_state(stepper.u)  # the last partial interval too
        completed = True
    except PcsimError as exc:
        raise locate(exc, k * H, kin.position(k * H), H)
    finally:
        rows.flush()
    return RunResult(columns=cols, data=rows.data[:rows.n],
                     wall_s=time.perf_counter() - t_wall, scheme="monolithic",
                     macro_step_s=H, time_step_s=dt, extrapolation_order=0,
                     completed=completed,
                     info={"active_set_failures": stepper.active_set_failures})


__all__ = ["Kinematics", "RunSetup", "RunResult", "prepare", "run_cosim", "run_monolithic",
           "reference_pantograph", "new_stepper", "lateral_position", "PantographPort",
           "columns_for", "SINK_INTERVAL_S", "PantographRun", "PANTOGRAPH_COLUMNS",
           "pantograph_column"]
