"""Tables and figures of notebook 03 (why the option helps, exploration, penalty, gamma/alpha).

Tables (computed from the engine's tidy frame and Q-tables; the figures draw them):

- :func:`blind_fraction_table`: share of poses per heading where no column sees a colour
  (the states the option acts in), from
  :func:`visrl.plots.room.blind_map_data`.
- :func:`final_block_episodes` / :func:`outlier_table`: episodes of the fully greedy block and
  how many are outliers (above Q3 + 1.5 IQR of the task's pooled final episodes).
- :func:`greedy_action_shares`: for each state, the share of runs whose learned greedy
  action is forward / left / right / option, or that never visited the state.
- :func:`consistency_table` / :func:`modal_share_by_state`: how often runs agree on a
  state's greedy action, and with the rule-based controller.
- :func:`sensitivity_table` (significance: :func:`visrl.core.stats.permutation_f_test`): mean and 95% interval per
  parameter value, and a seeded permutation test of "the value makes no difference".

Figures:

- the seeing-nothing maps themselves are :func:`visrl.plots.room.blind_map`.
- :func:`outlier_boxes`: box plots of final-block steps with and without the option.
- :func:`greedy_action_bars`: stacked bars of learned greedy actions per state, one panel per
  exploration scheme, with the rule-based controller's action marked.
- :func:`penalty_curves`: learning curves (grouped run means with intervals) per penalty.
- :func:`sensitivity_plot`: mean and interval of a metric against gamma or alpha.
"""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from visrl.core.validation import check_int, check_range

ACTION_LABELS = ("forward", "left", "right", "option")
ACTION_COLOURS = {"forward": "tab:green", "left": "tab:blue", "right": "tab:orange", "option": "tab:purple", "unseen": "0.8"}


# ----------------------------------------------------------------------------- tables


def blind_fraction_table(tasks: Sequence[str], headings: Sequence[int] = tuple(range(16)), spacing: float = 0.2) -> pd.DataFrame:
    """Share of flight-area poses (``spacing`` m grid) where every column is 0, per task and heading.

    Computed with :func:`visrl.plots.room.blind_map_data` (ray-cast camera, encoder column
    values). One row per (task, heading) plus a row ``heading=-1`` per task for all listed
    headings together. Columns: task, heading, n_poses, nothing_seen.
    """
    from visrl.plots.room import blind_map_data

    rows = []
    for t in tasks:
        _, _, seen = blind_map_data(t, list(headings), spacing)
        inside = ~np.ma.getmaskarray(seen)
        blind = inside & ~np.ma.getdata(seen)
        for k, h in enumerate(headings):
            rows.append({"task": t, "heading": int(h), "n_poses": int(inside[k].sum()), "nothing_seen": float(blind[k].sum() / inside[k].sum())})
        rows.append({"task": t, "heading": -1, "n_poses": int(inside.sum()), "nothing_seen": float(blind.sum() / inside.sum())})
    return pd.DataFrame(rows)


def final_block_episodes(frame: pd.DataFrame, fraction: float = 0.2) -> pd.DataFrame:
    """The episodes of each condition's last ``fraction`` of training (the fully greedy block).

    A condition is identified by ``task`` and ``condition`` together, so frames of several
    :func:`visrl.analysis.experiments.run_conditions` calls (whose condition numbers restart at 0)
    can be concatenated.
    """
    check_range("fraction", fraction, 0.0, 1.0, lo_open=True)
    need = {"task", "condition", "episode", "steps"}
    if not need <= set(frame.columns):
        raise ValueError(f"frame must have the columns {sorted(need)} (a frame from visrl.analysis.experiments.run_conditions)")
    n_ep = frame.groupby(["task", "condition"])["episode"].transform("max") + 1
    first = n_ep - np.maximum((n_ep * fraction).round().astype(int), 1)
    return frame[frame["episode"] >= first].copy()


