"""The vehicle under the pantograph: the car model against closed forms,
its energy balance, the track irregularity generator against its spectrum, and the FMU in
fmpy against the model in Python."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu
from scipy.linalg import expm, solve_continuous_lyapunov
from scipy.signal import welch

from catenary_fe.errors import InputError
from orchestrator.fmi.checks import checked_system_fmu
from vehicle_fmu import build, interface, model, track
from vehicle_fmu.model import (
    DOFS,
    N_DOF,
    Stepper,
    VehicleParams,
    VehicleSim,
    assemble,
    energy,
    state_space,
    static_state,
)

P = VehicleParams()
VERTICAL = [DOFS.index(n) for n in ("z_c", "theta_c", "z_t1", "theta_t1", "z_t2", "theta_t2")]


def two_mass_frequencies(m1, m2, k1, k2):
    """Undamped frequencies (Hz) of m1 on k2 on m2 on k1 to the ground:
    det([[k2 - w^2 m1, -k2], [-k2, k1 + k2 - w^2 m2]]) = 0, a quadratic in w^2."""
    a, b, c = m1 * m2, -(m1 * (k1 + k2) + m2 * k2), k1 * k2
    disc = np.sqrt(b * b - 4 * a * c)
    return np.sqrt(np.array([(-b - disc) / (2 * a), (-b + disc) / (2 * a)])) / (2 * np.pi)


# ----------------------------------------------------------------------------- the model

def test_bounce_and_pitch_frequencies_match_the_two_mass_per_end_closed_form():
    """A symmetric car's vertical modes split into bounce (both ends in phase) and pitch
    (in antiphase); each is half the body (mass m_c/2, or I_c/(2 L_c^2) at an end) on the
    two air springs of a bogie (2 k_sz) on the bogie (m_t) on its four axle boxes (4 k_pz);
    the bogies' own pitch is I_t on 4 k_pz L_t^2."""
    M, _, K, *_ = assemble(P)
    sub = np.ix_(VERTICAL, VERTICAL)
    f = np.sort(np.sqrt(np.linalg.eigvals(np.linalg.solve(M[sub], K[sub])).real)) / (2 * np.pi)
    bounce = two_mass_frequencies(P.m_body / 2, P.m_bogie, 4 * P.k_pz, 2 * P.k_sz)
    pitch = two_mass_frequencies(P.I_body_pitch / (2 * P.L_c**2), P.m_bogie, 4 * P.k_pz,
                                 2 * P.k_sz)
    bogie_pitch = np.sqrt(4 * P.k_pz * P.L_t**2 / P.I_bogie_pitch) / (2 * np.pi)
    want = np.sort(np.r_[bounce, pitch, bogie_pitch, bogie_pitch])
    np.testing.assert_allclose(f, want, rtol=1e-10)
    # the body modes of a high-speed car: bounce about 1.2 Hz, pitch about 1.5 Hz
    assert 1.0 < bounce[0] < 1.4 and 1.3 < pitch[0] < 1.8


def test_a_uniform_track_offset_moves_the_car_rigidly():
    """Every spring's elongation is zero when the car translates with the track."""
    r = np.r_[np.full(4, 1.5e-3), np.full(4, -2.0e-3)]
    q = static_state(P, r)[:N_DOF]
    want = np.zeros(N_DOF)
    for n in ("z_c", "z_t1", "z_t2"):
        want[DOFS.index(n)] = 1.5e-3
    for n in ("y_c", "y_t1", "y_t2"):
        want[DOFS.index(n)] = -2.0e-3
    np.testing.assert_allclose(q, want, rtol=0, atol=1e-15)


def sine_profile(wavelength, n=200):
    x = np.arange(n) * wavelength / n
    return track.TrackProfile(0.0, wavelength / n, np.sin(2 * np.pi * x / wavelength),
                              np.zeros(n), periodic=True, source="unit sine")


