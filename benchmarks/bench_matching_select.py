#!/usr/bin/env python
"""Refinements as candidates: which ground-truth-free energy picks the better final map (ours only).

    python benchmarks/bench_matching_select.py [--sets faust scape tosca] [--n 20 10 12] [--out FILE]
    python benchmarks/bench_matching_select.py --summary [--out FILE]   # the table of docs/matching.md
    python benchmarks/bench_matching_select.py --timing 2 [--out FILE]  # match() in the variants of TIMED
    python benchmarks/bench_matching_select.py --zoomout-samples 2000 1000 [--summary]  # sampled ZoomOut

Per pair of the matching benchmark: the candidate initial maps of ``match`` (``fit``, ``orient5``, and the
mirror image ``mirror``), each refined both ways to 110 functions (``discrete``: Discrete Optimization
30 -> 60 on samples, then ZoomOut 60 -> 110; ``zoomout``: ZoomOut 30 -> 110), and for every final map
its mean geodesic error x100 on 1000 ground-truth points and the energies of ``candidates_energies``.
One JSON line per pair is appended to ``--out`` as it finishes (a rerun skips the pairs already there).
``--summary`` reads those lines and writes, per data set and candidate set, the mean error of the map each
energy picks (among the maps whose reversed area is below 1/2, as ``match`` does), of each candidate always,
and of the best one per pair (an oracle), to ``--out`` with the suffix ``.summary.json``.
``--timing R`` times ``match`` on FAUST_r tr_reg_002 <- tr_reg_007 (the benchmark's speed pair) with its
defaults, with ``competing=()``, with ``refine_for=None`` and with ``faithful=FaithfulOptions()`` (:data:`TIMED`),
in turn, ``R`` times each
(wall and CPU seconds of the process: on a loaded machine the CPU seconds compare better), with the load
average before each run, to ``--out`` with the suffix ``.timing.json``.

``--zoomout-samples N [N ...]`` (one line per pair to ``--out``, default ``results/matching_select_samples.jsonl``):
the same four maps (``fit`` / ``orient5`` x ``discrete`` / ``zoomout``) with every ZoomOut iteration but the
last on ``N`` farthest-point samples per mesh (the late competition of an earlier ``match``, before the
kept map's continuation over every vertex), named ``fit/discrete@N``, ...; their errors, seconds and the
energies (coverage, reversed area, spectral residual). ``--summary`` of that file (``--out`` it)
adds the maps over every vertex from ``results/matching_select.jsonl`` and writes, per data set and ZoomOut
sample count, the mean error of the map each rule picks from the four.
"""

from __future__ import annotations

import argparse
import dataclasses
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
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra


def graph(mesh):
    e = mesh.edges
    w = np.linalg.norm(mesh.vertices[e[:, 0]] - mesh.vertices[e[:, 1]], axis=1)
    n = mesh.n_vertices
    return sp.coo_matrix((np.r_[w, w], (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])), shape=(n, n)).tocsr()


def energies(C, T, BM, BN, ctx) -> dict:
    from shapediffs.matching.candidates import reversed_area, spectral_residual
    from shapediffs.matching.convert import fmap_to_p2p

    a_M = BM.operators.mass_diagonal
    hit = np.zeros(BM.n_vertices, bool)
    hit[T] = True
    out = {
        "spectral": spectral_residual(C, T, BM, BN),
        "coverage": -float(a_M[hit].sum() / a_M.sum()),
        "reversed": reversed_area(BM.mesh, BN.mesh, T),
    }
    # geodesic distortion on farthest-point samples of N (edge-graph distances, unit-area meshes)
    s = ctx["samples_N"]
    d_N = ctx["dN"]
    d_M = dijkstra(ctx["gM"], indices=T[s])[:, T[s]]
    off = ~np.eye(s.size, dtype=bool)
    out["geodesic"] = float(np.abs(d_M - d_N)[off].mean() / d_N[off].mean())
    # edge stretch of T (unit area): mean |log(|T a - T b| / |a - b|)| over target edges, collapsed edges at log 1e-3
    e = BN.mesh.edges
    ln = np.linalg.norm(BN.mesh.vertices[e[:, 0]] - BN.mesh.vertices[e[:, 1]], axis=1)
    lm = np.linalg.norm(BM.mesh.vertices[T[e[:, 0]]] - BM.mesh.vertices[T[e[:, 1]]], axis=1)
    out["stretch"] = float(np.abs(np.log(np.maximum(lm / ln, 1e-3))).mean())
    # cycle through the reverse map of C^T (M -> N): area-weighted mean Euclidean displacement on M
    T12 = fmap_to_p2p(C.T.copy(), BN, BM)
    back = T[T12]
    out["cycle"] = float(a_M @ np.linalg.norm(BM.mesh.vertices[back] - BM.mesh.vertices, axis=1))
    # Laplacian commutativity of C (eigenvalues scaled by the largest in use)
    k = C.shape[0]
    lm_, ln_ = BM.eigenvalues[:k], BN.eigenvalues[:k]
    top = max(lm_[-1], ln_[-1])
    out["lapcomm"] = float(np.linalg.norm(C * lm_[None, :] / top - ln_[:, None] / top * C) ** 2)
    out["orth"] = float(np.linalg.norm(C.T @ C - np.eye(k)) ** 2)
    return {k: round(v, 6) for k, v in out.items()}


