"""CI's entry point, .ci/run, run with fake interpreters and a fake make: the whole suite (`make
test`) on the default interpreter and on the oldest and the newest supported Python found, the short flight,
cross-check and comparison on the others, a Python that is not there reported skipped."""
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

PYTHON = """#!/bin/sh
# answers the questions .ci/run asks an interpreter like Python {v}; runs any script as a success
case "$*" in
  *sys.version_info*) echo {v};;
  *importlib.metadata*) echo "mujoco 0.0, dm-control 0.0";;
esac
"""
# logs its arguments; `venv` and `test` make VENV/bin/python from PYTHON; `test` ends like pytest -q
MAKE = """#!/bin/sh
echo "$*" >> "$MAKELOG"
venv=.venv; py=python3
for a in "$@"; do case "$a" in VENV=*) venv=${a#VENV=};; PYTHON=*) py=${a#PYTHON=};; esac; done
mkdir -p "$venv/bin" && cp "$(command -v "$py")" "$venv/bin/python"
[ "$1" = test ] && echo "7 passed in 0.1s"
exit 0
"""


def _run_ci(tmp_path, versions: list[str]) -> tuple[str, list[str]]:
    clone, bin_ = tmp_path / "clone", tmp_path / "bin"
    (clone / ".ci").mkdir(parents=True)
    bin_.mkdir()
    shutil.copy(ROOT / ".ci" / "run", clone / ".ci" / "run")
    shutil.copy(ROOT / "Makefile", clone / "Makefile")
    for name, text in [("make", MAKE), ("python3", PYTHON.format(v="3.11"))] + \
            [(f"python{v}", PYTHON.format(v=v)) for v in versions]:
        (bin_ / name).write_text(text)
        (bin_ / name).chmod(0o755)
    log = tmp_path / "make.log"
    env = {"PATH": f"{bin_}:/usr/bin:/bin", "MAKELOG": str(log), "TMPDIR": str(tmp_path), "HOME": str(tmp_path)}
    run = subprocess.run(["bash", str(clone / ".ci" / "run")], cwd=tmp_path, env=env, capture_output=True,
                         text=True, timeout=60, check=False)
    assert run.returncode == 0, run.stdout + run.stderr
    return run.stdout, log.read_text().splitlines()


@pytest.mark.parametrize("versions,suite,smoke,skipped", [
    (["3.10", "3.12", "3.13"], ["3.10", "3.13"], ["3.12"], []),
    (["3.10", "3.12"], ["3.10", "3.12"], [], ["3.13"]),           # the newest found is 3.12
])
def test_ci_runs_the_whole_suite_on_the_oldest_and_newest_python_and_the_smoke_on_the_others(
        tmp_path, versions, suite, smoke, skipped):
    out, calls = _run_ci(tmp_path, versions)
    assert calls[0] == "test PYTHON=python3"                                 # the default, with .venv
    tested = [c.split("PYTHON=")[1].split()[0] for c in calls[1:] if c.startswith("test ")]
    assert tested == [str(tmp_path / "bin" / f"python{v}") for v in suite]
    installed_only = {c.split("PYTHON=")[1].split()[0] for c in calls if c.startswith("venv ")} - set(tested)
    assert installed_only == {str(tmp_path / "bin" / f"python{v}") for v in smoke}
    summary = out[out.index("=== supported Pythons"):].splitlines()
    assert summary[0].startswith(f"=== supported Pythons: 3.10 3.11 3.12 3.13 (the whole suite on {suite[0]} "
                                 f"and {suite[-1]})")
    for v in suite:
        assert any(s.startswith(f"python {v} (") and "make test in" in s and "7 passed" in s for s in summary), v
    for v in smoke:
        assert any(s.startswith(f"python {v} (") and "compare --quick in" in s for s in summary), v
    for v in skipped:
        assert f"python {v}: skipped (no python{v} on PATH or under pyenv)" in summary
    # the summary is kept in the record, after a header with the date, the commit and the outcome
    record = (tmp_path / ".cache" / "mjquad" / "ci-runs.txt").read_text().splitlines()
    assert record[0].startswith("=== ") and " commit ?: passed in " in record[0]
    assert record[1:] == summary[1:]
