"""Gridworld speed: the compiled batched engine against the pure-Python reference, in one run.

Workload (issue 11): 9 x 9, two goals, vis0 vision states, fixed start, epsilon 0.6, alpha 0.3,
gamma 0.95; full: 50 runs x 500 episodes, quick: 20 x 100. The reference trains the first few of the
same runs (its speed per step does not depend on how many follow) and must reproduce them exactly.
Keys: ``gridworld.batched_steps_per_s`` (compile and cache load kept out), ``reference_steps_per_s``,
``ratio``, ``reference_identical`` (1 when the reference's runs equal the engine's), ``first_call_s``
(this process' first engine call: numba's cache load, or a compile when it is empty) and ``compile_s``
(a cold compile in a fresh process with an empty cache: what the very first run on a machine pays;
``smoke``: the same fresh process with this process' cache, a load).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

from visrl.core.seeding import run_seed_sequences, split_run_seed
from visrl.gridworld.engine import Condition, run_conditions
from visrl.gridworld.reference import run_reference
from visrl.gridworld.world import GridWorldParams

# one grid cell per vision cell: the workload of the earlier rounds, so their figures stay comparable
BENCH_PARAMS = GridWorldParams(size=9, task="two_goal", layout="vis0", state="vision", vision_cell="grid_cell")
HYPER = {"alpha": 0.3, "gamma": 0.95, "epsilon": 0.6}


def first_call_seconds() -> float:
    """Seconds of a tiny first engine call (compile or cache load, plus a negligible run)."""
    t0 = time.perf_counter()
    run_conditions([Condition("bench", BENCH_PARAMS, n_episodes=1, **HYPER)], 1, 0)
    return time.perf_counter() - t0


def cold_compile_seconds(empty_cache: bool = True) -> float:
    """``first_call_seconds`` in a fresh interpreter whose numba cache directory is empty."""
    code = "from visrl.gridworld.bench import first_call_seconds; print(first_call_seconds())"
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache} if empty_cache else None
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def bench(quick: bool, smoke: bool = False) -> dict[str, float]:
    n_runs, n_episodes = (2, 3) if smoke else (20, 100) if quick else (50, 500)
    compile_s = cold_compile_seconds(empty_cache=not smoke)
    first_s = first_call_seconds()
    t0 = time.perf_counter()
    res = run_conditions([Condition("bench", BENCH_PARAMS, n_episodes=n_episodes, **HYPER)], n_runs, 2024)
    t_batch = time.perf_counter() - t0
    batched_steps = int(res.frame["steps"].sum())

    ref_runs = 1 if smoke else 2 if quick else 5
    t0 = time.perf_counter()
    ref_steps, identical = 0, True
    for i, ss in enumerate(run_seed_sequences(2024, n_runs)[:ref_runs]):
        agent_ss, env_ss = split_run_seed(ss)
        rr = run_reference(BENCH_PARAMS, n_episodes, agent_ss=agent_ss, env_ss=env_ss, **HYPER)
        ref_steps += sum(rr.steps)
        identical &= res.frame.loc[res.frame["run"] == i, "steps"].tolist() == rr.steps
    t_ref = time.perf_counter() - t0
    batched = batched_steps / t_batch
    reference = ref_steps / t_ref
    return {
        "gridworld.batched_steps_per_s": batched,
        "gridworld.reference_steps_per_s": reference,
        "gridworld.ratio": batched / reference,
        "gridworld.reference_identical": float(identical),
        "gridworld.first_call_s": first_s,
        "gridworld.compile_s": compile_s,
    }
