#!/usr/bin/env python
"""Landmarks in ``shapediffs.matching.match``: honoured, useful, affordable.

    python benchmarks/bench_matching_landmarks.py [--pairs 3] [--scape 0] [--tosca 0] [--points 20]
        [--weight W] [--out FILE.json]

For each of the first ``--pairs`` FAUST_r test pairs (and tr_reg_007-tr_reg_008, the pair whose legs the
unconstrained map swaps, when it is not among them), the first ``--scape`` SCAPE_r and ``--tosca`` TOSCA
humans pairs of ``bench_matching.py``, ``--points`` template points are drawn by farthest-point sampling on
the source (their ``.vts`` vertices give known pairs); every second one is given to ``match`` as a
landmark, the others are held out. Reported per pair, with and without the landmarks: the mean geodesic
error x100 at the held-out points, at every ground-truth point but the landmarks (``other_points``: the
same question with thousands of points instead of ten) and at every ground-truth point, whether each
landmark is mapped exactly, the candidate refined to the end, the seconds of ``match`` and its peak traced
memory (``tracemalloc``: the numpy arrays it allocates), and the source's mean edge length over
``sqrt(area)`` x100 divided by the number of held-out points (``edge_over_held_out_x100``: what one
held-out point matched one edge away changes in their mean). ``--weight`` replaces
``shapediffs.matching.landmarks.LANDMARK_WEIGHT`` (the landmark pairs' weight in the refinement's fits) for
this run, to measure other values of it.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import tracemalloc
from pathlib import Path

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

import _matching_data as data
import numpy as np


def landmark_split(pair, mesh, n_points: int):
    """``(landmarks (L, 2), held-out target vertices, their true source vertices)`` from the ``.vts`` pairs."""
    from shapediffs.matching.sampling import farthest_point_samples

    # distinct vertices on both sides, so that each landmark pair is a valid (injective) pair
    _, first_src = np.unique(pair.truth, return_index=True)
    keep = np.intersect1d(first_src, np.unique(pair.target_vertices, return_index=True)[1])
    picked = keep[farthest_point_samples(mesh.vertices[pair.truth[keep]], n_points)]
    lm, held = picked[::2], picked[1::2]
    return (
        np.stack([pair.truth[lm], pair.target_vertices[lm]], axis=1),
        pair.target_vertices[held],
        pair.truth[held],
    )


def run(M, N, landmarks):
    from shapediffs.matching.pipeline import match

    tracemalloc.start()
    t0 = time.perf_counter()
    res = match(M, N, landmarks=landmarks)
    seconds = time.perf_counter() - t0
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return res, seconds, peak


def pairs_of(args) -> list:
    """``(pair, geodesics)``: the FAUST_r pairs (tr_reg_007-tr_reg_008 added), the SCAPE_r ones (heat geodesics:
    its meshes have non-manifold edges), the TOSCA ones; a missing folder is skipped with a message."""
    out = []
    for folder, n, make, geodesics in (
        (data.FAUST, args.pairs, data.faust_pairs, "flip"),
        (data.SCAPE, args.scape, data.scape_pairs, "heat"),
        (data.TOSCA, args.tosca, data.tosca_pairs, "flip"),
    ):
        if n and data.missing(folder):
            print(data.missing(folder), file=sys.stderr)
        elif n:
            out += [(pair, geodesics) for pair in make(n)]
        if (
            folder == data.FAUST
            and n
            and not data.missing(folder)
            and all(q.name != "tr_reg_007-tr_reg_008" for q, _ in out)
        ):
            out.append((data.vts_pair(data.FAUST, "tr_reg_007", "tr_reg_008", how="FAUST_r test_pairs.txt"), "flip"))
    return out


def measure(pair, n_points: int, geodesics: str) -> dict:
    from shapediffs.matching.evaluate import geodesic_errors
    from shapediffs.mesh import load_mesh

    M, N = load_mesh(pair.source), load_mesh(pair.target)
    lm, held_t, held_s = landmark_split(pair, M, n_points)
    other = ~np.isin(pair.target_vertices, lm[:, 1])
    edges = np.linalg.norm(M.vertices[M.edges[:, 0]] - M.vertices[M.edges[:, 1]], axis=1)
    rec = {
        "pair": pair.name,
        "landmarks": int(lm.shape[0]),
        "held_out": int(held_t.size),
        "geodesics": geodesics,
        # one held-out point moved by one edge changes the held-out mean by about this much (x100)
        "edge_over_held_out_x100": round(100 * float(edges.mean() / np.sqrt(M.area)) / held_t.size, 3),
    }
    for name, given in (("without", None), ("with", lm)):
        res, seconds, peak = run(M, N, given)
        held = geodesic_errors(M, res.p2p, held_s, target_vertices=held_t, geodesics=geodesics)
        every = geodesic_errors(M, res.p2p, pair.truth, target_vertices=pair.target_vertices, geodesics=geodesics)
        rec[name] = {
            "held_out_mean_x100": round(100 * float(held.mean()), 3),
            "other_points_mean_x100": round(100 * float(every[other].mean()), 3),
            "all_points_mean_x100": round(100 * float(every.mean()), 3),
            "landmarks_exact": bool(np.array_equal(res.p2p[lm[:, 1]], lm[:, 0])),
            "chosen": res.chosen,
            "seconds": round(seconds, 3),
            "fit_s": round(float(res.seconds["fit"]), 3),
            "peak_traced_mib": round(peak / 2**20, 1),
        }
    return rec


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--pairs", type=int, default=3, help="FAUST_r test pairs (tr_reg_007-tr_reg_008 added)")
    p.add_argument("--scape", type=int, default=0, help="SCAPE_r pairs")
    p.add_argument("--tosca", type=int, default=0, help="TOSCA humans pairs")
    p.add_argument("--points", type=int, default=20)
    p.add_argument("--weight", type=float, default=None, help="LANDMARK_WEIGHT for this run (default: the library's)")
    p.add_argument("--out", type=Path, default=HERE / "results" / "matching_landmarks.json")
    args = p.parse_args(argv)
    from shapediffs.matching import landmarks

    if args.weight is not None:
        landmarks.LANDMARK_WEIGHT = args.weight
    load = os.getloadavg()[0]
    records = []
    args.out.parent.mkdir(parents=True, exist_ok=True)
    for pair, geodesics in pairs_of(args):
        records.append(measure(pair, args.points, geodesics))
        print(json.dumps(records[-1]), flush=True)
        out = {
            "points": args.points,
            "landmark_weight": landmarks.LANDMARK_WEIGHT,
            "pairs": records,
            "machine": "shared 2-core machine, one BLAS thread",
            "load_average_1min": [round(load, 2), round(os.getloadavg()[0], 2)],
        }
        args.out.write_text(json.dumps(out, indent=1) + "\n")  # after every pair: a partial run keeps its pairs


if __name__ == "__main__":
    main()
