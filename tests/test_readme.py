"""The README's Python examples run as written and fly: the built-in controller and the plain-numpy
controller of the contract section (helix position RMS under 5 cm, every metric of the tracked channels
present), the linear-analysis example (the GA gains' delay margin at the roll hold, below 2 ms), and the
Environments example (the expert's hover episode succeeds)."""
import re
from pathlib import Path

import pytest

BLOCKS = re.findall(r"```python\n(.*?)```", (Path(__file__).resolve().parent.parent / "README.md").read_text(),
                    flags=re.DOTALL)


def test_the_readme_has_both_examples():
    assert len(BLOCKS) >= 2 and any("class CascadedPD" in b for b in BLOCKS)


@pytest.mark.parametrize("i", range(len(BLOCKS)))
def test_readme_python_example_runs(capsys, monkeypatch, i):
    monkeypatch.chdir(Path(__file__).resolve().parent.parent)     # the README's commands run from the clone
    namespace = {}
    exec(compile(BLOCKS[i], f"README.md block {i}", "exec"), namespace)  # noqa: S102 - the README's own code
    if "from mjquad import envs" in BLOCKS[i]:    # the Environments example: the expert's episode, to its end
        assert namespace["ts"].last() and namespace["env"].task.success
        assert namespace["g"].unwrapped.fleet.spec.name == "track-helix" and namespace["v"].num_envs == 64
        return
    if "from mjquad.analysis import linear" in BLOCKS[i]:   # the margins example: the GA gains' roll hold
        margin_ms = float(capsys.readouterr().out.split()[0])   # printed in ms; below the 2 ms that loses it
        assert margin_ms == pytest.approx(namespace["result"]["roll 1 rad"]["delay_margin_s"] * 1e3, abs=0.005)
        assert 0 < margin_ms < 2.0
        return
    status, rms = capsys.readouterr().out.split("#")[0].split()
    assert status == "ok" and float(rms) < 0.05
    log = namespace["log"]
    from mjquad import flight_metrics
    m = flight_metrics(log)["metrics"]
    for ch in ("psi", "z", "x", "y"):
        assert all(v is not None for k, v in m[ch].items() if k in ("ise", "iae", "rms", "max_abs")), (ch, m[ch])
