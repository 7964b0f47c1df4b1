"""Figures of the FT-b tables: rate surfaces (Fig. 18) and trajectory length (Fig. 19). Headless (Agg)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .tables import FtTable


def plot_tables(table: FtTable, out_dir: str | Path, n_grid: int = 60) -> list[Path]:
    """Write ``ft_rates_surface.png`` (Fig. 18) and ``ft_length.png`` (Fig. 19) to ``out_dir``.

    Parameters
    ----------
    table : FtTable
    out_dir : path
        Created if missing.
    n_grid : int
        Resolution of the interpolated surfaces per axis.

    Returns
    -------
    list of Path
        The files written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    yaw = np.linspace(-np.pi, np.pi, n_grid)
    tf = np.asarray(table.t_f(yaw))
    s = np.linspace(0.0, 1.0, n_grid)
    yy, ss = np.meshgrid(yaw, s, indexing="ij")
    tt = ss * tf[:, None]  # the surface stops at t_f(yaw): the table is clamped there
    w = table.rates(tt, yy)
    pts_t = table.t_s.ravel()
    pts_y = np.repeat(table.yaw_rad, table.t_s.shape[1])
    fig = plt.figure(figsize=(15, 4.8))
    for i, name in enumerate(("x", "y", "z")):
        ax = fig.add_subplot(1, 3, i + 1, projection="3d")
        ax.plot_surface(yy, tt, w[..., i], cmap="viridis", linewidth=0, alpha=0.85)
        ax.scatter(pts_y, pts_t, table.omega_rad_s[..., i].ravel(), s=1.5, c="k")
        ax.set_xlabel("initial yaw (rad)")
        ax.set_ylabel("t (s)")
        ax.set_zlabel(f"w_{name} (rad/s)")
        ax.set_title(f"F_{name}(t, yaw_init)")
    fig.suptitle(f"FT-b body-rate tables, {table.meta.get('vehicle', '?')} (Fig. 18)")
    fig.tight_layout()
    f1 = out / "ft_rates_surface.png"
    fig.savefig(f1, dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6.5, 4))
    ax.plot(yaw, tf, "-", label="linear interpolation")
    ax.plot(table.yaw_rad, table.t_f_s, "k.", label="optimised")
    ax.set_xlabel("initial yaw, relative to the target heading (rad, clockwise)")
    ax.set_ylabel("t_f (s)")
    ax.set_title("FT-b trajectory length (Fig. 19)")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    f2 = out / "ft_length.png"
    fig.savefig(f2, dpi=110)
    plt.close(fig)
    return [f1, f2]
