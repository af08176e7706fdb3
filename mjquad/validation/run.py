"""Validation of a model against real flights: open-loop replay of the logged PWM and voltage from logged
states, scored against Vicon at fixed horizons over windows started every ``every`` s through the flying
segments, beside the baselines on the same windows (constant velocity with constant body rate; the
literature model), plus the body-z specific force from PWM and voltage against the IMU's and Vicon's.

:func:`validate_flight` returns a :class:`FlightResult` (per-window errors, no I/O); :func:`summarise`
turns results into the ``validation.json`` structure (per flight and pooled: the pooled RMSE is over all
windows of all flights, the pooled R^2 over all flying rows).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mjquad.flightdata import Flight
from mjquad.identification.problem import window_starts
from mjquad.identification.replay import Replayer, interp, interp_quat
from mjquad.validation import metrics, rotation
from mjquad.validation.rotation import FlightRotation

HORIZONS = (0.1, 0.25, 0.5, 1.0)
QUANTITIES = (("position", "position_rmse_m"), ("velocity", "velocity_rmse_mps"),
              ("attitude", "attitude_rmse_rad"), ("body_rate", "body_rate_rmse_radps"))


@dataclass
class FlightResult:
    """One flight's validation: the window start times, per model (and baseline) and horizon the per-window
    errors (``errors[model][h][quantity]`` (nwin,)), the translational-only errors, and the specific force
    rows (predicted per model, IMU, Vicon; body z, m/s^2, flying rows only)."""
    file: str
    name: str
    controller: str
    trajectory: str | None
    t0: np.ndarray
    errors: dict = field(default_factory=dict)
    translational: dict = field(default_factory=dict)
    sf_rows: np.ndarray | None = None
    sf_t: np.ndarray | None = None
    sf_pred: dict = field(default_factory=dict)
    sf_imu: np.ndarray | None = None
    sf_vicon: np.ndarray | None = None
    sf_running: np.ndarray | None = None
    acc_pred: dict = field(default_factory=dict)
    acc_vicon: np.ndarray | None = None
    skipped: str | None = None
    overlay: dict = field(default_factory=dict)
    rotation: FlightRotation | None = None


#: s of the preceding flight over which the causal running thrust scale of the specific force is fitted
RUNNING_SCALE_S = 2.0
#: windows rolled out at a time (memory: about CHUNK x horizon / timestep x the physics state, per model)
CHUNK = 256


def _joined(parts: list[dict]) -> dict:
    """{h: {quantity: (n,)}} of the chunks joined along the windows."""
    return {h: {q: np.concatenate([p[h][q] for p in parts]) for q in parts[0][h]} for h in parts[0]}


def _truth(flight: Flight, t: np.ndarray) -> dict:
    return {"pos": interp(t, flight.t, flight.pos), "vel": interp(t, flight.t, flight.vel),
            "quat": interp_quat(t, flight.t, flight.quat), "omega": interp(t, flight.t, flight.omega)}


def validate_flight(flight: Flight, models: dict[str, Replayer], *, every: float = 0.1,
                    horizons=HORIZONS, translational: bool = True, overlay_horizon: float = 0.5,
                    diagnosed: str | None = None) -> FlightResult:
    """Validate each model (name -> Replayer) on one flight (module docstring), with the rotation diagnosis
    (:mod:`mjquad.validation.rotation`) of model ``diagnosed`` (default: the first). A flight without a
    flying segment long enough for the longest horizon gives a result with ``skipped`` saying so."""
    hmax = max(horizons)
    t0 = window_starts(flight, length=hmax, stride=every)
    res = FlightResult(file=flight.source, name=flight.name, controller=flight.controller,
                       trajectory=flight.trajectory_type, t0=t0)
    if len(t0) == 0:
        longest = max((s.duration for s in flight.segments), default=0.0)
        res.skipped = (f"no flying segment of {hmax:g} s (longest {longest:.2f} s, {len(flight.segments)} "
                       "segments)")
        return res
    start = _truth(flight, t0)
    for h in horizons:
        res.errors.setdefault("baseline_constant_velocity", {})[h] = metrics.errors(
            metrics.constant_velocity(start, h), _truth(flight, t0 + h))
    for name, rep in models.items():
        # the windows in chunks: a rollout holds every physics step of its windows, so memory stays bounded
        # however long the flight (a battery drain of minutes has thousands of windows)
        parts, tparts, over = [], [], []
        for i in range(0, len(t0), CHUNK):
            tc = t0[i:i + CHUNK]
            pred = rep.rollout(flight, tc, hmax)
            parts.append({h: metrics.errors(pred.at(h), _truth(flight, tc + h)) for h in horizons})
            over.append(np.array(pred.at(overlay_horizon)["pos"]))      # a copy: a view keeps the rollout
            del pred
            if translational:
                tp = rep.rollout_translational(flight, tc, hmax)
                tparts.append({h: metrics.errors({k: v for k, v in tp.at(h).items() if k in ("pos", "vel")},
                                                 _truth(flight, tc + h)) for h in horizons})
                del tp
        res.errors[name] = _joined(parts)
        if name not in res.overlay:
            res.overlay[name] = np.concatenate(over)
        if translational:
            res.translational[name] = _joined(tparts)
    res.rotation = rotation.flight_rotation(flight, models[diagnosed] if diagnosed else next(iter(models.values())),
                                            t0, horizons)
    res.overlay["vicon"] = interp(t0 + overlay_horizon, flight.t, flight.pos)
    res.overlay["t"] = t0 + overlay_horizon
    rows = np.flatnonzero(flight.flying_mask)
    res.sf_rows, res.sf_t = rows, flight.t[rows]
    acc = metrics.vicon_acceleration(flight.t, flight.vel)
    res.sf_vicon = metrics.specific_force_body(flight.quat, acc)[rows, 2]
    res.sf_imu = flight.imu_acc[rows, 2]
    res.acc_vicon = acc[rows]
    g = np.array([0.0, 0.0, -metrics.GRAVITY])
    seg_of_row = np.searchsorted([sg.start for sg in flight.segments], rows, side="right") - 1
    for name, rep in models.items():
        sf = rep.specific_force(flight, rows)
        res.sf_pred[name] = sf[:, 2]
        if res.sf_running is None:          # the validated model's, with a causal running thrust scale
            res.sf_running = metrics.running_scale(sf[:, 2], res.sf_imu, res.sf_t, RUNNING_SCALE_S, seg_of_row)
        res.acc_pred[name] = metrics.body_to_world(flight.quat[rows], sf) + g
    return res


def _block(errs: dict, n: int) -> dict:
    return {key: metrics.rmse(errs[q]) for q, key in QUANTITIES if q in errs} | {"windows": n}


def _horizon_block(per: dict, trans: dict, h: float, model: str, baseline_model: str | None) -> dict:
    n = len(next(iter(per["baseline_constant_velocity"][h].values())))
    out = _block(per[model][h], n)
    if model in trans:
        out["translational_only"] = {k: v for k, v in _block(trans[model][h], n).items() if k != "windows"}
    out["baseline_constant_velocity"] = {k: v for k, v in _block(per["baseline_constant_velocity"][h], n).items()
                                         if k != "windows"}
    if baseline_model is not None and baseline_model in per:
        b = {k: v for k, v in _block(per[baseline_model][h], n).items() if k != "windows"}
        if baseline_model in trans:
            b["translational_only"] = {k: v for k, v in _block(trans[baseline_model][h], n).items()
                                       if k != "windows"}
        out["baseline_literature_model"] = b
    return out


def _running_block(running, pred, imu) -> dict:
    """The specific force with the causal running thrust scale (metrics.running_scale over RUNNING_SCALE_S
    s): its R^2 against the IMU on the rows that have one, the model's alone on the same rows, how many."""
    ok = np.isfinite(running)
    if not ok.any():
        return {"imu_running_scale": None, "imu_model_on_running_rows": None, "running_scale_rows": 0,
                "running_scale_s": RUNNING_SCALE_S}
    return {"imu_running_scale": metrics.r2(running[ok], imu[ok]),
            "imu_model_on_running_rows": metrics.r2(pred[ok], imu[ok]), "running_scale_rows": int(ok.sum()),
            "running_scale_s": RUNNING_SCALE_S}


