"""Estimation: the EKF against a plain numpy transcription of its equations, and on a synthetic flight within
its own covariance (NEES in the chi-square band over independent runs); the complementary filter against
its raw inputs; the estimator contract from outside with a plain-numpy estimator; every built-in estimator
through the loop."""
import dataclasses

import numpy as np
import pytest
from scipy.stats import chi2

from mjquad import MujocoPlant, get_scenario, simulate
from mjquad.controllers import BacksteppingController
from mjquad.errors import InputError
from mjquad.estimation import ESTIMATORS, ComplementaryFilter, ErrorStateEKF, EstimatorError, make_estimator
from mjquad.estimation import ekf_kernel as K
from mjquad.estimation.consistency import nees
from mjquad.estimation.contract import Estimate
from mjquad.estimation.ekf import covariance
from mjquad.sensors.measurements import Measurements, Samples
from mjquad.sensors.mjcf import timing
from mjquad.sensors.model import FIELDS, default_sensors
from mjquad.sensors.noise import SensorNoise, streams
from mjquad.sim.sensing import Sensing
from mjquad.vehicle import quaternion as Q
from mjquad.vehicle import state as S

# ------------------------------------------------------------ the EKF's equations, transcribed in numpy

I3 = np.eye(3)
P_, V_, TH, BG, BA, SG, SA = (slice(3 * i, 3 * i + 3) for i in range(7))


def ref_predict(x, P, w_m, f_m, dt, g, qa, qg, qbg, qba):
    """MODEL_AND_CONTROL.md §11.3, prediction: x (N, 22), P (N, 21, 21)."""
    p, v, q, bg, ba, sg, sa = (x[:, 0:3], x[:, 3:6], x[:, 6:10], x[:, 10:13], x[:, 13:16], x[:, 16:19],
                               x[:, 19:22])
    dg, da = 1 / (1 + sg), 1 / (1 + sa)
    w, f = (w_m - bg) * dg, (f_m - ba) * da
    R = Q.matrix(q)
    acc = np.einsum("nij,nj->ni", R, f) + g
    xn = np.concatenate([p + v * dt + 0.5 * acc * dt * dt, v + acc * dt, Q.normalize(Q.mul(q, Q.exp(w * dt))),
                         x[:, 10:22]], axis=1)
    F = np.broadcast_to(np.eye(21), P.shape).copy()
    RF, Ra, Rs = -R @ Q.skew(f), -R * da[:, None, :], -R * (da * f)[:, None, :]
    F[:, P_, V_], F[:, P_, TH], F[:, P_, BA], F[:, P_, SA] = I3 * dt, RF * dt * dt / 2, Ra * dt * dt / 2, Rs * dt * dt / 2
    F[:, V_, TH], F[:, V_, BA], F[:, V_, SA] = RF * dt, Ra * dt, Rs * dt
    F[:, TH, TH] = Q.matrix(Q.exp(-w * dt))
    F[:, TH, BG], F[:, TH, SG] = -dg[:, :, None] * I3 * dt, -(dg * w)[:, :, None] * I3 * dt
    Qd = np.zeros(P.shape)
    Qa = R @ (qa * da[:, :, None] ** 2 * I3) @ R.transpose(0, 2, 1)
    Qd[:, P_, P_], Qd[:, P_, V_], Qd[:, V_, P_], Qd[:, V_, V_] = Qa * dt ** 3 / 3, Qa * dt ** 2 / 2, Qa * dt ** 2 / 2, Qa * dt
    Qd[:, TH, TH] = qg * dg[:, :, None] ** 2 * I3 * dt
    Qd[:, BG, BG], Qd[:, BA, BA] = I3 * qbg * dt, I3 * qba * dt
    return xn, F @ P @ F.transpose(0, 2, 1) + Qd


