"""Compiled per-step kernels of the stepper (numba): the right-hand side and the banded
solve in one call (a vectorised pass, then the two sweeps), the Newmark update in one
pass, and the contacts' part of the step (:func:`contacts_step`: window solves, contact
terms, the active set on the small Woodbury system, the state update and the Newmark pass)
in one call.

Why not LAPACK's ``dpbtrs``: at kd = 5 it spends most of its time in loop overhead and in the
dependency chain of the substitution (each unknown waits for the previous one through a multiply, a
subtract and a divide): about 16 ns a row and sweep here. Here the factor ``A0 = U^T U`` is stored
as ``U = D V`` (D its diagonal, V unit upper triangular), row by row:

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

A line with extra wires over some node ranges (an overlap, stitch wires) has a variable
band: the sweeps and the right-hand side run by segments of rows, each at the width its
rows need, read off the factor's exact zeros (section "variable band" below), so the
overlap's half-bandwidth 9 is paid only on the overlap's rows.

``cache=True`` keeps the compiled code in ``__pycache__``; the first use on a machine
compiles it (:func:`compile_seconds` reports how long that took in this process). Only
what a line needs is compiled: the width-5 kernels for a line on the main wires alone, the
segment dispatch on the first line with extra wires (section "kernels a solver needs").
"""

from __future__ import annotations

import functools
import time

import numpy as np

try:
    import numba as _nb
except ImportError:  # pragma: no cover - numba is a dependency (pyproject.toml)
    _nb = None

KD = 5  # half-bandwidth of the paper's line (catenary_fe.model.HALF_BANDWIDTH): the
# unrolled kernels below; one extra wire (catenary_fe/dofmap.py) widens it to 7, two to 9,
# unrolled too (_forward7, _forward9, ...); any other width runs the general loops
# (_forward_g, ...); a segment table chooses per run of rows (band_segments)
# FMA contraction only: no reassociation, so each sum is done in the order written
_FLAGS = {"contract"}

