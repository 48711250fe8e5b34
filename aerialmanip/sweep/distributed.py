"""Sweeps on a Dask cluster (``distributed``, imported only here and only when asked).

The vehicles are cut into chunks; each chunk is one task, ``run_chunk(vehicles,
engine, threads) -> rows``, run by a worker with the same engine as in-process.  What
travels to a worker is the chunk's :class:`~aerialmanip.sweep.vehicle.Vehicle` list
(plain numbers and strings: each vehicle's scenario table, a changed URDF's text)
and the name of this function; back come the rows.  Workers need aerialmanip
installed (the same version); nothing else is shared: no files, no model objects.

A worker that dies mid-chunk loses nothing: the scheduler gives its chunk to
another worker (Dask's own rescheduling, plus ``retries`` for a chunk that raised).
Rows are gathered by vehicle index, so the result does not depend on which worker
ran which chunk or in which order chunks finish.
"""

from __future__ import annotations

import math
import os

from ..errors import ConfigError

DEFAULT_CHUNKS_PER_WORKER = 4

SCHEDULER_SCHEMES = ("tcp", "tls", "ws", "wss")
"""The address schemes of a remote Dask scheduler that ``--scheduler`` takes."""

SCHEDULER_TIMEOUT_S = 30.0
"""How long a scheduler may take to answer its first message, s: a running one answers
in milliseconds; one that accepts the connection and stays silent is refused after this."""


def run_chunk(vehicles, engine: str = "batch", threads: int = 1) -> list[dict]:
    """Rows of one chunk of vehicles (runs on a worker)."""
    from .engines import run_vehicles

    return run_vehicles(list(vehicles), threads=threads, engine=engine)


def chunked(vehicles: list, chunk_size: int) -> list[list]:
    """Consecutive chunks of at most ``chunk_size`` vehicles."""
    return [vehicles[i:i + chunk_size] for i in range(0, len(vehicles), chunk_size)]


def parse_scheduler(address: str) -> tuple[str, int | str]:
    """('local', W) for 'local:W' (W at most twice the cores this process may use), ('address',
    ADDRESS) for SCHEME://HOST:PORT with a scheme of :data:`SCHEDULER_SCHEMES`."""
    from urllib.parse import urlsplit

    if address.startswith("local:"):
        count, most = address.split(":", 1)[1], 2 * usable_cores()
        if not count.isdigit() or int(count) < 1:
            raise ConfigError(f"--scheduler {address}: write local:W with W a positive number of workers")
        if int(count) > most:  # each worker is a process of its own: more only compete for the cores
            raise ConfigError(f"--scheduler {address}: {int(count):,} worker processes on {most // 2} cores: "
                              f"give at most local:{most} (twice the cores)")
        return "local", int(count)
    if "://" not in address:
        raise ConfigError(f"--scheduler {address}: give tcp://HOST:PORT of a running 'dask scheduler', or local:W")
    parts = urlsplit(address)
    if parts.scheme not in SCHEDULER_SCHEMES:
        raise ConfigError(f"--scheduler {address}: unknown scheme '{parts.scheme}': use one of "
                          f"{', '.join(SCHEDULER_SCHEMES)} (tcp://HOST:PORT), or local:W")
    try:
        port = parts.port
    except ValueError:
        port = None
    if not parts.hostname or port is None or parts.path not in ("", "/"):
        raise ConfigError(f"--scheduler {address}: give {parts.scheme}://HOST:PORT of a running 'dask scheduler'")
    return "address", address


