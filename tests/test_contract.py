"""Contract tests of the controller seam, written from the documentation only.

Oracle sources: README.md ("From Python", "Your own controller: the contract"), docs/DESIGN.md,
docs/MODEL_AND_CONTROL.md (§2 state and frames, §3 mixer, §4 back-stepping) and the docstrings of the public
API (``mjquad.Command``, ``simulate``, ``Mixer``, ``FlightLog``, ``Applied``). Nothing here reads or imports
mjquad's internals: every controller is flown through ``mjquad.simulate`` on ``mjquad.MujocoPlant``.

Controllers under test: every entry of ``mjquad.CONTROLLERS``, back-stepping with the fuzzy scheduler, and
two controllers written here in plain numpy the way a user would write them (a cascaded PD returning a body
wrench, and the same law returning rotor speeds through this file's own inversion of the §3 mixer).
"""
from __future__ import annotations

import functools
import inspect

import numpy as np
import pytest

import mjquad
from mjquad import (
    CONTROLLERS,
    Applied,
    BacksteppingController,
    Command,
    FuzzyGainScheduler,
    InputError,
    Mixer,
    MujocoPlant,
    flight_metrics,
    get_scenario,
    simulate,
)

SHORT = 2.0                                   # s: every flight but the full-length helix RMS check
CORE_KEYS = ("ise", "iae", "rms", "max_abs")
HELIX_CHANNELS = ("psi", "z", "x", "y")
LOG_ARRAYS = ("state", "wrench_cmd", "wrench_applied", "omegas")
ALL_LOG_ARRAYS = ("time", "state", "reference", "wrench_cmd", "wrench_applied", "omegas", "omegas_actual",
                  "saturated", "gains", "lyapunov")


# --------------------------------------------------------------------------------------------------------
# Shared, expensive objects (built once per module)
# --------------------------------------------------------------------------------------------------------

@functools.lru_cache(maxsize=None)
def scheduler() -> FuzzyGainScheduler:
    """The fuzzy scheduler (about 1 s to build; stateless per its docstring, so safe to share)."""
    return FuzzyGainScheduler()


@functools.lru_cache(maxsize=None)
def plant(n: int = 1) -> MujocoPlant:
    return MujocoPlant(n_vehicles=n)


def params():
    return plant(1).params


# --------------------------------------------------------------------------------------------------------
# The user's controllers, in plain numpy, from the README and MODEL_AND_CONTROL.md
# --------------------------------------------------------------------------------------------------------

def wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


class CascadedPD:
    """Position PD -> thrust vector and attitude set-points -> attitude PD -> body torques (README).

    With the outer loop off (the paper's attitude steps: ``reset(..., position_loop=False)``) it takes
    phi_d, theta_d from the reference and holds z with U1 = m (g + a_z) / (cos phi cos theta).
    ``report``: also return attitude_ref, gains (N, 4) and lyapunov (N, 4); False returns only the wrench.
    Attitude gains 60, 15 rather than the README's 150, 25: with the 20 ms motor lag those ring into
    saturation while holding the 1 rad roll step (measured: phi 0.66 rad after 5 s); these hold it and
    still fly the helix to about 9 mm RMS.
    """

    name = "user-cascaded-pd"

    def __init__(self, params, kp_pos=4.0, kd_pos=3.0, kp_att=60.0, kd_att=15.0, report=True):
        self.m, self.g = params.mass, params.g
        self.J = np.array([params.Ixx, params.Iyy, params.Izz])
        self.kp_pos, self.kd_pos, self.kp_att, self.kd_att = kp_pos, kd_pos, kp_att, kd_att
        self.report = report
        self.resets, self.times, self.sent = [], [], []
        self.position_loop = None

    def reset(self, n_vehicles, *, dt, position_loop=True):
        self.resets.append((n_vehicles, dt, np.array(position_loop, copy=True)))
        self.position_loop = np.broadcast_to(np.asarray(position_loop, dtype=bool), (n_vehicles,)).copy()
        self.times, self.sent = [], []

    def law(self, t, X, ref):
        """(wrench (N, 4), attitude_ref (N, 2), gains (N, 4), lyapunov (N, 4)) for state X and ref."""
        self.times.append(t)
        n = X.shape[0]
        pos, vel = X[:, [8, 10, 6]], X[:, [9, 11, 7]]                      # x, y, z and their rates
        p_d, v_d, a_d = ref[:, [4, 5, 3], 0], ref[:, [4, 5, 3], 1], ref[:, [4, 5, 3], 2]
        a = a_d + self.kp_pos * (p_d - pos) + self.kd_pos * (v_d - vel)   # wanted acceleration, m/s^2
        a[:, 2] += self.g
        c, s = np.cos(X[:, 4]), np.sin(X[:, 4])
        a_fwd, a_left = c * a[:, 0] + s * a[:, 1], -s * a[:, 0] + c * a[:, 1]
        theta_d = np.arctan2(a_fwd, a[:, 2])
        phi_d = np.arctan2(-a_left, np.hypot(a_fwd, a[:, 2]))
        thrust = self.m * np.linalg.norm(a, axis=1)
        rate_d = np.zeros((n, 2))
        held = ~self.position_loop                                          # the paper's attitude steps
        if held.any():
            phi_d = np.where(held, ref[:, 0, 0], phi_d)
            theta_d = np.where(held, ref[:, 1, 0], theta_d)
            rate_d[held] = ref[held][:, 0:2, 1]
            tilt = np.maximum(np.cos(X[:, 0]) * np.cos(X[:, 2]), 0.2)
            thrust = np.where(held, self.m * a[:, 2] / tilt, thrust)
        err = np.stack([phi_d, theta_d, ref[:, 2, 0]], axis=1) - X[:, [0, 2, 4]]
        err[:, 2] = wrap(err[:, 2])                                         # wrapped yaw error
        rate_err = np.column_stack([rate_d, ref[:, 2, 1]]) - X[:, [1, 3, 5]]
        tau = self.J * (self.kp_att * err + self.kd_att * rate_err)
        wrench = np.column_stack([thrust, tau])
        att = np.stack([phi_d, theta_d], axis=1)
        gains = np.tile([self.kp_pos, self.kd_pos, self.kp_att, self.kd_att], (n, 1))
        ez, edz = ref[:, 3, 0] - X[:, 6], ref[:, 3, 1] - X[:, 7]
        lyap = 0.5 * np.column_stack([err[:, 0] ** 2 + rate_err[:, 0] ** 2, err[:, 1] ** 2 + rate_err[:, 1] ** 2,
                                      err[:, 2] ** 2 + rate_err[:, 2] ** 2, ez ** 2 + edz ** 2])
        return wrench, att, gains, lyap

    def compute(self, t, X, ref):
        wrench, att, gains, lyap = self.law(t, X, ref)
        cmd = Command(wrench=wrench, attitude_ref=att, gains=gains, lyapunov=lyap) if self.report \
            else Command(wrench=wrench)
        self.sent.append({"wrench": wrench.copy(), "attitude_ref": att.copy(), "gains": gains.copy(),
                          "lyapunov": lyap.copy()})
        return cmd


