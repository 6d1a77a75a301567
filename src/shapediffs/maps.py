"""Functional maps between two bases.

Direction convention (as in the paper, Section 3.1, and pyFM): a
point-to-point map ``T: N -> M`` is an integer array ``T`` of length ``n_N``
whose entry ``T[i]`` is the (0-based) vertex of ``M`` matched to vertex ``i``
of ``N``.  It induces the functional map ``F: L^2(M) -> L^2(N)``,
``F(f) = f o T``, whose matrix in the bases of ``M`` (source, ``k_M``
functions) and ``N`` (target, ``k_N`` functions) has shape ``(k_N, k_M)``.

A fuzzy map is a row-stochastic matrix ``P`` of shape ``(n_N, n_M)``: row ``i``
is a probability distribution over the vertices of ``M`` for vertex ``i`` of
``N``; ``(F f)(i) = sum_j P[i, j] f(j)``.  A point-to-point map is the special
case of one-hot rows, so both go through one formula,

    F = target.project(P @ source.values())
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .bases import Basis, HatBasis, LBBasis

__all__ = ["FunctionalMap", "p2p_matrix", "nearest_neighbors", "check_p2p"]


def check_p2p(T, n_target: int, n_source: int, what: str = "point-to-point map") -> np.ndarray:
    """Validate a point-to-point map ``T: N -> M`` given as an index array.

    Parameters
    ----------
    T : (n_N,) array_like of int, 0-based vertices of ``M``
    n_target : int
        ``n_N``, the number of vertices of ``N`` (length of ``T``).
    n_source : int
        ``n_M``, the number of vertices of ``M`` (range of ``T``).

    Returns
    -------
    (n_N,) int64 array
    """
    T = np.asarray(T)
    if T.ndim != 1:
        raise ValueError(f"{what}: expected a 1-D index array, got shape {T.shape}")
    if T.size and not np.issubdtype(T.dtype, np.integer):
        if np.all(np.mod(T, 1) == 0):
            T = T.astype(np.int64)
        else:
            raise ValueError(f"{what}: indices must be integers, got dtype {T.dtype}")
    if T.size != n_target:
        raise ValueError(
            f"{what}: has {T.size} entries but the target shape N has {n_target} vertices "
            "(one entry per vertex of N, giving its image on M: T points N -> M)"
        )
    if T.size and (T.min() < 0 or T.max() >= n_source):
        bad = int(np.flatnonzero((T < 0) | (T >= n_source))[0])
        raise ValueError(
            f"{what}: entry {bad} is {T[bad]}, outside 0..{n_source - 1} (vertices of M); "
            "indices are 0-based (subtract 1 from 1-based files)"
        )
    return T.astype(np.int64, copy=False)


def p2p_matrix(T, n_source: int) -> sp.csr_matrix:
    """One-hot ``(n_N, n_M)`` matrix ``P`` of a point-to-point map ``T: N -> M``."""
    T = np.asarray(T, dtype=np.int64)
    return sp.csr_matrix((np.ones(T.size), (np.arange(T.size), T)), shape=(T.size, n_source))


def nearest_neighbors(queries: np.ndarray, points: np.ndarray, *, block: int = 4096) -> np.ndarray:
    """Index of the nearest row of ``points`` for each row of ``queries``.

    Brute force on float32 blocks (``|q|^2 - 2 q.p + |p|^2``) with a float64
    re-check of the winner is exact up to ties and, at 30-200 dimensions,
    faster than KD-trees.

    Parameters
    ----------
    queries : (q, d) array
    points : (p, d) array

    Returns
    -------
    (q,) int64 array of row indices into ``points``.
    """
    Q64 = np.asarray(queries, dtype=np.float64)
    P64 = np.asarray(points, dtype=np.float64)
    Q = np.ascontiguousarray(Q64, dtype=np.float32)
    P = np.ascontiguousarray(P64, dtype=np.float32)
    pn = (P * P).sum(1)
    # float32 rounding bound of the scores (with margin): candidates within it of the float32 minimum
    # are re-checked in float64 (near-identical embeddings, e.g. a shape against a copy of itself)
    tol = 4.0 * np.finfo(np.float32).eps * np.sqrt(Q.shape[1]) * ((Q64 * Q64).sum(1) + (P64 * P64).sum(1).max())
    out = np.empty(Q.shape[0], dtype=np.int64)
    for s in range(0, Q.shape[0], block):
        q = Q[s : s + block]
        d = pn[None, :] - 2.0 * (q @ P.T)
        best = np.argmin(d, axis=1)
        near = d <= (d[np.arange(best.size), best] + tol[s : s + block])[:, None]
        ambiguous = np.flatnonzero(np.count_nonzero(near, axis=1) > 1)
        for c in range(0, ambiguous.size, 256):  # chunks bound the memory of the float64 re-check
            rows_c = ambiguous[c : c + 256]
            rows, cols = np.nonzero(near[rows_c])
            exact = ((Q64[s + rows_c[rows]] - P64[cols]) ** 2).sum(1)
            order = np.lexsort((exact, rows))  # by row, then distance (stable: lowest index on ties)
            first = order[np.r_[0, np.flatnonzero(np.diff(rows[order])) + 1]]
            best[rows_c[rows[first]]] = cols[first]
        out[s : s + block] = best
    return out


class FunctionalMap:
    """A functional map ``F: L^2(M) -> L^2(N)`` between two bases.

    Parameters
    ----------
    matrix : (k_N, k_M) array or sparse matrix
        Coefficients: ``c_N = matrix @ c_M``.
    source : Basis
        Basis of ``M`` (``k_M`` functions).
    target : Basis
        Basis of ``N`` (``k_N`` functions).

    Notes
    -----
    Build it with :meth:`from_p2p`, :meth:`from_fuzzy` or :meth:`identity`;
    go back to a point-to-point map with :meth:`to_p2p`.
    """

    def __init__(self, matrix, source: Basis, target: Basis):
        shape = (target.size, source.size)
        if matrix.shape != shape:
            raise ValueError(
                f"functional map matrix has shape {matrix.shape}, expected (k_N, k_M) = {shape}"
            )
        self.matrix = matrix if sp.issparse(matrix) else np.asarray(matrix, dtype=np.float64)
        self.source = source
        self.target = target

    @property
    def shape(self):
        return self.matrix.shape

    def __repr__(self):
        return (
            f"FunctionalMap({self.source.mesh.name!r} [{self.source.kind}, {self.source.size}] -> "
            f"{self.target.mesh.name!r} [{self.target.kind}, {self.target.size}])"
        )

    # -- constructors ----------------------------------------------------
    @classmethod
    def from_fuzzy(cls, P, source: Basis, target: Basis) -> "FunctionalMap":
        """Functional map of a fuzzy map.

        Parameters
        ----------
        P : (n_N, n_M) sparse or dense matrix, rows summing to one
            Row ``i``: distribution over vertices of ``M`` for vertex ``i`` of ``N``.
        """
        shape = (target.n_vertices, source.n_vertices)
        if P.shape != shape:
            raise ValueError(f"fuzzy map has shape {P.shape}, expected (n_N, n_M) = {shape}")
        P = sp.csr_matrix(P)
        if P.nnz and (P.data.min() < 0 or not np.isfinite(P.data).all()):
            raise ValueError("fuzzy map has negative or non-finite probabilities")
        rows = np.asarray(P.sum(axis=1)).ravel()
        if not np.allclose(rows, 1.0, atol=1e-6):
            bad = int(np.flatnonzero(~np.isclose(rows, 1.0, atol=1e-6))[0])
            raise ValueError(
                f"fuzzy map is not row-stochastic: row {bad} (vertex of N) sums to {rows[bad]:.6g}; "
                "normalise each row to 1"
            )
        pulled = P @ source.values()  # (n_N, k_M): source basis functions pulled back to N
        matrix = target.project(pulled)
        if sp.issparse(matrix):
            matrix = sp.csr_matrix(matrix)
        return cls(matrix, source, target)

    @classmethod
    def from_p2p(cls, T, source: Basis, target: Basis) -> "FunctionalMap":
        """Functional map of a point-to-point map ``T: N -> M``.

        Parameters
        ----------
        T : (n_N,) int array
            ``T[i]``: vertex of ``M`` (source) matched to vertex ``i`` of ``N`` (target), 0-based.
        """
        T = check_p2p(T, target.n_vertices, source.n_vertices)
        if isinstance(source, LBBasis):  # fast path: row gather, no sparse product
            pulled = source.eigenvectors[T]
            return cls(np.asarray(target.project(pulled)), source, target)
        return cls.from_fuzzy(p2p_matrix(T, source.n_vertices), source, target)

    @classmethod
    def identity(cls, source: Basis, target: Basis) -> "FunctionalMap":
        """Map of the vertex identity between identically tessellated meshes."""
        if source.n_vertices != target.n_vertices:
            raise ValueError(
                f"identity map needs identical tessellations: {source.mesh.name!r} has "
                f"{source.n_vertices} vertices, {target.mesh.name!r} {target.n_vertices}"
            )
        if isinstance(source, LBBasis):  # T = id: the eigenvectors themselves, not a gathered copy
            pulled = source.eigenvectors.view()
            pulled.flags.writeable = False  # (for a hat target F is this view: read-only)
            return cls(np.asarray(target.project(pulled)), source, target)
        return cls.from_p2p(np.arange(target.n_vertices), source, target)

    @classmethod
    def from_correspondence(cls, correspondence, source: Basis, target: Basis) -> "FunctionalMap":
        """The map of a correspondence ``N -> M`` in any of its forms.

        Parameters
        ----------
        correspondence : None, (n_N,) int array, or (n_N, n_M) matrix
            ``None``: identical tessellations (:meth:`identity`); an index
            array: point-to-point ``T: N -> M`` (:meth:`from_p2p`); a sparse or
            2-D matrix: a fuzzy map (:meth:`from_fuzzy`).
        """
        if correspondence is None:
            return cls.identity(source, target)
        if sp.issparse(correspondence) or np.ndim(correspondence) == 2:
            return cls.from_fuzzy(correspondence, source, target)
        return cls.from_p2p(correspondence, source, target)

    # -- algebra ---------------------------------------------------------
    def compose(self, other: "FunctionalMap") -> "FunctionalMap":
        """``other o self``: ``L^2(M) -> L^2(N) -> L^2(K)`` for ``other: L^2(N) -> L^2(K)``."""
        if other.source.size != self.target.size:
            raise ValueError("cannot compose: the second map's source is not this map's target basis")
        return FunctionalMap(other.matrix @ self.matrix, self.source, other.target)

    def transfer(self, f):
        """Transport vertex functions ``f`` on ``M`` (``n_M,`` or ``n_M, p``) to ``N``."""
        return self.target.reconstruct(self.matrix @ self.source.project(f))

    def to_p2p(self) -> np.ndarray:
        """Recover a point-to-point map ``T: N -> M`` (``n_N,`` indices into ``M``).

        Nearest neighbours in the spectral embedding: each vertex of ``N`` is
        matched to the vertex of ``M`` whose transported basis functions agree
        best with its own.
        """
        src, tgt = self.source, self.target
        if isinstance(src, HatBasis):  # F is (a blur of) the selection matrix itself
            return np.asarray(abs(self.matrix).argmax(axis=1)).ravel()
        C = self.matrix.toarray() if sp.issparse(self.matrix) else self.matrix
        if isinstance(tgt, LBBasis):
            # embed vertices of M by their images' coefficients in N's basis
            return nearest_neighbors(tgt.eigenvectors, src.eigenvectors @ C.T)
        # hat target: row i of F is the pulled-back embedding of vertex i of N
        return nearest_neighbors(C, src.eigenvectors)
