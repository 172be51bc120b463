"""Emulated flight test (visrl.flight.emulator) and the flight-log generator (visrl.flight.flights)."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
from gymnasium.utils.env_checker import check_env

from visrl.analysis import sim_to_real
from visrl.flight import drones as ed
from visrl.flight import emulator as em
from visrl.flight import flightlog as fl
from visrl.flight import params as fp
from visrl.flight.env import EmulatedRoomEnv
from visrl.room import rules
from visrl.room.engine import RoomCondition, train
from visrl.scene import tasks as room


def _start(d, runs, x, y, h):
    """EmulatedDrones.start for the listed drones."""
    return d.start(np.asarray(x, float), np.asarray(y, float), np.asarray(h), runs=np.asarray(runs))


def _step(d, runs, actions, visited):
    """EmulatedDrones.step of the listed drones from their own poses."""
    runs = np.asarray(runs)
    return d.step(d.x[runs], d.y[runs], d.h[runs], np.asarray(visited), np.asarray(actions), runs=runs)


def _only(**on):
    """Params with every part off except the named ones."""
    return fp.EmulatorParams.ideal().with_parts(**on)


def _drones(n, params, seed=0):
    seeds = np.random.SeedSequence(seed).spawn(n)
    return ed.EmulatedDrones("one_goal", seeds, params, actions="extended")


@pytest.mark.parametrize("actions, start", [("extended", "fixed"), ("primitive", "random")])
def test_ideal_emulator_is_the_simulated_room(actions, start):
    cond = RoomCondition(task="one_goal", actions=actions, start=start, n_episodes=8, epsilon_every=2)
    sim = train([cond], n_runs=3, seed=11, return_q=True, motion="exact")  # ideal: the exact room
    emu = em.fly(3, 11, actions=actions, start=start, n_episodes=8, epsilon_every=2, params=fp.EmulatorParams.ideal())
    ref = sim.frame.sort_values(["run", "episode"])
    np.testing.assert_array_equal(emu.frame.steps.to_numpy(), ref.steps.to_numpy())
    np.testing.assert_allclose(emu.frame["return"].to_numpy(), ref["return"].to_numpy())
    np.testing.assert_array_equal(emu.q, next(iter(sim.q.values())))


def test_ideal_emulator_with_knobs_is_the_simulated_room():
    """thresholds, ties and the reward's readings reach the emulated drones as they reach the simulated room."""
    from visrl.vision.encoder import Thresholds

    th = Thresholds(min_pixels=1700.0)
    cond = RoomCondition(
        task="one_goal",
        actions="extended",
        start="fixed",
        n_episodes=6,
        epsilon_every=2,
        max_steps=400,
        reward_fraction="state",
        reward_visited="after",
    )
    sim = train([cond], n_runs=2, seed=4, return_q=True, thresholds=th, ties="random", motion="exact")
    emu = em.fly(2, 4, cond, params=fp.EmulatorParams.ideal(), thresholds=th, ties="random")
    np.testing.assert_array_equal(
        emu.frame.steps.to_numpy(), sim.frame.sort_values(["run", "episode"]).steps.to_numpy()
    )
    np.testing.assert_array_equal(emu.q, sim.q[0])
    with pytest.raises(ValueError, match="ties must be one of"):
        em.fly(1, 0, n_episodes=1, ties="first")
    with pytest.raises(ValueError, match="thresholds must be None"):
        em.fly(1, 0, n_episodes=1, thresholds=1700)


def test_fly_is_deterministic_and_parts_change_it():
    a = em.fly(2, 5, n_episodes=6, epsilon_every=2)
    b = em.fly(2, 5, n_episodes=6, epsilon_every=2)
    assert a.frame.equals(b.frame) and np.array_equal(a.q, b.q)
    c = em.fly(2, 6, n_episodes=6, epsilon_every=2)
    assert not a.frame[["steps", "return"]].equals(c.frame[["steps", "return"]])
    assert (a.frame.flight_s > 0).all()