def own_inverse_mixer(params):
    """M^-1 of MODEL_AND_CONTROL.md §3 (rotors 1..4: rear, right, front, left), written out by hand."""
    kp, kd = params.kp, params.kd
    return np.array([
        [1 / (4 * kp), 0.0, 1 / (2 * kp), 1 / (4 * kd)],
        [1 / (4 * kp), -1 / (2 * kp), 0.0, -1 / (4 * kd)],
        [1 / (4 * kp), 0.0, -1 / (2 * kp), 1 / (4 * kd)],
        [1 / (4 * kp), 1 / (2 * kp), 0.0, -1 / (4 * kd)],
    ])


def own_rotor_speeds(params, wrench):
    """Body wrench [T, tau_x, tau_y, tau_z] -> rotor speeds (rad/s), clipped to [0, omega_max] (§3, C3).

    U = [T, tau_x / l, tau_y / l, tau_z] (U2, U3 are force differences), w = M^-1 U, clip w, Omega = sqrt(w).
    """
    U = np.array(wrench, dtype=float, copy=True)
    U[..., 1:3] /= params.arm
    Minv = own_inverse_mixer(params)
    # written out element by element (no BLAS): each vehicle's speeds do not depend on the batch size
    w = np.stack([Minv[i, 0] * U[..., 0] + Minv[i, 1] * U[..., 1] + Minv[i, 2] * U[..., 2] + Minv[i, 3] * U[..., 3]
                  for i in range(4)], axis=-1)
    w = np.clip(w, 0.0, params.omega_max ** 2)
    return np.sqrt(w)


class RotorSpeedPD(CascadedPD):
    """The same cascaded PD, mixed by this file's own inversion of §3: returns rotor speeds."""

    name = "user-rotor-speed-pd"

    def __init__(self, params, **kw):
        super().__init__(params, **kw)
        self._params = params

    def compute(self, t, X, ref):
        wrench, att, gains, lyap = self.law(t, X, ref)
        omegas = own_rotor_speeds(self._params, wrench)
        self.sent.append({"rotor_speeds": omegas.copy(), "attitude_ref": att.copy(), "gains": gains.copy(),
                          "lyapunov": lyap.copy()})
        if self.report:
            return Command(rotor_speeds=omegas, attitude_ref=att, gains=gains, lyapunov=lyap)
        return Command(rotor_speeds=omegas)


# --------------------------------------------------------------------------------------------------------
# The controllers under test
# --------------------------------------------------------------------------------------------------------

BUILTINS = tuple(CONTROLLERS)           # every registered built-in ("backstepping", "iofl", "lqr", ...)
#: The built-ins with a compiled fast path (mjquad.controllers.CompiledController; LQR and SE(3) are plain numpy)
COMPILED = tuple(n for n in BUILTINS if isinstance(CONTROLLERS[n], type)
                 and issubclass(CONTROLLERS[n], mjquad.controllers.CompiledController))
CONTROLLER_IDS = tuple(f"builtin:{n}" for n in BUILTINS) + ("backstepping+fuzzy", "user:pd-wrench",
                                                              "user:pd-rotors")
USER_IDS = ("user:pd-wrench", "user:pd-rotors")
WRENCH_IDS = tuple(c for c in CONTROLLER_IDS if c != "user:pd-rotors")


