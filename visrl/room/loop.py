"""The one batched episode loop of every room training: simulation, noisy camera, emulated flight.

:func:`run_episodes` trains (or flies frozen) ``n_runs`` seeded runs of one or more
conditions of one task at once, in slots (condition-major: slot ``c * n_runs + r`` is run
``r`` of condition ``c``). It repeats, for the slots still running,

    end episodes (log, snapshots, next start pose) -> look (the start's first image)
    -> start rules -> select (epsilon-greedy, or the running option) -> move (the model)
    -> learn (step rules, TD update, episode metrics, recorded steps)

Every stage but the model's is one compiled function of this module, over the state grouped
in the named tuples below. A model whose motion and camera compile (:class:`visrl.room.model.RoomModel`
on the ray caster; :class:`visrl.flight.drones.EmulatedDrones` through :meth:`compiled_driver`) runs
the whole loop in one compiled driver; any other model, or a run with :class:`LoopHooks`, is driven
from Python over the same stages (``model.begin`` / ``model.advance`` take the images).

Semantics (identical to stepping :class:`visrl.room.env.RoomEnv`; tests check it):

- seeds: run ``i`` of a condition with seed key ``k`` is ``run_seed_sequences(seed, n_runs, k)[i]``
  split into (agent stream, env stream) (:func:`run_streams`). The agent stream feeds the learner
  (:mod:`visrl.learning.learner`: two numbers per decision, drawn in the compiled loop, so a run's
  numbers do not depend on its batch or chunk); the env stream draws the random starts, one per
  episode, and its child :data:`visrl.room.rules.DRIFT_STREAM` the drift (two numbers per turn);
- while the option runs, action 3 is repeated without the Q-table and without random numbers;
- every step (option steps included) is one :func:`visrl.learning.learner.update_one`, the max
  over the actions available in s' (the option only where every column is 0); the step limit
  truncates (bootstraps);
- primitive conditions share the 4-action table with action 3 masked out everywhere, the
  same arithmetic as a 3-action learner.
"""

from __future__ import annotations

from collections import namedtuple
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from visrl.core.compiled import load_or_compile
from visrl.core.seeding import counter_uniform, make_rng, run_seed_sequences, split_run_seed, stream_keys
from visrl.learning.learner import EpisodeLog, select_one, update_one
from visrl.room.model import RoomModel
from visrl.room.rules import OPTION, move_one, observe_one, start_one
from visrl.scene import tasks as room
from visrl.vision.cameras.raycast import RaycastCamera, raycast_batch
from visrl.vision.encoder import N_STATES

TRAJECTORY_COLUMNS = tuple("condition run episode step x y heading action reward state goals_visited".split())
"""Columns of the recorded steps (step 0 is the start pose, with action -1)."""

Slots = namedtuple("Slots", "x y h visited s mask option ep steps counter ret dq")
"""Per slot, the running episode: pose, goals visited, state index, choice mask (4), option
running, episode number (>= the slot's episodes: done), steps, numbers drawn from the agent
stream, return and sum of |dQ| so far."""
Plan = namedtuple("Plan", "key n_ep max_steps extended rules eps alpha gamma starts record learn ties")
"""Per slot, fixed for the training: agent-stream key, episodes, step limit, action set and
reward options (:func:`visrl.room.rules.reward_rules`), epsilon per episode, alpha, gamma, start
pose per episode, recorded episodes; and whether to learn and to break greedy ties at random."""
Table = namedtuple("Table", "q touched seen")
"""The Q-tables, rows ``slot * N_STATES + state`` (rows x 4), and the rows updated / observed."""
Log = namedtuple("Log", "steps dq ret n_states success")
"""Per (slot, episode) metrics (the arrays of :class:`visrl.learning.learner.EpisodeLog`)."""
World = namedtuple("World", "goal_bits tracked thresholds channels k kin tables")
"""The task's rules (:func:`visrl.room.rules.observe_one`), the model's
:class:`visrl.room.rules.Kinematics` and the ray-caster tables."""
Step = namedtuple("Step", "runs a x y h hit counts reward s_prev state choice ended n_ended")
"""Scratch of one batched step: the listed slots, their actions, poses after the move (or
start poses), wall hits, image counts, rewards, states before, states (6), a mask row, and the
slots whose episode ended (``n_ended[0]`` of them)."""
Records = namedtuple("Records", "rows pos snap_eps snaps")
"""Recorded steps (``pos[0]`` rows so far; slot, episode, step, x, y, heading, action, reward,
state, goals) and the Q-tables after ``snap_eps`` completed episodes."""


