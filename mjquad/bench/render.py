"""Rendering speed: frames per wall second of the fast and high presets, encoding included."""
from __future__ import annotations

import dataclasses
import tempfile
from pathlib import Path

import numpy as np

from mjquad.vehicle import state as S
from mjquad.viz.render import Replay, render_flight


def render_bench(*, quick: bool = False, width: int = 640, height: int = 480, model=None) -> dict:
    """Rendering speed for scripts/bench.py: a synthetic helix flight (the scenario's reference flown 5 cm
    above it, rotors at hover speed) rendered to a temporary MP4; fast preset 10 s of video, best of 3
    runs (quick: 4 s, one run), high preset 3 s, one run. Frames per wall second, encoding and set-up
    (model, GL context) included: {"fps_640x480", "fps_640x480_high", "frames", "frames_high"}. model:
    another vehicle MJCF to draw (None: the default)."""
    from mjquad.references import get_scenario
    from mjquad.vehicle.params import QuadParams
    t = np.arange(round((4.0 if quick else 10.0) * 500) + 1) / 500.0
    R = get_scenario("helix").reference(t)
    X = np.zeros((len(t), S.SIZE))
    X[:, S.CHANNEL_INDEX] = R[:, :, 0]
    X[:, S.Z] += 0.05
    rep = Replay.from_arrays(t, X, R, np.full((len(t), 4), QuadParams.from_mjcf(model).hover_speed),
                              label="bench")
    short = dataclasses.replace(rep, **{k: getattr(rep, k)[:1501] for k in
                                        ("time", "qpos", "spin", "position", "reference")})
    out = _cost_ratio(rep, width, height, repeats=1 if quick else 3, model=model)
    with tempfile.TemporaryDirectory() as d:
        for key, r, q, runs in (("", rep, "fast", 1 if quick else 3), ("_high", short, "high", 1)):
            info = [render_flight(r, Path(d) / "bench.mp4", width=width, height=height, quality=q,
                                  progress=False, model_path=model) for _ in range(runs)]
            out[f"fps_{width}x{height}{key}"] = max(i["fps_render"] for i in info)
            out[f"frames{key}"] = info[0]["frames"]
    return out


def _cost_ratio(rep, width: int, height: int, repeats: int, model=None) -> dict:
    """Per-frame costs of the same scene model, camera and size, best of ``repeats`` each:

    frame_ms_bare: a bare mujoco.Renderer loop (set the pose, kinematics, update_scene, render; the first
    frame, the GL context's shader set-up, not timed); frame_ms_scene: mjquad's frames (path and trail
    markers, overlay) without encoding; frame_ms_full: render_flight's wall time per frame (encoding and
    set-up included). cost_ratio = full / bare (the fast preset's whole cost), scene_cost_ratio = scene /
    bare (what the drawing adds before the encoder)."""
    import time

    import mujoco

    from mjquad.viz.render import iter_frames
    from mjquad.viz.render.scene import _Scene

    def bare() -> float:
        scene = _Scene([rep], model_path=model, width=width, height=height, path=False, trail=False,
                       overlay=False)
        m, d, rn = scene.model, scene.data, scene.renderer
        qa, idx = scene.qadr[0], scene.idx[0]
        rn.update_scene(d, scene.camera, scene.opt)
        rn.render()                      # the GL context's first frame (shader set-up) is not timed
        t0 = time.perf_counter()
        for k in range(len(scene)):
            d.qpos[qa:qa + 7] = rep.qpos[idx[k]]
            mujoco.mj_kinematics(m, d)
            scene.camera.lookat[:] = scene.lookat[k]
            rn.update_scene(d, scene.camera, scene.opt)
            rn.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = scene.q.shadows        # the same preset
            rn.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = scene.q.reflection
            rn.render()
        wall = time.perf_counter() - t0
        frames = len(scene)
        scene.close()
        return wall / frames

    def drawn() -> float:
        it = iter_frames(rep, width=width, height=height, model_path=model)
        next(it)                          # as bare: the first frame is not timed
        t0, n = time.perf_counter(), 0
        for _ in it:
            n += 1
        return (time.perf_counter() - t0) / n

    with tempfile.TemporaryDirectory() as tmp:
        full = []
        for _ in range(repeats):
            info = render_flight(rep, Path(tmp) / "c.mp4", width=width, height=height, progress=False,
                                 model_path=model)
            full.append(info["wall_s"] / info["frames"])
    b, s, f = min(bare() for _ in range(repeats)), min(drawn() for _ in range(repeats)), min(full)
    return {"cost_ratio": f / b, "scene_cost_ratio": s / b, "frame_ms_bare": 1e3 * b, "frame_ms_scene": 1e3 * s,
            "frame_ms_full": 1e3 * f}
