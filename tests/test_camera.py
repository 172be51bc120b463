import math

import numpy as np
import pybullet as p
import pytest

from visrl.scene.tasks import START_LATTICE, direction_table, get_task, in_flight_area, inside_room
from visrl.vision.cameras import PybulletCamera, RaycastCamera, make_camera
from visrl.vision.cameras.agreement import agreement_check, agreement_summary, count_tolerance
from visrl.vision.cameras.base import MARKER_OFFSET
from visrl.vision.encoder import mask_third_counts, pixel_masks

W, H = 160, 120  # reduced test resolution (pybullet: ~6.5 ms per frame)


@pytest.fixture(scope="module")
def pb_one():
    cam = make_camera("pybullet", "one_goal", W, H)
    yield cam
    cam.close()


def test_bad_input():
    with pytest.raises(ValueError, match="kind must be one of"):
        make_camera("opengl", "one_goal")
    with pytest.raises(ValueError, match="task must be one of"):
        make_camera("raycast", "three_goal")
    for kw, name in (
        (dict(width=0), "width"),
        (dict(width=100_000), "width"),
        (dict(height=-5), "height"),
        (dict(fov_deg=0.0), "fov_deg"),
        (dict(fov_deg=180.0), "fov_deg"),
    ):
        with pytest.raises(ValueError, match=name):
            make_camera("raycast", "one_goal", **{"width": W, "height": H, **kw})
    cam = make_camera("raycast", "corridor", W, H)
    with pytest.raises(ValueError, match="pose"):
        cam.counts(2.5, 0.0, 0)  # behind the stem's wall
    with pytest.raises(ValueError, match="exactly one of h"):
        cam.counts(0.0, 0.0, 0, heading_rad=0.0)
    with pytest.raises(ValueError, match="h must be"):
        cam.counts(0.0, 0.0, 16)
    with pytest.raises(ValueError, match="rgb_threshold"):
        make_camera("pybullet", "one_goal", W, H, rgb_threshold=1.5)


def test_vertical_fov_is_converted_for_pybullet():
    # pybullet's computeProjectionMatrixFOV takes the vertical fov: 90 deg horizontal at 4:3
    assert make_camera("raycast", "one_goal", 800, 600).vfov_deg == pytest.approx(2 * math.degrees(math.atan(0.75)))
    assert make_camera("raycast", "one_goal", 800, 600).vfov_deg == pytest.approx(73.7397953)


def test_raycast_matches_hand_projection():
    """Facing the one-goal marker straight on: extent from the pinhole model by hand."""
    cam = RaycastCamera("one_goal", W, H)
    d = 2.0 - MARKER_OFFSET  # camera at (0, -2) facing South, marker face 2 mm off the wall
    u = 2 * np.arange(W) / W - 1  # tan(45 deg) = 1; TinyRenderer samples column left edges
    cols = np.abs(u * d) <= 0.21
    g = 1 / math.tan(math.radians(cam.vfov_deg) / 2)
    ndc_y = 1 - 2 * (np.arange(H) + 1) / H  # ... and row bottom edges
    rows = np.abs(ndc_y * d / g) <= 0.30
    col_counts = cam.column_counts(0.0, -2.0, 8)[0]
    assert np.array_equal(col_counts[:, 0], np.where(cols, rows.sum(), 0))
    assert col_counts[:, 1].sum() == 0
    c = cam.counts(0.0, -2.0, 8)[0]
    assert c[0, 0] == c[2, 0] == 0 and c[1, 0] == cols.sum() * rows.sum()
    # facing away: nothing; quarter turn: marker at the image edge only
    assert cam.counts(0.0, -2.0, 0).sum() == 0


def test_raycast_batched_equals_one_by_one():
    cam = RaycastCamera("two_goal", W, H)
    rng = np.random.default_rng(0)
    x, y, th = rng.uniform(-3.8, 3.8, 50), rng.uniform(-3.9, 3.9, 50), rng.uniform(0, 2 * np.pi, 50)
    batch = cam.counts(x, y, heading_rad=th)
    single = np.stack([cam.counts(x[i], y[i], heading_rad=th[i])[0] for i in range(50)])
    assert np.array_equal(batch, single) and batch.sum() > 0


