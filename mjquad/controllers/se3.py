"""Geometric tracking control on SE(3) (Lee, Leok & McClamroch 2010, "Geometric tracking control of a quadrotor
UAV on SE(3)"; MODEL_AND_CONTROL.md §10.3), in mjquad's ENU world and FLU body frames (z up: the paper's
e3 points down, so its gravity and thrust signs flip here).

Position loop on (trajectories): with e_x = x - x_d, e_v = v - v_d (centre of mass, world frame),

    F_d = -k_x e_x - k_v e_v + m g e3 + m x_d''          (the force the thrust must supply, N)
    b3_d = F_d / |F_d|,  b1_c = (cos psi_d, sin psi_d, 0),  b2_d = b3_d x b1_c / |b3_d x b1_c|,
    R_d = [b2_d x b3_d, b2_d, b3_d],  f = F_d . R e3.

Position loop off (the paper's attitude and altitude steps): R_d = Rz(psi_d) Ry(theta_d) Rx(phi_d) from the
reference, and the thrust holds the altitude: f = m (g + z_d'' - k_x,z e_z - k_v,z e_vz) / max(R33, min_cos).
Attitude, both cases (J the full inertia tensor, Omega the body rate):

    e_R = vee(R_d' R - R' R_d) / 2,   e_Om = Omega - R' R_d Omega_d,
    M = -k_R e_R - k_Om e_Om + Omega x J Omega - J (hat(Omega) R' R_d Omega_d - R' R_d Omega_d').

The gains are given per unit mass / inertia (k_x = m kx, k_R = J kR, ...), so the defaults, equal to the
back-stepping defaults' stiffness and damping per channel, suit any airframe. Omega_d, Omega_d': the
reference carries no jerk or snap, so on trajectories they are the rates of the reference's own attitude
R_ff (thrust along m (g e3 + x_d''), heading psi_d) by backward differences over the control period (exact
reference, no measurement differentiated; the feedback part of R_d's rotation is neglected, and the first
two samples use (0, 0, psi_d') and (0, 0, psi_d'')); on the steps W(phi_d, theta_d) eta_d' and W eta_d''
(the W' eta_d' term is neglected). The rotors' gyroscopic torque is not cancelled. Measured on the default
plant: the helix's position RMS is 9.5 mm with these rates, 21.6 mm with (0, 0, psi_d') alone.
"""
from __future__ import annotations

import numpy as np

from mjquad.controllers.contract import Command
from mjquad.controllers.direct import DirectController, check_positive
from mjquad.vehicle import state as S

#: Position gains per unit mass: k_x / m (x, y, z), 1/s^2, and k_v / m, 1/s (the back-stepping defaults'
#: (1 + ka kb, ka + kb): x, y (1, 1) -> (2, 2), z (2, 2) -> (5, 4)).
DEFAULT_KX = (2.0, 2.0, 5.0)
DEFAULT_KV = (2.0, 2.0, 4.0)
#: Attitude gains per unit inertia: J^-1 k_R, 1/s^2, and J^-1 k_Om, 1/s (roll, pitch (6, 6) -> (37, 12),
#: yaw (3, 3) -> (10, 6)).
DEFAULT_KR = (37.0, 37.0, 10.0)
DEFAULT_KW = (12.0, 12.0, 6.0)


def hat(w: np.ndarray) -> np.ndarray:
    """(..., 3) -> (..., 3, 3) skew matrices, hat(a) b = a x b."""
    z = np.zeros_like(w[..., 0])
    return np.stack([np.stack([z, -w[..., 2], w[..., 1]], -1), np.stack([w[..., 2], z, -w[..., 0]], -1),
                     np.stack([-w[..., 1], w[..., 0], z], -1)], -2)


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross products of (N, 3) arrays (np.cross costs ~15 us a call at N = 1)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def vee(M: np.ndarray) -> np.ndarray:
    """(..., 3, 3) skew -> (..., 3)."""
    return np.stack([M[..., 2, 1], M[..., 0, 2], M[..., 1, 0]], -1)


def euler_of(R: np.ndarray) -> np.ndarray:
    """ZYX Euler angles (..., 3) [phi, theta, psi] of rotations R (..., 3, 3) (mjquad.vehicle.state.rotation)."""
    return np.stack([np.arctan2(R[..., 2, 1], R[..., 2, 2]), -np.arcsin(np.clip(R[..., 2, 0], -1.0, 1.0)),
                     np.arctan2(R[..., 1, 0], R[..., 0, 0])], -1)


def body_rates(X: np.ndarray) -> np.ndarray:
    """Omega = W(phi, theta) eta' (N, 3), rad/s, body frame."""
    W = S.euler_rate_matrix(X[:, S.PHI], X[:, S.THETA])
    return np.einsum("nij,nj->ni", W, X[:, [S.DPHI, S.DTHETA, S.DPSI]])


def desired_attitude(F: np.ndarray, psi_d: np.ndarray) -> np.ndarray:
    """R_d (N, 3, 3) = [b2 x b3, b2, b3] with b3 along the force F (N, 3) and b2 = b3 x b1_c / |.|, b1_c the
    heading psi_d (N,) (Lee et al. 2010, in ENU)."""
    b3 = F / np.linalg.norm(F, axis=1, keepdims=True)
    b1c = np.stack([np.cos(psi_d), np.sin(psi_d), np.zeros_like(psi_d)], -1)
    b2 = cross(b3, b1c)
    b2 /= np.linalg.norm(b2, axis=1, keepdims=True)
    return np.stack([cross(b2, b3), b2, b3], -1)


