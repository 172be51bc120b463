import numpy as np
import pytest

from visrl.core.seeding import (
    CounterStream,
    counter_uniform,
    make_rng,
    run_seed_sequences,
    split_run_seed,
    stream_keys,
)
from visrl.learning.learner import BatchedQLearner, EpisodeLog


def agent_seeds(n, seed=0):
    return [split_run_seed(ss)[0] for ss in run_seed_sequences(seed, n)]


def test_counter_streams_are_pure_functions_of_key_and_counter():
    """A run's numbers are counter_uniform(key, 0), (key, 1), ...: the same one at a time
    (CounterStream), in any order or batch, and different for another stream."""
    seeds = agent_seeds(3)
    keys = stream_keys(seeds)
    streams = [CounterStream(ss) for ss in seeds]
    got = np.array([[s.random() for s in streams] for _ in range(20)])  # (20, 3)
    for i, k in enumerate(keys):
        np.testing.assert_array_equal(got[:, i], [counter_uniform(k, c) for c in range(20)])
    assert got[:, 0].tolist() != got[:, 1].tolist()
    assert np.all((got >= 0) & (got < 1)) and abs(got.mean() - 0.5) < 0.15


def test_learner_draws_two_numbers_per_decision_of_the_listed_runs_only():
    seeds = agent_seeds(2)
    L = BatchedQLearner(2, 1, 3, alpha=0.5, gamma=0.9, agent_seeds=seeds)
    acts = [int(L.select([0], 0.0, runs=[1])[0]) for _ in range(6)]
    ref = CounterStream(seeds[1])
    want = []
    for _ in range(6):
        ref.random()  # the greedy test's number (epsilon 0: always random)
        want.append(min(int(ref.random() * 3), 2))
    assert acts == want
    assert L.counters.tolist() == [0, 12]


def test_split_is_repeatable_and_streams_differ():
    (ss,) = run_seed_sequences(5, 1)
    a1, e1 = split_run_seed(ss)
    a2, e2 = split_run_seed(ss)
    assert make_rng(a1).random() == make_rng(a2).random()
    assert make_rng(a1).random() != make_rng(e1).random()


def test_greedy_ties_lowest_available_index():
    L = BatchedQLearner(1, 2, 4, alpha=0.5, gamma=0.9, agent_seeds=agent_seeds(1))
    assert L.select([0], 1.0)[0] == 0
    mask = np.array([[False, True, True, True]])
    assert L.select([0], 1.0, mask=mask)[0] == 1
    L.Q[0, 0] = [0, 1, 3, 3]
    assert L.select([0], 1.0)[0] == 2


def test_random_ties_use_the_greedy_uniform():
    """ties="random": the k-th of the tied available maxima, k = floor(u0 / epsilon * ties), from
    the decision's own first uniform; untied rows and random actions are those of "lowest"."""
    eps = 0.8
    L = BatchedQLearner(1, 2, 4, alpha=0.5, gamma=0.9, ties="random", agent_seeds=agent_seeds(1))
    ref = BatchedQLearner(1, 2, 4, alpha=0.5, gamma=0.9, agent_seeds=agent_seeds(1))
    rng = CounterStream(agent_seeds(1)[0])
    L.Q[0, 0] = ref.Q[0, 0] = [0, 3, 1, 3]
    L.Q[0, 1] = ref.Q[0, 1] = [0, 2, 1, 0]
    mask = np.array([[True, True, True, True]])
    got = set()
    for t in range(400):
        s = t % 2
        u0, _ = rng.random(), rng.random()
        a, b = int(L.select([s], eps, mask=mask)[0]), int(ref.select([s], eps, mask=mask)[0])
        if u0 >= eps or s == 1:
            assert a == b  # random action, or a single maximum: the same as "lowest"
        else:
            assert a == (1, 3)[int(u0 / eps * 2)]
            got.add(a)
    assert got == {1, 3}
    # only available actions tie
    m = np.array([[True, False, True, True]])
    assert {int(L.select([0], 1.0, mask=m)[0]) for _ in range(50)} == {3}


def test_epsilon_zero_is_uniform_random_over_available():
    L = BatchedQLearner(1, 1, 4, alpha=0.5, gamma=0.9, agent_seeds=agent_seeds(1))
    mask = np.array([[True, False, True, True]])
    acts = np.array([L.select([0], 0.0, mask=mask)[0] for _ in range(3000)])
    assert set(acts) == {0, 2, 3}
    counts = np.bincount(acts, minlength=4)[[0, 2, 3]]
    assert np.all(np.abs(counts / 3000 - 1 / 3) < 0.04)


