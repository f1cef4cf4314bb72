"""The FMU side of a scenario: name suggestions and the mapping's explicit
head offset and signed scales (item 8)."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from catenary_fe.errors import InputError
from orchestrator.fmi.checks import check_fmu
from orchestrator.scenario import FmuMapping, apply_overrides, close_matches, load_scenario

# --------------------------------------------------------------------------- item 5


@pytest.mark.parametrize("name, candidates, want", [
    # the two cases: one letter IS the symbol, or a different word: no suggestion
    ("panto.k_frame", ["panto.m_frame", "panto.c_frame", "panto.m_head"], []),
    ("Param.M_plate", ["Param.M_upper", "Param.M_lower"], []),
    ("k1", ["k2", "k3", "m1"], []),
    ("damping_mass_1_s", ["dropper_stiffness_N_m", "dropper_weight_N"], []),
    # slips that are worth a suggestion
    ("span", ["span_m", "n_spans"], ["span_m"]),            # unit suffix left out
    ("span_mm", ["span_m", "stagger_m"], ["span_m"]),       # a letter too many
    ("schem", ["scheme", "settle_s"], ["scheme"]),          # a letter missing
    ("sped_kmh", ["speed_kmh", "ramp_s"], ["speed_kmh"]),
    ("tenison_N", ["tension_N"], ["tension_N"]),            # swapped letters
    ("panto.v_head", ["panto.vel_head", "panto.z_head"], ["panto.vel_head"]),  # abbreviation
    ("panto.m_1", ["panto.m1", "panto.m2"], ["panto.m1"]),  # separator only
    ("Speed_KMH", ["speed_kmh"], ["speed_kmh"]),            # case only
])
def test_only_close_names_are_suggested(name, candidates, want):
    assert close_matches(name, candidates) == want


def test_scenario_key_far_from_every_key_lists_the_keys():
    with pytest.raises(InputError) as ei:
        apply_overrides(load_scenario(), {"catenary.wind_speed_m_s": 0.1})
    (msg,) = ei.value.problems
    assert "did you mean" not in msg and "valid keys: " in msg and "dropper_stiffness_N_m" in msg


def test_unknown_fmu_parameter_lists_parameters_with_units(c2mass_fmu, vendor_mapping):
    """The issue's case (panto.k_frame taken for panto.m_frame, before the two-mass FMU had a
    frame spring): a one-letter symbol that differs names another quantity, so panto.d_frame
    is not taken for panto.m_frame, k_frame or c_frame; the FMU's parameters are listed with
    units instead."""
    _, p = check_fmu(c2mass_fmu, vendor_mapping, {"panto.d_frame": 50.0, "panto.m_hed": 7.0})
    assert len(p) == 2
    assert 'pantograph.parameters."panto.d_frame"' in p[0] and "did you mean" not in p[0]
    assert "the FMU's parameters: " in p[0] and "panto.m_frame (kg)" in p[0]
    assert "panto.k_head (N/m)" in p[0]
    assert "did you mean 'panto.m_head'?" in p[1]
    assert "the FMU's parameters" not in p[1]  # listed once


def test_unit_check_keeps_the_sign_of_a_scale(c3dof_fmu, vendor_mapping):
    # the magnitude follows from the declared unit (kN); the sign is the user's choice
    flipped = replace(vendor_mapping, contact_force_scale=-1000.0, head_displacement_scale=-1.0)
    assert check_fmu(c3dof_fmu, flipped, {})[1] == []
    _, p = check_fmu(c3dof_fmu, replace(vendor_mapping, contact_force_scale=-1.0), {})
    assert len(p) == 1 and "set pantograph.mapping.contact_force_scale = -1000" in p[0]


def test_zero_scale_is_refused():
    with pytest.raises(InputError) as ei:
        apply_overrides(load_scenario(), {"pantograph.mapping.head_velocity_scale": 0})
    assert "head_velocity_scale=0: must not be 0" in ei.value.problems[0]


# --------------------------------------------------------------------------- item 8

# One pythonfmu pantograph (a mass on a weak spring and a damper, held at rest by the static
# force) that speaks either the master's convention or a vendor's: flipped = 1 reports the
# head as millimetres DOWNWARD from a datum 5300 mm above the wire's frame, its velocity in
# mm/s downward, takes the force on the head in kN UPWARD, the static force in kN and the
# initial position in its own frame. Its internal state is SI and upward either way, so the
# two conventions are the same dynamics seen through different units, signs and offsets.
SLAVE = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class PcsimTestFlippedPanto(Fmi2Slave):
    def __init__(self, **kw):
        super().__init__(**kw)
        self.m, self.k, self.c = 8.0, 100.0, 60.0
        self.flipped, self.datum_mm = 0.0, 5300.0
        self.F_static, self.z_init, self.F_in = 0.0, 0.0, 0.0
        self.y = self.v = self.y0 = 0.0
        for n in ("m", "k", "c", "flipped", "datum_mm", "F_static", "z_init"):
            self.register_variable(Real(n, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed))
        self.register_variable(Real("F_in", causality=Fmi2Causality.input,
                                    variability=Fmi2Variability.continuous))
        self.register_variable(Real("z_out", causality=Fmi2Causality.output,
                                    variability=Fmi2Variability.continuous,
                                    getter=lambda: self.datum_mm - 1000.0 * self.y
                                    if self.flipped else self.y))
        self.register_variable(Real("v_out", causality=Fmi2Causality.output,
                                    variability=Fmi2Variability.continuous,
                                    getter=lambda: -1000.0 * self.v if self.flipped else self.v))

    def exit_initialization_mode(self):
        self.y0 = (self.datum_mm - self.z_init) / 1000.0 if self.flipped else self.z_init
        self.y, self.v = self.y0, 0.0

    def do_step(self, t, dt):
        Fc = -1000.0 * self.F_in if self.flipped else self.F_in
        Fs = 1000.0 * self.F_static if self.flipped else self.F_static
        n = 20
        h = dt / n
        for _ in range(n):  # semi-implicit Euler: the same arithmetic in both conventions
            a = (Fs - Fc - self.c * self.v - self.k * (self.y - self.y0)) / self.m
            self.v += h * a
            self.y += h * self.v
        return True
'''

PLAIN = dict(contact_force="F_in", head_displacement="z_out", head_velocity="v_out",
             static_force="F_static", initial_position="z_init")
VENDOR = dict(PLAIN, contact_force_scale=-1000.0, head_displacement_scale=-0.001,
              head_velocity_scale=-0.001, static_force_scale=1000.0,
              initial_position_scale=-0.001)


@pytest.fixture(scope="module")
def flipped_fmu(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("flipped_fmu")
    script = d / "pcsim_test_flipped_panto.py"
    script.write_text(textwrap.dedent(SLAVE))
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(script), "-d",
                    str(d)], check=True, capture_output=True, cwd=d)
    return d / "PcsimTestFlippedPanto.fmu"


def _scenario(fmu: Path, parameters: dict, mapping: dict):
    return apply_overrides(load_scenario(), {
        "catenary.n_spans": 4, "catenary.element_length_m": 0.25,
        "simulation.settle_s": 0.05, "simulation.ramp_s": 0.05,
        "simulation.start_position_m": 45.0, "simulation.eval_first_span": 2,
        "simulation.eval_last_span": 2, "output.plots": False,
        "pantograph.fmu": str(fmu), "pantograph.parameters": parameters,
        "pantograph.mapping": mapping})


def _run(fmu: Path, parameters: dict, mapping: dict):
    from orchestrator.coupling import prepare, run_cosim
    from orchestrator.coupling.pantographs import open_pantograph

    sc = _scenario(fmu, parameters, mapping)
    setup = prepare(sc)
    pan, z_off = open_pantograph(sc, fmu, setup)
    try:
        r = run_cosim(setup, pan, z_offset_m=z_off)
    finally:
        pan.close()
    return z_off, r.col("contact_force_N"), r.col("head_z_m")


def test_offset_and_negative_scales_map_a_downward_mm_fmu(flipped_fmu, caplog):
    """The vendor convention through an explicit offset and scales of -1 sign gives the run
    of the plain convention. Bound: both runs do the same SI arithmetic; the conversions
    round at ~1e-16 of 5.3 m (~1e-15 m), which the 50 kN/m contact turns into ~1e-10 N; a
    wrong sign or offset is off by newtons (checked by the last run)."""
    z0, F_plain, z_plain = _run(flipped_fmu, {}, PLAIN)
    assert z0 == 0.0  # t0 reading: the FMU honoured the initial position
    assert np.ptp(F_plain) > 50.0  # a real run: the force varies by tens of newtons
    off, F_vendor, z_vendor = _run(flipped_fmu, {"flipped": 1.0},
                                   dict(VENDOR, head_displacement_offset_m=5.3))
    assert off == 5.3
    assert np.max(np.abs(F_vendor - F_plain)) < 1e-6
    assert np.max(np.abs(z_vendor - z_plain)) < 1e-9
    assert "did not start where" not in caplog.text
    # the documented default, the offset read at t0, is what an FMU without an initial
    # position needs: it starts at its own rest (z_out = 0 mm here) and is taken to be in
    # equilibrium there
    off, F_t0, _ = _run(flipped_fmu, {"flipped": 1.0}, dict(VENDOR, initial_position=""))
    assert off != 0.0 and np.max(np.abs(F_t0 - F_plain)) < 1e-6
    # control: the downward displacement read as upward puts the head 10.6 m away from the
    # wire; the run guard stops it as diverged instead of giving a (wrong) result
    from orchestrator.coupling.guards import RunDiverged

    with pytest.raises(RunDiverged, match="pantograph head moved"):
        _run(flipped_fmu, {"flipped": 1.0},
             dict(VENDOR, head_displacement_scale=0.001, head_displacement_offset_m=-5.3))


def test_offset_that_misplaces_the_head_is_reported(flipped_fmu, caplog):
    """An FMU without an initial position, started by its own parameter at the static
    position, but an offset 2 mm off its datum: the head starts 2 mm off, and the user is
    told so."""
    from orchestrator.coupling import prepare
    from orchestrator.coupling.pantographs import open_pantograph

    mapping = dict(VENDOR, initial_position="", head_displacement_offset_m=5.302)
    setup = prepare(_scenario(flipped_fmu, {"flipped": 1.0}, mapping))
    sc = _scenario(flipped_fmu, {"flipped": 1.0, "z_init": 1000 * (5.3 - setup.z_head0_m)},
                   mapping)
    pan, off = open_pantograph(sc, flipped_fmu, setup)
    pan.close()
    assert off == 5.302
    assert "did not start where the master put it" in caplog.text and "2 mm above" in caplog.text


def test_offset_key_in_a_file(tmp_path):
    f = tmp_path / "v.toml"
    f.write_text('extends = "paper"\n[pantograph.mapping]\nhead_displacement_offset_m = -5.3\n'
                 'head_displacement_scale = -0.001\n')
    m = load_scenario(f).pantograph.mapping
    assert m.head_displacement_offset_m == -5.3 and m.head_displacement_scale == -0.001
    assert FmuMapping().head_displacement_offset_m is None  # default: read at t0
