"""Flights you can watch: an episode's frames (:func:`visrl.room.frames.room_frame`) as an animated GIF / MP4, shown
inline (also under papermill and nbval).

:func:`episode_frames` draws a simulated episode: row ``step`` k is the pose after action k (step 0: the start,
action -1). :func:`flight_frames` replays a flight log, a frame per agent step at the pose interpolated at its time
(room x = NED east, room y = NED north, heading = ATTITUDE yaw) with the state the agent read. The camera view is
rendered at the flown pose, so with delayed perception it can differ from the state shown: that difference is the
delay."""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from visrl.core import notebook
from visrl.core.io import atomic_path, atomic_write
from visrl.core.validation import check_choice, check_int
from visrl.flight.flightlog import FlightLogError, read_log
from visrl.room.frames import DEFAULT_SIZE, room_frame
from visrl.scene.tasks import N_HEADINGS, Task, get_task, inside_room
from visrl.vision.cameras.pybullet_camera import PybulletCamera
from visrl.vision.encoder import state_from_index, state_string

#: largest GIF :func:`gif_bytes` writes by default (the figures' limit: 2 MB)
MAX_GIF_BYTES = 2_000_000
#: :func:`gif_bytes` drops frames only while more than this many remain; then it scales down
MIN_FRAMES = 24
#: frames per second of the animations (an agent step is about a second of real flight)
DEFAULT_FPS = 4.0


def select_episode(
    trajectories: pd.DataFrame, condition: int | None = None, run: int | None = None, episode: int | None = None
) -> pd.DataFrame:
    """The rows of one recorded episode by step (``condition``, ``run``: None if only one; ``episode`` None: the last)."""
    need = {"condition", "run", "episode", "step", "x", "y", "heading", "action", "state"}
    if not isinstance(trajectories, pd.DataFrame) or not need <= set(trajectories.columns):
        raise ValueError(
            f"trajectories must be a DataFrame with columns {sorted(need)} (train(..., record_runs, record_episodes).trajectories)"
        )
    df = trajectories
    for col, value in (("condition", condition), ("run", run), ("episode", episode)):
        present = sorted(df[col].unique().tolist())
        if value is None and present and (col == "episode" or len(present) == 1):
            value = present[-1]  # the only one, or the last recorded episode
        elif value is None:
            raise ValueError(f"{col} must be given: the trajectories hold {col}s {present}")
        df = df[df[col] == check_choice(col, value, present)]
    return df.sort_values("step", kind="stable").reset_index(drop=True)


def episode_frames(
    episode: pd.DataFrame, task: Task | str, *, camera=None, max_frames: int | None = None
) -> list[np.ndarray]:
    """Frames of one simulated episode (rows of :func:`select_episode`), rendered with ``camera`` (else one of
    :data:`visrl.room.frames.DEFAULT_SIZE`); ``max_frames`` renders that many steps evenly spread (the trail still
    shows every step)."""
    keys = [c for c in ("condition", "run", "episode") if c in episode.columns]
    if keys and len(episode.groupby(keys)) > 1:
        raise ValueError(
            "episode must hold one episode; cut it with select_episode(trajectories, condition, run, episode)"
        )
    if len(episode) == 0:
        raise ValueError("episode must hold at least one step")
    ep = episode.sort_values("step", kind="stable").reset_index(drop=True)
    x, y, h = ep["x"].to_numpy(float), ep["y"].to_numpy(float), ep["heading"].to_numpy(np.int64)
    theta = h * (2 * np.pi / N_HEADINGS)
    decoded = state_from_index(ep["state"].to_numpy(np.int64))
    states, hit = [state_string(s) for s in decoded], decoded[:, 5] == 1
    actions, numbers = ep["action"].to_numpy(np.int64), ep["step"].to_numpy(np.int64)

    def step(i):
        trail = np.stack([x[: i + 1], y[: i + 1]], axis=1)
        return x[i], y[i], theta[i], dict(state=states[i], trail=trail, action=actions[i], step=numbers[i], hit=hit[i])

    return _room_frames(get_task(task), camera, len(ep), max_frames, step)


def _room_frames(task, camera, n_steps, max_frames, step) -> list[np.ndarray]:
    """The :func:`room_frame` of ``max_frames`` of ``n_steps`` steps, ``step(i)`` giving step i's pose and marks."""
    if camera is not None and not hasattr(camera, "render"):
        raise ValueError(f"camera must be a visrl.vision.cameras.PybulletCamera (it needs render()); got {camera!r}")
    shown = np.arange(n_steps)
    if max_frames is not None and n_steps > max_frames:  # evenly spread
        shown = np.unique(np.round(np.linspace(0, n_steps - 1, check_int("max_frames", max_frames, min_value=2))))
    cam = camera if camera is not None else PybulletCamera(task, *DEFAULT_SIZE)
    try:
        frames = []
        for i in shown.astype(np.int64):
            x, y, theta, marks = step(i)
            rgb = cam.render(x, y, heading_rad=theta)[0] if inside_room(task, x, y) else None
            size = (cam.width, cam.height)
            frames.append(
                room_frame(task, x, y, theta, rgb, **marks, rule=cam.rule, rgb_threshold=cam.rgb_threshold, size=size)
            )
        return frames
    finally:
        if camera is None:
            cam.close()


