import numpy as np
import pytest
from scipy import stats as st

from visrl.analysis.verdicts import Equivalence
from visrl.core.stats import (
    bootstrap_ci,
    holm,
    mean_ci,
    power_two_sample,
    runs_needed_for_effect,
)


def test_mean_ci_by_hand_and_coverage():
    m, lo, hi = mean_ci([1.0, 2.0, 3.0, 4.0])
    half = 3.182446305284263 * np.std([1, 2, 3, 4], ddof=1) / 2
    assert m == 2.5 and m - lo == pytest.approx(half, rel=1e-12) and hi - m == pytest.approx(half, rel=1e-12)
    assert np.isnan(mean_ci([1.0])[1])
    rng = np.random.default_rng(0)
    cover = [lo <= 0 <= hi for _, lo, hi in (mean_ci(rng.standard_normal(8)) for _ in range(2000))]
    assert 0.93 < np.mean(cover) < 0.97
    with pytest.raises(ValueError, match="level"):
        mean_ci([1.0, 2.0], level=1.5)


def test_bootstrap_ci_close_to_t_interval_and_seeded():
    v = np.random.default_rng(4).normal(10.0, 2.0, 40)
    m, lo, hi = bootstrap_ci(v, seed_seq=np.random.SeedSequence(1))
    tm, tlo, thi = mean_ci(v)
    assert m == pytest.approx(tm) and lo < m < hi
    assert (hi - lo) == pytest.approx(thi - tlo, rel=0.15)
    assert bootstrap_ci(v, seed_seq=np.random.SeedSequence(1)) == (m, lo, hi)
    med = bootstrap_ci(v, np.median, method="percentile")
    assert med[1] < np.median(v) < med[2]
    assert np.isnan(bootstrap_ci([1.0])[1]) and np.isnan(bootstrap_ci([2.0, 2.0])[2])


def test_tost_p_value_against_welch_by_hand():
    # the TOST p-value of verdicts.Equivalence: the larger one-sided Welch p-value
    rng = np.random.default_rng(5)
    a, b = rng.normal(0.0, 1.0, 30), rng.normal(0.1, 1.5, 25)
    margin = 0.8
    va, vb = a.var(ddof=1) / a.size, b.var(ddof=1) / b.size
    se = np.sqrt(va + vb)
    df = (va + vb) ** 2 / (va**2 / (a.size - 1) + vb**2 / (b.size - 1))
    d = a.mean() - b.mean()
    p_lo = st.t.sf((d + margin) / se, df)
    p_hi = st.t.cdf((d - margin) / se, df)
    out = Equivalence(a, b, margin, why="test").evaluate(0.05)
    assert out.p_value == pytest.approx(max(p_lo, p_hi), rel=1e-9)
    assert Equivalence(a + 3.0, b, margin, why="test").evaluate(0.05).p_value > 0.05  # beyond the margin
    assert Equivalence([1.0, 1.0], [0.9, 0.9], margin, why="test").evaluate(0.05).p_value == 0.0  # se = 0


def test_holm_reference_values():
    # R: p.adjust(c(0.01, 0.04, 0.03, 0.005), "holm") -> 0.03 0.06 0.06 0.02
    assert np.allclose(holm([0.01, 0.04, 0.03, 0.005]), [0.03, 0.06, 0.06, 0.02])
    out = holm([0.5, np.nan, 0.9])
    assert np.isnan(out[1]) and np.allclose(out[[0, 2]], [1.0, 1.0])
    assert holm([]).shape == (0,)


def test_runs_needed_textbook_case():
    # effect of one SD, both SDs 1: (1.96 + 0.8416)^2 * 2 = 15.7 -> 16 runs per group
    assert runs_needed_for_effect(1.0, 1.0) == 16
    assert runs_needed_for_effect(2.0, 1.0) == 4
    assert runs_needed_for_effect(0.0, 1.0) is None and runs_needed_for_effect(1.0, float("nan")) is None


def test_power_and_runs_needed_are_inverse():
    n = runs_needed_for_effect(effect=2.0, sd=3.0, alpha=0.05, power=0.8)
    assert power_two_sample(2.0, 3.0, n) >= 0.8 > power_two_sample(2.0, 3.0, n - 2)
    assert power_two_sample(0.0, 1.0, 10) == pytest.approx(0.05)
    with pytest.raises(ValueError, match="n must be an integer"):
        power_two_sample(1.0, 1.0, 0)
