"""Was the vehicle armed, and was it in the air? Evidence read from a flight log for
:mod:`visrl.flight.calibration`.

Armed: the autopilot HEARTBEAT's armed flag (MAVLink), DataFlash ``ARM`` records or ``EV``
arm/disarm events, ULog ``vehicle_status.arming_state``; a log with none of them gives no
evidence, and is not treated as armed. Airborne: a climb above the height the vehicle had when
it was armed (the estimator's height above its origin alone can drift by metres on a vehicle
parked on the ground).
"""

from __future__ import annotations

import numpy as np

from visrl.flight.flightlog import FlightLog

_ARMED_PX4 = 2  # vehicle_status.arming_state: ARMING_STATE_ARMED


ARMING_GAP_S = 5.0
"""Longest time [s] from a logged arming to the span's first position sample for that sample to
stand for the ground level (DataFlash logging starts at arming; older ArduCopter's NTUN a few
seconds later, in the first navigation mode)."""


def armed_at(log: FlightLog, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, str]:
    """(armed flag per time, the times the log shows the vehicle being armed, the evidence);
    all False, no time and evidence '' when the log has none."""

    def at(times: np.ndarray, state: np.ndarray, events: bool) -> tuple[np.ndarray, np.ndarray, str]:
        order = np.argsort(times, kind="stable")
        times, state = times[order], state[order]
        idx = np.searchsorted(times, t, side="right") - 1
        # an arming: a disarmed record then an armed one; event records (ARM, EV) arm by themselves
        rising = state & np.concatenate([[events], ~state[:-1]])
        return np.where(idx >= 0, state[np.clip(idx, 0, None)], False), times[rising], ""

    out = None
    if not log.is_dataflash and log.has("HEARTBEAT"):
        hb = log.messages("HEARTBEAT")
        if "src_component" in hb.columns:
            hb = hb[(hb["src_component"] == 1) & (hb["type"] != 6)]  # vehicle autopilot, not a GCS
        if len(hb):
            out = at(hb["time"].to_numpy(float), (hb["base_mode"].to_numpy() & 128) > 0, False), "HEARTBEAT armed flag"
    if out is None and log.has("ARM"):
        arm = log.messages("ARM")  # ArduPilot 4.x: ArmState 1 armed, 0 disarmed
        if "ArmState" in arm.columns and len(arm):
            out = at(arm["time"].to_numpy(float), arm["ArmState"].to_numpy() == 1, True), "DataFlash ARM records"
    if out is None and log.is_dataflash and log.has("EV"):
        ev = log.messages("EV")  # ArduPilot event ids: 10 armed, 11 disarmed
        ev = ev[ev["Id"].isin([10, 11])]
        if len(ev):
            out = at(ev["time"].to_numpy(float), ev["Id"].to_numpy() == 10, True), "DataFlash EV arm events"
    if out is None and log.has("vehicle_status"):
        st = log.messages("vehicle_status")
        if "arming_state" in st.columns and len(st):
            state = st["arming_state"].to_numpy() == _ARMED_PX4
            out = at(st["time"].to_numpy(float), state, False), "ULog vehicle_status arming_state"
    if out is None:
        return np.zeros(len(t), dtype=bool), np.zeros(0), ""
    (mask, arm_times, _), evidence = out
    return mask, arm_times, evidence


def ground_climb(t: np.ndarray, z: np.ndarray, armed: np.ndarray, arm_times: np.ndarray) -> tuple[np.ndarray, int]:
    """(climb [m] above the height at arming per sample, NaN outside armed spans or without a
    ground level; armed spans without one). The ground level of an armed span is the last finite
    height before it (the vehicle was disarmed there), or its first when the log shows the
    arming at most :data:`ARMING_GAP_S` before that sample; otherwise (armed before the log's
    first position, with no arming in sight) there is none."""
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


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) index pairs of the True runs of a boolean array."""
    m = np.concatenate([[False], mask, [False]]).astype(int)
    d = np.diff(m)
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))
