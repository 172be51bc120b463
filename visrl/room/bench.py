"""Room training speed: the ``room.*`` keys of ``python -m visrl.bench``.

Workload: two goals, random starts, extended actions, 50 runs, ray-cast camera at 800 x 600,
the first 5 (quick) or 30 episodes (full: the shortest of three trainings). Keys:
``room.agent_steps_per_s`` of a ``train`` call on its default ``room.threads`` (numba's thread count: the
usable cores) and ``room.one_thread_agent_steps_per_s`` (``threads=1``; both also per CPU second of this process:
the machines are shared), ``room.thread_speedup`` = their ratio,
``room.compile_seconds`` (the first tiny training: compiles the loop or loads it from numba's
disk cache, kept out of every rate),
``room.reference_steps_per_s`` (the same condition stepped through :class:`visrl.room.env.RoomEnv`
with a dict Q-table) and ``room.ratio`` = compiled / reference, the ``room.two_core_*`` keys of
:func:`two_core_speedup`, ``room.table_*_estimate`` (the 02 table's ~13M agent steps at those
rates); full mode also trains the whole table (8 conditions x 50 runs): ``room.table_*``
seconds, agent steps, ``room.table_agent_steps_per_s`` and peak resident memory.
"""

from __future__ import annotations

import os
import resource
import time
from concurrent.futures import ProcessPoolExecutor

import numba
import numpy as np

from visrl.room.engine import RoomCondition, clear_counts_caches, train
from visrl.room.env import RoomEnv

#: agent steps of the notebook-02 table (two tasks x four conditions x 50 runs); thesis §2
TABLE_AGENT_STEPS = 13_000_000


def _bench_condition(n_episodes: int) -> RoomCondition:
    """The first ``n_episodes`` of the 500-episode schedule (epsilon 0.6: the table's start)."""
    return RoomCondition(task="two_goal", actions="extended", start="random", n_episodes=n_episodes, epsilon_every=50)


def _bench_grid(**kw) -> list[RoomCondition]:
    return [  # Table 1: both tasks x fixed/random starts x primitive/extended actions
        RoomCondition(task=t, start=s, actions=a, **kw)
        for t in ("one_goal", "two_goal")
        for s in ("fixed", "random")
        for a in ("primitive", "extended")
    ]


def _train_job(args) -> tuple[int, float]:
    cond, n_runs, seed = args
    cpu0 = time.process_time()
    steps = train(cond, n_runs, seed, threads=1).agent_steps  # the pool's processes are the cores
    return steps, time.process_time() - cpu0


def _warm_worker() -> None:  # load the compiled loop (numba's disk cache) before any timed job
    train(_bench_condition(1), 1, 0)


#: runs of Table 1's grid per two-core bench job (full: ~4.9M agent steps, ~5 CPU s; quick ~1M)
TWO_CORE_RUNS = {True: 5, False: 30}


def _reference_steps_per_s(c: RoomCondition, n_runs: int) -> float:
    """The straightforward implementation the compiled loop is compared with: :class:`RoomEnv`
    stepped with a dict Q-table (epsilon-greedy over the available actions, state-mask max)."""
    eps = c.epsilons()
    steps = 0
    t0 = time.perf_counter()
    for run in range(n_runs):
        env = RoomEnv(c.task, c.actions, c.start, max_steps=c.max_steps)
        rng = np.random.default_rng(run)
        q: dict[int, np.ndarray] = {}
        env.reset(seed=run)
        for e in range(c.n_episodes):
            _, info = env.reset()
            done = False
            while not done:
                s, m = info["state_index"], info["action_mask"].astype(bool)
                if info["option_active"]:
                    a = 3
                elif s in q and rng.random() < eps[e]:
                    a = int(np.argmax(np.where(m, q[s][: m.size], -np.inf)))
                else:
                    a = int(rng.choice(np.flatnonzero(m)))
                _, r, term, trunc, info = env.step(a)
                s2 = info["state_index"]
                row = q.setdefault(s, np.zeros(4))
                nxt = q.get(s2, np.zeros(4))[: env.n_actions]
                boot = 0.0 if term else float(np.max(np.where(env.state_mask, nxt, -np.inf)))
                row[a] += c.alpha * (r + c.gamma * boot - row[a])
                steps += 1
                done = term or trunc
        env.close()
    return steps / (time.perf_counter() - t0)


