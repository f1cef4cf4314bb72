"""The calibration's output folder: ``report.md`` with PNGs, ``calibration.json`` (what
``--json`` prints) and ``scenario_out.toml`` (the scenario with the fitted effects on)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from orchestrator.scenario import Scenario, scenario_table

# ---------------------------------------------------------------------------- scenario_out

def write_scenario_out(path: Path, sc: Scenario, effects_sec) -> Path:
    """``extends`` the measured scenario and gives only what the calibration changed: its
    overrides (``--set``, ``--element-length``) and the fitted ``[effects]``, so the file
    stays true to the scenario it came from. A scenario that has no file (built in code) is
    written in full."""
    import os
    from dataclasses import replace

    from orchestrator.scenario import (
        builtin_name,
        is_builtin,
        scenario_overrides,
        split_dotted_key,
        toml_text,
    )

    path = Path(path)
    fitted = scenario_table(replace(sc, effects=effects_sec))["effects"]
    head = (f"# Written by pcsim calibrate from {sc.source}: that scenario with the fitted "
            f"effects on.\n# Run it with: pcsim run {path.name}\n")
    if sc.source == "<memory>":
        path.write_text(head + toml_text(scenario_table(replace(sc, effects=effects_sec))))
        return path
    if is_builtin(sc.source):
        parent = builtin_name(sc.source).removesuffix(".toml")
    else:
        parent = os.path.relpath(Path(sc.source).resolve(), path.parent.resolve())
    table: dict[str, Any] = {"extends": parent, "name": sc.name}
    if sc.description:
        table["description"] = sc.description
    for key, value in scenario_overrides(sc).items():
        *where, last = split_dotted_key(key)
        if where and where[0] == "effects":
            continue  # replaced whole below
        node = table
        for part in where:
            node = node.setdefault(part, {})
        node[last] = value
    table["effects"] = fitted
    path.write_text(head + toml_text(table))
    return path


# ---------------------------------------------------------------------------- report.md

def _f(v, fmt="{:.2f}"):
    return "-" if v is None else fmt.format(v) if isinstance(v, float) else str(v)


def _par(v) -> str:
    """A parameter's value: a number, or a sequence of them (a dropper pattern)."""
    if isinstance(v, (tuple, list)):
        return "(" + ", ".join(f"{float(e):.4g}" for e in v) + ")"
    return f"{v:.4g}"


