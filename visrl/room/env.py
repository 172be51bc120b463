"""Gymnasium environment for the room tasks: one drone stepped through :class:`visrl.room.model.RoomModel`.

The step rules are :mod:`visrl.room.rules`; the batched training loop
(:mod:`visrl.room.loop`) steps the same model, so the two cannot drift apart; a test also
checks that they produce the same trajectories and Q-tables for the same seeds.
"""

from __future__ import annotations

import weakref

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from visrl.core.validation import check_choice, check_int
from visrl.room.frames import room_frame
from visrl.room.model import RoomModel, make_room_camera
from visrl.room.rules import ACTION_SETS, N_ACTIONS, START_MODES
from visrl.scene import tasks as room
from visrl.scene.tasks import heading_radians
from visrl.vision.cameras.pybullet_camera import PybulletCamera
from visrl.vision.encoder import RADIX, state_string

_ONE = np.array([0])  # the env's single drone


def _row(out: dict) -> dict:  # the single drone's values of a RoomModel output
    return {k: v[0] for k, v in out.items()}


class AvailableActions(spaces.Discrete):
    """``Discrete(n)`` whose ``sample()`` (without a mask) draws among the actions available now.

    :class:`RoomEnv` rejects an unavailable action rather than substituting another, so random
    agents, and Gymnasium's ``check_env``, must sample from the current ``info["action_mask"]``.
    """

    def __init__(self, n: int, env: RoomEnv, seed=None):
        super().__init__(n, seed=seed)
        # a weak reference: the space must not keep the env (and its camera) alive, and
        # deep copies of the space share it instead of copying the env
        self._bind(env)

    def _bind(self, env: RoomEnv | None) -> None:
        self._env = None if env is None else weakref.ref(env)

    def __getstate__(self):
        # a weak reference cannot be pickled: the space travels alone and RoomEnv.__setstate__
        # (or whoever owns the copy) binds it again
        state = self.__dict__.copy()
        state["_env"] = None
        return state

    def sample(self, mask=None, probability=None):
        env = None if self._env is None else self._env()
        if mask is None and probability is None and env is not None:
            mask = env.available_actions()
        return super().sample(mask=mask, probability=probability)


