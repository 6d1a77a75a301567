"""Ground-truth-free quality of estimated maps: distortion, coverage, stretch, orientation, cycle consistency.

A map ``T: N -> M`` (``(n_N,)`` int64, vertices of ``M``) is scored by numbers that need no ground
truth (:class:`MapQuality`). Four look at the map alone:

``distortion``
    ``||C^T C - I||_F / sqrt(k)`` of its functional map ``C`` ``(k, k)`` in the first ``k``
    Laplace-Beltrami functions, divided by ``sqrt(area(N) / area(M))``: 0 for an area-preserving map
    (up to scale).
``coverage``
    The fraction of the area of ``M`` at vertices that ``T`` hits: 1 for a surjective map, small when
    ``T`` collapses parts of ``M``.
``stretch``
    The total length of the images of ``N``'s edges over the total length of those edges, each in
    ``sqrt(area)`` of its own mesh (:func:`edge_stretch`): 1 for an isometry between identical
    meshes, a little above 1 for a correct map between two tessellations, large where ``T`` tears
    ``N`` apart (a swapped limb, a folded patch: the edges across the seam land far apart).
``reversed``
    The fraction of ``N``'s area whose triangles ``T`` maps with reversed orientation
    (:func:`~shapediffs.matching.candidates.reversed_area`): 0 for an orientation-preserving map,
    about 1 for a mirror image, the area of the limbs for a swap of two symmetric limbs (the only term
    here that tells a map from its mirror image on a symmetric shape).

and one at the map network:

``cycle``
    How far ``T`` lies from the other routes from ``N`` to ``M`` in a map network: for each route
    ``R = T_MK o T_KN`` through a third shape ``K`` (``R[v] = T_MK[T_KN[v]]``), the area-weighted mean
    over the vertices ``v`` of ``N`` of ``|x_M(T[v]) - x_M(R[v])|`` divided by ``sqrt(area(M))`` (the
    unit of the geodesic errors of :mod:`~shapediffs.matching.evaluate`, Euclidean instead of
    geodesic); the median over the routes. A correct map agrees with the routes through correct maps;
    a wrong one disagrees with most of them, but in a network whose maps are mostly wrong a correct
    map disagrees too.

:attr:`MapQuality.score` folds the four per-map terms into one number in ``(0, 1]`` (1: good),
``exp(-(distortion / 0.22 + (1 - coverage) / 0.19 + (stretch - 1) / 0.21 + reversed / 0.09) / 4)``
(:data:`SCALES`: each the midpoint between the medians of the correct maps, error < 2, and of the
wrong ones, error > 5, of FAUST_r networks; a term that was not measured is left out), and
:attr:`MapQuality.bad` flags a score below :data:`BAD_SCORE` ``= 0.3``, a map not to be used as it
is: below every correct map (error < 2) and every map of error 2-5 measured (pairwise maps down to
0.47, members' refined maps down to 0.36), where 64 of 83 wrong pairwise maps and 4 of 10 wrong
members' maps fall; a score below :data:`DOUBTFUL_SCORE` ``= 0.42`` is doubtful (named, not refused:
the other 6 wrong members score 0.33-0.41, and correct members of error 2-3 as low as 0.36).
A member's map through a map network is judged bad also when its own pairwise map to the base was
judged bad and the network map is not clearly good (:func:`network_map_bad`: score below
:data:`DOUBTFUL_SCORE`): routed around a wrong pairwise map, a doubtful score is no evidence that the
rerouting worked: doubtful scores hold wrong members' maps as well as right ones.
The cycle disagreement is reported but does not enter the score: it
rests on the network's majority being right, and on networks of mostly wrong maps (SCAPE_a) it
ranks the maps the wrong way round (``benchmarks/bench_map_quality.py``, the table in
docs/network.md).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..bases import LBBasis
from .candidates import reversed_area
from .convert import p2p_to_fmap

__all__ = [
    "BAD_SCORE",
    "DOUBTFUL_SCORE",
    "SCALES",
    "MapQuality",
    "coverage",
    "edge_stretch",
    "fmap_distortion",
    "map_quality",
    "member_quality",
    "network_map_bad",
    "network_quality",
    "route_disagreement",
    "score_text",
]

#: Scales of the distortion, the uncovered area, the stretch beyond 1 and the reversed area in
#: :attr:`MapQuality.score` (module docstring).
SCALES = {"distortion": 0.22, "coverage": 0.19, "stretch": 0.21, "reversed": 0.09}
#: Score below which a map is judged bad and refused (module docstring).
BAD_SCORE = 0.3
#: Score below which a map is doubtful: named with the scores, not refused (module docstring).
DOUBTFUL_SCORE = 0.42


def network_map_bad(score: float, pairwise_score: float) -> bool:
    """Whether a member's map through a map network is judged bad: its ``score`` is below :data:`BAD_SCORE`, or
    the score of the member's own pairwise map to the base (``pairwise_score``) is below :data:`BAD_SCORE` and
    ``score`` below :data:`DOUBTFUL_SCORE` (module docstring)."""
    return score < BAD_SCORE or (pairwise_score < BAD_SCORE and score < DOUBTFUL_SCORE)


def score_text(score: float) -> str:
    """``score`` with the fewest decimals (at least 2) that keep it on its side of :data:`BAD_SCORE` and
    :data:`DOUBTFUL_SCORE`: ``0.4176`` is ``"0.418"`` (not ``"0.42"``, which would read as not doubtful),
    ``0.2996`` is ``"0.2996"``."""
    for digits in range(2, 7):
        shown = round(score, digits)
        if all((shown < t) == (score < t) for t in (BAD_SCORE, DOUBTFUL_SCORE)):
            return f"{score:.{digits}f}"
    return repr(score)


@dataclass(frozen=True)
class MapQuality:
    """The ground-truth-free quality of one map (module docstring).

    Attributes
    ----------
    cycle : float
        Median disagreement with the network's routes, in ``sqrt(area)`` of the source (``nan``: no route).
    distortion : float
        ``||C^T C - I||_F / sqrt(k)``.
    coverage : float
        Fraction of the source's area hit.
    routes : int
        Routes the cycle disagreement was measured on.
    stretch : float
        :func:`edge_stretch` (``nan``: not measured, as in scores stored before it).
    reversed : float
        Fraction of the target's area mapped with reversed orientation (``nan``: not measured).
    """

    cycle: float
    distortion: float
    coverage: float
    routes: int
    stretch: float = float("nan")
    reversed: float = float("nan")

    def terms(self) -> dict:
        """The score's terms, each over its scale in :data:`SCALES` (0: perfect; those measured)."""
        excess = {
            "distortion": self.distortion,
            "coverage": 1.0 - self.coverage,
            "stretch": self.stretch - 1.0,
            "reversed": self.reversed,
        }
        return {k: max(v, 0.0) / SCALES[k] for k, v in excess.items() if np.isfinite(v)}

    @property
    def score(self) -> float:
        """One number in ``(0, 1]``, 1 for a perfect map (module docstring)."""
        terms = self.terms()
        return float(np.exp(-sum(terms.values()) / len(terms)))

    @property
    def bad(self) -> bool:
        """The score is below :data:`BAD_SCORE`."""
        return self.score < BAD_SCORE

    def to_dict(self) -> dict:
        """Plain JSON: the fields, ``score`` and ``bad`` (``None``: a term not measured, ``cycle`` without routes)."""
        d = {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in asdict(self).items()}
        d = {k: (round(v, 5) if isinstance(v, float) else v) for k, v in d.items()}
        return dict(d, score=round(self.score, 5), bad=self.bad)

    @classmethod
    def from_dict(cls, d: dict) -> MapQuality:
        """Inverse of :meth:`to_dict`."""

        def value(key):
            v = d.get(key)
            return float("nan") if v is None else float(v)

        return cls(
            value("cycle"),
            float(d["distortion"]),
            float(d["coverage"]),
            int(d["routes"]),
            value("stretch"),
            value("reversed"),
        )


