"""Flight logs in, the project's frames out: any MAVLink tlog, ArduPilot DataFlash log or PX4 ULog.

:func:`read_log` judges the format from the content, never the file name, and reads it with the
field's own readers (:mod:`visrl.flight.logformats`). A :class:`FlightLog` gives positions and the
trajectory in local NED metres (x north, y east, z down; yaw clockwise from north in (-pi, pi]),
the vehicle class, the agent's steps and episodes, any message type as a frame, and ``stats``.
Times: tlog rows use the record timestamps (Unix seconds), DataFlash rows the log's boot clock
(:func:`visrl.flight.logformats._dataflash_times`), ULog rows their ``timestamp``.

Bad input never surfaces as a traceback from inside a reader: it raises :class:`FlightLogError`
(a ``ValueError``) naming the file and what is missing; reading is bounded in time.
"""

from __future__ import annotations

import math
import os
import re
import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from visrl.core.validation import check_choice, check_range
from visrl.flight.logformats import (
    FlightLogError,
    NotThisFormat,
    ReadStats,
    candidate_formats,
    read_ulog,
    read_with_pymavlink,
)
from visrl.flight.logwriter import AGENT_COMPONENT, FlightLogWriter  # noqa: F401  (re-exported: writer beside reader)
from visrl.flight.plausibility import MAX_RANGE_M, MAX_SPEED_M_S, ImplausiblePositionWarning, implausible, vehicle_class

# position messages (ULog: topics) in order of preference: the local NED estimate, the EKF's local
# position, the fused global position, a raw GPS fix (3D fixes), older ArduCopter's NTUN
POSITION_SOURCES = tuple(
    "LOCAL_POSITION_NED vehicle_local_position XKF1 NKF1 EKF1 GLOBAL_POSITION_INT POS "
    "GPS_RAW_INT vehicle_gps_position sensor_gps GPS NTUN".split()
)
ALWAYS_KEPT = frozenset({"HEARTBEAT", "MSG", "vehicle_status"})  # they tell the vehicle class
POSITION_COLUMNS = ["time", "x", "y", "z", "vn", "ve", "position_source"]
STEP_COLUMNS = ["episode", "step", "action", "state", "reward", "time"]


