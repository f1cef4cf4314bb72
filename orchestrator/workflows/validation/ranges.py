"""Acceptance ranges and reference figures, in one place.

EN 50318:2002 ranges: docs/references/en50318.md (the values public implementations of the
2002 reference case use). Paper figures: Jung et al. 2012, restated in
docs/references/paper.md; the tolerances are the project's own (PAPER_TOLERANCES below)."""

from __future__ import annotations

#: EN 50318:2002 acceptance ranges, speed (km/h) -> quantity -> (low, high), inclusive.
EN50318_2002 = {
    250.0: {"mean_N": (110.0, 120.0), "std_N": (26.0, 31.0), "stat_max_N": (190.0, 210.0),
            "stat_min_N": (20.0, 40.0), "max_N": (175.0, 210.0), "min_N": (50.0, 75.0),
            "uplift_support_max_mm": (48.0, 55.0), "loss_of_contact_pct": (0.0, 0.0)},
    300.0: {"mean_N": (110.0, 120.0), "std_N": (32.0, 40.0), "stat_max_N": (210.0, 230.0),
            "stat_min_N": (-5.0, 20.0), "max_N": (190.0, 225.0), "min_N": (30.0, 55.0),
            "uplift_support_max_mm": (55.0, 65.0), "loss_of_contact_pct": (0.0, 0.0)},
}

# ---------------------------------------------------------------- the paper (references/paper.md)

# Table 3: dropper lengths (m), 4 decimals as printed.
TABLE3_DROPPER_LENGTH_M = [1.2501, 1.1249, 1.0490, 1.0251, 1.0251, 1.0490, 1.1249, 1.2501]
# Dropper loads (N) of the design formulas, 2 decimals (docs/references/paper.md, section 2).
SPEC1_DROPPER_LOAD_N = [144.87, 73.33, 62.62, 50.58, 50.58, 62.62, 73.33, 144.87]
# Section 3.2: FE maximum presag (m) and the design value S/2000.
PRESAG_FE_M = 0.0247
PRESAG_DESIGN_M = 0.025
# docs/references/paper.md, section 3.3: UIC 799 wave speed (km/h) and the paper's FE figure.
WAVE_SPEED_UIC_KMH = 476.7
WAVE_SPEED_FE_KMH = 486.5
WAVE_PROBES_M = [275.0, 325.0, 375.0]
WAVE_PEAK_TIMES_S = [0.9763, 1.3643, 1.7163]
# Table 6: receptance peaks of the optimum (Hz).
TABLE6_OPTIMUM_PEAKS_HZ = (6.5, 9.95)
# Tables 8 and 9: contact force statistics (simulation).
TABLE8_305 = {"mean_N": 144.5, "std_N": 38.5, "stat_max_N": 259.9, "max_N": 248.1,
              "min_N": 87.0, "uplift_mm": [63.1, 62.5, 59.9]}
TABLE9_370 = {"mean_N": 143.2, "std_N": 69.7, "stat_max_N": 352.5, "stat_min_N": -66.0,
              "max_N": 319.5, "min_N": 12.3, "uplift_mm": [132.4, 111.1, 95.0]}
TABLE9_430 = {"mean_N": 142.0, "std_N": 122.1, "stat_max_N": 508.3, "stat_min_N": -224.3,
              "max_N": 421.0, "min_N": 16.4, "uplift_mm": [188.9, 211.1, 228.6]}

#: Tolerances of the paper comparison: ("rel", fraction) or ("abs", amount in the unit).
#: Table 3: the 4 printed decimals; presag: 0.5 %; wave speed: 1 % of the paper's
#: figure; peaks: 0.25 Hz (docs/references/paper.md, section 4.3: analytic peaks against the
#: paper's simulated ones);
#: contact force: the project's targets (305 km/h mean 3 %, std 10 %, uplift 15 %; 370 and
#: 430 km/h mean 3 %, std 20 %). Other statistics of Tables 8 and 9 have no tolerance and
#: are reported beside the paper's figure.
PAPER_TOLERANCES = {
    "dropper_length_m": ("abs", 0.5e-4),
    "presag_max_m": ("rel", 0.005),
    "wave_speed_kmh": ("rel", 0.01),
    "receptance_peak_hz": ("abs", 0.25),
    305.0: {"mean_N": ("rel", 0.03), "std_N": ("rel", 0.10),
            "uplift_support_max_mm": ("rel", 0.15)},
    370.0: {"mean_N": ("rel", 0.03), "std_N": ("rel", 0.20)},
    430.0: {"mean_N": ("rel", 0.03), "std_N": ("rel", 0.20)},
}

PAPER_TABLES = {305.0: ("Table 8", TABLE8_305), 370.0: ("Table 9", TABLE9_370),
                430.0: ("Table 9", TABLE9_430)}


def tolerance_range(ref: float, tol: tuple[str, float]) -> tuple[float, float]:
    kind, amount = tol
    half = abs(ref) * amount if kind == "rel" else amount
    return ref - half, ref + half
