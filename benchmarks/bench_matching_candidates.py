#!/usr/bin/env python
"""Candidate initial maps and ground-truth-free energies: which energy picks the better candidate.

    python benchmarks/bench_matching_candidates.py faust 10 build/cand.jsonl   # one line per pair, appended
    python benchmarks/bench_matching_candidates.py --summarize build/cand.jsonl [more.jsonl] \
        --out benchmarks/results/matching_candidates.json

Per pair (FAUST_r test pairs, SCAPE_r poses i / i+10, TOSCA within-class; ``_matching_data``), on the
unit-area bases ``match`` uses, four initial maps: ``default`` (the fit of ``MatchOptions()``), ``flip``
(its mirror image ``C S``, ``candidates.self_symmetry``), ``k20`` (a 20 x 20 fit, zero-padded) and
``orient5`` (the fit with ``w_orient=5``). Each is refined as ``match`` refines (Discrete Optimization to
60 functions on 1000 samples, then ZoomOut to 110); at both points ("mid" after the first stage, "fin"
at the end) the energies below are recorded with the mean geodesic error x100 of the final map on 1000
random ground-truth points:

``spectral``  ``candidates.spectral_residual`` (the ZoomOut energy);
``dirichlet`` mean Dirichlet energy of the first 50 pulled-back eigenfunctions over their eigenvalues;
``descr``     descriptor residual ``||D_N - D_M[T]||^2 / ||D_N||^2`` (area-weighted);
``reversed``  ``candidates.reversed_area``;
``stretch``   total length of the mapped edges over the total edge length;
``orth``, ``uncovered`` orthogonality of the pointwise map's functional map, the source area not hit.

``--summarize`` pools the pair lines: for each candidate set and energy, how often the energy ranks two
candidates whose errors differ by more than 0.5 correctly, and the mean error of the candidate it picks
(the lowest energy among those with ``mid_reversed < 0.5``), per data set.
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

import numpy as np

ENERGIES = ("spectral", "dirichlet", "descr", "reversed", "stretch")
SETS = (("default", "orient5"), ("default", "k20"), ("default", "flip"), ("default", "k20", "orient5", "flip"))


def energies(BM, BN, D_M, D_N, T, C, tag):
    from shapediffs.matching.candidates import reversed_area, spectral_residual
    from shapediffs.matching.convert import p2p_to_fmap

    aN, aM = BN.operators.mass_diagonal, BM.operators.mass_diagonal
    f = BM.eigenvectors[T, 1:50]
    out = {
        tag + "dirichlet": float(np.mean(np.einsum("ij,ij->j", f, BN.operators.stiffness @ f) / BM.eigenvalues[1:50]))
    }
    r = D_N - D_M[T]
    out[tag + "descr"] = float(np.einsum("i,ij,ij->", aN, r, r) / np.einsum("i,ij,ij->", aN, D_N, D_N))
    out[tag + "spectral"] = spectral_residual(C, T, BM, BN)
    kk = C.shape[0]
    Cp = p2p_to_fmap(T, BM, BN, kk, kk)
    out[tag + "orth"] = float(np.sum((Cp.T @ Cp - np.eye(kk)) ** 2) / kk)
    hit = np.zeros(BM.n_vertices, bool)
    hit[T] = True
    out[tag + "uncovered"] = float(aM[~hit].sum())
    xM, xN, E = BM.mesh.vertices, BN.mesh.vertices, BN.mesh.edges
    lN = np.linalg.norm(xN[E[:, 0]] - xN[E[:, 1]], axis=1)
    lM = np.linalg.norm(xM[T[E[:, 0]]] - xM[T[E[:, 1]]], axis=1)
    out[tag + "stretch"] = float(np.sum(lM) / np.sum(lN))
    out[tag + "reversed"] = reversed_area(BM.mesh, BN.mesh, T)
    return out


def run(which: str, n: int, out: Path):
    import _matching_data as data
    import _matching_run as mr

    from shapediffs.bases import lb_basis
    from shapediffs.matching.candidates import self_symmetry
    from shapediffs.matching.convert import fmap_to_p2p
    from shapediffs.matching.descriptors import wks
    from shapediffs.matching.discrete import discrete_zoomout
    from shapediffs.matching.fit import FitOptions, fit_fmap
    from shapediffs.matching.pipeline import MatchOptions, unit_area_basis
    from shapediffs.matching.refine import zoomout
    from shapediffs.matching.sampling import sample_pair
    from shapediffs.mesh import load_mesh

    pairs = {"faust": data.faust_pairs, "scape": data.scape_pairs, "tosca": data.tosca_pairs}[which](n)
    opts = MatchOptions()
    for p in pairs:
        t0 = time.time()
        BM = unit_area_basis(lb_basis(load_mesh(p.source), 128, solver="auto"))
        BN = unit_area_basis(lb_basis(load_mesh(p.target), 128, solver="auto"))
        D_M, D_N = wks(BM, 100)[:, ::2], wks(BN, 100)[:, ::2]
        C0 = fit_fmap(BM, BN, D_M, D_N, opts.fit)
        inits = {
            "default": C0,
            "flip": C0 @ self_symmetry(BM, D_M, opts.fit),
            "k20": np.pad(fit_fmap(BM, BN, D_M, D_N, FitOptions(k_source=20, k_target=20)), ((0, 10), (0, 10))),
            "orient5": fit_fmap(BM, BN, D_M, D_N, dataclasses.replace(opts.fit, w_orient=5.0)),
        }
        smp = sample_pair(BM, BN, 1000, "candidates")
        rec, maps = {"pair": p.name, "set": which}, {}
        for name, C in inits.items():
            C60, _ = discrete_zoomout(C, BM, BN, 60, step=2, samples=smp, final_map=False)
            T60 = fmap_to_p2p(C60, BM, BN)
            Cf, Tf = zoomout(C60, BM, BN, 110, step=5)
            maps[name] = Tf
            rec[name] = {**energies(BM, BN, D_M, D_N, T60, C60, "mid_"), **energies(BM, BN, D_M, D_N, Tf, Cf, "fin_")}
        sub = np.random.default_rng(0).choice(p.truth.size, min(1000, p.truth.size), replace=False)
        q = dataclasses.replace(p, target_vertices=p.target_vertices[sub], truth=p.truth[sub], sym=None)
        ev = mr.score(q, maps, geodesics="flip")
        for name in maps:
            rec[name]["err"] = float(100 * ev[name]["errors"].mean())
        rec["s"] = time.time() - t0
        print(json.dumps(rec), flush=True)
        with open(out, "a") as fh:
            fh.write(json.dumps(rec) + "\n")


def summarize(files, out: Path | None):
    recs = [json.loads(line) for f in files for line in Path(f).read_text().splitlines() if line.strip()]
    summary = {"pairs": {s: sum(r["set"] == s for r in recs) for s in sorted({r["set"] for r in recs})}, "sets": {}}
    for cset in SETS:
        table = {}
        for stage, e in itertools.product(("mid_", "fin_"), ENERGIES):
            row = {}
            for ds in [*summary["pairs"], "all"]:
                rs = [r for r in recs if ds in ("all", r["set"])]
                right = n = 0
                picked = []
                for r in rs:
                    for a, b in itertools.combinations(cset, 2):
                        if abs(r[a]["err"] - r[b]["err"]) > 0.5:
                            n += 1
                            right += (r[a][stage + e] < r[b][stage + e]) == (r[a]["err"] < r[b]["err"])
                    kept = [c for c in cset if r[c]["mid_reversed"] < 0.5] or list(cset)
                    picked.append(r[min(kept, key=lambda c, r=r: r[c][stage + e])]["err"])
                row[ds] = {"right": right, "compared": n, "picked_mean_x100": round(float(np.mean(picked)), 3)}
            table[stage + e] = row
        oracle = {
            ds: round(float(np.mean([min(r[c]["err"] for c in cset) for r in recs if ds in ("all", r["set"])])), 3)
            for ds in [*summary["pairs"], "all"]
        }
        default = {
            ds: round(float(np.mean([r["default"]["err"] for r in recs if ds in ("all", r["set"])])), 3)
            for ds in [*summary["pairs"], "all"]
        }
        summary["sets"]["+".join(cset)] = {"energies": table, "oracle_mean_x100": oracle, "default_mean_x100": default}
    summary["records"] = recs
    text = json.dumps(summary, indent=1)
    if out is not None:
        out.write_text(text + "\n")
    for name, s in summary["sets"].items():
        print(name, "default", s["default_mean_x100"], "oracle", s["oracle_mean_x100"])
        for e, row in s["energies"].items():
            print(
                f"  {e:14s}",
                "  ".join(f"{ds} {v['right']}/{v['compared']} -> {v['picked_mean_x100']}" for ds, v in row.items()),
            )


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("args", nargs="*", help="DATASET N OUT.jsonl, or the jsonl files with --summarize")
    p.add_argument("--summarize", action="store_true")
    p.add_argument("--out", type=Path)
    a = p.parse_args(argv)
    if a.summarize:
        summarize(a.args, a.out)
    else:
        which, n, out = a.args
        run(which, int(n), Path(out))


if __name__ == "__main__":
    main()
