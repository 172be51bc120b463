import numpy as np
import pytest

from visrl.room import get_task
from visrl.vision import (
    N_STATES, Thresholds, colour_fraction, column_values, encode_state, pixel_masks, state_from_index, state_index,
    state_string, third_counts, third_edges, visited_now,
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
        [[[255, 0, 0], [0, 0, 255], [180, 180, 170], [200, 179, 143], [0, 0, 0], [150, 40, 30], [100, 40, 40]]], dtype=np.uint8
    )
    red, blue = pixel_masks(img, "rgb")
    assert red.tolist() == [[True, False, False, False, False, False, False]]  # 150/220 = 0.68 < 0.70 -> not red
    assert blue.tolist() == [[False, True, False, False, False, False, False]]
    red, _ = pixel_masks(img, "rgb", rgb_threshold=0.6)
    assert red[0, 6] == False and red[0, 5]  # noqa: E712  (100/180 = 0.56)
    red, blue = pixel_masks(img, "yuv")
    assert red[0, 0] and blue[0, 1] and not red[0, 2:5].any() and not blue[0, 2:5].any()
    # RGBA input is accepted (pybullet's raw frame)
    rgba = np.concatenate([img, np.full(img.shape[:2] + (1,), 255, np.uint8)], axis=2)
    assert np.array_equal(pixel_masks(rgba)[0], pixel_masks(img)[0])
    for bad in (dict(rgb_threshold=0.3), dict(rgb_threshold=1.0), dict(yuv_neutral=300), dict(yuv_chroma=100)):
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
    assert colour_fraction(c, get_task("one_goal"), 5000).tolist() == [2]  # red only: 11000
    assert colour_fraction(c, get_task("two_goal"), 5000).tolist() == [3]  # 15000
    assert colour_fraction(c, "corridor", 5000).tolist() == [3]  # corridor counts red + blue
    assert colour_fraction(c * 10, "two_goal", 5000).tolist() == [4]  # capped
    assert colour_fraction(c, ("blue",), 5000).tolist() == [0]
    with pytest.raises(ValueError, match="task_goals"):
        colour_fraction(c, ("green",), 5000)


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
