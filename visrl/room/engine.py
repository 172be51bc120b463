"""Batched training in the room: many independent runs and several conditions at once.

:class:`RoomCondition` is one training condition (defaults of docs/method.md §6), :func:`train`
trains ``n_runs`` seeded runs of each through the one room episode loop
(:func:`visrl.room.loop.run_episodes`; identical to stepping :class:`visrl.room.env.RoomEnv`,
a test checks it) and returns a :class:`RoomTrainResult` (tidy per-episode frame, Q-tables,
snapshots, recorded trajectories). :func:`bench` gives the ``room.*`` keys of ``python -m visrl.bench``.

Speed: the plain model on the ray caster runs whole trainings in compiled code; a camera
stepped from Python (pybullet) goes through one batched call per step, and the counts of an
exact pose already seen are reused (:class:`CountsCache`, shared by the ``train`` calls of the
process; exact, a test compares it with the camera).
"""

from __future__ import annotations

import os
import resource
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from visrl.core.validation import check_bool, check_choice, check_int, check_probability, check_range
from visrl.learning.learner import TIE_RULES
from visrl.learning.schedule import TASK_EPISODES, epsilon_schedule
from visrl.room.env import RoomEnv
from visrl.room.loop import TRAJECTORY_COLUMNS, run_episodes, run_streams
from visrl.room.model import RoomModel, check_thresholds, make_room_camera
from visrl.room.rules import ACTION_SETS, N_ACTIONS, REWARDS, START_MODES
from visrl.scene import tasks as room
from visrl.vision.cameras.factory import KINDS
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
    """"vision" (-10/-20 forward, -15 turn) or "flat" (-15 every action) base penalty"""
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
        """Validate every field once, here, and fill the defaults (``n_episodes``, ``epsilon_every``)."""
        check_choice("task", self.task, room.TASK_NAMES)
        check_choice("actions", self.actions, ACTION_SETS)
        check_choice("start", self.start, START_MODES)
        check_choice("reward", self.reward, REWARDS)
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

    def resolved(self) -> RoomCondition:
        """The condition itself (validated and filled at construction; kept for callers of the old API)."""
        return self

    def epsilons(self) -> np.ndarray:
        """Epsilon of every episode (:func:`visrl.learning.schedule.epsilon_schedule`)."""
        return epsilon_schedule(self.n_episodes, self.epsilon_start, self.epsilon_step, self.epsilon_every)

    def columns(self) -> dict:
        """Condition columns of the tidy frame."""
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

    def _keys(self, x, y, h) -> list:
        xb = x.view(np.uint64)
        yb = y.view(np.uint64)
        with np.errstate(over="ignore"):
            k = (xb * self._P1) ^ (yb * self._P2) ^ h.astype(np.uint64)
        return k.tolist()

    def counts(self, x, y, h) -> np.ndarray:
        x = np.ascontiguousarray(x, dtype=np.float64)
        y = np.ascontiguousarray(y, dtype=np.float64)
        h = np.ascontiguousarray(h, dtype=np.int64)
        keys = self._keys(x, y, h)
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
    """The process-wide :class:`CountsCache` of one (task, camera, resolution, field of view).

    Successive :func:`train` calls in one notebook (the table, the episodes-needed study,
    sensitivity sweeps) revisit the same poses, so they share the memo. Exact: keys are the
    exact poses, and both cameras are deterministic. :func:`clear_counts_caches` frees the memory.
    """
    key = (task, camera, int(width), int(height), float(fov_deg))
    if key not in _SHARED_CACHES:
        cam = make_room_camera(room.get_task(task), camera, width, height, fov_deg)
        _SHARED_CACHES[key] = CountsCache(cam, max_entries=2_000_000)
    return _SHARED_CACHES[key]


def clear_counts_caches() -> None:
    """Drop every shared counts memo (closing pybullet clients)."""
    for c in _SHARED_CACHES.values():
        close = getattr(c.camera, "close", None)
        if close is not None:
            close()
    _SHARED_CACHES.clear()


