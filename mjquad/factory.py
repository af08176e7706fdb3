"""One factory and one vocabulary for plants and controllers, shared by fly, tune and compare.

Plants::

    make_plant("mujoco", model=None, ideal=False, n_vehicles=1)      # MujocoPlant of an MJCF file
    make_plant("analytic", model=..., analytic_model="exact")        # the analytic model of the same vehicle
    make_plant(PLANT_PRESETS["ideal"])                                # a named preset of the study

``ideal`` is the paper's plant: no motor lag and control at every physics step
(:func:`default_control_rate`); otherwise the control rate defaults to 500 Hz.

Controllers::

    make_controller("backstepping", params, gains=k, position_gains=kp, scheduler=FuzzyGainScheduler())
    make_controller("iofl", params, gains=k, mapped=True)            # IOFL with back-stepping gains mapped (§5)
    make_controller("mypackage.module:MyController", params)         # a user's class, built as cls(params)

Names come from :data:`mjquad.controllers.CONTROLLERS` (add yours with ``register``) or ``module:attr``.
Gains files (``{"k": [k1..k8], "position": [...], "c": [...]}``) are read by
:func:`mjquad.controllers.gains.load_gains_file`; the ``--tuner`` vocabulary (fixed, ga, fuzzy) is the
registry :data:`mjquad.tuning.tuners.TUNERS`.
"""
from __future__ import annotations

import dataclasses
import inspect
from pathlib import Path
from typing import cast

from mjquad import DEFAULT_MODEL
from mjquad.controllers import AIRFRAME_CONTROLLERS, CONTROLLERS
from mjquad.controllers.contract import Controller, check_controller, default_substeps, raised
from mjquad.errors import InputError
from mjquad.registry import USER_FAILURES, load_object  # noqa: F401  (re-exported)

#: Kinds of plant.
PLANT_KINDS = ("mujoco", "analytic")
#: The shipped GA gains.
GA_GAINS = DEFAULT_MODEL.parent / "gains" / "ga.json"


@dataclasses.dataclass(frozen=True)
class PlantSpec:
    """A plant by kind (mujoco | analytic), MJCF model (None: assets/quadrotor.xml), ideal motors, the
    analytic model's form (exact | paper) and an integrator override of MuJoCo's."""

    kind: str = "mujoco"
    model: str | None = None
    ideal: bool = False
    analytic_model: str = "exact"
    integrator: str | None = None

    def __post_init__(self):
        if self.kind not in PLANT_KINDS:
            raise InputError(f"plant must be one of {', '.join(PLANT_KINDS)}, got {self.kind!r}")
        if self.analytic_model not in ("exact", "paper"):
            raise InputError(f"analytic model must be 'exact' or 'paper', got {self.analytic_model!r}")
        if self.model is not None:
            object.__setattr__(self, "model", str(check_model_path(self.model)))

    def with_model(self, model) -> PlantSpec:
        return dataclasses.replace(self, model=None if model is None else str(model))


#: The study's named plants (compare.py): the paper's plant, the default plant, the ideal analytic model.
PLANT_PRESETS = {
    "ideal": PlantSpec("mujoco", ideal=True),
    "default": PlantSpec("mujoco"),
    "analytic-ideal": PlantSpec("analytic", ideal=True),
    "ideal-rk4": PlantSpec("mujoco", ideal=True, integrator="rk4"),   # the integrator check of the study
}


def check_model_path(model) -> Path:
    """The MJCF path, checked: an existing regular file (InputError naming what it is otherwise)."""
    from mjquad.io import check_input_file
    return check_input_file(model, "model file", "an MJCF .xml file")


def make_plant(spec: PlantSpec | str = "mujoco", *, n_vehicles: int = 1, perturbation=None, sensors=None,
               **fields):
    """A plant of N vehicles from a PlantSpec, a preset name of PLANT_PRESETS, or a kind with fields;
    sensors: a SensorModel (or its registered name) for a flight that senses (MuJoCo plants only)."""
    from mjquad.plant import AnalyticPlant, MujocoPlant
    if isinstance(spec, str):
        spec = dataclasses.replace(PLANT_PRESETS[spec], **fields) if spec in PLANT_PRESETS else PlantSpec(spec, **fields)
    elif fields:
        spec = dataclasses.replace(spec, **fields)
    if spec.kind == "mujoco":
        return MujocoPlant(spec.model, ideal=spec.ideal, n_vehicles=n_vehicles, integrator=spec.integrator,
                           perturbation=perturbation, sensors=sensors)
    if sensors is not None:
        raise InputError("sensing needs the MuJoCo plant (its sensors are MuJoCo sensors)")
    if perturbation is not None:
        raise InputError("plant perturbations need the MuJoCo plant")
    ref = MujocoPlant(spec.model) if spec.model is not None else None
    return AnalyticPlant(None if ref is None else ref.params, model=spec.analytic_model, ideal=spec.ideal,
                         timestep=None if ref is None else ref.timestep, n_vehicles=n_vehicles)


def default_control_rate(plant, ideal: bool, requested: float | None = None) -> float:
    """The control rate, Hz: the requested one, else the physics rate for the ideal plant, else the largest
    rate <= 500 Hz that divides the model's physics rate (500 Hz at mjquad's 1 ms step). plant: a plant, or
    its physics step in s."""
    if requested is not None:
        return float(requested)
    step = plant if isinstance(plant, (int, float)) else plant.timestep
    rate = 1.0 / step
    return rate if ideal else rate / default_substeps(step)


def controller_names() -> str:
    return ", ".join([*CONTROLLERS, *AIRFRAME_CONTROLLERS]) + ", or module:Class"


