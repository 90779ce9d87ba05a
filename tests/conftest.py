"""Shared fixtures.  Statistical tests use fixed seeds and state their tolerance in standard errors."""

import contextlib
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
import pytest

from pipeline.model import make_lattice

# No test reads a calibration that `bench rates` kept on this machine (tests and their
# subprocesses plan with the shipped rates.json unless they name another)
os.environ["QMODEL_CACHE"] = tempfile.mkdtemp(prefix="qmodel-test-cache-")

ALL_LATTICES = [("chain", 12), ("chain3", 12), ("box", 5), ("disk", 4), ("hcp", 5)]
PERIODIC_LATTICES = [("chain", 40), ("chain3", 40), ("box", 8), ("hcp", 7)]


def boundaries(name):
    return ["absorbing"] if name == "disk" else ["periodic", "absorbing"]


@pytest.fixture
def rng():
    return np.random.default_rng(20261214)


def lattice_cases(sizes=ALL_LATTICES):
    return [(name, L, b) for name, L in sizes for b in boundaries(name)]


def build(name, L, boundary):
    return make_lattice(name, L, boundary)


def pytest_collection_modifyitems(config, items):
    """``stress``-marked tests (long: depth 10^7, L = 10^5, repeated kills) run only when asked
    for with ``-m stress``; the default run keeps their quick counterparts."""
    if "stress" in (config.getoption("-m") or ""):
        return
    skip = pytest.mark.skip(reason="long stress test: run with -m stress")
    for item in items:
        if item.get_closest_marker("stress") is not None:
            item.add_marker(skip)


class _Procs(list):
    scheduler: subprocess.Popen


@contextlib.contextmanager
def dask_processes(tmp_path, env, workers: int = 1, nanny: bool = True):
    """A ``dask scheduler`` and ``workers`` single-threaded ``dask worker`` processes on
    loopback; yields ``(address, worker_processes)`` and stops them all afterwards (the
    scheduler's process is ``worker_processes.scheduler``)."""
    sched_file = tmp_path / "scheduler.json"
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                               "--port", "0", "--dashboard-address", ":0", "--scheduler-file", str(sched_file)],
                              env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        deadline = time.time() + 60
        while not sched_file.exists() and time.time() < deadline:
            time.sleep(0.1)
        extra = [] if nanny else ["--no-nanny"]
        worker_procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", "--scheduler-file",
                                          str(sched_file), "--nworkers", "1", "--nthreads", "1", "--no-dashboard",
                                          *extra], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                        for _ in range(workers)]
        procs += worker_procs
        address = json.loads(sched_file.read_text())["address"]
        from dask.distributed import Client

        with Client(address, timeout="30s") as c:
            c.wait_for_workers(workers, timeout=60)
        worker_procs = _Procs(worker_procs)
        worker_procs.scheduler = procs[0]
        yield address, worker_procs
    finally:
        for p in procs:
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
