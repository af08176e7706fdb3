"""The SE(3) and LQR laws (mjquad.controllers.se3, .lqr) against plain numpy references written here from
their module docstrings, bit for bit: random states and references, N = 1 and N = 4 (position loop mixed),
several steps in a row (SE(3)'s backward differences, LQR's predicted actuator states), on the default plant
(motor lag) and on the Crazyflie 2.1 (actuator delay, a full inertia tensor).

The references form every quantity in the documented order with the obvious numpy calls (np.stack, np.cross,
np.linalg.norm, np.einsum, matmul); the controllers build their arrays with fewer calls but keep each sum
(einsum, matmul, norm) as the very same call on the same layout, so equality is exact (np.array_equal, and
byte for byte, which also compares the signs of zeros)."""
import dataclasses

import numpy as np
import pytest

from mjquad import DEFAULT_MODEL
from mjquad.controllers import LQRController, SE3Controller
from mjquad.controllers.contract import Command, own_command
from mjquad.controllers.se3 import cross, euler_of, hat, tilt_of, vee, vee_of_difference
from mjquad.plant import MujocoPlant
from mjquad.vehicle import state as S
from mjquad.vehicle.mixer import Mixer

CF21 = DEFAULT_MODEL.parent / "crazyflie21.xml"
MODELS = {"default": DEFAULT_MODEL, "crazyflie21": CF21}
DT = 0.002
E3 = np.array([0.0, 0.0, 1.0])


@pytest.fixture(scope="module", params=list(MODELS))
def params(request):
    return MujocoPlant(MODELS[request.param]).params


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal and of one dtype and shape, byte for byte (NaN where NaN, the sign of every zero)."""
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def _draw(rng: np.random.Generator, N: int, scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """A random state X (N, 12) near hover at 1 m (tilts to ~0.5 rad, yaw anywhere) and reference (N, 6, 3)."""
    X = np.zeros((N, 12))
    X[:, [S.PHI, S.THETA]] = rng.uniform(-0.5, 0.5, (N, 2)) * scale
    X[:, S.PSI] = rng.uniform(-np.pi, np.pi, N)
    X[:, [S.DPHI, S.DTHETA, S.DPSI]] = rng.normal(0.0, 1.0, (N, 3)) * scale
    X[:, [S.X, S.Y]] = rng.normal(0.0, 0.5, (N, 2)) * scale
    X[:, S.Z] = 1.0 + rng.normal(0.0, 0.2, N) * scale
    X[:, [S.DX, S.DY, S.DZ]] = rng.normal(0.0, 0.5, (N, 3)) * scale
    ref = rng.normal(0.0, 0.3, (N, 6, 3)) * scale
    ref[:, 3, 0] += 1.0
    return X, ref


# ------------------------------------------------------------------------------ the plain references
def _rotation(phi, theta, psi):
    """R = Rz(psi) Ry(theta) Rx(phi), written out (state.py's docstring)."""
    cf, sf, ct, st, cp, sp = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    return np.stack([np.stack([cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf], -1),
                     np.stack([sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf], -1),
                     np.stack([-st, ct * sf, ct * cf], -1)], -2)


def _euler_rates(phi, theta):
    """W with omega = W eta' (state.py)."""
    cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    o, z = np.ones_like(cf), np.zeros_like(cf)
    return np.stack([np.stack([o, z, -st], -1), np.stack([z, cf, sf * ct], -1), np.stack([z, -sf, cf * ct], -1)],
                    -2)


def _vee(M):
    return np.stack([M[..., 2, 1], M[..., 0, 2], M[..., 1, 0]], -1)


def _cross(a, b):
    """a x b row by row, each entry a_i b_j - a_j b_i (np.cross's own arithmetic may differ by an ulp)."""
    return np.stack([a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1], a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                     a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]], -1)


def _attitude(F, psi_d):
    """R_d = [b2 x b3, b2, b3], b3 = F / |F|, b2 = b3 x b1_c / |.|, b1_c = (cos psi_d, sin psi_d, 0)."""
    b3 = F / np.linalg.norm(F, axis=1, keepdims=True)
    b1c = np.stack([np.cos(psi_d), np.sin(psi_d), np.zeros_like(psi_d)], -1)
    b2 = _cross(b3, b1c)
    b2 = b2 / np.linalg.norm(b2, axis=1, keepdims=True)
    return np.stack([_cross(b2, b3), b2, b3], -1)


