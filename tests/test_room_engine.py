import numpy as np
import pandas as pd
import pytest

from visrl.core.seeding import CounterStream, make_rng, run_seed_sequences, split_run_seed
from visrl.learning.schedule import epsilon_schedule
from visrl.room.engine import CountsCache, RoomCondition, train
from visrl.room.env import RoomEnv
from visrl.room.rules import OPTION
from visrl.vision.encoder import N_STATES

W, H = 160, 120  # small camera: fast tests, thresholds scale with the resolution


def reference_select(q_row, mask, eps, u0, u1, touched, ties_random):
    """Epsilon-greedy in plain Python: greedy (lowest tied index, or the k-th tie) when
    u0 < eps in an updated state, else the k-th available action, k = floor(u1 * available)."""
    avail = [b for b in range(len(mask)) if mask[b]]
    if u0 < eps and touched:
        best = max(q_row[b] for b in avail)
        tied = [b for b in avail if q_row[b] == best]
        return tied[min(int(u0 / eps * len(tied)), len(tied) - 1)] if ties_random else tied[0]
    return avail[min(int(u1 * len(avail)), len(avail) - 1)]


def reference_training(
    cond: RoomCondition, n_runs: int, seed: int, condition_key: int, ties: str = "lowest", motion: str = "drift"
):
    """Train each run alone by stepping RoomEnv with a dict Q-table, drawing the agent's numbers
    with CounterStream: the semantics the compiled loop must reproduce."""
    c = cond
    eps = c.epsilons()
    frames, qs, trajs = [], [], []
    for run, ss in enumerate(run_seed_sequences(seed, n_runs, condition=condition_key)):
        agent_ss, env_ss = split_run_seed(ss)
        env = RoomEnv(
            task=c.task,
            actions=c.actions,
            start=c.start,
            reward=c.reward,
            reward_fraction=c.reward_fraction,
            reward_visited=c.reward_visited,
            width=W,
            height=H,
            max_steps=c.max_steps,
            motion=motion,
        )
        env.np_random = make_rng(env_ss)
        agent = CounterStream(agent_ss)
        nA = env.action_space.n
        q: dict[int, list[float]] = {}
        touched: set[int] = set()
        for e in range(c.n_episodes):
            obs, info = env.reset()
            s = info["state_index"]
            steps, ret, traj = 0, 0.0, [(info["x"], info["y"], info["heading"], -1)]
            while True:
                if info["option_active"]:
                    a = OPTION
                else:
                    u0, u1 = agent.random(), agent.random()
                    row = q.get(s, [0.0] * nA)
                    a = reference_select(row, info["action_mask"], eps[e], u0, u1, s in touched, ties == "random")
                obs, r, term, trunc, info = env.step(a)
                s2 = info["state_index"]
                nxt = q.get(s2, [0.0] * nA)
                boot = 0.0 if term else max(nxt[b] for b in range(nA) if env.state_mask[b])
                row = q.setdefault(s, [0.0] * nA)
                row[a] += c.alpha * (r + c.gamma * boot - row[a])
                touched.add(s)
                s = s2
                steps += 1
                ret += r
                traj.append((info["x"], info["y"], info["heading"], a))
                if term or trunc:
                    break
            frames.append((run, e, steps, ret, bool(term)))
            trajs.append(traj)
        table = np.zeros((N_STATES, nA))
        for state, row in q.items():
            table[state] = row
        qs.append(table)
    return frames, np.stack(qs), trajs