def route_disagreement(source_basis: LBBasis, target_basis: LBBasis, T, route) -> float:
    """Area-weighted mean ``|x_M(T[v]) - x_M(route[v])|`` over the vertices of ``N``, over ``sqrt(area(M))``.

    Parameters
    ----------
    source_basis, target_basis : LBBasis
        Of ``M`` (positions, area) and ``N`` (its vertex areas weigh the mean).
    T, route : (n_N,) int arrays
        Two maps ``N -> M``.
    """
    X = source_basis.mesh.vertices
    a = target_basis.operators.mass_diagonal
    d = np.linalg.norm(X[np.asarray(T)] - X[np.asarray(route)], axis=1)
    return float((a * d).sum() / a.sum() / np.sqrt(source_basis.operators.mass_diagonal.sum()))


def coverage(source_basis: LBBasis, T) -> float:
    """Fraction of the area of ``M`` (vertex areas of ``source_basis``) at the vertices ``T`` hits."""
    a = source_basis.operators.mass_diagonal
    return float(a[np.unique(np.asarray(T))].sum() / a.sum())


def edge_stretch(source_basis: LBBasis, target_basis: LBBasis, T) -> float:
    """Total length of the images of ``N``'s edges over their total length, each over ``sqrt(area)`` of its mesh.

    ``sum_(a,b) |x_M(T[a]) - x_M(T[b])| / sqrt(area(M))`` over ``sum_(a,b) |x_N(a) - x_N(b)| / sqrt(area(N))``,
    the sums over the edges ``(a, b)`` of ``N`` (``target_basis.mesh``); ``M`` is ``source_basis.mesh``.
    """
    M, N = source_basis.mesh, target_basis.mesh
    T = np.asarray(T)
    E = N.edges
    image = np.linalg.norm(M.vertices[T[E[:, 0]]] - M.vertices[T[E[:, 1]]], axis=1).sum() / np.sqrt(M.area)
    length = np.linalg.norm(N.vertices[E[:, 0]] - N.vertices[E[:, 1]], axis=1).sum() / np.sqrt(N.area)
    return float(image / length)


