"""Animations: frames of simulated episodes and flight logs, GIF / MP4 output, saving rule."""

import imageio.v3 as iio
import numpy as np
import pandas as pd
import pytest

from visrl.flight.flightlog import FlightLogError, FlightLogWriter, read_log
from visrl.plots import animation as an
from visrl.room import frames
from visrl.room.env import RoomEnv
from visrl.vision.cameras.pybullet_camera import PybulletCamera

W, H = 64, 48  # camera view of the test frames: (48, 64 + 48, 3)
FLIGHT_LOG = an.Path(__file__).resolve().parents[1] / "data" / "flights" / "val_ep300.tlog"


@pytest.fixture(scope="module")
def camera():
    cam = PybulletCamera("one_goal", width=W, height=H)
    yield cam
    cam.close()


def _env_episode(actions, task="one_goal", seed=0):
    """A trajectories-like frame recorded from RoomEnv, and the env (rendering on)."""
    env = RoomEnv(task=task, render_mode="rgb_array", width=80, height=60, render_width=W, render_height=H)
    _, info = env.reset(seed=seed)
    rows = [(0, 0, 0, 0, info["x"], info["y"], info["heading"], -1, 0.0, info["state_index"], 0)]
    for k, a in enumerate(actions, start=1):
        _, r, _, _, info = env.step(a)
        rows.append(
            (0, 0, 0, k, info["x"], info["y"], info["heading"], a, r, info["state_index"], info["goals_visited"])
        )
    cols = ["condition", "run", "episode", "step", "x", "y", "heading", "action", "reward", "state", "goals_visited"]
    return pd.DataFrame(rows, columns=cols), env


def test_room_frame_shape_and_highlight(camera):
    rgb, _ = camera.render(0.0, -2.0, 8)  # facing the red marker on the South wall
    frame = frames.room_frame(
        "one_goal", 0.0, -2.0, np.pi, rgb, state="0,1,0;1;0;0", trail=[(0, 0), (0, -2.0)], action=0, step=4
    )
    assert frame.shape == (H, W + H, 3) and frame.dtype == np.uint8
    cam_panel = frame[:, :W]
    assert np.any(np.all(cam_panel == (255, 0, 0), axis=-1))  # detected red pixels drawn pure red
    assert not np.any(
        np.all(frames.room_frame("one_goal", 0, 0, 0.0, camera.render(0.0, 0.0, 0)[0])[:, :W] == (255, 0, 0), axis=-1)
    )


def test_blank_panel_outside_the_room():
    frame = frames.room_frame("one_goal", 5.0, 5.0, 0.0, None, size=(W, H))
    assert frame.shape == (H, W + H, 3)


def test_action_labels():
    assert [frames.action_label(a) for a in (-1, 0, 1, 2, 3)] == ["start", "forward", "left", "right", "option"]
    with pytest.raises(ValueError, match="action"):
        frames.action_label(7)


def test_env_render_is_the_animation_frame():
    actions = [0, 0, 2, 2, 0, 1]
    traj, env = _env_episode(actions)
    last = env.render()
    frames = an.episode_frames(traj, "one_goal", camera=env._render_camera)
    assert len(frames) == len(actions) + 1
    assert np.array_equal(frames[-1], last)
    env.close()


def test_episode_frames_from_train_and_max_frames(camera):
    from visrl.room.engine import RoomCondition, train

    res = train(
        [RoomCondition(task="one_goal", actions="extended", n_episodes=2)],
        n_runs=2,
        seed=0,
        record_runs=[1],
        record_episodes=[1],
    )
    ep = an.select_episode(res.trajectories)  # one condition, one run, last episode
    assert ep["step"].tolist() == list(range(len(ep)))
    frames = an.episode_frames(ep, "one_goal", camera=camera, max_frames=5)
    assert len(frames) == min(5, len(ep))
    assert all(f.shape == (H, W + H, 3) for f in frames)
    full = an.episode_frames(ep.iloc[:3], "one_goal", camera=camera)
    assert np.array_equal(full[0], frames[0])  # the first step is always kept


def test_select_episode_errors():
    traj, env = _env_episode([0, 1])
    env.close()
    two = pd.concat([traj, traj.assign(run=1)])
    with pytest.raises(ValueError, match="run must be given"):
        an.select_episode(two)
    with pytest.raises(ValueError, match="episode must be one of"):
        an.select_episode(traj, episode=3)
    with pytest.raises(ValueError, match="one episode"):
        an.episode_frames(two, "one_goal")
    with pytest.raises(ValueError, match="columns"):
        an.select_episode(pd.DataFrame({"x": [0.0]}))


