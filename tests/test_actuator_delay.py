"""A model whose actuators have a delay (MuJoCo's ``delay``: the identified Crazyflie, 4 ms): a reset puts
the reset's command in the delay buffers, and the GA's hold linearisation carries the buffers as states, so
its infinite-horizon tail equals the ISE of flying on."""
from __future__ import annotations

import numpy as np
import pytest

from mjquad import DEFAULT_MODEL
from mjquad.controllers.gains import DEFAULT_BACKSTEPPING
from mjquad.plant.mujoco import MujocoPlant
from mjquad.tuning.cost import TuningProblem, evaluate
from mjquad.vehicle import state as S

CRAZYFLIE = str(DEFAULT_MODEL.parent / "crazyflie21.xml")


def test_reset_fills_the_delay_buffers_with_the_reset_command():
    plant = MujocoPlant(CRAZYFLIE, n_vehicles=2)
    assert plant.command_history == 5
    w = np.array([[2000.0, 2100.0, 2200.0, 2300.0], [1900.0, 1900.0, 1900.0, 1900.0]])
    plant.reset(None, w)
    hist = plant.read_command_history()
    assert hist.shape == (2, 4, 5)
    np.testing.assert_array_equal(hist, np.repeat(plant.params.commands(w)[..., None], 5, axis=-1))


def test_a_reset_in_hover_hovers_through_the_delay():
    """The hover command held for the 4 ms delay: the vehicle does not sag (with empty buffers the rotors got
    0 for the delay, and it fell at about 1 m/s^2)."""
    plant = MujocoPlant(CRAZYFLIE, n_vehicles=2)
    plant.reset()
    plant.step(np.tile(plant.params.hover_speeds, (2, 1)), 4)
    assert np.all(np.abs(plant.state[:, S.DZ]) < 1e-9), plant.state[:, S.DZ]


def test_command_history_round_trip_oldest_first():
    plant = MujocoPlant(CRAZYFLIE)
    plant.step(np.full(4, 1500.0), 3)          # the ring buffer's cursor has moved
    v = np.arange(20.0).reshape(1, 4, 5) * 1e-3
    plant.set_command_history(v)
    np.testing.assert_array_equal(plant.read_command_history(), v)
    plant.step(np.full(4, 0.0), 1)               # one more sample in, the oldest out
    np.testing.assert_array_equal(plant.read_command_history()[0, :, :4], v[0, :, 1:])


@pytest.mark.parametrize("scenario", ["step-pitch", "step-yaw", "step-z"])
def test_tail_on_a_delayed_model_equals_flying_on(scenario):
    """Oracle: the 1 s run plus its linearised tail against the same run flown for 10 s without a tail."""
    k = np.array(DEFAULT_BACKSTEPPING)
    tail = evaluate(k, TuningProblem(model=CRAZYFLIE, scenarios=(scenario,)))
    long = evaluate(k, TuningProblem(model=CRAZYFLIE, scenarios=(scenario,), tail=False, horizon=10.0))
    assert np.isnan(tail.t_fail).all() and tail.growth[0, 0] < 0
    # the stepped channel to 1e-4; the others (the altitude's sag in an attitude step, second order) to 1e-5 m^2 s
    np.testing.assert_allclose(tail.channel_ise((scenario,)), long.channel_ise((scenario,)), rtol=1e-4)
    np.testing.assert_allclose(tail.ise[0, 0], long.ise[0, 0], rtol=0, atol=1e-5)


def test_the_shipped_crazyflie_gains_are_what_their_cost_says(assert_stored_costs):
    """assets/gains/crazyflie21_ga.json (tune.py --model assets/crazyflie21.xml --step-size 0.25): tuned on
    today's model (its SHA), its cost is what its gains score on its problem, and it beats the defaults."""
    import hashlib
    import json
    from pathlib import Path
    shipped = json.loads((Path(CRAZYFLIE).parent / "gains" / "crazyflie21_ga.json").read_text())
    meta = shipped["meta"]
    assert meta["provenance"]["model_sha256"] == hashlib.sha256(Path(CRAZYFLIE).read_bytes()).hexdigest(), \
        f"assets/crazyflie21.xml changed since its gains were tuned: re-run {meta['command']}"
    P = TuningProblem(model=CRAZYFLIE, step_size=0.25)
    assert meta["problem"] == dict(P.describe(), model="assets/crazyflie21.xml")
    b = evaluate(np.array(shipped["k"]), P)
    assert_stored_costs(shipped, P, b)
    assert np.isnan(b.t_fail).all() and shipped["cost"] < 0.5 * shipped["reference"]["cost"]
