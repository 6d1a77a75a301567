"""Estimated against true maps on shuffled collections: are the differences faithful to the true ones?

    python benchmarks/bench_estimated_collections.py [--sets faust,scape,tosca,horse] [--members 5]
        [--estimators default,proper,faithful] [-k 64] [--basis lb]
        [--out benchmarks/results/estimated_collections.json] [--save-maps DIR] [--truth-floor] [--quick]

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

with ``--truth-floor`` (``.vts`` sets) also two truths against each other (:func:`truth_floor`, a row
``two truths (floor)`` of the table): the best value of each measure that the reference resolves;

and the mean Euclidean distance between each estimated and true image (percent of the base's
``sqrt(area)``; soft maps: the image is the barycentre of the row).

**Estimators** (:data:`ESTIMATORS`): a name -> function ``(meshes, base) -> maps`` taking the list of
meshes and the base's index and returning one correspondence per mesh to the base (``N_i -> base``:
an ``(n_i,)`` int array or an ``(n_i, n_base)`` row-stochastic sparse matrix; the base's own entry is
ignored). Another estimator plugs in by adding an entry. Those here: ``default`` (``match``),
``proper`` and ``faithful`` (``MatchOptions.faithful``, without and with its smoothing), ``arap`` (the
default matching, then ``arap_align`` from its map: ``MatchOptions.align``), ``network`` (the refined maps
of the collection's map network), ``network-faithful`` (those maps through ``faithful_refine``),
``network-arap`` (the network's maps through ``arap_align``), ``network-gated`` and
``network-gated-doubtful`` (``arap_align`` only for the maps whose quality score is at least
``BAD_SCORE`` / ``DOUBTFUL_SCORE``, the others ``network-faithful``'s) and ``network-fuzzy-S`` /
``network-faithful-fuzzy-S`` (the paper's Figure 5 soft maps: those maps blurred by a Gaussian of width
``S`` % of the base's ``sqrt(area)``); estimators starting from the same matching, network or maps
share them within a run (their seconds are their own step's).

Results go to ``--out`` (JSON, with the machine and the command); the markdown table of
docs/collections.md is printed on stdout. ``--save-maps DIR`` writes each estimator's maps to
``DIR/SET.ESTIMATOR.npz`` (:func:`save_maps`, read back by :func:`load_maps`; used by
``bench_map_sensitivity.py --estimated``). ``--quick``: FAUST only, 3 members (a smoke test).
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

from shapediffs.matching.quality import BAD_SCORE, DOUBTFUL_SCORE  # noqa: E402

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


#: match results of this run, shared by the estimators that start from the same matching:
#: (base name, member name, member size, faithful options) -> MatchResult
_MATCHES = {}


def _matched(base, mesh, faithful):
    from shapediffs.matching.faithful import FaithfulOptions
    from shapediffs.matching.pipeline import MatchOptions, match

    key = (base.name, mesh.name, mesh.n_vertices, repr(faithful))
    if key not in _MATCHES:
        options = MatchOptions(faithful=None if faithful is None else FaithfulOptions(**faithful))
        _MATCHES[key] = match(base, mesh, options=options)
    return _MATCHES[key]


def _match_estimator(faithful=None, align=None):
    """An estimator: estimating each member's map by :func:`shapediffs.matching.match` (base = source),
    with the default options and ``faithful`` (a dict of :class:`FaithfulOptions` fields, or None), then,
    with ``align`` (a dict of :class:`ArapOptions` fields), :func:`arap_align` started from its map."""

    def estimate(meshes, base):
        from shapediffs.matching.deform import ArapOptions, arap_align

        out = []
        for i, mesh in enumerate(meshes):
            if i == base:
                out.append(None)
                continue
            res = _matched(meshes[base], mesh, faithful)
            corr = res.p2p if res.soft is None else res.soft
            out.append(corr if align is None else arap_align(corr, meshes[base], mesh, ArapOptions(**align)))
        return out

    return estimate


#: map networks of this run, shared by the estimators that start from them: shapes -> MapNetwork
_NETWORKS = {}


def _network_estimator(faithful=None):
    """An estimator: each member's map to the base through the collection's map network
    (:func:`shapediffs.matching.network.build_network` with its defaults, the base linked to every member):
    the consistent map refined on its own (:meth:`~shapediffs.matching.network.MapNetwork.refined_map`);
    with ``faithful`` (a dict of :class:`FaithfulOptions` fields) that map then goes through
    :func:`~shapediffs.matching.faithful.faithful_refine` on unit-area bases, as ``match`` does with
    ``MatchOptions.faithful``."""

    def estimate(meshes, base):
        from shapediffs.bases import lb_basis
        from shapediffs.matching.convert import p2p_to_fmap
        from shapediffs.matching.faithful import FaithfulOptions, faithful_refine
        from shapediffs.matching.pipeline import MatchOptions, unit_area_basis
        from shapediffs.matching.sampling import sample_pair

        maps = list(_network(meshes, base)[1])
        if faithful is None:
            return maps
        o, mo = FaithfulOptions(**faithful), MatchOptions()
        cache = ROOT / "build" / "bench_estimated_collections" / "eigen_cache"
        BM = unit_area_basis(lb_basis(meshes[base], o.k, cache_dir=cache))
        for i, T in enumerate(maps):
            if T is None:
                continue
            BN = unit_area_basis(lb_basis(meshes[i], o.k, cache_dir=cache))
            C = p2p_to_fmap(T, BM, BN, mo.k_final, mo.k_final)
            _, T_f, P = faithful_refine(C, BM, BN, o, samples=sample_pair(BM, BN, mo.zoomout_samples, "match"))
            maps[i] = T_f if P is None else P
        return maps

    return estimate


def _network(meshes, base):
    """The map network of ``meshes`` (:func:`~shapediffs.matching.network.build_network`, defaults), built once
    per run, and its members' refined maps to the base (``None`` for the base)."""
    from shapediffs.matching.network import build_network

    key = tuple((m.name, m.n_vertices) for m in meshes) + (base,)
    if key not in _NETWORKS:
        net = build_network(list(meshes), base=base)
        _NETWORKS[key] = (net, [None if i == base else net.refined_map(base, i) for i in range(len(meshes))])
    return _NETWORKS[key]


