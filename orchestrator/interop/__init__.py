"""Interoperability: pcsim's models as FMUs for other FMI tools, the coupled system as SSP.

- :mod:`.catenary_fmu` builds the FE catenary (with its contact) as an FMI 2.0 co-simulation
  FMU from a scenario;
- :mod:`.ssp` writes the coupled system as an SSP package and runs one
  (``pcsim run FILE.ssp``) with the fixed-step master of :mod:`orchestrator.fmi.system`.
"""
