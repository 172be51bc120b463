"""Per-run measures over a gridworld run's frame and result."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from visrl.analysis import blocks
from visrl.core.validation import check_int
from visrl.gridworld.engine import GridworldResult
from visrl.gridworld.world import GridWorld
from visrl.learning.learner import select_one


def last_episodes(frame: pd.DataFrame, n_last: int) -> pd.DataFrame:
    check_int("n_last", n_last, min_value=1)
    return blocks.final_block(frame, block=n_last, by=_run_keys(frame))


def _run_keys(frame: pd.DataFrame) -> list[str]:
    """Columns that identify one run: ``run`` is numbered within its condition (run_conditions)."""
    return ["condition", "run"] if "condition" in frame.columns else ["run"]


def performance(
    frame: pd.DataFrame, first_episode: int, value: str = "steps", by: Sequence[str] = ("condition",)
) -> pd.DataFrame:
    """Per run, the mean of ``value`` over its episodes numbered ``first_episode`` and later (from 0)."""
    check_int("first_episode", first_episode, min_value=0)
    sub = frame[frame["episode"] >= first_episode]
    keep = [c for c in by if c in sub.columns]
    hidden = [c for c in _run_keys(sub)[:-1] if c not in keep]  # a run is (condition, run)
    out = blocks.run_means(sub, value, keep + hidden).rename(columns={value: "perf"})
    return out.drop(columns=hidden)[[*keep, "run", "perf"]]


def policy_change(result: GridworldResult, runs: Sequence[int], visited: int = 0) -> pd.DataFrame:
    """Share of cells whose North-facing greedy action changed between consecutive snapshots, among
    the cells whose state had been seen at both. Columns: run, episode (the later snapshot), changed."""
    rows = []
    for run in runs:
        world = result.world_of(run)
        n = world.size
        cfg = np.array([world.config_id(r, c, 0, visited) for r in range(1, n + 1) for c in range(1, n + 1)])
        sid = world.state_of_config[cfg]
        greedy, seen = result.snapshot_policies(run)
        for k in range(1, len(greedy)):
            both = seen[k - 1, sid] & seen[k, sid]
            changed = float(np.mean(greedy[k - 1, sid][both] != greedy[k, sid][both])) if both.any() else np.nan
            rows.append((run, int(result.snapshot_episodes[k]), changed))
    return pd.DataFrame(rows, columns=["run", "episode", "changed"])


def greedy_rollout(world: GridWorld, q: np.ndarray, max_steps: int = 500) -> dict:
    """The pure greedy policy of a Q table from the fixed start: ``steps``, ``success`` and ``shuttle``, the
    share of steps that undo the previous one (the thesis' "shuttling in front of a goal")."""
    check_int("max_steps", max_steps, min_value=1)
    c = int(world.start_configs[0])
    prev, undo, steps, done = -1, 0, 0, False
    for steps in range(1, max_steps + 1):  # noqa: B007  (steps is the episode's length after the loop)
        a = int(select_one(q, world.state_of_config[c], world.action_mask[c], 1.0, 0.0, 0.0, True))  # greedy, offered
        undo += (a, prev) in ((0, 3), (3, 0))
        done = bool(world.terminal[c, a])
        c, prev = int(world.next_config[c, a]), a
        if done:
            break
    return {"steps": steps, "success": done, "shuttle": undo / steps}


def steps_to_final(frame: pd.DataFrame, block: int = 20, tolerance: float = 0.1) -> pd.DataFrame:
    """Per run, total steps taken until its block mean first came within ``tolerance`` of its last
    complete block's mean (partial blocks dropped)."""
    rows = []
    keys = _run_keys(frame)
    means = blocks.block_means(frame, "steps", block, keys[:-1], complete=True)
    sums = blocks.block_means(frame, "steps", block, keys[:-1], complete=True, stat="sum")
    for _, g in means.groupby(keys, sort=False):
        m = g["steps"].to_numpy()
        k = int(np.argmax(m <= (1 + tolerance) * m[-1]))
        total = sums.loc[g.index, "steps"].to_numpy()[: k + 1].sum()  # same grouping, same row order
        rows.append((g["run"].iloc[0], int(g["episode"].iloc[k]), int(total)))
    return pd.DataFrame(rows, columns=["run", "episodes_to_final", "steps_to_final"])
