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
from visrl.learning.learner import EpisodeLog, select_one, update_one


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


def test_split_is_repeatable_and_streams_differ():
    (ss,) = run_seed_sequences(5, 1)
    a1, e1 = split_run_seed(ss)
    a2, e2 = split_run_seed(ss)
    assert make_rng(a1).random() == make_rng(a2).random()
    assert make_rng(a1).random() != make_rng(e1).random()


def _select(q, mask=None, epsilon=1.0, u0=0.0, u1=0.0, touched=True, ties_random=False):
    q = np.asarray(q, dtype=np.float64).reshape(1, -1)
    mask = np.ones(q.shape[1], dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
    return int(select_one(q, 0, mask, epsilon, u0, u1, touched, ties_random))


def test_greedy_ties_lowest_available_index():
    assert _select([0, 0, 0, 0]) == 0
    assert _select([0, 0, 0, 0], mask=[False, True, True, True]) == 1
    assert _select([0, 1, 3, 3]) == 2


def test_random_ties_use_the_greedy_uniform():
    """ties="random": the k-th of the tied available maxima, k = floor(u0 / epsilon * ties), from
    the decision's own first uniform; untied rows and random actions are those of "lowest"."""
    eps = 0.8
    for u0 in np.linspace(0.0, 0.999, 101):
        for u1 in (0.1, 0.5, 0.9):
            for q in ([0, 3, 1, 3], [0, 2, 1, 0]):
                a = _select(q, epsilon=eps, u0=u0, u1=u1, ties_random=True)
                b = _select(q, epsilon=eps, u0=u0, u1=u1)
                if u0 >= eps or q[1] == 2:
                    assert a == b  # random action, or a single maximum: the same as "lowest"
                else:
                    assert a == (1, 3)[int(u0 / eps * 2)]
    # only available actions tie
    m = [True, False, True, True]
    assert {_select([0, 3, 1, 3], mask=m, u0=u0, ties_random=True) for u0 in np.linspace(0, 0.99, 50)} == {3}


def test_epsilon_zero_is_uniform_random_over_available():
    """The random action is the k-th available one, k = floor(u1 * available): uniform over them."""
    mask = [True, False, True, True]
    acts = np.array([_select([0, 5, 1, 0], mask=mask, epsilon=0.0, u1=u1) for u1 in (np.arange(3000) + 0.5) / 3000])
    np.testing.assert_array_equal(np.bincount(acts, minlength=4), [1000, 0, 1000, 1000])


def test_unseen_random_rule():
    """A row never updated (``touched`` False) gets a random action even at epsilon 1."""
    assert {_select([0, 5, 0], u1=u1, touched=False) for u1 in (0.1, 0.5, 0.9)} == {0, 1, 2}
    assert {_select([0, 5, 0], u1=u1, touched=True) for u1 in (0.1, 0.5, 0.9)} == {1}


def _update(q, row, row2, a, r, terminal, alpha, gamma, next_mask=None, sarsa=False, next_action=0):
    before = q.copy()
    mask = np.ones(q.shape[1], dtype=bool) if next_mask is None else np.asarray(next_mask, dtype=bool)
    dq = update_one(q, row, row2, a, r, terminal, mask, alpha, gamma, sarsa, next_action)
    before[row, a] = q[row, a]
    np.testing.assert_array_equal(q, before)  # only Q(row, a) moves
    return dq


def test_q_update_by_hand():
    for alpha, gamma, want in ((0.5, 0.9, 0.5 * (1 + 0.9 * 4)), (0.1, 0.0, 0.1)):
        q = np.zeros((3, 2))
        q[1] = [2.0, 4.0]
        assert _update(q, 0, 1, 1, 1.0, False, alpha, gamma) == pytest.approx(want)
        assert q[0, 1] == pytest.approx(want)
    # masked max: the 4.0 action unavailable in s'
    q = np.zeros((3, 2))
    q[1] = [2.0, 4.0]
    _update(q, 0, 1, 0, 0.0, False, 1.0, 1.0, next_mask=[True, False])
    assert q[0, 0] == 2.0
    # terminal: no bootstrap
    _update(q, 2, 1, 0, -1.0, True, 1.0, 1.0)
    assert q[2, 0] == -1.0


def test_sarsa_uses_next_action():
    q = np.zeros((2, 2))
    q[1] = [2.0, 4.0]
    _update(q, 0, 1, 0, 0.0, False, 1.0, 0.5, sarsa=True, next_action=0)
    assert q[0, 0] == 1.0
    _update(q, 1, 0, 1, -1.0, True, 1.0, 0.5, sarsa=True)  # terminal: the next action is not read
    assert q[1, 1] == -1.0


def test_episode_log_frame():
    log = EpisodeLog(2, 2)
    # what the loops write: run 0 ends episode 0 after 2 steps (returns -1 -1), run 1 after 2 (-2 -1)
    log.steps[:] = [[2, 1], [2, 0]]
    log.returns[:] = [[-2.0, -1.0], [-3.0, 0.0]]
    log.sum_abs_dq[:] = [[1.0, 0.0], [0.25, 0.0]]
    log.n_states[:] = [[3, 4], [2, 2]]
    log.success[:] = [[True, False], [True, False]]
    log.episode[:] = 2
    assert (log.episode == 2).all()
    df = log.to_frame(condition="x", alpha=[0.1, 0.2])
    r0 = df[(df.run == 0) & (df.episode == 0)].iloc[0]
    assert (r0.steps, r0["return"], r0.sum_abs_dq, r0.n_states, r0.success) == (2, -2.0, 1.0, 3, True)
    r1 = df[(df.run == 1) & (df.episode == 0)].iloc[0]
    assert (r1.steps, r1["return"]) == (2, -3.0)
    assert list(df.alpha.unique()) == [0.1, 0.2] and (df.condition == "x").all()
