"""Run a grid of room conditions with N seeded runs each, cached on disk, and summarise it.

- :func:`condition_grid` builds the cross product of task x start x action set (x any other
  :class:`~visrl.room.engine.RoomCondition` field given as a list).
- :func:`run_conditions` trains them with :func:`visrl.room.engine.train` and returns an
  :class:`ExperimentResult` (tidy per-episode frame + final Q-tables when asked). With
  ``cache=True`` the result is stored under ``data/results/room_<key>.zip`` (JSON, Parquet and
  ``.npy`` files in a zip, written atomically; see :mod:`visrl.analysis.cache`), keyed by a hash
  of every parameter, of the package's source code and of the numpy, pandas and pybullet
  versions, so a notebook rerun loads it instead of recomputing, and any change of parameters,
  code or libraries recomputes. A damaged entry is reported, recomputed and replaced.
- :func:`grouped_run_means` (SPEC section 6): average each episode over runs, then over
  blocks of ``block`` episodes; :func:`final_performance`: each run's mean over the last
  block (the fully greedy one).
"""

from __future__ import annotations

import itertools
import warnings
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np
import pandas as pd

from visrl.analysis import cache as result_cache
from visrl.analysis.cache import RESULTS_DIR, cache_key, code_fingerprint  # noqa: F401  (re-exported)
from visrl.room.engine import RoomCondition, RoomTrainResult, train
from visrl.core.stats import mean_ci
from visrl.core.validation import check_bool, check_int

METRICS = ("steps", "sum_abs_dq", "return", "n_states", "success")
#: columns that identify a condition in the tidy frame
CONDITION_COLUMNS = ("condition", "task", "actions", "start", "reward", "n_episodes", "alpha", "gamma", "epsilon_start", "epsilon_every")


@dataclass
class ExperimentResult(RoomTrainResult):
    """A trained condition grid: what :func:`visrl.room.engine.train` returns, and whether it
    came from the cache (then ``agent_steps`` and ``seconds`` are the original computation's)."""

    from_cache: bool = False
    """True when loaded from data/results/"""


def condition_grid(tasks=("one_goal", "two_goal"), starts=("fixed", "random"), actions=("primitive", "extended"), **fields) -> list[RoomCondition]:
    """Cross product of the given values as RoomConditions (task-major order).

    ``fields`` are other RoomCondition fields; a list/tuple value is a grid axis, a scalar
    is shared by every condition.
    """
    for name, v in (("tasks", tasks), ("starts", starts), ("actions", actions)):
        if isinstance(v, str) or not len(v):
            raise ValueError(f"{name} must be a non-empty list; got {v!r}")
    axes = {"task": list(tasks), "start": list(starts), "actions": list(actions)}
    shared = {}
    for k, v in fields.items():
        if isinstance(v, (list, tuple)):
            axes[k] = list(v)
        else:
            shared[k] = v
    names = list(axes)
    return [RoomCondition(**dict(zip(names, combo)), **shared).resolved() for combo in itertools.product(*axes.values())]


def _cached(path: Path | None) -> ExperimentResult | None:
    """The result cached at ``path`` (see :mod:`visrl.analysis.cache`), or None to compute it."""
    value = None if path is None else result_cache.load(path)
    if value is None:
        return None
    try:
        value["conditions"] = [RoomCondition(**c) for c in value["conditions"]]
        return ExperimentResult(**value, from_cache=True)
    except (KeyError, TypeError, ValueError) as exc:  # an entry of another layout: recompute
        warnings.warn(f"cache entry {path.name} does not hold a room result ({exc}); recomputing it", stacklevel=2)
        return None


def _store(path: Path | None, res: ExperimentResult) -> None:
    if path is not None:
        result_cache.save(path, {f.name: getattr(res, f.name) for f in fields(RoomTrainResult)})


def run_conditions(
    conditions,
    n_runs: int,
    seed: int = 0,
    *,
    camera: str = "raycast",
    width: int = 800,
    height: int = 600,
    fov_deg: float = 90.0,
    return_q: bool = False,
    snapshot_episodes=(),
    record_runs=(),
    record_episodes=(),
    cache: bool = False,
    results_dir: str | Path | None = None,
) -> ExperimentResult:
    """Train every condition with ``n_runs`` seeded runs; see the module docstring.

    Seeds: condition i (or its ``seed_key``) uses ``visrl.core.seeding.run_seed_sequences(seed,
    n_runs, condition=i)``, one stream per run.
    """
    if isinstance(conditions, RoomCondition):
        conditions = [conditions]
    conditions = list(conditions)
    if not conditions or not all(isinstance(c, RoomCondition) for c in conditions):
        raise ValueError(f"conditions must be a non-empty list of RoomCondition; got {conditions!r}")
    check_int("n_runs", n_runs, min_value=1)
    check_int("seed", seed, min_value=0)
    check_bool("cache", cache)
    check_bool("return_q", return_q)
    resolved = [c.resolved() for c in conditions]
    kwargs = dict(
        camera=camera, width=width, height=height, fov_deg=fov_deg, return_q=return_q,
        snapshot_episodes=tuple(int(e) for e in snapshot_episodes), record_runs=tuple(int(r) for r in record_runs),
        record_episodes=tuple(int(e) for e in record_episodes),
    )
    path = None
    if cache and result_cache.enabled():
        params = {"conditions": [asdict(c) for c in resolved], "n_runs": n_runs, "seed": seed, **kwargs}
        path = result_cache.entry_path("room", params, results_dir)
        res = _cached(path)
        if res is not None:
            return res
    out = train(resolved, n_runs, seed, **kwargs)
    res = ExperimentResult(**{f.name: getattr(out, f.name) for f in fields(RoomTrainResult)})
    _store(path, res)
    return res


