"""Calibration against measured data (docs/calibration.md): load a measured-data folder,
simulate its runs, compare by position, diagnose the residual, add effects from a library,
fit them by re-simulation, keep those that lower the held-out error, and report.

One job per module: ``measured`` (the folder), ``simulate`` (cheap re-simulation),
``residual`` (alignment and errors), ``diagnosis`` (features of the residual),
``separability`` (which effects the runs can tell apart), ``fit`` (the selection loop,
decided per fold), ``uncertainty`` (intervals, correlations), ``unexplained`` (the noise
floor and what is left), ``calibrate`` (the loop end to end), ``report`` (report.md, PNGs,
calibration.json). The
effects' scenario section is :mod:`orchestrator.scenario.effects`; the effects themselves act
at the master's ports, :mod:`orchestrator.coupling.effects`.
"""
