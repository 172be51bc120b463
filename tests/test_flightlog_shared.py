"""Every real log of ``../shared/data/flightlogs`` reads into the project's frame or is refused with a
named reason; positions are plausible, also when records are corrupt.

The expectations are data: ``tests/fixtures/shared_flightlogs.csv``, one row per file (reads or
not, the refusal's reason, reader, vehicle class, position source, duration range, minimum
rows, and what the pooled calibration makes of it; see tests/test_calibration.py).
"""

from __future__ import annotations

import csv
import functools
import re
import struct
import warnings
from pathlib import Path

import numpy as np
import pytest
from fixtures.flightlogs import FORMATS, write_dataflash
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from visrl.flight import flightlog as fl
from visrl.flight import plausibility as pl
from visrl.flight.calibration import CALIBRATION_TYPES

EXPECTED = list(csv.DictReader(open(Path(__file__).parent / "fixtures" / "shared_flightlogs.csv", newline="")))
SHARED = fl.real_log_dir()
needs_shared = pytest.mark.skipif(not SHARED.is_dir(), reason="../shared/data/flightlogs absent")
# what positions, the trajectory, the modes and agent steps need (fewer types read faster; the vehicle
# types are always kept)
TYPES = set(fl.POSITION_SOURCES) | {"CTUN", "ATTITUDE", "ATT", "vehicle_attitude", "MODE"}
TYPES |= {"NAMED_VALUE_INT", "NAMED_VALUE_FLOAT"} | CALIBRATION_TYPES  # test_calibration.py calibrates these reads
#: no wall-clock budget for these undamaged logs: on a loaded machine the default one (60 s + 20 s per MB)
#: cut the 2.7 MB tlog short; they cannot loop (the damage sweep, tests/test_flightlog_damage.py, tests it)
NO_BUDGET_S = 1e6
TLOG = "dronekit_flight_replay_flight.tlog"
DFTEXT = "safe_rtl_viz_iris_2015-10-11_19-59-09.log"


@functools.cache
def _read(name: str) -> fl.FlightLog:
    """Each shared log read once per test process (the tests only read the log they are given). The
    pooled calibration over the folder (tests/test_calibration.py) is in this file's xdist unit and
    calibrates these reads: one read of the folder, not two."""
    return fl.read_log(SHARED / name, types=TYPES, time_budget_s=NO_BUDGET_S)


def _step_bound_ok(pos, vehicle: str) -> bool:
    """Every row reached from the previous one within the vehicle class's speed bound."""
    p = pos[["x", "y", "z"]].to_numpy(float)
    d = np.diff(p, axis=0)
    d[:, 2] = np.where(np.isfinite(d[:, 2]), d[:, 2], 0.0)
    step = np.sqrt((d**2).sum(axis=1))
    dt = np.diff(pos["time"].to_numpy(float))
    return bool(np.all(step <= pl.MAX_SPEED_M_S[vehicle] * np.maximum(dt, 0.0) + pl.JUMP_SLACK_M + 1e-9))


def _range_ok(pos) -> bool:
    p = pos[["x", "y", "z"]].to_numpy(float)
    d = p - p[0]
    d[:, 2] = np.where(np.isfinite(d[:, 2]), d[:, 2], 0.0)
    return bool(np.all(np.sqrt((d**2).sum(axis=1)) <= pl.MAX_RANGE_M))


@needs_shared
def test_every_shared_log_has_an_expectation():
    assert {p.name for p in fl.real_log_paths()} <= {r["file"] for r in EXPECTED}
    assert len(fl.real_log_paths()) >= 10  # the folder's README lists them


@needs_shared
@pytest.mark.parametrize("row", EXPECTED, ids=[r["file"] for r in EXPECTED])
def test_shared_log_reads_or_is_refused_with_a_reason(row):
    path = SHARED / row["file"]
    if not path.is_file():
        pytest.skip(f"{row['file']} absent")
    log = _read(row["file"])
    assert log.stats.format == row["format"]
    assert row["vehicle"] in pl.VEHICLE_CLASSES and log.vehicle()[0] == row["vehicle"], log.vehicle()
    if row["reads"] == "no":
        with pytest.raises(fl.FlightLogError, match=re.escape(row["reason"])):
            log.positions()
        return
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", pl.ImplausiblePositionWarning)  # counted in stats, checked below
        traj = log.trajectory()
    assert traj.position_source.iloc[0] == row["position_source"]
    t = traj["time"].to_numpy()
    assert np.all(np.isfinite(t)) and np.all(np.diff(t) >= 0)
    assert float(row["min_duration_s"]) <= t[-1] - t[0] <= float(row["max_duration_s"])
    assert len(traj) >= int(row["min_rows"])
    assert np.isfinite(traj["yaw"]).mean() > 0.9  # the attitude is matched to the positions
    assert _range_ok(traj) and _step_bound_ok(traj, row["vehicle"])
    assert traj.attrs.get("implausible", 0) == 0 or sum(log.stats.implausible.values()) > 0


