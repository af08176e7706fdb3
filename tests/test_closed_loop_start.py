"""How the closed loop joins a flight at t0 (closed_loop(start=)): the firmware PID's integrals recovered from
a log (pid_integrals) against the integrals the firmware that flew it held, set_integrals on the law and on
cf-pid, and the starts flown on a simulated flight whose truth is known."""
import dataclasses
from pathlib import Path
from types import MappingProxyType

import numpy as np
import pytest

import mjquad.sim2real.nanobench_sim as ns
from mjquad.controllers.crazyflie.controller import CfPidController
from mjquad.controllers.crazyflie.pid import PID_NAMES, CfPidLaw
from mjquad.controllers.crazyflie.replay import pid_integrals
from mjquad.errors import InputError
from mjquad.sim2real.closed_loop import STARTS, closed_loop, flown_segment

ROOT = Path(__file__).resolve().parents[1]
MODEL = str(ROOT / "assets" / "crazyflie21.xml")
HOVER = ns.Plan("C4_hover_test_sim1", lambda t: np.tile([0.0, 0.0, 1.0, 0.0], (len(np.atleast_1d(t)), 1)),
                4.0, {"trajectory_type": "battery_drain"}, vbat=(3.9, 3.8))


@pytest.fixture(scope="module")
def flown(request):
    """(flight, [(t, integrals)]): the simulated hover's log and the integrals its firmware held at every
    control step while on (recorded around the simulator's own firmware wrapper)."""
    rec = []
    orig = ns._Firmware.compute
    mp = pytest.MonkeyPatch()

    def compute(self, t, X, ref):
        out = orig(self, t, X, ref)
        if self._on:
            rec.append((t, self.inner.law.integrals()))
        return out

    mp.setattr(ns._Firmware, "compute", compute)
    try:
        f = ns.sim_flight(HOVER, MODEL)
    finally:
        mp.undo()
    return f, rec


def test_pid_integrals_recover_what_the_firmware_held(flown):
    f, rec = flown
    t0 = flown_segment(f).t0
    times = [2.5, t0, t0 + 1.0]
    got = pid_integrals([f] * 3, times)
    for at, g in zip(times, got):
        t, true = next((t, v) for t, v in rec if t >= at - 1e-9)
        assert abs(t - at) < 2e-3 and set(g) == set(PID_NAMES)
        # the log's streams sampled at 64-100 Hz and interpolated: the integrals of the position and velocity
        # loops within 0.5 % (z: 0.52-0.90 m s, the take-off's wind-up; vz: 0.92-1.33) or 1e-3 absolute
        for name in ("x", "y", "z", "vx", "vy", "vz"):
            assert abs(g[name] - true[name][0]) <= max(5e-3 * abs(true[name][0]), 1e-3), (at, name)
    assert got[1]["z"] > 0.5                  # what the take-off wound up: the point of seeding it


def test_pid_integrals_refuse_what_they_cannot_replay(flown):
    f = flown[0]
    with pytest.raises(InputError, match="one time per flight"):
        pid_integrals([f], [1.0, 2.0])
    with pytest.raises(InputError, match="outside"):
        pid_integrals([f], [f.t[-1] + 1.0])
    with pytest.raises(InputError, match="not flown by the PID"):
        pid_integrals([dataclasses.replace(f, controller="other")], [1.0])


def test_set_integrals_survive_the_first_steps_reinitialisation():
    from mjquad.controllers.crazyflie.frames import FwState, Setpoint
    n = 2
    z3 = np.zeros((n, 3))
    mode = np.full((n, 7), 1)
    sp = Setpoint(position=z3, velocity=z3, acceleration=z3, attitude=z3, attitude_rate=z3, thrust=np.zeros(n),
                  mode=mode)
    state = FwState(position=z3, velocity=z3, attitude=z3, quaternion=np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)))
    plain, seeded = CfPidLaw(n), CfPidLaw(n)
    seeded.set_integrals({"z": [0.8, 0.3], "x": 0.1})
    plain.step(0, sp, state, z3)
    seeded.step(0, sp, state, z3)
    assert np.all(plain.z.integ == 0.0)       # the first step reinitialises every PID ...
    # ... but keeps what was set before it (plus one 100 Hz update of the zero error: dt * 0)
    assert np.allclose(seeded.z.integ, [0.8, 0.3]) and np.allclose(seeded.x.integ, 0.1)
    before = seeded.vz.integ.copy()
    seeded.set_integrals({"vz": [2.0]}, vehicles=[1])            # after the start: set as it is
    assert seeded.vz.integ[1] == 2.0 and seeded.vz.integ[0] == before[0]
    assert set(seeded.integrals()) == set(PID_NAMES)
    for bad, match in (({"w": 1.0}, "no PID 'w'"), ({"z": [1.0, 2.0, 3.0]}, "one per vehicle"),
                       ({"z": np.nan}, "finite")):
        with pytest.raises(InputError, match=match):
            seeded.set_integrals(bad)


