"""What every flight-log reader shares (the error, the read statistics, the content sniffing that
picks the readers to try, the wall-clock budget), and the PX4 ULog reader (pyulog).

The pymavlink readers are :mod:`visrl.flight.mavreader`; :func:`visrl.flight.flightlog.read_log`
chooses among them with :func:`candidate_formats`.
"""

from __future__ import annotations

import contextlib
import io
import os
import signal
import struct
import sys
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

from pymavlink import DFReader, mavutil  # noqa: E402, F401  (mavreader's, loaded after MAVLINK20)
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402, F401  (the writer's dialect)
from pyulog import ULog  # noqa: E402


class FlightLogError(ValueError):
    """A flight log that cannot be read or lacks what was asked of it (message names the file)."""


class NotThisFormat(Exception):
    """One reader could not read the file (the next one is tried)."""


@dataclass
class ReadStats:
    """What reading a log found (and skipped)."""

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


def fmt_records(raw: bytes):
    """(offset, type id, length, name, format, columns) of every binary DataFlash FMT record in ``raw``."""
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
    """The readers to try on a file, most likely first, judged from its content (never its name).

    The ULog magic: a PX4 ULog and nothing else. DataFlash binary when a consistent FMT record
    (known format letters, declared length = format size + 3) is among the first 256 in the
    first MiB (junk may precede it); DataFlash text when ``FMT,`` is in the first 64 KiB (banner
    lines may come first: pymavlink's own test looks at 8,000 characters); a tlog always.
    """
    with open(path, "rb") as fh:
        head = fh.read(1 << 20)
    if head.startswith(ULOG_MAGIC):
        return ["ulog"]
    out = []
    for k, (_, tid, length, name, fmt, _) in enumerate(fmt_records(head)):
        name, fmt = name.split(b"\0", 1)[0], fmt.split(b"\0", 1)[0]
        if k >= 256:
            break
        if name.isalnum() and fmt and pymavlink_format(tid, name, length, fmt.decode("latin-1"), ""):
            out.append("dataflash-binary")
            break
    if b"FMT," in head[: 1 << 16]:
        out.append("dataflash-text")
    return out + ["tlog", "tlog-mmap"]


class ReadTimeout(BaseException):
    """Raised by the SIGALRM handler when a read exceeds its time budget (a ``BaseException`` so
    that pymavlink's ``except Exception`` clauses cannot swallow it)."""


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


@contextlib.contextmanager
def _alarms_blocked():
    """Hold SIGALRM back while restoring file descriptors (delivered once this exits)."""
    can = hasattr(signal, "pthread_sigmask") and _main_thread()
    if can:
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGALRM})
    try:
        yield
    finally:
        if can:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGALRM})


@contextlib.contextmanager
def time_budget(seconds: float):
    """Raise :class:`ReadTimeout` in the main thread after ``seconds`` (no-op elsewhere).

    pymavlink can loop forever on some damaged files (e.g. its pure-Python DataFlash indexer
    on an FMT record declaring length 0), and so can pyulog; the alarm interrupts such a loop.
    A timer already set by the caller is restored afterwards.
    """
    if not (hasattr(signal, "setitimer") and _main_thread()):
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
    """Keep a reader's complaints off the console: Python's stdout/stderr into ``sink`` and, with
    ``fds``, also what compiled code writes straight to file descriptors 1 and 2 (pymavlink's
    Cython DataFlash indexer prints from C, which ``redirect_stderr`` cannot catch)."""
    with contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
        if not fds:
            yield
            return
        for stream in (sys.__stdout__, sys.__stderr__):
            with contextlib.suppress(Exception):
                stream.flush()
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


def notes(chatter: io.StringIO) -> list[str]:
    """The first 20 non-blank lines a reader printed."""
    return [line for line in chatter.getvalue().splitlines() if line.strip()][:20]


def read_ulog(
    path: Path, types: set[str] | None, deadline: float, max_messages: int | None
) -> tuple[ReadStats, dict[str, pd.DataFrame], dict[str, object]]:
    """(stats, one frame per topic, header info) of a PX4 ULog read with pyulog.

    A topic's first instance (``multi_id`` 0, the one the controllers use) becomes a frame with
    ``time`` [s since boot] and pyulog's columns (``q[0]`` ... for arrays); ``info``: the header's
    strings (``sys_name``, ...) and the ``MAV_TYPE`` parameter.
    """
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
        if data.multi_id != 0 or "timestamp" not in data.data:
            continue
        n = len(data.data["timestamp"])
        if max_messages is not None and stats.n_messages + n > max_messages:
            n = max_messages - stats.n_messages
            stats.truncated = f"stopped at max_messages={max_messages}"
        if n <= 0:
            continue
        cols = {k: np.asarray(v)[:n] for k, v in data.data.items()}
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
