"""Scenario files: one TOML file describes one study.

The schema is the set of frozen dataclasses below (and those of ``catenary_fe.params``); each
field's metadata gives its unit, meaning and check, and ``docs/scenario.md`` is generated from
it (``pcsim scenario-doc``), so the reference cannot drift from the code.

Loading collects every problem (unknown or misspelt key with a suggestion, missing key, wrong
type, out-of-range value, inconsistent geometry) and raises one :class:`InputError` naming the
file and the dotted key of each.
"""

from __future__ import annotations

import math
import tomllib
import typing
from dataclasses import MISSING, dataclass, field, fields, is_dataclass, replace
from importlib import resources
from pathlib import Path
from typing import Any

from catenary_fe.errors import InputError
from catenary_fe.mesh import check_dropper_order, check_geometry
from catenary_fe.params import CatenaryParams, ContactParams, _f
from orchestrator.scenario.effects import EffectsSection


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

    contact_force: str = _f("contact_force", unit="-", doc="FMU input: contact force on the "
                            "head, compressive positive (pushes the head down).")
    contact_force_scale: float = _f(1.0, unit="N per FMU unit", doc="Scale of the contact "
                                    "force input (negative: the FMU's force points the other "
                                    "way).", check="nonzero")
    head_displacement: str = _f("head_displacement", unit="-", doc="FMU output: vertical "
                                "position of the head, upward positive.")
    head_displacement_scale: float = _f(1.0, unit="m per FMU unit", doc="Scale of the head "
                                        "displacement output (negative: the FMU's "
                                        "displacement points down).", check="nonzero")
    head_displacement_offset_m: float | None = _f(None, unit="m", doc="Where the FMU's "
                                                  "head-displacement zero lies in the wire's "
                                                  "frame (e.g. -5.3 for an FMU reporting the "
                                                  "height above the rail in mm under a 5.3 m "
                                                  "contact wire). Not given: read at t0, "
                                                  "assuming the FMU starts in static "
                                                  "equilibrium under the static force where "
                                                  "the master puts the head (the offset is 0 "
                                                  "when it honours initial_position). Given: "
                                                  "the initial position is handed to the FMU "
                                                  "in its own frame, and a head away from "
                                                  "that position at t0 is reported.")
    head_velocity: str = _f("head_velocity", unit="-", doc="FMU output: vertical velocity of "
                            "the head, upward positive.")
    head_velocity_scale: float = _f(1.0, unit="m/s per FMU unit", doc="Scale of the head "
                                    "velocity output (negative: points down).",
                                    check="nonzero")
    static_force: str = _f("static_force", unit="-", doc="FMU parameter receiving the static "
                           "uplift force ('' = the FMU has none).")
    static_force_scale: float = _f(1.0, unit="N per FMU unit", doc="Scale of the static force "
                                   "parameter (negative: the FMU counts it downward).",
                                   check="nonzero")
    initial_position: str = _f("head_initial_position", unit="-", doc="FMU parameter: head "
                               "position at t0, in the FMU's frame (as head_displacement); "
                               "the FMU starts in static equilibrium there ('' = none).")
    initial_position_scale: float = _f(1.0, unit="m per FMU unit", doc="Scale of the initial "
                                       "position parameter (negative: points down).",
                                       check="nonzero")
    frame_force: str = _f("frame_force", unit="-", doc="Optional FMU input: extra upward force "
                          "on the frame (used by effects.frame_friction; '' = none; an FMU "
                          "without it cannot take that effect).")
    frame_force_scale: float = _f(1.0, unit="N per FMU unit", doc="Scale of the frame force "
                                  "input.", check="nonzero")
    upper_frame_force: str = _f("upper_frame_force", unit="-", doc="Optional FMU input: "
                                "extra upward force on the frame under the head suspension "
                                "(the reaction of effects.head_stiffness_nonlinear; '' or "
                                "absent = that force acts on the head alone).")
    upper_frame_force_scale: float = _f(1.0, unit="N per FMU unit", doc="Scale of the upper "
                                        "frame force input.", check="nonzero")
    frame_velocity: str = _f("lower_frame_velocity", unit="-", doc="Optional FMU output: "
                             "velocity of the frame that frame_force acts on, upward (used by "
                             "effects.frame_friction; '' or absent = the head velocity).")
    frame_velocity_scale: float = _f(1.0, unit="m/s per FMU unit", doc="Scale of the frame "
                                     "velocity output.", check="nonzero")
    frame_displacement: str = _f("frame_displacement", unit="-", doc="Optional FMU output: "
                                 "position of the frame under the head suspension, upward "
                                 "(the head's stroke for effects.head_stiffness_nonlinear; '' "
                                 "or absent = the head's motion about its slow average).")
    frame_displacement_scale: float = _f(1.0, unit="m per FMU unit", doc="Scale of the frame "
                                         "displacement output.", check="nonzero")


@dataclass(frozen=True)
class PantographSection:
    """Which pantograph FMU to use and how to set it up."""

    fmu: str = _f("builtin:Pantograph3DOF", unit="-", doc="A built-in FMU, built on first use "
                  "(into the user cache, see the README): 'builtin:Pantograph3DOF' (ours, "
                  "pythonfmu), "
                  "'builtin:Panto3DOF_C' (the same model as a vendor-style C FMU, kN) or "
                  "'builtin:Panto2Mass_C' (a two-mass C FMU); or a path to an FMI 2.0 "
                  "co-simulation FMU, relative to the scenario file.", required=True)
    static_force_N: float = _f(145.0, unit="N", doc="Static uplift force on the lower frame.",
                               check="positive", required=True)
    parameters: dict[str, float] = _f(default_factory=dict, unit="FMU units", doc="FMU "
                                      "parameters set by name before initialisation, e.g. "
                                      "m1 = 6.0 (not given: the FMU's own values). Inherited "
                                      "key by key through extends, unless the extending file "
                                      "names another pantograph.fmu.")
    mapping: FmuMapping = _f(FmuMapping(), doc="Interface mapping onto the FMU's variables "
                             "(inherited like parameters).")
    process: str = _f("auto", unit="-", doc="Where the FMU runs: 'in' (in pcsim's process: "
                      "fastest, but an FMU that crashes or hangs takes the run with it), "
                      "'child' (a child process: a crash, abort or hang becomes a clean error "
                      "and the rows before it are kept) or 'auto' ('in' for the built-in FMUs, "
                      "'child' for any other FMU).", check="choice:auto,in,child")
    call_timeout_s: float = _f(10.0, unit="s", doc="With the FMU in a child process: longest "
                               "wait for one FMU call (e.g. a doStep) before the FMU is "
                               "declared hung and the run fails (instantiation and "
                               "initialisation get at least 60 s).", check="positive")


PANTOGRAPH_NAME_RE = r"[A-Za-z_][A-Za-z0-9_-]*"