class LoopHooks:
    """Read-only callbacks of :func:`run_episodes` (the default does nothing).

    ``slots`` / ``runs`` are slot indices; ``out`` holds the poses and states of those slots
    (plus the model's extra outputs); ``episode`` and ``steps`` are the slots' episode numbers
    and step counts *before* the event.
    """

    def on_start(self, slots: np.ndarray, episode: np.ndarray, out: dict) -> None:
        """An episode started (its first observation is ``out``)."""

    def on_step(self, runs, episode, steps, actions, states, out: dict) -> None:
        """The slots took ``actions`` in ``states`` and observed ``out``."""

    def on_end(self, slots: np.ndarray, episode: np.ndarray, steps: np.ndarray, success: np.ndarray) -> None:
        """The slots ended an episode after ``steps`` steps (``success``: terminated)."""


def run_streams(seed: int, n_runs: int, keys: Sequence[int], run_ids: Sequence[int] | None = None) -> tuple[list, list]:
    """(agent streams, env streams): one pair per slot, condition-major, for seed keys ``keys``.

    ``run_ids``: only these runs of the ``n_runs`` (a chunk of a sweep), each with its own streams."""
    agent_ss, env_ss = [], []
    for k in keys:
        seqs = run_seed_sequences(seed, n_runs, condition=k)
        for ss in seqs if run_ids is None else [seqs[r] for r in run_ids]:
            a, e = split_run_seed(ss)
            agent_ss.append(a)
            env_ss.append(e)
    return agent_ss, env_ss


