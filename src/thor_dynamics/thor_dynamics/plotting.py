"""Time-history plots of a recording (uses only the topics every recording has).

What is wrong with the data (a truncated recording, NaN samples: :func:`thor_dynamics.report.data_quality`)
is written under each figure's title and into ``data_quality.md`` beside the figures.
"""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from thor_msgs_py.recording import Recording


def mocap_vertical_velocity(t: np.ndarray, z: np.ndarray, window_s: float = 0.05) -> np.ndarray:
    """vel_z from mocap positions: central differences over +-window/2 (m/s)."""
    if len(t) < 3:
        return np.full_like(z, np.nan)
    out = np.empty_like(z)
    half = window_s / 2
    lo = np.searchsorted(t, t - half, side="left")
    hi = np.searchsorted(t, t + half, side="right") - 1
    hi = np.maximum(hi, np.minimum(lo + 1, len(t) - 1))
    dt = t[hi] - t[lo]
    ok = dt > 0
    out[ok] = (z[hi] - z[lo])[ok] / dt[ok]
    out[~ok] = np.nan
    return out


def plot_recording(rec: Recording, out_dir: str | Path, title: str = "",
                   notes: Sequence[str] | None = None) -> list[Path]:
    """Write ``timeseries.png`` (omega_z, vel_z, pos_z, actuators) and ``track_xy.png``, and
    ``data_quality.md`` when ``notes`` (default: :func:`~thor_dynamics.report.data_quality`
    of ``rec``) has any; returns the paths written."""
    from .report import data_quality

    notes = data_quality(rec) if notes is None else list(notes)
    caption = _caption(notes)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    gt = rec.ground_truth
    fig, axes = plt.subplots(4, 1, figsize=(10, 11), sharex=True)
    ax = axes[0]
    ax.plot(rec.imu.t, rec.imu.gyro[:, 2], lw=0.6, label="gyro (IMU)")
    ax.set_ylabel("omega_z [rad/s]")
    ax = axes[1]
    vz = mocap_vertical_velocity(rec.pose.t, rec.pose.position[:, 2])
    ax.plot(rec.pose.t, vz, lw=0.7, label="mocap (differentiated)")
    if gt is not None:
        ax.plot(gt.t, gt.velocity_world[:, 2], "--", lw=0.7, label="ground truth")
    ax.set_ylabel("vel_z [m/s]")
    ax = axes[2]
    ax.plot(rec.pose.t, rec.pose.position[:, 2], lw=0.8, label="mocap")
    ax.set_ylabel("pos_z [m]")
    ax = axes[3]
    a = rec.actuators
    for i, name in enumerate(a.names):
        if name.startswith("motor"):
            ax.plot(a.t, a.positions[:, i], lw=0.7, label=name)
    ax.set_ylabel("throttle [-]")
    ax2 = ax.twinx()
    for i, name in enumerate(a.names):
        if name.startswith("flap"):
            ax2.plot(a.t, a.positions[:, i], ":", lw=0.9, label=name)
    ax2.set_ylabel("flap [rad]")
    ax.set_xlabel("t [s]")
    for axx in axes:
        axx.grid(True, alpha=0.3)
        axx.legend(loc="upper right", fontsize=7)
    ax2.legend(loc="lower right", fontsize=7)
    fig.suptitle((title or str(rec.path)) + caption, color="firebrick" if caption else "black")
    fig.tight_layout()
    p1 = out / "timeseries.png"
    fig.savefig(p1, dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 6))
    pos = rec.pose.position
    ax.plot(pos[:, 0], pos[:, 1], lw=0.6)
    if len(pos):
        ax.plot(pos[0, 0], pos[0, 1], "go", label="start")
        ax.plot(pos[-1, 0], pos[-1, 1], "rs", label="end")
    ax.set_xlabel("Pos_x (east) [m]")
    ax.set_ylabel("Pos_y (north) [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("x-y track (mocap)" + caption, color="firebrick" if caption else "black", fontsize=9)
    fig.tight_layout()
    p2 = out / "track_xy.png"
    fig.savefig(p2, dpi=110)
    plt.close(fig)
    paths = [p1, p2]
    if notes:
        p3 = out / "data_quality.md"
        p3.write_text(f"# Data quality: {title or rec.path}\n\n" + "".join(f"* {n}\n" for n in notes),
                      encoding="utf-8")
        paths.append(p3)
    return paths


def _caption(notes: Sequence[str]) -> str:
    """A short second title line for the figures, '' when the data has nothing wrong."""
    if not notes:
        return ""
    short = [n.split(":")[0] if n.startswith("The recording is truncated") else n.split(" (first")[0]
             for n in notes if not n.startswith("Reader: ")]
    return "\n" + "; ".join(short or ["see data_quality.md"])
