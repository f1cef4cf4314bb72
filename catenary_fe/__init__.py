"""Finite element catenary: dropper design, tensioned-beam model, static and dynamic solvers.

Knows nothing of FMI; the orchestrator couples it to a pantograph."""
