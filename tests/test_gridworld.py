import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.wrappers import RenderCollection

from visrl.core.seeding import CounterStream, run_seed_sequences, split_run_seed
from visrl.envs import register_envs
from visrl.gridworld.engine import Condition, run_conditions
from visrl.gridworld.measures import greedy_rollout, last_episodes
from visrl.gridworld.reference import run_reference
from visrl.gridworld.world import (
    BACKWARD,
    FORWARD,
    STRAFE_LEFT,
    STRAFE_RIGHT,
    TURN_LEFT,
    TURN_RIGHT,
    GridWorld,
    GridWorldEnv,
    GridWorldParams,
    centre_cell,
)
from visrl.learning.learner import EpisodeLog, select_one, update_one

register_envs()

N, E, S, W = range(4)


def run_gridworld(params, n_episodes, *, seed, n_runs, condition=0, alpha=0.3, gamma=0.95, epsilon=0.6, **options):
    """run_conditions of one condition with seed key ``condition``."""
    cond = Condition("run_gridworld", params, alpha, gamma, epsilon, n_episodes, seed_key=condition)
    return run_conditions([cond], n_runs, seed, **options)


def cfg(world, row, col, heading, visited=0):
    return world.config_id(row, col, heading, visited)


def step(world, c, a):
    return (
        int(world.next_config[c, a]),
        float(world.reward[c, a]),
        bool(world.wall_hit[c, a]),
        bool(world.terminal[c, a]),
    )


# -- encodings -------------------------------------------------------------------------------
def test_start_and_absolute_strings():
    w = GridWorld(state="absolute")
    assert centre_cell(9) == (5, 5) and centre_cell(20) == (10, 10)
    assert w.state_string(int(w.start_configs[0])) == "N0505-00"
    assert w.state_string(cfg(w, 2, 3, N, 0b01)) == "N0203-10"  # goal 1 visited -> first character
    assert w.state_string(cfg(w, 7, 7, W, 0b11)) == "W0707-11"
    assert w.state_string(cfg(w, 1, 9, E, 0b10)) == "E0109-01"
    assert w.n_states == 9 * 9 * 4 * 4
    big = GridWorld(size=60, state="absolute", task="one_goal")
    assert big.state_string(cfg(big, 60, 60, S)) == "S6060-0"


def test_vision_strings_vis0_and_vis1():
    w = GridWorld(vision_cell="grid_cell")
    assert w.state_string(int(w.start_configs[0])) == "N0000-00"
    assert w.state_string(cfg(w, 3, 3, N)) == "N2000-00"  # goal 1 one ahead
    assert w.state_string(cfg(w, 4, 3, N)) == "N0200-00"  # two ahead
    assert w.state_string(cfg(w, 3, 4, N)) == "N0020-00"  # ahead-left
    assert w.state_string(cfg(w, 3, 2, N)) == "N0002-00"  # ahead-right
    assert w.state_string(cfg(w, 5, 7, S, 1)) == "S0300-10"  # goal 2 two ahead facing South
    assert w.state_string(cfg(w, 7, 5, E)) == "E0300-00"
    assert w.state_string(cfg(w, 7, 7, W)) == "W0000-00"  # standing on the goal: not a vision cell
    w1 = GridWorld(layout="vis1", vision_cell="grid_cell")
    assert w1.state_string(cfg(w1, 5, 3, N)) == "N00002-00"  # three ahead
    # same vision state in different cells -> same compact id
    assert w.vision_state[cfg(w, 5, 5, N)] == w.vision_state[cfg(w, 9, 1, N)]
    assert w.vision_state[cfg(w, 5, 5, N)] != w.vision_state[cfg(w, 5, 5, N, 1)]
    strings = w.state_strings()
    assert len(strings) == len(set(strings)) == w.n_states
    assert strings[w.vision_state[cfg(w, 3, 3, N)]] == "N2000-00"


