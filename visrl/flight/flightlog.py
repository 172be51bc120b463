"""MAVLink 2 flight logs: write the emulated drone's telemetry, read any tlog or DataFlash log.

Writing (SPEC section 7). A ``.tlog`` is a sequence of records, each an 8-byte big-endian
microsecond Unix timestamp followed by one raw MAVLink packet. pymavlink writes no
timestamps itself, so :class:`FlightLogWriter` builds every packet with pymavlink's
MAVLink 2 dialect object and writes the records itself, atomically (temp file + rename):

- autopilot component (id 1): HEARTBEAT at 1 Hz, ATTITUDE and LOCAL_POSITION_NED at the
  steady telemetry rate the caller samples the trajectory at;
- onboard computer (component 191, MAV_COMP_ID_ONBOARD_COMPUTER), the agent's own records:
  NAMED_VALUE_INT ``episode`` (at episode start) and ``step``, ``action``, ``state`` (one
  per step, in that order), NAMED_VALUE_FLOAT ``reward`` (one per step), and a STATUSTEXT
  at episode start and end (``ep 3 start`` / ``ep 3 end steps 41 return -512.5 success 1``).
  Names are at most 10 characters (the field is char[10]).

Per step, ``state`` is the state index the agent acted on and ``reward`` what it received.

Reading. :func:`read_log` opens a MAVLink telemetry log or an ArduPilot DataFlash log
(binary ``.bin`` or text) with ``pymavlink.mavutil`` (format sniffed from the content, not
the extension) and returns a :class:`FlightLog` with

- ``trajectory()``: time [s], x, y, z [m, local NED: x north, y east, z down], roll, pitch,
  yaw [rad, yaw in (-pi, pi], clockwise from north];
- ``steps()``: episode, step, action, state, reward, time (agent records required);
- ``episodes()``: episode, steps, return (plus success/start/end when the STATUSTEXT
  records are present);
- ``messages(type)``: any message type as a frame (used by :mod:`visrl.flight.calibration`);
- ``stats``: messages read, BAD_DATA packets skipped, a note when the tail was unreadable.

Times: tlog rows use the record timestamps (Unix seconds); DataFlash rows use the log's
``TimeUS`` boot clock (its message timestamps can be stretched by late GPS records).
Position sources, in order: LOCAL_POSITION_NED, else GLOBAL_POSITION_INT with a fix
(flat-earth local frame around the first fix); DataFlash EKF1/NKF1/XKF1 (PN, PE, PD), else
POS. Attitude: ATTITUDE (tlog) / ATT (DataFlash, degrees converted), matched to each
position sample by nearest time.

Bad input never surfaces as a traceback from inside pymavlink: a missing, empty or
unreadable file, a file with no MAVLink or DataFlash content, a log without position
messages or a step frame asked of a log without agent records raise :class:`FlightLogError`
(a ``ValueError``) naming the file and what is missing; corrupt packets inside a readable
log are skipped and counted (``stats.bad_data``), an unreadable tail is noted in
``stats.truncated``.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import re
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

# pymavlink picks its parser from MAVLINK20 when the dialect is loaded; a MAVLink 2 parser
# also reads MAVLink 1 packets, so every log parses with it (pymavlink itself flips this
# variable when it meets a MAVLink 2 packet first).
os.environ.setdefault("MAVLINK20", "1")
from pymavlink import DFReader, mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

from visrl.core.io import atomic_path  # noqa: E402
from visrl.core.validation import check_int, check_range  # noqa: E402

AUTOPILOT_COMPONENT = 1
"""MAV_COMP_ID_AUTOPILOT1: the emulated flight controller's telemetry."""
AGENT_COMPONENT = 191
"""MAV_COMP_ID_ONBOARD_COMPUTER: the learning agent's records."""
AGENT_INT_NAMES = ("episode", "step", "action", "state")
AGENT_FLOAT_NAMES = ("reward",)
TRAJECTORY_COLUMNS = ["time", "x", "y", "z", "roll", "pitch", "yaw"]
STEP_COLUMNS = ["episode", "step", "action", "state", "reward", "time"]
_DF_BINARY_MAGIC = b"\xa3\x95"
_EARTH_RADIUS_M = 6378137.0


