"""Batched gridworld learning: many independent runs, one compiled episode loop.

Each run has its own agent stream (the learner's epsilon-greedy draws), its own env
stream (random starts) and its own episodes. Runs share nothing but the read-only tables
of :class:`visrl.gridworld.world.GridWorld`, so the engine trains them one after another
in a numba-compiled loop (:func:`_train_runs`, ``cache=True``: compiled once per machine
and loaded from numba's on-disk cache afterwards). A step is a few table look-ups, the
epsilon-greedy choice and the TD update of :class:`visrl.learning.learner.BatchedQLearner`,
written out for one run with the same float operations.

Per-run ``alpha``, ``gamma`` and ``epsilon`` let a whole sensitivity sweep run as one batch;
runs of different worlds can share a batch too (their tables are laid side by side).

Every run does exactly what :class:`visrl.gridworld.world.GridWorldEnv` plus a one-run
:class:`BatchedQLearner` would do with the same seeds (tests/test_gridworld.py checks
trajectories and Q-tables, and against :mod:`visrl.gridworld.reference`): the run's
``SeedSequence`` is split with :func:`visrl.core.seeding.split_run_seed` into (agent, env)
streams. The env stream's Generator is :func:`visrl.gridworld.world.env_rng` (what
``GridWorldEnv.reset(seed=env_ss)`` builds); every episode's start is drawn from it in order
before the loop. The agent stream's uniforms (two per decision, as in
:class:`visrl.core.seeding.UniformStreams`) are handed to the loop in blocks read from the
run's own Generator, so they are the same numbers. The episode loop is: Q-learning
``a = select(s)``, step, ``update``; SARSA selects the next action before the update (also on
a truncated last step, then discards it).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numba
import numpy as np
import pandas as pd

from visrl.analysis import blocks
from visrl.analysis.cluster import map_chunks, n_workers, resolve_client, run_chunks_of
from visrl.core.seeding import make_rng, run_seed_sequences, split_run_seed
from visrl.core.validation import check_bool, check_choice, check_int, check_probability, check_sweep
from visrl.gridworld.world import GridWorld, GridWorldParams, env_rng
from visrl.learning.learner import (
    METHODS,
    TIE_RULES,
    UNSEEN_RULES,
    EpisodeLog,
    per_run_probabilities,
)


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
    seed_key: int | None = None
    """Seed key: runs use ``run_seed_sequences(seed, n_runs, condition=seed_key)``; None = position in the list."""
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
    run_condition: np.ndarray | None = None
    """Condition name of every batch slot (run_conditions; slots are condition-major)."""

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
        """Batch slots of a condition's runs, in run order (the index the per-run methods take)."""
        if self.run_condition is not None:
            return np.flatnonzero(self.run_condition == condition)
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


# -- the compiled episode loop ----------------------------------------------------------------
# Resumable state of the run in progress (int and float slots), so that the loop can return
# to Python for more of the run's uniforms (or trace room) and carry on where it stopped.
_RUN, _UPOS, _BUFRUN, _STARTED, _CFG, _CUR_A, _STEPS, _PREV_A, _UNDO, _NSEEN, _TPOS = range(11)
_N_ISTATE = 11
_RET, _DQ = range(2)
_DONE, _NEED_UNIFORMS, _NEED_TRACE = range(3)
#: uniforms one loop iteration may use at most (SARSA: next action, then the new episode's first)
_MAX_UNIFORMS_PER_STEP = 4
#: length of the buffer of one run's uniforms (refilled from the run's Generator when it runs low)
_UNIFORM_BLOCK = 1 << 16


