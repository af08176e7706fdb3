"""The goals of the validation, measured on the validation summary, and the Markdown report of a validation run.

Goals (each with its value, target and whether it is met):

- ``position_0.5s``: pooled position RMSE at 0.5 s <= half the constant-velocity baseline's;
- ``attitude_0.25s``: pooled attitude RMSE at 0.25 s < the constant-body-rate baseline's;
- ``specific_force_r2``: pooled body-z specific-force R^2 >= 0.8 against the IMU (and, reported beside it,
  against Vicon);
- ``better_than_literature``: the identified model's pooled position and attitude RMSE below the literature
  model's at every horizon.
"""
from __future__ import annotations

#: NanoBench's published task-1 figures as its repositories hold them (read there, not from memory):
#: syediu/nanobench-iros2026 benchmarks/results/tables/task1_model_comparison_table.csv (commit d45bc5a) and
#: the script that writes that table, NanoBench-iros-2026/nanobench benchmarks/task1_sysid.py (commit 460e54a),
#: whose benchmarks/results/summary_report.txt names the two flights and repeats 36.735 and 254.547.
NANOBENCH_TEXT = (
    "NanoBench (Ullah and Baca 2026, arXiv 2603.09908) is where these flights come from. Its paper's task-1 "
    "table was not accessible where this report was made. The table its authors' repository commits "
    "(syediu/nanobench-iros2026, benchmarks/results/tables/task1_model_comparison_table.csv) gives the RMSE of "
    "the predicted vertical acceleration (m/s²) of four thrust models: constant gain on Σ PWM² 36.735, "
    "time-indexed gain 21.981, linear regression on the four PWM and Vbat 2.171, voltage-conditioned gain "
    "254.547. The script that writes that table (NanoBench-iros-2026/nanobench, benchmarks/task1_sysid.py) "
    "takes as the truth d²pz/dt² + g from a Savitzky-Golay filter (window 15, order 3) of the Vicon height, "
    "fits each model on the first 70 % of a flight's rows and tests it on the last 30 %, and its summary report "
    "names two flights (B2_circle_slow_rep01, B3_figure8_fast_rep01); there the three gain models predict "
    "k Σu²/m − g against that truth, which contains + g, so only the linear regression is on the footing of a "
    "vertical acceleration. The same repository's README describes another task 1 (next-step 12-D state "
    "prediction, naive / physics / residual / LSTM baselines) whose figures are not in that table. On the "
    "footing nearest to theirs -- the vertical acceleration at the logged state from the logged PWM and "
    "voltage, against Vicon's -- this model's RMSE is {z:.3f} m/s² over the flying rows of the flights above "
    "(predicting zero vertical acceleration: {z0:.3f}; 3-D: {a:.3f}). The footing differs: the truth here is "
    "the Savitzky-Golay derivative (window 11, order 2) of the data set's Vicon velocity; "
    "the model is fitted on whole flights (its provenance names them), not on the first part of each; the "
    "flights scored here are these, not theirs.")


def goals(summary: dict) -> dict:
    p = summary["pooled"]
    if "horizons" not in p:
        return {}
    hz = p["horizons"]
    out = {}
    m, cv = hz["0.5"]["position_rmse_m"], hz["0.5"]["baseline_constant_velocity"]["position_rmse_m"]
    out["position_0.5s"] = {"value": m, "target": 0.5 * cv, "baseline": cv, "ratio": m / cv, "met": m <= 0.5 * cv}
    a, ca = hz["0.25"]["attitude_rmse_rad"], hz["0.25"]["baseline_constant_velocity"]["attitude_rmse_rad"]
    out["attitude_0.25s"] = {"value": a, "target": ca, "ratio": a / ca, "met": a < ca}
    r2 = p["specific_force_r2"]
    out["specific_force_r2"] = {"value": r2["imu"], "vicon": r2["vicon"], "target": 0.8, "met": r2["imu"] >= 0.8}
    if "baseline_literature_model" in hz["0.5"]:
        worse = [f"{h} s {k}" for h, b in hz.items() for k in ("position_rmse_m", "attitude_rmse_rad")
                 if not b[k] < b["baseline_literature_model"][k]]
        out["better_than_literature"] = {"met": not worse, "not_better": worse}
    return out


