"""Estimated against true maps on shuffled collections: are the differences faithful to the true ones?

    python benchmarks/bench_estimated_collections.py [--sets faust,scape,tosca,horse] [--members 5]
        [--estimators spectral,proper,faithful] [-k 64] [--basis lb]
        [--out benchmarks/results/estimated_collections.json] [--save-maps DIR] [--maps-from DIR]
        [--truth-floor] [--quick]

For each collection with known truth in ``../shared/data`` (FAUST person 0, SCAPE, TOSCA michael:
``.vts`` templates; the horse poses: one tessellation, truth the vertex order), the first
``--members`` shapes, the first one the base, every other member's vertices shuffled by a seeded
random permutation (so that no estimator can use the vertex order), it computes the differences
(:func:`shapediffs.collection.compute_differences`, one basis for all: ``--basis``) from

* the true maps (``true``), and
* the maps of each estimator of :data:`ESTIMATORS` (``--estimators``),

and scores each estimator against the truth, per kind (area, conformal), with the issue's measures:

* per member ``||sv(D_est) - sv(D_true)|| / ||sv(D_true) - 1||`` (``sv``: singular values of the
  ``(k, k)`` difference), its median and worst over the members;
* the correlation of the pairwise distances (``|D_i - D_j|_F`` over all pairs of shapes, the base
  included) between true and estimated differences;
* the top-2 explained variance of the PCA of the differences, true and estimated;
* per member the share of the true change kept, ``(sv(D_est) - 1) . (sv(D_true) - 1) / |sv(D_true) - 1|^2``
  (``sv_kept``: 1 for the true change, below 1 where the estimate shrinks it toward the identity);

with ``--truth-floor`` (``.vts`` sets) also two truths against each other (:func:`truth_floor`, a row
``two truths (floor)`` of the table): the best value of each measure that the reference resolves;

and the mean Euclidean distance between each estimated and true image (percent of the base's
``sqrt(area)``; soft maps: the image is the barycentre of the row).

**Estimators** (:data:`ESTIMATORS`, in ``_collection_estimators.py``): a name -> function ``(meshes, base) ->
maps`` taking the list of meshes and the base's index and returning one correspondence per mesh to the base
(``N_i -> base``: an ``(n_i,)`` int array or an ``(n_i, n_base)`` row-stochastic sparse matrix; the base's own
entry is ignored). Another estimator plugs in by adding an entry. Those here: ``spectral`` (``match`` with
its defaults, the maps of ``shapediffs match`` and of ``compute --maps estimate --no-faithful``),
``proper`` and ``faithful`` (``MatchOptions.faithful``, without and with its smoothing; ``faithful`` is what
``compute --maps estimate`` stores by default, ``DifferenceOptions.faithful``), ``arap`` (the default
matching, then ``arap_align`` from its map: ``MatchOptions.align``), ``network`` (the refined maps of the
collection's map network: ``compute --network --no-faithful``), ``network-faithful`` (those maps through
``faithful_refine``: what ``compute --maps estimate --network`` stores by default), ``network-arap``
(the network's maps through ``arap_align``), ``network-gated`` and ``network-gated-doubtful`` (``arap_align``
only for the maps whose quality score is at least ``BAD_SCORE`` / ``DOUBTFUL_SCORE``, the others
``network-faithful``'s) and ``network-fuzzy-S`` / ``network-faithful-fuzzy-S`` (the paper's Figure 5 soft
maps: those maps blurred by a Gaussian of width ``S`` % of the base's ``sqrt(area)``), ``network-blend`` (the
mean of ``network-arap``'s and ``network-faithful``'s soft maps); estimators starting from the same matching,
network or maps share them within a run (their seconds are their own step's).

Results go to ``--out`` (JSON, with the machine and the command); the markdown table of
docs/collections.md is printed on stdout. ``--save-maps DIR`` writes each estimator's maps to
``DIR/SET.ESTIMATOR.npz`` (:func:`save_maps`, read back by :func:`load_maps`; used by
``bench_map_sensitivity.py --estimated``); ``--maps-from DIR`` scores such maps instead of estimating.
``--quick``: FAUST only, 3 members (a smoke test).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT / "src"))

from _collection_estimators import ESTIMATORS, base_mesh_area, estimated, network_scores  # noqa: E402

DATA = ROOT.parent / "shared" / "data"

#: name -> (folder, shape names in order (the first is the base), truth: "vts" or "identical")
SETS = {
    "faust": ("FAUST_r5k_BCICP", [f"tr_reg_{i:03d}" for i in range(10)], "vts"),
    "scape": ("SCAPE_a_test_DUOFM", [f"mesh{i:03d}" for i in range(52, 72)], "vts"),
    "tosca": ("TOSCA_humans_r5k_BCICP", [f"michael{i}" for i in range(20)], "vts"),
    "horse": ("horse_poses", [str(i) for i in range(1, 11)], "identical"),
}

#: the targets of the issue (per kind)
TARGETS = {"sv_median": 0.15, "sv_worst": 0.5, "distance_correlation": 0.95, "top2_explained_variance": 0.05}


def load_collection(name, members: int, seed: int = 0, *, shuffle: bool = True):
    """``(meshes, true maps)``: the first ``members`` shapes, members (not the base) shuffled (unless not
    ``shuffle``: in the files' vertex order).

    The true map of member ``i`` is ``T_i: N_i -> base`` (``(n_i,)`` int array, vertices of the base);
    the base's entry is None.
    """
    from shapediffs.mesh import Mesh, load_mesh
    from shapediffs.sources import load_source

    folder_name, names, truth = SETS[name]
    folder = DATA / folder_name
    names = names[:members]
    if truth == "vts":
        manifest = ROOT / "build" / "bench_estimated_collections" / f"{name}.toml"
        manifest.parent.mkdir(parents=True, exist_ok=True)
        shapes = ", ".join(f'"{folder}/{n}.off"' for n in names)
        vts = f"{folder}/corres/{{name}}.vts"
        manifest.write_text(f'correspondence = "template"\none_based = true\nmap = "{vts}"\nshapes = [{shapes}]\n')
        src = load_source(manifest)
        meshes = [src.mesh(n) for n in names]
        maps = [None] + [np.asarray(src.correspondence(n), dtype=np.int64) for n in names[1:]]
    else:
        meshes = [load_mesh(folder / f"{n}.obj") for n in names]
        maps = [None] + [np.arange(m.n_vertices) for m in meshes[1:]]
    if not shuffle:
        return meshes, maps
    rng = np.random.default_rng(seed)
    out_meshes, out_maps = [meshes[0]], [None]
    for mesh, T in zip(meshes[1:], maps[1:], strict=True):
        perm = rng.permutation(mesh.n_vertices)  # new vertex i is old vertex perm[i]
        inv = np.empty_like(perm)
        inv[perm] = np.arange(perm.size)
        out_meshes.append(Mesh(mesh.vertices[perm], inv[mesh.faces], name=mesh.name))
        out_maps.append(T[perm])
    return out_meshes, out_maps


def collection_differences(meshes, maps, args):
    """The differences of ``meshes`` (the first the base) from ``maps`` (one per mesh, the base's None), in the
    basis ``args.basis`` with ``args.k`` functions, eigenpairs cached under build/."""
    from shapediffs.collection import compute_differences

    cache = ROOT / "build" / "bench_estimated_collections" / "eigen_cache"
    return compute_differences(
        meshes, 0, correspondences=maps, basis=args.basis, k=args.k, workers=1, cache_dir=str(cache)
    )


def truth_floor(name, args) -> dict | None:
    """Two ground truths against each other (``.vts`` sets), scored as :func:`score` does, with ``routes``:
    each member's true map ``T_i`` against the true map routed through the next member ``j``
    (``T_j o T_ij``, ``T_ij`` from the two ``.vts`` files); ``None`` for the horse poses, whose truth
    (the vertex order) routes to itself, and with fewer than 3 shapes (no other member to route through).
    Both are point-to-point maps snapped to vertices: how far apart two equally valid truths are, the best
    any estimator can be measured to be."""
    from shapediffs.correspondence import read_vts, template_correspondence

    folder_name, _, truth = SETS[name]
    if truth != "vts" or args.members < 3:
        return None
    meshes, maps = load_collection(name, args.members, shuffle=False)  # the .vts index the files' vertex order
    order = [m.name for m in meshes]
    vts = [read_vts(DATA / folder_name / "corres" / f"{m.name}.vts") for m in meshes]
    routed = [None]
    n = len(meshes)
    for i in range(1, n):
        j = 1 + i % (n - 1)
        routed.append(maps[j][template_correspondence(vts[j], vts[i], meshes[i].vertices)])
    true = collection_differences(meshes, maps, args)
    s = score(true, collection_differences(meshes, routed, args), maps, routed, meshes[0])
    s["routes"] = [f"{order[i]} -> {order[1 + i % (n - 1)]} -> {order[0]}" for i in range(1, n)]
    return s


def _image(corr, base_vertices):
    return corr @ base_vertices if sp.issparse(corr) else base_vertices[corr]


def score(true, est, true_maps, est_maps, base_mesh):
    """The issue's measures of ``est`` against ``true`` (two DifferenceSets of the same shapes)."""
    from scipy.spatial.distance import pdist

    from shapediffs.analysis.shape_space import DifferencePCA

    out = {}
    for kind in ("area", "conformal"):
        A, B = true.arrays(kind), est.arrays(kind)
        per, kept = [], []
        for a, b in zip(A[1:], B[1:], strict=True):
            sa, sb = np.linalg.svd(a, compute_uv=False), np.linalg.svd(b, compute_uv=False)
            per.append(float(np.linalg.norm(sb - sa) / max(np.linalg.norm(sa - 1.0), 1e-300)))
            kept.append(float((sb - 1.0) @ (sa - 1.0) / max((sa - 1.0) @ (sa - 1.0), 1e-300)))
        da, db = pdist(A.reshape(len(A), -1)), pdist(B.reshape(len(B), -1))
        ev_a = float(DifferencePCA().fit(A).explained_variance_ratio_[:2].sum())
        ev_b = float(DifferencePCA().fit(B).explained_variance_ratio_[:2].sum())
        out[kind] = {
            "sv_error": [round(x, 4) for x in per],
            "sv_kept": [round(x, 4) for x in kept],
            "sv_median": round(float(np.median(per)), 4),
            "sv_worst": round(float(np.max(per)), 4),
            "distance_correlation": round(float(np.corrcoef(da, db)[0, 1]), 4) if da.size > 1 else None,
            "top2_explained_variance_true": round(ev_a, 4),
            "top2_explained_variance_estimate": round(ev_b, 4),
        }
    X = base_mesh.vertices
    scale = np.sqrt(base_mesh_area(base_mesh))
    out["map_error_pct"] = [
        round(float(100 * np.linalg.norm(_image(e, X) - X[t], axis=1).mean() / scale), 3)
        for e, t in zip(est_maps[1:], true_maps[1:], strict=True)
    ]
    return out


def meets(s) -> dict:
    """Which of the issue's targets an estimator's scores meet, per kind."""
    out = {}
    for kind in ("area", "conformal"):
        r = s[kind]
        dc = r["distance_correlation"]
        ev = abs(r["top2_explained_variance_true"] - r["top2_explained_variance_estimate"])
        out[kind] = {
            "sv_median": r["sv_median"] <= TARGETS["sv_median"],
            "sv_worst": r["sv_worst"] <= TARGETS["sv_worst"],
            "distance_correlation": dc is not None and dc >= TARGETS["distance_correlation"],
            "top2_explained_variance": ev <= TARGETS["top2_explained_variance"],
        }
    return out


def save_maps(path, maps):
    """Write one estimator's maps (``None`` / ``(n_i,)`` int / sparse ``(n_i, n_base)`` each) to ``path`` (npz)."""
    arrays = {"count": np.array(len(maps))}
    for i, m in enumerate(maps):
        if m is None:
            continue
        if sp.issparse(m):
            m = sp.csr_matrix(m)
            arrays.update({f"{i}_data": m.data, f"{i}_indices": m.indices, f"{i}_indptr": m.indptr})
            arrays[f"{i}_shape"] = np.array(m.shape)
        else:
            arrays[f"{i}_p2p"] = np.asarray(m, dtype=np.int64)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **arrays)


def load_maps(path) -> list:
    """The maps written by :func:`save_maps`."""
    with np.load(path) as z:
        out = []
        for i in range(int(z["count"])):
            if f"{i}_p2p" in z:
                out.append(z[f"{i}_p2p"])
            elif f"{i}_shape" in z:
                parts = (z[f"{i}_data"], z[f"{i}_indices"], z[f"{i}_indptr"])
                out.append(sp.csr_matrix(parts, shape=tuple(z[f"{i}_shape"])))
            else:
                out.append(None)
    return out


def run_set(name, args, log):
    folder_name = SETS[name][0]
    if not (DATA / folder_name).is_dir():
        return {"skipped": f"needs ../shared/data/{folder_name}"}
    meshes, true_maps = load_collection(name, args.members, args.seed)
    t0 = time.perf_counter()
    true = collection_differences(meshes, true_maps, args)
    out = {
        "shapes": [m.name for m in meshes],
        "n_vertices": [int(m.n_vertices) for m in meshes],
        "seconds": {"true": round(time.perf_counter() - t0, 1)},
        "estimators": {},
    }
    log(f"{name}: true differences in {out['seconds']['true']} s")
    if args.truth_floor:
        out["truth_floor"] = truth_floor(name, args)
    for estimator in args.estimators:
        t0 = time.perf_counter()
        if args.maps_from:
            maps = load_maps(Path(args.maps_from) / f"{name}.{estimator}.npz")
        else:
            maps = estimated(estimator, meshes, 0)
        t1 = time.perf_counter()
        if args.save_maps:
            save_maps(Path(args.save_maps) / f"{name}.{estimator}.npz", maps)
        est = collection_differences(meshes, maps, args)
        s = score(true, est, true_maps, maps, meshes[0])
        s["seconds"] = {"estimate": round(t1 - t0, 1), "differences": round(time.perf_counter() - t1, 1)}
        s["meets"] = meets(s)
        if estimator.startswith("network") and not args.maps_from:  # the score each network map carries
            scores = network_scores(meshes, 0)
            s["quality_score"] = [round(scores[i], 3) for i in range(1, len(meshes))]
        out["estimators"][estimator] = s
        log(
            f"{name} {estimator}: area sv median/worst {s['area']['sv_median']}/{s['area']['sv_worst']}, "
            f"conformal {s['conformal']['sv_median']}/{s['conformal']['sv_worst']}, "
            f"map error % {s['map_error_pct']} ({s['seconds']['estimate']} s)"
        )
    return out


#: the collections' names in the docs' tables
TITLES = {"faust": "FAUST person 0", "scape": "SCAPE", "tosca": "TOSCA michael", "horse": "horse poses"}


def table(res) -> str:
    """The markdown table of docs/collections.md: per collection and estimator (and the truth floor, where
    measured) the mean map error, the sv errors' median / worst, the distance correlations, the top-2
    explained variances and the estimator's seconds."""
    rows = [
        "| collection (shapes) | estimator | map error % | area sv | conformal sv | distance corr. area / conformal "
        "| top-2 EV area, conformal: true -> est. | matching s |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name in SETS:
        r = res.get(name)
        if not r or "skipped" in r:
            continue
        rows_of = dict(r["estimators"])
        if r.get("truth_floor"):
            rows_of["two truths (floor)"] = r["truth_floor"]
        for estimator, s in rows_of.items():
            a, c = s["area"], s["conformal"]
            ev = [
                f"{k['top2_explained_variance_true']:.2f} -> {k['top2_explained_variance_estimate']:.2f}"
                for k in (a, c)
            ]
            dc = [f"{k['distance_correlation']:.2f}" if k["distance_correlation"] is not None else "-" for k in (a, c)]
            cells = [
                f"{TITLES[name]} ({len(r['shapes'])})",
                estimator,
                f"{np.mean(s['map_error_pct']):.2f}",
                f"{a['sv_median']:.2f} / {a['sv_worst']:.2f}",
                f"{c['sv_median']:.2f} / {c['sv_worst']:.2f}",
                " / ".join(dc),
                ", ".join(ev),
                f"{s['seconds']['estimate']:.0f}" if "seconds" in s else "-",
            ]
            rows.append("| " + " | ".join(cells) + " |")
    return "\n".join(rows)


def log(msg):
    """One line of progress on stderr."""
    print(msg, file=sys.stderr, flush=True)


def results_head(script, argv, **fields) -> dict:
    """The head of a results JSON: the command, the machine (with its load), the start time, ``fields``."""
    return {
        "command": f"python benchmarks/{script} " + " ".join(argv or sys.argv[1:]),
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "load": os.getloadavg()[0]},
        "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        **fields,
    }


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--sets", default="faust,scape,tosca,horse")
    p.add_argument("--members", type=int, default=5, help="shapes per collection, the base included")
    p.add_argument(
        "--estimators", default="spectral,proper,faithful", help=f"comma-separated, of {', '.join(ESTIMATORS)}"
    )
    p.add_argument("-k", "--k", type=int, default=64)
    p.add_argument("--basis", choices=("lb", "lb-hat"), default="lb", help="basis of the differences")
    p.add_argument("--seed", type=int, default=0, help="seed of the vertex shuffles")
    p.add_argument("--out", default=None)
    p.add_argument("--save-maps", default=None, help="folder: each estimator's maps as SET.ESTIMATOR.npz")
    p.add_argument("--maps-from", default=None, help="folder of --save-maps: score those maps, estimate none")
    p.add_argument(
        "--truth-floor", action="store_true", help="also score two .vts truths against each other (truth_floor)"
    )
    p.add_argument("--quick", action="store_true")
    args = p.parse_args(argv)
    args.estimators = [m.strip() for m in args.estimators.split(",") if m.strip()]
    for m in args.estimators:
        if m not in ESTIMATORS:
            p.error(f"unknown estimator {m!r}; known: {', '.join(ESTIMATORS)}")
    sets = ["faust"] if args.quick else [s.strip() for s in args.sets.split(",")]
    if args.quick:
        args.members = min(args.members, 3)
    out_path = Path(
        args.out
        or (HERE / "results" / ("estimated_collections_quick.json" if args.quick else "estimated_collections.json"))
    )

    from shapediffs._atomic import write_json

    res = results_head("bench_estimated_collections.py", argv, basis=args.basis, k=args.k, targets=TARGETS)
    for name in sets:
        if name not in SETS:
            p.error(f"unknown set {name!r}; known: {', '.join(SETS)}")
        res[name] = run_set(name, args, log)
        write_json(out_path, res)
    log(f"wrote {out_path}")
    print(table(res))
    return res


if __name__ == "__main__":
    main()