def test_signatures_walls_objects_base_and_priority():
    w = GridWorld(wall_detection=True, objects=((4, 5), (7, 2)), show_base=True, vision_cell="grid_cell")
    assert w.state_string(cfg(w, 1, 1, N)) == "N8888-00"
    assert w.state_string(cfg(w, 2, 1, N)) == "N0880-00"  # one ahead (1,1) inside, two ahead outside
    assert w.state_string(cfg(w, 5, 5, N)) == "N4000-00"  # object at (4, 5)
    assert w.state_string(cfg(w, 7, 3, W)) == "W5000-00"  # second object at (7, 2)
    assert w.state_string(cfg(w, 6, 5, N)) == "N1400-00"  # base (start cell) one ahead
    plain = GridWorld(vision_cell="grid_cell")
    assert plain.state_string(cfg(plain, 1, 1, N)) == "N0000-00"  # walls invisible by default
    shared = GridWorld(goals=((3, 3), (3, 3)), vision_cell="grid_cell")
    assert shared.state_string(cfg(shared, 4, 3, N)) == "N2000-00"  # goal 1 wins a shared cell
    one = GridWorld(task="one_goal", vision_cell="grid_cell")
    assert one.state_string(cfg(one, 5, 7, S)) == "S0300-0"  # goal 2 stays visible


def test_ambiguity_map_marks_north_blind_cells():
    w = GridWorld(vision_cell="grid_cell")
    m = w.cells_with_state("N0000-00")
    assert m.shape == (9, 9)
    # cells from which a North-facing agent sees a goal are not ambiguous
    for r, c in [(3, 3), (4, 3), (3, 2), (3, 4), (8, 7), (9, 7), (8, 6), (8, 8)]:
        assert not m[r - 1, c - 1]
    assert m.sum() == 81 - 8
    assert not w.cells_with_state("X9999-00").any()


def test_region_vision_cells():
    # thesis §4.1: a vision cell "fully outside of the gridworld" shows 8; with regions (the default) a
    # vision cell is 3 x 3 grid cells, so it can also lie partly outside or hold both goals
    w = GridWorld(wall_detection=True)
    # (5, 5) facing N: cell 1 = rows 2-4 x cols 4-6, cell 2 = rows -1..1 (partly outside, empty),
    # cell 3 = rows 2-4 x cols 1-3 (goal 1 at (2, 3)), cell 4 = rows 2-4 x cols 7-9
    assert w.state_string(cfg(w, 5, 5, N)) == "N0020-00"
    assert w.state_string(cfg(w, 9, 9, N)) == "N0038-00"  # cell 4 fully outside, cell 2 partly
    assert w.state_string(cfg(w, 1, 1, N)) == "N8888-00"
    assert GridWorld().state_string(cfg(w, 9, 9, N)) == "N0030-00"  # walls invisible by default
    both = GridWorld(goals=((3, 4), (2, 5)))
    assert both.state_string(cfg(both, 5, 5, N)) == "N2000-00"  # both goals in cell 1: goal 1 wins
    assert both.state_string(cfg(both, 5, 5, N, 0b01)) == "N2000-10"  # a visited goal stays visible
    # the vision reward pays a cell once whatever it holds: (6, 5) -> (5, 5) facing N, both in cell 1
    assert step(both, cfg(both, 6, 5, N), FORWARD)[1] == pytest.approx(-0.1 + 0.75)
    assert step(both, cfg(both, 6, 5, N, 0b01), FORWARD)[1] == pytest.approx(-0.1 + 0.75)  # goal 2 unvisited
    assert step(both, cfg(both, 6, 5, N, 0b11), FORWARD)[1] == pytest.approx(-0.1)
    assert w.n_vision_states > GridWorld(wall_detection=True, vision_cell="grid_cell").n_vision_states
    with pytest.raises(ValueError, match="vision_cell"):
        GridWorld(vision_cell="cone")


# -- transitions, rewards, terminal -----------------------------------------------------------
def test_moves_turns_and_walls():
    w = GridWorld(actions="extended", reward="absolute")
    c = cfg(w, 5, 5, N)
    assert step(w, c, FORWARD)[0] == cfg(w, 4, 5, N)
    assert step(w, c, BACKWARD)[0] == cfg(w, 6, 5, N)
    assert step(w, c, STRAFE_LEFT)[0] == cfg(w, 5, 4, N)
    assert step(w, c, STRAFE_RIGHT)[0] == cfg(w, 5, 6, N)
    assert step(w, c, TURN_LEFT)[0] == cfg(w, 5, 5, W)
    assert step(w, c, TURN_RIGHT)[0] == cfg(w, 5, 5, E)
    e = cfg(w, 5, 5, E)
    assert step(w, e, FORWARD)[0] == cfg(w, 5, 6, E)
    assert step(w, e, STRAFE_RIGHT)[0] == cfg(w, 6, 5, E)
    corner = cfg(w, 1, 9, N)
    nxt, r, hit, term = step(w, corner, FORWARD)
    assert nxt == corner and hit and r == pytest.approx(-1.1) and not term
    assert step(w, corner, STRAFE_RIGHT)[2] and not step(w, corner, STRAFE_LEFT)[2]
    assert not step(w, corner, TURN_LEFT)[2]
    assert step(w, c, FORWARD)[1] == pytest.approx(-0.1)


