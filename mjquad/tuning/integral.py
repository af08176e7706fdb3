"""The GA for integral back-stepping on the nominal plant: k1..k8 and the inner integral rates r = ki / ka of
phi, theta, psi, z (:data:`mjquad.controllers.gains.INTEGRAL_GENES`; mjquad/tuning/families.py says why
rates), on the paper's four unit steps. The robust form (the plant set of mjquad.tuning.robust) is
``RobustProblem(controller="integral-backstepping")``, through the GA driver :func:`mjquad.tuning.ga.tune`.

    from mjquad.tuning.integral import evaluate, tune
    costs = evaluate(genes, problem)              # genes (P, 12) in log10 units -> J (P,)
    state = tune(problem, GAConfig(population=20, generations=10, seed=0))
    k, ki = integral_genes_to_gains(state.best_x)

The cost is the GA's cost (:func:`mjquad.tuning.cost.run_costs`: weighted ISE of phi, theta, psi, z plus
the saturation term, 1e6-graded failures) over the **finite** horizon ``problem.horizon`` (the paper's, not
the infinite-horizon tail of ``tail=True``: the hold linearisation of mjquad.tuning.cost does not model the
integrator states, so a problem with ``tail=True`` is refused; use a horizon of a few seconds, e.g. 5 s,
so that the integrals' slow modes count). Each gene's log10 bounds are
:data:`mjquad.controllers.gains.INTEGRAL_GENE_BOUNDS`; the GA itself (:func:`mjquad.tuning.ga.run_ga`, the
same operators and seeds) searches the unit cube, mapped affinely onto them. One process, all candidates of
a generation in one batched flight.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from mjquad.controllers.gains import INTEGRAL_GENES, integral_genes_to_gains
from mjquad.controllers.integral_backstepping import IntegralBacksteppingController
from mjquad.errors import InputError
from mjquad.sim import simulate
from mjquad.tuning.cost import TuningProblem, run_costs
from mjquad.tuning.families import IntegralBackstepping, family
from mjquad.tuning.ga import GAConfig, GAState, run_ga


def _check(problem: TuningProblem) -> None:
    if problem.tail:
        raise InputError("integral back-stepping is tuned on a finite horizon: use a TuningProblem with "
                         "tail=False (the hold linearisation does not model the integrator states)")


def evaluate(genes, problem: TuningProblem) -> np.ndarray:
    """Costs J (P,) of genes (P, 12) or (12,) in log10 units (INTEGRAL_GENES order), every candidate flying
    every scenario of the problem for its horizon, in one batch."""
    _check(problem)
    genes = np.atleast_2d(np.asarray(genes, dtype=float))
    if genes.ndim != 2 or genes.shape[1] != len(INTEGRAL_GENES) or not np.all(np.isfinite(genes)):
        raise InputError(f"genes must be finite with shape (P, {len(INTEGRAL_GENES)}), got {genes.shape}")
    runs = problem.runs()
    P, R = len(genes), len(runs)
    plant = problem.make_plant(P * R)
    k, ki = integral_genes_to_gains(genes)
    ctrl = IntegralBacksteppingController(plant.params, np.repeat(k, R, axis=0),
                                          integral_gains=np.repeat(ki, R, axis=0), filter_omega=None)
    log = simulate(plant, ctrl, runs * P if R > 1 else runs[0], duration=problem.horizon,
                   control_rate=problem.rate(plant.timestep), limits=problem.limits())
    lead = (lambda a: a[None]) if P * R == 1 else (lambda a: a)
    # vehicle p * R + r is candidate p in run r (runs * P lists the runs per candidate)
    J, _, _ = run_costs(log.time, lead(log.errors)[..., :4], lead(log.saturated), np.atleast_1d(log.t_fail),
                        horizon=problem.horizon, weights=problem.cost_weights, rho_sat=problem.rho_sat,
                        sat_scale=problem.sat_scale)
    return J.reshape(P, R).sum(axis=1)


def unit_to_genes(u: np.ndarray) -> np.ndarray:
    """GA coordinates u in [0, 1]^12 -> genes in log10 units within INTEGRAL_GENE_BOUNDS."""
    fam = family("integral-backstepping")
    assert isinstance(fam, IntegralBackstepping)      # the registry's integral family
    return fam.log_genes(u)


def tune(problem: TuningProblem, config: GAConfig, *, on_generation=None) -> GAState:
    """Run the GA (config: population, generations, seed; its n_genes and bounds are set here) and return
    its final state with ``best_x`` converted to genes (log10 units)."""
    _check(problem)
    cfg = dataclasses.replace(config, n_genes=len(INTEGRAL_GENES), bounds=(0.0, 1.0))
    state = run_ga(lambda u: evaluate(unit_to_genes(u), problem), cfg, on_generation=on_generation)
    state.population = unit_to_genes(state.population)
    return state
