"""Fuzzy (probabilistic) correspondences: the experiment of Figure 5.

A fuzzy map from ``N`` to ``M`` gives every vertex of ``N`` a probability
distribution over the vertices of ``M`` (a row-stochastic ``(n_N, n_M)``
sparse matrix, ``docs/conventions.md``).  :func:`gaussian_fuzzy_map` builds
the ones of the paper's Figure 5: a Gaussian of the distance on ``M`` around
the true image of each vertex, plus random noise, rows normalised.
:func:`write_fuzzy_collection` writes a generated collection with such maps
as a ``fuzzy`` manifest that ``shapediffs compute`` reads.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import scipy.sparse as sp

from . import _checks as ck

__all__ = ["gaussian_fuzzy_map", "within_radius", "write_fuzzy_collection"]


def _vertices_of(T, n: int, name: str) -> np.ndarray:
    """``T`` as an int64 array of vertices ``0 .. n - 1``; TypeError / ValueError naming ``name`` otherwise."""
    a = ck.index_array(T, name)
    if a.dtype.kind == "f":
        if not np.all(a == np.round(a)):
            raise ValueError(f"{name}: vertex indices must be integers, got non-integral values")
    if a.size and (a.min() < 0 or a.max() >= n):
        bad = int(np.flatnonzero((a < 0) | (a >= n))[0])
        raise ValueError(f"{name}: entry {bad} is {a[bad]}, outside 0..{n - 1} (vertices of the mesh); 0-based")
    return a.astype(np.int64)


def within_radius(mesh, centers, radius: float, metric: str = "euclidean", *, block: int = 512) -> sp.csr_matrix:
    """Distances from vertices ``centers`` of ``mesh`` to every vertex closer than ``radius``.

    Parameters
    ----------
    mesh : Mesh
    centers : (c,) int array of vertices of ``mesh``
    radius : float
    metric : {"euclidean", "geodesic"}
        ``"euclidean"``: straight-line distance (:class:`scipy.spatial.cKDTree`);
        ``"geodesic"``: shortest paths along mesh edges (Dijkstra, an upper
        bound of the geodesic distance that converges under refinement).

    Returns
    -------
    (c, n) csr_matrix of distances; the zero distance of a centre to itself is
    stored explicitly (``D.data`` may hold zeros), so the sparsity pattern is
    exactly the set of vertices within ``radius``.
    """
    V = np.asarray(mesh.vertices)
    n = V.shape[0]
    centers = _vertices_of(centers, n, "centers")
    radius = ck.real_number(radius, "radius")
    if radius < 0:
        raise ValueError(f"radius must be non-negative, got {radius}")
    rows, cols, vals = [], [], []
    if metric == "euclidean":
        from scipy.spatial import cKDTree

        tree = cKDTree(V)
        nbrs = tree.query_ball_point(V[centers], r=radius)
        for i, js in enumerate(nbrs):
            js = np.asarray(js, dtype=np.int64)
            rows.append(np.full(js.size, i))
            cols.append(js)
            vals.append(np.linalg.norm(V[js] - V[centers[i]], axis=1))
    elif metric == "geodesic":
        from scipy.sparse.csgraph import dijkstra

        e = np.asarray(mesh.edges)
        w = np.linalg.norm(V[e[:, 0]] - V[e[:, 1]], axis=1)
        G = sp.csr_matrix(
            (np.concatenate([w, w]), (np.concatenate([e[:, 0], e[:, 1]]), np.concatenate([e[:, 1], e[:, 0]]))),
            shape=(n, n),
        )
        uniq, inv = np.unique(centers, return_inverse=True)
        for s in range(0, uniq.size, block):
            D = dijkstra(G, directed=False, indices=uniq[s : s + block], limit=radius)
            for r in range(D.shape[0]):
                js = np.flatnonzero(np.isfinite(D[r]))
                for i in np.flatnonzero(inv == s + r):
                    rows.append(np.full(js.size, i))
                    cols.append(js)
                    vals.append(D[r, js])
    else:
        raise ValueError(f"unknown metric {metric!r}: use 'euclidean' or 'geodesic'")
    rows, cols, vals = (np.concatenate(x) if x else np.empty(0) for x in (rows, cols, vals))
    D = sp.csr_matrix((vals, (rows.astype(np.int64), cols.astype(np.int64))), shape=(centers.size, n))
    D.sort_indices()
    return D


def gaussian_fuzzy_map(
    mesh_M, T, sigma: float, *, noise: float = 0.0, cutoff: float = 3.0, metric: str = "euclidean", seed=None
) -> sp.csr_matrix:
    """A noisy Gaussian fuzzy map ``N -> M`` around a point-to-point map ``T: N -> M``.

    Row ``i`` is the distribution over vertices ``j`` of ``M``

        w_ij = exp(-d(j, T[i])^2 / (2 sigma^2)) + noise * u_ij,   u_ij ~ U[0, 1),

    on the vertices with ``d(j, T[i]) <= cutoff * sigma``, normalised to sum 1
    (Figure 5 of the paper: "centering a Gaussian distribution at the
    corresponding point and adding noise").

    Parameters
    ----------
    mesh_M : Mesh
        The shape the distributions live on.
    T : (n_N,) int array
        The true images (``T[i]``: vertex of ``M`` of vertex ``i`` of ``N``).
    sigma : float
        Width of the Gaussian, in the units of ``mesh_M``.
    noise : float
        Amplitude of the uniform noise added to every weight of the support
        (relative to the Gaussian's peak of 1).
    cutoff : float
        Support radius in units of ``sigma``.
    metric : {"euclidean", "geodesic"}
        Distance on ``M``, see :func:`within_radius`.
    seed : int or numpy Generator, optional

    Returns
    -------
    (n_N, n_M) csr_matrix, row-stochastic, non-negative.
    """
    sigma = ck.real_number(sigma, "sigma", positive=True)
    noise = ck.real_number(noise, "noise")
    cutoff = ck.real_number(cutoff, "cutoff", positive=True)
    T = _vertices_of(T, mesh_M.n_vertices, "T")
    rng = np.random.default_rng(seed)
    D = within_radius(mesh_M, T, cutoff * sigma, metric)
    P = D.copy()
    P.data = np.exp(-0.5 * (D.data / sigma) ** 2)
    if noise:
        P.data = P.data + noise * rng.random(P.data.size)
    sums = np.asarray(P.sum(axis=1)).ravel()
    P = sp.diags(1.0 / sums) @ P
    return sp.csr_matrix(P)


def write_fuzzy_collection(
    folder,
    meshes,
    *,
    sigma: float,
    noise: float = 0.5,
    cutoff: float = 3.0,
    metric: str = "euclidean",
    seed: int = 0,
    base: int = 0,
    base_map: bool = True,
) -> Path:
    """Write an identically tessellated collection as a ``fuzzy`` manifest.

    Each mesh goes to ``folder/<name>.off``, its noisy Gaussian fuzzy map to
    the base (:func:`gaussian_fuzzy_map` around the identity, on the base
    mesh) to ``folder/maps/<name>.npz``, and ``folder/collection.yaml`` lists
    them.  The base gets a noisy fuzzy map to itself too (``base_map=True``),
    so that every member's map blurs alike; with ``base_map=False`` its
    correspondence is the exact identity.

    Returns
    -------
    Path of the manifest.
    """
    import yaml

    from .mesh import save_mesh

    folder = Path(folder)
    (folder / "maps").mkdir(parents=True, exist_ok=True)
    meshes = list(meshes)
    M = meshes[base]
    rng = np.random.default_rng(seed)
    shapes = []
    for i, m in enumerate(meshes):
        save_mesh(m, folder / f"{m.name}.off")
        entry = {"name": m.name, "file": f"{m.name}.off"}
        if i != base or base_map:
            if m.n_vertices != M.n_vertices:
                raise ValueError(f"{m.name}: write_fuzzy_collection needs one tessellation (true map = identity)")
            P = gaussian_fuzzy_map(
                M, np.arange(m.n_vertices), sigma, noise=noise, cutoff=cutoff, metric=metric, seed=rng
            )
            sp.save_npz(folder / "maps" / f"{m.name}.npz", P)
            entry["map"] = f"maps/{m.name}.npz"
        shapes.append(entry)
    manifest = {
        "correspondence": "fuzzy",
        "base": M.name,
        "shapes": shapes,
        "description": f"noisy Gaussian fuzzy maps (sigma={sigma}, noise={noise}, cutoff={cutoff}, "
        f"metric={metric}, seed={seed})",
    }
    path = folder / "collection.yaml"
    path.write_text(yaml.safe_dump(manifest, sort_keys=False))
    return path
