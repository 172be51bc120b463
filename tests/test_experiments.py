import numpy as np
import pandas as pd
import pytest

from visrl.analysis.cache import cache_key
from visrl.analysis.experiments import (
    condition_grid,
    final_performance,
    run_conditions,
    total_training_steps,
)
from visrl.core.stats import mean_ci
from visrl.room.engine import RoomCondition

W, H = 160, 120


def test_condition_grid_cross_product():
    grid = condition_grid()
    assert len(grid) == 8
    assert [(c.task, c.start, c.actions) for c in grid[:3]] == [
        ("one_goal", "fixed", "primitive"),
        ("one_goal", "fixed", "extended"),
        ("one_goal", "random", "primitive"),
    ]
    assert grid[0].n_episodes == 300 and grid[-1].n_episodes == 500
    g2 = condition_grid(tasks=["one_goal"], starts=["fixed"], actions=["extended"], n_episodes=[30, 50], gamma=0.5)
    assert [(c.n_episodes, c.epsilon_every, c.gamma) for c in g2] == [(30, 3, 0.5), (50, 5, 0.5)]
    with pytest.raises(ValueError, match="tasks must be a non-empty list"):
        condition_grid(tasks="one_goal")


def test_run_conditions_cache_roundtrip(tmp_path):
    grid = condition_grid(
        tasks=["one_goal"], starts=["random"], actions=["primitive", "extended"], n_episodes=3, max_steps=150
    )
    a = run_conditions(grid, 2, 1, width=W, height=H, return_q=True, cache=True, results_dir=tmp_path)
    files = list(tmp_path.glob("room_*.zip"))
    assert len(files) == 1 and not a.from_cache
    assert not list(tmp_path.glob(".*tmp*"))  # atomic write left no temp file
    b = run_conditions(grid, 2, 1, width=W, height=H, return_q=True, cache=True, results_dir=tmp_path)
    assert b.from_cache
    pd.testing.assert_frame_equal(a.frame, b.frame)
    np.testing.assert_array_equal(a.q[1], b.q[1])
    assert a.q[0].shape == (2, 1080, 3) and a.q[1].shape == (2, 1080, 4)
    # a changed parameter is another cache entry
    run_conditions(grid, 2, 2, width=W, height=H, cache=True, results_dir=tmp_path)
    assert len(list(tmp_path.glob("room_*.zip"))) == 2
    assert set(a.frame.columns) >= {
        "run",
        "episode",
        "steps",
        "sum_abs_dq",
        "return",
        "n_states",
        "success",
        "task",
        "actions",
        "start",
    }


def test_cache_key_depends_on_everything():
    k = cache_key({"a": 1, "b": [1, 2]})
    assert k == cache_key({"b": [1, 2], "a": 1})
    assert k != cache_key({"a": 2, "b": [1, 2]})


def synthetic_frame():
    rows = []
    for cond, offset in ((0, 0.0), (1, 100.0)):
        for run in range(2):
            for ep in range(10):
                rows.append(
                    dict(
                        run=run,
                        episode=ep,
                        steps=ep + run + offset,
                        sum_abs_dq=1.0,
                        **{"return": -ep},
                        n_states=3,
                        success=True,
                        condition=cond,
                        task="one_goal",
                        actions="primitive",
                        start="fixed",
                    )
                )
    return pd.DataFrame(rows)


def test_final_performance_and_totals():
    df = synthetic_frame()
    fp = final_performance(df, block=2)
    r = fp[(fp.condition == 0)].sort_values("run")
    np.testing.assert_allclose(r.steps, [8.5, 9.5])
    tot = total_training_steps(df)
    assert tot[(tot.condition == 0) & (tot.run == 1)].total_steps.item() == sum(range(1, 11))
    m, lo, hi = mean_ci([1.0, 2.0, 3.0])
    assert m == 2.0 and lo < 2.0 < hi


def test_bad_input():
    with pytest.raises(ValueError, match="conditions must be a non-empty list"):
        run_conditions([], 2)
    with pytest.raises(ValueError, match="n_runs must be an integer"):
        run_conditions(RoomCondition(), 0)
    with pytest.raises(ValueError, match="cache must be True or False"):
        run_conditions(RoomCondition(), 1, cache="yes")


def test_run_conditions_chunks_in_process_are_bit_identical():
    # the room and gridworld run_conditions share one convention: (conditions, n_runs, seed, *, ..., client, chunk_runs)
    grid = [
        RoomCondition(
            task="one_goal", actions="extended", start="random", n_episodes=3, epsilon_every=1, max_steps=150
        ),
        RoomCondition(
            task="two_goal",
            actions="primitive",
            start="fixed",
            n_episodes=2,
            epsilon_every=1,
            max_steps=120,
            seed_key=9,
        ),
        RoomCondition(
            task="one_goal", actions="primitive", start="fixed", n_episodes=4, epsilon_every=1, max_steps=100
        ),
    ]
    kw = dict(width=W, height=H, return_q=True, snapshot_episodes=(0, 2, 4), record_runs=(0, 2), record_episodes=(1,))
    ref = run_conditions(grid, 3, 5, **kw)
    assert ref.frame.groupby("condition").run.unique().map(list).tolist() == [[0, 1, 2]] * 3
    for chunk in (1, 2):
        got = run_conditions(grid, 3, 5, chunk_runs=chunk, **kw)
        pd.testing.assert_frame_equal(got.frame, ref.frame, check_exact=True)
        pd.testing.assert_frame_equal(got.trajectories, ref.trajectories, check_exact=True)
        for i in range(3):
            np.testing.assert_array_equal(got.q[i], ref.q[i])
            assert got.snapshots[i].keys() == ref.snapshots[i].keys()
            for e in ref.snapshots[i]:
                np.testing.assert_array_equal(got.snapshots[i][e], ref.snapshots[i][e])
    # run i of a condition is the same run in a smaller sweep
    alone = run_conditions(RoomCondition(**{**grid[1].__dict__, "seed_key": 9}), 3, 5, width=W, height=H)
    sub = ref.frame[ref.frame.condition == 1].drop(columns="condition").reset_index(drop=True)
    pd.testing.assert_frame_equal(alone.frame.drop(columns="condition"), sub, check_exact=True)
    with pytest.raises(ValueError, match="chunk_runs"):
        run_conditions(grid, 2, chunk_runs=0)