class SE3Controller(DirectController):
    """Geometric SE(3) tracking of position and yaw (module docstring).

    kx, kv: (3,) position gains per unit mass (x, y, z), 1/s^2 and 1/s.  kR, kW: (3,) attitude gains per
    unit inertia (roll, pitch, yaw), 1/s^2 and 1/s.  tilt_max: unused by the law (kept for the contract of
    DirectController); min_cos: guard on R33 in the altitude hold of the steps.
    """

    name = "se3"

    def __init__(self, params, *, kx=DEFAULT_KX, kv=DEFAULT_KV, kR=DEFAULT_KR, kW=DEFAULT_KW,
                 tilt_max: float = 0.5, min_cos: float = 0.2):
        self.kx, self.kv = (check_positive(self.name, w, v, 3) for w, v in (("kx", kx), ("kv", kv)))
        self.kR, self.kW = (check_positive(self.name, w, v, 3) for w, v in (("kR", kR), ("kW", kW)))
        self._J = params.inertia
        super().__init__(params, tilt_max=tilt_max, min_cos=min_cos)

    def _design(self, dt: float) -> None:
        N = self.n_vehicles
        self._R_prev, self._O_prev, self._samples = np.zeros((N, 3, 3)), np.zeros((N, 3)), 0

    def _feedforward(self, R_ff: np.ndarray, ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(Omega_d, Omega_d') (N, 3) of the reference's own attitude R_ff (the thrust along m (g e3 + x_d''),
        heading psi_d) by backward differences over the control period: Omega_d = vee(R_prev' R_ff -
        R_ff' R_prev) / (2 dt), Omega_d' = (Omega_d - Omega_prev) / dt; (0, 0, psi_d') and (0, 0, psi_d'')
        until the samples exist. The reference is exact, so this differentiates no measurement."""
        dt = self.dt
        Od = np.zeros((R_ff.shape[0], 3))
        Od[:, 2] = ref[:, 2, 1]
        dOd = np.zeros_like(Od)
        dOd[:, 2] = ref[:, 2, 2]
        if self._samples >= 1:
            D = np.einsum("nji,njk->nik", self._R_prev, R_ff)
            Od = 0.5 * vee(D - np.swapaxes(D, 1, 2)) / dt
            if self._samples >= 2:
                dOd = (Od - self._O_prev) / dt
        self._R_prev, self._O_prev, self._samples = R_ff, Od, self._samples + 1
        return Od.copy(), dOd

    def _law(self, X: np.ndarray, ref: np.ndarray) -> Command:
        p, J = self.params, self._J
        loop = self.position_loop
        R = S.rotation(X[:, S.PHI], X[:, S.THETA], X[:, S.PSI])
        Om = body_rates(X)
        pos, vel = X[:, [S.X, S.Y, S.Z]], X[:, [S.DX, S.DY, S.DZ]]
        r_pos, r_vel, r_acc = (ref[:, [4, 5, 3], i] for i in range(3))
        e3 = np.array([0.0, 0.0, 1.0])
        # trajectories: the force to supply and the attitude that points the thrust along it
        F = p.mass * (-self.kx * (pos - r_pos) - self.kv * (vel - r_vel) + p.g * e3 + r_acc)
        psi_d = ref[:, 2, 0]
        Rd = desired_attitude(F, psi_d)
        f = np.einsum("ni,ni->n", F, R[:, :, 2])
        Od, dOd = self._feedforward(desired_attitude(p.mass * (p.g * e3 + r_acc), psi_d), ref)
        # steps: the reference attitude, the thrust holding the altitude
        off = ~loop
        if off.any():
            eta, deta, ddeta = (ref[off][:, :3, i] for i in range(3))
            Rd[off] = S.rotation(eta[:, 0], eta[:, 1], eta[:, 2])
            Wd = S.euler_rate_matrix(eta[:, 0], eta[:, 1])
            Od[off] = np.einsum("nij,nj->ni", Wd, deta)
            dOd[off] = np.einsum("nij,nj->ni", Wd, ddeta)
            az = r_acc[off, 2] - self.kx[2] * (pos[off, 2] - r_pos[off, 2]) - self.kv[2] * (vel[off, 2] - r_vel[off, 2])
            f[off] = p.mass * (p.g + az) / np.maximum(R[off, 2, 2], self.min_cos)
        RtRd = np.einsum("nji,njk->nik", R, Rd)
        eR = 0.5 * vee(np.swapaxes(RtRd, 1, 2) - RtRd)
        Od_b = np.einsum("nij,nj->ni", RtRd, Od)
        eW = Om - Od_b
        M = (-np.einsum("ij,nj->ni", J, self.kR * eR + self.kW * eW)
             + cross(Om, Om @ J.T)
             - np.einsum("ij,nj->ni", J, cross(Om, Od_b) - np.einsum("nij,nj->ni", RtRd, dOd)))
        W = np.concatenate([f[:, None], M], axis=1)
        return Command(wrench=W, attitude_ref=euler_of(Rd)[:, :2])