@pytest.mark.parametrize("f_hz", [0.7, 1.19, 2.5, 6.5])
def test_unit_sine_track_gives_the_closed_form_bounce_transmissibility(f_hz):
    """A unit sine of wavelength 2.5 m puts all four wheelsets in phase (their spacings,
    2.5, 15 and 17.5 m, are whole wavelengths), so only bounce is excited and the roof
    moves as the body of the damped two-mass chain under base motion R:
    Z1/R = (k1 + c1 s)(k2 + c2 s) / ((m1 s^2 + k2 + c2 s)(m2 s^2 + k1 + c1 s + k2 + c2 s)
    - (k2 + c2 s)^2), per end: m1 = m_c/2, m2 = m_t, k1 = 4 k_pz, c1 = 4 c_pz,
    k2 = 2 k_sz, c2 = 2 c_sz.

    The speed is chosen so that one step covers one sample of the profile: the track
    input is then exactly the linear interpolation of the samples, whose fundamental is
    the sine's times sinc^2(pi/200) = 1 - 8.2e-5 (the harmonics, at 199 and 201 times
    the frequency, are filtered out). 30 s of run leave exp(-30/2.2) = 1e-6 of the
    slowest bounce transient (time constant 2.2 s), hence rel=1e-5."""
    lam, n = 2.5, 200
    v = f_hz * lam
    h = lam / n / v
    sim = VehicleSim(P, sine_profile(lam, n), initial_speed=v)
    sim.initialize(0.0)
    steps = int(round(30.0 / h))
    per = int(round(1.0 / (f_hz * h)))  # steps per period (exact: n)
    zs, vz = [], []
    for k in range(steps):
        sim.step(k * v * h, 0.0, h)
        if k >= steps - 5 * per:
            z, w, _, _ = sim.roof()
            zs.append(z)
            vz.append(w)
    t = (np.arange(steps - 5 * per, steps) + 1) * h
    basis = np.column_stack([np.sin(2 * np.pi * f_hz * t), np.cos(2 * np.pi * f_hz * t)])
    amp = np.hypot(*np.linalg.lstsq(basis, np.array(zs), rcond=None)[0])
    vamp = np.hypot(*np.linalg.lstsq(basis, np.array(vz), rcond=None)[0])
    s = 2j * np.pi * f_hz
    m1, m2 = P.m_body / 2, P.m_bogie
    a1, a2 = 4 * P.k_pz + 4 * P.c_pz * s, 2 * P.k_sz + 2 * P.c_sz * s
    T = a1 * a2 / ((m1 * s**2 + a2) * (m2 * s**2 + a1 + a2) - a2**2)
    T *= (np.sin(np.pi / n) / (np.pi / n)) ** 2
    assert amp == pytest.approx(abs(T), rel=1e-5)
    assert vamp == pytest.approx(abs(s * T), rel=1e-5)


def run_sine(profile_z, f_hz, T, lam=2.5, n=200):
    """Steady amplitudes (roof z, vz, y, vy) of the car on a unit sine of wavelength ``lam``
    in z (``profile_z``) or in y, one profile sample per step, fitted over 5 periods
    after ``T`` seconds."""
    x = np.arange(n) * lam / n
    sine = np.sin(2 * np.pi * x / lam)
    zero = np.zeros(n)
    prof = track.TrackProfile(0.0, lam / n, sine if profile_z else zero,
                              zero if profile_z else sine, periodic=True)
    v = f_hz * lam
    h = lam / n / v
    sim = VehicleSim(P, prof, initial_speed=v)
    sim.initialize(0.0)
    steps, per = int(round(T / h)), n
    rows = []
    for k in range(steps):
        sim.step(k * v * h, 0.0, h)
        if k >= steps - 5 * per:
            rows.append(sim.roof())
    t = (np.arange(steps - 5 * per, steps) + 1) * h
    basis = np.column_stack([np.sin(2 * np.pi * f_hz * t), np.cos(2 * np.pi * f_hz * t)])
    coef = np.linalg.lstsq(basis, np.array(rows), rcond=None)[0]
    return np.hypot(coef[0], coef[1])


