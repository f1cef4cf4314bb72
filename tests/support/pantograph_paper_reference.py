"""The paper's pantograph figures (Jung et al. 2012, section 4.3), in ONE place.

Restated in docs/references/paper.md, section 4.3. Used by
tests/test_pantograph_identify.py and benchmarks/pantograph_vs_paper.py.
"""

PAPER = {
    # Table 10: central composite design, columns m1 kg, m2 kg, k2 N/m, m3 kg, Y Hz.
    # (The printed '+' axial points sit at +2.414 coded, e.g. m1 = 14.535 = 8.5 + 2.414*2.5,
    # while the '-' ones sit at -1.414: see docs/pantograph.md.)
    "table10": [
        (6, 9, 12200, 10, 0.7802), (6, 9, 12200, 18, 1.3784), (6, 9, 15000, 10, 1.2578),
        (6, 9, 15000, 18, 1.3119), (6, 12, 12200, 10, 1.4569), (6, 12, 12200, 18, 1.5112),
        (6, 12, 15000, 10, 0.3441), (6, 12, 15000, 18, 0.8223), (11, 12, 15000, 18, 2.4367),
        (11, 12, 15000, 10, 1.2323), (11, 12, 12200, 18, 3.1195), (11, 12, 12200, 10, 2.0293),
        (11, 9, 15000, 18, 1.5816), (11, 9, 15000, 10, 1.3350), (11, 9, 12200, 18, 2.1674),
        (11, 9, 12200, 10, 1.1184), (8.5, 10.5, 13600, 14, 1.3140),
        (4.965, 10.5, 13600, 14, 0.8335), (14.535, 10.5, 13600, 14, 2.4502),
        (8.5, 8.379, 13600, 14, 1.4300), (8.5, 14.121, 13600, 14, 2.1893),
        (8.5, 10.5, 11620.4, 14, 1.8648), (8.5, 10.5, 16979.6, 14, 0.8649),
        (8.5, 10.5, 13600, 8.344, 0.3574), (8.5, 10.5, 13600, 23.656, 2.1056),
    ],
    # Eq. 29 (coded variables): linear part and interactions; quadratic terms lost in the
    # extraction's signs, so not listed.
    "eq29": {"1": 1.4531, "m1": 0.4222, "m2": -0.1548, "k2": -0.2327, "m3": 0.3624,
             "m1*m2": 0.2006, "m2*k2": -0.2077, "k2*m3": -0.0505, "m1*k2": -0.0287,
             "m2*m3": 0.0549, "m1*m3": 0.1503},
    # Table 11: ANOVA.
    "table11": {"ss_regression": 9.97, "ss_residual": 1.0, "ss_total": 10.97, "dof_total": 24},
    # Table 5: SQP optimum (physical) and its Y (initial -> optimum).
    "table5": {"m1": 6.0, "m2": 12.0, "k2": 13600.0, "m3": 10.0, "Y_initial": 1.314,
               "Y_optimum": 0.0535},
    # Table 6: peaks (Hz).
    "table6": {"test": (6.5, 10.0), "original": (5.5, 9.7), "optimum": (6.5, 9.95)},
}
