"""The reference study's figures, in one place, each with the table it comes from
(Jung et al. 2012, as checked in shared/SPEC.md)."""

# Table 3: dropper lengths (m), 4 decimals as printed.
TABLE3_DROPPER_LENGTH_M = [1.2501, 1.1249, 1.0490, 1.0251, 1.0251, 1.0490, 1.1249, 1.2501]
# SPEC section 1 (recomputed, checked): dropper loads (N), 2 decimals.
SPEC1_DROPPER_LOAD_N = [144.87, 73.33, 62.62, 50.58, 50.58, 62.62, 73.33, 144.87]
# Section 3.2: FE maximum presag (m) and the design value S/2000.
PRESAG_FE_M = 0.0247
PRESAG_DESIGN_M = 0.025
# Section 3.3 / SPEC 2: UIC 799 wave speed (km/h) and the paper's FE figure.
WAVE_SPEED_UIC_KMH = 476.7
WAVE_SPEED_FE_KMH = 486.5
WAVE_PROBES_M = [275.0, 325.0, 375.0]
WAVE_PEAK_TIMES_S = [0.9763, 1.3643, 1.7163]
# Tables 8 and 9: contact force statistics (simulation).
TABLE8_305 = {"mean_N": 144.5, "std_N": 38.5, "stat_max_N": 259.9, "max_N": 248.1,
              "min_N": 87.0, "uplift_mm": [63.1, 62.5, 59.9]}
TABLE9_370 = {"mean_N": 143.2, "std_N": 69.7, "stat_max_N": 352.5, "stat_min_N": -66.0,
              "max_N": 319.5, "min_N": 12.3, "uplift_mm": [132.4, 111.1, 95.0]}
TABLE9_430 = {"mean_N": 142.0, "std_N": 122.1, "stat_max_N": 508.3, "stat_min_N": -224.3,
              "max_N": 421.0, "min_N": 16.4, "uplift_mm": [188.9, 211.1, 228.6]}
