"""Notebook 05 (RGB vs YUV under a camera noise model): its parameters, declared once (docs/method.md §8.6)."""

from __future__ import annotations

import time
from dataclasses import dataclass
from itertools import pairwise
from typing import Any, ClassVar

import numpy as np
import pandas as pd

from visrl.analysis import blocks
from visrl.analysis.blocks import summarize_runs
from visrl.analysis.claims import NotTested
from visrl.chapters.rules import paired  # noqa: F401  (notebook 05 calls ch.paired)
from visrl.core.params import Bool, Choice, Int, NotebookParams, Real, Seq, mode, plain
from visrl.core.seeding import child_seed
from visrl.core.stats import mean_ci
from visrl.core.validation import check_choice
from visrl.room.engine import RoomCondition
from visrl.room.noisy_training import train_noisy
from visrl.room.rules import MOTIONS
from visrl.vision import noisy_camera as nc
from visrl.vision.cameras import make_camera
from visrl.vision.encoder import Thresholds, pixel_masks
from visrl.vision.noise import PRESET_COMPONENTS, preset


@dataclass(frozen=True)
class FrameWidth:
    """An image width in [min, max] that is a multiple of 4 (4:3 frames with an even height)."""

    min: int
    max: int

    def __call__(self, name: str, value: Any, params: Any = None) -> int:
        value = Int(min=self.min, max=self.max)(name, value, params)
        if value % 4:
            raise ValueError(f"{name} must be a multiple of 4 (4:3 frames with an even width); got {value!r}")
        return value


@dataclass(frozen=True)
class Strengths:
    """Noise strengths in [0, 1], ascending, at least two, the first 0 (the noise-free reference)."""

    def __call__(self, name: str, value: Any, params: Any = None) -> tuple:
        items = Seq(Real(0.0, 1.0), min_length=2)(name, value, params)
        if items[0] != 0.0 or any(b <= a for a, b in pairwise(items)):
            raise ValueError(
                f"{name} must be ascending strengths in [0, 1] starting at 0 (the noise-free reference); got {value!r}"
            )
        return tuple(items)


@dataclass(frozen=True)
class NoiseModels:
    """Camera models given as preset components: each "all" or components joined by "+"."""

    def __call__(self, name: str, value: Any, params: Any = None) -> tuple:
        def one(item_name: str, item: Any, params: Any = None) -> str:
            if not isinstance(item, str):
                raise ValueError(
                    f"{item_name} must be 'all' or components joined by '+' from {PRESET_COMPONENTS}; got {item!r}"
                )
            for part in PRESET_COMPONENTS if item == "all" else item.split("+"):
                check_choice(item_name, part, PRESET_COMPONENTS)
            return item

        return tuple(Seq(one)(name, value, params))


@dataclass(frozen=True)
class Chapter05(NotebookParams):
    notebook: ClassVar[str] = "05_rgb_vs_yuv"

    det_width: int | None = mode(full=320, quick=160, check=FrameWidth(8, 1600))
    """detection study image width (4:3, a multiple of 4); None: 320 full, 160 quick"""
    det_frames: int | None = mode(full=20, quick=4, check=Int(min=1))
    """noise draws per (pose, camera model); None: 20 full, 4 quick"""
    strengths: tuple | None = mode(full=(0.0, 0.25, 0.5, 0.75, 1.0), quick=(0.0, 0.5, 1.0), check=Strengths())
    """noise strengths of the grid (ascending from 0); None: 0, 0.25, ..., 1 full; 0, 0.5, 1 quick"""
    learn_width: int = plain(80, check=FrameWidth(8, 800))
    """learning study image width (4:3, a multiple of 4, thresholds scaled with the pixel count)"""
    learn_noises: tuple = plain(("sensor", "all"), check=NoiseModels())
    """camera models of the learning study (preset components)"""
    learn_strength: float = plain(0.5, check=Real(0.0, 1.0))
    """their strength (the middle of the grid, fixed before looking at results)"""
    learn_best_for_yuv: bool = plain(True, check=Bool())
    """also learn under the grid point (no blur) where YUV's F1 lead over RGB is largest"""
    min_f1_difference: float = plain(0.01, check=Real(0.0, 1.0))
    """smallest F1 difference (with intervals apart) that counts as one rule being better"""
    learn_actions: str = plain("extended", check=Choice(("primitive", "extended")))
    """action set of the emulated flights ("primitive" or "extended")"""
    learn_motion: str = plain("exact", check=Choice(MOTIONS))
    """the room's motion: "exact" (poses rendered once) or "drift" (the default, 3x the time)"""
    n_runs: int | None = mode(full=20, quick=3, check=Int(min=1))
    """runs per (camera model, rule); None: 20 full, 3 quick (the first 5 are the thesis sample)"""
    n_episodes: int | None = mode(full=100, quick=40, check=Int(min=10))
    """episodes per run; None: 100 (flight schedule) full, 40 quick"""


