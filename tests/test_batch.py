"""simulate_many: n flights in one mujoco.batch.Batch, the built-in controllers' control step inside the batch's
step; each vehicle's log equals, byte for byte, the log simulate returns for that vehicle flown alone."""
from __future__ import annotations

import os

import mujoco
import numpy as np
import pytest

from mjquad import (
    BacksteppingController,
    Command,
    IntegralBacksteppingController,
    IOFLController,
    MujocoPlant,
    Perturbation,
    get_scenario,
    simulate,
    simulate_many,
)
from mjquad.errors import InputError
from mjquad.plant.perturbations import Disturbance, Gusts, VehicleDisturbances
from mjquad.sim import cloop, cloop_batch, many, many_contract
from mjquad.sim.log import FlightLog
from mjquad.tuning.fuzzy import FuzzyGainScheduler

ARRAYS = ("time",) + FlightLog.ARRAYS
LAWS = {"backstepping": BacksteppingController, "iofl": IOFLController,
        "integral-backstepping": IntegralBacksteppingController}


def identical(a: FlightLog, b: FlightLog) -> None:
    """Every array byte for byte (the same shapes and dtypes), the status, reason and counts."""
    for name in ARRAYS:
        x, y = np.asarray(getattr(a, name)), np.asarray(getattr(b, name))
        assert x.shape == y.shape and x.dtype == y.dtype, (name, x.shape, y.shape)
        assert np.ascontiguousarray(x).tobytes() == np.ascontiguousarray(y).tobytes(), name
    assert a.status == b.status and a.reason == b.reason
    assert np.array_equal(a.t_fail, b.t_fail, equal_nan=True)
    assert a.meta["control_steps"] == b.meta["control_steps"]
    assert np.array_equal(a.meta.get("n_valid", 0), b.meta.get("n_valid", 0))


def differs(a: FlightLog, b: FlightLog) -> bool:
    return a.state.shape != b.state.shape or a.state.tobytes() != b.state.tobytes()


def gain_rows(law, n: int, seed: int = 0) -> np.ndarray:
    """(n, 8) the law's default gains, each vehicle's scaled by its own factors in [0.7, 1.3]."""
    base = law(MujocoPlant().params).gains
    return base * np.random.default_rng(seed).uniform(0.7, 1.3, (n, 8))


def alone(law, gains, ref, *, plant=None, **kw) -> FlightLog:
    plant = plant if plant is not None else MujocoPlant()
    given = {} if gains is None else {"gains": gains}
    return simulate(plant, law(plant.params, **given, **kw.pop("ctrl", {})), ref, **kw)


@pytest.mark.parametrize("name", [*LAWS, "fuzzy"])
def test_every_built_in_law_in_the_batch_flies_each_vehicles_flight_alone(name):
    law = LAWS["backstepping" if name == "fuzzy" else name]
    opts = {"scheduler": FuzzyGainScheduler()} if name == "fuzzy" else {}
    sc, n = get_scenario("helix"), 3
    G = gain_rows(law, n)
    plant = MujocoPlant()
    logs = simulate_many(plant, law(plant.params, G, **opts), sc, n=n, duration=0.6, threads=2)
    assert len(logs) == n
    for i, log in enumerate(logs):
        assert log.meta["path"] == "batch" and log.meta["path_reason"] is None
        one = alone(law, G[i], sc, duration=0.6, ctrl=opts)
        assert one.meta["path"] == "c-loop"
        identical(log, one)
    assert differs(logs[0], logs[1])          # the vehicles fly their own gains: the check can fail


def test_per_vehicle_references_initial_states_and_a_sparse_log():
    refs = [get_scenario(s) for s in ("step-z", "helix", "hover")]
    X0 = np.array([r.initial_state for r in refs])
    X0[2, 9] = 0.4                             # vehicle 2 starts with a roll rate
    law = BacksteppingController
    logs = simulate_many(None, law(MujocoPlant().params), refs, n=3, duration=0.8, initial_state=X0,
                         log_every=3, threads=1)
    for i, log in enumerate(logs):
        identical(log, alone(law, None, refs[i], duration=0.8, initial_state=X0[i], log_every=3))
    assert differs(logs[1], logs[2])


def test_noise_gusts_and_a_delay_per_vehicle():
    items: list[Disturbance | None] = [Disturbance(noise_std=0.002 * (i + 1), gusts=Gusts(count=2, peak=0.5, length=0.2), delay_steps=2, seed=10 + i)
             for i in range(3)]
    sc, law = get_scenario("helix"), BacksteppingController
    logs = simulate_many(None, law(MujocoPlant().params), sc, n=3, duration=0.6,
                         disturbance=VehicleDisturbances(items), threads=2)
    for i, log in enumerate(logs):
        identical(log, alone(law, None, sc, duration=0.6, disturbance=items[i]))
    assert differs(logs[0], logs[1])


