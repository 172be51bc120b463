"""The pybullet camera: the room built from the task's data and rendered with TinyRenderer.

Scene: one box behind each wall segment of the task's outline (its inner face on the
segment), a floor and a ceiling slab, and one thin box per marker whose face is
``MARKER_OFFSET`` in front of its wall. Rendering uses a DIRECT client (no GUI, runs on
CPU-only machines), ``ER_TINY_RENDERER``, a fixed light, no shadows and no specular
highlights, so the same pose always gives the same image. The segmentation mask maps
pybullet's per-pixel body ids to -1 nothing drawn / 0 room / 1 red marker / 2 blue marker.

Eye-plane guard: TinyRenderer clips triangles at the near plane but shades the clipped pixels
with the perspective-correct weights of the unclipped triangle (bullet3's ``triangleClipped``),
which divide by each vertex's depth along the view axis. A vertex exactly in the eye plane
(depth 0 in float32) turns them into inf/NaN and the triangle comes out black or missing
(measured: 6e-7 m from the plane renders right, 6e-8 m does not). The room sits on the drone's
0.1 m lattice, so this is common (the slabs' corners from (0, 0) at the diagonal headings: 47 %
of the frame black; the corridor's reflex corners, which any model of it has as vertices). So
:meth:`PybulletCamera._eye` moves the eye along the view axis by the smallest multiple of
:data:`EYE_PLANE_CLEARANCE` that keeps every scene vertex at least that far from the eye plane;
other poses (nearly all) render exactly as without the guard, and the move is well under a pixel.

Colours: walls light grey, floor beige, ceiling off-white; under the fixed light their
R / (R + G + B) stays below 0.45 and their YUV chroma near neutral, so neither colour rule
takes them for red or blue; markers are pure red (1, 0, 0) and pure blue (0, 0, 1).
"""

from __future__ import annotations

import contextlib
import math

import numpy as np

from visrl.core.native import import_pybullet
from visrl.core.validation import check_choice, check_range
from visrl.scene.tasks import CAMERA_HEIGHT, Task
from visrl.vision.cameras.base import FAR, MARKER_OFFSET, MARKER_THICKNESS, NEAR, Camera
from visrl.vision.encoder import RGB_THRESHOLD, RULES, mask_third_counts, pixel_masks

p = import_pybullet()

WALL_RGBA = (0.72, 0.72, 0.70, 1.0)
FLOOR_RGBA = (0.78, 0.70, 0.56, 1.0)
CEILING_RGBA = (0.90, 0.89, 0.86, 1.0)
MARKER_RGBA = {"red": (1.0, 0.0, 0.0, 1.0), "blue": (0.0, 0.0, 1.0, 1.0)}
WALL_THICKNESS = 0.1
LIGHT_DIRECTION = (0.35, -0.5, 1.0)  # from above, slightly South-East: walls facing different ways differ in shade
LIGHT = dict(
    lightColor=[1.0, 1.0, 1.0], lightDistance=10.0, lightAmbientCoeff=0.6, lightDiffuseCoeff=0.4, lightSpecularCoeff=0.0
)
EYE_PLANE_CLEARANCE = 5e-5
"""Smallest distance (m) between any scene vertex and the camera's eye plane (see the module
docstring): about 80x the 6e-7 m found safe, and small enough that moving the eye by it
shifts a point 0.1 m away at the frame's edge by 0.2 px at 800 x 600."""


