"""Bad input to the library raises InputError before anything changes; NaN never reaches MuJoCo."""
import numpy as np
import pytest

from mjquad.controllers import BacksteppingController
from mjquad.errors import InputError
from mjquad.plant import MujocoPlant, hover_state
from mjquad.references import get_scenario
from mjquad.sim import simulate
from mjquad.vehicle.params import QuadParams


@pytest.fixture(scope="module")
def params():
    return QuadParams.from_mjcf()


def test_failed_reset_changes_nothing(params):
    c = BacksteppingController(params)
    c.reset(1)
    before = (c.n_vehicles, c._cs.copy(), c._buf.shape)
    with pytest.raises(InputError, match="position_loop"):
        c.reset(3, position_loop=[True, False])
    assert (c.n_vehicles, c._buf.shape) == (before[0], before[2]) and np.array_equal(c._cs, before[1])
    assert c.compute(0.0, hover_state(), np.zeros((6, 3))).wrench.shape == (1, 4)


@pytest.mark.parametrize("option", [{"filter_omega": -30.0}, {"filter_omega": np.nan}, {"tilt_max": 0.0},
                                    {"min_cos": 0.0}, {"filter_zeta": -1.0}])
def test_bad_controller_options(params, option):
    with pytest.raises(InputError):
        BacksteppingController(params, **option)


def test_bad_shapes_in_compute(params):
    c = BacksteppingController(params)
    with pytest.raises(InputError, match="shape"):
        c.compute(0.0, np.zeros(13), np.zeros((6, 3)))
    with pytest.raises(InputError, match="shape"):
        c.compute(0.0, np.zeros(12), np.zeros((5, 3)))


def test_non_finite_reference_is_bad_input(params):
    base = get_scenario("hover").reference

    def broken(t):
        R = base(t)
        R[..., 3, 0] = np.where(np.asarray(t) > 0.5, np.nan, R[..., 3, 0])
        return R
    with pytest.raises(InputError, match="not finite"):
        simulate(MujocoPlant(), BacksteppingController(params), broken, duration=1.0)


def test_nan_command_stops_that_rotor_and_spares_the_batch():
    plant = MujocoPlant(n_vehicles=2)
    plant.reset()
    w = plant.params.hover_speed
    plant.step(np.array([[np.nan, w, w, w], [w, w, w, w]]), n=5)
    assert np.all(np.isfinite(plant.data.ctrl))
    assert plant.rotor_speeds[0, 0] < w and plant.rotor_speeds[1, 0] == pytest.approx(w)
    np.testing.assert_allclose(plant.state[1], hover_state(), atol=1e-12)
