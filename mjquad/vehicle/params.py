"""Vehicle parameters read from a compiled MuJoCo model (the MJCF is the single source of truth).

Symbols follow MODEL_AND_CONTROL.md §2.2: a1..a5, b1..b3 are the coefficients of the corrected paper model
(errata E6, E7 applied). The vehicle is found by structure (:func:`find_vehicle`): the free-floating body
whose subtree carries four thrust actuators (site transmission, force along the site's z = body z). Its
geometry -- the actuator sites relative to the centre of mass, the gears, the full inertia tensor -- gives
the allocation matrix; nothing about the layout is written here.

Two actuator kinds, told apart by gear[2]:
    "speed"   gear = [0 0 kp 0 0 +-kd], kp != 1: ctrl = Omega^2 (rad^2/s^2), thrust kp Omega^2 (mjquad's file)
    "thrust"  gear = [0 0 1 0 0 +-c]: ctrl = thrust T in N, yaw moment c T (MuJoCo Menagerie's <motor site=..>)
mjquad works in actuator-command units w = ctrl throughout; the per-rotor channel it calls "omegas" is
sqrt(w): the rotor speed Omega in rad/s for "speed" motors, sqrt(T) in sqrt(N) for "thrust" motors
(:attr:`QuadParams.omega_unit`).
"""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import mujoco
import numpy as np

from mjquad import DEFAULT_MODEL
from mjquad.errors import ModelError

#: Spin direction s_i about +z_b of rotors 1..4 of assets/quadrotor.xml (choice C2), as read from its gears
#: (s_i = -sign(gear_i[5])): 1 and 3 clockwise seen from above. Other airframes: QuadParams.spin_signs.
SPIN_SIGNS = (-1.0, 1.0, -1.0, 1.0)
ROTORS = (1, 2, 3, 4)

_TOL = 1e-9
_AXES = ("thrust T", "roll torque tau_x", "pitch torque tau_y", "yaw torque tau_z")


