"""What figures and videos need to know about a flight beyond its arrays, read from its meta data.

A FlightLog's ``meta`` (or the string keys of a flight.npz) may say it directly (``position_loop``,
``base_gains``); otherwise the scenario's name (``meta["scenario"]``, set by fly.py) gives the registered
scenario's ``position_loop``.
"""
from __future__ import annotations

from collections.abc import Mapping

import numpy as np


def position_loop(meta: Mapping | None) -> bool | None:
    """Whether the flight tracked x and y (True: trajectories and hover; False: the paper's attitude and
    height steps, where phi, theta are commanded and the logged x, y reference is a held constant), or
    None when meta does not say (no "position_loop", no registered "scenario")."""
    meta = meta or {}
    v = meta.get("position_loop")
    if v is not None:
        a = np.asarray(v).reshape(-1)
        if a.size:
            return bool(a.all())          # a batch: True only when every vehicle tracked x, y
    name = meta.get("scenario")
    if isinstance(name, np.ndarray):
        name = name.reshape(-1)[0] if name.size else None
    if not isinstance(name, (str, np.str_)) or not name:
        return None
    from mjquad.errors import InputError
    from mjquad.references import get_scenario
    try:
        return bool(get_scenario(str(name)).position_loop)
    except InputError:                     # a scenario registered in another process: not known here
        return None