@dataclass
class LoopResult:
    """What :func:`run_episodes` returns (per slot)."""

    q: np.ndarray
    """Q-tables (slots, 1080, 4)"""
    log: EpisodeLog
    """per-episode metrics of every slot (up to the longest condition's episodes)"""
    snapshots: dict = field(default_factory=dict)
    """episodes completed -> Q-tables (slots, 1080, 4) at that point (slots that reach it)"""
    trajectories: list = field(default_factory=list)
    """recorded steps, rows of :data:`TRAJECTORY_COLUMNS`"""
    agent_steps: int = 0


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
    ties: str = "lowest",
) -> LoopResult:
    """Run every slot's episodes through ``model`` (see the module docstring).

    ``conditions``: validated :class:`visrl.room.engine.RoomCondition` of one task, ``keys``
    their seed keys; ``streams``: the slots' (agent, env) seed sequences (default
    :func:`run_streams`); ``condition_ids``: the conditions' numbers in the trajectories.
    ``q_init`` (slots, 1080, k): starting Q-tables (a non-zero row counts as updated).
    """
    n_c = len(conditions)
    ids = list(range(n_c)) if condition_ids is None else list(condition_ids)
    R = n_c * n_runs
    agent_ss, env_ss = run_streams(seed, n_runs, keys) if streams is None else streams
    per_slot = lambda name, dtype=np.float64: np.repeat([getattr(c, name) for c in conditions], n_runs).astype(dtype)  # noqa: E731
    n_ep = per_slot("n_episodes", np.int64)
    max_ep = int(n_ep.max())
    eps = np.ones((R, max_ep))
    starts = np.zeros((R, max_ep, 3))
    record = np.zeros((R, max_ep + 1), dtype=np.bool_)
    for ci, c in enumerate(conditions):
        e = c.n_episodes
        eps[ci * n_runs : (ci + 1) * n_runs, :e] = c.epsilons()
        record[
            np.ix_(ci * n_runs + np.asarray(record_runs, dtype=np.int64), [r for r in record_episodes if r <= e])
        ] = True
        for i in range(ci * n_runs, (ci + 1) * n_runs):
            # every start pose in order from the slot's env stream (it draws nothing else)
            if c.start == "fixed":
                starts[i, :e] = model.task.fixed_start
            else:
                starts[i, :e] = np.column_stack(room.random_starts(model.task, make_rng(env_ss[i]), e))
    plan = Plan(
        stream_keys(agent_ss),
        n_ep,
        per_slot("max_steps", np.int64),
        np.array([c.actions == "extended" for c in conditions for _ in range(n_runs)]),
        np.repeat([c.reward_rules() for c in conditions], n_runs, axis=0),
        eps,
        per_slot("alpha"),
        per_slot("gamma"),
        starts,
        record,
        bool(learn),
        ties == "random",
    )
    q = np.zeros((R, N_STATES, 4))
    touched = np.zeros((R, N_STATES), dtype=np.bool_)
    if q_init is not None:
        q[:, :, : q_init.shape[2]] = q_init
        touched[:] = np.any(q != 0.0, axis=2)
    table = Table(q.reshape(R * N_STATES, 4), touched.reshape(-1), np.zeros(R * N_STATES, dtype=np.bool_))
    log = EpisodeLog(R, max_ep)
    lg = Log(log.steps, log.sum_abs_dq, log.returns, log.n_states, log.success)
    # episode -1 and every slot "ended": the first end stage starts episode 0 everywhere
    z = lambda dtype=np.int64, *shape: np.zeros(shape or R, dtype)  # noqa: E731
    f, n, b = np.float64, np.int64, np.bool_
    sl = Slots(z(f), z(f), z(), z(), z(), z(b, R, 4), z(b), np.full(R, -1), z(), z(), z(f), z(f))
    st = Step(
        z(), z(), z(f), z(f), z(), z(b), z(n, R, 3, 2), z(f), z(), z(n, R, 6), z(b, 4), np.arange(R), np.array([R])
    )
    snap_eps = np.array(sorted({int(e) for e in snapshot_episodes}), dtype=np.int64)
    rc = Records(
        np.zeros((max(4096, 4 * R), 10)),
        np.zeros(1, dtype=np.int64),
        snap_eps,
        np.zeros((snap_eps.size, R * N_STATES, 4)),
    )
    model.seed_motion(env_ss)
    camera_tables = model.camera.tables if isinstance(model.camera, RaycastCamera) else _NO_TABLES
    world = World(
        model.all_goals,
        model.tracked_goals,
        model.rule_thresholds,
        model.rule_channels,
        model.rule_constants,
        model.kinematics(),
        camera_tables,
    )
    rows: list = []
    compiled = model.compiled_driver(R, max_ep)
    if compiled is None and type(model) is RoomModel and isinstance(model.camera, RaycastCamera):
        compiled = (drive, ())  # the room's own motion and the ray caster, all compiled
    if compiled is not None and hooks is None:
        driver, motion = compiled
        load_or_compile(driver, sl, plan, table, st, world, lg, rc, motion)
        while not driver(sl, plan, table, st, world, lg, rc, motion):
            _flush(rc, ids, n_runs, rows)  # the recorded steps' buffer is full
    else:
        _drive_in_python(
            model, hooks or LoopHooks(), sl, plan, table, st, world, lg, rc, lambda: _flush(rc, ids, n_runs, rows)
        )
    _flush(rc, ids, n_runs, rows)
    log.episode[:] = np.minimum(sl.ep, n_ep)
    return LoopResult(
        q=q,
        log=log,
        snapshots={int(e): rc.snaps[j].reshape(R, N_STATES, 4) for j, e in enumerate(snap_eps)},
        trajectories=rows,
        agent_steps=int(log.steps.sum()),
    )


_NO_TABLES = RaycastCamera("one_goal", 3, 2).tables  # the ray caster's types, for models that take no ray-cast image


def _drive_in_python(model, hooks, sl, plan, table, st, world, lg, rc, flush) -> None:
    """The loop of :func:`drive` with the model stepped in Python (``model.begin`` /
    ``model.advance`` take the images) and the hooks called between the stages."""
    R = sl.x.shape[0]
    while True:
        if rc.pos[0] + 2 * R > rc.rows.shape[0]:
            flush()
        k = end_stage(sl, plan, table, st, rc)
        if k:
            slots = st.ended[:k].copy()
            x, y, h, counts, extra = model.begin(slots, st.x[:k].copy(), st.y[:k].copy(), st.h[:k].copy())
            st.x[:k], st.y[:k], st.h[:k], st.counts[:k] = x, y, h, counts
            start_stage(sl, plan, st, k, world, rc)
            hooks.on_start(
                slots, sl.ep[slots], {"x": sl.x[slots], "y": sl.y[slots], "h": sl.h[slots], "s": sl.s[slots], **extra}
            )
        n = select_stage(sl, plan, table, st)
        if n == 0:
            return
        runs = st.runs[:n].copy()
        x, y, h, hit, counts, extra = model.advance(runs, sl.x[runs], sl.y[runs], sl.h[runs], st.a[:n].copy())
        st.x[:n], st.y[:n], st.h[:n], st.hit[:n], st.counts[:n] = x, y, h, hit, counts
        m = learn_stage(sl, plan, table, st, n, world, lg, rc)
        ended = st.ended[:m].copy()
        model.end_episodes(ended, sl.ep[ended])
        out = {"x": st.x[:n].copy(), "y": st.y[:n].copy(), "h": st.h[:n].copy(), "reward": st.reward[:n].copy()}
        out.update(s=sl.s[runs], visited=sl.visited[runs], **extra)
        hooks.on_step(runs, sl.ep[runs], sl.steps[runs] - 1, st.a[:n].copy(), st.s_prev[:n].copy(), out)
        if m:
            hooks.on_end(ended, sl.ep[ended], sl.steps[ended], lg.success[ended, sl.ep[ended]])