class PlainSE3:
    """se3.py's module docstring in plain numpy, for N vehicles with the controller's gains."""

    def __init__(self, ctrl: SE3Controller):
        self.c = ctrl
        self.R_prev, self.O_prev, self.samples = None, None, 0

    def __call__(self, X, ref):
        c, p, J = self.c, self.c.params, self.c.params.inertia
        N, dt, loop = X.shape[0], c.dt, c.position_loop
        R = _rotation(X[:, S.PHI], X[:, S.THETA], X[:, S.PSI])
        Om = np.einsum("nij,nj->ni", _euler_rates(X[:, S.PHI], X[:, S.THETA]), X[:, [S.DPHI, S.DTHETA, S.DPSI]])
        e_x = X[:, [S.X, S.Y, S.Z]] - ref[:, [4, 5, 3], 0]
        e_v = X[:, [S.DX, S.DY, S.DZ]] - ref[:, [4, 5, 3], 1]
        acc = ref[:, [4, 5, 3], 2]
        F = p.mass * (-c.kx * e_x - c.kv * e_v + p.g * E3 + acc)        # k_x = m kx, k_v = m kv
        psi_d = ref[:, 2, 0]
        Rd = _attitude(F, psi_d)
        f = np.einsum("ni,ni->n", F, R[:, :, 2])                         # f = F_d . R e3
        # Omega_d, Omega_d': backward differences of R_ff (thrust along m (g e3 + x_d''), heading psi_d)
        R_ff = _attitude(p.mass * (p.g * E3 + acc), psi_d)
        Od = np.zeros((N, 3))
        Od[:, 2] = ref[:, 2, 1]
        dOd = np.zeros((N, 3))
        dOd[:, 2] = ref[:, 2, 2]
        if self.samples >= 1:
            D = np.einsum("nji,njk->nik", self.R_prev, R_ff)
            Od = 0.5 * _vee(D - np.swapaxes(D, 1, 2)) / dt
            if self.samples >= 2:
                dOd = (Od - self.O_prev) / dt
        self.R_prev, self.O_prev, self.samples = R_ff, Od, self.samples + 1
        Od = Od.copy()
        off = ~loop
        if off.any():      # the steps: R_d from the reference's angles, Omega_d = W eta_d', the altitude hold
            eta, deta, ddeta = (ref[off][:, :3, i] for i in range(3))
            Rd[off] = _rotation(eta[:, 0], eta[:, 1], eta[:, 2])
            Wd = _euler_rates(eta[:, 0], eta[:, 1])
            Od[off] = np.einsum("nij,nj->ni", Wd, deta)
            dOd[off] = np.einsum("nij,nj->ni", Wd, ddeta)
            az = acc[off, 2] - c.kx[2] * e_x[off, 2] - c.kv[2] * e_v[off, 2]
            f[off] = p.mass * (p.g + az) / np.maximum(R[off, 2, 2], c.min_cos)
        RtRd = np.einsum("nji,njk->nik", R, Rd)
        eR = 0.5 * _vee(np.swapaxes(RtRd, 1, 2) - RtRd)                  # vee(R_d' R - R' R_d) / 2
        Od_b = np.einsum("nij,nj->ni", RtRd, Od)                         # R' R_d Omega_d
        eW = Om - Od_b
        M = (-np.einsum("ij,nj->ni", J, c.kR * eR + c.kW * eW) + _cross(Om, Om @ J.T)
             - np.einsum("ij,nj->ni", J, _cross(Om, Od_b) - np.einsum("nij,nj->ni", RtRd, dOd)))
        att = np.stack([np.arctan2(Rd[:, 2, 1], Rd[:, 2, 2]), -np.arcsin(np.clip(Rd[:, 2, 0], -1.0, 1.0))], -1)
        return np.concatenate([f[:, None], M], axis=1), att


def _wrap(a):
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)


def _tilt_for(ref_n, psi, g, tilt_max):
    """[phi_d, theta_d] of one vehicle: the thrust-vector inversion of §4.3 at heading psi, clipped."""
    c, s = np.cos(psi), np.sin(psi)
    ax, ay, az = ref_n[4, 2], ref_n[5, 2], ref_n[3, 2]
    af, al = ax * c + ay * s, -ax * s + ay * c
    th = np.arctan2(af, g + az)
    ph = np.arctan2(-al, np.sqrt(af * af + (g + az) * (g + az)))
    return min(tilt_max, max(-tilt_max, ph)), min(tilt_max, max(-tilt_max, th))


