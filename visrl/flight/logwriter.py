"""Write the emulated drone's telemetry and the agent's records as MAVLink 2 tlogs (docs/method.md §11).

A ``.tlog`` is a sequence of records, each an 8-byte big-endian microsecond Unix timestamp and
one raw MAVLink packet; pymavlink writes no timestamps, so :class:`FlightLogWriter` builds each
packet with pymavlink's MAVLink 2 dialect and writes the records itself. The autopilot
(component 1) sends HEARTBEAT at 1 Hz, ATTITUDE and LOCAL_POSITION_NED; the onboard computer
(component 191) the agent's records: NAMED_VALUE_INT ``episode`` (at episode start), ``step``,
``action``, ``state`` (the state acted on), NAMED_VALUE_FLOAT ``reward``, and STATUSTEXT
``ep 3 start`` / ``ep 3 end steps 41 return -512.5 success 1``.
"""

from __future__ import annotations

import math
import os
import struct
from pathlib import Path

import numpy as np

from visrl.core.io import atomic_path
from visrl.core.validation import check_range
from visrl.flight.logformats import mavlink2

AUTOPILOT_COMPONENT = 1  # MAV_COMP_ID_AUTOPILOT1: the emulated flight controller's telemetry
AGENT_COMPONENT = 191  # MAV_COMP_ID_ONBOARD_COMPUTER: the learning agent's records
START_UNIX_US = 1_767_225_600_000_000  # 2026-01-01T00:00:00Z: a fixed start keeps generated logs byte-identical


def _boot_ms(t: float) -> int:
    return int(round(t * 1000.0)) & 0xFFFFFFFF


