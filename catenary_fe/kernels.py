"""Compiled per-step kernels of the stepper (numba): the right-hand side and the banded
solve in one call (a vectorised pass, then the two sweeps), and the Newmark update in one
pass.

Why not LAPACK's ``dpbtrs``: at kd = 5 it spends most of its time in loop overhead and in
the dependency chain of the substitution (each unknown waits for the previous one through a
multiply, a subtract and a divide): about 16 ns a row and sweep here. Here the factor ``A0 = U^T U`` is stored as
``U = D V`` (D its diagonal, V unit upper triangular), row by row:

- forward, ``V^T z = b`` with ``z = D y``: ``z_i = b_i - sum_k V[i-k, i] z_{i-k}``;
- backward, ``V x = D^-2 z``: ``x_i = z_i / d_i^2 - sum_k V[i, i+k] x_{i+k}``.

The chain from one unknown to the next is then one fused multiply-add (the other four
terms are summed off the chain, the last five unknowns held in registers). One table,
``V[i, i+k]`` row by row, serves both sweeps (the forward one reads column i of V from the
five rows just before), so with ``1/d^2`` the solve streams 48 bytes a row twice: what
reading the factor twice, the floor of any substitution, costs. The right-hand side
``f + M r (+ Kb q)`` is a separate pass over M's diagonals, which vectorises (forming it
inside the forward sweep was measured slower: see :func:`_rhs_solve`).

Results agree with ``dpbtrs`` to round-off: both are backward stable, so they differ by
a few units of ``eps * cond(A0)`` relative to ``max |x|`` (tests/test_kernels.py).

``cache=True`` keeps the compiled code in ``__pycache__``; the first use on a machine
compiles it (:func:`compile_seconds` reports how long that took in this process).
"""

from __future__ import annotations

import time

import numpy as np

try:
    import numba as _nb
except ImportError:  # pragma: no cover - numba is a dependency (pyproject.toml)
    _nb = None

KD = 5  # half-bandwidth of the catenary's matrices (catenary_fe.model.HALF_BANDWIDTH)
# FMA contraction only: no reassociation, so each sum is done in the order written
_FLAGS = {"contract"}

__all__ = [
    "BandedSolver",
    "available",
    "band_diagonals",
    "compile_seconds",
    "newmark_update",
    "upper_band_rows",
]


def available() -> bool:
    """Whether the compiled kernels can be used (numba importable)."""
    return _nb is not None


def upper_band_rows(ab: np.ndarray) -> np.ndarray:
    """LAPACK upper band storage ``ab[kd + i - j, j] = A[i, j]`` (kd+1 x n) to row storage
    ``P[i, k] = A[i, i+k]`` (n x kd+1, zero beyond the last row)."""
    kd1, n = ab.shape
    P = np.zeros((n, kd1))
    for k in range(kd1):
        P[: n - k, k] = ab[kd1 - 1 - k, k:]
    return P


def _jit(fn=None, **kw):
    if fn is None:
        return lambda f: _jit(f, **kw)
    return _nb.njit(cache=True, fastmath=_FLAGS, boundscheck=False, **kw)(fn) if _nb else fn


@_jit
def _rhs(f, D, r, b):
    """b = f + A r (b may be f) for a symmetric band matrix A held by its diagonals ``D[k, i] =
    A[i, i+k]`` (k = 0..5). The interior runs on shifted views, so no index is negative
    and the loop vectorises; the first and last KD rows are done term by term."""
    n = f.shape[0]
    m = n - 2 * KD
    if m > 0:
        d0, d1, d2, d3, d4, d5 = D[0, 5:], D[1, 5:], D[2, 5:], D[3, 5:], D[4, 5:], D[5, 5:]
        e1, e2, e3, e4, e5 = D[1, 4:], D[2, 3:], D[3, 2:], D[4, 1:], D[5, 0:]
        r0, rp1, rp2, rp3, rp4, rp5 = r[5:], r[6:], r[7:], r[8:], r[9:], r[10:]
        rm1, rm2, rm3, rm4, rm5 = r[4:], r[3:], r[2:], r[1:], r[0:]
        f0, b0 = f[5:], b[5:]
        for j in range(m):
            b0[j] = (f0[j] + d0[j] * r0[j]
                     + (d1[j] * rp1[j] + d2[j] * rp2[j] + d3[j] * rp3[j] + d4[j] * rp4[j]
                        + d5[j] * rp5[j])
                     + (e1[j] * rm1[j] + e2[j] * rm2[j] + e3[j] * rm3[j] + e4[j] * rm4[j]
                        + e5[j] * rm5[j]))
    for i in range(min(KD, n)):
        b[i] = _edge_row(i, f, D, r)
    for i in range(max(KD, n - KD), n):
        b[i] = _edge_row(i, f, D, r)


