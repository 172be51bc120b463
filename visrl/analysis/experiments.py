"""Run a grid of room conditions with N seeded runs each, cached on disk, and summarise it.

- :func:`condition_grid` builds the cross product of task x start x action set (x any other
  :class:`~visrl.room.engine.RoomCondition` field given as a list).
- :func:`run_conditions` trains them with :func:`visrl.room.engine.train` and returns an
  :class:`ExperimentResult` (tidy per-episode frame + final Q-tables when asked). With
  ``cache=True`` the result is stored under ``data/results/<hash>.pkl`` (written
  atomically), keyed by a hash of every parameter and of the package's source code, so a notebook
  rerun loads it instead of recomputing, and any change of parameters or of the code
  recomputes (a cached result can never be one the current code would not produce).
- :func:`grouped_run_means` (SPEC section 6): each run's block means averaged over runs;
  :func:`final_performance`: each run's mean over the last block (the fully greedy one).
  Both are thin wrappers of :mod:`visrl.analysis.blocks`, which defines blocks and final
  blocks once.
"""

from __future__ import annotations

import functools
import hashlib
import itertools
import json
import pickle
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np
import pandas as pd

from visrl import __version__
from visrl.analysis import blocks
from visrl.core.io import atomic_path
from visrl.core.notebook import PROJECT_ROOT
from visrl.room.engine import RoomCondition, RoomTrainResult, train
from visrl.core.stats import mean_ci
from visrl.core.validation import check_bool, check_int

RESULTS_DIR = PROJECT_ROOT / "data" / "results"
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


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """SHA-256 of every ``.py`` file of the package (path and content), computed once."""
    h = hashlib.sha256()
    package = Path(__file__).resolve().parent
    for path in sorted(package.rglob("*.py")):
        h.update(str(path.relative_to(package)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def cache_key(params: dict) -> str:
    """Hash of every parameter, the package version and its source code (16 hex digits)."""
    blob = json.dumps({"version": __version__, "code": code_fingerprint(), **params}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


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
    if cache:
        params = {"conditions": [asdict(c) for c in resolved], "n_runs": n_runs, "seed": seed, **kwargs}
        path = Path(results_dir or RESULTS_DIR) / f"room_{cache_key(params)}.pkl"
        if path.exists():
            with open(path, "rb") as fh:
                res = pickle.load(fh)
            res.from_cache = True
            return res
    out = train(resolved, n_runs, seed, **kwargs)
    res = ExperimentResult(**{f.name: getattr(out, f.name) for f in fields(RoomTrainResult)})
    if path is not None:
        with atomic_path(path) as tmp:
            with open(tmp, "wb") as fh:
                pickle.dump(res, fh, protocol=pickle.HIGHEST_PROTOCOL)
    return res


def _condition_cols(df: pd.DataFrame) -> list[str]:
    return [c for c in df.columns if c not in METRICS and c not in ("run", "episode")]


def grouped_run_means(df: pd.DataFrame, block: int, metrics=("steps", "sum_abs_dq", "return")) -> pd.DataFrame:
    """SPEC section 6 "grouped run means": per run the mean over blocks of episodes, then the
    mean over runs (:func:`visrl.analysis.blocks.grouped_run_means`; with every run of a
    condition having all episodes, the same as the mean over runs per episode, then over the block).

    Returns one row per (condition, block) with the condition columns, ``block`` (0-based),
    the metrics and ``episode`` (here the block's first episode). A last partial block is kept.
    """
    check_int("block", block, min_value=1)
    metrics = list(metrics)
    missing = [m for m in metrics + ["episode", "run"] if m not in df.columns]
    if missing:
        raise ValueError(f"df must have the columns {missing} (a frame from run_conditions)")
    cond = _condition_cols(df.drop(columns=[c for c in METRICS if c not in metrics]))
    out = blocks.grouped_run_means(df, metrics, block, cond).sort_values(cond + ["block"], kind="stable")
    out["episode"] = out["block"] * block  # this function's label: the block's first episode
    return out[cond + ["block"] + metrics + ["episode"]].reset_index(drop=True)


def final_performance(df: pd.DataFrame, block: int | None = None, metric: str = "steps") -> pd.DataFrame:
    """Each run's mean ``metric`` over its last ``block`` episodes (default: the last fifth,
    the fully greedy part of the SPEC schedules; :func:`visrl.analysis.blocks.final_means`).
    One row per (condition, run)."""
    cond = _condition_cols(df)
    if block is not None:
        check_int("block", block, min_value=1)
    out = blocks.final_means(df, metric, block=block, by=cond)
    return out.sort_values(cond + ["run"], kind="stable").reset_index(drop=True)[cond + ["run", metric]]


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