class FlightLogWriter:
    """Collect one flight's telemetry and agent records (in any order, times in seconds since the
    flight's start), then write them as a MAVLink 2 tlog, sorted by time, atomically.
    ``armed_from_s``: from then on the heartbeats carry the armed flag, so that a log can show its arming."""

    def __init__(self, path: str | os.PathLike, *, armed_from_s: float = 0.0) -> None:
        self.path = Path(path)
        self.armed_from_us = int(round(check_range("armed_from_s", armed_from_s, 0.0, 1e6) * 1e6))
        self._records: list[tuple[int, int, object]] = []  # (t_us, component, message)
        self._t_end_us = 0
        self._closed = False

    def _add(self, t: float, component: int, msg: object) -> None:
        if self._closed:
            raise ValueError(f"flight log {self.path} is already closed")
        if not (math.isfinite(t) and t >= 0.0):
            raise ValueError(f"t must be a finite time >= 0 s since the flight's start; got {t!r}")
        us = int(round(t * 1e6))
        self._t_end_us = max(self._t_end_us, us)
        self._records.append((us, component, msg))

    def telemetry(
        self, t, x, y, z, roll, pitch, yaw, vx=0.0, vy=0.0, vz=0.0, rollspeed=0.0, pitchspeed=0.0, yawspeed=0.0
    ) -> None:
        """Add ATTITUDE + LOCAL_POSITION_NED samples (scalars or equal-length arrays; local NED metres, radians)."""
        values = (t, x, y, z, roll, pitch, yaw, vx, vy, vz, rollspeed, pitchspeed, yawspeed)
        cols = np.broadcast_arrays(*(np.atleast_1d(np.asarray(v, dtype=float)) for v in values))
        if not all(np.all(np.isfinite(c)) for c in cols):
            raise ValueError("telemetry values must be finite")
        for row in zip(*(c.tolist() for c in cols)):
            ti, xi, yi, zi, ro, pi, ya, vxi, vyi, vzi, rs, ps, ys = row
            ms = _boot_ms(ti)
            self._add(ti, AUTOPILOT_COMPONENT, mavlink2.MAVLink_attitude_message(ms, ro, pi, ya, rs, ps, ys))
            self._add(
                ti, AUTOPILOT_COMPONENT, mavlink2.MAVLink_local_position_ned_message(ms, xi, yi, zi, vxi, vyi, vzi)
            )

    def named_int(self, t: float, name: str, value: int) -> None:
        self._named(t, name, int(value), mavlink2.MAVLink_named_value_int_message)

    def _named(self, t: float, name: str, value, message) -> None:
        raw = name.encode("ascii")
        if not 1 <= len(raw) <= 10:
            raise ValueError(f"name must be 1 to 10 ASCII characters (MAVLink char[10]); got {name!r}")
        self._add(t, AGENT_COMPONENT, message(_boot_ms(t), raw, value))

    def status(self, t: float, text: str, severity: int = mavlink2.MAV_SEVERITY_INFO) -> None:
        raw = text.encode("ascii")
        if len(raw) > 50:
            raise ValueError(f"text must be at most 50 ASCII characters (STATUSTEXT); got {text!r}")
        self._add(t, AGENT_COMPONENT, mavlink2.MAVLink_statustext_message(severity, raw, 0, 0))

    def episode_start(self, t: float, episode: int) -> None:
        self.status(t, f"ep {int(episode)} start")
        self.named_int(t, "episode", episode)

    def step(self, t: float, step: int, action: int, state: int, reward: float) -> None:
        self.named_int(t, "step", step)
        self.named_int(t, "action", action)
        self.named_int(t, "state", state)
        self._named(t, "reward", float(reward), mavlink2.MAVLink_named_value_float_message)

    def episode_end(self, t: float, episode: int, steps: int, ret: float, success: bool) -> None:
        self.status(t, f"ep {int(episode)} end steps {int(steps)} return {float(ret):.1f} success {int(bool(success))}")

    def close(self) -> Path:
        """Add the 1 Hz heartbeats, write the tlog sorted by time, atomically; return its path."""
        if self._closed:
            return self.path
        armed, guided = mavlink2.MAV_MODE_FLAG_SAFETY_ARMED, mavlink2.MAV_MODE_FLAG_GUIDED_ENABLED
        vehicle = (mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_GENERIC)
        for t_us in range(0, self._t_end_us + 1, 1_000_000):  # 1 Hz
            mode = guided | (armed if t_us >= self.armed_from_us else 0)
            hb = mavlink2.MAVLink_heartbeat_message(*vehicle, mode, 0, mavlink2.MAV_STATE_ACTIVE, 3)
            self._records.append((t_us, AUTOPILOT_COMPONENT, hb))
        order = sorted(range(len(self._records)), key=lambda i: self._records[i][0])
        with atomic_path(self.path) as tmp, open(tmp, "wb") as fh:
            links = {
                comp: mavlink2.MAVLink(fh, srcSystem=1, srcComponent=comp)
                for comp in (AUTOPILOT_COMPONENT, AGENT_COMPONENT)
            }
            for i in order:
                t_us, comp, msg = self._records[i]
                fh.write(struct.pack(">Q", START_UNIX_US + t_us))
                links[comp].send(msg)
        self.path.chmod(0o644)  # the temp file was private; a finished log is an ordinary file
        self._closed = True
        self._records = []
        return self.path


def write_flight_logs(
    writers: list[FlightLogWriter], seg_rows, ends, returns: np.ndarray, clock: np.ndarray, telemetry_hz: float
) -> list[Path]:
    """Close one writer per run after adding its telemetry, sampled from the flown segments (``seg_rows``:
    runs, segments (k, 7), yaw changes (k,) per start and step, as the emulated drones keep them), and its
    episode ends (``ends``: run, time, episode, steps, success) with their ``returns``."""
    runs_all, segs, dpsis = (np.concatenate(col) for col in zip(*seg_rows))
    for i, w in enumerate(writers):
        sel = runs_all == i
        sg, dp = segs[sel], dpsis[sel]
        order = np.argsort(sg[:, 0], kind="stable")
        sg, dp = sg[order], dp[order]
        t_end = float(clock[i])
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
        north, east, vn, ve = y, x, vy, vx  # room (x East, y North) -> local NED (north, east)
        w.telemetry(t, north, east, -1.0, 0.0, 0.0, psi, vn, ve, 0.0, 0.0, 0.0, rate)  # 1 m above the floor
    for i, t, e, n_steps, success in ends:
        writers[i].episode_end(t, e, n_steps, float(returns[i, e - 1]), success)
    return [w.close() for w in writers]
