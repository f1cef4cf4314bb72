"""The scenario schema: the frozen dataclasses of a scenario file's sections.

Each field is a :func:`catenary_fe.params.field_spec`: its metadata gives the unit, the
meaning and the check that the loader applies (:mod:`orchestrator.scenario.checks`) and that
the reference documents (:mod:`orchestrator.scenario.doc`). The catenary's and the contact's
sections are those of :mod:`catenary_fe.params`, the effects' those of
:mod:`orchestrator.scenario.effects`.

Also here: the ``builtin:`` prefix that names what ships with pcsim (a scenario,
``builtin:paper``, or an FMU, ``builtin:Pantograph3DOF``), and the small queries on a loaded
scenario that the run and the workflows share.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from catenary_fe.dynamic import auto_time_step_s, corrected_mass_allowed
from catenary_fe.errors import InputError
from catenary_fe.mesh import check_geometry
from catenary_fe.params import CatenaryParams, ContactParams, field_spec
from orchestrator.scenario.effects import EffectsSection
from orchestrator.scenario.track import TrackSection

#: What a reference to something shipped with pcsim starts with: ``builtin:paper`` (a
#: scenario in ``orchestrator/scenario/builtin/``), ``builtin:Pantograph3DOF`` (an FMU).
BUILTIN_PREFIX = "builtin:"


def is_builtin(ref: str) -> bool:
    """Whether ``ref`` names something shipped with pcsim (``builtin:NAME``)."""
    return ref.startswith(BUILTIN_PREFIX)


def builtin_name(ref: str) -> str:
    """``NAME`` of ``builtin:NAME`` (``ref`` unchanged if it has no prefix)."""
    return ref.removeprefix(BUILTIN_PREFIX)


@dataclass(frozen=True)
class FmuMapping:
    """How the master's interface maps onto the FMU's variable names.

    A scale says how many SI units one FMU unit is: a force in kN has ``*_scale = 1000``,
    a displacement in mm ``0.001``; a negative scale flips the direction (an FMU whose
    displacement points down has ``head_displacement_scale = -1``). The master's head
    position is ``head_displacement_offset_m + head_displacement_scale * z_FMU``, in the
    wire's frame (upward from the contact wire's height at the supports). An empty name means
    the FMU has no such variable.
    """

    contact_force: str = field_spec("contact_force", unit="-", doc="FMU input: contact force on "
                                    "the head, compressive positive (pushes the head down).")
    contact_force_scale: float = field_spec(1.0, unit="N per FMU unit", doc="Scale of the contact "
                                            "force input (negative: the FMU's force points the "
                                            "other way).", check="nonzero")
    head_displacement: str = field_spec("head_displacement", unit="-", doc="FMU output: vertical "
                                        "position of the head, upward positive.")
    head_displacement_scale: float = field_spec(1.0, unit="m per FMU unit", doc="Scale of the head "
                                                "displacement output (negative: the FMU's "
                                                "displacement points down).", check="nonzero")
    head_displacement_offset_m: float | None = field_spec(None, unit="m", doc="Where the FMU's "
                                                          "head-displacement zero lies in the "
                                                          "wire's frame (e.g. -5.3 for an FMU "
                                                          "reporting the height above the rail in "
                                                          "mm under a 5.3 m contact wire). Not "
                                                          "given: read at t0, assuming the FMU "
                                                          "starts in static equilibrium under the "
                                                          "static force where the master puts the "
                                                          "head (the offset is 0 when it honours "
                                                          "initial_position). Given: the initial "
                                                          "position is handed to the FMU in its "
                                                          "own frame, and a head away from that "
                                                          "position at t0 is reported.")
    head_velocity: str = field_spec("head_velocity", unit="-", doc="FMU output: vertical velocity "
                                    "of the head, upward positive.")
    head_velocity_scale: float = field_spec(1.0, unit="m/s per FMU unit", doc="Scale of the head "
                                            "velocity output (negative: points down).",
                                            check="nonzero")
    static_force: str = field_spec("static_force", unit="-", doc="FMU parameter receiving the "
                                   "static uplift force ('' = the FMU has none).")
    static_force_scale: float = field_spec(1.0, unit="N per FMU unit", doc="Scale of the static "
                                           "force parameter (negative: the FMU counts it "
                                           "downward).", check="nonzero")
    initial_position: str = field_spec("head_initial_position", unit="-", doc="FMU parameter: head "
                                       "position at t0, in the FMU's frame (as head_displacement); "
                                       "the FMU starts in static equilibrium there ('' = none).")
    initial_position_scale: float = field_spec(1.0, unit="m per FMU unit", doc="Scale of the "
                                               "initial position parameter (negative: points "
                                               "down).", check="nonzero")
    frame_force: str = field_spec("frame_force", unit="-", doc="Optional FMU input: extra upward "
                                  "force on the frame (used by effects.frame_friction; '' = none; "
                                  "an FMU without it cannot take that effect).")
    frame_force_scale: float = field_spec(1.0, unit="N per FMU unit", doc="Scale of the frame "
                                          "force input.", check="nonzero")
    upper_frame_force: str = field_spec("upper_frame_force", unit="-", doc="Optional FMU input: "
                                        "extra upward force on the frame under the head suspension "
                                        "(the reaction of effects.head_stiffness_nonlinear; '' or "
                                        "absent = that force acts on the head alone).")
    upper_frame_force_scale: float = field_spec(1.0, unit="N per FMU unit", doc="Scale of the "
                                                "upper frame force input.", check="nonzero")
    frame_velocity: str = field_spec("lower_frame_velocity", unit="-", doc="Optional FMU output: "
                                     "velocity of the frame that frame_force acts on, upward (used "
                                     "by effects.frame_friction; '' or absent = the head "
                                     "velocity).")
    frame_velocity_scale: float = field_spec(1.0, unit="m/s per FMU unit", doc="Scale of the frame "
                                             "velocity output.", check="nonzero")
    frame_displacement: str = field_spec("frame_displacement", unit="-", doc="Optional FMU output: "
                                         "position of the frame under the head suspension, upward "
                                         "(the head's stroke for effects.head_stiffness_nonlinear; "
                                         "'' or absent = the head's motion about its slow "
                                         "average).")
    frame_displacement_scale: float = field_spec(1.0, unit="m per FMU unit", doc="Scale of the "
                                                 "frame displacement output.", check="nonzero")
    base_z: str = field_spec("base_z_m", unit="-", doc="Optional FMU input: vertical "
                             "displacement of the pantograph's base (the car roof), upward, "
                             "relative to where it was at t0; set from the [vehicle] (absent = "
                             "a fixed base; a [vehicle] needs it).")
    base_z_scale: float = field_spec(1.0, unit="m per FMU unit", doc="Scale of the base "
                                     "displacement input.", check="nonzero")
    base_vz: str = field_spec("base_vz_m_s", unit="-", doc="Optional FMU input: vertical velocity "
                              "of the base, upward (a [vehicle] needs it).")
    base_vz_scale: float = field_spec(1.0, unit="m/s per FMU unit", doc="Scale of the base "
                                      "velocity input.", check="nonzero")
    base_y: str = field_spec("base_y_m", unit="-", doc="Optional FMU input: lateral displacement "
                             "of the base, to the left of the running direction ('' or absent "
                             "= the vehicle's lateral motion is not handed on).")
    base_y_scale: float = field_spec(1.0, unit="m per FMU unit", doc="Scale of the lateral base "
                                     "displacement input.", check="nonzero")
    base_vy: str = field_spec("base_vy_m_s", unit="-", doc="Optional FMU input: lateral velocity "
                              "of the base ('' or absent: not handed on).")
    base_vy_scale: float = field_spec(1.0, unit="m/s per FMU unit", doc="Scale of the lateral "
                                      "base velocity input.", check="nonzero")
    base_force: str = field_spec("base_force_N", unit="-", doc="Optional FMU output: the force the "
                                 "pantograph puts on its base, downward positive (handed to the "
                                 "vehicle with vehicle.reaction = true, which needs it).")
    base_force_scale: float = field_spec(1.0, unit="N per FMU unit", doc="Scale of the base force "
                                         "output.", check="nonzero")
    head_lateral: str = field_spec("head_lateral_displacement", unit="-", doc="Optional FMU "
                                   "output: lateral position of the head, to the left (the "
                                   "contact point on the collector strip is the stagger minus "
                                   "it; '' or absent: the base's lateral displacement, a "
                                   "laterally rigid pantograph).")
    head_lateral_scale: float = field_spec(1.0, unit="m per FMU unit", doc="Scale of the head's "
                                           "lateral position output.", check="nonzero")


@dataclass(frozen=True)
class VehicleMapping:
    """How the master's vehicle interface maps onto the vehicle FMU's variable names (SI
    units). An empty name means the FMU has no such variable."""

    position: str = field_spec("position_m", unit="-", doc="FMU input: position of the "
                               "pantograph's mounting point along the line (m).")
    roof_force: str = field_spec("roof_force_N", unit="-", doc="Optional FMU input: the "
                                 "pantograph's force on the roof, downward positive (N); set "
                                 "with vehicle.reaction = true.")
    roof_z: str = field_spec("roof_z_m", unit="-", doc="FMU output: vertical displacement of the "
                             "roof at the mounting point, upward (m).")
    roof_vz: str = field_spec("roof_vz_m_s", unit="-", doc="FMU output: its vertical velocity, "
                              "upward (m/s).")
    roof_y: str = field_spec("roof_y_m", unit="-", doc="Optional FMU output: lateral displacement "
                             "of the roof at the mounting point, to the left (m; '' = none).")
    roof_vy: str = field_spec("roof_vy_m_s", unit="-", doc="Optional FMU output: its lateral "
                              "velocity (m/s; '' = none).")


@dataclass(frozen=True)
class VehicleSection:
    """The vehicle under the pantograph: a third unit of the co-simulation. Each
    macro step the master hands the vehicle the pantograph's position, steps it over the
    same macro step, and hands the roof's motion over the step (the mean of its start and
    end values, relative to the roof at t0) to the pantograph's base inputs
    (pantograph.mapping.base_z, ...); with ``reaction`` the pantograph's base force goes
    back onto the roof. Not given (fmu = ''): the pantograph stands on a fixed base."""

    fmu: str = field_spec("", unit="-", doc="The vehicle FMU: a path to an FMI 2.0 or 3.0 "
                          "co-simulation FMU, relative to the scenario file, or "
                          "'builtin:Vehicle' (ours, docs/vehicle.md); '' = no vehicle (a "
                          "fixed base).")
    parameters: dict[str, float] = field_spec(default_factory=dict, unit="FMU units",
                                              doc="Vehicle FMU parameters set by name before "
                                              "initialisation.")
    mapping: VehicleMapping = field_spec(VehicleMapping(), doc="Interface mapping onto the "
                                         "vehicle FMU's variables.")
    reaction: bool = field_spec(False, unit="-", doc="Hand the pantograph's base force "
                                "(pantograph.mapping.base_force) to the vehicle's roof force "
                                "input each step (the force of the step before, held over the "
                                "step).")
    process: str = field_spec("auto", unit="-", doc="Where the vehicle FMU runs: 'in', 'child' "
                              "or 'auto' (as pantograph.process).", check="choice:auto,in,child")
    call_timeout_s: float = field_spec(10.0, unit="s", doc="With the FMU in a child process: "
                                       "longest wait for one FMU call.", check="positive")


@dataclass(frozen=True)
class PantographSection:
    """Which pantograph FMU to use and how to set it up."""

    fmu: str = field_spec(f"{BUILTIN_PREFIX}Pantograph3DOF", unit="-", doc="A built-in FMU, built "
                          "on first use (into the user cache, see the README): "
                          "'builtin:Pantograph3DOF' (ours, pythonfmu), 'builtin:Panto3DOF_C' (the "
                          "same model as a vendor-style C FMU, kN) or 'builtin:Panto2Mass_C' (a "
                          "two-mass C FMU); or a path to an FMI 2.0 co-simulation FMU, relative to "
                          "the scenario file.", required=True)
    static_force_N: float = field_spec(145.0, unit="N", doc="Static uplift force on the lower "
                                       "frame.", check="positive", required=True)
    parameters: dict[str, float] = field_spec(default_factory=dict, unit="FMU units", doc="FMU "
                                              "parameters set by name before initialisation, e.g. "
                                              "m1 = 6.0 (not given: the FMU's own values). "
                                              "Inherited key by key through extends, unless the "
                                              "extending file names another pantograph.fmu.")
    mapping: FmuMapping = field_spec(FmuMapping(), doc="Interface mapping onto the FMU's variables "
                                     "(inherited like parameters).")
    process: str = field_spec("auto", unit="-", doc="Where the FMU runs: 'in' (in pcsim's process: "
                              "fastest, but an FMU that crashes or hangs takes the run with it), "
                              "'child' (a child process: a crash, abort or hang becomes a clean "
                              "error and the rows before it are kept) or 'auto' ('in' for the "
                              "built-in FMUs, 'child' for any other FMU).",
                              check="choice:auto,in,child")
    call_timeout_s: float = field_spec(10.0, unit="s", doc="With the FMU in a child process: "
                                       "longest wait for one FMU call (e.g. a doStep) before the "
                                       "FMU is declared hung and the run fails (instantiation and "
                                       "initialisation get at least 60 s).", check="positive")


PANTOGRAPH_NAME_RE = r"[A-Za-z_][A-Za-z0-9_-]*"


@dataclass(frozen=True)
class PantographEntry(PantographSection):
    """One of several pantographs: an entry of the top-level array of tables
    ``[[pantographs]]``. Besides its name and offset it takes any key of ``[pantograph]``,
    each defaulting to ``[pantograph]``'s value (``fmu``, ``static_force_N``, ``parameters``,
    ``mapping``, ``process``, ``call_timeout_s``); an entry that names another ``fmu`` drops
    the inherited ``parameters`` and ``mapping``, as ``extends`` does."""

    name: str = field_spec("", unit="-", doc="Name of the pantograph; prefixes its result columns "
                           "(NAME.contact_force_N). Letters, digits, _ and -, starting with a "
                           "letter or _; unique. Not given: p1, p2, ... by the entry's place in "
                           "the file.")
    offset_m: float = field_spec(0.0, unit="m", doc="Distance behind the leading pantograph "
                                 "(exactly one entry has 0: the leading one). Entries are kept in "
                                 "order of offset, leading first.", check="nonnegative",
                                 required=True)
    # the entry's own keys as written (after relative FMU paths were rebased): what
    # scenario_table writes back, so that the other keys keep following [pantograph]
    given: dict = field(default_factory=dict, compare=False, metadata={"internal": True})


@dataclass(frozen=True)
class SimulationSection:
    """Time integration, coupling and the run procedure."""

    speed_kmh: float = field_spec(305.0, unit="km/h", doc="Running speed after the ramp.",
                                  check="positive", required=True)
    time_step_s: float = field_spec("auto", unit="s", doc="Time step of the FE catenary stepper, "
                                    "or 'auto': the longest whole fraction of macro_step_s "
                                    "up to 0.5 ms that the corrected mass takes on the "
                                    "scenario's mesh (0.5 ms at 0.25 m elements, 0.25 ms at "
                                    "0.05 m; statistics within 1 % and loss of contact "
                                    "within 0.3 points of the dt -> 0 limit at 250-450 km/h, "
                                    "docs/results.md section 7). A number is taken as given.",
                                    check="positive")
    macro_step_s: float = field_spec(1.0e-3, unit="s", doc="Co-simulation macro step H (a whole "
                                     "multiple of time_step_s).", check="positive")
    integrator: str = field_spec("auto", unit="-", doc="Time integration of the "
                                 "catenary: 'trapezoidal' (Newmark average acceleration with the "
                                 "consistent mass), 'corrected-mass' (the same rule, factor and "
                                 "cost with a dispersion-corrected mass that cancels its period "
                                 "error to leading order; needs c*dt/h < 0.854 on every wire; "
                                 "docs/results.md, section 7) or 'auto': 'corrected-mass' where "
                                 "the step allows it, else 'trapezoidal'.",
                                 check="choice:auto,trapezoidal,corrected-mass")
    scheme: str = field_spec("gauss-seidel", unit="-", doc="Coupling scheme: 'gauss-seidel' "
                             "(sequential: catenary first with the extrapolated head motion, then "
                             "the FMU with the resulting force), 'jacobi' (parallel: both "
                             "from the same instant, the FMU with the force extrapolated from "
                             "past steps; an SSP run's 'jacobi-held' holds it instead) or "
                             "'iterative' (repeat the step with states restored until the "
                             "interface converges).", check="choice:gauss-seidel,jacobi,iterative")
    extrapolation_order: int = field_spec(2, unit="-", doc="Order (0, 1, 2) of the polynomial "
                                          "extrapolation of the exchanged signals.",
                                          check="choice:0,1,2")
    max_iterations: int = field_spec(20, unit="-", doc="Iterative scheme: most repetitions of a "
                                     "step.", check="positive")
    tolerance_N: float = field_spec(1.0e-3, unit="N", doc="Iterative scheme: convergence tolerance "
                                    "on the contact force.", check="positive")
    settle_s: float = field_spec(0.5, unit="s", doc="Standstill with the pantograph raised before "
                                 "the run (step 3 of the paper's procedure).", check="nonnegative")
    ramp_s: float = field_spec(0.5, unit="s", doc="Time to reach full speed (linear ramp).",
                               check="nonnegative")
    start_position_m: float = field_spec(0.0, unit="m", doc="Pantograph position at the start "
                                         "(with several pantographs: the rearmost one's; the "
                                         "leading one starts its offset ahead).",
                                         check="nonnegative")
    eval_first_span: int = field_spec(3, unit="-", doc="First span (1-based) of the evaluation "
                                      "window.", check="positive", required=True)
    eval_last_span: int = field_spec(8, unit="-", doc="Last span (1-based, inclusive) of the "
                                     "evaluation window; the run ends when the pantograph leaves "
                                     "it.", check="positive", required=True)
    # what 'auto' resolved to (orchestrator.scenario.checks.resolve_auto), None when the
    # key was given: the loaded time_step_s and integrator are always the resolved values,
    # and scenario_table writes 'auto' back while they still are what 'auto' gave
    time_step_auto: float | None = field(default=None, compare=False,
                                         metadata={"internal": True})
    integrator_auto: str | None = field(default=None, compare=False,
                                        metadata={"internal": True})


@dataclass(frozen=True)
class OutputSection:
    """What a run writes and how statistics are taken."""

    directory: str = field_spec("runs", unit="-", doc="Parent folder of run folders (relative to "
                                "the working directory).")
    lowpass_hz: float = field_spec(20.0, unit="Hz", doc="Zero-phase low-pass cut-off applied "
                                   "before the statistics (0 = none).", check="nonnegative")
    plots: bool = field_spec(True, unit="-", doc="Write PNG plots into the run folder.")


@dataclass(frozen=True)
class BandSection:
    """The ensemble of ``pcsim run --band`` / ``pcsim sweep --band``: members drawn around
    the run within the tolerances below (a Latin hypercube, seeded), each run like the
    nominal one; every statistic is reported with its band (min..max) and every check reads
    pass, fail or marginal. The defaults and where each comes from: docs/band.md."""

    members: int = field_spec(8, unit="-", doc="Members besides the nominal run (the band is "
                              "min..max over them and the nominal run).", check="positive")
    seed: int = field_spec(0, unit="-", doc="Seed of the draw: the same seed gives the same "
                           "members.", check="nonnegative")
    speed_kmh: float = field_spec(1.0, unit="km/h", doc="Half-width of the running speed's "
                                  "range (+-).", check="nonnegative")
    tension_pct: float = field_spec(2.0, unit="%", doc="Half-width of each wire's tension "
                                    "(contact wire and messenger, drawn independently, as "
                                    "effects.tension factors: the dropper lengths stay as "
                                    "built).", check="nonnegative")
    static_force_pct: float = field_spec(5.0, unit="%", doc="Half-width of the pantograph's "
                                         "static force.", check="nonnegative")
    dropper_mm: float = field_spec(2.0, unit="mm", doc="Half-width of each dropper position's "
                                   "length error (effects.dropper_pattern, the same in every "
                                   "span).", check="nonnegative")


@dataclass(frozen=True)
class Scenario:
    """One study. ``source`` is the file it came from (for messages and relative paths)."""

    catenary: CatenaryParams = field_spec(doc="The catenary.")
    contact: ContactParams = field_spec(ContactParams(), doc="Pan-head / wire contact.")
    pantograph: PantographSection = field_spec(PantographSection(), doc="The pantograph FMU.")
    pantographs: tuple[PantographEntry, ...] = field_spec((), unit="-", doc="Several pantographs "
                                                          "(see [[pantographs]]); not given: one, "
                                                          "the [pantograph].")
    vehicle: VehicleSection = field_spec(VehicleSection(), doc="The vehicle under the "
                                         "pantograph (not given: a fixed base).")
    track: TrackSection = field_spec(TrackSection(), doc="The track's curves and tunnels "
                                     "(not given: straight, in the open).")
    simulation: SimulationSection = field_spec(SimulationSection(), doc="Simulation settings.")
    output: OutputSection = field_spec(OutputSection(), doc="Output settings.")
    effects: EffectsSection = field_spec(EffectsSection(), doc="Effects the plain model lacks "
                                         "(calibration).")
    band: BandSection = field_spec(BandSection(), doc="Tolerances of the band (pcsim run "
                                   "--band).")
    name: str = field_spec("scenario", unit="-", doc="Short name of the study (used in run "
                           "folders); not inherited through extends. Not given: the file's name "
                           "without .toml.")
    description: str = field_spec("", unit="-", doc="Free text; not inherited through extends.")
    source: str = field(default="<memory>", metadata={"internal": True})
    # the scenarios this one extends, nearest first (file paths or builtin:NAME.toml)
    extends_chain: tuple[str, ...] = field(default=(), compare=False,
                                           metadata={"internal": True})

    def with_overrides(self, **catenary_overrides: Any) -> "Scenario":
        """A copy with some catenary fields replaced, validated like a file."""
        cat = replace(self.catenary, **catenary_overrides)
        problems = [f"{self.source}: {p}" for p in check_geometry(cat)]
        if problems:
            raise InputError(problems)
        return replace(self, catenary=cat, simulation=resolve_auto_steps(cat, self.simulation))


def pantograph_sections(sc: Scenario) -> list[tuple[str, float, PantographSection]]:
    """The run's pantographs, leading first, as ``(name, offset_m, section)``: the
    ``[[pantographs]]`` entries, or the one ``[pantograph]`` (named "pantograph", offset
    0) when there are none."""
    if not sc.pantographs:
        return [("pantograph", 0.0, sc.pantograph)]
    return [(p.name, p.offset_m, p) for p in sc.pantographs]


def one_pantograph(sc: Scenario, what: str) -> None:
    """Refuse a scenario with several pantographs where ``what`` supports one (an
    :class:`InputError` naming the command or feature)."""
    if len(sc.pantographs) > 1:
        raise InputError(f"{sc.source}: pantographs: {what} supports one pantograph; this "
                         f"scenario has {len(sc.pantographs)} "
                         f"({', '.join(p.name for p in sc.pantographs)})")


def resolve_relative(sc: Scenario, rel: str) -> Path:
    """A path given in the scenario, relative to the scenario file's folder."""
    p = Path(rel)
    if p.is_absolute() or is_builtin(sc.source) or sc.source == "<memory>":
        return p
    return Path(sc.source).parent / p


