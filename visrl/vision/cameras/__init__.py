"""Two cameras behind one interface (:mod:`.factory`), their agreement check (:mod:`.agreement`) and bench."""

from visrl.vision.cameras.base import Camera
from visrl.vision.cameras.factory import KINDS, make_camera
from visrl.vision.cameras.pybullet_camera import PybulletCamera
from visrl.vision.cameras.raycast import RaycastCamera

__all__ = ["KINDS", "Camera", "PybulletCamera", "RaycastCamera", "make_camera"]
