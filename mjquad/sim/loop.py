"""The closed loop: simulate(plant, controller, reference, ...) -> FlightLog. No I/O, no plotting.

One control step (MODEL_AND_CONTROL.md §4.3): read the state, evaluate the reference (precomputed on the
control grid), compute U with Omega_r of the previous step, mix and clip, then hold the rotor speeds for
``control period / physics step`` physics steps (zero-order hold). The control period must be a whole
multiple of the physics step.

Divergence (§6): a NaN or infinite state, |phi| or |theta| > 1.4 rad, cos(phi) cos(theta) < 0.2,
|z - z_d| > 20 m end the flight with status "diverged"; the centre of mass below the floor ends it with
"crashed". A single flight's log stops at that sample; in a batch the failed vehicle is parked (held level
and at rest) and its rows after the failure are NaN.
"""
from __future__ import annotations

import time as _time
from collections.abc import Callable, Sequence

import numpy as np

from mjquad.controllers import kernel as K
from mjquad.errors import InputError
from mjquad.plant import hover_state
from mjquad.plant.perturbations import Disturbance
from mjquad.sim.failure import _CODES, Limits, _check, _reason
from mjquad.sim.log import FlightLog


def control_substeps(physics_dt: float, control_rate: float) -> int:
    """Physics steps per control period; InputError unless 1/control_rate is a whole multiple of physics_dt."""
    if not np.isfinite(control_rate) or control_rate <= 0:
        raise InputError(f"control rate must be a positive number of Hz, got {control_rate}")
    ratio = 1.0 / (control_rate * physics_dt)
    n = int(round(ratio))
    if n < 1 or abs(ratio - n) > 1e-9 * max(ratio, 1.0):
        raise InputError(f"control period 1/{control_rate:g} Hz = {1e3 / control_rate:g} ms is not a whole "
                         f"multiple of the physics step {physics_dt * 1e3:g} ms; choose a rate that divides "
                         f"{1.0 / physics_dt:g} Hz (e.g. {1.0 / physics_dt:g}, {0.5 / physics_dt:g}, "
                         f"{0.25 / physics_dt:g})")
    return n


