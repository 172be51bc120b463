"""Figures of notebook 02 (room learning experiments).

- :func:`plot_learning_curves`: grouped run means (steps, sum |dQ|, return) per condition,
  one row per task, with a band of +-1.96 standard errors over runs.
- :func:`plot_final_box`: box plots of each run's final performance per condition, with
  the rule-based controller as a marker.
- :func:`plot_episodes_needed`: box plots of the last episode's steps against the number of
  training episodes.
- :func:`plot_camera_crosscheck`: learning curves of the same condition with the two cameras.
- :func:`plot_time_comparison`: seconds to goal, trained agent vs autopilot.
"""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

METRIC_LABELS = {"steps": "steps per episode", "sum_abs_dq": "sum |dQ| per episode", "return": "return per episode"}
CONDITION_STYLE = {
    ("fixed", "primitive"): dict(color="tab:blue", ls="-"),
    ("fixed", "extended"): dict(color="tab:orange", ls="-"),
    ("random", "primitive"): dict(color="tab:blue", ls="--"),
    ("random", "extended"): dict(color="tab:orange", ls="--"),
}


def condition_label(start: str, actions: str) -> str:
    return f"{start} start, {actions}" + (" (+option)" if actions == "extended" else "")


def block_stats(frame: pd.DataFrame, block: int, metric: str, by: Sequence[str]) -> pd.DataFrame:
    """Per condition and block: mean of the grouped run means and a 95% band over runs.

    Each run's metric is first averaged over the block; the band is mean +- 1.96 * SE over
    runs of those block means (the grouped run mean is the mean over runs of the same).
    """
    f = frame.assign(block=frame["episode"] // block)
    per_run = f.groupby(list(by) + ["block", "run"])[metric].mean().reset_index()
    g = per_run.groupby(list(by) + ["block"])[metric]
    out = g.mean().rename("mean").to_frame()
    out["se"] = g.std(ddof=1).fillna(0.0) / np.sqrt(g.count())
    out = out.reset_index()
    out["episode"] = (out["block"] + 0.5) * block
    return out


def plot_learning_curves(frame: pd.DataFrame, blocks: dict, metrics=("steps", "sum_abs_dq", "return"), log_steps: bool = True):
    """One row per task, one column per metric; a line per (start, action set)."""
    tasks = list(dict.fromkeys(frame["task"]))
    fig, axes = plt.subplots(len(tasks), len(metrics), figsize=(4.2 * len(metrics), 3.2 * len(tasks)), squeeze=False)
    for i, task in enumerate(tasks):
        sub = frame[frame["task"] == task]
        for j, metric in enumerate(metrics):
            ax = axes[i, j]
            st = block_stats(sub, blocks[task], metric, ["start", "actions"])
            for (start, actions), g in st.groupby(["start", "actions"], sort=False):
                style = CONDITION_STYLE.get((start, actions), {})
                ax.plot(g["episode"], g["mean"], marker="o", ms=3, label=condition_label(start, actions), **style)
                ax.fill_between(g["episode"], g["mean"] - 1.96 * g["se"], g["mean"] + 1.96 * g["se"], color=style.get("color"), alpha=0.15)
            if metric in ("steps", "sum_abs_dq") and log_steps:
                ax.set_yscale("log")
            ax.set_title(f"{task.replace('_', ' ')}: {METRIC_LABELS.get(metric, metric)}", fontsize=10)
            ax.set_xlabel(f"episode (blocks of {blocks[task]})")
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    return fig


def plot_final_box(final: pd.DataFrame, rule: pd.DataFrame | None = None, metric: str = "steps"):
    """Box plots of each run's final-block mean per condition; rule-based controller as a red diamond.

    ``final``: columns task, start, actions, run, metric. ``rule``: task, start, steps (the
    controller's mean without looped episodes).
    """
    tasks = list(dict.fromkeys(final["task"]))
    fig, axes = plt.subplots(1, len(tasks), figsize=(5.2 * len(tasks), 3.8), squeeze=False)
    for ax, task in zip(axes[0], tasks):
        sub = final[final["task"] == task]
        keys = list(dict.fromkeys(zip(sub["start"], sub["actions"])))
        data = [sub[(sub["start"] == s) & (sub["actions"] == a)][metric].to_numpy() for s, a in keys]
        ax.boxplot(data, showfliers=True)
        ax.set_xticks(range(1, len(keys) + 1), [f"{s}\n{a}" for s, a in keys], fontsize=8)
        if rule is not None:
            for k, (s, a) in enumerate(keys, start=1):
                r = rule[(rule["task"] == task) & (rule["start"] == s)]
                if len(r):
                    ax.plot(k, r["steps"].iloc[0], "D", color="tab:red", label="rule-based" if k == 1 else None)
        vals = np.concatenate([d for d in data if len(d)]) if data else np.array([1.0])
        if vals.min() > 0 and vals.max() / vals.min() > 20:  # log only when the spread needs it
            ax.set_yscale("log")
        ax.set_title(f"{task.replace('_', ' ')}: final {METRIC_LABELS.get(metric, metric)}", fontsize=10)
        ax.grid(alpha=0.3, axis="y")
        if rule is not None:
            ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def plot_episodes_needed(last: pd.DataFrame, rule_steps: float | None = None):
    """Box plots of the last training episode's steps against the number of training episodes."""
    ns = sorted(last["n_episodes"].unique())
    fig, ax = plt.subplots(figsize=(6, 3.8))
    ax.boxplot([last[last["n_episodes"] == n]["steps"].to_numpy() for n in ns], showfliers=True)
    ax.set_xticks(range(1, len(ns) + 1), [str(n) for n in ns])
    if rule_steps is not None:
        ax.axhline(rule_steps, color="tab:red", ls=":", label="rule-based controller")
        ax.legend(fontsize=8)
    ax.set_yscale("log")
    ax.set_xlabel("training episodes (epsilon 0.6 -> 1.0, +0.05 every tenth)")
    ax.set_ylabel("steps in the last episode")
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    return fig


def plot_camera_crosscheck(frame: pd.DataFrame, block: int, metric: str = "steps"):
    """Learning curves of one condition with each camera (column ``camera``), +-1.96 SE bands."""
    fig, ax = plt.subplots(figsize=(6, 3.8))
    st = block_stats(frame, block, metric, ["camera"])
    for (cam,), g in st.groupby(["camera"], sort=False):
        line = ax.plot(g["episode"], g["mean"], marker="o", ms=3, label=cam)[0]
        ax.fill_between(g["episode"], g["mean"] - 1.96 * g["se"], g["mean"] + 1.96 * g["se"], color=line.get_color(), alpha=0.2)
    ax.set_yscale("log")
    ax.set_xlabel(f"episode (blocks of {block})")
    ax.set_ylabel(METRIC_LABELS.get(metric, metric))
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def plot_time_comparison(times: pd.DataFrame):
    """Horizontal bars of seconds to goal; ``times`` has columns who, task, seconds (and optional lo, hi: a 95% CI)."""
    times = times.sort_values(["task", "who"], kind="stable").reset_index(drop=True)
    fig, ax = plt.subplots(figsize=(6.5, 0.45 * len(times) + 1.2))
    labels = [f"{t.replace('_', ' ')}: {w}" for w, t in zip(times["who"], times["task"])]
    err = None
    if {"lo", "hi"} <= set(times.columns):
        err = np.vstack([times["seconds"] - times["lo"], times["hi"] - times["seconds"]])
    colours = ["tab:green" if w == "autopilot" else "tab:red" if w == "rule-based" else "tab:blue" for w in times["who"]]
    ax.barh(range(len(times)), times["seconds"], xerr=err, color=colours, capsize=3)
    ax.set_yticks(range(len(times)), labels, fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("seconds to goal (bars: 95% CI over runs)")
    ax.grid(alpha=0.3, axis="x")
    fig.tight_layout()
    return fig
