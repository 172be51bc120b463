"""Notebook 06's chapter module: declared rules, the offset claim test, variance and block helpers."""

from __future__ import annotations

import numpy as np
import pandas as pd

from visrl.analysis.claims import Findings
from visrl.chapters import ch06_sim_to_real as ch
from visrl.core.notebook import PROJECT_ROOT as ROOT
from visrl.core.notebook import notebook_conclusions
from visrl.core.stats import power_two_sample


def _frame(n_runs=4, n_ep=100, first=30.0, final=14.0, spread=0.0, seed=0):
    rng = np.random.default_rng(seed)
    rows = []
    for run in range(n_runs):
        off = rng.normal(0, spread) if spread else 0.0
        for ep in range(n_ep):
            rows.append({"run": run, "episode": ep, "steps": first if ep < 10 else final + off, "success": True})
    return pd.DataFrame(rows)


def test_declared_rules_and_margin():
    t = ch.declared_rules()
    assert "real_greater_variance" in set(t.rule)
    assert t["what decides it"].str.contains(f"{ch.OFFSET_MARGIN_STEPS:g} step").any()


def test_first_and_final_use_the_first_block_and_the_last_fifth():
    ff = ch.first_and_final(_frame())
    assert np.allclose(ff["first"], 30.0) and np.allclose(ff["final"], 14.0)
    assert ch.final_block_episodes(_frame()) == 20


def test_offset_claim_verdicts():
    f = Findings("test")
    assert (
        f.judge("a", "positive offset", ch.OffsetClaim(np.array([3.0, 3.5, 2.8, 3.2, 3.1])), kind="check").verdict
        == "reproduced"
    )
    assert (
        f.judge("b", "no offset", ch.OffsetClaim(np.array([0.05, -0.05, 0.02, -0.01, 0.0])), kind="check").verdict
        == "not reproduced"
    )
    assert (
        f.judge("c", "negative", ch.OffsetClaim(np.array([-3.0, -3.5, -2.8, -3.2, -3.1])), kind="check").verdict
        == "not reproduced"
    )
    assert f.judge("d", "one run", ch.OffsetClaim(np.array([3.0])), kind="check").verdict == "not shown"
    not_constant = ch.OffsetClaim(np.array([3.0, 3.5, 2.8, 3.2, 3.1]), constant=np.array([0.5, 5.0]))
    assert f.judge("e", "not constant", not_constant, kind="check").verdict == "not reproduced"


def test_variance_helpers():
    a, b = np.array([1.0, 2.0, 3.0, 10.0]), np.array([2.0, 2.0, 2.0, 2.0])
    da, db = ch.abs_dev(a), ch.abs_dev(b)
    assert np.allclose(db, 0) and da.min() >= 0
    r, lo, hi = ch.variance_ratio(a, b, 0)
    assert np.isinf(r) and lo <= hi
    assert np.isnan(ch.variance_ratio(a[:1], b, 0)[0])


def test_power_paired_grows_with_runs():
    assert power_two_sample(1.0, 1.0, 20, paired=True) > power_two_sample(1.0, 1.0, 5, paired=True) > 0.05
    assert power_two_sample(1.0, 0.0, 2, paired=True) == 1.0


def test_transfer_offsets_pair_by_run():
    """Both offsets, per policy and checkpoint, one value per run, with a t interval at every checkpoint."""
    steps = {"emulated": 15, "simulated": 14, "training": 12}
    rows = [
        {"policy": p, "checkpoint": c, "run": r, "flight": k, "steps": steps[w] + r, "success": True, "where": w}
        for p in ("checkpoint_epsilon", "greedy")
        for c in (60, 120)
        for r in range(3)
        for k in range(3)
        for w in ("emulated", "simulated", "training")
    ]
    rows[0]["steps"] += 3  # one flight of run 0 at checkpoint 60: the runs' offsets differ there
    off = ch.transfer_offsets(pd.DataFrame(rows))
    assert len(off) == 12 and np.allclose(off.offset_replay[1:], 1.0) and np.allclose(off.offset[1:], 3.0)
    assert off.offset[0] == 4.0  # emulated (15 + 1) minus the training region (12), paired by run
    t = ch.offsets_by_checkpoint(off)
    assert t[["policy", "checkpoint"]].values.tolist() == [
        ["checkpoint_epsilon", 60],
        ["checkpoint_epsilon", 120],
        ["greedy", 60],
        ["greedy", 120],
    ]
    assert t["n_runs"].tolist() == [3] * 4 and t.offset_lo[0] < t.offset[0] < t.offset_hi[0]
    assert t["emulated - training [95% CI]"][0].startswith("+3.33 [")


def test_every_study_of_the_notebook_has_a_conclusion():
    got = notebook_conclusions(ROOT / "notebooks" / "06_sim_to_real.ipynb")
    assert len(got) >= 3 and all(len(v) > 40 for v in got.values())


def test_claims_true_by_construction_are_not_tested_with_the_reason():
    rng = np.random.default_rng(4)
    emu, flat = 14 + rng.normal(0, 0.5, 20), np.full(20, 14.0)
    f = Findings("test")
    v = f.judge("v", "greater variance", ch.variance_test(emu, flat, 0, n_permutations=99), kind="check")
    assert v.verdict == "not tested" and "no spread in the simulation" in v.evidence
    spread = f.judge("s", "greater variance", ch.variance_test(emu, 14 + rng.normal(0, 0.05, 20), 0, 99), kind="check")
    assert spread.test.startswith("permutation") and spread.verdict == "reproduced"
    w = f.judge("w", "wait fix", ch.wait_fix_test(flat, flat), kind="check")
    assert w.verdict == "not tested" and "true by construction" in w.evidence and "+0.00" in w.evidence
    # "one cause": a clear positive offset is reproduced however small (no equivalence margin)
    cause = f.judge("c", "delay causes", ch.OffsetClaim(0.8 + rng.normal(0, 0.3, 50), margin=None), kind="check")
    assert cause.verdict == "reproduced" and "TOST" not in cause.evidence
