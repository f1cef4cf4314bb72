"""The zero-phase Butterworth low-pass of the statistics, without importing SciPy's signal
module.

``scipy.signal`` takes 0.5-1 s to import (it pulls in ``scipy.stats``, ``scipy.optimize``
and ``scipy.interpolate``), more than the rest of a short run's statistics by far, and a
run needs only ``butter(..., output="sos")`` and ``sosfiltfilt`` from it. This module is
those two steps restated operation for operation, so the result is the same to the last
bit (tests/test_run_cost.py compares them with SciPy's over orders, cut-offs, sampling
rates and signals):

- :func:`butter_sos`: the analogue prototype's poles, the pre-warped cut-off, the
  bilinear transform and the pairing of poles and zeros into second-order sections
  ("nearest", the worst-damped section last), as ``scipy.signal.butter`` does them;
- :func:`sosfiltfilt`: odd extension at both ends by :func:`padding` samples (SciPy's
  default ``padlen``), each pass started in the steady state of its first sample
  (``sosfilt_zi``), forward then backward, the cascade of direct-form II transposed
  sections in :func:`_sections`, compiled.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numba import njit

__all__ = ["butter_sos", "sosfiltfilt", "padding"]


def _poly(zeros: np.ndarray) -> np.ndarray:
    """The monic polynomial with these roots (``scipy.signal._polyutils.poly``)."""
    zeros = np.atleast_1d(np.asarray(zeros))
    if zeros.shape[0] == 0:
        return np.asarray(1.0, dtype=np.real(zeros).dtype)
    a = np.ones((1,), dtype=zeros.dtype)
    one = np.ones_like(zeros[0])
    for zero in zeros:
        a = np.convolve(a, np.stack((one, -zero)), mode="full")
    if np.iscomplexobj(a):
        roots = np.asarray(zeros, dtype=np.complex128)
        if np.all(np.sort(np.imag(roots)) == np.sort(np.imag(np.conj(roots)))):
            a = np.asarray(np.real(a)).copy()
    return a


def _single_section(z, p) -> np.ndarray:
    """One section's six coefficients from its (up to two) zeros and poles, gain 1."""
    sos = np.zeros(6)
    b = np.multiply(np.atleast_1d(np.asarray(1.0)), _poly(np.asarray(z)))
    a = np.atleast_1d(np.asarray(_poly(np.asarray(p))))
    b = np.atleast_1d(b)
    sos[3 - len(b):3] = b
    sos[6 - len(a):6] = a
    return sos


