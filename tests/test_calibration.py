"""Motion-noise calibration from flight logs (visrl.flight.calibration)."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from fixtures.flightlogs import DEFAULT_TYPES, write_dataflash
from test_flightlog import _df_binary  # noqa: E402  (tests/ is on sys.path under pytest)
from test_flightlog_shared import _read as read_shared

from visrl.flight import calibration as cal
from visrl.flight import flightlog as fl

REAL = fl.real_log_paths()
SHARED_EXPECTED = list(csv.DictReader(open(Path(__file__).parent / "fixtures" / "shared_flightlogs.csv", newline="")))


GROUND_S = 5.0  # on the ground first: disarmed until 4 s, then armed, then the hover from 5 s


def _hold_tlog(path, sigma, drift, rng, rate_hz=5.0, hold_s=60.0):
    """On the ground (armed at 4 s), a hover at 3 m from 5 s: white position noise of std ``sigma``
    on a slow drift, then a fast leg."""
    w = fl.FlightLogWriter(path, armed_from_s=GROUND_S - 1.0)
    tg = np.arange(0.0, GROUND_S, 1.0 / rate_hz)
    w.telemetry(tg, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    t = np.arange(0.0, hold_s, 1.0 / rate_hz)
    x = drift * t + rng.normal(0, sigma, t.size)
    y = rng.normal(0, sigma, t.size)
    w.telemetry(GROUND_S + t, x, y, -3.0, 0.0, 0.0, rng.normal(0, 0.01, t.size), vx=drift, vy=0.0)
    t2 = hold_s + np.arange(0.0, 10.0, 1.0 / rate_hz)
    w.telemetry(GROUND_S + t2, drift * hold_s + 2.0 * (t2 - hold_s), 0.0, -3.0, 0.0, 0.0, 0.0, vx=2.0)  # moving
    return w.close()


def test_hold_jitter_and_drift_recovered(tmp_path):
    rng = np.random.default_rng(5)
    path = _hold_tlog(tmp_path / "hold.tlog", sigma=0.08, drift=0.05, rng=rng)
    rep = cal.calibrate([path])
    p = rep.params
    assert p.n_hold_windows == 20  # 60 s of hold in 3 s windows; the fast leg is excluded
    # residual std about a fitted line is slightly below sigma (2 fitted parameters of 15 samples)
    assert 0.08 * 0.8 < p.hold_jitter_m < 0.08 * 1.1
    assert abs(p.hold_drift_m_s - 0.05) < 0.04
    assert 0.007 < p.hold_yaw_jitter_rad < 0.012
    assert GROUND_S <= rep.holds.start.min() and rep.holds.start.max() < GROUND_S + 60.0
    assert math.isnan(p.yaw_rate_limit_rad_s) and p.n_commanded_turns == 0  # a tlog has no desired yaw


def test_airborne_needs_a_climb_from_the_height_at_arming(tmp_path):
    """An estimator height that has drifted above the origin on the ground (a parked vehicle,
    2 m "up" and creeping on) is not flight, and neither is a hover in a log that never shows
    the arming."""
    rng = np.random.default_rng(9)
    t = np.arange(0.0, 60.0, 0.2)
    drifting = -2.0 - 0.01 * t  # 2 m "above" the origin when armed, 0.6 m more by the end; never moves
    w = fl.FlightLogWriter(tmp_path / "parked.tlog", armed_from_s=1.0)
    w.telemetry(t, rng.normal(0, 0.05, t.size), 0.0, drifting, 0.0, 0.0, 0.0)
    parked = cal.calibrate([w.close()])
    assert parked.params.n_hold_windows == 0
    assert "never airborne (a climb of more than 1 m above the height at arming)" in parked.logs.note[0]
    w = fl.FlightLogWriter(tmp_path / "armed_throughout.tlog")  # armed from the first record
    w.telemetry(t, rng.normal(0, 0.05, t.size), 0.0, -3.0, 0.0, 0.0, 0.0)
    armed = cal.calibrate([w.close()])
    assert armed.params.n_hold_windows == 0 and "without a ground level" in armed.logs.note[0]


def test_no_hold_when_on_the_ground(tmp_path):
    rng = np.random.default_rng(6)
    t = np.arange(0.0, 30.0, 0.2)
    w = fl.FlightLogWriter(tmp_path / "ground.tlog")
    w.telemetry(t, rng.normal(0, 0.05, t.size), 0.0, 0.0, 0.0, 0.0, 0.0)
    rep = cal.calibrate([w.close()])
    assert rep.params.n_hold_windows == 0 and math.isnan(rep.params.hold_jitter_m)


def _rate_limited_turns(rate, turns_deg, dt=0.1, hold_s=8.0, noise=0.0, rng=None):
    """Desired yaw steps and a rate-limited yaw response; rows for ATT (degrees)."""
    des, yaw, rows, t = 0.0, 0.0, [], 0.0
    for turn in turns_deg:
        des = (des + turn) % 360.0
        for _ in range(int(hold_s / dt)):
            err = (des - yaw + 180.0) % 360.0 - 180.0
            yaw = (yaw + np.clip(err, -rate * dt, rate * dt)) % 360.0
            meas = (yaw + (rng.normal(0, noise) if noise else 0.0)) % 360.0
            rows.append((int(5e6 + t * 1e6), 0.0, 0.0, 0.0, 0.0, des, meas, 0.0, 0.0))
            t += dt
    return rows


def test_commanded_turn_rate_recovered(tmp_path):
    rate = 40.0  # deg/s
    rng = np.random.default_rng(7)
    att = _rate_limited_turns(rate, [0.0, 90.0, -60.0, 120.0, 45.0], noise=0.5, rng=rng)
    # a real EKF's position wanders: PN = PE = 0 throughout would be an EKF without position aiding
    ekf = [(r[0], 0.0, 0.0, r[6], 0.0, 0.0, 0.0, *rng.normal(0, 0.05, 2), -3.0, 0.0, 0.0, 0.0) for r in att]
    path = _df_binary(
        tmp_path / "turns.bin",
        [
            (167, "ATT", "QccccCCCC", "TimeUS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw,ErrRP,ErrYaw", att),
            (142, "EKF1", "QccCffffffccc", "TimeUS,Roll,Pitch,Yaw,VN,VE,VD,PN,PE,PD,GX,GY,GZ", ekf),
        ],
    )
    rep = cal.calibrate([path])
    p = rep.params
    assert p.n_commanded_turns == 4
    assert abs(math.degrees(p.yaw_rate_limit_rad_s) - rate) < 3.0
    # a pure slew reaches 63 % of a turn of size A after 0.632 A / rate
    expected_tau = np.median([0.632 * a / rate for a in (90, 60, 120, 45)])
    assert abs(p.yaw_time_constant_s - expected_tau) < 0.25
    assert p.yaw_overshoot_frac < 0.05  # a rate limiter does not overshoot
    assert 0.3 < math.degrees(p.yaw_settled_error_rad) < 0.8  # the 0.5 deg measurement noise


def test_bad_paths(tmp_path):
    with pytest.raises(fl.FlightLogError, match="does not exist"):
        cal.calibrate([tmp_path / "missing.tlog"])
    with pytest.raises(ValueError, match="paths must name at least one"):
        cal.calibrate([])
    assert cal.main([str(tmp_path / "missing.tlog")]) == 2


def test_older_text_log_with_banner_calibrates(tmp_path):
    rep = cal.calibrate([write_dataflash(tmp_path / "old.log"), write_dataflash(tmp_path / "old.bin", "binary")])
    p = rep.params
    assert rep.logs.position_source.tolist() == ["GPS", "GPS"] and rep.logs.used.all()
    assert rep.logs.note.tolist() == ["", ""]
    assert p.n_hold_windows >= 20 and p.n_commanded_turns == 6  # 3 turns per log
    assert 0.01 < p.hold_jitter_m < 0.15  # the fixture's 8 cm wander plus a 10 cm GPS wander, detrended
    assert abs(math.degrees(p.yaw_rate_limit_rad_s) - 45.0) < 5.0  # the fixture's slew rate
    ntun = cal.calibrate([write_dataflash(tmp_path / "ntun.log", types=DEFAULT_TYPES - {"GPS"})])
    assert ntun.logs.position_source.tolist() == ["NTUN"] and ntun.params.n_hold_windows > 0


def test_logs_that_cannot_serve_say_why(tmp_path, capsys):
    rng = np.random.default_rng(8)
    t = np.arange(0.0, 30.0, 0.2)
    w = fl.FlightLogWriter(tmp_path / "ground.tlog")
    w.telemetry(t, rng.normal(0, 0.05, t.size), 0.0, 0.0, 0.0, 0.0, 0.0)
    ground = w.close()
    w = fl.FlightLogWriter(tmp_path / "agent_only.tlog")
    w.step(1.0, 1, 0, 5, -20.0)
    agent_only = w.close()
    junk = tmp_path / "junk.log"
    junk.write_bytes(rng.bytes(3000))
    no_turns = write_dataflash(tmp_path / "no_des_yaw.log", types=DEFAULT_TYPES - {"ATT"})
    rep = cal.calibrate([ground, agent_only, junk, no_turns])
    notes = dict(zip(rep.logs.source, rep.logs.note))
    assert "no hold window (never airborne" in notes["ground.tlog"]
    assert "no commanded turn (the log records no desired yaw" in notes["ground.tlog"]
    assert notes["agent_only.tlog"].startswith("not used: ") and "no position data" in notes["agent_only.tlog"]
    assert notes["junk.log"].startswith("not used: ") and "no valid MAVLink or DataFlash messages" in notes["junk.log"]
    assert notes["no_des_yaw.log"] == "no commanded turn (no attitude messages (ATT or ATTITUDE))"
    assert rep.logs.used.tolist() == [False, False, False, True]
    assert rep.params.sources == ("no_des_yaw.log",) and rep.params.n_hold_windows > 0
    assert (rep.logs.note != "").sum() == 4
    assert cal.main([str(ground), str(junk)]) == 2  # nothing usable: the verdicts are printed, exit status 2
    out = capsys.readouterr().out
    assert "ground.tlog: not used: no hold window" in out and "junk.log: not used: flight log" in out


@pytest.mark.skipif(len(REAL) < 2, reason="../shared/data/flightlogs absent")
@pytest.mark.xdist_group("tests/test_flightlog_shared.py")  # its reads of the folder, in its worker
def test_pooled_calibration_over_the_shared_folder(capsys, monkeypatch):
    """The documented command over every shared log: per log used or not and why (expectations:
    tests/fixtures/shared_flightlogs.csv), and plausible multicopter numbers from the ones used."""
    rep = cal.calibrate([read_shared(p.name) for p in REAL])  # the default's logs (real_log_paths), read once
    expected = {r["file"]: r for r in SHARED_EXPECTED}
    assert set(rep.logs.source) == {p.name for p in REAL}
    for r in rep.logs.itertuples():
        want = expected[r.source]
        assert r.used == (want["calibration"] == "used"), (r.source, r.note)
        assert want["calibration_reason"] in r.note, (r.source, r.note)
        assert r.format == want["format"] and r.vehicle.startswith(want["vehicle"])
    p = rep.params
    assert p.sources == tuple(r.source for r in rep.logs.itertuples() if r.used)
    assert set(rep.holds.source) <= set(p.sources) and set(rep.turns.source) <= set(p.sources)
    assert p.n_hold_windows >= 5 and p.n_commanded_turns >= 2 and p.n_pilot_turns >= 10
    assert 0.01 < p.hold_jitter_m < 1.0  # GPS-held multicopters: centimetres to decimetres
    assert math.radians(10) < p.yaw_rate_limit_rad_s < math.radians(200)
    assert 0.0 <= p.yaw_overshoot_frac < 1.0
    assert 0.0 < p.yaw_settled_error_rad < math.radians(20)
    monkeypatch.setattr(cal, "calibrate", lambda paths=None: rep)  # the printout of this report
    assert cal.main([]) == 0
    out = capsys.readouterr().out
    for line in rep.verdicts():
        assert line in out
    assert sum(": used (" in line for line in out.splitlines()) == len(p.sources)
    printed = json.loads(out[out.index("{") :])
    assert printed == json.loads(json.dumps(dataclasses.asdict(p)))
