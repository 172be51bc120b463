"""The thesis' gridworld (thesis chapter 4): worlds, vision layouts, states, rewards and a transition table.

Conventions: cells are ``(row, col)`` from 1, row 1 at the top (North); headings 0..3 are ``N, E, S,
W`` and "right" of ``h`` is ``h + 1``. A configuration id is the C-order index of (row0, col0, heading,
visited, hit) (bit ``i`` of ``visited`` set once task goal ``i + 1`` was entered). State strings
(docs/method.md §2.4): heading and position or vision digits, a dash, one character per task goal, e.g.
``N0203-00`` (absolute), ``E0230-10`` (vision, goal 1 visited), ``N0000-0`` (one goal). Goals stay
visible once visited; the visited string tells the two situations apart and rewards count only
unvisited goals.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from visrl.core.seeding import make_rng
from visrl.core.validation import check_bool, check_choice, check_int, check_range

HEADINGS = "NESW"
#: (d_row, d_col) of one step ahead for each heading; row grows to the South.
HEADING_DELTAS = np.array([(-1, 0), (0, 1), (1, 0), (0, -1)], dtype=np.int64)

FORWARD, TURN_LEFT, TURN_RIGHT, BACKWARD, STRAFE_LEFT, STRAFE_RIGHT = range(6)
ACTION_NAMES = ("forward", "turn_left", "turn_right", "backward", "strafe_left", "strafe_right")
ACTION_SETS = ("baseline", "extended")
#: actions of each set: the first n of ACTION_NAMES
N_ACTIONS = {"baseline": 3, "extended": len(ACTION_NAMES)}

SIG_EMPTY, SIG_BASE, SIG_GOAL1, SIG_GOAL2, SIG_WALL = 0, 1, 2, 3, 8
OBJECT_SIGNATURES = (4, 5)  # extra recognisable objects, in the order they are given
#: what a vision cell (or a grid cell holding several marks) shows, lowest priority first: goal 1 over
#: goal 2 is the thesis' rule (§4.1); objects over the base keeps the order in which marks are laid
PRIORITY = (SIG_EMPTY, SIG_BASE, *OBJECT_SIGNATURES, SIG_GOAL2, SIG_GOAL1)
_RANK = np.zeros(max(PRIORITY) + 1, dtype=np.int64)
_RANK[list(PRIORITY)] = np.arange(len(PRIORITY))

TASKS = ("two_goal", "one_goal")
STATE_KINDS = ("vision", "absolute")
REWARD_SCHEMES = ("vision", "absolute")
START_MODES = ("fixed", "random")
WALL_RULES = ("refused", "masked")  # docs/method.md §2.2, readings (a) and (b)
REWARD_VIEWS = ("after", "before")  # docs/method.md §2.5, readings (a) and (b) of the vision term
#: "region": a vision cell is a square of REGION_SIDE x REGION_SIDE grid cells (docs/method.md §2.3,
#: reading (d)); "grid_cell": one grid cell each (the reading before the thesis' text was available)
VISION_CELLS = ("region", "grid_cell")
#: side of a region in grid cells: the text gives none; 3 is the smallest side that spans several grid
#: cells and keeps cell 1 centred on the agent's heading line (an even side would cover half cells)
REGION_SIDE = 3


@dataclass(frozen=True)
class VisionLayout:
    """Vision cells as data: offsets relative to the agent and the reward of each cell."""

    name: str  # used in parameters and tables
    offsets: tuple[tuple[int, int], ...]  # (ahead, right) of each vision cell, cell 1 first
    rewards: tuple[float, ...]  # vision-scheme reward of each cell when it holds an unvisited goal

    def __post_init__(self):
        if len(self.offsets) != len(self.rewards) or not self.offsets:
            raise ValueError("layout offsets and rewards must be non-empty and of equal length")
        if (0, 0) in self.offsets:
            raise ValueError("layout offsets must not include the agent's own cell (0, 0)")


#: The two layouts of docs/method.md §2.3 (reconstruction: the thesis' figure is not available).
VISION_LAYOUTS = {
    "vis0": VisionLayout("vis0", ((1, 0), (2, 0), (1, -1), (1, 1)), (0.75, 0.5, 0.25, 0.25)),
    "vis1": VisionLayout("vis1", ((1, 0), (2, 0), (1, -1), (1, 1), (3, 0)), (0.75, 0.5, 0.25, 0.25, 0.1)),
}


@dataclass(frozen=True)
class GridWorldParams:
    size: int = 9
    """Side of the square world in cells (3..99; 9, 20, 40 and 60 in the studies)."""
    goals: tuple[tuple[int, int], tuple[int, int]] = ((2, 3), (7, 7))
    """Goal 1 (signature 2) and goal 2 (signature 3), (row, col) from 1."""
    task: str = "two_goal"
    """"two_goal": visit both; "one_goal": visit goal 1 (goal 2 stays visible, earns nothing)."""
    objects: tuple[tuple[int, int], ...] = ()
    """Extra recognisable objects (signatures 4 and 5 in this order), at most two."""
    show_base: bool = False
    """Whether the start cell is recognisable (signature 1); needs start="fixed"."""
    wall_detection: bool = False
    """Whether a vision cell fully outside the grid shows signature 8 (else 0)."""
    layout: str | VisionLayout = "vis0"
    """Vision layout name, a key of VISION_LAYOUTS, or a VisionLayout given as data (ablation variants)."""
    vision_cell: str = "region"
    """"region": each vision cell of the layout spans REGION_SIDE x REGION_SIDE grid cells (thesis §4.1:
    a vision cell can be "fully outside", and can see both goals); "grid_cell": one grid cell each."""
    actions: str = "baseline"
    """"baseline" (forward, turn left, turn right) or "extended" (+ backward, strafe left/right)."""
    state: str = "vision"
    """State kind the agent observes: "vision" or "absolute"."""
    reward: str | None = None
    """Reward scheme "vision" or "absolute"; None uses the one matching ``state``."""
    start: str = "fixed"
    """"fixed": centre cell (rounded down) heading North (reconstruction); "random": any goal-free cell and heading."""
    max_steps: int = 5000
    """Step limit of an episode (truncation, not terminal)."""
    step_reward: float = -0.1
    wall_reward: float = -1.0
    """Added to the step reward when a translation is refused at the border."""
    goal_reward: float = 1.0
    """Reward for entering an unvisited goal's cell."""
    start_cell: tuple[int, int] | None = None
    """Cell of the fixed start, (row, col) from 1; None: the centre cell, rounded down (docs/method.md §2.6)."""
    hit_flag: bool = False
    """Whether the state carries a hit-wall bit set by a refused translation, as the room's state does
    (docs/method.md §5.4); off: a wall hit leaves the state unchanged (docs/method.md §2.2)."""
    wall: str = "refused"
    """How a translation into the border is "restricted when it causes collision with the wall" (thesis
    §4.1, docs/method.md §2.2): "refused" when chosen (the agent stays, a wall hit); "masked": not offered
    there (``GridWorld.action_mask``), so no wall is ever hit."""
    reward_view: str = "after"
    """The view whose vision cells the vision scheme rewards "when an unvisited goal is in one of the vision
    grids" (thesis §4.1, docs/method.md §2.5): "after" the move, for the goals still unvisited after it;
    "before" it, for the goals unvisited before it."""

    def __post_init__(self):
        check_int("size", self.size, min_value=3, max_value=99)
        check_choice("task", self.task, TASKS)
        if not isinstance(self.layout, VisionLayout):
            check_choice("layout", self.layout, tuple(VISION_LAYOUTS))
        check_choice("actions", self.actions, ACTION_SETS)
        check_choice("vision_cell", self.vision_cell, VISION_CELLS)
        check_choice("state", self.state, STATE_KINDS)
        check_choice("reward", self.reward, REWARD_SCHEMES + (None,))
        check_choice("start", self.start, START_MODES)
        check_choice("wall", self.wall, WALL_RULES)
        check_choice("reward_view", self.reward_view, REWARD_VIEWS)
        if self.reward_view != "after" and (self.reward or self.state) != "vision":
            raise ValueError(
                f"reward_view='before' needs vision rewards; got reward={self.reward!r}, state={self.state!r}"
            )
        check_bool("show_base", self.show_base)
        check_bool("wall_detection", self.wall_detection)
        check_bool("hit_flag", self.hit_flag)
        check_int("max_steps", self.max_steps, min_value=1)
        for name in ("step_reward", "wall_reward", "goal_reward"):
            check_range(name, getattr(self, name))
        if len(self.goals) != 2:
            raise ValueError(f"goals must hold exactly two (row, col) cells (goal 1, goal 2); got {self.goals!r}")
        if len(self.objects) > len(OBJECT_SIGNATURES):
            raise ValueError(f"objects must hold at most {len(OBJECT_SIGNATURES)} cells; got {self.objects!r}")
        if self.start_cell is not None:
            _check_cell("start_cell", self.start_cell, self.size)
        start = start_cell_of(self)
        for name, cells in (("goals", self.goals), ("objects", self.objects)):
            for cell in cells:
                rc = _check_cell(name, cell, self.size)
                if self.start == "fixed" and rc == start:
                    raise ValueError(f"{name} must not lie on the start cell {start}; got {cell!r}")
        if self.show_base and self.start != "fixed":
            raise ValueError(
                f"show_base=True requires start='fixed' (the base is the start cell); got start={self.start!r}"
            )