class RoomEnv(gym.Env):
    """A drone in the thesis' room learns to reach coloured markers from its camera's view.

    ## Description
    A quadcopter hovers 1 m above the floor of an 8 m x 8 m room (or a T-shaped corridor)
    and sees coloured A2 markers on the walls through a forward pinhole camera, reduced to a
    tiny state. Tasks: ``"one_goal"`` (red marker on the South wall), ``"two_goal"`` (red on
    the West wall, blue on the East wall; visit both, any order) and ``"corridor"`` (red goal
    round the corner of a T, a blue beacon rewarded as a goal but without a visit bonus).

    ## Action Space
    ``Discrete(3)`` (``actions="primitive"``) or ``Discrete(4)`` (``"extended"``), docs/method.md
    §6.3: 0 forward 0.5 m, 1 left 22.5 deg, 2 right 22.5 deg, 3 the option "turn right until a
    goal is seen" (``info["option_active"]`` while it runs). Stepping an action that
    ``info["action_mask"]`` (int8) does not mark raises ``ValueError``;
    ``action_space.sample()`` draws among the available ones (:class:`AvailableActions`).

    ## Observation Space
    ``MultiDiscrete([3, 3, 3, 5, 4, 2])``: ``(l, c, r, f, g, h)``, column values (0 nothing,
    1 red, 2 blue) of the left, centre and right thirds, colour fraction f (0-4), goals
    visited g (0 none, 1 red, 2 blue, 3 both), hit-wall h (0/1); ``info["state"]`` is the
    thesis' string ``"l,c,r;f;g;h"``.

    ## Reward
    docs/method.md §6.4 (``reward="flat"``: -15 base for every action; ``"flat_all"``: and no vision
    terms; ``reward_fraction="state"``: cf floored as the state's f; ``reward_visited="after"``: the
    vision terms read the goals visited after the step) and §6.5 (the corridor).

    ## Starting State
    ``start="fixed"``: the task's fixed start (room centre facing North; corridor (0, -3)
    facing South); ``"random"``: a lattice start drawn from the env's ``np_random``
    (:func:`visrl.scene.tasks.random_starts`); ``reset(options={"pose": (x, y, heading_index)})``.

    ## Episode End
    Terminated when every goal of the task is visited (docs/method.md §6.6); truncated after
    ``max_steps`` steps.

    ## Arguments
    ``task``, ``actions``, ``start``, ``camera`` (``"raycast"`` exact per-column ray caster
    or ``"pybullet"`` TinyRenderer + RGB rule), ``reward``, ``width``, ``height``,
    ``fov_deg`` (horizontal), ``max_steps``, ``motion`` (``"drift"``: each turn drifts the
    drone outwards, drawn from a child of the env's ``np_random`` seed; ``"exact"``; or a
    :class:`visrl.room.rules.RoomMotion`), ``render_mode`` (None or ``"rgb_array"``: the
    frames of :mod:`visrl.room.frames`, a pybullet view of ``render_width`` x
    ``render_height`` beside the top-down map), ``render_width``, ``render_height``,
    ``reward_fraction``, ``reward_visited`` (the reward's readings, above).

    ## Pickling and vector envs
    A RoomEnv pickles (and deep-copies) with its episode state and random generators; the
    cameras are rebuilt from the constructor's arguments, so the copy continues exactly as
    the original would (what ``gymnasium.vector.AsyncVectorEnv`` needs).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(
        self,
        task: str = "one_goal",
        actions: str = "primitive",
        start: str = "fixed",
        camera: str = "raycast",
        reward: str = "vision",
        width: int = 800,
        height: int = 600,
        fov_deg: float = 90.0,
        max_steps: int = 5000,
        render_mode: str | None = None,
        render_width: int = 240,
        render_height: int = 180,
        motion="drift",
        reward_fraction: str = "raw",
        reward_visited: str = "before",
    ):
        # the constructor's arguments: __setstate__ rebuilds the cameras from them
        self._init_kwargs = {k: v for k, v in locals().items() if k not in ("self", "__class__")}
        check_choice("render_mode", render_mode, [None, *self.metadata["render_modes"]])
        check_int("render_width", render_width, min_value=3)
        check_int("render_height", render_height, min_value=8)
        check_choice("actions", actions, ACTION_SETS)
        check_choice("start", start, START_MODES)
        check_int("max_steps", max_steps, min_value=1)
        # task, camera (with width, height, fov_deg) and the reward's options are validated where they
        # enter: get_task, make_room_camera and the camera, RoomModel
        self.reward_options = {"reward_fraction": reward_fraction, "reward_visited": reward_visited}
        self.render_mode = render_mode
        self._render_camera = None
        self._trail: list[tuple[float, float]] = []
        self._last_action = None
        self.task = room.get_task(task)
        self.task_name, self.actions, self.start, self.max_steps = self.task.name, actions, start, max_steps
        self.model = self._make_model(camera, width, height, fov_deg, reward, motion)
        self._motion_rng = None  # the np_random the model's streams were derived from
        self.n_actions = N_ACTIONS[actions]
        self.action_space = AvailableActions(self.n_actions, self)
        self.observation_space = spaces.MultiDiscrete(np.array(RADIX, dtype=np.int64))
        self._pose = None
        self._done = True

    def _make_model(self, camera, width, height, fov_deg, reward, motion):
        cam = make_room_camera(self.task, camera, width, height, fov_deg)
        extended = self.actions == "extended"
        return RoomModel(self.task, cam, extended=extended, reward=reward, motion=motion, **self.reward_options)

    def _seed_model(self) -> None:
        """A new ``np_random`` (a seed, or the first reset): the drift stream from its seed (kept across episodes)."""
        self.model.seed_motion([self.np_random.bit_generator.seed_seq])

    def available_actions(self) -> np.ndarray | None:
        """The current action mask (int8, as ``info["action_mask"]``); None before reset."""
        return None if self._pose is None else self._obs["mask"][: self.n_actions].astype(np.int8)

    def _info(self) -> dict:
        return {
            "action_mask": self.available_actions(),
            "option_active": bool(self._obs["option_active"]),
            "x": float(self._pose[0]),
            "y": float(self._pose[1]),
            "heading": int(self._pose[2]),
            "state": state_string(self._obs["state"]),
            "state_index": int(self._obs["s"]),
            "goals_visited": int(self._obs["visited"]),
            "hit_wall": bool(self._obs["hit"]),
            "counts": self._obs["counts"].copy(),
            "steps": int(self._steps),
        }

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if self._motion_rng is not self.np_random:
            self._seed_model()
            self._motion_rng = self.np_random
        if options is not None and "pose" in options:
            x, y, h = options["pose"]
            check_int("options['pose'] heading", h, min_value=0, max_value=15)
            room.check_pose(self.task, float(x), float(y))
        elif self.start == "fixed":
            x, y, h = self.task.fixed_start
        else:  # one lattice start drawn from the env's generator
            x, y, h = (np.asarray(v).ravel()[0] for v in room.random_starts(self.task, self.np_random, 1))
        self._pose = pose = (float(x), float(y), int(h))
        out = self.model.start(np.array([pose[0]]), np.array([pose[1]]), np.array([pose[2]]), runs=_ONE)
        self._obs = {"visited": 0, "hit": False, "option_active": False, **_row(out)}
        self._steps = 0
        self._done = False
        self._trail, self._last_action = [pose[:2]], None  # for render()
        return self._obs["state"].copy(), self._info()

    @property
    def state_mask(self) -> np.ndarray:
        """Actions available in the current state as such (bool): the set Q-learning maximises over."""
        return self._obs["state_mask"][: self.n_actions].copy()

    def close(self):
        """Release the cameras (pybullet clients); the ray caster holds nothing."""
        for cam in (getattr(self.model, "camera", None), getattr(self, "_render_camera", None)):
            if hasattr(cam, "close"):
                cam.close()
        self._render_camera = None

    def render(self):
        """The current frame (``render_mode="rgb_array"``), None without a render mode; RuntimeError before reset."""
        if self.render_mode is None:
            return None
        if self._pose is None:
            raise RuntimeError("render() needs a pose: call reset() first")
        if self._render_camera is None:
            k = self._init_kwargs
            self._render_camera = PybulletCamera(
                self.task, width=k["render_width"], height=k["render_height"], fov_deg=k["fov_deg"]
            )
        cam = self._render_camera
        x, y, h = self._pose
        theta = float(heading_radians(h))
        rgb = cam.render(x, y, heading_rad=theta)[0]
        marks = dict(state=state_string(self._obs["state"]), trail=self._trail, action=self._last_action)
        return room_frame(
            self.task,
            x,
            y,
            theta,
            rgb,
            **marks,
            step=self._steps,
            hit=self._obs["hit"],
            rule=cam.rule,
            rgb_threshold=cam.rgb_threshold,
        )

    def __getstate__(self):  # everything but the cameras (pybullet clients): see the class docstring
        state = self.__dict__.copy()
        state["_drift"] = (self.model.drift_keys, self.model.drift_counters)
        state.pop("model", None)
        state["_render_camera"] = None
        return state

    def __setstate__(self, state):
        # a fresh env of the same arguments rebuilds the model and its camera; the pickled
        # attributes (episode state, random generators, spaces, spec) then replace its own
        fresh = type(self)(**state["_init_kwargs"])
        self.__dict__.update(fresh.__dict__)
        self.__dict__.update(state)
        self.model.drift_keys, self.model.drift_counters = self.__dict__.pop("_drift")
        self.action_space._bind(self)

    def step(self, action):
        if self._done:
            raise RuntimeError("step() called on a finished episode; call reset() first")
        # np.bool_ is no np.integer, but bool is an int
        if isinstance(action, bool) or not isinstance(action, (int, np.integer)) or not 0 <= action < self.n_actions:
            raise ValueError(f"action must be one of {list(range(self.n_actions))}; got {action!r}")
        a = int(action)
        if not self._obs["mask"][a]:
            allowed = [i for i in range(self.n_actions) if self._obs["mask"][i]]
            why = "the option is running" if self._obs["option_active"] else "the option needs every column to be 0"
            raise ValueError(f"action must be one of the available actions {allowed} ({why}); got {a}")
        x, y, h = self._pose
        visited = np.array([self._obs["visited"]])
        out = self.model.step(np.array([x]), np.array([y]), np.array([h]), visited, np.array([a]), runs=_ONE)
        self._pose = (float(out["x"][0]), float(out["y"][0]), int(out["h"][0]))
        self._obs = _row(out)
        self._steps += 1
        self._trail.append(self._pose[:2])  # for render()
        self._last_action = a
        terminated = bool(out["terminal"][0])
        truncated = (not terminated) and self._steps >= self.max_steps
        self._done = terminated or truncated
        return self._obs["state"].copy(), float(out["reward"][0]), terminated, truncated, self._info()
