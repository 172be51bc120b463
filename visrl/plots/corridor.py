"""Figures of notebook 04: the corridor's plan, the drone's paths, the learning curves and the final block."""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.patches import Rectangle

from visrl.plots.common import OKABE_ITO, band, colour, errorbars, finish, no_ticks, panel_grid, readable_log_axis
from visrl.scene.tasks import N_HEADINGS


def corridor_plan(task, ax, start: bool = True):
    """Top-down plan of a room on ``ax``: walls, flight area (light grey), markers, fixed start (arrow)."""
    for xmin, xmax, ymin, ymax in task.flight_area:
        ax.add_patch(Rectangle((xmin, ymin), xmax - xmin, ymax - ymin, color="0.92", zorder=0, lw=0))
    for x1, y1, x2, y2 in task.walls:
        ax.plot([x1, x2], [y1, y2], color="k", lw=2, zorder=1)
    for m in task.markers:
        seg = m.endpoints(0.05)
        ax.plot(seg[:, 0], seg[:, 1], color=colour("marker", m.colour), lw=6, solid_capstyle="butt", zorder=3)
    if start:
        x0, y0, h0 = task.fixed_start
        th = h0 * 2 * np.pi / N_HEADINGS
        tip = (x0 + 0.6 * np.sin(th), y0 + 0.6 * np.cos(th))
        ax.annotate("", tip, (x0, y0), arrowprops=dict(arrowstyle="->", color="k", lw=1.5), zorder=4)
        ax.plot([x0], [y0], "ko", ms=4, zorder=4)
    xmin, xmax, ymin, ymax = task.bounds
    ax.set(xlim=(xmin - 0.3, xmax + 0.3), ylim=(ymin - 0.3, ymax + 0.3), aspect="equal")
    no_ticks(ax)
    return ax


def trajectory_grid(
    task, traj: pd.DataFrame, episodes: Sequence[int], runs: Sequence[int], ncols: int = 4, extra: dict | None = None
):
    """A panel per training stage with the paths of ``runs``, then one per ``extra`` path ``{title: [(x, y), ...]}``."""
    panels, extra = [(f"episode {e}", traj[traj.episode == e]) for e in episodes], extra or {}
    fig, axes = panel_grid(len(panels) + len(extra), ncols, 3.0, 3.0)
    cmap = plt.get_cmap("viridis")
    for ax, (title, sub) in zip(axes, panels):
        corridor_plan(task, ax)
        lens = []
        for k, r in enumerate(runs):
            path = sub[sub.run == r].sort_values("step")
            if path.empty:
                continue
            lens.append(len(path) - 1)
            ax.plot(path.x, path.y, "-", color=cmap(k / max(len(runs) - 1, 1)), lw=1.0, alpha=0.8, zorder=2)
        ax.set_title(f"{title}: steps {', '.join(map(str, lens))}", fontsize=8)
    for ax, (title, path) in zip(axes[len(panels) :], extra.items()):
        corridor_plan(task, ax)
        p = np.asarray(path)
        ax.plot(p[:, 0], p[:, 1], "--", color=colour("who", "rule-based"), lw=1.2, zorder=2)
        ax.set_title(title, fontsize=8)
    return finish(fig)


def corridor_learning(curve: pd.DataFrame, per_episode: pd.DataFrame, block: int, title: str):
    """Left: steps per episode (log; per-episode mean in grey, grouped run means with 95% interval, median run with
    IQR); right: the success rate. ``curve``: :func:`visrl.chapters.ch04_corridor.learning_curve`'s frame."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    axes[0].plot(per_episode.episode, per_episode.steps, color="0.7", lw=0.6, label="mean over runs, per episode")
    agent = colour("who", "agent")
    for ax, y, lo, hi, label, c in (
        (axes[0], "steps", "lo", "hi", f"grouped run means (blocks of {block}), 95% bootstrap interval", agent),
        (axes[0], "median", "q1", "q3", "median run (block means), IQR", "0.2"),
        (axes[1], "success", "s_lo", "s_hi", "success rate, 95% interval", agent),
    ):
        band(ax, curve.episode, curve[lo], curve[hi], curve[y], marker="o", ms=3, label=label, color=c)
        ax.grid(alpha=0.3)
        ax.set_xlabel("episode")
    axes[0].set_yscale("log")
    readable_log_axis(axes[0])
    axes[0].set_ylabel("steps per episode (log)")
    axes[1].set(ylim=(-0.02, 1.05), ylabel="success rate (goal before the step limit)")
    key = axes[0].get_legend_handles_labels()[0] + axes[1].get_legend_handles_labels()[0]
    return finish(fig, title, rect=(0, 0.12, 1, 1), key=key)


def corridor_final(final: pd.DataFrame, rule_steps: float | None = None, title: str = ""):
    """Each run's final-block mean steps as a dot on a log axis (a stuck run squashes no other), the rule dashed."""
    if "steps" not in final.columns:
        raise ValueError(f"final must have a column 'steps'; has {list(final.columns)}")
    fig, ax = plt.subplots(figsize=(7.2, 3.4))
    v = final["steps"].to_numpy(dtype=float)
    stuck = final["success"].to_numpy() < 1.0 if "success" in final.columns else np.zeros(v.size, dtype=bool)
    x = np.random.default_rng(0).uniform(-0.15, 0.15, v.size)  # fixed jitter: the same figure every time
    ok = f"runs that always reach the goal ({int((~stuck).sum())})"
    ax.scatter(x[~stuck], v[~stuck], s=14, alpha=0.7, color=colour("who", "agent"), ec="none", label=ok, zorder=3)
    if stuck.any():
        style = dict(s=22, fc="none", ec=OKABE_ITO["vermillion"], lw=1.2, zorder=3)
        ax.scatter(x[stuck], v[stuck], label=f"runs with step-limit episodes ({int(stuck.sum())})", **style)
    if v.size:
        q1, med, q3 = np.percentile(v, [25, 50, 75])
        errorbars(ax, [0.35], [med], [q1], [q3], fmt="s", color="black", capsize=4, ms=5, label="median, quartiles")
    if rule_steps is not None:
        rule = colour("who", "rule-based")
        ax.axhline(rule_steps, color=rule, ls="--", lw=1, label="rule-based controller (fixed start)")
    ax.set_yscale("log" if v.size and np.all(v > 0) else "linear")
    ax.set(xlim=(-0.5, 0.6), xticks=[], xlabel=f"trained agent, final block ({v.size} runs, jittered sideways)")
    ax.set_ylabel("steps to the goal (per-run mean, log)")
    ax.grid(alpha=0.3, axis="y", which="both")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0)
    return finish(fig, title, ax=ax)
