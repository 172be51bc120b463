"""Notebook 02 (one and two goals in the room): its parameters, declared once (docs/method.md §8.3),
the rules its verdicts use (declared before the numbers), and the helpers its cells call."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import pandas as pd
from scipy import stats as _st

from visrl.analysis import blocks
from visrl.analysis.claims import AllOf, Difference, Equivalence, MedianDifference, NotTested, Outcome, Ratio, Verdict
from visrl.analysis.tables import side_by_side
from visrl.chapters.rules import about_band, abs_dev, option_bands, option_factors  # noqa: F401  (notebook 02 calls ch.abs_dev)
from visrl.core.params import Bool, Choice, Int, NotebookParams, Seq, mode, plain
from visrl.core.stats import mean_ci
from visrl.plots.animation import select_episode
from visrl.room import autopilot


@dataclass(frozen=True)
class Record:
    """A list with one item per named position, each with its own check (e.g. (task, start, actions))."""

    items: tuple[tuple[str, Callable], ...]

    def __call__(self, name: str, value: Any, params: Any = None) -> list:
        labels = ", ".join(label for label, _ in self.items)
        if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)) or len(value) != len(self.items):
            raise ValueError(f"{name} must be a list ({labels}); got {value!r}")
        return [
            check(f"{name}[{i}] ({label})", v, params) for i, ((label, check), v) in enumerate(zip(self.items, value))
        ]


CONDITION = Record(
    (
        ("task", Choice(("one_goal", "two_goal"))),
        ("start", Choice(("fixed", "random"))),
        ("actions", Choice(("primitive", "extended"))),
    )
)


@dataclass(frozen=True)
class Chapter02(NotebookParams):
    notebook: ClassVar[str] = "02_one_and_two_goal"

    n_runs: int | None = mode(full=50, quick=3, check=Int(min=1))
    """runs per condition; None: 50 in full mode, 3 in quick mode"""
    episodes_one: int | None = mode(full=300, quick=60, check=Int(min=10))
    """one-goal episodes; None: 300 (docs/method.md §6.2) in full mode, 60 in quick mode"""
    episodes_two: int | None = mode(full=500, quick=100, check=Int(min=10))
    """two-goal episodes; None: 500 (docs/method.md §6.2) in full mode, 100 in quick mode"""
    width: int | None = mode(full=800, quick=400, check=Int(min=3))
    """camera width in px; None: 800 (thesis) in full mode, 400 in quick mode (thresholds scale with W x H)"""
    height: int | None = mode(full=600, quick=300, check=Int(min=2))
    """camera height in px; None: 600 in full mode, 300 in quick mode"""
    needed_episodes: list | None = mode(full=[30, 50, 100, 200, 300], quick=[30, 100, 200], check=Seq(Int(min=10)))
    """episodes-needed study; None: [30, 50, 100, 200, 300] in full mode, [30, 100, 200] in quick mode"""
    needed_runs: int | None = mode(full=50, quick=3, check=Int(min=1))
    """runs per episode count; None: 50 in full mode, 3 in quick mode"""
    needed_condition: list = plain(["one_goal", "fixed", "extended"], check=CONDITION)
    """(task, start, actions) of the episodes-needed study (§6.1.1: "the one goal task (with fixed initialization)")"""
    needed_alternative: list = plain(["one_goal", "random", "extended"], check=CONDITION)
    """the study's old reading (random starts), trained and reported beside it"""
    n_rule_random: int | None = mode(full=1000, quick=100, check=Int(min=0))
    """random starts for the rule-based controller; None: 1000 in full mode, 100 in quick mode"""
    crosscheck_runs: int | None = mode(full=3, quick=2, check=Int(min=2))
    """runs per camera in the cross-check (at least 2, for a standard error); None: 3 in full mode, 2 in quick mode"""
    crosscheck_episodes: int | None = mode(full=80, quick=30, check=Int(min=10))
    """episodes of the cross-check condition; None: 80 in full mode, 30 in quick mode"""
    crosscheck_size: list | None = mode(full=[160, 120], quick=[80, 60], check=Seq(Int(min=8), length=2))
    """(width, height) of both cameras in the cross-check; None: [160, 120] full, [80, 60] quick"""
    agreement_poses: int | None = mode(full=100, quick=15, check=Int(min=1))
    """poses per task of the camera agreement check; None: 100 in full mode, 15 in quick mode"""
    agreement_size: list | None = mode(full=[800, 600], quick=[320, 240], check=Seq(Int(min=8), length=2))
    """(width, height) of the agreement check; None: [800, 600] full, [320, 240] quick"""
    use_cache: bool = plain(True, check=Bool())
    """load/store trained grids under data/results/ (keyed by every parameter and the package version)"""


