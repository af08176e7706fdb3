"""Outer x/y loop pieces (MODEL_AND_CONTROL.md §4.3): thrust-vector inversion and the command filter.

The outer loop turns virtual accelerations (a_x, a_y) and the altitude channel's a_z into attitude
commands (phi_d, theta_d) by exact inversion in the heading frame, clipped to a tilt limit, then smooths
them with a critically damped second-order filter that also supplies their first two derivatives.
"""
from __future__ import annotations

import functools

import numba
import numpy as np
from scipy.linalg import expm


@numba.njit(cache=True)
def attitude_command(ax, ay, az, psi, g, tilt_max):
    """(phi_d, theta_d) in rad from accelerations (m/s^2) and the measured heading psi (rad)."""
    c, s = np.cos(psi), np.sin(psi)
    af = ax * c + ay * s
    al = -ax * s + ay * c
    th = np.arctan2(af, g + az)
    ph = np.arctan2(-al, np.sqrt(af * af + (g + az) * (g + az)))
    return min(tilt_max, max(-tilt_max, ph)), min(tilt_max, max(-tilt_max, th))


@functools.lru_cache(maxsize=32)
def command_filter(omega: float, zeta: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation of x'' = omega^2 (u - x) - 2 zeta omega x'.

    omega: rad/s, zeta: damping ratio, dt: s. Returns (Phi (2, 2), Gamma (2,)) with
    [x, x']_{k+1} = Phi [x, x']_k + Gamma u_k. Cached: the arrays returned are shared and read-only.
    """
    A = np.array([[0.0, 1.0, 0.0], [-omega ** 2, -2.0 * zeta * omega, omega ** 2], [0.0, 0.0, 0.0]])
    E = expm(A * dt)
    Phi, Gam = np.ascontiguousarray(E[:2, :2]), np.ascontiguousarray(E[:2, 2])
    Phi.flags.writeable = False
    Gam.flags.writeable = False
    return Phi, Gam