@pytest.mark.parametrize("every", [1, 3])
def test_failing_vehicles_end_as_alone_and_the_others_fly_on(every):
    """Vehicle 1 tips over (cos phi cos theta, mid-flight; with every = 3 its failure is not on a logged row),
    vehicle 2 starts with a yaw rate MuJoCo resets (flown again alone), 0 and 3 fly on."""
    sc, law, n = get_scenario("helix"), BacksteppingController, 4
    G = np.tile(law(MujocoPlant().params).gains, (n, 1))
    G[1, :2] *= 40
    X0 = np.tile(sc.initial_state, (n, 1))
    X0[2, 11] = 1e11
    logs = simulate_many(None, law(MujocoPlant().params, G), sc, n=n, duration=1.0, initial_state=X0,
                         log_every=every, threads=2)
    assert [log.status for log in logs] == ["ok", "diverged", "diverged", "ok"]
    assert "cos(phi)cos(theta)" in logs[1].reason and "mjWARN_BADQVEL" in logs[2].reason
    assert logs[1].meta["path"] == "batch" and logs[2].meta["path_reason"] == many_contract.AGAIN
    for i, log in enumerate(logs):
        identical(log, alone(law, G[i], sc, duration=1.0, initial_state=X0[i], log_every=every))


def test_per_vehicle_params_fly_the_perturbed_plant():
    ps = [None, Perturbation(mass_scale=1.2), Perturbation(thrust_scale=(1.0, 1.0, 1.0, 0.85)),
          Perturbation(motor_tau_scale=2.0, inertia_scale=0.7), Perturbation(mass_scale=1.2)]
    sc, law = get_scenario("helix"), BacksteppingController
    logs = simulate_many(None, law(MujocoPlant().params), sc, n=len(ps), params=ps, duration=0.6, threads=2)
    for p, log in zip(ps, logs):
        identical(log, alone(law, None, sc, plant=MujocoPlant(perturbation=p), duration=0.6))
    assert differs(logs[0], logs[1]) and differs(logs[0], logs[2]) and differs(logs[0], logs[3])


@pytest.mark.parametrize("n", [1, 64])
def test_one_vehicle_and_64_at_one_and_two_threads(n):
    sc, law = get_scenario("helix"), IOFLController
    G = gain_rows(law, n, seed=n)
    ctrl = law(MujocoPlant().params, G[0] if n == 1 else G)
    one_thread = simulate_many(None, ctrl, sc, n=n, duration=0.2, threads=1)
    two = simulate_many(None, ctrl, sc, n=n, duration=0.2, threads=2)
    for a, b in zip(one_thread, two):
        identical(a, b)
    for i in (0, n - 1):
        identical(one_thread[i], alone(law, G[i], sc, duration=0.2))


def test_one_at_a_time_is_the_same_flight_and_the_fallback_says_why():
    sc, law = get_scenario("step-roll"), BacksteppingController
    ctrl = law(MujocoPlant().params)
    batched = simulate_many(None, ctrl, sc, n=2, duration=0.4)
    apart = simulate_many(None, ctrl, sc, n=2, duration=0.4, path="one-at-a-time")
    for a, b in zip(batched, apart):
        identical(a, b)
        assert b.meta["path"] == "c-loop" and b.meta["path_reason"] == "path='one-at-a-time'"
    rk4 = MujocoPlant(integrator="rk4")
    with pytest.raises(InputError, match="RK4"):
        simulate_many(rk4, ctrl, sc, n=2, duration=0.4, path="batch")
    logs = simulate_many(rk4, ctrl, sc, n=2, duration=0.4)
    assert "RK4" in logs[0].meta["path_reason"]
    identical(logs[1], alone(law, None, sc, plant=MujocoPlant(integrator="rk4"), duration=0.4))


def test_threads_default_to_the_cores_and_a_busy_hook_flies_one_at_a_time():
    sc, ctrl = get_scenario("hover"), BacksteppingController(MujocoPlant().params)
    logs = simulate_many(None, ctrl, sc, n=2, duration=0.2)
    assert logs[0].meta["threads"] == len(os.sched_getaffinity(0))
    with cloop._LOCK:                         # another C-side loop of the process holds the hook
        busy = simulate_many(None, ctrl, sc, n=2, duration=0.2)
    for a, b in zip(logs, busy):
        assert b.meta["path_reason"] == cloop.BUSY
        identical(a, b)


