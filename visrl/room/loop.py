"""The one batched episode loop of every room training: simulation, noisy camera, emulated flight.

:func:`run_episodes` trains (or flies frozen) ``n_runs`` seeded runs of one or more
conditions of one task at once, in slots (condition-major: slot ``c * n_runs + r`` is run
``r`` of condition ``c``). Per batched step, for the slots still running:

    select (epsilon-greedy, or the running option) -> model.step -> learner update
    -> log (episode metrics, recorded trajectories, hooks) -> end of episode
    (metrics, snapshots, next episode's start pose and first observation)

It lives in :mod:`visrl.room` rather than :mod:`visrl.learning` because every part of it
but the learner is a room rule: the option's commitment, the room model's observation
dict, and the start poses drawn from the run's env stream. (The gridworld has its own
batched engine, :mod:`visrl.gridworld.engine`.)

Callers differ only through

- the model: :class:`visrl.room.model.RoomModel` (simulation; any camera, e.g. a noisy one)
  or a subclass that overrides how drones move and look (:class:`visrl.flight.drones.EmulatedDrones`);
- :class:`LoopHooks`: read-only callbacks at episode start, after every step and at episode
  end (the emulated flight's logs, timing and step records).

Semantics (identical to stepping :class:`visrl.room.env.RoomEnv`; tests check it):

- seeds: run ``i`` of a condition with seed key ``k`` uses ``run_seed_sequences(seed,
  n_runs, k)[i]`` split into (agent stream, env stream) (:func:`run_streams`); the agent
  stream drives the learner (two uniforms per decision), the env stream draws the random
  starts, one start per episode in order;
- a decision is taken with the learner's epsilon-greedy ``select`` over the available
  actions (``unseen="random"``: a state never updated gets a uniform random action);
  while the option runs, action 3 is repeated without consulting the Q-table and without
  drawing random numbers;
- every step (option steps included) updates Q(s, a) with target r + gamma * max over the
  actions available in s' as a state (the option only where every column is 0); no
  bootstrap on the terminal step; the step limit truncates (bootstraps);
- primitive conditions share the 4-action learner with action 3 masked out everywhere,
  which is the same arithmetic as a 3-action learner (random index among 3 available).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from visrl.core.seeding import make_rng, run_seed_sequences, split_run_seed
from visrl.learning.learner import BatchedQLearner, EpisodeLog
from visrl.room.model import start_pose
from visrl.room.rules import OPTION
from visrl.vision.encoder import N_STATES

TRAJECTORY_COLUMNS = ("condition", "run", "episode", "step", "x", "y", "heading", "action", "reward", "state", "goals_visited")
"""Columns of the recorded steps (step 0 is the start pose, with action -1)."""


class LoopHooks:
    """Read-only callbacks of :func:`run_episodes` (the default does nothing).

    ``slots`` / ``runs`` are slot indices; ``out`` is the model's start / step dict of those
    slots; ``episode`` and ``steps`` are the slots' episode numbers and step counts
    *before* the event.
    """

    def on_start(self, slots: np.ndarray, episode: np.ndarray, out: dict) -> None:
        """An episode started (its first observation is ``out``)."""

    def on_step(self, runs: np.ndarray, episode: np.ndarray, steps: np.ndarray, actions: np.ndarray, states: np.ndarray, out: dict) -> None:
        """The slots took ``actions`` in ``states`` and observed ``out``."""

    def on_end(self, slots: np.ndarray, episode: np.ndarray, steps: np.ndarray, success: np.ndarray) -> None:
        """The slots ended an episode after ``steps`` steps (``success``: terminated)."""


def run_streams(seed: int, n_runs: int, keys: Sequence[int]) -> tuple[list, list]:
    """(agent streams, env streams): one pair per slot, condition-major, for seed keys ``keys``."""
    agent_ss, env_ss = [], []
    for k in keys:
        for ss in run_seed_sequences(seed, n_runs, condition=k):
            a, e = split_run_seed(ss)
            agent_ss.append(a)
            env_ss.append(e)
    return agent_ss, env_ss


@dataclass
class LoopResult:
    """What :func:`run_episodes` returns (per slot)."""

    learner: BatchedQLearner
    """the learner (Q-tables of every slot, 4 actions)"""
    log: EpisodeLog
    """per-episode metrics of every slot (up to the longest condition's episodes)"""
    snapshots: dict = field(default_factory=dict)
    """episodes completed -> Q-tables (slots, 1080, 4) at that point (slots that reach it)"""
    trajectories: list = field(default_factory=list)
    """recorded steps, rows of :data:`TRAJECTORY_COLUMNS`"""
    agent_steps: int = 0
    """agent steps taken"""


def run_episodes(
    model,
    conditions: Sequence,
    keys: Sequence[int],
    n_runs: int,
    seed: int,
    *,
    streams: tuple[list, list] | None = None,
    condition_ids: Sequence[int] | None = None,
    q_init: np.ndarray | None = None,
    learn: bool = True,
    snapshot_episodes: Sequence[int] = (),
    record_runs: Sequence[int] = (),
    record_episodes: Sequence[int] = (),
    hooks: LoopHooks | None = None,
) -> LoopResult:
    """Run every slot's episodes through ``model`` (see the module docstring).

    ``conditions``: resolved :class:`visrl.room.engine.RoomCondition` of one task (their
    actions, start, reward, episodes, schedule, alpha, gamma, step limit); ``keys``: their
    seed keys; ``streams``: the slots' (agent, env) seed sequences if the caller already
    derived them (:func:`run_streams`); ``condition_ids``: the conditions' numbers in the
    recorded trajectories (default 0, 1, ...). ``q_init`` (slots, 1080, k): starting Q-tables;
    ``learn=False`` keeps them frozen. ``snapshot_episodes``: Q-tables after that many
    completed episodes; ``record_runs`` x ``record_episodes``: steps recorded in
    ``result.trajectories``.
    """
    hooks = LoopHooks() if hooks is None else hooks
    n_c = len(conditions)
    ids = list(range(n_c)) if condition_ids is None else list(condition_ids)
    R = n_c * n_runs
    slot_cond = np.repeat(np.arange(n_c), n_runs)
    slot_run = np.tile(np.arange(n_runs), n_c)
    agent_ss, env_ss = run_streams(seed, n_runs, keys) if streams is None else streams
    env_rngs = [make_rng(e) for e in env_ss]
    per_slot = lambda values: np.repeat(values, n_runs)  # noqa: E731
    learner = BatchedQLearner(
        R, N_STATES, 4,
        alpha=per_slot([c.alpha for c in conditions]),
        gamma=per_slot([c.gamma for c in conditions]),
        method="q", unseen="random", agent_seeds=agent_ss,
    )
    if q_init is not None:
        learner.load(q_init)
    n_ep = per_slot([c.n_episodes for c in conditions])
    max_ep = int(n_ep.max())
    log = EpisodeLog(R, max_ep)
    eps_table = np.ones((R, max_ep))
    for ci, c in enumerate(conditions):
        eps_table[ci * n_runs:(ci + 1) * n_runs, : c.n_episodes] = c.epsilons()
    extended = per_slot([c.actions == "extended" for c in conditions])
    flat = per_slot([c.reward == "flat" for c in conditions])
    max_steps = per_slot([c.max_steps for c in conditions])
    starts = [conditions[slot_cond[i]].start for i in range(R)]
    task = model.task
    rec = np.zeros((R, max_ep + 1), dtype=bool)
    if len(record_runs) and len(record_episodes):
        rr = np.asarray(record_runs, dtype=np.int64)
        ee = np.asarray([e for e in record_episodes if e <= max_ep], dtype=np.int64)
        for ci in range(n_c):
            rec[np.ix_(ci * n_runs + rr, ee)] = True
    result = LoopResult(learner=learner, log=log)
    snaps = {int(e): np.zeros((R, N_STATES, 4)) for e in sorted(set(int(e) for e in snapshot_episodes))}
    result.snapshots = snaps
    traj = result.trajectories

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

    def take_snapshots(slots):
        for i in slots:
            q = snaps.get(int(ep[i]))
            if q is not None:
                q[i] = learner.Q[i]

    def reset(slots):
        """Start the next episode of the listed slots (or mark them done)."""
        slots = np.asarray(slots, dtype=np.int64)
        done[slots[ep[slots] >= n_ep[slots]]] = True
        slots = slots[ep[slots] < n_ep[slots]]
        if slots.size == 0:
            return
        poses = [start_pose(task, starts[i], env_rngs[i]) for i in slots]
        xs, ys, hs = (np.array(v) for v in zip(*poses))
        out = model.start(xs, ys, hs.astype(np.int64), runs=slots, extended=extended[slots])
        x[slots], y[slots], h[slots] = out["x"], out["y"], out["h"]
        s[slots] = out["s"]
        mask[slots] = out["mask"]
        visited[slots] = 0
        option_active[slots] = False
        steps[slots] = 0
        for i in slots[rec[slots, ep[slots]]]:
            traj.append((ids[slot_cond[i]], slot_run[i], ep[i], 0, x[i], y[i], h[i], -1, 0.0, s[i], 0))
        hooks.on_start(slots, ep[slots], out)

    take_snapshots(np.arange(R))
    reset(np.arange(R))
    all_slots = np.arange(R)
    while not done.all():
        runs = all_slots[~done]
        forced = option_active[runs]
        a = np.full(runs.shape, OPTION, dtype=np.int64)
        choose = runs[~forced]
        if choose.size:
            a[~forced] = learner.select(s[choose], eps_table[choose, ep[choose]], mask[choose], runs=choose)
        out = model.step(x[runs], y[runs], h[runs], visited[runs], a, runs=runs, extended=extended[runs], flat=flat[runs])
        if learn:
            dq = learner.update(s[runs], a, out["reward"], out["s"], out["terminal"], next_mask=out["state_mask"], runs=runs)
        else:
            dq = np.zeros(runs.size)
            learner.observe(out["s"], runs)
        log.add_step(runs, out["reward"], dq)
        rc = rec[runs, ep[runs]]
        for j in np.flatnonzero(rc):
            i = runs[j]
            traj.append((ids[slot_cond[i]], slot_run[i], ep[i], steps[i] + 1, out["x"][j], out["y"][j], out["h"][j], a[j], out["reward"][j], out["s"][j], out["visited"][j]))
        hooks.on_step(runs, ep[runs], steps[runs], a, s[runs], out)
        x[runs], y[runs], h[runs] = out["x"], out["y"], out["h"]
        visited[runs] = out["visited"]
        s[runs] = out["s"]
        mask[runs] = out["mask"]
        option_active[runs] = out["option_active"]
        steps[runs] += 1
        result.agent_steps += runs.size
        term = out["terminal"]
        ended = term | (steps[runs] >= max_steps[runs])
        if ended.any():
            er = runs[ended]
            log.end_episode(er, term[ended], learner.n_states_seen()[er])
            hooks.on_end(er, ep[er], steps[er], term[ended])
            ep[er] += 1
            take_snapshots(er)
            reset(er)
    return result
