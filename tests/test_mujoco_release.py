"""What depends on the MuJoCo release and on the Python version, stated per release.

Oracles: a torque-free tumbling body, whose exact attitude is the limit h -> 0 of any consistent integrator
and whose rotation-axis drift gives the second Magnus term in closed form; the metadata pip installed
(dm-control asks for one MuJoCo); the supported range as pyproject.toml, the Makefile and the running
interpreter each state it.
"""
from __future__ import annotations

import importlib.metadata as md
import itertools
import math
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest
from packaging.requirements import Requirement
from packaging.specifiers import SpecifierSet
from packaging.version import Version

from mjquad import DEFAULT_MODEL
from mjquad.verify import crosscheck

ROOT = Path(__file__).resolve().parent.parent
MUJOCO = Version(mujoco.__version__)

# --- MuJoCo's RK4 on a free body ---------------------------------------------------------------------------
TUMBLER = """<mujoco><option gravity="0 0 0" integrator="RK4" timestep="{h}"/>
<worldbody><body><freejoint/><inertial pos="0 0 0" mass="1" diaginertia="1 2 3"/></body></worldbody></mujoco>"""
W0 = (3.0, 0.5, 2.0)  # rad/s, body frame: near the unstable middle axis, so the rotation axis turns quickly
T = 1.0  # s


def _tumble(h: float) -> tuple[np.ndarray, float]:
    """(final quaternion, int |w x dw/dt| dt in rad/s^2 * s) of the tumbler after T at RK4 step h."""
    m = mujoco.MjModel.from_xml_string(TUMBLER.format(h=h))
    d = mujoco.MjData(m)
    d.qvel[3:] = W0
    turn = 0.0
    for _ in range(round(T / h)):
        mujoco.mj_forward(m, d)
        turn += float(np.linalg.norm(np.cross(d.qvel[3:], d.qacc[3:]))) * h  # body-frame w and dw/dt
        mujoco.mj_step(m, d)
    return d.qpos[3:7].copy(), turn


def _angle_between(qa: np.ndarray, qb: np.ndarray) -> float:
    """Rotation angle from qb to qa, rad."""
    v = np.zeros(3)
    mujoco.mju_subQuat(v, qa, qb)
    return float(np.linalg.norm(v))


@pytest.fixture(scope="module")
def tumbles():
    hs = (0.02, 0.01, 0.005)
    ref, _ = _tumble(hs[0] / 64)
    runs = {h: _tumble(h) for h in hs}
    return {h: (_angle_between(q, ref), turn) for h, (q, turn) in runs.items()}


def test_rk4_attitude_order_is_the_one_crosscheck_assumes_for_this_release(tumbles):
    """crosscheck.MUJOCO_RK4_ORDER (2 before MuJoCo 4, 4 from 4.0.1) is what the error does when h halves
    (measured: 2.00 on 3.17.0, 4.0 on 4.0.1)."""
    errs = [tumbles[h][0] for h in sorted(tumbles, reverse=True)]
    orders = [math.log2(a / b) for a, b in itertools.pairwise(errs)]
    assert all(abs(p - crosscheck.MUJOCO_RK4_ORDER) < 0.3 for p in orders), (MUJOCO, errs, orders)


def test_rk4_attitude_error_is_the_dropped_magnus_term_before_mujoco_4(tumbles):
    """MuJoCo 3 takes one exponential map of the RK4-weighted angular velocity per step and so drops the
    second Magnus term, h^3/12 |w x dw/dt| a step: the attitude is off by up to (h^2/12) int |w x dw/dt| dt,
    and by a good part of it (measured 0.53 of it on 3.17.0). MuJoCo 4.0.1 keeps that term: its error is far
    below (4.3e-5 of it)."""
    h = 0.01
    err, turn = tumbles[h]
    bound = h * h / 12 * turn
    if MUJOCO < Version("4"):
        assert 0.25 * bound < err <= bound, (MUJOCO, err, bound)
    else:
        assert err < 1e-3 * bound, (MUJOCO, err, bound)


# --- the installed pair ------------------------------------------------------------------------------------
def _requirements(dist: str) -> list[Requirement]:
    return [Requirement(r) for r in md.requires(dist) or [] if "extra ==" not in r]


