"""Batched gridworld learning: many independent runs advanced together in numpy.

Each run has its own agent stream (the learner's epsilon-greedy draws), its own env
stream (random starts) and its own episodes; when a run's episode ends, that run alone is
reset in place and carries on, so the batch never waits for slow runs. A step of the batch
is a handful of array look-ups in :class:`visrl.gridworld.world.GridWorld`'s transition table
plus one :meth:`BatchedQLearner.select` and one :meth:`BatchedQLearner.update` call.

Per-run ``alpha``, ``gamma`` and ``epsilon`` let a whole sensitivity sweep run as one batch
(all runs must share the world, i.e. the state kind, actions and task).

Every run does exactly what :class:`visrl.gridworld.world.GridWorldEnv` plus a one-run
:class:`BatchedQLearner` would do with the same seeds (tests/test_gridworld.py checks
trajectories and Q-tables): the run's ``SeedSequence`` is split with
:func:`visrl.core.seeding.split_run_seed` into (agent, env) streams; the env stream's Generator
is :func:`visrl.gridworld.world.env_rng` (what ``GridWorldEnv.reset(seed=env_ss)`` builds), and
the episode loop is: Q-learning ``a = select(s)``, step, ``update``; SARSA selects the next
action before the update (also on a truncated last step, then discards it).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from visrl.analysis import blocks
from visrl.gridworld.world import GridWorld, GridWorldParams, env_rng
from visrl.learning.learner import METHODS, UNSEEN_RULES, BatchedQLearner, EpisodeLog, per_run_probabilities
from visrl.core.seeding import run_seed_sequences, split_run_seed
from visrl.core.validation import check_bool, check_choice, check_int, check_probability


@dataclass
class Condition:
    """One experimental condition: a world and learning parameters, repeated over seeded runs."""

    name: str
    """Label of the condition (the frame's ``condition`` column)."""
    params: GridWorldParams
    """The world."""
    alpha: float = 0.3
    """Learning rate."""
    gamma: float = 0.95
    """Discount factor."""
    epsilon: float = 0.6
    """Probability of the greedy action (0 = uniform random policy)."""
    n_episodes: int = 500
    """Episodes per run."""
    key: int | None = None
    """Seed key: runs use ``run_seed_sequences(seed, n_runs, condition=key)``; None = position in the list."""
    columns: dict = field(default_factory=dict)
    """Extra constant columns for the frame (study labels and the like)."""


@dataclass
class GridworldResult:
    """What a batch of gridworld runs leaves behind.

    Runs of different worlds can share a batch: their states and configurations are laid
    side by side (world ``k`` owns state ids ``state_offset[k]:state_offset[k+1]``), so use
    :meth:`q_table`, :meth:`seen_states` and :meth:`greedy_policy` to get a run's own part.
    """

    frame: pd.DataFrame
    """Tidy per-episode metrics: run, episode, steps, sum_abs_dq, return, n_states, success + conditions."""
    worlds: list[GridWorld]
    """The distinct worlds of the batch."""
    world_of_run: np.ndarray
    """Index into ``worlds`` of every run."""
    state_offset: np.ndarray
    """First state id of each world in the batch's Q arrays (len(worlds) + 1 entries)."""
    config_offset: np.ndarray
    """First configuration id of each world (len(worlds) + 1 entries)."""
    Q: np.ndarray
    """Final Q arrays, (n_runs, total states, max actions)."""
    seen: np.ndarray
    """(n_runs, total states): states each run observed (rows of the thesis' Q table)."""
    config_visits: np.ndarray | None = None
    """(n_runs, total configurations) visit counts (count_visits=True)."""
    snapshot_episodes: np.ndarray | None = None
    """Episode counts after which greedy policies were recorded (snapshot_every=k)."""
    snapshots: np.ndarray | None = None
    """(n_runs, n_snapshots, total states) greedy action of every state after those episodes."""
    snapshot_seen: np.ndarray | None = None
    """(n_runs, n_snapshots, total states) whether the state had been observed by then."""
    trajectories: list[list[tuple[int, int, float]]] | None = field(default=None, repr=False)
    """Per run, every step's (configuration of its world, action, reward) (trace=True; for tests)."""

    @property
    def world(self) -> GridWorld:
        """The world, when the batch has only one."""
        if len(self.worlds) != 1:
            raise ValueError(f"world is defined for single-world batches; this one has {len(self.worlds)} worlds")
        return self.worlds[0]

    def _slice(self, run: int) -> slice:
        k = self.world_of_run[run]
        return slice(int(self.state_offset[k]), int(self.state_offset[k + 1]))

    def runs_of(self, condition: str) -> np.ndarray:
        """Run indices of a condition."""
        return np.unique(self.frame.loc[self.frame["condition"] == condition, "run"].to_numpy())

    def world_of(self, run: int) -> GridWorld:
        return self.worlds[self.world_of_run[run]]

    def q_table(self, run: int) -> np.ndarray:
        """The run's own Q table, (its world's n_states, its world's n_actions)."""
        return self.Q[run, self._slice(run), : self.world_of(run).n_actions]

    def seen_states(self, run: int) -> np.ndarray:
        return self.seen[run, self._slice(run)]

    def greedy_policy(self, run: int) -> np.ndarray:
        """Final greedy action of each of the run's states (lowest index among ties)."""
        return np.argmax(self.q_table(run), axis=1)

    def snapshot_policies(self, run: int) -> tuple[np.ndarray, np.ndarray]:
        """(greedy actions, seen flags) of the run's states, each (n_snapshots, n_states)."""
        sl = self._slice(run)
        return self.snapshots[run][:, sl], self.snapshot_seen[run][:, sl]

    def visits(self, run: int) -> np.ndarray:
        """Visit count of each configuration of the run's world."""
        k = self.world_of_run[run]
        return self.config_visits[run, int(self.config_offset[k]) : int(self.config_offset[k + 1])]


def _world_columns(w: GridWorld) -> dict:
    p = w.params
    return {
        "size": p.size,
        "task": p.task,
        "state": p.state,
        "reward": w.reward_scheme,
        "actions": p.actions,
        "layout": p.layout,
        "wall_detection": p.wall_detection,
        "n_objects": len(p.objects),
    }


def _run_batch(
    worlds: list[GridWorld],
    world_of_run: np.ndarray,
    n_eps_run: np.ndarray,
    seed_seqs: Sequence[np.random.SeedSequence],
    alpha_r: np.ndarray,
    gamma_r: np.ndarray,
    eps_r: np.ndarray,
    method: str,
    unseen: str,
    snapshot_every: int | None,
    count_visits: bool,
    trace: bool,
    count_undo: bool = False,
) -> tuple:
    """The engine proper (see the module docstring); returns the log, learner and extras."""
    n = len(seed_seqs)
    cfg_off = np.cumsum([0] + [w.n_configs for w in worlds])
    st_off = np.cumsum([0] + [w.n_states for w in worlds])
    n_act = max(w.n_actions for w in worlds)
    # all worlds side by side in one table; actions a world lacks stay put (they are masked)
    nxt = np.concatenate([
        np.pad(w.next_config + cfg_off[k], ((0, 0), (0, n_act - w.n_actions)), mode="edge") for k, w in enumerate(worlds)
    ])
    for k, w in enumerate(worlds):
        nxt[cfg_off[k] : cfg_off[k + 1], w.n_actions :] = np.arange(cfg_off[k], cfg_off[k + 1])[:, None]
    rew = np.concatenate([np.pad(w.reward, ((0, 0), (0, n_act - w.n_actions))) for w in worlds])
    term = np.concatenate([np.pad(w.terminal, ((0, 0), (0, n_act - w.n_actions))) for w in worlds])
    soc = np.concatenate([w.state_of_config + st_off[k] for k, w in enumerate(worlds)])
    nxt_flat, rew_flat, term_flat = nxt.ravel(), rew.ravel(), term.ravel()
    max_steps_run = np.array([worlds[k].params.max_steps for k in world_of_run])
    uniform_limit = bool(np.all(max_steps_run == max_steps_run[0]))
    if all(w.n_actions == n_act for w in worlds):
        run_mask = None
    else:
        world_mask = np.array([np.arange(n_act) < w.n_actions for w in worlds])
        run_mask = world_mask[world_of_run]

    streams = [split_run_seed(ss) for ss in seed_seqs]
    learner = BatchedQLearner(
        n, int(st_off[-1]), n_act, alpha=alpha_r, gamma=gamma_r, method=method, unseen=unseen,
        agent_seeds=[a for a, _ in streams],
    )
    log = EpisodeLog(n, int(n_eps_run.max()))
    env_rngs = [env_rng(e) for _, e in streams]
    sarsa = method == "sarsa"

    def draw_start(run: int) -> int:
        k = world_of_run[run]
        return worlds[k].draw_start(env_rngs[run]) + int(cfg_off[k])

    cfg = np.array([draw_start(i) for i in range(n)], dtype=np.int64)
    visits = np.zeros((n, int(cfg_off[-1])), dtype=np.int64) if count_visits else None
    snaps = snap_seen = None
    if snapshot_every is not None:
        n_snap = int(n_eps_run.max()) // snapshot_every
        snaps = np.zeros((n, n_snap, learner.n_states), dtype=np.int8)
        snap_seen = np.zeros((n, n_snap, learner.n_states), dtype=bool)
    traj = [[] for _ in range(n)] if trace else None
    undo_log = None
    if count_undo:
        # undo[prev, a]: a translation straight back (fwd/back, strafe left/right); row n_act = no previous
        undo = np.zeros((n_act + 1, n_act), dtype=np.int64)
        for x, y in [(0, 3), (3, 0), (4, 5), (5, 4)]:
            if x < n_act and y < n_act:
                undo[x, y] = 1
        prev_a = np.full(n, n_act)
        undo_ep = np.zeros(n, dtype=np.int64)
        undo_log = np.zeros((n, int(n_eps_run.max())), dtype=np.int64)

    active = np.arange(n)
    everyone = True  # all runs still learning: pass runs=None (cheaper indexing)
    eps_act, mask_act, limit_act = eps_r, run_mask, max_steps_run[0] if uniform_limit else max_steps_run
    cur_a = learner.select(soc[cfg], eps_r, mask=run_mask) if sarsa else None
    while active.size:
        runs = None if everyone else active
        c = cfg if everyone else cfg[active]
        s = soc.take(c)
        if count_visits:
            visits[active, c] += 1
        if sarsa:
            a = cur_a if everyone else cur_a[active]
        else:
            a = learner.select(s, eps_act, mask=mask_act, runs=runs)
        flat = c * n_act + a
        nc = nxt_flat.take(flat)
        r = rew_flat.take(flat)
        t = term_flat.take(flat)
        s2 = soc.take(nc)
        a2 = None
        if sarsa:
            a2 = np.zeros_like(a)
            live = ~t
            if live.all():
                a2 = learner.select(s2, eps_act, mask=mask_act, runs=runs)
            elif live.any():
                a2[live] = learner.select(
                    s2[live], eps_act[live], mask=None if mask_act is None else mask_act[live], runs=active[live]
                )
        dq = learner.update(s, a, r, s2, t, next_mask=mask_act, next_actions=a2, runs=runs)
        log.add_step(active, r, dq)
        if count_undo:
            undo_ep[active] += undo[prev_a[active], a]
            prev_a[active] = a
        if trace:
            for i, run in enumerate(active):
                k = world_of_run[run]
                traj[run].append((int(c[i] - cfg_off[k]), int(a[i]), float(r[i])))
        ended = t | (log.current_steps(active) >= limit_act)
        if everyone:
            cfg = nc
            if sarsa:
                cur_a = a2
        else:
            cfg[active] = nc
            if sarsa:
                cur_a[active] = a2
        if not ended.any():
            continue
        # some runs finished an episode: log it, reset them in place
        er = active[ended]
        if count_undo:
            undo_log[er, log.episode[er]] = undo_ep[er]
            undo_ep[er] = 0
            prev_a[er] = n_act
        log.end_episode(er, t[ended], learner.seen[er].sum(axis=1))
        if snapshot_every is not None:
            ep_done = log.episode[er]
            take = ep_done % snapshot_every == 0
            for run, e in zip(er[take], ep_done[take]):
                q = learner.Q[run] if run_mask is None else np.where(run_mask[run], learner.Q[run], -np.inf)
                snaps[run, e // snapshot_every - 1] = np.argmax(q, axis=1)
                snap_seen[run, e // snapshot_every - 1] = learner.seen[run]
        cont = er[log.episode[er] < n_eps_run[er]]
        for run in cont:
            cfg[run] = draw_start(run)
        if sarsa and cont.size:
            cur_a[cont] = learner.select(
                soc[cfg[cont]], eps_r[cont], mask=None if run_mask is None else run_mask[cont], runs=cont
            )
        if cont.size < er.size:  # some runs are done with all their episodes
            active = np.nonzero(log.episode < n_eps_run)[0]
            everyone = False
            eps_act = eps_r[active]
            mask_act = None if run_mask is None else run_mask[active]
            limit_act = max_steps_run[0] if uniform_limit else max_steps_run[active]
    return learner, log, cfg_off, st_off, visits, snaps, snap_seen, traj, undo_log


def _finish(worlds, world_of_run, n_eps_run, cond_cols, method, alpha_r, gamma_r, eps_r, batch, snapshot_every):
    learner, log, cfg_off, st_off, visits, snaps, snap_seen, traj, undo_log = batch
    cols = {name: np.array([_world_columns(worlds[k])[name] for k in world_of_run]) for name in _world_columns(worlds[0])}
    cols.update({"method": method, "alpha": alpha_r, "gamma": gamma_r, "epsilon": eps_r})
    cols.update(cond_cols)
    frame = log.to_frame(**cols)
    if undo_log is not None:
        frame["undo_moves"] = undo_log.ravel()  # same (run, episode) order as to_frame
    if np.any(n_eps_run != n_eps_run.max()):
        frame = frame[frame["episode"].to_numpy() < n_eps_run[frame["run"].to_numpy()]].reset_index(drop=True)
    res = GridworldResult(
        frame=frame, worlds=worlds, world_of_run=world_of_run, state_offset=st_off, config_offset=cfg_off,
        Q=learner.Q, seen=learner.seen, config_visits=visits, trajectories=traj,
    )
    if snapshot_every is not None:
        res.snapshot_episodes = snapshot_every * np.arange(1, snaps.shape[1] + 1)
        res.snapshots, res.snapshot_seen = snaps, snap_seen
    return res


def _check_options(method, unseen, count_visits, trace):
    check_choice("method", method, METHODS)
    check_choice("unseen", unseen, UNSEEN_RULES)
    check_bool("count_visits", count_visits)
    check_bool("trace", trace)


def run_gridworld(
    params: GridWorldParams | GridWorld,
    n_episodes: int,
    *,
    seed_seqs: Sequence[np.random.SeedSequence] | None = None,
    seed: int | None = None,
    n_runs: int | None = None,
    condition: int = 0,
    alpha=0.3,
    gamma=0.95,
    epsilon=0.6,
    method: str = "q",
    unseen: str = "greedy",
    snapshot_every: int | None = None,
    count_visits: bool = False,
    trace: bool = False,
    conditions: dict | None = None,
) -> GridworldResult:
    """Train independent tabular agents in one world for ``n_episodes`` episodes each.

    Parameters
    ----------
    params:
        The world (a :class:`GridWorldParams`, or an already built :class:`GridWorld`).
    n_episodes:
        Episodes per run (>= 1).
    seed_seqs:
        One ``SeedSequence`` per run; or give ``seed`` and ``n_runs`` (and optionally
        ``condition``) to use :func:`visrl.core.seeding.run_seed_sequences`.
    alpha, gamma, epsilon:
        Learning rate, discount and probability of the greedy action; scalars or one
        value per run. ``epsilon=0`` is the uniform random policy.
    method, unseen:
        Passed to :class:`BatchedQLearner` ("q"/"sarsa", "greedy"/"random").
    snapshot_every:
        Record every run's greedy policy after every ``k`` of its episodes.
    count_visits:
        Count the configurations each run stands in (for occupancy maps).
    trace:
        Keep every step (slow; for tests on tiny budgets).
    conditions:
        Extra columns for the frame (scalars or one value per run).
    """
    world = params if isinstance(params, GridWorld) else GridWorld(params)
    n_episodes = check_int("n_episodes", n_episodes, min_value=1)
    if seed_seqs is None:
        if seed is None or n_runs is None:
            raise ValueError("seed_seqs, or both seed and n_runs, must be given")
        seed_seqs = run_seed_sequences(seed, n_runs, condition)
    n = check_int("n_runs", len(seed_seqs), min_value=1)
    _check_options(method, unseen, count_visits, trace)
    alpha_r, gamma_r, eps_r = (per_run_probabilities(k, v, n) for k, v in (("alpha", alpha), ("gamma", gamma), ("epsilon", epsilon)))
    if snapshot_every is not None:
        check_int("snapshot_every", snapshot_every, min_value=1, max_value=n_episodes)
    world_of_run = np.zeros(n, dtype=np.int64)
    n_eps_run = np.full(n, n_episodes)
    batch = _run_batch([world], world_of_run, n_eps_run, seed_seqs, alpha_r, gamma_r, eps_r, method, unseen,
                       snapshot_every, count_visits, trace)
    cols = {"condition": "run_gridworld", "rep": np.arange(n)}
    cols.update(conditions or {})
    return _finish([world], world_of_run, n_eps_run, cols, method, alpha_r, gamma_r, eps_r, batch, snapshot_every)


def run_conditions(
    conditions: Sequence[Condition],
    n_runs: int,
    seed: int,
    *,
    method: str = "q",
    unseen: str = "greedy",
    snapshot_every: int | None = None,
    count_visits: bool = False,
    trace: bool = False,
    count_undo: bool = False,
) -> GridworldResult:
    """Run ``n_runs`` seeded runs of every condition, all in one batch (worlds may differ).

    Putting a whole study in one batch means its wall time is set by its slowest run, not
    by the sum over conditions. Run ``i`` of a condition uses
    ``run_seed_sequences(seed, n_runs, condition=key)[i]``, so a condition's numbers do
    not depend on which other conditions share the batch. The frame gets the columns
    ``condition`` (the name), ``rep`` (run number within the condition) and the
    condition's ``columns``. ``count_undo=True`` adds ``undo_moves``: steps per episode
    that undo the previous translation (forward after backward, strafe left after strafe
    right, and the reverse), the thesis' "shuttling" in front of a goal.
    """
    check_bool("count_undo", count_undo)
    n_runs = check_int("n_runs", n_runs, min_value=1)
    check_int("seed", seed, min_value=0)
    _check_options(method, unseen, count_visits, trace)
    if not conditions:
        raise ValueError("conditions must hold at least one Condition; got none")
    names = [c.name for c in conditions]
    if len(set(names)) != len(names):
        raise ValueError(f"conditions must have distinct names; got {names}")
    worlds: list[GridWorld] = []
    index: dict = {}
    world_of_cond = []
    for c in conditions:
        wkey = repr(c.params)  # repr, not hash: params given with lists are fine too
        if wkey not in index:
            index[wkey] = len(worlds)
            worlds.append(GridWorld(c.params))
        world_of_cond.append(index[wkey])
        check_int("n_episodes", c.n_episodes, min_value=1)
        for name in ("alpha", "gamma", "epsilon"):
            check_probability(name, getattr(c, name))
    keys = [i if c.key is None else check_int("key", c.key, min_value=0) for i, c in enumerate(conditions)]
    if len(set(keys)) != len(keys):
        raise ValueError(f"conditions must have distinct seed keys; got {keys}")
    rep = np.tile(np.arange(n_runs), len(conditions))
    ci = np.repeat(np.arange(len(conditions)), n_runs)
    seed_seqs = [ss for k in keys for ss in run_seed_sequences(seed, n_runs, k)]
    world_of_run = np.array(world_of_cond)[ci]
    n_eps_run = np.array([c.n_episodes for c in conditions])[ci]
    if snapshot_every is not None:
        check_int("snapshot_every", snapshot_every, min_value=1, max_value=int(n_eps_run.max()))
    alpha_r = np.array([c.alpha for c in conditions], dtype=float)[ci]
    gamma_r = np.array([c.gamma for c in conditions], dtype=float)[ci]
    eps_r = np.array([c.epsilon for c in conditions], dtype=float)[ci]
    batch = _run_batch(worlds, world_of_run, n_eps_run, seed_seqs, alpha_r, gamma_r, eps_r, method, unseen,
                       snapshot_every, count_visits, trace, count_undo)
    cols = {"condition": np.array(names)[ci], "rep": rep}
    extra = sorted({k for c in conditions for k in c.columns})
    for k in extra:
        cols[k] = np.array([c.columns.get(k) for c in conditions], dtype=object)[ci]
    return _finish(worlds, world_of_run, n_eps_run, cols, method, alpha_r, gamma_r, eps_r, batch, snapshot_every)


def episode_blocks(frame: pd.DataFrame, block: int = 20, value: str = "steps", by: Sequence[str] = ()) -> pd.DataFrame:
    """Mean of ``value`` over consecutive blocks of ``block`` episodes, per run (and ``by`` columns).

    Returns a tidy frame with columns ``by..., run, block, value, episode_end``
    (``episode_end`` = episodes completed at the end of the block; :func:`visrl.analysis.blocks.block_means`).
    """
    out = blocks.block_means(frame, value, block, by).sort_values([*by, "run", "block"], kind="stable")
    return out.rename(columns={"episode": "episode_end"})[[*by, "run", "block", value, "episode_end"]].reset_index(drop=True)


def last_episodes(frame: pd.DataFrame, n_last: int) -> pd.DataFrame:
    """Rows of each run's last ``n_last`` episodes (:func:`visrl.analysis.blocks.final_block` per run)."""
    check_int("n_last", n_last, min_value=1)
    return blocks.final_block(frame, block=n_last, by=["run"])


def performance(frame: pd.DataFrame, first_episode: int, value: str = "steps", by: Sequence[str] = ("condition",)) -> pd.DataFrame:
    """Per run, the mean of ``value`` over its episodes numbered ``first_episode`` and later (from 0)."""
    check_int("first_episode", first_episode, min_value=0)
    sub = frame[frame["episode"] >= first_episode]
    keep = [c for c in by if c in sub.columns]
    return blocks.run_means(sub, value, keep).rename(columns={value: "perf"})


def policy_change(result: GridworldResult, runs: Sequence[int], visited: int = 0) -> pd.DataFrame:
    """Share of cells whose North-facing greedy action changed between consecutive snapshots.

    Only cells whose state had been seen at both snapshots count. Columns: run, episode
    (the later snapshot), changed.
    """
    rows = []
    for run in runs:
        world = result.world_of(run)
        n = world.size
        cfg = np.array([world.config_id(r, c, 0, visited) for r in range(1, n + 1) for c in range(1, n + 1)])
        sid = world.state_of_config[cfg]
        greedy, seen = result.snapshot_policies(run)
        for k in range(1, len(greedy)):
            both = seen[k - 1, sid] & seen[k, sid]
            if both.any():
                changed = float(np.mean(greedy[k - 1, sid][both] != greedy[k, sid][both]))
            else:
                changed = np.nan
            rows.append((run, int(result.snapshot_episodes[k]), changed))
    return pd.DataFrame(rows, columns=["run", "episode", "changed"])


def greedy_rollout(world: GridWorld, q: np.ndarray, max_steps: int = 500) -> dict:
    """Follow the pure greedy policy of a Q table (no learning) from the fixed start.

    Returns ``steps``, ``success`` and ``shuttle``: the share of steps that undo the previous
    one (a forward right after a backward or the reverse), which measures the thesis'
    "shuttling in front of a goal".
    """
    check_int("max_steps", max_steps, min_value=1)
    c = int(world.start_configs[0])
    prev, undo, steps, done = -1, 0, 0, False
    for steps in range(1, max_steps + 1):
        a = int(np.argmax(q[world.state_of_config[c]]))
        undo += (a, prev) in ((0, 3), (3, 0))
        done = bool(world.terminal[c, a])
        c, prev = int(world.next_config[c, a]), a
        if done:
            break
    return {"steps": steps, "success": done, "shuttle": undo / steps}


def steps_to_final(frame: pd.DataFrame, block: int = 20, tolerance: float = 0.1) -> pd.DataFrame:
    """Per run, total steps taken until its block mean first came within ``tolerance`` of its last block's mean.

    A block counts when its mean steps is at most ``(1 + tolerance)`` times the mean of the
    run's last complete block (:func:`visrl.analysis.blocks.block_means`, partial blocks
    dropped). Columns: run, episodes_to_final, steps_to_final.
    """
    means = blocks.block_means(frame, "steps", block, complete=True)
    sums = blocks.block_means(frame, "steps", block, complete=True, stat="sum")
    rows = []
    for run, g in means.groupby("run", sort=False):
        m = g["steps"].to_numpy()
        k = int(np.argmax(m <= (1 + tolerance) * m[-1]))
        total = sums.loc[sums["run"] == run, "steps"].to_numpy()[: k + 1].sum()
        rows.append((run, int(g["episode"].iloc[k]), int(total)))
    return pd.DataFrame(rows, columns=["run", "episodes_to_final", "steps_to_final"])


def bench(quick: bool) -> dict[str, float]:
    """Learning throughput of this engine and of the pure-Python reference (see visrl.gridworld.reference.bench)."""
    from visrl.gridworld.reference import bench as _bench

    return _bench(quick)
