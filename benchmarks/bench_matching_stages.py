#!/usr/bin/env python
"""First stages as candidates: which ground-truth-free energy, read after the first stage, picks the map to refine.

    python benchmarks/bench_matching_stages.py [--sets scape tosca faust] [--pairs 0:10 0:12 0:20] [--out FILE]
    python benchmarks/bench_matching_stages.py --sets tosca faust scape-holdout --pairs 12:30 20:40 0:10 \\
        --out benchmarks/results/matching_stages_holdout.jsonl --no-early-errors
    python benchmarks/bench_matching_stages.py --summary [--out FILE ...]   # the table of docs/matching.md

Per pair: the two candidate fits of ``match`` (``fit``; ``orient5``, 5 times the orientation weight), each
through two first stages to 60 functions on 1000 farthest-point samples per mesh (``discrete``: Discrete
Optimization, 2 functions per iteration; ``zoomout``: ZoomOut, 5 per iteration), named ``fit/discrete``, ...;
for each of the four, the energies of the pointwise map at 60 functions (``early``: over every vertex) and of
the map after ZoomOut 60 -> 110 over every vertex (``final``), and the mean geodesic error x100 of the final map
(``errors``) and of the map at 60 (``early_errors``, unless ``--no-early-errors``), on 1000 ground-truth points
(heat geodesics). Energies: ``coverage`` (fraction of the source's area hit), ``reversed`` (reversed area),
``spectral`` (the residual), ``geodesic`` (distortion of edge-graph distances between 100 farthest-point
samples of the target), ``stretch`` (mean ``|log|`` edge-length ratio), ``orth`` (``||C^T C - I||^2 / k``).
One JSON line per pair is appended to ``--out`` as it finishes (a rerun skips the pairs already there).

``--pairs A:B`` takes pairs A to B-1 of each set's list (``_matching_data``: FAUST_r ``test_pairs.txt``, TOSCA's
round-robin within-class pairs, SCAPE_r poses i and i+10); ``scape-holdout`` is SCAPE_r poses i and i+5, pairs
the benchmark does not run. ``--summary`` reads the ``--out`` files and prints, per data set, the mean final
error of the map each rule picks (the largest coverage, or the lowest of another energy, among the maps whose
reversed area is below 1/2) from each candidate set (every two, three or four of the maps;
``MatchOptions(refine_for=("fit",))`` makes ``fit/discrete + fit/zoomout + orient5/zoomout``), and how many
pairs decide between the rules.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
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
import _matching_run as mr
import numpy as np
from bench_matching_select import graph
from scipy.sparse.csgraph import dijkstra

STAGES = ("discrete", "zoomout")
FITS = ("fit", "orient5")
MAPS = [f"{c}/{s}" for c in FITS for s in STAGES]
ENERGIES = ("coverage", "spectral", "geodesic", "stretch", "orth")


def energies(C, T, BM, BN, ctx) -> dict:
    """The per-map energies of the module docstring, for ``C`` ``(k, k)`` and ``T: N -> M``."""
    from shapediffs.matching.candidates import reversed_area, spectral_residual
    from shapediffs.matching.quality import coverage

    out = {
        "spectral": spectral_residual(C, T, BM, BN),
        "coverage": coverage(BM, T),
        "reversed": reversed_area(BM.mesh, BN.mesh, T),
    }
    s = ctx["samples_N"]
    d_M = dijkstra(ctx["gM"], indices=T[s])[:, T[s]]
    off = ~np.eye(s.size, dtype=bool)
    out["geodesic"] = float(np.abs(d_M - ctx["dN"])[off].mean() / ctx["dN"][off].mean())
    e = BN.mesh.edges
    ln = np.linalg.norm(BN.mesh.vertices[e[:, 0]] - BN.mesh.vertices[e[:, 1]], axis=1)
    lm = np.linalg.norm(BM.mesh.vertices[T[e[:, 0]]] - BM.mesh.vertices[T[e[:, 1]]], axis=1)
    out["stretch"] = float(np.abs(np.log(np.maximum(lm / ln, 1e-3))).mean())
    k = C.shape[0]
    out["orth"] = float(np.linalg.norm(C.T @ C - np.eye(k)) ** 2 / k)
    return {key: round(v, 6) for key, v in out.items()}


def run_pair(pair, early_errors: bool) -> dict:
    from shapediffs.bases import lb_basis
    from shapediffs.matching.convert import fmap_to_p2p
    from shapediffs.matching.discrete import discrete_zoomout
    from shapediffs.matching.fit import fit_fmaps
    from shapediffs.matching.pipeline import MatchOptions, _descriptors, unit_area_basis
    from shapediffs.matching.refine import zoomout
    from shapediffs.matching.sampling import farthest_point_samples, sample_pair
    from shapediffs.mesh import load_mesh

    o = MatchOptions()
    M, N = load_mesh(pair.source), load_mesh(pair.target)
    BM, BN = unit_area_basis(lb_basis(M, 128)), unit_area_basis(lb_basis(N, 128))
    D = (_descriptors(BM, o, None), _descriptors(BN, o, None))
    fit5 = dataclasses.replace(o.fit, w_orient=5 * o.fit.w_orient)
    fits = dict(zip(FITS, fit_fmaps(BM, BN, *D, [o.fit, fit5]), strict=True))
    smp = sample_pair(BM, BN, 1000, "stages")
    ctx = {"gM": graph(BM.mesh), "samples_N": farthest_point_samples(BN.mesh.vertices, 100)}
    ctx["dN"] = dijkstra(graph(BN.mesh), indices=ctx["samples_N"])[:, ctx["samples_N"]]
    early, final, secs, E0, E1 = {}, {}, {}, {}, {}
    for name, C0 in fits.items():
        for how in STAGES:
            key = f"{name}/{how}"
            t = time.perf_counter()
            if how == "discrete":
                C, _ = discrete_zoomout(C0, BM, BN, 60, step=2, samples=smp, final_map=False)
            else:
                C, _ = zoomout(C0, BM, BN, 60, step=5, samples=smp, final_map=False)
            T = fmap_to_p2p(C, BM, BN)
            t1 = time.perf_counter()
            Cf, Tf = zoomout(C, BM, BN, 110, step=5, samples=None)
            secs[key] = [round(t1 - t, 3), round(time.perf_counter() - t1, 3)]
            early[key], final[key] = T, Tf
            E0[key], E1[key] = energies(C, T, BM, BN, ctx), energies(Cf, Tf, BM, BN, ctx)
    return {
        "pair": pair.name,
        "early_errors": mr.sampled_errors(pair, early, geodesics="heat") if early_errors else {},
        "errors": mr.sampled_errors(pair, final, geodesics="heat"),
        "early": E0,
        "final": E1,
        "seconds": secs,
    }


def pick(rec: dict, keys: list, energy: str, stage: str = "early") -> str:
    """The map of ``keys`` the rule keeps: largest coverage, or lowest ``energy``, among reversed area < 1/2."""
    en = rec[stage]
    kept = [k for k in keys if en[k]["reversed"] < 0.5] or keys
    sign = -1.0 if energy == "coverage" else 1.0
    return min(kept, key=lambda k: sign * en[k][energy])


def summarize(records: list) -> dict:
    """Per data set: mean final error of each map always, of the oracle, and of each rule on each candidate set;
    ``deciding``: pairs whose four final errors differ by more than 1 (the others cannot tell rules apart)."""
    out = {}
    for s in dict.fromkeys(r["set"] for r in records):
        R = [r for r in records if r["set"] == s]
        row = {
            "pairs": len(R),
            "deciding": sum(max(r["errors"].values()) - min(r["errors"].values()) > 1 for r in R),
            "always": {k: round(float(np.mean([r["errors"][k] for r in R])), 2) for k in MAPS},
            "sets": {},
        }
        for n in (2, 3, 4):
            for keys in itertools.combinations(MAPS, n):
                rules = {"oracle": round(float(np.mean([min(r["errors"][k] for k in keys) for r in R])), 2)}
                for stage in ("early", "final"):
                    for e in ENERGIES:
                        err = [r["errors"][pick(r, list(keys), e, stage)] for r in R]
                        rules[f"{stage} {e}"] = round(float(np.mean(err)), 2)
                row["sets"][" + ".join(keys)] = rules
        out[s] = row
    return out


#: The three maps of ``MatchOptions(refine_for=("fit",))``: ``orient5`` through ZoomOut's first stage only.
THREE_MAPS = "fit/discrete + fit/zoomout + orient5/zoomout"

#: The rows of the docs' table: (candidate set, rule) read from :func:`summarize`.
TABLE = [
    (
        "fit/discrete + orient5/discrete",
        "early spectral",
        "the two Discrete Optimization maps, residual (`competing=()`)",
    ),
    ("fit/discrete + orient5/discrete", "early coverage", "the two Discrete Optimization maps, coverage"),
    (
        THREE_MAPS,
        "early coverage",
        'the fit\'s two and `orient5/zoomout`, coverage (the default, `refine_for=("fit",)`)',
    ),
    (THREE_MAPS, "oracle", "the fit's two and `orient5/zoomout`, the best per pair (ground truth)"),
    (" + ".join(MAPS), "early coverage", "all four, coverage (`refine_for=None`)"),
    (" + ".join(MAPS), "early spectral", "all four, residual"),
    (" + ".join(MAPS), "early geodesic", "all four, geodesic distortion"),
    (" + ".join(MAPS), "early stretch", "all four, edge stretch"),
    (" + ".join(MAPS), "final coverage", "all four, coverage after the continuation (each map refined to 110)"),
    (" + ".join(MAPS), "oracle", "all four, the best per pair (ground truth)"),
]


def table(summary: dict) -> str:
    """A markdown table of :data:`TABLE`'s rules: mean final error per data set (pairs, deciding pairs)."""
    sets = list(summary)
    head = " | ".join(f"{s} ({summary[s]['pairs']}, {summary[s]['deciding']} deciding)" for s in sets)
    rows = [f"| rule | {head} |", "|---" * (len(sets) + 1) + "|"]
    for keys, rule, label in TABLE:
        rows.append(f"| {label} | " + " | ".join(f"{summary[s]['sets'][keys][rule]:.2f}" for s in sets) + " |")
    return "\n".join(rows)


