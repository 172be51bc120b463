"""Figures of notebook 01 (gridworld sensitivity): means over seeded runs with 95% t intervals; box
plots pool the listed episodes of all runs. Colours: the state kind, else the action set."""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import seaborn as sns
from matplotlib.colors import LogNorm

from visrl.analysis.blocks import block_curves, run_means, summarize_runs
from visrl.gridworld.world import GridWorld
from visrl.plots.common import METRIC_LABELS, OKABE_ITO, ROLES, band, colour, errorbars, finish, readable_log_axis
from visrl.plots.policy import draw_cells


def condition_colour(name, k: int = 0) -> str:
    """A condition's colour: its state kind, else its action set, else the k-th spare Okabe-Ito colour."""
    name = str(name)
    first = name.split(" ")[0]
    if first in ROLES["state"] and (name == first or first == "random"):
        return colour("state", first)
    for acts in ("extended", "baseline"):
        if acts in name:
            return colour("actions", acts)
    spare = [OKABE_ITO[c] for c in ("green", "purple", "vermillion", "blue", "yellow", "sky_blue", "orange")]
    return spare[k % len(spare)]


def plot_learning_curves(frame: pd.DataFrame, order: Sequence[str] | None = None, title: str = ""):
    """Block means (blocks of 20 episodes) of the steps and the sum of |dQ| per condition, with 95% CI bands (log)."""
    metrics, block = ("steps", "sum_abs_dq"), 20
    order = list(order) if order is not None else list(dict.fromkeys(frame["condition"]))
    fig, axes = plt.subplots(1, len(metrics), figsize=(5.2 * len(metrics), 3.6), squeeze=False)
    for ax, metric in zip(axes[0], metrics):
        cur = block_curves(frame, metric, block, ["condition"])
        for k, name in enumerate(order):
            g = cur[cur["condition"] == name]
            if len(g) and np.isfinite(g["mean"]).any():
                style = dict(marker="o", ms=3, color=condition_colour(name, k), label=str(name))
                band(ax, g["episode"], g["lo"], g["hi"], g["mean"], **style)
        ax.set(yscale="log", xlabel=f"episode (means of blocks of {block})")
        ax.set_ylabel(METRIC_LABELS.get(metric, metric) + " (log)")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    return finish(fig, title)


def plot_last_episodes_box(frame: pd.DataFrame, n_last: int, order: Sequence[str] | None = None, title: str = ""):
    """Box plots of each run's last ``n_last`` episodes per condition (log), the mean of run means as a diamond."""
    last = frame.groupby(["condition", "run"])["episode"].transform("max")
    sub = frame[frame["episode"] > last - n_last]
    order = list(order) if order is not None else list(dict.fromkeys(sub["condition"]))
    fig, ax = plt.subplots(figsize=(max(4.0, 1.3 * len(order) + 1.5), 3.8))
    palette = {k: condition_colour(k, i) for i, k in enumerate(order)}
    style = dict(order=order, showfliers=False, ax=ax, legend=False, palette=palette)
    sns.boxplot(data=sub, x="condition", y="steps", hue="condition", **style)
    stats = summarize_runs(run_means(sub, "steps", ["condition"]), "steps", ["condition"]).set_index("condition")
    for i, name in enumerate(order):
        if name in stats.index:
            m, lo, hi = stats.loc[name, ["mean", "lo", "hi"]]
            errorbars(ax, [i], [m], [lo], [hi], fmt="D", color="k", ms=5, capsize=4, zorder=5)
    ax.set_yscale("log")
    readable_log_axis(ax)
    ax.set(ylabel=f"{METRIC_LABELS['steps']} (last {n_last} episodes)", xlabel="condition")
    ax.tick_params(axis="x", labelrotation=20)
    ax.grid(alpha=0.3, axis="y")
    return finish(fig, title, ax=ax)


def plot_ambiguity_map(world: GridWorld, state_string: str = "N0000-00"):
    """Cells where a North-facing agent has the vision state ``state_string`` (grey), goals coloured."""
    m = world.cells_with_state(state_string)
    fig, ax = plt.subplots(figsize=(4, 4))
    ax.imshow(np.where(m, 0.6, 1.0), cmap="gray", vmin=0, vmax=1, extent=(0.5, world.size + 0.5, world.size + 0.5, 0.5))
    draw_cells(ax, world)
    ax.set_title(f"heading North: {int(m.sum())} of {m.size} cells look like {state_string}", fontsize=9)
    return finish(fig)


