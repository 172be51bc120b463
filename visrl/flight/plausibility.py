"""What kind of vehicle wrote a log, and which of its positions are physically possible.

Vehicle class (:func:`vehicle_class`), from the log's own word, first found wins: the vehicle
autopilot's HEARTBEAT ``type`` (not a ground station's, gimbal's or camera's); an ArduPilot
firmware banner (a DataFlash ``MSG`` record such as "ArduPlane V4.2.3 (55685c43)", or a text
log's banner line before the first ``FMT``); PX4's ``sys_name``, ``vehicle_status`` (``is_vtol``,
``vehicle_type``) or ``MAV_TYPE`` parameter.

Plausibility (:func:`implausible`): a decoded position can still be garbage (a record shifted by
an inserted signature block decodes to 2.2e12 m from home). Dropped: rows farther than
:data:`MAX_RANGE_M` from the first plausible fix (the first within that range of the median fix,
so that one corrupt first record cannot become the reference), and rows reached from the last
kept row faster than the vehicle class's :data:`MAX_SPEED_M_S` (plus :data:`JUMP_SLACK_M`).
"""

from __future__ import annotations

import re

import numpy as np
import pandas as pd

from visrl.flight.logformats import mavlink2

# fastest plausible speed [m/s] between two position rows, per vehicle class (well above what such a
# vehicle flies, drives or dives: racing quadcopters ~40 m/s, small planes ~50 m/s, ROVs ~2 m/s);
# "unknown": the log does not say
MAX_SPEED_M_S = dict(multicopter=40.0, ground=40.0, underwater=10.0) | dict.fromkeys(
    ("fixed-wing", "vtol", "other", "unknown"), 100.0
)
VEHICLE_CLASSES = tuple(MAX_SPEED_M_S)
# farthest plausible distance [m] from the log's first fix (3D where heights are known): far beyond a
# small vehicle's flight, far below what a corrupt record decodes to
MAX_RANGE_M = 50_000.0
JUMP_SLACK_M = 10.0  # distance [m] any two rows may differ by whatever the time between them (fix noise)

_MAV_TYPE_PATTERNS = (  # (pattern in the MAV_TYPE name, class), first match wins: VTOL_QUADROTOR is a VTOL
    ("VTOL", "vtol"),
    ("ROTOR|COPTER|COAXIAL", "multicopter"),
    ("FIXED_WING|FLAPPING_WING", "fixed-wing"),
    ("GROUND_ROVER|GROUND_QUADRUPED", "ground"),
    ("SUBMARINE", "underwater"),
    ("SURFACE_BOAT|AIRSHIP|FREE_BALLOON|ROCKET|KITE|PARAFOIL", "other"),
)
_MAV_TYPE_CLASS = {  # types not matched (GCS, gimbal, camera, ...) are not vehicles
    k: next(c for p, c in _MAV_TYPE_PATTERNS if re.search(p, e.name))
    for k, e in mavlink2.enums["MAV_TYPE"].items()
    if any(re.search(p, e.name) for p, _ in _MAV_TYPE_PATTERNS)
}

_BANNER_CLASS = (  # (pattern, class), first match wins: "ArduCopter", "Copter 4.x", "ArduPlane", ...
    (re.compile(r"\bArduSub\b|\bSub V?\d", re.I), "underwater"),
    (re.compile(r"\b(Ardu)?Rover\b", re.I), "ground"),
    (re.compile(r"\b(Ardu)?Plane\b", re.I), "fixed-wing"),
    (re.compile(r"\b(Ardu)?Copter\b|\bArduHeli\b", re.I), "multicopter"),
    (re.compile(r"\bBlimp\b|\bAntennaTracker\b", re.I), "other"),
)
_PX4_VEHICLE_TYPE = {1: "multicopter", 2: "fixed-wing", 3: "ground"}  # vehicle_status.vehicle_type


class ImplausiblePositionWarning(UserWarning):
    """Positions were dropped as physically impossible (:func:`implausible`)."""


