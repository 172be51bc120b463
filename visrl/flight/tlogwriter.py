"""Write the emulated drone's telemetry and the agent's records as a MAVLink 2 tlog (docs/method.md §11).

A ``.tlog`` is a sequence of records, each an 8-byte big-endian microsecond Unix timestamp
followed by one raw MAVLink packet. pymavlink writes no timestamps itself, so
:class:`FlightLogWriter` builds every packet with pymavlink's MAVLink 2 dialect object and writes
the records itself, atomically (temp file + rename):

- autopilot component (id 1): HEARTBEAT at 1 Hz, ATTITUDE and LOCAL_POSITION_NED at the
  steady telemetry rate the caller samples the trajectory at;
- onboard computer (component 191, MAV_COMP_ID_ONBOARD_COMPUTER), the agent's own records:
  NAMED_VALUE_INT ``episode`` (at episode start) and ``step``, ``action``, ``state`` (one
  per step, in that order), NAMED_VALUE_FLOAT ``reward`` (one per step), and a STATUSTEXT
  at episode start and end (``ep 3 start`` / ``ep 3 end steps 41 return -512.5 success 1``).
  Names are at most 10 characters (the field is char[10]).

Per step, ``state`` is the state index the agent acted on and ``reward`` what it received.
:func:`visrl.flight.flightlog.read_log` reads such a log back.
"""

from __future__ import annotations

import math
import os
import struct
from pathlib import Path

import numpy as np

from visrl.core.io import atomic_path
from visrl.core.validation import check_int, check_range
from visrl.flight.logformats import mavlink2

AUTOPILOT_COMPONENT = 1
"""MAV_COMP_ID_AUTOPILOT1: the emulated flight controller's telemetry."""
AGENT_COMPONENT = 191
"""MAV_COMP_ID_ONBOARD_COMPUTER: the learning agent's records."""
AGENT_INT_NAMES = ("episode", "step", "action", "state")
AGENT_FLOAT_NAMES = ("reward",)


def _name_bytes(name: str) -> bytes:
    raw = name.encode("ascii")
    if not 1 <= len(raw) <= 10:
        raise ValueError(f"name must be 1 to 10 ASCII characters (MAVLink char[10]); got {name!r}")
    return raw