def build(cid: str, p=None):
    p = params() if p is None else p
    if cid.startswith("builtin:"):
        return CONTROLLERS[cid.split(":", 1)[1]](p)
    if cid == "backstepping+fuzzy":
        return BacksteppingController(p, scheduler=scheduler())
    if cid == "user:pd-wrench":
        return CascadedPD(p)
    if cid == "user:pd-rotors":
        return RotorSpeedPD(p)
    raise KeyError(cid)


class Spy:
    """Wraps any controller and records what simulate gives it and what it returns (a user's debugging)."""

    def __init__(self, inner):
        self.inner = inner
        self.name = inner.name
        self.resets, self.events, self.inputs, self.commands, self.applied = [], [], [], [], []
        self._pass_loop = "position_loop" in inspect.signature(inner.reset).parameters

    def reset(self, n_vehicles, *, dt, position_loop=None):
        self.resets.append({"n": n_vehicles, "dt": dt,
                            "position_loop": None if position_loop is None else np.array(position_loop)})
        if self._pass_loop and position_loop is not None:
            self.inner.reset(n_vehicles, dt=dt, position_loop=position_loop)
        else:
            self.inner.reset(n_vehicles, dt=dt)

    def compute(self, t, X, ref):
        self.events.append(("compute", t))
        self.inputs.append((t, np.array(X, copy=True), np.array(ref, copy=True)))
        cmd = self.inner.compute(t, X, ref)
        self.commands.append(cmd)
        return cmd

    def observe(self, applied):
        self.events.append(("observe", applied.t))
        self.applied.append((type(applied), applied.t, np.array(applied.rotor_speeds, copy=True),
                             np.array(applied.wrench, copy=True), np.array(applied.saturated, copy=True)))
        if hasattr(self.inner, "observe"):
            self.inner.observe(applied)


@functools.lru_cache(maxsize=None)
def spied_flight(cid: str, scenario: str = "helix", n: int = 1, duration: float = SHORT):
    """(spy, log) of one flight of controller cid; cached: tests only read them."""
    spy = Spy(build(cid))
    log = simulate(plant(n), spy, get_scenario(scenario), duration=duration)
    return spy, log


@functools.lru_cache(maxsize=None)
def plain_flight(cid: str, scenario: str = "helix", n: int = 1, duration: float | None = SHORT):
    return simulate(plant(n), build(cid), get_scenario(scenario), duration=duration)


def assert_logs_identical(a, b, names=ALL_LOG_ARRAYS):
    for name in names:
        x, y = np.asarray(getattr(a, name)), np.asarray(getattr(b, name))
        assert x.shape == y.shape, f"{name}: shape {x.shape} != {y.shape}"
        assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), f"{name} differs (max |d| = " \
            f"{np.nanmax(np.abs(x.astype(float) - y.astype(float))) if x.size else 0})"
    assert a.status == b.status and a.reason == b.reason
    assert np.array_equal(a.t_fail, b.t_fail, equal_nan=True)


def complete(block, keys=CORE_KEYS):
    return all(block[k] is not None and np.isfinite(block[k]) for k in keys)


# --------------------------------------------------------------------------------------------------------
# What a controller receives, and what it returns
# --------------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("scenario,loop", [("helix", True), ("step-roll", False)])
@pytest.mark.parametrize("cid", CONTROLLER_IDS)
def test_reset_arguments_and_time_grid(cid, scenario, loop):
    spy, log = spied_flight(cid, scenario)
    assert log.status == "ok", log.reason
    # reset: once, before the flight, with n_vehicles and the control period dt (physics step x whole number)
    assert len(spy.resets) == 1
    r = spy.resets[0]
    assert r["n"] == 1
    assert r["dt"] == log.dt_control == pytest.approx(1 / 500.0, rel=1e-12)
    ratio = r["dt"] / log.dt_physics
    assert ratio >= 1 and abs(ratio - round(ratio)) < 1e-9, (r["dt"], log.dt_physics)
    # reset(..., position_loop=...): a bool per vehicle, True on trajectories, False on the paper's steps
    pl = r["position_loop"]
    assert pl is not None and pl.dtype == bool and pl.shape == (1,) and bool(pl[0]) is loop
    # compute: once per row of the log, t = k dt exactly
    ts = np.array([t for kind, t in spy.events if kind == "compute"])
    k = np.arange(len(log.time))
    assert len(ts) == len(log.time) == round(SHORT / r["dt"]) + 1
    assert np.array_equal(ts, k * r["dt"]), np.abs(ts - k * r["dt"]).max()
    assert np.array_equal(log.time, k * log.dt_control)
    assert all(isinstance(t, float) for t in ts)
    # the user controllers record their own t too (no spy between them and simulate)
    if cid in USER_IDS:
        assert np.array_equal(np.array(spy.inner.times), k * r["dt"])


@pytest.mark.parametrize("cid", USER_IDS)
def test_time_grid_at_another_control_rate(cid):
    ctrl = build(cid)
    log = simulate(plant(1), ctrl, get_scenario("helix"), duration=1.0, control_rate=250.0)
    assert log.status == "ok", log.reason
    (n, dt, _), = ctrl.resets
    assert n == 1 and dt == log.dt_control == pytest.approx(0.004, rel=1e-12)
    k = np.arange(len(log.time))
    assert len(k) == 251
    assert np.array_equal(np.array(ctrl.times), k * dt) and np.array_equal(log.time, k * dt)