def test_heading_error_after_turns():
    p = _only(heading=True)
    d = _drones(400, p)
    runs = np.arange(400)
    _start(d, runs, np.zeros(400), np.zeros(400), np.zeros(400, dtype=int))
    out = _step(d, runs, np.full(400, rules.RIGHT), np.zeros(400, dtype=int))
    err = out["psi"] - rules.TURN_RAD  # nominal: heading 1
    assert np.all(out["h"] == 1)
    assert abs(err.std() - p.heading.sigma_rad) < 0.15 * p.heading.sigma_rad
    assert abs(err.mean()) < 0.02
    # a forward move keeps the error and flies along the actual heading
    fwd = _step(d, runs, np.full(400, rules.FORWARD), out["visited"])
    np.testing.assert_allclose(fwd["psi"], out["psi"])
    moved = np.hypot(fwd["x"] - out["x"], fwd["y"] - out["y"])
    np.testing.assert_allclose(moved, room.STEP, atol=1e-12)
    np.testing.assert_allclose(np.arctan2(fwd["x"] - out["x"], fwd["y"] - out["y"]), out["psi"], atol=1e-9)


def test_position_error_per_forward_move():
    p = _only(position=True)
    d = _drones(400, p)
    runs = np.arange(400)
    _start(d, runs, np.zeros(400), np.zeros(400), np.zeros(400, dtype=int))
    x0, y0 = d.x.copy(), d.y.copy()
    out = _step(d, runs, np.full(400, rules.FORWARD), np.zeros(400, dtype=int))
    ex, ey = out["x"] - x0, out["y"] - (y0 + room.STEP)
    for e in (ex, ey):
        assert abs(e.std() - p.position.sigma_m) < 0.15 * p.position.sigma_m
    turn = _step(d, runs, np.full(400, rules.LEFT), out["visited"])  # turns do not move the drone
    np.testing.assert_array_equal(turn["x"], out["x"])


def test_yaw_drift_draws_loops():
    p = replace(fp.EmulatorParams.ideal(), yaw_drift=fp.YawDrift(drift_m=0.1, sigma_m=0.0))
    d = _drones(1, p)
    _start(d, [0], [0.0], [0.0], [0])
    xs, ys = [], []
    for _ in range(16):  # a full right-hand circle of turns
        out = _step(d, [0], [rules.RIGHT], [0])
        xs.append(out["x"][0])
        ys.append(out["y"][0])
    xs, ys = np.array(xs), np.array(ys)
    assert math.hypot(xs[-1], ys[-1]) < 1e-9  # back where it started: a closed loop
    r = 16 * 0.1 / (2 * math.pi)  # circumference = 16 displacements
    centre = np.array([xs.mean(), ys.mean()])
    np.testing.assert_allclose(np.hypot(xs - centre[0], ys - centre[1]), r, rtol=0.03)
    assert xs[0] > 0 and abs(ys[0]) < 1e-12  # facing North, a right turn slides it East


def test_tether_adds_to_the_drift_while_yawing():
    """The tether's share acts only in turns, outwards like the untethered drift, and adds to it."""
    tether = fp.TetherDrift(enabled=True, drift_m=0.04)
    both = replace(fp.EmulatorParams.ideal(), yaw_drift=fp.YawDrift(drift_m=0.1, sigma_m=0.0), tether=tether)
    moves = {}
    for name, p in {"tether": replace(fp.EmulatorParams.ideal(), tether=tether), "both": both}.items():
        d = _drones(1, p)
        _start(d, [0], [0.0], [0.0], [0])
        fwd = _step(d, [0], [rules.FORWARD], [0])
        turn = _step(d, [0], [rules.RIGHT], [0])
        moves[name] = (fwd["x"][0], turn["x"][0] - fwd["x"][0], turn["y"][0] - fwd["y"][0])
    assert moves["tether"][0] == 0.0  # a forward move: no tether drift
    np.testing.assert_allclose(moves["tether"][1:], (0.04, 0.0), atol=1e-12)  # facing North, a right turn: East
    np.testing.assert_allclose(moves["both"][1:], (0.14, 0.0), atol=1e-12)


