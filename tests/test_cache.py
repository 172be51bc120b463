"""The experiment cache: portable entries (no pickle), keys that follow the libraries, damage never fatal."""

import pickle
import re
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from visrl.analysis import cache
from visrl.analysis.experiments import condition_grid, run_conditions

ROOT = Path(__file__).resolve().parents[1]
W, H = 160, 120


def _grid():
    return condition_grid(
        tasks=["one_goal"], starts=["random"], actions=["primitive", "extended"], n_episodes=3, max_steps=150
    )


@pytest.fixture
def no_pickle(monkeypatch):
    """Any use of pickle by our code fails the test. (numba's own on-disk cache of compiled
    kernels is pickled by numba: the engines are run once, so those kernels are loaded, first.)"""
    run_conditions(_grid(), 1, 0, width=W, height=H, cache=False)

    def refuse(*args, **kwargs):
        raise AssertionError("pickle used")

    for name in ("load", "loads", "dump", "dumps", "Unpickler", "Pickler"):
        monkeypatch.setattr(pickle, name, refuse)


def test_roundtrip_of_every_kind_of_value(tmp_path, no_pickle):
    frame = pd.DataFrame({"a": [1, 2], "b": ["x", "y"], "c": [0.5, np.nan], "d": pd.Categorical(["u", "v"])})
    value = {
        "frame": frame,
        "none": None,
        "n": np.int64(3),
        "x": 1.5,
        "s": "t",
        "lst": [1, [2, 3]],
        "q": {0: np.arange(6.0).reshape(2, 3), 5: np.zeros((1, 2), dtype=np.int8)},
        "snap": {1: {10: np.ones(3, dtype=bool)}},
    }
    path = cache.save(tmp_path / "e.zip", value)
    assert oct(path.stat().st_mode & 0o777) == "0o644"
    back = cache.load(path)
    pd.testing.assert_frame_equal(back["frame"], frame)
    assert back["none"] is None and back["n"] == 3 and back["lst"] == [1, [2, 3]]
    assert list(back["q"]) == [0, 5] and back["q"][5].dtype == np.int8
    np.testing.assert_array_equal(back["q"][0], value["q"][0])
    assert back["snap"][1][10].dtype == bool
    with pytest.raises(ValueError, match="Object arrays"):  # numpy's own refusal without pickle
        cache.save(tmp_path / "o.zip", {"a": np.array([object()])})
    assert not (tmp_path / "o.zip").exists() and not list(tmp_path.glob(".*tmp*"))


def test_run_conditions_uses_no_pickle(tmp_path, no_pickle):
    kw = dict(width=W, height=H, return_q=True, record_runs=[0], record_episodes=[2], cache=True, results_dir=tmp_path)
    a = run_conditions(_grid(), 2, 1, **kw)  # computed and stored
    b = run_conditions(_grid(), 2, 1, **kw)  # the same call again: loaded
    assert b.from_cache and not a.from_cache
    pd.testing.assert_frame_equal(a.frame, b.frame)
    pd.testing.assert_frame_equal(a.trajectories, b.trajectories)
    assert b.conditions == a.conditions and b.agent_steps == a.agent_steps
    np.testing.assert_array_equal(a.q[1], b.q[1])


def test_no_pickle_in_the_package():
    for path in (ROOT / "visrl").rglob("*.py"):
        assert not re.search(r"^\s*(import|from)\s+(c?pickle|dill|joblib)\b", path.read_text(), re.M), path


def test_damaged_entry_is_reported_recomputed_and_replaced(tmp_path):
    a = run_conditions(_grid(), 2, 1, width=W, height=H, cache=True, results_dir=tmp_path)
    (entry,) = tmp_path.glob("room_*.zip")
    for damage in (b"garbage", entry.read_bytes()[: entry.stat().st_size // 2]):
        entry.write_bytes(damage)
        with pytest.warns(UserWarning, match=rf"cache entry {entry.name} unreadable .*; recomputing it"):
            b = run_conditions(_grid(), 2, 1, width=W, height=H, cache=True, results_dir=tmp_path)
        assert not b.from_cache
        pd.testing.assert_frame_equal(a.frame, b.frame)
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # replaced: loads cleanly now
            assert run_conditions(_grid(), 2, 1, width=W, height=H, cache=True, results_dir=tmp_path).from_cache


def test_flipped_bytes_never_crash(tmp_path):
    path = cache.save(tmp_path / "e.zip", {"f": pd.DataFrame({"a": range(50)}), "a": np.arange(100)})
    data = bytearray(path.read_bytes())
    rng = np.random.default_rng(0)
    for _ in range(20):
        damaged = bytearray(data)
        for i in rng.integers(0, len(data), 5):
            damaged[i] ^= 0xFF
        path.write_bytes(bytes(damaged))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            value = cache.load(path)  # None (reported) or, if the flips hit padding, the value
        assert value is None or set(value) == {"f", "a"}


def test_version_change_gives_a_new_key(monkeypatch):
    params = {"a": 1}
    before = cache.cache_key(params)
    assert before == cache.cache_key({"a": 1}) and before != cache.cache_key({"a": 2})
    for lib in cache.VERSIONED:
        real = cache.library_versions

        def bumped(_lib=lib, _real=real):
            return {**_real(), _lib: "999.0"}

        monkeypatch.setattr(cache, "library_versions", bumped)
        assert cache.cache_key(params) != before, lib
        monkeypatch.setattr(cache, "library_versions", real)
    assert cache.cache_key(params) == before


def test_no_cache_env_and_clear(tmp_path, monkeypatch):
    monkeypatch.setenv(cache.ENV_DISABLE, "1")
    run_conditions(_grid(), 2, 1, width=W, height=H, cache=True, results_dir=tmp_path)
    assert not list(tmp_path.iterdir())  # nothing written
    monkeypatch.setenv(cache.ENV_DISABLE, "0")
    run_conditions(_grid(), 2, 1, width=W, height=H, cache=True, results_dir=tmp_path)
    (tmp_path / "room_old.pkl").write_bytes(b"x")
    (tmp_path / "keep.txt").write_text("not a cache entry")
    assert cache.clear(tmp_path) == 2
    assert [p.name for p in tmp_path.iterdir()] == ["keep.txt"]