def _scale_text(sf: dict) -> str:
    k = sf.get("thrust_scales")
    if not k:
        return ""
    text = (f" Each flight's own least-squares scale of the predicted force against the IMU's (hindsight) is "
            f"{k['min']:.3f} to {k['max']:.3f} (median {k['median']:.3f}); scaled by it, R² "
            f"{sf['imu_flight_scaled']:.3f} against the IMU.")
    if sf.get("imu_running_scale") is not None:
        text += (f" With a causal running scale instead (the least-squares scale over the preceding "
                 f"{sf['running_scale_s']:g} s of the same segment, the IMU's past only): R² "
                 f"{sf['imu_running_scale']:.3f} on the {sf['running_scale_rows']} of {sf['rows']} rows that have "
                 f"one (the model alone on those rows: {sf['imu_model_on_running_rows']:.3f}).")
    return text


#: below this slow-moment slope (roll and pitch) the report says the motors' slow moment is mostly balanced
#: by one the model lacks
CANCELLED_SLOPE = 0.5


def rotation_lines(pooled: dict) -> list[str]:
    """The report's section on where the rotation's error comes from (:mod:`mjquad.validation.rotation`)."""
    rot = pooled.get("rotation")
    if not rot:
        return []
    att = rot["attitude_rmse_rad"]
    hz = pooled["horizons"]
    past = rot["past_s"]
    lines = ["", "## Where the rotation's error comes from", "",
             "The attitude error of the replay, linearised about Vicon's body rates (the first-order error of "
             "integrating the model's motor moment open loop; `mjquad.validation.rotation`), beside what one "
             "extra constant angular acceleration of each kind would have bought on the same windows. The "
             "hindsight columns use the whole flight (or all the flights scored); the causal column only the "
             f"{past:g} s of the segment before each window's start (less at a segment's start, none with under "
             "0.2 s behind it).", "",
             "| horizon (s) | replay (MuJoCo) | linearised | constant rate | + the flight's constant moment "
             f"(hindsight) | + the moment of the preceding {past:g} s (causal) | + a constant and a moment "
             "linear in the body velocity (hindsight) |",
             "|---|---|---|---|---|---|---|"]
    for h in ("0.1", "0.25", "0.5"):
        if h not in att:
            continue
        a = att[h]
        lines.append(f"| {h} | {_f(hz[h]['attitude_rmse_rad'])} | {_f(a['model'])} | {_f(a['constant_rate'])} | "
                     f"{_f(a['flight_moment'])} | {_f(a['past_moment'])} | {_f(a['velocity_moment'])} |")
    lines += ["", "First order holds while the error is small: where the linearised column leaves the "
              "replay's, the replay's is the error."]
    sl, D = rot["slow_moment_slope"], rot["velocity_moment_radps2_per_mps"]
    mean, std = rot["flight_moment_mean_radps2"], rot["flight_moment_std_radps2"]
    where = "above" if D[0][1] > 0 > D[1][0] else "below" if D[0][1] < 0 < D[1][0] else None
    signs = f" (the signs of a drag force acting {where} the centre of mass)" if where else ""
    slope = (f"Averaged over {rot['smooth_s']:g} s, the angular acceleration the flights show rises with the "
             f"one the model's motors make by a slope of {sl[0]:.3f} about body x, {sl[1]:.3f} about y and "
             f"{sl[2]:.3f} about z (the model says 1)")
    if max(abs(sl[0]), abs(sl[1])) < CANCELLED_SLOPE:
        slope += (": the motors' slow roll and pitch moments are mostly balanced by one the model lacks, which "
                  "the onboard controller holds in flight and the open-loop replay integrates twice.")
    else:
        slope += "."
    lines += ["", slope + " The flights' constant moments have a mean of "
              f"{mean[0]:.2f}, {mean[1]:.2f}, {mean[2]:.2f} rad/s² about x, y, z and a standard deviation over "
              f"the flights of {std[0]:.2f}, {std[1]:.2f}, {std[2]:.2f} rad/s². The moment linear in the "
              f"body-frame velocity is {D[0][1]:.2f} rad/s² about x per m/s along y and {D[1][0]:.2f} about y "
              f"per m/s along x{signs}; the MJCF mjquad flies (four thrust actuators; MuJoCo's fluid forces, "
              "quadratic in the velocity or viscous with the medium's viscosity) has no element for a moment "
              "linear in the velocity."]
    return lines


