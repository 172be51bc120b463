"""PX4 ULog files through pyulog (the PX4 project's own reader), into the frames
:class:`visrl.flight.flightlog.FlightLog` serves.

Each logged topic becomes one frame named after the topic (its first instance, ``multi_id``
0: the one the vehicle's controllers use), with a ``time`` column in seconds since boot (the
topic's ``timestamp``, microseconds) and one column per field as pyulog names them
(``q[0]`` ... for arrays). The header's information strings (``sys_name``, ``ver_hw``, ...) and
the ``MAV_TYPE`` parameter go into ``info``; pyulog's own warnings about damaged bytes into
``stats.reader_notes``.

pyulog is a dependency of the project; if it is missing or fails on a file that starts with the
ULog magic, the error names the format ("PX4 ULog") and why.
"""

from __future__ import annotations

import contextlib
import io
import time
from pathlib import Path

import numpy as np
import pandas as pd

from visrl.flight.logformats import FlightLogError, NotThisFormat, ReadStats, ReadTimeout, time_budget


def read_ulog(
    path: Path, types: set[str] | None, deadline: float, max_messages: int | None
) -> tuple[ReadStats, dict[str, pd.DataFrame], dict[str, object]]:
    """(stats, one frame per topic, header info) of a PX4 ULog; :class:`FlightLogError` when it cannot be read."""
    try:
        from pyulog import ULog  # deferred: only ULog files need it
    except ImportError as exc:
        raise FlightLogError(
            f"flight log {path} is a PX4 ULog, and reading it needs pyulog (pip install 'pyulog>=1.3.0'): {exc}"
        ) from exc
    chatter = io.StringIO()  # pyulog prints its complaints about damaged bytes
    try:
        with time_budget(deadline - time.monotonic()):
            with contextlib.redirect_stdout(chatter), contextlib.redirect_stderr(chatter):
                ulog = ULog(str(path), sorted(types) if types is not None else None)
    except ReadTimeout:
        raise FlightLogError(f"flight log {path}: PX4 ULog: time budget exhausted while pyulog read it") from None
    except Exception as exc:  # pyulog raises anything from struct.error to IndexError on a damaged file
        raise FlightLogError(
            f"flight log {path}: PX4 ULog that pyulog cannot read: {type(exc).__name__}: {exc}"
        ) from exc
    stats = ReadStats(path=str(path), format="ulog")
    stats.reader_notes = [line for line in chatter.getvalue().splitlines() if line.strip()][:20]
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
        raise NotThisFormat("PX4 ULog with no logged data")
    info: dict[str, object] = {k: v for k, v in ulog.msg_info_dict.items() if isinstance(v, str)}
    if "MAV_TYPE" in ulog.initial_parameters:
        info["MAV_TYPE"] = int(ulog.initial_parameters["MAV_TYPE"])
    return stats, frames, info
