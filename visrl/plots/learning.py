"""Figures of notebook 02 (room learning experiments): learning curves, final-block boxes, episodes
needed, the camera cross-check (a table: with identical runs a figure's curves would coincide),
performance profiles and the time comparison. Colours: action set = colour, start = line style."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from visrl.analysis.blocks import block_curves, final_means
from visrl.core.stats import mean_ci
from visrl.plots.common import METRIC_LABELS, band, colour, colour_or, condition_style, finish, readable_log_axis


def performance_profile_plot(
    ax,
    profiles: pd.DataFrame,
    by: str = "condition",
    value_label: str = "steps to goal",
    order=None,
    styles: dict | None = None,
):
    """Step curves of :func:`visrl.analysis.aggregate.performance_profiles` with their bands (``styles``: keywords)."""
    groups = list(order) if order is not None else list(dict.fromkeys(profiles[by]))
    for name in groups:
        g = profiles[profiles[by] == name].sort_values("tau")
        (line,) = ax.step(g["tau"], g["fraction"], where="post", label=str(name), **(styles or {}).get(name, {}))
        ax.fill_between(g["tau"], g["lo"], g["hi"], step="post", alpha=0.2, color=line.get_color(), linewidth=0)
    ax.set(xlabel=f"{value_label} threshold tau (lower is better)", ylabel="fraction of runs with score <= tau")
    ax.set_ylim(-0.02, 1.02)
    ax.legend(frameon=False, fontsize="small")
    return ax


def plot_learning_curves(frame: pd.DataFrame, blocks: dict, metrics=("steps", "sum_abs_dq", "return")):
    """A row per task, a column per metric (steps and |dQ| log): a line per (start, action set) with its 95% band."""
    tasks = list(dict.fromkeys(frame["task"]))
    fig, axes = plt.subplots(len(tasks), len(metrics), figsize=(4.2 * len(metrics), 3.2 * len(tasks)), squeeze=False)
    for i, task in enumerate(tasks):
        sub = frame[frame["task"] == task]
        for j, metric in enumerate(metrics):
            ax = axes[i, j]
            st = block_curves(sub, metric, blocks[task], ["start", "actions"])
            for (start, actions), g in st.groupby(["start", "actions"], sort=False):
                label = f"{start} start, {actions}" + (" (+option)" if actions == "extended" else "")
                style = dict(alpha=0.15, marker="o", ms=3, label=label, **condition_style(start, actions))
                band(ax, g["episode"], g["lo"], g["hi"], g["mean"], **style)
            ax.set_yscale("log" if metric in ("steps", "sum_abs_dq") else "linear")
            ax.set_title(f"{task.replace('_', ' ')}: {METRIC_LABELS.get(metric, metric)}", fontsize=10)
            ax.set_xlabel(f"episode (end of block of {blocks[task]})")
            ax.set_ylabel(METRIC_LABELS.get(metric, metric) + (" (log)" if ax.get_yscale() == "log" else ""))
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    return finish(fig)


def plot_final_box(final: pd.DataFrame, rule: pd.DataFrame | None = None, title: str = ""):
    """Box plots of each run's final-block mean steps, the rule-based controller a diamond, one y scale (log over 20x)."""
    tasks = list(dict.fromkeys(final["task"]))
    vals = final["steps"].to_numpy(dtype=float)
    log = vals.size > 0 and vals.min() > 0 and vals.max() / vals.min() > 20  # log only when the spread needs it
    fig, axes = plt.subplots(1, len(tasks), figsize=(5.2 * len(tasks), 3.9), squeeze=False, sharey=True)
    for ax, task in zip(axes[0], tasks):
        sub = final[final["task"] == task]
        keys = list(dict.fromkeys(zip(sub["start"], sub["actions"])))
        data = [sub[(sub["start"] == s) & (sub["actions"] == a)]["steps"].to_numpy() for s, a in keys]
        bp = ax.boxplot(data, showfliers=True, patch_artist=True, medianprops={"color": "k"})
        for box, (s, a) in zip(bp["boxes"], keys):
            box.set_facecolor(colour_or("actions", a))
            box.set_alpha(0.6)
            box.set_linestyle(condition_style(s, a)["ls"])
        ax.set_xticks(range(1, len(keys) + 1), [f"{s}\n{a}" for s, a in keys], fontsize=8)
        for k, (s, _a) in enumerate(keys if rule is not None else (), start=1):
            r = rule[(rule["task"] == task) & (rule["start"] == s)]["steps"]
            if len(r):
                label = "rule-based controller" if k == 1 else None
                ax.plot(k, r.iloc[0], "D", color=colour("who", "rule-based"), label=label)
        ax.set_yscale("log" if log else "linear")
        ax.set_title(task.replace("_", " "), fontsize=10)
        ax.set_xlabel("start / action set")
        ax.grid(alpha=0.3, axis="y")
    axes[0, 0].set_ylabel(f"final {METRIC_LABELS['steps']}" + (" (log)" if log else ""))
    if log:
        readable_log_axis(axes[0, 0])  # the panels share it
    key = [h for ax in axes[0] for h in ax.get_legend_handles_labels()[0]][:1]  # one key below, off the boxes
    return finish(fig, title, rect=(0, 0.06 if key else 0, 1, 1), key=key, ncol=1)


