"""Notebook 07, readings without a hypothesis: every reading of a docs/method.md Reconstruction paragraph
that no gap hypothesis measures, in one declared table (:data:`READINGS`), each row measured the same way
by :func:`measure_readings` (the default and the alternative from the same seeds)."""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cache

import numpy as np
import pandas as pd

from visrl.analysis import blocks
from visrl.analysis.options import outlier_shares, outlier_table
from visrl.chapters.ch07_deviations import motion_params, table1_per_run
from visrl.core.progress import progress_bar
from visrl.core.seeding import make_rng
from visrl.core.stats import mean_ci
from visrl.core.validation import check_choice
from visrl.flight.emulator import fly
from visrl.flight.params import YAW_DRIFT_SIGMA_M
from visrl.gridworld.engine import Condition, run_conditions
from visrl.gridworld.measures import steps_to_final
from visrl.gridworld.world import GridWorldParams
from visrl.learning.schedule import TASK_EPISODES
from visrl.room.autopilot import AutopilotParams, fly_mission
from visrl.room.controllers import RolloutParams, rollout
from visrl.room.engine import RoomCondition, train
from visrl.room.loop import run_streams
from visrl.scene.tasks import get_task, random_starts
from visrl.vision.cameras import make_camera
from visrl.vision.encoder import Thresholds, third_counts
from visrl.vision.noise import jpeg_round_trip
from visrl.vision.noisy_camera import detection_poses

#: What a study's keywords go to: "gridworld" GridWorldParams or the engine's Options (method, ties), 9 x 9,
#: two goals, vision agent; "room" RoomCondition (random start) or train's thresholds, "markers" {colour:
#: Marker fields} for the camera's task; "emulator" the motion parts of :func:`motion_params` ({part: fields});
#: "autopilot" AutopilotParams; "controller" RolloutParams and "task" (default two goals); "frames" the
#: pybullet frames of notebook 05's poses at 800 x 600, with "jpeg_quality" (None: lossless); "analysis" the
#: keywords of the row's measure, on another row's default runs.
READING_STUDIES = ("gridworld", "room", "emulator", "autopilot", "frames", "analysis", "controller")
READING_METRICS = {
    "sum_of_steps": "training steps, sum per run",
    "truncated": "share of training episodes at the step limit",
    "mission_s": "autopilot one-goal mission time [s]",
    "red_pixels": "red-rule pixels per frame",
    "steps_to_final": "steps to final performance per run",
    "outlier_share": "share of final-block episodes that are outliers",
    "looped": "share of controller episodes that loop",
}


@dataclass(frozen=True)
class Reading:
    """One reading of a docs/method.md Reconstruction paragraph: the study it changes and the keywords of the
    default and of the alternative (added to the default's); ``alternative=None``: not measured, ``note`` says why.
    ``metric``: the row's second measure (:data:`READING_METRICS`); ``on``: the row whose default runs an
    analysis-only reading re-reads."""

    id: str
    section: str
    study: str
    default: dict
    alternative: dict | None
    metric: str = "sum_of_steps"
    on: str = ""
    note: str = ""

    def __post_init__(self):
        check_choice("study", self.study, READING_STUDIES)
        check_choice("metric", self.metric, ("", *READING_METRICS))
        if (self.alternative is None) != self.note.startswith("not measured"):
            raise ValueError(f"note must start with 'not measured' exactly when alternative is None; got {self.note!r}")
        if (self.study == "analysis") != bool(self.on):
            raise ValueError(f"on must name a trained row exactly for study 'analysis'; got on={self.on!r}")


