"""The reference study's figures, in one place, each with the table it comes from
(Jung et al. 2012, restated in docs/references/paper.md). They live in the package, beside the
tolerances `pcsim validate` uses, and the tests read them from there."""

from orchestrator.workflows.validation.ranges import (
                                                      PRESAG_DESIGN_M,
                                                      PRESAG_FE_M,
                                                      SPEC1_DROPPER_LOAD_N,
                                                      TABLE3_DROPPER_LENGTH_M,
                                                      TABLE8_305,
                                                      TABLE9_370,
                                                      TABLE9_430,
                                                      WAVE_PEAK_TIMES_S,
                                                      WAVE_PROBES_M,
                                                      WAVE_SPEED_FE_KMH,
                                                      WAVE_SPEED_UIC_KMH,
)

__all__ = ["PRESAG_DESIGN_M", "PRESAG_FE_M", "SPEC1_DROPPER_LOAD_N", "TABLE3_DROPPER_LENGTH_M",
           "TABLE8_305", "TABLE9_370", "TABLE9_430", "WAVE_PEAK_TIMES_S", "WAVE_PROBES_M",
           "WAVE_SPEED_FE_KMH", "WAVE_SPEED_UIC_KMH"]