@dataclass(frozen=True)
class PantographEntry(PantographSection):
    """One of several pantographs: an entry of the top-level array of tables
    ``[[pantographs]]``. Besides its name and offset it takes any key of ``[pantograph]``,
    each defaulting to ``[pantograph]``'s value (``fmu``, ``static_force_N``, ``parameters``,
    ``mapping``, ``process``, ``call_timeout_s``); an entry that names another ``fmu`` drops
    the inherited ``parameters`` and ``mapping``, as ``extends`` does."""

    name: str = _f("", unit="-", doc="Name of the pantograph; prefixes its result columns "
                   "(NAME.contact_force_N). Letters, digits, _ and -, starting with a letter "
                   "or _; unique. Not given: p1, p2, ... by the entry's place in the file.")
    offset_m: float = _f(0.0, unit="m", doc="Distance behind the leading pantograph (exactly "
                         "one entry has 0: the leading one). Entries are kept in order of "
                         "offset, leading first.", check="nonnegative", required=True)
    # the entry's own keys as written (after relative FMU paths were rebased): what
    # scenario_table writes back, so that the other keys keep following [pantograph]
    given: dict = field(default_factory=dict, compare=False, metadata={"internal": True})


@dataclass(frozen=True)
class SimulationSection:
    """Time integration, coupling and the run procedure."""

    speed_kmh: float = _f(305.0, unit="km/h", doc="Running speed after the ramp.",
                          check="positive", required=True)
    time_step_s: float = _f(2.5e-4, unit="s", doc="Time step of the FE catenary stepper "
                            "(0.25 ms: statistics converged to about 1 % at 250-450 km/h; 1 ms "
                            "is off by up to 30 % where contact is lost, docs/results.md).",
                            check="positive")
    macro_step_s: float = _f(1.0e-3, unit="s", doc="Co-simulation macro step H (a whole "
                             "multiple of time_step_s).", check="positive")
    scheme: str = _f("gauss-seidel", unit="-", doc="Coupling scheme: 'gauss-seidel' "
                     "(sequential: catenary first with the extrapolated head motion, then the "
                     "FMU with the resulting force), 'jacobi' (parallel) or 'iterative' (repeat "
                     "the step with states restored until the interface converges).",
                     check="choice:gauss-seidel,jacobi,iterative")
    extrapolation_order: int = _f(2, unit="-", doc="Order (0, 1, 2) of the polynomial "
                                  "extrapolation of the exchanged signals.",
                                  check="choice:0,1,2")
    max_iterations: int = _f(20, unit="-", doc="Iterative scheme: most repetitions of a step.",
                             check="positive")
    tolerance_N: float = _f(1.0e-3, unit="N", doc="Iterative scheme: convergence tolerance on "
                            "the contact force.", check="positive")
    settle_s: float = _f(0.5, unit="s", doc="Standstill with the pantograph raised before the "
                         "run (step 3 of the paper's procedure).", check="nonnegative")
    ramp_s: float = _f(0.5, unit="s", doc="Time to reach full speed (linear ramp).",
                       check="nonnegative")
    start_position_m: float = _f(0.0, unit="m", doc="Pantograph position at the start (with "
                                 "several pantographs: the rearmost one's; the leading one "
                                 "starts its offset ahead).", check="nonnegative")
    eval_first_span: int = _f(3, unit="-", doc="First span (1-based) of the evaluation window.",
                              check="positive", required=True)
    eval_last_span: int = _f(8, unit="-", doc="Last span (1-based, inclusive) of the evaluation "
                             "window; the run ends when the pantograph leaves it.",
                             check="positive", required=True)


@dataclass(frozen=True)
class OutputSection:
    """What a run writes and how statistics are taken."""

    directory: str = _f("runs", unit="-", doc="Parent folder of run folders (relative to the "
                        "working directory).")
    lowpass_hz: float = _f(20.0, unit="Hz", doc="Zero-phase low-pass cut-off applied before "
                           "the statistics (0 = none).", check="nonnegative")
    plots: bool = _f(True, unit="-", doc="Write PNG plots into the run folder.")


@dataclass(frozen=True)
class Scenario:
    """One study. ``source`` is the file it came from (for messages and relative paths)."""

    catenary: CatenaryParams = _f(doc="The catenary.")
    contact: ContactParams = _f(ContactParams(), doc="Pan-head / wire contact.")
    pantograph: PantographSection = _f(PantographSection(), doc="The pantograph FMU.")
    pantographs: tuple[PantographEntry, ...] = _f((), unit="-", doc="Several pantographs "
                                                  "(see [[pantographs]]); not given: one, "
                                                  "the [pantograph].")
    simulation: SimulationSection = _f(SimulationSection(), doc="Simulation settings.")
    output: OutputSection = _f(OutputSection(), doc="Output settings.")
    effects: EffectsSection = _f(EffectsSection(), doc="Effects the plain model lacks "
                                 "(calibration).")
    name: str = _f("scenario", unit="-", doc="Short name of the study (used in run folders); "
                   "not inherited through extends. Not given: the file's name without .toml.")
    description: str = _f("", unit="-", doc="Free text; not inherited through extends.")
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
        return replace(self, catenary=cat)


# --------------------------------------------------------------------------- names

def _tokens(name: str) -> list[str]:
    """``'panto.k_frame'`` -> ``['panto', 'k', 'frame']``; camelCase and digit runs split too,
    all lower case, so separators and case do not count as differences."""
    import re

    out: list[str] = []
    for part in re.split(r"[._\-\s/:\[\]]+", name):
        out += [t.lower() for t in re.findall(r"[A-Z]+(?![a-z])|[A-Z]?[a-z]+|[0-9]+", part)]
    return out


def _edit_distance(a: str, b: str) -> int:
    """Optimal-string-alignment distance (insert, delete, substitute, swap neighbours)."""
    d = [[i + j if i * j == 0 else 0 for j in range(len(b) + 1)] for i in range(len(a) + 1)]
    for i in range(1, len(a) + 1):
        for j in range(1, len(b) + 1):
            d[i][j] = min(d[i - 1][j] + 1, d[i][j - 1] + 1,
                          d[i - 1][j - 1] + (a[i - 1] != b[j - 1]))
            if i > 1 and j > 1 and a[i - 1] == b[j - 2] and a[i - 2] == b[j - 1]:
                d[i][j] = min(d[i][j], d[i - 2][j - 2] + 1)
    return d[-1][-1]


def _token_typo(a: str, b: str) -> int | None:
    """Cost of ``a`` being a slip for the word ``b`` (None: a different word). A missing or
    extra letter, or an abbreviation (``v`` for ``vel``), counts at any length; a changed or
    swapped letter only in words of three letters or more, since in short symbols one letter
    is the meaning (``k`` and ``m``, ``k1`` and ``k2`` are different quantities)."""
    if a == b:
        return 0
    if b.startswith(a) or a.startswith(b):
        return 1
    d = _edit_distance(a, b)
    if d == 1 and (len(a) != len(b) or min(len(a), len(b)) >= 3):
        return 1
    if d == 2 and min(len(a), len(b)) >= 7:
        return 2
    return None


