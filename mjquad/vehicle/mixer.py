"""The mixer: body wrench (or the paper's U) <-> Omega^2 (MODEL_AND_CONTROL.md §3): the only place the matrix exists.

Two forms of one allocation. The public one is the body wrench W = [T (N), tau_x, tau_y, tau_z (N m)] =
A w, with A = diag(1, l, l, 1) M (what :class:`mjquad.Command` carries and the flight log records); the
paper's form, used inside the built-in controllers, is

U = [U1 (N), U2 (N), U3 (N), U4 (N m)] = M w with w = [Omega_1^2 .. Omega_4^2] (rad^2/s^2);
U2 and U3 are force differences, the body moments are [l U2, l U3, U4] (erratum E5). Saturation is
choice C3: w* = M^-1 U is clipped entrywise to [Omega_min^2, Omega_max^2] (never the square root of a
negative), and everything downstream uses the *applied* U_a = M w.

The optional priority mode keeps U1, then scales U4 by the largest feasible alpha in [0, 1], then
(U2, U3) by beta, and only then clips.

A body-wrench vehicle (:data:`~mjquad.vehicle.actuation.Actuation.BODY_WRENCH`, Menagerie's Crazyflie 2) has
no rotors: its actuator commands are w = A^-1 W directly (A from its gears and sites), each clipped to its
own ctrlrange [lo_i, hi_i], and its per-actuator channel ("omegas") is w itself. Its compiled variant is
:func:`mix_row_box` (the four-rotor :func:`mix_row` is untouched); the priority mode does not apply (each
actuator saturates alone; refused).
"""
from __future__ import annotations

import dataclasses

import numba
import numpy as np

from mjquad.errors import InputError
from mjquad.vehicle.actuation import Actuation
from mjquad.vehicle.params import QuadParams


def mixer_matrix(kp: float, kd: float) -> np.ndarray:
    """M (4, 4) of §3 in closed form for the + layout of choice C2 (assets/quadrotor.xml); other airframes:
    :func:`matrices`."""
    return np.array([
        [kp, kp, kp, kp],
        [0.0, -kp, 0.0, kp],
        [kp, 0.0, -kp, 0.0],
        [kd, -kd, kd, -kd],
    ])


def allocation_matrix(kp: float, kd: float, arm: float) -> np.ndarray:
    """A (4, 4): body wrench [T, tau_x, tau_y, tau_z] = A w, w = Omega^2 (layout of choice C2)."""
    return np.diag([1.0, arm, arm, 1.0]) @ mixer_matrix(kp, kd)


def allocation_inverse(kp: float, kd: float, arm: float) -> np.ndarray:
    """A^-1 (4, 4) in closed form, with exact zeros where the layout has them."""
    a, b, c = 1.0 / (4.0 * kp), 1.0 / (2.0 * kp * arm), 1.0 / (4.0 * kd)
    return np.array([
        [a, 0.0, b, c],
        [a, -b, 0.0, -c],
        [a, 0.0, -b, c],
        [a, b, 0.0, -c],
    ])


def mixer_inverse(kp: float, kd: float) -> np.ndarray:
    """M^-1 (4, 4) in closed form (§3), with exact zeros where the layout has them."""
    a, b, c = 1.0 / (4.0 * kp), 1.0 / (2.0 * kp), 1.0 / (4.0 * kd)
    return np.array([
        [a, 0.0, b, c],
        [a, -b, 0.0, -c],
        [a, 0.0, -b, c],
        [a, b, 0.0, -c],
    ])


