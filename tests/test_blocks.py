"""visrl.analysis.blocks: the one block-mean and final-block convention, and the wrappers that use it."""

import numpy as np
import pandas as pd
import pytest

from visrl.analysis import blocks


def frame(n_runs=3, n_episodes=10, conditions=("a", "b")):
    rows = []
    for k, c in enumerate(conditions):
        for run in range(n_runs):
            for ep in range(n_episodes):
                rows.append(
                    {
                        "condition": c,
                        "run": run,
                        "episode": ep,
                        "steps": 100 * k + 10 * run + ep,
                        "success": ep % 2 == 0,
                    }
                )
    return pd.DataFrame(rows)


def test_block_means_label_is_the_block_end():
    df = frame(n_episodes=10)
    bm = blocks.block_means(df, "steps", 4, by=["condition"])
    a0 = bm[(bm.condition == "a") & (bm.run == 0)]
    assert a0.block.tolist() == [0, 1, 2] and a0.episode.tolist() == [4, 8, 10]  # last block partial: 2 episodes
    np.testing.assert_allclose(a0.steps, [1.5, 5.5, 8.5])
    assert list(bm.columns) == ["condition", "run", "block", "episode", "steps"]
    full = blocks.block_means(df, "steps", 4, by=["condition"], complete=True)
    assert full.block.max() == 1
    sums = blocks.block_means(df[df.condition == "a"], ["steps"], 5, stat="sum")
    assert sums.steps.iloc[0] == sum(range(5))
    with pytest.raises(ValueError, match="block must be an integer"):
        blocks.block_means(df, "steps", 0)
    with pytest.raises(ValueError, match="frame must have the columns"):
        blocks.block_means(df.drop(columns="run"), "steps", 2)


def test_group_order_is_kept():
    df = pd.concat([frame(conditions=("z",)), frame(conditions=("a",))], ignore_index=True)
    assert blocks.block_curves(df, "steps", 5, ["condition"]).condition.tolist() == ["z", "z", "a", "a"]


def test_grouped_run_means_and_curves():
    c = blocks.block_curves(frame(), "steps", 5, ["condition"])
    assert set(c.columns) == {"condition", "block", "episode", "mean", "lo", "hi", "n_runs"}
    # the grouped run means: runs 0, 10, 20 -> +10; episodes 0..4 -> 2
    np.testing.assert_allclose(c[c.condition == "a"]["mean"], [12.0, 17.0])
    assert (c.lo < c["mean"]).all() and (c.n_runs == 3).all()


def test_final_block_default_is_the_last_fifth():
    assert blocks.final_block_size(300) == 60 and blocks.final_block_size(500) == 100
    assert blocks.final_block_size(4) == 1 and blocks.final_block_size(10, block=3) == 3
    assert blocks.final_block_size(35) == 7  # 35 * 0.2 = 7.000000000000001 in floating point
    df = pd.concat(
        [frame(n_episodes=10, conditions=("a",)), frame(n_episodes=20, conditions=("b",))], ignore_index=True
    )
    last = blocks.final_block(df, by=["condition"])
    assert set(last[last.condition == "a"].episode) == {8, 9} and set(last[last.condition == "b"].episode) == {
        16,
        17,
        18,
        19,
    }
    fm = blocks.final_means(df, "steps", by=["condition"])
    np.testing.assert_allclose(fm[fm.condition == "a"].steps, [8.5, 18.5, 28.5])
    assert list(fm.columns) == ["condition", "run", "steps"]
    per_run = blocks.final_block(df.iloc[:-1], block=2, by=["condition", "run"])  # run 2 of b lost its last episode
    assert set(per_run[(per_run.condition == "b") & (per_run.run == 2)].episode) == {17, 18}


def test_wrappers_keep_their_numbers():
    from visrl.analysis.experiments import final_performance
    from visrl.gridworld.measures import (
        last_episodes,
        performance,
        steps_to_final,
    )

    df = frame()
    fp = final_performance(df.assign(n_states=1, sum_abs_dq=1.0, **{"return": 0.0}))
    np.testing.assert_allclose(fp[fp.condition == "b"].steps, [108.5, 118.5, 128.5])
    assert len(last_episodes(df[df.condition == "a"], 3)) == 9
    assert performance(df, 8).perf.tolist() == [8.5, 18.5, 28.5, 108.5, 118.5, 128.5]
    st = steps_to_final(df[df.condition == "a"], block=5, tolerance=0.5)
    assert st.episodes_to_final.tolist() == [5, 5, 5] and st.steps_to_final.tolist() == [10, 60, 110]
