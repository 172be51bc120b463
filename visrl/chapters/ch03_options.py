"""Notebook 03 (options): its parameters, declared once (docs/method.md §8.4)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import pandas as pd
from scipy import stats as scipy_stats

from visrl.analysis.claims import Difference, NotTested, Outcome
from visrl.analysis.verdicts import by_sign
from visrl.chapters.rules import OPTION_FACTOR_MEASURE, OPTION_FACTOR_WHERE, option_bands  # noqa: F401  (notebook 03 reads ch.OPTION_FACTOR_*)
from visrl.core.params import Bool, Choice, Int, NotebookParams, Real, Seq, mode
from visrl.core.validation import check_choice

TASKS = ("one_goal", "two_goal")


@dataclass(frozen=True)
class Distinct:
    """A list of at least ``min_length`` distinct items, each passing ``item``, holding ``required``."""

    item: Callable
    min_length: int = 1
    required: tuple = ()

    def __call__(self, name: str, value: Any, params: Any = None) -> tuple:
        items = Seq(self.item, min_length=self.min_length)(name, value, params)
        if len(set(items)) != len(items):
            raise ValueError(f"{name} must list distinct values; got {value!r}")
        missing = [r for r in self.required if r not in items]
        if missing:
            raise ValueError(f"{name} must include {', '.join(repr(m) for m in missing)}; got {value!r}")
        return tuple(items)


@dataclass(frozen=True)
class Chapter03(NotebookParams):
    notebook: ClassVar[str] = "03_options"

    n_runs: int | None = mode(full=50, quick=5, check=Int(min=2))
    """None: 50 in full mode, 5 in quick mode (one-goal studies, greedy-action bars)"""
    tasks: tuple | None = mode(full=TASKS, quick=("one_goal",), check=Distinct(Choice(TASKS), required=("one_goal",)))
    """None: ("one_goal", "two_goal") in full mode, ("one_goal",) in quick mode: tasks of the training studies (one_goal always: the bars and the sensitivity use it)"""
    n_runs_two_goal: int | None = mode(full=20, quick=3, check=Int(min=2))
    """None: 20 in full mode, 3 in quick mode (two-goal task: long episodes)"""
    n_reps: int | None = mode(full=20, quick=3, check=Int(min=2))
    """None: 20 in full mode, 3 in quick mode: runs per gamma / alpha value"""
    gammas: tuple | None = mode(
        full=(0.7, 0.8, 0.9, 0.99), quick=(0.9, 0.99), check=Distinct(Real(0.0, 1.0), min_length=2)
    )
    """None: (0.7, 0.8, 0.9, 0.99) in full mode, (0.9, 0.99) in quick mode (alpha stays 0.3)"""
    alphas: tuple | None = mode(
        full=(0.1, 0.3, 0.5, 0.9), quick=(0.1, 0.3), check=Distinct(Real(0.0, 1.0), min_length=2)
    )
    """None: (0.1, 0.3, 0.5, 0.9) in full mode, (0.1, 0.3) in quick mode (gamma stays 0.9)"""
    map_spacing: float | None = mode(full=0.1, quick=0.25, check=Real(0.01, 1.0))
    """None: 0.1 m in full mode, 0.25 m in quick mode (grid of the seeing-nothing maps)"""
    cache: bool | None = mode(full=True, quick=False, check=Bool())
    """None: True in full mode (trained results stored under data/results/), False in quick mode"""


# ============================================================================ declared before the numbers

#: share of poses with nothing in view above which "the option's state is common"
BLIND_SHARE_MIN = 0.40
#: bootstrap resamples for the ratio intervals
N_BOOT = 4999

# Power of the one asserted claim (the option reduces the one-goal training cost, Welch test).
# Effect: the earlier full-mode batch measured the option factor 2.64x on one goal (issue 14's
# gap table); SDs over runs: issue 12's quick run at seed 7 (5 runs: 15,642 [10,563, 20,722]
# without vs 8,018 [4,793, 11,242] with the option), i.e. SD = half-width / t(0.975, 4) * sqrt(5).
OPTION_COST_EFFECT = 15_642 - 8_018
OPTION_COST_SD = ((5_079 / 2.776 * 5**0.5) ** 2 / 2 + (3_224 / 2.776 * 5**0.5) ** 2 / 2) ** 0.5


def declared():
    bands = option_bands()
    rows = [
        (f"option factor ({t})", f"ratio of mean training steps in [{lo:.2f}, {hi:.2f}]")
        for t, (lo, hi) in bands.items()
    ]
    rows += [
        ("option reduces training cost", "Welch difference, Holm within the notebook"),
        ("option reduces outliers", "per-run outlier shares, Welch difference"),
        ("vision penalty learns better", "training steps (skewed): Mann-Whitney, medians"),
        ("epsilon-greedy beats random", "per-run agreement with the rule-based action"),
        ("gamma / alpha not significant", "not tested: true by construction of the thesis' one run per value"),
        ("nothing in view is common", f"blind share > {BLIND_SHARE_MIN:.0%} in every task"),
    ]
    return pd.DataFrame(rows, columns=["claim", "rule"]).set_index("claim")


def gamma_alpha_test(groups: dict, reference) -> NotTested:
    """``gamma_alpha_not_significant``: not tested (the reason says why), with each value's difference."""
    ref = np.asarray(reference, float)
    parts = []
    for k, v in groups.items():
        o = Difference(v, ref, "greater", labels=(k, "thesis value")).evaluate(0.05)
        parts.append(f"{k}: {o.evidence.split('difference ')[-1]}")
    return NotTested(
        "true by construction: the thesis says its sensitivity results are not significant because it ran "
        "one run per value, and with one run no difference can be; this study's runs per value give, as "
        "difference to the thesis value in total training steps: " + "; ".join(parts)
    )


