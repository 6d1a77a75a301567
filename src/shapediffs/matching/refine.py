"""Refinement of a functional map: ICP and ZoomOut.

Every refinement takes a functional map ``C: L2(M) -> L2(N)``, a ``(k_N, k_M)``
matrix in the first functions of the two Laplace-Beltrami bases (source ``M``,
target ``N``), and returns the refined ``C`` together with the point-to-point
map ``T: N -> M`` (``(n_N,)`` int64, vertices of ``M``) it converts to.

* :func:`icp` (Ovsjanikov et al. 2012): alternate the pointwise map and the
  nearest orthogonal functional map of the same size.
* :func:`zoomout` (Melzi, Ren, Rodola, Sharma, Wonka, Ovsjanikov 2019):
  alternate the pointwise map and the functional map of that pointwise map in
  a basis grown by ``step`` functions per iteration; the same iteration as
  pyfmaps' ``zoomout_refine`` (pyfmaps' ``FM_12`` is this ``C``; its
  ``p2p_21`` this ``T``).
* :func:`shapediffs.matching.discrete.discrete_zoomout`: the same upsampling
  with the pointwise maps chosen by the Discrete Optimization energy of Ren,
  Melzi, Wonka, Ovsjanikov 2021 (both directions, bijectivity, orthogonality,
  proper maps), stronger on near-isometric pairs.
"""

from __future__ import annotations

import contextlib

import numpy as np
import scipy.sparse as sp
from threadpoolctl import threadpool_limits

from ..maps import nearest_neighbors
from .convert import check_fmap, check_lb_basis, conversion_embeddings, fmap_to_p2p, p2p_to_fmap
from .landmarks import check_landmarks, fit_with_landmarks
from .sampling import sample_pair

__all__ = ["icp", "nearest_in_rings", "vertex_rings", "zoomout", "zoomout_sizes"]


def zoomout_sizes(k_start: tuple[int, int], k_final, step: int) -> list[tuple[int, int]]:
    """Basis sizes ``(k_N, k_M)`` of each upsampling iteration.

    Parameters
    ----------
    k_start : (k_N, k_M)
        Shape of the initial map.
    k_final : int or (k_N, k_M)
        Final sizes (an int: both); each grows by ``step`` per iteration and
        stops at its final size.
    step : int
        Functions added per iteration (>= 1).

    Returns
    -------
    list of (k_N, k_M), one per iteration (the sizes after it).
    """
    if int(step) != step or step < 1:
        raise ValueError(f"zoomout: step must be a positive integer, got {step!r}")
    kf_N, kf_M = (k_final, k_final) if np.ndim(k_final) == 0 else tuple(k_final)
    k_N, k_M = k_start
    if kf_N < k_N or kf_M < k_M:
        raise ValueError(
            f"zoomout: final size {(kf_N, kf_M)} is smaller than the initial map's {(k_N, k_M)} (k_N, k_M)"
        )
    sizes = []
    while (k_N, k_M) != (kf_N, kf_M):
        k_N, k_M = min(k_N + step, kf_N), min(k_M + step, kf_M)
        sizes.append((k_N, k_M))
    return sizes


def _check_p2p(p2p, source_basis, target_basis) -> np.ndarray:
    """``p2p`` as an ``(n_N,)`` int64 map ``N -> M``, or a one-line error."""
    T = np.asarray(p2p)
    n_M, n_N = source_basis.n_vertices, target_basis.n_vertices
    if T.shape != (n_N,) or T.dtype.kind not in "iu" or (T.size and (T.min() < 0 or T.max() >= n_M)):
        raise ValueError(
            f"zoomout: p2p must be ({n_N},) integer vertices of the source below {n_M}, got {T.dtype} {T.shape}"
        )
    return T.astype(np.int64, copy=False)


def _check_ring(ring) -> None:
    if isinstance(ring, bool) or not isinstance(ring, (int, np.integer)) or ring < 1:
        raise ValueError(f"zoomout: ring must be a positive integer (edges) or None, got {ring!r}")


def vertex_rings(mesh, ring: int) -> tuple[np.ndarray, np.ndarray]:
    """The vertices within ``ring`` edges of each vertex of ``mesh`` (itself included), as CSR arrays.

    Returns ``(indptr, indices)``: the neighbourhood of vertex ``v`` is ``indices[indptr[v]:indptr[v + 1]]``
    (sorted).
    """
    _check_ring(ring)
    f, n = np.asarray(mesh.faces), mesh.n_vertices
    a, b = f.T.ravel(), f[:, [1, 2, 0]].T.ravel()
    one = sp.csr_matrix((np.ones(2 * a.size), (np.r_[a, b], np.r_[b, a])), shape=(n, n)) + sp.eye(n, format="csr")
    one.data[:] = 1.0
    reach = one
    for _ in range(int(ring) - 1):
        reach = reach @ one
        reach.data[:] = 1.0  # keep the pattern only
    reach = reach.tocsr()
    reach.sort_indices()
    return reach.indptr, reach.indices.astype(np.int64)