def ref_correct(x, P, pos, quat, rp, ra):
    """§11.3, correction by a capture sample (Joseph form, then the reset Jacobian)."""
    rows, res, var = [], [], []
    if pos is not None:
        rows, res, var = [0, 1, 2], [pos - x[:, 0:3]], [rp] * 3
    if quat is not None:
        rows, var = rows + [6, 7, 8], var + [ra] * 3
        res.append(Q.log(Q.mul(Q.conj(x[:, 6:10]), quat)))
    r = np.concatenate(res, axis=1)
    H = np.zeros((len(rows), 21))
    H[np.arange(len(rows)), rows] = 1.0
    Rm = np.diag(var)
    Sm = H @ P @ H.T + Rm
    Kg = P @ H.T @ np.linalg.inv(Sm)
    dx = np.einsum("nij,nj->ni", Kg, r)
    IKH = np.eye(21) - Kg @ H
    Pc = IKH @ P @ IKH.transpose(0, 2, 1) + Kg @ Rm @ Kg.transpose(0, 2, 1)
    G = np.broadcast_to(np.eye(21), P.shape).copy()
    G[:, TH, TH] -= 0.5 * Q.skew(dx[:, TH])
    xn = np.concatenate([x[:, 0:6] + dx[:, 0:6], Q.normalize(Q.mul(x[:, 6:10], Q.exp(dx[:, TH]))),
                         x[:, 10:22] + dx[:, 9:21]], axis=1)
    return xn, G @ Pc @ G.transpose(0, 2, 1)


def _random_filter_state(rng, n):
    x = np.concatenate([rng.normal(size=(n, 6)), Q.normalize(rng.normal(size=(n, 4))),
                        0.01 * rng.normal(size=(n, 3)), 0.1 * rng.normal(size=(n, 3)), 0.01 * rng.normal(size=(n, 6))],
                       axis=1)
    A = rng.normal(size=(n, 21, 21))
    return x, 1e-3 * A @ A.transpose(0, 2, 1)


def test_the_compiled_ekf_equals_its_equations_in_numpy():
    rng = np.random.default_rng(1)
    x, P = _random_filter_state(rng, 6)
    w, f = rng.normal(size=(6, 3)), rng.normal(size=(6, 3)) + [0, 0, 9.8]
    g = np.array([0.0, 0.0, -9.81])
    xo, Po = np.empty_like(x), np.empty_like(P)
    K.predict(x, P, w, f, 1.3e-3, g, 3e-6, 6e-8, 3e-12, 1e-8, xo, Po)
    xr, Pr = ref_predict(x, P, w, f, 1.3e-3, g, 3e-6, 6e-8, 3e-12, 1e-8)
    np.testing.assert_allclose(xo, xr, rtol=0, atol=1e-15)
    np.testing.assert_allclose(Po, Pr, rtol=1e-12, atol=1e-18)
    pm = x[:, 0:3] + 1e-3 * rng.normal(size=(6, 3))
    qm = Q.normalize(Q.mul(x[:, 6:10], Q.exp(1e-2 * rng.normal(size=(6, 3)))))
    for use_p, use_a in ((1, 1), (1, 0), (0, 1)):
        K.correct(x, P, pm, qm, use_p, use_a, 2.5e-7, 1.9e-5, xo, Po)
        xr, Pr = ref_correct(x, P, pm if use_p else None, qm if use_a else None, 2.5e-7, 1.9e-5)
        np.testing.assert_allclose(xo, xr, rtol=0, atol=1e-14)
        np.testing.assert_allclose(Po, Pr, rtol=1e-10, atol=1e-18)