def test_control_period_not_a_whole_number_of_physics_steps_is_an_input_error():
    with pytest.raises(InputError) as info:                                  # 1/300 s vs a 1 ms physics step
        simulate(plant(1), CascadedPD(params()), get_scenario("helix"), duration=0.1, control_rate=300.0)
    assert "300" in str(info.value), str(info.value)


@pytest.mark.parametrize("scenario", ["helix", "step-roll"])
@pytest.mark.parametrize("cid", CONTROLLER_IDS)
def test_inputs_are_the_logged_state_and_reference(cid, scenario):
    spy, log = spied_flight(cid, scenario)
    assert len(spy.inputs) == len(log.time)
    for k, (t, X, ref) in enumerate(spy.inputs):
        assert X.shape == (1, 12) and ref.shape == (1, 6, 3)
        assert np.array_equal(X[0], log.state[k]), k                      # no disturbance: X is the truth
        assert np.array_equal(ref[0, 2:], log.reference[k, 2:]), k          # psi, z, x, y as given
    assert np.array_equal(spy.inputs[0][1][0], get_scenario(scenario).initial_state)


@pytest.mark.parametrize("cid", CONTROLLER_IDS)
def test_without_position_loop_the_logged_attitude_reference_is_the_scenarios(cid):
    """FlightLog: phi, theta rows of ``reference`` are the controller's attitude_ref *when the position loop
    flies*; on the paper's attitude steps (loop off) the inner loop tracks the scenario's phi, theta."""
    spy, log = spied_flight(cid, "step-roll")
    given = np.array([ref[0, 0:2] for _, _, ref in spy.inputs])
    assert np.array_equal(log.reference[:, 0:2], given), \
        f"log.reference phi/theta rows on step-roll: {log.reference[1, 0:2].tolist()}, given {given[1].tolist()}"


@pytest.mark.parametrize("cid", CONTROLLER_IDS)
def test_commands_finite_and_of_documented_shapes(cid):
    spy, log = spied_flight(cid, "helix")
    n_rows = len(log.time)
    assert len(spy.commands) == n_rows
    for cmd in spy.commands:
        assert isinstance(cmd, Command)
        fields = [f for f in ("wrench", "rotor_speeds") if getattr(cmd, f) is not None]
        assert len(fields) == 1, fields
        main = np.asarray(getattr(cmd, fields[0]))
        assert main.shape == (1, 4) and np.isfinite(main).all()
        if cmd.attitude_ref is not None:                                    # (N, 2) may be stored as (N, 2, 3)
            att = np.asarray(cmd.attitude_ref)
            assert att.shape in ((1, 2), (1, 2, 3)) and np.isfinite(att[..., 0] if att.ndim == 3 else att).all()
        if cmd.gains is not None:
            assert np.ndim(cmd.gains) == 2 and np.shape(cmd.gains)[0] == 1
        if cmd.lyapunov is not None:
            assert np.shape(cmd.lyapunov) == (1, 4)
    if cid in WRENCH_IDS:
        assert all(c.wrench is not None for c in spy.commands)
    else:
        assert all(c.rotor_speeds is not None for c in spy.commands)
    # the log's per-step arrays
    assert log.time.shape == (n_rows,)
    assert log.state.shape == (n_rows, 12) and log.reference.shape == (n_rows, 6, 3)
    for name in ("wrench_cmd", "wrench_applied", "omegas", "omegas_actual"):
        arr = getattr(log, name)
        assert arr.shape == (n_rows, 4) and np.isfinite(arr).all(), name
    assert log.saturated.shape == (n_rows,) and log.saturated.dtype == bool
    assert log.lyapunov.shape == (n_rows, 4) and log.gains.ndim == 2 and log.gains.shape[0] == n_rows
    assert np.isfinite(log.state).all()
    assert ((log.omegas >= 0) & (log.omegas <= params().omega_max)).all()
    if cid.startswith("builtin:") or cid == "backstepping+fuzzy":
        assert log.gains.shape[1] == 8                                     # FlightLog: G = 8 for the built-ins


def test_commands_are_copied_and_read_only():
    W = np.array([[6.3765, 0.0, 0.0, 0.0]])
    cmd = Command(wrench=W)
    W[0, 0] = 0.0
    assert cmd.wrench[0, 0] == 6.3765
    with pytest.raises(ValueError):
        cmd.wrench[0, 0] = 1.0


# --------------------------------------------------------------------------------------------------------
# Determinism, metrics, batch
# --------------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("cid", CONTROLLER_IDS)
def test_deterministic_bit_for_bit(cid):
    sc = get_scenario("helix")
    ctrl = build(cid)
    a = simulate(plant(1), ctrl, sc, duration=SHORT)
    b = simulate(plant(1), ctrl, sc, duration=SHORT)                       # same objects, flown again
    c = simulate(MujocoPlant(), build(cid), get_scenario("helix"), duration=SHORT)   # fresh objects
    for other in (b, c):
        for name in LOG_ARRAYS:
            assert np.array_equal(getattr(a, name), getattr(other, name)), name
        assert_logs_identical(a, other)