@pytest.mark.parametrize(
    "cond, motion",
    [
        (
            RoomCondition(
                task="two_goal", actions="extended", start="random", n_episodes=6, epsilon_every=2, max_steps=400
            ),
            "drift",
        ),
        (
            RoomCondition(
                task="one_goal",
                actions="primitive",
                start="fixed",
                n_episodes=5,
                epsilon_every=1,
                max_steps=300,
                reward="flat",
            ),
            "drift",
        ),
        (
            RoomCondition(
                task="two_goal", actions="extended", start="random", n_episodes=6, epsilon_every=2, max_steps=400
            ),
            "exact",
        ),
        (  # the reward's readings of docs/method.md §6.4
            RoomCondition(
                task="two_goal",
                actions="extended",
                start="random",
                n_episodes=6,
                epsilon_every=2,
                max_steps=400,
                reward_fraction="state",
                reward_visited="after",
            ),
            "drift",
        ),
        (  # §6.5's flat everything
            RoomCondition(
                task="corridor",
                actions="primitive",
                start="fixed",
                n_episodes=4,
                epsilon_every=1,
                max_steps=300,
                reward="flat_all",
            ),
            "drift",
        ),
    ],
    ids=[
        "two_goal-extended-random",
        "one_goal-primitive-fixed-flat",
        "two_goal-extended-random-exact",
        "two_goal-extended-random-state-after",
        "corridor-primitive-fixed-flat_all",
    ],
)
def test_engine_equals_single_env(cond, motion):
    n_runs, seed = 3, 11
    # the condition of interest sits second in the grid (seed key 1) beside another one,
    # so batching several conditions is exercised too
    other = RoomCondition(task=cond.task, actions="extended", start="random", n_episodes=3, max_steps=200)
    res = train(
        [other, cond],
        n_runs,
        seed,
        width=W,
        height=H,
        return_q=True,
        record_runs=range(n_runs),
        record_episodes=range(10),
        motion=motion,
    )
    ref_frames, ref_q, ref_traj = reference_training(cond, n_runs, seed, condition_key=1, motion=motion)
    df = res.frame[res.frame.condition == 1].sort_values(["run", "episode"])
    got = list(zip(df.run, df.episode, df.steps, df["return"], df.success))
    assert [g[:3] for g in got] == [f[:3] for f in ref_frames]
    np.testing.assert_allclose([g[3] for g in got], [f[3] for f in ref_frames], rtol=0, atol=1e-9)
    assert [bool(g[4]) for g in got] == [f[4] for f in ref_frames]
    np.testing.assert_array_equal(res.q[1], ref_q)
    tr = res.trajectories[res.trajectories.condition == 1]
    k = 0
    for run in range(n_runs):
        for e in range(cond.n_episodes):
            t = tr[(tr.run == run) & (tr.episode == e)].sort_values("step")
            assert list(zip(t.x, t.y, t.heading, t.action)) == ref_traj[k]
            k += 1
    if cond.actions == "extended":
        assert (tr.action == OPTION).sum() > 1  # option steps were exercised
    else:
        assert not (tr.action == OPTION).any()
    # truncation at the step limit happened in some episode (no bootstrap difference hidden)
    assert (df.steps == cond.max_steps).any() or df.success.all()
    # a turn moves the drone only in the drifting room
    t = tr.sort_values(["run", "episode", "step"])
    turned = (t.action.to_numpy()[1:] > 0) & (t.step.to_numpy()[1:] > 0)
    moved = (np.diff(t.x.to_numpy()) != 0) | (np.diff(t.y.to_numpy()) != 0)
    assert (moved[turned].any()) == (motion == "drift")


def test_same_seed_same_numbers_and_seed_matters():
    cond = RoomCondition(task="two_goal", actions="extended", start="random", n_episodes=3, max_steps=150)
    a = train(cond, 2, 5, width=W, height=H, return_q=True)
    b = train(cond, 2, 5, width=W, height=H, return_q=True, counts_cache=False)
    c = train(cond, 2, 6, width=W, height=H, return_q=True)
    assert a.frame.equals(b.frame)
    np.testing.assert_array_equal(a.q[0], b.q[0])
    assert not a.frame[["steps", "return"]].equals(c.frame[["steps", "return"]])


