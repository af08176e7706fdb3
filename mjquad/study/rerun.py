"""One stored Monte-Carlo flight flown again: ``fly.py --from-results results.json --cell SET/CONDITION/TUNER
--run K [--scenario NAME]``.

The study's results.json keeps, for every cell of its robustness Monte-Carlo (a scenario set and a
condition), each run's draw (``robust[set][condition]["draws"]``: the vehicle's perturbation and one
disturbance per flight, with its seed) and, per tuner, each run's score and each flight's part of it
(``tuners[tuner]["flight_scores"]``). :func:`stored_flight` reads one flight of one run back: the plant,
the controller the study built for that tuner (:func:`mjquad.study.jobs.make_controller`, the gains of
the results' own meta), the scenario, the horizon, the perturbation and the disturbance. Flown by
``simulate`` on one vehicle, it is the study's flight bit for bit (batching is exact) in the environment
the results' provenance names, and :meth:`StoredFlight.compare` says so by the study's own summary of the
flight. Another Python minor version or another MuJoCo, numpy, scipy or numba release rounds differently
(`mjquad.io.environment_differences`): there the flight score agrees within the flight's rounding bound
(:func:`mjquad.tuning.rounding.flight_bound`, 64 ulp per physics step), and compare names the differences.
A flight of the sensing condition is another matter: its IMU quantises (one step of the BMI088's 16 bits),
so a rounding-level difference sometimes lands a sample on the next step; that step is fed back and moves
the flight, which makes the next flip likelier, and the difference grows exponentially to the scale of one
quantisation step in the measurements (measured: from 1e-16 m at 20 ms to 1e-4 m at 6 s on a helix). Its
score elsewhere agrees within :data:`SENSED_ELSEWHERE` of itself: on Python 3.10 (MuJoCo 3.17.0, numpy
2.2.6) against the committed sensing study's 3.11 (4.0.1, 2.4.6) six helix flights of four cells moved by
8.1e-6 to 3.65e-3 of their score, on Python 3.13 (numpy 2.5.5) by 0 to 4.51e-3; six step flights by at most
2.8e-8 on 3.10 and 0 on 3.13.

A run of the helix set is one flight (the helix); a run of the step set is four (step-roll, step-pitch,
step-yaw, step-z), so ``--scenario`` names which (its run score is the sum of the four flight scores).
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mjquad.controllers.contract import Controller
from mjquad.errors import InputError
from mjquad.plant import MujocoPlant
from mjquad.plant.perturbations import Disturbance, Perturbation
from mjquad.study import jobs, robust
from mjquad.study.study import TUNERS, StudyConfig

if TYPE_CHECKING:
    from mjquad.sim.sensing import Sensing

#: The relative agreement of a sensed flight's score re-flown in another environment (module doc; 4.4 times
#: the largest move measured, 4.5e-3).
SENSED_ELSEWHERE = 0.02


@dataclasses.dataclass(frozen=True)
class StoredFlight:
    """One flight of one stored run. cell: "set/condition/tuner".  run: index in the cell.  scenario: the
    flight's scenario (flight: its index in the run).  duration: s.  method, gains (8,), position (4,),
    integral (6,) or None: the controller as the study built it.  model: MJCF (None: the default vehicle).
    draw: the run's draw as stored.  stored: {"run_score", "run_success", "flight_score"} from results.json.
    seed: the study's seed (the sensing condition's noise).  provenance: the results' meta.provenance (the
    environment they were computed in; None: not recorded)."""

    cell: str
    set: str
    condition: str
    tuner: str
    run: int
    flight: int
    scenario: str
    duration: float
    method: str
    gains: tuple
    position: tuple
    integral: tuple | None
    model: str | None
    draw: dict
    stored: dict
    seed: int = 0
    provenance: dict | None = None

    @property
    def perturbation(self) -> Perturbation | None:
        return robust.run_of(self.draw).perturbation

    @property
    def disturbance(self) -> Disturbance | None:
        return robust.run_of(self.draw).disturbances[self.flight]

    @property
    def sensing_spec(self) -> tuple | None:
        """(sensor model, estimator, the job's noise seed) of the sensing condition, else None."""
        return robust.condition_sensing(self.condition, self.seed)

    def sensing(self) -> Sensing | None:
        """The flight's mjquad.sim.sensing.Sensing (None off the sensing condition): vehicle v = run x flights
        + flight of the study's job, its noise seed :func:`mjquad.study.jobs.sensing_seed`."""
        spec = self.sensing_spec
        if spec is None:
            return None
        from mjquad.sim.sensing import Sensing
        v = self.run * len(robust.SETS[self.set]) + self.flight
        return Sensing(spec[1], seed=jobs.sensing_seed(spec[2], v))

    def plant(self) -> tuple[MujocoPlant, float]:
        """(plant, control rate Hz): the study's default plant of the results' model, one vehicle (with the
        sensing condition's sensors)."""
        spec = self.sensing_spec
        plant, rate = jobs.make_plant("default", 1, self.model, None if spec is None else spec[0])
        assert isinstance(plant, MujocoPlant)       # the "default" preset is a MuJoCo plant
        return plant, rate

    def controller(self, params) -> Controller:
        """The controller the study flew this tuner with (one vehicle)."""
        return jobs.make_controller(self.method, params, np.array([self.gains]), self.position, self.integral)

    def compare(self, log, hover_speed: float, timestep: float) -> dict:
        """The re-flown flight against the stored one: {"stored", "reflown": {"flight_score", "status"},
        "same": flight scores equal bit for bit (both None for a lost flight), "environment": how this one
        differs from the results' ([]: the same; module doc), "bound": how far the score may move in another
        environment (the flight's rounding bound; SENSED_ELSEWHERE of the score for a sensed flight; None
        for a lost flight), "agrees": same, or, in another environment, within the bound}.
        timestep: the plant's physics step (s)."""
        from mjquad.io import environment_differences
        from mjquad.tuning.rounding import flight_bound
        s = jobs.summarize(log, self.scenario, hover_speed, detail=False)
        score, was = robust.flight_score(s, self.set), self.stored["flight_score"]
        same = score == was
        env = environment_differences(self.provenance or {})
        if score is None or was is None:
            bound = None
        elif self.sensing_spec is not None:
            bound = SENSED_ELSEWHERE * abs(was)
        else:
            bound = float(flight_bound(was, round(self.duration / timestep)))
        agrees = same or bool(env and bound is not None and score is not None and was is not None
                              and abs(score - was) <= bound)
        return {"stored": self.stored, "reflown": {"flight_score": score, "status": s["status"]}, "same": same,
                "environment": env, "bound": bound, "agrees": agrees}


def load_results(path: str | Path) -> dict:
    """results.json of compare.py (InputError for an unreadable file or one without stored draws)."""
    from mjquad.io import check_input_file
    p = check_input_file(path, "--from-results", "a results.json written by compare.py")
    try:
        res = json.loads(p.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"--from-results '{p}' is not JSON ({exc})") from None
    if not isinstance(res, dict) or "robust" not in res or "meta" not in res:
        raise InputError(f"--from-results '{p}' is not a results.json of compare.py (no 'robust' and 'meta')")
    return res


def stored_flight(res: dict, cell: str, run: int, scenario: str | None = None) -> StoredFlight:
    """Flight ``scenario`` (None: the only one of a helix run) of run ``run`` of ``cell`` ("set/condition/
    tuner") in the results dict res. InputError naming what is missing or wrong."""
    parts = cell.split("/") if isinstance(cell, str) else []
    if len(parts) != 3:
        raise InputError(f"--cell must be SET/CONDITION/TUNER (e.g. steps/combined/ga), got {cell!r}")
    sset, cond, tuner = parts
    rob = res["robust"]
    if sset not in rob:
        raise InputError(f"--cell: no scenario set {sset!r} in the results; they have {', '.join(rob)}")
    if cond not in rob[sset]:
        raise InputError(f"--cell: no condition {cond!r} in {sset}; the results have {', '.join(rob[sset])}")
    c = rob[sset][cond]
    if tuner not in c["tuners"]:
        raise InputError(f"--cell: no tuner {tuner!r} in {sset}/{cond}; the results have {', '.join(c['tuners'])}")
    if "draws" not in c or "flight_scores" not in c["tuners"][tuner]:
        raise InputError("--from-results: these results keep no draws (written before results.json stored each "
                         "run's draw); make them again with compare.py")
    n = len(c["draws"])
    if isinstance(run, bool) or not isinstance(run, (int, np.integer)) or not 0 <= run < n:
        raise InputError(f"--run must be a run index in [0, {n - 1}] for {cell} ({n} runs), got {run!r}")
    flights = robust.SETS[sset]
    if scenario is None and len(flights) == 1:
        scenario = flights[0]
    if scenario is None or scenario not in flights:
        raise InputError(f"--scenario must name the flight of the run: one of {', '.join(flights)} for the {sset} "
                         f"set, got {scenario!r}")
    m = res["meta"]
    config: dict[str, Any] = {k: (tuple(v) if isinstance(v, list) else v) for k, v in m["config"].items()}
    cfg = StudyConfig(k=tuple(m["gains"]["k"]), position=tuple(m["gains"]["position"]), **config)
    method, which = TUNERS[tuner]
    t = c["tuners"][tuner]
    f = flights.index(scenario)
    return StoredFlight(cell=cell, set=sset, condition=cond, tuner=tuner, run=int(run), flight=f, scenario=scenario,
                        duration=float(cfg.helix_horizon if sset == "helix" else cfg.step_horizon), method=method,
                        gains=cfg.gains(which), position=cfg.position_gains(which),
                        integral=cfg.integral_gains(which), model=cfg.model, draw=c["draws"][run],
                        stored={"run_score": t["scores"][run], "run_success": t["successes"][run],
                                "flight_score": t["flight_scores"][run][f]}, seed=int(cfg.seed),
                        provenance=m.get("provenance"))