def test_cf_pid_set_integrals_before_the_first_compute_replace_the_warm_start():
    from mjquad import MujocoPlant
    ctrl = CfPidController(MujocoPlant(MODEL).params)
    X = np.zeros((1, 12))
    X[0, 6] = 1.0
    ref = np.zeros((1, 6, 3))
    ref[0, 3, 0] = 1.0
    ctrl.reset(1, dt=0.002)
    ctrl.compute(0.0, X, ref)
    warm = ctrl.law.vz.integ.copy()
    assert warm[0] > 0.5                      # the airborne warm start holds the weight
    ctrl.reset(1, dt=0.002)
    ctrl.set_integrals({"vz": 0.25, "z": 0.9})
    ctrl.compute(0.0, X, ref)
    # kept through the reinitialisation, then one 100 Hz update: z's error is 0; vz's is the z integral's
    # climb demand ki 0.5 * 0.9 = 0.45 m/s, integrated over 0.01 s
    assert ctrl.law.z.integ[0] == 0.9 and np.isclose(ctrl.law.vz.integ[0], 0.25 + 0.45 * 0.01, rtol=1e-12)


@pytest.fixture(scope="module")
def hover(flown):
    """The hover's log with its setpoint stream as a hover logs it (one sample, repeated unlogged) and its
    segment cut before the landing (test_nanobench_sim's hover)."""
    f = flown[0]
    fresh = dict(f.fresh)
    fresh["setpoint"] = np.asarray(f.fresh["setpoint"]) & (f.t <= ns.REST + ns.TAKEOFF + 0.05)
    return dataclasses.replace(f, fresh=MappingProxyType(fresh),
                               segments=(dataclasses.replace(f.segments[0], stop=f.segments[0].stop - 150,
                                                             t1=float(f.t[f.segments[0].stop - 151])),))


def test_the_replay_start_flies_a_simulated_flight_as_it_flew(hover):
    """Simulated by cf-pid on the same model, the flight is its own truth: the ratio of the closed loop
    should be 1. Its take-off wound the z-position integral up (0.90 m s at t0), which holds the vehicle
    about 0.1 m above its setpoint for seconds: the replay start carries that integral across, the others
    start with none and hold the setpoint far closer than the flight did."""
    res = {s: closed_loop([hover], MODEL, start=s)[0] for s in STARTS}
    for s, r in res.items():
        assert r.status == "ok" and r.flown_fraction == 1.0 and r.start == s
        assert np.all(r.setpoint[:, 2] == 1.0)
    seed = pid_integrals([hover], [res["replay"].t0])[0]
    assert res["replay"].seeded_integrals == {k: seed[k] for k in ("x", "y", "z")} and seed["z"] > 0.5
    assert res["position"].seeded_integrals == {} == res["setpoint"].seeded_integrals
    assert 0.75 <= res["replay"].ratio <= 1.33           # the band; measured 1.16
    assert res["position"].ratio < 0.6 and res["setpoint"].ratio < 0.2          # measured 0.43, 0.06
    assert res["setpoint"].tracking_rms_sim_m < 0.05     # the setpoint held (the old assertion of the hover)


def test_the_replay_start_seeds_only_cf_pid_on_pid_flights(hover):
    r = closed_loop([hover], MODEL, controller="lqr", pre_roll=0.5)[0]
    assert r.seeded_integrals == {} and r.start == "replay"
    with pytest.raises(InputError, match="start must be one of"):
        closed_loop([hover], MODEL, start="own")
