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
coordinate, so a search has ``2k + 1`` columns (``3k + 1`` with the Laplacian
term) instead of ``4k``.

For speed the iterations query only farthest-point samples of each mesh
(``samples``) against all vertices of the other, and fit each functional map
to its samples by least squares; the final map is one search over all vertices.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..maps import nearest_neighbors
from .convert import check_fmap, check_lb_basis
from .refine import zoomout_sizes

__all__ = ["DiscreteWeights", "discrete_zoomout", "farthest_point_samples"]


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
    d = np.full(V.shape[0], np.inf)
    cur = int(np.argmax(((V - V.mean(0)) ** 2).sum(1)))
    for s in range(n):
        out[s] = cur
        d = np.minimum(d, ((V - V[cur]) ** 2).sum(1))
        cur = int(np.argmax(d))
    return out


def _search(x, p, q, w_a, w_b, y, r, w_c, z, u, w_d, queries):
    """Nearest rows for ``w_a||x - p||^2 + w_b||x - q||^2 + w_c||y - r||^2 + w_d||z - u||^2``.

    ``x, y, z`` are query rows (the ``queries`` subset of them is searched),
    ``p, q, r, u`` point rows. The first two terms share the query ``x`` and
    are merged into one block plus one coordinate,
    ``s||x - (w_a p + w_b q)/s||^2 + (w_a w_b / s)||p - q||^2`` with ``s = w_a + w_b``.
    """
    s = w_a + w_b
    Q = [np.sqrt(s) * x[queries], np.zeros((len(queries), 1))]
    P = [(w_a * p + w_b * q) / np.sqrt(s), np.sqrt(w_a * w_b / s * ((p - q) ** 2).sum(1))[:, None]]
    if w_c > 0:
        Q.append(np.sqrt(w_c) * y[queries])
        P.append(np.sqrt(w_c) * r)
    if w_d > 0:
        Q.append(np.sqrt(w_d) * z[queries])
        P.append(np.sqrt(w_d) * u)
    return nearest_neighbors(np.hstack(Q), np.hstack(P))


def _fit(phi_to, rows, phi_from_pulled):
    """Least-squares functional map ``X`` with ``phi_to[rows] X ~ phi_from_pulled``."""
    return np.linalg.lstsq(phi_to[rows], phi_from_pulled, rcond=None)[0]


def _scaled_eigenvalues(basis, k, scale):
    return basis.eigenvalues[:k] * scale


def discrete_zoomout(
    C,
    source_basis,
    target_basis,
    k_final,
    *,
    step: int = 1,
    weights: DiscreteWeights | None = None,
    samples: int | None = 2000,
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
    samples : int or None
        Farthest-point samples per mesh queried during the iterations (the
        final map is searched over all vertices); ``None``: all vertices.

    Returns
    -------
    C : (k_final, k_final) array, the refined ``C12: L2(M) -> L2(N)``.
    T : (n_N,) int64 array, ``T: N -> M``.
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
    if samples is not None and (int(samples) != samples or samples < 1):
        raise ValueError(f"discrete_zoomout: samples must be a positive integer or None, got {samples!r}")

    n_M, n_N = source_basis.n_vertices, target_basis.n_vertices
    if samples is None:
        sub_M, sub_N = np.arange(n_M), np.arange(n_N)
    else:
        sub_M = farthest_point_samples(source_basis.mesh.vertices, samples)
        sub_N = farthest_point_samples(target_basis.mesh.vertices, samples)
    area_M = source_basis.operators.mass_diagonal.sum()
    area_N = target_basis.operators.mass_diagonal.sum()
    phi_M_all, phi_N_all = source_basis.eigenvectors, target_basis.eigenvectors

    k = C.shape[0]
    C12 = C
    C21 = C.T.copy()  # an orthogonal C's inverse
    all_N = np.arange(n_N)

    def maps(C12, C21, k, q_N, q_M):
        phi_M, phi_N = phi_M_all[:, :k], phi_N_all[:, :k]
        lam_M = lam_N = None
        if w.laplacian > 0:
            top = max(source_basis.eigenvalues[k - 1] * area_M, target_basis.eigenvalues[k - 1] * area_N, 1e-300)
            lam_M = _scaled_eigenvalues(source_basis, k, area_M / top)
            lam_N = _scaled_eigenvalues(target_basis, k, area_N / top)
        # T21 (queries: vertices of N; points: vertices of M)
        y = phi_N @ C12 if w.proper > 0 else None
        z = (phi_N * lam_N) @ C12 if w.laplacian > 0 else None
        u = phi_M * lam_M if w.laplacian > 0 else None
        T21 = _search(phi_N, phi_M @ C12.T, phi_M @ C21, w.orthogonality, w.bijectivity,
                      y, phi_M, w.proper, z, u, w.laplacian, q_N)
        # T12 (queries: vertices of M; points: vertices of N)
        y = phi_M @ C21 if w.proper > 0 else None
        z = (phi_M * lam_M) @ C21 if w.laplacian > 0 else None
        u = phi_N * lam_N if w.laplacian > 0 else None
        T12 = _search(phi_M, phi_N @ C21.T, phi_N @ C12, w.orthogonality, w.bijectivity,
                      y, phi_N, w.proper, z, u, w.laplacian, q_M)
        return T21, T12

    for k_new in sizes:
        T21, T12 = maps(C12, C21, k, sub_N, sub_M)
        C12 = _fit(phi_N_all[:, :k_new], sub_N, phi_M_all[T21, :k_new])
        C21 = _fit(phi_M_all[:, :k_new], sub_M, phi_N_all[T12, :k_new])
        k = k_new
    T21, _ = maps(C12, C21, k, all_N, sub_M[:1])
    return C12, T21