@pytest.mark.parametrize("run_ids", [None, [6, 1, 3, 0, 5]])
def test_threads_give_the_numbers_of_one_thread(run_ids):
    """train splits the compiled loop's runs over threads (each run its own streams): every output the same, in
    the same order, for a grid of two task groups and runs in any order."""
    conds = [RoomCondition(task=t, actions=a, start="random", n_episodes=6, max_steps=300) for t in ("one_goal", "two_goal") for a in ("primitive", "extended")]  # fmt: skip
    kw = dict(width=W, height=H, return_q=True, snapshot_episodes=(0, 3, 6), record_runs=(0, 3, 6), record_episodes=(0, 5))  # fmt: skip
    one, three = (train(conds, 7, 3, run_ids=run_ids, threads=t, **kw) for t in (1, 3))
    pd.testing.assert_frame_equal(one.frame, three.frame, check_exact=True)
    pd.testing.assert_frame_equal(one.trajectories, three.trajectories, check_exact=True)
    assert one.q.keys() == three.q.keys() == one.snapshots.keys() == three.snapshots.keys()
    for i in one.q:
        np.testing.assert_array_equal(one.q[i], three.q[i])
        assert one.snapshots[i].keys() == three.snapshots[i].keys()
        for e in one.snapshots[i]:
            np.testing.assert_array_equal(one.snapshots[i][e], three.snapshots[i][e])
    assert one.agent_steps == three.agent_steps == one.frame.steps.sum()
    assert list(pd.unique(one.frame.run)) == (list(range(7)) if run_ids is None else run_ids)


def test_snapshots_and_frame_columns():
    cond = RoomCondition(task="one_goal", actions="extended", n_episodes=4, max_steps=200)
    res = train(cond, 2, 0, width=W, height=H, return_q=True, snapshot_episodes=[0, 2, 4])
    snaps = res.snapshots[0]
    assert set(snaps) == {0, 2, 4}
    assert not snaps[0].any()  # Q starts at 0
    np.testing.assert_array_equal(snaps[4], res.q[0])
    assert snaps[2].shape == (2, N_STATES, 4)
    for col in (
        "run",
        "episode",
        "steps",
        "sum_abs_dq",
        "return",
        "n_states",
        "success",
        "condition",
        "task",
        "actions",
        "start",
        "reward",
    ):
        assert col in res.frame.columns
    assert len(res.frame) == 2 * 4
    assert res.agent_steps == res.frame.steps.sum()


def test_epsilon_schedules_of_the_spec():
    e1 = epsilon_schedule("one_goal")
    assert e1.shape == (300,) and e1[0] == 0.6 and e1[29] == 0.6 and e1[30] == 0.65
    assert np.all(e1[240:] == 1.0) and e1[239] < 1.0  # fully greedy in the last 60
    e2 = epsilon_schedule("two_goal")
    assert e2.shape == (500,) and np.all(e2[400:] == 1.0) and e2[399] < 1.0 and e2[50] == 0.65
    assert epsilon_schedule("corridor").shape == (500,)
    e3 = epsilon_schedule("flight")
    assert e3.shape == (100,) and e3[10] == 0.65 and np.all(e3[80:] == 1.0)
    # episodes-needed study: 30 episodes raised every 3
    e4 = epsilon_schedule(30)
    assert e4[3] == 0.65 and np.all(e4[24:] == 1.0)
    assert np.all(epsilon_schedule(10, start=0.0, step=0.0) == 0.0)  # fully random exploration


