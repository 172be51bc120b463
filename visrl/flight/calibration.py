"""Motion-noise scale from real multicopter logs (docs/method.md §10.2: calibrate, don't copy).

The emulated drone (:mod:`visrl.flight.emulator`) perturbs each action with position and heading
noise. Their scale is read off real quadcopter logs here, through :mod:`visrl.flight.flightlog`
(any MAVLink tlog, ArduPilot DataFlash log or PX4 ULog):

Which logs serve. Only multicopters' logs feed the hover and turn statistics: the vehicle class
comes from the log's own word (:func:`visrl.flight.plausibility.vehicle_class`: HEARTBEAT
``type``, the DataFlash firmware banner, ULog ``sys_name`` / ``vehicle_status``); a fixed-wing,
VTOL, ground, surface or underwater vehicle's log is not used, and its row says so. A log of
unknown class (it does not say) is used.

Hold segments (position jitter). Samples where the vehicle is armed and airborne, and its
horizontal speed (logged velocity, else finite differences) stays below ``hold_speed_m_s``,
are cut into windows of ``hold_window_s`` seconds. Armed needs the log's evidence (the
autopilot HEARTBEAT's armed flag, DataFlash ``ARM`` or ``EV`` arm/disarm events, ULog
``vehicle_status.arming_state``): a log without any is not treated as armed. Airborne needs
more than the estimator's height above its origin, which can drift by metres on a vehicle
parked on the ground: a climb of more than ``min_height_m`` above the height the vehicle had
when it was armed (its last position sample before arming, or its first within
:data:`visrl.flight.armed.ARMING_GAP_S` after a logged arming); an armed span with neither
(armed before the log begins) gives no hold. Per window a straight line is fitted to north, east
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

Any position source :mod:`visrl.flight.flightlog` finds serves (LOCAL_POSITION_NED, EKF, GLOBAL_POSITION_INT,
POS, GPS, NTUN). A log that gives no hold window, no commanded turn, or nothing at all (no
position data, unreadable content, not a multicopter) is not an error: ``report.logs`` has one
row per log with a ``note`` saying why ("no hold window (never airborne ...)", "no commanded
turn (the log records no desired yaw ...)", "not used: ..."), and the command prints those notes.

``python -m visrl.flight.calibration [LOG ...]`` prints, per log, whether it was used and why
not, then the derived numbers (default: every log in ``../shared/data/flightlogs``).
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

from visrl.core.validation import check_range
from visrl.flight.armed import armed_at, ground_climb, runs
from visrl.flight.flightlog import POSITION_SOURCES, FlightLog, FlightLogError, read_log, real_log_paths, wrap_angle

_CALIBRATION_TYPES = set(POSITION_SOURCES) | {
    "ATTITUDE",
    "HEARTBEAT",  # tlog
    "ATT",
    "CTUN",
    "MODE",
    "EV",
    "ARM",
    "MSG",  # DataFlash (CTUN: the height beside NTUN positions)
    "vehicle_attitude",
    "vehicle_status",  # PX4 ULog
}
HOVERING_CLASSES = ("multicopter", "unknown")
"""Vehicle classes whose logs feed the hover statistics (:data:`visrl.flight.plausibility.VEHICLE_CLASSES`)."""


@dataclass(frozen=True)
class CalibrationSettings:
    """How hold windows and turns are detected."""

    hold_speed_m_s: float = 0.5
    """Horizontal speed below which the vehicle counts as holding position."""
    hold_window_s: float = 3.0
    """Length of the windows a hold is cut into (one linear fit per window)."""
    min_height_m: float = 1.0
    """Airborne test: climb [m] above the height the vehicle had when it was armed."""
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


LOG_COLUMNS = [
    "source",
    "format",
    "vehicle",
    "position_source",
    "hold_windows",
    "commanded_turns",
    "pilot_turns",
    "used",
    "note",
]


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
    """Each readable log's read summary (messages, corrupt packets skipped, implausible positions dropped)."""
    logs: pd.DataFrame = field(default_factory=lambda: pd.DataFrame(columns=LOG_COLUMNS))
    """One row per log given: source, format, vehicle (class and evidence), position_source,
    hold_windows, commanded_turns, pilot_turns, used (it contributed a hold or a turn) and note
    (why it gave no hold window or no commanded turn, or could not be used at all; empty when it
    gave both)."""

    def warnings(self) -> list[str]:
        """One line per log note, e.g. ``x.log: no hold window (never airborne ...)``."""
        return [f"{r.source}: {r.note}" for r in self.logs.itertuples() if r.note]

    def verdicts(self) -> list[str]:
        """One line per log: used (with what it gave) or not used, and why."""
        out = []
        for r in self.logs.itertuples():
            if r.used:
                gave = f"{r.hold_windows} hold windows, {r.commanded_turns} commanded turns"
                out.append(f"{r.source}: used ({r.vehicle}; {gave})" + (f"; {r.note}" if r.note else ""))
            else:
                why = r.note[len("not used: ") :] if r.note.startswith("not used: ") else r.note
                out.append(f"{r.source}: not used: {why}")
        return out


