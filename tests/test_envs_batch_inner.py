"""The environments' C-side inner loop on MuJoCo's batch engine (mjquad.envs.inner_batch): every agent step in
one Batch.step per fleet, the compiled inner loop run per simulation (checked through each simulation's count
of hook calls), and the same observations, rewards, terminations, truncations, infos and state rows bit for
bit as the Python loop over BatchPlant.step (and so as a QuadEnv seeded seed + i: tests/test_envs_batch.py),
at 1, 3 and 64 vehicles, 1 and 2 threads, every action kind, with the randomisation's noise, delays, gusts and
perturbed vehicles, through episode ends and a state MuJoCo resets."""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mjquad import envs
from mjquad.envs import inner_batch
from mjquad.envs.fleet import Fleet
from mjquad.envs.inner_batch import BatchInnerLoop
from mjquad.plant import MujocoPlant
from mjquad.plant.batch_plant import BatchPlant
from mjquad.sim import cloop
from mjquad.sim.cloop_kernel import CALLS

SEED = 11
CRAZYFLIE = Path(__file__).parent / "airframes" / "crazyflie.xml"


def _counted(f: Fleet) -> list:
    """Wrap the fleet's inner loop: per agent step, whether it flew it and each simulation's hook calls."""
    loop = f.inner_loop
    assert isinstance(loop, BatchInnerLoop)
    run, seen = loop.run, []

    def counted():
        ok = run()
        assert loop._table is not None
        seen.append((ok, loop._table[:, CALLS].copy()))
        return ok
    loop.run = counted
    return seen


def _fly(n: int, threads: int, action: str, randomize: str | None, c_side: bool, steps: int = 15,
         model=None) -> tuple[list, list]:
    """A VectorEnv of n on the batch under seeded random actions (the SAME_STEP autoreset restarts episodes):
    per step the observations, rewards, terminations, truncations, infos and every simulation's state row."""
    v = envs.VectorEnv("recover", num_envs=n, seed=SEED, threads=threads, time_limit=0.1, randomize=randomize,
                       action=action, model=model)
    f = v.fleet
    assert f.engine == "batch" and isinstance(f.plant, BatchPlant) and f.plant.batch.nthread == threads
    assert f.inner_why is None and isinstance(f.inner_loop, BatchInnerLoop)
    seen: list = []
    if c_side:
        seen = _counted(f)
    else:
        f.inner_loop = None
    out: list[Any] = [v.reset(seed=SEED)]
    rng = np.random.default_rng(3)
    ends = np.zeros(n, int)
    for _ in range(steps):
        r = v.step(rng.uniform(-1.0, 1.0, (n, 4)))
        ends += r[2] | r[3]
        out.append((r, _rows(f), f.history.copy()))
    assert ends.min() >= 1                    # every vehicle's episode ended and restarted
    return out, seen


def _rows(f: Fleet) -> tuple[np.ndarray, np.ndarray]:
    """A copy of every simulation's state row but its userdata, and the userdata less the batch's own tag (each
    batch has its own: mjquad.plant.batch.tag_rows), which is each simulation's index + 1."""
    assert isinstance(f.plant, BatchPlant)
    p = f.plant
    return p.batch.state[:, p._cols].copy(), p.userdata - p.tag


def _equal(a: Any, b: Any) -> bool:
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    if isinstance(a, (tuple, list)):
        return len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray) and a.dtype == object:      # the infos' per-vehicle dicts and strings
        return isinstance(b, np.ndarray) and a.shape == b.shape and _equal(a.tolist(), b.tolist())
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(a, b, equal_nan=a.dtype.kind == "f" if isinstance(a, np.ndarray) else False)
    return a == b or (a != a and b != b)


