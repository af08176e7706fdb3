"""Controllers against MODEL_AND_CONTROL.md §4 and §5, written from the spec (the code is what is tested).

Oracles: the laws of §4.2 and §5 re-derived here in a few lines of NumPy (`spec_inputs`), the
back-stepping == IOFL identity (c1, c0) = (ka + kb, 1 + ka kb), the closed forms of §8 (U2(0) of the roll
unit step, the critically damped command filter), and the geometry of the outer loop's thrust-vector
inversion (§4.3). A vehicle with Ixx != Iyy is used where it matters, so that a1..a5 and b1 != b2 are all
distinct and a swapped coefficient cannot hide (the default vehicle has a5 = 0, a2 = a4, b1 = b2).
"""
import numpy as np
import pytest

from mjquad.controllers import CONTROLLERS, BacksteppingController, Command, IOFLController
from mjquad.controllers import kernel as K
from mjquad.controllers.contract import Applied
from mjquad.controllers.position import attitude_command, command_filter
from mjquad.errors import InputError
from mjquad.factory import is_builtin
from mjquad.vehicle import state as S
from mjquad.vehicle.mixer import Mixer

DT = 0.002          # control period used for the direct controller calls, s
RNG_SEED = 20240611

#: The compiled built-in laws (the registry's other entries, e.g. LQR and SE(3), have their own tests).
COMPILED = sorted(n for n in CONTROLLERS if is_builtin(n))


def plain(name, params, **options):
    """The controller ``name`` with its plain law: integral back-stepping with zero integral gains (the
    identity ki = 0 -> back-stepping, checked by the spec tests that use this)."""
    if name == "integral-backstepping":
        options["integral_gains"] = np.zeros(6)
    return CONTROLLERS[name](params, **options)


# ------------------------------------------------------------------------------------- the spec, in NumPy
def wrap(a):
    """Angle to (-pi, pi], written independently of the package (complex argument)."""
    w = np.angle(np.exp(1j * np.asarray(a, dtype=float)))
    return np.where(w <= -np.pi, w + 2 * np.pi, w)


def spec_virtual(form, ka, kb, e, ed, rdd):
    """v of one channel: §4.2 (form "bs", gains ka, kb) or §5 (form "iofl", gains c1, c0); e = xd - x."""
    if form == "bs":
        z1 = e
        z2 = -ed - ka * z1                      # z2 = x' - xd' - ka z1
        return z1 - kb * z2 + rdd + ka * ed
    return rdd + ka * ed + kb * e               # nu = yd'' + c1 (yd' - y') + c0 (yd - y)


def spec_inputs(form, X, ref, k, p, omega_r):
    """U (N, 4) of §4.2 / §5 with the attitude reference taken from ref (position loop off).

    X (N, 12), ref (N, 6, 3), k (8,) channel pairs, p QuadParams, omega_r (N,) rad/s of the previous sample.
    """
    v = []
    for c, (pos, wrapped) in enumerate(((S.PHI, False), (S.THETA, False), (S.PSI, True), (S.Z, False))):
        e = ref[:, c, 0] - X[:, pos]
        v.append(spec_virtual(form, k[2 * c], k[2 * c + 1], wrap(e) if wrapped else e,
                              ref[:, c, 1] - X[:, pos + 1], ref[:, c, 2]))
    x1, x2, x3, x4, x6 = (X[:, i] for i in (S.PHI, S.DPHI, S.THETA, S.DTHETA, S.DPSI))
    U = np.empty((X.shape[0], 4))
    U[:, 1] = (v[0] - p.a1 * x4 * x6 + p.a2 * x4 * omega_r) / p.b1
    U[:, 2] = (v[1] - p.a3 * x2 * x6 - p.a4 * x2 * omega_r) / p.b2
    U[:, 3] = (v[2] - p.a5 * x2 * x4) / p.b3
    U[:, 0] = p.mass * (p.g + v[3]) / np.maximum(np.cos(x1) * np.cos(x3), 0.2)
    return U


def iofl_pairs(k):
    """(c1, c0) = (ka + kb, 1 + ka kb) per channel (§5), computed here from the spec."""
    k = np.asarray(k, dtype=float)
    return np.ravel(np.column_stack([k[0::2] + k[1::2], 1.0 + k[0::2] * k[1::2]]))