class PybulletCamera(Camera):
    """:meth:`counts` are what the colour rule ``rule`` (with ``rgb_threshold``) finds in the frames."""

    def __init__(
        self,
        task: Task | str,
        width: int = 800,
        height: int = 600,
        fov_deg: float = 90.0,
        *,
        rule: str = "rgb",
        rgb_threshold: float = RGB_THRESHOLD,
    ):
        super().__init__(task, width, height, fov_deg)
        self.rule = check_choice("rule", rule, RULES)
        self.rgb_threshold = check_range("rgb_threshold", rgb_threshold, 1.0 / 3.0, 1.0, lo_open=True, hi_open=True)

        self._vertices: list[np.ndarray] = []  # (4, 2) x, y corners of every box, for the eye-plane guard
        self._client = p.connect(p.DIRECT)
        self._segment_label = self._build_scene()
        self._vertex_xy = np.concatenate(self._vertices)
        self._projection = p.computeProjectionMatrixFOV(self.vfov_deg, self.width / self.height, NEAR, FAR)

    def _box(self, half_extents, position, rgba, yaw=0.0) -> int:
        c, s = math.cos(yaw), math.sin(yaw)
        corners = np.array([[sx * half_extents[0], sy * half_extents[1]] for sx in (-1, 1) for sy in (-1, 1)])
        rot = np.array([[c, -s], [s, c]])
        self._vertices.append(corners @ rot.T + np.asarray(position[:2], dtype=float))  # top and bottom share x, y
        shape = p.createVisualShape(
            p.GEOM_BOX,
            halfExtents=list(half_extents),
            rgbaColor=list(rgba),
            specularColor=[0, 0, 0],
            physicsClientId=self._client,
        )
        return p.createMultiBody(
            baseMass=0,
            baseVisualShapeIndex=shape,
            basePosition=list(position),
            baseOrientation=p.getQuaternionFromEuler([0, 0, yaw]),
            physicsClientId=self._client,
        )

    def _build_scene(self) -> np.ndarray:
        task, t = self.task, WALL_THICKNESS
        # Convex corners: extend both walls by their thickness so the boxes close the corner
        # behind the faces; reflex corners (the corridor's) must not stick into free space.
        edges = task.walls[:, 2:] - task.walls[:, :2]  # edge i: vertex i -> i + 1
        prev_e = np.roll(edges, 1, axis=0)
        ext = np.where((prev_e[:, 0] * edges[:, 1] - prev_e[:, 1] * edges[:, 0]) > 0, t, 0.0)  # convex vertex i
        for a, b, ext_a, ext_b in zip(task.walls[:, :2], task.walls[:, 2:], ext, np.roll(ext, -1)):
            e = b - a
            length = float(np.hypot(*e))
            tangent = e / length
            outward = np.array([tangent[1], -tangent[0]])  # free space is on the left
            centre = (a + b) / 2 + tangent * (ext_b - ext_a) / 2 + outward * t / 2
            self._box(
                (length / 2 + (ext_a + ext_b) / 2, t / 2, task.room_height / 2),
                (centre[0], centre[1], task.room_height / 2),
                WALL_RGBA,
                yaw=math.atan2(e[1], e[0]),
            )
        xmin, xmax, ymin, ymax = task.bounds
        cx, cy = (xmin + xmax) / 2, (ymin + ymax) / 2
        half = ((xmax - xmin) / 2 + t, (ymax - ymin) / 2 + t, t / 2)
        self._box(half, (cx, cy, -t / 2), FLOOR_RGBA)
        self._box(half, (cx, cy, task.room_height + t / 2), CEILING_RGBA)
        bodies = [  # built last, the markers have the highest body ids
            self._box(
                (m.width / 2, MARKER_THICKNESS / 2, m.height / 2),
                (*(np.asarray(m.centre) + np.asarray(m.normal) * (MARKER_OFFSET - MARKER_THICKNESS / 2)), m.z),
                MARKER_RGBA[m.colour],
                math.atan2(m.tangent[1], m.tangent[0]),
            )
            for m in task.markers
        ]
        lut = np.zeros(bodies[-1] + 2, dtype=np.int8)  # index: body id + 1
        lut[0] = -1  # nothing drawn
        lut[np.array(bodies) + 1] = [1 if m.colour == "red" else 2 for m in task.markers]
        return lut

    def render(self, x: float, y: float, h=None, *, heading_rad=None) -> tuple[np.ndarray, np.ndarray]:
        """One pose's ``(rgb (H, W, 3), seg (H, W))``, seg labelled as in the module docstring."""
        xs, ys, th = self.poses(x, y, h, heading_rad)
        if xs.size != 1:
            raise ValueError(f"render takes one pose; got {xs.size} (use counts for many)")
        return self._render_one(float(xs[0]), float(ys[0]), float(th[0]))

    def _eye(self, x: float, y: float, theta: float) -> tuple[float, float]:
        """The eye's (x, y): the pose, or moved along the view axis clear of every vertex (module docstring)."""
        fx, fy = math.sin(theta), math.cos(theta)
        depth = (self._vertex_xy[:, 0] - x) * fx + (self._vertex_xy[:, 1] - y) * fy
        c = EYE_PLANE_CLEARANCE
        if np.min(np.abs(depth)) >= c:
            return x, y
        # Candidate moves +c, -c, +2c, -2c, ... (smallest first): a vertex rules out the
        # candidates within an open interval of width 2c around its depth, at most two of
        # them, so 2 n + 1 candidates for n vertices always contain a free one.
        k = np.arange(1, 2 * depth.size + 2)
        shifts = c * np.where(k % 2 == 1, (k + 1) // 2, -(k // 2))
        free = np.all(np.abs(depth[None, :] - shifts[:, None]) >= c, axis=1)
        s = float(shifts[np.argmax(free)])
        return x + s * fx, y + s * fy

    def _render_one(self, x: float, y: float, theta: float) -> tuple[np.ndarray, np.ndarray]:
        z = CAMERA_HEIGHT
        ex, ey = self._eye(x, y, theta)
        view = p.computeViewMatrix([ex, ey, z], [ex + math.sin(theta), ey + math.cos(theta), z], [0, 0, 1])
        _, _, rgba, _, ids = p.getCameraImage(
            self.width,
            self.height,
            view,
            self._projection,
            renderer=p.ER_TINY_RENDERER,
            shadow=0,
            lightDirection=list(LIGHT_DIRECTION),
            **LIGHT,
            physicsClientId=self._client,
        )
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(self.height, self.width, 4)[..., :3].copy()
        return rgb, self._segment_label[np.asarray(ids, dtype=np.int64).reshape(self.height, self.width) + 1]

    def counts(self, x, y, h=None, *, heading_rad=None) -> np.ndarray:
        return self.rule_and_mask_counts(x, y, h, heading_rad=heading_rad)[0]

    def rule_and_mask_counts(self, x, y, h=None, *, heading_rad=None) -> tuple[np.ndarray, np.ndarray]:
        """``(rule_counts, mask_counts)``: the colour rule's counts and the segmentation mask's (the truth)."""
        xs, ys, th = self.poses(x, y, h, heading_rad)
        rule = np.zeros((xs.size, 3, 2), dtype=np.int64)
        mask = np.zeros((xs.size, 3, 2), dtype=np.int64)
        for i in range(xs.size):  # one TinyRenderer call per pose: nothing to vectorise
            rgb, seg = self._render_one(float(xs[i]), float(ys[i]), float(th[i]))
            rule[i] = mask_third_counts(*pixel_masks(rgb, self.rule, rgb_threshold=self.rgb_threshold))
            mask[i] = mask_third_counts(seg == 1, seg == 2)
        return rule, mask

    def close(self) -> None:
        if getattr(self, "_client", None) is not None:
            # not connected (or, at interpreter shutdown, pybullet already gone): nothing to release
            with contextlib.suppress(Exception):
                p.disconnect(physicsClientId=self._client)
            self._client = None

    def __del__(self):
        self.close()