def test_unseen_random_rule():
    L = BatchedQLearner(1, 2, 3, alpha=0.5, gamma=0.9, unseen="random", agent_seeds=agent_seeds(1))
    L.Q[0, 0] = [0, 5, 0]  # set but never updated: still "unseen"
    acts = {int(L.select([0], 1.0)[0]) for _ in range(200)}
    assert acts == {0, 1, 2}
    L.update([0], [1], [1.0], [1], [False])
    assert {int(L.select([0], 1.0)[0]) for _ in range(50)} == {1}


def test_q_update_by_hand():
    L = BatchedQLearner(2, 3, 2, alpha=[0.5, 0.1], gamma=[0.9, 0.0], agent_seeds=agent_seeds(2))
    L.Q[:, 1] = [[2.0, 4.0], [2.0, 4.0]]
    dq = L.update([0, 0], [1, 1], [1.0, 1.0], [1, 1], [False, False])
    np.testing.assert_allclose(L.Q[:, 0, 1], [0.5 * (1 + 0.9 * 4), 0.1 * 1.0])
    np.testing.assert_allclose(dq, [2.3, 0.1])
    # masked max: the 4.0 action unavailable in s'
    L2 = BatchedQLearner(1, 3, 2, alpha=1.0, gamma=1.0, agent_seeds=agent_seeds(1))
    L2.Q[0, 1] = [2.0, 4.0]
    L2.update([0], [0], [0.0], [1], [False], next_mask=np.array([[True, False]]))
    assert L2.Q[0, 0, 0] == 2.0
    # terminal: no bootstrap
    L2.update([2], [0], [-1.0], [1], [True])
    assert L2.Q[0, 2, 0] == -1.0


def test_sarsa_uses_next_action():
    L = BatchedQLearner(1, 2, 2, alpha=1.0, gamma=0.5, method="sarsa", agent_seeds=agent_seeds(1))
    L.Q[0, 1] = [2.0, 4.0]
    L.update([0], [0], [0.0], [1], [False], next_actions=[0])
    assert L.Q[0, 0, 0] == 1.0
    with pytest.raises(ValueError, match="next_actions"):
        L.update([0], [0], [0.0], [1], [False])
    L.update([1], [1], [-1.0], [0], [True])  # terminal: no next action needed
    assert L.Q[0, 1, 1] == -1.0


def test_same_seed_same_actions():
    def run():
        L = BatchedQLearner(4, 5, 3, alpha=0.3, gamma=0.9, agent_seeds=agent_seeds(4, seed=11))
        return np.array([L.select(np.arange(4) % 5, 0.6) for _ in range(50)])

    np.testing.assert_array_equal(run(), run())


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(alpha=1.5), "alpha"),
        (dict(gamma=-0.1), "gamma"),
        (dict(method="td"), "method"),
        (dict(unseen="x"), "unseen"),
        (dict(ties="first"), "ties"),
    ],
)
def test_bad_parameters(kwargs, match):
    base = dict(alpha=0.3, gamma=0.9, agent_seeds=agent_seeds(1))
    base.update(kwargs)
    with pytest.raises(ValueError, match=match):
        BatchedQLearner(1, 2, 2, **base)


def test_episode_log_frame():
    log = EpisodeLog(2, 2)
    log.add_step([0, 1], np.array([-1.0, -2.0]), np.array([0.5, 0.25]))
    log.add_step([0], np.array([-1.0]), np.array([0.5]))
    log.end_episode([0], [True], [3])
    log.add_step([0, 1], np.array([-1.0, -1.0]), np.array([0.0, 0.0]))
    log.end_episode([0, 1], [False, True], [4, 2])
    log.end_episode([1], [False], [2])
    assert log.done().all()
    df = log.to_frame(condition="x", alpha=[0.1, 0.2])
    r0 = df[(df.run == 0) & (df.episode == 0)].iloc[0]
    assert (r0.steps, r0["return"], r0.sum_abs_dq, r0.n_states, r0.success) == (2, -2.0, 1.0, 3, True)
    r1 = df[(df.run == 1) & (df.episode == 0)].iloc[0]
    assert (r1.steps, r1["return"]) == (2, -3.0)
    assert list(df.alpha.unique()) == [0.1, 0.2] and (df.condition == "x").all()
    with pytest.raises(RuntimeError):
        log.end_episode([0], [True], [1])
