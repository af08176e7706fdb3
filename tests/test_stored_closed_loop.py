"""The committed closed-loop report (docs/results/closed_loop, made by the command its provenance names) and the
Crazyflie firmware guide's tables that quote it: every number of the guide's closed-loop table and cf-pid
replay table is the stored one, so the guide cannot drift from the report."""
from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
STORED = json.loads((ROOT / "docs" / "results" / "closed_loop" / "validation.json").read_text())
GUIDE = (ROOT / "docs" / "guide" / "crazyflie_firmware.md").read_text()


def _ratios(s: dict) -> str:
    """'median (min-max)' as the guide writes it, or the one value of a single flight."""
    if s["flights"] == 1:
        return f"{s['ratio_median']:.2f}"
    return f"{s['ratio_median']:.2f} ({s['ratio_min']:.2f}-{s['ratio_max']:.2f})"


@pytest.mark.parametrize("key", sorted(STORED["closed_loop"]["types"]))
def test_the_guides_closed_loop_row_is_the_stored_one(key):
    s = STORED["closed_loop"]["types"][key]
    controller, trajectory = key.split(":")
    m, b = s["model"], s["baseline"]
    row = (f"| {controller}: {trajectory.replace('_', ' ')} | {m['flights']} | {m['failed']} | {_ratios(m)} | "
           f"{'yes' if m['all_in_band'] else 'no'} | {_ratios(b)} |")
    assert row in GUIDE, row


def test_the_guides_replay_rows_are_the_stored_ones():
    out = STORED["controller_replay"]["outputs"]
    names = {"roll": "desired roll", "pitch": "desired pitch", "thrust": "thrust command",
             **{f"m{i}": f"motor PWM M{i}" for i in range(1, 5)}}
    for key, label in names.items():
        o = out[key]
        pattern = (rf"\| {label} \| {o['corr_median']:.3f} \| {o['corr_min']:.3f} \| "
                   rf"{o['flights_corr_at_least_goal']} / {o['flights']} \| [0-9.]+ \|")
        assert re.search(pattern, GUIDE), pattern


def test_the_stored_report_names_its_command_and_is_the_shipped_model():
    prov = STORED["provenance"]
    assert "--closed-loop" in prov["command"] and "--controller-replay" in prov["command"]
    assert not prov["git_commit"].endswith("-dirty")
    import hashlib
    sha = hashlib.sha256((ROOT / "assets" / "crazyflie21.xml").read_bytes()).hexdigest()
    assert prov["model_sha256"] == sha