def simulate(plant, controller, reference, *, duration: float | None = None, control_rate: float = 500.0,
             initial_state: np.ndarray | None = None, position_loop=None, limits: Limits = Limits(),
             disturbance: Disturbance | None = None,
             progress: Callable[[int, int], None] | None = None) -> FlightLog:
    """Fly the closed loop and return its log.

    plant: a Plant (MujocoPlant or AnalyticPlant, N vehicles).  controller: a Controller.  reference: a
    Scenario, a reference callable ref(t) -> (.., 6, 3), or a sequence of N of either (one per vehicle).
    duration: s (default: the scenario's).  control_rate: Hz.  initial_state: (12,) or (N, 12) (default:
    the scenario's, else hover at 1 m).  position_loop: bool or (N,) (default: the scenario's, else True).
    limits: divergence limits.  disturbance: sensor noise, wind gusts and a control delay (the log keeps
    the true state).  progress: called as progress(k, n_steps) every 500 control steps.
    """
    N = plant.n_vehicles
    refs = list(reference) if isinstance(reference, Sequence) else [reference]
    if len(refs) not in (1, N):
        raise InputError(f"{len(refs)} references for {N} vehicles")
    fns, durs, x0s, loops = [], [], [], []
    for r in refs:
        sc = getattr(r, "reference", None)
        fns.append(sc if sc is not None else r)
        durs.append(getattr(r, "duration", None))
        x0s.append(getattr(r, "initial_state", None))
        loops.append(getattr(r, "position_loop", True))
    if duration is None:
        duration = durs[0]
    if duration is None or not np.isfinite(duration) or duration <= 0:
        raise InputError(f"duration must be a positive number of seconds, got {duration}")
    n_sub = control_substeps(plant.timestep, control_rate)
    dt_c = n_sub * plant.timestep
    n_ctrl = int(round(duration / dt_c))
    t = np.arange(n_ctrl + 1) * dt_c
    T = n_ctrl + 1
    R = np.empty((N, T, 6, 3))
    try:
        if len(fns) == 1:
            R[:] = fns[0](t)
        else:
            for i, f in enumerate(fns):
                R[i] = f(t)
    except ValueError as exc:
        raise InputError(f"a reference must return (T, 6, 3) values for T times: {exc}") from None
    if not np.all(np.isfinite(R)):
        raise InputError("the reference is not finite (NaN or infinite values) on the flight's time grid")
    if initial_state is None:
        if any(x is not None for x in x0s):
            initial_state = np.array([x if x is not None else hover_state() for x in x0s])
            if len(initial_state) == 1:
                initial_state = initial_state[0]
    if position_loop is None:
        position_loop = np.array(loops if len(loops) == N else loops * N, dtype=bool)

    noise, wind = disturbance.draw(t, N) if disturbance is not None else (None, None)
    delay = disturbance.delay_steps if disturbance is not None else 0
    pending = [np.full((N, 4), plant.params.hover_speed) for _ in range(delay)]
    measured = np.empty((N, 12)) if noise is not None else None
    plant.reset(initial_state)
    controller.reset(N, dt=dt_c, position_loop=position_loop)
    # compile (or load) the kernels before the clock starts, then start the controller afresh
    X = np.full((N, T, 12), np.nan)
    OUT = np.full((N, T, K.OUT_SIZE), np.nan)
    OMA = np.full((N, T, 4), np.nan)
    plant.read_state(X[:, 0])     # with the very array layouts of the loop (strided views when N > 1)
    controller.step(X[:, 0], R[:, 0], OUT[:, 0])
    _check(X[:, 0], R[:, 0, 3, 0], limits.vector(), np.zeros(N, dtype=np.int64), np.zeros(N))
    controller.reset(N, dt=dt_c, position_loop=position_loop)
    codes = np.zeros(N, dtype=np.int64)
    values = np.zeros(N)
    n_valid = np.full(N, T)
    lim = limits.vector()
    failed_any = False
    single = N == 1
    read_state, read_speeds = plant.read_state, plant.read_rotor_speeds
    t0 = _time.perf_counter()
    k_end = T
    for k in range(T):
        xk = X[:, k]
        read_state(xk)
        if failed_any:
            xk[codes != 0] = np.nan
        if noise is not None:
            np.add(xk, noise[:, k], out=measured)
            out = controller.step(measured, R[:, k], OUT[:, k])
        else:
            out = controller.step(xk, R[:, k], OUT[:, k])
        read_speeds(OMA[:, k])
        before = codes.copy() if not single else None
        if _check(xk, R[:, k, 3, 0], lim, codes, values):
            if single:
                n_valid[0] = k + 1
                k_end = k + 1
                break
            new = (codes != 0) & (before == 0)
            if new.any():
                n_valid[new] = k + 1
                failed_any = True
                plant.park(new)
            if (codes != 0).all():
                k_end = k + 1
                break
            out[codes != 0, K.OUT_OMEGA:K.OUT_OMEGA + 4] = plant.params.hover_speed
        if k == T - 1:
            break
        command = out[:, K.OUT_OMEGA:K.OUT_OMEGA + 4]
        if delay:
            pending.append(command.copy())
            command = pending.pop(0)
        if wind is not None:
            plant.apply_force(wind[:, k])
        plant.step(command, n_sub)
        if progress is not None and k % 500 == 0:
            progress(k, T)
    wall = _time.perf_counter() - t0
    if failed_any:   # rows after a vehicle's failure carry no information
        for i in range(N):
            OUT[i, n_valid[i]:] = np.nan
            OMA[i, n_valid[i]:] = np.nan
    sl = slice(0, k_end)
    ref_used = R[:, sl].copy()
    ref_used[:, :, 0, :] = OUT[:, sl, K.OUT_REF:K.OUT_REF + 3]
    ref_used[:, :, 1, :] = OUT[:, sl, K.OUT_REF + 3:K.OUT_REF + 6]
    status = [_CODES[int(c)] for c in codes]
    reason = [_reason(int(c), float(v), float(t[n_valid[i] - 1]), limits) for i, (c, v) in
              enumerate(zip(codes, values))]
    t_fail = np.array([t[n_valid[i] - 1] if codes[i] else np.nan for i in range(N)])
    log = FlightLog(
        time=t[sl], state=X[:, sl], reference=ref_used, u_cmd=OUT[:, sl, K.OUT_U:K.OUT_U + 4],
        u_applied=OUT[:, sl, K.OUT_UA:K.OUT_UA + 4], omegas=OUT[:, sl, K.OUT_OMEGA:K.OUT_OMEGA + 4],
        omegas_actual=OMA[:, sl], saturated=OUT[:, sl, K.OUT_SAT] > 0.5,
        gains=OUT[:, sl, K.OUT_GAINS:K.OUT_GAINS + 8], lyapunov=OUT[:, sl, K.OUT_V:K.OUT_V + 4],
        status=status, reason=reason, t_fail=t_fail, dt_control=dt_c, dt_physics=plant.timestep,
        wall_time_s=wall,
        meta={"n_valid": n_valid, "controller": controller.name, "control_rate_hz": 1.0 / dt_c,
              "hover_speed": plant.params.hover_speed,
              "n_substeps": n_sub})
    return log.vehicle(0) if single else log
