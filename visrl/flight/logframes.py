"""The frames :class:`visrl.flight.flightlog.FlightLog` builds from one log's messages: positions
from one source (local NED metres; latitude/longitude as a flat-earth frame) and attitude.

Each function takes the :class:`~visrl.flight.flightlog.FlightLog` (its ``messages``, ``has``,
``path``); the choice among sources, the plausibility filter and the caching stay there.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from visrl.flight.logformats import FlightLogError

_EARTH_RADIUS_M = 6378137.0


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


def source_frame(log, name: str) -> pd.DataFrame | str:
    """time, x, y, z [m, local NED], vn, ve [m/s, NaN when not logged] from one source, or why it is unusable."""
    df = log.messages(name)
    if name == "vehicle_local_position":
        if not _has_cols(df, "x", "y", "z"):
            return "no x, y, z fields"
        if "xy_valid" in df.columns:
            df = df[_num(df, "xy_valid") > 0]
            if not len(df):
                return "xy_valid never set (no horizontal position estimate)"
        vn, ve = (_num(df, "vx"), _num(df, "vy")) if _has_cols(df, "vx", "vy") else (None, None)
        nan = np.full(len(df), np.nan)
        return pd.DataFrame(
            {
                "time": _num(df, "time"),
                "x": _num(df, "x"),
                "y": _num(df, "y"),
                "z": _num(df, "z"),
                "vn": nan if vn is None else vn,
                "ve": nan if ve is None else ve,
            }
        )
    if name in ("LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "GPS_RAW_INT"):
        df = _main_source(df)
    nan = np.full(len(df), np.nan)
    if name == "LOCAL_POSITION_NED":
        if not _has_cols(df, "x", "y", "z"):
            return "no x, y, z fields"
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
            return "no PN, PE, PD fields"
        if "C" in df.columns:  # EKF3 logs one row per core: keep the first core
            c = _num(df, "C")
            df = df[c == np.nanmin(c)] if np.isfinite(c).any() else df
        pn, pe = _num(df, "PN"), _num(df, "PE")
        if not np.any(np.isfinite(pn) & np.isfinite(pe) & ((pn != 0) | (pe != 0))):
            # an EKF without GPS or other position aiding logs PN = PE = 0 (e.g. an ROV, a
            # plane that never got a fix into its EKF): a constant, not a measured position
            return "horizontal position (PN, PE) 0 throughout: the EKF had no position aiding"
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
            return "no PosX, PosY fields"
        t = _num(df, "time")
        z = np.full(len(df), np.nan)
        if log.has("CTUN"):  # NTUN has no height: take CTUN's altitude at the nearest time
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
        vn, ve = (_num(df, "VelX") / 100.0, _num(df, "VelY") / 100.0) if _has_cols(df, "VelX", "VelY") else (nan, nan)
        return pd.DataFrame(
            {"time": t, "x": _num(df, "PosX") / 100.0, "y": _num(df, "PosY") / 100.0, "z": z, "vn": vn, "ve": ve}
        )
    # latitude / longitude sources: keep the samples with a fix
    mavlink_style = name in ("GLOBAL_POSITION_INT", "GPS_RAW_INT", "vehicle_gps_position", "sensor_gps")
    lat_c, lon_c, scale = ("lat", "lon", 1e-7) if mavlink_style else ("Lat", "Lng", 1.0)
    if name == "sensor_gps" and _has_cols(df, "latitude_deg", "longitude_deg"):  # PX4 1.14+
        lat_c, lon_c, scale = "latitude_deg", "longitude_deg", 1.0
    if not _has_cols(df, lat_c, lon_c):
        return f"no {lat_c}, {lon_c} fields"
    lat, lon = _num(df, lat_c) * scale, _num(df, lon_c) * scale
    ok = _with_fix(lat, lon)
    if "fix_type" in df.columns:  # MAVLink GPS_RAW_INT, PX4 GPS topics
        ok &= _num(df, "fix_type") >= 3  # 3: 3D fix
    if name == "GPS" and "Status" in df.columns:
        ok &= _num(df, "Status") >= 3  # 3: 3D fix
    if not ok.any():
        return "no sample with a 3D fix"
    df, lat, lon = df[ok], lat[ok], lon[ok]
    vn = ve = np.full(len(df), np.nan)
    if name == "GLOBAL_POSITION_INT":
        h = _height_from(df, ("relative_alt",), "alt", 1e-3)
        if _has_cols(df, "vx", "vy"):
            vn, ve = _num(df, "vx") / 100.0, _num(df, "vy") / 100.0
    elif name in ("vehicle_gps_position", "sensor_gps"):
        h = _height_from(
            df, (), "alt" if "alt" in df.columns else "altitude_msl_m", 1e-3 if "alt" in df.columns else 1.0
        )
        if _has_cols(df, "vel_n_m_s", "vel_e_m_s"):
            vn, ve = _num(df, "vel_n_m_s"), _num(df, "vel_e_m_s")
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
    out = pd.DataFrame({"time": _num(df, "time"), "x": north, "y": east, "z": -h, "vn": vn, "ve": ve})
    out.attrs["geodetic"] = True
    out.attrs["height_from_first"] = not any(c in df.columns for c in ("relative_alt", "RelAlt", "RAlt"))
    return out


def attitude_frame(log) -> pd.DataFrame:
    """time, roll, pitch, yaw [rad] (and yawspeed [rad/s] or des_yaw [rad] where the log has them)."""
    if log.has("ATT"):
        df = log.messages("ATT")
        if not _has_cols(df, "Roll", "Pitch", "Yaw"):
            raise FlightLogError(f"flight log {log.path}: ATT messages without Roll, Pitch, Yaw")
        out = pd.DataFrame({"time": _num(df, "time")})
        for col in ("Roll", "Pitch", "Yaw"):
            out[col.lower()] = np.deg2rad(_num(df, col))
        des = next((c for c in ("DesYaw", "NavYaw") if c in df.columns), None)  # NavYaw: ArduCopter 3.1
        if des is not None:
            out["des_yaw"] = wrap_angle(np.deg2rad(_num(df, des)))
        out["yaw"] = wrap_angle(out["yaw"].to_numpy())
    elif log.has("ATTITUDE"):
        df = _main_source(log.messages("ATTITUDE"))
        if not _has_cols(df, "roll", "pitch", "yaw"):
            raise FlightLogError(f"flight log {log.path}: ATTITUDE messages without roll, pitch, yaw")
        out = pd.DataFrame({c: _num(df, c) for c in ("time", "roll", "pitch", "yaw")})
        out["yawspeed"] = _num(df, "yawspeed") if "yawspeed" in df.columns else np.nan
    elif log.has("vehicle_attitude"):
        df = log.messages("vehicle_attitude")
        if not _has_cols(df, "q[0]", "q[1]", "q[2]", "q[3]"):
            raise FlightLogError(f"flight log {log.path}: vehicle_attitude without the quaternion q[0..3]")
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
        raise FlightLogError(f"flight log {log.path}: no attitude messages (ATTITUDE, ATT or vehicle_attitude)")
    out = out[np.isfinite(out["time"])].sort_values("time", kind="stable").reset_index(drop=True)
    if not len(out):
        raise FlightLogError(f"flight log {log.path}: no attitude samples with a valid time")
    return out


def _main_source(df: pd.DataFrame) -> pd.DataFrame:
    """Rows from the (system, component) that sent most of this message type (the vehicle)."""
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


def wrap_angle(a):
    """Wrap radians into (-pi, pi]."""
    a = np.asarray(a, dtype=float)
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)