class PlainLQR:
    """lqr.py's law in plain numpy: dx = X - X_d (angles wrapped, x, y rotated into the heading frame), the
    predicted actuator states, W = W_ff - K dx, the thrust over max(cos phi cos theta, min_cos)."""

    def __init__(self, ctrl: LQRController):
        self.c = ctrl
        self.w_act = np.tile(ctrl.params.hover_commands, (ctrl.n_vehicles, 1))

    def __call__(self, X, ref):
        c, p = self.c, self.c.params
        N, loop = X.shape[0], c.position_loop
        Xd = np.zeros((N, 12))
        for k, (_, i) in enumerate(S.CHANNELS):
            Xd[:, i], Xd[:, i + 1] = ref[:, k, 0], ref[:, k, 1]
        for n in np.flatnonzero(loop):
            Xd[n, S.PHI], Xd[n, S.THETA] = _tilt_for(ref[n], X[n, S.PSI], p.g, c.tilt_max)
            Xd[n, S.DPHI] = Xd[n, S.DTHETA] = 0.0
        dx = X - Xd
        dx[:, [S.PHI, S.THETA, S.PSI]] = _wrap(dx[:, [S.PHI, S.THETA, S.PSI]])
        cp, sp = np.cos(X[:, S.PSI]), np.sin(X[:, S.PSI])
        for i, j in ((S.X, S.Y), (S.DX, S.DY)):
            dx[:, i], dx[:, j] = cp * dx[:, i] + sp * dx[:, j], -sp * dx[:, i] + cp * dx[:, j]
        tilt = np.maximum(np.cos(X[:, S.PHI]) * np.cos(X[:, S.THETA]), c.min_cos)
        T_ff = p.mass * (p.g + ref[:, 3, 2])
        W_ff = np.zeros((N, 4))
        W_ff[:, 0] = T_ff / tilt
        full = dx
        if c.design.augmented:
            full = np.concatenate([dx, self.w_act - W_ff @ Mixer(p).allocation_inverse.T], axis=1)
        K = np.where(loop[:, None, None], c.K[None], c.K_attitude[None])
        dW = -np.einsum("nij,nj->ni", K, full)
        W = W_ff + dW
        W[:, 0] = (T_ff + dW[:, 0]) / tilt
        return W, Xd[:, [S.PHI, S.THETA]]

    def observe(self, omegas):
        if self.c.design.augmented:
            decay = float(np.exp(-self.c.dt / self.c.params.motor_tau))
            self.w_act = decay * self.w_act + (1.0 - decay) * self.c.params.to_commands(omegas)


# ------------------------------------------------------------------------------ the tests
def _fly(ctrl, plain, N: int, loop, seed: int, steps: int = 6):
    """Both on the same random states and references for a few steps; each step's wrench and attitude
    reference byte for byte (LQR also observes the same random applied speeds)."""
    from mjquad.controllers.contract import Applied
    rng = np.random.default_rng(seed)
    ctrl.reset(N, dt=DT, position_loop=loop)
    for k in range(steps):
        X, ref = _draw(rng, N)
        cmd = ctrl.compute(k * DT, X, ref)
        W, att = plain(X, ref)
        assert type(cmd) is Command and cmd.kind == "wrench"
        assert _same(cmd.wrench, W), (k, cmd.wrench - W)
        assert _same(cmd.attitude_ref[:, :, 0], att) and np.isnan(cmd.attitude_ref[:, :, 1:]).all()
        if hasattr(plain, "observe"):
            om = ctrl.params.hover_speeds * rng.uniform(0.8, 1.2, (N, 4))
            ctrl.observe(Applied(k * DT, om, np.zeros((N, 4)), np.zeros(N, dtype=bool)))
            plain.observe(om)


LOOPS = {1: [True, False], 4: [True, False, np.array([True, False, True, False])]}


@pytest.mark.parametrize("N, loop", [(N, lp) for N, loops in LOOPS.items() for lp in loops],
                         ids=["1-loop", "1-steps", "4-loop", "4-steps", "4-mixed"])
