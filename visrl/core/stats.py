"""Statistics over independent runs, thin wrappers of ``scipy.stats`` (rliable's style). The thesis reported single
runs; the notebooks repeat every condition over seeded runs, and every input is one value per run, never per episode."""

from __future__ import annotations

import math

import numpy as np
from scipy import stats as _st

from visrl.core.seeding import make_rng
from visrl.core.validation import check_int, check_range


def finite_values(values) -> np.ndarray:
    v = np.asarray(values, dtype=float).ravel()
    return v[np.isfinite(v)]


def mean_ci(values, level: float = 0.95) -> tuple[float, float, float]:
    """(mean, lower, upper): the t interval of the mean over the finite values (NaN bounds below two)."""
    check_range("level", level, 0.0, 1.0, lo_open=True, hi_open=True)
    v = finite_values(values)
    if v.size == 0:
        return (np.nan, np.nan, np.nan)
    m = float(v.mean())
    if v.size < 2:
        return (m, np.nan, np.nan)
    h = float(_st.t.ppf(0.5 + level / 2, v.size - 1) * v.std(ddof=1) / np.sqrt(v.size))
    return (m, m - h, m + h)


def bootstrap_interval(
    data: tuple,
    statistic,
    *,
    level: float = 0.95,
    n_resamples: int = 9999,
    seed_seq: np.random.SeedSequence | None = None,
    method: str = "percentile",
    paired: bool = False,
) -> tuple[float, float]:
    """(lower, upper): ``scipy.stats.bootstrap`` of the vectorized ``statistic``, resampled by run from ``seed_seq``."""
    rng = make_rng(seed_seq if seed_seq is not None else np.random.SeedSequence(0))
    with np.errstate(invalid="ignore", divide="ignore"):
        kw = dict(n_resamples=n_resamples, confidence_level=level, method=method, paired=paired, rng=rng)
        ci = _st.bootstrap(data, statistic, vectorized=True, **kw).confidence_interval
    return float(ci.low), float(ci.high)


def bootstrap_ci(
    values,
    statistic=np.mean,
    level: float = 0.95,
    n_resamples: int = 9999,
    seed_seq: np.random.SeedSequence | None = None,
    method: str = "BCa",
) -> tuple[float, float, float]:
    """(estimate, lower, upper) of ``statistic`` over the finite values (NaN bounds below two values or all equal)."""
    check_range("level", level, 0.0, 1.0, lo_open=True, hi_open=True)
    check_int("n_resamples", n_resamples, min_value=1)
    v = finite_values(values)
    if v.size == 0:
        return (np.nan, np.nan, np.nan)
    est = float(statistic(v, axis=-1))
    if v.size < 2 or np.all(v == v[0]):
        return (est, np.nan, np.nan)
    kw = dict(level=level, n_resamples=n_resamples, seed_seq=seed_seq, method=method)
    return (est, *bootstrap_interval((v,), statistic, **kw))


def t_p_two_sided(d: float, se: float, df: float) -> float:
    """Two-sided t p-value of a difference ``d`` with standard error ``se`` (1 or 0 when se is 0)."""
    if se == 0:
        return 1.0 if d == 0 else 0.0
    return min(1.0, 2.0 * float(_st.t.sf(abs(d) / se, df)))


def t_half_width(se: float, df: float, alpha: float) -> float:
    return float(_st.t.ppf(1 - alpha / 2, df) * se) if se > 0 else 0.0


def tost_p(d: float, se: float, df: float, margin: float) -> float:
    """TOST p-value that |d| < ``margin``: the larger of the two one-sided t p-values (0 or 1 when se is 0)."""
    if se == 0:
        return 0.0 if abs(d) < margin else 1.0
    return max(float(_st.t.sf((d + margin) / se, df)), float(_st.t.sf((margin - d) / se, df)))


def holm(pvalues) -> np.ndarray:
    """Holm step-down adjusted p-values in the given order (NaNs stay NaN and do not count; scipy has no Holm)."""
    p = np.asarray(pvalues, dtype=float)
    out = np.full(p.shape, np.nan)
    ok = np.flatnonzero(np.isfinite(p.ravel()))
    order = ok[np.argsort(p.ravel()[ok], kind="stable")]
    m = order.size
    adj = np.maximum.accumulate((m - np.arange(m)) * p.ravel()[order]) if m else np.empty(0)
    out.ravel()[order] = np.minimum(adj, 1.0)
    return out


def runs_needed_for_effect(
    effect: float, sd: float, alpha: float = 0.05, power: float = 0.8, paired: bool = False, margin: float | None = None
) -> int | None:
    """Runs per group for a two-sided test of ``effect`` (or TOST within ``margin``) at per-run SD ``sd`` to reach
    ``power``: ``n = k (z_a + z_power)^2 sd^2 / dist^2``, k = 2 groups or 1 paired; None when no number would."""
    if not (np.isfinite(sd) and np.isfinite(effect)):
        return None
    if margin is None:
        dist, za = abs(effect), _st.norm.ppf(1 - alpha / 2)
    else:
        dist, za = margin - abs(effect), _st.norm.ppf(1 - alpha)
    if dist <= 0:
        return None
    n = (1 if paired else 2) * (za + _st.norm.ppf(power)) ** 2 * sd**2 / dist**2
    return max(2, int(math.ceil(n - 1e-9)))


def power_two_sample(effect: float, sd: float, n: int, alpha: float = 0.05, paired: bool = False) -> float:
    """Power of a two-sided test at ``alpha`` to detect ``effect`` with ``n`` runs per group
    (:func:`runs_needed_for_effect` inverted)."""
    check_int("n", n, min_value=1)
    check_range("alpha", alpha, 0.0, 1.0, lo_open=True, hi_open=True)
    if not (np.isfinite(effect) and np.isfinite(sd)) or sd < 0:
        raise ValueError(f"effect and sd must be finite (sd >= 0); got {effect!r}, {sd!r}")
    if sd == 0:
        return 1.0 if effect != 0 else alpha
    shift = abs(effect) / (sd * math.sqrt((1 if paired else 2) / n))
    z = _st.norm.ppf(1 - alpha / 2)
    return float(_st.norm.sf(z - shift) + _st.norm.cdf(-z - shift))
