"""Vehicle parameters read from a compiled MuJoCo model (the MJCF is the single source of truth).

Symbols follow MODEL_AND_CONTROL.md §2.2: a1..a5, b1..b3 are the coefficients of the corrected paper model
(errata E6, E7 applied), and the rotor layout is choice C2 (rotor 1 rear, 2 right, 3 front, 4 left).
"""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import mujoco
import numpy as np

from mjquad import DEFAULT_MODEL
from mjquad.errors import ModelError

#: Spin direction s_i of rotors 1..4 about +z_b (choice C2): 1 and 3 clockwise seen from above.
SPIN_SIGNS = (-1.0, 1.0, -1.0, 1.0)
#: Unit direction of each hub from the centre of mass, in the body frame (rear, right, front, left).
HUB_DIRECTIONS = ((-1.0, 0.0), (0.0, -1.0), (1.0, 0.0), (0.0, 1.0))
ROTORS = (1, 2, 3, 4)

_TOL = 1e-9


@dataclasses.dataclass(frozen=True)
class QuadParams:
    """Physical constants of one vehicle. SI units throughout.

    mass: total mass including rotors, kg.  Ixx, Iyy, Izz: composite inertia about the centre of mass in the
    body frame, kg m^2.  Jr: rotor spin-axis inertia, kg m^2.  arm: hub distance l from the centre of mass, m.
    kp: thrust coefficient, N s^2 (thrust = kp Omega^2).  kd: drag coefficient, N m s^2.  g: gravity, m/s^2.
    omega_max: rotor speed limit, rad/s.  motor_tau: first-order motor lag on Omega^2, s (0: none).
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
    def hover_speed(self) -> float:
        """Rotor speed at which four rotors carry the weight, rad/s."""
        return math.sqrt(self.mass * self.g / (4.0 * self.kp))

    @property
    def hover_thrust(self) -> float:
        """Total thrust at hover, N."""
        return self.mass * self.g

    def replace(self, **changes) -> QuadParams:
        return dataclasses.replace(self, **changes)

    # --- construction -------------------------------------------------------------------------------
    @classmethod
    def from_mjcf(cls, path: str | Path | None = None) -> QuadParams:
        """Compile the MJCF at ``path`` (default ``assets/quadrotor.xml``) and read its parameters."""
        return cls.from_model(load_model(path), source=str(path or DEFAULT_MODEL))

    @classmethod
    def from_model(cls, model: mujoco.MjModel, *, prefix: str = "", source: str = "model") -> QuadParams:
        """Read the parameters of the vehicle whose element names start with ``prefix``.

        Required elements: body ``quad`` with a free joint, bodies ``rotor1..4`` on hinges ``spin1..4``,
        sites ``hub1..4`` and actuators ``rotor1..4`` (site transmission, gear [0 0 kp 0 0 -s_i kd],
        ctrl = Omega^2, ctrlrange [0, Omega_max^2]). Raises ModelError naming what is missing or wrong.
        """
        def need(kind: mujoco.mjtObj, name: str) -> int:
            i = mujoco.mj_name2id(model, kind, prefix + name)
            if i < 0:
                label = str(kind).split(".")[-1].replace("mjOBJ_", "").lower()
                raise ModelError(f"{source}: no {label} named '{prefix + name}' (mjquad needs it: see assets/quadrotor.xml)")
            return i

        quad = need(mujoco.mjtObj.mjOBJ_BODY, "quad")
        jnt = model.body_jntadr[quad]
        if model.body_jntnum[quad] != 1 or model.jnt_type[jnt] != mujoco.mjtJoint.mjJNT_FREE:
            raise ModelError(f"{source}: body '{prefix}quad' must have exactly one free joint")
        if not np.allclose(model.opt.gravity[:2], 0.0) or model.opt.gravity[2] >= 0:
            raise ModelError(f"{source}: gravity must point along -z (ENU world), got {model.opt.gravity}")

        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mass = float(model.body_subtreemass[quad])
        com = data.subtree_com[quad]
        R0 = data.xmat[quad].reshape(3, 3)
        # composite inertia of the subtree about its centre of mass, in the frame of body 'quad'
        J = np.zeros((3, 3))
        for b in range(model.nbody):
            if not _in_subtree(model, b, quad):
                continue
            Rb = data.ximat[b].reshape(3, 3)
            Ib = Rb @ np.diag(model.body_inertia[b]) @ Rb.T
            r = data.xipos[b] - com
            J += Ib + model.body_mass[b] * (r @ r * np.eye(3) - np.outer(r, r))
        J = R0.T @ J @ R0
        offset = R0.T @ (com - data.xpos[quad])
        if np.linalg.norm(offset) > 1e-9:
            raise ModelError(f"{source}: the centre of mass must be at the origin of body '{prefix}quad' "
                             f"(it is at {offset.round(9).tolist()} m in the body frame)")
        if np.max(np.abs(J - np.diag(np.diag(J)))) > 1e-9 * np.max(np.diag(J)):
            raise ModelError(f"{source}: the composite inertia must be diagonal in the body frame, got {J.tolist()}")

        arms, kps, kds, jrs, wmax, taus = [], [], [], [], [], []
        for i, sign, (dx, dy) in zip(ROTORS, SPIN_SIGNS, HUB_DIRECTIONS):
            site = need(mujoco.mjtObj.mjOBJ_SITE, f"hub{i}")
            if model.site_bodyid[site] != quad:
                raise ModelError(f"{source}: site '{prefix}hub{i}' must belong to body '{prefix}quad'")
            p = model.site_pos[site]
            arm = float(np.hypot(p[0], p[1]))
            if abs(p[2]) > _TOL or abs(p[0] - dx * arm) > 1e-9 or abs(p[1] - dy * arm) > 1e-9:
                raise ModelError(f"{source}: site '{prefix}hub{i}' at {p.tolist()} does not follow the rotor layout "
                                 "(rotor 1 rear -x, 2 right -y, 3 front +x, 4 left +y, in the plane z = 0)")
            arms.append(arm)
            act = need(mujoco.mjtObj.mjOBJ_ACTUATOR, f"rotor{i}")
            if model.actuator_trntype[act] != mujoco.mjtTrn.mjTRN_SITE or model.actuator_trnid[act, 0] != site:
                raise ModelError(f"{source}: actuator '{prefix}rotor{i}' must act on site '{prefix}hub{i}'")
            gear = model.actuator_gear[act]
            if np.any(np.abs(gear[[0, 1, 3, 4]]) > 0) or gear[2] <= 0 or -sign * gear[5] <= 0:
                raise ModelError(f"{source}: actuator '{prefix}rotor{i}' gear {gear.tolist()} must be "
                                 f"[0 0 kp 0 0 {'+' if sign < 0 else '-'}kd] with kp, kd > 0")
            kps.append(float(gear[2]))
            kds.append(float(abs(gear[5])))
            if not model.actuator_ctrllimited[act] or model.actuator_ctrlrange[act, 0] != 0:
                raise ModelError(f"{source}: actuator '{prefix}rotor{i}' needs ctrlrange=\"0 Omega_max^2\"")
            wmax.append(math.sqrt(model.actuator_ctrlrange[act, 1]))
            dyn = int(model.actuator_dyntype[act])
            if dyn in (int(mujoco.mjtDyn.mjDYN_FILTER), int(mujoco.mjtDyn.mjDYN_FILTEREXACT)):
                taus.append(float(model.actuator_dynprm[act, 0]))
            elif dyn == int(mujoco.mjtDyn.mjDYN_NONE):
                taus.append(0.0)
            else:
                raise ModelError(f"{source}: actuator '{prefix}rotor{i}' dynamics must be none, filter or filterexact")
            rotor = need(mujoco.mjtObj.mjOBJ_BODY, f"rotor{i}")
            hinge = need(mujoco.mjtObj.mjOBJ_JOINT, f"spin{i}")
            if (model.jnt_bodyid[hinge] != rotor or model.jnt_type[hinge] != mujoco.mjtJoint.mjJNT_HINGE
                    or not np.allclose(model.jnt_axis[hinge], (0, 0, 1)) or model.body_parentid[rotor] != quad):
                raise ModelError(f"{source}: joint '{prefix}spin{i}' must be a hinge about z of body "
                                 f"'{prefix}rotor{i}', a child of '{prefix}quad'")
            jrs.append(float(model.body_inertia[rotor, 2]))
        for label, values in (("arm", arms), ("kp", kps), ("kd", kds), ("Jr", jrs), ("Omega_max", wmax),
                              ("motor tau", taus)):
            if max(values) - min(values) > 1e-12 * max(abs(max(values)), 1.0):
                raise ModelError(f"{source}: the four rotors must share one {label}, got {values}")
        return cls(mass=mass, Ixx=float(J[0, 0]), Iyy=float(J[1, 1]), Izz=float(J[2, 2]), Jr=jrs[0],
                   arm=arms[0], kp=kps[0], kd=kds[0], g=float(-model.opt.gravity[2]), omega_max=wmax[0],
                   motor_tau=taus[0])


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
