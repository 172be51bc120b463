"""One step of the room for ``n`` drones: kinematics, camera, encoder, then the step rules.

:class:`RoomModel` is what every room training steps through (:class:`visrl.room.env.RoomEnv`,
:mod:`visrl.room.loop`); the emulated drones of :mod:`visrl.flight.drones` override only how a
drone moves and when it looks (:meth:`RoomModel.advance`, :meth:`RoomModel.begin`).
"""

from __future__ import annotations

import numpy as np

from visrl.core.seeding import child_seed, stream_keys
from visrl.core.validation import check_choice
from visrl.room.rules import (
    CORRIDOR_BLUE,
    DRIFT_STREAM,
    Kinematics,
    constants_array,
    goals_mask,
    move_batch,
    observe_batch,
    reward_rules,
    room_motion,
    start_batch,
)
from visrl.scene import tasks as room
from visrl.vision import encoder as vision
from visrl.vision.cameras import KINDS, Camera, make_camera


class RoomModel:
    """The room for ``n`` drones (every method vectorised over them).

    ``camera``: anything with ``counts(x, y, h) -> (n, 3, 2)`` (a :class:`visrl.vision.cameras.Camera`
    through ``counts_trusted``); ``extended``: the option (action 3) exists; ``corridor_blue``: the
    corridor's beacon (other tasks ignore it); ``thresholds``: the encoder's at 800 x 600, scaled with
    the camera's W x H; ``motion``: a :class:`visrl.room.rules.RoomMotion` or its kind (a drifting room
    draws from the streams :meth:`seed_motion` gives its drones); ``reward``, ``reward_fraction``,
    ``reward_visited``: the reward's options in :meth:`step` (:func:`visrl.room.rules.reward_rules`; the
    loop reads each condition's own, :meth:`visrl.room.engine.RoomCondition.reward_rules`).
    """

    def __init__(
        self,
        task,
        camera,
        *,
        extended: bool,
        reward: str = "vision",
        corridor_blue: str = "no_bonus",
        thresholds: vision.Thresholds | None = None,
        motion="drift",
        reward_fraction: str = "raw",
        reward_visited: str = "before",
    ):
        self.reward_rules = reward_rules(reward, reward_fraction, reward_visited)
        check_choice("corridor_blue", corridor_blue, CORRIDOR_BLUE)
        self.motion_params = room_motion(motion)
        self.motion_vector = self.motion_params.vector()
        self.fence = task.fence()
        self.seed_motion([])
        self.task = task
        self.camera = camera
        self.extended = bool(extended)
        self.all_goals = goals_mask(task.goals)
        beacon = task.name == "corridor" and corridor_blue == "no_bonus"
        self.tracked_goals = goals_mask(task.goals + ("blue",)) if beacon else self.all_goals
        self.thresholds = (check_thresholds(thresholds) or vision.Thresholds()).at_size(camera.width, camera.height)
        # a camera's trusted path: step() only sees poses the kinematics produced
        self.trusted_counts = camera.counts_trusted if isinstance(camera, Camera) else camera.counts
        th = self.thresholds
        #: what the compiled rules read: thresholds, the fraction's flags per channel (red, blue), reward constants
        self.rule_thresholds = np.array(
            [th.min_pixels, th.fraction_unit, th.red_visited, th.blue_visited], dtype=np.float64
        )
        self.rule_channels = vision.fraction_flags(task, th)
        self.rule_constants = constants_array()

    def seed_motion(self, streams) -> None:
        """Give drone ``i`` (slot ``i``) the drift stream of its env stream ``streams[i]`` (child
        :data:`visrl.room.rules.DRIFT_STREAM`: the starts' draws stay where they were)."""
        self.drift_keys = stream_keys([child_seed(ss, DRIFT_STREAM) for ss in streams])
        self.drift_counters = np.zeros(len(streams), dtype=np.int64)

    def kinematics(self) -> Kinematics:  # how this room's drones move (rules.move_one reads it)
        k = (self.task.area, room.direction_table(), room.LOOK_AHEAD, room.STEP, self.motion_vector, self.fence)
        return Kinematics(*k, self.drift_keys, self.drift_counters)

    # -- what a drone model overrides ----------------------------------------------------
    def advance(self, runs, x, y, h, actions):
        """Move the drones (``runs``: their slots, None: 0 .. n-1) and take the image the new state is
        encoded from: ``(x2, y2, h2, hit, counts, extra)``, ``extra`` further per-drone outputs."""
        x, y = np.ascontiguousarray(x, dtype=np.float64), np.ascontiguousarray(y, dtype=np.float64)
        h, a = np.ascontiguousarray(h, dtype=np.int64), np.ascontiguousarray(actions, dtype=np.int64)
        runs = np.arange(x.shape[0]) if runs is None else np.ascontiguousarray(runs, dtype=np.int64)
        if self.motion_vector[0] and (runs.size and runs.max() >= self.drift_keys.size):
            raise ValueError(f"motion={self.motion_params.kind!r} needs every drone's stream: call seed_motion first")
        x2, y2, h2, hit = np.empty(x.shape), np.empty(x.shape), np.empty(x.shape, np.int64), np.empty(x.shape, bool)
        move_batch(self.kinematics(), runs, x, y, h, a, x2, y2, h2, hit)
        return x2, y2, h2, hit, np.asarray(self.trusted_counts(x2, y2, h2)), {}

    def compiled_driver(self, n_slots: int, n_episodes: int):
        """``(driver, motion)`` when compiled code can move and look for this model's drones
        (:func:`visrl.room.loop.drive`'s signature), else None (the loop knows the plain model)."""
        return None

    def end_episodes(self, slots, episodes) -> None:  # a model's own per-episode bookkeeping
        pass

    def begin(self, runs, x, y, h):
        """Put the drones at their episode's start pose and take the first image: ``(x, y, h, counts, extra)``."""
        counts = self.camera.counts(np.asarray(x, float), np.asarray(y, float), np.asarray(h, np.int64))
        return x, y, h, np.asarray(counts), {}

    # -- the step ------------------------------------------------------------------------
    def step(self, x, y, h, visited, actions, *, runs=None):
        """One step for ``n`` drones: :meth:`observe_step`'s dict, x, y, h and :meth:`advance`'s extras.
        The poses must be ones :meth:`start` or an earlier step gave (the camera skips its checks)."""
        a = np.asarray(actions, dtype=np.int64)
        x2, y2, h2, hit, counts, extra = self.advance(runs, x, y, h, a)
        out = self.observe_step(counts, np.asarray(visited, dtype=np.int64), a, hit)
        out.update(x=x2, y=y2, h=h2, **extra)
        return out

    def observe_step(self, counts, visited, a, hit) -> dict:
        """The step rules after a move (:func:`visrl.room.rules.observe_one` per drone)."""
        counts = np.ascontiguousarray(counts, dtype=np.int64)
        n = counts.shape[0]
        state = np.empty((n, 6), dtype=np.int64)
        mask, state_mask = np.empty((n, 4), dtype=bool), np.empty((n, 4), dtype=bool)
        visited2, n_new, s = np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64)
        reward, done, option_active = np.empty(n), np.empty(n, dtype=bool), np.empty(n, dtype=bool)
        observe_batch(
            counts,
            self.all_goals,
            self.tracked_goals,
            np.ascontiguousarray(visited, dtype=np.int64),
            np.ascontiguousarray(a, dtype=np.int64),
            np.ascontiguousarray(hit, dtype=bool),
            np.full(n, self.extended),
            np.tile(self.reward_rules, (n, 1)),
            self.rule_thresholds,
            self.rule_channels,
            self.rule_constants,
            (state, mask, state_mask, visited2, n_new, s, reward, done, option_active),
        )
        out = dict(hit=np.asarray(hit, dtype=bool), visited=visited2, new_goals=n_new, reward=reward, terminal=done)
        return out | {"option_active": option_active, **_observation(counts, state, s, mask, state_mask)}

    def start(self, x, y, h, *, runs=None):
        """Observation at episode start (nothing visited, no wall hit), with the ``extra`` outputs of :meth:`begin`."""
        x, y, h, counts, extra = self.begin(runs, x, y, h)
        counts = np.ascontiguousarray(counts, dtype=np.int64)
        n = counts.shape[0]
        state = np.empty((n, 6), dtype=np.int64)
        mask, state_mask, s = np.empty((n, 4), dtype=bool), np.empty((n, 4), dtype=bool), np.empty(n, dtype=np.int64)
        start_batch(
            counts, np.full(n, self.extended), self.rule_thresholds, self.rule_channels, state, mask, state_mask, s
        )
        return {"x": x, "y": y, "h": h, **_observation(counts, state, s, mask, state_mask), **extra}


def _observation(counts, state, s, mask, state_mask) -> dict:  # what start and every step report
    return {"counts": counts, "state": state, "s": s, "columns": state[:, :3], "mask": mask, "state_mask": state_mask}


def check_thresholds(thresholds) -> vision.Thresholds | None:
    if thresholds is not None and not isinstance(thresholds, vision.Thresholds):
        raise ValueError(
            f"thresholds must be None (the simulation's) or a visrl.vision.encoder.Thresholds at 800 x 600; got {thresholds!r}"
        )
    return thresholds


def make_room_camera(task, camera: str, width: int, height: int, fov_deg: float):
    check_choice("camera", camera, KINDS)
    return make_camera(camera, task, width=width, height=height, fov_deg=fov_deg)
