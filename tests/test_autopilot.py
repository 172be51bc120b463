import math

import numpy as np
import pytest

from visrl.room.autopilot import (
    AutopilotParams,
    StepDurations,
    agent_time,
    fly_mission,
    mission_plan,
)


def test_one_goal_yaws_south_then_reaches_the_goal():
    p = AutopilotParams()
    r = fly_mission("one_goal", p)
    traj = r.trajectory
    end = traj.iloc[-1]
    assert math.hypot(end.x - 0.0, end.y + 2.3) < p.arrival_radius
    # yaw phase ends facing South, within the tolerance, before any translation to the goal
    yaw_end = r.phase_times["0:yaw"]
    at_yaw_end = traj[traj.t <= yaw_end + 1e-9].iloc[-1]
    assert abs(abs(at_yaw_end.yaw_deg) - 180.0) < p.yaw_tolerance_deg
    assert math.hypot(at_yaw_end.x, at_yaw_end.y) < 1e-9
    # 180 deg at 30 deg/s takes at least 6 s; 2.2 m at 0.5 m/s at least 4.4 s more
    assert yaw_end >= 180.0 / p.max_yaw_rate_deg - 1e-9
    assert r.time_to_goal >= yaw_end + (2.3 - p.arrival_radius) / p.max_speed - 1e-9
    assert r.time_to_goal == pytest.approx(traj.t.iloc[-1])


def test_two_goal_visits_both_points_and_holds():
    p = AutopilotParams()
    r = fly_mission("two_goal", p)
    traj = r.trajectory
    labels = list(r.phase_times)
    t1, t_hold, t2 = (r.phase_times[k] for k in labels)
    first = traj[traj.t <= t1 + 1e-9].iloc[-1]
    assert math.hypot(first.x - 2.8, first.y + 1.1) < p.arrival_radius
    assert t_hold - t1 == pytest.approx(p.hold_s, abs=1.0 / p.rate_hz)
    end = traj.iloc[-1]
    assert math.hypot(end.x + 3.0, end.y - 1.4) < p.arrival_radius
    assert r.time_to_goal == pytest.approx(t2)


def test_limits_are_respected():
    p = AutopilotParams(max_speed=0.8, max_yaw_rate_deg=45.0)
    for mission in ("one_goal", "two_goal"):
        traj = fly_mission(mission, p).trajectory
        speed = np.hypot(traj.vx, traj.vy)
        assert speed.max() <= p.max_speed + 1e-9
        dyaw = np.diff(np.unwrap(np.radians(traj.yaw_deg)))
        assert np.abs(dyaw).max() <= math.radians(p.max_yaw_rate_deg) / p.rate_hz + 1e-12


def test_faster_limits_give_shorter_times():
    slow = fly_mission("two_goal", AutopilotParams(max_speed=0.5)).time_to_goal
    fast = fly_mission("two_goal", AutopilotParams(max_speed=1.0)).time_to_goal
    assert fast < slow


def test_integral_gain_still_reaches_goal():
    r = fly_mission("one_goal", AutopilotParams(ki=0.3))
    end = r.trajectory.iloc[-1]
    assert math.hypot(end.x, end.y + 2.3) < 0.1


def test_same_parameters_same_result():
    a = fly_mission("two_goal")
    b = fly_mission("two_goal")
    assert a.time_to_goal == b.time_to_goal
    assert a.trajectory.equals(b.trajectory)


def test_mission_plans():
    assert mission_plan("one_goal") == [("yaw", 180.0), ("goto", 0.0, -2.3)]
    assert mission_plan("two_goal") == [("goto", 2.8, -1.1), ("hold",), ("goto", -3.0, 1.4)]


def test_agent_time_from_counts():
    # 3 forward (1.0 s each) + 4 turns or option steps (0.75 s each, raised to the 1 s floor)
    assert agent_time(n_forward=3, n_turn=4) == pytest.approx(7 * 1.0)
    old = StepDurations.motion_only()
    assert agent_time(n_forward=3, n_turn=4, durations=old) == pytest.approx(3 * 1.0 + 4 * 0.75)
    d = StepDurations(settle_s=2.0)  # above the floor: motion + settle
    assert agent_time(3, 4, durations=d) == pytest.approx(3 * 1.0 + 4 * 0.75 + 7 * 2.0)
    assert agent_time(3, 4, durations=StepDurations(settle_s=0.1)) == pytest.approx(3 * 1.1 + 4 * 1.0)
    np.testing.assert_allclose(agent_time(np.array([1, 0]), np.array([0, 2]), durations=old), [1.0, 1.5])
    np.testing.assert_allclose(agent_time(np.array([1, 0]), np.array([0, 2])), [1.0, 2.0])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(n_forward=-1, n_turn=2), "n_forward must be"),
        (dict(n_forward=1.5, n_turn=2), "n_forward must be"),
        (dict(n_forward=1, n_turn=[-2]), "n_turn must be"),
        (dict(n_forward=1, n_turn=1, durations="slow"), "durations must be"),
    ],
)
def test_agent_time_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        agent_time(**kwargs)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(max_speed=0.0), "max_speed"),
        (dict(max_yaw_rate_deg=-5.0), "max_yaw_rate_deg"),
        (dict(rate_hz=float("nan")), "rate_hz"),
        (dict(ki=-0.1), "ki"),
        (dict(hold_s=-1.0), "hold_s"),
    ],
)
def test_bad_parameters(kwargs, match):
    with pytest.raises(ValueError, match=match):
        AutopilotParams(**kwargs)


def test_bad_mission_and_unreachable_goal():
    with pytest.raises(ValueError, match="mission must be one of 'one_goal', 'two_goal'"):
        fly_mission("corridor")
    with pytest.raises(ValueError, match="params must be"):
        fly_mission("one_goal", params={"kp": 1.0})
    with pytest.raises(ValueError, match="max_time_s"):
        fly_mission("two_goal", AutopilotParams(max_time_s=3.0))
    with pytest.raises(ValueError, match="settle_s"):
        StepDurations(settle_s=-1.0)
    with pytest.raises(ValueError, match="min_step_s"):
        StepDurations(min_step_s=-1.0)


def test_episode_times_from_trajectories():
    import pandas as pd

    from visrl.room.autopilot import episode_times

    traj = pd.DataFrame(
        {
            "condition": [0] * 6,
            "run": [0, 0, 0, 1, 1, 1],
            "episode": [4] * 6,
            "step": [0, 1, 2, 0, 1, 2],
            "action": [-1, 0, 3, -1, 1, 2],
        }
    )
    out = episode_times(traj, StepDurations(settle_s=1.0))
    np.testing.assert_array_equal(out.steps, [2, 2])
    np.testing.assert_allclose(out.time_s, [1.0 + 0.75 + 2.0, 0.75 + 0.75 + 2.0])
    with pytest.raises(ValueError, match="trajectories must be"):
        episode_times(traj.drop(columns="action"))
    with pytest.raises(ValueError, match="action must be"):
        episode_times(traj.assign(action=[-1, 0, 7, -1, 1, 2]))