class FlightLogError(ValueError):
    """A flight log that cannot be read or lacks what was asked of it (message names the file)."""


# --------------------------------------------------------------------------------------
# writing
# --------------------------------------------------------------------------------------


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
    """

    def __init__(
        self,
        path: str | os.PathLike,
        *,
        start_unix_s: float = 1_767_225_600.0,  # 2026-01-01T00:00:00Z
        system_id: int = 1,
        heartbeat_hz: float = 1.0,
    ) -> None:
        self.path = Path(path)
        self.start_us = int(round(check_range("start_unix_s", start_unix_s, 0.0, 4.0e9) * 1e6))
        self.system_id = check_int("system_id", system_id, 1, 255)
        self.heartbeat_hz = check_range("heartbeat_hz", heartbeat_hz, 0.0, 100.0, lo_open=True)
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
        cols = np.broadcast_arrays(*(np.atleast_1d(np.asarray(v, dtype=float)) for v in
                                     (t, x, y, z, roll, pitch, yaw, vx, vy, vz, rollspeed, pitchspeed, yawspeed)))
        if not all(np.all(np.isfinite(c)) for c in cols):
            raise ValueError("telemetry values must be finite")
        for row in zip(*(c.tolist() for c in cols)):
            ti, xi, yi, zi, ro, pi, ya, vxi, vyi, vzi, rs, ps, ys = row
            ms = self._boot_ms(ti)
            self._add(ti, AUTOPILOT_COMPONENT, mavlink2.MAVLink_attitude_message(ms, ro, pi, ya, rs, ps, ys))
            self._add(ti, AUTOPILOT_COMPONENT, mavlink2.MAVLink_local_position_ned_message(ms, xi, yi, zi, vxi, vyi, vzi))

    # -- agent records ------------------------------------------------------------------
    def named_int(self, t: float, name: str, value: int) -> None:
        """NAMED_VALUE_INT from the onboard computer."""
        self._add(t, AGENT_COMPONENT, mavlink2.MAVLink_named_value_int_message(self._boot_ms(t), _name_bytes(name), int(value)))

    def named_float(self, t: float, name: str, value: float) -> None:
        """NAMED_VALUE_FLOAT from the onboard computer."""
        self._add(t, AGENT_COMPONENT, mavlink2.MAVLink_named_value_float_message(self._boot_ms(t), _name_bytes(name), float(value)))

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
                mavlink2.MAV_MODE_FLAG_SAFETY_ARMED | mavlink2.MAV_MODE_FLAG_GUIDED_ENABLED,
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


# --------------------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------------------


@dataclass
class ReadStats:
    """What reading a log found (and skipped)."""

    path: str
    """The file read."""
    format: str
    """'tlog', 'dataflash-binary' or 'dataflash-text'."""
    n_messages: int = 0
    """Valid messages parsed."""
    bad_data: int = 0
    """Corrupt packets (pymavlink BAD_DATA / bad CRC) skipped."""
    truncated: str | None = None
    """Why reading stopped before the end of the file, if it did."""
    counts: dict[str, int] = field(default_factory=dict)
    """Valid messages per type."""
    reader_notes: list[str] = field(default_factory=list)
    """What pymavlink's DataFlash reader printed about unreadable bytes (first 20 lines)."""

    def summary(self) -> str:
        extra = f"; stopped early: {self.truncated}" if self.truncated else ""
        return f"{Path(self.path).name}: {self.format}, {self.n_messages} messages, {self.bad_data} corrupt packets skipped{extra}"