def fmap_distortion(C) -> float:
    """``||C^T C - I||_F / sqrt(k)`` of a ``(k, k)`` functional map."""
    C = np.asarray(C, dtype=np.float64)
    return float(np.linalg.norm(C.T @ C - np.eye(C.shape[1])) / np.sqrt(C.shape[1]))


def map_quality(source_basis: LBBasis, target_basis: LBBasis, T, routes=(), *, k: int = 30) -> MapQuality:
    """The :class:`MapQuality` of ``T: N -> M`` given other routes ``N -> M`` (maps of the same shape).

    Parameters
    ----------
    source_basis, target_basis : LBBasis
        Of ``M`` and ``N``, at least ``k`` functions.
    T : (n_N,) int array
    routes : iterable of (n_N,) int arrays
        Other maps ``N -> M`` (compositions through the network).
    k : int
        Size of the functional map whose distortion is measured.
    """
    routes = list(routes)
    cyc = (
        float(np.median([route_disagreement(source_basis, target_basis, T, R) for R in routes]))
        if routes
        else float("nan")
    )
    C = p2p_to_fmap(np.asarray(T), source_basis, target_basis, k, k)
    C *= np.sqrt(source_basis.operators.mass_diagonal.sum() / target_basis.operators.mass_diagonal.sum())
    return MapQuality(
        cyc,
        fmap_distortion(C),
        coverage(source_basis, T),
        len(routes),
        edge_stretch(source_basis, target_basis, T),
        reversed_area(source_basis.mesh, target_basis.mesh, T),
    )


def network_quality(network, *, k: int = 30) -> dict:
    """Quality of every pairwise map of a :class:`~shapediffs.matching.network.MapNetwork`.

    The routes of ``T_ij: S_j -> S_i`` go through every ``l`` with edges to both: ``T_il o T_lj``.

    Returns
    -------
    dict ``(i, j)`` -> :class:`MapQuality`, both directions of every edge.
    """
    P = network.pairwise
    out = {}
    for (i, j), T in P.items():
        routes = [P[(i, m)][P[(m, j)]] for m in range(len(network.names)) if (i, m) in P and (m, j) in P]
        out[(i, j)] = map_quality(network.bases[i], network.bases[j], T, routes, k=k)
    return out


def member_quality(network, base: int, maps: dict, *, k: int = 30) -> dict:
    """Quality of each member's map to the base, against the routes through its network neighbours.

    The routes of member ``j``'s map ``T_j: S_j -> S_base`` are the pairwise map ``base -> j`` of the
    network (when it is an edge) and, for each neighbour ``l`` of ``j`` with a map in ``maps``,
    ``T_l o T_lj`` (``T_lj`` the pairwise map ``S_j -> S_l``).

    Parameters
    ----------
    network : MapNetwork
    base : int
    maps : dict
        Shape index -> ``T_j: S_j -> S_base`` (the maps the differences use).

    Returns
    -------
    dict shape index -> :class:`MapQuality` (the base left out).
    """
    P = network.pairwise
    out = {}
    for j, T in maps.items():
        if j == base:
            continue
        routes = [P[(base, j)]] if (base, j) in P else []
        routes += [np.asarray(maps[m])[P[(m, j)]] for m in network.neighbours(j) if m != base and m in maps]
        out[j] = map_quality(network.bases[base], network.bases[j], T, routes, k=k)
    return out
