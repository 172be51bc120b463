"""The parameters of the emulated flight: every way a real drone differs from the simulated room.

Each difference the thesis names (ch. 2 §V, §7.1) is a switchable part, a frozen dataclass whose
docstring quotes the sentence it rests on and whose sizes name their source: the text, physics, or
the real third-party logs (docs/method.md §10.2). A part whose size has no source is off by default.
With :meth:`EmulatorParams.ideal` (every part off) the emulated drones reproduce :mod:`visrl.room.engine`.
"""

from __future__ import annotations

from dataclasses import MISSING, dataclass, field, fields, replace
from typing import ClassVar

import pandas as pd

from visrl.core.validation import check_bool, check_choice, check_int, check_range
from visrl.room.rules import YAW_DRIFT_M, YAW_DRIFT_SIGMA_M
from visrl.scene.tasks import GEOFENCE_M
from visrl.vision.noise import CameraNoise, preset

#: the settled yaw error of the real logs' commanded turns (calibration ``yaw_settled_error_rad``):
#: the heading error after turns and the start heading's spread
YAW_SETTLED_ERROR_RAD = 0.0817


@dataclass(frozen=True)
class _Part:
    """A switchable part: its bool fields are checked as such, each float field against its
    ``_RANGES`` entry, else [0, 0.5] (the m or rad of a drift, an error or a spread)."""

    _RANGES: ClassVar[dict[str, tuple[float, float]]] = {}

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if f.type == "bool":
                check_bool(f.name, value)
            else:
                check_range(f.name, value, *self._RANGES.get(f.name, (0.0, 0.5)))


@dataclass(frozen=True)
class HeadingError(_Part):
    """Heading error after turns (the yaw loop settles near, not on, the commanded heading).

    thesis ch. 2 §V.B: "The noise in the flight introduces variance in the result of the state
    transitions, which gets reflected in the Q-values." Size: the real logs' settled yaw error."""

    enabled: bool = True
    sigma_rad: float = YAW_SETTLED_ERROR_RAD  # std of the settled error [rad] (calibrated: yaw_settled_error_rad)
    # False: each turn's error is about the commanded heading (setpoint-based autopilot);
    # True: errors add up turn after turn (turns relative to the measured heading)
    accumulate: bool = False


@dataclass(frozen=True)
class PositionError(_Part):
    """Position error per forward move (thesis ch. 2 §V.B: "Besides the noisy motion, ..."; size:
    the real logs' hold jitter and hold drift over one move)."""

    enabled: bool = True
    sigma_m: float = 0.095  # std per axis [m] of where a forward move ends (calibrated: hold jitter + drift)


@dataclass(frozen=True)
class YawDrift(_Part):
    """Drift while yawing, untethered: each turn moves the drone sideways, outwards of the turn.

    thesis ch. 2 §V.B: "The inherently unstable yawing motion of quadcopters [...] contributes to
    the drift of quadcopter while it yaws, which results in the aforementioned loops." Size: the
    real (untethered) logs' hold drift over one turn; :class:`TetherDrift` adds the tether's share."""

    enabled: bool = True
    drift_m: float = YAW_DRIFT_M  # mean sideways displacement per 22.5 deg turn [m] (calibrated: hold drift x 0.75 s)
    sigma_m: float = YAW_DRIFT_SIGMA_M  # std of the displacement [m] (calibrated: hold jitter)


@dataclass(frozen=True)
class TetherDrift(_Part):
    """The power tether's share of the drift while yawing: each turn moves the drone a further
    ``drift_m`` outwards, on top of :class:`YawDrift` (calibrated on untethered drones).

    thesis ch. 2 §V.B: "The inherently unstable yawing motion of quadcopters and the introduced
    forces by the power tether contributes to the drift of quadcopter while it yaws", "The simulated
    quadcopter also has these loops, but their diameter is smaller"; ch. 2 §VI names "the greater
    drift of the quadcopter position while yawing in real life" a cause of the reality gap. The
    simulated room drifts by the untethered part (docs/method.md §3.5), so the real drift is greater
    only by this share: on by default. Its size: as much as the untethered drift, the two causes
    named together and neither ranked (the text's reading; no log or physics gives the tether's
    force). ``enabled=False`` is the reading before issue 20 (real drift = simulated drift)."""

    enabled: bool = True
    drift_m: float = YAW_DRIFT_M  # extra outward displacement per 22.5 deg turn [m] (= the untethered mean drift)