def _sniff(path: Path) -> str:
    with open(path, "rb") as fh:
        head = fh.read(8000)
    if head[:2] == _DF_BINARY_MAGIC:
        return "dataflash-binary"
    if head.lstrip()[:4] == b"FMT,":
        return "dataflash-text"
    return "tlog"


@contextlib.contextmanager
def _capture_fd_output(sink: io.StringIO):
    """Capture what compiled code writes straight to file descriptors 1 and 2.

    pymavlink's Cython DataFlash indexer prints complaints about junk bytes from C, which
    ``contextlib.redirect_stderr`` cannot catch.
    """
    import tempfile

    saved = []
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        try:
            for fd in (1, 2):
                try:
                    saved.append((fd, os.dup(fd)))
                except OSError:
                    continue
                os.dup2(tmp.fileno(), fd)
            yield
        finally:
            for fd, copy in saved:
                os.dup2(copy, fd)
                os.close(copy)
            tmp.seek(0)
            sink.write(tmp.read().decode("utf-8", "replace"))


def _open(path: Path, fmt: str, chatter: io.StringIO):
    if fmt == "dataflash-binary":
        import sys

        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except Exception:
                pass
        with _capture_fd_output(chatter):
            return DFReader.DFReader_binary(str(path))
    if fmt == "dataflash-text":
        return DFReader.DFReader_text(str(path))
    if mavutil.mavlink.WIRE_PROTOCOL_VERSION != "2.0":  # mavutil was loaded before MAVLINK20 was set
        os.environ["MAVLINK20"] = "1"
        mavutil.set_dialect(mavutil.current_dialect)
    return mavutil.mavlogfile(str(path), robust_parsing=True)


