"""Flight logs in, the project's frames out: any MAVLink tlog, ArduPilot DataFlash log or PX4 ULog.

:func:`read_log` judges the format from the content, never the file name
(:func:`visrl.flight.logformats.candidate_formats`), and reads it with the field's own readers:
PX4 ULog (the ``ULog`` magic) with pyulog (:mod:`visrl.flight.ulogreader`); DataFlash binary
(``DFReader_binary``; junk before the first record skipped) when a consistent FMT record
appears in the first MiB; DataFlash text (``DFReader_text``; banner lines such as "ArduCopter
V3.2.1", "Free RAM: ...", "APM 2" before the first ``FMT`` line skipped) when ``FMT,`` appears in
the first 64 KiB; a tlog otherwise or when those find nothing (``mavutil.mavlogfile``, then
``mavutil.mavmmaplog``, the reader ``mavlogdump.py`` uses, which resynchronises after junk such
as a console boot banner). The pymavlink readers and their work-arounds for real logs are in
:mod:`visrl.flight.mavreader`; the writer of the project's own tlogs is
:class:`visrl.flight.tlogwriter.FlightLogWriter` (re-exported here). It returns a
:class:`FlightLog` with

- ``positions()`` / ``trajectory()``: time [s], x, y, z [m, local NED: x north, y east, z
  down], (trajectory) roll, pitch, yaw [rad, yaw in (-pi, pi], clockwise from north], and a
  ``position_source`` column naming the message or topic used (a column, so it survives
  ``pd.concat``). Sources, in order (:data:`POSITION_SOURCES`): LOCAL_POSITION_NED, ULog
  ``vehicle_local_position`` (rows with ``xy_valid``); DataFlash XKF1/NKF1/EKF1 (PN, PE, PD;
  not when PN and PE are 0 throughout, an EKF without position aiding); GLOBAL_POSITION_INT or
  DataFlash POS; GPS_RAW_INT, ULog ``vehicle_gps_position`` / ``sensor_gps`` or DataFlash GPS
  (also the older TimeMS-stamped GPS), each with a 3D fix, as a flat-earth frame around the
  first fix; older ArduCopter's NTUN (PosX, PosY, height from CTUN). Positions that are
  physically impossible for the vehicle (:mod:`visrl.flight.plausibility`) are dropped,
  counted in ``stats.implausible`` and warned about. Attitude: ATTITUDE, DataFlash ATT
  (degrees converted) or ULog ``vehicle_attitude`` (quaternion), matched to each position
  sample by nearest time;
- ``vehicle()``: the vehicle class and the evidence for it (HEARTBEAT type, firmware banner,
  ULog ``sys_name`` / ``vehicle_status``);
- ``steps()``: episode, step, action, state, reward, time (agent records required);
- ``episodes()``: episode, steps, return (plus success/start/end when the STATUSTEXT
  records are present);
- ``messages(type)``: any message type (ULog: topic) as a frame (used by
  :mod:`visrl.flight.calibration`);
- ``stats``: reader used, messages read, corrupt records skipped, a note when the tail was
  unreadable or the time budget ran out, implausible positions dropped.

Times: tlog rows use the record timestamps (Unix seconds); DataFlash rows use the log's boot
clock, ``TimeUS`` or, in older logs, ``TimeMS`` (GPS records: ``T``, their ``TimeMS`` being
the GPS time of week), or, in ArduCopter 3.0.x logs that have no boot clock, the GPS records'
``Time``; ULog rows their ``timestamp`` (microseconds since boot).

Bad input never surfaces as a traceback from inside a reader: a missing, empty or unreadable
file, a file that is not a flight log, a log without position data or a step frame asked of a
log without agent records raise :class:`FlightLogError` (a ``ValueError``) naming the file and
what is missing; corrupt packets inside a readable log are skipped and counted
(``stats.bad_data``), an unreadable tail is noted in ``stats.truncated``. Reading is bounded in
time (``read_log(time_budget_s=...)``): pymavlink can loop on some damaged files, and a read
past its budget keeps what it has or fails with :class:`FlightLogError`.
"""

from __future__ import annotations

import os
import re
import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from visrl.core.validation import check_choice, check_int, check_range
from visrl.flight.logformats import FORMATS, FlightLogError, NotThisFormat, ReadStats, candidate_formats
from visrl.flight.logframes import attitude_frame, source_frame, wrap_angle
from visrl.flight.mavreader import read_with_pymavlink
from visrl.flight.plausibility import MAX_RANGE_M, MAX_SPEED_M_S, ImplausiblePositionWarning, implausible, vehicle_class
from visrl.flight.tlogwriter import AGENT_COMPONENT, AUTOPILOT_COMPONENT, FlightLogWriter
from visrl.flight.ulogreader import read_ulog

