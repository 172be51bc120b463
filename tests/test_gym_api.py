"""Gymnasium conventions: registration, rgb_array rendering, pickling, vector envs, wrappers."""

import copy
import functools
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import visrl  # noqa: F401  (registers the environments)
from visrl.envs import ENVS, register_envs
from visrl.room.env import RoomEnv

SMALL = {"width": 80, "height": 60}  # observation camera: small, the tests only need it to run
RENDER = {"render_width": 64, "render_height": 48}  # frame (48, 64 + 48, 3)
FRAME_SHAPE = (48, 112, 3)
ACTIONS = [0, 0, 2, 0, 1, 1, 0, 0, 2, 2, 0, 0, 0, 1, 0, 2, 0, 0]  # primitive actions only: always available


def _step_all(env, actions):
    out = []
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append((tuple(obs.tolist()), r, term, trunc, info["x"], info["y"], info["heading"], info["goals_visited"]))
        if term or trunc:
            break
    return out


# ---------------------------------------------------------------- registration


def test_ids_registered_on_import():
    for env_id in ENVS:
        assert env_id in gym.registry
    register_envs()  # registering again is a no-op
    assert gym.registry["visrl/Room-v0"].entry_point == "visrl.room.env:RoomEnv"
    assert gym.registry["visrl/GridWorld-v0"].entry_point == "visrl.gridworld.world:GridWorldEnv"


def test_make_room_two_goal():
    env = gym.make("visrl/Room-v0", task="two_goal", **SMALL)
    assert isinstance(env.unwrapped, RoomEnv)
    assert env.unwrapped.task.name == "two_goal"
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert env.step(0)[0].shape == (6,)
    env.close()


def test_make_with_module_prefix_and_gridworld():
    # "module:id" imports the module first: works without an explicit import visrl
    env = gym.make("visrl:visrl/Room-v0", task="corridor", **SMALL)
    assert env.unwrapped.task.name == "corridor"
    env.close()
    grid = gym.make("visrl/GridWorld-v0")
    obs, _ = grid.reset(seed=0)
    assert grid.observation_space.contains(obs)


def test_render_metadata_and_bad_mode():
    assert RoomEnv.metadata["render_modes"] == ["rgb_array"]
    assert RoomEnv.metadata["render_fps"] > 0
    with pytest.raises(ValueError, match="render_mode"):
        RoomEnv(render_mode="human", **SMALL)


# ---------------------------------------------------------------- rendering


def test_render_rgb_array_frames():
    env = RoomEnv(task="two_goal", render_mode="rgb_array", **SMALL, **RENDER)
    with pytest.raises(RuntimeError, match="reset"):
        env.render()
    env.reset(seed=0)
    first = env.render()
    assert first.dtype == np.uint8 and first.shape == FRAME_SHAPE
    env.step(2)
    env.step(2)
    turned = env.render()
    assert turned.shape == FRAME_SHAPE and not np.array_equal(first, turned)
    env.close()
    assert RoomEnv(**SMALL).reset(seed=0) and RoomEnv(**SMALL).render() is None  # no render_mode: None


def test_render_collection_wrapper():
    env = gym.wrappers.RenderCollection(
        gym.make("visrl/Room-v0", task="one_goal", render_mode="rgb_array", **SMALL, **RENDER)
    )
    env.reset(seed=1)
    n = 0
    for a in ACTIONS[:5]:
        _, _, term, trunc, _ = env.step(a)
        n += 1
        if term or trunc:
            break
    frames = env.render()
    assert len(frames) == n + 1  # the reset frame and one per step
    assert all(f.shape == FRAME_SHAPE and f.dtype == np.uint8 for f in frames)
    env.close()


# ---------------------------------------------------------------- env checker


@pytest.mark.parametrize("render_mode", [None, "rgb_array"])
def test_check_env(render_mode):
    env = RoomEnv(task="two_goal", actions="extended", render_mode=render_mode, **SMALL, **RENDER)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "no spec" (alternative render modes) is a note, not a failure
        check_env(env.unwrapped)
    env.close()


def test_check_env_through_make():
    env = gym.make("visrl/Room-v0", task="one_goal", render_mode="rgb_array", **SMALL, **RENDER)
    check_env(env.unwrapped)
    env.close()


# ---------------------------------------------------------------- pickling


