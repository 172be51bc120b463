"""What both cameras share: validated camera parameters and the pinhole conventions."""

from __future__ import annotations

import math

import numpy as np

from visrl.core.validation import check_int, check_range
from visrl.scene.tasks import Task, check_pose, get_task, heading_radians
from visrl.vision.encoder import third_edges

MAX_SIDE = 4096  # largest image width or height (a TinyRenderer frame of 4096 x 4096 already takes minutes)
# clip planes (m): nearer than any pose the kinematics reach, farther than the room's diagonal
NEAR, FAR = 0.01, 30.0
# marker faces sit this far (m) in front of their wall, in both cameras, so the depth test never ties
MARKER_OFFSET = 0.002
# markers are boxes this thick (m); at grazing angles their side faces are visible, and counted
MARKER_THICKNESS = 0.001


class Camera:
    """Common part of the ray-cast and pybullet cameras; ``fov_deg`` is the horizontal field of view."""

    def __init__(self, task: Task | str, width: int = 800, height: int = 600, fov_deg: float = 90.0):
        self.task = get_task(task)
        self.width = check_int("width", width, min_value=3, max_value=MAX_SIDE)
        self.height = check_int("height", height, min_value=2, max_value=MAX_SIDE)
        self.fov_deg = check_range("fov_deg", fov_deg, 0.0, 180.0, lo_open=True, hi_open=True)
        # pybullet's computeProjectionMatrixFOV takes the VERTICAL field of view, the project specifies
        # the horizontal one (90 deg at 4:3 is about 73.7 deg vertical)
        self.vfov_deg = math.degrees(
            2.0 * math.atan(math.tan(math.radians(self.fov_deg) / 2.0) * self.height / self.width)
        )
        self.edges = third_edges(self.width)

    def poses(self, x, y, h=None, heading_rad=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # validated, 1-D
        if (h is None) == (heading_rad is None):
            raise ValueError("give exactly one of h (heading index 0..15) or heading_rad (compass radians)")
        if h is not None:
            theta = np.asarray(heading_radians(h), dtype=float)
        else:
            theta = np.asarray(heading_rad, dtype=float)
            if theta.dtype == bool or not np.all(np.isfinite(theta)):
                raise ValueError(f"heading_rad must be finite compass angles in radians; got {heading_rad!r}")
        x, y, theta = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float), theta)
        x, y, theta = (np.ascontiguousarray(a).ravel() for a in (x, y, theta))
        check_pose(self.task, x, y)
        return x, y, theta

    def counts_trusted(self, x, y, h) -> np.ndarray:  # poses the kinematics produced: a camera may skip checks
        return self.counts(x, y, h)

    def close(self) -> None:  # the pybullet client; the ray caster has nothing to release
        pass

    def __enter__(self):
        return self

    def __exit__(self, *_exc):
        self.close()

    def __repr__(self) -> str:
        return f"{type(self).__name__}(task={self.task.name!r}, width={self.width}, height={self.height}, fov_deg={self.fov_deg})"
