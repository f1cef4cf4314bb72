"""Today's figures, pinned as regression checks, in one place.

Measured on 2026-12-22 at commit fa68b3c (orchestrator/ by stage), the runs re-measured at
the default step (the corrected mass, ``simulation.time_step_s = "auto"``) on the same day
(each with the trapezoidal 0.25 ms figures it replaced beside it), on a 2-core x86_64 Linux
machine (AMD EPYC; Python 3.11.7, numpy 2.4.6, scipy 1.17.1, numba 0.68.1, fmpy 0.3.32,
pythonfmu 0.7.0, libcosimpy 0.0.6), each by the computation of the test that checks it. A
pin that fails means pcsim now computes something else: a bug, or a deliberate change whose
new figures are measured and written here, with the date and commit, in the same commit.

Two kinds of figure:

- A run's figures (contact-force statistics in N, support uplift in mm, loss of contact in
  %) are deterministic. Their scatter under a different order of the same arithmetic was
  measured by running each of these runs once more on the SciPy path of the stepper
  (``catenary_fe.kernels.available()`` false: LAPACK's banded solve and SciPy's sparse
  products instead of the compiled kernels with fused multiply-adds): at most 8.7e-9 N on
  the forces (6e-11 of the 145 N static force) and 4.2e-9 mm on the uplift (6.6e-11 of it).
  :func:`assert_run_pinned` allows :data:`RUN_REL` = 1e-9 of those scales, about 15 times
  the worst of it, so the pins hold on another BLAS or compiler and still catch any change
  of the physics, the coupling or the statistics.
- The interop tests compare two implementations of the same arithmetic (our master against
  the catenary FMU, our SSP run, libcosim, a replay), which differ by round-off only:
  :data:`ROUND_OFF` holds the largest difference seen, and the tests allow
  :data:`ROUND_OFF_FACTOR` = 10 times it.
"""

from __future__ import annotations

#: tolerance of a run's pinned figures, relative to the figure's scale (see the module doc)
RUN_REL = 1e-9
#: the scale of the force figures (N): the paper's static force, about the mean force of
#: every run pinned here
FORCE_SCALE_N = 145.0

# ---------------------------------------------------------------- runs (tests/test_cosim.py)

#: the paper scenario as shipped (0.05 m elements), 305 km/h: `pcsim run --json` (the
#: default step: the corrected mass at 0.25 ms; 72.6 s on the loaded machine, 2026-12-22)
PAPER_305 = {
    "mean_N": 144.85771543217007, "std_N": 36.97007288953797,
    "stat_max_N": 255.76793410078398, "stat_min_N": 33.94749676355616,
    "max_N": 237.44144899058742, "min_N": 52.35611828737195,
    "loss_of_contact_pct": 0.0, "uplift_support_max_mm": 65.01673041151587,
}
#: with the trapezoidal 0.25 ms step (the default before the corrected mass; `--set
#: simulation.integrator=trapezoidal --set simulation.time_step_s=0.00025`), reproduced bit
#: for bit on 2026-12-22: mean 144.85451119636275, std 36.946158093647696, stat_max
#: 255.69298547730585, stat_min 34.01603691541966, max 236.95094713785653, min
#: 52.28720090080977, loss 0.0, uplift 65.08445471897748
#: the same at 370 km/h, where contact is lost (the run of `pcsim validate --case paper`,
#: 168 s on the loaded machine, 2026-12-22)
PAPER_370 = {
    "mean_N": 144.92195210512335, "std_N": 68.91032215422167,
    "stat_max_N": 351.6529185677884, "stat_min_N": -61.809014357541685,
    "max_N": 312.2299885729239, "min_N": -0.8919313139745279,
    "loss_of_contact_pct": 9.660842754367934, "uplift_support_max_mm": 82.16098038523332,
}
#: with the trapezoidal 0.25 ms step: mean 144.90242756658114, std 69.11330512593749,
#: stat_max 352.2423429443936, stat_min -62.437487811231335, max 312.13674384542514, min
#: 0.10415615332655756, loss 10.208975676601575, uplift 82.10475961584098
#: test_cosim's quick paper line (0.25 m elements, spans 3-4; the default step there: the
#: corrected mass at 0.5 ms), the monolithic reference. With the trapezoidal 0.25 ms step:
#: mean 145.38337031780412, std 37.09511624704881, stat_max 256.66871905895056, stat_min
#: 34.0980215766577, max 237.35877787555228, min 59.23161463871244
QUICK_MONOLITHIC = {
    "mean_N": 145.38137506218632, "std_N": 37.12654828436238,
    "stat_max_N": 256.76101991527344, "stat_min_N": 34.00173020909918,
    "max_N": 237.8031593620955, "min_N": 59.11581818400399,
}
#: the same line with the two-mass FMU of scenarios/two_mass.toml, default coupling. With the
#: trapezoidal 0.25 ms step: mean 145.76861260510532, std 39.81226037824891, stat_max
#: 265.20539373985207, stat_min 26.331831470358594, max 254.1937669281544, min
#: 54.22043648107886
QUICK_TWO_MASS = {
    "mean_N": 145.77453312139278, "std_N": 39.863488687541306,
    "stat_max_N": 265.3649991840167, "stat_min_N": 26.18406705876886,
    "max_N": 254.2332034978192, "min_N": 53.99580210044901,
}

