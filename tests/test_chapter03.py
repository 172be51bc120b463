"""Notebook 03's chapter helpers: declared bands and margin, power, all-values equivalence."""

import numpy as np
import pytest

from visrl.analysis.claims import Findings
from visrl.chapters import ch03_options as ch
from visrl.core.stats import power_two_sample


def test_bands_and_margin_come_from_the_published_values():
    b = ch.option_bands()
    assert b["one_goal"] == pytest.approx((2.0, 3.125)) and b["two_goal"] == pytest.approx((1.2, 1.875))
    assert ch.equivalence_margin() == pytest.approx(0.2 * 7336.20)
    assert max(len(line) for line in ch.declared().to_string().splitlines()) <= 100


def test_declared_power_of_the_option_cost_claim():
    assert power_two_sample(ch.OPTION_COST_EFFECT, ch.OPTION_COST_SD, 5) >= 0.8  # the quick-mode assert is powered
    assert power_two_sample(ch.OPTION_COST_EFFECT, ch.OPTION_COST_SD, 2) < 0.8  # the minimum run count is not


def test_all_equivalent():
    rng = np.random.default_rng(1)
    ref = rng.normal(100, 1, 30)
    f = Findings("t")
    ok = f.judge(
        "eq",
        "no difference",
        ch.AllEquivalent({"x": rng.normal(100, 1, 30), "y": rng.normal(100, 1, 30)}, ref, 2.0, why="test margin"),
        kind="check",
    )
    assert ok.verdict == "reproduced"
    far = f.judge(
        "far",
        "no difference",
        ch.AllEquivalent({"x": rng.normal(100, 1, 30), "y": rng.normal(110, 1, 30)}, ref, 2.0, why="test margin"),
        kind="check",
    )
    assert far.verdict == "not reproduced"
    few = f.judge("few", "no difference", ch.AllEquivalent({"x": ref[:1]}, ref, 2.0, why="test margin"), kind="check")
    assert few.verdict == "not shown"