def test_counts_cache_is_exact():
    from visrl.scene import tasks as room
    from visrl.vision.cameras import make_camera

    cam = make_camera("raycast", "two_goal", W, H)
    cache = CountsCache(cam, max_entries=50)
    x, y, h = room.random_starts("two_goal", np.random.default_rng(0), 40)
    first = cache.counts(x, y, h)
    again = cache.counts(np.concatenate([x, x[:5] + 1e-12]), np.concatenate([y, y[:5]]), np.concatenate([h, h[:5]]))
    np.testing.assert_array_equal(first, cam.counts(x, y, h))
    np.testing.assert_array_equal(again[:40], first)
    np.testing.assert_array_equal(again[40:], cam.counts(x[:5] + 1e-12, y[:5], h[:5]))
    assert cache.hits == 40
    cache.counts(x, y, h)  # more entries than max_entries: cleared and refilled, still exact
    np.testing.assert_array_equal(cache.counts(x, y, h), first)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(task="three_goal"), "task must be one of"),
        (dict(actions="all"), "actions must be one of"),
        (dict(start="corner"), "start must be one of"),
        (dict(reward="sparse"), "reward must be one of 'vision', 'flat', 'flat_all'; got 'sparse'"),
        (dict(reward_fraction="floor"), "reward_fraction must be one of 'raw', 'state'; got 'floor'"),
        (dict(reward_visited="now"), "reward_visited must be one of 'before', 'after'; got 'now'"),
        (dict(n_episodes=0), "n_episodes must be an integer"),
        (dict(epsilon_every=0), "epsilon_every must be an integer"),
        (dict(epsilon_start=1.5), "epsilon_start must be in"),
        (dict(alpha=-0.1), "alpha must be in"),
        (dict(max_steps=0), "max_steps must be an integer"),
    ],
)
def test_bad_condition(kwargs, match):
    with pytest.raises(ValueError, match=match):
        train(RoomCondition(**kwargs), 1, 0, width=W, height=H)


def test_bad_train_arguments():
    c = RoomCondition(n_episodes=1)
    with pytest.raises(ValueError, match="n_runs must be an integer"):
        train(c, 0)
    with pytest.raises(ValueError, match="camera must be one of 'raycast', 'pybullet'"):
        train(c, 1, camera="fisheye")
    with pytest.raises(ValueError, match="conditions must be a non-empty list"):
        train([], 1)
    with pytest.raises(ValueError, match=r"threads must be an integer in \[1, inf\]; got 0"):
        train(c, 1, threads=0)
    with pytest.raises(ValueError, match="snapshot_episodes must be an integer"):
        train(c, 1, snapshot_episodes=[5], width=W, height=H)
    with pytest.raises(ValueError, match="task_or_n_episodes must be one of"):
        epsilon_schedule("maze")
    with pytest.raises(ValueError, match="every must be an integer"):
        epsilon_schedule(10, every=0)


def test_compiled_loop_equals_python_stepped_model():
    """The loop with the ray caster compiled in, and the same loop stepping the drones in
    Python (a camera the kernel does not know, here the ray caster behind a wrapper), give
    the same episodes, Q-tables and trajectories."""
    from visrl.vision.cameras import make_camera

    class Wrapped:
        def __init__(self, task, w, h, fov):
            self.cam = make_camera("raycast", task, w, h, fov)
            self.width, self.height, self.fov_deg, self.task = w, h, fov, task

        def counts(self, x, y, h):
            return self.cam.counts(x, y, h)

    conds = [
        RoomCondition(task="two_goal", actions=a, start="random", n_episodes=4, epsilon_every=1, max_steps=300)
        for a in ("primitive", "extended")
    ]
    kw = dict(return_q=True, snapshot_episodes=(0, 2), record_runs=(0,), record_episodes=(1,), width=160, height=120)
    fast = train(conds, 3, 5, **kw)
    slow = train(conds, 3, 5, camera_factory=Wrapped, **kw)
    pd.testing.assert_frame_equal(fast.frame, slow.frame)
    pd.testing.assert_frame_equal(fast.trajectories, slow.trajectories)
    for i in (0, 1):
        np.testing.assert_array_equal(fast.q[i], slow.q[i])
        for e in (0, 2):
            np.testing.assert_array_equal(fast.snapshots[i][e], slow.snapshots[i][e])


