"""Closed-loop speed: whole flights per physics step against bare MuJoCo stepping of the same model.

The built-in controllers on the C-side loop (the default; against a Python loop of single ``mj_step`` calls
and against C-side ``mj_step(m, d, nstep=N)``, the physics floor), the same on the per-step compiled path,
back-stepping through the public contract path (the overhead of the contract itself), a plain-numpy
cascaded PD through the contract (what a user's controller costs), and the numpy baselines LQR and SE(3)
(each a flight through the contract, against back-stepping's default flight).
"""
from __future__ import annotations

import mujoco
import numpy as np

from mjquad.bench.timing import _best
from mjquad.controllers.backstepping import BacksteppingController
from mjquad.controllers.lqr import LQRController
from mjquad.controllers.se3 import SE3Controller


def _example_controller():
    """The plain-numpy cascaded PD of examples/own_controller.py (position PD -> thrust vector -> attitude PD
    -> torques): the benchmark times the documented example itself."""
    import importlib.util

    from mjquad import DEFAULT_MODEL
    path = DEFAULT_MODEL.parent.parent / "examples" / "own_controller.py"
    spec = importlib.util.spec_from_file_location("mjquad_example_own_controller", path)
    assert spec is not None and spec.loader is not None       # a .py path: Python's source loader
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.CascadedPD


CascadedPD = _example_controller()


class _ThroughTheContract(BacksteppingController):
    """Back-stepping with compute overridden (by itself): simulate must take the public contract path."""

    def compute(self, t, X, ref):
        return super().compute(t, X, ref)


