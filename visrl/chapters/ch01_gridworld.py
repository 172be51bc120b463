"""Notebook 01 (gridworld sensitivity): its parameters, declared once (docs/method.md §8.2)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pandas as pd
from scipy import stats as st

from visrl.analysis.claims import AllOf  # noqa: F401  (the notebook calls ch.AllOf)
from visrl.analysis.options import ratio_interval
from visrl.analysis.tables import comparison, comparison_frame, comparison_row
from visrl.analysis.verdicts import band_verdict
from visrl.chapters.rules import ABOUT_FACTOR, about_band  # noqa: F401  (the notebook calls ch.about_band)
from visrl.core.params import Int, NotebookParams, Real, mode, plain
from visrl.gridworld.measures import last_episodes, steps_to_final
from visrl.gridworld.world import GridWorldParams


@dataclass(frozen=True)
class Chapter01(NotebookParams):
    notebook: ClassVar[str] = "01_gridworld_sensitivity"

    n_runs: int | None = mode(full=20, quick=4, check=Int(min=1))
    """seeded runs per condition; None: 20 in full mode, 4 in quick mode"""
    n_episodes: int | None = mode(full=500, quick=100, check=Int(min=2))  # min 2: two policy snapshots to compare
    """studies 1 and 4 (thesis 500); None: 500 full, 100 quick"""
    sweep_episodes: int | None = mode(full=500, quick=15, check=Int(min=1))
    """study 2: training episodes, then as many measured ones (thesis 500 + 500); None: 500 full, 15 quick"""
    size_episodes: int | None = mode(full=500, quick=12, check=Int(min=1))
    """study 3, 20 x 20 and 40 x 40 (thesis 500); None: 500 full, 12 quick"""
    size_episodes_60: int | None = mode(full=3500, quick=12, check=Int(min=1))
    """study 3, 60 x 60 (thesis 3500); None: 3500 full, 12 quick"""
    action_episodes: int | None = mode(full=2000, quick=100, check=Int(min=1))
    """study 5, action sets (thesis 2000, last 500); None: 2000 full, 100 quick"""
    reward_episodes: int | None = mode(full=1000, quick=50, check=Int(min=1))
    """study 5, reward schemes (thesis 1000, last 500; 2000: the shared run before issue 20); None: 1000 full, 50 quick"""
    epsilon: float = plain(0.6, check=Real(0.0, 1.0))
    """studies 1, 3, 4, 5: probability of the greedy action"""
    alpha: float = plain(0.3, check=Real(0.0, 1.0))
    """learning rate"""
    gamma: float = plain(0.95, check=Real(0.0, 1.0))
    """discount"""


# ============================================================================ declared before the numbers

#: Table 4.1 and the steps to final performance, side by side: visrl's 95% interval within 20%
TABLE_RULE = "within 20%"
#: "does not improve": the improvement (first minus last block, per run) is below this share of
#: the first block's mean (a one-sided bound, tested against -margin)
NO_IMPROVEMENT_SHARE = 0.10
#: "far fewer states": below this share of the absolute agent's at every size
FEWER_STATES_SHARE = 0.10
#: "nearly quadratic / linear": the fit of that degree explains at least this share of the
#: variance of the per-value means (and the quadratic beats the line by at least SHAPE_GAIN)
SHAPE_R2, SHAPE_GAIN = 0.90, 0.10


def declared():
    rows = [
        ("Table 4.1, steps to final", f"95% interval {TABLE_RULE} of the thesis value"),
        ("'about k' (times or steps)", f"95% interval in [k / {ABOUT_FACTOR}, {ABOUT_FACTOR} k]"),
        ("does not improve (9 x 9)", f"improvement < {NO_IMPROVEMENT_SHARE:.0%} of the first block (one-sided)"),
        ("far fewer states", f"< {FEWER_STATES_SHARE:.0%} of absolute at every size"),
        ("nearly quadratic / linear", f"R^2 >= {SHAPE_R2}; quadratic beats line by >= {SHAPE_GAIN}"),
        ("A better / worse than B", "Welch difference of per-run means, Holm"),
        ("several parts at once", "every part in the claimed direction (largest p)"),
    ]
    return pd.DataFrame(rows, columns=["claim", "rule"]).set_index("claim")


def shape_fit(x, y) -> dict:
    """R^2 of a straight line and of a quadratic through the points (x, y), the line's slope and
    the quadratic's leading coefficient (``curvature``: > 0 opens upwards, both ends worse)."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    ss = float(np.sum((y - y.mean()) ** 2))
    out = {}
    for deg, name in ((1, "linear"), (2, "quadratic")):
        c = np.polyfit(x, y, deg)
        res = float(np.sum((y - np.polyval(c, x)) ** 2))
        out[f"r2_{name}"] = 1.0 - res / ss if ss > 0 else float("nan")
        out["slope" if deg == 1 else "curvature"] = float(c[0])
    return out