@pytest.mark.parametrize("cid", CONTROLLER_IDS)
def test_helix_metrics_complete_and_accurate(cid):
    log = plain_flight(cid, "helix", 1, None)                              # the scenario's full 15 s
    assert log.status == "ok", log.reason
    assert log.time[-1] == pytest.approx(get_scenario("helix").duration)
    m = flight_metrics(log, hover_speed=params().hover_speed)
    for ch in HELIX_CHANNELS:
        assert complete(m["metrics"][ch]), (ch, m["metrics"][ch])
    assert m["position_rms_m"] is not None and m["position_rms_m"] < 0.05, m["position_rms_m"]
    assert m["effort"] is not None and m["saturation_fraction"] is not None


@pytest.mark.parametrize("cid", CONTROLLER_IDS)
def test_step_roll_metrics_complete(cid):
    _, log = spied_flight(cid, "step-roll")
    assert log.status == "ok", log.reason
    m = flight_metrics(log, hover_speed=params().hover_speed)
    assert complete(m["metrics"]["phi"]), m["metrics"]["phi"]
    assert m["metrics"]["phi"]["overshoot"] is not None                    # phi is a 1 rad step
    for ch in ("theta", "psi", "z"):
        assert complete(m["metrics"][ch]), (ch, m["metrics"][ch])
    assert log.state[-1, 0] == pytest.approx(1.0, abs=0.05)                # it tracked the step


@pytest.mark.parametrize("cid", CONTROLLER_IDS)
def test_batch_of_five_flies_like_one(cid):
    spy5, log5 = spied_flight(cid, "helix", 5)
    log1 = plain_flight(cid, "helix", 1)
    assert log1.status == "ok", log1.reason
    assert list(log5.status) == ["ok"] * 5, log5.reason
    assert spy5.resets[0]["n"] == 5 and spy5.resets[0]["position_loop"].shape == (5,)
    assert all(X.shape == (5, 12) and ref.shape == (5, 6, 3) for _, X, ref in spy5.inputs)
    assert all(np.shape(c.wrench if c.wrench is not None else c.rotor_speeds) == (5, 4) for c in spy5.commands)
    assert np.array_equal(log5.time, log1.time)
    for name in LOG_ARRAYS + ("omegas_actual",):
        arr5, arr1 = getattr(log5, name), getattr(log1, name)
        assert arr5.shape == (5,) + arr1.shape, name
        for i in range(5):
            np.testing.assert_allclose(arr5[i], arr1, rtol=0, atol=1e-9, err_msg=f"{name} vehicle {i}")
    for i in range(5):
        assert np.array_equal(log5.saturated[i], log1.saturated)


MIXED = ("helix", "step-roll", "helix")


@pytest.mark.parametrize("cid", CONTROLLER_IDS)
def test_batch_of_mixed_scenarios_flies_each_vehicle_like_alone(cid):
    """simulate(reference=a sequence of N scenarios): position_loop per vehicle from each scenario."""
    spy = Spy(build(cid))
    log = simulate(plant(3), spy, [get_scenario(s) for s in MIXED], duration=SHORT)
    assert list(log.status) == ["ok"] * 3, log.reason
    assert spy.resets[0]["n"] == 3
    assert spy.resets[0]["position_loop"].tolist() == [True, False, True]
    for i, sc in enumerate(MIXED):
        one = plain_flight(cid, sc, 1)
        for name in LOG_ARRAYS:
            np.testing.assert_allclose(getattr(log, name)[i], getattr(one, name), rtol=0, atol=1e-9,
                                       err_msg=f"{name} vehicle {i} ({sc})")


class _OneVehicleGoesBad(CascadedPD):
    name = "one-vehicle-goes-bad"

    def compute(self, t, X, ref):
        wrench, att, gains, lyap = self.law(t, X, ref)
        if t >= 0.5:
            wrench[1, 1] = np.nan
        return Command(wrench=wrench, attitude_ref=att)


def test_non_finite_command_of_one_vehicle_in_a_batch():
    """status, reason and t_fail are per vehicle in a batch; the failure is when the command went bad."""
    log = simulate(plant(3), _OneVehicleGoesBad(params()), get_scenario("helix"), duration=SHORT)
    assert log.status[0] == "ok" and log.status[2] == "ok", log.status
    assert log.status[1] in ("diverged", "crashed"), log.status
    assert isinstance(log.reason[1], str) and log.reason[1].strip()
    assert np.isnan(log.t_fail[0]) and np.isnan(log.t_fail[2])
    # the healthy vehicles fly on as if alone
    alone = simulate(plant(1), CascadedPD(params()), get_scenario("helix"), duration=SHORT)
    for i in (0, 2):
        np.testing.assert_allclose(log.state[i], alone.state, rtol=0, atol=1e-9)
    assert log.t_fail[1] == pytest.approx(0.5, abs=2 * log.dt_control), (log.t_fail, log.reason[1])
    assert "0.5" in log.reason[1], log.reason[1]


# --------------------------------------------------------------------------------------------------------
# The one mixer
# --------------------------------------------------------------------------------------------------------

