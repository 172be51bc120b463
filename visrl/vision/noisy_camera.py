"""A camera that renders with pybullet, passes the frame through the noise model and encodes it.

:class:`NoisyCamera` has the room model's camera interface (``counts(x, y, h)``, ``width``,
``height``, ``fov_deg``, ``task``). The clean render of a pose is cached (a refused move, the same
start every episode: no new render); the noise is drawn afresh for every frame (a hovering camera
still delivers a new noisy image each step). A frame right after a turn is blurred as if the drone
still yawed at :data:`TURN_YAW_RATE` (reconstruction: the mean rate of a 22.5 deg turn over the
0.75 s the thesis waits): a drone at an unchanged position since the previous call of as many
poses, its heading one step away, just turned (a caller mixing calls for subsets can hide turns:
take frames hovering with ``exposure_s=0``). Also: notebook 05's detection study and the bench.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Sequence

import numpy as np
import pandas as pd

from visrl.core.progress import progress_bar
from visrl.core.seeding import child_seed, make_rng
from visrl.core.validation import check_choice, check_int, check_range
from visrl.scene.tasks import COLOURS, N_HEADINGS, check_headings, get_task
from visrl.vision.cameras import make_camera
from visrl.vision.encoder import RULES, pixel_masks, third_counts
from visrl.vision.noise import PRESET_COMPONENTS, CameraNoise, preset

#: Mean yaw rate of one 22.5 deg turn in the 0.75 s the original flight plan waits (rad/s).
TURN_YAW_RATE = math.radians(22.5) / 0.75

#: Resolution of notebook 05's learning study (also what :func:`bench` times).
NOTEBOOK_WIDTH, NOTEBOOK_HEIGHT = 80, 60


class NoisyCamera:
    """pybullet render -> :class:`visrl.vision.noise.CameraNoise` -> colour rule, behind ``counts(x, y, h)``.

    ``rng``: the noise's generator (all frames of a call draw from it in pose order), or a list of
    them, one per drone, for :meth:`counts_at`; it may be None only without sensor noise.
    ``cache_mb``: memory for clean frames (least recently used dropped; 0: no reuse). ``base``: an
    existing pybullet camera of the same size to render with, or a NoisyCamera whose renderer and
    clean-frame cache to share (a clean frame depends on the pose only, not on noise or rule).
    """

    def __init__(
        self,
        task,
        noise: CameraNoise | None = None,
        rule: str = "rgb",
        rng: np.random.Generator | Sequence[np.random.Generator] | None = None,
        *,
        width: int = NOTEBOOK_WIDTH,
        height: int = NOTEBOOK_HEIGHT,
        fov_deg: float = 90.0,
        cache_mb: float = 256.0,
        base=None,
    ):
        self.noise = CameraNoise() if noise is None else noise
        if not isinstance(self.noise, CameraNoise):
            raise ValueError(f"noise must be a visrl.vision.noise.CameraNoise; got {noise!r}")
        self.rule = check_choice("rule", rule, RULES)
        check_range("cache_mb", cache_mb, 0.0, 65536.0)
        shared, base = (base, base.base) if isinstance(base, NoisyCamera) else (None, base)
        if base is None:
            base = make_camera("pybullet", task, width, height, fov_deg)
        elif (base.width, base.height) != (width, height) or abs(float(base.fov_deg) - float(fov_deg)) > 1e-9:
            raise ValueError(
                f"base camera must have width={width}, height={height}, fov_deg={fov_deg}; "
                f"got {base.width}x{base.height}, fov {base.fov_deg}"
            )
        if self.noise.yuv422 and base.width % 2:
            raise ValueError(f"width must be even when noise.yuv422 is on; got {width}")
        many = isinstance(rng, (list, tuple))
        for r in rng if many else [rng]:
            if not isinstance(r, np.random.Generator) and (
                r is not None or self.noise.read_noise or self.noise.shot_noise
            ):
                raise ValueError(f"rng must be a numpy.random.Generator (or a list of them); got {r!r}")
        self.rng, self.rngs = (None, list(rng)) if many else (rng, None)
        self.base, self.task = base, base.task
        self.width, self.height, self.fov_deg = base.width, base.height, base.fov_deg
        # clean renders per pose, least recently used dropped (maxsize 0: no reuse)
        maxsize = int(cache_mb * 2**20 // (3 * self.width * self.height))
        self.clean_frame = shared.clean_frame if shared else functools.lru_cache(maxsize=maxsize)(self._render)
        self._last: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self.renders = 0  # clean frames rendered so far (by every camera sharing this one's cache)
        self.frames = 0  # frames delivered so far (renders + reused)

    def _render(self, x: float, y: float, h: int) -> np.ndarray:  # read-only: clean_frame caches it
        img = np.ascontiguousarray(self.base.render(float(x), float(y), int(h))[0], dtype=np.uint8)
        img.setflags(write=False)
        self.renders += 1
        return img

    def _yaw_rates(self, x: np.ndarray, y: np.ndarray, h: np.ndarray) -> np.ndarray:
        """TURN_YAW_RATE for the drones that just turned (inferred from the last call), else 0."""
        t = np.zeros(x.shape[0], dtype=bool)
        if self._last is not None and self._last[0].shape == x.shape:
            lx, ly, lh = self._last
            dh = np.mod(h - lh, N_HEADINGS)
            t = (x == lx) & (y == ly) & ((dh == 1) | (dh == N_HEADINGS - 1))
        self._last = (x.copy(), y.copy(), h.copy())
        return np.where(t, TURN_YAW_RATE, 0.0)

    def frame(self, x: float, y: float, h: int, yaw_rate: float = 0.0) -> np.ndarray:
        self.frames += 1
        return self.noise.apply(self.clean_frame(x, y, h), self.rng, yaw_rate=yaw_rate, hfov_deg=self.fov_deg)

    def counts(self, x, y, h) -> np.ndarray:
        x = np.atleast_1d(np.asarray(x, dtype=np.float64))
        y = np.atleast_1d(np.asarray(y, dtype=np.float64))
        h = np.atleast_1d(check_headings(h))
        if not (x.shape == y.shape == h.shape) or x.ndim != 1:
            raise ValueError(f"x, y and h must be 1-D arrays of one shape; got {x.shape}, {y.shape}, {h.shape}")
        rates = self._yaw_rates(x, y, h)
        out = [third_counts(self.frame(*pose), self.rule) for pose in zip(x, y, h, rates)]
        return np.array(out, dtype=np.int64).reshape(-1, 3, 2)

    def counts_at(self, drones, x, y, heading_rad, yaw_rates, illumination_loss) -> np.ndarray:
        """Counts (n, 3, 2) at continuous poses (the emulated flight), not cached: pose ``j`` draws its
        noise from ``rng[drones[j]]`` at yaw rate ``yaw_rates[j]`` (clipped to +-20 rad/s), with
        ``illumination_loss[j]`` added to the model's illumination loss (capped at 0.95)."""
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


