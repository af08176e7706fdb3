"""Surroundings for the render copy of a model that has none: a floor, a light and a sky.

A vehicle file written for physics alone (the test airframes, a Menagerie vehicle without its scene.xml)
has no floor, no light and no skybox, and renders as a lit vehicle on black. As the follow camera stands in
for a missing camera, :func:`load_scene_model` adds what is missing -- a checkered floor plane at z = 0, a
directional light from above and a gradient sky, named ``mjquad_*``, non-colliding and massless -- to the
copy that is rendered, never to the model the physics runs on. A model that has all three is loaded
unchanged. The copy is written with MjSpec (includes flattened) to a temporary file whose asset folders
point back at the model's own, and compiled from there (so vehicles can still be composed from it).
"""
from __future__ import annotations

import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Callable
from pathlib import Path

import mujoco

from mjquad.errors import ModelError

FLOOR = "mjquad_floor"
LIGHT = "mjquad_light"
SKY = "mjquad_sky"
#: What is added (MJCF), in the style of assets/quadrotor.xml's own scene.
_ASSETS = (
    f'<texture name="{SKY}" type="skybox" builtin="gradient" rgb1="0.55 0.72 0.92" rgb2="0.95 0.97 1.0" '
    'width="512" height="512"/>',
    '<texture name="mjquad_grid" type="2d" builtin="checker" rgb1="0.82 0.84 0.80" rgb2="0.70 0.73 0.68" '
    'width="512" height="512" mark="edge" markrgb="0.55 0.58 0.55"/>',
    f'<material name="{FLOOR}" texture="mjquad_grid" texrepeat="20 20" reflectance="0.05"/>',
)
_LIGHT = f'<light name="{LIGHT}" pos="0 0 12" dir="0 0 -1" directional="true" diffuse="0.7 0.7 0.7" castshadow="true"/>'
_FLOOR = (f'<geom name="{FLOOR}" type="plane" size="40 40 0.1" material="{FLOOR}" contype="0" conaffinity="0" '
          'mass="0"/>')


def missing(model: mujoco.MjModel) -> dict[str, bool]:
    """{"floor", "light", "sky"}: True for each the compiled model lacks (a floor is a plane geom facing up)."""
    d = mujoco.MjData(model)
    mujoco.mj_kinematics(model, d)
    floor = any(model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE and d.geom_xmat[g, 8] > 0.99
                for g in range(model.ngeom))
    sky = any(model.tex_type[t] == mujoco.mjtTexture.mjTEXTURE_SKYBOX for t in range(model.ntex))
    return {"floor": not floor, "light": model.nlight == 0, "sky": not sky}


def staged_xml(model_path: str | Path, what: dict[str, bool]) -> str:
    """The MJCF of model_path (includes flattened) with the missing surroundings ``what`` added and its
    compiler's asset folders made absolute (so the text can be compiled from anywhere)."""
    path = Path(model_path).resolve()
    root = ET.fromstring(mujoco.MjSpec.from_file(str(path)).to_xml())
    compiler = root.find("compiler")
    if compiler is None:
        compiler = ET.Element("compiler")
        root.insert(0, compiler)
    base = compiler.get("assetdir", "")
    for attr in ("meshdir", "texturedir"):
        compiler.set(attr, str((path.parent / compiler.get(attr, base)).resolve()))
    compiler.set("assetdir", str((path.parent / base).resolve()))
    asset = root.find("asset")
    if asset is None:
        asset = ET.SubElement(root, "asset")
    world = root.find("worldbody")
    if world is None:
        world = ET.SubElement(root, "worldbody")
    if what.get("sky"):
        asset.append(ET.fromstring(_ASSETS[0]))
    if what.get("floor"):
        asset.extend(ET.fromstring(x) for x in _ASSETS[1:])
        world.insert(0, ET.fromstring(_FLOOR))
    if what.get("light"):
        world.insert(0, ET.fromstring(_LIGHT))
    return ET.tostring(root, encoding="unicode")


def load_scene_model(model_path: str | Path, build: Callable[[Path], mujoco.MjModel],
                     model: mujoco.MjModel) -> mujoco.MjModel:
    """build(path) -> the render copy, from model_path itself when ``model`` (its compiled physics model)
    has a floor, a light and a sky, else from a staged copy with the missing ones added. ModelError when the
    staged copy does not compile."""
    what = missing(model)
    if not any(what.values()):
        return build(Path(model_path))
    text = staged_xml(model_path, what)
    with tempfile.TemporaryDirectory(prefix="mjquad-stage-") as tmp:
        staged = Path(tmp) / Path(model_path).name
        staged.write_text(text)
        try:
            return build(staged)
        except ModelError as exc:
            raise ModelError(f"{model_path}: cannot add a floor, light and sky for the video: {exc}") from None