def two_core_speedup(quick: bool, smoke: bool = False) -> dict[str, float]:
    """``room.two_core_*``: two jobs of Table 1's grid (several CPU seconds each) one after the
    other in this process, then in a 2-process pool (each worker loads the kernel before the clock).

    On a machine busy with other sessions the wall ratio stays near 1 whatever the code does:
    Linux's autogroup scheduler (``/proc/sys/kernel/sched_autogroup_enabled``) shares the CPU
    fairly between sessions, not processes, so the pool's two workers (in this session) get
    together about the share one process gets. The CPU seconds show it (pool CPU / wall about
    that of the serial run); ``room.two_core_speedup_idle_estimate`` is the ratio two idle
    cores give."""
    out: dict[str, float] = {}
    grid = _bench_grid(n_episodes=2) if smoke else _bench_grid()  # smoke: 2 episodes of 1 run
    jobs = [(grid, 1 if smoke else TWO_CORE_RUNS[bool(quick)], seed) for seed in (0, 1)]
    with ProcessPoolExecutor(max_workers=2, initializer=_warm_worker) as pool:
        list(pool.map(time.sleep, [0.2] * 4))  # both workers started and initialised
        t1, cpu1 = time.perf_counter(), time.process_time()
        serial_steps = [_train_job(job)[0] for job in jobs]
        serial, serial_cpu = time.perf_counter() - t1, time.process_time() - cpu1
        t1 = time.perf_counter()
        par = list(pool.map(_train_job, jobs))
        parallel = time.perf_counter() - t1
    if [p[0] for p in par] != serial_steps:  # pragma: no cover - a determinism bug
        raise RuntimeError("two-core bench: the pool's jobs took other agent steps than the same jobs in-process")
    out["room.two_core_speedup"] = serial / parallel
    out["room.two_core_serial_seconds"] = serial
    out["room.two_core_parallel_seconds"] = parallel
    out["room.two_core_serial_cpu_seconds"] = serial_cpu
    out["room.two_core_parallel_cpu_seconds"] = float(sum(p[1] for p in par))
    out["room.two_core_agent_steps"] = float(sum(serial_steps))
    # what two idle cores would give: the serial CPU over the busier worker's CPU
    out["room.two_core_speedup_idle_estimate"] = serial_cpu / max(max(p[1] for p in par), 1e-9)
    out["room.two_core_load_average_1min"] = os.getloadavg()[0]
    return out


def bench(quick: bool, smoke: bool = False) -> dict[str, float]:
    """Room training throughput (the keys of the module docstring)."""
    t0 = time.perf_counter()
    train(_bench_condition(1), 1, 0)  # compile or load the loop kernel
    out = {"room.compile_seconds": time.perf_counter() - t0}
    n_ep = 1 if smoke else 5 if quick else 30
    cond = _bench_condition(n_ep)
    for key, threads in (("room.one_thread_", 1), ("room.", None)):
        best, best_cpu = np.inf, np.inf
        for _ in range(1 if quick or smoke else 3):  # the shortest of three (timeit's rule): a 0.2 s run varies by 20 %
            clear_counts_caches()  # a cold memo, as in a fresh process
            cpu0 = time.process_time()
            res = train(cond, 2 if smoke else 50, 0, threads=threads)
            best, best_cpu = min(best, res.seconds), min(best_cpu, time.process_time() - cpu0)
        out[f"{key}agent_steps_per_s"] = res.agent_steps / best
        out[f"{key}agent_steps_per_cpu_s"] = res.agent_steps / best_cpu
    out["room.threads"] = float(numba.config.NUMBA_NUM_THREADS)
    out["room.thread_speedup"] = out["room.agent_steps_per_s"] / out["room.one_thread_agent_steps_per_s"]
    out["room.bench_agent_steps"] = float(res.agent_steps)
    out["room.reference_steps_per_s"] = _reference_steps_per_s(
        _bench_condition(1 if smoke else 2 if quick else 5), 1 if quick or smoke else 2
    )
    out["room.ratio"] = out["room.agent_steps_per_s"] / out["room.reference_steps_per_s"]
    out.update(two_core_speedup(quick, smoke))
    out["room.table_seconds_estimate"] = TABLE_AGENT_STEPS / out["room.agent_steps_per_s"]
    out["room.table_cpu_seconds_estimate"] = TABLE_AGENT_STEPS / out["room.agent_steps_per_cpu_s"]
    if not quick:
        clear_counts_caches()
        t0, cpu0 = time.perf_counter(), time.process_time()
        table = train(_bench_grid(), 50, 0)
        out["room.table_seconds_measured"] = time.perf_counter() - t0
        out["room.table_cpu_seconds_measured"] = time.process_time() - cpu0
        out["room.table_agent_steps"] = float(table.agent_steps)
        out["room.table_agent_steps_per_s"] = table.agent_steps / out["room.table_seconds_measured"]
        out["room.table_peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return out
