"""Notebook 07, deviations: ablations of the reconstruction choices behind each large gap to the thesis.

Each ablation returns a tidy per-run frame (``gap, hypothesis, strength, run, value``); the room's
choices are the engines' own knobs (``fov_deg``, ``thresholds``, ``ties`` of
:func:`visrl.room.engine.train` and :func:`visrl.flight.emulator.fly`). The verdict rules, declared
before running (docs/method.md §13), are :func:`level_verdict` and :func:`sign_verdict`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, replace
from typing import ClassVar

import numpy as np
import pandas as pd

from visrl.analysis import blocks
from visrl.analysis.claims import Verdict
from visrl.core.params import Int, NotebookParams, Real, Seq, mode, plain
from visrl.core.progress import progress_bar
from visrl.core.stats import mean_ci
from visrl.flight.emulator import fly
from visrl.flight.flights import FLIGHT_TASK, fly_validation
from visrl.flight.params import EmulatorParams, scaled_parts
from visrl.gridworld.engine import Condition, run_conditions
from visrl.gridworld.world import GridWorldParams, VisionLayout
from visrl.learning.schedule import TASK_EPISODES
from visrl.room.autopilot import StepDurations, episode_times, fly_mission
from visrl.room.engine import RoomCondition, train
from visrl.scene.tasks import get_task
from visrl.vision import noise as nz
from visrl.vision.cameras import make_camera
from visrl.vision.encoder import RGB_THRESHOLD_CODE, Thresholds, pixel_masks
from visrl.vision.noisy_camera import confusion, detection_poses


@dataclass(frozen=True)
class Chapter07(NotebookParams):
    notebook: ClassVar[str] = "07_deviations"
    grid_runs: int | None = mode(full=20, quick=4, check=Int(min=2))
    """seeded runs per gridworld condition (notebook 01's n_runs; n_runs here counts the room's runs)"""
    size_episodes: int | None = mode(full=500, quick=60, check=Int(min=10))
    """gridworld episodes per run in the world-size ablation (thesis 500; 3500 for 60 x 60 is a hypothesis)"""
    grid_sizes: list | None = mode(full=[20, 40, 60], quick=[20], check=Seq(Int(min=9, max=99)))
    """world sizes of the world-size ablation"""
    sweep_episodes: int | None = mode(full=250, quick=30, check=Int(min=2))
    """alpha ablation: training episodes, then as many measured (as notebook 01, docs/method.md §8.2)"""
    action_episodes: int | None = mode(full=2000, quick=100, check=Int(min=4))
    """action-set ablation: episodes per run, last quarter measured (thesis 2000, last 500)"""
    n_runs: int | None = mode(full=50, quick=2, check=Int(min=2))
    """seeded runs per room condition and hypothesis (the thesis ran 50)"""
    room_episodes_scale: float | None = mode(full=1.0, quick=0.12, check=Real(lo=0.01, hi=1.0))
    """share of the thesis' episodes (300 one goal, 500 two goals) the room ablations train"""
    room_cells: list | None = mode(full=[0, 1, 2, 3, 4], quick=[1], check=Seq(Int(min=0, max=4)))
    """indices into ROOM_CELLS (two goals fixed/random x primitive/extended, one goal random extended)"""
    threshold_cells: list | None = mode(full=[1], quick=[1], check=Seq(Int(min=0, max=4), min_length=0))
    """cells where the drone threshold is tried (a nearly blind agent is slow: episodes capped at threshold_max_steps)"""
    threshold_max_steps: int = plain(500, check=Int(min=10))
    """step limit of the drone-threshold hypothesis' episodes (thesis 5000; its sum of steps is then not comparable)"""
    width: int | None = mode(full=800, quick=200, check=Int(min=40, max=800))
    """room camera width in the ablations (4:3; thresholds scale with W x H, docs/method.md §5.3); full: the simulation's"""
    motion_strengths: list | None = mode(full=[1.0, 3.0], quick=[1.0], check=Seq(Real(lo=0.0, hi=5.0)))
    """multiples of the calibrated motion noise flown inside the simulation (gap 4)"""
    time_runs: int | None = mode(full=20, quick=3, check=Int(min=2))
    """runs of the one-goal training whose greedy episodes are timed (gap 2)"""
    settle_grid: list = plain([0.0, 0.25, 0.5, 0.75, 1.0, 1.5, 2.0], check=Seq(Real(lo=0.0, hi=10.0), min_length=2))
    """settle times per step [s] at which the time ratio is computed"""
    det_width: int | None = mode(full=320, quick=160, check=Int(min=16, max=800))
    """detection ablation render width (4:3, multiple of 4)"""
    det_frames: int | None = mode(full=20, quick=4, check=Int(min=2))
    """noise draws per pose and noise variant"""
    det_strength: float = plain(0.5, check=Real(lo=0.0, hi=1.0))
    """sensor-noise strength of the detection ablation (notebook 05's gap is at 0.5)"""
    transfer_runs: int | None = mode(full=50, quick=2, check=Int(min=2))
    """simulated trainings whose checkpoints are flown (gap 5)"""
    transfer_scales: list | None = mode(full=[0.0, 1.0, 3.0, 6.0], quick=[0.0, 3.0], check=Seq(Real(lo=0.0, hi=6.0)))
    """multiples of each emulator part's calibrated strength (gap 5)"""
    reading_runs: int | None = mode(full=20, quick=2, check=Int(min=2))
    """paired runs per reading of the readings table (each with the default and the alternative)"""
    reading_episodes: int | None = mode(full=500, quick=60, check=Int(min=10))
    """gridworld episodes per run of the readings table (thesis 500; final fifth measured)"""
    transfer_checkpoints: list | None = mode(full=[60, 120, 180, 240, 300], quick=[30, 60], check=Seq(Int(min=1)))
    """episodes after which the simulated Q-tables are flown"""


