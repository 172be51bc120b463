"""The room tasks described once, as data, and the drone's batched kinematics (docs/method.md §3 and §6).

Coordinates: x East, y North, z up, origin at the room's centre on the floor. Headings are
integers 0..15, 22.5 deg apart, compass convention: 0 = North (+y), increasing clockwise,
so heading ``h`` points along ``(sin(theta), cos(theta))`` with ``theta = h * 22.5 deg``.

The corridor's walls (docs/method.md §3.3): the stem's at x = +-1.0, the crossbar's ends at x = +-4.0
and its south walls at y = 1.9, North and South the 8 m room's (the beacon hangs at (0, 4)).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from numba import njit

from visrl.core.validation import check_choice, check_int

TASK_NAMES = ("one_goal", "two_goal", "corridor")
COLOURS = ("red", "blue")
N_HEADINGS = 16

LOOK_AHEAD = 0.6  # forward move: the point this far ahead (m) must be inside the flight area (original code)
STEP = 0.5  # forward move length in metres (original code)
CAMERA_HEIGHT = 1.0  # the drone's camera above the floor (m; reconstruction); markers' centres hang there too
GEOFENCE_M = 0.02  # a drift never takes the drone nearer than this to a wall (m; reconstruction: the autopilot's fence)

# Random starts: x and y on a 0.1 m lattice in [-3.5, 3.4] (70 values each).
START_LATTICE = np.arange(-35, 35) / 10.0

# Inclusive boundary tolerance: lattice points plus 0.5 m steps land exactly on the
# flight-area boundary, where float rounding must not decide the outcome.
_EPS = 1e-9


@dataclass(frozen=True)
class Marker:
    """A coloured rectangle (an A2 sheet in the thesis) on a wall; lengths in metres."""

    colour: str  # "red" or "blue"
    centre: tuple[float, float]  # (x, y) of its centre on the wall face
    normal: tuple[float, float]  # unit vector from the wall into the room (from the wall it sits on)
    z: float = CAMERA_HEIGHT  # height of its centre
    width: float = 0.42
    height: float = 0.60

    @property
    def tangent(self) -> tuple[float, float]:  # the normal turned 90 deg clockwise
        nx, ny = self.normal
        return (ny, -nx)

    def endpoints(self, offset: float = 0.0) -> np.ndarray:  # [[x1, y1], [x2, y2]], offset m along the normal
        c = np.asarray(self.centre, float) + offset * np.asarray(self.normal, float)
        t = np.asarray(self.tangent, float) * (self.width / 2.0)
        return np.stack([c - t, c + t])


@dataclass(frozen=True, eq=False)
class Task:
    """One room task: free space, flight area, markers, start and goals."""

    name: str  # one of TASK_NAMES
    outline: np.ndarray  # (k, 2) vertices of the free space's boundary, counter-clockwise
    # rectangles (xmin, xmax, ymin, ymax), 0.1 m inside the side walls (original code); inside any: inside
    flight_area: tuple[tuple[float, float, float, float], ...]
    markers: tuple[Marker, ...]
    fixed_start: tuple[float, float, int]  # (x, y, heading index)
    goals: tuple[str, ...]  # colours the task must visit (its end, the +100); corridor: ("red",), blue is a beacon
    # colours summed in the state's colour fraction (one goal: red; two goals and corridor: red + blue)
    fraction_colours: tuple[str, ...]
    room_height: float = 3.0  # floor to ceiling, metres
    walls: np.ndarray = field(init=False)  # (n, 4) x1, y1, x2, y2: the outline's edges, free space on the left
    area: np.ndarray = field(init=False)  # flight_area as a (k, 4) float array (what compiled code reads)

    def __post_init__(self):
        outline = np.asarray(self.outline, dtype=float)
        walls = np.concatenate([outline, np.roll(outline, -1, axis=0)], axis=1)
        area = np.asarray(self.flight_area, dtype=np.float64).reshape(-1, 4)
        for name, arr in (("outline", outline), ("walls", walls), ("area", area)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    def __setstate__(self, state):  # unpickled arrays are writable: read-only again, or numba compiles the rules twice
        self.__dict__.update(state)
        self.__post_init__()

    def marker(self, colour: str) -> Marker | None:
        check_choice("colour", colour, COLOURS)
        return next((m for m in self.markers if m.colour == colour), None)

    @property
    def bounds(self) -> tuple[float, float, float, float]:  # (xmin, xmax, ymin, ymax) of the outline
        (xmin, ymin), (xmax, ymax) = self.outline.min(axis=0), self.outline.max(axis=0)
        return float(xmin), float(xmax), float(ymin), float(ymax)

    def fence(self, margin: float = GEOFENCE_M) -> np.ndarray:
        """The flight-area rectangles kept ``margin`` m from the walls: where the autopilot holds a drifting drone."""
        xmin, xmax, ymin, ymax = self.bounds
        rows = [
            (max(a, xmin + margin), min(b, xmax - margin), max(c, ymin + margin), min(d, ymax - margin))
            for a, b, c, d in self.flight_area
        ]
        return np.array(rows, dtype=np.float64).reshape(-1, 4)


def _marker_on_wall(outline: np.ndarray, colour: str, centre: tuple[float, float]) -> Marker:
    """Its normal: the left (free space's) perpendicular of the outline edge its centre lies on."""
    c = np.asarray(centre, float)
    for a, b in zip(outline, np.roll(outline, -1, axis=0)):
        e = b - a
        length = np.hypot(*e)
        t = np.dot(c - a, e) / length**2
        if abs(e[0] * (c - a)[1] - e[1] * (c - a)[0]) / length < 1e-9 and 0.0 < t < 1.0:
            return Marker(colour, (float(c[0]), float(c[1])), (float(-e[1] / length), float(e[0] / length)))
    raise ValueError(f"marker centre {centre} lies on no wall")


_ROOM = np.array([[-4.0, -4.0], [4.0, -4.0], [4.0, 4.0], [-4.0, 4.0]])
_T_SHAPE = np.array(
    [[-1.0, -4.0], [1.0, -4.0], [1.0, 1.9], [4.0, 1.9], [4.0, 4.0], [-4.0, 4.0], [-4.0, 1.9], [-1.0, 1.9]]
)
_OPEN_AREA = ((-3.9, 3.9, -4.0, 4.0),)
_T_AREA = ((-0.9, 0.9, -4.0, 4.0), (-3.9, 3.9, 2.0, 4.0))  # the corridor's stem and crossbar
# name, outline, flight area, markers (colour, centre on a wall), fixed start, goals, fraction colours;
# the corridor's marker positions are a reconstruction
_TASKS = {
    name: Task(name, outline, area, tuple(_marker_on_wall(outline, *m) for m in markers), start, goals, fraction)
    for name, outline, area, markers, start, goals, fraction in (
        ("one_goal", _ROOM, _OPEN_AREA, [("red", (0.0, -4.0))], (0.0, 0.0, 0), ("red",), ("red",)),
        ("two_goal", _ROOM, _OPEN_AREA, [("red", (-4.0, 1.4)), ("blue", (4.0, -1.1))], (0.0, 0.0, 0), COLOURS, COLOURS),
        ("corridor", _T_SHAPE, _T_AREA, [("blue", (0.0, 4.0)), ("red", (4.0, 3.0))], (0.0, -3.0, 8), ("red",), COLOURS),
    )
}
assert tuple(_TASKS) == TASK_NAMES


def get_task(name: str | Task) -> Task:  # a Task is returned as is
    if isinstance(name, Task):
        return name
    check_choice("task", name, TASK_NAMES)
    return _TASKS[name]


def wall_sides(task: Task | str = "two_goal") -> Task:
    """The two-goal layout of thesis ch. 2 §III.A's wall-side sentence (docs/method.md §3.3, reading
    (b): blue "near the northern side of the East wall", red "near the southern side of the West
    wall"): the default's markers mirrored in y. The default follows the start sentence (reading (a))."""
    t = get_task(task)
    mirrored = tuple(_marker_on_wall(t.outline, m.colour, (m.centre[0], -m.centre[1])) for m in t.markers)
    return replace(t, markers=mirrored)


def check_headings(h) -> np.ndarray:
    arr = np.asarray(h)
    # bool is refused (kind "b"); a float NaN fails the rounding, inf the range
    integral = arr.dtype.kind in "iu" or (arr.dtype.kind == "f" and np.all(arr == np.round(arr)))
    if not integral or np.any((arr < 0) | (arr >= N_HEADINGS)):
        raise ValueError(f"h must be integer heading indices in [0, 15]; got {h!r}")
    return arr.astype(np.int64)


def heading_radians(h) -> np.ndarray | float:
    out = check_headings(h) * (2.0 * np.pi / N_HEADINGS)
    return float(out) if np.ndim(out) == 0 else out


# (16, 2) unit vectors (dx, dy) = (sin theta, cos theta) of the heading indices, with exact zeros
# for the cardinal directions, so flying South does not drift x by 1e-16
_THETA = heading_radians(np.arange(N_HEADINGS))
_DIRECTIONS = np.stack([np.sin(_THETA), np.cos(_THETA)], axis=1)
_DIRECTIONS[np.abs(_DIRECTIONS) < 1e-12] = 0.0
_DIRECTIONS.setflags(write=False)


def direction_table() -> np.ndarray:
    return _DIRECTIONS


def in_flight_area(task: Task | str, x, y) -> np.ndarray:
    task = get_task(task)
    x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
    out = np.empty(x.shape, dtype=bool)
    _in_area_batch(task.area, x.ravel().copy(), y.ravel().copy(), out.reshape(-1))
    return out


@njit(cache=True)
def in_area_one(area, x, y):
    """The flight-area rule (inside some rectangle of ``area``, boundary included): the one implementation."""
    for k in range(area.shape[0]):
        if x >= area[k, 0] - _EPS and x <= area[k, 1] + _EPS and y >= area[k, 2] - _EPS and y <= area[k, 3] + _EPS:
            return True
    return False


@njit(cache=True)
def clip_to_fence(fence, area, x_ref, y_ref, x, y):
    """Keep (x, y) inside the flight area shrunk by the geofence (``fence``: :meth:`Task.fence`,
    one rectangle per rectangle of ``area``). A point outside every shrunk rectangle is clipped
    into the one whose flight-area rectangle holds the reference point (x_ref, y_ref), the
    pose before the noisy part of the move (the first such; the nearest if none does)."""
    if fence.shape[0] == 1:
        return min(max(x, fence[0, 0]), fence[0, 1]), min(max(y, fence[0, 2]), fence[0, 3])
    for k in range(fence.shape[0]):
        if x >= fence[k, 0] and x <= fence[k, 1] and y >= fence[k, 2] and y <= fence[k, 3]:
            return x, y
    best, best_d = 0, np.inf
    for k in range(area.shape[0]):
        dx = max(area[k, 0] - x_ref, 0.0, x_ref - area[k, 1])
        dy = max(area[k, 2] - y_ref, 0.0, y_ref - area[k, 3])
        d = dx * dx + dy * dy
        if d <= 1e-18:  # holds the reference point (boundary included)
            best = k
            break
        if d < best_d:
            best, best_d = k, d
    return min(max(x, fence[best, 0]), fence[best, 1]), min(max(y, fence[best, 2]), fence[best, 3])


@njit(cache=True)
def _in_area_batch(area, x, y, out):
    for i in range(x.shape[0]):
        out[i] = in_area_one(area, x[i], y[i])


def wall_distance(task: Task | str, x, y) -> np.ndarray:
    x1, y1, x2, y2 = get_task(task).walls.T
    px, py = np.asarray(x, dtype=float)[..., None], np.asarray(y, dtype=float)[..., None]
    ex, ey = x2 - x1, y2 - y1
    t = np.clip(((px - x1) * ex + (py - y1) * ey) / (ex**2 + ey**2), 0.0, 1.0)
    return np.hypot(px - (x1 + t * ex), py - (y1 + t * ey)).min(axis=-1)


def inside_room(task: Task | str, x, y, margin: float = 1e-6) -> np.ndarray:
    """True where (x, y) is strictly inside the walls (at least ``margin`` m from every wall)."""
    task = get_task(task)
    x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
    x1, y1, x2, y2 = task.walls.T
    px, py = x[..., None], y[..., None]
    # even-odd crossing test with a ray towards +x
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = x1 + (py - y1) * (x2 - x1) / (y2 - y1)
    crossings = np.sum(((y1 > py) != (y2 > py)) & (px < x_cross), axis=-1)
    return (crossings % 2 == 1) & (wall_distance(task, x, y) >= margin)


def check_pose(task: Task | str, x, y) -> None:
    task = get_task(task)
    for name, v in (("x", x), ("y", y)):
        arr = np.asarray(v)
        if arr.dtype.kind not in "iuf" or not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} must be a finite position in metres; got {arr!r}")
    xs, ys = (a.ravel() for a in np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float)))
    bad = ~inside_room(task, xs, ys)
    if np.any(bad):
        xmin, xmax, ymin, ymax = task.bounds
        raise ValueError(
            f"pose (x, y) must be strictly inside the {task.name} room's walls "
            f"(outline within x in [{xmin}, {xmax}], y in [{ymin}, {ymax}]); "
            f"got {[(float(px), float(py)) for px, py in zip(xs[bad][:5], ys[bad][:5])]}"
        )


