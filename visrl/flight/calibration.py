"""Motion-noise scale from real multicopter logs (SPEC section 7: calibrate, don't copy).

The emulated drone (:mod:`visrl.flight.emulator`) perturbs each action with position and heading
noise. Their scale is read off real quadcopter logs here, through :mod:`visrl.flight.flightlog`
(any MAVLink tlog or ArduPilot DataFlash log):

Hold segments (position jitter). Samples where the vehicle is airborne (more than
``min_height_m`` above the local frame's origin, or above its first sample if that lies
lower; armed when the log says), its horizontal speed
(logged velocity, else finite differences) stays below ``hold_speed_m_s`` are cut into
windows of ``hold_window_s`` seconds. Per window a straight line is fitted to north, east
and yaw against time: the residual standard deviation is the *jitter* (what the vehicle
does around where it means to be), the fitted slope the slow *drift*. Windows are pooled
over logs by their sample counts (root mean square of the per-window residual std).

Commanded turns (yaw response). Where the log records the desired yaw (DataFlash ``ATT``
``DesYaw``), every jump of the desired yaw by more than ``min_turn_deg`` starts a turn;
the response until the next jump (at most ``turn_window_s``) gives the slew rate (60 % of
the turn divided by the time from 80 % to 20 % of the error left), the time constant
(time to 63 % of the turn), the overshoot (largest error past the target, as a fraction of
the turn) and the settled error (std of the error from ``settle_s`` after the 10 % point
to the window's end).

Pilot turns (tlog without a desired yaw). Runs of ``|yawspeed| > pilot_turn_rate`` give
the peak yaw rate of each turn; reported beside the commanded-turn numbers, not used for
the rate limit (a pilot's stick is not the controller's limit).

``python -m visrl.flight.calibration [LOG ...]`` prints the derived numbers (default: the two
third-party logs in ``../shared/data/flightlogs``); the emulator's documented defaults
quote that output.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from visrl.flight.flightlog import FlightLog, FlightLogError, read_log, real_log_paths, wrap_angle
from visrl.core.validation import check_range

_CALIBRATION_TYPES = {
    "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "ATTITUDE", "HEARTBEAT",  # tlog
    "EKF1", "NKF1", "XKF1", "POS", "ATT", "MODE", "EV",  # DataFlash
}


@dataclass(frozen=True)
class CalibrationSettings:
    """How hold windows and turns are detected."""

    hold_speed_m_s: float = 0.5
    """Horizontal speed below which the vehicle counts as holding position."""
    hold_window_s: float = 3.0
    """Length of the windows a hold is cut into (one linear fit per window)."""
    min_height_m: float = 1.0
    """Airborne test: height above the ground (local origin, or the first sample if lower)."""
    min_turn_deg: float = 20.0
    """Smallest jump of the desired yaw that counts as a commanded turn."""
    turn_window_s: float = 15.0
    """Longest response window after a commanded turn."""
    settle_s: float = 1.0
    """Settled error is measured from this long after the error first falls to 10 %."""
    pilot_turn_rate: float = math.radians(20.0)
    """|yawspeed| [rad/s] above which a pilot turn is in progress (logs without desired yaw)."""

    def __post_init__(self) -> None:
        check_range("hold_speed_m_s", self.hold_speed_m_s, 0.0, 5.0, lo_open=True)
        check_range("hold_window_s", self.hold_window_s, 1.0, 60.0)
        check_range("min_height_m", self.min_height_m, 0.0, 50.0)
        check_range("min_turn_deg", self.min_turn_deg, 1.0, 180.0)
        check_range("turn_window_s", self.turn_window_s, 1.0, 120.0)
        check_range("settle_s", self.settle_s, 0.0, 30.0)
        check_range("pilot_turn_rate", self.pilot_turn_rate, 0.0, 10.0, lo_open=True)


@dataclass(frozen=True)
class MotionCalibration:
    """Motion-noise numbers derived from real logs (nan where no log had the data)."""

    sources: tuple[str, ...]
    """File names of the logs used."""
    hold_jitter_m: float
    """Per-axis std [m] of horizontal position about its linear trend while holding."""
    hold_drift_m_s: float
    """Median horizontal drift speed [m/s] (fitted slope) while holding."""
    hold_yaw_jitter_rad: float
    """Std [rad] of yaw about its linear trend while holding."""
    n_hold_windows: int
    """Hold windows used."""
    hold_seconds: float
    """Total duration of the hold windows [s]."""
    yaw_rate_limit_rad_s: float
    """Median slew rate [rad/s] in commanded turns."""
    yaw_time_constant_s: float
    """Median time [s] to 63 % of a commanded turn."""
    yaw_overshoot_frac: float
    """Median overshoot of commanded turns, as a fraction of the turn."""
    yaw_settled_error_rad: float
    """Std [rad] of the yaw error once a commanded turn has settled."""
    n_commanded_turns: int
    """Commanded turns used."""
    pilot_turn_peak_rate_rad_s: float
    """Median per-turn peak |yawspeed| [rad/s] of pilot turns (logs without a desired yaw)."""
    n_pilot_turns: int
    """Pilot turns found."""

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class CalibrationReport:
    """The derived parameters plus the windows and turns they came from."""

    params: MotionCalibration
    holds: pd.DataFrame
    """One row per hold window: source, start, duration, n, jitter_x, jitter_y, yaw_jitter, drift."""
    turns: pd.DataFrame
    """One row per commanded turn: source, start, size_rad, rate, tau, overshoot, settled_std."""
    pilot_turns: pd.DataFrame
    """One row per pilot turn: source, start, duration, peak_rate, change_rad."""
    trajectories: dict[str, pd.DataFrame] = field(default_factory=dict)
    """Each log's trajectory (time from its first sample)."""
    read_notes: dict[str, str] = field(default_factory=dict)
    """Each log's read summary (messages, corrupt packets skipped)."""


