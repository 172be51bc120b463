"""Two cameras behind one interface: the pybullet render (reference) and the per-column ray caster.

``make_camera(kind, task, width, height, fov_deg, camera_height)`` (in :mod:`.factory`) returns
either; both have ``counts(x, y, h) -> (n, 3, 2)`` per-third (red, blue) pixel counts. The
agreement check between them is :mod:`.agreement`; their throughput, :mod:`.bench`.
"""

from visrl.vision.cameras.base import Camera, vertical_fov_deg
from visrl.vision.cameras.factory import KINDS, make_camera
from visrl.vision.cameras.pybullet_camera import PybulletCamera
from visrl.vision.cameras.raycast import RaycastCamera

__all__ = ["KINDS", "Camera", "PybulletCamera", "RaycastCamera", "make_camera", "vertical_fov_deg"]
