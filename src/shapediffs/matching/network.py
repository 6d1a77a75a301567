"""A map network over a collection: pairwise maps on a sparse graph, made consistent (Consistent ZoomOut).

Directions are the project's: the edge ``(i, j)`` carries the functional map
``C_ij: L2(S_i) -> L2(S_j)``, a ``(k, k)`` matrix in the first ``k`` functions
of the two Laplace-Beltrami bases, and the point-to-point map
``T_ij: S_j -> S_i`` (``(n_j,)`` int64, vertices of ``S_i``).

The steps (:func:`build_network`):

1. **graph** (:func:`network_graph`): every shape is linked to its
   ``neighbors`` nearest shapes in a cheap descriptor space (the first
   Laplace-Beltrami eigenvalues times the area, "shape DNA", compared on a log
   scale), plus the edges of the minimum spanning tree of that space (so the
   graph is connected) and, when a base is given, the star of edges from the
   base to every member. Its size grows linearly with the collection.
2. **pairwise maps**: :func:`~shapediffs.matching.pipeline.match` once per
   undirected edge, from the shape whose name comes first (so the network does
   not depend on the order of the shapes); the reverse edge starts from the
   transposed functional map (the maps of near-isometric shapes are near-orthogonal).
3. **edge residuals** (:func:`edge_residuals`): each edge's pairwise maps
   are scored by their spectral residual (the energy ZoomOut decreases,
   :func:`~shapediffs.matching.candidates.spectral_residual`, in ``residual_size``
   functions of unit-area bases, per function), which needs no ground truth; the edge's
   prior weight is ``exp(-(r / r_0)^2 / 2)``, ``r_0`` the ``residual_quantile``
   quantile of the residuals over the edges (:func:`residual_weights`). A wrong
   map (a swapped limb, a flip) cannot transport the low frequencies and has a
   large residual, but it may close 3-cycles with other wrong maps; the prior
   keeps such a cluster from outvoting the good maps.
4. **Consistent ZoomOut** (Huang, Ren, Ovsjanikov, Guibas, SGP 2020), on unit-area bases
   (scale-free, as :func:`~shapediffs.matching.pipeline.match`): from
   ``k_start`` to ``k_final`` functions, ``step`` per iteration, each iteration
   (a) weighs every edge by the cycle consistency of its 3-cycles
   (:func:`cycle_weights`) times its prior weight, (b) computes the consistent latent basis of the
   weighted network (:func:`latent_basis`), (c) converts every edge's map
   through the latent basis, ``T_ij`` the nearest neighbour of
   ``Phi_j Y_j`` among ``Phi_i Y_i`` on farthest-point samples, and (d) fits
   the functional maps of those pointwise maps with ``step`` more functions.
5. **latent basis** at ``k_final`` (the canonical consistent latent basis of
   Huang, Ovsjanikov, Guibas, SGP 2019, "Limit shapes"): ``Y_i`` ``(k, m)``
   with ``C_ij Y_i ~ Y_j`` on every edge, ``sum_i Y_i^T Y_i = n I``, its
   columns ordered by the frequency ``Y^T diag(lambda) Y`` summed over the
   network. ``Y_i`` is the functional map from the latent space (the limit
   shape) to ``S_i``; the consistent map between any two shapes, edge or not,
   is :meth:`MapNetwork.point_map`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..bases import LBBasis, lb_basis
from ..maps import nearest_neighbors
from ..mesh import Mesh
from .candidates import spectral_residual
from .convert import check_lb_basis, fmap_to_p2p, p2p_to_fmap
from .latent import latent_basis, normalised_latent
from .pipeline import MatchOptions, match, unit_area_basis
from .refine import zoomout
from .sampling import farthest_point_samples, fit_on_samples

__all__ = [
    "EXACT_RESIDUAL",
    "WEIGHTS",
    "MapNetwork",
    "NetworkOptions",
    "build_network",
    "consistent_zoomout",
    "cycle_inconsistency",
    "cycle_weights",
    "edge_residuals",
    "network_graph",
    "refined_latent_map",
    "residual_weights",
    "shape_dna",
]

WEIGHTS = ("residual", "cycle", "uniform")


@dataclass(frozen=True)
class NetworkOptions:
    """How :func:`build_network` builds and refines a map network.

    Attributes
    ----------
    neighbors : int
        Nearest shapes each shape is matched to in the descriptor space.
    descriptor_size : int
        Eigenvalues of the shape-DNA descriptor the graph is built in.
    matching : MatchOptions
        The pairwise maps on the edges (default ``MatchOptions(competing=())``: the two fits through the
        Discrete Optimization stage alone; with the pairwise default, the network makes two wrongly matched
        FAUST people worse, docs/matching.md).
    k_start, k_final, step : int
        Consistent ZoomOut grows the maps from ``k_start`` to ``k_final``
        functions, ``step`` per iteration.
    latent_ratio : float
        The latent basis keeps ``latent_ratio * k`` (rounded down) of the ``k`` consistent functions at
        map size ``k`` (the others are the least consistent ones).
    samples : int or None
        Farthest-point samples per shape the iterations run on (None: every vertex).
    weights : {"residual", "cycle", "uniform"}
        Edge weights: the consistency of the 3-cycles times the prior of the pairwise maps' spectral
        residuals (:func:`residual_weights`), the 3-cycles alone, or all 1.
    residual_size : int
        Functions the edges' spectral residuals are measured in.
    residual_quantile : float
        The residual ``r_0`` of weight ``exp(-1/2)`` is this quantile of the edges' residuals.
    """

    neighbors: int = 3
    descriptor_size: int = 20
    matching: MatchOptions = field(default_factory=lambda: MatchOptions(competing=()))
    k_start: int = 30
    k_final: int = 60
    step: int = 5
    latent_ratio: float = 0.9
    samples: int | None = 1000
    weights: str = "residual"
    residual_size: int = 20
    residual_quantile: float = 0.1

    def __post_init__(self):
        if not isinstance(self.matching, MatchOptions):
            raise TypeError(f"NetworkOptions.matching must be a MatchOptions, got {type(self.matching).__name__}")
        for name in ("neighbors", "descriptor_size", "k_start", "k_final", "step", "residual_size"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"NetworkOptions.{name} must be a positive integer, got {v!r}")
        if self.k_final < self.k_start:
            raise ValueError(f"NetworkOptions.k_final ({self.k_final}) is smaller than k_start ({self.k_start})")
        if self.k_start > self.pairwise_size():
            raise ValueError(
                f"NetworkOptions.k_start ({self.k_start}) is larger than the pairwise maps "
                f"({self.pairwise_size()} functions)"
            )
        if not 0 < self.latent_ratio <= 1:
            raise ValueError(f"NetworkOptions.latent_ratio must lie in (0, 1], got {self.latent_ratio!r}")
        if self.samples is not None and (not isinstance(self.samples, (int, np.integer)) or self.samples < 1):
            raise ValueError(f"NetworkOptions.samples must be a positive integer or None, got {self.samples!r}")
        if not 0 < self.residual_quantile <= 1:
            raise ValueError(f"NetworkOptions.residual_quantile must lie in (0, 1], got {self.residual_quantile!r}")
        if self.weights not in WEIGHTS:
            raise ValueError(f"NetworkOptions.weights must be one of {WEIGHTS}, got {self.weights!r}")

    def pairwise_size(self) -> int:
        """Functions of the pairwise maps :attr:`matching` estimates."""
        m = self.matching
        return m.k_final if m.refine in ("discrete", "zoomout") else min(m.fit.k_source, m.fit.k_target)

    def basis_size(self) -> int:
        """Eigenpairs every shape's basis needs."""
        return max(self.k_final, *self.matching.basis_sizes(), self.descriptor_size + 1, self.residual_size)

    def latent_size(self, k: int) -> int:
        """Latent functions kept at map size ``k``."""
        return max(1, int(self.latent_ratio * k))


