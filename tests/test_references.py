"""Reference signals and named scenarios (mjquad.references)."""
import math

import numpy as np
import pytest

from mjquad import references as R
from mjquad.errors import InputError
from mjquad.vehicle import state as S

NAMES = ("hover", "step-roll", "step-pitch", "step-yaw", "step-z", "circle", "helix", "figure8")
STEPPED = {"step-roll": "phi", "step-pitch": "theta", "step-yaw": "psi", "step-z": "z"}
TRAJECTORIES = ("circle", "helix", "figure8")
CH = {name: i for i, name in enumerate(S.CHANNEL_NAMES)}
EPS = np.finfo(float).eps


def fd_check(f, t, h, bound):
    """Central differences of value and d1 against d1 and d2.

    The central difference has truncation error h^2/6 |f'''| and rounding error ~ eps * scale / h, where
    the scale covers |f| and the rounding of the argument omega * t (|t| |f'|). `bound` bounds the third
    and fourth derivatives of every channel on the grid.
    """
    lo, mid, hi = f(t - h), f(t), f(t + h)
    d_value = (hi[..., 0] - lo[..., 0]) / (2 * h)
    d_rate = (hi[..., 1] - lo[..., 1]) / (2 * h)
    scale = np.abs(mid).max() * (1.0 + np.abs(t).max())
    tol = h * h / 6.0 * bound + 8.0 * EPS * scale / h
    # tight enough to catch a derivative wrong by a part in 10^5
    assert tol < 1e-5 * max(1.0, np.abs(mid[..., 1:]).max())
    np.testing.assert_allclose(d_value, mid[..., 1], rtol=0, atol=tol)
    np.testing.assert_allclose(d_rate, mid[..., 2], rtol=0, atol=tol)


# ------------------------------------------------------------------------------------------ shapes
@pytest.mark.parametrize("name", NAMES)
def test_reference_shapes_and_float_matches_array(name):
    ref = R.get_scenario(name).reference
    t = np.linspace(0.0, 7.0, 29)
    out = ref(t)
    assert out.shape == (29, 6, 3) and out.dtype == float
    assert ref(0.25).shape == (6, 3)
    assert ref(np.float64(0.25)).shape == (6, 3)
    assert ref(np.array(0.25)).shape == (6, 3)
    assert ref([0.0, 1.0]).shape == (2, 6, 3)
    assert ref(np.empty(0)).shape == (0, 6, 3)
    for i in (0, 7, 28):
        np.testing.assert_allclose(ref(float(t[i])), out[i], rtol=1e-15, atol=1e-15)


@pytest.mark.parametrize("sig", [R.Constant(2.0), R.Step(1.0, 0.5), R.Ramp(0.1, 1.0), R.Sinusoid(0.5, 0.3)])
def test_signal_shapes(sig):
    assert sig(0.7).shape == (3,)
    t = np.linspace(0, 1, 11)
    out = sig(t)
    assert out.shape == (11, 3)
    np.testing.assert_allclose(sig(0.7), sig(np.array([0.7]))[0], rtol=1e-15, atol=0)


def test_channel_order_and_number_coercion():
    ref = R.ChannelReference(phi=1.0, theta=2.0, psi=3.0, z=4.0, x=5.0, y=6)
    for name, value in zip(("phi", "theta", "psi", "z", "x", "y"), (1, 2, 3, 4, 5, 6)):
        np.testing.assert_array_equal(ref(0.3)[CH[name]], [value, 0.0, 0.0])
    np.testing.assert_array_equal(R.ChannelReference()(np.arange(3.0)), np.zeros((3, 6, 3)))


# ------------------------------------------------------------------------------------ derivatives
@pytest.mark.parametrize("name", NAMES)
def test_scenario_derivatives_match_finite_differences(name):
    sc = R.get_scenario(name)
    # every scenario signal is a sinusoid with A w^3, A w^4 <= 0.4 (figure8 y: 0.75 * 0.8^3), a ramp or a
    # constant, so 1 bounds the third and fourth derivatives; steps are constant for t > 0
    t = np.linspace(0.01, sc.duration, 301)
    fd_check(sc.reference, t, 1e-4, 1.0)


def test_building_block_derivatives_random_parameters():
    rng = np.random.default_rng(7)
    for _ in range(20):
        a, w, ph, off, r, c = rng.uniform(-2, 2, 6)
        heading = R.Sinusoid(a, w, ph, off)
        refs = [R.ChannelReference(phi=R.Sinusoid(a, w, ph, off), theta=R.Ramp(r, c), psi=heading,
                                   z=R.Sinusoid(c, r, a, w)),
                R.Helix(radius=abs(r) + 0.1, omega=w, climb_rate=c, z0=off, heading=heading, center=(a, ph)),
                R.Figure8(amplitude=abs(a) + 0.1, omega=w, height=off, heading=heading, center=(r, c))]
        amp = max(abs(a), abs(c), abs(r) + 0.1) + 0.1
        rate = 2 * max(abs(w), abs(r))               # Figure8's y runs at 2 omega
        bound = amp * max(rate ** 3, rate ** 4)
        t = np.linspace(-3.0, 3.0, 61)
        for ref in refs:
            fd_check(ref, t, 1e-4, bound)


