"""The verdict machinery of visrl.analysis.claims / verdicts: four verdicts, three kinds, Holm, TOST, ratio
bands, rank orders, rank tests, JSON v3."""

import json

import numpy as np
import pandas as pd
import pytest

from visrl.analysis import verdicts as nbm
from visrl.analysis.claims import (
    Difference,
    Equivalence,
    Findings,
    MedianDifference,
    NotTested,
    Outcome,
    RankOrder,
    Ratio,
    Verdict,
    frame_hash,
    p_shown,
)
from visrl.analysis.thesis import claims
from visrl.core import stats as vstats


def rng(seed=0):
    return np.random.default_rng(seed)


class FixedP:
    """A stand-in test with a given two-sided p-value and a claimed direction that holds."""

    def __init__(self, p):
        self.p = p

    def evaluate(self, alpha):
        return Outcome(
            "fixed",
            f"p {self.p}",
            lambda p: "reproduced" if p is not None and p < alpha else "not shown",
            p_value=self.p,
        )


def test_difference_four_ways():
    r = rng()
    big, small = r.normal(100, 5, 20), r.normal(50, 5, 20)
    f = Findings("99", seed=3)
    assert f.judge("a", "big > small", Difference(big, small, "greater"), kind="check").verdict == "reproduced"
    assert f.judge("b", "big < small", Difference(big, small, "less"), kind="check").verdict == "not reproduced"
    noisy = f.judge("c", "overlap", Difference(r.normal(10, 5, 5), r.normal(9, 5, 5), "greater"), kind="check")
    assert noisy.verdict == "not shown" and noisy.runs_needed is not None and noisy.runs_needed > 5
    one = f.judge("d", "one run", Difference([3.0], [1.0], "greater"), robust=True, power=0.99, kind="check")
    assert one.verdict == "not shown" and "too few runs" in one.evidence and one.p_value is None
    f.finalize()  # the one-run claim is not shown: never a failed assert


def test_welch_p_value_matches_scipy():
    stats = pytest.importorskip("scipy.stats")
    r = rng(1)
    a, b = r.normal(0, 1, 7), r.normal(0.8, 2, 11)
    want = stats.ttest_ind(a, b, equal_var=False).pvalue
    d, se, df, _ = nbm._diff_stats(a, b, paired=False)
    assert vstats.t_p_two_sided(d, se, df) == pytest.approx(want, rel=1e-8)


def test_permutation_p_at_its_floor_is_written_as_a_bound():
    f = Findings("99")
    c = f.judge(
        "perm",
        "a > b",
        Difference(np.arange(10.0) + 100, np.arange(10.0), "greater", test="permutation", n_permutations=199, seed=5),
        kind="check",
    )
    assert c.verdict == "reproduced" and c.p_value == "< 1/200" and c.p_holm == "< 1/200"
    again = Difference(
        np.arange(10.0) + 100, np.arange(10.0), "greater", test="permutation", n_permutations=199, seed=5
    )
    assert again.evaluate(0.05).p_value == c.outcome.p_value  # seeded
    with pytest.raises(ValueError, match="test='permutation'"):
        Difference(np.arange(8.0) + 1, np.arange(8.0), test="permutation", paired=True).evaluate(0.05)
    data = json.loads(f.to_json())
    assert data["claims"][0]["p_value"] == "< 1/200"


def test_holm_correction_changes_verdicts_that_depend_on_p():
    assert vstats.holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    f = Findings("99")
    assert f.judge("x", "x", FixedP(0.03), kind="check").verdict == "reproduced"
    f.judge("y", "y", FixedP(0.04), kind="check")
    assert [c.verdict for c in f.finalize()] == ["not shown", "not shown"]
    assert [c.p_holm for c in f.claims] == pytest.approx([0.06, 0.06])
    assert f.claims[0].p_value == pytest.approx(0.03)


