"""LQRController designs on a linear model it is handed (a plant, or anything with ``linearize`` and
``timestep``); given none, on the vehicle of its params' file (mjquad.vehicle.hover_model), with the gains it
gets from the plant of that file, bit for bit: MuJoCo's linearisation, the analytic model on RK4, the analytic
model of params without a file."""
import dataclasses

import mujoco
import numpy as np
import pytest

from mjquad import DEFAULT_MODEL
from mjquad.controllers.lqr import LQRController
from mjquad.plant import AnalyticPlant, MujocoPlant
from mjquad.vehicle.hover_model import design_model


def _rk4_model(tmp_path):
    spec = mujoco.MjSpec.from_file(str(DEFAULT_MODEL))
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_RK4
    path = tmp_path / "rk4.xml"
    spec.compile()
    path.write_text(spec.to_xml())
    return path


def _same(a: LQRController, b: LQRController) -> None:
    for what in ("K", "K_attitude"):
        assert np.array_equal(getattr(a, what), getattr(b, what)), what
    for what in ("A", "B", "Ad", "Bd", "dt", "states", "source"):
        assert np.array_equal(getattr(a.design, what), getattr(b.design, what)), what


@pytest.mark.parametrize("ideal", [False, True])
@pytest.mark.parametrize("airframe", [None, "tests/airframes/xframe.xml", "tests/airframes/cf2_menagerie_style.xml",
                                      "rk4"])
@pytest.mark.parametrize("dt", [0.002, 0.004])
def test_lqr_without_a_plant_designs_as_with_the_plant_of_its_file(tmp_path, airframe, ideal, dt):
    path = _rk4_model(tmp_path) if airframe == "rk4" else (DEFAULT_MODEL if airframe is None else airframe)
    file_plant = MujocoPlant(path, ideal=ideal)
    params = file_plant.params
    bare = LQRController(params, ideal=ideal)
    rk4 = file_plant.model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert rk4 == (airframe in ("rk4", "tests/airframes/cf2_menagerie_style.xml"))
    if rk4:    # MuJoCo does not linearise RK4: the analytic model at the file's step
        plant = AnalyticPlant(params, ideal=ideal, timestep=file_plant.timestep)
    else:
        plant = file_plant
    given = LQRController(params, ideal=ideal, plant=plant)
    assert bare.default_period() == given.default_period()
    _same(bare, given)                                 # at construction: the default period
    bare.reset(1, dt=dt)
    given.reset(1, dt=dt)
    _same(bare, given)
    assert bare.design.source == ("analytic" if rk4 else "mujoco")


@pytest.mark.parametrize("ideal", [False, True])
def test_lqr_without_a_file_designs_on_the_analytic_model_of_its_params(ideal):
    params = dataclasses.replace(MujocoPlant().params, source=None)
    assert design_model(params, ideal=ideal) is None
    bare = LQRController(params, ideal=ideal)
    assert bare.default_period() == 0.002
    for dt in (0.002, 0.005):
        bare.reset(1, dt=dt)
        given = LQRController(params, ideal=ideal, plant=AnalyticPlant(params, ideal=ideal, timestep=dt))
        given.reset(1, dt=dt)
        _same(bare, given)
        assert bare.design.source == "analytic"


IDENTIFIED = "assets/crazyflie21.xml"       # its four motors have MuJoCo's actuator delay (4 ms)


def _delay_free_copy(tmp_path):
    """The identified model's file with the actuators' delay attributes deleted from its text."""
    import re
    from pathlib import Path
    text = Path(IDENTIFIED).read_text()
    stripped = re.sub(r'\s(delay|nsample|interp)="[^"]*"', "", text)
    assert stripped != text and 'delay="' not in stripped
    path = tmp_path / "crazyflie21_no_delay.xml"
    path.write_text(stripped)
    return path


@pytest.mark.parametrize("ideal", [False, True])
def test_lqr_on_a_model_with_actuator_delay_designs_on_the_same_model_without_it(tmp_path, ideal):
    """mjd_transitionFD refuses a model with actuator delays: MujocoPlant.linearize says so in one InputError;
    LQR (no plant given) designs on the model without the delay -- bit for bit the design on the file with
    the delay attributes deleted -- and holds the hover on the delayed model."""
    from mjquad import InputError, get_scenario, simulate
    plant = MujocoPlant(IDENTIFIED, ideal=ideal)
    assert np.all(plant.model.actuator_delay > 0)
    with pytest.raises(InputError, match="delay"):
        plant.linearize()
    no_delay = MujocoPlant(_delay_free_copy(tmp_path), ideal=ideal)
    a = LQRController(plant.params, ideal=ideal)
    b = LQRController(no_delay.params, ideal=ideal, plant=no_delay)
    same = [np.array_equal(a.K, b.K), np.array_equal(a.K_attitude, b.K_attitude),
                   np.array_equal(a.design.Ad, b.design.Ad), np.array_equal(a.design.Bd, b.design.Bd)]
    assert all(same), same
    log = simulate(plant, a, get_scenario("hover"), duration=2.0)
    z = np.asarray(log.state).reshape(-1, 12)[:, 6]
    assert log.status == "ok" and np.all(np.abs(z - 1.0) < 0.05), (log.status, z.min(), z.max())