def test_sinusoid_closed_form():
    t = np.linspace(-2, 9, 50)
    out = R.Sinusoid(amplitude=0.5, omega=0.3, phase=0.2, offset=-1.0)(t)
    arg = 0.3 * t + 0.2
    np.testing.assert_allclose(out[:, 0], -1.0 + 0.5 * np.sin(arg), atol=1e-15)
    np.testing.assert_allclose(out[:, 1], 0.15 * np.cos(arg), atol=1e-15)
    np.testing.assert_allclose(out[:, 2], -0.045 * np.sin(arg), atol=1e-15)


# ------------------------------------------------------------------------------------------- steps
@pytest.mark.parametrize("name", list(STEPPED))
def test_paper_steps(name):
    sc = R.get_scenario(name)
    assert sc.duration == 5.0 and sc.position_loop is False
    stepped = STEPPED[name]
    t = np.concatenate([[0.0], np.linspace(1e-9, 5.0, 101)])
    out = sc.reference(t)
    target = 2.0 if stepped == "z" else 1.0            # z steps from the 1 m hover to 2 m
    np.testing.assert_array_equal(out[:, CH[stepped], 0], target)   # already at the target at t = 0
    np.testing.assert_array_equal(out[:, :, 1:], 0.0)               # ideal step: derivatives 0
    for other in ("phi", "theta", "psi", "x", "y"):
        if other != stepped:
            np.testing.assert_array_equal(out[:, CH[other], 0], 0.0)
    if stepped != "z":
        np.testing.assert_array_equal(out[:, CH["z"], 0], 1.0)      # altitude held at hover height
    np.testing.assert_array_equal(sc.initial_state, R.state_at(R.ChannelReference(z=1.0)))
    assert sc.initial_state[S.Z] == 1.0 and np.count_nonzero(sc.initial_state) == 1


def test_step_with_delay_and_base():
    sig = R.Step(amplitude=-0.5, t0=2.0, base=1.0)
    out = sig(np.array([-1.0, 1.999999, 2.0, 3.0]))
    np.testing.assert_array_equal(out[:, 0], [1.0, 1.0, 0.5, 0.5])
    np.testing.assert_array_equal(out[:, 1:], 0.0)


# -------------------------------------------------------------------------------------- trajectories
def test_helix_default_scenario():
    sc = R.get_scenario(R.DEFAULT_SCENARIO)
    assert R.DEFAULT_SCENARIO == "helix" and sc.name == "helix" and sc.duration == 15.0 and sc.position_loop
    t = np.linspace(0.0, 15.0, 751)
    out = sc.reference(t)
    x, y, z = out[:, CH["x"]], out[:, CH["y"]], out[:, CH["z"]]
    np.testing.assert_allclose(z[:, 0], 1.0 + 0.05 * t, atol=1e-14)     # climbs 0.05 m/s from 1 m
    np.testing.assert_allclose(z[:, 1], 0.05, atol=0)
    np.testing.assert_allclose(np.hypot(x[:, 0], y[:, 0]), 1.0, atol=1e-14)  # radius 1 m about the origin
    np.testing.assert_allclose(np.unwrap(np.arctan2(y[:, 0], x[:, 0])), 0.5 * t, atol=1e-12)  # 0.5 rad/s
    np.testing.assert_allclose(np.hypot(x[:, 1], y[:, 1]), 0.5, atol=1e-14)  # speed r w
    # centripetal acceleration -w^2 (p - c)
    np.testing.assert_allclose(x[:, 2], -0.25 * x[:, 0], atol=1e-15)
    np.testing.assert_allclose(y[:, 2], -0.25 * y[:, 0], atol=1e-15)
    np.testing.assert_allclose(out[:, CH["psi"], 0], 0.5 * np.sin(0.3 * t), atol=1e-15)
    np.testing.assert_array_equal(out[:, [CH["phi"], CH["theta"]]], 0.0)


