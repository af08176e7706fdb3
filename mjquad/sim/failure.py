"""Failure rules of a flight (MODEL_AND_CONTROL.md §6), one implementation for the loop, the tuner and the
environments.

Divergence: a NaN or infinite state, |phi| or |theta| > 1.4 rad, cos(phi) cos(theta) < 0.2, |z - z_d| > 20 m
end the flight with status "diverged"; the centre of mass below the floor ends it with "crashed".
MuJoCo's instability warnings (a NaN, infinite or huge qpos, qvel or qacc: ``mjWARN_BADQPOS``,
``mjWARN_BADQVEL``, ``mjWARN_BADQACC``), on which MuJoCo resets its data inside ``mj_step``, end it with
"diverged" too (:func:`mujoco_instability`).
"""
from __future__ import annotations

import dataclasses

import mujoco
import numba
import numpy as np

from mjquad.controllers import kernel as K
from mjquad.sim.log import STATUS_CRASHED, STATUS_DIVERGED, STATUS_OK
from mjquad.vehicle.mixer import mix_row, mix_row_box

_CODES = {0: STATUS_OK, 1: STATUS_DIVERGED, 2: STATUS_DIVERGED, 3: STATUS_DIVERGED, 4: STATUS_DIVERGED,
          5: STATUS_CRASHED, 6: STATUS_DIVERGED, 7: STATUS_DIVERGED, 8: STATUS_DIVERGED, 9: STATUS_DIVERGED,
          10: STATUS_DIVERGED}
#: Failure code the loop sets when a controller's command is not finite (the state may still be).
CODE_COMMAND = 6
#: Failure code the loop sets when the estimator's state is not finite (mjquad.sim.sensing).
CODE_ESTIMATE = 10
#: Failure codes of MuJoCo's instability warnings (the value is the DOF MuJoCo names), by warning.
CODE_MUJOCO = {mujoco.mjtWarning.mjWARN_BADQPOS: 7, mujoco.mjtWarning.mjWARN_BADQVEL: 8,
               mujoco.mjtWarning.mjWARN_BADQACC: 9}
_MUJOCO_WHAT = {7: ("mjWARN_BADQPOS", "QPOS"), 8: ("mjWARN_BADQVEL", "QVEL"), 9: ("mjWARN_BADQACC", "QACC")}


@dataclasses.dataclass(frozen=True)
class Limits:
    """Divergence limits: tilt (rad), min_cos, altitude_error (m), floor (m; None: no floor)."""

    tilt: float = 1.4
    min_cos: float = 0.2
    altitude_error: float = 20.0
    floor: float | None = 0.0

    def vector(self) -> np.ndarray:
        return np.array([self.tilt, self.min_cos, self.altitude_error,
                         -np.inf if self.floor is None else self.floor])


@numba.njit(cache=True)
def _check(X, zref, lim, codes, value):
    """Set codes[n] (0 ok, 1 NaN, 2 tilt, 3 cos, 4 altitude, 5 floor) and the offending value; return
    whether any vehicle has failed."""
    failed = False
    for n in range(X.shape[0]):
        if codes[n] != 0:
            failed = True
            continue
        ok = True
        for i in range(12):
            if not np.isfinite(X[n, i]):
                ok = False
        if not ok:
            codes[n], value[n] = 1, np.nan
        elif abs(X[n, 0]) > lim[0] or abs(X[n, 2]) > lim[0]:
            codes[n], value[n] = 2, X[n, 0] if abs(X[n, 0]) > lim[0] else X[n, 2]
        elif np.cos(X[n, 0]) * np.cos(X[n, 2]) < lim[1]:
            codes[n], value[n] = 3, np.cos(X[n, 0]) * np.cos(X[n, 2])
        elif abs(X[n, 6] - zref[n]) > lim[2]:
            codes[n], value[n] = 4, X[n, 6] - zref[n]
        elif X[n, 6] < lim[3]:
            codes[n], value[n] = 5, X[n, 6]
        failed = failed or codes[n] != 0
    return failed


