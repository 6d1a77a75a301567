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

from . import _checks as ck
from .bases import Basis, HatBasis, LBBasis

__all__ = ["FunctionalMap", "p2p_matrix", "nearest_neighbors", "least_scores", "check_p2p"]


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
    T = ck.index_array(T, what if what != "point-to-point map" else "point-to-point map T")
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
    n_source = ck.integer(n_source, "n_source", minimum=1)
    T = np.asarray(ck.index_array(T, "T"))
    T = check_p2p(T, T.size, n_source, "T")
    return sp.csr_matrix((np.ones(T.size), (np.arange(T.size), T)), shape=(T.size, n_source))


def nearest_neighbors(queries: np.ndarray, points: np.ndarray, *, block: int | None = None) -> np.ndarray:
    """Index of the nearest row of ``points`` for each row of ``queries``.

    Brute force on float32 blocks (``|q|^2 - 2 q.p + |p|^2``) with a float64
    re-check of the winner is exact up to ties and, at 30-200 dimensions,
    faster than KD-trees.

    Parameters
    ----------
    queries : (q, d) array
    points : (p, d) array
    block : int, optional
        Queries scored at a time; default: about 4 MB of float32 scores (``2**20 / p`` rows, 32 to 2048),
        which keeps each block's passes in cache.

    Returns
    -------
    (q,) int64 array of row indices into ``points``.
    """
    Q64 = ck.real_array(queries, "queries", ndim=2)
    P64 = ck.real_array(points, "points", ndim=2)
    if P64.shape[1] != Q64.shape[1] or P64.shape[0] == 0:
        raise ValueError(f"points must be a non-empty (p, {Q64.shape[1]}) array like queries, got shape {P64.shape}")
    norms_P = np.einsum("ij,ij->i", P64, P64)
    return _least_scores(Q64, P64, None, norms_P.max(), lambda r, c: ((Q64[r] - P64[c]) ** 2).sum(1), block)