# ----------------------------------------------------------------------------- verdicts

EXPLAINED, PARTLY, UNEXPLAINED, DEFAULT = "explained", "partly explained", "unexplained", "default"
NOT_SHOWN = "not shown"


def level_verdict(thesis: float, default_mean: float, mean: float, lo: float, hi: float) -> str:
    """A gap in a level: **explained** when the mean moves more than half of the way from the
    default to the thesis' value and its 95 % interval holds that value; **partly** when it moves
    that far but the interval excludes it; **not shown** (too few runs) when the interval holds it
    without the mean moving that far; else **unexplained** (a wide interval alone explains nothing)."""
    moved = abs(mean - thesis) < 0.5 * abs(default_mean - thesis)
    inside = bool(np.isfinite(lo) and lo <= thesis <= hi)
    if moved:
        return EXPLAINED if inside else PARTLY
    return NOT_SHOWN if inside else UNEXPLAINED


def sign_verdict(thesis_sign: int, mean: float, lo: float, hi: float) -> str:
    """A gap in a direction (``thesis_sign`` +1 or -1, e.g. "high alpha hurts"): explained = the
    thesis' sign with an interval excluding 0, partly = that sign with an interval including 0."""
    if not thesis_sign * mean > 0:  # NaN included
        return UNEXPLAINED
    return EXPLAINED if np.isfinite(lo) and (lo > 0 if thesis_sign > 0 else hi < 0) else PARTLY


def summarise(per_run: pd.DataFrame, by=("gap", "hypothesis", "strength")) -> pd.DataFrame:
    """Mean and 95 % t interval over runs of ``value`` per (gap, hypothesis, strength); unlike
    :func:`visrl.analysis.blocks.summarize_runs` it keeps the groups whose strength is NaN."""
    by = [c for c in by if c in per_run.columns]
    groups = per_run.groupby(by, sort=False, dropna=False)
    rows = [(*(k if isinstance(k, tuple) else (k,)), *mean_ci(g["value"]), len(g)) for k, g in groups]
    return pd.DataFrame(rows, columns=[*by, "mean", "lo", "hi", "n_runs"])