def shape_dna(basis: LBBasis, size: int = 20) -> np.ndarray:
    """``(size,)`` scale-free spectral descriptor: ``log(lambda_1..size * area)``."""
    check_lb_basis(basis, size + 1, "shape_dna: basis")
    area = float(basis.operators.mass_diagonal.sum())
    return np.log(np.maximum(basis.eigenvalues[1 : size + 1] * area, 1e-12))


def network_graph(descriptors, *, neighbors: int = 3, star: int | None = None) -> list:
    """Undirected edges ``(i, j)``, ``i < j``: nearest neighbours, the minimum spanning tree, the base star.

    Parameters
    ----------
    descriptors : (n, d) array
        One descriptor per shape (:func:`shape_dna`).
    neighbors : int
        Each shape's nearest shapes in Euclidean distance.
    star : int, optional
        A shape linked to every other (the base).

    Returns
    -------
    sorted list of ``(i, j)`` int pairs.
    """
    from scipy.sparse.csgraph import minimum_spanning_tree

    X = np.asarray(descriptors, dtype=np.float64)
    n = X.shape[0]
    if n < 2:
        raise ValueError("a map network needs at least two shapes")
    D = np.sqrt(np.maximum(((X[:, None, :] - X[None, :, :]) ** 2).sum(-1), 0.0))
    edges = set()
    for i in range(n):
        order = [j for j in np.argsort(D[i], kind="stable") if j != i]
        edges.update((min(i, j), max(i, j)) for j in order[:neighbors])
    tree = minimum_spanning_tree(np.maximum(D, 1e-300) * (1 - np.eye(n))).tocoo()
    edges.update((min(a, b), max(a, b)) for a, b in zip(tree.row.tolist(), tree.col.tolist(), strict=True))
    if star is not None:
        edges.update((min(star, j), max(star, j)) for j in range(n) if j != star)
    return sorted((int(a), int(b)) for a, b in edges)


