"""Many runs' hold linearisations at once: the central differences of :meth:`HoldLinearisation.matrix` for M
(gains, hold) pairs as one ``mujoco.batch.Batch`` of M x 2n one-vehicle simulations, one control period each.

Each simulation is one probe vehicle of one pair, in the state ``MujocoPlant.reset(X, omegas)`` leaves one
vehicle of the linearisation's composed plant in (the free joint's pose and velocity, the motor commands
and their lagged state, the rotor hinges spun to them); the controller computes every probe's command in one
call (its law is row by row), the mixer mixes them, and the batch holds them for the control period as
``MujocoPlant.step`` holds them (the hinges set to the lagged speeds before each physics step). The vehicles
do not interact, so each matrix is, bit for bit, the one :meth:`HoldLinearisation.matrix` returns
(tests/test_cost.py). Used for the models without actuator delay buffers and without a control delay (the
nominal GA's tails); the others take :meth:`HoldLinearisation.matrix` one pair at a time.
"""
from __future__ import annotations

import mujoco
import mujoco.batch
import numpy as np

from mjquad.plant.batch import batch_model, initial_rows
from mjquad.plant.mujoco import _prepare
from mjquad.vehicle import state as S


def batchable(lin) -> str | None:
    """Why the linearisation ``lin`` cannot take the batch (None: it can)."""
    if lin.delay or lin.n_hist:
        return "a control delay or actuator delay buffers"
    from mjquad.plant import MujocoPlant
    plant = getattr(lin, "plant", None)
    if not isinstance(plant, MujocoPlant) or type(plant) is not MujocoPlant or plant.params.wrench or plant._shifted:
        return "not a rotor MujocoPlant with its centre of mass at the body origin"
    return None


class BatchHolds:
    """The matrices of many holds of one HoldLinearisation ``lin`` (see the module doc); threads: the batch's.
    hold: the state indices of the map (mjquad.tuning.cost's _HOLD), eps: its relative step, controller:
    controller(params, gains (N, 8)), the cost's controller."""

    def __init__(self, lin, *, hold: np.ndarray, eps: float, controller, threads: int | None = None):
        from mjquad.plant import MujocoPlant
        self.lin, self.threads = lin, threads
        self.hold, self.eps, self.controller = hold, eps, controller
        p = lin.plant
        self.one = MujocoPlant(p.model_path, ideal=p.ideal, gyro=p.gyro)
        self.one.model.opt.integrator = p.model.opt.integrator
        model = batch_model(self.one)
        if isinstance(model, str):
            raise RuntimeError(model)
        self.model = model
        self._batch = None
        self._template = None
        self._s0: dict[bytes, np.ndarray] = {}    # a hold's (X[hold], its trim command) (n,), by the hold's bytes

    def _rows(self, M: int):
        """A batch of at least M pairs' simulations (built again only to grow)."""
        N = M * 2 * self.lin.n
        if self._batch is None or self._batch.nsim < N:
            self._template = None
            import os
            nthread = len(os.sched_getaffinity(0)) if self.threads is None else self.threads
            self._batch = mujoco.batch.Batch(self.model, N, nthread=nthread)
        return self._batch

    def _point(self, X: np.ndarray) -> np.ndarray:
        """(X[hold], the trim command) (n,) of the hold X (12,): computed once per hold (a tuning cost's
        runs end at the same few holds every call)."""
        key = np.asarray(X, dtype=float).tobytes()
        s0 = self._s0.get(key)
        if s0 is None:
            s0 = self._s0[key] = np.concatenate([X[self.hold], self.lin.params.to_commands(self.lin.trim(X))])
        return s0

    def matrices(self, ks: np.ndarray, X_holds: list) -> np.ndarray:
        """A (M, n, n) of the M pairs (ks[j] (8,), X_holds[j] (12,)): A[j] is HoldLinearisation.matrix of pair j."""
        _HOLD, _EPS, _controller = self.hold, self.eps, self.controller
        lin, one = self.lin, self.one
        n, h0, M = lin.n, len(_HOLD), len(ks)
        w = lin.params.to_commands
        s0s = np.array([self._point(X) for X in X_holds])                                      # (M, n)
        hs = _EPS * np.maximum(1.0, np.abs(s0s))
        D = np.concatenate([np.einsum("mi,ij->mij", hs, np.eye(n)), -np.einsum("mi,ij->mij", hs, np.eye(n))],
                           axis=1)                                                               # (M, 2n, n)
        X = np.repeat(np.array(X_holds)[:, None, :], 2 * n, axis=1)
        X[:, :, _HOLD] = s0s[:, None, :h0] + D[:, :, :h0]
        cmd = s0s[:, None, h0:h0 + 4] + D[:, :, h0:h0 + 4]
        X, cmd = X.reshape(-1, 12), cmd.reshape(-1, 4)
        N = len(X)
        b = self._rows(M)
        if self._template is None:      # the reset's other fields (one row, written to every simulation)
            initial_rows(b, one, np.asarray(X_holds[:1], dtype=float))
            self._template = b.state[0].copy()
        b.state[:N] = self._template
        qpos, qvel, ctrl = b.bind("qpos")[:N], b.bind("qvel")[:N], b.bind("ctrl")[:N]
        act = b.bind("act")[:N] if one._lagged else ctrl
        ids = None if N == b.nsim else np.arange(N, dtype=np.int32)
        q, v = S.to_mujoco(X)
        qpos[:, :7], qvel[:, :6] = q, v
        wc = lin.params.commands(lin.params.channel(cmd))
        ctrl[:], act[:] = wc, wc
        s0 = one._spin_offset
        spin = qvel[:, s0:s0 + 4] if one.rotor_bodies else np.zeros((N, 4))
        signs, w_max, gyro = one._signs, one._w_max, one.gyro
        _prepare(None, ctrl, act, spin, signs, w_max, False, gyro)
        if one.rotor_bodies:
            qvel[:, s0:s0 + 4] = spin
        ref = np.zeros((N, 6, 3))
        ref[:, :, 0] = np.repeat(np.array([Xh[S.CHANNEL_INDEX] for Xh in X_holds]), 2 * n, axis=0)
        gains = np.repeat(np.asarray(ks, dtype=float), 2 * n, axis=0)
        ctrl_law = _controller(lin.params, gains)
        ctrl_law.reset(N, dt=lin.dt, position_loop=False)
        Xn = np.empty((N, 12))
        S._from_mujoco(qpos[:, :7], qvel[:, :6], Xn)
        wrench = ctrl_law.compute(0.0, Xn, ref).wrench
        assert wrench is not None
        u = lin.mixer.rotor_speeds(wrench)
        ideal = one.ideal
        for step in range(lin.n_sub):
            _prepare(u if step == 0 else None, ctrl, act, spin, signs, w_max, ideal and step == 0, gyro)
            if one.rotor_bodies:
                qvel[:, s0:s0 + 4] = spin
            b.step(ids=ids, nstep=lin.n_sub if ideal else 1)
            if ideal:
                if one._lagged:
                    act[:] = ctrl
                break
        S._from_mujoco(qpos[:, :7], qvel[:, :6], Xn)
        W = lin.params.channel(act)
        s1 = np.concatenate([Xn[:, _HOLD], w(W)], axis=1).reshape(M, 2 * n, -1)
        return ((s1[:, :n] - s1[:, n:]) / (2.0 * hs[:, :, None])).transpose(0, 2, 1)