def with_verdicts(summary: pd.DataFrame, thesis: float) -> pd.DataFrame:
    """Add ``verdict`` (:func:`level_verdict`) and ``thesis`` to a summary with one ``default`` row."""
    out = summary.copy()
    dm = out.loc[out["hypothesis"] == DEFAULT, "mean"]
    dm = float(dm.iloc[0]) if len(dm) else np.nan
    out["verdict"] = [
        DEFAULT if r.hypothesis == DEFAULT else level_verdict(thesis, dm, r.mean, r.lo, r.hi) for r in out.itertuples()
    ]
    return out.assign(thesis=thesis)


def slug(text: str) -> str:
    """``text`` as an id (never cut: a cut id made two hypotheses share one)."""
    return re.sub(r"[^a-z0-9]+", "_", str(text).lower()).strip("_")


def judge_gap(findings, claim_id: str, claim: str, verdict: str, evidence: str):
    """Record a gap's verdict as a hypothesis: explained -> "reproduced", not shown -> "not shown", else "not reproduced"."""
    mapped = {EXPLAINED: "reproduced", NOT_SHOWN: "not shown"}.get(verdict, "not reproduced")
    return findings.judge(
        claim_id, claim, Verdict(mapped, f"{verdict}: {evidence}", test="declared gap rule"), kind="hypothesis"
    )


def gap_verdict(verdicts) -> str:
    """The gap's overall verdict: the best any single hypothesis reached."""
    v = set(verdicts)
    return next((verdict for verdict in (EXPLAINED, PARTLY, NOT_SHOWN) if verdict in v), UNEXPLAINED)


# ----------------------------------------------------------------------------- gap 1: gridworld

#: Ablation variants of the vision layout (docs/method.md §2.3 names them as the alternatives
#: considered): NOT the project's layouts, which stay in visrl.gridworld.world.VISION_LAYOUTS.
ABLATION_LAYOUTS = {
    "block2x2": VisionLayout("block2x2", ((1, 0), (1, 1), (2, 0), (2, 1)), (0.75, 0.25, 0.5, 0.25)),
    "fan": VisionLayout("fan", ((1, 0), (2, -1), (2, 0), (2, 1)), (0.75, 0.25, 0.5, 0.25)),
}


def grid_hypotheses(size: int) -> dict[str, tuple[dict, dict]]:
    """Hypothesis -> (GridWorldParams overrides, engine options), each with its grounding in
    docs/method.md (see the notebook's table)."""
    f = size / 9.0  # the 9 x 9 world's goals (2, 3) and (7, 7) scaled with the side (hypothesis)
    goals = ((max(1, round(2 * f)), max(1, round(3 * f))), (round(7 * f), round(7 * f)))
    return {
        DEFAULT: ({}, {}),
        "vis1 layout (§2.3)": ({"layout": "vis1"}, {}),
        "2x2 block layout (§2.3 alternative)": ({"layout": ABLATION_LAYOUTS["block2x2"]}, {}),
        "fan layout (§2.3 alternative)": ({"layout": ABLATION_LAYOUTS["fan"]}, {}),
        "corner start (§2.6 alternative)": ({"start_cell": (size, size)}, {}),
        "random start (§2.6 alternative)": ({"start": "random"}, {}),
        "goals scaled with the world (§2.1)": ({"goals": goals}, {}),
        "wall hit: -1 replaces -0.1 (§2.5 alternative)": ({"wall_reward": -0.9}, {}),
        "wall hit: hit bit in the state (§5.4, room rule)": ({"hit_flag": True}, {}),
        "walls visible (§2.3, wall detection)": ({"wall_detection": True}, {}),
        "random tie-breaking (§2.7 vs §6.1)": ({}, {"ties": "random"}),
    }


