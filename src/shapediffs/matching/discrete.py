"""Discrete Optimization refinement (Ren, Melzi, Wonka, Ovsjanikov 2021), with spectral upsampling.

"Discrete optimization for shape matching" (SGP 2021) writes the usual
functional-map regularisers as energies of the pointwise maps themselves, so
that for fixed functional maps each pointwise map is one nearest-neighbour
search. With ``T21: N -> M`` (one-hot ``Pi21``, ``(n_N, n_M)``), ``T12: M -> N``,
``C12: L2(M) -> L2(N)`` (``(k_N, k_M)``, the map the project calls ``C``) and
``C21: L2(N) -> L2(M)`` (``(k_M, k_N)``), the terms for ``T21`` are

=================  ===============================================  ==========================
term               energy                                           pointwise form (minimised)
=================  ===============================================  ==========================
orthogonality      ``||C12^T C12 - I||``                            ``||Pi21 Phi_M C12^T - Phi_N||^2``
bijectivity        ``||C21 C12 - I||``                              ``||Pi21 Phi_M C21 - Phi_N||^2``
proper map         ``C12`` is the map of a pointwise map            ``||Pi21 Phi_M - Phi_N C12||^2``
Laplacian comm.    ``||C12 Lambda_M - Lambda_N C12||``              ``||Pi21 Phi_M Lambda_M - Phi_N Lambda_N C12||^2``
=================  ===============================================  ==========================

and symmetrically for ``T12``. Orthogonality alone is ZoomOut's conversion.
:func:`discrete_zoomout` alternates the two nearest-neighbour searches with
the functional maps of the new pointwise maps in a basis grown by ``step``
functions per iteration, as ZoomOut does. The two orthogonality/bijectivity
terms share their query rows and are merged exactly into one block plus one
coordinate; as every query block is linear in the query vertex's ``Phi``
row, a search ranks the stacked rows' inner products in ``k`` dimensions
(:func:`~shapediffs.maps.least_scores`) instead of their ``2k + 1``
(``3k + 1`` with the Laplacian term).

For speed the iterations match farthest-point samples of each mesh
(``samples``) to samples of the other and fit each functional map to its
samples by mass-weighted least squares; the final map is one search over all
vertices.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass

import numpy as np
from threadpoolctl import threadpool_limits

from ..maps import least_scores
from .convert import check_fmap, check_lb_basis
from .landmarks import check_landmarks, fit_with_landmarks
from .refine import zoomout_sizes
from .sampling import sample_pair

__all__ = ["DiscreteWeights", "discrete_zoomout"]


@dataclass(frozen=True)
class DiscreteWeights:
    """Weights of the four pointwise energies of :func:`discrete_zoomout` (only ratios matter).

    Attributes
    ----------
    orthogonality, bijectivity, proper, laplacian : float >= 0
        Laplacian eigenvalues are scaled by the surface area and by the largest
        eigenvalue in use so that the term is scale-free.
    """

    orthogonality: float = 1.0
    bijectivity: float = 1.0
    proper: float = 1.0
    laplacian: float = 0.0

    def __post_init__(self):
        w = (self.orthogonality, self.bijectivity, self.proper, self.laplacian)
        if any(not np.isfinite(x) or x < 0 for x in w) or sum(w) == 0:
            raise ValueError(f"discrete weights must be finite, >= 0 and not all 0, got {w}")
        if self.orthogonality + self.bijectivity == 0:
            raise ValueError("discrete weights: orthogonality + bijectivity must be > 0 (they define the map)")


def _pointwise(C_ab, C_ba, basis_a, basis_b, k, w: DiscreteWeights, queries, points, lam_a=None, lam_b=None):
    """``T_ba``: for each vertex ``queries[i]`` of shape ``b``, the vertex of ``a`` (among ``points``, all if None)
    minimising the weighted pointwise energies (module docstring) for ``C_ab: L2(a) -> L2(b)`` ``(k, k)`` and
    ``C_ba: L2(b) -> L2(a)``.

    The energy is the squared distance between the stacked rows ``X = [sqrt(s) x, 0, sqrt(w_p) x C_ab,
    sqrt(w_l) (x lam_b) C_ab]`` (``x = Phi_b``) and ``Y_j = [(w_o p + w_b q) / sqrt(s), sqrt(w_o w_b / s) |p - q|,
    sqrt(w_p) phi, sqrt(w_l) phi lam_a]`` (``p = phi C_ab^T``, ``q = phi C_ba``, ``phi = Phi_a[j]``, ``s = w_o + w_b``;
    the orthogonality and bijectivity terms merged exactly, ``w_o|x - p|^2 + w_b|x - q|^2 = s|x - (w_o p + w_b q)/s|^2
    + (w_o w_b / s)|p - q|^2``). Every block of ``X`` is linear in ``x``, so ``X . Y_j = x . v_j`` with
    ``v_j = (w_o + w_p) p + w_b q + w_l lam_b (phi lam_a) C_ab^T``, and the search ranks ``|Y_j|^2 - 2 x . v_j``
    in ``k`` dimensions (:func:`~shapediffs.maps.least_scores`) instead of ``2k + 1`` (``3k + 1``).
    """
    phi_a = basis_a.eigenvectors[:, :k] if points is None else basis_a.eigenvectors[points, :k]
    x = basis_b.eigenvectors[queries, :k]
    p, q = phi_a @ C_ab.T, phi_a @ C_ba
    w_o, w_b, w_p, w_l = w.orthogonality, w.bijectivity, w.proper, w.laplacian
    s = w_o + w_b
    merged = w_o * p + w_b * q
    v = merged + w_p * p
    offsets = (np.einsum("ij,ij->i", merged, merged) + w_o * w_b * np.einsum("ij,ij->i", p - q, p - q)) / s
    offsets += w_p * np.einsum("ij,ij->i", phi_a, phi_a)
    if w_l > 0:
        phi_lam = phi_a * lam_a
        v += w_l * lam_b * (phi_lam @ C_ab.T)
        offsets += w_l * np.einsum("ij,ij->i", phi_lam, phi_lam)
    found = least_scores(x, v, offsets)
    return found if points is None else points[found]


def discrete_zoomout(
    C,
    source_basis,
    target_basis,
    k_final,
    *,
    step: int = 1,
    weights: DiscreteWeights | None = None,
    samples=1000,
    final_map: bool = True,
    landmarks=None,
):
    """Refine ``C`` by the Discrete Optimization energies in a growing basis.

    Parameters
    ----------
    C : (k_N, k_M) array
        Initial functional map ``L2(M) -> L2(N)`` (square maps: ``k_N == k_M``).
    source_basis, target_basis : LBBasis
        Bases of ``M`` and ``N`` with at least ``k_final`` functions.
    k_final : int
        Size of the refined map.
    step : int
        Functions added per iteration.
    weights : DiscreteWeights, optional
        Default: orthogonality, bijectivity and proper-map terms, weight 1 each.
    samples : int, pair of int arrays, or None
        Farthest-point samples per mesh, or the sampled vertices ``(of M, of N)``
        (:func:`~shapediffs.matching.sampling.sample_pair`): the iterations match samples of one
        mesh to samples of the other (the final map is searched over all
        vertices); ``None``: all vertices.
    final_map : bool
        Compute the final pointwise map (else ``T`` is None: for a caller that
        goes on refining ``C``).
    landmarks : (L, 2) int array, optional
        Known pairs (vertex of ``M``, vertex of ``N``): the functional maps of both directions fitted from
        the pointwise maps keep them, weighted (:func:`~shapediffs.matching.landmarks.fit_with_landmarks`).

    Returns
    -------
    C : (k_final, k_final) array, the refined ``C12: L2(M) -> L2(N)``.
    T : (n_N,) int64 array, ``T: N -> M`` (None without ``final_map``).
    """
    w = weights if weights is not None else DiscreteWeights()
    C = check_fmap(C, source_basis, target_basis)
    if C.shape[0] != C.shape[1]:
        raise ValueError(f"discrete_zoomout: needs a square initial map, got shape {C.shape} (k_N, k_M)")
    if np.ndim(k_final) != 0:
        raise ValueError(f"discrete_zoomout: k_final must be one integer, got {k_final!r}")
    sizes = [k for k, _ in zoomout_sizes(C.shape, k_final, step)]
    k_last = sizes[-1] if sizes else C.shape[0]
    check_lb_basis(source_basis, k_last, "discrete_zoomout: source basis (M)")
    check_lb_basis(target_basis, k_last, "discrete_zoomout: target basis (N)")
    n_M, n_N = source_basis.n_vertices, target_basis.n_vertices
    sub_M, sub_N = sample_pair(source_basis, target_basis, samples, "discrete_zoomout") or (None, None)
    area_M = source_basis.operators.mass_diagonal.sum()
    area_N = target_basis.operators.mass_diagonal.sum()

    if landmarks is not None:
        landmarks = check_landmarks(landmarks, n_M, n_N, "discrete_zoomout: landmarks")
    q_M = np.arange(n_M) if sub_M is None else sub_M
    q_N = np.arange(n_N) if sub_N is None else sub_N

    def scaled_eigenvalues(k):
        """Eigenvalues made scale-free: times the area, over the largest in use (Laplacian term only)."""
        if w.laplacian == 0:
            return None, None
        top = max(source_basis.eigenvalues[k - 1] * area_M, target_basis.eigenvalues[k - 1] * area_N, 1e-300)
        return source_basis.eigenvalues[:k] * (area_M / top), target_basis.eigenvalues[:k] * (area_N / top)

    k = C.shape[0]
    C12, C21 = C, C.T.copy()  # an orthogonal C's inverse
    # the sampled iterations are many small dense products: one BLAS thread is faster (much, on a busy machine)
    with threadpool_limits(1) if sub_M is not None else contextlib.nullcontext():
        for k_new in sizes:
            lam_M, lam_N = scaled_eigenvalues(k)
            T21 = _pointwise(C12, C21, source_basis, target_basis, k, w, q_N, sub_M, lam_M, lam_N)
            T12 = _pointwise(C21, C12, target_basis, source_basis, k, w, q_M, sub_N, lam_N, lam_M)
            C12 = fit_with_landmarks(target_basis, k_new, sub_N, T21, source_basis, k_new, landmarks)
            C21 = fit_with_landmarks(
                source_basis, k_new, sub_M, T12, target_basis, k_new, None if landmarks is None else landmarks[:, ::-1]
            )
            k = k_new
    if not final_map:
        return C12, None
    lam_M, lam_N = scaled_eigenvalues(k)  # the final map: every vertex of N against every vertex of M
    return C12, _pointwise(C12, C21, source_basis, target_basis, k, w, np.arange(n_N), None, lam_M, lam_N)
