"""The follow camera, framed from the whole log, and the pinhole projection of what a rendered camera saw.

**Framing.** A replay knows the whole flight in advance, so the follow camera need not lag: its look-at
point is a zero-phase smoothing of the vehicle's position (a first-order filter run forwards and then
backwards, no lag on a ramp), pulled back so that it never strays more than ``FOLLOW_SLACK`` times the
camera distance from the vehicle (a soft clamp, r tanh(|o| / r), so the camera never jerks). With the
camera ``FOLLOW_DISTANCE`` m away that keeps the vehicle's centre within about 10 degrees of the image
centre whatever it does (a unit roll step accelerates sideways at 15 m/s^2 and leaves the floor's 40 m
half-size within 2.3 s). Several vehicles: the camera looks at their mean and backs away until all of them
fit (the look-at point held 3 times closer to their mean; the distance a running maximum over half a
second, smoothed, so it never shrinks too early).
"""
from __future__ import annotations

import math

import mujoco
import numpy as np

FOLLOW_TAU = 0.25            # s, time constant of the (zero-phase) smoothing of the look-at point
FOLLOW_DISTANCE = 2.5        # m, camera to look-at point (the 0.68 m vehicle spans ~1/4 of a 4:3 frame)
FOLLOW_SLACK = 0.14          # the look-at point stays within this fraction of the distance of the vehicle
FIT_FRACTION = 0.85          # several vehicles fit inside this fraction of the narrower half field of view


def follow(target: np.ndarray, fps: float, tau: float = FOLLOW_TAU) -> np.ndarray:
    """A causal first-order low-pass (time constant tau s, exact discretisation at fps) of target (F, 3),
    starting on it: (F, 3)."""
    alpha = 1.0 - math.exp(-1.0 / (fps * tau))
    out = np.empty_like(target, dtype=float)
    out[0] = target[0]
    for k in range(1, len(target)):
        out[k] = out[k - 1] + alpha * (target[k] - out[k - 1])
    return out


def smooth(target: np.ndarray, fps: float, tau: float = FOLLOW_TAU) -> np.ndarray:
    """Zero-phase smoothing (F, 3) of target (F, 3): :func:`follow` forwards, then backwards, over the
    target padded at both ends by its odd reflection (which continues a ramp, so the ends do not lag)."""
    target = np.asarray(target, dtype=float)
    n = len(target)
    if n < 3:
        return target.copy()
    pad = min(n - 1, max(1, round(8 * tau * fps)))      # the filter's start transient decays to e^-8
    head = 2 * target[0] - target[pad:0:-1]
    tail = 2 * target[-1] - target[-2:-pad - 2:-1]
    x = np.concatenate([head, target, tail])
    x = follow(follow(x, fps, tau)[::-1], fps, tau)[::-1]
    return x[pad:pad + n]


def half_fov(fovy_deg: float, width: int, height: int) -> float:
    """The narrower half field of view, rad, of a perspective camera with vertical fovy_deg at width x height."""
    t = math.tan(math.radians(fovy_deg) / 2)
    return math.atan(t * min(1.0, width / height))


def framing(positions: np.ndarray, fps: float, *, fovy: float, width: int, height: int, radius: float,
            distance: float = FOLLOW_DISTANCE, tau: float = FOLLOW_TAU,
            slack: float = FOLLOW_SLACK) -> tuple[np.ndarray, np.ndarray]:
    """Look-at points (F, 3) m and distances (F,) m of the follow camera for vehicles at positions (N, F, 3)
    m, each of radius m about its position, seen with vertical field of view fovy degrees at width x height
    px. One vehicle: distance throughout; several: far enough that all fit (see the module doc)."""
    positions = np.asarray(positions, dtype=float)
    centre = positions.mean(axis=0)
    if len(positions) > 1:
        slack /= 3          # the mean of several moves smoothly: hold it closer, back away less
    t = math.tan(FIT_FRACTION * half_fov(fovy, width, height))
    spread = np.linalg.norm(positions - centre, axis=2).max(axis=0)                      # (F,)
    # vehicle at lateral offset e <= spread + slack d, depth >= d - e: (e + radius) / (d - e) <= t
    need = np.maximum(distance, ((1 + t) * spread + radius) / max(t - (1 + t) * slack, 1e-3))
    if len(positions) > 1 and np.ptp(need) > 0:
        w = max(1, round(0.5 * fps))
        padded = np.pad(need, w, mode="edge")
        run_max = np.lib.stride_tricks.sliding_window_view(padded, 2 * w + 1).max(axis=1)
        # a centred mean over +-w of a running max over +-w is still >= need at the centre
        kernel = np.ones(2 * w + 1) / (2 * w + 1)
        dist = np.convolve(np.pad(run_max, w, mode="edge"), kernel, mode="valid")
    else:
        dist = need
    r = slack * dist
    off = centre - smooth(centre, fps, tau)
    n = np.linalg.norm(off, axis=1)
    scale = np.where(n > 0, r * np.tanh(n / np.maximum(r, 1e-12)) / np.where(n > 0, n, 1.0), 0.0)
    return centre - off * scale[:, None], dist


def rendered_camera(scn: mujoco.MjvScene) -> mujoco.MjvGLCamera:
    """The OpenGL camera a mono render of scn draws with: the average of its two eyes (mjr_render; each
    eye sits half the inter-pupillary distance to one side)."""
    return mujoco.mjv_averageCamera(scn.camera[0], scn.camera[1])


def project(cam: mujoco.MjvGLCamera, points: np.ndarray, width: int, height: int) -> tuple[np.ndarray,
                                                                                           np.ndarray]:
    """Pixel coordinates (K, 2) [column, row] (0, 0 the top-left corner of the image) and depths (K,) m
    along the view direction of world points (K, 3) m, as the perspective OpenGL camera cam (of a rendered
    scene: :func:`rendered_camera`) drew them into a width x height image."""
    pos, fwd, up = (np.asarray(v, dtype=float) for v in (cam.pos, cam.forward, cam.up))
    right = np.cross(fwd, up)
    rel = np.asarray(points, dtype=float) - pos
    xc, yc, zc = rel @ right, rel @ up, rel @ fwd
    near, top, bottom = cam.frustum_near, cam.frustum_top, cam.frustum_bottom
    # MuJoCo widens the frustum to the viewport's aspect when frustum_width is 0 (mjr_render)
    half_w = cam.frustum_width if cam.frustum_width > 0 else 0.5 * (width / height) * (top - bottom)
    with np.errstate(divide="ignore", invalid="ignore"):
        xn, yn = xc * near / zc, yc * near / zc
    col = (xn - (cam.frustum_center - half_w)) / (2 * half_w) * width
    row = (top - yn) / (top - bottom) * height
    return np.stack([col, row], axis=1), zc
