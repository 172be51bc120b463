"""``camera.`` section of ``python -m visrl.bench``: poses per second of both cameras, same run."""

from __future__ import annotations

import time

from visrl.core.seeding import make_rng, run_seed_sequences
from visrl.scene.tasks import TASK_NAMES
from visrl.vision.cameras import make_camera
from visrl.vision.cameras.agreement import agreement_poses


def _rate(fn, n_poses: int, min_seconds: float) -> float:  # the best of >= 3 calls lasting >= min_seconds
    fn()  # warm-up (first-call allocations, pybullet scene upload)
    times: list[float] = []
    while sum(times) < min_seconds or len(times) < 3:
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return n_poses / min(times)


def bench(quick: bool, smoke: bool = False) -> dict[str, float]:
    """Ray-cast camera (batched, 200 poses) vs pybullet TinyRenderer at 800x600 and 160x120 (one-goal room)."""
    task = "one_goal"
    rng = make_rng(run_seed_sequences(0, 1, condition=TASK_NAMES.index(task))[0])
    poses = agreement_poses(task, 200, rng)
    x, y, th = poses.x.values, poses.y.values, poses.heading_rad.values
    rc = make_camera("raycast", task, 800, 600)
    out: dict[str, float] = {}
    ray_s = 0.0 if smoke else 0.5 if quick else 2.0
    out["camera.raycast_poses_per_s"] = _rate(lambda: rc.counts(x, y, heading_rad=th), 200, ray_s)
    for w, h, n in ((800, 600, 1 if smoke else 2 if quick else 8), (160, 120, 2 if smoke else 20 if quick else 100)):
        with make_camera("pybullet", task, w, h) as pb:
            out[f"camera.pybullet_poses_per_s_{w}x{h}"] = _rate(
                lambda n=n: pb.counts(x[:n], y[:n], heading_rad=th[:n]), n, 0.0 if quick else 2.0
            )
    for size in ("800x600", "160x120"):
        out[f"camera.raycast_vs_pybullet_{size}"] = (
            out["camera.raycast_poses_per_s"] / out[f"camera.pybullet_poses_per_s_{size}"]
        )
    out["camera.pybullet_ms_per_frame_800x600"] = 1000.0 / out["camera.pybullet_poses_per_s_800x600"]
    return out