def centre_cell(size: int) -> tuple[int, int]:
    c = (size + 1) // 2
    return (c, c)


def start_cell_of(p: GridWorldParams) -> tuple[int, int]:
    return centre_cell(p.size) if p.start_cell is None else tuple(int(v) for v in p.start_cell)


def _check_cell(name: str, cell, size: int) -> tuple[int, int]:
    try:
        r, c = (int(v) for v in cell)
    except (TypeError, ValueError):
        r = c = 0
    if not (1 <= r <= size and 1 <= c <= size):
        raise ValueError(f"{name} must be a (row, col) pair of integers in [1, {size}]; got {cell!r}")
    return (r, c)


class GridWorld:
    """A validated gridworld with its precomputed tables, indexed by configuration ``cfg`` and action ``a``.

    ``next_config[cfg, a]``, ``reward``, ``wall_hit``, ``terminal``: the deterministic transitions;
    ``action_mask[cfg, a]``: the actions offered (all but the colliding translations with wall="masked").
    ``state_of_config[cfg]``: state id of the agent's kind (``params.state``), ``n_states`` of them;
    ``absolute_state`` (the configuration ids) and ``vision_state`` (the distinct vision codes that
    occur, in sorted code order) hold both kinds. ``vision_digits[cfg, k]``: signature seen in vision
    cell ``k``. ``start_configs``: the configurations an episode can start in.
    """

    def __init__(self, params: GridWorldParams | None = None, **overrides):
        self.params = p = dataclasses.replace(params or GridWorldParams(), **overrides)
        self.size = p.size
        self.layout = p.layout if isinstance(p.layout, VisionLayout) else VISION_LAYOUTS[p.layout]
        self.reward_scheme = p.reward if p.reward is not None else p.state
        self.n_actions = N_ACTIONS[p.actions]
        self.task_goals = [tuple(g) for g in (p.goals if p.task == "two_goal" else p.goals[:1])]
        self.n_goals = len(self.task_goals)
        self.n_visited = 2**self.n_goals
        self.n_hit = 2 if p.hit_flag else 1
        self._shape = (p.size, p.size, 4, self.n_visited, self.n_hit)  # the axes of a configuration id
        self.n_configs = int(np.prod(self._shape))
        self.start_cell = start_cell_of(p)
        self.signature_grid = self._signature_grid()
        self._build_tables()

    # -- configurations -----------------------------------------------------------------
    def config_id(self, row: int, col: int, heading: int, visited: int = 0, hit: int = 0) -> int:
        """Configuration id of (row, col) from 1, heading index and visited bit mask (and hit bit, with hit_flag)."""
        return int(np.ravel_multi_index((row - 1, col - 1, heading, visited, hit), self._shape))

    def decode(self, cfg):
        """(row, col, heading, visited) of configuration id(s); row/col from 1 (the hit bit is ``cfg % n_hit``)."""
        row0, col0, heading, visited, _ = np.unravel_index(cfg, self._shape)
        return row0 + 1, col0 + 1, heading, visited

    def visited_string(self, visited: int) -> str:
        return "".join("1" if (visited >> i) & 1 else "0" for i in range(self.n_goals))

    def state_string(self, cfg: int, kind: str | None = None) -> str:
        """State-string encoding (docs/method.md §2.4) of a configuration, e.g. ``N0203-00`` (absolute) or ``N0000-00`` (vision)."""
        kind = self.params.state if kind is None else check_choice("kind", kind, STATE_KINDS)
        row, col, heading, visited = (int(v) for v in self.decode(cfg))
        body = f"{row:02d}{col:02d}" if kind == "absolute" else "".join(str(int(d)) for d in self.vision_digits[cfg])
        hit = f"-{int(cfg) % self.n_hit}" if self.n_hit == 2 else ""
        return f"{HEADINGS[heading]}{body}-{self.visited_string(visited)}{hit}"

    def state_strings(self, kind: str | None = None) -> list[str]:
        kind = self.params.state if kind is None else check_choice("kind", kind, STATE_KINDS)
        ids = self.absolute_state if kind == "absolute" else self.vision_state
        first = np.full(ids.max() + 1, -1)
        first[ids[::-1]] = np.arange(len(ids))[::-1]  # first configuration of each state id
        return [self.state_string(int(c), kind) for c in first]

    # -- construction ----------------------------------------------------------------------
    def _signature_grid(self) -> np.ndarray:
        """Signature of every cell (marks laid in PRIORITY order, so the higher one wins a shared cell),
        padded with empty cells out to the farthest vision cell; ``_inside`` marks the world's cells."""
        p, side = self.params, REGION_SIDE if self.params.vision_cell == "region" else 1
        span = np.arange(side)
        ahead = np.array([o[0] for o in self.layout.offsets])[:, None, None] * side - span[:, None]
        right = np.array([o[1] for o in self.layout.offsets])[:, None, None] * side + span - side // 2
        ahead, right = np.broadcast_arrays(ahead, right)
        k = len(self.layout.offsets)
        self._region = ahead.reshape(k, -1), right.reshape(k, -1)  # (ahead, right) of each vision cell's grid cells
        pad = self._pad = int(max(np.abs(ahead).max(), np.abs(right).max()))
        grid = np.full((p.size + 2 * pad, p.size + 2 * pad), SIG_EMPTY, dtype=np.int64)
        self._inside = np.zeros(grid.shape, dtype=bool)
        self._inside[pad:-pad, pad:-pad] = True
        marks = [(self.start_cell, SIG_BASE)] if p.show_base else []
        marks += [(tuple(o), s) for o, s in zip(p.objects, OBJECT_SIGNATURES)]
        marks += [(tuple(p.goals[1]), SIG_GOAL2), (tuple(p.goals[0]), SIG_GOAL1)]
        for (r, c), s in marks:
            grid[r - 1 + pad, c - 1 + pad] = s
        return grid

    def _vision_cells(self, rows0, cols0, headings):
        """0-based (row, col) of the grid cells of every vision cell, each of shape (n, k, m)."""
        ahead, right = self._region
        fwd = HEADING_DELTAS[headings][:, None, None, :]
        rgt = HEADING_DELTAS[(headings + 1) % 4][:, None, None, :]
        vr = rows0[:, None, None] + ahead * fwd[..., 0] + right * rgt[..., 0]
        vc = cols0[:, None, None] + ahead * fwd[..., 1] + right * rgt[..., 1]
        return vr, vc

    def _build_tables(self) -> None:
        p, n, nv = self.params, self.size, self.n_visited
        cfg = np.arange(self.n_configs)
        r0, c0, heads, vis, _ = np.unravel_index(cfg, self._shape)

        # a vision cell shows the highest-priority signature inside the world, the outside one when
        # none of its grid cells is inside ("fully outside", thesis §4.1)
        vr, vc = self._vision_cells(r0, c0, heads)
        vr, vc = vr + self._pad, vc + self._pad
        best = np.array(PRIORITY)[_RANK[self.signature_grid[vr, vc]].max(axis=2)]
        outside = SIG_WALL if p.wall_detection else SIG_EMPTY
        self.vision_digits = np.where(self._inside[vr, vc].any(axis=2), best, outside)

        # translations as (ahead, right) multiples of the heading vectors; turns change heading
        move = {FORWARD: (1, 0), BACKWARD: (-1, 0), STRAFE_LEFT: (0, -1), STRAFE_RIGHT: (0, 1)}
        columns = []  # (next configuration, reward, wall hit, terminal) of each action
        goal_r = np.array([g[0] - 1 for g in self.task_goals])
        goal_c = np.array([g[1] - 1 for g in self.task_goals])
        cell_reward = np.array(self.layout.rewards)
        fwd, rgt = HEADING_DELTAS[heads], HEADING_DELTAS[(heads + 1) % 4]
        bits = 1 << np.arange(self.n_goals)
        for a in range(self.n_actions):
            if a in move:
                ah, rt = move[a]
                nr = r0 + ah * fwd[:, 0] + rt * rgt[:, 0]
                nc = c0 + ah * fwd[:, 1] + rt * rgt[:, 1]
                hit = (nr < 0) | (nr >= n) | (nc < 0) | (nc >= n)
                nr, nc = np.where(hit, r0, nr), np.where(hit, c0, nc)
                nh = heads
            else:
                hit = np.zeros(self.n_configs, dtype=bool)
                nr, nc = r0, c0
                nh = (heads + (1 if a == TURN_RIGHT else -1)) % 4
            on_goal = (nr[:, None] == goal_r) & (nc[:, None] == goal_c)  # (n_cfg, n_goals)
            new = on_goal & ((vis[:, None] & bits) == 0)
            nvis = vis | (on_goal * bits).sum(axis=1)
            r = np.full(self.n_configs, p.step_reward) + np.where(hit, p.wall_reward, 0.0)
            r = r + p.goal_reward * new.sum(axis=1)
            if self.reward_scheme == "vision":
                # every vision cell of the view rewarded that holds a goal unvisited in it
                after = p.reward_view == "after"
                wr, wc = self._vision_cells(nr, nc, nh) if after else self._vision_cells(r0, c0, heads)
                unvisited = ((nvis if after else vis)[:, None] & bits) == 0  # (n_cfg, n_goals)
                holds = (wr[..., None] == goal_r) & (wc[..., None] == goal_c) & unvisited[:, None, None, :]
                r = r + (holds.any(axis=(2, 3)) * cell_reward).sum(axis=1)
            nxt = np.ravel_multi_index((nr, nc, nh, nvis, hit if self.n_hit == 2 else 0), self._shape)
            columns.append((nxt, r, hit, nvis == nv - 1, ~hit | (p.wall == "refused")))
        tables = (np.stack(c, axis=1) for c in zip(*columns))
        self.next_config, self.reward, self.wall_hit, self.terminal, self.action_mask = tables

        self.absolute_state = cfg.copy()
        k = self.vision_digits.shape[1]
        code = heads * 10**k + (self.vision_digits * 10 ** np.arange(k - 1, -1, -1)).sum(axis=1)
        code = (code * nv + vis) * self.n_hit + cfg % self.n_hit
        _, self.vision_state = np.unique(code, return_inverse=True)
        self.n_vision_states = int(self.vision_state.max()) + 1
        if p.state == "absolute":
            self.state_of_config, self.n_states = self.absolute_state, self.n_configs
        else:
            self.state_of_config, self.n_states = self.vision_state, self.n_vision_states

        if p.start == "fixed":
            self.start_configs = np.array([self.config_id(*self.start_cell, 0, 0)])
        else:
            goal_cells = {tuple(g) for g in p.goals}
            cells = [(r, c) for r in range(1, n + 1) for c in range(1, n + 1) if (r, c) not in goal_cells]
            self.start_configs = np.array([self.config_id(r, c, h, 0) for r, c in cells for h in range(4)])

    def draw_start(self, rng: np.random.Generator) -> int:
        """Start configuration of a new episode; draws one integer from ``rng`` only for random starts."""
        i = 0 if len(self.start_configs) == 1 else rng.integers(len(self.start_configs))
        return int(self.start_configs[i])

    def cells_with_state(self, state_string: str, kind: str = "vision") -> np.ndarray:
        """Boolean (size, size) map of the cells where some configuration has this state string
        (``N0000-00``: the state ambiguity, every cell where the agent facing North sees nothing)."""
        strings = self.state_strings(kind)  # validates kind
        out = np.zeros((self.size, self.size), dtype=bool)
        ids = self.absolute_state if kind == "absolute" else self.vision_state
        if state_string not in strings:
            return out
        cfgs = np.nonzero(ids == strings.index(state_string))[0]
        rows, cols, _, _ = self.decode(cfgs)
        out[rows - 1, cols - 1] = True
        return out


