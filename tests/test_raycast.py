"""The ray caster's column-interval path (``counts``) against its full-column reference (``column_counts``)."""

import numpy as np
import pytest

from tests.moves import forward
from visrl.scene import tasks as room
from visrl.vision.cameras import RaycastCamera
from visrl.vision.cameras.agreement import agreement_poses
from visrl.vision.cameras.raycast import raycast_batch


def reference_counts(cam: RaycastCamera, x, y, h=None, heading_rad=None) -> np.ndarray:
    """Per-third counts of the straightforward path: every column cast, every wall tested."""
    return np.add.reduceat(cam.column_counts(x, y, h, heading_rad=heading_rad), cam.edges[:3], axis=1)


def random_poses(task: str, rng, n: int):
    """Lattice starts, the same shifted off the lattice (as after forward moves), and poses
    a forward move away from them; integer headings."""
    x, y, h = room.random_starts(task, rng, n)
    x2, y2 = x + rng.uniform(-0.3, 0.3, n), y + rng.uniform(-0.3, 0.3, n)
    ok = room.inside_room(task, x2, y2)
    x3, y3, _ = forward(task, x, y, h)
    return np.r_[x, x2[ok], x3], np.r_[y, y2[ok], y3], np.r_[h, h[ok], h]


@pytest.mark.parametrize("task", ["one_goal", "two_goal", "corridor"])
@pytest.mark.parametrize("width, height, fov", [(160, 120, 90.0), (800, 600, 90.0), (97, 61, 60.0)])
def test_interval_path_equals_full_columns(task, width, height, fov):
    cam = RaycastCamera(task, width, height, fov)
    rng = np.random.default_rng(3)
    x, y, h = random_poses(task, rng, 1500)
    ref = reference_counts(cam, x, y, h)
    np.testing.assert_array_equal(cam.counts(x, y, h), ref)
    np.testing.assert_array_equal(cam.counts_trusted(x, y, h), ref)
    assert (ref.sum(axis=(1, 2)) > 0).mean() > 0.15  # markers are in view often enough to matter
    # arbitrary compass angles, and the agreement check's poses (near and facing markers,
    # near walls, round the corridor's corner)
    th = rng.uniform(0.0, 2.0 * np.pi, x.size)
    np.testing.assert_array_equal(cam.counts(x, y, heading_rad=th), reference_counts(cam, x, y, heading_rad=th))
    df = agreement_poses(task, 300, np.random.default_rng(4))
    xa, ya, ta = df.x.to_numpy(), df.y.to_numpy(), df.heading_rad.to_numpy()
    np.testing.assert_array_equal(cam.counts(xa, ya, heading_rad=ta), reference_counts(cam, xa, ya, heading_rad=ta))


def test_corridor_occlusion_is_exercised():
    """Poses in the stem looking at the hidden red goal: the interval path casts its columns
    (the goal is in the field of view) and the walls must still hide it, as in the reference."""
    cam = RaycastCamera("corridor", 160, 120)
    red = cam.task.marker("red")
    rng = np.random.default_rng(5)
    x, y = rng.uniform(-0.8, 0.8, 400), rng.uniform(-3.5, 0.5, 400)  # below the opening
    th = np.arctan2(red.centre[0] - x, red.centre[1] - y) + rng.uniform(-0.3, 0.3, 400)
    # the same kernel without its occluding walls sees the goal from every pose: its columns are cast
    no_walls = cam.tables[:6] + (np.zeros((0, 2)), np.zeros((0, 2))) + cam.tables[8:]
    unoccluded = np.zeros((x.size, 3, 2), dtype=np.int64)
    raycast_batch(x, y, np.sin(th), np.cos(th), no_walls, unoccluded)
    assert np.all(unoccluded[:, :, 0].sum(axis=1) > 0)
    got = cam.counts(x, y, heading_rad=th)
    np.testing.assert_array_equal(got, reference_counts(cam, x, y, heading_rad=th))
    assert got[:, :, 0].sum() == 0  # ... and every one was hidden by the stem's walls
    # the same rays from the crossbar do reach the goal
    xs, ys = np.full(50, -2.0), rng.uniform(2.2, 3.8, 50)
    ts = np.arctan2(red.centre[0] - xs, red.centre[1] - ys)
    seen = cam.counts(xs, ys, heading_rad=ts)
    np.testing.assert_array_equal(seen, reference_counts(cam, xs, ys, heading_rad=ts))
    assert np.all(seen[:, :, 0].sum(axis=1) > 0)


def test_only_interior_walls_are_occluder_candidates():
    # the open rooms are convex: no wall can come between a pose and a marker
    occluders = 6  # index of the occluding walls' start points in the kernel's tables
    assert RaycastCamera("one_goal", 32, 24).tables[occluders].shape[0] == 0
    assert RaycastCamera("two_goal", 32, 24).tables[occluders].shape[0] == 0
    # the T's four walls at its two reflex corners (stem sides, crossbar's south walls)
    occ = RaycastCamera("corridor", 32, 24).tables[occluders]
    assert sorted(map(tuple, occ)) == sorted([(1.0, -4.0), (1.0, 1.9), (-4.0, 1.9), (-1.0, 1.9)])


def test_grazing_side_faces_and_marker_edges():
    """Poses beside a marker's plane, looking along the wall: its side face shows in a column
    or two, and the column intervals must include them."""
    cam = RaycastCamera("one_goal", 800, 600)
    m = cam.task.marker("red")
    along = np.r_[np.linspace(-1.5, -0.25, 30), np.linspace(0.25, 1.5, 30)]
    x = m.centre[0] + along
    y = np.full(x.size, m.centre[1] + 0.3)
    th = np.arctan2(m.centre[0] - x, m.centre[1] - y)
    got = cam.counts(x, y, heading_rad=th)
    np.testing.assert_array_equal(got, reference_counts(cam, x, y, heading_rad=th))
    assert got.sum() > 0
    # camera plane through the marker (hull straddles it): open intervals, still exact
    xb, yb = np.full(16, m.centre[0]), np.full(16, -3.5)
    hb = np.arange(16)
    np.testing.assert_array_equal(cam.counts(xb, yb, hb), reference_counts(cam, xb, yb, hb))
