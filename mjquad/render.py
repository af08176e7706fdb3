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

**GL backend.** MuJoCo picks its OpenGL backend when ``mujoco`` is first imported, from ``MUJOCO_GL``.
This module, when imported, sets ``MUJOCO_GL=egl`` if the user has not chosen a backend (``osmesa``, with
a warning, if libEGL cannot be loaded). If mujoco was imported before this module with ``MUJOCO_GL`` unset
(it then picked GLFW, which needs a display), MuJoCo's backend module is re-loaded under the new setting
when the first renderer is made. A user's own ``MUJOCO_GL`` is never overridden.

**Presets.** "fast" (default): no shadows, no floor reflection, no multisampling (each costs 1.5-4x a
frame on the software renderer llvmpipe). "high": all on. Both coarsen the render grid of planes.
"""
from __future__ import annotations

import ctypes
import dataclasses
import importlib
import itertools
import math
import os
import sys
import tempfile
import time as _time
import warnings
import zipfile
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path


def _default_gl_backend() -> str:
    """egl if libEGL loads, else osmesa if libOSMesa loads (with a warning), else egl (fails later, clearly)."""
    for lib, backend in (("libEGL.so.1", "egl"), ("libOSMesa.so.8", "osmesa"), ("libOSMesa.so", "osmesa")):
        try:
            ctypes.CDLL(lib)
        except OSError:
            continue
        if backend == "osmesa":
            warnings.warn("mjquad.render: libEGL not found, falling back to MUJOCO_GL=osmesa (slower)",
                          RuntimeWarning, stacklevel=3)
        return backend
    return "egl"


#: The user's own MUJOCO_GL (None: not chosen), read before this module imports mujoco.
_USER_GL = os.environ.get("MUJOCO_GL")
if _USER_GL is None and sys.platform.startswith("linux"):
    os.environ["MUJOCO_GL"] = _default_gl_backend()   # takes effect only before mujoco's first import

import mujoco
import numpy as np

from mjquad import DEFAULT_MODEL
from mjquad import state as S
from mjquad.errors import InputError, MjquadError
from mjquad.params import ROTORS, SPIN_SIGNS, load_model
from mjquad.plant import compose

#: Vehicle colours (hull tint and trail) in order; a single flight keeps the model's own hull colour.
PALETTE = ((0.90, 0.36, 0.08), (0.10, 0.62, 0.50), (0.60, 0.28, 0.85), (0.90, 0.72, 0.10),
           (0.85, 0.15, 0.45), (0.35, 0.55, 0.15))
PATH_RGBA = (0.10, 0.35, 0.95, 1.0)
MAX_SEGMENTS = 150           # per polyline (path or trail); each line geom costs ~8 us on llvmpipe
LINE_TOLERANCE = 0.003       # m, how far a drawn path or trail may stray from the logged one (< 1 px at 3.5 m)
FOLLOW_TAU = 0.4             # s, time constant of the follow camera's look-at filter
FOLLOW_DISTANCE = 3.5        # m
MAX_SIZE = 4096              # px, either side
REQUIRED_KEYS = ("time", "state", "reference", "omegas_actual")
_ZERO3, _EYE9 = np.zeros(3), np.eye(3).ravel()


class RenderError(MjquadError, RuntimeError):
    """The offscreen renderer or the video encoder could not run (the environment, not the input)."""


@dataclasses.dataclass(frozen=True)
class Quality:
    """A render preset. shadows, reflection: on/off; samples: multisampling (0: off); shadowclip: shadow
    frustum of directional lights in model extents (1 x 8 m leaves depth acne over the floor on
    llvmpipe); headlight: factor on the headlight's diffuse (MuJoCo adds shadow-casting lights in an extra
    pass, which washes the floor out); plane_grid: minimum render grid of planes, m (the floor's 0.1 m grid
    over 40 x 40 m is ~7 ms of vertex work a frame, half the cost of "high"; under directional lights,
    the model's only kind, 2 m looks the same); x264: encoder preset."""

    shadows: bool
    reflection: bool
    samples: int
    shadowclip: float = 1.0
    headlight: float = 1.0
    plane_grid: float = 2.0
    x264: str = "superfast"


QUALITIES = {"fast": Quality(shadows=False, reflection=False, samples=0),
             "high": Quality(shadows=True, reflection=True, samples=4, shadowclip=0.25, headlight=0.4,
                             x264="veryfast")}


# ------------------------------------------------------------------------------------------------ replays
@dataclasses.dataclass(frozen=True)
class Replay:
    """What rendering needs of one flight, T log rows (cut before the first non-finite pose).

    time (T,) s; qpos (T, 7) free-joint pose [x y z qw qx qy qz]; spin (T, 4) propeller hinge angles, rad;
    position (T, 3) and reference (T, 3): actual and reference [x, y, z] world position, m; label; status.
    """

    time: np.ndarray
    qpos: np.ndarray
    spin: np.ndarray
    position: np.ndarray
    reference: np.ndarray
    label: str
    status: str = "ok"

    @classmethod
    def from_arrays(cls, time, state, reference, omegas_actual, *, label: str, status: str = "ok",
                    source: str = "log") -> Replay:
        """From one vehicle's log arrays: time (T,) s, state (T, 12), reference (T, 6, 3), omegas_actual
        (T, 4) rad/s. InputError (naming source) on wrong shapes, no finite pose, or a non-increasing time."""
        a = {"time": time, "state": state, "reference": reference, "omegas_actual": omegas_actual}
        a = {k: np.asarray(v, dtype=float) for k, v in a.items()}
        T = a["time"].shape[0] if a["time"].ndim == 1 else None
        for key, tail in (("time", ()), ("state", (S.SIZE,)), ("reference", (len(S.CHANNELS), 3)),
                          ("omegas_actual", (len(ROTORS),))):
            if a[key].shape != (T,) + tail or not T:
                raise InputError(f"{source}: '{key}' has shape {a[key].shape}, expected {('T',) + tail} "
                                 f"with T = {T if T is not None else len(a[key])} >= 1 log rows")
        good = np.isfinite(a["state"][:, [S.X, S.Y, S.Z, S.PHI, S.THETA, S.PSI]]).all(axis=1)
        n = T if good.all() else int(np.argmin(good))       # a failed flight's last row may be NaN
        t = a["time"][:n]
        if n == 0 or not np.isfinite(t).all() or np.any(np.diff(t) <= 0):
            raise InputError(f"{source}: needs a finite pose in the first row and a finite, strictly "
                             "increasing 'time'")
        X = a["state"][:n]
        w = np.nan_to_num(a["omegas_actual"][:n])
        # hinge angle of rotor i: s_i times the integral of its actual speed, held over each log interval
        turned = np.cumsum(np.vstack([np.zeros((1, 4)), w[:-1] * np.diff(t)[:, None]]), axis=0)
        ref = a["reference"][:n, :, 0]
        idx = {c: i for i, c in enumerate(S.CHANNEL_NAMES)}
        return cls(time=t, qpos=S.to_mujoco(X)[0], spin=np.mod(turned * np.array(SPIN_SIGNS), 2 * np.pi),
                   position=X[:, [S.X, S.Y, S.Z]], reference=ref[:, [idx["x"], idx["y"], idx["z"]]],
                   label=str(label), status=str(status))

    def rows(self, times: np.ndarray) -> np.ndarray:
        """Index (F,) of the log row nearest each time (F,) s (ties to the earlier row); the last row after
        the end of the log."""
        if len(self.time) == 1:
            return np.zeros(len(times), dtype=int)
        i = np.clip(np.searchsorted(self.time, times), 1, len(self.time) - 1)
        return np.where(times - self.time[i - 1] <= self.time[i] - times, i - 1, i)


def load_replays(source) -> list[Replay]:
    """Replays of a flight source: a FlightLog (single or batch), a Replay, a mapping of log arrays (as
    ``log.to_arrays()``) or the path of a ``flight.npz``. A batch gives one replay per vehicle. The label is
    the log's meta "label", else "controller / tuner" (also as npz keys), else the file name. InputError for
    a missing, corrupt or malformed file, naming what is wrong."""
    if isinstance(source, Replay):
        return [source]
    name = "flight"
    if isinstance(source, (str, os.PathLike)):
        name, source = str(source), _read_npz(Path(source))
    if isinstance(source, Mapping):
        missing = [k for k in REQUIRED_KEYS if k not in source]
        if missing:
            raise InputError(f"{name}: missing arrays {missing}; a flight log needs {list(REQUIRED_KEYS)}")
        a, status = {k: source[k] for k in REQUIRED_KEYS}, source.get("status", "ok")
        meta = {k: np.asarray(source[k]).reshape(-1)[0] for k in ("label", "controller", "tuner")
                if k in source and np.asarray(source[k]).size}
    elif all(hasattr(source, k) for k in REQUIRED_KEYS):
        a, status = {k: getattr(source, k) for k in REQUIRED_KEYS}, getattr(source, "status", "ok")
        meta = dict(getattr(source, "meta", None) or {})
    else:
        raise InputError(f"cannot render a {type(source).__name__}: expected a FlightLog, a flight.npz path or "
                         f"a mapping with {list(REQUIRED_KEYS)}")
    a = {k: np.asarray(v, dtype=float) for k, v in a.items()}
    label = str(meta.get("label") or " / ".join(str(meta[k]) for k in ("controller", "tuner") if meta.get(k))
                or Path(name).stem)
    if a["state"].ndim != 3:
        return [Replay.from_arrays(**a, label=label, status=np.asarray(status).reshape(-1)[0], source=name)]
    n = a["state"].shape[0]
    status = np.broadcast_to(np.asarray(status).reshape(-1), (n,))
    return [Replay.from_arrays(a["time"], *(a[k][i] for k in REQUIRED_KEYS[1:]), label=f"{label} {i}",
                               status=status[i], source=f"{name} vehicle {i}") for i in range(n)]


def _read_npz(path: Path) -> dict[str, np.ndarray]:
    if not path.is_file():
        raise InputError(f"flight log '{path}' does not exist (expected a flight.npz written by fly.py)")
    if not zipfile.is_zipfile(path):
        raise InputError(f"flight log '{path}' is not an .npz file (expected a flight.npz written by fly.py)")
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}        # reads (and CRC-checks) every member now
    except Exception as exc:  # noqa: BLE001 - zipfile, zlib, numpy format errors: all mean "corrupt"
        raise InputError(f"flight log '{path}' is not a readable .npz file ({type(exc).__name__}: "
                         f"{str(exc)[:120]})") from None