def write_report_md(path: Path, result: dict, plots: dict[str, str]) -> None:
    L = [f"# Calibration of {result['scenario']} against {result['measured']}", ""]
    L.append(f"{result['simulations']} simulations in {result['wall_s']:.0f} s "
             f"(element length {result['element_length_m']:g} m). An effect is kept when it "
             f"lowers the held-out RMS by more than {result['gain_needed_pct']:.1f} % "
             f"(held out: {result['held_out']['folds']}).")
    L.append("")
    if result["error_before"].get("rms_N") is not None:
        L.append(f"**RMS error, all time-series runs:** {result['error_before']['rms_N']:.2f} N "
                 f"before, {result['error_after']['rms_N']:.2f} N after; held out "
                 f"{result['held_out']['rms_before_N']:.2f} -> "
                 f"{result['held_out']['rms_after_N']:.2f} N.")
        L.append("")
    L.append("## Effects added")
    L.append("")
    if result["effects"]:
        for e in result["effects"]:
            pars = ", ".join(f"`{k} = {_par(v)}`" for k, v in e["parameters"].items())
            L.append(f"- **{e['name']}** ({pars}): held-out error "
                     f"-{e['error_reduction_pct']:.1f} %. Evidence: {e['evidence']}")
            for k, iv in (e.get("interval") or {}).items():
                ij = (e.get("interval_jacobian") or {}).get(k)
                ib = (e.get("interval_bootstrap") or {}).get(k)
                L.append(f"  - `{k}` 95 % interval [{iv[0]:.4g}, {iv[1]:.4g}]"
                         + (f" (Jacobian [{ij[0]:.4g}, {ij[1]:.4g}]" if ij else "")
                         + (f", bootstrap [{ib[0]:.4g}, {ib[1]:.4g}])" if ib else
                            ")" if ij else ""))
        L.append("")
        L.append("The parameters are those whose held-out error was verified; they are also "
                 "`scenario_out.toml`'s. Intervals: the Jacobian's (J^T J scaled by the "
                 "residual variance and the rows' correlation) and a block bootstrap over "
                 "segments of the runs; the wider is given.")
    else:
        L.append("None: no candidate lowered the held-out error by more than the noise in "
                 "most folds while staying off its bounds and clear of its no-effect value.")
    L.append("")
    if result.get("correlations"):
        L.append("Parameters the data cannot separate (|correlation| > 0.9): " + "; ".join(
            f"{c['a']} and {c['b']} ({c['corr']:+.2f})" for c in result["correlations"])
            + ".")
        L.append("")
    if result.get("unexplained_signature"):
        L.append("## What is left")
        L.append("")
        L.append(result["unexplained_signature"]["sentence"])
        L.append("")
        sig = result["unexplained_signature"]
        L.append(f"Noise floor (from the residual's top half of the band) "
                 f"{_f(result.get('noise_floor_N'))} N; unexplained "
                 f"{_f(result.get('unexplained_rms_N'))} N RMS. Per span (RMS, N): "
                 + ", ".join(f"{s['span']} ({s['from_m']:g}-{s['to_m']:g} m) "
                             f"{s['rms_N']:.1f}" for s in sig["spans"]) + ".")
        L.append("")
    if result.get("sampling_jitter"):
        L.append("Sampling jitter of the force channel (the residual above the band against "
                 "dF/dt squared): " + result["sampling_jitter"]["sentence"] + ".")
        L.append("")
    lag = (result.get("diagnosis") or {}).get("lag_reading")
    if lag:
        L.append("Lag reading (lag = dt0 + (dx0 + s (x - x_c)) / v over the runs' segments): "
                 + lag["sentence"] + ".")
        L.append("")
    if result.get("tried"):
        L.append("Candidates fitted and tested on held-out data (each fold: one held out):")
        L.append("")
        L.append("| round | candidate | held-out RMS before (N) | after (N) | change | "
                 "lower in | per fold before -> after (N) | kept |")
        L.append("|---|---|---|---|---|---|---|---|")
        for t in result["tried"]:
            after = "diverged" if t.get("diverged") else f"{t['held_out_rms_after_N']:.2f}"
            change = "diverged" if t.get("diverged") else f"{-t['gain_pct']:+.1f} %"
            folds = "; ".join(f"{f['held_out']}: {f['rms_before_N']:.2f} -> "
                              f"{f['rms_after_N']:.2f}" for f in t.get("folds", []))
            kept = "yes" if t["kept"] else "no: " + "; ".join(t.get("not_kept_because", []))
            name = (f"{t['name']} in place of {t['replaces']}" if t.get("replaces")
                    else t["name"])
            L.append(f"| {t.get('round', '-')} | {name} | "
                     f"{t['held_out_rms_before_N']:.2f} | {after} | {change} | "
                     f"{t.get('folds_lower', '-')} | {folds} | {kept} |")
        L.append("")
    ref = result.get("final_refit") or {}
    if "parameters" in ref:
        L.append("Final joint refit of every kept effect from the point found, on a Jacobian of "
                 f"fresh finite differences ({ref['simulations']} simulations): held-out RMS "
                 f"{ref['held_out_rms_before_N']:.2f} -> {ref['held_out_rms_after_N']:.2f} N, "
                 + ("taken (the parameters above are the refitted, verified ones)."
                    if ref["taken"] else
                    "not taken: " + "; ".join(ref["not_taken_because"]) + "."))
        L.append("")
    for u in result.get("cannot_try", []):
        L.append(f"- **{u['name']}** cannot be tried with this FMU: {u['reason']}.")
    if result.get("cannot_try"):
        L.append("")
    if result.get("screening"):
        rounds = sorted({s.get("round", 1) for s in result["screening"]})
        for rd in rounds:
            L.append(f"Screening, round {rd} (linear surrogate, predicted held-out RMS in N): "
                     + "; ".join(f"{s['name']} {s['predicted_held_out_rms_N']:.2f}"
                                 for s in result["screening"] if s.get("round", 1) == rd))
            L.append("")
    L.append("## Runs")
    L.append("")
    L.append("| run | km/h | RMS before | after | mean err before | after | std err before | "
             "after | max err before | after | min err before | after |")
    L.append("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in result["runs"]:
        b, a = r["before"], r["after"]
        if "rms_N" in b:
            L.append(f"| {r['file']} | {r['speed_kmh']:g} | {b['rms_N']:.2f} | {a['rms_N']:.2f} "
                     f"| {b['mean_error_N']:+.2f} | {a['mean_error_N']:+.2f} | "
                     f"{b['std_error_N']:+.2f} | {a['std_error_N']:+.2f} | "
                     f"{b['max_error_N']:+.2f} | {a['max_error_N']:+.2f} | "
                     f"{b['min_error_N']:+.2f} | {a['min_error_N']:+.2f} |")
        else:
            L.append(f"| {r['file']} | {r['speed_kmh']:g} | - | - | "
                     f"{_f(b.get('mean_error_N'), '{:+.2f}')} | "
                     f"{_f(a.get('mean_error_N'), '{:+.2f}')} | "
                     f"{_f(b.get('std_error_N'), '{:+.2f}')} | "
                     f"{_f(a.get('std_error_N'), '{:+.2f}')} | "
                     f"{_f(b.get('max_error_N'), '{:+.2f}')} | "
                     f"{_f(a.get('max_error_N'), '{:+.2f}')} | "
                     f"{_f(b.get('min_error_N'), '{:+.2f}')} | "
                     f"{_f(a.get('min_error_N'), '{:+.2f}')} |")
    L.append("")
    L.append("Errors are model minus measurement; RMS of measurement minus model, over the "
             "measured rows where the model runs at full speed, after the measurement's "
             "low-pass applied to the model.")
    L.append("")
    if result.get("diagnosis"):
        L.append("## Diagnosis of the residual (plain model)")
        L.append("")
        L.append("| feature | value | unit | points to | detail |")
        L.append("|---|---|---|---|---|")
        for f in result["diagnosis"]["features"]:
            val = f["value"]
            L.append(f"| {f['name']} | {'-' if val is None else f'{val:.4g}'} | {f['unit']} | "
                     f"{f['points_to']} | {f['detail']} |")
        L.append("")
    for s in result.get("statistics_runs", []):
        L.append(f"## Statistics only: {s['file']}")
        L.append("")
        L.append("| statistic | measured (N) | model (N) |")
        L.append("|---|---|---|")
        for k, v in s["measured"].items():
            L.append(f"| {k} | {v:.1f} | {s['model'][k]:.1f} |")
        L.append("")
        L.append("What can and cannot be separated:")
        L.append("")
        for n in s["separability"]:
            L.append(f"- {n['quantity']}: {n['statement']}.")
        L.append("")
    if plots:
        L.append("## Figures")
        L.append("")
        for title, name in plots.items():
            L.append(f"![{title}]({name})")
            L.append("")
    if result.get("scenario_out"):
        L.append(f"Scenario with the fitted effects: `{result['scenario_out']}` "
                 f"(`pcsim run {result['scenario_out']}`).")
        L.append("")
    path.write_text("\n".join(L))


def write_outputs(out_dir: Path, result: dict, fit: dict | None) -> dict[str, str]:
    """Plots (when there are time series) and report.md; calibration.json is the caller's."""
    from orchestrator.results.plots import (
        plot_calibration_series,
        plot_mean_force_against_speed,
        plot_residual_spectrum,
    )

    plots: dict[str, str] = {}
    if fit is not None:
        runs, before, after = fit["runs"], fit["aligned_before"], fit["aligned_after"]
        plots["Measurement against model, before and after"] = plot_calibration_series(
            out_dir / "force_before_after.png", runs, before, after, "force").name
        plots["Residual before and after"] = plot_calibration_series(
            out_dir / "residual_before_after.png", runs, before, after, "residual").name
        plots["Residual spectrum"] = plot_residual_spectrum(
            out_dir / "residual_spectrum.png", runs, before, after).name
    rows = result.get("mean_vs_speed", [])
    if rows:
        plots["Mean force against speed"] = plot_mean_force_against_speed(
            out_dir / "mean_vs_speed.png", rows).name
    write_report_md(out_dir / "report.md", result, plots)
    return plots


def finite(d):
    """JSON-safe: NaN/inf as None."""
    if isinstance(d, dict):
        return {k: finite(v) for k, v in d.items()}
    if isinstance(d, list):
        return [finite(v) for v in d]
    if isinstance(d, float) and not math.isfinite(d):
        return None
    return d


__all__ = ["write_scenario_out", "write_outputs", "finite"]
