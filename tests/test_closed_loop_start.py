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
    with pytest.raises(InputError, match="one time"):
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


SHIPPED = ROOT / "tests" / "data" / "nanobench"


def test_validate_refuses_a_start_without_the_closed_loop(tmp_path, capsys):
    from mjquad.apps.validate import main
    assert main(["--flights", str(SHIPPED / "B3_figure8_slow_rep1.csv.gz"), "--closed-loop-start", "position",
                 "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "--closed-loop-start" in err and "--closed-loop" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("start", ["position", "replay"])
def test_validate_flies_the_start_it_is_asked_for(tmp_path, start):
    import json

    from mjquad.apps.validate import main
    out = tmp_path / "v"
    assert main(["--flights", str(SHIPPED / "B3_figure8_slow_rep1.csv.gz"), "--closed-loop", "--closed-loop-start",
                 start, "--baseline-model", "none", "--no-translational", "--no-figures", "--every", "5",
                 "--out", str(out)]) == 0
    block = json.loads((out / "validation.json").read_text())["closed_loop"]
    e = block["flights"]["B3_figure8_slow_rep1"]
    assert block["start"] == start == e["start"]
    assert (set(e["seeded_integrals"]) == {"x", "y", "z"}) == (start == "replay")
    assert "figures/" not in (out / "report.md").read_text()            # --no-figures: none drawn, none linked


@pytest.fixture(scope="module")
def shipped():
    from mjquad.flightdata import load_nanobench
    return {n: load_nanobench(SHIPPED / f"{n}.csv.gz")
            for n in ("B3_figure8_slow_rep1", "B3_figure8_medium_rep2", "B9_trefoil_medium_rep1")}


def _spy(monkeypatch):
    """Records every CfPidController.set_integrals: (computes done before it, values, vehicles, z after)."""
    calls = []
    orig = CfPidController.set_integrals

    def spy(self, values, vehicles=None):
        orig(self, values, vehicles)
        calls.append((self._calls, values, vehicles, self.law.z.integ.copy()))
    monkeypatch.setattr(CfPidController, "set_integrals", spy)
    return calls


@pytest.mark.parametrize("order", [(0, 1, 2), (2, 1, 0)])
def test_a_batch_seeds_each_vehicle_its_own_flights_integrals(shipped, monkeypatch, order):
    """Two PID flights and a Mellinger one flown by cf-pid in one batch, in either order: each PID flight's
    vehicle gets its own flight's integrals at t0 (pid_integrals of that flight alone), at the first step
    off the pre-roll's hold, and flies bit for bit as it does alone; the Mellinger flight gets none."""
    names = list(shipped)
    flights = [shipped[names[i]] for i in order]
    alone = {n: closed_loop([shipped[n]], MODEL, controller="cf-pid", pre_roll=0.5)[0] for n in names[:2]}
    calls = _spy(monkeypatch)
    res = closed_loop(flights, MODEL, controller="cf-pid", pre_roll=0.5)
    assert len(calls) == 1 and calls[0][0] == 250                   # 0.5 s at 500 Hz: the step at 0.5 s
    _, values, vehicles, z = calls[0]
    pid = [j for j, f in enumerate(flights) if f.controller == "pid"]
    assert list(vehicles) == pid and len(pid) == 2
    for j, (f, r) in enumerate(zip(flights, res)):
        assert r.name == f.name
        if f.controller != "pid":
            assert r.seeded_integrals == {}
            continue
        want = pid_integrals([f], [flown_segment(f).t0])[0]
        assert r.seeded_integrals == {k: want[k] for k in ("x", "y", "z")}
        assert z[j] == want["z"]
        np.testing.assert_array_equal(r.sim_pos, alone[f.name].sim_pos)


@pytest.mark.parametrize("pre_roll", [0.0, 0.5])
def test_what_the_pre_roll_holds_and_when_the_seed_lands(shipped, monkeypatch, pre_roll):
    """The reference cf-pid gets in the pre-roll: the vehicle's own t0 position for "position" and "replay",
    the first setpoint for "setpoint"; the seed is set before the first step off the hold (with no pre-roll,
    before the first step, and it survives the firmware's reinitialisation)."""
    f = shipped["B3_figure8_medium_rep2"]
    seg = flown_segment(f)
    x0 = f.X[seg.start]
    refs = []
    orig = CfPidController.compute

    def compute(self, t, X, ref):
        refs.append((t, np.array(ref)[:, [4, 5, 3], 0].copy()))
        return orig(self, t, X, ref)
    monkeypatch.setattr(CfPidController, "compute", compute)
    calls = _spy(monkeypatch)
    for start in STARTS:
        refs.clear()
        calls.clear()
        r = closed_loop([f], MODEL, pre_roll=pre_roll, start=start)[0]
        first = refs[0][1][0]
        if pre_roll and start != "setpoint":
            np.testing.assert_array_equal(first, x0[[8, 10, 6]])
        if pre_roll and start == "setpoint":
            np.testing.assert_array_equal(first, r.setpoint[0])
        if start == "replay":
            (n, _, _, z), = calls
            assert n == round(pre_roll * 500)
            off = next(k for k, (t, _) in enumerate(refs) if t >= pre_roll)
            assert off == n and np.allclose(refs[off][1][0], r.setpoint[0])
            assert z[0] == r.seeded_integrals["z"]
        else:
            assert not calls
    assert any(abs(a - b) > 1e-3 for a, b in zip(x0[[8, 10, 6]], r.setpoint[0]))   # the two holds differ


def test_the_kept_integrals_are_kept_once():
    """What set_integrals sets before the first step survives that step's reinitialisation, not a later one
    (a mode change later reinitialises every PID, as the firmware does)."""
    from mjquad.controllers.crazyflie.frames import FwState, Setpoint
    n = 1
    z3 = np.zeros((n, 3))

    def sp(mode):
        return Setpoint(position=z3, velocity=z3, acceleration=z3, attitude=z3, attitude_rate=z3,
                        thrust=np.zeros(n), mode=np.full((n, 7), mode))
    state = FwState(position=z3, velocity=z3, attitude=z3, quaternion=np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)))
    law = CfPidLaw(n)
    law.set_integrals({"z": 0.8})
    law.step(0, sp(1), state, z3)
    assert law.z.integ[0] == 0.8
    law.step(2, sp(2), state, z3)            # to velocity mode: a mode change, which reinitialises every PID
    assert law.z.integ[0] == 0.0             # (a disabled mode would zero it on any account: not a check)
    law.step(4, sp(1), state, z3)
    assert law.z.integ[0] == 0.0


