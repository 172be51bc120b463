"""Two cameras behind one interface (:func:`make_camera`), their agreement check (:mod:`.agreement`) and bench."""

from __future__ import annotations

from visrl.core.validation import check_choice
from visrl.scene.tasks import Task
from visrl.vision.cameras.base import Camera
from visrl.vision.cameras.pybullet_camera import PybulletCamera
from visrl.vision.cameras.raycast import RaycastCamera

KINDS = ("raycast", "pybullet")
__all__ = ["KINDS", "Camera", "PybulletCamera", "RaycastCamera", "make_camera"]


def make_camera(
    kind: str,
    task: Task | str,
    width: int = 800,
    height: int = 600,
    fov_deg: float = 90.0,
    **options,
) -> Camera:
    """A camera of ``kind`` (the pybullet render is the reference) for ``task``; ``fov_deg`` is the
    HORIZONTAL field of view (reconstruction: 90 deg)."""
    check_choice("kind", kind, KINDS)
    cls = RaycastCamera if kind == "raycast" else PybulletCamera
    return cls(task, width, height, fov_deg, **options)