def _replays(log, labels=None) -> list[Replay]:
    """Every vehicle of log (one source or a list of them), relabelled by labels (str or one per vehicle)."""
    reps = [r for s in (log if isinstance(log, (list, tuple)) else [log]) for r in load_replays(s)]
    if not reps:
        raise InputError("no flight to render")
    if labels is not None:
        labels = [labels] if isinstance(labels, str) else list(labels)
        if len(labels) != len(reps):
            raise InputError(f"{len(labels)} labels for {len(reps)} vehicles")
        reps = [dataclasses.replace(r, label=str(lab)) for r, lab in zip(reps, labels)]
    return reps


def _frame_times(reps: list[Replay], fps: float) -> np.ndarray:
    """Times (F,) s of the frames: k / fps from the earliest start, F = floor(span fps) + 1."""
    t0, t1 = min(r.time[0] for r in reps), max(r.time[-1] for r in reps)
    return t0 + np.arange(math.floor((t1 - t0) * fps + 1e-9) + 1) / fps


def follow(target: np.ndarray, fps: float, tau: float = FOLLOW_TAU) -> np.ndarray:
    """Look-at points (F, 3) of the follow camera: a first-order low-pass (time constant tau s, exact
    discretisation at fps) of the target (F, 3) m, starting on it."""
    alpha = 1.0 - math.exp(-1.0 / (fps * tau))
    out = np.empty_like(target)
    out[0] = target[0]
    for k in range(1, len(target)):
        out[k] = out[k - 1] + alpha * (target[k] - out[k - 1])
    return out


