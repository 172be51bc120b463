"""A grid of room conditions with N seeded runs each (:func:`visrl.room.engine.train`), cached on disk
(:mod:`visrl.analysis.cache`) and, with a Dask client, run in chunks, bit-identical."""

from __future__ import annotations

import functools
import itertools
import os
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import pandas as pd

from visrl.analysis import blocks, cluster
from visrl.analysis import cache as result_cache
from visrl.core.validation import check_bool
from visrl.room.engine import (
    RoomCondition,
    RoomTrainResult,
    check_room_conditions,
    clear_counts_caches,
    merge_runs,
    train,
)

METRICS = ("steps", "sum_abs_dq", "return", "n_states", "success")


@dataclass
class ExperimentResult(RoomTrainResult):
    """A room result and whether it came from the cache (then ``agent_steps`` and ``seconds`` are the original's)."""

    from_cache: bool = False


def condition_grid(
    tasks=("one_goal", "two_goal"), starts=("fixed", "random"), actions=("primitive", "extended"), **fields
) -> list[RoomCondition]:
    """Cross product of the given values as RoomConditions (task-major order); a list in ``fields`` is one more axis."""
    for name, v in (("tasks", tasks), ("starts", starts), ("actions", actions)):
        if isinstance(v, str) or not len(v):
            raise ValueError(f"{name} must be a non-empty list; got {v!r}")
    axes = {"task": list(tasks), "start": list(starts), "actions": list(actions)}
    axes.update({k: list(v) for k, v in fields.items() if isinstance(v, (list, tuple))})
    shared = {k: v for k, v in fields.items() if k not in axes}
    return [RoomCondition(**dict(zip(axes, combo)), **shared) for combo in itertools.product(*axes.values())]


def run_conditions(
    conditions,
    n_runs: int,
    seed: int = 0,
    *,
    cache: bool = False,
    results_dir: str | Path | None = None,
    client=None,
    chunk_runs: int | None = None,
    **train_kw,
) -> ExperimentResult:
    """Train every condition with ``n_runs`` seeded runs (``train_kw`` go to :func:`visrl.room.engine.train`, which
    checks them); one frame row per (condition, run, episode). Run ``i`` of a condition is the same run in any sweep
    with the same seed: with a client (None: the environment's) or ``chunk_runs`` the sweep runs in chunks of
    ``run_ids``, reassembled bit-identical (only ``seconds`` and ``camera_calls`` differ)."""
    conditions = check_room_conditions(conditions)
    check_bool("cache", cache)
    # sequences as tuples: hashable, and the same cache key for a list
    train_kw = {k: tuple(v) if isinstance(v, list | range) else v for k, v in train_kw.items()}
    path = None
    if cache and result_cache.enabled():
        kw = {k: v for k, v in train_kw.items() if k != "threads"}  # threads never change the numbers
        params = {"conditions": [asdict(c) for c in conditions], "n_runs": n_runs, "seed": seed, **kw}
        path = result_cache.entry_path("room", params, results_dir)
        value = result_cache.load(path)  # None: none, or unreadable (reported); another layout has another key
        if value is not None:
            value["conditions"] = [RoomCondition(**c) for c in value["conditions"]]
            return ExperimentResult(**value, from_cache=True)
    client = cluster.resolve_client(client)
    if client is not None:
        train_kw.setdefault("threads", 1)  # the workers are the cores
    t0 = time.perf_counter()
    if client is None and chunk_runs is None:
        chunks = [None]  # one call of every run: train batches each task's conditions itself
    else:
        chunks = [list(r) for r in cluster.run_chunks_of(n_runs, chunk_runs, n_workers=cluster.n_workers(client))]
    parts = cluster.map_chunks(
        functools.partial(train, conditions, n_runs, seed, **train_kw),
        [{"run_ids": run_ids} for run_ids in chunks],
        client=client,
        desc="room runs",
        units=[len(conditions) * (n_runs if run_ids is None else len(run_ids)) for run_ids in chunks],
        steps_of=lambda p: p.agent_steps,
    )
    res = _assemble(parts, time.perf_counter() - t0)
    if path is not None:
        result_cache.save(path, {f.name: getattr(res, f.name) for f in fields(RoomTrainResult)})
    return res