def _name_cost(name: str, cand: str) -> int | None:
    """How far ``name`` is from ``cand`` as a slip (None: not a slip). Word by word: one
    word mistyped, or one word left out or added (``span`` for ``span_m``, a unit suffix of
    up to two words at the end)."""
    a, b = _tokens(name), _tokens(cand)
    if not a or not b:
        return None
    if a == b:
        return 0
    if len(a) == len(b):
        diff = [i for i in range(len(a)) if a[i] != b[i]]
        return _token_typo(a[diff[0]], b[diff[0]]) if len(diff) == 1 else None
    short, long_ = (a, b) if len(a) < len(b) else (b, a)
    extra = len(long_) - len(short)
    if long_[:len(short)] == short and extra <= 2:
        return extra  # a unit suffix left out or added
    if extra == 1:
        for i in range(len(long_)):
            if long_[:i] + long_[i + 1:] == short:
                return 1
    return None


def close_matches(name: str, candidates, n: int = 1) -> list[str]:
    """The candidates ``name`` is plausibly a slip for, best first (at most ``n``). Only close
    matches: a name that merely shares a prefix or a suffix gets none."""
    scored = []
    for c in candidates:
        cost = _name_cost(name, c)
        if cost is not None and c != name:
            scored.append((cost, _edit_distance(name.lower(), c.lower()), c))
    return [c for *_, c in sorted(scored)[:n]]


# --------------------------------------------------------------------------- loading

_MAX_INT = 2**53  # integers beyond this do not survive the float arithmetic they feed


def _optional_inner(tp):
    """``float`` for ``float | None``; None if ``tp`` is not an optional type."""
    import types

    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) == 1:
            return args[0]
    return None


def _type_name(tp) -> str:
    origin = typing.get_origin(tp)
    inner = _optional_inner(tp)
    if inner is not None:
        return _type_name(inner)
    if tp is float:
        return "a number"
    if tp is int:
        return "an integer"
    if tp is str:
        return "a string"
    if tp is bool:
        return "true or false"
    if origin is tuple:
        return "an array of finite numbers"
    if origin is dict:
        return "a table of numbers"
    if is_dataclass(tp):
        return "a table"
    return str(tp)


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _finite(v) -> bool:
    """A TOML number that is a finite float (an integer too large for a float is not)."""
    try:
        return _is_number(v) and math.isfinite(float(v))
    except OverflowError:
        return False


def _convert(value, tp, key: str, errors: list[str]):
    """Convert a TOML value to the field type, or record a problem and return MISSING."""
    origin = typing.get_origin(tp)
    inner = _optional_inner(tp)
    if inner is not None:
        return _convert(value, inner, key, errors)
    if is_dataclass(tp):
        if not isinstance(value, dict):
            errors.append(f"{key}: expected a table, got {_show_bad(value)}")
            return MISSING
        return _build(tp, value, key, errors)
    if tp is float:
        if _finite(value):
            return float(value)
    elif tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            if abs(value) <= _MAX_INT:
                return value
            errors.append(f"{key}: integer {value} is out of range (at most 2^53)")
            return MISSING
    elif tp is bool:
        if isinstance(value, bool):
            return value
    elif tp is str:
        if isinstance(value, str):
            if "\x00" in value:
                errors.append(f"{key}: contains a NUL character")
                return MISSING
            return value
    elif origin is tuple and is_dataclass(typing.get_args(tp)[0]):  # an array of tables
        if isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            n_err = len(errors)
            items = [_build(typing.get_args(tp)[0], v, f"{key}[{i}]", errors)
                     for i, v in enumerate(value, 1)]
            return tuple(items) if len(errors) == n_err else MISSING
        errors.append(f"{key}: expected an array of tables ([[{key}]] sections), got "
                      f"{_show_bad(value)}")
        return MISSING
    elif origin is tuple:
        if isinstance(value, list) and value and all(_finite(v) for v in value):
            return tuple(float(v) for v in value)
        if isinstance(value, list) and value:
            bad = next(i for i, v in enumerate(value) if not _finite(v))
            errors.append(f"{key}: expected an array of finite numbers, got "
                          f"{_show_bad(value[bad])} at index {bad}")
            return MISSING
    elif origin is dict:
        if isinstance(value, dict):
            bad = [k for k, v in value.items() if not _finite(v)]
            if bad:
                k = bad[0]
                errors.append(f"{key}.{k}: expected a finite number, got {_show_bad(value[k])}")
                return MISSING
            return {k: float(v) for k, v in value.items()}
    errors.append(f"{key}: expected {_type_name(tp)}, got {_show_bad(value)}")
    return MISSING


def _show_bad(value) -> str:
    """A bad value for a message: short, one line."""
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _check(value, check: str | None, key: str, errors: list[str]) -> None:
    if check is None or value is MISSING or value is None:
        return
    if check == "positive" and not value > 0:
        errors.append(f"{key}: must be > 0, got {value!r}")
    elif check == "nonnegative" and not value >= 0:
        errors.append(f"{key}: must be >= 0, got {value!r}")
    elif check == "nonzero" and value == 0:
        errors.append(f"{key}: must not be 0 (a negative value flips the direction)")
    elif check.startswith("choice:"):
        choices = check.split(":", 1)[1].split(",")
        if str(value) not in choices:
            errors.append(f"{key}: must be one of {', '.join(choices)}; got {value!r}")


def _has_required(cls) -> bool:
    """Whether a section must appear in a file (it has a key with no default)."""
    hints = typing.get_type_hints(cls)
    for f in fields(cls):
        if f.metadata.get("internal"):
            continue
        if (f.default is MISSING and f.default_factory is MISSING) or \
                f.metadata.get("required") is True:
            return True
        if is_dataclass(hints[f.name]) and _has_required(hints[f.name]):
            return True
    return False


def _is_required(f, table: dict) -> bool:
    if f.default is MISSING and f.default_factory is MISSING:
        return True
    req = f.metadata.get("required")
    if isinstance(req, str) and req.startswith("unless:"):
        return req.split(":", 1)[1] not in table
    return req is True


