"""The corridor study (notebook 04): the two-goal agent in a T-shaped corridor, and its baseline.

The corridor task starts at the stem's dead end; the red goal hangs at the East end of the
crossbar, hidden until the drone reaches it, and a blue beacon (rewarded as a goal but without the
+100 for its visit, docs/method.md §6.5) hangs straight up the stem. :func:`corridor_condition` is the training condition of docs/method.md §8.5;
:func:`rule_based_corridor` flies the **two-goal** rule set of docs/method.md §7.1 unchanged on
the corridor's state (reconstruction: the thesis defines the controller for one and two goals
only), which heads for the beacon until it is visited or red shows.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from visrl.room.controllers import EPISODE_COLUMNS, RolloutParams, rollout
from visrl.room.engine import RoomCondition
from visrl.scene.tasks import get_task


def corridor_condition(n_episodes: int = 500, epsilon_every: int = 50, **fields):
    """The corridor training condition: two-goal agent (extended actions), fixed start."""
    return RoomCondition(
        task="corridor", actions="extended", start="fixed", n_episodes=n_episodes, epsilon_every=epsilon_every, **fields
    )


def rule_based_corridor(x0, y0, h0, *, camera=None, **params) -> pd.DataFrame:
    """Fly the two-goal rule-based controller in the corridor from each start
    (:func:`visrl.room.controllers.rollout`; ``params``: fields of
    :class:`~visrl.room.controllers.RolloutParams`) until the red goal is visited, the episode
    provably loops, or ``max_steps``. One row per start: x0, y0, h0, the
    :data:`~visrl.room.controllers.EPISODE_COLUMNS`, and ``path`` (list of (x, y) after every
    step, start included) with ``record_paths``.
    """
    params = RolloutParams(**params)
    starts = {"x0": np.ravel(x0).astype(float), "y0": np.ravel(y0).astype(float), "h0": np.ravel(h0)}
    res = rollout(get_task("corridor"), *starts.values(), params=params, camera=camera)
    df = pd.DataFrame({**starts, **{k: res[k] for k in EPISODE_COLUMNS}})
    if params.record_paths:
        df["path"] = [[tuple(p) for p in path] for path in res["paths"]]
    return df
