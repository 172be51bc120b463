"""Figures of notebook 04: the corridor's plan, the drone's paths and the learning curves."""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

MARKER_COLOURS = {"red": "tab:red", "blue": "tab:blue"}


def corridor_plan(task, ax=None, start: bool = True):
    """Top-down plan: walls (black), flight area (light grey), markers, fixed start (arrow)."""
    from matplotlib.patches import Rectangle

    if ax is None:
        _fig, ax = plt.subplots(figsize=(4, 4))
    for xmin, xmax, ymin, ymax in task.flight_area:
        ax.add_patch(Rectangle((xmin, ymin), xmax - xmin, ymax - ymin, color="0.92", zorder=0, lw=0))
    for x1, y1, x2, y2 in task.walls:
        ax.plot([x1, x2], [y1, y2], color="k", lw=2, zorder=1)
    for m in task.markers:
        seg = m.endpoints(0.05)
        ax.plot(seg[:, 0], seg[:, 1], color=MARKER_COLOURS[m.colour], lw=6, solid_capstyle="butt", zorder=3)
    if start:
        x0, y0, h0 = task.fixed_start
        th = h0 * 2 * np.pi / 16
        ax.annotate("", (x0 + 0.6 * np.sin(th), y0 + 0.6 * np.cos(th)), (x0, y0),
                    arrowprops=dict(arrowstyle="->", color="k", lw=1.5), zorder=4)
        ax.plot([x0], [y0], "ko", ms=4, zorder=4)
    xmin, xmax, ymin, ymax = task.bounds
    ax.set_xlim(xmin - 0.3, xmax + 0.3)
    ax.set_ylim(ymin - 0.3, ymax + 0.3)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    return ax


def trajectory_grid(task, traj: pd.DataFrame, episodes: Sequence[int], runs: Sequence[int], ncols: int = 4,
                    extra: dict | None = None):
    """One panel per training stage (episode): the recorded paths of ``runs`` on the plan.

    ``traj``: the engine's trajectory frame (run, episode, step, x, y, ...). ``extra``:
    optional ``{title: [(x, y), ...]}`` panels appended at the end (e.g. the rule-based
    controller's path).
    """
    panels = [(f"episode {e}", traj[traj.episode == e]) for e in episodes]
    extra = extra or {}
    n = len(panels) + len(extra)
    nrows = int(np.ceil(n / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(3.0 * ncols, 3.0 * nrows), squeeze=False)
    cmap = plt.get_cmap("viridis")
    for ax, (title, sub) in zip(axes.ravel(), panels):
        corridor_plan(task, ax)
        lens = []
        for k, r in enumerate(runs):
            path = sub[sub.run == r].sort_values("step")
            if path.empty:
                continue
            lens.append(len(path) - 1)
            ax.plot(path.x, path.y, "-", color=cmap(k / max(len(runs) - 1, 1)), lw=1.0, alpha=0.8, zorder=2)
        ax.set_title(f"{title}: steps {', '.join(map(str, lens))}", fontsize=8)
    for ax, (title, path) in zip(axes.ravel()[len(panels):], extra.items()):
        corridor_plan(task, ax)
        p = np.asarray(path)
        ax.plot(p[:, 0], p[:, 1], "-", color="tab:orange", lw=1.2, zorder=2)
        ax.set_title(title, fontsize=8)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    fig.tight_layout()
    return fig


def curves_with_band(curves: pd.DataFrame, y: str, lo: str, hi: str, ax, label: str, logy: bool = False, color=None):
    """One line with its interval band (grouped run means by block)."""
    line, = ax.plot(curves.episode, curves[y], marker="o", ms=3, label=label, color=color)
    ax.fill_between(curves.episode, curves[lo], curves[hi], alpha=0.2, color=line.get_color())
    if logy:
        ax.set_yscale("log")
    ax.grid(alpha=0.3)
    return ax