def test_start_pose_and_motion_capture_calibration():
    n = 400
    runs = np.arange(n)
    p = fp.EmulatorParams.ideal().with_parts(start_pose=True)
    d = _drones(n, p)
    _start(d, runs, np.zeros(n), np.zeros(n), np.zeros(n, dtype=int))
    for v in (d.x, d.y):
        assert abs(v.std() - p.start_pose.sigma_m) < 0.15 * p.start_pose.sigma_m
    assert abs(d.psi().std() - p.start_pose.sigma_rad) < 0.15 * p.start_pose.sigma_rad
    # the motion capture's frame: moves stay exact in it, the camera sees from the true pose
    m = replace(fp.EmulatorParams.ideal(), mocap=fp.MocapCalibration(enabled=True, offset_m=0.2, rotation_rad=0.1))
    d = _drones(n, m)
    _start(d, runs, np.zeros(n), np.zeros(n), np.zeros(n, dtype=int))
    out = _step(d, runs, np.full(n, rules.FORWARD), np.zeros(n, dtype=int))
    np.testing.assert_array_equal(out["y"], room.STEP)  # the measured pose: the room's exact move
    dx, dy, rot = (d.state[:, ed.kin.S_MOCAP + k] for k in range(3))
    assert abs(dx.std() - 0.2) < 0.03 and abs(rot.std() - 0.1) < 0.015
    fx, fy, fpsi = (d.last[:, k] for k in (ed.kin.O_FX, ed.kin.O_FY, ed.kin.O_FPSI))
    np.testing.assert_allclose(fx, room.STEP * np.sin(rot) + dx, atol=1e-12)
    np.testing.assert_allclose(fy, room.STEP * np.cos(rot) + dy, atol=1e-12)
    np.testing.assert_allclose(fpsi, rot, atol=1e-12)
    # near a wall the true pose stays inside the geofence (the walls bound the real drone)
    _start(d, runs, np.full(n, 3.85), np.full(n, 3.97), np.full(n, 4, dtype=int))
    fx, fy = d.last[:, ed.kin.O_FX], d.last[:, ed.kin.O_FY]
    assert fx.max() <= d.fence[0, 1] and fy.max() <= d.fence[0, 3] and (fx > 3.85).any()


def test_each_part_draws_from_its_own_sub_stream():
    """Switching parts on leaves another part's numbers as they were (paired variants)."""
    n, runs = 50, np.arange(50)
    out = {}
    for name, parts in {"heading": dict(heading=True), "all": dict.fromkeys(fp.PARTS, True)}.items():
        p = replace(fp.EmulatorParams.ideal().with_parts(**parts), camera=fp.CameraModel())
        d = _drones(n, p, seed=2)
        _start(d, runs, np.zeros(n), np.zeros(n), np.zeros(n, dtype=int))
        out[name] = _step(d, runs, np.full(n, rules.RIGHT), np.zeros(n, dtype=int))["psi"]
    # with the start pose on, the heading error after the turn is about the commanded heading again
    np.testing.assert_array_equal(out["heading"], out["all"])


def test_delayed_perception_and_the_fix():
    n = 200
    runs = np.arange(n)
    results = {}
    lat = 0.5
    timed = replace(fp.EmulatorParams.ideal(), frame_clock=fp.FrameClock(latency_s=lat)).with_parts(timing=True)
    parts = {"delay": dict(stale_frames=True), "fix": dict(stale_frames=False), "none": dict(frame_clock=False)}
    for name, on in parts.items():
        d = _drones(n, timed.with_parts(**on), seed=3)
        _start(d, runs, np.zeros(n), np.full(n, -1.5), np.full(n, 8, dtype=int))  # facing the red goal
        outs = [
            _step(d, runs, np.full(n, a), np.zeros(n, dtype=int))
            for a in (rules.FORWARD, rules.RIGHT, rules.FORWARD, rules.LEFT)
        ]
        results[name] = outs
    delay = results["delay"]
    assert all((o["frame_age"] >= lat - 1e-9).all() for o in delay)
    assert all((o["frame_age"] <= lat + 1.0 + 1e-9).all() for o in delay)  # the latest frame ready
    stale = np.mean([o["stale"].mean() for o in delay])
    assert 0.05 < stale < 0.95  # some frames show the drone mid-move, some do not
    assert not any(o["stale"].any() for o in results["fix"])
    assert not any(o["stale"].any() for o in results["none"])
    # the fix waits: its steps last longer than the actions; without delay they do not
    assert all((f["duration"] >= lat - 1e-9 + 1.0).all() for f in results["fix"])
    # common random numbers: perception does not change where the drones fly
    for a, b in zip(results["delay"], results["none"]):
        np.testing.assert_array_equal(a["x"], b["x"])
        np.testing.assert_array_equal(a["psi"], b["psi"])
    # a stale frame's counts come from an earlier pose: states differ from the fresh ones somewhere
    diff = sum((a["s"] != b["s"]).sum() for a, b in zip(results["delay"], results["none"]))
    assert diff > 0
    # actions take 1 to 3 s with the settle time (thesis ch. 2 §V.A.3), their flight-plan time without
    durations = np.concatenate([o["duration"] for o in results["none"]])
    assert durations.min() >= 1.0 - 1e-9 and durations.max() <= 3.0 + 1e-9
    d = _drones(n, fp.EmulatorParams.ideal(), seed=3)
    _start(d, runs, np.zeros(n), np.zeros(n), np.zeros(n, dtype=int))
    assert set(_step(d, runs, np.full(n, rules.RIGHT), np.zeros(n, dtype=int))["duration"]) == {0.75}


