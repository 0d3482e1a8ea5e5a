"""A `dask scheduler` and worker processes on loopback, started as a user starts them (tests of --scheduler)."""

from __future__ import annotations

import contextlib
import json
import subprocess
import sys
import time


@contextlib.contextmanager
def dask_cluster(folder, env, *, n_workers: int = 2):
    """Start the scheduler (its address file in ``folder``) and ``n_workers`` one-thread workers with the
    environment ``env``; yields the scheduler's address once every worker has joined; stops them all."""
    file = folder / "scheduler.json"
    sched = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port",
                              "0", "--scheduler-file", str(file), "--dashboard-address", ":0"], env=env,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    workers = []
    try:
        for _ in range(200):
            if file.exists() and file.stat().st_size:
                break
            time.sleep(0.1)
        address = json.loads(file.read_text())["address"]
        workers = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1",
                                     "--nworkers", "1", "--no-dashboard", "--name", f"w{i}"], env=env,
                                    stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) for i in range(n_workers)]
        from distributed import Client

        with Client(address, timeout="30s") as c:
            c.wait_for_workers(n_workers, timeout=60)
        yield address
    finally:
        for p in workers + [sched]:
            p.terminate()
        for p in workers + [sched]:
            p.wait(timeout=30)