@pytest.mark.parametrize("n, threads, action, randomize", [
    (1, 1, "rotors", "all"),
    (1, 1, "attitude", "all"),
    (3, 2, "wrench", "all"),
    (3, 1, "attitude", "delay"),
    (3, 2, "rotors", None),                  # a constant map without gusts or delay: one hold an agent step
    (64, 2, "attitude", "all"),
    (64, 1, "wrench", "all"),
    (64, 2, "rotors", "all"),
])
def test_one_batch_step_an_agent_step_bit_for_bit(n, threads, action, randomize):
    """Every agent step flown by the C-side inner loop in one Batch.step (each simulation's hook ran every
    physics step of it: calls = n_sub), and everything the env returns and every state row equal to the
    Python loop's bit for bit."""
    a, seen = _fly(n, threads, action, randomize, True)
    b, _ = _fly(n, threads, action, randomize, False)
    n_sub = 10
    assert len(seen) == 15 and all(ok and np.all(calls == n_sub) for ok, calls in seen)
    assert _equal(a, b)


@pytest.mark.parametrize("action", ["rotors", "attitude"])
def test_an_airframe_without_rotor_bodies_bit_for_bit(action):
    """The Crazyflie (no rotor bodies: the hinge speeds are each simulation's scratch row)."""
    a, seen = _fly(3, 2, action, "all", True, model=CRAZYFLIE)
    b, _ = _fly(3, 2, action, "all", False, model=CRAZYFLIE)
    assert seen and all(ok for ok, _ in seen)
    assert _equal(a, b)


def test_ideal_motors_bit_for_bit():
    """A plant without motor lag (the speeds set once a hold, act = ctrl after it)."""
    runs = []
    for c_side in (True, False):
        f = Fleet("recover", n=3, action="attitude", randomize="all", time_limit=0.1, engine="batch")
        f.plant = BatchPlant(MujocoPlant(ideal=True), 3, threads=2)
        f.perturber = f.plant.perturber()
        f.inner_loop = BatchInnerLoop(f)
        seen = _counted(f) if c_side else None
        if not c_side:
            f.inner_loop = None
        f.reset(np.ones(3, bool), [1, 2, 3])
        rng = np.random.default_rng(0)
        out = []
        for _ in range(8):
            f.set_action(rng.uniform(-1.0, 1.0, (3, 4)))
            f.advance()
            out.append((f.observation(), f.reward.copy(), f.codes.copy(), _rows(f)))
        if seen is not None:
            assert len(seen) == 8 and all(ok for ok, _ in seen)
        runs.append(out)
    assert _equal(*runs)


def test_a_state_mujoco_resets_is_flown_again_by_the_python_loop_and_ends_that_vehicle_only():
    """Vehicle 1 of 3 starts where MuJoCo cannot step it (start_scale 1e6): MuJoCo resets that simulation in
    the agent step, the C-side run gives the step back (every row restored) and the Python loop flies it, so
    vehicle 1 ends "diverged" as on the Python loop and the others fly on; the next agent steps (the reset
    simulation's index written back into its userdata) are the C-side loop's again, the same numbers."""
    runs = []
    for c_side in (True, False):
        f = Fleet("recover", n=3, engine="batch")
        seen = _counted(f) if c_side else None
        if not c_side:
            f.inner_loop = None
        f.reset(np.ones(3, dtype=bool), [1, 2, 3])
        f.start_scale = 1e6
        f.reset(np.array([False, True, False]), [2])
        f.start_scale = 1.0
        out = []
        for k in range(4):
            f.set_action(np.zeros((3, 4)))
            f.advance()
            out.append(([f.status(i) for i in range(3)], f.X.copy(), f.reward.copy(), _rows(f)))
            if k == 1:
                f.reset(np.array([False, True, False]), [5])
        assert [s[0] for s in out[0][0]] == ["ok", "diverged", "ok"]
        if seen is not None:
            assert [ok for ok, _ in seen] == [False, True, True, True]
        runs.append(out)
    assert _equal(*runs)


