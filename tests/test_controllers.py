import numpy as np
import pandas as pd
import pytest

from visrl.room.controllers import (
    FORWARD,
    LEFT,
    OPTION,
    RIGHT,
    RolloutParams,
    rule_actions,
    summarize,
)
from visrl.vision.encoder import N_STATES, state_from_index

# ---------------------------------------------------------------------------
# one goal: hand-made states (l, c, r, f, g, h) -> expected action

ONE_GOAL_CASES = [
    # nothing seen -> option (turn right until seen), whatever f/h
    ((0, 0, 0, 0, 0, 0), OPTION),
    ((0, 0, 0, 0, 0, 1), OPTION),
    # after a wall hit -> turn away from the goal, even when the goal is centred/close:
    # left when it is on the right, right when it is on the left or centred
    ((0, 1, 0, 1, 0, 1), RIGHT),
    ((1, 0, 0, 0, 0, 1), RIGHT),
    ((0, 1, 0, 4, 0, 1), RIGHT),
    ((1, 1, 0, 3, 0, 1), RIGHT),
    ((0, 0, 1, 1, 0, 1), LEFT),
    ((0, 1, 1, 3, 0, 1), LEFT),
    # fraction < 3: centre only or all three -> forward
    ((0, 1, 0, 0, 0, 0), FORWARD),
    ((0, 1, 0, 2, 0, 0), FORWARD),
    ((1, 1, 1, 2, 0, 0), FORWARD),
    # left or left+centre -> left
    ((1, 0, 0, 0, 0, 0), LEFT),
    ((1, 1, 0, 2, 0, 0), LEFT),
    # right or right+centre -> right
    ((0, 0, 1, 1, 0, 0), RIGHT),
    ((0, 1, 1, 2, 0, 0), RIGHT),
    # fraction >= 3 -> forward whatever the columns
    ((1, 1, 0, 3, 0, 0), FORWARD),
    ((0, 0, 1, 3, 0, 0), FORWARD),
    ((1, 0, 0, 4, 0, 0), FORWARD),
    # left+right without centre (reconstruction: like all three)
    ((1, 0, 1, 0, 0, 0), FORWARD),
]


@pytest.mark.parametrize("state, expected", ONE_GOAL_CASES)
def test_one_goal_rules(state, expected):
    assert rule_actions(state, n_goals=1)[0] == expected


def test_wall_turn_right_is_the_old_reading():
    """wall_turn="right" (before issue 20) turns right after every wall hit; it changes nothing else."""
    states = np.array([s for s, _ in ONE_GOAL_CASES])
    old, new = rule_actions(states, 1, wall_turn="right"), rule_actions(states, 1)
    hit_seen = (states[:, 5] == 1) & states[:, :3].any(axis=1)
    assert np.all(old[hit_seen] == RIGHT) and np.any(new[hit_seen] == LEFT)
    np.testing.assert_array_equal(old[~hit_seen], new[~hit_seen])
    with pytest.raises(ValueError, match="wall_turn must be one of 'away', 'right'"):
        rule_actions(states, 1, wall_turn="left")
    with pytest.raises(ValueError, match="wall_turn"):
        RolloutParams(wall_turn="left")


def test_without_option_nothing_seen_is_a_right_turn():
    assert rule_actions((0, 0, 0, 0, 0, 0), n_goals=1, use_option=False)[0] == RIGHT
    assert rule_actions((0, 0, 0, 0, 1, 0), n_goals=2, use_option=False)[0] == RIGHT
    # the flag changes nothing else
    states = np.array([s for s, _ in ONE_GOAL_CASES if any(s[:3])])
    np.testing.assert_array_equal(rule_actions(states, 1, False), rule_actions(states, 1, True))


# ---------------------------------------------------------------------------
# two goals: visited-colour test first, then the one-goal logic on the first colour