def simplify(points: np.ndarray, tol: float, max_segments: int) -> np.ndarray:
    """Indices (K,) of a polyline through points (T, 3) m that stays within tol m of all of them
    (Ramer-Douglas-Peucker; both ends kept), thinned evenly to at most max_segments + 1 points."""
    keep = np.zeros(len(points), dtype=bool)
    keep[[0, -1]] = True
    stack = [(0, len(points) - 1)]
    while stack:
        a, b = stack.pop()
        if b - a < 2:
            continue
        seg, rel = points[b] - points[a], points[a + 1:b] - points[a]
        L2 = float(seg @ seg)
        u = np.clip(rel @ seg / L2, 0.0, 1.0) if L2 > 0 else np.zeros(len(rel))
        d = np.linalg.norm(rel - u[:, None] * seg, axis=1)
        m = int(np.argmax(d))
        if d[m] > tol:
            keep[a + 1 + m] = True
            stack += [(a, a + 1 + m), (a + 1 + m, b)]
    idx = np.flatnonzero(keep)
    if len(idx) > max_segments + 1:
        idx = idx[np.unique(np.rint(np.linspace(0, len(idx) - 1, max_segments + 1)).astype(int))]
    return idx


# -------------------------------------------------------------------------------------------------- scene
def _make_renderer(model: mujoco.MjModel, width: int, height: int) -> mujoco.Renderer:
    backend = os.environ.get("MUJOCO_GL", "")
    if _USER_GL is None and backend in ("egl", "osmesa"):
        from mujoco.rendering.classic import gl_context
        if not getattr(getattr(gl_context, "GLContext", None), "__module__", "").startswith(f"mujoco.{backend}"):
            importlib.reload(gl_context)    # mujoco was imported before us and picked the GLFW default
    try:
        return mujoco.Renderer(model, height=height, width=width)
    except Exception as exc:  # noqa: BLE001 - each GL backend fails its own way (ImportError, FatalError, ...)
        raise RenderError(f"cannot create an offscreen OpenGL context (MUJOCO_GL={backend or 'unset'}): "
                          f"{type(exc).__name__}: {exc}; headless machines need Mesa's EGL (MUJOCO_GL=egl) "
                          "or OSMesa (MUJOCO_GL=osmesa)") from None


