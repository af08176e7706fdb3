"""Fuzzy gain scheduler (MODEL_AND_CONTROL.md §7): Table 2 in skfuzzy, compiled once into a fast lookup table.

The one definition of the fuzzy system is :func:`build_control_system`: a ``skfuzzy.control`` Mamdani system
built from :data:`TABLE2`, with inputs sigma (progress, the paper's x(5) column input) and rho (rate error,
the x(6) row input) on [0, 1], output y* on [0, 1], the Ruspini terms S, MS, MB, B of §7, min for AND and
for the implication (clipping), max aggregation, centroid defuzzification.

skfuzzy's ``ControlSystemSimulation.compute()`` costs milliseconds a call, so :func:`compile_table` evaluates
that same system once on a (3k+1) x (3k+1) node grid of (sigma, rho). It reads the membership functions,
the rules, their AND function and the accumulation method from the system object itself and applies
skfuzzy's own primitives (``interp_membership``, ``Rule.and_func``, ``Consequent.accumulation_method``),
vectorised; only the centroid is re-expressed, as two dot products equivalent to
``skfuzzy.defuzzify.centroid`` (the exact integral of the sampled, piecewise-linear output membership). :func:`lut_eval` then interpolates that table. Measured
errors (tests/test_fuzzy.py, ``bench()``): table nodes vs ``ControlSystemSimulation`` about 2e-6 (skfuzzy
also inserts the cut-level crossings into the output universe, which this does not); interpolation at
most about 5e-4 at k = 64 (largest half a cell from the corners (0, 0), (1/3, 2/3), (2/3, 1/3)); the
target is at most 3e-3 (docs: Performance).

Why a triangulated (not bilinear) interpolation: the rule strengths min(mu_row(rho), mu_col(sigma)) of
the piecewise-linear terms (slope +-3) switch along the diagonals sigma = +-rho + c of every third-square
[i/3, (i+1)/3] x [j/3, (j+1)/3], and their max switches along its mid-lines. Bilinear interpolation
cannot follow a kink that cuts a cell diagonally (its error falls only like the node spacing: 1.9e-3 at
301 nodes), so :func:`lut_eval` splits each cell into two triangles along the diagonal the kink follows;
with k even the mid-lines are grid lines, with nodes at 1/3 and 2/3 so are the term breakpoints.

Universes: np.linspace(0, 1, universe_points) with the breakpoints 1/3 and 2/3 added, so that the sampled
membership functions equal §7's piecewise-linear ones exactly (with 1001 bare points the sampled MS
peaks at 0.999 at 0.333, which moves y*(1/3, 0) to 0.6663 instead of 2/3, and puts kinks between the
table nodes that no table resolution below 1000 points can follow: a 1.3e-3 interpolation error floor).

Scheduling, per channel c in (phi, theta, psi, z): sigma = 1 - min(|e|/E_c, 1) (mode "progress"; mode
"error" feeds min(|e|/E_c, 1) instead), rho = min(|edot|/D_c, 1), mu = 0.5 + 1.5 y* in [0.667, 1.833];
gains k(t) = mu k^GA. The controller smooths mu with :func:`smooth` (tau = 0.02 s, mu(0) = mu_raw(0)); with
``compensate`` it adds the Lyapunov term +kdot_a z1 of §7 using kdot_a = k_a^GA * :func:`smooth_rate`.
"""
from __future__ import annotations

import contextlib
import time
import warnings
from typing import cast

import numpy as np
import skfuzzy as fuzz
from skfuzzy import control as ctrl
from skfuzzy.control.fuzzyvariable import FuzzyVariable
from skfuzzy.control.term import Term, TermAggregate

from mjquad.controllers.schedule import _inputs_many, lut_evaluate, y_to_mu
from mjquad.errors import InputError
from mjquad.vehicle.state import INNER_CHANNELS

#: Linguistic terms, in order, of both inputs and the output.
TERMS = ("S", "MS", "MB", "B")
#: Breakpoints of the membership functions on [0, 1].
BREAKPOINTS = (0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0)
#: Table 2 of the paper, verbatim: TABLE2[row][col] = output term; rows = rho term (x(6)), columns = sigma
#: term (x(5)), both in the order of TERMS.
TABLE2 = (
    ("B", "MB", "MS", "MS"),
    ("MB", "MS", "S", "S"),
    ("MS", "S", "S", "S"),
    ("MS", "S", "S", "S"),
)
SIGMA, RHO, OUTPUT = "sigma", "rho", "y"
#: Channels scheduled, in the order of the E and D options.
SCHEDULED_CHANNELS = INNER_CHANNELS
#: Default lookup-table resolution: cells per third of each axis (even; see the module doc).
LUT_CELLS_PER_THIRD = 64
MODES = ("progress", "error")


