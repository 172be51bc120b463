import numpy as np
import pytest

from visrl.room.env import RoomEnv
from visrl.room.rules import (
    FORWARD,
    LEFT,
    OPTION,
    action_masks,
    constants_array,
    goals_mask,
    goals_one,
    reward_one,
    reward_rules,
)

TWO = ("red", "blue")
ONE = ("red",)


def reward1(
    goals=TWO,
    g=0,
    forward=False,
    hit=False,
    sr=False,
    sb=False,
    cr=0.0,
    cb=0.0,
    new=0,
    penalty="vision",
    fraction="raw",
    visited="before",
    g_after=None,
):
    """reward_one, the one implementation of the reward, from scalars (``goals``: the colours rewarded;
    ``g_after``: the goals visited after the step, None: ``g``)."""
    k, rules = constants_array(), reward_rules(penalty, fraction, visited)
    return reward_one(
        goals_mask(goals), g, g if g_after is None else g_after, forward, hit, sr, sb, cr, cb, new, rules, k
    )


# ---------------------------------------------------------------- reward by hand-built cases


def test_base_terms():
    # turns cost -15 whatever is seen
    assert reward1(forward=False) == -15
    assert reward1(forward=False, sr=True, cr=1.0) == -15 + 2 * 1.0
    # forward sees nothing: -20; sees a needed colour: -10
    assert reward1(forward=True) == -20
    assert reward1(forward=True, sr=True, cr=0.5) == -10 + 2 * 0.5
    assert reward1(forward=True, sb=True, cb=0.5) == -10 + 2 * 0.5
    # red visited: red in view is not needed -> -20, and the visited-goal penalty
    assert reward1(g=1, forward=True, sr=True, cr=1.5) == -20 - (2 * 1.5 + 10)
    assert reward1(g=1, forward=True, sb=True, cb=1.5) == -10 + 2 * 1.5
    # blue visited: mirror image
    assert reward1(g=2, forward=True, sb=True, cb=1.5) == -20 - (2 * 1.5 + 10)
    assert reward1(g=2, forward=True, sr=True, cr=1.5) == -10 + 2 * 1.5


def test_wall_hit_replaces_base_keeps_vision_terms():
    assert reward1(forward=True, hit=True) == -100
    assert reward1(forward=True, hit=True, sr=True, cr=2.0) == -100 + 4.0
    assert reward1(g=1, forward=True, hit=True, sr=True, cr=2.0) == -100 - (2 * 2.0 + 10)


def test_vision_terms_use_goals_before_the_step_and_new_goal_bonus():
    # the step that visits red: computed with nothing visited (+2 cf_red), plus +100
    assert reward1(g=0, forward=True, sr=True, cr=4.2, new=1) == -10 + 2 * 4.2 + 100
    # red visited, both colours in view, cf counts raw pixels / unit (not floored)
    assert reward1(g=1, forward=False, sr=True, sb=True, cr=0.3, cb=3.3, new=1) == pytest.approx(
        -15 + 2 * 3.3 - (2 * 0.3 + 10) + 100
    )
    # nothing visited, both colours in view
    assert reward1(g=0, forward=False, sr=True, sb=True, cr=1.0, cb=2.0) == -15 + 2 * 3.0
    # cf of a colour not "seen" (below the column minimum) still counts in the attraction
    assert reward1(g=0, forward=True, cr=0.05) == pytest.approx(-20 + 0.1)
    # ... but the visited-colour penalty needs the colour to be seen
    assert reward1(g=1, forward=False, cr=0.05) == -15
    # two new goals on one step: +200
    assert reward1(g=0, new=2) == -15 + 200


def test_one_goal_ignores_blue():
    assert reward1(goals=ONE, forward=True, sb=True, cb=3.0) == -20
    assert reward1(goals=ONE, forward=True, sr=True, cr=3.0) == -10 + 6.0


