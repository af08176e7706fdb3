"""Controller contract and the common machinery of the back-stepping and IOFL controllers.

    ctrl.reset(n_vehicles=1, dt=0.002, position_loop=True)
    U = ctrl.compute(t, X, ref)        # X (12,) or (N, 12); ref (6, 3) or (N, 6, 3) -> U (4,) or (N, 4)
    ctrl.last                          # (N, OUT_SIZE) outputs of the last step (see controllers.kernel)

``compute`` also mixes: the rotor speeds, the applied U and the saturation flag of the last step are in
``ctrl.last`` (columns OUT_OMEGA, OUT_UA, OUT_SAT), and Omega_r for the next step is kept inside (E29).
"""
from __future__ import annotations

import numpy as np

from mjquad.controllers import kernel as K
from mjquad.controllers.gains import DEFAULT_POSITION, check_gains
from mjquad.controllers.position import command_filter
from mjquad.errors import InputError
from mjquad.vehicle.mixer import Mixer
from mjquad.vehicle.params import SPIN_SIGNS, QuadParams

_NO_TABLE = np.zeros((2, 2))


class Controller:
    """Common part of the controllers. Subclasses set ``name`` and ``form`` (0: back-stepping, 1: IOFL).

    params: vehicle.  gains: (8,) or (N, 8) inner gains in the subclass's form.  position_gains: (4,) or
    (N, 4) outer x/y gains in the same form.  scheduler: a FuzzyGainScheduler (or None) scaling each
    channel's pair by its multiplier.  tilt_max: attitude command limit of the outer loop, rad.
    filter_omega (rad/s), filter_zeta: the outer loop's command filter (None: no filter, derivatives 0).
    min_cos: guard on cos(phi) cos(theta) in U1 (erratum E30).  priority: mixer priority mode.
    """

    name = "controller"
    form = 0

    def __init__(self, params: QuadParams, gains, *, position_gains=None, scheduler=None,
                 tilt_max: float = 0.5, filter_omega: float | None = 30.0, filter_zeta: float = 1.0,
                 min_cos: float = 0.2, priority: bool = False):
        self.params = params
        self.gains = check_gains(gains, 8, f"{self.name} gains")
        self.position_gains = check_gains(self._position_default() if position_gains is None else position_gains,
                                          4, f"{self.name} position gains")
        self.scheduler = scheduler
        for what, value, lo, hi in (("tilt_max (rad)", tilt_max, 0.0, np.pi / 2), ("min_cos", min_cos, 0.0, 1.0),
                                    ("filter_zeta", filter_zeta, 0.0, np.inf),
                                    ("filter_omega (rad/s)", 1.0 if filter_omega is None else filter_omega,
                                     0.0, np.inf)):
            if not (np.isfinite(value) and lo < value <= hi):
                raise InputError(f"{self.name}: {what} must be in ({lo:g}, {hi:g}], got {value}")
        self.tilt_max = float(tilt_max)
        self.filter_omega = filter_omega
        self.filter_zeta = float(filter_zeta)
        self.mixer = Mixer(params, priority=priority)
        p = params
        self._pv = np.array([p.mass, p.g, p.a1, p.a2, p.a3, p.a4, p.a5, p.b1, p.b2, p.b3, *SPIN_SIGNS])
        self._wlim = np.array([self.mixer.w_lo, self.mixer.w_hi])
        self._min_cos = float(min_cos)
        rows = [a.shape[0] for a in (self.gains, self.position_gains) if a.ndim == 2]
        self.reset(rows[0] if rows else 1)

    def _position_default(self):
        return DEFAULT_POSITION

    def reset(self, n_vehicles: int = 1, *, dt: float = 0.002, position_loop=True) -> None:
        """Clear the internal state for a batch of n_vehicles, control period dt (s).

        position_loop: bool or (N,) bools; True flies the outer x/y loop (trajectory scenarios), False
        takes phi and theta from the reference (the paper's attitude steps).
        """
        # validate everything before changing anything
        if not np.isfinite(dt) or dt <= 0:
            raise InputError(f"control period must be > 0 s, got {dt}")
        N = int(n_vehicles)
        if N < 1:
            raise InputError(f"{self.name}: n_vehicles must be >= 1, got {n_vehicles}")
        for what, a in (("gains", self.gains), ("position gains", self.position_gains)):
            if a.ndim == 2 and a.shape[0] != N:
                raise InputError(f"{self.name}: {a.shape[0]} rows of {what} for {N} vehicles")
        loop = np.asarray(position_loop, dtype=float)
        if loop.shape not in ((), (N,)):
            raise InputError(f"{self.name}: position_loop must be one bool or {N} bools, got shape {loop.shape}")
        self.n_vehicles, self.dt = N, float(dt)
        g = np.empty((N, 12))
        g[:, :8] = self.gains
        g[:, 8:] = self.position_gains
        self._gains = g
        sch = self.scheduler
        if self.filter_omega is None:   # no filter: the command is used as is, derivatives zero
            Phi, Gam, wf = np.zeros((2, 2)), np.array([1.0, 0.0]), 0.0
        else:
            Phi, Gam = command_filter(float(self.filter_omega), self.filter_zeta, self.dt)
            wf = float(self.filter_omega)
        self._Phi, self._Gam = Phi, Gam
        self._cfg = np.array([
            float(self.form), self.tilt_max, 1.0 if sch is not None else 0.0,
            1.0 if (sch is not None and sch.compensate) else 0.0,
            1.0 if (sch is not None and sch.mode == "error") else 0.0,
            sch.tau if sch is not None else 1.0, self.dt, 1.0 if self.mixer.priority else 0.0, self._min_cos,
            wf, self.filter_zeta])
        self._table = np.ascontiguousarray(sch.table) if sch is not None else _NO_TABLE
        self._sched = (np.concatenate([np.asarray(sch.E, float), np.asarray(sch.D, float)])
                       if sch is not None else np.ones(8))
        self._cs = np.zeros((N, K.CS_SIZE))
        self._cs[:, K.CS_MU:K.CS_MU + 4] = 1.0
        self._cs[:, K.CS_POSLOOP] = np.broadcast_to(loop, (N,))
        self._buf = np.zeros((N, K.OUT_SIZE))
        self.last = self._buf

    def step(self, X: np.ndarray, ref: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Fast path: X (N, 12), ref (N, 6, 3) -> outputs (N, OUT_SIZE) written into ``out`` (default: a
        buffer of the controller), also kept as ``self.last``."""
        if out is None:
            out = self._buf
        K.control_step(X, ref, self._gains, self._pv, self.mixer.inverse, self.mixer.matrix, self._wlim,
                       self._cfg, self._Phi, self._Gam, self._table, self._sched, self._cs, out)
        self.last = out
        return out

    def compute(self, t: float, X: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """U = [U1 (N), U2 (N), U3 (N), U4 (N m)] for state X and reference ref at time t (s)."""
        X = np.asarray(X, dtype=float)
        ref = np.asarray(ref, dtype=float)
        single = X.ndim == 1
        if X.shape not in ((12,), (self.n_vehicles, 12)) or ref.shape not in ((6, 3), (self.n_vehicles, 6, 3)):
            raise InputError(f"{self.name}: X must have shape (12,) or (N, 12) and ref (6, 3) or (N, 6, 3), "
                             f"got {X.shape} and {ref.shape}")
        X2 = X.reshape(-1, 12)
        ref2 = np.broadcast_to(ref, (X2.shape[0], 6, 3))
        if X2.shape[0] != self.n_vehicles:
            raise InputError(f"{self.name}: state for {X2.shape[0]} vehicles, controller reset for "
                             f"{self.n_vehicles}")
        out = self.step(X2, ref2)
        U = out[:, K.OUT_U:K.OUT_U + 4].copy()
        return U[0] if single else U

    @property
    def omega_r(self) -> np.ndarray:
        """Omega_r (rad/s) from the last step, used by the next one."""
        return self._cs[:, K.CS_OMEGA_R]
