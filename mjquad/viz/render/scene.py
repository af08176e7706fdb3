"""The scene of a replay: the model with tinted vehicles, the follow camera, path, trail and height markers,
the overlay, and the render presets.

**What a frame shows.** The reference path (blue, where the flight tracked x, y) with the point being
chased; the trail (the path flown, never in the hull's colour, so the vehicle stands out at its head); a
drop line from each vehicle to the floor with a dark disc where it meets it (height stays readable without
shadows); the floor, enlarged to reach the horizon (1 km past the farthest logged position; a model without
floor, light or sky gets them in the render copy, :mod:`.stage`); the text
box and a legend (:mod:`.overlay`). The follow camera is framed from the whole log (:mod:`.camera`).

**Presets.** "fast" (default): no shadows, no floor reflection, no multisampling (each costs 1.5-4x a
frame on the software renderer llvmpipe). "high": all on. Both coarsen the render grid of planes.
"""
from __future__ import annotations

import dataclasses
import itertools

import mujoco
import numpy as np

from mjquad import DEFAULT_MODEL
from mjquad.errors import InputError
from mjquad.vehicle.model import compose
from mjquad.vehicle.params import QuadParams, find_vehicle, load_model
from mjquad.viz.options import MAX_SIZE, check_frame  # noqa: F401 - MAX_SIZE: re-exported by the package
from mjquad.viz.render import overlay as overlay_mod
from mjquad.viz.render.camera import FOLLOW_DISTANCE, framing
from mjquad.viz.render.gl import _make_renderer
from mjquad.viz.render.replay import Replay, _frame_times
from mjquad.viz.render.stage import load_scene_model

#: Vehicle colours (hull tint; the trail is a darker shade) in order; a single flight keeps the model's
#: own hull colour and draws its trail in TRAIL_RGBA.
PALETTE = ((0.90, 0.36, 0.08), (0.10, 0.62, 0.50), (0.60, 0.28, 0.85), (0.90, 0.72, 0.10),
           (0.85, 0.15, 0.45), (0.35, 0.55, 0.15))
PATH_RGBA = (0.10, 0.35, 0.95, 1.0)
TRAIL_RGBA = (0.78, 0.10, 0.72, 1.0)      # magenta: apart from the orange hull and the blue path
TRAIL_SHADE = 0.6                         # several flights: trail = this times the vehicle's hull tint
DROP_RGBA = (0.12, 0.12, 0.14, 0.85)      # drop line under each vehicle
DISC_RGBA = (0.05, 0.05, 0.06, 0.45)      # and the disc where it meets the floor (a "shadow")
FLOOR_REACH = 1000.0                      # m beyond the farthest logged position the floor extends
MAX_SEGMENTS = 150           # per polyline (path or trail); each line geom costs ~8 us on llvmpipe
LINE_TOLERANCE = 0.003       # m, how far a drawn path or trail may stray from the logged one (< 1 px at 2.5 m)
LEGEND_MIN_HEIGHT = 240      # px, the smallest frame with a legend
_ZERO3, _EYE9 = np.zeros(3), np.eye(3).ravel()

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
def _scene_model(model_path, n: int, q: Quality, width: int, height: int, *,
                 reach: float = 0.0) -> mujoco.MjModel:
    """The model of the scene (n tinted vehicles when n > 1) with the preset's visual settings, its finite
    planes enlarged to FLOOR_REACH m beyond reach (m, the farthest logged horizontal position) with their
    texture's scale kept (see _far_plane for the far clipping plane). A model without a floor, a light or a
    sky gets them in this copy only (:mod:`.stage`)."""
    src = model_path or DEFAULT_MODEL
    model = load_scene_model(src, load_model if n == 1 else (lambda p: compose(p, n, own_materials=True)),
                             load_model(src))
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
    size = FLOOR_REACH + reach
    scaled = set()
    for p in np.flatnonzero(model.geom_type == mujoco.mjtGeom.mjGEOM_PLANE):
        half = model.geom_size[p, :2].copy()
        if np.all(half > 0) and half.min() < size:   # a finite floor would end below the horizon
            mid = model.geom_matid[p]
            if mid >= 0 and mid not in scaled and not model.mat_texuniform[mid]:
                model.mat_texrepeat[mid] *= size / half          # texrepeat counts repeats over the plane
                scaled.add(mid)
            model.geom_size[p, :2] = size
            # directional lights only: a coarse render grid looks the same (10 x 10 cells)
            model.geom_size[p, 2] = max(model.geom_size[p, 2], size / 5)
        model.geom_size[p, 2] = max(model.geom_size[p, 2], q.plane_grid)
    return model