def _scene_model(model_path, n: int, q: Quality, width: int, height: int) -> mujoco.MjModel:
    """The model of the scene (n tinted vehicles when n > 1) with the preset's visual settings."""
    model = load_model(model_path) if n == 1 else compose(model_path or DEFAULT_MODEL, n)
    for i in range(n if n > 1 else 0):     # hull in the vehicle's colour, frame a darker shade of it
        for mat, shade in (("hull", 1.0), ("frame", 0.45)):
            mid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_MATERIAL, f"v{i}/{mat}")
            if mid >= 0:
                model.mat_rgba[mid, :3] = np.array(PALETTE[i % len(PALETTE)]) * shade
    g = model.vis.global_
    g.offwidth, g.offheight = max(g.offwidth, width), max(g.offheight, height)
    model.vis.quality.offsamples = q.samples
    model.vis.map.shadowclip = q.shadowclip
    model.vis.headlight.diffuse[:] *= q.headlight
    planes = model.geom_type == mujoco.mjtGeom.mjGEOM_PLANE
    model.geom_size[planes, 2] = np.maximum(model.geom_size[planes, 2], q.plane_grid)
    return model


def check_options(width, height, fps, quality, camera) -> Quality:
    """Validate the video options before any work; the quality preset. Raises InputError."""
    for name, v in (("width", width), ("height", height)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 16 <= v <= MAX_SIZE or v % 2:
            raise InputError(f"{name} must be an even whole number of pixels in [16, {MAX_SIZE}] "
                             f"(H.264 needs even sizes), got {v!r}")
    if isinstance(fps, bool) or not isinstance(fps, (int, float, np.number)) or not 1 <= fps <= 240:
        raise InputError(f"fps must be a number of frames per second in [1, 240], got {fps!r}")
    if quality not in QUALITIES:
        raise InputError(f"quality must be one of {sorted(QUALITIES)}, got {quality!r}")
    if not isinstance(camera, str) or not camera:
        raise InputError(f"camera must be 'follow' or the name of a camera of the model, got {camera!r}")
    return QUALITIES[quality]


class _Scene:
    """N vehicles in one model, a renderer, and the per-frame plan (log rows, camera, markers)."""

    def __init__(self, replays: list[Replay], *, model_path=None, width=640, height=480, fps=30,
                 camera="follow", quality="fast", path=True, trail=True, overlay=True):
        self.q = check_options(width, height, fps, quality, camera)
        self.replays, self.fps, self.overlay = replays, float(fps), overlay
        n = len(replays)
        self.model = m = _scene_model(model_path, n, self.q, width, height)
        prefixes = [""] if n == 1 else [f"v{i}/" for i in range(n)]
        try:
            self.qadr = [m.joint(p + "root").qposadr[0] for p in prefixes]
            self.sadr = [[m.joint(f"{p}spin{i}").qposadr[0] for i in ROTORS] for p in prefixes]
        except KeyError as exc:
            raise InputError(f"model '{model_path or DEFAULT_MODEL}' has no joint {exc} (a vehicle needs the "
                             "free joint 'root' and hinges 'spin1'..'spin4')") from None
        self.data = mujoco.MjData(m)
        self.times = _frame_times(replays, self.fps)
        self.idx = [r.rows(self.times) for r in replays]
        self.pos = np.stack([r.position[i] for r, i in zip(replays, self.idx)])        # (N, F, 3)
        self.camera = self._camera(camera, prefixes[0])
        self.lookat = follow(self.pos.mean(axis=0), self.fps)
        self.opt = mujoco.MjvOption()
        self.opt.sitegroup[:] = 0          # hub and IMU sites are for physics, not pictures
        self.paths = self._paths() if path else []
        # the trail: the logged positions simplified once; frame k draws the points up to its time
        self.trail = []
        for r in replays if trail else ():
            i = simplify(r.position, LINE_TOLERANCE, MAX_SEGMENTS)
            self.trail.append((r.time[i], r.position[i]))
        self.line_px = max(1.5, height / 240.0)
        self.colors = [np.array((*PALETTE[v % len(PALETTE)], 1.0), np.float32) for v in range(n)]
        self.renderer = _make_renderer(m, width, height)
        self.font = _font(max(10, height // 28)) if overlay else None

    def _camera(self, name: str, prefix: str):
        if name == "follow":
            cam = mujoco.MjvCamera()
            mujoco.mjv_defaultFreeCamera(self.model, cam)
            cam.distance = FOLLOW_DISTANCE
            cam.azimuth, cam.elevation = self.model.vis.global_.azimuth, self.model.vis.global_.elevation
            return cam
        for candidate in (name, prefix + name):
            cid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, candidate)
            if cid >= 0:
                return cid
        names = ["follow"] + sorted({self.model.camera(i).name.split("/")[-1] for i in range(self.model.ncam)})
        raise InputError(f"no camera named '{name}' (choose one of {names})")

    def _paths(self) -> list[np.ndarray]:
        """Distinct reference paths, each (K, 3) points, simplified to LINE_TOLERANCE."""
        paths: list[np.ndarray] = []
        for r in self.replays:
            p = r.reference[simplify(r.reference, LINE_TOLERANCE, MAX_SEGMENTS)]
            if not any(q.shape == p.shape and np.allclose(q, p) for q in paths):
                paths.append(p)
        return paths

    def __len__(self) -> int:
        return len(self.times)

    def frame(self, k: int) -> np.ndarray:
        """Frame k, (H, W, 3) uint8."""
        m, d = self.model, self.data
        for r, i, qa, sa in zip(self.replays, self.idx, self.qadr, self.sadr):
            d.qpos[qa:qa + 7] = r.qpos[i[k]]
            # The propellers turn by the logged speed. At 30 fps a 225 rad/s rotor advances 7.5 rad a frame,
            # so the two-bladed props alias (the stroboscopic "wagon wheel"): accepted, the angle is true.
            d.qpos[sa] = r.spin[i[k]]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)            # the model's trackcom cameras follow the subtree centre of mass
        mujoco.mj_camlight(m, d)
        if isinstance(self.camera, mujoco.MjvCamera):
            self.camera.lookat[:] = self.lookat[k]
        rn = self.renderer
        rn.update_scene(d, self.camera, self.opt)
        rn.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.q.shadows
        rn.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = self.q.reflection
        self._markers(rn.scene, k)
        img = rn.render()
        if self.overlay:
            self._text(img, k)
        return img

    def _markers(self, scn: mujoco.MjvScene, k: int) -> None:
        # the trail is 2.5x wider than the path: where the vehicle tracks well the two coincide and the path
        # shows as a blue core in an orange band; alone, blue is the path still ahead
        lines = [(p, np.asarray(PATH_RGBA, np.float32), self.line_px) for p in self.paths]
        for v, (t, p) in enumerate(self.trail):
            j = np.searchsorted(t, self.times[k], side="right")
            lines.append((np.vstack([p[:j], self.pos[v, k]]), self.colors[v], 2.5 * self.line_px))
        room = scn.maxgeom - scn.ngeom
        for points, rgba, width in lines:
            for a, b in itertools.pairwise(points):
                if room <= 0:
                    return
                g = scn.geoms[scn.ngeom]
                mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_LINE, _ZERO3, _ZERO3, _EYE9, rgba)
                mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_LINE, width, a, b)
                scn.ngeom += 1
                room -= 1
        for r, i in zip(self.replays if self.paths else (), self.idx):   # the point being chased
            if scn.ngeom < scn.maxgeom:
                mujoco.mjv_initGeom(scn.geoms[scn.ngeom], mujoco.mjtGeom.mjGEOM_SPHERE, np.full(3, 0.025),
                                    r.reference[i[k]], _EYE9, np.asarray(PATH_RGBA, np.float32))
                scn.ngeom += 1

    def _text(self, img: np.ndarray, k: int) -> None:
        from PIL import Image, ImageDraw
        t = self.times[k]
        lines = [(f"t = {t:5.2f} s", (255, 255, 255))]
        for v, (r, i) in enumerate(zip(self.replays, self.idx)):
            err = float(np.linalg.norm(r.reference[i[k]] - r.position[i[k]]))
            end = f"  ({r.status})" if r.status != "ok" and t > r.time[-1] + 0.5 / self.fps else ""
            rgb = (255, 255, 255) if len(self.replays) == 1 else tuple(
                int(255 * min(1.0, 1.25 * c)) for c in PALETTE[v % len(PALETTE)])
            lines.append((f"{r.label}   |e_pos| = {err:.3f} m{end}", rgb))
        lh = self.font.size + 4
        h = min(img.shape[0], 6 + lh * len(lines))
        w = min(img.shape[1], 12 + max(int(self.font.getlength(s)) for s, _ in lines))
        box = Image.fromarray((img[:h, :w] * 0.45).astype(np.uint8))    # darkened backdrop under the text
        draw = ImageDraw.Draw(box)
        for j, (s, rgb) in enumerate(lines):
            draw.text((6, 3 + j * lh), s, font=self.font, fill=rgb)
        img[:h, :w] = np.asarray(box)

    def close(self) -> None:
        self.renderer.close()


