"""The batch guide's measured figures are the stored bench run's (docs/results/bench/batch.json)."""
import json
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _rows() -> dict:
    text = (ROOT / "docs/guide/batch.md").read_text()
    rows = {}
    for line in text.splitlines():
        m = re.match(r"\| `?(batch\.\w+|closed-loop vehicle-steps|bare `Batch\.step` vehicle-steps)[^|]*\| ([\d ,.]+) \|", line)
        if m:
            rows[m.group(1)] = float(m.group(2).replace(" ", ""))
    return rows


def test_the_batch_guides_figures_are_the_stored_run():
    stored = json.loads((ROOT / "docs/results/bench/batch.json").read_text())["batch"]
    rows = _rows()
    pairs = {"batch.scaling_ratio": (stored["scaling_ratio"], 3), "batch.thread_efficiency": (stored["thread_efficiency"], 3),
             "batch.floor_ratio": (stored["floor_ratio"], 3), "batch.call_floor_ratio": (stored["call_floor_ratio"], 3),
             "batch.bare_scaling_ratio": (stored["bare_scaling_ratio"], 3),
             "batch.bare_thread_efficiency": (stored["bare_thread_efficiency"], 3),
             "closed-loop vehicle-steps": (stored["vehicle_steps_per_s_per_core"], 0),
             "bare `Batch.step` vehicle-steps": (stored["bare_vehicle_steps_per_s_per_core"], 0)}
    assert set(pairs) <= set(rows), f"the guide's table lacks {set(pairs) - set(rows)}"
    for key, (value, digits) in pairs.items():
        assert rows[key] == round(value, digits), (key, rows[key], value)


def test_the_anchors_table_is_the_stored_figures():
    """The 'Beside other simulators' table: mjquad's row is the stored run, the others' rows are anchors.json."""
    text = (ROOT / "docs/guide/batch.md").read_text().split("## Beside other simulators", 1)[1]
    stored = json.loads((ROOT / "docs/results/bench/batch.json").read_text())["batch"]
    a = json.loads((ROOT / "docs/results/bench/anchors.json").read_text())
    rows = {line.split("|")[1].strip(): line.split("|")[2] for line in text.splitlines() if line.startswith("| ")}

    def fmt(x: float) -> str:
        return f"{round(x):,}".replace(",", " ")
    assert fmt(stored["vehicle_steps_per_s_per_core"]) in rows["mjquad, this page's run (2 cores)"]
    g, c = a["gym-pybullet-drones"], a["crazyflow"]
    rtf, sps = g["single_drone_no_vision_real_time_factor"], g["single_drone_steps_per_s"]
    assert all(sps[k] == round(240 * rtf[k]) for k in rtf)          # steps/s = 240 Hz x the real-time factor
    for number in (min(rtf.values()), max(rtf.values())):
        assert f"{number}" in rows["gym-pybullet-drones"]
    for number in (min(sps.values()), max(sps.values()), g["parallel_80_drones_4_envs_physics_updates_per_s"]):
        assert fmt(number) in rows["gym-pybullet-drones"]
    for number in (c["gpu_steps_per_s"], c["gpu_gym_steps_per_s"], 1_000_000, 10_000):
        assert fmt(number) in rows["Crazyflow"]
    assert a["rotorpy"]["published_steps_per_s"] is None and "no rate published" in rows["RotorPy"]