def world_size_ablation(
    sizes, n_runs: int, n_episodes: int, seed: int = 0, n_last: int = 100, episodes_60: int | None = None
) -> pd.DataFrame:
    """Gap 1a: vision agent, one goal, mean steps over the last ``n_last`` episodes per run, per
    (size, hypothesis). ``episodes_60``: also run the thesis' 3500 episodes for 60 x 60 (§8.2)."""
    frames = []
    bar = progress_bar(len(sizes), "ablation: world sizes", "sizes")
    for zi, size in enumerate(sizes):
        bar.update(1)
        hyps = grid_hypotheses(size)
        opts: dict[tuple, list] = {}
        for hi, (name, (over, engine_opts)) in enumerate(hyps.items()):
            p = GridWorldParams(size=size, task="one_goal", state="vision", **over)
            c = Condition(name, p, n_episodes=n_episodes, seed_key=700 + 20 * zi + hi)
            opts.setdefault(tuple(sorted(engine_opts.items())), []).append(c)
        if episodes_60 and size == 60:
            p60, name = GridWorldParams(size=60, task="one_goal"), "3500 episodes (§8.2, thesis scale)"
            opts.setdefault((), []).append(Condition(name, p60, n_episodes=episodes_60, seed_key=700 + 20 * zi + 19))
        for engine_opts, conds in opts.items():
            f = run_conditions(conds, n_runs, seed, **dict(engine_opts)).frame
            frames.append(blocks.final_means(f, "steps", n_last, by=["condition"]).assign(size=size))
    bar.close()
    out = pd.concat(frames, ignore_index=True).rename(columns={"condition": "hypothesis", "steps": "value"})
    return out.assign(gap="gridworld world size, vision", strength=np.nan)


