"""MAVLink 2 flight logs: write the emulated drone's telemetry, read any tlog or DataFlash log.

Writing (docs/method.md §11). A ``.tlog`` is a sequence of records, each an 8-byte big-endian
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

Reading. :func:`read_log` opens a MAVLink telemetry log or an ArduPilot DataFlash log with
pymavlink's own readers, choosing them from the content, never the file name
(:func:`candidate_formats`): DataFlash binary (``DFReader_binary``; junk before the first
record is skipped) when a consistent FMT record appears in the first MiB, DataFlash text
(``DFReader_text``; banner lines such as "ArduCopter V3.2.1", "Free RAM: ...", "APM 2" before
the first ``FMT`` line are skipped) when ``FMT,`` appears in the first 64 KiB, and a tlog
(``mavutil.mavlogfile``) otherwise or when those find nothing. It returns a
:class:`FlightLog` with

- ``positions()`` / ``trajectory()``: time [s], x, y, z [m, local NED: x north, y east, z
  down], (trajectory) roll, pitch, yaw [rad, yaw in (-pi, pi], clockwise from north], and a
  ``position_source`` column naming the message used (a column, so it survives
  ``pd.concat``). Sources, in order (:data:`POSITION_SOURCES`): LOCAL_POSITION_NED; DataFlash
  XKF1/NKF1/EKF1 (PN, PE, PD); GLOBAL_POSITION_INT or DataFlash POS; GPS_RAW_INT or DataFlash
  GPS (also the older TimeMS-stamped GPS), each with a fix, as a flat-earth frame around the
  first fix; older ArduCopter's NTUN (PosX, PosY, height from CTUN). Attitude: ATTITUDE /
  ATT (degrees converted), matched to each position sample by nearest time;
- ``steps()``: episode, step, action, state, reward, time (agent records required);
- ``episodes()``: episode, steps, return (plus success/start/end when the STATUSTEXT
  records are present);
- ``messages(type)``: any message type as a frame (used by :mod:`visrl.flight.calibration`);
- ``stats``: reader used, messages read, corrupt records skipped, a note when the tail was
  unreadable or the time budget ran out.

Times: tlog rows use the record timestamps (Unix seconds); DataFlash rows use the log's boot
clock, ``TimeUS`` or, in older logs, ``TimeMS`` (GPS records: ``T``, their ``TimeMS`` being
the GPS time of week); pymavlink's message timestamps can be stretched by late GPS records.

Bad input never surfaces as a traceback from inside pymavlink: a missing, empty or
unreadable file, a file with no MAVLink or DataFlash content, a log without position
messages or a step frame asked of a log without agent records raise :class:`FlightLogError`
(a ``ValueError``) naming the file and what is missing; corrupt packets inside a readable
log are skipped and counted (``stats.bad_data``), an unreadable tail is noted in
``stats.truncated``. Reading is bounded in time (``read_log(time_budget_s=...)``): pymavlink
can loop on some damaged files, and a read past its budget keeps what it has or fails with
:class:`FlightLogError`.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import re
import signal
import struct
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

# pymavlink picks its parser from MAVLINK20 when the dialect is loaded; a MAVLink 2 parser
# also reads MAVLink 1 packets, so every log parses with it (pymavlink itself flips this
# variable when it meets a MAVLink 2 packet first).
os.environ.setdefault("MAVLINK20", "1")
import tempfile

from pymavlink import DFReader, mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

from visrl.core.io import atomic_path  # noqa: E402
from visrl.core.validation import check_choice, check_int, check_range  # noqa: E402

AUTOPILOT_COMPONENT = 1
"""MAV_COMP_ID_AUTOPILOT1: the emulated flight controller's telemetry."""
AGENT_COMPONENT = 191
"""MAV_COMP_ID_ONBOARD_COMPUTER: the learning agent's records."""
AGENT_INT_NAMES = ("episode", "step", "action", "state")
AGENT_FLOAT_NAMES = ("reward",)
TRAJECTORY_COLUMNS = ["time", "x", "y", "z", "roll", "pitch", "yaw"]
STEP_COLUMNS = ["episode", "step", "action", "state", "reward", "time"]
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
    """'tlog', 'dataflash-binary' or 'dataflash-text': the pymavlink reader that read it."""
    n_messages: int = 0
    """Valid messages parsed."""
    bad_data: int = 0
    """Corrupt packets (pymavlink BAD_DATA / bad CRC, DataFlash records that do not decode) skipped."""
    truncated: str | None = None
    """Why reading stopped before the end of the file, if it did."""
    counts: dict[str, int] = field(default_factory=dict)
    """Valid messages per type."""
    reader_notes: list[str] = field(default_factory=list)
    """What pymavlink's DataFlash reader printed about unreadable bytes (first 20 lines)."""
    tried: list[str] = field(default_factory=list)
    """Readers tried before the one that read the file, each with why it did not."""

    def summary(self) -> str:
        extra = f"; stopped early: {self.truncated}" if self.truncated else ""
        return f"{Path(self.path).name}: {self.format}, {self.n_messages} messages, {self.bad_data} corrupt packets skipped{extra}"