def least_scores(queries: np.ndarray, points: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """For each row ``x`` of ``queries``, the index ``j`` minimising ``offsets[j] - 2 x . points[j]``.

    The nearest neighbour in an embedding known only through its inner products: when the squared distance
    of a query embedding ``X`` to a point embedding ``Y_j`` expands as ``|X|^2 + offsets[j] - 2 x . points[j]``
    (``offsets[j] = |Y_j|^2``, ``x . points[j] = X . Y_j``) with ``x`` shorter than ``X`` (stacked energies
    whose query blocks are all linear in one ``x``), this searches ``x``'s dimensions instead of ``X``'s.
    The same float32 blocks and float64 re-check as :func:`nearest_neighbors`, whose float64 score here is
    ``offsets[j] - 2 x . points[j]``; exact up to ties, which go to the lowest index.

    Parameters
    ----------
    queries : (q, d) array
    points : (p, d) array
    offsets : (p,) array

    Returns
    -------
    (q,) int64 array of row indices into ``points``.
    """
    X = ck.real_array(queries, "queries", ndim=2)
    W = ck.real_array(points, "points", ndim=2)
    c = ck.real_array(offsets, "offsets", ndim=1)
    if W.shape[1] != X.shape[1] or W.shape[0] == 0 or c.shape != (W.shape[0],):
        raise ValueError(
            f"points and offsets must be a non-empty (p, {X.shape[1]}) array like queries and a (p,) array, "
            f"got shapes {W.shape} and {c.shape}"
        )
    bound = float((np.einsum("ij,ij->i", W, W) + np.abs(c)).max())
    return _least_scores(X, W, c, bound, lambda r, j: c[j] - 2.0 * np.einsum("ij,ij->i", X[r], W[j]), None)


def _least_scores(Q64, P64, offsets, max_norm: float, exact, block: int | None) -> np.ndarray:
    """The blocked float32 search of :func:`nearest_neighbors` and :func:`least_scores`.

    Ranks ``offsets[j] - 2 q . p_j`` (``offsets`` None: ``|p_j|^2``) for each query ``q``; rows whose runner-up
    lies within the float32 rounding bound (``max_norm`` bounding ``|p_j|^2`` and ``|offsets[j]|``) of their least
    are re-checked by ``exact(rows, cols)``, float64 values of the same ranking (lowest index on ties).
    """
    d = Q64.shape[1]
    # augmented float32 embeddings: [q, 1] . [-2 p, offset] = offset - 2 q.p, the score ranked per query
    Q = np.ones((Q64.shape[0], d + 1), dtype=np.float32)
    Q[:, :d] = Q64
    P = np.empty((P64.shape[0], d + 1), dtype=np.float32)
    P[:, :d] = P64
    P[:, d] = np.einsum("ij,ij->i", P[:, :d], P[:, :d]) if offsets is None else offsets
    P[:, :d] *= -2.0
    # float32 rounding bound of the scores (with margin): candidates within it of the float32 minimum
    # are re-checked in float64 (near-identical embeddings, e.g. a shape against a copy of itself)
    norms_Q = np.einsum("ij,ij->i", Q64, Q64)
    tol = 4.0 * np.finfo(np.float32).eps * np.sqrt(d) * (norms_Q + max_norm)
    out = np.empty(Q.shape[0], dtype=np.int64)
    if block is None:
        block = int(np.clip(2**20 // P.shape[0], 32, 2048))
    n_p = P.shape[0]
    buffer = np.empty((min(block, Q.shape[0]), n_p), dtype=np.float32)  # one allocation for every block
    for s in range(0, Q.shape[0], block):
        scores = buffer[: min(block, Q.shape[0] - s)]
        np.matmul(Q[s : s + block], P.T, out=scores)  # P.T a view: BLAS reads the transpose in place
        rows = np.arange(scores.shape[0])
        best = np.argmin(scores, axis=1)
        low = scores[rows, best]
        if n_p > 1:  # the runner-up decides which rows are ambiguous
            scores[rows, best] = np.inf
            ambiguous = np.flatnonzero(scores.min(axis=1) <= low + tol[s : s + block])
            scores[rows, best] = low
        else:
            ambiguous = np.empty(0, dtype=np.int64)
        for c in range(0, ambiguous.size, 256):  # chunks bound the memory of the float64 re-check
            rows_c = ambiguous[c : c + 256]
            # (row, column) of the candidates in row-major order, from flat indices (faster than a 2-D nonzero)
            r, cols = np.divmod(np.flatnonzero(scores[rows_c] <= (low[rows_c] + tol[s + rows_c])[:, None]), n_p)
            values = exact(s + rows_c[r], cols)
            order = np.lexsort((values, r))  # by row, then value (stable: lowest index on ties)
            by_row = r[order]
            first = order[np.concatenate(([True], by_row[1:] != by_row[:-1]))]  # each row's least
            best[rows_c[r[first]]] = cols[first]
        out[s : s + block] = best
    return out


def _check_bases(source, target):
    ck.instance(source, Basis, "source", "a Basis (shapediffs.lb_basis or hat_basis)")
    ck.instance(target, Basis, "target", "a Basis (shapediffs.lb_basis or hat_basis)")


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
    check_input : bool
        Validate ``matrix`` (real and finite); the constructors skip it for matrices made from the bases'
        own values.

    Notes
    -----
    Build it with :meth:`from_p2p`, :meth:`from_fuzzy` or :meth:`identity`;
    go back to a point-to-point map with :meth:`to_p2p`.
    """

    def __init__(self, matrix, source: Basis, target: Basis, *, check_input: bool = True):
        _check_bases(source, target)
        if check_input:
            matrix = ck.real_array(matrix, "matrix", sparse=True)
        shape = (target.size, source.size)
        if matrix.shape != shape:
            raise ValueError(f"functional map matrix has shape {matrix.shape}, expected (k_N, k_M) = {shape}")
        self.matrix = matrix if sp.issparse(matrix) else np.asarray(matrix, dtype=np.float64)
        self.source = source
        self.target = target

    @property
    def shape(self):
        return self.matrix.shape

    def __repr__(self):
        return (
            f"FunctionalMap({self.source.mesh.name!r} [{self.source.family}, {self.source.size}] -> "
            f"{self.target.mesh.name!r} [{self.target.family}, {self.target.size}])"
        )

    # -- constructors ----------------------------------------------------
    @classmethod
    def from_fuzzy(cls, P, source: Basis, target: Basis) -> FunctionalMap:
        """Functional map of a fuzzy map.

        Parameters
        ----------
        P : (n_N, n_M) sparse or dense matrix, rows summing to one
            Row ``i``: distribution over vertices of ``M`` for vertex ``i`` of ``N``.
        """
        _check_bases(source, target)
        P = ck.real_array(P, "P", ndim=2, sparse=True, finite=False)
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
    def from_p2p(cls, T, source: Basis, target: Basis) -> FunctionalMap:
        """Functional map of a point-to-point map ``T: N -> M``.

        Parameters
        ----------
        T : (n_N,) int array
            ``T[i]``: vertex of ``M`` (source) matched to vertex ``i`` of ``N`` (target), 0-based.
        """
        _check_bases(source, target)
        T = check_p2p(T, target.n_vertices, source.n_vertices, "T")
        if isinstance(source, LBBasis):  # fast path: row gather, no sparse product; the basis' own values
            pulled = source.eigenvectors[T]
            return cls(np.asarray(target.project(pulled, check_input=False)), source, target, check_input=False)
        return cls.from_fuzzy(p2p_matrix(T, source.n_vertices), source, target)

    @classmethod
    def identity(cls, source: Basis, target: Basis) -> FunctionalMap:
        """Map of the vertex identity between identically tessellated meshes."""
        _check_bases(source, target)
        if source.n_vertices != target.n_vertices:
            raise ValueError(
                f"identity map needs identical tessellations: {source.mesh.name!r} has "
                f"{source.n_vertices} vertices, {target.mesh.name!r} {target.n_vertices}"
            )
        if isinstance(source, LBBasis):  # T = id: the eigenvectors themselves, not a gathered copy
            pulled = source.eigenvectors.view()
            pulled.flags.writeable = False  # (for a hat target F is this view: read-only)
            matrix = np.asarray(target.project(pulled, check_input=False))  # the basis' own (finite) values
            return cls(matrix, source, target, check_input=False)
        return cls.from_p2p(np.arange(target.n_vertices), source, target)

    @classmethod
    def from_correspondence(cls, correspondence, source: Basis, target: Basis) -> FunctionalMap:
        """The map of a correspondence ``N -> M`` in any of its forms.

        Parameters
        ----------
        correspondence : None, (n_N,) int array, or (n_N, n_M) matrix
            ``None``: identical tessellations (:meth:`identity`); an index
            array: point-to-point ``T: N -> M`` (:meth:`from_p2p`); a sparse or
            2-D matrix: a fuzzy map (:meth:`from_fuzzy`).
        """
        if isinstance(correspondence, (str, bytes)):
            raise TypeError(
                f"correspondence must be None, an index array or a fuzzy matrix, got the string "
                f"{correspondence[:40]!r} (read files with shapediffs.sources.load_source)"
            )
        if correspondence is None:
            return cls.identity(source, target)
        if sp.issparse(correspondence) or np.ndim(correspondence) == 2:
            return cls.from_fuzzy(correspondence, source, target)
        return cls.from_p2p(correspondence, source, target)

    # -- algebra ---------------------------------------------------------
    def compose(self, other: FunctionalMap) -> FunctionalMap:
        """``other o self``: ``L^2(M) -> L^2(N) -> L^2(K)`` for ``other: L^2(N) -> L^2(K)``."""
        ck.instance(other, FunctionalMap, "other", "a FunctionalMap")
        if other.source.size != self.target.size:
            raise ValueError("cannot compose: the second map's source is not this map's target basis")
        if not ck.same_mesh(other.source.mesh, self.target.mesh):
            raise ValueError(
                f"cannot compose: other starts on mesh {other.source.mesh.name!r}, this map ends on "
                f"mesh {self.target.mesh.name!r}; other must be a map from this map's target shape"
            )
        return FunctionalMap(other.matrix @ self.matrix, self.source, other.target)

    def transfer(self, f):
        """Transport vertex functions ``f`` on ``M`` (``n_M,`` or ``n_M, p``) to ``N``."""
        f = ck.real_array(f, "f", ndim=(1, 2), sparse=True)
        if f.shape[0] != self.source.n_vertices:
            raise ValueError(
                f"f has {f.shape[0]} rows, expected one per vertex of {self.source.mesh.name!r} "
                f"({self.source.n_vertices})"
            )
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