def _triangles(edges) -> list:
    """The 3-cycles of an undirected edge list, as sorted triples."""
    adj: dict = {}
    for a, b in edges:
        adj.setdefault(a, set()).add(b)
        adj.setdefault(b, set()).add(a)
    out = []
    for a, b in edges:
        for c in sorted(adj[a] & adj[b]):
            if c > b:
                out.append((a, b, c))
    return out


def cycle_weights(fmaps: dict, k: int, edges) -> dict:
    """Edge weights from the consistency of the network's 3-cycles.

    The cost of the directed cycle ``i -> j -> l -> i`` is the largest over its
    three starting shapes of ``||C_li C_jl C_ij - I||_F / sqrt(k)`` (maps at
    size ``k``). An edge's inconsistency ``d_e`` is the smallest cost of the
    cycles through it: a good map closes at least one cycle of good maps, a bad
    one spoils every cycle it is on. Its weight is ``exp(-(d_e / d_med)^2 / 2)``,
    ``d_med`` the median of ``d`` over the edges on cycles; an edge on no cycle
    has weight 1.

    Parameters
    ----------
    fmaps : dict
        ``(i, j)`` -> ``C_ij`` for both directions of every edge.
    k : int
    edges : list of undirected ``(i, j)``

    Returns
    -------
    dict ``(i, j)`` -> weight in (0, 1], both directions.
    """
    d = cycle_inconsistency(fmaps, k, edges)
    on = [v for v in d.values() if np.isfinite(v)]
    scale = max(float(np.median(on)), 1e-12) if on else 1.0
    return {e: 1.0 if not np.isfinite(v) else float(np.exp(-((v / scale) ** 2) / 2)) for e, v in d.items()}


#: A residual below this (a fraction of the bases' energy) counts as exact in :func:`residual_weights`.
EXACT_RESIDUAL = 0.01


def edge_residuals(bases, pairwise: dict, k: int = 20) -> dict:
    """Each edge's spectral residual: the fraction of the bases' energy its pairwise maps do not transport.

    For ``T_ij: S_j -> S_i`` and its least-squares functional map ``C`` ``(k, k)`` on unit-area
    bases, :func:`~shapediffs.matching.candidates.spectral_residual` ``sum_v a_v ||Phi_j[v] -
    C Phi_i[T_ij[v]]||^2`` divided by ``k`` (the energy of the ``k`` orthonormal functions): 0 when
    ``T_ij`` carries the first ``k`` functions of ``S_i`` onto those of ``S_j``, of order 1 for an
    unrelated map. An edge's residual is the mean over its two directions. It needs no ground truth
    and does not depend on the meshes' scale.

    Parameters
    ----------
    bases : list of LBBasis
        At least ``k`` functions each.
    pairwise : dict
        ``(i, j)`` -> ``T_ij``, both directions of every edge.
    k : int

    Returns
    -------
    dict ``(i, j)`` -> residual, both directions (equal).
    """
    unit = {}
    one = {}
    for i, j in pairwise:
        for s in (i, j):
            if s not in unit:
                unit[s] = unit_area_basis(bases[s])
        T = np.asarray(pairwise[(i, j)])
        C = p2p_to_fmap(T, unit[i], unit[j], k, k)
        one[(i, j)] = spectral_residual(C, T, unit[i], unit[j]) / k
    return {(i, j): (r + one.get((j, i), r)) / 2 for (i, j), r in one.items()}


