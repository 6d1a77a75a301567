"""Estimated maps through the collection pipeline: do they give the shape space of the true maps?

    python benchmarks/bench_collection_maps.py [--sets faust,scape] [--workers 2] [-k 64] [--basis lb-hat]
        [--no-faithful] [--routes] [--reuse] [--out benchmarks/results/collection_maps.json] [--quick]

For each collection (FAUST person 0, poses ``tr_reg_000 .. 009``; SCAPE, the 20 test poses
``mesh052 .. mesh071``; both in ``../shared/data``) it computes two stores with
:func:`shapediffs.parallel.compute_store` (what ``shapediffs compute`` runs):

* ``true``: the maps given by the ``.vts`` templates (a manifest with ``correspondence =
  "template"``), and
* ``estimate``: the same meshes with ``--maps estimate`` (every member's map to the base
  estimated by :func:`shapediffs.matching.match` in the workers, then the faithful refinement,
  ``DifferenceOptions.faithful``; ``--no-faithful``: the spectral maps of ``match``),

and reports, side by side:

* the time of the ``estimate`` run end to end (files to store, ``workers`` processes);
* the members refused (judged bad even after re-estimation) and those whose kept map is a
  re-estimate (``reestimated``: name -> attempt; every attempt's score in ``quality``);
* the accuracy of each estimated map: mean geodesic error on the base at the template points
  (x100, normalised by sqrt(area)), and against the left/right mirrored truth where ``.sym.vts``
  exist (FAUST), which says whether a map is flipped;
* the PCA of the area and conformal differences (:class:`~shapediffs.analysis.shape_space.DifferencePCA`):
  explained variance ratios of both, and the Procrustes disparity
  (:func:`scipy.spatial.procrustes`: rotation, reflection, uniform scale and translation removed;
  0 = same configuration, 1 = unrelated) of the coordinates in the first 2, 3 and 5 components;
* the relative difference ``|D_est - D_true|_F / |D_true - I|_F`` per shape, mean and max;
* with ``--routes``: the same for maps routed through each shape's neighbour in the shape space
  (:func:`shapediffs.routes.route_maps`), side by side with the pairwise ones.

Results go to ``--out`` (JSON). Stores and manifests are written under
``build/bench_collection_maps/``. ``--quick`` runs 4 FAUST shapes (a smoke test).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT / "src"))

DATA = ROOT.parent / "shared" / "data"
SETS = {
    "faust": ("FAUST_r5k_BCICP", [f"tr_reg_{i:03d}" for i in range(10)], True),
    "scape": ("SCAPE_a_test_DUOFM", [f"mesh{i:03d}" for i in range(52, 72)], False),
}


def _manifest(folder: Path, names, path: Path, template: bool) -> Path:
    lines = [f'description = "benchmark collection from {folder}"']
    if template:
        lines += ['correspondence = "template"', "one_based = true", f'map = "{folder}/corres/{{name}}.vts"']
    lines.append("shapes = [" + ", ".join(f'"{folder}/{n}.off"' for n in names) + "]")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    return path


def _procrustes(a, b, d):
    from scipy.spatial import procrustes

    d = min(d, a.shape[1], b.shape[1], a.shape[0] - 1)
    return float(procrustes(a[:, :d], b[:, :d])[2])


def _written(store, name) -> bool:
    from shapediffs.store import StoreError

    try:
        store.entry(name, names=())
    except StoreError:
        return False
    return True


def _map_errors(src, maps, folder: Path, sym: bool, names):
    from shapediffs.matching.evaluate import geodesic_errors
    from shapediffs.sources import read_index_file

    base = src.base
    bm = src.mesh(base)

    def vts(name, suffix=".vts"):
        return read_index_file(
            folder / "corres" / f"{name}{suffix}",
            n_lines=None,
            n_range=src.mesh(name).n_vertices,
            one_based=True,
            what="template",
        )

    vb = vts(base)
    vb_sym = vts(base, ".sym.vts") if sym else None
    # edge-flip geodesics need a manifold mesh (SCAPE's have non-manifold edges): heat method there
    geo = "flip" if bm.report.is_manifold else "heat"
    out = {"geodesics": geo}
    for n in names:
        if n == base:
            continue
        T = maps(n)
        vn = vts(n)
        e = geodesic_errors(bm, T, vb, target_vertices=vn, geodesics=geo)
        row = {
            "mean_x100": round(100 * float(e.mean()), 3),
            "median_x100": round(100 * float(np.median(e)), 3),
            "max_x100": round(100 * float(e.max()), 3),
        }
        if vb_sym is not None:
            es = geodesic_errors(bm, T, vb_sym, target_vertices=vn, geodesics=geo)
            row["sym_mean_x100"] = round(100 * float(es.mean()), 3)
            row["flipped"] = bool(es.mean() < e.mean())
        out[n] = row
    return out


def run_set(name, args, log):
    from shapediffs.matching.faithful import FaithfulOptions
    from shapediffs.parallel import compute_store
    from shapediffs.sources import load_source
    from shapediffs.store import open_store

    folder_name, names, sym = SETS[name]
    folder = DATA / folder_name
    if not folder.is_dir():
        return {"skipped": f"needs ../shared/data/{folder_name}"}
    if args.quick:
        names = names[:4]
    work = ROOT / "build" / "bench_collection_maps" / name
    truth_manifest = _manifest(folder, names, work / "truth.toml", template=True)
    plain_manifest = _manifest(folder, names, work / "meshes.toml", template=False)
    stores = {}
    seconds, refusal = {}, None
    for kind, manifest, maps in (("true", truth_manifest, "given"), ("estimate", plain_manifest, "estimate")):
        store = work / f"{kind}-{args.basis}-k{args.k}.zarr"
        t0 = time.perf_counter()
        try:
            rep = compute_store(
                load_source(manifest, maps=maps),
                store,
                basis=args.basis,
                k=args.k,
                workers=args.workers,
                progress=False,
                overwrite=not args.reuse,
                log=log,
                faithful=None if args.no_faithful else FaithfulOptions(),
            )
            log(f"{name} {kind}: {len(rep.computed)} shapes computed")
            if rep.computed != rep.names and not args.reuse:
                log(f"{name} {kind}: reused {rep.reused} (stale store?); rerun with a clean build/")
        except ValueError as exc:  # estimated maps judged bad: refused, the others written
            if kind != "estimate" or "judged bad" not in str(exc):
                raise
            log(f"{name} {kind}: {exc}")
            refusal = str(exc)
        seconds[kind] = round(time.perf_counter() - t0, 2)
        stores[kind] = open_store(store)
    refused = [n for n in stores["estimate"].names if not _written(stores["estimate"], n)]
    kept = [n for n in stores["true"].names if n not in refused]
    ds = {k: s.differences(kept) for k, s in stores.items()}
    ds["estimate_store"] = stores["estimate"]
    out = {
        "shapes": names,
        "base": ds["true"].base,
        "basis": args.basis,
        "k": args.k,
        "workers": args.workers,
        "seconds_end_to_end": seconds,
        "refused": refused,  # judged bad by the pairwise score: `compute` writes the others, names these
        "refusal": refusal,
        "quality": {n: stores["estimate"].entry(n)[1].get("quality") for n in kept if n != ds["true"].base},
    }
    # the kept members whose first map was judged bad and a re-estimate kept (collection.reestimate)
    out["reestimated"] = {
        n: q["attempt"] for n, q in out["quality"].items() if q and q.get("attempt", "first") != "first"
    }
    src = load_source(plain_manifest)
    out["map_errors"] = _error_table(_map_errors(src, stores["estimate"].correspondence, folder, sym, kept))
    _compare(out, ds["true"], ds["estimate"], name, log)
    if args.routes:
        out["routes"] = _routes(src, kept, ds, folder, sym, args, name, log)
    return out


def _error_table(errors):
    errors = dict(errors)
    geo = errors.pop("geodesics")
    means = [r["mean_x100"] for r in errors.values()]
    return {
        "geodesics": geo,
        "per_shape": errors,
        "mean_x100": round(float(np.mean(means)), 3),
        "max_mean_x100": round(float(np.max(means)), 3),
        "flipped": sum(r.get("flipped", False) for r in errors.values()),
    }


def _routes(src, names, ds, folder, sym, args, name, log):
    """Maps routed through each shape's neighbour (shapediffs.routes) vs the pairwise ones, over ``names``
    (the shapes whose estimated maps were written)."""
    from shapediffs.bases import lb_basis
    from shapediffs.collection import compute_differences
    from shapediffs.matching.pipeline import MatchOptions
    from shapediffs.routes import route_maps

    t0 = time.perf_counter()
    meshes = [src.mesh(n) for n in names]
    est = ds["estimate"]
    ks = MatchOptions().basis_sizes()[0]
    bases = [lb_basis(m, ks) for m in meshes]
    t1 = time.perf_counter()
    pairwise = {n: ds["estimate_store"].correspondence(n) for n in names}
    maps, parent = route_maps(
        meshes,
        pairwise,
        est.arrays("area"),
        est.arrays("conformal"),
        bases=bases,
        log=lambda message: log(f"{name} {message}"),
    )
    seconds = {"bases": round(t1 - t0, 2), "routing": round(time.perf_counter() - t1, 2)}
    routed = compute_differences(meshes, correspondences=[maps[n] for n in names], basis=args.basis, k=args.k)
    out = {
        "parent": {n: (names[p] if p >= 0 else None) for n, p in zip(names, parent, strict=True)},
        "routed": [n for n, p in zip(names, parent, strict=True) if p > 0],
        "seconds": seconds,
        "map_errors": _error_table(_map_errors(src, maps.get, folder, sym, names)),
    }
    _compare(out, ds["true"], routed, name + " routed", log)
    log(f"{name} routes: mean error x100 {out['map_errors']['mean_x100']} (routed {out['routed']})")
    return out


def _compare(out, true, est, name, log):
    from shapediffs.analysis.shape_space import DifferencePCA

    for kind in ("area", "conformal"):
        A, B = true.arrays(kind), est.arrays(kind)
        pa, pb = DifferencePCA().fit(A), DifferencePCA().fit(B)
        eye = np.eye(A.shape[1])
        rel = [
            float(np.linalg.norm(b - a) / max(np.linalg.norm(a - eye), 1e-300))
            for a, b in zip(A[1:], B[1:], strict=True)
        ]
        out[kind] = {
            "explained_variance_ratio_true": [round(float(x), 4) for x in pa.explained_variance_ratio_[:5]],
            "explained_variance_ratio_estimate": [round(float(x), 4) for x in pb.explained_variance_ratio_[:5]],
            "procrustes_disparity": {str(d): round(_procrustes(pa.coords_, pb.coords_, d), 4) for d in (2, 3, 5)},
            "relative_difference": {"mean": round(float(np.mean(rel)), 4), "max": round(float(np.max(rel)), 4)},
            "deviation_from_identity": {  # |D - I|_F per shape: where a map distorts most
                "true": {n: round(float(np.linalg.norm(a - eye)), 2) for n, a in zip(true.names, A, strict=True)},
                "estimate": {n: round(float(np.linalg.norm(b - eye)), 2) for n, b in zip(est.names, B, strict=True)},
            },
        }
        log(
            f"{name} {kind}: EV true {out[kind]['explained_variance_ratio_true'][:3]} estimate "
            f"{out[kind]['explained_variance_ratio_estimate'][:3]}, Procrustes {out[kind]['procrustes_disparity']}"
        )


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--sets", default="faust,scape")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("-k", "--k", type=int, default=64)
    p.add_argument("--basis", choices=("lb", "lb-hat"), default="lb-hat", help="basis of the differences")
    p.add_argument("--out", default=None)
    p.add_argument("--quick", action="store_true")
    p.add_argument("--routes", action="store_true", help="also route the maps through neighbours (shapediffs.routes)")
    p.add_argument("--reuse", action="store_true", help="reuse the stores of a previous run (resume, no overwrite)")
    p.add_argument("--no-faithful", action="store_true", help="the spectral maps of match (compute --no-faithful)")
    args = p.parse_args(argv)
    out_path = Path(
        args.out or (HERE / "results" / ("collection_maps_quick.json" if args.quick else "collection_maps.json"))
    )

    def log(msg):
        print(msg, file=sys.stderr, flush=True)

    res = {
        "command": "python benchmarks/bench_collection_maps.py " + " ".join(argv or sys.argv[1:]),
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version()},
        "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    for name in args.sets.split(","):
        res[name] = run_set(name.strip(), args, log)
        from shapediffs._atomic import write_json

        write_json(out_path, res)
    log(f"wrote {out_path}")
    return res


if __name__ == "__main__":
    main()