def run_pair(pair) -> dict:
    from shapediffs.bases import lb_basis
    from shapediffs.matching.candidates import self_symmetry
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
    fits = fit_fmaps(BM, BN, *D, [o.fit, fit5])
    cands = {"fit": fits[0], "orient5": fits[1], "mirror": fits[0] @ self_symmetry(BM, D[0], o.fit)}
    smp, zsmp = sample_pair(BM, BN, o.samples, "probe"), None  # ZoomOut over every vertex
    ctx = {"gM": graph(BM.mesh), "samples_N": farthest_point_samples(BN.mesh.vertices, 100)}
    ctx["dN"] = dijkstra(graph(BN.mesh), indices=ctx["samples_N"])[:, ctx["samples_N"]]
    maps, en, secs = {}, {}, {}
    for name, C0 in cands.items():
        t0 = time.perf_counter()
        C, _ = discrete_zoomout(C0, BM, BN, 60, step=2, samples=smp, final_map=False)
        C, T = zoomout(C, BM, BN, 110, step=5, samples=zsmp)
        secs[f"{name}/discrete"] = time.perf_counter() - t0
        maps[f"{name}/discrete"] = (C, T)
        t0 = time.perf_counter()
        maps[f"{name}/zoomout"] = zoomout(C0, BM, BN, 110, step=5, samples=zsmp)
        secs[f"{name}/zoomout"] = time.perf_counter() - t0
    for key, (C, T) in maps.items():
        en[key] = energies(C, T, BM, BN, ctx)
    err = mr.sampled_errors(pair, {k: T for k, (_, T) in maps.items()}, geodesics="heat")
    return {"pair": pair.name, "errors": err, "energies": en, "seconds": {k: round(v, 3) for k, v in secs.items()}}


def run_pair_sampled(pair, counts) -> dict:
    """The four maps of ``run_pair`` (without the mirror) with ZoomOut on ``counts`` samples: errors, energies."""
    from shapediffs.bases import lb_basis
    from shapediffs.matching.candidates import reversed_area, spectral_residual
    from shapediffs.matching.discrete import discrete_zoomout
    from shapediffs.matching.fit import fit_fmaps
    from shapediffs.matching.pipeline import MatchOptions, _descriptors, unit_area_basis
    from shapediffs.matching.quality import coverage
    from shapediffs.matching.refine import zoomout
    from shapediffs.matching.sampling import sample_pair
    from shapediffs.mesh import load_mesh

    o = MatchOptions()
    M, N = load_mesh(pair.source), load_mesh(pair.target)
    BM, BN = unit_area_basis(lb_basis(M, 128)), unit_area_basis(lb_basis(N, 128))
    D = (_descriptors(BM, o, None), _descriptors(BN, o, None))
    fit5 = dataclasses.replace(o.fit, w_orient=5 * o.fit.w_orient)
    fits = dict(zip(("fit", "orient5"), fit_fmaps(BM, BN, *D, [o.fit, fit5]), strict=True))
    smp = sample_pair(BM, BN, o.samples, "probe")
    maps, secs = {}, {}
    for name, C0 in fits.items():
        t0 = time.perf_counter()
        Cd, _ = discrete_zoomout(C0, BM, BN, o.k_discrete, step=o.discrete_step, samples=smp, final_map=False)
        first = time.perf_counter() - t0
        for count in counts:
            zs = sample_pair(BM, BN, count, "probe")
            for how, C in (("discrete", Cd), ("zoomout", C0)):
                t0 = time.perf_counter()
                maps[f"{name}/{how}@{count}"] = zoomout(C, BM, BN, o.k_final, step=o.step, samples=zs)
                secs[f"{name}/{how}@{count}"] = time.perf_counter() - t0 + (first if how == "discrete" else 0.0)
    en = {
        k: {
            "coverage": coverage(BM, T),
            "reversed": reversed_area(BM.mesh, BN.mesh, T),
            "spectral": spectral_residual(C, T, BM, BN),
        }
        for k, (C, T) in maps.items()
    }
    err = mr.sampled_errors(pair, {k: T for k, (_, T) in maps.items()}, geodesics="heat")
    return {"pair": pair.name, "errors": err, "energies": en, "seconds": {k: round(v, 3) for k, v in secs.items()}}