# -- detection quality against the segmentation mask (notebook 05) ---------------------------

CONFUSION = ("tp", "fp", "fn")


def confusion(mask: np.ndarray, truth: np.ndarray) -> tuple[int, int, int]:
    """(true positives, false positives, false negatives) of a boolean mask."""
    mask, truth = np.asarray(mask, dtype=bool), np.asarray(truth, dtype=bool)
    if mask.shape != truth.shape:
        raise ValueError(f"mask and truth must have one shape; got {mask.shape} and {truth.shape}")
    return tuple(int(np.count_nonzero(a & b)) for a, b in ((mask, truth), (mask, ~truth), (~mask, truth)))


def prf(tp, fp, fn) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Precision, recall and F1 from counts (arrays allowed); NaN where undefined (0/0)."""
    tp, fp, fn = (np.asarray(v, dtype=np.float64) for v in (tp, fp, fn))
    with np.errstate(invalid="ignore", divide="ignore"):
        return tp / (tp + fp), tp / (tp + fn), 2 * tp / (2 * tp + fp + fn)


def detection_scores(image: np.ndarray, seg: np.ndarray, rule: str) -> dict[str, int]:
    """``red_tp`` ... ``blue_fn`` of ``rule`` on ``image`` against ``seg`` (1 red, 2 blue)."""
    masks = pixel_masks(image, rule)
    seg = np.asarray(seg)
    return {
        f"{colour}_{k}": v
        for label, (colour, mask) in enumerate(zip(COLOURS, masks), start=1)
        for k, v in zip(CONFUSION, confusion(mask, seg == label))
    }


def detection_study(
    task,
    poses: dict[str, Sequence[tuple[float, float, int]]],
    noises: dict[tuple[str, float], CameraNoise],
    seed_seq: np.random.SeedSequence,
    *,
    n_frames: int = 10,
    base=None,
) -> pd.DataFrame:
    """Confusion counts per (pose group, pose, camera model, noise draw, rule): each pose rendered once
    (``base``: default 320 x 240), each noisy frame (blurred at TURN_YAW_RATE) scored by every rule
    (paired) against the clean render's mask. One noise stream per (model k, pose j): ``seed_seq``'s
    spawn key + (k, j)."""
    check_int("n_frames", n_frames, min_value=1)
    if base is None:
        base = make_camera("pybullet", task, width=320, height=240)
    flat = [(g, i, p) for g, ps in poses.items() for i, p in enumerate(ps)]
    renders = [base.render(float(p[0]), float(p[1]), int(p[2])) for _g, _i, p in flat]
    rows = []
    bar = progress_bar(len(noises), "noisy-camera detection", "camera models")
    for k, key in enumerate(noises):
        bar.update(1)
        for j, ((group, i, _pose), (rgb, seg)) in enumerate(zip(flat, renders)):
            rng = make_rng(child_seed(seed_seq, k, j))
            rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
            for f in range(n_frames):
                img = noises[key].apply(rgb, rng, yaw_rate=TURN_YAW_RATE, hfov_deg=base.fov_deg)
                head = {"group": group, "pose": i, "component": key[0], "strength": key[1], "frame": f}
                rows += [{**head, "rule": rule, **detection_scores(img, seg, rule)} for rule in RULES]
    bar.close()
    return pd.DataFrame(rows)


#: Pose groups of the detection study (one-goal room, red marker at (0, -4)), as positions;
#: the heading is the one facing the marker. near: about 1.4-2 m (around the "visited"
#: distance); far: 5-7 m; oblique: 2-4 m, seen 55-75 deg off the marker's normal.
DETECTION_POSITIONS = {
    "near": ((0.0, -2.6), (0.4, -2.4), (-0.5, -2.2)),
    "far": ((0.0, 3.0), (1.0, 2.0), (-0.8, 1.0)),
    "oblique": ((3.0, -2.6), (-3.4, -3.0), (2.8, -3.2)),
}


def detection_poses(task=None) -> dict[str, list[tuple[float, float, int]]]:
    """DETECTION_POSITIONS as poses, each at the heading index closest to facing the red marker."""
    task = get_task("one_goal" if task is None else task)
    red = task.marker("red")
    if red is None:
        raise ValueError(f"task must have a red marker; {task.name!r} has none")
    step = 2 * math.pi / N_HEADINGS
    return {  # atan2(dx, dy): the compass angle, 0 = North, clockwise
        g: [
            (float(px), float(py), round(math.atan2(red.centre[0] - px, red.centre[1] - py) / step) % N_HEADINGS)
            for px, py in ps
        ]
        for g, ps in DETECTION_POSITIONS.items()
    }


def noise_grid(components: Sequence[str], strengths: Sequence[float]) -> dict[tuple[str, float], CameraNoise]:
    """Camera models keyed ``(component, strength)`` from :func:`preset`; a component is one of
    PRESET_COMPONENTS, several joined by ``+``, or ``"all"``."""
    out = {}
    for comp in components:
        parts = PRESET_COMPONENTS if comp == "all" else tuple(str(comp).split("+"))
        for part in parts:
            check_choice("components", part, PRESET_COMPONENTS + ("all",))
        for st in strengths:
            out[(comp, float(st))] = preset(st, parts)
    return out


def summarize_detection(df: pd.DataFrame, colour: str = "red", n_boot: int = 1000, seed: int = 0) -> pd.DataFrame:
    """Precision, recall and F1 per (component, strength, rule, group, also "all"), pooled (counts summed
    before the ratios: every pixel weighs the same), with 95 % percentile-bootstrap intervals over
    whole frames (keeping their poses' correlation)."""
    check_choice("colour", colour, COLOURS)
    check_int("n_boot", n_boot, min_value=1)
    cols = [f"{colour}_{k}" for k in CONFUSION]
    rng = np.random.default_rng(seed)
    both = pd.concat([df, df.assign(group="all")], ignore_index=True)
    out = []
    for (comp, s, rule, group), g in both.groupby(["component", "strength", "rule", "group"], sort=True):
        per_frame = g.groupby("frame")[cols].sum().to_numpy(dtype=np.float64)
        n = per_frame.shape[0]
        total = per_frame.sum(axis=0)
        boot = per_frame[rng.integers(0, n, size=(n_boot, n))].sum(axis=1)  # (n_boot, 3)
        row = {"component": comp, "strength": s, "rule": rule, "group": group, "frames": n}
        row.update(zip(CONFUSION, total))
        for name, v, b in zip(("precision", "recall", "f1"), prf(*total), prf(*boot.T)):
            row[name] = float(v)
            finite = np.any(np.isfinite(b))
            row[f"{name}_lo"], row[f"{name}_hi"] = (
                np.nanpercentile(b, [2.5, 97.5]).tolist() if finite else (np.nan,) * 2
            )
        out.append(row)
    return pd.DataFrame(out)


def bench(quick: bool, smoke: bool = False) -> dict[str, float]:
    """Frames per second at notebook 05's learning resolution: render, noise and encoder alone, and
    the whole chain per rule, without and with frame reuse. The camera model is the notebook's
    heaviest learning condition (every component at strength 0.5, frames taken hovering)."""
    task = get_task("one_goal")
    n = 3 if smoke else 40 if quick else 200
    rng = np.random.default_rng(0)
    xs = np.round(rng.uniform(-3.0, 3.0, n), 1)
    ys = np.round(rng.uniform(-3.0, 3.0, n), 1)
    hs = rng.integers(0, N_HEADINGS, n)
    model = preset(0.5).replace(exposure_s=0.0)
    out: dict[str, float] = {"noisy_camera.width": NOTEBOOK_WIDTH, "noisy_camera.height": NOTEBOOK_HEIGHT}

    def fps(key: str, fn) -> None:
        t = time.perf_counter()
        fn()
        out[f"noisy_camera.{key}_fps"] = n / (time.perf_counter() - t)

    cam = NoisyCamera(task, model, "rgb", np.random.default_rng(1), cache_mb=0)
    frames: list = []
    noisy: list = []
    fps("render", lambda: frames.extend(cam.clean_frame(xs[i], ys[i], hs[i]) for i in range(n)))
    fps("noise", lambda: noisy.extend(model.apply(f, cam.rng) for f in frames))
    for rule in RULES:
        fps(f"encoder_{rule}", lambda rule=rule: [third_counts(f, rule) for f in noisy])
    for rule in RULES:
        c = NoisyCamera(task, model, rule, np.random.default_rng(2), cache_mb=0, base=cam.base)
        fps(f"chain_{rule}", lambda c=c: c.counts(xs, ys, hs))
    # frame reuse: the same poses again, clean frames from the cache (noise + encoder only)
    c = NoisyCamera(task, model, "yuv", np.random.default_rng(3), base=cam.base)
    c.counts(xs, ys, hs)
    fps("chain_reused", lambda: c.counts(xs, ys, hs))
    cam.base.close()
    return out