def _build(cls, table: dict, prefix: str, errors: list[str]):
    hints = typing.get_type_hints(cls)
    flds = {f.name: f for f in fields(cls) if not f.metadata.get("internal")}
    for k in table:
        if k not in flds:
            near = close_matches(k, [*flds, *(["extends"] if cls is Scenario else [])])
            hint = f"; did you mean '{near[0]}'?" if near else \
                f"; valid keys: {', '.join(sorted(flds))}"
            errors.append(f"{prefix + '.' if prefix else ''}{k}: unknown key{hint}")
    kwargs = {}
    n_err = len(errors)
    for name, f in flds.items():
        key = f"{prefix}.{name}" if prefix else name
        if name in table:
            v = _convert(table[name], hints[name], key, errors)
            _check(v, f.metadata.get("check"), key, errors)
            if v is not MISSING:
                kwargs[name] = v
        elif _is_required(f, table):
            req = f.metadata.get("required")
            alt = f" (or {req.split(':', 1)[1]})" if isinstance(req, str) else ""
            errors.append(f"{key}: required key is missing{alt}: "
                          f"{f.metadata.get('doc', '').rstrip('.')}")
        elif is_dataclass(hints[name]) and _has_required(hints[name]):
            _build(hints[name], {}, key, errors)  # names the keys the section must give
    if len(errors) > n_err:
        return MISSING
    return cls(**kwargs)


def _check_wire(w, key: str) -> list[str]:
    if w.bending_stiffness_N_m2 > 0 or (w.area_mm2 > 0 and w.youngs_modulus_GPa > 0):
        return []
    return [f"{key}: the bending stiffness is unknown: give bending_stiffness_N_m2 > 0, or "
            f"area_mm2 > 0 and youngs_modulus_GPa > 0"]


def _check_cross(sc: Scenario) -> list[str]:
    """Checks across fields and sections, each naming its dotted key."""
    p = [f"catenary.{m}" if not m.startswith("catenary") else m
         for m in check_geometry(sc.catenary)]
    p += _check_wire(sc.catenary.messenger, "catenary.messenger")
    p += _check_wire(sc.catenary.contact_wire, "catenary.contact_wire")
    sim = sc.simulation
    ratio = sim.macro_step_s / sim.time_step_s
    if not math.isfinite(ratio) or abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
        p.append(f"simulation.macro_step_s: must be a whole multiple of simulation.time_step_s "
                 f"({sim.time_step_s:g} s), got {sim.macro_step_s:g} s")
    nyquist = 0.5 / sim.macro_step_s
    if sc.output.lowpass_hz >= nyquist:
        p.append(f"output.lowpass_hz: {sc.output.lowpass_hz:g} Hz is at or above the Nyquist "
                 f"frequency {nyquist:g} Hz of the macro step; choose a lower cut-off (or 0 "
                 "for no filter)")
    n = sc.catenary.n_spans
    if not 1 <= sim.eval_first_span <= sim.eval_last_span <= n:
        p.append(f"simulation.eval_first_span/eval_last_span: need 1 <= first <= last <= "
                 f"catenary.n_spans ({n}), got {sim.eval_first_span}..{sim.eval_last_span}")
    elif sim.start_position_m >= (sim.eval_first_span - 1) * sc.catenary.span_m:
        p.append(f"simulation.start_position_m: must lie before the evaluation window, which "
                 f"starts at {(sim.eval_first_span - 1) * sc.catenary.span_m:g} m")
    elif sc.pantographs:
        p += _check_pantographs(sc)
    return p


def _check_pantographs(sc: Scenario) -> list[str]:
    """``[[pantographs]]``: names, offsets, and a line long enough for the leading one."""
    import re

    p: list[str] = []
    ents = sc.pantographs  # in file order here: the keys name the entries as written
    seen: dict[str, int] = {}
    for i, e in enumerate(ents, 1):
        if not re.fullmatch(PANTOGRAPH_NAME_RE, e.name):
            p.append(f"pantographs[{i}].name: {e.name!r} is not a usable name (letters, "
                     "digits, _ and -, starting with a letter or _: it prefixes the result "
                     "columns)")
        elif e.name in seen:
            p.append(f"pantographs[{i}].name: {e.name!r} is already the name of "
                     f"pantographs[{seen[e.name]}]; names must be unique")
        seen.setdefault(e.name, i)
    leading = [i for i, e in enumerate(ents, 1) if e.offset_m == 0]
    if len(leading) != 1:
        p.append("pantographs: exactly one entry must have offset_m = 0 (the leading "
                 "pantograph); " + (f"got {len(leading)} (pantographs"
                                    f"{', pantographs'.join(f'[{i}]' for i in leading)})"
                                    if leading else "none has"))
    offs: dict[float, int] = {}
    for i, e in enumerate(ents, 1):
        if e.offset_m in offs and e.offset_m != 0:
            p.append(f"pantographs[{i}].offset_m: {e.offset_m:g} m is also pantographs"
                     f"[{offs[e.offset_m]}]'s; two pantographs cannot share a position")
        offs.setdefault(e.offset_m, i)
    if p:
        return p
    cat, sim = sc.catenary, sc.simulation
    lead = max(e.offset_m for e in ents)
    w0, w1 = (sim.eval_first_span - 1) * cat.span_m, sim.eval_last_span * cat.span_m
    if sim.start_position_m + lead >= w0:
        p.append(f"pantographs: the leading pantograph starts {lead:g} m ahead of "
                 f"simulation.start_position_m ({sim.start_position_m:g} m), at "
                 f"{sim.start_position_m + lead:g} m, not before the evaluation window "
                 f"(from {w0:g} m): its statistics would include the standstill; use "
                 f"simulation.eval_first_span >= "
                 f"{math.floor((sim.start_position_m + lead) / cat.span_m) + 2}")
    margin = 2 * cat.element_length_m  # as prepare keeps the end of the run off the anchor
    x_end = min(w1 + 0.1 * cat.span_m, cat.length_m - margin) + lead
    if x_end > cat.length_m - margin + 1e-9:
        need = math.ceil((w1 + 0.1 * cat.span_m + lead + margin) / cat.span_m - 1e-9)
        p.append(f"catenary.n_spans: the leading pantograph, {lead:g} m ahead, would run to "
                 f"{x_end:g} m, past the line's end margin ({cat.length_m - margin:g} m) "
                 f"when the rearmost leaves the evaluation window; needs catenary.n_spans "
                 f">= {need} (has {cat.n_spans})")
    return p


def _cross_of_raw(data: dict) -> list[str]:
    """The cross-key checks on a file that failed elsewhere, on whatever values parsed, so
    all problems show at once. Each check runs only when the values it needs are sound."""
    from types import SimpleNamespace

    def num(table, key, default=None):
        v = table.get(key, default) if isinstance(table, dict) else default
        return float(v) if _finite(v) else None

    def default(cls, name):
        return next(f.default for f in fields(cls) if f.name == name)

    def small_int(v):
        return isinstance(v, int) and not isinstance(v, bool) and abs(v) <= _MAX_INT

    out: list[str] = []
    cat = data.get("catenary") if isinstance(data.get("catenary"), dict) else {}
    x = cat.get("dropper_x_m")
    x_ok = isinstance(x, list) and x and all(_finite(v) for v in x)
    if x_ok:
        out += check_dropper_order([float(v) for v in x])
    span = num(cat, "span_m")
    h = num(cat, "element_length_m", default(CatenaryParams, "element_length_m"))
    if x_ok and span and span > 0 and h and h > 0:
        ns = SimpleNamespace(span_m=span, dropper_x_m=tuple(float(v) for v in x),
                             element_length_m=h)
        out += [m for m in check_geometry(ns) if "strictly increasing" not in m]
    simt = data.get("simulation") if isinstance(data.get("simulation"), dict) else {}
    first = simt.get("eval_first_span", default(SimulationSection, "eval_first_span"))
    last = simt.get("eval_last_span", default(SimulationSection, "eval_last_span"))
    n = cat.get("n_spans", default(CatenaryParams, "n_spans"))
    if all(small_int(v) for v in (first, last, n)) and not 1 <= first <= last <= n:
        out.append(f"simulation.eval_first_span/eval_last_span: need 1 <= first <= last <= "
                   f"catenary.n_spans ({n}), got {first}..{last}")
    return out