def chain(m1, f_hz):
    """Body-end over base transmissibility of the per-end vertical chain (body end m1 on
    2 k_sz, 2 c_sz over a bogie m_t on 4 k_pz, 4 c_pz)."""
    s = 2j * np.pi * f_hz
    a1, a2 = 4 * P.k_pz + 4 * P.c_pz * s, 2 * P.k_sz + 2 * P.c_sz * s
    return a1 * a2 / ((m1 * s**2 + a2) * (P.m_bogie * s**2 + a1 + a2) - a2**2)


@pytest.mark.parametrize("lam, f_hz", [(35.0, 1.54), (35.0, 1.0), (23.0, 1.2), (23.0, 3.0)])
def test_unit_sine_of_any_wavelength_gives_bounce_plus_pitch_closed_form(lam, f_hz):
    """A bogie's bounce sees the mean of its two wheelsets' track, R_j (its pitch does not
    reach the body: the air springs sit over its centre). The car's bounce takes
    (R_1 + R_2)/2 through the bounce chain (end mass m_c/2), its pitch (R_1 - R_2)/2 through
    the pitch chain (end mass I_y/(2 L_c^2), end displacement L_c theta), so the roof moves
    by T_b (R_1+R_2)/2 + (mount_x/L_c) T_p (R_1-R_2)/2, with the wheelset ``w`` at
    ``position + a_w - mount_x`` seeing the phase ``exp(i k (a_w - mount_x))``. At 35 m
    the bogie centres are half a wavelength apart: pitch only. The grid (0.125 m) puts every
    wheelset on a sample, so each sees the same interpolated sine (factor sinc^2(pi/n))."""
    n = int(round(lam / 0.125))
    k = 2 * np.pi / lam
    r = np.exp(1j * k * (model.wheelset_offsets(P) - P.mount_x))
    R1, R2 = r[:2].mean(), r[2:].mean()
    want = chain(P.m_body / 2, f_hz) * (R1 + R2) / 2 + \
        P.mount_x / P.L_c * chain(P.I_body_pitch / (2 * P.L_c**2), f_hz) * (R1 - R2) / 2
    want = abs(want) * (np.sin(np.pi / n) / (np.pi / n)) ** 2
    amp = run_sine(True, f_hz, 30.0, lam=lam, n=n)
    assert amp[0] == pytest.approx(want, rel=1e-5)
    assert amp[1] == pytest.approx(2 * np.pi * f_hz * want, rel=1e-5)
    assert amp[2] < 1e-15  # no lateral motion from the vertical profile


@pytest.mark.parametrize("f_hz", [0.6, 1.0, 3.0])
def test_unit_lateral_sine_gives_the_closed_form_sway_and_roll(f_hz):
    """The same in-phase sine in alignment: per end, half the body (sway y, roll phi with
    half the roll inertia) on two lateral springs 2 k_sy at h_s below its centre of gravity
    and on the roll stiffness of its two air springs, 2 k_sz b_s^2, over a bogie (sway) on
    four lateral axle-box springs 4 k_py; written out by hand:
        K = [[2ksy, -2ksy h, -2ksy], [-2ksy h, 2ksy h^2 + 2ksz b^2, 2ksy h],
             [-2ksy, 2ksy h, 2ksy + 4kpy]]  (C alike), M = diag(m_c/2, I_x/2, m_t),
    the roof at y + mount_height*phi. 40 s of run leave exp(-40/2.8) = 1e-6 of the slowest
    sway transient (time constant 2.8 s)."""
    h, b, hr = P.h_s, P.b_s, P.mount_height

    def mat(ksy, ksz, kpy):
        return np.array([[2 * ksy, -2 * ksy * h, -2 * ksy],
                         [-2 * ksy * h, 2 * ksy * h * h + 2 * ksz * b * b, 2 * ksy * h],
                         [-2 * ksy, 2 * ksy * h, 2 * ksy + 4 * kpy]])

    K, C = mat(P.k_sy, P.k_sz, P.k_py), mat(P.c_sy, P.c_sz, P.c_py)
    M = np.diag([P.m_body / 2, P.I_body_roll / 2, P.m_bogie])
    w = 2 * np.pi * f_hz
    Y = np.linalg.solve(K - w * w * M + 1j * w * C,
                        np.array([0.0, 0.0, 4 * P.k_py + 4j * w * P.c_py]))
    roof = abs(Y[0] + hr * Y[1]) * (np.sin(np.pi / 200) / (np.pi / 200)) ** 2
    amp = run_sine(False, f_hz, 40.0)
    assert amp[2] == pytest.approx(roof, rel=1e-5)
    assert amp[3] == pytest.approx(w * roof, rel=1e-5)
    assert amp[0] < 1e-15 and amp[1] < 1e-15  # no vertical motion from alignment