def share_below(t41: pd.DataFrame, frame: pd.DataFrame, measure: str) -> list[float]:
    """Per row of a Table 4.1 side-by-side ``frame`` (condition "state / size" or "size / random"), the
    share of runs of THAT state and world size whose ``measure`` lies below the thesis value."""
    out = []
    for r in frame.itertuples():
        parts = [x.strip() for x in str(r.condition).split(" / ")]  # "vision / 20", "60 / random"
        size = next(x for x in parts if x.isdigit())
        state = next(x for x in parts if not x.isdigit())
        runs = t41.loc[(t41.state == state) & (t41["size"] == int(size)), measure]
        out.append(float(np.mean(runs < float(str(r.thesis).replace(",", "")))) if len(runs) else np.nan)
    return out


def table41_runs(frame, last: int, block: int):
    """One row per run of study 3 (world size) in the columns of Table 4.1 and section 4.2.3, and
    ``truncated``: the share of its episodes at the step limit."""
    kind = np.where(frame["epsilon"] == 0, "random", frame["state"])
    f = frame.assign(kind=kind)
    rows = []
    for (size, k), g in f.groupby(["size", "kind"], sort=True):
        last_m = last_episodes(g, last).groupby("run")["steps"].mean()
        n_states = g[g["episode"] == g["episode"].max()].set_index("run")["n_states"]
        to_final = steps_to_final(g, block=block).set_index("run")["steps_to_final"]
        trunc = (g["steps"] >= GridWorldParams().max_steps).groupby(g["run"]).mean()
        policy = "random" if k == "random" else "learned"
        for run in last_m.index:
            to, states = float(to_final.get(run, np.nan)), float(n_states.get(run, np.nan))
            rows.append(("one_goal", k, policy, int(size), int(run), float(last_m[run]), states, to, float(trunc[run])))
    columns = ["task", "state", "policy", "size", "run", "mean_steps_last_100", "distinct_states", "steps_to_final"]
    return pd.DataFrame(rows, columns=[*columns, "truncated"])


def derived_side_by_side(specs: list[dict], table_id: str, title: str, seed=0, n_boot: int = 4999):
    """Side by side for published ratios (bootstrap interval over runs) and differences (Welch 95%
    interval) of two groups of runs; each spec: measure, task, condition, kind ("ratio" or
    "difference"), a, b (per-run values), thesis, band (declared). Returns ``(frame, table)``."""
    rows = []
    for s in specs:
        a, b = (np.asarray(s[k], dtype=float) for k in ("a", "b"))
        a, b = a[np.isfinite(a)], b[np.isfinite(b)]
        if s["kind"] == "ratio":
            m, lo, hi = ratio_interval(a, b, n_boot, seed)
        else:
            m = float(a.mean() - b.mean()) if a.size and b.size else float("nan")
            lo = hi = float("nan")
            if a.size >= 2 and b.size >= 2:  # Welch's interval; without spread in either group, the point
                lo, hi = st.ttest_ind(a, b, equal_var=False).confidence_interval() if np.ptp(a) or np.ptp(b) else (m, m)
        interval, n = (m, float(lo), float(hi)), min(a.size, b.size)
        short = f"{s['measure'].replace('_', ' ')[:34]}: {s['condition']}"
        extra = {"verdict": band_verdict(lo, hi, s["band"]), "band": list(s["band"]), "_short": short}
        rows.append(comparison_row(s["task"], s["condition"], s["measure"], float(s["thesis"]), interval, n, **extra))
    rule = f"95% interval within the declared band ('about k': [k / {ABOUT_FACTOR}, {ABOUT_FACTOR} k])"
    return comparison_frame(rows), comparison(table_id, title, rule, rows)


