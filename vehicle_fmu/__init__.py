"""The vehicle under the pantograph: a car body on two bogies as NumPy
(``model``), a seeded track irregularity generator (``track``) and their FMI 2.0
co-simulation FMU (``build``, ``Vehicle.fmu``). Knows nothing of the orchestrator."""
