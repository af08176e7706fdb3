"""The tuners of fly.py's --tuner: where the built-in controllers' gains come from (a registry).

    tuning = tuned_gains("fuzzy")           # Tuning(k, position, c, source, gains_file, scheduler)
    register_tuner("mine", my_tuner)        # my_tuner(gains_file or None) -> Tuning
"""
from __future__ import annotations

import dataclasses

import numpy as np

from mjquad.errors import InputError
from mjquad.factory import GA_GAINS
from mjquad.registry import Registry


@dataclasses.dataclass(frozen=True)
class Tuning:
    """What a tuner gives a built-in controller: base gains k (8,) in back-stepping form, position gains (4,)
    or None (the defaults), IOFL gains c (8,) or None (map k), a description of the source, the gains file
    (None: none was read), a gain scheduler or None, and integral gains (6,) 1/s for integral back-stepping
    or None (its defaults)."""

    k: np.ndarray
    position: np.ndarray | None = None
    c: np.ndarray | None = None
    source: str = ""
    gains_file: str | None = None
    scheduler: object = None
    integral: np.ndarray | None = None


def _from_file(path: str) -> Tuning:
    from mjquad.controllers.gains import load_gains_file
    g = load_gains_file(path)
    return Tuning(g["k"], g["position"], g["c"], path, path, integral=g["integral"])


def _fixed(gains_file: str | None = None) -> Tuning:
    """The hand-tuned defaults (or the gains file)."""
    from mjquad.controllers.gains import DEFAULT_BACKSTEPPING
    if gains_file is not None:
        return _from_file(gains_file)
    return Tuning(np.array(DEFAULT_BACKSTEPPING), source="hand-tuned defaults")


def _ga(gains_file: str | None = None) -> Tuning:
    """The shipped GA gains assets/gains/ga.json (or the gains file)."""
    if gains_file is None and not GA_GAINS.is_file():
        raise InputError(f"the GA gains {GA_GAINS} are missing; run python scripts/tune.py --method ga --out "
                         "assets/gains/ga.json, or pass --gains FILE")
    return _from_file(str(GA_GAINS) if gains_file is None else gains_file)


def _fuzzy(gains_file: str | None = None) -> Tuning:
    """The GA gains (or the gains file) scheduled by the Table 2 fuzzy system (§7)."""
    from mjquad.tuning.fuzzy import FuzzyGainScheduler
    return dataclasses.replace(_ga(gains_file), scheduler=FuzzyGainScheduler())


#: Registry of fly.py's --tuner values: name -> f(gains_file or None) -> Tuning.
TUNERS: Registry = Registry("tuner", {"fixed": _fixed, "ga": _ga, "fuzzy": _fuzzy})
register_tuner = TUNERS.register


def tuned_gains(tuner: str, gains_file: str | None = None) -> Tuning:
    """The Tuning of a registered tuner (fixed, ga, fuzzy, or one you registered); a gains file overrides
    its base gains."""
    entry = TUNERS.get(tuner)
    result = entry(gains_file)
    if not isinstance(result, Tuning):
        raise InputError(f"tuner {tuner!r} returned {type(result).__name__}, not an mjquad.tuning.tuners.Tuning")
    return result