def test_parameter_checks():
    with pytest.raises(ValueError, match="sigma_rad"):
        fp.HeadingError(sigma_rad=-0.1)
    with pytest.raises(ValueError, match="sigma_m"):
        fp.PositionError(sigma_m=2.0)
    with pytest.raises(ValueError, match="frame_hz"):
        fp.FrameClock(frame_hz=0.0)
    with pytest.raises(ValueError, match="latency_s"):
        fp.FrameClock(latency_s=2.0)
    with pytest.raises(ValueError, match="settle_max_s"):
        fp.ActionTiming(settle_min_s=2.0, settle_max_s=1.0)
    with pytest.raises(ValueError, match="drift_m"):
        fp.TetherDrift(drift_m=-0.1)
    with pytest.raises(ValueError, match="sigma_rad"):
        fp.StartPose(sigma_rad=1.0)
    with pytest.raises(ValueError, match="rotation_rad"):
        fp.MocapCalibration(rotation_rad=-0.1)
    with pytest.raises(ValueError, match="enabled"):
        fp.StaleFrames(enabled=1)
    with pytest.raises(ValueError, match="rule"):
        fp.CameraModel(rule="hsv")
    with pytest.raises(ValueError, match="enabled"):
        fp.YawDrift(enabled="yes")
    with pytest.raises(ValueError, match="heading must be"):
        fp.EmulatorParams(heading=0.1)
    with pytest.raises(ValueError, match="part must be one of"):
        fp.EmulatorParams().with_parts(wind=True)
    with pytest.raises(ValueError, match="log_paths"):
        em.fly(2, 0, n_episodes=1, log_paths=["a.tlog"])
    with pytest.raises(ValueError, match="q_init"):
        em.fly(1, 0, n_episodes=1, q_init=np.zeros((1, 10, 4)))
    with pytest.raises(ValueError, match="n_episodes"):
        em.fly(1, 0, n_episodes=0)


def test_gymnasium_env():
    env = EmulatedRoomEnv(max_steps=50)
    check_env(env, skip_render_check=True)
    traj = []
    for _ in range(2):
        obs, info = env.reset(seed=4)
        rows = [tuple(obs)]
        rng = np.random.default_rng(0)
        for _ in range(30):
            a = int(rng.choice(np.flatnonzero(info["action_mask"])))
            obs, r, term, trunc, info = env.step(a)
            rows.append((tuple(obs), r, round(info["x"], 12), round(info["time"], 12)))
            if term or trunc:
                break
        traj.append(rows)
    assert traj[0] == traj[1]
    with pytest.raises(ValueError, match="action must be"):
        env.reset(seed=1)
        env.step(7)


def test_flight_logs_match_the_flight(tmp_path):
    paths = [tmp_path / f"run{i}.tlog" for i in range(2)]
    res = em.fly(2, 9, n_episodes=4, epsilon_every=1, log_paths=paths, record_steps=True)
    for i, p in enumerate(paths):
        log = fl.read_log(p)
        ep = log.episodes()
        fr = res.frame[res.frame.run == i]
        np.testing.assert_array_equal(ep.steps, fr.steps)
        np.testing.assert_array_equal(ep.success, fr.success)
        np.testing.assert_allclose(ep["return"], fr["return"], atol=1e-3 * fr.steps.max())
        st = log.steps()
        rec = res.steps[res.steps.run == i]
        np.testing.assert_array_equal(st.action, rec.action)
        np.testing.assert_array_equal(st.state, rec.state)
        traj = log.trajectory()
        dt = np.diff(traj.time)
        np.testing.assert_allclose(dt, 1.0, atol=1e-6)  # steady 1 Hz telemetry
        # the log's NED position is the room pose (x East = NED y, y North = NED x) at 1 m
        assert np.all(traj.z == -1.0)
        t_rel = rec.time.to_numpy()
        k = np.searchsorted(traj.time.to_numpy() - traj.time.iloc[0], t_rel) - 1
        near = np.hypot(traj.y.to_numpy()[k] - rec.x.to_numpy(), traj.x.to_numpy()[k] - rec.y.to_numpy())
        assert np.median(near) < 0.6  # telemetry samples lag the step record by under a second


