"""How much damping a dissipative integrator (HHT-alpha, as SAMCEF and other FE codes offer)
would add in the band that the contact-force statistics see.

The paper (Jung et al. 2012) ran SAMCEF and does not state its integrator or time step; pcsim
uses Newmark's average acceleration, which adds no damping. This script computes the
algorithmic damping ratio of HHT-alpha on an undamped oscillator, from the eigenvalues of
its amplification matrix: xi = -ln|lambda| / arg(lambda). The spectral radius at infinite
frequency is printed beside the closed form (1 + alpha) / (1 - alpha) as a check.

    python studies/integrator_damping.py
"""

from __future__ import annotations

import numpy as np


def amplification(alpha: float, omega_dt: float) -> np.ndarray:
    """HHT-alpha (gamma = 1/2 - alpha, beta = (1 - alpha)^2 / 4) on u'' + w^2 u = 0, w = 1,
    state (u, v, a) -> next state."""
    g, b, h = 0.5 - alpha, (1 - alpha) ** 2 / 4, omega_dt
    A = np.empty((3, 3))
    for j in range(3):
        u0, v0, a0 = np.eye(3)[j]
        # a1 + (1 + alpha) u1 - alpha u0 = 0, with the Newmark u1, v1
        a1 = (-(1 + alpha) * (u0 + h * v0 + h * h * (0.5 - b) * a0) + alpha * u0) / \
            (1 + (1 + alpha) * b * h * h)
        A[:, j] = (u0 + h * v0 + h * h * ((0.5 - b) * a0 + b * a1),
                   v0 + h * ((1 - g) * a0 + g * a1), a1)
    return A


def damping_ratio(alpha: float, omega_dt: float) -> float:
    lam = np.linalg.eigvals(amplification(alpha, omega_dt))
    lam = lam[np.argmax(np.abs(lam.imag))]  # the oscillating pair
    return float(-np.log(abs(lam)) / abs(np.angle(lam)))


def main() -> None:
    freqs = (2.0, 5.0, 10.0, 20.0, 100.0)
    print("HHT-alpha algorithmic damping ratio, per cent")
    print(f"{'alpha':>6} {'dt s':>6} {'rho_inf':>8} {'(1+a)/(1-a)':>11} "
          + " ".join(f"{f:>7g}Hz" for f in freqs))
    for alpha in (-0.05, -0.1, -0.3):
        rho = max(abs(np.linalg.eigvals(amplification(alpha, 1e6))))
        for dt in (1e-3, 5e-3, 1e-2):
            xi = [100 * damping_ratio(alpha, 2 * np.pi * f * dt) for f in freqs]
            print(f"{alpha:6.2f} {dt:6.3f} {rho:8.4f} {(1 + alpha) / (1 - alpha):11.4f} "
                  + " ".join(f"{x:9.4f}" for x in xi))


if __name__ == "__main__":
    main()