def test_setting_vz_for_some_vehicles_keeps_the_warm_start_of_the_others():
    from mjquad import MujocoPlant
    params = MujocoPlant(MODEL).params
    X = np.zeros((2, 12))
    X[:, 6] = 1.0
    ref = np.zeros((2, 6, 3))
    ref[:, 3, 0] = 1.0
    plain, partial = CfPidController(params), CfPidController(params)
    for c in (plain, partial):
        c.reset(2, dt=0.002)
    partial.set_integrals({"vz": [0.25]}, vehicles=[1])
    plain.compute(0.0, X, ref)
    partial.compute(0.0, X, ref)
    assert partial.law.vz.integ[0] == plain.law.vz.integ[0] > 0.5
    assert np.isclose(partial.law.vz.integ[1], 0.25, atol=1e-9)


@pytest.mark.parametrize("values, vehicles, match", [
    ({"z": 1.0}, [5], "vehicles must be"), ({"z": 1.0}, [0.5], "vehicles must be"), ({"z": 1.0}, "a", "vehicles must be"),
    ({"z": 1.0}, [True], "vehicles must be"), ([1, 2], None, "must map"), (None, None, "must map"),
    ("z", None, "must map"), ({"z": "abc"}, None, "finite"), ({"z": 1 + 2j}, None, "finite"),
    ({"z": [[1.0, 2.0]]}, None, "finite"),
])
def test_set_integrals_refuses_what_it_cannot_set_and_sets_nothing(values, vehicles, match):
    law = CfPidLaw(2)
    with pytest.raises(InputError, match=match):
        law.set_integrals(values, vehicles)
    with pytest.raises(InputError, match="no PID 'w'"):
        law.set_integrals({"z": 5.0, "w": 1.0})
    assert np.all(law.z.integ == 0.0) and law.keep_once == {}          # all or nothing


@pytest.mark.parametrize("at", [5.0, "abc", [None], [[5.0]]])
def test_pid_integrals_refuse_times_that_are_not_one_per_flight(flown, at):
    with pytest.raises(InputError, match="one time|nan s is outside"):
        pid_integrals([flown[0]], at)


def test_pid_integrals_refuse_what_is_not_a_flight_or_past_the_last_tick(flown):
    f = flown[0]
    with pytest.raises(InputError, match="not a Flight"):
        pid_integrals(["x"], [1.0])
    last = float(f.t[-1])
    step = 1.0 / 500
    if np.ceil(last / step - 1e-9) * step > last:                      # the log ends inside a tick
        with pytest.raises(InputError, match="last tick"):
            pid_integrals([f], [last])
    with pytest.raises(InputError, match="last tick"):
        pid_integrals([dataclasses.replace(f, t=f.t - f.t[-1] + 1.0 + 1e-4)], [1.0 + 1e-4])


def test_a_start_that_is_not_one_is_refused_everywhere(hover):
    from mjquad.sim2real.blocks import closed_loop_block
    with pytest.raises(InputError, match="start must be one of"):
        closed_loop([hover], MODEL, start=np.array(["replay", "x"]))
    with pytest.raises(InputError, match="start must be one of"):
        closed_loop_block([dataclasses.replace(hover, segments=())], MODEL, start="bogus")
