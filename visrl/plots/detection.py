"""Figures of notebook 05: per-pixel detection quality of the colour rules under camera noise, and
the learning study (false visits end episodes early, so steps alone would make the rule with more
false detections look best: :func:`rule_learning_curves` shows them in a panel of their own)."""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.colors import to_rgb

from visrl.analysis import blocks
from visrl.plots.common import ROLES, band, colour_or, finish, no_ticks, panel_grid

RULE_STYLE = {rule: {"color": c, "label": f"{rule.upper()} rule"} for rule, c in ROLES["rule"].items()}
#: overlay colours of a pixel's detection outcome (true positive, false positive, missed)
OUTCOME_RGB = {outcome: np.round(255 * np.array(to_rgb(c))).astype(np.uint8) for outcome, c in ROLES["outcome"].items()}
NOISE_LINESTYLES = ("-", "--", ":", "-.")
#: the metrics of :func:`prf_curves`: the headline one solid and thick, the others dashed and dotted
METRIC_LINESTYLES = {"f1": ("-", 2.0), "precision": ("--", 1.0), "recall": (":", 1.0)}


def _rule_keys(rules) -> list:
    return [plt.Line2D([], [], color=colour_or("rule", r), lw=2, label=f"{r.upper()} rule") for r in rules]


def frame_grid(shown: Sequence[tuple[str, np.ndarray]], title: str = "", ncols: int = 4):
    """Images with their titles in a grid (e.g. a clean render and the camera model's components)."""
    fig, axes = panel_grid(len(shown), ncols, 3, 2.3)
    for ax, (name, img) in zip(axes, shown):
        ax.imshow(img)
        ax.set_title(name, fontsize=9)
        no_ticks(ax)
    return finish(fig, title)


def prf_curves(summary: pd.DataFrame, components: Sequence[str], ncols: int = 4, title: str = ""):
    """A panel per camera component (x: its strength): the red marker's F1 with its 95% band, precision and recall, per
    rule."""
    fig, axes = panel_grid(len(components), ncols, 3.4, 2.9, pad=0.8, sharex=True, sharey=True)
    for ax, comp in zip(axes, components):
        sub = summary[(summary.component == comp) & (summary.group == "all")]
        for rule, g in sub.groupby("rule"):
            g = g.sort_values("strength")
            col = RULE_STYLE.get(rule, {}).get("color")
            for metric, (ls, lw) in METRIC_LINESTYLES.items():
                ax.plot(g.strength, g[metric], color=col, ls=ls, lw=lw)
            ax.fill_between(g.strength, g["f1_lo"], g["f1_hi"], alpha=0.25, color=col)
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
        ax.set_title(comp.replace("_", " "), fontsize=10)
    for ax in axes:
        if ax.get_subplotspec().is_first_col():
            ax.set_ylabel("red-marker pixels: score")
        if ax.get_subplotspec().is_last_row() or ax is axes[-1]:
            ax.set_xlabel("component strength (0 = off, 1 = full)")
    keys = _rule_keys(RULE_STYLE) + [
        plt.Line2D([], [], color="k", ls=ls, lw=lw, label=m.replace("f1", "F1"))
        for m, (ls, lw) in METRIC_LINESTYLES.items()
    ]
    return finish(fig, title, rect=(0, 0.07, 1, 1), key=keys, ncol=len(keys), fontsize=9)


def group_f1_bars(summary: pd.DataFrame, component: str, strength: float, groups: Sequence[str]):
    """F1 (with 95% interval) of both rules per pose group, for one component and strength."""
    sub = summary[(summary.component == component) & np.isclose(summary.strength, strength)]
    fig, ax = plt.subplots(figsize=(1.6 * len(groups) + 1.5, 2.8))
    width = 0.38
    rules = sorted(sub.rule.unique())
    for k, rule in enumerate(rules):
        g = sub[sub.rule == rule].set_index("group").reindex(groups)
        pos = np.arange(len(groups)) + (k - (len(rules) - 1) / 2) * width
        err = np.vstack([g.f1 - g.f1_lo, g.f1_hi - g.f1]).clip(0)
        ax.bar(pos, g.f1, width, yerr=err, capsize=3, **RULE_STYLE.get(rule, {"label": rule}))
    ax.set_xticks(np.arange(len(groups)), groups)
    ax.set(ylim=(0, 1.05), ylabel="F1 of the red-marker pixels", xlabel="pose group")
    ax.set_title(f"{component}, strength {strength:g}: mean and 95% bootstrap interval")
    ax.legend(fontsize=8)
    return finish(fig)


