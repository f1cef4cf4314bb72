"""The validation table: one row per quantity and speed, with its range and the verdict.

A row's ``outside_by`` is the signed distance from the range (result - high above it,
result - low below it, 0 inside); ``in_range`` is None for a row reported without a range.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any


def make_row(case: str, quantity: str, unit: str, speed_kmh: float | None,
             low: float | None, high: float | None, result: float | None, *,
             reference: float | None = None, source: str = "", key: str = "") -> dict:
    in_range, outside = None, None
    if result is None or (isinstance(result, float) and not math.isfinite(result)):
        in_range = False if low is not None else None
    elif low is not None and high is not None:
        outside = result - high if result > high else (result - low if result < low else 0.0)
        in_range = outside == 0.0
    return {"case": case, "quantity": quantity, "key": key, "unit": unit,
            "speed_kmh": speed_kmh, "low": low, "high": high, "reference": reference,
            "result": result, "in_range": in_range, "outside_by": outside, "source": source}


def _num(v: float | None, unit: str) -> str:
    if v is None:
        return "-"
    if unit in ("m",):
        return f"{v:.6g}"
    return f"{v:.4g}" if abs(v) < 10 else f"{v:.1f}"


def _range_text(r: dict) -> str:
    if r["low"] is None:
        return "-" if r["reference"] is None else f"paper {_num(r['reference'], r['unit'])}"
    if r["low"] == r["high"]:
        return _num(r["low"], r["unit"])
    return f"{_num(r['low'], r['unit'])} .. {_num(r['high'], r['unit'])}"


def verdict(r: dict) -> str:
    if r["result"] is None:
        return "FAILED (no result)"
    if r["in_range"] is None:
        if r["reference"]:
            return f"reported ({100 * (r['result'] - r['reference']) / abs(r['reference']):+.1f} %)"
        return "reported"
    if r["in_range"]:
        return "in range"
    d = r["outside_by"]
    return f"OUTSIDE by {d:+.4g} {r['unit']}"


def markdown(result: dict) -> str:
    lines = []
    for case in result["cases"]:
        n_in = sum(1 for r in case["rows"] if r["in_range"])
        n_ranged = sum(1 for r in case["rows"] if r["in_range"] is not None)
        lines += [f"### {case['title']}", "",
                  f"{n_in} of {n_ranged} quantities with a range are in it. {case['setup']}", "",
                  "| quantity | speed km/h | range | result | verdict |",
                  "|---|---|---|---|---|"]
        for r in case["rows"]:
            sp = "-" if r["speed_kmh"] is None else f"{r['speed_kmh']:g}"
            unit = f" {r['unit']}" if r["unit"] else ""
            lines.append(f"| {r['quantity']}{' (' + r['source'] + ')' if r['source'] else ''} "
                         f"| {sp} | {_range_text(r)}{unit} | {_num(r['result'], r['unit'])}"
                         f"{unit} | {verdict(r)} |")
        lines.append("")
    return "\n".join(lines)


def text_table(result: dict) -> str:
    from orchestrator.results.tables import format_table

    out = []
    for case in result["cases"]:
        rows = [[r["quantity"][:44], "-" if r["speed_kmh"] is None else f"{r['speed_kmh']:g}",
                 _range_text(r), _num(r["result"], r["unit"]), r["unit"], verdict(r)]
                for r in case["rows"]]
        out.append(case["title"])
        out.append(format_table(["quantity", "km/h", "range", "result", "unit", "verdict"],
                                rows))
        out.append("")
    files = result.get("files", {})
    if files:
        out.append("written: " + ", ".join(str(v) for v in files.values()))
    return "\n".join(out)


def range_points(result: dict) -> list[tuple[str, float, bool]]:
    """Each row with a range and a result as (label, position in its range, in range), for
    :func:`orchestrator.results.plots.plot_range_positions`; a range of a single value
    (loss of contact 0 %) is taken one unit of the quantity wide."""
    out = []
    for c in result["cases"]:
        for r in c["rows"]:
            if r["low"] is None or r["result"] is None:
                continue
            lo, hi = r["low"], r["high"]
            width = hi - lo
            if width <= 0:
                width = 1.0
            sp = "" if r["speed_kmh"] is None else f" @{r['speed_kmh']:g}"
            out.append((f"{r['quantity'][:38]}{sp}: {_num(r['result'], r['unit'])} {r['unit']}",
                        (r["result"] - lo) / width, bool(r["in_range"])))
    return out


def write_outputs(result: dict[str, Any], out_dir: Path) -> dict[str, str]:
    import json

    from orchestrator.results.plots import plot_range_positions

    out_dir.mkdir(parents=True, exist_ok=True)
    md = out_dir / "validation.md"
    md.write_text(markdown(result))
    js = out_dir / "validation.json"
    js.write_text(json.dumps(result, indent=2) + "\n")
    png = plot_range_positions(out_dir / "validation.png", range_points(result),
                               "pcsim validate: " + ", ".join(c["title"] for c in result["cases"]))
    return {"markdown": str(md), "json": str(js), "png": str(png)}
