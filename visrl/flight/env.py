"""The room task on one emulated drone, behind the Gymnasium API."""

from __future__ import annotations

import numpy as np

from visrl.core.validation import check_choice
from visrl.flight.drones import EmulatedDrones
from visrl.flight.params import EmulatorParams
from visrl.room.env import RoomEnv
from visrl.room.rules import REWARDS
from visrl.vision.cameras import KINDS


class EmulatedRoomEnv(RoomEnv):
    """The room task on an emulated real drone: noisy motion, noisy camera, delayed perception.

    ## Description
    The drone of :class:`visrl.room.env.RoomEnv` flown as in the thesis' flight test (§7): turns
    and forward moves end a little off, yawing drifts the drone sideways, the camera can be the
    noisy pybullet model, and the state read after an action is the latest vision frame (about
    1 Hz), which may predate the action's end (every part: :mod:`visrl.flight.params`).

    ## Action Space
    As RoomEnv's (extended by default).

    ## Observation Space
    As RoomEnv's, encoded from the frame read.

    ## Reward
    As RoomEnv's, from the frame read after the action, with the wall hit the autopilot reports.

    ## Starting State
    As RoomEnv's, reached with the autopilot's position and heading error; a fresh first frame.

    ## Episode End
    As RoomEnv's, the goals visited judged on the frames read.

    ## Arguments
    ``task``, ``actions``, ``start``, ``reward``, ``params`` (:class:`EmulatorParams`),
    ``camera``/``width``/``height``/``fov_deg`` (clean camera when ``params.camera`` is off),
    ``max_steps``. ``info`` adds ``psi`` (actual heading), ``time`` (flight clock, s),
    ``duration`` of the last action, ``stale`` and ``frame_age``. A copy (pickle) carries
    its drones as they are.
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
        self.params = EmulatorParams() if params is None else params
        super().__init__(task, actions, start, camera, reward, width, height, fov_deg, max_steps)

    def _make_model(self, camera, width, height, fov_deg, reward, motion):
        # the drones are built at the first reset, from its np_random; their arguments checked now
        check_choice("camera", camera, KINDS)
        self.drone_args = dict(reward=check_choice("reward", reward, REWARDS), camera=camera, width=width)
        self.drone_args.update(height=height, fov_deg=fov_deg, actions=self.actions)
        return None

    def _seed_model(self) -> None:
        ss = np.random.SeedSequence(int(self.np_random.integers(2**63)))
        self.model = EmulatedDrones(self.task, [ss], self.params, **self.drone_args)

    def _info(self) -> dict:
        d = self.model  # the pose: the drone's own, not the commanded one
        info = super()._info() | {"x": float(d.x[0]), "y": float(d.y[0]), "heading": int(d.h[0])}
        info |= {"psi": float(d.psi()[0]), "time": float(d.clock[0])}
        for key, kind in (("duration", float), ("stale", bool), ("frame_age", float)):
            info[key] = kind(self._obs.get(key, 0))  # 0 at a start: no action yet
        return info

    def __getstate__(self):
        return self.__dict__.copy()

    def __setstate__(self, state):
        self.__dict__.update(state)
        self.action_space._bind(self)
