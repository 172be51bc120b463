"""Tests of the camera noise model (visrl.vision.noise)."""

from __future__ import annotations

import numpy as np
import pytest

from visrl.vision.noise import (
    PRESET_COMPONENTS,
    CameraNoise,
    apply_motion_blur,
    blur_length_px,
    box_kernel,
    jpeg_round_trip,
    preset,
    yuv422_round_trip,
)


def scene(h: int = 24, w: int = 32) -> np.ndarray:
    """A small test image: grey wall, a red and a blue block, a dark floor strip."""
    img = np.empty((h, w, 3), dtype=np.uint8)
    img[:] = (150, 145, 135)
    img[4:14, 4:12] = (220, 15, 15)
    img[4:14, 18:26] = (15, 15, 220)
    img[18:, :] = (40, 38, 35)
    return img


def test_all_off_is_identity_and_draws_nothing():
    img = scene()
    rng = np.random.default_rng(1)
    state = rng.bit_generator.state
    out = CameraNoise().apply(img, rng, yaw_rate=2.0)
    assert out.dtype == np.uint8 and out.shape == img.shape
    np.testing.assert_array_equal(out, img)
    assert out is not img
    assert rng.bit_generator.state == state


@pytest.mark.parametrize(
    "field,value",
    [
        ("read_noise", 10.0),
        ("shot_noise", 2.0),
        ("illumination", 0.5),
        ("white_balance", 0.2),
        ("white_balance", -0.2),
        ("exposure_s", 0.05),
        ("yuv422", True),
        ("jpeg_quality", 50),
    ],
)
def test_each_component_changes_the_image_alone(field, value):
    img = scene()
    out = CameraNoise(**{field: value}).apply(img, np.random.default_rng(0), yaw_rate=3.0)
    assert out.dtype == np.uint8 and out.shape == img.shape
    assert np.any(out != img), field


@pytest.mark.parametrize(
    "field,zero",
    [
        ("read_noise", 0.0),
        ("shot_noise", 0.0),
        ("illumination", 0.0),
        ("white_balance", 0.0),
        ("exposure_s", 0.0),
        ("yuv422", False),
        ("jpeg_quality", 0),
    ],
)
def test_each_component_off_at_zero(field, zero):
    """With everything else on, setting one component to 0 equals a model built without it."""
    full = preset(0.8)
    img = scene()
    a = full.replace(**{field: zero}).apply(img, np.random.default_rng(5), yaw_rate=3.0)
    kw = {
        f: getattr(full, f)
        for f in ("read_noise", "shot_noise", "illumination", "white_balance", "exposure_s", "yuv422", "jpeg_quality")
    }
    kw[field] = zero
    b = CameraNoise(**kw).apply(img, np.random.default_rng(5), yaw_rate=3.0)
    np.testing.assert_array_equal(a, b)
    c = full.apply(img, np.random.default_rng(5), yaw_rate=3.0)
    assert np.any(a != c), f"{field} at its full value should differ from {field} off"


def test_same_seed_same_image_different_seed_different_image():
    model = preset(1.0)
    img = scene()
    a = model.apply(img, np.random.default_rng(42), yaw_rate=1.0)
    b = model.apply(img, np.random.default_rng(42), yaw_rate=1.0)
    c = model.apply(img, np.random.default_rng(43), yaw_rate=1.0)
    np.testing.assert_array_equal(a, b)
    assert np.any(a != c)


def test_input_not_modified():
    img = scene()
    before = img.copy()
    preset(1.0).apply(img, np.random.default_rng(0), yaw_rate=1.0)
    np.testing.assert_array_equal(img, before)