def summarize_sampled(records: list, full: dict) -> dict:
    """Per data set and sample count (``"all"``: every vertex, from ``full``, the records of ``run_pair`` by
    pair): the mean error of the map picked from the four by coverage (as ``match``) and by the spectral
    residual, among those whose reversed area is below 1/2; of the two Discrete Optimization maps by the
    residual (close to the default without competing refinements); and the best of the four per pair (an
    oracle)."""
    four = [f"{c}/{r}" for c in ("fit", "orient5") for r in ("discrete", "zoomout")]
    out = {}
    for s in dict.fromkeys(r["set"] for r in records):
        R = [r for r in records if r["set"] == s]
        counts = sorted({k.split("@")[1] for k in R[0]["errors"]}, key=int)
        row = {"pairs": len(R)}
        for count in ["all", *counts]:
            rows = []
            for r in R:
                if count == "all":
                    f = full[r["pair"]]
                    en = {k: {**f["energies"][k], "coverage": -f["energies"][k]["coverage"]} for k in four}
                    rows.append(({k: f["errors"][k] for k in four}, en))
                else:
                    rows.append(
                        (
                            {k: r["errors"][f"{k}@{count}"] for k in four},
                            {k: r["energies"][f"{k}@{count}"] for k in four},
                        )
                    )

            def mean_pick(keys, score, rows=rows):
                """Mean error of the map of largest ``score`` among ``keys`` (reversed area below 1/2)."""
                picked = []
                for err, en in rows:
                    kept = [k for k in keys if en[k]["reversed"] < 0.5] or keys
                    picked.append(err[max(kept, key=lambda k, en=en: score(en[k]))])
                return round(float(np.mean(picked)), 2)

            row[count] = {
                "coverage": mean_pick(four, lambda e: e["coverage"]),
                "spectral": mean_pick(four, lambda e: -e["spectral"]),
                "discrete only (spectral)": mean_pick(four[::2], lambda e: -e["spectral"]),
                "oracle": round(float(np.mean([min(err.values()) for err, _ in rows])), 2),
            }
        out[s] = row
    return out


#: Candidate sets: the old default (the two fits through Discrete Optimization), the new one (both ways).
CANDIDATE_SETS = {
    "discrete only": ["fit/discrete", "orient5/discrete"],
    "both refinements": ["fit/discrete", "orient5/discrete", "fit/zoomout", "orient5/zoomout"],
    "with mirror": [f"{c}/{r}" for c in ("fit", "orient5", "mirror") for r in ("discrete", "zoomout")],
}


def pick(rec: dict, keys: list, energy: str) -> str:
    en = rec["energies"]
    kept = [k for k in keys if en[k]["reversed"] < 0.5] or keys
    return min(kept, key=lambda k: en[k][energy])


def summarize(records: list) -> dict:
    names = list(records[0]["energies"][next(iter(records[0]["energies"]))])
    out = {}
    for s in dict.fromkeys(r["set"] for r in records):
        R = [r for r in records if r["set"] == s]
        row = {"pairs": len(R), "always": {}, "sets": {}}
        for k in CANDIDATE_SETS["with mirror"]:
            row["always"][k] = round(float(np.mean([r["errors"][k] for r in R])), 2)
        for name, keys in CANDIDATE_SETS.items():
            row["sets"][name] = {
                "oracle": round(float(np.mean([min(r["errors"][k] for k in keys) for r in R])), 2),
                **{e: round(float(np.mean([r["errors"][pick(r, keys, e)] for r in R])), 2) for e in names},
            }
        out[s] = row
    return out


