"""The rule-based baseline controller of docs/method.md §7.1 (thesis ch. 2 §III.C), with exact loop detection.

The controller maps the agent's vision state ``(l, c, r, f, g, h)`` to an action with the fixed
rules of §7.1 instead of a Q-table. Two choices the thesis leaves open (**reconstruction**, §7.1):
"the goal" in the two-goal case is the colour of the first coloured column from the left (so
``2,1,0`` with nothing visited steers towards blue), and a goal in left and right but not centre
is treated like "all three columns" (forward). The thesis excluded looped episodes from its mean:
:func:`rollout` stops an episode as soon as it provably loops, and :func:`summarize` reports the
means with and without them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from visrl.core.seeding import make_rng, run_seed_sequences, split_run_seed
from visrl.core.validation import check_bool, check_choice, check_int, check_range
from visrl.room.autopilot import agent_time
from visrl.room.model import RoomModel
from visrl.room.rules import CORRIDOR_BLUE, FORWARD, LEFT, OPTION, RIGHT
from visrl.scene.tasks import N_HEADINGS, check_pose, get_task, random_starts
from visrl.vision.cameras import make_camera
from visrl.vision.encoder import check_states

WALL_TURNS = ("away", "right")  # after a wall hit (docs/method.md §7.1): away from the goal, or always right
GOAL_COLUMNS = ("first", "any")  # "the goal" (docs/method.md §7.1): the first coloured column's colour, or any
CONTROLLER_TASKS = ("one_goal", "two_goal")  # the thesis defines a controller for these (docs/method.md §7.1)
ROLLOUT_TASKS = CONTROLLER_TASKS + ("corridor",)  # the corridor's state shows red and blue: the two-goal rules

#: the per-episode results of :func:`rollout` that the episode tables keep
EPISODE_COLUMNS = ("steps", "success", "looped", "loop_length", "n_forward", "n_turn", "n_wall_hits")

# the goal colour's columns as a 3-bit pattern (4 left, 2 centre, 1 right) -> action below colour
# fraction 3: 000 unused (nothing seen: the option), 001 right, 010 forward, 011 (centre + right)
# right, 100 left, 101 (left + right, no centre; reconstruction: as all three) forward, 110 left, 111 forward
_PATTERN_ACTION = np.array([RIGHT, RIGHT, FORWARD, RIGHT, LEFT, FORWARD, LEFT, FORWARD], dtype=np.int64)
# after a wall hit, away from the goal's columns: left when the goal is on the right (R or R+C),
# right when it is on the left or centred (the thesis' "Turn away from goal", ch. 2 §III.C)
_AWAY_ACTION = np.array([RIGHT, LEFT, RIGHT, LEFT, RIGHT, RIGHT, RIGHT, RIGHT], dtype=np.int64)


def rule_actions(
    states, n_goals: int, use_option: bool = True, wall_turn: str = "away", goal_columns: str = "first"
) -> np.ndarray:
    """The controller's action for each state ``(..., 6)``: ``n_goals`` 1 (no column may be blue) or 2
    (visited-colour test first); ``goal_columns``: :data:`GOAL_COLUMNS`; ``use_option``: nothing seen
    gives the option (3), else a right turn (2)."""
    check_choice("n_goals", n_goals, (1, 2))
    check_bool("use_option", use_option)
    check_choice("wall_turn", wall_turn, WALL_TURNS)
    check_choice("goal_columns", goal_columns, GOAL_COLUMNS)
    s = check_states(states).reshape(-1, 6)
    cols, frac, visited, hit = s[:, :3], s[:, 3], s[:, 4], s[:, 5]
    if n_goals == 1:
        if np.any(cols == 2):
            raise ValueError(
                "states: column value 2 (blue) cannot occur with n_goals=1 (the one-goal task has only red)"
            )
        if np.any(visited > 1):
            raise ValueError("states: goals visited g must be 0 or 1 with n_goals=1")
    seen = cols > 0
    any_seen = seen.any(axis=1)
    # the first coloured column from the left and its colour (where nothing is seen: column 0, value 0)
    rows, first_col = np.arange(len(s)), np.argmax(seen, axis=1)
    first = cols[rows, first_col]
    goal_mask = seen if goal_columns == "any" else (cols == first[:, None]) & seen
    pattern = goal_mask[:, 0] * 4 + goal_mask[:, 1] * 2 + goal_mask[:, 2]

    actions = _PATTERN_ACTION[pattern]  # fraction < 3
    actions = np.where(frac >= 3, FORWARD, actions)
    actions = np.where(hit == 1, _AWAY_ACTION[pattern] if wall_turn == "away" else RIGHT, actions)
    if n_goals == 2:
        # visited flags: g bit 0 = red, bit 1 = blue; a column of colour c shows a visited goal when bit (c-1) is set
        shows_visited = seen & (((visited[:, None] >> np.maximum(cols - 1, 0)) & 1) == 1)
        seeing = shows_visited.any(axis=1) if goal_columns == "any" else shows_visited[rows, first_col]
        actions = np.where(seeing, RIGHT, actions)
    actions = np.where(any_seen, actions, OPTION if use_option else RIGHT)
    return actions.astype(np.int64)


@dataclass(frozen=True)
class RolloutParams:  # how the rule-based controller is flown in the room
    max_steps: int = 5000  # step limit per episode (docs/method.md §6.6)
    use_option: bool = True  # "nothing seen" steps reported as the option (3), not a right turn (2)
    width: int = 800  # camera image (px); thresholds scale with width x height
    height: int = 600
    fov_deg: float = 90.0  # horizontal field of view (reconstruction, docs/method.md §4.1)
    wall_turn: str = "away"  # the turn after a wall hit, one of WALL_TURNS (docs/method.md §7.1)
    corridor_blue: str = "no_bonus"  # the corridor's beacon, one of visrl.room.rules.CORRIDOR_BLUE (§6.5)
    goal_columns: str = "first"
    """The columns that are "the goal" in "If seeing visited goal" and the one-goal logic (docs/method.md §7.1):
    ``"first"`` those of the first coloured column's colour, ``"any"`` every coloured column (any colour)."""
    record_actions: bool = False  # keep every episode's action sequence
    record_paths: bool = False  # keep every episode's (x, y) after each step, start included

    def __post_init__(self):
        check_int("max_steps", self.max_steps, min_value=1)
        check_int("width", self.width, min_value=3)
        check_int("height", self.height, min_value=1)
        check_range("fov_deg", self.fov_deg, 0.0, 180.0, lo_open=True, hi_open=True)
        check_choice("wall_turn", self.wall_turn, WALL_TURNS)
        check_choice("corridor_blue", self.corridor_blue, CORRIDOR_BLUE)
        check_choice("goal_columns", self.goal_columns, GOAL_COLUMNS)
        for name in ("use_option", "record_actions", "record_paths"):
            check_bool(name, getattr(self, name))


