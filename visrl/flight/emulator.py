"""Emulated flight test: the room task flown by a drone that moves, sees and reacts like a real one.

SPEC section 7 lists what differed in the thesis' real flights. Each difference is a
switchable part here, a frozen ``@dataclass`` of parameters with range checks, seeded from
the run's own stream:

=====================  ===========================================================================
part                   what it does (per step)
=====================  ===========================================================================
``HeadingError``       after a turn the drone settles ``N(0, sigma)`` off the commanded heading
``PositionError``      a forward move ends ``N(0, sigma)`` (per axis) off its 0.5 m target
``YawDrift``           while yawing the drone slides sideways, outwards of the turn (loops)
``TetherPull``         beyond its slack a power tether pulls the drone towards its anchor
``CameraModel``        pybullet render at reduced resolution -> :mod:`visrl.vision.noise` -> colour rule
``Perception``         frames at ``frame_hz`` on their own clock; the state read after an action
                       is the latest frame ready, which can predate the action's end;
                       ``wait_for_fresh`` is the fix the thesis proposed: wait for a frame
                       captured after the action ended
=====================  ===========================================================================

Action timing (``ActionTiming``): an action lasts its SPEC duration (forward 1.0 s, turn
0.75 s) plus a settle time drawn uniformly from [``settle_min_s``, ``settle_max_s``], so
1 to 3 s as in the real system. Within an action the pose moves linearly during the
motion phase (forward: ``forward_motion_s``; turn: the yaw change at ``yaw_rate_rad_s``)
and holds for the rest, so a frame captured mid-action sees a pose in between.

Calibrated defaults (from two real third-party multicopter logs, never copied into the
project; derived by ``python -m visrl.flight.calibration`` with pymavlink 2.4.50, which prints

    hold_jitter_m 0.0514, hold_drift_m_s 0.0800, hold_yaw_jitter_rad 0.0173 (9 hold windows, 26.3 s),
    yaw_rate_limit_rad_s 0.698, yaw_time_constant_s 2.00, yaw_overshoot_frac 0.132,
    yaw_settled_error_rad 0.0817 (3 commanded turns), pilot_turn_peak_rate_rad_s 0.959 (50 turns)

for ``dronekit_flight_replay_flight.tlog`` and ``safe_rtl_viz_iris_2015-10-11_19-59-09.log``):

- ``HeadingError.sigma_rad = 0.0817``: the settled yaw error after commanded turns;
- ``PositionError.sigma_m = 0.095``: hold jitter and one forward move's worth of hold drift
  combined, ``sqrt(0.0514**2 + (0.0800 * 1.0 s)**2)``;
- ``YawDrift.drift_m = 0.060``: hold drift over one turn, ``0.0800 m/s * 0.75 s``, with a
  random part ``sigma_m = 0.0514`` (hold jitter). The *direction* (outwards, which draws
  loops when the drone keeps turning one way) is a reconstruction from the thesis' text;
- ``ActionTiming.yaw_rate_rad_s = 0.698``: the commanded-turn slew rate (a 22.5 deg turn
  takes 0.56 s, within the 0.75 s the flight plan waits).

Reconstructions (no data; named parameters): tether anchor, slack and pull; frame rate
1 Hz (thesis: "about 1 Hz"); vision latency 0.5 s; settle times; the 0.02 m geofence the
emulated autopilot keeps from the walls. :meth:`EmulatorParams.ideal` switches every part
off; the emulator then reproduces :mod:`visrl.room.engine` exactly (a test checks it).

Entry points: :class:`EmulatedDrones` (batched model: ``start``/``step`` for ``n`` drones),
:func:`fly` (train or validate ``n_runs`` seeded runs, optionally writing one MAVLink log
per run with :mod:`visrl.flight.flightlog`), :class:`EmulatedRoomEnv` (one drone, Gymnasium API).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

import gymnasium as gym
import numpy as np
import pandas as pd
from gymnasium import spaces

from visrl.room import tasks as room
from visrl.vision import encoder as vision
from visrl.learning.learner import BatchedQLearner, EpisodeLog
from visrl.room.env import (
    ACTION_SETS,
    AvailableActions,
    FORWARD,
    LEFT,
    N_ACTIONS,
    N_STATES,
    OPTION,
    REWARDS,
    RIGHT,
    START_MODES,
    STATE_NVEC,
    action_masks,
    goals_mask,
    make_room_camera,
    room_reward,
    start_pose,
    state_masks,
    update_goals,
)
from visrl.core.seeding import UniformStreams, make_rng, run_seed_sequences, split_run_seed
from visrl.core.validation import check_bool, check_choice, check_int, check_range

TURN_RAD = 2.0 * math.pi / room.N_HEADINGS
CAMERAS = ("raycast", "pybullet")
N_UNIFORMS = 6
"""Uniform draws per drone per step from its emulator stream, whatever parts are on, so
switching one part off never changes another part's random numbers (ablations compare
like with like)."""


# ---------------------------------------------------------------------------------------------
# parameters
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class HeadingError:
    """Heading error after turns (the yaw loop settles near, not on, the commanded heading)."""

    enabled: bool = True
    """switch"""
    sigma_rad: float = 0.0817
    """std of the settled error [rad] (calibrated: yaw_settled_error_rad)"""
    accumulate: bool = False
    """False: each turn's error is about the commanded heading (setpoint-based autopilot);
    True: errors add up turn after turn (turns relative to the measured heading)"""

    def __post_init__(self):
        check_bool("enabled", self.enabled)
        check_range("sigma_rad", self.sigma_rad, 0.0, 0.5)
        check_bool("accumulate", self.accumulate)


@dataclass(frozen=True)
class PositionError:
    """Position error per forward move."""

    enabled: bool = True
    """switch"""
    sigma_m: float = 0.095
    """std per axis [m] of where a forward move ends (calibrated: hold jitter + drift)"""

    def __post_init__(self):
        check_bool("enabled", self.enabled)
        check_range("sigma_m", self.sigma_m, 0.0, 0.5)


@dataclass(frozen=True)
class YawDrift:
    """Drift while yawing: each turn moves the drone sideways, outwards of the turn."""

    enabled: bool = True
    """switch"""
    drift_m: float = 0.060
    """mean sideways displacement per 22.5 deg turn [m] (calibrated: hold drift x 0.75 s)"""
    sigma_m: float = 0.0514
    """std of the displacement [m] (calibrated: hold jitter)"""

    def __post_init__(self):
        check_bool("enabled", self.enabled)
        check_range("drift_m", self.drift_m, 0.0, 0.5)
        check_range("sigma_m", self.sigma_m, 0.0, 0.5)


@dataclass(frozen=True)
class TetherPull:
    """A power tether: beyond its slack it pulls the drone towards its anchor (reconstruction)."""

    enabled: bool = False
    """switch (off by default: no data on the thesis' tether)"""
    anchor: tuple[float, float] = (0.0, 0.0)
    """anchor (x, y) [m] on the floor"""
    slack_m: float = 2.5
    """horizontal distance from the anchor without pull [m]"""
    pull_m_s: float = 0.05
    """drift speed towards the anchor beyond the slack [m/s]"""

    def __post_init__(self):
        check_bool("enabled", self.enabled)
        if len(self.anchor) != 2:
            raise ValueError(f"anchor must be an (x, y) pair in metres; got {self.anchor!r}")
        check_range("anchor", np.asarray(self.anchor, dtype=float), -10.0, 10.0)
        check_range("slack_m", self.slack_m, 0.0, 20.0)
        check_range("pull_m_s", self.pull_m_s, 0.0, 1.0)


@dataclass(frozen=True)
class Perception:
    """Delayed perception: vision frames on their own clock (thesis: about 1 Hz)."""

    delay: bool = True
    """switch: False reads a frame taken exactly when the action ends (the simulation)"""
    frame_hz: float = 1.0
    """frame rate of the vision [Hz]"""
    latency_s: float = 0.5
    """time from capture to a usable state [s] (reconstruction)"""
    wait_for_fresh: bool = False
    """the proposed fix: after an action, wait for a frame captured after it ended"""

    def __post_init__(self):
        check_bool("delay", self.delay)
        check_range("frame_hz", self.frame_hz, 0.1, 30.0)
        check_range("latency_s", self.latency_s, 0.0, 1.0)
        check_bool("wait_for_fresh", self.wait_for_fresh)


@dataclass(frozen=True)
class ActionTiming:
    """How long actions take and how the pose moves within one."""

    forward_s: float = 1.0
    """forward move duration before the settle time [s] (SPEC)"""
    turn_s: float = 0.75
    """turn duration before the settle time [s] (SPEC)"""
    settle_min_s: float = 0.25
    """shortest settle time [s] (actions then take 1 to 3 s)"""
    settle_max_s: float = 2.0
    """longest settle time [s]"""
    forward_motion_s: float = 1.0
    """time the 0.5 m move takes within a forward action [s]"""
    yaw_rate_rad_s: float = 0.698
    """yaw slew rate in turns [rad/s] (calibrated: yaw_rate_limit_rad_s)"""
    reset_s: float = 10.0
    """time to fly back to the start between episodes [s]"""

    def __post_init__(self):
        check_range("forward_s", self.forward_s, 0.1, 10.0)
        check_range("turn_s", self.turn_s, 0.1, 10.0)
        check_range("settle_min_s", self.settle_min_s, 0.0, 10.0)
        check_range("settle_max_s", self.settle_max_s, self.settle_min_s, 10.0)
        check_range("forward_motion_s", self.forward_motion_s, 0.0, self.forward_s)
        check_range("yaw_rate_rad_s", self.yaw_rate_rad_s, 0.05, 10.0)
        check_range("reset_s", self.reset_s, 0.0, 600.0)


@dataclass(frozen=True)
class CameraModel:
    """Noisy camera: reduced-resolution pybullet render through :class:`visrl.vision.noise.CameraNoise`."""

    enabled: bool = False
    """switch (off: the exact ray-cast camera at the emulator's resolution)"""
    noise: object = None
    """a visrl.vision.noise.CameraNoise (None: visrl.vision.noise.preset(0.5))"""
    rule: str = "yuv"
    """colour rule of the flights ("rgb" or "yuv")"""
    width: int = 160
    """render width [px] (reduced for speed)"""
    height: int = 120
    """render height [px]"""
    light_amplitude: float = 0.2
    """extra illumination loss at the darkest time of day (0: constant light)"""
    light_period_s: float = 3600.0
    """period of the light change [s]"""

    def __post_init__(self):
        check_bool("enabled", self.enabled)
        check_choice("rule", self.rule, ("rgb", "yuv"))
        check_int("width", self.width, min_value=6, max_value=1600)
        check_int("height", self.height, min_value=2, max_value=1200)
        check_range("light_amplitude", self.light_amplitude, 0.0, 0.9)
        check_range("light_period_s", self.light_period_s, 1.0, 1e6)
        if self.noise is not None:
            from visrl.vision.noise import CameraNoise

            if not isinstance(self.noise, CameraNoise):
                raise ValueError(f"noise must be a visrl.vision.noise.CameraNoise or None; got {self.noise!r}")

    def camera_noise(self):
        from visrl.vision.noise import preset

        return preset(0.5) if self.noise is None else self.noise


@dataclass(frozen=True)
class EmulatorParams:
    """Every part of the emulated flight (see the module docstring for the defaults' origin)."""

    heading: HeadingError = field(default_factory=HeadingError)
    """heading error after turns"""
    position: PositionError = field(default_factory=PositionError)
    """position error per forward move"""
    yaw_drift: YawDrift = field(default_factory=YawDrift)
    """drift while yawing"""
    tether: TetherPull = field(default_factory=TetherPull)
    """tether pull"""
    perception: Perception = field(default_factory=Perception)
    """delayed perception and the wait-for-a-fresh-frame fix"""
    timing: ActionTiming = field(default_factory=ActionTiming)
    """action durations and motion within an action"""
    camera: CameraModel = field(default_factory=CameraModel)
    """camera noise model"""
    geofence_m: float = 0.02
    """the emulated autopilot keeps the drone this far inside the walls [m]"""

    def __post_init__(self):
        for f, cls in (("heading", HeadingError), ("position", PositionError), ("yaw_drift", YawDrift),
                       ("tether", TetherPull), ("perception", Perception), ("timing", ActionTiming),
                       ("camera", CameraModel)):
            if not isinstance(getattr(self, f), cls):
                raise ValueError(f"{f} must be a visrl.flight.emulator.{cls.__name__}; got {getattr(self, f)!r}")
        check_range("geofence_m", self.geofence_m, 0.001, 0.5)

    @classmethod
    def ideal(cls) -> EmulatorParams:
        """Every part off: the emulator then behaves exactly like the simulated room."""
        return cls(
            heading=HeadingError(enabled=False), position=PositionError(enabled=False),
            yaw_drift=YawDrift(enabled=False), tether=TetherPull(enabled=False),
            perception=Perception(delay=False), camera=CameraModel(enabled=False),
        )

    def with_parts(self, **switches: bool) -> EmulatorParams:
        """Copy with parts switched on/off by name: heading, position, yaw_drift, tether, camera
        (``enabled``), delay and wait_for_fresh (``perception``)."""
        out = self
        for name, on in switches.items():
            check_bool(name, on)
            if name in ("heading", "position", "yaw_drift", "tether", "camera"):
                out = replace(out, **{name: replace(getattr(out, name), enabled=on)})
            elif name in ("delay", "wait_for_fresh"):
                out = replace(out, perception=replace(out.perception, **{name: on}))
            else:
                check_choice("part", name, ("heading", "position", "yaw_drift", "tether", "camera", "delay", "wait_for_fresh"))
        return out

    def summary(self) -> dict:
        """Which parts are on (for tables and log names)."""
        return {
            "heading": self.heading.enabled, "position": self.position.enabled, "yaw_drift": self.yaw_drift.enabled,
            "tether": self.tether.enabled, "camera": self.camera.enabled, "delay": self.perception.delay,
            "wait_for_fresh": self.perception.delay and self.perception.wait_for_fresh,
        }


# ---------------------------------------------------------------------------------------------
# the batched drone model
# ---------------------------------------------------------------------------------------------


def _normal_pair(u1: np.ndarray, u2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Box-Muller: two independent standard normals from two uniforms in [0, 1)."""
    r = np.sqrt(-2.0 * np.log1p(-u1))  # 1 - u1 is in (0, 1]
    return r * np.cos(2.0 * np.pi * u2), r * np.sin(2.0 * np.pi * u2)


class _PybulletNoisyCounts:
    """pybullet render at a continuous pose -> camera noise -> colour rule -> third counts."""

    def __init__(self, task, model: CameraModel, fov_deg: float, seeds):
        from visrl.vision.cameras.factory import make_camera

        self.cam = make_camera("pybullet", task, width=model.width, height=model.height, fov_deg=fov_deg)
        self.model = model
        self.noise = model.camera_noise()
        self.rngs = [make_rng(ss) for ss in seeds]
        self.width, self.height, self.fov_deg, self.task = model.width, model.height, fov_deg, task

    def counts(self, runs, x, y, psi, yaw_rate, t) -> np.ndarray:
        m = self.model
        out = np.zeros((len(runs), 3, 2), dtype=np.int64)
        for j, i in enumerate(runs):
            rgb, _ = self.cam.render(float(x[j]), float(y[j]), heading_rad=float(psi[j]))
            light = m.light_amplitude * 0.5 * (1.0 - math.cos(2.0 * math.pi * float(t[j]) / m.light_period_s))
            noise = self.noise
            if light > 0:
                noise = noise.replace(illumination=min(0.95, noise.illumination + light))
            img = noise.apply(rgb, self.rngs[i], yaw_rate=float(np.clip(yaw_rate[j], -20, 20)), hfov_deg=self.fov_deg)
            out[j] = vision.third_counts(img, m.rule)
        return out


class EmulatedDrones:
    """The room task flown by ``n`` emulated drones at once (one per run).

    State per drone: nominal heading index ``h`` (what the agent believes it commanded),
    heading error ``e`` (actual compass heading ``h * 22.5 deg + e``), position, the flight
    clock, the frame clock's phase and the current/previous action segments (for the pose at
    a frame's capture time). :meth:`start` and :meth:`step` take the drones to act on as
    ``runs`` and return the RoomModel-style observation dict of those drones.

    Parameters
    ----------
    task, actions, reward:
        As :class:`visrl.room.env.RoomEnv`.
    params:
        :class:`EmulatorParams`.
    noise_seeds:
        One ``SeedSequence`` per drone for the emulator's draws (and camera noise).
    camera, width, height, fov_deg:
        The clean camera used when ``params.camera`` is off.
    """

    def __init__(self, task, noise_seeds, params: EmulatorParams | None = None, *, actions="extended",
                 reward="vision", camera="raycast", width=800, height=600, fov_deg=90.0):
        self.task = room.get_task(task)
        self.params = EmulatorParams() if params is None else params
        if not isinstance(self.params, EmulatorParams):
            raise ValueError(f"params must be a visrl.flight.emulator.EmulatorParams; got {params!r}")
        check_choice("actions", actions, ACTION_SETS)
        check_choice("reward", reward, REWARDS)
        check_choice("camera", camera, CAMERAS)
        self.extended = actions == "extended"
        self.reward_kind = reward
        n = len(noise_seeds)
        check_int("number of drones", n, min_value=1)
        self.n = n
        streams = [np.random.SeedSequence(ss.entropy, spawn_key=tuple(ss.spawn_key) + (0,)) for ss in noise_seeds]
        cam_streams = [np.random.SeedSequence(ss.entropy, spawn_key=tuple(ss.spawn_key) + (1,)) for ss in noise_seeds]
        self.uniforms = UniformStreams(streams, chunk=1024)
        if self.params.camera.enabled:
            self.camera = _PybulletNoisyCounts(self.task, self.params.camera, fov_deg, cam_streams)
            w, hgt = self.params.camera.width, self.params.camera.height
        else:
            self.camera = make_room_camera(self.task, camera, width, height, fov_deg)
            w, hgt = width, height
        self.thresholds = vision.Thresholds.scaled(w, hgt)
        self.goals = tuple(self.task.goals)
        self.all_goals = goals_mask(self.goals)
        self.corridor = self.task.name == "corridor"
        xmin, xmax, ymin, ymax = self.task.bounds
        g = self.params.geofence_m
        self._fence = [(max(a, xmin + g), min(b, xmax - g), max(c, ymin + g), min(d, ymax - g)) for a, b, c, d in self.task.flight_area]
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
        if isinstance(self.camera, _PybulletNoisyCounts):
            return self.camera.counts(runs, x, y, psi, yaw_rate, t)
        return np.asarray(self.camera.counts(x, y, heading_rad=psi))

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

    def _observe(self, counts, visited, hit):
        th = self.thresholds
        columns = np.asarray(vision.column_values(counts, th.min_pixels), dtype=np.int64)
        frac = vision.colour_fraction(counts, self.task, th.fraction_unit)
        state = np.concatenate([columns, np.asarray(frac, np.int64)[:, None], visited[:, None], hit.astype(np.int64)[:, None]], axis=1)
        return columns, state, np.asarray(vision.state_index(state), dtype=np.int64)

    # -- episode start --------------------------------------------------------------------------
    def start(self, runs, x, y, h):
        """Put the listed drones at their start poses (after flying back) and observe a fresh frame."""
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
        self.prev[runs] = np.stack([t_prev, np.full(runs.size, p.timing.reset_s), self.x[runs], self.y[runs], old_psi,
                                    x2 - self.x[runs], y2 - self.y[runs]], axis=1)
        self.prev_dpsi[runs] = self.psi(runs) - old_psi
        self.x[runs], self.y[runs] = x2, y2
        self.seg[runs] = np.stack([t_back, np.zeros(runs.size), x2, y2, self.psi(runs), np.zeros(runs.size), np.zeros(runs.size)], axis=1)
        self.seg_dpsi[runs] = 0.0
        t_read = t_back
        if p.perception.delay:  # the first state is a frame captured at the start pose
            t_frame = self._next_frame(runs, t_back)
            t_read = t_frame + p.perception.latency_s
        self.clock[runs] = t_read
        counts = self._counts(runs, x2, y2, self.psi(runs), np.zeros(runs.size), t_read)
        zeros = np.zeros(runs.size, dtype=np.int64)
        columns, state, s = self._observe(counts, zeros, zeros.astype(bool))
        return {"counts": counts, "state": state, "s": s, "columns": columns,
                "mask": action_masks(columns, self.extended), "state_mask": state_masks(columns, self.extended),
                "time": t_read}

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
    def step(self, runs, actions, visited, *, flat=None):
        """Fly one action per listed drone; return the observation read afterwards.

        Keys as :meth:`visrl.room.env.RoomModel.step` (x, y, h, hit, counts, state, s,
        visited, new_goals, reward, terminal, columns, option_active, mask, state_mask) plus
        psi (actual heading), time (when the state was read), duration (action + wait),
        frame_age (read time minus capture time), stale (the frame was captured before the
        action's motion ended, so it shows another pose than the one the drone ended in).
        """
        runs = np.asarray(runs, dtype=np.int64)
        a = np.asarray(actions, dtype=np.int64)
        visited = np.asarray(visited, dtype=np.int64)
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
        th = self.thresholds
        red_now, blue_now = vision.visited_now(counts, th)
        visited2, n_new = update_goals(self.goals, visited, red_now, blue_now)
        columns, state, s = self._observe(counts, visited2, hit)
        totals = counts.sum(axis=1).astype(np.float64)
        unit = float(th.fraction_unit)
        r = room_reward(self.goals, visited, fwd, hit, np.any(columns == 1, axis=1), np.any(columns == 2, axis=1),
                        totals[:, 0] / unit, totals[:, 1] / unit, n_new,
                        penalty=self.reward_kind if flat is None else flat, corridor=self.corridor)
        terminal = (visited2 & self.all_goals) == self.all_goals
        option_active = (a == OPTION) & np.all(columns == 0, axis=1) & ~terminal
        return {
            "x": xn, "y": yn, "h": h1, "psi": psi1, "hit": hit, "counts": counts, "state": state, "s": s,
            "visited": visited2, "new_goals": n_new, "reward": r, "terminal": terminal, "columns": columns,
            "option_active": option_active, "mask": action_masks(columns, self.extended, option_active),
            "state_mask": state_masks(columns, self.extended), "time": t_read, "duration": t_read - t0,
            "frame_age": t_read - t_frame, "stale": t_frame < t0 + motion - 1e-9,
        }


# ---------------------------------------------------------------------------------------------
# flights: training and validation of many seeded runs
# ---------------------------------------------------------------------------------------------


@dataclass
class FlightResult:
    """What :func:`fly` returns."""

    frame: pd.DataFrame
    """per (run, episode): steps, sum_abs_dq, return, n_states, success, flight_s, stale_frac"""
    q: np.ndarray
    """final Q-tables (n_runs, 1080, n_actions)"""
    logs: list[Path]
    """the MAVLink logs written (one per run), if asked"""
    steps: pd.DataFrame | None = None
    """per step (with record_steps): run, episode, step, time, x, y, psi, action, state, reward, stale"""


def _nominal_to_ned(x, y):
    """Room (x East, y North) -> local NED (north, east)."""
    return y, x


def fly(
    n_runs: int = 5,
    seed: int = 0,
    *,
    task: str = "one_goal",
    actions: str = "extended",
    start: str = "fixed",
    reward: str = "vision",
    n_episodes: int = 100,
    epsilon_start: float = 0.6,
    epsilon_step: float = 0.05,
    epsilon_every: int = 10,
    alpha: float = 0.3,
    gamma: float = 0.9,
    max_steps: int = 5000,
    params: EmulatorParams | None = None,
    q_init: np.ndarray | None = None,
    learn: bool = True,
    seed_key: int = 0,
    camera: str = "raycast",
    width: int = 800,
    height: int = 600,
    fov_deg: float = 90.0,
    log_paths: list | None = None,
    telemetry_hz: float = 1.0,
    record_steps: bool = False,
) -> FlightResult:
    """Fly ``n_runs`` seeded runs of ``n_episodes`` episodes on the emulated drone.

    Learning follows :mod:`visrl.room.engine` exactly (same seeds, same epsilon-greedy
    draws, same option rule, same updates): run i uses ``run_seed_sequences(seed, n_runs,
    seed_key)[i]`` split into (agent, env) streams; the emulator's own draws come from a
    child of the env stream, so with :meth:`EmulatorParams.ideal` the results equal the
    simulated room's.

    ``q_init`` (n_runs, 1080, n_actions) starts from given Q-tables (states with a non-zero
    row count as visited for the unseen-state rule); ``learn=False`` freezes them
    (validation flights; use ``epsilon_start=1, epsilon_step=0`` for greedy flights).
    ``log_paths`` (one path per run) writes each run's flight as a MAVLink 2 tlog with
    telemetry at ``telemetry_hz``.
    """
    from visrl.room.engine import epsilon_schedule

    check_int("n_runs", n_runs, min_value=1)
    check_int("seed", seed, min_value=0)
    check_choice("task", task, room.TASK_NAMES)
    check_choice("actions", actions, ACTION_SETS)
    check_choice("start", start, START_MODES)
    check_int("n_episodes", n_episodes, min_value=1)
    check_range("epsilon_start", epsilon_start, 0.0, 1.0)
    check_range("epsilon_step", epsilon_step, 0.0, 1.0)
    check_int("epsilon_every", epsilon_every, min_value=1)
    check_range("alpha", alpha, 0.0, 1.0)
    check_range("gamma", gamma, 0.0, 1.0)
    check_int("max_steps", max_steps, min_value=1)
    check_bool("learn", learn)
    check_int("seed_key", seed_key, min_value=0)
    check_range("telemetry_hz", telemetry_hz, 0.05, 50.0)
    params = EmulatorParams() if params is None else params
    n_act = N_ACTIONS[actions]
    if log_paths is not None and len(log_paths) != n_runs:
        raise ValueError(f"log_paths must hold one path per run ({n_runs}); got {len(log_paths)}")
    task_obj = room.get_task(task)
    agent_ss, env_ss = zip(*(split_run_seed(ss) for ss in run_seed_sequences(seed, n_runs, condition=seed_key)))
    env_rngs = [make_rng(e) for e in env_ss]
    noise_ss = [np.random.SeedSequence(e.entropy, spawn_key=tuple(e.spawn_key) + (5,)) for e in env_ss]
    drones = EmulatedDrones(task_obj, noise_ss, params, actions=actions, reward=reward, camera=camera,
                            width=width, height=height, fov_deg=fov_deg)
    learner = BatchedQLearner(n_runs, N_STATES, 4, alpha=alpha, gamma=gamma, method="q", unseen="random", agent_seeds=list(agent_ss))
    if q_init is not None:
        q_init = np.asarray(q_init, dtype=float)
        if q_init.shape != (n_runs, N_STATES, n_act):
            raise ValueError(f"q_init must have shape ({n_runs}, {N_STATES}, {n_act}); got {q_init.shape}")
        learner.Q[:, :, :n_act] = q_init
        learner.touched[:] = np.any(q_init != 0.0, axis=2)
    eps = epsilon_schedule(n_episodes, start=epsilon_start, step=epsilon_step, every=epsilon_every)
    log = EpisodeLog(n_runs, n_episodes)
    flight_s = np.zeros((n_runs, n_episodes))
    stale_n = np.zeros((n_runs, n_episodes))
    ep_start_t = np.zeros(n_runs)
    stale_cur = np.zeros(n_runs)
    R = n_runs
    visited = np.zeros(R, dtype=np.int64)
    s = np.zeros(R, dtype=np.int64)
    mask = np.zeros((R, 4), dtype=bool)
    option_active = np.zeros(R, dtype=bool)
    ep = np.zeros(R, dtype=np.int64)
    steps = np.zeros(R, dtype=np.int64)
    done = np.zeros(R, dtype=bool)
    seg_rows: list = []  # per step: (runs, t0, motion, x0, y0, psi0, dx, dy, dpsi) for telemetry
    events: list = []  # (run, t, kind, payload)
    step_rows: list = []
    logging = log_paths is not None

    def reset(slots):
        slots = np.asarray(slots, dtype=np.int64)
        fin = slots[ep[slots] >= n_episodes]
        done[fin] = True
        slots = slots[ep[slots] < n_episodes]
        if slots.size == 0:
            return
        starts = [start_pose(task_obj, start, env_rngs[i]) for i in slots]
        xs, ys, hs = (np.array(v) for v in zip(*starts))
        out = drones.start(slots, xs, ys, hs)
        if logging:
            seg_rows.append((slots, drones.prev[slots].copy(), drones.prev_dpsi[slots].copy()))
            for j, i in enumerate(slots):
                events.append((i, float(drones.clock[i]) - 1e-3, "start", int(ep[i]) + 1))
        s[slots] = out["s"]
        mask[slots] = out["mask"] if actions == "extended" else out["mask"] & np.array([1, 1, 1, 0], bool)
        visited[slots] = 0
        option_active[slots] = False
        steps[slots] = 0
        ep_start_t[slots] = drones.clock[slots]
        stale_cur[slots] = 0

    reset(np.arange(R))
    all_slots = np.arange(R)
    prim_mask = np.array([True, True, True, False])
    while not done.all():
        runs = all_slots[~done]
        forced = option_active[runs]
        a = np.full(runs.shape, OPTION, dtype=np.int64)
        choose = runs[~forced]
        if choose.size:
            a[~forced] = learner.select(s[choose], eps[ep[choose]], mask[choose], runs=choose)
        out = drones.step(runs, a, visited[runs])
        nmask = out["state_mask"] if actions == "extended" else out["state_mask"] & prim_mask
        if learn:
            dq = learner.update(s[runs], a, out["reward"], out["s"], out["terminal"], next_mask=nmask, runs=runs)
        else:
            dq = np.zeros(runs.size)
            learner.seen[runs, out["s"]] = True
        log.add_step(runs, out["reward"], dq)
        if logging:
            seg_rows.append((runs, drones.seg[runs].copy(), drones.seg_dpsi[runs].copy()))
            for j, i in enumerate(runs):
                events.append((i, float(out["time"][j]), "step", (int(steps[i]) + 1, int(a[j]), int(s[i]), float(out["reward"][j]))))
        if record_steps:
            step_rows.append(pd.DataFrame({"run": runs, "episode": ep[runs], "step": steps[runs] + 1, "time": out["time"],
                                           "x": out["x"], "y": out["y"], "psi": out["psi"], "action": a, "state": s[runs],
                                           "reward": out["reward"], "stale": out["stale"]}))
        stale_cur[runs] += out["stale"]
        visited[runs] = out["visited"]
        s[runs] = out["s"]
        m = out["mask"]
        mask[runs] = m if actions == "extended" else m & prim_mask
        option_active[runs] = out["option_active"]
        steps[runs] += 1
        term = out["terminal"]
        ended = term | (steps[runs] >= max_steps)
        if ended.any():
            er = runs[ended]
            log.end_episode(er, term[ended], learner.n_states_seen()[er])
            flight_s[er, ep[er]] = drones.clock[er] - ep_start_t[er]
            stale_n[er, ep[er]] = stale_cur[er]
            if logging:
                for j, i in zip(np.flatnonzero(ended), er):
                    events.append((i, float(drones.clock[i]), "end", (int(ep[i]) + 1, int(steps[i]), bool(term[j]))))
            ep[er] += 1
            reset(er)
    frame = log.to_frame(task=task, actions=actions, start=start, **{k: v for k, v in params.summary().items()})
    frame["flight_s"] = flight_s.ravel()
    frame["stale_frac"] = (stale_n / np.maximum(log.steps, 1)).ravel()
    written = []
    if logging:
        written = _write_logs(log_paths, seg_rows, events, log, drones, telemetry_hz)
    steps_df = pd.concat(step_rows, ignore_index=True) if step_rows else None
    return FlightResult(frame=frame, q=learner.Q[:, :, :n_act].copy(), logs=written, steps=steps_df)


def _write_logs(paths, seg_rows, events, log: EpisodeLog, drones: EmulatedDrones, telemetry_hz: float) -> list[Path]:
    """One tlog per run: telemetry sampled from the flown segments, plus the agent's records."""
    from visrl.flight.flightlog import FlightLogWriter

    runs_all = np.concatenate([r for r, _, _ in seg_rows])
    segs = np.concatenate([sg for _, sg, _ in seg_rows])
    dpsis = np.concatenate([d for _, _, d in seg_rows])
    out = []
    for i, path in enumerate(paths):
        sel = runs_all == i
        sg, dp = segs[sel], dpsis[sel]
        order = np.argsort(sg[:, 0], kind="stable")
        sg, dp = sg[order], dp[order]
        t_end = float(drones.clock[i])
        t = np.arange(0.0, t_end + 1e-9, 1.0 / telemetry_hz)
        k = np.clip(np.searchsorted(sg[:, 0], t, side="right") - 1, 0, len(sg) - 1)
        t0, m = sg[k, 0], sg[k, 1]
        with np.errstate(divide="ignore", invalid="ignore"):
            f = np.where(m > 0, np.clip((t - t0) / m, 0.0, 1.0), 1.0)
            moving = (m > 0) & (t >= t0) & (t < t0 + m)
            vx = np.where(moving, sg[k, 5] / m, 0.0)
            vy = np.where(moving, sg[k, 6] / m, 0.0)
            rate = np.where(moving, dp[k] / m, 0.0)
        x = sg[k, 2] + f * sg[k, 5]
        y = sg[k, 3] + f * sg[k, 6]
        psi = (sg[k, 4] + f * dp[k] + math.pi) % (2 * math.pi) - math.pi
        north, east = _nominal_to_ned(x, y)
        vn, ve = _nominal_to_ned(vx, vy)
        w = FlightLogWriter(path)
        w.telemetry(t, north, east, -1.0, 0.0, 0.0, psi, vn, ve, 0.0, 0.0, 0.0, rate)  # 1 m above the floor
        for run, te, kind, payload in events:
            if run != i:
                continue
            te = max(te, 0.0)
            if kind == "start":
                w.episode_start(te, payload)
            elif kind == "step":
                w.step(te, *payload)
            else:
                e, n_steps, success = payload
                w.episode_end(te, e, n_steps, float(log.returns[i, e - 1]), success)
        out.append(w.close())
    return out


# ---------------------------------------------------------------------------------------------
# one drone, Gymnasium API
# ---------------------------------------------------------------------------------------------


class EmulatedRoomEnv(gym.Env):
    """The room task on an emulated real drone: noisy motion, noisy camera, delayed perception.

    ## Description
    The drone of :class:`visrl.room.env.RoomEnv` (same room, markers, state, reward) but
    flown as in the thesis' flight test (SPEC section 7): turns end a few degrees off,
    forward moves a few centimetres off, yawing drifts the drone sideways, an optional
    tether pulls it back, the camera can be the noisy pybullet model, and the state read
    after an action is the latest vision frame (about 1 Hz), which may have been captured
    before the action ended. See :mod:`visrl.flight.emulator` for every part and its default.

    ## Action Space
    ``Discrete(3)`` or ``Discrete(4)`` as RoomEnv: 0 forward 0.5 m, 1 left 22.5 deg, 2 right
    22.5 deg, 3 option (turn right until a goal is seen; only while every column is 0).

    ## Observation Space
    ``MultiDiscrete([3, 3, 3, 5, 4, 2])``: ``(l, c, r, f, g, h)`` encoded from the frame read.

    ## Reward
    As RoomEnv (SPEC section 4), computed from the frame read after the action (what the
    real agent saw), with the wall hit reported by the autopilot.

    ## Starting State
    Fixed start (default) or random lattice start, each reached with the autopilot's
    position and heading error; the first state is a fresh frame.

    ## Episode End
    Terminated when every goal is visited (in the frames read); truncated after
    ``max_steps`` steps.

    ## Arguments
    ``task``, ``actions``, ``start``, ``reward``, ``params`` (:class:`EmulatorParams`),
    ``camera``/``width``/``height``/``fov_deg`` (clean camera when ``params.camera`` is off),
    ``max_steps``. ``info`` holds the pose (x, y, psi, nominal heading), ``time`` (flight
    clock, s), ``duration`` of the last action, ``stale`` and ``frame_age``,
    ``action_mask``, ``goals_visited``.
    """

    metadata = {"render_modes": []}

    def __init__(self, task: str = "one_goal", actions: str = "extended", start: str = "fixed", reward: str = "vision",
                 params: EmulatorParams | None = None, camera: str = "raycast", width: int = 800, height: int = 600,
                 fov_deg: float = 90.0, max_steps: int = 5000):
        check_choice("task", task, room.TASK_NAMES)
        check_choice("actions", actions, ACTION_SETS)
        check_choice("start", start, START_MODES)
        check_choice("reward", reward, REWARDS)
        check_int("max_steps", max_steps, min_value=1)
        self.task_name, self.actions, self.start_mode, self.reward_kind = task, actions, start, reward
        self.params = EmulatorParams() if params is None else params
        self.cam_args = dict(camera=camera, width=width, height=height, fov_deg=fov_deg)
        self.max_steps = max_steps
        self.n_actions = N_ACTIONS[actions]
        self.action_space = AvailableActions(self.n_actions, self)
        self.observation_space = spaces.MultiDiscrete(np.array(STATE_NVEC, dtype=np.int64))
        self._drones = None
        self._done = True

    def available_actions(self) -> np.ndarray | None:
        """The current action mask (int8, as ``info["action_mask"]``); None before reset."""
        return None if self._drones is None else self._mask(self._m)

    def _mask(self, m):
        return np.asarray(m[: self.n_actions], dtype=np.int8)

    def _info(self):
        d = self._drones
        return {"x": float(d.x[0]), "y": float(d.y[0]), "psi": float(d.psi(np.array([0]))[0]), "heading": int(d.h[0]),
                "time": float(d.clock[0]), "action_mask": self._mask(self._m), "goals_visited": int(self._visited),
                "steps": self._steps, "option_active": bool(self._opt), **self._last}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if self._drones is None or seed is not None:
            ss = np.random.SeedSequence(int(self.np_random.integers(2**63)))
            self._drones = EmulatedDrones(self.task_name, [ss], self.params, actions=self.actions,
                                          reward=self.reward_kind, **self.cam_args)
        task = self._drones.task
        x, y, h = start_pose(task, self.start_mode, self.np_random)
        out = self._drones.start(np.array([0]), np.array([x]), np.array([y]), np.array([h]))
        self._visited, self._steps, self._opt, self._done = 0, 0, False, False
        self._m = out["mask"][0]
        self._last = {"duration": 0.0, "stale": False, "frame_age": 0.0}
        return out["state"][0].astype(np.int64), self._info()

    def step(self, action):
        if self._done:
            raise ValueError("step called on a finished episode; call reset first")
        if not self.action_space.contains(action):
            raise ValueError(f"action must be an integer in 0..{self.n_actions - 1}; got {action!r}")
        if not self._m[int(action)]:
            allowed = np.flatnonzero(self._mask(self._m)).tolist()
            raise ValueError(f"action must be one of the available actions {allowed}; got {action!r}")
        out = self._drones.step(np.array([0]), np.array([int(action)]), np.array([self._visited]))
        self._visited = int(out["visited"][0])
        self._steps += 1
        self._opt = bool(out["option_active"][0])
        self._m = out["mask"][0]
        self._last = {"duration": float(out["duration"][0]), "stale": bool(out["stale"][0]), "frame_age": float(out["frame_age"][0])}
        terminated = bool(out["terminal"][0])
        truncated = not terminated and self._steps >= self.max_steps
        self._done = terminated or truncated
        return out["state"][0].astype(np.int64), float(out["reward"][0]), terminated, truncated, self._info()


def _parts_table(params: EmulatorParams) -> pd.DataFrame:
    """Every parameter of every part as rows (part, name, value) for the notebook."""
    rows = []
    for f in fields(params):
        part = getattr(params, f.name)
        if hasattr(part, "__dataclass_fields__"):
            for g in fields(part):
                rows.append((f.name, g.name, getattr(part, g.name)))
        else:
            rows.append(("emulator", f.name, part))
    return pd.DataFrame(rows, columns=["part", "parameter", "value"])


parts_table = _parts_table
