"""The parameters of the emulated flight: every way a real drone differs from the simulated room.

Thesis §7 lists what differed in the thesis' real flights. Each difference is a switchable
part here, a frozen dataclass validated where it is built (``__post_init__``). An action lasts
its thesis §7 duration plus a settle time (1 to 3 s in all, as in the real system); the pose moves
linearly during the motion phase and holds for the rest, so a mid-action frame sees a pose in
between.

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
off; the emulated drones (:class:`visrl.flight.drones.EmulatedDrones`) then reproduce
:mod:`visrl.room.engine` exactly (a test checks it).
"""

from __future__ import annotations

from dataclasses import MISSING, dataclass, field, fields, replace

import numpy as np
import pandas as pd

from visrl.core.validation import check_bool, check_choice, check_int, check_range
from visrl.room.rules import YAW_DRIFT_M, YAW_DRIFT_SIGMA_M
from visrl.scene.tasks import GEOFENCE_M
from visrl.vision.noise import CameraNoise, preset


@dataclass(frozen=True)
class HeadingError:
    """Heading error after turns (the yaw loop settles near, not on, the commanded heading)."""

    enabled: bool = True
    sigma_rad: float = 0.0817  # std of the settled error [rad] (calibrated: yaw_settled_error_rad)
    # False: each turn's error is about the commanded heading (setpoint-based autopilot);
    # True: errors add up turn after turn (turns relative to the measured heading)
    accumulate: bool = False

    def __post_init__(self):
        check_bool("enabled", self.enabled)
        check_range("sigma_rad", self.sigma_rad, 0.0, 0.5)
        check_bool("accumulate", self.accumulate)


@dataclass(frozen=True)
class PositionError:
    """Position error per forward move."""

    enabled: bool = True
    sigma_m: float = 0.095  # std per axis [m] of where a forward move ends (calibrated: hold jitter + drift)

    def __post_init__(self):
        check_bool("enabled", self.enabled)
        check_range("sigma_m", self.sigma_m, 0.0, 0.5)


@dataclass(frozen=True)
class YawDrift:
    """Drift while yawing: each turn moves the drone sideways, outwards of the turn."""

    enabled: bool = True
    drift_m: float = YAW_DRIFT_M  # mean sideways displacement per 22.5 deg turn [m] (calibrated: hold drift x 0.75 s)
    sigma_m: float = YAW_DRIFT_SIGMA_M  # std of the displacement [m] (calibrated: hold jitter)

    def __post_init__(self):
        check_bool("enabled", self.enabled)
        check_range("drift_m", self.drift_m, 0.0, 0.5)
        check_range("sigma_m", self.sigma_m, 0.0, 0.5)


@dataclass(frozen=True)
class TetherPull:
    """A power tether: beyond its slack it pulls the drone towards its anchor (reconstruction)."""

    enabled: bool = False  # switch (off by default: no data on the thesis' tether)
    anchor: tuple[float, float] = (0.0, 0.0)  # anchor (x, y) [m] on the floor
    slack_m: float = 2.5  # horizontal distance from the anchor without pull [m]
    pull_m_s: float = 0.05  # drift speed towards the anchor beyond the slack [m/s]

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

    delay: bool = True  # switch: False reads a frame taken exactly when the action ends (the simulation)
    frame_hz: float = 1.0  # frame rate of the vision [Hz]
    latency_s: float = 0.5  # time from capture to a usable state [s] (reconstruction)
    wait_for_fresh: bool = False  # the proposed fix: after an action, wait for a frame captured after it ended

    def __post_init__(self):
        check_bool("delay", self.delay)
        check_range("frame_hz", self.frame_hz, 0.1, 30.0)
        check_range("latency_s", self.latency_s, 0.0, 1.0)
        check_bool("wait_for_fresh", self.wait_for_fresh)