def test_absolute_rewards_and_terminal_two_goals():
    w = GridWorld(state="absolute")
    nxt, r, _, term = step(w, cfg(w, 3, 3, N), FORWARD)  # enter goal 1
    assert nxt == cfg(w, 2, 3, N, 0b01) and r == pytest.approx(0.9) and not term
    # entering an already visited goal pays nothing
    assert step(w, cfg(w, 3, 3, N, 0b01), FORWARD)[1] == pytest.approx(-0.1)
    nxt, r, _, term = step(w, cfg(w, 8, 7, N, 0b01), FORWARD)  # goal 2 after goal 1: done
    assert nxt == cfg(w, 7, 7, N, 0b11) and r == pytest.approx(0.9) and term
    assert not step(w, cfg(w, 8, 7, N, 0b00), FORWARD)[3]


def test_vision_rewards():
    w = GridWorld(vision_cell="grid_cell")
    # moving to (4,3) facing N: goal 1 two ahead (cell 2, 0.5)
    assert step(w, cfg(w, 5, 3, N), FORWARD)[1] == pytest.approx(-0.1 + 0.5)
    # turning to face goal 1 one ahead-left: from (3,4) facing E turn left -> N, goal in cell 3
    assert step(w, cfg(w, 3, 4, E), TURN_LEFT)[1] == pytest.approx(-0.1 + 0.25)
    # visited goals give no vision reward
    assert step(w, cfg(w, 5, 3, N, 0b01), FORWARD)[1] == pytest.approx(-0.1)
    # entering goal 1 facing N: +1, and goal 1 itself no longer counts
    assert step(w, cfg(w, 3, 3, N), FORWARD)[1] == pytest.approx(0.9)
    # a turn that brings goal 1 one ahead: (1,3) facing W, turn left -> S
    assert step(w, cfg(w, 1, 3, W), TURN_LEFT)[1] == pytest.approx(-0.1 + 0.75)
    # a wall hit still pays for what is in view: (3,1) facing N strafes left into the wall,
    # goal 1 at (2,2) is one ahead and one to the right
    w2 = GridWorld(goals=((2, 2), (7, 7)), actions="extended", vision_cell="grid_cell")
    nxt, r, hit, _ = step(w2, cfg(w2, 3, 1, N), STRAFE_LEFT)
    assert hit and nxt == cfg(w2, 3, 1, N) and r == pytest.approx(-0.1 - 1.0 + 0.25)
    # two cells with goals are summed (goals at (3,3) and (4,3) seen from (5,3) facing N)
    w3 = GridWorld(goals=((3, 3), (4, 3)), reward="vision", vision_cell="grid_cell")
    assert step(w3, cfg(w3, 6, 3, N), FORWARD)[1] == pytest.approx(-0.1 + 0.75 + 0.5)
    # the absolute scheme on vision states pays no vision reward
    w4 = GridWorld(reward="absolute", vision_cell="grid_cell")
    assert step(w4, cfg(w4, 5, 3, N), FORWARD)[1] == pytest.approx(-0.1)