@dataclasses.dataclass(frozen=True)
class QuadParams:
    """Physical constants of one vehicle. SI units throughout.

    mass: total mass including rotors, kg.  Ixx, Iyy, Izz: composite inertia about the centre of mass in the
    body frame, kg m^2.  Jr: rotor spin-axis inertia, kg m^2 (0: no rotor bodies).  arm: l, the mean hub
    distance from the centre of mass in the body x-y plane, m (the scale of the paper's U2, U3).
    kp: thrust per unit actuator command (N s^2 for "speed" motors; 1 for "thrust" motors).  kd: yaw moment
    per unit actuator command (N m s^2; m for "thrust" motors).  g: gravity, m/s^2.  omega_max:
    sqrt(ctrlrange[1]), rad/s (or sqrt(N)).  motor_tau: first-order motor lag on the command, s (0: none).
    rotor_pos: (4, 3) actuator sites relative to the centre of mass, body frame, m (None: the + layout of
    choice C2 at distance arm).  thrust_scale, yaw_scale: (4,) per-rotor gear[2] / kp and gear[5] / kd.
    products: (Ixy, Ixz, Iyz) of the inertia tensor about the centre of mass, kg m^2 (the controllers
    neglect them).  com_offset: (3,) centre of mass in the frame of the vehicle body, m.
    actuator: "speed" (ctrl = Omega^2) or "thrust" (ctrl = thrust in N).  source: the MJCF file (or "model")
    the parameters were read from (not compared: equal vehicles from two files are equal), so a controller
    built from params can linearise the same MuJoCo model (the LQR).
    """

    mass: float
    Ixx: float
    Iyy: float
    Izz: float
    Jr: float
    arm: float
    kp: float
    kd: float
    g: float
    omega_max: float
    motor_tau: float
    rotor_pos: tuple | None = None
    thrust_scale: tuple = (1.0, 1.0, 1.0, 1.0)
    yaw_scale: tuple = (1.0, -1.0, 1.0, -1.0)
    products: tuple = (0.0, 0.0, 0.0)
    com_offset: tuple = (0.0, 0.0, 0.0)
    actuator: str = "speed"
    source: str | None = dataclasses.field(default=None, compare=False)

    # --- derived coefficients (MODEL_AND_CONTROL.md §2.2) -------------------------------------------
    @property
    def a1(self) -> float:
        return (self.Iyy - self.Izz) / self.Ixx

    @property
    def a2(self) -> float:
        return self.Jr / self.Ixx

    @property
    def a3(self) -> float:
        return (self.Izz - self.Ixx) / self.Iyy

    @property
    def a4(self) -> float:
        return self.Jr / self.Iyy  # erratum E6: the paper divides by Ixx

    @property
    def a5(self) -> float:
        return (self.Ixx - self.Iyy) / self.Izz

    @property
    def b1(self) -> float:
        return self.arm / self.Ixx  # erratum E7: lever arm l, not "I"

    @property
    def b2(self) -> float:
        return self.arm / self.Iyy

    @property
    def b3(self) -> float:
        return 1.0 / self.Izz

    @property
    def spin_signs(self) -> tuple:
        """s_i (4,): +1 for a rotor spinning counter-clockwise about +z_b (its drag reaction is -z_b)."""
        return tuple(-1.0 if y > 0 else 1.0 for y in self.yaw_scale)

    @property
    def inertia(self) -> np.ndarray:
        """The full inertia tensor J (3, 3) about the centre of mass, body frame, kg m^2."""
        xy, xz, yz = self.products
        return np.array([[self.Ixx, xy, xz], [xy, self.Iyy, yz], [xz, yz, self.Izz]])

    @property
    def positions(self) -> np.ndarray:
        """(4, 3) actuator sites relative to the centre of mass, body frame, m."""
        if self.rotor_pos is not None:
            return np.array(self.rotor_pos, dtype=float)
        l = self.arm  # noqa: E741
        return np.array([[-l, 0.0, 0.0], [0.0, -l, 0.0], [l, 0.0, 0.0], [0.0, l, 0.0]])

    @property
    def allocation(self) -> np.ndarray:
        """A (4, 4): body wrench [T, tau_x, tau_y, tau_z] = A w, w the actuator commands (MODEL_AND_CONTROL.md
        §3): thrust f_i = kp s_i w_i along z_b at r_i gives tau = r_i x f_i, plus the yaw moment kd y_i w_i."""
        r = self.positions
        f = self.kp * np.asarray(self.thrust_scale, dtype=float)
        return np.array([f, r[:, 1] * f, -r[:, 0] * f, self.kd * np.asarray(self.yaw_scale, dtype=float)])

    @property
    def hover_commands(self) -> np.ndarray:
        """w_h (4,) = A^-1 [m g, 0, 0, 0]: the actuator commands that hold the vehicle level (Omega^2 or N)."""
        if self.uniform:
            return np.full(4, self.hover_speed ** 2)
        return np.linalg.solve(self.allocation, np.array([self.hover_thrust, 0.0, 0.0, 0.0]))

    @property
    def hover_speeds(self) -> np.ndarray:
        """sqrt(hover_commands) (4,): the rotor speeds at hover, rad/s (sqrt(N) for thrust motors)."""
        if self.uniform:
            return np.full(4, self.hover_speed)
        return np.sqrt(np.maximum(self.hover_commands, 0.0))

    @property
    def uniform(self) -> bool:
        """True when the four rotors share one hover command (symmetric about the centre of mass)."""
        if self.rotor_pos is None and self.thrust_scale == (1.0, 1.0, 1.0, 1.0):
            return True
        w = np.linalg.solve(self.allocation, np.array([self.hover_thrust, 0.0, 0.0, 0.0]))
        return bool(np.ptp(w) <= 1e-12 * np.max(np.abs(w)))

    @property
    def hover_speed(self) -> float:
        """Rotor speed at which four equal rotors carry the weight, rad/s (the mean scale for others)."""
        return math.sqrt(self.mass * self.g / (4.0 * self.kp))

    @property
    def hover_thrust(self) -> float:
        """Total thrust at hover, N."""
        return self.mass * self.g

    @property
    def omega_unit(self) -> str:
        """Unit of the per-rotor channel sqrt(ctrl): 'rad/s' (speed motors) or 'sqrt(N)' (thrust motors)."""
        return "rad/s" if self.actuator == "speed" else "sqrt(N)"

    def replace(self, **changes) -> QuadParams:
        return dataclasses.replace(self, **changes)

    # --- construction -------------------------------------------------------------------------------
    @classmethod
    def from_mjcf(cls, path: str | Path | None = None) -> QuadParams:
        """Compile the MJCF at ``path`` (default ``assets/quadrotor.xml``) and read its parameters."""
        return cls.from_model(load_model(path), source=str(path or DEFAULT_MODEL))

    @classmethod
    def from_model(cls, model: mujoco.MjModel, *, prefix: str = "", source: str = "model") -> QuadParams:
        """Read the parameters of the vehicle (see :func:`find_vehicle`) whose body name starts with ``prefix``.

        Raises ModelError naming what is missing or wrong.
        """
        v = find_vehicle(model, prefix=prefix, source=source)
        if not np.allclose(model.opt.gravity[:2], 0.0) or model.opt.gravity[2] >= 0:
            raise ModelError(f"{source}: gravity must point along -z (ENU world), got {model.opt.gravity}")
        name = v.name
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        quad = v.body
        mass = float(model.body_subtreemass[quad])
        com = data.subtree_com[quad]
        R0 = data.xmat[quad].reshape(3, 3)
        # composite inertia of the subtree about its centre of mass, in the frame of the vehicle body
        J = np.zeros((3, 3))
        for b in range(model.nbody):
            if not _in_subtree(model, b, quad):
                continue
            Rb = data.ximat[b].reshape(3, 3)
            Ib = Rb @ np.diag(model.body_inertia[b]) @ Rb.T
            r = data.xipos[b] - com
            J += Ib + model.body_mass[b] * (r @ r * np.eye(3) - np.outer(r, r))
        J = R0.T @ J @ R0
        J = 0.5 * (J + J.T)
        scale = float(np.max(np.diag(J)))
        offset = R0.T @ (com - data.xpos[quad])
        offset[np.abs(offset) < 1e-12] = 0.0        # float noise of the composite, not a design offset
        off = J - np.diag(np.diag(J))
        off[np.abs(off) < 1e-12 * scale] = 0.0

        pos, kps, yaws, wmax, taus = [], [], [], [], []
        for act, site in zip(v.actuators, v.sites):
            label = _label(model, mujoco.mjtObj.mjOBJ_ACTUATOR, act)
            gear = model.actuator_gear[act]
            if model.site_bodyid[site] == quad:     # exact numbers for sites on the vehicle body itself
                p = np.array(model.site_pos[site], dtype=float)
            else:
                p = R0.T @ (data.site_xpos[site] - data.xpos[quad])
            pos.append(p - offset)
            kps.append(float(gear[2]))
            yaws.append(float(gear[5]))
            if not model.actuator_ctrllimited[act] or model.actuator_ctrlrange[act, 0] != 0:
                raise ModelError(f"{source}: actuator {label} needs ctrlrange=\"0 max\" (Omega_max^2, or the "
                                 "largest thrust in N)")
            wmax.append(math.sqrt(model.actuator_ctrlrange[act, 1]))
            dyn = int(model.actuator_dyntype[act])
            if dyn in (int(mujoco.mjtDyn.mjDYN_FILTER), int(mujoco.mjtDyn.mjDYN_FILTEREXACT)):
                taus.append(float(model.actuator_dynprm[act, 0]))
            elif dyn == int(mujoco.mjtDyn.mjDYN_NONE):
                taus.append(0.0)
            else:
                raise ModelError(f"{source}: actuator {label} dynamics must be none, filter or filterexact")
        kinds = {"thrust" if k == 1.0 else "speed" for k in kps}
        if len(kinds) != 1:
            raise ModelError(f"{source}: the four thrust actuators of '{name}' mix ctrl = thrust (gear[2] = 1) "
                             f"and ctrl = Omega^2 (gear[2] = kp), gears[2] = {kps}")
        for label, values in (("ctrlrange (Omega_max^2 or thrust limit)", wmax), ("motor lag tau", taus)):
            if max(values) - min(values) > 1e-12 * max(abs(max(values)), 1.0):
                raise ModelError(f"{source}: the four rotors must share one {label}, got {values}")
        jrs = [float(model.body_inertia[h, 2]) for h in v.rotor_bodies]
        if jrs and max(jrs) - min(jrs) > 1e-12 * max(jrs):
            raise ModelError(f"{source}: the four rotor bodies must share one spin inertia Jr, got {jrs}")
        kp = kps[0] if len(set(kps)) == 1 else float(np.mean(kps))
        ayaw = [abs(y) for y in yaws]
        kd = ayaw[0] if len(set(ayaw)) == 1 else float(np.mean(ayaw))
        P = np.array(pos)
        arm = float(np.mean(np.hypot(P[:, 0], P[:, 1])))
        params = cls(mass=mass, Ixx=float(J[0, 0]), Iyy=float(J[1, 1]), Izz=float(J[2, 2]),
                     Jr=jrs[0] if jrs else 0.0, arm=arm, kp=kp, kd=kd, g=float(-model.opt.gravity[2]),
                     omega_max=wmax[0], motor_tau=taus[0], rotor_pos=tuple(map(tuple, P.tolist())),
                     thrust_scale=tuple(k / kp for k in kps), yaw_scale=tuple(y / kd for y in yaws),
                     products=(float(off[0, 1]), float(off[0, 2]), float(off[1, 2])),
                     com_offset=tuple(offset.tolist()), actuator=kinds.pop(), source=source)
        if params._is_c2():
            params = params.replace(rotor_pos=None)   # the + layout of choice C2 in its closed form (§3)
        check_allocation(params.allocation, source=source,
                         names=[_label(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a) for a in v.actuators])
        w = params.hover_commands
        if np.any(w < 0) or np.any(w > wmax[0] ** 2):
            raise ModelError(f"{source}: '{name}' cannot hover within its control range: hover commands "
                             f"{np.round(w, 6).tolist()} outside [0, {wmax[0] ** 2:g}]")
        return params

    def _is_c2(self) -> bool:
        l = self.arm  # noqa: E741
        c2 = ((-l, 0.0, 0.0), (0.0, -l, 0.0), (l, 0.0, 0.0), (0.0, l, 0.0))
        return (self.rotor_pos == c2 and self.thrust_scale == (1.0,) * 4 and self.yaw_scale == (1.0, -1.0, 1.0, -1.0)
                and self.com_offset == (0.0, 0.0, 0.0))