# ---------------------------------------------------------------------------------------------------------
# The fuzzy system (the one definition)


def universe(points: int = 1001) -> np.ndarray:
    """np.linspace(0, 1, points) with the breakpoints 1/3 and 2/3 added: (points + 2,) or fewer."""
    if points < 2:
        raise InputError(f"universe_points must be >= 2, got {points}")
    return np.union1d(np.linspace(0.0, 1.0, points), BREAKPOINTS)


def _add_terms(var) -> None:
    """The Ruspini partition of §7: S = max(0, 1-3u), MS, MB triangles, B = max(0, min(1, 3u-2))."""
    a, b, c, d = BREAKPOINTS
    for name, abc in zip(TERMS, ((a, a, b), (a, b, c), (b, c, d), (c, d, d))):
        var[name] = fuzz.trimf(var.universe, list(abc))


def build_control_system(universe_points: int = 1001) -> ctrl.ControlSystem:
    """The Mamdani system of §7 from TABLE2: 16 rules ``rho[row] & sigma[col] -> y[TABLE2[row][col]]``.

    AND (rule strength) = np.fmin, implication = min (skfuzzy clips each output term at its cut),
    aggregation = max (``accumulation_max``), defuzzification = centroid; all set explicitly here.
    """
    u = universe(universe_points)
    sigma, rho = ctrl.Antecedent(u, SIGMA), ctrl.Antecedent(u, RHO)
    y = ctrl.Consequent(u, OUTPUT, defuzzify_method="centroid")
    y.accumulation_method = ctrl.accumulation_max
    for var in (sigma, rho, y):
        _add_terms(var)
    rules = [
        ctrl.Rule(rho[r] & sigma[s], y[TABLE2[i][j]], label=f"rho={r} & sigma={s}", and_func=np.fmin)
        for i, r in enumerate(TERMS) for j, s in enumerate(TERMS)
    ]
    return ctrl.ControlSystem(rules)


def rules_from_system(system: ctrl.ControlSystem) -> tuple[tuple[str, ...], ...]:
    """Read the rule base back from ``system`` into TABLE2's form (rows rho, columns sigma).

    Raises ValueError unless every rule is ``rho[term] & sigma[term] -> y[term]`` and each of the 16 cells
    appears exactly once.
    """
    cells: dict[tuple[str, str], str] = {}
    for rule in system.rules:
        ant = rule.antecedent
        if not (isinstance(ant, TermAggregate) and ant.kind == "and"
                and isinstance(ant.term1, Term) and isinstance(ant.term2, Term)):
            raise ValueError(f"rule {rule.label!r} is not a conjunction of two terms")
        labels = {_variable(t).label: t.label for t in (ant.term1, ant.term2)}
        if set(labels) != {SIGMA, RHO} or len(rule.consequent) != 1:
            raise ValueError(f"rule {rule.label!r} is not rho & sigma -> one output")
        key = (labels[RHO], labels[SIGMA])
        if key in cells:
            raise ValueError(f"two rules for rho={key[0]}, sigma={key[1]}")
        cells[key] = rule.consequent[0].term.label
    if len(cells) != len(TERMS) ** 2:
        raise ValueError(f"expected {len(TERMS) ** 2} rules, found {len(cells)}")
    return tuple(tuple(cells[(r, s)] for s in TERMS) for r in TERMS)


# ---------------------------------------------------------------------------------------------------------
# Compilation: the same system, evaluated on a node grid with skfuzzy's primitives


def _variable(term: Term) -> FuzzyVariable:
    """The variable a term of a control system belongs to (a system cannot be built from a term without
    one). skfuzzy is untyped and sets Term.parent outside Term, so a checker infers it as always None."""
    return cast(FuzzyVariable, term.parent)


def _firing(clause, rule, values: dict[str, np.ndarray]) -> np.ndarray:
    """Firing strength of an antecedent clause, as skfuzzy's Term/TermAggregate compute it."""
    if isinstance(clause, Term):
        var = _variable(clause)
        return fuzz.interp_membership(var.universe, clause.mf, values[var.label])
    first = _firing(clause.term1, rule, values)
    if clause.kind == "and":
        return rule.and_func(first, _firing(clause.term2, rule, values))
    if clause.kind == "or":
        return rule.or_func(first, _firing(clause.term2, rule, values))
    return 1.0 - first


