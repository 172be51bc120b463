"""The room's step rules and constants, each defined once (thesis §4): reward, goals visited, episode
end, action masks and the move; every room training (simulation, emulated flight, noisy camera)
steps through them.

Interpretation choices (the thesis leaves them open; each is a documented rule, not a tune):

- "Sees" and ``cf`` in the reward refer to the image *after* the action (the image the new
  state is encoded from), and "seeing" a colour means some column has that value.
- The ``"flat"`` variant replaces only the base term (every action -15); the wall-hit
  -100, the vision terms and the +100 stay (``"flat_all"`` also drops the vision terms).
- ``cf`` is the raw pixel total / fraction unit (``reward_fraction="state"``: floored as the state's f);
  the vision terms read the goals visited before the step (``reward_visited="after"``: after it).
- The base term's "goal colour it still needs" is any of the task's goals not yet visited
  (two goals: nothing visited -> either colour; red visited -> blue; blue visited -> red;
  one goal: red; the corridor as two goals, or red only with ``corridor_blue="nothing"``).
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import astuple, dataclass

import numpy as np
from numba import njit

from visrl.core.seeding import counter_uniform
from visrl.core.validation import check_choice, check_range
from visrl.scene.tasks import N_HEADINGS, clip_to_fence, forward_one
from visrl.vision.encoder import encode_one, fraction_level

ACTION_SETS = ("primitive", "extended")
START_MODES = ("fixed", "random")
REWARDS = ("vision", "flat", "flat_all")
#: the reward's readings of docs/method.md §6.4: its cf, and the goals visited its vision terms read
REWARD_FRACTIONS, REWARD_VISITED = ("raw", "state"), ("before", "after")
_VISION, _FLAT_ALL = REWARDS.index("vision"), REWARDS.index("flat_all")  # what reward_one compares with
_STATE, _AFTER = REWARD_FRACTIONS.index("state"), REWARD_VISITED.index("after")
#: the corridor's blue beacon (docs/method.md §6.5): "no_bonus", the two-goal agent without the +100 for
#: visiting blue (thesis §6.1.6's "one exception"); "nothing", it earns nothing and is never visited (original code)
CORRIDOR_BLUE = ("no_bonus", "nothing")

FORWARD, LEFT, RIGHT, OPTION = 0, 1, 2, 3
ACTION_NAMES = ("forward", "left", "right", "option")
N_ACTIONS = {"primitive": 3, "extended": 4}
RED_BIT, BLUE_BIT = 1, 2
COLOUR_BITS = {"red": RED_BIT, "blue": BLUE_BIT}
#: heading change of each action (forward, left, right, option = one right turn)
HEADING_TURN = np.array([0, -1, 1, 1], dtype=np.int64)
HEADING_TURN.setflags(write=False)
TURN_RAD = 2.0 * math.pi / N_HEADINGS

MOTIONS = ("drift", "exact")
#: the untethered drift while yawing, calibrated on real multicopter logs (docs/method.md §3.5,
#: §10.2): the hold drift 0.0800 m/s over a 0.75 s turn, with the hold jitter as its spread
YAW_DRIFT_M, YAW_DRIFT_SIGMA_M = 0.060, 0.0514
DRIFT_STREAM = 6
"""child of a run's env stream the room's drift draws from (the emulator's is 5)"""


@dataclass(frozen=True)
class RoomMotion:
    """How the simulated drone moves (docs/method.md §3.5): ``"drift"`` (default) drifts
    outwards of each turn by ``drift_m`` + N(0, ``sigma_m``) m, as the thesis' JSBSim drone
    drew loops while it yawed, only smaller than the real (tethered) ones; ``"exact"``: a
    move lands on its target and a turn on its spot (the earlier reading)."""

    kind: str = "drift"
    drift_m: float = YAW_DRIFT_M
    sigma_m: float = YAW_DRIFT_SIGMA_M

    def __post_init__(self):
        check_choice("motion", self.kind, MOTIONS)
        check_range("drift_m", self.drift_m, 0.0, 0.5)
        check_range("sigma_m", self.sigma_m, 0.0, 0.5)

    def vector(self) -> np.ndarray:
        """(on, drift_m, sigma_m): what the compiled motion reads."""
        return np.array([self.kind == "drift", self.drift_m, self.sigma_m], dtype=np.float64)


def room_motion(motion) -> RoomMotion:
    """A :class:`RoomMotion` from one, or from its kind ("drift" or "exact")."""
    return motion if isinstance(motion, RoomMotion) else RoomMotion(motion)


@dataclass(frozen=True)
class RewardConstants:
    """The reward constants of thesis §4 (original code's final form)."""

    forward_needed: float = -10.0  # forward while seeing a goal colour still needed
    forward_other: float = -20.0  # forward otherwise
    turn: float = -15.0  # every turn (left, right, option step); every action under the flat penalty
    wall_hit: float = -100.0  # a refused forward move replaces the base term
    fraction_gain: float = 2.0  # weight of cf (raw pixel count / fraction unit) in the vision terms
    visited_seen: float = 10.0  # constant of the penalty for looking at an already visited goal
    new_goal: float = 100.0  # bonus per newly visited goal


def constants_array() -> np.ndarray:
    """:class:`RewardConstants` in field order, the order :func:`reward_one` reads them (``k[0]`` ..)."""
    return np.array(astuple(RewardConstants()), dtype=np.float64)


def reward_rules(reward: str = "vision", fraction: str = "raw", visited: str = "before") -> np.ndarray:
    """The reward's options (checked here) as :func:`reward_one` reads them: their indices in
    :data:`REWARDS`, :data:`REWARD_FRACTIONS` and :data:`REWARD_VISITED`."""
    options = (("reward", reward, REWARDS), ("reward_fraction", fraction, REWARD_FRACTIONS))
    options += (("reward_visited", visited, REWARD_VISITED),)
    return np.array([allowed.index(check_choice(name, v, allowed)) for name, v, allowed in options], dtype=np.int64)


def goals_mask(goals) -> int:
    """Bit mask of a task's goal colours (red 1, blue 2)."""
    return int(sum(COLOUR_BITS[c] for c in goals))


@njit(cache=True, inline="always")
def reward_one(goal_bits, g, g_after, forward, hit, seen_red, seen_blue, cf_red, cf_blue, new_goals, rules, k):
    """The reward of one drone: base term, vision terms over the colours of ``goal_bits``, +100 per new
    goal (``new_goals``: the task's goals only); ``g`` / ``g_after``: the goals visited before / after the
    step, ``cf_*`` raw pixel totals / fraction unit, ``rules`` :func:`reward_rules`, ``k`` :func:`constants_array`."""
    red_goal = (goal_bits & RED_BIT) != 0
    blue_goal = (goal_bits & BLUE_BIT) != 0
    red_done = (g & RED_BIT) != 0
    blue_done = (g & BLUE_BIT) != 0
    needed_seen = (red_goal and seen_red and not red_done) or (blue_goal and seen_blue and not blue_done)
    if forward and rules[0] == _VISION:
        base = k[0] if needed_seen else k[1]
    else:
        base = k[2]
    if hit:
        base = k[3]
    if rules[0] == _FLAT_ALL:  # flat everything: no vision terms
        return base + k[6] * float(new_goals)
    if rules[1] == _STATE:  # each colour's cf floored and capped as the state's f is
        cf_red, cf_blue = float(fraction_level(cf_red)), float(fraction_level(cf_blue))
    if rules[2] == _AFTER:  # the goal visited on this step already counts as visited
        red_done, blue_done = (g_after & RED_BIT) != 0, (g_after & BLUE_BIT) != 0
    vision = 0.0
    # a goal still needed attracts; a visited goal in view repels (turn away from it)
    if red_goal:
        vision += -((k[4] * cf_red + k[5]) if seen_red else 0.0) if red_done else k[4] * cf_red
    if blue_goal:
        vision += -((k[4] * cf_blue + k[5]) if seen_blue else 0.0) if blue_done else k[4] * cf_blue
    return base + vision + k[6] * float(new_goals)


@njit(cache=True, inline="always")
def goals_one(goal_bits, visited, red_now, blue_now):
    """Goals-visited update of one drone: ``(visited_after, new goals)``."""
    now = 0
    if red_now and (goal_bits & RED_BIT) != 0:
        now |= RED_BIT
    if blue_now and (goal_bits & BLUE_BIT) != 0:
        now |= BLUE_BIT
    new = now & ~visited
    return visited | now, int((new & RED_BIT) != 0) + int((new & BLUE_BIT) != 0)


def action_masks(columns, extended, option_active=None) -> np.ndarray:
    """(n, 4) masks an agent chooses with (:func:`masks_one`)."""
    columns = np.asarray(columns)
    n = columns.shape[0]
    active = np.zeros(n, dtype=bool) if option_active is None else option_active
    mask, state_mask = np.empty((n, 4), dtype=bool), np.empty((n, 4), dtype=bool)
    ext, active = (np.array(np.broadcast_to(v, (n,)), dtype=bool) for v in (extended, active))
    _masks_batch(np.all(columns == 0, axis=1), ext, active, mask, state_mask)
    return mask


def state_masks(columns, extended) -> np.ndarray:
    """Actions available in a state as such: the set the Q-learning max over s' runs over."""
    return action_masks(columns, extended)


@njit(cache=True, inline="always")
def masks_one(blind, extended, option_active, mask, state_mask):
    """Masks of one drone into ``mask`` (choice) and ``state_mask`` (the Q-learning max):
    forward, left, right always; the option only where every column is 0 (``blind``) and it
    exists (``extended``); a running option is the only choice."""
    for b in range(3):
        state_mask[b] = True
        mask[b] = not option_active
    state_mask[3] = extended and blind
    mask[3] = option_active or state_mask[3]


@njit(cache=True)
def _masks_batch(blind, extended, option_active, mask, state_mask):
    for i in range(blind.shape[0]):
        masks_one(blind[i], extended[i], option_active[i], mask[i], state_mask[i])


@njit(cache=True)
def normal_pair(u1, u2):
    """Box-Muller: two independent standard normals from two uniforms in [0, 1)."""
    r = math.sqrt(-2.0 * math.log1p(-u1))  # 1 - u1 is in (0, 1]; math's log1p: the same last bit on every CPU
    return r * math.cos(2.0 * math.pi * u2), r * math.sin(2.0 * math.pi * u2)


Kinematics = namedtuple("Kinematics", "area directions look step motion fence keys counters")
"""What a move reads: the flight area's rectangles, the heading directions, the look-ahead and
step (m), the :meth:`RoomMotion.vector`, the geofence (:meth:`visrl.scene.tasks.Task.fence`) and
per drone its drift stream's key and the numbers drawn from it."""


@njit(cache=True)
def outwards(d, turn, cos_psi, sin_psi):
    """(dx, dy) of a drift of ``d`` m outwards of a turn (``turn`` +1 right, -1 left) begun at
    compass heading psi: to the right of the heading in a right turn, which draws the loops
    when the option keeps turning one way (the room's and the emulator's drift while yawing)."""
    return d * turn * cos_psi, -d * turn * sin_psi


@njit(cache=True, inline="always")  # copied into the loop's move stage: it reads a tuple of arrays
def move_one(kin, i, x, y, h, a):
    """Drone ``i`` flies action ``a`` (0..3): ``(x2, y2, h2, hit)``. Forward is
    :func:`visrl.scene.tasks.forward_one`; a turn changes the heading by :data:`HEADING_TURN`
    (the option step is a right turn) and, with ``kin.motion`` on, drifts the drone
    :func:`outwards` of the turn, kept inside ``kin.fence``: two numbers of the drone's drift
    stream per turn."""
    if a == FORWARD:
        x2, y2, hit = forward_one(kin.area, kin.directions[h, 0], kin.directions[h, 1], x, y, kin.look, kin.step)
        return x2, y2, h, hit
    if kin.motion[0] != 0:
        c = kin.counters[i]
        z, _ = normal_pair(counter_uniform(kin.keys[i], c), counter_uniform(kin.keys[i], c + 1))
        kin.counters[i] = c + 2
        # the heading's (sin, cos) from the direction table: exact zeros on the cardinal headings
        dx, dy = outwards(
            kin.motion[1] + kin.motion[2] * z, HEADING_TURN[a], kin.directions[h, 1], kin.directions[h, 0]
        )
        x, y = clip_to_fence(kin.fence, kin.area, x, y, x + dx, y + dy)
    return x, y, (h + HEADING_TURN[a]) % N_HEADINGS, False


@njit(cache=True)
def move_batch(kin, runs, x, y, h, a, x2, y2, h2, hit):
    """:func:`move_one` for the drones ``runs`` (outputs written into the given arrays)."""
    for j in range(x.shape[0]):
        x2[j], y2[j], h2[j], hit[j] = move_one(kin, runs[j], x[j], y[j], h[j], a[j])


@njit(cache=True, inline="always")  # the step rules inlined into the loop: no row views passed (numba refcounts)
def observe_one(
    counts, goal_bits, tracked, visited, a, hit, extended, rules, thresholds, channels, k, state, mask, state_mask
):
    """The step rules of one drone after its move, from the new image's ``counts`` (3, 2); ``state``
    (6), ``mask`` and ``state_mask`` are written. ``goal_bits``: the task's goals (the episode's
    end, the +100); ``tracked``: the colours remembered as visited and rewarded as goals in view
    (the goals, and the corridor's beacon under ``corridor_blue="no_bonus"``); ``thresholds``:
    min_pixels, fraction_unit, red_visited, blue_visited; ``channels``: how the colour fraction
    counts red and blue (:func:`visrl.vision.encoder.fraction_flags`); ``rules``: the reward's
    options (:func:`reward_rules`). Returns ``(visited_after, new_goals, state_index, reward,
    terminal, option_active)``."""
    red_total = counts[0, 0] + counts[1, 0] + counts[2, 0]
    blue_total = counts[0, 1] + counts[1, 1] + counts[2, 1]
    red_now, blue_now = red_total > thresholds[2], blue_total > thresholds[3]
    visited2, _ = goals_one(tracked, visited, red_now, blue_now)
    _, n_new = goals_one(goal_bits, visited, red_now, blue_now)  # the +100 is for the task's goals only
    s = encode_one(counts, visited2, 1 if hit else 0, thresholds[0], thresholds[1], channels[0], channels[1], state)
    seen_red = state[0] == 1 or state[1] == 1 or state[2] == 1
    seen_blue = state[0] == 2 or state[1] == 2 or state[2] == 2
    cf_red, cf_blue = red_total / thresholds[1], blue_total / thresholds[1]
    r = reward_one(tracked, visited, visited2, a == FORWARD, hit, seen_red, seen_blue, cf_red, cf_blue, n_new, rules, k)
    done = (visited2 & goal_bits) == goal_bits  # every goal of the task visited
    blind = state[0] == 0 and state[1] == 0 and state[2] == 0  # every column 0: the option may start or go on
    option_active = a == OPTION and blind and not done
    masks_one(blind, extended, option_active, mask, state_mask)
    return visited2, n_new, s, r, done, option_active


@njit(cache=True)
def observe_batch(counts, goal_bits, tracked, visited, a, hit, extended, rules, thresholds, channels, k, out):
    """:func:`observe_one` for ``n`` drones into ``out`` (state, mask, state_mask, then its returns)."""
    state, mask, state_mask, visited2, n_new, s, reward, done, option_active = out
    for i in range(counts.shape[0]):
        visited2[i], n_new[i], s[i], reward[i], done[i], option_active[i] = observe_one(
            counts[i],
            goal_bits,
            tracked,
            visited[i],
            a[i],
            hit[i],
            extended[i],
            rules[i],
            thresholds,
            channels,
            k,
            state[i],
            mask[i],
            state_mask[i],
        )


@njit(cache=True, inline="always")
def start_one(counts, extended, thresholds, channels, state, mask, state_mask):
    """First observation of an episode (nothing visited, no wall hit): state index; masks written."""
    s = encode_one(counts, 0, 0, thresholds[0], thresholds[1], channels[0], channels[1], state)
    masks_one(state[0] == 0 and state[1] == 0 and state[2] == 0, extended, False, mask, state_mask)
    return s


@njit(cache=True)
def start_batch(counts, extended, thresholds, channels, state, mask, state_mask, s):
    """:func:`start_one` for ``n`` drones."""
    for i in range(counts.shape[0]):
        s[i] = start_one(counts[i], extended[i], thresholds, channels, state[i], mask[i], state_mask[i])
