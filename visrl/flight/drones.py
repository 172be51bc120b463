"""The emulated drones: the room model flown by drones that move, see and react like real ones.

:class:`EmulatedDrones` extends :class:`visrl.room.model.RoomModel` and overrides only how a
drone moves and when it looks (see :mod:`visrl.flight.params` for every part and its
defaults); the step rules, the encoder and the masks stay the room model's, so with
:meth:`visrl.flight.params.EmulatorParams.ideal` the drones reproduce the simulated room.
"""

from __future__ import annotations

import math

import numpy as np

from visrl.core.seeding import UniformStreams, make_rng
from visrl.core.validation import check_choice, check_int
from visrl.flight.params import EmulatorParams
from visrl.room import tasks as room
from visrl.room.model import RoomModel, make_room_camera
from visrl.room.rules import ACTION_SETS, FORWARD, LEFT, OPTION, REWARDS, RIGHT
from visrl.vision.cameras.factory import KINDS
from visrl.vision.noisy_camera import NoisyCamera

TURN_RAD = 2.0 * math.pi / room.N_HEADINGS
N_UNIFORMS = 6
"""Uniform draws per drone per step from its emulator stream, whatever parts are on, so
switching one part off never changes another part's random numbers (ablations compare
like with like)."""


def _normal_pair(u1: np.ndarray, u2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Box-Muller: two independent standard normals from two uniforms in [0, 1)."""
    r = np.sqrt(-2.0 * np.log1p(-u1))  # 1 - u1 is in (0, 1]
    return r * np.cos(2.0 * np.pi * u2), r * np.sin(2.0 * np.pi * u2)


class EmulatedDrones(RoomModel):
    """The room task flown by ``n`` emulated drones at once (one per run).

    A :class:`visrl.room.model.RoomModel` whose drones move and look like real ones: it
    overrides :meth:`advance` (kinematics with errors, action timing, which frame the state
    is read from) and :meth:`begin` (the fly-back to the start pose); the step rules,
    encoder and masks are the room model's.

    State per drone: nominal heading index ``h`` (what the agent believes it commanded),
    heading error ``e`` (actual compass heading ``h * 22.5 deg + e``), position, the flight
    clock, the frame clock's phase and the current/previous action segments (for the pose at
    a frame's capture time). :meth:`start` and :meth:`step` take the drones to act on as
    ``runs=`` (their poses must be the drones' own, ``x[runs]`` ...) and add the keys psi
    (actual heading), time (when the state was read), duration (action + wait), frame_age
    (read time minus capture time) and stale (the frame was captured before the action's
    motion ended, so it shows another pose than the one the drone ended in).

    Parameters
    ----------
    task, actions, reward:
        As :class:`visrl.room.env.RoomEnv`.
    params:
        :class:`visrl.flight.params.EmulatorParams`.
    noise_seeds:
        One ``SeedSequence`` per drone for the emulator's draws (and camera noise).
    camera, width, height, fov_deg:
        The clean camera used when ``params.camera`` is off.
    thresholds:
        The encoder's :class:`visrl.vision.encoder.Thresholds` at 800 x 600, scaled with the
        camera's W x H (None: the simulation's; see :class:`visrl.room.model.RoomModel`).
    """

    def __init__(
        self,
        task,
        noise_seeds,
        params: EmulatorParams | None = None,
        *,
        actions="extended",
        reward="vision",
        camera="raycast",
        width=800,
        height=600,
        fov_deg=90.0,
        thresholds=None,
    ):
        task = room.get_task(task)
        self.params = EmulatorParams() if params is None else params
        if not isinstance(self.params, EmulatorParams):
            raise ValueError(f"params must be a visrl.flight.params.EmulatorParams; got {params!r}")
        check_choice("actions", actions, ACTION_SETS)
        check_choice("reward", reward, REWARDS)
        check_choice("camera", camera, KINDS)
        n = len(noise_seeds)
        check_int("number of drones", n, min_value=1)
        self.n = n
        streams = [np.random.SeedSequence(ss.entropy, spawn_key=tuple(ss.spawn_key) + (0,)) for ss in noise_seeds]
        cam_streams = [np.random.SeedSequence(ss.entropy, spawn_key=tuple(ss.spawn_key) + (1,)) for ss in noise_seeds]
        self.uniforms = UniformStreams(streams, chunk=1024)
        cm = self.params.camera
        if cm.enabled:
            cam = NoisyCamera(
                task,
                cm.camera_noise(),
                cm.rule,
                [make_rng(ss) for ss in cam_streams],
                width=cm.width,
                height=cm.height,
                fov_deg=fov_deg,
                cache_mb=0,
            )
        else:
            cam = make_room_camera(task, camera, width, height, fov_deg)
        super().__init__(task, cam, extended=actions == "extended", reward=reward, thresholds=thresholds)
        xmin, xmax, ymin, ymax = self.task.bounds
        g = self.params.geofence_m
        self._fence = [
            (max(a, xmin + g), min(b, xmax - g), max(c, ymin + g), min(d, ymax - g))
            for a, b, c, d in self.task.flight_area
        ]
        # per-drone state
        self.h = np.zeros(n, dtype=np.int64)
        self.e = np.zeros(n)
        self.x = np.zeros(n)
        self.y = np.zeros(n)
        self.clock = np.zeros(n)
        self.phase = self.uniforms.draw() / self.params.perception.frame_hz  # frame clock offset
        # segments: start time, motion duration, start pose, pose change (current and previous)
        self.seg = np.zeros((n, 7))  # t0, m, x0, y0, psi0, dx, dy  (dpsi in seg_dpsi)
        self.seg_dpsi = np.zeros(n)
        self.prev = np.zeros((n, 7))
        self.prev_dpsi = np.zeros(n)

    # -- helpers -----------------------------------------------------------------------------
    def psi(self, runs=None):
        """Actual compass heading [rad] (0 = North, clockwise)."""
        h = self.h if runs is None else self.h[runs]
        e = self.e if runs is None else self.e[runs]
        return h * TURN_RAD + e

    def _counts(self, runs, x, y, psi, yaw_rate, t):
        """Counts of the frames the listed drones capture at time ``t`` and these poses."""
        cm = self.params.camera
        if not cm.enabled:
            return np.asarray(self.camera.counts(x, y, heading_rad=psi))
        # the light changes over the day: extra illumination loss at time t
        light = [cm.light_amplitude * 0.5 * (1.0 - math.cos(2.0 * math.pi * float(tj) / cm.light_period_s)) for tj in t]
        return self.camera.counts_at(runs, x, y, psi, yaw_rate, light)

    def _pose_at(self, runs, t):
        """Pose (x, y, psi, yaw rate) of each listed drone at time t (current or previous segment)."""
        cur = t >= self.seg[runs, 0]
        seg = np.where(cur[:, None], self.seg[runs], self.prev[runs])
        dpsi = np.where(cur, self.seg_dpsi[runs], self.prev_dpsi[runs])
        t0, m = seg[:, 0], seg[:, 1]
        with np.errstate(divide="ignore", invalid="ignore"):
            f = np.where(m > 0, np.clip((t - t0) / m, 0.0, 1.0), 1.0)
            rate = np.where((m > 0) & (t >= t0) & (t < t0 + m), dpsi / m, 0.0)
        return seg[:, 2] + f * seg[:, 5], seg[:, 3] + f * seg[:, 6], seg[:, 4] + f * dpsi, rate

    def _clip_to_fence(self, x_ref, y_ref, x, y):
        """Keep (x, y) inside the flight-area rectangle holding the reference point (geofence)."""
        if len(self._fence) == 1:
            a, b, c, d = self._fence[0]
            return np.clip(x, a, b), np.clip(y, c, d)
        xo, yo = x.copy(), y.copy()
        left = np.ones(x.shape, dtype=bool)
        for a, b, c, d in self._fence:
            inside = left & (x_ref >= a - 1e-9) & (x_ref <= b + 1e-9) & (y_ref >= c - 1e-9) & (y_ref <= d + 1e-9)
            ok = (x >= a) & (x <= b) & (y >= c) & (y <= d)
            fix = inside & ~ok & ~room.in_flight_area(self.task, x, y)
            xo[fix], yo[fix] = np.clip(x[fix], a, b), np.clip(y[fix], c, d)
            left &= ~inside
        return xo, yo

    # -- episode start --------------------------------------------------------------------------
    def begin(self, runs, x, y, h):
        """Put the listed drones at their start poses (after flying back) and take a fresh frame."""
        runs = np.asarray(runs, dtype=np.int64)
        p = self.params
        u = np.stack([self.uniforms.draw(runs) for _ in range(N_UNIFORMS)])
        z0, _ = _normal_pair(u[0], u[1])
        z2, z3 = _normal_pair(u[2], u[3])
        x = np.asarray(x, dtype=float).copy()
        y = np.asarray(y, dtype=float).copy()
        self.h[runs] = np.asarray(h, dtype=np.int64)
        self.e[runs] = p.heading.sigma_rad * z0 if p.heading.enabled else 0.0
        if p.position.enabled:  # the autopilot brings it back only so precisely
            x2, y2 = self._clip_to_fence(x, y, x + p.position.sigma_m * z2, y + p.position.sigma_m * z3)
        else:
            x2, y2 = x, y
        t_prev = self.clock[runs]
        t_back = t_prev + p.timing.reset_s
        # the fly-back is a segment ending at the start pose; then hold there
        old_psi = self.psi(runs)
        self.prev[runs] = np.stack(
            [
                t_prev,
                np.full(runs.size, p.timing.reset_s),
                self.x[runs],
                self.y[runs],
                old_psi,
                x2 - self.x[runs],
                y2 - self.y[runs],
            ],
            axis=1,
        )
        self.prev_dpsi[runs] = self.psi(runs) - old_psi
        self.x[runs], self.y[runs] = x2, y2
        self.seg[runs] = np.stack(
            [t_back, np.zeros(runs.size), x2, y2, self.psi(runs), np.zeros(runs.size), np.zeros(runs.size)], axis=1
        )
        self.seg_dpsi[runs] = 0.0
        t_read = t_back
        if p.perception.delay:  # the first state is a frame captured at the start pose
            t_frame = self._next_frame(runs, t_back)
            t_read = t_frame + p.perception.latency_s
        self.clock[runs] = t_read
        counts = self._counts(runs, x2, y2, self.psi(runs), np.zeros(runs.size), t_read)
        return x2, y2, self.h[runs].copy(), counts, {"psi": self.psi(runs), "time": t_read}

    def _next_frame(self, runs, t):
        """Capture time of the first frame at or after t."""
        f = self.params.perception.frame_hz
        ph = self.phase[runs]
        k = np.ceil((t - ph) * f - 1e-9)
        return ph + k / f

    def _last_frame_ready(self, runs, t):
        """Capture time of the latest frame whose state is ready at time t."""
        p = self.params.perception
        ph = self.phase[runs]
        k = np.floor((t - p.latency_s - ph) * p.frame_hz + 1e-9)
        return ph + k / p.frame_hz

    # -- one step ---------------------------------------------------------------------------------
    def advance(self, runs, x, y, h, actions):
        """Fly one action per listed drone; return the pose, the wall hit and the counts of
        the frame the state is read from, plus psi, time, duration, frame_age and stale."""
        runs = np.asarray(runs, dtype=np.int64)
        a = np.asarray(actions, dtype=np.int64)
        p = self.params
        u = np.stack([self.uniforms.draw(runs) for _ in range(N_UNIFORMS)])
        z0, z1 = _normal_pair(u[0], u[1])
        z2, z3 = _normal_pair(u[2], u[3])
        x0, y0, h0, e0 = self.x[runs], self.y[runs], self.h[runs], self.e[runs]
        psi0 = h0 * TURN_RAD + e0
        fwd = a == FORWARD
        turn_dir = np.where(a == LEFT, -1, np.where((a == RIGHT) | (a == OPTION), 1, 0))
        turning = turn_dir != 0
        # forward: along the actual heading (exactly room.forward's arithmetic when e == 0)
        dx0, dy0 = room.heading_vector(h0)
        ce, se = np.cos(e0), np.sin(e0)
        dx, dy = dx0 * ce + dy0 * se, dy0 * ce - dx0 * se
        hit = fwd & ~room.in_flight_area(self.task, x0 + room.LOOK_AHEAD * dx, y0 + room.LOOK_AHEAD * dy)
        moved = fwd & ~hit
        x1 = np.where(moved, x0 + room.STEP * dx, x0)
        y1 = np.where(moved, y0 + room.STEP * dy, y0)
        # turns: the nominal heading steps; the actual one settles with an error
        h1 = np.where(turning, (h0 + turn_dir) % room.N_HEADINGS, h0)
        e1 = e0.copy()
        if p.heading.enabled:
            err = p.heading.sigma_rad * z0
            e1 = np.where(turning, (e0 + err) if p.heading.accumulate else err, e0)
            if p.heading.accumulate:  # keep the offset small: it is an error, not a heading
                e1 = np.where(turning, (e1 + math.pi) % (2 * math.pi) - math.pi, e1)
        noisy = np.zeros(runs.size, dtype=bool)
        xn, yn = x1.copy(), y1.copy()
        if p.position.enabled:
            xn = np.where(moved, xn + p.position.sigma_m * z2, xn)
            yn = np.where(moved, yn + p.position.sigma_m * z3, yn)
            noisy |= moved
        if p.yaw_drift.enabled:
            d = p.yaw_drift.drift_m + p.yaw_drift.sigma_m * z1
            # outwards of the turn: to the right in a right turn (heading rotated +90 deg)
            xn = np.where(turning, xn + d * turn_dir * np.cos(psi0), xn)
            yn = np.where(turning, yn - d * turn_dir * np.sin(psi0), yn)
            noisy |= turning
        # timing
        tm = p.timing
        base = np.where(fwd, tm.forward_s, tm.turn_s)
        duration = base + tm.settle_min_s + (tm.settle_max_s - tm.settle_min_s) * u[4]
        t0 = self.clock[runs]
        if p.tether.enabled:
            ax, ay = p.tether.anchor
            rx, ry = xn - ax, yn - ay
            dist = np.hypot(rx, ry)
            pull = np.minimum(np.maximum(dist - p.tether.slack_m, 0.0), p.tether.pull_m_s * duration)
            with np.errstate(invalid="ignore", divide="ignore"):
                k = np.where(dist > 0, pull / dist, 0.0)
            xn, yn = xn - k * rx, yn - k * ry
            noisy |= pull > 0
        if noisy.any():
            xf, yf = self._clip_to_fence(x1[noisy], y1[noisy], xn[noisy], yn[noisy])
            xn[noisy], yn[noisy] = xf, yf
        psi1 = h1 * TURN_RAD + e1
        dpsi = np.where(turning, turn_dir * TURN_RAD + (e1 - e0), 0.0)
        motion = np.where(fwd, np.where(moved, tm.forward_motion_s, 0.0), np.abs(dpsi) / tm.yaw_rate_rad_s)
        motion = np.minimum(motion, duration)
        # segments: the one just flown becomes current, the old current becomes previous
        self.prev[runs], self.prev_dpsi[runs] = self.seg[runs], self.seg_dpsi[runs]
        self.seg[runs] = np.stack([t0, motion, x0, y0, psi0, xn - x0, yn - y0], axis=1)
        self.seg_dpsi[runs] = dpsi
        self.x[runs], self.y[runs], self.h[runs], self.e[runs] = xn, yn, h1, e1
        t_end = t0 + duration
        # which frame the state comes from
        if not p.perception.delay:
            t_frame = t_end
            t_read = t_end
            fx, fy, fpsi, frate = xn, yn, psi1, np.zeros(runs.size)
        elif p.perception.wait_for_fresh:
            t_frame = self._next_frame(runs, t_end)
            t_read = t_frame + p.perception.latency_s
            fx, fy, fpsi, frate = xn, yn, psi1, np.zeros(runs.size)
        else:
            t_frame = self._last_frame_ready(runs, t_end)
            t_read = t_end
            fx, fy, fpsi, frate = self._pose_at(runs, t_frame)
        self.clock[runs] = t_read
        counts = self._counts(runs, fx, fy, fpsi, frate, t_frame)
        extra = {
            "psi": psi1,
            "time": t_read,
            "duration": t_read - t0,
            "frame_age": t_read - t_frame,
            "stale": t_frame < t0 + motion - 1e-9,
        }
        return xn, yn, h1, hit, counts, extra
