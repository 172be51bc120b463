import re

import numpy as np
import pandas as pd
import pytest

from visrl.scene.tasks import get_task
from visrl.vision import encoder as vision
from visrl.vision.encoder import (
    N_STATES,
    RGB_THRESHOLD_CODE,
    Thresholds,
    column_values,
    encode_state,
    pixel_masks,
    state_from_index,
    state_index,
    state_string,
    third_counts,
    third_edges,
    visited_now,
)


def test_thresholds_scale_with_resolution():
    t = Thresholds.scaled(800, 600)
    assert (t.min_pixels, t.fraction_unit, t.red_visited, t.blue_visited) == (500, 5000, 20000, 15000)
    q = Thresholds.scaled(160, 120)
    assert (q.min_pixels, q.fraction_unit, q.red_visited, q.blue_visited) == pytest.approx((20, 200, 800, 600))
    assert Thresholds.scaled(800, 600, drone=True).min_pixels == 1700
    with pytest.raises(ValueError, match="fraction_unit"):
        Thresholds(fraction_unit=0)
    with pytest.raises(ValueError, match="min_pixels"):
        Thresholds(min_pixels=-1)


def test_rgb_and_yuv_rules():
    img = np.array(
        [[[255, 0, 0], [0, 0, 255], [180, 180, 170], [200, 179, 143], [0, 0, 0], [150, 40, 30], [100, 40, 40]]],
        dtype=np.uint8,
    )
    red, blue = pixel_masks(img, "rgb")
    assert red.tolist() == [[True, False, False, False, False, False, False]]  # 150/220 = 0.68 < 0.75 -> not red
    assert blue.tolist() == [[False, True, False, False, False, False, False]]
    red, _ = pixel_masks(img, "rgb", rgb_threshold=0.6)
    assert red[0, 6] == False and red[0, 5]  # noqa: E712  (100/180 = 0.56)
    # 0.72 lies between the thesis' 75 % (the default) and the flight code's 70 % (RGB_THRESHOLD_CODE)
    between = np.array([[[180, 40, 30]] * 3], dtype=np.uint8)
    assert not pixel_masks(between, "rgb")[0][0, 0]
    assert pixel_masks(between, "rgb", rgb_threshold=RGB_THRESHOLD_CODE)[0][0, 0]
    red, blue = pixel_masks(img, "yuv")
    assert red[0, 0] and blue[0, 1] and not red[0, 2:5].any() and not blue[0, 2:5].any()
    # RGBA input is accepted (pybullet's raw frame)
    rgba = np.concatenate([img, np.full(img.shape[:2] + (1,), 255, np.uint8)], axis=2)
    assert np.array_equal(pixel_masks(rgba)[0], pixel_masks(img)[0])
    for bad in (dict(rgb_threshold=0.3), dict(rgb_threshold=1.0), dict(yuv_chroma=300), dict(yuv_chroma=100)):
        with pytest.raises(ValueError, match=next(iter(bad))):
            pixel_masks(img, **bad)
    with pytest.raises(ValueError, match="rule must be one of"):
        pixel_masks(img, "hsv")
    with pytest.raises(ValueError, match="image"):
        pixel_masks(img.astype(float))


def test_third_counts_use_shared_edges():
    assert third_edges(800).tolist() == [0, 266, 533, 800]
    img = np.zeros((10, 9, 3), np.uint8)
    img[:, 0:2] = (255, 0, 0)  # 2 columns red in the left third
    img[:4, 4] = (0, 0, 255)  # 4 blue pixels in the centre
    img[:, 8] = (255, 0, 0)
    assert third_counts(img).tolist() == [[20, 0], [0, 4], [10, 0]]


def test_column_values_ties_and_minimum():
    counts = np.array([[[501, 501], [500, 0], [10, 600]], [[0, 0], [700, 900], [2000, 1]]])
    assert column_values(counts, 500).tolist() == [[1, 0, 2], [0, 2, 1]]


def test_colour_fraction_per_task():
    c = np.array([[[6000, 4000], [5000, 0], [0, 0]]])
    thr = Thresholds.scaled(800, 600)  # fraction unit 5000

    def fraction(counts, task):
        return encode_state(counts, 0, 0, task, thr)[..., 3].tolist()

    assert fraction(c, get_task("one_goal")) == [2]  # red only: 11000
    assert fraction(c, get_task("two_goal")) == [3]  # 15000
    assert fraction(c, "corridor") == [3]  # the corridor's goal is red, its fraction counts red + blue
    assert fraction(c * 10, "two_goal") == [4]  # capped
    assert fraction(c[:, :, ::-1], "one_goal") == [0]  # blue does not count in the one-goal room
    with pytest.raises(ValueError, match="task"):
        fraction(c, "three_goal")


