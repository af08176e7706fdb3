"""FlightLog: the arrays of one flight or of a batch (one type; a leading vehicle dimension N for a batch)."""
from __future__ import annotations

import dataclasses

import numpy as np

from mjquad.vehicle import state as S

STATUS_OK, STATUS_DIVERGED, STATUS_CRASHED = "ok", "diverged", "crashed"


@dataclasses.dataclass
class FlightLog:
    """Arrays of one flight (or of a batch: a leading vehicle dimension N on every per-vehicle array).

    time (T,) s; state (.., T, 12) paper state; reference (.., T, 6, 3) [phi, theta, psi, z, x, y] x [value,
    d1, d2] as used by the inner loop (phi, theta from the outer loop when it is on); wrench_cmd, wrench_applied
    (.., T, 4) body wrench [T (N), tau_x, tau_y, tau_z (N m)] commanded and produced after saturation; omegas (.., T, 4) commanded rotor speeds rad/s; omegas_actual (.., T, 4)
    plant rotor speeds rad/s; saturated (.., T) bool; gains (.., T, G) gains used per control step
    (G = 8 for the built-ins; NaN when the controller reports none); lyapunov (.., T, 4) V_i = (z_{2i-1}^2 +
    z_{2i}^2)/2 of phi, theta, psi, z (NaN when the controller reports none). The phi, theta rows of
    reference are the controller's attitude_ref when the position loop flies (NaN if it reports none).
    status "ok" | "diverged" | "crashed" (per vehicle in a batch), reason with the time, t_fail (s, NaN if
    none). Row k is the state at t_k = k dt_control and the control computed from it.

    A flight that senses (``simulate(..., sensing=...)``, :mod:`mjquad.sim.sensing`) also has estimate (.., T,
    12) the state the controller was given, estimate_var (.., T, 12) the diagonal of the estimator's error
    covariance and estimate_nees (.., T) its normalised estimation error squared over the 9 angles, positions
    and velocities (NaN where the estimator has no covariance), and measurements: sensor name -> (time (S,)
    s when taken, value (.., S, dim)) at the sensors' own rates. They are None for a flight that does not.
    """

    time: np.ndarray
    state: np.ndarray
    reference: np.ndarray
    wrench_cmd: np.ndarray
    wrench_applied: np.ndarray
    omegas: np.ndarray
    omegas_actual: np.ndarray
    saturated: np.ndarray
    gains: np.ndarray
    lyapunov: np.ndarray
    status: str | list
    reason: str | list
    t_fail: float | np.ndarray
    dt_control: float
    dt_physics: float
    wall_time_s: float = 0.0
    meta: dict = dataclasses.field(default_factory=dict)
    estimate: np.ndarray | None = None
    estimate_var: np.ndarray | None = None
    estimate_nees: np.ndarray | None = None
    measurements: dict | None = None

    ARRAYS = ("state", "reference", "wrench_cmd", "wrench_applied", "omegas", "omegas_actual", "saturated", "gains",
              "lyapunov")
    #: The per-row arrays of a flight that senses.
    SENSING = ("estimate", "estimate_var", "estimate_nees")

    @property
    def ok(self) -> bool:
        s = self.status
        return s == STATUS_OK if isinstance(s, str) else all(x == STATUS_OK for x in s)

    @property
    def duration(self) -> float:
        return float(self.time[-1]) if len(self.time) else 0.0

    @property
    def errors(self) -> np.ndarray:
        """Tracking errors reference - actual of the six channels (.., T, 6), yaw wrapped."""
        e = self.reference[..., 0] - self.state[..., S.CHANNEL_INDEX]
        e[..., 2] = S.wrap_angle(e[..., 2])
        return e

    def vehicle(self, i: int) -> FlightLog:
        """The log of vehicle i of a batch, cut at its failure."""
        n = self.meta["n_valid"][i]
        arrays = {k: getattr(self, k)[i, :n] for k in self.ARRAYS}
        if self.estimate is not None:
            arrays.update({k: getattr(self, k)[i, :n] for k in self.SENSING})
        if self.measurements is not None:
            end = self.time[n - 1] if n else -np.inf
            arrays["measurements"] = {name: (tm[tm <= end + 1e-12], v[i, tm <= end + 1e-12])
                                      for name, (tm, v) in self.measurements.items()}
        meta = {k: v for k, v in self.meta.items() if k != "n_valid"}
        return dataclasses.replace(self, time=self.time[:n], status=self.status[i], reason=self.reason[i],
                                   t_fail=float(np.asarray(self.t_fail)[i]), meta=meta, **arrays)

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The arrays for np.savez (flight.npz)."""
        d = {k: getattr(self, k) for k in ("time",) + self.ARRAYS}
        d.update(dt_control=np.float64(self.dt_control), dt_physics=np.float64(self.dt_physics),
                 status=np.array(self.status), reason=np.array(self.reason), t_fail=np.array(self.t_fail))
        if self.estimate is not None:      # a flight that sensed: the estimate and the measurements
            d.update({k: getattr(self, k) for k in self.SENSING})
        for name, (tm, v) in (self.measurements or {}).items():
            d[f"measurement_{name}_time"], d[f"measurement_{name}"] = tm, v
        for k in ("label", "controller", "tuner", "scenario"):   # strings that name the flight (videos)
            if isinstance(self.meta.get(k), str):
                d[k] = np.array(self.meta[k])
        return d