def alpha_action_ablation(
    n_runs: int,
    sweep_episodes: int,
    action_episodes: int,
    seed: int = 0,
    hypotheses=(
        DEFAULT,
        "random tie-breaking (§2.7 vs §6.1)",
        "walls visible (§2.3, wall detection)",
        "wall hit: hit bit in the state (§5.4, room rule)",
        "vis1 layout (§2.3)",
    ),
) -> pd.DataFrame:
    """Gap 1b: per run, the vision agent's mean steps (9 x 9, two goals) at alpha 0.1 and 1.0
    (epsilon = gamma = 0.5, measured after ``sweep_episodes`` training episodes, as notebook 01),
    and with the baseline and extended actions (epsilon 0.6, alpha 0.3, gamma 0.95, last quarter
    of ``action_episodes``). Rows: hypothesis, measure ("alpha" or "actions"), level, run, value."""
    hyps = grid_hypotheses(9)
    frames = []
    for hi, name in enumerate(hypotheses):
        over, engine_opts = hyps[name]
        sweep = dict(gamma=0.5, epsilon=0.5, n_episodes=2 * sweep_episodes)
        # (measure, level, seed-key offset, Condition fields, GridWorldParams fields)
        specs = [("alpha", a, k, {"alpha": a, **sweep}, {}) for k, a in ((0, 0.1), (1, 1.0))]
        specs += [
            ("actions", x, k, {"n_episodes": action_episodes}, {"actions": x})
            for k, x in ((5, "baseline"), (6, "extended"))
        ]
        conds = []
        for m, lvl, k, kw, p in specs:
            world, columns = GridWorldParams(**p, **over), {"measure": m, "level": lvl}
            conds.append(Condition(f"{m}={lvl}", world, seed_key=800 + 10 * hi + k, columns=columns, **kw))
        f = run_conditions(conds, n_runs, seed, **engine_opts).frame
        first = np.where(f["measure"] == "alpha", sweep_episodes, action_episodes - action_episodes // 4)
        f = f[f["episode"].to_numpy() >= first]
        g = f.groupby(["condition", "measure", "level", "run"], sort=False)["steps"].mean().reset_index()
        frames.append(g.assign(hypothesis=name))
    return pd.concat(frames, ignore_index=True).rename(columns={"steps": "value"})


def alpha_action_effects(per_run: pd.DataFrame, seed: int = 0) -> pd.DataFrame:
    """Per hypothesis: alpha effect (steps at alpha 1.0 minus 0.1; thesis: > 0, "high alpha
    hurts") and action effect (extended minus baseline; thesis: about +100), bootstrap intervals."""
    rows = []
    for name, g in per_run.groupby("hypothesis", sort=False):
        for measure, hi_lvl, lo_lvl in (("alpha", 1.0, 0.1), ("actions", "extended", "baseline")):
            sub = g[g["measure"] == measure]
            a, b = (sub.loc[sub["level"] == level, "value"].to_numpy(float) for level in (hi_lvl, lo_lvl))
            # 95 % percentile bootstrap of the difference of means, resampling the (independent) runs
            rng = np.random.default_rng(seed)
            ba = a[rng.integers(0, len(a), (2000, len(a)))].mean(axis=1)
            bb = b[rng.integers(0, len(b), (2000, len(b)))].mean(axis=1)
            lo, hi = np.percentile(ba - bb, [2.5, 97.5])
            rows.append((f"gridworld {measure}, vision", name, a.mean() - b.mean(), lo, hi, len(a)))
    return pd.DataFrame(rows, columns=["gap", "hypothesis", "mean", "lo", "hi", "n_runs"])


# ----------------------------------------------------------------------------- gap 2: time


def autopilot_seconds() -> float:
    return float(fly_mission("one_goal").time_to_goal)


def time_ratio_study(n_runs: int, settle_grid, seed: int = 0, width: int = 400) -> pd.DataFrame:
    """Gap 2: per run, agent time / autopilot time of the last (greedy) episode of a one-goal,
    fixed-start training, at each settle time per step. Rows: actions, settle_s, run, value."""
    ap = autopilot_seconds()
    frames = []
    for ai, acts in enumerate(("extended", "primitive")):
        c = RoomCondition(task="one_goal", actions=acts, start="fixed", seed_key=900 + ai)
        last = (c.n_episodes - 1,)
        res = train(
            [c], n_runs, seed, width=width, height=width * 3 // 4, record_runs=range(n_runs), record_episodes=last
        )
        for s in settle_grid:
            t = episode_times(res.trajectories, StepDurations.motion_only(settle_s=float(s)))
            t = t.rename(columns={"time_s": "agent_s"}).assign(actions=acts, settle_s=float(s), autopilot_s=ap)
            frames.append(t.assign(value=t["agent_s"] / ap))
    columns = ["actions", "settle_s", "run", "value", "agent_s", "autopilot_s", "steps"]
    return pd.concat(frames, ignore_index=True)[columns]


def settle_for_ratio(summary: pd.DataFrame, ratio: float = 2.0) -> dict:
    """Settle time at which the mean ratio (and each interval bound) crosses ``ratio`` (linear
    interpolation; NaN outside the grid). ``summary``: columns settle_s, mean, lo, hi."""
    s = summary.sort_values("settle_s")
    x = s["settle_s"].to_numpy()
    return {
        col: float(np.interp(ratio, y, x, left=np.nan, right=np.nan)) if np.all(np.diff(y) > 0) else np.nan
        for col, y in ((c, s[c].to_numpy()) for c in ("mean", "lo", "hi"))
    }


# ----------------------------------------------------------------------------- gap 3: RGB vs YUV


def noise_variants(strength: float) -> dict:
    """Noise variant -> function(clean uint8 RGB, rng) -> noisy uint8 RGB, each at the sensor
    preset's strength (read 24 s DN, shot 3 s; docs/method.md §9)."""
    read, shot = 24.0 * strength, 3.0 * strength
    rgb_space = nz.preset(strength, ("sensor",)).apply  # today's noise: (img, rng) -> noisy img

    def yuv_space(img, rng, luma=True, chroma=True):
        return nz.quantise(nz.apply_yuv_noise(img.astype(np.float32), rng, read, shot, luma=luma, chroma=chroma))

    def bayer(img, rng):
        return nz.quantise(nz.apply_bayer_noise(img.astype(np.float32), rng, read, shot))

    return {
        DEFAULT: rgb_space,
        "noise in YUV (luma + chroma)": yuv_space,
        "noise in YUV, luma only": lambda img, rng: yuv_space(img, rng, chroma=False),
        "noise in YUV, chroma only": lambda img, rng: yuv_space(img, rng, luma=False),
        "noise on a Bayer mosaic": bayer,
        "RGB noise + ISP chroma denoise": lambda img, rng: nz.chroma_denoise(rgb_space(img, rng), 5),
        "Bayer noise + ISP chroma denoise": lambda img, rng: nz.chroma_denoise(bayer(img, rng), 5),
    }


#: Rule-threshold variants (docs/method.md §5.2: RGB 0.75 text (default) vs 0.70 code; YUV 128 / 161).
RULE_VARIANTS = {
    "rgb": {
        DEFAULT: {},
        "RGB threshold 0.70 (flight code)": {"rgb_threshold": RGB_THRESHOLD_CODE},
        "RGB threshold 0.60": {"rgb_threshold": 0.60},
    },
    "yuv": {DEFAULT: {}, "YUV chroma level 150": {"yuv_chroma": 150.0}, "YUV chroma level 170": {"yuv_chroma": 170.0}},
}


def detection_ablation(strength: float, n_frames: int, width: int, seed: int = 0) -> pd.DataFrame:
    """Gap 3: red-marker confusion counts of both rules, per (noise variant, rule variant,
    pose, frame). The same noisy frame is scored by every rule (paired). Poses: notebook 05's
    near / far / oblique groups (docs/method.md §8.6)."""
    task = get_task("one_goal")
    cam = make_camera("pybullet", task, width=width, height=width * 3 // 4)
    flat = [(g, i, p) for g, ps in detection_poses(task).items() for i, p in enumerate(ps)]
    renders = [cam.render(float(p[0]), float(p[1]), int(p[2])) for _g, _i, p in flat]
    rows = []
    for k, (vname, fn) in enumerate(noise_variants(strength).items()):
        for j, ((group, i, _pose), (rgb, seg)) in enumerate(zip(flat, renders)):
            rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(7, k, j))))
            rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
            for f in range(n_frames):
                img = fn(rgb, rng)
                for rule, rvars in RULE_VARIANTS.items():
                    for rname, kw in rvars.items():
                        if vname != DEFAULT and rname != DEFAULT:
                            continue  # threshold variants on today's noise only
                        red, _ = pixel_masks(img, rule, **kw)
                        rows.append((vname, rule, rname, group, i, f, *confusion(red, seg == 1)))
    columns = ["noise", "rule", "rule_variant", "group", "pose", "frame", "red_tp", "red_fp", "red_fn"]
    return pd.DataFrame(rows, columns=columns)