def rollout(task, x0, y0, h0, params: RolloutParams | None = None, camera=None) -> dict:
    """Fly the rule-based controller from many starts at once until goal, loop or step limit.

    Loop detection is exact. The next configuration (position, heading, goals visited, hit
    flag) is a deterministic function of the current one, so an episode that revisits one
    repeats for ever. Positions are compared exactly, not as floats: a forward move adds 0.5 m
    times one of 16 unit vectors, and since u(k + 8) = -u(k) the position is the start plus
    0.5 * sum_k m_k u(k), k = 0..7, with integer counts m_k; the u(k) are linearly independent
    over the rationals (a basis of the 16th cyclotomic field, of degree 8), so equal counts <=>
    equal position. Brent's cycle algorithm per drone (O(1) memory, vectorised) reports a loop
    only on an exact repeat, with its exact period, within a small multiple of (steps to enter
    the loop + loop length).

    ``task``: one of :data:`ROLLOUT_TASKS`; ``x0, y0, h0``: starts (m, heading indices) of equal
    length; ``camera`` (default: the ray caster at ``params``' resolution) is stepped through
    :class:`visrl.room.model.RoomModel`, the environment's own step rules. Returns per-episode
    arrays: the :data:`EPISODE_COLUMNS` (loop_length 0 unless looped), goals_visited, and
    ``actions`` / ``paths`` ((steps + 1, 2)) with ``params.record_actions`` / ``record_paths``.
    """
    params = RolloutParams() if params is None else params
    if not isinstance(params, RolloutParams):
        raise ValueError(f"params must be a RolloutParams or None; got {type(params).__name__}")
    check_choice("task.name", getattr(task, "name", None), ROLLOUT_TASKS)
    # the rule set by the marker colours the state shows: the corridor (red goal, blue beacon)
    # gets the two-goal rules (reconstruction: the thesis defines one and two goals only)
    n_goals = len({m.colour for m in task.markers})
    x = np.array(x0, dtype=float).ravel()
    y = np.array(y0, dtype=float).ravel()
    h = np.array(h0).ravel()
    if not (len(x) == len(y) == len(h)) or len(x) == 0:
        raise ValueError(f"x0, y0, h0 must be non-empty and of equal length; got {len(x)}, {len(y)}, {len(h)}")
    if not np.issubdtype(h.dtype, np.integer) or np.any((h < 0) | (h >= N_HEADINGS)):
        raise ValueError(f"h0 must be heading indices in 0..{N_HEADINGS - 1}; got {h[:5].tolist()}")
    h = h.astype(np.int64)
    check_pose(task, x, y)
    if camera is None:
        camera = make_camera("raycast", task, width=params.width, height=params.height, fov_deg=params.fov_deg)
    # the environment's own step rules (kinematics, camera, encoder, goals update); exact
    # motion: the loop detection below compares exact configurations (steps per axis)
    model = RoomModel(task, camera, extended=params.use_option, corridor_blue=params.corridor_blue, motion="exact")

    n = len(x)
    # the results, filled in as the drones fly (the goals visited are also the running state)
    res = {k: np.zeros(n, dtype=np.int64) for k in (*EPISODE_COLUMNS, "goals_visited")}
    res["success"], res["looped"] = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
    g, steps, n_forward = res["goals_visited"], res["steps"], res["n_forward"]
    hit = np.zeros(n, dtype=np.int64)
    m = np.zeros((n, N_HEADINGS // 2), dtype=np.int64)  # exact position: forward steps per axis
    active = np.ones(n, dtype=bool)
    actions_log = [[] for _ in range(n)] if params.record_actions else None
    paths = [[(x[i], y[i])] for i in range(n)] if params.record_paths else None

    def config(idx):
        return np.column_stack([m[idx], h[idx], g[idx], hit[idx]])

    state = np.asarray(model.start(x, y, h)["state"], dtype=np.int64).copy()
    # Brent: per drone a checkpoint configuration, the current power of two and the
    # steps since the checkpoint
    checkpoint = config(np.arange(n))
    power = np.ones(n, dtype=np.int64)
    lam = np.zeros(n, dtype=np.int64)

    while active.any():
        idx = np.flatnonzero(active)
        a = rule_actions(state[idx], n_goals, params.use_option, params.wall_turn, params.goal_columns)
        if actions_log is not None:
            for i, ai in zip(idx, a):
                actions_log[i].append(int(ai))
        out = model.step(x[idx], y[idx], h[idx], g[idx], a)
        refused = np.asarray(out["hit"], dtype=bool)
        moved = idx[(a == FORWARD) & ~refused]
        hd = h[moved]  # heading of the move (a forward move does not turn)
        np.add.at(m, (moved, hd % 8), np.where(hd < 8, 1, -1))
        x[idx], y[idx], h[idx] = out["x"], out["y"], out["h"]
        if paths is not None:
            for i in idx:
                paths[i].append((x[i], y[i]))
        hit[idx] = refused
        g[idx] = out["visited"]
        state[idx] = out["state"]
        n_forward[idx] += a == FORWARD
        res["n_wall_hits"][idx] += refused
        steps[idx] += 1

        done = np.asarray(out["terminal"], dtype=bool)
        res["success"][idx[done]] = True
        active[idx[done]] = False
        rest = idx[~done]
        cfg = config(rest)
        lam[rest] += 1
        same = np.all(cfg == checkpoint[rest], axis=1)
        res["looped"][rest[same]] = True
        res["loop_length"][rest[same]] = lam[rest[same]]
        active[rest[same]] = False
        move_cp = ~same & (lam[rest] == power[rest])
        cp = rest[move_cp]
        checkpoint[cp] = cfg[move_cp]
        power[cp] *= 2
        lam[cp] = 0
        active[steps >= params.max_steps] = False

    res["n_turn"] = steps - n_forward
    if actions_log is not None:
        res["actions"] = [np.array(al, dtype=np.int64) for al in actions_log]
    if paths is not None:
        res["paths"] = [np.array(pl, dtype=float) for pl in paths]
    return res


def rule_based_episodes(
    task_name: str, n_random: int = 1000, seed: int = 0, params: RolloutParams | None = None, camera=None
) -> pd.DataFrame:
    """One row per episode of the rule-based controller from the fixed start and ``n_random`` random
    starts (from the env stream of run 0 of ``seed``): task, start, episode, x0, y0, h0, the
    :data:`EPISODE_COLUMNS` and time_s (docs/method.md §3.6)."""
    task = get_task(task_name)  # a name, or a Task of that name (e.g. visrl.scene.tasks.wall_sides())
    check_choice("task_name", task.name, CONTROLLER_TASKS)
    check_int("n_random", n_random, min_value=0)
    check_int("seed", seed, min_value=0)
    fx, fy, fh = task.fixed_start
    x, y, h = np.array([fx], dtype=float), np.array([fy], dtype=float), np.array([fh], dtype=np.int64)
    if n_random:
        _, env_ss = split_run_seed(run_seed_sequences(seed, 1)[0])
        rx, ry, rh = random_starts(task, make_rng(env_ss), n_random)
        x, y, h = np.r_[x, rx], np.r_[y, ry], np.r_[h, rh].astype(np.int64)
    res = rollout(task, x, y, h, params=params, camera=camera)
    starts = {"start": ["fixed"] + ["random"] * n_random, "episode": np.r_[0, np.arange(n_random)]}
    df = pd.DataFrame({"task": task.name, **starts, "x0": x, "y0": y, "h0": h, **{k: res[k] for k in EPISODE_COLUMNS}})
    df["time_s"] = agent_time(n_forward=res["n_forward"], n_turn=res["n_turn"])
    return df


def summarize(episodes: pd.DataFrame, max_steps: int = 5000) -> pd.DataFrame:
    """Means per (task, start) without the looped episodes (as the thesis reported them) and with them
    counted at the step limit ``max_steps`` (where they would have ended without loop detection)."""
    need = {"task", "start", "steps", "success", "looped", "time_s"}
    if missing := need - set(episodes.columns):
        raise ValueError(f"episodes must have columns {sorted(need)}; missing {sorted(missing)}")
    check_int("max_steps", max_steps, min_value=1)

    def one(gr: pd.DataFrame) -> dict:
        ok = ~gr["looped"].to_numpy(bool)
        return {
            "n_episodes": len(gr),
            "n_looped": int((~ok).sum()),
            "n_step_limit": int((ok & ~gr["success"].to_numpy(bool)).sum()),
            "looped_fraction": float((~ok).mean()),
            "success_rate": float(gr["success"].mean()),
            "mean_steps_excl_loops": float(gr["steps"][ok].mean()) if ok.any() else float("nan"),
            "mean_steps_loops_at_limit": float(np.where(ok, gr["steps"], max_steps).mean()),
            "mean_time_s_excl_loops": float(gr["time_s"][ok].mean()) if ok.any() else float("nan"),
        }

    return pd.DataFrame(
        [dict(task=t, start=s, **one(gr)) for (t, s), gr in episodes.groupby(["task", "start"], sort=False)]
    )