def plot_policy_change(change: pd.DataFrame, title: str = ""):
    """Share of North-facing cells whose greedy action changed since the previous snapshot (mean, 95% CI)."""
    fig, ax = plt.subplots(figsize=(5.5, 3.4))
    stats = summarize_runs(change, "changed", ["state", "episode"])
    for k, (name, g) in enumerate(stats.groupby("state", sort=False)):
        c = condition_colour(name, k)
        band(ax, g["episode"], g["lo"], g["hi"], g["mean"], marker="o", ms=3, label=str(name), color=c)
    ax.set(xlabel="episode", ylabel="share of cells whose greedy\naction changed (heading N)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return finish(fig, title, ax=ax)


def plot_sensitivity_curves(perf: pd.DataFrame, title: str):
    """Performance against each swept parameter (others 0.5), mean over runs with capped 95% bars (visible under the
    marker)."""
    params = list(dict.fromkeys(perf["param"]))
    fig, axes = plt.subplots(1, len(params), figsize=(4.4 * len(params), 3.7), squeeze=False, sharey=True)
    widest = 0.0  # the largest interval half-width relative to its mean
    for ax, prm in zip(axes[0], params):
        stats = summarize_runs(perf[perf["param"] == prm], "perf", ["state", "x"])
        half = ((stats["hi"] - stats["lo"]) / 2 / stats["mean"]).fillna(0.0)  # one run: no interval (NaN)
        widest = max(widest, float(np.max(half.to_numpy(), initial=0.0)))
        for k, (name, g) in enumerate(stats.groupby("state", sort=False)):
            g = g.sort_values("x")
            style = dict(marker="o", ms=4, capsize=4, label=str(name), color=condition_colour(name, k))
            errorbars(ax, g["x"], g["mean"], g["lo"], g["hi"], **style)
        ax.set(xlabel=prm + (" (probability of the greedy action)" if prm == "epsilon" else ""), yscale="log")
        ax.set_title(f"{prm} swept, the other two at 0.5", fontsize=9)
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("mean steps per episode (log)")
    readable_log_axis(axes[0, 0])  # the panels share it
    axes[0, 0].legend(fontsize=8, title="states", title_fontsize=8)
    if widest < 0.1:  # say so rather than leave the reader looking for the bars
        title += f"\n(every interval within {widest:.0%} of its mean: most are hidden by their marker)"
    return finish(fig, title)


def plot_heatmap(perf: pd.DataFrame, title: str):
    """Mean steps on an epsilon x alpha grid per state kind, printed in the cells, coloured on a log scale."""
    panels = list(dict.fromkeys(perf["state"]))
    fig, axes = plt.subplots(1, len(panels), figsize=(4.8 * len(panels), 4.2), squeeze=False)
    means = perf.groupby(["state", "epsilon", "alpha"])["perf"].mean()
    cells = dict(fmt="d", cmap="viridis_r", norm=LogNorm(vmin=means.min(), vmax=means.max()), annot_kws={"fontsize": 7})
    for ax, name in zip(axes[0], panels):
        grid = means.loc[name].unstack("alpha").sort_index(ascending=False)
        colourbar = {"label": "mean steps per episode (log colour scale)"}
        sns.heatmap(grid, ax=ax, annot=grid.round(0).astype(int), cbar_kws=colourbar, **cells)
        readable_log_axis(ax.collections[0].colorbar.ax)
        ax.set_title(f"{name} states", fontsize=10)
        ax.set(xlabel="alpha (learning rate)", ylabel="epsilon (P(greedy))")
    return finish(fig, title)


def plot_distinct_states(table: pd.DataFrame, title: str = ""):
    """Distinct states in the Q table (column ``n_states``) per world size and state kind (mean over runs, 95% CI)."""
    fig, ax = plt.subplots(figsize=(5, 3.5))
    stats = summarize_runs(table, "n_states", ["state", "size"])
    for k, (name, g) in enumerate(stats.groupby("state", sort=False)):
        style = dict(marker="o", capsize=3, label=str(name), color=condition_colour(name, k))
        errorbars(ax, g["size"], g["mean"], g["lo"], g["hi"], **style)
    ax.set(yscale="log", xlabel="world size (cells per side)", ylabel="distinct states seen (log)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return finish(fig, title, ax=ax)
