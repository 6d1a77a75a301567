"""A collection's maps to its base estimated through a map network, each with its quality score.

:func:`network_maps` builds the network over every shape
(:func:`shapediffs.matching.network.build_network`, the base linked to every
member), takes each member's consistent map to the base refined on its own
(:meth:`~shapediffs.matching.network.MapNetwork.refined_map`) and scores it
against the routes through its neighbours
(:func:`~shapediffs.matching.quality.member_quality`); a member whose own
pairwise map to the base was judged bad keeps its network map only when that
is clearly good, at least :data:`~shapediffs.matching.quality.DOUBTFUL_SCORE`
(:func:`~shapediffs.matching.quality.network_map_bad`), else it is judged bad
too. With
``DifferenceOptions.faithful`` (the default) the refined map then goes through the faithful
refinement (:func:`~shapediffs.matching.faithful.faithful_refine`, as
``match`` does on its own maps): the network repairs the wrong maps, the
faithful step the right maps' bias toward area preservation; the edges are
matched without it, with ``NetworkOptions.matching`` (the network keeps only
their first functions). :func:`refuse_bad_maps` stops a computation whose maps
are judged bad, naming the members, so that no bad map is used silently.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from ..bases import LBBasis, lb_basis
from ..mesh import Mesh
from ..operators import laplacian_operators
from .options import DifferenceOptions, too_few_vertices
from .reestimate import QUALITY_ATTEMPTS

__all__ = ["NETWORK_FEWER", "NetworkMaps", "network_maps", "refuse_bad_maps"]

#: What lets a coarse mesh (more vertices than the fitted map's size) into a map network.
NETWORK_FEWER = "lower NetworkOptions.k_final and the matching's k_final / descriptor_k, or leave out --network"


@dataclass(frozen=True, eq=False)
class NetworkMaps:
    """Maps to the base from a map network.

    Attributes
    ----------
    maps : dict
        Member name -> ``T: member -> base`` (``(n_member,)`` int64), or with ``DifferenceOptions.faithful`` the
        vertex-to-point map ``(n_member, n_base)`` (sparse, row-stochastic; the score is its refined
        point map's); the base is not included.
    quality : dict
        Member name -> :meth:`~shapediffs.matching.quality.MapQuality.to_dict` of its map, with ``pairwise``
        (the score of the network's pairwise map of the member's edge to the base) and ``bad`` judged by
        :func:`~shapediffs.matching.quality.network_map_bad`.
    network : MapNetwork
    seconds : dict
        Wall seconds of ``bases``, ``network`` (pairwise maps and Consistent ZoomOut), ``refined`` (the
        members' maps), ``quality`` and, with ``DifferenceOptions.faithful``, ``faithful`` (the members' faithful
        refinement, spread over the workers like the refined maps).
    """

    maps: dict
    quality: dict
    network: object
    seconds: dict


def _init_worker() -> None:
    from .._workers import limit_blas_threads

    limit_blas_threads(1)


class _PoolMap:
    """``map(fn, tasks)`` on local worker processes, for :func:`~shapediffs.matching.network.build_network`:
    every task submitted at once, the results yielded in the order of the tasks; a task that fails or a
    worker that dies is raised as the members' are (:func:`shapediffs._workers.drain`, naming the shapes)."""

    def __init__(self, pool):
        self.pool = pool

    def map(self, fn, tasks):
        from .._workers import drain, submit

        futs = [(submit(self.pool, fn, task), _names(task)) for task in tasks]
        for fut, names in futs:
            got = []
            drain({fut: names}, got.append, "use fewer workers if memory is short")
            yield got[0]


def _names(task) -> str:
    """The shapes a task is about (its meshes' and bases' names, in order): ``"a"``, ``"a -> b"``."""
    names = [x.name if isinstance(x, Mesh) else x.mesh.name for x in task if isinstance(x, (Mesh, LBBasis))]
    return " -> ".join(dict.fromkeys(names))


def _member_basis(task):
    """``task = (mesh, k, DifferenceOptions)`` -> the mesh's basis of ``k`` functions (a worker's task)."""
    mesh, k, options = task
    ops = laplacian_operators(mesh, laplacian=options.laplacian, mass=options.mass)
    return lb_basis(mesh, k, operators=ops, solver=options.solver, cache_dir=options.cache_dir)


def _refined(task):
    """``task = (basis_base, basis_member, latent_base, latent_member, MatchOptions)`` -> the member's
    refined map to the base (a worker's task)."""
    from ..matching.network import refined_latent_map

    return refined_latent_map(*task)


def network_maps(
    meshes, base: int, options: DifferenceOptions, *, log=None, workers: int = 1, pair_cache=None
) -> NetworkMaps:
    """Every member's map to ``meshes[base]`` through the collection's map network, scored.

    Parameters
    ----------
    meshes : list of Mesh
    base : int
    options : DifferenceOptions
        With :attr:`~DifferenceOptions.network` set; its Laplacian, mass, solver and cache are used
        for the shapes' bases.
    log : callable, optional
        ``log(message)`` at each step, as in :func:`~shapediffs.matching.network.build_network`.
    workers : int
        Local worker processes (one BLAS thread each) the bases, the edges' pairwise maps and the
        members' refined maps are spread over; 1: all in this process. The maps are the same either way.
    pair_cache : object, optional
        The edges' pairwise maps kept between runs, as for :func:`~shapediffs.matching.network.build_network`
        (a store's :class:`~shapediffs.parallel.edges.NetworkEdges`): edges it holds are read, not matched.
    """
    from ..matching.network import build_network
    from ..matching.quality import member_quality

    o = options.network
    if o is None:
        raise ValueError("network_maps: DifferenceOptions.network is not set")
    k, faithful = options.network_basis_size(), options.faithful
    for m in meshes:
        if k >= m.n_vertices:
            raise ValueError(too_few_vertices(m, k, "the map network", NETWORK_FEWER, o.matching))
    pool = None
    if workers > 1 and len(meshes) > 2:
        from .._workers import process_pool

        pool = _PoolMap(process_pool(min(workers, len(meshes)), _init_worker))
    seconds = {}
    try:
        run = map if pool is None else pool.map
        t0 = time.perf_counter()
        bases = list(run(_member_basis, [(m, k, options) for m in meshes]))
        seconds["bases"] = time.perf_counter() - t0
        net = build_network(meshes, base=base, options=o, bases=bases, log=log, pair_cache=pair_cache, executor=pool)
        seconds["network"] = time.perf_counter() - t0 - seconds["bases"]
        t0 = time.perf_counter()
        members = [j for j in range(len(meshes)) if j != base]
        B, Y, refine = net.bases, net.map_basis, o.matching
        tasks = [(B[base], B[j], Y(base), Y(j), refine) for j in members]
        maps = dict(zip(members, run(_refined, tasks), strict=True))
        seconds["refined"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        quality = _judged(net, base, member_quality(net, base, maps))
        seconds["quality"] = time.perf_counter() - t0
        if faithful is not None:
            t0 = time.perf_counter()
            tasks = [(B[base], B[j], maps[j], faithful, o.matching) for j in members]
            maps = dict(zip(members, run(_faithful_task, tasks), strict=True))
            seconds["faithful"] = time.perf_counter() - t0
    finally:
        if pool is not None:
            pool.pool.shutdown(wait=True, cancel_futures=True)
    names = net.names
    return NetworkMaps(
        {names[j]: T for j, T in maps.items()},
        {names[j]: quality[j] for j in quality},
        net,
        seconds,
    )


def _judged(net, base: int, quality: dict) -> dict:
    """Member index -> quality dict of its network map (:meth:`~shapediffs.matching.quality.MapQuality.to_dict`)
    with ``pairwise``: the score of the network's pairwise map of the edge from the member to the base (the
    star edge, matched pair by pair before Consistent ZoomOut), and ``bad`` judged by
    :func:`~shapediffs.matching.quality.network_map_bad`: a member whose pairwise map was bad keeps its network
    map only when that scores at least :data:`~shapediffs.matching.quality.DOUBTFUL_SCORE`."""
    from ..matching.quality import map_quality, network_map_bad

    out = {}
    for j, q in quality.items():
        pairwise = map_quality(net.bases[base], net.bases[j], net.pairwise[(base, j)]).score
        out[j] = dict(q.to_dict(), pairwise=round(pairwise, 5), bad=network_map_bad(q.score, pairwise))
    return out


def _faithful_task(task):
    """One worker task: :func:`_faithful` of ``(source_basis, target_basis, T, faithful, matching)``."""
    return _faithful(*task)


def _faithful(source_basis, target_basis, T, faithful, matching):
    """``T: N -> M`` through :func:`~shapediffs.matching.faithful.faithful_refine` on unit-area bases (as
    :func:`~shapediffs.matching.match` runs it), from its functional map of size ``matching.k_final``: the
    vertex-to-point map ``(n_N, n_M)``, or the point map when ``faithful.smoothing`` is 0."""
    from ..matching.convert import p2p_to_fmap
    from ..matching.faithful import faithful_refine
    from ..matching.pipeline import unit_area_basis
    from ..matching.sampling import sample_pair

    BM, BN = unit_area_basis(source_basis), unit_area_basis(target_basis)
    k = min(matching.k_final, faithful.k)
    C = p2p_to_fmap(T, BM, BN, k, k)
    _, T, P = faithful_refine(C, BM, BN, faithful, samples=sample_pair(BM, BN, matching.zoomout_samples, "match"))
    return T if P is None else P


def refuse_bad_maps(quality: dict, where: str = "", *, network: bool = True, remedy: str | None = None) -> None:
    """Raise ``ValueError`` naming the members whose map is judged bad (``quality[name]["bad"]``).

    ``network``: the maps came through the collection's map network (else each was matched to the base
    on its own and, judged bad, estimated again, :mod:`~shapediffs.collection.reestimate`: the message
    gives the attempts' scores and suggests the network). ``remedy``: what the message tells the user to do
    (default: give landmarks for these members, or leave them out).
    """
    bad = {n: q for n, q in quality.items() if q.get("bad")}
    if not bad:
        return
    listed = "; ".join(f"{n} ({_terms(q)}{_tried(q)})" for n, q in list(bad.items())[:5])
    how = "even through the map network" if network else "matched to the base pair by pair and re-estimated"
    if remedy is None:
        remedy = "" if network else "estimate them through the map network (--network, DifferenceOptions.network), "
        remedy += "give landmarks for these members, or leave them out of the collection"
    raise ValueError(
        f"{where + ': ' if where else ''}{len(bad)} estimated map(s) judged bad without ground truth, {how}: "
        f"{listed}{' ...' if len(bad) > 5 else ''}; {remedy}"
    )


def _tried(q: dict) -> str:
    """``; re-estimates: competing 0.25, reverse 0.15`` (the scores of the attempts beyond the first)."""
    tried = {n: s for n, s in q.get(QUALITY_ATTEMPTS, {}).items() if n != "first"}
    return "; re-estimates: " + ", ".join(f"{n} {s:.2f}" for n, s in tried.items()) if tried else ""


def _terms(q: dict) -> str:
    """``score 0.12: cycle 0.2, distortion 0.5, coverage 0.6, stretch 1.4, reversed 0.3`` (the terms measured)."""
    from ..matching.quality import score_text

    terms = ("cycle", "distortion", "coverage", "stretch", "reversed")
    shown = ", ".join(f"{t} {q[t]:.2f}" for t in terms if q.get(t) is not None)
    return f"score {score_text(q['score'])}: {shown}{_rerouted(q)}"


def _rerouted(q: dict) -> str:
    """``; its pairwise map to the base scored 0.05 (bad) and the network map only 0.418, below the doubtful
    0.42`` for a network map judged bad by :func:`~shapediffs.matching.quality.network_map_bad` above the bad
    score (empty otherwise)."""
    from ..matching.quality import BAD_SCORE, DOUBTFUL_SCORE, score_text

    if not q.get("bad") or q.get("pairwise") is None or q["score"] < BAD_SCORE:
        return ""
    return (
        f"; its pairwise map to the base scored {score_text(q['pairwise'])} (bad) and the network map only "
        f"{score_text(q['score'])}, below the doubtful {DOUBTFUL_SCORE}"
    )