TWO_GOAL_CASES = [
    # nothing visited: the one-goal logic on either colour
    ((0, 2, 0, 1, 0, 0), FORWARD),
    ((2, 2, 0, 1, 0, 0), LEFT),
    ((0, 0, 1, 0, 0, 0), RIGHT),
    ((0, 0, 0, 0, 0, 0), OPTION),
    # red visited (g=1): red as the first coloured column -> right, however close
    ((1, 0, 0, 0, 1, 0), RIGHT),
    ((0, 1, 0, 4, 1, 0), RIGHT),
    ((1, 1, 1, 2, 1, 0), RIGHT),
    ((1, 2, 0, 1, 1, 0), RIGHT),
    # red visited, blue first from the left -> one-goal logic on blue
    ((2, 1, 0, 1, 1, 0), LEFT),
    ((0, 2, 1, 1, 1, 0), FORWARD),
    ((0, 0, 2, 1, 1, 0), RIGHT),
    ((0, 2, 2, 2, 1, 0), RIGHT),
    ((2, 2, 0, 3, 1, 0), FORWARD),
    # blue visited (g=2): the mirror image
    ((2, 0, 0, 0, 2, 0), RIGHT),
    ((0, 0, 2, 3, 2, 0), RIGHT),
    ((1, 1, 0, 1, 2, 0), LEFT),
    ((0, 1, 2, 1, 2, 0), FORWARD),
    # wall hit with an unvisited colour first -> right
    ((0, 2, 0, 1, 1, 1), RIGHT),
    # "the goal" is the colour of the first coloured column (reconstruction):
    # blue first, red centre, nothing visited -> steer to blue on the left
    ((2, 1, 0, 1, 0, 0), LEFT),
    # red centre, blue right, nothing visited -> the red goal is centred: forward
    ((0, 1, 2, 1, 0, 0), FORWARD),
]


@pytest.mark.parametrize("state, expected", TWO_GOAL_CASES)
def test_two_goal_rules(state, expected):
    assert rule_actions(state, n_goals=2)[0] == expected


def test_two_goal_logic_equals_one_goal_logic_when_nothing_is_visited_and_only_red_is_seen():
    states = np.array([s for s, _ in ONE_GOAL_CASES])
    np.testing.assert_array_equal(rule_actions(states, 2), rule_actions(states, 1))


def test_vectorised_equals_scalar():
    states = np.array([s for s, _ in TWO_GOAL_CASES])
    np.testing.assert_array_equal(rule_actions(states, 2), [rule_actions(s, 2)[0] for s in states])
    assert rule_actions(states, 2).dtype == np.int64


def _reference_action(state, goal_columns):
    """§7.1's two-goal rule list in plain Python (docs/method.md §7.1): "the goal" is the columns of the first
    coloured column's colour ("first") or every coloured column ("any")."""
    *cols, f, g, hit = state
    if not any(cols):
        return OPTION
    first = next(v for v in cols if v)
    is_goal = [v > 0 if goal_columns == "any" else v == first for v in cols]
    shows_visited = [v > 0 and (g >> (v - 1)) & 1 == 1 for v in cols]
    if any(shows_visited) if goal_columns == "any" else shows_visited[cols.index(first)]:
        return RIGHT  # seeing visited goal
    left, centre, right = is_goal
    if hit:  # away from the goal: left when it is on the right only
        return LEFT if right and not left else RIGHT
    if f >= 3 or (centre and left == right) or (left and right):
        return FORWARD
    return LEFT if left else RIGHT


@pytest.mark.parametrize("goal_columns", ["first", "any"])
def test_two_goal_rules_equal_the_plain_reference_on_every_state(goal_columns):
    states = state_from_index(np.arange(N_STATES))
    got = rule_actions(states, 2, goal_columns=goal_columns)
    assert got.tolist() == [_reference_action(s, goal_columns) for s in states.tolist()]


