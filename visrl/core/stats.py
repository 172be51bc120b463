"""Statistics over independent runs: t confidence intervals and a permutation F test.

The thesis reported single runs; the notebooks repeat every condition over seeded runs and
show intervals from these helpers. Only numpy is needed (no scipy): the Student-t quantile
comes from a Cornish-Fisher expansion around the normal quantile.
"""

from __future__ import annotations

from statistics import NormalDist

import numpy as np
import pandas as pd

from visrl.core.seeding import make_rng
from visrl.core.validation import check_int, check_range


def t_quantile(p: float, df) -> np.ndarray:
    """Student-t quantile ``t_p(df)`` (Cornish-Fisher expansion to 1/df^4; < 0.2% off for
    df >= 3 at p = 0.975, exact as df grows). ``df`` may be an array; NaN where df < 1."""
    check_range("p", p, 0.0, 1.0, lo_open=True, hi_open=True)
    df = np.asarray(df, dtype=float)
    z = NormalDist().inv_cdf(p)
    g1 = (z**3 + z) / 4
    g2 = (5 * z**5 + 16 * z**3 + 3 * z) / 96
    g3 = (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / 384
    g4 = (79 * z**9 + 776 * z**7 + 1482 * z**5 - 1920 * z**3 - 945 * z) / 92160
    with np.errstate(divide="ignore", invalid="ignore"):
        t = z + g1 / df + g2 / df**2 + g3 / df**3 + g4 / df**4
    return np.where(df >= 1, t, np.nan)


def t_quantile_975(df) -> np.ndarray:
    """Two-sided 95% Student-t critical value."""
    return t_quantile(0.975, df)


def mean_ci(values, level: float = 0.95) -> tuple[float, float, float]:
    """(mean, lower, upper): a t confidence interval for the mean of independent runs.

    Non-finite values are dropped; with fewer than two values the bounds are NaN.
    """
    check_range("level", level, 0.0, 1.0, lo_open=True, hi_open=True)
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return (np.nan, np.nan, np.nan)
    m = float(v.mean())
    if v.size < 2:
        return (m, np.nan, np.nan)
    h = float(t_quantile(0.5 + level / 2, v.size - 1) * v.std(ddof=1) / np.sqrt(v.size))
    return (m, m - h, m + h)


def permutation_f_test(values, groups, n_permutations: int, seed_seq: np.random.SeedSequence,
                       ranks: bool = False) -> tuple[float, float]:
    """One-way F statistic of ``values`` by ``groups`` and its permutation p-value.

    The p-value is (1 + #permutations with F >= observed) / (1 + n_permutations); the
    permutations are drawn from ``seed_seq`` (same seed, same p-value). With ``ranks`` the
    test runs on the ranks of the values (average ranks for ties), a permutation
    Kruskal-Wallis test: right for heavy-tailed metrics such as training steps, where a few
    runs stuck at the step limit dominate the variance and hide a shift of the rest.
    """
    check_int("n_permutations", n_permutations, min_value=1)
    v = np.asarray(values, dtype=float)
    if ranks:
        v = pd.Series(v).rank(method="average").to_numpy()
    _, gi = np.unique(np.asarray(groups), return_inverse=True)
    k = gi.max() + 1
    if k < 2 or v.size <= k:
        raise ValueError(f"groups must have at least 2 groups and more values than groups; got {k} groups, {v.size} values")
    n = np.bincount(gi, minlength=k)

    def f_stat(vals: np.ndarray) -> np.ndarray:  # vals: (p, n)
        sums = np.stack([np.bincount(gi, weights=row, minlength=k) for row in vals])
        grand = vals.mean(axis=1, keepdims=True)
        between = np.sum(n * (sums / n - grand) ** 2, axis=1) / (k - 1)
        within = (np.sum(vals**2, axis=1) - np.sum(sums**2 / n, axis=1)) / (vals.shape[1] - k)
        return between / np.maximum(within, 1e-300)

    observed = float(f_stat(v[None])[0])
    rng = make_rng(seed_seq)
    f = f_stat(np.stack([rng.permutation(v) for _ in range(n_permutations)]))
    p = (1 + int(np.sum(f >= observed - 1e-12 * abs(observed)))) / (1 + n_permutations)
    return observed, p