__all__ = [
    "AGENT_COMPONENT",
    "AUTOPILOT_COMPONENT",
    "FORMATS",
    "FlightLog",
    "FlightLogError",
    "FlightLogWriter",
    "ImplausiblePositionWarning",
    "POSITION_SOURCES",
    "ReadStats",
    "candidate_formats",
    "read_log",
    "real_log_paths",
    "wrap_angle",
]

TRAJECTORY_COLUMNS = ["time", "x", "y", "z", "roll", "pitch", "yaw"]
STEP_COLUMNS = ["episode", "step", "action", "state", "reward", "time"]


POSITION_SOURCES = (
    "LOCAL_POSITION_NED",
    "vehicle_local_position",
    "XKF1",
    "NKF1",
    "EKF1",
    "GLOBAL_POSITION_INT",
    "POS",
    "GPS_RAW_INT",
    "vehicle_gps_position",
    "sensor_gps",
    "GPS",
    "NTUN",
)
"""Position messages (ULog: topics) :meth:`FlightLog.positions` uses, in order of preference:
MAVLink's or PX4's local NED estimate; the DataFlash EKF3 / EKF2 / EKF1 local position (PN, PE,
PD); the fused global position (MAVLink GLOBAL_POSITION_INT, DataFlash POS); a raw GPS fix
(MAVLink GPS_RAW_INT, PX4 vehicle_gps_position / sensor_gps, DataFlash GPS, also the older
TimeMS- or Time-stamped GPS); older ArduCopter's inertial-nav position NTUN (PosX, PosY in cm
from home, height from CTUN Alt)."""
ALWAYS_KEPT = frozenset({"HEARTBEAT", "MSG", "vehicle_status"})
"""Types :func:`read_log` keeps whatever ``types`` says: they tell the vehicle class."""
POSITION_COLUMNS = ["time", "x", "y", "z", "vn", "ve", "position_source"]


