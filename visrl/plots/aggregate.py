"""Performance profiles (drawing only; the numbers come from :mod:`visrl.analysis.aggregate`)."""

from __future__ import annotations

import pandas as pd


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