def residual_weights(residuals: dict, quantile: float = 0.1) -> dict:
    """Prior edge weights ``exp(-(r / r_0)^2 / 2)`` in (0, 1] from :func:`edge_residuals`.

    ``r_0`` is the ``quantile`` of the residuals over the edges (the best edges' residual), at least
    :data:`EXACT_RESIDUAL`: the weights depend on the residuals' ratios to the best edges', and
    residuals at round-off level all weigh about 1. Shapes joined to the rest by light edges only
    take their latent basis through their heaviest edge (:func:`latent_basis`).
    """
    r0 = max(float(np.quantile(np.fromiter(residuals.values(), float), quantile)), EXACT_RESIDUAL)
    return {e: float(np.exp(-((r / r0) ** 2) / 2)) for e, r in residuals.items()}


def cycle_inconsistency(fmaps: dict, k: int, edges) -> dict:
    """``(i, j)`` -> the smallest cost of the 3-cycles through the edge (``inf`` when on none); see
    :func:`cycle_weights`."""
    eye = np.eye(k)
    best = dict.fromkeys(fmaps, np.inf)
    for a, b, c in _triangles(edges):
        for i, j, l in ((a, b, c), (a, c, b)):
            Cij, Cjl, Cli = (fmaps[e][:k, :k] for e in ((i, j), (j, l), (l, i)))
            cost = max(
                np.linalg.norm(Cli @ Cjl @ Cij - eye),
                np.linalg.norm(Cij @ Cli @ Cjl - eye),
                np.linalg.norm(Cjl @ Cij @ Cli - eye),
            ) / np.sqrt(k)
            for e in ((i, j), (j, l), (l, i)):
                best[e] = min(best[e], cost)
    return best


def consistent_zoomout(bases, fmaps: dict, edges, options: NetworkOptions, samples=None, prior=None):
    """Consistent ZoomOut of a network's maps from ``options.k_start`` to ``options.k_final`` functions.

    Parameters
    ----------
    bases : list of LBBasis
        One per shape, at least ``options.k_final`` functions.
    fmaps : dict
        ``(i, j)`` -> initial ``C_ij`` (at least ``(k_start, k_start)``), both directions of every edge.
    edges : list of undirected ``(i, j)``
    options : NetworkOptions
    samples : list of int arrays, optional
        Each shape's sampled vertices (default: ``options.samples`` farthest-point samples).
    prior : dict, optional
        ``(i, j)`` -> a fixed weight multiplying every iteration's weights (:func:`residual_weights`);
        default all 1.

    Returns
    -------
    fmaps : dict ``(i, j)`` -> ``(k_final, k_final)`` maps of the last iteration
    weights : dict ``(i, j)`` -> weight used by the last latent basis
    latent : tuple ``(Y, latent_eigenvalues, residual)`` of :func:`latent_basis` at ``k_final``
    """
    if samples is None:
        samples = [_samples(B, options.samples) for B in bases]
    lams = [B.eigenvalues for B in bases]
    k = options.k_start
    maps = {e: np.asarray(C, dtype=np.float64)[:k, :k] for e, C in fmaps.items()}
    prior = dict.fromkeys(maps, 1.0) if prior is None else prior
    while True:
        cycles = cycle_weights(maps, k, edges) if options.weights != "uniform" else dict.fromkeys(maps, 1.0)
        weights = {e: w * prior[e] for e, w in cycles.items()}
        latent = latent_basis(maps, weights, lams, k, options.latent_size(k))
        if k >= options.k_final:
            return maps, weights, latent
        k_next = min(k + options.step, options.k_final)
        Y = latent[0]
        emb = [B.eigenvectors[s, :k] @ Y[i] for i, (B, s) in enumerate(zip(bases, samples, strict=True))]
        into = {}  # shape i -> the shapes j of the edges (i, j): one nearest-neighbour search per shape
        for i, j in maps:
            into.setdefault(i, []).append(j)
        T_sub = {}  # (i, j) -> samples of S_j -> vertices of S_i
        for i, js in into.items():
            hits = np.split(
                nearest_neighbors(np.vstack([emb[j] for j in js]), emb[i]),
                np.cumsum([len(samples[j]) for j in js[:-1]]),
            )
            T_sub.update({(i, j): samples[i][h] for j, h in zip(js, hits, strict=True)})
        new = {}
        for i, j in maps:
            new[(i, j)] = fit_on_samples(bases[j], k_next, samples[j], bases[i].eigenvectors[T_sub[(i, j)], :k_next])
        maps, k = new, k_next