@dataclass(frozen=True)
class FrameClock(_Part):
    """Vision frames on their own clock, with a random phase per run.

    thesis ch. 2 §V.A.3: "The computer vision module operates at a frequency of about 1 Hz in the
    real-life implementation." Off: a frame at any instant (the simulation's renderer). The
    latency from capture to a usable state has no source (0: ready when captured; one period,
    ``1 / frame_hz``, is the reading that the module needs its whole cycle per frame)."""

    enabled: bool = True
    frame_hz: float = 1.0  # frame rate of the vision [Hz] ("about 1 Hz")
    latency_s: float = 0.0  # capture to usable state [s] (no source)
    _RANGES = {"frame_hz": (0.1, 30.0), "latency_s": (0.0, 1.0)}


@dataclass(frozen=True)
class StaleFrames(_Part):
    """The state after an action is the latest ready frame, which may predate the action's end.

    thesis ch. 2 §V.A.3: "There is a chance for the agent to use an image frame from before an
    action is over to estimate its vision state after the action is taken." Off: the agent waits
    for a frame captured after the action ended (the simulation's "grabs a frame from FlightGear
    only after performing an action"; with :class:`FrameClock` on, the fix the thesis proposes
    but never tried). No size: how often it happens follows from the frame clock and the timing."""

    enabled: bool = True


@dataclass(frozen=True)
class ActionTiming(_Part):
    """How long actions take and how the pose moves within one.

    thesis ch. 2 §V.A.3: "The total time to perform one action is between 1 to 3 seconds." The
    flight plan's durations (forward 1.0 s, turn 0.75 s) plus a settle time uniform in
    [0.25, 2.0] s keep every action within 1 to 3 s. Off: no settle time."""

    enabled: bool = True  # the settle time
    forward_s: float = 1.0  # forward move duration before the settle time [s] (flight plan)
    turn_s: float = 0.75  # turn duration before the settle time [s] (flight plan)
    settle_min_s: float = 0.25  # shortest settle time [s] (actions then take 1 to 3 s)
    settle_max_s: float = 2.0  # longest settle time [s]
    forward_motion_s: float = 1.0  # time the 0.5 m move takes within a forward action [s]
    yaw_rate_rad_s: float = 0.698  # yaw slew rate in turns [rad/s] (calibrated: yaw_rate_limit_rad_s)
    reset_s: float = 10.0  # time to fly back to the start between episodes [s] (no source; flight time only)
    _RANGES = (
        dict.fromkeys(("forward_s", "turn_s"), (0.1, 10.0))
        | dict.fromkeys(("settle_min_s", "settle_max_s", "forward_motion_s"), (0.0, 10.0))
        | {"yaw_rate_rad_s": (0.05, 10.0), "reset_s": (0.0, 600.0)}
    )

    def __post_init__(self):
        super().__post_init__()
        check_range("settle_max_s", self.settle_max_s, self.settle_min_s, 10.0)
        check_range("forward_motion_s", self.forward_motion_s, 0.0, self.forward_s)


@dataclass(frozen=True)
class StartPose(_Part):
    """Each episode starts where the autopilot brought the drone back to, not exactly at the start.

    thesis ch. 2 §V.B: "Further, there are inconsistencies in the initialization of the quadcopter
    and on the accuracy of the motion sensing system." The drone hovers at the start waypoint
    (hold jitter of the real logs) after turning to the start heading (the settled error of their
    commanded turns)."""

    enabled: bool = True
    sigma_m: float = YAW_DRIFT_SIGMA_M  # std per axis [m] of the start position (calibrated: hold_jitter_m)
    sigma_rad: float = YAW_SETTLED_ERROR_RAD  # std [rad] of the start heading (calibrated: yaw_settled_error_rad)


@dataclass(frozen=True)
class MocapCalibration(_Part):
    """The motion capture's frame is offset and rotated from the room by a calibration error drawn
    once per run (per session): the autopilot flies the commanded moves and keeps the virtual walls
    in that frame, and the camera sees the real markers from the true pose.

    thesis ch. 2 §V.B: "Small variations in the initialization and calibration of the motion
    sensing system make the motion of the real quadcopter different from the simulated
    quadcopter." Neither the thesis nor the real logs (GPS-held vehicles) give the size: off by
    default; switched on, 0.01 m per axis and 1 deg (no source)."""

    enabled: bool = False
    offset_m: float = 0.01  # std per axis [m] of the frame's offset (no source)
    rotation_rad: float = 0.0175  # std [rad] of the frame's rotation about the room's origin (no source)