def vehicle_class(log) -> tuple[str, str]:  # (one of VEHICLE_CLASSES, the evidence) of a FlightLog
    if log.has("HEARTBEAT"):
        hb = log.messages("HEARTBEAT")
        if "type" in hb.columns and len(hb):
            kinds = pd.to_numeric(hb["type"], errors="coerce")
            vehicle = hb[kinds.isin(list(_MAV_TYPE_CLASS))]
            if len(vehicle):
                mav_type = int(pd.to_numeric(vehicle["type"]).mode().iloc[0])
                evidence = f"HEARTBEAT type {mav_type} ({mavlink2.enums['MAV_TYPE'][mav_type].name})"
                return _MAV_TYPE_CLASS[mav_type], evidence
    texts = [str(v) for v in log.messages("MSG")["Message"]] if log.has("MSG") else []
    texts += [line for k in ("banner", "sys_name") if k in log.info for line in str(log.info[k]).split("; ")]
    for text in texts:  # an ArduPilot firmware banner: "ArduPlane V4.2.3 (55685c43)", ...
        cls = next((c for pattern, c in _BANNER_CLASS if pattern.search(text)), None)
        if cls is not None:
            return cls, f"firmware banner '{text.strip()}'"
    if log.has("vehicle_status"):
        st = log.messages("vehicle_status")
        if "is_vtol" in st.columns and (pd.to_numeric(st["is_vtol"], errors="coerce") == 1).any():
            return "vtol", "ULog vehicle_status is_vtol"
        if "vehicle_type" in st.columns and len(st):
            vt = int(pd.to_numeric(st["vehicle_type"], errors="coerce").fillna(0).mode().iloc[0])
            if vt in _PX4_VEHICLE_TYPE:
                return _PX4_VEHICLE_TYPE[vt], f"ULog vehicle_status vehicle_type {vt}"
    mav_type = log.info.get("MAV_TYPE")
    if isinstance(mav_type, int) and mav_type in _MAV_TYPE_CLASS:
        return _MAV_TYPE_CLASS[mav_type], f"parameter MAV_TYPE {mav_type} ({mavlink2.enums['MAV_TYPE'][mav_type].name})"
    return "unknown", "no HEARTBEAT type, firmware banner or vehicle_status"


def implausible(frame: pd.DataFrame, vehicle: str) -> tuple[np.ndarray, int, int]:
    """(drop mask, rows too far, rows reached too fast) of a time-sorted position frame (z may be NaN)."""
    t = frame["time"].to_numpy(float)
    p = np.column_stack([frame["x"].to_numpy(float), frame["y"].to_numpy(float), frame["z"].to_numpy(float)])
    p[:, 2] = np.where(np.isfinite(p[:, 2]), p[:, 2], np.nan)
    n = len(t)
    drop = np.zeros(n, dtype=bool)
    if n == 0:
        return drop, 0, 0

    def dist(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        d = a - b
        d[..., 2] = np.where(np.isfinite(d[..., 2]), d[..., 2], 0.0)  # no height: horizontal distance
        return np.sqrt(np.sum(d * d, axis=-1))

    median = np.nanmedian(p, axis=0)
    median[2] = median[2] if np.isfinite(median[2]) else 0.0
    near_median = np.flatnonzero(dist(p, median) <= MAX_RANGE_M)
    if not len(near_median):
        return np.ones(n, dtype=bool), n, 0
    ref = int(near_median[0])
    far = dist(p, p[ref]) > MAX_RANGE_M
    far[:ref] = True  # before the first plausible fix: farther than the range from the median
    drop |= far
    v_max = MAX_SPEED_M_S[vehicle]
    last = ref
    jumps = 0
    for i in range(ref + 1, n):
        if far[i]:
            continue
        step_i = float(dist(p[i], p[last]))
        if step_i > v_max * max(t[i] - t[last], 0.0) + JUMP_SLACK_M:
            drop[i] = True
            jumps += 1
        else:
            last = i
    return drop, int(far.sum()), jumps
