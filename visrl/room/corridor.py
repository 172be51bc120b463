"""The corridor study (notebook 04): the two-goal agent in the T-shaped corridor (docs/method.md §8.5), and
the **two-goal** rule set of §7.1 flown unchanged on the corridor's state as its baseline (reconstruction:
the thesis defines the controller for one and two goals only)."""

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
    """:func:`visrl.room.controllers.rollout` in the corridor from each start (``params``: fields of
    :class:`~visrl.room.controllers.RolloutParams`): one row per start, x0, y0, h0, the
    :data:`~visrl.room.controllers.EPISODE_COLUMNS` and, with ``record_paths``, ``path``."""
    params = RolloutParams(**params)
    starts = {"x0": np.ravel(x0).astype(float), "y0": np.ravel(y0).astype(float), "h0": np.ravel(h0)}
    res = rollout(get_task("corridor"), *starts.values(), params=params, camera=camera)
    df = pd.DataFrame({**starts, **{k: res[k] for k in EPISODE_COLUMNS}})
    if params.record_paths:
        df["path"] = [[tuple(p) for p in path] for path in res["paths"]]
    return df