def test_goal_any_colour_is_the_named_reading():
    """goal_columns="any" (docs/method.md §7.1 reading (b)) changes the action only while both colours are in
    view: nothing visited, blue left and red right is one goal spread over left and right (forward, not left
    to blue); red visited, blue centred and red right is seeing the visited goal (right, not forward)."""
    both = np.array([(2, 0, 1, 1, 0, 0), (0, 2, 1, 1, 1, 0)])
    assert rule_actions(both, 2).tolist() == [LEFT, FORWARD]
    assert rule_actions(both, 2, goal_columns="any").tolist() == [FORWARD, RIGHT]
    states = state_from_index(np.arange(N_STATES))
    one_colour = ~((states[:, :3] == 1).any(axis=1) & (states[:, :3] == 2).any(axis=1))
    for n_goals, keep in ((2, one_colour), (1, (states[:, :3] < 2).all(axis=1) & (states[:, 4] < 2))):
        np.testing.assert_array_equal(
            rule_actions(states[keep], n_goals, goal_columns="any"), rule_actions(states[keep], n_goals)
        )
    with pytest.raises(ValueError, match="goal_columns must be one of 'first', 'any'"):
        rule_actions(both, 2, goal_columns="all")
    with pytest.raises(ValueError, match="goal_columns must be one of 'first', 'any'"):
        RolloutParams(goal_columns="all")


@pytest.mark.parametrize(
    "state, n_goals, match",
    [
        ((0, 3, 0, 0, 0, 0), 2, r"column values \(l, c, r\) must be in \[0, 2\]"),
        ((0, 1, 0, 5, 0, 0), 2, r"colour fraction f must be in \[0, 4\]"),
        ((0, 1, 0, 1, 4, 0), 2, r"goals visited g must be in \[0, 3\]"),
        ((0, 1, 0, 1, 0, 2), 2, r"hit wall h must be in \[0, 1\]"),
        ((0, 2, 0, 1, 0, 0), 1, "blue"),
        ((0, 1, 0, 1, 2, 0), 1, "goals visited g must be 0 or 1"),
    ],
)
def test_bad_states(state, n_goals, match):
    with pytest.raises(ValueError, match=match):
        rule_actions(state, n_goals)[0]


def test_bad_arguments():
    with pytest.raises(ValueError, match="n_goals must be one of 1, 2"):
        rule_actions([(0, 1, 0, 1, 0, 0)], 3)
    with pytest.raises(ValueError, match="use_option must be True or False"):
        rule_actions([(0, 1, 0, 1, 0, 0)], 1, use_option="yes")
    with pytest.raises(ValueError, match="states must have shape"):
        rule_actions([(0, 1, 0, 1, 0)], 1)
    with pytest.raises(ValueError, match="states must hold integers"):
        rule_actions([(0, 1, 0.5, 1, 0, 0)], 1)
    with pytest.raises(ValueError, match="max_steps must be an integer"):
        RolloutParams(max_steps=0)


# ---------------------------------------------------------------------------
# rollout with constructed cameras: loops, successes, step limits

from visrl.room.controllers import rollout  # noqa: E402
from visrl.scene.tasks import get_task, wall_sides  # noqa: E402

PX = 1000  # pixels in a column: above the 500 minimum, total far below the fraction/visited counts


class FakeCamera:
    """Counts from a rule on the pose, so loops can be built by hand."""

    width, height, fov_deg = 800, 600, 90.0

    def __init__(self, rule, task):
        self.rule = rule
        self.task = task

    def counts(self, x, y, h):
        out = np.zeros((len(x), 3, 2), dtype=np.int64)
        for i, (xi, yi, hi) in enumerate(zip(x, y, h)):
            out[i] = self.rule(float(xi), float(yi), int(hi))
        return out


def _red(cols, px=PX):
    c = np.zeros((3, 2), dtype=np.int64)
    for k in cols:
        c[k, 0] = px
    return c


def test_turn_oscillation_is_a_loop_of_length_two():
    task = get_task("one_goal")
    # goal in left+centre at even headings, centre+right at odd ones: left, right, left, ...
    cam = FakeCamera(lambda x, y, h: _red([0, 1]) if h % 2 == 0 else _red([1, 2]), task)
    res = rollout(task, [0.0], [0.0], np.array([0]), camera=cam)
    assert res["looped"][0] and not res["success"][0]
    assert res["loop_length"][0] == 2
    assert res["steps"][0] <= 4  # Brent's test finds it within 2 (pre-period + length)
    assert res["n_forward"][0] == 0