__all__ = [
    "BandedSolver",
    "DropperData",
    "active_set",
    "available",
    "band_diagonals",
    "compile_seconds",
    "contact_arrays",
    "contacts_step",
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
def _rhs5(f, D, r, b):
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
def _forward5(b, Lb, z):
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
def _backward5(z, rd2, Lb, x):
    """x = V^-1 (D^-2 z); in place allowed (x may be z)."""
    n = z.shape[0]
    x1 = x2 = x3 = x4 = x5 = 0.0
    for i in range(n - 1, -1, -1):
        t = Lb[i, 4] * x5 + Lb[i, 3] * x4 + Lb[i, 2] * x3 + Lb[i, 1] * x2
        xi = (z[i] * rd2[i] - t) - Lb[i, 0] * x1
        x[i] = xi
        x5, x4, x3, x2, x1 = x4, x3, x2, x1, xi


@_jit
def _rhs_g(f, D, r, b):
    """:func:`_rhs5` for any half-bandwidth ``kd = D.shape[0] - 1``: the interior rows
    without bounds tests, the first and last kd rows with them."""
    n = f.shape[0]
    kd = D.shape[0] - 1
    for i in range(kd, n - kd):
        s = f[i] + D[0, i] * r[i]
        for k in range(1, kd + 1):
            s += D[k, i] * r[i + k] + D[k, i - k] * r[i - k]
        b[i] = s
    for i in range(min(kd, n)):
        b[i] = _edge_row_g(i, f, D, r, kd)
    for i in range(max(kd, n - kd), n):
        b[i] = _edge_row_g(i, f, D, r, kd)


@_jit
def _rhs7(f, D, r, b):
    """:func:`_rhs5` at half-bandwidth 7 (shifted views: the interior vectorises)."""
    n = f.shape[0]
    m = n - 14
    if m > 0:
        d0, d1, d2, d3 = D[0, 7:], D[1, 7:], D[2, 7:], D[3, 7:]
        d4, d5, d6, d7 = D[4, 7:], D[5, 7:], D[6, 7:], D[7, 7:]
        e1, e2, e3, e4 = D[1, 6:], D[2, 5:], D[3, 4:], D[4, 3:]
        e5, e6, e7 = D[5, 2:], D[6, 1:], D[7, 0:]
        r0, rp1, rp2, rp3, rp4 = r[7:], r[8:], r[9:], r[10:], r[11:]
        rp5, rp6, rp7 = r[12:], r[13:], r[14:]
        rm1, rm2, rm3, rm4, rm5, rm6, rm7 = r[6:], r[5:], r[4:], r[3:], r[2:], r[1:], r[0:]
        f0, b0 = f[7:], b[7:]
        for j in range(m):
            b0[j] = (f0[j] + d0[j] * r0[j]
                     + (d1[j] * rp1[j] + d2[j] * rp2[j] + d3[j] * rp3[j] + d4[j] * rp4[j]
                        + d5[j] * rp5[j] + d6[j] * rp6[j] + d7[j] * rp7[j])
                     + (e1[j] * rm1[j] + e2[j] * rm2[j] + e3[j] * rm3[j] + e4[j] * rm4[j]
                        + e5[j] * rm5[j] + e6[j] * rm6[j] + e7[j] * rm7[j]))
    for i in range(min(7, n)):
        b[i] = _edge_row_g(i, f, D, r, 7)
    for i in range(max(7, n - 7), n):
        b[i] = _edge_row_g(i, f, D, r, 7)


@_jit
def _rhs9(f, D, r, b):
    """:func:`_rhs5` at half-bandwidth 9 (two extra wires: the second section's messenger
    and contact wire in an overlap, catenary_fe/overlap.py)."""
    n = f.shape[0]
    m = n - 18
    if m > 0:
        d0, d1, d2, d3, d4 = D[0, 9:], D[1, 9:], D[2, 9:], D[3, 9:], D[4, 9:]
        d5, d6, d7, d8, d9 = D[5, 9:], D[6, 9:], D[7, 9:], D[8, 9:], D[9, 9:]
        e1, e2, e3, e4, e5 = D[1, 8:], D[2, 7:], D[3, 6:], D[4, 5:], D[5, 4:]
        e6, e7, e8, e9 = D[6, 3:], D[7, 2:], D[8, 1:], D[9, 0:]
        r0, rp1, rp2, rp3, rp4 = r[9:], r[10:], r[11:], r[12:], r[13:]
        rp5, rp6, rp7, rp8, rp9 = r[14:], r[15:], r[16:], r[17:], r[18:]
        rm1, rm2, rm3, rm4, rm5 = r[8:], r[7:], r[6:], r[5:], r[4:]
        rm6, rm7, rm8, rm9 = r[3:], r[2:], r[1:], r[0:]
        f0, b0 = f[9:], b[9:]
        for j in range(m):
            b0[j] = (f0[j] + d0[j] * r0[j]
                     + (d1[j] * rp1[j] + d2[j] * rp2[j] + d3[j] * rp3[j] + d4[j] * rp4[j]
                        + d5[j] * rp5[j] + d6[j] * rp6[j] + d7[j] * rp7[j] + d8[j] * rp8[j]
                        + d9[j] * rp9[j])
                     + (e1[j] * rm1[j] + e2[j] * rm2[j] + e3[j] * rm3[j] + e4[j] * rm4[j]
                        + e5[j] * rm5[j] + e6[j] * rm6[j] + e7[j] * rm7[j] + e8[j] * rm8[j]
                        + e9[j] * rm9[j]))
    for i in range(min(9, n)):
        b[i] = _edge_row_g(i, f, D, r, 9)
    for i in range(max(9, n - 9), n):
        b[i] = _edge_row_g(i, f, D, r, 9)


@_jit
def _forward9(b, Lb, z):
    """:func:`_forward5` at half-bandwidth 9, the last nine unknowns in registers."""
    n = b.shape[0]
    z1 = z2 = z3 = z4 = z5 = z6 = z7 = z8 = z9 = 0.0
    for i in range(min(9, n)):
        s = b[i]
        for k in range(i, 0, -1):
            s -= Lb[i - k, k - 1] * z[i - k]
        z[i] = s
        z9, z8, z7, z6, z5, z4, z3, z2, z1 = z8, z7, z6, z5, z4, z3, z2, z1, s
    if n > 9:
        L0, L1, L2, L3, L4 = Lb[8:, 0], Lb[7:, 1], Lb[6:, 2], Lb[5:, 3], Lb[4:, 4]
        L5, L6, L7, L8 = Lb[3:, 5], Lb[2:, 6], Lb[1:, 7], Lb[:, 8]
        b0, z0 = b[9:], z[9:]
        for j in range(n - 9):
            t = ((L8[j] * z9 + L7[j] * z8 + L6[j] * z7) + (L5[j] * z6 + L4[j] * z5
                                                          + L3[j] * z4)
                 + (L2[j] * z3 + L1[j] * z2))
            zi = (b0[j] - t) - L0[j] * z1
            z0[j] = zi
            z9, z8, z7, z6, z5, z4, z3, z2, z1 = z8, z7, z6, z5, z4, z3, z2, z1, zi


@_jit
def _backward9(z, rd2, Lb, x):
    """:func:`_backward5` at half-bandwidth 9."""
    n = z.shape[0]
    x1 = x2 = x3 = x4 = x5 = x6 = x7 = x8 = x9 = 0.0
    for i in range(n - 1, -1, -1):
        t = ((Lb[i, 8] * x9 + Lb[i, 7] * x8 + Lb[i, 6] * x7)
             + (Lb[i, 5] * x6 + Lb[i, 4] * x5 + Lb[i, 3] * x4)
             + (Lb[i, 2] * x3 + Lb[i, 1] * x2))
        xi = (z[i] * rd2[i] - t) - Lb[i, 0] * x1
        x[i] = xi
        x9, x8, x7, x6, x5, x4, x3, x2, x1 = x8, x7, x6, x5, x4, x3, x2, x1, xi


@_jit
def _edge_row_g(i, f, D, r, kd):
    """Row i of f + A r term by term, half-bandwidth kd."""
    n = f.shape[0]
    s = f[i] + D[0, i] * r[i]
    for k in range(1, kd + 1):
        if i + k < n:
            s += D[k, i] * r[i + k]
        if i - k >= 0:
            s += D[k, i - k] * r[i - k]
    return s


@_jit
def _forward7(b, Lb, z):
    """:func:`_forward5` at half-bandwidth 7 (one extra wire: a stitch wire, an auxiliary
    messenger), the last seven unknowns in registers."""
    n = b.shape[0]
    z1 = z2 = z3 = z4 = z5 = z6 = z7 = 0.0
    for i in range(min(7, n)):
        s = b[i]
        for k in range(i, 0, -1):
            s -= Lb[i - k, k - 1] * z[i - k]
        z[i] = s
        z7, z6, z5, z4, z3, z2, z1 = z6, z5, z4, z3, z2, z1, s
    if n > 7:
        L0, L1, L2, L3 = Lb[6:, 0], Lb[5:, 1], Lb[4:, 2], Lb[3:, 3]
        L4, L5, L6 = Lb[2:, 4], Lb[1:, 5], Lb[:, 6]
        b0, z0 = b[7:], z[7:]
        for j in range(n - 7):
            t = (L6[j] * z7 + L5[j] * z6 + L4[j] * z5) + (L3[j] * z4 + L2[j] * z3
                                                         + L1[j] * z2)
            zi = (b0[j] - t) - L0[j] * z1
            z0[j] = zi
            z7, z6, z5, z4, z3, z2, z1 = z6, z5, z4, z3, z2, z1, zi


@_jit
def _backward7(z, rd2, Lb, x):
    """:func:`_backward5` at half-bandwidth 7."""
    n = z.shape[0]
    x1 = x2 = x3 = x4 = x5 = x6 = x7 = 0.0
    for i in range(n - 1, -1, -1):
        t = (Lb[i, 6] * x7 + Lb[i, 5] * x6 + Lb[i, 4] * x5) + (Lb[i, 3] * x4 + Lb[i, 2] * x3
                                                             + Lb[i, 1] * x2)
        xi = (z[i] * rd2[i] - t) - Lb[i, 0] * x1
        x[i] = xi
        x7, x6, x5, x4, x3, x2, x1 = x6, x5, x4, x3, x2, x1, xi


@_jit
def _forward_g(b, Lb, z):
    """:func:`_forward5` for any half-bandwidth ``kd = Lb.shape[1]``."""
    n = b.shape[0]
    kd = Lb.shape[1]
    for i in range(n):
        s = b[i]
        for k in range(min(i, kd), 0, -1):
            s -= Lb[i - k, k - 1] * z[i - k]
        z[i] = s


@_jit
def _backward_g(z, rd2, Lb, x):
    """:func:`_backward5` for any half-bandwidth ``kd = Lb.shape[1]``."""
    n = z.shape[0]
    kd = Lb.shape[1]
    for i in range(n - 1, -1, -1):
        s = z[i] * rd2[i]
        for k in range(1, min(kd, n - 1 - i) + 1):
            s -= Lb[i, k - 1] * x[i + k]
        x[i] = s


@_jit
def _rhs(f, D, r, b):
    """b = f + A r (b may be f), A symmetric banded by its diagonals ``D[k, i] = A[i, i+k]``:
    unrolled at half-bandwidth 5, 7 and 9, :func:`_rhs_g` otherwise."""
    if D.shape[0] == KD + 1:
        _rhs5(f, D, r, b)
    elif D.shape[0] == 8:
        _rhs7(f, D, r, b)
    elif D.shape[0] == 10:
        _rhs9(f, D, r, b)
    else:
        _rhs_g(f, D, r, b)


@_jit
def _forward(b, Lb, z):
    """z = V^-T b (z may be b): unrolled at half-bandwidth 5, 7 and 9, else the loop."""
    if Lb.shape[1] == KD:
        _forward5(b, Lb, z)
    elif Lb.shape[1] == 7:
        _forward7(b, Lb, z)
    elif Lb.shape[1] == 9:
        _forward9(b, Lb, z)
    else:
        _forward_g(b, Lb, z)


@_jit
def _backward(z, rd2, Lb, x):
    """x = V^-1 (D^-2 z) (x may be z): unrolled at half-bandwidth 5, 7 and 9, else the
    loop."""
    if Lb.shape[1] == KD:
        _backward5(z, rd2, Lb, x)
    elif Lb.shape[1] == 7:
        _backward7(z, rd2, Lb, x)
    elif Lb.shape[1] == 9:
        _backward9(z, rd2, Lb, x)
    else:
        _backward_g(z, rd2, Lb, x)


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


# ---------------------------------------------------------------- variable band, by segments
# A line with extra wires over some node ranges (an overlap's second wires, stitch wires) has
# a variable profile: the rows there couple DOFs up to 9 apart, the rest only 5. The
# Cholesky factor fills only inside the envelope of its matrix, so outside those ranges the
# factor's diagonals beyond the narrow width are exact zeros, and so are the mass and
# damping matrices'. The sweeps and the right-hand side then run by segments of rows, each
# with the narrowest unrolled kernel its rows need (a segment table: ``starts[s] :
# starts[s+1]`` at width ``widths[s]``; :func:`band_segments`, computed once from the
# factor's and the matrices' zeros, never assumed). A table of one segment runs the
# whole-width kernels above, unchanged.

SEGMENT_WIDTHS = (5, 7, 9)  # the unrolled widths; any other runs the general loops
MIN_SEGMENT_ROWS = 32  # a shorter run of rows joins a wider neighbour (the zeros are exact)


def factor_row_widths(Lb: np.ndarray) -> np.ndarray:
    """Per row i, the band width the sweeps need there: the largest k with ``V[i, i+k]``
    (the backward sweep's row) or ``V[i-k, i]`` (the forward sweep's column) not exactly
    zero; ``Lb[i, k-1] = V[i, i+k]`` (:class:`BandedSolver`)."""
    n, kd = Lb.shape
    need = np.zeros(n, dtype=np.int64)
    nz = Lb != 0.0
    for k in range(1, kd + 1):
        col = nz[:, k - 1]
        need[col] = k  # rows' own entries, k increasing
        rows = np.flatnonzero(col[: max(n - k, 0)]) + k
        need[rows] = np.maximum(need[rows], k)
    return need


def diagonal_row_widths(D: np.ndarray) -> np.ndarray:
    """Per row i of a symmetric band matrix held by its diagonals ``D[k, i] = A[i, i+k]``:
    the largest k with ``A[i, i+k]`` or ``A[i, i-k]`` not exactly zero."""
    kd1, n = D.shape
    need = np.zeros(n, dtype=np.int64)
    for k in range(1, kd1):
        nz = D[k] != 0.0
        need[nz] = k
        rows = np.flatnonzero(nz[: max(n - k, 0)]) + k
        need[rows] = np.maximum(need[rows], k)
    return need


def band_segments(need: np.ndarray, kd: int, min_rows: int = MIN_SEGMENT_ROWS
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The segment table ``(starts, widths)`` for rows needing ``need[i]`` (at most ``kd``,
    the stored half-bandwidth): each row gets the narrowest of :data:`SEGMENT_WIDTHS` (up
    to ``kd``) that covers it, else ``kd`` (the general loops); runs of equal width are
    segments, and a run shorter than ``min_rows`` that is not wider than both neighbours
    joins them at the wider width (a wider kernel only adds exact zeros)."""
    need = np.asarray(need, dtype=np.int64)
    n = len(need)
    if n == 0:
        return np.array([0, 0], dtype=np.int64), np.array([kd], dtype=np.int64)
    if np.any(need > kd):
        raise ValueError(f"row widths up to {int(need.max())} beyond the stored {kd}")
    width = np.full(n, kd, dtype=np.int64)
    for w in sorted((w for w in SEGMENT_WIDTHS if w <= kd), reverse=True):
        width[need <= w] = w
    cut = np.flatnonzero(np.diff(width)) + 1
    starts = [0, *cut.tolist(), n]
    widths = width[starts[:-1]].tolist()
    merged = True
    while merged and len(widths) > 1:
        merged = False
        for s in range(len(widths)):
            if starts[s + 1] - starts[s] >= min_rows:
                continue
            nb = [widths[t] for t in (s - 1, s + 1) if 0 <= t < len(widths)]
            if max(nb) < widths[s]:
                continue  # a narrow peak: its own segment
            widths[s] = max(nb)
            keep = [t for t in range(len(widths)) if t == 0 or widths[t] != widths[t - 1]]
            starts = [starts[t] for t in keep] + [n]
            widths = [widths[t] for t in keep]
            merged = True
            break
    return np.array(starts, dtype=np.int64), np.array(widths, dtype=np.int64)


@_jit
def _forward5s(b, LT, z, a, e, d0):
    """:func:`_forward5` on the local rows ``a:e`` of ``b``, ``z`` (the rows before already
    solved), the factor transposed, ``LT[k-1, i] = V[i, i+k]``, at global row ``i + d0``:
    each of the ``5`` diagonals read is one contiguous stream, so a narrow segment reads
    no more than its width."""
    for i in range(a, min(5, e)):  # the band starts inside the matrix (or the window)
        s = b[i]
        for k in range(i, 0, -1):
            s -= LT[k - 1, i - k + d0] * z[i - k]
        z[i] = s
    a = max(a, 5)
    if e > a:
        z1 = z[a - 1]
        z2 = z[a - 2]
        z3 = z[a - 3]
        z4 = z[a - 4]
        z5 = z[a - 5]
        L0 = LT[0, a - 1 + d0:]
        L1 = LT[1, a - 2 + d0:]
        L2 = LT[2, a - 3 + d0:]
        L3 = LT[3, a - 4 + d0:]
        L4 = LT[4, a - 5 + d0:]
        b0, z0 = b[a:], z[a:]
        for j in range(e - a):
            t = L4[j] * z5 + L3[j] * z4 + L2[j] * z3 + L1[j] * z2
            zi = (b0[j] - t) - L0[j] * z1
            z0[j] = zi
            z5, z4, z3, z2, z1 = z4, z3, z2, z1, zi

@_jit
def _forward7s(b, LT, z, a, e, d0):
    """:func:`_forward7` on the local rows ``a:e`` of ``b``, ``z`` (the rows before already
    solved), the factor transposed, ``LT[k-1, i] = V[i, i+k]``, at global row ``i + d0``:
    each of the ``7`` diagonals read is one contiguous stream, so a narrow segment reads
    no more than its width."""
    for i in range(a, min(7, e)):  # the band starts inside the matrix (or the window)
        s = b[i]
        for k in range(i, 0, -1):
            s -= LT[k - 1, i - k + d0] * z[i - k]
        z[i] = s
    a = max(a, 7)
    if e > a:
        z1 = z[a - 1]
        z2 = z[a - 2]
        z3 = z[a - 3]
        z4 = z[a - 4]
        z5 = z[a - 5]
        z6 = z[a - 6]
        z7 = z[a - 7]
        L0 = LT[0, a - 1 + d0:]
        L1 = LT[1, a - 2 + d0:]
        L2 = LT[2, a - 3 + d0:]
        L3 = LT[3, a - 4 + d0:]
        L4 = LT[4, a - 5 + d0:]
        L5 = LT[5, a - 6 + d0:]
        L6 = LT[6, a - 7 + d0:]
        b0, z0 = b[a:], z[a:]
        for j in range(e - a):
            t = (L6[j] * z7 + L5[j] * z6 + L4[j] * z5) + (L3[j] * z4 + L2[j] * z3
                                                         + L1[j] * z2)
            zi = (b0[j] - t) - L0[j] * z1
            z0[j] = zi
            z7, z6, z5, z4, z3, z2, z1 = z6, z5, z4, z3, z2, z1, zi

@_jit
def _forward9s(b, LT, z, a, e, d0):
    """:func:`_forward9` on the local rows ``a:e`` of ``b``, ``z`` (the rows before already
    solved), the factor transposed, ``LT[k-1, i] = V[i, i+k]``, at global row ``i + d0``:
    each of the ``9`` diagonals read is one contiguous stream, so a narrow segment reads
    no more than its width."""
    for i in range(a, min(9, e)):  # the band starts inside the matrix (or the window)
        s = b[i]
        for k in range(i, 0, -1):
            s -= LT[k - 1, i - k + d0] * z[i - k]
        z[i] = s
    a = max(a, 9)
    if e > a:
        z1 = z[a - 1]
        z2 = z[a - 2]
        z3 = z[a - 3]
        z4 = z[a - 4]
        z5 = z[a - 5]
        z6 = z[a - 6]
        z7 = z[a - 7]
        z8 = z[a - 8]
        z9 = z[a - 9]
        L0 = LT[0, a - 1 + d0:]
        L1 = LT[1, a - 2 + d0:]
        L2 = LT[2, a - 3 + d0:]
        L3 = LT[3, a - 4 + d0:]
        L4 = LT[4, a - 5 + d0:]
        L5 = LT[5, a - 6 + d0:]
        L6 = LT[6, a - 7 + d0:]
        L7 = LT[7, a - 8 + d0:]
        L8 = LT[8, a - 9 + d0:]
        b0, z0 = b[a:], z[a:]
        for j in range(e - a):
            t = ((L8[j] * z9 + L7[j] * z8 + L6[j] * z7) + (L5[j] * z6 + L4[j] * z5
                                                          + L3[j] * z4)
                 + (L2[j] * z3 + L1[j] * z2))
            zi = (b0[j] - t) - L0[j] * z1
            z0[j] = zi
            z9, z8, z7, z6, z5, z4, z3, z2, z1 = z8, z7, z6, z5, z4, z3, z2, z1, zi

@_jit
def _backward5s(z, rd2, LT, x, a, e, d0):
    """:func:`_backward5` on the local rows ``a:e`` (the rows after already solved; zero
    beyond the array), the factor transposed as in :func:`_forward5s`."""
    n = z.shape[0]
    x1 = x[e + 0] if e + 0 < n else 0.0
    x2 = x[e + 1] if e + 1 < n else 0.0
    x3 = x[e + 2] if e + 2 < n else 0.0
    x4 = x[e + 3] if e + 3 < n else 0.0
    x5 = x[e + 4] if e + 4 < n else 0.0
    for i in range(e - 1, a - 1, -1):
        g = i + d0
        t = LT[4, g] * x5 + LT[3, g] * x4 + LT[2, g] * x3 + LT[1, g] * x2
        xi = (z[i] * rd2[i] - t) - LT[0, g] * x1
        x[i] = xi
        x5, x4, x3, x2, x1 = x4, x3, x2, x1, xi

@_jit
def _backward7s(z, rd2, LT, x, a, e, d0):
    """:func:`_backward7` on the local rows ``a:e`` (the rows after already solved; zero
    beyond the array), the factor transposed as in :func:`_forward7s`."""
    n = z.shape[0]
    x1 = x[e + 0] if e + 0 < n else 0.0
    x2 = x[e + 1] if e + 1 < n else 0.0
    x3 = x[e + 2] if e + 2 < n else 0.0
    x4 = x[e + 3] if e + 3 < n else 0.0
    x5 = x[e + 4] if e + 4 < n else 0.0
    x6 = x[e + 5] if e + 5 < n else 0.0
    x7 = x[e + 6] if e + 6 < n else 0.0
    for i in range(e - 1, a - 1, -1):
        g = i + d0
        t = (LT[6, g] * x7 + LT[5, g] * x6 + LT[4, g] * x5) + (LT[3, g] * x4 + LT[2, g] * x3
                                                             + LT[1, g] * x2)
        xi = (z[i] * rd2[i] - t) - LT[0, g] * x1
        x[i] = xi
        x7, x6, x5, x4, x3, x2, x1 = x6, x5, x4, x3, x2, x1, xi

@_jit
def _backward9s(z, rd2, LT, x, a, e, d0):
    """:func:`_backward9` on the local rows ``a:e`` (the rows after already solved; zero
    beyond the array), the factor transposed as in :func:`_forward9s`."""
    n = z.shape[0]
    x1 = x[e + 0] if e + 0 < n else 0.0
    x2 = x[e + 1] if e + 1 < n else 0.0
    x3 = x[e + 2] if e + 2 < n else 0.0
    x4 = x[e + 3] if e + 3 < n else 0.0
    x5 = x[e + 4] if e + 4 < n else 0.0
    x6 = x[e + 5] if e + 5 < n else 0.0
    x7 = x[e + 6] if e + 6 < n else 0.0
    x8 = x[e + 7] if e + 7 < n else 0.0
    x9 = x[e + 8] if e + 8 < n else 0.0
    for i in range(e - 1, a - 1, -1):
        g = i + d0
        t = ((LT[8, g] * x9 + LT[7, g] * x8 + LT[6, g] * x7)
             + (LT[5, g] * x6 + LT[4, g] * x5 + LT[3, g] * x4)
             + (LT[2, g] * x3 + LT[1, g] * x2))
        xi = (z[i] * rd2[i] - t) - LT[0, g] * x1
        x[i] = xi
        x9, x8, x7, x6, x5, x4, x3, x2, x1 = x8, x7, x6, x5, x4, x3, x2, x1, xi

@_jit
def _forward_gs(b, LT, z, a, e, d0, w):
    """:func:`_forward_g` on the local rows ``a:e`` at half-bandwidth ``w`` (``LT`` as in
    :func:`_forward5s`)."""
    for i in range(a, e):
        s = b[i]
        for k in range(min(i, w), 0, -1):
            s -= LT[k - 1, i - k + d0] * z[i - k]
        z[i] = s


@_jit
def _backward_gs(z, rd2, LT, x, a, e, d0, w):
    """:func:`_backward_g` on the local rows ``a:e`` at half-bandwidth ``w``."""
    n = z.shape[0]
    for i in range(e - 1, a - 1, -1):
        s = z[i] * rd2[i]
        for k in range(1, min(w, n - 1 - i) + 1):
            s -= LT[k - 1, i + d0] * x[i + k]
        x[i] = s


@_jit
def _rhs5s(f, D, r, b, a, e):
    """:func:`_rhs5` on the rows ``a:e`` (their band within half-width 5)."""
    n = f.shape[0]
    lo, hi = max(a, 5), min(e, n - 5)
    if hi > lo:
        d0, d1, d2, d3, d4, d5 = D[0, lo:], D[1, lo:], D[2, lo:], D[3, lo:], D[4, lo:], \
            D[5, lo:]
        e1, e2, e3, e4, e5 = D[1, lo - 1:], D[2, lo - 2:], D[3, lo - 3:], D[4, lo - 4:], \
            D[5, lo - 5:]
        r0, rp1, rp2, rp3, rp4, rp5 = r[lo:], r[lo + 1:], r[lo + 2:], r[lo + 3:], \
            r[lo + 4:], r[lo + 5:]
        rm1, rm2, rm3, rm4, rm5 = r[lo - 1:], r[lo - 2:], r[lo - 3:], r[lo - 4:], r[lo - 5:]
        f0, b0 = f[lo:], b[lo:]
        for j in range(hi - lo):
            b0[j] = (f0[j] + d0[j] * r0[j]
                     + (d1[j] * rp1[j] + d2[j] * rp2[j] + d3[j] * rp3[j] + d4[j] * rp4[j]
                        + d5[j] * rp5[j])
                     + (e1[j] * rm1[j] + e2[j] * rm2[j] + e3[j] * rm3[j] + e4[j] * rm4[j]
                        + e5[j] * rm5[j]))
    for i in range(a, min(e, lo)):
        b[i] = _edge_row_g(i, f, D, r, 5)
    for i in range(max(a, lo, hi), e):
        b[i] = _edge_row_g(i, f, D, r, 5)


@_jit
def _rhs7s(f, D, r, b, a, e):
    """:func:`_rhs7` on the rows ``a:e``."""
    n = f.shape[0]
    lo, hi = max(a, 7), min(e, n - 7)
    if hi > lo:
        d0, d1, d2, d3 = D[0, lo:], D[1, lo:], D[2, lo:], D[3, lo:]
        d4, d5, d6, d7 = D[4, lo:], D[5, lo:], D[6, lo:], D[7, lo:]
        e1, e2, e3, e4 = D[1, lo - 1:], D[2, lo - 2:], D[3, lo - 3:], D[4, lo - 4:]
        e5, e6, e7 = D[5, lo - 5:], D[6, lo - 6:], D[7, lo - 7:]
        r0, rp1, rp2, rp3, rp4 = r[lo:], r[lo + 1:], r[lo + 2:], r[lo + 3:], r[lo + 4:]
        rp5, rp6, rp7 = r[lo + 5:], r[lo + 6:], r[lo + 7:]
        rm1, rm2, rm3, rm4 = r[lo - 1:], r[lo - 2:], r[lo - 3:], r[lo - 4:]
        rm5, rm6, rm7 = r[lo - 5:], r[lo - 6:], r[lo - 7:]
        f0, b0 = f[lo:], b[lo:]
        for j in range(hi - lo):
            b0[j] = (f0[j] + d0[j] * r0[j]
                     + (d1[j] * rp1[j] + d2[j] * rp2[j] + d3[j] * rp3[j] + d4[j] * rp4[j]
                        + d5[j] * rp5[j] + d6[j] * rp6[j] + d7[j] * rp7[j])
                     + (e1[j] * rm1[j] + e2[j] * rm2[j] + e3[j] * rm3[j] + e4[j] * rm4[j]
                        + e5[j] * rm5[j] + e6[j] * rm6[j] + e7[j] * rm7[j]))
    for i in range(a, min(e, lo)):
        b[i] = _edge_row_g(i, f, D, r, 7)
    for i in range(max(a, lo, hi), e):
        b[i] = _edge_row_g(i, f, D, r, 7)


@_jit
def _rhs9s(f, D, r, b, a, e):
    """:func:`_rhs9` on the rows ``a:e``."""
    n = f.shape[0]
    lo, hi = max(a, 9), min(e, n - 9)
    if hi > lo:
        d0, d1, d2, d3, d4 = D[0, lo:], D[1, lo:], D[2, lo:], D[3, lo:], D[4, lo:]
        d5, d6, d7, d8, d9 = D[5, lo:], D[6, lo:], D[7, lo:], D[8, lo:], D[9, lo:]
        e1, e2, e3, e4, e5 = D[1, lo - 1:], D[2, lo - 2:], D[3, lo - 3:], D[4, lo - 4:], \
            D[5, lo - 5:]
        e6, e7, e8, e9 = D[6, lo - 6:], D[7, lo - 7:], D[8, lo - 8:], D[9, lo - 9:]
        r0, rp1, rp2, rp3, rp4 = r[lo:], r[lo + 1:], r[lo + 2:], r[lo + 3:], r[lo + 4:]
        rp5, rp6, rp7, rp8, rp9 = r[lo + 5:], r[lo + 6:], r[lo + 7:], r[lo + 8:], r[lo + 9:]
        rm1, rm2, rm3, rm4, rm5 = r[lo - 1:], r[lo - 2:], r[lo - 3:], r[lo - 4:], r[lo - 5:]
        rm6, rm7, rm8, rm9 = r[lo - 6:], r[lo - 7:], r[lo - 8:], r[lo - 9:]
        f0, b0 = f[lo:], b[lo:]
        for j in range(hi - lo):
            b0[j] = (f0[j] + d0[j] * r0[j]
                     + (d1[j] * rp1[j] + d2[j] * rp2[j] + d3[j] * rp3[j] + d4[j] * rp4[j]
                        + d5[j] * rp5[j] + d6[j] * rp6[j] + d7[j] * rp7[j] + d8[j] * rp8[j]
                        + d9[j] * rp9[j])
                     + (e1[j] * rm1[j] + e2[j] * rm2[j] + e3[j] * rm3[j] + e4[j] * rm4[j]
                        + e5[j] * rm5[j] + e6[j] * rm6[j] + e7[j] * rm7[j] + e8[j] * rm8[j]
                        + e9[j] * rm9[j]))
    for i in range(a, min(e, lo)):
        b[i] = _edge_row_g(i, f, D, r, 9)
    for i in range(max(a, lo, hi), e):
        b[i] = _edge_row_g(i, f, D, r, 9)


@_jit
def _rhs_gs(f, D, r, b, a, e, w):
    """:func:`_rhs_g` on the rows ``a:e`` at half-bandwidth ``w`` (its sums, in its order)."""
    n = f.shape[0]
    for i in range(a, e):
        if w <= i < n - w:
            s = f[i] + D[0, i] * r[i]
            for k in range(1, w + 1):
                s += D[k, i] * r[i + k] + D[k, i - k] * r[i - k]
            b[i] = s
        else:
            b[i] = _edge_row_g(i, f, D, r, w)


@_jit
def _rhs_t(f, D, r, b, starts, widths):
    """:func:`_rhs` by the segment table ``starts``, ``widths`` (one segment of width w:
    the whole-width kernel's arithmetic, by the segment kernel)."""
    ns = widths.shape[0]
    for s in range(ns):
        a, e, w = starts[s], starts[s + 1], widths[s]
        if w == 5:
            _rhs5s(f, D, r, b, a, e)
        elif w == 7:
            _rhs7s(f, D, r, b, a, e)
        elif w == 9:
            _rhs9s(f, D, r, b, a, e)
        else:
            _rhs_gs(f, D, r, b, a, e, w)


@_jit
def _forward_t(b, LT, z, starts, widths, d0):
    """:func:`_forward` on the rows ``d0 : d0 + len(b)`` of the factor by its segment table,
    each segment's kernel on ``LT``, the whole factor transposed (one segment of width w:
    the whole-width kernel's arithmetic)."""
    ns = widths.shape[0]
    m = b.shape[0]
    for s in range(ns):
        a = max(starts[s], d0) - d0
        e = min(starts[s + 1], d0 + m) - d0
        if a >= e:
            continue
        w = widths[s]
        if w == 5:
            _forward5s(b, LT, z, a, e, d0)
        elif w == 7:
            _forward7s(b, LT, z, a, e, d0)
        elif w == 9:
            _forward9s(b, LT, z, a, e, d0)
        else:
            _forward_gs(b, LT, z, a, e, d0, w)


@_jit
def _backward_t(z, rd2, LT, x, starts, widths, d0):
    """:func:`_backward` by the segment table (as :func:`_forward_t`), last segment first;
    ``rd2`` the rows' slice."""
    ns = widths.shape[0]
    m = z.shape[0]
    for s in range(ns - 1, -1, -1):
        a = max(starts[s], d0) - d0
        e = min(starts[s + 1], d0 + m) - d0
        if a >= e:
            continue
        w = widths[s]
        if w == 5:
            _backward5s(z, rd2, LT, x, a, e, d0)
        elif w == 7:
            _backward7s(z, rd2, LT, x, a, e, d0)
        elif w == 9:
            _backward9s(z, rd2, LT, x, a, e, d0)
        else:
            _backward_gs(z, rd2, LT, x, a, e, d0, w)


# ---------------------------------------------------------------- kernels a solver needs
# numba compiles a function with everything it calls, on its first call (or loads it from
# the cache), and a branch on a value known only at run time compiles both sides. The entry
# points below are therefore made per kind of table, the kind a closure constant (numba
# prunes the branches on it before typing): a line on the main wires alone (one segment of
# width 5, the paper's) compiles the width-5 kernels only; a line with extra wires, on its
# first use, the segment dispatch with every width. The cache keys a closure by its
# constants, so each kind is compiled once per machine.


def _listed(name: str, fn):
    """``fn`` as a module attribute ``name`` too, so that what looks over the module's
    dispatchers (numba's cache counts in orchestrator.interop.catenary_fmu.probe_load)
    sees the kernels made per kind."""
    globals()[name] = fn
    return fn


def is_narrow(table: tuple[np.ndarray, np.ndarray] | None) -> bool:
    """Whether a segment table is one segment of width 5 (the main wires alone)."""
    return table is not None and len(table[1]) == 1 and int(table[1][0]) == KD


@functools.lru_cache(maxsize=None)
def _rhs_kernel(narrow: bool):
    """``b = f + A r`` by the table: :func:`_rhs5` on a narrow table, :func:`_rhs_t` else."""

    @_jit
    def rhs(f, D, r, b, starts, widths):
        if narrow:
            _rhs5(f, D, r, b)
        else:
            _rhs_t(f, D, r, b, starts, widths)

    return _listed(f"_rhs_{int(narrow)}", rhs)


@functools.lru_cache(maxsize=None)
def _sweeps_kernel(narrow: bool):
    """Both sweeps on the rows ``d0 : d0 + len(z)`` (``Lw``, ``rw`` their slices): the
    width-5 kernels on a narrow table, :func:`_forward_t` and :func:`_backward_t` else."""

    @_jit
    def sweeps(b, Lw, rw, LT, z, starts, widths, d0):
        if narrow:
            _forward5(b, Lw, z)
            _backward5(z, rw, Lw, z)
        else:
            _forward_t(b, LT, z, starts, widths, d0)
            _backward_t(z, rw, LT, z, starts, widths, d0)

    return _listed(f"_sweeps_{int(narrow)}", sweeps)


@functools.lru_cache(maxsize=None)
def _rhs_solve_kernel(rhs_narrow: bool, narrow: bool):
    """:func:`_rhs_solve` by the tables (``rs, rw`` of D, ``ss, sw`` of the factor): on the
    paper's line exactly :func:`_rhs_solve`'s calls."""

    @_jit
    def rhs_solve(f, D, r, rd2, Lb, LT, x, rs, rw, ss, sw):
        if rhs_narrow:
            _rhs5(f, D, r, x)
        else:
            _rhs_t(f, D, r, x, rs, rw)
        if narrow:
            _forward5(x, Lb, x)
            _backward5(x, rd2, Lb, x)
        else:
            _forward_t(x, LT, x, ss, sw, 0)
            _backward_t(x, rd2, LT, x, ss, sw, 0)

    return _listed(f"_rhs_solve_{int(rhs_narrow)}{int(narrow)}", rhs_solve)


_COMPILE_S: float | None = None


def _compile(narrow: bool = True) -> float:
    """Compile (or load from the cache), once a process, the kernels of a line on the main
    wires alone (``narrow=False``: of a line with extra wires, the segment dispatch); the
    seconds all such calls took in this process."""
    global _COMPILE_S
    key = "narrow" if narrow else "segments"
    if key not in _COMPILED:
        t = time.perf_counter()
        n = 2 * KD + 3
        v = np.zeros(n)
        D = np.zeros((KD + 1, n))
        L = np.zeros((n, KD))
        LT = np.ascontiguousarray(L.T)
        ss, sw = (np.array([0, n]), np.array([KD])) if narrow else \
            (np.array([0, 2, n]), np.array([KD, KD]))
        _rhs_solve_kernel(narrow, narrow)(v, D, v, v, L, LT, v.copy(), ss, sw, ss, sw)
        _warm_step(narrow)
        _COMPILED[key] = time.perf_counter() - t
        _COMPILE_S = sum(_COMPILED.values())
    return _COMPILE_S


_COMPILED: dict[str, float] = {}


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
        kd = cb.shape[0] - 1
        n = cb.shape[1]
        rd = 1.0 / cb[kd]
        self.rd2 = rd * rd
        U = upper_band_rows(cb)  # U[i, k] = U_{i, i+k}
        # backward table: V[i, i+k] = U_{i,i+k} / d_i, k = 1..kd
        self.Lb = np.ascontiguousarray(U[:, 1:] * rd[:, None])
        self.n = n
        self.Dm = band_diagonals(M_band) if M_band is not None else None
        self.Dk = band_diagonals(Kb_band) if Kb_band is not None else None
        # the segment tables (module section "variable band"): of the factor, for the
        # sweeps, and of each matrix, for the right-hand side
        self.segments = band_segments(factor_row_widths(self.Lb), self.Lb.shape[1])
        self.m_segments = self._segments_of(self.Dm)
        self.k_segments = self._segments_of(self.Dk)
        # beyond one segment of width 5: the segment kernels read the factor transposed,
        # ``LT[k-1, i] = V[i, i+k]``, one contiguous stream a diagonal, so that a narrow
        # segment reads only its width of it (the row table's rows hold every diagonal side
        # by side)
        self.LT = np.zeros((0, 0)) if self.narrow else np.ascontiguousarray(self.Lb.T)
        # compile (or load) the kernels of this kind of line, before the first step
        _compile(narrow=self.narrow and (self.Dm is None or is_narrow(self.m_segments)))

    @property
    def narrow(self) -> bool:
        """One segment of width 5: the main wires alone (the width-5 kernels only)."""
        return is_narrow(self.segments)

    @staticmethod
    def _segments_of(D):
        if D is None:
            return None
        return band_segments(diagonal_row_widths(D), D.shape[0] - 1)

    def solve(self, b: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """``A0^-1 b``; ``out`` may be ``b`` (in place); a new array when None."""
        x = np.empty(self.n) if out is None else out
        _sweeps_kernel(self.narrow)(b, self.Lb, self.rd2, self.LT, x, *self.segments, 0)
        return x

    def solve_window(self, d0: int, b: np.ndarray) -> np.ndarray:
        """In place, ``b <- A_w^-1 b`` on the window ``d0 : d0 + len(b)`` with the slice of
        the factor (the principal block of U), as ``dpbtrs(cb[:, d0:d1], b)`` does: exact
        in the forward sweep for a load that is zero before the window, truncated beyond
        it in the backward sweep."""
        d1 = d0 + len(b)
        Lw, rw = self.Lb[d0:d1], self.rd2[d0:d1]
        _sweeps_kernel(self.narrow)(b, Lw, rw, self.LT, b, *self.segments, d0)
        return b

    def rhs_solve(self, f: np.ndarray, r: np.ndarray, q: np.ndarray, out: np.ndarray
                  ) -> np.ndarray:
        """``out = A0^-1 (f + M r (+ Kb q))`` (with Kb, ``f + Kb q`` is formed first, in
        ``out``)."""
        if self.Dk is not None:
            _rhs_kernel(is_narrow(self.k_segments))(f, self.Dk, q, out, *self.k_segments)
            f = out  # _rhs's row i reads f[i] before it writes out[i]
        _rhs_solve_kernel(is_narrow(self.m_segments), self.narrow)(
            f, self.Dm, r, self.rd2, self.Lb, self.LT, out, *self.m_segments, *self.segments)
        return out

    def rhs(self, f: np.ndarray, r: np.ndarray, q: np.ndarray, out: np.ndarray) -> None:
        """``out = f + M r (+ Kb q)``, summed as :meth:`rhs_solve` sums it."""
        if self.Dk is not None:
            _rhs_kernel(is_narrow(self.k_segments))(f, self.Dk, q, out, *self.k_segments)
            f = out
        _rhs_kernel(is_narrow(self.m_segments))(f, self.Dm, r, out, *self.m_segments)


def newmark_update(u: np.ndarray, q: np.ndarray, r: np.ndarray, c4: float,
                   ca: np.ndarray | None) -> None:
    """In place: ``q = c4 u - q``, ``r = c4 q - r + ca u`` (the stepper's recurrences,
    ``ca`` per DOF or None for no mass-proportional damping)."""
    if ca is None:
        _newmark(u, q, r, c4, u, False)
    else:
        _newmark(u, q, r, c4, ca, True)



_plain = (_nb.njit(cache=True, boundscheck=False) if _nb else (lambda f: f))  # no fastmath

# LAPACK's dgesv as numba's own np.linalg.solve calls it (the helper it links, which calls
# SciPy's cython_lapack dgesv): the same routine on the same column-major copy, so the same
# numbers to the bit (tests/test_kernels.py), without the generic checks and copies of
# np.linalg.solve's implementation, which took more compile time than the rest of
# _active_set (4.6 s against 0.7 s here, benchmarks/compile_time.py).
_xgesv = (_nb.types.ExternalFunction("numba_xgesv", _nb.types.intc(
    _nb.types.char, _nb.types.intp, _nb.types.intp, _nb.types.CPointer(_nb.types.float64),
    _nb.types.intp, _nb.types.CPointer(_nb.types.intc), _nb.types.CPointer(_nb.types.float64),
    _nb.types.intp)) if _nb else None)


# BLAS dgemv as numba's ``A @ x`` calls it for a C-ordered A (the transposed product on
# the column-major view): the same routine, the same numbers; the matrix product's generic
# code and its array expression took half of _active_set's compile time
_f8p = _nb.types.CPointer(_nb.types.float64) if _nb else None
_xxgemv = (_nb.types.ExternalFunction("numba_xxgemv", _nb.types.intc(
    _nb.types.char, _nb.types.char, _nb.types.intp, _nb.types.intp, _f8p, _f8p,
    _nb.types.intp, _f8p, _f8p, _f8p)) if _nb else None)


@_plain
def _gemv(A, x, out):
    """``out = A @ x[:A.shape[1]]`` for a C-ordered ``A``, as numba's ``@`` computes it
    (zero without a call when A is empty)."""
    nd, ns = A.shape
    if ns == 0 or nd == 0:
        out[:] = 0.0
        return
    one, zero = np.ones(1), np.zeros(1)
    _xxgemv(100, 116, ns, nd, one.ctypes, A.ctypes, ns, x.ctypes, zero.ctypes,
            out.ctypes)  # 100, 116: ord("d"), ord("t")


@_plain
def _gesv(A, b):
    """``A^-1 b`` for a small dense ``A`` (C order) by LAPACK dgesv, as np.linalg.solve:
    LinAlgError for a matrix with infs or NaNs or singular to machine precision."""
    m = A.shape[0]
    Af = np.empty((m, m))  # column-major: Af[j, i] = A[i, j]
    for i in range(m):
        for j in range(m):
            a = A[i, j]
            if not np.isfinite(a):
                raise np.linalg.LinAlgError("Array must not contain infs or NaNs.")
            Af[j, i] = a
    x = b.copy()
    for i in range(m):
        if not np.isfinite(x[i]):
            raise np.linalg.LinAlgError("Array must not contain infs or NaNs.")
    ipiv = np.empty(m, dtype=np.intc)
    info = _xgesv(100, m, 1, Af.ctypes, m, ipiv.ctypes, x.ctypes, m)  # 100: ord("d")
    if info > 0:
        raise np.linalg.LinAlgError("Matrix is singular to machine precision.")
    return x


@_plain
def _active_set(y0, q, r, dm, dc, pre, bkd, kd_eff, E_minus_l, glo, ghi, goff, gdata, zlo,
                zhi, zoff, zdata, slack, closed, Zd, nz, ny0, keff, F0, cd0, clen, cz, F,
                info, ca, use_ca, c4, maxit):
    """The stepper's active-set iteration on the small Woodbury system and its state
    update, compiled: catenary_fe.dynamic.Stepper._advance_with_sets step for step (the
    same sets, sums and tests, in its order; no fastmath), for ``nc = len(F)`` contacts
    whose terms are set up (``Zd``, ``nz``, ``ny0``, ``keff``, ``F0``, windows ``cz[i,
    :clen[i]]`` at ``cd0[i]``). The droppers' Gram columns are ``gdata[goff[j]:goff[j+1]]``
    on droppers ``glo[j]:ghi[j]``, their columns of ``A0^-1`` ``zdata[zoff[j]:zoff[j+1]]``
    on ``zlo[j]:zhi[j]``. In place: ``y0`` becomes ``u1`` and ``q``, ``r`` their Newmark
    update, ``slack`` and ``closed`` the sets found, ``F`` the contact forces (0 where
    open); ``info = [cycled, iterations]``."""
    nd = dm.shape[0]
    nc = F.shape[0]
    y0_d = np.empty(nd)
    for j in range(nd):
        y0_d[j] = y0[dm[j]] - y0[dc[j]]
    cur_s = slack.copy()
    cur_c = closed.copy()
    Fi = np.zeros(nc)
    ybar_n = np.empty(nc)
    u_d = np.empty(nd)
    S = np.empty(nd, dtype=np.int64)
    C = np.empty(nc, dtype=np.int64)
    coef = np.empty(0)
    pre_S = np.empty(0)
    c1 = 0.0
    ns = 0
    ncl = 0
    cycled = False
    it = 1
    while True:
        ncl = 0
        for i in range(nc):
            if cur_c[i]:
                C[ncl] = i
                ncl += 1
        ns = 0
        for j in range(nd):
            if cur_s[j]:
                S[ns] = j
                ns += 1
        if ncl <= 1 and ns == 0:
            if ncl:  # rank one: c = n^T ybar / (n^T z + 1/k)
                a = C[0]
                F0a = F0[a]
                for i in range(nc):
                    ybar_n[i] = ny0[i] + F0a * nz[i, a]
                c1 = ybar_n[a] / (nz[a, a] + 1.0 / keff[a])
                for i in range(nc):
                    Fi[i] = F0[i] - keff[i] * (ybar_n[i] - nz[i, a] * c1)
                s = F0a - c1
                for j in range(nd):
                    u_d[j] = y0_d[j] + s * Zd[a, j]
            else:
                for j in range(nd):
                    u_d[j] = y0_d[j]
                for i in range(nc):
                    Fi[i] = F0[i] - keff[i] * ny0[i]
        else:
            m = ns + ncl
            GZ = np.zeros((nd, ns))
            for c in range(ns):
                j = S[c]
                o = goff[j]
                for i in range(glo[j], ghi[j]):
                    GZ[i, c] = gdata[o + i - glo[j]]
            pre_S = np.empty(ns)
            for c in range(ns):
                j = S[c]
                pre_S[c] = pre[j]
                if bkd:  # a slack dropper also gives back its damping force
                    pre_S[c] = pre[j] - bkd * (q[dm[j]] - q[dc[j]])
            t_d = np.empty(nd)
            _gemv(GZ, pre_S, t_d)  # GZ @ pre_S
            ybar_d = np.empty(nd)
            for j in range(nd):
                ybar_d[j] = y0_d[j] + t_d[j]
            for i in range(nc):
                t = 0.0
                for c in range(ns):
                    t += Zd[i, S[c]] * pre_S[c]
                ybar_n[i] = ny0[i] + t
            for p in range(ncl):
                a = C[p]
                for j in range(nd):
                    ybar_d[j] += F0[a] * Zd[a, j]
                for i in range(nc):
                    ybar_n[i] += F0[a] * nz[i, a]
            Cm = np.empty((m, m))
            UtY = np.empty(m)
            for c in range(ns):
                for e in range(ns):
                    Cm[c, e] = GZ[S[c], e]
                Cm[c, c] -= 1.0 / kd_eff
                UtY[c] = ybar_d[S[c]]
            for p in range(ncl):
                a = C[p]
                for c in range(ns):
                    Cm[c, ns + p] = Zd[a, S[c]]
                    Cm[ns + p, c] = Zd[a, S[c]]
                for e in range(ncl):
                    Cm[ns + p, ns + e] = nz[a, C[e]]
                Cm[ns + p, ns + p] += 1.0 / keff[a]
                UtY[ns + p] = ybar_n[a]
            coef = _gesv(Cm, UtY)
            _gemv(GZ, coef, t_d)  # GZ @ coef[:ns]
            for j in range(nd):
                u_d[j] = ybar_d[j] - t_d[j]
            for p in range(ncl):
                a = C[p]
                for j in range(nd):
                    u_d[j] -= Zd[a, j] * coef[ns + p]
            for i in range(nc):  # with or without its contact row active
                t = 0.0
                for c in range(ns):
                    t += Zd[i, S[c]] * coef[c]
                nu = ybar_n[i] - t
                for p in range(ncl):
                    nu -= nz[i, C[p]] * coef[ns + p]
                Fi[i] = F0[i] - keff[i] * nu
        same = True
        for i in range(nc):
            if (Fi[i] > 0.0) != cur_c[i]:
                same = False
        for j in range(nd):
            if (E_minus_l[j] + u_d[j] <= 0.0) != cur_s[j]:
                same = False
        if same:
            break
        if it == maxit:
            # the sets cycle: keep the solution of the last sets tried (consistent with
            # them) rather than mixing two sets
            cycled = True
            break
        for i in range(nc):
            cur_c[i] = Fi[i] > 0.0
        for j in range(nd):
            cur_s[j] = E_minus_l[j] + u_d[j] <= 0.0
        it += 1
    # the full new displacement once: y0 + windowed corrections
    for c in range(ns):
        j = S[c]
        cj = pre_S[c] - coef[c]
        o = zoff[j]
        for k in range(zhi[j] - zlo[j]):
            y0[zlo[j] + k] += cj * zdata[o + k]
    for p in range(ncl):
        a = C[p]
        c_a = coef[ns + p] if ns > 0 or ncl > 1 else c1  # else the rank-one path
        s = F0[a] - c_a
        d0 = cd0[a]
        for k in range(clen[a]):
            y0[d0 + k] += s * cz[a, k]
    for i in range(nc):
        F[i] = Fi[i] if cur_c[i] else 0.0
        closed[i] = cur_c[i]
    for j in range(nd):
        slack[j] = cur_s[j]
    _newmark(y0, q, r, c4, ca, use_ca)
    info[0] = 1.0 if cycled else 0.0
    info[1] = it


@_plain
def _contact_load(z, first, DP, vals, d0):
    """``z = n`` on the window at ``d0``: the contact row's four weights on its DOFs
    ``first, first+1, first+DP, first+DP+1``, ``DP`` the DOFs of the element's first node
    (4 on the main wires alone, more where extra wires are: catenary_fe/dofmap.py)."""
    z[:] = 0.0
    i0 = first - d0
    z[i0] = vals[0]
    z[i0 + 1] = vals[1]
    z[i0 + DP] = vals[2]
    z[i0 + DP + 1] = vals[3]


@_plain
def _contact_terms(y0, u, q, first, DP, vals, d0, d1, z, dm, dc, kc, cc, dt, z_head, v_head,
                   g_head, zd):
    """One contact's terms of the Woodbury system from ``z = A_w^-1 n`` on the window
    ``d0:d1`` (:func:`_contact_load`, then the sweeps): the droppers' ``g^T z`` (``zd``),
    and returns ``(n^T z, n^T y0, k_eff, F0)`` as
    catenary_fe.dynamic.Stepper._step_contacts forms them."""
    c2 = 2.0 / dt
    nu_n = 0.0
    nv_n = 0.0
    nz = 0.0
    ny0 = 0.0
    for p in range(4):
        k = first + p if p < 2 else first + DP + p - 2
        nu_n += vals[p] * u[k]
        nv_n += vals[p] * (q[k] - c2 * u[k])
        nz += vals[p] * z[k - d0]
        ny0 += vals[p] * y0[k]
    k_eff = kc + 2.0 * cc / dt
    F0 = kc * z_head + cc * v_head + cc * (c2 * nu_n + nv_n)
    if g_head != 0.0:  # F = F0 - k_eff*(n.u) - k_eff*g*F: scale both by 1/(1 + k_eff*g)
        scale = 1.0 / (1.0 + k_eff * g_head)
        F0 *= scale
        k_eff *= scale
    for j in range(dm.shape[0]):
        m = dm[j]
        zd[j] = z[m - d0] - z[dc[j] - d0] if d0 <= m < d1 else 0.0
    return nz, ny0, k_eff, F0


@_plain
def _contact_couplings(firsts, steps, vals, cd0, clen, cz, nz):
    """The contact-contact terms ``n_i^T A0^-1 n_j``, read off the overlap of the windows
    (zero where contact i's row is not inside contact j's window)."""
    nc = firsts.shape[0]
    for i in range(nc if nc > 1 else 0):
        f = firsts[i]
        p = steps[i]
        for j in range(nc):
            if j != i:
                d0 = cd0[j]
                if f >= d0 and f + p + 1 < d0 + clen[j]:  # the row's last DOF: first + p + 1
                    o = f - d0
                    nz[i, j] = (vals[i, 0] * cz[j, o] + vals[i, 1] * cz[j, o + 1]
                                + vals[i, 2] * cz[j, o + p] + vals[i, 3] * cz[j, o + p + 1])
                else:
                    nz[i, j] = 0.0


@functools.lru_cache(maxsize=None)
def _contacts_step_kernel(narrow: bool):
    """The contacts' part of the step after the free solve ``y0`` in one call: each
    contact's window solve (the sweeps of a narrow table or the segment dispatch, as
    :func:`_sweeps_kernel`) and terms (:func:`_contact_terms`), the contact-contact terms
    (:func:`_contact_couplings`), then :func:`_active_set`."""

    @_plain
    def contacts_step(y0, u, q, r, Lb, LT, rd2, ss, sw, firsts, steps, vals, cd0, clen, cz,
                      kc, cc, dt, zh, vh, gh, Zd, nz, ny0, keff, F0, dm, dc, pre, bkd, kd_eff,
                      E_minus_l, glo, ghi, goff, gdata, zlo, zhi, zoff, zdata, slack, closed,
                      F, info, ca, use_ca, maxit):
        nc = firsts.shape[0]
        for i in range(nc):
            d0 = cd0[i]
            d1 = d0 + clen[i]
            z = cz[i, :clen[i]]
            _contact_load(z, firsts[i], steps[i], vals[i], d0)
            Lw, rw = Lb[d0:d1], rd2[d0:d1]
            if narrow:
                _forward5(z, Lw, z)
                _backward5(z, rw, Lw, z)
            else:
                _forward_t(z, LT, z, ss, sw, d0)
                _backward_t(z, rw, LT, z, ss, sw, d0)
            nz[i, i], ny0[i], keff[i], F0[i] = _contact_terms(
                y0, u, q, firsts[i], steps[i], vals[i], d0, d1, z, dm, dc, kc, cc, dt, zh[i],
                vh[i], gh[i], Zd[i])
        _contact_couplings(firsts, steps, vals, cd0, clen, cz, nz)
        _active_set(y0, q, r, dm, dc, pre, bkd, kd_eff, E_minus_l, glo, ghi, goff, gdata,
                    zlo, zhi, zoff, zdata, slack, closed, Zd, nz, ny0, keff, F0, cd0, clen, cz,
                    F, info, ca, use_ca, 4.0 / dt, maxit)

    return _listed(f"_contacts_step_{int(narrow)}", contacts_step)


class DropperData:
    """The stepper's dropper data for the compiled step, packed: DOFs ``dm``, ``dc``,
    pretensions, damping ``bkd``, ``kd_eff``, ``E - l``, and the ragged per-dropper Gram
    columns (on droppers ``glo:ghi``) and ``A0^-1 g`` columns (on DOFs ``zlo:zhi``)
    concatenated with their offsets."""

    def __init__(self, dm, dc, pre, bkd, kd_eff, E_minus_l, glo, ghi, gcols, zlo, zhi,
                 zcols):
        # writable contiguous copies: the types the kernels are compiled for (_compile)
        i64 = np.int64
        self.dm, self.dc = np.array(dm, dtype=i64), np.array(dc, dtype=i64)
        self.pre = np.array(pre, dtype=float)
        self.bkd, self.kd_eff = float(bkd), float(kd_eff)
        self.E_minus_l = np.array(E_minus_l, dtype=float)
        self.glo, self.ghi = np.array(glo, dtype=i64), np.array(ghi, dtype=i64)
        self.zlo, self.zhi = np.array(zlo, dtype=i64), np.array(zhi, dtype=i64)
        self.goff, self.gdata = _pack(gcols)
        self.zoff, self.zdata = _pack(zcols)


def _pack(cols) -> tuple[np.ndarray, np.ndarray]:
    off = np.zeros(len(cols) + 1, dtype=np.int64)
    off[1:] = np.cumsum([len(c) for c in cols])
    data = np.concatenate(cols) if cols else np.zeros(0)
    return off, np.ascontiguousarray(data, dtype=float)


def contact_arrays(nc: int, window_len: int) -> dict:
    """The per-contact work arrays of :func:`contacts_step` for ``nc`` contacts whose solve
    windows hold at most ``window_len`` DOFs."""
    i64 = np.int64
    return {"firsts": np.zeros(nc, dtype=i64), "steps": np.full(nc, 4, dtype=i64),
            "vals": np.zeros((nc, 4)),
            "cd0": np.zeros(nc, dtype=i64), "clen": np.zeros(nc, dtype=i64),
            "cz": np.zeros((nc, window_len)), "zh": np.zeros(nc), "vh": np.zeros(nc),
            "gh": np.zeros(nc), "nz": np.zeros((nc, nc)), "ny0": np.zeros(nc),
            "keff": np.zeros(nc), "F0": np.zeros(nc), "closed": np.zeros(nc, dtype=bool),
            "F": np.zeros(nc), "info": np.zeros(2)}


def _warm_step(narrow: bool = True) -> None:
    """One call of the compiled step on a 3-node line with one dropper and one contact,
    so that it is compiled (or loaded) with the types the stepper passes (``narrow``: the
    kernels of a line on the main wires alone, else the segment dispatch)."""
    n = 3 * 4
    v = np.zeros(n)
    Lb, rd2 = np.zeros((n, KD)), np.ones(n)
    dd = DropperData([0], [2], [0.0], 0.0, 1.0, [1.0], [0], [1], [np.zeros(1)], [0], [1],
                     [np.zeros(1)])
    ka = contact_arrays(1, n)
    ka["clen"][0] = n
    table = (np.array([0, n]), np.array([KD])) if narrow else \
        (np.array([0, n // 2, n]), np.array([KD, KD]))
    _Solver = type("_Solver", (), {"Lb": Lb, "rd2": rd2, "LT": np.ascontiguousarray(Lb.T),
                                   "segments": table, "narrow": narrow})
    contacts_step(_Solver, v.copy(), v.copy(), v.copy(), v.copy(), ka,
                  type("_Contact", (), {"stiffness_N_m": 1.0, "damping_N_s_m": 0.0}), 1.0,
                  np.zeros((1, 1)), dd, np.zeros(1, dtype=bool), v, 30)


def contacts_step(solver: BandedSolver, y0, u, q, r, ka: dict, contact, dt: float, Zd,
                  dd: DropperData, slack, ca, maxit: int) -> None:
    """The contacts' part of the step (:func:`_contacts_step_kernel` of ``solver``'s kind)
    with its factor, the per-contact arrays ``ka`` (see
    catenary_fe.dynamic.Stepper._set_contacts), the contact parameters and the droppers'
    data ``dd``; ``ca`` per DOF or None."""
    ss, sw = solver.segments
    _contacts_step_kernel(solver.narrow)(
        y0, u, q, r, solver.Lb, solver.LT, solver.rd2, ss, sw, ka["firsts"], ka["steps"],
        ka["vals"], ka["cd0"], ka["clen"], ka["cz"], contact.stiffness_N_m,
        contact.damping_N_s_m, dt, ka["zh"], ka["vh"], ka["gh"], Zd, ka["nz"], ka["ny0"],
        ka["keff"], ka["F0"], dd.dm, dd.dc, dd.pre, dd.bkd, dd.kd_eff, dd.E_minus_l, dd.glo,
        dd.ghi, dd.goff, dd.gdata, dd.zlo, dd.zhi, dd.zoff, dd.zdata, slack, ka["closed"],
        ka["F"], ka["info"], u if ca is None else ca, ca is not None, maxit)


def active_set(y0, q, r, ka: dict, Zd, dd: DropperData, slack, ca, c4: float,
               maxit: int) -> None:
    """:func:`_active_set` with the contacts' terms already in ``ka`` (or no contact)."""
    _active_set(y0, q, r, dd.dm, dd.dc, dd.pre, dd.bkd, dd.kd_eff, dd.E_minus_l, dd.glo,
                dd.ghi, dd.goff, dd.gdata, dd.zlo, dd.zhi, dd.zoff, dd.zdata, slack,
                ka["closed"], Zd, ka["nz"], ka["ny0"], ka["keff"], ka["F0"], ka["cd0"],
                ka["clen"], ka["cz"], ka["F"], ka["info"], y0 if ca is None else ca,
                ca is not None, c4, maxit)

