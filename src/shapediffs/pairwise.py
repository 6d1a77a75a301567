"""Differences between every ordered pair of a collection's shapes, each in the first shape's own basis.

Section 7.3 describes a collection that has no map to another one by "the
singular values of all the possible pairwise maps": for shapes ``N_i`` and
``N_j`` of one collection, the differences ``V_{N_i,N_j}``, ``R_{N_i,N_j}`` of
the map between them, computed with ``N_i`` as the base, in ``N_i``'s own
Laplace-Beltrami basis (``k`` functions; the member ``N_j`` with ``k_target``
LB functions, option ``lb``, or its hat basis, option ``lb-hat``).

Unlike the relative differences ``V_{M,N_i}^-1 V_{M,N_j}`` of a
:class:`~shapediffs.collection.DifferenceSet` (all on one base ``M``, in ``M``'s
truncated basis), these depend only on the two shapes and the map between
them, not on which shape of the collection is the base nor on the file order
(as long as the map between ``N_i`` and ``N_j`` does not go through the base:
see :func:`source_pair_map`).  :func:`shapediffs.analysis.alignment.align_pairwise`
and :func:`shapediffs.analysis.analogies.pairwise_analogy` use them.

The map ``T: N_j -> N_i`` of a pair (an int array of length ``n_j``,
``docs/conventions.md``) comes from a callable ``pair_map(i, j)``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from .bases import LBBasis, hat_basis, lb_basis
from .correspondence import template_to_base
from .differences import shape_differences
from .maps import FunctionalMap

__all__ = [
    "PairwiseDifferences",
    "pairwise_differences",
    "through_base_pair_map",
    "source_pair_map",
    "source_pairwise_differences",
]

OPTIONS = ("lb", "lb-hat")


@dataclass(frozen=True)
class PairwiseDifferences:
    """The differences of every ordered pair of ``n`` shapes, each in its first shape's own basis.

    Attributes
    ----------
    names : tuple of str
        The ``n`` shapes, in collection order.
    area, conformal : (n, n, k, k) arrays
        ``[i, j]``: ``V_{N_i,N_j}`` / ``R_{N_i,N_j}`` in the first ``k`` LB
        functions of ``N_i``; the diagonal holds the differences of the
        identity (``I`` and the projector off the constants), never used.
    n_zero : int
        Constant modes of the conformal differences (zero eigenvalues of the bases).
    params : dict
        How they were computed (``option``, ``k``, ``k_target``).
    """

    names: tuple
    area: np.ndarray
    conformal: np.ndarray
    n_zero: int = 1
    params: dict = field(default_factory=dict)

    def __post_init__(self):
        n = len(self.names)
        for what in ("area", "conformal"):
            a = getattr(self, what)
            if a.ndim != 4 or a.shape[:2] != (n, n) or a.shape[2] != a.shape[3]:
                raise ValueError(f"{what} must be ({n}, {n}, k, k) for {n} names, got {a.shape}")

    def __len__(self):
        return len(self.names)

    def index(self, name) -> int:
        """Position of a shape given by name (or an int, returned as is)."""
        if not isinstance(name, str):
            return int(name)
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"no shape named {name!r} (shapes: {', '.join(self.names[:8])})") from None


def pairwise_differences(
    bases: Sequence[LBBasis],
    pair_map: Callable[[int, int], np.ndarray],
    names=None,
    *,
    k: int,
    option: str = "lb",
    pairs=None,
) -> PairwiseDifferences:
    """Differences of every ordered pair ``(i, j)``, ``N_i`` the base in its own basis.

    Parameters
    ----------
    bases : sequence of n LBBasis
        Each shape's LB basis, at least ``k`` functions (option ``lb``: the
        member side uses all of them, ``k_target``).
    pair_map : callable
        ``pair_map(i, j)`` -> ``T: N_j -> N_i``, an int array of length ``n_j``.
    names : sequence of str, optional
        Default: the meshes' names.
    k : int
        Functions of the base side (the first ``k`` of ``bases[i]``).
    option : {"lb", "lb-hat"}
        The member's basis: its LB basis (``lb``) or its hat basis (``lb-hat``).
    pairs : iterable of (i, j), optional
        Compute only these ordered pairs (e.g. those one analogy compares);
        the other off-diagonal entries are NaN.  Default: every pair.

    Returns
    -------
    PairwiseDifferences
    """
    if option not in OPTIONS:
        raise ValueError(f"unknown option {option!r}: use 'lb' or 'lb-hat'")
    n = len(bases)
    if n < 2:
        raise ValueError("pairwise differences need at least two shapes")
    k = int(k)
    if any(b.size < k for b in bases):
        raise ValueError(f"every basis needs at least k={k} functions, sizes are {[b.size for b in bases]}")
    names = tuple(b.mesh.name for b in bases) if names is None else tuple(str(x) for x in names)
    heads = [b.truncate(k) if b.size > k else b for b in bases]
    members = [hat_basis(b.mesh, operators=b.operators) for b in bases] if option == "lb-hat" else list(bases)
    todo = {(i, j) for i in range(n) for j in range(n)} if pairs is None else {(int(i), int(j)) for i, j in pairs}
    area = np.full((n, n, k, k), np.nan)
    conformal = np.full((n, n, k, k), np.nan)
    for i in range(n):
        area[i, i] = np.eye(k)
        conformal[i, i] = np.diag((heads[i].eigenvalues > 0).astype(float))
        for j in range(n):
            if i == j or (i, j) not in todo:
                continue
            V, R = shape_differences(FunctionalMap.from_p2p(pair_map(i, j), heads[i], members[j]))
            area[i, j] = V.dense
            conformal[i, j] = R.dense
    n_zero = max(int(np.count_nonzero(h.eigenvalues == 0)) for h in heads)
    k_target = min(b.size for b in bases)
    params = dict(option=option, k=k, k_target=k_target if option == "lb" else None)
    return PairwiseDifferences(names, area, conformal, max(n_zero, 1), params)


def through_base_pair_map(
    base_vertices, correspondence: Callable[[int], np.ndarray]
) -> Callable[[int, int], np.ndarray]:
    """``pair_map(i, j)`` (``T: N_j -> N_i``) from each shape's point map to the base ``M``.

    ``correspondence(i)`` is ``T_i: N_i -> M`` (an int array of length ``n_i``, or an
    ``(n_i, n_M)`` row-stochastic sparse map such as an estimated vertex-to-point map, whose
    images are the weighted means of its rows' vertices).
    Vertex ``v`` of ``N_j`` goes to the vertex of ``N_i`` whose image in ``M``
    is nearest (Euclidean, in ``M``'s coordinates, ``base_vertices``
    ``(n_M, 3)``) to the image of ``v``: the composition ``T_i^-1 o T_j``
    with ``T_i^-1`` made a point map by nearest neighbours.  Each
    ``correspondence(i)`` is called once (the images are kept: ``n`` arrays
    of ``(n_i, 3)`` floats).
    """
    from scipy.spatial import cKDTree

    base_v = np.asarray(base_vertices, dtype=np.float64)
    images, trees = {}, {}  # each shape's map read once, its images' tree built once

    def image(i):
        if i not in images:
            c = correspondence(i)
            images[i] = np.asarray(c @ base_v) if hasattr(c, "nnz") else base_v[np.asarray(c)]
        return images[i]

    def through_base(i, j):
        if i not in trees:
            trees[i] = cKDTree(image(i))
        _, nn = trees[i].query(image(j), k=1)
        return np.asarray(nn, dtype=np.int64)

    return through_base


def source_pair_map(source) -> Callable[[int, int], np.ndarray]:
    """``pair_map(i, j)`` (``T: N_j -> N_i``) from a collection source's correspondence.

    * ``identical``: the identity (one tessellation);
    * ``template``: the two shapes' template files composed directly
      (:func:`~shapediffs.correspondence.template_to_base` with ``N_i`` as the base):
      independent of the collection's base;
    * ``p2p``: through the base ``M``: vertex ``v`` of ``N_j`` goes to the vertex
      of ``N_i`` whose image in ``M`` is nearest (Euclidean, in ``M``'s
      coordinates) to the image of ``v`` (:func:`through_base_pair_map`).  The
      maps given go through ``M``, so this one does too.

    Fuzzy sources are refused (their maps do not compose into point maps).
    """
    from .sources import read_index_file

    names = list(source.names)
    correspondence = source.correspondence_kind
    if correspondence == "identical":
        return lambda i, j: np.arange(source.mesh(names[j]).n_vertices, dtype=np.int64)
    if correspondence == "template":
        vts = {}

        def read(name):
            if name not in vts:
                mesh = source.mesh(name)
                vts[name] = read_index_file(
                    source.map_files[name],
                    n_lines=None,
                    n_range=mesh.n_vertices,
                    one_based=source.one_based,
                    what=f"template file of {name!r}",
                )
            return vts[name]

        def template_pair(i, j):
            a, b = read(names[i]), read(names[j])
            if a.size != b.size:
                raise ValueError(
                    f"template files of {names[i]!r} and {names[j]!r} differ in length ({a.size} vs {b.size})"
                )
            return template_to_base(source.mesh(names[j]).vertices, b, a)

        return template_pair
    if correspondence == "p2p":
        return through_base_pair_map(source.mesh(source.base).vertices, lambda i: source.correspondence(names[i]))
    raise ValueError(
        f"{source.path}: pairwise maps need an identical, template or p2p correspondence, not {correspondence!r}"
    )


def source_pairwise_differences(
    source,
    *,
    k: int,
    k_target: int | None = None,
    option: str = "lb",
    laplacian: str = "auto",
    mass: str = "voronoi",
    solver: str = "auto",
    cache_dir=None,
    pairs=None,
) -> PairwiseDifferences:
    """:func:`pairwise_differences` of every shape of a source (folder or manifest).

    Each shape gets one LB basis with ``k_target`` functions (default ``k``;
    option ``lb``) or ``k`` (option ``lb-hat``), computed with
    :func:`~shapediffs.bases.lb_basis` (``laplacian``, ``mass``, ``solver``,
    ``cache_dir`` as there); the maps come from :func:`source_pair_map`;
    ``pairs`` as in :func:`pairwise_differences`.
    """
    k_target = int(k if k_target is None or option == "lb-hat" else k_target)
    if k_target < k:
        raise ValueError(f"k_target={k_target} is smaller than k={k}")
    bases = [
        lb_basis(source.mesh(name), k_target, laplacian=laplacian, mass=mass, solver=solver, cache_dir=cache_dir)
        for name in source.names
    ]
    return pairwise_differences(bases, source_pair_map(source), source.names, k=k, option=option, pairs=pairs)
