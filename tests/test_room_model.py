"""RoomModel's encoding, masks and motion against visrl.vision.encoder's checked functions and the public step rules."""

import numpy as np
import pytest

from tests.moves import forward
from visrl.core.seeding import counter_uniform
from visrl.room.model import RoomModel
from visrl.room.rules import (
    FORWARD,
    LEFT,
    RIGHT,
    YAW_DRIFT_M,
    YAW_DRIFT_SIGMA_M,
    RoomMotion,
    action_masks,
    constants_array,
    goals_one,
    normal_pair,
    reward_one,
    reward_rules,
    room_motion,
    state_masks,
)
from visrl.scene import tasks as room
from visrl.vision import encoder as vision
from visrl.vision.cameras import make_camera


@pytest.mark.parametrize("task", ["one_goal", "two_goal", "corridor"])
def test_inline_encoder_equals_vision(task):
    t = room.get_task(task)
    model = RoomModel(t, make_camera("raycast", t, 160, 120), extended=True)
    th = model.thresholds
    rng = np.random.default_rng(0)
    n = 5000
    # counts around every threshold, with red == blue ties
    scale = rng.choice([th.min_pixels, th.fraction_unit, th.red_visited / 3], size=(n, 1, 1))
    counts = np.round(rng.uniform(0.0, 2.0, (n, 3, 2)) * scale).astype(np.int64)
    tie = rng.random(n) < 0.2
    counts[tie, :, 1] = counts[tie, :, 0]
    counts[rng.random(n) < 0.1] = 0
    visited, hit = rng.integers(0, 4, n), rng.integers(0, 2, n).astype(bool)
    out = model.observe_step(counts, visited, np.full(n, FORWARD), hit)  # the step's own encoding
    state, s = out["state"], out["s"]
    want = vision.encode_state(counts, out["visited"], hit, t, th)
    np.testing.assert_array_equal(state, want)
    np.testing.assert_array_equal(s, vision.state_index(want))
    assert len(np.unique(state[:, :4], axis=0)) > 50  # many distinct encodings were compared


@pytest.mark.parametrize(
    "extended, reading",
    [(False, ("vision", "raw", "before")), (True, ("flat", "raw", "before")), (True, ("vision", "state", "after"))],
)
@pytest.mark.parametrize("task, blue", [("two_goal", "no_bonus"), ("corridor", "no_bonus"), ("corridor", "nothing")])
def test_step_equals_public_rules(task, blue, extended, reading):
    """Each key of RoomModel.step recomputed with the public functions it stands for."""
    t = room.get_task(task)
    cam = make_camera("raycast", t, 160, 120)
    reward, fraction, visited_term = reading
    model = RoomModel(
        t,
        cam,
        extended=extended,
        reward=reward,
        corridor_blue=blue,
        motion="exact",
        reward_fraction=fraction,
        reward_visited=visited_term,
    )
    rng = np.random.default_rng(1)
    n = 3000
    x, y, h = room.random_starts(t, rng, n)
    visited = rng.integers(0, 4, n)
    a = rng.integers(0, 4, n)
    out = model.step(x, y, h, visited, a)
    xf, yf, hit_f = forward(t, x, y, h)
    fwd = a == 0
    np.testing.assert_array_equal(out["hit"], fwd & hit_f)
    np.testing.assert_array_equal(out["x"], np.where(fwd, xf, x))
    np.testing.assert_array_equal(out["y"], np.where(fwd, yf, y))
    turned = np.where(a == 1, (h - 1) % room.N_HEADINGS, (h + 1) % room.N_HEADINGS)  # left -22.5 deg, else right
    np.testing.assert_array_equal(out["h"], np.where(fwd, h, turned))
    counts = cam.counts(out["x"], out["y"], out["h"])
    np.testing.assert_array_equal(out["counts"], counts)
    red_now, blue_now = vision.visited_now(counts, model.thresholds)
    visited2 = np.array([goals_one(model.tracked_goals, *v)[0] for v in zip(visited, red_now, blue_now)])
    n_new = np.array([goals_one(model.all_goals, *v)[1] for v in zip(visited, red_now, blue_now)])
    np.testing.assert_array_equal(out["visited"], visited2)
    cols = vision.column_values(counts, model.thresholds.min_pixels)
    np.testing.assert_array_equal(out["columns"], cols)
    state = vision.encode_state(counts, visited2, out["hit"], t, model.thresholds)
    np.testing.assert_array_equal(out["state"], state)
    np.testing.assert_array_equal(out["s"], vision.state_index(state))
    totals = counts.sum(axis=1) / model.thresholds.fraction_unit
    seen = zip(
        visited, visited2, fwd, out["hit"], (cols == 1).any(1), (cols == 2).any(1), totals[:, 0], totals[:, 1], n_new
    )
    k, rules = constants_array(), reward_rules(*reading)
    r = [reward_one(model.tracked_goals, *v, rules, k) for v in seen]
    np.testing.assert_array_equal(out["reward"], r)
    terminal = (visited2 & model.all_goals) == model.all_goals
    option_active = (a == 3) & (cols == 0).all(1) & ~terminal
    np.testing.assert_array_equal(out["option_active"], option_active)
    np.testing.assert_array_equal(out["mask"], action_masks(cols, extended, option_active))
    np.testing.assert_array_equal(out["state_mask"], state_masks(cols, extended))
    assert out["option_active"].any() and out["hit"].any() and (out["s"] != out["s"][0]).any()
    start = model.start(x, y, h)
    s0 = vision.encode_state(cam.counts(x, y, h), 0, 0, t, model.thresholds)
    np.testing.assert_array_equal(start["state"], s0)
    np.testing.assert_array_equal(start["mask"], action_masks(s0[:, :3], extended))
    np.testing.assert_array_equal(start["state_mask"], state_masks(s0[:, :3], extended))


