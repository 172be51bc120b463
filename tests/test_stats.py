import numpy as np
import pytest
from scipy import stats as st

from visrl.core.stats import (
    bootstrap_ci,
    holm,
    mean_ci,
    power_two_sample,
    runs_needed_for_effect,
    t_quantile,
    tost_from_summary,
)


def test_t_quantile_matches_tables():
    # two-sided 95% critical values (reference values to 6 digits)
    for df, t in [
        (1, 12.7062),
        (3, 3.18245),
        (5, 2.57058),
        (10, 2.22814),
        (19, 2.09302),
        (49, 2.00958),
        (1000, 1.96234),
    ]:
        assert float(t_quantile(0.975, df)) == pytest.approx(t, rel=2e-5)
    assert float(t_quantile(0.95, 10)) == pytest.approx(1.81246, rel=2e-5)
    assert np.isnan(t_quantile(0.975, 0))
    assert np.allclose(t_quantile(0.975, np.array([3, 10])), [3.18245, 2.22814], rtol=2e-5)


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


def test_tost_from_summary_against_welch_by_hand():
    rng = np.random.default_rng(5)
    a, b = rng.normal(0.0, 1.0, 30), rng.normal(0.1, 1.5, 25)
    margin = 0.8
    va, vb = a.var(ddof=1) / a.size, b.var(ddof=1) / b.size
    se = np.sqrt(va + vb)
    df = (va + vb) ** 2 / (va**2 / (a.size - 1) + vb**2 / (b.size - 1))
    d = a.mean() - b.mean()
    p_lo = st.t.sf((d + margin) / se, df)
    p_hi = st.t.cdf((d - margin) / se, df)
    assert tost_from_summary(d, se, df, margin) == pytest.approx(max(p_lo, p_hi), rel=1e-9)
    assert tost_from_summary(d + 3.0, se, df, margin) > 0.05  # a shift beyond the margin: not equivalent
    assert tost_from_summary(0.1, 0.0, df, margin) == 0.0 and tost_from_summary(1.0, 0.0, df, margin) == 1.0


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