def detection_f1(det: pd.DataFrame, n_boot: int = 1000, seed: int = 0) -> pd.DataFrame:
    """Pooled red F1 per (noise, rule, rule_variant) with a 95 % percentile bootstrap over frames,
    and the YUV-minus-RGB F1 difference (paired frames) per noise variant (rule defaults)."""
    rng = np.random.default_rng(seed)
    rows = []
    per_frame = det.groupby(["noise", "rule", "rule_variant", "frame"], sort=False)[
        ["red_tp", "red_fp", "red_fn"]
    ].sum()
    n = det["frame"].nunique()
    idx = rng.integers(0, n, (n_boot, n))

    def f1(c):
        return 2 * c[..., 0] / np.maximum(2 * c[..., 0] + c[..., 1] + c[..., 2], 1)

    boots, point = {}, {}
    for key, g in per_frame.groupby(level=[0, 1, 2], sort=False):
        c = g.to_numpy(float)
        boots[key], point[key] = f1(c[idx].sum(axis=1)), float(f1(c.sum(axis=0)))
        rows.append((*key, point[key], *np.percentile(boots[key], [2.5, 97.5])))
    out = pd.DataFrame(rows, columns=["noise", "rule", "rule_variant", "f1", "lo", "hi"])
    diffs = []
    for noise in out["noise"].unique():
        ky, kr = (noise, "yuv", DEFAULT), (noise, "rgb", DEFAULT)
        if ky in boots and kr in boots:
            fy, fr = point[ky], point[kr]
            diffs.append((noise, fr, fy, fy - fr, *np.percentile(boots[ky] - boots[kr], [2.5, 97.5])))
    return out, pd.DataFrame(diffs, columns=["noise", "f1_rgb", "f1_yuv", "mean", "lo", "hi"])