_NO_OPTION = "not measured: no option for the {} yet"
#: (b) of docs/method.md §10.2 as far as it is derived: the position error at the hold jitter alone, no yaw drift
_NO_DRIFT = {"position": {"sigma_m": YAW_DRIFT_SIGMA_M}, "yaw_drift": {"drift_m": 0.0}}
_WEST = {"centre": (-4.0, 3.0), "normal": (1.0, 0.0)}  # the corridor crossbar's West wall, facing East
READINGS = (
    Reading("base_grid", "§2.1", "gridworld", {}, {"show_base": True}),
    Reading("wall_masked", "§2.2", "gridworld", {}, {"wall": "masked"}),
    Reading("view_before_move", "§2.5", "gridworld", {}, {"reward_view": "before"}),
    Reading("marker_eye_level", "§3.2", "room", {}, {"markers": {"red": {"z": 1.5}}}),
    Reading("marker_landscape", "§3.2", "room", {}, {"markers": {"red": {"width": 0.60, "height": 0.42}}}),
    Reading("corridor_goal_west", "§3.3", "room", {"task": "corridor"}, {"markers": {"red": _WEST}}),
    Reading("corridor_beacon_far", "§3.3", "room", {"task": "corridor"}, {"markers": {"blue": _WEST}}),
    Reading("jpeg_frames", "§4.2", "frames", {"jpeg_quality": None}, {"jpeg_quality": 75}, "red_pixels"),
    Reading("column_any_pixel", "§5.3", "room", {}, {"thresholds": {"min_pixels": 0.0}}),
    Reading("fraction_colours", "§5.4", "room", {"task": "corridor"}, {"thresholds": {"fraction": "columns"}}),
    Reading("sarsa", "§6.1", "gridworld", {}, {"method": "sarsa"}, note="the room's loop has no SARSA"),
    Reading("fraction_scale", "§6.4", "room", {}, {"reward_fraction": "state"}),
    Reading("term3_visited", "§6.4", "room", {}, {"reward_visited": "after"}),
    Reading("flat_everything", "§6.5", "room", {"reward": "flat"}, {"reward": "flat_all"}),
    Reading("room_step_limit", "§6.6", "room", {}, {"max_steps": 500}, "truncated"),
    Reading("controller_goal", "§7.1", "controller", {}, {"goal_columns": "any"}, "looped"),
    Reading("autopilot_limits", "§7.3", "autopilot", {}, {"max_speed": 1.0, "max_yaw_rate_deg": 60.0}, "mission_s"),
    Reading("final_block_50", "§8.2", "analysis", {"block": 20}, {"block": 50}, "steps_to_final", on="base_grid"),
    Reading(
        "outlier_step_limit", "§8.4", "analysis", {}, {"outlier": "step_limit"}, "outlier_share", "column_any_pixel"
    ),
    Reading("room_fixed_start", "§8.4", "room", {}, {"start": "fixed"}),
    Reading("motion_no_drift", "§10.2", "emulator", {}, _NO_DRIFT),
)


@cache
def _detection_frames() -> tuple[np.ndarray, ...]:
    """Notebook 05's detection poses rendered by pybullet at the thesis' simulated 800 x 600 (§4.2), once."""
    task = get_task("one_goal")
    cam = make_camera("pybullet", task, width=800, height=600)
    poses = [p for ps in detection_poses(task).values() for p in ps]
    return tuple(np.ascontiguousarray(cam.render(x, y, h)[0], dtype=np.uint8) for x, y, h in poses)


def _reading_runs(study: str, kw: dict, n_runs: int, seed: int, key: int, grid_episodes: int, scale: float, width: int):
    """Per run (per pose for "frames") the study's measures under ``kw``, and the training's frame."""
    kw, height = dict(kw), width * 3 // 4
    if study == "gridworld":
        opts = {k: kw.pop(k) for k in ("method", "ties") if k in kw}
        cond = Condition(str(key), GridWorldParams(**kw), n_episodes=grid_episodes, seed_key=key)
        frame = run_conditions([cond], n_runs, seed, **opts).frame
    elif study == "autopilot":
        return pd.DataFrame(
            {"run": [0], "mission_s": [fly_mission("one_goal", AutopilotParams(**kw)).time_to_goal]}
        ), None
    elif study == "controller":  # per run the task's episodes flown from the run's own random starts, no learning
        task = get_task(kw.pop("task", "two_goal"))
        n = max(10, round(TASK_EPISODES[task.name] * scale))
        _, env_ss = run_streams(seed, n_runs, [key])  # run i's starts from its env stream, both readings
        starts = [random_starts(task, make_rng(s), n) for s in env_ss]
        res = rollout(task, *map(np.concatenate, zip(*starts)), RolloutParams(width=width, height=height, **kw))
        ep = pd.DataFrame({"run": np.repeat(np.arange(n_runs), n), "looped": res["looped"]})
        ep["steps_to_goal"] = np.where(res["looped"], np.nan, res["steps"])  # the thesis' mean: loops left out
        return ep.groupby("run", as_index=False)[["steps_to_goal", "looped"]].mean(), None
    elif study == "frames":
        red, q = [], kw["jpeg_quality"]
        for rgb in _detection_frames():
            rgb = rgb if q is None else jpeg_round_trip(rgb, q)  # the noise model's own JPEG step
            red.append(int(third_counts(rgb, "rgb")[:, 0].sum()))
        return pd.DataFrame({"run": range(len(red)), "red_pixels": red}), None
    elif study == "emulator":
        params = motion_params(1.0)
        params = replace(params, **{part: replace(getattr(params, part), **f) for part, f in kw.items()})
        c = RoomCondition(start="random", n_episodes=max(10, round(TASK_EPISODES["one_goal"] * scale)), seed_key=key)
        frame = fly(n_runs, seed, c, params=params, width=width, height=height).frame
    else:
        markers, thresholds = kw.pop("markers", {}), Thresholds(**kw.pop("thresholds", {}))

        def camera(task, w, h, fov):  # the task's markers with the reading's fields (the room itself unchanged)
            t = replace(task, markers=tuple(replace(m, **markers.get(m.colour, {})) for m in task.markers))
            return make_camera("raycast", t, width=w, height=h, fov_deg=fov)

        n = max(10, round(TASK_EPISODES[kw.get("task", "one_goal")] * scale))  # as the room ablation's (gap 4)
        c = RoomCondition(**{"start": "random", **kw}, n_episodes=n, seed_key=key)
        frame = train([c], n_runs, seed, width=width, height=height, thresholds=thresholds, camera_factory=camera).frame
    return table1_per_run(frame), frame


