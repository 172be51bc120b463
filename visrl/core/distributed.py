"""Sweeps on a Dask cluster: the client, chunked runs, and the ``dask.*`` bench.

The room and gridworld ``run_conditions`` cut their runs into chunks (one condition x a range
of run indices). Run ``i`` of a condition always draws from
``run_seed_sequences(seed, n_runs, seed_key)[i]`` and runs do not interact, so a chunk computes
exactly the numbers the same runs get in one in-process batch: the gathered frames are
bit-identical whatever the chunk size or the number of workers.

- :func:`get_client`: the client to use when a caller passes none. ``address`` (or the
  environment variable ``VISRL_DASK_SCHEDULER``) is a scheduler address such as
  ``tcp://10.0.0.5:8786``; ``"local"`` starts a ``LocalCluster`` with one single-threaded worker
  process per core and prints its dashboard address. Unset or empty: None, i.e. in-process
  (no cluster is ever started unless asked). An unreachable scheduler raises a ``ValueError``
  naming the address within a few seconds.
- :func:`map_chunks`: run a pure, importable function over chunk arguments, in-process or on
  the client (``retries=2``: a chunk whose worker died is recomputed), with a progress bar;
  results are returned in chunk order only once every chunk is done (nothing half-assembled).
- :func:`run_chunks_of`: the canonical chunks of ``n_runs`` runs.
- :func:`bench`: ``dask.speedup_2_workers`` on a fixed room workload.

dask is imported inside the functions that need it (a heavy optional import: the
in-process path never loads it).
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Callable, Sequence

from visrl.core.progress import progress_bar
from visrl.core.validation import check_int

#: environment variable read by :func:`get_client` (papermill and batch runs set it)
SCHEDULER_ENV = "VISRL_DASK_SCHEDULER"
#: retries of a failed chunk (a lost worker, an exception)
RETRIES = 2
_CLIENTS: dict = {}


def get_client(address: str | None = None, timeout: str = "5s"):
    """The ``dask.distributed.Client`` for ``address`` (default: ``$VISRL_DASK_SCHEDULER``), or None.

    One client per address per process is kept and reused. ``"local"``: a ``LocalCluster``
    (processes, one thread each, ``os.cpu_count()`` workers), its dashboard printed on stderr.
    """
    if address is None:
        address = os.environ.get(SCHEDULER_ENV, "")
    address = str(address).strip()
    if not address:
        return None
    client = _CLIENTS.get(address)
    if client is not None and client.status == "running":
        return client
    from distributed import Client, LocalCluster  # deferred: heavy optional import

    if address == "local":
        cluster = LocalCluster(n_workers=os.cpu_count() or 1, threads_per_worker=1, processes=True)
        client = Client(cluster)
        print(
            f"visrl: Dask LocalCluster with {len(cluster.workers)} workers, dashboard {client.dashboard_link}",
            file=sys.stderr,
        )
    else:
        try:
            client = Client(address, timeout=timeout)
        except (OSError, TimeoutError) as exc:
            raise ValueError(
                f"Dask scheduler {address!r} is unreachable (waited {timeout}): {exc}. Check the address "
                f"(argument or ${SCHEDULER_ENV}), or unset it to run in-process."
            ) from None
    _CLIENTS[address] = client
    return client


def resolve_client(client):
    """``client`` if given, else :func:`get_client` (the environment's scheduler, or None)."""
    return client if client is not None else get_client()


def check_sweep(n_runs: int, seed: int, chunk_runs: int | None = None) -> int:
    """Check a sweep's ``n_runs`` (>= 1), ``seed`` (>= 0) and ``chunk_runs`` (None or >= 1); return ``n_runs``.

    The arguments shared by :func:`visrl.gridworld.engine.run_conditions`,
    :func:`visrl.analysis.experiments.run_conditions` and :func:`visrl.room.engine.train`.
    """
    n_runs = check_int("n_runs", n_runs, min_value=1)
    check_int("seed", seed, min_value=0)
    if chunk_runs is not None:
        check_int("chunk_runs", chunk_runs, min_value=1)
    return n_runs


def run_chunks_of(n_runs: int, chunk_runs: int | None, n_conditions: int = 1, n_workers: int = 1) -> list[range]:
    """Run-index ranges of one condition: ``chunk_runs`` runs each (the last may be shorter).

    ``chunk_runs=None``: about four chunks per worker over the whole sweep, at most ``n_runs``.
    """
    check_int("n_runs", n_runs, min_value=1)
    if chunk_runs is None:
        chunk_runs = max(1, min(n_runs, math.ceil(n_runs * n_conditions / (4 * max(n_workers, 1)))))
    check_int("chunk_runs", chunk_runs, min_value=1)
    return [range(lo, min(lo + chunk_runs, n_runs)) for lo in range(0, n_runs, chunk_runs)]


def n_workers(client) -> int:
    """Workers of the client's cluster (1 without a client)."""
    if client is None:
        return 1
    return max(1, len(client.scheduler_info().get("workers", {})))


def map_chunks(
    fn: Callable,
    chunks: Sequence[tuple],
    *,
    client=None,
    desc: str = "",
    units: Sequence[int] | None = None,
    unit: str = "runs",
    steps_of: Callable | None = None,
) -> list:
    """``[fn(*args) for args in chunks]``, in-process or on ``client``, with a progress bar.

    ``fn`` must be a module-level function (workers import it). The bar counts ``units[i]``
    (e.g. runs) per finished chunk and shows agent-steps/s from ``steps_of(result)``. On a
    client each chunk is submitted with ``retries=2``; the first chunk that still fails cancels
    the others and raises. Results come back in chunk order.
    """
    units = list(units) if units is not None else [1] * len(chunks)
    t0 = time.perf_counter()
    done_steps = 0
    results: list = [None] * len(chunks)
    with progress_bar(sum(units), desc, unit) as bar:

        def tick(i, res):
            nonlocal done_steps
            bar.update(units[i])
            if steps_of is not None:
                done_steps += int(steps_of(res))
                bar.set_postfix(
                    {"agent-steps/s": f"{done_steps / max(time.perf_counter() - t0, 1e-9):,.0f}"}, refresh=False
                )

        if client is None:
            for i, args in enumerate(chunks):
                results[i] = fn(*args)
                tick(i, results[i])
            return results
        from distributed import as_completed  # deferred: heavy optional import

        futures = [client.submit(fn, *args, retries=RETRIES, pure=False) for args in chunks]
        index = {f.key: i for i, f in enumerate(futures)}
        try:
            for fut, res in as_completed(futures, with_results=True):
                results[index[fut.key]] = res
                tick(index[fut.key], res)
        except BaseException:
            client.cancel(futures)
            raise
    return results


#: the ``dask.*`` bench workload: (runs, episodes) of two goals, random starts, extended actions
#: (full: ~10M agent steps, ~10 CPU s in-process, so ~5 s per worker; quick: ~1.5 CPU s)
BENCH_WORKLOAD = {True: (80, 250), False: (300, 500)}


def bench(quick: bool) -> dict[str, float]:
    """``dask.*`` for ``python -m visrl.bench``: a fixed room workload in-process and on a
    ``LocalCluster`` of 2 single-threaded worker processes (cluster start-up, worker imports and
    the numba kernel load excluded: every worker runs :func:`_warm_worker` before the clock starts).

    Workload (:data:`BENCH_WORKLOAD`): two goals, random starts, extended actions, ray-cast camera
    800 x 600, 300 runs (quick: 80) of the 500-episode schedule (quick: its first 250 episodes),
    in two chunks of half the runs. It is sized so that a worker computes for several CPU
    seconds (full ~5 s) against a fixed cost of well under a second (scheduling, pickling the
    frames back). ``dask.speedup_2_workers`` = in-process seconds / cluster seconds (full mode:
    best of two alternating rounds). The CPU seconds say whether the cores were free:
    ``dask.cpu_seconds_in_process`` (this process) and ``dask.cpu_seconds_2_workers`` (the
    workers' processes, summed); ``dask.speedup_idle_estimate`` = in-process CPU / the busier
    worker's CPU is the speedup two idle cores would give; ``dask.load_average_1min`` says how
    busy the machine was. (Linux's autogroup scheduler shares the CPU between sessions, not
    processes: on a machine busy with other sessions the two workers, started from this
    session, get together about one session's share, and the wall ratio drops towards 1.)
    """
    from distributed import Client, LocalCluster  # deferred: heavy optional import

    # function-level: visrl.analysis.experiments imports this module (a real cycle); the bench only
    from visrl.analysis.experiments import run_conditions
    from visrl.room.engine import RoomCondition

    n_runs, n_ep = BENCH_WORKLOAD[bool(quick)]
    cond = RoomCondition(task="two_goal", actions="extended", start="random", n_episodes=n_ep)
    rounds = []
    with (
        LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster,
        Client(cluster) as client,
    ):
        client.run(_warm_worker)
        for _ in range(1 if quick else 2):  # alternate, keep the best of each: the machines are shared
            _warm_worker()
            t0, c0 = time.perf_counter(), time.process_time()
            ref = run_conditions(cond, n_runs, 0)
            t_in, c_in = time.perf_counter() - t0, time.process_time() - c0
            client.run(_warm_worker)
            w0 = client.run(time.process_time)
            t0 = time.perf_counter()
            res = run_conditions(cond, n_runs, 0, client=client, chunk_runs=n_runs // 2)
            t_dask = time.perf_counter() - t0
            w1 = client.run(time.process_time)
            per_worker = [w1[w] - w0[w] for w in w0]
            rounds.append((t_in, c_in, t_dask, per_worker))
    best_in = min(rounds, key=lambda r: r[0])
    best_dask = min(rounds, key=lambda r: r[2])
    return {
        "dask.seconds_in_process": best_in[0],
        "dask.seconds_2_workers": best_dask[2],
        "dask.speedup_2_workers": best_in[0] / best_dask[2],
        "dask.cpu_seconds_in_process": best_in[1],
        "dask.cpu_seconds_2_workers": float(sum(best_dask[3])),
        "dask.speedup_idle_estimate": best_in[1] / max(max(best_dask[3]), 1e-9),
        "dask.agent_steps": float(ref.agent_steps),
        "dask.frames_identical": float(res.frame.equals(ref.frame)),
        "dask.load_average_1min": os.getloadavg()[0],
    }


def _warm_worker() -> None:
    """Import and exercise the room engine once (imports, compiled kernels; not timed by the
    bench), then empty the camera memo so the timed run starts cold."""
    # function-level: visrl.room.engine imports this module (check_sweep): a real cycle
    from visrl.room.engine import RoomCondition, clear_counts_caches, train

    train(RoomCondition(task="two_goal", actions="extended", start="random", n_episodes=1, max_steps=20), 1, 0)
    clear_counts_caches()
