"""Dask sweeps: bit-identical to the in-process run at any chunk size; clear errors; lost workers."""

import os
import sys

import distributed
import numpy as np
import pandas as pd
import pytest

from visrl.analysis import cluster
from visrl.analysis.cluster import NO_DASHBOARD, SCHEDULER_ENV, get_client, map_chunks, run_chunks_of
from visrl.analysis.experiments import run_conditions as room_run_conditions
from visrl.gridworld.engine import Condition
from visrl.gridworld.engine import run_conditions as grid_run_conditions
from visrl.gridworld.world import GridWorldParams
from visrl.room.engine import RoomCondition

W, H = 120, 90


@pytest.fixture(scope="module")
def client():
    import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # workers cannot import this test module
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1, **NO_DASHBOARD) as cluster:
        with distributed.Client(cluster) as c:
            yield c


def test_chunks_of_runs():
    assert run_chunks_of(5, 2) == [range(0, 2), range(2, 4), range(4, 5)]
    assert run_chunks_of(3, None) == [range(0, 1), range(1, 2), range(2, 3)]
    assert run_chunks_of(40, None, n_conditions=1, n_workers=2) == [range(i, i + 5) for i in range(0, 40, 5)]
    with pytest.raises(ValueError, match="chunk_runs"):
        run_chunks_of(3, 0)


def test_room_sweep_on_cluster_is_bit_identical(client):
    grid = [
        RoomCondition(
            task="one_goal", actions="extended", start="random", n_episodes=3, epsilon_every=1, max_steps=150
        ),
        RoomCondition(
            task="two_goal",
            actions="primitive",
            start="fixed",
            n_episodes=2,
            epsilon_every=1,
            max_steps=150,
            seed_key=5,
        ),
    ]
    kw = dict(width=W, height=H, return_q=True, record_runs=(1,), record_episodes=(0,))
    ref = room_run_conditions(grid, 4, 2, **kw)
    for chunk in (1, 3):
        got = room_run_conditions(grid, 4, 2, client=client, chunk_runs=chunk, **kw)
        pd.testing.assert_frame_equal(got.frame, ref.frame, check_exact=True)
        pd.testing.assert_frame_equal(got.trajectories, ref.trajectories, check_exact=True)
        for i in ref.q:
            np.testing.assert_array_equal(got.q[i], ref.q[i])
        assert got.agent_steps == ref.agent_steps


def test_gridworld_sweep_on_cluster_is_bit_identical(client):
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
    kw = dict(snapshot_every=2, count_undo=True)
    ref = grid_run_conditions(conds, 3, 4, **kw)
    for chunk in (1, 2):
        got = grid_run_conditions(conds, 3, 4, client=client, chunk_runs=chunk, **kw)
        pd.testing.assert_frame_equal(got.frame, ref.frame, check_exact=True)
        for name in ("Q", "seen", "snapshots", "snapshot_seen", "world_of_run", "state_offset"):
            np.testing.assert_array_equal(getattr(got, name), getattr(ref, name))
        np.testing.assert_array_equal(got.q_table(got.runs_of("one")[2]), ref.q_table(ref.runs_of("one")[2]))


def _die_once(marker: str, value: int) -> int:
    """Kill the worker process the first time (a lost worker), answer the second time."""
    if not os.path.exists(marker):
        open(marker, "w").close()
        os._exit(1)
    return value * 2


def test_lost_worker_chunk_is_rerun(client, tmp_path):
    # a chunk is an argument tuple or a dict of keyword arguments
    out = map_chunks(_die_once, [(str(tmp_path / "a"), 1), {"marker": str(tmp_path / "b"), "value": 2}], client=client)
    assert out == [2, 4]


def test_unreachable_scheduler_errors_fast_naming_it(monkeypatch):
    monkeypatch.delenv(SCHEDULER_ENV, raising=False)
    assert get_client() is None  # default: in-process, no cluster
    # a closed local port refuses at once; Dask retries until the timeout, so the test uses the
    # shortest one that still names it (the default 5 s would only make the test wait)
    with pytest.raises(ValueError, match=r"tcp://127.0.0.1:9.*waited 0.2s"):
        get_client("tcp://127.0.0.1:9", timeout="0.2s")
    # the sweep's own lookup (resolve_client -> get_client with the default timeout), shortened
    monkeypatch.setattr(cluster, "get_client", lambda address=None: get_client(address, timeout="0.2s"))
    monkeypatch.setenv(SCHEDULER_ENV, "tcp://127.0.0.1:9")
    with pytest.raises(ValueError, match=SCHEDULER_ENV):
        room_run_conditions(RoomCondition(n_episodes=1, max_steps=5), 1, 0, width=W, height=H)