# ---------------------------------------------------------------------------------------------


def _velocity(log: FlightLog, traj: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal velocity per trajectory row: logged where possible, else finite differences."""
    src = None
    if log.is_dataflash:
        for name in ("XKF1", "NKF1", "EKF1"):
            if log.has(name):
                df = log.messages(name)
                if "C" in df.columns:
                    df = df[df["C"] == df["C"].min()]
                src = (df["TimeUS"].to_numpy() / 1e6, df["VN"].to_numpy(float), df["VE"].to_numpy(float))
                break
    elif log.has("LOCAL_POSITION_NED"):
        df = log.messages("LOCAL_POSITION_NED")
        src = (df["time"].to_numpy(), df["vx"].to_numpy(float), df["vy"].to_numpy(float))
    t = traj["time"].to_numpy()
    if src is not None and len(src[0]) == len(t) and np.allclose(np.sort(src[0]), t):
        order = np.argsort(src[0], kind="stable")
        return src[1][order], src[2][order]
    if len(t) < 2:
        return np.zeros(len(t)), np.zeros(len(t))
    return np.gradient(traj["x"].to_numpy(), t), np.gradient(traj["y"].to_numpy(), t)


def _armed(log: FlightLog, t: np.ndarray) -> np.ndarray:
    """Armed flag per time (True when the log does not say)."""
    if not log.is_dataflash and log.has("HEARTBEAT"):
        hb = log.messages("HEARTBEAT")
        hb = hb[(hb["src_component"] == 1) & (hb["type"] != 6)]  # vehicle autopilot, not a GCS
        if len(hb):
            armed = (hb["base_mode"].to_numpy() & 128) > 0
            idx = np.searchsorted(hb["time"].to_numpy(), t, side="right") - 1
            return np.where(idx >= 0, armed[np.clip(idx, 0, None)], False)
    if log.is_dataflash and log.has("EV"):
        ev = log.messages("EV")  # ArduPilot event ids: 10 armed, 11 disarmed
        ev = ev[ev["Id"].isin([10, 11])]
        if len(ev):
            state = ev["Id"].to_numpy() == 10
            idx = np.searchsorted(ev["time"].to_numpy(), t, side="right") - 1
            return np.where(idx >= 0, state[np.clip(idx, 0, None)], False)
    return np.ones(len(t), dtype=bool)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) index pairs of the True runs of a boolean array."""
    m = np.concatenate([[False], mask, [False]]).astype(int)
    d = np.diff(m)
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def _detrended_std(t: np.ndarray, v: np.ndarray) -> tuple[float, float]:
    """(residual std, slope) of a least-squares line through (t, v)."""
    tc = t - t.mean()
    slope = float(np.dot(tc, v - v.mean()) / np.dot(tc, tc)) if np.dot(tc, tc) > 0 else 0.0
    resid = v - v.mean() - slope * tc
    return float(np.sqrt(np.mean(resid**2))), slope


def hold_windows(log: FlightLog, settings: CalibrationSettings = CalibrationSettings()) -> pd.DataFrame:
    """Hold windows of one log (see module doc); empty frame when there are none."""
    traj = log.trajectory()
    t = traj["time"].to_numpy()
    vx, vy = _velocity(log, traj)
    z = traj["z"].to_numpy()
    # local NED frames start at home on the ground; a first sample above the origin is on the ground
    height = max(float(z[0]), 0.0) - z
    holding = (np.hypot(vx, vy) < settings.hold_speed_m_s) & (height > settings.min_height_m) & _armed(log, t)
    rows = []
    for a, b in _runs(holding):
        start = a
        while start < b:
            stop = start + int(np.searchsorted(t[start:b], t[start] + settings.hold_window_s))
            if stop >= b and t[b - 1] - t[start] < settings.hold_window_s * 0.9:
                break  # the leftover is clearly shorter than a window (90 %: allow for the sample spacing)
            stop = min(stop, b)
            sl = slice(start, stop)
            if stop - start >= 5:
                jx, sx = _detrended_std(t[sl], traj["x"].to_numpy()[sl])
                jy, sy = _detrended_std(t[sl], traj["y"].to_numpy()[sl])
                yaw = np.unwrap(traj["yaw"].to_numpy()[sl])
                jyaw = _detrended_std(t[sl], yaw)[0] if np.all(np.isfinite(yaw)) else np.nan
                rows.append(dict(source=log.path.name, start=t[start] - t[0], duration=t[stop - 1] - t[start], n=stop - start,
                                 jitter_x=jx, jitter_y=jy, yaw_jitter=jyaw, drift=math.hypot(sx, sy)))
            start = stop
    cols = ["source", "start", "duration", "n", "jitter_x", "jitter_y", "yaw_jitter", "drift"]
    return pd.DataFrame(rows, columns=cols).astype({c: float for c in cols[1:]})


def commanded_turns(log: FlightLog, settings: CalibrationSettings = CalibrationSettings(), t_ref: float | None = None) -> pd.DataFrame:
    """Responses to jumps of the desired yaw (DataFlash ATT DesYaw); empty without one.

    ``start`` is seconds from ``t_ref`` (default: the first attitude sample).
    """
    cols = ["source", "start", "size_rad", "rate", "tau", "overshoot", "settled_std"]
    try:
        att = log.attitude()
    except FlightLogError:
        return pd.DataFrame(columns=cols)
    if "des_yaw" not in att.columns or len(att) < 3:
        return pd.DataFrame(columns=cols)
    t = att["time"].to_numpy()
    des = att["des_yaw"].to_numpy()
    yaw = att["yaw"].to_numpy()
    t0 = t[0] if t_ref is None else t_ref
    jumps = np.flatnonzero(np.abs(wrap_angle(np.diff(des))) > math.radians(settings.min_turn_deg)) + 1
    rows = []
    for i, k in enumerate(jumps):
        end_t = t[k] + settings.turn_window_s
        stop = jumps[i + 1] if i + 1 < len(jumps) else len(t)
        stop = min(stop, int(np.searchsorted(t, end_t)))
        if stop - k < 5:
            continue
        err = wrap_angle(des[k:stop] - yaw[k:stop])
        tt = t[k:stop] - t[k]
        e0 = err[0]
        size = abs(e0)
        if size < math.radians(settings.min_turn_deg):
            continue
        frac = err / e0  # 1 at the start, 0 on target, negative past it
        i80 = np.flatnonzero(frac <= 0.8)
        i63 = np.flatnonzero(frac <= 1 - 0.632)
        i20 = np.flatnonzero(frac <= 0.2)
        i10 = np.flatnonzero(frac <= 0.1)
        if not (len(i80) and len(i20) and len(i63) and len(i10)):
            continue  # never got there within the window
        dt = tt[i20[0]] - tt[i80[0]]
        rate = 0.6 * size / dt if dt > 0 else np.nan
        after = frac[i10[0]:]
        overshoot = max(0.0, float(-after.min()))
        settle_from = tt[i10[0]] + settings.settle_s
        settled = err[tt >= settle_from]
        rows.append(dict(source=log.path.name, start=t[k] - t0, size_rad=size, rate=rate, tau=tt[i63[0]],
                         overshoot=overshoot, settled_std=float(np.sqrt(np.mean(settled**2))) if len(settled) >= 3 else np.nan))
    return pd.DataFrame(rows, columns=cols).astype({c: float for c in cols[1:]})


def pilot_turns(log: FlightLog, settings: CalibrationSettings = CalibrationSettings(), t_ref: float | None = None) -> pd.DataFrame:
    """Runs of fast yawing in logs with ATTITUDE yawspeed (pilot or autopilot, no desired yaw).

    ``start`` is seconds from ``t_ref`` (default: the first attitude sample).
    """
    cols = ["source", "start", "duration", "peak_rate", "change_rad"]
    if log.is_dataflash or not log.has("ATTITUDE"):
        return pd.DataFrame(columns=cols)
    att = log.attitude()
    t = att["time"].to_numpy()
    rate = att["yawspeed"].to_numpy()
    yaw = np.unwrap(att["yaw"].to_numpy())
    armed = _armed(log, t)
    t0 = t[0] if t_ref is None else t_ref
    rows = []
    for a, b in _runs((np.abs(rate) > settings.pilot_turn_rate) & armed):
        if b - a < 2:
            continue
        rows.append(dict(source=log.path.name, start=t[a] - t0, duration=t[b - 1] - t[a],
                         peak_rate=float(np.abs(rate[a:b]).max()), change_rad=float(yaw[b - 1] - yaw[max(a - 1, 0)])))
    return pd.DataFrame(rows, columns=cols).astype({c: float for c in cols[1:]})


def _pooled_rms(values: pd.Series, weights: pd.Series) -> float:
    v = values.to_numpy(float)
    w = weights.to_numpy(float)
    ok = np.isfinite(v)
    return float(np.sqrt(np.sum(w[ok] * v[ok] ** 2) / np.sum(w[ok]))) if ok.any() else float("nan")


def _median(s: pd.Series) -> float:
    s = s.dropna()
    return float(s.median()) if len(s) else float("nan")


def calibrate(paths: Sequence[str | Path] | None = None, settings: CalibrationSettings = CalibrationSettings()) -> CalibrationReport:
    """Derive motion-noise parameters from real logs (default: the third-party logs present).

    Raises :class:`visrl.flight.flightlog.FlightLogError` for an unreadable log and ``ValueError``
    when no log is given or found.
    """
    paths = list(real_log_paths() if paths is None else paths)
    if not paths:
        raise ValueError("paths must name at least one MAVLink tlog or DataFlash log; got none "
                         "(and ../shared/data/flightlogs has none)")
    holds, turns, pturns, trajs, notes = [], [], [], {}, {}
    for p in paths:
        log = read_log(p, types=_CALIBRATION_TYPES)
        traj = log.trajectory()
        trajs[log.path.name] = traj.assign(time=traj["time"] - traj["time"].iloc[0])
        notes[log.path.name] = log.stats.summary()
        t_ref = float(traj["time"].iloc[0])  # every start time counts from the first position sample
        holds.append(hold_windows(log, settings))
        turns.append(commanded_turns(log, settings, t_ref))
        pturns.append(pilot_turns(log, settings, t_ref))
    holds_df = pd.concat(holds, ignore_index=True)
    turns_df = pd.concat(turns, ignore_index=True)
    pturns_df = pd.concat(pturns, ignore_index=True)
    n = holds_df["n"] if len(holds_df) else pd.Series(dtype=float)
    jitter = (
        float(np.sqrt(0.5 * (_pooled_rms(holds_df["jitter_x"], n) ** 2 + _pooled_rms(holds_df["jitter_y"], n) ** 2)))
        if len(holds_df) else float("nan")
    )
    params = MotionCalibration(
        sources=tuple(Path(p).name for p in paths),
        hold_jitter_m=jitter,
        hold_drift_m_s=_median(holds_df["drift"]),
        hold_yaw_jitter_rad=_pooled_rms(holds_df["yaw_jitter"], n) if len(holds_df) else float("nan"),
        n_hold_windows=len(holds_df),
        hold_seconds=float(holds_df["duration"].sum()),
        yaw_rate_limit_rad_s=_median(turns_df["rate"]),
        yaw_time_constant_s=_median(turns_df["tau"]),
        yaw_overshoot_frac=_median(turns_df["overshoot"]),
        yaw_settled_error_rad=float(np.sqrt(np.nanmean(turns_df["settled_std"].to_numpy(float) ** 2)))
        if turns_df["settled_std"].notna().any() else float("nan"),
        n_commanded_turns=len(turns_df),
        pilot_turn_peak_rate_rad_s=_median(pturns_df["peak_rate"]),
        n_pilot_turns=len(pturns_df),
    )
    return CalibrationReport(params=params, holds=holds_df, turns=turns_df, pilot_turns=pturns_df,
                             trajectories=trajs, read_notes=notes)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m visrl.flight.calibration", description=__doc__.splitlines()[0])
    parser.add_argument("logs", nargs="*", help="tlog / DataFlash logs (default: ../shared/data/flightlogs)")
    args = parser.parse_args(argv)
    try:
        report = calibrate(args.logs or None)
    except ValueError as exc:  # FlightLogError included: say what is wrong, no traceback
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for note in report.read_notes.values():
        print(note)
    print(json.dumps(report.params.to_dict(), indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
