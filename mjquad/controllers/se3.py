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

from mjquad.controllers.contract import Command, own_command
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


# Index arrays for np.take along axis 1, whose results are C-ordered like the np.empty / np.stack arrays of
# the plain formulas (a[:, [..]] is not: its rows are strided), so that every einsum, matmul and norm below sees
# its operands in the same layout, hence sums in the same order (numpy's kernels depend on the strides).
#: vee(D - D') of (N, 3, 3) D, flattened to (N, 9): its entries (2, 1), (0, 2), (1, 0) minus (1, 2), (2, 0), (0, 1).
_VEE, _VEE_T = np.array([7, 2, 3]), np.array([5, 6, 1])
_ROLL = (np.array([1, 2, 0]), np.array([2, 0, 1]))     # cross(a, b) = a[:, r1] b[:, r2] - a[:, r2] b[:, r1]
_ANGLES, _RATES = [S.PHI, S.THETA, S.PSI], [S.DPHI, S.DTHETA, S.DPSI]
_POS, _VEL = [S.X, S.Y, S.Z], [S.DX, S.DY, S.DZ]
_REF_XYZ = [4, 5, 3]           # the reference's x, y, z channels


def hat(w: np.ndarray) -> np.ndarray:
    """(..., 3) -> (..., 3, 3) skew matrices, hat(a) b = a x b."""
    H = np.zeros(w.shape + (3,), dtype=w.dtype)
    H[..., 0, 1], H[..., 0, 2], H[..., 1, 2] = -w[..., 2], w[..., 1], -w[..., 0]
    H[..., 1, 0], H[..., 2, 0], H[..., 2, 1] = w[..., 2], -w[..., 1], w[..., 0]
    return H


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross products of (N, 3) arrays, each entry a_i b_j - a_j b_i, C-ordered (np.cross costs
    ~15 us a call at N = 1)."""
    r1, r2 = _ROLL
    return np.take(a, r1, axis=1) * np.take(b, r2, axis=1) - np.take(a, r2, axis=1) * np.take(b, r1, axis=1)


def vee(M: np.ndarray) -> np.ndarray:
    """(..., 3, 3) skew -> (..., 3)."""
    out = np.empty(M.shape[:-1], dtype=M.dtype)
    out[..., 0], out[..., 1], out[..., 2] = M[..., 2, 1], M[..., 0, 2], M[..., 1, 0]
    return out


def vee_of_difference(D: np.ndarray, *, transposed: bool = False) -> np.ndarray:
    """vee(D - D') (N, 3) of C-ordered (N, 3, 3) matrices D (transposed: vee(D' - D)), C-ordered, without
    forming D - D' (the same numbers)."""
    flat = D.reshape(D.shape[0], 9)
    a, b = (_VEE_T, _VEE) if transposed else (_VEE, _VEE_T)
    return np.take(flat, a, axis=1) - np.take(flat, b, axis=1)


def euler_of(R: np.ndarray) -> np.ndarray:
    """ZYX Euler angles (..., 3) [phi, theta, psi] of rotations R (..., 3, 3) (mjquad.vehicle.state.rotation)."""
    out = np.empty(R.shape[:-1], dtype=R.dtype)
    out[..., :2] = tilt_of(R)
    out[..., 2] = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    return out


def tilt_of(R: np.ndarray) -> np.ndarray:
    """[phi, theta] (..., 2) of rotations R (..., 3, 3): the first two of :func:`euler_of`."""
    out = np.empty(R.shape[:-2] + (2,), dtype=R.dtype)
    out[..., 0] = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    out[..., 1] = -np.arcsin(np.clip(R[..., 2, 0], -1.0, 1.0))
    return out


def body_rates(X: np.ndarray) -> np.ndarray:
    """Omega = W(phi, theta) eta' (N, 3), rad/s, body frame."""
    W = S.euler_rate_matrix(X[:, S.PHI], X[:, S.THETA])
    return np.einsum("nij,nj->ni", W, X[:, _RATES])


def unit_rows(F: np.ndarray) -> np.ndarray:
    """F (N, 3) / |F| row by row (np.linalg.norm's own arithmetic, without its Python layers)."""
    return F / np.sqrt(np.add.reduce(F * F, axis=1, keepdims=True))


def desired_attitude(F: np.ndarray, psi_d: np.ndarray) -> np.ndarray:
    """R_d (N, 3, 3) = [b2 x b3, b2, b3] with b3 along the force F (N, 3) and b2 = b3 x b1_c / |.|, b1_c the
    heading psi_d (N,) (Lee et al. 2010, in ENU)."""
    b1c = np.zeros((psi_d.shape[0], 3))
    b1c[:, 0], b1c[:, 1] = np.cos(psi_d), np.sin(psi_d)
    return _attitude_along(F, b1c)