def outlier_table(final: pd.DataFrame, by: Sequence[str] = ("task", "actions")) -> pd.DataFrame:
    """Outlier counts of the final-block episodes per condition.

    The threshold is Tukey's upper fence, Q3 + 1.5 IQR, of all final-block episodes of the
    same task (pooled over the conditions compared), so both action sets are judged by the
    same yardstick. Columns: the ``by`` columns, n_episodes, median, mean, max, fence,
    n_outliers, outlier_share, n_step_limit (episodes that hit the step limit, success False).
    """
    by = list(by)
    rows = []
    for task, gt in final.groupby("task", sort=False):
        q1, q3 = np.percentile(gt["steps"], [25, 75])
        fence = q3 + 1.5 * (q3 - q1)
        for key, g in gt.groupby(by, sort=False):
            key = key if isinstance(key, tuple) else (key,)
            out = g["steps"] > fence
            rows.append({**dict(zip(by, key)), "n_episodes": len(g), "median": float(g["steps"].median()),
                         "mean": float(g["steps"].mean()), "max": int(g["steps"].max()), "fence": float(fence),
                         "n_outliers": int(out.sum()), "outlier_share": float(out.mean()),
                         "n_step_limit": int((~g["success"].astype(bool)).sum())})
    return pd.DataFrame(rows)


def greedy_actions(q: np.ndarray, extended: bool) -> np.ndarray:
    """Greedy action of every run in every state, or -1 where the run never visited the state.

    ``q`` has shape (n_runs, n_states, n_actions) (the engine's final Q-tables). A state
    counts as visited when any available action's value is non-zero (Q starts at 0 and every
    visit updates Q(s, a); an exact 0 after an update would need the target to be exactly 0).
    Available actions: forward/left/right, and the option only with ``extended`` and every
    column 0. Ties go to the lowest index, as in the learner.
    """
    from visrl.room.rules import state_masks
    from visrl.vision.encoder import state_from_index

    q = np.asarray(q, dtype=float)
    if q.ndim != 3:
        raise ValueError(f"q must have shape (n_runs, n_states, n_actions); got {q.shape}")
    states = state_from_index(np.arange(q.shape[1]))
    mask = state_masks(states[:, :3], bool(extended))[:, : q.shape[2]]
    qm = np.where(mask[None], q, -np.inf)
    greedy = np.argmax(qm, axis=2)  # first maximum = lowest index
    seen = np.any((q != 0) & mask[None], axis=2)
    return np.where(seen, greedy, -1)


def greedy_action_shares(q: np.ndarray, extended: bool, states: Sequence[int] | None = None) -> pd.DataFrame:
    """Per state, the share of runs whose greedy action is each action, or "unseen".

    ``states``: state indices to list (default: every state some run visited). Columns:
    state, state_string, n_runs_seen, forward, left, right, option, unseen (shares sum to 1).
    """
    from visrl.vision.encoder import state_from_index, state_string

    g = greedy_actions(q, extended)
    n_runs = g.shape[0]
    if states is None:
        states = np.flatnonzero(np.any(g >= 0, axis=0))
    states = np.asarray(states, dtype=np.int64)
    rows = []
    for s in states:
        col = g[:, s]
        row = {"state": int(s), "state_string": state_string(state_from_index(int(s))), "n_runs_seen": int(np.sum(col >= 0))}
        for a, name in enumerate(ACTION_LABELS):
            row[name] = float(np.sum(col == a)) / n_runs
        row["unseen"] = float(np.sum(col < 0)) / n_runs
        rows.append(row)
    return pd.DataFrame(rows)


def consistency_table(shares: pd.DataFrame, n_goals: int, min_seen_share: float = 0.5) -> dict:
    """Agreement of the runs' greedy actions, over states that at least ``min_seen_share`` of
    the runs visited.

    Returns a dict: n_states, modal_share (mean over states of the share of visiting runs
    that chose the state's most common action), rule_share (mean share of visiting runs whose
    action equals the rule-based controller's, with the option counted as a right turn when
    comparing to the rule's "turn right until seen").
    """
    from visrl.room.controllers import rule_actions
    from visrl.room.rules import OPTION, RIGHT
    from visrl.vision.encoder import state_from_index

    check_range("min_seen_share", min_seen_share, 0.0, 1.0)
    seen = 1.0 - shares["unseen"].to_numpy()
    keep = shares[seen >= min_seen_share - 1e-12]
    if keep.empty:
        return {"n_states": 0, "modal_share": float("nan"), "rule_share": float("nan")}
    acts = keep[list(ACTION_LABELS)].to_numpy()
    vis = acts.sum(axis=1)
    modal = acts.max(axis=1) / vis
    rule = rule_actions(state_from_index(keep["state"].to_numpy()), n_goals)
    same = acts[np.arange(len(keep)), rule]
    # the rule's option means "turn right while nothing is seen": a learned right turn is the same motion
    same = np.where(rule == OPTION, same + acts[:, RIGHT], same)
    return {"n_states": int(len(keep)), "modal_share": float(np.mean(modal)), "rule_share": float(np.mean(same / vis))}