def _cplxreal(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The complex roots of ``z`` (one of each conjugate pair, averaged) and its real ones,
    each sorted (``scipy.signal._filter_design._cplxreal``)."""
    z = np.atleast_1d(z)
    if z.size == 0:
        return z, z
    tol = 100 * np.finfo((1.0 * z).dtype).eps
    z = z[np.lexsort((abs(z.imag), z.real))]
    real_indices = abs(z.imag) <= tol * abs(z)
    zr = z[real_indices].real
    if len(zr) == len(z):
        return np.array([]), zr
    z = z[~real_indices]
    zp = z[z.imag > 0]
    zn = z[z.imag < 0]
    same_real = np.diff(zp.real) <= tol * abs(zp[:-1])
    diffs = np.diff(np.concatenate(([0], same_real, [0])))
    run_starts = np.nonzero(diffs > 0)[0]
    run_stops = np.nonzero(diffs < 0)[0]
    for i in range(len(run_starts)):
        start = run_starts[i]
        stop = run_stops[i] + 1
        for chunk in (zp[start:stop], zn[start:stop]):
            chunk[...] = chunk[np.lexsort([abs(chunk.imag)])]
    zc = (zp + zn.conj()) / 2
    return zc, zr


def _nearest(fro: np.ndarray, to, which: str) -> int:
    order = np.argsort(np.abs(fro - to))
    if which == "any":
        return order[0]
    mask = np.isreal(fro[order])
    if which == "complex":
        mask = ~mask
    return order[np.nonzero(mask)[0][0]]


def _zpk2sos(z: np.ndarray, p: np.ndarray, k) -> np.ndarray:
    """Digital zeros, poles and gain as second-order sections, paired "nearest"
    (``scipy.signal.zpk2sos``)."""
    k = np.asarray(k)
    p = np.concatenate((p, np.zeros(max(len(z) - len(p), 0))))
    z = np.concatenate((z, np.zeros(max(len(p) - len(z), 0))))
    n_sections = (max(len(p), len(z)) + 1) // 2
    if len(p) % 2 == 1:
        p = np.concatenate((p, [0.]))
        z = np.concatenate((z, [0.]))
    z = np.concatenate(_cplxreal(z))
    p = np.concatenate(_cplxreal(p))
    k = k.real

    def idx_worst(p):  # the pole closest to the unit circle
        return np.argmin(np.abs(1 - np.abs(p)))

    sos = np.zeros((n_sections, 6))
    for si in range(n_sections - 1, -1, -1):
        p1_idx = idx_worst(p)
        p1 = p[p1_idx]
        p = np.delete(p, p1_idx)
        if np.isreal(p1) and np.isreal(p).sum() == 0:
            z1_idx = _nearest(z, p1, "real")
            z1 = z[z1_idx]
            z = np.delete(z, z1_idx)
            sos[si] = _single_section([z1, 0], [p1, 0])
        elif (len(p) + 1 == len(z) and not np.isreal(p1) and np.isreal(p).sum() == 1
              and np.isreal(z).sum() == 1):
            z1_idx = _nearest(z, p1, "complex")
            z1 = z[z1_idx]
            z = np.delete(z, z1_idx)
            sos[si] = _single_section([z1, z1.conj()], [p1, p1.conj()])
        else:
            if np.isreal(p1):
                prealidx = np.flatnonzero(np.isreal(p))
                p2_idx = prealidx[idx_worst(p[prealidx])]
                p2 = p[p2_idx]
                p = np.delete(p, p2_idx)
            else:
                p2 = p1.conj()
            if len(z) > 0:
                z1_idx = _nearest(z, p1, "any")
                z1 = z[z1_idx]
                z = np.delete(z, z1_idx)
                if not np.isreal(z1):
                    sos[si] = _single_section([z1, z1.conj()], [p1, p2])
                elif len(z) > 0:
                    z2_idx = _nearest(z, p1, "real")
                    z2 = z[z2_idx]
                    z = np.delete(z, z2_idx)
                    sos[si] = _single_section([z1, z2], [p1, p2])
                else:
                    sos[si] = _single_section([z1], [p1, p2])
            else:
                sos[si] = _single_section([], [p1, p2])
    sos[0][:3] *= k
    return sos


@lru_cache(maxsize=64)
def butter_sos(order: int, cutoff_hz: float, fs_hz: float) -> np.ndarray:
    """Second-order sections of the digital Butterworth low-pass of ``order`` with its
    -3 dB point at ``cutoff_hz`` for samples at ``fs_hz`` (0 < cutoff < fs / 2), as
    ``scipy.signal.butter(order, cutoff_hz, output="sos", fs=fs_hz)`` gives them. Cached:
    a read-only array."""
    wn = np.asarray(cutoff_hz, dtype=np.float64) / (float(fs_hz) / 2)
    m = np.arange(-order + 1, order, 2, dtype=np.float64)
    p = -np.exp(1j * np.pi * m / (2 * order))  # the analogue prototype's poles
    z = np.asarray([], dtype=np.float64)
    fs = 2.0
    warped = 2 * fs * np.tan(np.pi * wn / fs)
    wo = float(warped)
    degree = p.shape[0] - z.shape[0]
    z, p, k = wo * z, wo * p, 1.0 * wo ** degree  # lp2lp_zpk
    fs2 = 2.0 * fs  # bilinear_zpk
    z_z = (fs2 + z) / (fs2 - z)
    p_z = (fs2 + p) / (fs2 - p)
    z_z = np.concatenate((z_z, -np.ones(degree)))
    k_z = k * np.real(np.prod(fs2 - z) / np.prod(fs2 - p))
    sos = _zpk2sos(z_z, p_z, k_z)
    sos.setflags(write=False)
    return sos


def _companion(a: np.ndarray) -> np.ndarray:
    first_row = -a[1:] / (1.0 * a[0:1])
    n = a.shape[-1]
    c = np.zeros((n - 1, n - 1), dtype=first_row.dtype)
    c[0, :] = first_row
    c[np.arange(1, n - 1), np.arange(0, n - 2)] = 1
    return c


def _lfilter_zi(b: np.ndarray, a: np.ndarray) -> np.ndarray:
    """A section's state for a step response in steady state (``scipy.signal.lfilter_zi``;
    here ``a[0]`` is 1 and both have three coefficients)."""
    if a[0] != 1.0:
        b = b / a[0]
        a = a / a[0]
    n = max(a.shape[0], b.shape[0])
    i_minus_a = np.eye(n - 1) - _companion(a).T
    return np.linalg.solve(i_minus_a, b[1:] - a[1:] * b[0])


def _sosfilt_zi(sos: np.ndarray) -> np.ndarray:
    zi = np.empty((sos.shape[0], 2), dtype=sos.dtype)
    scale = 1.0
    for s in range(sos.shape[0]):
        b, a = sos[s, :3], sos[s, 3:]
        zi[s, ...] = scale * _lfilter_zi(b, a)
        scale *= np.sum(b) / np.sum(a)
    return zi


@njit(cache=True)
def _sections(sos, x, zi):  # pragma: no cover - compiled
    """The cascade of direct-form II transposed sections over ``x`` in place, from the
    state ``zi`` (updated), in the order of operations of SciPy's ``sosfilt``."""
    for n in range(x.shape[0]):
        x_cur = x[n]
        for s in range(sos.shape[0]):
            x_new = sos[s, 0] * x_cur + zi[s, 0]
            zi[s, 0] = sos[s, 1] * x_cur - sos[s, 4] * x_new + zi[s, 1]
            zi[s, 1] = sos[s, 2] * x_cur - sos[s, 5] * x_new
            x_cur = x_new
        x[n] = x_cur


def padding(sos: np.ndarray) -> int:
    """Samples added at each end (``sosfiltfilt``'s default ``padlen``)."""
    ntaps = 2 * sos.shape[0] + 1
    ntaps -= min(int((sos[:, 2] == 0).sum()), int((sos[:, 5] == 0).sum()))
    return 3 * ntaps


def sosfiltfilt(sos: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Forward-backward filter of the 1-D signal ``x`` (longer than :func:`padding`) by the
    sections ``sos``, odd-extended at both ends: ``scipy.signal.sosfiltfilt(sos, x)``."""
    x = np.asarray(x, dtype=np.float64)
    edge = padding(sos)
    ext = np.concatenate((2 * x[0:1] - x[edge:0:-1], x,
                          2 * x[-1:] - x[-2:-(edge + 2):-1]))
    zi = _sosfilt_zi(sos)
    sos = np.ascontiguousarray(sos, dtype=np.float64)
    y = np.array(ext, dtype=np.float64, order="C")
    state = np.ascontiguousarray(zi * y[0])
    _sections(sos, y, state)
    y = np.array(y[::-1], order="C")
    state = np.ascontiguousarray(zi * y[0])
    _sections(sos, y, state)
    y = y[::-1]
    return np.array(y[edge:-edge]) if edge > 0 else np.array(y)