def known_controller(name) -> bool:
    """Whether name is a registered controller (any vehicle's or an airframe's) or a module:Class path."""
    return isinstance(name, str) and (name in CONTROLLERS or name in AIRFRAME_CONTROLLERS or ":" in name)


def _compiled(entry) -> bool:
    from mjquad.controllers.base import CompiledController
    return isinstance(entry, type) and issubclass(entry, CompiledController)


def is_builtin(name: str) -> bool:
    """Whether the registry name is one of the compiled built-in controllers (gains, tuners apply)."""
    return name in CONTROLLERS and _compiled(CONTROLLERS[name])


def make_controller(name: str, params, *, gains=None, position_gains=None, scheduler=None,
                    mapped: bool = False, **options) -> Controller:
    """A controller by registry name or 'module:Class', for the vehicle params.

    For the built-ins: gains (8,) or (N, 8) in the controller's own form, or back-stepping gains with
    ``mapped=True`` for IOFL (§5 map); position_gains the same; scheduler a FuzzyGainScheduler. Any other
    entry is called as ``entry(params, **options)`` and must meet the controller contract.
    """
    if not isinstance(name, str) or not name:
        raise InputError(f"controller must be a name ({controller_names()}), got {name!r}")
    if ":" in name:
        entry = load_object(name)
    elif name in CONTROLLERS:
        entry = CONTROLLERS[name]
    elif name in AIRFRAME_CONTROLLERS:
        entry = AIRFRAME_CONTROLLERS[name]
    else:
        raise InputError(f"unknown controller {name!r}; expected one of {controller_names()}")
    if _compiled(entry):   # the built-ins
        kw = dict(options, scheduler=scheduler)
        if position_gains is not None:
            kw["position_gains"] = position_gains
        if mapped and gains is not None:
            if not hasattr(entry, "from_backstepping"):
                raise InputError(f"controller {name!r} has no map from back-stepping gains")
            return entry.from_backstepping(params, gains, **kw)
        if mapped and position_gains is not None:
            from mjquad.controllers.gains import iofl_from_backstepping
            kw["position_gains"] = iofl_from_backstepping(position_gains)
        return entry(params, **kw) if gains is None else entry(params, gains, **kw)
    if scheduler is not None or gains is not None or position_gains is not None:
        raise InputError(f"controller {name!r} is not a built-in: gains, position gains and the fuzzy tuner "
                         "apply to the built-in controllers only")
    if not callable(entry):
        raise InputError(f"{name!r} is not a class or factory of controllers (got {type(entry).__name__})")
    what = name.split(":")[-1]
    try:
        inspect.signature(entry).bind(params, **options)
    except TypeError as exc:        # the call itself does not fit the class or factory
        raise InputError(f"cannot build controller {name!r} as {what}(params"
                         f"{''.join(f', {k}=...' for k in options)}): {exc}") from None
    except ValueError:              # no signature to read (a compiled callable): the call will tell
        pass
    try:
        ctrl = entry(params, **options)
    except InputError:              # the controller's own check of its options: its message says it
        raise
    except USER_FAILURES as exc:    # the constructor failed: one line naming it, where, and why
        raise raised(name, f"{what}.__init__" if isinstance(entry, type) else what, exc) from exc
    check_controller(ctrl)
    return cast(Controller, ctrl)       # check_controller has checked its members at run time


def controller_with_gains(name: str, params, gains=None) -> Controller:
    """The controller ``name`` for the vehicle params, flying ``gains``: a gains file (str or Path, JSON
    ``{"k": [k1..k8], "position": [k9..k12], "c": [...], "integral_gains": [...]}``, as tune.py writes it), its
    parsed content (a mapping with those keys, or what :func:`mjquad.controllers.gains.load_gains_file`
    returns), or None: :func:`make_controller`'s defaults. As fly.py's ``--gains``: k (and position) for
    back-stepping; IOFL takes the file's "c", else its k through the §5 map; integral back-stepping takes
    "integral_gains" too. Raises InputError for gains given to a controller that is not a compiled built-in
    (cf-pid, cf-mellinger, lqr, se3, a user's: they bring their own), for integral back-stepping's gains
    given to another controller, and for a file whose "controller" names another one."""
    if gains is None:
        return make_controller(name, params)
    from collections.abc import Mapping

    from mjquad.controllers.gains import gains_mapping, iofl_from_backstepping, load_gains_file
    if not is_builtin(name):
        raise InputError(f"gains apply to the compiled built-in controllers "
                         f"({', '.join(n for n in CONTROLLERS if is_builtin(n))}); {name!r} brings its own gains")
    if isinstance(gains, (str, Path)):
        g, what = load_gains_file(gains), f"gains file '{gains}'"
    elif isinstance(gains, Mapping):
        g, what = gains_mapping(gains.get("raw", gains)), "gains"
    else:
        raise InputError(f"gains must be a gains file path or a mapping with \"k\": [k1..k8], got {type(gains).__name__}")
    declared = g["raw"].get("controller")
    if declared is not None and declared != name:
        raise InputError(f"{what} are {declared!r} gains, not {name!r}'s: fly them with controller {declared!r}")
    if g["integral"] is not None and name != "integral-backstepping":
        raise InputError(f"{what} have \"integral_gains\" (integral back-stepping's): fly them with controller "
                         f"'integral-backstepping', or use gains without them to fly k1..k8 with {name!r}")
    if name == "iofl":
        if g["c"] is not None:
            pos = None if g["position"] is None else iofl_from_backstepping(g["position"])
            return make_controller("iofl", params, gains=g["c"], position_gains=pos)
        return make_controller("iofl", params, gains=g["k"], position_gains=g["position"], mapped=True)
    extra = {"integral_gains": g["integral"]} if g["integral"] is not None else {}
    return make_controller(name, params, gains=g["k"], position_gains=g["position"], **extra)
