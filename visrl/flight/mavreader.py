"""pymavlink's readers for MAVLink tlogs and ArduPilot DataFlash logs (binary and text), with the
work-arounds real logs need, each saying why (pymavlink 2.4.50 is the version they were made on;
pymavlink itself is never patched).

- DataFlash: pymavlink gives up on the whole file at the first FMT record it cannot parse, and
  its text reader at the first byte that is not UTF-8: such a log is read once more from a
  repaired copy (:func:`_repaired_dataflash`).
- ArduCopter 3.0.x DataFlash: its GPS record has a ``Time`` field only (GPS milliseconds of the
  week; no week number, no boot stamp), on which pymavlink's clock dies (:class:`_GpsTimeClock`);
  that ``Time`` is the log's only clock and becomes its time axis (:func:`_dataflash_times`).
- tlog: ``mavutil.mavlogfile`` loses the stream after some junk (e.g. a console boot banner
  written as one-byte records); ``mavutil.mavmmaplog``, the reader of pymavlink's own
  ``mavlogdump.py``, indexes packets by scanning for a start byte and reads them by offset, so
  :func:`visrl.flight.flightlog.read_log` tries it when ``mavlogfile`` finds nothing.

Corrupt packets inside a readable log are skipped and counted (``stats.bad_data``); an
unreadable tail is noted in ``stats.truncated``.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import struct
import tempfile
import time
from pathlib import Path

import numpy as np

from visrl.flight.logformats import (  # pymavlink through logformats: it sets MAVLINK20 first
    _DF_FMT_HEADER,
    DFReader,
    NotThisFormat,
    ReadStats,
    ReadTimeout,
    capture_fd_output,
    mavutil,
    time_budget,
)

_GPS_CLOCK_FIELDS = {"Week", "GWk", "GMS", "Wk", "TWk", "GPSTime", "TimeUS", "TimeMS", "T"}


class _GpsTimeClock(DFReader.DFReaderClock_gps_interpolated):
    """pymavlink's GPS-interpolated clock, driven by a GPS record's bare ``Time`` field [ms].

    Why: ArduCopter 3.0.x logs GPS as ``Status,Time,NSats,HDop,Lat,Lng,RelAlt,Alt,Spd,GCrs``
    and no other record has a time. pymavlink 2.4.50 then falls back to
    ``DFReaderClock_gps_interpolated``, whose ``gps_message_arrived`` looks for a week number
    (``Week``/``GWk``/``Wk``), finds none and calls ``_gpsTimeToTime(None, None)``: "TypeError:
    unsupported operand type(s) for *: 'int' and 'NoneType'", and the whole log is lost. Here the
    same interpolation (records between two GPS fixes spread at their observed rates) runs on
    ``Time`` instead.
    """

    def gps_message_arrived(self, m):
        ms = getattr(m, "Time", None)
        if not isinstance(ms, (int, float)) or not math.isfinite(ms):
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


class _GpsTimeFieldMixin:
    """A DataFlash reader that clocks a log whose GPS record has only ``Time`` (:class:`_GpsTimeClock`)."""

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
        if isinstance(ms, (int, float)) and math.isfinite(ms):
            clock.set_timebase(ms * 0.001)  # records before the first fix: just after its time
        self.clock = clock
        self._rewind(keep_messages=True)
        return None


class _DFText(_GpsTimeFieldMixin, DFReader.DFReader_text):
    pass


class _DFBinary(_GpsTimeFieldMixin, DFReader.DFReader_binary):
    pass


def _open(path: Path, fmt: str, chatter: io.StringIO):
    """Open ``path`` with the pymavlink reader for ``fmt`` (its complaints go to ``chatter``)."""
    with contextlib.redirect_stdout(chatter), contextlib.redirect_stderr(chatter):
        if fmt == "dataflash-binary":
            with capture_fd_output(chatter):
                return _DFBinary(str(path))
        if fmt == "dataflash-text":
            return _DFText(str(path))
        if mavutil.mavlink.WIRE_PROTOCOL_VERSION != "2.0":  # mavutil was loaded before MAVLINK20 was set
            os.environ["MAVLINK20"] = "1"
            mavutil.set_dialect(mavutil.current_dialect)
        if fmt == "tlog-mmap":
            return mavutil.mavmmaplog(str(path))
        return mavutil.mavlogfile(str(path), robust_parsing=True)


_ASCII_ONLY = bytes(range(128)) + b"?" * 128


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
        with time_budget(deadline - time.monotonic()):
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
    except ReadTimeout:
        if conn is None:
            raise NotThisFormat(f"time budget exhausted while opening the file ({fmt} reader)") from None
        stats.truncated = f"time budget exhausted after {stats.n_messages} messages"


def read_with_pymavlink(
    path: Path, fmt: str, types: set[str] | None, deadline: float, max_messages: int | None
) -> tuple[ReadStats, dict[str, list[dict]]]:
    """Read the whole file with one reader: (stats, rows per message type); :class:`NotThisFormat`
    when it yields no message.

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
            raise NotThisFormat(str(exc)) from None

        fixed, notes = _repaired_dataflash(path.read_bytes(), fmt)
        if not notes:
            raise NotThisFormat(str(exc) if isinstance(exc, _OpenFailed) else "undecodable bytes") from None
        stats = ReadStats(path=str(path), format=fmt, reader_notes=notes)
        rows = {}
        with tempfile.TemporaryDirectory(prefix="visrl-log-") as tmp:
            source = Path(tmp) / path.name
            source.write_bytes(fixed)
            try:
                _read_once(source, fmt, types, deadline, max_messages, stats, rows, chatter)
            except (_OpenFailed, UnicodeDecodeError) as exc2:
                raise NotThisFormat(f"{exc2} (also after: {'; '.join(notes)})") from None
    stats.reader_notes += [line for line in chatter.getvalue().splitlines() if line.strip()][:20]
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
    wanted = None
    if isinstance(conn, mavutil.mavmmaplog):  # it reads by its index only when given the types
        names = set(conn.name_to_id)
        wanted = (names & types) | {"HEARTBEAT"} if types is not None and names & types else names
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
    late GPS records); rows without a boot stamp get pymavlink's timestamp shifted onto it.

    A log without any boot stamp (ArduCopter 3.0.x) is put on its only clock, the GPS records'
    ``Time`` [ms of the GPS week]: otherwise its time axis would be pymavlink's interpolation
    alone (12 s instead of 173 s on the LogAnalyzer octocopter example).
    """
    stamps = {id(r): _boot_seconds(mtype, r) for mtype, rs in rows.items() for r in rs}
    if all(v is None for v in stamps.values()):
        for r in rows.get("GPS", []):
            v = r.get("Time")
            if isinstance(v, (int, float)) and math.isfinite(v):
                stamps[id(r)] = float(v) * 1e-3
    offsets = []
    unstamped = []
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


_BOOT_STAMPED = ("ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT")
_CLOCK_RATE_TOLERANCE = 0.2


def _tlog_times(rows: dict[str, list[dict]], stats: ReadStats) -> None:
    """Rescale a tlog's record times when they do not run at the vehicle's clock rate.

    A tlog's record timestamps are when the ground station received each packet. A simulator
    running faster than real time (ArduPilot SITL with a speed-up; UAVLogViewer's example tlog
    spans 12 s of records for 302 s of the vehicle's ``time_boot_ms``) squeezes them, and every
    speed computed from them is too fast by that factor. The rate is measured on the vehicle's
    most frequent boot-stamped message over its longest run without a reboot; when it is off by
    more than 20 %, all record times are stretched by it (one linear map, so the order and the
    matching of messages stay as logged) and ``stats.reader_notes`` says so.
    """
    best = None
    for mtype in _BOOT_STAMPED:
        rs = [r for r in rows.get(mtype, []) if isinstance(r.get("time_boot_ms"), (int, float))]
        if len(rs) < 20:
            continue
        key = max(
            {(r["src_system"], r["src_component"]) for r in rs},
            key=lambda k: sum((r["src_system"], r["src_component"]) == k for r in rs),
        )
        rs = sorted((r for r in rs if (r["src_system"], r["src_component"]) == key), key=lambda r: r["time"])
        rec = np.array([r["time"] for r in rs], dtype=float)
        boot = np.array([r["time_boot_ms"] for r in rs], dtype=float) * 1e-3
        cuts = np.flatnonzero(np.diff(boot) < 0) + 1  # reboots
        runs = np.split(np.arange(len(rs)), cuts)
        run = max(runs, key=len)
        if len(run) >= 20 and boot[run[-1]] - boot[run[0]] >= 5.0 and (best is None or len(run) > best[0]):
            best = (len(run), rec[run[-1]] - rec[run[0]], boot[run[-1]] - boot[run[0]])
    if best is None or best[1] <= 0:
        return
    rate = best[1] / best[2]  # record seconds per vehicle second
    if abs(rate - 1.0) <= _CLOCK_RATE_TOLERANCE:
        return
    t0 = min(r["time"] for rs in rows.values() for r in rs)
    for rs in rows.values():
        for r in rs:
            r["time"] = t0 + (r["time"] - t0) / rate
    stats.reader_notes.append(
        f"tlog record clock ran at {1 / rate:.1f}x the vehicle's time_boot_ms (a simulator faster than real "
        "time): record times stretched to the vehicle's clock"
    )
