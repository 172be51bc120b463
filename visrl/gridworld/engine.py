"""Batched gridworld learning: many independent runs, one compiled episode loop over the read-only
tables of :class:`visrl.gridworld.world.GridWorld` (several worlds side by side in one batch).

Random numbers: the loop draws a run's agent numbers itself, two per decision, with
:func:`visrl.core.seeding.counter_uniform`, so they depend on nothing but the run's own seed, whatever
the batch or chunk; the env stream (the Generator ``GridWorldEnv.reset(seed=env_ss)`` builds) draws the
starts before the loop. SARSA selects the next action before the update, also on a truncated last step
(then discards it). :mod:`visrl.gridworld.reference` must reproduce every run exactly.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import pandas as pd
from numba import njit

from visrl.analysis.cluster import map_chunks, n_workers, resolve_client, run_chunks_of
from visrl.core.compiled import load_or_compile
from visrl.core.seeding import counter_uniform, make_rng, run_seed_sequences, split_run_seed, stream_key
from visrl.core.validation import check_bool, check_choice, check_int, check_probability, check_sweep
from visrl.gridworld.world import GridWorld, GridWorldParams
from visrl.learning.learner import METHODS, TIE_RULES, EpisodeLog, select_one, update_one


@dataclass(frozen=True)
class Condition:
    """One experimental condition: a world and learning parameters, repeated over seeded runs."""

    name: str
    """Label of the condition (the frame's ``condition`` column)."""
    params: GridWorldParams
    alpha: float = 0.3
    gamma: float = 0.95
    epsilon: float = 0.6
    """Probability of the greedy action (0 = uniform random policy)."""
    n_episodes: int = 500
    seed_key: int | None = None
    """Runs use ``run_seed_sequences(seed, n_runs, condition=seed_key)``; None = position in the list."""
    columns: dict = field(default_factory=dict)
    """Extra constant columns for the frame (study labels and the like)."""

    def __post_init__(self):
        if not isinstance(self.params, GridWorldParams):
            raise ValueError(f"params must be a GridWorldParams; got {type(self.params).__name__}")
        check_int("n_episodes", self.n_episodes, min_value=1)
        for name in ("alpha", "gamma", "epsilon"):
            check_probability(name, getattr(self, name))
        if self.seed_key is not None:
            check_int("seed_key", self.seed_key, min_value=0)


@dataclass(frozen=True)
class Options:
    """How a batch is trained and what it records (the same for every run of the batch)."""

    method: str = "q"
    ties: str = "lowest"
    """Greedy tie-breaking: "lowest" action index or "random" among the tied maxima."""
    snapshot_every: int | None = None
    """Record every run's greedy policy after every ``k`` of its episodes (1..n_episodes, run_conditions checks)."""
    count_undo: bool = False
    """Add ``undo_moves``: steps per episode that undo the previous translation."""

    def __post_init__(self):
        check_choice("method", self.method, METHODS)
        check_choice("ties", self.ties, TIE_RULES)
        check_bool("count_undo", self.count_undo)


@dataclass
class GridworldResult:
    """What a batch leaves behind; world ``k`` owns state ids ``state_offset[k]:state_offset[k+1]``."""

    frame: pd.DataFrame
    """Tidy per-episode metrics: run, episode, steps, sum_abs_dq, return, n_states, success + conditions."""
    worlds: list[GridWorld]
    world_of_run: np.ndarray
    """Index into ``worlds`` of every run."""
    state_offset: np.ndarray
    Q: np.ndarray
    """Final Q arrays, (n_runs, total states, max actions)."""
    seen: np.ndarray
    """(n_runs, total states): states each run observed (rows of the thesis' Q table)."""
    snapshot_episodes: np.ndarray | None = None
    snapshots: np.ndarray | None = None
    """(n_runs, n_snapshots, total states) greedy action of every state after ``snapshot_episodes``."""
    snapshot_seen: np.ndarray | None = None
    run_condition: np.ndarray | None = None
    """Condition name of every batch slot (run_conditions; slots are condition-major)."""

    def _slice(self, run: int) -> slice:
        k = self.world_of_run[run]
        return slice(int(self.state_offset[k]), int(self.state_offset[k + 1]))

    def runs_of(self, condition: str) -> np.ndarray:
        """Batch slots of a condition's runs, in run order (the index the per-run methods take)."""
        return np.flatnonzero(self.run_condition == condition)

    def world_of(self, run: int) -> GridWorld:
        return self.worlds[self.world_of_run[run]]

    def q_table(self, run: int) -> np.ndarray:
        """The run's own Q table, (its world's n_states, its world's n_actions)."""
        return self.Q[run, self._slice(run), : self.world_of(run).n_actions]

    def snapshot_policies(self, run: int) -> tuple[np.ndarray, np.ndarray]:
        """(greedy actions, seen flags) of the run's states, each (n_snapshots, n_states)."""
        sl = self._slice(run)
        return self.snapshots[run][:, sl], self.snapshot_seen[run][:, sl]


# -- the compiled episode loop ----------------------------------------------------------------
class _Tables(NamedTuple):
    """The batch's worlds side by side (world k's configurations and states shifted by its offsets)."""

    next_config: np.ndarray  # (configs, actions); an action a world lacks leaves it in place
    reward: np.ndarray
    terminal: np.ndarray
    state_of_config: np.ndarray
    mask: np.ndarray  # (configs, actions): the actions offered (GridWorld.action_mask; none a world lacks)
    state_mask: np.ndarray  # (states, actions): offered in some configuration of the state (snapshots)
    undo: np.ndarray  # (actions + 1, actions): 1 when an action translates straight back; row n = none yet


class _Runs(NamedTuple):
    key: np.ndarray  # uint64 key of the agent stream
    counter: np.ndarray  # the next counter of the agent stream (0 at the start)
    starts: np.ndarray  # (runs, episodes) start configuration of every episode
    n_episodes: np.ndarray
    max_steps: np.ndarray
    alpha: np.ndarray
    gamma: np.ndarray
    epsilon: np.ndarray


class _Out(NamedTuple):
    """Per-run outputs; an array with 0 rows is not recorded."""

    Q: np.ndarray
    seen: np.ndarray  # observed (a row of the thesis' Q table)
    touched: np.ndarray  # some Q(s, .) was updated (the "unseen state" rule)
    steps: np.ndarray  # (runs, episodes), as the next five
    sum_abs_dq: np.ndarray
    returns: np.ndarray
    n_states: np.ndarray
    success: np.ndarray
    undo_moves: np.ndarray
    snapshots: np.ndarray  # (runs, snapshots, states)
    snapshot_seen: np.ndarray


class _Rules(NamedTuple):
    sarsa: bool
    ties_random: bool
    snapshot_every: int  # 0: no snapshots


@njit(cache=True)
def _train_runs(tables, runs, out, rules):
    sarsa, ties, every = rules.sarsa, rules.ties_random, rules.snapshot_every
    for run in range(runs.key.shape[0]):
        for ep in range(runs.n_episodes[run]):
            # the rules as constants: numba compiles an episode per (method, ties) pair, the branches on them
            # folded away (read at run time, the ties rule made a step 1.18 times slower, the method 1.06 times)
            if sarsa and ties:
                _episode(run, ep, tables, runs, out, True, True)
            elif sarsa:
                _episode(run, ep, tables, runs, out, True, False)
            elif ties:
                _episode(run, ep, tables, runs, out, False, True)
            else:
                _episode(run, ep, tables, runs, out, False, False)
            if every > 0 and (ep + 1) % every == 0:
                _snapshot(out.Q[run], tables.state_mask, out.snapshots[run, ep // every])
                for s in range(out.seen.shape[1]):  # element by element: a slice copy compiles numba's error messages
                    out.snapshot_seen[run, ep // every, s] = out.seen[run, s]


@njit(cache=True)
def _select(q, s, mask, epsilon, key, n, ties):
    """The learner's action in ``s`` with numbers ``n``, ``n + 1`` of stream ``key``; not inlined at the episode's three
    call sites: the four episodes compile in 12 s, not 18, as fast (``ties`` random: 8 M steps/s, not 11)."""
    return select_one(q, s, mask, epsilon, counter_uniform(key, n), counter_uniform(key, n + 1), True, ties)


@njit(cache=True)
def _episode(run, ep, tables, runs, out, sarsa, ties):
    # the run's rows, taken once: views made inside the step loop would cost more than the step
    q, seen, touched, offered = out.Q[run], out.seen[run], out.touched[run], tables.mask
    nxt, rew, fin, soc, undo = tables.next_config, tables.reward, tables.terminal, tables.state_of_config, tables.undo
    key, n, eps, alpha, gamma = runs.key[run], runs.counter[run], runs.epsilon[run], runs.alpha[run], runs.gamma[run]
    n_act, max_steps = q.shape[1], runs.max_steps[run]
    c = runs.starts[run, ep]
    s = soc[c]
    nseen = out.n_states[run, ep - 1] if ep > 0 else 0
    nseen += 0 if seen[s] else 1  # the start observed; each step observes s2 (the next step's s)
    seen[s] = True
    a, prev, steps, undone, ret, dq, term, done = 0, n_act, 0, 0, 0.0, 0.0, False, False
    if sarsa:
        a = _select(q, s, offered[c], eps, key, n, ties)
        n += 2
    while not done:
        if not sarsa:
            a = _select(q, s, offered[c], eps, key, n, ties)
            n += 2
        c2, r, term = nxt[c, a], rew[c, a], fin[c, a]
        s2 = soc[c2]
        a2 = 0
        if sarsa and not term:
            a2 = _select(q, s2, offered[c2], eps, key, n, ties)
            n += 2
        nseen += 0 if seen[s2] else 1
        seen[s2] = True
        dq += update_one(q, s, s2, a, r, term, offered[c2], alpha, gamma, sarsa, a2)
        touched[s] = True
        steps += 1
        ret += r
        undone += undo[prev, a]
        done = term or steps >= max_steps
        c, s, a, prev = c2, s2, a2, a
    runs.counter[run] = n
    out.steps[run, ep], out.returns[run, ep], out.sum_abs_dq[run, ep] = steps, ret, dq
    out.n_states[run, ep], out.success[run, ep], out.undo_moves[run, ep] = nseen, term, undone


@njit(cache=True)
def _snapshot(q, mask, greedy):
    """Greedy action of every state over ``mask[s]``: the learner's choice when it exploits (ties to the lowest index)."""
    for s in range(q.shape[0]):
        greedy[s] = select_one(q, s, mask[s], 1.0, 0.0, 0.0, True)


# -- a batch: tables, streams, the loop, the frame ----------------------------------------------
def _tables(worlds: list[GridWorld], cfg_off: np.ndarray, st_off: np.ndarray) -> _Tables:
    """All worlds side by side; actions a world lacks stay put (they are never offered)."""
    n_act = max(w.n_actions for w in worlds)
    nxt = np.repeat(np.arange(cfg_off[-1])[:, None], n_act, axis=1)
    rew = np.zeros((cfg_off[-1], n_act))
    term, mask = np.zeros((2, cfg_off[-1], n_act), dtype=bool)
    for k, w in enumerate(worlds):
        rows, cols = slice(cfg_off[k], cfg_off[k + 1]), slice(0, w.n_actions)
        nxt[rows, cols] = w.next_config + cfg_off[k]
        rew[rows, cols], term[rows, cols], mask[rows, cols] = w.reward, w.terminal, w.action_mask
    soc = np.concatenate([w.state_of_config + st_off[k] for k, w in enumerate(worlds)]).astype(np.int64)
    state_mask = np.zeros((st_off[-1], n_act), dtype=bool)
    np.logical_or.at(state_mask, soc, mask)
    undo = np.zeros((n_act + 1, n_act), dtype=np.int64)
    for x, y in [(0, 3), (3, 0), (4, 5), (5, 4)]:  # forward/backward, strafe left/right
        if max(x, y) < n_act:
            undo[x, y] = 1
    return _Tables(nxt, rew, term, soc, mask, state_mask, undo)


def _world_columns(w: GridWorld) -> dict:
    names = ("size", "task", "state", "reward", "actions", "layout", "vision_cell", "wall_detection")
    # "reward" keeps its place: the scheme in use, also when params.reward is None
    return {k: getattr(w.params, k) for k in names} | {"reward": w.reward_scheme, "n_objects": len(w.params.objects)}


def gridworld_chunk(conditions, n_runs, seed, condition, run_ids, opts) -> dict:
    """Runs ``run_ids`` of condition number ``condition`` (None: all runs of all conditions); every chunk
    knows all the sweep's worlds, so chunks agree on state offsets, episode count and columns."""
    distinct = {repr(c.params): c.params for c in conditions}  # repr, not hash: params given with lists are fine too
    worlds = [GridWorld(p) for p in distinct.values()]
    index = {key: i for i, key in enumerate(distinct)}
    picks = range(len(conditions)) if condition is None else [condition]
    ids = np.arange(n_runs) if run_ids is None else np.asarray(run_ids, dtype=np.int64)
    conds = [conditions[i] for i in picks for _ in ids]
    seqs = {i: run_seed_sequences(seed, n_runs, conditions[i].seed_key) for i in picks}
    world_of_run = np.array([index[repr(c.params)] for c in conds], dtype=np.int64)
    max_episodes = max(c.n_episodes for c in conditions)
    n = len(conds)
    cfg_off = np.cumsum([0] + [w.n_configs for w in worlds])
    st_off = np.cumsum([0] + [w.n_states for w in worlds])
    tables = _tables(worlds, cfg_off, st_off)
    n_act = tables.next_config.shape[1]
    streams = [split_run_seed(seqs[i][r]) for i in picks for r in ids]
    starts = np.zeros((n, max_episodes), dtype=np.int64)
    for i, (c, (_, env_ss)) in enumerate(zip(conds, streams)):
        k = world_of_run[i]
        rng = make_rng(env_ss)  # what GridWorldEnv.reset(seed=env_ss) builds
        starts[i, : c.n_episodes] = [worlds[k].draw_start(rng) + cfg_off[k] for _ in range(c.n_episodes)]
    runs = _Runs(
        key=np.array([stream_key(a) for a, _ in streams], dtype=np.uint64),
        counter=np.zeros(n, dtype=np.int64),
        starts=starts,
        n_episodes=np.array([c.n_episodes for c in conds], dtype=np.int64),
        max_steps=np.array([worlds[k].params.max_steps for k in world_of_run], dtype=np.int64),
        alpha=np.array([c.alpha for c in conds], dtype=np.float64),
        gamma=np.array([c.gamma for c in conds], dtype=np.float64),
        epsilon=np.array([c.epsilon for c in conds], dtype=np.float64),
    )
    rules = _Rules(opts.method == "sarsa", opts.ties == "random", opts.snapshot_every or 0)
    n_snap = max_episodes // opts.snapshot_every if opts.snapshot_every else 0
    log = EpisodeLog(n, max_episodes)

    q = np.zeros((n, st_off[-1], n_act))
    out = _Out(
        q,
        np.zeros((n, st_off[-1]), dtype=bool),
        np.zeros((n, st_off[-1]), dtype=bool),
        log.steps,
        log.sum_abs_dq,
        log.returns,
        log.n_states,
        log.success,
        np.zeros((n, max_episodes), dtype=np.int64),
        np.zeros((n, n_snap, st_off[-1]), dtype=np.int8),
        np.zeros((n, n_snap, st_off[-1]), dtype=bool),
    )
    load_or_compile(_train_runs, tables, runs, out, rules)
    _train_runs(tables, runs, out, rules)

    cols = {
        name: np.array([_world_columns(worlds[k])[name] for k in world_of_run]) for name in _world_columns(worlds[0])
    }
    cols.update({"method": opts.method, "alpha": runs.alpha, "gamma": runs.gamma, "epsilon": runs.epsilon})
    cols["condition"] = np.array([c.name for c in conds])
    for name in sorted({k for c in conditions for k in c.columns}):
        cols[name] = np.array([c.columns.get(name) for c in conds], dtype=object)
    frame = log.to_frame(**cols)
    if opts.count_undo:
        frame["undo_moves"] = out.undo_moves.ravel()  # same (run, episode) order as to_frame
    frame = frame[frame["episode"].to_numpy() < runs.n_episodes[frame["run"].to_numpy()]].reset_index(drop=True)
    frame["run"] = np.tile(ids, len(picks))[frame["run"].to_numpy()]  # slot -> run within its condition
    res = GridworldResult(
        frame=frame,
        worlds=worlds,
        world_of_run=world_of_run,
        state_offset=st_off,
        Q=out.Q,
        seen=out.seen,
        snapshot_episodes=opts.snapshot_every * np.arange(1, n_snap + 1) if opts.snapshot_every else None,
        snapshots=out.snapshots if opts.snapshot_every else None,
        snapshot_seen=out.snapshot_seen if opts.snapshot_every else None,
    )
    return {"result": res, "agent_steps": int(frame["steps"].sum())}


def run_conditions(
    conditions: Sequence[Condition],
    n_runs: int,
    seed: int = 0,
    *,
    client=None,
    chunk_runs: int | None = None,
    **options,
) -> GridworldResult:
    """Run ``n_runs`` seeded runs of every condition, all in one batch (worlds may differ).

    Run ``i`` of a condition with seed key ``k`` (default its position) uses ``run_seed_sequences(seed,
    n_runs, k)[i]``, whatever else shares the batch. The frame's ``run`` is numbered within its condition;
    per-run arrays are indexed by batch slot, condition-major (``runs_of(name)[i]``). With a ``client``
    or ``chunk_runs``, chunks of one condition x ``chunk_runs`` runs are laid side by side: bit-identical.
    ``options``: the fields of :class:`Options`.
    """
    n_runs = check_sweep(n_runs, seed, chunk_runs)
    opts = Options(**options)
    conditions = list(conditions)
    if not conditions:
        raise ValueError("conditions must hold at least one Condition; got none")
    names = [c.name for c in conditions]
    if len(set(names)) != len(names):
        raise ValueError(f"conditions must have distinct names; got {names}")
    conditions = [c if c.seed_key is not None else dataclasses.replace(c, seed_key=i) for i, c in enumerate(conditions)]
    keys = [c.seed_key for c in conditions]
    if len(set(keys)) != len(keys):
        raise ValueError(f"conditions must have distinct seed keys; got {keys}")
    if opts.snapshot_every is not None:
        check_int("snapshot_every", opts.snapshot_every, min_value=1, max_value=max(c.n_episodes for c in conditions))
    client = resolve_client(client)
    if client is None and chunk_runs is None:
        chunks = [(conditions, n_runs, seed, None, None, opts)]
    else:
        ranges = run_chunks_of(n_runs, chunk_runs, len(conditions), n_workers(client))
        chunks = [(conditions, n_runs, seed, i, list(r), opts) for i in range(len(conditions)) for r in ranges]
    units = [n_runs * len(conditions) if ch[4] is None else len(ch[4]) for ch in chunks]
    parts = map_chunks(
        gridworld_chunk,
        chunks,
        client=client,
        desc="gridworld runs",
        units=units,
        unit="runs",
        steps_of=lambda p: p["agent_steps"],
    )
    res = parts[0]["result"]
    if len(parts) > 1:  # chunks come in slot order and share the sweep's worlds: lay them side by side
        frame = pd.concat([p["result"].frame for p in parts], ignore_index=True)
        for col in sorted({k for c in conditions for k in c.columns}):
            # a chunk whose conditions lack a column holds only None (object); infer the dtype over all
            # rows again, as one batch's frame does
            frame[col] = frame[col].to_numpy(dtype=object)
        per_run = [
            n for n in ("world_of_run", "Q", "seen", "snapshots", "snapshot_seen") if getattr(res, n) is not None
        ]
        stacked = {n: np.concatenate([getattr(p["result"], n) for p in parts]) for n in per_run}
        res = dataclasses.replace(res, frame=frame, **stacked)
    res.run_condition = np.repeat(np.array(names, dtype=object), n_runs)
    return res