def test_equivalence_needs_tost():
    r = rng(2)
    base = r.normal(20, 1, 30)
    f = Findings("99")
    same = f.judge(
        "eq",
        "no difference",
        Equivalence(base, base + r.normal(0, 0.3, 30), margin=2.0, paired=True, why="test margin"),
        kind="check",
    )
    assert same.verdict == "reproduced" and same.margin == 2.0 and same.test == "TOST"
    far = f.judge("far", "no difference", Equivalence(base + 10, base, margin=2.0, why="test margin"), kind="check")
    assert far.verdict == "not reproduced"
    vague = f.judge(
        "vague",
        "no difference",
        Equivalence(r.normal(20, 8, 4), r.normal(20, 8, 4), margin=2.0, why="test margin"),
        kind="check",
    )
    assert vague.verdict == "not shown"
    identical = f.judge(
        "ident",
        "three identical runs",
        Equivalence([5.0, 5.0, 5.0], [5.0, 5.0, 5.0], margin=0.5, why="test margin"),
        kind="check",
    )
    assert identical.verdict == "reproduced"
    with pytest.raises(ValueError, match="margin"):
        Equivalence(base, base).evaluate(0.05)


def test_ratio_band():
    r = rng(3)
    slow = r.normal(20, 1, 30)
    f = Findings("99")
    twice = f.judge(
        "twice",
        "about twice as fast",
        Ratio(slow, slow / 2 + r.normal(0, 0.2, 30), band=(1.6, 2.5), seed=1),
        kind="check",
    )
    assert twice.verdict == "reproduced" and twice.margin == [1.6, 2.5]
    same = f.judge("same", "about twice as fast", Ratio(slow, slow, band=(1.6, 2.5)), kind="check")
    assert same.verdict == "not reproduced"
    fixed = f.judge(
        "fixed", "about twice the autopilot", Ratio(r.normal(20, 15, 4), 10.0, band=(1.6, 2.5)), kind="check"
    )
    assert fixed.verdict == "not shown" and fixed.runs_needed > 4
    with pytest.raises(ValueError, match="band"):
        Ratio(slow, slow, band=(2.5, 1.6)).evaluate(0.05)


def test_rank_order():
    r = rng(4)
    g = {"a": r.normal(1, 0.1, 10), "b": r.normal(2, 0.1, 10), "c": r.normal(3, 0.1, 10)}
    f = Findings("99")
    assert f.judge("up", "a < b < c", RankOrder(g, ["a", "b", "c"]), kind="check").verdict == "reproduced"
    assert (
        f.judge("down", "a > b > c", RankOrder(g, ["a", "b", "c"], descending=True), kind="check").verdict
        == "not reproduced"
    )
    assert f.judge("mixed", "c < a", RankOrder(g, ["c", "a"]), kind="check").verdict == "not reproduced"
    close = {"a": r.normal(1, 1, 4), "b": r.normal(1.1, 1, 4)}
    assert f.judge("close", "a < b", RankOrder(close, ["a", "b"]), kind="check").verdict == "not shown"
    with pytest.raises(ValueError, match="order"):
        RankOrder(g, ["a", "z"]).evaluate(0.05)


def test_robust_asserts_only_not_reproduced_and_only_when_powered():
    r = rng(5)
    big, small = r.normal(100, 5, 10), r.normal(50, 5, 10)
    f = Findings("99", seed=7)
    f.judge("unpowered", "small > big", Difference(small, big, "greater"), robust=True, power=0.5, kind="check")
    f.judge("undeclared", "small > big", Difference(small, big, "greater"), robust=True, kind="check")
    f.judge(
        "vague",
        "noise",
        Difference(r.normal(0, 1, 3), r.normal(0, 1, 3), "greater"),
        robust=True,
        power=0.9,
        kind="check",
    )
    f.finalize()  # none of them asserts
    f.judge(
        "powered",
        "the option reduces the cost",
        Difference(small, big, "greater"),
        robust=True,
        power=0.9,
        kind="check",
    )
    with pytest.raises(
        AssertionError, match=r"robust claim failed: powered \(the option reduces the cost\) at seed 7.*evidence"
    ):
        f.finalize()


