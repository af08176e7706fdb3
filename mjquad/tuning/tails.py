"""Many runs' tails at once: :meth:`mjquad.tuning.cost.HoldLinearisation.tail` of M runs on stacked arrays.

The one-at-a-time ``tail`` stays the reference (and the robust cost's path); this module is the GA cost's fast
path and gives the same numbers bit for bit (tests/test_tails.py): numpy's stacked ``eigvals`` and ``matmul`` call
the same LAPACK ``geev`` and BLAS ``gemm`` per matrix that a single matrix gets, every other operation is
elementwise, and Smith's doubling (:func:`gramians`) stops each run at the iteration where its own power of A
vanished, the runs still doubling going on without it (so no run is iterated past its own stop).
"""
from __future__ import annotations

import numpy as np

from mjquad.vehicle import state as S


def gramians(A: np.ndarray, S0: np.ndarray, max_doublings: int = 64) -> np.ndarray:
    """G (M, n, n): :func:`mjquad.tuning.cost._gramian` of each pair A (M, n, n), S0 (M, n, n), bit for bit
    (G_m = sum_{j >= 0} A_m^j S0_m A_m'^j for spectral radii < 1, by doubling; run m stops once
    max |A_m^(2^i)| <= 1e-18, or is NaN, or after max_doublings)."""
    G = np.array(S0, dtype=float, order="C")
    Ak = np.array(A, dtype=float, order="C")
    live = np.arange(len(G))
    for _ in range(max_doublings):
        if not len(live):
            break
        a, g = Ak[live], G[live]
        G[live] = g + a @ g @ a.transpose(0, 2, 1)
        a = a @ a
        Ak[live] = a
        live = live[np.abs(a).max(axis=(1, 2)) > 1e-18]
    return G


class StackedTails:
    """The tails of many runs of one :class:`~mjquad.tuning.cost.HoldLinearisation` ``lin`` about the holds
    ``X_holds`` (H of (12,)): the holds' trim commands computed once (a tuning cost flies the same H runs every
    call).  hold: the state indices of the linearised map (mjquad.tuning.cost's _HOLD, (8,));  channels: the
    cost's channels within them (its _HOLD_CHANNELS, 4 of them)."""

    def __init__(self, lin, X_holds: list[np.ndarray], *, hold: np.ndarray, channels: tuple[int, ...]):
        self.lin, self.hold, self.channels = lin, np.asarray(hold), list(channels)
        self.X_hold = np.array([np.asarray(X, dtype=float)[self.hold] for X in X_holds])      # (H, 8)
        w = lin.params.to_commands
        self.trim = np.array([w(lin.trim(np.asarray(X, dtype=float))) for X in X_holds])      # (H, 4)

    def __call__(self, hold: np.ndarray, X_end: np.ndarray, w_end: np.ndarray, A: np.ndarray,
                 history_end: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(tail (M, 4) ISE after the last sample per channel, growth (M,) 1/s) of M runs, each
        ``lin.tail(k, X_holds[hold[m]], X_end[m], w_end[m], history_end[m], A=A[m])``.

        hold (M,) int: each run's hold;  X_end (M, 12) the states at T;  w_end (M, 4) rad/s the rotor speeds at T;
        A (M, n, n) the holds' matrices (:meth:`HoldLinearisation.matrix` of each run's gains and hold);
        history_end (M, 4, n_hist) the actuator delay buffers at T (needed when the model has them).
        An unstable hold (spectral radius >= 1) has a NaN tail and growth >= 0.
        """
        lin = self.lin
        hold = np.asarray(hold, dtype=int)
        M = len(hold)
        if lin.n_hist and history_end is None:
            raise ValueError("the model's actuators have a delay: the tail needs their delay buffers at the end")
        rho = np.abs(np.linalg.eigvals(A)).max(axis=-1) if M else np.empty(0)
        with np.errstate(divide="ignore"):
            growth = np.where(rho > 0, np.log(rho) / lin.dt, -np.inf)
        stable = rho < 1.0
        growth[~stable] = np.maximum(growth[~stable], 0.0)
        tail = np.full((M, 4), np.nan)
        s = np.flatnonzero(stable)
        if not len(s):
            return tail, growth
        trim = self.trim[hold[s]]
        parts = [X_end[s][:, self.hold] - self.X_hold[hold[s]], lin.params.to_commands(w_end[s]) - trim]
        if lin.n_hist:
            assert history_end is not None
            parts.append((np.asarray(history_end, dtype=float)[s] - trim[:, :, None]).reshape(len(s), -1))
        ds = np.concatenate(parts, axis=1)                                                  # (S, n)
        ds[:, 4] = S.wrap_angle(ds[:, 4])
        G = gramians(A[s], ds[:, :, None] * ds[:, None, :])
        idx = self.channels
        tail[s] = (G[:, idx, idx] - 0.5 * ds[:, idx] ** 2) * lin.dt
        return tail, growth
