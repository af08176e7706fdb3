"""What sensing costs in wall time: the same helix flown on the true state (C-side loop, and per step) and on
an estimate from the default sensors (the estimator "truth": sensors simulated and logged, the controller on
the true state; "ekf"; "complementary"), as ratios over the C-side flight and over the per-step flight of
the same run."""
from __future__ import annotations


def sensing_bench(*, duration: float = 10.0, repeats: int = 3, model=None) -> dict:
    """Real-time factors of a helix of ``duration`` s (back-stepping, default control rate) without sensing
    (C-side loop and per step) and with the default sensors and each built-in estimator; ``*_over_c_loop`` and
    ``*_over_per_step``: the flight's wall time over the sensing-free flight's. Timings: the best of
    ``repeats``; every flight compiled and warmed up first."""
    from mjquad.bench.timing import _best
    from mjquad.controllers import BacksteppingController
    from mjquad.factory import default_control_rate
    from mjquad.plant import MujocoPlant
    from mjquad.references import get_scenario
    from mjquad.sim import simulate
    from mjquad.sim.sensing import Sensing

    plain, sensed = MujocoPlant(model), MujocoPlant(model, sensors="default")
    rate = default_control_rate(plain, ideal=False)
    sc = get_scenario("helix")
    flights: dict[str, tuple[MujocoPlant, str | None, str]] = {"c_loop": (plain, None, "auto"),
                                                              "per_step": (plain, None, "per-step")}
    flights.update({f"sensing_{e}": (sensed, e, "auto") for e in ("truth", "ekf", "complementary")})

    def fly(label, d):
        plant, est, path = flights[label]
        return simulate(plant, BacksteppingController(plant.params), sc, duration=d, control_rate=rate, path=path,
                        sensing=None if est is None else Sensing(est, seed=0))
    out, wall = {}, {}
    for label in flights:
        fly(label, 0.5)                                  # compile and warm up
        wall[label] = _best(lambda label=label: fly(label, duration), repeats)
        out[f"{label}_realtime_factor"] = duration / wall[label]
    for label in flights:
        if label.startswith("sensing"):
            out[f"{label}_over_c_loop"] = wall[label] / wall["c_loop"]
            out[f"{label}_over_per_step"] = wall[label] / wall["per_step"]
    out["paths"] = {label: fly(label, 0.1).meta["path"] for label in flights}
    return out