# --------------------------------------------------------------------------- files, extends

BUILTIN = "builtin:"


def builtin_scenarios() -> list[str]:
    """Names of the built-in scenarios (``orchestrator/scenario/builtin/NAME.toml``), usable as
    ``extends = "NAME"`` or as the scenario argument ``builtin:NAME``."""
    folder = resources.files("orchestrator.scenario").joinpath("builtin")
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def _builtin_source(name: str) -> str:
    return f"{BUILTIN}{name}.toml"


def _decode(raw: bytes, src: str) -> dict:
    """The TOML table of a file's bytes; anything that is not UTF-8 TOML text is one
    InputError naming the file."""
    if b"\x00" in raw:
        raise InputError(f"{src}: is a binary file, not a TOML text file (it contains NUL "
                         f"bytes)")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise InputError(f"{src}: is not UTF-8 text (byte 0x{raw[exc.start]:02x} at line "
                         f"{line}); save the scenario as UTF-8") from None
    text = text.removeprefix("\ufeff")  # a byte-order mark some editors write
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{src}: not valid TOML: {exc}") from None
    except RecursionError:
        raise InputError(f"{src}: not valid TOML: nested too deeply") from None
    return data


def _read_ref(ref: str, base_dir: Path | None, where: str) -> tuple[dict, str, Path | None, str]:
    """Read a scenario named by ``ref``: ``builtin:NAME``, a built-in NAME, or a path
    (relative to ``base_dir``). Returns (table, source for messages, folder of the file or
    None for a built-in, identity for cycle detection). ``where`` prefixes the errors."""
    names = builtin_scenarios()
    bare = ref.removeprefix(BUILTIN).removesuffix(".toml")
    is_named = ref.startswith(BUILTIN) or ("/" not in ref and "\\" not in ref and
                                           not ref.endswith(".toml"))
    if is_named:
        if bare in names:
            src = _builtin_source(bare)
            raw = resources.files("orchestrator.scenario").joinpath(f"builtin/{bare}.toml").read_bytes()
            return _decode(raw, src), src, None, src
        if ref.startswith(BUILTIN):
            raise InputError(f"{where}: no built-in scenario '{bare}'; built-in: "
                             f"{', '.join(names)}")
    if "\x00" in ref:
        raise InputError(f"{where}: contains a NUL character")
    p = Path(ref).expanduser()
    if not p.is_absolute() and base_dir is not None:
        p = base_dir / p
    try:
        raw = p.read_bytes()
    except OSError as exc:
        hint = f" (built-in scenarios: {', '.join(names)})" if is_named else ""
        raise InputError(f"{where}: cannot read scenario file {p} "
                         f"({exc.strerror or exc}){hint}") from None
    return _decode(raw, str(p)), str(p), p.parent, str(p.resolve())


def _leaf_keys(table: dict, prefix: str = "") -> list[str]:
    out = []
    for k, v in table.items():
        key = f"{prefix}{k}"
        out += _leaf_keys(v, key + ".") if isinstance(v, dict) else [key]
    return out


def _is_path_ref(fmu) -> bool:
    return isinstance(fmu, str) and not fmu.startswith(BUILTIN) and "\x00" not in fmu


def _fmu_ref(fmu):
    """An FMU reference as compared by the FMU-switch rule: paths normalised."""
    import os

    return os.path.normpath(fmu) if _is_path_ref(fmu) and fmu else fmu


def merge_tables(base: dict, layer: dict, prov: dict[str, str] | None = None,
                 layer_source: str = "") -> dict:
    """``layer`` over ``base`` key by key (tables merge, values and arrays are replaced),
    as ``extends`` and ``--set`` do. One rule beyond that: when the layer names another
    ``pantograph.fmu``, the base's ``pantograph.parameters`` and ``pantograph.mapping``
    are dropped, since they belong to the other FMU (the static force stays: it is the
    line's, not the FMU's). ``prov`` (dotted key -> source), if given, is updated."""
    import copy

    out = copy.deepcopy(base)
    pan, lpan = out.get("pantograph"), layer.get("pantograph")
    if isinstance(pan, dict) and isinstance(lpan, dict) and "fmu" in lpan and \
            _fmu_ref(lpan["fmu"]) != _fmu_ref(pan.get("fmu")):
        for k in ("parameters", "mapping"):
            pan.pop(k, None)
            if prov is not None:
                for key in [q for q in prov if q.startswith(f"pantograph.{k}")]:
                    del prov[key]

    def walk(dst: dict, src: dict, prefix: str) -> None:
        for k, v in src.items():
            key = f"{prefix}{k}"
            if isinstance(v, dict) and isinstance(dst.get(k), dict):
                walk(dst[k], v, key + ".")
                continue
            dst[k] = copy.deepcopy(v)
            if prov is not None:
                for q in [q for q in prov if q == key or q.startswith(key + ".")]:
                    del prov[q]
                for q in (_leaf_keys(v, key + ".") if isinstance(v, dict) else [key]):
                    prov[q] = layer_source

    walk(out, layer, "")
    return out


def _resolve(data: dict, source: str, base_dir: Path | None,
             seen: list[tuple[str, str]]) -> tuple[dict, dict[str, str], list[str]]:
    """``data`` merged over the chain it extends: (table, provenance of every dotted key,
    the sources it extends, nearest first)."""
    data = dict(data)
    ext = data.pop("extends", None)
    if ext is None:
        return data, {k: source for k in _leaf_keys(data)}, []
    if not isinstance(ext, str) or not ext.strip():
        raise InputError(f"{source}: extends: expected the name of a built-in scenario "
                         f"({', '.join(builtin_scenarios())}) or a path to a scenario file, "
                         f"got {_show_bad(ext)}")
    pdata, psrc, pdir, ident = _read_ref(ext.strip(), base_dir, f"{source}: extends")
    idents = [i for i, _ in seen]
    if ident in idents:
        loop = [s for _, s in seen[idents.index(ident):]] + [psrc]
        raise InputError(f"{source}: extends: a cycle: {' -> '.join(loop)}")
    parent, prov, chain = _resolve(pdata, psrc, pdir, seen + [(ident, psrc)])
    for k in ("name", "description"):  # they describe the parent file, not this one
        parent.pop(k, None)
        prov.pop(k, None)
    # a relative FMU path in the parent is relative to the parent's folder ([pantograph]
    # and each [[pantographs]] entry that gives one)
    ents = parent.get("pantographs")
    for pan in [parent.get("pantograph")] + (ents if isinstance(ents, list) else []):
        if isinstance(pan, dict) and _is_path_ref(pan.get("fmu")) and pdir is not None and \
                not Path(pan["fmu"]).is_absolute():
            import os

            target = (pdir / pan["fmu"]).resolve()
            pan["fmu"] = os.path.relpath(target, (base_dir or Path.cwd()).resolve())
    merged = merge_tables(parent, data, prov, source)
    return merged, prov, [psrc] + chain


