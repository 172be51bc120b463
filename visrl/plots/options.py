"""Figures of notebook 03 (the tables are :mod:`visrl.analysis.options`', the blind maps
:func:`visrl.plots.room.blind_map`)."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from visrl.analysis import blocks
from visrl.analysis.options import ACTION_LABELS
from visrl.plots.common import NEUTRAL, OKABE_ITO, ROLES, band, colour, errorbars, finish
from visrl.room.controllers import rule_actions
from visrl.vision.encoder import state_from_index, state_string

ACTION_COLOURS = ROLES["action"]
ACTION_NAMES = {"primitive": "without option\n(primitive)", "extended": "with option\n(extended)"}


def outlier_share_plot(per_run: pd.DataFrame, summary: pd.DataFrame):
    """Per task: each run's outlier share (dots) and their mean with a 95% interval, without vs with the option."""
    tasks = list(dict.fromkeys(per_run["task"]))
    fig, axes = plt.subplots(1, len(tasks), figsize=(3.6 * len(tasks), 3.4), squeeze=False, sharey=True)
    jitter = np.random.default_rng(0)  # fixed jitter: the same figure every time
    for ax, t in zip(axes[0], tasks):
        acts = [a for a in ("primitive", "extended") if a in set(per_run.loc[per_run["task"] == t, "actions"])]
        for k, a in enumerate(acts):
            v = per_run[(per_run["task"] == t) & (per_run["actions"] == a)]["outlier_share"].to_numpy()
            x = k + jitter.uniform(-0.18, 0.18, v.size)
            ax.scatter(x, v, s=12, alpha=0.6, color=colour("actions", a), edgecolors="none", zorder=2)
            s = summary[(summary["task"] == t) & (summary["actions"] == a)]
            if len(s):
                m, lo, hi = (float(s[c].iloc[0]) for c in ("mean", "lo", "hi"))
                lo, hi = (max(lo, 0.0), hi) if np.isfinite(lo) else (m, m)  # one run: no interval
                label = "mean, 95% interval over runs" if k == 0 else None
                errorbars(
                    ax, [k + 0.3], [m], [lo], [hi], fmt="D", color="black", capsize=4, ms=5, zorder=3, label=label
                )
        ax.set_xticks(range(len(acts)), [ACTION_NAMES[a] for a in acts])
        ax.set(xlim=(-0.5, len(acts) - 0.3), xlabel="action set", title=t.replace("_", " "))
        ax.grid(alpha=0.3, axis="y")
    axes[0, 0].set_ylabel("share of final-block episodes\nabove the outlier fence (per run)")
    axes[0, 0].legend(fontsize=8, loc="upper right")
    return finish(fig)


def greedy_action_bars(shares_by_scheme: dict, n_goals: int, max_states: int | None = None):
    """Stacked bars of the runs' greedy actions per state, a panel per scheme, the rule-based controller's a triangle."""
    labels = list(shares_by_scheme)
    states = sorted(set().union(*(set(t["state"]) for t in shares_by_scheme.values())))
    if max_states is not None:  # keep the states most runs visited (summed over schemes)
        seen = pd.concat([t.assign(seen=1 - t["unseen"]) for t in shares_by_scheme.values()])
        seen = seen.groupby("state")["seen"].sum()
        states = sorted(sorted(states, key=lambda s: -seen[s])[:max_states])
    names = [state_string(state_from_index(s)) for s in states]
    rule = rule_actions(state_from_index(np.array(states)), n_goals)
    fig, axes = plt.subplots(
        len(labels), 1, figsize=(max(8.0, 0.28 * len(states) + 2), 2.6 * len(labels)), sharex=True, squeeze=False
    )
    x = np.arange(len(states))
    for ax, lab in zip(axes[:, 0], labels):
        t = shares_by_scheme[lab].set_index("state").reindex(states)
        t[list(ACTION_LABELS)] = t[list(ACTION_LABELS)].fillna(0.0)
        t["unseen"] = t["unseen"].fillna(1.0)
        bottom = np.zeros(len(states))
        for name in (*ACTION_LABELS, "unseen"):
            vals = t[name].to_numpy()
            if name == "option" and not np.any(vals):
                continue
            ax.bar(x, vals, bottom=bottom, color=ACTION_COLOURS[name], width=0.85, label=name)
            bottom += vals
        # mark the rule's action: the option is drawn where a learned option would be
        rule_colours = [ACTION_COLOURS[ACTION_LABELS[a]] for a in rule]
        style = dict(marker="v", s=18, edgecolors="k", linewidths=0.5, label="rule-based action", clip_on=False)
        ax.scatter(x, np.full(len(states), 1.04), c=rule_colours, **style)
        ax.set(ylim=(0, 1.09), ylabel="share of runs")
        ax.set_title(lab, fontsize=10)
    axes[-1, 0].set_xticks(x, names, rotation=90, fontsize=7)
    axes[-1, 0].set_xlabel("state l,c,r;f;g;h")
    handles, labs = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labs, loc="upper center", ncol=len(labs), fontsize=8, bbox_to_anchor=(0.5, 1.02))
    return finish(fig, rect=(0, 0, 1, 0.97))


def penalty_curves(frame: pd.DataFrame, block: dict, metric: str = "steps"):
    """Grouped run means of ``metric`` per task, a line per penalty variant with its 95% band."""
    tasks = list(dict.fromkeys(frame["task"]))
    fig, axes = plt.subplots(1, len(tasks), figsize=(4.5 * len(tasks), 3.4), squeeze=False)
    tones = ("blue", "vermillion", "green", "purple", "orange")
    styles = [{"color": OKABE_ITO[c], "marker": m} for c, m in zip(tones, "osD^v")]
    for ax, t in zip(axes[0], tasks):
        curves = blocks.block_curves(frame[frame["task"] == t], metric, block[t], ["reward"])
        for k, (rew, g) in enumerate(curves.groupby("reward", sort=False)):
            st = styles[k % len(styles)]
            band(ax, g["episode"], g["lo"], g["hi"], g["mean"], ms=3, label=f"{rew} penalty", **st)
        ax.set(yscale="log", xlabel=f"episode (end of block of {block[t]})", title=t)
        ax.set_ylabel(f"{metric} per episode (grouped run means)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    return finish(fig)


def sensitivity_plot(tables: dict, ylabel: str, thesis_values: dict | None = None, title: str = ""):
    """Mean and interval of a metric against each parameter, a panel each, the thesis' value dotted."""
    fig, axes = plt.subplots(1, len(tables), figsize=(4.2 * len(tables), 3.3), squeeze=False)
    for ax, (param, t) in zip(axes[0], tables.items()):
        errorbars(ax, t[param], t["mean"], t["lo"], t["hi"], marker="o", capsize=3, color=colour("who", "agent"))
        if thesis_values and param in thesis_values:
            ax.axvline(thesis_values[param], ls=":", color=NEUTRAL, label=f"thesis {param} = {thesis_values[param]}")
            ax.legend(fontsize=8)
        ax.set(xlabel=param, ylabel=ylabel)
        ax.grid(alpha=0.3)
    return finish(fig, title)
