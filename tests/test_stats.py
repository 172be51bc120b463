import numpy as np
import pytest

from visrl.core.seeding import run_seed_sequences
from visrl.core.stats import mean_ci, permutation_f_test, t_quantile


def test_t_quantile_matches_tables():
    # two-sided 95% critical values from standard tables
    for df, t in [(3, 3.182), (5, 2.571), (10, 2.228), (19, 2.093), (49, 2.010), (1000, 1.962)]:
        assert float(t_quantile(0.975, df)) == pytest.approx(t, rel=2e-3)
    assert float(t_quantile(0.95, 10)) == pytest.approx(1.812, rel=2e-3)
    assert np.isnan(t_quantile(0.975, 0))


def test_mean_ci_by_hand_and_coverage():
    m, lo, hi = mean_ci([1.0, 2.0, 3.0, 4.0])
    half = 3.182 * np.std([1, 2, 3, 4], ddof=1) / 2
    assert m == 2.5 and m - lo == pytest.approx(half, rel=2e-3) and hi - m == pytest.approx(half, rel=2e-3)
    assert np.isnan(mean_ci([1.0])[1])
    # the interval covers the true mean about 95% of the time
    rng = np.random.default_rng(0)
    cover = [lo <= 0 <= hi for _, lo, hi in (mean_ci(rng.standard_normal(8)) for _ in range(2000))]
    assert 0.93 < np.mean(cover) < 0.97
    with pytest.raises(ValueError, match="level"):
        mean_ci([1.0, 2.0], level=1.5)


def test_permutation_test_detects_shift_and_not_noise():
    rng = np.random.default_rng(1)
    groups = np.repeat([0, 1, 2], 20)
    (ss,) = run_seed_sequences(0, 1)
    same = rng.standard_normal(60)
    shifted = same + np.where(groups == 2, 2.0, 0.0)
    _, p_same = permutation_f_test(same, groups, 500, ss)
    _, p_shift = permutation_f_test(shifted, groups, 500, ss, ranks=True)
    assert p_same > 0.05 and p_shift < 0.01
    assert permutation_f_test(shifted, groups, 200, ss) == permutation_f_test(shifted, groups, 200, ss)
    with pytest.raises(ValueError, match="groups must have at least 2 groups"):
        permutation_f_test([1.0, 2.0], [0, 0], 10, ss)
