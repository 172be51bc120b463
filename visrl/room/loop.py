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
  or a subclass that overrides how drones move and look (:class:`visrl.flight.drones.EmulatedDrones`,
  whose motion the kernel runs itself from :mod:`visrl.flight.kinematics`);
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

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from visrl.core.seeding import make_rng, run_seed_sequences, split_run_seed
from visrl.flight import kinematics as kin
from visrl.learning.learner import BatchedQLearner, EpisodeLog, select_one, update_one
from visrl.room.model import RoomModel, start_pose
from visrl.room.rules import OPTION, move_one, observe_one, start_one
from visrl.scene import tasks as room
from visrl.vision.cameras.raycast import RaycastCamera, raycast_one
from visrl.vision.encoder import N_STATES

TRAJECTORY_COLUMNS = (
    "condition",
    "run",
    "episode",
    "step",
    "x",
    "y",
    "heading",
    "action",
    "reward",
    "state",
    "goals_visited",
)
"""Columns of the recorded steps (step 0 is the start pose, with action -1)."""


class LoopHooks:
    """Read-only callbacks of :func:`run_episodes` (the default does nothing).

    ``slots`` / ``runs`` are slot indices; ``out`` is the model's start / step dict of those
    slots; ``episode`` and ``steps`` are the slots' episode numbers and step counts
    *before* the event.
    """

    def on_start(self, slots: np.ndarray, episode: np.ndarray, out: dict) -> None:
        """An episode started (its first observation is ``out``)."""

    def on_step(
        self,
        runs: np.ndarray,
        episode: np.ndarray,
        steps: np.ndarray,
        actions: np.ndarray,
        states: np.ndarray,
        out: dict,
    ) -> None:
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
    ties: str = "lowest",
) -> LoopResult:
    """Run every slot's episodes through ``model`` (see the module docstring).

    ``conditions``: resolved :class:`visrl.room.engine.RoomCondition` of one task (their
    actions, start, reward, episodes, schedule, alpha, gamma, step limit); ``keys``: their
    seed keys; ``streams``: the slots' (agent, env) seed sequences if the caller already
    derived them (:func:`run_streams`); ``condition_ids``: the conditions' numbers in the
    recorded trajectories (default 0, 1, ...). ``q_init`` (slots, 1080, k): starting Q-tables;
    ``learn=False`` keeps them frozen. ``snapshot_episodes``: Q-tables after that many
    completed episodes; ``record_runs`` x ``record_episodes``: steps recorded in
    ``result.trajectories``. ``ties``: greedy tie-breaking of the learner
    (:data:`visrl.learning.learner.TIE_RULES`; "lowest" is the thesis' code).

    The loop itself is :func:`_loop_kernel` (compiled). With a plain :class:`RoomModel` on the
    ray-cast camera it runs whole trainings without leaving compiled code, and so it does for
    a model that hands it its compiled motion (``model.compiled_motion``: the emulated drones,
    :mod:`visrl.flight.kinematics`) on the ray-cast camera; with another camera (pybullet, the
    noisy render) it returns only for the images. Any other model is the pluggable part: the
    kernel returns at each step (and episode start) for ``model.advance`` / ``model.begin`` to
    move the drones and take the images in Python, then goes on with the same rules, learner
    update and bookkeeping. ``hooks`` make it return at every step and episode end too.
    """
    n_c = len(conditions)
    ids = list(range(n_c)) if condition_ids is None else list(condition_ids)
    R = n_c * n_runs
    slot_cond = np.repeat(np.arange(n_c), n_runs)
    slot_run = np.tile(np.arange(n_runs), n_c)
    agent_ss, env_ss = run_streams(seed, n_runs, keys) if streams is None else streams
    env_rngs = [make_rng(e) for e in env_ss]
    per_slot = lambda values: np.repeat(values, n_runs)  # noqa: E731
    learner = BatchedQLearner(
        R,
        N_STATES,
        4,
        alpha=per_slot([c.alpha for c in conditions]),
        gamma=per_slot([c.gamma for c in conditions]),
        method="q",
        unseen="random",
        ties=ties,
        agent_seeds=agent_ss,
    )
    if q_init is not None:
        learner.load(q_init)
    n_ep = per_slot([c.n_episodes for c in conditions]).astype(np.int64)
    max_ep = int(n_ep.max())
    log = EpisodeLog(R, max_ep)
    eps_table = np.ones((R, max_ep))
    for ci, c in enumerate(conditions):
        eps_table[ci * n_runs : (ci + 1) * n_runs, : c.n_episodes] = c.epsilons()
    extended = per_slot([c.actions == "extended" for c in conditions]).astype(np.bool_)
    flat = per_slot([c.reward == "flat" for c in conditions]).astype(np.bool_)
    max_steps = per_slot([c.max_steps for c in conditions]).astype(np.int64)
    task = model.task
    # every episode's start pose, drawn in order from the slot's env stream (the env stream
    # draws nothing else, so drawing them ahead gives the same poses)
    start_xyh = np.zeros((R, max_ep, 3))
    for i in range(R):
        mode = conditions[slot_cond[i]].start
        for e in range(int(n_ep[i])):
            start_xyh[i, e] = start_pose(task, mode, env_rngs[i])
    rec = np.zeros((R, max_ep + 1), dtype=np.bool_)
    if len(record_runs) and len(record_episodes):
        rr = np.asarray(record_runs, dtype=np.int64)
        ee = np.asarray([e for e in record_episodes if e <= max_ep], dtype=np.int64)
        for ci in range(n_c):
            rec[np.ix_(ci * n_runs + rr, ee)] = True
    snap_eps = np.array(sorted(set(int(e) for e in snapshot_episodes)), dtype=np.int64)
    snaps = np.zeros((snap_eps.size, R * N_STATES, 4)) if snap_eps.size else np.zeros((0, 1, 4))
    if snap_eps.size and snap_eps[0] == 0:
        snaps[0] = learner.Q.reshape(R * N_STATES, 4)
    result = LoopResult(learner=learner, log=log)

    internal = type(model) is RoomModel and isinstance(model.camera, RaycastCamera)
    motion = model.compiled_motion(max_ep)
    emulated = motion is not None
    if emulated and motion[0].shape[0] != R:  # the kernel indexes the drones by slot, unchecked
        raise ValueError(f"the model moves {motion[0].shape[0]} drones; the loop needs one per slot ({R})")
    motion = _NO_MOTION if motion is None else motion
    tables = model.camera.tables if internal or motion[8] else _NO_TABLES
    buf, upos = learner.uniforms.per_run()
    st = _State(R)
    ctl = st.ctl
    ctl[_C_PHASE] = _P_RESET
    ctl[_C_NENDED] = R
    st.ended[:] = np.arange(R)
    ctl[_C_LEARN] = int(bool(learn))
    ctl[_C_HOOKS] = int(hooks is not None)
    ctl[_C_INTERNAL] = int(internal)
    ctl[_C_TIES] = int(learner.ties == "random")
    ctl[_C_EMULATED] = int(emulated)
    ctl[_C_EMU_CAMERA] = int(bool(motion[8]))
    hooks = LoopHooks() if hooks is None else hooks
    extra: dict = {}
    traj_rows = result.trajectories
    args = (
        ctl,
        st.x,
        st.y,
        st.h,
        st.visited,
        st.s,
        st.mask,
        st.option_active,
        st.ep,
        st.steps,
        st.done,
        n_ep,
        max_steps,
        extended,
        flat,
        eps_table,
        start_xyh,
        rec,
        learner.Q.reshape(R * N_STATES, 4),
        learner.Q.reshape(-1),
        learner.touched.reshape(-1),
        learner.seen.reshape(-1),
        learner.alpha,
        learner.gamma,
        buf,
        upos,
        log.steps,
        log.sum_abs_dq,
        log.returns,
        log.n_states,
        log.success,
        st.cur_dq,
        st.cur_ret,
        snap_eps,
        snaps,
        st.traj,
        st.runs,
        st.a,
        st.x2,
        st.y2,
        st.h2,
        st.hit,
        st.counts,
        st.reward,
        st.s_prev,
        st.state,
        st.ended,
        model.all_goals,
        model.corridor,
        model.rule_thresholds,
        model.rule_channels,
        model.rule_constants,
        task.area,
        room.direction_table(),
        room.LOOK_AHEAD,
        room.STEP,
        tables,
        *motion[:8],
    )
    kernel = compiled_loop()
    while True:
        event = kernel(*args)
        if event == _E_DONE:
            break
        n = int(ctl[_C_NRUNS])
        if event == _E_REFILL:
            learner.uniforms.refill(int(ctl[_C_ARG]))
        elif event == _E_PHYSICS:
            runs = st.runs[:n].copy()
            x2, y2, h2, hit, counts, extra = model.advance(runs, st.x[runs], st.y[runs], st.h[runs], st.a[:n].copy())
            st.x2[:n], st.y2[:n], st.h2[:n], st.hit[:n], st.counts[:n] = x2, y2, h2, hit, counts
            ctl[_C_PHASE] = _P_RULES
        elif event == _E_EMU_REFILL:
            model.uniforms.top_up(int(ctl[_C_ARG]))
        elif event == _E_COUNTS:
            runs = st.runs[:n].copy()
            st.counts[:n] = model.frame_counts(runs, model.last[runs])
        elif event == _E_START_COUNTS:
            k = int(ctl[_C_NENDED])
            slots = st.ended[:k].copy()
            st.counts[:k] = model.frame_counts(slots, model.last[slots])
        elif event == _E_STEP_HOOK:
            runs = st.runs[:n].copy()
            if emulated:
                extra = model.step_extra(runs)
            out = {
                "x": st.x2[:n].copy(),
                "y": st.y2[:n].copy(),
                "h": st.h2[:n].copy(),
                "reward": st.reward[:n].copy(),
                "s": st.s[runs],
                "visited": st.visited[runs],
                **extra,
            }
            hooks.on_step(runs, st.ep[runs], st.steps[runs] - 1, st.a[:n].copy(), st.s_prev[:n].copy(), out)
        elif event == _E_END_HOOK:
            k = int(ctl[_C_NENDED])
            er = st.ended[:k].copy()
            hooks.on_end(er, st.ep[er], st.steps[er], log.success[er, st.ep[er]])
        elif event == _E_START:
            k = int(ctl[_C_NENDED])
            slots = st.ended[:k].copy()
            xs, ys, hs = st.x2[:k].copy(), st.y2[:k].copy(), st.h2[:k].copy()
            out = model.start(xs, ys, hs, runs=slots, extended=extended[slots])
            st.x2[:k], st.y2[:k], st.h2[:k], st.counts[:k] = out["x"], out["y"], out["h"], out["counts"]
            ctl[_C_PHASE] = _P_START_RULES
            start_out = out
        elif event == _E_START_HOOK:
            k = int(ctl[_C_NENDED])
            slots = st.ended[:k].copy()
            out = (
                start_out
                if not (internal or emulated)
                else {"x": st.x[slots], "y": st.y[slots], "h": st.h[slots], "s": st.s[slots]}
            )
            hooks.on_start(slots, st.ep[slots], out)
        elif event == _E_FLUSH:
            _flush(st, ctl, ids, slot_cond, slot_run, traj_rows)
        else:  # pragma: no cover - a kernel bug
            raise RuntimeError(f"room loop kernel returned unknown event {event}")
    _flush(st, ctl, ids, slot_cond, slot_run, traj_rows)
    # the learner's own counters follow the loop's
    log.episode[:] = np.minimum(st.ep, n_ep)
    result.snapshots = {int(e): snaps[j].reshape(R, N_STATES, 4) for j, e in enumerate(snap_eps)}
    result.agent_steps = int(ctl[_C_AGENT_STEPS])
    return result


