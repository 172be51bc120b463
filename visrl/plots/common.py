"""Per-run block means and summaries over runs shared by the figure modules (intervals: visrl.core.stats)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from visrl.core.stats import mean_ci


def run_means(frame: pd.DataFrame, value: str, by: Sequence[str] = ()) -> pd.DataFrame:
    """One row per run (and ``by`` group): the run's mean of ``value``."""
    return frame.groupby(list(by) + ["run"], sort=False)[value].mean().reset_index()


def summarize_runs(per_run: pd.DataFrame, value: str, by: Sequence[str]) -> pd.DataFrame:
    """Mean over runs with a 95% CI, per ``by`` group: columns by..., mean, lo, hi, n_runs."""
    rows = []
    for key, g in per_run.groupby(list(by), sort=False):
        key = key if isinstance(key, tuple) else (key,)
        m, lo, hi = mean_ci(g[value])
        rows.append((*key, m, lo, hi, g["run"].nunique()))
    return pd.DataFrame(rows, columns=list(by) + ["mean", "lo", "hi", "n_runs"])


def block_means(frame: pd.DataFrame, value: str, block: int, by: Sequence[str] = ()) -> pd.DataFrame:
    """Per run, the mean of ``value`` over consecutive blocks of ``block`` episodes.

    Columns: by..., run, block, episode (the block's last episode number, counted from 1), value.
    """
    f = frame.assign(block=frame["episode"].to_numpy() // block)
    out = f.groupby(list(by) + ["run", "block"], sort=False)[value].mean().reset_index()
    out["episode"] = (out["block"] + 1) * block
    return out


def block_curves(frame: pd.DataFrame, value: str, block: int, by: Sequence[str]) -> pd.DataFrame:
    """Block means averaged over runs with a 95% CI: by..., block, episode, mean, lo, hi, n_runs."""
    bm = block_means(frame, value, block, by)
    return summarize_runs(bm, value, list(by) + ["block", "episode"])
