"""Synthetic measured data for the closed loop (the measurement side; docs/calibration_data.md).

``pcsim synth-measurement`` (:mod:`orchestrator.cli.synth`) writes a measured-data folder
from a truth model with effects switched on (:mod:`.effects`, acting through the master's
pantograph port) and a sensor model (:mod:`.sensor`); :mod:`.generate` ties them together.
"""

from orchestrator.workflows.synth.effects import EFFECTS, TruthPort, parse_effect, parse_effects
from orchestrator.workflows.synth.generate import (
                                                   library_equivalent,
                                                   run_truth,
                                                   synthesize,
                                                   truth_scenario,
)
from orchestrator.workflows.synth.sensor import SensorModel, measure

__all__ = ["EFFECTS", "TruthPort", "parse_effect", "parse_effects", "SensorModel", "measure",
           "synthesize", "run_truth", "truth_scenario", "library_equivalent"]
