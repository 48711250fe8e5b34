"""Sweeps on a Dask LocalCluster (2 worker processes on 127.0.0.1): the same rows as
in-process in any chunk order, and nothing lost when a worker is killed mid-sweep."""

from __future__ import annotations

import os
import signal
import time

import pytest

from aerialmanip.sweep import make_vehicles, run_vehicles
from aerialmanip.sweep.rows import rows_equal
from aerialmanip.sweep.spec import Parameter, SweepSpec

distributed = pytest.importorskip("distributed")

TIMEOUT = 120  # s, for every wait on the cluster


@pytest.fixture(scope="module")
def client():
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                       scheduler_port=0, dashboard_address="127.0.0.1:0", silence_logs=50)
    client = distributed.Client(cluster, timeout=TIMEOUT)
    client.wait_for_workers(2, timeout=TIMEOUT)
    yield client
    client.close()
    cluster.close()


@pytest.fixture(scope="module")
def vehicles():
    spec = SweepSpec(name="dask", scenario="arm-sweep", duration=0.15, vehicles=6, seed=5,
                     base={"events": [{"type": "gust", "start": 0.05, "end": 0.1, "force_W": [0.0, 0.0, 0.0]}]},
                     parameters=(Parameter("events[0].force_W[0]", distribution="uniform", low=-4.0, high=4.0),
                                 Parameter("initial.p_WB[2]", distribution="normal", mean=1.5, std=0.05)))
    return make_vehicles(spec)


def test_cluster_rows_equal_in_process_rows_in_any_chunk_order(client, vehicles):
    from aerialmanip.sweep.distributed import run_on_client

    in_process = run_vehicles(vehicles)
    forward = run_on_client(client, vehicles, chunk_size=2, answer_timeout=TIMEOUT)
    backward = run_on_client(client, vehicles, chunk_size=2, order=[2, 1, 0], answer_timeout=TIMEOUT)
    assert [row["vehicle"] for row in forward] == list(range(6))
    assert rows_equal(in_process, forward, 1e-12) is None
    assert rows_equal(in_process, backward, 1e-12) is None
    assert len({row["position_rmse_m"] for row in forward}) == 6


def test_a_worker_killed_mid_sweep_loses_nothing(client):
    from aerialmanip.sweep.distributed import chunked, run_chunk

    # long enough flights (about 0.5 s a chunk) that the sweep is still under way when a worker dies
    vehicles = make_vehicles(SweepSpec(name="kill", scenario="arm-sweep", duration=6.0, vehicles=6, seed=5,
                                       parameters=(Parameter("initial.p_WB[2]", distribution="normal", mean=1.5, std=0.05),)))
    pids = client.run(os.getpid)
    futures = [client.submit(run_chunk, chunk, pure=False, retries=2) for chunk in chunked(vehicles, 1)]
    deadline = time.monotonic() + TIMEOUT
    busy = {}
    while not busy and time.monotonic() < deadline:
        busy = {worker: tasks for worker, tasks in client.processing().items() if tasks}
        time.sleep(0.05)
    victim = next(iter(busy))
    assert not all(f.done() for f in futures)  # the sweep is under way
    os.kill(pids[victim], signal.SIGKILL)
    rows = [row for future in distributed.as_completed(futures, timeout=TIMEOUT) for row in future.result()]
    rows.sort(key=lambda row: row["vehicle"])
    assert pids[victim] not in client.run(os.getpid).values()  # that worker process is gone
    assert rows_equal(run_vehicles(vehicles), rows, 1e-12) is None


def test_the_command_line_starts_a_local_cluster(tmp_path, capsys):
    import json

    from aerialmanip.cli import main

    out = tmp_path / "out"
    args = ["sweep", "gust-sweep", "--vehicles", "3", "--duration", "0.05", "--out", str(out), "--no-plots", "--quiet"]
    assert main(args + ["--scheduler", "local:2", "--chunk-size", "1"]) == 0
    record = json.loads((out / "sweep.json").read_text())
    assert record["scheduler"] == "local:2" and record["status_counts"] == {"completed": 3}
    assert main(["sweep", "gust-sweep", "--out", str(tmp_path / "bad"), "--scheduler", "localhost"]) == 2
    assert "give tcp://HOST:PORT" in capsys.readouterr().err


def test_a_scheduler_that_stops_answering_mid_sweep_ends_it_in_one_line(tmp_path):
    """A real scheduler process, stopped (SIGSTOP) after the first chunk: its socket still
    accepts, nothing answers.  The sweep ends with one line within a few answer timeouts."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    from aerialmanip.errors import ConfigError
    from aerialmanip.sweep.distributed import run_on_client

    dask = str(Path(sys.executable).parent / "dask")
    file = tmp_path / "scheduler.json"
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    scheduler = subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                  "--scheduler-file", str(file)], **quiet)
    processes, client = [scheduler], None
    try:
        deadline = time.monotonic() + TIMEOUT
        while not file.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert file.exists(), f"the dask scheduler wrote no {file.name} within {TIMEOUT} s"
        address = json.loads(file.read_text())["address"]
        processes.append(subprocess.Popen([dask, "worker", address, "--nworkers", "1", "--nthreads", "1",
                                           "--host", "127.0.0.1", "--no-dashboard"], **quiet))
        client = distributed.Client(address, timeout=TIMEOUT, set_as_default=False)
        client.wait_for_workers(1, timeout=TIMEOUT)
        vehicles = make_vehicles(SweepSpec(name="silent", scenario="arm-sweep", duration=3.0, vehicles=4, seed=5,
                                           parameters=(Parameter("initial.p_WB[2]", distribution="normal", mean=1.5,
                                                                 std=0.05),)))
        stopped = []

        def stop_the_scheduler(done, total):
            if not stopped:
                os.kill(scheduler.pid, signal.SIGSTOP)
                stopped.append(time.monotonic())

        with pytest.raises(ConfigError) as refused:
            run_on_client(client, vehicles, chunk_size=1, progress=stop_the_scheduler, answer_timeout=2.0)
        message = str(refused.value)
        assert stopped, "no chunk finished before the scheduler was to be stopped"
        assert message == (f"--scheduler {address}: the Dask scheduler stopped answering mid-sweep "
                           "(no chunk finished in 2 s, no answer in 2 s more)")
        assert time.monotonic() - stopped[0] < TIMEOUT  # hang guard: about 4 s
    finally:
        os.kill(scheduler.pid, signal.SIGCONT)
        if client is not None:
            client.close(timeout=TIMEOUT)
        for process in processes:
            process.kill()
            process.wait(timeout=TIMEOUT)
