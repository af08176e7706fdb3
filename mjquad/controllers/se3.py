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

Implementation: the elementwise stretches of the law are compiled (numba), its sums (einsum, matmul, the norms'
add.reduce) and trigonometry are numpy's own calls on the arrays the plain formulas would make, so the law is
those formulas bit for bit (tests/test_fast_laws.py; the comment above :func:`_cross3` says why the sums stay).
"""
from __future__ import annotations

import numba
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
    return a.take(r1, 1) * b.take(r2, 1) - a.take(r2, 1) * b.take(r1, 1)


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
    return flat.take(a, 1) - flat.take(b, 1)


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


def desired_attitude(F: np.ndarray, psi_d: np.ndarray) -> np.ndarray:
    """R_d (N, 3, 3) = [b2 x b3, b2, b3] with b3 along the force F (N, 3) and b2 = b3 x b1_c / |.|, b1_c the
    heading psi_d (N,) (Lee et al. 2010, in ENU)."""
    F = np.asarray(F, dtype=float)
    return _attitudes(F, F * F, np.cos(psi_d), np.sin(psi_d))


# The law's elementwise stretches compiled (numba, no fast-math: each number is the one IEEE operation of the
# plain formulas on the same operands, no multiply-add fused). The sums (einsum, matmul, norm's add.reduce) and
# the trigonometry stay numpy's own calls on arrays of the plain formulas' layouts, because numpy's kernels sum
# three terms in an order (and with fused multiply-adds) that depends on the machine's SIMD and on the strides:
# measured here (AVX2), einsum("nij,nj->ni") gives (p0 + p2) + p1 and a (4, 3) @ (3, 3) matmul fused
# multiply-adds, so no hand loop reproduces them on every machine.
@numba.njit(cache=True)
def _cross3(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@numba.njit(cache=True)
def _forces(X, ref, trig, neg_kx, kv, g_e3, mass, R, W, F, F2, Fff, Fff2):
    """R = state.rotation and W = state.euler_rate_matrix (N, 3, 3) of X's attitude from trig (6, N) [cos phi,
    sin phi, cos theta, sin theta, cos psi, sin psi]; the force F = m (-kx e_x - kv e_v + g e3 + x_d'') and the
    feed-forward force Fff = m (g e3 + x_d'') (N, 3), with their squares F2, Fff2 (norm's x * x)."""
    for n in range(X.shape[0]):
        cf, sf, ct, st, cp, sp = trig[0, n], trig[1, n], trig[2, n], trig[3, n], trig[4, n], trig[5, n]
        cpst, spst = cp * st, sp * st
        R[n, 0, 0], R[n, 0, 1], R[n, 0, 2] = cp * ct, cpst * sf - sp * cf, cpst * cf + sp * sf
        R[n, 1, 0], R[n, 1, 1], R[n, 1, 2] = sp * ct, spst * sf + cp * cf, spst * cf - cp * sf
        R[n, 2, 0], R[n, 2, 1], R[n, 2, 2] = -st, ct * sf, ct * cf
        W[n, 0, 0], W[n, 0, 1], W[n, 0, 2] = 1.0, 0.0, -st
        W[n, 1, 0], W[n, 1, 1], W[n, 1, 2] = 0.0, cf, sf * ct
        W[n, 2, 0], W[n, 2, 1], W[n, 2, 2] = 0.0, -sf, cf * ct
        for i in range(3):
            c, q, v = (4, 5, 3)[i], (S.X, S.Y, S.Z)[i], (S.DX, S.DY, S.DZ)[i]
            acc = ref[n, c, 2]
            F[n, i] = mass * (neg_kx[i] * (X[n, q] - ref[n, c, 0]) - kv[i] * (X[n, v] - ref[n, c, 1]) + g_e3[i] + acc)
            Fff[n, i] = mass * (g_e3[i] + acc)
            F2[n, i] = F[n, i] * F[n, i]
            Fff2[n, i] = Fff[n, i] * Fff[n, i]


@numba.njit(cache=True)
def _headings(F, sq, cos_psi, sin_psi, b3, b2, b2sq):
    """b3 = F / sqrt(sq) (sq (N, 1): sum of F's squares) and b2 = b3 x b1_c (not yet unit) with its squares
    b2sq, b1_c = (cos psi_d, sin psi_d, 0), for the (N, 3) rows of F."""
    for n in range(F.shape[0]):
        r = np.sqrt(sq[n, 0])
        b3[n, 0], b3[n, 1], b3[n, 2] = F[n, 0] / r, F[n, 1] / r, F[n, 2] / r
        b2[n, 0], b2[n, 1], b2[n, 2] = _cross3(b3[n, 0], b3[n, 1], b3[n, 2], cos_psi[n], sin_psi[n], 0.0)
        for i in range(3):
            b2sq[n, i] = b2[n, i] * b2[n, i]


@numba.njit(cache=True)
def _frames(b3, b2, sq, Rd):
    """Rd (N, 3, 3) = [b2 x b3, b2, b3] with b2 made unit by sqrt(sq) (sq (N, 1): its sum of squares)."""
    for n in range(b3.shape[0]):
        r = np.sqrt(sq[n, 0])
        u0, u1, u2 = b2[n, 0] / r, b2[n, 1] / r, b2[n, 2] / r
        x0, x1, x2 = _cross3(u0, u1, u2, b3[n, 0], b3[n, 1], b3[n, 2])
        Rd[n, 0, 0], Rd[n, 1, 0], Rd[n, 2, 0] = x0, x1, x2
        Rd[n, 0, 1], Rd[n, 1, 1], Rd[n, 2, 1] = u0, u1, u2
        Rd[n, 0, 2], Rd[n, 1, 2], Rd[n, 2, 2] = b3[n, 0], b3[n, 1], b3[n, 2]


@numba.njit(cache=True)
def _attitude_errors(RtRd, Om, Od_b, kR, kW, G):
    """G = kR e_R + kW e_Om (N, 3): e_R = vee(RtRd' - RtRd) / 2 (RtRd = R' R_d), e_Om = Omega - Od_b."""
    for n in range(Om.shape[0]):
        e0 = 0.5 * (RtRd[n, 1, 2] - RtRd[n, 2, 1])
        e1 = 0.5 * (RtRd[n, 2, 0] - RtRd[n, 0, 2])
        e2 = 0.5 * (RtRd[n, 0, 1] - RtRd[n, 1, 0])
        G[n, 0] = kR[0] * e0 + kW[0] * (Om[n, 0] - Od_b[n, 0])
        G[n, 1] = kR[1] * e1 + kW[1] * (Om[n, 1] - Od_b[n, 1])
        G[n, 2] = kR[2] * e2 + kW[2] * (Om[n, 2] - Od_b[n, 2])


@numba.njit(cache=True)
def _gyroscopic(Om, OmJ, Od_b, RdOd, C, H):
    """C = Omega x (J Omega) and H = Omega x Od_b - RdOd (N, 3) (RdOd = R' R_d Omega_d')."""
    for n in range(Om.shape[0]):
        C[n, 0], C[n, 1], C[n, 2] = _cross3(Om[n, 0], Om[n, 1], Om[n, 2], OmJ[n, 0], OmJ[n, 1], OmJ[n, 2])
        h0, h1, h2 = _cross3(Om[n, 0], Om[n, 1], Om[n, 2], Od_b[n, 0], Od_b[n, 1], Od_b[n, 2])
        H[n, 0], H[n, 1], H[n, 2] = h0 - RdOd[n, 0], h1 - RdOd[n, 1], h2 - RdOd[n, 2]


def _strided(N: int) -> np.ndarray:
    """An empty (N, 3) array laid out as a[:, [i, j, k]] lays out its copy (rows strided by 8 bytes): the
    layout of the plain formulas' force, which einsum and add.reduce see."""
    return np.empty((3, N)).T


def _attitudes(F: np.ndarray, Fsq: np.ndarray, cos_psi: np.ndarray, sin_psi: np.ndarray) -> np.ndarray:
    """:func:`desired_attitude` of the force F (N, 3) (its squares Fsq) for the heading's cos_psi, sin_psi (N,)."""
    N = F.shape[0]
    b3, b2, b2sq, Rd = np.empty((N, 3)), np.empty((N, 3)), np.empty((N, 3)), np.empty((N, 3, 3))
    _headings(F, np.add.reduce(Fsq, axis=1, keepdims=True), cos_psi, sin_psi, b3, b2, b2sq)
    _frames(b3, b2, np.add.reduce(b2sq, axis=1, keepdims=True), Rd)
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
        N = X.shape[0]
        trig = np.empty((8, N))
        for k, (fn, i) in enumerate(((np.cos, S.PHI), (np.sin, S.PHI), (np.cos, S.THETA), (np.sin, S.THETA),
                                     (np.cos, S.PSI), (np.sin, S.PSI))):
            fn(X[:, i], out=trig[k])
        np.cos(ref[:, 2, 0], out=trig[6])
        np.sin(ref[:, 2, 0], out=trig[7])
        R, Wr = np.empty((N, 3, 3)), np.empty((N, 3, 3))
        F, Fsq, Fff, Fffsq = _strided(N), _strided(N), _strided(N), _strided(N)
        _forces(X, ref, trig, self._neg_kx, self.kv, self._g_e3, p.mass, R, Wr, F, Fsq, Fff, Fffsq)
        Om = np.einsum("nij,nj->ni", Wr, X[:, _RATES])
        # trajectories: the force to supply and the attitude that points the thrust along it
        Rd = _attitudes(F, Fsq, trig[6], trig[7])
        f = np.einsum("ni,ni->n", F, R[:, :, 2])
        Od, dOd = self._feedforward(_attitudes(Fff, Fffsq, trig[6], trig[7]), ref)
        # steps: the reference attitude, the thrust holding the altitude
        if not loop.all():
            off = ~loop
            eta, deta, ddeta = (ref[off][:, :3, i] for i in range(3))
            Rd[off] = S.rotation(eta[:, 0], eta[:, 1], eta[:, 2])
            Wd = S.euler_rate_matrix(eta[:, 0], eta[:, 1])
            Od[off] = np.einsum("nij,nj->ni", Wd, deta)
            dOd[off] = np.einsum("nij,nj->ni", Wd, ddeta)
            az = (ref[off, 3, 2] - self.kx[2] * (X[off, S.Z] - ref[off, 3, 0])
                  - self.kv[2] * (X[off, S.DZ] - ref[off, 3, 1]))
            f[off] = p.mass * (p.g + az) / np.maximum(R[off, 2, 2], self.min_cos)
        RtRd = np.einsum("nji,njk->nik", R, Rd)
        Od_b = np.einsum("nij,nj->ni", RtRd, Od)
        G, C, H, W = np.empty((N, 3)), np.empty((N, 3)), np.empty((N, 3)), np.empty((N, 4))
        _attitude_errors(RtRd, Om, Od_b, self.kR, self.kW, G)
        JG = np.einsum("ij,nj->ni", J, G)
        _gyroscopic(Om, Om @ J.T, Od_b, np.einsum("nij,nj->ni", RtRd, dOd), C, H)
        W[:, 0], W[:, 1:] = f, (-JG + C) - np.einsum("ij,nj->ni", J, H)      # f, -J G + C - J H
        return own_command(W, tilt_of(Rd))