def test_spinning_with_nothing_in_view_is_a_loop_of_sixteen_turns():
    task = get_task("two_goal")
    cam = FakeCamera(lambda x, y, h: np.zeros((3, 2), dtype=np.int64), task)
    res = rollout(task, [1.0, -2.0], [0.5, 3.0], np.array([3, 15]), camera=cam)
    assert res["looped"].all()
    np.testing.assert_array_equal(res["loop_length"], [16, 16])
    np.testing.assert_array_equal(res["n_forward"], [0, 0])


def test_loop_through_diagonal_moves_is_found_despite_float_rounding():
    # forward NE, turn round (8 rights), forward SW, turn round, ... sin(45 deg) and
    # -sin(225 deg) differ in the last bit, so the float position drifts each cycle and
    # never repeats exactly; the integer step counts do.
    task = get_task("one_goal")
    x0, y0 = 0.3, -0.2

    def rule(x, y, h):
        at_start = np.hypot(x - x0, y - y0) < 0.25
        if (at_start and h == 2) or (not at_start and h == 10):
            return _red([1])  # centre: forward
        return _red([2])  # right only: turn right

    res = rollout(
        task, [x0], [y0], np.array([2]), camera=FakeCamera(rule, task), params=RolloutParams(record_actions=True)
    )
    assert res["looped"][0]
    assert res["loop_length"][0] == 18
    acts = res["actions"][0]
    np.testing.assert_array_equal(acts[:18], [FORWARD] + [RIGHT] * 8 + [FORWARD] + [RIGHT] * 8)
    # the float positions after one cycle differ from the start: exact float equality would miss it
    from tests.moves import forward

    x, y, h = np.array([x0]), np.array([y0]), np.array([2])
    x, y, _ = forward(task, x, y, h)
    h = np.array([10])
    x, y, _ = forward(task, x, y, h)
    assert (x[0], y[0]) != (x0, y0) and abs(x[0] - x0) < 1e-12


def test_wall_loop_turn_away_turn_back_forward():
    # goal straight ahead at heading 0 only when nothing blocks; at heading 1 the goal is on
    # the left. Facing the North wall: forward refused (hit) -> right (away) -> left (back)
    # -> forward refused -> ... a 3-step loop near the wall.
    task = get_task("one_goal")
    cam = FakeCamera(lambda x, y, h: _red([1]) if h == 0 else _red([0]), task)
    res = rollout(task, [0.0], [3.7], np.array([0]), camera=cam, params=RolloutParams(record_actions=True))
    assert res["looped"][0]
    assert res["loop_length"][0] == 3
    assert res["n_wall_hits"][0] >= 1
    np.testing.assert_array_equal(res["actions"][0][:4], [FORWARD, RIGHT, LEFT, FORWARD])


def test_success_and_step_limit():
    task = get_task("one_goal")
    big = FakeCamera(lambda x, y, h: _red([0, 1, 2], px=8000), task)  # 24,000 red pixels: visited
    res = rollout(task, [0.0], [0.0], np.array([0]), camera=big)
    assert res["success"][0] and not res["looped"][0] and res["steps"][0] == 1
    ahead = FakeCamera(lambda x, y, h: _red([1]), task)  # always centred: fly North
    res = rollout(task, [0.0], [-3.0], np.array([0]), camera=ahead, params=RolloutParams(max_steps=3))
    assert not res["success"][0] and not res["looped"][0]
    assert res["steps"][0] == 3 and res["n_forward"][0] == 3


def test_rollout_bad_input():
    task = get_task("one_goal")
    cam = FakeCamera(lambda x, y, h: _red([1]), task)
    with pytest.raises(ValueError, match="h0 must be heading indices"):
        rollout(task, [0.0], [0.0], np.array([16]), camera=cam)
    with pytest.raises(ValueError, match="equal length"):
        rollout(task, [0.0, 1.0], [0.0], np.array([0]), camera=cam)
    with pytest.raises(ValueError, match="strictly inside"):
        rollout(task, [5.0], [0.0], np.array([0]), camera=cam)
    with pytest.raises(ValueError, match="task.name must be one of"):
        rollout(type("T", (), {"name": "maze"})(), [0.0], [-3.0], np.array([8]), camera=cam)
    with pytest.raises(ValueError, match="params must be"):
        rollout(task, [0.0], [0.0], np.array([0]), camera=cam, params={"max_steps": 3})


