#!/usr/bin/env python
"""Map estimation, side by side with pyfmaps: accuracy on FAUST_r / SCAPE_r / TOSCA, speed, scale.

    python benchmarks/bench_matching.py [--quick] [--out benchmarks/results/matching.json] [--only CASE ...]

Ours is ``shapediffs.matching.match`` with its defaults (``--competing`` with no value: with
``MatchOptions(competing=())``, the first stage of Discrete Optimization alone; ``--refine-for all``: with
``MatchOptions(refine_for=None)``, ``orient5`` through Discrete Optimization's first stage too; ``--sampled-last``:
with ``MatchOptions(sampled_last=True)``, the competing ZoomOut first stage all on samples); pyfmaps runs its
README pipeline (``_matching_run.py`` says call for call). Both maps are
scored by ``shapediffs.matching.evaluate`` with the same geodesics (default:
edge-flip geodesics, exact for nearby points) against the ``.vts`` ground
truth and, where the data set has it, the symmetric ``.sym.vts`` one (a map
closer to the mirror than to the truth counts as a left/right flip).

Cases (``--only`` takes any of them; default: all):

``faust``   the first ``--faust-pairs`` (20) pairs of FAUST_r ``test_pairs.txt``;
``scape``   ``--scape-pairs`` (10) SCAPE_r pairs (pose i with pose i+10);
``tosca``   ``--tosca-pairs`` (12) within-class TOSCA humans pairs (round-robin david / michael / victoria);
``large``   larger near-isometric pairs: ``--large-faust-pairs`` (2) FAUST pairs refined to >= 20K vertices, a
            horse-pose pair (8.4K, the target's vertices shuffled) and the 35K bunny scan against a perturbed,
            shuffled copy (pyfmaps only up to ``--large-pyfmaps-max`` = 30000 vertices);
``speed``   one FAUST pair end to end, per stage (best of ``--speed-repeat`` runs per tool, the tools in turn, each
            run in a fresh process after an untimed one; every run's seconds in ``runs_s``), beside each stage's floor;
``scale``   a FAUST pair refined to >= 50K vertices, ours only, in a fresh process: time and peak memory;
``refinements`` ours with each refinement / conversion (``_matching_run.REFINEMENT_VARIANTS``) on the first
            ``--refine-pairs`` (5) FAUST_r pairs, from shared bases;
``geodesics`` the default (edge-flip) geodesics against MMP and heat on 150 points of the first FAUST_r pair.

Results go to a JSON file (written after every case, atomically); a full run
of every case also rewrites the matching table of ``docs/benchmarks.md``
between its markers (``--table-from FILE`` rewrites it from a saved file).
``--quick`` runs every case on tiny generated meshes (smoke test), never
touching the docs. Generated meshes go to ``build/bench_matching/``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

# One BLAS / OpenMP thread per process for both tools unless the caller says otherwise: on a shared 2-core
# machine multi-threaded BLAS under contention is many times slower (docs/benchmarks.md). Set before numpy loads.
for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

import _matching_data as data
import _matching_records as mrec
import _matching_run as mr
import numpy as np

CASES = ("faust", "scape", "tosca", "large", "speed", "scale", "refinements", "geodesics")
DOCS = REPO / "docs" / "benchmarks.md"
BEGIN, END = "<!-- MATCH:BEGIN -->", "<!-- MATCH:END -->"
TARGETS = {"faust_mean_x100": 2.5, "faust_pair_max_x100": 8.0, "speedup_5k": 3.0, "speedup_large": 3.0}


def log(msg):
    print(f"[match {time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


def maxrss_mb():
    return round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1)


def pyfmaps_params(args):
    return mr.PYFMAPS_QUICK if args.quick else mr.PYFMAPS


#: Called with the results so far after every pair of a case (``main`` saves them: a stopped run keeps them).
CHECKPOINT = [lambda partial: None]


def run_pairs(pairs, args, *, geodesics="flip", pyfmaps_max=None):
    """Both tools on every pair (pyfmaps only up to ``pyfmaps_max`` target vertices); records and summary."""
    records, pooled = [], {"ours": [], "pyfmaps": []}
    for i, pair in enumerate(pairs):
        runs = {"ours": mr.guarded(mr.run_ours, pair)}
        if not args.no_pyfmaps and (pyfmaps_max is None or data._n_vertices(pair.target) <= pyfmaps_max):
            runs["pyfmaps"] = mr.guarded(lambda p: mr.run_pyfmaps(p, pyfmaps_params(args)), pair)
        ok = {k: v["T"] for k, v in runs.items() if "error" not in v}
        evs = mr.score(pair, ok, geodesics=geodesics) if ok else {}
        rec = {
            "pair": pair.name,
            "n_source": data._n_vertices(pair.source),
            "n_target": data._n_vertices(pair.target),
            "n_truth": int(pair.truth.size),
        }
        for k, run in runs.items():
            rec[k] = mrec.tool_record(run, evs.get(k))
            if k in evs:
                pooled[k].append(evs[k]["errors"])
        records.append(rec)
        msg = ", ".join(
            f"{k} {rec[k].get('mean_x100')} ({rec[k].get('total_s')} s)"
            if "error" not in rec[k]
            else f"{k} ERROR {rec[k]['error']}"
            for k in runs
        )
        log(f"  [{i + 1}/{len(pairs)}] {pair.name} ({rec['n_source']}/{rec['n_target']} v): {msg}")
        CHECKPOINT[0](
            {
                "partial": f"{i + 1} of {len(pairs)} pairs",
                "how": sorted({p.how for p in pairs}),
                "pairs": records,
                "summary": mrec.summarize(records, pooled),
            }
        )
    return {"how": sorted({p.how for p in pairs}), "pairs": records, "summary": mrec.summarize(records, pooled)}


# ---------------------------------------------------------------------------
# cases
# ---------------------------------------------------------------------------


def case_pairs(name, args, work):
    if args.quick:
        return run_pairs([data.generated_pair(362, work, seed={"faust": 0, "scape": 1, "tosca": 2}[name])], args)
    folder = {"faust": data.FAUST, "scape": data.SCAPE, "tosca": data.TOSCA}[name]
    if msg := data.missing(folder):
        return {"skipped": msg}
    pairs = {
        "faust": lambda: data.faust_pairs(args.faust_pairs),
        "scape": lambda: data.scape_pairs(args.scape_pairs),
        "tosca": lambda: data.tosca_pairs(args.tosca_pairs),
    }[name]()
    out = run_pairs(pairs, args)
    return out if args.pyfmaps_from is None else mrec.with_pyfmaps_from(out, name, args.pyfmaps_from, CASES)


def case_large(args, work):
    if args.quick:
        return run_pairs([data.generated_pair(642, work, seed=3)], args)
    pairs, skipped = [], []
    if msg := data.missing(data.FAUST):
        skipped.append(msg)
    else:
        for a, b in data.read_pairs(data.FAUST / "test_pairs.txt")[: args.large_faust_pairs]:
            pairs.append(data.subdivided_pair(a, b, 20000, work))
    if msg := data.missing(data.HORSE):
        skipped.append(msg)
    else:
        for s, t in ((1, 2),):
            pairs.append(
                data.shuffled_pair(
                    data.HORSE / f"{s}.obj",
                    data.HORSE / f"{t}.obj",
                    work,
                    name=f"horse{s}-horse{t}",
                    how="horse poses, target shuffled",
                    seed=s,
                )
            )
    if msg := data.missing(data.BUNNY):
        skipped.append(msg)
    else:
        b = data.BUNNY / "stanford-bunny.obj"
        pairs.append(
            data.shuffled_pair(
                b,
                b,
                work,
                name="bunny-perturbed",
                seed=0,
                noise=0.05,
                how="bunny scan vs a copy: vertices moved by N(0, 0.05 mean edge), shuffled",
            )
        )
    out = run_pairs(pairs, args, pyfmaps_max=args.large_pyfmaps_max)
    out["pyfmaps_max_vertices"] = args.large_pyfmaps_max
    if skipped:
        out["skipped"] = skipped
    return out


def case_speed(args, work):
    if args.quick:
        pair = data.generated_pair(362, work)
    elif msg := data.missing(data.FAUST):
        return {"skipped": msg}
    else:
        pair = data.faust_pairs(1)[0]
    tools = ["ours"] + ([] if args.no_pyfmaps else ["pyfmaps"])
    spec = {"source": str(pair.source), "target": str(pair.target), "ours_options": mr.OURS_OPTIONS}
    spec["pyfmaps"] = pyfmaps_params(args)
    runs, totals = {}, {tool: [] for tool in tools}
    for _ in range(args.speed_repeat):  # the tools in turn, so that a change of load reaches both
        for tool in tools:
            r = mr.speed_run(dict(spec, tool=tool))
            totals[tool].append(mrec.rounded(r["total_s"], 3))
            if tool not in runs or r["total_s"] < runs[tool]["total_s"]:
                runs[tool] = r
    for tool, best in runs.items():
        log(f"  speed {tool}: {best['total_s']:.2f} s {', '.join(f'{k} {v:.2f}' for k, v in best['stages_s'].items())}")
    k_final = int(max(runs["ours"]["k"]))
    k_basis = k_final
    fl = mr.floors(pair, k_basis, k_final, n_descr=50)
    out = {
        "pair": pair.name,
        "n_source": data._n_vertices(pair.source),
        "n_target": data._n_vertices(pair.target),
        "repeat": args.speed_repeat,
        "floor": {
            "stages_s": {k: mrec.rounded(v, 4) for k, v in fl["stages_s"].items()},
            "total_s": mrec.rounded(fl["total_s"], 4),
            "definitions": fl["definitions"],
        },
    }
    for tool, r in runs.items():
        out[tool] = {
            "total_s": mrec.rounded(r["total_s"], 3),
            "stages_s": {k: mrec.rounded(v, 4) for k, v in r["stages_s"].items()},
            "runs_s": totals[tool],
        }
    if "pyfmaps" in runs:
        out["speedup_pyfmaps_over_ours"] = mrec.rounded(runs["pyfmaps"]["total_s"] / runs["ours"]["total_s"], 2)
    return out


def child_main(spec_json):
    """Child process of ``case_scale``: ours on one pair, errors on its ground truth, peak RSS."""
    spec = json.loads(spec_json)
    import shapediffs.matching  # noqa: F401  (imports before the baseline RSS)

    base = maxrss_mb()
    pair = data.Pair(
        spec["name"],
        Path(spec["source"]),
        Path(spec["target"]),
        np.array(spec["target_vertices"]),
        np.array(spec["truth"]),
        None,
        spec["how"],
    )
    run = mr.run_ours(pair)
    peak = maxrss_mb()
    ev = mr.score(pair, {"ours": run["T"]})["ours"]
    rec = mrec.tool_record(run, ev)
    rec.update(peak_rss_mb=peak, rss_after_imports_mb=base, peak_rss_delta_mb=mrec.rounded(peak - base, 1))
    print(json.dumps(rec))


def case_scale(args, work):
    if args.quick:
        pair = data.generated_pair(642, work, seed=4)
    elif msg := data.missing(data.FAUST):
        return {"skipped": msg}
    else:
        a, b = data.read_pairs(data.FAUST / "test_pairs.txt")[0]
        pair = data.subdivided_pair(a, b, 50000, work)
    spec = {
        "name": pair.name,
        "source": str(pair.source),
        "target": str(pair.target),
        "how": pair.how,
        "target_vertices": pair.target_vertices.tolist(),
        "truth": pair.truth.tolist(),
    }
    proc = subprocess.run(
        [sys.executable, str(Path(__file__).resolve()), "--child", json.dumps(spec)],
        check=False,
        capture_output=True,
        text=True,
        cwd=REPO,
    )
    if proc.returncode != 0:
        return {"error": proc.stderr[-2000:]}
    rec = json.loads(proc.stdout.strip().splitlines()[-1])
    return {
        "pair": pair.name,
        "how": pair.how,
        "n_source": data._n_vertices(pair.source),
        "n_target": data._n_vertices(pair.target),
        "ours": rec,
    }


def case_refinements(args, work):
    """Ours with every refinement and conversion on the first ``--refine-pairs`` FAUST_r pairs, shared bases."""
    if args.quick:
        pairs = [data.generated_pair(362, work)]
    elif msg := data.missing(data.FAUST):
        return {"skipped": msg}
    else:
        pairs = data.faust_pairs(args.refine_pairs)
    per = {name: [] for name, _ in mr.REFINEMENT_VARIANTS}
    records = []
    for i, pair in enumerate(pairs):
        runs = mr.run_refinements(pair)
        evs = mr.score(pair, {k: v["T"] for k, v in runs.items()})
        rec = {"pair": pair.name}
        for name, run in runs.items():
            e, s = evs[name]["errors"], evs[name]["sym_errors"]
            rec[name] = {
                "mean_x100": mrec.rounded(100 * e.mean(), 3),
                "max_x100": mrec.rounded(100 * e.max(), 3),
                "flipped": None if s is None else bool(s.mean() < e.mean()),
                "seconds": {k: mrec.rounded(v, 4) for k, v in run["seconds"].items()},
            }
            per[name].append(rec[name])
        records.append(rec)
        log(f"  [{i + 1}/{len(pairs)}] {pair.name}: " + ", ".join(f"{k} {rec[k]['mean_x100']}" for k in runs))
    summary = {}
    for name, recs in per.items():
        means = np.array([r["mean_x100"] for r in recs])
        secs = [r["seconds"].get("refine", 0.0) + r["seconds"].get("convert", 0.0) for r in recs]
        flips = [r["flipped"] for r in recs if r["flipped"] is not None]
        summary[name] = {
            "mean_x100": mrec.rounded(means.mean(), 3),
            "median_x100": mrec.rounded(np.median(means), 3),
            "max_x100": mrec.rounded(means.max(), 3),
            "flips": int(sum(flips)) if flips else None,
            "refine_convert_s": mrec.rounded(np.mean(secs), 3),
        }
    return {"variants": {k: v for k, v in mr.REFINEMENT_VARIANTS}, "pairs": records, "summary": summary}


def case_geodesics(args, work):
    """The default (flip) geodesics against MMP and heat on a sample of the first FAUST pair, for our map."""
    if args.quick:
        pair = data.generated_pair(362, work)
    elif msg := data.missing(data.FAUST):
        return {"skipped": msg}
    else:
        pair = data.faust_pairs(1)[0]
    run = mr.run_ours(pair)
    return {"pair": pair.name, **mr.geodesics_check(pair, run["T"], 10 if args.quick else 150)}


# ---------------------------------------------------------------------------
# driver
# ---------------------------------------------------------------------------


def machine():
    import platform

    from bench_common import machine_info

    info = machine_info()
    info["platform"] = platform.platform()
    return info


def code_version() -> dict:
    """The commit measured and whether the working tree differed from it."""

    def git(*a):
        return subprocess.run(["git", *a], cwd=REPO, capture_output=True, text=True, check=False).stdout.strip()

    return {"commit": git("rev-parse", "HEAD"), "dirty": bool(git("status", "--porcelain", "--untracked-files=no"))}


def write_json(path: Path, obj):
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(obj, indent=1))
    os.replace(tmp, path)


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--quick", action="store_true", help="tiny generated meshes for every case (smoke test)")
    p.add_argument(
        "--out",
        type=Path,
        help="results JSON (default benchmarks/results/matching.json, matching_quick.json with --quick)",
    )
    p.add_argument("--only", nargs="+", choices=CASES, help="run only these cases")
    p.add_argument(
        "--docs",
        choices=("auto", "yes", "no"),
        default="auto",
        help="rewrite the matching table of docs/benchmarks.md (auto: full runs of every case)",
    )
    p.add_argument("--table-from", type=Path, help="rewrite the docs table from a saved results file; run nothing")
    p.add_argument("--faust-pairs", type=int, default=20)
    p.add_argument("--scape-pairs", type=int, default=10)
    p.add_argument("--tosca-pairs", type=int, default=12)
    p.add_argument("--refine-pairs", type=int, default=5)
    p.add_argument("--large-faust-pairs", type=int, default=2, help="FAUST_r pairs refined to 20K vertices")
    p.add_argument(
        "--large-pyfmaps-max",
        type=int,
        default=30000,
        help="run pyfmaps on the larger pairs only up to this many vertices (the 35K bunny: ours only)",
    )
    p.add_argument("--no-pyfmaps", action="store_true", help="skip the pyfmaps side")
    p.add_argument(
        "--pyfmaps-from",
        type=Path,
        help="with --no-pyfmaps: take pyfmaps' faust / scape / tosca records from this saved run (same pairs)",
    )
    p.add_argument(
        "--update",
        action="store_true",
        help="keep the other cases of an existing --out file (replace only the cases run)",
    )
    p.add_argument("--work", type=Path, default=REPO / "build" / "bench_matching", help="generated meshes")
    p.add_argument("--speed-repeat", type=int, default=1, help="runs per tool in the speed case (the best is kept)")
    p.add_argument(
        "--jobs",
        type=int,
        default=1,
        help="run the cases in this many processes at once (each pair still runs both tools in turn)",
    )
    p.add_argument(
        "--competing",
        nargs="*",
        choices=("discrete", "zoomout"),
        help="ours with MatchOptions(competing=...); with no value: none (default: the library default)",
    )
    p.add_argument(
        "--refine-for",
        nargs="*",
        metavar="CANDIDATE",
        help="ours with MatchOptions(refine_for=...): the candidates (fit, orient5) that also go through refine's "
        "first stage; 'all': every candidate (refine_for=None); with no value: none (default: the library default)",
    )
    p.add_argument(
        "--sampled-last",
        action="store_true",
        help="ours with MatchOptions(sampled_last=True): the competing ZoomOut first stage all on samples",
    )
    p.add_argument("--child", help=argparse.SUPPRESS)
    return p.parse_args(argv)


#: Rough relative cost of each full case, to share them between ``--jobs`` processes.
COST = {"faust": 40, "scape": 6, "tosca": 6, "large": 14, "speed": 3, "scale": 5, "refinements": 8, "geodesics": 2}


def run_jobs(args, cases, work):
    """The cases split over ``args.jobs`` subprocesses of this script (longest first); their results merged."""
    groups = [[] for _ in range(min(args.jobs, len(cases)))]
    for name in sorted(cases, key=lambda c: -COST.get(c, 1)):
        min(groups, key=lambda g: sum(COST.get(c, 1) for c in g)).append(name)
    keep = [
        f"--{name.replace('_', '-')}={getattr(args, name)}"
        for name in (
            "speed_repeat",
            "faust_pairs",
            "scape_pairs",
            "tosca_pairs",
            "refine_pairs",
            "large_faust_pairs",
            "large_pyfmaps_max",
            "work",
            "pyfmaps_from",
        )
        if getattr(args, name) is not None
    ]
    flags = (("--quick", args.quick), ("--no-pyfmaps", args.no_pyfmaps), ("--sampled-last", args.sampled_last))
    keep += [flag for flag, on in flags if on]
    keep += ["--competing", *args.competing] if args.competing is not None else []
    keep += ["--refine-for", *args.refine_for] if args.refine_for is not None else []
    procs = []
    for i, group in enumerate(groups):
        part = work / f"part{i}.json"
        part.unlink(missing_ok=True)
        cmd = [
            sys.executable,
            str(Path(__file__).resolve()),
            *keep,
            "--only",
            *group,
            "--out",
            str(part),
            "--docs",
            "no",
        ]
        log(f"job {i}: {' '.join(group)}")
        procs.append((subprocess.Popen(cmd, cwd=REPO), part))
    cases_out, runs, failed = {}, [], False
    for proc, part in procs:
        failed |= proc.wait() != 0
        if part.exists():
            r = json.loads(part.read_text())
            cases_out.update(r["cases"])
            runs += r["runs"]
        else:
            failed = True
    return cases_out, runs, failed


def main(argv=None):
    args = parse_args(argv)
    if args.competing is not None:
        mr.OURS_OPTIONS["competing"] = tuple(args.competing)
    if args.refine_for is not None:
        mr.OURS_OPTIONS["refine_for"] = None if args.refine_for == ["all"] else tuple(args.refine_for)
    if args.sampled_last:
        mr.OURS_OPTIONS["sampled_last"] = True
    if args.child:
        child_main(args.child)
        return 0
    import _matching_table

    if args.table_from:
        _matching_table.rewrite_docs(json.loads(args.table_from.read_text()), DOCS, BEGIN, END, source=args.table_from)
        log(f"rewrote the matching table of {DOCS} from {args.table_from}")
        return 0
    out = args.out or HERE / "results" / ("matching_quick.json" if args.quick else "matching.json")
    work = args.work / ("quick" if args.quick else "full")
    work.mkdir(parents=True, exist_ok=True)
    cases = args.only or CASES
    argv_s = " ".join(sys.argv[1:] if argv is None else argv)
    res = {
        "schema": 1,
        "command": f"python benchmarks/bench_matching.py {argv_s}".strip(),
        "quick": args.quick,
        "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "loadavg_start": list(os.getloadavg()),
        "machine": machine(),
        "code": code_version(),
        "targets": TARGETS,
        "pyfmaps_pipeline": pyfmaps_params(args),
        "geodesics": "flip",
        "cases": {},
    }
    if args.update and out.exists():
        old = json.loads(out.read_text())
        res["cases"] = old["cases"]
        res["runs"] = [
            *old.get("runs", [{k: old[k] for k in ("command", "started", "loadavg_start", "wall_s") if k in old}])
        ]
    res.setdefault("runs", []).append(
        {
            "command": res["command"],
            "started": res["started"],
            "cases": list(cases),
            "loadavg_start": res["loadavg_start"],
            "code": res["code"],
        }
    )
    t0 = time.perf_counter()
    failed = False
    if args.jobs > 1:
        parts, runs, failed = run_jobs(args, cases, work)
        res["cases"].update(parts)
        res["runs"][-1]["parts"] = runs
        cases = []
    for name in cases:
        log(f"case {name}")

        def save(partial, name=name):
            res["cases"][name] = partial
            write_json(out, res)

        CHECKPOINT[0] = save
        fn = {
            "large": case_large,
            "speed": case_speed,
            "scale": case_scale,
            "refinements": case_refinements,
            "geodesics": case_geodesics,
        }.get(name)
        try:
            res["cases"][name] = fn(args, work) if fn else case_pairs(name, args, work)
        except Exception as exc:  # noqa: BLE001  (one failed case is recorded; the others still run)
            import traceback

            failed = True
            res["cases"][name] = {"error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc()}
            log(f"case {name} failed: {exc}")
        res["wall_s"] = mrec.rounded(time.perf_counter() - t0, 1)
        res["loadavg_end"] = list(os.getloadavg())
        res["runs"][-1].update(wall_s=res["wall_s"], loadavg_end=res["loadavg_end"])
        write_json(out, res)
    res["wall_s"] = mrec.rounded(time.perf_counter() - t0, 1)
    res["loadavg_end"] = list(os.getloadavg())
    res["runs"][-1].update(wall_s=res["wall_s"], loadavg_end=res["loadavg_end"])
    write_json(out, res)
    log(f"wrote {out} ({res['wall_s']} s)")
    full = (
        not args.quick and not args.no_pyfmaps and (not args.only or (args.update and set(res["cases"]) >= set(CASES)))
    )
    if args.docs == "yes" or (args.docs == "auto" and full and not failed):
        _matching_table.rewrite_docs(res, DOCS, BEGIN, END, source=out)
        log(f"rewrote the matching table of {DOCS}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