# ============================================================================ declared before the numbers

#: Table 1, side by side: a cell is reproduced when its whole 95% interval over runs lies within 20% of the thesis value
TABLE1_RULE = "within 20%"
#: Table 1, side by side: per task and measure, the four conditions ranked by the thesis value and by visrl's mean
RANK_RULE = "same rank order across the four conditions"
#: "nearly as well as the rule-based controller": the agent's mean final steps below 1.25 x the controller's
NEARLY_FACTOR = 1.25
#: "about twice as fast" (autopilot vs agent, one goal, time): agent / autopilot seconds in [1.6, 2.5]
TWICE_BAND = about_band(2.0)
#: "better final performance" (extended vs primitive actions): per condition, the final steps per run
#: are skewed (a run that gets lost), so a rank test (Mann-Whitney) with the median difference and its
#: bootstrap interval; a tie (that interval within +-TIE_STEPS) refutes "better" in that condition
TIE_STEPS = 0.5
TIE_WHY = (
    "half a step: steps are whole numbers, and the thesis' Table 1, at 2 decimals, "
    "reads 14.89 vs 14.91 (one goal, fixed) as no difference"
)
#: "very small variance": the upper 95% bound of the SD over runs at most 5% of the mean final steps
SMALL_SPREAD_CV = 0.05
#: "100 episodes train satisfactorily": mean final steps after 100 episodes below 1.25 x those after the longest training
SATISFACTORY_FACTOR = 1.25


def declared() -> pd.DataFrame:
    rows = [
        ("Table 1 side by side", f"'{TABLE1_RULE}' of the thesis value (whole 95% interval over runs)"),
        ("Table 1 side by side", f"'{RANK_RULE}' (per task and measure)"),
        ("'nearly as well' as the rule", f"agent's mean final steps < {NEARLY_FACTOR} x the controller's"),
        ("'worse than' the rule", "agent's mean final steps > the controller's (Welch / one-sample t)"),
        (
            "'about twice as fast' (time)",
            "agent / autopilot seconds: 95% interval in [{:.2g}, {:.2g}]".format(*TWICE_BAND),
        ),
        *[
            (
                f"option factor 'about {k}x' ({t})",
                "primitive / extended steps: 95% interval in [{:.3g}, {:.3g}]".format(*option_bands()[t]),
            )
            for t, k in option_factors().items()
        ],
        (
            "'extended actions better final performance'",
            f"each of the four conditions: Mann-Whitney on final steps per run, median difference [bootstrap]; "
            f"interval within +-{TIE_STEPS:g} step is a tie ({TIE_WHY}): not reproduced",
        ),
        ("'very small variance'", f"upper 95% bound of the SD over runs <= {SMALL_SPREAD_CV:.0%} of the mean"),
        ("controller loops occur", "at least one looped episode (a count; 'only rarely' is not the thesis')"),
        ("'100 episodes satisfactory'", f"mean final steps at 100 episodes < {SATISFACTORY_FACTOR} x at the longest"),
        ("'spread shrinks'", "Brown-Forsythe: absolute deviations from the median larger after the fewest episodes"),
        ("claims with several parts", "every part must hold (intersection-union: the largest part p-value)"),
        ("all p-values", "Holm-corrected over the notebook's claims, alpha 0.05"),
    ]
    return pd.DataFrame(rows, columns=["what", "rule"])