@numba.njit(cache=True)
def _check_command(out, Ainv, A, wlim, priority, codes, value):
    """The contract path's rule on the compiled paths: each vehicle still flying whose commanded wrench (the
    control step's row of ``out``, mjquad.controllers.kernel's OUT_ columns) is not finite fails with
    CODE_COMMAND (value NaN), and its rotor speeds, applied wrench and saturation flag become those the
    mixer (Ainv, A (4, 4), wlim (2,) bounds on Omega^2, priority) gives a zero wrench, as the contract path
    mixes it. Returns whether a vehicle failed."""
    hit = False
    for n in range(out.shape[0]):
        if codes[n] != 0:
            continue
        for i in range(4):
            if not np.isfinite(out[n, K.OUT_U + i]):
                codes[n], value[n] = CODE_COMMAND, np.nan
                sat = mix_row(np.zeros(4), Ainv, A, wlim[0], wlim[1], priority,
                              out[n, K.OUT_OMEGA:K.OUT_OMEGA + 4], out[n, K.OUT_UA:K.OUT_UA + 4])
                out[n, K.OUT_SAT] = 1.0 if sat else 0.0
                hit = True
                break
    return hit


@numba.njit(cache=True)
def _check_command_box(out, Ainv, A, lim, priority, codes, value):
    """:func:`_check_command` for a body-wrench vehicle (mixer :func:`mix_row_box`, lim (2, 4) each actuator's
    ctrlrange; priority unused)."""
    hit = False
    for n in range(out.shape[0]):
        if codes[n] != 0 or np.isfinite(out[n, K.OUT_U:K.OUT_U + 4]).all():
            continue
        codes[n], value[n] = CODE_COMMAND, np.nan
        sat = mix_row_box(np.zeros(4), Ainv, A, lim, out[n, K.OUT_OMEGA:K.OUT_OMEGA + 4], out[n, K.OUT_UA:K.OUT_UA + 4])
        out[n, K.OUT_SAT] = 1.0 if sat else 0.0
        hit = True
    return hit


def _reason(code: int, value: float, t: float, lim: Limits) -> str:
    if code == 0:
        return ""
    what = {1: "state became NaN or infinite",
            2: f"tilt {value:+.3f} rad beyond the {lim.tilt} rad limit",
            3: f"cos(phi)cos(theta) = {value:.3f} below {lim.min_cos}",
            4: f"altitude error {value:+.2f} m beyond {lim.altitude_error} m",
            5: f"z = {value:.3f} m below the floor at {lim.floor} m",
            6: "the controller's command is not finite (NaN or infinite)",
            10: "the estimator's state is not finite (NaN or infinite)"}.get(code)
    if what is None:
        name, field = _MUJOCO_WHAT[code]
        what = (f"MuJoCo's {name} warning (NaN, Inf or huge value in {field} at DOF {int(value)}: the "
                f"simulation is unstable; MuJoCo reset its data)")
    return f"{what} at t = {t:.3f} s"


def mujoco_instability(plant):
    """A poll for MuJoCo's instability warnings on the plant's mjData, or None for a plant without one.

    poll() -> (code, dof) or None: the failure code (:data:`CODE_MUJOCO`) and MuJoCo's ``lastinfo`` (the
    DOF) of the first warning whose ``mjData.warning[w].number`` differs from its count when the poll was
    made. MuJoCo's reset clears the counts and then counts the warning, so the counts must be those of a
    fresh ``mj_resetData`` (0) when the poll is made: ``simulate`` makes it right after ``plant.reset``.
    """
    d = getattr(plant, "data", None)
    if d is None or not isinstance(d, mujoco.MjData):     # None apart: MjData, unknown to the checker, narrows nothing
        return None
    warn = d.warning
    watched = [(warn[w], c) for w, c in CODE_MUJOCO.items()]
    base = [s.number for s, _ in watched]

    def poll():
        for (stat, code), b in zip(watched, base):
            if stat.number != b:
                return code, int(stat.lastinfo)
        return None
    return poll