@numba.njit(cache=True, inline="always")
def _select(q, seen, touched, s, n_avail, epsilon, unseen_random, u1, u2, ties_random=False):
    """Epsilon-greedy action of one run in state ``s`` (the rule of BatchedQLearner.select).

    Greedy: lowest index among the maxima over the ``n_avail`` available actions (with
    ``ties_random``: the ``k``-th of the tied maxima, ``k = int(u1 / epsilon * n_ties)``, which
    is uniform because ``u1 / epsilon`` is uniform in [0, 1) once ``u1 < epsilon``; no extra
    draws, so the run's other numbers do not move); random:
    ``min(int(u2 * n_avail), n_avail - 1)``; greedy when ``u1 < epsilon`` (and, with the
    "random" unseen rule, the state's row was updated before). Marks ``s`` seen; returns
    (action, 1 if ``s`` was newly seen else 0).
    """
    best = 0
    bq = q[s, 0]
    for j in range(1, n_avail):
        if q[s, j] > bq:
            bq = q[s, j]
            best = j
    rnd = min(int(u2 * n_avail), n_avail - 1)
    take_greedy = u1 < epsilon
    if ties_random and take_greedy:
        n_ties = 0
        for j in range(n_avail):
            if q[s, j] == bq:
                n_ties += 1
        if n_ties > 1:
            k = min(int(u1 / epsilon * n_ties), n_ties - 1)
            for j in range(n_avail):
                if q[s, j] == bq:
                    if k == 0:
                        best = j
                        break
                    k -= 1
    if unseen_random and not touched[s]:
        take_greedy = False
    new = 0
    if not seen[s]:
        seen[s] = True
        new = 1
    return (best if take_greedy else rnd), new


@numba.njit(cache=True)
def _train_runs(
    ist,
    fst,
    ubuf,
    nxt,
    rew,
    term,
    soc,
    cfg_off,
    starts,
    world_of_run,
    nact_run,
    n_eps_run,
    max_steps_run,
    alpha_r,
    gamma_r,
    eps_r,
    sarsa,
    unseen_random,
    ties_random,
    Q,
    seen,
    touched,
    log_steps,
    log_dq,
    log_ret,
    log_nstates,
    log_success,
    log_episode,
    count_visits,
    visits,
    snapshot_every,
    snaps,
    snap_seen,
    count_undo,
    undo_tab,
    undo_log,
    trace,
    tr_run,
    tr_cfg,
    tr_a,
    tr_r,
):
    """Train the runs one after another, from ``ist[_RUN]`` on; the whole engine (one implementation).

    A run's episodes follow its pre-drawn start configurations ``starts[run]``; its agent
    uniforms are read from ``ubuf`` (its own stream, filled by the caller), two per
    decision. Returns ``_DONE``, or ``_NEED_UNIFORMS`` / ``_NEED_TRACE`` after saving the
    state of the run in progress into ``ist`` / ``fst`` (the caller refills and calls again).
    """
    n_runs = world_of_run.shape[0]
    nbuf = ubuf.shape[0]
    n_states = Q.shape[1]
    n_act = Q.shape[2]
    tcap = tr_run.shape[0]
    run = ist[_RUN]
    while run < n_runs:
        if ist[_BUFRUN] != run:
            return _NEED_UNIFORMS
        upos = ist[_UPOS]
        tpos = ist[_TPOS]
        q, sn, tc = Q[run], seen[run], touched[run]
        na = nact_run[run]
        eps, alpha, gamma = eps_r[run], alpha_r[run], gamma_r[run]
        n_eps, max_steps = n_eps_run[run], max_steps_run[run]
        off = cfg_off[world_of_run[run]]
        ep = log_episode[run]
        if ist[_STARTED] == 0:
            cfg = starts[run, 0]
            cur_a, steps, prev_a, undo, nseen = 0, 0, n_act, 0, 0
            ret, dq = 0.0, 0.0
            if sarsa:  # a fresh buffer holds at least _MAX_UNIFORMS_PER_STEP numbers
                cur_a, new = _select(
                    q, sn, tc, soc[cfg], na, eps, unseen_random, ubuf[upos], ubuf[upos + 1], ties_random
                )
                upos += 2
                nseen += new
        else:
            cfg, cur_a, steps, prev_a = ist[_CFG], ist[_CUR_A], ist[_STEPS], ist[_PREV_A]
            undo, nseen = ist[_UNDO], ist[_NSEEN]
            ret, dq = fst[_RET], fst[_DQ]
        while ep < n_eps:
            status = _DONE
            if upos + _MAX_UNIFORMS_PER_STEP > nbuf:
                status = _NEED_UNIFORMS
            elif trace and tpos >= tcap:
                status = _NEED_TRACE
            if status != _DONE:
                ist[_UPOS], ist[_TPOS], ist[_STARTED] = upos, tpos, 1
                ist[_CFG], ist[_CUR_A], ist[_STEPS], ist[_PREV_A] = cfg, cur_a, steps, prev_a
                ist[_UNDO], ist[_NSEEN] = undo, nseen
                fst[_RET], fst[_DQ] = ret, dq
                return status
            c = cfg
            s = soc[c]
            if count_visits:
                visits[run, c] += 1
            if sarsa:
                a = cur_a
            else:
                a, new = _select(q, sn, tc, s, na, eps, unseen_random, ubuf[upos], ubuf[upos + 1], ties_random)
                upos += 2
                nseen += new
            nc = nxt[c, a]
            r = rew[c, a]
            t = term[c, a]
            s2 = soc[nc]
            a2 = 0
            if sarsa and not t:
                a2, new = _select(q, sn, tc, s2, na, eps, unseen_random, ubuf[upos], ubuf[upos + 1], ties_random)
                upos += 2
                nseen += new
            # the TD update (BatchedQLearner.update, same float operations)
            if t:
                boot = 0.0
            elif sarsa:
                boot = q[s2, a2]
            else:
                boot = q[s2, 0]
                for j in range(1, na):
                    boot = max(boot, q[s2, j])
            delta = alpha * (r + gamma * boot - q[s, a])
            q[s, a] += delta
            tc[s] = True
            if not sn[s]:
                sn[s] = True
                nseen += 1
            if not sn[s2]:
                sn[s2] = True
                nseen += 1
            steps += 1
            ret += r
            dq += abs(delta)
            if count_undo:
                undo += undo_tab[prev_a, a]
                prev_a = a
            if trace:
                tr_run[tpos], tr_cfg[tpos], tr_a[tpos], tr_r[tpos] = run, c - off, a, r
                tpos += 1
            cfg = nc
            cur_a = a2
            if t or steps >= max_steps:
                log_steps[run, ep] = steps
                log_dq[run, ep] = dq
                log_ret[run, ep] = ret
                log_nstates[run, ep] = nseen
                log_success[run, ep] = t
                if count_undo:
                    undo_log[run, ep] = undo
                    undo, prev_a = 0, n_act
                ep += 1
                log_episode[run] = ep
                steps, ret, dq = 0, 0.0, 0.0
                if snapshot_every > 0 and ep % snapshot_every == 0:
                    k = ep // snapshot_every - 1
                    for st in range(n_states):
                        best = 0
                        bq = q[st, 0]
                        for j in range(1, na):
                            if q[st, j] > bq:
                                bq = q[st, j]
                                best = j
                        snaps[run, k, st] = best
                        snap_seen[run, k, st] = sn[st]
                if ep < n_eps:
                    cfg = starts[run, ep]
                    if sarsa:
                        cur_a, new = _select(
                            q, sn, tc, soc[cfg], na, eps, unseen_random, ubuf[upos], ubuf[upos + 1], ties_random
                        )
                        upos += 2
                        nseen += new
        ist[_UPOS], ist[_TPOS], ist[_STARTED] = upos, tpos, 0
        run += 1
        ist[_RUN] = run
    return _DONE