@needs_shared
def test_real_tlog_with_corrupt_packets():
    log = _read(TLOG)
    assert log.stats.format == "tlog" and log.stats.truncated is None
    assert log.stats.bad_data == 1314  # README: 1,314 BAD_DATA packets from radio noise
    assert log.stats.n_messages + log.stats.bad_data == 76_791
    traj = log.trajectory()
    assert len(traj) == 1161  # LOCAL_POSITION_NED count
    assert traj[["x", "y", "z", "roll", "pitch", "yaw"]].notna().all().all()
    assert (traj.yaw.abs() <= np.pi).all()
    assert -20 < traj.z.min() < -5  # flown up to about 13 m
    with pytest.raises(fl.FlightLogError, match="no agent records"):
        log.steps()


@needs_shared
def test_real_text_dataflash():
    log = _read(DFTEXT)
    assert log.stats.format == "dataflash-text"
    traj = log.trajectory()
    assert len(traj) == 652  # EKF1 rows
    span = traj.time.iloc[-1] - traj.time.iloc[0]
    assert 60 < span < 75  # README: ATT over 67.7 s (TimeUS clock, not the stretched timestamps)
    assert traj.z.min() > -7  # at most 5.6 m up
    assert (traj.yaw.abs() <= np.pi).all()
    modes = log.messages("MODE")
    assert {"AltHold", "Loiter"} <= set(modes.Mode)


@needs_shared
def test_truncated_real_tlog(tmp_path):
    cut = tmp_path / "cut.tlog"
    cut.write_bytes((SHARED / TLOG).read_bytes()[:400_001])  # ends inside a record
    log = fl.read_log(cut, time_budget_s=NO_BUDGET_S)
    assert 0 < len(log.trajectory()) < 1161


def test_ulog_magic_names_the_format(tmp_path):
    path = tmp_path / "flight.bin"  # any name: the format is judged from the content
    path.write_bytes(b"ULog\x01\x12\x35\x01" + bytes(64))
    with pytest.raises(fl.FlightLogError, match="PX4 ULog"):  # pyulog itself on a header-only stub
        fl.read_log(path)


def test_not_a_flight_log_is_named(tmp_path):
    path = tmp_path / "notes.ulg"
    path.write_bytes(b"these are not the droids you are looking for\n" * 40)
    with pytest.raises(fl.FlightLogError, match="not a flight log"):
        fl.read_log(path)


# --- plausibility: corrupt records never give an out-of-bound position ------------------------

_GPS_TID = next(tid for tid, name, _, _ in FORMATS if name == "GPS")
_GPS_FMT = next(f for _, name, f, _ in FORMATS if name == "GPS")
_LAT_OFFSET = 3 + struct.calcsize("<BIHBh")  # header, Status, TimeMS, Week, NSats, HDop
_CLEAN: dict[str, bytes] = {}