def test_the_12_state_covariance_is_the_first_order_map_of_the_error_state():
    """Euler angles W^-1 dtheta, checked against finite differences of the plant's own quaternion -> Euler
    conversion, and the rates' d/d(b_g, s_g) against finite differences of the rate the filter reports."""
    rng = np.random.default_rng(2)
    x, P = _random_filter_state(rng, 3)
    x[:, 6:10] = S.to_mujoco(np.array([[0.3, 0, -0.2, 0, 1.0, 0, 0, 0, 0, 0, 0, 0]] * 3))[0][:, 3:7]
    X = S.from_mujoco(np.concatenate([x[:, 0:3], x[:, 6:10]], 1), np.concatenate([x[:, 3:6], np.ones((3, 3))], 1))
    C = covariance(P, x, X, 1e-4)
    J = np.zeros((3, 3))                                # d(euler) / d(body rotation), numerically
    for j in range(3):
        e = np.zeros(3)
        e[j] = 1e-7
        q1 = Q.mul(x[0, 6:10], Q.exp(e))
        X1 = S.from_mujoco(np.concatenate([x[0, 0:3], q1])[None], np.zeros((1, 6)))[0]
        J[:, j] = (X1[[S.PHI, S.THETA, S.PSI]] - X[0, [S.PHI, S.THETA, S.PSI]]) / 1e-7
    ang = [S.PHI, S.THETA, S.PSI]
    np.testing.assert_allclose(C[0][np.ix_(ang, ang)], J @ P[0, 6:9, 6:9] @ J.T, rtol=1e-5)
    pos = [S.X, S.Y, S.Z]
    np.testing.assert_allclose(C[0][np.ix_(pos, pos)], P[0, 0:3, 0:3], rtol=1e-14)
    # the rates: eta_dot = W^-1 (w_m - b_g) / (1 + s_g); Jacobian in (b_g, s_g) numerically, gyro noise apart
    w_m = S.euler_rate_matrix(X[0, S.PHI], X[0, S.THETA]) @ X[0, [S.DPHI, S.DTHETA, S.DPSI]] * (1 + x[0, 16:19]) \
        + x[0, 10:13]

    def rates(z):
        omega = (w_m - z[10:13]) / (1 + z[16:19])
        return np.linalg.solve(S.euler_rate_matrix(X[0, S.PHI], X[0, S.THETA]), omega)
    Jr = np.zeros((3, 21))
    for j in list(range(9, 12)) + list(range(15, 18)):
        z = x[0].copy()
        z[j + 1] += 1e-7                       # error-state index j is nominal index j + 1 past the quaternion
        Jr[:, j] = (rates(z) - rates(x[0])) / 1e-7
    rat = [S.DPHI, S.DTHETA, S.DPSI]
    Winv = np.linalg.inv(S.euler_rate_matrix(X[0, S.PHI], X[0, S.THETA]))
    noise = 1e-4 * Winv @ np.diag(1 / (1 + x[0, 16:19]) ** 2) @ Winv.T
    np.testing.assert_allclose(C[0][np.ix_(rat, rat)], Jr @ P[0] @ Jr.T + noise, rtol=1e-5)


# ------------------------------------------------------------ a synthetic flight with exact IMU values

def _truth(t):
    """A smooth flight: p, v, a (T, 3) world; Euler angles and their rates (T, 3)."""
    w, A = np.array([0.9, 0.7, 0.5]), np.array([1.0, 0.8, 0.3])
    p = A * np.sin(w * t[:, None]) + [0.0, 0.0, 1.0]
    v, a = A * w * np.cos(w * t[:, None]), -A * w * w * np.sin(w * t[:, None])
    we, Ae = np.array([1.3, 1.1, 0.4]), np.array([0.25, 0.2, 1.0])
    return p, v, a, Ae * np.sin(we * t[:, None]), Ae * we * np.cos(we * t[:, None])


def _state12(t):
    p, v, _, eta, deta = _truth(t)
    X = np.zeros((len(t), 12))
    X[:, [S.PHI, S.THETA, S.PSI]], X[:, [S.DPHI, S.DTHETA, S.DPSI]] = eta, deta
    X[:, [S.X, S.Y, S.Z]], X[:, [S.DX, S.DY, S.DZ]] = p, v
    return X


def _sensed(t, g=9.81):
    """The exact gyro (body rates), specific force, position and attitude at times t (T,)."""
    _, _, a, _, _ = _truth(t)
    qpos, qvel = S.to_mujoco(_state12(t))
    f = np.einsum("tji,tj->ti", Q.matrix(qpos[:, 3:7]), a + [0.0, 0.0, g])
    return {"gyro": qvel[:, 3:6], "accelerometer": f, "mocap_position": qpos[:, 0:3],
            "mocap_attitude": qpos[:, 3:7]}