@pytest.mark.parametrize("camera", ["raycast", "pybullet"])
def test_pickle_round_trip_continues_the_episode(camera):
    size = {"width": 48, "height": 36} if camera == "pybullet" else SMALL
    kw = {"task": "two_goal", "start": "random", "camera": camera, **size}
    env = RoomEnv(**kw)
    env.reset(seed=7)
    _step_all(env, ACTIONS[:4])
    env.action_space.seed(3)
    clone = pickle.loads(pickle.dumps(env))
    assert clone.model is not env.model and clone.model.camera is not env.model.camera
    assert _step_all(clone, ACTIONS) == _step_all(env, ACTIONS)
    # the generators travel too: the next random start and the action samples agree
    assert np.array_equal(clone.reset()[0], env.reset()[0])
    assert clone.reset()[1]["x"] == env.reset()[1]["x"]
    assert [clone.action_space.sample() for _ in range(10)] == [env.action_space.sample() for _ in range(10)]
    env.close()
    clone.close()


def test_pickled_fresh_env_gives_same_observations_for_same_seed():
    env = RoomEnv(task="corridor", start="random", **SMALL)
    clone = pickle.loads(pickle.dumps(env))
    assert np.array_equal(env.reset(seed=5)[0], clone.reset(seed=5)[0])
    assert _step_all(env, ACTIONS) == _step_all(clone, ACTIONS)


def test_deepcopy_and_sampling_stays_legal():
    env = RoomEnv(task="one_goal", actions="extended", **SMALL)
    env.reset(seed=0)
    twin = copy.deepcopy(env)
    assert twin.action_space._env() is twin  # bound to its own env, not to the original
    for _ in range(30):
        a = twin.action_space.sample()
        assert twin.available_actions()[a] == 1
        _, _, term, trunc, _ = twin.step(a)
        if term or trunc:
            break


def test_render_camera_is_rebuilt_after_pickling():
    env = RoomEnv(task="one_goal", render_mode="rgb_array", **SMALL, **RENDER)
    env.reset(seed=0)
    env.step(0)
    frame = env.render()
    clone = pickle.loads(pickle.dumps(env))
    assert np.array_equal(clone.render(), frame)
    env.close()
    clone.close()


# ---------------------------------------------------------------- vector envs


def _single_rollouts(seeds, actions, **kw):
    """What a vector env must produce: each env alone, with the vector env's next-step autoreset."""
    out = []
    for seed in seeds:
        env = RoomEnv(**kw)
        obs, info = env.reset(seed=seed)
        rows = [(obs, 0.0, False, False, info["x"], info["y"])]
        done = False
        for a in actions:
            if done:  # autoreset: this step only resets (reward 0, not done)
                obs, info = env.reset()
                r, term, trunc = 0.0, False, False
            else:
                obs, r, term, trunc, info = env.step(a)
            rows.append((obs, r, term, trunc, info["x"], info["y"]))
            done = term or trunc
        out.append(rows)
        env.close()
    return out


@pytest.mark.parametrize("kind", ["sync", "async"])
def test_vector_env_matches_single_envs(kind):
    kw = {"task": "two_goal", "start": "random", "max_steps": 12, **SMALL}  # short limit: the autoreset happens too
    seeds = [11, 12]
    expected = _single_rollouts(seeds, ACTIONS, **kw)
    cls = gym.vector.SyncVectorEnv if kind == "sync" else gym.vector.AsyncVectorEnv
    venv = cls([functools.partial(RoomEnv, **kw) for _ in seeds])
    try:
        obs, info = venv.reset(seed=seeds)
        got = [[(obs[i], 0.0, False, False, info["x"][i], info["y"][i])] for i in range(2)]
        for a in ACTIONS:
            obs, r, term, trunc, info = venv.step(np.array([a, a]))
            for i in range(2):
                got[i].append((obs[i], float(r[i]), bool(term[i]), bool(trunc[i]), info["x"][i], info["y"][i]))
    finally:
        venv.close()
    for i in range(2):
        for e, g in zip(expected[i], got[i], strict=True):
            assert np.array_equal(e[0], g[0]) and e[1:4] == g[1:4] and e[4:] == pytest.approx(g[4:])
    assert any(row[3] for row in expected[0])  # the step limit was reached inside the test


def test_async_vector_env_of_pickled_envs_with_pybullet_camera():
    env = RoomEnv(task="one_goal", camera="pybullet", width=48, height=36)
    blob = pickle.dumps(env)
    venv = gym.vector.AsyncVectorEnv([functools.partial(pickle.loads, blob)] * 2)
    try:
        obs, _ = venv.reset(seed=[0, 0])
        assert np.array_equal(obs[0], obs[1])
        obs, r, *_ = venv.step(np.array([2, 2]))
        single = RoomEnv(task="one_goal", camera="pybullet", width=48, height=36)
        single.reset(seed=0)
        o, r1, *_ = single.step(2)
        assert np.array_equal(obs[0], o) and r[0] == r1
        single.close()
    finally:
        venv.close()