# ----------------------------------------------------------------------------- gap 4: room Table 1

#: The Table 1 conditions of the room ablation (gap 4): (task, start, actions).
ROOM_CELLS = (
    ("two_goal", "fixed", "primitive"),
    ("two_goal", "fixed", "extended"),
    ("two_goal", "random", "primitive"),
    ("two_goal", "random", "extended"),
    ("one_goal", "random", "extended"),
)


def motion_params(strength: float) -> EmulatorParams:
    """The emulator's motion parts only (heading error, position error, drift while turning) at
    ``strength`` times the calibrated level (docs/method.md §10.1-10.2); no delay, no camera noise."""
    if strength <= 0:
        return EmulatorParams.ideal()
    parts = scaled_parts(strength)
    return replace(EmulatorParams.ideal(), **parts["heading error"], **parts["position error"], **parts["yaw drift"])


#: every part together at its calibrated strength: the emulator notebook 06 flies
ALL_PARTS = "all parts (notebook 06)"


def transfer_variants(scales) -> dict:
    """(part, scale) -> EmulatorParams with only that part on (:func:`scaled_parts`); scale 0:
    none; scale 1 also :data:`ALL_PARTS`, so a part alone sits beside the emulator it is part of."""
    out = {}
    for s in map(float, scales):
        if s == 0:
            out[("none", 0.0)] = EmulatorParams.ideal()
            continue
        out.update({(part, s): replace(EmulatorParams.ideal(), **kw) for part, kw in scaled_parts(s).items()})
        if s == 1.0:
            out[(ALL_PARTS, 1.0)] = EmulatorParams()
    return out


ROOM_THRESHOLD_HYPOTHESIS = "drone min-pixel threshold 1700 (§5.3)"
MOTION_HYPOTHESIS = "motion in the simulation (§10.1 parts)"


def room_hypotheses() -> dict[str, dict]:
    """Hypothesis -> keywords of :func:`visrl.room.engine.train` (the room's reconstruction
    choices, each grounded in docs/method.md; the motion hypothesis is flown separately)."""
    return {
        DEFAULT: {},
        "field of view 80 deg (§4.1, the drone's)": {"fov_deg": 80.0},
        ROOM_THRESHOLD_HYPOTHESIS: {"thresholds": Thresholds(min_pixels=1700.0)},
        "random tie-breaking (§6.1 lowest index)": {"ties": "random"},
    }


def room_ablation(
    n_runs: int,
    seed: int = 0,
    episodes_scale: float = 1.0,
    width: int = 400,
    motion_strengths=(1.0,),
    cells=ROOM_CELLS,
    threshold_cells=ROOM_CELLS,
    threshold_max_steps: int = 500,
) -> pd.DataFrame:
    """Gap 4: per run, steps to goal (mean over the greedy last fifth) and sum of training steps for
    every Table 1 cell under each hypothesis. Rows: task, start, actions, hypothesis, strength, run,
    steps_to_goal, sum_of_steps."""
    height = width * 3 // 4
    frames = []
    bar = progress_bar(len(cells), "ablation: room cells", "cells")
    for ci, (task, start, acts) in enumerate(cells):
        bar.update(1)
        n = max(10, int(round(TASK_EPISODES[task] * episodes_scale)))
        cell = dict(task=task, start=start, actions=acts)
        key = 1000 + 10 * ci
        for name, kw in room_hypotheses().items():
            threshold = name == ROOM_THRESHOLD_HYPOTHESIS
            if threshold and (task, start, acts) not in threshold_cells:
                continue
            cap = {"max_steps": threshold_max_steps} if threshold else {}
            c = RoomCondition(**cell, n_episodes=n, seed_key=key, **cap)
            f = train([c], n_runs, seed, width=width, height=height, **kw).frame
            frames.append(table1_per_run(f).assign(**cell, hypothesis=name, strength=np.nan))
        c = RoomCondition(**cell, n_episodes=n, seed_key=key)
        for s in motion_strengths:
            f = fly(n_runs, seed, c, params=motion_params(s), width=width, height=height).frame
            frames.append(table1_per_run(f).assign(**cell, hypothesis=MOTION_HYPOTHESIS, strength=float(s)))
    bar.close()
    return pd.concat(frames, ignore_index=True)