def nearest_in_rings(queries, points, T, rings) -> np.ndarray:
    """For each row ``i`` of ``queries`` the nearest row of ``points`` among the ring of vertex ``T[i]``.

    Parameters
    ----------
    queries : (n_N, d) array, points : (n_M, d) array
        Embeddings of the vertices of ``N`` and ``M`` (:func:`~shapediffs.matching.convert.conversion_embeddings`).
    T : (n_N,) int array
        The current match of each vertex of ``N`` (vertices of ``M``).
    rings : (indptr, indices)
        :func:`vertex_rings` of ``M``.

    Returns
    -------
    (n_N,) int64 array of vertices of ``M`` (the lowest index on ties).
    """
    indptr, indices = rings
    Q = np.asarray(queries, dtype=np.float32)
    P = np.asarray(points, dtype=np.float32)
    norms = np.einsum("ij,ij->i", P, P)
    out = np.empty(T.size, dtype=np.int64)
    for s in range(0, T.size, 1024):  # chunks bound the (pairs, d) gathers
        t = T[s : s + 1024]
        counts = indptr[t + 1] - indptr[t]
        first = np.cumsum(counts) - counts
        owner = np.repeat(np.arange(t.size), counts)
        cand = indices[np.repeat(indptr[t] - first, counts) + np.arange(counts.sum())]
        score = norms[cand] - 2.0 * np.einsum("ij,ij->i", Q[s + owner], P[cand])
        low = np.minimum.reduceat(score, first)
        hit = np.flatnonzero(score <= low[owner])  # in order: the first hit of each query is its lowest index
        keep = np.r_[True, owner[hit[1:]] != owner[hit[:-1]]]
        out[s + owner[hit[keep]]] = cand[hit[keep]]
    return out


def zoomout(
    C,
    source_basis,
    target_basis,
    k_final,
    *,
    step: int = 1,
    conversion: str = "nn",
    samples=None,
    final_map: bool = True,
    p2p=None,
    ring: int | None = None,
    landmarks=None,
    sampled_last: bool = False,
):
    """Refine ``C`` by spectral upsampling (ZoomOut).

    Each iteration converts the current ``C`` (``(k_N, k_M)``) to ``T: N -> M``
    and replaces it by the functional map of ``T`` with ``step`` more
    functions on each side, ``Phi_N^T A_N Phi_M[T]``, until ``k_final``; the
    final ``C`` is converted once more, over every vertex.

    With ``samples``, all iterations but the last run on farthest-point
    samples of each mesh (:mod:`~shapediffs.matching.sampling`): samples of
    ``N`` are matched to samples of ``M`` and each ``C`` is fitted to its
    sampled pointwise map by mass-weighted least squares (the sampled ZoomOut
    of Melzi et al. 2019); their cost does not grow with the mesh size. The
    last iteration and the final conversion search every vertex; with
    ``sampled_last`` the last iteration runs on the samples too (the returned
    ``C`` is then the fit on the samples' map, like every other iteration's:
    for a first stage whose ``C`` another refinement continues, as the first
    stage of Discrete Optimization does).

    With ``ring`` (and no ``samples``), the iterations between the first and
    the last search, for each vertex of ``N``, only the vertices of ``M``
    within ``ring`` edges of its match in the iteration before
    (:func:`nearest_in_rings`): from one size to the next most matches move by
    an edge or two, and the last iteration and the final conversion, over
    every vertex, undo what the local searches missed.

    Parameters
    ----------
    C : (k_N, k_M) array
        Initial functional map ``L2(M) -> L2(N)``.
    source_basis, target_basis : LBBasis
        Bases of ``M`` and ``N`` with at least ``k_final`` functions.
    k_final : int or (k_N, k_M)
        Size of the refined map.
    step : int
        Functions added per iteration (pyfmaps' ``step``; its ``nit`` is the
        number of iterations, ``(k_final - k) / step``).
    conversion : {"nn", "adjoint", "bijective"}
        How each ``C`` is converted (:func:`~shapediffs.matching.convert.fmap_to_p2p`);
        ``"nn"`` is ZoomOut's and pyfmaps'.
    samples : int, pair of int arrays, or None
        Farthest-point samples per mesh for the iterations, or the sampled
        vertices ``(of M, of N)`` (:func:`~shapediffs.matching.sampling.sample_pair`);
        None: every vertex.
    final_map : bool
        Compute the final pointwise map (else ``T`` is None: for a caller that
        goes on refining ``C``).
    p2p : (n_N,) int array, optional
        ``fmap_to_p2p(C, ..., conversion=conversion)`` over every vertex, when
        the caller has it: the first iteration projects it
        (``Phi_N^T A_N Phi_M[p2p]``) instead of searching again.
    ring : int, optional
        Edges around the previous match searched by the intermediate iterations
        over every vertex (above); None: every vertex of ``M``.
    landmarks : (L, 2) int array, optional
        Known pairs (vertex of ``M``, vertex of ``N``): every functional map fitted from a pointwise map
        keeps them, weighted (:func:`~shapediffs.matching.landmarks.fit_with_landmarks`).
    sampled_last : bool
        With ``samples``: the last iteration too runs on the samples (above);
        the final conversion (``final_map``) still searches every vertex.

    Returns
    -------
    C : (k_N', k_M') array, the refined map (``k_final``).
    T : (n_N,) int64 array, ``T: N -> M``, its pointwise map (None without ``final_map``).
    """
    C = check_fmap(C, source_basis, target_basis)
    sizes = zoomout_sizes(C.shape, k_final, step)
    k_N, k_M = sizes[-1] if sizes else C.shape
    check_lb_basis(source_basis, k_M, "zoomout: source basis (M)")
    check_lb_basis(target_basis, k_N, "zoomout: target basis (N)")
    sub_M, sub_N = sample_pair(source_basis, target_basis, samples, "zoomout") or (None, None)
    T = None if p2p is None else _check_p2p(p2p, source_basis, target_basis)
    if ring is not None:
        _check_ring(ring)
    if not isinstance(sampled_last, bool):
        raise TypeError(f"zoomout: sampled_last must be True or False, got {sampled_last!r}")
    rings = None if ring is None or sub_M is not None else vertex_rings(source_basis.mesh, ring)
    if landmarks is not None:
        landmarks = check_landmarks(landmarks, source_basis.n_vertices, target_basis.n_vertices, "zoomout: landmarks")
    # the sampled iterations are many small dense products: one BLAS thread is faster
    with threadpool_limits(1) if sub_M is not None else contextlib.nullcontext():
        for i, (k_N, k_M) in enumerate(sizes):
            if i == 0 and T is not None:  # the caller's conversion of the initial C, over every vertex
                C = fit_with_landmarks(target_basis, k_N, None, T, source_basis, k_M, landmarks)
                continue
            if rings is not None and T is not None and i < len(sizes) - 1:  # around the previous matches
                k_n, k_m = C.shape
                phi_M, phi_N = source_basis.eigenvectors[:, :k_m], target_basis.eigenvectors[:, :k_n]
                T = nearest_in_rings(*conversion_embeddings(C, phi_M, phi_N, conversion=conversion), T, rings)
                C = fit_with_landmarks(target_basis, k_N, None, T, source_basis, k_M, landmarks)
                continue
            if sub_M is None or (not sampled_last and i == len(sizes) - 1):  # the last one over every vertex
                T = fmap_to_p2p(C, source_basis, target_basis, conversion=conversion)
                C = fit_with_landmarks(target_basis, k_N, None, T, source_basis, k_M, landmarks)
                continue
            k_n, k_m = C.shape
            phi_M = source_basis.eigenvectors[sub_M, :k_m]
            phi_N = target_basis.eigenvectors[sub_N, :k_n]
            T_sub = sub_M[nearest_neighbors(*conversion_embeddings(C, phi_M, phi_N, conversion=conversion))]
            C = fit_with_landmarks(target_basis, k_N, sub_N, T_sub, source_basis, k_M, landmarks)
    if not final_map:
        return C, None
    return C, fmap_to_p2p(C, source_basis, target_basis, conversion=conversion)