class _Stepper:
    """One control step as simulate takes it: compute the Command, mix its wrench (Mixer of the vehicle),
    hand the applied speeds back through observe. Returns the paper's U (the shape of X: (4,) or (N, 4));
    the last mix result is kept in ``.mix``."""

    mix = None

    def __call__(self, ctrl, t, X, ref):
        cmd = ctrl.compute(t, X, ref)
        assert isinstance(cmd, Command) and cmd.rotor_speeds is None
        mixer = Mixer(ctrl.params)
        res = mixer.mix(cmd.wrench)
        ctrl.observe(Applied(t=t, rotor_speeds=res.omegas, wrench=res.applied, saturated=res.saturated))
        self.mix = res
        U = mixer.to_inputs(cmd.wrench)
        return U[0] if np.ndim(X) == 1 else U


fly_step = _Stepper()


def omega_r_of(omegas):
    """Omega_r = -O1 + O2 - O3 + O4 (erratum E10), rad/s."""
    return -omegas[..., 0] + omegas[..., 1] - omegas[..., 2] + omegas[..., 3]


def assert_columns_close(a, b, rel):
    """a == b column by column to rel times the column's largest magnitude (U1..U4 differ in scale)."""
    scale = np.maximum(np.abs(b).max(axis=0), 1e-300)
    err = np.abs(a - b).max(axis=0) / scale
    assert np.all(err <= rel), f"relative column errors {err} above {rel}"


def random_flight_states(rng, n):
    """n random states X (n, 12) and references (n, 6, 3) within the flight envelope (tilt <= 0.6 rad)."""
    X = np.zeros((n, 12))
    X[:, [S.PHI, S.THETA]] = rng.uniform(-0.6, 0.6, (n, 2))
    X[:, S.PSI] = rng.uniform(-np.pi, np.pi, n)
    X[:, [S.DPHI, S.DTHETA, S.DPSI]] = rng.uniform(-2.0, 2.0, (n, 3))
    X[:, S.Z] = rng.uniform(0.5, 2.0, n)
    X[:, [S.X, S.Y]] = rng.uniform(-1.0, 1.0, (n, 2))
    X[:, [S.DZ, S.DX, S.DY]] = rng.uniform(-1.0, 1.0, (n, 3))
    ref = np.zeros((n, 6, 3))
    ref[:, :2, 0] = rng.uniform(-0.5, 0.5, (n, 2))
    ref[:, 2, 0] = rng.uniform(-3 * np.pi, 3 * np.pi, n)          # continuous yaw, wraps in the error
    ref[:, 3, 0] = rng.uniform(0.5, 2.0, n)
    ref[:, 4:, 0] = rng.uniform(-1.0, 1.0, (n, 2))
    ref[:, :, 1] = rng.uniform(-1.0, 1.0, (n, 6))
    ref[:, :, 2] = rng.uniform(-2.0, 2.0, (n, 6))
    return X, ref


def hover_ref(z=1.0):
    ref = np.zeros((6, 3))
    ref[3, 0] = z
    return ref


@pytest.fixture(scope="module")
def skewed(params):
    """A vehicle with Ixx != Iyy != Izz: every a_i distinct and nonzero, b1 != b2."""
    return params.replace(Ixx=6.0e-3, Iyy=8.5e-3, Izz=1.3e-2)


def test_skewed_vehicle_separates_the_coefficients(skewed):
    a = [skewed.a1, skewed.a2, skewed.a3, skewed.a4, skewed.a5]
    assert len({round(x, 12) for x in a}) == 5 and min(abs(x) for x in a) > 1e-3
    assert skewed.b1 != skewed.b2


