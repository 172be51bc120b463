"""The colour-threshold vision encoder (docs/method.md §5).

An image is split into three vertical thirds (column ``c`` of a ``W``-wide image is in third
``k`` when ``k * W // 3 <= c < (k + 1) * W // 3``, :func:`third_edges`, the ray caster's edges
too). In each third a colour rule counts red and blue pixels:

* RGB rule (simulation): red if R / (R + G + B) > 0.75, else blue if B / (R + G + B) > 0.75
  (the thesis' 75 %; the original flight code's 0.70 is :data:`RGB_THRESHOLD_CODE`).
* YUV rule (flight): red if U < 128 and V > 161, blue (reconstruction, by symmetry) if
  U > 161 and V < 128, on OpenCV's 0-255 YUV bytes.

From the per-third counts ``(n, 3, 2)`` (an image's, :func:`third_counts`, or the ray caster's)
comes the state ``(l, c, r, f, g, h)``: column values (0 none, 1 red, 2 blue), colour fraction
(0-4), goals visited (0-3) and hit wall (0/1), the last two supplied by the environment.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np
from numba import njit

from visrl.core.validation import check_choice, check_int, check_range
from visrl.scene.tasks import get_task

RULES = ("rgb", "yuv")
REFERENCE_PIXELS = 800 * 600  # the thresholds' reference image size (the thesis' simulated camera)
MAX_FRACTION = 4
RADIX = (3, 3, 3, 5, 4, 2)  # mixed radix of the state tuple (l, c, r, f, g, h)
N_STATES = int(np.prod(RADIX))  # 1080
MIN_WIDTH = 3  # narrowest image the encoder takes: one column per third
RGB_THRESHOLD = 0.75  # thesis ch. 2 §III.B.1: "more than 75% of its value is in the respective color"
RGB_THRESHOLD_CODE = 0.70  # the original flight code's share: the old reading (docs/method.md §5.2)
YUV_NEUTRAL = 128  # OpenCV's neutral chroma byte: the YUV rule's U and V limit opposite yuv_chroma


_SIZED = ("min_pixels", "fraction_unit", "red_visited", "blue_visited")  # the pixel counts, scaled with W * H
FRACTIONS = ("task", "columns")  # the colours the colour fraction counts (docs/method.md §5.4)
COUNTED, COUNTED_IF_SHOWN = 1, 2  # how a colour enters the fraction (:func:`fraction_flags`; 0: not at all)


@dataclass(frozen=True)
class Thresholds:
    """The encoder's pixel-count thresholds for one image size (the original code's at 800 x 600) and the
    fraction's colours."""

    min_pixels: float = 500.0  # a column shows a colour only above this many pixels of it (1700 on the drone)
    fraction_unit: float = 5000.0  # colour fraction = floor(colour pixel total / fraction_unit), capped at 4
    red_visited: float = 20000.0  # red counts as visited when the red total exceeds this
    blue_visited: float = 15000.0  # and blue when the blue total exceeds this
    fraction: str = "task"
    """The colours the fraction's "sum of pixels above the threshold" counts (docs/method.md §5.4): ``"task"``
    every colour of the task's ``fraction_colours`` (the original code: red plus blue with two goals);
    ``"columns"`` of those only the colours a column value shows (the thesis' "how much of a goal is being seen")."""

    def __post_init__(self):
        for name in _SIZED:
            check_range(name, getattr(self, name), 0.0, None, lo_open=name == "fraction_unit")
        check_choice("fraction", self.fraction, FRACTIONS)

    def at_size(self, width: int, height: int) -> Thresholds:  # the pixel counts scale with W * H
        k = check_int("width", width, min_value=1) * check_int("height", height, min_value=1) / REFERENCE_PIXELS
        return replace(self, **{name: getattr(self, name) * k for name in _SIZED})

    @classmethod
    def scaled(cls, width: int, height: int, drone: bool = False) -> Thresholds:  # the simulation's or the drone's
        return cls(min_pixels=1700.0 if drone else 500.0).at_size(width, height)