def _centroid_weights(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """w_area, w_moment (len(x),): area = f @ w_area, moment = f @ w_moment, exact for piecewise-linear f."""
    dx = np.diff(x)
    w_area = np.zeros_like(x)
    w_area[:-1] += dx / 2.0
    w_area[1:] += dx / 2.0
    w_moment = np.zeros_like(x)
    w_moment[:-1] += dx * (2.0 * x[:-1] + x[1:]) / 6.0
    w_moment[1:] += dx * (x[:-1] + 2.0 * x[1:]) / 6.0
    return w_area, w_moment


def evaluate_grid(system: ctrl.ControlSystem, sigma: np.ndarray, rho: np.ndarray) -> np.ndarray:
    """y* of ``system`` on the tensor grid rho x sigma: (len(rho), len(sigma)), vectorised.

    sigma, rho: 1-D, in [0, 1]. Agrees with ``ControlSystemSimulation`` to a few 1e-6.
    """
    sigma = np.asarray(sigma, dtype=float).ravel()
    rho = np.asarray(rho, dtype=float).ravel()
    values = {SIGMA: sigma[None, :], RHO: rho[:, None]}
    (out_var,) = tuple(system.consequents)
    cuts: dict[str, np.ndarray] = {}
    for rule in system.rules:
        strength = _firing(rule.antecedent, rule, values)
        for weighted in rule.consequent:
            act = strength * weighted.weight
            label = weighted.term.label
            cuts[label] = act if label not in cuts else out_var.accumulation_method(act, cuts[label])
    shape = (rho.size, sigma.size)
    flat = {k: np.broadcast_to(v, shape).ravel() for k, v in cuts.items()}
    w_area, w_moment = _centroid_weights(out_var.universe)
    y = np.empty(rho.size * sigma.size)
    # each term only on the index range of its support (the rest of min(cut, mf) is 0 and max-neutral)
    spans = {}
    for label in flat:
        nz = np.flatnonzero(out_var[label].mf > 0.0)
        spans[label] = slice(nz[0], nz[-1] + 1) if nz.size else slice(0, 0)
    chunk = max(1, (1 << 21) // out_var.universe.size)
    for lo in range(0, y.size, chunk):
        hi = min(lo + chunk, y.size)
        agg = np.zeros((hi - lo, out_var.universe.size))
        for label, cut in flat.items():
            span = spans[label]
            clipped = np.minimum(cut[lo:hi, None], out_var[label].mf[None, span])
            np.maximum(agg[:, span], clipped, out=agg[:, span])
        with np.errstate(invalid="ignore", divide="ignore"):
            # elementwise sums, not BLAS: the result must not depend on the BLAS thread count
            y[lo:hi] = (agg * w_moment).sum(axis=1) / (agg * w_area).sum(axis=1)
    return y.reshape(shape)


def compile_table(system: ctrl.ControlSystem,
                  cells_per_third: int = LUT_CELLS_PER_THIRD) -> tuple[np.ndarray, np.ndarray]:
    """Node grid (n,) = linspace(0, 1, n), n = 3 k + 1, and table (n, n) = y*[i_rho, j_sigma]."""
    k = int(cells_per_third)
    if k < 2 or k % 2:
        raise InputError(f"cells_per_third must be an even integer >= 2, got {cells_per_third}")
    grid = np.linspace(0.0, 1.0, 3 * k + 1)
    return grid, np.ascontiguousarray(evaluate_grid(system, grid, grid))


@contextlib.contextmanager
def _quiet_skfuzzy():
    """Silence skfuzzy 0.5's DeprecationWarning (it calls np.maximum(a, b, out) positionally)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        yield


def skfuzzy_reference(system: ctrl.ControlSystem, sigma, rho) -> np.ndarray:
    """y* by skfuzzy's own ``ControlSystemSimulation`` (array inputs; about 1 ms a point). Same shape."""
    sigma, rho = np.broadcast_arrays(np.asarray(sigma, dtype=float), np.asarray(rho, dtype=float))
    sim = ctrl.ControlSystemSimulation(system)
    sim.input[SIGMA] = np.array(sigma, dtype=float)
    sim.input[RHO] = np.array(rho, dtype=float)
    with _quiet_skfuzzy():
        sim.compute()
    return np.asarray(sim.output[OUTPUT], dtype=float).reshape(sigma.shape)


# ---------------------------------------------------------------------------------------------------------
# The scheduler


def _positive_vector(name: str, value, size: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (size,) or not np.all(np.isfinite(arr)) or np.any(arr <= 0.0):
        raise InputError(f"{name} must be {size} positive finite numbers {SCHEDULED_CHANNELS}, got {value!r}")
    return arr


class FuzzyGainScheduler:
    """Table 2 gain multipliers for the channels (phi, theta, psi, z). Stateless: the controller keeps mu.

    Args (keyword-only):
        E: (4,) error scales, rad, rad, rad, m.
        D: (4,) rate-error scales, rad/s, rad/s, rad/s, m/s.
        tau: multiplier smoothing time constant, s (used by the controller through :func:`smooth`).
        compensate: whether the controller adds the Lyapunov compensation +kdot_a z1 of §7.
        mode: "progress" (sigma = 1 - min(|e|/E, 1), §7 default) or "error" (min(|e|/E, 1)).
        universe_points, cells_per_third: resolution of the skfuzzy universes and of the table.

    Attributes: ``system`` (the skfuzzy ControlSystem), ``grid`` (n,) nodes on [0, 1] of both axes,
    ``table`` (n, n) y*[i_rho, j_sigma] for :func:`lut_eval` (do not modify), ``E``, ``D`` (4,),
    ``error_mode`` (bool), ``tau``, ``compensate``, ``mode``, ``build_seconds``.
    """

    def __init__(self, *, E=(1.0, 1.0, 1.0, 1.0), D=(2.0, 2.0, 2.0, 1.0), tau: float = 0.02,
                 compensate: bool = False, mode: str = "progress", universe_points: int = 1001,
                 cells_per_third: int = LUT_CELLS_PER_THIRD):
        n = len(SCHEDULED_CHANNELS)
        self.E = _positive_vector("E", E, n)
        self.D = _positive_vector("D", D, n)
        if not (np.isfinite(tau) and tau > 0.0):
            raise InputError(f"tau must be a positive number of seconds, got {tau!r}")
        if mode not in MODES:
            raise InputError(f"mode must be one of {MODES}, got {mode!r}")
        self.tau = float(tau)
        self.compensate = bool(compensate)
        self.mode = mode
        self.error_mode = mode == "error"
        start = time.perf_counter()
        self.system = build_control_system(universe_points)
        self.grid, self.table = compile_table(self.system, cells_per_third)
        self.build_seconds = time.perf_counter() - start

    def evaluate(self, sigma, rho):
        """y* in [1/9, 8/9] for sigma, rho in [0, 1] (clipped); scalars -> float, arrays -> broadcast shape."""
        return lut_evaluate(self.table, sigma, rho)

    def multiplier(self, sigma, rho):
        """mu = 0.5 + 1.5 y*(sigma, rho), in [0.667, 1.833]."""
        return y_to_mu(self.evaluate(sigma, rho))

    def inputs(self, e, edot) -> tuple[np.ndarray, np.ndarray]:
        """(sigma, rho), each (..., 4), from tracking errors e (..., 4) and their rates edot (..., 4).

        e = x_d - x per channel (rad, rad, rad, m), edot = xdot_d - xdot (rad/s, ..., m/s).
        """
        e, edot = np.broadcast_arrays(np.asarray(e, dtype=float), np.asarray(edot, dtype=float))
        if e.ndim == 0 or e.shape[-1] != self.E.size:
            raise InputError(f"e and edot must have a last axis of {self.E.size} {SCHEDULED_CHANNELS}, "
                             f"got shape {e.shape}")
        flat_e = np.ascontiguousarray(e).reshape(-1, self.E.size)
        flat_edot = np.ascontiguousarray(edot).reshape(-1, self.E.size)
        sigma = np.empty_like(flat_e)
        rho = np.empty_like(flat_e)
        _inputs_many(flat_e, flat_edot, self.E, self.D, self.error_mode, sigma, rho)
        return sigma.reshape(e.shape), rho.reshape(e.shape)

    def raw_multipliers(self, e, edot) -> np.ndarray:
        """Unsmoothed mu (..., 4) from e, edot (..., 4)."""
        return self.multiplier(*self.inputs(e, edot))