# Power of the one asserted claim (the vision agent's Q-values keep changing more, Welch test).
# The earlier full-mode batch measured sum |dQ| per episode over the last 100 episodes of
# vision 32.7 vs absolute 0.31; the quick run at seed 0 (4 runs, 100 episodes) gave the smaller
# effect 23.6 - 2.0 = 21.6 with the vision agent's SD 2.45 (half-width 3.9 / t(0.975, 3) * 2).
# The power uses the smaller (quick) effect and a rounded-up SD, so it is conservative in both modes.
DQ_EFFECT = 21.6
DQ_SD = 2.5


# ============================================================================ thesis claims of issue 19
# (claim of data/thesis/claims.csv, form, data, test). Step counts per run are skewed (runs stuck at
# the 5000-step limit), so "better" is a rank test (Mann-Whitney U, or Wilcoxon when paired).

ISSUE19_CLAIMS = (
    (
        "vision_beats_random",
        "better",
        "study 1: per-run mean steps over all episodes, vision vs random policy",
        "Mann-Whitney U, vision lower",
    ),
    (
        "high_epsilon_worse_vision",
        "trend (rank order)",
        "study 2, vision, epsilon sweep: per-run mean steps after training at epsilon 0.5, 0 and 1",
        "rank order 0.5 < 0 < 1 (each adjacent pair, Welch)",
    ),
    (
        "vision_best_epsilon_half",
        "better",
        "study 2, vision, epsilon sweep: epsilon 0.5 against its neighbours 0.25 and 0.75",
        "Mann-Whitney U each, all parts",
    ),
    (
        "absolute_epsilon_linear",
        "trend (shape)",
        "study 2, absolute, epsilon sweep: the per-value means",
        f"line fit R^2 >= {SHAPE_R2} with a negative slope (fewer steps as epsilon grows)",
    ),
    (
        "absolute_alpha_quadratic",
        "trend (shape)",
        "study 2, absolute, alpha sweep without alpha 0: the per-value means",
        f"quadratic R^2 >= {SHAPE_R2}, {SHAPE_GAIN} above the line's, opening upwards",
    ),
    (
        "vision_fewer_states",
        "bound",
        "study 3: mean distinct states per size, vision vs absolute",
        f"vision below {FEWER_STATES_SHARE:.0%} of absolute at every size",
    ),
    (
        "walls_help_despite_similar_states",
        "better",
        "study 4: per-run mean steps of the last episodes, walls vs +2 objects (distinct states shown)",
        "Mann-Whitney U, walls lower",
    ),
    (
        "absolute_reward_extended_best",
        "better",
        "study 5: per-run mean steps of the last quarter, vision "
        "states: absolute reward + extended actions vs each other case",
        "Mann-Whitney U each, all parts",
    ),
)
#: the items of notebook 01 that are the project's own findings, not the thesis' claims
ISSUE19_CHECKS = (
    (
        "vision_gets_worse_with_training",
        "check",
        "study 1: per-run mean steps, first vs last block (paired)",
        "Welch, paired",
    ),
    (
        "vision_vs_random_60",
        "check",
        "study 3: per-run mean steps of the last episodes at 60 x 60, vision vs "
        "random (Table 4.1's single runs: 1502 vs 4628)",
        "Mann-Whitney U, vision lower",
    ),
)


def shape_verdict(fit: dict, shape: str) -> tuple[str, str]:
    """(verdict, evidence) of a declared curve shape (:data:`SHAPE_R2`, :data:`SHAPE_GAIN`)."""
    if shape == "linear_improving":
        ok = fit["r2_linear"] >= SHAPE_R2 and fit["slope"] < 0
    elif shape == "quadratic_u":
        ok = (
            fit["r2_quadratic"] >= SHAPE_R2
            and fit["r2_quadratic"] - fit["r2_linear"] >= SHAPE_GAIN
            and fit["curvature"] > 0
        )
    else:
        raise ValueError(f"shape must be 'linear_improving' or 'quadratic_u'; got {shape!r}")
    text = (
        f"R^2 linear {fit['r2_linear']:.2f} (slope {fit['slope']:+.0f} steps per unit), quadratic "
        f"{fit['r2_quadratic']:.2f} (curvature {fit['curvature']:+.0f})"
    )
    return ("reproduced" if ok else "not reproduced"), text