def check_allocation(A: np.ndarray, *, source: str = "model", names=None) -> None:
    """Raise ModelError when A (4, 4) is rank-deficient, saying which axes cannot be commanded independently."""
    A = np.asarray(A, dtype=float)
    norms = np.linalg.norm(A, axis=1)
    dead = [_AXES[j] for j in range(4) if norms[j] <= 0.0]
    who = f" (actuators {', '.join(names)})" if names else ""
    if dead:
        raise ModelError(f"{source}: the rotors{who} cannot produce {' or '.join(dead)} at all: the allocation "
                         "matrix is rank-deficient")
    D = A / norms[:, None]
    U, s, _ = np.linalg.svd(D)
    if s[-1] > 1e-9 * s[0]:
        return
    n = U[:, -1] / np.max(np.abs(U[:, -1]))
    tied = [f"{c:+.3g} {_AXES[j]}" for j, c in enumerate(n) if abs(c) > 1e-6]
    raise ModelError(f"{source}: the allocation matrix of the rotors{who} is rank-deficient: "
                     f"{', '.join(_AXES[j] for j, c in enumerate(n) if abs(c) > 1e-6)} cannot be commanded "
                     f"independently ({' '.join(tied)} = 0 for every command, rows scaled to unit norm); "
                     "check the spin directions (signs of gear[5]) and the rotor positions")


