#!/usr/bin/env python
"""Landmarks in ``shapediffs.matching.match``: honoured, useful, affordable.

    python benchmarks/bench_matching_landmarks.py [--pairs 3] [--points 20] [--out FILE.json]

For each of the first ``--pairs`` FAUST_r test pairs (and tr_reg_007-tr_reg_008, the pair whose legs the
unconstrained map swaps), ``--points`` template points are drawn by farthest-point sampling on the source
(their ``.vts`` vertices give known pairs); every second one is given to ``match`` as a landmark, the
others are held out. Reported per pair, with and without the landmarks: the mean geodesic error x100 at
the held-out points and at every ground-truth point, whether each landmark is mapped exactly, the
seconds of ``match`` and its peak traced memory (``tracemalloc``: the numpy arrays it allocates).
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


def run(pair, landmarks):
    from shapediffs.matching.pipeline import match
    from shapediffs.mesh import load_mesh

    M, N = load_mesh(pair.source), load_mesh(pair.target)
    tracemalloc.start()
    t0 = time.perf_counter()
    res = match(M, N, landmarks=landmarks)
    seconds = time.perf_counter() - t0
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return M, res, seconds, peak


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--pairs", type=int, default=3)
    p.add_argument("--points", type=int, default=20)
    p.add_argument("--out", type=Path, default=HERE / "results" / "matching_landmarks.json")
    args = p.parse_args(argv)
    from shapediffs.matching.evaluate import geodesic_errors

    pairs = data.faust_pairs(args.pairs)
    if all(q.name != "tr_reg_007-tr_reg_008" for q in pairs):
        pairs.append(data.vts_pair(data.FAUST, "tr_reg_007", "tr_reg_008", how="FAUST_r test_pairs.txt"))
    records = []
    for pair in pairs:
        from shapediffs.mesh import load_mesh

        lm, held_t, held_s = landmark_split(pair, load_mesh(pair.source), args.points)
        rec = {"pair": pair.name, "landmarks": int(lm.shape[0]), "held_out": int(held_t.size)}
        for name, given in (("without", None), ("with", lm)):
            M, res, seconds, peak = run(pair, given)
            held = geodesic_errors(M, res.p2p, held_s, target_vertices=held_t)
            every = geodesic_errors(M, res.p2p, pair.truth, target_vertices=pair.target_vertices)
            rec[name] = {
                "held_out_mean_x100": round(100 * float(held.mean()), 3),
                "all_points_mean_x100": round(100 * float(every.mean()), 3),
                "landmarks_exact": bool(np.array_equal(res.p2p[lm[:, 1]], lm[:, 0])),
                "seconds": round(seconds, 3),
                "fit_s": round(float(res.seconds["fit"]), 3),
                "peak_traced_mib": round(peak / 2**20, 1),
            }
        records.append(rec)
        print(json.dumps(rec), flush=True)
    out = {"points": args.points, "pairs": records, "machine": "shared 2-core machine, one BLAS thread, nice 5"}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
