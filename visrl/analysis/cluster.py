"""Runs beyond one machine: "train these runs" mapped over a Dask client.

A sweep cuts its runs into chunks of ``run_ids``; run ``i`` draws from its own seed streams, so the results are
bit-identical whatever the chunking, and the engines know nothing of this module. ``$VISRL_DASK_SCHEDULER`` is a
scheduler address or ``"local"`` (a ``LocalCluster``); unset: in-process."""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Sequence

from visrl.core.progress import progress_bar
from visrl.core.validation import check_int

#: environment variable read by :func:`get_client` (the batch sets it for the notebooks' kernels)
SCHEDULER_ENV = "VISRL_DASK_SCHEDULER"
#: retries of a failed chunk (a lost worker, an exception)
RETRIES = 2
_CLIENTS: dict = {}
#: the bench's and tests' LocalClusters: no dashboard, a free HTTP port (the scheduler binds 8787 even without one)
NO_DASHBOARD = {"dashboard_address": ":0", "scheduler_kwargs": {"dashboard": False}}


def get_client(address: str | None = None, timeout: str = "5s"):
    """The client for ``address`` (default ``$VISRL_DASK_SCHEDULER``; one per address per process) or None."""
    address = str(os.environ.get(SCHEDULER_ENV, "") if address is None else address).strip()
    if not address:
        return None
    if (client := _CLIENTS.get(address)) is not None and client.status == "running":
        return client
    from distributed import Client  # deferred: heavy optional import

    if address == "local":
        client = Client(local_cluster())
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


def local_cluster():
    from distributed import LocalCluster  # deferred: heavy optional import

    cluster = LocalCluster(n_workers=os.cpu_count() or 1, threads_per_worker=1, processes=True)
    where = f"scheduler {cluster.scheduler_address}, dashboard {cluster.dashboard_link}"
    print(f"Dask LocalCluster: {len(cluster.workers)} workers, {where}", flush=True)
    return cluster


def resolve_client(client):
    return client if client is not None else get_client()


def n_workers(client) -> int:
    return 1 if client is None else max(1, len(client.scheduler_info().get("workers", {})))


def run_chunks_of(n_runs: int, chunk_runs: int | None, n_conditions: int = 1, n_workers: int = 1) -> list[range]:
    """Run ids in chunks of ``chunk_runs`` (None: about four chunks per worker over the sweep)."""
    check_int("n_runs", n_runs, min_value=1)
    if chunk_runs is None:
        chunk_runs = max(1, min(n_runs, math.ceil(n_runs * n_conditions / (4 * max(n_workers, 1)))))
    check_int("chunk_runs", chunk_runs, min_value=1)
    return [range(lo, min(lo + chunk_runs, n_runs)) for lo in range(0, n_runs, chunk_runs)]


def map_chunks(
    fn: Callable,
    chunks: Sequence[tuple | dict],
    *,
    client=None,
    desc: str = "",
    units: Sequence[int] | None = None,
    unit: str = "runs",
    steps_of: Callable | None = None,
) -> list:
    """``fn(*args)`` (``fn(**args)`` for a dict) per chunk, in order, in-process or on ``client`` (a dead worker's chunk
    retried ``RETRIES`` times; a chunk that still fails cancels the rest and raises), with a progress bar."""
    units = list(units) if units is not None else [1] * len(chunks)
    calls = [((), args) if isinstance(args, dict) else (tuple(args), {}) for args in chunks]  # (args, kwargs)
    t0 = time.perf_counter()
    done_steps = 0
    results: list = [None] * len(chunks)
    with progress_bar(sum(units), desc, unit) as bar:

        def tick(i, res):
            nonlocal done_steps
            results[i] = res
            bar.update(units[i])
            if steps_of is not None:
                done_steps += int(steps_of(res))
                rate = done_steps / max(time.perf_counter() - t0, 1e-9)
                bar.set_postfix({"agent-steps/s": f"{rate:,.0f}"}, refresh=False)

        if client is None:
            for i, (args, kwargs) in enumerate(calls):
                tick(i, fn(*args, **kwargs))
            return results
        from distributed import as_completed  # deferred: heavy optional import

        futures = [client.submit(fn, *args, **kwargs, retries=RETRIES, pure=False) for args, kwargs in calls]
        index = {f.key: i for i, f in enumerate(futures)}
        try:
            for fut, res in as_completed(futures, with_results=True):
                tick(index[fut.key], res)
        except BaseException:
            client.cancel(futures)
            raise
    return results