def test_corridor_walls_occlude_the_red_goal():
    cam = RaycastCamera("corridor", W, H)
    red = get_task("corridor").marker("red")
    for x, y, hidden in ((0.0, 0.0, True), (0.5, 1.5, True), (0.0, 3.0, False), (-2.0, 3.0, False)):
        heading = math.atan2(red.centre[0] - x, red.centre[1] - y)
        seen = cam.counts(x, y, heading_rad=heading)[0, :, 0].sum()
        assert (seen == 0) == hidden, (x, y, seen)


def test_pybullet_render_is_deterministic_and_labelled(pb_one):
    rgb, seg = pb_one.render(0.3, -2.5, heading_rad=3.0)
    assert rgb.shape == (H, W, 3) and rgb.dtype == np.uint8 and seg.shape == (H, W)
    assert set(np.unique(seg)) == {0, 1}
    rgb2, seg2 = pb_one.render(0.3, -2.5, heading_rad=3.0)
    with make_camera("pybullet", "one_goal", W, H) as other:  # a second client renders the same frame
        rgb3, _ = other.render(0.3, -2.5, heading_rad=3.0)
    assert np.array_equal(rgb, rgb2) and np.array_equal(seg, seg2) and np.array_equal(rgb, rgb3)
    # markers pure red, and neither rule takes the walls, floor or ceiling for a colour
    assert np.all(rgb[seg == 1][:, 1:] == 0) and np.all(rgb[seg == 1][:, 0] > 0)
    for rule in ("rgb", "yuv"):
        red, blue = pixel_masks(rgb, rule)
        assert np.array_equal(red, seg == 1) and not blue.any()


def test_background_never_classified_in_any_task():
    for task in ("two_goal", "corridor"):
        with make_camera("pybullet", task, W, H) as cam:
            for x, y, th in ((0.0, 2.5, 0.3), (0.0, -3.0, 3.3), (-0.5, 3.0, 4.7), (0.5, 3.5, 1.6)):
                rgb, seg = cam.render(x, y, heading_rad=th)
                for rule in ("rgb", "yuv"):
                    red, blue = pixel_masks(rgb, rule)
                    assert np.array_equal(red, seg == 1) and np.array_equal(blue, seg == 2)


def test_sampling_convention_is_tinyrenderers(pb_one):
    """The default offsets reproduce the segmentation mask column by column; centre sampling does not."""
    rc = RaycastCamera("one_goal", W, H)
    centre = RaycastCamera("one_goal", W, H, column_offset=0.5, row_offset=0.5)
    rng = np.random.default_rng(1)
    exact, centre_exact = 0, 0
    for _ in range(12):
        x, y = rng.uniform(-1.0, 1.0), rng.uniform(-3.5, -1.0)
        th = math.pi + rng.normal(0, 0.3)
        _, seg = pb_one.render(x, y, heading_rad=th)
        truth = np.stack([(seg == 1).sum(axis=0), (seg == 2).sum(axis=0)], axis=1)
        exact += np.array_equal(rc.column_counts(x, y, heading_rad=th)[0], truth)
        centre_exact += np.array_equal(centre.column_counts(x, y, heading_rad=th)[0], truth)
    assert exact == 12 and centre_exact < 6


def test_pybullet_counts_are_the_rule_counts(pb_one):
    x, y, h = np.array([0.0, 1.0]), np.array([-2.0, -3.0]), np.array([8, 9])
    counts = pb_one.counts(x, y, h)
    rule, mask = pb_one.rule_and_mask_counts(x, y, h)
    rgb, _ = pb_one.render(1.0, -3.0, 9)
    assert np.array_equal(counts, rule) and np.array_equal(counts[1], mask_third_counts(*pixel_masks(rgb)))
    assert counts.shape == (2, 3, 2) and counts[:, :, 0].sum() > 0


#: Positions where a scene vertex lies in the eye plane at some of the 16 headings: the floor and
#: ceiling slabs' corners (0, 0 at headings 2, 10, 14), a wall box's corner (-0.5, -0.4 at 6), and
#: the corridor's reflex corners (x = +-1 facing East/West, y = 1.9 facing North/South).
EYE_PLANE_POSITIONS = {
    "one_goal": [(0.0, 0.0), (-0.5, -0.4), (-2.9, 3.0), (3.0, 2.9)],
    "two_goal": [(0.0, 0.0), (-0.5, -0.4), (-2.9, 3.0), (3.0, 2.9)],
    "corridor": [(0.5, 1.9), (1.0, 3.0), (-1.0, 3.0), (0.0, 1.9), (-0.9, 1.9), (0.0, 0.0)],
}


