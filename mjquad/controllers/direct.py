"""What the controllers written in plain numpy (LQR, SE(3)) share: the contract's reset and input checks, the
per-vehicle position-loop flag (LQR's kernel computes the attitude a trajectory asks for with
:func:`mjquad.controllers.position.attitude_command`).

    ctrl.reset(n_vehicles=1, dt=0.002, position_loop=True)
    cmd = ctrl.compute(t, X, ref)      # X (N, 12) or (12,), ref (N, 6, 3) or (6, 3) -> Command(wrench (N, 4), ...)
"""
from __future__ import annotations

import numpy as np

from mjquad.errors import InputError
from mjquad.vehicle.params import QuadParams


def check_positive(owner: str, what: str, value, n: int) -> np.ndarray:
    """value as (n,) finite numbers > 0 (one number is broadcast); InputError naming owner and what."""
    try:
        a = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
    except (TypeError, ValueError):
        raise InputError(f"{owner}: {what} must be {n} positive numbers, got {value!r}") from None
    if not np.all(np.isfinite(a)) or np.any(a <= 0) or isinstance(value, (bool, str)):
        raise InputError(f"{owner}: {what} must be {n} finite numbers > 0, got {value!r}")
    return a


class DirectController:
    """Common part of LQR and SE(3): subclasses set ``name`` and implement ``_design(dt)`` (called on every
    reset) and ``_law(X (N, 12), ref (N, 6, 3)) -> Command``.

    params: vehicle.  tilt_max: tilt limit of the attitude a trajectory commands, rad.  min_cos: guard on the
    thrust's vertical share (as erratum E30).
    """

    name = "direct"

    def __init__(self, params: QuadParams, *, tilt_max: float = 0.5, min_cos: float = 0.2):
        if not isinstance(params, QuadParams):
            raise InputError(f"{self.name}: params must be QuadParams, got {type(params).__name__}")
        for what, v, hi in (("tilt_max (rad)", tilt_max, np.pi / 2), ("min_cos", min_cos, 1.0)):
            if not (isinstance(v, (int, float)) and np.isfinite(v) and 0.0 < v <= hi):
                raise InputError(f"{self.name}: {what} must be in (0, {hi:g}], got {v!r}")
        self.params = params
        self.tilt_max, self.min_cos = float(tilt_max), float(min_cos)
        self.reset(1, dt=self.default_period())

    def default_period(self) -> float:
        """The control period the controller is made ready for at construction, s (a flight's ``reset``
        gives it its own): 2 ms; LQR takes its plant's default control period."""
        return 0.002

    def reset(self, n_vehicles: int = 1, *, dt: float | None = None, position_loop=True) -> None:
        """Clear the internal state for N vehicles and control period dt (s; None: :meth:`default_period`);
        position_loop: bool or (N,) bools (True: track x, y of the reference; False: take phi, theta from it,
        the paper's steps)."""
        if dt is None:
            dt = self.default_period()
        if not (isinstance(dt, (int, float, np.floating)) and np.isfinite(dt) and dt > 0):
            raise InputError(f"{self.name}: control period must be > 0 s, got {dt}")
        N = int(n_vehicles)
        if N < 1:
            raise InputError(f"{self.name}: n_vehicles must be >= 1, got {n_vehicles}")
        loop = np.asarray(position_loop, dtype=bool)
        if loop.shape not in ((), (N,)):
            raise InputError(f"{self.name}: position_loop must be one bool or {N} bools, got shape {loop.shape}")
        self.n_vehicles, self.dt = N, float(dt)
        self.position_loop = np.broadcast_to(loop, (N,)).copy()
        self._design(self.dt)

    def _design(self, dt: float) -> None:
        raise NotImplementedError

    def _law(self, X: np.ndarray, ref: np.ndarray):
        raise NotImplementedError

    def compute(self, t: float, X: np.ndarray, ref: np.ndarray):
        """The Command (body wrench (N, 4), attitude_ref (N, 2)) for the state X (N, 12) and the reference
        ref (N, 6, 3) at control time t (s). One vehicle may pass X (12,) and ref (6, 3)."""
        X = np.asarray(X, dtype=float)
        ref = np.asarray(ref, dtype=float)
        N = self.n_vehicles
        if X.shape not in ((12,), (N, 12)) or ref.shape not in ((6, 3), (N, 6, 3)) or X.reshape(-1, 12).shape[0] != N:
            raise InputError(f"{self.name}: X must have shape (N, 12) and ref (N, 6, 3) with N = {N} (the "
                             f"reset's), got {X.shape} and {ref.shape}")
        return self._law(X.reshape(N, 12), ref if ref.ndim == 3 else np.broadcast_to(ref, (N, 6, 3)))