# -------------------------------------------------------------------------------- laws of §4.2 and §5
@pytest.mark.parametrize("form", ["bs", "iofl"])
def test_laws_match_the_spec_on_random_states(skewed, form):
    """Two samples per vehicle, so the second uses a nonzero Omega_r of the first (E29)."""
    rng = np.random.default_rng(RNG_SEED)
    n = 64
    mixer = Mixer(skewed)
    for _ in range(3):
        k_bs = rng.uniform(0.5, 10.0, 8)
        k = k_bs if form == "bs" else iofl_pairs(k_bs)
        cls = BacksteppingController if form == "bs" else IOFLController
        ctrl = cls(skewed, k)
        ctrl.reset(n, dt=DT, position_loop=False)
        X1, r1 = random_flight_states(rng, n)
        X2, r2 = random_flight_states(rng, n)
        # the sample before the first: level hover, Omega_r = 0 (to rounding: equal rotor speeds)
        H = np.zeros((n, 12))
        H[:, S.Z] = 1.0
        fly_step(ctrl, 0.0, H, np.broadcast_to(hover_ref(), (n, 6, 3)))
        wr0 = ctrl.omega_r.copy()
        assert np.abs(wr0).max() < 1e-9
        U1 = fly_step(ctrl, DT, X1, r1)
        assert_columns_close(U1, spec_inputs(form, X1, r1, k, skewed, wr0), 1e-12)
        wr = omega_r_of(mixer.speeds(U1).omegas)
        np.testing.assert_allclose(ctrl.omega_r, wr, rtol=1e-12, atol=1e-9)
        assert np.abs(wr).max() > 50.0          # the gyroscopic terms are exercised
        U2 = fly_step(ctrl, 2 * DT, X2, r2)
        assert_columns_close(U2, spec_inputs(form, X2, r2, k, skewed, wr), 1e-12)


def test_backstepping_equals_iofl_on_random_states(skewed):
    """§5: back-stepping (ka, kb) == IOFL (ka + kb, 1 + ka kb), to machine precision, incl. Omega_r."""
    rng = np.random.default_rng(RNG_SEED + 1)
    n = 128
    for _ in range(5):
        k = rng.uniform(0.1, 30.0, 8)
        bs = BacksteppingController(skewed, k)
        io = IOFLController(skewed, iofl_pairs(k))
        io2 = IOFLController.from_backstepping(skewed, k)
        for c in (bs, io, io2):
            c.reset(n, dt=DT, position_loop=False)
        for step in range(3):
            X, r = random_flight_states(rng, n)
            Ub = fly_step(bs, step * DT, X, r)
            assert_columns_close(fly_step(io, step * DT, X, r), Ub, 1e-12)
            assert_columns_close(fly_step(io2, step * DT, X, r), Ub, 1e-12)
            np.testing.assert_allclose(io.omega_r, bs.omega_r, rtol=1e-12, atol=1e-9)


def test_equivalence_also_through_the_position_loop(params):
    """The outer x/y loop in both forms (position gains mapped the same way) gives the same U."""
    rng = np.random.default_rng(RNG_SEED + 2)
    n = 64
    k, kp = rng.uniform(1.0, 8.0, 8), rng.uniform(0.5, 2.0, 4)
    bs = BacksteppingController(params, k, position_gains=kp)
    io = IOFLController(params, iofl_pairs(k), position_gains=iofl_pairs(kp))
    for c in (bs, io):
        c.reset(n, dt=DT, position_loop=True)
    for step in range(20):            # the command filter carries state across samples
        X, r = random_flight_states(rng, n)
        assert_columns_close(fly_step(io, step * DT, X, r), fly_step(bs, step * DT, X, r), 1e-11)


# ---------------------------------------------------------------------------------- pinned internals
def test_roll_unit_step_initial_U2(params):
    """§8: U2(0) = (1 + k1 k2) / b1 = 0.55435 N for the roll unit step from rest with (4, 4)."""
    ctrl = BacksteppingController(params, (4.0, 4.0, 4.0, 4.0, 3.0, 3.0, 2.0, 2.0))
    ctrl.reset(1, dt=DT, position_loop=False)
    X = np.zeros(12)
    X[S.Z] = 1.0
    ref = hover_ref()
    ref[0, 0] = 1.0
    U = fly_step(ctrl, 0.0, X, ref)
    assert U[1] == pytest.approx(17.0 / params.b1, rel=1e-14)
    assert U[1] == pytest.approx(0.55435, abs=5e-6)
    assert U[0] == pytest.approx(params.mass * params.g, rel=1e-14)
    assert U[2] == 0.0 and U[3] == 0.0