def test_the_gpu_plans_figures_are_the_stored_probe():
    """docs/DESIGN.md's GPU path quotes docs/results/gpu/probe.json (docs/tools/gpu_probe.py's run)."""
    text = " ".join((ROOT / "docs/DESIGN.md").read_text().split("## GPU path", 1)[1].split("\n## ", 1)[0].split())
    d = json.loads((ROOT / "docs/results/gpu/probe.json").read_text())
    q, c = d["models"]["assets/quadrotor.xml"], d["models"]["assets/crazyflie21.xml"]
    assert f"{q['mjx_x64']['qpos_max_abs_diff']:.2g} m from `mj_step` in position" in text
    assert f"{q['warp_cpu']['qpos_max_abs_diff']:.2g} m, {q['warp_cpu']['qvel_max_abs_diff']:.2g} m/s" in text
    # MJX drops the Crazyflie's delay: far from mj_step, at rounding from mj_step without the delay
    assert c["mjx_x64"]["qpos_max_abs_diff"] > 1e-3 > 1e-12 > c["mjx_x64_no_delay"]["qpos_max_abs_diff"]
    assert f"{c['mjx_x64']['qpos_max_abs_diff']:.2g} m from `mj_step` after 1 s" in text
    assert f"{c['warp_cpu']['qpos_max_abs_diff']:.2g} m" in text
    # the rounding bounds hold for the faithful cases
    assert q["mjx_x64"]["qpos_max_abs_diff"] < 1000 * 1.1e-16 * q["mjx_x64"]["qpos_max_abs"]
    assert q["warp_cpu"]["qpos_max_abs_diff"] < 1000 * 6e-8 * q["warp_cpu"]["qpos_max_abs"]
    for bits, n in (("64", 256), ("64", 1024), ("32", 256), ("32", 1024)):
        row = d["speed"]["x" + bits][str(n)]
        assert f"×{row['mjx_over_batch']:.2g}" in text, (bits, n)


def test_the_later_quiet_runs_are_quoted_as_stored():
    """The batch guide's later quiet run (b422c5a) and the rerun of db812fc are their stored files' figures."""
    text = " ".join((ROOT / "docs/guide/batch.md").read_text().split("not met in a later quiet run", 1)[1]
                    .split("## Beside", 1)[0].split())
    for name in ("quiet_b422c5a.json", "quiet_db812fc_rerun.json"):
        b = json.loads((ROOT / "docs/results/bench" / name).read_text())["batch"]
        assert (f"{b['scaling_ratio']:.3f}, {b['thread_efficiency']:.3f} and {b['floor_ratio']:.3f}") in text, name
    b = json.loads((ROOT / "docs/results/bench/quiet_b422c5a.json").read_text())["batch"]
    for key in ("bare_vehicle_steps_per_s_per_core", "vehicle_steps_per_s_per_core"):
        assert f"{round(b[key]):,}".replace(",", " ") in text, key
    assert b["scaling_ratio"] > 1.1 and b["thread_efficiency"] < 0.85 and b["floor_ratio"] > 1.25  # "not met"


def test_the_fe18e6a_quiet_runs_env_and_ga_figures_are_quoted_as_stored():
    """The environments and performance guides quote the quiet run at fe18e6a (quiet_fe18e6a.json) as stored,
    and say "met" where its medians meet the issue's targets."""
    d = json.loads((ROOT / "docs/results/bench/quiet_fe18e6a.json").read_text())
    e, g = d["env"], d["ga"]
    env_text = " ".join((ROOT / "docs/guide/environments.md").read_text().split())
    lo, hi = e["vector_floor_ratio_range"]
    for quote in (f"**{e['vector_floor_ratio']:.3f}** at 1024 vehicles", f"({lo:.3f} to {hi:.3f}), **met**",
                  f"{e['floor_us_per_vehicle_step']:.2f} µs", f"{e['floor_bare_us_per_vehicle_step']:.2f} µs",
                  f"{e['vector_rtf']:.1f}× real", f"{e['vector_composed_rtf']:.1f}× on the composed",
                  f"`env.vector_batch_speedup` {e['vector_batch_speedup']:.3f}"):
        assert quote in env_text, quote
    assert e["vector_floor_ratio"] <= 1.3 and e["floor_n"] == 1024 and e["floor_pairs"] == 5
    perf = " ".join((ROOT / "docs/guide/performance.md").read_text().split())
    for quote in (f"**{g['floor_ratio']:.3f}** on the quiet machine at fe18e6a",
                  f"its flights alone {g['flights_floor_ratio']:.3f}", f"default GA run {g['default_run_s']:.2f} s",
                  f"`ga.floor_ratio` {g['floor_ratio']:.3f} in that run", f"**{e['vector_floor_ratio']:.3f}** quiet at fe18e6a"):
        assert quote in perf, quote
    assert g["floor_ratio"] <= 1.2 and g["path"] == "batch"


