"""Tabular Q-learning and SARSA: epsilon-greedy selection, the TD update (the one implementation of
each, called per run by the compiled loops), and per-episode metrics. Conventions of the thesis:

- ``epsilon`` is the probability of the **greedy** action (higher epsilon = greedier).
- Q starts at 0; greedy ties go to the lowest action index among the available actions
  (``ties="lowest"``), or with ``ties="random"`` to the k-th of the tied maxima, k drawn
  from the decision's own greedy uniform (no extra draw: the other numbers do not move).
- A state whose Q row was never updated (``touched`` False) gets a uniform random action
  (the room agent's rule); a caller passing ``touched=True`` treats it like any other.
- Each decision consumes exactly two uniforms of the run's agent stream, numbers ``2d`` and
  ``2d + 1`` of :func:`visrl.core.seeding.counter_uniform` at the run's ``d``-th decision,
  whatever the outcome: a run sees the same numbers alone or in a batch of 1000.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from numba import njit

from visrl.core.validation import check_int

METHODS = ("q", "sarsa")
TIE_RULES = ("lowest", "random")
"""Greedy tie-breaking: lowest available index (the thesis' code) or uniform among the tied maxima."""


# select_one and update_one are declared inline: numba copies them into each compiled loop that
# calls them (the room's, the gridworld's); from Python they are ordinary compiled functions. They
# take as few arrays as they can: every array an inlined function takes is reference-counted on
# each call where LLVM cannot prune the pair (update_one once took the touched and seen rows too,
# and a gridworld step ran about 1.25 times slower for it).
@njit(cache=True, inline="always")
def select_one(q, row, mask, epsilon, u0, u1, touched, ties_random=False):
    """Epsilon-greedy action in row ``row`` of ``q`` over the available actions ``mask``:
    greedy when ``u0 < epsilon`` and ``touched``, else the k-th available with k = floor(u1 *
    available). ``ties_random``: the k-th tied maximum, k = floor(u0 / epsilon * ties), uniform
    because u0 / epsilon is uniform in [0, 1) once u0 < epsilon."""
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
def update_one(q, row, row2, a, reward, terminal, next_mask, alpha, gamma, sarsa, next_action):
    """One TD update of Q(row, a), bootstrapped (unless ``terminal``) on the max over the available
    actions ``next_mask`` of ``row2`` (Q-learning) or Q(row2, next_action) (SARSA); returns ``|dQ|``.
    The caller marks ``row`` updated (its ``touched``) and the rows observed."""
    if terminal:
        b = 0.0
    elif sarsa:
        b = q[row2, next_action]
    else:
        b = -np.inf
        for c in range(q.shape[1]):
            if next_mask[c] and q[row2, c] > b:
                b = q[row2, c]
    delta = alpha * (reward + gamma * b - q[row, a])
    q[row, a] += delta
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
        columns = {
            "run": np.repeat(np.arange(n), e),
            "episode": np.tile(np.arange(e), n),
            "steps": self.steps.ravel(),
            "sum_abs_dq": self.sum_abs_dq.ravel(),
            "return": self.returns.ravel(),
            "n_states": self.n_states.ravel(),
            "success": self.success.ravel(),
        }
        for name, value in conditions.items():
            arr = np.asarray(value)
            if arr.ndim == 0:
                columns[name] = value  # broadcast by pandas
            elif arr.shape == (n,):
                columns[name] = np.repeat(arr, e)
            else:
                raise ValueError(
                    f"condition {name!r} must be a scalar or hold one value per run ({n}); got shape {arr.shape}"
                )
        return pd.DataFrame(columns)  # at once: a column added to a frame costs about 1 ms