FORMATS = ("dataflash-binary", "dataflash-text", "tlog")
"""The readers :func:`read_log` can use (pymavlink's DFReader_binary, DFReader_text, mavlogfile)."""
_DF_FMT_HEADER = b"\xa3\x95\x80"  # DataFlash record header + the FMT type id
_BINARY_SCAN_BYTES = 1 << 20
_TEXT_SCAN_BYTES = 1 << 16


def _has_binary_fmt(head: bytes) -> bool:
    """True when ``head`` holds a self-consistent DataFlash FMT record (anywhere: junk may precede it).

    Consistent: its format letters are ones pymavlink knows (``DFReader.FORMAT_TO_STRUCT``) and the
    record length it declares is the size of that format plus the 3 header bytes.
    """
    body_struct = struct.Struct("<BB4s16s64s")
    i = head.find(_DF_FMT_HEADER)
    checked = 0
    while i != -1 and checked < 256:
        body = head[i + 3 : i + 3 + body_struct.size]
        if len(body) == body_struct.size:
            _tid, length, name, fmt, _cols = body_struct.unpack(body)
            name = name.split(b"\0", 1)[0]
            fmt = fmt.split(b"\0", 1)[0].decode("latin-1")
            if name and name.isalnum() and fmt and all(c in DFReader.FORMAT_TO_STRUCT for c in fmt):
                size = struct.calcsize("<" + "".join(DFReader.FORMAT_TO_STRUCT[c][0] for c in fmt))
                if size + 3 == length:
                    return True
        checked += 1
        i = head.find(_DF_FMT_HEADER, i + 1)
    return False


def candidate_formats(path: str | os.PathLike) -> list[str]:
    """The readers to try on a file, most likely first, judged from its content (never its name).

    DataFlash binary when a consistent FMT record appears in the first MiB; DataFlash text when
    ``FMT,`` appears in the first 64 KiB (pymavlink's own test, ``DFReader_is_text_log``, looks
    at 8,000 characters; banner lines may come first); a tlog always (last).
    """
    with open(path, "rb") as fh:
        head = fh.read(_BINARY_SCAN_BYTES)
    out = []
    if _has_binary_fmt(head):
        out.append("dataflash-binary")
    if b"FMT," in head[:_TEXT_SCAN_BYTES]:
        out.append("dataflash-text")
    out.append("tlog")
    return out


class _ReadTimeout(BaseException):
    """Raised by the SIGALRM handler when a read exceeds its time budget.

    A ``BaseException`` so that pymavlink's ``except Exception`` clauses cannot swallow it.
    """


@contextlib.contextmanager
def _alarms_blocked():
    """Hold SIGALRM back while restoring file descriptors (delivered once this exits)."""
    can = hasattr(signal, "pthread_sigmask") and threading.current_thread() is threading.main_thread()
    if can:
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGALRM})
    try:
        yield
    finally:
        if can:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGALRM})


