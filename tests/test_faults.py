"""Faults and bad input: the exit-code contract of every command.

0 ok, 1 flight failed, 2 bad input, 3 outputs not written, 130 SIGINT, 143 SIGTERM; on failure one line on
stderr, no traceback, nothing half-written, no file of an earlier run beside new ones, no process left.
Where the contract is about the process (signals, workers, import-time failures) the tests run the
scripts as subprocesses and send real signals.
"""
import errno
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mjquad.errors import InputError
from mjquad.io import OutputSet, check_writable_folder
from mjquad.sim.loop import control_substeps, suggested_rates

ROOT = Path(__file__).resolve().parent.parent
SCRIPTS = ROOT / "scripts"
#: A folder nobody can write, root included (sysfs refuses new files): chmod 555 does not stop root.
UNWRITABLE = Path("/sys")


def script(name, *args, env=None, **kw):
    e = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    e.update(env or {})
    return subprocess.Popen([sys.executable, str(SCRIPTS / f"{name}.py"), *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=kw.get("cwd", ROOT), env=e,
                            start_new_session=True)


def run_script(name, *args, env=None, timeout=120, cwd=ROOT):
    p = script(name, *args, env=env, cwd=cwd)
    out, err = p.communicate(timeout=timeout)
    return p.returncode, out, err


def one_line(err: str) -> str:
    assert "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


def children(pid: int) -> set[int]:
    """PIDs whose parent is pid (from /proc)."""
    kids = set()
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                kids.add(int(d.name))
    return kids


def _cmdline(pid: int) -> bytes:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return b""


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def wait_until(cond, timeout=60.0, step=0.02):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(step)
    return False


def snapshot(folder: Path) -> dict:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


# --------------------------------------------------------------------------------------- one set of outputs
@pytest.fixture()
def fake_render(monkeypatch):
    """A renderer that writes a small file (the set logic, not the pixels, is under test)."""
    import mjquad.viz.render as render
    calls = []

    def fake(log, path, **kw):
        Path(path).write_bytes(b"video of " + kw.get("label", "").encode())
        calls.append(Path(path))
        return {"path": str(path), "frames": 3, "seconds": 0.1, "bytes": Path(path).stat().st_size}
    monkeypatch.setattr(render, "render_flight", fake)
    return calls


def fly(*args):
    from mjquad.apps.fly import main
    return main([*map(str, args)])


def test_video_that_cannot_be_rendered_leaves_no_stale_video(tmp_path, monkeypatch, fake_render, capsys):
    out = tmp_path / "D"
    assert fly("--scenario", "circle", "--duration", "0.5", "--out", out) == 0
    assert (out / "flight.mp4").read_bytes().startswith(b"video of") and "circle" in (out / "flight.mp4").read_text()
    import mjquad.viz.render as render

    def broken(log, path, **kw):
        raise render.RenderError("cannot create an offscreen OpenGL context (MUJOCO_GL=osmesa)")
    monkeypatch.setattr(render, "render_flight", broken)
    capsys.readouterr()
    assert fly("--scenario", "figure8", "--duration", "0.5", "--out", out) == 3
    line = one_line(capsys.readouterr().err)
    assert "video was not written" in line and "osmesa" in line
    assert sorted(p.name for p in out.iterdir()) == ["flight.npz", "summary.json", "tracking.png"]
    s = json.loads((out / "summary.json").read_text())
    assert s["config"]["scenario"] == "figure8"
    assert s["outputs"]["video"] is None and "osmesa" in s["outputs"]["video_error"]


def test_video_elsewhere_removes_the_earlier_video_of_the_folder(tmp_path, fake_render):
    out = tmp_path / "D"
    assert fly("--scenario", "circle", "--duration", "0.5", "--out", out) == 0
    assert fly("--scenario", "figure8", "--duration", "0.5", "--out", out, "--video", tmp_path / "v" / "f8.mp4") == 0
    assert sorted(p.name for p in out.iterdir()) == ["flight.npz", "summary.json", "tracking.png"]
    assert "figure8" in (tmp_path / "v" / "f8.mp4").read_text()
    assert json.loads((out / "summary.json").read_text())["outputs"]["video"] == str(tmp_path / "v" / "f8.mp4")
    assert fly("--scenario", "hover", "--duration", "0.5", "--out", out, "--no-video") == 0
    assert json.loads((out / "summary.json").read_text())["outputs"]["video_skipped"] == "--no-video"


def test_full_disk_mid_run_is_exit_3_and_the_earlier_set_stays(tmp_path, monkeypatch, capsys):
    out = tmp_path / "D"
    assert fly("--scenario", "circle", "--duration", "0.5", "--out", out, "--no-video") == 0
    before = snapshot(out)
    import mjquad.apps.fly as fly_app

    def full(*a, **k):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    monkeypatch.setattr(fly_app.np, "savez_compressed", full)
    capsys.readouterr()
    assert fly("--scenario", "figure8", "--duration", "0.5", "--out", out, "--no-video") == 3
    line = one_line(capsys.readouterr().err)
    assert "flight.npz" in line and "No space left" in line
    assert snapshot(out) == before            # untouched, and no temporary file left beside it
    assert fly("--scenario", "figure8", "--duration", "0.5", "--out", tmp_path / "new" / "deep", "--no-video") == 3
    assert not (tmp_path / "new").exists()    # the folders made for the failed set are gone again


def test_output_set_commits_together_and_discards_on_interrupt(tmp_path):
    (tmp_path / "index.json").write_text("old index")
    (tmp_path / "stale.bin").write_text("old")
    with pytest.raises(KeyboardInterrupt), OutputSet() as s:
        s.stage(tmp_path / "data.bin", lambda p: Path(p).write_text("new"))

        def interrupted(p):
            Path(p).write_text("half")
            raise KeyboardInterrupt
        s.stage(tmp_path / "index.json", interrupted, index=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["index.json", "stale.bin"]
    assert (tmp_path / "index.json").read_text() == "old index"
    with OutputSet() as s:
        s.stage(tmp_path / "data.bin", lambda p: Path(p).write_text("new"))
        s.stage(tmp_path / "index.json", lambda p: Path(p).write_text("new index"), index=True)
        assert s.commit(remove=[tmp_path / "stale.bin", tmp_path / "data.bin"]) == [
            tmp_path / "data.bin", tmp_path / "index.json"]
    assert snapshot(tmp_path) == {"data.bin": b"new", "index.json": b"new index"}


def test_commits_into_one_folder_are_serialised(tmp_path):
    """Two runs writing one --out at once: a commit waits for the folder's lock, so the folder ends up
    holding one whole set (data and index from the same run), never a mix."""
    import threading

    from mjquad.io import folder_lock

    def stage(s, tag):
        s.stage(tmp_path / "data.bin", lambda p: Path(p).write_text(f"data {tag}"))
        s.stage(tmp_path / "index.json", lambda p: Path(p).write_text(f"index {tag}"), index=True)

    with OutputSet() as a, OutputSet() as b:
        stage(a, "A")
        stage(b, "B")
        with folder_lock(tmp_path):                     # as another process committing into the folder
            t = threading.Thread(target=a.commit)
            t.start()
            t.join(0.5)
            assert t.is_alive()                         # A waits for the lock...
            assert not (tmp_path / "data.bin").exists() and not (tmp_path / "index.json").exists()
        t.join(10)
        assert not t.is_alive()
        placed = {k: v for k, v in snapshot(tmp_path).items() if not k.startswith(".")}   # B is still staged
        assert placed == {"data.bin": b"data A", "index.json": b"index A"}
        b.commit()                                      # ... and a later commit replaces the whole set
    assert snapshot(tmp_path) == {"data.bin": b"data B", "index.json": b"index B"}


def test_concurrent_flights_into_one_out_leave_one_consistent_set(tmp_path):
    out = tmp_path / "D"
    procs = [script("fly", "--scenario", scen, "--duration", "0.5", "--out", out, "--no-video")
             for scen in ("hover", "circle", "hover", "circle")]
    for p in procs:
        _, err = p.communicate(timeout=120)
        assert p.returncode == 0, err
    summary = json.loads((out / "summary.json").read_text())
    with np.load(out / "flight.npz") as log:
        assert str(log["scenario"]) == summary["config"]["scenario"]    # the same run's data and index
    assert sorted(f.name for f in out.iterdir()) == ["flight.npz", "summary.json", "tracking.png"]


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_while_rendering_keeps_the_earlier_set_and_leaves_no_process(tmp_path, sig, code):
    out = tmp_path / "D"
    out.mkdir()
    (out / "summary.json").write_text('{"scenario": "circle"}')
    (out / "flight.mp4").write_bytes(b"the circle's video")
    before = snapshot(out)
    p = script("fly", "--scenario", "helix", "--duration", "120", "--out", out, "--width", "160", "--height", "120")
    try:
        def encoders():                              # ffmpeg children (not a short-lived probe) with output
            kids = {k for k in children(p.pid) if b"ffmpeg" in _cmdline(k)}
            written = any(".tmp.mp4" in f.name and f.stat().st_size > 0 for f in out.iterdir())
            return kids if written else set()
        assert wait_until(encoders, timeout=60), "never rendered"
        kids = children(p.pid)                       # ffmpeg, encoding
        assert kids
        if sig == signal.SIGINT:
            os.killpg(p.pid, sig)                    # as Ctrl-C: the whole process group
        else:
            p.send_signal(sig)                       # as kill PID: the parent alone
        _, err = p.communicate(timeout=30)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert p.returncode == code, err
    assert one_line(err) == f"fly.py: interrupted by {signal.Signals(sig).name}; nothing half-written"
    assert snapshot(out) == before
    assert wait_until(lambda: not any(alive(k) for k in kids), timeout=10)


def test_sigint_while_importing_or_flying_is_one_line(tmp_path):
    out = tmp_path / "D"
    for delay in (0.3, 2.5):      # during the imports (MuJoCo, numba), then flying or writing
        p = script("fly", "--scenario", "helix", "--duration", "300", "--out", out, "--no-video")
        time.sleep(delay)
        os.killpg(p.pid, signal.SIGINT)
        _, err = p.communicate(timeout=60)
        assert p.returncode == 130, err
        assert one_line(err).startswith("fly.py: interrupted by SIGINT")
        assert not out.exists()


# ------------------------------------------------------------------------------------ signals and workers
def _tune_args(out, *extra):
    return ("--plant", "analytic", "--population", "4", "--generations", "100000", "--horizon", "0.2",
            "--workers", "2", "--out", out, "--no-progress", *extra)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_tune_workers_exit_with_the_parent_and_the_checkpoint_stays_valid(tmp_path, sig):
    from mjquad.tuning.ga import checkpoint_path, load_checkpoint
    out = tmp_path / "ga.json"
    ckpt = checkpoint_path(out)
    p = script("tune", *_tune_args(out))
    try:
        assert wait_until(lambda: ckpt.exists() and load_checkpoint(ckpt)[0].generation >= 2, timeout=90)
        workers = children(p.pid)
        assert len(workers) >= 2, workers
        p.send_signal(sig)                           # the parent alone (kill PID), not its group
        _, err = p.communicate(timeout=30)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    if sig == signal.SIGTERM:
        assert p.returncode == 143, err
        line = one_line(err)
        assert "interrupted by SIGTERM" in line and "checkpoint saved" in line and "--resume" in line
    else:
        assert p.returncode == -signal.SIGKILL
    assert wait_until(lambda: not any(alive(w) for w in workers), timeout=10), "a worker outlived the GA"
    state = load_checkpoint(ckpt)[0]                 # valid JSON of a whole generation
    assert state.generation >= 2 and not out.exists()


# ---------------------------------------------------------------------------- one line instead of tracebacks
def test_import_time_and_worker_failures_are_one_line(tmp_path):
    from mjquad.tuning.ga import checkpoint_path
    code, _, err = run_script("fly", "--no-video", "--out", tmp_path / "o", env={"MUJOCO_GL": "bogus"})
    assert code == 2 and "MUJOCO_GL='bogus'" in one_line(err) and not (tmp_path / "o").exists()
    code, _, err = run_script("compare", "--quick", "--out", tmp_path / "c", env={"MUJOCO_GL": "bogus"})
    assert code == 2 and "MUJOCO_GL" in one_line(err)
    out = tmp_path / "ga.json"
    assert run_script("tune", *_tune_args(out)[:5], "1", *_tune_args(out)[6:])[0] == 0
    ck = checkpoint_path(out)
    d = json.loads(ck.read_text())
    d["population"][1][3] = float("nan")
    ck.write_text(json.dumps(d))
    code, _, err = run_script("tune", *_tune_args(out, "--resume"))
    assert code == 2 and "genes must be finite" in one_line(err)
    ck.write_text("[1, 2]")
    code, _, err = run_script("tune", *_tune_args(out, "--resume"))
    assert code == 2 and "unreadable" in one_line(err)


def _main(name):
    import importlib
    return importlib.import_module(f"mjquad.apps.{name}").main


@pytest.mark.parametrize("name, args, words", [
    ("compare", ["--quick", "--seed", "-1"], "[0, 2^32)"),
    ("tune", ["--out", "{file}/ga.json"], "is a file, not a folder"),
    ("tune", ["--out", f"{UNWRITABLE}/ga.json"], "not writable"),
    ("crosscheck", ["--json", f"{UNWRITABLE}/cc.json"], "not writable"),
    ("crosscheck", ["--json", "{file}/cc.json"], "is a file, not a folder"),
    ("bench", ["--json", f"{UNWRITABLE}/b.json", "--only", "fuzzy"], "not writable"),
    ("render", ["{tmp}/none.npz", f"{UNWRITABLE}/v.mp4"], "does not exist"),
])
def test_unwritable_outputs_and_bad_seeds_are_refused_before_work(tmp_path, capsys, monkeypatch, name, args,
                                                                 words):
    (tmp_path / "file").write_text("a regular file")
    args = [a.format(file=tmp_path / "file", tmp=tmp_path) for a in args]
    import mjquad.tuning.ga as ga
    import mjquad.verify.crosscheck as cc
    from mjquad import bench

    def no_work(*a, **k):
        raise AssertionError("the work started before the output was checked")
    monkeypatch.setattr(ga, "run_ga", no_work)
    monkeypatch.setattr(cc, "run_all", no_work)
    monkeypatch.setitem(bench.SECTIONS, "fuzzy", no_work)
    try:
        code = _main(name)(args)
    except SystemExit as e:       # argparse's own one-line error
        code = e.code
    assert code == 2
    assert words in one_line(capsys.readouterr().err)


# ----------------------------------------------------------------------------------------- wrong acceptance
@pytest.mark.parametrize("name", ["fly", "tune", "compare"])
@pytest.mark.parametrize("seed, ok", [("-1", False), ("4294967296", False), ("1.5", False), ("4294967295", True)])
def test_one_seed_rule_for_every_command(name, seed, ok, capsys):
    from mjquad.apps.cli import seed_arg
    from mjquad.errors import check_seed
    if ok:
        assert seed_arg(seed) == check_seed(int(seed)) == int(seed)
        return
    with pytest.raises(SystemExit) as e:
        _main(name)(["--seed", seed, "--out", "/nonexistent/never-written"])
    assert e.value.code == 2 and "--seed" in one_line(capsys.readouterr().err)
    with pytest.raises(InputError, match=r"\[0, 2\^32\)"):
        check_seed(float(seed) if "." in seed else int(seed))


def test_library_configs_use_the_same_seed_rule():
    from mjquad.study.study import StudyConfig
    from mjquad.tuning.ga import GAConfig
    for bad in (-1, 2 ** 32, True, 1.0):
        with pytest.raises(InputError, match="seed"):
            GAConfig(seed=bad)
        with pytest.raises(InputError, match="seed"):
            StudyConfig(k=(1.0,) * 8, seed=bad)


@pytest.mark.parametrize("name, args", [
    ("fly", ["--out", ""]), ("fly", ["--video", ""]), ("compare", ["--out", ""]), ("tune", ["--out", ""]),
    ("crosscheck", ["--json", ""]), ("bench", ["--json", ""]),
])
def test_empty_output_paths_are_refused(tmp_path, monkeypatch, capsys, name, args):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as e:
        _main(name)(args)
    assert e.value.code == 2 and "must not be empty" in one_line(capsys.readouterr().err)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("option", ["--gains", "--robust-gains", "--ibs-gains"])
def test_compare_refuses_an_empty_gains_path_by_its_option(tmp_path, monkeypatch, capsys, option):
    """An empty gains path is not the current folder ('.' is a directory): the option is named."""
    monkeypatch.chdir(tmp_path)
    assert _main("compare")([option, "", "--quick", "--out", str(tmp_path / "c")]) == 2
    line = one_line(capsys.readouterr().err)
    assert line.startswith(f"compare.py: error: {option} must name a gains file") and "'.'" not in line
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("args, words", [
    (["--ideal", "--control-rate", "250"], "--ideal is the paper's plant"),
    (["--duration", "0.001"], "shorter than one control period"),
    (["--gains", "{true}"], "not true/false"),
    (["--gains", "{tmp}"], "is a directory"),
    (["--gains", "{tmp}/missing.json"], "does not exist"),
    (["--model", "{tmp}"], "is a directory"),
    (["--model", "{tmp}/missing.xml"], "does not exist"),
    (["--out", "{true}"], "--out"),
])
def test_fly_refuses_what_it_used_to_accept_and_names_the_real_problem(tmp_path, capsys, args, words):
    true = tmp_path / "true.json"
    true.write_text(json.dumps({"k": [True, 1, 1, 1, 1, 1, 1, 1]}))
    args = [a.format(true=true, tmp=tmp_path) for a in args]
    out = ["--out", str(tmp_path / "o")] if "--out" not in args else []
    assert fly(*args, *out, "--no-video") == 2
    line = one_line(capsys.readouterr().err)
    assert words in line
    if args[0] == "--out":
        assert "is a file, not a folder" in line and "video" not in line
    assert not (tmp_path / "o").exists()


def test_ideal_at_the_physics_rate_is_still_the_ideal_plant(tmp_path):
    assert fly("--ideal", "--control-rate", "1000", "--duration", "0.2", "--out", tmp_path / "o", "--no-video") == 0
    conf = json.loads((tmp_path / "o" / "summary.json").read_text())["config"]
    assert conf["ideal"] is True and conf["control_rate_hz"] == 1000.0


@pytest.mark.parametrize("dt", [0.001, 0.003, 0.0007, 0.002, 1 / 600, 3e-5])
def test_suggested_control_rates_pass_the_check_that_suggests_them(dt):
    rates = suggested_rates(dt)
    assert len(rates) == 3
    assert [control_substeps(dt, float(r)) for r in rates] == sorted({control_substeps(dt, float(r)) for r in rates})
    with pytest.raises(InputError) as e:
        control_substeps(dt, 0.77 / dt)
    shown = str(e.value).split("e.g. ")[1].split(" Hz")[0].split(", ")
    assert shown == rates


def test_tune_does_not_overwrite_another_runs_checkpoint(tmp_path, capsys):
    from mjquad.tuning.ga import checkpoint_path
    out = tmp_path / "ga.json"
    args = ["--plant", "analytic", "--population", "4", "--generations", "1", "--horizon", "0.2", "--workers", "1",
            "--out", str(out), "--no-progress"]
    tune = _main("tune")
    assert tune(args) == 0
    before = checkpoint_path(out).read_bytes()
    capsys.readouterr()
    assert tune([*args, "--seed", "5"]) == 2
    assert "--overwrite" in one_line(capsys.readouterr().err)
    assert checkpoint_path(out).read_bytes() == before
    assert tune([*args, "--seed", "5", "--overwrite"]) == 0
    assert json.loads(checkpoint_path(out).read_text())["config"]["seed"] == 5


# ------------------------------------------------------------------------------------------------ messages, modes
def test_check_writable_folder_names_the_file_in_the_way(tmp_path):
    (tmp_path / "f").write_text("x")
    with pytest.raises(InputError, match="'.*f' is a file, not a folder"):
        check_writable_folder(tmp_path / "f" / "sub", "--out")
    with pytest.raises(InputError, match="not writable"):
        check_writable_folder(UNWRITABLE / "sub", "--out")


@pytest.mark.parametrize("mask, mode", [(0o022, 0o644), (0o077, 0o600)])
def test_every_output_follows_the_umask(tmp_path, fake_render, mask, mode, monkeypatch):
    from mjquad.tuning.ga import checkpoint_path, convergence_path
    from mjquad.verify import crosscheck
    # the cross-check's JSON is written the same whatever its cases found: one case stands in for its run
    monkeypatch.setattr(crosscheck, "run_all", lambda model=None: [crosscheck.CaseResult("fine", 0.5, 1.0, "m", True, "")])
    old = os.umask(mask)
    try:
        assert fly("--duration", "0.2", "--out", tmp_path / "fly") == 0
        out = tmp_path / "tune" / "ga.json"
        assert _main("tune")(["--plant", "analytic", "--population", "4", "--generations", "1", "--horizon",
                              "0.2", "--workers", "1", "--out", str(out), "--no-progress"]) == 0
        assert _main("crosscheck")(["--json", str(tmp_path / "cc.json")]) == 0
    finally:
        os.umask(old)
    files = [*(tmp_path / "fly").iterdir(), out, checkpoint_path(out), convergence_path(out), tmp_path / "cc.json"]
    assert len(files) == 8
    assert {f.name: oct(f.stat().st_mode & 0o777) for f in files} == {f.name: oct(mode) for f in files}


def test_gains_true_is_not_a_gain():
    from mjquad.controllers.gains import check_gains
    for bad in ([True] * 8, [1, 1, 1, 1, 1, 1, 1, "2"], np.ones(8, dtype=bool)):
        with pytest.raises(InputError, match="true/false"):
            check_gains(bad, 8, "k")
    assert check_gains(np.arange(1, 9), 8, "k").dtype == float


def test_interrupted_dask_client_cancels_its_tasks_on_the_cluster():
    distributed = pytest.importorskip("distributed")
    from mjquad.tuning.executor import make_executor
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None,
                                  silence_logs=40) as cluster, distributed.Client(cluster.scheduler_address) as watch:
        with pytest.raises(KeyboardInterrupt), make_executor(scheduler=cluster.scheduler_address) as ex:
            ex.submit(time.sleep, 6)
            assert wait_until(lambda: any(watch.processing().values()), timeout=20)
            raise KeyboardInterrupt
        # cancelled at once: without the cancel the task would be processing for 6 s
        assert wait_until(lambda: not any(watch.processing().values()), timeout=3), watch.processing()


@pytest.mark.parametrize("args", [("--gusts", "3:1e308:1"), ("--mass-scale", "1e-300")])
def test_a_flight_mujoco_resets_exits_1_diverged(args, tmp_path, monkeypatch):
    """Absurd values: a 1e308 N gust, or a vehicle of 1e-300 of its mass, makes MuJoCo reset its data
    (its bad-acceleration warning). Both are now bad input (exit 2, nothing written); with the options'
    bounds lifted, fly.py reports such a flight diverged with MuJoCo's warning and exits 1."""
    from mjquad.apps.fly import main
    from mjquad.plant import conditions
    monkeypatch.chdir(tmp_path)       # MuJoCo appends its warning to MUJOCO_LOG.TXT in the working folder
    assert main(["--duration", "1", "--no-video", "--out", str(tmp_path / "refused"), *args]) == 2
    assert not (tmp_path / "refused").exists()
    monkeypatch.setattr(conditions, "SCALE_BOUNDS", (0.0, np.inf))
    monkeypatch.setattr(conditions, "MAX_GUST_PEAK", np.inf)
    code = main(["--duration", "1", "--no-video", "--out", str(tmp_path / "run"), *args])
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert code == 1 and s["status"] == "diverged", s["reason"]
    assert s["reason"].startswith("MuJoCo's mjWARN_BADQACC warning (NaN, Inf or huge value in QACC at DOF ")
    assert " at t = " in s["reason"] and s["duration_s"] < 0.01


# ------------------------------------------------------------------------------------- integral gains files
def test_integral_gains_files_are_for_integral_backstepping_and_malformed_ones_are_bad_input(tmp_path, capsys):
    out = tmp_path / "D"
    ibs = ROOT / "assets" / "gains" / "ibs_robust.json"
    assert fly("--gains", ibs, "--duration", "0.1", "--out", out, "--no-video") == 2   # backstepping: ki dropped?
    assert "--controller integral-backstepping" in one_line(capsys.readouterr().err)
    k = json.loads(ibs.read_text())["k"]
    for bad in ([[1.0], 1, 1, 1, 0.5, 0.5], [1, 1, 1], [1, 1, 1, 1, 1, float("nan")]):
        f = tmp_path / "bad.json"
        f.write_text(json.dumps({"k": k, "integral_gains": bad}))
        assert fly("--controller", "integral-backstepping", "--gains", f, "--out", out, "--no-video") == 2
        assert "integral_gains" in one_line(capsys.readouterr().err)
    f.write_text(json.dumps({"k": k, "integral_gains": [1, 1, 1, 1, 0.5, 0.5], "integral_rates": [1, 2]}))
    assert fly("--controller", "integral-backstepping", "--gains", f, "--out", out, "--no-video") == 2
    assert "integral_rates" in one_line(capsys.readouterr().err)
    assert not out.exists()
    assert fly("--controller", "integral-backstepping", "--gains", ibs, "--duration", "0.1", "--out", out,
               "--no-video") == 0
    flown = json.loads((out / "summary.json").read_text())["config"]["integral_gains"]
    assert flown == json.loads(ibs.read_text())["integral_gains"]       # the ki flown are recorded


def test_a_failed_flight_says_so_in_one_line_on_stderr_and_writes_its_outputs(tmp_path):
    out = tmp_path / "D"
    code, _, err = run_script("fly", "--gains", ROOT / "assets" / "gains" / "ga.json", "--scenario", "step-roll",
                              "--delay", "0.002", "--out", out, "--no-video")
    assert code == 1
    line = one_line(err)
    assert line.startswith("fly.py: the flight diverged: ") and str(out) in line
    assert json.loads((out / "summary.json").read_text())["status"] == "diverged"


def test_a_reader_that_goes_away_does_not_stop_the_run(tmp_path):
    """`fly.py | head -1`: stdout's reader closes; the flight still writes its set, exits 0, no traceback."""
    out = tmp_path / "D"
    p = script("fly", "--scenario", "hover", "--duration", "0.5", "--out", out, "--no-video")
    p.stdout.close()                                   # the reader is gone before the first line
    err = p.stderr.read()
    p.wait(timeout=120)
    assert p.returncode == 0, err
    assert "Traceback" not in err and err.strip() == ""
    assert sorted(f.name for f in out.iterdir()) == ["flight.npz", "summary.json", "tracking.png"]


# ----------------------------------------- a full stdout, integral gains for compare, gains too large to fly
def test_a_full_stdout_is_exit_3_in_one_line(tmp_path):
    """`fly.py > /dev/full`: the report cannot be written; exit 3 with one line, no traceback, nothing
    half-written (the flight's set is not committed)."""
    out = tmp_path / "D"
    with open("/dev/full", "w") as full:
        p = subprocess.run([sys.executable, str(SCRIPTS / "fly.py"), "--scenario", "hover", "--duration",
                            "0.5", "--no-video", "--out", str(out)], stdout=full, stderr=subprocess.PIPE,
                           text=True, timeout=120, cwd=ROOT)
    assert p.returncode == 3, p.stderr
    assert one_line(p.stderr).startswith("fly.py: error: the report could not be written to stdout")
    assert not out.exists()


def test_compare_refuses_integral_gains_as_back_stepping_gains(tmp_path, capsys):
    ibs = str(ROOT / "assets" / "gains" / "ibs_robust.json")
    for option in ("--gains", "--robust-gains"):
        assert _main("compare")([option, ibs, "--quick", "--out", str(tmp_path / "c")]) == 2
        assert "--ibs-gains" in one_line(capsys.readouterr().err)
    assert not (tmp_path / "c").exists()


def test_gains_too_large_to_fly_are_bad_input(tmp_path, capsys):
    """k = 1e300 made every command inf * 0 = NaN (the vehicle fell on the compiled paths); refused at load."""
    f = tmp_path / "k.json"
    f.write_text(json.dumps({"k": [1e300] + [1.0] * 7}))
    assert fly("--gains", f, "--duration", "0.1", "--out", tmp_path / "D", "--no-video") == 2
    assert "at most 1e+06" in one_line(capsys.readouterr().err)


# ------------------------------------------------------------ --out links, video sizes, checkpoints in the way
@pytest.mark.parametrize("name", ["fly", "compare", "evaluate_policy"])
@pytest.mark.parametrize("link", ["loop", "loop/sub", "dangling"])
def test_out_through_a_broken_symlink_is_bad_input_before_work(tmp_path, monkeypatch, capsys, name, link):
    """--out that is (or passes through) a symbolic link loop, or a link to nothing: exit 2 naming the link,
    before any work (not exit 3 after the flight: 'cannot make folder ... File exists')."""
    monkeypatch.chdir(tmp_path)
    os.symlink("b", "a")
    os.symlink("a", "b")
    os.symlink("a", "loop")
    os.symlink(str(tmp_path / "nowhere" / "dir"), "dangling")
    args = {"fly": ["--no-video", "--duration", "0.1"], "compare": ["--quick", "--no-video"],
            "evaluate_policy": ["--episodes", "1", "--no-video"]}[name]
    assert _main(name)([*args, "--out", link]) == 2
    line = one_line(capsys.readouterr().err)
    assert ("loops" in line) if link != "dangling" else "which does not exist" in line, line
    assert not (tmp_path / "nowhere").exists()


@pytest.mark.parametrize("name", ["fly", "evaluate_policy"])
@pytest.mark.parametrize("bad", [["--width", "0"], ["--height", "33"], ["--fps", "0"]])
def test_bad_video_sizes_are_refused_with_no_video_too(tmp_path, capsys, name, bad):
    args = {"fly": ["--duration", "0.1"], "evaluate_policy": ["--episodes", "1"]}[name]
    assert _main(name)([*args, "--no-video", *bad, "--out", str(tmp_path / "o")]) == 2
    assert bad[0][2:] in one_line(capsys.readouterr().err)
    assert not (tmp_path / "o").exists()


def test_tune_refuses_a_checkpoint_in_the_way_before_its_progress_bar(tmp_path, capsys):
    """The refusal is the only line on stderr (it comes before the progress bar's first frame), and so is
    --resume's refusal of a checkpoint it cannot read."""
    from mjquad.tuning.ga import checkpoint_path
    out = tmp_path / "ga.json"
    checkpoint_path(out).write_text("{}")
    args = ["--plant", "analytic", "--population", "4", "--generations", "1", "--workers", "1", "--out", str(out)]
    assert _main("tune")(args) == 2
    assert "is in the way" in one_line(capsys.readouterr().err)
    assert _main("tune")([*args, "--resume"]) == 2
    assert "GA" not in one_line(capsys.readouterr().err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ga.ckpt.json"]


STAGE_AND_WAIT = """
import os, signal, sys
from pathlib import Path
from mjquad.io import OutputSet
out = Path(sys.argv[1])
with OutputSet() as s:
    s.stage(out / "summary.json", lambda p: Path(p).write_text(sys.argv[2]), index=True)
    print("staged", flush=True)
    if sys.argv[2] == "killed":
        os.kill(os.getpid(), signal.SIGKILL)
    sys.stdin.readline()          # a live writer, until told to commit
    s.commit()
"""


def _hidden(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def test_staged_files_of_a_killed_run_are_cleaned_and_a_live_writers_survive(tmp_path):
    """A run killed by SIGKILL leaves its staged hidden .tmp file; the next commit into the
    folder removes it, while the staged file of a writer still running (another process) stays and that
    writer's commit still succeeds."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    killed = subprocess.run([sys.executable, "-c", STAGE_AND_WAIT, str(tmp_path), "killed"], env=env,
                            capture_output=True, text=True, timeout=60, check=False)
    assert killed.returncode == -signal.SIGKILL and killed.stdout == "staged\n"
    stale = _hidden(tmp_path)
    assert len(stale) == 1 and stale[0].startswith(".summary.json.")
    live = subprocess.Popen([sys.executable, "-c", STAGE_AND_WAIT, str(tmp_path), "live"], env=env,
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert live.stdout.readline() == "staged\n"
        mine = [n for n in _hidden(tmp_path) if n not in stale]
        assert len(mine) == 1
        with OutputSet() as s:
            s.stage(tmp_path / "flight.npz", lambda p: Path(p).write_bytes(b"data"))
            s.commit()
        assert _hidden(tmp_path) == mine                   # the dead writer's file gone, the live one's kept
        live.stdin.write("\n")
        live.stdin.flush()
        assert live.wait(60) == 0
    finally:
        if live.poll() is None:
            live.kill()
    assert _hidden(tmp_path) == [] and (tmp_path / "summary.json").read_text() == "live"


def test_stale_file_judgement_by_writer_identity(tmp_path):
    """A staged name naming this process with another start time (its pid reused) is stale; one naming this
    process exactly, another boot or another pid namespace is kept; files that are not staged ones are kept."""
    from mjquad import io
    me = io._writer()
    pid, start, boot, ns = me.split("-")
    names = {"reused": f".a.json.{pid}-{int(start) + 1}-{boot}-{ns}.abcd1234.tmp.json",
             "mine": f".b.json.{me}.abcd1234.tmp.json",
             "other-boot": f".c.json.{pid}-{start}-{'0' * 8 if boot != '0' * 8 else '1' * 8}-{ns}.x.tmp.json",
             "other-ns": f".d.json.999999999-1-{boot}-{int(ns) + 1}.abcd1234.tmp.json",
             "plain": ".e.json.abcd1234.tmp.json", "visible": "f.json"}
    for n in names.values():
        (tmp_path / n).write_text("x")
    removed = io.clean_stale(tmp_path)
    assert [p.name for p in removed] == [names["reused"]]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(v for k, v in names.items() if k != "reused")


def test_a_signal_inside_a_finalizer_is_still_one_line(capsys, monkeypatch):
    """SIGINT arriving while a __del__ runs (llvmlite's, as numba compiles at import): Python swallows the
    interruption raised there and printed "Exception ignored in ... Traceback"; now nothing is printed for it
    and the command ends at its next raise_if_signalled, exit 130 in one line."""
    import gc

    from mjquad.apps.cli import raise_if_signalled, run_command

    class Finalized:
        def __del__(self):
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(1000):          # the handler runs here, inside the finalizer
                pass

    def body():
        Finalized()
        gc.collect()
        raise_if_signalled()
        return 0

    printed = []       # what Python's own hook (which prints the traceback) would have been handed
    monkeypatch.setattr(sys, "unraisablehook", printed.append)
    assert run_command("probe", body) == 130
    assert printed == [] and sys.unraisablehook == printed.append      # the hook is put back afterwards
    err = capsys.readouterr().err
    assert err == "probe: interrupted by SIGINT; nothing half-written\n", err