def test_own_inversion_agrees_with_the_documented_mixer():
    p = params()
    mixer = Mixer(p)
    rng = np.random.default_rng(0)
    hover = np.array([p.mass * p.g, 0.0, 0.0, 0.0])
    W = hover + rng.uniform(-1, 1, (200, 4)) * np.array([2.0, 0.05, 0.05, 0.02])
    np.testing.assert_allclose(mixer.rotor_speeds(W), own_rotor_speeds(p, W), rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(mixer.wrench(own_rotor_speeds(p, W)), W, rtol=1e-9, atol=1e-12)
    # saturating requests are clipped the same way (C3: clip each Omega^2 to [0, omega_max^2])
    big = hover + rng.uniform(-1, 1, (200, 4)) * np.array([20.0, 2.0, 2.0, 0.5])
    np.testing.assert_allclose(mixer.rotor_speeds(big), own_rotor_speeds(p, big), rtol=1e-12, atol=1e-9)
    # §8: hover speeds everywhere give U1 = m g and no torque; (w, w-d, w, w+d) is a pure +roll moment
    w, d = p.hover_speed, 10.0
    np.testing.assert_allclose(mixer.wrench(np.full(4, w)), hover, atol=1e-9)
    Wr = mixer.wrench(np.array([w, w - d, w, w + d]))
    assert Wr[1] == pytest.approx(p.arm * 4 * p.kp * w * d) and Wr[2] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("scenario", ["helix", "step-roll"])
@pytest.mark.parametrize("cid", CONTROLLER_IDS)
def test_mixer_identity_in_the_log(cid, scenario):
    _, log = spied_flight(cid, scenario)
    mixer = Mixer(params())
    # the applied wrench is what the logged speeds produce (to rounding: Omega^2 vs sqrt then square)
    np.testing.assert_allclose(log.wrench_applied, mixer.wrench(log.omegas), rtol=1e-12, atol=1e-12)
    if cid in WRENCH_IDS:
        # simulate mixes with mjquad.Mixer, "in one place": the same computation gives the same bits
        assert np.array_equal(log.omegas, mixer.rotor_speeds(log.wrench_cmd)), \
            np.abs(log.omegas - mixer.rotor_speeds(log.wrench_cmd)).max()
        mix = mixer.mix(log.wrench_cmd)
        assert np.array_equal(mix.omegas, log.omegas)
        assert np.array_equal(mix.saturated, log.saturated)


@pytest.mark.parametrize("scenario", ["helix", "step-roll"])
def test_rotor_speed_controller_commands_are_applied_as_sent(scenario):
    spy, log = spied_flight("user:pd-rotors", scenario)
    sent = np.array([s["rotor_speeds"][0] for s in spy.inner.sent])
    omax = params().omega_max
    assert np.array_equal(log.omegas, np.clip(sent, 0.0, omax))            # own clipping -> sent verbatim
    np.testing.assert_allclose(log.wrench_applied, Mixer(params()).wrench(sent), rtol=1e-12, atol=1e-12)
    # the same law through mjquad's mixer flies the same flight (actuator order and §3 agree), to rounding
    _, log_w = spied_flight("user:pd-wrench", scenario)
    np.testing.assert_allclose(log.state, log_w.state, rtol=0, atol=1e-7)
    np.testing.assert_allclose(log.omegas, log_w.omegas, rtol=0, atol=1e-5)


# --------------------------------------------------------------------------------------------------------
# observe(applied)
# --------------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("cid", CONTROLLER_IDS)
def test_observe_receives_what_was_applied(cid):
    spy, log = spied_flight(cid, "helix")
    n_rows = len(log.time)
    kinds = [kind for kind, _ in spy.events]
    assert kinds == ["compute", "observe"] * n_rows                       # observe before the next compute
    assert len(spy.applied) == n_rows
    for k, (typ, t, speeds, wrench, sat) in enumerate(spy.applied):
        assert typ is Applied
        assert t == log.time[k]
        assert speeds.shape == (1, 4) and np.array_equal(speeds[0], log.omegas[k]), k
        np.testing.assert_allclose(wrench[0], log.wrench_applied[k], rtol=1e-12, atol=1e-12)
        assert sat.shape == (1,) and bool(sat[0]) == bool(log.saturated[k])
    # watching a controller does not change its flight
    assert_logs_identical(log, plain_flight(cid, "helix"))


# --------------------------------------------------------------------------------------------------------
# Clear errors
# --------------------------------------------------------------------------------------------------------

class _Returns:
    """A controller whose compute returns make(n) (n = number of vehicles)."""

    def __init__(self, name, make):
        self.name, self._make = name, make

    def reset(self, n_vehicles, *, dt):
        self.n = n_vehicles

    def compute(self, t, X, ref):
        return self._make(len(X))


HOVER_W = np.array([6.3765, 0.0, 0.0, 0.0])
BAD_RETURNS = {
    # id: (make, plant size, fragments the message must contain)
    "ndarray": (lambda n: np.tile(HOVER_W, (n, 1)), 1, ("ndarray", "Command")),
    "none": (lambda n: None, 1, ("NoneType", "Command")),
    "wrench-shape": (lambda n: Command(wrench=np.zeros((n, 3))), 1, ("(1, 3)",)),
    "rotor-speeds-shape": (lambda n: Command(rotor_speeds=np.zeros((n, 5))), 1, ("(1, 5)",)),
    "too-many-vehicles": (lambda n: Command(wrench=np.tile(HOVER_W, (n + 1, 1))), 1, ("2", "vehicle")),
    "too-few-vehicles": (lambda n: Command(wrench=HOVER_W[None, :]), 3, ("3", "vehicle")),
}


@pytest.mark.parametrize("kind", list(BAD_RETURNS))
def test_wrong_return_type_or_shape_is_an_input_error_naming_the_controller(kind):
    make, n, fragments = BAD_RETURNS[kind]
    name = f"my-broken-controller-{kind}"
    with pytest.raises(InputError) as info:
        simulate(plant(n), _Returns(name, make), get_scenario("hover"), duration=0.1)
    msg = str(info.value)
    assert name in msg, msg                                                 # README: "naming the controller"
    for frag in fragments:
        assert frag in msg, (frag, msg)


@pytest.mark.parametrize("fields", ["both", "neither"])
def test_command_must_hold_exactly_one_of_wrench_or_rotor_speeds(fields):
    speeds = np.full((1, 4), 225.0)
    kwargs = {"both": {"wrench": HOVER_W[None, :], "rotor_speeds": speeds}, "neither": {}}[fields]
    with pytest.raises(InputError) as info:
        simulate(plant(1), _Returns("two-minds", lambda n: Command(**kwargs)), get_scenario("hover"),
                 duration=0.1)
    msg = str(info.value)
    assert "wrench" in msg and "rotor_speeds" in msg and "exactly one" in msg, msg


class _NoCompute:
    name = "no-compute"

    def reset(self, n_vehicles, *, dt):
        pass


class _NoName:
    def reset(self, n_vehicles, *, dt):
        pass

    def compute(self, t, X, ref):
        return Command(wrench=np.tile(HOVER_W, (len(X), 1)))


class _NoReset:
    name = "no-reset"

    def compute(self, t, X, ref):
        return Command(wrench=np.tile(HOVER_W, (len(X), 1)))


@pytest.mark.parametrize("obj,missing", [(_NoCompute(), "compute"), (_NoName(), "name"), (_NoReset(), "reset")])
def test_not_a_controller_is_an_input_error_naming_what_is_missing(obj, missing):
    with pytest.raises(InputError) as info:
        simulate(plant(1), obj, get_scenario("hover"), duration=0.1)
    msg = str(info.value)
    assert missing in msg and type(obj).__name__ in msg, msg


class _GoesBad(CascadedPD):
    """Flies the helix, then returns a non-finite command from t_bad on."""

    def __init__(self, params, field, value, t_bad=0.5, report=False):
        super().__init__(params, report=report)
        self.field, self.value, self.t_bad, self.p = field, value, t_bad, params
        self.name = f"goes-bad-{field}"

    def compute(self, t, X, ref):
        wrench, att, gains, lyap = self.law(t, X, ref)
        out = wrench if self.field == "wrench" else own_rotor_speeds(self.p, wrench)
        if t >= self.t_bad:
            out = out.copy()
            out[:, 1] = self.value
        extra = {"attitude_ref": att} if self.report else {}
        return Command(**{self.field: out}, **extra)


@pytest.mark.parametrize("field,value", [("wrench", np.nan), ("wrench", np.inf), ("rotor_speeds", np.nan)])
def test_non_finite_command_ends_the_flight_as_failed_with_a_reason(field, value):
    ctrl = _GoesBad(params(), field, value)
    log = simulate(plant(1), ctrl, get_scenario("helix"), duration=SHORT)  # no exception
    assert log.status != "ok" and log.status in ("diverged", "crashed"), log.status
    assert isinstance(log.reason, str) and log.reason.strip(), repr(log.reason)
    assert "0.5" in log.reason, log.reason                                 # "reason with the time"
    assert log.t_fail == pytest.approx(0.5, abs=2 * log.dt_control), log.t_fail
    assert log.time[-1] < SHORT                                            # it did end there
    good = log.time < 0.5
    assert good.sum() >= 200
    assert np.isfinite(log.state[good]).all() and np.isfinite(log.omegas[good]).all()


@pytest.mark.parametrize("report", [True, False], ids=["with-attitude-ref", "wrench-only"])
def test_failed_flight_is_measured_up_to_its_last_finite_row(report):
    """flight_metrics: "A failed flight is measured up to its last finite row"; Command: the optional fields
    are NaN when absent and "no metric of a tracked channel needs them"."""
    ctrl = _GoesBad(params(), "wrench", np.nan, report=report)
    log = simulate(plant(1), ctrl, get_scenario("helix"), duration=SHORT)
    assert log.status != "ok"
    m = flight_metrics(log, hover_speed=params().hover_speed)
    for ch in HELIX_CHANNELS:
        assert complete(m["metrics"][ch]), (ch, m["metrics"][ch])
    assert m["position_rms_m"] is not None


# --------------------------------------------------------------------------------------------------------
# Optional fields: absent -> NaN, present -> recorded
# --------------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("cls", [CascadedPD, RotorSpeedPD])
def test_absent_optional_fields_are_nan_and_metrics_still_complete(cls):
    ctrl = cls(params(), report=False)
    log = simulate(plant(1), ctrl, get_scenario("helix"), duration=SHORT)
    assert log.status == "ok", log.reason
    assert log.lyapunov.size > 0 and np.isnan(log.lyapunov).all()
    assert log.gains.size > 0 and np.isnan(log.gains).all()
    assert np.isnan(log.reference[:, 0:2, 0]).all()                       # no attitude_ref reported
    m = flight_metrics(log, hover_speed=params().hover_speed)
    for ch in HELIX_CHANNELS:
        assert complete(m["metrics"][ch]), (ch, m["metrics"][ch])
    assert m["position_rms_m"] is not None and m["position_rms_m"] < 0.05


@pytest.mark.parametrize("cid", USER_IDS)
def test_reported_optional_fields_are_recorded(cid):
    spy, log = spied_flight(cid, "helix")
    sent = spy.inner.sent
    assert log.gains.shape == (len(log.time), 4)
    assert np.array_equal(log.gains, np.array([s["gains"][0] for s in sent]))
    assert np.array_equal(log.lyapunov, np.array([s["lyapunov"][0] for s in sent]))
    # with the outer loop flying, the phi, theta rows of the reference are the controller's attitude_ref
    assert np.array_equal(log.reference[:, 0:2, 0], np.array([s["attitude_ref"][0] for s in sent]))


# --------------------------------------------------------------------------------------------------------
# Built-in fast path == contract path
# --------------------------------------------------------------------------------------------------------

class ContractPathBackstepping(BacksteppingController):
    """Overrides compute (through super), so simulate must fly it through the public contract."""

    def compute(self, t, X, ref):
        return super().compute(t, X, ref)


def _gains(kind, n):
    if kind == "per-vehicle":
        base = np.array([6.0, 6.0, 6.0, 6.0, 3.0, 3.0, 2.0, 2.0])
        return base * np.linspace(0.8, 1.2, n)[:, None]
    return (6.0, 6.0, 6.0, 6.0, 3.0, 3.0, 2.0, 2.0)


@pytest.mark.parametrize("n", [1, 3])
@pytest.mark.parametrize("tuner", ["fixed", "fuzzy"])
@pytest.mark.parametrize("scenario", ["helix", "step-roll"])
def test_compiled_fast_path_flies_the_contract_path_bit_for_bit(scenario, tuner, n):
    opts = {"scheduler": scheduler()} if tuner == "fuzzy" else {}
    p = params()
    plain = simulate(plant(n), BacksteppingController(p, **opts), get_scenario(scenario), duration=SHORT,
                     path="per-step")
    sub = simulate(plant(n), ContractPathBackstepping(p, **opts), get_scenario(scenario), duration=SHORT)
    assert plain.meta["path"] == "compiled"
    assert sub.meta["path"] == "contract"
    assert (plain.status == "ok") if n == 1 else (list(plain.status) == ["ok"] * n), plain.reason
    assert_logs_identical(plain, sub)


@pytest.mark.parametrize("tuner", ["fixed", "fuzzy"])
def test_fast_path_with_per_vehicle_gains(tuner):
    opts = {"scheduler": scheduler()} if tuner == "fuzzy" else {}
    p, g = params(), _gains("per-vehicle", 3)
    plain = simulate(plant(3), BacksteppingController(p, g, **opts), get_scenario("step-roll"), duration=SHORT,
                     path="per-step")
    sub = simulate(plant(3), ContractPathBackstepping(p, g, **opts), get_scenario("step-roll"), duration=SHORT)
    assert plain.meta["path"] == "compiled" and sub.meta["path"] == "contract"
    assert_logs_identical(plain, sub)
    # and each vehicle is the single-vehicle flight with its own gains
    for i in range(3):
        one = simulate(plant(1), BacksteppingController(p, g[i], **opts), get_scenario("step-roll"),
                       duration=SHORT)
        np.testing.assert_allclose(plain.state[i], one.state, rtol=0, atol=1e-9)


@pytest.mark.parametrize("scenario", ["helix", "step-roll"])
@pytest.mark.parametrize("name", COMPILED)
def test_every_builtin_fast_path_matches_its_contract_path(name, scenario):
    p = params()
    base = type(CONTROLLERS[name](p))
    sub_cls = type(f"ContractPath_{base.__name__}", (base,),
                   {"compute": lambda self, t, X, ref: super(sub_cls, self).compute(t, X, ref)})
    plain = simulate(plant(1), CONTROLLERS[name](p), get_scenario(scenario), duration=SHORT, path="per-step")
    sub = simulate(plant(1), sub_cls(p), get_scenario(scenario), duration=SHORT)
    assert plain.meta["path"] == "compiled" and sub.meta["path"] == "contract"
    assert_logs_identical(plain, sub)


def test_public_names_exist():
    for n in ("Controller", "Command", "Applied", "Mixer", "InputError", "FlightLog", "simulate", "CONTROLLERS"):
        assert hasattr(mjquad, n), n
    assert isinstance(CascadedPD(params()), mjquad.Controller)            # typing.Protocol, runtime-checkable?
