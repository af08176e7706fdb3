"""Long flights keep memory bounded: the log records every k-th control step beyond MAX_LOG_ROWS rows (the
controller and the physics still run at every step) and the reference is evaluated in chunks; what is stored
is said in log.meta and summary.json."""
from __future__ import annotations

import numpy as np
import pytest

from mjquad import BacksteppingController, MujocoPlant, get_scenario, simulate
from mjquad.sim import loop


@pytest.fixture(scope="module")
def full():
    plant = MujocoPlant()
    return simulate(plant, BacksteppingController(plant.params), get_scenario("helix"), duration=6.0)


@pytest.mark.parametrize("every", [1, 5, 7])
def test_a_decimated_log_holds_the_full_flights_rows(full, every):
    plant = MujocoPlant()
    log = simulate(plant, BacksteppingController(plant.params), get_scenario("helix"), duration=6.0,
                   log_every=every)
    assert log.meta["log_every"] == every and len(log.time) == -(-len(full.time) // every)
    for name in ("time", "state", "reference", "wrench_cmd", "omegas", "omegas_actual", "gains", "lyapunov"):
        np.testing.assert_array_equal(getattr(log, name), getattr(full, name)[::every], err_msg=name)


def test_beyond_max_rows_the_log_is_decimated_automatically(full, monkeypatch):
    """With MAX_LOG_ROWS = 700 a 3001-step flight records every 5th step (601 rows) and evaluates its
    reference in 5 chunks: the same rows as the full log, the same flight."""
    monkeypatch.setattr(loop, "MAX_LOG_ROWS", 700)
    plant = MujocoPlant()
    log = simulate(plant, BacksteppingController(plant.params), get_scenario("helix"), duration=6.0)
    assert log.meta["log_every"] == 5 and len(log.time) == 601 <= 700
    np.testing.assert_array_equal(log.state, full.state[::5])
    np.testing.assert_array_equal(log.reference, full.reference[::5])


def test_a_failure_between_recorded_rows_is_the_last_row(monkeypatch):
    """Roll gains that lose the 1 rad step: with every = 50 the failing sample 76 (not a multiple of 50) is
    still the last row, at t_fail, as in the full log."""
    gains = (64.0, 64.0, 4.0, 4.0, 3.0, 3.0, 2.0, 2.0)     # diverges at sample 76 (t = 0.152 s)
    plant = MujocoPlant()
    a = simulate(plant, BacksteppingController(plant.params, gains), get_scenario("step-roll"))
    b = simulate(plant, BacksteppingController(plant.params, gains), get_scenario("step-roll"), log_every=50)
    assert not a.ok and not b.ok and a.reason == b.reason and a.t_fail == b.t_fail
    k = len(a.time) - 1
    assert k % 50 != 0                              # the failure falls between recorded rows
    assert b.time[-1] == a.time[-1] == a.t_fail
    np.testing.assert_array_equal(b.state[-1], a.state[-1])
    np.testing.assert_array_equal(b.state[:-1], a.state[:k + 1:50][:len(b.state) - 1])


@pytest.mark.parametrize("bad", [0, -1, 2.5, True])
def test_log_every_is_checked(bad):
    from mjquad.errors import InputError
    plant = MujocoPlant()
    with pytest.raises(InputError, match="log_every"):
        simulate(plant, BacksteppingController(plant.params), get_scenario("hover"), duration=0.1, log_every=bad)
