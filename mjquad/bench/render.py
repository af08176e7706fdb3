"""Rendering speed: frames per wall second of the fast and high presets, encoding included."""
from __future__ import annotations

import dataclasses
import tempfile
from pathlib import Path

import numpy as np

from mjquad.vehicle import state as S
from mjquad.viz.render import Replay, render_flight


def render_bench(*, quick: bool = False, width: int = 640, height: int = 480) -> dict:
    """Rendering speed for scripts/bench.py: a synthetic helix flight (the scenario's reference flown 5 cm
    above it, rotors at hover speed) rendered to a temporary MP4; fast preset 10 s of video, best of 3
    runs (quick: 4 s, one run), high preset 3 s, one run. Frames per wall second, encoding and set-up
    (model, GL context) included: {"fps_640x480", "fps_640x480_high", "frames", "frames_high"}."""
    from mjquad.references import get_scenario
    from mjquad.vehicle.params import QuadParams
    t = np.arange(round((4.0 if quick else 10.0) * 500) + 1) / 500.0
    R = get_scenario("helix").reference(t)
    X = np.zeros((len(t), S.SIZE))
    X[:, S.CHANNEL_INDEX] = R[:, :, 0]
    X[:, S.Z] += 0.05
    rep = Replay.from_arrays(t, X, R, np.full((len(t), 4), QuadParams.from_mjcf().hover_speed), label="bench")
    short = dataclasses.replace(rep, **{k: getattr(rep, k)[:1501] for k in
                                        ("time", "qpos", "spin", "position", "reference")})
    out = {}
    with tempfile.TemporaryDirectory() as d:
        for key, r, q, runs in (("", rep, "fast", 1 if quick else 3), ("_high", short, "high", 1)):
            info = [render_flight(r, Path(d) / "bench.mp4", width=width, height=height, quality=q,
                                  progress=False) for _ in range(runs)]
            out[f"fps_{width}x{height}{key}"] = max(i["fps_render"] for i in info)
            out[f"frames{key}"] = info[0]["frames"]
    return out
