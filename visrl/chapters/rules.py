"""Shared by notebooks 01 to 06, declared once: the "about k" rule, the option factors, Brown-Forsythe deviations."""

from __future__ import annotations

import numpy as np

from visrl.analysis.thesis import published

#: "about k" (times or steps): the 95% interval inside [k / ABOUT_FACTOR, ABOUT_FACTOR k]
ABOUT_FACTOR = 1.25
#: where data/thesis/published.csv holds the thesis' option factors ("the option cuts the steps
#: needed to learn by about 2.5x" one goal, "about 1.5x" two goals: primitive / extended sum of steps)
OPTION_FACTOR_WHERE, OPTION_FACTOR_MEASURE = "Table 1 text", "sum_of_steps_ratio_primitive_vs_extended"


def about_band(k: float) -> tuple[float, float]:
    return tuple(sorted((k / ABOUT_FACTOR, k * ABOUT_FACTOR)))


def option_factors() -> dict[str, float]:
    pub = published(where=OPTION_FACTOR_WHERE)
    return {r.task: r.value for r in pub[pub["measure"] == OPTION_FACTOR_MEASURE].itertuples()}


def option_bands() -> dict[str, tuple[float, float]]:
    return {task: about_band(k) for task, k in option_factors().items()}


def abs_dev(x) -> np.ndarray:
    """Absolute deviations from the median (the Brown-Forsythe test's values)."""
    x = np.asarray(x, dtype=float)
    return np.abs(x - np.median(x)) if x.size else x


def paired(per_run, a: str, b: str, col: str, by: str = "variant") -> tuple[np.ndarray, np.ndarray]:
    """``col`` of the runs that have both ``by`` == ``a`` and ``by`` == ``b``, paired by run (same seeds)."""
    w = per_run[per_run[by].isin([a, b])].pivot(index="run", columns=by, values=col).dropna()
    return w[a].to_numpy(float), w[b].to_numpy(float)
