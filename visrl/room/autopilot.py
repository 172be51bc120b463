"""The absolute-position autopilot baseline of docs/method.md §7.3, and the agent's time in seconds.

The autopilot knows where it is (the thesis' motion-capture position) and ignores the camera.
It is a small continuous system integrated at a fixed rate: a PID on the horizontal position
error gives a velocity command limited to ``max_speed`` (the integral frozen while saturated:
anti-windup), the velocity follows it as a first-order lag with limited acceleration, and a
proportional yaw loop is rate-limited. The missions (:func:`mission_plan`) are the original
scripted flights.

The default limits (**reconstruction**, the thesis gives none (docs/method.md §7.3)) are the
agent's own motion rates, so the comparison measures the path and the per-step stops rather
than a faster vehicle: 0.5 m/s (a 0.5 m forward step takes 1.0 s) and 30 deg/s (a 22.5 deg
turn takes 0.75 s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np
import pandas as pd

from visrl.core.validation import check_choice, check_range

MISSIONS = ("one_goal", "two_goal")


@dataclass(frozen=True)
class AutopilotParams:  # the model of the module docstring
    kp: float = 1.0  # position loop proportional gain (1/s): velocity command per metre of error
    ki: float = 0.0  # position loop integral gain (1/s^2); frozen while the command saturates
    kd: float = 0.2  # position loop derivative gain (s), on the measured position (no derivative kick)
    max_speed: float = 0.5  # horizontal speed limit (m/s) (reconstruction: the agent's 0.5 m per 1.0 s forward step)
    max_accel: float = 1.0  # limit on the change of velocity (m/s^2) (reconstruction)
    velocity_tau: float = 0.3  # time constant (s) of the first-order velocity response (reconstruction)
    yaw_kp: float = 2.0  # yaw loop proportional gain (1/s)
    max_yaw_rate_deg: float = 30.0  # yaw-rate limit (deg/s) (reconstruction: the agent's 22.5 deg per 0.75 s turn)
    rate_hz: float = 50.0  # fixed integration and control rate (Hz)
    arrival_radius: float = 0.1  # a waypoint counts as reached within this distance (m)
    yaw_tolerance_deg: float = 2.0  # a yaw counts as done within this heading error (deg)
    hold_s: float = 2.0  # hold time at the two-goal mission's first waypoint (s)
    max_time_s: float = 600.0  # give up (ValueError) if the mission is not done by then: the gains cannot reach it

    def __post_init__(self):
        for f in fields(self):  # gains ki, kd and the hold may be 0; every other field is > 0
            check_range(f.name, getattr(self, f.name), 0.0, None, lo_open=f.name not in ("ki", "kd", "hold_s"))


@dataclass
class MissionResult:
    mission: str  # one of MISSIONS
    time_to_goal: float  # seconds from the start until the last waypoint is reached
    phase_times: dict[str, float]  # seconds at which each phase ended (yaw, each waypoint, hold)
    trajectory: pd.DataFrame = field(repr=False)  # one row per control step: t, x, y, vx, vy, yaw_deg, phase


def _wrap(angle: float) -> float:  # to (-pi, pi]
    return math.atan2(math.sin(angle), math.cos(angle))


def mission_plan(mission: str) -> list[tuple]:
    """The mission as phases: ("yaw", heading_deg), ("goto", x, y) or ("hold",) for ``AutopilotParams.hold_s``."""
    check_choice("mission", mission, MISSIONS)
    if mission == "one_goal":
        return [("yaw", 180.0), ("goto", 0.0, -2.3)]
    return [("goto", 2.8, -1.1), ("hold",), ("goto", -3.0, 1.4)]


def fly_mission(mission: str, params: AutopilotParams | None = None) -> MissionResult:
    """Fly one scripted mission with the continuous autopilot model, from rest at the tasks'
    fixed start (the room centre facing North)."""
    p = AutopilotParams() if params is None else params
    if not isinstance(p, AutopilotParams):
        raise ValueError(f"params must be an AutopilotParams or None; got {type(p).__name__}")
    dt = 1.0 / p.rate_hz
    max_steps = int(math.ceil(p.max_time_s * p.rate_hz))
    x = y = yaw = vx = vy = 0.0
    yaw_rate_max = math.radians(p.max_yaw_rate_deg)
    tol_yaw = math.radians(p.yaw_tolerance_deg)
    dv_max = p.max_accel * dt

    rows = [(0.0, x, y, vx, vy, math.degrees(yaw), "start")]
    phase_times: dict[str, float] = {}
    step = 0
    for k, phase in enumerate(mission_plan(mission)):
        kind = phase[0]
        label = f"{k}:{kind}" + (f"({phase[1]:g},{phase[2]:g})" if kind == "goto" else "")
        # position target: the waypoint, or while yawing or holding where the phase began
        tx, ty = (float(phase[1]), float(phase[2])) if kind == "goto" else (x, y)
        integ_x = integ_y = 0.0
        prev_x, prev_y = x, y
        t_phase = 0.0
        while True:
            # phase completion tests on the current state (before integrating further)
            if kind == "goto" and math.hypot(tx - x, ty - y) < p.arrival_radius:
                break
            if kind == "yaw" and abs(_wrap(math.radians(phase[1]) - yaw)) < tol_yaw:
                break
            if kind == "hold" and t_phase >= p.hold_s - 1e-12:
                break
            if step >= max_steps:
                raise ValueError(
                    f"params: mission {mission!r} not completed within max_time_s={p.max_time_s} s "
                    f"(phase {label}); the gains/limits cannot reach the goal"
                )
            # PID position loop -> velocity command, derivative on the measurement
            ex, ey = tx - x, ty - y
            dx, dy = (x - prev_x) / dt, (y - prev_y) / dt
            cx = p.kp * ex + p.ki * integ_x - p.kd * dx
            cy = p.kp * ey + p.ki * integ_y - p.kd * dy
            norm = math.hypot(cx, cy)
            saturated = norm > p.max_speed
            if saturated:
                cx, cy = cx * p.max_speed / norm, cy * p.max_speed / norm
            else:  # conditional integration: no windup while saturated
                integ_x += ex * dt
                integ_y += ey * dt
            # first-order velocity response with an acceleration limit
            ax, ay = (cx - vx) * (dt / p.velocity_tau), (cy - vy) * (dt / p.velocity_tau)
            dn = math.hypot(ax, ay)
            if dn > dv_max:
                ax, ay = ax * dv_max / dn, ay * dv_max / dn
            vx, vy = vx + ax, vy + ay
            prev_x, prev_y = x, y
            x, y = x + vx * dt, y + vy * dt
            # yaw loop (only the yaw phase commands a new heading; otherwise hold it)
            if kind == "yaw":
                err = _wrap(math.radians(phase[1]) - yaw)
                r = max(-yaw_rate_max, min(yaw_rate_max, p.yaw_kp * err))
                yaw = _wrap(yaw + r * dt)
            step += 1
            t_phase += dt
            rows.append((step * dt, x, y, vx, vy, math.degrees(yaw), label))
        phase_times[label] = step * dt
    traj = pd.DataFrame(rows, columns=["t", "x", "y", "vx", "vy", "yaw_deg", "phase"])
    return MissionResult(mission=mission, time_to_goal=step * dt, phase_times=phase_times, trajectory=traj)


@dataclass(frozen=True)
class StepDurations:
    """Seconds per agent step (docs/method.md §3.6): the original flight plan's waits, plus
    ``settle_s``, and at least ``min_step_s``: thesis ch. 2 §V.A.1, "the designed agent takes
    at least 1 second for each step". :meth:`motion_only` is the earlier reading (no floor)."""

    forward_s: float = 1.0  # duration of a forward move (s)
    turn_s: float = 0.75  # duration of a 22.5 deg turn, also each option step (s)
    settle_s: float = 0.0  # extra settle time per step (s); the real system took 1-3 s per action
    min_step_s: float = 1.0  # no step takes less (s)

    def __post_init__(self):
        for f in fields(self):
            check_range(f.name, getattr(self, f.name), 0.0, None)

    @classmethod
    def motion_only(cls, **changes) -> StepDurations:
        """A step costs its commanded motion (+ ``settle_s``) only: the reading before issue 20."""
        return cls(min_step_s=0.0, **changes)


