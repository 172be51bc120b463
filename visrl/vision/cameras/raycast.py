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

Two paths give identical counts (tests/test_raycast.py checks it on many random poses):
:meth:`RaycastCamera.column_counts` casts every column of every pose (the straightforward
reference); :meth:`RaycastCamera.counts` first bounds, per pose and marker, the columns whose
ray can meet the marker and casts only those, with exactly the same float expressions per
ray, so every cast column gets the same bits. In the open rooms a pose sees at most one
marker across a few dozen of its 800 columns, so this removes almost all of the work.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from visrl.core.validation import check_range
from visrl.scene.tasks import N_HEADINGS, Task
from visrl.vision.cameras.base import NEAR, Camera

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
    task, width, height, fov_deg (horizontal), camera_height : as :func:`visrl.vision.cameras.make_camera`.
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
                    colour=0 if m.colour == "red" else 1,
                    a=front[0],
                    e=front[1] - front[0],
                    tangent=np.asarray(m.tangent, float),
                    back=-MARKER_THICKNESS * np.asarray(m.normal, float),
                    z_lo=m.z - m.height / 2.0,
                    z_hi=m.z + m.height / 2.0,
                )
            )
        self._init_interval_path(tan_h)

    # ------------------------------------------------------------------ core

    def _init_interval_path(self, tan_h: float, margin: float = 0.02) -> None:
        """Tables of the column-interval path (:meth:`_interval_counts`)."""
        ms = self._markers
        # per marker: a (2), e (2), tangent (2), face width, back (2), as in the reference loop
        self._m_params = np.array([[*m["a"], *m["e"], *m["tangent"], np.hypot(*m["e"]), *m["back"]] for m in ms])
        self._m_colour = np.array([m["colour"] for m in ms], dtype=np.int64)
        self._m_zlo = np.array([m["z_lo"] for m in ms])
        self._m_zhi = np.array([m["z_hi"] for m in ms])
        # Corners of a rectangle ``margin`` larger than each marker box on every side: its
        # convex hull holds the box, so a ray that misses the hull's column interval misses
        # the marker, and 2 cm (plus a column of padding) dwarfs any rounding of the hit test.
        corners = []
        for m in self.task.markers:
            t = np.asarray(m.tangent, float) * margin
            (a0, b0), (a1, b1) = m.endpoints(-margin), m.endpoints(margin)
            corners += [a0 - t, b0 + t, b1 + t, a1 - t]  # cyclic order round the rectangle
        self._corner_x, self._corner_y = np.asarray(corners, float).T  # marker-major, 4 each
        self._col_scale = self.width / (2.0 * tan_h)
        self._col_shift = self.width / 2.0 - self.column_offset
        # Integer headings: the same sin / cos values the reference path computes per pose.
        theta = np.arange(N_HEADINGS) * (2.0 * np.pi / N_HEADINGS)
        self._h_sin, self._h_cos = np.sin(theta), np.cos(theta)
        self._third_of_column = np.searchsorted(self.edges, np.arange(self.width), side="right") - 1
        # Only walls whose line has free space on both sides can come between a pose and a
        # marker: a wall whose whole outline lies on the free side of its line (every wall of
        # the convex rooms, the corridor's outer walls) would have to be crossed to leave the
        # room, which a ray does only beyond the marker (poses are strictly inside, markers
        # 1-2 mm in front of their wall), so testing it could never change a result.
        w = self.task.walls
        o = self.task.outline
        side = (w[:, None, 2] - w[:, None, 0]) * (o[None, :, 1] - w[:, None, 1]) - (w[:, None, 3] - w[:, None, 1]) * (
            o[None, :, 0] - w[:, None, 0]
        )
        occluders = np.flatnonzero(np.any(side < -1e-9, axis=1))
        self._occ_a = self._wall_a[occluders]
        self._occ_e = self._wall_e[occluders]
        self.tables = (
            np.ascontiguousarray(self._corner_x),
            np.ascontiguousarray(self._corner_y),
            np.ascontiguousarray(self._m_params),
            self._m_colour,
            np.ascontiguousarray(self._m_zlo),
            np.ascontiguousarray(self._m_zhi),
            np.ascontiguousarray(self._occ_a).reshape(-1, 2),
            np.ascontiguousarray(self._occ_e).reshape(-1, 2),
            np.ascontiguousarray(self._u),
            self._third_of_column.astype(np.int64),
            np.array(
                [
                    self._col_scale,
                    self._col_shift,
                    self.width,
                    self.height,
                    self._g,
                    self.camera_height,
                    self.row_offset,
                ],
                dtype=np.float64,
            ),
            np.ascontiguousarray(self._h_sin),
            np.ascontiguousarray(self._h_cos),
        )
        """what :func:`raycast_one` reads, plus the sin / cos of the 16 headings (the compiled room loop passes them on)"""

    def counts_trusted(self, x, y, h) -> np.ndarray:
        """:meth:`counts` for trusted poses: float arrays ``x``, ``y`` strictly inside the
        room and int heading indices ``h`` (what the kinematics produce). No validation: the
        engine calls this every step, where the pose check alone cost more than the cast."""
        return self._interval_counts(x, y, self._h_sin[h], self._h_cos[h])

    def _column_intervals(self, x, y, sin, cos):
        """Per pose and marker, columns ``lo..hi`` (inclusive) that can see the marker; lo > hi: none.

        A ray only meets points in front of the camera (depth > 0), where the column
        coordinate ``c = (right / fwd) W / (2 tan_h) + W / 2 - column_offset`` is a
        projective map, so the part of the hull in front projects onto the interval spanned
        by its corners in front and, if the hull straddles the camera plane, by -inf and/or
        +inf: the side(s) of the optical axis its corners lie on (a superset, for speed).
        Hulls wholly behind see nothing. Only these bounds are approximate, never a count.
        """
        rx = self._corner_x - x[:, None]  # (n, 4 * markers)
        ry = self._corner_y - y[:, None]
        s, c = sin[:, None], cos[:, None]
        fwd = rx * s + ry * c
        right = rx * c - ry * s
        front = fwd > 0.0
        with np.errstate(divide="ignore", invalid="ignore"):
            u = right / fwd
        shape = (x.shape[0], len(self._markers), 4)
        u_lo = np.minimum.reduce(np.where(front, u, np.inf).reshape(shape), axis=2)
        u_hi = np.maximum.reduce(np.where(front, u, -np.inf).reshape(shape), axis=2)
        front = front.reshape(shape)
        any_front = np.logical_or.reduce(front, axis=2)
        straddles = any_front & ~np.logical_and.reduce(front, axis=2)
        right = right.reshape(shape)
        # 1e-9: a corner on the optical axis opens both sides rather than trusting a sign
        open_lo = straddles & np.logical_or.reduce(right < 1e-9, axis=2)
        open_hi = straddles & np.logical_or.reduce(right > -1e-9, axis=2)
        lo = np.where(open_lo, 0.0, np.floor(u_lo * self._col_scale + self._col_shift) - 1.0)
        hi = np.where(open_hi, self.width - 1.0, np.ceil(u_hi * self._col_scale + self._col_shift) + 1.0)
        hi = np.where(any_front, hi, -1.0)  # wholly behind (lo is then +inf)
        # clipped before the cast: corners just in front of the camera plane give huge bounds
        lo = np.minimum(np.maximum(lo, 0.0), self.width).astype(np.int64)
        return lo, np.maximum(np.minimum(hi, self.width - 1.0), -1.0).astype(np.int64)

    def _interval_counts(self, x, y, sin, cos) -> np.ndarray:
        """Per-third counts ``(n, 3, 2)`` casting only the columns of :meth:`_column_intervals`
        (:func:`raycast_one` per pose)."""
        x = np.ascontiguousarray(x, dtype=np.float64)
        out = np.zeros((x.shape[0], 3, 2), dtype=np.int64)
        _raycast_batch(
            x,
            np.ascontiguousarray(y, dtype=np.float64),
            np.ascontiguousarray(sin, dtype=np.float64),
            np.ascontiguousarray(cos, dtype=np.float64),
            self.tables,
            out,
        )
        return out

    def column_counts(self, x, y, h=None, *, heading_rad=None) -> np.ndarray:
        """Marker pixels per column: int array ``(n, W, 2)`` (red, blue).

        Casts every column against every marker and tests every wall: the straightforward
        path, kept as the reference the faster :meth:`counts` is tested against.
        """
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
        x, y, theta = self.poses(x, y, h, heading_rad)
        return self._interval_counts(x, y, np.sin(theta), np.cos(theta))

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
            visible = ~self._occluded(x[pi], y[pi], dx[pi, ci], dy[pi, ci], s_hit, self._wall_a, self._wall_e)
            pi, ci, s_hit = pi[visible], ci[visible], s_hit[visible]
            out[pi, ci, m["colour"]] += self._rows_covered(s_hit, m["z_lo"], m["z_hi"])

    @staticmethod
    def _occluded(x, y, dx, dy, s_marker, a, e) -> np.ndarray:
        """True where one of the walls ``a + t e`` is hit before the marker along the ray (first hit wins)."""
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


