"""Simulated following-performance test (docs/references/paper.md, section 4.4, Figs. 14-15).

An actuator above the head moves with a prescribed displacement ``u(t)`` (m, upward) and
pushes on the head through a contact spring ``k_s`` (50 kN/m). The FMU itself is driven
through fmpy, one communication step ``h`` at a time.

Contact force (N, compressive positive, the FMU's input)::

    F_c = F_pre + k_s * (y1 - u)

When the head rises relative to the actuator the spring is squeezed harder. The preload
``F_pre`` equals the static force on m3 (175 N in the paper's test): with k3 = 0 the
pantograph has a rigid-body mode, so at rest the contact force must balance the static force
exactly, and ``u = y1 = 0`` is then the equilibrium. The force stays compressive as long as
``|y1 - u| < F_pre / k_s = 3.5 mm``; the spring is modelled as bilateral (linear) so the
receptance estimate sees a linear system, and each result reports its minimum force so a
(physical) loss of contact would show.

Coupling: the force of step k is computed from the head position at the start of the step
and held over it (sequential, explicit). The FMU is exact for that held force; the coupling
adds a delay of about h/2, which the receptance estimate does not see because it uses the
force actually applied and the displacement actually produced.

Receptance estimate: ``R = S_FY / S_FF`` (cross / auto spectral density, Welch), with
``F = -F_c`` the UPWARD force on the head, so that it estimates the paper's Eq. 27 ``R_1``.
Using ``F_c`` itself would give ``-R_1``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import signal

from .fmi_driver import FmuPantograph
from .model import PantographParams

CONTACT_STIFFNESS_N_M = 50_000.0  # paper section 4.4: the test's contact spring
STATIC_FORCE_N = 175.0  # paper section 4.4: static force on m3 in the test


@dataclass(frozen=True)
class BenchCase:
    """One sinusoidal case of the following-performance test."""

    freq_hz: float
    amplitude_m: float

    @property
    def name(self) -> str:
        return f"{self.freq_hz:g} Hz / {self.amplitude_m * 1e3:g} mm"


# docs/references/paper.md, section 4.4 (Fig. 15): the four cases of the test.
PAPER_CASES = (BenchCase(0.5, 0.040), BenchCase(6.5, 0.002), BenchCase(9.5, 0.0005),
              BenchCase(10.0, 0.0009))


@dataclass(frozen=True)
class BenchRun:
    """Time histories of one bench run (SI)."""

    t_s: np.ndarray
    actuator_m: np.ndarray
    head_m: np.ndarray
    contact_force_N: np.ndarray  # compressive positive, the force held over each step


def _fmu_parameters(p: PantographParams) -> dict[str, float]:
    d = p.as_dict()
    d["head_initial_position"] = 0.0
    return d


def drive(fmu_path: Path, p: PantographParams, actuator_m: np.ndarray, h: float,
          contact_stiffness: float = CONTACT_STIFFNESS_N_M) -> BenchRun:
    """Drive the FMU with an actuator displacement history through the contact spring.

    Parameters
    ----------
    fmu_path : Path
        A pantograph FMU with ``contact_force`` in and ``head_displacement`` out.
    p : PantographParams
        Its parameters; ``p.static_force`` is also the spring's preload (N).
    actuator_m : ndarray
        ``u`` at ``t_k = k*h`` (m, upward).
    h : float
        Communication step (s).
    contact_stiffness : float
        ``k_s`` (N/m).
    """
    n = len(actuator_m)
    y = np.empty(n)
    F = np.empty(n)
    F_pre = p.static_force
    with FmuPantograph(fmu_path, _fmu_parameters(p), outputs=("head_displacement",),
                       instance_name="bench") as fmu:
        y1 = fmu.outputs()[0]
        for k in range(n):
            y[k] = y1
            F[k] = F_pre + contact_stiffness * (y1 - actuator_m[k])
            (y1,) = fmu.step((F[k],), h)
    return BenchRun(t_s=np.arange(n) * h, actuator_m=np.asarray(actuator_m, float), head_m=y,
                    contact_force_N=F)


@dataclass(frozen=True)
class SineResult:
    case: BenchCase
    head_amplitude_m: float
    head_phase_deg: float  # relative to the actuator
    force_amplitude_N: float
    force_min_N: float
    force_max_N: float


def _sine_fit(t: np.ndarray, x: np.ndarray, f: float) -> complex:
    """Complex amplitude of the ``f`` (Hz) component of ``x`` by least squares."""
    w = 2 * np.pi * f
    A = np.column_stack([np.cos(w * t), np.sin(w * t), np.ones_like(t)])
    a, b, _ = np.linalg.lstsq(A, x, rcond=None)[0]
    return complex(a, -b)  # x ~ Re(X e^{jwt})


def run_sine(fmu_path: Path, p: PantographParams, case: BenchCase, h: float = 1e-3,
             settle_s: float = 10.0, record_periods: int = 5) -> tuple[SineResult, BenchRun]:
    """One sinusoidal case: ``u = A sin(2 pi f t)``, analysed after ``settle_s`` (s)."""
    T = 1.0 / case.freq_hz
    n = int(round((settle_s + record_periods * T) / h))
    t = np.arange(n) * h
    u = case.amplitude_m * np.sin(2 * np.pi * case.freq_hz * t)
    run = drive(fmu_path, p, u, h)
    sel = t >= t[-1] - record_periods * T
    U = _sine_fit(t[sel], u[sel], case.freq_hz)
    Y = _sine_fit(t[sel], run.head_m[sel], case.freq_hz)
    Fa = _sine_fit(t[sel], run.contact_force_N[sel], case.freq_hz)
    res = SineResult(case=case, head_amplitude_m=abs(Y),
                     head_phase_deg=float(np.degrees(np.angle(Y / U))),
                     force_amplitude_N=abs(Fa),
                     force_min_N=float(run.contact_force_N[sel].min()),
                     force_max_N=float(run.contact_force_N[sel].max()))
    return res, run


def multisine_actuator(period_s: float, n_periods: int, h: float, rms_m: float = 1e-4,
                       f_min_hz: float = 0.2, f_max_hz: float = 20.0,
                       seed: int = 1) -> np.ndarray:
    """Periodic random (multisine) actuator displacement (m).

    Equal-amplitude cosines on every frequency bin ``k/period_s`` in ``[f_min_hz, f_max_hz]``
    with random phases, scaled to ``rms_m``. Periodic on purpose: once the transient has
    died, force and displacement are periodic too, so a Welch estimate with one period per
    segment and a rectangular window has no leakage and the estimate is exact at the bins
    (a plain random excitation of a lightly damped system leaves a leakage bias of a few per
    cent near the peaks that only shrinks as 1/segment length). ``period_s / h`` must be a
    whole number.
    """
    n_per = int(round(period_s / h))
    if abs(n_per * h - period_s) > 1e-9 * period_s:
        raise ValueError(f"period_s = {period_s} s is not a whole number of steps of {h} s")
    rng = np.random.default_rng(seed)
    k = np.arange(int(np.ceil(f_min_hz * period_s)), int(f_max_hz * period_s) + 1)
    spec = np.zeros(n_per // 2 + 1, complex)
    spec[k] = np.exp(2j * np.pi * rng.random(len(k)))
    one = np.fft.irfft(spec, n_per)
    one *= rms_m / np.std(one)
    return np.tile(one, n_periods)


@dataclass(frozen=True)
class ReceptanceEstimate:
    f_hz: np.ndarray
    R_m_N: np.ndarray  # complex, estimate of Eq. 27's R_1
    coherence: np.ndarray
    force_min_N: float
    force_max_N: float


def estimate_receptance(run: BenchRun, h: float, segment_s: float,
                        discard_s: float, window: str = "boxcar") -> ReceptanceEstimate:
    """``R = S_FY / S_FF`` with ``F = -F_c`` (upward on the head), Welch, no overlap, after
    dropping the first ``discard_s`` (s) of transient."""
    k0 = int(round(discard_s / h))
    F_up = -run.contact_force_N[k0:]
    y = run.head_m[k0:]
    nper = int(round(segment_s / h))
    kw = dict(fs=1 / h, nperseg=nper, noverlap=0, window=window, detrend="constant")
    f, Sff = signal.welch(F_up, **kw)
    _, Sfy = signal.csd(F_up, y, **kw)
    _, coh = signal.coherence(F_up, y, **kw)
    with np.errstate(divide="ignore", invalid="ignore"):
        R = Sfy / Sff
    return ReceptanceEstimate(f_hz=f, R_m_N=R, coherence=coh,
                              force_min_N=float(run.contact_force_N[k0:].min()),
                              force_max_N=float(run.contact_force_N[k0:].max()))


def run_broadband(fmu_path: Path, p: PantographParams, period_s: float = 16.384,
                  n_periods: int = 6, settle_periods: int = 1, h: float = 1e-3,
                  rms_m: float = 1e-4, f_max_hz: float = 20.0,
                  seed: int = 1) -> ReceptanceEstimate:
    """Broadband (multisine) bench run through the FMU and its receptance estimate.

    The first ``settle_periods`` periods are dropped: the slowest free decay (head modes,
    damping ratio ~5 %) has a time constant under 1 s, so one 16 s period leaves ~1e-7 of
    the start-up transient.
    """
    u = multisine_actuator(period_s, n_periods + settle_periods, h, rms_m=rms_m,
                           f_max_hz=f_max_hz, seed=seed)
    run = drive(fmu_path, p, u, h)
    return estimate_receptance(run, h, segment_s=period_s, discard_s=settle_periods * period_s)


def zoh_delay(f_hz, h: float) -> np.ndarray:
    """``exp(-j w h/2)``: the half-step delay a force held over each step adds between the
    force samples and the displacement samples (the analytic R times this is what the
    sampled bench should see)."""
    return np.exp(-1j * np.pi * np.asarray(f_hz) * h)