@contextlib.contextmanager
def _time_budget(seconds: float):
    """Raise :class:`_ReadTimeout` in the main thread after ``seconds`` (no-op elsewhere).

    pymavlink can loop forever on some damaged files (e.g. its pure-Python DataFlash indexer
    on an FMT record declaring length 0); the alarm interrupts such a loop. A timer already
    set by the caller is restored afterwards.
    """
    usable = hasattr(signal, "setitimer") and threading.current_thread() is threading.main_thread()
    if not usable:
        yield
        return

    def _on_alarm(signum, frame):
        raise _ReadTimeout()

    t0 = time.monotonic()
    old_handler = signal.signal(signal.SIGALRM, _on_alarm)
    old_delay, old_interval = signal.setitimer(signal.ITIMER_REAL, max(seconds, 1e-3))
    try:
        yield
    finally:
        for _ in range(5):  # an alarm due just now may still interrupt this cleanup once: retry
            try:
                signal.setitimer(signal.ITIMER_REAL, 0)
                signal.signal(signal.SIGALRM, old_handler)
                break
            except _ReadTimeout:
                continue
        if old_delay > 0:
            signal.setitimer(signal.ITIMER_REAL, max(old_delay - (time.monotonic() - t0), 1e-3), old_interval)


@contextlib.contextmanager
def _capture_fd_output(sink: io.StringIO):
    """Capture what compiled code writes straight to file descriptors 1 and 2.

    pymavlink's Cython DataFlash indexer prints complaints about junk bytes from C, which
    ``contextlib.redirect_stderr`` cannot catch.
    """

    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except Exception:
            pass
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
            with _alarms_blocked():
                for fd, copy in saved:
                    os.dup2(copy, fd)
                    os.close(copy)
            tmp.seek(0)
            sink.write(tmp.read().decode("utf-8", "replace"))


def _open(path: Path, fmt: str, chatter: io.StringIO):
    """Open ``path`` with the pymavlink reader for ``fmt`` (its complaints go to ``chatter``)."""
    with contextlib.redirect_stdout(chatter), contextlib.redirect_stderr(chatter):
        if fmt == "dataflash-binary":
            with _capture_fd_output(chatter):
                return DFReader.DFReader_binary(str(path))
        if fmt == "dataflash-text":
            return DFReader.DFReader_text(str(path))
        if mavutil.mavlink.WIRE_PROTOCOL_VERSION != "2.0":  # mavutil was loaded before MAVLINK20 was set
            os.environ["MAVLINK20"] = "1"
            mavutil.set_dialect(mavutil.current_dialect)
        return mavutil.mavlogfile(str(path), robust_parsing=True)


_ASCII_ONLY = bytes(range(128)) + b"?" * 128


class _NotThisFormat(Exception):
    """One reader could not read the file (the next one is tried)."""


def _valid_dataflash_format(tid, name, length, fmt, columns, check_length: bool = True) -> bool:
    """Whether pymavlink can build a reader format from these FMT fields (its own DFFormat);
    binary records must also declare the length their format has."""
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            f = DFReader.DFFormat(int(tid), name, int(length), fmt, columns)
        return bool(f.name) and (not check_length or struct.calcsize(f.msg_struct) + 3 == int(length))
    except Exception:
        return False