@njit(cache=True)
def forward_one(area, dx, dy, x, y, look, step):
    """The forward move along the unit vector (dx, dy), the one implementation: refused (hit) when
    the point ``look`` m ahead is outside the flight area, else ``step`` m along it."""
    if not in_area_one(area, x + look * dx, y + look * dy):
        return x, y, True
    return x + step * dx, y + step * dy, False


def random_starts(task: Task | str, rng: np.random.Generator, n: int):
    """``n`` random starts ``(x, y, h)``, drawn in this order (so others can replay it), per start:
    repeat { x index, y index = rng.integers(70) twice } until START_LATTICE[x], START_LATTICE[y]
    is inside the flight area; then heading = rng.integers(16)."""
    task = get_task(task)
    n = check_int("n", n, min_value=0)
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng must be a numpy.random.Generator; got {type(rng).__name__}")
    out = np.empty((n, 3))
    _random_starts(task.area, START_LATTICE, rng, out)
    return out[:, 0].copy(), out[:, 1].copy(), out[:, 2].astype(np.int64)


# compiled (as Python, ~5 % of a room training): numba's integers(0, m) draws numpy's integers(m)
@njit(cache=True)
def _random_starts(area, lattice, rng, out):
    for i in range(out.shape[0]):
        while True:
            xi, yi = rng.integers(0, lattice.shape[0]), rng.integers(0, lattice.shape[0])
            if in_area_one(area, lattice[xi], lattice[yi]):
                break
        out[i, 0], out[i, 1], out[i, 2] = lattice[xi], lattice[yi], rng.integers(0, N_HEADINGS)