def test_circle_and_figure8_geometry():
    circ = R.get_scenario("circle")
    assert circ.duration == pytest.approx(2 * math.pi / 0.5, rel=1e-15)    # one lap
    t = np.linspace(0.0, circ.duration, 401)
    out = circ.reference(t)
    np.testing.assert_allclose(np.hypot(out[:, CH["x"], 0], out[:, CH["y"], 0]), 1.0, atol=1e-14)
    np.testing.assert_array_equal(out[:, CH["z"]], np.tile([1.5, 0.0, 0.0], (401, 1)))
    np.testing.assert_allclose(out[-1], out[0], atol=1e-14)                # closes after the lap

    f8 = R.get_scenario("figure8")
    assert f8.duration == pytest.approx(2 * math.pi / 0.4, rel=1e-15)      # one period
    t = np.linspace(0.0, f8.duration, 401)
    out = f8.reference(t)
    np.testing.assert_allclose(out[:, CH["x"], 0], 1.5 * np.sin(0.4 * t), atol=1e-14)
    np.testing.assert_allclose(out[:, CH["y"], 0], 0.75 * np.sin(0.8 * t), atol=1e-14)
    np.testing.assert_array_equal(out[:, CH["z"], 0], 1.5)
    np.testing.assert_allclose(out[-1], out[0], atol=1e-14)
    for sc in (circ, f8):
        np.testing.assert_array_equal(sc.reference(t)[:, [CH["phi"], CH["theta"], CH["psi"]]], 0.0)


def test_circle_is_a_helix_without_climb():
    c = R.Circle(radius=2.0, omega=-0.3, z0=0.5, center=(1.0, -1.0))
    h = R.Helix(radius=2.0, omega=-0.3, climb_rate=0.0, z0=0.5, center=(1.0, -1.0))
    t = np.linspace(0, 10, 21)
    np.testing.assert_array_equal(c(t), h(t))
    np.testing.assert_allclose(c(0.0)[CH["x"]], [3.0, 0.0, -0.09 * 2.0], atol=1e-15)
    np.testing.assert_allclose(c(0.0)[CH["y"]], [-1.0, -0.6, 0.0], atol=1e-15)


# ---------------------------------------------------------------------------------- initial states
@pytest.mark.parametrize("name", NAMES)
def test_initial_state_sits_on_reference(name):
    sc = R.get_scenario(name)
    X, r0 = sc.initial_state, sc.reference(0.0)
    assert X.shape == (12,)
    assert X[S.PHI] == X[S.DPHI] == X[S.THETA] == X[S.DTHETA] == 0.0      # level, not rolling
    for c, (ch, i) in enumerate(S.CHANNELS):
        if ch == STEPPED.get(name):
            continue                                                     # the step is ahead of the state
        assert X[i] == r0[c, 0], ch
        assert X[i + 1] == r0[c, 1], ch
    if name in TRAJECTORIES:
        assert np.hypot(X[S.DX], X[S.DY]) > 0.4                          # starts moving with the reference
    with pytest.raises(ValueError):
        X[0] = 1.0                                                       # read-only


# ----------------------------------------------------------------------------------- registry, errors
def test_registry():
    assert R.scenario_names() == NAMES
    assert tuple(R.SCENARIOS) == NAMES
    with pytest.raises(TypeError):
        R.SCENARIOS["new"] = R.get_scenario                                  # explicit, read-only
    for name in NAMES:
        sc = R.get_scenario(name)
        assert sc.name == name and sc.description
        assert sc.position_loop is (name not in STEPPED)
    assert R.get_scenario("hover").duration == 5.0


@pytest.mark.parametrize("bad", ["nope", "Helix", "", None])
def test_unknown_scenario_message(bad):
    with pytest.raises(InputError) as info:
        R.get_scenario(bad)
    msg = str(info.value)
    assert repr(bad) in msg and "\n" not in msg
    assert all(name in msg for name in NAMES)


def test_determinism():
    for name in NAMES:
        a, b = R.get_scenario(name), R.get_scenario(name)
        assert a is not b
        t = np.linspace(0, a.duration, 97)
        np.testing.assert_array_equal(a.reference(t), b.reference(t))
        np.testing.assert_array_equal(a.initial_state, b.initial_state)


def test_with_duration():
    sc = R.get_scenario("helix")
    short = sc.with_duration(3)
    assert short.duration == 3.0 and sc.duration == 15.0
    assert short.reference is sc.reference and short.name == "helix"
    for bad in (0, -1.0, float("nan"), float("inf"), "5"):
        with pytest.raises(InputError, match="duration"):
            sc.with_duration(bad)


def test_bad_parameters_are_input_errors():
    with pytest.raises(InputError, match="radius"):
        R.Helix(radius=float("nan"))
    with pytest.raises(InputError, match="omega"):
        R.Sinusoid(omega=float("inf"))
    with pytest.raises(InputError, match="'x'"):
        R.ChannelReference(x="1 m")
    with pytest.raises(InputError, match="initial_state"):
        R.Scenario("s", "", R.ChannelReference(), 1.0, np.zeros(11), True)
