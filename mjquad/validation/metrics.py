"""Pure functions of arrays for the validation against real flights: errors at a horizon, RMSE, R^2, the
baselines' predictions, and the specific force and acceleration Vicon implies.

Errors per window at horizon h (norms, so each is one number per window): position |p - p_vicon| (m),
velocity |v - v_vicon| (m/s), attitude the angle of q_vicon^-1 q (rad), body rate |omega - omega_vicon|
(rad/s). RMSE = sqrt(mean of the squared errors) over windows (pooled: over the windows of all flights).
"""
from __future__ import annotations

import numpy as np

from mjquad.identification.problem import (  # noqa: F401  (re-exported: what Vicon implies)
    GRAVITY,
    SAVGOL_ORDER,
    SAVGOL_WINDOW,
    quat_conj,
    quat_mul,
    rotation_error,
    specific_force_body,
    vicon_acceleration,
)


def errors(pred: dict, truth: dict) -> dict[str, np.ndarray]:
    """Per-window errors (module docstring) of a prediction against the truth; both dicts of (nwin, k)
    arrays with keys among pos, vel, quat, omega. Keys absent from ``pred`` are absent from the result."""
    out = {}
    if "pos" in pred:
        out["position"] = np.linalg.norm(pred["pos"] - truth["pos"], axis=-1)
    if "vel" in pred:
        out["velocity"] = np.linalg.norm(pred["vel"] - truth["vel"], axis=-1)
    if "quat" in pred:
        out["attitude"] = np.linalg.norm(rotation_error(truth["quat"], pred["quat"]), axis=-1)
    if "omega" in pred:
        out["body_rate"] = np.linalg.norm(pred["omega"] - truth["omega"], axis=-1)
    return out


def rmse(e: np.ndarray) -> float:
    """Root mean square of errors e (n,); NaN for none."""
    e = np.asarray(e, dtype=float)
    return float(np.sqrt(np.mean(e * e))) if e.size else float("nan")


def r2(pred: np.ndarray, truth: np.ndarray) -> float:
    """Coefficient of determination of ``pred`` against ``truth`` (n,): 1 - SS_res / SS_tot."""
    pred, truth = np.asarray(pred, float), np.asarray(truth, float)
    ss_tot = float(np.sum((truth - truth.mean()) ** 2))
    return float(1.0 - np.sum((truth - pred) ** 2) / ss_tot) if ss_tot > 0 else float("nan")


def scale(pred, truth) -> float:
    """The least-squares factor k of ``k pred`` against ``truth`` (n,): sum(pred truth) / sum(pred^2); NaN
    for no prediction. No intercept: a constant offset between the two (an accelerometer's bias the
    prediction lacks) reads as part of k."""
    pred, truth = np.asarray(pred, float), np.asarray(truth, float)
    den = float(np.sum(pred * pred))
    return float(np.sum(pred * truth) / den) if den > 0 else float("nan")


def running_scale(pred, truth, t, window: float, blocks=None) -> np.ndarray:
    """(n,) the prediction times a causal least-squares scale: at each sample i, k_i pred_i with k_i =
    sum(pred_j truth_j) / sum(pred_j^2) over the samples j of the same block with t_i - window <= t_j < t_i
    (before i only); NaN until a block has ``window`` s behind the sample. pred, truth, t (n,); blocks (n,)
    ints, one per contiguous stretch (default one)."""
    pred, truth, t = (np.asarray(a, dtype=float) for a in (pred, truth, t))
    blocks = np.zeros(len(t), int) if blocks is None else np.asarray(blocks)
    out = np.full(len(t), np.nan)
    for b in np.unique(blocks):
        idx = np.flatnonzero(blocks == b)
        p, y, tb = pred[idx], truth[idx], t[idx]
        cpp = np.concatenate([[0.0], np.cumsum(p * p)])
        cpy = np.concatenate([[0.0], np.cumsum(p * y)])
        i = np.arange(len(tb))
        lo = np.searchsorted(tb, tb - window, side="left")
        den = cpp[i] - cpp[lo]
        ok = (tb - tb[0] >= window) & (den > 0)
        out[idx[ok]] = (cpy[i] - cpy[lo])[ok] / den[ok] * p[ok]
    return out


def spread(values) -> dict:
    """min, median and max of ``values`` (floats)."""
    v = np.asarray(values, dtype=float)
    return {"min": float(v.min()), "median": float(np.median(v)), "max": float(v.max())}


def quat_exp(rotvec: np.ndarray) -> np.ndarray:
    """Unit quaternions [w, x, y, z] (..., 4) of rotation vectors (..., 3) rad."""
    angle = np.linalg.norm(rotvec, axis=-1, keepdims=True)
    half = 0.5 * angle
    k = np.where(angle > 1e-12, np.sin(half) / np.maximum(angle, 1e-300), 0.5)
    return np.concatenate([np.cos(half), rotvec * k], axis=-1)


def constant_velocity(start: dict, h: float) -> dict:
    """The baseline: position moves on with the start velocity, the attitude turns on with the start body
    rate (q0 exp(omega0 h), body frame), velocity and body rate stay."""
    return {"pos": start["pos"] + h * start["vel"], "vel": start["vel"],
            "quat": quat_mul(start["quat"], quat_exp(h * start["omega"])), "omega": start["omega"]}


def body_to_world(quat: np.ndarray, v: np.ndarray) -> np.ndarray:
    """R v for body vectors v (N, 3) at attitudes quat (N, 4)."""
    qv = np.concatenate([np.zeros(v.shape[:-1] + (1,)), v], -1)
    return quat_mul(quat_mul(quat, qv), quat_conj(quat))[..., 1:]