class FlightLog:
    """Messages of one log, grouped by type, with the project's standard frames.

    Build it with :func:`read_log`.
    """

    def __init__(self, path: Path, stats: ReadStats, rows: dict[str, list[dict]]):
        self.path = path
        self.stats = stats
        self._rows = rows
        self._frames: dict[str, pd.DataFrame] = {}

    @property
    def is_dataflash(self) -> bool:
        return self.stats.format.startswith("dataflash")

    def types(self) -> list[str]:
        """Message types present in the file (kept or not)."""
        return sorted(self.stats.counts)

    def has(self, msg_type: str) -> bool:
        return msg_type in self._rows

    def messages(self, msg_type: str) -> pd.DataFrame:
        """All messages of one type as a frame (``time`` column in seconds, see module doc).

        MAVLink rows also carry ``src_system`` and ``src_component``.
        """
        if msg_type not in self._rows:
            if msg_type in self.stats.counts:
                raise FlightLogError(f"flight log {self.path}: {msg_type} messages were not kept (read_log(types=...))")
            raise FlightLogError(f"flight log {self.path}: no {msg_type} messages (types present: {', '.join(self.types()) or 'none'})")
        if msg_type not in self._frames:
            df = pd.DataFrame(self._rows[msg_type])
            if "mavpackettype" in df.columns:
                df = df.drop(columns="mavpackettype")
            self._frames[msg_type] = df
        return self._frames[msg_type].copy()

    # -- trajectory ---------------------------------------------------------------------
    def _mavlink_position(self) -> pd.DataFrame:
        if self.has("LOCAL_POSITION_NED"):
            df = self.messages("LOCAL_POSITION_NED")
            df = _main_source(df)
            return df[["time", "x", "y", "z"]]
        if self.has("GLOBAL_POSITION_INT"):
            df = _main_source(self.messages("GLOBAL_POSITION_INT"))
            df = df[(df["lat"] != 0) | (df["lon"] != 0)]
            if len(df):
                north, east = _flat_earth(df["lat"].to_numpy() / 1e7, df["lon"].to_numpy() / 1e7)
                return pd.DataFrame({"time": df["time"].to_numpy(), "x": north, "y": east, "z": -df["relative_alt"].to_numpy() / 1000.0})
        raise FlightLogError(
            f"flight log {self.path}: no position messages (LOCAL_POSITION_NED, or GLOBAL_POSITION_INT with a GPS fix); "
            f"types present: {', '.join(self.types()) or 'none'}"
        )

    def _dataflash_position(self) -> pd.DataFrame:
        for name in ("XKF1", "NKF1", "EKF1"):
            if self.has(name):
                df = self.messages(name)
                if "C" in df.columns:  # EKF3 logs one row per core: keep the first core
                    df = df[df["C"] == df["C"].min()]
                return pd.DataFrame({"time": df["TimeUS"].to_numpy() / 1e6, "x": df["PN"].to_numpy(), "y": df["PE"].to_numpy(), "z": df["PD"].to_numpy()})
        if self.has("POS"):
            df = self.messages("POS")
            df = df[(df["Lat"] != 0) | (df["Lng"] != 0)]
            if len(df):
                north, east = _flat_earth(df["Lat"].to_numpy(), df["Lng"].to_numpy())
                z = -(df["RelAlt"] if "RelAlt" in df.columns else df["Alt"] - df["Alt"].iloc[0]).to_numpy()
                return pd.DataFrame({"time": df["TimeUS"].to_numpy() / 1e6, "x": north, "y": east, "z": z})
        raise FlightLogError(
            f"flight log {self.path}: no position messages (EKF1/NKF1/XKF1 or POS); types present: {', '.join(self.types()) or 'none'}"
        )

    def attitude(self) -> pd.DataFrame:
        """time, roll, pitch, yaw [rad] (and yawspeed [rad/s] where the log has it)."""
        if self.is_dataflash:
            if not self.has("ATT"):
                raise FlightLogError(f"flight log {self.path}: no ATT messages (attitude)")
            df = self.messages("ATT")
            out = pd.DataFrame({"time": df["TimeUS"].to_numpy() / 1e6})
            for col in ("Roll", "Pitch", "Yaw"):
                out[col.lower()] = np.deg2rad(df[col].to_numpy(dtype=float))
            if "DesYaw" in df.columns:
                out["des_yaw"] = wrap_angle(np.deg2rad(df["DesYaw"].to_numpy(dtype=float)))
            out["yaw"] = wrap_angle(out["yaw"].to_numpy())
            return out
        if not self.has("ATTITUDE"):
            raise FlightLogError(f"flight log {self.path}: no ATTITUDE messages")
        df = _main_source(self.messages("ATTITUDE"))
        return df[["time", "roll", "pitch", "yaw", "yawspeed"]].reset_index(drop=True)

    def trajectory(self) -> pd.DataFrame:
        """Position samples with the nearest attitude: time, x, y, z, roll, pitch, yaw."""
        pos = self._dataflash_position() if self.is_dataflash else self._mavlink_position()
        pos = pos.sort_values("time", kind="stable").reset_index(drop=True)
        try:
            att = self.attitude().sort_values("time", kind="stable")
            merged = pd.merge_asof(pos, att[["time", "roll", "pitch", "yaw"]], on="time", direction="nearest")
        except FlightLogError:
            merged = pos.assign(roll=np.nan, pitch=np.nan, yaw=np.nan)  # position without attitude
        return merged[TRAJECTORY_COLUMNS].astype(float)

    # -- agent records --------------------------------------------------------------------
    def _agent_rows(self, msg_type: str) -> pd.DataFrame:
        if not self.has(msg_type):
            return pd.DataFrame(columns=["time", "name", "value", "src_component", "_order"])
        df = self.messages(msg_type)
        return df[df["src_component"] == AGENT_COMPONENT]

    def steps(self) -> pd.DataFrame:
        """One row per agent step: episode, step, action, state, reward, time."""
        ints = self._agent_rows("NAMED_VALUE_INT")
        floats = self._agent_rows("NAMED_VALUE_FLOAT")
        records = pd.concat([ints, floats]).sort_values("_order", kind="stable") if len(ints) else ints
        if not len(records) or not (records["name"] == "step").any():
            raise FlightLogError(
                f"flight log {self.path}: no agent records (NAMED_VALUE_INT 'step' from component {AGENT_COMPONENT}); "
                "it cannot give a step frame"
            )
        rows: list[dict] = []
        episode = -1
        current: dict | None = None
        for name, value, t in zip(records["name"], records["value"], records["time"]):
            if name == "episode":
                episode = int(value)
            elif name == "step":
                current = {"episode": episode, "step": int(value), "action": -1, "state": -1, "reward": np.nan, "time": t}
                rows.append(current)
            elif current is not None and name in ("action", "state"):
                current[name] = int(value)
            elif current is not None and name == "reward":
                current["reward"] = float(value)
        df = pd.DataFrame(rows, columns=STEP_COLUMNS)
        return df.astype({"episode": int, "step": int, "action": int, "state": int, "reward": float, "time": float})

    def episodes(self) -> pd.DataFrame:
        """One row per episode: episode, steps, return (+ success, start, end from STATUSTEXT)."""
        steps = self.steps()
        ep = steps.groupby("episode", sort=True).agg(steps=("step", "size"), ret=("reward", "sum")).reset_index()
        ep = ep.rename(columns={"ret": "return"})
        if self.has("STATUSTEXT"):
            st = self.messages("STATUSTEXT")
            st = st[st["src_component"] == AGENT_COMPONENT]
            start, end, success = {}, {}, {}
            for text, t in zip(st["text"], st["time"]):
                m = re.match(r"ep (\d+) (start|end)(?:.*success (\d))?", str(text))
                if not m:
                    continue
                e = int(m.group(1))
                if m.group(2) == "start":
                    start[e] = t
                else:
                    end[e] = t
                    if m.group(3) is not None:
                        success[e] = bool(int(m.group(3)))
            if success:
                ep["success"] = ep["episode"].map(success)
            ep["start"] = ep["episode"].map(start).astype(float)
            ep["end"] = ep["episode"].map(end).astype(float)
        return ep


