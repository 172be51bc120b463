"""Tables of notebook 03: blind poses, outlier episodes of the greedy block, the runs' greedy actions and their
agreement with the rule-based controller, the option factor and parameter sensitivity."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from visrl.analysis import blocks
from visrl.analysis.tables import comparison, comparison_frame, comparison_row
from visrl.analysis.verdicts import band_verdict, ratio_interval
from visrl.core.stats import mean_ci
from visrl.core.validation import check_range
from visrl.room.controllers import OPTION, RIGHT, rule_actions
from visrl.room.rules import state_masks
from visrl.scene.tasks import Task, check_headings, get_task, in_flight_area, inside_room
from visrl.vision.cameras import make_camera
from visrl.vision.encoder import Thresholds, column_values, state_from_index, state_string

ACTION_LABELS = ("forward", "left", "right", "option")


def blind_map_data(
    task: Task | str = "one_goal",
    headings: Sequence[int] = (0, 2, 4, 6, 8, 10, 12, 14),
    spacing: float = 0.1,
    width: int = 800,
    height: int = 600,
):
    """``(xs, ys, seen)``: the flight area's grid and, per heading, where a ray-cast encoder column sees a marker."""
    task = get_task(task)
    check_range("spacing", spacing, 0.01, 1.0)
    headings = check_headings(np.asarray(headings))
    xs = np.arange(task.area[:, 0].min(), task.area[:, 1].max() + 1e-9, spacing)  # rows: xmin, xmax, ymin, ymax
    ys = np.arange(task.area[:, 2].min(), task.area[:, 3].max() + 1e-9, spacing)
    gx, gy = np.meshgrid(xs, ys)
    ok = in_flight_area(task, gx, gy) & inside_room(task, gx, gy, margin=1e-3)
    cam = make_camera("raycast", task, width, height)
    thr = Thresholds.scaled(width, height)
    seen = np.zeros((len(headings),) + gx.shape, dtype=bool)
    for k, h in enumerate(headings):
        counts = cam.counts(gx[ok], gy[ok], np.full(ok.sum(), h))
        seen[k][ok] = column_values(counts, thr.min_pixels).any(axis=1)
    return xs, ys, np.ma.array(seen, mask=np.broadcast_to(~ok, seen.shape))


def blind_fraction_table(
    tasks: Sequence[str], headings: Sequence[int] = tuple(range(16)), spacing: float = 0.2
) -> pd.DataFrame:
    """Share of flight-area poses where every column is 0, per task and heading (``heading=-1``: all together)."""
    rows = []
    for t in tasks:
        _, _, seen = blind_map_data(t, list(headings), spacing)
        inside = ~np.ma.getmaskarray(seen)
        blind = inside & ~np.ma.getdata(seen)
        for h, ins, bl in [*zip(headings, inside, blind), (-1, inside, blind)]:  # -1: all headings together
            rows.append({"task": t, "heading": int(h), "n_poses": int(ins.sum()), "nothing_seen": bl.sum() / ins.sum()})
    return pd.DataFrame(rows)


def outlier_table(final: pd.DataFrame, by: Sequence[str] = ("task", "actions")) -> pd.DataFrame:
    """Outlier counts of the final-block episodes per group over Tukey's fence (Q3 + 1.5 IQR) of the task's pooled
    episodes."""
    steps = final.groupby("task", sort=False)["steps"]
    q1, q3 = (steps.transform(lambda x, p=p: np.percentile(x, p)) for p in (25, 75))
    f = final.assign(fence=q3 + 1.5 * (q3 - q1), limit=~final["success"].astype(bool))
    f["outlier"] = f["steps"] > f["fence"]
    return (
        f.groupby(list(dict.fromkeys(["task", *by])), sort=False)
        .agg(
            n_episodes=("steps", "size"),
            median=("steps", "median"),
            mean=("steps", "mean"),
            max=("steps", "max"),
            fence=("fence", "first"),
            n_outliers=("outlier", "sum"),
            outlier_share=("outlier", "mean"),
            n_step_limit=("limit", "sum"),
        )
        .reset_index()
    )


def outlier_shares(final: pd.DataFrame, by: Sequence[str] = ("task", "actions"), *, fences: pd.DataFrame):
    """``(per_run, summary)``: each run's share of final-block episodes over its task's fence, and their mean per group."""
    by = list(by)
    fence = fences.groupby("task")["fence"].first()
    f = final.assign(outlier=final["steps"].to_numpy() > final["task"].map(fence).to_numpy())
    per_run = (
        f.groupby(by + ["run"], sort=False)
        .agg(n_episodes=("steps", "size"), outlier_share=("outlier", "mean"))
        .reset_index()
    )
    return per_run, blocks.summarize_runs(per_run, "outlier_share", by)


