"""Shared by the figure modules: the palette (colour-blind safe, one colour per role), the axis
labels of the metrics, a line with its band, error bars from intervals, the figures' finish (with
a key below the panels), and readable log axes."""

from __future__ import annotations

import matplotlib as mpl
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import FuncFormatter, LogLocator, MaxNLocator, NullFormatter

from visrl.core.validation import check_choice

#: Okabe & Ito's colour-blind-safe palette (Okabe and Ito 2008, "Color Universal Design").
OKABE_ITO = {
    "black": "#000000",
    "orange": "#E69F00",
    "sky_blue": "#56B4E9",
    "green": "#009E73",
    "yellow": "#F0E442",
    "blue": "#0072B2",
    "vermillion": "#D55E00",
    "purple": "#CC79A7",
    "grey": "#999999",
}
_P = OKABE_ITO

#: One colour per thing, the same in every notebook: ``ROLES[role][key]``.
ROLES: dict[str, dict[str, str]] = {
    # colour rule of the camera (05)
    "rule": {"rgb": _P["vermillion"], "yuv": _P["blue"]},
    # action set: room "primitive"/"extended", gridworld "baseline"/"extended" (01, 02, 03)
    "actions": {"primitive": _P["sky_blue"], "baseline": _P["sky_blue"], "extended": _P["orange"]},
    # start mode when it is the only thing a figure compares (else a line style: START_LINESTYLE)
    "start": {"fixed": _P["green"], "random": _P["purple"]},
    # who flies (02, 04): the trained agent, the rule-based controller, the autopilot, a random policy
    "who": {"agent": _P["blue"], "rule-based": _P["black"], "autopilot": _P["green"], "random": _P["grey"]},
    # gridworld state representation (01)
    "state": {"absolute": _P["blue"], "vision": _P["orange"], "random": _P["grey"]},
    # where a flight happens (06); emulator ablations get the remaining colours
    "source": {
        "simulation": _P["blue"],
        "emulated flight": _P["vermillion"],
        "flight logs": _P["black"],
        "no delay": _P["green"],
        "delay + wait fix": _P["purple"],
        "delay only": _P["orange"],
        "clean camera": _P["sky_blue"],
        "noisy camera": _P["vermillion"],
        "simulated": _P["blue"],
        "emulated": _P["vermillion"],
        "training": _P["grey"],
    },
    # learned greedy actions (03)
    "action": {
        "forward": _P["green"],
        "left": _P["sky_blue"],
        "right": _P["orange"],
        "option": _P["purple"],
        "unseen": "#DDDDDD",
    },
    # what the real logs' overview (06) marks on a flown log: hold windows, commanded and pilot turns
    "log event": {"hold": _P["orange"], "turn": _P["vermillion"]},
    # the markers' physical colours, drawn in palette tones
    "marker": {"red": _P["vermillion"], "blue": _P["blue"]},
    # detection outcome of a pixel (05 overlays)
    "outcome": {"true positive": _P["green"], "false positive": _P["purple"], "missed": _P["orange"]},
}
#: fixed start solid, random start dashed (with the action set as the colour)
START_LINESTYLE = {"fixed": "-", "random": "--"}
#: everything else (reference lines, neutral boxes)
NEUTRAL = _P["grey"]
#: the order of matplotlib's default colours once visrl.plots is imported: a line drawn without
#: a role's colour still comes from the palette (black last: it marks references)
DEFAULT_CYCLE = [_P[c] for c in ("blue", "orange", "green", "vermillion", "purple", "sky_blue", "yellow", "black")]
mpl.rcParams["axes.prop_cycle"] = mpl.cycler(color=DEFAULT_CYCLE)
#: the axis label of each per-episode metric (gridworld and room learning curves alike)
METRIC_LABELS = {"steps": "steps per episode", "sum_abs_dq": "sum of |dQ| per episode", "return": "return per episode"}


def colour(role: str, key: str) -> str:
    return ROLES[check_choice("role", role, ROLES)][check_choice("key", key, ROLES[role])]


def colour_or(role: str, key: str) -> str:
    return ROLES.get(role, {}).get(key, NEUTRAL)


def condition_style(start: str, actions: str) -> dict:
    """Line style of a (start, action set) condition: colour by action set, dashes by start."""
    return {"color": colour_or("actions", actions), "ls": START_LINESTYLE.get(start, "-")}


def readable_log_axis(ax, which: str = "y") -> None:
    """Plain-number ticks on a log axis (round numbers within a decade, else 1, 2, 5 per decade); call it after drawing."""
    axis = ax.yaxis if which == "y" else ax.xaxis
    lo, hi = ax.get_ylim() if which == "y" else ax.get_xlim()
    if hi / max(lo, 1e-300) < 10:
        axis.set_major_locator(MaxNLocator(nbins=6))
    else:
        axis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
    axis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))
    axis.set_minor_formatter(NullFormatter())


def errorbars(ax, x, y, lo, hi, *, horizontal: bool = False, **kw):
    """``ax.errorbar`` of ``y`` at ``x`` with its interval ``lo``..``hi`` (``horizontal``: values along x)."""
    y, lo, hi = (np.asarray(v, dtype=float) for v in (y, lo, hi))
    err = [y - lo, hi - y]
    return ax.errorbar(y, x, xerr=err, **kw) if horizontal else ax.errorbar(x, y, yerr=err, **kw)


def band(ax, x, lo, hi, y, *, alpha: float = 0.2, **line):
    (drawn,) = ax.plot(x, y, **line)
    ax.fill_between(x, lo, hi, color=drawn.get_color(), alpha=alpha)
    return drawn


def finish(fig, title: str = "", *, ax=None, rect=None, key=None, ncol: int = 2, fontsize: float = 8, **legend):
    """The title (the figure's, or the one axes' ``ax``), the ``key`` handles below the panels (``rect``: the layout's
    box, its bottom the key's height) and the tight layout; returns ``fig``."""
    if title and ax is not None:
        ax.set_title(title, fontsize=9)
    elif title:
        fig.suptitle(title, fontsize=10)
    if key:
        fig.legend(handles=key, loc="lower center", ncol=ncol, fontsize=fontsize, frameon=False, **legend)
    fig.tight_layout(rect=rect)
    return fig


def panel_grid(n: int, ncols: int, width: float, height: float, pad: float = 0.0, **subplots):
    """``(fig, axes)``: ``n`` panels of ``width`` x ``height`` inches in rows of ``ncols`` (+ ``pad`` for a key)."""
    nrows = -(-n // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(width * ncols, height * nrows + pad), squeeze=False, **subplots)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    return fig, axes.ravel()[:n]


def no_ticks(*axes) -> None:
    for ax in axes:
        ax.set(xticks=[], yticks=[])
