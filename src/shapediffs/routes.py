"""Estimated maps to the base through a shape's neighbours in the collection.

Pairwise estimation matches every member ``N_i`` to the base ``M`` directly,
however far its shape is from the base's. In a collection, a shape far from
the base is usually close to another member, and matching close shapes is
easier. :func:`route_maps` uses the collection's own shape space to route
each map:

1. the pairwise maps give the differences ``V_i``, ``R_i``; their distances
   ``|V_i - V_j|_F + |R_i - R_j|_F`` (the base having ``V = R = I``) span a
   minimum spanning tree rooted at the base;
2. a member whose tree parent is the base keeps its pairwise map; for the
   others, in tree order, the member is matched to its parent ``P``
   (``S: N_i -> P``) and the parent's routed map composed with it,
   ``T_i = T_P[S]``;
3. that composed map initialises the refinement of the base-to-member map
   (``p2p -> fmap`` at the fit's size, then the refinement of the matching
   options up to ``k_final``): errors of the composition do not accumulate
   along the route.

Each routed member costs one more match (to its parent) and one refinement.
"""

from __future__ import annotations

import numpy as np

__all__ = ["route_tree", "route_maps"]


def route_tree(area, conformal) -> np.ndarray:
    """Parent of each shape in the minimum spanning tree of the shape space, rooted at the base.

    Parameters
    ----------
    area, conformal : (n, k, k) arrays
        Differences of the ``n`` shapes; shape 0 is the base (its differences the identity).

    Returns
    -------
    (n,) int array: ``parent[i]`` (``-1`` for the base, index 0).
    """
    from scipy.sparse.csgraph import breadth_first_order, minimum_spanning_tree

    A = np.asarray(area, dtype=np.float64)
    R = np.asarray(conformal, dtype=np.float64)
    n = A.shape[0]
    XA, XR = A.reshape(n, -1), R.reshape(n, -1)

    def dist(X):
        sq = (X * X).sum(1)
        return np.sqrt(np.maximum(sq[:, None] + sq[None, :] - 2 * X @ X.T, 0.0))

    D = dist(XA) + dist(XR)
    D = np.maximum(D, 1e-300) * (1 - np.eye(n))  # zero distances would read as missing edges
    tree = minimum_spanning_tree(D)
    _, pred = breadth_first_order(tree + tree.T, 0, directed=False)
    parent = np.asarray(pred, dtype=np.int64)
    parent[0] = -1
    return parent


def route_maps(meshes, pairwise: dict, area, conformal, *, options=None, bases=None, log=None):
    """Maps to the base (``meshes[0]``) through each shape's parent in the shape-space tree.

    Parameters
    ----------
    meshes : list of Mesh
        The base first, then the members.
    pairwise : dict
        Name -> pairwise estimated map ``T: name -> base`` (``DifferenceSet.maps``).
    area, conformal : (n, k, k) arrays
        The pairwise differences, in the order of ``meshes``.
    options : MatchOptions, optional
    bases : list of LBBasis, optional
        Each mesh's LB basis with at least ``options.basis_sizes()`` functions
        (default: solved here).
    log : callable, optional
        Called with a one-line message for each member routed through a neighbour (as
        :func:`~shapediffs.parallel.compute_store`'s ``log``).

    Returns
    -------
    (maps, parent) : dict name -> ``T: name -> base``, and the tree's parent indices.
    """
    from .bases import lb_basis
    from .matching.convert import p2p_to_fmap
    from .matching.pipeline import MatchOptions, match, refine_fmap

    o = MatchOptions() if options is None else options
    ks = o.basis_sizes()[0]
    if bases is None:
        bases = [lb_basis(m, ks) for m in meshes]
    parent = route_tree(area, conformal)
    names = [m.name for m in meshes]
    maps = {names[0]: np.arange(meshes[0].n_vertices, dtype=np.int64)}
    order = _tree_order(parent)
    k0 = o.fit.k_source
    for i in order[1:]:
        p = int(parent[i])
        if p == 0:
            maps[names[i]] = np.asarray(pairwise[names[i]], dtype=np.int64)
            continue
        if log is not None:
            log(f"routing {names[i]}: matching it to its neighbour {names[p]}")
        S = match(meshes[p], meshes[i], options=o, source_basis=bases[p], target_basis=bases[i]).p2p
        T = maps[names[p]][S]
        C0 = p2p_to_fmap(T, bases[0], bases[i], k0, k0)
        if o.refine in ("discrete", "zoomout"):  # the refinement of match() (its "refine" stage), from the composed map
            _, T = refine_fmap(C0, bases[0], bases[i], o)
        maps[names[i]] = np.asarray(T, dtype=np.int64)
    return maps, parent


def _tree_order(parent) -> list:
    """Indices with every parent before its children (the base first)."""
    children: dict = {}
    for i, p in enumerate(parent):
        children.setdefault(int(p), []).append(i)
    order, stack = [], [0]
    while stack:
        i = stack.pop()
        order.append(i)
        stack.extend(sorted(children.get(i, []), reverse=True))
    return order