def _held_out(summary: dict) -> str:
    """Whether the flights scored are held out: none of them one the model was identified from."""
    fitted = [f["name"] for f in summary["flights"] if f.get("training_flight")]
    names = summary.get("training_flights") or []
    if not names:
        return "The model's file names no training flights (it was not written by mjquad identify)."
    text = f"The model was identified from {len(names)} flights ({', '.join(names)}); "
    if not fitted:
        return text + "none of the flights scored here is one of them: every number below is on held-out flights."
    return text + (f"{len(fitted)} of the flights scored here are among them ({', '.join(fitted)}; marked * in "
                   "the per-flight table): the pooled numbers are not on held-out flights alone.")


def _f(v, digits=4) -> str:
    return "–" if v is None else f"{v:.{digits}g}"


def markdown(summary: dict, meta: dict, *, figures: bool = True) -> str:
    """The report: the run (models, flights, command), the pooled table per horizon, the specific force and
    acceleration, the goals, the per-flight table, the comparison with NanoBench's task 1, and (with
    ``figures``) the figures' links."""
    p = summary["pooled"]
    lines = ["# Validation against real Crazyflie flights", "",
             f"Model: `{meta['model']}` (SHA-256 `{meta['model_sha256'][:12]}`); literature baseline: "
             f"`{meta['baseline_model']}`. {p['flights']} flights, {p['windows']} windows started every "
             f"{meta['every']:g} s through the flying segments; command: `{meta['command']}`.", "",
             "Open loop from the logged (Vicon) state with the logged PWM and battery voltage; errors against "
             "Vicon at each horizon (position and velocity: Euclidean norm; attitude: the angle between the "
             "attitudes; body rate: norm), RMSE over all windows. *Translational only*: the same model with the "
             "attitude and body rates held to Vicon's. Baselines on the same windows: constant velocity with "
             "constant body rate, and the literature model.", "", _held_out(summary), ""]
    if "horizons" not in p:
        lines.append("No flight had a flying segment long enough for the longest horizon: nothing to score.")
        return "\n".join(lines) + "\n"
    lines += ["## Pooled", "", "| horizon (s) | position RMSE (m): model / translational only / constant velocity / "
              "literature | attitude RMSE (rad): model / constant rate / literature | velocity RMSE (m/s): model "
              "/ c.v. | body-rate RMSE (rad/s): model / constant rate |", "|---|---|---|---|---|"]
    for h, b in p["horizons"].items():
        cv, lit = b["baseline_constant_velocity"], b.get("baseline_literature_model", {})
        tr = b.get("translational_only", {})
        lines.append(f"| {h} | {_f(b['position_rmse_m'])} / {_f(tr.get('position_rmse_m'))} / "
                     f"{_f(cv['position_rmse_m'])} / {_f(lit.get('position_rmse_m'))} | {_f(b['attitude_rmse_rad'])} / "
                     f"{_f(cv['attitude_rmse_rad'])} / {_f(lit.get('attitude_rmse_rad'))} | "
                     f"{_f(b['velocity_rmse_mps'])} / {_f(cv['velocity_rmse_mps'])} | {_f(b['body_rate_rmse_radps'])}"
                     f" / {_f(cv['body_rate_rmse_radps'])} |")
    sf, acc = p["specific_force_r2"], p["acceleration_rmse_mps2"]
    lit = sf.get("baseline_literature_model", {})
    lines += ["", f"Body-z specific force from PWM and voltage over {sf['rows']} flying rows: R² "
              f"{sf['imu']:.3f} against the IMU, {sf['vicon']:.3f} against Vicon (the IMU against Vicon: "
              f"{sf['imu_vs_vicon']:.3f}); literature model {_f(lit.get('imu'), 3)} / {_f(lit.get('vicon'), 3)}."
              + _scale_text(sf),
              "", f"One-step acceleration RMSE (m/s², 3-D, at the logged states, against Vicon's Savitzky-Golay "
              f"acceleration): model {acc['model']:.3f} (vertical {acc['model_z']:.3f}); zero acceleration "
              f"{acc['baseline_zero_acceleration']:.3f} (vertical {acc['baseline_zero_acceleration_z']:.3f}); "
              f"literature model {_f(acc.get('baseline_literature_model'), 4)} (vertical "
              f"{_f(acc.get('baseline_literature_model_z'), 4)}).", "", "## Goals", "",
              "| goal | measured | target | met |", "|---|---|---|---|"]
    g = goals(summary)
    if "position_0.5s" in g:
        x = g["position_0.5s"]
        lines.append(f"| position RMSE at 0.5 s ≤ ½ constant velocity | {x['value']:.4f} m ({x['ratio']:.2f} × "
                     f"{x['baseline']:.4f}) | ≤ {x['target']:.4f} m | {'yes' if x['met'] else 'no'} |")
        x = g["attitude_0.25s"]
        lines.append(f"| attitude RMSE at 0.25 s < constant rate | {x['value']:.4f} rad ({x['ratio']:.2f} ×) | "
                     f"< {x['target']:.4f} rad | {'yes' if x['met'] else 'no'} |")
        x = g["specific_force_r2"]
        lines.append(f"| specific-force R² ≥ 0.8 | {x['value']:.3f} (IMU), {x['vicon']:.3f} (Vicon) | ≥ 0.8 | "
                     f"{'yes' if x['met'] else 'no'} |")
        if "better_than_literature" in g:
            x = g["better_than_literature"]
            lines.append(f"| better than the literature model at every horizon | "
                         f"{'all' if x['met'] else 'not at ' + ', '.join(x['not_better'])} | all | "
                         f"{'yes' if x['met'] else 'no'} |")
    lines += rotation_lines(p)
    lines += ["", "## Against NanoBench's task 1", "", NANOBENCH_TEXT.format(
        z=acc["model_z"], z0=acc["baseline_zero_acceleration_z"], a=acc["model"])]
    lines += ["", "## Per flight", "", "| flight | controller | windows | position 0.5 s: model / c.v. (m) | "
              "attitude 0.25 s: model / c.r. (rad) | specific-force R² (IMU) |", "|---|---|---|---|---|---|"]
    for f in summary["flights"]:
        if "skipped" in f:
            lines.append(f"| {f['name']} | {f['controller']} | 0 | skipped: {f['skipped']} | | |")
            continue
        h5, h25 = f["horizons"]["0.5"], f["horizons"]["0.25"]
        star = " *" if f.get("training_flight") else ""
        lines.append(f"| {f['name']}{star} | {f['controller']} | {f['windows']} | {h5['position_rmse_m']:.4f} / "
                     f"{h5['baseline_constant_velocity']['position_rmse_m']:.4f} | {h25['attitude_rmse_rad']:.4f} / "
                     f"{h25['baseline_constant_velocity']['attitude_rmse_rad']:.4f} | "
                     f"{f['specific_force_r2']['imu']:.3f} |")
    if figures:                 # validate --no-figures draws none: the report links none
        lines += ["", "## Figures", "", "![error growth](figures/error_growth.png)", "",
                  "![prediction vs Vicon at 0.5 s](figures/overlay.png)", "",
                  "![specific force](figures/specific_force.png)"]
    lines += ["", "## Provenance", "", "```",
              *(f"{k}: {v}" for k, v in meta["provenance"].items()), "```", ""]
    return "\n".join(lines)
