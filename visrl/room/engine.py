"""Batched training in the room: many independent runs and several conditions at once.

:class:`RoomCondition` is one training condition (defaults of docs/method.md §6); :func:`train`
trains ``n_runs`` seeded runs of each through :func:`visrl.room.loop.run_episodes`. A camera
stepped from Python (pybullet) reuses the counts of an exact pose already seen
(:class:`CountsCache`, shared by the ``train`` calls of the process).
"""

from __future__ import annotations

import functools
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numba
import numpy as np
import pandas as pd

from visrl.core.validation import check_bool, check_choice, check_int, check_probability, check_range
from visrl.learning.learner import TIE_RULES
from visrl.learning.schedule import TASK_EPISODES, epsilon_schedule
from visrl.room.loop import TRAJECTORY_COLUMNS, run_episodes, run_streams
from visrl.room.model import RoomModel, check_thresholds, make_room_camera
from visrl.room.rules import ACTION_SETS, CORRIDOR_BLUE, N_ACTIONS, START_MODES, reward_rules, room_motion
from visrl.scene import tasks as room
from visrl.vision.cameras import KINDS
from visrl.vision.encoder import Thresholds


@dataclass(frozen=True)
class RoomCondition:
    """One training condition of the room study (thesis §4 defaults), validated at construction."""

    task: str = "one_goal"
    """"one_goal", "two_goal" or "corridor\""""
    actions: str = "primitive"
    """"primitive" (forward, left, right) or "extended" (+ option "turn right until a goal is seen")"""
    start: str = "fixed"
    """"fixed" (task's fixed start) or "random" (lattice start from the run's env stream)"""
    reward: str = "vision"
    """"vision" (-10/-20 forward, -15 turn) or "flat" (-15 every action) base penalty; "flat_all": the flat
    base and no vision terms ("flat everything", docs/method.md §6.5 "Reconstruction (the flat variant)")"""
    reward_fraction: str = "raw"
    """the reward's cf, docs/method.md §6.4 "Reconstruction (the colour fraction in the reward)": "raw" pixel
    total / fraction unit (the original code) or "state", floored as the state's f ("depends on the color fraction")"""
    reward_visited: str = "before"
    """the goals visited the vision terms read, docs/method.md §6.4 "Reconstruction (goals visited in term 3)":
    "before" the step or "after" it (the original code's updated value)"""
    corridor_blue: str = "no_bonus"
    """the corridor's blue beacon: "no_bonus" (thesis §6.1.6) or "nothing" (original code); other tasks ignore it"""
    n_episodes: int = None
    """episodes per run; None: 300 (one goal) or 500 (two goals, corridor), filled in"""
    epsilon_start: float = 0.6
    """epsilon (probability of the greedy action) in the first episodes"""
    epsilon_step: float = 0.05
    """raise of epsilon at every interval (0 with epsilon_start 0: fully random exploration)"""
    epsilon_every: int = None
    """episodes between raises; None: n_episodes // 10 (at least 1), filled in"""
    alpha: float = 0.3
    """learning rate"""
    gamma: float = 0.9
    """discount"""
    max_steps: int = 5000
    """step limit per episode"""
    seed_key: int | None = None
    """condition number for seeding; None: the condition's position in the grid"""

    def __post_init__(self):
        check_choice("task", self.task, room.TASK_NAMES)
        check_choice("actions", self.actions, ACTION_SETS)
        check_choice("start", self.start, START_MODES)
        self.reward_rules()
        check_choice("corridor_blue", self.corridor_blue, CORRIDOR_BLUE)
        if self.n_episodes is None:
            object.__setattr__(self, "n_episodes", TASK_EPISODES[self.task])
        n = check_int("n_episodes", self.n_episodes, min_value=1)
        if self.epsilon_every is None:
            object.__setattr__(self, "epsilon_every", max(n // 10, 1))
        check_int("epsilon_every", self.epsilon_every, min_value=1)
        check_probability("epsilon_start", self.epsilon_start)
        check_range("epsilon_step", self.epsilon_step, 0.0, 1.0)
        check_probability("alpha", self.alpha)
        check_probability("gamma", self.gamma)
        check_int("max_steps", self.max_steps, min_value=1)
        if self.seed_key is not None:
            check_int("seed_key", self.seed_key, min_value=0)

    def epsilons(self) -> np.ndarray:
        return epsilon_schedule(self.n_episodes, self.epsilon_start, self.epsilon_step, self.epsilon_every)

    def reward_rules(self) -> np.ndarray:  # the reward's options, checked (visrl.room.rules.reward_rules)
        return reward_rules(self.reward, self.reward_fraction, self.reward_visited)

    def columns(self) -> dict:  # of the tidy frame
        names = ("task", "actions", "start", "reward", "n_episodes", "alpha", "gamma", "epsilon_start", "epsilon_every")
        return {k: getattr(self, k) for k in names}


class CountsCache:
    """Camera counts memoised by the exact float pose (results are bit-identical).

    Drones revisit poses a lot (turning on the spot, greedy episodes that repeat the same
    path from the fixed start), and the camera is the expensive part of a step. A pose's
    key is a 64-bit hash of the bit patterns of x, y and the heading; a hit is confirmed by
    comparing the stored pose exactly (a hash collision is just a miss), so the cache can
    never return another pose's counts. ``max_entries`` bounds memory (~80 bytes an entry);
    when full the cache starts again empty.
    """

    _P1 = np.uint64(0x9E3779B97F4A7C15)
    _P2 = np.uint64(0xC2B2AE3D27D4EB4F)

    def __init__(self, camera, max_entries: int = 4_000_000):
        self.camera = camera
        # the camera's trusted path: cached poses come from the room's kinematics
        self._compute = camera.counts_trusted
        self.width, self.height, self.fov_deg = camera.width, camera.height, camera.fov_deg
        self.task = camera.task
        self.max_entries = check_int("max_entries", max_entries, min_value=1)
        self.hits = 0
        self.misses = 0
        self._clear()

    def _clear(self):
        self._index: dict[int, int] = {}
        self._cap = 1024
        self._pose = np.empty((self._cap, 3), dtype=np.float64)
        self._counts = np.empty((self._cap, 3, 2), dtype=np.int64)
        self._n = 0

    def counts(self, x, y, h) -> np.ndarray:
        x = np.ascontiguousarray(x, dtype=np.float64)
        y = np.ascontiguousarray(y, dtype=np.float64)
        h = np.ascontiguousarray(h, dtype=np.int64)
        with np.errstate(over="ignore"):  # the hash wraps around
            keys = ((x.view(np.uint64) * self._P1) ^ (y.view(np.uint64) * self._P2) ^ h.astype(np.uint64)).tolist()
        get = self._index.get
        idx = np.fromiter((get(k, -1) for k in keys), dtype=np.int64, count=len(keys))
        found = idx >= 0
        j = np.where(found, idx, 0)
        p = self._pose[j]
        found &= (p[:, 0] == x) & (p[:, 1] == y) & (p[:, 2] == h)
        out = self._counts[j]
        miss = np.flatnonzero(~found)
        if miss.size:
            c = np.asarray(self._compute(x[miss], y[miss], h[miss]), dtype=np.int64)
            out[miss] = c
            if self._n + miss.size > self.max_entries:
                self._clear()
            while self._n + miss.size > self._cap:
                self._cap *= 2
                self._pose = np.resize(self._pose, (self._cap, 3))
                self._counts = np.resize(self._counts, (self._cap, 3, 2))
            sl = slice(self._n, self._n + miss.size)
            self._pose[sl, 0], self._pose[sl, 1], self._pose[sl, 2] = x[miss], y[miss], h[miss]
            self._counts[sl] = c
            for t, i in enumerate(miss.tolist()):
                self._index[keys[i]] = self._n + t
            self._n += miss.size
        self.hits += len(keys) - miss.size
        self.misses += miss.size
        return out


_SHARED_CACHES: dict[tuple, CountsCache] = {}


def shared_counts_cache(task: str, camera: str, width: int, height: int, fov_deg: float) -> CountsCache:
    """The process-wide :class:`CountsCache` of one (task, camera, resolution, field of view):
    successive :func:`train` calls in one notebook revisit the same poses."""
    key = (task, camera, int(width), int(height), float(fov_deg))
    if key not in _SHARED_CACHES:
        cam = make_room_camera(room.get_task(task), camera, width, height, fov_deg)
        _SHARED_CACHES[key] = CountsCache(cam, max_entries=2_000_000)
    return _SHARED_CACHES[key]


def clear_counts_caches() -> None:
    for c in _SHARED_CACHES.values():
        close = getattr(c.camera, "close", None)
        if close is not None:
            close()
    _SHARED_CACHES.clear()


@dataclass
class RoomTrainResult:
    frame: pd.DataFrame
    """tidy per-episode metrics of every run of every condition"""
    conditions: list
    """the resolved conditions, in order"""
    q: dict = field(default_factory=dict)
    """condition index -> final Q-tables (n_runs, 1080, n_actions) when return_q"""
    snapshots: dict = field(default_factory=dict)
    """condition index -> {episodes completed: Q-tables (n_runs, 1080, n_actions)}"""
    trajectories: pd.DataFrame | None = None
    """recorded steps (:data:`visrl.room.loop.TRAJECTORY_COLUMNS`)"""
    agent_steps: int = 0
    seconds: float = 0.0
    """wall time of the training loop"""
    camera_calls: int = 0
    """poses the camera actually computed (cache misses)"""


def check_room_conditions(conditions) -> list[RoomCondition]:
    if isinstance(conditions, RoomCondition):
        conditions = [conditions]
    conditions = list(conditions)
    if not conditions or not all(isinstance(c, RoomCondition) for c in conditions):
        raise ValueError(f"conditions must be a non-empty list of RoomCondition; got {conditions!r}")
    return conditions


def train(
    conditions: Sequence[RoomCondition] | RoomCondition,
    n_runs: int,
    seed: int = 0,
    *,
    camera: str = "raycast",
    width: int = 800,
    height: int = 600,
    fov_deg: float = 90.0,
    return_q: bool = False,
    snapshot_episodes: Sequence[int] = (),
    record_runs: Sequence[int] = (),
    record_episodes: Sequence[int] = (),
    counts_cache: bool = True,
    camera_factory=None,
    run_ids: Sequence[int] | None = None,
    thresholds: Thresholds | None = None,
    ties: str = "lowest",
    motion="drift",
    threads: int | None = None,
) -> RoomTrainResult:
    """Train ``n_runs`` independent seeded runs of every condition. Conditions of the same task (and
    ``corridor_blue``) share one camera (and one :class:`CountsCache` unless ``counts_cache=False``). ``camera_factory(task, width, height,
    fov_deg)`` replaces the camera of kind ``camera`` (e.g. a noisy camera; never memoised: it
    need not give the same counts twice for one pose). ``snapshot_episodes``: Q-tables after
    that many completed episodes (0 = the initial zeros); ``record_runs`` x ``record_episodes``:
    steps recorded in ``result.trajectories``. ``run_ids``: train only these runs of the
    ``n_runs``, each with its own streams, so a sweep can be cut into chunks (the ``run`` column
    holds the ids). ``thresholds``: the encoder's at 800 x 600 (None: the simulation's).
    ``ties``: greedy tie-breaking (:func:`visrl.learning.learner.select_one`). ``motion``: the
    room's :class:`visrl.room.rules.RoomMotion` or its kind ("drift", default; "exact"). ``threads``: the
    compiled loop's runs split over this many threads (None: ``$NUMBA_NUM_THREADS``, default the usable cores);
    the same numbers for any count.
    """
    conditions = check_room_conditions(conditions)
    check_int("n_runs", n_runs, min_value=1)
    check_int("seed", seed, min_value=0)
    check_int("width", width, min_value=3)
    check_int("height", height, min_value=1)
    check_range("fov_deg", fov_deg, 0.0, 180.0, lo_open=True, hi_open=True)
    check_choice("camera", camera, KINDS)
    check_bool("return_q", return_q)
    check_bool("counts_cache", counts_cache)
    check_thresholds(thresholds)
    check_choice("ties", ties, TIE_RULES)
    motion = room_motion(motion)
    if camera_factory is not None and not callable(camera_factory):
        raise ValueError(
            f"camera_factory must be None or a callable (task, width, height, fov_deg) -> camera; got {camera_factory!r}"
        )
    keys = [i if c.seed_key is None else c.seed_key for i, c in enumerate(conditions)]
    ids = np.array(
        [
            check_int("run_ids", r, min_value=0, max_value=n_runs - 1)
            for r in (range(n_runs) if run_ids is None else run_ids)
        ],
        dtype=np.int64,
    )
    if ids.size == 0 or np.unique(ids).size != ids.size:
        raise ValueError(f"run_ids must list distinct runs in [0, {n_runs - 1}]; got {run_ids!r}")
    for e in snapshot_episodes:
        check_int("snapshot_episodes", e, min_value=0, max_value=max(c.n_episodes for c in conditions))
    for r in record_runs:
        check_int("record_runs", r, min_value=0, max_value=n_runs - 1)
    for e in record_episodes:
        check_int("record_episodes", e, min_value=0)

    chunks = [c for c in np.array_split(ids, _threads(threads, ids.size, camera, camera_factory)) if c.size]
    t0 = time.perf_counter()
    job = functools.partial(
        _train_chunk, conditions, keys, n_runs, seed, camera=camera, width=width, height=height, fov_deg=fov_deg,
        return_q=return_q, snapshot_episodes=snapshot_episodes, record_runs=record_runs,
        record_episodes=record_episodes, counts_cache=counts_cache, camera_factory=camera_factory,
        thresholds=thresholds, ties=ties, motion=motion,
    )  # fmt: skip
    if len(chunks) == 1:
        result = job(chunks[0])
        result.seconds = time.perf_counter() - t0
        return result
    # the compiled loop releases the GIL; every run draws from its own streams, so any split is exact
    with ThreadPoolExecutor(len(chunks), thread_name_prefix="visrl-train") as pool:
        parts = list(pool.map(job, chunks))
    return merge_runs(parts, time.perf_counter() - t0)


def _threads(threads, n_runs: int, camera: str, camera_factory) -> int:
    """Threads of one training: the compiled loop's (the ray caster without ``camera_factory``) only, as many as
    ``threads`` (None: numba's thread count, ``$NUMBA_NUM_THREADS`` or the usable cores) and runs allow."""
    if threads is None:
        threads = numba.config.NUMBA_NUM_THREADS
    check_int("threads", threads, min_value=1)
    return min(threads, n_runs) if camera == "raycast" and camera_factory is None else 1


def _train_chunk(
    conditions, keys, n_runs, seed, ids, *, camera, width, height, fov_deg, return_q, snapshot_episodes,
    record_runs, record_episodes, counts_cache, camera_factory, thresholds, ties, motion,
) -> RoomTrainResult:  # fmt: skip
    """:func:`train` of the runs ``ids`` (checked), the frame's ``run`` column holding the ids."""
    result = RoomTrainResult(frame=pd.DataFrame(), conditions=conditions)
    frames, trajs = [], []
    for task_name, blue in dict.fromkeys((c.task, c.corridor_blue) for c in conditions):
        idx = [i for i, c in enumerate(conditions) if (c.task, c.corridor_blue) == (task_name, blue)]
        conds, group_keys = [conditions[i] for i in idx], [keys[i] for i in idx]
        task = room.get_task(task_name)
        if camera_factory is not None:
            cam = camera_factory(task, width, height, fov_deg)
        elif counts_cache and camera != "raycast":  # the compiled loop casts rays faster than the memo
            cam = shared_counts_cache(task_name, camera, width, height, fov_deg)
        else:
            cam = make_room_camera(task, camera, width, height, fov_deg)
        misses0 = cam.misses if isinstance(cam, CountsCache) else None
        out = run_episodes(
            RoomModel(task, cam, extended=False, corridor_blue=blue, thresholds=thresholds, motion=motion),
            conds,
            group_keys,
            ids.size,
            seed,
            streams=run_streams(seed, n_runs, group_keys, run_ids=ids),
            condition_ids=idx,
            snapshot_episodes=snapshot_episodes,
            record_runs=[j for j, r in enumerate(ids) if r in record_runs],
            record_episodes=record_episodes,
            ties=ties,
        )
        for ci, c in enumerate(conds):
            slots, n_act = np.arange(ci * ids.size, (ci + 1) * ids.size), N_ACTIONS[c.actions]
            frames.append(out.log.subset(slots, c.n_episodes).to_frame(condition=idx[ci], **c.columns()))
            if return_q:
                result.q[idx[ci]] = out.q[slots, :, :n_act].copy()
            if out.snapshots:  # keyed by the sorted distinct snapshot_episodes
                result.snapshots[idx[ci]] = {
                    e: out.snapshots[e][slots, :, :n_act].copy() for e in out.snapshots if e <= c.n_episodes
                }
        if out.trajectories:
            trajs.append(pd.DataFrame(out.trajectories, columns=list(TRAJECTORY_COLUMNS)))
        result.agent_steps += out.agent_steps
        result.camera_calls += out.agent_steps if misses0 is None else cam.misses - misses0
    result.frame = pd.concat(frames, ignore_index=True)
    result.frame["run"] = ids[result.frame["run"].to_numpy()]  # local slot -> run id
    if trajs:
        t = pd.concat(trajs, ignore_index=True)
        t["run"] = ids[t["run"].to_numpy()]
        result.trajectories = _in_run_order(t, ["condition", "run", "episode", "step"], ids)
    return result


def _in_run_order(df: pd.DataFrame, by: list[str], run_order) -> pd.DataFrame:
    """``df`` sorted by the columns ``by`` (stable), its runs ranked as in ``run_order``."""
    rank = pd.Series(np.arange(len(run_order)), index=run_order)
    keys = [rank[df["run"]].to_numpy() if k == "run" else df[k].to_numpy() for k in reversed(by)]
    return df.iloc[np.lexsort(keys)].reset_index(drop=True)


def merge_runs(parts: list[RoomTrainResult], seconds: float) -> RoomTrainResult:
    """One result of the trainings of every condition on successive chunks of runs, as one call gives it: the
    conditions in the first chunk's order (train orders them by task group), then runs, episodes. ``seconds``:
    the wall time of them all (the chunks may have run side by side)."""
    first = parts[0]
    res = RoomTrainResult(frame=first.frame, conditions=first.conditions, seconds=seconds)
    res.agent_steps = sum(p.agent_steps for p in parts)
    res.camera_calls = sum(p.camera_calls for p in parts)
    res.q = {i: np.concatenate([p.q[i] for p in parts]) for i in first.q}
    res.snapshots = {
        i: {e: np.concatenate([p.snapshots[i][e] for p in parts]) for e in snaps}
        for i, snaps in first.snapshots.items()
    }
    frame = pd.concat([p.frame for p in parts], ignore_index=True)
    runs = pd.unique(frame["run"])
    cond_rank = {c: k for k, c in enumerate(first.frame["condition"].unique())}
    frame["_c"] = frame["condition"].map(cond_rank)
    res.frame = _in_run_order(frame, ["_c", "run", "episode"], runs).drop(columns="_c")
    trajs = [p.trajectories for p in parts if p.trajectories is not None]
    if trajs:
        res.trajectories = _in_run_order(
            pd.concat(trajs, ignore_index=True), ["condition", "run", "episode", "step"], runs
        )
    return res