@_jit
def _edge_row(i, f, D, r):
    """Row i of f + A r term by term (the rows whose band leaves the matrix)."""
    n = f.shape[0]
    s = f[i] + D[0, i] * r[i]
    for k in range(1, KD + 1):
        if i + k < n:
            s += D[k, i] * r[i + k]
        if i - k >= 0:
            s += D[k, i - k] * r[i - k]
    return s


@_jit
def _rhs_solve(f, D, r, rd2, Lb, x):
    """x = A0^-1 (f + A r): the right-hand side pass, then both sweeps in place, in one
    call. (Forming each row of the right-hand side inside the forward sweep instead was
    measured slower, 47 against 40 us at 8 004 DOF: the sweep's row then has 16 scalar
    multiply-adds to issue, more than the chain's latency hides, where the separate pass
    vectorises.)"""
    _rhs(f, D, r, x)
    _forward(x, Lb, x)
    _backward(x, rd2, Lb, x)


@_jit
def _forward(b, Lb, z):
    """z = V^-T b; in place allowed (z may be b). Row i needs column i of V above the
    diagonal, ``V[i-k, i] = Lb[i-k, k-1]``: rows just read, so the backward table serves
    both sweeps. The last five unknowns are kept in registers, so the chain from one to
    the next is one multiply-add, not a store and a reload as well."""
    n = b.shape[0]
    z1 = z2 = z3 = z4 = z5 = 0.0
    for i in range(min(KD, n)):  # the band starts inside the matrix
        s = b[i]
        for k in range(i, 0, -1):
            s -= Lb[i - k, k - 1] * z[i - k]
        z[i] = s
        z5, z4, z3, z2, z1 = z4, z3, z2, z1, s
    if n > KD:
        L0, L1, L2, L3, L4 = Lb[4:, 0], Lb[3:, 1], Lb[2:, 2], Lb[1:, 3], Lb[:, 4]
        b0, z0 = b[KD:], z[KD:]
        for j in range(n - KD):  # row i = j + 5: no index below zero, no wraparound test
            t = L4[j] * z5 + L3[j] * z4 + L2[j] * z3 + L1[j] * z2
            zi = (b0[j] - t) - L0[j] * z1
            z0[j] = zi
            z5, z4, z3, z2, z1 = z4, z3, z2, z1, zi


@_jit
def _backward(z, rd2, Lb, x):
    """x = V^-1 (D^-2 z); in place allowed (x may be z)."""
    n = z.shape[0]
    x1 = x2 = x3 = x4 = x5 = 0.0
    for i in range(n - 1, -1, -1):
        t = Lb[i, 4] * x5 + Lb[i, 3] * x4 + Lb[i, 2] * x3 + Lb[i, 1] * x2
        xi = (z[i] * rd2[i] - t) - Lb[i, 0] * x1
        x[i] = xi
        x5, x4, x3, x2, x1 = x4, x3, x2, x1, xi


@_jit
def _newmark(u, q, r, c4, ca, use_ca):
    """q <- 4/dt u - q ;  r <- 4/dt q - r + ca u  (one pass; ca per DOF)."""
    n = u.shape[0]
    if use_ca:
        for i in range(n):
            qi = c4 * u[i] - q[i]
            q[i] = qi
            r[i] = (c4 * qi - r[i]) + ca[i] * u[i]
    else:
        for i in range(n):
            qi = c4 * u[i] - q[i]
            q[i] = qi
            r[i] = c4 * qi - r[i]


_COMPILE_S: float | None = None


def _compile() -> float:
    """Compile (or load from the cache) every kernel once; seconds it took."""
    global _COMPILE_S
    if _COMPILE_S is None:
        t = time.perf_counter()
        for n in (3, 2 * KD + 3):  # both paths of _rhs
            v = np.zeros(n)
            D = np.zeros((KD + 1, n))
            L = np.zeros((n, KD))
            _rhs(v, D, v, v.copy())
            _rhs_solve(v, D, v, v, L, v.copy())
            _forward(v, L, v.copy())
            _backward(v, v, L, v.copy())
            _newmark(v.copy(), v.copy(), v.copy(), 1.0, v, True)
        _COMPILE_S = time.perf_counter() - t
    return _COMPILE_S