class FlightLog:
    """Messages of one log, grouped by type, with the project's standard frames.

    Build it with :func:`read_log`.
    """

    def __init__(
        self,
        path: Path,
        stats: ReadStats,
        rows: dict[str, list[dict]],
        frames: dict[str, pd.DataFrame] | None = None,
        info: dict[str, object] | None = None,
    ):
        self.path = path
        self.stats = stats
        self._rows = rows
        self._frames: dict[str, pd.DataFrame] = dict(frames or {})
        self.info: dict[str, object] = dict(info or {})
        """What the log says about itself outside its records (ULog header strings, a text
        DataFlash log's banner line)."""
        self._positions: dict[str, pd.DataFrame | str] = {}
        self._vehicle: tuple[str, str] | None = None

    @property
    def is_dataflash(self) -> bool:
        return self.stats.format.startswith("dataflash")

    def types(self) -> list[str]:
        """Message types present in the file (kept or not)."""
        return sorted(self.stats.counts)

    def has(self, msg_type: str) -> bool:
        return msg_type in self._rows or msg_type in self._frames

    def vehicle(self) -> tuple[str, str]:
        """(vehicle class, evidence), see :func:`visrl.flight.plausibility.vehicle_class`."""
        if self._vehicle is None:
            self._vehicle = vehicle_class(self)
        return self._vehicle

    def messages(self, msg_type: str) -> pd.DataFrame:
        """All messages of one type as a frame (``time`` column in seconds, see module doc).

        MAVLink rows also carry ``src_system`` and ``src_component``.
        """
        if not self.has(msg_type):
            if msg_type in self.stats.counts:
                raise FlightLogError(f"flight log {self.path}: {msg_type} messages were not kept (read_log(types=...))")
            raise FlightLogError(
                f"flight log {self.path}: no {msg_type} messages (types present: {', '.join(self.types()) or 'none'})"
            )
        if msg_type not in self._frames:
            df = pd.DataFrame(self._rows[msg_type])
            if "mavpackettype" in df.columns:
                df = df.drop(columns="mavpackettype")
            self._frames[msg_type] = df
        return self._frames[msg_type].copy()

    # -- positions ----------------------------------------------------------------------
    def position_sources(self) -> list[str]:
        """The :data:`POSITION_SOURCES` this log has messages of (kept by ``read_log``)."""
        return [s for s in POSITION_SOURCES if self.has(s)]

    def positions(self, source: str | None = None) -> pd.DataFrame:
        """Position samples from the log's best position source (or the one named).

        Columns: time [s], x, y, z [m, local NED: x north, y east, z down; latitude/longitude
        sources as a flat-earth frame around their first kept fix, height above the start], vn,
        ve [m/s, the logged horizontal velocity, NaN where the source has none] and
        ``position_source`` (the message type used: a column, so it survives ``pd.concat``).
        Rows whose time or horizontal position is not a finite number are dropped, and so are
        implausible rows (:func:`visrl.flight.plausibility.implausible`): counted in
        ``stats.implausible[source]``, in the frame's ``attrs["implausible"]``, and warned
        about (:class:`ImplausiblePositionWarning`).
        """
        if source is not None:
            check_choice("source", source, POSITION_SOURCES)
        names = [source] if source is not None else self.position_sources()
        why = []
        for name in names:
            if not self.has(name):
                why.append(f"{name}: no messages")
                break
            frame = self._plausible_positions(name)
            if isinstance(frame, str):
                why.append(f"{name}: {frame}")
                continue
            return frame.copy()
        wanted = source or ", ".join(POSITION_SOURCES)
        raise FlightLogError(
            f"flight log {self.path}: no position data ({'; '.join(why) or f'no {wanted} messages'}); "
            f"types present: {', '.join(self.types()) or 'none'}"
        )

    def _plausible_positions(self, name: str) -> pd.DataFrame | str:
        """One source's positions with the implausible rows dropped (cached: warned about once)."""
        if name in self._positions:
            return self._positions[name]
        frame = source_frame(self, name)
        if not isinstance(frame, str):
            finite = np.isfinite(frame["time"]) & np.isfinite(frame["x"]) & np.isfinite(frame["y"])
            frame = frame[finite].sort_values("time", kind="stable").reset_index(drop=True)
            if not len(frame):
                frame = "no sample with a finite time and position"
        if not isinstance(frame, str):
            vehicle, evidence = self.vehicle()
            drop, far, jumps = implausible(frame, vehicle)
            geodetic = frame.attrs.get("geodetic", False)
            frame = frame[~drop].reset_index(drop=True)
            if drop.any():
                self.stats.implausible[name] = int(drop.sum())
                warnings.warn(
                    f"flight log {self.path}: {int(drop.sum())} implausible {name} positions dropped "
                    f"({far} farther than {MAX_RANGE_M:g} m from the first fix, {jumps} reached faster than "
                    f"{MAX_SPEED_M_S[vehicle]:g} m/s, the bound for vehicle class {vehicle!r}: {evidence})",
                    ImplausiblePositionWarning,
                    stacklevel=4,
                )
            if not len(frame):
                frame = f"all {len(drop)} samples implausible"
            elif geodetic:  # the frame's origin is its first kept fix
                frame[["x", "y"]] -= frame[["x", "y"]].iloc[0].to_numpy()
                if frame.attrs.get("height_from_first", False) and np.isfinite(frame["z"]).any():
                    frame["z"] -= frame["z"].dropna().iloc[0]
        if not isinstance(frame, str):
            frame = frame.assign(position_source=name)[POSITION_COLUMNS]
            frame.attrs["implausible"] = int(drop.sum())
        self._positions[name] = frame
        return frame

    def attitude(self) -> pd.DataFrame:
        """time, roll, pitch, yaw [rad] (and yawspeed [rad/s] or des_yaw [rad] where the log has them)."""
        return attitude_frame(self)

    def trajectory(self, source: str | None = None) -> pd.DataFrame:
        """Position samples with the nearest attitude: time, x, y, z, roll, pitch, yaw, position_source.

        ``source``: a :data:`POSITION_SOURCES` name to use instead of the best one present.
        """
        pos = self.positions(source)
        try:
            att = self.attitude()
            merged = pd.merge_asof(pos, att[["time", "roll", "pitch", "yaw"]], on="time", direction="nearest")
        except FlightLogError:
            merged = pos.assign(roll=np.nan, pitch=np.nan, yaw=np.nan)  # position without attitude
        out = merged[TRAJECTORY_COLUMNS].astype(float)
        out["position_source"] = pos["position_source"].to_numpy()
        return out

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
                current = {
                    "episode": episode,
                    "step": int(value),
                    "action": -1,
                    "state": -1,
                    "reward": np.nan,
                    "time": t,
                }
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


