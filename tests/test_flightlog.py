"""MAVLink 2 tlog writer and the tlog / DataFlash reader (visrl.flight.flightlog)."""

from __future__ import annotations

import struct

import numpy as np
import pandas as pd
import pytest
from fixtures.flightlogs import simulate, write_dataflash
from pymavlink.dialects.v20 import common as mavlink2

from visrl.flight import flightlog as fl


def _flight(rng: np.random.Generator, n_episodes: int = 3):
    """Random telemetry at 2 Hz and agent records; returns (telemetry frame, steps frame, episodes)."""
    t = np.arange(0.0, 40.0, 0.5)
    tele = pd.DataFrame(
        {
            "t": t,
            "x": rng.normal(0, 2, t.size),
            "y": rng.normal(0, 2, t.size),
            "z": -1.0 + rng.normal(0, 0.05, t.size),
            "roll": rng.normal(0, 0.02, t.size),
            "pitch": rng.normal(0, 0.02, t.size),
            "yaw": fl.wrap_angle(rng.uniform(-4, 4, t.size)),
        }
    )
    steps, episodes = [], []
    clock = 0.0
    for ep in range(1, n_episodes + 1):
        n = int(rng.integers(1, 8))
        rewards = rng.normal(-15, 20, n).round(3)
        for k in range(n):
            clock += float(rng.uniform(1.0, 3.0))
            steps.append(
                dict(
                    episode=ep,
                    step=k + 1,
                    action=int(rng.integers(0, 4)),
                    state=int(rng.integers(0, 1080)),
                    reward=float(rewards[k]),
                    time=clock,
                )
            )
        episodes.append(
            dict(episode=ep, steps=n, ret=float(np.float32(rewards).astype(float).sum()), success=bool(ep % 2))
        )
    return tele, pd.DataFrame(steps), episodes


def _write(path, tele, steps, episodes):
    w = fl.FlightLogWriter(path)
    w.telemetry(tele.t, tele.x, tele.y, tele.z, tele.roll, tele.pitch, tele.yaw)
    for ep in episodes:
        rows = steps[steps.episode == ep["episode"]]
        w.episode_start(rows.time.iloc[0] - 0.5, ep["episode"])
        for r in rows.itertuples():
            w.step(r.time, r.step, r.action, r.state, r.reward)
        w.episode_end(rows.time.iloc[-1] + 0.1, ep["episode"], ep["steps"], ep["ret"], ep["success"])
    return w.close()


def test_round_trip_written_equals_read(tmp_path):
    tele, steps, episodes = _flight(np.random.default_rng(1))
    path = _write(tmp_path / "f.tlog", tele, steps, episodes)
    log = fl.read_log(path)
    assert log.stats.bad_data == 0 and log.stats.truncated is None
    traj = log.trajectory()
    start = 1_767_225_600.0
    np.testing.assert_allclose(traj.time - start, tele.t, atol=1e-6)
    for col in ("x", "y", "z", "roll", "pitch", "yaw"):
        np.testing.assert_allclose(traj[col], tele[col].astype(np.float32), rtol=1e-6, atol=1e-7)
    got = log.steps()
    for col in ("episode", "step", "action", "state"):
        np.testing.assert_array_equal(got[col], steps[col])
    np.testing.assert_allclose(got.reward, steps.reward.astype(np.float32), rtol=1e-6)
    np.testing.assert_allclose(got.time - start, steps.time, atol=1e-6)
    ep = log.episodes()
    assert ep.episode.tolist() == [e["episode"] for e in episodes]
    assert ep.steps.tolist() == [e["steps"] for e in episodes]
    assert ep.success.tolist() == [e["success"] for e in episodes]
    np.testing.assert_allclose(ep["return"], [e["ret"] for e in episodes], rtol=1e-5)
    # components as docs/method.md §11 says: telemetry from the autopilot, agent records from 191
    for mtype, comp in (
        ("ATTITUDE", 1),
        ("LOCAL_POSITION_NED", 1),
        ("HEARTBEAT", 1),
        ("NAMED_VALUE_INT", 191),
        ("NAMED_VALUE_FLOAT", 191),
        ("STATUSTEXT", 191),
    ):
        assert set(log.messages(mtype).src_component) == {comp}, mtype
    hb = log.messages("HEARTBEAT")
    np.testing.assert_allclose(np.diff(hb.time), 1.0, atol=1e-6)  # steady 1 Hz
    assert set(log.messages("NAMED_VALUE_INT").name) == {"episode", "step", "action", "state"}
    assert set(log.messages("NAMED_VALUE_FLOAT").name) == {"reward"}