def _repaired_dataflash(raw: bytes, fmt: str) -> tuple[bytes, list[str]]:
    """A copy pymavlink's DataFlash readers can open, with notes on what was changed.

    pymavlink gives up on the whole file at the first FMT record it cannot parse, and its text
    reader at the first byte that is not UTF-8. Text: non-ASCII bytes become '?' and FMT lines
    pymavlink cannot parse are dropped; binary: the header of such an FMT record is blanked,
    so the reader skips it as junk. Records of the dropped types are then skipped too.
    """
    notes = []
    if fmt == "dataflash-text":
        n_bad = len(raw) - len(raw.translate(None, bytes(range(128, 256))))
        if n_bad:
            raw = raw.translate(_ASCII_ONLY)
            notes.append(f"{n_bad} non-ASCII bytes read as '?'")
        lines = raw.split(b"\n")
        kept, dropped = [], 0
        for line in lines:
            if line.startswith(b"FMT,"):
                sep = ", " if line.startswith(b"FMT, ") else ","
                parts = line.decode("ascii").rstrip().split(sep)
                if len(parts) < 6 or not _valid_dataflash_format(
                    parts[1], parts[3], parts[2], parts[4], sep.join(parts[5:]), False
                ):
                    dropped += 1
                    continue
            kept.append(line)
        if dropped:
            raw = b"\n".join(kept)
            notes.append(f"{dropped} FMT lines pymavlink cannot parse dropped")
        return raw, notes
    body_struct = struct.Struct("<BB4s16s64s")
    out = bytearray(raw)
    blanked = 0
    i = raw.find(_DF_FMT_HEADER)
    while i != -1:
        body = raw[i + 3 : i + 3 + body_struct.size]
        if len(body) == body_struct.size:
            tid, length, name, f, cols = body_struct.unpack(body)
            if not _valid_dataflash_format(
                tid, DFReader.null_term(name), length, DFReader.null_term(f), DFReader.null_term(cols)
            ):
                out[i : i + 3] = b"\0\0\0"
                blanked += 1
        i = raw.find(_DF_FMT_HEADER, i + 1)
    if blanked:
        notes.append(f"{blanked} FMT records pymavlink cannot parse skipped")
    return bytes(out), notes


class _OpenFailed(Exception):
    """pymavlink's reader raised while opening (indexing) the file."""


def _read_once(
    source: Path,
    fmt: str,
    types: set[str] | None,
    deadline: float,
    max_messages: int | None,
    stats: ReadStats,
    rows: dict,
    chatter: io.StringIO,
) -> None:
    conn = None
    try:
        with _time_budget(deadline - time.monotonic()):
            try:
                conn = _open(source, fmt, chatter)
            except Exception as exc:  # pymavlink raises anything from struct.error to IndexError on junk
                raise _OpenFailed(f"{type(exc).__name__}: {exc}") from exc
            try:
                _recv_all(conn, stats, rows, types, fmt.startswith("dataflash"), chatter, deadline, max_messages)
            finally:
                close = getattr(conn, "close", None)
                if close is not None:
                    try:
                        close()
                    except Exception:
                        pass
    except _ReadTimeout:
        if conn is None:
            raise _NotThisFormat(f"time budget exhausted while opening the file ({fmt} reader)") from None
        stats.truncated = f"time budget exhausted after {stats.n_messages} messages"


def _read_as(path: Path, fmt: str, types: set[str] | None, deadline: float, max_messages: int | None) -> FlightLog:
    """Read the whole file with one reader; :class:`_NotThisFormat` when it yields no message.

    A DataFlash log that pymavlink cannot open, or whose text it cannot decode, is read once more
    from a repaired copy (:func:`_repaired_dataflash`); ``stats.reader_notes`` says what changed.
    """
    is_df = fmt.startswith("dataflash")
    stats = ReadStats(path=str(path), format=fmt)
    chatter = io.StringIO()  # DFReader prints complaints about junk bytes; keep them off the console
    rows: dict[str, list[dict]] = {}
    try:
        _read_once(path, fmt, types, deadline, max_messages, stats, rows, chatter)
    except (_OpenFailed, UnicodeDecodeError) as exc:
        if not is_df:
            raise _NotThisFormat(str(exc)) from None

        fixed, notes = _repaired_dataflash(path.read_bytes(), fmt)
        if not notes:
            raise _NotThisFormat(str(exc) if isinstance(exc, _OpenFailed) else "undecodable bytes") from None
        stats = ReadStats(path=str(path), format=fmt, reader_notes=notes)
        rows = {}
        with tempfile.TemporaryDirectory(prefix="visrl-log-") as tmp:
            source = Path(tmp) / path.name
            source.write_bytes(fixed)
            try:
                _read_once(source, fmt, types, deadline, max_messages, stats, rows, chatter)
            except (_OpenFailed, UnicodeDecodeError) as exc2:
                raise _NotThisFormat(f"{exc2} (also after: {'; '.join(notes)})") from None
    stats.reader_notes += [line for line in chatter.getvalue().splitlines() if line.strip()][:20]
    if stats.n_messages == 0:
        raise _NotThisFormat(f"no valid messages ({stats.bad_data} corrupt packets)")
    if is_df:
        _dataflash_times(rows)
    for rs in rows.values():
        for r in rs:
            r.pop("_ts", None)
    return FlightLog(path, stats, rows)


