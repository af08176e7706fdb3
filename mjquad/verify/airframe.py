"""The airframe a cross-check runs on: its plants and the case inputs derived from it (mjquad.verify.crosscheck).

The cases' inputs are written for the default vehicle (assets/quadrotor.xml, the + layout of choice C2, ctrl =
Omega^2): the §8 speed differentials d = 10 rad/s and delta = 2000 rad^2/s^2 around the hover speed, and the
open-loop doublets (:class:`Manoeuvre`) in rad/s. Another airframe gets them carried over from its own model:

- Channel and unit: every input lives in the per-rotor channel sqrt(ctrl) (rad/s for Omega^2 motors, sqrt(N)
  for thrust motors) around the airframe's own per-rotor hover commands (A^-1 [m g, 0, 0, 0]).
- Directions: a "roll", "pitch" or "yaw" differential moves each rotor by +-d along the sign of its entry in
  that column of A^-1 (for the + layout exactly the §8 patterns (0, -1, 0, +1), (+1, 0, -1, 0), (+1, -1, +1, -1)).
- Sizes: the §8 differentials scale with the hover speed (d w_h / w_h,default, delta (w_h / w_h,default)^2);
  the doublets scale so that each axis gets the angular acceleration (thrust: vertical acceleration) it gets
  on the default vehicle, which brings in the airframe's inertia, arms and gears; then they are cut into the
  control range (:meth:`Airframe.fit`). On the default vehicle every factor is exactly 1.
- Closed forms: the §8 formulas hold for the + layout with a diagonal inertia; any other airframe is compared
  with the Newton-Euler equations at that instant, J w' = tau - w x (J w + Jr Omega_r e3), m a = R e3 T - m g e3,
  with its own allocation A (itself checked against the site geometry by the wrench cases) and full J.
- A body wrench (Menagerie's Crazyflie 2 style: one thrust and three moment actuators) has no rotors: its
  channel is each actuator's ctrl, so a differential moves one moment actuator by d = half the room its
  ctrlrange leaves around the hover command (the smallest over the moment actuators), a doublet's thrust
  offset moves the thrust actuator only (the sign pattern of A^-1's thrust column), the doublets are carried
  by the same acceleration rule with the channel's derivative 1 (not 2 Omega), and everything is cut into
  each actuator's own ctrlrange. The cases of rotors (gyroscopic, armature, the Omega^2 differential) are
  skipped with the reason.
"""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import mujoco
import numpy as np
import numpy.typing as npt

from mjquad import DEFAULT_MODEL
from mjquad.errors import ModelError
from mjquad.plant import MujocoPlant, hover_state
from mjquad.vehicle import state as S
from mjquad.vehicle.fluid import fluid_forces
from mjquad.vehicle.mixer import Mixer
from mjquad.vehicle.params import QuadParams, find_vehicle, load_model, site_rotation

D_SPEED = 10.0  # rad/s, the §8 speed differential d (default vehicle)
DELTA_W2 = 2000.0  # rad^2/s^2, the §8 Omega^2 differential delta (default vehicle)
AXES = ("roll", "pitch", "yaw")


@dataclasses.dataclass(frozen=True)
class Manoeuvre:
    """Rotor-speed doublets (+1, -1, -1, +1 periods) on roll, pitch and yaw, staggered by 50 ms, plus a constant
    thrust offset. Amplitudes in the per-rotor channel (rad/s on the default vehicle), period in s."""

    name: str
    roll: float
    pitch: float
    yaw: float
    thrust: float
    period: float = 0.2

    def _doublet(self, t: float, t0: float) -> float:
        s = (t - t0) / self.period
        return 0.0 if s < 0 or s >= 4 else (1.0 if s < 1 or s >= 3 else -1.0)

    def speeds(self, t: float, w, patterns: np.ndarray | None = None, thrust=None) -> np.ndarray:
        """Per-rotor commands (4,) at time t s around w (scalar or (4,) hover speeds): patterns (3, 4) are the
        roll, pitch and yaw directions (:func:`axis_patterns`); None is the + layout of choice C2 (roll on
        rotors 2/4, pitch on 1/3, yaw 1,3 vs 2,4). thrust: (4,) the actuators the thrust offset moves (None:
        every rotor; a body wrench: its thrust actuator)."""
        a, b, c = (self._doublet(t, t0) * amp for t0, amp in ((0.05, self.roll), (0.10, self.pitch),
                                                               (0.15, self.yaw)))
        z = self.thrust
        if patterns is None:
            return np.array([w + b + c + z, w - a - c + z, w - b + c + z, w + a - c + z])
        return (np.asarray(w, dtype=float) + a * patterns[0] + b * patterns[1] + c * patterns[2]
                + (z if thrust is None else z * thrust))