def test_corridor_blue_readings():
    """The corridor's beacon (docs/method.md §6.5): under "no_bonus" a blue visit is remembered (bit 2),
    earns no +100 and ends nothing, and a visited beacon in view is penalised; under "nothing" blue is
    never visited and earns nothing; red ends the episode with +100 under both."""
    t = room.get_task("corridor")
    cam = make_camera("raycast", t, 160, 120)
    unit = vision.Thresholds.scaled(160, 120)
    blue = np.zeros((1, 3, 2), dtype=np.int64)
    blue[0, 1, 1] = int(unit.blue_visited) + 1  # the beacon centred, above its visited threshold
    red = np.zeros_like(blue)
    red[0, 1, 0] = int(unit.red_visited) + 1
    out = {}
    for reading in ("no_bonus", "nothing"):
        m = RoomModel(t, cam, extended=False, corridor_blue=reading)
        cases = ((blue, 0), (blue, 2), (red, 2 if reading == "no_bonus" else 0))
        out[reading] = [m.observe_step(c, np.array([g]), np.array([0]), np.array([False])) for c, g in cases]
    (b0, b2, r2), (n0, n2, nr) = out["no_bonus"], out["nothing"]
    cf = blue[0].sum() / unit.fraction_unit
    assert b0["visited"][0] == 2 and b0["new_goals"][0] == 0 and not b0["terminal"][0]
    assert b0["reward"][0] == pytest.approx(-10 + 2 * cf)  # forward to a needed colour, attracted
    assert b2["reward"][0] == pytest.approx(-20 - (2 * cf + 10))  # a visited beacon in view repels
    assert n0["visited"][0] == 0 and n0["reward"][0] == -20 and n0["reward"][0] == n2["reward"][0]
    for r in (r2, nr):
        assert r["terminal"][0] and r["new_goals"][0] == 1
        assert r["reward"][0] == pytest.approx(-10 + 2 * red[0].sum() / unit.fraction_unit + 100)
    with pytest.raises(ValueError, match="corridor_blue must be one of 'no_bonus', 'nothing'"):
        RoomModel(t, cam, extended=False, corridor_blue="beacon")


def _drift_model(task="one_goal", **motion):
    t = room.get_task(task)
    model = RoomModel(t, make_camera("raycast", t, 160, 120), extended=True, motion=RoomMotion(**motion))
    model.seed_motion(np.random.SeedSequence(3).spawn(2))
    return model


def test_drift_goes_outwards_of_each_turn_and_stays_in_the_fence():
    """sigma 0: a right turn facing North drifts drift_m East, a left one West, a right turn
    facing East drifts South; forward moves stay exact; near a wall the fence holds the drone."""
    model = _drift_model(drift_m=0.1, sigma_m=0.0)
    x, y = np.array([0.0, 0.0]), np.array([0.0, 0.0])
    for h, a, want in ((0, RIGHT, (0.1, 0.0)), (0, LEFT, (-0.1, 0.0)), (4, RIGHT, (0.0, -0.1))):
        x2, y2, h2, hit, _, _ = model.advance(None, x, y, np.array([h, h]), np.array([a, a]))
        np.testing.assert_allclose(np.c_[x2, y2], [want, want], atol=1e-12)
        assert not hit.any()
    x2, y2, *_ = model.advance(None, x, y, np.array([0, 0]), np.array([FORWARD, FORWARD]))
    np.testing.assert_array_equal(np.c_[x2, y2], [(0.0, 0.5), (0.0, 0.5)])
    x2, y2, *_ = model.advance(
        None, np.array([3.9, 0.0]), np.array([0.0, 3.97]), np.array([0, 12]), np.array([RIGHT, RIGHT])
    )
    np.testing.assert_allclose(np.c_[x2, y2], [(3.9, 0.0), (0.0, 4.0 - room.GEOFENCE_M)], atol=1e-12)


def test_drift_draws_two_numbers_per_turn_from_each_drones_stream():
    model = _drift_model()
    x, y, h = np.zeros(2), np.zeros(2), np.zeros(2, dtype=np.int64)
    first = model.advance(None, x, y, h, np.array([RIGHT, FORWARD]))
    np.testing.assert_array_equal(model.drift_counters, [2, 0])
    # drone 1 alone, listed as slot 1: the same stream whatever the batch
    again = _drift_model()
    x2, *_ = again.advance(np.array([1]), x[:1], y[:1], h[:1], np.array([RIGHT]))
    z, _ = normal_pair(counter_uniform(again.drift_keys[1], 0), counter_uniform(again.drift_keys[1], 1))
    assert x2[0] == pytest.approx(YAW_DRIFT_M + YAW_DRIFT_SIGMA_M * z, abs=1e-12)
    assert first[0][0] != x2[0]  # drones 0 and 1 draw from different streams


def test_room_motion_errors_name_the_parameter():
    assert room_motion("exact") == RoomMotion("exact")
    with pytest.raises(ValueError, match="motion must be one of"):
        RoomMotion("wobbly")
    with pytest.raises(ValueError, match="drift_m"):
        RoomMotion(drift_m=-0.1)
    with pytest.raises(ValueError, match="sigma_m"):
        RoomMotion(sigma_m=1.0)
    t = room.get_task("one_goal")
    unseeded = RoomModel(t, make_camera("raycast", t, 160, 120), extended=True)
    with pytest.raises(ValueError, match="seed_motion"):
        unseeded.advance(None, np.zeros(1), np.zeros(1), np.zeros(1, dtype=np.int64), np.array([RIGHT]))
