"""Motion-noise scale from real multicopter logs (docs/method.md §10.2: calibrate, don't copy).

Read off any log :mod:`visrl.flight.flightlog` reads (multicopters', or logs that do not say):

- hold windows: samples armed (:func:`armed_at`), airborne (:func:`ground_climb`) and slower than
  ``HOLD_SPEED_M_S``, cut into ``HOLD_WINDOW_S`` windows; a line fitted to north, east and yaw
  gives the *jitter* (residual std, pooled by sample count) and the *drift* (slope);
- commanded turns (a logged desired yaw, DataFlash ``ATT.DesYaw``): each jump of more than
  ``MIN_TURN_DEG`` until the next (at most ``TURN_WINDOW_S``) gives the slew rate (60 % of the turn
  over the time from 80 % to 20 % of the error left), the time constant (to 63 %), the overshoot
  and the settled error (std from ``SETTLE_S`` after the 10 % point);
- pilot turns (tlogs without a desired yaw): runs of ``|yawspeed| > PILOT_TURN_RATE``, each turn's
  peak rate reported beside (a pilot's stick is not the controller's limit).

A log that gives nothing is not an error: its row of ``report.logs`` says why.
``python -m visrl.flight.calibration [LOG ...]`` prints that per log, then the derived numbers.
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

from visrl.flight.flightlog import POSITION_SOURCES, FlightLog, FlightLogError, read_log, real_log_paths, wrap_angle

CALIBRATION_TYPES = set(POSITION_SOURCES) | set(  # what a log is read with (CTUN: the height beside NTUN positions)
    "ATTITUDE HEARTBEAT ATT CTUN MODE EV ARM MSG vehicle_attitude vehicle_status".split()
)
HOVERING_CLASSES = ("multicopter", "unknown")  # vehicle classes whose logs feed the statistics


# how hold windows and turns are detected (the module docstring); no caller needs other values
HOLD_SPEED_M_S = 0.5  # horizontal speed below which the vehicle holds position
HOLD_WINDOW_S = 3.0  # length of the windows a hold is cut into (one linear fit each)
MIN_HEIGHT_M = 1.0  # airborne: climb [m] above the height the vehicle had when armed
MIN_TURN_DEG = 20.0  # smallest jump of the desired yaw that counts as a commanded turn
TURN_WINDOW_S = 15.0  # longest response window after a commanded turn
SETTLE_S = 1.0  # the settled error is measured from this long after the 10 % point
PILOT_TURN_RATE = math.radians(20.0)  # |yawspeed| [rad/s] above which a pilot turns


@dataclass(frozen=True)
class MotionCalibration:  # nan where no log had the data
    sources: tuple[str, ...]  # file names of the logs used
    hold_jitter_m: float  # per-axis std [m] of horizontal position about its linear trend while holding
    hold_drift_m_s: float  # median horizontal drift speed [m/s] (fitted slope) while holding
    hold_yaw_jitter_rad: float  # std [rad] of yaw about its linear trend while holding
    n_hold_windows: int
    hold_seconds: float  # total duration of the hold windows [s]
    yaw_rate_limit_rad_s: float  # median slew rate [rad/s] in commanded turns
    yaw_time_constant_s: float  # median time [s] to 63 % of a commanded turn
    yaw_overshoot_frac: float  # median overshoot of commanded turns, as a fraction of the turn
    yaw_settled_error_rad: float  # std [rad] of the yaw error once a commanded turn has settled
    n_commanded_turns: int
    pilot_turn_peak_rate_rad_s: float  # median per-turn peak |yawspeed| [rad/s] of pilot turns
    n_pilot_turns: int


LOG_COLUMNS = "source format vehicle position_source hold_windows commanded_turns pilot_turns used note".split()
HOLD_COLUMNS = ["source", "start", "duration", "n", "jitter_x", "jitter_y", "yaw_jitter", "drift"]
TURN_COLUMNS = ["source", "start", "size_rad", "rate", "tau", "overshoot", "settled_std"]
PILOT_TURN_COLUMNS = ["source", "start", "duration", "peak_rate", "change_rad"]


@dataclass
class CalibrationReport:  # the derived parameters and the windows and turns they came from
    params: MotionCalibration
    holds: pd.DataFrame
    turns: pd.DataFrame
    pilot_turns: pd.DataFrame
    trajectories: dict[str, pd.DataFrame] = field(default_factory=dict)  # per log, time from its first sample
    read_notes: dict[str, str] = field(default_factory=dict)  # each readable log's read summary
    # one row per log: used (it gave a hold or a turn), note (why it gave no hold window or no
    # commanded turn, or could not be used at all; empty when it gave both)
    logs: pd.DataFrame = field(default_factory=lambda: pd.DataFrame(columns=LOG_COLUMNS))

    def verdicts(self) -> list[str]:
        out = []
        for r in self.logs.itertuples():
            if r.used:
                gave = f"{r.hold_windows} hold windows, {r.commanded_turns} commanded turns"
                out.append(f"{r.source}: used ({r.vehicle}; {gave})" + (f"; {r.note}" if r.note else ""))
            else:
                out.append(f"{r.source}: not used: {r.note.removeprefix('not used: ')}")
        return out


ARMING_GAP_S = 5.0
"""Longest time [s] from a logged arming to the span's first position sample for that sample to
stand for the ground level (DataFlash logging starts at arming; older ArduCopter's NTUN a few
seconds later, in the first navigation mode)."""


def _arming_records(log: FlightLog):  # (times, armed, records are events, evidence) or None
    if not log.is_dataflash and log.has("HEARTBEAT"):
        hb = log.messages("HEARTBEAT")
        if "src_component" in hb.columns:
            hb = hb[(hb["src_component"] == 1) & (hb["type"] != 6)]  # vehicle autopilot, not a GCS
        if len(hb):
            return hb["time"], (hb["base_mode"].to_numpy() & 128) > 0, False, "HEARTBEAT armed flag"
    if log.has("ARM"):
        arm = log.messages("ARM")  # ArduPilot 4.x: ArmState 1 armed, 0 disarmed
        if "ArmState" in arm.columns and len(arm):
            return arm["time"], arm["ArmState"].to_numpy() == 1, True, "DataFlash ARM records"
    if log.is_dataflash and log.has("EV"):
        ev = log.messages("EV")  # ArduPilot event ids: 10 armed, 11 disarmed
        ev = ev[ev["Id"].isin([10, 11])]
        if len(ev):
            return ev["time"], ev["Id"].to_numpy() == 10, True, "DataFlash EV arm events"
    if log.has("vehicle_status"):
        st = log.messages("vehicle_status")
        if "arming_state" in st.columns and len(st):  # 2: ARMING_STATE_ARMED
            return st["time"], st["arming_state"].to_numpy() == 2, False, "ULog vehicle_status arming_state"
    return None


def armed_at(log: FlightLog, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, str]:
    """(armed flag per time, the times the log shows the vehicle being armed, the evidence);
    all False, no time and evidence '' when the log has none (it is not treated as armed)."""
    found = _arming_records(log)
    if found is None:
        return np.zeros(len(t), dtype=bool), np.zeros(0), ""
    times, state, events, evidence = found
    order = np.argsort(times.to_numpy(float), kind="stable")
    times, state = times.to_numpy(float)[order], state[order]
    idx = np.searchsorted(times, t, side="right") - 1
    # an arming: a disarmed record then an armed one; event records (ARM, EV) arm by themselves
    rising = state & np.concatenate([[events], ~state[:-1]])
    return np.where(idx >= 0, state[np.clip(idx, 0, None)], False), times[rising], evidence


def ground_climb(t: np.ndarray, z: np.ndarray, armed: np.ndarray, arm_times: np.ndarray) -> tuple[np.ndarray, int]:
    """(climb [m] above the height at arming per sample, NaN outside armed spans or without a ground
    level; armed spans without one). An estimator's height can drift by metres on a parked vehicle:
    the ground level of an armed span is the last finite height before it, or its first when the
    log shows the arming at most :data:`ARMING_GAP_S` before that sample."""
    climb = np.full(len(t), np.nan)
    no_ground = 0
    for a, b in runs(armed):
        before = np.flatnonzero(np.isfinite(z[:a]))
        inside = np.flatnonzero(np.isfinite(z[a:b]))
        if len(before):
            ground = z[before[-1]]
        elif len(inside) and np.any((arm_times <= t[a + inside[0]]) & (arm_times >= t[a] - ARMING_GAP_S)):
            ground = z[a + inside[0]]
        else:
            no_ground += 1
            continue
        climb[a:b] = ground - z[a:b]  # NED: z grows downwards
    return climb, no_ground


def runs(mask: np.ndarray) -> list[tuple[int, int]]:  # [start, stop) of the True runs
    d = np.diff(np.concatenate([[False], mask, [False]]).astype(int))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def _velocity(pos: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """Logged (``vn``, ``ve``), else finite differences over the unique times (a log can repeat a time)."""
    vn, ve = pos["vn"].to_numpy(float), pos["ve"].to_numpy(float)
    if np.all(np.isfinite(vn)) and np.all(np.isfinite(ve)):
        return vn, ve
    t = pos["time"].to_numpy(float)
    tu, idx = np.unique(t, return_index=True)
    if len(tu) < 2:
        return np.zeros(len(t)), np.zeros(len(t))
    k = np.searchsorted(tu, t)
    return np.gradient(pos["x"].to_numpy(float)[idx], tu)[k], np.gradient(pos["y"].to_numpy(float)[idx], tu)[k]


def _detrended_std(t: np.ndarray, v: np.ndarray) -> tuple[float, float]:  # (residual std, slope) of a line fit
    tc = t - t.mean()
    slope = float(np.dot(tc, v - v.mean()) / np.dot(tc, tc)) if np.dot(tc, tc) > 0 else 0.0
    return float(np.sqrt(np.mean((v - v.mean() - slope * tc) ** 2))), slope


def _holding(log: FlightLog) -> tuple[pd.DataFrame, np.ndarray, str]:  # (trajectory, mask, why none or '')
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
    airborne = climb > MIN_HEIGHT_M
    holding = airborne & (np.hypot(vx, vy) < HOLD_SPEED_M_S)
    why = ""
    if not airborne.any():
        why = f"never airborne (a climb of more than {MIN_HEIGHT_M:g} m above the height at arming)"
        if no_ground:
            why += f"; {no_ground} armed spans without a ground level (armed before the first position sample)"
    elif not holding.any():
        why = f"never slower than {HOLD_SPEED_M_S:g} m/s in the air"
    return traj, holding, why


def hold_windows(log: FlightLog) -> pd.DataFrame:  # attrs["why_none"]: why there are none
    traj, holding, why = _holding(log)
    t = traj["time"].to_numpy()
    rows = []
    for a, b in runs(holding):
        start = a
        while start < b:
            stop = start + int(np.searchsorted(t[start:b], t[start] + HOLD_WINDOW_S))
            if stop >= b and t[b - 1] - t[start] < HOLD_WINDOW_S * 0.9:
                break  # the leftover is clearly shorter than a window (90 %: allow for the sample spacing)
            stop = min(stop, b)
            sl = slice(start, stop)
            if stop - start >= 5:
                jx, sx = _detrended_std(t[sl], traj["x"].to_numpy()[sl])
                jy, sy = _detrended_std(t[sl], traj["y"].to_numpy()[sl])
                yaw = np.unwrap(traj["yaw"].to_numpy()[sl])
                jyaw = _detrended_std(t[sl], yaw)[0] if np.all(np.isfinite(yaw)) else np.nan
                row = (log.path.name, t[start] - t[0], t[stop - 1] - t[start], stop - start, jx, jy, jyaw)
                rows.append((*row, math.hypot(sx, sy)))  # HOLD_COLUMNS
            start = stop
    out = _frame(rows, HOLD_COLUMNS)
    if not len(out) and not why:
        why = f"holds shorter than hold_window_s={HOLD_WINDOW_S:g} s (or under 5 samples)"
    out.attrs["why_none"] = why if not len(out) else ""
    return out


def commanded_turns(log: FlightLog, t_ref: float | None = None) -> pd.DataFrame:
    """Responses to jumps of the desired yaw (``start`` from ``t_ref``, default the first attitude
    sample); ``attrs["why_none"]``: why there are none."""

    def none(why: str) -> pd.DataFrame:
        out = pd.DataFrame(columns=TURN_COLUMNS)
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
    t, des, yaw = (att[c].to_numpy() for c in ("time", "des_yaw", "yaw"))
    if len(t) < 3:
        return none("fewer than 3 attitude samples with a desired yaw")
    t0 = t[0] if t_ref is None else t_ref
    jumps = np.flatnonzero(np.abs(wrap_angle(np.diff(des))) > math.radians(MIN_TURN_DEG)) + 1
    rows = []
    for i, k in enumerate(jumps):
        stop = min(jumps[i + 1] if i + 1 < len(jumps) else len(t), int(np.searchsorted(t, t[k] + TURN_WINDOW_S)))
        if stop - k < 5:
            continue
        err = wrap_angle(des[k:stop] - yaw[k:stop])
        tt = t[k:stop] - t[k]
        size = abs(err[0])
        if size < math.radians(MIN_TURN_DEG):
            continue
        frac = err / err[0]  # 1 at the start, 0 on target, negative past it
        i80, i63, i20, i10 = (np.flatnonzero(frac <= level) for level in (0.8, 1 - 0.632, 0.2, 0.1))
        if not (len(i80) and len(i20) and len(i63) and len(i10)):
            continue  # never got there within the window
        dt = tt[i20[0]] - tt[i80[0]]
        rate = 0.6 * size / dt if dt > 0 else np.nan
        overshoot = max(0.0, float(-frac[i10[0] :].min()))
        settled = err[tt >= tt[i10[0]] + SETTLE_S]
        settled_std = float(np.sqrt(np.mean(settled**2))) if len(settled) >= 3 else np.nan
        rows.append((log.path.name, t[k] - t0, size, rate, tt[i63[0]], overshoot, settled_std))  # TURN_COLUMNS
    out = _frame(rows, TURN_COLUMNS)
    if not len(out):
        return none(
            f"the desired yaw never jumps by more than min_turn_deg={MIN_TURN_DEG:g} deg"
            if not len(jumps)
            else f"no response to a desired-yaw jump reached its target within turn_window_s={TURN_WINDOW_S:g} s"
        )
    out.attrs["why_none"] = ""
    return out


def pilot_turns(log: FlightLog, t_ref: float | None = None) -> pd.DataFrame:
    """Runs of fast yawing in logs with ATTITUDE yawspeed (``start`` as in :func:`commanded_turns`)."""
    if log.is_dataflash or not log.has("ATTITUDE"):
        return pd.DataFrame(columns=PILOT_TURN_COLUMNS)
    att = log.attitude()
    t, rate, yaw = att["time"].to_numpy(), att["yawspeed"].to_numpy(), np.unwrap(att["yaw"].to_numpy())
    armed = armed_at(log, t)[0]
    t0 = t[0] if t_ref is None else t_ref
    rows = []
    for a, b in runs((np.abs(rate) > PILOT_TURN_RATE) & armed):
        if b - a < 2:
            continue
        change = float(yaw[b - 1] - yaw[max(a - 1, 0)])
        rows.append((log.path.name, t[a] - t0, t[b - 1] - t[a], float(np.abs(rate[a:b]).max()), change))
    return _frame(rows, PILOT_TURN_COLUMNS)


def _frame(rows: list[tuple], cols: list[str]) -> pd.DataFrame:
    return pd.DataFrame(rows, columns=cols).astype({c: float for c in cols[1:]})


def _pooled_rms(values: pd.Series, weights: pd.Series) -> float:
    v, w = values.to_numpy(float), weights.to_numpy(float)
    ok = np.isfinite(v)
    return float(np.sqrt(np.sum(w[ok] * v[ok] ** 2) / np.sum(w[ok]))) if ok.any() else float("nan")


def calibrate(paths: Sequence[str | Path | FlightLog] | None = None) -> CalibrationReport:
    """Motion-noise parameters from real logs (default: those present): paths, or logs already read with
    at least :data:`CALIBRATION_TYPES`; a missing path is an error."""
    paths = [p if isinstance(p, FlightLog) else Path(p) for p in (real_log_paths() if paths is None else paths)]
    if not paths:
        raise ValueError(
            "paths must name at least one MAVLink tlog or DataFlash log; got none "
            "(and ../shared/data/flightlogs has none)"
        )
    if missing := [p for p in paths if not isinstance(p, FlightLog) and not p.exists()]:
        raise FlightLogError(f"flight log {missing[0]} does not exist")
    holds, turns, pturns, trajs, notes, logs = [], [], [], {}, {}, []
    for p in paths:
        row = dict.fromkeys(LOG_COLUMNS, "") | dict(
            source=getattr(p, "path", p).name, hold_windows=0, commanded_turns=0, pilot_turns=0, used=False
        )  # a FlightLog's path or the path
        logs.append(row)
        try:
            log = p if isinstance(p, FlightLog) else read_log(p, types=CALIBRATION_TYPES)
            row["format"] = log.stats.format
            vehicle, evidence = log.vehicle()
            row["vehicle"] = f"{vehicle} ({evidence})"
            traj = log.trajectory()
            notes[row["source"]] = log.stats.summary()
        except FlightLogError as exc:
            row["note"] = f"not used: {exc}"
            continue
        row["position_source"] = str(traj["position_source"].iloc[0])
        if vehicle not in HOVERING_CLASSES:
            row["note"] = (
                f"not used: vehicle class {vehicle!r} ({evidence}); the hover and turn statistics are for multicopters"
            )
            continue
        trajs[log.path.name] = traj.assign(time=traj["time"] - traj["time"].iloc[0])
        t_ref = float(traj["time"].iloc[0])  # every start time counts from the first position sample
        h, c, pt = hold_windows(log), commanded_turns(log, t_ref), pilot_turns(log, t_ref)
        holds.append(h)
        turns.append(c)
        pturns.append(pt)
        row.update(hold_windows=len(h), commanded_turns=len(c), pilot_turns=len(pt), used=bool(len(h) or len(c)))
        why = [f"no hold window ({h.attrs.get('why_none') or 'none found'})"] if not len(h) else []
        why += [f"no commanded turn ({c.attrs.get('why_none') or 'none found'})"] if not len(c) else []
        row["note"] = "; ".join(why)
    holds_df, turns_df, pturns_df = (
        pd.concat(f or [pd.DataFrame(columns=c)], ignore_index=True)
        for f, c in ((holds, HOLD_COLUMNS), (turns, TURN_COLUMNS), (pturns, PILOT_TURN_COLUMNS))
    )
    n = holds_df["n"]  # with no rows, _pooled_rms and pandas' median (which skips NaN) give NaN
    jitter = np.sqrt(0.5 * (_pooled_rms(holds_df["jitter_x"], n) ** 2 + _pooled_rms(holds_df["jitter_y"], n) ** 2))
    settled = turns_df["settled_std"].to_numpy(float)
    params = MotionCalibration(
        sources=tuple(r["source"] for r in logs if r["used"]),
        hold_jitter_m=float(jitter),
        hold_drift_m_s=float(holds_df["drift"].median()),
        hold_yaw_jitter_rad=_pooled_rms(holds_df["yaw_jitter"], n),
        n_hold_windows=len(holds_df),
        hold_seconds=float(holds_df["duration"].sum()),
        yaw_rate_limit_rad_s=float(turns_df["rate"].median()),
        yaw_time_constant_s=float(turns_df["tau"].median()),
        yaw_overshoot_frac=float(turns_df["overshoot"].median()),
        yaw_settled_error_rad=float(np.sqrt(np.nanmean(settled**2))) if np.isfinite(settled).any() else float("nan"),
        n_commanded_turns=len(turns_df),
        pilot_turn_peak_rate_rad_s=float(pturns_df["peak_rate"].median()),
        n_pilot_turns=len(pturns_df),
    )
    logs_df = pd.DataFrame(logs, columns=LOG_COLUMNS)
    return CalibrationReport(params, holds_df, turns_df, pturns_df, trajs, notes, logs_df)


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
    print(json.dumps(asdict(report.params), indent=2))
    return 0 if report.logs["used"].any() else 2


if __name__ == "__main__":
    raise SystemExit(main())