class FlightLog:
    """Messages of one log by type, with the project's standard frames (:func:`read_log` builds it)."""

    def __init__(self, path: Path, stats: ReadStats, rows: dict, frames: dict | None = None, info: dict | None = None):
        self.path = path
        self.stats = stats
        self._rows = rows
        self._frames: dict[str, pd.DataFrame] = dict(frames or {})
        self.info: dict[str, object] = dict(info or {})  # ULog header strings, a text log's banner
        self._positions: dict[str, pd.DataFrame | str] = {}
        self._vehicle: tuple[str, str] | None = None

    @property
    def is_dataflash(self) -> bool:
        return self.stats.format.startswith("dataflash")

    def types(self) -> list[str]:  # present in the file, kept or not
        return sorted(self.stats.counts)

    def has(self, msg_type: str) -> bool:
        return msg_type in self._rows or msg_type in self._frames

    def vehicle(self) -> tuple[str, str]:  # (class, evidence): plausibility.vehicle_class
        if self._vehicle is None:
            self._vehicle = vehicle_class(self)
        return self._vehicle

    def messages(self, msg_type: str) -> pd.DataFrame:
        """All messages of one type as a frame (``time`` [s]; MAVLink rows with ``src_system``, ``src_component``)."""
        if not self.has(msg_type):
            if msg_type in self.stats.counts:
                raise FlightLogError(f"flight log {self.path}: {msg_type} messages were not kept (read_log(types=...))")
            raise FlightLogError(
                f"flight log {self.path}: no {msg_type} messages (types present: {', '.join(self.types()) or 'none'})"
            )
        if msg_type not in self._frames:
            df = pd.DataFrame(self._rows[msg_type])
            self._frames[msg_type] = df.drop(columns="mavpackettype") if "mavpackettype" in df.columns else df
        return self._frames[msg_type].copy()

    def position_sources(self) -> list[str]:
        return [s for s in POSITION_SOURCES if self.has(s)]

    def positions(self, source: str | None = None) -> pd.DataFrame:
        """Position samples of the best position source (or the one named): time, x, y, z, vn, ve [m/s,
        NaN where not logged], ``position_source``; latitude/longitude as a flat-earth frame around the
        first kept fix, height above the start. Implausible rows (:func:`~visrl.flight.plausibility.implausible`)
        are dropped, counted in ``stats.implausible`` and ``attrs["implausible"]``, and warned about."""
        if source is not None:
            check_choice("source", source, POSITION_SOURCES)
        why = []
        for name in [source] if source is not None else self.position_sources():
            if not self.has(name):
                why.append(f"{name}: no messages")
                break
            if name not in self._positions:  # cached: warned about once
                self._positions[name] = self._plausible_positions(name)
            frame = self._positions[name]
            if not isinstance(frame, str):
                return frame.copy()
            why.append(f"{name}: {frame}")
        wanted = source or ", ".join(POSITION_SOURCES)
        raise FlightLogError(
            f"flight log {self.path}: no position data ({'; '.join(why) or f'no {wanted} messages'}); "
            f"types present: {', '.join(self.types()) or 'none'}"
        )

    def _plausible_positions(self, name: str) -> pd.DataFrame | str:
        frame = source_frame(self, name)
        if isinstance(frame, str):
            return frame
        finite = np.isfinite(frame["time"]) & np.isfinite(frame["x"]) & np.isfinite(frame["y"])
        frame = frame[finite].sort_values("time", kind="stable").reset_index(drop=True)
        if not len(frame):
            return "no sample with a finite time and position"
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
            return f"all {len(drop)} samples implausible"
        if geodetic:  # the frame's origin is its first kept fix
            frame[["x", "y"]] -= frame[["x", "y"]].iloc[0].to_numpy()
            if frame.attrs.get("height_from_first", False) and np.isfinite(frame["z"]).any():
                frame["z"] -= frame["z"].dropna().iloc[0]
        frame = frame.assign(position_source=name)[POSITION_COLUMNS]
        frame.attrs["implausible"] = int(drop.sum())
        return frame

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
        elif self.has("vehicle_attitude"):
            df = self.messages("vehicle_attitude")
            if not _has_cols(df, "q[0]", "q[1]", "q[2]", "q[3]"):
                raise FlightLogError(f"flight log {self.path}: vehicle_attitude without the quaternion q[0..3]")
            w, x, y, z = (_num(df, f"q[{i}]") for i in range(4))  # Hamilton, body to NED (PX4)
            out = pd.DataFrame(
                {
                    "time": _num(df, "time"),
                    "roll": np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)),
                    "pitch": np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0)),
                    "yaw": np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)),
                }
            )
        else:
            raise FlightLogError(f"flight log {self.path}: no attitude messages (ATTITUDE, ATT or vehicle_attitude)")
        out = out[np.isfinite(out["time"])].sort_values("time", kind="stable").reset_index(drop=True)
        if not len(out):
            raise FlightLogError(f"flight log {self.path}: no attitude samples with a valid time")
        return out

    def trajectory(self, source: str | None = None) -> pd.DataFrame:
        """:meth:`positions` with the nearest attitude: time, x, y, z, roll, pitch, yaw, position_source."""
        pos = self.positions(source)
        try:
            att = self.attitude()[["time", "roll", "pitch", "yaw"]]
            merged = pd.merge_asof(pos, att, on="time", direction="nearest")
        except FlightLogError:
            merged = pos.assign(roll=np.nan, pitch=np.nan, yaw=np.nan)  # position without attitude
        out = merged[["time", "x", "y", "z", "roll", "pitch", "yaw"]].astype(float)
        out["position_source"] = pos["position_source"].to_numpy()
        return out

    def _agent_rows(self, msg_type: str) -> pd.DataFrame:
        if not self.has(msg_type):
            return pd.DataFrame(columns=["time", "name", "value", "src_component", "_order"])
        df = self.messages(msg_type)
        return df[df["src_component"] == AGENT_COMPONENT]

    def steps(self) -> pd.DataFrame:  # one row per agent step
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
        for name, value, t in zip(records["name"], records["value"], records["time"]):
            if name == "episode":
                episode = int(value)
            elif name == "step":
                rows.append({"episode": episode, "step": int(value), "action": -1, "state": -1, "reward": np.nan})
                rows[-1]["time"] = t
            elif rows and name in ("action", "state"):
                rows[-1][name] = int(value)
            elif rows and name == "reward":
                rows[-1]["reward"] = float(value)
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
                if m and m.group(2) == "start":
                    start[int(m.group(1))] = t
                elif m:
                    end[int(m.group(1))] = t
                    if m.group(3) is not None:
                        success[int(m.group(1))] = bool(int(m.group(3)))
            if success:
                ep["success"] = ep["episode"].map(success)
            ep["start"] = ep["episode"].map(start).astype(float)
            ep["end"] = ep["episode"].map(end).astype(float)
        return ep


