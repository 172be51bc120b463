"""Notebook 01's chapter helpers: declared rules, multi-part claims, curve fits, side-by-side rows."""

import numpy as np
import pandas as pd
import pytest

from visrl.analysis.claims import Difference, Findings
from visrl.chapters import ch01_gridworld as ch


def test_declared_rules_fit_and_about_band():
    assert ch.declared().to_string().count("\n") >= 5
    assert max(len(line) for line in ch.declared().to_string().splitlines()) <= 100
    assert ch.about_band(30) == pytest.approx((24.0, 37.5))


def test_all_of_needs_every_part():
    rng = np.random.default_rng(0)
    low, high = rng.normal(0, 1, 20), rng.normal(10, 1, 20)
    f = Findings("t")
    both = f.judge(
        "both",
        "both parts",
        ch.AllOf({"a": Difference(high, low, "greater"), "b": Difference(low, high, "less")}),
        kind="check",
    )
    assert both.verdict == "reproduced"
    against = f.judge(
        "against",
        "one part against",
        ch.AllOf({"a": Difference(high, low, "greater"), "b": Difference(high, low, "less")}),
        kind="check",
    )
    assert against.verdict == "not reproduced"
    few = f.judge("few", "one run", ch.AllOf({"a": Difference(high[:1], low[:1], "greater")}), kind="check")
    assert few.verdict == "not shown"


def test_shape_fit_tells_a_parabola_from_a_line():
    x = np.linspace(0, 1, 5)
    q = ch.shape_fit(x, (x - 0.5) ** 2)
    assert q["r2_quadratic"] == pytest.approx(1.0) and q["r2_linear"] < 0.1
    lin = ch.shape_fit(x, 3 * x + 1)
    assert lin["r2_linear"] == pytest.approx(1.0) and lin["slope"] == pytest.approx(3.0)


def test_derived_side_by_side_verdicts_and_single_run():
    a, b = np.full(5, 300.0) + np.arange(5), np.full(5, 100.0) + np.arange(5)
    spec = dict(
        measure="m", task="one_goal", condition="size=20", kind="ratio", a=a, b=b, thesis=3.0, band=ch.about_band(3.0)
    )
    frame, table = ch.derived_side_by_side([spec], "t", "title")
    assert table["rows"][0]["verdict"] == "reproduced"  # 302 / 102 = 2.96, inside [2.4, 3.75]
    assert frame["n"].iloc[0] == 5
    diff = dict(spec, kind="difference", thesis=200.0, band=ch.about_band(200.0))
    _, t2 = ch.derived_side_by_side([diff], "t", "title")
    assert t2["rows"][0]["verdict"] == "reproduced" and t2["rows"][0]["visrl_mean"] == pytest.approx(200.0)
    _, t1 = ch.derived_side_by_side([dict(diff, a=a[:1], b=b[:1])], "t", "title")
    assert t1["rows"][0]["verdict"] == "not shown"


def test_table41_runs_columns():
    rows = []
    for state, eps in (("absolute", 0.6), ("vision", 0.6), ("vision", 0.0)):
        for run in range(2):
            for ep in range(10):
                rows.append(
                    {
                        "condition": f"{state}{eps}",
                        "run": run,
                        "episode": ep,
                        "size": 20,
                        "state": state,
                        "epsilon": eps,
                        "steps": 100 - ep,
                        "n_states": 5 + ep,
                    }
                )
    t = ch.table41_runs(pd.DataFrame(rows), last=5, block=2)
    assert set(t.state) == {"absolute", "vision", "random"} and len(t) == 6
    assert set(t.policy) == {"learned", "random"}
    assert t.mean_steps_last_100.iloc[0] == pytest.approx(93.0) and t.distinct_states.iloc[0] == 14


def test_table41_below_share_filters_by_state_and_world_size():
    t41 = pd.DataFrame(
        {
            "state": ["vision"] * 4 + ["random"] * 2,
            "size": [20, 20, 60, 60, 60, 60],
            "mean_steps_last_100": [100.0, 200.0, 900.0, 1000.0, 4000.0, 5000.0],
        }
    )
    frame = pd.DataFrame(
        {"condition": ["vision / 20", "vision / 60", "60 / random"], "thesis": ["150", "1,502", "4,628"]}
    )
    # 20 x 20: one of two runs below 150; 60 x 60: both below 1,502 (the 20 x 20 runs do not count)
    assert ch.share_below(t41, frame, "mean_steps_last_100") == [0.5, 1.0, 0.5]
    swapped = frame.assign(condition=["20 / vision", "60 / vision", "60 / random"])  # either order of the keys
    assert ch.share_below(t41, swapped, "mean_steps_last_100") == [0.5, 1.0, 0.5]
