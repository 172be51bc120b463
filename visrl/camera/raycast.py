"""The per-column ray-cast camera: exact marker pixel counts without making an image.

Every wall is vertical and the camera never pitches or rolls, so everything a pixel column
sees lies along one horizontal ray. For each column the camera casts that 2-D ray against
the marker faces and the wall segments (first hit wins, so walls occlude markers) and,
where a marker is hit at depth ``s``, counts the rows of the column whose sample point falls
on the marker's vertical extent, exactly as the pinhole camera rasterises it:

* column ``c`` samples the ray ``forward + u_c * right`` with
  ``u_c = (2 (c + column_offset) / W - 1) * tan(hfov / 2)``; depth along the optical axis is
  then the ray parameter ``s``;
* row ``r`` (0 at the top) samples ``ndc_y = 1 - 2 (r + row_offset) / H`` and the point at
  height ``z`` on the hit plane projects to ``ndc_y = (z - camera_height) / (s tan(vfov / 2))``.

The offsets default to pybullet's TinyRenderer conventions, measured against its
segmentation mask (see tests/test_camera.py): it samples triangles at integer viewport
coordinates, i.e. the left edge of each column (``column_offset = 0``) and, after its
vertical flip, the bottom edge of each row (``row_offset = 1``), not at pixel centres
(``0.5``). With centre sampling the counts would be off by up to one column and one row
of the marker.

Everything is batched over poses and columns with numpy; no Python loop over either.
"""

from __future__ import annotations

import math

import numpy as np

from ..room import Task
from ..validation import check_range
from .base import NEAR, Camera

MARKER_OFFSET = 0.002
"""Marker faces sit this far in front of their wall (metres), in both cameras, so the depth test never ties."""
MARKER_THICKNESS = 0.001
"""Markers are boxes this thick (metres); at grazing angles their side faces are visible, and counted."""

_MAX_RAYS_PER_CHUNK = 1 << 21


def _ray_segment(x, y, dx, dy, a, e):
    """Ray (x, y) + s (dx, dy) [per pose, per column] against segments a + t e [per pose]:
    ``(s, hit)`` with hit where 0 <= t <= 1 and s beyond the near plane."""
    acx, acy = a[:, 0] - x, a[:, 1] - y
    denom = dx * e[:, 1:2] - dy * e[:, 0:1]
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (acx * e[:, 1] - acy * e[:, 0])[:, None] / denom
        t = (acx[:, None] * dy - acy[:, None] * dx) / denom
    return s, (s > NEAR) & (t >= 0.0) & (t <= 1.0)


