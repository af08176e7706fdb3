"""The action spaces of the environments: a normalised action a (N, 4) in [-1, 1] -> commanded rotor speeds.

=========  ===============================================================================================
rotors     one command per rotor: actuator command w_i = (a_i + 1) / 2 * w_max, the actuator's ctrlrange
           [0, w_max] (Omega^2 for speed motors, thrust in N for thrust motors), rotor speed sqrt(w_i);
           refused for a body-wrench vehicle (no rotors)
wrench     body wrench [T, tau_x, tau_y, tau_z] = [(a_0 + 1) / 2 * T_max, a_1 tau_max_x, a_2 tau_max_y,
           a_3 tau_max_z] (N, N m), mixed by mjquad's :class:`~mjquad.vehicle.mixer.Mixer` with its
           saturation; T_max and tau_max_j are the largest values the rotors can give (all rotors at
           w_max; the best of the box [0, w_max]^4 for each torque alone; a body wrench: the best of the
           box of its actuators' ctrlranges)
attitude   collective thrust T as for ``wrench`` and set-points roll phi_d = a_1 TILT_MAX, pitch
           theta_d = a_2 TILT_MAX (rad) and yaw rate r_d = a_3 YAW_RATE_MAX (rad/s), tracked by a built-in
           inner loop (mjquad's back-stepping attitude channels, position loop off, heading set-point the
           integral of r_d) at the plant's control rate; its torques and T are mixed as for ``wrench``
=========  ===============================================================================================

Each map's ``speeds(action, X)`` is called once per inner control period with the measured state X (N, 12)
(what the inner loop sees: sensor noise is in it); ``to_action`` is the inverse the expert policy uses.
"""
from __future__ import annotations

import numpy as np

from mjquad.controllers.backstepping import BacksteppingController
from mjquad.controllers.contract import Applied
from mjquad.errors import InputError
from mjquad.vehicle import state as S
from mjquad.vehicle.mixer import Mixer

ACTIONS = ("rotors", "wrench", "attitude")
TILT_MAX = np.pi / 4          # rad, roll and pitch set-point at |a| = 1
YAW_RATE_MAX = 2.0            # rad/s, yaw-rate set-point at |a| = 1


class RotorAction:
    """a (N, 4) -> w = (a + 1) / 2 w_max -> rotor speeds sqrt(w)."""

    name = "rotors"
    constant = True        # the speeds depend on the action only (not on the measured state)

    def __init__(self, mixer: Mixer, n: int, inner_dt: float):
        if mixer.box:
            raise InputError("action 'rotors' commands four rotors; this vehicle is a body wrench (one thrust and "
                             "three moment actuators, no rotors): use action='wrench' (its actuators take the "
                             "mixed wrench directly) or 'attitude'")
        assert mixer.w_hi is not None     # a rotor vehicle's mixer (a body wrench, w_hi None, is refused above)
        self.mixer = mixer
        self.w_max = mixer.w_hi

    def reset(self, mask: np.ndarray, X: np.ndarray) -> None:
        pass

    def speeds(self, action: np.ndarray, X: np.ndarray) -> np.ndarray:
        return np.sqrt((np.clip(action, -1.0, 1.0) + 1.0) * (0.5 * self.w_max))

    def hover_action(self) -> np.ndarray:
        """(4,) the action of the nominal vehicle's hover commands."""
        return 2.0 * self.mixer.params.hover_commands / self.w_max - 1.0

    def to_action(self, wrench: np.ndarray, attitude_ref: np.ndarray, X: np.ndarray, ref: np.ndarray) -> np.ndarray:
        w = np.square(self.mixer.mix(wrench).omegas)
        return np.clip(2.0 * w / self.w_max - 1.0, -1.0, 1.0)