@dataclass
class _Tables:
    """Q, seen and touched of every run after training (what BatchedQLearner would hold)."""

    Q: np.ndarray
    seen: np.ndarray
    touched: np.ndarray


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
    ties: str = "lowest",
) -> tuple:
    """The engine proper (see the module docstring); returns the log, Q tables and extras.

    Builds the batch's tables and each run's pre-drawn starts, then hands everything to the
    compiled loop :func:`_train_runs`, feeding it each run's agent uniforms in blocks.
    """
    n = len(seed_seqs)
    cfg_off = np.cumsum([0] + [w.n_configs for w in worlds]).astype(np.int64)
    st_off = np.cumsum([0] + [w.n_states for w in worlds]).astype(np.int64)
    n_act = max(w.n_actions for w in worlds)
    # all worlds side by side in one table; actions a world lacks stay put (they are never chosen)
    nxt = np.concatenate(
        [
            np.pad(w.next_config + cfg_off[k], ((0, 0), (0, n_act - w.n_actions)), mode="edge")
            for k, w in enumerate(worlds)
        ]
    )
    for k, w in enumerate(worlds):
        nxt[cfg_off[k] : cfg_off[k + 1], w.n_actions :] = np.arange(cfg_off[k], cfg_off[k + 1])[:, None]
    rew = np.concatenate([np.pad(w.reward, ((0, 0), (0, n_act - w.n_actions))) for w in worlds])
    term = np.concatenate([np.pad(w.terminal, ((0, 0), (0, n_act - w.n_actions))) for w in worlds])
    soc = np.concatenate([w.state_of_config + st_off[k] for k, w in enumerate(worlds)]).astype(np.int64)
    world_of_run = np.ascontiguousarray(world_of_run, dtype=np.int64)
    n_eps_run = np.ascontiguousarray(n_eps_run, dtype=np.int64)
    max_eps = int(n_eps_run.max())
    max_steps_run = np.array([worlds[k].params.max_steps for k in world_of_run], dtype=np.int64)
    nact_run = np.array([worlds[k].n_actions for k in world_of_run], dtype=np.int64)

    streams = [split_run_seed(ss) for ss in seed_seqs]
    agent_rngs = [make_rng(a) for a, _ in streams]
    # every episode's start, drawn in order from the run's env stream (as GridWorldEnv.reset does)
    starts = np.zeros((n, max_eps), dtype=np.int64)
    for run, (_, env_ss) in enumerate(streams):
        w, k = worlds[world_of_run[run]], world_of_run[run]
        if len(w.start_configs) == 1:
            starts[run] = w.start_configs[0] + cfg_off[k]
        else:
            rng = env_rng(env_ss)
            starts[run, : n_eps_run[run]] = [w.draw_start(rng) + cfg_off[k] for _ in range(n_eps_run[run])]

    n_states = int(st_off[-1])
    Q = np.zeros((n, n_states, n_act))
    seen = np.zeros((n, n_states), dtype=bool)
    touched = np.zeros((n, n_states), dtype=bool)
    log = EpisodeLog(n, max_eps)
    visits = np.zeros((n, int(cfg_off[-1])) if count_visits else (1, 1), dtype=np.int64)
    n_snap = max_eps // snapshot_every if snapshot_every is not None else 0
    snap_shape = (n, n_snap, n_states) if snapshot_every is not None else (1, 1, 1)
    snaps = np.zeros(snap_shape, dtype=np.int8)
    snap_seen = np.zeros(snap_shape, dtype=bool)
    # undo[prev, a]: a translation straight back (fwd/back, strafe left/right); row n_act = no previous
    undo = np.zeros((n_act + 1, n_act), dtype=np.int64)
    for x, y in [(0, 3), (3, 0), (4, 5), (5, 4)]:
        if x < n_act and y < n_act:
            undo[x, y] = 1
    undo_log = np.zeros((n, max_eps) if count_undo else (1, 1), dtype=np.int64)
    tcap = 4096 if trace else 1
    tr = [
        np.zeros(tcap, dtype=np.int64),
        np.zeros(tcap, dtype=np.int64),
        np.zeros(tcap, dtype=np.int64),
        np.zeros(tcap),
    ]

    chunk = _UNIFORM_BLOCK
    ubuf = np.empty(chunk)
    ist = np.zeros(_N_ISTATE, dtype=np.int64)
    ist[_BUFRUN] = -1
    fst = np.zeros(2)
    while True:
        status = _train_runs(
            ist,
            fst,
            ubuf,
            nxt,
            rew,
            term,
            soc,
            cfg_off,
            starts,
            world_of_run,
            nact_run,
            n_eps_run,
            max_steps_run,
            alpha_r,
            gamma_r,
            eps_r,
            method == "sarsa",
            unseen == "random",
            ties == "random",
            Q,
            seen,
            touched,
            log.steps,
            log.sum_abs_dq,
            log.returns,
            log.n_states,
            log.success,
            log.episode,
            count_visits,
            visits,
            0 if snapshot_every is None else snapshot_every,
            snaps,
            snap_seen,
            count_undo,
            undo,
            undo_log,
            trace,
            *tr,
        )
        if status == _DONE:
            break
        if status == _NEED_TRACE:
            tr = [np.concatenate([x, np.zeros_like(x)]) for x in tr]
            continue
        run, pos = int(ist[_RUN]), int(ist[_UPOS])
        if ist[_BUFRUN] != run:  # a new run: its stream from the start
            ubuf[:] = agent_rngs[run].random(chunk)
            ist[_BUFRUN] = run
        else:  # keep the unread tail, top up with the stream's next numbers
            rest = chunk - pos
            ubuf[:rest] = ubuf[pos:]
            ubuf[rest:] = agent_rngs[run].random(pos)
        ist[_UPOS] = 0

    traj = None
    if trace:
        used = int(ist[_TPOS])
        tr_run, tr_cfg, tr_a, tr_r = (x[:used] for x in tr)
        traj = [[] for _ in range(n)]
        for run, c, a, r in zip(tr_run.tolist(), tr_cfg.tolist(), tr_a.tolist(), tr_r.tolist()):
            traj[run].append((c, a, r))
    return (
        _Tables(Q, seen, touched),
        log,
        cfg_off,
        st_off,
        visits if count_visits else None,
        snaps if snapshot_every is not None else None,
        snap_seen if snapshot_every is not None else None,
        traj,
        undo_log if count_undo else None,
    )