def test_zero_track_gives_zero_motion_exactly():
    sim = VehicleSim(P, track.flat(), initial_speed=83.3)
    sim.initialize(0.0)
    for k in range(500):
        sim.step(k * 0.0833, 0.0, 1e-3)
    assert not np.any(sim.x) and sim.roof() == (0.0, 0.0, 0.0, 0.0)


def test_free_vehicle_energy_decays_by_the_dissipation_integral():
    """Off equilibrium and let go on a flat track: E(T) = E(0) - int_0^T q'^T C q' dt, the
    integral exactly x0^T W x0 with W = int_0^T e^{A^T t} Q e^{A t} dt = X - e^{A^T T} X
    e^{A T}, X the solution of the Lyapunov equation A^T X + X A = -Q (A is stable)."""
    _, C, *_ = assemble(P)
    A = state_space(P)[0]
    x0 = np.zeros(2 * N_DOF)
    for n, v in (("z_c", 0.01), ("theta_c", 1e-3), ("z_t1", -0.004), ("phi_c", 5e-3),
                 ("y_c", 0.02), ("psi_c", -1e-3), ("y_t2", 3e-3)):
        x0[DOFS.index(n)] = v
    st = Stepper(P)
    T, h = 2.0, 1e-3
    x = x0.copy()
    z = np.zeros(model.N_TRACK)
    for _ in range(int(round(T / h))):
        x = st.step(x, z, z, 0.0, h)
    n2 = 2 * N_DOF
    Q = np.zeros((n2, n2))
    Q[N_DOF:, N_DOF:] = C
    X = solve_continuous_lyapunov(A.T, -Q)
    E = expm(A * T)
    dissipated = x0 @ (X - E.T @ X @ E) @ x0
    E0, E1 = energy(P, x0), energy(P, x)
    assert E1 < 0.7 * E0  # it really decays
    assert E0 - E1 == pytest.approx(dissipated, rel=1e-9)


def test_undamped_vehicle_keeps_its_energy():
    p = VehicleParams(**{**P.as_dict(), **{k: 0.0 for k in P.as_dict() if k.startswith("c_")}})
    x = static_state(p, np.r_[np.full(4, 0.0), np.full(4, 0.0)])
    x[DOFS.index("z_c")], x[N_DOF + DOFS.index("y_t1")] = 0.01, 0.05
    E0 = energy(p, x)
    st, z = Stepper(p), np.zeros(model.N_TRACK)
    for _ in range(3000):
        x = st.step(x, z, z, 0.0, 1e-3)
    assert energy(p, x) == pytest.approx(E0, rel=1e-10)


def test_roof_force_deflects_the_roof_by_the_static_flexibility():
    """A downward force F at the mount lowers it by F * a_z K^-1 a_z (Maxwell)."""
    _, _, K, *_ = assemble(P)
    a_z = model.roof_rows(P)[0]
    q = static_state(P, None, 150.0)[:N_DOF]
    assert a_z @ q == pytest.approx(-150.0 * a_z @ np.linalg.solve(K, a_z), rel=1e-12)
    assert a_z @ q < 0