def _font(size: int):
    from PIL import ImageFont
    try:
        return ImageFont.load_default(size=size)
    except TypeError:      # Pillow < 10.1: only the fixed bitmap font
        return ImageFont.load_default()


# ------------------------------------------------------------------------------------------------ public
def iter_frames(log, *, labels: str | Sequence[str] | None = None, label: str | None = None, model_path=None,
                width: int = 640, height: int = 480, fps: float = 30, camera: str = "follow",
                quality: str = "fast", path: bool = True, trail: bool = True, overlay: bool = True,
                progress: bool = False) -> Iterator[np.ndarray]:
    """Frames (H, W, 3) uint8 of one flight, or of several in one scene (a list: a tinted vehicle each).

    log: FlightLog, Replay, flight.npz path, mapping of log arrays, or a list of them.  labels: one per
    vehicle, or a str (label: the same, for one flight); default from the log (see load_replays).
    model_path: MJCF (default assets/quadrotor.xml).  width, height: px, even.  fps: frames per second;
    frame k shows the log row nearest k / fps s after the start.  camera: "follow" or a camera of the model
    ("overview", "chase", "side").  quality: "fast" | "high".  path, trail, overlay: draw the reference
    path (and the current reference point), the trail, the text.  progress: tqdm bar on stderr (when it is a terminal).
    """
    scene = _Scene(_replays(log, labels if labels is not None else label), model_path=model_path, width=width,
                   height=height, fps=fps, camera=camera, quality=quality, path=path, trail=trail,
                   overlay=overlay)
    try:
        frames = range(len(scene))
        if progress:
            from tqdm import tqdm
            frames = tqdm(frames, unit="frame", desc="render", leave=False, dynamic_ncols=True, disable=None)
        for k in frames:
            yield scene.frame(k)
    finally:
        scene.close()