def modal_share_by_state(shares: pd.DataFrame, states: Sequence[int]) -> pd.Series:
    """Per listed state, the share of the runs that visited it whose greedy action is the most common one."""
    t = shares.set_index("state").reindex(list(states))
    if t[list(ACTION_LABELS)].isna().any().any():
        raise ValueError("states must all be rows of shares (states some run visited)")
    acts = t[list(ACTION_LABELS)].to_numpy()
    return pd.Series(acts.max(axis=1) / acts.sum(axis=1), index=t.index, name="modal_share")


def sensitivity_table(per_run: pd.DataFrame, param: str, metric: str, level: float = 0.95) -> pd.DataFrame:
    """Mean, normal-approximation interval, sd and median of ``metric`` over runs for each value of ``param``."""
    from visrl.core.stats import mean_ci

    for c in (param, metric):
        if c not in per_run.columns:
            raise ValueError(f"per_run must have a column {c!r}; has {list(per_run.columns)}")
    rows = []
    for v, g in per_run.groupby(param, sort=True):
        m, lo, hi = mean_ci(g[metric].to_numpy(), level)
        rows.append({param: v, "n_runs": len(g), "mean": m, "lo": lo, "hi": hi, "sd": float(g[metric].std(ddof=1)),
                     "median": float(g[metric].median())})
    return pd.DataFrame(rows)


# ----------------------------------------------------------------------------- figures


def outlier_boxes(final: pd.DataFrame, fences: pd.DataFrame | None = None):
    """Box plots (log scale) of final-block steps per task, primitive vs extended actions.

    Dots beyond the whiskers are the individual outlier episodes; ``fences`` (an
    :func:`outlier_table`) adds each task's common outlier threshold as a dashed line.
    """
    tasks = list(dict.fromkeys(final["task"]))
    fig, axes = plt.subplots(1, len(tasks), figsize=(4.0 * len(tasks), 3.6), squeeze=False)
    for ax, t in zip(axes[0], tasks):
        sub = final[final["task"] == t]
        acts = [a for a in ("primitive", "extended") if a in set(sub["actions"])]
        data = [sub.loc[sub["actions"] == a, "steps"].to_numpy() for a in acts]
        ax.boxplot(data, whis=1.5, flierprops={"marker": ".", "markersize": 3, "alpha": 0.5})
        ax.set_xticks(range(1, len(acts) + 1), ["without option\n(primitive)" if a == "primitive" else "with option\n(extended)" for a in acts])
        ax.set_yscale("log")
        ax.set_ylabel("steps per episode (final greedy block)")
        ax.set_title(t)
        if fences is not None:
            f = fences.loc[fences["task"] == t, "fence"]
            if len(f):
                ax.axhline(float(f.iloc[0]), ls="--", lw=0.8, color="0.4", label="outlier fence (pooled)")
                ax.legend(fontsize=8, loc="lower right")
        ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    return fig