def _clean_binary(tmp_path_factory) -> bytes:
    if "log" not in _CLEAN:
        path = write_dataflash(tmp_path_factory.mktemp("clean") / "clean.bin", "binary")
        _CLEAN["log"] = path.read_bytes()
    return _CLEAN["log"]


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True)
@given(
    picks=st.lists(st.integers(0, 10_000), min_size=1, max_size=6),
    values=st.lists(st.binary(min_size=8, max_size=8), min_size=6, max_size=6),
    insert=st.booleans(),
)
def test_corrupt_gps_records_never_give_an_out_of_bound_position(tmp_path_factory, picks, values, insert):
    """Overwrite the latitude/longitude of some GPS records with arbitrary bytes, or insert a
    13-byte block (a MAVLink 2 signature's length) inside them, as a corrupted log does."""
    data = bytearray(_clean_binary(tmp_path_factory))
    header = b"\xa3\x95" + bytes([_GPS_TID])
    starts = [m.start() for m in re.finditer(re.escape(header), bytes(data))]
    assert _GPS_FMT.startswith("BIHBc") and len(starts) > 100
    chosen = sorted({starts[k % len(starts)] for k in picks}, reverse=True)
    for i, at in enumerate(chosen):
        if insert and i % 2:
            data[at + _LAT_OFFSET : at + _LAT_OFFSET] = values[i][:8] + values[-1][:5]
        else:
            data[at + _LAT_OFFSET : at + _LAT_OFFSET + 8] = values[i]
    path = tmp_path_factory.mktemp("corrupt") / "corrupt.bin"
    path.write_bytes(bytes(data))
    try:
        log = fl.read_log(path, time_budget_s=30.0)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", pl.ImplausiblePositionWarning)
            pos = log.positions("GPS")
    except fl.FlightLogError:
        return  # refused with a reason: allowed
    assert _range_ok(pos) and _step_bound_ok(pos, log.vehicle()[0])
    assert np.all(np.abs(pos[["x", "y"]].to_numpy()) < 1e3)  # the fixture flies within metres of home


def test_implausible_positions_are_dropped_counted_and_warned(tmp_path):
    path = write_dataflash(tmp_path / "a.bin", "binary")
    data = bytearray(path.read_bytes())
    header = b"\xa3\x95" + bytes([_GPS_TID])
    starts = [m.start() for m in re.finditer(re.escape(header), bytes(data))]
    far = struct.pack("<ii", int(10.0 * 1e7), int(100.0 * 1e7))  # thousands of km away
    jump = struct.pack("<ii", *struct.unpack_from("<ii", data, starts[40] + _LAT_OFFSET))
    jump = struct.pack("<ii", struct.unpack("<ii", jump)[0] + 20_000, struct.unpack("<ii", jump)[1])  # +222 m in 0.2 s
    data[starts[30] + _LAT_OFFSET : starts[30] + _LAT_OFFSET + 8] = far
    data[starts[41] + _LAT_OFFSET : starts[41] + _LAT_OFFSET + 8] = jump
    path.write_bytes(bytes(data))
    log = fl.read_log(path)
    clean = fl.read_log(write_dataflash(tmp_path / "b.bin", "binary")).positions("GPS")
    with pytest.warns(pl.ImplausiblePositionWarning, match=r"2 implausible GPS positions dropped \(1 farther"):
        pos = log.positions("GPS")
    assert len(pos) == len(clean) - 2 and log.stats.implausible == {"GPS": 2} and pos.attrs["implausible"] == 2
    assert "2 implausible positions dropped" in log.stats.summary()


@needs_shared
def test_ulog_local_position_attitude_and_arming(tmp_path):
    """The PX4 sample rewritten by pyulog with a valid local position: positions come from
    vehicle_local_position, yaw from vehicle_attitude, arming from vehicle_status."""
    from pyulog import ULog

    from visrl.flight import calibration as cal

    ulog = ULog(str(SHARED / "pyulog_sample_log_small.ulg"))
    lp = next(d for d in ulog.data_list if d.name == "vehicle_local_position" and d.multi_id == 0)
    n = len(lp.data["timestamp"])
    lp.data["xy_valid"] = np.ones(n, dtype=lp.data["xy_valid"].dtype)
    lp.data["x"] = np.linspace(0.0, 3.0, n).astype(lp.data["x"].dtype)  # 3 m north over the 6.5 s
    path = tmp_path / "valid_xy.ulg"
    ulog.write_ulog(str(path))
    log = fl.read_log(path)
    traj = log.trajectory()
    assert log.stats.format == "ulog" and set(traj.position_source) == {"vehicle_local_position"}
    np.testing.assert_allclose(traj.x.iloc[-1], 3.0, atol=1e-4)
    # yaw from the attitude quaternion agrees with the estimator's own heading in the local position
    heading = log.messages("vehicle_local_position")["heading"].to_numpy(float)
    assert np.median(np.abs(fl.wrap_angle(traj.yaw.to_numpy() - heading))) < 0.05
    armed, arm_times, evidence = cal.armed_at(log, traj.time.to_numpy())
    assert evidence == "ULog vehicle_status arming_state" and armed[0] and not armed[-1]  # disarmed by landing
    row = cal.calibrate([path]).logs.iloc[0]
    assert row.format == "ulog" and not row.used and "vehicle class 'vtol'" in row.note
