"""The law's floor: C-side stepping with a hook that runs only a built-in controller's compiled control step.

What a C-side closed loop with that controller cannot go below: the physics (``mj_step(m, d, nstep)``) plus
the controller's own compiled step (:func:`mjquad.controllers.kernel.control_step`: the law with the outer
loop and its command filter, the fuzzy schedule, the mixer, Omega_r) once every control period, inside
MuJoCo's step where the C-side loop runs it (MuJoCo's stepping between two calls leaves the caches cold, so
the same call costs more there than in a tight loop). The hook writes nothing MuJoCo reads: the vehicle is
not controlled, the numbers are not used; reading the state, the failure rules, the log, the motor-lag
commands and the rotor hinges are the loop's and are not in it.
"""
from __future__ import annotations

import numpy as np
from numba.np.numpy_support import carray

from mjquad.controllers import kernel as K
from mjquad.sim import cloop
from mjquad.sim.cloop_kernel import A_BASE, ACTIVE, DATA, _as_int, _as_ptr, _f1, _f2, _f3

SUB, NSUB, PRIORITY = 2, 3, 4
_ARRAYS = ("X", "ref", "gains", "pv", "Ainv", "A", "wlim", "cfg", "Phi", "Gam", "table", "sched", "cs", "out")
SIZE = A_BASE + 4 * len(_ARRAYS)


def _law_body(dptr, ctx):
    """One physics step: the control step at the first of every NSUB (False: the hinge speeds are MuJoCo's)."""
    ci = carray(_as_ptr(ctx), (SIZE,), np.int64)
    if ci[ACTIVE] == 0 or _as_int(dptr) != ci[DATA]:
        return False
    sub = ci[SUB]
    ci[SUB] = sub + 1 if sub + 1 < ci[NSUB] else 0
    if sub == 0:
        K.control_step(_f2(ci, 0), _f3(ci, 1), _f2(ci, 2), _f1(ci, 3), _f2(ci, 4), _f2(ci, 5), _f1(ci, 6),
                       ci[PRIORITY] != 0, _f1(ci, 7), _f2(ci, 8), _f1(ci, 9), _f2(ci, 10), _f1(ci, 11), _f2(ci, 12),
                       _f2(ci, 13))
    return False


class LawFloor:
    """``with floor.installed() as ok:`` (ok False: another C-side loop holds MuJoCo's passive callback), then
    ``mujoco.mj_step(m, data, n)`` runs the controller's control step every ``n_sub`` physics steps on the
    state X0 (12,) and the reference ref0 (6, 3) (one vehicle; its controller state advances). The hook acts on
    ``data`` only; dt: the control period (s). Raises RuntimeError when the hook cannot be built."""

    def __init__(self, controller, mixer, data, X0: np.ndarray, ref0: np.ndarray, n_sub: int, dt: float):
        hook = cloop.hook_for(_law_body, SIZE)
        if isinstance(hook, str):
            raise RuntimeError(hook)
        self.hook, self.data, self.n_sub = hook, data, int(n_sub)
        controller.reset(1, dt=dt)         # dt: the control period, s
        gains, pv, Ainv, A, wlim, priority, cfg, Phi, Gam, table, sched, cs = controller._kernel_args(mixer)
        self.priority = bool(priority)
        c = np.ascontiguousarray
        self.arrays = dict(X=c(np.reshape(X0, (1, 12)), dtype=float), ref=c(np.reshape(ref0, (1, 6, 3)), dtype=float),
                           gains=gains, pv=pv, Ainv=Ainv, A=A, wlim=wlim, cfg=cfg, Phi=Phi, Gam=Gam, table=table,
                           sched=sched, cs=cs, out=np.zeros((1, K.OUT_SIZE)))

    def _fill(self) -> None:
        ci = self.hook.ci
        ci[:] = 0
        for s, name in enumerate(_ARRAYS):
            cloop.set_array(ci, s, self.arrays[name], name)
        ci[DATA], ci[NSUB], ci[PRIORITY] = self.data._address, self.n_sub, self.priority
        ci[ACTIVE] = 1

    def installed(self):
        return cloop.holding(self.hook, self._fill)

    def time(self, m, n: int) -> float:
        """Wall time (s) of ``mj_step(m, data, n)`` from ``data``'s first keyframe (or defaults) with the hook."""
        import time

        import mujoco

        from mjquad.bench.timing import reset_data
        with self.installed() as ok:
            if not ok:
                raise RuntimeError("another C-side loop of this process holds MuJoCo's passive callback")
            reset_data(m, self.data)
            t0 = time.perf_counter()
            mujoco.mj_step(m, self.data, n)
            return time.perf_counter() - t0