def test_flat_penalty_variant():
    assert reward1(forward=True, penalty="flat") == -15
    assert reward1(forward=True, sr=True, cr=1.0, penalty="flat") == -15 + 2.0
    assert reward1(forward=True, hit=True, penalty="flat") == -100
    assert reward1(forward=False, penalty="flat") == -15


def test_flat_everything_drops_the_vision_terms():
    """reward="flat_all" (docs/method.md §6.5): the flat base, the wall hit and the +100, no vision terms."""
    assert reward1(forward=True, sr=True, cr=1.0, penalty="flat_all") == -15
    assert reward1(g=1, forward=False, sr=True, cr=1.5, penalty="flat_all") == -15  # no visited-goal penalty
    assert reward1(forward=True, hit=True, sr=True, cr=2.0, penalty="flat_all") == -100
    assert reward1(forward=True, sr=True, cr=4.2, new=1, penalty="flat_all") == -15 + 100


def test_reward_fraction_state_floors_cf_as_the_state():
    """reward_fraction="state" (docs/method.md §6.4): each colour's cf floored and capped at 4 as the state's f."""
    assert reward1(forward=True, sr=True, cr=1.7) == pytest.approx(-10 + 2 * 1.7)
    assert reward1(forward=True, sr=True, cr=1.7, fraction="state") == -10 + 2 * 1
    assert reward1(forward=True, cr=0.9, fraction="state") == -20  # a glimpse below one unit attracts nothing
    assert reward1(g=1, sr=True, sb=True, cr=2.5, cb=5.3, fraction="state") == -15 + 2 * 4 - (2 * 2 + 10)


def test_reward_visited_after_counts_the_goal_visited_on_the_step():
    """reward_visited="after" (docs/method.md §6.4, the original code): the step that visits red is charged
    for looking at it; the base term keeps the goals visited before the step."""
    before = reward1(g=0, g_after=1, forward=True, sr=True, cr=4.2, new=1)
    after = reward1(g=0, g_after=1, forward=True, sr=True, cr=4.2, new=1, visited="after")
    assert before == pytest.approx(-10 + 2 * 4.2 + 100)
    assert after == pytest.approx(-10 - (2 * 4.2 + 10) + 100)
    # the readings differ only on a step that visits a goal
    assert reward1(g=1, g_after=1, sr=True, cr=1.0, visited="after") == reward1(g=1, sr=True, cr=1.0)


def test_corridor_variants():
    # corridor_blue="nothing" rewards red only: the beacon earns nothing, forward towards it is not "needed"
    assert reward1(goals=ONE, forward=True, sb=True, cb=3.0) == -20
    assert reward1(goals=ONE, forward=True, sr=True, cr=1.0, cb=3.0) == -10 + 2.0
    assert reward1(goals=ONE, forward=True, sr=True, cr=4.5, new=1) == -10 + 9.0 + 100
    # "no_bonus" (the default) rewards both colours as the two-goal agent: blue attracts until visited,
    # then repels; its visit earns no +100 (new counts the task's goals only, see test_corridor_blue_readings)
    assert reward1(goals=TWO, forward=True, sb=True, cb=3.0) == -10 + 6.0
    assert reward1(goals=TWO, g=2, forward=True, sb=True, cb=3.0) == -20 - (6.0 + 10)


def test_update_goals():
    before = [0, 0, 1, 2, 1, 0]
    red, blue = [True, False, True, True, False, True], [False, True, True, False, False, True]
    got = [goals_one(goals_mask(TWO), g, r, b) for g, r, b in zip(before, red, blue)]
    assert got == [(1, 1), (2, 1), (3, 1), (3, 1), (1, 0), (3, 2)]
    # corridor / one goal: blue never counts
    assert [goals_one(goals_mask(ONE), 0, r, True) for r in (False, True)] == [(0, 0), (1, 1)]


