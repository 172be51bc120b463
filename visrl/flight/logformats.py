"""Flight-log readers: the content sniffing that picks the readers to try, the wall-clock budget,
PX4 ULog through pyulog, MAVLink tlogs and ArduPilot DataFlash logs (binary and text) through
pymavlink, with the work-arounds real logs need, each saying why (made on pymavlink 2.4.50;
pymavlink itself is never patched):

- DataFlash: pymavlink gives up on the whole file at the first FMT record it cannot parse, and
  its text reader at the first byte that is not UTF-8: such a log is read once more from a
  repaired copy (:func:`_repaired_dataflash`).
- ArduCopter 3.0.x DataFlash: its GPS record has a ``Time`` field only (GPS milliseconds of the
  week), on which pymavlink's clock dies (:class:`_GpsTimeClock`); that ``Time`` is the log's
  only clock and becomes its time axis (:func:`_dataflash_times`).
- tlog: ``mavutil.mavlogfile`` loses the stream after some junk (e.g. a console boot banner
  written as one-byte records); ``mavutil.mavmmaplog`` (pymavlink's ``mavlogdump.py`` reader)
  resynchronises, so :func:`visrl.flight.flightlog.read_log` tries it when the first finds nothing.
"""

from __future__ import annotations

import contextlib
import io
import itertools
import math
import os
import signal
import struct
import tempfile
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