@dataclass(frozen=True)
class ActionTiming:
    """How long actions take and how the pose moves within one."""

    forward_s: float = 1.0  # forward move duration before the settle time [s] (thesis §7)
    turn_s: float = 0.75  # turn duration before the settle time [s] (thesis §7)
    settle_min_s: float = 0.25  # shortest settle time [s] (actions then take 1 to 3 s)
    settle_max_s: float = 2.0  # longest settle time [s]
    forward_motion_s: float = 1.0  # time the 0.5 m move takes within a forward action [s]
    yaw_rate_rad_s: float = 0.698  # yaw slew rate in turns [rad/s] (calibrated: yaw_rate_limit_rad_s)
    reset_s: float = 10.0  # time to fly back to the start between episodes [s]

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

    enabled: bool = False  # switch (off: the exact ray-cast camera at the emulator's resolution)
    noise: object = None  # a visrl.vision.noise.CameraNoise (None: visrl.vision.noise.preset(0.5))
    rule: str = "yuv"  # colour rule of the flights ("rgb" or "yuv")
    width: int = 160  # render width [px] (reduced for speed)
    height: int = 120  # render height [px]
    light_amplitude: float = 0.2  # extra illumination loss at the darkest time of day (0: constant light)
    light_period_s: float = 3600.0  # period of the light change [s]

    def __post_init__(self):
        check_bool("enabled", self.enabled)
        check_choice("rule", self.rule, ("rgb", "yuv"))
        check_int("width", self.width, min_value=6, max_value=1600)
        check_int("height", self.height, min_value=2, max_value=1200)
        check_range("light_amplitude", self.light_amplitude, 0.0, 0.9)
        check_range("light_period_s", self.light_period_s, 1.0, 1e6)
        if self.noise is not None and not isinstance(self.noise, CameraNoise):
            raise ValueError(f"noise must be a visrl.vision.noise.CameraNoise or None; got {self.noise!r}")

    def camera_noise(self) -> CameraNoise:
        return preset(0.5) if self.noise is None else self.noise


@dataclass(frozen=True)
class EmulatorParams:
    """Every part of the emulated flight (see the module docstring for the defaults' origin)."""

    heading: HeadingError = field(default_factory=HeadingError)  # heading error after turns
    position: PositionError = field(default_factory=PositionError)  # position error per forward move
    yaw_drift: YawDrift = field(default_factory=YawDrift)  # drift while yawing
    tether: TetherPull = field(default_factory=TetherPull)  # tether pull
    perception: Perception = field(default_factory=Perception)  # delayed perception and the wait-for-a-fresh-frame fix
    timing: ActionTiming = field(default_factory=ActionTiming)  # action durations and motion within an action
    camera: CameraModel = field(default_factory=CameraModel)  # camera noise model
    geofence_m: float = GEOFENCE_M  # the emulated autopilot keeps the drone this far inside the walls [m]

    def __post_init__(self):
        for f in fields(self):
            part = getattr(self, f.name)
            if f.default_factory is not MISSING and not isinstance(part, f.default_factory):
                raise ValueError(f"{f.name} must be a visrl.flight.params.{f.default_factory.__name__}; got {part!r}")
        check_range("geofence_m", self.geofence_m, 0.001, 0.5)

    @classmethod
    def ideal(cls) -> EmulatorParams:
        """Every part off: the emulator then behaves exactly like the simulated room."""
        return cls().with_parts(**dict.fromkeys(_SWITCHED + ("delay",), False))

    def with_parts(self, **switches: bool) -> EmulatorParams:
        """Copy with parts switched on/off by name: heading, position, yaw_drift, tether, camera
        (``enabled``), delay and wait_for_fresh (``perception``)."""
        out = self
        for name, on in switches.items():
            check_bool(name, on)
            check_choice("part", name, _SWITCHED + ("delay", "wait_for_fresh"))
            if name in _SWITCHED:
                out = replace(out, **{name: replace(getattr(out, name), enabled=on)})
            else:
                out = replace(out, perception=replace(out.perception, **{name: on}))
        return out

    def summary(self) -> dict:
        """Which parts are on (for tables and log names)."""
        p = self.perception
        return {n: getattr(self, n).enabled for n in _SWITCHED} | {
            "delay": p.delay,
            "wait_for_fresh": p.delay and p.wait_for_fresh,
        }


_SWITCHED = ("heading", "position", "yaw_drift", "tether", "camera")  # the parts with an ``enabled`` switch


def parts_table(params: EmulatorParams) -> pd.DataFrame:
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