def _finish(worlds, world_of_run, n_eps_run, cond_cols, method, alpha_r, gamma_r, eps_r, batch, snapshot_every):
    tables, log, cfg_off, st_off, visits, snaps, snap_seen, traj, undo_log = batch
    cols = {
        name: np.array([_world_columns(worlds[k])[name] for k in world_of_run]) for name in _world_columns(worlds[0])
    }
    cols.update({"method": method, "alpha": alpha_r, "gamma": gamma_r, "epsilon": eps_r})
    cols.update(cond_cols)
    frame = log.to_frame(**cols)
    if undo_log is not None:
        frame["undo_moves"] = undo_log.ravel()  # same (run, episode) order as to_frame
    if np.any(n_eps_run != n_eps_run.max()):
        frame = frame[frame["episode"].to_numpy() < n_eps_run[frame["run"].to_numpy()]].reset_index(drop=True)
    return _result(
        frame,
        worlds,
        world_of_run,
        st_off,
        cfg_off,
        tables.Q,
        tables.seen,
        visits,
        traj,
        snapshot_every,
        snaps,
        snap_seen,
    )


def _result(frame, worlds, world_of_run, st_off, cfg_off, Q, seen, visits, traj, snapshot_every, snaps, snap_seen):
    """A :class:`GridworldResult` from a batch's (or the assembled chunks') frame and per-slot arrays."""
    res = GridworldResult(
        frame=frame,
        worlds=worlds,
        world_of_run=world_of_run,
        state_offset=st_off,
        config_offset=cfg_off,
        Q=Q,
        seen=seen,
        config_visits=visits,
        trajectories=traj,
    )
    if snapshot_every is not None:
        res.snapshot_episodes = snapshot_every * np.arange(1, snaps.shape[1] + 1)
        res.snapshots, res.snapshot_seen = snaps, snap_seen
    return res