def closed_loop(*, duration: float = 10.0, repeats: int = 3, model=None) -> dict:
    """Real-time factor of a 10 s helix on the default plant (500 Hz control, 1 kHz physics, no video), with
    the fixed and the fuzzy tuner, the cost per physics step of the whole flight (the ``simulate`` call)
    relative to a Python loop of bare ``mj_step`` calls on the same model (step_cost_ratio) and to C-side
    ``mj_step(m, d, nstep=N)`` (floor_ratio), and the same for the per-step compiled path, for back-stepping
    through the contract path and for the plain-numpy cascaded PD (the floor is timed between any two of
    these, and each is against the floors just before and after it); lqr_over_backstepping_ratio,
    se3_over_backstepping_ratio: the whole flight of LQR, SE(3) (through the contract) over back-stepping's
    (fixed gains, its default path), with {lqr,se3,fixed}_us_per_control_step their flights' time per control
    step, physics included; law_floor_ratio: C-side stepping with only
    the built-in control step in the hook (:mod:`mjquad.bench.law_floor`, fixed and fuzzy gains) over the floor,
    what no C-side loop with that controller can go below, and loop_over_law_ratio: the flight over it. Ratios:
    the median over the repeats of each repeat's own ratio (floor_ratio_spread: the smallest and largest of
    floor_ratio's); timings: the best.
    model: another vehicle MJCF (its own timestep; control at the default rate, the largest <= 500 Hz that
    divides its physics rate). A model the C-side loop refuses flies the built-ins per step (``paths`` and
    ``c_loop_refused`` say so)."""
    from mjquad.bench.timing import reset_data
    from mjquad.factory import default_control_rate
    from mjquad.plant import MujocoPlant
    from mjquad.references import get_scenario
    from mjquad.sim import simulate
    from mjquad.sim.cloop import unsupported
    from mjquad.tuning.fuzzy import FuzzyGainScheduler

    plant = MujocoPlant(model)
    rate = default_control_rate(plant, ideal=False)
    scenario = get_scenario("helix")
    paths = {}
    fuzzy = FuzzyGainScheduler()
    flights = (("fixed", BacksteppingController(plant.params), "auto"),
               ("fuzzy", BacksteppingController(plant.params, scheduler=fuzzy), "auto"),
               ("per_step", BacksteppingController(plant.params), "per-step"),
               ("per_step_fuzzy", BacksteppingController(plant.params, scheduler=fuzzy), "per-step"),
               ("contract", _ThroughTheContract(plant.params), "auto"),
               ("python", CascadedPD(plant.params), "auto"),
               ("lqr", LQRController(plant.params), "auto"),
               ("se3", SE3Controller(plant.params), "auto"))
    for label, ctrl, path in flights:
        log = simulate(plant, ctrl, scenario, duration=1.0, control_rate=rate, path=path)  # compile / warm up
        paths[label] = log.meta["path"]
    refused = unsupported(plant)
    built_in = "c-loop" if refused is None else "compiled"
    expect = {"fixed": built_in, "fuzzy": built_in, "per_step": "compiled", "per_step_fuzzy": "compiled",
              "contract": "contract", "python": "contract", "lqr": "contract", "se3": "contract"}
    if paths != expect:
        raise RuntimeError(f"unexpected loop paths {paths}")
    n_steps = int(round(duration / plant.timestep))
    n_control = int(round(duration * rate))
    m = plant.model
    d = mujoco.MjData(m)

    def bare():
        reset_data(m, d)
        step = mujoco.mj_step
        for _ in range(n_steps):
            step(m, d)

    def floor():
        reset_data(m, d)
        mujoco.mj_step(m, d, n_steps)
    laws = {}
    if refused is None:            # the law's floor: the physics and the built-in control step alone (law_floor.py)
        from mjquad.bench.law_floor import LawFloor
        from mjquad.vehicle.mixer import Mixer
        x0, r0 = scenario.initial_state, scenario.reference(0.0)
        for label, sch in (("law", None), ("law_fuzzy", fuzzy)):
            laws[label] = LawFloor(BacksteppingController(plant.params, scheduler=sch), Mixer(plant.params), d, x0,
                                   r0, int(round(1.0 / (rate * plant.timestep))), 1.0 / rate)
            laws[label].time(m, 10)
    # every repeat times the floor between any two other timings (flights, laws, the Python loop), so that
    # each has a floor just before and just after it; its own ratio is to the mean of those two (a change of
    # the machine's speed between timings, which swings by tens of % within seconds here, mostly cancels). A
    # ratio is the median over the repeats of those; a ratio of two timings (step_cost_ratio: the flight over
    # the Python loop) the median of the quotients of their own ratios; the timings are the best.
    runs = [(label, lambda c=ctrl, pa=path: simulate(plant, c, scenario, duration=duration, control_rate=rate,
                                                      path=pa)) for label, ctrl, path in flights]
    runs += [("bare", bare)] + [(label, lambda lw=law: lw.time(m, n_steps)) for label, law in laws.items()]
    walls: dict = {}
    rel: dict = {}
    for _ in range(repeats):
        before = _best(floor, 1)
        walls.setdefault("floor", []).append(before)
        for label, fn in runs:
            wall = _best(fn, 1)
            after = _best(floor, 1)
            walls.setdefault(label, []).append(wall)
            walls["floor"].append(after)
            rel.setdefault(label, []).append(wall / (0.5 * (before + after)))
            before = after
    w = {label: np.asarray(v) for label, v in walls.items()}
    r = {label: np.asarray(v) for label, v in rel.items()}
    out = {label: float(v.min()) for label, v in w.items()}
    bare_wall, floor_wall = out["bare"], out["floor"]

    def ratio(label: str, ref: str) -> float:
        return float(np.median(r[label] if ref == "floor" else r[label] / r[ref]))
    return {"rtf": duration / out["fixed"], "rtf_fuzzy": duration / out["fuzzy"],
            "rtf_python_controller": duration / out["python"],
            "floor_ratio": ratio("fixed", "floor"), "floor_ratio_fuzzy": ratio("fuzzy", "floor"),
            "floor_ratio_spread": [float(x) for x in np.sort(r["fixed"])[[0, -1]]], "repeats": repeats,
            "step_cost_ratio": ratio("fixed", "bare"), "step_cost_ratio_fuzzy": ratio("fuzzy", "bare"),
            **({"law_floor_ratio": ratio("law", "floor"), "law_floor_ratio_fuzzy": ratio("law_fuzzy", "floor"),
                "loop_over_law_ratio": ratio("fixed", "law"), "loop_over_law_ratio_fuzzy": ratio("fuzzy", "law")}
               if laws else {}),
            "per_step_cost_ratio": ratio("per_step", "bare"),
            "per_step_cost_ratio_fuzzy": ratio("per_step_fuzzy", "bare"),
            "contract_path_cost_ratio": ratio("contract", "bare"),
            "python_controller_cost_ratio": ratio("python", "bare"),
            "contract_overhead_us_per_control_step": 1e6 * (out["contract"] - out["per_step"]) / n_control,
            "python_controller_us_per_control_step": 1e6 * (out["python"] - out["per_step"]) / n_control,
            **{f"{c}_over_backstepping_ratio": ratio(c, "fixed") for c in ("lqr", "se3")},
            **{f"{c}_us_per_control_step": 1e6 * out[c] / n_control for c in ("lqr", "se3", "fixed")},
            "bare_mj_step_us": 1e6 * bare_wall / n_steps, "floor_mj_step_us": 1e6 * floor_wall / n_steps,
            "loop_us_per_physics_step": 1e6 * out["fixed"] / n_steps, "duration_s": duration,
            "control_rate_hz": rate, "physics_rate_hz": 1.0 / plant.timestep, "paths": paths,
            "c_loop_refused": refused}