@dataclass
class RoomTrainResult:
    """What :func:`train` returns."""

    frame: pd.DataFrame
    """tidy per-episode metrics of every run of every condition"""
    conditions: list
    """the resolved conditions, in order"""
    q: dict = field(default_factory=dict)
    """condition index -> final Q-tables (n_runs, 1080, n_actions) when return_q"""
    snapshots: dict = field(default_factory=dict)
    """condition index -> {episodes completed: Q-tables (n_runs, 1080, n_actions)}"""
    trajectories: pd.DataFrame | None = None
    """recorded steps (see module docstring)"""
    agent_steps: int = 0
    """agent steps simulated"""
    seconds: float = 0.0
    """wall time of the training loop"""
    camera_calls: int = 0
    """poses the camera actually computed (cache misses)"""


def check_room_conditions(conditions) -> list[RoomCondition]:
    """``conditions`` (one :class:`RoomCondition` or several) as a non-empty list of them, else ValueError."""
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
) -> RoomTrainResult:
    """Train ``n_runs`` independent seeded runs of every condition (see module docstring).

    Conditions of the same task share one camera (and one :class:`CountsCache` unless
    ``counts_cache=False``) and are stepped together. ``camera_factory(task, width, height,
    fov_deg)`` replaces the camera of kind ``camera`` with one of the caller's (e.g. a
    noisy camera); its counts are never memoised, since such a camera need not give the same
    counts twice for one pose. ``snapshot_episodes``: copies of the Q-tables after that many
    completed episodes (0 = the initial zeros). ``record_runs`` x ``record_episodes``: steps
    recorded in ``result.trajectories``. ``run_ids``: train only these runs of the ``n_runs``
    (default all), each with its own streams ``run_seed_sequences(seed, n_runs, key)[i]``, so a
    sweep can be cut into chunks; the frame's ``run`` column holds the ids, ``q`` and snapshots
    have one row per listed run. ``thresholds``: the encoder's
    :class:`visrl.vision.encoder.Thresholds` at 800 x 600, scaled with ``width`` x ``height``
    (None: the simulation's). ``ties``: greedy tie-breaking, "lowest" index (the thesis' code,
    default) or "random" (the k-th of the tied maxima, drawn with the decision's own greedy
    uniform; :func:`visrl.learning.learner.select_one`).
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

    result = RoomTrainResult(frame=pd.DataFrame(), conditions=conditions)
    frames, trajs = [], []
    snap_set = sorted({int(e) for e in snapshot_episodes})
    t0 = time.perf_counter()
    for task_name in dict.fromkeys(c.task for c in conditions):
        idx = [i for i, c in enumerate(conditions) if c.task == task_name]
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
            RoomModel(task, cam, extended=False, thresholds=thresholds),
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
            if snap_set:
                result.snapshots[idx[ci]] = {
                    e: out.snapshots[e][slots, :, :n_act].copy() for e in snap_set if e <= c.n_episodes
                }
        if out.trajectories:
            trajs.append(pd.DataFrame(out.trajectories, columns=list(TRAJECTORY_COLUMNS)))
        result.agent_steps += out.agent_steps
        result.camera_calls += out.agent_steps if misses0 is None else cam.misses - misses0
    result.seconds = time.perf_counter() - t0
    result.frame = pd.concat(frames, ignore_index=True)
    if trajs:
        result.trajectories = pd.concat(trajs, ignore_index=True)
    if run_ids is not None:  # local slot -> run id
        result.frame["run"] = ids[result.frame["run"].to_numpy()]
        if result.trajectories is not None:
            result.trajectories["run"] = ids[result.trajectories["run"].to_numpy()]
    return result


#: agent steps of the notebook-02 table (two tasks x four conditions x 50 runs); thesis §2
TABLE_AGENT_STEPS = 13_000_000


def _bench_condition(n_episodes: int) -> RoomCondition:
    """The bench workload: two goals, random starts, extended actions, the first
    ``n_episodes`` of the 500-episode schedule (epsilon 0.6: the same as the table's start)."""
    return RoomCondition(task="two_goal", actions="extended", start="random", n_episodes=n_episodes, epsilon_every=50)


def _bench_grid() -> list[RoomCondition]:
    """Table 1's workload: both tasks x fixed/random starts x primitive/extended actions."""
    return [
        RoomCondition(task=t, start=s, actions=a)
        for t in ("one_goal", "two_goal")
        for s in ("fixed", "random")
        for a in ("primitive", "extended")
    ]


def _train_job(args) -> tuple[int, float]:
    """(agent steps, CPU seconds) of one ``train`` call: a job of the two-core bench."""
    cond, n_runs, seed = args
    cpu0 = time.process_time()
    steps = train(cond, n_runs, seed).agent_steps
    return steps, time.process_time() - cpu0


def _warm_worker() -> None:
    """Pool-worker initializer: load the compiled loop (numba's disk cache) before any timed job."""
    train(_bench_condition(1), 1, 0)


#: runs of Table 1's grid per two-core bench job (full: ~4.9M agent steps, ~5 CPU s; quick ~1M)
TWO_CORE_RUNS = {True: 5, False: 30}


def _reference_steps_per_s(cond: RoomCondition, n_runs: int) -> float:
    """:class:`visrl.room.env.RoomEnv` stepped one action at a time with a dict Q-table
    (epsilon-greedy over the available actions, Q-learning with the state-mask max): the
    straightforward implementation the compiled loop is compared with."""
    c = cond
    eps = c.epsilons()
    steps = 0
    t0 = time.perf_counter()
    for run in range(n_runs):
        env = RoomEnv(c.task, c.actions, c.start, max_steps=c.max_steps)
        rng = np.random.default_rng(run)
        q: dict[int, np.ndarray] = {}
        env.reset(seed=run)
        for e in range(c.n_episodes):
            _, info = env.reset()
            done = False
            while not done:
                s, m = info["state_index"], info["action_mask"].astype(bool)
                if info["option_active"]:
                    a = 3
                elif s in q and rng.random() < eps[e]:
                    a = int(np.argmax(np.where(m, q[s][: m.size], -np.inf)))
                else:
                    a = int(rng.choice(np.flatnonzero(m)))
                _, r, term, trunc, info = env.step(a)
                s2 = info["state_index"]
                row = q.setdefault(s, np.zeros(4))
                nxt = q.get(s2, np.zeros(4))[: env.n_actions]
                boot = 0.0 if term else float(np.max(np.where(env.state_mask, nxt, -np.inf)))
                row[a] += c.alpha * (r + c.gamma * boot - row[a])
                steps += 1
                done = term or trunc
        env.close()
    return steps / (time.perf_counter() - t0)


def two_core_speedup(quick: bool) -> dict[str, float]:
    """The ``room.two_core_*`` keys of :func:`bench` (see there): two jobs of Table 1's grid
    one after the other in this process, then in a 2-process pool.

    On a machine busy with other sessions the wall ratio stays near 1 whatever the code does:
    Linux's autogroup scheduler (``/proc/sys/kernel/sched_autogroup_enabled``) shares the CPU
    fairly between sessions, not processes, so the pool's two workers (in this session) get
    together about the share one process gets. The CPU seconds show it (pool CPU / wall about
    that of the serial run); ``room.two_core_speedup_idle_estimate`` is the ratio two idle
    cores give."""
    out: dict[str, float] = {}
    # two jobs of several CPU seconds each, one after the other here and then in a 2-process
    # pool (each worker loads the kernel in its initializer, before the clock starts)
    jobs = [(_bench_grid(), TWO_CORE_RUNS[bool(quick)], seed) for seed in (0, 1)]
    with ProcessPoolExecutor(max_workers=2, initializer=_warm_worker) as pool:
        warm = [pool.submit(time.sleep, 0.2) for _ in range(4)]  # both workers started and initialised
        for f in warm:
            f.result()
        t1, cpu1 = time.perf_counter(), time.process_time()
        serial_steps = [_train_job(job)[0] for job in jobs]
        serial, serial_cpu = time.perf_counter() - t1, time.process_time() - cpu1
        t1 = time.perf_counter()
        par = list(pool.map(_train_job, jobs))
        parallel = time.perf_counter() - t1
    if [p[0] for p in par] != serial_steps:  # pragma: no cover - a determinism bug
        raise RuntimeError("two-core bench: the pool's jobs took other agent steps than the same jobs in-process")
    out["room.two_core_speedup"] = serial / parallel
    out["room.two_core_serial_seconds"] = serial
    out["room.two_core_parallel_seconds"] = parallel
    out["room.two_core_serial_cpu_seconds"] = serial_cpu
    out["room.two_core_parallel_cpu_seconds"] = float(sum(p[1] for p in par))
    out["room.two_core_agent_steps"] = float(sum(serial_steps))
    # what two idle cores would give: the serial CPU over the busier worker's CPU
    out["room.two_core_speedup_idle_estimate"] = serial_cpu / max(max(p[1] for p in par), 1e-9)
    out["room.two_core_load_average_1min"] = os.getloadavg()[0]
    return out


def bench(quick: bool) -> dict[str, float]:
    """Room training throughput for ``python -m visrl.bench`` (keys ``room.*``).

    ``room.agent_steps_per_s`` (and per CPU second of this process: the machines are shared):
    two goals, random starts, extended actions, 50 runs, ray-cast camera at 800 x 600, the
    first 5 (quick) or 30 episodes; ``room.compile_seconds``: the first tiny training (compiles
    the loop or loads it from numba's disk cache), kept out of every rate;
    ``room.reference_steps_per_s``: the same condition stepped through
    :class:`visrl.room.env.RoomEnv` with a dict Q-table, and ``room.ratio`` = compiled /
    reference; the ``room.two_core_*`` keys of :func:`two_core_speedup`;
    ``room.table_*_estimate``: the 02 table's ~13M agent steps at those rates. Full mode also
    trains the whole table (8 conditions x 50 runs) and reports its ``room.table_*`` seconds,
    agent steps, ``room.table_agent_steps_per_s`` and peak resident memory.
    """
    t0 = time.perf_counter()
    train(_bench_condition(1), 1, 0)  # compile or load the loop kernel
    out = {"room.compile_seconds": time.perf_counter() - t0}
    n_ep = 5 if quick else 30
    cond = _bench_condition(n_ep)
    clear_counts_caches()  # a cold memo, as in a fresh process
    cpu0 = time.process_time()
    res = train(cond, 50, 0)
    cpu = time.process_time() - cpu0
    out.update(
        {
            "room.agent_steps_per_s": res.agent_steps / res.seconds,
            # CPU seconds of this process: what the rate would be on an idle core (the machines are shared)
            "room.agent_steps_per_cpu_s": res.agent_steps / cpu,
            "room.bench_agent_steps": float(res.agent_steps),
        }
    )
    out["room.reference_steps_per_s"] = _reference_steps_per_s(_bench_condition(2 if quick else 5), 1 if quick else 2)
    out["room.ratio"] = out["room.agent_steps_per_s"] / out["room.reference_steps_per_s"]
    out.update(two_core_speedup(quick))
    out["room.table_seconds_estimate"] = TABLE_AGENT_STEPS / out["room.agent_steps_per_s"]
    out["room.table_cpu_seconds_estimate"] = TABLE_AGENT_STEPS / out["room.agent_steps_per_cpu_s"]
    if not quick:
        clear_counts_caches()
        t0, cpu0 = time.perf_counter(), time.process_time()
        table = train(_bench_grid(), 50, 0)
        out["room.table_seconds_measured"] = time.perf_counter() - t0
        out["room.table_cpu_seconds_measured"] = time.process_time() - cpu0
        out["room.table_agent_steps"] = float(table.agent_steps)
        out["room.table_agent_steps_per_s"] = table.agent_steps / out["room.table_seconds_measured"]
        out["room.table_peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return out