@dataclasses.dataclass(frozen=True)
class Vehicle:
    """Where one vehicle lives in a compiled model (ids). body: the free body; joint: its free joint;
    actuators, sites: (4,) thrust actuators and their sites, model order; rotor_joints, rotor_bodies: the
    spinning hinges at the sites ((4,) or () without rotor bodies)."""

    name: str
    body: int
    joint: int
    actuators: tuple
    sites: tuple
    rotor_joints: tuple
    rotor_bodies: tuple


#: Largest x or y component (in the body frame) of a thrust site's z axis: round-off only. The allocation
#: (QuadParams, Mixer) takes every thrust as pure body z and neglects the side forces and moments of a tilted
#: axis, so any tilt larger than round-off is a model mjquad would fly wrongly: it is refused, not rounded.
#: (MuJoCo's compiler itself treats a site rotation within ~1e-6 of the body's as the body's own, so
#: site_xmat hides such tilts; the site's compiled site_quat keeps them and is what is checked.)
AXIS_TOLERANCE = 1e-9


def site_rotation(model: mujoco.MjModel, data: mujoco.MjData, body: int, site: int) -> np.ndarray:
    """(3, 3) rotation of site in the frame of body (after mj_kinematics): the compiled site_quat for a site
    on the body itself, else from the world frames (site_xmat, xmat)."""
    if model.site_bodyid[site] == body:
        R = np.empty(9)
        mujoco.mju_quat2Mat(R, model.site_quat[site])
        return R.reshape(3, 3)
    return data.xmat[body].reshape(3, 3).T @ data.site_xmat[site].reshape(3, 3)


