"""Element matrices of a planar Euler-Bernoulli beam carrying a constant axial tension.

DOFs of an element of length L: ``[w1, theta1, w2, theta2]`` (vertical displacement, upward,
and rotation). Cubic Hermite shape functions throughout, so the tension (geometric) stiffness
and the consistent mass are the exact integrals of those shapes.
"""

from __future__ import annotations

import numpy as np


def bending_stiffness(EI: float, L: float) -> np.ndarray:
    """EI * int(N'' N''^T) dx."""
    return EI / L**3 * np.array([
        [12.0, 6 * L, -12.0, 6 * L],
        [6 * L, 4 * L * L, -6 * L, 2 * L * L],
        [-12.0, -6 * L, 12.0, -6 * L],
        [6 * L, 2 * L * L, -6 * L, 4 * L * L],
    ])


def tension_stiffness(T: float, L: float) -> np.ndarray:
    """T * int(N' N'^T) dx: the stiffness a tension T gives a transversely deflected wire."""
    return T / (30.0 * L) * np.array([
        [36.0, 3 * L, -36.0, 3 * L],
        [3 * L, 4 * L * L, -3 * L, -L * L],
        [-36.0, -3 * L, 36.0, -3 * L],
        [3 * L, -L * L, -3 * L, 4 * L * L],
    ])


def consistent_mass(rho: float, L: float) -> np.ndarray:
    """rho * int(N N^T) dx, rho in kg/m."""
    return rho * L / 420.0 * np.array([
        [156.0, 22 * L, 54.0, -13 * L],
        [22 * L, 4 * L * L, 13 * L, -3 * L * L],
        [54.0, 13 * L, 156.0, -22 * L],
        [-13 * L, -3 * L * L, -22 * L, 4 * L * L],
    ])


def uniform_load(q: float, L: float) -> np.ndarray:
    """Consistent nodal loads of a uniform load q (N/m, upward positive)."""
    return q * np.array([L / 2, L * L / 12, L / 2, -L * L / 12])


def hermite_row(xi: np.ndarray | float, L: float) -> np.ndarray:
    """Shape-function values at local coordinate xi in [0, 1]: w(xi) = row @ [w1,t1,w2,t2]."""
    xi = np.asarray(xi, dtype=float)
    return np.stack([
        1 - 3 * xi**2 + 2 * xi**3,
        L * (xi - 2 * xi**2 + xi**3),
        3 * xi**2 - 2 * xi**3,
        L * (-(xi**2) + xi**3),
    ], axis=-1)


def hermite_row_dx(xi: np.ndarray | float, L: float) -> np.ndarray:
    """Derivative d/dx of the shape functions (slope of the wire)."""
    xi = np.asarray(xi, dtype=float)
    return np.stack([
        (-6 * xi + 6 * xi**2) / L,
        1 - 4 * xi + 3 * xi**2,
        (6 * xi - 6 * xi**2) / L,
        -2 * xi + 3 * xi**2,
    ], axis=-1)
