"""Conversions between functional maps and point-to-point maps in reduced LB bases.

Directions (as everywhere in the project): the source is ``M``, the target
``N``; a point-to-point map ``T: N -> M`` is an ``(n_N,)`` int64 array of
0-based vertices of ``M``; a functional map ``C: L2(M) -> L2(N)`` is a
``(k_N, k_M)`` matrix in the first ``k_M`` / ``k_N`` eigenfunctions of the two
Laplace-Beltrami bases, ``C = Phi_N^T A_N Pi Phi_M`` for the one-hot ``(n_N, n_M)``
matrix ``Pi`` of ``T`` (:func:`p2p_to_fmap`).

The conversion back (:func:`fmap_to_p2p`) is a nearest-neighbour search between
spectral embeddings of the vertices (the float32 block search
:func:`shapediffs.maps.nearest_neighbors`), in one of three forms:

``"nn"``
    ``T[i] = argmin_j ||Phi_N[i] - (Phi_M C^T)[j]||``: the standard conversion
    (Ovsjanikov et al. 2012; pyfmaps' ``FM_to_p2p``), which is exact for
    orthogonal ``C`` (area-preserving maps).
``"adjoint"``
    ``T[i] = argmin_j ||(Phi_N C)[i] - Phi_M[j]||``: the pointwise map whose
    functional map is closest to ``C`` ("proper" maps, Ren et al. 2021;
    pyfmaps' ``use_adj=True``), the right choice for non-orthogonal ``C``.
``"bijective"``
    minimises the adjoint term plus the bijectivity term
    ``||Pi Phi_M C_inv - Phi_N||^2`` of Ren, Melzi, Wonka, Ovsjanikov 2021
    (Discrete optimization for shape matching) for the map the other way
    ``C_inv: L2(N) -> L2(M)`` (default: the pseudo-inverse of ``C``), i.e. a
    nearest-neighbour search in the concatenated embeddings
    ``[Phi_N C, Phi_N]`` (queries) and ``[Phi_M, Phi_M C_inv]`` (points).
"""

from __future__ import annotations

import numpy as np

from ..bases import LBBasis
from ..maps import nearest_neighbors

__all__ = ["CONVERSIONS", "conversion_embeddings", "fmap_to_p2p", "invert_p2p", "p2p_to_fmap"]

CONVERSIONS = ("nn", "adjoint", "bijective")


def check_lb_basis(basis, k: int, what: str) -> LBBasis:
    """Check that ``basis`` is an :class:`LBBasis` with at least ``k`` functions."""
    if not isinstance(basis, LBBasis):
        raise TypeError(f"{what}: expected a Laplace-Beltrami basis (LBBasis), got {type(basis).__name__}")
    if basis.size < k:
        raise ValueError(
            f"{what}: has {basis.size} eigenfunctions but {k} are needed; compute it with lb_basis(mesh, k={k}) or more"
        )
    return basis


def check_fmap(C, source_basis, target_basis) -> np.ndarray:
    """Validate a ``(k_N, k_M)`` functional map against the two bases it lives in."""
    C = np.asarray(C, dtype=np.float64)
    if C.ndim != 2:
        raise ValueError(f"functional map: expected a (k_N, k_M) matrix, got shape {C.shape}")
    if not np.isfinite(C).all():
        raise ValueError("functional map: has non-finite entries")
    check_lb_basis(source_basis, C.shape[1], "source basis (M, columns of the functional map)")
    check_lb_basis(target_basis, C.shape[0], "target basis (N, rows of the functional map)")
    return C


def p2p_to_fmap(T, source_basis: LBBasis, target_basis: LBBasis, k_source: int, k_target: int) -> np.ndarray:
    """Functional map ``C = Phi_N^T A_N Phi_M[T]`` of a point-to-point map ``T: N -> M``.

    Parameters
    ----------
    T : (n_N,) int array, 0-based vertices of ``M``
    source_basis, target_basis : LBBasis
        Bases of ``M`` and ``N`` with at least ``k_source`` / ``k_target`` functions.
    k_source, k_target : int
        Sizes ``k_M`` and ``k_N`` of the result.

    Returns
    -------
    (k_target, k_source) array: ``C: L2(M) -> L2(N)``.
    """
    check_lb_basis(source_basis, k_source, "source basis (M)")
    check_lb_basis(target_basis, k_target, "target basis (N)")
    T = np.asarray(T, dtype=np.int64)
    weighted = target_basis.eigenvectors[:, :k_target] * target_basis.operators.mass_diagonal[:, None]
    return weighted.T @ source_basis.eigenvectors[T, :k_source]


