"""Farthest-point samples and functional maps fitted on them (the sampled refinements).

The refinements (:func:`~shapediffs.matching.refine.zoomout`,
:func:`~shapediffs.matching.discrete.discrete_zoomout`) can run their
iterations on a few hundred to a few thousand samples of each mesh instead of
every vertex: each iteration matches samples of one mesh to samples of the
other and fits the functional map of that sampled pointwise map by
mass-weighted least squares (:func:`fit_on_samples`). With every vertex as a
sample this is the usual projection ``Phi^T A Phi[T]``.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

__all__ = ["farthest_point_samples", "fit_on_samples", "sample_pair"]


def farthest_point_samples(vertices: np.ndarray, n: int) -> np.ndarray:
    """``n`` vertex indices by Euclidean farthest-point sampling.

    Starts from the vertex farthest from the centroid (so the result does not
    depend on the vertex order up to ties).

    Parameters
    ----------
    vertices : (n_vertices, 3) array
    n : int

    Returns
    -------
    (min(n, n_vertices),) int64 array of distinct vertex indices.
    """
    V = np.asarray(vertices, dtype=np.float64)
    n = min(int(n), V.shape[0])
    out = np.empty(n, dtype=np.int64)
    X = np.ascontiguousarray(V.T)  # one contiguous row per coordinate: in-place passes, no (n, 3) temporaries
    d = np.full(V.shape[0], np.inf)
    dist, tmp = np.empty(V.shape[0]), np.empty(V.shape[0])
    cur = int(np.argmax(((V - V.mean(0)) ** 2).sum(1)))
    for s in range(n):
        out[s] = cur
        np.subtract(X[0], X[0, cur], out=dist)
        np.multiply(dist, dist, out=dist)
        for c in (1, 2):
            np.subtract(X[c], X[c, cur], out=tmp)
            np.multiply(tmp, tmp, out=tmp)
            dist += tmp
        np.minimum(d, dist, out=d)
        cur = int(d.argmax())
    return out


def sample_pair(source_basis, target_basis, samples, what: str) -> tuple[np.ndarray, np.ndarray] | None:
    """The sampled vertices ``(of M, of N)`` a refinement iterates on, or ``None`` for every vertex of both.

    Parameters
    ----------
    source_basis, target_basis : LBBasis
        Bases of ``M`` and ``N``.
    samples : int, pair of int arrays, or None
        A count of farthest-point samples per mesh (a count of at least either
        mesh's number of vertices means every vertex); or explicit 0-based
        vertex indices ``(source_samples, target_samples)``, e.g. drawn once and
        shared by two refinements; or None (every vertex).
    what : str
        The calling function, named in the error for a bad ``samples``.
    """
    if samples is None:
        return None
    bases = (source_basis, target_basis)
    if isinstance(samples, tuple):
        if len(samples) != 2:
            raise ValueError(f"{what}: sample vertices must be a pair (source samples, target samples)")
        out = []
        for basis, given in zip(bases, samples, strict=True):
            idx = np.asarray(given)
            n = basis.n_vertices
            if idx.ndim != 1 or idx.dtype.kind not in "iu" or idx.size == 0 or idx.min() < 0 or idx.max() >= n:
                raise ValueError(f"{what}: sample vertices must be a non-empty array of 0-based indices below {n}")
            if np.unique(idx).size != idx.size:
                raise ValueError(f"{what}: sample vertices must be distinct")
            out.append(idx.astype(np.int64))
        return out[0], out[1]
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 1:
        raise ValueError(f"{what}: samples must be a positive integer, a pair of index arrays or None, got {samples!r}")
    if samples >= min(b.n_vertices for b in bases):
        return None
    return farthest_point_samples(source_basis.mesh.vertices, samples), farthest_point_samples(
        target_basis.mesh.vertices, samples
    )


def fit_on_samples(basis_to, k_to: int, rows, pulled: np.ndarray) -> np.ndarray:
    """Mass-weighted least-squares map ``X`` ``(k_to, k_from)`` with ``Phi_to[rows, :k_to] X ~ pulled``.

    Parameters
    ----------
    basis_to : LBBasis
        Basis whose first ``k_to`` functions are fitted.
    k_to : int
    rows : (s,) int array or None
        Sampled vertices of ``basis_to.mesh`` (``None``: every vertex, where the
        result is the projection ``Phi_to^T A pulled`` since ``Phi^T A Phi = I``).
    pulled : (s, k_from) array
        The other basis' functions pulled back to the samples (``Phi_from[T[rows]]``).

    Returns
    -------
    (k_to, k_from) array.
    """
    if rows is None:
        weighted = basis_to.eigenvectors[:, :k_to] * basis_to.operators.mass_diagonal[:, None]
        return weighted.T @ pulled
    A = basis_to.eigenvectors[rows, :k_to]
    Aw = A * basis_to.operators.mass_diagonal[rows, None]
    return scipy.linalg.solve(Aw.T @ A, Aw.T @ pulled, assume_a="pos")