@pytest.mark.parametrize("name", COMPILED)
def test_thrust_guard_E30(params, name):
    """U1 = m (g + v4) / max(cos phi cos theta, 0.2): with v4 = 0, U1 = m g / max(c, 0.2)."""
    ctrl = CONTROLLERS[name](params)
    mg = params.mass * params.g
    for phi, theta in ((0.0, 0.0), (1.0, 0.5), (1.4, 0.5), (1.2, 1.2), (2.0, 0.0), (np.pi, 0.0)):
        ctrl.reset(1, dt=DT, position_loop=False)
        X = np.zeros(12)
        X[S.Z], X[S.PHI], X[S.THETA] = 1.0, phi, theta
        c = np.cos(phi) * np.cos(theta)
        U = fly_step(ctrl, 0.0, X, hover_ref())       # z on its reference at rest: v4 = 0
        assert U[0] == pytest.approx(mg / max(c, 0.2), rel=1e-13), (phi, theta, c)
        assert np.isfinite(U).all()


@pytest.mark.parametrize("name", COMPILED)
def test_yaw_error_is_wrapped(params, name):
    """psi_d = pi - 0.1 seen from psi = -pi + 0.1 is an error of -0.2 rad, not 2 pi - 0.2."""
    ctrl = CONTROLLERS[name](params)

    def U4(psi_d, psi):
        ctrl.reset(1, dt=DT, position_loop=False)
        X = np.zeros(12)
        X[S.Z], X[S.PSI] = 1.0, psi
        ref = hover_ref()
        ref[2, 0] = psi_d
        return fly_step(ctrl, 0.0, X, ref)[3]

    across = U4(np.pi - 0.1, -np.pi + 0.1)
    plain = U4(0.1, 0.3)                     # the same error, -0.2 rad, away from the cut
    assert across == pytest.approx(plain, rel=1e-9)
    assert U4(np.pi - 0.1 + 4 * np.pi, -np.pi + 0.1) == pytest.approx(plain, rel=1e-9)
    # at rest the law is U4 = c0 e / b3 with c0 = 1 + k5 k6 (back-stepping) or c0 (IOFL); integral
    # back-stepping adds ki_psi (its integral is still 0 at the first step)
    g = np.asarray(ctrl.gains, dtype=float)
    c0 = 1.0 + g[4] * g[5] + ctrl.integral_gains[2] if ctrl.form == 0 else g[5]
    assert plain == pytest.approx(c0 * -0.2 / params.b3, rel=1e-12)


def test_previous_omega_r_in_U2_U3_E29(params):
    """U2 and U3 use Omega_r of the previous sample: they change by a2 x4 Omega_r / b1 and -a4 x2 Omega_r / b2."""
    k = (4.0, 4.0, 4.0, 4.0, 3.0, 3.0, 2.0, 2.0)
    hover = np.zeros(12)
    hover[S.Z] = 1.0
    yawing = hover_ref()
    yawing[2, 0] = 0.5                          # a yaw error: rotors 1, 3 up, 2, 4 down, Omega_r < 0
    X = hover.copy()
    X[S.DPHI], X[S.DTHETA] = -0.8, 1.5           # roll and pitch rates

    a = BacksteppingController(params, k)
    a.reset(1, dt=DT, position_loop=False)
    U_prev = fly_step(a, 0.0, hover, yawing)
    wr = omega_r_of(Mixer(params).speeds(U_prev).omegas)
    assert wr < -100.0
    assert a.omega_r[0] == pytest.approx(wr, rel=1e-12)
    Ua = fly_step(a, DT, X, hover_ref())

    b = BacksteppingController(params, k)
    b.reset(1, dt=DT, position_loop=False)
    fly_step(b, 0.0, hover, hover_ref())          # previous sample at hover: Omega_r = 0 (to rounding)
    wr_b = b.omega_r[0]
    assert abs(wr_b) < 1e-9
    Ub = fly_step(b, DT, X, hover_ref())

    assert Ua[1] - Ub[1] == pytest.approx(params.a2 * X[S.DTHETA] * (wr - wr_b) / params.b1, rel=1e-9)
    assert Ua[2] - Ub[2] == pytest.approx(-params.a4 * X[S.DPHI] * (wr - wr_b) / params.b2, rel=1e-9)
    assert abs(Ua[1] - Ub[1]) > 1e-3             # the term is not negligible here
    assert Ua[0] == pytest.approx(Ub[0], rel=1e-14) and Ua[3] == pytest.approx(Ub[3], rel=1e-14, abs=1e-18)


