"""Matplotlib figures of flights (Agg backend; functions take logs, return or save figures, no simulation)."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from mjquad.controllers.gains import GAIN_NAMES
from mjquad.io import write_atomic
from mjquad.sim import FlightLog
from mjquad.vehicle import state as S

_GAIN_LABELS = GAIN_NAMES


def tracking_figure(log: FlightLog, *, title: str = "", omega_max: float | None = None) -> plt.Figure:
    """Reference vs actual for the six channels, rotor speeds (with the limit omega_max, rad/s), Lyapunov
    functions on a log axis, the gains used over time, and the applied inputs."""
    fig, axes = plt.subplots(5, 2, figsize=(12, 14), sharex=True, constrained_layout=True)
    t = log.time
    act = log.state[:, S.CHANNEL_INDEX]
    for j, (name, unit) in enumerate(zip(S.CHANNEL_NAMES, S.CHANNEL_UNITS)):
        ax = axes.flat[j]
        ax.plot(t, log.reference[:, j, 0], "--", color="0.3", lw=1.2, label="reference")
        ax.plot(t, act[:, j], color=f"C{j}", lw=1.5, label="actual")
        ax.set_ylabel(f"{name} ({unit})")
        ax.grid(alpha=0.3)
        if j == 0:
            ax.legend(loc="best", fontsize=8)
    ax = axes[3, 0]
    for i in range(4):
        ax.plot(t, log.omegas_actual[:, i], lw=1.0, label=f"rotor {i + 1}")
    if omega_max is not None:
        ax.axhline(omega_max, color="r", lw=0.8, ls=":", label="limit")
    ax.set_ylabel("rotor speed (rad/s)")
    ax.legend(loc="best", fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    ax = axes[3, 1]
    for i, name in enumerate(S.INNER_CHANNELS):
        v = np.clip(log.lyapunov[:, i], 1e-14, None)
        ax.semilogy(t, v, lw=1.0, label=f"V {name}")
    ax.set_ylabel("Lyapunov V_i")
    ax.legend(loc="best", fontsize=7, ncol=2)
    ax.grid(alpha=0.3, which="both")
    ax = axes[4, 0]
    for i in range(log.gains.shape[-1]):
        ax.plot(t, log.gains[:, i], lw=1.0, label=_GAIN_LABELS[i] if i < len(_GAIN_LABELS) else f"g{i + 1}")
    ax.set_ylabel("gains used")
    ax.set_xlabel("time (s)")
    ax.legend(loc="best", fontsize=7, ncol=4)
    ax.grid(alpha=0.3)
    ax = axes[4, 1]
    ax.plot(t, log.wrench_applied[:, 0], lw=1.0, color="k", label="thrust T (N)")
    ax.set_ylabel("applied thrust (N)")
    tw = ax.twinx()
    for i, name in enumerate(("tau_x", "tau_y", "tau_z")):
        tw.plot(t, 1e3 * log.wrench_applied[:, 1 + i], lw=1.0, color=f"C{i}", label=f"{name} (mN m)")
    tw.set_ylabel("applied torques (mN m)")
    tw.legend(loc="upper right", fontsize=7)
    ax.set_xlabel("time (s)")
    ax.legend(loc="best", fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    status = "" if log.ok else f" — {log.status}: {log.reason}"
    fig.suptitle((title or "flight") + status)
    return fig


def save(fig: plt.Figure, path: str | Path, *, dpi: int = 90) -> None:
    """Save atomically (temp file in the same folder, then rename) and close the figure."""
    try:
        write_atomic(path, lambda tmp: fig.savefig(tmp, dpi=dpi, format=Path(path).suffix.lstrip(".") or "png"))
    finally:
        plt.close(fig)


def save_convergence(history, path: str | Path, *, reference: float | None = None, title: str = "") -> None:
    """Plot the best cost per generation (log scale) to a PNG; reference: the hand-tuned gains' cost."""
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.semilogy(np.arange(len(history)), history, marker="o", ms=3, label="GA best")
    if reference is not None and reference < 1e5:
        ax.axhline(reference, ls="--", color="gray", label="hand-tuned defaults")
        ax.legend(loc="upper right", fontsize=8)
    ax.set_xlabel("generation")
    ax.set_ylabel("best cost J (dimensionless)")
    ax.grid(alpha=0.3, which="both")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    save(fig, path)
