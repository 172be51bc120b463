"""Tests of the corridor study helpers (visrl.room.corridor)."""

from __future__ import annotations

import numpy as np
import pytest

from visrl.room.corridor import corridor_condition, rule_based_corridor
from visrl.scene.tasks import get_task, random_starts


def test_corridor_condition_is_the_spec_schedule():
    c = corridor_condition()
    assert (c.task, c.actions, c.start, c.n_episodes, c.epsilon_every) == ("corridor", "extended", "fixed", 500, 50)
    eps = c.epsilons()
    assert eps[0] == 0.6 and eps[49] == 0.6 and eps[50] == pytest.approx(0.65) and np.all(eps[400:] == 1.0)


def test_rule_based_corridor_fixed_start_deterministic_and_reaches_goal():
    task = get_task("corridor")
    x0, y0, h0 = task.fixed_start
    a = rule_based_corridor([x0], [y0], [h0], width=160, height=120, record_paths=True)
    b = rule_based_corridor([x0], [y0], [h0], width=160, height=120, record_paths=True)
    assert a.drop(columns="path").equals(b.drop(columns="path"))
    row = a.iloc[0]
    assert row.steps == row.n_forward + row.n_turn
    assert len(row.path) == row.steps + 1
    if row.success:  # the goal is in the crossbar's East end: the path must end there
        assert row.path[-1][1] > 1.9 and row.path[-1][0] > 1.0
    assert not (row.success and row.looped)


def test_rule_based_corridor_random_starts_end_by_goal_loop_or_limit():
    task = get_task("corridor")
    x, y, h = random_starts(task, np.random.default_rng(0), 30)
    df = rule_based_corridor(x, y, h, width=160, height=120, max_steps=300)
    assert len(df) == 30
    ended = df.success | df.looped | (df.steps >= 300)
    assert ended.all()
    assert not (df.success & df.looped).any()
    assert (df.loop_length[df.looped] > 0).all() and (df.loop_length[~df.looped] == 0).all()


def test_rule_based_corridor_bad_input():
    with pytest.raises(ValueError, match="equal length"):
        rule_based_corridor([0.0, 0.0], [-3.0], [8])
    with pytest.raises(ValueError, match="h0"):
        rule_based_corridor([0.0], [-3.0], [16])
    with pytest.raises(ValueError, match="pose"):
        rule_based_corridor([3.0], [-3.0], [8])  # outside the stem
    with pytest.raises(ValueError, match="max_steps"):
        rule_based_corridor([0.0], [-3.0], [8], max_steps=0)
