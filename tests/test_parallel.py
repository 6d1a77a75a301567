"""Parallel and distributed runs, and resuming runs that were killed.

Every run is compared with one uninterrupted serial run of the ten horse poses.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import completed_shapes, shared_data, store_contents

from shapediffs.cli import main
from shapediffs.parallel import compute_store, default_workers

K = 20
NAMES = [str(i) for i in range(1, 11)]


@pytest.fixture(scope="module")
def horses():
    return shared_data("horse_poses")


@pytest.fixture(scope="module")
def serial_store(horses, eig_cache, tmp_path_factory):
    """The reference: all ten horse poses, serial, in this process."""
    store = tmp_path_factory.mktemp("serial") / "s.zarr"
    rep = compute_store(horses, store, k=K, workers=1, progress=False, cache_dir=eig_cache)
    assert rep.computed == NAMES and rep.processes == [os.getpid()]
    return store


_contents = store_contents


def assert_same_store(store, ref):
    a, b = _contents(store), _contents(ref)
    assert a.keys() == b.keys()
    for key in b:
        x, y = a[key], b[key]
        assert x.dtype == y.dtype and x.shape == y.shape, key
        if x.dtype.kind == "f":
            np.testing.assert_allclose(x, y, rtol=0, atol=1e-12 * max(1.0, np.abs(y).max()), err_msg=key)
        else:
            np.testing.assert_array_equal(x, y, err_msg=key)


def _cli(*args):
    return [sys.executable, "-m", "shapediffs.cli", *map(str, args)]


@pytest.mark.slow
def test_local_processes_equal_serial(horses, serial_store, eig_cache, tmp_path):
    assert default_workers() == (os.cpu_count() or 1)
    store = tmp_path / "p.zarr"
    rep = compute_store(horses, store, k=K, workers=2, progress=False, cache_dir=eig_cache)
    assert rep.computed == NAMES
    assert len(rep.processes) == 2 and os.getpid() not in rep.processes
    assert_same_store(store, serial_store)


def test_workers_pin_blas_to_one_thread(monkeypatch):
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    from threadpoolctl import threadpool_info

    from shapediffs.parallel import BLAS_ENV, limit_blas_threads

    for var in BLAS_ENV:  # the worker starts with two threads, whatever the tests run with (conftest.py)
        monkeypatch.setenv(var, "2")
    with ProcessPoolExecutor(1, mp_context=mp.get_context("spawn"), initializer=limit_blas_threads) as ex:
        info = ex.submit(threadpool_info).result()
    assert info, "no BLAS library seen in the worker"
    assert all(lib["num_threads"] == 1 for lib in info), info


@pytest.mark.slow
def test_dask_local_cluster_equals_serial(horses, serial_store, eig_cache, tmp_path):
    from distributed import Client, LocalCluster

    store = tmp_path / "d.zarr"
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        # the scheduler address through the environment, as a user of a cluster would set it
        res = CliRunner().invoke(
            main,
            [
                "compute",
                str(horses),
                "--store",
                str(store),
                "-k",
                K,
                "--cache-dir",
                str(eig_cache),
                "--json",
                "--quiet",
            ],
            env={"DASK_SCHEDULER_ADDRESS": cluster.scheduler_address},
        )
        assert res.exit_code == 0, res.output
        rep = json.loads(res.stdout)
        with Client(cluster) as client:
            worker_pids = set(client.run(os.getpid).values())
    assert rep["computed"] == NAMES
    assert set(rep["processes"]) <= worker_pids and os.getpid() not in worker_pids  # ran on the cluster
    assert_same_store(store, serial_store)


@pytest.mark.slow
def test_killed_run_resumes_and_recomputes_only_missing(horses, serial_store, eig_cache, tmp_path):
    store = tmp_path / "k.zarr"
    proc = subprocess.Popen(
        _cli("compute", horses, "--store", store, "-k", K, "--workers", 1, "--cache-dir", eig_cache, "--quiet"),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    try:
        deadline = time.time() + 120
        while len(completed_shapes(store)) < 2:
            assert proc.poll() is None, f"compute ended before it could be killed: {proc.stderr.read().decode()}"
            assert time.time() < deadline, "no shape was written within 120 s"
            time.sleep(0.005)
        os.killpg(proc.pid, signal.SIGKILL)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    done = completed_shapes(store)
    assert 2 <= len(done) < len(NAMES), done
    rep = compute_store(horses, store, k=K, workers=1, progress=False, cache_dir=eig_cache)
    assert not rep.base_computed
    assert set(rep.reused) == done
    assert rep.computed == [n for n in NAMES if n not in done]
    assert_same_store(store, serial_store)


@pytest.mark.slow
def test_killed_worker_fails_cleanly_and_resumes(horses, serial_store, eig_cache, tmp_path):
    psutil = pytest.importorskip("psutil")
    store = tmp_path / "w.zarr"
    proc = subprocess.Popen(
        _cli("compute", horses, "--store", store, "-k", K, "--workers", 2, "--cache-dir", eig_cache, "--quiet"),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    try:
        deadline = time.time() + 120
        victim = None
        while victim is None:
            assert proc.poll() is None, f"compute ended before a worker was killed: {proc.stderr.read().decode()}"
            assert time.time() < deadline, "no shape was written within 120 s"
            if completed_shapes(store):
                workers = [
                    c for c in psutil.Process(proc.pid).children() if "resource_tracker" not in " ".join(c.cmdline())
                ]
                victim = workers[0] if workers else None
            time.sleep(0.005)
        victim.kill()
        err = proc.communicate(timeout=120)[1].decode()
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    if proc.returncode == 0:
        pytest.skip("the killed worker had already finished its work")  # pragma: no cover - timing
    assert proc.returncode == 1
    assert "a worker process died" in err and "re-run the same command to resume" in err
    done = completed_shapes(store)
    rep = compute_store(horses, store, k=K, workers=2, progress=False, cache_dir=eig_cache)
    assert set(rep.reused) == done and set(rep.computed) == set(NAMES) - done
    assert_same_store(store, serial_store)


def test_drain_reports_results_as_they_come_and_names_the_failing_shape():
    """The executors' collection loop hands each result on when it is ready (so the
    progress bar moves), and a failure cancels the rest with the shape named."""
    import threading
    from concurrent.futures import ThreadPoolExecutor

    from shapediffs._workers import drain

    release = threading.Event()

    def task(name):
        if name == "slow":  # True: released by the third report, False: timed out
            return (name, release.wait(3))
        return name

    seen = []

    def done(r):
        seen.append(r)
        if len(seen) == 3:
            release.set()  # the slow one finishes only after the fast ones were reported

    with ThreadPoolExecutor(2) as ex:
        futs = {ex.submit(task, n): n for n in ("slow", "a", "b", "c")}
        drain(futs, done, "never")
    assert set(seen[:3]) == {"a", "b", "c"} and seen[3] == ("slow", True)

    def bad(name):
        if name == "x":
            raise ValueError("broken file")
        return name

    with ThreadPoolExecutor(1) as ex:
        futs = {ex.submit(bad, n): n for n in ("x", "y")}
        with pytest.raises(ValueError, match="broken file") as err:
            drain(futs, lambda r: None, "never", note="; more")
    assert "(while computing shape 'x'; more)" in err.value.__notes__
