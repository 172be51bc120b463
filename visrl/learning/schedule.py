"""The exploration schedule of thesis §4: epsilon (probability of the greedy action) per episode."""

from __future__ import annotations

import numpy as np

from visrl.core.validation import check_choice, check_int, check_probability, check_range

#: thesis §4: episodes per task (flight: 100)
TASK_EPISODES = {"one_goal": 300, "two_goal": 500, "corridor": 500, "flight": 100}


def epsilon_schedule(
    task_or_n_episodes, start: float = 0.6, step: float = 0.05, every: int | None = None
) -> np.ndarray:
    """Epsilon of every episode: ``start + step * (e // every)``, capped at 1.

    ``task_or_n_episodes``: a key of :data:`TASK_EPISODES` or a number of episodes. ``every`` defaults
    to a tenth of the episodes (thesis: 30 for one goal, 50 for two goals, 10 for flights; the
    episodes-needed study's 3, 5, 10, 20, 30), so the last fifth is fully greedy.
    """
    if isinstance(task_or_n_episodes, str):
        check_choice("task_or_n_episodes", task_or_n_episodes, tuple(TASK_EPISODES))
        n = TASK_EPISODES[task_or_n_episodes]
    else:
        n = check_int("task_or_n_episodes", task_or_n_episodes, min_value=1)
    check_probability("start", start)
    check_range("step", step, 0.0, 1.0)
    if every is None:
        every = max(n // 10, 1)
    check_int("every", every, min_value=1)
    eps = start + step * (np.arange(n) // every)
    # rounding: 0.6 + 8 * 0.05 is 1.0000000000000002 in floats; the schedule means 1.0
    return np.minimum(np.round(eps, 12), 1.0)