@dataclass
class SmallSpread:
    """Claim: each group's SD over runs is small: the upper 95% (chi-square) bound of the SD at
    most ``max_cv`` x the group's mean. Not reproduced when some group's lower bound exceeds it."""

    groups: Mapping[str, Any]
    max_cv: float = SMALL_SPREAD_CV

    def evaluate(self, alpha: float) -> Outcome:
        texts, verdicts = [], []
        for k, v in self.groups.items():
            x = np.asarray(v, dtype=float)
            x = x[np.isfinite(x)]
            if x.size < 2:
                texts.append(f"{k}: too few runs (n = {x.size})")
                verdicts.append("not shown")
                continue
            sd, m, df = float(x.std(ddof=1)), float(x.mean()), x.size - 1
            lo = sd * math.sqrt(df / _st.chi2.ppf(1 - alpha / 2, df))
            hi = sd * math.sqrt(df / _st.chi2.ppf(alpha / 2, df))
            limit = self.max_cv * abs(m)
            texts.append(
                f"{k}: SD {sd:.3g} [{lo:.3g}, {hi:.3g}] vs {self.max_cv:.0%} of the mean {m:.1f} = {limit:.3g} (n = {x.size})"
            )
            verdicts.append("reproduced" if hi <= limit else "not reproduced" if lo > limit else "not shown")
        # any group refuted -> not reproduced; else any undecided -> not shown; else reproduced
        verdict = min(verdicts, key=("not reproduced", "not shown", "reproduced").index, default="reproduced")
        return Outcome("SD bound (chi-square)", "; ".join(texts), lambda p: verdict, margin=self.max_cv)


CONDITION_KEYS = ["task", "start", "actions"]
MEASURE_LABELS = {"sum_of_steps": "sum of training steps", "steps_to_goal": "steps to goal (final block)"}


def run_measures(frame: pd.DataFrame, block: Mapping[str, int]) -> pd.DataFrame:
    """One row per (task, start, actions, run): ``sum_of_steps``, ``steps_to_goal`` and ``success``
    over the greedy final block (the last fifth), and ``first_steps`` over the first ``block[task]``."""
    tot = frame.groupby(CONDITION_KEYS + ["run"], sort=False)["steps"].sum().rename("sum_of_steps").reset_index()
    fin = blocks.final_means(frame, ["steps", "success"], by=CONDITION_KEYS).rename(columns={"steps": "steps_to_goal"})
    first = pd.concat(
        [
            blocks.block_means(frame[frame["task"] == t], "steps", block[t], CONDITION_KEYS).query("block == 0")
            for t in dict.fromkeys(frame["task"])
        ]
    )
    first = first[CONDITION_KEYS + ["run", "steps"]].rename(columns={"steps": "first_steps"})
    return tot.merge(fin, on=CONDITION_KEYS + ["run"]).merge(first, on=CONDITION_KEYS + ["run"])


CELLS = [(t, s, a) for t in ("one_goal", "two_goal") for s in ("fixed", "random") for a in ("primitive", "extended")]


