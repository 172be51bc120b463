"""Batched training in the room: many independent runs and several conditions at once.

API (what other modules and the notebooks call)
-----------------------------------------------
``RoomCondition(task, actions, start, reward, n_episodes, epsilon_start, epsilon_step,
epsilon_every, alpha, gamma, max_steps, seed_key)``
    One training condition (a ``@dataclass``; every field has the SPEC default).
``train(conditions, n_runs, seed=0, *, camera="raycast", width=800, height=600,
fov_deg=90.0, return_q=False, snapshot_episodes=(), record_runs=(), record_episodes=(),
counts_cache=True) -> RoomTrainResult``
    Trains ``n_runs`` seeded runs of every condition and returns
    ``result.frame`` (tidy per-episode DataFrame: run, episode, steps, sum_abs_dq, return,
    n_states, success + condition columns ``condition, task, actions, start, reward,
    n_episodes, alpha, gamma, epsilon_start, epsilon_every``), ``result.q[i]`` (final Q-tables of condition i, shape
    (n_runs, 1080, n_actions), with ``return_q``), ``result.snapshots[i][e]`` (Q-tables after
    e completed episodes), ``result.trajectories`` (DataFrame of recorded steps: condition,
    run, episode, step, x, y, heading, action, reward, state, goals_visited; step 0 is the
    start pose with action -1).
``epsilon_schedule(task_or_n_episodes, start=0.6, step=0.05, every=None) -> array``
    Epsilon (probability of the greedy action) for every episode.
``bench(quick) -> dict``: ``room.*`` throughput numbers for ``python -m visrl.bench``.
``shared_counts_cache(...)`` / ``clear_counts_caches()``: the process-wide camera memo.

Semantics (identical to stepping :class:`visrl.room.env.RoomEnv`; a test checks it):

- seeds: run i of a condition with seed key k uses ``run_seed_sequences(seed, n_runs, k)[i]``
  split into (agent stream, env stream); the agent stream drives the learner (two uniforms
  per decision), the env stream draws the random starts, one start per episode in order;
- a decision is taken with the learner's epsilon-greedy ``select`` over the available
  actions (``unseen="random"``: a state never updated gets a uniform random action);
  while the option runs, action 3 is repeated without consulting the Q-table and without
  drawing random numbers;
- every step (option steps included) updates Q(s, a) with target r + gamma * max over the
  actions available in s' as a state (the option only where every column is 0); no
  bootstrap on the terminal step; the step limit truncates (bootstraps);
- primitive conditions share the 4-action learner with action 3 masked out everywhere,
  which is the same arithmetic as a 3-action learner (random index among 3 available).

Speed: the expensive part is the camera. All drones of one task go through one batched
camera call per step; the counts of an exact pose already seen are reused
(:class:`CountsCache`: keys are the exact float pose, shared by all ``train`` calls of the
process), and the ray caster casts only the columns a marker can project to (see
:mod:`visrl.vision.cameras.raycast`), through its unchecked path (the poses come from the
kinematics). Both are exact: tests compare them with the camera itself. The rest of a step
is a fixed number of numpy calls on arrays of the batch's size, so per-call overhead, not
arithmetic, sets the speed: :class:`visrl.room.env.RoomModel` keeps that number small.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field

import numpy as np
import pandas as pd

from visrl.learning.learner import BatchedQLearner, EpisodeLog
from visrl.room.env import (
    ACTION_SETS,
    N_ACTIONS,
    N_STATES,
    OPTION,
    REWARDS,
    START_MODES,
    TASKS,
    RoomModel,
    make_room_camera,
    start_pose,
)
from visrl.core.seeding import make_rng, run_seed_sequences, split_run_seed
from visrl.core.validation import check_bool, check_choice, check_int, check_probability, check_range

#: SPEC section 4: episodes per task (flight: 100)
TASK_EPISODES = {"one_goal": 300, "two_goal": 500, "corridor": 500, "flight": 100}


def epsilon_schedule(task_or_n_episodes, start: float = 0.6, step: float = 0.05, every: int | None = None) -> np.ndarray:
    """Epsilon (probability of the greedy action) of every episode: ``start + step * (e // every)``, capped at 1.

    ``task_or_n_episodes`` is a task name (``"one_goal"`` 300 episodes, ``"two_goal"`` /
    ``"corridor"`` 500, ``"flight"`` 100) or a number of episodes. ``every`` defaults to a
    tenth of the episodes (SPEC: 30 for one goal, 50 for two goals, 10 for flights; the
    episodes-needed study's 3, 5, 10, 20, 30), so the last fifth is fully greedy.
    """
    if isinstance(task_or_n_episodes, str):
        check_choice("task_or_n_episodes", task_or_n_episodes, tuple(TASK_EPISODES))
        n = TASK_EPISODES[task_or_n_episodes]
    else:
        n = check_int("task_or_n_episodes", task_or_n_episodes, min_value=1)
    check_probability("start", start)
    check_range("step", step, 0.0, 1.0)
    if every is None:
        every = max(n // 10, 1)
    check_int("every", every, min_value=1)
    eps = start + step * (np.arange(n) // every)
    # rounding: 0.6 + 8 * 0.05 is 1.0000000000000002 in floats; the schedule means 1.0
    return np.minimum(np.round(eps, 12), 1.0)


@dataclass(frozen=True)
class RoomCondition:
    """One training condition of the room study (SPEC section 4 defaults)."""

    task: str = "one_goal"
    """"one_goal", "two_goal" or "corridor\""""
    actions: str = "primitive"
    """"primitive" (forward, left, right) or "extended" (+ option "turn right until a goal is seen")"""
    start: str = "fixed"
    """"fixed" (task's fixed start) or "random" (lattice start from the run's env stream)"""
    reward: str = "vision"
    """"vision" (-10/-20 forward, -15 turn) or "flat" (-15 every action) base penalty"""
    n_episodes: int | None = None
    """episodes per run; None: 300 (one goal) or 500 (two goals, corridor)"""
    epsilon_start: float = 0.6
    """epsilon (probability of the greedy action) in the first episodes"""
    epsilon_step: float = 0.05
    """raise of epsilon at every interval (0 with epsilon_start 0: fully random exploration)"""
    epsilon_every: int | None = None
    """episodes between raises; None: n_episodes // 10"""
    alpha: float = 0.3
    """learning rate"""
    gamma: float = 0.9
    """discount"""
    max_steps: int = 5000
    """step limit per episode"""
    seed_key: int | None = None
    """condition number for seeding; None: the condition's position in the grid"""

    def resolved(self) -> RoomCondition:
        """Validated copy with the defaults filled in."""
        check_choice("task", self.task, TASKS)
        check_choice("actions", self.actions, ACTION_SETS)
        check_choice("start", self.start, START_MODES)
        check_choice("reward", self.reward, REWARDS)
        n = TASK_EPISODES[self.task] if self.n_episodes is None else check_int("n_episodes", self.n_episodes, min_value=1)
        every = max(n // 10, 1) if self.epsilon_every is None else check_int("epsilon_every", self.epsilon_every, min_value=1)
        check_probability("epsilon_start", self.epsilon_start)
        check_range("epsilon_step", self.epsilon_step, 0.0, 1.0)
        check_probability("alpha", self.alpha)
        check_probability("gamma", self.gamma)
        check_int("max_steps", self.max_steps, min_value=1)
        if self.seed_key is not None:
            check_int("seed_key", self.seed_key, min_value=0)
        return RoomCondition(**{**asdict(self), "n_episodes": n, "epsilon_every": every})

    def epsilons(self) -> np.ndarray:
        c = self.resolved()
        return epsilon_schedule(c.n_episodes, c.epsilon_start, c.epsilon_step, c.epsilon_every)

    def columns(self) -> dict:
        """Condition columns of the tidy frame."""
        c = self.resolved()
        return {
            "task": c.task,
            "actions": c.actions,
            "start": c.start,
            "reward": c.reward,
            "n_episodes": c.n_episodes,
            "alpha": c.alpha,
            "gamma": c.gamma,
            "epsilon_start": c.epsilon_start,
            "epsilon_every": c.epsilon_every,
        }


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
        # the ray caster's unchecked path: cached poses come from the room's kinematics
        self._compute = getattr(camera, "_counts_unchecked", camera.counts)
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
    from visrl.room import tasks as room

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


def _group_key(c: RoomCondition) -> str:
    return c.task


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
) -> RoomTrainResult:
    """Train ``n_runs`` independent seeded runs of every condition (see module docstring).

    Conditions of the same task share one camera (and one :class:`CountsCache` unless
    ``counts_cache=False``) and are stepped together. ``camera_factory(task, width, height,
    fov_deg)`` replaces the camera of kind ``camera`` with one of the caller's (e.g. a
    noisy camera, :mod:`visrl.vision.noisy_camera`); its counts are never memoised, since such a
    camera need not give the same counts twice for one pose. ``snapshot_episodes``: copies of the
    Q-tables after that many completed episodes (0 = the initial zeros).
    ``record_runs`` x ``record_episodes``: steps recorded in ``result.trajectories``.
    Learning is Q-learning (the learner's SARSA mode is not used by the room studies).
    ``run_ids``: train only these runs of the ``n_runs`` (default all), each with its own stream
    ``run_seed_sequences(seed, n_runs, key)[i]``, so a sweep can be cut into chunks; the
    frame's ``run`` column holds the ids, ``q`` and snapshots have one row per listed run.
    """
    if isinstance(conditions, RoomCondition):
        conditions = [conditions]
    conditions = list(conditions)
    if not conditions or not all(isinstance(c, RoomCondition) for c in conditions):
        raise ValueError(f"conditions must be a non-empty list of RoomCondition; got {conditions!r}")
    check_int("n_runs", n_runs, min_value=1)
    check_int("seed", seed, min_value=0)
    check_int("width", width, min_value=3)
    check_int("height", height, min_value=1)
    check_range("fov_deg", fov_deg, 0.0, 180.0, lo_open=True, hi_open=True)
    from visrl.room.env import CAMERAS

    check_choice("camera", camera, CAMERAS)
    check_bool("return_q", return_q)
    check_bool("counts_cache", counts_cache)
    if camera_factory is not None and not callable(camera_factory):
        raise ValueError(f"camera_factory must be None or a callable (task, width, height, fov_deg) -> camera; got {camera_factory!r}")
    resolved = [c.resolved() for c in conditions]
    keys = [i if c.seed_key is None else c.seed_key for i, c in enumerate(resolved)]
    ids = np.arange(n_runs) if run_ids is None else np.array([check_int("run_ids", r, min_value=0, max_value=n_runs - 1) for r in run_ids], dtype=np.int64)
    if ids.size == 0 or np.unique(ids).size != ids.size:
        raise ValueError(f"run_ids must list distinct runs in [0, {n_runs - 1}]; got {run_ids!r}")
    for e in snapshot_episodes:
        check_int("snapshot_episodes", e, min_value=0, max_value=max(c.n_episodes for c in resolved))
    for r in record_runs:
        check_int("record_runs", r, min_value=0, max_value=n_runs - 1)
    for e in record_episodes:
        check_int("record_episodes", e, min_value=0)

    result = RoomTrainResult(frame=pd.DataFrame(), conditions=resolved)
    frames, trajs = [], []
    t0 = time.perf_counter()
    groups: dict[str, list[int]] = {}
    for i, c in enumerate(resolved):
        groups.setdefault(_group_key(c), []).append(i)
    for task, idx in groups.items():
        f, tr, steps, calls = _train_group(
            [resolved[i] for i in idx], idx, [keys[i] for i in idx], ids.size, seed, camera, width, height, fov_deg,
            return_q, snapshot_episodes, [j for j, r in enumerate(ids) if r in record_runs], record_episodes, counts_cache, result,
            camera_factory, (n_runs, ids),
        )
        frames += f
        trajs += tr
        result.agent_steps += steps
        result.camera_calls += calls
    result.seconds = time.perf_counter() - t0
    result.frame = pd.concat(frames, ignore_index=True)
    if trajs:
        result.trajectories = pd.concat(trajs, ignore_index=True)
    if run_ids is not None:  # local slot -> run id
        result.frame["run"] = ids[result.frame["run"].to_numpy()]
        if result.trajectories is not None:
            result.trajectories["run"] = ids[result.trajectories["run"].to_numpy()]
    return result


def _train_group(conds, cond_ids, keys, n_runs, seed, camera_kind, width, height, fov_deg, return_q, snapshot_episodes, record_runs, record_episodes, use_cache, result, camera_factory=None, run_subset=None):
    from visrl.room import tasks as room

    task = room.get_task(conds[0].task)
    if camera_factory is not None:
        use_cache = False
        cam = camera_factory(task, width, height, fov_deg)
    elif use_cache:
        cam = shared_counts_cache(task.name, camera_kind, width, height, fov_deg)
    else:
        cam = make_room_camera(task, camera_kind, width, height, fov_deg)
    misses0 = cam.misses if use_cache else 0
    model = RoomModel(task, cam, extended=False, reward="vision")
    n_c = len(conds)
    R = n_c * n_runs
    slot_cond = np.repeat(np.arange(n_c), n_runs)
    slot_run = np.tile(np.arange(n_runs), n_c)
    agent_ss, env_ss = [], []
    for k in keys:
        seqs = run_seed_sequences(seed, n_runs if run_subset is None else run_subset[0], condition=k)
        for ss in seqs if run_subset is None else [seqs[r] for r in run_subset[1]]:
            a, e = split_run_seed(ss)
            agent_ss.append(a)
            env_ss.append(e)
    env_rngs = [make_rng(e) for e in env_ss]
    learner = BatchedQLearner(
        R, N_STATES, 4,
        alpha=np.repeat([c.alpha for c in conds], n_runs),
        gamma=np.repeat([c.gamma for c in conds], n_runs),
        method="q", unseen="random", agent_seeds=agent_ss,
    )
    logs = [EpisodeLog(n_runs, c.n_episodes) for c in conds]
    n_ep = np.repeat([c.n_episodes for c in conds], n_runs)
    max_ep = int(n_ep.max())
    eps_table = np.ones((R, max_ep))
    for ci, c in enumerate(conds):
        eps_table[ci * n_runs:(ci + 1) * n_runs, : c.n_episodes] = c.epsilons()
    extended = np.repeat([c.actions == "extended" for c in conds], n_runs)
    flat = np.repeat([c.reward == "flat" for c in conds], n_runs)
    max_steps = np.repeat([c.max_steps for c in conds], n_runs)
    starts = [conds[slot_cond[i]].start for i in range(R)]
    rec = np.zeros((R, max_ep + 1), dtype=bool)
    if len(record_runs) and len(record_episodes):
        rr = np.asarray(record_runs, dtype=np.int64)
        ee = np.asarray([e for e in record_episodes if e <= max_ep], dtype=np.int64)
        for ci in range(n_c):
            rec[np.ix_(ci * n_runs + rr, ee)] = True
    snap_set = sorted(set(int(e) for e in snapshot_episodes))
    snaps = {cond_ids[ci]: {e: np.zeros((n_runs, N_STATES, N_ACTIONS[c.actions])) for e in snap_set if e <= c.n_episodes} for ci, c in enumerate(conds)}

    # per-slot episode state
    x = np.zeros(R)
    y = np.zeros(R)
    h = np.zeros(R, dtype=np.int64)
    visited = np.zeros(R, dtype=np.int64)
    s = np.zeros(R, dtype=np.int64)
    mask = np.zeros((R, 4), dtype=bool)
    option_active = np.zeros(R, dtype=bool)
    ep = np.zeros(R, dtype=np.int64)
    steps = np.zeros(R, dtype=np.int64)
    done = np.zeros(R, dtype=bool)
    traj_rows: list[tuple] = []

    def take_snapshots(slots):
        for i in slots:
            e = int(ep[i])
            d = snaps[cond_ids[slot_cond[i]]]
            if e in d:
                d[e][slot_run[i]] = learner.Q[i, :, : d[e].shape[2]]

    def reset(slots):
        """Start the next episode of the listed slots (or mark them done)."""
        slots = np.asarray(slots, dtype=np.int64)
        fin = slots[ep[slots] >= n_ep[slots]]
        done[fin] = True
        slots = slots[ep[slots] < n_ep[slots]]
        if slots.size == 0:
            return
        for i in slots:
            x[i], y[i], h[i] = start_pose(task, starts[i], env_rngs[i])
        out = model.start(x[slots], y[slots], h[slots], extended=extended[slots])
        s[slots] = out["s"]
        mask[slots] = out["mask"]
        visited[slots] = 0
        option_active[slots] = False
        steps[slots] = 0
        for j, i in enumerate(slots):
            if rec[i, ep[i]]:
                traj_rows.append((cond_ids[slot_cond[i]], slot_run[i], ep[i], 0, x[i], y[i], h[i], -1, 0.0, s[i], 0))

    take_snapshots(np.arange(R))
    reset(np.arange(R))
    agent_steps = 0
    all_slots = np.arange(R)
    while not done.all():
        runs = all_slots[~done]
        forced = option_active[runs]
        a = np.full(runs.shape, OPTION, dtype=np.int64)
        choose = runs[~forced]
        if choose.size:
            a[~forced] = learner.select(s[choose], eps_table[choose, ep[choose]], mask[choose], runs=choose)
        out = model.step(x[runs], y[runs], h[runs], visited[runs], a, extended=extended[runs], flat=flat[runs])
        dq = learner.update(s[runs], a, out["reward"], out["s"], out["terminal"], next_mask=out["state_mask"], runs=runs)
        rc = rec[runs, ep[runs]]
        if rc.any():
            for j in np.flatnonzero(rc):
                i = runs[j]
                traj_rows.append((cond_ids[slot_cond[i]], slot_run[i], ep[i], steps[i] + 1, out["x"][j], out["y"][j], out["h"][j], a[j], out["reward"][j], out["s"][j], out["visited"][j]))
        # per-condition logs: slots are condition-major, so each condition is a contiguous run of `runs`
        if n_c == 1:
            logs[0].add_step(runs, out["reward"], dq)  # slot = run
        else:
            cuts = np.searchsorted(slot_cond[runs], np.arange(n_c + 1))
            for ci in range(n_c):
                lo, hi = cuts[ci], cuts[ci + 1]
                if hi > lo:
                    logs[ci].add_step(slot_run[runs[lo:hi]], out["reward"][lo:hi], dq[lo:hi])
        x[runs], y[runs], h[runs] = out["x"], out["y"], out["h"]
        visited[runs] = out["visited"]
        s[runs] = out["s"]
        mask[runs] = out["mask"]
        option_active[runs] = out["option_active"]
        steps[runs] += 1
        agent_steps += runs.size
        term = out["terminal"]
        ended = term | (steps[runs] >= max_steps[runs])
        if ended.any():
            er = runs[ended]
            et = term[ended]
            n_seen = learner.n_states_seen()[er]
            for ci in range(n_c):
                sel = slot_cond[er] == ci
                if sel.any():
                    logs[ci].end_episode(slot_run[er[sel]], et[sel], n_seen[sel])
            ep[er] += 1
            take_snapshots(er)
            reset(er)

    frames = []
    for ci, c in enumerate(conds):
        cols = {"condition": cond_ids[ci], **c.columns()}
        frames.append(logs[ci].to_frame(**cols))
        if return_q:
            result.q[cond_ids[ci]] = learner.Q[ci * n_runs:(ci + 1) * n_runs, :, : N_ACTIONS[c.actions]].copy()
    result.snapshots.update(snaps if snap_set else {})
    trajs = []
    if traj_rows:
        trajs.append(pd.DataFrame(traj_rows, columns=["condition", "run", "episode", "step", "x", "y", "heading", "action", "reward", "state", "goals_visited"]))
    calls = cam.misses - misses0 if use_cache else agent_steps
    return frames, trajs, agent_steps, calls


#: agent steps of the notebook-02 table (two tasks x four conditions x 50 runs); SPEC section 2
TABLE_AGENT_STEPS = 13_000_000


def bench(quick: bool) -> dict[str, float]:
    """Room training throughput for ``python -m visrl.bench`` (keys ``room.*``).

    ``room.agent_steps_per_s``: two goals, random starts, extended actions, 50 runs, ray-cast
    camera at 800 x 600, the first episodes of the SPEC schedule (quick: 5, full: 30);
    ``room.agent_steps_per_cpu_s`` the same per CPU second of this process (the machines
    are shared: wall-clock rates drop when other jobs run); ``room.camera_cache_hit_rate``;
    ``room.table_seconds_estimate`` / ``room.table_cpu_seconds_estimate``: the 02 table's
    ~13M agent steps at those rates. Full mode also trains the whole table (8 conditions x
    50 runs, both tasks) and reports ``room.table_seconds_measured``,
    ``room.table_cpu_seconds_measured`` and ``room.table_agent_steps``.
    """
    n_ep = 5 if quick else 30
    cond = RoomCondition(task="two_goal", actions="extended", start="random", n_episodes=500)
    # the first n_ep episodes of the 500-episode schedule (epsilon 0.6): same as the table's start
    cond = RoomCondition(**{**asdict(cond), "n_episodes": n_ep, "epsilon_every": 50})
    clear_counts_caches()  # a cold memo, as in a fresh process
    cpu0 = time.process_time()
    res = train(cond, 50, 0)
    cpu = time.process_time() - cpu0
    out = {
        "room.agent_steps_per_s": res.agent_steps / res.seconds,
        # CPU seconds of this process: what the rate would be on an idle core (the machines are shared)
        "room.agent_steps_per_cpu_s": res.agent_steps / cpu,
        "room.bench_agent_steps": float(res.agent_steps),
        "room.camera_cache_hit_rate": 1.0 - res.camera_calls / max(res.agent_steps, 1),
    }
    out["room.table_seconds_estimate"] = TABLE_AGENT_STEPS / out["room.agent_steps_per_s"]
    out["room.table_cpu_seconds_estimate"] = TABLE_AGENT_STEPS / out["room.agent_steps_per_cpu_s"]
    if not quick:
        grid = [RoomCondition(task=t, start=s, actions=a) for t in ("one_goal", "two_goal") for s in ("fixed", "random") for a in ("primitive", "extended")]
        clear_counts_caches()
        t0, cpu0 = time.perf_counter(), time.process_time()
        table = train(grid, 50, 0)
        out["room.table_seconds_measured"] = time.perf_counter() - t0
        out["room.table_cpu_seconds_measured"] = time.process_time() - cpu0
        out["room.table_agent_steps"] = float(table.agent_steps)
        out["room.table_agent_steps_per_s"] = table.agent_steps / out["room.table_seconds_measured"]
    return out