def test_the_hook_is_restored_and_a_passive_callback_of_the_user_is_respected():
    sc, law = get_scenario("hover"), BacksteppingController
    simulate_many(None, law(MujocoPlant().params), sc, n=2, duration=0.2)
    assert mujoco.get_mjcb_passive() is None
    hook = cloop_batch.batch_hook()
    assert not isinstance(hook, str) and not hook.lock.locked() and hook.ci[0] == 0
    other = cloop_batch.batch_hook()          # any C function will do as the user's
    assert not isinstance(other, str)
    mujoco.set_mjcb_passive(other.cfunc.ctypes)
    try:
        logs = simulate_many(None, law(MujocoPlant().params), sc, n=2, duration=0.2)
    finally:
        mujoco.set_mjcb_passive(None)
    assert "passive-force callback" in logs[0].meta["path_reason"]


def test_struct_offsets_point_at_the_arrays_of_an_mjdata():
    model = mujoco.MjModel.from_xml_string(
        '<mujoco><size nuserdata="2"/><worldbody><body><freejoint/><geom size=".1"/>'
        '<body><joint name="h" type="hinge"/><geom size=".05"/></body></body></worldbody>'
        '<actuator><general joint="h" dyntype="filter" dynprm="0.02"/></actuator></mujoco>')
    offs = cloop_batch.struct_offsets(model)
    assert not isinstance(offs, str)
    d = mujoco.MjData(model)                  # a third mjData: the offsets hold its addresses too
    words = cloop_batch._struct_words(d)
    for f, o in zip(cloop_batch.FIELDS, offs):
        if o >= 0:
            assert words[o // 8] == getattr(d, f).ctypes.data, f
        else:
            assert getattr(d, f).size == 0, f
    no_ud = mujoco.MjModel.from_xml_string("<mujoco/>")
    assert "userdata" in cloop_batch.struct_offsets(no_ud)


def test_bad_input_is_refused_with_what_was_expected():
    sc, ctrl = get_scenario("hover"), BacksteppingController(MujocoPlant().params)
    with pytest.raises(InputError, match="whole number of vehicles"):
        simulate_many(None, ctrl, sc, n=0)
    with pytest.raises(InputError, match="2 params for 3 vehicles"):
        simulate_many(None, ctrl, sc, n=3, params=[None, None])
    with pytest.raises(InputError, match="one-vehicle MujocoPlant"):
        simulate_many(MujocoPlant(n_vehicles=2), ctrl, sc, n=2)
    with pytest.raises(InputError, match="threads"):
        simulate_many(None, ctrl, sc, n=2, threads=0)
    with pytest.raises(InputError, match="path"):
        simulate_many(None, ctrl, sc, n=2, path="fast")


class RowPD:
    """A user's controller in plain numpy, row by row (elementwise functions only): position PD -> thrust
    vector -> attitude PD -> body wrench."""

    name = "row-pd"

    def __init__(self, params):
        self.m, self.g = params.mass, params.g
        self.J = np.array([params.Ixx, params.Iyy, params.Izz])

    def reset(self, n_vehicles, *, dt):
        self.n = n_vehicles

    def compute(self, t, X, ref):
        assert X.shape == (self.n, 12)         # the whole batch's state at once
        a = ref[:, 3:6, 2] + 4.0 * (ref[:, 3:6, 0] - X[:, 6:12:2]) + 3.0 * (ref[:, 3:6, 1] - X[:, 7:12:2])
        a[:, 0] += self.g
        c, s = np.cos(X[:, 4]), np.sin(X[:, 4])
        fwd, left = c * a[:, 1] + s * a[:, 2], c * a[:, 2] - s * a[:, 1]
        att = np.empty((len(X), 3))
        att[:, 1] = np.arctan2(fwd, a[:, 0])
        att[:, 0] = np.arctan2(-left, np.hypot(fwd, a[:, 0]))
        att[:, 2] = ref[:, 2, 0]
        W = np.empty((len(X), 4))
        W[:, 0] = self.m * np.sqrt(a[:, 0] * a[:, 0] + a[:, 1] * a[:, 1] + a[:, 2] * a[:, 2])
        W[:, 1:] = self.J * (150.0 * (att - X[:, 0:6:2]) - 25.0 * X[:, 1:6:2])
        return Command(wrench=W, attitude_ref=att[:, :2])


@pytest.mark.parametrize("every", [1, 3])
def test_a_users_controller_sees_the_batch_and_flies_each_flight_alone(every):
    """Through the contract: noise, gusts and a delay per vehicle; vehicle 1 tips over at once (its failure
    off the logged rows with every = 3), vehicle 2 meets MuJoCo's reset (flown again alone)."""
    sc, n = get_scenario("helix"), 4
    X0 = np.tile(sc.initial_state, (n, 1))
    X0[1, 1], X0[2, 11] = 30.0, 1e11
    items: list[Disturbance | None] = [Disturbance(noise_std=0.001, gusts=Gusts(count=2, peak=0.5, length=0.2), delay_steps=1, seed=i)
             for i in range(n)]
    logs = simulate_many(None, RowPD(MujocoPlant().params), sc, n=n, duration=0.6, initial_state=X0,
                         log_every=every, disturbance=VehicleDisturbances(items), threads=2)
    assert [log.status for log in logs] == ["ok", "diverged", "diverged", "ok"]
    assert [log.meta["path"] for log in logs] == [many_contract.PATH] * 2 + ["contract", many_contract.PATH]
    for i, log in enumerate(logs):
        one = simulate(MujocoPlant(), RowPD(MujocoPlant().params), sc, duration=0.6, initial_state=X0[i],
                       log_every=every, disturbance=items[i])
        identical(log, one)
    assert differs(logs[0], logs[3])


def test_the_bench_section_prints_its_figures():
    from mjquad import bench
    out = bench.SECTIONS["batch"](quick=True)
    for key in ("scaling_ratio", "thread_efficiency", "floor_ratio", "call_floor_ratio",
                "vehicle_steps_per_s_per_core", "bare_vehicle_steps_per_s_per_core", "bare_scaling_ratio",
                "bare_thread_efficiency"):
        assert np.isfinite(out[key]) and out[key] > 0, key
    for key in ("scaling_ratio", "thread_efficiency", "floor_ratio", "call_floor_ratio", "bare_scaling_ratio",
                "bare_thread_efficiency"):          # each ratio has its rounds' range (one round in the quick run)
        assert len(out[f"{key}_range"]) == 2 and out["pairs"] == 1, key
    assert out["threads"] >= 1 and out["sizes"] == [4, 16]


def test_a_reused_batch_flies_what_a_new_one_flies():
    """BatchReuse (the tuning costs'): the second call on the kept batch, whose simulations ended the first call
    tipped over, reset by MuJoCo or perturbed, equals byte for byte the same call on a new batch."""
    sc, law, n = get_scenario("helix"), BacksteppingController, 4
    ps = [None, Perturbation(mass_scale=1.2), Perturbation(thrust_scale=(1.0, 1.0, 1.0, 0.85)), None]
    plant, reuse = MujocoPlant(), many.BatchReuse()
    G = np.tile(law(plant.params).gains, (n, 1))
    G[1, :2] *= 40                                   # tips over in the first call
    X0 = np.tile(sc.initial_state, (n, 1))
    X0[2, 11] = 1e11                                 # MuJoCo resets it in the first call
    kw = dict(n=n, params=ps, duration=1.0, threads=2)
    first = simulate_many(plant, law(plant.params, G), sc, initial_state=X0, _reuse=reuse, **kw)
    assert [log.status for log in first] == ["ok", "diverged", "diverged", "ok"]
    (batch,) = reuse.batches.values()
    G2 = gain_rows(law, n, seed=3)
    again = simulate_many(plant, law(plant.params, G2), sc, _reuse=reuse, **kw)
    assert list(reuse.batches.values()) == [batch] and reuse.model_for(plant) is reuse.model
    for a, b in zip(again, simulate_many(MujocoPlant(), law(plant.params, G2), sc, **kw)):
        identical(a, b)


def test_paired_timings_alternate_and_the_ratio_is_their_median():
    """The bench's paired rounds call the two sides alternately (a, b, a, b, ...) and report the median of the
    per-round ratios with their range (hand-computed here)."""
    from mjquad.bench.timing import paired, ratio_figures
    calls, a_vals, b_vals = [], iter([2.0, 9.0, 3.0]), iter([1.0, 3.0, 1.0])
    a, b = paired(lambda: calls.append("a") or next(a_vals), lambda: calls.append("b") or next(b_vals), 3)
    assert calls == ["a", "b"] * 3
    out = ratio_figures("r", a / b)                   # ratios 2, 3, 3
    assert out == {"r": 3.0, "r_range": [2.0, 3.0]}