def table1(measures: pd.DataFrame) -> tuple[pd.DataFrame, list[dict]]:
    """Thesis Table 1 side by side under both rules: the display frame (<= 100 characters wide) and
    the dicts for ``Findings.compare``."""
    frames, dicts = [], []
    for measure, what in MEASURE_LABELS.items():
        (f, d), (fr, dr) = (
            side_by_side(
                measures,
                "Table 1",
                measure,
                rule,
                table_id=f"Table 1: {measure}{suffix}",
                title=f"Table 1, {what} (rule: {rule})",
            )
            for rule, suffix in ((TABLE1_RULE, ""), (RANK_RULE, ", rank order"))
        )
        f = f.rename(columns={"verdict": "within 20%"}).assign(rank=fr["verdict"].to_numpy())
        f.insert(1, "measure", "sum" if measure == "sum_of_steps" else "to goal")
        f["task"] = f["task"].str.replace("_goal", "")
        frames.append(f)
        dicts += [d, dr]
    out = pd.concat(frames, ignore_index=True)
    out["condition"] = out["condition"].str.replace("primitive", "prim").str.replace("extended", "ext")
    out["ratio"] = out["ratio"].map(lambda r: f"{r:.2f}" if np.isfinite(r) else "nan")
    short = {"reproduced": "yes", "not reproduced": "no", "not shown": "?", "not tested": "-"}
    for c in ("within 20%", "rank"):
        out[c] = out[c].map(lambda v: short.get(v, v))
    return out, dicts


def extended_better_test(final: Mapping[str, tuple], seed=0) -> AllOf:
    """``extended_better_final``: ``final`` maps "task/start" to (extended, primitive) final steps per run."""
    return AllOf(
        {
            k: MedianDifference(
                ext, prim, "less", labels=("extended", "primitive"), seed=seed, tie_margin=TIE_STEPS, why=TIE_WHY
            )
            for k, (ext, prim) in final.items()
        }
    )


def option_factor_test(cost: Mapping[str, tuple], seed=0) -> AllOf:
    """The option factors (judged only in notebook 02): ``cost`` maps "task/start" to (primitive,
    extended) training steps per run."""
    return AllOf(
        {
            k: Ratio(prim, ext, option_bands()[k.split("/")[0]], labels=("primitive", "extended"), seed=seed)
            for k, (prim, ext) in cost.items()
        }
    )


def values(measures: pd.DataFrame, column: str, **keys) -> np.ndarray:
    sel = np.ones(len(measures), dtype=bool)
    for k, v in keys.items():
        sel &= (measures[k] == v).to_numpy()
    return measures.loc[sel, column].to_numpy(dtype=float)


def rule_reference(rule: pd.DataFrame, task: str, start: str) -> float:
    """The rule-based controller's mean steps (looped episodes excluded) for (task, start); NaN if not flown."""
    r = rule[(rule["task"] == task) & (rule["start"] == start)]
    return float(r["mean_steps_excl_loops"].iloc[0]) if len(r) else float("nan")


def label(task: str, start: str, actions: str) -> str:
    return f"{task.replace('_goal', ' goal')}/{start}/{actions}"


def vs_rule(measures: pd.DataFrame, rule: pd.DataFrame, cells, direction: str, factor: float = 1.0) -> AllOf:
    """Parts "agent's mean final steps ``direction`` ``factor`` x the rule-based controller's" per cell."""
    parts = {}
    for t, s, a in cells:
        ref = rule_reference(rule, t, s)
        name = label(t, s, a)
        if not np.isfinite(ref):
            parts[name] = NotTested(f"the rule-based controller was not flown from {s} starts (n_rule_random = 0)")
            continue
        ref_label = "rule-based" if factor == 1.0 else f"{factor} x rule-based"
        agent = values(measures, "steps_to_goal", task=t, start=s, actions=a)
        parts[name] = Difference(agent, factor * ref, direction, labels=("agent", ref_label))
    return AllOf(parts)


#: what a discrete step costs (docs/method.md §3.6, §7.3): the default, and the reading before issue 20
STEP_READINGS = {
    "at least 1 s per step": autopilot.StepDurations(),
    "motion only": autopilot.StepDurations.motion_only(),
}


