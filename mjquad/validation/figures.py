"""The validation figures (matplotlib, Agg; each function writes one PNG and returns nothing):

- :func:`overlay`: predicted position at the overlay horizon (0.5 s) against Vicon, per axis, for up to
  ``n`` flights;
- :func:`error_growth`: pooled RMSE against horizon, the model beside both baselines, one panel per quantity;
- :func:`specific_force`: body-z specific force against time: the model's (from PWM and voltage), the IMU's
  and Vicon's, for up to ``n`` flights.
"""
from __future__ import annotations

from mjquad.validation.run import QUANTITIES, FlightResult

LABELS = {"model": "identified model", "literature": "literature model",
          "baseline_constant_velocity": "constant velocity / body rate", "translational": "translational only"}


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def overlay(results: list[FlightResult], path, *, n: int = 4, model: str = "model") -> None:
    plt = _plt()
    used = [r for r in results if not r.skipped][:n]
    fig, axes = plt.subplots(max(len(used), 1), 3, figsize=(13, 2.6 * max(len(used), 1)), squeeze=False)
    for row, r in zip(axes, used):
        for k, ax in enumerate(row):
            ax.plot(r.overlay["t"], r.overlay["vicon"][:, k], "k-", lw=1.2, label="Vicon")
            ax.plot(r.overlay["t"], r.overlay[model][:, k], ".", ms=2.5, label=f"{LABELS.get(model, model)}, 0.5 s")
            ax.set_ylabel(f"{'xyz'[k]} (m)")
            ax.set_title(f"{r.name}", fontsize=8)
        row[0].legend(fontsize=7, loc="best")
    for ax in axes[-1]:
        ax.set_xlabel("window start + 0.5 s (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def error_growth(summary: dict, path) -> None:
    """From ``summarise(...)['pooled']['horizons']``."""
    plt = _plt()
    hz = summary
    hs = sorted(hz, key=float)
    x = [float(h) for h in hs]
    fig, axes = plt.subplots(1, 4, figsize=(15, 3.4))
    for ax, (q, key) in zip(axes, QUANTITIES):
        ax.plot(x, [hz[h][key] for h in hs], "o-", label=LABELS["model"])
        cv = [hz[h]["baseline_constant_velocity"][key] for h in hs]
        ax.plot(x, cv, "s--", label=LABELS["baseline_constant_velocity"])
        if "baseline_literature_model" in hz[hs[0]]:
            ax.plot(x, [hz[h]["baseline_literature_model"][key] for h in hs], "^:", label=LABELS["literature"])
        if key in hz[hs[0]].get("translational_only", {}):
            ax.plot(x, [hz[h]["translational_only"][key] for h in hs], "d-.", label=LABELS["translational"])
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xticks(x, [f"{v:g}" for v in x])
        ax.set_xlabel("horizon (s)")
        ax.set_ylabel(key.replace("_rmse_", " RMSE (").replace("mps", "m/s").replace("radps", "rad/s") + ")")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def specific_force(results: list[FlightResult], path, *, n: int = 3, model: str = "model",
                   seconds: float = 8.0) -> None:
    plt = _plt()
    used = [r for r in results if not r.skipped][:n]
    fig, axes = plt.subplots(max(len(used), 1), 1, figsize=(13, 2.8 * max(len(used), 1)), squeeze=False)
    for ax, r in zip(axes[:, 0], used):
        t, imu, vicon = r.sf_t, r.sf_imu, r.sf_vicon
        assert t is not None and imu is not None and vicon is not None     # a result not skipped has them
        keep = t <= t[0] + seconds
        ax.plot(t[keep], imu[keep], lw=0.8, label="IMU")
        ax.plot(t[keep], vicon[keep], lw=0.8, label="Vicon")
        ax.plot(t[keep], r.sf_pred[model][keep], lw=1.2, label=f"{LABELS.get(model, model)} (PWM, Vbat)")
        ax.set_ylabel("body-z specific force (m/s²)")
        ax.set_title(r.name, fontsize=8)
        ax.legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def pick(results: list[FlightResult], n: int) -> list[FlightResult]:
    """Up to n results spread over the trajectory types (first of each type, then the rest)."""
    used = [r for r in results if not r.skipped]
    seen, first, rest = set(), [], []
    for r in used:
        (rest if r.trajectory in seen else first).append(r)
        seen.add(r.trajectory)
    return (first + rest)[:n] if used else []

