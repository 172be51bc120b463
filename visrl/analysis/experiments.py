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
  With a ``dask.distributed.Client`` (or ``$VISRL_DASK_SCHEDULER``, see
  :mod:`visrl.core.distributed`) the runs go to the cluster in chunks; the result is bit-identical.
- :func:`grouped_run_means` (docs/method.md §8.1): each run's block means averaged over runs;
  :func:`final_performance`: each run's mean over the last block (the fully greedy one).
  Both are thin wrappers of :mod:`visrl.analysis.blocks`, which defines blocks and final
  blocks once.
"""

from __future__ import annotations

import itertools
import time
import warnings
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

import numpy as np
import pandas as pd

from visrl.analysis import blocks
from visrl.analysis import cache as result_cache
from visrl.analysis.cache import RESULTS_DIR, cache_key, code_fingerprint  # noqa: F401  (re-exported)
from visrl.core.distributed import check_sweep, map_chunks, n_workers, resolve_client, run_chunks_of
from visrl.core.stats import mean_ci
from visrl.core.validation import check_bool, check_int
from visrl.room.engine import RoomCondition, RoomTrainResult, check_room_conditions, train

METRICS = ("steps", "sum_abs_dq", "return", "n_states", "success")
#: columns that identify a condition in the tidy frame
CONDITION_COLUMNS = (
    "condition",
    "task",
    "actions",
    "start",
    "reward",
    "n_episodes",
    "alpha",
    "gamma",
    "epsilon_start",
    "epsilon_every",
)


@dataclass
class ExperimentResult(RoomTrainResult):
    """A trained condition grid: what :func:`visrl.room.engine.train` returns, and whether it
    came from the cache (then ``agent_steps`` and ``seconds`` are the original computation's)."""

    from_cache: bool = False
    """True when loaded from data/results/"""


def condition_grid(
    tasks=("one_goal", "two_goal"), starts=("fixed", "random"), actions=("primitive", "extended"), **fields
) -> list[RoomCondition]:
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
    return [
        RoomCondition(**dict(zip(names, combo)), **shared).resolved() for combo in itertools.product(*axes.values())
    ]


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
    client=None,
    chunk_runs: int | None = None,
) -> ExperimentResult:
    """Train every condition with ``n_runs`` seeded runs; see the module docstring.

    The convention shared with :func:`visrl.gridworld.engine.run_conditions`: arguments
    ``(conditions, n_runs, seed=0, *, ..., client=None, chunk_runs=None)``; run ``i`` of a
    condition with seed key ``k`` (its ``seed_key``, default its position in the list) uses
    ``visrl.core.seeding.run_seed_sequences(seed, n_runs, k)[i]``; the frame has one row per
    (condition, run, episode): ``run`` (0..n_runs-1 within its condition), ``episode``, the
    metrics, then the condition columns (``condition`` first).

    ``client``: a ``dask.distributed.Client``; None uses
    :func:`visrl.core.distributed.get_client` (``$VISRL_DASK_SCHEDULER``, else in-process).
    The runs are cut into chunks of ``chunk_runs`` runs of one condition (default: about four
    chunks per worker; in-process without ``chunk_runs``: one chunk per task, i.e. one batch)
    and the chunks' results are assembled in canonical order (task groups in order of first
    appearance, then condition, then run), bit-identical to one in-process batch. Recorded
    trajectories are sorted by condition, run, episode and step. ``seconds`` is the sweep's
    wall time; ``camera_calls`` depends on the chunking (each process has its own memo).
    """
    conditions = check_room_conditions(conditions)
    check_sweep(n_runs, seed, chunk_runs)
    check_bool("cache", cache)
    check_bool("return_q", return_q)
    resolved = [c.resolved() for c in conditions]
    kwargs = dict(
        camera=camera,
        width=width,
        height=height,
        fov_deg=fov_deg,
        return_q=return_q,
        snapshot_episodes=tuple(int(e) for e in snapshot_episodes),
        record_runs=tuple(int(r) for r in record_runs),
        record_episodes=tuple(int(e) for e in record_episodes),
    )
    for e in kwargs["snapshot_episodes"]:
        check_int("snapshot_episodes", e, min_value=0, max_value=max(c.n_episodes for c in resolved))
    for r in kwargs["record_runs"]:
        check_int("record_runs", r, min_value=0, max_value=n_runs - 1)
    path = None
    if cache and result_cache.enabled():
        params = {"conditions": [asdict(c) for c in resolved], "n_runs": n_runs, "seed": seed, **kwargs}
        path = result_cache.entry_path("room", params, results_dir)
        res = _cached(path)
        if res is not None:
            return res
    res = _run_room_chunks(resolved, n_runs, seed, kwargs, resolve_client(client), chunk_runs)
    _store(path, res)
    return res