def check_options(width, height, fps, quality, camera) -> Quality:
    """Validate the video options before any work; the quality preset. Raises InputError."""
    check_frame(width, height, fps)
    if quality not in QUALITIES:
        raise InputError(f"quality must be one of {sorted(QUALITIES)}, got {quality!r}")
    if not isinstance(camera, str) or not camera:
        raise InputError(f"camera must be 'follow' or the name of a camera of the model, got {camera!r}")
    return QUALITIES[quality]


class _Scene:
    """N vehicles in one model, a renderer, and the per-frame plan (log rows, camera, markers)."""

    def __init__(self, replays: list[Replay], *, model_path=None, width=640, height=480, fps: float = 30,
                 camera="follow", quality="fast", path=True, trail=True, overlay=True):
        self.q = check_options(width, height, fps, quality, camera)
        self.replays, self.fps, self.overlay = replays, float(fps), overlay
        n = len(replays)
        self.times = _frame_times(replays, self.fps)
        self.idx = [r.rows(self.times) for r in replays]
        self.pos = np.stack([r.position[i] for r, i in zip(replays, self.idx)])        # (N, F, 3)
        reach = float(np.abs(self.pos[..., :2]).max())
        self.model = m = _scene_model(model_path, n, self.q, width, height, reach=reach)
        prefixes = [""] if n == 1 else [f"v{i}/" for i in range(n)]
        source = str(model_path or DEFAULT_MODEL)
        vehicles = [find_vehicle(m, prefix=p, source=source) for p in prefixes]
        params = QuadParams.from_model(m, prefix=prefixes[0], source=source)
        self.qadr = [int(m.jnt_qposadr[v.joint]) for v in vehicles]
        # the rotors' hinges, when the model has spinning rotor bodies (none: nothing turns)
        self.sadr = [[int(m.jnt_qposadr[j]) for j in v.rotor_joints] for v in vehicles]
        self.spin_signs = np.asarray(params.spin_signs, dtype=float)
        self.has_rotors = all(len(a) == 4 for a in self.sadr)
        # the log holds the centre of mass; the free joint places the body origin: origin = COM - R c
        self.com = np.asarray(params.com_offset, dtype=float)
        self.data = mujoco.MjData(m)
        self.radius = _vehicle_radius(m, self.data, vehicles[0].body)
        self.camera = self._camera(camera, prefixes[0])
        self.lookat, self.distance = framing(self.pos, self.fps, fovy=m.vis.global_.fovy, width=width,
                                             height=height, radius=self.radius)
        _far_plane(m, reach, float(self.distance.max()) if isinstance(self.camera, mujoco.MjvCamera) else 10.0)
        self.floor_z = _floor_height(m, self.data)
        self.opt = mujoco.MjvOption()
        self.opt.sitegroup[:] = 0          # hub and IMU sites are for physics, not pictures
        # x, y references are drawn only where they were flown (not in the attitude steps)
        self.tracks_xy = [r.position_loop is not False for r in replays]
        self.paths = self._paths() if path else []
        self.chase = path
        # the trail: the logged positions simplified once; frame k draws the points up to its time
        self.trail = []
        for r in replays if trail else ():
            i = simplify(r.position, LINE_TOLERANCE, MAX_SEGMENTS)
            self.trail.append((r.time[i], r.position[i]))
        self.line_px = max(1.5, height / 240.0)
        self.colors = [np.array(TRAIL_RGBA if n == 1 else (*(TRAIL_SHADE * np.array(PALETTE[v % len(PALETTE)])),
                                                           1.0), np.float32) for v in range(n)]
        self.renderer = _make_renderer(m, width, height)
        self.font = overlay_mod.font(max(10, height // 28)) if overlay else None
        # the legend from 240 px high up (below, it would cover a third of the picture)
        self.legend = (overlay_mod.Legend(self._legend_entries(), overlay_mod.font(max(10, height // 40)), width,
                                          height) if overlay and height >= LEGEND_MIN_HEIGHT else None)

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
        """Distinct reference paths of the flights that tracked x, y, each (K, 3) points, simplified to
        LINE_TOLERANCE."""
        paths: list[np.ndarray] = []
        for r, xy in zip(self.replays, self.tracks_xy):
            if not xy:
                continue
            p = r.reference[simplify(r.reference, LINE_TOLERANCE, MAX_SEGMENTS)]
            if not any(q.shape == p.shape and np.allclose(q, p) for q in paths):
                paths.append(p)
        return paths

    def _legend_entries(self) -> list[tuple[str, tuple, str]]:
        entries = []
        if self.paths:
            entries.append(("reference path", PATH_RGBA, "line"))
        if self.chase and not all(self.tracks_xy):
            entries.append(("reference height (x, y not flown to)", PATH_RGBA, "line"))
        for v, _ in enumerate(self.trail):
            name = "flown path" if len(self.replays) == 1 else f"flown: {self.replays[v].label}"
            entries.append((name, tuple(self.colors[v]), "line"))
        entries.append(("height above the floor", DROP_RGBA, "drop"))
        return entries

    def __len__(self) -> int:
        return len(self.times)

    def frame(self, k: int) -> np.ndarray:
        """Frame k, (H, W, 3) uint8."""
        m, d = self.model, self.data
        for r, i, qa, sa in zip(self.replays, self.idx, self.qadr, self.sadr):
            d.qpos[qa:qa + 7] = r.qpos[i[k]]
            if self.com.any():
                R = np.empty(9)
                mujoco.mju_quat2Mat(R, d.qpos[qa + 3:qa + 7])
                d.qpos[qa:qa + 3] -= R.reshape(3, 3) @ self.com
            # The propellers turn by the logged speed. At 30 fps a 225 rad/s rotor advances 7.5 rad a frame,
            # so the two-bladed props alias (the stroboscopic "wagon wheel"): accepted, the angle is true.
            if len(sa) == 4:
                d.qpos[sa] = np.mod(self.spin_signs * r.spin[i[k]], 2 * np.pi)
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)            # the model's trackcom cameras follow the subtree centre of mass
        mujoco.mj_camlight(m, d)
        if isinstance(self.camera, mujoco.MjvCamera):
            self.camera.lookat[:] = self.lookat[k]
            self.camera.distance = self.distance[k]
        rn = self.renderer
        rn.update_scene(d, self.camera, self.opt)
        rn.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.q.shadows
        rn.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = self.q.reflection
        self._markers(rn.scene, k)
        img = rn.render()
        if self.overlay:
            self._text(img, k)
            if self.legend is not None:
                self.legend.draw(img)
        return img

    def _markers(self, scn: mujoco.MjvScene, k: int) -> None:
        # the trail is 2.5x wider than the path: where the vehicle tracks well the two coincide and the path
        # shows as a blue core in a magenta band; alone, blue is the path still ahead
        drop = np.asarray(DROP_RGBA, np.float32)
        lines = [(p, np.asarray(PATH_RGBA, np.float32), self.line_px) for p in self.paths]
        for v, (t, p) in enumerate(self.trail):
            j = np.searchsorted(t, self.times[k], side="right")
            lines.append((np.vstack([p[:j], self.pos[v, k]]), self.colors[v], 2.5 * self.line_px))
        ground = self.pos[:, k].copy()
        ground[:, 2] = self.floor_z
        lines += [(np.stack([p, g]), drop, self.line_px) for p, g in zip(self.pos[:, k], ground)]
        room = scn.maxgeom - scn.ngeom - 2 * len(self.replays)     # keep room for the spheres and discs
        for points, rgba, width in lines:
            for a, b in itertools.pairwise(points):
                if room <= 0:
                    break
                g = scn.geoms[scn.ngeom]
                mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_LINE, _ZERO3, _ZERO3, _EYE9, rgba)
                mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_LINE, width, a, b)
                scn.ngeom += 1
                room -= 1
        disc, disc_rgba = np.array([0.6 * self.radius, 0.6 * self.radius, 0.002]), np.asarray(DISC_RGBA, np.float32)
        for v, (r, i) in enumerate(zip(self.replays, self.idx)):
            if scn.ngeom < scn.maxgeom:           # where the drop line meets the floor: the "shadow"
                mujoco.mjv_initGeom(scn.geoms[scn.ngeom], mujoco.mjtGeom.mjGEOM_ELLIPSOID, disc,
                                    ground[v] + (0, 0, 0.003), _EYE9, disc_rgba)
                scn.ngeom += 1
            if self.chase and scn.ngeom < scn.maxgeom:   # the point being chased (only its height in a step)
                at = r.reference[i[k]] if self.tracks_xy[v] else np.append(self.pos[v, k, :2], r.reference[i[k], 2])
                mujoco.mjv_initGeom(scn.geoms[scn.ngeom], mujoco.mjtGeom.mjGEOM_SPHERE, np.full(3, 0.025), at,
                                    _EYE9, np.asarray(PATH_RGBA, np.float32))
                scn.ngeom += 1

    def _text(self, img: np.ndarray, k: int) -> None:
        t = self.times[k]
        lines = [(f"t = {t:5.2f} s", (255, 255, 255))]
        for v, (r, i) in enumerate(zip(self.replays, self.idx)):
            if self.tracks_xy[v]:
                err = f"|e_pos| = {float(np.linalg.norm(r.reference[i[k]] - r.position[i[k]])):.3f} m"
            else:
                err = f"e_z = {float(r.reference[i[k], 2] - r.position[i[k], 2]):+.3f} m (x, y free)"
            end = f"  ({r.status})" if r.status != "ok" and t > r.time[-1] + 0.5 / self.fps else ""
            rgb = (255, 255, 255)
            if len(self.replays) > 1:
                red, green, blue = (int(255 * min(1.0, 1.25 * c)) for c in PALETTE[v % len(PALETTE)])
                rgb = (red, green, blue)
            lines.append((f"{r.label}   {err}{end}", rgb))
        overlay_mod.draw_text(img, lines, self.font)

    def close(self) -> None:
        self.renderer.close()


def _vehicle_radius(m: mujoco.MjModel, d: mujoco.MjData, body: int) -> float:
    """Radius, m, about the body's origin of the sphere holding every geom of body (an id) and its children."""
    root = int(body)
    inside = [g for g in range(m.ngeom) if _descends(m, m.geom_bodyid[g], root)]
    mujoco.mj_kinematics(m, d)
    return float(max((np.linalg.norm(d.geom_xpos[g] - d.xpos[root]) + m.geom_rbound[g] for g in inside),
                     default=0.3))


def _descends(m: mujoco.MjModel, b: int, root: int) -> bool:
    while b > 0:
        if b == root:
            return True
        b = m.body_parentid[b]
    return False


def _floor_height(m: mujoco.MjModel, d: mujoco.MjData) -> float:
    """World height, m, of the highest plane facing up (the floor the drop lines reach; 0 if none)."""
    mujoco.mj_kinematics(m, d)
    planes = [g for g in range(m.ngeom) if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE
              and d.geom_xmat[g, 8] > 0.99]
    return float(max((d.geom_xpos[g, 2] for g in planes), default=0.0))


def _far_plane(model: mujoco.MjModel, reach: float, view: float) -> None:
    """Far clipping plane past the enlarged floor's far edge, for cameras up to view m away (MuJoCo's zfar
    is in model extents). The floor's texture mipmaps into its mean grey towards the horizon, no fog
    needed (fog costs ~15 % of a frame on llvmpipe and greys out the sky)."""
    vm = model.vis.map
    vm.zfar = max(vm.zfar, 1.5 * (FLOOR_REACH + 2 * reach + view) / model.stat.extent)