SMALL = Manoeuvre("small", roll=2.5, pitch=2.5, yaw=6.0, thrust=1.0)   # ~0.09 rad roll/pitch, 0.03 yaw
LARGE = Manoeuvre("large", roll=20.0, pitch=20.0, yaw=60.0, thrust=10.0)  # ~0.95 / 0.47 / 0.64 rad


def axis_patterns(params: QuadParams) -> np.ndarray:
    """(3, 4) signs (-1, 0, +1) of the roll, pitch and yaw columns of A^-1: which rotors speed up (+1) or slow
    down (-1) to roll, pitch or yaw the vehicle positively (entries below 1e-9 of the column's largest are 0)."""
    cols = Mixer(params).allocation_inverse[:, 1:].T
    big = np.max(np.abs(cols), axis=1, keepdims=True)
    return np.where(np.abs(cols) > 1e-9 * big, np.sign(cols), 0.0)


def axis_gains(params: QuadParams, patterns: np.ndarray, base: np.ndarray) -> np.ndarray:
    """(4,) first-order response to a unit input around the per-rotor speeds base (4,): the angular
    acceleration on roll, pitch and yaw (rad/s^2, full inertia) of the differential along each pattern, and the
    vertical acceleration (m/s^2) of a unit offset on every rotor (a body wrench: on its thrust actuator; its
    channel is ctrl, d ctrl / d channel = 1 instead of 2 Omega)."""
    A, J = params.allocation, params.inertia
    if params.wrench:
        slope, offset = np.ones(4), thrust_pattern(params)
    else:
        slope, offset = 2 * base, 2 * base
    out = [abs(np.linalg.solve(J, A[1:] @ (slope * patterns[j]))[j]) for j in range(3)]
    return np.array(out + [abs(A[0] @ offset) / params.mass])


def thrust_pattern(params: QuadParams) -> np.ndarray:
    """(4,) signs of the thrust column of A^-1 (which actuators carry the thrust: every rotor, or a body
    wrench's thrust actuator)."""
    col = Mixer(params).allocation_inverse[:, 0]
    return np.where(np.abs(col) > 1e-9 * np.max(np.abs(col)), np.sign(col), 0.0)