def _main_source(df: pd.DataFrame) -> pd.DataFrame:
    """Rows from the (system, component) that sent most of this message type (the vehicle)."""
    if "src_system" not in df.columns or df.empty:
        return df
    key = df.groupby(["src_system", "src_component"]).size().idxmax()
    return df[(df["src_system"] == key[0]) & (df["src_component"] == key[1])].reset_index(drop=True)


def _flat_earth(lat_deg: np.ndarray, lon_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """North/east metres from the first fix (equirectangular; fine over a flight's extent)."""
    lat0, lon0 = math.radians(lat_deg[0]), math.radians(lon_deg[0])
    north = (np.radians(lat_deg) - lat0) * _EARTH_RADIUS_M
    east = (np.radians(lon_deg) - lon0) * _EARTH_RADIUS_M * math.cos(lat0)
    return north, east


def wrap_angle(a):
    """Wrap radians into (-pi, pi]."""
    a = np.asarray(a, dtype=float)
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)


def read_log(path: str | os.PathLike, types: set[str] | None = None) -> FlightLog:
    """Read a MAVLink tlog or ArduPilot DataFlash log (binary or text) into a :class:`FlightLog`.

    Parameters
    ----------
    path:
        The log file; its format is sniffed from the content.
    types:
        Message types to keep (``None``: all). Fewer types read faster on big logs.

    Raises
    ------
    FlightLogError
        Missing, empty or unreadable file, or a file with no MAVLink / DataFlash messages.
    """
    path = Path(path)
    if not path.exists():
        raise FlightLogError(f"flight log {path} does not exist")
    if not path.is_file():
        raise FlightLogError(f"flight log {path} is not a file")
    if path.stat().st_size == 0:
        raise FlightLogError(f"flight log {path} is empty")
    try:
        fmt = _sniff(path)
    except OSError as exc:
        raise FlightLogError(f"flight log {path} cannot be read: {exc}") from exc
    stats = ReadStats(path=str(path), format=fmt)
    chatter = io.StringIO()  # DFReader prints complaints about junk bytes; keep them off the console
    try:
        with contextlib.redirect_stdout(chatter), contextlib.redirect_stderr(chatter):
            conn = _open(path, fmt, chatter)
    except Exception as exc:  # pymavlink raises anything from struct.error to IndexError on junk
        raise FlightLogError(f"flight log {path} is not a readable {fmt} log ({type(exc).__name__}: {exc})") from exc
    rows: dict[str, list[dict]] = {}
    is_df = fmt.startswith("dataflash")
    order = 0
    try:
        while True:
            try:
                with contextlib.redirect_stdout(chatter), contextlib.redirect_stderr(chatter):
                    msg = conn.recv_match()
            except Exception as exc:  # corrupt tail: keep what was read, say where it stopped
                stats.truncated = f"{type(exc).__name__}: {exc}"
                break
            if msg is None:
                break
            mtype = msg.get_type()
            if mtype == "BAD_DATA" or mtype.startswith("UNKNOWN_"):
                # corrupt packet, or noise that happened to pass a CRC with an unknown id
                stats.bad_data += 1
                continue
            stats.n_messages += 1
            stats.counts[mtype] = stats.counts.get(mtype, 0) + 1
            if is_df and mtype in ("FMT", "FMTU", "UNIT", "MULT"):
                continue
            if types is not None and mtype not in types:
                continue
            row = msg.to_dict()
            row["time"] = float(msg._timestamp)
            if not is_df:
                row["src_system"] = msg.get_srcSystem()
                row["src_component"] = msg.get_srcComponent()
            row["_order"] = order
            order += 1
            rows.setdefault(mtype, []).append(row)
    finally:
        close = getattr(conn, "close", None)
        if close is not None:
            try:
                close()
            except Exception:
                pass
    stats.reader_notes = [line for line in chatter.getvalue().splitlines() if line.strip()][:20]
    if stats.n_messages == 0:
        raise FlightLogError(
            f"flight log {path}: no valid MAVLink or DataFlash messages found "
            f"({path.stat().st_size} bytes, {stats.bad_data} corrupt packets) - not a tlog/DataFlash log, or truncated"
        )
    if is_df:
        # DataFlash row times: the boot clock, not pymavlink's GPS-adjusted message timestamps
        for rs in rows.values():
            if rs and "TimeUS" in rs[0]:
                for r in rs:
                    r["time"] = r["TimeUS"] / 1e6
    return FlightLog(path, stats, rows)


