"""The room task on one emulated drone, behind the Gymnasium API."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from visrl.core.validation import check_choice, check_int
from visrl.flight.drones import EmulatedDrones
from visrl.flight.params import EmulatorParams
from visrl.room.env import set_room_spaces
from visrl.room.model import start_pose
from visrl.room.rules import ACTION_SETS, REWARDS, START_MODES
from visrl.scene import tasks as room

_ONE = np.array([0])  # the env's single drone


class EmulatedRoomEnv(gym.Env):
    """The room task on an emulated real drone: noisy motion, noisy camera, delayed perception.

    ## Description
    The drone of :class:`visrl.room.env.RoomEnv` (same room, markers, state, reward) but
    flown as in the thesis' flight test (thesis §7): turns end a few degrees off,
    forward moves a few centimetres off, yawing drifts the drone sideways (an optional
    tether adds to it), the camera can be the noisy pybullet model, and the state read
    after an action is the latest vision frame (about 1 Hz), which may have been captured
    before the action ended. See :mod:`visrl.flight.params` for every part and its default.

    ## Action Space
    ``Discrete(3)`` or ``Discrete(4)`` as RoomEnv: 0 forward 0.5 m, 1 left 22.5 deg, 2 right
    22.5 deg, 3 option (turn right until a goal is seen; only while every column is 0).

    ## Observation Space
    ``MultiDiscrete([3, 3, 3, 5, 4, 2])``: ``(l, c, r, f, g, h)`` encoded from the frame read.

    ## Reward
    As RoomEnv (thesis §4), computed from the frame read after the action (what the
    real agent saw), with the wall hit reported by the autopilot.

    ## Starting State
    Fixed start (default) or random lattice start, each reached with the autopilot's
    position and heading error; the first state is a fresh frame.

    ## Episode End
    Terminated when every goal is visited (in the frames read); truncated after
    ``max_steps`` steps.

    ## Arguments
    ``task``, ``actions``, ``start``, ``reward``, ``params`` (:class:`EmulatorParams`),
    ``camera``/``width``/``height``/``fov_deg`` (clean camera when ``params.camera`` is off),
    ``max_steps``. ``info``: the pose (x, y, psi, nominal heading), ``time`` (flight clock, s),
    ``duration`` of the last action, ``stale``, ``frame_age``, ``action_mask``, ``goals_visited``.
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        task: str = "one_goal",
        actions: str = "extended",
        start: str = "fixed",
        reward: str = "vision",
        params: EmulatorParams | None = None,
        camera: str = "raycast",
        width: int = 800,
        height: int = 600,
        fov_deg: float = 90.0,
        max_steps: int = 5000,
    ):
        check_choice("task", task, room.TASK_NAMES)
        check_choice("actions", actions, ACTION_SETS)
        check_choice("start", start, START_MODES)
        check_choice("reward", reward, REWARDS)
        check_int("max_steps", max_steps, min_value=1)
        self.task_name, self.actions, self.start_mode, self.reward_kind = task, actions, start, reward
        self.params = EmulatorParams() if params is None else params
        self.cam_args = dict(camera=camera, width=width, height=height, fov_deg=fov_deg)
        self.max_steps = max_steps
        set_room_spaces(self, actions)
        self._drones = None
        self._done = True

    def available_actions(self) -> np.ndarray | None:
        """The current action mask (int8, as ``info["action_mask"]``); None before reset."""
        return None if self._drones is None else self._mask(self._m)

    def _mask(self, m):
        return np.asarray(m[: self.n_actions], dtype=np.int8)

    def _info(self):
        d = self._drones
        return {
            "x": float(d.x[0]),
            "y": float(d.y[0]),
            "psi": float(d.psi(np.array([0]))[0]),
            "heading": int(d.h[0]),
            "time": float(d.clock[0]),
            "action_mask": self._mask(self._m),
            "goals_visited": int(self._visited),
            "steps": self._steps,
            "option_active": bool(self._opt),
            **self._last,
        }

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if self._drones is None or seed is not None:
            ss = np.random.SeedSequence(int(self.np_random.integers(2**63)))
            self._drones = EmulatedDrones(
                self.task_name, [ss], self.params, actions=self.actions, reward=self.reward_kind, **self.cam_args
            )
        task = self._drones.task
        x, y, h = start_pose(task, self.start_mode, self.np_random)
        out = self._drones.start(np.array([x]), np.array([y]), np.array([h]), runs=_ONE)
        self._visited, self._steps, self._opt, self._done = 0, 0, False, False
        self._m = out["mask"][0]
        self._last = {"duration": 0.0, "stale": False, "frame_age": 0.0}
        return out["state"][0].astype(np.int64), self._info()

    def step(self, action):
        if self._done:
            raise ValueError("step called on a finished episode; call reset first")
        if not self.action_space.contains(action):
            raise ValueError(f"action must be an integer in 0..{self.n_actions - 1}; got {action!r}")
        if not self._m[int(action)]:
            allowed = np.flatnonzero(self._mask(self._m)).tolist()
            raise ValueError(f"action must be one of the available actions {allowed}; got {action!r}")
        d = self._drones
        out = d.step(d.x[_ONE], d.y[_ONE], d.h[_ONE], np.array([self._visited]), np.array([int(action)]), runs=_ONE)
        self._visited = int(out["visited"][0])
        self._steps += 1
        self._opt = bool(out["option_active"][0])
        self._m = out["mask"][0]
        self._last = {k: kind(out[k][0]) for k, kind in (("duration", float), ("stale", bool), ("frame_age", float))}
        terminated = bool(out["terminal"][0])
        truncated = not terminated and self._steps >= self.max_steps
        self._done = terminated or truncated
        return out["state"][0].astype(np.int64), float(out["reward"][0]), terminated, truncated, self._info()
