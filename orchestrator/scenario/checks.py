"""The checks of a scenario table: every problem at once.

:func:`check_table` turns a TOML-shaped table (``extends`` already resolved, see
:mod:`orchestrator.scenario.load`) into a :class:`~orchestrator.scenario.schema.Scenario`,
or into the list of its problems: an unknown or misspelt key with a suggestion, a missing
key, a wrong type, a value out of range (the ``check`` of each field's metadata), each
naming its dotted key; then the checks across keys and sections (geometry, macro step,
evaluation window, ``[[pantographs]]``), which run on whatever parsed when the table has
other problems too, so that a file's problems all show at once.
"""

from __future__ import annotations

import math
import re
import typing
from dataclasses import MISSING, fields, is_dataclass, replace
from types import SimpleNamespace, UnionType

from catenary_fe.line import line_of, span_window_m
from catenary_fe.mesh import check_dropper_order, check_geometry
from catenary_fe.params import CatenaryParams
from orchestrator.scenario.schema import (
    AUTO,
    PANTOGRAPH_NAME_RE,
    Scenario,
    SimulationSection,
    resolve_auto_steps,
)
from orchestrator.scenario.suggest import close_matches
from orchestrator.scenario.track import check_track


def check_table(table: dict) -> tuple[Scenario | None, list[str], list[str]]:
    """``(scenario, key problems, cross-key problems)`` of a scenario table: the scenario is
    None when there is any problem. A key problem starts with its dotted key
    (``simulation.speed_kmh: must be > 0, got -3``), so that the loader can name the file
    that gave the key; a cross-key problem involves several keys, so the loader names the file
    being loaded for it."""
    errors: list[str] = []
    table, auto_step, auto_integrator = _take_auto(table, errors)
    sc = _build(Scenario, table, "", errors)
    if sc is MISSING or errors:
        return None, errors, _cross_of_raw(table) + _check_span_count(table)
    cross = _check_span_count(table) + _check_cross(sc)
    if not cross:
        sc = replace(sc, simulation=resolve_auto_steps(sc.catenary, sc.simulation,
                                                       auto_step, auto_integrator))
    return (None if cross else sc), errors, cross


def _take_auto(table: dict, errors: list[str]) -> tuple[dict, bool, bool]:
    """``simulation.time_step_s`` and ``simulation.integrator`` 'auto' or not given: the
    table with placeholders that pass the checks (the step: the macro step, a whole
    multiple of itself; resolved after them, :func:`resolve_auto_steps`) and which of the
    two are automatic. Another string for the step is one problem naming the key."""
    sim = table.get("simulation")
    if not isinstance(sim, dict):
        return table, True, True
    step, integ = sim.get("time_step_s", AUTO), sim.get("integrator", AUTO)
    auto_step, auto_integrator = step == AUTO, integ == AUTO
    if isinstance(step, str) and not auto_step:
        errors.append(f"simulation.time_step_s: expected a number (s) or 'auto', got "
                      f"{show_bad(step)}")
        auto_step = True  # checked no further
    if not (auto_step or auto_integrator):
        return table, False, False
    macro = sim.get("macro_step_s", next(f.default for f in fields(SimulationSection)
                                         if f.name == "macro_step_s"))
    sim = dict(sim)
    if auto_step:
        sim["time_step_s"] = macro if _finite(macro) and macro > 0 else 1e-3
    if auto_integrator:
        sim["integrator"] = "trapezoidal"
    return {**table, "simulation": sim}, auto_step, auto_integrator


_MAX_INT = 2**53  # integers beyond this do not survive the float arithmetic they feed


def _optional_inner(tp):
    """``float`` for ``float | None``; None if ``tp`` is not an optional type."""
    if typing.get_origin(tp) in (typing.Union, UnionType):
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
            errors.append(f"{key}: expected a table, got {show_bad(value)}")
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
                      f"{show_bad(value)}")
        return MISSING
    elif origin is tuple:
        if isinstance(value, list) and value and all(_finite(v) for v in value):
            return tuple(float(v) for v in value)
        if isinstance(value, list) and value:
            bad = next(i for i, v in enumerate(value) if not _finite(v))
            errors.append(f"{key}: expected an array of finite numbers, got "
                          f"{show_bad(value[bad])} at index {bad}")
            return MISSING
    elif origin is dict:
        if isinstance(value, dict):
            bad = [k for k, v in value.items() if not _finite(v)]
            if bad:
                k = bad[0]
                errors.append(f"{key}.{k}: expected a finite number, got {show_bad(value[k])}")
                return MISSING
            return {k: float(v) for k, v in value.items()}
    errors.append(f"{key}: expected {_type_name(tp)}, got {show_bad(value)}")
    return MISSING