def test_action_masks():
    cols = np.array([[0, 0, 0], [0, 1, 0], [0, 0, 0]])
    m = action_masks(cols, extended=True, option_active=[False, False, True])
    np.testing.assert_array_equal(m, [[1, 1, 1, 1], [1, 1, 1, 0], [0, 0, 0, 1]])
    m = action_masks(cols, extended=False)
    assert not m[:, OPTION].any() and m[:, :3].all()


# ---------------------------------------------------------------- the environment

W, H = 160, 120


def make(**kw):
    kw.setdefault("width", W)
    kw.setdefault("height", H)
    return RoomEnv(**kw)


@pytest.mark.parametrize("task", ["one_goal", "two_goal", "corridor"])
@pytest.mark.parametrize("actions", ["primitive", "extended"])
def test_check_env(task, actions):
    from gymnasium.utils.env_checker import check_env

    # check_env steps with action_space.sample(), which draws among the actions available
    # in the current state. One of its checks samples *before* resetting with a seed; with
    # the extended set that action must also be available in the state reset gives. Every
    # action is available at each task's fixed start (no marker in view there), so the
    # extended set is checked from the fixed start; random starts with the primitive set.
    env = make(task=task, actions=actions, start="random" if actions == "primitive" else "fixed")
    if actions == "extended":
        assert env.reset(seed=0)[1]["action_mask"].all()
    check_env(env, skip_render_check=True)


def test_action_space_samples_only_available_actions():
    env = make(task="one_goal", actions="extended", start="random")
    env.action_space.seed(1)
    obs, info = env.reset(seed=3)
    seen_option_active = False
    for _ in range(300):
        a = env.action_space.sample()
        assert info["action_mask"][a] == 1
        assert env.action_space.contains(3)  # membership is the whole space
        obs, r, term, trunc, info = env.step(a)
        seen_option_active |= info["option_active"]
        if term or trunc:
            obs, info = env.reset()
    assert seen_option_active
    forced = env.action_space.sample(mask=np.array([0, 0, 1, 0], dtype=np.int8))
    assert forced == 2


def test_spaces_and_info():
    env = make(task="two_goal", actions="extended")
    assert env.action_space.n == 4 and make().action_space.n == 3
    assert list(env.observation_space.nvec) == [3, 3, 3, 5, 4, 2]
    obs, info = env.reset(seed=0)
    assert (info["x"], info["y"], info["heading"]) == (0.0, 0.0, 0)  # fixed start: centre, North
    for key in ("action_mask", "option_active", "state", "goals_visited", "hit_wall", "counts"):
        assert key in info
    assert info["action_mask"].dtype == np.int8 and info["action_mask"].shape == (4,)
    left, centre, right, f, g, h = obs
    assert info["state"] == f"{left},{centre},{right};{f};{g};{h}"


def run_episode(env, seed, actions_rng_seed, n=300):
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(actions_rng_seed)
    out = [(obs.tolist(), info["x"], info["y"], info["heading"])]
    for _ in range(n):
        allowed = np.flatnonzero(info["action_mask"])
        a = int(rng.choice(allowed))
        obs, r, term, trunc, info = env.step(a)
        out.append((obs.tolist(), r, info["x"], info["y"], info["heading"], term, trunc))
        if term or trunc:
            break
    return out


def test_same_seed_same_episode():
    a = run_episode(make(task="two_goal", actions="extended", start="random"), 3, 1)
    b = run_episode(make(task="two_goal", actions="extended", start="random"), 3, 1)
    c = run_episode(make(task="two_goal", actions="extended", start="random"), 4, 1)
    assert a == b
    assert a[0] != c[0]  # another seed, another random start


def test_random_starts_follow_the_room_draw_order():
    from visrl.core.seeding import make_rng
    from visrl.scene import tasks as room

    env = make(task="two_goal", start="random")
    env.np_random = make_rng(np.random.SeedSequence(9))
    got = []
    for _ in range(5):
        _, info = env.reset()
        got.append((info["x"], info["y"], info["heading"]))
    x, y, h = room.random_starts("two_goal", make_rng(np.random.SeedSequence(9)), 5)
    assert got == list(zip(x.tolist(), y.tolist(), h.tolist()))