_EARTH_RADIUS_M = 6378137.0

_LOCAL = {  # source: ((north, east, down), (v north, v east)) columns, logged units per metre (or m/s)
    **dict.fromkeys(("LOCAL_POSITION_NED", "vehicle_local_position"), (("x", "y", "z"), ("vx", "vy"), 1.0)),
    **dict.fromkeys(("XKF1", "NKF1", "EKF1"), (("PN", "PE", "PD"), ("VN", "VE"), 1.0)),
    "NTUN": (("PosX", "PosY"), ("VelX", "VelY"), 100.0),  # cm from home; the height is CTUN's
}
_GEODETIC = {  # source: (latitude, longitude, degrees per unit, relative heights, absolute height, m per unit)
    "GLOBAL_POSITION_INT": ("lat", "lon", 1e-7, ("relative_alt",), "alt", 1e-3),
    **dict.fromkeys(("GPS_RAW_INT", "vehicle_gps_position", "sensor_gps"), ("lat", "lon", 1e-7, (), "alt", 1e-3)),
    **dict.fromkeys(("POS", "GPS"), ("Lat", "Lng", 1.0, ("RelAlt", "RAlt"), "Alt", 1.0)),
}
_PX4_DEGREES = ("latitude_deg", "longitude_deg", 1.0, (), "altitude_msl_m", 1.0)  # PX4 1.14+ GPS topics


def _num(df: pd.DataFrame, col: str) -> np.ndarray:  # NaN where a damaged record holds no number
    return pd.to_numeric(df[col], errors="coerce").to_numpy(dtype=float)


def _has_cols(df: pd.DataFrame, *cols: str) -> bool:
    return set(cols) <= set(df.columns)