def _reread(frame: pd.DataFrame, kw: dict) -> pd.DataFrame:
    """An analysis-only reading's measure on trained runs: steps to final performance with blocks of
    ``kw["block"]`` episodes, or the share of outliers (Tukey's pooled fence, or the step limit)."""
    if "block" in kw:
        return steps_to_final(frame, block=kw["block"])[["run", "steps_to_final"]]
    fin = blocks.final_block(frame, by=["run"])
    if kw.get("outlier", "tukey") == "tukey":
        return outlier_shares(fin, ("task",), fences=outlier_table(fin, ("task",)))[0][["run", "outlier_share"]]
    return fin.assign(outlier_share=1.0 - fin["success"]).groupby("run")["outlier_share"].mean().reset_index()


def measure_readings(
    n_runs: int, seed: int = 0, *, grid_episodes: int = 500, episodes_scale: float = 1.0, width: int = 800,
    readings=READINGS,
) -> pd.DataFrame:  # fmt: skip
    """Each reading's default and alternative trained from the same seeds (paired: run i of both draws from
    the same SeedSequence child): per run the alternative minus the default of the final-block mean steps
    and of the row's metric, their mean with a 95 % t interval over the paired runs (poses for "frames").
    Analysis-only rows re-read the default runs of the row named in ``on`` (no new training)."""
    trained, rows = {}, []
    bar = progress_bar(len(readings), "readings", "readings")
    for i, r in enumerate(readings):
        bar.update(1)
        row = {"id": r.id, "section": r.section, "study": r.study, "note": r.note}
        row["alternative"] = "-" if r.alternative is None else ", ".join(f"{k}={v}" for k, v in r.alternative.items())
        if r.alternative is None:
            rows.append(row)
            continue
        pair = []
        for kw in (r.default, {**r.default, **r.alternative}):
            if r.study == "analysis":
                pair.append(_reread(trained[r.on], kw))
                continue
            per_run, frame = _reading_runs(r.study, kw, n_runs, seed, 1200 + i, grid_episodes, episodes_scale, width)
            trained.setdefault(r.id, frame)
            pair.append(per_run)
        both = pair[0].merge(pair[1], on="run", suffixes=("_default", "_alt"))
        row["n_runs"] = len(both)
        for name, col in (("steps", "steps_to_goal"), ("metric", r.metric)):
            if f"{col}_default" in both:
                d = both[f"{col}_alt"] - both[f"{col}_default"]
                row[f"{name}_default"] = both[f"{col}_default"].mean()
                row[f"{name}_diff"], row[f"{name}_lo"], row[f"{name}_hi"] = mean_ci(d)
        row["metric"] = READING_METRICS.get(r.metric, "")
        rows.append(row)
    bar.close()
    columns = ["id", "section", "study", "alternative", "n_runs", "steps_default", "steps_diff", "steps_lo"]
    columns += ["steps_hi", "metric", "metric_default", "metric_diff", "metric_lo", "metric_hi", "note"]
    return pd.DataFrame(rows).reindex(columns=columns)
