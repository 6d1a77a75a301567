"""The canonical consistent latent basis of a weighted map network (Huang, Ovsjanikov, Guibas, SGP 2019;
Consistent ZoomOut's latent step, Huang, Ren, Ovsjanikov, Guibas, SGP 2020).

:func:`latent_basis` takes the network's functional maps ``C_ij`` (``(i, j)`` -> ``(k, k)``, from
shape ``i``'s basis to shape ``j``'s) and edge weights, and returns every shape's map ``Y_i`` from
one latent space, the limit shape, with its spectrum (:mod:`shapediffs.matching.network` and
:mod:`shapediffs.limit_shape` use it).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

__all__ = ["WEAK_EDGE", "latent_basis", "normalised_latent"]

#: An edge weighing less than this fraction of the heaviest edge counts as weak in :func:`latent_basis`.
WEAK_EDGE = 0.1


def _quadratic_form(fmaps: dict, weights: dict, shapes, k: int) -> np.ndarray:
    """``sum w_ij ||C_ij Y_i - Y_j||^2`` over the edges among ``shapes``, as a matrix on their stacked ``Y``."""
    index = {s: t for t, s in enumerate(shapes)}
    Q = np.zeros((len(index) * k, len(index) * k))
    eye = np.eye(k)
    for (i, j), C in fmaps.items():
        if i not in index or j not in index:
            continue
        w = weights[(i, j)]
        C = C[:k, :k]
        si, sj = slice(index[i] * k, (index[i] + 1) * k), slice(index[j] * k, (index[j] + 1) * k)
        Q[si, si] += w * (C.T @ C)
        Q[sj, sj] += w * eye
        Q[si, sj] -= w * C.T
        Q[sj, si] -= w * C
    return Q


def _core(weights: dict, n: int) -> list:
    """The largest set of shapes joined by edges weighing at least :data:`WEAK_EDGE` times the
    heaviest (all shapes when it has fewer than two, or is all of them)."""
    top = max(weights.values(), default=0.0)
    parent = list(range(n))

    def root(s):
        while parent[s] != s:
            parent[s] = parent[parent[s]]
            s = parent[s]
        return s

    for (i, j), w in weights.items():
        if top > 0 and w >= WEAK_EDGE * top:
            parent[root(i)] = root(j)
    groups = {}
    for s in range(n):
        groups.setdefault(root(s), []).append(s)
    core = max(groups.values(), key=lambda g: (len(g), -g[0]))
    return core if len(core) >= 2 else list(range(n))


def _propagated(fmaps: dict, weights: dict, core: list, Q: np.ndarray, n: int, k: int, m: int) -> np.ndarray:
    """The latent basis of the ``core`` shapes, then ``Y_s = C_ts Y_t`` for every other shape ``s``,
    in turn the one with the heaviest edge ``(t, s)`` to a shape already placed."""
    _, vecs = scipy.linalg.eigh(Q, subset_by_index=[0, m - 1])
    Y = np.zeros((n, k, m))
    Y[core] = np.sqrt(len(core)) * vecs.reshape(len(core), k, m)
    placed = set(core)
    while len(placed) < n:
        reach = [(w, t, s) for (t, s), w in weights.items() if t in placed and s not in placed]
        if not reach:
            raise ValueError("latent_basis: the network's graph is not connected")
        _, t, s = max(reach)
        Y[s] = fmaps[(t, s)][:k, :k] @ Y[t]
        placed.add(s)
    return Y


def latent_basis(fmaps: dict, weights: dict, eigenvalues, k: int, m: int):
    """The canonical consistent latent basis of a weighted network of ``(k, k)`` maps.

    Minimises ``sum_(i,j) w_ij ||C_ij Y_i - Y_j||_F^2`` over ``Y = (Y_1..Y_n)``,
    ``Y_i`` ``(k, k)``, subject to ``sum_i Y_i^T Y_i = n I`` (the smallest
    eigenvectors of the network's quadratic form), keeps the first ``m``
    columns and rotates them to diagonalise ``sum_i Y_i^T diag(lambda_i) Y_i``
    (the canonical basis: columns ordered by ascending frequency, each fixed up
    to sign; the sign is fixed by the largest entry of the stacked column).

    The eigen-problem is solved over the largest set of shapes joined by edges of at least
    :data:`WEAK_EDGE` times the heaviest weight (``n`` above then counts those): a group of shapes
    held to the rest by light edges only (other people among poses of one) would absorb the
    constraint at no cost and collapse its maps, so each of its shapes, in turn, takes
    ``Y_s = C_ts Y_t`` through its heaviest edge to a shape already placed.

    Parameters
    ----------
    fmaps : dict ``(i, j)`` -> ``C_ij`` (at least ``(k, k)``)
    weights : dict ``(i, j)`` -> float
    eigenvalues : list of (>= k,) arrays
        Each shape's Laplace-Beltrami eigenvalues.
    k, m : int

    Returns
    -------
    Y : (n, k, m) array
        ``Y[i]``: the functional map from the latent space to ``S_i``.
    latent_eigenvalues : (m,) array
        ``sum_i Y_i^T diag(lambda_i) Y_i / n`` on the diagonal (ascending).
    residual : (m,) array
        The quadratic form's eigenvalues of the kept columns (0: consistent).
    """
    n = len(eigenvalues)
    Q = _quadratic_form(fmaps, weights, range(n), k)
    core = _core(weights, n)
    if len(core) == n:
        vals, vecs = scipy.linalg.eigh(Q, subset_by_index=[0, m - 1])
        Y = np.sqrt(n) * vecs.reshape(n, k, m)
    else:
        Y = _propagated(fmaps, weights, core, _quadratic_form(fmaps, weights, core, k), n, k, m)
    Y, lam = _canonical(Y, eigenvalues, core)
    flat = Y.reshape(n * k, m)
    residual = (flat * (Q @ flat)).sum(0) / n
    return Y, lam, residual


def _canonical(Y: np.ndarray, eigenvalues, shapes) -> tuple[np.ndarray, np.ndarray]:
    """``Y`` ``(n, k, m)`` rotated to diagonalise ``sum_i Y_i^T diag(lambda_i) Y_i`` over ``shapes``
    (ascending), each column's sign fixed by the largest entry of the stacked column; and that diagonal
    over the number of ``shapes``."""
    n, k, m = Y.shape
    E = sum(Y[i].T @ (np.asarray(eigenvalues[i])[:k, None] * Y[i]) for i in shapes) / len(shapes)
    lam, R = np.linalg.eigh((E + E.T) / 2)
    Y = np.einsum("ikm,mp->ikp", Y, R)
    flat = Y.reshape(n * k, m)
    sign = np.sign(flat[np.abs(flat).argmax(0), np.arange(m)])
    return Y * np.where(sign == 0, 1.0, sign), lam


def normalised_latent(Y, eigenvalues) -> tuple[np.ndarray, np.ndarray]:
    """A consistent latent basis ``Y`` ``(n, k, m)`` made canonical again after each ``Y_i`` was rescaled.

    ``Y`` is changed by one ``(m, m)`` matrix common to every shape so that ``sum_i Y_i^T Y_i = n I``,
    then rotated to the canonical basis as in :func:`latent_basis` (``eigenvalues``: each shape's, at
    least ``k``). Returns ``Y`` and the latent eigenvalues ``sum_i Y_i^T diag(lambda_i) Y_i / n``.
    """
    Y = np.asarray(Y, dtype=np.float64)
    n = Y.shape[0]
    vals, vecs = np.linalg.eigh(np.einsum("ikm,ikp->mp", Y, Y) / n)
    Y = np.einsum("ikm,mp->ikp", Y, (vecs / np.sqrt(np.maximum(vals, 1e-300))) @ vecs.T)
    return _canonical(Y, eigenvalues, range(n))
