"""The exported SSP system in held-input masters against `pcsim run`: mean and std.

Exports the short check case of tests/test_interop.py (the paper scenario, 0.25 m elements,
5 spans, 1 ms steps) as SSP and prints the contact-force mean and std of

- `pcsim run` on the scenario (the built-in master, gauss-seidel: the reference) and in its
  `jacobi` scheme (the force handed to the pantograph extrapolated from past steps);
- pcsim's FMU-system master on the package's FMUs: jacobi-held (held inputs, as libcosim,
  ecos and fmpy step) with the package's connection (`contact_force_next` to the pantograph)
  and with the step's mean (`contact_force`) instead, and gauss-seidel with the mean;
- OSP libcosim (libcosimpy) on the package, if it loads;

each with its difference from `pcsim run` in %.

Usage: ``cd <worktree> && python benchmarks/catenary_fmu_masters.py``
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from orchestrator.coupling import prepare, run_cosim  # noqa: E402
from orchestrator.coupling.pantographs import open_pantograph  # noqa: E402
from orchestrator.fmi.builtin import resolve_fmu  # noqa: E402
from orchestrator.fmi.system import Connection, SystemFMU, run_system  # noqa: E402
from orchestrator.interop import libcosim  # noqa: E402
from orchestrator.interop.ssp import export_ssp, read_ssp, run_ssp  # noqa: E402
from orchestrator.results.stats import contact_statistics  # noqa: E402
from orchestrator.scenario import apply_overrides, load_scenario  # noqa: E402

SHORT = {"catenary.element_length_m": 0.25, "catenary.n_spans": 5,
         "simulation.eval_last_span": 4}


def builtin(sc, scheme: str) -> dict:
    sc = apply_overrides(sc, {"simulation.scheme": scheme})
    setup = prepare(sc)
    fmu, z_off = open_pantograph(sc, resolve_fmu(sc), setup)
    try:
        r = run_cosim(setup, fmu, z_offset_m=z_off)
    finally:
        fmu.close()
    return contact_statistics(r.col("t_s"), r.col("x_m"), r.col("contact_force_N"),
                              setup.window_m, sc.output.lowpass_hz)


def system(ssp: Path, scheme: str, force_var: str) -> dict:
    with tempfile.TemporaryDirectory(prefix="pcsim_bench_") as tmp:
        sysd = read_ssp(ssp, Path(tmp))
        st = sysd.settings
        conns = [Connection(a, "contact_force" if av == "contact_force_next" else av, b, bv)
                 for a, av, b, bv in sysd.connections]
        conns = [Connection(c.src, force_var, c.dst, c.dst_var) if c.src == "catenary"
                 else c for c in conns]
        fmus = {c.name: SystemFMU.open(c.name, c.fmu, c.parameters) for c in sysd.components}
        try:
            for f in fmus.values():
                f.setup(0.0)
            res = run_system(fmus, conns, step_s=st["macro_step_s"],
                             t_end_s=sysd.stop_time_s, scheme=scheme, order=st["sequence"],
                             record=[("catenary", "position"),
                                     ("catenary", "contact_force_end")])
        finally:
            for f in fmus.values():
                f.close()
    return contact_statistics(res["t_s"], res["catenary.position"],
                              res["catenary.contact_force_end"], tuple(st["window_m"]),
                              st.get("lowpass_hz", 0))


def main() -> None:
    sc = apply_overrides(load_scenario(), SHORT)
    rows = {"pcsim run (gauss-seidel)": builtin(sc, "gauss-seidel"),
            "pcsim run, scheme jacobi": builtin(sc, "jacobi")}
    with tempfile.TemporaryDirectory(prefix="pcsim_bench_") as tmp:
        ssp = export_ssp(sc, Path(tmp) / "short.ssp")
        rows["system jacobi-held, contact_force_next (package)"] = run_ssp(ssp)
        rows["system jacobi-held, contact_force (held mean)"] = system(
            ssp, "jacobi-held", "contact_force")
        rows["system gauss-seidel, contact_force"] = system(ssp, "gauss-seidel",
                                                            "contact_force")
        why = libcosim.available()
        if why is None:
            rows["libcosim, package"] = libcosim.run_ssp_libcosim(ssp)
        else:
            print(f"libcosim skipped: {why}")
    ref = rows["pcsim run (gauss-seidel)"]
    print(f"{'run':<52} {'mean N':>10} {'std N':>9} {'d mean %':>9} {'d std %':>9}")
    for name, r in rows.items():
        print(f"{name:<52} {r['mean_N']:10.4f} {r['std_N']:9.4f} "
              f"{100 * (r['mean_N'] / ref['mean_N'] - 1):+9.4f} "
              f"{100 * (r['std_N'] / ref['std_N'] - 1):+9.4f}")


if __name__ == "__main__":
    main()