# ---------------------------------------------------------------------------
# the real room (ray-cast camera, 800 x 600, 90 deg)

from visrl.room.controllers import rule_based_episodes  # noqa: E402


@pytest.mark.parametrize("task", ["one_goal", "two_goal"])
def test_fixed_start_completes_the_task_without_looping(task):
    # docs/method.md §4.1: with the 90 deg field of view the controller completes the two-goal
    # fixed start (with 80 deg it oscillates for ever)
    df = rule_based_episodes(task, n_random=0)
    row = df.iloc[0]
    assert row.start == "fixed" and bool(row.success) and not bool(row.looped)
    assert row.steps == row.n_forward + row.n_turn
    assert row.time_s == pytest.approx(row.steps * 1.0)  # every step at the 1 s floor (docs/method.md §3.6)


def test_random_starts_are_seeded_and_summary_matches_the_episodes():
    a = rule_based_episodes("two_goal", n_random=40, seed=3)
    b = rule_based_episodes("two_goal", n_random=40, seed=3)
    pd.testing.assert_frame_equal(a, b)
    c = rule_based_episodes("two_goal", n_random=40, seed=4)
    assert not np.array_equal(a[["x0", "y0", "h0"]].to_numpy(), c[["x0", "y0", "h0"]].to_numpy())
    assert (a.start == "random").sum() == 40
    # every episode ends in exactly one way
    ended = a.success.astype(int) + a.looped.astype(int) + (a.steps >= 5000).astype(int)
    assert (ended == 1).all()
    s = summarize(a).set_index("start").loc["random"]
    r = a[a.start == "random"]
    assert s.n_looped == r.looped.sum()
    assert s.mean_steps_excl_loops == pytest.approx(r.steps[~r.looped].mean())
    assert s.mean_steps_loops_at_limit == pytest.approx(np.where(r.looped, 5000, r.steps).mean())


def test_summary_bad_input():
    with pytest.raises(ValueError, match="episodes must have columns"):
        summarize(pd.DataFrame({"steps": [1]}))
    with pytest.raises(ValueError, match="task_name must be one of 'one_goal', 'two_goal'"):
        rule_based_episodes("corridor")
    with pytest.raises(ValueError, match="n_random must be an integer"):
        rule_based_episodes("one_goal", n_random=-1)


def test_wall_sides_layout():
    """docs/method.md §3.3 reading (b): red south-west, blue north-east (the default mirrored in y);
    the rule-based episodes take it as the two-goal task."""
    t, d = wall_sides(), get_task("two_goal")
    assert t.marker("red").centre == (-4.0, -1.4) and t.marker("blue").centre == (4.0, 1.1)
    assert [m.normal for m in t.markers] == [m.normal for m in d.markers]
    assert t.fixed_start == d.fixed_start and get_task("two_goal").marker("red").centre == (-4.0, 1.4)
    ep = rule_based_episodes(t, n_random=3, seed=0)
    assert set(ep.task) == {"two_goal"} and len(ep) == 4


def test_readings_table_flies_both_goal_readings_from_the_same_starts():
    """Notebook 07's controller row: per run the same seeded random starts under both readings (an alternative
    equal to the default differs by exactly 0), the thesis' mean steps without loops and the looped share."""
    from visrl.chapters import ch07_readings as rdg

    same = rdg.Reading("same", "§7.1", "controller", {}, {"goal_columns": "first"}, "looped")
    row = next(r for r in rdg.READINGS if r.id == "controller_goal")
    t = rdg.measure_readings(3, 0, episodes_scale=0.05, width=160, readings=(same, row)).set_index("id")
    assert t.loc["same", ["steps_diff", "steps_lo", "metric_diff"]].tolist() == [0, 0, 0]
    assert (t.n_runs == 3).all() and t.loc["controller_goal", "metric"] == rdg.READING_METRICS["looped"]
    assert np.isfinite(t.loc["controller_goal", ["steps_diff", "metric_diff"]].astype(float)).all()
    assert 0 <= t.loc["controller_goal", "metric_default"] <= 1
