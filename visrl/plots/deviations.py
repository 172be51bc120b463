"""Figures of notebook 07 (deviations): each hypothesis' mean with its 95% interval, one row per
hypothesis (:func:`interval_rows`), against the thesis' value or the sign the thesis claims."""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from visrl.plots.common import OKABE_ITO, band, colour, colour_or, errorbars, finish, readable_log_axis

#: this reconstruction's value and the thesis' reference
VISRL = colour("who", "agent")
THESIS = OKABE_ITO["black"]
#: strength of an emulator part (x1, x3, x6, ...), light to dark
STRENGTH_COLOURS = (OKABE_ITO["sky_blue"], OKABE_ITO["blue"], OKABE_ITO["black"], OKABE_ITO["grey"])
#: a legend beside the axes (right of the last panel), never over the rows
BESIDE = {"loc": "upper left", "bbox_to_anchor": (1.02, 1.0), "borderaxespad": 0}


def interval_rows(ax, frame: pd.DataFrame, labels: Sequence[str], thesis=None):
    """One row per line of ``frame`` (mean, lo, hi), top first; ``thesis`` per row (a black tick) or a scalar (dashed)."""
    y = np.arange(len(frame))[::-1]
    style = dict(fmt="o", ms=4, capsize=3, color=VISRL, label="visrl", zorder=3)
    errorbars(ax, y, frame["mean"], frame["lo"], frame["hi"], horizontal=True, **style)
    if thesis is not None and np.ndim(thesis) == 0:
        ax.axvline(float(thesis), color=THESIS, ls="--", lw=1, label="thesis")
    elif thesis is not None:
        ax.plot(np.asarray(thesis, dtype=float), y, "|", color=THESIS, ms=12, mew=2, label="thesis", zorder=4)
    ax.set_yticks(y, list(labels), fontsize=7)
    ax.set_ylim(-0.7, len(frame) - 0.3)
    ax.grid(alpha=0.3, axis="x")
    return ax


def _hypothesis_panels(frame, by: str, xlabel: str, title: str, panel_title, width: float, height: float, thesis=None):
    """One :func:`interval_rows` panel per ``by`` value against ``thesis`` (None: the frame's column)."""
    keys = list(dict.fromkeys(frame[by]))
    fig, axes = plt.subplots(1, len(keys), figsize=(width * len(keys), height), squeeze=False)
    for ax, key in zip(axes[0], keys):
        g = frame[frame[by] == key]
        interval_rows(ax, g, g["hypothesis"], thesis=g["thesis"].iloc[0] if thesis is None else thesis)
        ax.set_title(panel_title(key), fontsize=9)
        ax.set_xlabel(xlabel)
    fig.supylabel("hypothesis", fontsize=9)  # one label for every panel: each panel lists the hypotheses
    axes[0][-1].legend(fontsize=8, **BESIDE)
    return finish(fig, title)


def world_size(ws_sum: pd.DataFrame, n_last: int, title: str):
    """Gridworld vision agent per world size: mean steps of the last ``n_last`` episodes per hypothesis."""
    ws_sum, xlabel = ws_sum.sort_values("size", kind="stable"), f"mean steps per episode, last {n_last} episodes"
    return _hypothesis_panels(ws_sum, "size", xlabel, title, "{0} x {0}".format, 5, 4.4)


def alpha_actions(aa_eff: pd.DataFrame, title: str):
    """The effect per hypothesis of each gridworld gap (one panel per gap); the thesis claims > 0."""
    xlabel = "effect on mean steps per episode (thesis: > 0)"
    return _hypothesis_panels(aa_eff, "gap", xlabel, title, str, 5.5, 3.8, thesis=0.0)


