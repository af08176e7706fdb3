"""Analytic quadcopter models, vectorised over leading batch dimensions (MODEL_AND_CONTROL.md §2.3, §2.4).

Both take the paper state X (..., 12) (layout in mjquad.vehicle.state) and rotor speeds omegas (..., 4) in rad/s
(the per-actuator channel: a body wrench's actuator commands), and return dX/dt (..., 12). Thrust and moments come from the one mixer matrix (mjquad.vehicle.mixer).

- exact_derivative: the rigid body MuJoCo integrates: m r'' = -m g e3 + R [0, 0, U1],
  J w' = tau - w x J w - w x (Jr Omega_r e3), eta'' = W^-1 (w' - W' eta'), with the full inertia tensor J
  (products of inertia included) and r the centre of mass.
- paper_derivative: the corrected small-angle Euler-rate form of the paper (§2.4, ENU); it keeps the
  diagonal of J only (what the controllers cancel): the products of inertia are neglected.
"""
from __future__ import annotations

from functools import lru_cache
from typing import Protocol

import numpy as np

from mjquad.vehicle.mixer import matrices
from mjquad.vehicle.params import QuadParams


class Derivative(Protocol):
    """dX/dt (..., 12) of the state X (..., 12) under rotor speeds omegas (..., 4) (rad/s) for params."""

    def __call__(self, X: np.ndarray, omegas: np.ndarray, params: QuadParams, *, gyro: bool = True) -> np.ndarray: ...


@lru_cache(maxsize=64)
def _mixing(params: QuadParams) -> tuple[np.ndarray, np.ndarray]:
    """M^T (4, 4) and the spin signs (4,) of a vehicle, read-only: the same arrays for equal parameters (a
    derivative is evaluated thousands of times a flight; building M takes longer than the rest of it)."""
    mt, spin = matrices(params)[2].T, np.array(params.spin_signs)   # the transposed view, as before
    mt.flags.writeable = spin.flags.writeable = False
    return mt, spin


def _inputs(omegas: np.ndarray, params: QuadParams) -> tuple[np.ndarray, np.ndarray]:
    omegas = np.asarray(omegas, dtype=float)
    mt, spin = _mixing(params)
    U = (omegas if params.wrench else np.square(omegas)) @ mt
    return U, omegas @ spin


def _translation(X, U1, params, out):
    phi, theta, psi = X[..., 0], X[..., 2], X[..., 4]
    cf, sf, ct, st, cp, sp = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    a = U1 / params.mass
    out[..., 6] = X[..., 7]
    out[..., 7] = -params.g + a * cf * ct
    out[..., 8] = X[..., 9]
    out[..., 9] = a * (cf * st * cp + sf * sp)
    out[..., 10] = X[..., 11]
    out[..., 11] = a * (cf * st * sp - sf * cp)


def paper_derivative(X: np.ndarray, omegas: np.ndarray, params: QuadParams, *, gyro: bool = True) -> np.ndarray:
    """Corrected paper model (§2.4): Euler rates stand in for body rates in the rotational rows."""
    X = np.asarray(X, dtype=float)
    U, Wr = _inputs(omegas, params)
    if not gyro:
        Wr = np.zeros_like(Wr)
    out = np.empty(np.broadcast_shapes(X.shape, U.shape[:-1] + (12,)))
    x2, x4, x6 = X[..., 1], X[..., 3], X[..., 5]
    out[..., 0] = x2
    out[..., 1] = params.a1 * x4 * x6 - params.a2 * x4 * Wr + params.b1 * U[..., 1]
    out[..., 2] = x4
    out[..., 3] = params.a3 * x2 * x6 + params.a4 * x2 * Wr + params.b2 * U[..., 2]
    out[..., 4] = x6
    out[..., 5] = params.a5 * x2 * x4 + params.b3 * U[..., 3]
    _translation(X, U[..., 0], params, out)
    return out


def exact_derivative(X: np.ndarray, omegas: np.ndarray, params: QuadParams, *, gyro: bool = True) -> np.ndarray:
    """Exact rigid-body model (§2.3), the equations MuJoCo integrates for the vehicle of an MJCF (the state's
    position is the centre of mass)."""
    X = np.asarray(X, dtype=float)
    U, Wr = _inputs(omegas, params)
    if not gyro:
        Wr = np.zeros_like(Wr)
    out = np.empty(np.broadcast_shapes(X.shape, U.shape[:-1] + (12,)))
    phi, dphi, theta, dth, dpsi = X[..., 0], X[..., 1], X[..., 2], X[..., 3], X[..., 5]
    cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    # body rates omega = W eta_dot
    p = dphi - st * dpsi
    q = cf * dth + sf * ct * dpsi
    r = -sf * dth + cf * ct * dpsi
    Ixx, Iyy, Izz, Jr = params.Ixx, params.Iyy, params.Izz, params.Jr
    tx, ty, tz = params.arm * U[..., 1], params.arm * U[..., 2], U[..., 3]
    if any(params.products):   # the full tensor: w' = J^-1 (tau - w x (J w) - w x (Jr Omega_r e3))
        w = np.stack(np.broadcast_arrays(p, q, r), axis=-1)
        J = params.inertia
        tau = np.stack(np.broadcast_arrays(tx, ty, tz), axis=-1)
        h = w @ J.T
        h[..., 2] = h[..., 2] + Jr * Wr
        dw = (tau - np.cross(w, h)) @ np.linalg.inv(J).T
        dp, dq, dr = dw[..., 0], dw[..., 1], dw[..., 2]
    else:
        # J w' = tau - w x (J w) - w x (Jr Omega_r e3)
        dp = (tx - (q * r * Izz - r * q * Iyy) - q * Jr * Wr) / Ixx
        dq = (ty - (r * p * Ixx - p * r * Izz) + p * Jr * Wr) / Iyy
        dr = (tz - (p * q * Iyy - q * p * Ixx)) / Izz
    # W' eta_dot, then eta'' = W^-1 (w' - W' eta_dot)
    c1 = dp + ct * dth * dpsi
    c2 = dq - (-sf * dphi * dth + (cf * dphi * ct - sf * st * dth) * dpsi)
    c3 = dr - (-cf * dphi * dth + (-sf * dphi * ct - cf * st * dth) * dpsi)
    tt = st / ct
    out[..., 0] = dphi
    out[..., 1] = c1 + sf * tt * c2 + cf * tt * c3
    out[..., 2] = dth
    out[..., 3] = cf * c2 - sf * c3
    out[..., 4] = dpsi
    out[..., 5] = (sf * c2 + cf * c3) / ct
    _translation(X, U[..., 0], params, out)
    return out


MODELS: dict[str, Derivative] = {"exact": exact_derivative, "paper": paper_derivative}


def rk4_step(f: Derivative, X: np.ndarray, omegas: np.ndarray, dt: float, params: QuadParams,
             **kwargs) -> np.ndarray:
    """One classical Runge-Kutta step of length dt (s) with the rotor speeds held (zero-order hold)."""
    k1 = f(X, omegas, params, **kwargs)
    k2 = f(X + 0.5 * dt * k1, omegas, params, **kwargs)
    k3 = f(X + 0.5 * dt * k2, omegas, params, **kwargs)
    k4 = f(X + dt * k3, omegas, params, **kwargs)
    return X + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
