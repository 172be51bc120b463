"""Figures of notebook 05: per-pixel detection quality of the colour rules under camera noise.

- :func:`prf_curves`: precision / recall / F1 against noise strength, one panel per camera
  component, one line per rule with its 95% interval band.
- :func:`group_f1_bars`: F1 per pose group (near / far / oblique) at one strength.
- :func:`detection_overlay` and :func:`example_frames`: a noisy frame next to each rule's
  detections, coloured by outcome against the segmentation mask.
- :func:`steps_curves`: grouped run means of steps per episode with intervals, one line per
  condition (the learning study).
"""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

RULE_STYLE = {"rgb": {"color": "tab:red", "label": "RGB rule"}, "yuv": {"color": "tab:purple", "label": "YUV rule"}}
#: overlay colours: true positive, false positive, false negative
TP_COLOUR = np.array([40, 200, 40], np.uint8)
FP_COLOUR = np.array([255, 0, 255], np.uint8)
FN_COLOUR = np.array([255, 160, 0], np.uint8)


def prf_curves(
    summary: pd.DataFrame,
    components: Sequence[str],
    group: str = "all",
    metrics: Sequence[str] = ("precision", "recall", "f1"),
    colour: str = "red",
):
    """Grid of panels: rows = metrics, columns = camera components; x = strength.

    ``summary`` is :func:`visrl.vision.noisy_camera.summarize_detection`'s table.
    """
    fig, axes = plt.subplots(len(metrics), len(components), figsize=(2.8 * len(components), 2.4 * len(metrics)),
                             sharex=True, sharey=True, squeeze=False)
    for j, comp in enumerate(components):
        sub = summary[(summary.component == comp) & (summary.group == group)]
        for i, metric in enumerate(metrics):
            ax = axes[i, j]
            for rule, g in sub.groupby("rule"):
                g = g.sort_values("strength")
                style = RULE_STYLE.get(rule, {"label": rule})
                ax.plot(g.strength, g[metric], marker="o", ms=3, **style)
                ax.fill_between(g.strength, g[f"{metric}_lo"], g[f"{metric}_hi"], alpha=0.25,
                                color=style.get("color"))
            ax.set_ylim(-0.02, 1.02)
            ax.grid(alpha=0.3)
            if i == 0:
                ax.set_title(comp)
            if j == 0:
                ax.set_ylabel(f"{colour} {metric}")
            if i == len(metrics) - 1:
                ax.set_xlabel("strength")
    axes[0, 0].legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    return fig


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
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("F1")
    ax.set_title(f"{component}, strength {strength:g}")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def detection_overlay(image: np.ndarray, mask: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """The image dimmed to grey, with true positives green, false positives magenta and
    false negatives orange."""
    grey = (image.astype(np.float32).mean(axis=2, keepdims=True) * 0.5 + 60).astype(np.uint8)
    out = np.repeat(grey, 3, axis=2)
    mask = np.asarray(mask, bool)
    truth = np.asarray(truth, bool)
    out[mask & truth] = TP_COLOUR
    out[mask & ~truth] = FP_COLOUR
    out[~mask & truth] = FN_COLOUR
    return out


def example_frames(examples: Sequence[dict]):
    """Rows of (noisy frame, RGB-rule detections, YUV-rule detections).

    Each example is a dict with ``title``, ``image`` (RGB uint8), ``truth`` (bool mask of the
    marker pixels) and ``masks`` (rule -> bool mask).
    """
    n = len(examples)
    rules = list(examples[0]["masks"])
    fig, axes = plt.subplots(n, 1 + len(rules), figsize=(3.2 * (1 + len(rules)), 2.5 * n), squeeze=False)
    for i, ex in enumerate(examples):
        axes[i, 0].imshow(ex["image"])
        axes[i, 0].set_title(ex["title"], fontsize=8)
        for j, rule in enumerate(rules):
            axes[i, 1 + j].imshow(detection_overlay(ex["image"], ex["masks"][rule], ex["truth"]))
            axes[i, 1 + j].set_title(f"{RULE_STYLE.get(rule, {'label': rule})['label']}", fontsize=8)
        for ax in axes[i]:
            ax.set_xticks([])
            ax.set_yticks([])
    fig.text(0.5, 0.0, "green: correct marker pixel, magenta: false detection, orange: missed marker pixel",
             ha="center", fontsize=8)
    fig.tight_layout()
    return fig


def steps_curves(curves: pd.DataFrame, x: str = "block", y: str = "steps", hue: str = "condition",
                 lo: str = "lo", hi: str = "hi", ax=None, logy: bool = True):
    """Grouped run means (``y``) with an interval band (``lo``, ``hi``), one line per ``hue``."""
    if ax is None:
        _fig, ax = plt.subplots(figsize=(5, 3))
    for name, g in curves.groupby(hue, sort=False):
        g = g.sort_values(x)
        line, = ax.plot(g[x], g[y], marker="o", ms=3, label=str(name))
        ax.fill_between(g[x], g[lo], g[hi], alpha=0.2, color=line.get_color())
    if logy:
        ax.set_yscale("log")
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return ax
