"""Offscreen tracking videos: replay logged flights in MuJoCo and write MP4 (mediapy, imageio-ffmpeg).

Rendering happens *after* simulation, from the log alone: frame k (at k / fps s, default 30 fps) takes the
log row nearest its time, sets the free joint to ``state.to_mujoco(X)`` and the propeller hinges to the
integral of the logged actual rotor speeds, and runs kinematics only (no physics stepping). A video never
slows a flight, and a saved ``flight.npz`` renders again to the same frames::

    render_flight(log_or_npz, "flight.mp4")          # -> {"frames", "seconds", "bytes", "fps_render", ...}
    render_comparison([log_ga, log_fuzzy], ["GA", "fuzzy"], "cmp.mp4")
    frames = render_frames(log, width=160, height=120)   # (F, H, W, 3) uint8; iter_frames streams them

A frame shows a follow camera (a free camera framed from the whole log: its look-at point a zero-phase
smoothing of the vehicle's position held close to it, so fast flights stay in frame) or a camera of the
model by name, the reference path (where x, y were flown to) and the trail as thin line markers added to
the scene's geometry, a small sphere at the current reference point, a drop line and a floor disc under
each vehicle (its height), a floor that reaches the horizon, a text overlay (time, label, error) and a
legend. Several flights render as tinted copies of the one vehicle model (``plant.compose``).

The package: :mod:`.gl` (the OpenGL context), :mod:`.replay` (what a log gives), :mod:`.camera` (the
follow camera's framing, the projection of a rendered camera), :mod:`.scene` (model, markers, presets),
:mod:`.overlay` (text and legend), :mod:`.video` (frames and MP4).
"""
from mjquad.viz.render.camera import (
                                     FOLLOW_DISTANCE,
                                     FOLLOW_SLACK,
                                     FOLLOW_TAU,
                                     follow,
                                     framing,
                                     project,
                                     rendered_camera,
                                     smooth,
)
from mjquad.viz.render.gl import RenderError
from mjquad.viz.render.replay import REQUIRED_KEYS, Replay, load_replays
from mjquad.viz.render.scene import (
                                     LINE_TOLERANCE,
                                     MAX_SEGMENTS,
                                     MAX_SIZE,
                                     PALETTE,
                                     PATH_RGBA,
                                     QUALITIES,
                                     TRAIL_RGBA,
                                     Quality,
                                     check_options,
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

__all__ = ["FOLLOW_DISTANCE", "FOLLOW_SLACK", "FOLLOW_TAU", "LINE_TOLERANCE", "MAX_SEGMENTS", "MAX_SIZE", "PALETTE",
           "PATH_RGBA", "QUALITIES", "REQUIRED_KEYS", "TRAIL_RGBA", "Quality", "RenderError", "Replay",
           "check_options", "check_output", "follow", "framing", "iter_frames", "load_replays", "project",
           "render_comparison", "render_flight", "render_frames", "rendered_camera", "simplify", "smooth", "write_video"]