def flight_frames(path: str | os.PathLike, episode: int | None = None, *, camera=None) -> list[np.ndarray]:
    """Frames replaying one episode of a flight log (``episode=None``: the last) in the room of the committed flights."""
    log = read_log(path)
    steps = log.steps()
    episodes = sorted(steps["episode"].unique().tolist())
    episode = episodes[-1] if episode is None else episode
    if episode not in episodes:
        raise ValueError(f"episode must be one of the log's episodes {episodes[0]}..{episodes[-1]}; got {episode!r}")
    st = steps[steps["episode"] == episode].sort_values("step", kind="stable").reset_index(drop=True)
    full = log.trajectory()
    if full["yaw"].isna().all():
        raise FlightLogError(f"flight log {path}: no attitude (ATTITUDE) to give the camera's heading")
    start = log.episodes().set_index("episode").get("start", pd.Series(dtype=float)).get(episode, np.nan)
    t0 = float(start) if np.isfinite(start) else float(st["time"].iloc[0])
    room_x, room_y = full["y"].to_numpy(float), full["x"].to_numpy(float)  # room x = NED east, room y = NED north
    tt, yaws = full["time"].to_numpy(float), np.unwrap(full["yaw"].to_numpy(float))
    times = np.concatenate([[t0], st["time"].to_numpy(float)])
    actions = np.concatenate([[-1], st["action"].to_numpy(np.int64)])
    # the state read after each action is the one the next step acted on
    acted_on = st["state"].to_numpy(np.int64)
    states = [state_string(state_from_index(s)) if s >= 0 else None for s in acted_on] + [None]
    step_numbers = np.concatenate([[0], st["step"].to_numpy(np.int64)])

    def step(i):
        x, y, yaw = (float(np.interp(times[i], tt, v)) for v in (room_x, room_y, yaws))
        past = (tt >= t0) & (tt <= times[i])
        trail = np.concatenate([np.stack([room_x[past], room_y[past]], axis=1), [[x, y]]])
        s = states[i]
        hit = s is not None and s.endswith(";1")
        return x, y, yaw, dict(state=s, trail=trail, action=int(actions[i]), step=int(step_numbers[i]), hit=hit)

    return _room_frames(get_task("one_goal"), camera, len(times), None, step)


def _as_frames(frames: Iterable[np.ndarray]) -> list[np.ndarray]:
    out = [np.asarray(f) for f in frames]
    if not out:
        raise ValueError("frames must hold at least one frame")
    shape = out[0].shape
    for f in out:
        if f.dtype != np.uint8 or f.ndim != 3 or f.shape[2] != 3 or f.shape != shape:
            raise ValueError(
                f"frames must be uint8 RGB arrays (H, W, 3) of one shape; got {f.dtype} {f.shape} (first {shape})"
            )
    return out


def gif_bytes(frames: Iterable[np.ndarray], max_bytes: int = MAX_GIF_BYTES) -> bytes:
    """A looping GIF of at most ``max_bytes``: every other frame dropped while over :data:`MIN_FRAMES` remain, then
    scaled down."""
    import imageio.v3 as iio  # deferred: imageio is only needed to write animations

    frames = _as_frames(frames)
    check_int("max_bytes", max_bytes, min_value=10_000)
    duration = 1000.0 / DEFAULT_FPS
    while True:
        data = iio.imwrite("<bytes>", np.stack(frames), extension=".gif", duration=round(duration), loop=0)
        if len(data) <= max_bytes:
            return data
        if len(frames) > MIN_FRAMES:
            frames = frames[::2] if (len(frames) - 1) % 2 == 0 else frames[::2] + [frames[-1]]
            duration *= 2
        else:
            h, w = frames[0].shape[:2]
            if min(h, w) < 16:
                raise ValueError(f"cannot fit the animation into max_bytes={max_bytes} bytes")
            size = (max(1, int(w * 0.8)), max(1, int(h * 0.8)))
            frames = [cv2.resize(f, size, interpolation=cv2.INTER_AREA) for f in frames]


def ffmpeg_available() -> bool:
    try:
        import imageio_ffmpeg  # deferred: optional, only for MP4

        return bool(imageio_ffmpeg.get_ffmpeg_exe())
    except Exception:  # noqa: BLE001  (any failure to find ffmpeg means: no MP4)
        return False


def write_mp4(frames: Iterable[np.ndarray], path: str | os.PathLike) -> Path:
    """Write ``frames`` as an H.264 MP4 (yuv420p, padded to even sides) through imageio-ffmpeg."""
    frames = _as_frames(frames)
    if not ffmpeg_available():
        raise RuntimeError("write_mp4 needs ffmpeg through imageio-ffmpeg (pip install imageio-ffmpeg)")
    import imageio.v2 as iio2  # deferred: imageio is only needed to write animations

    h, w = frames[0].shape[:2]
    frames = [np.pad(f, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge") for f in frames]  # yuv420p: even sides
    path = Path(path)
    with atomic_path(path) as tmp:
        options = dict(codec="libx264", pixelformat="yuv420p", macro_block_size=1, ffmpeg_log_level="error")
        iio2.mimwrite(str(tmp), frames, format="FFMPEG", fps=DEFAULT_FPS, output_params=["-f", "mp4"], **options)
    return path


def animate(
    frames: Iterable[np.ndarray],
    name: str | None = None,
    figures_dir: str | os.PathLike | None = None,
    *,
    mp4: bool = True,
):
    """The GIF inline; with ``name`` also saved as ``<figures_dir>/<name>.gif`` (and ``.mp4``), atomically."""
    from IPython.display import Image  # deferred: only notebooks display

    frames = _as_frames(frames)
    data = gif_bytes(frames)
    if name is not None:
        if not isinstance(name, str) or not name or "/" in name or "\\" in name:
            raise ValueError(f"name must be a file name without extension or folder; got {name!r}")
        folder = Path(notebook.figures_folder(figures_dir))
        atomic_write(folder / f"{name}.gif", data)
        if mp4 and ffmpeg_available():
            write_mp4(frames, folder / f"{name}.mp4")
    return Image(data=bytes(data), format="gif")
