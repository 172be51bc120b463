"""Tests of the noisy pybullet camera and the detection scores (the encoder's own input checks are in test_vision.py)."""

from __future__ import annotations

import numpy as np
import pytest

from visrl.room import engine as room_engine
from visrl.room.noisy_training import train_noisy
from visrl.scene.tasks import Task, get_task
from visrl.vision.cameras import make_camera
from visrl.vision.noise import CameraNoise, preset
from visrl.vision.noisy_camera import (
    TURN_YAW_RATE,
    NoisyCamera,
    confusion,
    detection_poses,
    detection_scores,
    detection_study,
    noise_grid,
    prf,
    summarize_detection,
)

W, H = 48, 36  # tiny renders keep the tests fast


@pytest.fixture(scope="module")
def task():
    return get_task("one_goal")


@pytest.fixture(scope="module")
def base(task):
    cam = make_camera("pybullet", task, width=W, height=H)
    yield cam
    cam.close()


POSES = (np.array([0.0, 0.0, 0.0, 1.0]), np.array([-2.6, -2.6, 0.0, -1.0]), np.array([8, 8, 0, 9]))


def make(task, base, noise=None, rule="rgb", seed=0, **kw):
    return NoisyCamera(task, noise, rule, np.random.default_rng(seed), width=W, height=H, base=base, **kw)


def test_perfect_camera_equals_pybullet_camera(task, base):
    for rule in ("rgb", "yuv"):
        ref = make_camera("pybullet", task, width=W, height=H, rule=rule)
        cam = make(task, base, None, rule)
        np.testing.assert_array_equal(cam.counts(*POSES), ref.counts(*POSES))
        ref.close()


def test_counts_shape_dtype_and_sees_the_marker(task, base):
    c = make(task, base, preset(0.3), "rgb").counts(*POSES)
    assert c.shape == (4, 3, 2) and c.dtype == np.int64
    assert c[0, 1, 0] > 0  # facing the red marker from 1.4 m: red in the centre third


def test_same_seed_same_counts(task, base):
    a = make(task, base, preset(1.0), "yuv", seed=3).counts(*POSES)
    b = make(task, base, preset(1.0), "yuv", seed=3).counts(*POSES)
    np.testing.assert_array_equal(a, b)
    frames = [make(task, base, preset(1.0), "rgb", seed=s).frame(0.0, -2.6, 8) for s in (4, 5)]
    assert np.any(frames[0] != frames[1])


def test_frame_reuse_renders_each_pose_once_but_redraws_noise(task, base):
    cam = make(task, base, CameraNoise(read_noise=20.0), "rgb")
    x, y, h = POSES
    cam.counts(x, y, h)
    assert cam.renders == 3  # poses 0 and 1 are the same
    f1 = cam.frame(0.0, -2.6, 8)
    f2 = cam.frame(0.0, -2.6, 8)
    assert cam.renders == 3
    assert np.any(f1 != f2)  # a new frame of the same scene has new sensor noise
    np.testing.assert_array_equal(cam.clean_frame(0.0, -2.6, 8), base.render(0.0, -2.6, 8)[0])
    off = make(task, base, None, "rgb", cache_mb=0)
    off.counts(x, y, h)
    off.counts(x, y, h)
    assert off.renders == 8


def test_clean_frames_have_no_black_gaps(task, base):
    """Black pixels plus sensor noise look red to the RGB rule; the pybullet camera's eye-plane
    guard keeps them out of the frames (47 % black from (0, 0) at heading 2 without it)."""
    cam = make(task, base)
    for h in (2, 10, 14):
        assert np.all(cam.clean_frame(0.0, 0.0, h).sum(axis=2) > 0), h


def test_turn_inference(task, base):
    cam = make(task, base, CameraNoise(exposure_s=0.2), "rgb")
    x, y = np.array([0.0, 1.0]), np.array([-2.6, 0.0])
    assert cam._yaw_rates(x, y, np.array([8, 0])).tolist() == [0.0, 0.0]
    # drone 0 turned right, drone 1 moved
    assert cam._yaw_rates(x, np.array([-2.6, 0.5]), np.array([9, 0])).tolist() == [TURN_YAW_RATE, 0.0]
    # a call with another number of poses is a hovering frame
    assert cam._yaw_rates(x[:1], y[:1], np.array([10])).tolist() == [0.0]
    # the blurred frame after a turn differs from the hovering one
    still = cam.frame(0.0, -2.6, 8, 0.0)
    moving = cam.frame(0.0, -2.6, 8, TURN_YAW_RATE)
    assert np.any(still != moving)