def invert_p2p(T, mesh) -> np.ndarray:
    """The map the other way of a point-to-point map ``T: N -> M``: ``S: M -> N``.

    ``S[u]`` is the vertex ``v`` of ``N`` whose image ``T[v]`` lies nearest to the vertex ``u`` of ``M``
    (Euclidean, on ``M``): a preimage of every vertex that ``T`` hits, the nearest hit's preimage for the
    others.

    Parameters
    ----------
    T : (n_N,) int array, 0-based vertices of ``M``
    mesh : Mesh
        ``M``.

    Returns
    -------
    (n_M,) int64 array of vertices of ``N``.
    """
    from scipy.spatial import cKDTree

    X = np.asarray(mesh.vertices)
    T = np.asarray(T, dtype=np.int64)
    if T.ndim != 1 or (T.size and (T.min() < 0 or T.max() >= len(X))):
        raise ValueError(f"invert_p2p: T must be a 1-D array of vertices of {mesh.name!r} (0 to {len(X) - 1})")
    return cKDTree(X[T]).query(X)[1].astype(np.int64)


def fmap_to_p2p(C, source_basis: LBBasis, target_basis: LBBasis, *, conversion: str = "nn", inverse=None) -> np.ndarray:
    """Point-to-point map ``T: N -> M`` recovered from a functional map ``C: L2(M) -> L2(N)``.

    Parameters
    ----------
    C : (k_N, k_M) array
        Functional map in the first ``k_M`` functions of ``source_basis`` and
        the first ``k_N`` of ``target_basis``.
    source_basis : LBBasis
        Basis of ``M`` (the source; ``T`` takes values in its vertices).
    target_basis : LBBasis
        Basis of ``N`` (the target; ``T`` has one entry per vertex).
    conversion : {"nn", "adjoint", "bijective"}
        The embedding searched (module docstring).
    inverse : (k_M, k_N) array, optional
        ``conversion="bijective"`` only: the map the other way, ``L2(N) -> L2(M)``;
        default the pseudo-inverse of ``C``.

    Returns
    -------
    (n_N,) int64 array: ``T[i]`` the vertex of ``M`` matched to vertex ``i`` of ``N``.
    """
    C = check_fmap(C, source_basis, target_basis)
    k_N, k_M = C.shape
    phi_M = source_basis.eigenvectors[:, :k_M]
    phi_N = target_basis.eigenvectors[:, :k_N]
    return nearest_neighbors(*conversion_embeddings(C, phi_M, phi_N, conversion=conversion, inverse=inverse))


def conversion_embeddings(C, phi_M, phi_N, *, conversion: str = "nn", inverse=None):
    """The ``(queries, points)`` whose nearest-neighbour search converts ``C`` (module docstring).

    Parameters
    ----------
    C : (k_N, k_M) array
    phi_M : (m, k_M) array
        Rows of the source basis (all vertices of ``M`` or a sample of them).
    phi_N : (n, k_N) array
        Rows of the target basis.
    conversion, inverse
        As in :func:`fmap_to_p2p`.

    Returns
    -------
    queries : (n, d) array, one row per row of ``phi_N``.
    points : (m, d) array, one row per row of ``phi_M``.
    """
    if conversion not in CONVERSIONS:
        raise ValueError(f"unknown conversion {conversion!r}: use one of {', '.join(CONVERSIONS)}")
    if inverse is not None and conversion != "bijective":
        raise ValueError(f"conversion: 'inverse' is only used by conversion='bijective', not {conversion!r}")
    if conversion == "nn":
        return phi_N, phi_M @ C.T
    if conversion == "adjoint":
        return phi_N @ C, phi_M
    k_N, k_M = C.shape
    C_inv = np.linalg.pinv(C) if inverse is None else np.asarray(inverse, dtype=np.float64)
    if C_inv.shape != (k_M, k_N):
        raise ValueError(f"conversion: inverse map has shape {C_inv.shape}, expected (k_M, k_N) = {(k_M, k_N)}")
    return np.hstack([phi_N @ C, phi_N]), np.hstack([phi_M, phi_M @ C_inv])
