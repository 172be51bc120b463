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
from visrl.plots import policy as _policy
from visrl.plots.common import (
    NEUTRAL,
    OKABE_ITO,
    ROLES,
    band,
    colour,
    finish,
    readable_log_axis,
)

METRIC_LABELS = {"steps": "steps per episode", "sum_abs_dq": "sum of |dQ| per episode", "return": "return"}


def condition_colour(name, k: int = 0) -> str:
    """Palette colour of a condition name: its state kind (absolute / vision / random), else its
    action set (a name containing "extended" / "baseline"), else the k-th Okabe-Ito colour."""
    name = str(name)
    first = name.split(" ")[0]
    if first in ROLES["state"] and (name == first or first == "random"):
        return colour("state", first)
    for acts in ("extended", "baseline"):
        if acts in name:
            return colour("actions", acts)
    spare = [OKABE_ITO[c] for c in ("green", "purple", "vermillion", "blue", "yellow", "sky_blue", "orange")]
    return spare[k % len(spare)] if k >= 0 else NEUTRAL


def plot_learning_curves(
    frame: pd.DataFrame,
    hue: str = "condition",
    metrics: Sequence[str] = ("steps", "sum_abs_dq"),
    block: int = 20,
    log: bool = True,
    order: Sequence[str] | None = None,
    title: str = "",
):
    """Block means (blocks of ``block`` episodes) of each metric per ``hue`` group, with 95% CI bands."""
    order = list(order) if order is not None else list(dict.fromkeys(frame[hue]))
    fig, axes = plt.subplots(1, len(metrics), figsize=(5.2 * len(metrics), 3.6), squeeze=False)
    palette = {name: condition_colour(name, k) for k, name in enumerate(order)}
    for ax, metric in zip(axes[0], metrics):
        cur = block_curves(frame, metric, block, [hue])
        for name in order:
            g = cur[cur[hue] == name]
            if g.empty or not np.isfinite(g["mean"]).any():
                continue
            band(ax, g["episode"], g["lo"], g["hi"], g["mean"], marker="o", ms=3, color=palette[name], label=str(name))
        if log:
            ax.set_yscale("log")
        ax.set_xlabel(f"episode (means of blocks of {block})")
        ax.set_ylabel(METRIC_LABELS.get(metric, metric) + (" (log)" if log else ""))
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    return finish(fig, title)


def plot_last_episodes_box(
    frame: pd.DataFrame,
    n_last: int,
    x: str = "condition",
    hue: str | None = None,
    value: str = "steps",
    order: Sequence[str] | None = None,
    log: bool = True,
    ax=None,
    title: str = "",
):
    """Box plots of ``value`` over each run's last ``n_last`` episodes (pooled over runs).

    A black diamond with error bar marks the mean over runs of the runs' means and its 95% CI.
    """
    last = frame.groupby(["condition", "run"] if "condition" in frame else ["run"])["episode"].transform("max")
    sub = frame[frame["episode"] > last - n_last]
    order = list(order) if order is not None else list(dict.fromkeys(sub[x]))
    fig, ax = plt.subplots(figsize=(max(4.0, 1.3 * len(order) + 1.5), 3.8)) if ax is None else (ax.figure, ax)
    # with a hue, one colour per hue level and a legend; without, one per box and none
    keys = list(dict.fromkeys(sub[hue])) if hue else order
    sns.boxplot(
        data=sub,
        x=x,
        y=value,
        hue=hue if hue else x,
        order=order,
        showfliers=False,
        ax=ax,
        **({} if hue else {"legend": False}),
        palette={k: condition_colour(k, i) for i, k in enumerate(keys)},
    )
    if hue is None:
        stats = summarize_runs(run_means(sub, value, [x]), value, [x]).set_index(x)
        for i, name in enumerate(order):
            if name in stats.index:
                m, lo, hi = stats.loc[name, ["mean", "lo", "hi"]]
                ax.errorbar(i, m, yerr=[[m - lo], [hi - m]], fmt="D", color="k", ms=5, capsize=4, zorder=5)
    if log:
        ax.set_yscale("log")
        readable_log_axis(ax)
    ax.set_ylabel(f"{METRIC_LABELS.get(value, value)} (last {n_last} episodes)")
    ax.set_xlabel("condition")
    ax.tick_params(axis="x", labelrotation=20)
    ax.grid(alpha=0.3, axis="y")
    return finish(fig, title, ax=ax)


def plot_ambiguity_map(world: GridWorld, state_string: str = "N0000-00", ax=None):
    """Cells where a North-facing agent has the vision state ``state_string`` (grey), goals coloured."""
    m = world.cells_with_state(state_string)
    fig, ax = plt.subplots(figsize=(4, 4)) if ax is None else (ax.figure, ax)
    ax.imshow(np.where(m, 0.6, 1.0), cmap="gray", vmin=0, vmax=1, extent=(0.5, world.size + 0.5, world.size + 0.5, 0.5))
    _policy.draw_cells(ax, world)
    ax.set_title(f"heading North: {int(m.sum())} of {m.size} cells look like {state_string}", fontsize=9)
    return finish(fig)