def test_json_v3_and_extras(tmp_path):
    row = claims().iloc[0]
    f = Findings(f"{row['notebook']}_x", seed=2, params={"n_runs": 5, "path": tmp_path}, quick=True)
    f.judge("a", "a claim", Verdict("reproduced", "because"), kind="check")
    f.not_tested("b", "another claim", "needs the real drone", kind="hypothesis")
    thesis_id = row["claim_id"]
    f.judge(thesis_id, None, Verdict("not shown", "too few"))  # a thesis claim: its words from claims.csv
    f.compare(
        {
            "table_id": "t1",
            "title": "Table 1",
            "rule": "within 20%",
            "rows": [{"task": "one_goal", "ratio": np.float64(1.1)}],
        }
    )
    df = pd.DataFrame({"x": [1, 2, 3]})
    h = f.record_frame("frame", df)
    assert h == frame_hash(df.copy()) and h != frame_hash(df.assign(x=[1, 2, 4])) and len(h) == 64
    assert f.add_figure(tmp_path / "02_x.png") == "02_x.png" and f.add_figure("02_y") == "02_y.png"
    data = json.loads(f.save(tmp_path / "f.json").read_text())
    assert data["version"] == 3 and data["seed"] == 2 and data["quick"] is True and data["notebook"] == f.notebook
    assert [(c["kind"], c["verdict"]) for c in data["claims"]] == [
        ("check", "reproduced"),
        ("hypothesis", "not tested"),
        ("thesis", "not shown"),
    ]
    assert set(data["claims"][0]) == {
        *("claim_id", "kind", "claim", "verdict", "evidence", "test", "p_value", "p_holm", "margin"),
        *("runs_needed", "robust", "thesis"),
    }
    assert data["claims"][2]["claim"] == row["claim"] and data["claims"][2]["thesis"]["where"] == row["where"]
    assert data["counts"]["thesis"]["not shown"] == 1 and data["counts"]["check"]["reproduced"] == 1
    assert data["comparisons"][0]["rows"][0]["ratio"] == 1.1
    assert data["figures"] == ["02_x.png", "02_y.png"] and data["result_hashes"] == {"frame": h}
    assert isinstance(data["params"]["path"], str) and "findings" not in data and "held" not in data["claims"][0]
    with pytest.raises(ValueError, match="verdict"):
        f.judge("c", "c", Verdict("maybe", "x"), kind="check")
    with pytest.raises(ValueError, match="reason"):
        f.judge("c", "c", NotTested(" "), kind="check")


def test_kinds_and_unique_ids():
    f = Findings("99")
    with pytest.raises(ValueError, match=r"not a row of data/thesis/claims.csv"):
        f.judge("no_such_thesis_claim", "x", Verdict("reproduced", "y"))
    with pytest.raises(ValueError, match="kind must be one of"):
        f.judge("x", "x", Verdict("reproduced", "y"), kind="claim")
    row = claims().iloc[0]  # one judging place per thesis claim: the notebook claims.csv names
    with pytest.raises(ValueError, match=f"is judged in notebook {row['notebook']}"):
        f.judge(row["claim_id"], None, Verdict("reproduced", "y"))
    f.judge("x", "first item", Verdict("reproduced", "y"), kind="check")
    f.judge("x", "first item", Verdict("not shown", "re-run cell"), kind="check")  # a re-run replaces
    assert [c.verdict for c in f.claims] == ["not shown"]
    with pytest.raises(ValueError, match="already used for another item"):
        f.judge("x", "a second item under the same id", Verdict("reproduced", "y"), kind="hypothesis")
    assert claims()["claim_id"].is_unique