def compile_seconds() -> float | None:
    """Time the first use of the kernels took in this process (compilation, or loading
    the cached machine code), or None if they have not been used yet."""
    return _COMPILE_S


def band_diagonals(ab: np.ndarray) -> np.ndarray:
    """LAPACK upper band storage ``ab[kd + i - j, j] = A[i, j]`` to diagonals
    ``D[k, i] = A[i, i+k]`` (zero beyond the matrix)."""
    return np.ascontiguousarray(upper_band_rows(ab).T)


class BandedSolver:
    """Solves with a banded Cholesky factor ``A0 = U^T U`` and forms the stepper's
    right-hand side ``f + M r (+ Kb q)``.

    Parameters
    ----------
    cb : LAPACK upper band storage of U (``scipy.linalg.cholesky_banded``), (kd+1) x n.
    M_band, Kb_band : LAPACK upper band storage of the symmetric mass matrix and of the
        stiffness-proportional damping matrix (or None), for :meth:`rhs`.
    """

    def __init__(self, cb: np.ndarray, M_band: np.ndarray | None = None,
                 Kb_band: np.ndarray | None = None):
        if cb.shape[0] != KD + 1:
            raise ValueError(f"the kernels are written for half-bandwidth {KD}")
        _compile()
        n = cb.shape[1]
        rd = 1.0 / cb[KD]
        self.rd2 = rd * rd
        U = upper_band_rows(cb)  # U[i, k] = U_{i, i+k}
        # backward table: V[i, i+k] = U_{i,i+k} / d_i, k = 1..5
        self.Lb = np.ascontiguousarray(U[:, 1:] * rd[:, None])
        self.n = n
        self.Dm = band_diagonals(M_band) if M_band is not None else None
        self.Dk = band_diagonals(Kb_band) if Kb_band is not None else None

    def solve(self, b: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """``A0^-1 b``; ``out`` may be ``b`` (in place); a new array when None."""
        x = np.empty(self.n) if out is None else out
        _forward(b, self.Lb, x)
        _backward(x, self.rd2, self.Lb, x)
        return x

    def solve_window(self, d0: int, b: np.ndarray) -> np.ndarray:
        """In place, ``b <- A_w^-1 b`` on the window ``d0 : d0 + len(b)`` with the slice of
        the factor (the principal block of U), as ``dpbtrs(cb[:, d0:d1], b)`` does: exact
        in the forward sweep for a load that is zero before the window, truncated beyond
        it in the backward sweep."""
        d1 = d0 + len(b)
        Lw, rw = self.Lb[d0:d1], self.rd2[d0:d1]
        _forward(b, Lw, b)
        _backward(b, rw, Lw, b)
        return b

    def rhs_solve(self, f: np.ndarray, r: np.ndarray, q: np.ndarray, out: np.ndarray
                  ) -> np.ndarray:
        """``out = A0^-1 (f + M r (+ Kb q))`` (with Kb, ``f + Kb q`` is formed first, in
        ``out``)."""
        if self.Dk is not None:
            _rhs(f, self.Dk, q, out)
            f = out  # _rhs's row i reads f[i] before it writes out[i]
        _rhs_solve(f, self.Dm, r, self.rd2, self.Lb, out)
        return out

    def rhs(self, f: np.ndarray, r: np.ndarray, q: np.ndarray, out: np.ndarray) -> None:
        """``out = f + M r (+ Kb q)``, summed as :meth:`rhs_solve` sums it."""
        if self.Dk is not None:
            _rhs(f, self.Dk, q, out)
            f = out
        _rhs(f, self.Dm, r, out)


def newmark_update(u: np.ndarray, q: np.ndarray, r: np.ndarray, c4: float,
                   ca: np.ndarray | None) -> None:
    """In place: ``q = c4 u - q``, ``r = c4 q - r + ca u`` (the stepper's recurrences,
    ``ca`` per DOF or None for no mass-proportional damping)."""
    if ca is None:
        _newmark(u, q, r, c4, u, False)
    else:
        _newmark(u, q, r, c4, ca, True)
