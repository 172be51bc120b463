"""The tests and data helpers the issue-19 thesis claims need (chapters 01, 02, 03, 05, 06)."""

import numpy as np
import pandas as pd
import pytest

from visrl.analysis.thesis import claims
from visrl.chapters import ch01_gridworld as ch01
from visrl.chapters import ch02_rooms as ch02
from visrl.chapters import ch03_options as ch03
from visrl.chapters import ch05_rgb_yuv as ch05
from visrl.chapters import ch06_sim_to_real as ch06


def _verdict(test):
    out = test.evaluate(0.05)
    return out.decide(out.p_value)


def test_trend_follows_the_sign_and_can_fail():
    x = np.repeat([0.7, 0.8, 0.9, 0.99], 10)
    rng = np.random.default_rng(0)
    falling = 50_000 - 40_000 * x + rng.normal(0, 1000, x.size)
    assert _verdict(ch03.Trend(x, falling, "decreasing")) == "reproduced"
    assert _verdict(ch03.Trend(x, -falling, "decreasing")) == "not reproduced"
    assert _verdict(ch03.Trend(x, rng.normal(0, 1, x.size), "decreasing")) == "not shown"
    with pytest.raises(ValueError, match="direction"):
        ch03.Trend(x, falling, "down").evaluate(0.05)
    with pytest.raises(ValueError, match="distinct"):
        ch03.Trend(np.ones(5), np.arange(5.0)).evaluate(0.05)


def test_none_above_against_the_thesis_zero():
    clean = {"100 episodes": np.full(50, 14.0), "300 episodes": np.full(50, 14.0)}
    assert _verdict(ch02.NoneAbove(clean)) == "reproduced"
    few = {"100 episodes": np.r_[np.full(48, 14.0), 25.0, 30.0]}
    assert _verdict(ch02.NoneAbove(few)) == "not shown"  # 2 of 50 vs 0 of 50: Fisher cannot tell
    many = {"100 episodes": np.r_[np.full(35, 14.0), np.full(15, 40.0)]}
    assert _verdict(ch02.NoneAbove(many)) == "not reproduced"


def test_at_least_one_is_a_count():
    assert ch02.at_least_one(1, 50, "runs").evaluate(0.05).decide(None) == "reproduced"
    assert ch02.at_least_one(0, 50, "runs").evaluate(0.05).decide(None) == "not reproduced"


def test_last_episode_steps_and_final_block_sd():
    f = pd.DataFrame(
        {
            "n_episodes": [30] * 6,
            "run": [0, 0, 0, 1, 1, 1],
            "episode": [0, 1, 2, 0, 2, 1],
            "steps": [50, 40, 21, 60, 12, 30],
        }
    )
    last = ch02.last_episode_steps(f)
    assert last.steps.tolist() == [21, 12]
    g = pd.DataFrame(
        {
            "task": "two_goal",
            "start": "fixed",
            "actions": "extended",
            "run": np.repeat([0, 1], 10),
            "episode": np.tile(np.arange(10), 2),
            "steps": np.r_[np.full(8, 99), 10, 14, np.full(8, 99), 20, 20],
        }
    )
    sd = ch02.final_block_sd(g)  # final block: the last 2 of 10 episodes
    assert sd.steps.round(3).tolist() == [round(np.std([10, 14], ddof=1), 3), 0.0]


def test_shape_verdict():
    x = np.array([0.25, 0.5, 0.75, 1.0])
    assert ch01.shape_verdict(ch01.shape_fit(x, 100 - 40 * x), "linear_improving")[0] == "reproduced"
    assert ch01.shape_verdict(ch01.shape_fit(x, 100 + 40 * x), "linear_improving")[0] == "not reproduced"
    u = 50 + 200 * (x - 0.6) ** 2
    assert ch01.shape_verdict(ch01.shape_fit(x, u), "quadratic_u")[0] == "reproduced"
    assert ch01.shape_verdict(ch01.shape_fit(x, -u), "quadratic_u")[0] == "not reproduced"
    with pytest.raises(ValueError, match="shape"):
        ch01.shape_verdict(ch01.shape_fit(x, u), "cubic")


def test_flight_helpers():
    n = 100
    frame = pd.DataFrame({"run": np.repeat([0, 1], n), "episode": np.tile(np.arange(n), 2)})
    frame["steps"] = np.where(frame.episode >= 80, 20, np.where(frame.episode >= 70, 15, 30))
    gb = ch06.greed_blocks(frame)  # the flight schedule is fully greedy from episode 80
    assert gb.greedy.tolist() == [20, 20] and gb.before.tolist() == [15, 15]
    study = pd.concat([frame.assign(variant="emulated flight"), frame.assign(variant="simulation", steps=9)])
    mx = ch06.max_steps(study)
    assert mx["emulated flight"].tolist() == [30, 30] and mx["simulation"].tolist() == [9, 9]


def test_learning_sd_leaves_out_the_final_block():
    n = 10
    learn = pd.DataFrame({"key": "all", "rule": "yuv", "run": 0, "episode": np.arange(n)})
    learn["steps"] = np.r_[np.arange(8.0), 500.0, 500.0]
    sd = ch05.learning_sd(learn)
    assert sd.sd.iloc[0] == pytest.approx(np.std(np.arange(8.0), ddof=1))


def test_declarations_name_claims_of_the_csv():
    ids = set(claims()["claim_id"])
    for mod in (ch01, ch02, ch03, ch05, ch06):
        checks = {c[0] for c in getattr(mod, "ISSUE19_CHECKS", ())}
        declared = {c[0] for c in mod.ISSUE19_CLAIMS} | checks
        assert declared - checks <= ids, (mod.__name__, declared - checks - ids)
        assert not (checks & ids), "a project check is not a thesis claim"