def test_random_ties_equal_single_env_with_the_learners_rule():
    """ties="random" in the compiled loop is the learner's rule (the same draws as RoomEnv
    stepped with the plain-Python reference), and it changes the training."""
    cond = RoomCondition(
        task="two_goal", actions="extended", start="random", n_episodes=6, epsilon_every=2, max_steps=400
    )
    frames, qs, _ = reference_training(cond, 3, 11, condition_key=0, ties="random")
    res = train([cond], 3, 11, width=W, height=H, return_q=True, ties="random")
    got = res.frame.sort_values(["run", "episode"])
    assert got["steps"].tolist() == [f[2] for f in frames]
    np.testing.assert_allclose(got["return"].to_numpy(), [f[3] for f in frames])
    np.testing.assert_array_equal(res.q[0], qs[:, :, :4])
    lowest = train([cond], 3, 11, width=W, height=H)
    assert not lowest.frame["steps"].equals(res.frame["steps"])


def test_thresholds_knob():
    """thresholds=None and the simulation's Thresholds() give the same training; the drone's
    1700 is scaled like Thresholds.scaled(drone=True) and changes it; the Python-stepped
    model applies the same thresholds as the compiled loop."""
    from visrl.vision.cameras import make_camera
    from visrl.vision.encoder import Thresholds

    assert Thresholds().at_size(W, H) == Thresholds.scaled(W, H)
    assert Thresholds(min_pixels=1700.0).at_size(W, H) == Thresholds.scaled(W, H, drone=True)
    cond = RoomCondition(
        task="one_goal", actions="extended", start="fixed", n_episodes=4, epsilon_every=1, max_steps=300
    )
    base = train(cond, 2, 3, width=W, height=H).frame
    pd.testing.assert_frame_equal(base, train(cond, 2, 3, width=W, height=H, thresholds=Thresholds()).frame)
    drone = Thresholds(min_pixels=1700.0)
    fast = train(cond, 2, 3, width=W, height=H, thresholds=drone).frame
    assert not fast["steps"].equals(base["steps"])

    class Wrapped:
        def __init__(self, task, w, h, fov):
            self.cam = make_camera("raycast", task, w, h, fov)
            self.width, self.height, self.fov_deg, self.task = w, h, fov, task

        def counts(self, x, y, h):
            return self.cam.counts(x, y, h)

    pd.testing.assert_frame_equal(
        fast, train(cond, 2, 3, width=W, height=H, thresholds=drone, camera_factory=Wrapped).frame
    )


def test_bad_knobs():
    c = RoomCondition(n_episodes=1)
    with pytest.raises(ValueError, match="ties must be one of 'lowest', 'random'"):
        train(c, 1, width=W, height=H, ties="first")
    with pytest.raises(ValueError, match="thresholds must be None"):
        train(c, 1, width=W, height=H, thresholds={"min_pixels": 1700})


def test_drift_is_chunk_independent_and_moves_only_the_drift():
    """A chunk of runs (run_ids) trains what the same runs train in the whole sweep with the
    drift on; the drift's own stream leaves the random starts where exact motion has them."""
    cond = RoomCondition(task="two_goal", actions="extended", start="random", n_episodes=4, max_steps=200)
    kw = dict(width=W, height=H, return_q=True, record_runs=range(4), record_episodes=range(4))
    whole = train(cond, 4, 3, **kw)
    part = train(cond, 4, 3, run_ids=[2, 1], **kw)
    for r in (1, 2):
        a, b = (t[t.run == r].sort_values(["episode", "step"]) for t in (whole.trajectories, part.trajectories))
        np.testing.assert_array_equal(
            a[["x", "y", "heading", "action"]].to_numpy(), b[["x", "y", "heading", "action"]].to_numpy()
        )
    np.testing.assert_array_equal(part.q[0], whole.q[0][[2, 1]])
    exact = train(cond, 4, 3, motion="exact", **kw)
    starts = [
        t[t.step == 0].sort_values(["run", "episode"])[["x", "y", "heading"]]
        for t in (whole.trajectories, exact.trajectories)
    ]
    pd.testing.assert_frame_equal(starts[0].reset_index(drop=True), starts[1].reset_index(drop=True))
    assert not whole.frame["steps"].equals(exact.frame["steps"])