def holdout_scape(n: int) -> list:
    """SCAPE_r pairs (pose 52+i, pose 57+i), ``i < n``: pairs the matching benchmark does not run."""
    return [
        data.vts_pair(data.SCAPE, f"mesh{52 + i:03d}", f"mesh{57 + i:03d}", how="SCAPE_r poses i, i+5")
        for i in range(n)
    ]


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--sets", nargs="+", default=["scape", "tosca", "faust"])
    p.add_argument("--pairs", nargs="+", default=["0:10", "0:12", "0:20"], help="A:B per set")
    p.add_argument("--out", type=Path, nargs="+", default=[HERE / "results" / "matching_stages.jsonl"])
    p.add_argument("--no-early-errors", action="store_true", help="skip the errors of the maps at 60 functions")
    p.add_argument("--summary", action="store_true", help="summarise the records of --out; run nothing")
    args = p.parse_args(argv)
    if args.summary:
        records = [json.loads(line) for f in args.out for line in f.read_text().splitlines() if line.strip()]
        summary = summarize(records)
        print(json.dumps(summary, indent=1))
        print(table(summary))
        return
    out = args.out[0]
    done = set()
    if out.exists():
        done = {json.loads(line)["pair"] for line in out.read_text().splitlines() if line.strip()}
    get = {
        "faust": data.faust_pairs,
        "scape": data.scape_pairs,
        "tosca": data.tosca_pairs,
        "scape-holdout": holdout_scape,
    }
    for s, span in zip(args.sets, args.pairs, strict=True):
        a, b = (int(x) for x in span.split(":"))
        for pair in get[s](b)[a:]:
            if pair.name in done:
                continue
            t0 = time.perf_counter()
            rec = {"set": s, **run_pair(pair, not args.no_early_errors)}
            rec["wall_s"], rec["load"] = round(time.perf_counter() - t0, 1), round(os.getloadavg()[0], 2)
            with out.open("a") as fh:
                fh.write(json.dumps(rec) + "\n")
            print(s, rec["pair"], rec["errors"], flush=True)


if __name__ == "__main__":
    main()
