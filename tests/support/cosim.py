"""One co-simulation without a run folder, for tests that compare runs."""

from dataclasses import replace


def cosim(sc, speed_kmh=None, fmu_path=None, **sim):
    """(setup, result) of the co-simulation of scenario ``sc`` at ``speed_kmh`` (default: its
    own) with its FMU (or ``fmu_path``), ``sim`` overriding [simulation] keys; no run
    folder. The FMU is closed whatever happens."""
    from orchestrator.coupling import prepare, run_cosim
    from orchestrator.coupling.pantographs import open_pantograph
    from orchestrator.fmi.builtin import resolve_fmu

    sc = replace(sc, simulation=replace(sc.simulation, **sim))
    setup = prepare(sc, speed_kmh)
    fmu, z_off = open_pantograph(sc, fmu_path or resolve_fmu(sc), setup)
    try:
        return setup, run_cosim(setup, fmu, z_offset_m=z_off)
    finally:
        fmu.close()