def test_dm_control_is_the_release_that_asks_for_the_installed_mujoco():
    """pyproject.toml (or the Makefile's --no-deps install on 3.13) pairs each MuJoCo with the dm-control
    that asks for it: dm-control 1.0.53 asks for mujoco>=4.1 and fails on 4.0.1."""
    (req,) = [r for r in _requirements("dm-control") if r.name == "mujoco"]
    assert MUJOCO in req.specifier, (req, MUJOCO)
    floor = Version(re.search(r">=\s*([\d.]+)", str(req.specifier)).group(1))
    assert floor.release[:2] == MUJOCO.release[:2], (req, MUJOCO)


def test_every_dm_control_dependency_but_labmaze_is_installed():
    """On 3.13 dm-control comes without its dependencies: pyproject.toml must list the others itself."""
    missing = []
    for r in _requirements("dm-control"):
        if r.name == "labmaze" and sys.version_info >= (3, 13):
            continue
        try:
            version = md.version(r.name)
        except md.PackageNotFoundError:
            missing.append(str(r))
            continue
        assert r.specifier.contains(version, prereleases=True), (r, version)
    assert not missing, missing


def test_dm_control_loads_and_steps_the_vehicle():
    from dm_control import mujoco as dm_mujoco
    from dm_control import suite  # noqa: F401  (imports without labmaze)
    from dm_control.rl import control  # noqa: F401

    physics = dm_mujoco.Physics.from_xml_path(str(DEFAULT_MODEL))
    physics.step()
    assert physics.data.time == pytest.approx(physics.model.opt.timestep)
    assert physics.named.data.qpos["root"].shape == (7,)


# --- the supported Pythons ---------------------------------------------------------------------------------
def _makefile_var(name: str) -> str:
    m = re.search(rf"^{name} := (.*)$", (ROOT / "Makefile").read_text(), flags=re.MULTILINE)
    assert m, name
    return m.group(1).strip()


def _pyproject() -> str:
    return (ROOT / "pyproject.toml").read_text()


def test_the_makefile_pyproject_and_this_interpreter_agree_on_the_range():
    supported = _makefile_var("SUPPORTED").split()
    spec = SpecifierSet(re.search(r'^requires-python = "([^"]+)"', _pyproject(), flags=re.MULTILINE).group(1))
    assert [f"3.{n}" for n in range(6, 20) if f"3.{n}" in spec] == supported
    assert re.findall(r"Programming Language :: Python :: (3\.\d+)", _pyproject()) == supported
    assert "{}.{}".format(*sys.version_info[:2]) in supported
    assert _makefile_var("SUPPORTED_TEXT") == ", ".join(supported[:-1]) + " and " + supported[-1]


def test_the_no_deps_dm_control_is_the_one_pyproject_pins_for_the_same_mujoco():
    pins = dict(re.findall(r'"dm-control==([\d.]+); (python_version[^"]*)"', _pyproject()))
    assert _makefile_var("DM_CONTROL") in pins
    assert _makefile_var("DM_CONTROL_NO_DEPS").split() == ["3.13"]


@pytest.mark.parametrize("fake", ["3.9", "3.14", None])
def test_make_refuses_an_unsupported_python_in_one_line_before_making_anything(tmp_path, fake):
    if shutil.which("make") is None:
        pytest.skip("no make on this machine")
    for name in ("Makefile", "pyproject.toml"):
        shutil.copy(ROOT / name, tmp_path / name)
    python = tmp_path / "fakepython"
    if fake is not None:  # answers the Makefile's version question like an interpreter of that version
        python.write_text(f"#!/bin/sh\necho {fake}\n")
        python.chmod(0o755)
    # as from a shell, not from inside `make test` (whose MAKEFLAGS and MAKELEVEL would reach this make)
    env = {k: v for k, v in os.environ.items() if not k.startswith("MAKE") and k not in ("MFLAGS", "PYTHON")}
    run = subprocess.run(["make", "test", f"PYTHON={python}"], cwd=tmp_path, env=env, capture_output=True,
                         text=True, timeout=60, check=False)
    lines = (run.stdout + run.stderr).strip().splitlines()
    assert run.returncode != 0 and len(lines) == 1, lines
    assert "3.10, 3.11, 3.12 and 3.13" in lines[0] and "PYTHON=" in lines[0]
    assert (fake or "does not run as a Python interpreter") in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["Makefile", "pyproject.toml"]
                                                                + (["fakepython"] if fake else []))