def _check_options(method, unseen, count_visits, trace, ties="lowest"):
    check_choice("ties", ties, TIE_RULES)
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
    ties: str = "lowest",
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
        "q" (Q-learning) or "sarsa", and the unseen-state rule "greedy" or "random", as in
        :class:`visrl.learning.learner.BatchedQLearner`.
    snapshot_every:
        Record every run's greedy policy after every ``k`` of its episodes.
    count_visits:
        Count the configurations each run stands in (for occupancy maps).
    trace:
        Keep every step (slow; for tests on tiny budgets).
    ties:
        Greedy tie-breaking: "lowest" action index (default) or "random" among the tied maxima.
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
    _check_options(method, unseen, count_visits, trace, ties)
    alpha_r, gamma_r, eps_r = (
        per_run_probabilities(k, v, n) for k, v in (("alpha", alpha), ("gamma", gamma), ("epsilon", epsilon))
    )
    if snapshot_every is not None:
        check_int("snapshot_every", snapshot_every, min_value=1, max_value=n_episodes)
    world_of_run = np.zeros(n, dtype=np.int64)
    n_eps_run = np.full(n, n_episodes)
    batch = _run_batch(
        [world],
        world_of_run,
        n_eps_run,
        seed_seqs,
        alpha_r,
        gamma_r,
        eps_r,
        method,
        unseen,
        snapshot_every,
        count_visits,
        trace,
        ties=ties,
    )
    cols = {"condition": "run_gridworld", "rep": np.arange(n)}
    cols.update(conditions or {})
    return _finish([world], world_of_run, n_eps_run, cols, method, alpha_r, gamma_r, eps_r, batch, snapshot_every)