def _flush(st, ctl, ids, slot_cond, slot_run, rows):
    k = int(ctl[_C_TPOS])
    for row in st.traj[:k]:
        i = int(row[0])
        rows.append(
            (
                ids[slot_cond[i]],
                int(slot_run[i]),
                int(row[1]),
                int(row[2]),
                float(row[3]),
                float(row[4]),
                int(row[5]),
                int(row[6]),
                float(row[7]),
                int(row[8]),
                int(row[9]),
            )
        )
    ctl[_C_TPOS] = 0


_NO_TABLES = RaycastCamera("one_goal", 3, 2).tables  # placeholder of the right types for models stepped in Python
_NO_MOTION = (
    np.zeros((1, kin.N_STATE)),
    np.zeros(1, dtype=np.int64),
    np.zeros((1, 1, 1)),
    np.zeros(1, dtype=np.int64),
    np.zeros(kin.N_PARAMS),
    np.zeros((1, 4)),
    np.zeros((1, kin.N_OUT)),
    np.zeros((1, 1, 2)),
    False,
)  # the same for models without compiled motion

# control slots, phases and events of the kernel
(
    _C_PHASE,
    _C_NRUNS,
    _C_ARG,
    _C_NENDED,
    _C_TPOS,
    _C_AGENT_STEPS,
    _C_LEARN,
    _C_HOOKS,
    _C_INTERNAL,
    _C_TIES,
    _C_EMULATED,
    _C_EMU_CAMERA,
) = range(12)
_P_SELECT, _P_PHYSICS, _P_RULES, _P_END, _P_END2, _P_RESET, _P_START_RULES, _P_EMU_BEGIN = range(8)
(
    _E_DONE,
    _E_REFILL,
    _E_PHYSICS,
    _E_STEP_HOOK,
    _E_END_HOOK,
    _E_START,
    _E_START_HOOK,
    _E_FLUSH,
    _E_EMU_REFILL,
    _E_COUNTS,
    _E_START_COUNTS,
) = range(11)
_TRAJ_CAP = 4096


