"""Run-time primitives of the fuzzy gain schedule (MODEL_AND_CONTROL.md §7), compiled with numba: the lookup
table evaluation, the channel inputs (sigma, rho), the multiplier mapping mu = 0.5 + 1.5 y* and its first-order
smoothing. The control kernel calls them; the table itself is built from Table 2 by
:mod:`mjquad.tuning.fuzzy` (the only module that needs scikit-fuzzy).
"""
from __future__ import annotations

import math

import numba
import numpy as np

#: mu = MU_OFFSET + MU_GAIN * y*.
MU_OFFSET, MU_GAIN = 0.5, 1.5


@numba.njit(cache=True)
def lut_eval(table, sigma, rho):
    """y* at (sigma, rho), clipped to [0, 1], from a compile_table() table (3k+1, 3k+1); NaN in -> NaN out.

    Piecewise-linear on triangles: each cell is split along the diagonal that the kinks of its
    third-square follow (the anti-diagonal for cells on an anti-diagonal, the main diagonal otherwise).
    """
    if math.isnan(sigma) or math.isnan(rho):
        return np.nan
    n = table.shape[0] - 1
    k = n // 3
    x = min(max(sigma, 0.0), 1.0) * n
    y = min(max(rho, 0.0), 1.0) * n
    j = min(int(x), n - 1)
    i = min(int(y), n - 1)
    tx = x - j
    ty = y - i
    f00 = table[i, j]
    f01 = table[i, j + 1]
    f10 = table[i + 1, j]
    f11 = table[i + 1, j + 1]
    if (i % k) + (j % k) == k - 1:
        if tx + ty <= 1.0:
            return f00 + tx * (f01 - f00) + ty * (f10 - f00)
        return f11 + (1.0 - tx) * (f10 - f11) + (1.0 - ty) * (f01 - f11)
    if tx >= ty:
        return f00 + tx * (f01 - f00) + ty * (f11 - f01)
    return f00 + ty * (f10 - f00) + tx * (f11 - f10)


@numba.njit(cache=True)
def _lut_eval_many(table, sigma, rho, out):
    for m in range(out.size):
        out[m] = lut_eval(table, sigma[m], rho[m])


def lut_evaluate(table: np.ndarray, sigma, rho):
    """Vectorised :func:`lut_eval`: sigma, rho broadcastable arrays or scalars -> y* of the broadcast shape."""
    if isinstance(sigma, float) and isinstance(rho, float):  # the cheap path for Python and NumPy floats
        return lut_eval(table, sigma, rho)
    if np.ndim(sigma) == 0 and np.ndim(rho) == 0:
        return lut_eval(table, float(sigma), float(rho))
    s, r = np.broadcast_arrays(np.asarray(sigma, dtype=float), np.asarray(rho, dtype=float))
    out = np.empty(s.shape)
    _lut_eval_many(table, np.ascontiguousarray(s).ravel(), np.ascontiguousarray(r).ravel(), out.reshape(-1))
    return out


@numba.njit(cache=True)
def y_to_mu(y):
    """Gain multiplier mu = 0.5 + 1.5 y* (scalar or array)."""
    return MU_OFFSET + MU_GAIN * y


@numba.njit(cache=True)
def channel_inputs(e, edot, E, D, error_mode):
    """(sigma, rho) of one channel: e (rad or m), edot (rad/s or m/s), scales E, D > 0.

    sigma = 1 - min(|e|/E, 1) (progress), or min(|e|/E, 1) if error_mode; rho = min(|edot|/D, 1).
    """
    a = min(abs(e) / E, 1.0)
    sigma = a if error_mode else 1.0 - a
    return sigma, min(abs(edot) / D, 1.0)


@numba.njit(cache=True)
def _inputs_many(e, edot, E, D, error_mode, sigma, rho):
    """e, edot, sigma, rho: (M, C); E, D: (C,)."""
    for m in range(e.shape[0]):
        for c in range(e.shape[1]):
            sigma[m, c], rho[m, c] = channel_inputs(e[m, c], edot[m, c], E[c], D[c], error_mode)


@numba.njit(cache=True)
def smooth(mu, mu_raw, dt, tau):
    """One step of the first-order multiplier filter dmu/dt = (mu_raw - mu)/tau with mu_raw held for dt (s).

    Returns mu + (mu_raw - mu) * (1 - exp(-dt/tau)), exact for the hold; start with mu(0) = mu_raw(0).
    Scalars or arrays.
    """
    return mu + (mu_raw - mu) * (1.0 - np.exp(-dt / tau))


@numba.njit(cache=True)
def smooth_rate(mu, mu_raw, tau):
    """dmu/dt = (mu_raw - mu)/tau (1/s) of the filter in :func:`smooth`; kdot = k^GA * this (compensation)."""
    return (mu_raw - mu) / tau