def _recv_all(
    conn,
    stats: ReadStats,
    rows: dict,
    types,
    is_df: bool,
    chatter: io.StringIO,
    deadline: float,
    max_messages: int | None,
) -> None:
    order = 0
    while True:
        if max_messages is not None and stats.n_messages >= max_messages:
            stats.truncated = f"stopped at max_messages={max_messages}"
            break
        if (stats.n_messages + stats.bad_data) % 512 == 0 and time.monotonic() > deadline:
            stats.truncated = f"time budget exhausted after {stats.n_messages} messages"
            break
        before = _reader_position(conn)
        try:
            with contextlib.redirect_stdout(chatter), contextlib.redirect_stderr(chatter):
                msg = conn.recv_match()
        except UnicodeDecodeError:
            raise
        except Exception as exc:
            after = _reader_position(conn)
            if before is not None and after is not None and after > before:
                # a record pymavlink could not decode (e.g. a damaged number in a text log); the
                # reader has moved past it: count it and go on
                stats.bad_data += 1
                continue
            stats.truncated = f"{type(exc).__name__}: {exc}"  # corrupt tail: keep what was read
            break
        if msg is None:
            break
        try:
            mtype = msg.get_type()
            if mtype == "BAD_DATA" or mtype.startswith("UNKNOWN_"):
                # corrupt packet, or noise that happened to pass a CRC with an unknown id
                stats.bad_data += 1
                continue
            keep = not (is_df and mtype in ("FMT", "FMTU", "UNIT", "MULT")) and (types is None or mtype in types)
            row = msg.to_dict() if keep else None  # decodes the fields: a damaged record fails here
            ts = float(msg._timestamp)
            if keep and not is_df:
                row["src_system"] = msg.get_srcSystem()
                row["src_component"] = msg.get_srcComponent()
        except UnicodeDecodeError:
            raise
        except Exception:
            stats.bad_data += 1
            continue
        stats.n_messages += 1
        stats.counts[mtype] = stats.counts.get(mtype, 0) + 1
        if not keep:
            continue
        row["time"] = ts
        row["_ts"] = ts
        row["_order"] = order
        order += 1
        rows.setdefault(mtype, []).append(row)


def _reader_position(conn) -> int | None:
    """Where a pymavlink reader is in its file (DataFlash: ``offset``; tlog: the file position)."""
    try:
        if isinstance(conn, DFReader.DFReader):
            return int(conn.offset)
        f = getattr(conn, "f", None)
        return int(f.tell()) if f is not None else None
    except Exception:
        return None


def _boot_seconds(mtype: str, row: dict) -> float | None:
    """A DataFlash row's boot-clock time [s], or None when the row has no boot stamp.

    ``TimeUS`` (microseconds since boot); in older logs ``TimeMS`` (milliseconds since boot),
    except in GPS records, where ``TimeMS`` is the GPS time of week and ``T`` the boot time.
    """
    for key, scale in (("TimeUS", 1e-6),) + ((("T", 1e-3),) if mtype.startswith("GPS") else (("TimeMS", 1e-3),)):
        v = row.get(key)
        if isinstance(v, (int, float)) and math.isfinite(v):
            return float(v) * scale
    return None