def _sf_block(pred: dict, imu, vicon, acc_pred: dict, acc_vicon, model: str, baseline_model) -> tuple:
    sf = {"imu": metrics.r2(pred[model], imu), "vicon": metrics.r2(pred[model], vicon),
          "imu_vs_vicon": metrics.r2(imu, vicon), "rows": int(len(imu))}
    acc = {"model": metrics.rmse(np.linalg.norm(acc_pred[model] - acc_vicon, axis=1)),
           "model_z": metrics.rmse(acc_pred[model][:, 2] - acc_vicon[:, 2]),
           "baseline_zero_acceleration": metrics.rmse(np.linalg.norm(acc_vicon, axis=1)),
           "baseline_zero_acceleration_z": metrics.rmse(acc_vicon[:, 2])}
    if baseline_model is not None and baseline_model in pred:
        sf["baseline_literature_model"] = {"imu": metrics.r2(pred[baseline_model], imu),
                                           "vicon": metrics.r2(pred[baseline_model], vicon)}
        acc["baseline_literature_model"] = metrics.rmse(np.linalg.norm(acc_pred[baseline_model] - acc_vicon, axis=1))
        acc["baseline_literature_model_z"] = metrics.rmse(acc_pred[baseline_model][:, 2] - acc_vicon[:, 2])
    return sf, acc


