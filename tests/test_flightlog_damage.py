"""Damage sweeps: one log of each experiment the project ships (the ten in ``data/flights`` are one
writer's output with the same message types: the other eight add reads, not paths; coverage.py in
branch mode gave the same lines and branches of ``visrl/flight`` with two as with ten), every
third-party real log of ``../shared/data/flightlogs`` (tlogs, DataFlash binary and text, PX4 ULog)
and the project's own DataFlash fixtures, cut at 50 offsets (15 for the shared logs beyond the first
two, whose formats those and the fixtures already cover) and given seeded random byte flips.

Each damaged copy must give frames or :class:`visrl.flight.flightlog.FlightLogError`: never
another exception, never a hang (``read_log``'s wall-clock ``time_budget_s`` bounds every read;
nothing here times the reader).

A cut copy ends at the offset, so it ends inside a record, at a random place. Logs up to
32 KiB are cut as they are (``data[:offset]``); in bigger ones the copy is the log's header
(DataFlash FMT definitions; a ULog's definitions and subscriptions; a tlog's first 4 KiB) plus
the 8 KiB before the offset, so that
a cut near the end of a 2.7 MB log costs what a cut near the start costs. Flips: one random
byte per 2 KiB (at least 3), anywhere in the copy, header included, and in every fifth copy
a burst of 64 random bytes.

Of each log's cuts the test reads the first two and the last (offsets 1 and n - 1 among them)
and those of :data:`COVER_CUTS`, which with them reach every line and branch of ``visrl/flight``
that all the cuts reach (coverage.py in branch mode, one dynamic context per copy, a greedy set
cover, on 2026-12-21: 78 of the 420 copies reach the 1,091 arcs all of them reach, at 15 % of
their CPU time; re-checked after that day's last edit of the readers, one output capture per
read: 1,090 arcs, all reached). The copies are drawn as before (every cut's flips, so the bytes of
a kept cut do not depend on which are kept); a log not in the table (a new one in the shared folder) gets every
cut. After a change to the readers, ``python tests/damage_cover.py`` checks the cover again and
prints a new table when it no longer holds.
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from fixtures.flightlogs import write_dataflash

from visrl.flight import calibration as cal
from visrl.flight import flightlog as fl
from visrl.flight.logformats import ULOG_MAGIC

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = [ROOT / "data" / "flights" / name for name in ("train_run0.tlog", "val_ep060.tlog")]
N_OFFSETS = 50
N_OFFSETS_MORE = 15  # the shared folder's other logs (formats the first ones already cover get fewer cuts)
WINDOW = 8 * 1024
WHOLE = 32 * 1024
#: per log, the cuts that reach a branch of the readers no other kept cut reaches (module docstring)
COVER_CUTS = {
    "ardupilot_loganalyzer_mechanical_fail.log": (10,),
    "ardusub_log_tools_small.BIN": (12,),
    "dronekit_flight_replay_flight.tlog": (10, 15, 40),
    "loganalyzer_nan.log": (2, 10),
    "loganalyzer_robert_lefebvre_octo_PM.log": (2, 7, 14),
    "old_binary.bin": (2, 5, 13, 27, 30),
    "old_text.log": (8, 27, 40),
    "pyflightcoach_pilot_0004.BIN": (1, 8, 10, 12),
    "pyulog_sample_log_small.ulg": (2, 3, 6, 8, 11),
    "safe_rtl_viz_iris_2015-10-11_19-59-09.log": (20, 22, 40),
    "safe_rtl_viz_iris_2015-10-11_20-17-22.log": (0, 2),
    "train_run0.tlog": (0, 35, 40),
    "uavlogviewer_flight_logs.tlog": (10,),
    "val_ep060.tlog": (2, 3, 4, 46),
}
BUDGET_S = 5.0  # per read; far above what an undamaged 16 KiB window takes (pyulog can loop on a damaged one)


def _ulog_messages(data: bytes) -> list[tuple[int, int]]:
    """(offset, type) of every message of a ULog (after its 16-byte file header, messages are
    uint16 size, uint8 type, payload)."""
    out, i = [], 16
    while i + 3 <= len(data):
        size, kind = struct.unpack_from("<HB", data, i)
        out.append((i, kind))
        i += 3 + size
    return out


def _header_len(data: bytes) -> int:
    """Bytes before the first data record worth keeping in a windowed copy (FMT definitions; a
    ULog's header, definitions and subscriptions)."""
    if data.startswith(ULOG_MAGIC):
        return next((i for i, kind in _ulog_messages(data) if kind == ord("D")), len(data))
    head = data[:WHOLE]
    text_fmt = head.rfind(b"\nFMT,")
    if text_fmt != -1 or head.startswith(b"FMT,"):
        end = head.find(b"\n", text_fmt + 1)
        return end + 1 if end != -1 else len(head)
    bin_fmt = head.rfind(b"\xa3\x95\x80")
    if bin_fmt != -1:
        return bin_fmt + 89
    return 4096  # a tlog: its first records, so pymavlink's resync after junk has a clock to go by


def _damaged_copies(data: bytes, seed: int, n_offsets: int = N_OFFSETS):
    """(description, bytes) for ``n_offsets`` cuts, each also given random byte flips."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 12]))
    n = len(data)
    offsets = sorted(set(int(o) for o in rng.integers(1, n, n_offsets - 3)) | {1, 7, n - 1})
    hl = _header_len(data)
    # a ULog reader cannot find its way into a message cut in two (the sample has no sync
    # markers): its windows start at a message boundary; the cut at the end stays anywhere
    starts = np.array([i for i, _ in _ulog_messages(data)] if data.startswith(ULOG_MAGIC) else [], dtype=np.int64)
    for k, off in enumerate(offsets):
        if n <= WHOLE or off <= hl + WINDOW:
            cut = bytearray(data[:off])
        else:
            w0 = off - WINDOW
            if len(starts):
                w0 = int(starts[np.searchsorted(starts, w0, side="right") - 1])
            cut = bytearray(data[:hl] + data[w0:off])
        if len(cut):
            n_flips = max(3, len(cut) // 2048)
            pos = rng.integers(0, len(cut), n_flips)
            for p, x in zip(pos, rng.integers(1, 256, n_flips)):
                cut[p] ^= int(x)
            if k % 5 == 0 and len(cut) > 64:
                b = int(rng.integers(0, len(cut) - 64))
                cut[b : b + 64] = rng.bytes(64)
        yield f"cut at {off} of {n}", bytes(cut)


def _exercise(path: Path) -> str:
    """Read a copy and ask it for every frame; 'frames' or 'error' (FlightLogError only)."""
    try:
        log = fl.read_log(path, time_budget_s=BUDGET_S)
    except fl.FlightLogError:
        return "error"
    for frame in (log.trajectory, log.attitude, log.steps, log.episodes):
        try:
            assert isinstance(frame(), pd.DataFrame)
        except fl.FlightLogError:
            pass
    for mtype in log.types()[:5]:
        try:
            log.messages(mtype)
        except fl.FlightLogError:
            pass
    return "frames"


def _sources(tmp_path_factory) -> list[Path]:
    own = tmp_path_factory.mktemp("fixtures")
    fixtures = [
        write_dataflash(own / "old_text.log"),
        write_dataflash(own / "old_binary.bin", "binary", junk=b"\0" * 50),
    ]
    return SHIPPED + fl.real_log_paths() + fixtures


@pytest.mark.slow
def test_damaged_logs_give_frames_or_flight_log_error(tmp_path_factory):
    assert all(p.is_file() for p in SHIPPED)
    work = tmp_path_factory.mktemp("damaged")
    summary = {}
    for src in _sources(tmp_path_factory):
        data = src.read_bytes()
        outcomes = {"frames": 0, "error": 0}
        n_offsets = N_OFFSETS if src.parent != fl.real_log_dir() or src.name in fl.REAL_LOG_NAMES else N_OFFSETS_MORE
        copies = list(_damaged_copies(data, zlib.crc32(src.name.encode()), n_offsets))
        read = set(COVER_CUTS[src.name]) | {0, 1, len(copies) - 1} if src.name in COVER_CUTS else range(len(copies))
        for i, (what, blob) in enumerate(copies):
            if i not in read:
                continue
            copy = work / f"{i:02d}_{src.name}"
            copy.write_bytes(blob)
            try:
                outcomes[_exercise(copy)] += 1
                if i % 10 == 0:
                    cal.calibrate([copy])  # calibration reports an unusable copy, never crashes
            except Exception as exc:  # the contract: FlightLogError or frames, nothing else
                raise AssertionError(f"{src.name}, {what}: {type(exc).__name__}: {exc}") from exc
            copy.unlink()
        summary[src.name] = outcomes
        assert outcomes["frames"] > 0, (src.name, outcomes)  # most damage leaves readable records
    print(summary)