def matrices(params: QuadParams) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, A^-1, M, M^-1) of a vehicle: the wrench-form allocation derived from its geometry
    (:attr:`QuadParams.allocation`) and the paper form M = diag(1, 1/l, 1/l, 1) A. The + layout of choice C2
    uses the closed forms of §3 (exact zeros)."""
    if params.rotor_pos is None and params.thrust_scale == (1.0,) * 4 and params.yaw_scale == (1.0, -1.0, 1.0, -1.0):
        return (allocation_matrix(params.kp, params.kd, params.arm),
                allocation_inverse(params.kp, params.kd, params.arm),
                mixer_matrix(params.kp, params.kd), mixer_inverse(params.kp, params.kd))
    A = params.allocation
    Ainv = np.linalg.inv(A)
    s = np.array([1.0, params.arm, params.arm, 1.0])
    return A, Ainv, A / s[:, None], Ainv * s[None, :]


@numba.njit(cache=True)
def _max_scale(base, extra, lo, hi):
    """Largest s in [0, 1] with lo <= base + s * extra <= hi entrywise, for base within [lo, hi]."""
    s = 1.0
    for i in range(4):
        if extra[i] > 0.0 and base[i] + extra[i] > hi:
            s = min(s, max(0.0, (hi - base[i]) / extra[i]))
        elif extra[i] < 0.0 and base[i] + extra[i] < lo:
            s = min(s, max(0.0, (lo - base[i]) / extra[i]))
    return s


@numba.njit(cache=True)
def _priority_terms(U, Minv, w_lo, w_hi):
    """The §3 priority mode's Omega^2 (4 values) before clipping, and whether a term was scaled down."""
    base = np.empty(4)
    yaw = np.empty(4)
    att = np.empty(4)
    for i in range(4):
        base[i] = Minv[i, 0] * U[0]
        yaw[i] = Minv[i, 3] * U[3]
        att[i] = Minv[i, 1] * U[1] + Minv[i, 2] * U[2]
    alpha = _max_scale(base, yaw, w_lo, w_hi)
    for i in range(4):
        base[i] += alpha * yaw[i]
    beta = _max_scale(base, att, w_lo, w_hi)
    return (base[0] + beta * att[0], base[1] + beta * att[1], base[2] + beta * att[2], base[3] + beta * att[3],
            alpha < 1.0 or beta < 1.0)


@numba.njit(cache=True, inline="always")
def _clip(w, w_lo, w_hi):
    if w < w_lo:
        return w_lo, True
    if w > w_hi:
        return w_hi, True
    return w, False


@numba.njit(cache=True)
def mix_row(U, Minv, M, w_lo, w_hi, priority, omegas, applied):
    """Mix one vehicle: U (4,) -> omegas (4,) rad/s and applied U (4,). Returns whether a rotor was clipped
    (or, in the priority mode, a term scaled down). Allocates nothing outside the priority mode."""
    sat = False
    if priority:
        w0, w1, w2, w3, sat = _priority_terms(U, Minv, w_lo, w_hi)
    else:
        w0 = Minv[0, 0] * U[0] + Minv[0, 1] * U[1] + Minv[0, 2] * U[2] + Minv[0, 3] * U[3]
        w1 = Minv[1, 0] * U[0] + Minv[1, 1] * U[1] + Minv[1, 2] * U[2] + Minv[1, 3] * U[3]
        w2 = Minv[2, 0] * U[0] + Minv[2, 1] * U[1] + Minv[2, 2] * U[2] + Minv[2, 3] * U[3]
        w3 = Minv[3, 0] * U[0] + Minv[3, 1] * U[1] + Minv[3, 2] * U[2] + Minv[3, 3] * U[3]
    w0, s0 = _clip(w0, w_lo, w_hi)
    w1, s1 = _clip(w1, w_lo, w_hi)
    w2, s2 = _clip(w2, w_lo, w_hi)
    w3, s3 = _clip(w3, w_lo, w_hi)
    omegas[0], omegas[1], omegas[2], omegas[3] = np.sqrt(w0), np.sqrt(w1), np.sqrt(w2), np.sqrt(w3)
    for j in range(4):
        applied[j] = M[j, 0] * w0 + M[j, 1] * w1 + M[j, 2] * w2 + M[j, 3] * w3
    return sat or s0 or s1 or s2 or s3


@numba.njit(cache=True)
def mix_into(U, Minv, M, w_lo, w_hi, priority, omegas, applied):
    """Mix a batch: U (N, 4) -> omegas (N, 4) rad/s and applied U (N, 4). Returns saturated flags (N,).

    Minv, M: (4, 4). w_lo, w_hi: bounds on Omega^2. priority: the §3 priority mode.
    """
    n = U.shape[0]
    sat = np.zeros(n, dtype=np.bool_)
    for k in range(n):
        sat[k] = mix_row(U[k], Minv, M, w_lo, w_hi, priority, omegas[k], applied[k])
    return sat