@dataclass(frozen=True)
class CameraModel:  # noisy camera: a reduced-resolution pybullet render through a CameraNoise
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
class EmulatorParams:  # every part of the emulated flight (docs/method.md §10.1)
    heading: HeadingError = field(default_factory=HeadingError)
    position: PositionError = field(default_factory=PositionError)
    yaw_drift: YawDrift = field(default_factory=YawDrift)
    tether: TetherDrift = field(default_factory=TetherDrift)
    frame_clock: FrameClock = field(default_factory=FrameClock)
    stale_frames: StaleFrames = field(default_factory=StaleFrames)
    timing: ActionTiming = field(default_factory=ActionTiming)
    start_pose: StartPose = field(default_factory=StartPose)
    mocap: MocapCalibration = field(default_factory=MocapCalibration)
    camera: CameraModel = field(default_factory=CameraModel)
    geofence_m: float = GEOFENCE_M  # the emulated autopilot keeps the drone this far inside the walls [m]

    def __post_init__(self):
        for f in fields(self):
            part = getattr(self, f.name)
            if f.default_factory is not MISSING and not isinstance(part, f.default_factory):
                raise ValueError(f"{f.name} must be a visrl.flight.params.{f.default_factory.__name__}; got {part!r}")
        check_range("geofence_m", self.geofence_m, 0.001, 0.5)

    @classmethod
    def ideal(cls) -> EmulatorParams:  # every part off: exactly the simulated room
        return cls().with_parts(**dict.fromkeys(PARTS, False))

    def with_parts(self, **switches: bool) -> EmulatorParams:  # parts switched on/off by name
        out = self
        for name, on in switches.items():
            check_bool(name, on)
            check_choice("part", name, PARTS)
            out = replace(out, **{name: replace(getattr(out, name), enabled=on)})
        return out

    def summary(self) -> dict:  # which parts are on
        return {n: getattr(self, n).enabled for n in PARTS}


PARTS = tuple(f.name for f in fields(EmulatorParams) if f.name != "geofence_m")  # each with an `enabled` field


def scaled_parts(scale: float) -> dict[str, dict]:
    """Emulator part (notebook 07's names) -> the :class:`EmulatorParams` fields of that part alone
    at ``scale`` (> 0) times its default size (each capped), switched on; delayed perception (frame
    clock, stale frames and the action timing they interact with) scales its latency (capped at
    1 s) and divides the frame rate by the scale (1 Hz at 1x)."""
    d = EmulatorParams()

    def up(value: float, cap: float = 0.5) -> float:
        return min(cap, value * scale)

    f, s, m = d.frame_clock, d.start_pose, d.mocap
    return {
        "heading error": {"heading": HeadingError(sigma_rad=up(d.heading.sigma_rad))},
        "position error": {"position": PositionError(sigma_m=up(d.position.sigma_m))},
        "yaw drift": {"yaw_drift": YawDrift(drift_m=up(d.yaw_drift.drift_m), sigma_m=up(d.yaw_drift.sigma_m))},
        "delayed perception": {
            "frame_clock": FrameClock(frame_hz=max(0.1, f.frame_hz / scale), latency_s=up(f.latency_s, 1.0)),
            "stale_frames": StaleFrames(),
            "timing": d.timing,
        },
        "tether while yawing": {"tether": TetherDrift(enabled=True, drift_m=up(d.tether.drift_m))},
        "start pose": {"start_pose": StartPose(sigma_m=up(s.sigma_m), sigma_rad=up(s.sigma_rad))},
        "motion capture calibration": {
            "mocap": MocapCalibration(enabled=True, offset_m=up(m.offset_m), rotation_rad=up(m.rotation_rad))
        },
    }


def parts_table(params: EmulatorParams) -> pd.DataFrame:  # (part, parameter, value) rows for notebook 06
    rows = [(n, g.name, getattr(getattr(params, n), g.name)) for n in PARTS for g in fields(getattr(params, n))]
    return pd.DataFrame(rows + [("emulator", "geofence_m", params.geofence_m)], columns=["part", "parameter", "value"])
