"""Do the ray-cast camera and the pybullet render plus RGB encoder agree? (issue 3's acceptance check)

A seeded pose agrees on the state if both cameras' counts give equal ``l, c, r, f``, and on the
counts if each of the six is within :func:`count_tolerance`; the poses mix the cases where the two could differ.
"""

from __future__ import annotations

from functools import partial

import numpy as np
import pandas as pd

from visrl.core.seeding import make_rng, run_seed_sequences
from visrl.core.validation import check_int
from visrl.scene.tasks import (
    COLOURS,
    N_HEADINGS,
    START_LATTICE,
    TASK_NAMES,
    Task,
    get_task,
    in_flight_area,
    inside_room,
    wall_distance,
)
from visrl.vision.cameras import make_camera
from visrl.vision.encoder import REFERENCE_PIXELS, Thresholds, encode_state, state_string

THIRDS = ("left", "centre", "right")
STATE_REQUIRED = 0.98
COUNTS_REQUIRED = 0.95


def count_tolerance(reference, width: int, height: int):  # max(3 %, 150 px at 800 x 600, scaled)
    return np.maximum(0.03 * np.asarray(reference, dtype=float), 150.0 * width * height / REFERENCE_PIXELS)


def _rejection(n: int, draw, accept) -> list[np.ndarray]:  # first n accepted; draw(m): columns, x and y first
    parts, total = [], 0
    while total < n:
        cols = draw(4 * n + 16)
        ok = accept(cols[0], cols[1])
        parts.append([c[ok] for c in cols])
        total += int(ok.sum())
    return [np.concatenate(c)[:n] for c in zip(*parts)] if parts else draw(0)


def _compass(dx, dy):
    return np.mod(np.arctan2(dx, dy), 2 * np.pi)


def agreement_poses(task: Task | str, n: int, rng: np.random.Generator) -> pd.DataFrame:
    """``n`` test poses (kind, x, y, heading_rad): 20 % lattice (what the agent sees), 20 % uniform
    (continuous), 30 % facing a marker from 0.25-3 m, 15 % within 0.3 m of a wall, 15 % occlusion
    (corridor: looking at the red goal past the stem's walls; other tasks: more facing poses)."""
    task = get_task(task)
    n = check_int("n", n, min_value=1)
    sizes = np.floor(np.array([0.2, 0.2, 0.3, 0.15, 0.15]) * n).astype(int)
    sizes[2] += n - sizes.sum()
    xmin, ymin = np.min(task.area[:, [0, 2]], axis=0)
    xmax, ymax = np.max(task.area[:, [1, 3]], axis=0)

    def inside(x, y):
        return in_flight_area(task, x, y) & inside_room(task, x, y, margin=0.03)

    def uniform(k: int, accept=None):
        ok = inside if accept is None else lambda x, y: inside(x, y) & accept(x, y)
        return _rejection(k, lambda m: (rng.uniform(xmin, xmax, m), rng.uniform(ymin, ymax, m)), ok)

    def facing(k: int, max_dist: float, spread_deg: float):  # towards a marker's centre +- normal noise
        def draw(m):
            mk = [task.markers[i] for i in rng.integers(0, len(task.markers), m)]
            (cx, cy), (nx, ny) = (np.array([getattr(o, a) for o in mk]).reshape(m, 2).T for a in ("centre", "normal"))
            dist, lateral = rng.uniform(0.25, max_dist, m), rng.uniform(-1.5, 1.5, m)
            x, y = cx + dist * nx + lateral * ny, cy + dist * ny - lateral * nx
            return x, y, np.mod(_compass(cx - x, cy - y) + np.radians(rng.normal(0.0, spread_deg, m)), 2 * np.pi)

        return _rejection(k, draw, inside)

    def frame(kind: str, x, y, heading):
        return pd.DataFrame({"kind": kind, "x": x, "y": y, "heading_rad": heading})

    lattice = _rejection(
        sizes[0], lambda m: (rng.choice(START_LATTICE, m), rng.choice(START_LATTICE, m)), partial(in_flight_area, task)
    )
    parts = [frame("lattice", *lattice, rng.integers(0, N_HEADINGS, sizes[0]) * (2 * np.pi / N_HEADINGS))]
    parts.append(frame("uniform", *uniform(sizes[1]), rng.uniform(0, 2 * np.pi, sizes[1])))
    parts.append(frame("facing", *facing(sizes[2], 3.0, 25.0)))
    near = uniform(sizes[3], lambda x, y: wall_distance(task, x, y) < 0.3)
    parts.append(frame("near_wall", *near, rng.uniform(0, 2 * np.pi, sizes[3])))
    red = task.marker("red")
    if task.name == "corridor" and red is not None:
        # Upper stem and western crossbar: the line of sight to (4, 3) grazes the stem's east wall
        # corner at (1, 1.9), so the red goal is fully, partly or not hidden.
        x, y = uniform(sizes[4], lambda x, y: (y > -0.5) & (x < 0.9))
        head = _compass(red.centre[0] - x, red.centre[1] - y) + np.radians(rng.normal(0.0, 15.0, sizes[4]))
        parts.append(frame("occlusion", x, y, np.mod(head, 2 * np.pi)))
    else:
        parts.append(frame("facing", *facing(sizes[4], 5.0, 35.0)))
    return pd.concat(parts, ignore_index=True)