def _flush(rc, ids, n_runs, rows) -> None:
    """Move the recorded steps out of the compiled buffer (slot -> condition id, run)."""
    for i, e, step, x, y, h, a, rew, s, g in rc.rows[: rc.pos[0]].tolist():
        rows.append(
            (ids[int(i) // n_runs], int(i) % n_runs, int(e), int(step), x, y, int(h), int(a), rew, int(s), int(g))
        )
    rc.pos[0] = 0


# -- the compiled stages -------------------------------------------------------------------
@njit(cache=True)
def end_stage(sl, plan, table, st, rc):
    """The ``st.n_ended[0]`` slots in ``st.ended`` go to their next episode (Q-table snapshots
    taken); those with episodes left are listed again in ``st.ended``, their start poses in
    ``st.x``, ``st.y``, ``st.h``; returns how many."""
    n_states = table.q.shape[0] // sl.x.shape[0]
    k = 0
    for j in range(st.n_ended[0]):
        i = st.ended[j]
        sl.ep[i] += 1
        e = sl.ep[i]
        for t in range(rc.snap_eps.shape[0]):
            if rc.snap_eps[t] == e:  # element by element: a slice copy compiles numba's shape-error messages
                for row in range(i * n_states, (i + 1) * n_states):
                    for b in range(4):
                        rc.snaps[t, row, b] = table.q[row, b]
        if e < plan.n_ep[i]:
            st.ended[k] = i
            st.x[k], st.y[k], st.h[k] = plan.starts[i, e, 0], plan.starts[i, e, 1], int(plan.starts[i, e, 2])
            k += 1
    st.n_ended[0] = 0
    return k


@njit(cache=True)
def start_stage(sl, plan, st, k, world, rc):
    """The first observation of the ``k`` slots in ``st.ended`` (start poses and image counts in ``st``)."""
    for j in range(k):
        i = st.ended[j]
        sl.x[i], sl.y[i], sl.h[i] = st.x[j], st.y[j], st.h[j]
        sl.s[i] = start_one(
            st.counts[j], plan.extended[i], world.thresholds, world.channels, st.state[j], sl.mask[i], st.choice
        )
        sl.visited[i] = 0
        sl.option[i] = False
        sl.steps[i] = 0
        if plan.record[i, sl.ep[i]]:
            _record(rc, i, sl.ep[i], 0, sl.x[i], sl.y[i], sl.h[i], -1, 0.0, sl.s[i], 0)


@njit(cache=True)
def select_stage(sl, plan, table, st):
    """List the running slots in ``st.runs`` and choose their actions (``st.a``): the running
    option, or :func:`visrl.learning.learner.select_one` with the slot's next two agent
    numbers. Returns how many slots run (0: every slot is done)."""
    n_states = table.q.shape[0] // sl.x.shape[0]
    q, touched, seen, mask = table.q, table.touched, table.seen, sl.mask  # out of the loop: fewer reference counts
    n = 0
    for i in range(sl.x.shape[0]):
        if sl.ep[i] < plan.n_ep[i]:
            st.runs[n] = i
            n += 1
    for j in range(n):
        i = st.runs[j]
        st.s_prev[j] = sl.s[i]
        if sl.option[i]:
            st.a[j] = OPTION  # the running option: no Q-table, no random numbers
            continue
        row = i * n_states + sl.s[i]
        c, key = sl.counter[i], plan.key[i]
        u0, u1 = counter_uniform(key, c), counter_uniform(key, c + 1)
        eps = plan.eps[i, sl.ep[i]]
        st.a[j] = select_one(q, row, mask[i], eps, u0, u1, touched[row], plan.ties)
        seen[row] = True
        sl.counter[i] = c + 2
    return n


@njit(cache=True)
def learn_stage(sl, plan, table, st, n, world, lg, rc):
    """The step rules after the move of the ``n`` listed slots (poses and counts in ``st``),
    the TD update, the step's record and, for episodes that end, their metrics (the slots
    listed in ``st.ended``). Returns how many ended."""
    n_states = table.q.shape[0] // sl.x.shape[0]
    w = world
    q, touched, seen = table.q, table.touched, table.seen
    counts, state, choice, mask, th, ch, k = st.counts, st.state, st.choice, sl.mask, w.thresholds, w.channels, w.k
    rules = plan.rules
    m = 0
    for j in range(n):
        i = st.runs[j]
        a = st.a[j]
        g2, _new, s2, r, term, opt = observe_one(
            counts[j],
            w.goal_bits,
            w.tracked,
            sl.visited[i],
            a,
            st.hit[j],
            plan.extended[i],
            rules[i],
            th,
            ch,
            k,
            state[j],
            choice,
            mask[i],
        )
        # sl.mask[i] now holds the state mask of s2 (the max), st.choice the choice mask
        row, row2 = i * n_states + sl.s[i], i * n_states + s2
        dq = 0.0
        if plan.learn:
            dq = update_one(q, row, row2, a, r, term, mask[i], plan.alpha[i], plan.gamma[i], False, 0)
            touched[row], seen[row] = True, True  # seen: an option step's row was not selected
        seen[row2] = True
        for b in range(4):  # an explicit loop: numba's slice assignment costs more than the step
            mask[i, b] = choice[b]
        sl.ret[i] += r
        sl.dq[i] += dq
        st.reward[j] = r
        if plan.record[i, sl.ep[i]]:
            _record(rc, i, sl.ep[i], sl.steps[i] + 1, st.x[j], st.y[j], st.h[j], a, r, s2, g2)
        sl.x[i], sl.y[i], sl.h[i] = st.x[j], st.y[j], st.h[j]
        sl.visited[i], sl.s[i], sl.option[i] = g2, s2, opt
        sl.steps[i] += 1
        if term or sl.steps[i] >= plan.max_steps[i]:
            e = sl.ep[i]
            lg.steps[i, e], lg.dq[i, e], lg.ret[i, e], lg.success[i, e] = sl.steps[i], sl.dq[i], sl.ret[i], term
            lg.n_states[i, e] = seen[i * n_states : (i + 1) * n_states].sum()
            sl.ret[i], sl.dq[i] = 0.0, 0.0
            st.ended[m] = i
            m += 1
    st.n_ended[0] = m
    return m


@njit(cache=True)
def _record(rc, i, e, step, x, y, h, a, r, s, g):
    row = rc.rows[rc.pos[0]]
    row[0], row[1], row[2], row[3], row[4], row[5], row[6], row[7], row[8], row[9] = i, e, step, x, y, h, a, r, s, g
    rc.pos[0] += 1


@njit(cache=True)
def look(st, k, world):
    """The ray caster's counts at the first ``k`` poses of ``st`` (heading indices)."""
    h = st.h[:k]
    raycast_batch(st.x[:k], st.y[:k], world.tables[11][h], world.tables[12][h], world.tables, st.counts)


@njit(cache=True, nogil=True)  # nogil: train's threads run it side by side
def drive(sl, plan, table, st, world, lg, rc, motion):
    """The whole loop in compiled code for the room's own motion on the ray caster (``motion``
    unused). Returns False when the recorded steps' buffer must be emptied (call again to
    go on: every stage leaves its state in the arrays), True when every slot is done."""
    R = sl.x.shape[0]
    while rc.pos[0] + 2 * R <= rc.rows.shape[0]:
        k = end_stage(sl, plan, table, st, rc)
        look(st, k, world)
        start_stage(sl, plan, st, k, world, rc)
        n = select_stage(sl, plan, table, st)
        if n == 0:
            return True
        kin = world.kin
        for j in range(n):  # the room's own motion, then the ray caster's counts at the new poses
            i = st.runs[j]
            st.x[j], st.y[j], st.h[j], st.hit[j] = move_one(kin, i, sl.x[i], sl.y[i], sl.h[i], st.a[j])
        look(st, n, world)
        learn_stage(sl, plan, table, st, n, world, lg, rc)
    return False