def _flown_positions(task, rng, n):
    """Seeded positions the drone reaches: start-lattice points, half of them moved 0.5 m along one of
    the 16 headings (diagonal moves leave the lattice)."""
    pts = []
    while len(pts) < n:
        x, y = rng.choice(START_LATTICE, 2)
        if rng.random() < 0.5:
            dx, dy = direction_table()[int(rng.integers(16))]
            x, y = x + 0.5 * dx, y + 0.5 * dy
        if in_flight_area(task, x, y) and inside_room(task, x, y):
            pts.append((float(x), float(y)))
    return pts


@pytest.mark.parametrize("task", ["one_goal", "two_goal", "corridor"])
def test_every_pixel_shows_the_room(task):
    """No pixel is background or black, at all 16 headings (without the camera's eye-plane guard
    47 % of the frame from (0, 0) at heading 2 is black, and corridor walls go missing)."""
    task = get_task(task)
    rng = np.random.default_rng(5)
    with make_camera("pybullet", task, 64, 48) as cam:
        for x, y in EYE_PLANE_POSITIONS[task.name] + _flown_positions(task, rng, 20):
            for h in range(16):
                rgb, seg = cam.render(x, y, h)
                assert np.all(seg >= 0), (x, y, h, "background", float(np.mean(seg < 0)))
                assert np.all(rgb.sum(axis=2) > 0), (x, y, h, "black", float(np.mean(rgb.sum(axis=2) == 0)))
        for _ in range(40):  # continuous poses (the stem's x range lies in every task's flight area)
            x, y, th = rng.uniform(-0.9, 0.9), rng.uniform(-3.9, 3.9), rng.uniform(0, 2 * np.pi)
            rgb, seg = cam.render(x, y, heading_rad=th)
            assert np.all(seg >= 0) and np.all(rgb.sum(axis=2) > 0), (x, y, th)
        # the guard leaves ordinary poses alone and moves the eye by under 0.2 mm where it acts
        assert cam._eye(0.3, -2.5, 3.0) == (0.3, -2.5)
        x, y, th = (0.0, 1.9, 0.0) if task.name == "corridor" else (0.0, 0.0, np.pi / 4)
        ex, ey = cam._eye(x, y, th)
        assert 0 < np.hypot(ex - x, ey - y) < 2e-4


def test_close_disconnects():
    cam = PybulletCamera("one_goal", 16, 12)
    client = cam._client
    cam.close()
    assert not p.isConnected(physicsClientId=client)
    cam.close()  # idempotent


def test_count_tolerance():
    assert count_tolerance(10_000, 800, 600) == 300
    assert count_tolerance(1_000, 800, 600) == 150
    assert count_tolerance(0, 160, 120) == pytest.approx(6.0)


@pytest.mark.parametrize("task", ["one_goal", "two_goal", "corridor"])
def test_cameras_agree(task):
    """Issue 3's bar at the test resolution: state equal >= 98 %, counts within tolerance >= 95 %."""
    df = agreement_check(task, n_poses=300, width=W, height=H, seed=0)
    assert len(df) == 300
    summary = agreement_summary(df).loc[task]
    assert summary.state_equal >= 0.98 and summary.counts_ok >= 0.95, df[~df.agree].to_string()
    # the poses exercise what can go wrong: markers in view, large and cut off, occluded
    rc_cols = [c for c in df.columns if c.startswith("rc_")]
    seen = df[rc_cols].sum(axis=1) > 0
    assert seen.mean() > 0.4
    assert (df.state_raycast.str.split(";").str[1].astype(int) >= 3).sum() >= 10  # close to a marker
    assert set(df.kind) >= {"lattice", "uniform", "facing", "near_wall"}
    if task == "corridor":
        occ = df[df.kind == "occlusion"]
        red = [c for c in rc_cols if c.endswith("_red")]
        assert len(occ) >= 40 and (occ[red].sum(axis=1) == 0).sum() >= 5 and (occ[red].sum(axis=1) > 0).sum() >= 5
    # same seed, same numbers
    if task == "one_goal":
        assert agreement_check(task, n_poses=20, width=W, height=H, seed=0).equals(
            agreement_check(task, n_poses=20, width=W, height=H, seed=0)
        )