def agreement_check(task: Task | str, n_poses: int = 300, width: int = 800, height: int = 600, seed: int = 0):
    """One row per pose: task, kind, x, y, heading_deg; per third and colour the counts ``rc_*`` (ray
    cast), ``pb_*`` (RGB rule on the render), ``seg_*`` (segmentation mask); both states,
    ``state_equal``, ``max_abs_diff``, ``counts_ok`` and ``agree`` (both)."""
    task = get_task(task)
    n_poses = check_int("n_poses", n_poses, min_value=1, max_value=100_000)
    seed = check_int("seed", seed, min_value=0)
    rng = make_rng(run_seed_sequences(seed, 1, condition=TASK_NAMES.index(task.name))[0])
    poses = agreement_poses(task, n_poses, rng)
    rc_cam = make_camera("raycast", task, width, height)
    with make_camera("pybullet", task, width, height) as pb_cam:
        rc = rc_cam.counts(poses.x.values, poses.y.values, heading_rad=poses.heading_rad.values)
        pb, seg = pb_cam.rule_and_mask_counts(poses.x.values, poses.y.values, heading_rad=poses.heading_rad.values)
    thr = Thresholds.scaled(width, height)
    s_rc = encode_state(rc, 0, 0, task, thr)
    s_pb = encode_state(pb, 0, 0, task, thr)
    tol = count_tolerance(pb, width, height)
    diff = np.abs(rc - pb)
    df = poses.assign(heading_deg=np.degrees(poses.heading_rad)).drop(columns="heading_rad")
    df.insert(0, "task", task.name)
    for i, third in enumerate(THIRDS):
        for j, colour in enumerate(COLOURS):
            df[f"rc_{third}_{colour}"] = rc[:, i, j]
            df[f"pb_{third}_{colour}"] = pb[:, i, j]
            df[f"seg_{third}_{colour}"] = seg[:, i, j]
    df["state_raycast"] = [state_string(s) for s in s_rc]
    df["state_pybullet"] = [state_string(s) for s in s_pb]
    df["state_equal"] = np.all(s_rc == s_pb, axis=1)
    df["max_abs_diff"] = diff.reshape(len(df), -1).max(axis=1)
    df["counts_ok"] = np.all(diff <= tol, axis=(1, 2))
    df["agree"] = df.state_equal & df.counts_ok
    df.attrs.update(width=width, height=height, seed=seed, fov_deg=rc_cam.fov_deg)
    return df


def agreement_summary(df: pd.DataFrame) -> pd.DataFrame:  # per task: rates and whether each meets its bar
    out = df.groupby("task", sort=False).agg(
        poses=("agree", "size"),
        state_equal=("state_equal", "mean"),
        counts_ok=("counts_ok", "mean"),
        max_abs_diff=("max_abs_diff", "max"),
    )
    out["state_meets_98"] = out.state_equal >= STATE_REQUIRED
    out["counts_meet_95"] = out.counts_ok >= COUNTS_REQUIRED
    return out
