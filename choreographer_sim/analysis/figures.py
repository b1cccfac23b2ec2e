"""Figures in the paper's colours (cold #4C72B0, warm #DD8452, optimal #55A868; auto #8172B3), matplotlib Agg."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from choreographer_sim.analysis.flightlog import PathArrays
from choreographer_sim.analysis.tables import CATEGORIES, Cell, mean_ci

COLD, WARM, OPTIMAL, FLOWN, AUTO = "#4C72B0", "#DD8452", "#55A868", "#555555", "#8172B3"
MODE_COLOURS = {"cold": COLD, "warm": WARM, "auto": AUTO}


def iterations_figure(cells: dict[tuple[str, str], Cell], path: Path) -> Path:
    """Per-category horizontal bars: mean QP iterations with one standard deviation, per mode flown."""
    fig, ax = plt.subplots(figsize=(6, 3.6))
    y = np.arange(len(CATEGORIES))
    modes = [m for m in MODE_COLOURS if any(cells.get((c, m)) and cells[(c, m)].n for c in CATEGORIES)] or ["cold"]
    height = 0.76 / len(modes)
    for k, mode in enumerate(modes):
        means = [cells[(c, mode)].qp_iterations for c in CATEGORIES]
        stds = [cells[(c, mode)].qp_iterations_std for c in CATEGORIES]
        ax.barh(y + (k - (len(modes) - 1) / 2) * height, np.nan_to_num(means), height=height,
                xerr=np.nan_to_num(stds), color=MODE_COLOURS[mode], label=mode, capsize=3)
    ax.set_yticks(y, CATEGORIES)
    ax.invert_yaxis()
    ax.set_xlabel("OSQP iterations to converge (mean, 1 std)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def paired_figure(paired: dict[str, list[tuple[float, float, str]]], path: Path) -> Path:
    """Each instance a line from cold to warm; black group means with 95 % confidence intervals."""
    cats = [c for c in CATEGORIES if paired.get(c)] or list(CATEGORIES)
    fig, axes = plt.subplots(1, len(cats), figsize=(2.6 * len(cats), 3.4), sharey=True, squeeze=False)
    for ax, cat in zip(axes[0], cats):
        rows = paired.get(cat, [])
        for cold, warm, _ in rows:
            ax.plot([0, 1], [cold, warm], color="#999999", lw=0.8, alpha=0.7)
            ax.scatter([0], [cold], color=COLD, s=12, zorder=3)
            ax.scatter([1], [warm], color=WARM, s=12, zorder=3)
        for x, col in ((0, 0), (1, 1)):
            m, h = mean_ci([r[col] for r in rows])
            if np.isfinite(m):
                ax.errorbar([x], [m], yerr=[[0 if not np.isfinite(h) else h]], color="black", marker="s", capsize=4,
                            zorder=4)
        ax.set_xticks([0, 1], ["cold", "warm"])
        ax.set_title(cat, fontsize=9)
        ax.set_xlim(-0.3, 1.3)
    axes[0][0].set_ylabel("OSQP iterations")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _yaw_pitch_roll(q: np.ndarray) -> np.ndarray:
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1, 1))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.column_stack([roll, pitch, yaw])


def trajectory_figure(title: str, curves: dict[str, PathArrays], path: Path) -> Path:
    """Path (x-y view) plus position and attitude (roll, pitch, yaw) against time for each curve."""
    colours = {"cold guess": COLD, "warm guess": WARM, "auto guess": AUTO, "optimal": OPTIMAL, "flown": FLOWN}
    styles = {"cold guess": "--", "warm guess": "--", "auto guess": "--", "optimal": "-", "flown": ":"}
    fig = plt.figure(figsize=(10, 6))
    ax_xy = fig.add_subplot(1, 3, 1)
    ax_p = [fig.add_subplot(3, 3, 2 + 3 * i) for i in range(3)]
    ax_a = [fig.add_subplot(3, 3, 3 + 3 * i) for i in range(3)]
    for name, arr in curves.items():
        if arr is None or arr.position.shape[0] == 0:
            continue
        c, s = colours.get(name, "black"), styles.get(name, "-")
        ax_xy.plot(arr.position[:, 0], arr.position[:, 1], s, color=c, label=name)
        t = arr.t
        rpy = _yaw_pitch_roll(arr.orientation)
        for i in range(3):
            ax_p[i].plot(t, arr.position[:, i], s, color=c)
            ax_a[i].plot(t, np.degrees(rpy[:, i]), s, color=c)
    ax_xy.set_xlabel("x [m]")
    ax_xy.set_ylabel("y [m]")
    ax_xy.axis("equal")
    ax_xy.legend(fontsize=7)
    for i, lab in enumerate("xyz"):
        ax_p[i].set_ylabel(f"{lab} [m]", fontsize=8)
    for i, lab in enumerate(("roll", "pitch", "yaw")):
        ax_a[i].set_ylabel(f"{lab} [deg]", fontsize=8)
    ax_p[-1].set_xlabel("t [s]")
    ax_a[-1].set_xlabel("t [s]")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
