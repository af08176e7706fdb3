"""Offscreen tracking videos: replay logged flights in MuJoCo and write MP4 (mediapy, imageio-ffmpeg).

Rendering happens *after* simulation, from the log alone: frame k (at k / fps s, default 30 fps) takes the
log row nearest its time, sets the free joint to ``state.to_mujoco(X)`` and the propeller hinges to the
integral of the logged actual rotor speeds, and runs kinematics only (no physics stepping). A video never
slows a flight, and a saved ``flight.npz`` renders again to the same frames::

    render_flight(log_or_npz, "flight.mp4")          # -> {"frames", "seconds", "bytes", "fps_render", ...}
    render_comparison([log_ga, log_fuzzy], ["GA", "fuzzy"], "cmp.mp4")
    frames = render_frames(log, width=160, height=120)   # (F, H, W, 3) uint8; iter_frames streams them

A frame shows a follow camera (a free camera whose look-at point is low-pass filtered towards the vehicle)
or a camera of the model by name, the reference path and the trail as thin line markers added to the
scene's geometry, a small sphere at the current reference point, and a text overlay (time, label,
position error). Several flights render as tinted copies of the one vehicle model (``plant.compose``).

The package: :mod:`.gl` (the OpenGL context), :mod:`.replay` (what a log gives), :mod:`.scene` (model,
camera, markers, overlay, presets), :mod:`.video` (frames and MP4).
"""
from mjquad.viz.render.gl import RenderError
from mjquad.viz.render.replay import REQUIRED_KEYS, Replay, load_replays
from mjquad.viz.render.scene import (
                                     FOLLOW_DISTANCE,
                                     FOLLOW_TAU,
                                     LINE_TOLERANCE,
                                     MAX_SEGMENTS,
                                     MAX_SIZE,
                                     PALETTE,
                                     PATH_RGBA,
                                     QUALITIES,
                                     Quality,
                                     check_options,
                                     follow,
                                     simplify,
)
from mjquad.viz.render.video import (
                                     check_output,
                                     iter_frames,
                                     render_comparison,
                                     render_flight,
                                     render_frames,
                                     write_video,
)

__all__ = ["FOLLOW_DISTANCE", "FOLLOW_TAU", "LINE_TOLERANCE", "MAX_SEGMENTS", "MAX_SIZE", "PALETTE", "PATH_RGBA",
           "QUALITIES", "REQUIRED_KEYS", "Quality", "RenderError", "Replay", "check_options", "check_output",
           "follow", "iter_frames", "load_replays", "render_comparison", "render_flight", "render_frames",
           "simplify", "write_video"]