def test_camera_noise_part_smoke():
    from visrl.vision.noise import preset

    p = replace(fp.EmulatorParams(), camera=fp.CameraModel(enabled=True, noise=preset(0.3), width=80, height=60))
    res = em.fly(1, 0, n_episodes=1, max_steps=6, params=p)
    assert res.frame.steps.iloc[0] >= 1 and bool(res.frame.camera.iloc[0])


def test_generated_flights_match_committed(tmp_path):
    from visrl.flight import flights

    committed = flights.default_dir() / "manifest.json"
    manifest = flights.generate(tmp_path, seed=0)
    assert manifest["total_bytes"] < 6_000_000  # "a few MB"
    # one log of each experiment read back (one writer, the same message types: the others add reads,
    # not paths); every file's bytes are compared with the committed ones below
    first = {}
    for name, info in manifest["files"].items():
        first.setdefault(info["experiment"], name)
    assert sorted(first) == ["a", "b"]
    for name in first.values():
        assert len(fl.read_log(tmp_path / name).episodes()) == manifest["files"][name]["episodes"]
    if committed.is_file():  # the committed data are what the documented command produces
        old = json.loads(committed.read_text())
        assert {n: f["sha256"] for n, f in old["files"].items()} == {
            n: f["sha256"] for n, f in manifest["files"].items()
        }


def test_analysis_helpers(tmp_path):
    from visrl.flight import flights

    paths = [tmp_path / f"r{i}.tlog" for i in range(2)]
    res = em.fly(2, 2, n_episodes=3, epsilon_every=1, log_paths=paths)
    ep = flights.episodes_from_logs(paths)
    np.testing.assert_array_equal(ep.steps, res.frame.steps)
    np.testing.assert_array_equal(ep.episode, res.frame.episode)
    # a log already read (all its types) gives the same rows
    pd.testing.assert_frame_equal(flights.episodes_from_logs([fl.read_log(paths[0]), paths[1]]), ep)
    traj = flights.trajectory_by_episode(paths[0])
    assert set(traj.episode) == {1, 2, 3}
    np.testing.assert_array_equal(traj.room_x, traj.y)  # NED east is the room's x
    pd.testing.assert_frame_equal(flights.trajectory_by_episode(fl.read_log(paths[0])), traj)  # a log read once
    variants = {
        "simulation": fp.EmulatorParams.ideal(),
        "emulated flight": fp.EmulatorParams(),
        "no delay": fp.EmulatorParams().with_parts(frame_clock=False),
    }
    study = flights.variant_study(3, 1, variants=variants, n_episodes=10)
    eff = sim_to_real.effect_table(study).set_index("effect")
    tot = study.groupby(["variant", "run"]).steps.sum().unstack(0)
    assert eff.loc["all parts (sim-to-real offset)", "total_diff"] == pytest.approx(
        (tot["emulated flight"] - tot["simulation"]).mean()
    )
    assert eff.loc["delayed perception", "total_diff"] == pytest.approx(
        (tot["emulated flight"] - tot["no delay"]).mean()
    )
    assert "wait-for-a-fresh-frame fix" not in eff.index  # variant not flown: no row
    off = sim_to_real.offset_table(study).set_index("variant")
    assert off.loc["simulation", "total_offset"] == 0.0


def test_the_loop_needs_one_emulated_drone_per_slot():
    from visrl.room.loop import run_episodes

    c = RoomCondition(task="one_goal", n_episodes=2)
    drones = ed.EmulatedDrones("one_goal", [np.random.SeedSequence(1)], fp.EmulatorParams())
    with pytest.raises(ValueError, match=r"moves 1 drones; the loop needs one per slot \(3\)"):
        run_episodes(drones, [c], [0], 3, 0)