def icp(C, source_basis, target_basis, *, max_iter: int = 10, tol: float = 1e-10, conversion: str = "nn"):
    """Refine ``C`` by the spectral ICP of the original functional maps paper.

    Each iteration converts ``C`` to ``T: N -> M``, takes the functional map of
    ``T`` at the same size and replaces ``C`` by its nearest orthogonal matrix
    ``U I V^T`` (``U S V^T`` its SVD); it stops after ``max_iter`` iterations or
    when no entry changes by more than ``tol``. The same iteration as pyfmaps'
    ``icp_refine``.

    Parameters
    ----------
    C : (k_N, k_M) array
        Initial functional map ``L2(M) -> L2(N)``.
    source_basis, target_basis : LBBasis
        Bases of ``M`` and ``N``.
    max_iter : int
        Maximum number of iterations.
    tol : float
        Stop when ``max |C_new - C| <= tol``.
    conversion : {"nn", "adjoint", "bijective"}
        How each ``C`` is converted (pyfmaps' ``use_adj=True`` is ``"adjoint"``).

    Returns
    -------
    C : (k_N, k_M) array, orthogonal (orthonormal columns or rows).
    T : (n_N,) int64 array, ``T: N -> M``.
    """
    C = check_fmap(C, source_basis, target_basis)
    if int(max_iter) != max_iter or max_iter < 1:
        raise ValueError(f"icp: max_iter must be a positive integer, got {max_iter!r}")
    k_N, k_M = C.shape
    for _ in range(max_iter):
        T = fmap_to_p2p(C, source_basis, target_basis, conversion=conversion)
        U, _, Vt = np.linalg.svd(p2p_to_fmap(T, source_basis, target_basis, k_M, k_N))
        C_new = U @ np.eye(k_N, k_M) @ Vt
        done = np.max(np.abs(C_new - C)) <= tol
        C = C_new
        if done:
            break
    return C, fmap_to_p2p(C, source_basis, target_basis, conversion=conversion)