def test_noisy_camera_bad_arguments(task, base):
    with pytest.raises(ValueError, match="rule"):
        make(task, base, None, "hsv")
    with pytest.raises(ValueError, match="noise"):
        NoisyCamera(task, {"read_noise": 3}, "rgb", width=W, height=H, base=base)
    with pytest.raises(ValueError, match="rng"):
        NoisyCamera(task, CameraNoise(read_noise=3.0), "rgb", None, width=W, height=H, base=base)
    with pytest.raises(ValueError, match="rng"):
        NoisyCamera(task, CameraNoise(read_noise=3.0), "rgb", 42, width=W, height=H, base=base)
    with pytest.raises(ValueError, match="width must be even"):
        NoisyCamera(task, CameraNoise(yuv422=True), "rgb", width=47, height=H)
    with pytest.raises(ValueError, match="base camera"):
        NoisyCamera(task, None, "rgb", width=64, height=48, base=base)
    with pytest.raises(ValueError, match="cache_mb"):
        make(task, base, None, "rgb", cache_mb=-1)
    cam = make(task, base)
    with pytest.raises(ValueError, match="h must be integer"):
        cam.counts(np.array([0.0]), np.array([0.0]), np.array([0.5]))
    with pytest.raises(ValueError, match="h must be integer"):
        cam.counts(np.array([0.0]), np.array([0.0]), np.array([16]))
    with pytest.raises(ValueError, match="same shape|one shape"):
        cam.counts(np.array([0.0, 1.0]), np.array([0.0]), np.array([0]))
    with pytest.raises(ValueError, match="pose"):
        cam.counts(np.array([9.0]), np.array([0.0]), np.array([0]))  # outside the room


def test_confusion_and_prf():
    truth = np.array([[1, 1, 0, 0]], bool)
    mask = np.array([[1, 0, 1, 0]], bool)
    assert confusion(mask, truth) == (1, 1, 1)
    p, r, f = prf(1, 1, 1)
    assert p == 0.5 and r == 0.5 and f == 0.5
    p, r, f = prf(0, 0, 0)
    assert np.isnan(p) and np.isnan(r) and np.isnan(f)
    with pytest.raises(ValueError, match="one shape"):
        confusion(mask, truth[:, :3])


def test_detection_scores_perfect_on_clean_render(base):
    rgb, seg = base.render(0.0, -2.6, 8)
    for rule in ("rgb", "yuv"):
        d = detection_scores(rgb, seg, rule)
        assert d["red_tp"] == int((seg == 1).sum()) > 0
        assert d["red_fp"] == 0 and d["red_fn"] == 0
    with pytest.raises(ValueError, match="rule"):
        detection_scores(rgb, seg, "lab")


def test_detection_study_deterministic_and_summary(task, base):
    poses = {"near": [(0.0, -2.6, 8)], "far": [(0.0, 2.0, 8)]}
    grid = noise_grid(["sensor", "sensor+illumination"], [0.0, 1.0])
    a = detection_study(task, poses, grid, np.random.SeedSequence(7), n_frames=3, base=base)
    b = detection_study(task, poses, grid, np.random.SeedSequence(7), n_frames=3, base=base)
    assert a.equals(b)
    assert len(a) == 2 * 2 * 2 * 3 * 2  # poses x models x (frames) x rules
    s = summarize_detection(a, n_boot=50)
    clean = s[(s.strength == 0) & (s.group == "all")]
    assert np.allclose(clean[["precision", "recall", "f1"]].to_numpy(), 1.0)
    noisy = s[(s.strength == 1.0) & (s.group == "all")]
    assert np.all(noisy.f1 < 1.0)
    assert np.all((s.f1_lo <= s.f1 + 1e-12) & (s.f1 <= s.f1_hi + 1e-12))
    with pytest.raises(ValueError, match="components"):
        noise_grid(["fog"], [0.5])


def test_detection_poses_face_the_marker(task):
    poses = detection_poses(task)
    assert set(poses) == {"near", "far", "oblique"}
    assert poses["near"][0] == (0.0, -2.6, 8) and poses["far"][0] == (0.0, 3.0, 8)  # the marker is at (0, -4)
    assert poses["oblique"][0] == (3.0, -2.6, 11)  # the marker 245 deg away: nearest heading 247.5 deg
    with pytest.raises(ValueError, match="red marker"):
        detection_poses(
            Task(
                name="x",
                outline=task.outline,
                flight_area=task.flight_area,
                markers=(),
                fixed_start=(0, 0, 0),
                goals=("red",),
                fraction_colours=("red",),
            )
        )


def test_train_noisy_smoke_deterministic_and_shared_frames_change_nothing():
    cond = room_engine.RoomCondition(task="one_goal", actions="extended", n_episodes=3, epsilon_every=1, max_steps=25)
    runs, made, renders = [], [], []  # renders: the first camera's after each call
    for shared in (None, None, "first"):  # the third call renders through the first call's camera
        res, cams = train_noisy(
            cond,
            2,
            0,
            noise=preset(0.5).replace(exposure_s=0.0),
            rule="yuv",
            noise_seed=np.random.SeedSequence(3),
            width=W,
            height=H,
            base=made[0] if shared else None,
        )
        runs.append(res.frame[["run", "episode", "steps", "return", "success"]])
        assert len(cams) == 1 and isinstance(cams[0], NoisyCamera) and cams[0].frames >= res.agent_steps
        made += cams
        renders.append(made[0].renders)
    assert runs[0].equals(runs[1]) and runs[0].equals(runs[2])
    assert len(runs[0]) == 6
    assert made[2].renders == 0 and renders[2] == renders[0] > 0  # the same poses again: all from the cache
    assert made[2].base is made[0].base
