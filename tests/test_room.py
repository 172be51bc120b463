import numpy as np
import pytest

from tests.moves import forward
from visrl.scene import tasks as room
from visrl.scene.tasks import TASK_NAMES, get_task, in_flight_area, inside_room, random_starts


def test_tasks_match_spec():
    one, two, cor = (get_task(n) for n in TASK_NAMES)
    assert [(m.colour, m.centre, m.normal) for m in one.markers] == [("red", (0.0, -4.0), (0.0, 1.0))]
    assert {m.colour: (m.centre, m.normal) for m in two.markers} == {
        "red": ((-4.0, 1.4), (1.0, 0.0)),
        "blue": ((4.0, -1.1), (-1.0, 0.0)),
    }
    assert {m.colour: (m.centre, m.normal) for m in cor.markers} == {
        "blue": ((0.0, 4.0), (0.0, -1.0)),
        "red": ((4.0, 3.0), (-1.0, 0.0)),
    }
    for m in one.markers + two.markers + cor.markers:
        assert (m.z, m.width, m.height) == (1.0, 0.42, 0.60)
    assert one.fixed_start == two.fixed_start == (0.0, 0.0, 0)
    assert cor.fixed_start == (0.0, -3.0, 8)
    assert one.goals == ("red",) and two.goals == ("red", "blue") and cor.goals == ("red",)
    assert cor.fraction_colours == ("red", "blue") and one.fraction_colours == ("red",)
    assert one.room_height == 3.0
    # walls are the outline's edges, free space on their left
    for t in (one, two, cor):
        w = t.walls
        assert np.allclose(w[1:, :2], w[:-1, 2:]) and np.allclose(w[0, :2], w[-1, 2:])
        x, y = t.outline[:, 0], t.outline[:, 1]
        assert 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0  # counter-clockwise


def test_unknown_task():
    with pytest.raises(ValueError, match="task must be one of"):
        get_task("three_goal")


def test_flight_area_and_room():
    one, cor = get_task("one_goal"), get_task("corridor")
    assert np.array_equal(
        in_flight_area(one, [3.9, 3.91, 0.0, 0.0], [4.0, 0.0, -4.0, -4.01]), [True, False, True, False]
    )
    # corridor: stem and crossbar only; walls 0.1 m beyond the flight area
    assert np.array_equal(
        in_flight_area(cor, [0.9, 0.95, 2.0, 2.0, -3.9], [0.0, 0.0, 1.99, 2.0, 3.0]), [True, False, False, True, True]
    )
    assert np.array_equal(inside_room(cor, [0.95, 1.05, 2.0, 3.99], [0.0, 0.0, 1.95, 3.0]), [True, False, True, True])
    with pytest.raises(ValueError, match="pose"):
        room.check_pose(cor, 2.0, 0.0)  # inside the 8 m room, but behind the stem's wall
    with pytest.raises(ValueError, match="pose"):
        room.check_pose(one, 0.0, 4.0)  # on the wall
    with pytest.raises(ValueError, match="finite"):
        room.check_pose(one, np.nan, 0.0)
    room.check_pose(one, [0.0, 3.9], [0.0, -3.99])


def test_headings_and_turns():
    assert room.heading_radians(4) == pytest.approx(np.pi / 2)
    dx, dy = room.direction_table().T
    assert np.allclose(np.hypot(dx, dy), 1)
    assert (dx[0], dy[0], dx[4], dy[4], dx[8], dy[8]) == (0.0, 1.0, 1.0, 0.0, 0.0, -1.0)
    with pytest.raises(ValueError, match="h must be"):
        room.heading_radians(16)


def test_forward_batched():
    one = get_task("one_goal")
    x, y, hit = forward(one, [0.0, 0.0, 3.3, 3.4, 0.0], [0.0, 3.4, 0.0, 0.0, 3.5], [0, 0, 4, 4, 2])
    assert np.allclose(x, [0.0, 0.0, 3.8, 3.4, 0.5 * np.sin(np.pi / 4)])
    assert np.allclose(y, [0.5, 3.9, 0.0, 0.0, 3.5 + 0.5 * np.cos(np.pi / 4)])
    assert np.array_equal(hit, [False, False, False, True, False])
    # the look-ahead, not the step, decides: 3.35 + 0.6 > 3.9 is refused though 3.85 is inside
    assert forward(one, 3.35, 0.0, 4)[2]
    # corridor: the stem's wall refuses a move towards it
    cor = get_task("corridor")
    _, _, hit = forward(cor, [0.5, 0.0], [0.0, 1.6], [4, 0])
    assert np.array_equal(hit, [True, False])


def test_random_starts_lattice_and_draw_order():
    cor = get_task("corridor")
    x, y, h = random_starts(cor, np.random.default_rng(3), 200)
    assert np.all(in_flight_area(cor, x, y))
    assert np.allclose(np.round(x * 10), x * 10) and x.min() >= -3.5 and x.max() <= 3.4
    assert h.min() >= 0 and h.max() <= 15
    # documented draw order, replayed by hand with numpy's scalar draws (the compiled loop must
    # give numpy's numbers and leave the generator where numpy's calls leave it)
    for task, seed, n in [(cor, 3, 200)] + [(t, s, 1 + s % 9) for t in TASK_NAMES for s in range(40)]:
        rng, drawn = np.random.default_rng(seed), np.random.default_rng(seed)
        got = random_starts(task, drawn, n)
        for i in range(n):
            while True:
                xi, yi = rng.integers(70), rng.integers(70)
                if in_flight_area(task, (xi - 35) / 10, (yi - 35) / 10):
                    break
            assert (got[0][i], got[1][i], got[2][i]) == ((xi - 35) / 10, (yi - 35) / 10, rng.integers(16))
        assert drawn.integers(2**40) == rng.integers(2**40)
    # same seed -> same starts
    again = random_starts(cor, np.random.default_rng(3), 200)
    assert all(np.array_equal(a, b) for a, b in zip((x, y, h), again))
    with pytest.raises(ValueError, match="rng"):
        random_starts(cor, 3, 2)


def test_blind_map_data():
    from visrl.plots.room import blind_map_data

    xs, ys, seen = blind_map_data("one_goal", headings=(0, 8), spacing=0.5, width=160, height=120)
    i, j = np.argmin(np.abs(ys)), np.argmin(np.abs(xs))
    assert not seen[0, i, j] and seen[1, i, j]  # room centre: goal behind at heading 0, ahead at 8
    assert not seen[0].any()  # facing North the South-wall goal is never in view
