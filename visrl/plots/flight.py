"""Figures of notebook 06 (sim-to-real): learning curves and final boxes per source (logs,
simulation, emulator variants), trajectories read from a log, the transfer flights per checkpoint,
the paired effects of motion noise, delay and the fix, and the real logs' overview."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from visrl.analysis.blocks import block_curves, final_means
from visrl.core.stats import mean_ci
from visrl.plots.common import NEUTRAL, band, colour, colour_or, errorbars, finish, readable_log_axis
from visrl.plots.corridor import corridor_plan
from visrl.scene.tasks import get_task


def learning_curves(frames: Mapping[str, pd.DataFrame], block: int = 10, title: str = ""):
    """Grouped run means of the steps in blocks of ``block`` episodes (log), a line per frame with 95% bands."""
    fig, ax = plt.subplots(figsize=(6.5, 3.8))
    for name, df in frames.items():
        c = block_curves(df, "steps", block, by=[])
        n = int(c["n_runs"].max())
        col = colour_or("source", name)
        logs = name == "flight logs"  # dashed on top: with the same seeds it can coincide with the emulator
        style = dict(marker="o", ms=3, color=col, label=f"{name} ({n} runs)", ls="--" if logs else "-")
        band(ax, c["episode"], c["lo"], c["hi"], c["mean"], alpha=0.15, zorder=4 if logs else 2, **style)
    ax.set(xlabel=f"episode (end of block of {block})", ylabel="steps per episode (log)", yscale="log")
    readable_log_axis(ax)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    return finish(fig, title, ax=ax)


def final_boxes(frames: Mapping[str, pd.DataFrame], block: int = 10, title: str = ""):
    """Box plots of each run's final-block mean steps (mean a white diamond), the runs as dots."""
    fig, ax = plt.subplots(figsize=(6.5, 3.5))
    data, labels = [], []
    for name, df in frames.items():
        per_run = final_means(df, "steps", block=block)["steps"]
        data.append(per_run.to_numpy())
        labels.append(f"{name}\n(n={per_run.size})")
    mean = {"marker": "D", "markerfacecolor": "white", "markeredgecolor": "k", "ms": 5}
    ax.boxplot(data, showmeans=True, medianprops={"color": "k"}, meanprops=mean)
    ax.set_xticks(range(1, len(labels) + 1), labels, fontsize=8)
    for i, (d, name) in enumerate(zip(data, frames), start=1):
        x = np.full(d.size, i) + np.linspace(-0.12, 0.12, d.size)
        ax.scatter(x, d, s=8, alpha=0.6, color=colour_or("source", name), zorder=3)
    ax.set(ylabel=f"final steps per episode (mean of last {block})", xlabel="where the agent flew")
    ax.grid(alpha=0.3, axis="y")
    return finish(fig, title, ax=ax)


def room_trajectories(traj: pd.DataFrame, episodes: Sequence[int], title: str = ""):
    """One panel per episode: the logged trajectory in the one-goal room, start dotted, heading as ticks."""
    fig, axes = plt.subplots(1, len(episodes), figsize=(3.2 * len(episodes), 3.4), squeeze=False)
    for ax, e in zip(axes[0], episodes):
        corridor_plan(get_task("one_goal"), ax, start=False)
        g = traj[traj["episode"] == e]
        if len(g):
            ax.plot(g["room_x"], g["room_y"], lw=1, color=colour("source", "flight logs"))
            ax.plot(g["room_x"].iloc[0], g["room_y"].iloc[0], "o", color=colour("start", "fixed"), ms=5)
            k = g.iloc[:: max(1, len(g) // 25)]
            heading = np.sin(k["yaw"]), np.cos(k["yaw"])
            ax.quiver(k["room_x"], k["room_y"], *heading, scale=25, width=0.004, color=NEUTRAL)
        ax.set_title(f"episode {e} ({len(g)} s logged)", fontsize=9)
        ax.set(xlim=(-4.3, 4.3), ylim=(-4.3, 4.3))
    return finish(fig, title)


def transfer_boxes(study: pd.DataFrame, logged: pd.DataFrame | None = None, title: str = ""):
    """Left: steps of the validation flights per checkpoint; right: emulated minus simulated (95% CI, paired by Q-table
    and flight). Medians are thick lines in their box's colour, so a box of identical flights still shows."""
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4.0), gridspec_kw={"width_ratios": [2, 1]})
    cps = sorted(study["checkpoint"].unique())
    wheres = ["simulated", "emulated", "training"]
    cols = {w: colour("source", w) for w in wheres}
    width = 0.25
    for j, w in enumerate(wheres):
        data = [study[(study.checkpoint == c) & (study["where"] == w)]["steps"].to_numpy() for c in cps]
        pos = np.arange(len(cps)) + (j - 1) * width
        props = dict(flierprops=dict(ms=3, markeredgecolor=cols[w]), medianprops=dict(color=cols[w], lw=3))
        box = dict(facecolor=cols[w], alpha=0.5)
        a1.boxplot(data, positions=pos, widths=width * 0.9, patch_artist=True, boxprops=box, **props)
        a1.plot([], [], color=cols[w], lw=6, alpha=0.7, label=w if w != "training" else "training (episodes before)")
    for i, c in enumerate(cps if logged is not None and len(logged) else ()):
        v = logged[logged.checkpoint == c]["steps"].to_numpy()
        label = "committed logs" if i == 0 else None
        a1.scatter(np.full(v.size, i + 0.02), v, marker="x", color="black", s=14, zorder=4, label=label)
    a1.set_xticks(range(len(cps)), [str(c) for c in cps])
    a1.set(xlabel="simulated training episodes of the Q-table", ylabel="steps to goal per flight")
    a1.grid(alpha=0.3, axis="y")
    a1.legend(fontsize=7, ncol=4, loc="lower left", bbox_to_anchor=(0, 1.02), borderaxespad=0, frameon=False)
    steps = study.set_index(["checkpoint", "where", "run", "flight"])["steps"].sort_index()
    diffs = np.array([mean_ci(steps[c, "emulated"] - steps[c, "simulated"]) for c in cps])  # paired by Q-table, flight
    errorbars(a2, cps, *diffs.T, fmt="o-", color=colour("source", "emulated"), capsize=3)
    a2.axhline(0, color="black", lw=0.8)
    a2.set(xlabel="checkpoint (episodes)", ylabel="emulated - simulated mean steps")
    a2.set_title("paired difference, 95% interval", fontsize=9)
    a2.grid(alpha=0.3)
    return finish(fig, title)


