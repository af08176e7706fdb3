"""The cross-check on other vehicles (--model): inputs stay inside the model's control range, and a vehicle
that cannot hover within it is reported as infeasible (exit 2, one line), not as false failures."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from mjquad import DEFAULT_MODEL
from mjquad.errors import ModelError
from mjquad.vehicle.params import QuadParams
from mjquad.verify import crosscheck

ROOT = Path(__file__).resolve().parent.parent


def _airframe_mass(tmp_path: Path, mass: float) -> Path:
    text = DEFAULT_MODEL.read_text()
    old = 'mass="0.63" diaginertia'
    assert text.count(old) == 1
    path = tmp_path / f"airframe_{mass:g}.xml"
    path.write_text(text.replace(old, f'mass="{mass:g}" diaginertia'))
    return path


def test_a_heavier_vehicle_passes_every_case_with_inputs_in_range(tmp_path):
    """Airframe 1.3 kg: hover at 321.6 rad/s, Omega_max 451.4 rad/s; 1.5 x hover would be 482 (clipped by
    MuJoCo, not by the analytic side): the cases keep their inputs at or below Omega_max."""
    path = _airframe_mass(tmp_path, 1.3)
    p = QuadParams.from_mjcf(path)
    assert 1.5 * p.hover_speed > p.omega_max > p.hover_speed        # the trap the issue found
    results = crosscheck.run_all(path)
    bad = [(r.name, crosscheck.ratio(r)) for r in results if not r.passed]
    assert not bad, bad


def test_manoeuvres_are_scaled_into_the_control_range(tmp_path):
    path = _airframe_mass(tmp_path, 2.0)
    ctx = crosscheck._Context(path)
    p = ctx.params
    for man in (crosscheck.SMALL, crosscheck.LARGE):
        fitted = ctx.fit(man)
        speeds = [fitted.speeds(k * 0.001, p.hover_speed) for k in range(1000)]
        assert max(max(s) for s in speeds) <= p.omega_max * (1 + 1e-12)
        assert min(min(s) for s in speeds) >= 0.0
    assert ctx.fit(crosscheck.LARGE) is not crosscheck.LARGE                # LARGE needed scaling here
    lo, hi = ctx.speed_range()
    assert 0 < lo < p.hover_speed < hi <= p.omega_max


def test_an_infeasible_vehicle_is_reported_as_such(tmp_path):
    path = _airframe_mass(tmp_path, 3.15)          # 5 x the airframe: hover 498 rad/s > Omega_max 451 rad/s
    with pytest.raises(ModelError, match="infeasible"):
        crosscheck.run_all(path)
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "crosscheck.py"), "--model", str(path)],
                          capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and "infeasible" in proc.stderr and "Traceback" not in proc.stderr