def _attribute(errors: list[str], prov: dict[str, str], source: str) -> list[str]:
    """Prefix each ``key: problem`` with the file that gave the key (inherited keys name
    the parent file and the file that inherits them)."""
    import re

    out = []
    for e in errors:
        key = re.sub(r"\[\d+\]", "", e.split(": ", 1)[0].replace('"', ""))
        owner = max((q for q in prov if key == q or key.startswith(q + ".")), key=len,
                    default=None)
        src = prov.get(owner, source) if owner else source
        out.append(f"{src}: {e}" + (f" (inherited by {source})" if src != source else ""))
    return out


def parse_scenario(data: dict, source: str = "<memory>", *,
                   base_dir: Path | None = None) -> Scenario:
    """Build a validated :class:`Scenario` from a parsed TOML table.

    A top-level ``extends`` is resolved first (a built-in name, or a path relative to
    ``base_dir``, by default the folder of ``source``), key by key and chains allowed; a
    problem in an inherited key names the file it came from."""
    if base_dir is None and source not in ("<memory>",) and not source.startswith(BUILTIN):
        base_dir = Path(source).parent
    merged, prov, chain = _resolve(data, source, base_dir,
                                   [(str(Path(source).resolve()) if base_dir else source,
                                     source)])
    if "name" not in merged and source != "<memory>":
        merged["name"] = Path(source.removeprefix(BUILTIN)).stem
    errors: list[str] = []
    merged, given = _expand_pantographs(merged)
    sc = _build(Scenario, merged, "", errors)
    problems = _attribute(errors, prov, source)
    if sc is not MISSING:
        problems += [f"{source}: {e}" for e in _check_cross(sc)]
    else:
        problems += [f"{source}: {e}" for e in _cross_of_raw(merged)]
    if problems:
        raise InputError(problems)
    if sc.pantographs:  # leading first, each remembering the keys it gave itself
        ents = [replace(p, given=g) for p, g in zip(sc.pantographs, given)]
        sc = replace(sc, pantographs=tuple(sorted(ents, key=lambda p: p.offset_m)))
    return replace(sc, source=source, extends_chain=tuple(chain))


def _expand_pantographs(merged: dict) -> tuple[dict, list[dict]]:
    """``[[pantographs]]`` entries with ``[pantograph]``'s keys filled in (the FMU-switch
    rule of :func:`merge_tables` applies per entry) and default names p1, p2, ...; returns
    the table and each entry's own keys. Anything that is not an array of tables is left
    for the loader to report."""
    ents = merged.get("pantographs")
    if not (isinstance(ents, list) and ents and all(isinstance(e, dict) for e in ents)):
        return merged, []
    base = merged.get("pantograph") if isinstance(merged.get("pantograph"), dict) else {}
    out, given = [], []
    for i, e in enumerate(ents, 1):
        own = {k: v for k, v in e.items() if k not in ("name", "offset_m")}
        full = merge_tables({"pantograph": base}, {"pantograph": own})["pantograph"]
        full["name"] = e.get("name", f"p{i}")
        if "offset_m" in e:
            full["offset_m"] = e["offset_m"]
        out.append(full)
        given.append({**e, "name": full["name"]})
    return {**merged, "pantographs": out}, given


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


def load_scenario(path: str | Path | None = None) -> Scenario:
    """Load and validate a scenario file; ``None`` gives the built-in paper scenario, and
    ``"builtin:NAME"`` another built-in one."""
    ref = "builtin:paper" if path is None else str(path)
    if not ref.startswith(BUILTIN):
        ref_path = Path(ref)
        try:
            raw = ref_path.read_bytes()
        except OSError as exc:
            raise InputError(f"{ref_path}: cannot read scenario file "
                             f"({exc.strerror or exc})") from None
        except ValueError as exc:  # e.g. a NUL in the path
            raise InputError(f"{ref}: not a usable path ({exc})") from None
        return parse_scenario(_decode(raw, ref), ref, base_dir=ref_path.parent)
    data, src, _, _ = _read_ref(ref, None, ref)
    return parse_scenario(data, src)


def scenario_table(sc: Scenario) -> dict[str, Any]:
    """The TOML-shaped table of a scenario: ``parse_scenario(scenario_table(sc))`` gives
    ``sc`` back (arrays as lists, sub-sections as tables, internal fields and unset optional
    keys left out)."""

    def walk(obj) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for f in fields(obj):
            if f.metadata.get("internal"):
                continue
            v = getattr(obj, f.name)
            if v is None:
                continue
            if is_dataclass(v):
                out[f.name] = walk(v)
            elif isinstance(v, tuple) and v and isinstance(v[0], PantographEntry):
                out[f.name] = [_entry_table(e) for e in v]
            elif isinstance(v, tuple) and not v and f.name == "pantographs":
                continue
            elif isinstance(v, tuple):
                out[f.name] = list(v)
            elif isinstance(v, dict):
                out[f.name] = dict(v)
            else:
                out[f.name] = v
        return out

    return walk(sc)


def _entry_table(e: PantographEntry) -> dict[str, Any]:
    """A ``[[pantographs]]`` entry as written: its own keys (the rest follow
    ``[pantograph]``), with its name and offset."""
    import copy

    return {**copy.deepcopy(e.given), "name": e.name, "offset_m": e.offset_m}


def _toml_key(k: str) -> str:
    import re

    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else _toml_value(k)


def _toml_value(v: Any) -> str:
    import json

    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"no TOML form for {type(v).__name__}")


def toml_text(table: dict[str, Any]) -> str:
    """A TOML document of a scenario-shaped table (values, arrays, nested tables)."""
    lines: list[str] = []

    def is_aot(v) -> bool:  # an array of tables
        return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)

    def section(t: dict, path: list[str], header: str | None = None) -> None:
        scalars = [(k, v) for k, v in t.items() if not isinstance(v, dict) and not is_aot(v)]
        subs = [(k, v) for k, v in t.items() if isinstance(v, dict)]
        if header or path and (scalars or not subs):
            lines.append("")
            lines.append(header or "[" + ".".join(_toml_key(p) for p in path) + "]")
        lines.extend(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in scalars)
        for k, v in subs:
            section(v, path + [k])
        for k, v in t.items():
            if is_aot(v):
                for item in v:
                    section(item, path + [k],
                            "[[" + ".".join(_toml_key(p) for p in path + [k]) + "]]")

    section(table, [])
    return "\n".join(lines).lstrip("\n") + "\n"