def _samples(basis: LBBasis, count) -> np.ndarray:
    n = basis.n_vertices
    if count is None or count >= n:
        return np.arange(n, dtype=np.int64)
    return farthest_point_samples(basis.mesh.vertices, count)


def refined_latent_map(basis_i: LBBasis, basis_j: LBBasis, latent_i, latent_j, options: MatchOptions) -> np.ndarray:
    """The consistent ``T: S_j -> S_i`` of a network refined on its own by ZoomOut.

    ``T`` starts as the nearest latent embeddings (``Phi_j Y_j`` among ``Phi_i Y_i``, ``Y`` ``(k, m)``
    the shapes' :meth:`MapNetwork.map_basis`, as :meth:`MapNetwork.point_map`); its ``(k, k)`` functional map is refined
    from ``k`` to ``options.k_final`` functions (``options.step`` per iteration, over every vertex of
    meshes up to ``options.zoomout_samples`` vertices) on unit-area bases (scale-free, as in ``match``):
    the network fixes which part goes where, the pairwise refinement the detail. Returns ``(n_j,)``
    int64, vertices of ``S_i``.
    """
    k = latent_i.shape[0]
    T = nearest_neighbors(basis_j.eigenvectors[:, :k] @ latent_j, basis_i.eigenvectors[:, :k] @ latent_i)
    Ui, Uj = unit_area_basis(basis_i), unit_area_basis(basis_j)
    C = p2p_to_fmap(T, Ui, Uj, k, k)
    if options.k_final <= k:
        return fmap_to_p2p(C, Ui, Uj)
    return zoomout(C, Ui, Uj, options.k_final, step=options.step, samples=options.zoomout_samples)[1]