# ------------------------------------------------------------------------------------ outer loop §4.3
def test_thrust_vector_inversion_is_exact():
    """R(phi_d, theta_d, psi) e3 is parallel to (a_x, a_y, g + a_z) (no clipping)."""
    rng = np.random.default_rng(RNG_SEED + 3)
    g = 9.81
    for _ in range(200):
        ax, ay = rng.uniform(-6.0, 6.0, 2)
        az = rng.uniform(-5.0, 8.0)
        psi = rng.uniform(-np.pi, np.pi)
        phd, thd = attitude_command(ax, ay, az, psi, g, 1.5)
        a = np.array([ax, ay, g + az])
        np.testing.assert_allclose(S.rotation(phd, thd, psi)[:, 2] * np.linalg.norm(a), a, rtol=0, atol=1e-12)


def test_thrust_vector_inversion_small_angles():
    """theta_d ~ (ax c psi + ay s psi)/g, phi_d ~ (ax s psi - ay c psi)/g for |a| << g (error O((a/g)^2))."""
    rng = np.random.default_rng(RNG_SEED + 4)
    g = 9.81
    for _ in range(100):
        ax, ay = rng.uniform(-0.1, 0.1, 2)
        psi = rng.uniform(-np.pi, np.pi)
        phd, thd = attitude_command(ax, ay, 0.0, psi, g, 0.5)
        c, s = np.cos(psi), np.sin(psi)
        assert thd == pytest.approx((ax * c + ay * s) / g, rel=2e-4, abs=1e-12)
        assert phd == pytest.approx((ax * s - ay * c) / g, rel=2e-4, abs=1e-12)


def test_attitude_command_clipped():
    for ax, ay in ((100.0, 0.0), (0.0, -100.0), (-80.0, 90.0)):
        phd, thd = attitude_command(ax, ay, 0.0, 0.3, 9.81, 0.5)
        assert max(abs(phd), abs(thd)) == pytest.approx(0.5, abs=1e-15)
        assert abs(phd) <= 0.5 and abs(thd) <= 0.5


@pytest.mark.parametrize("name", COMPILED)
def test_position_loop_delivers_the_virtual_acceleration(params, name):
    """With phi = phi_d and theta = theta_d, U1 gives m ||(a_x, a_y, g + a_z)|| along the commanded
    direction (§4.3); the command is the exact inversion of the position laws (filter off)."""
    rng = np.random.default_rng(RNG_SEED + 5)
    ctrl = plain(name, params, filter_omega=None)
    form = "bs" if ctrl.form == 0 else "iofl"
    kz = np.asarray(ctrl.gains, dtype=float)[6:8]
    kxy = np.asarray(ctrl.position_gains, dtype=float)
    checked = 0
    for _ in range(40):
        X, r = random_flight_states(rng, 1)
        X, r = X[0], r[0]
        ax = spec_virtual(form, kxy[0], kxy[1], r[4, 0] - X[S.X], r[4, 1] - X[S.DX], r[4, 2])
        ay = spec_virtual(form, kxy[2], kxy[3], r[5, 0] - X[S.Y], r[5, 1] - X[S.DY], r[5, 2])
        az = spec_virtual(form, kz[0], kz[1], r[3, 0] - X[S.Z], r[3, 1] - X[S.DZ], r[3, 2])
        psi = X[S.PSI]
        af, al = ax * np.cos(psi) + ay * np.sin(psi), -ax * np.sin(psi) + ay * np.cos(psi)
        thd = np.arctan2(af, params.g + az)
        phd = np.arctan2(-al, np.hypot(af, params.g + az))
        if max(abs(phd), abs(thd)) >= 0.5:          # the clip is tested elsewhere
            continue
        X[S.PHI], X[S.THETA] = phd, thd
        ctrl.reset(1, dt=DT, position_loop=True)
        U = fly_step(ctrl, 0.0, X, r)
        used = ctrl.last[0, K.OUT_REF:K.OUT_REF + 6]
        np.testing.assert_allclose(used[[0, 3]], [phd, thd], rtol=0, atol=1e-12)
        np.testing.assert_allclose(used[[1, 2, 4, 5]], 0.0, atol=0)      # no filter: derivatives 0
        thrust = S.rotation(X[S.PHI], X[S.THETA], psi)[:, 2] * U[0]
        np.testing.assert_allclose(thrust, params.mass * np.array([ax, ay, params.g + az]), rtol=0, atol=1e-11)
        checked += 1
    assert checked >= 20