@pytest.mark.parametrize("seed", [0, 1])
def test_se3_law_is_the_plain_formulas_bit_for_bit(params, N, loop, seed):
    ctrl = SE3Controller(params)
    ctrl.reset(N, dt=DT, position_loop=loop)
    _fly(ctrl, PlainSE3(ctrl), N, loop, seed)


@pytest.mark.parametrize("N, loop", [(N, lp) for N, loops in LOOPS.items() for lp in loops],
                         ids=["1-loop", "1-steps", "4-loop", "4-steps", "4-mixed"])
@pytest.mark.parametrize("ideal", [False, True])
def test_lqr_law_is_the_plain_formulas_bit_for_bit(params, N, loop, ideal):
    ctrl = LQRController(params, ideal=ideal)
    ctrl.reset(N, dt=DT, position_loop=loop)
    _fly(ctrl, PlainLQR(ctrl), N, loop, seed=N + 7 * ideal)


def test_one_vehicle_may_pass_unbatched_arrays_and_gets_the_same_command(params):
    """compute(t, X (12,), ref (6, 3)) is compute(t, X[None], ref[None]) byte for byte (a broadcast ref)."""
    rng = np.random.default_rng(3)
    for cls in (SE3Controller, LQRController):
        X, ref = _draw(rng, 1)
        a, b = cls(params), cls(params)
        ca, cb = a.compute(0.0, X[0], ref[0]), b.compute(0.0, X, ref)
        assert _same(ca.wrench, cb.wrench) and _same(ca.attitude_ref, cb.attitude_ref)


def test_own_command_is_the_checked_constructors_command():
    """own_command(W, att) is Command(wrench=W, attitude_ref=att) field for field, its arrays read-only."""
    rng = np.random.default_rng(4)
    W, att = rng.normal(size=(3, 4)), rng.normal(size=(3, 2))
    checked = Command(wrench=W.copy(), attitude_ref=att.copy())
    own = own_command(W, att)
    assert type(own) is Command and own.kind == "wrench" and own.n_vehicles == 3
    for f in dataclasses.fields(Command):
        a, b = getattr(checked, f.name), getattr(own, f.name)
        assert (a is None and b is None) or (_same(a, b) and not b.flags.writeable), f.name
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(own, "wrench", W)


def test_the_geometry_helpers_against_numpy():
    """hat, vee, cross, vee_of_difference, euler_of / tilt_of and state.rotation / euler_rate_matrix: the
    plain formulas (np.cross to the last ulp: its own arithmetic), on random batches."""
    rng = np.random.default_rng(5)
    a, b = rng.normal(size=(5, 3)), rng.normal(size=(5, 3))
    assert _same(cross(a, b), _cross(a, b))
    np.testing.assert_allclose(cross(a, b), np.cross(a, b), rtol=0, atol=1e-15)
    z = np.zeros(5)
    assert _same(hat(a), np.stack([np.stack([z, -a[:, 2], a[:, 1]], -1), np.stack([a[:, 2], z, -a[:, 0]], -1),
                                   np.stack([-a[:, 1], a[:, 0], z], -1)], -2))
    assert _same(vee(hat(a)), a)
    D = rng.normal(size=(5, 3, 3))
    assert _same(vee_of_difference(D), _vee(D - np.swapaxes(D, 1, 2)))
    ang = rng.uniform(-1.2, 1.2, (5, 3))
    R = _rotation(ang[:, 0], ang[:, 1], ang[:, 2])
    assert _same(S.rotation(ang[:, 0], ang[:, 1], ang[:, 2]), R)
    assert _same(S.euler_rate_matrix(ang[:, 0], ang[:, 1]), _euler_rates(ang[:, 0], ang[:, 1]))
    np.testing.assert_allclose(euler_of(R), ang, rtol=0, atol=1e-12)
    assert _same(tilt_of(R), euler_of(R)[:, :2])
    assert S.rotation(0.1, 0.2, 0.3).shape == (3, 3) and S.euler_rate_matrix(0.1, 0.2).shape == (3, 3)
    assert _same(S.rotation(0.1, 0.2, 0.3), _rotation(0.1, 0.2, 0.3))
    th = np.array([0.2, -0.4])                         # angles that broadcast: one rotation per theta
    assert _same(S.rotation(0.1, th, 0.3), np.stack([_rotation(0.1, t, 0.3) for t in th]))
    assert _same(S.euler_rate_matrix(0.1, th), np.stack([_euler_rates(0.1, t) for t in th]))