@dataclass(frozen=True, eq=False)
class MapNetwork:
    """A collection's map network (:func:`build_network`).

    Attributes
    ----------
    names : list of str
        Shape names (the meshes' names), in the order of the input.
    bases : list of LBBasis
    edges : list of undirected ``(i, j)``, ``i < j``
    pairwise : dict
        ``(i, j)`` -> ``T_ij: S_j -> S_i`` of the pairwise estimation (both directions of every edge:
        one from :func:`~shapediffs.matching.pipeline.match`, the reverse converted from the transposed
        functional map).
    fmaps : dict
        ``(i, j)`` -> ``C_ij`` ``(k, k)`` after Consistent ZoomOut.
    weights : dict
        ``(i, j)`` -> the edge's weight in the last iteration (cycle consistency times the residual prior).
    residuals : dict
        ``(i, j)`` -> the edge's spectral residual (:func:`edge_residuals`).
    latent : (n, k, m) array
        The canonical consistent latent basis: ``latent[i]`` maps the latent space to ``S_i``,
        ``sum_i latent[i]^T latent[i] = n I`` (:attr:`map_latent` made canonical,
        :func:`~shapediffs.matching.latent.normalised_latent`).
    latent_eigenvalues : (m,) array
        The latent functions' mean frequencies (the limit shape's spectrum).
    seconds : dict
        ``bases``, ``pairwise``, ``consistent`` (residuals included).
    options : NetworkOptions
        The options the network was built with (:meth:`refined_map` refines with their
        :attr:`~NetworkOptions.matching`).
    map_latent : (n, k, m) array or None
        The latent basis solved on the unit-area bases times ``sqrt(area_i)`` (``latent`` up to a common
        ``(m, m)`` matrix), whose embeddings ``Phi_i map_latent[i]`` do not depend on the meshes' scales:
        the maps between shapes are found in it (:meth:`point_map`, :meth:`refined_map`); None: ``latent``.
    """

    names: list
    bases: list
    edges: list
    pairwise: dict
    fmaps: dict
    weights: dict
    residuals: dict
    latent: np.ndarray
    latent_eigenvalues: np.ndarray
    seconds: dict
    options: NetworkOptions = field(default_factory=NetworkOptions)
    map_latent: np.ndarray | None = None

    @property
    def size(self) -> int:
        """Functions ``k`` of the consistent maps."""
        return self.latent.shape[1]

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(
                f"no shape named {name!r} in this network (shapes: {', '.join(self.names[:5])}...)"
            ) from None

    def embedding(self, i: int) -> np.ndarray:
        """``(n_i, m)``: the latent functions on shape ``i`` (``Phi_i Y_i``)."""
        return self.bases[i].eigenvectors[:, : self.size] @ self.latent[i]

    def map_basis(self, i: int) -> np.ndarray:
        """``(k, m)``: shape ``i``'s latent basis the maps between shapes are found in (:attr:`map_latent`)."""
        return (self.latent if self.map_latent is None else self.map_latent)[i]

    def point_map(self, i: int, j: int) -> np.ndarray:
        """The consistent ``T: S_j -> S_i`` (``(n_j,)``, vertices of ``S_i``): nearest ``Phi`` :meth:`map_basis`."""
        return nearest_neighbors(*(self.bases[s].eigenvectors[:, : self.size] @ self.map_basis(s) for s in (j, i)))

    def functional_map(self, i: int, j: int) -> np.ndarray:
        """The consistent ``C_ij = Y_j Y_i^+`` ``(k, k)``."""
        return self.latent[j] @ np.linalg.pinv(self.latent[i])

    def refined_map(self, i: int, j: int, options: MatchOptions | None = None) -> np.ndarray:
        """The consistent ``T: S_j -> S_i`` refined on its own by ZoomOut (:func:`refined_latent_map`;
        default ``options``: the network's :attr:`NetworkOptions.matching`)."""
        o = self.options.matching if options is None else options
        return refined_latent_map(self.bases[i], self.bases[j], self.map_basis(i), self.map_basis(j), o)

    def neighbours(self, i: int) -> list:
        """Shapes sharing an edge with ``i``."""
        return sorted({b if a == i else a for a, b in self.edges if i in (a, b)})


def _match_edge(task) -> tuple:
    """``(C_ij (k_start, k_start), T_ij: S_j -> S_i, T_ji: S_i -> S_j)`` of an edge matched from ``i`` to
    ``j``; ``task`` is ``(mesh_i, mesh_j, basis_i, basis_j, NetworkOptions)`` (picklable, for a process pool)."""
    mesh_i, mesh_j, basis_i, basis_j, o = task
    r = match(mesh_i, mesh_j, options=o.matching, source_basis=basis_i, target_basis=basis_j)
    k = min(r.fmap.shape)
    # the transpose inverts the map on unit-area bases, where near-isometric maps are near-orthogonal
    C = r.fmap[:k, :k] * np.sqrt(basis_i.operators.mass_diagonal.sum() / basis_j.operators.mass_diagonal.sum())
    T_ji = fmap_to_p2p(C.T, unit_area_basis(basis_j), unit_area_basis(basis_i))
    return np.array(r.fmap[: o.k_start, : o.k_start]), np.asarray(r.p2p, dtype=np.int64), T_ji


def _solve_basis(task):
    """The Laplace-Beltrami basis of ``task = (mesh, k)`` (picklable, for a process pool)."""
    mesh, k = task
    return lb_basis(mesh, k, solver="auto")