def usable_cores() -> int:
    """The CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not Linux
        return os.cpu_count() or 1


def probe_scheduler(address: str, timeout: float | None = None) -> None:
    """Refuse (one line) an address where no Dask scheduler answers within ``timeout`` s
    (default :data:`SCHEDULER_TIMEOUT_S`).

    ``Client(address, timeout=...)`` bounds the connection but not the wait for the
    scheduler's first answer: a server that accepts the connection and stays silent
    (a wrong port, a stopped process) kept it waiting forever.  This asks the
    scheduler for its identity under one deadline first.
    """
    import asyncio

    from distributed.comm import connect

    timeout = SCHEDULER_TIMEOUT_S if timeout is None else timeout

    async def identity():
        comm = await connect(address, timeout=timeout)
        try:
            await comm.write({"op": "identity"})
            return await comm.read()
        finally:
            comm.abort()

    try:
        answer = asyncio.run(asyncio.wait_for(identity(), timeout))
    except (asyncio.TimeoutError, TimeoutError):
        raise ConfigError(f"--scheduler {address}: no answer from a Dask scheduler within {timeout:g} s") from None
    except OSError as error:
        raise ConfigError(f"--scheduler {address}: cannot reach the Dask scheduler: {error}") from None
    except Exception as error:  # garbage on the wire: whatever it is, not a scheduler
        raise ConfigError(f"--scheduler {address}: not a Dask scheduler ({type(error).__name__})") from None
    if not isinstance(answer, dict) or answer.get("type") != "Scheduler":
        raise ConfigError(f"--scheduler {address}: what answers is not a Dask scheduler")


def connect(address: str):
    """(client, cluster or None): a Client of the scheduler at ``address``, or of a
    LocalCluster of W worker processes bound to 127.0.0.1 for 'local:W'."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ConfigError("--scheduler needs Dask's distributed: pip install 'aerialmanip[cluster]'") from None
    kind, value = parse_scheduler(address)
    if kind == "local":
        cluster = LocalCluster(n_workers=value, threads_per_worker=1, processes=True, host="127.0.0.1",
                               scheduler_port=0, dashboard_address="127.0.0.1:0", silence_logs=50)  # CRITICAL: no shutdown chatter
        return Client(cluster), cluster
    probe_scheduler(value)
    try:
        return Client(value, timeout=SCHEDULER_TIMEOUT_S), None
    except OSError as error:
        raise ConfigError(f"--scheduler {value}: cannot reach the Dask scheduler: {error}") from None


def run_on_client(client, vehicles: list, engine: str = "batch", threads: int = 1, chunk_size: int | None = None,
                  order=None, progress=None, answer_timeout: float | None = None) -> list[dict]:
    """Rows of ``vehicles`` (in their order), computed on ``client``'s cluster in chunks.

    chunk_size : vehicles per task (default: about 4 chunks per worker).  order : the
    order in which chunks are submitted (a permutation of their indices; default
    as they come).  progress(done, total) is called as vehicles finish.
    answer_timeout : s (default :data:`SCHEDULER_TIMEOUT_S`): when no chunk finishes
    for this long the scheduler is asked for its identity, and a scheduler that stays
    silent that long again ends the sweep with a one-line error (a slow sweep on a
    live scheduler waits on).
    """
    from distributed import wait

    answer_timeout = SCHEDULER_TIMEOUT_S if answer_timeout is None else answer_timeout
    if chunk_size is None:
        workers = max(1, len(client.scheduler_info().get("workers", {})))
        chunk_size = max(1, math.ceil(len(vehicles) / (DEFAULT_CHUNKS_PER_WORKER * workers)))
    chunks = chunked(vehicles, chunk_size)
    order = range(len(chunks)) if order is None else order
    pending = {client.submit(run_chunk, chunks[i], engine, threads, pure=False, retries=2) for i in order}
    by_index, done = {}, 0
    while pending:
        try:
            with client.as_current():  # wait() serves the default client: make it this one
                finished, pending = wait(pending, timeout=answer_timeout, return_when="FIRST_COMPLETED")
            rows = [row for future in finished for row in future.result(timeout=answer_timeout)]
        except TimeoutError:
            _still_answering(client.scheduler.address, answer_timeout)
            continue
        by_index.update((row["vehicle"], row) for row in rows)
        done += len(rows)
        if progress is not None and rows:
            progress(done, len(vehicles))
    return [by_index[vehicle.index] for vehicle in vehicles]


def _still_answering(address: str, timeout: float) -> None:
    """Refuse (one line) a scheduler that stopped answering mid-sweep."""
    try:
        probe_scheduler(address, timeout)
    except ConfigError:
        raise ConfigError(f"--scheduler {address}: the Dask scheduler stopped answering mid-sweep (no chunk finished "
                          f"in {timeout:g} s, no answer in {timeout:g} s more)") from None


def run_on_cluster(address: str, vehicles: list, engine: str = "batch", threads: int = 1, chunk_size: int | None = None,
                   progress=None) -> list[dict]:
    """Rows of ``vehicles`` on the cluster at ``address`` ('local:W' starts and stops its own)."""
    client, cluster = connect(address)
    try:
        return run_on_client(client, vehicles, engine, threads, chunk_size, progress=progress)
    finally:
        client.close(timeout=SCHEDULER_TIMEOUT_S)  # bounded: a silent scheduler does not answer the goodbye either
        if cluster is not None:
            cluster.close()