def test_the_tuners_quiet_wall_times_are_quoted_as_stored():
    """The robustness guide's quiet-machine wall times are tune_walls_ac27ef2.json's (each output's meta)."""
    d = json.loads((ROOT / "docs/results/bench/tune_walls_ac27ef2.json").read_text())
    text = " ".join((ROOT / "docs/guide/robustness.md").read_text().split())
    assert f"{d['robust_ga_wall_s']} s on the batch at commit ac27ef2" in text
    assert f"the default GA took {d['default_ga_wall_s']} s" in text
    assert all(d["reproduces"].values())


def test_the_monte_carlos_quiet_run_is_quoted_as_stored():
    d = json.loads((ROOT / "docs/results/bench/mc4096_db59fd7.json").read_text())
    text = " ".join((ROOT / "docs/guide/batch.md").read_text().split())
    assert (f"{d['ok']} of {d['n']} ok, `simulate_many` {d['simulate_many_s']} s, the whole script "
            f"{d['script_s']} s and {d['max_rss_mb']} MB") in text


def test_the_helpers_measurements_are_quoted_as_stored():
    """The guides' figures from this round's helper measurements are helper_measurements_s15.json's."""
    d = json.loads((ROOT / "docs/results/bench/helper_measurements_s15.json").read_text())
    h, g, e = d["hookfloor"], d["gapython"], d["envinner"]
    batch = " ".join((ROOT / "docs/guide/batch.md").read_text().split())
    assert (f"from about {h['our_compiled_code_us_per_vehicle_step']['before']:.2f} to about "
            f"{h['our_compiled_code_us_per_vehicle_step']['after']:.2f} µs per vehicle-step") in batch
    assert f"is about {round(100 * h['mujoco_timer_share_of_bare_floor'])} % in both" in batch
    perf = " ".join((ROOT / "docs/guide/performance.md").read_text().split())
    assert f"about {g['python_outside_step_ms_median']['before']} ms before, {g['python_outside_step_ms_median']['after']} ms after" in perf
    env = " ".join((ROOT / "docs/guide/environments.md").read_text().split())
    w, c = e["vector_floor_ratio_wall_median"], e["vector_floor_ratio_cpu_median"]
    assert f"median **{w['c_side']:.2f}**" in env and f"against **{w['python_loop']:.2f}**" in env
    assert f"in the process's CPU time (best of 5) {c['c_side']:.2f}" in env and f"against {c['python_loop']:.2f}" in env


def test_the_bdb10b4_quiet_run_is_quoted_as_stored():
    """The batch guide's third quiet run (quiet_bdb10b4.json), misses included, as stored."""
    d = json.loads((ROOT / "docs/results/bench/quiet_bdb10b4.json").read_text())
    b, e, g = d["batch"], d["env"], d["ga"]
    text = " ".join((ROOT / "docs/guide/batch.md").read_text().split())
    for quote in (f"scaling ratio {b['scaling_ratio']:.3f}", f"floor ratio {b['floor_ratio']:.3f}",
                  f"`env.vector_floor_ratio` {e['vector_floor_ratio']:.3f} met",
                  f"thread efficiency {b['thread_efficiency']:.3f}", f"the bare engine's own {b['bare_thread_efficiency']:.3f}",
                  f"`ga.floor_ratio` {g['floor_ratio']:.3f}", f"{g['population_eval_s'] / g['physics_floor_s']:.2f}) not met"):
        assert quote in text, quote
    assert b["thread_efficiency"] < 0.85 and g["floor_ratio"] > 1.2            # "not met"
    assert b["scaling_ratio"] <= 1.1 and b["floor_ratio"] <= 1.25 and e["vector_floor_ratio"] <= 1.3