from pymavlink import DFReader, mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402, F401  (the writer's dialect)
from pyulog import ULog  # noqa: E402

from visrl.core.native import fds_captured  # noqa: E402


class FlightLogError(ValueError):
    """A flight log that cannot be read or lacks what was asked of it (message names the file)."""


class NotThisFormat(Exception):
    """One reader could not read the file (the next one is tried)."""


@dataclass
class ReadStats:  # what reading a log found, and skipped
    path: str
    # the reader that read it: "ulog" (pyulog), "dataflash-binary", "dataflash-text" (pymavlink's
    # DFReader), "tlog" (mavutil.mavlogfile), "tlog-mmap" (mavutil.mavmmaplog, which resynchronises)
    format: str
    n_messages: int = 0  # valid messages parsed
    bad_data: int = 0  # corrupt packets (BAD_DATA, bad CRC, records that do not decode) skipped
    truncated: str | None = None  # why reading stopped before the end of the file, if it did
    counts: dict[str, int] = field(default_factory=dict)  # valid messages per type
    reader_notes: list[str] = field(default_factory=list)  # what the reader said about unreadable bytes
    implausible: dict[str, int] = field(default_factory=dict)  # position rows dropped, per source

    def summary(self) -> str:
        extra = f"; stopped early: {self.truncated}" if self.truncated else ""
        dropped = sum(self.implausible.values())
        extra += f"; {dropped} implausible positions dropped" if dropped else ""
        return f"{Path(self.path).name}: {self.format}, {self.n_messages} messages, {self.bad_data} corrupt packets skipped{extra}"


ULOG_MAGIC = b"ULog\x01\x12\x35"  # the first 7 bytes of every PX4 ULog file (the 8th: the format version)
DF_FMT_HEADER = b"\xa3\x95\x80"  # DataFlash record header + the FMT type id
_FMT_BODY = struct.Struct("<BB4s16s64s")  # type id, length, name, format, columns


def fmt_records(raw: bytes):  # (offset, type id, length, name, format, columns) of each binary FMT record
    i = raw.find(DF_FMT_HEADER)
    while i != -1:
        body = raw[i + 3 : i + 3 + _FMT_BODY.size]
        if len(body) == _FMT_BODY.size:
            yield (i, *_FMT_BODY.unpack(body))
        i = raw.find(DF_FMT_HEADER, i + 1)


def pymavlink_format(tid, name, length, fmt, columns, check_length: bool = True) -> bool:
    """Whether pymavlink can build a reader format from these FMT fields (its own DFFormat);
    binary records must also declare the length their format has."""
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            f = DFReader.DFFormat(int(tid), name, int(length), fmt, columns)
        return bool(f.name) and (not check_length or struct.calcsize(f.msg_struct) + 3 == int(length))
    except Exception:
        return False


def candidate_formats(path: str | os.PathLike) -> list[str]:
    """The readers to try on a file, most likely first, judged from its content (never its name):
    the ULog magic, a PX4 ULog only; DataFlash binary when a consistent FMT record (known format
    letters, declared length = format size + 3) is among the first 256 in the first MiB (junk may
    precede it); DataFlash text when ``FMT,`` is in the first 64 KiB (banner lines may come first:
    pymavlink's own test looks at 8,000 characters); a tlog always."""
    with open(path, "rb") as fh:
        head = fh.read(1 << 20)
    if head.startswith(ULOG_MAGIC):
        return ["ulog"]
    out = []
    for _, tid, length, name, fmt, _ in itertools.islice(fmt_records(head), 256):
        name, fmt = name.split(b"\0", 1)[0], fmt.split(b"\0", 1)[0]
        if name.isalnum() and fmt and pymavlink_format(tid, name, length, fmt.decode("latin-1"), ""):
            out.append("dataflash-binary")
            break
    if b"FMT," in head[: 1 << 16]:
        out.append("dataflash-text")
    return out + ["tlog", "tlog-mmap"]


class ReadTimeout(BaseException):
    """A read past its time budget (a ``BaseException``: pymavlink's ``except Exception`` cannot swallow it)."""


@contextlib.contextmanager
def time_budget(seconds: float):
    """Raise :class:`ReadTimeout` in the main thread after ``seconds`` (no-op elsewhere; a caller's timer
    is restored): pymavlink can loop forever on some damaged files (e.g. its DataFlash indexer on an FMT
    record declaring length 0), and so can pyulog."""
    if not (hasattr(signal, "setitimer") and threading.current_thread() is threading.main_thread()):
        yield
        return

    def _on_alarm(_signum, _frame):
        raise ReadTimeout()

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
            except ReadTimeout:
                continue
        if old_delay > 0:
            signal.setitimer(signal.ITIMER_REAL, max(old_delay - (time.monotonic() - t0), 1e-3), old_interval)


@contextlib.contextmanager
def captured_output(sink: io.StringIO, fds: bool = False):
    """A reader's complaints into ``sink``; with ``fds`` also what compiled code writes to file descriptors
    1 and 2 (pymavlink's Cython DataFlash indexer prints from C, which ``redirect_stderr`` cannot catch)."""
    with contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
        with fds_captured(sink) if fds else contextlib.nullcontext():
            yield


def notes(chatter: io.StringIO) -> list[str]:  # the first 20 non-blank lines a reader printed
    return [line for line in chatter.getvalue().splitlines() if line.strip()][:20]


def read_ulog(
    path: Path, types: set[str] | None, deadline: float
) -> tuple[ReadStats, dict[str, pd.DataFrame], dict[str, object]]:
    """(stats, a frame per topic, header info) of a PX4 ULog: each topic's first instance (``multi_id``
    0, the controllers') with ``time`` [s since boot]; info: the header's strings, ``MAV_TYPE``."""
    chatter = io.StringIO()  # pyulog prints its complaints about damaged bytes
    try:
        with time_budget(deadline - time.monotonic()), captured_output(chatter):
            ulog = ULog(str(path), sorted(types) if types is not None else None)
    except ReadTimeout:
        raise FlightLogError(f"flight log {path}: PX4 ULog: time budget exhausted while pyulog read it") from None
    except Exception as exc:  # pyulog raises anything from struct.error to IndexError on a damaged file
        raise FlightLogError(
            f"flight log {path}: PX4 ULog that pyulog cannot read: {type(exc).__name__}: {exc}"
        ) from exc
    stats = ReadStats(path=str(path), format="ulog", reader_notes=notes(chatter))
    frames: dict[str, pd.DataFrame] = {}
    for data in ulog.data_list:
        n = len(data.data.get("timestamp", ()))
        if data.multi_id != 0 or n == 0:
            continue
        cols = {k: np.asarray(v) for k, v in data.data.items()}
        frame = pd.DataFrame(cols)
        frame.insert(0, "time", cols["timestamp"].astype(float) * 1e-6)
        frames[data.name] = frame
        stats.counts[data.name] = n
        stats.n_messages += n
    if not frames:
        raise FlightLogError(f"flight log {path}: PX4 ULog with no logged data")
    info: dict[str, object] = {k: v for k, v in ulog.msg_info_dict.items() if isinstance(v, str)}
    if "MAV_TYPE" in ulog.initial_parameters:
        info["MAV_TYPE"] = int(ulog.initial_parameters["MAV_TYPE"])
    return stats, frames, info


# -- pymavlink: tlogs and DataFlash logs ------------------------------------------------------

_GPS_CLOCK_FIELDS = {"Week", "GWk", "GMS", "Wk", "TWk", "GPSTime", "TimeUS", "TimeMS", "T"}


class _GpsTimeClock(DFReader.DFReaderClock_gps_interpolated):
    """pymavlink's GPS-interpolated clock run on the bare ``Time`` [ms] of ArduCopter 3.0.x's GPS record
    (``Status,Time,NSats,...``): pymavlink 2.4.50's own finds no week number there and raises a TypeError."""

    def gps_message_arrived(self, m):
        ms = getattr(m, "Time", None)
        if not _finite(ms):
            return
        t = ms * 0.001
        deltat = t - self.timebase
        if deltat <= 0:
            return
        for mtype, count in self.counts_since_gps.items():  # as pymavlink's own method does
            self.msg_rate[mtype] = max(self.msg_rate.get(mtype, 0.0), count / deltat)
        self.msg_rate["IMU"] = 50.0
        self.timebase = t
        self.counts_since_gps = {}


class _GpsTimeFieldMixin:  # a DataFlash reader clocking a log whose GPS record has only Time
    def init_clock(self):
        gps = next((f for f in self.formats.values() if getattr(f, "name", None) == "GPS"), None)
        cols = set(getattr(gps, "columns", None) or ())
        if gps is None or "Time" not in cols or cols & _GPS_CLOCK_FIELDS:
            return super().init_clock()
        self.clock = None  # no clock while looking for the first fix (pymavlink's own init does the same)
        self._rewind(keep_messages=True)
        first = self.recv_match(type="GPS")
        clock = _GpsTimeClock()
        ms = getattr(first, "Time", None)
        if _finite(ms):
            clock.set_timebase(ms * 0.001)  # records before the first fix: just after its time
        self.clock = clock
        self._rewind(keep_messages=True)
        return None


class _DFText(_GpsTimeFieldMixin, DFReader.DFReader_text):
    pass


class _DFBinary(_GpsTimeFieldMixin, DFReader.DFReader_binary):
    pass


def _open(path: Path, fmt: str, chatter: io.StringIO):
    with captured_output(chatter, fds=fmt == "dataflash-binary"):
        if fmt == "dataflash-binary":
            return _DFBinary(str(path))
        if fmt == "dataflash-text":
            return _DFText(str(path))
        if mavutil.mavlink.WIRE_PROTOCOL_VERSION != "2.0":  # mavutil was loaded before MAVLINK20 was set
            os.environ["MAVLINK20"] = "1"
            mavutil.set_dialect(mavutil.current_dialect)
        if fmt == "tlog-mmap":
            return mavutil.mavmmaplog(str(path))
        return mavutil.mavlogfile(str(path), robust_parsing=True)


def _repaired_dataflash(raw: bytes, fmt: str) -> tuple[bytes, list[str]]:
    """A copy pymavlink can open, and what changed: text: non-ASCII bytes read as '?', FMT lines it
    cannot parse dropped; binary: such an FMT record's header blanked (junk)."""
    changes = []
    if fmt == "dataflash-text":
        n_bad = len(raw) - len(raw.translate(None, bytes(range(128, 256))))
        if n_bad:
            raw = raw.translate(bytes(range(128)) + b"?" * 128)
            changes.append(f"{n_bad} non-ASCII bytes read as '?'")
        kept, dropped = [], 0
        for line in raw.split(b"\n"):
            if line.startswith(b"FMT,"):
                sep = ", " if line.startswith(b"FMT, ") else ","
                parts = line.decode("ascii").rstrip().split(sep)
                if len(parts) < 6 or not pymavlink_format(
                    parts[1], parts[3], parts[2], parts[4], sep.join(parts[5:]), False
                ):
                    dropped += 1
                    continue
            kept.append(line)
        if dropped:
            raw = b"\n".join(kept)
            changes.append(f"{dropped} FMT lines pymavlink cannot parse dropped")
        return raw, changes
    out = bytearray(raw)
    blanked = 0
    nt = DFReader.null_term
    for i, tid, length, name, f, cols in fmt_records(raw):
        if not pymavlink_format(tid, nt(name), length, nt(f), nt(cols)):
            out[i : i + 3] = b"\0\0\0"
            blanked += 1
    if blanked:
        changes.append(f"{blanked} FMT records pymavlink cannot parse skipped")
    return bytes(out), changes


def read_with_pymavlink(
    path: Path, fmt: str, types: set[str] | None, deadline: float
) -> tuple[ReadStats, dict[str, list[dict]]]:
    """(stats, rows per message type) of one reader, :class:`NotThisFormat` when it yields nothing; a
    DataFlash log pymavlink cannot open or decode is read once more from a repaired copy."""
    is_df = fmt.startswith("dataflash")
    chatter = io.StringIO()
    try:
        stats, rows = _read_once(path, fmt, types, deadline, chatter, [])
    except (_OpenFailed, UnicodeDecodeError) as exc:
        why = str(exc) if isinstance(exc, _OpenFailed) or not is_df else "undecodable bytes"
        fixed, changes = _repaired_dataflash(path.read_bytes(), fmt) if is_df else (b"", [])
        if not changes:
            raise NotThisFormat(why) from None
        with tempfile.TemporaryDirectory(prefix="visrl-log-") as tmp:
            source = Path(tmp) / path.name
            source.write_bytes(fixed)
            try:
                stats, rows = _read_once(source, fmt, types, deadline, chatter, changes)
            except (_OpenFailed, UnicodeDecodeError) as exc2:
                raise NotThisFormat(f"{exc2} (also after: {'; '.join(changes)})") from None
        stats.path = str(path)
    stats.reader_notes += notes(chatter)
    if stats.n_messages == 0:
        raise NotThisFormat(f"no valid messages ({stats.bad_data} corrupt packets)")
    if is_df:
        _dataflash_times(rows)
    else:
        _tlog_times(rows, stats)
    for rs in rows.values():
        for r in rs:
            r.pop("_ts", None)
    return stats, rows


class _OpenFailed(Exception):
    """pymavlink's reader raised while opening (indexing) the file."""


def _read_once(source: Path, fmt, types, deadline, chatter, changes):
    stats = ReadStats(path=str(source), format=fmt, reader_notes=list(changes))
    rows: dict[str, list[dict]] = {}
    conn = None
    try:
        with time_budget(deadline - time.monotonic()):
            try:
                conn = _open(source, fmt, chatter)
            except Exception as exc:  # pymavlink raises anything from struct.error to IndexError on junk
                raise _OpenFailed(f"{type(exc).__name__}: {exc}") from exc
            try:  # one capture for the whole read: entered per message, it took 9% of a tlog's read
                with captured_output(chatter):
                    _recv_all(conn, stats, rows, types, fmt.startswith("dataflash"), deadline)
            finally:
                with contextlib.suppress(Exception):
                    conn.close()
    except ReadTimeout:
        if conn is None:
            raise NotThisFormat(f"time budget exhausted while opening the file ({fmt} reader)") from None
        stats.truncated = f"time budget exhausted after {stats.n_messages} messages"
    return stats, rows


def _recv_all(conn, stats: ReadStats, rows: dict, types, is_df: bool, deadline) -> None:
    wanted = None
    if isinstance(conn, mavutil.mavmmaplog):  # it reads by its index only when given the types
        names = set(conn.name_to_id)
        wanted = (names & types) | {"HEARTBEAT"} if types is not None and names & types else names
    order = 0
    while True:
        if (stats.n_messages + stats.bad_data) % 512 == 0 and time.monotonic() > deadline:
            stats.truncated = f"time budget exhausted after {stats.n_messages} messages"
            break
        before = _reader_position(conn)
        try:
            msg = conn.recv_match(type=wanted) if wanted else conn.recv_match()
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
        if keep:
            row.update(time=ts, _ts=ts, _order=order)
            order += 1
            rows.setdefault(mtype, []).append(row)


def _reader_position(conn) -> int | None:
    try:
        if isinstance(conn, DFReader.DFReader):
            return int(conn.offset)
        f = getattr(conn, "f", None)
        return int(f.tell()) if f is not None else None
    except Exception:
        return None


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and math.isfinite(v)


def _boot_seconds(mtype: str, row: dict) -> float | None:
    """A DataFlash row's boot time [s] or None: ``TimeUS``; in older logs ``TimeMS``, but in GPS
    records ``T`` (there ``TimeMS`` is the GPS time of week)."""
    for key, scale in (("TimeUS", 1e-6), ("T", 1e-3) if mtype.startswith("GPS") else ("TimeMS", 1e-3)):
        if _finite(row.get(key)):
            return float(row[key]) * scale
    return None


def _dataflash_times(rows: dict[str, list[dict]]) -> None:
    """Row times on the log's boot clock (pymavlink's timestamps can be stretched by late GPS
    records); rows without a boot stamp get pymavlink's timestamp shifted onto it. A log without
    any (ArduCopter 3.0.x) is put on the GPS records' ``Time`` [ms of the week]: pymavlink's
    interpolation alone gives 12 s instead of 173 s on the LogAnalyzer octocopter example."""
    stamps = {id(r): _boot_seconds(mtype, r) for mtype, rs in rows.items() for r in rs}
    if all(v is None for v in stamps.values()):
        stamps.update({id(r): float(r["Time"]) * 1e-3 for r in rows.get("GPS", []) if _finite(r.get("Time"))})
    offsets, unstamped = [], []
    for rs in rows.values():
        for r in rs:
            boot = stamps[id(r)]
            if boot is None:
                unstamped.append(r)
            else:
                r["time"] = boot
                offsets.append(r["_ts"] - boot)
    shift = float(np.median(offsets)) if offsets else 0.0
    for r in unstamped:
        r["time"] = r["_ts"] - shift


def _tlog_times(rows: dict[str, list[dict]], stats: ReadStats) -> None:
    """Rescale a tlog's record times (when the ground station received each packet) that do not run
    at the vehicle's clock: a simulator faster than real time (UAVLogViewer's example: 12 s of
    records for 302 s of ``time_boot_ms``) squeezes them and every speed. The rate is measured on
    boot-stamped messages over their longest run without a reboot; off by more than 20 %, every
    record time is stretched by it (one linear map: order and matching stay)."""
    best = None
    for mtype in ("ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT"):
        rs = [r for r in rows.get(mtype, []) if isinstance(r.get("time_boot_ms"), (int, float))]
        if len(rs) < 20:
            continue
        senders = [(r["src_system"], r["src_component"]) for r in rs]
        key = max(set(senders), key=senders.count)
        rs = sorted((r for r, k in zip(rs, senders) if k == key), key=lambda r: r["time"])
        rec = np.array([r["time"] for r in rs], dtype=float)
        boot = np.array([r["time_boot_ms"] for r in rs], dtype=float) * 1e-3
        run = max(np.split(np.arange(len(rs)), np.flatnonzero(np.diff(boot) < 0) + 1), key=len)  # cut at reboots
        if len(run) >= 20 and boot[run[-1]] - boot[run[0]] >= 5.0 and (best is None or len(run) > best[0]):
            best = (len(run), rec[run[-1]] - rec[run[0]], boot[run[-1]] - boot[run[0]])
    if best is None or best[1] <= 0:
        return
    rate = best[1] / best[2]  # record seconds per vehicle second
    if abs(rate - 1.0) <= 0.2:
        return
    t0 = min(r["time"] for rs in rows.values() for r in rs)
    for rs in rows.values():
        for r in rs:
            r["time"] = t0 + (r["time"] - t0) / rate
    stats.reader_notes.append(
        f"tlog record clock ran at {1 / rate:.1f}x the vehicle's time_boot_ms (a simulator faster than real "
        "time): record times stretched to the vehicle's clock"
    )