def test_bad_parameters_are_named():
    bad = interface.problems({"k_pz": -1.0, "track_dx_m": 0.0, "nonsense": 1.0}, model, track)
    text = "\n".join(bad)
    assert "k_pz" in text and "dx_m" in text and "'nonsense'" in text and len(bad) == 3
    assert "track_spectrum" in "\n".join(interface.problems({"track_spectrum": 7}, model,
                                                           track))
    with pytest.raises(ValueError, match="L_t"):
        VehicleSim(VehicleParams(L_t=9.0), track.flat())


# ----------------------------------------------------------------------------- the track

def test_generated_profile_has_the_spectrum():
    """Welch's estimate (Hann, 4096 samples, 15 segments) of a 8192 m profile against the
    formula, in 15 logarithmic bands over the generated band (clear of its edges by a
    factor 4 and 1.3 for the window's leakage). Each band averages n >= 9 Welch bins whose
    relative spread is about 0.1 (measured, as 1/sqrt(15 segments x overlap gain)), so a
    band's mean has a standard error below 0.1*sqrt(1.5/n) <= 0.041 (neighbouring Hann bins
    are correlated, hence 1.5): 0.15 is over 3.5 of them; the mean over all 753 bins has a
    standard error of 0.005 and must be within 0.02."""
    p = track.generate("german_low", seed=3, length_m=8192.0, dx_m=0.25)
    for sig, direction in ((p.z, "vertical"), (p.y, "lateral")):
        f, S = welch(sig, fs=1.0 / p.dx, nperseg=4096)  # one-sided, m^2/(cycle/m)
        om, S_om = 2 * np.pi * f, S / (2 * np.pi)         # to rad/m
        band = (om > 4 * 2 * np.pi / 120.0) & (om < 2 * np.pi / 1.0 / 1.3)
        ratio = S_om[band] / track.psd(om[band], "german_low", direction)
        assert ratio.mean() == pytest.approx(1.0, abs=0.02)
        edges = np.geomspace(om[band][0], om[band][-1] * (1 + 1e-9), 16)
        for lo, hi in zip(edges[:-1], edges[1:]):
            m = (om[band] >= lo) & (om[band] < hi)
            assert m.sum() >= 9
            assert ratio[m].mean() == pytest.approx(1.0, abs=0.15), (direction, lo, hi)


def test_generated_variance_is_the_integral_of_the_spectrum():
    """sigma^2 = int S dOmega over the band; with the partial fractions
    Oc^2/((W^2+Or^2)(W^2+Oc^2)) = Oc^2/(Oc^2-Or^2) (1/(W^2+Or^2) - 1/(W^2+Oc^2)) the
    integral is A Oc^2/(Oc^2-Or^2) [atan(W/Or)/Or - atan(W/Oc)/Oc] between the band's ends.
    The generator's sum over discrete Omega_k differs from it by the discretisation only
    (dOmega = 7.7e-4 rad/m against a lower band end of 0.052 rad/m: under 1 %)."""
    p = track.generate("german_high", seed=11, length_m=8192.0, dx_m=0.25)
    sp = track.SPECTRA["german_high"]
    Oc, Or = sp["omega_c"], sp["omega_r"]

    def prim(W, A):
        return A * Oc**2 / (Oc**2 - Or**2) * (np.arctan(W / Or) / Or - np.arctan(W / Oc) / Oc)

    lo, hi = 2 * np.pi / 120.0, 2 * np.pi / 1.0
    for sig, A in ((p.z, sp["A_v"]), (p.y, sp["A_a"])):
        assert np.var(sig) == pytest.approx(prim(hi, A) - prim(lo, A), rel=0.01)
        assert abs(np.mean(sig)) < 1e-15


def test_the_seed_reproduces_the_profile():
    a = track.generate(seed=42, length_m=2048.0)
    b = track.generate(seed=42, length_m=2048.0)
    c = track.generate(seed=43, length_m=2048.0)
    assert np.array_equal(a.z, b.z) and np.array_equal(a.y, b.y)
    assert not np.allclose(a.z, c.z)
    # vertical and lateral are independent draws
    assert abs(np.corrcoef(a.z, a.y)[0, 1]) < 0.2


