"""Block means and final blocks, defined once for any per-episode frame with ``run``, ``episode`` (from 0 within each
run) and value columns.

Block ``b`` of size ``block`` holds episodes ``b * block`` to ``(b + 1) * block - 1`` (a last partial block kept
unless ``complete=True``) and is labelled (column ``episode``, the curves' x) by the episodes completed at its end.
Curves average the runs' block means ("grouped run means", thesis ch. 2) with a 95% t interval over runs, the
independent units. The **final block** of a condition (the ``by`` columns) is its last ``block`` episodes, by default
the last fifth, ``n // 5`` and at least 1 (the fully greedy block of the thesis' schedules: the last 60 of 300
episodes with one goal, 100 of 500 with two)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from visrl.core.stats import mean_ci
from visrl.core.validation import check_choice, check_int

#: the final (fully greedy) block is the last 1/FINAL_PARTS of a condition's episodes by default
FINAL_PARTS = 5


def _cols(value) -> list[str]:
    return [value] if isinstance(value, str) else list(value)


def _check(frame: pd.DataFrame, need: Sequence[str]) -> None:
    if not isinstance(frame, pd.DataFrame):
        raise ValueError(f"frame must be a pandas DataFrame; got {type(frame).__name__}")
    missing = [c for c in need if c not in frame.columns]
    if missing:
        raise ValueError(f"frame must have the columns {missing}; has {list(frame.columns)}")


def block_means(
    frame: pd.DataFrame, value, block: int, by: Sequence[str] = (), *, complete: bool = False, stat: str = "mean"
) -> pd.DataFrame:
    """Per run (and ``by`` group) the mean (or ``stat="sum"``) of ``value`` over blocks of ``block`` episodes."""
    check_int("block", block, min_value=1)
    check_choice("stat", stat, ("mean", "sum"))
    values, by = _cols(value), list(by)
    _check(frame, by + ["run", "episode"] + values)
    f = frame[by + ["run", "episode"] + values].assign(block=frame["episode"].to_numpy() // block)
    g = f.groupby(by + ["run", "block"], sort=False)
    out = getattr(g[values], stat)()
    out.insert(0, "n_in_block", g["episode"].count())
    out.insert(1, "episode", g["episode"].max() + 1)
    out = out.reset_index()
    if complete:
        out = out[out["n_in_block"] == block]

    def appearance(col: pd.Series) -> pd.Series:  # groups and runs by first appearance, blocks by number
        return col.map({v: i for i, v in enumerate(pd.unique(col))}) if col.name in by + ["run"] else col

    out = out.sort_values(by + ["run", "block"], kind="stable", key=appearance)
    return out.drop(columns="n_in_block").reset_index(drop=True)[by + ["run", "block", "episode"] + values]


def block_curves(frame: pd.DataFrame, value: str, block: int, by: Sequence[str] = ()) -> pd.DataFrame:
    """The thesis' grouped run means of ``value`` with a 95% interval over runs."""
    return summarize_runs(block_means(frame, value, block, by), value, list(by) + ["block", "episode"])


def final_block_size(n_episodes: int, block: int | None = None) -> int:
    check_int("n_episodes", n_episodes, min_value=1)
    return int(_final_sizes(np.asarray(n_episodes), block))


def _final_sizes(n_episodes: np.ndarray, block: int | None) -> np.ndarray | int:
    return np.maximum(1, n_episodes // FINAL_PARTS) if block is None else check_int("block", block, min_value=1)


def final_block(frame: pd.DataFrame, block: int | None = None, by: Sequence[str] = ()) -> pd.DataFrame:
    """The rows of each ``by`` group's final block, in frame order (``by=["run"]``: each run's own)."""
    by = list(by)
    _check(frame, by + ["episode"])
    ep = frame["episode"].to_numpy()
    n_ep = (
        frame.groupby(by, sort=False)["episode"].transform("max").to_numpy() if by else np.full(len(frame), ep.max())
    ) + 1
    return frame[ep >= n_ep - _final_sizes(n_ep, block)]


def final_means(frame: pd.DataFrame, value="steps", block: int | None = None, by: Sequence[str] = ()) -> pd.DataFrame:
    """Each run's mean of ``value`` over its condition's final block."""
    values, by = _cols(value), list(by)
    _check(frame, by + ["run"] + values)
    return final_block(frame, block, by).groupby(by + ["run"], sort=False)[values].mean().reset_index()


def run_means(frame: pd.DataFrame, value: str, by: Sequence[str] = ()) -> pd.DataFrame:
    return frame.groupby(list(by) + ["run"], sort=False)[value].mean().reset_index()


def summarize_runs(per_run: pd.DataFrame, value: str, by: Sequence[str]) -> pd.DataFrame:
    """Mean over runs with a 95% t interval per ``by`` group (columns mean, lo, hi, n_runs)."""
    by = list(by)
    groups = per_run.groupby(by, sort=False) if by else [((), per_run)]
    rows = [(*(k if isinstance(k, tuple) else (k,)), *mean_ci(g[value]), g["run"].nunique()) for k, g in groups]
    return pd.DataFrame(rows, columns=by + ["mean", "lo", "hi", "n_runs"])