def agent_time(n_forward, n_turn, durations: StepDurations | None = None) -> np.ndarray | float:
    """The trained agent's seconds (docs/method.md §3.6) for ``n_forward`` forward moves and
    ``n_turn`` turns or option steps (counts, or arrays of them): a float for scalars, else an array."""
    d = StepDurations() if durations is None else durations
    if not isinstance(d, StepDurations):
        raise ValueError(f"durations must be a StepDurations or None; got {type(d).__name__}")
    for name, v in (("n_forward", n_forward), ("n_turn", n_turn)):
        if not np.issubdtype(np.asarray(v).dtype, np.integer) or np.any(np.asarray(v) < 0):
            raise ValueError(f"{name} must be a non-negative integer count (or array of them); got {v!r}")
    forward_s, turn_s = (max(base + d.settle_s, d.min_step_s) for base in (d.forward_s, d.turn_s))
    t = np.asarray(np.asarray(n_forward) * forward_s + np.asarray(n_turn) * turn_s, dtype=float)
    return float(t) if t.ndim == 0 else t


def episode_times(trajectories: pd.DataFrame, durations: StepDurations | None = None) -> pd.DataFrame:
    """Per (condition, run, episode) of the engine's ``result.trajectories``: steps, n_forward, n_turn,
    time_s (step 0, the start pose with action -1, takes no time)."""
    need = {"condition", "run", "episode", "action"}
    if trajectories is None or not need <= set(trajectories.columns):
        raise ValueError(f"trajectories must be a DataFrame with the columns {sorted(need)} (engine trajectories)")
    a = trajectories["action"].to_numpy()
    if np.any((a < -1) | (a > 3)):
        raise ValueError("trajectories: action must be -1 (start pose) or 0..3")
    t = trajectories.assign(fwd=a == 0, trn=(a >= 1) & (a <= 3))
    out = (
        t.groupby(["condition", "run", "episode"], sort=True)
        .agg(n_forward=("fwd", "sum"), n_turn=("trn", "sum"))
        .reset_index()
    )
    out["steps"] = out["n_forward"] + out["n_turn"]
    out["time_s"] = agent_time(out["n_forward"].to_numpy(), out["n_turn"].to_numpy(), durations)
    return out