def test_flight_frames_replay_a_committed_log(camera):
    steps = read_log(FLIGHT_LOG).steps()
    frames = an.flight_frames(FLIGHT_LOG, camera=camera)
    assert len(frames) == (steps.episode == steps.episode.max()).sum() + 1  # the start and one per step (last episode)
    assert all(f.shape == (H, W + H, 3) for f in frames)
    with pytest.raises(ValueError, match="episode must be one of"):
        an.flight_frames(FLIGHT_LOG, episode=10_000, camera=camera)


def test_flight_log_without_agent_records(tmp_path):
    path = tmp_path / "telemetry_only.tlog"
    t = np.arange(5.0)
    w = FlightLogWriter(path)
    w.telemetry(t, t * 0.1, t * 0.0, -1.0, 0.0, 0.0, 0.0 * t, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0)
    w.close()
    with pytest.raises(FlightLogError, match="agent records"):
        an.flight_frames(path)


def test_gif_bytes_decodes_and_respects_the_size_limit():
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 256, (48, 64, 3), dtype=np.uint8) for _ in range(40)]  # noise: the worst case for a GIF
    data = an.gif_bytes(frames, max_bytes=10**7)
    assert data[:4] == b"GIF8" and len(iio.imread(data, index=None)) == 40
    small = an.gif_bytes(frames, max_bytes=60_000)
    assert len(small) <= 60_000 < len(data)
    assert 0 < len(iio.imread(small, index=None)) < 40
    with pytest.raises(ValueError, match="frames"):
        an.gif_bytes([])
    with pytest.raises(ValueError, match="frames"):
        an.gif_bytes([frames[0], frames[0][:10]])


def test_episode_gif_at_the_default_size_under_2_mb():
    env = RoomEnv(task="two_goal", render_mode="rgb_array", width=80, height=60)  # default render size 240 x 180
    env.reset(seed=0)
    frames = [env.render()]
    for a in [2] * 16 + [0, 0, 0, 1] * 8:  # a turn round, then a walk: 49 frames
        env.step(a)
        frames.append(env.render())
    env.close()
    assert frames[0].shape == (180, 420, 3)
    data = an.gif_bytes(frames)
    assert len(data) <= an.MAX_GIF_BYTES
    # about 3 KB a frame here, so some 600 frames fit in 2 MB; a smaller limit is met by dropping frames
    squeezed = an.gif_bytes(frames, max_bytes=len(data) // 3)
    assert len(squeezed) <= len(data) // 3


def test_animate_saving_rule(tmp_path, monkeypatch):
    from visrl.core import notebook

    frames = [np.full((H, W + H, 3), v, np.uint8) for v in (0, 128, 255)]
    monkeypatch.setattr(notebook, "_mode", {})
    with pytest.raises(ValueError, match="figures_dir must be given"):  # no run resolved: no silent default
        an.animate(frames, "anim")
    assert not (tmp_path / "figures").exists()
    notebook.resolve_outputs("99_x", True, tmp_path / "figures", tmp_path / "x.json")
    an.animate(frames, "anim")  # the run's folder
    assert (tmp_path / "figures" / "anim.gif").read_bytes()[:4] == b"GIF8"
    if an.ffmpeg_available():
        mp4 = tmp_path / "figures" / "anim.mp4"
        assert mp4.stat().st_size > 0 and mp4.read_bytes()[4:8] == b"ftyp"
    an.animate(frames, "other", tmp_path, mp4=False)  # an explicit folder: always written
    assert (tmp_path / "other.gif").exists() and not (tmp_path / "other.mp4").exists()
    with pytest.raises(ValueError, match="name"):
        an.animate(frames, "a/b", tmp_path)


@pytest.mark.skipif(not an.ffmpeg_available(), reason="imageio-ffmpeg not installed")
def test_write_mp4_odd_sizes(tmp_path):
    frames = [np.full((45, 61, 3), v, np.uint8) for v in range(0, 250, 50)]
    path = an.write_mp4(frames, tmp_path / "odd.mp4")
    assert path.stat().st_size > 0 and path.read_bytes()[4:8] == b"ftyp"
    import imageio.v2 as iio2

    reader = iio2.get_reader(path, format="FFMPEG")
    assert reader.count_frames() == len(frames) and reader.get_data(0).shape == (46, 62, 3)  # padded to even sides
    reader.close()


def test_animate_shows_the_saved_gif(tmp_path):
    frames = [np.full((H, W + H, 3), v, np.uint8) for v in (0, 255)]
    img = an.animate(frames)
    assert img.format == "gif" and img.data[:4] == b"GIF8"
    bundle = img._repr_mimebundle_()
    bundle = bundle[0] if isinstance(bundle, tuple) else bundle
    assert "image/gif" in bundle
    img2 = an.animate(frames, "shown", tmp_path, mp4=False)
    assert (tmp_path / "shown.gif").read_bytes() == img2.data
    assert an.animate(frames).data == img2.data  # no name: shown, not saved