def _vision_terms(g, seen_r, seen_b, cfr, cfb):
    """Term 3 of docs/method.md §6.4 by hand: an unvisited goal attracts, a visited one in view repels."""
    red = -((2 * cfr + 10) if seen_r else 0) if g & 1 else 2 * cfr
    blue = -((2 * cfb + 10) if seen_b else 0) if g & 2 else 2 * cfb
    return red + blue


@pytest.mark.parametrize(
    "options",
    [{}, {"reward_fraction": "state", "reward_visited": "after"}, {"reward": "flat_all"}],
    ids=["default", "state-after", "flat_all"],
)
def test_reward_matches_hand_computation_on_real_steps(options):
    """Recompute every step's reward from the counts the env reports (docs/method.md §6.4 formula, and the
    readings of §6.4-6.5 as options); each option changes some step's reward."""
    from visrl.vision.encoder import Thresholds, column_values

    th = Thresholds.scaled(W, H)
    env = make(task="two_goal", actions="extended", start="random", **options)
    flat_all, floored = options.get("reward") == "flat_all", options.get("reward_fraction") == "state"
    changed = 0  # steps where the option's reward is not the default reading's
    for seed in range(3):
        obs, info = env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        g_before = info["goals_visited"]
        for _ in range(400):
            a = int(rng.choice(np.flatnonzero(info["action_mask"])))
            obs, r, term, trunc, info = env.step(a)
            c = info["counts"]
            cols = column_values(c, th.min_pixels)
            seen_r, seen_b = bool((cols == 1).any()), bool((cols == 2).any())
            cfr, cfb = c[:, 0].sum() / th.fraction_unit, c[:, 1].sum() / th.fraction_unit
            red_now = c[:, 0].sum() > th.red_visited
            blue_now = c[:, 1].sum() > th.blue_visited
            g_after = g_before | (1 if red_now else 0) | (2 if blue_now else 0)
            assert info["goals_visited"] == g_after
            if a == FORWARD and info["hit_wall"]:
                base = -100
            elif a == FORWARD:
                need = (
                    (g_before == 0 and (seen_r or seen_b)) or (g_before == 1 and seen_b) or (g_before == 2 and seen_r)
                )
                base = -10 if need else -20
            else:
                base = -15
            bonus = 100 * (bin(g_after).count("1") - bin(g_before).count("1"))
            default = base + _vision_terms(g_before, seen_r, seen_b, cfr, cfb) + bonus
            if flat_all:
                want = (-15 if base != -100 else -100) + bonus
            elif options:
                cf = (min(cfr // 1, 4), min(cfb // 1, 4)) if floored else (cfr, cfb)
                want = base + _vision_terms(g_after, seen_r, seen_b, *cf) + bonus
            else:
                want = default
            assert r == pytest.approx(want, abs=1e-9)
            changed += r != pytest.approx(default, abs=1e-9)
            assert term == (g_after == 3)
            g_before = g_after
            if term or trunc:
                break
    assert (changed > 0) == bool(options)


def test_wall_hit_and_flag():
    env = make(task="one_goal")
    obs, info = env.reset(options={"pose": (0.0, 3.5, 0)})  # 0.5 m from the North wall, facing it
    obs, r, *_, info = env.step(FORWARD)
    assert info["hit_wall"] and obs[5] == 1 and r == -100 + 0.0
    assert (info["x"], info["y"]) == (0.0, 3.5)
    obs, r, *_, info = env.step(LEFT)
    assert not info["hit_wall"] and obs[5] == 0 and info["heading"] == 15


def test_visiting_the_goal_terminates_one_goal():
    env = make(task="one_goal")
    obs, info = env.reset(options={"pose": (0.0, -2.0, 8)})  # facing the red marker, 2 m away
    total, term = 0.0, False
    while not term:
        obs, r, term, trunc, info = env.step(FORWARD)
        total += r
        assert not trunc
    assert info["goals_visited"] == 1 and obs[4] == 1
    assert r > 90  # the +100 of the visiting step dominates
    with pytest.raises(RuntimeError, match="reset"):
        env.step(FORWARD)


def test_option_runs_until_a_colour_is_seen():
    env = make(task="one_goal", actions="extended")
    obs, info = env.reset()  # centre facing North: nothing in view
    assert obs[:3].tolist() == [0, 0, 0] and info["action_mask"].tolist() == [1, 1, 1, 1]
    obs, r, term, trunc, info = env.step(OPTION)
    from visrl.vision.encoder import Thresholds

    unit = Thresholds.scaled(W, H).fraction_unit
    assert r == pytest.approx(-15 + 2 * info["counts"][:, 0].sum() / unit)  # an option step costs like a turn
    n = 1
    while info["option_active"]:
        assert info["action_mask"].tolist() == [0, 0, 0, 1]
        with pytest.raises(ValueError, match="available actions"):
            env.step(FORWARD)
        obs, r, term, trunc, info = env.step(OPTION)
        n += 1
    assert obs[:3].any()  # ended at the first image showing a colour
    assert info["heading"] == n % 16  # one right turn per step
    assert info["action_mask"][OPTION] == 0  # colour in view: option unavailable
    with pytest.raises(ValueError, match="option needs every column to be 0"):
        env.step(OPTION)


def test_bad_input():
    for kw, msg in [
        (dict(task="maze"), "task must be one of 'one_goal', 'two_goal', 'corridor'"),
        (dict(actions="many"), "actions must be one of 'primitive', 'extended'"),
        (dict(start="corner"), "start must be one of 'fixed', 'random'"),
        (dict(camera="fisheye"), "camera must be one of 'raycast', 'pybullet'"),
        (dict(reward="sparse"), "reward must be one of 'vision', 'flat'"),
        (dict(reward_fraction="floor"), "reward_fraction must be one of 'raw', 'state'; got 'floor'"),
        (dict(reward_visited="now"), "reward_visited must be one of 'before', 'after'; got 'now'"),
        (dict(max_steps=0), "max_steps must be an integer"),
        (dict(fov_deg=0.0), "fov_deg must be in"),
    ]:
        with pytest.raises(ValueError, match=msg):
            make(**kw)
    env = make()
    env.reset(seed=0)
    for a in (3, -1, 1.0, True, "0"):
        with pytest.raises(ValueError, match=r"action must be one of \[0, 1, 2\]"):
            env.step(a)
    with pytest.raises(ValueError, match="inside"):
        env.reset(options={"pose": (5.0, 0.0, 0)})
    with pytest.raises(ValueError, match="heading"):
        env.reset(options={"pose": (0.0, 0.0, 16)})


def test_model_state_equals_vision_encode_state():
    from visrl.room.model import RoomModel
    from visrl.scene import tasks as room
    from visrl.vision import encoder as vision
    from visrl.vision.cameras import make_camera

    task = room.get_task("corridor")
    cam = make_camera("raycast", task, W, H)
    model = RoomModel(task, cam, extended=True, motion="exact")
    x, y, h = room.random_starts(task, np.random.default_rng(2), 200)
    out = model.step(x, y, h, np.zeros(200, int), np.full(200, FORWARD))
    th = vision.Thresholds.scaled(W, H)
    ref = vision.encode_state(out["counts"], out["visited"], out["hit"], task, th)
    np.testing.assert_array_equal(out["state"], ref)


def test_pybullet_camera_env_runs():
    env = make(task="one_goal", camera="pybullet", width=80, height=60)
    obs, info = env.reset(options={"pose": (0.0, -2.0, 8)})
    assert obs[:3].tolist() == [0, 1, 0]
    obs, r, term, trunc, info = env.step(FORWARD)
    assert env.observation_space.contains(obs)