def run_conditions(
    conditions: Sequence[Condition],
    n_runs: int,
    seed: int = 0,
    *,
    method: str = "q",
    unseen: str = "greedy",
    snapshot_every: int | None = None,
    count_visits: bool = False,
    trace: bool = False,
    count_undo: bool = False,
    ties: str = "lowest",
    client=None,
    chunk_runs: int | None = None,
) -> GridworldResult:
    """Run ``n_runs`` seeded runs of every condition, all in one batch (worlds may differ).

    The convention shared with :func:`visrl.analysis.experiments.run_conditions`: arguments
    ``(conditions, n_runs, seed=0, *, ..., client=None, chunk_runs=None)``; run ``i`` of a
    condition with seed key ``k`` (its ``seed_key``, default its position in the list) uses
    ``run_seed_sequences(seed, n_runs, k)[i]``, so a condition's numbers do not depend on which
    other conditions share the batch; the frame has one row per (condition, run, episode):
    ``run`` (0..n_runs-1 within its condition), ``episode``, the metrics, then the condition
    columns (world, learning parameters, ``condition`` = the name, the condition's
    ``columns``). The result's per-run arrays (``Q``, ``q_table(slot)``, ...) are indexed by
    batch slot, condition-major: ``runs_of(name)[i]`` is the slot of run ``i``.

    Putting a whole study in one batch means its wall time is set by its slowest run, not by
    the sum over conditions: that is the in-process default. With a ``client`` (a
    ``dask.distributed.Client``; None uses :func:`visrl.analysis.cluster.get_client`, i.e.
    ``$VISRL_DASK_SCHEDULER`` or in-process) or ``chunk_runs``, the runs are cut into chunks
    (one condition x ``chunk_runs`` runs) and assembled in canonical order: bit-identical.
    ``count_undo=True`` adds ``undo_moves``: steps per episode that undo the previous
    translation (forward after backward, strafe left after strafe right, and the reverse), the
    thesis' "shuttling" in front of a goal. ``ties``: greedy tie-breaking, "lowest" index
    (default) or "random" (an ablation of docs/method.md §6.1's rule).
    """
    check_bool("count_undo", count_undo)
    n_runs = check_sweep(n_runs, seed, chunk_runs)
    _check_options(method, unseen, count_visits, trace, ties)
    conditions = list(conditions)
    if not conditions:
        raise ValueError("conditions must hold at least one Condition; got none")
    names = [c.name for c in conditions]
    if len(set(names)) != len(names):
        raise ValueError(f"conditions must have distinct names; got {names}")
    for c in conditions:
        check_int("n_episodes", c.n_episodes, min_value=1)
        for name in ("alpha", "gamma", "epsilon"):
            check_probability(name, getattr(c, name))
    keys = [
        i if c.seed_key is None else check_int("seed_key", c.seed_key, min_value=0) for i, c in enumerate(conditions)
    ]
    if len(set(keys)) != len(keys):
        raise ValueError(f"conditions must have distinct seed keys; got {keys}")
    if snapshot_every is not None:
        check_int("snapshot_every", snapshot_every, min_value=1, max_value=max(c.n_episodes for c in conditions))
    extra = sorted({k for c in conditions for k in c.columns})
    options = (method, unseen, snapshot_every, count_visits, trace, count_undo, extra, ties)
    client = resolve_client(client)
    if client is None and chunk_runs is None:
        chunks = [(conditions, keys, n_runs, seed, None, options)]
    else:
        ranges = run_chunks_of(n_runs, chunk_runs, len(conditions), n_workers(client))
        chunks = [([c], [k], n_runs, seed, list(r), options) for c, k in zip(conditions, keys) for r in ranges]
    units = [len(ch[0]) * (n_runs if ch[4] is None else len(ch[4])) for ch in chunks]
    parts = map_chunks(
        gridworld_chunk,
        chunks,
        client=client,
        desc="gridworld runs",
        units=units,
        unit="runs",
        steps_of=lambda p: p["agent_steps"],
    )
    if len(parts) == 1 and chunks[0][4] is None:
        res = parts[0]["result"]
    else:
        res = _assemble_gridworld(conditions, n_runs, snapshot_every, chunks, parts)
    res.run_condition = np.repeat(np.array(names, dtype=object), n_runs)
    return res