def _velocity(df: pd.DataFrame, cols, per_m_s: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    if cols and _has_cols(df, *cols):
        return _num(df, cols[0]) / per_m_s, _num(df, cols[1]) / per_m_s
    return np.full(len(df), np.nan), np.full(len(df), np.nan)


def source_frame(log, name: str) -> pd.DataFrame | str:
    """time, x, y, z [m, local NED], vn, ve [m/s] from one source, or why it is unusable."""
    df = _main_source(log.messages(name))
    if name in _LOCAL:
        pos, vel, per_m = _LOCAL[name]
        if not _has_cols(df, *pos):
            return f"no {', '.join(pos)} fields"
        if name == "vehicle_local_position" and "xy_valid" in df.columns:
            df = df[_num(df, "xy_valid") > 0]
            if not len(df):
                return "xy_valid never set (no horizontal position estimate)"
        if "C" in df.columns and name.endswith("KF1"):  # EKF3 logs one row per core: keep the first core
            c = _num(df, "C")
            df = df[c == np.nanmin(c)] if np.isfinite(c).any() else df
        north, east = _num(df, pos[0]) / per_m, _num(df, pos[1]) / per_m
        if name.endswith("KF1") and not np.any(np.isfinite(north) & np.isfinite(east) & ((north != 0) | (east != 0))):
            # an EKF without GPS or other position aiding logs PN = PE = 0 (e.g. an ROV, a
            # plane that never got a fix into its EKF): a constant, not a measured position
            return "horizontal position (PN, PE) 0 throughout: the EKF had no position aiding"
        t = _num(df, "time")
        down = _num(df, pos[2]) if len(pos) == 3 else _ctun_down(log, t)
        vn, ve = _velocity(df, vel, per_m)
        return pd.DataFrame({"time": t, "x": north, "y": east, "z": down, "vn": vn, "ve": ve})
    lat_c, lon_c, deg, rel_cols, abs_col, m = _GEODETIC[name]
    if name in ("vehicle_gps_position", "sensor_gps") and _has_cols(df, *_PX4_DEGREES[:2]):
        lat_c, lon_c, deg, rel_cols, _, _ = _PX4_DEGREES
    if name in ("vehicle_gps_position", "sensor_gps") and abs_col not in df.columns:
        abs_col, m = _PX4_DEGREES[4:]
    if not _has_cols(df, lat_c, lon_c):
        return f"no {lat_c}, {lon_c} fields"
    lat, lon = _num(df, lat_c) * deg, _num(df, lon_c) * deg
    ok = np.isfinite(lat) & np.isfinite(lon) & ((lat != 0) | (lon != 0)) & (np.abs(lat) <= 90) & (np.abs(lon) <= 180)
    if "fix_type" in df.columns:  # MAVLink GPS_RAW_INT, PX4 GPS topics
        ok &= _num(df, "fix_type") >= 3  # 3: 3D fix
    if name == "GPS" and "Status" in df.columns:
        ok &= _num(df, "Status") >= 3
    if not ok.any():
        return "no sample with a 3D fix"
    df, lat, lon = df[ok], lat[ok], lon[ok]
    rel = next((c for c in rel_cols if c in df.columns), None)
    if rel is not None:
        h = _num(df, rel) * m
    elif abs_col in df.columns:  # above the first fix
        h = _num(df, abs_col) * m
        first = np.flatnonzero(np.isfinite(h))
        h = h - h[first[0]] if len(first) else h
    else:
        h = np.full(len(df), np.nan)
    vn, ve = _geodetic_velocity(df, name)
    north, east = _flat_earth(lat, lon)
    out = pd.DataFrame({"time": _num(df, "time"), "x": north, "y": east, "z": -h, "vn": vn, "ve": ve})
    out.attrs["geodetic"] = True
    out.attrs["height_from_first"] = rel is None
    return out


def _geodetic_velocity(df: pd.DataFrame, name: str) -> tuple[np.ndarray, np.ndarray]:
    if name == "GLOBAL_POSITION_INT":
        return _velocity(df, ("vx", "vy"), 100.0)
    if name in ("vehicle_gps_position", "sensor_gps"):
        return _velocity(df, ("vel_n_m_s", "vel_e_m_s"))
    if name == "GPS_RAW_INT" and _has_cols(df, "vel", "cog"):
        vel, cog = _num(df, "vel"), _num(df, "cog")
        known = (vel != 65535) & (cog != 65535)  # UINT16_MAX: unknown
        vn = np.where(known, vel / 100.0 * np.cos(np.radians(cog / 100.0)), np.nan)
        return vn, np.where(known, vel / 100.0 * np.sin(np.radians(cog / 100.0)), np.nan)
    if name == "GPS" and _has_cols(df, "Spd", "GCrs"):
        spd, crs = _num(df, "Spd"), np.radians(_num(df, "GCrs"))
        return spd * np.cos(crs), spd * np.sin(crs)
    return _velocity(df, ())


def _ctun_down(log, t: np.ndarray) -> np.ndarray:
    """NTUN has no height: CTUN's altitude at the nearest time, NED down [m] (NaN without CTUN)."""
    z = np.full(len(t), np.nan)
    if log.has("CTUN"):
        ct = log.messages("CTUN")
        col = next((c for c in ("Alt", "BarAlt") if c in ct.columns), None)
        if col is not None:
            ct = pd.DataFrame({"time": _num(ct, "time"), "alt": _num(ct, col)}).dropna().sort_values("time")
            if len(ct):
                order = np.argsort(t, kind="stable")
                ok = np.isfinite(t[order])
                q = pd.DataFrame({"time": t[order][ok], "_i": order[ok]})
                m = pd.merge_asof(q, ct, on="time", direction="nearest")
                z[m["_i"].to_numpy()] = -m["alt"].to_numpy()
    return z


def _main_source(df: pd.DataFrame) -> pd.DataFrame:
    """The rows of the (system, component) that sent most of them (the vehicle)."""
    if "src_system" not in df.columns or df.empty:
        return df
    key = df.groupby(["src_system", "src_component"]).size().idxmax()
    return df[(df["src_system"] == key[0]) & (df["src_component"] == key[1])].reset_index(drop=True)


def _flat_earth(lat_deg: np.ndarray, lon_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """North/east metres from the first fix (equirectangular; fine over a flight's extent), scaled
    at the median latitude (a corrupt first fix must not set the scale)."""
    lat0, lon0 = math.radians(lat_deg[0]), math.radians(lon_deg[0])
    lat_mid = math.radians(float(np.median(lat_deg)))
    north = (np.radians(lat_deg) - lat0) * _EARTH_RADIUS_M
    east = (np.radians(lon_deg) - lon0) * _EARTH_RADIUS_M * math.cos(lat_mid)
    return north, east


def wrap_angle(a):  # radians into (-pi, pi]
    return np.pi - np.mod(np.pi - np.asarray(a, dtype=float), 2.0 * np.pi)


def read_log(
    path: str | os.PathLike, types: set[str] | None = None, *, time_budget_s: float | None = None
) -> FlightLog:
    """A MAVLink tlog, ArduPilot DataFlash log or PX4 ULog as a :class:`FlightLog`, the readers
    :func:`candidate_formats` names tried in turn. ``types``: message types to keep (``None``: all).
    ``time_budget_s`` (``None``: 60 s plus 20 s per MB): past it the messages read so far are kept
    (``stats.truncated``), or, with none yet, :class:`FlightLogError` is raised."""
    path = Path(path)
    types = None if types is None else set(types) | ALWAYS_KEPT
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
    deadline = time.monotonic() + check_range("time_budget_s", time_budget_s, 0.0, 1e6, lo_open=True)
    if candidates == ["ulog"]:
        stats, frames, info = read_ulog(path, types, deadline)
        return FlightLog(path, stats, {}, frames, info)
    tried: list[str] = []
    results: list[tuple[ReadStats, dict]] = []
    for fmt in candidates:
        try:
            stats, rows = read_with_pymavlink(path, fmt, types, deadline)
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
    if not results:
        raise FlightLogError(
            f"flight log {path}: no valid MAVLink or DataFlash messages found "
            f"({size} bytes; tried {'; '.join(tried)}) - not a flight log (MAVLink tlog, DataFlash or PX4 ULog), "
            "or truncated"
        )
    stats, rows = max(results, key=lambda r: r[0].n_messages)  # the first of equals
    info = {}
    if stats.format == "dataflash-text":  # its lines before the first FMT: "ArduCopter V3.0.1 (5c6503e2)", ...
        with open(path, "rb") as fh:
            head = fh.read(1 << 16)
        lines = head[: max(head.find(b"FMT,"), 0)].decode("ascii", "replace").splitlines()
        banner = "; ".join(line.strip() for line in lines if line.strip())[:200]
        info = {"banner": banner} if banner else {}
    return FlightLog(path, stats, rows, info=info)


# the two third-party real-drone logs described first in ../shared/data/flightlogs/README.md
REAL_LOG_NAMES = ("dronekit_flight_replay_flight.tlog", "safe_rtl_viz_iris_2015-10-11_19-59-09.log")


def real_log_dir() -> Path:  # ../shared/data/flightlogs beside the project; it may not exist
    return (Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "flightlogs").resolve()


def real_log_paths() -> list[Path]:
    """Every log in :func:`real_log_dir` (README and licence texts aside), sorted."""
    folder = real_log_dir()
    files = folder.iterdir() if folder.is_dir() else ()
    return sorted(p for p in files if p.is_file() and p.suffix.lower() not in (".md", ".txt") and p.name[0] != ".")