def third_edges(width: int) -> np.ndarray:
    width = check_int("width", width, min_value=MIN_WIDTH)
    return np.array([0, width // 3, (2 * width) // 3, width], dtype=np.int64)


def check_image(image, channels: tuple[int, ...] = (3, 4)) -> np.ndarray:
    """Checked before any rule or camera stage runs: an empty image must not reach OpenCV (cv2.error)
    or give silent zero counts."""
    shapes = " or ".join(f"(H, W, {c})" for c in channels)
    allowed = f"image must be a uint8 array of shape {shapes} with H >= 1 and W >= {MIN_WIDTH}"
    try:
        img = np.asarray(image)
    except (TypeError, ValueError):  # ragged nested lists
        raise ValueError(f"{allowed}; got a {type(image).__name__} numpy cannot make an array of") from None
    shape_ok = img.ndim == 3 and img.shape[2] in channels and img.shape[0] >= 1 and img.shape[1] >= MIN_WIDTH
    if img.dtype != np.uint8 or not shape_ok:
        raise ValueError(f"{allowed}; got dtype {img.dtype}, shape {img.shape}")
    return img


def pixel_masks(
    image, rule: str = "rgb", rgb_threshold: float = RGB_THRESHOLD, yuv_chroma: float = 161.0
) -> tuple[np.ndarray, np.ndarray]:
    """Boolean ``(red_mask, blue_mask)`` of an RGB(A) uint8 image under ``rule`` (module docstring);
    ``rgb_threshold`` lies in (1/3, 1): below 1/3 a grey pixel would count as red."""
    check_choice("rule", rule, RULES)
    check_range("rgb_threshold", rgb_threshold, 1.0 / 3.0, 1.0, lo_open=True, hi_open=True)
    check_range("yuv_chroma", yuv_chroma, YUV_NEUTRAL, 255.0)
    rgb = check_image(image)[..., :3]
    if rule == "rgb":
        # black: limit 0, neither test passes; channels added as planes (sum(axis=2) is 10x slower)
        limit = rgb_threshold * (rgb[..., 0].astype(np.int32) + rgb[..., 1] + rgb[..., 2])
        red = rgb[..., 0] > limit
        return red, ~red & (rgb[..., 2] > limit)
    yuv = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2YUV)
    u, v = yuv[..., 1], yuv[..., 2]
    return (u < YUV_NEUTRAL) & (v > yuv_chroma), (u > yuv_chroma) & (v < YUV_NEUTRAL)


def mask_third_counts(red_mask: np.ndarray, blue_mask: np.ndarray) -> np.ndarray:  # (3, 2): third x (red, blue)
    red_mask, blue_mask = np.asarray(red_mask), np.asarray(blue_mask)
    for name, m in (("red_mask", red_mask), ("blue_mask", blue_mask)):
        if m.dtype != bool or m.ndim != 2 or m.shape[0] < 1 or m.shape[1] < MIN_WIDTH:
            raise ValueError(
                f"{name} must be a bool array of shape (H, W) with H >= 1 and W >= {MIN_WIDTH}; got dtype {m.dtype}, shape {m.shape}"
            )
    if red_mask.shape != blue_mask.shape:
        raise ValueError(f"red_mask and blue_mask must have one shape; got {red_mask.shape} and {blue_mask.shape}")
    per_col = np.stack([red_mask.sum(axis=0), blue_mask.sum(axis=0)], axis=1)  # (W, 2)
    return np.add.reduceat(per_col, third_edges(red_mask.shape[1])[:3], axis=0).astype(np.int64)


def third_counts(image, rule: str = "rgb", **rule_params) -> np.ndarray:
    return mask_third_counts(*pixel_masks(image, rule, **rule_params))


def _as_counts(counts) -> np.ndarray:
    c = np.asarray(counts)
    if c.ndim < 2 or c.shape[-2:] != (3, 2):
        raise ValueError(f"counts must have shape (..., 3, 2) (third x (red, blue)); got shape {c.shape}")
    if not np.all(np.isfinite(c)) or np.any(c < 0):
        raise ValueError("counts must be finite and non-negative")
    return c


@njit(cache=True)
def column_value(red, blue, min_pixels):
    """The column rule (original code; ties go to red): 1 red, 2 blue, 0 none. The one implementation."""
    if red >= blue:
        return 1 if red > min_pixels else 0
    return 2 if blue > min_pixels else 0


def column_values(counts, min_pixels: float) -> np.ndarray:
    return encode_state(counts, 0, 0, "one_goal", Thresholds(min_pixels=min_pixels))[..., :3]


def fraction_flags(task, thresholds: Thresholds) -> np.ndarray:
    """Per count channel (red, blue) how the colour fraction counts it: 0 not (not among the task's
    ``fraction_colours``), :data:`COUNTED`, or :data:`COUNTED_IF_SHOWN` (``thresholds.fraction="columns"``)."""
    how = COUNTED if thresholds.fraction == "task" else COUNTED_IF_SHOWN
    return np.array([how if col in get_task(task).fraction_colours else 0 for col in ("red", "blue")], np.int64)


def visited_now(counts, thresholds: Thresholds) -> tuple[np.ndarray, np.ndarray]:
    totals = _as_counts(counts).sum(axis=-2)
    return totals[..., 0] > thresholds.red_visited, totals[..., 1] > thresholds.blue_visited


def encode_state(counts, goals_visited, hit_wall, task, thresholds: Thresholds) -> np.ndarray:
    """States ``(..., 6)`` from counts ``(..., 3, 2)``, validated (the compiled rules encode trusted ones)."""
    c = _as_counts(counts)
    lead = c.shape[:-2]
    g, hw = np.asarray(goals_visited), np.asarray(hit_wall)
    if not np.all(np.isin(g, (0, 1, 2, 3))):
        raise ValueError(f"goals_visited must be 0, 1, 2 or 3; got {goals_visited!r}")
    if not np.all(np.isin(hw, (0, 1))):
        raise ValueError(f"hit_wall must be 0 or 1 (or bool); got {hit_wall!r}")
    flat = np.ascontiguousarray(c.reshape((-1, 3, 2)), dtype=np.int64 if c.dtype.kind in "iu" else np.float64)
    g, hw = (np.broadcast_to(v, lead).astype(np.int64).ravel() for v in (g, hw))
    flags, n = fraction_flags(task, thresholds), len(flat)
    state, index = np.empty((n, 6), np.int64), np.empty(n, np.int64)
    th = float(thresholds.min_pixels), float(thresholds.fraction_unit)
    _encode_batch(flat, g, hw, *th, flags[0], flags[1], state, index)
    return state.reshape(lead + (6,))


@njit(cache=True, inline="always")
def fraction_level(x):
    """The colour fraction's value from pixels / fraction unit: floored, capped at :data:`MAX_FRACTION`
    (the state's f, and the reward's cf under ``reward_fraction="state"``)."""
    return min(int(np.floor(x)), MAX_FRACTION)


@njit(cache=True, inline="always")
def encode_one(counts, goals_visited, hit_wall, min_pixels, fraction_unit, frac_red, frac_blue, state):
    """One image's state into ``state`` (6,); returns its index (mixed radix, l most significant). The one encoding.
    ``frac_red``, ``frac_blue``: how the fraction counts the colour (:func:`fraction_flags`)."""
    counted = 0.0
    for k in range(3):
        state[k] = column_value(counts[k, 0], counts[k, 1], min_pixels)
    if frac_red == COUNTED or (frac_red == COUNTED_IF_SHOWN and (state[0] == 1 or state[1] == 1 or state[2] == 1)):
        counted += counts[0, 0] + counts[1, 0] + counts[2, 0]
    if frac_blue == COUNTED or (frac_blue == COUNTED_IF_SHOWN and (state[0] == 2 or state[1] == 2 or state[2] == 2)):
        counted += counts[0, 1] + counts[1, 1] + counts[2, 1]
    state[3] = fraction_level(counted / fraction_unit)
    state[4] = goals_visited
    state[5] = hit_wall
    return ((((state[0] * 3 + state[1]) * 3 + state[2]) * 5 + state[3]) * 4 + state[4]) * 2 + state[5]


@njit(cache=True)
def _encode_batch(counts, g, hw, min_pixels, unit, frac_red, frac_blue, state, index):
    for i in range(counts.shape[0]):
        index[i] = encode_one(counts[i], g[i], hw[i], min_pixels, unit, frac_red, frac_blue, state[i])


# the state's fields (name, columns of (l, c, r, f, g, h), largest value), as RADIX has them
_STATE_FIELDS = (
    ("column values (l, c, r)", slice(0, 3), 2),
    ("colour fraction f", slice(3, 4), MAX_FRACTION),
    ("goals visited g", slice(4, 5), 3),
    ("hit wall h", slice(5, 6), 1),
)


def check_states(states) -> np.ndarray:
    """Integer states ``(..., 6)`` (whole floats allowed), every field within its range."""
    s = np.asarray(states)
    if s.shape[-1:] != (6,):
        raise ValueError(f"states must have shape (..., 6) (l, c, r, f, g, h); got shape {s.shape}")
    whole = s.dtype.kind == "f" and np.isfinite(s).all() and np.array_equal(s, np.round(s))
    if s.dtype.kind not in "iu" and not whole:
        raise ValueError(f"states must hold integers; got dtype {s.dtype}")
    s = s.astype(np.int64)
    for what, cols, hi in _STATE_FIELDS:
        bad = (s[..., cols] < 0) | (s[..., cols] > hi)
        if bad.any():
            raise ValueError(f"state fields: {what} must be in [0, {hi}]; got {s[..., cols][bad][:5].tolist()}")
    return s


def state_index(states) -> np.ndarray | int:
    idx = np.ravel_multi_index(tuple(np.moveaxis(check_states(states), -1, 0)), RADIX)
    return int(idx) if np.ndim(idx) == 0 else idx


def state_from_index(index) -> np.ndarray:
    idx = np.asarray(index, dtype=np.int64)
    if np.any(idx < 0) or np.any(idx >= N_STATES):
        raise ValueError(f"index must be in [0, {N_STATES - 1}]; got {index!r}")
    return np.stack(np.unravel_index(idx, RADIX), axis=-1).astype(np.int64)


def state_string(state) -> str:  # e.g. "0,1,0;2;0;0"
    s = check_states(state)
    if s.ndim != 1:
        raise ValueError(f"state must have shape (6,); got shape {s.shape}")
    return "{},{},{};{};{};{}".format(*s.tolist())