def test_wall_masked_offers_no_colliding_translation():
    # docs/method.md §2.2 (b): in the North-East corner facing North, forward and strafe right would collide
    refused, masked = GridWorld(actions="extended"), GridWorld(actions="extended", wall="masked")
    corner = cfg(masked, 1, 9, N)
    assert refused.action_mask[corner].all() and refused.wall_hit[corner].sum() == 2
    assert masked.action_mask[corner].tolist() == [False, True, True, True, True, False]
    assert masked.action_mask[cfg(masked, 5, 5, N)].all() and (masked.action_mask == ~masked.wall_hit).all()
    env = GridWorldEnv(actions="extended", wall="masked")
    env.reset()
    env.config = corner
    with pytest.raises(ValueError, match="action"):
        env.step(FORWARD)
    assert env.step(BACKWARD)[4]["action_mask"].tolist() == [1, 1, 1, 1, 1, 0]  # now at (2, 9): strafe right still hits
    # trained on absolute states: a masked (state, action) is never chosen nor updated, and the greedy
    # snapshot never points into the wall
    res = run_gridworld(GridWorldParams(state="absolute", wall="masked"), 30, seed=2, n_runs=2, snapshot_every=30)
    w = res.worlds[0]
    for run in range(2):
        q, greedy = res.q_table(run), res.snapshot_policies(run)[0][-1]
        assert (q[~w.action_mask] == 0).all() and q[w.action_mask].any()
        assert w.action_mask[np.arange(w.n_configs), greedy].all()
    # a greedy rollout on an all-zero Q table: forward until the wall, then (masked) the first offered turn;
    # refused, it walks into the North wall for ever
    kw = dict(size=3, goals=((3, 3), (1, 3)), state="absolute")
    q = np.zeros((GridWorld(**kw).n_states, 3))
    assert greedy_rollout(GridWorld(**kw, wall="masked"), q)["success"]
    assert not greedy_rollout(GridWorld(**kw), q)["success"]


def test_view_before_move_rewards_the_old_view():
    # docs/method.md §2.5 (b): the goal entered on this step was in view, and unvisited, before the move
    after, before = GridWorld(vision_cell="grid_cell"), GridWorld(vision_cell="grid_cell", reward_view="before")
    c = cfg(after, 3, 3, N)  # goal 1 one ahead
    assert step(after, c, FORWARD)[1] == pytest.approx(0.9) and step(before, c, FORWARD)[1] == pytest.approx(0.9 + 0.75)
    c = cfg(after, 1, 3, W)  # turning left brings goal 1 one ahead: only the new view holds it
    assert step(after, c, TURN_LEFT)[1] == pytest.approx(-0.1 + 0.75) and step(before, c, TURN_LEFT)[
        1
    ] == pytest.approx(-0.1)
    assert (before.next_config == after.next_config).all() and not (before.reward == after.reward).all()


def test_one_goal_task():
    w = GridWorld(task="one_goal", state="absolute")
    assert w.n_states == 9 * 9 * 4 * 2
    nxt, r, _, term = step(w, cfg(w, 3, 3, N), FORWARD)
    assert term and r == pytest.approx(0.9)
    _, r, _, term = step(w, cfg(w, 8, 7, N), FORWARD)  # goal 2 earns nothing, ends nothing
    assert not term and r == pytest.approx(-0.1)
    wv = GridWorld(task="one_goal")  # vision reward also ignores goal 2
    assert step(wv, cfg(wv, 9, 7, N), FORWARD)[1] == pytest.approx(-0.1)


def test_truncation_and_env_api():
    env = GridWorldEnv(max_steps=3)
    obs, info = env.reset(seed=0)
    assert info["state"] == "N0020-00" and obs == env.world.state_of_config[info["config"]]
    flags = [env.step(TURN_LEFT)[2:4] for _ in range(3)]
    assert flags == [(False, False), (False, False), (False, True)]
    with pytest.raises(ValueError, match="action"):
        env.step(3)  # baseline set has 3 actions
    env2 = GridWorldEnv(render_mode="ansi")
    env2.reset()
    pic = env2.render().splitlines()
    assert pic[0] == "" and pic[5][4] == "^" and pic[2][2] == "1" and pic[7][6] == "2"  # header line, then rows
    for a in (TURN_RIGHT, FORWARD):
        env2.step(a)
    pic = env2.render().splitlines()
    assert pic[0] == "  (forward)" and pic[5][5] == ">"