AUTO = "auto"


def resolve_auto_steps(cat: CatenaryParams, sim: SimulationSection,
                       time_step: bool | None = None, integrator: bool | None = None
                       ) -> SimulationSection:
    """``sim`` with ``time_step_s`` and ``integrator`` resolved where they are 'auto' (the
    flags; None: where ``sim`` says they still are what 'auto' gave): the step by
    :func:`catenary_fe.dynamic.auto_time_step_s` for ``cat``'s mesh and the macro step, the
    integrator 'corrected-mass' where the step allows it on every wire, else 'trapezoidal'
    (an explicit step too long for it: the rule is unconditionally stable)."""
    if time_step is None:
        time_step = sim.time_step_auto is not None and sim.time_step_auto == sim.time_step_s
    if integrator is None:
        integrator = sim.integrator_auto is not None and sim.integrator_auto == sim.integrator
    dt = auto_time_step_s(cat, sim.macro_step_s) if time_step else sim.time_step_s
    integ = sim.integrator
    if integrator:
        integ = "corrected-mass" if corrected_mass_allowed(cat, dt) else "trapezoidal"
    return replace(sim, time_step_s=dt, integrator=integ,
                   time_step_auto=dt if time_step else None,
                   integrator_auto=integ if integrator else None)


def as_written(sim: SimulationSection, name: str) -> Any:
    """``time_step_s`` or ``integrator`` of ``sim`` as a file says it: 'auto' while the value
    is what 'auto' resolved to, else the value; any other field's value."""
    value = getattr(sim, name)
    auto = {"time_step_s": sim.time_step_auto, "integrator": sim.integrator_auto}.get(name)
    return AUTO if auto is not None and auto == value else value