def build_network(
    meshes,
    *,
    base: int | None = None,
    options: NetworkOptions | None = None,
    bases=None,
    log=None,
    pair_cache=None,
    executor=None,
) -> MapNetwork:
    """Build a collection's map network: graph, pairwise maps, Consistent ZoomOut, latent basis.

    Parameters
    ----------
    meshes : list of Mesh
    base : int, optional
        A shape linked to every other (the base of the differences); None: no star (the limit shape).
    options : NetworkOptions, optional
    bases : list of LBBasis, optional
        Each mesh's basis with at least :meth:`NetworkOptions.basis_size` functions (default: solved here).
    log : callable, optional
        Called as ``log(message)`` with one line as each step is done: ``"bases: i of n (name)"``,
        ``"pairwise: i of m (name -> name)"``, and when the last stage starts,
        ``"consistent: Consistent ZoomOut over m edges"``.
    pair_cache : object, optional
        Pairwise maps kept between runs (a store resuming a killed run): ``pair_cache.get(i, j)`` returns
        ``(C_ij, T_ij, T_ji)`` of the edge matched from ``i`` to ``j`` (``C_ij`` ``(k_start, k_start)``,
        ``T_ij: S_j -> S_i``, ``T_ji: S_i -> S_j``) or ``None``, and ``pair_cache.put(i, j, C_ij, T_ij, T_ji)``
        is called after each edge matched here.
    executor : object, optional
        Runs the bases (when solved here) and the edges' pairwise maps through ``executor.map(fn, tasks)``
        (e.g. a :class:`concurrent.futures.ProcessPoolExecutor`; results in the order of the tasks, so the
        network is the same as without); default: one after the other in this process.

    Returns
    -------
    MapNetwork
    """
    o = NetworkOptions() if options is None else options
    if not isinstance(o, NetworkOptions):
        raise TypeError(f"build_network: options must be a NetworkOptions, got {type(o).__name__}")
    meshes = list(meshes)
    for m in meshes:
        if not isinstance(m, Mesh):
            raise TypeError(f"build_network: meshes must be Mesh objects, got {type(m).__name__}")
    n = len(meshes)
    report = log if log is not None else (lambda message: None)
    seconds = {}
    t0 = time.perf_counter()
    ks = o.basis_size()
    run = map if executor is None else executor.map
    if bases is None:
        for m in meshes:
            if ks >= m.n_vertices:
                raise ValueError(f"build_network: mesh {m.name!r} has {m.n_vertices} vertices, too few for {ks}")
        bases = []
        for m, B in zip(meshes, run(_solve_basis, [(m, ks) for m in meshes]), strict=True):
            bases.append(B)
            report(f"bases: {len(bases)} of {n} ({m.name})")
    else:
        bases = [
            check_lb_basis(B, ks, f"build_network: basis of {m.name!r}") for B, m in zip(bases, meshes, strict=True)
        ]
    seconds["bases"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    edges = network_graph(
        np.array([shape_dna(B, o.descriptor_size) for B in bases]), neighbors=min(o.neighbors, n - 1), star=base
    )
    names = [m.name for m in meshes]
    # matched from the first name: the same in any order
    directed = [tuple(sorted(e, key=lambda s: (names[s], s))) for e in edges]
    known = {e: None if pair_cache is None else pair_cache.get(*e) for e in directed}
    todo = [e for e in directed if known[e] is None]
    tasks = [(meshes[i], meshes[j], bases[i], bases[j], o) for i, j in todo]
    for (i, j), got in zip(todo, run(_match_edge, tasks), strict=True):
        known[(i, j)] = got
        report(f"pairwise: {directed.index((i, j)) + 1} of {len(edges)} ({names[i]} -> {names[j]})")
        if pair_cache is not None:
            pair_cache.put(i, j, *got)
    # Consistent ZoomOut on unit-area bases (C_ij sqrt(a_i / a_j) there), its results carried back
    areas = np.array([float(B.operators.mass_diagonal.sum()) for B in bases])
    pairwise, fmaps = {}, {}
    for i, j in directed:
        C, pairwise[(i, j)], pairwise[(j, i)] = known[(i, j)]
        C = C * np.sqrt(areas[i] / areas[j])
        fmaps[(i, j)], fmaps[(j, i)] = C, C.T.copy()
    seconds["pairwise"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    report(f"consistent: Consistent ZoomOut over {len(edges)} edges")
    residuals = edge_residuals(bases, pairwise, o.residual_size)
    prior = residual_weights(residuals, o.residual_quantile) if o.weights == "residual" else None
    unit = [unit_area_basis(B) for B in bases]
    fmaps, weights, (Y, lam, _) = consistent_zoomout(unit, fmaps, edges, o, prior=prior)
    fmaps = {(i, j): C * np.sqrt(areas[j] / areas[i]) for (i, j), C in fmaps.items()}
    carried = Y * np.sqrt(areas)[:, None, None]
    Y, lam = normalised_latent(carried, [B.eigenvalues for B in bases])
    seconds["consistent"] = time.perf_counter() - t0
    return MapNetwork(names, bases, edges, pairwise, fmaps, weights, residuals, Y, lam, seconds, o, carried)