@pytest.mark.parametrize("name", COMPILED)
def test_without_filter_the_command_is_used_at_once(params, name):
    """filter_omega=None: (phi_f, theta_f) = (phi_d, theta_d) of the same sample, derivatives 0 (§4.3 fallback)."""
    rng = np.random.default_rng(RNG_SEED + 8)
    ctrl = plain(name, params, filter_omega=None)
    ctrl.reset(1, dt=DT, position_loop=True)
    kxy = np.asarray(ctrl.position_gains, dtype=float)
    form = "bs" if ctrl.form == 0 else "iofl"
    X = np.zeros(12)
    X[S.Z] = 1.0
    for i in range(4):
        X[S.X], X[S.Y] = rng.uniform(-0.3, 0.3, 2)
        fly_step(ctrl, i * DT, X, hover_ref())
        ax = spec_virtual(form, kxy[0], kxy[1], -X[S.X], 0.0, 0.0)
        ay = spec_virtual(form, kxy[2], kxy[3], -X[S.Y], 0.0, 0.0)
        expected = attitude_command(ax, ay, 0.0, 0.0, params.g, 0.5)
        used = ctrl.last[0, K.OUT_REF:K.OUT_REF + 6]
        np.testing.assert_allclose(used[[0, 3]], expected, rtol=0, atol=1e-14, err_msg=f"sample {i}")


def critically_damped_step(omega, t):
    """Unit step response of x'' = w^2 (1 - x) - 2 w x' from rest: 1 - (1 + w t) e^{-w t}, and its rate."""
    return 1.0 - (1.0 + omega * t) * np.exp(-omega * t), omega * omega * t * np.exp(-omega * t)


def test_command_filter_discretisation_is_exact():
    omega, dt = 30.0, 0.002
    Phi, Gam = command_filter(omega, 1.0, dt)
    x = np.zeros(2)
    t = np.arange(400) * dt
    out = np.empty((400, 2))
    for i in range(400):
        out[i] = x
        x = Phi @ x + Gam * 1.0
    y, yd = critically_damped_step(omega, t)
    np.testing.assert_allclose(out[:, 0], y, rtol=0, atol=1e-12)
    np.testing.assert_allclose(out[:, 1], yd, rtol=0, atol=1e-10)