class _State:
    """The kernel's per-slot episode state and per-step scratch arrays."""

    def __init__(self, R: int):
        self.ctl = np.zeros(16, dtype=np.int64)
        self.x, self.y = np.zeros(R), np.zeros(R)
        self.h = np.zeros(R, dtype=np.int64)
        self.visited = np.zeros(R, dtype=np.int64)
        self.s = np.zeros(R, dtype=np.int64)
        self.mask = np.zeros((R, 4), dtype=np.bool_)
        self.option_active = np.zeros(R, dtype=np.bool_)
        self.ep = np.zeros(R, dtype=np.int64)
        self.steps = np.zeros(R, dtype=np.int64)
        self.done = np.zeros(R, dtype=np.bool_)
        self.cur_dq, self.cur_ret = np.zeros(R), np.zeros(R)
        self.traj = np.zeros((_TRAJ_CAP, 10))
        self.runs = np.zeros(R, dtype=np.int64)
        self.a = np.zeros(R, dtype=np.int64)
        self.x2, self.y2 = np.zeros(R), np.zeros(R)
        self.h2 = np.zeros(R, dtype=np.int64)
        self.hit = np.zeros(R, dtype=np.bool_)
        self.counts = np.zeros((R, 3, 2), dtype=np.int64)
        self.reward = np.zeros(R)
        self.s_prev = np.zeros(R, dtype=np.int64)
        self.state = np.zeros((R, 6), dtype=np.int64)
        self.ended = np.zeros(R, dtype=np.int64)