#: quality scores of the network's refined maps (:func:`~shapediffs.matching.quality.member_quality`, as
#: ``collection.network_maps`` stores them): network key -> {member index: score}
_SCORES = {}


def _network_scores(meshes, base) -> dict:
    """Member index -> the ground-truth-free score of its network map to the base."""
    from shapediffs.matching.quality import member_quality

    key = tuple((m.name, m.n_vertices) for m in meshes) + (base,)
    if key not in _SCORES:
        net, maps = _network(meshes, base)
        q = member_quality(net, base, {i: T for i, T in enumerate(maps) if T is not None})
        _SCORES[key] = {i: q[i].score for i in q}
    return _SCORES[key]


#: ARAP alignments of this run: (base name, member name, member size, start) -> vertex-to-point map
_ALIGNED = {}


def _aligned(meshes, base, i, start, T):
    from shapediffs.matching.deform import arap_align

    key = (meshes[base].name, meshes[i].name, meshes[i].n_vertices, start)
    if key not in _ALIGNED:
        _ALIGNED[key] = arap_align(T, meshes[base], meshes[i])
    return _ALIGNED[key]


def _network_align_estimator(gate=None, otherwise="network-faithful"):
    """An estimator: the network's refined maps (:func:`_network`) through
    :func:`~shapediffs.matching.deform.arap_align` (default :class:`ArapOptions`); with ``gate`` (a score),
    only the maps whose quality score (:func:`_network_scores`) is at least ``gate``, the others taken from
    the estimator ``otherwise``."""

    def estimate(meshes, base):
        _, maps = _network(meshes, base)
        scores = _network_scores(meshes, base)
        fallback = estimated(otherwise, meshes, base) if gate is not None else None
        out = []
        for i, T in enumerate(maps):
            if T is None:
                out.append(None)
            elif gate is None or scores[i] >= gate:
                out.append(_aligned(meshes, base, i, "network", T))
            else:
                out.append(fallback[i])
        return out

    return estimate


def _fuzzy_estimator(start, sigma):
    """An estimator: the paper's Figure 5 soft maps around the maps of the estimator ``start``: each map
    composed with :func:`~shapediffs.fuzzy.gaussian_fuzzy_map` of the base to itself (a Gaussian of the
    Euclidean distance on the base, width ``sigma`` times its ``sqrt(area)``, no noise, support
    ``3 sigma``): row ``i`` of a point map ``T`` becomes the Gaussian around ``T[i]``, a soft map ``P``
    becomes ``P B``."""

    def estimate(meshes, base):
        from shapediffs.fuzzy import gaussian_fuzzy_map

        M = meshes[base]
        B = gaussian_fuzzy_map(M, np.arange(M.n_vertices), sigma * np.sqrt(base_mesh_area(M)))
        out = []
        for T in estimated(start, meshes, base):
            out.append(None if T is None else sp.csr_matrix(T @ B) if sp.issparse(T) else B[np.asarray(T)])
        return out

    return estimate