def render_frames(log, **options) -> np.ndarray:
    """All frames of iter_frames(log, **options) as one (F, H, W, 3) uint8 array (F H W 3 bytes: meant
    for short clips and tests; write_video and render_flight stream)."""
    return np.stack(list(iter_frames(log, **options)))


def check_output(path, *, missing_dir_ok: bool = False) -> Path:
    """The output video path, checked before any work: an .mp4 in an existing, writable directory
    (missing_dir_ok: or in a directory still to be made under a writable one)."""
    p = Path(path)
    if p.suffix.lower() != ".mp4":
        raise InputError(f"video output '{p}' must end in .mp4")
    parent = p.parent
    while missing_dir_ok and not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise InputError(f"cannot write video '{p}': directory '{p.parent}' does not exist")
    if p.is_dir() or not os.access(parent, os.W_OK):
        raise InputError(f"cannot write video '{p}': not a writable file path")
    return p


def write_video(frames: Iterable[np.ndarray], path, fps: float = 30, *, x264: str = "superfast",
                crf: float = 23) -> int:
    """Encode frames (each (H, W, 3) uint8, H and W even) to H.264 MP4 at fps, atomically: into a temp
    file in the same directory, renamed over path on success, removed on any failure. Returns the count."""
    import imageio_ffmpeg
    import mediapy
    p = check_output(path)
    it = iter(frames)
    first = next(it, None)
    if first is None or first.ndim != 3 or first.shape[2] != 3 or first.dtype != np.uint8:
        raise InputError(f"frames for '{p}' must be (H, W, 3) uint8 images, got "
                         f"{None if first is None else (first.shape, first.dtype)}")
    mediapy.set_ffmpeg(imageio_ffmpeg.get_ffmpeg_exe())   # the wheel's ffmpeg 7: no system package
    fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=f".{p.stem}.", suffix=".tmp.mp4")
    os.close(fd)
    count = 0
    try:
        try:
            with mediapy.VideoWriter(tmp, shape=first.shape[:2], fps=fps, crf=crf,
                                     ffmpeg_args=["-preset", x264]) as writer:
                for img in itertools.chain([first], it):
                    writer.add_image(img)
                    count += 1
        except (RuntimeError, OSError) as exc:
            if isinstance(exc, MjquadError):
                raise
            raise RenderError(f"encoding '{p}' failed: {' '.join(str(exc).split())[:300]}") from None
        os.chmod(tmp, 0o644)
        os.replace(tmp, p)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return count


