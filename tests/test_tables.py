"""visrl.analysis.tables: the thesis' values side by side with visrl's, and narrow frames."""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from visrl.analysis.claims import Findings
from visrl.analysis.tables import narrow, parse_rule, side_by_side
from visrl.core.notebook import use_page_width


def thesis():
    rows = [
        ("Table 1", t, s, a, "steps_to_goal", v)
        for t, s, a, v in [
            ("one_goal", "fixed", "primitive", 14.89),
            ("one_goal", "fixed", "extended", 14.91),
            ("one_goal", "random", "primitive", 24.22),
            ("one_goal", "random", "extended", 19.27),
        ]
    ]
    df = pd.DataFrame(rows, columns=["where", "task", "start", "actions", "measure", "value"])
    df["condition"] = "start=" + df.start + ";actions=" + df.actions
    df["chapter"], df["unit"], df["note"] = "2", "steps", ""
    return df[["chapter", "where", "task", "condition", "measure", "value", "unit", "note", "start", "actions"]]


def runs(means, n=10, sd=0.5, seed=0):
    r = np.random.default_rng(seed)
    out = []
    for (s, a), m in means.items():
        for run in range(n):
            out.append({"task": "one_goal", "start": s, "actions": a, "run": run, "steps_to_goal": m + r.normal(0, sd)})
    return pd.DataFrame(out)


def test_within_20_percent_and_dict_for_findings():
    measured = runs({("fixed", "primitive"): 15.0, ("fixed", "extended"): 30.0, ("random", "primitive"): 24.0})
    measured = pd.concat([measured, runs({("random", "extended"): 19.0}, n=1)])
    frame, table = side_by_side(measured, "Table 1", "steps_to_goal", "within 20%", thesis=thesis())
    assert frame.verdict.tolist() == ["reproduced", "not reproduced", "reproduced", "not shown"]
    assert list(frame.columns) == ["task", "condition", "thesis", "visrl (95% CI)", "n", "ratio", "verdict"]
    assert frame.condition.iloc[0] == "fixed / primitive" and frame.n.tolist() == [10, 10, 10, 1]
    assert max(len(line) for line in frame.to_string().splitlines()) <= 100
    row = table["rows"][0]
    assert set(row) == {
        "task",
        "condition",
        "measure",
        "thesis",
        "visrl_mean",
        "ci_low",
        "ci_high",
        "n_runs",
        "ratio",
        "verdict",
    }
    assert row["ratio"] == pytest.approx(row["visrl_mean"] / 14.89) and table["rows"][3]["ci_low"] is None
    f = Findings("02")
    f.compare(table)
    assert f.to_dict()["comparisons"][0]["rule"] == "within 20%"


def test_rank_order_and_not_tested():
    measured = runs({("fixed", "primitive"): 14.89, ("fixed", "extended"): 16.0, ("random", "primitive"): 30.0})
    frame, _ = side_by_side(
        measured, "Table 1", "steps_to_goal", "same rank order across the four conditions", thesis=thesis()
    )
    # thesis ranks (of three measured): 14.89 < 14.91 < 24.22; visrl 14.9 < 16 < 30: same order
    assert frame.verdict.tolist() == ["reproduced", "reproduced", "reproduced", "not tested"]
    swapped = runs({("fixed", "primitive"): 20.0, ("fixed", "extended"): 10.0})
    frame, _ = side_by_side(swapped, "Table 1", "steps_to_goal", "same rank order", thesis=thesis())
    assert frame.verdict.tolist()[:2] == ["not reproduced", "not reproduced"]


def test_bad_rule_and_columns():
    with pytest.raises(ValueError, match="rule must be one of"):
        parse_rule("roughly")
    assert parse_rule("within 12.5 %") == ("within", 0.125)
    with pytest.raises(ValueError, match="condition columns"):
        side_by_side(
            pd.DataFrame({"task": ["one_goal"], "steps_to_goal": [1.0]}),
            "Table 1",
            "steps_to_goal",
            "within 20%",
            thesis=thesis(),
        )
    with pytest.raises(ValueError, match="no published value"):
        side_by_side(runs({("fixed", "primitive"): 1.0}), "Table 9", "steps_to_goal", "within 20%", thesis=thesis())


def test_narrow_fits_and_shows_no_paths():
    df = pd.DataFrame(
        {
            "figure": [Path("/tmp/figures/02_learning_curves.png")] * 3,
            "x": [1.23456, 2.0, 3.0],
            "note": ["a very long sentence that goes on " * 4] * 3,
            "y": [10.0, 20.0, 30.0],
        }
    )
    out = narrow(df, decimals={"x": 1})
    assert out.figure.iloc[0] == "02_learning_curves.png" and out.x.iloc[0] == 1.2
    assert out.note.iloc[0] == df.note.iloc[0]  # no cell cut ...
    use_page_width()
    shown = repr(narrow(df.assign(note="a short note"), decimals={"x": 1}).assign(**{f"c{k}": 1.5 for k in range(12)}))
    assert max(len(line) for line in shown.splitlines()) <= 100 and "\u2026" not in shown  # ... wide ones wrap
    assert "..." not in repr(pd.DataFrame({"note": ["x" * 80] * 3, "n": range(3)}))  # text cells whole
    assert len(repr(pd.DataFrame({"n": range(123)})).splitlines()) == 124  # a long summary shown whole
    assert "PosixPath" not in repr(out)
    assert list(narrow(df, columns=["x", "y"], rename={"x": "x (m)"}).columns) == ["x (m)", "y"]
