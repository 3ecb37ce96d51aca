"""Sweeps on real Dask clusters: a LocalCluster, and a `dask scheduler` + `dask worker` pair
started as processes on loopback (bounded waits, always torn down)."""
import os
import socket
import subprocess
import sys
import time

import dask
import pytest

import cosim
from cosim.sweeps.run import Pool

MSD = "tests/sweeps/msd.toml"
CRASH = "tests/sweeps/msd_crash.toml"
GRID = {"pid.kp": [10.0, 40.0], "pid.kd": [2.0, 8.0]}
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _cached_diagrams():
    from cosim.sweeps import run
    return len(run._DIAGRAMS)


def test_a_local_cluster_gives_the_rows_of_the_sync_run_and_loads_the_diagram_once_per_worker():
    sync = cosim.sweep(MSD, grid=GRID, scheduler="sync", progress=False)
    with Pool("local", workers=2) as pool:
        rows = cosim.sweep(MSD, grid=GRID, scheduler=pool, batch=1, progress=False).rows
        again = cosim.sweep(MSD, grid={"pid.kp": [20.0, 30.0, 50.0]}, scheduler=pool, batch=1, progress=False).rows
        cached = pool.client.run(_cached_diagrams)
    assert [r["params"] for r in rows] == [r["params"] for r in sync.rows]
    assert [r["joints.overshoot_pct[1]"] for r in rows] == pytest.approx([r["joints.overshoot_pct[1]"]
                                                                         for r in sync.rows], rel=1e-12)
    assert len(again) == 3 and all(r["status"] == "ok" for r in again)
    assert len(cached) == 2 and set(cached.values()) <= {0, 1} and sum(cached.values()) >= 1


def test_a_run_that_kills_its_worker_is_recorded_as_failed_and_a_passing_death_is_retried(tmp_path, monkeypatch):
    monkeypatch.setenv("COSIM_TEST_CRASH_MARKER", str(tmp_path / "crashed-once"))
    with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
        result = cosim.sweep(CRASH, grid={"crash.value": [0.0, 1.0, 0.0, 2.0]}, scheduler="local", workers=1,
                             batch=4, out=tmp_path / "out", progress=False)
    status = [r["status"] for r in result.rows]
    assert status[0] == status[2] == "ok"
    assert status[1].startswith("failed: the run crashed its worker")
    assert status[3] == "ok" and (tmp_path / "crashed-once").exists()      # died once, retried, passed
    assert "1 failed" in result.summary()


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def dask_cluster(tmp_path):
    """A `dask scheduler` and one `dask worker` as processes on 127.0.0.1; their address."""
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = dict(os.environ, PYTHONPATH=ROOT)
    logs = open(tmp_path / "dask.log", "w")
    scheduler = subprocess.Popen([sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1", "--port",
                                  str(port), "--no-dashboard"], cwd=ROOT, env=env, stdout=logs, stderr=logs)
    worker = subprocess.Popen([sys.executable, "-m", "dask", "worker", address, "--nworkers", "1", "--nthreads", "1",
                               "--no-dashboard", "--host", "127.0.0.1"], cwd=ROOT, env=env, stdout=logs, stderr=logs)
    try:
        from distributed import Client
        deadline = time.monotonic() + 120
        while True:
            try:
                with Client(address, timeout=10) as client:
                    client.wait_for_workers(1, timeout=max(1, deadline - time.monotonic()))
                break
            except OSError:
                if time.monotonic() > deadline or scheduler.poll() is not None:
                    raise
                time.sleep(0.5)
        yield address, worker
    finally:
        for process in (worker, scheduler):
            process.terminate()
        for process in (worker, scheduler):
            try:
                process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait(timeout=10)
        logs.close()


def test_a_sweep_on_a_separately_started_scheduler_and_worker(dask_cluster, tmp_path, capsys):
    from cosim.cli import main
    address, worker = dask_cluster
    code = main(["sweep", MSD, "--grid", "pid.kp=[10, 40]", "--grid", "pid.kd=[2, 8]", "--scheduler", address,
                 "--out", str(tmp_path / "out")])
    assert code == 0 and "4 runs: 4 ok, 0 failed" in capsys.readouterr().out
    sync = cosim.sweep(MSD, grid=GRID, scheduler="sync", progress=False)
    import pyarrow.parquet
    table = pyarrow.parquet.read_table(tmp_path / "out" / "runs.parquet").to_pylist()
    assert [r["joints.overshoot_pct[1]"] for r in table] == pytest.approx(
        [r["joints.overshoot_pct[1]"] for r in sync.rows])
    # the worker goes away and none replaces it: the pending runs fail after the idle limit
    worker.terminate()
    worker.wait(timeout=30)
    with Pool(address, idle_limit=2.0) as pool:
        rows = cosim.sweep(MSD, grid={"pid.kp": [11.0, 12.0]}, scheduler=pool, progress=False).rows
    assert [r["status"] for r in rows] == ["failed: no Dask worker for 2 s"] * 2


def test_an_unreachable_scheduler_is_a_one_line_error(tmp_path, capsys):
    from cosim.cli import main
    with dask.config.set({"distributed.comm.timeouts.connect": "2s"}):
        code = main(["sweep", MSD, "--grid", "pid.kp=[10]", "--scheduler", f"tcp://127.0.0.1:{_free_port()}",
                     "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("error: ") and "Traceback" not in err
