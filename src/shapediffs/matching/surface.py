"""Vertex-to-point maps: the closest point of a mesh's surface, in any embedding of its vertices.

A vertex-to-point map ``N -> M`` sends each vertex of ``N`` to a point of the
surface of ``M``, a triangle and its barycentric coordinates (Ezuz and
Ben-Chen 2017, "Deblurring and denoising of maps between shapes"). As an
``(n_N, n_M)`` row-stochastic sparse matrix ``P`` (three non-zeros per row, the
barycentric weights of the triangle's corners) it is a fuzzy map in the sense
of :mod:`shapediffs.maps`: ``(P f)[i]`` is ``f`` linearly interpolated at the
image of vertex ``i``, so ``FunctionalMap.from_fuzzy(P, ...)`` gives its
functional map.

The triangles of ``M`` can live in any embedding of its vertices: 3-D
positions (closest point in space) or rows of a spectral basis (``Phi_M``,
where the vertex-to-point conversion of a functional map searches).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from ..maps import nearest_neighbors

__all__ = ["closest_on_triangles", "project_onto_surface"]


def closest_on_triangles(p, a, b, c) -> tuple[np.ndarray, np.ndarray]:
    """Closest point of each triangle ``(a, b, c)`` to ``p``, in any dimension.

    The region tests of Ericson's "Real-Time Collision Detection" (5.1.5) use
    dot products only, so they hold in ``R^d`` for the triangle's plane.

    Parameters
    ----------
    p, a, b, c : (m, d) arrays
        Query points and the corners of one triangle per query.

    Returns
    -------
    bary : (m, 3) array
        Barycentric coordinates (non-negative, summing to 1) of the closest point.
    sqdist : (m,) array
        Squared distance from ``p`` to it.
    """
    ab, ac, ap = b - a, c - a, p - a
    bp, cp = p - b, p - c
    d1, d2 = (ab * ap).sum(1), (ac * ap).sum(1)
    d3, d4 = (ab * bp).sum(1), (ac * bp).sum(1)
    d5, d6 = (ab * cp).sum(1), (ac * cp).sum(1)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    tiny = np.finfo(np.float64).tiny
    with np.errstate(divide="ignore", invalid="ignore"):
        den = va + vb + vc
        v_in = np.where(np.abs(den) > tiny, vb / den, 0.0)
        w_in = np.where(np.abs(den) > tiny, vc / den, 0.0)
        bary = np.stack([1.0 - v_in - w_in, v_in, w_in], axis=1)
        # Ericson's regions in reverse order of his tests, so that the first test that holds wins:
        # inside < BC < AC < C < AB < B < A
        t_bc = np.clip((d4 - d3) / np.maximum((d4 - d3) + (d5 - d6), tiny), 0, 1)
        t_ac = np.clip(d2 / np.maximum(d2 - d6, tiny), 0, 1)
        t_ab = np.clip(d1 / np.maximum(d1 - d3, tiny), 0, 1)
    zero = np.zeros_like(d1)
    regions = (
        ((va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0), (zero, 1 - t_bc, t_bc)),
        ((vb <= 0) & (d2 >= 0) & (d6 <= 0), (1 - t_ac, zero, t_ac)),
        ((d6 >= 0) & (d5 <= d6), (zero, zero, zero + 1)),
        ((vc <= 0) & (d1 >= 0) & (d3 <= 0), (1 - t_ab, t_ab, zero)),
        ((d3 >= 0) & (d4 <= d3), (zero, zero + 1, zero)),
        ((d1 <= 0) & (d2 <= 0), (zero + 1, zero, zero)),
    )
    for mask, coords in regions:
        bary[mask] = np.stack(coords, axis=1)[mask]
    bary = np.clip(bary, 0.0, 1.0)
    bary /= bary.sum(1, keepdims=True)
    q = bary[:, :1] * a + bary[:, 1:2] * b + bary[:, 2:] * c
    return bary, ((p - q) ** 2).sum(1)


def _vertex_faces(faces: np.ndarray, n_vertices: int) -> sp.csr_matrix:
    """``(n_vertices, n_faces)`` incidence: row ``v`` lists the faces around vertex ``v``."""
    m = faces.shape[0]
    rows = faces.ravel()
    cols = np.repeat(np.arange(m), 3)
    return sp.csr_matrix((np.ones(rows.size, dtype=np.int8), (rows, cols)), shape=(n_vertices, m))


def project_onto_surface(queries, points, faces, *, neighbours: int = 1, block: int = 4096) -> sp.csr_matrix:
    """Vertex-to-point map: each query to the closest point of a triangulated surface.

    The surface is the mesh ``faces`` with its vertices at ``points``; the
    triangles searched for a query are those around its ``neighbours`` nearest
    vertices (the closest point lies on a triangle of the nearest vertex's
    1-ring unless the surface folds back on itself there).

    Parameters
    ----------
    queries : (q, d) array
    points : (n, d) array
        Embedding of the surface's vertices (3-D positions, spectral coordinates, ...).
    faces : (m, 3) int array
        Triangles, 0-based rows of ``points``.
    neighbours : int
        Nearest vertices whose triangles are searched per query (1: the nearest
        vertex's 1-ring; found by :func:`shapediffs.maps.nearest_neighbors` for 1,
        else by a k-d tree in up to 8 dimensions and a block search above).
    block : int
        Queries handled at a time (bounds the memory of the candidate pairs).

    Returns
    -------
    (q, n) CSR matrix, rows summing to 1: row ``i`` holds the barycentric
    weights of query ``i``'s closest point at the three corners of its triangle.
    """
    Q = np.asarray(queries, dtype=np.float64)
    X = np.asarray(points, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    n = X.shape[0]
    if Q.ndim != 2 or X.ndim != 2 or Q.shape[1] != X.shape[1]:
        raise ValueError(f"project_onto_surface: queries {Q.shape} and points {X.shape} must be (q, d) and (n, d)")
    if neighbours < 1:
        raise ValueError(f"project_onto_surface: neighbours must be >= 1, got {neighbours!r}")
    incidence = _vertex_faces(faces, n)
    rows, cols, vals = [], [], []
    for s in range(0, Q.shape[0], block):
        q = Q[s : s + block]
        near = _nearest(q, X, neighbours)  # (b, neighbours)
        sub = incidence[near.ravel()]  # one row of faces per (query, neighbour)
        owner = np.repeat(np.repeat(np.arange(q.shape[0]), near.shape[1]), np.diff(sub.indptr))
        cand = sub.indices
        tri = faces[cand]
        bary, d2 = closest_on_triangles(q[owner], X[tri[:, 0]], X[tri[:, 1]], X[tri[:, 2]])
        order = np.lexsort((d2, owner))
        first = order[np.r_[0, np.flatnonzero(np.diff(owner[order])) + 1]]
        rows.append(np.repeat(s + owner[first], 3))
        cols.append(tri[first].ravel())
        vals.append(bary[first].ravel())
    P = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(Q.shape[0], n))
    P.eliminate_zeros()
    return P


def _nearest(q: np.ndarray, X: np.ndarray, count: int) -> np.ndarray:
    """``(b, count)`` indices of the ``count`` nearest rows of ``X`` for each row of ``q``."""
    if count == 1:
        return nearest_neighbors(q, X)[:, None]
    count = min(count, X.shape[0])
    if X.shape[1] <= 8:  # low dimensions (3-D positions): a k-d tree
        return cKDTree(X).query(q, k=count)[1].reshape(q.shape[0], count)
    out = np.empty((q.shape[0], count), dtype=np.int64)
    sq = (X * X).sum(1)
    rows = max(1, 2**22 // X.shape[0])  # about 32 MB of scores at a time
    for s in range(0, q.shape[0], rows):
        scores = sq[None, :] - 2.0 * (q[s : s + rows] @ X.T)
        out[s : s + rows] = np.argpartition(scores, count - 1, axis=1)[:, :count]
    return out