def read_trajectory(path: str | os.PathLike) -> pd.DataFrame:
    """Shortcut: ``read_log(path).trajectory()``."""
    return read_log(path).trajectory()


def read_steps(path: str | os.PathLike) -> pd.DataFrame:
    """Shortcut: ``read_log(path).steps()``."""
    return read_log(path, types={"NAMED_VALUE_INT", "NAMED_VALUE_FLOAT"}).steps()


def read_episodes(path: str | os.PathLike) -> pd.DataFrame:
    """Shortcut: ``read_log(path).episodes()``."""
    return read_log(path, types={"NAMED_VALUE_INT", "NAMED_VALUE_FLOAT", "STATUSTEXT"}).episodes()


REAL_LOG_NAMES = ("dronekit_flight_replay_flight.tlog", "safe_rtl_viz_iris_2015-10-11_19-59-09.log")
"""The two third-party real-drone logs described in ``../shared/data/flightlogs/README.md``."""


def real_log_dir() -> Path:
    """``../shared/data/flightlogs`` relative to the project root (may not exist)."""
    return (Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "flightlogs").resolve()


def real_log_paths() -> list[Path]:
    """The third-party logs that are present (empty list when the folder is absent)."""
    folder = real_log_dir()
    return [folder / n for n in REAL_LOG_NAMES if (folder / n).is_file()]
