"""Frames of a flight you can watch: the drone's camera view beside a top-down map of the room.

The camera panel fades the render except for the pixels the colour rule detects, with the thirds
and the state string ``l,c,r;f;g;h`` on top; the map shows the walls, the flight area, the
markers, the trajectory so far, the drone with its heading, the step and the action. numpy and
OpenCV only, no matplotlib figure: a few ms on top of the render (:meth:`visrl.room.env.RoomEnv.render`,
:mod:`visrl.plots.animation`).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import cv2
import numpy as np

from visrl.room.rules import ACTION_NAMES
from visrl.scene.tasks import Task, get_task
from visrl.vision.encoder import RGB_THRESHOLD, pixel_masks, third_edges

DEFAULT_SIZE = (240, 180)  # default camera view (width, height) of the frames; the map is height x height

# the physical scene's colours (floor, walls, markers), not plot roles: the palette of
# visrl.plots.common is for figures and sits above the room
_FLOOR = (236, 228, 212)
_OUTSIDE = (170, 170, 170)
_FLIGHT_AREA = (214, 236, 208)
_WALL = (60, 60, 60)
_TRAIL = (230, 140, 20)
_DRONE = (20, 20, 20)
_MARKER_RGB = {"red": (220, 0, 0), "blue": (0, 60, 230)}
_BAND = (30, 30, 30)
_TEXT = (255, 255, 255)
_HIT = (255, 90, 90)
_FONT = cv2.FONT_HERSHEY_SIMPLEX
_SHIFT = 4  # cv2's fixed point: 4 fractional bits for anti-aliased shapes
_FADE = 0.65  # how far the camera view fades towards white, so that the detections stand out


def action_label(action) -> str:  # "start" for -1 or None, else the action's name
    if action is None or int(action) < 0:
        return "start"
    if int(action) >= len(ACTION_NAMES):
        raise ValueError(f"action must be -1 (start) or one of 0..{len(ACTION_NAMES) - 1}; got {action!r}")
    return ACTION_NAMES[int(action)]


def highlight_detections(rgb: np.ndarray, red: np.ndarray, blue: np.ndarray) -> np.ndarray:
    """The frame faded towards white except where a colour was detected (pure red / pure blue)."""
    out = (rgb.astype(float) * (1 - _FADE) + 255 * _FADE).astype(np.uint8)
    out[red] = (255, 0, 0)
    out[blue] = (0, 0, 255)
    return out


def _text_size(height: int) -> tuple[float, int, int]:  # font scale, text height, band height
    scale = max(0.3, height / 420.0)
    (_, text_height), baseline = cv2.getTextSize("Ag", _FONT, scale, 1)
    return scale, text_height, text_height + baseline + 4


def _band(img: np.ndarray, text: str, colour=_TEXT) -> None:  # a dark band with text across the top, in place
    scale, text_height, band = _text_size(img.shape[0])
    img[:band] = _BAND
    if text:
        cv2.putText(img, text, (3, text_height + 2), _FONT, scale, colour, 1, cv2.LINE_AA)


def _camera_panel(rgb: np.ndarray, state: str | None, rule: str, rgb_threshold: float) -> np.ndarray:
    red, blue = pixel_masks(rgb, rule, rgb_threshold=rgb_threshold)
    out = np.ascontiguousarray(highlight_detections(np.asarray(rgb)[..., :3], red, blue))
    for e in third_edges(out.shape[1])[1:3]:
        out[:, int(e)] = (40, 40, 40)
    _band(out, "" if state is None else f"state {state}")
    return out


class _MapGeometry:
    """World (x East, y North, metres) -> map pixels: the room fitted below the text band, centred."""

    def __init__(self, task: Task, size: int):
        xmin, xmax, ymin, ymax = task.bounds
        top = _text_size(size)[2]
        avail = size - top
        self.scale = avail / (max(xmax - xmin, ymax - ymin) + 0.4)  # 0.2 m margin round the room
        self.cx, self.cy = (xmin + xmax) / 2, (ymin + ymax) / 2
        self.col0, self.row0 = size / 2, top + avail / 2

    def ipx(self, x, y) -> np.ndarray:  # (column, row) in cv2's fixed point
        col = (np.asarray(x, float) - self.cx) * self.scale + self.col0
        row = self.row0 - (np.asarray(y, float) - self.cy) * self.scale
        return np.round(np.stack([col, row], axis=-1) * (1 << _SHIFT)).astype(np.int32)


@functools.lru_cache(maxsize=16)
def _map_background(task_name: str, size: int) -> np.ndarray:
    task = get_task(task_name)
    g = _MapGeometry(task, size)
    img = np.full((size, size, 3), _OUTSIDE, dtype=np.uint8)
    outline = g.ipx(task.outline[:, 0], task.outline[:, 1])
    cv2.fillPoly(img, [outline], _FLOOR, cv2.LINE_AA, _SHIFT)
    for xmin, xmax, ymin, ymax in task.flight_area:
        corners = g.ipx([xmin, xmax, xmax, xmin], [ymin, ymin, ymax, ymax])
        cv2.fillPoly(img, [corners], _FLIGHT_AREA, cv2.LINE_AA, _SHIFT)
    cv2.polylines(img, [outline], True, _WALL, max(1, round(size / 120)), cv2.LINE_AA, _SHIFT)
    for m in task.markers:
        ends = m.endpoints(0.05)
        p = g.ipx(ends[:, 0], ends[:, 1])
        width = max(2, round(size / 45))
        cv2.line(img, tuple(p[0]), tuple(p[1]), _MARKER_RGB[m.colour], width, cv2.LINE_AA, _SHIFT)
    img.setflags(write=False)
    return img


def _map_panel(task: Task, x, y, heading_rad, size: int, trail, action, step, hit) -> np.ndarray:
    g = _MapGeometry(task, size)
    img = _map_background(task.name, size).copy()
    if trail is not None and len(trail) > 1:
        pts = np.asarray(trail, float)
        trail_px = max(1, round(size / 150))
        cv2.polylines(img, [g.ipx(pts[:, 0], pts[:, 1])], False, _TRAIL, trail_px, cv2.LINE_AA, _SHIFT)
    r = max(2.0, size / 55)
    reach = 2.6 * r / g.scale
    centre = tuple(g.ipx(x, y))
    tip = tuple(g.ipx(x + reach * np.sin(heading_rad), y + reach * np.cos(heading_rad)))
    cv2.line(img, centre, tip, _DRONE, max(1, round(size / 110)), cv2.LINE_AA, _SHIFT)
    cv2.circle(img, centre, round(r * (1 << _SHIFT)), _HIT if hit else _DRONE, -1, cv2.LINE_AA, _SHIFT)
    text = action_label(action) if step is None else f"step {int(step)}  {action_label(action)}"
    _band(img, text + ("  hit" if hit else ""), _HIT if hit else _TEXT)
    return img


def room_frame(
    task: Task | str,
    x: float,
    y: float,
    heading_rad: float,
    rgb: np.ndarray | None,
    *,
    state: str | None = None,
    trail: Sequence[tuple[float, float]] | np.ndarray | None = None,
    action=None,
    step: int | None = None,
    hit: bool = False,
    rule: str = "rgb",
    rgb_threshold: float = RGB_THRESHOLD,
    size: tuple[int, int] | None = None,
) -> np.ndarray:
    """One frame, uint8 ``(H, W + H, 3)``: camera panel ``rgb`` (H, W) beside the map; ``rgb=None``: a
    grey panel of ``size`` (width, height) saying the pose could not be rendered."""
    if rgb is None:
        w, h = size or DEFAULT_SIZE
        cam = np.full((h, w, 3), _OUTSIDE, dtype=np.uint8)
        _band(cam, "outside the room: no view" if state is None else f"state {state} (no view)")
    else:
        cam = _camera_panel(rgb, state, rule, rgb_threshold)
    mp = _map_panel(get_task(task), x, y, heading_rad, cam.shape[0], trail, action, step, hit)
    return np.concatenate([cam, mp], axis=1)