def test_shot_noise_grows_with_intensity():
    dark = np.full((64, 64, 3), 20, np.uint8)
    bright = np.full((64, 64, 3), 200, np.uint8)
    m = CameraNoise(shot_noise=4.0)
    sd_dark = m.apply(dark, np.random.default_rng(0)).astype(float).std()
    sd_bright = m.apply(bright, np.random.default_rng(0)).astype(float).std()
    # expected std sqrt(4 * I): about 8.9 and 28.3 DN
    assert 7.5 < sd_dark < 10.5
    assert 25.0 < sd_bright < 31.0


def test_read_noise_std():
    img = np.full((64, 64, 3), 128, np.uint8)
    sd = CameraNoise(read_noise=10.0).apply(img, np.random.default_rng(3)).astype(float).reshape(-1, 3).std(axis=0)
    assert np.all((9.0 < sd) & (sd < 11.0))


def test_channels_get_independent_noise():
    img = np.full((64, 64, 3), 128, np.uint8)
    out = CameraNoise(read_noise=10.0).apply(img, np.random.default_rng(3)).astype(float).reshape(-1, 3)
    corr = np.corrcoef(out.T)
    assert np.all(np.abs(corr[np.triu_indices(3, 1)]) < 0.1)


def test_illumination_and_white_balance_gains():
    img = np.full((4, 4, 3), 200, np.uint8)
    out = CameraNoise(illumination=0.5).apply(img)
    assert np.all(out == 100)
    out = CameraNoise(white_balance=0.25).apply(img)
    assert tuple(out[0, 0]) == (250, 200, 150)
    out = CameraNoise(white_balance=-0.25).apply(img)
    assert tuple(out[0, 0]) == (150, 200, 250)


def test_motion_blur_is_horizontal_and_needs_yaw():
    img = np.zeros((9, 21, 3), np.uint8)
    img[:, 10] = 255  # a vertical line
    model = CameraNoise(exposure_s=0.1)
    np.testing.assert_array_equal(model.apply(img, yaw_rate=0.0), img)
    # focal length (21 / 2) / tan(45 deg) = 10.5 px, so 1 rad/s for 0.1 s smears 1.05 px
    assert blur_length_px(1.0, 0.1, 21, 90.0) == pytest.approx(1.05)
    assert blur_length_px(-1.0, 0.1, 21, 90.0) == pytest.approx(1.05)
    out = model.apply(img, yaw_rate=5.0, hfov_deg=90.0)  # 5.25 px smear
    rows_equal = np.all(out == out[:1], axis=(0, 2))
    assert rows_equal.all()  # every row identical: nothing moved vertically
    assert np.count_nonzero(out[0, :, 0]) >= 5
    assert out[0, 10, 0] < 255
    # energy is kept (box kernel sums to 1), up to rounding
    assert abs(int(out[0, :, 0].astype(int).sum()) - 255) <= 6


def test_box_kernel_properties():
    assert box_kernel(0.0).tolist() == [1.0]
    assert box_kernel(1.0).tolist() == [1.0]
    for length in (1.5, 2.0, 3.0, 4.7, 10.0):
        k = box_kernel(length)
        assert k.sum() == pytest.approx(1.0)
        np.testing.assert_allclose(k, k[::-1])
        assert k.size % 2 == 1
    np.testing.assert_allclose(box_kernel(2.0), [0.25, 0.5, 0.25])
    img = np.zeros((2, 5, 3), np.float32)
    assert apply_motion_blur(img, 0.5) is img


def test_yuv422_shares_chroma_between_column_pairs():
    img = np.zeros((2, 4, 3), np.uint8)
    img[:, 0] = (255, 0, 0)
    img[:, 1] = (0, 0, 255)
    img[:, 2:] = (255, 0, 0)
    out = yuv422_round_trip(img)
    # the red/blue pair is mixed to purple, the red/red pair stays red
    assert out[0, 0, 2] > 60 and out[0, 1, 0] > 60
    assert out[0, 2, 0] > 240 and out[0, 2, 2] < 10
    with pytest.raises(ValueError, match="width must be even"):
        CameraNoise(yuv422=True).apply(np.zeros((2, 3, 3), np.uint8))


