"""Gymnasium environment for the room tasks, and the step rules it shares with the engine.

The rules of SPEC section 4 live here once, as functions vectorised over drones:

- :func:`room_reward`: the reward with all its terms (base -10/-20/-15, wall hit -100, the
  vision terms computed with the goals visited *before* the step, +100 per new goal), the
  ``"flat"`` penalty variant and the corridor variant;
- :func:`update_goals`: the goals-visited update (bit 1 red, bit 2 blue; only the task's
  goals count, so the corridor's blue beacon is never "visited");
- :class:`RoomModel`: one step of kinematics + camera + encoder + reward for ``n`` drones.

:class:`RoomEnv` (one drone, Gymnasium API) and :mod:`visrl.room.engine` (many runs at
once) both call :class:`RoomModel`, so the two cannot drift apart; a test also checks that
they produce the same trajectories and Q-tables for the same seeds.

Interpretation choices (the SPEC leaves them open; each is a documented rule, not a tune):

- "Sees" and ``cf`` in the reward refer to the image *after* the action (the image the new
  state is encoded from), and "seeing" a colour means some column has that value.
- The ``"flat"`` variant replaces only the base term (every action -15); the wall-hit
  -100, the vision terms and the +100 stay.
- The base term's "goal colour it still needs" is any of the task's goals not yet visited
  (two goals: nothing visited -> either colour; red visited -> blue; blue visited -> red;
  one goal and corridor: red).
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from visrl.core.validation import check_choice, check_int, check_range

TASKS = ("one_goal", "two_goal", "corridor")
ACTION_SETS = ("primitive", "extended")
START_MODES = ("fixed", "random")
CAMERAS = ("raycast", "pybullet")
REWARDS = ("vision", "flat")

FORWARD, LEFT, RIGHT, OPTION = 0, 1, 2, 3
ACTION_NAMES = ("forward", "left", "right", "option")
N_ACTIONS = {"primitive": 3, "extended": 4}
RED_BIT, BLUE_BIT = 1, 2
COLOUR_BITS = {"red": RED_BIT, "blue": BLUE_BIT}
#: mixed radix of the state tuple (l, c, r, f, g, h); 3*3*3*5*4*2 = 1080 states
STATE_NVEC = (3, 3, 3, 5, 4, 2)
N_STATES = int(np.prod(STATE_NVEC))
#: heading change of each action (forward, left, right, option = one right turn)
_HEADING_TURN = np.array([0, -1, 1, 1], dtype=np.int64)


@dataclass(frozen=True)
class RewardConstants:
    """The reward constants of SPEC section 4 (original code's final form)."""

    forward_needed: float = -10.0
    """forward while seeing a goal colour still needed"""
    forward_other: float = -20.0
    """forward otherwise"""
    turn: float = -15.0
    """every turn (left, right, option step); also every action under the flat penalty"""
    wall_hit: float = -100.0
    """a refused forward move replaces the base term"""
    fraction_gain: float = 2.0
    """weight of cf (raw pixel count / fraction unit) in the vision terms"""
    visited_seen: float = 10.0
    """constant of the penalty for looking at an already visited goal"""
    new_goal: float = 100.0
    """bonus per newly visited goal"""


REWARD_CONSTANTS = RewardConstants()


def goals_mask(goals) -> int:
    """Bit mask of a task's goal colours (red 1, blue 2)."""
    return int(sum(COLOUR_BITS[c] for c in goals))


def room_reward(
    goals,
    visited_before,
    forward,
    hit,
    seen_red,
    seen_blue,
    cf_red,
    cf_blue,
    new_goals,
    *,
    penalty: str = "vision",
    corridor: bool = False,
    constants: RewardConstants = REWARD_CONSTANTS,
) -> np.ndarray:
    """Reward of SPEC section 4 for ``n`` drones (all arguments arrays of shape (n,)).

    Parameters
    ----------
    goals:
        The task's goal colours, e.g. ``("red", "blue")``.
    visited_before:
        Goals-visited bits (red 1, blue 2) before the step.
    forward, hit:
        Whether the action was a forward move, and whether it was refused (wall hit).
    seen_red, seen_blue:
        Whether some column of the new image has that colour's value.
    cf_red, cf_blue:
        Raw total pixel count of the colour in the new image / fraction unit (not floored).
    new_goals:
        Number of goals visited for the first time on this step.
    penalty:
        ``"vision"`` (-10/-20 forward, -15 turn) or ``"flat"`` (-15 for every action), or a
        bool array (True = flat) so one batch can mix both variants.
    corridor:
        Corridor variant: the vision term is just ``+2 cf_red`` (the beacon earns nothing).
    """
    k = constants
    g = np.asarray(visited_before, dtype=np.int64)
    if isinstance(penalty, str):
        check_choice("penalty", penalty, REWARDS)
        flat = np.asarray(penalty == "flat")
    else:
        flat = np.asarray(penalty, dtype=bool)  # broadcasts against the other arrays below
    forward = np.asarray(forward, dtype=bool)
    seen = {"red": np.asarray(seen_red, dtype=bool), "blue": np.asarray(seen_blue, dtype=bool)}
    cf = {"red": np.asarray(cf_red, dtype=np.float64), "blue": np.asarray(cf_blue, dtype=np.float64)}

    needed_seen = np.zeros(g.shape, dtype=bool)
    for c in goals:
        needed_seen |= seen[c] & ((g & COLOUR_BITS[c]) == 0)
    base = np.where(forward & ~flat, np.where(needed_seen, k.forward_needed, k.forward_other), k.turn)
    base = np.where(np.asarray(hit, dtype=bool), k.wall_hit, base)

    if corridor:
        vision = k.fraction_gain * cf["red"]
    else:
        vision = np.zeros(g.shape)
        for c in goals:
            done = (g & COLOUR_BITS[c]) != 0
            # a goal still needed attracts; a visited goal in view repels (turn away from it)
            vision += np.where(done, -np.where(seen[c], k.fraction_gain * cf[c] + k.visited_seen, 0.0), k.fraction_gain * cf[c])
    return base + vision + k.new_goal * np.asarray(new_goals, dtype=np.float64)


def update_goals(goals, visited_before, red_now, blue_now) -> tuple[np.ndarray, np.ndarray]:
    """Goals-visited update: ``(visited_after, number of new goals)``.

    Only the task's goals count (the corridor's blue beacon never sets the blue bit).
    """
    g = np.asarray(visited_before, dtype=np.int64)
    now = np.zeros(g.shape, dtype=np.int64)
    if "red" in goals:
        now |= np.where(np.asarray(red_now, dtype=bool), RED_BIT, 0)
    if "blue" in goals:
        now |= np.where(np.asarray(blue_now, dtype=bool), BLUE_BIT, 0)
    new = now & ~g
    n_new = (new & RED_BIT != 0).astype(np.int64) + (new & BLUE_BIT != 0).astype(np.int64)
    return g | now, n_new


def action_masks(columns, extended, option_active=None) -> np.ndarray:
    """(n, 4) availability: forward/left/right always, the option only when every column is 0.

    With ``option_active`` the running option is the only choice. This is the mask an agent
    chooses with; :func:`state_masks` (no commitment) is the one Q-learning maximises over.
    """
    columns = np.asarray(columns)
    n = columns.shape[0]
    mask = np.ones((n, 4), dtype=bool)
    mask[:, OPTION] = np.asarray(extended, dtype=bool) & np.all(columns == 0, axis=1)
    if option_active is not None:
        active = np.asarray(option_active, dtype=bool)
        mask[active] = (False, False, False, True)
    return mask


def state_masks(columns, extended) -> np.ndarray:
    """Actions available in a state as such (for the Q-learning max over s')."""
    return action_masks(columns, extended)


class RoomModel:
    """One step of the room for ``n`` drones: kinematics, camera, encoder, reward, goals.

    Both :class:`RoomEnv` and :mod:`visrl.room.engine` use it. All methods are vectorised.

    Parameters
    ----------
    task:
        A :class:`visrl.room.tasks.Task`.
    camera:
        An object with ``counts(x, y, h) -> (n, 3, 2)`` (see :func:`visrl.vision.cameras.make_camera`).
    extended:
        Whether the option (action 3) exists.
    reward:
        ``"vision"`` or ``"flat"`` base penalty.
    """

    def __init__(self, task, camera, *, extended: bool, reward: str = "vision", constants: RewardConstants = REWARD_CONSTANTS):
        from visrl.room import tasks as room
        from visrl.vision import encoder as vision

        check_choice("reward", reward, REWARDS)
        self.task = task
        self.camera = camera
        self.extended = bool(extended)
        self.reward = reward
        self.constants = constants
        self.goals = tuple(task.goals)
        self.all_goals = goals_mask(self.goals)
        self.corridor = task.name == "corridor"
        self.thresholds = vision.Thresholds.scaled(camera.width, camera.height)
        self._room = room
        self._vision = vision
        # The ray caster's unchecked path: step() only sees poses the kinematics produced.
        self._trusted_counts = getattr(camera, "_counts_unchecked", camera.counts)
        self._fraction_channels = np.array([0 if c == "red" else 1 for c in task.fraction_colours])
        # mixed-radix place values of the state fields (vision.state_index's arithmetic)
        self._state_weights = np.cumprod((vision.RADIX[1:] + (1,))[::-1])[::-1].astype(np.int64)

    # -- observation --------------------------------------------------------------------
    def observe(self, x, y, h, visited, hit):
        """Camera + encoder at the given (checked) poses: (counts, state (n, 6), state index)."""
        counts = np.asarray(self.camera.counts(np.asarray(x, float), np.asarray(y, float), np.asarray(h, np.int64)))
        state, s = self._encode(counts, counts.sum(axis=1), np.asarray(visited, np.int64), np.asarray(hit))
        return counts, state, s

    def _encode(self, counts, totals, visited, hit):
        """``(state (n, 6), state index)`` from counts (n, 3, 2) and their image totals (n, 2):
        vision.encode_state and vision.state_index inline.

        vision's public functions re-validate their inputs on every call, which cost more
        than the encoding itself; the rules are the same (tests/test_room_model.py checks
        that the two agree).
        """
        red, blue = counts[:, :, 0], counts[:, :, 1]
        m = self.thresholds.min_pixels
        state = np.empty((counts.shape[0], 6), dtype=np.int64)
        # column values: 1 red if red >= blue and red > m, 2 blue if blue > red and blue > m, else 0
        state[:, :3] = np.where(red >= blue, red > m, (blue > m) * 2)
        # colour fraction: floor(total of the counted colours / unit), capped
        counted = totals[:, self._fraction_channels].sum(axis=1)
        state[:, 3] = np.minimum(np.floor(counted / self.thresholds.fraction_unit), self._vision.MAX_FRACTION)
        state[:, 4] = visited
        state[:, 5] = hit
        return state, state @ self._state_weights

    def _masks(self, blind, extended, option_active=None):
        """(choice mask, state mask) as :func:`action_masks` / :func:`state_masks`, from
        ``blind`` (every column 0) so the columns are scanned once."""
        state_mask = np.ones((blind.shape[0], 4), dtype=bool)
        state_mask[:, OPTION] = (self.extended if extended is None else extended) & blind
        if option_active is None:
            return state_mask.copy(), state_mask
        mask = state_mask.copy()
        mask[option_active] = (False, False, False, True)
        return mask, state_mask

    def kinematics(self, x, y, h, actions):
        """Apply the actions (each 0..3): (x2, y2, h2, hit). The option step is a right turn."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        h = np.asarray(h, dtype=np.int64)
        a = np.asarray(actions, dtype=np.int64)
        # Every drone's forward move is evaluated and kept only for forward actions: a few
        # whole-batch operations instead of indexing out the movers.
        x_f, y_f, hit_f = self._room._forward(self.task, x, y, h)
        fwd = a == FORWARD
        hit = fwd & hit_f
        moves = fwd & ~hit_f
        return np.where(moves, x_f, x), np.where(moves, y_f, y), (h + _HEADING_TURN[a]) % self._room.N_HEADINGS, hit

    def step(self, x, y, h, visited, actions, *, extended=None, flat=None):
        """One step for ``n`` drones; returns a dict of arrays (see keys below).

        The poses must be ones :meth:`start` or an earlier step had (the camera skips its
        pose checks here: the kinematics never leave the flight area).
        ``extended`` / ``flat`` (bool arrays) override the model's action set and penalty
        per drone, so the engine can batch several conditions of one task.

        Keys: x, y, h, hit, counts, state (n, 6), s (index), visited, new_goals, reward,
        terminal, columns (n, 3), option_active, mask (choice mask), state_mask (for the max).
        """
        a = np.asarray(actions, dtype=np.int64)
        visited = np.asarray(visited, dtype=np.int64)
        x2, y2, h2, hit = self.kinematics(x, y, h, a)
        counts = np.asarray(self._trusted_counts(x2, y2, h2))
        totals = counts.sum(axis=1)  # (n, 2): red, blue over the whole image
        # vision.visited_now
        red_now, blue_now = totals[:, 0] > self.thresholds.red_visited, totals[:, 1] > self.thresholds.blue_visited
        visited2, n_new = update_goals(self.goals, visited, red_now, blue_now)
        state, s = self._encode(counts, totals, visited2, hit)
        columns = state[:, :3]
        cf = totals / float(self.thresholds.fraction_unit)
        r = room_reward(
            self.goals,
            visited,
            a == FORWARD,
            hit,
            np.logical_or.reduce(columns == 1, axis=1),
            np.logical_or.reduce(columns == 2, axis=1),
            cf[:, 0],
            cf[:, 1],
            n_new,
            penalty=self.reward if flat is None else flat,
            corridor=self.corridor,
            constants=self.constants,
        )
        terminal = (visited2 & self.all_goals) == self.all_goals
        blind = ~np.logical_or.reduce(columns, axis=1)  # every column 0: the option may start or go on
        option_active = (a == OPTION) & blind & ~terminal
        mask, state_mask = self._masks(blind, extended, option_active)
        return {
            "x": x2,
            "y": y2,
            "h": h2,
            "hit": hit,
            "counts": counts,
            "state": state,
            "s": s,
            "visited": visited2,
            "new_goals": n_new,
            "reward": r,
            "terminal": terminal,
            "columns": columns,
            "option_active": option_active,
            "mask": mask,
            "state_mask": state_mask,
        }

    def start(self, x, y, h, *, extended=None):
        """Observation at episode start (nothing visited, no wall hit)."""
        counts, state, s = self.observe(x, y, h, 0, 0)
        columns = state[:, :3]
        mask, state_mask = self._masks(~columns.any(axis=1), extended)
        return {"counts": counts, "state": state, "s": s, "columns": columns, "mask": mask, "state_mask": state_mask}


def start_pose(task, start: str, rng: np.random.Generator | None):
    """Start pose of one episode: the task's fixed start, or one random start drawn from ``rng``.

    The engine calls this per run with the run's env stream, exactly like :meth:`RoomEnv.reset`.
    """
    from visrl.room import tasks as room

    if start == "fixed":
        x, y, h = task.fixed_start
        return float(x), float(y), int(h)
    x, y, h = room.random_starts(task, rng, 1)
    return float(np.asarray(x).ravel()[0]), float(np.asarray(y).ravel()[0]), int(np.asarray(h).ravel()[0])


def make_room_camera(task, camera: str, width: int, height: int, fov_deg: float):
    from visrl.vision.cameras.factory import make_camera

    check_choice("camera", camera, CAMERAS)
    return make_camera(camera, task, width=width, height=height, fov_deg=fov_deg)


class AvailableActions(spaces.Discrete):
    """``Discrete(n)`` whose ``sample()`` (without a mask) draws among the actions available now.

    The option is not always available, and :class:`RoomEnv` rejects an unavailable action
    rather than substituting another; sampling from the current ``info["action_mask"]``
    lets random agents, and Gymnasium's ``check_env``, step only legal actions. Membership
    (``contains``) is the whole space; an explicit ``mask``/``probability`` is used as given.
    """

    def __init__(self, n: int, env: "RoomEnv", seed=None):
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
    and sees coloured A2 markers on the walls through a forward pinhole camera. The image is
    reduced to a tiny state: what each third of the image shows, how much goal colour is in
    view, which goals were visited and whether the last move hit a wall. Tasks:
    ``"one_goal"`` (red marker on the South wall), ``"two_goal"`` (red on the West wall,
    blue on the East wall; visit both, any order) and ``"corridor"`` (red goal round the
    corner of a T, a blue beacon that earns nothing).

    ## Action Space
    ``Discrete(3)`` (``actions="primitive"``) or ``Discrete(4)`` (``"extended"``):

    - 0: forward 0.5 m (refused, with hit-wall set, if the point 0.6 m ahead is outside the
      flight area)
    - 1: turn left 22.5 deg
    - 2: turn right 22.5 deg
    - 3: option "turn right until a goal is seen": one right turn per step. Available only
      while every column is 0; once chosen it runs until a colour is in view, and while it
      runs it is the only available action (``info["option_active"]``).

    ``info["action_mask"]`` (int8, one entry per action) marks the available actions;
    stepping an unavailable one raises ``ValueError``. ``action_space.sample()`` draws
    among the available actions (:class:`AvailableActions`).

    ## Observation Space
    ``MultiDiscrete([3, 3, 3, 5, 4, 2])``: ``(l, c, r, f, g, h)`` with column values
    (0 nothing, 1 red, 2 blue) for the left, centre and right thirds, the colour fraction
    f (0-4), goals visited g (0 none, 1 red, 2 blue, 3 both) and hit-wall h (0/1).
    ``info["state"]`` is the thesis' string ``"l,c,r;f;g;h"``.

    ## Reward
    SPEC section 4: base -10 for a forward move while a still-needed goal colour is in view,
    else -20, and -15 per turn or option step (``reward="flat"``: -15 for every action);
    a wall hit replaces the base with -100; vision terms with cf = pixels / 5000 (scaled
    with the resolution) and the goals visited before the step: nothing visited +2 (cf_red
    + cf_blue); red visited +2 cf_blue and, if red is in view, -(2 cf_red + 10); blue
    visited the mirror image; +100 per newly visited goal. Corridor: vision term +2 cf_red
    only, no bonus for the beacon.

    ## Starting State
    ``start="fixed"``: the task's fixed start (room centre facing North; corridor (0, -3)
    facing South). ``"random"``: x, y on a 0.1 m lattice in [-3.5, 3.4] redrawn until inside
    the flight area, heading uniform over 16, from the env's ``np_random``. ``reset(options=
    {"pose": (x, y, heading_index)})`` starts at a given pose.

    ## Episode End
    Terminated when every goal of the task is visited (red pixels > 20,000, blue > 15,000,
    scaled with the resolution); truncated after ``max_steps`` steps.

    ## Arguments
    ``task``, ``actions``, ``start``, ``camera`` (``"raycast"`` exact per-column ray caster
    or ``"pybullet"`` TinyRenderer + RGB rule), ``reward``, ``width``, ``height``,
    ``fov_deg`` (horizontal field of view, default 90), ``max_steps`` (default 5000),
    ``render_mode`` (None or ``"rgb_array"``), ``render_width``, ``render_height``.

    ## Rendering
    ``render_mode="rgb_array"``: :meth:`render` returns a uint8 frame ``(H, W + H, 3)``, the
    pybullet camera view (``render_width`` x ``render_height``, default 240 x 180, same field
    of view; the detected pixels highlighted, the thirds drawn, the state string on top)
    beside a top-down map of the room with the markers, the flight area, the trajectory of
    the episode so far and the last action: the frames of :mod:`visrl.plots.animation`.
    The render camera is its own pybullet client, made at the first render; the
    observation's camera is untouched.

    ## Pickling and vector envs
    A RoomEnv pickles (and deep-copies) with its episode state and random generators; the
    camera (a pybullet client, or the ray caster's tables) is not pickled but rebuilt from
    the constructor's arguments, so the copy continues exactly as the original would.
    This is what ``gymnasium.vector.AsyncVectorEnv`` needs.

    ``info`` also holds the pose (``x``, ``y``, ``heading``), ``goals_visited``,
    ``hit_wall``, ``counts`` (per-third red/blue pixel counts) and ``steps``.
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
    ):
        from visrl.room import tasks as room

        check_choice("render_mode", render_mode, [None, *self.metadata["render_modes"]])
        check_int("render_width", render_width, min_value=3)
        check_int("render_height", render_height, min_value=8)
        self._init_kwargs = {
            "task": task, "actions": actions, "start": start, "camera": camera, "reward": reward, "width": width,
            "height": height, "fov_deg": fov_deg, "max_steps": max_steps, "render_mode": render_mode,
            "render_width": render_width, "render_height": render_height,
        }
        self.render_mode = render_mode
        self._render_camera = None
        self._trail: list[tuple[float, float]] = []
        self._last_action = None

        check_choice("task", task, TASKS)
        check_choice("actions", actions, ACTION_SETS)
        check_choice("start", start, START_MODES)
        check_choice("camera", camera, CAMERAS)
        check_choice("reward", reward, REWARDS)
        check_int("width", width, min_value=3)
        check_int("height", height, min_value=1)
        check_range("fov_deg", fov_deg, 0.0, 180.0, lo_open=True, hi_open=True)
        check_int("max_steps", max_steps, min_value=1)
        self.task_name, self.actions, self.start, self.camera_kind, self.reward_kind = task, actions, start, camera, reward
        self.max_steps = max_steps
        self.task = room.get_task(task)
        self.model = RoomModel(self.task, make_room_camera(self.task, camera, width, height, fov_deg), extended=actions == "extended", reward=reward)
        self.n_actions = N_ACTIONS[actions]
        self.action_space = AvailableActions(self.n_actions, self)
        self.observation_space = spaces.MultiDiscrete(np.array(STATE_NVEC, dtype=np.int64))
        self._pose = None
        self._done = True

    def available_actions(self) -> np.ndarray | None:
        """The current action mask (int8, as ``info["action_mask"]``); None before reset."""
        return None if self._pose is None else self._mask[: self.n_actions].astype(np.int8)

    # -- helpers --------------------------------------------------------------------------
    def _info(self) -> dict:
        from visrl.vision.encoder import state_string

        return {
            "action_mask": self._mask[: self.n_actions].astype(np.int8),
            "option_active": bool(self._option_active),
            "x": float(self._pose[0]),
            "y": float(self._pose[1]),
            "heading": int(self._pose[2]),
            "state": state_string(self._state),
            "state_index": int(self._s),
            "goals_visited": int(self._visited),
            "hit_wall": bool(self._hit),
            "counts": self._counts.copy(),
            "steps": int(self._steps),
        }

    # -- Gymnasium API --------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if options is not None and "pose" in options:
            x, y, h = options["pose"]
            check_int("options['pose'] heading", h, min_value=0, max_value=15)
            self._room_check(float(x), float(y))
            pose = (float(x), float(y), int(h))
        else:
            pose = start_pose(self.task, self.start, self.np_random)
        self._pose = pose
        out = self.model.start(np.array([pose[0]]), np.array([pose[1]]), np.array([pose[2]]))
        self._set(out, visited=0, hit=False, option_active=False)
        self._steps = 0
        self._done = False
        self._trail, self._last_action = [pose[:2]], None  # for render()
        return self._state.copy(), self._info()

    def _room_check(self, x: float, y: float) -> None:
        from visrl.room import tasks as room

        room.check_pose(self.task, x, y)

    def _set(self, out: dict, visited: int, hit: bool, option_active: bool) -> None:
        self._counts = out["counts"][0]
        self._state = out["state"][0]
        self._s = int(out["s"][0])
        self._mask = out["mask"][0]
        self._state_mask = out["state_mask"][0]
        self._visited = int(visited)
        self._hit = bool(hit)
        self._option_active = bool(option_active)

    @property
    def state_mask(self) -> np.ndarray:
        """Actions available in the current state as such (bool, n_actions): the set
        Q-learning maximises over (ignores the running option's commitment)."""
        return self._state_mask[: self.n_actions].copy()

    def close(self):
        """Release the cameras (pybullet clients); the ray caster holds nothing."""
        close = getattr(self.model.camera, "close", None)
        if close is not None:
            close()
        if getattr(self, "_render_camera", None) is not None:
            self._render_camera.close()
            self._render_camera = None

    # -- rendering ------------------------------------------------------------------------
    def render(self):
        """The current frame (``render_mode="rgb_array"``): camera view beside the top-down map.

        None when ``render_mode`` is None (Gymnasium's convention). Before the first reset
        there is no pose to draw: RuntimeError.
        """
        if self.render_mode is None:
            return None
        if self._pose is None:
            raise RuntimeError("render() needs a pose: call reset() first")
        # function-level import: visrl.plots.animation imports this module (a real cycle)
        from visrl.plots.animation import room_frame
        from visrl.room.tasks import heading_radians
        from visrl.vision.encoder import state_string

        if self._render_camera is None:
            from visrl.vision.cameras.pybullet_camera import PybulletCamera

            k = self._init_kwargs
            self._render_camera = PybulletCamera(self.task, width=k["render_width"], height=k["render_height"], fov_deg=k["fov_deg"])
        cam = self._render_camera
        x, y, h = self._pose
        theta = float(heading_radians(h))
        rgb = cam.render(x, y, heading_rad=theta)[0]
        return room_frame(
            self.task, x, y, theta, rgb, state=state_string(self._state), trail=self._trail,
            action=self._last_action, step=self._steps, hit=self._hit, rule=cam.rule, rgb_threshold=cam.rgb_threshold,
        )

    # -- pickling -------------------------------------------------------------------------
    def __getstate__(self):
        """Everything but the cameras (pybullet clients, module references): see the class docstring."""
        state = self.__dict__.copy()
        state.pop("model", None)
        state["_render_camera"] = None
        return state

    def __setstate__(self, state):
        # a fresh env of the same arguments rebuilds the model and its camera; the pickled
        # attributes (episode state, random generators, spaces, spec) then replace its own
        fresh = type(self)(**state["_init_kwargs"])
        self.__dict__.update(fresh.__dict__)
        self.__dict__.update(state)
        self.action_space._bind(self)

    def step(self, action):
        if self._done:
            raise RuntimeError("step() called on a finished episode; call reset() first")
        if isinstance(action, (bool, np.bool_)) or not isinstance(action, (int, np.integer)) or not self.action_space.contains(int(action)):
            raise ValueError(f"action must be one of {list(range(self.n_actions))}; got {action!r}")
        a = int(action)
        if not self._mask[a]:
            allowed = [i for i in range(self.n_actions) if self._mask[i]]
            why = "the option is running" if self._option_active else "the option needs every column to be 0"
            raise ValueError(f"action must be one of the available actions {allowed} ({why}); got {a}")
        x, y, h = self._pose
        out = self.model.step(np.array([x]), np.array([y]), np.array([h]), np.array([self._visited]), np.array([a]))
        self._pose = (float(out["x"][0]), float(out["y"][0]), int(out["h"][0]))
        self._set(out, visited=out["visited"][0], hit=out["hit"][0], option_active=out["option_active"][0])
        self._steps += 1
        self._trail.append(self._pose[:2])  # for render()
        self._last_action = a
        terminated = bool(out["terminal"][0])
        truncated = (not terminated) and self._steps >= self.max_steps
        self._done = terminated or truncated
        return self._state.copy(), float(out["reward"][0]), terminated, truncated, self._info()