#: The variants ``--timing`` runs: the default (``refine_for=("fit",)``: both fits through the competing
#: ZoomOut stage, the first fit also through Discrete Optimization), without the competing ZoomOut stage
#: (``competing=()``: both fits through Discrete Optimization alone) and with both fits through both first
#: stages (``refine_for=None``), and the default followed by the faithful refinement (``faithful``:
#: ``FaithfulOptions()``, made in :func:`timing`).
TIMED = {
    "default": {},
    "competing=()": {"competing": ()},
    "refine_for=None": {"refine_for": None},
    "faithful=FaithfulOptions()": {"faithful": "FaithfulOptions()"},
}


def timing(repeat: int) -> list:
    from shapediffs.matching.faithful import FaithfulOptions
    from shapediffs.matching.pipeline import MatchOptions, match
    from shapediffs.mesh import load_mesh

    M, N = load_mesh(data.FAUST / "tr_reg_002.off"), load_mesh(data.FAUST / "tr_reg_007.off")
    made = {"FaithfulOptions()": FaithfulOptions()}
    runs = []
    for _ in range(repeat):
        for name, changes in TIMED.items():
            options = MatchOptions(**{k: made.get(v, v) if isinstance(v, str) else v for k, v in changes.items()})
            load = os.getloadavg()[0]
            t0, c0 = time.perf_counter(), time.process_time()
            res = match(M, N, options=options)
            total, cpu = time.perf_counter() - t0, time.process_time() - c0
            runs.append(
                {
                    "variant": name,
                    "load": round(load, 2),
                    "total_s": round(total, 2),
                    "cpu_s": round(cpu, 2),
                    "stages_s": {k: round(v, 2) for k, v in res.seconds.items()},
                    "chosen": res.chosen,
                }
            )
            print(json.dumps(runs[-1]), flush=True)
    return runs


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--sets", nargs="+", default=["faust", "scape", "tosca"])
    p.add_argument("--n", nargs="+", type=int, default=[20, 10, 12])
    p.add_argument("--only", nargs="*", default=None, help="pair names to run (default: all)")
    p.add_argument("--out", type=Path, default=HERE / "results" / "matching_select.jsonl")
    p.add_argument("--summary", action="store_true", help="summarise the records of --out; run nothing")
    p.add_argument("--timing", type=int, metavar="R", help="time match() in each variant of TIMED, R times each")
    p.add_argument("--zoomout-samples", type=int, nargs="+", metavar="N", help="the four maps with sampled ZoomOut")
    args = p.parse_args(argv)
    if args.zoomout_samples and args.out == p.get_default("out"):
        args.out = HERE / "results" / "matching_select_samples.jsonl"
    if args.timing:
        runs = timing(args.timing)
        args.out.with_suffix(".timing.json").write_text(json.dumps(runs, indent=1) + "\n")
        return
    if args.summary:
        records = [json.loads(line) for line in args.out.read_text().splitlines() if line.strip()]
        if args.zoomout_samples:
            full = HERE / "results" / "matching_select.jsonl"
            by_pair = {json.loads(line)["pair"]: json.loads(line) for line in full.read_text().splitlines() if line}
            summary = summarize_sampled(records, by_pair)
            args.out.with_suffix(".summary.json").write_text(json.dumps(summary, indent=1) + "\n")
            print(json.dumps(summary, indent=1))
            return
        summary = summarize(records)
        args.out.with_suffix(".summary.json").write_text(json.dumps(summary, indent=1) + "\n")
        for s, row in summary.items():
            print(f"{s} ({row['pairs']} pairs)")
            for name, picked in row["sets"].items():
                print(f"  {name:17s} " + " ".join(f"{e}={v}" for e, v in picked.items()))
        return
    done = set()
    if args.out.exists():
        done = {json.loads(line)["pair"] for line in args.out.read_text().splitlines() if line.strip()}
    get = {"faust": data.faust_pairs, "scape": data.scape_pairs, "tosca": data.tosca_pairs}
    for s, n in zip(args.sets, args.n, strict=True):
        for pair in get[s](n):
            if pair.name in done or (args.only and pair.name not in args.only):
                continue
            rec = {
                "set": s,
                **(run_pair_sampled(pair, args.zoomout_samples) if args.zoomout_samples else run_pair(pair)),
            }
            with args.out.open("a") as fh:
                fh.write(json.dumps(rec) + "\n")
            print(s, rec["pair"], rec["errors"], flush=True)


if __name__ == "__main__":
    main()