def _condition_cols(df: pd.DataFrame) -> list[str]:
    return [c for c in df.columns if c not in METRICS and c not in ("run", "episode")]


def grouped_run_means(df: pd.DataFrame, block: int, metrics=("steps", "sum_abs_dq", "return")) -> pd.DataFrame:
    """SPEC section 6 "grouped run means": mean over runs per episode, then over blocks of episodes.

    Returns one row per (condition, block) with the condition columns, ``block`` (0-based),
    ``episode`` (the block's first episode) and the metrics. A last partial block is kept.
    """
    check_int("block", block, min_value=1)
    metrics = list(metrics)
    missing = [m for m in metrics + ["episode", "run"] if m not in df.columns]
    if missing:
        raise ValueError(f"df must have the columns {missing} (a frame from run_conditions)")
    cond = _condition_cols(df.drop(columns=[c for c in METRICS if c not in metrics]))
    per_ep = df.groupby(cond + ["episode"], sort=True)[metrics].mean().reset_index()
    per_ep["block"] = per_ep["episode"] // block
    out = per_ep.groupby(cond + ["block"], sort=True)[metrics].mean().reset_index()
    out["episode"] = out["block"] * block
    return out


def final_performance(df: pd.DataFrame, block: int | None = None, metric: str = "steps") -> pd.DataFrame:
    """Each run's mean ``metric`` over its last ``block`` episodes (default: the last fifth,
    the fully greedy part of the SPEC schedules). One row per (condition, run)."""
    cond = _condition_cols(df)
    rows = []
    for key, g in df.groupby(cond, sort=True):
        n_ep = int(g["episode"].max()) + 1
        b = max(n_ep // 5, 1) if block is None else check_int("block", block, min_value=1)
        last = g[g["episode"] >= n_ep - b]
        r = last.groupby("run")[metric].mean().reset_index()
        for c, v in zip(cond, key if isinstance(key, tuple) else (key,)):
            r[c] = v
        rows.append(r)
    return pd.concat(rows, ignore_index=True)[cond + ["run", metric]]


def total_training_steps(df: pd.DataFrame) -> pd.DataFrame:
    """Per (condition, run): total agent steps over all training episodes."""
    cond = _condition_cols(df)
    return df.groupby(cond + ["run"], sort=True)["steps"].sum().reset_index(name="total_steps")


def training_table(frame: pd.DataFrame, by=("task", "start", "actions"), block: int | None = None) -> pd.DataFrame:
    """The 02 table: per condition, total training steps and final steps to goal (mean and 95% CI over runs).

    Final = each run's mean over the last ``block`` episodes (default the last fifth: the fully
    greedy block of the SPEC schedules); ``final_success`` is the share of those episodes that
    reached the goal.
    """
    by = list(by)
    tot = total_training_steps(frame)
    fin = final_performance(frame, block)
    suc = final_performance(frame, block, metric="success")
    rows = []
    for key, g in tot.groupby(by, sort=False):
        key = key if isinstance(key, tuple) else (key,)
        sel = np.logical_and.reduce([fin[c] == v for c, v in zip(by, key)])
        f = fin[sel]["steps"].to_numpy()
        s = suc[np.logical_and.reduce([suc[c] == v for c, v in zip(by, key)])]["success"].to_numpy()
        m, lo, hi = mean_ci(g["total_steps"])
        fm, flo, fhi = mean_ci(f)
        rows.append({**dict(zip(by, key)), "runs": len(g), "total_steps": m, "total_lo": lo, "total_hi": hi,
                     "final_steps": fm, "final_lo": flo, "final_hi": fhi, "final_success": float(s.mean())})
    return pd.DataFrame(rows)


def trajectory_actions(trajectories: pd.DataFrame, condition: int, episode: int | None = None) -> np.ndarray:
    """Recorded actions of one condition, one row per (run, episode), padded with -1.

    ``episode`` picks one recorded episode (default: all recorded ones). The start row
    (action -1, step 0) is dropped. Rows are ordered by run, then episode.
    """
    t = trajectories[(trajectories["condition"] == condition) & (trajectories["step"] > 0)]
    if episode is not None:
        t = t[t["episode"] == episode]
    if t.empty:
        raise ValueError(f"no recorded steps for condition={condition}, episode={episode}")
    groups = [g.sort_values("step")["action"].to_numpy() for _, g in t.groupby(["run", "episode"], sort=True)]
    out = np.full((len(groups), max(len(g) for g in groups)), -1, dtype=np.int64)
    for i, g in enumerate(groups):
        out[i, : len(g)] = g
    return out