def table1_per_run(frame: pd.DataFrame) -> pd.DataFrame:
    """Per run of a training: steps to goal (final-block mean), the sum of its steps, the share of episodes truncated."""
    g = frame.groupby("run", sort=False)
    extra = pd.DataFrame({"sum_of_steps": g["steps"].sum(), "truncated": 1.0 - g["success"].mean()}).reset_index()
    return blocks.final_means(frame, "steps").rename(columns={"steps": "steps_to_goal"}).merge(extra, on="run")


# ----------------------------------------------------------------------------- gap 5: sim-to-real


def transfer_ablation(n_runs: int, scales, checkpoints, seed: int = 0, n_flights: int = 10) -> pd.DataFrame:
    """Gap 5: per (part, scale, checkpoint, run) of one simulated training (the flight task): the
    sim-to-real offset ``value``, emulated minus simulated mean greedy steps (same seeds); ``stuck``,
    the share of emulated flights ended at the step limit (with exact turns a frozen greedy Q-table
    can turn left and right for ever); ``finished_offset``, the offset of the other flights."""
    cond = RoomCondition(n_episodes=max(checkpoints), seed_key=1100, **FLIGHT_TASK)
    res = train([cond], n_runs, seed, width=800, height=600, snapshot_episodes=tuple(checkpoints))
    snaps = next(iter(res.snapshots.values()))
    rows = []
    bar = progress_bar(len(checkpoints), "ablation: transfer checkpoints", "checkpoints")
    for e in checkpoints:
        bar.update(1)

        def flights(params, e=e):  # per run and flight: the steps of the greedy validation flights
            f = fly_validation(snaps[e], e, seed, params=params, n_episodes=n_flights, policy="greedy").frame
            return f[["run", "episode", "steps", "success"]]

        sim = flights(EmulatorParams.ideal())
        for (part, s), params in transfer_variants(scales).items():
            f = flights(params).merge(sim, on=["run", "episode"], suffixes=("", "_sim"))
            done = f[f["success"].astype(bool)]
            g = f.groupby("run")
            per_run = {
                "value": g["steps"].mean() - g["steps_sim"].mean(),
                "sim_steps": g["steps_sim"].mean(),
                "stuck": 1.0 - g["success"].mean(),
                "finished_offset": (done["steps"] - done["steps_sim"]).groupby(done["run"]).mean(),
            }
            rows.append(pd.DataFrame(per_run).rename_axis("run").reset_index().assign(part=part, scale=s, checkpoint=e))
    bar.close()
    columns = ["part", "scale", "checkpoint", "run", "value", "sim_steps", "stuck", "finished_offset"]
    return pd.concat(rows, ignore_index=True)[columns]


def transfer_shape(summary: pd.DataFrame) -> pd.DataFrame:
    """Per (part, scale): does the offset have the thesis' shape ("early Q-values transfer badly,
    later ones with a near-constant offset")? early_bad: the first checkpoint's offset interval
    lies above every later checkpoint's mean; later_constant: the later checkpoints' intervals
    overlap each other and at least one excludes 0 (an offset, not none)."""
    rows = []
    for (part, s), g in summary.groupby(["part", "scale"], sort=False):
        g = g.sort_values("checkpoint")
        first, later = g.iloc[0], g.iloc[1:]
        early_bad = bool(len(later) and first["lo"] > later["mean"].max())
        overlap = bool(len(later) and later["lo"].max() <= later["hi"].min())
        constant = overlap and bool(((later["lo"] > 0) | (later["hi"] < 0)).any())
        rows.append((part, s, first["mean"], later["mean"].mean(), early_bad, constant, early_bad and constant))
    columns = ["part", "scale", "first_offset", "later_offset", "early_bad", "later_constant", "thesis_shape"]
    return pd.DataFrame(rows, columns=columns)
