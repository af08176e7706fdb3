"""The 12-state layout of the paper and its conversions to and from MuJoCo (the only place it is written).

X = [phi, dphi, theta, dtheta, psi, dpsi, z, dz, x, dx, y, dy] = [x1 .. x12] (MODEL_AND_CONTROL.md §2.4):
ZYX Euler angles (roll, pitch, yaw) in rad with their time derivatives in rad/s, and the ENU position of
the centre of mass in m with its world-frame velocity in m/s. Arrays carry any leading batch dimensions:
X has shape (..., 12).

MuJoCo's free joint stores qpos = [x, y, z, qw, qx, qy, qz] (quaternion body to world) and
qvel = [vx, vy, vz, p, q, r] with the angular part in the *body* frame (§2.1). Euler rates follow from
eta_dot = W^-1 omega.
"""
from __future__ import annotations

import numba
import numpy as np

PHI, DPHI, THETA, DTHETA, PSI, DPSI, Z, DZ, X, DX, Y, DY = range(12)
NAMES = ("phi", "dphi", "theta", "dtheta", "psi", "dpsi", "z", "dz", "x", "dx", "y", "dy")
UNITS = ("rad", "rad/s", "rad", "rad/s", "rad", "rad/s", "m", "m/s", "m", "m/s", "m", "m/s")
#: Tracked channels in the order used by references, metrics and gains: (name, position index).
CHANNELS = (("phi", PHI), ("theta", THETA), ("psi", PSI), ("z", Z), ("x", X), ("y", Y))
CHANNEL_NAMES = tuple(c for c, _ in CHANNELS)
CHANNEL_INDEX = np.array([i for _, i in CHANNELS])
CHANNEL_UNITS = ("rad", "rad", "rad", "m", "m", "m")
#: The inner channels (attitude and altitude): the gain pairs k1..k8, the Lyapunov functions, the fuzzy
#: multipliers and the GA cost, in this order.
INNER_CHANNELS = CHANNEL_NAMES[:4]
SIZE = 12


@numba.njit(cache=True, fastmath=False)
def _from_mujoco(qpos, qvel, out):
    """qpos (N, 7), qvel (N, 6) -> out (N, 12)."""
    for n in range(qpos.shape[0]):
        w, x, y, z = qpos[n, 3], qpos[n, 4], qpos[n, 5], qpos[n, 6]
        phi = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
        s = 2.0 * (w * y - z * x)
        s = min(1.0, max(-1.0, s))
        theta = np.arcsin(s)
        psi = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        p, q, r = qvel[n, 3], qvel[n, 4], qvel[n, 5]
        sf, cf = np.sin(phi), np.cos(phi)
        ct, tt = np.cos(theta), np.tan(theta)
        out[n, 0] = phi
        out[n, 1] = p + sf * tt * q + cf * tt * r
        out[n, 2] = theta
        out[n, 3] = cf * q - sf * r
        out[n, 4] = psi
        out[n, 5] = (sf * q + cf * r) / ct
        out[n, 6] = qpos[n, 2]
        out[n, 7] = qvel[n, 2]
        out[n, 8] = qpos[n, 0]
        out[n, 9] = qvel[n, 0]
        out[n, 10] = qpos[n, 1]
        out[n, 11] = qvel[n, 1]


@numba.njit(cache=True)
def _to_mujoco(X, qpos, qvel):
    """X (N, 12) -> qpos (N, 7), qvel (N, 6)."""
    for n in range(X.shape[0]):
        phi, theta, psi = X[n, 0], X[n, 2], X[n, 4]
        cf, sf = np.cos(0.5 * phi), np.sin(0.5 * phi)
        ct, st = np.cos(0.5 * theta), np.sin(0.5 * theta)
        cp, sp = np.cos(0.5 * psi), np.sin(0.5 * psi)
        qpos[n, 0], qpos[n, 1], qpos[n, 2] = X[n, 8], X[n, 10], X[n, 6]
        qpos[n, 3] = cf * ct * cp + sf * st * sp
        qpos[n, 4] = sf * ct * cp - cf * st * sp
        qpos[n, 5] = cf * st * cp + sf * ct * sp
        qpos[n, 6] = cf * ct * sp - sf * st * cp
        s1, c1 = np.sin(phi), np.cos(phi)
        s2, c2 = np.sin(theta), np.cos(theta)
        dphi, dth, dpsi = X[n, 1], X[n, 3], X[n, 5]
        qvel[n, 0], qvel[n, 1], qvel[n, 2] = X[n, 9], X[n, 11], X[n, 7]
        qvel[n, 3] = dphi - s2 * dpsi                 # omega = W eta_dot
        qvel[n, 4] = c1 * dth + s1 * c2 * dpsi
        qvel[n, 5] = -s1 * dth + c1 * c2 * dpsi