def find_vehicle(model: mujoco.MjModel, *, prefix: str = "", source: str = "model") -> Vehicle:
    """The free-floating body (name starting with ``prefix``) whose subtree carries four thrust actuators.

    A thrust actuator has a site transmission and gear [0 0 k 0 0 c] (k > 0) on a site whose z axis is the
    vehicle body's z. Rotor bodies are optional: a hinge about body z whose body sits at an actuator site
    is that rotor's spinning body (its inertia about z is Jr). Raises ModelError for: no free body, not
    exactly four thrust actuators, actuators on other bodies, a thrust axis not along body z, other joints.
    """
    free = [j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE
            and _label(model, mujoco.mjtObj.mjOBJ_BODY, model.jnt_bodyid[j], quote=False).startswith(prefix)]
    if not free:
        where = f" named '{prefix}...'" if prefix else ""
        raise ModelError(f"{source}: no free-floating body{where} (a vehicle needs a <freejoint/>; "
                         "see assets/quadrotor.xml)")
    site_acts = [a for a in range(model.nu) if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_SITE]
    owner = {}
    for a in site_acts:
        b = model.site_bodyid[model.actuator_trnid[a, 0]]
        owner[a] = next((model.jnt_bodyid[j] for j in free if _in_subtree(model, b, model.jnt_bodyid[j])), None)
    bodies = [model.jnt_bodyid[j] for j in free]
    carrying = [b for b in bodies if any(o == b for o in owner.values())]
    if not carrying:
        raise ModelError(f"{source}: no free body carries thrust actuators (an <motor>/<general> actuator with "
                         f"site=\"...\" on a site of the vehicle); free bodies: "
                         f"{[_label(model, mujoco.mjtObj.mjOBJ_BODY, b, quote=False) for b in bodies]}")
    if len(carrying) > 1 and not prefix:
        raise ModelError(f"{source}: {len(carrying)} free bodies carry thrust actuators "
                         f"({[_label(model, mujoco.mjtObj.mjOBJ_BODY, b, quote=False) for b in carrying]}); "
                         "mjquad flies one vehicle per file")
    quad = carrying[0]
    name = _label(model, mujoco.mjtObj.mjOBJ_BODY, quad, quote=False)
    joint = free[bodies.index(quad)]
    stray = [a for a, o in owner.items() if o is None]
    others = [a for a in range(model.nu) if a not in site_acts]
    if (stray or others) and not prefix:
        bad = [_label(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a) for a in stray + others]
        raise ModelError(f"{source}: actuators {', '.join(bad)} do not act on a site of the vehicle '{name}' "
                         "(mjquad drives exactly four thrust actuators on sites of the free body or its subtree)")
    acts = [a for a, o in owner.items() if o == quad]
    if len(acts) != 4:
        raise ModelError(f"{source}: the vehicle '{name}' has {len(acts)} thrust actuators "
                         f"({', '.join(_label(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a) for a in acts)}); "
                         "mjquad needs exactly 4 (a quadrotor)")
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    R0 = data.xmat[quad].reshape(3, 3)
    sites = []
    for a in acts:
        label = _label(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a)
        site = int(model.actuator_trnid[a, 0])
        gear = model.actuator_gear[a]
        Rs = site_rotation(model, data, quad, site)
        if np.any(np.abs(gear[[0, 1, 3, 4]]) > 0) or gear[2] <= 0 or np.any(np.abs(Rs[:2, 2]) > AXIS_TOLERANCE) \
                or Rs[2, 2] <= 0:
            raise ModelError(f"{source}: actuator {label} must push along the vehicle body's z axis: gear "
                             f"{gear.tolist()} must be [0 0 k 0 0 c] with k > 0 on a site whose z axis is body z "
                             f"(the site's z axis is {[float(f'{c:.3g}') for c in Rs[:, 2]]} in the body frame; x and "
                             f"y must be 0 within round-off, {AXIS_TOLERANCE:g})")
        if gear[5] == 0.0:
            raise ModelError(f"{source}: actuator {label} gear {gear.tolist()} has no yaw moment (gear[5] = 0); a "
                             "rotor's drag reaction is gear[5] = -s kd (speed motors) or -s c (thrust motors), "
                             "s = +1 for a rotor spinning counter-clockwise seen from above")
        sites.append(site)
    joints = [j for j in range(model.njnt) if j != joint and _in_subtree(model, model.jnt_bodyid[j], quad)]
    rotor_joints, rotor_bodies = [], []
    for site in sites:
        sp = data.site_xpos[site]
        hit = [j for j in joints if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE
               and np.linalg.norm(data.xpos[model.jnt_bodyid[j]] - sp) < 1e-9
               and np.linalg.norm(R0.T @ data.xmat[model.jnt_bodyid[j]].reshape(3, 3) @ model.jnt_axis[j]
                                  - (0, 0, 1)) < 1e-9]
        if hit:
            rotor_joints.append(hit[0])
            rotor_bodies.append(int(model.jnt_bodyid[hit[0]]))
    if rotor_joints and len(rotor_joints) != 4:
        raise ModelError(f"{source}: {len(rotor_joints)} of the 4 thrust sites of '{name}' have a spinning rotor "
                         "body (a hinge about body z at the site); give all four or none")
    extra = [j for j in joints if j not in rotor_joints]
    if extra:
        raise ModelError(f"{source}: the vehicle '{name}' has joints other than its free joint and rotor hinges: "
                         f"{', '.join(_label(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in extra)}")
    return Vehicle(name=name, body=int(quad), joint=int(joint), actuators=tuple(int(a) for a in acts),
                   sites=tuple(sites), rotor_joints=tuple(int(j) for j in rotor_joints),
                   rotor_bodies=tuple(rotor_bodies))


def _label(model, kind, i, *, quote: bool = True) -> str:
    name = mujoco.mj_id2name(model, kind, int(i))
    kind_name = str(kind).split(".")[-1].replace("mjOBJ_", "").lower()
    if name is None:
        return f"#{int(i)} (unnamed {kind_name})" if quote else f"#{int(i)}"
    return f"'{name}'" if quote else name


def _in_subtree(model: mujoco.MjModel, body: int, root: int) -> bool:
    while body > 0:
        if body == root:
            return True
        body = model.body_parentid[body]
    return body == root


def load_model(path: str | Path | None = None) -> mujoco.MjModel:
    """Compile an MJCF file; raise ModelError naming the file when it is missing or invalid."""
    p = Path(path) if path is not None else DEFAULT_MODEL
    if not p.is_file():
        raise ModelError(f"model file '{p}' does not exist (expected an MJCF .xml file)")
    try:
        return mujoco.MjModel.from_xml_path(str(p))
    except Exception as exc:  # mujoco raises ValueError with the parser's message
        msg = str(exc).strip().splitlines()
        raise ModelError(f"model file '{p}' is not valid MJCF: {' '.join(msg)[:300]}") from None