def synthetic_flight(estimator, sensors, *, n_runs, duration, control_rate=500.0, dt=1e-3):
    """Fly the estimator on the synthetic flight: sensors sampled on MuJoCo's schedule of dt, delivered by
    the loop's rule (sample at step s usable from step s + max(delay, 1)), noised per run (run i: seed i).
    Returns [(t, Estimate)] at every control step."""
    tim = {f: timing(getattr(sensors, f), dt, sensors.max_control_period_s, f) for f in sensors.present}
    noise = {f: SensorNoise(getattr(sensors, f), streams(range(n_runs), f), attitude=f == "mocap_attitude")
             for f in sensors.present}
    nsub = round(1 / (control_rate * dt))
    nxt = {f: (-t.latency - (t.period - 1)) // t.period for f, t in tim.items()}
    estimator.reset(n_runs, dt=nsub * dt, initial_state=np.tile(_state12(np.zeros(1)), (n_runs, 1)))
    out = []
    for Ks in range(0, round(duration / dt) + 1, nsub):
        rec = {}
        for f, t in tim.items():
            j1 = (Ks - t.latency - (t.period - 1)) // t.period
            steps = t.period - 1 + t.period * np.arange(nxt[f], j1 + 1)
            nxt[f] = max(nxt[f], j1 + 1)
            true = _sensed(steps * dt)[f]            # before t = 0 the flight's formulas, extrapolated
            rec[f] = Samples(steps * dt, noise[f].apply(np.broadcast_to(true, (n_runs,) + true.shape).copy()))
        out.append((Ks * dt, estimator.update(Ks * dt, Measurements(Ks * dt, **rec))))
    return out


@pytest.mark.parametrize("capture", ["pose", "position only"])
def test_ekf_on_a_synthetic_flight_is_within_its_own_covariance(capture):
    """30 independent runs (own noise seeds) of a 4 s flight with the default sensors as they are (bias walks,
    turn-on biases, scale errors, quantisation and latency included), and with a capture of the position
    alone (the attitude then comes from the IMU and the positions): at t = 2, 3 and 4 s the sum over the runs
    of the NEES over angles, positions and velocities lies in the two-sided 99.9 % band of chi2(9 x 30) (each
    of the three checks at 1/3 of 0.1 %: a consistent filter fails this 1 in 1000 times; the seed is fixed, so
    it does not flake)."""
    sm = default_sensors() if capture == "pose" else dataclasses.replace(default_sensors(), mocap_attitude=None)
    R = 30
    out = synthetic_flight(ErrorStateEKF(sm), sm, n_runs=R, duration=4.0)
    lo, hi = chi2.ppf([0.001 / 6, 1 - 0.001 / 6], 9 * R)
    for t_check in (2.0, 3.0, 4.0):
        t, est = min(out, key=lambda o: abs(o[0] - t_check))
        truth = np.tile(_state12(np.array([t])), (R, 1))
        total = float(np.sum(nees(est.state, truth, est.covariance)))
        assert lo <= total <= hi, (t, total, lo, hi)
    # and the estimate is good: attitude to a fraction of the capture's per-sample attitude noise (4.4 mrad)
    err = est.state - truth
    bound = 0.5 if capture == "pose" else 1.5
    assert np.sqrt(np.mean(err[:, [S.PHI, S.THETA, S.PSI]] ** 2)) < bound * default_sensors().mocap_attitude.sample_std


def test_an_overconfident_ekf_fails_the_nees_check():
    """The check above can fail: the same filter told its motion capture is 3 times quieter than it is has a
    NEES far above the band."""
    sm = default_sensors()
    quiet = {f: dataclasses.replace(getattr(sm, f), noise_density=getattr(sm, f).noise_density / 3)
             for f in ("mocap_position", "mocap_attitude")}
    liar = ErrorStateEKF(dataclasses.replace(sm, **quiet))
    R = 30
    out = synthetic_flight(liar, sm, n_runs=R, duration=2.0)
    t, est = out[-1]
    total = float(np.sum(nees(est.state, np.tile(_state12(np.array([t])), (R, 1)), est.covariance)))
    assert total > chi2.ppf(1 - 1e-6, 9 * R)


def test_complementary_filter_beats_its_raw_inputs_on_the_synthetic_flight():
    """From 2 s to 4 s its attitude and position errors are below the capture's own per-sample noise (reading
    the capture alone would do no better than that), its rates below the gyro's turn-on bias."""
    sm = default_sensors()
    out = synthetic_flight(ComplementaryFilter(sm), sm, n_runs=4, duration=4.0)
    rows = [(t, e) for t, e in out if t >= 2.0]
    err = np.stack([e.state - _state12(np.array([t])) for t, e in rows])
    err[..., S.PSI] = S.wrap_angle(err[..., S.PSI])
    rmse = np.sqrt(np.mean(err ** 2, axis=(0, 1)))
    assert np.sqrt(np.mean(rmse[[S.PHI, S.THETA, S.PSI]] ** 2)) < sm.mocap_attitude.sample_std
    assert np.sqrt(np.mean(rmse[[S.X, S.Y, S.Z]] ** 2)) < sm.mocap_position.sample_std
    assert np.sqrt(np.mean(rmse[[S.DPHI, S.DTHETA, S.DPSI]] ** 2)) < sm.gyro.bias_init_std


# ------------------------------------------------------------ the contract, from outside

class HeldCapture:
    """A plain-numpy estimator: the last capture pose held, the velocity from the last two capture
    positions, the rates from the last gyro sample. Records what it is given."""

    name = "held-capture"

    def __init__(self, sensors, params):
        self.calls = []

    def reset(self, n_vehicles, *, dt):
        self.n, self.dt = n_vehicles, dt
        self.pos = self.vel = self.quat = self.rate = None
        self.last = None

    def update(self, t, measurements):
        self.calls.append((t, measurements))
        mp, mq, g = measurements.mocap_position, measurements.mocap_attitude, measurements.gyro
        for j in range(len(mp)):
            if self.last is not None:
                self.vel = (mp.value[:, j] - self.last[1]) / (mp.time[j] - self.last[0])
            self.last = (mp.time[j], mp.value[:, j])
            self.pos = mp.value[:, j]
        if len(mq):
            self.quat = mq.latest
        if len(g):
            self.rate = g.latest
        vel = self.vel if self.vel is not None else np.zeros((self.n, 3))
        X = S.from_mujoco(np.concatenate([self.pos, self.quat], 1), np.concatenate([vel, self.rate], 1))
        return Estimate(X)


class Recording(BacksteppingController):
    """Back-stepping through its public compute, recording the state it is given."""

    def reset(self, *args, **kwargs):
        self.seen = []
        super().reset(*args, **kwargs)

    def compute(self, t, X, ref):
        self.seen.append(X.copy())
        return super().compute(t, X, ref)


def test_the_estimator_contract_from_outside():
    """A plain-numpy estimator through simulate: called once per control step at t = k dt; every sample
    delivered exactly once, on its schedule, after its latency, in time order; the controller is given the
    estimate, and the log holds it beside the true state."""
    plant = MujocoPlant(sensors="default")
    ctrl = Recording(plant.params)
    est = HeldCapture(plant.sensors, plant.params)
    log = simulate(plant, ctrl, get_scenario("helix"), duration=2.0, sensing=Sensing(est, seed=3))
    assert log.ok, log.reason
    dt_c = log.dt_control
    assert [c[0] for c in est.calls] == pytest.approx(list(np.arange(len(log.time)) * dt_c))
    first = est.calls[0][1]
    for f in FIELDS:
        spec = getattr(plant.sensors, f)
        tm = timing(spec, plant.timestep, plant.sensors.max_control_period_s, f)
        assert len(getattr(first, f)) == 1
        times = np.concatenate([getattr(m, f).time for _, m in est.calls])
        steps = np.round(times / plant.timestep).astype(int)
        assert np.all(np.diff(steps) == tm.period), f                     # once each, in order, none skipped
        due = np.concatenate([[t] * len(getattr(m, f)) for t, m in est.calls])
        assert np.all(times + tm.latency * plant.timestep <= due + 1e-12), f
    np.testing.assert_array_equal(np.array(ctrl.seen)[:, 0], log.estimate[:len(ctrl.seen)])
    assert np.abs(log.estimate - log.state).max() > 0                      # not the truth
    np.testing.assert_allclose(log.estimate[:, [S.X, S.Y, S.Z]], log.state[:, [S.X, S.Y, S.Z]], atol=0.03)


@pytest.mark.parametrize("bad, error, words", [
    (lambda t, m: np.zeros((1, 11)), InputError, r"estimator 'bad'.*\(N, 12\)"),
    (lambda t, m: [0.0] * 12, InputError, "estimator 'bad': update must return an mjquad Estimate"),
    (lambda t, m: 1 / 0, EstimatorError, r"estimator 'bad': update\(\) raised ZeroDivisionError.*test_estimation.py"),
])
def test_an_estimator_that_breaks_the_contract_is_named(bad, error, words):
    class Bad:
        name = "bad"

        def reset(self, n_vehicles, *, dt):
            pass

        def update(self, t, measurements):
            return bad(t, measurements)
    with pytest.raises(error, match=words):
        simulate(MujocoPlant(sensors="default"), BacksteppingController(MujocoPlant().params),
                 get_scenario("hover"), duration=0.1, sensing=Sensing(Bad()))


def test_a_non_finite_estimate_ends_the_flight_as_diverged():
    class Lost:
        name = "lost"

        def reset(self, n_vehicles, *, dt):
            pass

        def update(self, t, measurements):
            X = np.zeros((1, 12))
            X[0, S.Z] = 1.0
            if t > 0.105:
                X[0, S.X] = np.nan
            return Estimate(X)
    plant = MujocoPlant(sensors="default")
    log = simulate(plant, BacksteppingController(plant.params), get_scenario("hover"), duration=1.0,
                   sensing=Sensing(Lost()))
    assert log.status == "diverged" and "estimator's state is not finite" in log.reason
    assert log.t_fail == pytest.approx(0.106)


def test_bad_sensing_setups_are_input_errors():
    sc, params = get_scenario("hover"), MujocoPlant().params
    with pytest.raises(InputError, match="plant built with sensors"):
        simulate(MujocoPlant(), BacksteppingController(params), sc, duration=0.1, sensing=Sensing("ekf"))
    from mjquad.plant.perturbations import Disturbance
    with pytest.raises(InputError, match="noise"):
        simulate(MujocoPlant(sensors="default"), BacksteppingController(params), sc, duration=0.1,
                 sensing=Sensing("ekf"), disturbance=Disturbance(noise_std=0.01))
    with pytest.raises(InputError, match="c-loop"):
        simulate(MujocoPlant(sensors="default"), BacksteppingController(params), sc, duration=0.1,
                 sensing=Sensing("ekf"), path="c-loop")
    with pytest.raises(InputError, match="2 seeds for 1 vehicles"):
        simulate(MujocoPlant(sensors="default"), BacksteppingController(params), sc, duration=0.1,
                 sensing=Sensing("ekf", seed=(1, 2)))
    with pytest.raises(InputError, match="unknown estimator 'kalman'"):
        make_estimator("kalman", MujocoPlant(sensors="default").sensors)
    from mjquad.sensors.model import SensorModel
    with pytest.raises(InputError, match="needs the sensors .*lacks mocap_position"):
        ErrorStateEKF(SensorModel(gyro=default_sensors().gyro, accelerometer=default_sensors().accelerometer))



@pytest.mark.parametrize("started", [False, True])
@pytest.mark.parametrize("name, lacking", [("ekf", "gyro"), ("ekf", "accelerometer"), ("complementary", "gyro")])
def test_measurements_without_a_stream_the_estimator_reads_are_an_input_error(name, lacking, started):
    """A vehicle's measurements hold a Samples for each of its sensors (empty when nothing arrived); a None
    where a built-in reads the stream, on its first update or a later one, is an InputError naming the
    estimator and the stream."""
    est = make_estimator(name, default_sensors())
    est.reset(1, dt=0.002)

    def one(*v):
        return Samples(np.array([0.0]), np.array(v, float).reshape(1, 1, -1))
    fields = {"gyro": one(0, 0, 0), "accelerometer": one(0, 0, 9.81), "mocap_position": one(0, 0, 1),
              "mocap_attitude": one(1, 0, 0, 0)}
    if started:
        assert np.isfinite(est.update(0.0, Measurements(0.0, **fields)).state).all()
    fields[lacking] = None
    with pytest.raises(InputError, match=f"estimator {name!r} needs the {lacking} samples"):
        est.update(0.002, Measurements(0.002, **fields))

# ------------------------------------------------------------ every built-in through the loop

@pytest.mark.parametrize("name", list(ESTIMATORS))
def test_every_builtin_estimator_flies_the_helix_deterministically(name):
    plant = MujocoPlant(sensors="default")
    runs = [simulate(plant, BacksteppingController(plant.params), get_scenario("helix"), duration=2.0,
                     sensing=Sensing(name, seed=7)) for _ in range(2)]
    a, b = runs
    assert a.ok, a.reason
    assert a.meta["estimator"] == name and a.meta["path"] == "compiled"
    assert a.meta["path_reason"].startswith("sensing")
    for k in ("state", "estimate", "estimate_nees", "omegas"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k))
    for k, (t, v) in a.measurements.items():
        np.testing.assert_array_equal(v, b.measurements[k][1])
    e = a.estimate - a.state
    if name == "truth":
        assert np.array_equal(a.estimate, a.state)
    else:
        assert np.sqrt(np.mean(e[:, [S.X, S.Y, S.Z]] ** 2)) < 2e-3
        assert np.sqrt(np.mean(e[:, [S.PHI, S.THETA]] ** 2)) < 5e-3
    assert (name == "ekf") == np.isfinite(a.estimate_nees).all()


