"""Notebook 03's chapter helpers: declared bands, power, the gamma / alpha claim."""

import numpy as np
import pytest

from visrl.analysis.claims import Findings
from visrl.chapters import ch03_options as ch
from visrl.core.stats import power_two_sample


def test_bands_and_margin_come_from_the_published_values():
    b = ch.option_bands()
    assert b["one_goal"] == pytest.approx((2.0, 3.125)) and b["two_goal"] == pytest.approx((1.2, 1.875))
    assert max(len(line) for line in ch.declared().to_string().splitlines()) <= 100


def test_declared_power_of_the_option_cost_claim():
    assert power_two_sample(ch.OPTION_COST_EFFECT, ch.OPTION_COST_SD, 5) >= 0.8  # the quick-mode assert is powered
    assert power_two_sample(ch.OPTION_COST_EFFECT, ch.OPTION_COST_SD, 2) < 0.8  # the minimum run count is not


def test_gamma_alpha_claim_is_not_tested_by_construction_with_the_differences():
    rng = np.random.default_rng(1)
    ref = rng.normal(100, 1, 30)
    f = Findings("t")
    groups = {"gamma=0.7": rng.normal(130, 1, 30), "alpha=0.1": ref[:1]}
    c = f.judge("g", "gamma and alpha", ch.gamma_alpha_test(groups, ref), kind="check")
    assert c.verdict == "not tested" and "true by construction" in c.evidence and "one run per value" in c.evidence
    assert "gamma=0.7: 30" in c.evidence and "alpha=0.1: too few runs" in c.evidence