def test_file_layout_is_timestamp_plus_mavlink2_packet(tmp_path):
    tele, steps, episodes = _flight(np.random.default_rng(2), n_episodes=1)
    data = _write(tmp_path / "f.tlog", tele, steps, episodes).read_bytes()
    off, stamps, seqs = 0, [], {}
    while off < len(data):
        (t_us,) = struct.unpack(">Q", data[off : off + 8])
        stamps.append(t_us)
        assert data[off + 8] == 0xFD  # MAVLink 2 magic
        plen = data[off + 9]
        seq, comp = data[off + 12], data[off + 14]
        if comp in seqs:
            assert seq == (seqs[comp] + 1) % 256  # each component numbers its packets in order
        seqs[comp] = seq
        off += 8 + 10 + plen + 2  # timestamp, v2 header, payload, CRC (unsigned)
    assert off == len(data)
    assert stamps == sorted(stamps)
    assert set(seqs) == {1, 191}


def test_writer_is_deterministic_and_atomic(tmp_path):
    tele, steps, episodes = _flight(np.random.default_rng(3))
    a = _write(tmp_path / "a.tlog", tele, steps, episodes).read_bytes()
    b = _write(tmp_path / "b.tlog", tele, steps, episodes).read_bytes()
    assert a == b
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.tlog", "b.tlog"]  # no temp files left


def test_writer_rejects_bad_input(tmp_path):
    w = fl.FlightLogWriter(tmp_path / "x.tlog")
    with pytest.raises(ValueError, match="name must be 1 to 10"):
        w.named_int(0.0, "episode_no_x", 1)
    with pytest.raises(ValueError, match="text must be at most 50"):
        w.status(0.0, "x" * 51)
    with pytest.raises(ValueError, match="t must be"):
        w.step(-1.0, 1, 0, 0, 0.0)
    with pytest.raises(ValueError, match="finite"):
        w.telemetry(0.0, np.nan, 0, 0, 0, 0, 0)


@pytest.mark.parametrize(
    "name, content, expect",
    [
        ("random.tlog", np.random.default_rng(0).bytes(5000), "no valid MAVLink or DataFlash messages"),
        ("random.bin", b"\xa3\x95" + np.random.default_rng(1).bytes(5000), "no valid MAVLink or DataFlash messages"),
        ("notes.txt", b"this is not a log\n" * 50, "no valid MAVLink or DataFlash messages"),
        ("tiny.tlog", b"\x00\x05\x1f", "no valid MAVLink or DataFlash messages"),
        ("empty.tlog", b"", "is empty"),
    ],
)
def test_garbage_gives_a_clear_error(tmp_path, name, content, expect, capfd):
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(fl.FlightLogError, match=expect) as info:
        fl.read_log(path).trajectory()
    assert str(path) in str(info.value)
    assert isinstance(info.value, ValueError)
    out, err = capfd.readouterr()
    assert out == "" and err == ""  # pymavlink's complaints are captured, not printed


def test_missing_file_and_folder(tmp_path):
    with pytest.raises(fl.FlightLogError, match="does not exist"):
        fl.read_log(tmp_path / "nope.tlog")
    with pytest.raises(fl.FlightLogError, match="is not a file"):
        fl.read_log(tmp_path)


def test_log_without_position_or_agent_records(tmp_path):
    w = fl.FlightLogWriter(tmp_path / "agent_only.tlog")
    w.episode_start(0.0, 1)
    w.step(1.0, 1, 0, 5, -20.0)
    log = fl.read_log(w.close())
    with pytest.raises(fl.FlightLogError, match="no position data"):
        log.trajectory()
    assert len(log.steps()) == 1
    w = fl.FlightLogWriter(tmp_path / "telemetry_only.tlog")
    w.telemetry([0.0, 1.0], 0, 0, -1, 0, 0, 0)
    log = fl.read_log(w.close())
    assert len(log.trajectory()) == 2
    with pytest.raises(fl.FlightLogError, match="no agent records") as info:
        log.steps()
    assert "telemetry_only.tlog" in str(info.value)
    with pytest.raises(fl.FlightLogError, match="no agent records"):
        log.episodes()