def from_mujoco(qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    """Paper state from free-joint coordinates.

    qpos: (..., 7) [x, y, z, qw, qx, qy, qz], m and unit quaternion.  qvel: (..., 6) [v world m/s, omega body
    rad/s].  Returns X: (..., 12).
    """
    qpos = np.asarray(qpos, dtype=float)
    qvel = np.asarray(qvel, dtype=float)
    lead = qpos.shape[:-1]
    out = np.empty(lead + (SIZE,))
    _from_mujoco(qpos.reshape(-1, 7), qvel.reshape(-1, 6), out.reshape(-1, SIZE))
    return out


def to_mujoco(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Free-joint (qpos (..., 7), qvel (..., 6)) from the paper state X (..., 12)."""
    X = np.asarray(X, dtype=float)
    lead = X.shape[:-1]
    qpos = np.empty(lead + (7,))
    qvel = np.empty(lead + (6,))
    _to_mujoco(X.reshape(-1, SIZE), qpos.reshape(-1, 7), qvel.reshape(-1, 6))
    return qpos, qvel


def rotation(phi, theta, psi) -> np.ndarray:
    """Body-to-world rotation R = Rz(psi) Ry(theta) Rx(phi) (§2.1, erratum E1), shape (..., 3, 3)."""
    return rotation_of_trig(np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi))


def rotation_of_trig(cf, sf, ct, st, cp, sp) -> np.ndarray:
    """:func:`rotation` from the cosines and sines of phi, theta, psi (arrays that broadcast to one shape (...)),
    for a caller that has them already: (..., 3, 3), the same numbers."""
    R = np.empty(np.broadcast(cf, ct, cp).shape + (3, 3), dtype=np.result_type(cf, ct, cp))
    cpst, spst = cp * st, sp * st
    R[..., 0, 0] = cp * ct
    R[..., 0, 1] = cpst * sf - sp * cf
    R[..., 0, 2] = cpst * cf + sp * sf
    R[..., 1, 0] = sp * ct
    R[..., 1, 1] = spst * sf + cp * cf
    R[..., 1, 2] = spst * cf - cp * sf
    R[..., 2, 0] = -st
    R[..., 2, 1] = ct * sf
    R[..., 2, 2] = ct * cf
    return R


def euler_rate_matrix(phi, theta) -> np.ndarray:
    """W with omega = W eta_dot (§2.1, erratum E2), shape (..., 3, 3)."""
    return euler_rate_matrix_of_trig(np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta))


def euler_rate_matrix_of_trig(cf, sf, ct, st) -> np.ndarray:
    """:func:`euler_rate_matrix` from the cosines and sines of phi and theta (arrays that broadcast to one shape
    (...)): (..., 3, 3), the same numbers."""
    W = np.zeros(np.broadcast(cf, ct).shape + (3, 3), dtype=np.result_type(cf, ct))
    W[..., 0, 0] = 1.0
    W[..., 0, 2] = -st
    W[..., 1, 1] = cf
    W[..., 1, 2] = sf * ct
    W[..., 2, 1] = -sf
    W[..., 2, 2] = cf * ct
    return W


def wrap_angle(a):
    """Wrap to (-pi, pi]."""
    return np.pi - np.mod(np.pi - np.asarray(a, dtype=float), 2.0 * np.pi)


def com_shift(qpos: np.ndarray, qvel: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R c, R (omega x c)) (N, 3) each, world frame: centre of mass minus body origin and its velocity, for
    free-joint qpos (N, 7), qvel (N, 6) (omega in the body frame) and the body-frame offset c (3,), m."""
    w, x, y, z = (qpos[:, i] for i in range(3, 7))
    R = np.empty((qpos.shape[0], 3, 3))
    R[:, 0] = np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=-1)
    R[:, 1] = np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=-1)
    R[:, 2] = np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1)
    return R @ c, np.einsum("nij,nj->ni", R, np.cross(qvel[:, 3:6], c))


def hover_state(z: float = 1.0) -> np.ndarray:
    """Level, at rest, at height z (m): the state of the model's 'hover' keyframe."""
    X = np.zeros(SIZE)
    X[Z] = z
    return X