def split_dotted_key(key: str) -> list[str]:
    """``'pantograph.parameters."panto.m1"'`` -> ``['pantograph', 'parameters', 'panto.m1']``
    (TOML's dotted-key syntax: a quoted part may contain dots)."""
    parts, buf, quoted = [], "", False
    for ch in key.strip():
        if ch == '"':
            quoted = not quoted
        elif ch == "." and not quoted:
            parts.append(buf.strip())
            buf = ""
        else:
            buf += ch
    parts.append(buf.strip())
    if quoted or any(not p for p in parts):
        raise ValueError(f"'{key}' is not a dotted key such as simulation.speed_kmh")
    return parts


def parse_value(text: str) -> Any:
    """A command-line value as TOML reads it (``305``, ``true``, ``[1, 2]``, ``"x"``); text
    that is not a TOML value is taken as a string (``gauss-seidel``)."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(sc: Scenario, overrides: dict[str, Any], *,
                    origin: str = "--set") -> Scenario:
    """A copy of ``sc`` with dotted keys set to new values, validated exactly like a file
    (unknown keys, types, ranges, cross-key checks). A table value replaces the whole table
    (``pantograph.parameters={}`` clears it); values merge like an extending file's. Every
    problem is reported at once as ``{origin} KEY=VALUE: ...``; problems not tied to one
    override name the scenario file.

    Arrays of tables (``[[pantographs]]``) are set whole, as an array of inline tables
    (``pantographs=[{offset_m=0}, {offset_m=200}]``): a dotted key does not index into an
    array."""
    import re
    data = scenario_table(sc)
    errors: list[str] = []
    keys: dict[str, str] = {}  # dotted key as parse_scenario names it -> the user's spelling
    layer: dict[str, Any] = {}  # the overrides as a table, merged like an extending file
    for key, value in overrides.items():
        try:
            parts = split_dotted_key(key)
        except ValueError as exc:
            errors.append(f"{origin} {key}: {exc}")
            continue
        node, base = layer, data
        for i, part in enumerate(parts[:-1]):
            base = base.get(part) if isinstance(base, dict) else None
            if isinstance(base, list) and base and isinstance(base[0], dict):
                errors.append(f"{origin} {key}: '{'.'.join(parts[:i + 1])}' is an array of "
                              f"tables: set it whole, e.g. {'.'.join(parts[:i + 1])}="
                              "[{offset_m=0}, {offset_m=200}] (a dotted key does not index "
                              "into an array)")
                break
            if base is not None and not isinstance(base, dict) or \
                    not isinstance(node.setdefault(part, {}), dict):
                errors.append(f"{origin} {key}: '{'.'.join(parts[:i + 1])}' is a value, not a "
                              "table")
                break
            node = node[part]
        else:
            node[parts[-1]] = value
            keys[".".join(parts)] = f"{key}={_show(value)}"
    if errors:
        raise InputError(errors)
    merged = merge_tables(data, layer)
    for key, value in overrides.items():
        if isinstance(value, dict):  # KEY={...} sets the whole table (an extending file merges)
            *path, last = split_dotted_key(key)
            node = merged
            for part in path:
                node = node[part]
            node[last] = value
    try:
        out = parse_scenario(merged, sc.source)
    except InputError as exc:
        mapped = []
        for prob in exc.problems:
            body = prob[len(sc.source) + 2:] if prob.startswith(sc.source + ": ") else prob
            dotted = re.sub(r"\[\d+\]", "", body.split(":", 1)[0].replace('"', ""))
            owner = next((k for k in keys if dotted == k or dotted.startswith(k + ".")), None)
            mapped.append(f"{origin} {keys[owner]}: {body.split(': ', 1)[-1]}" if owner
                          else prob)
        raise InputError(mapped) from None
    return replace(out, extends_chain=sc.extends_chain)


def _show(value: Any) -> str:
    return value if isinstance(value, str) else repr(value).replace("True", "true").replace(
        "False", "false")


def resolve_relative(sc: Scenario, rel: str) -> Path:
    """A path given in the scenario, relative to the scenario file's folder."""
    p = Path(rel)
    if p.is_absolute() or sc.source.startswith("builtin:") or sc.source == "<memory>":
        return p
    return Path(sc.source).parent / p


# --------------------------------------------------------------------------- reference

