"""The room's step rules and constants, each defined once (thesis §4).

- names: :data:`ACTION_SETS`, :data:`START_MODES`, :data:`REWARDS`, the
  action constants and :data:`ACTION_NAMES`, :data:`N_ACTIONS` (tasks are
  :data:`visrl.room.tasks.TASK_NAMES`, headings :data:`visrl.room.tasks.N_HEADINGS`, the
  state's radix and size :data:`visrl.vision.encoder.RADIX` / ``N_STATES``, cameras
  :data:`visrl.vision.cameras.factory.KINDS`);
- :func:`room_reward`: the reward with all its terms (base -10/-20/-15, wall hit -100, the
  vision terms computed with the goals visited *before* the step, +100 per new goal), the
  ``"flat"`` penalty variant and the corridor variant;
- :func:`update_goals`: the goals-visited update (bit 1 red, bit 2 blue; only the task's
  goals count, so the corridor's blue beacon is never "visited");
- :func:`terminal`: every goal of the task visited;
- :func:`action_masks` / :func:`state_masks`: the actions available to choose from, and in
  a state as such (the Q-learning max).

:class:`visrl.room.model.RoomModel` applies them to ``n`` drones at once; every room
training (simulation, emulated flight, noisy camera) steps through it.

Interpretation choices (the thesis leaves them open; each is a documented rule, not a tune):

- "Sees" and ``cf`` in the reward refer to the image *after* the action (the image the new
  state is encoded from), and "seeing" a colour means some column has that value.
- The ``"flat"`` variant replaces only the base term (every action -15); the wall-hit
  -100, the vision terms and the +100 stay.
- The base term's "goal colour it still needs" is any of the task's goals not yet visited
  (two goals: nothing visited -> either colour; red visited -> blue; blue visited -> red;
  one goal and corridor: red).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from visrl.core.validation import check_choice

ACTION_SETS = ("primitive", "extended")
START_MODES = ("fixed", "random")
REWARDS = ("vision", "flat")

FORWARD, LEFT, RIGHT, OPTION = 0, 1, 2, 3
ACTION_NAMES = ("forward", "left", "right", "option")
N_ACTIONS = {"primitive": 3, "extended": 4}
RED_BIT, BLUE_BIT = 1, 2
COLOUR_BITS = {"red": RED_BIT, "blue": BLUE_BIT}
#: heading change of each action (forward, left, right, option = one right turn)
HEADING_TURN = np.array([0, -1, 1, 1], dtype=np.int64)
HEADING_TURN.setflags(write=False)


@dataclass(frozen=True)
class RewardConstants:
    """The reward constants of thesis §4 (original code's final form)."""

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
    """Reward of thesis §4 for ``n`` drones (all arguments arrays of shape (n,)).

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


def terminal(goal_bits: int, visited) -> np.ndarray:
    """Episode end: every goal of the task (bit mask ``goal_bits``, :func:`goals_mask`) visited."""
    return (np.asarray(visited, dtype=np.int64) & goal_bits) == goal_bits