def greedy_actions(q: np.ndarray, extended: bool) -> np.ndarray:
    """Greedy action per run and state of ``q`` (runs, states, actions), ties to the lowest index; -1 where never
    visited."""
    q = np.asarray(q, dtype=float)
    if q.ndim != 3:
        raise ValueError(f"q must have shape (n_runs, n_states, n_actions); got {q.shape}")
    mask = state_masks(state_from_index(np.arange(q.shape[1]))[:, :3], bool(extended))[:, : q.shape[2]]
    greedy = np.argmax(np.where(mask[None], q, -np.inf), axis=2)  # first maximum = lowest index
    seen = np.any((q != 0) & mask[None], axis=2)
    return np.where(seen, greedy, -1)


def greedy_action_shares(q: np.ndarray, extended: bool) -> pd.DataFrame:
    """Per state some run visited, the share of runs whose greedy action is each action, or "unseen"."""
    g = greedy_actions(q, extended)
    states = np.flatnonzero(np.any(g >= 0, axis=0))
    cols = g[:, states]  # (runs, states)
    return pd.DataFrame(
        {
            "state": states,
            "state_string": [state_string(state_from_index(int(s))) for s in states],
            "n_runs_seen": (cols >= 0).sum(axis=0),
            **{name: (cols == a).mean(axis=0) for a, name in enumerate(ACTION_LABELS)},
            "unseen": (cols < 0).mean(axis=0),
        }
    )


def consistency_table(shares: pd.DataFrame, n_goals: int, min_seen_share: float = 0.5) -> dict:
    """Over the states most runs visited: the mean share choosing the modal action, and the rule-based controller's."""
    check_range("min_seen_share", min_seen_share, 0.0, 1.0)
    keep = shares[1.0 - shares["unseen"].to_numpy() >= min_seen_share - 1e-12]  # the share of runs that saw it
    if keep.empty:
        return {"n_states": 0, "modal_share": float("nan"), "rule_share": float("nan")}
    acts = keep[list(ACTION_LABELS)].to_numpy()
    vis = acts.sum(axis=1)
    modal = acts.max(axis=1) / vis
    rule = rule_actions(state_from_index(keep["state"].to_numpy()), n_goals)
    same = acts[np.arange(len(keep)), rule]
    # the rule's option means "turn right while nothing is seen": a learned right turn is the same motion
    same = np.where(rule == OPTION, same + acts[:, RIGHT], same)
    return {"n_states": len(keep), "modal_share": float(np.mean(modal)), "rule_share": float(np.mean(same / vis))}


def sensitivity_table(per_run: pd.DataFrame, param: str, metric: str) -> pd.DataFrame:
    """Mean, 95% t interval, sd and median of ``metric`` over runs for each value of ``param``."""
    for c in (param, metric):
        if c not in per_run.columns:
            raise ValueError(f"per_run must have a column {c!r}; has {list(per_run.columns)}")
    rows = []
    for v, x in per_run.groupby(param, sort=True)[metric]:
        m, lo, hi = mean_ci(x.to_numpy())
        rows.append(
            {param: v, "n_runs": len(x), "mean": m, "lo": lo, "hi": hi, "sd": x.std(ddof=1), "median": x.median()}
        )
    return pd.DataFrame(rows)


def rule_agreement_per_run(q: np.ndarray, extended: bool, n_goals: int, states: Sequence[int]) -> np.ndarray:
    """Per run, the share of the visited ``states`` whose greedy action is the rule-based controller's (NaN: none
    visited)."""
    g = greedy_actions(q, extended)
    states = np.asarray(list(states), dtype=np.int64)
    if states.size == 0:
        return np.full(g.shape[0], np.nan)
    rule = rule_actions(state_from_index(states), n_goals)
    act = g[:, states]
    same = (act == rule[None]) | ((rule[None] == OPTION) & (act == RIGHT))
    seen = act >= 0
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(seen.any(axis=1), (same & seen).sum(axis=1) / seen.sum(axis=1), np.nan)


def option_factor_table(total_steps: pd.DataFrame, bands: dict, thesis: dict, n_boot: int = 4999, seed=0):
    """The option factor (steps without / with the option) per task with its bootstrap interval and band verdict."""
    rows = []
    for task, g in total_steps.groupby("task", sort=False):
        if task not in thesis:
            continue
        a = g.loc[g["actions"] == "primitive", "total_steps"].to_numpy(dtype=float)
        b = g.loc[g["actions"] == "extended", "total_steps"].to_numpy(dtype=float)
        interval, (blo, bhi) = ratio_interval(a, b, n_boot, seed), bands[task]
        verdict = band_verdict(*interval[1:], (blo, bhi))
        measure, n = "sum_of_steps_ratio_primitive_vs_extended", min(a.size, b.size)
        row = comparison_row(task, "start=random", measure, float(thesis[task]), interval, n, verdict=verdict)
        rows.append(row | {"band": [blo, bhi]})
    title = "Option factor: training steps without / with the option (random starts)"
    rule = "factor's 95% interval within the declared band [k/1.25, 1.25k]"
    return comparison_frame(rows), comparison("option factors", title, rule, rows)