@numba.njit(cache=True)
def mix_row_box(U, Ainv, A, lim, omegas, applied):
    """Mix one body-wrench vehicle: the wrench U (4,) -> its actuator commands w = A^-1 U, each clipped to
    [lim[0, i], lim[1, i]] (its ctrlrange), written to omegas (4,) (the channel is w itself), and the applied
    wrench A w (4,). Returns whether an actuator was clipped. Allocates nothing."""
    sat = False
    for i in range(4):
        w = Ainv[i, 0] * U[0] + Ainv[i, 1] * U[1] + Ainv[i, 2] * U[2] + Ainv[i, 3] * U[3]
        if w < lim[0, i]:
            w, sat = lim[0, i], True
        elif w > lim[1, i]:
            w, sat = lim[1, i], True
        omegas[i] = w
    for j in range(4):
        applied[j] = A[j, 0] * omegas[0] + A[j, 1] * omegas[1] + A[j, 2] * omegas[2] + A[j, 3] * omegas[3]
    return sat


@numba.njit(cache=True)
def mix_into_box(U, Ainv, A, lim, omegas, applied):
    """:func:`mix_row_box` for a batch: U (N, 4) -> omegas (N, 4) (actuator commands) and applied (N, 4);
    returns the saturated flags (N,). lim (2, 4): each actuator's [lo; hi]."""
    n = U.shape[0]
    sat = np.zeros(n, dtype=np.bool_)
    for k in range(n):
        sat[k] = mix_row_box(U[k], Ainv, A, lim, omegas[k], applied[k])
    return sat


@dataclasses.dataclass(frozen=True)
class MixResult:
    """omegas: (..., 4) the per-actuator channel: rotor speeds, rad/s (sqrt(N) for thrust motors; a body
    wrench's actuator commands).  applied: (..., 4) U actually produced.  saturated: (...,) bool."""

    omegas: np.ndarray
    applied: np.ndarray
    saturated: np.ndarray