def time_to_goal(main, frame: pd.DataFrame, durations: autopilot.StepDurations | None = None) -> pd.DataFrame:
    """Per run of each fixed-start condition: seconds of the last (greedy) episode's actions
    (:func:`visrl.room.autopilot.episode_times` with ``durations``) and whether it reached the goal."""
    times = autopilot.episode_times(main.trajectories, durations).rename(columns={"time_s": "seconds"})
    rows = []
    for ci, c in enumerate(main.conditions):
        if c.start == "fixed":
            last = [(f[(f["condition"] == ci) & (f["episode"] == c.n_episodes - 1)]) for f in (frame, times)]
            t = last[0][["run", "success"]].merge(last[1][["run", "seconds"]], on="run").sort_values("run")
            rows.append(t.assign(task=c.task, actions=c.actions, success=t["success"].astype(bool)))
    return pd.concat(rows, ignore_index=True)[["task", "actions", "run", "seconds", "success"]]


def time_ratio_readings(main, frame: pd.DataFrame) -> pd.DataFrame:
    """Agent / autopilot seconds on the one-goal task (runs at the goal) under each of
    :data:`STEP_READINGS`: mean and 95% interval over runs, per action set."""
    ap = autopilot.fly_mission("one_goal").time_to_goal
    rows = []
    for reading, durations in STEP_READINGS.items():
        t = time_to_goal(main, frame, durations)
        for actions, g in t[(t["task"] == "one_goal") & t["success"]].groupby("actions", sort=False):
            rows.append((reading, actions, *mean_ci(g["seconds"] / ap), len(g)))
    return pd.DataFrame(rows, columns=["reading", "actions", "ratio", "lo", "hi", "runs_at_goal"])


def time_summary(per_run: pd.DataFrame, rule_eps: pd.DataFrame) -> pd.DataFrame:
    rows = []
    for (task, actions), g in per_run.groupby(["task", "actions"], sort=False):
        ok = g[g["success"]]
        m, lo, hi = mean_ci(ok["seconds"]) if len(ok) else (np.nan,) * 3
        rows.append((f"agent, {actions}", task, m, lo, hi, len(ok)))
    for task in dict.fromkeys(per_run["task"]):
        t = autopilot.fly_mission(task).time_to_goal
        rows.append(("autopilot", task, t, t, t, 1))
        r = rule_eps[(rule_eps["task"] == task) & (rule_eps["start"] == "fixed")]
        if len(r) and not bool(r["looped"].iloc[0]):
            s = float(r["time_s"].iloc[0])
            rows.append(("rule-based", task, s, s, s, int(r["success"].iloc[0])))
    return pd.DataFrame(rows, columns=["who", "task", "seconds", "lo", "hi", "runs_at_goal"])


def needed_summary(per_run: pd.DataFrame, outlier_steps: float) -> pd.DataFrame:
    g = per_run.groupby("n_episodes")["steps"]
    return pd.DataFrame(
        {
            "median": g.median(),
            "mean": g.mean(),
            "sd": g.std(ddof=1),
            "runs": g.count(),
            f"runs > {outlier_steps:g}": (per_run["steps"] > outlier_steps).groupby(per_run["n_episodes"]).sum(),
        }
    )


def crosscheck_test(cc_table: pd.DataFrame, cc_frame: pd.DataFrame):
    """Ray caster vs pybullet: identical runs settle it; otherwise TOST on the paired total steps
    (margin: 20% of the ray caster's mean, the Table 1 rule)."""
    same, n = cc_table.attrs.get("identical_runs", 0), cc_table.attrs.get("runs_compared", 0)
    if n and same == n:
        return Verdict("reproduced", f"all {n} runs are step-for-step identical with the two cameras", test="identity")
    tot = cc_frame.groupby(["camera", "run"])["steps"].sum().unstack(0)
    margin, why = 0.2 * float(tot["raycast"].mean()), "20% of the ray caster's mean, the Table 1 rule"
    return Equivalence(
        tot["pybullet"], tot["raycast"], margin=margin, paired=True, labels=("pybullet", "raycast"), why=why
    )


def greedy_episode(
    main, task: str = "one_goal", start: str = "fixed", actions: str = "extended", run: int = 0
) -> pd.DataFrame:
    ci = next(i for i, c in enumerate(main.conditions) if (c.task, c.start, c.actions) == (task, start, actions))
    return select_episode(main.trajectories, condition=ci, run=run, episode=main.conditions[ci].n_episodes - 1)