@njit(cache=True)
def _loop_kernel(
    ctl,
    x,
    y,
    h,
    visited,
    s,
    mask,
    option_active,
    ep,
    steps,
    done,
    n_ep,
    max_steps,
    extended,
    flat,
    eps_table,
    start_xyh,
    rec,
    q_rows,
    q_flat,
    touched,
    seen,
    alpha,
    gamma,
    ubuf,
    upos,
    log_steps,
    log_dq,
    log_ret,
    log_nstates,
    log_success,
    cur_dq,
    cur_ret,
    snap_eps,
    snaps,
    traj,
    runs,
    a,
    x2,
    y2,
    h2,
    hit,
    counts,
    reward,
    s_prev,
    state,
    ended,
    goal_bits,
    corridor,
    thresholds,
    channels,
    k_reward,
    area,
    directions,
    look,
    step,
    tables,
    emu_state,
    emu_h,
    emu_ubuf,
    emu_upos,
    emu_pv,
    emu_fence,
    emu_last,
    emu_log,
):
    """The one room episode loop (see :func:`run_episodes`), as a resumable state machine:
    it returns an event whenever Python must act (refill a run's uniforms, step the drones of
    a model stepped in Python, call the hooks, take the recorded steps) and resumes from
    ``ctl[_C_PHASE]``."""
    R = x.shape[0]
    n_states = q_rows.shape[0] // R
    chunk = ubuf.shape[0]
    learn = ctl[_C_LEARN] != 0
    with_hooks = ctl[_C_HOOKS] != 0
    internal = ctl[_C_INTERNAL] != 0
    ties_random = ctl[_C_TIES] != 0
    emulated = ctl[_C_EMULATED] != 0
    emu_camera = ctl[_C_EMU_CAMERA] != 0
    emu_chunk = emu_ubuf.shape[0]
    scratch_mask = np.zeros(4, dtype=np.bool_)
    h_sin, h_cos = tables[11], tables[12]  # the ray caster's heading tables
    while True:
        phase = ctl[_C_PHASE]
        if phase == _P_SELECT:
            n = 0
            for i in range(R):
                if not done[i]:
                    runs[n] = i
                    n += 1
            if n == 0:
                return _E_DONE
            ctl[_C_NRUNS] = n
            for j in range(n):
                i = runs[j]
                if not option_active[i] and upos[i] >= chunk:
                    ctl[_C_ARG] = i
                    return _E_REFILL
            for j in range(n):
                i = runs[j]
                s_prev[j] = s[i]
                if option_active[i]:
                    a[j] = OPTION  # the running option: no Q-table, no random numbers
                else:
                    p = upos[i]
                    row = i * n_states + s[i]
                    a[j] = select_one(
                        q_rows,
                        row,
                        mask[i],
                        eps_table[i, ep[i]],
                        ubuf[p, i, 0],
                        ubuf[p, i, 1],
                        touched[row],
                        ties_random,
                    )
                    seen[row] = True
                    upos[i] = p + 1
            ctl[_C_PHASE] = _P_PHYSICS
        elif phase == _P_PHYSICS:
            n = ctl[_C_NRUNS]
            if emulated:  # the emulated drones' motion (visrl.flight.kinematics), then their frames
                short = kin.short_of_uniforms(emu_upos, runs[:n], emu_chunk)
                if short >= 0:
                    ctl[_C_ARG] = short
                    return _E_EMU_REFILL
                kin.advance_batch(
                    runs[:n],
                    emu_h,
                    a[:n],
                    emu_state,
                    emu_ubuf,
                    emu_upos,
                    emu_pv,
                    emu_fence,
                    area,
                    directions,
                    emu_last,
                    x2[:n],
                    y2[:n],
                    h2[:n],
                    hit[:n],
                )
                ctl[_C_PHASE] = _P_RULES
                if not emu_camera:
                    return _E_COUNTS
                for j in range(n):
                    _frame_counts(emu_last[runs[j]], tables, counts[j])
                continue
            if not internal:
                return _E_PHYSICS
            for j in range(n):
                i = runs[j]
                x2[j], y2[j], h2[j], hit[j] = move_one(area, directions, x[i], y[i], h[i], a[j], look, step)
                for t in range(3):
                    counts[j, t, 0] = 0
                    counts[j, t, 1] = 0
                raycast_one(x2[j], y2[j], h_sin[h2[j]], h_cos[h2[j]], tables, counts[j])
            ctl[_C_PHASE] = _P_RULES
        elif phase == _P_RULES:
            n = ctl[_C_NRUNS]
            if ctl[_C_TPOS] + n > traj.shape[0]:
                return _E_FLUSH
            n_ended = 0
            for j in range(n):
                i = runs[j]
                g2, _new, s2, r, term, opt = observe_one(
                    counts[j],
                    goal_bits,
                    visited[i],
                    a[j],
                    hit[j],
                    extended[i],
                    flat[i],
                    corridor,
                    thresholds,
                    channels,
                    k_reward,
                    state[j],
                    scratch_mask,
                    mask[i],
                )
                # mask[i] now holds the state mask (the max over s'); the choice mask follows
                row = i * n_states + s[i]
                row2 = i * n_states + s2
                if learn:
                    dq = update_one(
                        q_flat, touched, seen, row, row2, a[j], r, term, mask[i], alpha[i], gamma[i], 4, False, 0
                    )
                else:
                    dq = 0.0
                    seen[row2] = True
                for b in range(4):
                    mask[i, b] = scratch_mask[b]
                cur_ret[i] += r
                cur_dq[i] += dq
                reward[j] = r
                if rec[i, ep[i]]:
                    tp = ctl[_C_TPOS]
                    traj[tp, 0], traj[tp, 1], traj[tp, 2], traj[tp, 3], traj[tp, 4] = (
                        i,
                        ep[i],
                        steps[i] + 1,
                        x2[j],
                        y2[j],
                    )
                    traj[tp, 5], traj[tp, 6], traj[tp, 7], traj[tp, 8], traj[tp, 9] = h2[j], a[j], r, s2, g2
                    ctl[_C_TPOS] = tp + 1
                x[i], y[i], h[i] = x2[j], y2[j], h2[j]
                visited[i] = g2
                s[i] = s2
                option_active[i] = opt
                steps[i] += 1
                if term or steps[i] >= max_steps[i]:
                    e = ep[i]
                    if emulated:
                        emu_log[i, e, 0] = emu_state[i, kin.S_CLOCK] - emu_state[i, kin.S_EP_START]
                        emu_log[i, e, 1] = emu_state[i, kin.S_STALE]
                    log_steps[i, e] = steps[i]
                    log_dq[i, e] = cur_dq[i]
                    log_ret[i, e] = cur_ret[i]
                    m = 0
                    for q in range(i * n_states, (i + 1) * n_states):
                        m += seen[q]
                    log_nstates[i, e] = m
                    log_success[i, e] = term
                    cur_dq[i] = 0.0
                    cur_ret[i] = 0.0
                    ended[n_ended] = i
                    n_ended += 1
            ctl[_C_AGENT_STEPS] += n
            ctl[_C_NENDED] = n_ended
            ctl[_C_PHASE] = _P_END
            if with_hooks:
                return _E_STEP_HOOK
        elif phase == _P_END:
            ctl[_C_PHASE] = _P_END2
            if with_hooks and ctl[_C_NENDED] > 0:
                return _E_END_HOOK
        elif phase == _P_END2:
            for jj in range(ctl[_C_NENDED]):
                i = ended[jj]
                ep[i] += 1
                for k in range(snap_eps.shape[0]):
                    if snap_eps[k] == ep[i]:
                        for q in range(i * n_states, (i + 1) * n_states):
                            for b in range(4):
                                snaps[k, q, b] = q_rows[q, b]
            ctl[_C_PHASE] = _P_RESET
        elif phase == _P_RESET:
            # the ended slots with episodes left start their next one; the others are done
            k = 0
            for jj in range(ctl[_C_NENDED]):
                i = ended[jj]
                if ep[i] >= n_ep[i]:
                    done[i] = True
                else:
                    ended[k] = i
                    x2[k] = start_xyh[i, ep[i], 0]
                    y2[k] = start_xyh[i, ep[i], 1]
                    h2[k] = int(start_xyh[i, ep[i], 2])
                    k += 1
            ctl[_C_NENDED] = k
            if emulated:
                ctl[_C_PHASE] = _P_EMU_BEGIN
                continue
            ctl[_C_PHASE] = _P_START_RULES
            if k > 0 and not internal:
                return _E_START
            if internal:
                for jj in range(k):
                    for t in range(3):
                        counts[jj, t, 0] = 0
                        counts[jj, t, 1] = 0
                    raycast_one(x2[jj], y2[jj], h_sin[h2[jj]], h_cos[h2[jj]], tables, counts[jj])
        elif phase == _P_EMU_BEGIN:
            k = ctl[_C_NENDED]
            short = kin.short_of_uniforms(emu_upos, ended[:k], emu_chunk)
            if short >= 0:
                ctl[_C_ARG] = short
                return _E_EMU_REFILL
            kin.begin_batch(
                ended[:k],
                emu_h,
                x2[:k],
                y2[:k],
                h2[:k],
                emu_state,
                emu_ubuf,
                emu_upos,
                emu_pv,
                emu_fence,
                area,
                emu_last,
                x2[:k],
                y2[:k],
            )
            ctl[_C_PHASE] = _P_START_RULES
            if k > 0 and not emu_camera:
                return _E_START_COUNTS
            for jj in range(k):
                _frame_counts(emu_last[ended[jj]], tables, counts[jj])
        elif phase == _P_START_RULES:
            k = ctl[_C_NENDED]
            if ctl[_C_TPOS] + k > traj.shape[0]:
                return _E_FLUSH
            for jj in range(k):
                i = ended[jj]
                x[i], y[i], h[i] = x2[jj], y2[jj], h2[jj]
                s[i] = start_one(counts[jj], extended[i], thresholds, channels, state[jj], mask[i], scratch_mask)
                visited[i] = 0
                option_active[i] = False
                steps[i] = 0
                if rec[i, ep[i]]:
                    tp = ctl[_C_TPOS]
                    traj[tp, 0], traj[tp, 1], traj[tp, 2], traj[tp, 3], traj[tp, 4] = i, ep[i], 0, x[i], y[i]
                    traj[tp, 5], traj[tp, 6], traj[tp, 7], traj[tp, 8], traj[tp, 9] = h[i], -1, 0.0, s[i], 0
                    ctl[_C_TPOS] = tp + 1
            ctl[_C_PHASE] = _P_SELECT
            if with_hooks and k > 0:
                return _E_START_HOOK


@njit(cache=True)
def _frame_counts(last, tables, out):
    """The ray caster's counts of an emulated drone's frame (its pose in ``last``, kin.O_*)."""
    for t in range(3):
        out[t, 0] = 0
        out[t, 1] = 0
    psi = last[kin.O_FPSI]
    raycast_one(last[kin.O_FX], last[kin.O_FY], math.sin(psi), math.cos(psi), tables, out)


def compiled_loop():
    """The compiled loop kernel (numba compiles it on first use, or loads it from its disk cache)."""
    return _loop_kernel