def _attitude_along(F: np.ndarray, b1c: np.ndarray) -> np.ndarray:
    """:func:`desired_attitude` for the heading vectors b1c (N, 3)."""
    b3 = unit_rows(F)
    b2 = unit_rows(cross(b3, b1c))
    Rd = np.empty((F.shape[0], 3, 3))
    Rd[:, :, 0], Rd[:, :, 1], Rd[:, :, 2] = cross(b2, b3), b2, b3
    return Rd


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
        N, p = self.n_vehicles, self.params
        self._R_prev, self._O_prev, self._samples = np.zeros((N, 3, 3)), np.zeros((N, 3)), 0
        # constants of the law, the very numbers it multiplied by at every step (-k_x, g e3)
        self._neg_kx, self._g_e3 = -self.kx, p.g * np.array([0.0, 0.0, 1.0])

    def _feedforward(self, R_ff: np.ndarray, ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(Omega_d, Omega_d') (N, 3) of the reference's own attitude R_ff (the thrust along m (g e3 + x_d''),
        heading psi_d) by backward differences over the control period: Omega_d = vee(R_prev' R_ff -
        R_ff' R_prev) / (2 dt), Omega_d' = (Omega_d - Omega_prev) / dt; (0, 0, psi_d') and (0, 0, psi_d'')
        until the samples exist. The reference is exact, so this differentiates no measurement."""
        dt = self.dt
        if self._samples >= 1:
            D = np.einsum("nji,njk->nik", self._R_prev, R_ff)
            Od = 0.5 * vee_of_difference(D) / dt
        else:
            Od = np.zeros((R_ff.shape[0], 3))
            Od[:, 2] = ref[:, 2, 1]
        if self._samples >= 2:
            dOd = (Od - self._O_prev) / dt
        else:
            dOd = np.zeros_like(Od)
            dOd[:, 2] = ref[:, 2, 2]
        self._R_prev, self._O_prev, self._samples = R_ff, Od, self._samples + 1
        return Od.copy(), dOd

    def _law(self, X: np.ndarray, ref: np.ndarray) -> Command:
        p, J = self.params, self._J
        loop = self.position_loop
        cf, sf = np.cos(X[:, S.PHI]), np.sin(X[:, S.PHI])
        ct, st = np.cos(X[:, S.THETA]), np.sin(X[:, S.THETA])
        cp, sp = np.cos(X[:, S.PSI]), np.sin(X[:, S.PSI])
        R = S.rotation_of_trig(cf, sf, ct, st, cp, sp)
        Om = np.einsum("nij,nj->ni", S.euler_rate_matrix_of_trig(cf, sf, ct, st), X[:, _RATES])
        # (the operands of the sums below keep the plain formulas' layouts: these fancy-indexed copies are strided)
        r_pos, r_vel, r_acc = (ref[:, _REF_XYZ, i] for i in range(3))
        # trajectories: the force to supply and the attitude that points the thrust along it
        F = p.mass * (self._neg_kx * (X[:, _POS] - r_pos) - self.kv * (X[:, _VEL] - r_vel) + self._g_e3 + r_acc)
        psi_d = ref[:, 2, 0]
        b1c = np.zeros((X.shape[0], 3))
        b1c[:, 0], b1c[:, 1] = np.cos(psi_d), np.sin(psi_d)
        Rd = _attitude_along(F, b1c)
        f = np.einsum("ni,ni->n", F, R[:, :, 2])
        Od, dOd = self._feedforward(_attitude_along(p.mass * (self._g_e3 + r_acc), b1c), ref)
        # steps: the reference attitude, the thrust holding the altitude
        if not loop.all():
            off = ~loop
            eta, deta, ddeta = (ref[off][:, :3, i] for i in range(3))
            Rd[off] = S.rotation(eta[:, 0], eta[:, 1], eta[:, 2])
            Wd = S.euler_rate_matrix(eta[:, 0], eta[:, 1])
            Od[off] = np.einsum("nij,nj->ni", Wd, deta)
            dOd[off] = np.einsum("nij,nj->ni", Wd, ddeta)
            az = (r_acc[off, 2] - self.kx[2] * (X[off, S.Z] - r_pos[off, 2])
                  - self.kv[2] * (X[off, S.DZ] - r_vel[off, 2]))
            f[off] = p.mass * (p.g + az) / np.maximum(R[off, 2, 2], self.min_cos)
        RtRd = np.einsum("nji,njk->nik", R, Rd)
        eR = 0.5 * vee_of_difference(RtRd, transposed=True)
        Od_b = np.einsum("nij,nj->ni", RtRd, Od)
        eW = Om - Od_b
        M = (-np.einsum("ij,nj->ni", J, self.kR * eR + self.kW * eW)
             + cross(Om, Om @ J.T)
             - np.einsum("ij,nj->ni", J, cross(Om, Od_b) - np.einsum("nij,nj->ni", RtRd, dOd)))
        W = np.empty((X.shape[0], 4))
        W[:, 0], W[:, 1:] = f, M
        return own_command(W, tilt_of(Rd))