@njit(cache=True, error_model="numpy")
def raycast_one(x, y, sn, cs, tables, out):
    """Per-third (red, blue) counts of one pose into ``out`` (3, 2), casting only the columns
    whose ray can meet a marker (the column-interval path). The one fast implementation:
    :meth:`RaycastCamera.counts` and the compiled room loop call it.

    Per pose and marker, the columns ``lo..hi`` that can see the marker are bounded from
    the corners of a rectangle 2 cm larger than the marker box (a superset, see
    :meth:`RaycastCamera._column_intervals`); every cast column repeats the reference
    path's arithmetic (same operands, same order), so its counts are bit-identical, and
    the skipped columns are exactly those whose rays miss the marker.
    """
    corner_x, corner_y, m_params, m_colour, m_zlo, m_zhi = (
        tables[0],
        tables[1],
        tables[2],
        tables[3],
        tables[4],
        tables[5],
    )
    occ_a, occ_e, u_of_col, third_of_col, p = tables[6], tables[7], tables[8], tables[9], tables[10]
    col_scale, col_shift, width, height, g, cam_h, row_off = p[0], p[1], p[2], p[3], p[4], p[5], p[6]
    half = height / 2.0
    for mk in range(m_params.shape[0]):
        # -- the marker's column interval
        u_lo = np.inf
        u_hi = -np.inf
        n_front = 0
        right_lo = False
        right_hi = False
        for c in range(4 * mk, 4 * mk + 4):
            rx = corner_x[c] - x
            ry = corner_y[c] - y
            fwd = rx * sn + ry * cs
            right = rx * cs - ry * sn
            if right < 1e-9:
                right_lo = True
            if right > -1e-9:
                right_hi = True
            if fwd > 0.0:
                n_front += 1
                u = right / fwd
                if u < u_lo:
                    u_lo = u
                if u > u_hi:
                    u_hi = u
        straddles = n_front > 0 and n_front < 4
        lo = 0.0 if (straddles and right_lo) else np.floor(u_lo * col_scale + col_shift) - 1.0
        hi = (width - 1.0) if (straddles and right_hi) else np.ceil(u_hi * col_scale + col_shift) + 1.0
        if n_front == 0:
            hi = -1.0
        lo_i = int(min(max(lo, 0.0), width))
        hi_i = int(max(min(hi, width - 1.0), -1.0))
        if hi_i < lo_i:
            continue
        # -- per marker, as the reference computes it per pose
        a0, a1, e0, e1, t0, t1, mwidth, b0, b1 = (
            m_params[mk, 0],
            m_params[mk, 1],
            m_params[mk, 2],
            m_params[mk, 3],
            m_params[mk, 4],
            m_params[mk, 5],
            m_params[mk, 6],
            m_params[mk, 7],
            m_params[mk, 8],
        )
        acx = a0 - x
        acy = a1 - y
        along = (x - a0) * t0 + (y - a1) * t1
        far_end = along > mwidth
        end = 1.0 if far_end else 0.0
        sacx = (a0 + end * e0) - x
        sacy = (a1 + end * e1) - y
        num = acx * e1 - acy * e0
        snum = sacx * b1 - sacy * b0
        sees_side = far_end or along < 0.0
        zlo = m_zlo[mk]
        zhi = m_zhi[mk]
        colour = m_colour[mk]
        for col in range(lo_i, hi_i + 1):
            u = u_of_col[col]
            dx = sn + u * cs
            dy = cs - u * sn
            denom = dx * e1 - dy * e0
            s = num / denom
            t = (acx * dy - acy * dx) / denom
            hit = s > NEAR and t >= 0.0 and t <= 1.0
            s_hit = s
            if not hit:
                if not sees_side:
                    continue
                sdenom = dx * b1 - dy * b0
                s_side = snum / sdenom
                t_side = (sacx * dy - sacy * dx) / sdenom
                if not (s_side > NEAR and t_side >= 0.0 and t_side <= 1.0):
                    continue
                s_hit = s_side
            # first hit wins: a wall between the camera and the marker hides it
            blocked = False
            for w in range(occ_a.shape[0]):
                wcx = occ_a[w, 0] - x
                wcy = occ_a[w, 1] - y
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
                out[third_of_col[col], colour] += int(rows)


@njit(cache=True)
def _raycast_batch(x, y, sn, cs, tables, out):
    for i in range(x.shape[0]):
        raycast_one(x[i], y[i], sn[i], cs[i], tables, out[i])
