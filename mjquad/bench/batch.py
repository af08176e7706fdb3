"""What many vehicles cost on MuJoCo's batch engine: simulate_many's closed loop (back-stepping on a helix, the
control step inside the batch's step) against a bare ``Batch.step`` of the same model and N, as ratios within
one run.

Every ratio is the median over ``pairs`` rounds of two timings taken one right after the other (its
``_range``: their [min, max]): this machine's speed drifts by tens of per cent over a minute, so two blocks
of best-of-n timed minutes apart can differ by more than the quantity measured.

- ``scaling_ratio``: the closed loop's cost per vehicle-step at the largest N over the smallest (same threads;
  1 is linear in N);
- ``thread_efficiency``: the closed loop's speed-up from 1 thread to all the process may use, over that number;
- ``floor_ratio``: the closed loop's cost per vehicle-step over the bare batch's (same N and threads; the
  flight's own wall time, ``log.wall_time_s``, without the batch's set-up and the logs' assembly), and
  ``call_floor_ratio`` with them (the whole simulate_many call);
- ``bare_scaling_ratio``, ``bare_thread_efficiency``: the same two figures of the bare ``Batch.step`` alone,
  MuJoCo's engine on this machine with nothing of mjquad's in its step (what the closed loop's can be read
  against);
- ``vehicle_steps_per_s_per_core``: physics steps of one vehicle per second of wall time per thread, closed
  loop and bare, at the floor's N (the best round); ``us_per_vehicle_step_<N>``: the closed loop's wall per
  vehicle-step, us (the best round).
"""
from __future__ import annotations

import os
import time


def batch_bench(*, sizes: tuple = (16, 256, 4096), floor_n: int = 256, duration: float = 2.0,
                pairs: int = 5, model=None) -> dict:
    """The figures of the module doc; ``sizes`` (N) for the scaling ratio (the smallest and the largest; the
    others are timed once a round for ``us_per_vehicle_step_<N>``), ``floor_n`` vehicles for the floor and the
    thread efficiency, flights of ``duration`` s; ``pairs`` rounds, everything compiled and warmed up first.
    A flight or bare run of fewer vehicles than a sixteenth of the largest size is timed as the sum of as many
    repeats as bring it to that work (at most 16), so that both sides of a ratio are timed over comparable
    spans (a best of many short runs would pick quiet moments a long run cannot)."""
    import mujoco.batch
    import numpy as np

    from mjquad.bench.timing import paired, ratio_figures
    from mjquad.controllers import BacksteppingController
    from mjquad.plant import MujocoPlant
    from mjquad.plant.batch import batch_model, initial_rows
    from mjquad.references import get_scenario
    from mjquad.sim.many import simulate_many

    plant = MujocoPlant(model)
    threads = len(os.sched_getaffinity(0))
    sc = get_scenario("helix")
    steps = int(round(duration / plant.timestep))       # physics steps of one flight
    lo_n, hi_n = min(sizes), max(sizes)

    def repeats(n: int) -> int:
        return int(min(16, max(1, round(hi_n / (16 * n)))))

    def flight(n: int, nthread: int) -> tuple[float, float]:
        """(the flight's wall, the whole call's wall), s, per flight: the mean of repeats(n) flights."""
        wall = call = 0.0
        for _ in range(repeats(n)):
            t0 = time.perf_counter()
            logs = simulate_many(plant, BacksteppingController(plant.params), sc, n=n, duration=duration,
                                 threads=nthread, log_every=10, path="batch")
            call += time.perf_counter() - t0
            wall += logs[0].wall_time_s
        return wall / repeats(n), call / repeats(n)

    bm = batch_model(plant)
    if isinstance(bm, str):
        raise RuntimeError(f"no batch for this vehicle: {bm}")
    batches: dict = {}

    def bare(n: int, nthread: int) -> float:
        """A bare Batch.step of the flight's steps from the helix's start, s: the mean of repeats(n)."""
        if (n, nthread) not in batches:
            b = mujoco.batch.Batch(bm, n, nthread=nthread)
            initial_rows(b, plant, np.tile(sc.initial_state, (n, 1)))
            batches[n, nthread] = (b, b.state.copy())
        b, start = batches[n, nthread]
        total = 0.0
        for _ in range(repeats(n)):
            b.state[:] = start
            t0 = time.perf_counter()
            b.step(nstep=steps)
            total += time.perf_counter() - t0
        return total / repeats(n)

    flight(8, threads)                                    # compile and warm up
    bare(8, threads)
    per_vstep = {n: [] for n in sizes}

    def closed_at(n: int) -> float:
        w = flight(n, threads)[0] / (n * steps)
        per_vstep[n].append(w)
        return w
    lo, hi = paired(lambda: closed_at(lo_n), lambda: closed_at(hi_n), pairs)
    for n in sizes:
        if n not in (lo_n, hi_n):
            for _ in range(pairs):
                closed_at(n)
    one, every = paired(lambda: flight(floor_n, 1)[0], lambda: flight(floor_n, threads)[0], pairs)
    calls: list[float] = []

    def closed_floor() -> float:
        w, c = flight(floor_n, threads)
        calls.append(c)
        return w
    closed, floor = paired(closed_floor, lambda: bare(floor_n, threads), pairs)
    call = np.array(calls)
    bare_lo, bare_hi = paired(lambda: bare(lo_n, threads) / lo_n, lambda: bare(hi_n, threads) / hi_n, pairs)
    bare_one, bare_all = paired(lambda: bare(floor_n, 1), lambda: bare(floor_n, threads), pairs)
    return {"threads": threads, "sizes": list(sizes), "floor_n": floor_n, "duration_s": duration, "pairs": pairs,
            **ratio_figures("scaling_ratio", hi / lo),
            **ratio_figures("thread_efficiency", one / every / threads),
            **ratio_figures("floor_ratio", closed / floor), **ratio_figures("call_floor_ratio", call / floor),
            **ratio_figures("bare_scaling_ratio", bare_hi / bare_lo),
            **ratio_figures("bare_thread_efficiency", bare_one / bare_all / threads),
            "vehicle_steps_per_s_per_core": floor_n * steps / closed.min() / threads,
            "bare_vehicle_steps_per_s_per_core": floor_n * steps / floor.min() / threads,
            **{f"us_per_vehicle_step_{n}": 1e6 * min(c) for n, c in per_vstep.items()}}