# ============================================================================ thesis claims of issue 19
# Final steps per run are skewed (one stuck run decides a mean), so "better" is a rank test with medians.

#: §6.1.1's outlier threshold ("more than 20 steps") and its runs per training duration
OUTLIER_STEPS, THESIS_RUNS = 20.0, 50

# fmt: off
ISSUE19_CLAIMS = (  # (claim, form, data, test)
    ("nearly_as_good_only_fixed_one_goal", "bound", "final-block steps per run vs the rule-based controller",
     f"one goal fixed: below {NEARLY_FACTOR} x the rule; the other six conditions above it (Welch, all parts)"),
    ("extended_better_less_variable_two_goal", "better", "two goals, both starts: per-run final-block mean "
     "steps, and per-run SD of the final-block steps", "Mann-Whitney U each (extended lower), all parts"),
    ("both_action_sets_converge_simple", "tie", "one goal, fixed start: per-run final-block mean steps, "
     "extended vs primitive", f"TOST, margin +-{TIE_STEPS} steps (half a whole step)"),
    ("rule_based_loops_near_walls", "bound", "rule-based controller, random starts: looped episodes",
     "at least one looped episode (a count: 'gets into infinite loops', no share claimed)"),
    ("thirty_episode_outliers", "bound", "30 training episodes: steps of each run's last episode",
     f"at least one run above {OUTLIER_STEPS:g} steps (a count; the thesis' count is withheld)"),
    ("no_outliers_100_plus", "proportion", "100 or more training episodes: steps of each run's last episode",
     f"no run above {OUTLIER_STEPS:g}: reproduced at 0; not reproduced when Fisher's exact test puts the "
     f"share above the thesis' 0 of {THESIS_RUNS} per duration; else not shown"),
)
# fmt: on


def last_episode_steps(needed_frame: pd.DataFrame) -> pd.DataFrame:
    """The steps of each run's last episode per number of training episodes (the thesis' §6.1.1 measure)."""
    f = needed_frame.sort_values(["n_episodes", "run", "episode"])
    return f.groupby(["n_episodes", "run"], sort=True).tail(1)[["n_episodes", "run", "steps"]].reset_index(drop=True)


def final_block_sd(frame: pd.DataFrame, by=("task", "start", "actions")) -> pd.DataFrame:
    by = list(by)
    return blocks.final_block(frame, by=by).groupby(by + ["run"], sort=False)["steps"].std(ddof=1).reset_index()


def at_least_one(k: int, n: int, what: str) -> Verdict:
    return Verdict("reproduced" if k >= 1 else "not reproduced", f"{k} of {n} {what}", test="count >= 1")


@dataclass
class NoneAbove:
    """Claim: no run's value is above ``threshold`` (the rule: ISSUE19_CLAIMS' no_outliers_100_plus)."""

    groups: Mapping[str, Any]
    threshold: float = OUTLIER_STEPS
    thesis_runs: int = THESIS_RUNS

    def evaluate(self, alpha: float) -> Outcome:
        vals = {k: np.asarray(v, dtype=float) for k, v in self.groups.items()}
        k = sum(int((v > self.threshold).sum()) for v in vals.values())
        n = sum(v.size for v in vals.values())
        ref = self.thesis_runs * len(vals)
        p = float(_st.fisher_exact([[k, n - k], [0, ref]]).pvalue) if n else None
        parts = ", ".join(f"{g}: {int((v > self.threshold).sum())} of {v.size}" for g, v in vals.items())
        text = f"runs above {self.threshold:g} steps: {parts}; thesis 0 of {ref}; Fisher's exact p {p:.2g}"

        def decide(p_adj):
            if n and k == 0:
                return "reproduced"
            return "not reproduced" if p_adj is not None and p_adj < alpha else "not shown"

        return Outcome("Fisher's exact test vs the thesis' 0", text, decide, p_value=p)