def test_truncated_and_bit_flipped_own_log(tmp_path):
    tele, steps, episodes = _flight(np.random.default_rng(4))
    data = _write(tmp_path / "f.tlog", tele, steps, episodes).read_bytes()
    cut = tmp_path / "cut.tlog"
    cut.write_bytes(data[: len(data) // 2 + 3])  # ends inside a record
    traj = fl.read_log(cut).trajectory()
    assert 0 < len(traj) < len(tele)
    flipped = bytearray(data)
    for i in range(100, len(flipped), 211):
        flipped[i] ^= 0x5A
    bad = tmp_path / "flipped.tlog"
    bad.write_bytes(bytes(flipped))
    log = fl.read_log(bad)
    assert log.stats.bad_data > 0  # corrupt packets are counted, not fatal
    assert 0 < len(log.trajectory()) < len(tele)


# -- DataFlash binary: pymavlink has no writer, so build a small one by hand --------------------

_DF_STRUCT = {
    "Q": "Q",
    "c": "h",
    "C": "H",
    "f": "f",
    "h": "h",
    "B": "B",
    "Z": "64s",
    "M": "b",
    "n": "4s",
    "N": "16s",
    "L": "i",
}


def _df_binary(path, specs):
    """specs: list of (type id, name, format, columns, rows) with rows in physical units."""
    out = bytearray()
    fmt_body = struct.Struct("<BB4s16s64s")
    out += b"\xa3\x95\x80" + fmt_body.pack(128, 89, b"FMT", b"BBnNZ", b"Type,Length,Name,Format,Columns")
    for tid, name, fmt, cols, _ in specs:
        length = 3 + struct.calcsize("<" + "".join(_DF_STRUCT[c] for c in fmt))
        out += b"\xa3\x95\x80" + fmt_body.pack(tid, length, name.encode(), fmt.encode(), cols.encode())
    records = []
    for tid, _name, fmt, _cols, rows in specs:
        st = struct.Struct("<" + "".join(_DF_STRUCT[c] for c in fmt))
        for row in rows:
            vals = [
                int(round(v * 100))
                if c in "cC"
                else int(round(v * 1e7))
                if c == "L"
                else (int(v) if c in "QhBM" else v)
                for c, v in zip(fmt, row)
            ]
            records.append((row[0], b"\xa3\x95" + bytes([tid]) + st.pack(*vals)))
    for _, rec in sorted(records, key=lambda r: r[0]):
        out += rec
    path.write_bytes(bytes(out))
    return path


def test_binary_dataflash(tmp_path):
    t = np.arange(10) * 100_000 + 5_000_000
    att = [(ti, 0.0, 1.5, 0.0, -2.0, 10.0 * i, 10.0 * i, 0.0, 0.0) for i, ti in enumerate(t)]
    ekf = [(ti, 1.5, -2.0, 10.0 * i, 0.0, 0.0, 0.0, 0.1 * i, -0.2 * i, -1.0, 0.0, 0.0, 0.0) for i, ti in enumerate(t)]
    path = _df_binary(
        tmp_path / "flight.bin",
        [
            (167, "ATT", "QccccCCCC", "TimeUS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw,ErrRP,ErrYaw", att),
            (142, "EKF1", "QccCffffffccc", "TimeUS,Roll,Pitch,Yaw,VN,VE,VD,PN,PE,PD,GX,GY,GZ", ekf),
        ],
    )
    log = fl.read_log(path)
    assert log.stats.format == "dataflash-binary"
    traj = log.trajectory()
    np.testing.assert_allclose(traj.time, t / 1e6)
    np.testing.assert_allclose(traj.x, 0.1 * np.arange(10), atol=1e-6)
    np.testing.assert_allclose(traj.y, -0.2 * np.arange(10), atol=1e-6)
    np.testing.assert_allclose(traj.roll, np.deg2rad(1.5), atol=1e-6)
    np.testing.assert_allclose(traj.yaw, np.deg2rad(10.0 * np.arange(10)), atol=1e-6)
    cut = tmp_path / "cut.bin"
    cut.write_bytes(path.read_bytes()[:-20])
    assert 0 < len(fl.read_log(cut).trajectory()) <= 10


# -- older-firmware DataFlash logs, written by tests/fixtures/flightlogs.py ----------------------


def test_text_log_with_banner_reads(tmp_path):
    path = write_dataflash(tmp_path / "2015-01-01 10-00-00.log")
    assert path.read_text().startswith("ArduCopter V3.2.1")  # banner lines before the first FMT
    log = fl.read_log(path)
    assert log.stats.format == "dataflash-text" and log.stats.bad_data == 0
    for mtype in ("GPS", "ATT", "CTUN", "NTUN", "MODE", "EV", "PARM", "MSG"):
        assert log.stats.counts.get(mtype, 0) > 0, mtype
    assert log.position_sources() == ["GPS", "NTUN"]
    truth = simulate(0)
    traj = log.trajectory()
    assert set(traj.position_source) == {"GPS"}
    assert len(traj) == len(truth.t[::2])  # 5 Hz GPS
    # boot clock from GPS T (its TimeMS is the GPS time of week), not pymavlink's timestamps
    np.testing.assert_allclose(traj.time, truth.t[::2] + 0.004, atol=1e-9)
    assert np.abs(traj.x - truth.north[::2]).max() < 0.6 and np.abs(traj.z - truth.down[::2]).max() < 0.01
    att = log.attitude()
    np.testing.assert_allclose(att.time, truth.t, atol=1e-9)  # ATT TimeMS
    assert np.abs(fl.wrap_angle(att.des_yaw - truth.des_yaw)).max() < 1e-3
    ntun = log.trajectory(source="NTUN")
    assert set(ntun.position_source) == {"NTUN"}
    k = np.rint((ntun.time.to_numpy() - 0.003 - truth.t[0]) / 0.1).astype(int)
    assert np.abs(ntun.x - truth.north[k]).max() < 0.05  # cm from home, 1 cm noise
    assert np.abs(ntun.z - truth.down[k]).max() < 0.1  # height from CTUN Alt
    modes = log.messages("MODE")
    assert modes.Mode.tolist() == [m for _, m in truth.modes]


def test_text_log_without_banner_and_binary_with_junk_agree(tmp_path):
    text = fl.read_log(write_dataflash(tmp_path / "a.log", banner=False)).trajectory()
    binary = fl.read_log(write_dataflash(tmp_path / "a.bin", "binary", junk=b"\x00\xff junk " * 40))
    assert binary.stats.format == "dataflash-binary"
    b = binary.trajectory()
    assert len(b) == len(text)
    for col in ("time", "x", "y", "z", "yaw"):
        np.testing.assert_allclose(b[col], text[col], atol=2e-2, err_msg=col)  # text rounds to 0.01


def _mavlink_tlog(path, messages):
    """A tlog of (t_unix_s, message) records from an autopilot (system 1, component 1)."""
    with open(path, "wb") as fh:
        mav = mavlink2.MAVLink(fh, srcSystem=1, srcComponent=1)
        for t, msg in messages:
            fh.write(struct.pack(">Q", int(t * 1e6)))
            mav.send(msg)
    return path


@pytest.mark.parametrize("name", ["FLIGHT.LOG", "flight.Bin", "flight.tlog", "flight", "flight.TXT", "00000012.BIN"])
def test_format_from_content_any_name(tmp_path, name):
    for kind in ("text", "binary"):
        log = fl.read_log(write_dataflash(tmp_path / name, kind))
        assert log.stats.format == f"dataflash-{kind}"
        assert len(log.trajectory()) == 360
    t0 = 1_700_000_000.0
    msgs = [
        (
            t0 + i,
            mavlink2.MAVLink_global_position_int_message(
                i * 1000, 520000000 + i * 10, 1200000, 20000, 5000 + 10 * i, 0, 0, 0, 0
            ),
        )
        for i in range(5)
    ]
    log = fl.read_log(_mavlink_tlog(tmp_path / name, msgs))
    assert log.stats.format == "tlog" and len(log.trajectory()) == 5


def test_every_position_source(tmp_path):
    t0 = 1_700_000_000.0
    lat0, lon0 = 520000000, 1200000
    msgs = []
    for i in range(6):
        t = t0 + i
        msgs.append(
            (
                t,
                mavlink2.MAVLink_gps_raw_int_message(
                    int(i * 1e6), 3, lat0 + 90 * i, lon0, 20000 + 1000 * i, 100, 100, 100, 0, 10
                ),
            )
        )
        msgs.append(
            (
                t,
                mavlink2.MAVLink_global_position_int_message(
                    i * 1000, lat0 + 90 * i, lon0, 20000, 1000 * i, 100, 0, 0, 0
                ),
            )
        )
    msgs.insert(0, (t0 - 1, mavlink2.MAVLink_gps_raw_int_message(0, 1, 0, 0, 0, 100, 100, 100, 0, 0)))  # no fix yet
    log = fl.read_log(_mavlink_tlog(tmp_path / "gps.tlog", msgs))
    assert log.position_sources() == ["GLOBAL_POSITION_INT", "GPS_RAW_INT"]
    for src in log.position_sources():
        p = log.positions(src)
        assert len(p) == 6 and set(p.position_source) == {src}
        np.testing.assert_allclose(p.x, 1.0 * np.arange(6), rtol=2e-3)  # 90e-7 deg of latitude ~ 1.0 m
        np.testing.assert_allclose(p.z, -1.0 * np.arange(6), atol=1e-9)  # height above the first fix
        np.testing.assert_allclose(p.vn, 1.0, atol=1e-9)
    # DataFlash POS and EKF1 (TimeUS logs), with the test's own binary writer
    t = np.arange(10) * 100_000 + 5_000_000
    pos = [(ti, 52.0 + 9e-6 * i, 0.12, 30.0, 2.0 + 0.5 * i) for i, ti in enumerate(t)]
    path = _df_binary(tmp_path / "pos.bin", [(183, "POS", "QLLff", "TimeUS,Lat,Lng,Alt,RelAlt", pos)])
    p = fl.read_log(path).positions()
    assert set(p.position_source) == {"POS"}
    np.testing.assert_allclose(p.z, -(2.0 + 0.5 * np.arange(10)), atol=1e-6)
    np.testing.assert_allclose(p.x, 1.0 * np.arange(10), rtol=2e-3)
    # the column survives concatenation, the source can be chosen and is checked
    both = pd.concat([log.trajectory(), fl.read_log(path).trajectory()], ignore_index=True)
    assert both.position_source.value_counts().to_dict() == {"POS": 10, "GLOBAL_POSITION_INT": 6}
    with pytest.raises(ValueError, match="source"):
        log.positions("GPS_FIX")
    with pytest.raises(fl.FlightLogError, match="no position data \\(NTUN: no messages\\)"):
        log.positions("NTUN")


def test_non_ascii_bytes_in_a_text_log(tmp_path):
    path = write_dataflash(tmp_path / "a.log")
    data = bytearray(path.read_bytes())
    for i in range(5000, len(data), 40_000):
        data[i] = 0xFF  # invalid UTF-8: pymavlink's text reader alone stops at the first one
    path.write_bytes(bytes(data))
    log = fl.read_log(path)
    assert log.stats.format == "dataflash-text"
    assert any("non-ASCII" in n for n in log.stats.reader_notes)
    assert len(log.trajectory()) > 300


@pytest.mark.parametrize("kind", ["text", "binary"])
def test_a_damaged_fmt_record_loses_only_its_type(tmp_path, kind):
    path = write_dataflash(tmp_path / f"a.{kind}", kind)
    data = path.read_bytes()
    i = data.find(b"IMU, Iffffff" if kind == "text" else b"IMU\0")
    data = data[: i + 5] + b"!" + data[i + 6 :]  # a format letter pymavlink does not know: it rejects the file
    path.write_bytes(data)
    log = fl.read_log(path)
    assert any("FMT" in n and "pymavlink cannot parse" in n for n in log.stats.reader_notes)
    assert "IMU" not in log.types() and log.stats.counts["ATT"] == 720
    assert len(log.trajectory()) == 360


def test_time_budget_is_validated(tmp_path):
    path = write_dataflash(tmp_path / "a.log")
    with pytest.raises(ValueError, match="time_budget_s"):
        fl.read_log(path, time_budget_s=0.0)


def test_a_reader_loop_is_cut_by_the_time_budget(tmp_path, monkeypatch):
    # pymavlink's pure-Python DataFlash indexer never advances past an FMT record that declares
    # length 0 for a type in use (the compiled indexer copes): the budget ends the read
    path = write_dataflash(tmp_path / "a.bin", "binary")
    data = bytearray(path.read_bytes())
    i = data.find(b"\xa3\x95\x80\x01")  # FMT of ATT (type 1)
    data[i + 4] = 0
    path.write_bytes(bytes(data))
    monkeypatch.setenv("PYMAVLINK_FAST_INDEX", "0")
    try:
        log = fl.read_log(path, time_budget_s=1.0)
    except fl.FlightLogError as exc:
        assert "time budget" in str(exc)
    else:
        assert log.stats.truncated is not None and "time budget" in log.stats.truncated
