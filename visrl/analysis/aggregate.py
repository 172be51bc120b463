"""Final performance over runs as Agarwal et al. (2021, "Deep Reinforcement Learning at the Edge of the Statistical
Precipice") report it: interquartile means and performance profiles with bootstrap intervals over runs. On
``scipy.stats.bootstrap``: rliable 1.2 installs with this numpy but fails on import (its dependency arch does not
import under pandas 3)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd
from scipy import stats as _st

from visrl.core.seeding import child_seed, make_rng
from visrl.core.stats import bootstrap_ci, finite_values


def iqm(values, axis: int = -1) -> np.ndarray:
    """Interquartile mean along ``axis``, boundary values weighted by overlap (rliable's ``trim_mean(x, 0.25)`` for n %
    4 == 0)."""
    x = np.moveaxis(np.sort(np.asarray(values, dtype=float), axis=axis), axis, -1)
    n = x.shape[-1]
    if n == 0:
        return np.full(x.shape[:-1], np.nan)
    # weight of sorted value i: overlap of [i, i+1) with [n/4, 3n/4), normalised by n/2
    edges = np.arange(n + 1, dtype=float)
    w = np.clip(np.minimum(edges[1:], 0.75 * n) - np.maximum(edges[:-1], 0.25 * n), 0.0, None)
    return (x * w).sum(axis=-1) / w.sum()


def _groups(final: pd.DataFrame, value: str, by: list, seed_seq):
    """Per ``by`` group: its key, its rows and its own resampling stream (adding a group does not move the others')."""
    missing = [c for c in by + [value] if c not in final.columns]
    if missing:
        raise ValueError(f"final must have the columns {missing} (one row per run, e.g. from final_performance)")
    root = seed_seq if seed_seq is not None else np.random.SeedSequence(0)
    groups = enumerate(final.groupby(by, sort=False))
    return [(key if isinstance(key, tuple) else (key,), g, child_seed(root, gi)) for gi, (key, g) in groups]


def iqm_table(
    final: pd.DataFrame,
    value: str = "steps",
    by: Sequence[str] = ("condition",),
    n_resamples: int = 2000,
    seed_seq: np.random.SeedSequence | None = None,
) -> pd.DataFrame:
    """Per ``by`` group: IQM of ``value`` over its runs with a 95% percentile bootstrap interval over runs."""
    by = list(by)
    rows = []
    for key, g, ss in _groups(final, value, by, seed_seq):
        v = finite_values(g[value])  # NaN bounds below two values or all equal
        m, lo, hi = bootstrap_ci(v, iqm, n_resamples=n_resamples, seed_seq=ss, method="percentile")
        rows.append((*key, m, lo, hi, float(v.mean()) if v.size else np.nan, v.size))
    return pd.DataFrame(rows, columns=by + ["iqm", "lo", "hi", "mean", "n_runs"])


def performance_profiles(
    final: pd.DataFrame,
    value: str = "steps",
    by: Sequence[str] = ("condition",),
    taus=None,
    n_resamples: int = 2000,
    seed_seq: np.random.SeedSequence | None = None,
) -> pd.DataFrame:
    """Per group and ``tau`` (default: 50 over all values), the share of runs with ``value <= tau``, with a bootstrap
    band."""
    by = list(by)
    groups = _groups(final, value, by, seed_seq)
    all_v = finite_values(final[value])
    if taus is None:
        if all_v.size == 0:
            raise ValueError(f"final[{value!r}] holds no finite value")
        taus = np.linspace(all_v.min(), all_v.max(), 50)
    taus = np.asarray(taus, dtype=float).ravel()
    out = []
    for key, g, ss in groups:
        v = finite_values(g[value])
        below = (v[:, None] <= taus[None, :]).astype(float)  # (runs, taus)
        frac = below.mean(axis=0)
        lo = hi = np.full(taus.size, np.nan)
        if v.size >= 2:
            kw = dict(n_resamples=n_resamples, confidence_level=0.95, method="percentile", rng=make_rng(ss))
            ci = _st.bootstrap((below,), np.mean, axis=0, vectorized=True, **kw).confidence_interval
            # a constant column (every run below or above tau) has a degenerate band: the value itself
            lo, hi = np.where(np.isnan(ci.low), frac, ci.low), np.where(np.isnan(ci.high), frac, ci.high)
        columns = {"tau": taus, "fraction": frac, "lo": lo, "hi": hi, "n_runs": v.size}
        out.append(pd.DataFrame({**{c: [k] * taus.size for c, k in zip(by, key)}, **columns}))
    return pd.concat(out, ignore_index=True)