def plot_episodes_needed(
    last: pd.DataFrame, rule_steps: float | None = None, ylabel: str = "steps in the last episode", title: str = ""
):
    """Box plots of ``steps`` against the number of training episodes ``n_episodes``."""
    ns = sorted(last["n_episodes"].unique())
    fig, ax = plt.subplots(figsize=(6, 3.8))
    ax.boxplot([last[last["n_episodes"] == n]["steps"].to_numpy() for n in ns], showfliers=True)
    ax.set_xticks(range(1, len(ns) + 1), [str(n) for n in ns])
    if rule_steps is not None:
        ax.axhline(rule_steps, color=colour("who", "rule-based"), ls=":", label="rule-based controller")
        ax.legend(fontsize=8)
    ax.set(yscale="log", xlabel="training episodes (epsilon 0.6 -> 1.0, +0.05 every tenth)", ylabel=ylabel)
    ax.grid(alpha=0.3, axis="y")
    return finish(fig, title, ax=ax)


def camera_crosscheck_table(frame: pd.DataFrame) -> tuple[pd.DataFrame, str]:
    """``(table, sentence)`` of two cameras' training frames (same seeds): per camera runs, total and final steps, and
    how many runs are step-for-step identical (also ``table.attrs``); a figure's curves would coincide."""
    cams = list(dict.fromkeys(frame["camera"])) if "camera" in frame.columns else []
    if len(cams) != 2:
        raise ValueError(f"frame must have a column 'camera' holding two cameras; got {cams}")
    rows, steps = [], {}
    for cam in cams:
        sub = frame[frame["camera"] == cam]
        tot = sub.groupby("run", sort=True)["steps"].sum()
        fin = final_means(sub, "steps")["steps"]
        steps[cam] = {r: g.sort_values("episode")["steps"].to_numpy() for r, g in sub.groupby("run")}
        total = "{:,.0f} [{:,.0f}, {:,.0f}]".format(*mean_ci(tot))
        rows.append((cam, int(tot.size), total, "{:.1f} [{:.1f}, {:.1f}]".format(*mean_ci(fin))))
    table = pd.DataFrame(rows, columns=["camera", "runs", "total steps", "final steps"])
    a, b = (steps[c] for c in cams)
    common = sorted(set(a) & set(b))
    same = sum(len(a[r]) == len(b[r]) and np.array_equal(a[r], b[r]) for r in common)
    sentence = (
        f"{same} of {len(common)} runs are step-for-step identical with the {cams[0]} and the {cams[1]} camera"
        + (": the two cameras give the agent the same states." if same == len(common) and common else ".")
    )
    table.attrs.update(identical_runs=int(same), runs_compared=len(common))
    return table, sentence


def plot_room_profiles(profiles: pd.DataFrame, by: str = "condition"):
    """Performance profiles of the final steps to goal, a panel per task, styled as the other figures."""
    tasks = list(dict.fromkeys(profiles["task"]))
    fig, axes = plt.subplots(1, len(tasks), figsize=(5.2 * len(tasks), 3.6), squeeze=False)
    for ax, task in zip(axes[0], tasks):
        sub = profiles[profiles["task"] == task]
        keys = list(dict.fromkeys(zip(sub["start"], sub["actions"], sub[by])))
        styles = {name: condition_style(s, a) for s, a, name in keys}
        performance_profile_plot(ax, sub, by=by, order=list(styles), styles=styles)
        ax.set_title(f"{task.replace('_', ' ')}: final steps to goal", fontsize=10)
        ax.grid(alpha=0.3)
    return finish(fig)


def plot_time_comparison(times: pd.DataFrame, title: str = ""):
    """Horizontal bars of seconds to goal; ``times`` has columns who, task, seconds (and optional lo, hi: a 95% CI)."""
    times = times.sort_values(["task", "who"], kind="stable").reset_index(drop=True)
    fig, ax = plt.subplots(figsize=(6.5, 0.45 * len(times) + 1.2))
    labels = [f"{t.replace('_', ' ')}: {w}" for w, t in zip(times["who"], times["task"])]
    err = None
    if {"lo", "hi"} <= set(times.columns):
        err = np.vstack([times["seconds"] - times["lo"], times["hi"] - times["seconds"]])
    colours = [colour_or("who", "agent" if w not in ("autopilot", "rule-based", "random") else w) for w in times["who"]]
    ax.barh(range(len(times)), times["seconds"], xerr=err, color=colours, capsize=3)
    ax.set_yticks(range(len(times)), labels, fontsize=8)
    ax.invert_yaxis()
    ax.set(xlabel="seconds to goal (bars: 95% CI over runs)", ylabel="task: who flies")
    ax.grid(alpha=0.3, axis="x")
    return finish(fig, title, ax=ax)
