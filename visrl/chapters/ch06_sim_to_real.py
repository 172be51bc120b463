"""Notebook 06 (sim to real): its parameters, declared once (docs/method.md §8.7)."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pandas as pd

from visrl.analysis import blocks
from visrl.analysis.blocks import final_block_size, summarize_runs
from visrl.analysis.claims import Difference, NotTested, Outcome
from visrl.chapters.rules import abs_dev, paired  # noqa: F401  (notebook 06 calls ch.paired)
from visrl.core.params import Int, NotebookParams, OptionalPath, derived, mode
from visrl.core.stats import mean_ci, runs_needed_for_effect, t_half_width, t_p_two_sided, tost_p
from visrl.flight import calibration, emulator, flightlog, flights
from visrl.flight.flightlog import real_log_dir
from visrl.flight.params import EmulatorParams
from visrl.learning.schedule import epsilon_schedule


def _existing(name: str, value: Any) -> Path:
    if not isinstance(value, (str, os.PathLike)) or not Path(value).is_file():
        raise ValueError(f"{name} must name existing flight logs; got {value!r}")
    return Path(value)


@dataclass(frozen=True)
class LogFiles:
    """A non-empty list of existing flight logs, returned as Paths."""

    def __call__(self, name: str, value: Any, params: Any = None) -> list[Path]:
        if not isinstance(value, (list, tuple)):
            raise ValueError(f"{name} must be a list of flight-log paths; got {value!r}")
        if not value:
            where = f" in log_dir={str(params.log_dir)!r}" if params is not None else ""
            raise ValueError(
                f"{name} must name at least one flight log; none found{where} "
                "(run `python -m visrl.flight.flights` to generate them)"
            )
        return [_existing(f"{name}[{i}]", v) for i, v in enumerate(value)]


@dataclass(frozen=True)
class CheckpointLogs:
    """A dict checkpoint episode (int) -> existing flight log, returned with int keys and Path values."""

    def __call__(self, name: str, value: Any, params: Any = None) -> dict[int, Path]:
        if not isinstance(value, dict):
            raise ValueError(f"{name} must be a dict checkpoint -> flight-log path; got {value!r}")
        return {
            Int(min=0)(f"{name} key", int(k) if isinstance(k, str) and k.isdigit() else k): _existing(
                f"{name}[{k!r}]", v
            )
            for k, v in value.items()
        }


@dataclass(frozen=True)
class Chapter06(NotebookParams):
    notebook: ClassVar[str] = "06_sim_to_real"

    log_dir: str | None = derived(lambda p: flights.default_dir(), check=OptionalPath())
    """folder with the flight logs; None: data/flights of the project (written by `python -m visrl.flight.flights`)"""
    train_logs: list | None = derived(lambda p: sorted(Path(p.log_dir).glob("train_run*.tlog")), check=LogFiles())
    """list of tlog paths for (a); None: train_run*.tlog in log_dir (any real drone's logs work too)"""
    validation_logs: dict | None = derived(
        lambda p: {int(f.stem[-3:]): f for f in sorted(Path(p.log_dir).glob("val_ep*.tlog"))}, check=CheckpointLogs()
    )
    """dict checkpoint -> tlog path for (b); None: val_ep*.tlog in log_dir"""
    n_runs: int | None = mode(full=50, quick=5, check=Int(min=2))
    """seeded runs per condition (the simulation, each emulated variant: same seeds); None: 50 full, 5 quick"""
    transfer_runs: int | None = mode(full=50, quick=3, check=Int(min=1))
    """simulated trainings whose Q-tables are flown in (b); None: 50 in full mode, 3 in quick mode"""
    n_camera_runs: int | None = mode(full=5, quick=1, check=Int(min=0))
    """runs with the (slow) pybullet camera model in (c); None: 5 in full mode (as the thesis' flights), 1 in quick mode"""
    camera_episodes: int | None = mode(full=100, quick=20, check=Int(min=10))
    """episodes of those runs; None: 100 in full mode, 20 in quick mode"""
    real_log_dir: str | None = derived(lambda p: real_log_dir(), check=OptionalPath())
    """folder with the third-party real logs; None: ../shared/data/flightlogs next to the project"""


# ============================================================================ declared before the numbers

#: episodes per block of the learning curves (docs/method.md §8.1, flights)
BLOCK = 10
#: an offset (steps per episode) smaller than this counts as no offset: about 7% of the 14-step
#: greedy episode from the fixed start (the simulated agent's final performance)
OFFSET_MARGIN_STEPS = 1.0
#: "near-constant": the later checkpoints' mean offsets lie within a range of 2 x the margin
CONSTANT_RANGE_STEPS = 2 * OFFSET_MARGIN_STEPS
#: a transferred Q-table "flies to the goal" when at least this share of its flights succeed
TRANSFER_SUCCESS = 0.9
#: permutations of the variance (Brown-Forsythe) test
N_PERMUTATIONS = 9999

DECLARED = (
    (
        "real_learns_100_episodes",
        "emulated runs: per-run mean steps of the first block of 10 episodes vs the fully greedy final block "
        "(last fifth, docs/method.md §8.1), paired t over runs; reproduced if the final block is lower (Holm p < 0.05)",
    ),
    (
        "real_greater_variance",
        "per-run final-block means, emulated vs simulated: Brown-Forsythe test (absolute deviations from each "
        "group's median, permutation test over runs); reproduced if the emulated spread is larger; the variance "
        "ratio with a bootstrap interval is reported beside it",
    ),
    (
        "offset claims (real_bad_with_early_q, near_constant_offset_late)",
        "per-run offset in steps per episode: the mean of a Q-table's 10 emulated flights with the training's "
        "epsilon at the checkpoint minus the mean of the training's 10 episodes before it (thesis ch. 2 §V.B; the "
        "greedy flights and the same-seed simulated replay, the earlier reading, are reported beside it); "
        f"not reproduced if TOST (alpha 0.05) "
        f"shows |offset| < {OFFSET_MARGIN_STEPS:g} step (the declared margin: a smaller offset counts as none, "
        f"significant or not) or if it is < 0 at Holm p < 0.05; reproduced if > 0 at Holm p < 0.05; near-constant: later checkpoints' means within a range of {CONSTANT_RANGE_STEPS:g} steps",
    ),
    (
        "delay_causes_offset",
        "per-run final-block offset, emulated flight - no delay (paired by run): reproduced if > 0 at Holm p < "
        "0.05, not reproduced if < 0; no equivalence margin (the claim is that the delay is one cause, of any size)",
    ),
    (
        "wait_fix_proposed",
        "not tested when the emulated wait fix repeats the no-delay runs (true by construction), with the difference",
    ),
    (
        "real_greater_variance (when the simulated spread is 0)",
        "not tested: with no spread in the simulation a greater emulated variance is true by construction",
    ),
    (
        "project claims",
        "training steps (total per run), paired t over runs (same seeds); transfer success share >= "
        f"{TRANSFER_SUCCESS:g} at every checkpoint; ideal emulator == simulation episode by episode",
    ),
    ("Holm", "over every claim of the notebook that has a p-value"),
)


def declared_rules() -> pd.DataFrame:
    return pd.DataFrame(list(DECLARED), columns=["rule", "what decides it"])


def ideal_equals_simulation(seed: int, n_runs: int = 3, n_episodes: int = 20) -> bool:
    """With every part off, the emulator's episodes equal the simulation's (same seeds)."""
    ideal = emulator.fly(n_runs, seed, n_episodes=n_episodes, epsilon_every=2, params=EmulatorParams.ideal())
    sim = flights.simulated_training(n_runs, seed, n_episodes=n_episodes)
    a, b = (f.sort_values(["run", "episode"]).steps.to_numpy() for f in (ideal.frame, sim))
    return bool(np.array_equal(a, b))


def log_runs_table(logged: pd.DataFrame) -> pd.DataFrame:
    return (
        logged.groupby("run")
        .agg(
            episodes=("episode", "size"),
            steps=("steps", "sum"),
            success=("success", "mean"),
            flight_h=("flight_s", lambda s: s.sum() / 3600),
        )
        .round(2)
    )


def validation_logs_frame(validation_logs: dict) -> pd.DataFrame:
    if not validation_logs:
        return pd.DataFrame(columns=["checkpoint", "steps"])
    return pd.concat(
        [flights.episodes_from_logs([p]).assign(checkpoint=c) for c, p in validation_logs.items()], ignore_index=True
    )


def calibration_report(real_log_dir):
    """The calibration on the third-party real logs read from ``real_log_dir`` (never copied), or None if absent."""
    paths = [Path(real_log_dir) / n for n in flightlog.REAL_LOG_NAMES if (Path(real_log_dir) / n).is_file()]
    return calibration.calibrate(paths) if paths else None


def derived_vs_defaults(report) -> pd.DataFrame:
    p, d = report.params, EmulatorParams()
    rows = [
        ("heading.sigma_rad", p.yaw_settled_error_rad, d.heading.sigma_rad),
        ("position.sigma_m", float(np.hypot(p.hold_jitter_m, p.hold_drift_m_s * 1.0)), d.position.sigma_m),
        ("yaw_drift.drift_m", p.hold_drift_m_s * 0.75, d.yaw_drift.drift_m),
        ("yaw_drift.sigma_m", p.hold_jitter_m, d.yaw_drift.sigma_m),
        ("start_pose.sigma_m", p.hold_jitter_m, d.start_pose.sigma_m),
        ("start_pose.sigma_rad", p.yaw_settled_error_rad, d.start_pose.sigma_rad),
        ("timing.yaw_rate_rad_s", p.yaw_rate_limit_rad_s, d.timing.yaw_rate_rad_s),
    ]
    out = pd.DataFrame(rows, columns=["emulator parameter", "from the logs", "default"])
    out["default - derived"] = out["default"] - out["from the logs"]
    return out.round(4)


def final_block_episodes(frame: pd.DataFrame) -> int:
    return final_block_size(int(frame["episode"].max()) + 1)


def first_and_final(frame: pd.DataFrame) -> pd.DataFrame:
    first = blocks.block_means(frame, "steps", BLOCK)
    first = first[first.block == 0].set_index("run")["steps"].rename("first")
    final = blocks.final_means(frame, "steps").set_index("run")["steps"].rename("final")
    return pd.concat([first, final], axis=1).reset_index()


def first_final_table(curves: dict) -> pd.DataFrame:
    rows = {}
    for name, f in curves.items():
        ff = first_and_final(f)
        rows[name] = {
            col: "{:.1f} [{:.1f}, {:.1f}]".format(*mean_ci(ff[col])) if len(ff) > 1 else f"{ff[col].mean():.1f}"
            for col in ("first", "final")
        } | {"runs": len(ff)}
    return pd.DataFrame(rows).T.rename(columns={"first": f"first {BLOCK} episodes", "final": "final block"})


def wait_fix_test(fixed, no_delay) -> NotTested:
    """``wait_fix_proposed``: true by construction (the reason says why), with the measured difference."""
    d = np.asarray(fixed, float) - np.asarray(no_delay, float)
    return NotTested(
        "true by construction: the emulated wait fix takes the frame captured after the action ended, the "
        f"no-delay emulator's frame, so it repeats the no-delay runs (final-block difference {d.mean():+.2f} "
        f"steps, range [{d.min():+.2f}, {d.max():+.2f}] over {d.size} runs); the thesis proposes the fix without "
        "trying it, and only a flight with the fix could test it"
    )


def variance_test(emulated, simulated, seed, n_permutations: int = N_PERMUTATIONS):
    """``real_greater_variance`` on per-run final-block means: a Brown-Forsythe permutation test, or
    "not tested" when the simulated means have no spread (then it is true by construction)."""
    emulated, simulated = np.asarray(emulated, float), np.asarray(simulated, float)
    if simulated.size >= 2 and np.ptp(simulated) == 0:
        return NotTested(
            f"true by construction: all {simulated.size} simulated runs end with the same final-block mean "
            f"({simulated[0]:.2f} steps: the noise-free simulator and the greedy policy are deterministic), so no "
            "spread in the simulation, and any noise the emulator adds makes its variance greater (emulated SD "
            f"{emulated.std(ddof=1):.3g} steps over {emulated.size} runs)"
        )
    r, lo, hi = variance_ratio(emulated, simulated, seed)
    labels = (f"emulated |dev| (variance ratio {r:.3g} [{lo:.3g}, {hi:.3g}])", "simulated |dev|")
    permutation = dict(test="permutation", n_permutations=n_permutations, seed=seed)
    return Difference(abs_dev(emulated), abs_dev(simulated), "greater", labels=labels, **permutation)


def variance_ratio(a, b, seed, n_boot: int = 4999) -> tuple[float, float, float]:
    """var(a) / var(b) with a percentile bootstrap interval over runs (inf where var(b) is 0)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.size < 2 or b.size < 2:
        return float("nan"), float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = a.var(ddof=1) / b.var(ddof=1)
        ia, ib = rng.integers(0, a.size, (n_boot, a.size)), rng.integers(0, b.size, (n_boot, b.size))
        boot = a[ia].var(axis=1, ddof=1) / b[ib].var(axis=1, ddof=1)
        boot = np.where(np.isnan(boot), np.inf, boot)  # 0 / 0: both resamples without spread
        lo, hi = np.percentile(boot, [2.5, 97.5], method="nearest")
    return float(r), float(lo), float(hi)


#: the offsets of the transfer study: (column, what the emulated flights' mean is compared with)
OFFSETS = (("offset", "training"), ("offset_replay", "simulated"))


def transfer_offsets(tr: pd.DataFrame) -> pd.DataFrame:
    """Per (policy, checkpoint, run): mean steps of its emulated and simulated flights and of the
    training region, and the :data:`OFFSETS` (emulated minus training is the thesis' comparison)."""
    m = tr.groupby(["policy", "checkpoint", "run", "where"]).steps.mean().unstack("where")
    return m.assign(**{col: m["emulated"] - m[against] for col, against in OFFSETS}).reset_index()


def offsets_by_checkpoint(off: pd.DataFrame) -> pd.DataFrame:
    """Per (policy, checkpoint): the mean steps, and each offset with its 95% t interval over the
    Q-tables (columns ``<offset>``, ``<offset>_lo``, ``<offset>_hi``) and as text."""
    keys = ["policy", "checkpoint"]
    out = off.groupby(keys, sort=False)[["emulated", "training", "simulated"]].mean()
    for col, against in OFFSETS:
        s = summarize_runs(off, col, keys).set_index(keys)
        out[[col, f"{col}_lo", f"{col}_hi"]] = s[["mean", "lo", "hi"]]
        out[f"emulated - {against} [95% CI]"] = [
            f"{m:+.2f} [{lo:+.2f}, {hi:+.2f}]" if np.isfinite(lo) else f"{m:+.2f}"
            for m, lo, hi in zip(s["mean"], s["lo"], s["hi"])
        ]
    out["n_runs"] = s["n_runs"]
    return out.reset_index()


def per_run_finals(study: pd.DataFrame) -> pd.DataFrame:
    g = study.groupby(["variant", "run"], sort=False)
    tot = g.steps.sum().rename("total")
    hours = (g.flight_s.sum() / 3600.0).rename("flight_h")
    fin = blocks.final_means(study, "steps", by=["variant"]).set_index(["variant", "run"])["steps"].rename("final")
    return pd.concat([tot, fin, hours], axis=1).reset_index()


@dataclass
class OffsetClaim:
    """Claim: an offset (one value per run) is positive (the emulated/real agent needs more steps),
    and with ``constant`` (the later checkpoints' means) near-constant; the rule: :data:`DECLARED`."""

    values: Any
    margin: float | None = OFFSET_MARGIN_STEPS
    """None: no "negligible" refutation (a claim that the offset exists at all, e.g. "one cause")"""
    label: str = "offset"
    constant: Any = None
    constant_range: float = CONSTANT_RANGE_STEPS

    def evaluate(self, alpha: float):
        x = np.asarray(self.values, float)
        x = x[np.isfinite(x)]
        if x.size < 2:
            return Outcome(
                "t + TOST", f"too few runs for an interval (n = {x.size})", lambda p: "not shown", margin=self.margin
            )
        d, sd, df = float(x.mean()), float(x.std(ddof=1)), x.size - 1
        se = sd / np.sqrt(x.size)
        h, p = t_half_width(se, df, alpha), t_p_two_sided(d, se, df)
        text = f"{self.label} {d:+.2f} [{d - h:+.2f}, {d + h:+.2f}] steps per episode (n = {x.size} runs)"
        negligible = False
        if self.margin is not None:
            p_tost = tost_p(d, se, df, self.margin)
            negligible = p_tost < alpha
            text += f"; TOST |offset| < {self.margin:g}: p = {p_tost:.2g}"
        constant_ok = True
        if self.constant is not None:
            c = np.asarray(self.constant, float)
            rng = float(np.nanmax(c) - np.nanmin(c)) if c.size else float("nan")
            constant_ok = bool(np.isfinite(rng) and rng <= self.constant_range)
            text += f"; range of the later checkpoints' means {rng:.2f} (near-constant if <= {self.constant_range:g})"

        def decide(p_adj):
            sig = p_adj is not None and p_adj < alpha
            if negligible or (sig and d < 0):  # an offset shown to be below the margin counts as none
                return "not reproduced"
            if sig and d > 0:
                return "reproduced" if constant_ok else "not reproduced"
            return "not shown"

        needed = runs_needed_for_effect(d, sd, alpha, paired=True) if d != 0 and sd > 0 else None
        return Outcome("t + TOST", text, decide, p_value=p, margin=self.margin, runs_needed=needed)


# ============================================================================ thesis claims of issue 19
# Step counts per run are skewed, so "larger" is a Wilcoxon signed-rank test on the runs paired by
# seed (every variant flies the same seeds).

#: "about two hours of flight" is stated to the hour: the values that round to 2 h, as a ratio to 2 h
TWO_HOURS, TWO_HOURS_BAND = 2.0, (0.75, 1.25)

ISSUE19_CLAIMS = (
    (
        "flight_full_greed_worsens",
        "better (worse)",
        "emulated flight: per-run mean steps of the fully greedy episodes vs the block before them",
        "Wilcoxon signed-rank, greedy block higher",
    ),
    (
        "flight_max_steps_exceed_sim",
        "bound",
        "per-run most steps of any training episode, emulated flight vs simulation (same seeds)",
        "Wilcoxon signed-rank, flight higher (overall maxima shown)",
    ),
    (
        "flight_learning_two_hours",
        "tie (about)",
        "emulated flight: flight hours of each run's 100-episode training",
        f"ratio to {TWO_HOURS:g} h: 95% interval within {TWO_HOURS_BAND} (1.5 to 2.5 h: 'about two' to the hour)",
    ),
)


def greed_blocks(frame: pd.DataFrame) -> pd.DataFrame:
    """Per run: mean steps over the fully greedy episodes (epsilon 1 of the flight schedule,
    :func:`visrl.learning.schedule.epsilon_schedule`) and over the :data:`BLOCK` episodes before them."""
    n = int(frame["episode"].max()) + 1
    first_greedy = int(np.argmax(epsilon_schedule(n) >= 1.0))
    greedy = frame[frame.episode >= first_greedy].groupby("run").steps.mean().rename("greedy")
    before = frame[(frame.episode >= first_greedy - BLOCK) & (frame.episode < first_greedy)]
    return pd.concat([before.groupby("run").steps.mean().rename("before"), greedy], axis=1).reset_index()


def max_steps(study: pd.DataFrame, a: str = "emulated flight", b: str = "simulation") -> pd.DataFrame:
    m = study[study.variant.isin([a, b])].groupby(["run", "variant"]).steps.max().unstack("variant")
    return m[[a, b]].dropna().reset_index()
