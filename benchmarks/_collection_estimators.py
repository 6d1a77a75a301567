"""The estimators of ``bench_estimated_collections.py``: name -> ``(meshes, base) -> maps``.

Each estimator takes the list of meshes and the base's index and returns one correspondence per mesh to
the base (``N_i -> base``: an ``(n_i,)`` int array or an ``(n_i, n_base)`` row-stochastic sparse
matrix; ``None`` for the base). Matchings, map networks, alignments and whole estimators' maps are
computed once per run and shared by the estimators built on them (:func:`estimated`); the list and what
each does is in the benchmark's docstring.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import scipy.sparse as sp

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "src"))

from shapediffs.matching.quality import BAD_SCORE, DOUBTFUL_SCORE  # noqa: E402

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


def network_scores(meshes, base) -> dict:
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
    only the maps whose quality score (:func:`network_scores`) is at least ``gate``, the others taken from
    the estimator ``otherwise``."""

    def estimate(meshes, base):
        _, maps = _network(meshes, base)
        scores = network_scores(meshes, base)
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


def fuzzy_estimator(start, sigma):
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
    "spectral": _match_estimator(),
    "proper": _match_estimator(faithful={"smoothing": 0.0}),
    "faithful": _match_estimator(faithful={}),
    "arap": _match_estimator(align={}),
    "network": _network_estimator(),
    "network-faithful": _network_estimator(faithful={}),
    "network-arap": _network_align_estimator(),
    "network-gated": _network_align_estimator(gate=BAD_SCORE),
    "network-gated-doubtful": _network_align_estimator(gate=DOUBTFUL_SCORE),
    "network-blend": _blend_estimator("network-arap", "network-faithful"),
    "network-fuzzy-0.5": fuzzy_estimator("network", 0.005),
    "network-fuzzy-1": fuzzy_estimator("network", 0.01),
    "network-faithful-fuzzy-0.5": fuzzy_estimator("network-faithful", 0.005),
    "network-faithful-fuzzy-1": fuzzy_estimator("network-faithful", 0.01),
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


def base_mesh_area(mesh) -> float:
    v, f = mesh.vertices, mesh.faces
    return float(0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1).sum())
