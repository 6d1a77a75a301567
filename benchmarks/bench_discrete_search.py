#!/usr/bin/env python
"""Discrete Optimization's pointwise search in ``k`` dimensions against the search of the stacked rows.

    python benchmarks/bench_discrete_search.py [--pairs faust scape] [--repeat 4] [--out FILE]

``shapediffs.matching.discrete`` ranks ``|Y_j|^2 - 2 x . v_j`` in the ``k`` dimensions of the query vertex's
``Phi`` row (``shapediffs.maps.least_scores``). The reference here is the search its energies define: the
nearest stacked row ``Y_j`` (``2k + 1`` columns) of each stacked query row ``X_i``
(``shapediffs.maps.nearest_neighbors``). Per pair (FAUST_r tr_reg_002 <- tr_reg_007, the speed pair of
``bench_matching.py``; SCAPE_r mesh052 <- mesh053), ``match`` with its defaults runs with each search in turn,
alternately ``--repeat`` times (wall and CPU seconds of the process, the refine stage's seconds, the load
average before each run), and the two point-to-point maps are compared. Results to ``--out`` (JSON).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

import _matching_data as data
import bench_common as bc
import numpy as np

PAIRS = {
    "faust": (data.FAUST, "tr_reg_002", "tr_reg_007"),
    "scape": (data.SCAPE, "mesh052", "mesh053"),
}


def stacked_pointwise(C_ab, C_ba, basis_a, basis_b, k, w, queries, points, lam_a=None, lam_b=None):
    """The pointwise step of ``shapediffs.matching.discrete`` as the nearest stacked row (reference)."""
    from shapediffs.maps import nearest_neighbors

    phi_a = basis_a.eigenvectors[:, :k] if points is None else basis_a.eigenvectors[points, :k]
    x = basis_b.eigenvectors[queries, :k]
    p, q = phi_a @ C_ab.T, phi_a @ C_ba
    s = w.orthogonality + w.bijectivity
    X = [np.sqrt(s) * x, np.zeros((x.shape[0], 1)), np.sqrt(w.proper) * (x @ C_ab)]
    Y = [
        (w.orthogonality * p + w.bijectivity * q) / np.sqrt(s),
        np.sqrt(w.orthogonality * w.bijectivity / s * ((p - q) ** 2).sum(1))[:, None],
        np.sqrt(w.proper) * phi_a,
    ]
    if w.laplacian > 0:
        X.append(np.sqrt(w.laplacian) * ((x * lam_b) @ C_ab))
        Y.append(np.sqrt(w.laplacian) * (phi_a * lam_a))
    found = nearest_neighbors(np.hstack(X), np.hstack(Y))
    return found if points is None else points[found]


def first_stage(M, N, searches: dict, repeat: int) -> dict:
    """CPU seconds of Discrete Optimization's first stage as ``match`` runs it (each fitted candidate, 30 -> 60
    functions on 1000 farthest-point samples per mesh, no final map) with each search, alternately: the best
    and the median of ``repeat`` runs, and whether the refined maps agree."""
    import shapediffs.matching.discrete as discrete
    from shapediffs.bases import lb_basis
    from shapediffs.matching.descriptors import wks
    from shapediffs.matching.pipeline import MatchOptions, unit_area_basis
    from shapediffs.matching.sampling import sample_pair
    from shapediffs.matching.schedule import candidate_maps

    o = MatchOptions()
    BM, BN = (unit_area_basis(lb_basis(m, k, solver="auto")) for m, k in zip((M, N), o.basis_sizes(), strict=True))
    D = [wks(B.truncate(o.descriptor_k), o.n_descriptors)[:, :: o.descriptor_stride] for B in (BM, BN)]
    candidates = candidate_maps(BM, BN, D, None, o)
    samples = sample_pair(BM, BN, o.samples, "bench_discrete_search")
    seconds, maps = {label: [] for label in searches}, {}
    for i in range(repeat):
        for label in list(searches)[:: 1 if i % 2 == 0 else -1]:
            discrete._pointwise = searches[label]
            c0 = time.process_time()
            maps[label] = [
                discrete.discrete_zoomout(
                    C, BM, BN, o.k_discrete, step=o.discrete_step, weights=o.discrete, samples=samples, final_map=False
                )[0]
                for C in candidates.values()
            ]
            seconds[label].append(time.process_time() - c0)
    same = all(np.array_equal(a, b) for a, b in zip(*maps.values(), strict=True))
    return {
        "identical_maps": bool(same),
        "cpu_s": {
            label: {"best": round(min(v), 3), "median": round(float(np.median(v)), 3)} for label, v in seconds.items()
        },
    }


def run_pair(name: str, repeat: int) -> dict:
    import shapediffs.matching.discrete as discrete
    from shapediffs.matching.pipeline import match
    from shapediffs.mesh import load_mesh

    folder, a, b = PAIRS[name]
    M, N = load_mesh(folder / f"{a}.off"), load_mesh(folder / f"{b}.off")
    searches = {"k dimensions": discrete._pointwise, "stacked rows": stacked_pointwise}
    runs, maps = [], {}
    try:
        for i in range(repeat):
            for label in list(searches)[:: 1 if i % 2 == 0 else -1]:  # alternate which goes first
                discrete._pointwise = searches[label]
                load = os.getloadavg()[0]
                t0, c0 = time.perf_counter(), time.process_time()
                res = match(M, N)
                total, cpu = time.perf_counter() - t0, time.process_time() - c0
                maps[label] = res.p2p
                runs.append(
                    {"search": label, "load": round(load, 2), "total_s": round(total, 3), "cpu_s": round(cpu, 3)}
                )
                runs[-1]["refine_s"] = round(res.seconds["refine"], 3)
                bc.log(json.dumps(runs[-1]))
        stage = first_stage(M, N, searches, 3 * repeat)
    finally:
        discrete._pointwise = searches["k dimensions"]
    quantities = ("total_s", "cpu_s", "refine_s")
    of = {s: {q: [r[q] for r in runs if r["search"] == s] for q in quantities} for s in searches}
    best = {s: {q: min(v) for q, v in of[s].items()} for s in searches}
    median = {s: {q: float(np.median(v)) for q, v in of[s].items()} for s in searches}
    return {
        "pair": f"{a} <- {b}",
        "identical_p2p": bool(np.array_equal(maps["k dimensions"], maps["stacked rows"])),
        "best": best,
        "median": median,
        "stacked_over_k_dimensions": {
            "best": {q: round(best["stacked rows"][q] / best["k dimensions"][q], 3) for q in quantities},
            "median": {q: round(median["stacked rows"][q] / median["k dimensions"][q], 3) for q in quantities},
        },
        "first_stage": stage,
        "runs": runs,
    }


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--pairs", nargs="+", choices=sorted(PAIRS), default=["faust", "scape"])
    p.add_argument("--repeat", type=int, default=4, help="runs of match per search and pair (alternating)")
    p.add_argument("--out", type=Path, default=HERE / "results" / "discrete_search.json")
    args = p.parse_args(argv)
    out = {"command": " ".join(["python benchmarks/bench_discrete_search.py", *(argv or sys.argv[1:])])}
    out.update(machine=bc.machine_info(), loadavg_start=bc.loadavg(), pairs={})
    for name in args.pairs:
        msg = data.missing(PAIRS[name][0])
        out["pairs"][name] = {"skipped": msg} if msg else run_pair(name, args.repeat)
    out["loadavg_end"] = bc.loadavg()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1) + "\n")
    for name, r in out["pairs"].items():
        if "skipped" in r:
            bc.log(f"{name}: {r['skipped']}")
        else:
            bc.log(
                f"{name}: identical p2p {r['identical_p2p']}, stacked / k dimensions {r['stacked_over_k_dimensions']}"
            )


if __name__ == "__main__":
    main()