def render_flight(log, path, *, fps: float = 30, quality: str = "fast", progress: bool = True,
                  **options) -> dict:
    """Render log (one flight or a list, options as iter_frames) to the MP4 at path, streaming.

    Returns {"path", "frames", "seconds" (video length, s), "bytes", "wall_s", "fps_render" (frames per
    wall second, encoding included)}. The output path is checked before rendering starts.
    """
    p = check_output(path)
    t0 = _time.perf_counter()
    frames = iter_frames(log, fps=fps, quality=quality, progress=progress, **options)
    count = write_video(frames, p, fps, x264=QUALITIES.get(quality, QUALITIES["fast"]).x264)
    wall = _time.perf_counter() - t0
    return {"path": str(p), "frames": count, "seconds": count / fps, "bytes": p.stat().st_size,
            "wall_s": wall, "fps_render": count / wall}


def render_comparison(logs: Sequence, labels: Sequence[str] | None, path, **options) -> dict:
    """Several flights in one scene as differently tinted vehicles (e.g. GA-fixed and fuzzy gains on one
    scenario), a trail each and the shared reference path drawn once. labels: one per vehicle (None: from
    the logs). Options and result as render_flight."""
    if not isinstance(logs, (list, tuple)) or not logs:
        raise InputError("render_comparison needs a non-empty list of flights")
    return render_flight(list(logs), path, labels=labels, **options)


def render_bench(*, quick: bool = False, width: int = 640, height: int = 480) -> dict:
    """Rendering speed for scripts/bench.py: a synthetic helix flight (the scenario's reference flown 5 cm
    above it, rotors at hover speed) rendered to a temporary MP4; fast preset 10 s of video, best of 3
    runs (quick: 4 s, one run), high preset 3 s, one run. Frames per wall second, encoding and set-up
    (model, GL context) included: {"fps_640x480", "fps_640x480_high", "frames", "frames_high"}."""
    from mjquad.params import QuadParams
    from mjquad.references import get_scenario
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