def _reference_state(counts, task, thr):
    """docs/method.md §5.4 in plain Python: column values (ties to red), then the fraction over the task's
    colours, under fraction="columns" only the colours some column value shows."""
    cols = []
    for red, blue in counts:
        if red >= blue:
            cols.append(1 if red > thr.min_pixels else 0)
        else:
            cols.append(2 if blue > thr.min_pixels else 0)
    counted = 0
    for value, colour in ((1, "red"), (2, "blue")):
        if colour in get_task(task).fraction_colours and (thr.fraction == "task" or value in cols):
            counted += sum(int(c[value - 1]) for c in counts)
    return [*cols, min(int(counted // thr.fraction_unit), 4), 0, 0]


def test_fraction_columns_counts_only_the_colours_the_columns_show():
    """fraction="columns" (docs/method.md §5.4 reading (b)) leaves out a colour no column shows: blue below the
    column minimum, or blue in a column red wins; with one colour in view, or both shown, the two readings agree."""
    thr, cols = Thresholds.scaled(800, 600), Thresholds(fraction="columns").at_size(800, 600)
    assert cols.fraction == "columns" and cols.min_pixels == thr.min_pixels  # at_size scales the counts only
    hidden_blue = np.array([[[2400, 0], [2400, 0], [0, 400]], [[3000, 2500], [0, 0], [0, 0]]])
    shown_both = np.array([[[0, 3000], [0, 0], [3000, 0]], [[4000, 0], [2000, 0], [0, 0]]])
    for task in ("two_goal", "corridor"):
        assert encode_state(hidden_blue, 0, 0, task, thr)[:, 3].tolist() == [1, 1]
        assert encode_state(hidden_blue, 0, 0, task, cols)[:, 3].tolist() == [0, 0]
        np.testing.assert_array_equal(
            encode_state(shown_both, 0, 0, task, cols), encode_state(shown_both, 0, 0, task, thr)
        )
    assert encode_state(hidden_blue, 0, 0, "one_goal", cols)[:, :4].tolist() == [[1, 1, 0, 0], [1, 0, 0, 0]]
    with pytest.raises(ValueError, match="fraction must be one of 'task', 'columns'"):
        Thresholds(fraction="shown")


def test_compiled_encoding_equals_the_plain_reference():
    """Bit for bit on random counts near the thresholds (ties and both colours in view included), under
    both readings of the fraction, which differ on some of these counts."""
    rng = np.random.default_rng(7)
    counts = rng.choice([0, 300, 500, 501, 1600, 2400, 3000, 6000], size=(400, 3, 2))
    for task in ("one_goal", "two_goal", "corridor"):
        got = {}
        for fraction in ("task", "columns"):
            thr = Thresholds(fraction=fraction)
            got[fraction] = encode_state(counts, 0, 0, task, thr)
            assert got[fraction].tolist() == [_reference_state(c, task, thr) for c in counts]
        assert task == "one_goal" or (got["task"] != got["columns"]).any()


def test_visited_and_state():
    thr = Thresholds.scaled(800, 600)
    c = np.array([[[0, 0], [20001, 0], [0, 0]], [[0, 7001], [0, 8000], [0, 0]]])
    r, b = visited_now(c, thr)
    assert r.tolist() == [True, False] and b.tolist() == [False, True]
    s = encode_state(c, [0, 1], [False, True], "two_goal", thr)
    assert s.tolist() == [[0, 1, 0, 4, 0, 0], [2, 2, 0, 3, 1, 1]]
    assert state_string(s[1]) == "2,2,0;3;1;1"
    with pytest.raises(ValueError, match="goals_visited"):
        encode_state(c, 4, 0, "two_goal", thr)
    with pytest.raises(ValueError, match="hit_wall"):
        encode_state(c, 0, 2, "two_goal", thr)


def test_state_index_is_a_bijection():
    idx = np.arange(N_STATES)
    states = state_from_index(idx)
    assert np.array_equal(state_index(states), idx)
    assert state_index([0, 0, 0, 0, 0, 1]) == 1 and state_index([2, 2, 2, 4, 3, 1]) == N_STATES - 1
    assert len({state_string(s) for s in states}) == N_STATES
    with pytest.raises(ValueError, match="state fields"):
        state_index([3, 0, 0, 0, 0, 0])


# -- input checks of the image path -------------------------------------------------------------


@pytest.mark.parametrize(
    "image",
    [
        np.zeros((8, 9, 3), np.float32),
        np.zeros((8, 9, 3), np.int64),
        np.zeros((8, 9, 3), bool),
        np.zeros((8, 9), np.uint8),
        np.zeros((8, 9, 2), np.uint8),
        np.zeros((8, 9, 5), np.uint8),
        np.zeros((2, 8, 9, 3), np.uint8),
    ],
)
@pytest.mark.parametrize("rule", ["rgb", "yuv"])
def test_encoder_rejects_wrong_shape_or_dtype(image, rule):
    allowed = r"^image must be a uint8 array of shape \(H, W, 3\) or \(H, W, 4\)"
    with pytest.raises(ValueError, match=allowed + ".*; got dtype " + str(image.dtype)):
        vision.pixel_masks(image, rule)
    with pytest.raises(ValueError, match=allowed):
        vision.third_counts(image, rule)


def test_encoder_rejects_unknown_rule():
    img = np.zeros((6, 9, 3), np.uint8)
    for bad in ("hsv", "RGB", None, 1):
        with pytest.raises(ValueError, match="rule"):
            vision.pixel_masks(img, bad)
        with pytest.raises(ValueError, match="rule"):
            vision.third_counts(img, bad)


def test_encoder_rule_parameter_ranges():
    img = np.zeros((6, 9, 3), np.uint8)
    with pytest.raises(ValueError, match="rgb_threshold"):
        vision.pixel_masks(img, "rgb", rgb_threshold=0.2)
    with pytest.raises(ValueError, match="yuv_chroma"):
        vision.pixel_masks(img, "yuv", yuv_chroma=300.0)


def test_encoder_rules_on_pure_colours():
    img = np.zeros((3, 9, 3), np.uint8)
    img[:, :3] = (200, 0, 0)
    img[:, 6:] = (0, 0, 200)
    for rule in ("rgb", "yuv"):
        c = vision.third_counts(img, rule)
        assert c.tolist() == [[9, 0], [0, 0], [0, 9]]


@pytest.mark.parametrize("rule", ["rgb", "yuv"])
@pytest.mark.parametrize("shape", [(0, 9, 3), (5, 0, 3)])
def test_encoder_rejects_empty_image(shape, rule):
    # without the check: cv2.error from the YUV rule, silent zero counts from the RGB rule
    allowed = r"^image must be a uint8 array .* with H >= 1 and W >= 3; got dtype uint8, shape "
    for fn in (vision.pixel_masks, vision.third_counts):
        with pytest.raises(ValueError, match=allowed + re.escape(str(shape))):
            fn(np.zeros(shape, np.uint8), rule)


@pytest.mark.parametrize("rule", ["rgb", "yuv"])
def test_encoder_narrow_image_message_names_image(rule):
    with pytest.raises(ValueError, match=r"^image must be .* W >= 3; got dtype uint8, shape \(5, 2, 3\)"):
        vision.third_counts(np.zeros((5, 2, 3), np.uint8), rule)
    assert vision.third_counts(np.zeros((1, 3, 3), np.uint8), rule).tolist() == [[0, 0]] * 3  # smallest allowed


def test_encoder_rejects_non_arrays():
    with pytest.raises(ValueError, match="^image must be"):
        vision.third_counts([[1, 2, 3], [4]])  # ragged: no array at all


def test_mask_third_counts_checks_its_masks():
    ok = np.zeros((4, 6), bool)
    assert vision.mask_third_counts(ok, ok).tolist() == [[0, 0]] * 3
    for red, blue, name in (
        (np.zeros((4, 6), np.uint8), ok, "^red_mask must be"),
        (ok, np.zeros((4, 2), bool), "^blue_mask must be"),
        (ok, np.zeros(6, bool), "^blue_mask must be"),
        (ok, np.zeros((3, 6), bool), "one shape"),
    ):
        with pytest.raises(ValueError, match=name):
            vision.mask_third_counts(red, blue)


def test_fraction_columns_trains_the_same_compiled_and_python_stepped():
    """The room's compiled loop and the Python-stepped model (a camera the loop cannot compile) read
    fraction="columns" alike: the same episodes and Q-tables, bit for bit, in the corridor (red and blue in view)."""
    from visrl.room.engine import RoomCondition, train
    from visrl.vision.cameras import make_camera

    class Wrapped:  # not a RaycastCamera: the loop steps RoomModel in Python
        def __init__(self, task, w, h, fov):
            self.cam = make_camera("raycast", task, w, h, fov)
            self.width, self.height, self.fov_deg, self.task = w, h, fov, task

        def counts(self, x, y, h):
            return self.cam.counts(x, y, h)

    cond = RoomCondition(task="corridor", actions="extended", start="random", n_episodes=4, max_steps=300)
    kw = dict(width=160, height=120, return_q=True, thresholds=Thresholds(fraction="columns"))
    fast, slow = train(cond, 2, 3, **kw), train(cond, 2, 3, camera_factory=Wrapped, **kw)
    pd.testing.assert_frame_equal(fast.frame, slow.frame)
    np.testing.assert_array_equal(fast.q[0], slow.q[0])
