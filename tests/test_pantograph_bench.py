"""Simulated following-performance test through the FMU: the four sine cases against the
closed-form steady state, and the receptance estimate S_FY/S_FF against Eq. 27."""

from __future__ import annotations

import numpy as np
import pytest

from pantograph_fmu import bench, build
from pantograph_fmu.model import PantographParams, receptance, receptance_peaks

P = PantographParams(m1=6.0, m2=12.0, m3=10.0, k1=12340.0, k2=13600.0, k3=0.0, c1=30.0,
                     c2=0.0, c3=64.9, static_force=bench.STATIC_FORCE_N)
H = 1e-3


@pytest.fixture(scope="module")
def fmu_path(tmp_path_factory):
    return build.build_fmu(tmp_path_factory.mktemp("bench_fmu"))


@pytest.mark.parametrize("case", bench.PAPER_CASES, ids=lambda c: c.name)
def test_sine_cases_match_closed_form_steady_state(fmu_path, case):
    res, run = bench.run_sine(fmu_path, P, case, h=H)
    # Steady state of head + contact spring: dF = -k_s U / (1 + k_s R), Y = -R dF.
    ks = bench.CONTACT_STIFFNESS_N_M
    R = receptance(P, case.freq_hz)
    dF = -ks * case.amplitude_m / (1 + ks * R)
    Y = -R * dF
    # The explicit coupling (force from the start-of-step position, held) adds a delay of
    # ~h/2 in the loop: omega*h/2 = 0.03 rad at 10 Hz, worth up to ~1 % here; 2 % bound.
    assert res.force_amplitude_N == pytest.approx(abs(dF), rel=0.02)
    assert res.head_amplitude_m == pytest.approx(abs(Y), rel=0.02)
    # The preload 175 N keeps the bilateral spring compressive in all four cases of the paper.
    assert res.force_min_N > 0
    assert run.contact_force_N[0] == pytest.approx(bench.STATIC_FORCE_N)


def test_slow_case_follows_as_a_rigid_body(fmu_path):
    """At 0.5 Hz (far below 6.5 Hz) the frame moves rigidly: |dF| = |-w^2 m_tot + j w c3| A
    to O((f/f1)^2) ~ 1 %."""
    case = bench.PAPER_CASES[0]
    res, _ = bench.run_sine(fmu_path, P, case, h=H)
    w = 2 * np.pi * case.freq_hz
    m_tot = P.m1 + P.m2 + P.m3
    assert res.force_amplitude_N == pytest.approx(abs(-w**2 * m_tot + 1j * w * P.c3)
                                                  * case.amplitude_m, rel=0.03)
    assert res.head_amplitude_m == pytest.approx(case.amplitude_m, rel=0.02)


@pytest.mark.slow
def test_broadband_receptance_estimate_matches_eq27_near_peaks(fmu_path):
    est = bench.run_broadband(fmu_path, P, period_s=8.192, n_periods=4, h=H)
    f = est.f_hz
    Ra = receptance(P, np.where(f > 0, f, 1.0))
    Rd = Ra * bench.zoh_delay(f, H)
    for fp in receptance_peaks(P):
        sel = np.abs(f - fp) < 1.0
        # Periodic excitation, one period per segment, rectangular window: no leakage, so
        # what is left is the ZOH sampling (a force held over a step reaches the samples
        # h/2 late, and the held-input discretisation differs from the continuous R by
        # ~(w h)^2/24 = 2e-4 at 10 Hz) and the start-up transient (~1e-4). Bound: 2e-3.
        assert np.max(np.abs(est.R_m_N[sel] - Rd[sel]) / np.abs(Rd[sel])) < 2e-3
        assert np.max(np.abs(np.abs(est.R_m_N[sel]) / np.abs(Ra[sel]) - 1)) < 2e-3
        # Without the delay the complex error is the phase w h/2 (2-3.5 %): not round-off.
        raw = np.abs(est.R_m_N[sel] - Ra[sel]) / np.abs(Ra[sel])
        assert np.max(raw) > 5 * np.max(np.abs(est.R_m_N[sel] - Rd[sel]) / np.abs(Rd[sel]))
        # Sign convention: F = -F_c estimates +R_1; the other sign would be off by 2|R|.
        assert np.max(np.abs(est.R_m_N[sel] + Ra[sel]) / np.abs(Ra[sel])) > 1.9
        # The estimated peak is the bin next to the analytic one (bins 0.122 Hz apart).
        i = np.argmax(np.where(sel, np.abs(est.R_m_N), 0))
        assert abs(f[i] - fp) <= (f[1] - f[0])
        assert est.coherence[sel].min() > 0.999
