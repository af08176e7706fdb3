"""What every benchmark section shares: the best of a few timed repeats, and a bare mj_step loop's start."""
from __future__ import annotations

import time

import numpy as np


def _best(fn, repeats: int, clock=time.perf_counter) -> float:
    """The least of ``repeats`` timings of fn() in seconds of ``clock`` (the wall clock unless told)."""
    best = np.inf
    for _ in range(repeats):
        t0 = clock()
        fn()
        best = min(best, clock() - t0)
    return best


def reset_data(m, d) -> None:
    """Reset d to the model's first keyframe, or to its defaults when it has none (a bare mj_step loop's
    start: nothing collides, so the cost per step does not depend on where the vehicle is)."""
    import mujoco
    if m.nkey:
        mujoco.mj_resetDataKeyframe(m, d, 0)
    else:
        mujoco.mj_resetData(m, d)


def paired(fa, fb, pairs: int) -> tuple[np.ndarray, np.ndarray]:
    """(a, b), each (pairs,) seconds: ``fa()`` and ``fb()`` (each returns the seconds it measured) called
    alternately ``pairs`` times, so that a ratio a[i] / b[i] compares two timings taken within seconds of each
    other (this machine's speed drifts by tens of per cent over a minute)."""
    a, b = np.empty(pairs), np.empty(pairs)
    for i in range(pairs):
        a[i], b[i] = fa(), fb()
    return a, b


def ratio_figures(name: str, ratios: np.ndarray) -> dict:
    """``name``: the median of the paired ratios; ``name_range``: [min, max] of them."""
    return {name: float(np.median(ratios)), f"{name}_range": [float(ratios.min()), float(ratios.max())]}