def test_the_batch_step_is_given_up_where_the_hook_cannot_hold():
    """While another C-side loop of the process holds the hook lock the agent step is the Python loop's, the
    same numbers; a fleet of a user's action map keeps the Python loop, with the reason."""
    ref = Fleet("hover", n=2, action="attitude", engine="batch")
    ref.inner_loop = None
    fl = Fleet("hover", n=2, action="attitude", engine="batch")
    for f in (ref, fl):
        f.reset(np.ones(2, bool), [4, 5])
        f.set_action(np.array([[0.1, 0.2, -0.1, 0.3], [0.0, -0.2, 0.1, 0.2]]))
    assert fl.inner_loop is not None
    with cloop._LOCK:
        assert fl.inner_loop.run() is False
        fl.advance()
    ref.advance()
    fl.advance()
    ref.advance()
    assert all(np.array_equal(x, y) for x, y in zip(_rows(fl), _rows(ref)))
    assert np.array_equal(fl.action_map.psi_d, ref.action_map.psi_d)

    class Mine(type(fl.action_map)):
        pass
    g = Fleet("hover", n=2, engine="batch")
    g.action_map = Mine(g.mixer, 2, g.inner_dt)
    assert "Mine" in (inner_batch.unsupported(g) or "")
    v = envs.VectorEnv("hover", num_envs=2, seed=0, observation="estimate")
    assert v.fleet.inner_loop is None and "sensing" in (v.fleet.inner_why or "")


def test_the_hook_takes_no_mjdata_but_its_own_batchs():
    """While a fleet's batch hook is active, an mjData of the same model whose userdata names one of its
    simulations' indices (a user's own, or another batch's: each batch carries its own tag) is left alone: its
    ctrl stays 0 and the hook's table keeps no trace of it."""
    import mujoco

    from mjquad.sim import cloop
    from mjquad.sim.cloop_kernel import ACTIVE, DATA
    v = envs.VectorEnv("hover", num_envs=3, seed=0, threads=2)
    f = v.fleet
    loop = f.inner_loop
    v.reset(seed=0)
    v.step(np.tile(f.hover_action(), (3, 1)))
    other = envs.VectorEnv("hover", num_envs=3, seed=0, threads=1).fleet.plant     # another batch, its own tag
    assert isinstance(loop, BatchInnerLoop) and loop.hook is not None
    assert isinstance(f.plant, BatchPlant) and isinstance(other, BatchPlant) and other.tag != f.plant.tag
    model = f.plant.batch.model
    for ud in (1.0, 2.0, 3.0, other.tag + 2.0, f.plant.tag - 1.0):
        d = mujoco.MjData(model)
        d.userdata[0] = ud
        with cloop.holding(loop.hook, loop._fill) as held:
            assert held
            loop.hook.ci[ACTIVE] = 1
            mujoco.mj_forward(model, d)
            loop.hook.ci[ACTIVE] = 0
        assert np.all(d.ctrl == 0.0), ud
        table = loop._table
        assert table is not None and d._address not in table[:, DATA], ud


def test_a_python_loop_fleet_beside_a_c_side_one_in_another_thread_flies_as_alone():
    """Two fleets of the same vehicle in two threads, one on the batch's C-side inner loop and one on the Python
    loop: the Python-loop fleet's state rows are those it flies alone, bit for bit (its simulations' userdata
    name indices the other's hook would otherwise take)."""
    import threading

    def make(c_side: bool):
        v = envs.VectorEnv("hover", num_envs=16, seed=0, threads=1)
        if not c_side:
            v.fleet.inner_loop = None
        v.reset(seed=0)
        return v

    def fly(v, steps: int, out: list):
        A = np.tile(v.fleet.hover_action(), (v.num_envs, 1))
        rng = np.random.default_rng(1)
        for _ in range(steps):
            out.append(v.fleet.plant.batch.state.copy())
            v.step(A + 0.1 * rng.standard_normal(A.shape))
    alone: list = []
    fly(make(False), 40, alone)
    a, b = make(True), make(False)
    out_a: list = []
    out_b: list = []
    threads = [threading.Thread(target=fly, args=(a, 400, out_a)), threading.Thread(target=fly, args=(b, 40, out_b))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    plant = b.fleet.plant
    assert isinstance(plant, BatchPlant)
    cols = plant._cols                               # the userdata (each batch's own tag) aside
    assert len(out_b) == len(alone) == 40
    for k, (x, y) in enumerate(zip(alone, out_b)):
        np.testing.assert_array_equal(x[:, cols], y[:, cols], err_msg=f"agent step {k}")
