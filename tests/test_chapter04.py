"""Notebook 04's helpers (visrl.chapters.ch04_corridor): block curves, first and final blocks, the
comparison table, the power of the learning claim and the notebook's conclusion cells."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from visrl.chapters import ch04_corridor as ch
from visrl.core.notebook import print_rules

ROOT = Path(__file__).resolve().parents[1]


def synthetic(n_runs=4, n_episodes=50, stuck_run=None) -> pd.DataFrame:
    rows = []
    for r in range(n_runs):
        for e in range(n_episodes):
            steps = 5000 if (r == stuck_run and e >= n_episodes // 2) else int(27 + 100 * np.exp(-e / 5))
            rows.append({"run": r, "episode": e, "steps": steps, "success": steps < 5000})
    return pd.DataFrame(rows)


def test_learning_curve_and_first_final():
    df = synthetic(stuck_run=1)
    curve = ch.learning_curve(df, 10)
    assert len(curve) == 5
    # the interval of a block with a stuck run stays positive without a floor: within the runs' range
    per_run = df.assign(block=df.episode // 10).groupby(["block", "run"]).steps.mean().groupby("block")
    assert (curve["lo"].to_numpy() >= per_run.min().to_numpy()).all()
    assert (curve["hi"].to_numpy() <= per_run.max().to_numpy()).all() and curve["lo"].iloc[-1] < curve["steps"].iloc[-1]
    assert ch.learning_curve(df, 10).equals(curve)  # seeded resampling
    assert curve["success"].between(0, 1).all() and curve["runs"].eq(4).all()
    runs = ch.first_and_final(df, 10)
    assert list(runs.columns) == ["run", "first_steps", "steps", "success"]
    assert runs.loc[runs.run == 1, "steps"].iloc[0] == 5000 and runs.loc[runs.run == 0, "success"].iloc[0] == 1.0


def test_one_run_gives_a_curve_without_intervals():
    curve = ch.learning_curve(synthetic(n_runs=1), 10)
    assert np.isfinite(curve[["lo", "hi", "s_lo", "s_hi"]].to_numpy()).all()


def test_comparison_table_fits():
    runs = ch.first_and_final(synthetic(stuck_run=2), 10)
    rb = pd.DataFrame({"steps": [34], "success": [True], "looped": [False]})
    rnd = pd.DataFrame({"steps": [20, 30, 5000], "success": [True, True, False], "looped": [False, False, True]})
    t = ch.comparison_table(runs, rb, rnd)
    assert len(t) == 3
    with pd.option_context("display.width", 100):
        assert max(len(line) for line in t.to_string().splitlines()) <= 100


def test_power_follows_the_pilots(capsys):
    assert ch.learns_power(123, 50) is None
    assert ch.learns_power(500, 50) > 0.99
    assert ch.learns_power(200, 4) > 0.99  # the quick mode's 4 runs: the pilots' SD is small
    print_rules(ch.declared())
    assert max(len(line) for line in capsys.readouterr().out.splitlines()) <= 100


def test_reading_comparison_rows_and_the_paired_difference():
    a = pd.DataFrame({"run": [0, 1, 2], "steps": [20.0, 30.0, 40.0], "first_steps": [200.0] * 3, "success": [1.0] * 3})
    b = a.assign(steps=[10.0, 20.0, 36.0], success=[1.0, 0.5, 1.0]).iloc[:2]  # run 2 only under the first
    t = ch.reading_comparison({"a": a, "b": b})
    assert t["reading"].tolist() == ["a", "b", "a minus b (paired)"]
    assert t["runs"].tolist() == [3, 2, 2]
    assert t["final steps [95% CI]"][0].startswith("30.0 [") and t["final steps [95% CI]"][2].startswith("+10.0 [")
    assert t["success"][1] == 0.75 and np.isnan(t["success"][2])
    assert t["log first / final [95% CI]"][0].startswith(f"{np.mean(np.log(200.0 / a.steps)):.2f} [")
