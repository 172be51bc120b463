"""What every flight-log reader shares: the error, the read statistics, the content sniffing that
picks the readers to try, and the wall-clock budget a read runs under.

The readers themselves are :mod:`visrl.flight.mavreader` (pymavlink: tlogs, DataFlash binary and
text) and :mod:`visrl.flight.ulogreader` (pyulog: PX4 ULog); :func:`visrl.flight.flightlog.read_log`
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

# pymavlink picks its parser from MAVLINK20 when the dialect is loaded; a MAVLink 2 parser
# also reads MAVLink 1 packets, so every log parses with it (pymavlink itself flips this
# variable when it meets a MAVLink 2 packet first).
os.environ.setdefault("MAVLINK20", "1")

from pymavlink import DFReader, mavutil  # noqa: E402, F401  (mavreader's, loaded after MAVLINK20)
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402, F401  (the writer's dialect)


class FlightLogError(ValueError):
    """A flight log that cannot be read or lacks what was asked of it (message names the file)."""


@dataclass
class ReadStats:
    """What reading a log found (and skipped)."""

    path: str
    """The file read."""
    format: str
    """The reader that read it, one of :data:`FORMATS`."""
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
    implausible: dict[str, int] = field(default_factory=dict)
    """Position rows dropped as implausible, per position source (see :mod:`visrl.flight.plausibility`)."""

    def summary(self) -> str:
        extra = f"; stopped early: {self.truncated}" if self.truncated else ""
        dropped = sum(self.implausible.values())
        extra += f"; {dropped} implausible positions dropped" if dropped else ""
        return f"{Path(self.path).name}: {self.format}, {self.n_messages} messages, {self.bad_data} corrupt packets skipped{extra}"


FORMATS = ("ulog", "dataflash-binary", "dataflash-text", "tlog", "tlog-mmap")
"""The readers :func:`visrl.flight.flightlog.read_log` can use: pyulog's ``ULog``, pymavlink's
``DFReader_binary``, ``DFReader_text``, ``mavutil.mavlogfile`` and ``mavutil.mavmmaplog`` (the one
pymavlink's ``mavlogdump.py`` uses: it indexes packets by scanning for a start marker byte by
byte, so it resynchronises where ``mavlogfile`` loses the stream)."""
ULOG_MAGIC = b"ULog\x01\x12\x35"
"""The first 7 bytes of every PX4 ULog file (the 8th is the format version)."""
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
    at 8,000 characters; banner lines may come first); a tlog always, read by ``mavlogfile`` and
    then, if that finds nothing, by ``mavmmaplog``. A file starting with the ULog magic is a PX4
    ULog and nothing else.
    """
    with open(path, "rb") as fh:
        head = fh.read(_BINARY_SCAN_BYTES)
    if head.startswith(ULOG_MAGIC):
        return ["ulog"]
    out = []
    if _has_binary_fmt(head):
        out.append("dataflash-binary")
    if b"FMT," in head[:_TEXT_SCAN_BYTES]:
        out.append("dataflash-text")
    out += ["tlog", "tlog-mmap"]
    return out


class ReadTimeout(BaseException):
    """Raised by the SIGALRM handler when a read exceeds its time budget.

    A ``BaseException`` so that pymavlink's ``except Exception`` clauses cannot swallow it.
    """


@contextlib.contextmanager
def alarms_blocked():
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
def time_budget(seconds: float):
    """Raise :class:`ReadTimeout` in the main thread after ``seconds`` (no-op elsewhere).

    pymavlink can loop forever on some damaged files (e.g. its pure-Python DataFlash indexer
    on an FMT record declaring length 0); the alarm interrupts such a loop. A timer already
    set by the caller is restored afterwards.
    """
    usable = hasattr(signal, "setitimer") and threading.current_thread() is threading.main_thread()
    if not usable:
        yield
        return

    def _on_alarm(signum, frame):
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
def capture_fd_output(sink: io.StringIO):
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
            with alarms_blocked():
                for fd, copy in saved:
                    os.dup2(copy, fd)
                    os.close(copy)
            tmp.seek(0)
            sink.write(tmp.read().decode("utf-8", "replace"))


class NotThisFormat(Exception):
    """One reader could not read the file (the next one is tried)."""
