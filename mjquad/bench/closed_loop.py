"""Closed-loop speed: whole flights per physics step against a bare mj_step loop on the same model."""
from __future__ import annotations

import mujoco

from mjquad.bench import _best


def closed_loop(*, duration: float = 10.0, repeats: int = 3) -> dict:
    """Real-time factor of a 10 s helix on the default plant (500 Hz control, 1 kHz physics, no video), with
    the fixed and the fuzzy tuner, and the cost per physics step relative to a bare mj_step loop."""
    from mjquad.controllers import BacksteppingController
    from mjquad.plant import MujocoPlant
    from mjquad.references import get_scenario
    from mjquad.sim import simulate
    from mjquad.tuning.fuzzy import FuzzyGainScheduler

    plant = MujocoPlant()
    scenario = get_scenario("helix")
    out = {}
    for label, sched in (("fixed", None), ("fuzzy", FuzzyGainScheduler())):
        ctrl = BacksteppingController(plant.params, scheduler=sched)
        simulate(plant, ctrl, scenario, duration=1.0)  # compile / warm up
        wall = _best(lambda: simulate(plant, ctrl, scenario, duration=duration), repeats)
        out[label] = wall
    n_steps = int(round(duration / plant.timestep))
    m = plant.model
    d = mujoco.MjData(m)

    def bare():
        mujoco.mj_resetDataKeyframe(m, d, 0)
        step = mujoco.mj_step
        for _ in range(n_steps):
            step(m, d)
    bare_wall = _best(bare, repeats)
    return {"rtf": duration / out["fixed"], "rtf_fuzzy": duration / out["fuzzy"],
            "step_cost_ratio": out["fixed"] / bare_wall, "step_cost_ratio_fuzzy": out["fuzzy"] / bare_wall,
            "bare_mj_step_us": 1e6 * bare_wall / n_steps, "loop_us_per_physics_step": 1e6 * out["fixed"] / n_steps,
            "duration_s": duration}