def _distinct_worlds(conditions) -> tuple[list[GridWorld], list[int]]:
    """One :class:`GridWorld` per distinct ``params`` among the conditions, and each condition's index into them."""
    worlds: list[GridWorld] = []
    index: dict = {}
    world_of_cond = []
    for c in conditions:
        wkey = repr(c.params)  # repr, not hash: params given with lists are fine too
        if wkey not in index:
            index[wkey] = len(worlds)
            worlds.append(GridWorld(c.params))
        world_of_cond.append(index[wkey])
    return worlds, world_of_cond


def gridworld_chunk(conditions, keys, n_runs, seed, run_ids, options) -> dict:
    """One chunk of :func:`run_conditions`: ``run_ids`` of ``n_runs`` (None: all) of every listed
    condition in one batch. Module-level and pure so Dask workers can import and rerun it;
    returns the frame (``run`` = run within its condition) and the batch's per-slot arrays."""
    method, unseen, snapshot_every, count_visits, trace, count_undo, extra, ties = options
    ids = np.arange(n_runs) if run_ids is None else np.asarray(run_ids, dtype=np.int64)
    m = ids.size
    worlds, world_of_cond = _distinct_worlds(conditions)
    rep = np.tile(ids, len(conditions))
    ci = np.repeat(np.arange(len(conditions)), m)
    seed_seqs = []
    for k in keys:
        seqs = run_seed_sequences(seed, n_runs, k)
        seed_seqs += [seqs[r] for r in ids]
    world_of_run = np.array(world_of_cond)[ci]
    n_eps_run = np.array([c.n_episodes for c in conditions])[ci]
    alpha_r = np.array([c.alpha for c in conditions], dtype=float)[ci]
    gamma_r = np.array([c.gamma for c in conditions], dtype=float)[ci]
    eps_r = np.array([c.epsilon for c in conditions], dtype=float)[ci]
    batch = _run_batch(
        worlds,
        world_of_run,
        n_eps_run,
        seed_seqs,
        alpha_r,
        gamma_r,
        eps_r,
        method,
        unseen,
        snapshot_every,
        count_visits,
        trace,
        count_undo,
        ties,
    )
    cols = {"condition": np.array([c.name for c in conditions])[ci]}
    for k in extra:
        cols[k] = np.array([c.columns.get(k) for c in conditions], dtype=object)[ci]
    res = _finish(worlds, world_of_run, n_eps_run, cols, method, alpha_r, gamma_r, eps_r, batch, snapshot_every)
    res.frame["run"] = rep[res.frame["run"].to_numpy()]  # slot -> run within its condition
    return {"result": res, "agent_steps": int(res.frame["steps"].sum())}


def _assemble_gridworld(conditions, n_runs, snapshot_every, chunks, parts) -> GridworldResult:
    """Lay chunk results side by side as one batch of every condition would have (condition-major slots)."""
    worlds, world_of_cond = _distinct_worlds(conditions)
    pos = {c.name: i for i, c in enumerate(conditions)}
    n = len(conditions) * n_runs
    world_of_run = np.repeat(np.array(world_of_cond), n_runs)
    st_off = np.cumsum([0] + [w.n_states for w in worlds])
    cfg_off = np.cumsum([0] + [w.n_configs for w in worlds])
    n_act = max(w.n_actions for w in worlds)
    first = parts[0]["result"]
    Q = np.zeros((n, int(st_off[-1]), n_act), dtype=first.Q.dtype)
    seen = np.zeros((n, int(st_off[-1])), dtype=bool)
    visits = None if first.config_visits is None else np.zeros((n, int(cfg_off[-1])), dtype=first.config_visits.dtype)
    snaps = snap_seen = None
    if snapshot_every is not None:
        n_snap = max(c.n_episodes for c in conditions) // snapshot_every
        snaps = np.zeros((n, n_snap, int(st_off[-1])), dtype=first.snapshots.dtype)
        snap_seen = np.zeros((n, n_snap, int(st_off[-1])), dtype=bool)
    traj = None if first.trajectories is None else [None] * n
    for (conds, _, _, _, ids, _), part in zip(chunks, parts):
        r = part["result"]
        i = pos[conds[0].name]
        k = world_of_cond[i]
        w = worlds[k]
        slots = i * n_runs + np.asarray(ids)
        st = slice(int(st_off[k]), int(st_off[k + 1]))
        Q[slots, st, : w.n_actions] = r.Q
        seen[slots, st] = r.seen
        if visits is not None:
            visits[slots, int(cfg_off[k]) : int(cfg_off[k + 1])] = r.config_visits
        if snaps is not None:
            snaps[slots, : r.snapshots.shape[1], st] = r.snapshots
            snap_seen[slots, : r.snapshots.shape[1], st] = r.snapshot_seen
        if traj is not None:
            for s, t in zip(slots, r.trajectories):
                traj[s] = t
    frame = pd.concat([p["result"].frame for p in parts], ignore_index=True)
    for col in sorted({k for c in conditions for k in c.columns}):
        # a chunk whose conditions lack a column holds only None (object); infer the dtype over all
        # rows again, as one batch's frame does
        frame[col] = frame[col].to_numpy(dtype=object)
    return _result(
        frame, worlds, world_of_run, st_off, cfg_off, Q, seen, visits, traj, snapshot_every, snaps, snap_seen
    )


