"""Notebook 04 (the corridor): its parameters, declared once (docs/method.md §8.5), the rules
its verdicts use (declared before the numbers), and the helpers its cells call."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pandas as pd

from visrl.analysis import blocks
from visrl.analysis.claims import MedianDifference, Verdict
from visrl.core.params import Int, NotebookParams, derived, mode
from visrl.core.stats import bootstrap_ci, mean_ci, power_two_sample
from visrl.plots.animation import select_episode
from visrl.room.autopilot import agent_time
from visrl.room.controllers import CONTROLLER_TASKS, WALL_TURNS, RolloutParams, rule_based_episodes, summarize
from visrl.room.corridor import rule_based_corridor
from visrl.room.rules import CORRIDOR_BLUE
from visrl.scene.tasks import wall_sides


@dataclass(frozen=True)
class Chapter04(NotebookParams):
    notebook: ClassVar[str] = "04_corridor"

    n_runs: int | None = mode(full=50, quick=4, check=Int(min=1))
    """independent runs; None: 50 in full mode, 4 in quick mode"""
    n_episodes: int | None = mode(full=500, quick=200, check=Int(min=10))
    """episodes per run; None: 500 full, 200 quick (epsilon raised every tenth)"""
    path_runs: int | None = derived(lambda p: min(3, p.n_runs), check=Int(min=1, max=lambda p: p.n_runs))
    """runs whose paths are recorded for the trajectory plots (at most n_runs); None: 3, or n_runs if fewer"""
    n_random: int | None = mode(full=1000, quick=100, check=Int(min=0))
    """random starts for the rule-based controller; None: 1000 full, 100 quick"""
    reading_runs: int | None = derived(lambda p: min(20, p.n_runs), check=Int(min=1, max=lambda p: p.n_runs))
    """runs trained under the original code's beacon reading (the first of n_runs, paired); None: 20, or n_runs if fewer"""


# ============================================================================ declared before the numbers

#: "with training the agent learns the corridor task": per run, log(first block's mean steps) minus
#: log(final greedy block's) larger than 0 (paired t over runs, two-sided, Holm within the notebook);
#: on the log scale a run stuck at the 5000-step limit counts as one bad run, not as the whole mean
LEARNS_RULE = "per-run log(first-block steps) - log(final-block steps) > 0 (paired t over runs)"
#: "fewer steps than the rule-based controller": step counts are skewed (a run stuck at the step limit),
#: so a rank test: Wilcoxon signed-rank of the per-run final steps against the rule's (deterministic)
#: steps, with the median difference and its bootstrap interval over runs printed
BEATS_RULE = "per-run final steps vs the rule-based steps: Wilcoxon signed-rank, median difference [bootstrap]"
#: Pilots for the power of the "learns" test (10 runs, seed 100, this package; not the notebook's seeds):
#: n_episodes -> (mean, SD) over runs of log(first-block steps) - log(final-block steps), under the
#: default beacon reading (corridor_blue="no_bonus", issue 20; re-measured when the default changed).
PILOTS = {200: (1.112, 0.0574), 500: (0.855, 0.0528)}
#: the power is computed at alpha / 3: the Holm worst case over the notebook's three claims with a p-value
POWER_ALPHA = 0.05 / 3


def learns_power(n_episodes: int, n_runs: int) -> float | None:
    """Normal-approximation power of the "learns" test at ``n_runs`` runs from the pilot of the same
    ``n_episodes`` (None when no pilot was run at that length: the claim is then not asserted)."""
    if n_episodes not in PILOTS:
        return None
    effect, sd = PILOTS[n_episodes]
    return power_two_sample(effect, sd, n_runs, POWER_ALPHA, paired=True)


def beats_rule_test(agent_steps, rule_steps: float, rule_reaches_goal: bool = True, seed=0):
    if not rule_reaches_goal:
        return Verdict("reproduced", "the rule-based controller never reaches the goal", test="judgement")
    return MedianDifference(agent_steps, float(rule_steps), "less", labels=("agent", "rule-based"), seed=seed)


