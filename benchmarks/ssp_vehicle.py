"""The three-unit SSP package (vehicle, pantograph, catenary) against `pcsim run`: mean and std.

Exports the short check case of tests/test_ssp_vehicle.py (scenarios/vehicle_track.toml:
the built-in vehicle over a generated low-disturbance track, seed 1, the reaction on; 0.25 m
elements, 5 spans, span 4 evaluated, 1 ms steps) as SSP and prints the contact-force mean and
std of

- `pcsim run` on the scenario (the built-in master, gauss-seidel: the reference) and in its
  `jacobi` scheme;
- the package in pcsim's FMU-system master (jacobi-held), in libcosim and in ecos (each if
  it loads);
- the same scenario without its [vehicle] exported and run as the two-unit package (the
  fixed base: how much the vehicle moves the figures);

each with its difference from `pcsim run` in %, and the package's roof height at t0 (the
base-displacement connection's offset).

Usage: ``cd <worktree> && python benchmarks/ssp_vehicle.py``
"""

from __future__ import annotations

import sys
import tempfile
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from orchestrator.coupling import prepare, run_cosim  # noqa: E402
from orchestrator.coupling.pantographs import open_pantograph  # noqa: E402
from orchestrator.coupling.vehicle import check_vehicle, on_vehicle, open_vehicle  # noqa: E402
from orchestrator.fmi.builtin import resolve_fmu  # noqa: E402
from orchestrator.interop import ecos, libcosim  # noqa: E402
from orchestrator.interop.ssp import export_ssp, read_ssp, run_ssp  # noqa: E402
from orchestrator.results.stats import contact_statistics  # noqa: E402
from orchestrator.scenario import apply_overrides, load_scenario  # noqa: E402

SHORT = {"catenary.element_length_m": 0.25, "catenary.n_spans": 5,
         "simulation.eval_last_span": 4}


def builtin(sc, scheme: str) -> dict:
    sc = apply_overrides(sc, {"simulation.scheme": scheme})
    setup = prepare(sc)
    fmu, z_off = open_pantograph(sc, resolve_fmu(sc), setup)
    vehicle = None
    try:
        vehicle = open_vehicle(sc, check_vehicle(sc, fmu))
        r = run_cosim(setup, on_vehicle(sc, fmu, vehicle, setup), z_offset_m=z_off)
    finally:
        fmu.close()
        if vehicle is not None:
            vehicle.close()
    return contact_statistics(r.col("t_s"), r.col("x_m"), r.col("contact_force_N"),
                              setup.window_m, sc.output.lowpass_hz)


def main() -> None:
    sc = apply_overrides(load_scenario(ROOT / "scenarios" / "vehicle_track.toml"), SHORT)
    rows = {"pcsim run (gauss-seidel)": builtin(sc, "gauss-seidel"),
            "pcsim run, simulation.scheme=jacobi": builtin(sc, "jacobi")}
    with tempfile.TemporaryDirectory(prefix="pcsim_bench_") as tmp:
        pkg = export_ssp(sc, Path(tmp) / "vehicle.ssp")
        with tempfile.TemporaryDirectory() as work:
            z0 = read_ssp(pkg, Path(work)).settings["vehicle"]["roof_z0_m"]
        rows["FMU system jacobi-held, the package"] = run_ssp(pkg, process="in")
        for name, mod, fn in (("libcosim", libcosim, "run_ssp_libcosim"),
                              ("ecos", ecos, "run_ssp_ecos")):
            why = mod.available()
            if why:
                print(f"{name}: skipped ({why})")
                continue
            rows[f"{name}, the package"] = getattr(mod, fn)(pkg)
        fixed = replace(sc, vehicle=replace(sc.vehicle, fmu=""))
        rows["fixed base: the two-unit package, jacobi-held"] = run_ssp(
            export_ssp(fixed, Path(tmp) / "fixed.ssp"), process="in")
    ref = rows["pcsim run (gauss-seidel)"]
    print(f"roof height at t0 (the vehicle on the track at 0 m): {z0 * 1e3:.4f} mm")
    print("| run | mean N | std N | mean % | std % |")
    print("|---|---|---|---|---|")
    for name, r in rows.items():
        dm = 100 * (r["mean_N"] - ref["mean_N"]) / ref["mean_N"]
        ds = 100 * (r["std_N"] - ref["std_N"]) / ref["std_N"]
        print(f"| {name} | {r['mean_N']:.4f} | {r['std_N']:.4f} | {dm:+.4f} | {ds:+.4f} |")


if __name__ == "__main__":
    main()