def read_log(
    path: str | os.PathLike,
    types: set[str] | None = None,
    *,
    time_budget_s: float | None = None,
    max_messages: int | None = None,
) -> FlightLog:
    """Read a MAVLink tlog or ArduPilot DataFlash log (binary or text) into a :class:`FlightLog`.

    The format is judged from the content (:func:`candidate_formats`), whatever the file is
    called, and the file is read with pymavlink's reader for it (``DFReader_binary``,
    ``DFReader_text``, ``mavutil.mavlogfile``); when a reader finds no valid message the
    next candidate is tried.

    Parameters
    ----------
    path:
        The log file.
    types:
        Message types to keep (``None``: all). Fewer types read faster on big logs.
    time_budget_s:
        Wall-clock limit for reading (``None``: 60 s plus 20 s per MB). pymavlink can loop on
        some damaged files; past the budget the messages read so far are kept (noted in
        ``stats.truncated``), or, with none yet, :class:`FlightLogError` is raised.
    max_messages:
        Stop after this many valid messages (``None``: read everything).

    Raises
    ------
    FlightLogError
        Missing, empty or unreadable file, or a file with no MAVLink / DataFlash messages.
    """
    path = Path(path)
    if types is not None:
        types = set(types)
    if max_messages is not None:
        max_messages = check_int("max_messages", max_messages, 1)
    if not path.exists():
        raise FlightLogError(f"flight log {path} does not exist")
    if not path.is_file():
        raise FlightLogError(f"flight log {path} is not a file")
    try:
        size = path.stat().st_size
        if size == 0:
            raise FlightLogError(f"flight log {path} is empty")
        candidates = candidate_formats(path)
    except OSError as exc:
        raise FlightLogError(f"flight log {path} cannot be read: {exc}") from exc
    if time_budget_s is None:
        time_budget_s = 60.0 + 20.0 * size / 1e6
    time_budget_s = check_range("time_budget_s", time_budget_s, 0.0, 1e6, lo_open=True)
    deadline = time.monotonic() + time_budget_s
    tried: list[str] = []
    if types is not None:
        types |= ALWAYS_KEPT
    if candidates == ["ulog"]:
        try:
            stats, frames, info = read_ulog(path, types, deadline, max_messages)
        except NotThisFormat as exc:
            raise FlightLogError(f"flight log {path}: PX4 ULog with nothing to read: {exc}") from None
        return FlightLog(path, stats, {}, frames, info)
    results: list[tuple[ReadStats, dict]] = []
    for fmt in candidates:
        try:
            stats, rows = read_with_pymavlink(path, fmt, types, deadline, max_messages)
        except NotThisFormat as exc:
            tried.append(f"{fmt}: {exc}")
            continue
        except OSError as exc:
            raise FlightLogError(f"flight log {path} cannot be read: {exc}") from exc
        results.append((stats, rows))
        if fmt == "tlog" and stats.bad_data > stats.n_messages:
            # more corrupt than valid packets: mavlogfile may have lost the stream, try mavmmaplog too
            tried.append(f"tlog: {stats.n_messages} messages, {stats.bad_data} corrupt packets")
            continue
        break
    if results:
        stats, rows = max(results, key=lambda r: r[0].n_messages)  # the first of equals
        stats.tried = [t for t in tried if not t.startswith(f"{stats.format}:")]
        info = {"banner": _text_banner(path)} if stats.format == "dataflash-text" else {}
        return FlightLog(path, stats, rows, info={k: v for k, v in info.items() if v})
    raise FlightLogError(
        f"flight log {path}: no valid MAVLink or DataFlash messages found "
        f"({size} bytes; tried {'; '.join(tried)}) - not a flight log (MAVLink tlog, DataFlash or PX4 ULog), "
        "or truncated"
    )


def _text_banner(path: Path) -> str:
    """The lines a text DataFlash log carries before its first FMT line ("ArduCopter V3.0.1 (5c6503e2)", ...)."""
    with open(path, "rb") as fh:
        head = fh.read(1 << 16)
    end = head.find(b"FMT,")
    lines = head[: max(end, 0)].decode("ascii", "replace").splitlines()
    return "; ".join(line.strip() for line in lines if line.strip())[:200]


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
"""The two third-party real-drone logs described first in ``../shared/data/flightlogs/README.md``."""


REAL_LOG_DIR_ENV = "VISRL_REAL_LOG_DIR"
"""Environment variable naming another folder with the third-party logs (e.g. from a git worktree)."""


def real_log_dir() -> Path:
    """``../shared/data/flightlogs`` relative to the project root, or ``$VISRL_REAL_LOG_DIR`` (may not exist)."""
    override = os.environ.get(REAL_LOG_DIR_ENV)
    if override:
        return Path(override).expanduser().resolve()
    return (Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "flightlogs").resolve()


def real_log_paths() -> list[Path]:
    """Every third-party log present in :func:`real_log_dir` (its README and licence texts
    aside), sorted by name; an empty list when the folder is absent."""
    folder = real_log_dir()
    if not folder.is_dir():
        return []
    return sorted(
        p
        for p in folder.iterdir()
        if p.is_file() and p.suffix.lower() not in (".md", ".txt") and not p.name.startswith(".")
    )