def plot_greedy_policy_arrows(
    world: GridWorld, greedy: np.ndarray, seen: np.ndarray, visited: int = 0, ax=None, title: str | None = None
):
    """The greedy policy of a North-facing agent in every cell (:func:`visrl.plots.policy.greedy_policy_map`:
    moves as arrows, turns as glyphs, goal cells left free), with its key below when a new figure is made."""
    new = ax is None
    if new:
        fig, ax = plt.subplots(figsize=(4, 4.6))
    _policy.greedy_policy_map(world, greedy, seen, visited, ax=ax, title=title)
    fig = ax.figure
    if new:
        handles = _policy.policy_key(world)
        fig.legend(handles=handles, loc="lower center", ncol=2, fontsize=7, frameon=False)
        fig.tight_layout(rect=(0, 0.2, 1, 1))
    return fig


def plot_policy_change(change: pd.DataFrame, hue: str = "state", title: str = ""):
    """Share of North-facing cells whose greedy action changed since the previous snapshot (mean, 95% CI)."""
    fig, ax = plt.subplots(figsize=(5.5, 3.4))
    stats = summarize_runs(change, "changed", [hue, "episode"])
    for k, (name, g) in enumerate(stats.groupby(hue, sort=False)):
        c = condition_colour(name, k)
        band(ax, g["episode"], g["lo"], g["hi"], g["mean"], marker="o", ms=3, label=str(name), color=c)
    ax.set_xlabel("episode")
    ax.set_ylabel("share of cells whose greedy\naction changed (heading N)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return finish(fig, title, ax=ax)


def plot_sensitivity_curves(perf: pd.DataFrame, title: str, value: str = "perf", hue: str = "state"):
    """Performance against each swept parameter (others 0.5), one panel per parameter: mean over
    runs with its 95% t interval as error bars (capped, so an interval narrower than the marker
    still shows). ``title`` states the condition (episodes, runs).

    ``perf``: one row per run with columns ``param``, ``x`` (the swept value), ``hue`` and ``value``.
    """
    params = list(dict.fromkeys(perf["param"]))
    fig, axes = plt.subplots(1, len(params), figsize=(4.4 * len(params), 3.7), squeeze=False, sharey=True)
    widest = 0.0  # the largest interval half-width relative to its mean
    for ax, prm in zip(axes[0], params):
        stats = summarize_runs(perf[perf["param"] == prm], value, [hue, "x"])
        half = ((stats["hi"] - stats["lo"]) / 2 / stats["mean"]).fillna(0.0)  # one run: no interval (NaN)
        widest = max(widest, float(np.max(half.to_numpy(), initial=0.0)))
        for k, (name, g) in enumerate(stats.groupby(hue, sort=False)):
            g = g.sort_values("x")
            c = condition_colour(name, k)
            yerr = [g["mean"] - g["lo"], g["hi"] - g["mean"]]
            ax.errorbar(g["x"], g["mean"], yerr=yerr, marker="o", ms=4, capsize=4, label=str(name), color=c)
        ax.set_xlabel(prm + (" (probability of the greedy action)" if prm == "epsilon" else ""))
        ax.set_title(f"{prm} swept, the other two at 0.5", fontsize=9)
        ax.set_yscale("log")
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("mean steps per episode (log)")
    readable_log_axis(axes[0, 0])  # the panels share it
    axes[0, 0].legend(fontsize=8, title="states", title_fontsize=8)
    if widest < 0.1:  # say so rather than leave the reader looking for the bars
        title += f"\n(every interval within {widest:.0%} of its mean: most are hidden by their marker)"
    return finish(fig, title)


def plot_heatmap(
    perf: pd.DataFrame,
    title: str,
    value: str = "perf",
    row: str = "epsilon",
    col: str = "alpha",
    panel: str = "state",
):
    """Mean steps over runs on a ``row`` x ``col`` grid, one panel per ``panel`` value: the cells
    print the mean steps and are coloured on a log scale whose colourbar is labelled in steps too.
    ``title`` states the condition (gamma, episodes, runs)."""
    panels = list(dict.fromkeys(perf[panel]))
    fig, axes = plt.subplots(1, len(panels), figsize=(4.8 * len(panels), 4.2), squeeze=False)
    means = perf.groupby([panel, row, col])[value].mean()
    norm = LogNorm(vmin=means.min(), vmax=means.max())
    for ax, name in zip(axes[0], panels):
        grid = means.loc[name].unstack(col).sort_index(ascending=False)
        sns.heatmap(
            grid,
            ax=ax,
            annot=grid.round(0).astype(int),
            fmt="d",
            cmap="viridis_r",
            norm=norm,
            cbar_kws={"label": "mean steps per episode (log colour scale)"},
            annot_kws={"fontsize": 7},
        )
        readable_log_axis(ax.collections[0].colorbar.ax)
        ax.set_title(f"{name} states", fontsize=10)
        ax.set_xlabel(f"{col} (learning rate)" if col == "alpha" else col)
        ax.set_ylabel(row + " (P(greedy))" if row == "epsilon" else row)
    return finish(fig, title)


def plot_distinct_states(
    table: pd.DataFrame, x: str = "size", hue: str = "state", value: str = "n_states", title: str = ""
):
    """Distinct states in the Q table per world size and state kind (mean over runs, 95% CI)."""
    fig, ax = plt.subplots(figsize=(5, 3.5))
    stats = summarize_runs(table, value, [hue, x])
    for k, (name, g) in enumerate(stats.groupby(hue, sort=False)):
        ax.errorbar(
            g[x],
            g["mean"],
            yerr=[g["mean"] - g["lo"], g["hi"] - g["mean"]],
            marker="o",
            capsize=3,
            label=str(name),
            color=condition_colour(name, k),
        )
    ax.set_yscale("log")
    ax.set_xlabel("world size (cells per side)")
    ax.set_ylabel("distinct states seen (log)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return finish(fig, title, ax=ax)