def show_bad(value) -> str:
    """A bad value for a message: short, one line."""
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _check(value, check: str | None, key: str, errors: list[str]) -> None:
    if check is None or check == "may_be_empty" or value is MISSING or value is None:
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
            # a required key that is missing is the likelier slip ('span' for a missing
            # span_m, not for spans)
            missing = [n for n, f in flds.items() if n not in table and _is_required(f, table)]
            near = close_matches(k, missing) or \
                close_matches(k, [*flds, *(["extends"] if cls is Scenario else [])])
            hint = f"; did you mean '{near[0]}'?" if near else \
                f"; valid keys: {', '.join(sorted(flds))}"
            errors.append(f"{prefix + '.' if prefix else ''}{k}: unknown key{hint}")
    kwargs = {}
    n_err = len(errors)
    for name, f in flds.items():
        key = f"{prefix}.{name}" if prefix else name
        if name in table:
            if f.metadata.get("check") == "may_be_empty" and table[name] == []:
                v = ()  # an array that may be empty (an effect's pattern: off)
            else:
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
    elif sim.start_position_m >= span_window_m(sc.catenary, sim.eval_first_span, 1)[0]:
        p.append(f"simulation.start_position_m: must lie before the evaluation window, which "
                 f"starts at {span_window_m(sc.catenary, sim.eval_first_span, 1)[0]:g} m")
    elif sc.pantographs:
        p += check_pantographs(sc)
    cat = sc.catenary
    longest = max([r.length_m or cat.span_m for r in cat.spans] or [cat.span_m])
    p += check_track(sc, cat.length_m, longest)
    return p


def check_pantographs(sc: Scenario) -> list[str]:
    """``[[pantographs]]``: names, offsets, and a line long enough for the leading one."""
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
    w0, w1 = span_window_m(cat, sim.eval_first_span, sim.eval_last_span)
    if cat.spans and not cat.uniform:
        return p + _check_pantographs_on_line(cat, sim, lead, w0, w1)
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


def _check_pantographs_on_line(cat, sim, lead: float, w0: float, w1: float) -> list[str]:
    """:func:`check_pantographs`'s line checks on a line of different spans: the same rules,
    the spans named from the real support positions."""
    p: list[str] = []
    line = line_of(cat)
    if sim.start_position_m + lead >= w0:
        first = int(line.span_of(sim.start_position_m + lead)) + 2
        p.append(f"pantographs: the leading pantograph starts {lead:g} m ahead of "
                 f"simulation.start_position_m ({sim.start_position_m:g} m), at "
                 f"{sim.start_position_m + lead:g} m, not before the evaluation window "
                 f"(from {w0:g} m): its statistics would include the standstill; use "
                 f"simulation.eval_first_span >= {first}")
    margin = 2 * cat.element_length_m
    tenth = 0.1 * line.span_length_m[min(sim.eval_last_span, cat.n_spans - 1)]
    x_end = min(w1 + tenth, cat.length_m - margin) + lead
    if x_end > cat.length_m - margin + 1e-9:
        p.append(f"catenary.spans: the leading pantograph, {lead:g} m ahead, would run to "
                 f"{x_end:g} m, past the line's end margin ({cat.length_m - margin:g} m) "
                 f"when the rearmost leaves the evaluation window; lengthen the line by "
                 f"{w1 + tenth + lead + margin - cat.length_m:g} m or more")
    return p


def _check_span_count(table: dict) -> list[str]:
    """``catenary.n_spans``, if given with ``catenary.spans``, must be their total count."""
    cat = table.get("catenary") if isinstance(table.get("catenary"), dict) else {}
    ents, n = cat.get("spans"), cat.get("n_spans")
    if not (isinstance(ents, list) and ents and isinstance(n, int)) or isinstance(n, bool):
        return []
    counts = [e.get("count", 1) if isinstance(e, dict) else None for e in ents]
    if not all(isinstance(c, int) and not isinstance(c, bool) for c in counts):
        return []
    if sum(counts) != n:
        return [f"catenary.n_spans: {n}, but catenary.spans describe {sum(counts)} spans; "
                f"set catenary.n_spans = {sum(counts)} or leave it out"]
    return []


def _cross_of_raw(data: dict) -> list[str]:
    """The cross-key checks on a file that failed elsewhere, on whatever values parsed, so
    all problems show at once. Each check runs only when the values it needs are sound."""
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
    if x_ok and span and span > 0 and h and h > 0 and "spans" not in cat:
        ns = SimpleNamespace(span_m=span, dropper_x_m=tuple(float(v) for v in x),
                             element_length_m=h)
        out += [m for m in check_geometry(ns) if "strictly increasing" not in m]
    simt = data.get("simulation") if isinstance(data.get("simulation"), dict) else {}
    first = simt.get("eval_first_span", default(SimulationSection, "eval_first_span"))
    last = simt.get("eval_last_span", default(SimulationSection, "eval_last_span"))
    n = cat.get("n_spans", default(CatenaryParams, "n_spans"))
    if all(small_int(v) for v in (first, last, n)) and not 1 <= first <= last <= n and \
            "spans" not in cat:
        out.append(f"simulation.eval_first_span/eval_last_span: need 1 <= first <= last <= "
                   f"catenary.n_spans ({n}), got {first}..{last}")
    return out