def effect_bars(effects: pd.DataFrame, title: str = ""):
    cols = [("total", "total training steps"), ("final", "final steps"), ("flight_h", "flight hours per run")]
    fig, axes = plt.subplots(1, 3, figsize=(12, 0.5 * len(effects) + 1.6), sharey=True)
    y = np.arange(len(effects))
    for ax, (c, label) in zip(axes, cols):
        m, lo, hi = (effects[f"{c}_{k}"] for k in ("diff", "lo", "hi"))
        ax.barh(y, m, color=colour("source", "emulated flight"), alpha=0.6)
        errorbars(ax, y, m, lo, hi, horizontal=True, fmt="none", color="black", capsize=3)
        ax.axvline(0, color="black", lw=0.8)
        ax.set_xlabel(f"difference in {label}")
        ax.grid(alpha=0.3, axis="x")
    labels = [f"{e}\n({v} - {w})" for e, v, w in zip(effects.effect, effects.variant, effects.minus)]
    axes[0].set_yticks(y, labels, fontsize=7)
    axes[0].set_ylabel("effect (variant - reference)")
    axes[0].invert_yaxis()
    return finish(fig, title)


def real_log_overview(report):
    """Top: each real log's trajectory with hold windows; bottom: yaw around the commanded and pilot turns."""
    names = list(report.trajectories)
    fig, axes = plt.subplots(2, len(names), figsize=(5.2 * len(names), 7.5), squeeze=False)
    for j, name in enumerate(names):
        tr = report.trajectories[name]
        ax = axes[0, j]
        ax.plot(tr["y"], tr["x"], lw=0.8, color=colour("source", "flight logs"))
        h, hold = report.holds[report.holds.source == name], colour("log event", "hold")
        for _, w in h.iterrows():
            sel = (tr["time"] >= w.start) & (tr["time"] <= w.start + w.duration)
            ax.plot(tr["y"][sel], tr["x"][sel], lw=3, color=hold)
        ax.plot([], [], lw=3, color=hold, label=f"hold windows ({len(h)})")
        ax.set(xlabel="east [m]", ylabel="north [m]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(name, fontsize=8)
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        ax2 = axes[1, j]
        ax2.plot(tr["time"], np.degrees(tr["yaw"]), lw=0.8, color=colour("source", "flight logs"), label="yaw")
        turns, turn = report.turns[report.turns.source == name], colour("log event", "turn")
        for _, t in turns.iterrows():
            ax2.axvspan(t.start, t.start + t.tau, color=turn, alpha=0.2)
        if len(turns):
            ax2.plot([], [], lw=6, color=turn, alpha=0.2, label=f"commanded turns ({len(turns)}): to 63 %")
        pt = report.pilot_turns[report.pilot_turns.source == name]
        if len(pt):
            ax2.plot(pt["start"], np.zeros(len(pt)), "|", color=turn, ms=12, label=f"pilot turns ({len(pt)})")
        ax2.set(xlabel="time from log start [s]", ylabel="yaw [deg]")
        ax2.grid(alpha=0.3)
        ax2.legend(fontsize=8)
    return finish(fig)