def rigid_accelerations(params: QuadParams, X: np.ndarray, omegas: np.ndarray, *,
                        gyro: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Newton-Euler at one instant: ([x'', y'', z''] world m/s^2 of the centre of mass, body angular
    acceleration w' rad/s^2) for the paper state X (12,) and per-rotor commands' square roots omegas (4,):
    T, tau = A omegas^2 (a body wrench: A omegas), J w' = tau - w x (J w + Jr Omega_r e3), m a = R e3 T - m g e3."""
    w2 = np.asarray(omegas, dtype=float) if params.wrench else np.square(np.asarray(omegas, dtype=float))
    W = params.allocation @ w2
    R = S.rotation(X[S.PHI], X[S.THETA], X[S.PSI])
    lin = R[:, 2] * W[0] / params.mass - np.array([0.0, 0.0, params.g])
    w = S.euler_rate_matrix(X[S.PHI], X[S.THETA]) @ X[[S.DPHI, S.DTHETA, S.DPSI]]
    J = params.inertia
    h = J @ w
    if gyro:
        h[2] += params.Jr * float(np.asarray(omegas) @ np.array(params.spin_signs))
    return lin, np.linalg.solve(J, W[1:] - np.cross(w, h))


class Airframe:
    """One cross-check run's vehicle (no module-level mutable state): params, an ideal MuJoCo plant, the
    timestep h, the mixer, and the inputs derived from the model (module doc). ModelError (an InputError) on
    a file that is not a vehicle or whose control range leaves no room for the cases' inputs."""

    def __init__(self, model_path: str | Path | None):
        self.model_path = Path(model_path) if model_path is not None else DEFAULT_MODEL
        self.params = QuadParams.from_mjcf(self.model_path)
        self.mj = MujocoPlant(self.model_path, ideal=True)
        self.h = self.mj.timestep
        self.mixer = Mixer(self.params)
        p = self.params
        m = self.mj.model
        self.vehicle = find_vehicle(m, source=str(self.model_path))
        arm = [m.dof_armature[m.jnt_dofadr[j]] for j in self.vehicle.rotor_joints]
        #: relative yaw-inertia deficit of MuJoCo's airframe caused by the hinge armature (0 without rotors)
        self.eps_arm = float(sum(p.Jr ** 2 / (a + p.Jr) for a in arm) / p.Izz)
        #: the + layout of choice C2 with a diagonal inertia: the §8 closed forms and doublet patterns apply
        self.c2 = p.rotor_pos is None and not any(p.products)
        self.patterns = axis_patterns(p)
        self.base = np.asarray(p.hover_speeds, dtype=float)
        ref = p if self.model_path == DEFAULT_MODEL else QuadParams.from_model(load_model(DEFAULT_MODEL))
        self.reference = ref
        #: the channel's bounds (4,) each: [0, omega_max] for rotors, each ctrlrange for a body wrench
        self.low, self.high = ((p.ctrl_low, p.ctrl_high) if p.wrench else (np.zeros(4), np.full(4, p.omega_max)))
        #: (4,) the actuators a thrust offset moves (None: every rotor)
        self.thrust = thrust_pattern(p) if p.wrench else None
        if p.wrench:       # half the room around hover of the tightest moment actuator (module doc)
            moved = np.any(self.patterns != 0, axis=0)
            room = np.minimum(self.high - self.base, self.base - self.low)[moved]
            self.d, self.delta = 0.5 * float(np.min(room)), math.nan
        else:
            rel = p.hover_speed / ref.hover_speed
            self.d, self.delta = D_SPEED * rel, DELTA_W2 * rel ** 2
        ref_gains = axis_gains(ref, axis_patterns(ref), np.asarray(ref.hover_speeds, dtype=float))
        self.carry_factors = ref_gains / axis_gains(p, self.patterns, self.base)
        #: MuJoCo's fluid forces on the vehicle (None: none), and those the analytic reference adds (None
        #: also where it cannot model them: :meth:`free_motion` then skips the motion cases)
        self.fluid = fluid_forces(m, self.vehicle.body)
        self.fluid_reference = self.fluid if self.fluid is not None and self.fluid.modelled is None else None
        off = int(mujoco.mjtDisableBit.mjDSBL_CONTACT) | int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
        #: whether anything can touch the vehicle in MuJoCo (the plant switches both stages off where nothing can)
        self.can_touch = (int(m.opt.disableflags) & off) != off
        self._check_feasible()
        self._cache: dict = {}

    # --- why a case does not apply (None: it does) -------------------------------------------------------
    def needs_rotors(self) -> str | None:
        if self.vehicle.rotor_bodies:
            return None
        if self.params.wrench:
            return ("needs spinning rotor bodies; a body wrench (one thrust and three moment actuators) has no "
                    "rotors: Jr = 0, no gyroscopic torque, no hinge armature")
        return "needs spinning rotor bodies (this model has none: Jr = 0, no gyroscopic torque, no hinge armature)"

    def needs_rotor_channel(self) -> str | None:
        if not self.params.wrench:
            return None
        return ("an Omega^2 differential (w^2 +- delta) belongs to the rotors' channel sqrt(ctrl); a body wrench's "
                "channel is ctrl itself, where it is the roll differential again (roll_diff)")

    def needs_lag(self) -> str | None:
        if self.params.motor_tau > 0.0 and self.params.wrench:
            return ("the lag cases step four rotors' sqrt(ctrl) channel; a body wrench's lagged actuators are "
                    "not covered by them")
        if self.params.motor_tau > 0.0:
            return None
        return ("needs actuator dynamics (dyntype filter or filterexact); this model's motors are ideal "
                "(the lagged runs would repeat the ideal ones)")

    def needs_diagonal(self) -> str | None:
        if not any(self.params.products):
            return None
        xy, xz, yz = self.params.products
        return (f"the paper model keeps the diagonal of J only; with products of inertia (Ixy, Ixz, Iyz) = "
                f"({xy:.3g}, {xz:.3g}, {yz:.3g}) kg m^2 its error is no longer the O(A^2) kinematic bound "
                "(the neglected size is printed below the table)")

    def free_motion(self) -> str | None:
        """Why the cases on the vehicle's motion do not apply (None: they do): MuJoCo applies fluid forces the
        analytic reference cannot model, or the vehicle touches the scene as it hovers at the cases' start."""
        if self.fluid is not None and self.fluid.modelled is not None:
            return f"MuJoCo's fluid forces are not in the analytic reference: {self.fluid.modelled}"
        return self.once("start", self._touching_at_start) if self.can_touch else None

    def _touching_at_start(self) -> str | None:
        self.mj.reset(hover_state())
        self.mj.forward()
        d = self.mj.data
        if d.ncon or d.nefc:
            return (f"MuJoCo finds {d.ncon} contacts and {d.nefc} constraint rows with the vehicle hovering level "
                    "at the cases' start (1 m up); the cases compare free flight")
        return None

    # --- inputs --------------------------------------------------------------------------------------------
    def _check_feasible(self) -> None:
        """ModelError when the vehicle cannot hover within its control range, or leaves no room for the §8
        cases' differentials (d, delta) below its limit."""
        p = self.params
        if p.wrench:
            if not self.d > 0:
                raise ModelError(f"{self.model_path}: body wrench: the moment actuators' ctrlranges leave no room "
                                 f"around their hover commands {self.base.tolist()} for the cross-check's inputs")
            return
        w, top, unit = self.base, p.omega_max, p.omega_unit
        if not np.all(w < top):
            raise ModelError(f"{self.model_path}: infeasible vehicle: hovering needs {np.max(w):.4g} {unit} per "
                             f"rotor, above its limit {top:.4g} {unit} (sqrt of the actuators' ctrlrange); it "
                             "cannot lift itself")
        need = float(np.max(np.maximum(w + self.d, np.sqrt(w * w + self.delta))))
        if need > top or np.any(w * w < self.delta):
            raise ModelError(f"{self.model_path}: hover command {np.max(w):.4g} {unit} leaves "
                             f"{top - np.max(w):.4g} {unit} below the limit {top:.4g} {unit}; the cross-check's "
                             f"cases need {need - np.max(w):.4g} {unit} of headroom")

    def diff(self, axis: str) -> tuple:
        """The §8 speed differential: hover speeds +- d along the axis's pattern."""
        s = self.patterns[AXES.index(axis)]
        return tuple(float(w + self.d * k) for w, k in zip(self.base, s))

    def delta_diff(self, axis: str) -> tuple:
        """The §8 Omega^2 differential: w_i^2 +- delta along the axis's pattern (w_i where it is 0)."""
        s = self.patterns[AXES.index(axis)]
        return tuple(float(w) if k == 0 else math.sqrt(w * w + k * self.delta) for w, k in zip(self.base, s))

    def speed_range(self) -> tuple[float, float] | tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """(low, high) per-rotor commands (channel unit) for the cases' random and step inputs: half to 1.5
        times the hover speed, the top cut at the limit (inputs inside the control range: MuJoCo clips beyond
        it, the analytic side does not). A body wrench: (4,) arrays, the middle half of each ctrlrange."""
        if self.params.wrench:
            width = self.high - self.low
            return self.low + 0.25 * width, self.high - 0.25 * width
        w = self.params.hover_speed
        return 0.5 * w, min(1.5 * w, self.params.omega_max)

    def carry(self, man: Manoeuvre) -> Manoeuvre:
        """The manoeuvre with each amplitude scaled to give this airframe the accelerations it gives the
        default vehicle (the same object when every factor is 1)."""
        f = self.carry_factors
        if np.all(f == 1.0):
            return man
        return dataclasses.replace(man, roll=man.roll * f[0], pitch=man.pitch * f[1], yaw=man.yaw * f[2],
                                   thrust=man.thrust * f[3])

    def fit(self, man: Manoeuvre) -> Manoeuvre:
        """The manoeuvre carried to this airframe, its amplitudes then scaled (by the largest factor <= 1) so
        that every rotor command stays within [0, limit] around its hover command."""
        man = self.carry(man)
        w, top = self.base, self.params.omega_max
        swing = np.abs(self.patterns).T @ np.abs([man.roll, man.pitch, man.yaw])
        if self.params.wrench:    # each actuator within its own ctrlrange; the thrust offset on the thrust only
            assert self.thrust is not None      # set for a body wrench
            t = np.abs(self.thrust)
            up, down = swing + max(man.thrust, 0.0) * t, swing + max(-man.thrust, 0.0) * t
            with np.errstate(divide="ignore"):
                room = np.concatenate([np.where(up > 0, (self.high - w) / up, np.inf),
                                       np.where(down > 0, (w - self.low) / down, np.inf)])
            scale = min(1.0, float(np.min(room)))
        else:
            up, down = swing + max(man.thrust, 0.0), swing + max(-man.thrust, 0.0)
            scale = min(1.0, float(np.min((top - w) / up)), float(np.min(w / down)))
        if scale >= 1.0:
            return man
        return dataclasses.replace(man, name=f"{man.name}x{scale:.4f}", roll=man.roll * scale,
                                   pitch=man.pitch * scale, yaw=man.yaw * scale, thrust=man.thrust * scale)

    def speeds(self, man: Manoeuvre, t: float) -> np.ndarray:
        """Per-rotor commands (4,) of a fitted manoeuvre at time t, s."""
        if self.c2:
            return man.speeds(t, self.params.hover_speed)
        return man.speeds(t, self.base, self.patterns, self.thrust)

    def once(self, key, fn):
        if key not in self._cache:
            self._cache[key] = fn()
        return self._cache[key]

    # --- round-off scales ----------------------------------------------------------------------------------
    def scale_angular(self) -> float:
        """Largest angular-acceleration term, rad/s^2: one rotor's moment plus the drag torques (+ layout);
        otherwise max|J^-1| (row sums) times the largest torque sum at the limit."""
        p = self.params
        if self.c2:
            return p.arm * p.kp * p.omega_max ** 2 / min(p.Ixx, p.Iyy) + 4 * p.kd * p.omega_max ** 2 / p.Izz
        Jinv = np.linalg.inv(p.inertia)
        if p.wrench:
            return float(np.max(np.abs(Jinv).sum(1)) * np.max(np.abs(p.allocation[1:]) @ self.command_max()))
        return float(np.max(np.abs(Jinv).sum(1)) * np.max(np.abs(p.allocation[1:]).sum(1)) * p.omega_max ** 2)

    def scale_linear(self) -> float:
        p = self.params
        if self.c2:
            return p.g + 4 * p.kp * p.omega_max ** 2 / p.mass
        if p.wrench:
            return p.g + float(np.abs(p.allocation[0]) @ self.command_max()) / p.mass
        return p.g + float(np.abs(p.allocation[0]).sum()) * p.omega_max ** 2 / p.mass

    def command_max(self) -> np.ndarray:
        """(4,) the largest |actuator command| (ctrl units): omega_max^2 for rotors, max(|lo|, |hi|) otherwise."""
        p = self.params
        if p.wrench:
            return np.maximum(np.abs(p.ctrl_low), np.abs(p.ctrl_high))
        return np.full(4, p.omega_max ** 2)

    def scale_wrench(self, part: str) -> float:
        """Largest body force (part "force", N) or torque ("torque", N m) term of the actuators at their limits:
        4 kp Omega_max^2 (times the lever plus kd / kp for torques) for rotors; a body wrench's sum over its
        actuators of |its column of A| times its largest command."""
        p = self.params
        if p.wrench:
            rows = p.allocation[:1] if part == "force" else p.allocation[1:]
            return float(np.max(np.abs(rows) @ self.command_max()))
        return 4 * p.kp * p.omega_max ** 2 * (1.0 if part == "force" else self.lever() + p.kd / p.kp)

    def lever(self) -> float:
        """Largest hub distance from the centre of mass, m (the arm l for the + layout)."""
        p = self.params
        return p.arm if p.rotor_pos is None else float(np.max(np.linalg.norm(p.positions, axis=1)))

    def com_origin_shift(self, qacc: np.ndarray) -> np.ndarray:
        """MuJoCo's free-joint linear acceleration qacc[:3] (body origin, world) moved to the centre of mass:
        + alpha x (R c) + w x (w x R c), from the current data (qacc (6,), angular part in the body frame)."""
        c = np.array(self.params.com_offset)
        if not np.any(c):
            return qacc[:3]
        d = self.mj.data
        R = d.xmat[self.vehicle.body].reshape(3, 3)
        w = R @ d.qvel[3:6]
        rc = R @ c
        return qacc[:3] + np.cross(R @ qacc[3:6], rc) + np.cross(w, np.cross(w, rc))


def site_frames(af: Airframe) -> list[tuple[np.ndarray, np.ndarray, int]]:
    """(R (3, 3) site to body, position (3,) relative to the centre of mass in the body frame m, actuator id)
    of each thrust actuator, from the current MuJoCo data (model numbers for sites on the vehicle body)."""
    m, d, v = af.mj.model, af.mj.data, af.vehicle
    R0, x0 = d.xmat[v.body].reshape(3, 3), d.xpos[v.body]
    c = np.array(af.params.com_offset)
    out = []
    for act, site in zip(v.actuators, v.sites):
        Rs = site_rotation(m, d, v.body, site)
        if m.site_bodyid[site] == v.body:
            pos = np.array(m.site_pos[site])
        else:
            pos = R0.T @ (d.site_xpos[site] - x0)
        out.append((Rs, pos - c if np.any(c) else pos, int(act)))
    return out
