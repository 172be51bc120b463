"""Notebook 02's helpers (visrl.chapters.ch02_rooms): the declared rules, the tests with several
parts, Table 1 side by side, and the notebook's conclusion cells."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from visrl.analysis.claims import Difference, Findings, NotTested, Ratio, Verdict
from visrl.chapters import ch02_rooms as ch
from visrl.core.notebook import print_rules

ROOT = Path(__file__).resolve().parents[1]


def synthetic_frame(n_runs=4, seed=0) -> pd.DataFrame:
    """A tidy frame of the eight conditions: steps fall from 100 to about 15 (one goal) / 40 (two goals)."""
    rng = np.random.default_rng(seed)
    rows = []
    for t, s, a in ch.CELLS:
        n_ep = 60 if t == "one_goal" else 100
        floor = (15 if t == "one_goal" else 40) * (1.5 if s == "random" else 1.0)
        for r in range(n_runs):
            for e in range(n_ep):
                steps = int(floor + 100 * np.exp(-e / 8) + rng.integers(0, 3))
                rows.append(
                    {"task": t, "start": s, "actions": a, "run": r, "episode": e, "steps": steps, "success": True}
                )
    return pd.DataFrame(rows)


def test_declared_rules_fit_in_100_characters(capsys):
    print_rules(ch.declared())
    text = capsys.readouterr().out
    assert max(len(line) for line in text.splitlines()) <= 100
    assert "within 20%" in text and "[1.6, 2.5]" in text
    assert ch.TWICE_BAND == (1.6, 2.5)
    assert ch.option_bands()["one_goal"] == (2.0, 3.125)


def test_run_measures_and_table1_cover_the_16_cells():
    m = ch.run_measures(synthetic_frame(), {"one_goal": 12, "two_goal": 20})
    assert len(m) == 8 * 4
    assert {"sum_of_steps", "steps_to_goal", "success", "first_steps"} <= set(m.columns)
    t1, tables = ch.table1(m)
    assert len(t1) == 16 and len(tables) == 4
    assert {t["rule"] for t in tables} == {ch.TABLE1_RULE, ch.RANK_RULE}
    assert all(len(t["rows"]) == 8 for t in tables)
    assert max(len(line) for line in t1.to_string().splitlines()) <= 100
    assert set(t1["within 20%"]) <= {"yes", "no", "?", "-"}


def test_all_of_needs_every_part():
    a, b = np.arange(10.0) + 50, np.arange(10.0)
    ok = ch.AllOf({"x": Difference(a, b, "greater"), "y": Difference(a + 1, b, "greater")}).evaluate(0.05)
    assert ok.decide(ok.p_value) == "reproduced"
    wrong = ch.AllOf({"x": Difference(a, b, "greater"), "y": Difference(b, a, "greater")}).evaluate(0.05)
    assert wrong.decide(wrong.p_value) == "not reproduced"
    free = ch.AllOf({"x": Difference(a, b, "greater"), "r": Ratio(a, 10.0, (1.6, 2.5))}).evaluate(0.05)
    assert free.decide(free.p_value) == "not reproduced"  # the ratio misses its band
    few = ch.AllOf({"x": Difference(a[:1], b[:1], "greater"), "n": NotTested("not flown")}).evaluate(0.05)
    assert few.p_value is None and few.decide(None) == "not shown"
    with pytest.raises(ValueError):
        ch.AllOf({}).evaluate(0.05)


def test_all_of_works_inside_findings():
    f = Findings("02_test")
    c = f.judge(
        "x",
        "claim",
        ch.AllOf(
            {"a": Difference(np.arange(10.0) + 5, np.arange(10.0), "greater"), "v": Verdict("reproduced", "argued")}
        ),
        kind="check",
    )
    assert c.verdict == "reproduced" and c.p_holm is not None


def test_small_spread():
    assert ch.SmallSpread({"a": np.full(5, 14.0)}).evaluate(0.05).decide(None) == "reproduced"
    assert ch.SmallSpread({"a": [10.0, 20.0, 30.0, 40.0]}).evaluate(0.05).decide(None) == "not reproduced"
    assert ch.SmallSpread({"a": [14.0]}).evaluate(0.05).decide(None) == "not shown"


def test_vs_rule_without_random_starts_is_not_tested_part():
    m = ch.run_measures(synthetic_frame(), {"one_goal": 12, "two_goal": 20})
    rule = pd.DataFrame({"task": ["one_goal"], "start": ["fixed"], "mean_steps_excl_loops": [14.0]})
    test = ch.vs_rule(m, rule, [("one_goal", "random", "primitive")], "greater")
    assert isinstance(next(iter(test.parts.values())), NotTested)


def test_abs_dev_and_needed_summary():
    assert ch.abs_dev([1.0, 2.0, 6.0]).tolist() == [1.0, 0.0, 4.0]
    per_run = pd.DataFrame({"n_episodes": [30, 30, 100, 100], "run": [0, 1, 0, 1], "steps": [25.0, 14.0, 14.0, 15.0]})
    s = ch.needed_summary(per_run, 20)
    assert s.loc[30, "runs > 20"] == 1 and s.loc[100, "runs > 20"] == 0


def test_extended_better_final_a_tie_or_the_other_way_is_not_reproduced():
    rng = np.random.default_rng(5)
    better = {k: (20 + rng.exponential(2, 50), 30 + rng.exponential(2, 50)) for k in ("one_goal/random", "two/random")}
    f = Findings("02_test")
    assert f.judge("all", "better", ch.extended_better_test(better), kind="check").verdict == "reproduced"
    tie = {**better, "one_goal/fixed": (np.full(50, 14.0), np.full(50, 14.0))}  # the same greedy path every run
    c = f.judge("tie", "better", ch.extended_better_test(tie), kind="check")
    assert c.verdict == "not reproduced" and "a tie" in c.evidence
    other = {**better, "two_goal/random": (40 + rng.exponential(2, 50), 30 + rng.exponential(2, 50))}
    assert f.judge("other", "better", ch.extended_better_test(other), kind="check").verdict == "not reproduced"