def episode_blocks(frame: pd.DataFrame, block: int = 20, value: str = "steps", by: Sequence[str] = ()) -> pd.DataFrame:
    """Mean of ``value`` over consecutive blocks of ``block`` episodes, per run (and ``by`` columns).

    Returns a tidy frame with columns ``by..., run, block, value, episode_end``
    (``episode_end`` = episodes completed at the end of the block; :func:`visrl.analysis.blocks.block_means`).
    """
    hidden = [c for c in _run_keys(frame)[:-1] if c not in by]  # a run is (condition, run)
    out = blocks.block_means(frame, value, block, [*by, *hidden])
    out = out.sort_values([*by, *hidden, "run", "block"], kind="stable").rename(columns={"episode": "episode_end"})
    return out[[*by, "run", "block", value, "episode_end"]].reset_index(drop=True)


def last_episodes(frame: pd.DataFrame, n_last: int) -> pd.DataFrame:
    """Rows of each run's last ``n_last`` episodes (:func:`visrl.analysis.blocks.final_block` per run)."""
    check_int("n_last", n_last, min_value=1)
    return blocks.final_block(frame, block=n_last, by=_run_keys(frame))


def _run_keys(frame: pd.DataFrame) -> list[str]:
    """Columns that identify one run: ``run`` is numbered within its condition (run_conditions)."""
    return ["condition", "run"] if "condition" in frame.columns else ["run"]


def performance(
    frame: pd.DataFrame, first_episode: int, value: str = "steps", by: Sequence[str] = ("condition",)
) -> pd.DataFrame:
    """Per run, the mean of ``value`` over its episodes numbered ``first_episode`` and later (from 0)."""
    check_int("first_episode", first_episode, min_value=0)
    sub = frame[frame["episode"] >= first_episode]
    keep = [c for c in by if c in sub.columns]
    hidden = [c for c in _run_keys(sub)[:-1] if c not in keep]  # a run is (condition, run)
    out = blocks.run_means(sub, value, keep + hidden).rename(columns={value: "perf"})
    return out.drop(columns=hidden)[[*keep, "run", "perf"]]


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
    for steps in range(1, max_steps + 1):  # noqa: B007  (steps is the episode's length after the loop)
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
    rows = []
    keys = _run_keys(frame)
    means = blocks.block_means(frame, "steps", block, keys[:-1], complete=True)
    sums = blocks.block_means(frame, "steps", block, keys[:-1], complete=True, stat="sum")
    for _, g in means.groupby(keys, sort=False):
        m = g["steps"].to_numpy()
        k = int(np.argmax(m <= (1 + tolerance) * m[-1]))
        total = sums.loc[g.index, "steps"].to_numpy()[: k + 1].sum()  # same grouping, same row order
        rows.append((g["run"].iloc[0], int(g["episode"].iloc[k]), int(total)))
    return pd.DataFrame(rows, columns=["run", "episodes_to_final", "steps_to_final"])