def schema_markdown() -> str:
    """The scenario reference (docs/scenario.md), generated from the dataclasses."""
    out = ["# Scenario file reference", "",
           "Generated by `pcsim scenario-doc` from the code (`orchestrator/scenario/`, "
           "`catenary_fe/params.py`); do not edit by hand. A test checks that this file is up "
           "to date.", "",
           "A scenario is a TOML file. Units are in the key names or in the table; all values "
           "are SI except where the name says otherwise (`_kmh`, `_mm2`, `_GPa`). Unknown keys "
           "are errors. The files must be UTF-8 text.", "",
           "## Inheritance: `extends`", "",
           "`extends = \"paper\"` (top level) takes another scenario and overrides it key by "
           "key: tables merge, values and arrays are replaced. The value is a built-in name "
           f"({', '.join('`' + n + '`' for n in builtin_scenarios())}: the files in "
           "`orchestrator/scenario/builtin/`, also loadable as `builtin:NAME`) or a path relative to the "
           "extending file. Chains are allowed; a cycle is an error naming the files. A problem "
           "in an inherited key names the file it came from.", "",
           "- `name` and `description` are not inherited: `name` defaults to the file's name.",
           "- When the extending file names another `pantograph.fmu`, the parent's "
           "`pantograph.parameters` and `pantograph.mapping` are dropped: they belong to the "
           "other FMU (its names, units and values), so they are given again or left to the "
           "new FMU's own values and to the default mapping. `pantograph.static_force_N` is "
           "inherited (it is the running condition, not the FMU's). The same rule applies to "
           "`--set pantograph.fmu=...`.",
           "- A relative `pantograph.fmu` path stays relative to the file that gives it.", "",
           "Without `extends`, every key marked **required** must be given: those that "
           "describe the line, the pantograph or the run and have no physical default. "
           "Gravity, the numerical settings (element length, time steps, coupling scheme), "
           "the run procedure (settling, ramp, start), the output settings and effects that "
           "are absent unless given (damping, registration arm mass, contact damping) have "
           "defaults.", "",
           "Any key can also be set on the command line: `--set KEY=VALUE` (dotted, e.g. "
           "`--set simulation.speed_kmh=350`, `--set 'pantograph.parameters.\"panto.m1\"=6'`), "
           "repeatable, checked like the file and recorded in the run manifest.", ""]

    arrays: list = []

    def walk(cls, prefix: str, own_only: bool = False):
        hints = typing.get_type_hints(cls)
        rows, subs = [], []
        base = {g.name for g in fields(PantographSection)} if own_only else set()
        for f in fields(cls):
            if f.metadata.get("internal") or f.name in base:
                continue
            tp = hints[f.name]
            if is_dataclass(tp):
                subs.append((tp, f"{prefix}.{f.name}" if prefix else f.name, f))
                continue
            if typing.get_origin(tp) is tuple and is_dataclass(typing.get_args(tp)[0]):
                arrays.append((typing.get_args(tp)[0], f.name))
                continue
            req = f.metadata.get("required")
            if f.default is MISSING and f.default_factory is MISSING or req is True:
                default = "**required**"
            elif isinstance(req, str):
                default = f"**required** unless `{req.split(':', 1)[1]}`"
            elif f.default is None:
                default = "not set"
            elif f.default is not MISSING:
                d = f.default
                default = ("`" + ("true" if d is True else "false" if d is False
                                  else repr(d) if isinstance(d, str) else f"{d:g}"
                                  if isinstance(d, float) else str(d)) + "`")
            else:
                default = "`{}`"
            check = f.metadata.get("check") or ""
            if check.startswith("choice:"):
                check = "one of " + ", ".join(check.split(":", 1)[1].split(","))
            elif check:
                check = {"positive": "> 0", "nonnegative": ">= 0", "nonzero": "not 0"}[check]
            doc = f.metadata.get("doc", "") + (f" ({check})" if check else "")
            rows.append(f"| `{f.name}` | {f.metadata.get('unit', '')} | {default} | {doc} |")
        if rows:
            out.append(f"## `[[{prefix}]]`" if own_only else f"## `[{prefix}]`" if prefix
                       else "## Top level")
            out.append("")
            out.append((cls.__doc__ or "").strip().split("\n\n")[0].replace("\n", " "))
            out.append("")
            out.append("| key | unit | default | meaning |")
            out.append("|---|---|---|---|")
            out.extend(rows)
            out.append("")
        for tp, pre, _ in subs:
            walk(tp, pre)

    walk(Scenario, "")
    for cls, name in arrays:
        walk(cls, name, own_only=True)
    out.append("## Several pantographs: `[[pantographs]]`")
    out.append("")
    out.append("One pantograph is `[pantograph]` alone. Several are a top-level array of "
               "tables, one `[[pantographs]]` per pantograph, each with the keys above and "
               "any key of `[pantograph]` (`fmu`, `static_force_N`, `parameters`, `mapping`, "
               "`process`, `call_timeout_s`), which default to `[pantograph]`'s values: the "
               "same FMU twice is two entries that give only `name` and `offset_m`. An "
               "entry's relative `fmu` path is relative to the file that gives it; an entry "
               "naming another `fmu` drops the inherited `parameters` and `mapping` (the "
               "`extends` rule). Through `extends`, a child's `[[pantographs]]` replace the "
               "parent's whole array. On the command line the array is set whole, as inline "
               "tables: `--set 'pantographs=[{name=\"lead\", offset_m=0}, {name=\"trail\", "
               "offset_m=200}]'` (a dotted key such as `pantographs.1.offset_m` does not index "
               "into an array). Problems name the entry by its place in the file, from 1: "
               "`pantographs[2].offset_m`.")
    out.append("")
    out.append("`simulation.start_position_m` is where the rearmost pantograph starts; "
               "pantograph i runs `offset_m` behind the leading one, and the run ends when "
               "the rearmost leaves the evaluation window. All static forces act in the "
               "raised static state, each at its pantograph's start.")
    out.append("")
    out.append("## Checks across keys")
    out.append("")
    out.append("- `catenary.dropper_x_m` strictly increasing, inside (0, `span_m`).")
    out.append("- `catenary.element_length_m` divides `span_m` and puts a node at every dropper.")
    out.append("- Each wire's bending stiffness is known: `bending_stiffness_N_m2` > 0, or "
               "`area_mm2` and `youngs_modulus_GPa` > 0.")
    out.append("- `simulation.macro_step_s` a whole multiple of `simulation.time_step_s`.")
    out.append("- `1 <= eval_first_span <= eval_last_span <= n_spans`; the start position "
               "lies before the evaluation window.")
    out.append("- `[[pantographs]]`: unique names, exactly one entry at `offset_m = 0`, no two "
               "at the same offset; the leading pantograph starts before the evaluation "
               "window and stays off the line's end (two elements) until the rearmost leaves "
               "the window (the error gives the `catenary.n_spans` needed).")
    out.append("")
    return "\n".join(out)


def scenario_text(sc: Scenario) -> str:
    """The scenario text a run folder keeps (the manifest's ``scenario.toml``): the file's
    own text when it extends nothing, else the fully resolved scenario as TOML with the
    chain in a comment, so that the copy stands alone. Command-line overrides are not in it
    (the manifest lists them: :func:`scenario_overrides`)."""
    if sc.source == "<memory>":
        return ""
    if not sc.extends_chain:
        if sc.source.startswith(BUILTIN):
            name = sc.source.removeprefix(BUILTIN)
            return resources.files("orchestrator.scenario").joinpath(f"builtin/{name}").read_text()
        return Path(sc.source).read_text(encoding="utf-8").removeprefix("\ufeff")
    base = load_scenario(sc.source)
    chain = " extends ".join([sc.source, *sc.extends_chain])
    return (f"# Resolved by pcsim: {chain}.\n# Every key is written out, so this copy stands "
            f"alone.\n" + toml_text(scenario_table(base)))


def scenario_overrides(sc: Scenario) -> dict[str, Any]:
    """Dotted keys whose value in ``sc`` differs from the file it was loaded from, resolved
    through its ``extends`` chain (the command-line overrides), with the effective values;
    empty for an unmodified scenario."""
    if sc.source == "<memory>":
        return {}
    base = load_scenario(sc.source)
    out: dict[str, Any] = {}

    def walk(a, b, prefix):
        for f in fields(a):
            if f.metadata.get("internal"):
                continue
            va, vb = getattr(a, f.name), getattr(b, f.name)
            key = f"{prefix}{f.name}"
            if f.name == "pantographs" and not prefix:
                ta, tb = ([_entry_table(e) for e in x] for x in (va, vb))
                if ta != tb:  # an array of tables: set whole
                    out[key] = ta
                continue
            if is_dataclass(va):
                walk(va, vb, key + ".")
            elif isinstance(va, dict) and set(va) == set(vb):
                # same names (e.g. pantograph.parameters): the changed entries, one key each
                for k in va:
                    if va[k] != vb[k]:
                        out[f'{key}."{k}"' if "." in k else f"{key}.{k}"] = va[k]
            elif va != vb:
                out[key] = list(va) if isinstance(va, tuple) else va

    walk(sc, base, "")
    return out