#: rgb_array colours (RGB uint8)
_COLOURS = {
    "floor": (236, 236, 232),
    "line": (205, 205, 200),
    "wall": (70, 70, 78),
    "base": (40, 40, 40),
    "goal1": (46, 160, 67),
    "goal2": (137, 87, 229),
    "object4": (240, 150, 40),
    "object5": (200, 110, 30),
    "agent": (214, 40, 40),
}


def _triangle_north(px: int) -> np.ndarray:
    """Boolean (px, px) mask of a triangle pointing up (North), apex near the cell's top edge."""
    y, x = np.mgrid[0:px, 0:px] + 0.5
    top, bottom, half = 0.12 * px, 0.88 * px, 0.36 * px
    frac = (y - top) / (bottom - top)
    return (frac >= 0) & (frac <= 1) & (np.abs(x - px / 2) <= frac * half)


class GridWorldEnv(gym.Env):
    """
    ## Description
    The thesis' gridworld (thesis chapter 4): an agent on a square grid of cells with a
    heading (N, E, S, W) must visit goal 1 at (2, 3) and goal 2 at (7, 7) (task
    `"two_goal"`) or goal 1 only (`"one_goal"`). It either knows its absolute position or
    only what its vision cells show (the signatures of goals, optional extra objects, base
    and walls at fixed offsets relative to its heading; each vision cell 3 x 3 grid cells,
    or one with `vision_cell="grid_cell"`). The rules are those of
    :class:`GridWorld`, whose precomputed transition table the env steps through, the
    same table the batched engine (:mod:`visrl.gridworld.engine`) uses.

    ## Action Space
    `Discrete(3)` (`actions="baseline"`) or `Discrete(6)` (`"extended"`):

    - 0: forward
    - 1: turn left 90 deg
    - 2: turn right 90 deg
    - 3: backward (extended)
    - 4: strafe left (extended)
    - 5: strafe right (extended)

    A translation that would leave the grid is refused (the agent stays) and counts as a
    wall hit; with `wall="masked"` it is not offered (`info["action_mask"]`, int8) and
    stepping it raises `ValueError`.

    ## Observation Space
    `Discrete(n_states)`: the compact state id of the chosen state kind. Absolute: one id
    per configuration (row, col, heading, visited goals). Vision: one id per distinct
    vision code (heading, signature of every vision cell, visited goals) that occurs in
    the world.

    ## Starting State
    `start="fixed"`: the centre cell (rounded down), heading North, nothing visited.
    `"random"`: a uniformly drawn goal-free cell and heading (one integer from the env's
    generator).

    ## Rewards
    -0.1 per action, -1 more for a wall hit, +1 for entering an unvisited goal's cell.
    The vision scheme adds, for each vision cell of the new view (the old one with
    `reward_view="before"`) that holds an unvisited goal, that cell's reward (vis0: 0.75,
    0.5, 0.25, 0.25; vis1 adds 0.1).

    ## Episode End
    The episode ends if either:

    - Termination: all the task's goals are visited.
    - Truncation: `max_steps` (default 5000) steps have been taken.

    ## Information
    `reset` and `step` return `info` with `config` (configuration id), `state` (the state
    string, e.g. `N0203-00` absolute or `N0000-00` vision), `row`, `col` (from 1),
    `heading` ("N", "E", "S" or "W"), `visited` (one character per task goal),
    `wall_hit` and `action_mask` (int8, the actions offered now).

    ## Arguments
    `gym.make("visrl/GridWorld-v0", state="absolute", render_mode="rgb_array")` (after
    `visrl.envs.register_envs()`): every field of :class:`GridWorldParams` as a keyword, or a
    whole `params=GridWorldParams(...)`. `render_mode`:

    - `"ansi"`: a text map as in Gymnasium's toy_text environments: the last action in
      parentheses, then one line per row (`.` floor, `1`/`2` goals, `*` a visited goal,
      `a`/`b` objects, `B` the base, the agent as `^ > v <` by heading).
    - `"rgb_array"`: a top-down (H, W, 3) uint8 image: walls around the grid, goals
      (filled when unvisited, outlined once visited), objects, the base (outlined) and the
      agent as a triangle pointing where it heads; `cell_px` pixels per cell (default:
      about 512 pixels across, at most 32 per cell).

    `reset(seed=...)` accepts an int (Gymnasium's rule) or a run's env `SeedSequence` (the
    engine builds the same Generator from it).

    ## Version History
    - v0: the thesis' gridworld as reconstructed in visrl; vision cells are 3 x 3 regions by
      default since issue 20 (thesis §4.1), one grid cell each before; `wall` and
      `reward_view` added (issue 20), defaults unchanged.
    """

    metadata = {"render_modes": ["ansi", "rgb_array"], "render_fps": 4}

    def __init__(
        self,
        params: GridWorldParams | None = None,
        render_mode: str | None = None,
        cell_px: int | None = None,
        **overrides,
    ):
        self.world = GridWorld(params, **overrides)
        check_choice("render_mode", render_mode, [None] + self.metadata["render_modes"])
        self.render_mode = render_mode
        default_px = max(4, min(32, 512 // (self.world.size + 2)))  # about 512 pixels across, walls included
        self.cell_px = default_px if cell_px is None else check_int("cell_px", cell_px, min_value=4)
        self.action_space = spaces.Discrete(self.world.n_actions)
        self.observation_space = spaces.Discrete(self.world.n_states)
        self.config = int(self.world.start_configs[0])
        self.steps = 0
        self.last_action: int | None = None

    def _info(self, wall_hit: bool = False) -> dict:
        w = self.world
        row, col, heading, visited = (int(v) for v in w.decode(self.config))
        return {
            "config": self.config,
            "state": w.state_string(self.config),
            "row": row,
            "col": col,
            "heading": HEADINGS[heading],
            "visited": w.visited_string(visited),
            "wall_hit": wall_hit,
            "action_mask": w.action_mask[self.config].astype(np.int8),
        }

    def reset(self, *, seed=None, options=None):
        if isinstance(seed, np.random.SeedSequence):
            super().reset(seed=None)
            self.np_random = make_rng(seed)  # Gymnasium's setter; np_random_seed becomes -1 ("set directly")
        else:
            super().reset(seed=seed)
        self.config = self.world.draw_start(self.np_random)
        self.steps = 0
        self.last_action = None
        return int(self.world.state_of_config[self.config]), self._info()

    def step(self, action):
        if not self.action_space.contains(action):
            raise ValueError(f"action must be an integer in [0, {self.world.n_actions - 1}]; got {action!r}")
        w, a, cfg = self.world, int(action), self.config
        if not w.action_mask[cfg, a]:
            raise ValueError(f"action must be one offered here (info['action_mask'], wall='masked'); got {a}")
        self.config = int(w.next_config[cfg, a])
        self.steps += 1
        self.last_action = a
        terminated = bool(w.terminal[cfg, a])
        truncated = (not terminated) and self.steps >= w.params.max_steps
        obs = int(w.state_of_config[self.config])
        return obs, float(w.reward[cfg, a]), terminated, truncated, self._info(bool(w.wall_hit[cfg, a]))

    def render(self):
        if self.render_mode is None:
            gym.logger.warn(
                "You are calling render method without specifying any render mode; "
                'e.g. gymnasium.make("visrl/GridWorld-v0", render_mode="rgb_array")'
            )
            return None
        return self._render_text() if self.render_mode == "ansi" else self._render_rgb()

    def _visited_goal_cells(self) -> set[tuple[int, int]]:
        w = self.world
        visited = int(w.decode(self.config)[3])
        return {g for i, g in enumerate(w.task_goals) if (visited >> i) & 1}

    def _render_text(self) -> str:
        w, pad = self.world, self.world._pad
        row, col, heading, _ = (int(v) for v in w.decode(self.config))
        grid = np.array(list(".B12ab"))[w.signature_grid[pad:-pad, pad:-pad]]  # signatures 0..5 as characters
        for r, c in self._visited_goal_cells():
            grid[r - 1, c - 1] = "*"
        grid[row - 1, col - 1] = "^>v<"[heading]
        header = "" if self.last_action is None else f"  ({ACTION_NAMES[self.last_action]})"
        return "\n".join([header, *("".join(line) for line in grid)]) + "\n"

    def _render_rgb(self) -> np.ndarray:
        w, px = self.world, self.cell_px
        n = w.size + 2  # one cell of wall on each side
        img = np.empty((n * px, n * px, 3), dtype=np.uint8)
        img[:] = _COLOURS["wall"]
        img[px:-px, px:-px] = _COLOURS["floor"]
        for k in range(2, n - 1):  # grid lines between floor cells
            img[px:-px, k * px] = _COLOURS["line"]
            img[k * px, px:-px] = _COLOURS["line"]
        inset = max(1, px // 8)

        def cell(r, c):  # (row, col) from 1 -> the cell's pixel block, inside its grid lines
            y, x = r * px, c * px
            return img[y + inset : y + px - inset + 1, x + inset : x + px - inset + 1]

        def outline(r, c, colour):  # a frame of width inset around floor
            cell(r, c)[:] = colour
            cell(r, c)[inset:-inset, inset:-inset] = _COLOURS["floor"]

        p = w.params
        if p.show_base:
            outline(*w.start_cell, _COLOURS["base"])
        for (r, c), sig in zip(p.objects, OBJECT_SIGNATURES):
            cell(r, c)[:] = _COLOURS[f"object{sig}"]
        done = self._visited_goal_cells()
        for i, g in reversed(list(enumerate(p.goals))):  # goal 1 drawn last: it wins a shared cell
            colour = _COLOURS[f"goal{i + 1}"]
            if tuple(g) in done:
                outline(*g, colour)
            else:
                cell(*g)[:] = colour
        row, col, heading, _ = (int(v) for v in w.decode(self.config))
        mask = np.rot90(_triangle_north(px), -heading)  # rot90 turns counter-clockwise; headings go clockwise
        img[row * px : (row + 1) * px, col * px : (col + 1) * px][mask] = _COLOURS["agent"]
        return img