# ============================================================================ declared before the numbers

#: the camera component of the thesis' claim (judged over all poses pooled)
CLAIM_COMPONENT = "sensor"
#: camera models of the detection grid: each preset component alone, plus two combinations
COMBINED_COMPONENTS = ("sensor+illumination", "all")
#: bootstrap resamples of the detection intervals (quick, full)
N_BOOT = {True: 400, False: 1000}

DECLARED = {
    "yuv_because_rgb_noisy": (
        "not tested: the thesis' reason is a fact about its replacement drone's camera (no logs of it); the "
        "project's camera model is a reconstruction whose sign of F1(YUV) - F1(RGB) flips with where the noise "
        "enters (notebook 07), so it cannot decide it; its red F1 per noise draw, YUV - RGB paired on the same "
        "frames, is printed with the reason"
    ),
    "better rule at a grid point": (
        "F1 lead of at least min_f1_difference with the two 95% bootstrap intervals (over draws) apart; otherwise"
        " 'neither'"
    ),
    "yuv_better_somewhere": (
        "reproduced if at least one grid point has YUV as the better rule (rule above), else not reproduced"
    ),
    "rules_exact_noise_free": "precision = recall = 1 for both rules at strength 0 (deterministic: no noise is drawn)",
    "yuv_learns_better_*": (
        "share of the fully greedy final block's episodes (last fifth, docs/method.md §8.1) truly at the marker, "
        "YUV - RGB paired by run (same seeds); paired t; reproduced if YUV is higher at Holm p < 0.05"
    ),
    "Holm": "over every claim of the notebook that has a p-value",
}


def yuv_reason_test(yuv_f1, rgb_f1, component: str, strength: float) -> NotTested:
    """``yuv_because_rgb_noisy`` (see :data:`DECLARED`): not tested, with what the model shows."""
    d = np.asarray(yuv_f1, float) - np.asarray(rgb_f1, float)
    m, lo, hi = mean_ci(d)
    return NotTested(
        "the thesis' reason is a fact about its replacement drone's camera, of which there are no logs; "
        f"the project's camera model ({component} noise at strength {strength:g}, a reconstruction) gives "
        f"F1(YUV) - F1(RGB) = {m:+.3f} [{lo:+.3f}, {hi:+.3f}] over {d.size} noise draws, but notebook 07 shows "
        "the sign of that difference flips with where the noise enters (RGB or YUV space), so the model "
        "cannot confirm or refute why the thesis switched"
    )


def declared_rules(min_f1_difference: float) -> pd.DataFrame:
    rows = [
        (k, v.replace("min_f1_difference", f"min_f1_difference = {min_f1_difference:g}")) for k, v in DECLARED.items()
    ]
    return pd.DataFrame(rows, columns=["rule", "what decides it"])


# ============================================================================ wrappers
# Every call into visrl.vision.noisy_camera / visrl.vision.encoder / the cameras goes through
# the few functions below, so an API change there is adapted in one place.


