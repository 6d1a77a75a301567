#!/usr/bin/env python
"""What a map network over a larger collection costs, stage by stage, run end to end.

    python benchmarks/bench_network_scale.py [--shapes 30] [--workers 2] [--no-faithful]
        [--out benchmarks/results/network_scale.json]

On the first ``--shapes`` FAUST_r meshes (about 5K vertices each; people and poses interleaved as in
``bench_network.py``), with the first shape as the base and ``NetworkOptions`` defaults, it runs what
``compute --maps estimate --network`` runs for the members' maps,
:func:`~shapediffs.collection.network.network_maps` on ``--workers`` local processes, and records the
wall seconds of each stage:

* ``bases``: every shape's Laplace-Beltrami basis;
* ``pairwise``: ``match`` on every edge of the network;
* ``consistent``: the edges' residuals and Consistent ZoomOut;
* ``refined``: every member's consistent map refined on its own (``refined_latent_map``);
* ``quality``: every member's quality score;
* ``faithful``: every member's map through the faithful refinement (``DifferenceOptions.faithful``, the
  default of ``compute``; ``--no-faithful``: not run, 0).

The total is the wall time of the whole call (worker start included); ``cpu_seconds`` the CPU time
of this process and of the workers together, which depends much less on what else runs on the
machine (on idle cores the wall time is about that over ``--workers`` while the edges and members
run). This process runs with one BLAS thread, as the workers do; the 1-minute load average before
and after is recorded, since a shared machine runs several times slower than idle.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from shapediffs.collection import DifferenceOptions
from shapediffs.collection.network import network_maps
from shapediffs.matching.faithful import FaithfulOptions
from shapediffs.matching.network import NetworkOptions
from shapediffs.mesh import load_mesh

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_network import shape_files  # noqa: E402


def cpu_seconds() -> float:
    """CPU seconds (user and system) of this process and of its ended children."""
    return sum(
        u.ru_utime + u.ru_stime
        for u in (resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN))
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--shapes", type=int, default=30)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--no-faithful", action="store_true", help="the network's spectral maps (compute --no-faithful)")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "network_scale.json"))
    a = ap.parse_args(argv)
    load = [round(os.getloadavg()[0], 1)]
    folder, stems = shape_files("faust", a.shapes)
    meshes = [load_mesh(folder / f"{s}.off") for s in stems]
    options = DifferenceOptions(network=NetworkOptions(), faithful=None if a.no_faithful else FaithfulOptions())
    t0, c0 = time.perf_counter(), cpu_seconds()
    with threadpool_limits(1):
        got = network_maps(meshes, 0, options, workers=a.workers)
    total, cpu = time.perf_counter() - t0, cpu_seconds() - c0
    load.append(round(os.getloadavg()[0], 1))
    net = got.network
    seconds = {
        "bases": got.seconds["bases"],
        "pairwise": net.seconds["pairwise"],
        "consistent": net.seconds["consistent"],
        "refined": got.seconds["refined"],
        "quality": got.seconds["quality"],
        "faithful": got.seconds.get("faithful", 0.0),
    }
    out = dict(
        command="python benchmarks/bench_network_scale.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        shapes=len(meshes),
        vertices=int(np.mean([m.n_vertices for m in meshes])),
        edges=len(net.edges),
        workers=a.workers,
        faithful=not a.no_faithful,
        seconds={key: round(v, 1) for key, v in seconds.items()},
        total=round(total, 1),
        cpu_seconds=round(cpu, 1),
        load_average=dict(start=load[0], end=load[1]),
        cpus=os.cpu_count(),
    )
    print(json.dumps(out, indent=1))
    path = Path(a.out)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