def test_profile_lookup_interpolates_wraps_and_refuses_outside(tmp_path):
    p = track.TrackProfile(0.0, 0.5, np.array([0.0, 1.0, 3.0, 2.0]), np.zeros(4), True)
    z, _ = p.at(np.array([0.25, 1.25, 1.75, 2.0 + 0.25, -0.25]))
    np.testing.assert_allclose(z, [0.5, 2.5, 1.0, 0.5, 1.0], rtol=1e-15)
    g = track.generate(seed=1, length_m=256.0)
    f = track.write_profile(g, tmp_path / "t.txt")
    r = track.read_profile(f)
    assert np.array_equal(r.z, g.z) and np.array_equal(r.y, g.y) and not r.periodic
    with pytest.raises(ValueError, match=r"t\.txt.*outside"):
        r.at(np.array([300.0]))
    (tmp_path / "bad.txt").write_text("0 0 0\n1 0\n")
    with pytest.raises(ValueError, match=r"bad\.txt, line 2"):
        track.read_profile(tmp_path / "bad.txt")


@pytest.mark.parametrize("kw, name", [({"dx_m": 0.6}, "wavelength_min_m"),
                                      ({"length_m": 100.0}, "wavelength_max_m"),
                                      ({"seed": -1}, "seed"),
                                      ({"spectrum": "fra6"}, "spectrum")])
def test_generator_rejects_bad_arguments_by_name(kw, name):
    with pytest.raises(ValueError, match=name):
        track.generate(**kw)


# ----------------------------------------------------------------------------- the FMU

@pytest.fixture(scope="module")
def fmu_path(tmp_path_factory):
    return build.build_fmu(tmp_path_factory.mktemp("vehicle_fmu"))


class Fmu:
    """The vehicle FMU in fmpy's low-level FMI 2.0 API."""

    def __init__(self, path, params: dict):
        md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        types = {v.name: v.type for v in md.modelVariables}
        self.dir = extract(str(path))
        self.f = FMU2Slave(guid=md.guid, unzipDirectory=self.dir,
                           modelIdentifier=md.coSimulation.modelIdentifier,
                           instanceName="vehicle")
        self.f.instantiate(loggingOn=True)
        self.f.setupExperiment(startTime=0.0)
        self.f.enterInitializationMode()
        for k, v in params.items():
            {"Real": self.f.setReal, "Integer": self.f.setInteger,
             "String": self.f.setString}[types[k]]([self.vr[k]], [v])
        self.f.exitInitializationMode()
        self.k = 0
        self.out = [self.vr[n] for n in interface.OUTPUTS]

    def step(self, x, F, h):
        self.f.setReal([self.vr["position_m"], self.vr["roof_force_N"]], [x, F])
        self.f.doStep(currentCommunicationPoint=self.k * h, communicationStepSize=h,
                      noSetFMUStatePriorToCurrentPoint=False)
        self.k += 1
        return tuple(self.f.getReal(self.out))

    def close(self):
        self.f.terminate()
        self.f.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)


def test_fmu_passes_the_validator_and_the_projects_checks(fmu_path):
    assert validate_fmu(str(fmu_path)) == []
    md = checked_system_fmu(fmu_path, {"track_seed": 4, "k_pz": 1.2e6})
    by = {v.name: v for v in md.modelVariables}
    for name in ("position_m", "roof_force_N"):
        assert by[name].causality == "input" and by[name].type == "Real"
    for name, unit in (("roof_z_m", "m"), ("roof_vz_m_s", "m/s"), ("roof_y_m", "m"),
                       ("roof_vy_m_s", "m/s")):
        assert by[name].causality == "output" and by[name].description.endswith(f"[{unit}]")
    assert md.coSimulation.canGetAndSetFMUstate
    with pytest.raises(InputError, match="'k_pzz'"):
        checked_system_fmu(fmu_path, {"k_pzz": 1.0})