def time_ratio(tr_sum: pd.DataFrame, title: str):
    """Agent time over autopilot time against the settle time per step, one line per action set."""
    fig, ax = plt.subplots(figsize=(6.5, 3.9))
    for a, g in tr_sum.groupby("actions"):
        c = colour_or("actions", a)
        band(ax, g.settle_s, g.lo, g.hi, g["mean"], marker="o", ms=4, label=f"{a} actions", color=c)
    ax.axhline(2.0, color=THESIS, ls="--", label="thesis: about 2x")
    ax.axvspan(0.25, 2.0, color=OKABE_ITO["grey"], alpha=0.15, label="1-3 s per action")
    ax.set(xlabel="settle time per step (s)", ylabel="agent time / autopilot time")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, **BESIDE)
    return finish(fig, title, ax=ax)


def noise_space(f1_diff: pd.DataFrame, title: str):
    """Red F1 of the YUV rule minus the RGB rule per camera noise setting (the thesis: > 0)."""
    fig, ax = plt.subplots(figsize=(7, 0.8 + 0.32 * len(f1_diff)))
    interval_rows(ax, f1_diff, f1_diff["noise"], thesis=0.0)
    ax.set(xlabel="red F1, YUV minus RGB (thesis: YUV better, > 0)", ylabel="camera noise")
    ax.legend(fontsize=8, **BESIDE)
    return finish(fig, title, ax=ax)


def room_table1(sg: pd.DataFrame, title: str):
    """Steps to goal per Table 1 cell and hypothesis (log), the cells as groups of rows, the thesis as a black tick."""
    gaps = list(dict.fromkeys(sg["gap"]))
    heights = [len(sg[sg.gap == g]) + 0.6 for g in gaps]
    fig, axes = plt.subplots(
        len(gaps), 1, figsize=(8, 0.9 + 0.3 * sum(heights)), sharex=True, gridspec_kw={"height_ratios": heights}
    )
    axes = np.atleast_1d(axes)  # one gap: a single axes
    for ax, gap in zip(axes, gaps):
        g = sg[sg.gap == gap]
        labels = [h + ("" if np.isnan(s) else f" x{s:g}") for h, s in zip(g.hypothesis, g.strength)]
        interval_rows(ax, g, labels, thesis=g["thesis"].to_numpy())
        ax.set_title(gap.replace(" steps_to_goal", "").replace("_", " "), fontsize=9, loc="left")
        ax.set_xscale("log")
    readable_log_axis(axes[-1], "x")
    axes[-1].set_xlabel("steps to goal, greedy last fifth (log)")
    fig.supylabel("hypothesis", fontsize=9)
    key = axes[0].get_legend_handles_labels()[0]
    return finish(fig, title, rect=(0, 0.3 / fig.get_figheight(), 1, 1), key=key)  # 0.3 in for the key


def transfer_offsets(tf_sum: pd.DataFrame, title: str):
    """Emulated minus simulated steps per checkpoint, a panel per emulator part, a line per strength."""
    parts = [p for p in tf_sum.part.unique() if p != "none"]
    scales = sorted(tf_sum.loc[tf_sum.part != "none", "scale"].unique())
    fig, axes = plt.subplots(1, len(parts), figsize=(3.8 * len(parts), 3.6), squeeze=False)
    for ax, part in zip(axes[0], parts):
        for s, g in tf_sum[tf_sum.part == part].groupby("scale"):
            c = STRENGTH_COLOURS[scales.index(s) % len(STRENGTH_COLOURS)]
            errorbars(ax, g.checkpoint, g["mean"], g.lo, g.hi, marker="o", ms=4, capsize=3, color=c, label=f"x{s:g}")
        ax.axhline(0, color=THESIS, lw=0.8)
        ax.set_title(part, fontsize=9)
        ax.set_xlabel("checkpoint (training episodes)")
        ax.grid(alpha=0.3)
    fig.supylabel("offset: emulated - simulated mean steps", fontsize=9)
    axes[0][-1].legend(fontsize=8, title="part strength", title_fontsize=8, **BESIDE)
    return finish(fig, title)