def detection_overlay(image: np.ndarray, mask: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """The image dimmed to grey with true positives, false positives and misses in their outcome colours."""
    grey = (image.astype(np.float32).mean(axis=2, keepdims=True) * 0.5 + 60).astype(np.uint8)
    out = np.repeat(grey, 3, axis=2)
    mask, truth = np.asarray(mask, bool), np.asarray(truth, bool)
    out[mask & truth] = OUTCOME_RGB["true positive"]
    out[mask & ~truth] = OUTCOME_RGB["false positive"]
    out[~mask & truth] = OUTCOME_RGB["missed"]
    return out


def example_frames(examples: Sequence[dict]):
    """Rows of (noisy frame, each rule's detections); an example holds ``title``, ``image``, ``truth`` and ``masks``."""
    n = len(examples)
    rules = list(examples[0]["masks"])
    fig, axes = plt.subplots(n, 1 + len(rules), figsize=(3.2 * (1 + len(rules)), 2.5 * n), squeeze=False)
    for i, ex in enumerate(examples):
        axes[i, 0].imshow(ex["image"])
        axes[i, 0].set_title(ex["title"], fontsize=8)
        for j, rule in enumerate(rules):
            axes[i, 1 + j].imshow(detection_overlay(ex["image"], ex["masks"][rule], ex["truth"]))
            axes[i, 1 + j].set_title(RULE_STYLE.get(rule, {"label": rule})["label"], fontsize=8)
        no_ticks(*axes[i])
    key = "green: correct marker pixel, purple: false detection, orange: missed marker pixel"
    fig.text(0.5, 0.0, key, ha="center", fontsize=8)
    return finish(fig)


def rule_learning_curves(learn: pd.DataFrame, block: int, title: str = ""):
    """The learning study's panels (colour: rule, line: noise, bands: 95% over runs) of ``ch05_rgb_yuv.learning_study``."""
    need = {"noise", "rule", "run", "episode", "steps", "true_success", "false_visit"}
    if not need <= set(learn.columns):
        raise ValueError(f"learn must have the columns {sorted(need)}; has {list(learn.columns)}")
    f = learn.astype({"true_success": float, "false_visit": float})
    panels = (
        ("steps", "steps per episode (grouped run mean)", True),
        ("true_success", "share of episodes truly at the marker", False),
        ("false_visit", "share of episodes ended by a false visit", False),
    )
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.1))
    settings = list(dict.fromkeys(f["noise"]))
    for ax, (metric, label, logy) in zip(axes, panels):
        c = blocks.block_curves(f, metric, block, ["noise", "rule"])
        for (nz, rule), g in c.groupby(["noise", "rule"], sort=False):
            col = colour_or("rule", str(rule).lower())
            ls = NOISE_LINESTYLES[settings.index(nz) % len(NOISE_LINESTYLES)]
            lo = g["lo"].clip(lower=1.0) if logy else g["lo"]  # an episode takes at least one step
            line = f"{nz}: {str(rule).upper()}"
            band(ax, g["episode"], lo, g["hi"], g["mean"], alpha=0.15, marker="o", ms=3, color=col, ls=ls, label=line)
        if logy:
            ax.set_yscale("log")
        else:
            ax.set_ylim(-0.02, 1.02)
        ax.set_xlabel(f"episode (end of block of {block})")
        ax.set_ylabel(label, fontsize=9)
        ax.grid(alpha=0.3)
    keys = _rule_keys(dict.fromkeys(str(r).lower() for r in f["rule"])) + [
        plt.Line2D([], [], color="0.35", lw=1.5, ls=NOISE_LINESTYLES[k % len(NOISE_LINESTYLES)], label=str(nz))
        for k, nz in enumerate(settings)
    ]
    return finish(fig, title, rect=(0, 0.08, 1, 1), key=keys, ncol=len(keys), fontsize=9, handlelength=3)