class RaycastCamera(Camera):
    """Per-column ray caster giving per-third red and blue marker pixel counts for many poses.

    Parameters
    ----------
    task, width, height, fov_deg (horizontal), camera_height : as :func:`visrl.camera.make_camera`.
    marker_offset : distance of the marker faces in front of their wall, metres.
    column_offset, row_offset : where in each pixel the renderer samples, in pixels from the
        left / top edge (defaults: pybullet TinyRenderer's 0 and 1; a centre-sampling
        renderer would be 0.5 and 0.5).
    """

    kind = "raycast"

    def __init__(
        self,
        task: Task | str,
        width: int = 800,
        height: int = 600,
        fov_deg: float = 90.0,
        camera_height: float = 1.0,
        *,
        marker_offset: float = MARKER_OFFSET,
        column_offset: float = 0.0,
        row_offset: float = 1.0,
    ):
        super().__init__(task, width, height, fov_deg, camera_height)
        self.marker_offset = check_range("marker_offset", marker_offset, 0.0, 0.05)
        self.column_offset = check_range("column_offset", column_offset, 0.0, 1.0)
        self.row_offset = check_range("row_offset", row_offset, 0.0, 1.0)
        tan_h = math.tan(math.radians(self.fov_deg) / 2.0)
        self._u = (2.0 * (np.arange(self.width) + self.column_offset) / self.width - 1.0) * tan_h
        self._g = 1.0 / math.tan(math.radians(self.vfov_deg) / 2.0)
        walls = self.task.walls
        self._wall_a = walls[:, :2].copy()
        self._wall_e = walls[:, 2:] - walls[:, :2]
        self._markers = []
        for m in self.task.markers:
            # The marker is a thin box: front face ``marker_offset`` in front of the wall and
            # two side faces ``MARKER_THICKNESS`` deep (pybullet draws them; at grazing
            # angles they add a column).
            front = m.endpoints(self.marker_offset)
            self._markers.append(
                dict(
                    colour=0 if m.colour == "red" else 1, a=front[0], e=front[1] - front[0],
                    tangent=np.asarray(m.tangent, float), back=-MARKER_THICKNESS * np.asarray(m.normal, float),
                    z_lo=m.z - m.height / 2.0, z_hi=m.z + m.height / 2.0,
                )
            )

    # ------------------------------------------------------------------ core

    def column_counts(self, x, y, h=None, *, heading_rad=None) -> np.ndarray:
        """Marker pixels per column: int array ``(n, W, 2)`` (red, blue)."""
        x, y, theta = self.poses(x, y, h, heading_rad)
        n = x.size
        out = np.zeros((n, self.width, 2), dtype=np.int64)
        chunk = max(1, _MAX_RAYS_PER_CHUNK // self.width)
        for start in range(0, n, chunk):  # bounded memory for huge batches; typically one pass
            sl = slice(start, start + chunk)
            self._column_counts_into(x[sl], y[sl], theta[sl], out[sl])
        return out

    def counts(self, x, y, h=None, *, heading_rad=None) -> np.ndarray:
        """Per-third (left, centre, right) (red, blue) marker pixel counts, int array ``(n, 3, 2)``.

        Poses: ``x``, ``y`` in metres and either ``h`` (heading indices 0..15) or
        ``heading_rad=`` (compass radians, 0 = North, clockwise); all broadcast to ``n``.
        """
        cols = self.column_counts(x, y, h, heading_rad=heading_rad)
        return np.add.reduceat(cols, self.edges[:3], axis=1)

    def _column_counts_into(self, x, y, theta, out) -> None:
        sin, cos = np.sin(theta), np.cos(theta)
        # Ray direction per (pose, column): forward (sin, cos) + u * right (cos, -sin).
        dx = sin[:, None] + self._u[None, :] * cos[:, None]
        dy = cos[:, None] - self._u[None, :] * sin[:, None]
        for m in self._markers:
            s_front, hit = _ray_segment(x, y, dx, dy, m["a"][None, :], m["e"][None, :])
            # Side face towards the camera (at most one of the two; none if the camera is
            # between their planes): its outer edge is the front face's end on that side.
            along = (x - m["a"][0]) * m["tangent"][0] + (y - m["a"][1]) * m["tangent"][1]
            width = np.hypot(*m["e"])
            end = np.where(along > width, 1.0, 0.0)
            sees_side = (along > width) | (along < 0.0)
            side_a = m["a"][None, :] + end[:, None] * m["e"][None, :]
            s_side, hit_side = _ray_segment(x, y, dx, dy, side_a, np.broadcast_to(m["back"], side_a.shape))
            hit_side &= sees_side[:, None] & ~hit
            s = np.where(hit, s_front, s_side)
            hit |= hit_side
            pi, ci = np.nonzero(hit)
            if pi.size == 0:
                continue
            s_hit = s[pi, ci]
            visible = ~self._occluded(x[pi], y[pi], dx[pi, ci], dy[pi, ci], s_hit)
            pi, ci, s_hit = pi[visible], ci[visible], s_hit[visible]
            out[pi, ci, m["colour"]] += self._rows_covered(s_hit, m["z_lo"], m["z_hi"])

    def _occluded(self, x, y, dx, dy, s_marker) -> np.ndarray:
        """True where a wall is hit before the marker along the ray (first hit wins)."""
        a, e = self._wall_a, self._wall_e
        acx = a[None, :, 0] - x[:, None]
        acy = a[None, :, 1] - y[:, None]
        denom = dx[:, None] * e[None, :, 1] - dy[:, None] * e[None, :, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (acx * e[None, :, 1] - acy * e[None, :, 0]) / denom
            t = (acx * dy[:, None] - acy * dx[:, None]) / denom
        blocks = (s > NEAR) & (s < s_marker[:, None]) & (t >= 0.0) & (t <= 1.0)
        return blocks.any(axis=1)

    def _rows_covered(self, s, z_lo, z_hi) -> np.ndarray:
        """Rows whose sample point lies on [z_lo, z_hi] of a vertical plane at depth ``s``."""
        half = self.height / 2.0
        ndc_lo = (z_lo - self.camera_height) * self._g / s
        ndc_hi = (z_hi - self.camera_height) * self._g / s
        # ndc_y(r) = 1 - 2 (r + row_offset) / H, decreasing in r.
        r_first = np.maximum(np.ceil((1.0 - ndc_hi) * half - self.row_offset), 0)
        r_last = np.minimum(np.floor((1.0 - ndc_lo) * half - self.row_offset), self.height - 1)
        return np.maximum(r_last - r_first + 1, 0).astype(np.int64)