def _assemble(parts: list[RoomTrainResult], seconds: float) -> ExperimentResult:
    """One result from the chunks' (each every condition, a range of run ids, in run order)."""
    res = merge_runs(parts, seconds)
    return ExperimentResult(**{f.name: getattr(res, f.name) for f in fields(RoomTrainResult)})


def _condition_cols(df: pd.DataFrame) -> list[str]:
    return [c for c in df.columns if c not in METRICS and c not in ("run", "episode")]


def final_performance(df: pd.DataFrame, block: int | None = None, metric: str = "steps") -> pd.DataFrame:
    """Each run's mean ``metric`` over its last ``block`` episodes (default: the greedy last fifth, method.md §6.2)."""
    cond = _condition_cols(df)
    out = blocks.final_means(df, metric, block=block, by=cond)
    return out.sort_values(cond + ["run"], kind="stable").reset_index(drop=True)[cond + ["run", metric]]


def total_training_steps(df: pd.DataFrame) -> pd.DataFrame:
    return df.groupby(_condition_cols(df) + ["run"], sort=True)["steps"].sum().reset_index(name="total_steps")


#: the ``dask.*`` bench workload: (runs, episodes) of two goals, random starts, extended actions
#: (full: ~10M agent steps, ~10 CPU s in-process, so ~5 s per worker; quick: ~1.5 CPU s); smoke: (4, 5)
BENCH_WORKLOAD = {True: (80, 250), False: (300, 500)}


def bench(quick: bool, smoke: bool = False) -> dict[str, float]:
    """``dask.*`` for ``python -m visrl.bench``: :data:`BENCH_WORKLOAD` (smoke: 4 runs of 5) in-process and on a
    2-worker ``LocalCluster`` in two chunks. ``speedup_idle_estimate`` (in-process CPU / the busier worker's CPU) is
    the speedup two idle cores would give: Linux's autogroup scheduler shares the CPU between sessions, so on a busy
    machine two workers get about one session's share."""
    from distributed import Client, LocalCluster  # deferred: heavy optional import, the bench only

    n_runs, n_ep = (4, 5) if smoke else BENCH_WORKLOAD[bool(quick)]
    cond = RoomCondition(task="two_goal", actions="extended", start="random", n_episodes=n_ep)
    rounds = []
    with (
        LocalCluster(n_workers=2, threads_per_worker=1, processes=True, **cluster.NO_DASHBOARD) as local,
        Client(local) as client,
    ):
        for _ in range(1 if quick else 2):  # alternate, keep the best of each: the machines are shared
            _warm_worker()
            t0, c0 = time.perf_counter(), time.process_time()
            ref = run_conditions(cond, n_runs, 0)
            t_in, c_in = time.perf_counter() - t0, time.process_time() - c0
            client.run(_warm_worker)
            w0 = client.run(time.process_time)
            t0 = time.perf_counter()
            res = run_conditions(cond, n_runs, 0, client=client, chunk_runs=n_runs // 2)
            t_dask = time.perf_counter() - t0
            w1 = client.run(time.process_time)
            rounds.append((t_in, c_in, t_dask, [w1[w] - w0[w] for w in w0]))
    best_in = min(rounds, key=lambda r: r[0])
    best_dask = min(rounds, key=lambda r: r[2])
    return {
        "dask.seconds_in_process": best_in[0],
        "dask.seconds_2_workers": best_dask[2],
        "dask.speedup_2_workers": best_in[0] / best_dask[2],
        "dask.cpu_seconds_in_process": best_in[1],
        "dask.cpu_seconds_2_workers": float(sum(best_dask[3])),
        "dask.speedup_idle_estimate": best_in[1] / max(max(best_dask[3]), 1e-9),
        "dask.agent_steps": float(ref.agent_steps),
        "dask.frames_identical": float(res.frame.equals(ref.frame)),
        "dask.load_average_1min": os.getloadavg()[0],
    }


def _warm_worker() -> None:
    """Load the compiled kernels (not timed), then empty the camera memo so the timed run starts cold."""
    train(RoomCondition(task="two_goal", actions="extended", start="random", n_episodes=1, max_steps=20), 1, 0)
    clear_counts_caches()
