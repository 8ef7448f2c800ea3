"""Figures (matplotlib, Agg backend): the paper's Figs. 12, 14, 15 and 16 for a set of
tip-following results. Millimetres on the axes, SI inside."""

from __future__ import annotations

from pathlib import Path as FsPath

import numpy as np

__all__ = ["reproduce_figures", "plot_robot_3d", "pyplot"]


def pyplot():
    """``matplotlib.pyplot`` on the Agg backend (files only, no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_robot_3d(ax, path, key_points_seq, *, every: int = 25, label_path: str = "path",
                  colorbar: bool = True):
    """Draw the path (``path.vertices``, m) and the arm every ``every`` steps on a 3-D axis:
    the key points ``key_points_seq`` ``(T+1, n+1, 3)`` (m) as a polyline, coloured by step
    (a colour bar says which), with a legend for path and arm. Axes in mm."""
    plt = pyplot()
    pv = path.vertices * 1e3
    ax.plot(pv[:, 0], pv[:, 1], pv[:, 2], "k--", lw=1, label=label_path)
    last = len(key_points_seq) - 1
    idx = list(range(0, len(key_points_seq), every))
    if idx[-1] != last:
        idx.append(last)
    cmap = plt.get_cmap("viridis")
    norm = plt.Normalize(0, max(1, last))
    for n, i in enumerate(idx):
        k = key_points_seq[i] * 1e3
        ax.plot(k[:, 0], k[:, 1], k[:, 2], "o-", ms=3, lw=2, color=cmap(norm(i)),
                label="arm (key points K0..Kn)" if n == 0 else None)
    if colorbar:
        sm = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
        ax.figure.colorbar(sm, ax=ax, shrink=0.55, pad=0.2, label="arm drawn at step")
    ax.legend(fontsize=8, loc="upper left")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)")


def reproduce_figures(out: FsPath, results: dict, path) -> list[str]:
    """Write fig12_robot_3d.png, fig14_tip_position.png, fig15_cable_lengths.png and
    fig16_tracking_error.png into ``out``; return their paths."""
    plt = pyplot()
    out = FsPath(out)
    ref = results["exact"]
    files = []

    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    plot_robot_3d(ax, path, ref.key_points)
    ax.set_title("Fig. 12 analogue: the arm following the spiral (exact)")
    f = out / "fig12_robot_3d.png"
    fig.savefig(f, dpi=110)
    plt.close(fig)
    files.append(str(f))

    steps = np.arange(len(ref.feeds))
    files.append(_lines(plt, out / "fig14_tip_position.png", steps, ref.key_points[:, -1] * 1e3,
                        [f"K8 {c}" for c in "xyz"], "position (mm)",
                        "Fig. 14 analogue: terminal point K8"))
    dl = (ref.cable_lengths[:, -1, :] - ref.robot.disc_spacing) * 1e3
    files.append(_lines(plt, out / "fig15_cable_lengths.png", steps, dl,
                        [f"cable {c} ({n})" for c, n in enumerate(["+y", "+z", "-y", "-z"])],
                        "length change (mm)", "Fig. 15 analogue: cables of the terminal section"))

    fig, ax = plt.subplots(figsize=(7, 4))
    for m, r in results.items():
        err = np.maximum(r.tip_error[1:], 1e-16) * 1e3
        ax.semilogy(steps[1:], err, label=f"{m} (RMSE {r.tip_rmse * 1e3:.2e} mm)")
    ax.set_xlabel("step")
    ax.set_ylabel("tip error (mm)")
    ax.set_title("Fig. 16 analogue: distance of K8 to the continuous path")
    # below the axes: inside, the legend covers the exact and bisection curves
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.18), ncol=2,
              frameon=False)
    ax.grid(alpha=0.3, which="both")
    f = out / "fig16_tracking_error.png"
    fig.savefig(f, dpi=110, bbox_inches="tight")
    plt.close(fig)
    files.append(str(f))
    return files


def _lines(plt, path: FsPath, x, ys, labels, ylabel: str, title: str) -> str:
    """One PNG of the columns of ``ys`` against ``x`` (steps); returns its path."""
    fig, ax = plt.subplots(figsize=(7, 4))
    for c, label in enumerate(labels):
        ax.plot(x, ys[:, c], label=label)
    ax.set_xlabel("step")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend()
    ax.grid(alpha=0.3)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return str(path)
