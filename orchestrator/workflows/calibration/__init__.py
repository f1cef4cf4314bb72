"""Calibration against measured data (issue 9): load a measured-data folder, simulate its
runs, compare by position, diagnose the residual, add effects from a library, fit them by
re-simulation, keep those that lower the held-out error, and report.

One job per module: ``measured`` (the folder), ``params`` (the effects' scenario section),
``effects`` (the library, acting at the master's ports), ``simulate`` (cheap re-simulation),
``residual`` (alignment and errors), ``diagnosis`` (features of the residual), ``fit`` (the
selection loop), ``report`` (report.md, PNGs, calibration.json).

Kept import-free: :mod:`orchestrator.scenario` imports :mod:`.params`.
"""