def summarise(results: list[FlightResult], *, model: str = "model", baseline_model: str | None = "literature",
              horizons=HORIZONS) -> dict:
    """The ``validation.json`` structure: ``flights`` (one entry per flight: file, name, controller,
    trajectory, windows, ``horizons["0.25"]`` blocks, ``specific_force_r2``, ``acceleration_rmse_mps2``; a
    skipped flight says why) and ``pooled`` (the same blocks over all windows and rows)."""
    flights = []
    rot_pooled, rot_per = rotation.summarise([None if r.skipped else r.rotation for r in results], horizons)
    for r, rot in zip(results, rot_per):
        entry = {"file": r.file, "name": r.name, "controller": r.controller, "trajectory": r.trajectory,
                 "windows": int(len(r.t0))}
        if r.skipped:
            entry["skipped"] = r.skipped
        else:
            entry["horizons"] = {f"{h:g}": _horizon_block(r.errors, r.translational, h, model, baseline_model)
                                 for h in horizons}
            entry["specific_force_r2"], entry["acceleration_rmse_mps2"] = _sf_block(
                r.sf_pred, r.sf_imu, r.sf_vicon, r.acc_pred, r.acc_vicon, model, baseline_model)
            # the flight's own least-squares scale of the predicted force against the IMU's (hindsight)
            imu = np.asarray(r.sf_imu, dtype=float)
            k = metrics.scale(r.sf_pred[model], imu)
            entry["specific_force_r2"] |= {"thrust_scale": k,
                                           "imu_flight_scaled": metrics.r2(k * r.sf_pred[model], imu)}
            entry["specific_force_r2"] |= _running_block(r.sf_running, r.sf_pred[model], imu)
            if rot is not None:
                entry["rotation"] = rot
        flights.append(entry)
    used = [r for r in results if not r.skipped]
    pooled: dict = {"flights": len(used), "windows": int(sum(len(r.t0) for r in used))}
    if used:
        cat = lambda get: np.concatenate([get(r) for r in used])  # noqa: E731
        per, trans = {}, {}
        for name in used[0].errors:
            per[name] = {h: {q: cat(lambda r: r.errors[name][h][q]) for q in used[0].errors[name][h]}
                         for h in horizons}
        for name in used[0].translational:
            trans[name] = {h: {q: cat(lambda r: r.translational[name][h][q]) for q in used[0].translational[name][h]}
                           for h in horizons}
        pooled["horizons"] = {f"{h:g}": _horizon_block(per, trans, h, model, baseline_model) for h in horizons}
        pred = {k: cat(lambda r: r.sf_pred[k]) for k in used[0].sf_pred}
        accp = {k: np.concatenate([r.acc_pred[k] for r in used]) for k in used[0].acc_pred}
        pooled["specific_force_r2"], pooled["acceleration_rmse_mps2"] = _sf_block(
            pred, cat(lambda r: r.sf_imu), cat(lambda r: r.sf_vicon), accp,
            cat(lambda r: r.acc_vicon), model, baseline_model)
        ks = [metrics.scale(r.sf_pred[model], r.sf_imu) for r in used]
        scaled = np.concatenate([k * r.sf_pred[model] for k, r in zip(ks, used)])
        pooled["specific_force_r2"] |= {"thrust_scales": metrics.spread(ks),
                                        "imu_flight_scaled": metrics.r2(scaled, cat(lambda r: r.sf_imu))}
        pooled["specific_force_r2"] |= _running_block(cat(lambda r: r.sf_running), pred[model],
                                                      cat(lambda r: r.sf_imu))
        if rot_pooled:
            pooled["rotation"] = rot_pooled
    return {"flights": flights, "pooled": pooled}