@pytest.mark.parametrize("name", COMPILED)
def test_command_filter_is_critically_damped_in_the_loop(params, name):
    """A step of theta_d through the controller's filter (omega_f = 30 rad/s): no overshoot, monotone,
    0.95 reached at w t = 4.744 (1 - (1 + w t) e^{-w t} = 0.95), the closed form at every sample."""
    ctrl = plain(name, params)
    wf = 30.0
    ctrl.reset(1, dt=DT, position_loop=True)
    X = np.zeros(12)
    X[S.Z] = 1.0
    fly_step(ctrl, 0.0, X, hover_ref())                    # command 0 at the first sample
    X[S.X] = -0.05                                       # then a constant x error: constant theta_d
    kxy = np.asarray(ctrl.position_gains, dtype=float)
    form = "bs" if ctrl.form == 0 else "iofl"
    ax = spec_virtual(form, kxy[0], kxy[1], 0.05, 0.0, 0.0)
    thd = np.arctan2(ax, params.g)
    n = 150
    th = np.empty((n, 3))
    ph = np.empty(n)
    for i in range(n):
        fly_step(ctrl, (i + 1) * DT, X, hover_ref())
        th[i] = ctrl.last[0, K.OUT_REF + 3:K.OUT_REF + 6]
        ph[i] = ctrl.last[0, K.OUT_REF]
    y = th[:, 0] / thd
    assert np.all(np.abs(ph) < 1e-15)
    assert y.max() <= 1.0 + 1e-12 and np.all(np.diff(y) >= -1e-15)
    # the filter may emit its output before or after advancing with the new command: allow both
    best = min(np.abs(y - critically_damped_step(wf, (np.arange(n) + s) * DT)[0]).max() for s in (0, 1))
    assert best < 1e-9
    t95 = (np.argmax(y >= 0.95)) * DT
    assert 4.744 / wf - DT <= t95 <= 4.744 / wf + 2 * DT
    # the derivatives handed to the inner loop are those of the filter: x'' = w^2 (u - x) - 2 w x'
    np.testing.assert_allclose(th[:, 2], wf ** 2 * (thd - th[:, 0]) - 2 * wf * th[:, 1], rtol=0, atol=1e-9)


# ------------------------------------------------------------------------------ contract, every controller
@pytest.mark.parametrize("position_loop", [True, False])
@pytest.mark.parametrize("name", COMPILED)
def test_hover_is_an_equilibrium(params, name, position_loop):
    ctrl = CONTROLLERS[name](params)
    ctrl.reset(1, dt=DT, position_loop=position_loop)
    X = np.zeros(12)
    X[S.Z] = 1.0
    for i in range(3):
        U = fly_step(ctrl, i * DT, X, hover_ref())
        np.testing.assert_allclose(U, [params.mass * params.g, 0.0, 0.0, 0.0], rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(fly_step.mix.omegas[0], params.hover_speed, rtol=1e-14)
        assert not fly_step.mix.saturated[0]
        assert abs(ctrl.omega_r[0]) < 1e-9


@pytest.mark.parametrize("name", COMPILED)
def test_outputs_finite_and_shapes(params, name):
    rng = np.random.default_rng(RNG_SEED + 6)
    ctrl = CONTROLLERS[name](params)
    X, r = random_flight_states(rng, 32)
    X[:5, S.PHI] = [1.3, -1.3, 1.5, 2.5, np.pi]            # far outside the envelope: still finite
    ctrl.reset(32, dt=DT, position_loop=True)
    U = fly_step(ctrl, 0.0, X, r)
    assert U.shape == (32, 4) and np.isfinite(U).all()
    assert np.isfinite(ctrl.last[:, :K.OUT_UA]).all() and np.isfinite(ctrl.last[:, K.OUT_GAINS:]).all()
    om = fly_step.mix.omegas
    assert np.all(om >= 0.0) and np.all(om <= params.omega_max * (1 + 1e-12))
    ctrl.reset(1, dt=DT)
    assert fly_step(ctrl, 0.0, X[0], r[0]).shape == (4,)


@pytest.mark.parametrize("bad", [(1.0,) * 7, (1.0,) * 9, (1.0,) * 7 + (-1.0,), (1.0,) * 7 + (0.0,),
                                 (1.0,) * 7 + (float("nan"),), "fast"])
@pytest.mark.parametrize("name", COMPILED)
def test_bad_gains_rejected(params, name, bad):
    with pytest.raises(InputError):
        CONTROLLERS[name](params, bad)


def test_per_vehicle_gains_equal_single_controllers(params):
    """Gains may be (N, 8): one controller for a batch equals N controllers with one row each."""
    rng = np.random.default_rng(RNG_SEED + 7)
    G = rng.uniform(1.0, 8.0, (3, 8))
    X, r = random_flight_states(rng, 3)
    batch = BacksteppingController(params, G)
    batch.reset(3, dt=DT, position_loop=False)
    Ub = fly_step(batch, 0.0, X, r)
    for i in range(3):
        one = BacksteppingController(params, G[i])
        one.reset(1, dt=DT, position_loop=False)
        np.testing.assert_array_equal(Ub[i], fly_step(one, 0.0, X[i], r[i]))
