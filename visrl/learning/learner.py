"""Tabular Q-learning and SARSA: epsilon-greedy selection and the TD update, and per-episode metrics.

:func:`select_one` and :func:`update_one` are the one implementation of the two rules; the
compiled loops (the room's :mod:`visrl.room.loop`, the gridworld's engine) call them per run,
and :class:`BatchedQLearner` calls them for a batch of runs stepped from Python (the
textbook loops of the tests). Conventions of the thesis:

- ``epsilon`` is the probability of the **greedy** action (higher epsilon = greedier).
- Q starts at 0; greedy ties go to the lowest action index among the available actions
  (``ties="lowest"``), or with ``ties="random"`` to the k-th of the tied maxima, k drawn
  from the decision's own greedy uniform (no extra draw: the other numbers do not move).
- With ``unseen="random"`` a state whose Q row was never updated gets a uniform random
  action (the room agent's rule); with ``unseen="greedy"`` it is treated like any other.
- Each decision consumes exactly two uniforms of the run's agent stream, numbers ``2d`` and
  ``2d + 1`` of :func:`visrl.core.seeding.counter_uniform` at the run's ``d``-th decision,
  whatever the outcome: a run sees the same numbers alone or in a batch of 1000.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd
from numba import njit

from visrl.core.seeding import counter_uniform, stream_keys
from visrl.core.validation import check_choice, check_int, check_probability

METHODS = ("q", "sarsa")
UNSEEN_RULES = ("greedy", "random")
TIE_RULES = ("lowest", "random")
"""Greedy tie-breaking: lowest available index (the thesis' code) or uniform among the tied maxima."""


def per_run_probabilities(name: str, value, n_runs: int) -> np.ndarray:
    """A probability given as a scalar or one value per run, as an array of shape (n_runs,)."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(n_runs, float(arr))
    if arr.shape != (n_runs,):
        raise ValueError(f"{name} must be a scalar or an array of shape ({n_runs},); got shape {arr.shape}")
    check_probability(name, arr)
    return arr


class BatchedQLearner:
    """Tabular Q-learning (or SARSA) for ``n_runs`` independent agents stepped from Python.

    ``Q[run, state, action]`` of sizes ``n_runs, n_states, n_actions``; ``alpha``, ``gamma``:
    scalars or one value per run, in [0, 1]; ``method``: ``"q"`` (target r + gamma max Q(s'))
    or ``"sarsa"`` (r + gamma Q(s', a')); ``unseen``, ``ties``: see the module docstring;
    ``agent_seeds``: one ``SeedSequence`` per run (the agent streams).
    """

    def __init__(
        self,
        n_runs: int,
        n_states: int,
        n_actions: int,
        *,
        alpha,
        gamma,
        method: str = "q",
        unseen: str = "greedy",
        ties: str = "lowest",
        agent_seeds: Sequence[np.random.SeedSequence],
    ):
        check_int("n_runs", n_runs, min_value=1)
        check_int("n_states", n_states, min_value=1)
        check_int("n_actions", n_actions, min_value=1)
        self.method = check_choice("method", method, METHODS)
        self.unseen = check_choice("unseen", unseen, UNSEEN_RULES)
        self.ties = check_choice("ties", ties, TIE_RULES)
        if len(agent_seeds) != n_runs:
            raise ValueError(f"agent_seeds must hold one SeedSequence per run ({n_runs}); got {len(agent_seeds)}")
        self.n_runs, self.n_states, self.n_actions = n_runs, n_states, n_actions
        self.alpha = per_run_probabilities("alpha", alpha, n_runs)
        self.gamma = per_run_probabilities("gamma", gamma, n_runs)
        self.Q = np.zeros((n_runs, n_states, n_actions))
        # seen: the state was observed (it would have a row in the thesis' Q table);
        # touched: some Q(s, .) was updated (the "unseen state" rule looks at this).
        self.seen = np.zeros((n_runs, n_states), dtype=bool)
        self.touched = np.zeros((n_runs, n_states), dtype=bool)
        self.keys = stream_keys(agent_seeds)
        self.counters = np.zeros(n_runs, dtype=np.int64)
        """numbers drawn so far from each run's agent stream (two per decision)"""

    def _rows(self, states, runs) -> np.ndarray:  # flat rows run * n_states + state
        return np.ascontiguousarray(runs * self.n_states + np.asarray(states, dtype=np.int64), dtype=np.int64)

    def _runs(self, runs) -> np.ndarray:
        return np.arange(self.n_runs) if runs is None else np.asarray(runs, dtype=np.int64)

    def select(self, states, epsilon, mask=None, runs=None) -> np.ndarray:
        """Epsilon-greedy actions of the listed runs (default all); ``mask`` (k, n_actions): the
        actions available in each run's state (None: all)."""
        runs = self._runs(runs)
        k = runs.shape[0]
        if mask is None:
            mask = np.ones((k, self.n_actions), dtype=bool)
        mask = np.ascontiguousarray(mask, dtype=bool)
        if np.any(~mask.any(axis=1)):
            raise ValueError("mask must leave at least one available action for every run")
        eps = np.broadcast_to(np.asarray(epsilon, dtype=np.float64), (k,)).copy()
        out = np.empty(k, dtype=np.int64)
        _select_batch(self, runs, self._rows(states, runs), mask, eps, self.unseen == "random", out)
        return out

    def update(
        self, states, actions, rewards, next_states, terminal, next_mask=None, next_actions=None, runs=None
    ) -> np.ndarray:
        """One TD update per listed run; returns ``|dQ|`` of each.

        A truncated episode (step limit) is not ``terminal``. ``next_mask`` restricts the max to
        the actions available in the next state (so an option never tried there cannot leak its
        0). SARSA needs ``next_actions`` unless every step is terminal.
        """
        runs = self._runs(runs)
        k = runs.shape[0]
        terminal = np.broadcast_to(np.asarray(terminal, dtype=bool), (k,)).copy()
        sarsa = self.method == "sarsa"
        if sarsa and next_actions is None and not terminal.all():
            raise ValueError("next_actions is required when method='sarsa' and a step is not terminal")
        nxt = np.zeros(k, dtype=np.int64) if next_actions is None else np.asarray(next_actions, dtype=np.int64)
        mask = np.ones((k, self.n_actions), dtype=bool) if next_mask is None else np.asarray(next_mask, dtype=bool)
        q, touched, seen = self.Q.reshape(-1), self.touched.reshape(-1), self.seen.reshape(-1)
        rows, rows2 = self._rows(states, runs), self._rows(next_states, runs)
        rewards = np.broadcast_to(np.asarray(rewards, dtype=np.float64), (k,))
        actions = np.broadcast_to(np.asarray(actions, dtype=np.int64), (k,))
        out = np.empty(k)
        for j, i in enumerate(runs):  # a few runs per call: the textbook loops of the tests
            out[j] = update_one(
                q,
                touched,
                seen,
                rows[j],
                rows2[j],
                actions[j],
                rewards[j],
                terminal[j],
                mask[j],
                self.alpha[i],
                self.gamma[i],
                self.n_actions,
                sarsa,
                nxt[j],
            )
        return out


def _select_batch(learner, runs, rows, mask, eps, unseen_random, out) -> None:
    q = learner.Q.reshape(-1, learner.n_actions)
    touched, seen = learner.touched.reshape(-1), learner.seen.reshape(-1)
    ties_random = learner.ties == "random"
    for j, i in enumerate(runs):
        r, c = rows[j], learner.counters[i]
        u0, u1 = counter_uniform(learner.keys[i], c), counter_uniform(learner.keys[i], c + 1)
        out[j] = select_one(q, r, mask[j], eps[j], u0, u1, touched[r] or not unseen_random, ties_random)
        seen[r] = True
        learner.counters[i] = c + 2


# select_one and update_one are declared inline: numba copies them into each compiled loop that
# calls them (the room's, the gridworld's), which is what those loops need for speed (called as
# separate compiled functions they made a gridworld step about 1.3 times slower); from Python
# they are ordinary compiled functions.
@njit(cache=True, inline="always")
def select_one(q, row, mask, epsilon, u0, u1, touched, ties_random=False):
    """Epsilon-greedy action of one run in Q-table row ``row`` of ``q`` (rows, actions):
    greedy when ``u0 < epsilon`` and ``touched`` (the unseen-state rule), else the k-th
    available action with k = floor(u1 * available). Greedy is the lowest index among the
    maxima over the available actions ``mask``; with ``ties_random`` it is the k-th of the
    tied maxima, k = floor(u0 / epsilon * ties), which is uniform because u0 / epsilon is
    uniform in [0, 1) once u0 < epsilon (the rule of the gridworld engine's ``_select``; no
    extra draw, so the run's other random numbers do not move)."""
    n_act = q.shape[1]
    best = 0
    best_q = -np.inf
    n_avail = 0
    for b in range(n_act):
        v = q[row, b] if mask[b] else -np.inf
        if b == 0 or v > best_q:
            best, best_q = b, v
        if mask[b]:
            n_avail += 1
    if u0 < epsilon and touched:
        if ties_random:
            n_ties = 0
            for b in range(n_act):
                if mask[b] and q[row, b] == best_q:
                    n_ties += 1
            if n_ties > 1:
                k = min(int(u0 / epsilon * n_ties), n_ties - 1)
                for b in range(n_act):
                    if mask[b] and q[row, b] == best_q:
                        if k == 0:
                            return b
                        k -= 1
        return best
    k = min(int(u1 * n_avail), n_avail - 1)
    c = -1
    for b in range(n_act):
        if mask[b]:
            c += 1
            if c == k:
                return b
    return n_act - 1


@njit(cache=True, inline="always")
def update_one(
    qflat, touched, seen, row, row2, a, reward, terminal, next_mask, alpha, gamma, n_act, sarsa, next_action
):
    """One TD update: Q(row, a) += alpha (r + gamma * bootstrap - Q(row, a)) with the max over
    the available actions of ``row2`` (Q-learning) or Q(row2, next_action) (SARSA), no
    bootstrap on a terminal step; marks the rows touched / seen; returns ``|dQ|``."""
    if terminal:
        b = 0.0
    elif sarsa:
        b = qflat[row2 * n_act + next_action]
    else:
        b = -np.inf
        for c in range(n_act):
            if next_mask[c]:
                v = qflat[row2 * n_act + c]
                if v > b:
                    b = v
    cell = row * n_act + a
    delta = alpha * (reward + gamma * b - qflat[cell])
    qflat[cell] += delta
    touched[row] = True
    seen[row] = True
    seen[row2] = True
    return abs(delta)


class EpisodeLog:
    """Per-episode metrics of every run (each run moves through its own episodes)."""

    def __init__(self, n_runs: int, n_episodes: int):
        check_int("n_runs", n_runs, min_value=1)
        check_int("n_episodes", n_episodes, min_value=1)
        self.n_runs, self.n_episodes = n_runs, n_episodes
        shape = (n_runs, n_episodes)
        self.steps = np.zeros(shape, dtype=np.int64)
        self.sum_abs_dq = np.zeros(shape)
        self.returns = np.zeros(shape)
        self.n_states = np.zeros(shape, dtype=np.int64)
        self.success = np.zeros(shape, dtype=bool)
        self.episode = np.zeros(n_runs, dtype=np.int64)
        self._steps = np.zeros(n_runs, dtype=np.int64)
        self._dq = np.zeros(n_runs)
        self._ret = np.zeros(n_runs)

    def add_step(self, runs, rewards, abs_dq) -> None:
        runs = np.asarray(runs, dtype=np.int64)
        self._steps[runs] += 1
        self._ret[runs] += rewards
        self._dq[runs] += abs_dq

    def end_episode(self, runs, success, n_states) -> None:
        runs = np.asarray(runs, dtype=np.int64)
        if runs.size == 0:
            return
        ep = self.episode[runs]
        if np.any(ep >= self.n_episodes):
            raise RuntimeError("end_episode called for a run that has finished all its episodes")
        self.steps[runs, ep] = self._steps[runs]
        self.sum_abs_dq[runs, ep] = self._dq[runs]
        self.returns[runs, ep] = self._ret[runs]
        self.n_states[runs, ep] = n_states
        self.success[runs, ep] = success
        self._steps[runs] = 0
        self._dq[runs] = 0.0
        self._ret[runs] = 0.0
        self.episode[runs] += 1

    def done(self) -> np.ndarray:
        return self.episode >= self.n_episodes

    def subset(self, runs, n_episodes: int) -> EpisodeLog:
        """The log of the listed runs' first ``n_episodes`` episodes (runs renumbered 0..k-1)."""
        runs = np.asarray(runs, dtype=np.int64)
        out = EpisodeLog(runs.size, n_episodes)
        for name in ("steps", "sum_abs_dq", "returns", "n_states", "success"):
            setattr(out, name, getattr(self, name)[runs, :n_episodes].copy())
        out.episode = np.minimum(self.episode[runs], n_episodes)
        return out

    def to_frame(self, **conditions) -> pd.DataFrame:
        """Tidy frame, one row per (run, episode); ``conditions`` (scalars or one value per run) become columns."""
        n, e = self.n_runs, self.n_episodes
        df = pd.DataFrame(
            {
                "run": np.repeat(np.arange(n), e),
                "episode": np.tile(np.arange(e), n),
                "steps": self.steps.ravel(),
                "sum_abs_dq": self.sum_abs_dq.ravel(),
                "return": self.returns.ravel(),
                "n_states": self.n_states.ravel(),
                "success": self.success.ravel(),
            }
        )
        for name, value in conditions.items():
            arr = np.asarray(value)
            if arr.ndim == 0:
                df[name] = value
            elif arr.shape == (n,):
                df[name] = np.repeat(arr, e)
            else:
                raise ValueError(
                    f"condition {name!r} must be a scalar or hold one value per run ({n}); got shape {arr.shape}"
                )
        return df
