"""``compute --maps estimate --network`` resumes: the edges matched before an interruption are kept in the store
(``network/edges``, :class:`shapediffs.parallel.edges.NetworkEdges`) and not matched again; the resumed store
equals an uninterrupted run's bit for bit; changed meshes or options invalidate the edges they touch; a killed run
leaves no process behind."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from conftest import store_contents
from test_collection_estimate import blob, shuffled, shuffled_collection
from test_collection_network import NET

from shapediffs import save_mesh
from shapediffs.parallel import compute_store
from shapediffs.parallel.edges import NetworkEdges
from shapediffs.sources import load_source

K = 12
WAIT = 300  # s: bounds the waits on a busy machine; nothing here measures time


def _compute(folder, store, log=None, network=NET):
    return compute_store(
        load_source(folder, maps="estimate"),
        store,
        k=K,
        workers=1,
        progress=False,
        faithful=None,
        network=network,
        log=log,
    )


def _edge_counts(said) -> tuple[int, int]:
    """``(read, matched)`` from the ``map network: E edges (R read from the store, M matched ...`` line."""
    for line in said:
        got = re.search(r"\((\d+) read from the store, (\d+) matched", line)
        if got and line.startswith("map network:"):
            return int(got[1]), int(got[2])
    raise AssertionError(f"no edge count in {said}")


def _differences_and_maps(store) -> dict:
    """The stored arrays of the base and the members (the network's edges left out)."""
    return {p: a for p, a in store_contents(store).items() if not p.startswith("network/")}


class _Interrupted(Exception):
    pass


@pytest.fixture(scope="module")
def whole(tmp_path_factory):
    """The collection of :func:`shuffled_collection` computed through the network in one run."""
    tmp = tmp_path_factory.mktemp("resume")
    folder = tmp / "coll"
    shuffled_collection(folder)
    said = []
    report = _compute(folder, tmp / "whole.zarr", log=said.append)
    return folder, tmp / "whole.zarr", report, _edge_counts(said)


def test_an_interrupted_network_run_resumes_to_the_uninterrupted_store(whole, tmp_path, monkeypatch):
    folder, store, report, (read, matched) = whole
    assert read == 0 and matched >= 3  # the first run matched every edge and wrote each
    real = NetworkEdges.put
    written = []

    def put_then_stop(self, *args):  # the run is stopped (as by a kill) after two edges are written
        if len(written) == 2:
            raise _Interrupted
        real(self, *args)
        written.append(args[:2])

    monkeypatch.setattr(NetworkEdges, "put", put_then_stop)
    part = tmp_path / "part.zarr"
    with pytest.raises(_Interrupted):
        _compute(folder, part)
    monkeypatch.setattr(NetworkEdges, "put", real)
    assert not (part / "shapes").exists()  # no member was written: the network was not done
    said = []
    again = _compute(folder, part, log=said.append)
    assert _edge_counts(said) == (2, matched - 2)  # the two edges kept are read, not matched again
    assert again.computed == report.computed and again.quality == report.quality
    a, b = _differences_and_maps(store), _differences_and_maps(part)
    assert a.keys() == b.keys() and any(p.endswith("/T") for p in a)
    for p in a:
        assert a[p].dtype == b[p].dtype and np.array_equal(a[p], b[p]), p
    # the members lost after the network was done: every edge is read, none matched
    shutil.rmtree(part / "shapes" / "a2")
    said.clear()
    again = _compute(folder, part, log=said.append)
    assert again.computed == ["a2"] and _edge_counts(said) == (matched, 0)
    assert np.array_equal(store_contents(part)["shapes/a2/T"], a["shapes/a2/T"])


def test_changed_options_or_meshes_invalidate_the_stored_edges(whole, tmp_path):
    folder, store, _, (_, matched) = whole
    part = tmp_path / "options.zarr"
    shutil.copytree(store, part)
    said = []
    _compute(folder, part, log=said.append, network=replace(NET, k_start=16))
    assert _edge_counts(said) == (0, matched)  # other network options: every edge matched again
    changed = tmp_path / "coll"
    shutil.copytree(folder, changed)
    save_mesh(shuffled(blob(bump=0.45), 3, "a3")[0], changed / "a3.off")  # one member's mesh changed
    part = tmp_path / "mesh.zarr"
    shutil.copytree(store, part)
    said.clear()
    _compute(changed, part, log=said.append)
    read, again = _edge_counts(said)
    rematched = [re.search(r"\((\S+) -> (\S+)\)", s).groups() for s in said if s.startswith("pairwise:")]
    assert len(rematched) == again >= 1 and all("a3" in e for e in rematched), said
    assert read >= 1  # the edges between unchanged shapes are read


def _complete_edges(store) -> int:
    """Edge entries whose completion record is on disk, read without zarr (while a run writes)."""
    done = 0
    for meta in (Path(store) / "network" / "edges").glob("*/zarr.json"):
        try:
            done += "complete" in json.loads(meta.read_text()).get("attributes", {})
        except (OSError, ValueError):
            pass
    return done


def _children(pid):
    import psutil

    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


@pytest.mark.slow
def test_a_killed_network_run_leaves_no_process_and_resumes_its_edges(tmp_path):
    """``compute --network --workers 2`` SIGKILLed once an edge is stored: its workers end with it, and the
    same command again reads the stored edges instead of matching them."""
    psutil = pytest.importorskip("psutil")
    folder = tmp_path / "coll"
    folder.mkdir()
    for i, bump in enumerate((0.0, 0.1, 0.2, 0.3, 0.4)):
        save_mesh(shuffled(blob(subdivisions=4, bump=bump), i, f"b{i}")[0], folder / f"b{i}.off")
    store = tmp_path / "st.zarr"
    args = [sys.executable, "-m", "shapediffs.cli", "compute", str(folder), "--store", str(store), "-k", str(K),
            "--maps", "estimate", "--network"]  # fmt: skip
    proc = subprocess.Popen([*args, "--workers", "2", "--quiet"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)  # fmt: skip
    workers = []
    try:
        deadline = time.time() + WAIT
        while not (_complete_edges(store) >= 1 and len(_children(proc.pid)) >= 2):
            assert proc.poll() is None, f"compute ended (rc {proc.returncode}) before an edge was stored"
            assert time.time() < deadline, f"no edge stored within {WAIT} s"
            time.sleep(0.01)
        workers = _children(proc.pid)
    finally:
        os.kill(proc.pid, signal.SIGKILL)  # the parent only, as the OOM killer or `kill -9 PID` would
        proc.wait()
    _, alive = psutil.wait_procs(workers, timeout=60)
    for p in alive:
        p.kill()
    assert not alive, f"{len(alive)} worker(s) of the killed run still running"
    kept = _complete_edges(store)
    assert kept >= 1 and not (store / "shapes").exists()
    r = subprocess.run([*args, "--workers", "1"], capture_output=True, text=True, timeout=WAIT, check=False)
    assert r.returncode == 0, r.stderr
    read, _ = _edge_counts([line for line in r.stderr.splitlines() if line.startswith("map network:")])
    assert read >= kept, r.stderr
