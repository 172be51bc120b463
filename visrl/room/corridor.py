"""The corridor study (notebook 04): the two-goal agent in a T-shaped corridor, and its baseline.

The corridor task starts at the stem's dead end; the red goal hangs at the East end of the
crossbar, hidden until the drone reaches it, and a blue beacon that earns nothing hangs straight
up the stem. :func:`corridor_condition` is the training condition of docs/method.md §8.5;
:func:`rule_based_corridor` flies the **two-goal** rule set of docs/method.md §7.1 unchanged on
the corridor's state (reconstruction, :func:`visrl.room.controllers.rule_set_goals`: the thesis
defines the controller for one and two goals only), which heads for the beacon until red shows.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from visrl.core.validation import check_range
from visrl.room.controllers import RolloutParams, rollout
from visrl.room.engine import RoomCondition
from visrl.scene.tasks import get_task


def corridor_condition(n_episodes: int = 500, epsilon_every: int = 50, **fields):
    """The corridor training condition: two-goal agent (extended actions), fixed start."""

    return RoomCondition(
        task="corridor", actions="extended", start="fixed", n_episodes=n_episodes, epsilon_every=epsilon_every, **fields
    )


def rule_based_corridor(
    x0,
    y0,
    h0,
    *,
    max_steps: int = 5000,
    width: int = 800,
    height: int = 600,
    fov_deg: float = 90.0,
    camera=None,
    record_paths: bool = False,
) -> pd.DataFrame:
    """Fly the two-goal rule-based controller in the corridor from each start until the red
    goal is visited, the episode provably loops, or ``max_steps``.

    The flight is :func:`visrl.room.controllers.rollout` (exact loop detection, the environment's
    own step rules); this returns it as one row per start: x0, y0, h0, steps, success,
    looped, loop_length, n_forward, n_turn, n_wall_hits, and ``path`` (list of (x, y) after
    every step, start included) with ``record_paths``.
    """

    check_range("fov_deg", fov_deg, 0.0, 180.0, lo_open=True, hi_open=True)
    params = RolloutParams(
        max_steps=max_steps, use_option=True, width=width, height=height, fov_deg=fov_deg, record_paths=record_paths
    )
    starts = {
        "x0": np.array(x0, dtype=float).ravel(),
        "y0": np.array(y0, dtype=float).ravel(),
        "h0": np.array(h0).ravel(),
    }
    res = rollout(get_task("corridor"), starts["x0"], starts["y0"], starts["h0"], params=params, camera=camera)
    df = pd.DataFrame(
        {
            **starts,
            **{k: res[k] for k in ("steps", "success", "looped", "loop_length", "n_forward", "n_turn", "n_wall_hits")},
        }
    )
    if record_paths:
        df["path"] = [[tuple(p) for p in path] for path in res["paths"]]
    return df