class FlightLogWriter:
    """Collect one flight's telemetry and agent records, then write a MAVLink 2 tlog.

    Records can be added in any order; :meth:`close` sorts them by time (stable, so records
    with equal times keep their order), numbers each component's packets in sequence and
    writes the file atomically. Times are seconds since the flight's start.

    Parameters
    ----------
    path:
        The ``.tlog`` to write.
    start_unix_s:
        Unix time of the flight's start (the record timestamps are ``start + t``); a fixed
        default keeps generated logs byte-identical from run to run.
    system_id:
        MAVLink system id of the vehicle.
    heartbeat_hz:
        Autopilot HEARTBEAT rate over the flight's span.
    armed_from_s:
        Time [s] from which the heartbeats carry the armed flag (before it: disarmed, on the
        ground), so that a log can show its arming.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        *,
        start_unix_s: float = 1_767_225_600.0,  # 2026-01-01T00:00:00Z
        system_id: int = 1,
        heartbeat_hz: float = 1.0,
        armed_from_s: float = 0.0,
    ) -> None:
        self.path = Path(path)
        self.start_us = int(round(check_range("start_unix_s", start_unix_s, 0.0, 4.0e9) * 1e6))
        self.system_id = check_int("system_id", system_id, 1, 255)
        self.heartbeat_hz = check_range("heartbeat_hz", heartbeat_hz, 0.0, 100.0, lo_open=True)
        self.armed_from_us = int(round(check_range("armed_from_s", armed_from_s, 0.0, 1e6) * 1e6))
        self._records: list[tuple[int, int, object]] = []  # (t_us, component, message)
        self._t_end_us = 0
        self._closed = False

    # -- helpers ------------------------------------------------------------------------
    def _t_us(self, t: float) -> int:
        if not (math.isfinite(t) and t >= 0.0):
            raise ValueError(f"t must be a finite time >= 0 s since the flight's start; got {t!r}")
        us = int(round(t * 1e6))
        self._t_end_us = max(self._t_end_us, us)
        return us

    def _add(self, t: float, component: int, msg: object) -> None:
        if self._closed:
            raise ValueError(f"flight log {self.path} is already closed")
        self._records.append((self._t_us(t), component, msg))

    @staticmethod
    def _boot_ms(t: float) -> int:
        return int(round(t * 1000.0)) & 0xFFFFFFFF

    # -- telemetry ----------------------------------------------------------------------
    def telemetry(
        self,
        t,
        x,
        y,
        z,
        roll,
        pitch,
        yaw,
        vx=0.0,
        vy=0.0,
        vz=0.0,
        rollspeed=0.0,
        pitchspeed=0.0,
        yawspeed=0.0,
    ) -> None:
        """Add ATTITUDE + LOCAL_POSITION_NED samples (scalars or equal-length arrays).

        Positions in local NED metres (x north, y east, z down), angles in radians.
        """
        cols = np.broadcast_arrays(
            *(
                np.atleast_1d(np.asarray(v, dtype=float))
                for v in (t, x, y, z, roll, pitch, yaw, vx, vy, vz, rollspeed, pitchspeed, yawspeed)
            )
        )
        if not all(np.all(np.isfinite(c)) for c in cols):
            raise ValueError("telemetry values must be finite")
        for row in zip(*(c.tolist() for c in cols)):
            ti, xi, yi, zi, ro, pi, ya, vxi, vyi, vzi, rs, ps, ys = row
            ms = self._boot_ms(ti)
            self._add(ti, AUTOPILOT_COMPONENT, mavlink2.MAVLink_attitude_message(ms, ro, pi, ya, rs, ps, ys))
            self._add(
                ti, AUTOPILOT_COMPONENT, mavlink2.MAVLink_local_position_ned_message(ms, xi, yi, zi, vxi, vyi, vzi)
            )

    # -- agent records ------------------------------------------------------------------
    def named_int(self, t: float, name: str, value: int) -> None:
        """NAMED_VALUE_INT from the onboard computer."""
        self._add(
            t,
            AGENT_COMPONENT,
            mavlink2.MAVLink_named_value_int_message(self._boot_ms(t), _name_bytes(name), int(value)),
        )

    def named_float(self, t: float, name: str, value: float) -> None:
        """NAMED_VALUE_FLOAT from the onboard computer."""
        self._add(
            t,
            AGENT_COMPONENT,
            mavlink2.MAVLink_named_value_float_message(self._boot_ms(t), _name_bytes(name), float(value)),
        )

    def status(self, t: float, text: str, severity: int = mavlink2.MAV_SEVERITY_INFO) -> None:
        """STATUSTEXT (at most 50 characters) from the onboard computer."""
        raw = text.encode("ascii")
        if len(raw) > 50:
            raise ValueError(f"text must be at most 50 ASCII characters (STATUSTEXT); got {text!r}")
        self._add(t, AGENT_COMPONENT, mavlink2.MAVLink_statustext_message(severity, raw, 0, 0))

    def episode_start(self, t: float, episode: int) -> None:
        """STATUSTEXT ``ep N start`` and NAMED_VALUE_INT ``episode``."""
        self.status(t, f"ep {int(episode)} start")
        self.named_int(t, "episode", episode)

    def step(self, t: float, step: int, action: int, state: int, reward: float) -> None:
        """One agent step: NAMED_VALUE_INT step, action, state and NAMED_VALUE_FLOAT reward."""
        self.named_int(t, "step", step)
        self.named_int(t, "action", action)
        self.named_int(t, "state", state)
        self.named_float(t, "reward", reward)

    def episode_end(self, t: float, episode: int, steps: int, ret: float, success: bool) -> None:
        """STATUSTEXT ``ep N end steps S return R success 0|1``."""
        self.status(t, f"ep {int(episode)} end steps {int(steps)} return {float(ret):.1f} success {int(bool(success))}")

    # -- output -------------------------------------------------------------------------
    def close(self) -> Path:
        """Add the 1 Hz heartbeats, sort by time and write the tlog atomically; return its path."""
        if self._closed:
            return self.path
        period_us = int(round(1e6 / self.heartbeat_hz))
        for t_us in range(0, self._t_end_us + 1, period_us):
            hb = mavlink2.MAVLink_heartbeat_message(
                mavlink2.MAV_TYPE_QUADROTOR,
                mavlink2.MAV_AUTOPILOT_GENERIC,
                (mavlink2.MAV_MODE_FLAG_SAFETY_ARMED if t_us >= self.armed_from_us else 0)
                | mavlink2.MAV_MODE_FLAG_GUIDED_ENABLED,
                0,
                mavlink2.MAV_STATE_ACTIVE,
                3,
            )
            self._records.append((t_us, AUTOPILOT_COMPONENT, hb))
        order = sorted(range(len(self._records)), key=lambda i: self._records[i][0])
        with atomic_path(self.path) as tmp, open(tmp, "wb") as fh:
            links = {
                comp: mavlink2.MAVLink(fh, srcSystem=self.system_id, srcComponent=comp)
                for comp in (AUTOPILOT_COMPONENT, AGENT_COMPONENT)
            }
            for i in order:
                t_us, comp, msg = self._records[i]
                fh.write(struct.pack(">Q", self.start_us + t_us))
                links[comp].send(msg)
        self.path.chmod(0o644)  # the temp file was private; a finished log is an ordinary file
        self._closed = True
        self._records = []
        return self.path

    def __enter__(self) -> FlightLogWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