class WrenchAction:
    """a (N, 4) -> body wrench (scaled by the rotors' limits) -> Mixer.mix (saturation) -> rotor speeds."""

    name = "wrench"
    constant = True

    def __init__(self, mixer: Mixer, n: int, inner_dt: float):
        self.mixer = mixer
        if mixer.box:     # a body wrench: the box of each actuator's ctrlrange [lo_i, hi_i]
            lo, hi = mixer.allocation * mixer.wlim[0], mixer.allocation * mixer.wlim[1]
            top, bottom = np.maximum(lo, hi).sum(axis=1), np.minimum(lo, hi).sum(axis=1)
            self.t_max = float(top[0])
            self.tau_max = np.maximum(top[1:], -bottom[1:])
            return
        A = mixer.allocation * mixer.w_hi
        self.t_max = float(A[0].sum())
        self.tau_max = np.maximum(np.clip(A[1:], 0, None).sum(axis=1), -np.clip(A[1:], None, 0).sum(axis=1))

    def reset(self, mask: np.ndarray, X: np.ndarray) -> None:
        pass

    def wrench(self, action: np.ndarray) -> np.ndarray:
        a = np.clip(action, -1.0, 1.0)
        W = np.empty_like(a)
        W[:, 0] = (a[:, 0] + 1.0) * (0.5 * self.t_max)
        W[:, 1:] = a[:, 1:] * self.tau_max
        return W

    def speeds(self, action: np.ndarray, X: np.ndarray) -> np.ndarray:
        return self.mixer.mix(self.wrench(action)).omegas

    def thrust_action(self, T: np.ndarray) -> np.ndarray:
        return 2.0 * np.asarray(T) / self.t_max - 1.0

    def to_action(self, wrench, attitude_ref, X, ref):
        a = np.empty_like(wrench)
        a[:, 0] = self.thrust_action(wrench[:, 0])
        a[:, 1:] = wrench[:, 1:] / self.tau_max
        return np.clip(a, -1.0, 1.0)


class AttitudeAction(WrenchAction):
    """a (N, 4) -> [T, phi_d, theta_d, r_d] -> the back-stepping attitude channels -> mixed wrench."""

    name = "attitude"
    constant = False
    yaw_gain = 4.0     # 1/s, the expert's heading loop: r_d = psi_ref' + yaw_gain wrap(psi_ref - psi)

    def __init__(self, mixer: Mixer, n: int, inner_dt: float):
        super().__init__(mixer, n, inner_dt)
        self.dt = inner_dt
        self.controller = BacksteppingController(mixer.params)
        self.controller.reset(n, dt=inner_dt, position_loop=False)
        self.psi_d = np.zeros(n)
        self.ref = np.zeros((n, len(S.CHANNELS), 3))
        self.last = np.tile(mixer.params.hover_speeds, (n, 1))   # the speeds the inner loop sent last
        self._observe()

    def _observe(self) -> None:
        self.controller.observe(Applied(0.0, self.last, self.mixer.wrench(self.last), np.zeros(len(self.last), bool)))

    def reset(self, mask: np.ndarray, X: np.ndarray) -> None:
        """The heading set-point starts at the measured heading of the vehicles reset, and their inner loop
        as after hovering (Omega_r of E29 from the hover speeds); the other vehicles' state is kept."""
        self.psi_d[mask] = X[mask, S.PSI]
        self.last[mask] = self.mixer.params.hover_speeds
        self._observe()

    def speeds(self, action: np.ndarray, X: np.ndarray) -> np.ndarray:
        a = np.clip(action, -1.0, 1.0)
        ref = self.ref
        ref[:] = 0.0
        ref[:, 0, 0] = a[:, 1] * TILT_MAX
        ref[:, 1, 0] = a[:, 2] * TILT_MAX
        rate = a[:, 3] * YAW_RATE_MAX
        ref[:, 2, 0] = self.psi_d
        ref[:, 2, 1] = rate
        ref[:, 3, 0] = X[:, S.Z]                   # thrust is the agent's: the altitude channel is unused
        ref[:, 4, 0], ref[:, 5, 0] = X[:, S.X], X[:, S.Y]
        cmd = self.controller.compute(0.0, X, ref)
        W = np.array(cmd.wrench)
        W[:, 0] = (a[:, 0] + 1.0) * (0.5 * self.t_max)
        mix = self.mixer.mix(W)
        self.last[:] = mix.omegas
        self._observe()
        self.psi_d += rate * self.dt
        return mix.omegas

    def to_action(self, wrench, attitude_ref, X, ref):
        a = np.empty_like(wrench)
        a[:, 0] = self.thrust_action(wrench[:, 0])
        a[:, 1:3] = attitude_ref[:, :, 0] / TILT_MAX
        err = S.wrap_angle(ref[:, 2, 0] - X[:, S.PSI])
        a[:, 3] = (ref[:, 2, 1] + self.yaw_gain * err) / YAW_RATE_MAX
        return np.clip(a, -1.0, 1.0)


_MAPS = {"rotors": RotorAction, "wrench": WrenchAction, "attitude": AttitudeAction}


def make_action(name: str, mixer: Mixer, n: int, inner_dt: float):
    """The action map called name (one of ACTIONS) for n vehicles, inner control period inner_dt (s)."""
    if name not in _MAPS:
        raise InputError(f"action must be one of {', '.join(ACTIONS)}, got {name!r}")
    return _MAPS[name](mixer, n, inner_dt)