# ============================================================================ thesis claims of issue 19
# §6.1.2's "a higher gamma and a higher alpha can speed up the learning": a trend over the sweep's
# values, declared before the numbers. Total training steps per run are skewed (a few long runs),
# so the trend is a rank correlation over all runs (every value's runs, the thesis pair's included).

ISSUE19_CLAIMS = (
    (
        "higher_gamma_speeds_learning",
        "trend",
        "sensitivity study: total training steps per run at gamma 0.7 ... 0.99 (alpha 0.3)",
        "Kendall's tau-b of (gamma, steps) over runs, negative",
    ),
    (
        "higher_alpha_speeds_learning",
        "trend",
        "sensitivity study: total training steps per run at alpha 0.1 ... 0.9 (gamma 0.9)",
        "Kendall's tau-b of (alpha, steps) over runs, negative",
    ),
)


@dataclass
class Trend:
    """Claim: ``y`` falls (``direction="decreasing"``) or rises as ``x`` grows, one (x, y) pair per
    run: Kendall's tau-b (two-sided; ties allowed); with the Holm-corrected p below alpha the verdict
    follows tau's sign."""

    x: Any
    y: Any
    direction: str = "decreasing"
    labels: tuple[str, str] = ("x", "y")

    def evaluate(self, alpha: float) -> Outcome:
        check_choice("direction", self.direction, ("decreasing", "increasing"))
        x, y = np.asarray(self.x, dtype=float), np.asarray(self.y, dtype=float)
        if x.shape != y.shape or np.unique(x).size < 2:
            raise ValueError("x and y must be paired values (one per run) with at least two distinct x")
        r = scipy_stats.kendalltau(x, y)
        tau, p = float(r.statistic), float(r.pvalue)
        lx, ly = self.labels
        med = ", ".join(f"{v:g}: {np.median(y[x == v]):,.0f}" for v in np.unique(x))
        text = f"median {ly} by {lx}: {med}; Kendall's tau {tau:+.2f} (n = {x.size} runs)"
        decide = by_sign(alpha, int(np.sign(tau)), -1 if self.direction == "decreasing" else 1)
        return Outcome("Kendall's tau-b (trend)", text, decide, p_value=p)
