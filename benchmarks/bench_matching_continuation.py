#!/usr/bin/env python
"""Cheaper continuations of the default refinement: their errors against the default's, pair by pair (ours only).

    python benchmarks/bench_matching_continuation.py --set faust --pairs 12 [--start 0] [--variants base ring2 ...]
    python benchmarks/bench_matching_continuation.py --summary      # means per data set over the pairs run

Per pair of the matching benchmark (``_matching_data``: the first ``--pairs`` FAUST_r test pairs, SCAPE_r pose i
with i + 10, TOSCA within-class pairs), the bases are computed once and ``match`` runs with each variant's
``MatchOptions`` (:data:`VARIANTS`: the default ``base``; ZoomOut 60 -> 110 on farthest-point samples; 10
functions per ZoomOut iteration; 3 per Discrete Optimization iteration; the continuation searching rings
around the previous matches), in alternating order from pair to pair. Each variant's mean geodesic error x100
at every ground-truth point (``_matching_run.score``) and the seconds of its refine stage are appended to
``--out`` (default ``results/matching_continuation.jsonl``), one JSON line per pair, as it finishes.
``--summary`` prints, per data set, the number of pairs and each variant's mean error and refine seconds over
the pairs where it ran, and the pairs where it is more than 0.3 worse than ``base``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

VARIANTS = {
    "base": {},
    "zs2000": {"zoomout_samples": 2000},
    "zs1000": {"zoomout_samples": 1000},
    "step10": {"step": 10},
    "d3": {"discrete_step": 3},
    "ring2": {"continuation_ring": 2},
    "ring3": {"continuation_ring": 3},
}
DEFAULT_OUT = HERE / "results" / "matching_continuation.jsonl"


def run(args) -> None:
    import _matching_data as data
    import _matching_run as mr

    from shapediffs.bases import lb_basis
    from shapediffs.matching.pipeline import MatchOptions, match
    from shapediffs.mesh import load_mesh

    pick = {"faust": data.faust_pairs, "scape": data.scape_pairs, "tosca": data.tosca_pairs}[args.set]
    k = MatchOptions().basis_sizes()
    for i, pair in enumerate(pick(args.start + args.pairs)[args.start :]):
        a, b = load_mesh(pair.source), load_mesh(pair.target)
        BM, BN = lb_basis(a, max(k), solver="auto"), lb_basis(b, max(k), solver="auto")
        maps, seconds = {}, {}
        for name in args.variants if i % 2 == 0 else args.variants[::-1]:
            res = match(a, b, options=MatchOptions(**VARIANTS[name]), source_basis=BM, target_basis=BN)
            maps[name], seconds[name] = res.p2p, res.seconds["refine"]
        ev = mr.score(pair, maps)
        line = {"set": args.set, "pair": pair.name}
        for name in args.variants:
            line[name] = {"err": round(100 * float(ev[name]["errors"].mean()), 4), "refine_s": round(seconds[name], 3)}
        with open(args.out, "a") as fh:
            fh.write(json.dumps(line) + "\n")
        print(json.dumps(line), flush=True)


def summary(path: Path) -> None:
    lines = [json.loads(s) for s in path.read_text().splitlines() if s.strip()]
    for name in dict.fromkeys(line["set"] for line in lines):
        rows = [r for r in lines if r["set"] == name]
        variants = [v for v in VARIANTS if any(v in r for r in rows)]
        print(f"{name}:")
        for v in variants:
            both = [r for r in rows if v in r and "base" in r]
            err, base = np.mean([r[v]["err"] for r in both]), np.mean([r["base"]["err"] for r in both])
            ratio = np.mean([r[v]["refine_s"] / r["base"]["refine_s"] for r in both])
            worse = [
                f"{r['pair']} {r['base']['err']:.2f} -> {r[v]['err']:.2f}"
                for r in both
                if r[v]["err"] > r["base"]["err"] + 0.3
            ]
            head = f"  {v:7s} {len(both):2d} pairs: mean {err:.2f} (base {base:.2f})"
            print(f"{head}, refine s / base {ratio:.2f}; worse: {worse}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--set", choices=("faust", "scape", "tosca"), default="faust")
    p.add_argument("--pairs", type=int, default=12)
    p.add_argument("--start", type=int, default=0, help="skip this many pairs of the set first")
    p.add_argument("--variants", nargs="+", choices=tuple(VARIANTS), default=["base", "ring2", "ring3"])
    p.add_argument("--out", type=Path, default=DEFAULT_OUT)
    p.add_argument("--summary", action="store_true", help="print the means of --out; run nothing")
    args = p.parse_args(argv)
    if args.summary:
        summary(args.out)
    else:
        run(args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