def test_fmu_in_fmpy_equals_the_model_in_python(fmu_path):
    """Same bundled code, same operations: identical outputs, step by step; a state saved
    and restored repeats the same steps."""
    params = {"track_seed": 9, "track_length_m": 2048.0, "initial_speed_m_s": 83.0,
              "track_spectrum": 2}
    sim = interface.make_sim(params, model, track)
    sim.initialize(120.0)
    fmu = Fmu(fmu_path, {**params, "position_m": 120.0})
    try:
        rng = np.random.default_rng(2)
        h = 1e-3
        seq = [(120.0 + 83.0 * k * h, 120.0 + 30.0 * rng.standard_normal())
               for k in range(600)]
        got = []
        for x, F in seq:
            got.append(fmu.step(x, F, h))
            sim.step(x, F, h)
            assert got[-1] == sim.roof()
        assert np.std(np.array(got)[:, 0]) > 1e-4  # the track does move the roof
        state = fmu.f.getFMUstate()
        later = [fmu.step(x + 0.5, F, h) for x, F in seq[:50]]
        fmu.f.setFMUstate(state)
        fmu.k -= 50
        again = [fmu.step(x + 0.5, F, h) for x, F in seq[:50]]
        assert again == later
        fmu.f.freeFMUstate(state)
    finally:
        fmu.close()


def test_fmu_runs_in_pcsims_own_system_wrapper(fmu_path):
    """The master's checked FMU class (orchestrator.fmi.system.SystemFMU) opens, initialises
    (the seed as an Integer) and steps the vehicle FMU: the same outputs as the model."""
    from orchestrator.fmi.system import SystemFMU

    params = {"track_seed": 7, "initial_speed_m_s": 80.0}
    f = SystemFMU.open("vehicle", fmu_path, {**params, "position_m": 50.0})
    try:
        f.setup(0.0)
        sim = interface.make_sim(params, model, track)
        sim.initialize(50.0)
        vin = [f.value_reference("position_m"), f.value_reference("roof_force_N")]
        vout = [f.value_reference(n) for n in interface.OUTPUTS]
        for k in range(300):
            f.set_real(vin, [50.0 + 0.08 * k, 120.0])
            f.do_step(k * 1e-3, 1e-3)
            sim.step(50.0 + 0.08 * k, 120.0, 1e-3)
            assert tuple(f.get_real(vout)) == sim.roof()
    finally:
        f.close()


def test_fmu_on_a_flat_track_gives_zero_exactly(fmu_path):
    fmu = Fmu(fmu_path, {"track_spectrum": 0, "initial_speed_m_s": 80.0})
    try:
        out = [fmu.step(0.08 * k, 0.0, 1e-3) for k in range(200)]
        assert all(o == (0.0, 0.0, 0.0, 0.0) for o in out)
    finally:
        fmu.close()


def test_fmu_reads_a_profile_file_and_refuses_to_run_off_it(fmu_path, tmp_path):
    g = track.generate(seed=2, length_m=512.0)
    f = track.write_profile(g, tmp_path / "measured.txt")
    params = {"track_file": str(f), "initial_speed_m_s": 50.0}
    sim = interface.make_sim(params, model, track)
    sim.initialize(40.0)
    fmu = Fmu(fmu_path, {**params, "position_m": 40.0})
    try:
        for k in range(100):
            out = fmu.step(40.0 + 0.05 * k, 0.0, 1e-3)
            sim.step(40.0 + 0.05 * k, 0.0, 1e-3)
            assert out == sim.roof()
        with pytest.raises(FMICallException):
            fmu.step(600.0, 0.0, 1e-3)
    finally:
        fmu.close()


def test_build_fmu_kind_vehicle_through_the_cli(capsys, tmp_path):
    import json

    from orchestrator.cli.app import main

    rc = main(["build-fmu", "--kind", "vehicle", "--out", str(tmp_path), "--json"])
    r = json.loads(capsys.readouterr().out)
    assert rc == 0 and r["validation_problems"] == [] and r["fmu"].endswith("Vehicle.fmu")
    assert build.is_up_to_date(tmp_path / "Vehicle.fmu")
    rc = main(["build-fmu", "--kind", "vehicle", "--fmi", "3", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 2 and "FMI 2.0 only" in err and "Traceback" not in err