def test_render_ansi_marks_visited_goals_and_rgb_shapes():
    env = GridWorldEnv(render_mode="ansi", state="absolute")
    env.reset()
    env.config = env.world.config_id(3, 3, N, 0)
    env.step(FORWARD)  # into goal 1
    pic = env.render().splitlines()
    assert pic[2][2] == "^" and "*" not in pic[2]  # the agent stands on it
    env.step(TURN_RIGHT)
    env.step(FORWARD)
    pic = env.render().splitlines()
    assert pic[2][2] == "*" and pic[2][3] == ">"
    rgb = GridWorldEnv(render_mode="rgb_array")
    rgb.reset(seed=0)
    img = rgb.render()
    assert img.dtype == np.uint8 and img.shape == (11 * 32, 11 * 32, 3)
    px = rgb.cell_px
    assert tuple(img[0, 0]) == (70, 70, 78)  # wall border
    assert tuple(img[2 * px + px // 2, 3 * px + px // 2]) == (46, 160, 67)  # goal 1 at (2, 3), unvisited
    agent = img[5 * px : 6 * px, 5 * px : 6 * px]
    red = (agent == (214, 40, 40)).all(axis=2)
    assert red.any() and red[: px // 2].sum() < red[px // 2 :].sum()  # a triangle pointing North
    rgb.step(TURN_RIGHT)
    red = (rgb.render()[5 * px : 6 * px, 5 * px : 6 * px] == (214, 40, 40)).all(axis=2)
    assert red[:, px // 2 :].sum() < red[:, : px // 2].sum()  # now pointing East
    big = GridWorldEnv(size=60, render_mode="rgb_array", cell_px=5)
    big.reset()
    assert big.render().shape == (62 * 5, 62 * 5, 3)
    with pytest.warns(UserWarning, match="render mode"):
        assert GridWorldEnv().render() is None
    with pytest.raises(ValueError, match="render_mode"):
        GridWorldEnv(render_mode="human")


def test_registered_make_vector_and_wrappers():
    register_envs()
    register_envs()  # idempotent
    env = gym.make("visrl/GridWorld-v0", state="absolute", actions="extended", render_mode="rgb_array")
    assert env.action_space.n == 6 and env.observation_space.n == GridWorld(state="absolute").n_states
    obs, info = env.reset(seed=3)
    assert info["state"] == "N0505-00"
    assert env.render().shape == (11 * 32, 11 * 32, 3)
    env.close()
    assert gym.spec("visrl/Room-v0").entry_point == "visrl.room.env:RoomEnv"
    frames = RenderCollection(gym.make("visrl/GridWorld-v0", render_mode="rgb_array", max_steps=5))
    frames.reset(seed=0)
    done = False
    while not done:
        *_, term, trunc, _ = frames.step(TURN_LEFT)
        done = term or trunc
    shots = frames.render()
    assert len(shots) == 6 and all(f.shape == (352, 352, 3) for f in shots)
    vec = gym.vector.AsyncVectorEnv([lambda: gym.make("visrl/GridWorld-v0", start="random") for _ in range(2)])
    try:
        obs, infos = vec.reset(seed=[1, 2])
        assert obs.shape == (2,)
        single = [GridWorldEnv(start="random").reset(seed=s)[0] for s in (1, 2)]
        assert obs.tolist() == single
        for _ in range(20):
            obs, r, term, trunc, infos = vec.step(np.array([FORWARD, TURN_RIGHT]))
        assert obs.shape == r.shape == (2,) and np.all(r <= 0.75)
    finally:
        vec.close()


@pytest.mark.parametrize("kw", [{}, {"state": "absolute", "actions": "extended", "start": "random"}])
def test_check_env(kw):
    check_env(GridWorldEnv(**kw), skip_render_check=True)
    for mode in GridWorldEnv.metadata["render_modes"]:  # with a spec, so the other render modes are checked too
        check_env(gym.make("visrl/GridWorld-v0", render_mode=mode, **kw).unwrapped)


def test_same_seed_same_episode():
    def rollout(seed):
        env = GridWorldEnv(start="random", state="absolute")
        obs, _ = env.reset(seed=seed)
        out = [obs]
        acts = np.random.default_rng(0).integers(0, 3, 200)
        for a in acts:
            obs, r, term, trunc, _ = env.step(int(a))
            out.append((obs, r))
            if term or trunc:
                out.append(env.reset()[0])
        return out

    assert rollout(11) == rollout(11)
    starts = {GridWorldEnv(start="random").reset(seed=s)[1]["config"] for s in range(20)}
    assert len(starts) > 1


# -- engine vs single env, engine vs reference -----------------------------------------------
def run_single_env(params, n_episodes, ss, alpha, gamma, epsilon, method="q"):
    """The textbook loop: one GridWorldEnv and the learner's select_one / update_one, drawing the
    agent stream's numbers one at a time (CounterStream)."""
    agent_ss, env_ss = split_run_seed(ss)
    env = GridWorldEnv(params)
    n_s, n_a = env.observation_space.n, env.action_space.n
    q, seen = np.zeros((n_s, n_a)), np.zeros(n_s, dtype=bool)
    uniforms = CounterStream(agent_ss)

    def select(s, info):  # among the actions the env offers now
        u0, u1 = uniforms.random(), uniforms.random()
        seen[s] = True
        return int(select_one(q, s, info["action_mask"] == 1, epsilon, u0, u1, True))

    log = EpisodeLog(1, n_episodes)
    traj = []
    for ep in range(n_episodes):
        obs, info = env.reset(seed=env_ss) if ep == 0 else env.reset()
        c = info["config"]
        a = select(obs, info)
        steps, ret, sum_dq = 0, 0.0, 0.0
        while True:
            obs2, r, term, trunc, info = env.step(a)
            traj.append((c, a, r))
            a2 = select(obs2, info) if method == "sarsa" and not term else 0  # unused on a terminal step
            dq = update_one(q, obs, obs2, a, r, term, info["action_mask"] == 1, alpha, gamma, method == "sarsa", a2)
            seen[obs2] = True
            steps, ret, sum_dq = steps + 1, ret + r, sum_dq + dq
            if term or trunc:
                log.steps[0, ep], log.returns[0, ep], log.sum_abs_dq[0, ep] = steps, ret, sum_dq
                log.success[0, ep], log.n_states[0, ep] = term, seen.sum()
                break
            obs, c = obs2, info["config"]
            a = a2 if method == "sarsa" else select(obs, info)
    return log.to_frame(), q, traj


CASES = [
    dict(params=GridWorldParams(), method="q"),
    dict(params=GridWorldParams(state="absolute", actions="extended", start="random", max_steps=60), method="q"),
    dict(
        params=GridWorldParams(task="one_goal", wall_detection=True, objects=((4, 5),), layout="vis1", max_steps=80),
        method="sarsa",
    ),
    dict(params=GridWorldParams(actions="extended", reward="absolute", start="random", max_steps=50), method="sarsa"),
    dict(
        params=GridWorldParams(
            task="one_goal", wall_detection=True, objects=((4, 5), (7, 2)), vision_cell="grid_cell", max_steps=80
        ),
        method="q",
    ),
    # the readings of docs/method.md §2.2 (b) and §2.5 (b): the wall as an action mask, the view before the move
    dict(params=GridWorldParams(state="absolute", actions="extended", wall="masked", max_steps=60), method="q"),
    dict(
        params=GridWorldParams(actions="extended", start="random", wall="masked", reward_view="before", max_steps=80),
        method="sarsa",
    ),
]
CASE_IDS = ["vision-q", "abs-ext-random", "onegoal-sarsa", "ext-absreward-sarsa", "gridcell-q", "masked-q"]
CASE_IDS += ["masked-before-sarsa"]


@pytest.mark.parametrize("case", CASES, ids=CASE_IDS)
def test_engine_matches_single_env(case):
    # three conditions with different learning parameters, one run each, in one batch
    hyper = [(0.3, 0.95, 0.6), (0.9, 0.5, 0.9), (0.5, 0.0, 0.2)]
    conds = [
        Condition(f"c{i}", case["params"], alpha=a, gamma=g, epsilon=e, n_episodes=6)
        for i, (a, g, e) in enumerate(hyper)
    ]
    res = run_conditions(conds, 1, 7, method=case["method"], count_undo=True)
    cols = ["episode", "steps", "sum_abs_dq", "return", "n_states", "success"]
    for i, (alpha, gamma, eps) in enumerate(hyper):
        frame, q, traj = run_single_env(
            case["params"], 6, run_seed_sequences(7, 1, i)[0], alpha, gamma, eps, case["method"]
        )
        np.testing.assert_array_equal(res.Q[i], q)
        got = res.frame[res.frame.condition == f"c{i}"][cols].reset_index(drop=True)
        pd.testing.assert_frame_equal(got, frame[cols])
        # undo_moves: translations straight back (forward/backward, strafe left/right) within an episode
        acts, k, undone = [a for _, a, _ in traj], 0, []
        for steps in got["steps"]:
            ep = acts[k : k + steps]
            undone.append(sum((x, y) in {(0, 3), (3, 0), (4, 5), (5, 4)} for x, y in zip(ep, ep[1:])))
            k += steps
        assert res.frame.loc[res.frame.condition == f"c{i}", "undo_moves"].tolist() == undone
        assert (res.frame.loc[res.frame.condition == f"c{i}", "alpha"] == alpha).all()


@pytest.mark.parametrize("case", CASES, ids=CASE_IDS)
def test_reference_reproduces_engine_exactly(case):
    seeds = run_seed_sequences(3, 2)
    n_ep = 8
    res = run_gridworld(
        case["params"], n_ep, seed=3, n_runs=2, alpha=0.4, gamma=0.9, epsilon=0.7, method=case["method"]
    )
    strings = res.worlds[0].state_strings()
    for i, ss in enumerate(seeds):
        a_ss, e_ss = split_run_seed(ss)
        ref = run_reference(
            case["params"],
            n_ep,
            alpha=0.4,
            gamma=0.9,
            epsilon=0.7,
            agent_ss=a_ss,
            env_ss=e_ss,
            method=case["method"],
        )
        f = res.frame[res.frame.run == i]
        assert f["steps"].tolist() == ref.steps
        assert f["n_states"].tolist() == ref.n_states
        assert f["success"].tolist() == ref.success
        np.testing.assert_array_equal(f["return"].to_numpy(), ref.returns)
        np.testing.assert_array_equal(f["sum_abs_dq"].to_numpy(), ref.sum_abs_dq)
        seen = np.nonzero(res.seen[i])[0]
        assert {strings[s] for s in seen} == set(ref.Q)
        for s in seen:
            assert list(res.Q[i, s]) == ref.Q[strings[s]]


def test_reference_agrees_statistically_with_other_seeds():
    # different seeds for the two implementations: late-episode means must agree within noise
    params = GridWorldParams(state="absolute")
    res = run_gridworld(params, 60, seed=99, n_runs=6)
    eng = res.frame[res.frame.episode >= 40].groupby("run")["steps"].mean().to_numpy()
    ref = []
    for ss in run_seed_sequences(100, 6):
        a, e = split_run_seed(ss)
        ref.append(
            np.mean(run_reference(params, 60, alpha=0.3, gamma=0.95, epsilon=0.6, agent_ss=a, env_ss=e).steps[40:])
        )
    ref = np.array(ref)
    se = np.sqrt(eng.var(ddof=1) / len(eng) + ref.var(ddof=1) / len(ref))
    assert abs(eng.mean() - ref.mean()) < 4 * se + 5
    first = res.frame[res.frame.episode < 10]["steps"].mean()
    assert eng.mean() < first / 2  # and both actually learn


def test_engine_determinism_and_snapshots():
    kw = dict(seed=5, n_runs=3, alpha=0.3, gamma=0.95, epsilon=0.6, snapshot_every=5)
    a = run_gridworld(GridWorldParams(state="absolute"), 10, **kw)
    b = run_gridworld(GridWorldParams(state="absolute"), 10, **kw)
    pd.testing.assert_frame_equal(a.frame, b.frame)
    np.testing.assert_array_equal(a.Q, b.Q)
    assert a.snapshots.shape == (3, 2, a.worlds[0].n_states)
    np.testing.assert_array_equal(a.snapshots[:, -1], np.argmax(a.Q, axis=2))
    np.testing.assert_array_equal(a.snapshot_policies(1)[0][-1], np.argmax(a.q_table(1), axis=1))
    np.testing.assert_array_equal(a.snapshot_seen[:, -1], a.seen)
    assert (a.frame.n_states == a.frame.groupby("run")["n_states"].transform("cummax")).all()
    c = run_gridworld(GridWorldParams(state="absolute"), 10, **{**kw, "seed": 6})
    assert not a.frame["steps"].equals(c.frame["steps"])


def test_mixed_world_batch_equals_separate_runs():
    # baseline and extended actions, vision and absolute states, different episode counts
    conds = [
        Condition("vis", GridWorldParams(max_steps=300), alpha=0.5, epsilon=0.8, n_episodes=4),
        Condition(
            "abs-ext", GridWorldParams(state="absolute", actions="extended", max_steps=200), n_episodes=6, seed_key=7
        ),
        Condition(
            "one",
            GridWorldParams(size=12, task="one_goal", start="random"),
            gamma=0.5,
            n_episodes=3,
            columns={"study": "x"},
        ),
    ]
    res = run_conditions(conds, 2, seed=4)
    for ci, c in enumerate(conds):
        key = ci if c.seed_key is None else c.seed_key
        alone = run_gridworld(
            c.params, c.n_episodes, seed=4, n_runs=2, condition=key, alpha=c.alpha, gamma=c.gamma, epsilon=c.epsilon
        )
        runs = res.runs_of(c.name)
        assert len(runs) == 2
        for j, run in enumerate(runs):
            got = res.frame[(res.frame.condition == c.name) & (res.frame.run == j)][
                ["episode", "steps", "return", "sum_abs_dq", "n_states"]
            ]
            exp = alone.frame[alone.frame.run == j][["episode", "steps", "return", "sum_abs_dq", "n_states"]]
            np.testing.assert_array_equal(got.to_numpy(), exp.to_numpy())
            np.testing.assert_array_equal(res.q_table(run), alone.q_table(j))
    assert set(res.frame.loc[res.frame.condition == "one", "study"]) == {"x"}
    with pytest.raises(ValueError, match="names"):
        run_conditions([conds[0], conds[0]], 1, seed=0)
    with pytest.raises(ValueError, match="n_episodes"):
        run_conditions([Condition("z", GridWorldParams(), n_episodes=0)], 1, seed=0)


def test_random_policy_and_helpers():
    res = run_gridworld(GridWorldParams(), 40, seed=1, n_runs=2, epsilon=0.0)
    assert (res.frame.success | (res.frame.steps == 5000)).all()
    assert len(last_episodes(res.frame, 10)) == 20


# -- bad input ----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kw, name",
    [
        ({"size": 2}, "size"),
        ({"goals": ((0, 3), (7, 7))}, "goals"),
        ({"goals": ((2, 3), (10, 7))}, "goals"),
        ({"goals": ((5, 5), (7, 7))}, "goals"),
        ({"objects": ((4, 10),)}, "objects"),
        ({"objects": ((5, 5),)}, "objects"),
        ({"objects": ((1, 1), (1, 2), (1, 3))}, "objects"),
        ({"layout": "vis9"}, "layout"),
        ({"actions": "all"}, "actions"),
        ({"reward": "dense"}, "reward"),
        ({"task": "three_goals"}, "task"),
        ({"state": "pixels"}, "state"),
        ({"start": "corner"}, "start"),
        ({"max_steps": 0}, "max_steps"),
        ({"show_base": True, "start": "random"}, "show_base"),
        ({"wall": "open"}, "wall"),
        ({"reward_view": "during"}, "reward_view"),
        ({"reward_view": "before", "state": "absolute"}, "reward_view"),
        ({"reward_view": "before", "reward": "absolute"}, "reward_view"),
    ],
)
def test_bad_world_parameters(kw, name):
    with pytest.raises(ValueError, match=name):
        GridWorld(**kw)


@pytest.mark.parametrize(
    "kw, name",
    [
        ({"epsilon": 1.5}, "epsilon"),
        ({"alpha": -0.1}, "alpha"),
        ({"gamma": 2}, "gamma"),
    ],
)
def test_bad_learning_parameters(kw, name):
    with pytest.raises(ValueError, match=name):
        run_gridworld(GridWorldParams(), 2, seed=0, n_runs=2, **kw)
    a, e = split_run_seed(run_seed_sequences(0, 1)[0])
    base = dict(alpha=0.3, gamma=0.9, epsilon=0.6)
    with pytest.raises(ValueError, match=name):
        run_reference(GridWorldParams(), 2, agent_ss=a, env_ss=e, **{**base, **kw})


def test_bad_episode_counts():
    with pytest.raises(ValueError, match="n_episodes"):
        run_gridworld(GridWorldParams(), 0, seed=0, n_runs=1)
    with pytest.raises(ValueError, match="n_runs"):
        run_gridworld(GridWorldParams(), 3, seed=0, n_runs=0)
    with pytest.raises(ValueError, match="snapshot_every"):
        run_gridworld(GridWorldParams(), 3, seed=0, n_runs=1, snapshot_every=0)