def reading_comparison(runs: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """Per reading of the corridor's beacon (docs/method.md §6.5), from :func:`first_and_final` of
    each; last row, the first reading minus the second (run i has the same seeds under both: paired)."""
    rows = []
    for name, r in runs.items():
        steps = "{:.1f} [{:.1f}, {:.1f}]".format(*mean_ci(r["steps"]))
        effect = "{:.2f} [{:.2f}, {:.2f}]".format(*mean_ci(np.log(r["first_steps"]) - np.log(r["steps"])))
        rows.append((name, len(r), steps, f"{r['steps'].median():.1f}", round(float(r["success"].mean()), 3), effect))
    (a, ra), (b, rb) = runs.items()
    d = (ra.set_index("run")["steps"] - rb.set_index("run")["steps"]).dropna()
    diff = "{:+.1f} [{:+.1f}, {:+.1f}]".format(*mean_ci(d))
    rows.append((f"{a} minus {b} (paired)", len(d), diff, f"{d.median():+.1f}", np.nan, ""))
    columns = ["reading", "runs", "final steps [95% CI]", "median", "success", "log first / final [95% CI]"]
    return pd.DataFrame(rows, columns=columns)


def rule_readings(corridor_starts: dict, n_random: int, seed: int) -> pd.DataFrame:
    """The rule-based controller under both readings of "Turn away from goal" (docs/method.md §7.1)
    on the tasks (the two-goal one also in the wall-side layout, §3.3) and in the corridor, there also
    under both readings of its beacon (``corridor_starts``: start -> (x, y, h))."""
    rows = []
    for wall_turn in WALL_TURNS:
        for label, task in {**{t: t for t in CONTROLLER_TASKS}, "two_goal, wall sides": wall_sides()}.items():
            ep = rule_based_episodes(task, n_random, seed, params=RolloutParams(wall_turn=wall_turn))
            rows.append(summarize(ep).assign(task=label, wall_turn=wall_turn, corridor_blue="-"))
        for blue in CORRIDOR_BLUE:
            for start, xyh in corridor_starts.items():
                ep = rule_based_corridor(*xyh, wall_turn=wall_turn, corridor_blue=blue)
                ep = ep.assign(
                    task="corridor", start=start, time_s=agent_time(n_forward=ep["n_forward"], n_turn=ep["n_turn"])
                )
                rows.append(summarize(ep).assign(wall_turn=wall_turn, corridor_blue=blue))
    columns = ["task", "start", "wall_turn", "corridor_blue", "n_episodes", "n_looped", "success_rate"]
    out = pd.concat(rows, ignore_index=True)
    return out[columns + ["mean_steps_excl_loops"]].sort_values(["task", "start"], kind="stable")


def declared() -> pd.DataFrame:
    pilots = "; ".join(f"{n} episodes: log effect {e:.3g}, SD {sd:.3g}" for n, (e, sd) in PILOTS.items())
    rows = [
        ("no published numbers", "the thesis (§6.1.6) describes the corridor qualitatively only"),
        ("'the agent learns the corridor'", LEARNS_RULE),
        ("'fewer steps than the rule-based controller' (a project check)", BEATS_RULE),
        ("'every greedy episode reaches the goal'", "every run's final-block success rate is 1"),
        (
            "all p-values",
            "Holm-corrected over the notebook's claims, alpha 0.05; an assert only where the declared power is "
            f">= 0.8 (normal approximation from pilots of 10 runs, at alpha 0.05 / 3: {pilots})",
        ),
    ]
    return pd.DataFrame(rows, columns=["what", "rule"])


def learning_curve(frame: pd.DataFrame, block: int, seed_seq: np.random.SeedSequence | None = None) -> pd.DataFrame:
    """Per block: mean steps over runs with a 95% percentile-bootstrap interval (it stays within the
    runs' positive values, so a log axis shows it whole; a t interval of one stuck run's block dips
    below zero), the median run and its quartiles, and the success rate; ``episode``: the block's middle."""
    per_run = blocks.block_means(frame, ["steps", "success"], block)
    groups = list(per_run.groupby(["block", "episode"], sort=True))
    seeds = (seed_seq if seed_seq is not None else np.random.SeedSequence(0)).spawn(len(groups))
    rows = []
    for ((b, ep), g), ss in zip(groups, seeds):
        m, lo, hi = bootstrap_ci(g["steps"], seed_seq=ss, method="percentile")
        sm, slo, shi = mean_ci(g["success"])
        q1, med, q3 = np.percentile(g["steps"], [25, 50, 75])
        lo, hi = (v if np.isfinite(v) else m for v in (lo, hi))
        slo, shi = (max(slo, 0.0), min(shi, 1.0)) if np.isfinite(slo) else (sm, sm)
        rows.append((b, ep - block / 2, m, lo, hi, med, q1, q3, sm, slo, shi, len(g)))
    columns = ["block", "episode", "steps", "lo", "hi", "median", "q1", "q3", "success", "s_lo", "s_hi", "runs"]
    return pd.DataFrame(rows, columns=columns)


def first_and_final(frame: pd.DataFrame, block: int) -> pd.DataFrame:
    bm = blocks.block_means(frame, "steps", block)
    first = bm[bm["block"] == 0].set_index("run")["steps"].rename("first_steps")
    fin = blocks.final_means(frame, ["steps", "success"], block=block).set_index("run")
    return pd.concat([first, fin], axis=1).reset_index()


def late_episode(trajectories: pd.DataFrame, frame: pd.DataFrame, episode: int) -> pd.DataFrame:
    """The recorded ``episode`` of the first recorded run that reached the goal in it (else of the
    first recorded run), for the animation."""
    runs = sorted(trajectories.loc[trajectories["episode"] == episode, "run"].unique())
    ok = frame[(frame["episode"] == episode) & frame["success"].astype(bool)]["run"]
    run = next((r for r in runs if r in set(ok)), runs[0])
    return select_episode(
        trajectories, condition=None if trajectories["condition"].nunique() == 1 else 0, run=run, episode=episode
    )


def comparison_table(final: pd.DataFrame, rb_fixed: pd.DataFrame, rb_random: pd.DataFrame | None) -> pd.DataFrame:
    m, lo, hi = mean_ci(final["steps"])
    q1, med, q3 = np.percentile(final["steps"], [25, 50, 75])
    stuck = int((final["success"] < 1.0).sum())
    mean = f"{m:.1f}" + (f" [{lo:.1f}, {hi:.1f}]" if np.isfinite(lo) else "")
    agent_success, iqr = round(float(final["success"].mean()), 3), f"{med:.1f} ({q1:.1f}-{q3:.1f})"
    rule = rb_fixed.iloc[0]
    rows = [
        ("agent (final)", "fixed", iqr, mean, agent_success, f"{stuck} of {len(final)} runs"),
        ("rule-based", "fixed", "", f"{int(rule['steps'])}", float(rule["success"]), str(int(rule["looped"]))),
    ]
    if rb_random is not None and len(rb_random):
        ok = ~rb_random["looped"].to_numpy(bool)
        steps = f"{rb_random['steps'][ok].mean():.1f} (excl. loops)"
        success = round(float(rb_random["success"].mean()), 3)
        rows.append(("rule-based", f"{len(rb_random)} random", "", steps, success, str(int((~ok).sum()))))
    columns = ["controller", "start", "median (IQR)", "mean [95% CI]", "success", "looped/stuck"]
    return pd.DataFrame(rows, columns=columns)