def _blend_estimator(first, second):
    """An estimator: the mean of the maps of the estimators ``first`` and ``second`` as soft maps,
    ``(P_1 + P_2) / 2`` (a point map ``T`` as the indicator rows ``P[i, T[i]] = 1``): each vertex's image
    the midpoint of the two."""

    def soft(T, n_base):
        if sp.issparse(T):
            return sp.csr_matrix(T)
        T = np.asarray(T)
        return sp.csr_matrix((np.ones(T.size), (np.arange(T.size), T)), shape=(T.size, n_base))

    def estimate(meshes, base):
        n = meshes[base].n_vertices
        pairs = zip(estimated(first, meshes, base), estimated(second, meshes, base), strict=True)
        return [None if a is None else 0.5 * (soft(a, n) + soft(b, n)) for a, b in pairs]

    return estimate


#: estimators: name -> function(meshes, base index) -> one correspondence per mesh (to the base)
ESTIMATORS = {
    "default": _match_estimator(),
    "proper": _match_estimator(faithful={"smoothing": 0.0}),
    "faithful": _match_estimator(faithful={}),
    "arap": _match_estimator(align={}),
    "network": _network_estimator(),
    "network-faithful": _network_estimator(faithful={}),
    "network-arap": _network_align_estimator(),
    "network-gated": _network_align_estimator(gate=BAD_SCORE),
    "network-gated-doubtful": _network_align_estimator(gate=DOUBTFUL_SCORE),
    "network-blend": _blend_estimator("network-arap", "network-faithful"),
    "network-fuzzy-0.5": _fuzzy_estimator("network", 0.005),
    "network-fuzzy-1": _fuzzy_estimator("network", 0.01),
    "network-faithful-fuzzy-0.5": _fuzzy_estimator("network-faithful", 0.005),
    "network-faithful-fuzzy-1": _fuzzy_estimator("network-faithful", 0.01),
}


#: the maps of each estimator of this run: (estimator, shapes, base) -> maps
_ESTIMATED = {}


def estimated(name, meshes, base) -> list:
    """The maps of the estimator ``name`` (:data:`ESTIMATORS`) on ``meshes``, computed once per run (an
    estimator built on another's maps reuses them)."""
    key = (name, tuple((m.name, m.n_vertices) for m in meshes), base)
    if key not in _ESTIMATED:
        _ESTIMATED[key] = ESTIMATORS[name](meshes, base)
    return _ESTIMATED[key]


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
        per = []
        for a, b in zip(A[1:], B[1:], strict=True):
            sa, sb = np.linalg.svd(a, compute_uv=False), np.linalg.svd(b, compute_uv=False)
            per.append(float(np.linalg.norm(sb - sa) / max(np.linalg.norm(sa - 1.0), 1e-300)))
        da, db = pdist(A.reshape(len(A), -1)), pdist(B.reshape(len(B), -1))
        ev_a = float(DifferencePCA().fit(A).explained_variance_ratio_[:2].sum())
        ev_b = float(DifferencePCA().fit(B).explained_variance_ratio_[:2].sum())
        out[kind] = {
            "sv_error": [round(x, 4) for x in per],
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


def base_mesh_area(mesh) -> float:
    v, f = mesh.vertices, mesh.faces
    return float(0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1).sum())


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
        maps = estimated(estimator, meshes, 0)
        t1 = time.perf_counter()
        if args.save_maps:
            save_maps(Path(args.save_maps) / f"{name}.{estimator}.npz", maps)
        est = collection_differences(meshes, maps, args)
        s = score(true, est, true_maps, maps, meshes[0])
        s["seconds"] = {"estimate": round(t1 - t0, 1), "differences": round(time.perf_counter() - t1, 1)}
        s["meets"] = meets(s)
        if estimator.startswith("network"):  # the score each member's network map carries
            scores = _network_scores(meshes, 0)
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
        "--estimators", default="default,proper,faithful", help=f"comma-separated, of {', '.join(ESTIMATORS)}"
    )
    p.add_argument("-k", "--k", type=int, default=64)
    p.add_argument("--basis", choices=("lb", "lb-hat"), default="lb", help="basis of the differences")
    p.add_argument("--seed", type=int, default=0, help="seed of the vertex shuffles")
    p.add_argument("--out", default=None)
    p.add_argument("--save-maps", default=None, help="folder: each estimator's maps as SET.ESTIMATOR.npz")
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
