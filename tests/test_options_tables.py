"""The tables behind notebook 03's figures (greedy actions per state, outliers, final block): visrl.analysis.options."""

import numpy as np
import pandas as pd
import pytest

from visrl.analysis.blocks import final_block
from visrl.analysis.options import (
    greedy_action_shares,
    greedy_actions,
    outlier_shares,
    outlier_table,
)
from visrl.vision.encoder import state_index

BLIND = int(state_index(np.array([0, 0, 0, 0, 0, 0])))  # nothing seen: the option is available
RED_CENTRE = int(state_index(np.array([0, 1, 0, 1, 0, 0])))  # option unavailable


def test_greedy_actions_masks_the_option_and_marks_unseen_states():
    q = np.zeros((2, 1080, 4))
    q[0, BLIND] = [-5.0, -3.0, -4.0, -1.0]  # option best where available
    q[0, RED_CENTRE] = [-2.0, -3.0, -3.0, 9.0]  # the 9 sits on an unavailable option
    q[1, BLIND] = [-1.0, -1.0, -2.0, -3.0]  # tie between forward and left -> forward
    g = greedy_actions(q, extended=True)
    assert g[0, BLIND] == 3 and g[0, RED_CENTRE] == 0 and g[1, BLIND] == 0
    assert g[1, RED_CENTRE] == -1  # never updated in run 1
    assert greedy_actions(q[:, :, :3], extended=False)[0, BLIND] == 1  # primitive set: no option
    with pytest.raises(ValueError, match="q must have shape"):
        greedy_actions(np.zeros((1080, 4)), extended=True)


def test_greedy_action_shares_sum_to_one():
    q = np.zeros((4, 1080, 4))
    q[:3, BLIND, 2] = 1.0  # three runs turn right, one never saw the state
    shares = greedy_action_shares(q, extended=True).set_index("state")
    row = shares.loc[BLIND]
    assert row.right == 0.75 and row.unseen == 0.25 and row.n_runs_seen == 3
    assert row[["forward", "left", "right", "option", "unseen"]].sum() == pytest.approx(1.0)
    assert row.state_string == "0,0,0;0;0;0"


def test_final_block_and_tukey_outliers():
    frame = pd.DataFrame(
        {
            "task": "one_goal",
            "condition": np.repeat([0, 1], 10),
            "actions": np.repeat(["primitive", "extended"], 10),
            "episode": np.tile(np.arange(10), 2),
            "steps": np.r_[np.full(10, 14), [14] * 9 + [400]],
            "success": True,
        }
    )
    final = final_block(frame, by=["task", "condition"])
    assert sorted(final.episode.unique()) == [8, 9] and len(final) == 4
    table = outlier_table(final).set_index("actions")
    assert table.loc["extended", "n_outliers"] == 1 and table.loc["primitive", "n_outliers"] == 0
    assert table.loc["extended", "max"] == 400


def test_outlier_shares_per_run_with_an_interval():
    rows = []
    for a, bad in (("primitive", [0, 1, 2]), ("extended", [])):
        for run in range(3):
            for ep in range(5):
                rows.append(
                    {
                        "task": "one_goal",
                        "actions": a,
                        "run": run,
                        "episode": ep,
                        "success": True,
                        "steps": 500 if (run in bad and ep == 4) else 14,
                    }
                )
    final = pd.DataFrame(rows)
    per_run, summary = outlier_shares(final, fences=outlier_table(final))
    assert per_run[per_run.actions == "primitive"].outlier_share.tolist() == [0.2, 0.2, 0.2]
    s = summary.set_index("actions")
    assert s.loc["primitive", "mean"] == pytest.approx(0.2) and s.loc["extended", "mean"] == 0.0
    assert (s.n_runs == 3).all()


def test_rule_agreement_per_run_counts_right_turns_as_the_option():
    from visrl.analysis.options import rule_agreement_per_run
    from visrl.room.controllers import rule_actions
    from visrl.vision.encoder import state_from_index

    rule = int(rule_actions(state_from_index(np.array([BLIND])), 1)[0])
    q = np.zeros((3, 1080, 4))
    q[0, BLIND, rule] = 1.0  # the rule's own action
    q[1, BLIND, 2] = 1.0  # a right turn (the option's motion when the rule says option)
    q[1, BLIND, 3] = 0.5
    agree = rule_agreement_per_run(q, True, 1, [BLIND])
    assert agree[0] == 1.0 and np.isnan(agree[2])
    assert agree[1] == (1.0 if rule in (2, 3) else 0.0)


def test_option_factor_table_and_ratio_interval():
    from visrl.analysis.options import option_factor_table, ratio_interval

    m, lo, hi = ratio_interval(np.array([20.0, 22, 24, 26]), np.array([10.0, 11, 12, 13]))
    assert m == pytest.approx(2.0) and lo < 2.0 < hi
    assert np.isnan(ratio_interval([1.0], [2.0])[1])
    tts = pd.DataFrame(
        {
            "task": "one_goal",
            "actions": ["primitive"] * 4 + ["extended"] * 4,
            "run": list(range(4)) * 2,
            "total_steps": [250.0, 251, 249, 250, 100, 101, 99, 100],
        }
    )
    frame, table = option_factor_table(tts, {"one_goal": (2.0, 3.125)}, {"one_goal": 2.5})
    assert table["rows"][0]["verdict"] == "reproduced" and frame["verdict"].iloc[0] == "reproduced"
    assert len(frame.to_string().splitlines()[0]) <= 100