# ---------------------------------------------------------------------------------------------


def _velocity(pos: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal velocity per position row: logged (``vn``, ``ve``) where the source has it, else finite differences."""
    vn, ve = pos["vn"].to_numpy(float), pos["ve"].to_numpy(float)
    if np.all(np.isfinite(vn)) and np.all(np.isfinite(ve)):
        return vn, ve
    t = pos["time"].to_numpy(float)
    if len(t) < 2 or np.any(np.diff(t) <= 0):
        # repeated times (or a single sample): differences over the unique times
        if len(t) < 2:
            return np.zeros(len(t)), np.zeros(len(t))
        tu, idx = np.unique(t, return_index=True)
        if len(tu) < 2:
            return np.zeros(len(t)), np.zeros(len(t))
        gx = np.gradient(pos["x"].to_numpy(float)[idx], tu)
        gy = np.gradient(pos["y"].to_numpy(float)[idx], tu)
        k = np.searchsorted(tu, t)
        return gx[k], gy[k]
    return np.gradient(pos["x"].to_numpy(float), t), np.gradient(pos["y"].to_numpy(float), t)


def _detrended_std(t: np.ndarray, v: np.ndarray) -> tuple[float, float]:
    """(residual std, slope) of a least-squares line through (t, v)."""
    tc = t - t.mean()
    slope = float(np.dot(tc, v - v.mean()) / np.dot(tc, tc)) if np.dot(tc, tc) > 0 else 0.0
    resid = v - v.mean() - slope * tc
    return float(np.sqrt(np.mean(resid**2))), slope


def _holding(log: FlightLog, settings: CalibrationSettings) -> tuple[pd.DataFrame, np.ndarray, str]:
    """(trajectory, holding mask, why there is no hold sample or '')."""
    traj = log.trajectory()
    pos = log.positions(traj["position_source"].iloc[0])
    t = traj["time"].to_numpy()
    vx, vy = _velocity(pos)
    z = traj["z"].to_numpy()
    none = np.zeros(len(t), dtype=bool)
    if not np.isfinite(z).any():
        return traj, none, f"no height in the {pos['position_source'].iloc[0]} positions"
    armed, arm_times, evidence = armed_at(log, t)
    if not evidence:
        return traj, none, "no arming evidence (HEARTBEAT armed flag, DataFlash ARM/EV, ULog vehicle_status): not armed"
    if not armed.any():
        return traj, none, f"never armed ({evidence})"
    climb, no_ground = ground_climb(t, z, armed, arm_times)
    airborne = climb > settings.min_height_m
    holding = airborne & (np.hypot(vx, vy) < settings.hold_speed_m_s)
    why = ""
    if not airborne.any():
        why = f"never airborne (a climb of more than {settings.min_height_m:g} m above the height at arming)"
        if no_ground:
            why += f"; {no_ground} armed spans without a ground level (armed before the first position sample)"
    elif not holding.any():
        why = f"never slower than {settings.hold_speed_m_s:g} m/s in the air"
    return traj, holding, why


def hold_windows_columns() -> list[str]:
    """Columns of :func:`hold_windows`' frame."""
    return ["source", "start", "duration", "n", "jitter_x", "jitter_y", "yaw_jitter", "drift"]


def hold_windows(log: FlightLog, settings: CalibrationSettings = CalibrationSettings()) -> pd.DataFrame:
    """Hold windows of one log (see module doc); empty frame when there are none.

    The frame's ``attrs["why_none"]`` says why it is empty (e.g. "never airborne ...").
    """
    traj, holding, why = _holding(log, settings)
    t = traj["time"].to_numpy()
    rows = []
    for a, b in runs(holding):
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
                rows.append(
                    dict(
                        source=log.path.name,
                        start=t[start] - t[0],
                        duration=t[stop - 1] - t[start],
                        n=stop - start,
                        jitter_x=jx,
                        jitter_y=jy,
                        yaw_jitter=jyaw,
                        drift=math.hypot(sx, sy),
                    )
                )
            start = stop
    cols = hold_windows_columns()
    out = pd.DataFrame(rows, columns=cols).astype({c: float for c in cols[1:]})
    if not len(out) and not why:
        why = f"holds shorter than hold_window_s={settings.hold_window_s:g} s (or under 5 samples)"
    out.attrs["why_none"] = why if not len(out) else ""
    return out


def commanded_turns(
    log: FlightLog, settings: CalibrationSettings = CalibrationSettings(), t_ref: float | None = None
) -> pd.DataFrame:
    """Responses to jumps of the desired yaw (DataFlash ATT DesYaw); empty without one.

    ``start`` is seconds from ``t_ref`` (default: the first attitude sample).
    """
    cols = ["source", "start", "size_rad", "rate", "tau", "overshoot", "settled_std"]

    def none(why: str) -> pd.DataFrame:
        out = pd.DataFrame(columns=cols)
        out.attrs["why_none"] = why
        return out

    try:
        att = log.attitude()
    except FlightLogError:
        return none("no attitude messages (ATT or ATTITUDE)")
    if "des_yaw" not in att.columns:
        return none("the log records no desired yaw (DataFlash ATT DesYaw)")
    if len(att) < 3:
        return none("fewer than 3 attitude samples")
    att = att[np.isfinite(att["des_yaw"]) & np.isfinite(att["yaw"])]
    t = att["time"].to_numpy()
    des = att["des_yaw"].to_numpy()
    yaw = att["yaw"].to_numpy()
    if len(t) < 3:
        return none("fewer than 3 attitude samples with a desired yaw")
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
        after = frac[i10[0] :]
        overshoot = max(0.0, float(-after.min()))
        settle_from = tt[i10[0]] + settings.settle_s
        settled = err[tt >= settle_from]
        rows.append(
            dict(
                source=log.path.name,
                start=t[k] - t0,
                size_rad=size,
                rate=rate,
                tau=tt[i63[0]],
                overshoot=overshoot,
                settled_std=float(np.sqrt(np.mean(settled**2))) if len(settled) >= 3 else np.nan,
            )
        )
    out = pd.DataFrame(rows, columns=cols).astype({c: float for c in cols[1:]})
    if not len(out):
        return none(
            f"the desired yaw never jumps by more than min_turn_deg={settings.min_turn_deg:g} deg"
            if not len(jumps)
            else f"no response to a desired-yaw jump reached its target within turn_window_s={settings.turn_window_s:g} s"
        )
    out.attrs["why_none"] = ""
    return out


def pilot_turns(
    log: FlightLog, settings: CalibrationSettings = CalibrationSettings(), t_ref: float | None = None
) -> pd.DataFrame:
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
    armed = armed_at(log, t)[0]
    t0 = t[0] if t_ref is None else t_ref
    rows = []
    for a, b in runs((np.abs(rate) > settings.pilot_turn_rate) & armed):
        if b - a < 2:
            continue
        rows.append(
            dict(
                source=log.path.name,
                start=t[a] - t0,
                duration=t[b - 1] - t[a],
                peak_rate=float(np.abs(rate[a:b]).max()),
                change_rad=float(yaw[b - 1] - yaw[max(a - 1, 0)]),
            )
        )
    return pd.DataFrame(rows, columns=cols).astype({c: float for c in cols[1:]})


def _pooled_rms(values: pd.Series, weights: pd.Series) -> float:
    v = values.to_numpy(float)
    w = weights.to_numpy(float)
    ok = np.isfinite(v)
    return float(np.sqrt(np.sum(w[ok] * v[ok] ** 2) / np.sum(w[ok]))) if ok.any() else float("nan")


def _median(s: pd.Series) -> float:
    s = s.dropna()
    return float(s.median()) if len(s) else float("nan")


def calibrate(
    paths: Sequence[str | Path] | None = None, settings: CalibrationSettings = CalibrationSettings()
) -> CalibrationReport:
    """Derive motion-noise parameters from real logs (default: the third-party logs present).

    A log that cannot serve is not an error: its row in ``report.logs`` says why ("no hold
    window (never airborne ...)", "no commanded turn (the log records no desired yaw ...)",
    "not used: no position messages ..."), and :meth:`CalibrationReport.warnings` lists those
    notes. Raises :class:`visrl.flight.flightlog.FlightLogError` for a path that does not exist
    and ``ValueError`` when no log is given or found.
    """
    paths = [Path(p) for p in (real_log_paths() if paths is None else paths)]
    if not paths:
        raise ValueError(
            "paths must name at least one MAVLink tlog or DataFlash log; got none "
            "(and ../shared/data/flightlogs has none)"
        )
    for p in paths:
        if not p.exists():
            raise FlightLogError(f"flight log {p} does not exist")
    holds, turns, pturns, trajs, notes, logs = [], [], [], {}, {}, []
    for p in paths:
        row = dict(
            source=p.name,
            format="",
            vehicle="",
            position_source="",
            hold_windows=0,
            commanded_turns=0,
            pilot_turns=0,
            used=False,
            note="",
        )
        logs.append(row)
        try:
            log = read_log(p, types=_CALIBRATION_TYPES)
            row["format"] = log.stats.format
            vehicle, evidence = log.vehicle()
            row["vehicle"] = f"{vehicle} ({evidence})"
            traj = log.trajectory()
            notes[p.name] = log.stats.summary()
        except FlightLogError as exc:
            row["note"] = f"not used: {exc}"
            continue
        if vehicle not in HOVERING_CLASSES:
            row["position_source"] = str(traj["position_source"].iloc[0])
            row["note"] = (
                f"not used: vehicle class {vehicle!r} ({evidence}); the hover and turn statistics are for multicopters"
            )
            continue
        row["position_source"] = str(traj["position_source"].iloc[0])
        trajs[log.path.name] = traj.assign(time=traj["time"] - traj["time"].iloc[0])
        t_ref = float(traj["time"].iloc[0])  # every start time counts from the first position sample
        h = hold_windows(log, settings)
        c = commanded_turns(log, settings, t_ref)
        pt = pilot_turns(log, settings, t_ref)
        holds.append(h)
        turns.append(c)
        pturns.append(pt)
        row.update(hold_windows=len(h), commanded_turns=len(c), pilot_turns=len(pt), used=bool(len(h) or len(c)))
        why = []
        if not len(h):
            why.append(f"no hold window ({h.attrs.get('why_none') or 'none found'})")
        if not len(c):
            why.append(f"no commanded turn ({c.attrs.get('why_none') or 'none found'})")
        row["note"] = "; ".join(why)
    empty = {
        "holds": hold_windows_columns(),
        "turns": ["source", "start", "size_rad", "rate", "tau", "overshoot", "settled_std"],
        "pturns": ["source", "start", "duration", "peak_rate", "change_rad"],
    }
    holds = holds or [pd.DataFrame(columns=empty["holds"])]
    turns = turns or [pd.DataFrame(columns=empty["turns"])]
    pturns = pturns or [pd.DataFrame(columns=empty["pturns"])]
    holds_df = pd.concat(holds, ignore_index=True)
    turns_df = pd.concat(turns, ignore_index=True)
    pturns_df = pd.concat(pturns, ignore_index=True)
    n = holds_df["n"] if len(holds_df) else pd.Series(dtype=float)
    jitter = (
        float(np.sqrt(0.5 * (_pooled_rms(holds_df["jitter_x"], n) ** 2 + _pooled_rms(holds_df["jitter_y"], n) ** 2)))
        if len(holds_df)
        else float("nan")
    )
    params = MotionCalibration(
        sources=tuple(r["source"] for r in logs if r["used"]),
        hold_jitter_m=jitter,
        hold_drift_m_s=_median(holds_df["drift"]),
        hold_yaw_jitter_rad=_pooled_rms(holds_df["yaw_jitter"], n) if len(holds_df) else float("nan"),
        n_hold_windows=len(holds_df),
        hold_seconds=float(holds_df["duration"].sum()),
        yaw_rate_limit_rad_s=_median(turns_df["rate"]),
        yaw_time_constant_s=_median(turns_df["tau"]),
        yaw_overshoot_frac=_median(turns_df["overshoot"]),
        yaw_settled_error_rad=float(np.sqrt(np.nanmean(turns_df["settled_std"].to_numpy(float) ** 2)))
        if turns_df["settled_std"].notna().any()
        else float("nan"),
        n_commanded_turns=len(turns_df),
        pilot_turn_peak_rate_rad_s=_median(pturns_df["peak_rate"]),
        n_pilot_turns=len(pturns_df),
    )
    return CalibrationReport(
        params=params,
        holds=holds_df,
        turns=turns_df,
        pilot_turns=pturns_df,
        trajectories=trajs,
        read_notes=notes,
        logs=pd.DataFrame(logs, columns=LOG_COLUMNS),
    )


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m visrl.flight.calibration", description=__doc__.splitlines()[0])
    parser.add_argument("logs", nargs="*", help="tlog / DataFlash / ULog files (default: ../shared/data/flightlogs)")
    args = parser.parse_args(argv)
    try:
        report = calibrate(args.logs or None)
    except ValueError as exc:  # FlightLogError included: say what is wrong, no traceback
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for note in report.read_notes.values():
        print(note)
    for verdict in report.verdicts():
        print(verdict)
    print(json.dumps(report.params.to_dict(), indent=2))
    return 0 if report.logs["used"].any() else 2


if __name__ == "__main__":
    raise SystemExit(main())