def detection_camera(task, width: int):
    return make_camera("pybullet", task, width=width, height=width * 3 // 4)


def detection_components() -> list[str]:
    return list(PRESET_COMPONENTS) + list(COMBINED_COMPONENTS)


def camera_model_demo(cam, seed_seq: np.random.SeedSequence) -> list[tuple[str, np.ndarray]]:
    """A near view of the red marker, clean and through each component at strength 1 (and all at 0.5)."""
    clean, _seg = cam.render(0.4, -2.4, 9)
    rng = np.random.Generator(np.random.PCG64(seed_seq))
    shown = [("clean render", clean)]
    for comp in PRESET_COMPONENTS:
        shown.append((f"{comp} at 1", preset(1.0, (comp,)).apply(clean, rng, yaw_rate=3.0, hfov_deg=cam.fov_deg)))
    shown.append(("all at 0.5", preset(0.5).apply(clean, rng, yaw_rate=3.0, hfov_deg=cam.fov_deg)))
    return shown


def detection(task, cam, strengths, seed_seq: np.random.SeedSequence, n_frames: int):
    poses = nc.detection_poses(task)
    grid = nc.noise_grid(detection_components(), strengths)
    return poses, nc.detection_study(task, poses, grid, seed_seq, n_frames=n_frames, base=cam)


def summarize(det: pd.DataFrame, quick: bool, seed: int) -> pd.DataFrame:
    """Pooled red precision / recall / F1 per (component, strength, rule, group) with bootstrap intervals."""
    return nc.summarize_detection(det, "red", n_boot=N_BOOT[bool(quick)], seed=seed)


def prf_table(summary: pd.DataFrame) -> pd.DataFrame:
    """Red F1 per component (rows) and strength > 0 (columns "<strength> RGB", "<strength> YUV"),
    pooled over the pose groups: a narrow table (precision and recall are in the figure)."""
    s = summary[(summary.group == "all") & (summary.strength > 0)]
    wide = s.pivot_table(index="component", columns=["strength", "rule"], values="f1", sort=False)
    wide.columns = [f"{st:g} {rule.upper()}" for st, rule in wide.columns]
    return wide.round(3)


def example_frames_data(task, cam, poses, seed_seq: np.random.SeedSequence) -> list[dict]:
    """Four noisy frames with the rules' masks and the marker's true pixels (for plots.detection.example_frames)."""
    rng = np.random.Generator(np.random.PCG64(seed_seq))
    out = []
    for group, comp, st in [
        ("near", "sensor", 0.25),
        ("near", "sensor", 1.0),
        ("far", "sensor+illumination", 1.0),
        ("oblique", "all", 0.5),
    ]:
        x, y, h = poses[group][0]  # the group's first pose
        clean, seg = cam.render(x, y, h)
        img = nc.noise_grid([comp], [st])[(comp, st)].apply(clean, rng, yaw_rate=nc.TURN_YAW_RATE, hfov_deg=cam.fov_deg)
        masks = {r: pixel_masks(img, r)[0] for r in ("rgb", "yuv")}
        out.append({"title": f"{group}, {comp} at {st}", "image": img, "truth": seg == 1, "masks": masks})
    return out


def better_rule_table(summary: pd.DataFrame, components, strengths, min_difference: float) -> pd.DataFrame:
    """Per (component, strength > 0): both F1s (all poses pooled) and the better rule under the declared rule."""
    pooled = summary[summary.group == "all"]
    rows = []
    for comp in components:
        for st in strengths[1:]:
            at = pooled[(pooled.component == comp) & np.isclose(pooled.strength, st)].set_index("rule")
            if not {"rgb", "yuv"} <= set(at.index):
                raise ValueError(f"no detection summary of both rules for component={comp!r}, strength={st!r}")
            r, y = at.loc["rgb"], at.loc["yuv"]
            big = abs(y.f1 - r.f1) >= min_difference
            better = "yuv" if (y.f1_lo > r.f1_hi and big) else "rgb" if (r.f1_lo > y.f1_hi and big) else "neither"
            rows.append({"component": comp, "strength": float(st), "f1_rgb": r.f1, "f1_yuv": y.f1, "better": better})
    return pd.DataFrame(rows)


def per_draw_f1(det: pd.DataFrame, comp: str, st: float) -> pd.DataFrame:
    """Red F1 per noise draw (counts pooled over its poses), one column per rule: both rules score the
    same noisy frame, so the columns are paired by draw."""
    d = det[(det.component == comp) & np.isclose(det.strength, st)]
    if d.empty:
        raise ValueError(f"no detection rows for component={comp!r}, strength={st!r}")
    g = d.groupby(["rule", "frame"])[["red_tp", "red_fp", "red_fn"]].sum()
    _p, _r, f1 = nc.prf(g["red_tp"].to_numpy(float), g["red_fp"].to_numpy(float), g["red_fn"].to_numpy(float))
    return pd.Series(f1, index=g.index).unstack("rule")


def noise_free_exact(summary: pd.DataFrame) -> tuple[bool, str]:
    clean = summary[(summary.strength == 0) & (summary.group == "all")]
    ok = bool(len(clean)) and bool(np.allclose(clean[["precision", "recall"]].to_numpy(), 1.0))
    return ok, (
        f"min precision {clean.precision.min():.4f}, min recall {clean.recall.min():.4f} over "
        f"{clean.component.nunique()} camera models at strength 0, both rules"
    )


def yuv_somewhere_evidence(better: pd.DataFrame) -> tuple[str, str]:
    """(verdict, evidence) of 'there is camera noise under which YUV is the better detector'."""
    yuv = better[better.better == "yuv"]
    rgb = better[better.better == "rgb"]

    def names(d):
        return ", ".join(f"{r.component}@{r.strength:g}" for r in d.itertuples()) or "none"

    verdict = "reproduced" if len(yuv) else "not reproduced"
    return verdict, f"YUV better at: {names(yuv)}; RGB better at: {names(rgb)} ({len(better)} grid points)"


def learning_conditions(better: pd.DataFrame, learn_noises, learn_strength: float, best_for_yuv: bool):
    """The learning study's ``[(claim_key, component, strength)]``: ``learn_noises`` and, with
    ``best_for_yuv``, the grid point without blur where YUV's F1 lead is largest, picked from the table."""
    out = [(str(c), str(c), float(learn_strength)) for c in learn_noises]
    if best_for_yuv:
        cand = better[better.component != "blur"].assign(lead=lambda d: d.f1_yuv - d.f1_rgb)
        if len(cand):
            lead = cand.sort_values("lead", ascending=False, kind="stable").iloc[0]
            key = (str(lead.component), float(lead.strength))
            if key not in [(c, s) for _k, c, s in out]:
                out.append(("most_favourable", *key))
    return out


def learning_study(task, conditions, p: Chapter05, learn_seed: np.random.SeedSequence):
    """Train the one-goal task through the pybullet camera plus each camera model, once per rule
    (``p``: the runs, episodes, seed and the ``learn_*`` width, actions and motion).

    Same agent seeds and the same noise seed for both rules (paired by run). Every episode's
    final pose is checked against the ground truth (ray-cast camera, exact): ``true_success``
    when the marker's true red pixel total there passes the visited threshold;
    ``false_visit`` when the episode ended on what the rule took for the marker but was not.
    Returns (per-episode frame with columns noise, key, rule, run, episode, steps, success,
    true_success, false_visit, ...; timing frame)."""
    n_runs, n_episodes, seed, motion = p.n_runs, p.n_episodes, p.seed, p.learn_motion
    width, height, actions = p.learn_width, p.learn_width * 3 // 4, p.learn_actions
    cond = RoomCondition(
        task="one_goal", actions=actions, start="fixed", n_episodes=n_episodes, epsilon_every=max(n_episodes // 10, 1)
    )
    truth_cam = make_camera("raycast", task, width=width, height=height)
    thr = Thresholds.scaled(width, height)
    frames, timing = [], []
    camera = dict(width=width, height=height, record_runs=range(n_runs), record_episodes=range(n_episodes))
    # one renderer and clean-frame cache for all trainings (a clean frame depends on the pose only)
    shared = nc.NoisyCamera(task, width=width, height=height, cache_mb=1024.0)
    for k, (key, comp, st) in enumerate(conditions):
        model = nc.noise_grid([comp], [st])[(comp, st)].replace(exposure_s=0.0)
        label = f"{comp} at {st:g}"
        noise_ss = child_seed(learn_seed, k)
        for rule in ("rgb", "yuv"):
            t0, renders = time.perf_counter(), shared.renders
            res, _cams = train_noisy(
                cond, n_runs, seed, noise=model, rule=rule, noise_seed=noise_ss, motion=motion, base=shared, **camera
            )
            last = res.trajectories.sort_values("step", kind="stable").groupby(["run", "episode"]).tail(1)
            counts = truth_cam.counts(last.x.to_numpy(), last.y.to_numpy(), last.heading.to_numpy())
            last = last[["run", "episode"]].assign(true_success=counts[:, :, 0].sum(axis=1) > thr.red_visited)
            f = res.frame.assign(noise=label, key=key, rule=rule).merge(last, on=["run", "episode"], how="left")
            f["true_success"] = f["true_success"].fillna(False).astype(bool)
            f["false_visit"] = f["success"].astype(bool) & ~f["true_success"]
            frames.append(f)
            seconds = round(time.perf_counter() - t0, 1)
            timing.append((label, rule, seconds, int(res.agent_steps), shared.renders - renders))
    timing = pd.DataFrame(timing, columns=["noise", "rule", "seconds", "agent_steps", "renders"])
    return pd.concat(frames, ignore_index=True), timing


def learning_detection(task, conditions, width: int, seed: int, n_frames: int, quick: bool) -> pd.DataFrame:
    """Detection scores of the learning conditions at the learning resolution (no blur: hovering frames)."""
    cam = detection_camera(task, width)
    grid = {(c, s): nc.noise_grid([c], [s])[(c, s)].replace(exposure_s=0.0) for _k, c, s in conditions}
    poses = nc.detection_poses(task)
    det = nc.detection_study(
        task, poses, grid, child_seed(np.random.SeedSequence(seed), 7), n_frames=n_frames, base=cam
    )
    return prf_table(summarize(det, quick, seed))


def final_per_run(learn: pd.DataFrame) -> pd.DataFrame:
    """Each run's mean over its fully greedy final block (visrl.analysis.blocks): steps, true
    success share and false-visit share, per (key, noise, rule)."""
    f = learn.astype({"true_success": float, "false_visit": float})
    return blocks.final_means(f, ["steps", "true_success", "false_visit"], by=["key", "noise", "rule"])


def final_table(fin: pd.DataFrame) -> pd.DataFrame:
    out = {}
    for metric, label in (("steps", "steps"), ("true_success", "truly at marker"), ("false_visit", "false visits")):
        s = summarize_runs(fin, metric, ["noise", "rule"]).assign(rule=lambda d: d["rule"].str.upper())
        s = s.set_index(["noise", "rule"])
        dec, lo, hi = (1, s.lo, s.hi) if metric == "steps" else (2, s.lo.clip(lower=0.0), s.hi.clip(upper=1.0))
        text = [
            f"{m:.{dec}f}" + (f" [{a:.{dec}f}, {b:.{dec}f}]" if np.isfinite(a) else "")
            for m, a, b in zip(s["mean"], lo, hi)
        ]
        out[label] = pd.Series(text, index=s.index)  # shares stay in [0, 1]
    return pd.DataFrame(out).assign(runs=s["n_runs"]).rename_axis(columns="measure")


# ============================================================================ thesis claims of issue 19
# §6.1.7's "the YUV based agent has a higher variance in the steps required during the learning
# phase", declared before the numbers: per run, the SD of the steps over the episodes before the
# greedy final block, YUV against RGB on the same seeds (paired), judged in the learning study's
# "all" condition (every noise component at once, the reconstruction nearest a real camera).
# The SDs are skewed (a run with a few stuck episodes), so the test is a Wilcoxon signed-rank.

ISSUE19_CLAIMS = (
    (
        "yuv_more_variable_learning",
        "better (spread)",
        "learning study, condition 'all': per-run SD of the steps before the final block, YUV vs RGB, paired",
        "Wilcoxon signed-rank, YUV higher",
    ),
)
#: the learning study's condition that judges the spread claim
SPREAD_CONDITION = "all"


def learning_sd(learn: pd.DataFrame) -> pd.DataFrame:
    n = int(learn["episode"].max()) + 1
    early = learn[learn["episode"] < n - blocks.final_block_size(n)]
    return early.groupby(["key", "rule", "run"], sort=False)["steps"].std(ddof=1).rename("sd").reset_index()