def test_findings_table_wraps_within_100_characters_and_cuts_nothing():
    f = Findings("99")
    r = rng(6)
    long_id = "claim_with_a_rather_long_identifier_that_does_not_fit_one_column"
    text = (
        "The trained agent performs worse than the rule-based controller in all conditions, "
        "nearly as well only for one goal from the fixed start"
    )
    for k, kind in enumerate(("check", "hypothesis", "check")):
        f.judge(f"{long_id}_{k}", text, Difference(r.normal(10, 1, 10), r.normal(9, 1, 10), "greater"), kind=kind)
    f.judge("ev", "long evidence", Verdict("reproduced", "; ".join(["part of the evidence " * 3] * 12)), kind="check")
    out = f.render()
    assert max(len(line) for line in out.splitlines()) <= 100
    rows = [line for line in out.split("Evidence:")[0].splitlines() if line and not line.startswith(("id ", "---"))]
    ids, claim_cells = "".join(x[:26].strip() for x in rows), " ".join(x[52:].strip() for x in rows)
    assert all(f"{long_id}_{k}" in ids for k in range(3)) and claim_cells.count(text) == 3
    assert out.index("Project checks") < out.index("Hypotheses") < out.index("Evidence:")
    assert max(len(line) for line in out.split("Evidence:")[1].splitlines()) <= 100
    # the p-value the table shows is the Holm-corrected one of the JSON
    d = f.to_dict()["claims"][0]
    assert p_shown(d["p_holm"]) in out


def test_median_difference_follows_the_bulk_not_one_stuck_run():
    stats = pytest.importorskip("scipy.stats")
    agent = np.r_[np.full(49, 27.0), 5000.0]  # 49 runs at 27 steps, one stuck at the step limit
    f = Findings("99", seed=1)
    c = f.judge(
        "corridor", "agent < rule", MedianDifference(agent, 34.0, "less", labels=("agent", "rule")), kind="check"
    )
    assert c.verdict == "reproduced" and "median difference -7" in c.evidence and "49 of 50" in c.evidence
    assert c.p_raw == pytest.approx(stats.wilcoxon(agent - 34.0, zero_method="zsplit").pvalue)
    # the mean would be decided by the stuck run: Welch on the same values is not significant
    assert f.judge("mean", "agent < rule", Difference(agent, 34.0, "less"), kind="check").verdict == "not shown"
    r = rng(3)
    a, b = r.lognormal(3, 1, 30), r.lognormal(4, 1, 30)
    two = Findings("99").judge("two", "a < b", MedianDifference(a, b, "less"), kind="check")
    assert two.p_raw == pytest.approx(stats.mannwhitneyu(a, b, alternative="two-sided").pvalue)
    assert two.verdict == "reproduced"
    other = Findings("99").judge("o", "a > b", MedianDifference(a, b, "greater"), kind="check")
    assert other.verdict == "not reproduced"  # the data go the other way: not "not shown"


def test_a_tie_refutes_better():
    same = np.full(50, 14.0)
    t = MedianDifference(same, same.copy(), "less", tie_margin=0.5, why="half a step")
    c = Findings("99").judge("tie", "extended better", t, kind="check")
    assert c.verdict == "not reproduced" and "a tie" in c.evidence and "half a step" in c.evidence
    with pytest.raises(ValueError, match="why must say"):
        MedianDifference(same, same, "less", tie_margin=0.5).evaluate(0.05)


def test_evidence_numbers_are_readable():
    assert nbm._p_text(0.0) == "< 1e-300" and nbm._p_text(1e-4 / 3, floor=10000) == "< 1/10000"
    assert nbm.runs_text(214_069) == (
        "about 210,000 runs per group would decide it (beyond any feasible study: the effect is negligible at this size)"
    )
    assert nbm.runs_text(42) == "about 42 runs per group would decide it" and nbm.runs_text(None) == ""
    steps = np.r_[np.full(9, 20.0), 1000.0]  # skewed steps: the t interval of the mean reaches below 0 ...
    m, lo, hi = nbm.positive_mean_ci(steps)
    assert m == pytest.approx(118.0) and lo >= 20.0 and hi <= 1000.0  # ... the bootstrap interval does not
    assert vstats.mean_ci(steps)[1] < 0