def greedy_action_bars(shares_by_scheme: dict, n_goals: int, max_states: int | None = None):
    """Stacked bars: for each state, the share of runs with each greedy action.

    ``shares_by_scheme``: label -> :func:`greedy_action_shares` table; all schemes are drawn
    on the union of their states, one panel each. A black dot marks the rule-based
    controller's action for the state (on top of the bar segment it would be).
    """
    from visrl.room.controllers import rule_actions
    from visrl.room.rules import OPTION, RIGHT
    from visrl.vision.encoder import state_from_index

    labels = list(shares_by_scheme)
    states = sorted(set().union(*(set(t["state"]) for t in shares_by_scheme.values())))
    if max_states is not None:
        # keep the states most runs visited (summed over schemes)
        seen = {s: 0.0 for s in states}
        for t in shares_by_scheme.values():
            for s, u in zip(t["state"], t["unseen"]):
                seen[s] += 1 - u
        states = sorted(sorted(states, key=lambda s: -seen[s])[:max_states])
    from visrl.vision.encoder import state_string

    names = [state_string(state_from_index(s)) for s in states]
    rule = rule_actions(state_from_index(np.array(states)), n_goals)
    fig, axes = plt.subplots(len(labels), 1, figsize=(max(8.0, 0.28 * len(states) + 2), 2.6 * len(labels)), sharex=True, squeeze=False)
    x = np.arange(len(states))
    for ax, lab in zip(axes[:, 0], labels):
        t = shares_by_scheme[lab].set_index("state").reindex(states)
        t[list(ACTION_LABELS)] = t[list(ACTION_LABELS)].fillna(0.0)
        t["unseen"] = t["unseen"].fillna(1.0)
        bottom = np.zeros(len(states))
        for name in (*ACTION_LABELS, "unseen"):
            vals = t[name].to_numpy()
            if name == "option" and not np.any(vals):
                continue
            ax.bar(x, vals, bottom=bottom, color=ACTION_COLOURS[name], width=0.85, label=name)
            bottom += vals
        # mark the rule's action: the option is drawn where a learned option would be
        ax.scatter(x, np.full(len(states), 1.04), c=[ACTION_COLOURS[ACTION_LABELS[a]] for a in rule], marker="v", s=18,
                   edgecolors="k", linewidths=0.5, label="rule-based action", clip_on=False)
        ax.set_ylim(0, 1.09)
        ax.set_ylabel("share of runs")
        ax.set_title(lab, fontsize=10)
    axes[-1, 0].set_xticks(x, names, rotation=90, fontsize=7)
    axes[-1, 0].set_xlabel("state l,c,r;f;g;h")
    handles, labs = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labs, loc="upper center", ncol=len(labs), fontsize=8, bbox_to_anchor=(0.5, 1.02))
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    return fig


def penalty_curves(frame: pd.DataFrame, block: dict, metric: str = "steps"):
    """Learning curves of ``metric`` per task, one line per penalty variant, with a 95% band.

    Each run's mean over blocks of episodes (``block``: task -> episodes per block, 60 one
    goal, 100 two goals), then the mean over runs (the grouped run means) and its interval,
    so the band shows run-to-run variation.
    """
    from visrl.core.stats import mean_ci

    tasks = list(dict.fromkeys(frame["task"]))
    fig, axes = plt.subplots(1, len(tasks), figsize=(4.5 * len(tasks), 3.4), squeeze=False)
    for ax, t in zip(axes[0], tasks):
        sub = frame[frame["task"] == t].copy()
        sub["block"] = sub["episode"] // block[t]
        per_run = sub.groupby(["reward", "run", "block"])[metric].mean().reset_index()
        for rew, g in per_run.groupby("reward"):
            stats = np.array([mean_ci(gb[metric].to_numpy()) for _, gb in g.groupby("block")])
            blocks = np.array(sorted(g["block"].unique()))
            xs = blocks * block[t]
            ax.plot(xs, stats[:, 0], marker="o", ms=3, label=f"{rew} penalty")
            ax.fill_between(xs, stats[:, 1], stats[:, 2], alpha=0.25)
        ax.set_yscale("log")
        ax.set_xlabel(f"episode (block of {block[t]})")
        ax.set_ylabel(f"{metric} per episode (grouped run means)")
        ax.set_title(t)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def sensitivity_plot(tables: dict, ylabel: str, thesis_values: dict | None = None):
    """Mean and interval of a metric against each parameter, one panel per parameter.

    ``tables``: parameter name -> :func:`sensitivity_table` result. ``thesis_values`` marks the
    default (e.g. {"gamma": 0.9, "alpha": 0.3}) with a dotted line.
    """
    fig, axes = plt.subplots(1, len(tables), figsize=(4.2 * len(tables), 3.3), squeeze=False)
    for ax, (param, t) in zip(axes[0], tables.items()):
        ax.errorbar(t[param], t["mean"], yerr=[t["mean"] - t["lo"], t["hi"] - t["mean"]], marker="o", capsize=3)
        if thesis_values and param in thesis_values:
            ax.axvline(thesis_values[param], ls=":", color="0.4", label=f"SPEC {param} = {thesis_values[param]}")
            ax.legend(fontsize=8)
        ax.set_xlabel(param)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig
