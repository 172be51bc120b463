"""The emulated flights' MAVLink logs: telemetry sampled from the flown segments plus the agent's records
(written with :class:`visrl.flight.flightlog.FlightLogWriter`)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from visrl.flight.flightlog import FlightLogWriter


def nominal_to_ned(x, y):
    """Room (x East, y North) -> local NED (north, east)."""
    return y, x


def write_flight_logs(
    paths, seg_rows, events, returns: np.ndarray, clock: np.ndarray, telemetry_hz: float
) -> list[Path]:
    """One tlog per run: telemetry sampled from the flown segments, plus the agent's records.

    ``seg_rows``: (runs, segments (k, 7), yaw changes (k,)) per start and step, as
    :class:`visrl.flight.drones.EmulatedDrones` keeps them; ``events``: (run, time, kind,
    payload) with kind "start" (episode number), "step" (step, action, state, reward) or
    "end" (episode number, steps, success); ``returns`` (runs, episodes); ``clock``: each
    run's flight time at the end.
    """
    runs_all = np.concatenate([r for r, _, _ in seg_rows])
    segs = np.concatenate([sg for _, sg, _ in seg_rows])
    dpsis = np.concatenate([d for _, _, d in seg_rows])
    out = []
    for i, path in enumerate(paths):
        sel = runs_all == i
        sg, dp = segs[sel], dpsis[sel]
        order = np.argsort(sg[:, 0], kind="stable")
        sg, dp = sg[order], dp[order]
        t_end = float(clock[i])
        t = np.arange(0.0, t_end + 1e-9, 1.0 / telemetry_hz)
        k = np.clip(np.searchsorted(sg[:, 0], t, side="right") - 1, 0, len(sg) - 1)
        t0, m = sg[k, 0], sg[k, 1]
        with np.errstate(divide="ignore", invalid="ignore"):
            f = np.where(m > 0, np.clip((t - t0) / m, 0.0, 1.0), 1.0)
            moving = (m > 0) & (t >= t0) & (t < t0 + m)
            vx = np.where(moving, sg[k, 5] / m, 0.0)
            vy = np.where(moving, sg[k, 6] / m, 0.0)
            rate = np.where(moving, dp[k] / m, 0.0)
        x = sg[k, 2] + f * sg[k, 5]
        y = sg[k, 3] + f * sg[k, 6]
        psi = (sg[k, 4] + f * dp[k] + math.pi) % (2 * math.pi) - math.pi
        north, east = nominal_to_ned(x, y)
        vn, ve = nominal_to_ned(vx, vy)
        w = FlightLogWriter(path)
        w.telemetry(t, north, east, -1.0, 0.0, 0.0, psi, vn, ve, 0.0, 0.0, 0.0, rate)  # 1 m above the floor
        for run, te, kind, payload in events:
            if run != i:
                continue
            te = max(te, 0.0)
            if kind == "start":
                w.episode_start(te, payload)
            elif kind == "step":
                w.step(te, *payload)
            else:
                e, n_steps, success = payload
                w.episode_end(te, e, n_steps, float(returns[i, e - 1]), success)
        out.append(w.close())
    return out