class Mixer:
    """Body wrench (or U) <-> rotor speeds for one vehicle type, with saturation.

        mixer.rotor_speeds(W)     # W (..., 4) [T N, tau_x, tau_y, tau_z N m] -> (..., 4) rad/s, clipped
        mixer.wrench(omegas)      # the body wrench (..., 4) that rotor speeds (..., 4) rad/s produce
        mixer.mix(W)              # MixResult: speeds, the applied wrench, saturated flags
        mixer.speeds(U), mixer.inputs(omegas)   # the same in the paper's U form

    params: the vehicle.  omega_min: lower speed limit, rad/s (default 0: rotors cannot reverse).
    priority: use the §3 priority mode (keep U1, then yaw, then roll/pitch) before clipping.

    ``actuation`` is the vehicle's class (:class:`~mjquad.vehicle.actuation.Actuation`). For a body wrench
    the "rotor speeds" of these methods are its actuator commands (ctrl) themselves, clipped to each
    actuator's ctrlrange (``wlim`` (2, 4): [lo; hi]; ``w_lo``, ``w_hi`` are None; ``box`` is True: each
    actuator saturates in its own box); omega_min and the priority mode do not apply (InputError).
    """

    def __init__(self, params: QuadParams, *, omega_min: float = 0.0, priority: bool = False):
        self.params = params
        self.actuation = params.actuation
        self.allocation, self.allocation_inverse, self.matrix, self.inverse = matrices(params)
        self._to_wrench = np.array([1.0, params.arm, params.arm, 1.0])
        self.priority = bool(priority)
        self.spin_signs = np.array(params.spin_signs)
        self.box = params.actuation is Actuation.BODY_WRENCH
        if self.box:
            if self.priority or omega_min != 0.0:
                raise InputError("a body-wrench vehicle (one thrust and three moment actuators) maps a wrench to "
                                 "its actuators directly, each saturating at its own ctrlrange: the rotor "
                                 "priority mode and omega_min do not apply")
            self.w_lo = self.w_hi = None
            self.wlim = np.ascontiguousarray([params.ctrl_low, params.ctrl_high], dtype=float)
            return
        self.w_lo = float(omega_min) ** 2
        self.w_hi = float(params.omega_max) ** 2
        self.wlim = np.array([self.w_lo, self.w_hi])

    def to_commands(self, omegas: np.ndarray) -> np.ndarray:
        """Actuator commands (..., 4) of the channel (unclipped): Omega^2 (rotors), ctrl itself (body wrench)."""
        return self.params.to_commands(omegas)

    def mix_into(self, U: np.ndarray, Minv: np.ndarray, M: np.ndarray, omegas: np.ndarray,
                 applied: np.ndarray) -> np.ndarray:
        """The compiled mixer of this vehicle's class on U (N, 4) with the matrices (Minv, M) (the wrench
        form or the paper's), writing omegas (N, 4) and applied (N, 4); returns the saturated flags (N,)."""
        if self.box:
            return mix_into_box(U, Minv, M, self.wlim, omegas, applied)
        return mix_into(U, Minv, M, self.w_lo, self.w_hi, self.priority, omegas, applied)

    def inputs(self, omegas: np.ndarray) -> np.ndarray:
        """U (..., 4) produced by rotor speeds omegas (..., 4) rad/s."""
        return self.to_commands(omegas) @ self.matrix.T

    def speeds(self, U: np.ndarray) -> MixResult:
        """Rotor speeds for the requested U (..., 4), clipped to the speed limits, with the applied U."""
        U = np.asarray(U, dtype=float)
        lead = U.shape[:-1]
        U2 = np.ascontiguousarray(U.reshape(-1, 4))
        om = np.empty_like(U2)
        ap = np.empty_like(U2)
        sat = self.mix_into(U2, self.inverse, self.matrix, om, ap)
        return MixResult(om.reshape(lead + (4,)), ap.reshape(lead + (4,)), sat.reshape(lead))

    def mix(self, wrench: np.ndarray) -> MixResult:
        """Rotor speeds for the requested body wrench (..., 4), clipped to the speed limits (or by the
        priority mode), with the applied wrench (..., 4) and the saturated flags (...)."""
        W = np.asarray(wrench, dtype=float)
        if W.ndim == 0 or W.shape[-1] != 4:
            raise InputError(f"a wrench has 4 entries [T, tau_x, tau_y, tau_z] on its last axis, got {W.shape}")
        lead = W.shape[:-1]
        W2 = np.ascontiguousarray(W.reshape(-1, 4))
        om = np.empty_like(W2)
        ap = np.empty_like(W2)
        sat = self.mix_into(W2, self.allocation_inverse, self.allocation, om, ap)
        return MixResult(om.reshape(lead + (4,)), ap.reshape(lead + (4,)), sat.reshape(lead))

    def rotor_speeds(self, wrench: np.ndarray) -> np.ndarray:
        """Rotor speeds (..., 4) rad/s for the body wrench (..., 4) [T N, tau_x, tau_y, tau_z N m], clipped."""
        return self.mix(wrench).omegas

    def wrench(self, rotor_speeds: np.ndarray) -> np.ndarray:
        """Body wrench (..., 4) [T N, tau_x, tau_y, tau_z N m] that rotor speeds (..., 4) rad/s produce."""
        return self.to_commands(rotor_speeds) @ self.allocation.T

    def clip(self, rotor_speeds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(speeds clipped to [omega_min, omega_max] (NaN: stopped), saturated flags (...)) for (..., 4); a body
        wrench's commands clipped to each ctrlrange (NaN: 0)."""
        om = np.asarray(rotor_speeds, dtype=float)
        if self.box:
            clipped = np.clip(np.nan_to_num(om, nan=0.0), self.wlim[0], self.wlim[1])
            return clipped, np.any(clipped != om, axis=-1)
        lo, hi = np.sqrt(self.wlim)
        clipped = np.clip(np.nan_to_num(om, nan=0.0), lo, hi)
        return clipped, np.any(clipped != om, axis=-1)

    def to_wrench(self, U: np.ndarray) -> np.ndarray:
        """The body wrench (..., 4) of the paper's U (..., 4): [U1, l U2, l U3, U4]."""
        return np.asarray(U, dtype=float) * self._to_wrench

    def to_inputs(self, wrench: np.ndarray) -> np.ndarray:
        """The paper's U (..., 4) of a body wrench (..., 4): [T, tau_x / l, tau_y / l, tau_z]."""
        return np.asarray(wrench, dtype=float) / self._to_wrench

    def omega_r(self, omegas: np.ndarray) -> np.ndarray:
        """Net rotor speed along z_b, Omega_r = sum s_i Omega_i (erratum E10; -O1 + O2 - O3 + O4 for the default
        vehicle), rad/s, shape (...)."""
        return np.asarray(omegas, dtype=float) @ self.spin_signs

    def body_wrench(self, omegas: np.ndarray) -> np.ndarray:
        """[Fz (N), tau_x, tau_y, tau_z (N m)] in the body frame, shape (..., 4) (the same as :meth:`wrench`)."""
        return self.wrench(omegas)