# ------------------------------------------------------------ runs (tests/test_validate.py)

#: `pcsim validate --case en50318-2002`: the standard's reference model, 0.1 m elements,
#: the default step (the corrected mass at 0.5 ms), per speed (km/h) (108 s and 92 s on the
#: loaded machine, 2026-12-22). With the case's former dt = 1 ms trapezoidal step, 250 km/h:
#: mean 118.06953402660481, std 33.78743143963238, stat_max 219.43182834550197, stat_min
#: 16.70723970770767, max 198.76003876071422, min 37.30317622141005, uplift
#: 51.631942426946644; 300 km/h: mean 117.35362542268966, std 36.564620111356234, stat_max
#: 227.04748575675836, stat_min 7.659765088620958, max 208.36425703797624, min
#: 42.735831436415985, uplift 62.27490423185366; no loss of contact at either
EN50318_2002 = {
    250.0: {"mean_N": 118.06907562735837, "std_N": 33.77115950047305,
            "stat_max_N": 219.3825541287775, "stat_min_N": 16.755597125939232,
            "max_N": 198.7002959054323, "min_N": 37.63527945273477,
            "uplift_support_max_mm": 51.57801631641002, "loss_of_contact_pct": 0.0},
    300.0: {"mean_N": 117.36104877479198, "std_N": 36.71326497351134,
            "stat_max_N": 227.500843695326, "stat_min_N": 7.221253854257952,
            "max_N": 208.29410941894537, "min_N": 42.645650646265196,
            "uplift_support_max_mm": 62.31502036236277, "loss_of_contact_pct": 0.0},
}

# ---------------------------------------------------------- round-off (tests/test_interop.py)

ROUND_OFF_FACTOR = 10.0
#: the largest differences seen between two implementations of the same arithmetic
ROUND_OFF = {
    # the catenary FMU under our master against the built-in Stepper, the short scenario
    "catenary_fmu_force_N": 8.46e-9,
    "catenary_fmu_position_m": 5.7e-14,  # one ulp of the 250 m positions
    "catenary_fmu_head_m": 3.23e-13,
    # `pcsim run` of the exported SSP (jacobi-held, contact_force_next) against the built-in
    # run in its jacobi scheme: the statistics
    "ssp_jacobi_statistics_N": 1.73e-9,
    # libcosim against our jacobi-held master on the same SSP: forces and statistics
    "libcosim_force_N": 1.07e-8,
    "libcosim_statistics_N": 2.88e-10,
    # the pantograph FMU alone, driven by the recorded forces (fmpy and libcosim)
    "replay_head_m": 1.16e-14,
}


def round_off_bound(key: str) -> float:
    """What a round-off comparison allows: :data:`ROUND_OFF_FACTOR` times the difference
    seen."""
    return ROUND_OFF_FACTOR * ROUND_OFF[key]


def assert_run_pinned(got: dict, pinned: dict, what: str) -> None:
    """Every figure of ``pinned`` in ``got`` to :data:`RUN_REL` of its scale: the static
    force for the forces (``*_N``), the figure itself for the uplift and the loss of
    contact."""
    bad = []
    for key, want in pinned.items():
        scale = FORCE_SCALE_N if key.endswith("_N") else abs(want)
        if not abs(got[key] - want) <= RUN_REL * scale:
            bad.append(f"{key} = {got[key]!r}, pinned {want!r}")
    assert not bad, f"{what}: " + "; ".join(bad)