def _dataflash_times(rows: dict[str, list[dict]]) -> None:
    """Row times on the log's boot clock (pymavlink's message timestamps can be stretched by
    late GPS records); rows without a boot stamp get pymavlink's timestamp shifted onto it."""
    offsets = []
    unstamped = []
    for mtype, rs in rows.items():
        for r in rs:
            boot = _boot_seconds(mtype, r)
            if boot is None:
                unstamped.append(r)
            else:
                r["time"] = boot
                offsets.append(r["_ts"] - boot)
    shift = float(np.median(offsets)) if offsets else 0.0
    for r in unstamped:
        r["time"] = r["_ts"] - shift


POSITION_SOURCES = (
    "LOCAL_POSITION_NED",
    "XKF1",
    "NKF1",
    "EKF1",
    "GLOBAL_POSITION_INT",
    "POS",
    "GPS_RAW_INT",
    "GPS",
    "NTUN",
)
"""Position messages :meth:`FlightLog.positions` uses, in order of preference: MAVLink's local
NED estimate; the DataFlash EKF3 / EKF2 / EKF1 local position (PN, PE, PD); the fused global
position (MAVLink GLOBAL_POSITION_INT, DataFlash POS); a raw GPS fix (MAVLink GPS_RAW_INT,
DataFlash GPS, also the older TimeMS-stamped GPS); older ArduCopter's inertial-nav position
NTUN (PosX, PosY in cm from home, height from CTUN Alt)."""
POSITION_COLUMNS = ["time", "x", "y", "z", "vn", "ve", "position_source"]


def _num(df: pd.DataFrame, col: str) -> np.ndarray:
    """A column as float (NaN where a damaged record holds something that is not a number)."""
    return pd.to_numeric(df[col], errors="coerce").to_numpy(dtype=float)


def _has_cols(df: pd.DataFrame, *cols: str) -> bool:
    return all(c in df.columns for c in cols)


def _with_fix(lat: np.ndarray, lon: np.ndarray) -> np.ndarray:
    return np.isfinite(lat) & np.isfinite(lon) & ((lat != 0) | (lon != 0)) & (np.abs(lat) <= 90) & (np.abs(lon) <= 180)