def test_the_truth_estimator_flies_the_flight_without_sensing_bit_for_bit():
    """Sensors simulated and logged, the controller on the true state: the same flight as without sensing
    on the per-step path (the sensors do not touch the physics)."""
    sc = get_scenario("helix")
    sensed = MujocoPlant(sensors="crazyflie")
    a = simulate(sensed, BacksteppingController(sensed.params), sc, duration=2.0, sensing=Sensing("truth"))
    plain = MujocoPlant()
    b = simulate(plain, BacksteppingController(plain.params), sc, duration=2.0, path="per-step")
    for k in ("state", "omegas", "omegas_actual", "wrench_applied"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k))
    assert len(a.measurements["imu_gyro"][0]) == 2001


def test_vehicle_i_of_a_sensing_batch_flies_like_a_single_flight_with_seed_i():
    sc = [get_scenario("helix"), get_scenario("figure8")]
    batch_plant = MujocoPlant(sensors="default", n_vehicles=2)
    batch = simulate(batch_plant, BacksteppingController(batch_plant.params), sc, duration=1.0,
                     sensing=Sensing("ekf", seed=(4, 9)))
    assert batch.estimate.shape == (2, len(batch.time), 12)
    for i, seed in enumerate((4, 9)):
        one_plant = MujocoPlant(sensors="default")
        one = simulate(one_plant, BacksteppingController(one_plant.params), sc[i], duration=1.0,
                       sensing=Sensing("ekf", seed=seed))
        v = batch.vehicle(i)
        for k in ("state", "estimate", "omegas"):
            np.testing.assert_array_equal(getattr(v, k), getattr(one, k), err_msg=k)
        for k, (t, val) in one.measurements.items():
            np.testing.assert_array_equal(v.measurements[k][1], val, err_msg=k)