def test_jpeg_round_trip_keeps_colours_roughly():
    img = scene(48, 64)
    out = jpeg_round_trip(img, 90)
    assert out.shape == img.shape and out.dtype == np.uint8
    assert np.abs(out.astype(int) - img.astype(int)).mean() < 6
    assert out[8, 8, 0] > 180 and out[8, 22, 2] > 180  # red stays red, blue stays blue (RGB order)


@pytest.mark.parametrize(
    "kwargs,name",
    [
        ({"read_noise": -0.1}, "read_noise"),
        ({"read_noise": 65}, "read_noise"),
        ({"shot_noise": 17}, "shot_noise"),
        ({"shot_noise": float("nan")}, "shot_noise"),
        ({"illumination": 0.96}, "illumination"),
        ({"illumination": -0.1}, "illumination"),
        ({"white_balance": 0.6}, "white_balance"),
        ({"white_balance": -0.51}, "white_balance"),
        ({"exposure_s": 0.3}, "exposure_s"),
        ({"exposure_s": -1e-3}, "exposure_s"),
        ({"yuv422": 1}, "yuv422"),
        ({"yuv422": "yes"}, "yuv422"),
        ({"jpeg_quality": 101}, "jpeg_quality"),
        ({"jpeg_quality": -1}, "jpeg_quality"),
        ({"jpeg_quality": 50.0}, "jpeg_quality"),
        ({"read_noise": "3"}, "read_noise"),
    ],
)
def test_bad_strengths_raise(kwargs, name):
    with pytest.raises(ValueError, match=name):
        CameraNoise(**kwargs)


def test_replace_validates():
    with pytest.raises(ValueError, match="illumination"):
        CameraNoise().replace(illumination=2.0)


@pytest.mark.parametrize(
    "image,match",
    [
        (np.zeros((4, 4, 3), np.float32), "got dtype float32"),
        (np.zeros((4, 4), np.uint8), r"got dtype uint8, shape \(4, 4\)"),
        (np.zeros((4, 4, 4), np.uint8), r"got dtype uint8, shape \(4, 4, 4\)"),
        (np.zeros((0, 4, 3), np.uint8), r"got dtype uint8, shape \(0, 4, 3\)"),
        ([[[0, 0, 0]]], "got dtype int64"),
    ],
)
def test_bad_images_raise(image, match):
    with pytest.raises(ValueError, match=r"^image must be a uint8 array of shape \(H, W, 3\) .*" + match):
        preset(0.5).apply(image, np.random.default_rng(0))


def test_apply_argument_checks():
    img = scene()
    with pytest.raises(ValueError, match="rng"):
        CameraNoise(read_noise=3.0).apply(img, None)
    with pytest.raises(ValueError, match="rng"):
        CameraNoise(shot_noise=3.0).apply(img, 7)
    CameraNoise(illumination=0.3).apply(img, None)  # no randomness needed: fine without rng
    with pytest.raises(ValueError, match="yaw_rate"):
        CameraNoise().apply(img, yaw_rate=float("inf"))
    with pytest.raises(ValueError, match="hfov_deg"):
        CameraNoise().apply(img, hfov_deg=0.0)


def test_preset():
    assert preset(0.0).is_off
    assert not preset(0.1).is_off
    full = preset(1.0)
    assert full.read_noise == 24.0 and full.yuv422 and full.jpeg_quality == 20
    only = preset(1.0, "sensor")
    assert only.read_noise > 0 and only.illumination == 0 and not only.yuv422 and only.jpeg_quality == 0
    for c in PRESET_COMPONENTS:
        assert not preset(0.5, (c,)).is_off
    with pytest.raises(ValueError, match="strength"):
        preset(1.5)
    with pytest.raises(ValueError, match="components"):
        preset(0.5, ("fog",))
    with pytest.raises(ValueError, match="components"):
        preset(0.5, ())