def _run_room_chunks(resolved, n_runs, seed, kwargs, client, chunk_runs) -> ExperimentResult:
    """Cut the sweep into chunks, run them (in-process or on ``client``) and assemble the result."""
    keyed = [replace(c, seed_key=i if c.seed_key is None else c.seed_key) for i, c in enumerate(resolved)]
    groups: dict[str, list[int]] = {}
    for i, c in enumerate(resolved):
        groups.setdefault(c.task, []).append(i)
    if client is None and chunk_runs is None:  # one batch per task, as train() itself does
        chunks = [([keyed[i] for i in idx], idx, n_runs, seed, None, kwargs) for idx in groups.values()]
    else:
        ranges = run_chunks_of(n_runs, chunk_runs, len(resolved), n_workers(client))
        chunks = [
            ([keyed[i]], [i], n_runs, seed, list(r), kwargs) for idx in groups.values() for i in idx for r in ranges
        ]
    units = [len(ids) * (n_runs if r is None else len(r)) for _, ids, _, _, r, _ in chunks]
    t0 = time.perf_counter()
    parts = map_chunks(
        train_chunk,
        chunks,
        client=client,
        desc="room runs",
        units=units,
        unit="runs",
        steps_of=lambda p: p["agent_steps"],
    )
    seconds = time.perf_counter() - t0
    res = ExperimentResult(
        frame=pd.concat([p["frame"] for p in parts], ignore_index=True), conditions=resolved, seconds=seconds
    )
    for p in parts:
        res.agent_steps += p["agent_steps"]
        res.camera_calls += p["camera_calls"]
    for i in range(len(resolved)):
        mine = [p for p in parts if i in p["q"] or i in p["snapshots"]]
        if kwargs["return_q"]:
            res.q[i] = np.concatenate([p["q"][i] for p in mine])
        if kwargs["snapshot_episodes"]:
            res.snapshots[i] = {
                e: np.concatenate([p["snapshots"][i][e] for p in mine]) for e in mine[0]["snapshots"][i]
            }
    trajs = [p["trajectories"] for p in parts if p["trajectories"] is not None]
    if trajs:
        t = pd.concat(trajs, ignore_index=True)
        res.trajectories = t.sort_values(["condition", "run", "episode", "step"], kind="stable", ignore_index=True)
    return res


def train_chunk(conditions, cond_ids, n_runs, seed, run_ids, kwargs) -> dict:
    """One chunk of :func:`run_conditions`: ``conditions`` (with their seed keys set) trained for
    ``run_ids`` of ``n_runs`` (None: all), relabelled with their positions ``cond_ids`` in the
    sweep. Module-level and pure so Dask workers can import and rerun it."""
    kw = dict(kwargs)
    if run_ids is not None:
        kw["record_runs"] = tuple(r for r in kw["record_runs"] if r in run_ids)
    max_ep = max(c.n_episodes for c in conditions)
    kw["snapshot_episodes"] = tuple(e for e in kw["snapshot_episodes"] if e <= max_ep)
    out = train(conditions, n_runs, seed, run_ids=run_ids, **kw)
    ids = np.asarray(cond_ids, dtype=np.int64)
    frame = out.frame
    frame["condition"] = ids[frame["condition"].to_numpy()]
    traj = out.trajectories
    if traj is not None:
        traj["condition"] = ids[traj["condition"].to_numpy()]
    snaps = {int(ids[k]): v for k, v in out.snapshots.items()}
    if kwargs["snapshot_episodes"]:
        for i in ids:
            snaps.setdefault(int(i), {})
    return {
        "frame": frame,
        "q": {int(ids[k]): v for k, v in out.q.items()},
        "snapshots": snaps,
        "trajectories": traj,
        "agent_steps": out.agent_steps,
        "camera_calls": out.camera_calls,
    }


def _condition_cols(df: pd.DataFrame) -> list[str]:
    return [c for c in df.columns if c not in METRICS and c not in ("run", "episode")]


def grouped_run_means(df: pd.DataFrame, block: int, metrics=("steps", "sum_abs_dq", "return")) -> pd.DataFrame:
    """docs/method.md §8.1 "grouped run means": per run the mean over blocks of episodes, then the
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
    the fully greedy part of the schedules of docs/method.md §6.2; :func:`visrl.analysis.blocks.final_means`).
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
    greedy block of the schedules of docs/method.md §6.2); ``final_success`` is the share of those episodes that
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
        rows.append(
            {
                **dict(zip(by, key)),
                "runs": len(g),
                "total_steps": m,
                "total_lo": lo,
                "total_hi": hi,
                "final_steps": fm,
                "final_lo": flo,
                "final_hi": fhi,
                "final_success": float(s.mean()),
            }
        )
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
