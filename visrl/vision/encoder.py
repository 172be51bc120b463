"""The colour-threshold vision encoder (docs/method.md §5).

An image is split into three equal vertical thirds (left, centre, right). In each third
the encoder counts red and blue pixels with a colour rule:

* RGB rule (simulation): red if R / (R + G + B) > 0.70, else blue if B / (R + G + B) > 0.70
  (original code; the thesis text says 75 %, so the threshold is a parameter).
* YUV rule (flight): red if U < 128 and V > 161, blue (reconstruction, by symmetry) if
  U > 161 and V < 128, on OpenCV's 0-255 YUV bytes.

From the per-third counts it builds the state ``(l, c, r, f, g, h)``: column values (0 none,
1 red, 2 blue), colour fraction (0-4), goals visited (0-3, supplied by the caller) and hit
wall (0/1, supplied by the caller). It works on an image (the pybullet path:
:func:`third_counts`) and on counts directly (the ray-cast path: the camera returns the
same ``(n, 3, 2)`` counts without making an image).

Third boundaries: column ``c`` of a ``W``-wide image belongs to third ``k`` when
``k * W // 3 <= c < (k + 1) * W // 3`` (:func:`third_edges`); the ray-cast camera uses the
same edges.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np
from numba import njit

from visrl.core.validation import check_choice, check_int, check_range
from visrl.scene.tasks import COLOURS, Task, get_task

RULES = ("rgb", "yuv")
REFERENCE_PIXELS = 800 * 600
"""The thresholds' reference image size (the thesis' simulated camera)."""
MAX_FRACTION = 4
"""The colour fraction is capped at 4."""
RADIX = (3, 3, 3, 5, 4, 2)
"""Mixed radix of the state tuple (l, c, r, f, g, h)."""
N_STATES = int(np.prod(RADIX))
"""1080 possible state indices."""
STATE_FIELDS = ("left", "centre", "right", "fraction", "goals_visited", "hit_wall")


@dataclass
class Thresholds:
    """Pixel-count thresholds of the encoder for one image size (original code's values at 800 x 600)."""

    min_pixels: float = 500.0
    """A column shows a colour only above this many pixels of it (500 in simulation, 1700 on the drone)."""
    fraction_unit: float = 5000.0
    """Colour fraction = floor(colour pixel total / fraction_unit), capped at 4."""
    red_visited: float = 20000.0
    """Red counts as visited when the red total exceeds this."""
    blue_visited: float = 15000.0
    """Blue counts as visited when the blue total exceeds this."""

    def __post_init__(self):
        check_range("min_pixels", self.min_pixels, 0.0, None)
        check_range("fraction_unit", self.fraction_unit, 0.0, None, lo_open=True)
        check_range("red_visited", self.red_visited, 0.0, None)
        check_range("blue_visited", self.blue_visited, 0.0, None)

    @classmethod
    def scaled(cls, width: int, height: int, drone: bool = False) -> Thresholds:
        """Thresholds for a ``width`` x ``height`` image: all scale with W * H / (800 * 600)."""
        width = check_int("width", width, min_value=1)
        height = check_int("height", height, min_value=1)
        k = width * height / REFERENCE_PIXELS
        base = cls(min_pixels=1700.0 if drone else 500.0)
        return replace(
            base,
            min_pixels=base.min_pixels * k,
            fraction_unit=base.fraction_unit * k,
            red_visited=base.red_visited * k,
            blue_visited=base.blue_visited * k,
        )


def third_edges(width: int) -> np.ndarray:
    """Column edges ``[0, W//3, 2W//3, W]`` of the left, centre and right thirds."""
    width = check_int("width", width, min_value=3)
    return np.array([0, width // 3, (2 * width) // 3, width], dtype=np.int64)


MIN_WIDTH = 3
"""Narrowest image the encoder takes: one column per third."""
_IMAGE_ALLOWED = (
    f"image must be a uint8 array of shape (H, W, 3) or (H, W, 4) (RGB or RGBA) with H >= 1 and W >= {MIN_WIDTH}"
)


def _as_image(image) -> np.ndarray:
    """The RGB channels of a validated image (a view, no copy).

    Checked here, before any colour rule runs, so that an empty image cannot reach OpenCV
    (cv2.error) or give silent zero counts, and a too-narrow one fails naming the image.
    """
    try:
        img = np.asarray(image)
    except (TypeError, ValueError):  # ragged nested lists
        raise ValueError(f"{_IMAGE_ALLOWED}; got a {type(image).__name__} numpy cannot make an array of") from None
    if (
        img.dtype != np.uint8
        or img.ndim != 3
        or img.shape[2] not in (3, 4)
        or img.shape[0] < 1
        or img.shape[1] < MIN_WIDTH
    ):
        raise ValueError(f"{_IMAGE_ALLOWED}; got dtype {img.dtype}, shape {img.shape}")
    return img[..., :3]


def _check_rule_params(rgb_threshold: float, yuv_neutral: float, yuv_chroma: float) -> None:
    # Below 1/3 a grey pixel would already count as red.
    check_range("rgb_threshold", rgb_threshold, 1.0 / 3.0, 1.0, lo_open=True, hi_open=True)
    check_range("yuv_neutral", yuv_neutral, 0.0, 255.0)
    check_range("yuv_chroma", yuv_chroma, 0.0, 255.0)
    if yuv_chroma < yuv_neutral:
        raise ValueError(f"yuv_chroma must be >= yuv_neutral ({yuv_neutral}); got {yuv_chroma}")


def pixel_masks(
    image,
    rule: str = "rgb",
    rgb_threshold: float = 0.70,
    yuv_neutral: float = 128.0,
    yuv_chroma: float = 161.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Boolean ``(red_mask, blue_mask)`` of an RGB(A) uint8 image under the chosen colour rule.

    Parameters
    ----------
    rule : "rgb" or "yuv".
    rgb_threshold : RGB rule: a channel's share of R + G + B must exceed this, in (1/3, 1).
    yuv_neutral, yuv_chroma : YUV rule on 0-255 bytes: red if U < neutral and V > chroma,
        blue if U > chroma and V < neutral (thesis and original code: 128 and 161).
    """
    check_choice("rule", rule, RULES)
    _check_rule_params(rgb_threshold, yuv_neutral, yuv_chroma)
    rgb = _as_image(image)
    if rule == "rgb":
        total = rgb.astype(np.int32).sum(axis=2)
        limit = rgb_threshold * total
        red = rgb[..., 0] > limit
        blue = ~red & (rgb[..., 2] > limit)
        # total == 0 (black): limit 0 and channels 0, so neither test passes.
        return red, blue

    yuv = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2YUV)
    u, v = yuv[..., 1], yuv[..., 2]
    red = (u < yuv_neutral) & (v > yuv_chroma)
    blue = (u > yuv_chroma) & (v < yuv_neutral)
    return red, blue


def mask_third_counts(red_mask: np.ndarray, blue_mask: np.ndarray) -> np.ndarray:
    """``(3, 2)`` int counts (third x (red, blue)) of two boolean masks of shape (H, W)."""
    red_mask, blue_mask = np.asarray(red_mask), np.asarray(blue_mask)
    for name, m in (("red_mask", red_mask), ("blue_mask", blue_mask)):
        if m.dtype != bool or m.ndim != 2 or m.shape[0] < 1 or m.shape[1] < MIN_WIDTH:
            raise ValueError(
                f"{name} must be a bool array of shape (H, W) with H >= 1 and W >= {MIN_WIDTH}; got dtype {m.dtype}, shape {m.shape}"
            )
    if red_mask.shape != blue_mask.shape:
        raise ValueError(f"red_mask and blue_mask must have one shape; got {red_mask.shape} and {blue_mask.shape}")
    edges = third_edges(red_mask.shape[1])
    per_col = np.stack([red_mask.sum(axis=0), blue_mask.sum(axis=0)], axis=1)  # (W, 2)
    return np.add.reduceat(per_col, edges[:3], axis=0).astype(np.int64)


def third_counts(image, rule: str = "rgb", **rule_params) -> np.ndarray:
    """``(3, 2)`` red and blue pixel counts of the left, centre and right thirds of ``image``."""
    red, blue = pixel_masks(image, rule, **rule_params)
    return mask_third_counts(red, blue)


def _as_counts(counts) -> np.ndarray:
    c = np.asarray(counts)
    if c.ndim < 2 or c.shape[-2:] != (3, 2):
        raise ValueError(f"counts must have shape (..., 3, 2) (third x (red, blue)); got shape {c.shape}")
    if not np.all(np.isfinite(c)) or np.any(c < 0):
        raise ValueError("counts must be finite and non-negative")
    return c


def column_values(counts, min_pixels: float) -> np.ndarray:
    """Column values ``(..., 3)``: 1 red, 2 blue, 0 none.

    1 if red >= blue and red > min_pixels (ties go to red), 2 if blue > red and blue >
    min_pixels, else 0 (original code).
    """
    c = _as_counts(counts)
    check_range("min_pixels", min_pixels, 0.0, None)
    return _column_rule(c[..., 0], c[..., 1], min_pixels)


@njit(cache=True)
def column_value(red, blue, min_pixels):
    """The column rule for one third: 1 red if red >= blue and red > min_pixels, 2 blue if
    blue > red and blue > min_pixels, else 0. The one implementation."""
    if red >= blue:
        return 1 if red > min_pixels else 0
    return 2 if blue > min_pixels else 0


@njit(cache=True)
def fraction_value(counted, unit):
    """The colour fraction of a counted total: floor(counted / unit) capped at 4. The one implementation."""
    return min(int(np.floor(counted / unit)), MAX_FRACTION)


@njit(cache=True)
def _column_batch(red, blue, min_pixels, out):
    for i in range(red.shape[0]):
        out[i] = column_value(red[i], blue[i], min_pixels)


@njit(cache=True)
def _fraction_batch(counted, unit, out):
    for i in range(counted.shape[0]):
        out[i] = fraction_value(counted[i], unit)


def _column_rule(red, blue, min_pixels) -> np.ndarray:
    """:func:`column_value` on trusted arrays (:func:`column_values` without the checks)."""
    red, blue = np.broadcast_arrays(np.asarray(red, dtype=np.float64), np.asarray(blue, dtype=np.float64))
    out = np.empty(red.shape, dtype=np.int64)
    _column_batch(red.ravel().copy(), blue.ravel().copy(), float(min_pixels), out.reshape(-1))
    return out


def _fraction_rule(counted, unit) -> np.ndarray:
    """:func:`fraction_value` on trusted arrays."""
    counted = np.asarray(counted, dtype=np.float64)
    out = np.empty(counted.shape, dtype=np.int64)
    _fraction_batch(np.ascontiguousarray(counted).ravel(), float(unit), out.reshape(-1))
    return out


def _fraction_colours(task_goals) -> tuple[str, ...]:

    if isinstance(task_goals, (Task, str)):
        return get_task(task_goals).fraction_colours
    colours = tuple(task_goals)
    if not colours or any(col not in COLOURS for col in colours):
        raise ValueError(
            f"task_goals must be a Task, a task name or a tuple of colours from {COLOURS}; got {task_goals!r}"
        )
    return colours


def colour_fraction(counts, task_goals, unit: float) -> np.ndarray:
    """Colour fraction ``(...,)``: floor(total of the counted colours / unit), capped at 4.

    ``task_goals``: a :class:`~visrl.scene.tasks.Task` or task name (uses its ``fraction_colours``:
    red for one goal, red + blue for two goals and the corridor), or an explicit tuple of
    colours. Note the corridor's ``goals`` is ("red",) but its fraction counts red + blue
    (docs/method.md §5.3), so pass the task, not ``task.goals``, for the corridor.
    """
    c = _as_counts(counts)
    check_range("unit", unit, 0.0, None, lo_open=True)
    channels = fraction_channels(task_goals)
    return _fraction_rule(c.sum(axis=-2)[..., channels].sum(axis=-1), unit)


def fraction_channels(task_goals) -> np.ndarray:
    """Count channels (0 red, 1 blue) summed in the colour fraction of a task (see :func:`colour_fraction`)."""
    return np.array([0 if col == "red" else 1 for col in _fraction_colours(task_goals)], dtype=np.int64)


def visited_now(counts, thresholds: Thresholds) -> tuple[np.ndarray, np.ndarray]:
    """``(red, blue)`` booleans: the image's red total > red_visited, blue total > blue_visited."""
    c = _as_counts(counts)
    totals = c.sum(axis=-2)
    return totals[..., 0] > thresholds.red_visited, totals[..., 1] > thresholds.blue_visited


def encode_state(counts, goals_visited, hit_wall, task, thresholds: Thresholds) -> np.ndarray:
    """States ``(..., 6)`` = (l, c, r, f, g, h) from counts ``(..., 3, 2)``.

    ``goals_visited`` (0 none, 1 red, 2 blue, 3 both) and ``hit_wall`` (0/1) are supplied by
    the environment, which owns the goals-visited update; they broadcast against the counts'
    leading shape. :func:`encode_counts` is the same encoding for trusted inputs.
    """
    c = _as_counts(counts)
    lead = c.shape[:-2]
    g = np.asarray(goals_visited)
    hw = np.asarray(hit_wall).astype(np.int64) if np.asarray(hit_wall).dtype == bool else np.asarray(hit_wall)
    if not np.all(np.isin(g, (0, 1, 2, 3))):
        raise ValueError(f"goals_visited must be 0, 1, 2 or 3; got {goals_visited!r}")
    if not np.all(np.isin(hw, (0, 1))):
        raise ValueError(f"hit_wall must be 0 or 1 (or bool); got {hit_wall!r}")
    check_range("min_pixels", thresholds.min_pixels, 0.0, None)
    flat = c.reshape((-1, 3, 2))
    g = np.broadcast_to(g, lead).astype(np.int64).ravel()
    hw = np.broadcast_to(hw, lead).astype(np.int64).ravel()
    states, _ = encode_counts(flat, flat.sum(axis=1), g, hw, thresholds, fraction_channels(task))
    return states.reshape(lead + (6,))


#: place values of the state fields in the mixed radix (l most significant)
_STATE_WEIGHTS = np.cumprod((RADIX[1:] + (1,))[::-1])[::-1].astype(np.int64)


def encode_counts(
    counts, totals, goals_visited, hit_wall, thresholds: Thresholds, channels
) -> tuple[np.ndarray, np.ndarray]:
    """``(states (n, 6), state indices (n,))`` from trusted inputs: counts ``(n, 3, 2)``, their
    image totals ``(n, 2)`` (unused: :func:`encode_one` sums the counts), goals visited and
    hit wall ``(n,)``, and the task's :func:`fraction_channels`. :func:`encode_state` checks its
    inputs and calls it; the room's rules call :func:`encode_one` per drone.
    """
    counts = np.asarray(counts)
    counts = np.ascontiguousarray(counts, dtype=np.int64 if np.issubdtype(counts.dtype, np.integer) else np.float64)
    n = counts.shape[0]
    g = np.broadcast_to(np.asarray(goals_visited, dtype=np.int64), (n,)).copy()
    hw = np.broadcast_to(np.asarray(hit_wall).astype(np.int64), (n,)).copy()
    ch = np.zeros(2, dtype=np.bool_)
    ch[np.asarray(channels, dtype=np.int64)] = True
    state = np.empty((n, 6), dtype=np.int64)
    index = np.empty(n, dtype=np.int64)
    _encode_batch(
        counts,
        g,
        hw,
        float(thresholds.min_pixels),
        float(thresholds.fraction_unit),
        bool(ch[0]),
        bool(ch[1]),
        state,
        index,
    )
    return state, index


@njit(cache=True)
def encode_one(counts, goals_visited, hit_wall, min_pixels, fraction_unit, frac_red, frac_blue, state):
    """The state of one image from its counts (3, 2): columns, colour fraction (the red and/or
    blue totals as ``frac_red`` / ``frac_blue`` say), goals visited, hit wall, written into
    ``state`` (6,); returns the state index (mixed radix, l most significant). The one encoding."""
    counted = 0.0
    for k in range(3):
        state[k] = column_value(counts[k, 0], counts[k, 1], min_pixels)
    if frac_red:
        counted += counts[0, 0] + counts[1, 0] + counts[2, 0]
    if frac_blue:
        counted += counts[0, 1] + counts[1, 1] + counts[2, 1]
    state[3] = fraction_value(counted, fraction_unit)
    state[4] = goals_visited
    state[5] = hit_wall
    return ((((state[0] * 3 + state[1]) * 3 + state[2]) * 5 + state[3]) * 4 + state[4]) * 2 + state[5]


@njit(cache=True)
def _encode_batch(counts, g, hw, min_pixels, unit, frac_red, frac_blue, state, index):
    for i in range(counts.shape[0]):
        index[i] = encode_one(counts[i], g[i], hw[i], min_pixels, unit, frac_red, frac_blue, state[i])


def encode_image(
    image, goals_visited, hit_wall, task, thresholds: Thresholds, rule: str = "rgb", **rule_params
) -> np.ndarray:
    """The ``(6,)`` state of one image (pybullet path): :func:`third_counts` then :func:`encode_state`."""
    return encode_state(third_counts(image, rule, **rule_params), goals_visited, hit_wall, task, thresholds)


def _as_states(states) -> np.ndarray:
    s = np.asarray(states)
    if s.shape[-1:] != (6,):
        raise ValueError(f"states must have shape (..., 6) (l, c, r, f, g, h); got shape {s.shape}")
    s = s.astype(np.int64)
    if np.any(s < 0) or np.any(s >= np.array(RADIX)):
        raise ValueError(
            f"state fields must lie in 0..{tuple(r - 1 for r in RADIX)} (l, c, r, f, g, h); got {states!r}"
        )
    return s


def state_index(states) -> np.ndarray | int:
    """Index in 0..1079 of each state (mixed radix 3, 3, 3, 5, 4, 2; l most significant)."""
    idx = _as_states(states) @ _STATE_WEIGHTS
    return int(idx) if idx.ndim == 0 else idx


def state_from_index(index) -> np.ndarray:
    """Inverse of :func:`state_index`: ``(..., 6)`` states."""
    idx = np.asarray(index, dtype=np.int64)
    if np.any(idx < 0) or np.any(idx >= N_STATES):
        raise ValueError(f"index must be in [0, {N_STATES - 1}]; got {index!r}")
    out = np.zeros(idx.shape + (6,), dtype=np.int64)
    for i in range(5, -1, -1):
        out[..., i] = idx % RADIX[i]
        idx = idx // RADIX[i]
    return out


def state_string(state) -> str:
    """``"l,c,r;f;g;h"`` of one state, e.g. ``"0,1,0;2;0;0"``."""
    s = _as_states(state)
    if s.ndim != 1:
        raise ValueError(f"state must have shape (6,); got shape {s.shape}")
    left, centre, right, f, g, h = (int(v) for v in s)
    return f"{left},{centre},{right};{f};{g};{h}"
