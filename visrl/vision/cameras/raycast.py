"""The per-column ray-cast camera: exact marker pixel counts without making an image.

Every wall is vertical and the camera never pitches or rolls, so all a pixel column sees lies
along one horizontal ray. Per column the ray is cast against the marker faces and the walls
(first hit wins, so walls occlude markers) and, where a marker is hit at depth ``s``, the rows
whose sample point falls on the marker's vertical extent are counted, as a pinhole camera
rasterises it:

* column ``c`` samples the ray ``forward + u_c * right``, ``u_c = (2 (c + column_offset) / W - 1) tan(hfov / 2)``;
* row ``r`` (0 at the top) samples ``ndc_y = 1 - 2 (r + row_offset) / H``, and height ``z`` on
  the hit plane projects to ``ndc_y = (z - CAMERA_HEIGHT) / (s tan(vfov / 2))``.

The offsets default to pybullet's TinyRenderer, measured against its segmentation mask
(tests/test_camera.py): it samples at integer viewport coordinates, the left edge of each
column (``column_offset = 0``) and, after its vertical flip, the bottom edge of each row
(``row_offset = 1``); centre sampling would be off by up to one column and one row.

Two paths give identical counts (tests/test_raycast.py): :meth:`RaycastCamera.column_counts` casts
every column with numpy (the plain reference); the compiled :func:`raycast_batch` casts, with the same
float expressions, only the columns whose ray can meet a marker: in the open rooms a few dozen of 800.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from visrl.core.validation import check_range
from visrl.scene.tasks import CAMERA_HEIGHT, N_HEADINGS, Task, heading_radians
from visrl.vision.cameras.base import MARKER_OFFSET, MARKER_THICKNESS, NEAR, Camera


def _cast(acx, acy, dx, dy, e0, e1):
    """``(s, hit)`` of rays ``(dx, dy)`` against the segment ``a + t e`` (``ac``: ``a`` minus the ray's origin)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = dx * e1 - dy * e0
        s = (acx * e1 - acy * e0) / denom
        t = (acx * dy - acy * dx) / denom
    return s, (s > NEAR) & (t >= 0.0) & (t <= 1.0)


class RaycastCamera(Camera):  # column_offset, row_offset: where in a pixel the renderer samples
    def __init__(
        self,
        task: Task | str,
        width: int = 800,
        height: int = 600,
        fov_deg: float = 90.0,
        *,
        column_offset: float = 0.0,
        row_offset: float = 1.0,
    ):
        super().__init__(task, width, height, fov_deg)
        self.column_offset = check_range("column_offset", column_offset, 0.0, 1.0)
        self.row_offset = check_range("row_offset", row_offset, 0.0, 1.0)
        tan_h = math.tan(math.radians(self.fov_deg) / 2.0)
        u = (2.0 * (np.arange(self.width) + self.column_offset) / self.width - 1.0) * tan_h
        g = 1.0 / math.tan(math.radians(self.vfov_deg) / 2.0)
        params, corners = [], []
        for m in self.task.markers:
            # A thin box: front face MARKER_OFFSET in front of the wall, side faces MARKER_THICKNESS
            # deep (pybullet draws them; at grazing angles they add a column).
            front = m.endpoints(MARKER_OFFSET)
            e = front[1] - front[0]
            back = -MARKER_THICKNESS * np.asarray(m.normal, float)
            params.append([*front[0], *e, *m.tangent, np.hypot(*e), *back, m.colour == "blue", m.z, m.height])
            # Corners of a rectangle 2 cm larger than the box on every side: a ray missing the hull's
            # column interval misses the marker, and 2 cm (plus a column of padding) dwarfs any
            # rounding of the hit test.
            t = np.asarray(m.tangent, float) * 0.02
            (a0, b0), (a1, b1) = m.endpoints(-0.02), m.endpoints(0.02)
            corners += [a0 - t, b0 + t, b1 + t, a1 - t]  # cyclic order round the rectangle
        params = np.array(params, dtype=np.float64).reshape(-1, 12)
        corners = np.array(corners, dtype=np.float64).reshape(-1, 2)
        # Only walls whose line has free space on both sides can come between a pose and a marker:
        # a wall with the whole outline on its free side (every wall of the convex rooms) is crossed
        # only beyond the marker (poses are strictly inside, markers 1-2 mm in front of their wall).
        w = self.task.walls
        e, d = w[:, None, 2:] - w[:, None, :2], self.task.outline[None] - w[:, None, :2]  # edge, edge start -> vertex
        occ = w[np.any(e[..., 0] * d[..., 1] - e[..., 1] * d[..., 0] < -1e-9, axis=1)]
        theta = heading_radians(np.arange(N_HEADINGS))
        scalars = [self.width / (2.0 * tan_h), self.width / 2.0 - self.column_offset, self.width, self.height]
        self.tables = (
            np.ascontiguousarray(corners[:, 0]),
            np.ascontiguousarray(corners[:, 1]),
            np.ascontiguousarray(params[:, :9]),
            params[:, 9].astype(np.int64),  # colour: 0 red, 1 blue
            params[:, 10] - params[:, 11] / 2.0,  # z of the marker's lower and upper edge
            params[:, 10] + params[:, 11] / 2.0,
            np.ascontiguousarray(occ[:, :2]),
            np.ascontiguousarray(occ[:, 2:] - occ[:, :2]),
            u,
            np.searchsorted(self.edges, np.arange(self.width), side="right").astype(np.int64) - 1,
            np.array([*scalars, g, CAMERA_HEIGHT, self.row_offset], dtype=np.float64),
            np.sin(theta),
            np.cos(theta),
        )
        # what raycast_batch reads; the compiled room loop reads the headings' sin / cos (11, 12) too

    def counts_trusted(self, x, y, h) -> np.ndarray:  # unvalidated: the pose check cost more than the cast
        return self._interval_counts(x, y, self.tables[11][h], self.tables[12][h])

    def counts(self, x, y, h=None, *, heading_rad=None) -> np.ndarray:
        """Per-third (red, blue) marker pixel counts ``(n, 3, 2)``; ``h`` heading indices or ``heading_rad``."""
        x, y, theta = self.poses(x, y, h, heading_rad)
        return self._interval_counts(x, y, np.sin(theta), np.cos(theta))

    def _interval_counts(self, x, y, sin, cos) -> np.ndarray:
        x, y, sin, cos = (np.require(a, np.float64, "CW") for a in (x, y, sin, cos))  # "W": one compiled signature
        out = np.zeros((x.shape[0], 3, 2), dtype=np.int64)
        raycast_batch(x, y, sin, cos, self.tables, out)
        return out

    def column_counts(self, x, y, h=None, *, heading_rad=None) -> np.ndarray:
        """Marker pixels per column ``(n, W, 2)``, every column cast: the plain reference of :meth:`counts`."""
        x, y, theta = self.poses(x, y, h, heading_rad)
        sin, cos = np.sin(theta)[:, None], np.cos(theta)[:, None]
        u = self.tables[8][None, :]
        dx, dy = sin + u * cos, cos - u * sin  # ray per (pose, column): forward + u * right
        x, y = x[:, None], y[:, None]
        _, n_rows, g, cam_h, row_off = self.tables[10][2:]
        half = n_rows / 2.0
        walls = self.task.walls
        out = np.zeros((x.shape[0], self.width, 2), dtype=np.int64)
        for (a0, a1, e0, e1, t0, t1, mwidth, b0, b1), colour, zlo, zhi in zip(*self.tables[2:6]):
            s, hit = _cast(a0 - x, a1 - y, dx, dy, e0, e1)
            # side face towards the camera (at most one; none if the camera is between their planes)
            along = (x - a0) * t0 + (y - a1) * t1
            end = np.where(along > mwidth, 1.0, 0.0)
            s_side, hit_side = _cast((a0 + end * e0) - x, (a1 + end * e1) - y, dx, dy, b0, b1)
            hit_side &= ((along > mwidth) | (along < 0.0)) & ~hit
            s = np.where(hit, s, s_side)
            hit |= hit_side
            for wx1, wy1, wx2, wy2 in walls:  # first hit wins: a wall before the marker hides it
                sw, hit_wall = _cast(wx1 - x, wy1 - y, dx, dy, wx2 - wx1, wy2 - wy1)
                hit &= ~(hit_wall & (sw < s))
            with np.errstate(divide="ignore", invalid="ignore"):
                ndc_lo = (zlo - cam_h) * g / s
                ndc_hi = (zhi - cam_h) * g / s
                r_first = np.maximum(np.ceil((1.0 - ndc_hi) * half - row_off), 0.0)
                r_last = np.minimum(np.floor((1.0 - ndc_lo) * half - row_off), n_rows - 1.0)
                rows = np.where(hit, np.maximum(r_last - r_first + 1.0, 0.0), 0.0)
            out[:, :, colour] += rows.astype(np.int64)
        return out


# compiled once and called once per batch of poses: inlined into the loops (as it was) it cost a
# third of their compile time, and a call per pose passed its 13 table arrays each time
@njit(cache=True, error_model="numpy")  # parallel rays divide by zero, by design
def raycast_batch(x, y, sn, cs, tables, out):
    """The counts (3, 2) of the poses ``x[i], y[i]`` (heading sine ``sn[i]``, cosine ``cs[i]``) into
    ``out[i]``, casting only the columns whose ray can meet a marker.

    Per marker, columns ``lo..hi`` are bounded by the projection of the hull's corners in front of
    the camera; if the hull straddles the camera plane, the interval opens to the image edge on
    the side(s) of the optical axis its corners lie on (a superset). Every cast column repeats the
    reference's arithmetic (same operands, same order), so its counts are bit-identical, and the
    skipped columns are exactly those whose rays miss the marker.
    """
    corner_x, corner_y, m_params, m_colour, m_zlo, m_zhi, occ_a, occ_e, u_of_col, third_of_col, p = tables[:11]
    col_scale, col_shift, width, height, g, cam_h, row_off = p[0], p[1], p[2], p[3], p[4], p[5], p[6]
    half = height / 2.0
    for i in range(x.shape[0]):
        x_i, y_i, sn_i, cs_i = x[i], y[i], sn[i], cs[i]
        for third in range(3):  # explicit loops: numba's slice assignment costs more
            out[i, third, 0] = 0
            out[i, third, 1] = 0
        for mk in range(m_params.shape[0]):
            # -- the marker's column interval
            u_lo = np.inf
            u_hi = -np.inf
            n_front = 0
            right_lo = False
            right_hi = False
            for c in range(4 * mk, 4 * mk + 4):
                rx = corner_x[c] - x_i
                ry = corner_y[c] - y_i
                fwd = rx * sn_i + ry * cs_i
                right = rx * cs_i - ry * sn_i
                # 1e-9: a corner on the optical axis opens both sides rather than trusting a sign
                if right < 1e-9:
                    right_lo = True
                if right > -1e-9:
                    right_hi = True
                if fwd > 0.0:
                    n_front += 1
                    u = right / fwd
                    u_lo = min(u_lo, u)
                    u_hi = max(u_hi, u)
            straddles = n_front > 0 and n_front < 4
            lo = 0.0 if (straddles and right_lo) else np.floor(u_lo * col_scale + col_shift) - 1.0
            hi = (width - 1.0) if (straddles and right_hi) else np.ceil(u_hi * col_scale + col_shift) + 1.0
            if n_front == 0:
                hi = -1.0  # wholly behind
            # clipped before the cast: corners just in front of the camera plane give huge bounds
            lo_i = int(min(max(lo, 0.0), width))
            hi_i = int(max(min(hi, width - 1.0), -1.0))
            if hi_i < lo_i:
                continue
            # -- per marker, as the reference computes it per pose (element by element: numba's
            # unpacking of an array row is a measured 20 % slower here)
            a0, a1, e0, e1, t0 = m_params[mk, 0], m_params[mk, 1], m_params[mk, 2], m_params[mk, 3], m_params[mk, 4]
            t1, mwidth, b0, b1 = m_params[mk, 5], m_params[mk, 6], m_params[mk, 7], m_params[mk, 8]
            acx = a0 - x_i
            acy = a1 - y_i
            along = (x_i - a0) * t0 + (y_i - a1) * t1
            far_end = along > mwidth
            end = 1.0 if far_end else 0.0
            sacx = (a0 + end * e0) - x_i
            sacy = (a1 + end * e1) - y_i
            num = acx * e1 - acy * e0
            snum = sacx * b1 - sacy * b0
            sees_side = far_end or along < 0.0
            zlo, zhi, colour = m_zlo[mk], m_zhi[mk], m_colour[mk]
            for col in range(lo_i, hi_i + 1):
                u = u_of_col[col]
                dx = sn_i + u * cs_i
                dy = cs_i - u * sn_i
                denom = dx * e1 - dy * e0
                s = num / denom
                t = (acx * dy - acy * dx) / denom
                s_hit = s
                if not (s > NEAR and t >= 0.0 and t <= 1.0):
                    if not sees_side:
                        continue
                    sdenom = dx * b1 - dy * b0
                    s_hit = snum / sdenom
                    t_side = (sacx * dy - sacy * dx) / sdenom
                    if not (s_hit > NEAR and t_side >= 0.0 and t_side <= 1.0):
                        continue
                blocked = False  # first hit wins: a wall between the camera and the marker hides it
                for w in range(occ_a.shape[0]):
                    wcx = occ_a[w, 0] - x_i
                    wcy = occ_a[w, 1] - y_i
                    wden = dx * occ_e[w, 1] - dy * occ_e[w, 0]
                    sw = (wcx * occ_e[w, 1] - wcy * occ_e[w, 0]) / wden
                    tw = (wcx * dy - wcy * dx) / wden
                    if sw > NEAR and sw < s_hit and tw >= 0.0 and tw <= 1.0:
                        blocked = True
                        break
                if blocked:
                    continue
                # rows whose sample point lies on [zlo, zhi] of the vertical plane at depth s_hit
                ndc_lo = (zlo - cam_h) * g / s_hit
                ndc_hi = (zhi - cam_h) * g / s_hit
                r_first = max(np.ceil((1.0 - ndc_hi) * half - row_off), 0.0)
                r_last = min(np.floor((1.0 - ndc_lo) * half - row_off), height - 1.0)
                rows = r_last - r_first + 1.0
                if rows > 0.0:
                    out[i, third_of_col[col], colour] += int(rows)