def _height_from(df: pd.DataFrame, rel_cols: tuple[str, ...], abs_col: str | None, scale: float = 1.0) -> np.ndarray:
    """Height above the start [m]: a relative-altitude column if present, else absolute minus the first."""
    for c in rel_cols:
        if c in df.columns:
            return _num(df, c) * scale
    if abs_col is not None and abs_col in df.columns:
        a = _num(df, abs_col) * scale
        ok = np.flatnonzero(np.isfinite(a))
        return a - a[ok[0]] if len(ok) else a
    return np.full(len(df), np.nan)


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

    def _source_frame(self, name: str) -> pd.DataFrame | None:
        """time, x, y, z [m, local NED], vn, ve [m/s, NaN when not logged] from one source; None if unusable."""
        df = self.messages(name)
        if name in ("LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "GPS_RAW_INT"):
            df = _main_source(df)
        nan = np.full(len(df), np.nan)
        if name == "LOCAL_POSITION_NED":
            if not _has_cols(df, "x", "y", "z"):
                return None
            vn, ve = (_num(df, "vx"), _num(df, "vy")) if _has_cols(df, "vx", "vy") else (nan, nan)
            return pd.DataFrame(
                {
                    "time": _num(df, "time"),
                    "x": _num(df, "x"),
                    "y": _num(df, "y"),
                    "z": _num(df, "z"),
                    "vn": vn,
                    "ve": ve,
                }
            )
        if name in ("XKF1", "NKF1", "EKF1"):
            if not _has_cols(df, "PN", "PE", "PD"):
                return None
            if "C" in df.columns:  # EKF3 logs one row per core: keep the first core
                c = _num(df, "C")
                df = df[c == np.nanmin(c)] if np.isfinite(c).any() else df
            vn, ve = (_num(df, "VN"), _num(df, "VE")) if _has_cols(df, "VN", "VE") else (nan[: len(df)], nan[: len(df)])
            return pd.DataFrame(
                {
                    "time": _num(df, "time"),
                    "x": _num(df, "PN"),
                    "y": _num(df, "PE"),
                    "z": _num(df, "PD"),
                    "vn": vn,
                    "ve": ve,
                }
            )
        if name == "NTUN":
            if not _has_cols(df, "PosX", "PosY"):
                return None
            t = _num(df, "time")
            z = np.full(len(df), np.nan)
            if self.has("CTUN"):  # NTUN has no height: take CTUN's altitude at the nearest time
                ct = self.messages("CTUN")
                col = next((c for c in ("Alt", "BarAlt") if c in ct.columns), None)
                if col is not None:
                    ct = pd.DataFrame({"time": _num(ct, "time"), "alt": _num(ct, col)}).dropna().sort_values("time")
                    if len(ct):
                        order = np.argsort(t, kind="stable")
                        ok = np.isfinite(t[order])
                        q = pd.DataFrame({"time": t[order][ok], "_i": order[ok]})
                        m = pd.merge_asof(q, ct, on="time", direction="nearest")
                        z[m["_i"].to_numpy()] = -m["alt"].to_numpy()
            vn, ve = (
                (_num(df, "VelX") / 100.0, _num(df, "VelY") / 100.0) if _has_cols(df, "VelX", "VelY") else (nan, nan)
            )
            return pd.DataFrame(
                {"time": t, "x": _num(df, "PosX") / 100.0, "y": _num(df, "PosY") / 100.0, "z": z, "vn": vn, "ve": ve}
            )
        # latitude / longitude sources: keep the samples with a fix
        lat_c, lon_c, scale = (
            ("lat", "lon", 1e-7) if name in ("GLOBAL_POSITION_INT", "GPS_RAW_INT") else ("Lat", "Lng", 1.0)
        )
        if not _has_cols(df, lat_c, lon_c):
            return None
        lat, lon = _num(df, lat_c) * scale, _num(df, lon_c) * scale
        ok = _with_fix(lat, lon)
        if name == "GPS_RAW_INT" and "fix_type" in df.columns:
            ok &= _num(df, "fix_type") >= 3  # 3: 3D fix
        if name == "GPS" and "Status" in df.columns:
            ok &= _num(df, "Status") >= 3  # 3: 3D fix
        if not ok.any():
            return None
        df, lat, lon = df[ok], lat[ok], lon[ok]
        vn = ve = np.full(len(df), np.nan)
        if name == "GLOBAL_POSITION_INT":
            h = _height_from(df, ("relative_alt",), "alt", 1e-3)
            if _has_cols(df, "vx", "vy"):
                vn, ve = _num(df, "vx") / 100.0, _num(df, "vy") / 100.0
        elif name == "GPS_RAW_INT":
            h = _height_from(df, (), "alt", 1e-3)
            if _has_cols(df, "vel", "cog"):
                vel, cog = _num(df, "vel"), _num(df, "cog")
                known = (vel != 65535) & (cog != 65535)  # UINT16_MAX: unknown
                vn = np.where(known, vel / 100.0 * np.cos(np.radians(cog / 100.0)), np.nan)
                ve = np.where(known, vel / 100.0 * np.sin(np.radians(cog / 100.0)), np.nan)
        else:  # DataFlash POS, GPS
            h = _height_from(df, ("RelAlt", "RAlt"), "Alt")
            if name == "GPS" and _has_cols(df, "Spd", "GCrs"):
                spd, crs = _num(df, "Spd"), np.radians(_num(df, "GCrs"))
                vn, ve = spd * np.cos(crs), spd * np.sin(crs)
        north, east = _flat_earth(lat, lon)
        return pd.DataFrame({"time": _num(df, "time"), "x": north, "y": east, "z": -h, "vn": vn, "ve": ve})

    def positions(self, source: str | None = None) -> pd.DataFrame:
        """Position samples from the log's best position source (or the one named).

        Columns: time [s], x, y, z [m, local NED: x north, y east, z down; latitude/longitude
        sources as a flat-earth frame around their first fix, height above the start], vn, ve
        [m/s, the logged horizontal velocity, NaN where the source has none] and
        ``position_source`` (the message type used: a column, so it survives ``pd.concat``).
        Rows whose time or horizontal position is not a finite number are dropped.
        """
        if source is not None:
            check_choice("source", source, POSITION_SOURCES)
        names = [source] if source is not None else self.position_sources()
        for name in names:
            if not self.has(name):
                break
            frame = self._source_frame(name)
            if frame is None:
                continue
            frame = frame[np.isfinite(frame["time"]) & np.isfinite(frame["x"]) & np.isfinite(frame["y"])]
            if len(frame):
                frame = frame.sort_values("time", kind="stable").reset_index(drop=True)
                return frame.assign(position_source=name)[POSITION_COLUMNS]
        wanted = source or ", ".join(POSITION_SOURCES)
        raise FlightLogError(
            f"flight log {self.path}: no position messages ({wanted}) with usable samples; "
            f"types present: {', '.join(self.types()) or 'none'}"
        )

    def attitude(self) -> pd.DataFrame:
        """time, roll, pitch, yaw [rad] (and yawspeed [rad/s] or des_yaw [rad] where the log has them)."""
        if self.has("ATT"):
            df = self.messages("ATT")
            if not _has_cols(df, "Roll", "Pitch", "Yaw"):
                raise FlightLogError(f"flight log {self.path}: ATT messages without Roll, Pitch, Yaw")
            out = pd.DataFrame({"time": _num(df, "time")})
            for col in ("Roll", "Pitch", "Yaw"):
                out[col.lower()] = np.deg2rad(_num(df, col))
            des = next((c for c in ("DesYaw", "NavYaw") if c in df.columns), None)  # NavYaw: ArduCopter 3.1
            if des is not None:
                out["des_yaw"] = wrap_angle(np.deg2rad(_num(df, des)))
            out["yaw"] = wrap_angle(out["yaw"].to_numpy())
        elif self.has("ATTITUDE"):
            df = _main_source(self.messages("ATTITUDE"))
            if not _has_cols(df, "roll", "pitch", "yaw"):
                raise FlightLogError(f"flight log {self.path}: ATTITUDE messages without roll, pitch, yaw")
            out = pd.DataFrame({c: _num(df, c) for c in ("time", "roll", "pitch", "yaw")})
            out["yawspeed"] = _num(df, "yawspeed") if "yawspeed" in df.columns else np.nan
        else:
            raise FlightLogError(f"flight log {self.path}: no attitude messages (ATTITUDE or ATT)")
        out = out[np.isfinite(out["time"])].sort_values("time", kind="stable").reset_index(drop=True)
        if not len(out):
            raise FlightLogError(f"flight log {self.path}: no attitude samples with a valid time")
        return out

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
    for fmt in candidates:
        try:
            log = _read_as(path, fmt, types, deadline, max_messages)
        except _NotThisFormat as exc:
            tried.append(f"{fmt}: {exc}")
            continue
        except OSError as exc:
            raise FlightLogError(f"flight log {path} cannot be read: {exc}") from exc
        log.stats.tried = tried
        return log
    raise FlightLogError(
        f"flight log {path}: no valid MAVLink or DataFlash messages found "
        f"({size} bytes; tried {'; '.join(tried)}) - not a tlog/DataFlash log, or truncated"
    )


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


REAL_LOG_DIR_ENV = "VISRL_REAL_LOG_DIR"
"""Environment variable naming another folder with the third-party logs (e.g. from a git worktree)."""


def real_log_dir() -> Path:
    """``../shared/data/flightlogs`` relative to the project root, or ``$VISRL_REAL_LOG_DIR`` (may not exist)."""
    override = os.environ.get(REAL_LOG_DIR_ENV)
    if override:
        return Path(override).expanduser().resolve()
    return (Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "flightlogs").resolve()


def real_log_paths() -> list[Path]:
    """The third-party logs that are present (empty list when the folder is absent)."""
    folder = real_log_dir()
    return [folder / n for n in REAL_LOG_NAMES if (folder / n).is_file()]
