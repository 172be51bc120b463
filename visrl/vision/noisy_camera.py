"""A camera that renders with pybullet, passes the frame through the noise model and encodes it.

:class:`NoisyCamera` has the camera interface the room model uses (``counts(x, y, h)``,
``width``, ``height``, ``fov_deg``, ``task``), so it can be given wherever a camera is
accepted (``visrl.room.model.RoomModel``, the batched engine). Per pose it

1. renders the clean frame with the pybullet camera (TinyRenderer), or takes it from a
   cache of clean frames keyed by the exact pose: a pose that did not change (a refused
   forward move, the same start pose every episode, a path flown again) is not rendered
   again. The *noise* is drawn afresh for every frame: a hovering camera still delivers a
   new noisy image each step, only the expensive render is reused;
2. applies :class:`visrl.vision.noise.CameraNoise` with draws from its own seeded generator; a
   frame taken right after a turn is blurred as if the drone still yawed at
   ``turn_yaw_rate`` (reconstruction: the thesis waits 0.75 s after a turn, so the mean
   rate of a 22.5 deg turn is the default);
3. applies the chosen colour rule (``"rgb"`` or ``"yuv"``, :mod:`visrl.vision.encoder`) and returns
   per-third (red, blue) pixel counts.

Which frame follows a turn: callers that know it pass ``turned=`` (bool per pose) to
:meth:`NoisyCamera.counts`. Otherwise it is inferred from the previous call: when a call
has as many poses as the previous one and a drone's position is unchanged while its
heading moved by one step, that drone just turned. This is right for a single drone (bar a
reset onto the same spot one heading step away) and for a batch stepped as a whole, but a batched caller that mixes calls for subsets (resets)
can hide turns for a step; pass ``turned`` there (or set ``exposure_s=0``, frames taken
while hovering, as notebook 05's learning study does).

:func:`detection_scores` and :func:`detection_study` measure the rules' per-pixel quality
against pybullet's segmentation mask (notebook 05); :func:`bench` times render + noise +
encoder for ``python -m visrl.bench``.
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd

from visrl.core.progress import progress_bar
from visrl.core.validation import check_choice, check_int, check_range
from visrl.room import engine as room_engine
from visrl.scene.tasks import N_HEADINGS, get_task
from visrl.vision.cameras.factory import make_camera
from visrl.vision.encoder import RULES, pixel_masks, third_counts
from visrl.vision.noise import PRESET_COMPONENTS, CameraNoise, preset

#: Mean yaw rate of one 22.5 deg turn in the 0.75 s the original flight plan waits (rad/s).
TURN_YAW_RATE = math.radians(22.5) / 0.75

#: Resolution of notebook 05's learning study (also what :func:`bench` times).
NOTEBOOK_WIDTH, NOTEBOOK_HEIGHT = 80, 60


def _as_generator(rng: Any, name: str = "rng") -> np.random.Generator:
    if isinstance(rng, np.random.Generator):
        return rng
    if isinstance(rng, np.random.SeedSequence):
        return np.random.Generator(np.random.PCG64(rng))
    raise ValueError(f"{name} must be a numpy.random.Generator or SeedSequence; got {rng!r}")


class NoisyCamera:
    """pybullet render -> camera noise model -> colour rule, behind ``counts(x, y, h)``.

    Parameters
    ----------
    task:
        A :class:`visrl.scene.tasks.Task`.
    noise:
        The camera model (default: a perfect camera).
    rule:
        ``"rgb"`` (R/(R+G+B) > 0.70) or ``"yuv"`` (U < 128, V > 161) colour rule.
    rng:
        A ``numpy.random.Generator`` (or ``SeedSequence``) for the noise; all frames of a
        call draw from it in pose order. A list of them (one per drone) is the per-drone
        form :meth:`counts_at` uses.
    width, height, fov_deg, camera_height:
        Passed to the pybullet camera (the width must be even if ``noise.yuv422``).
    turn_yaw_rate:
        Yaw rate (rad/s) at which a frame right after a turn is exposed (motion blur).
    cache_mb:
        Memory for clean frames in MB (least recently used are dropped); 0 disables reuse.
    base:
        An existing pybullet camera of the same task and size to render with (optional).
    """

    def __init__(
        self,
        task,
        noise: CameraNoise | None = None,
        rule: str = "rgb",
        rng: np.random.Generator | np.random.SeedSequence | None = None,
        *,
        width: int = NOTEBOOK_WIDTH,
        height: int = NOTEBOOK_HEIGHT,
        fov_deg: float = 90.0,
        camera_height: float = 1.0,
        turn_yaw_rate: float = TURN_YAW_RATE,
        cache_mb: float = 256.0,
        base=None,
    ):
        noise = CameraNoise() if noise is None else noise
        if not isinstance(noise, CameraNoise):
            raise ValueError(f"noise must be a visrl.vision.noise.CameraNoise; got {noise!r}")
        check_choice("rule", rule, RULES)
        check_int("width", width, min_value=3)
        check_int("height", height, min_value=1)
        check_range("fov_deg", fov_deg, 0.0, 180.0, lo_open=True, hi_open=True)
        check_range("turn_yaw_rate", turn_yaw_rate, 0.0, 20.0)
        check_range("cache_mb", cache_mb, 0.0, 65536.0)
        if noise.yuv422 and width % 2:
            raise ValueError(f"width must be even when noise.yuv422 is on; got {width}")
        needs_rng = noise.read_noise > 0 or noise.shot_noise > 0
        self.rngs = None
        """one generator per drone (``rng`` given as a list), for :meth:`counts_at`"""
        if rng is None:
            if needs_rng:
                raise ValueError(
                    "rng must be a numpy.random.Generator or SeedSequence when sensor noise is on; got None"
                )
            self.rng = None
        elif isinstance(rng, (list, tuple)):
            self.rngs = [_as_generator(r, "rng[i]") for r in rng]
            self.rng = None
        else:
            self.rng = _as_generator(rng)
        if base is None:
            base = make_camera(
                "pybullet", task, width=width, height=height, fov_deg=fov_deg, camera_height=camera_height
            )
        elif (base.width, base.height) != (width, height) or abs(float(base.fov_deg) - float(fov_deg)) > 1e-9:
            raise ValueError(
                f"base camera must have width={width}, height={height}, fov_deg={fov_deg}; "
                f"got {base.width}x{base.height}, fov {base.fov_deg}"
            )
        self.base = base
        self.task = task
        self.noise = noise
        self.rule = rule
        self.width, self.height, self.fov_deg = int(width), int(height), float(fov_deg)
        self.turn_yaw_rate = float(turn_yaw_rate)
        self.cache_size = int(cache_mb * 2**20 // (3 * int(width) * int(height)))
        """clean frames the cache holds"""
        self._cache: OrderedDict[tuple, np.ndarray] = OrderedDict()
        self._last: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self.renders = 0
        """clean frames rendered so far"""
        self.frames = 0
        """frames delivered so far (renders + reused)"""

    # -- frames ----------------------------------------------------------------------------
    def clean_frame(self, x: float, y: float, h: int) -> np.ndarray:
        """The noise-free RGB render at one pose (cached; do not modify the returned array)."""
        key = (float(x), float(y), int(h) % N_HEADINGS)
        img = self._cache.get(key)
        if img is not None:
            self._cache.move_to_end(key)
            return img
        rgb, _seg = self.base.render(key[0], key[1], key[2])
        img = np.ascontiguousarray(rgb, dtype=np.uint8)
        img.setflags(write=False)
        self.renders += 1
        if self.cache_size:
            self._cache[key] = img
            if len(self._cache) > self.cache_size:
                self._cache.popitem(last=False)
        return img

    def _yaw_rates(self, x: np.ndarray, y: np.ndarray, h: np.ndarray, turned) -> np.ndarray:
        """Yaw rate per pose: ``turn_yaw_rate`` for drones that just turned (given or inferred)."""
        n = x.shape[0]
        if turned is not None:
            t = np.asarray(turned)
            if t.dtype != bool or t.shape != (n,):
                raise ValueError(f"turned must be a bool array of shape ({n},); got {t.dtype} {t.shape}")
        else:
            t = np.zeros(n, dtype=bool)
            last = self._last
            if last is not None and last[0].shape[0] == n:
                lx, ly, lh = last
                dh = np.mod(h - lh, N_HEADINGS)
                t = (x == lx) & (y == ly) & ((dh == 1) | (dh == N_HEADINGS - 1))
        self._last = (x.copy(), y.copy(), h.copy())
        return np.where(t, self.turn_yaw_rate, 0.0)

    def frame(self, x: float, y: float, h: int, yaw_rate: float = 0.0) -> np.ndarray:
        """One noisy RGB frame (draws noise from the camera's generator)."""
        self.frames += 1
        return self.noise.apply(self.clean_frame(x, y, h), self.rng, yaw_rate=yaw_rate, hfov_deg=self.fov_deg)

    # -- camera interface ------------------------------------------------------------------
    def counts(self, x, y, h, *, turned=None) -> np.ndarray:
        """Per-third (red, blue) pixel counts of the encoded noisy frames, int (n, 3, 2).

        ``h`` are heading indices 0..15 (0 = North, clockwise), as for the pybullet camera.
        ``turned`` (optional bool per pose): the frame follows a turn (motion blur); by
        default inferred from the previous call (see the module docstring).
        """
        x = np.atleast_1d(np.asarray(x, dtype=np.float64))
        y = np.atleast_1d(np.asarray(y, dtype=np.float64))
        h = np.atleast_1d(np.asarray(h))
        if not (x.shape == y.shape == h.shape) or x.ndim != 1:
            raise ValueError(f"x, y and h must be 1-D arrays of one shape; got {x.shape}, {y.shape}, {h.shape}")
        if not np.issubdtype(h.dtype, np.integer):
            raise ValueError(f"h must be integer heading indices 0..15; got dtype {h.dtype}")
        if np.any((h < 0) | (h >= N_HEADINGS)):
            raise ValueError(
                f"h must be integer heading indices 0..15; got {h[(h < 0) | (h >= N_HEADINGS)][:5].tolist()}"
            )
        h = h.astype(np.int64)
        rates = self._yaw_rates(x, y, h, turned)
        out = np.empty((x.shape[0], 3, 2), dtype=np.int64)
        for i in range(x.shape[0]):
            out[i] = third_counts(self.frame(x[i], y[i], h[i], rates[i]), self.rule)
        return out

    def counts_at(self, drones, x, y, heading_rad, yaw_rates, illumination_loss) -> np.ndarray:
        """Counts (n, 3, 2) of frames at continuous poses, each drone with its own noise stream
        (the emulated flight): pose ``j`` is rendered at compass angle ``heading_rad[j]`` and its
        noise drawn from ``rng[drones[j]]`` (``rng`` given as a list) at yaw rate
        ``yaw_rates[j]`` (clipped to +-20 rad/s), with ``illumination_loss[j]`` added to the
        model's illumination loss (capped at 0.95). Frames at continuous poses are not cached.
        """
        if self.rngs is None:
            raise ValueError("counts_at needs one generator per drone: build the camera with rng=[...]")
        out = np.zeros((len(drones), 3, 2), dtype=np.int64)
        for j, i in enumerate(drones):
            rgb, _ = self.base.render(float(x[j]), float(y[j]), heading_rad=float(heading_rad[j]))
            self.renders += 1
            self.frames += 1
            noise = self.noise
            if illumination_loss[j] > 0:
                noise = noise.replace(illumination=min(0.95, noise.illumination + illumination_loss[j]))
            img = noise.apply(rgb, self.rngs[i], yaw_rate=float(np.clip(yaw_rates[j], -20, 20)), hfov_deg=self.fov_deg)
            out[j] = third_counts(img, self.rule)
        return out

    def reset_memory(self) -> None:
        """Forget the previous poses (no blur on the next frames); the render cache stays."""
        self._last = None


# -- detection quality against the segmentation mask (notebook 05) ---------------------------


def confusion(mask: np.ndarray, truth: np.ndarray) -> tuple[int, int, int]:
    """(true positives, false positives, false negatives) of a boolean mask against the truth."""
    mask = np.asarray(mask, dtype=bool)
    truth = np.asarray(truth, dtype=bool)
    if mask.shape != truth.shape:
        raise ValueError(f"mask and truth must have one shape; got {mask.shape} and {truth.shape}")
    tp = int(np.count_nonzero(mask & truth))
    fp = int(np.count_nonzero(mask & ~truth))
    fn = int(np.count_nonzero(~mask & truth))
    return tp, fp, fn


def prf(tp, fp, fn) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Precision, recall and F1 from counts (arrays allowed); NaN where undefined (0/0)."""
    tp, fp, fn = (np.asarray(v, dtype=np.float64) for v in (tp, fp, fn))
    with np.errstate(invalid="ignore", divide="ignore"):
        precision = tp / (tp + fp)
        recall = tp / (tp + fn)
        f1 = 2 * tp / (2 * tp + fp + fn)
    return precision, recall, f1


def detection_scores(image: np.ndarray, seg: np.ndarray, rule: str) -> dict[str, int]:
    """Per-pixel confusion counts of ``rule`` on ``image`` against ``seg`` (1 red, 2 blue)."""
    check_choice("rule", rule, RULES)
    red, blue = pixel_masks(image, rule)
    seg = np.asarray(seg)
    r = confusion(red, seg == 1)
    b = confusion(blue, seg == 2)
    return {"red_tp": r[0], "red_fp": r[1], "red_fn": r[2], "blue_tp": b[0], "blue_fp": b[1], "blue_fn": b[2]}


def detection_study(
    task,
    poses: dict[str, Sequence[tuple[float, float, int]]],
    noises: dict[tuple[str, float], CameraNoise],
    seed_seq: np.random.SeedSequence,
    *,
    n_frames: int = 10,
    width: int = 320,
    height: int = 240,
    fov_deg: float = 90.0,
    yaw_rate: float = TURN_YAW_RATE,
    rules: Sequence[str] = RULES,
    base=None,
) -> pd.DataFrame:
    """Confusion counts of each rule for every (pose, camera model, noise draw).

    Each pose is rendered once; for each camera model (key ``(component, strength)``) and
    each of ``n_frames`` noise draws the noisy frame is scored by every rule against the
    clean render's segmentation mask. Noise streams: one per (model, pose), derived from
    ``seed_seq`` by spawn key (model index, pose index), so calling again with the same
    ``seed_seq`` gives the same numbers. The same noisy frame is
    scored by both rules (paired comparison). Frames are exposed at ``yaw_rate`` (the blur
    component has an effect only then).

    Returns one row per (group, pose, component, strength, frame, rule) with the six
    confusion counts.
    """
    check_int("n_frames", n_frames, min_value=1)
    for r in rules:
        check_choice("rules", r, RULES)
    if base is None:
        base = make_camera("pybullet", task, width=width, height=height, fov_deg=fov_deg)
    flat = [(g, i, p) for g, ps in poses.items() for i, p in enumerate(ps)]
    renders = [base.render(float(p[0]), float(p[1]), int(p[2])) for _g, _i, p in flat]
    keys = list(noises)
    base_key = tuple(seed_seq.spawn_key)
    rows = []
    bar = progress_bar(len(keys), "noisy-camera detection", "camera models")
    for k, key in enumerate(keys):
        bar.update(1)
        model = noises[key]
        for j, ((group, i, _pose), (rgb, seg)) in enumerate(zip(flat, renders)):
            ss = np.random.SeedSequence(seed_seq.entropy, spawn_key=base_key + (k, j), pool_size=seed_seq.pool_size)
            rng = np.random.Generator(np.random.PCG64(ss))
            rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
            for f in range(n_frames):
                img = model.apply(rgb, rng, yaw_rate=yaw_rate, hfov_deg=base.fov_deg)
                for rule in rules:
                    rows.append(
                        {
                            "group": group,
                            "pose": i,
                            "component": key[0],
                            "strength": key[1],
                            "frame": f,
                            "rule": rule,
                            **detection_scores(img, seg, rule),
                        }
                    )
    bar.close()
    return pd.DataFrame(rows)


def facing_heading(x: float, y: float, target: tuple[float, float]) -> int:
    """The heading index (0..15) closest to looking from (x, y) at ``target``."""
    theta = math.atan2(target[0] - x, target[1] - y)  # compass angle: 0 = North, clockwise
    return int(round(theta / (2 * math.pi / N_HEADINGS))) % N_HEADINGS


#: Pose groups of the detection study (one-goal room, red marker at (0, -4)), as positions;
#: the heading is the one facing the marker. near: about 1.4-2 m (around the "visited"
#: distance); far: 5-7 m; oblique: 2-4 m, seen 55-75 deg off the marker's normal.
DETECTION_POSITIONS = {
    "near": ((0.0, -2.6), (0.4, -2.4), (-0.5, -2.2)),
    "far": ((0.0, 3.0), (1.0, 2.0), (-0.8, 1.0)),
    "oblique": ((3.0, -2.6), (-3.4, -3.0), (2.8, -3.2)),
}


def detection_poses(task=None, positions: dict | None = None) -> dict[str, list[tuple[float, float, int]]]:
    """Poses ``(x, y, heading)`` per group, each facing the task's red marker."""
    task = get_task("one_goal" if task is None else task)
    red = task.marker("red")
    if red is None:
        raise ValueError(f"task must have a red marker; {task.name!r} has none")
    positions = DETECTION_POSITIONS if positions is None else positions
    return {
        g: [(float(px), float(py), facing_heading(px, py, red.centre)) for px, py in ps] for g, ps in positions.items()
    }


def noise_grid(components: Sequence[str], strengths: Sequence[float]) -> dict[tuple[str, float], CameraNoise]:
    """Camera models keyed ``(component, strength)`` built with :func:`visrl.vision.noise.preset`.

    A component is one of ``visrl.vision.noise.PRESET_COMPONENTS``, several joined by ``+``
    (e.g. ``"sensor+illumination"``: both at the same strength), or ``"all"``.
    """
    out = {}
    for comp in components:
        parts = PRESET_COMPONENTS if comp == "all" else tuple(str(comp).split("+"))
        for part in parts:
            check_choice("components", part, PRESET_COMPONENTS + ("all",))
        for st in strengths:
            out[(comp, float(st))] = preset(st, parts)
    return out


def summarize_detection(df: pd.DataFrame, colour: str = "red", n_boot: int = 1000, seed: int = 0) -> pd.DataFrame:
    """Pooled precision, recall and F1 per (component, strength, rule, group) with 95% intervals.

    Pooled: the confusion counts are summed over poses and frames before the ratios are
    taken (every pixel weighs the same). Intervals: percentile bootstrap over frames
    (resampling whole frames, with all their poses, keeps the frames' correlation). Rows
    with ``group="all"`` pool every pose group.
    """
    check_choice("colour", colour, ("red", "blue"))
    check_int("n_boot", n_boot, min_value=1)
    tp, fp, fn = f"{colour}_tp", f"{colour}_fp", f"{colour}_fn"
    rng = np.random.default_rng(seed)
    both = pd.concat([df, df.assign(group="all")], ignore_index=True)
    out = []
    for (comp, s, rule, group), g in both.groupby(["component", "strength", "rule", "group"], sort=True):
        per_frame = g.groupby("frame")[[tp, fp, fn]].sum().to_numpy(dtype=np.float64)
        n = per_frame.shape[0]
        p, r, f = prf(*per_frame.sum(axis=0))
        idx = rng.integers(0, n, size=(n_boot, n))
        boot = per_frame[idx].sum(axis=1)  # (n_boot, 3)
        bp, br, bf = prf(boot[:, 0], boot[:, 1], boot[:, 2])
        row = {
            "component": comp,
            "strength": s,
            "rule": rule,
            "group": group,
            "frames": n,
            "tp": per_frame[:, 0].sum(),
            "fp": per_frame[:, 1].sum(),
            "fn": per_frame[:, 2].sum(),
        }
        for name, v, b in (("precision", p, bp), ("recall", r, br), ("f1", f, bf)):
            row[name] = float(v)
            row[f"{name}_lo"], row[f"{name}_hi"] = (
                np.nanpercentile(b, [2.5, 97.5]).tolist() if np.any(np.isfinite(b)) else (np.nan, np.nan)
            )
        out.append(row)
    return pd.DataFrame(out)


# -- learning through the noisy camera (notebook 05) ---------------------------------------------


def train_noisy(
    conditions,
    n_runs: int,
    seed: int,
    *,
    noise: CameraNoise,
    rule: str,
    noise_seed: np.random.SeedSequence,
    width: int = NOTEBOOK_WIDTH,
    height: int = NOTEBOOK_HEIGHT,
    fov_deg: float = 90.0,
    **train_kw,
):
    """Train with :func:`visrl.room.engine.train` through a :class:`NoisyCamera`.

    The engine's own semantics (seeds, schedule, updates) are used unchanged; only its
    camera is this module's noisy one (passed as the engine's ``camera_factory``, whose
    counts the engine never memoises: that would freeze one noise draw per pose). The noise draws come from one generator seeded
    with ``noise_seed`` shared by all runs of the call (frames drawn in the engine's slot
    order), so a run's noise depends on the batch it ran in; same arguments -> same result.
    Returns ``(result, cameras)``.
    """
    check_choice("rule", rule, RULES)
    made: list[NoisyCamera] = []

    def factory(task, w, h, fov):
        cam = NoisyCamera(
            task, noise, rule, np.random.Generator(np.random.PCG64(noise_seed)), width=w, height=h, fov_deg=fov
        )
        made.append(cam)
        return cam

    result = room_engine.train(
        conditions,
        n_runs,
        seed,
        camera="pybullet",
        width=width,
        height=height,
        fov_deg=fov_deg,
        camera_factory=factory,
        **train_kw,
    )
    return result, made


# -- benchmark -----------------------------------------------------------------------------------


def bench(quick: bool) -> dict[str, float]:
    """Frames per second at notebook 05's learning resolution: render alone, noise alone,
    encoder alone, and the whole chain (render + noise + encoder) per rule, without and with
    frame reuse. The camera model is the notebook's heaviest learning condition (every
    component at strength 0.5, frames taken hovering: no blur)."""
    task = get_task("one_goal")
    n = 40 if quick else 200
    rng = np.random.default_rng(0)
    xs = np.round(rng.uniform(-3.0, 3.0, n), 1)
    ys = np.round(rng.uniform(-3.0, 3.0, n), 1)
    hs = rng.integers(0, N_HEADINGS, n)
    model = preset(0.5).replace(exposure_s=0.0)
    out: dict[str, float] = {"noisy_camera.width": NOTEBOOK_WIDTH, "noisy_camera.height": NOTEBOOK_HEIGHT}

    cam = NoisyCamera(task, model, "rgb", np.random.default_rng(1), cache_mb=0)
    t = time.perf_counter()
    frames = [cam.clean_frame(xs[i], ys[i], hs[i]) for i in range(n)]
    out["noisy_camera.render_fps"] = n / (time.perf_counter() - t)
    t = time.perf_counter()
    noisy = [model.apply(f, cam.rng) for f in frames]
    out["noisy_camera.noise_fps"] = n / (time.perf_counter() - t)
    for rule in RULES:
        t = time.perf_counter()
        for f in noisy:
            third_counts(f, rule)
        out[f"noisy_camera.encoder_{rule}_fps"] = n / (time.perf_counter() - t)
    for rule in RULES:
        c = NoisyCamera(task, model, rule, np.random.default_rng(2), cache_mb=0, base=cam.base)
        t = time.perf_counter()
        c.counts(xs, ys, hs)
        out[f"noisy_camera.chain_{rule}_fps"] = n / (time.perf_counter() - t)
    # frame reuse: the same poses again, clean frames from the cache (noise + encoder only)
    c = NoisyCamera(task, model, "yuv", np.random.default_rng(3), base=cam.base)
    c.counts(xs, ys, hs)
    t = time.perf_counter()
    c.counts(xs, ys, hs)
    out["noisy_camera.chain_reused_fps"] = n / (time.perf_counter() - t)
    cam.base.close()
    return out
